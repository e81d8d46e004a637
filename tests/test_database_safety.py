"""Safety of the movement database: plausibility, whole-row integrity, schema 2
migration, type damage, read-only use, readers that never write, export onto itself,
duplicates, CSV details."""

from __future__ import annotations

import math
import os
import sqlite3
import struct
import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from legacy_db import make_v1_file

import gpdmp._io
import gpdmp.learning.database as m
from gpdmp.errors import DatabaseError
from gpdmp.learning.database import (
    DEFAULT_LIMITS,
    SCHEMA_VERSION,
    AddResult,
    Demonstration,
    MovementDatabase,
    PlausibilityLimits,
    read_csv,
    read_movements,
    read_npz,
    write_csv,
    write_npz,
)
from gpdmp.robot.hoap3 import HOAP3

NAMES = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow")


def make_demo(seed: int, n: int = 25, **kwargs) -> Demonstration:
    rng = np.random.default_rng(seed)
    kwargs.setdefault("joint_names", NAMES)
    kwargs.setdefault("endpoint", rng.uniform(-0.3, 0.3, 3))
    kwargs.setdefault("metadata", {"seed": seed})
    return Demonstration(rng.normal(0.0, 0.5, (n, 4)), **kwargs)


def _sql(path: Path, sql: str, params=()) -> None:
    conn = sqlite3.connect(path)
    conn.execute(sql, params)
    conn.commit()
    conn.close()


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


# --------------------------------------------------------------------------- 1. plausibility


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"positions": np.full((5, 4), 13.0)}, ["positions", "joint shoulder_pitch", "13.0 rad"]),
        ({"positions": np.full((5, 4), -90.0)}, ["sample 0", "degrees?"]),
        ({"rate_hz": 0.5}, ["rate_hz", "0.5 Hz", "1 .. 10000"]),
        ({"rate_hz": 20000.0}, ["rate_hz", "20000.0 Hz"]),
        ({"positions": np.zeros((72_002, 4))}, ["duration", "600"]),
        ({"endpoint": (0.1, 10.5, 0.0)}, ["endpoint y", "10.5 m", "10 m"]),
        ({"endpoint": (250.0, 0.0, 0.0)}, ["endpoint x", "mm or cm"]),
        ({"camera_endpoint": (0.0, 0.0, -11.0)}, ["camera_endpoint z", "-11.0 m"]),
    ],
)
def test_demonstration_refuses_implausible_values(kwargs, words):
    args = {"positions": np.zeros((5, 4)), "joint_names": NAMES, **kwargs}
    with pytest.raises(DatabaseError) as info:
        Demonstration(args.pop("positions"), **args)
    for word in words:
        assert word in str(info.value)


def test_the_bounds_themselves_are_plausible():
    bound = 4 * math.pi
    d = Demonstration(np.full((3, 2), -bound), rate_hz=1.0, endpoint=(10.0, -10.0, 10.0))
    assert d.limits is DEFAULT_LIMITS
    Demonstration(np.zeros((601, 1)), rate_hz=1.0)  # exactly 600 s
    Demonstration(np.zeros((2, 1)), rate_hz=10000.0)
    with pytest.raises(DatabaseError, match="duration"):
        Demonstration(np.zeros((602, 1)), rate_hz=1.0)


def test_hoap3_motions_at_the_joint_limits_pass():
    robot = HOAP3()
    lo, hi = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    q = np.linspace(lo, hi, 145)  # 1.2 s at 120 Hz across the whole joint range
    d = Demonstration(
        q, rate_hz=120.0, joint_names=robot.joint_names, endpoint=robot.forward_kinematics(hi)
    )
    assert d.n_samples == 145


def test_limits_are_configurable_and_validated():
    tight = PlausibilityLimits(max_abs_joint_rad=1.0)
    with pytest.raises(DatabaseError, match="1 rad"):
        Demonstration(np.full((3, 1), 1.5), limits=tight)
    wide = PlausibilityLimits(max_abs_joint_rad=100.0, max_duration_s=3600.0)
    d = Demonstration(np.full((3, 1), 50.0), limits=wide)
    assert d.limits is wide
    # replace() keeps the record's own limits
    assert replace(d, metadata={"a": 1}).limits is wide
    for bad in ({"max_rate_hz": -1.0}, {"min_rate_hz": 50.0, "max_rate_hz": 10.0}, {"x": 1}):
        with pytest.raises((DatabaseError, TypeError)):
            PlausibilityLimits(**bad)
    with pytest.raises(DatabaseError, match="finite"):
        PlausibilityLimits(max_duration_s=float("inf"))
    with pytest.raises(DatabaseError, match="PlausibilityLimits"):
        Demonstration(np.zeros((3, 1)), limits={"max_abs_joint_rad": 1.0})


def _csv_lines(tmp_path: Path, demos) -> tuple[Path, list[str]]:
    path = tmp_path / "moves.csv"
    write_csv(demos, path)
    return path, path.read_text().splitlines()


def test_csv_reader_names_file_line_column_of_an_implausible_angle(tmp_path):
    path, lines = _csv_lines(tmp_path, [make_demo(1), make_demo(2)])
    fields = lines[2 + 25 + 3].split(",")  # demo 2, sample 3 -> file line 31
    fields[2 + 3] = "95.0"  # elbow in degrees
    lines[2 + 25 + 3] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatabaseError) as info:
        read_csv(path)
    text = str(info.value)
    for word in (str(path), "line 31", "elbow_rad", "demo_id 2", "sample 3", "95.0 rad"):
        assert word in text
    wide = PlausibilityLimits(max_abs_joint_rad=100.0)
    assert read_csv(path, limits=wide)[1].positions[3, 3] == 95.0
    assert read_movements(path, limits=wide)[1].positions[3, 3] == 95.0


@pytest.mark.parametrize(
    ("column", "value", "words"),
    [
        ("rate_hz", "50000", ["rate_hz", "50000.0 Hz"]),
        ("endpoint_z_m", "120.0", ["endpoint z", "120.0 m"]),
        ("camera_endpoint_x_m", "-40", ["camera_endpoint x"]),
    ],
)
def test_csv_reader_names_file_and_demo_of_implausible_rate_or_endpoint(
    tmp_path, column, value, words
):
    demo = make_demo(3, camera_endpoint=(0.1, 0.1, 0.1))
    path, lines = _csv_lines(tmp_path, [demo])
    header = lines[1].split(",")
    k = header.index(column)
    rows = [line.split(",") for line in lines[2:]]
    for row in rows:
        row[k] = value
    if column == "rate_hz":  # keep the times consistent with the new rate
        for i, row in enumerate(rows):
            row[1] = repr(i / float(value))
    path.write_text("\n".join(lines[:2] + [",".join(r) for r in rows]) + "\n")
    with pytest.raises(DatabaseError) as info:
        read_csv(path)
    for word in (str(path), "demo_id 1", "line 3", *words):
        assert word in str(info.value)


def test_npz_reader_names_file_demonstration_and_field(tmp_path):
    path = tmp_path / "moves.npz"
    write_npz([make_demo(1), make_demo(2)], path)
    arrays = dict(np.load(path, allow_pickle=False))
    arrays["positions"] = arrays["positions"].copy()
    arrays["positions"][25 + 4, 1] = 40.0  # demonstration 1, sample 4
    np.savez(path, **arrays)
    with pytest.raises(DatabaseError) as info:
        read_npz(path)
    for word in (str(path), "demonstration 1", "sample 4", "shoulder_roll", "40.0 rad"):
        assert word in str(info.value)
    arrays["positions"][25 + 4, 1] = 0.0
    arrays["rate_hz"] = np.array([120.0, 0.1])
    np.savez(path, **arrays)
    with pytest.raises(DatabaseError, match=r"demonstration 1 .*rate_hz"):
        read_npz(path)
    assert len(read_npz(path, limits=PlausibilityLimits(min_rate_hz=0.01))) == 2


def test_import_from_and_reading_apply_the_limits(tmp_path):
    src = tmp_path / "big.csv"
    wide = PlausibilityLimits(max_abs_joint_rad=50.0)
    write_csv([Demonstration(np.full((4, 4), 20.0), joint_names=NAMES, limits=wide)], src)
    with MovementDatabase(tmp_path / "d.sqlite") as db:
        with pytest.raises(DatabaseError, match=r"big\.csv.*20\.0 rad"):
            db.import_from(src)
        assert len(db) == 0
        ids = db.import_from(src, limits=wide)
        assert len(ids) == 1
        # a row beyond the database's own limits is reported when read, naming the id
        with pytest.raises(DatabaseError, match=r"id 1\).*20.0 rad.*max_abs_joint_rad"):
            db.get(1)
    with MovementDatabase.open(tmp_path / "d.sqlite", limits=wide) as db:
        assert db.limits is wide
        assert db.get(1).positions[0, 0] == 20.0


# --------------------------------------------------------------------------- 2. integrity


def _flip_bit(value: float) -> float:
    (bits,) = struct.unpack("<q", struct.pack("<d", value))
    return struct.unpack("<d", struct.pack("<q", bits ^ (1 << 40)))[0]


@pytest.mark.parametrize(
    ("column", "new_value"),
    [
        ("endpoint_x", "flip"),
        ("camera_y", "flip"),
        ("rate_hz", 121.0),
        ("duration_s", 7.0),
        ("joint_names", '["a", "b", "c", "d"]'),
        ("metadata", '{"seed": 99}'),
        ("created_utc", "2020-01-01T00:00:00.000Z"),
        ("content_hash", "0" * 64),
        ("row_checksum", "f" * 64),
    ],
)
def test_any_changed_field_fails_get_integrity_check_and_export(tmp_path, column, new_value):
    path = tmp_path / "d.sqlite"
    with MovementDatabase(path) as db:
        db.add_many([make_demo(1), make_demo(2, camera_endpoint=(0.1, 0.2, 0.3))])
    if new_value == "flip":
        conn = sqlite3.connect(path)
        old = conn.execute(f"SELECT {column} FROM demonstrations WHERE id = 2").fetchone()[0]
        conn.close()
        new_value = _flip_bit(old)
    _sql(path, f"UPDATE demonstrations SET {column} = ? WHERE id = 2", (new_value,))
    with MovementDatabase.open(path) as db:
        assert db.get(1).id == 1  # the healthy row still reads
        for action in (
            lambda: db.get(2),
            db.integrity_check,
            db.all,
            lambda: db.export(tmp_path / "out.csv"),
        ):
            with pytest.raises(DatabaseError, match=r"corrupted row \(id 2\).*checksum"):
                action()
    assert not (tmp_path / "out.csv").exists()


def test_updates_reseal_the_row_and_refuse_to_seal_damage(tmp_path):
    path = tmp_path / "d.sqlite"
    with MovementDatabase(path) as db:
        db.add_many([make_demo(1), make_demo(2)])
        db.set_camera_endpoint(1, (0.1, 0.2, 0.3))
        db.set_camera_endpoints({2: (0.0, 0.1, 0.2)})
        db.update_metadata(2, {"checked": True})
        db.integrity_check()
        assert db.get(2).metadata == {"seed": 2, "checked": True}
    _sql(path, "UPDATE demonstrations SET endpoint_z = 0.25 WHERE id = 2")
    with MovementDatabase.open(path) as db:
        for action in (
            lambda: db.update_metadata(2, {"x": 1}),
            lambda: db.set_camera_endpoint(2, None),
            lambda: db.set_camera_endpoints({1: None, 2: None}),
        ):
            with pytest.raises(DatabaseError, match=r"id 2\).*checksum"):
                action()
        assert db.get(1).camera_endpoint is not None  # the batch was rolled back
        with pytest.raises(DatabaseError, match="id 2"):
            db.get(2)


# --- version-1 files, as gpdmp 0.x wrote them


def test_version_1_file_reads_read_only_then_migrates_on_first_write(tmp_path):
    path = tmp_path / "old.sqlite"
    demos = [make_demo(i) for i in range(1, 5)]
    make_v1_file(path, demos, delete_last=True)  # ids 1..3, sequence at 4
    before = _files(tmp_path)
    with MovementDatabase.open(path, readonly=True) as db:
        assert db.schema_version == 1 and db.info().schema_version == 1
        assert [d.metadata["seed"] for d in db.all()] == [1, 2, 3]
        db.integrity_check()
    with MovementDatabase.open(path) as db:  # a read-write open that only reads
        assert len(db.list()) == 3 and db.schema_version == 1
    assert _files(tmp_path)["old.sqlite"] == before["old.sqlite"]
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == 1
    conn.close()

    with MovementDatabase.open(path) as db:
        new = db.add_many([demos[0], make_demo(9)])  # demos[0] is already stored (id 1)
        assert new == [5] and new.duplicates == ((0, 1),)  # the deleted id 4 is not reused
        assert db.schema_version == SCHEMA_VERSION == 3
        db.integrity_check()
        for old, back in zip(demos[:3], db.all(), strict=False):
            np.testing.assert_array_equal(old.positions, back.positions)
    conn = sqlite3.connect(path)
    hashes = [r[0] for r in conn.execute("SELECT content_hash FROM demonstrations ORDER BY id")]
    assert hashes[:3] == [d.content_hash for d in demos[:3]]
    assert conn.execute("SELECT value FROM meta WHERE key = 'migrated_from_schema'").fetchone()
    conn.close()
    # the migrated rows are sealed: a changed endpoint is now caught
    _sql(path, "UPDATE demonstrations SET endpoint_x = 0.5 WHERE id = 2")
    with MovementDatabase.open(path) as db, pytest.raises(DatabaseError, match="id 2"):
        db.get(2)


def test_migration_refuses_a_damaged_version_1_row_and_changes_nothing(tmp_path):
    path = tmp_path / "old.sqlite"
    make_v1_file(path, [make_demo(1), make_demo(2)])
    _sql(path, "UPDATE demonstrations SET crc32 = crc32 + 1 WHERE id = 2")
    with MovementDatabase.open(path) as db:
        with pytest.raises(DatabaseError, match=r"upgrade.*id 2\).*CRC-32"):
            db.add(make_demo(3))
        with pytest.raises(DatabaseError, match="id 2"):
            db.upgrade()
        assert db.schema_version == 1 and db.ids() == [1, 2]
        assert db.get(1).metadata == {"seed": 1}


def test_upgrade_explicitly(tmp_path):
    path = tmp_path / "old.sqlite"
    make_v1_file(path, [make_demo(1)])
    with MovementDatabase.open(path) as db:
        assert db.upgrade() == 3
        db.integrity_check()
        assert db.upgrade() == 3  # idempotent


def make_v2_file(path: Path, demos) -> None:
    """A schema-version-2 database as gpdmp wrote it before robots and tasks (schema 3)."""
    make_v1_file(path, demos)
    conn = sqlite3.connect(path, isolation_level=None)
    for statement in m._MIGRATE_1_TO_2:
        conn.execute(statement)
    cols = m._V2_COLUMNS
    for values in conn.execute(f"{m._select(2)} ORDER BY id").fetchall():
        row = dict(zip(cols, values, strict=True))
        row["content_hash"] = m._decode_row("", row, 1, m._NO_LIMITS).content_hash
        conn.execute(
            "UPDATE demonstrations SET content_hash = ?, row_checksum = ? WHERE id = ?",
            (row["content_hash"], m._row_checksum(row, 2), row["id"]),
        )
    conn.execute("PRAGMA user_version = 2")
    conn.close()


def test_version_2_file_reads_then_migrates_to_3_with_labels_from_metadata(tmp_path):
    path = tmp_path / "v2.sqlite"
    make_v2_file(path, [make_demo(i) for i in range(1, 4)])
    _sql(
        path,
        """UPDATE demonstrations SET metadata = '{"robot": "hoap3", "seed": 2}' WHERE id = 2""",
    )
    conn = sqlite3.connect(path)  # reseal the edited row as version 2 did
    row = dict(
        zip(m._V2_COLUMNS, conn.execute(f"{m._select(2)} WHERE id = 2").fetchone(), strict=True)
    )
    conn.execute(
        "UPDATE demonstrations SET row_checksum = ? WHERE id = 2", (m._row_checksum(row, 2),)
    )
    conn.commit()
    conn.close()
    with MovementDatabase.open(path, readonly=True) as db:
        assert db.schema_version == 2
        db.integrity_check()  # version-2 checksums verified
        assert [d.robot for d in db.all()] == [None, None, None]
        assert db.select(robot="hoap3") == [] and db.select(robot="") == [1, 2, 3]
        assert db.info().groups[0].count == 3
    with MovementDatabase.open(path) as db:
        db.add(make_demo(7, robot="panda", task="reach"))
        assert db.schema_version == SCHEMA_VERSION == 3
        db.integrity_check()
        assert [d.robot for d in db.all()] == [None, "hoap3", None, "panda"]
        assert db.select(robot="panda", task="reach") == [4]
    conn = sqlite3.connect(path)
    assert conn.execute("SELECT value FROM meta WHERE key = 'migrated_from_schema'").fetchone() == (
        "2",
    )
    conn.close()
    _sql(path, "UPDATE demonstrations SET task = 'other' WHERE id = 4")
    with MovementDatabase.open(path) as db, pytest.raises(DatabaseError, match="id 4"):
        db.get(4)


def test_migration_refuses_a_damaged_version_2_row(tmp_path):
    path = tmp_path / "v2.sqlite"
    make_v2_file(path, [make_demo(1), make_demo(2)])
    _sql(path, "UPDATE demonstrations SET endpoint_x = 0.25 WHERE id = 2")  # checksum now wrong
    with MovementDatabase.open(path) as db:
        with pytest.raises(DatabaseError, match=r"upgrade.*id 2\).*checksum"):
            db.add(make_demo(3))
        assert db.schema_version == 2 and db.ids() == [1, 2]


def test_delete_many_is_one_transaction(tmp_path):
    with MovementDatabase(tmp_path / "d.sqlite") as db:
        db.add_many([make_demo(i) for i in range(1, 6)])
        with pytest.raises(DatabaseError, match="id 9; nothing was deleted"):
            db.delete_many([2, 9])
        assert db.ids() == [1, 2, 3, 4, 5]
        assert db.delete_many([2, 4, 2]) == 2 and db.ids() == [1, 3, 5]
        assert [d.id for d in db.get_many([5, 1])] == [5, 1]


# --------------------------------------------------------------------------- 3. types


def test_new_files_are_strict_tables(tmp_path):
    path = tmp_path / "d.sqlite"
    with MovementDatabase(path) as db:
        db.add(make_demo(1))
    conn = sqlite3.connect(path)
    with pytest.raises(sqlite3.Error, match="cannot store TEXT value in REAL column"):
        conn.execute("UPDATE demonstrations SET rate_hz = 'abc' WHERE id = 1")
    conn.close()


@pytest.mark.parametrize("migrated", [False, True])
@pytest.mark.parametrize(
    ("column", "value", "expected"),
    [
        ("rate_hz", "abc", "REAL"),
        ("endpoint_x", "north", "REAL"),
        ("n_joints", "four", "INTEGER"),
        ("n_samples", 2.5, "INTEGER"),
        ("duration_s", b"\x00", "REAL"),
        ("metadata", b'{"seed": 2}', "TEXT"),
        ("endpoint_y", None, "partly missing"),
    ],
)
def test_text_in_number_columns_is_an_error_naming_id_and_column(
    tmp_path, migrated, column, value, expected
):
    path = tmp_path / "old.sqlite"  # version-1 tables (also after migration) are not STRICT
    make_v1_file(path, [make_demo(1), make_demo(2)])
    if migrated:
        with MovementDatabase.open(path) as db:
            db.upgrade()
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA ignore_check_constraints = ON")
    conn.execute(f"UPDATE demonstrations SET {column} = ? WHERE id = 2", (value,))
    conn.commit()
    conn.close()
    pattern = rf"corrupted row \(id 2\): column {column} holds .*expected {expected}"
    if value is None:
        # (a sealed row may report its failed checksum first; either way it names the id)
        pattern = r"corrupted row \(id 2\): (endpoint is partly missing|the row fails its checksum)"
    with MovementDatabase.open(path, readonly=True) as db:
        assert db.get(1).id == 1
        for action in (db.list, db.info, lambda: db.get(2), db.all, db.integrity_check):
            with pytest.raises(DatabaseError, match=pattern):
                action()


# --------------------------------------------------------------------------- 4. read-only


def test_readonly_open_reads_and_refuses_every_write(tmp_path):
    path = tmp_path / "d.sqlite"
    with MovementDatabase(path) as db:
        db.add_many([make_demo(1), make_demo(2)])
    before = _files(tmp_path)
    with MovementDatabase.open(path, readonly=True) as db:
        assert db.readonly and "read-only" in repr(db)
        assert len(db.list()) == 2 and db.info().count == 2 and len(db.all()) == 2
        assert db.get(2).metadata == {"seed": 2}
        out = tmp_path.parent / f"{tmp_path.name}-export.npz"
        assert db.export(out) == 2
        assert len(read_npz(out)) == 2
        for action in (
            lambda: db.add(make_demo(3)),
            lambda: db.add_many([make_demo(3)]),
            lambda: db.delete(1),
            lambda: db.set_camera_endpoint(1, (0.0, 0.0, 0.0)),
            lambda: db.set_camera_endpoints({1: None}),
            lambda: db.update_metadata(1, {"a": 1}),
            lambda: db.import_from(out),
            db.upgrade,
        ):
            with pytest.raises(DatabaseError, match="read-only"):
                action()
    after = _files(tmp_path)  # SQLite's reader may add an empty log and its index, no more
    assert after["d.sqlite"] == before["d.sqlite"]
    assert after.get("d.sqlite-wal", b"") == b""
    assert set(after) <= {"d.sqlite", "d.sqlite-wal", "d.sqlite-shm"}


def test_unwritable_file_or_folder_opens_read_only_automatically(tmp_path, monkeypatch):
    path = tmp_path / "d.sqlite"
    with MovementDatabase(path) as db:
        db.add(make_demo(1))
    real_access = os.access

    def no_write(p, mode, *args, **kwargs):
        return False if mode & os.W_OK else real_access(p, mode, *args, **kwargs)

    monkeypatch.setattr(os, "access", no_write)
    with MovementDatabase(path) as db:  # even the "create" constructor
        assert db.readonly
        assert db.get(1).metadata == {"seed": 1}
        with pytest.raises(DatabaseError, match="read-only"):
            db.add(make_demo(2))
    with MovementDatabase.open(path, readonly=False) as db:  # an explicit choice wins
        assert not db.readonly


def test_readonly_folder_without_wal_index_falls_back_to_immutable(tmp_path, monkeypatch):
    """Simulate SQLite failing to open the WAL index (read-only folder, no -shm file)."""
    path = tmp_path / "d.sqlite"
    with MovementDatabase(path) as db:
        db.add(make_demo(1))
    assert not (tmp_path / "d.sqlite-wal").exists()  # cleanly closed: no log left
    header = MovementDatabase._header
    calls = []

    def failing_header(conn):
        calls.append(1)
        if len(calls) == 1:
            raise sqlite3.OperationalError("unable to open database file")
        return header(conn)

    monkeypatch.setattr(MovementDatabase, "_header", staticmethod(failing_header))
    with MovementDatabase.open(path, readonly=True) as db:
        assert db._immutable and db.get(1).metadata == {"seed": 1}
    # with a non-empty log, immutable would miss committed data: refuse instead
    calls.clear()
    (tmp_path / "d.sqlite-wal").write_bytes(b"x" * 100)
    with pytest.raises(DatabaseError, match="unable to open"):
        MovementDatabase.open(path, readonly=True)


# --------------------------------------------------------------------------- 5. readers never write


@pytest.mark.parametrize("how", ["open", "readonly", "constructor-readonly"])
def test_opening_for_reading_never_creates_a_file_or_schema(tmp_path, how):
    opener = {
        "open": lambda p: MovementDatabase.open(p),
        "readonly": lambda p: MovementDatabase.open(p, readonly=True),
        "constructor-readonly": lambda p: MovementDatabase(p, readonly=True),
    }[how]
    missing = tmp_path / "missing.sqlite"
    with pytest.raises(DatabaseError, match="no database at"):
        opener(missing)
    empty = tmp_path / "empty.sqlite"
    empty.touch()
    with pytest.raises(DatabaseError, match="empty file"):
        opener(empty)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.sqlite"]
    assert empty.stat().st_size == 0


def test_read_movements_of_a_database_opens_it_read_only(tmp_path, monkeypatch):
    path = tmp_path / "old.sqlite"
    make_v1_file(path, [make_demo(1)])
    seen = []
    original = MovementDatabase.__init__

    def spy(self, *args, **kwargs):
        seen.append(kwargs.get("readonly"))
        original(self, *args, **kwargs)

    monkeypatch.setattr(MovementDatabase, "__init__", spy)
    assert len(read_movements(path)) == 1
    assert seen == [True]
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == 1  # not migrated
    conn.close()


# --------------------------------------------------------------------------- 6. export onto itself


def test_export_refuses_to_overwrite_its_own_database(tmp_path):
    path = tmp_path / "moves.csv"  # a database that happens to have an export suffix
    with MovementDatabase(path) as db:
        db.add_many([make_demo(1), make_demo(2)])
    os.link(path, tmp_path / "hardlink.npz")
    os.symlink(path, tmp_path / "symlink.csv")
    before = path.read_bytes()
    with MovementDatabase.open(path) as db:
        for target in (
            path,
            tmp_path / "." / "moves.csv",
            tmp_path / "hardlink.npz",
            tmp_path / "symlink.csv",
            Path(str(path) + "-wal"),
            Path(str(path) + "-shm"),
        ):
            with pytest.raises(DatabaseError, match="is the database file"):
                db.export(target)
        with pytest.raises(DatabaseError, match="into itself"):
            db.import_from(tmp_path / "hardlink.npz")
        assert len(db) == 2
        db.integrity_check()
    assert path.read_bytes() == before


# --------------------------------------------------------------------------- 7. duplicates


def test_content_hash_ignores_id_and_metadata_but_not_content():
    a = make_demo(1)
    assert replace(a, metadata={"other": True}, id=7).content_hash == a.content_hash
    assert replace(a, camera_endpoint=(0.0, 0.0, 0.0)).content_hash != a.content_hash
    assert replace(a, rate_hz=100.0).content_hash != a.content_hash
    assert replace(a, joint_names=("a", "b", "c", "d")).content_hash != a.content_hash
    assert replace(a, endpoint=None).content_hash != a.content_hash
    q = a.positions.copy()
    q[3, 2] = np.nextafter(q[3, 2], 1.0)
    assert replace(a, positions=q).content_hash != a.content_hash


def test_add_and_add_many_skip_duplicates(tmp_path):
    with MovementDatabase(tmp_path / "d.sqlite") as db:
        assert db.add(make_demo(1)) == 1
        assert db.add(replace(make_demo(1), metadata={"again": 1})) == 1  # the stored one
        result = db.add_many([make_demo(2), make_demo(1), make_demo(3), make_demo(2)])
        assert isinstance(result, AddResult) and isinstance(result, list)
        assert result == [2, 3] and result.ids == [2, 3] and result[0] == 2
        assert result.skipped_duplicates == 2 and result.duplicates == ((1, 1), (3, 2))
        assert "skipped_duplicates=2" in repr(result)
        assert len(db) == 3
        forced = db.add_many([make_demo(1), make_demo(1)], allow_duplicates=True)
        assert forced == [4, 5] and forced.skipped_duplicates == 0
        assert db.add(make_demo(2), allow_duplicates=True) == 6
        assert db.add_many([]) == [] and db.add_many([]).skipped_duplicates == 0
        conn = sqlite3.connect(tmp_path / "d.sqlite")
        plan = conn.execute(
            "EXPLAIN QUERY PLAN SELECT id FROM demonstrations WHERE content_hash = 'x'"
        ).fetchall()
        conn.close()
        assert "demonstrations_content_hash" in str(plan)


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".sqlite"])
def test_importing_the_same_file_twice_adds_nothing_the_second_time(tmp_path, suffix):
    src = tmp_path / f"src{suffix}"
    demos = [make_demo(i) for i in range(5)]
    if suffix == ".sqlite":
        with MovementDatabase(src) as other:
            other.add_many(demos)
    else:
        m.write_movements(demos, src)
    with MovementDatabase(tmp_path / "d.sqlite") as db:
        first = db.import_from(src)
        assert first == [1, 2, 3, 4, 5] and first.skipped_duplicates == 0
        second = db.import_from(src)
        assert second == [] and second.skipped_duplicates == 5
        assert [d for _, d in second.duplicates] == [1, 2, 3, 4, 5]
        assert len(db) == 5
        third = db.import_from(src, allow_duplicates=True)
        assert len(third) == 5 and len(db) == 10


def test_concurrent_writers_store_one_copy(tmp_path):
    path = tmp_path / "d.sqlite"
    demos = [make_demo(i) for i in range(12)]
    with MovementDatabase(path) as db:
        barrier = threading.Barrier(4)
        errors = []

        def work(k):
            try:
                barrier.wait()
                db.add_many(demos[k:] + demos[:k])
            except Exception as exc:  # pragma: no cover - reported below
                errors.append(exc)

        threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert not errors
        assert len(db) == 12
        db.integrity_check()


# --------------------------------------------------------------------------- 8. CSV details


def test_csv_with_a_utf8_bom_is_read(tmp_path):
    path = tmp_path / "excel.csv"
    write_csv([make_demo(1)], path)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    back = read_csv(path)
    np.testing.assert_array_equal(back[0].positions, make_demo(1).positions)


@pytest.mark.parametrize("bad", ["nan", "inf", "-Infinity"])
def test_csv_non_finite_values_name_file_line_and_column(tmp_path, bad):
    path, lines = _csv_lines(tmp_path, [make_demo(1)])
    fields = lines[6].split(",")  # file line 7
    fields[4] = bad  # shoulder_yaw_rad
    lines[6] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatabaseError) as info:
        read_csv(path)
    text = str(info.value)
    assert str(path) in text and "line 7" in text and "shoulder_yaw_rad" in text
    assert "not finite" in text


# --------------------------------------------------------------------------- 9. export writer


def test_export_writes_through_the_shared_atomic_writer(tmp_path, db_path=None):
    import gpdmp.learning.database.fileio as m  # where the file writers find atomic_write

    assert m.atomic_write is gpdmp._io.atomic_write
    path = tmp_path / "d.sqlite"
    with MovementDatabase(path) as db:
        db.add(make_demo(1))
        out = tmp_path / "out.npz"
        calls = []
        real = gpdmp._io.atomic_write

        def spy(*args, **kwargs):
            calls.append(args[0])
            return real(*args, **kwargs)

        m.atomic_write = spy
        try:
            db.export(out)
        finally:
            m.atomic_write = real
        assert calls == [out]
        assert sorted(p.name for p in tmp_path.iterdir() if "out" in p.name) == ["out.npz"]
