"""The movement database: records, SQLite storage, crash safety, concurrency, files, CLI."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import threading
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import gpdmp
from gpdmp.apps.cli import main
from gpdmp.errors import DatabaseError, GpdmpError
from gpdmp.learning.database import (
    SCHEMA_VERSION,
    Demonstration,
    MovementDatabase,
    read_csv,
    read_movements,
    read_npz,
    write_csv,
    write_npz,
)

NAMES = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow")


def make_demo(seed: int, n: int | None = None, **kwargs) -> Demonstration:
    """A deterministic demonstration whose content is a function of ``seed``."""
    rng = np.random.default_rng(seed)
    n = n if n is not None else 20 + seed % 7
    kwargs.setdefault("joint_names", NAMES)
    kwargs.setdefault("endpoint", rng.uniform(-0.3, 0.3, 3))
    kwargs.setdefault("metadata", {"seed": seed})
    return Demonstration(rng.normal(0.0, 0.5, (n, 4)), **kwargs)


def assert_same(a: Demonstration, b: Demonstration) -> None:
    assert a.positions.dtype == b.positions.dtype == np.float64
    np.testing.assert_array_equal(a.positions, b.positions)  # bit-exact
    assert a.rate_hz == b.rate_hz
    assert a.joint_names == b.joint_names
    for x, y in ((a.endpoint, b.endpoint), (a.camera_endpoint, b.camera_endpoint)):
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)
    assert a.metadata == b.metadata


@pytest.fixture
def db(tmp_path: Path):
    with MovementDatabase(tmp_path / "demos.sqlite") as database:
        yield database


# --------------------------------------------------------------------------- Demonstration


def test_demonstration_derived_values_and_copy():
    q = np.zeros((121, 2))
    d = Demonstration(q, rate_hz=120.0)
    assert d.n_samples == 121 and d.n_joints == 2
    assert d.duration == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(d.times, np.arange(121) / 120.0, rtol=0, atol=0)
    assert d.joint_names == ("joint_0", "joint_1")
    assert d.endpoint is None and d.camera_endpoint is None and d.metadata == {}
    q[0, 0] = 5.0  # the record owns a copy ...
    assert d.positions[0, 0] == 0.0
    with pytest.raises(ValueError):  # ... that is read-only
        d.positions[0, 0] = 1.0
    assert Demonstration(q, rate_hz=50).duration == pytest.approx(120 / 50)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"positions": np.zeros(10)}, "shape (T, D)"),
        ({"positions": np.zeros((1, 4))}, "at least 2 samples"),
        ({"positions": np.zeros((5, 0))}, "at least one joint"),
        ({"positions": [[0.0, np.nan]] * 3}, "sample 0, joint 1"),
        ({"positions": [["a", "b"]] * 3}, "numbers"),
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"rate_hz": -120.0}, "rate_hz"),
        ({"rate_hz": float("inf")}, "rate_hz"),
        ({"rate_hz": True}, "rate_hz"),
        ({"joint_names": ("a", "b")}, "2 names but positions have 4"),
        ({"joint_names": ("a", "a", "b", "c")}, "unique"),
        ({"joint_names": "abcd"}, "not one string"),
        ({"joint_names": ("a", "", "b", "c")}, "non-empty"),
        ({"joint_names": ("a", "time_s", "b", "c")}, "reserved"),
        ({"endpoint": (0.1, 0.2)}, "shape (3,)"),
        ({"endpoint": (0.1, np.inf, 0.2)}, "finite"),
        ({"camera_endpoint": "xyz"}, "camera_endpoint"),
        ({"metadata": {"a": {1, 2}}}, "JSON"),
        ({"metadata": {"a": float("nan")}}, "JSON"),
        ({"metadata": {1: "a"}}, "keys must be strings"),
        ({"metadata": [1, 2]}, "dict"),
        ({"id": 0}, "positive"),
        ({"id": True}, "integer"),
    ],
)
def test_demonstration_rejects_bad_input(kwargs, message):
    args = {"positions": np.zeros((5, 4)), **kwargs}
    with pytest.raises(DatabaseError, match=None) as info:
        Demonstration(args.pop("positions"), **args)
    assert message in str(info.value)
    assert isinstance(info.value, GpdmpError) and isinstance(info.value, ValueError)


def test_public_names_are_exported_lazily():
    assert gpdmp.MovementDatabase is MovementDatabase
    assert gpdmp.Demonstration is Demonstration


# --------------------------------------------------------------------------- storage


def test_add_get_round_trip_is_exact(db):
    demo = make_demo(1, camera_endpoint=(0.1, -0.2, 0.3), metadata={"t": (1, 2), "s": "é"})
    ident = db.add(demo)
    back = db.get(ident)
    assert back.id == ident == 1
    assert_same(back, demo)
    assert back.metadata == {"t": [1, 2], "s": "é"} == demo.metadata  # JSON: tuples -> lists
    assert len(db) == 1 and ident in db and 2 not in db and "x" not in db


def test_ids_are_increasing_and_never_reused(db):
    ids = db.add_many(make_demo(s) for s in range(5))
    assert ids == [1, 2, 3, 4, 5]
    db.delete(5)
    db.delete(2)
    assert db.ids() == [1, 3, 4]
    assert db.add(make_demo(9)) == 6  # AUTOINCREMENT: 5 is not handed out again
    with pytest.raises(DatabaseError, match="no demonstration with id 2"):
        db.delete(2)
    with pytest.raises(DatabaseError, match="no demonstration with id 42"):
        db.get(42)
    assert db.add_many([]) == []


def test_list_summaries_iteration_and_all(db):
    demos = [make_demo(s, rate_hz=100.0 + s) for s in range(4)]
    db.add_many(demos)
    summaries = db.list()
    assert [s.id for s in summaries] == [1, 2, 3, 4]
    for s, d in zip(summaries, demos, strict=True):
        assert s.n_samples == d.n_samples and s.n_joints == 4
        assert s.duration == pytest.approx(d.duration) and s.rate_hz == d.rate_hz
        assert s.endpoint == tuple(d.endpoint) and s.camera_endpoint is None
        assert s.metadata == d.metadata and s.joint_names == NAMES
    assert [s.id for s in db.list(limit=2)] == [1, 2]
    assert [s.id for s in db] == [1, 2, 3, 4]
    for back, d in zip(db.all(), demos, strict=True):
        assert_same(back, d)
    with pytest.raises(DatabaseError, match="limit"):
        db.list(limit=-1)


def test_query_by_metadata_is_type_exact(db):
    metas = [
        {"source": "teach", "row": 1, "ok": True, "plate distance": 0.2, "note": None},
        {"source": "teach", "row": 2, "ok": False, "plate distance": 0.25},
        {"source": "reach", "row": 1, "ok": 1, "plate distance": 0.2},
    ]
    db.add_many(make_demo(i, metadata=m) for i, m in enumerate(metas))
    assert db.ids(source="teach") == [1, 2]
    assert db.ids(source="teach", row=2) == [2]
    assert db.ids(ok=True) == [1]  # the integer 1 of demo 3 is not True
    assert db.ids(ok=1) == [3]
    assert db.ids(ok=False) == [2]
    assert db.ids({"plate distance": 0.2}) == [1, 3]
    assert db.ids(note=None) == [1]  # JSON null, not a missing key
    assert db.ids(source="nobody") == []
    assert [d.id for d in db.query(source="reach")] == [3]
    assert_same(db.query(row=2)[0], make_demo(1, metadata=metas[1]))
    assert [s.id for s in db.list(source="teach", limit=1)] == [1]
    with pytest.raises(DatabaseError, match="values must be"):
        db.query(row=[1])
    with pytest.raises(DatabaseError, match="bad metadata key"):
        db.query({'a"b': 1})


def test_set_camera_endpoint_and_update_metadata(db):
    ident = db.add(make_demo(3))
    db.set_camera_endpoint(ident, (0.11, -0.05, 0.02))
    np.testing.assert_array_equal(db.get(ident).camera_endpoint, [0.11, -0.05, 0.02])
    with pytest.raises(DatabaseError, match="camera_endpoint"):
        db.set_camera_endpoint(ident, (0.1, np.nan, 0.0))
    np.testing.assert_array_equal(db.get(ident).camera_endpoint, [0.11, -0.05, 0.02])
    with pytest.raises(DatabaseError, match="no demonstration with id 7"):
        db.set_camera_endpoint(7, (0.0, 0.0, 0.0))
    db.set_camera_endpoint(ident, None)
    assert db.get(ident).camera_endpoint is None
    other = db.add(make_demo(4))
    with pytest.raises(DatabaseError, match="no demonstration with id 99; nothing was updated"):
        db.set_camera_endpoints({other: (1.0, 2.0, 3.0), 99: (0.0, 0.0, 0.0)})
    assert db.get(other).camera_endpoint is None  # the whole update was rolled back
    db.set_camera_endpoints({ident: (0.5, 0.5, 0.5), other: (1.0, 2.0, 3.0)})
    np.testing.assert_array_equal(db.get(other).camera_endpoint, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(db.get(ident).camera_endpoint, [0.5, 0.5, 0.5])
    db.set_camera_endpoint(ident, None)
    assert db.update_metadata(ident, {"seen": True}) == {"seed": 3, "seen": True}
    assert db.get(ident).metadata == {"seed": 3, "seen": True}
    assert db.ids(seen=True) == [ident]


def test_info_aggregates(db):
    assert db.info().count == 0 and db.info().endpoint_min is None
    demos = [make_demo(s) for s in range(6)] + [make_demo(7, endpoint=None)]
    db.add_many(demos)
    db.set_camera_endpoint(2, (0.0, 0.0, 0.0))
    info = db.info()
    ends = np.array([d.endpoint for d in demos[:6]])
    assert info.count == 7 and info.schema_version == SCHEMA_VERSION
    assert info.joint_sets == (NAMES,) and info.rates_hz == (120.0,)
    assert info.duration_range == (
        pytest.approx(min(d.duration for d in demos)),
        pytest.approx(max(d.duration for d in demos)),
    )
    np.testing.assert_array_equal(info.endpoint_min, ends.min(axis=0))
    np.testing.assert_array_equal(info.endpoint_max, ends.max(axis=0))
    assert info.n_with_endpoint == 6 and info.n_with_camera_endpoint == 1


def test_add_many_is_all_or_nothing(db, monkeypatch):
    db.add(make_demo(0))
    with pytest.raises(DatabaseError, match="item 2 is a ndarray"):
        db.add_many([make_demo(1), make_demo(2), np.zeros((3, 4))])
    assert db.ids() == [1]

    # a failure after some rows were inserted inside the transaction rolls all back
    import gpdmp.learning.database.store as module  # where add_many finds _insert_demos

    def insert_then_fail(conn, rows):
        module_insert(conn, rows)
        raise RuntimeError("disk on fire")

    module_insert = module._insert_demos
    monkeypatch.setattr(module, "_insert_demos", insert_then_fail)
    with pytest.raises(RuntimeError, match="disk on fire"):
        db.add_many([make_demo(3), make_demo(4)])
    monkeypatch.undo()
    assert db.ids() == [1]
    assert db.add(make_demo(5)) == 2
    db.integrity_check()


def test_persistence_wal_mode_and_schema_version(tmp_path):
    path = tmp_path / "p.sqlite"
    with MovementDatabase.create(path) as db:
        db.add_many([make_demo(1), make_demo(2)])
        assert db.schema_version == SCHEMA_VERSION
    with MovementDatabase.open(path) as db:
        assert len(db) == 2
        assert_same(db.get(2), make_demo(2))
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    conn.close()
    with pytest.raises(DatabaseError, match="already exists"):
        MovementDatabase.create(path)


def test_closed_database_refuses_work(tmp_path):
    db = MovementDatabase(tmp_path / "c.sqlite")
    db.close()
    db.close()
    with pytest.raises(DatabaseError, match="closed"):
        len(db)


# --------------------------------------------------------------------------- opening files


def test_open_missing_file_does_not_create_it(tmp_path):
    path = tmp_path / "missing.sqlite"
    with pytest.raises(DatabaseError, match="no database at"):
        MovementDatabase.open(path)
    assert not path.exists()
    with pytest.raises(DatabaseError, match="folder"):
        MovementDatabase(tmp_path / "nope" / "x.sqlite")
    with pytest.raises(DatabaseError, match="directory"):
        MovementDatabase(tmp_path)


def test_open_non_database_file_leaves_it_untouched(tmp_path):
    path = tmp_path / "notes.sqlite"
    content = b"these are my notes, not a database\n" * 200
    path.write_bytes(content)
    with pytest.raises(DatabaseError, match="not a usable SQLite database"):
        MovementDatabase(path)
    assert path.read_bytes() == content
    assert not (tmp_path / "notes.sqlite-wal").exists()


def test_open_foreign_sqlite_database_is_refused(tmp_path):
    path = tmp_path / "other.db"
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE t (x)")
    conn.commit()
    conn.close()
    before = path.read_bytes()
    with pytest.raises(DatabaseError, match="not a gpdmp movement database"):
        MovementDatabase(path)
    assert path.read_bytes() == before


def test_open_newer_schema_is_refused(tmp_path):
    path = tmp_path / "future.sqlite"
    with MovementDatabase(path) as db:
        db.add(make_demo(1))
    conn = sqlite3.connect(path)
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.commit()
    conn.close()
    with pytest.raises(DatabaseError, match="newer than this gpdmp"):
        MovementDatabase.open(path)


def test_empty_file_becomes_a_database(tmp_path):
    path = tmp_path / "empty.sqlite"
    path.touch()
    with pytest.raises(DatabaseError, match="empty file"):
        MovementDatabase.open(path)
    with MovementDatabase(path) as db:
        assert db.add(make_demo(1)) == 1


def _tamper(path: Path, sql: str, params=()) -> None:
    conn = sqlite3.connect(path)
    conn.execute(sql, params)
    conn.commit()
    conn.close()


def _reseal_checksum(path: Path, ident: int) -> None:
    """Recompute a row's whole-row checksum as gpdmp would (a deliberate forgery)."""
    import gpdmp.learning.database as m

    conn = sqlite3.connect(path)
    cols = m._V3_COLUMNS
    values = conn.execute(f"{m._select(3)} WHERE id = ?", (ident,)).fetchone()
    row = dict(zip(cols, values, strict=True))
    conn.execute(
        "UPDATE demonstrations SET row_checksum = ? WHERE id = ?", (m._row_checksum(row), ident)
    )
    conn.commit()
    conn.close()


@pytest.mark.parametrize("damage", ["truncate", "flip", "nan-crc", "nan"])
def test_corrupted_rows_raise(tmp_path, damage):
    path = tmp_path / "bad.sqlite"
    with MovementDatabase(path) as db:
        db.add_many([make_demo(1), make_demo(2)])
    conn = sqlite3.connect(path)
    blob = bytearray(
        conn.execute("SELECT positions FROM demonstrations WHERE id = 2").fetchone()[0]
    )
    conn.close()
    if damage == "truncate":
        _tamper(path, "UPDATE demonstrations SET positions = ? WHERE id = 2", (bytes(blob[:-8]),))
        message = "BLOB has"
    elif damage == "flip":
        blob[17] ^= 0x40
        _tamper(path, "UPDATE demonstrations SET positions = ? WHERE id = 2", (bytes(blob),))
        message = "CRC-32"
    elif damage == "nan-crc":  # a NaN with a matching CRC-32: the row checksum catches it
        blob[0:8] = np.array([np.nan], dtype="<f8").tobytes()
        _tamper(
            path,
            "UPDATE demonstrations SET positions = ?, crc32 = ? WHERE id = 2",
            (bytes(blob), zlib.crc32(bytes(blob))),
        )
        message = "fails its checksum"
    else:  # a NaN with matching checksums: caught by the record's validation
        blob[0:8] = np.array([np.nan], dtype="<f8").tobytes()
        _tamper(
            path,
            "UPDATE demonstrations SET positions = ?, crc32 = ? WHERE id = 2",
            (bytes(blob), zlib.crc32(bytes(blob))),
        )
        _reseal_checksum(path, 2)
        message = "finite"
    with MovementDatabase.open(path) as db:
        assert_same(db.get(1), make_demo(1))  # the healthy row is still readable
        with pytest.raises(DatabaseError, match=f"corrupted row \\(id 2\\).*{message}"):
            db.get(2)
        with pytest.raises(DatabaseError, match="corrupted row"):
            db.all()
        with pytest.raises(DatabaseError, match="corrupted row"):
            db.integrity_check()


# --------------------------------------------------------------------------- crash safety

_KILLED_WRITER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    import gpdmp.learning.database as m
    import gpdmp.learning.database.store as store  # where add_many finds _insert_demos

    original = store._insert_demos

    def insert_and_hang(conn, rows):
        ids = original(conn, rows)          # rows are written inside the open transaction
        print("inserted", ids, flush=True)  # tell the test, then wait to be killed
        time.sleep(60)
        return ids

    store._insert_demos = insert_and_hang
    db = m.MovementDatabase.open(sys.argv[1])
    big = m.Demonstration(np.ones((200_000, 4)), rate_hz=1000.0, metadata={"partial": True})  # 6.4 MB
    db.add_many([big, m.Demonstration(np.zeros((3, 4)), metadata={"partial": True})])
    print("committed", flush=True)
    """
)


def test_writer_killed_mid_transaction_leaves_database_intact(tmp_path):
    path = tmp_path / "crash.sqlite"
    with MovementDatabase(path) as db:
        db.add_many([make_demo(1), make_demo(2)])
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("inserted [3, 4]"), (line, proc.stderr.read())
        # the uncommitted 6.4 MB spilled into the write-ahead log ...
        assert (tmp_path / "crash.sqlite-wal").stat().st_size > 1_000_000
        # ... yet a reader meanwhile sees only committed data
        with MovementDatabase.open(path) as reader:
            assert reader.ids() == [1, 2]
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    with MovementDatabase.open(path) as db:
        db.integrity_check()
        assert db.ids() == [1, 2]
        assert db.ids(partial=True) == []
        assert_same(db.get(2), make_demo(2))
        assert db.add(make_demo(3)) == 3  # the killed transaction's ids were never taken


# --------------------------------------------------------------------------- concurrency

_APPENDER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from gpdmp.learning.database import Demonstration, MovementDatabase

    def demo(seed):
        rng = np.random.default_rng(seed)
        return Demonstration(rng.normal(size=(200, 4)), metadata={"seed": seed, "sum": 0.0})

    with MovementDatabase.open(sys.argv[1]) as db:
        print("ready", flush=True)
        sys.stdin.readline()
        for batch in range(40):
            db.add_many([demo(3 * batch + k) for k in range(3)])
            time.sleep(0.005)
    """
)


def _expected_positions(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(200, 4))


def test_reader_sees_only_complete_batches_while_another_process_appends(tmp_path):
    path = tmp_path / "live.sqlite"
    MovementDatabase(path).close()
    proc = subprocess.Popen(
        [sys.executable, "-c", _APPENDER, str(path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    seen_counts = []
    try:
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
        with MovementDatabase.open(path) as reader:
            proc.stdin.write("go\n")
            proc.stdin.flush()
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                done = proc.poll() is not None
                with reader.snapshot():
                    n = len(reader)
                    demos = reader.all()
                assert len(demos) == n
                assert n % 3 == 0, f"saw a half-written batch: {n} demonstrations"
                assert not seen_counts or n >= seen_counts[-1]
                for d in demos:  # every visible demonstration is complete and exact
                    np.testing.assert_array_equal(
                        d.positions, _expected_positions(d.metadata["seed"])
                    )
                assert [d.metadata["seed"] for d in demos] == list(range(n))
                seen_counts.append(n)
                if done:
                    break
        assert proc.wait(timeout=10) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert seen_counts[-1] == 120
    # the reader really overlapped the writer: it saw intermediate states
    assert len({c for c in seen_counts if 0 < c < 120}) >= 2, seen_counts


def test_threads_share_one_database_object(db):
    errors: list[BaseException] = []
    stop = threading.Event()

    def writer():
        try:
            for s in range(30):
                db.add_many([make_demo(2 * s), make_demo(2 * s + 1)])
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)
        finally:
            stop.set()

    def reader():
        try:
            while not stop.is_set():
                demos = db.all()
                assert len(demos) % 2 == 0
                for d in demos:
                    assert_same(d, make_demo(d.metadata["seed"]))
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=writer), threading.Thread(target=reader)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert not errors, errors
    assert len(db) == 60


def test_finished_threads_do_not_leak_connections(db):
    db.add(make_demo(1))
    for _ in range(10):
        t = threading.Thread(target=lambda: db.get(1))
        t.start()
        t.join()
    db.get(1)
    assert len(db._connections) <= 2  # this thread's and at most the last worker's


def test_snapshot_pins_one_state(tmp_path):
    path = tmp_path / "snap.sqlite"
    with MovementDatabase(path) as a, MovementDatabase.open(path) as b:
        a.add(make_demo(1))
        with b.snapshot():
            assert len(b) == 1
            a.add(make_demo(2))  # another connection commits meanwhile
            assert len(b) == 1 and b.ids() == [1]
            with pytest.raises(DatabaseError, match="inside snapshot"):
                b.add(make_demo(3))
        assert len(b) == 2


# --------------------------------------------------------------------------- import / export


def _mixed_demos() -> list[Demonstration]:
    return [
        make_demo(1, camera_endpoint=(0.1, 0.2, 0.3), metadata={"a": [1, {"b": 'c,"d"\n'}]}),
        make_demo(2, endpoint=None, rate_hz=100.0, metadata={}),
        make_demo(3, n=2, rate_hz=7.0),
    ]


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".sqlite"])
def test_export_import_round_trip_is_exact(tmp_path, suffix):
    demos = _mixed_demos()
    with MovementDatabase(tmp_path / "src.sqlite") as src:
        src.add_many(demos)
        out = tmp_path / f"out{suffix}"
        if suffix == ".sqlite":
            out = src.path
        else:
            assert src.export(out) == 3
        with MovementDatabase(tmp_path / "dst.sqlite") as dst:
            dst.add(make_demo(9))
            assert dst.import_from(out) == [2, 3, 4]
            for back, d in zip(dst.all()[1:], demos, strict=True):
                assert_same(back, d)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_export_subset_and_csv_layout(tmp_path, db):
    db.add_many(_mixed_demos())
    assert db.export(tmp_path / "two.csv", ids=[3, 1]) == 2
    lines = (tmp_path / "two.csv").read_text().splitlines()
    assert lines[0] == "# gpdmp-movements-csv 1"
    assert lines[1] == (
        "demo_id,time_s,shoulder_pitch_rad,shoulder_roll_rad,shoulder_yaw_rad,elbow_rad,"
        "endpoint_x_m,endpoint_y_m,endpoint_z_m,camera_endpoint_x_m,camera_endpoint_y_m,"
        "camera_endpoint_z_m,rate_hz,metadata_json"
    )
    assert lines[2].startswith("3,0.0,") and lines[3].startswith("3,0.14285714285714285,")
    back = read_csv(tmp_path / "two.csv")
    assert [d.n_samples for d in back] == [2, db.get(1).n_samples]
    assert_same(back[1], db.get(1))


def test_export_refuses_mixed_joints_and_keeps_old_file(tmp_path, db):
    db.add(make_demo(1))
    db.add(Demonstration(np.zeros((3, 2))))
    out = tmp_path / "keep.csv"
    out.write_text("precious")
    with pytest.raises(DatabaseError, match="different joints"):
        db.export(out)
    assert out.read_text() == "precious"
    with pytest.raises(DatabaseError, match="unknown export format"):
        db.export(tmp_path / "x.json")
    with pytest.raises(DatabaseError, match="no demonstrations"):
        write_npz([], tmp_path / "none.npz")


def _good_csv(tmp_path: Path) -> tuple[Path, list[str]]:
    path = tmp_path / "good.csv"
    write_csv([make_demo(1, n=4), make_demo(2, n=3)], path)
    return path, path.read_text().splitlines()


def _edit(lines: list[str], index: int, column: int, value: str) -> list[str]:
    lines = list(lines)
    fields = lines[index].split(",", 13)
    fields[column] = value
    lines[index] = ",".join(fields)
    return lines


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda ls: ["demo_id,time_s,q_rad", *ls[2:]], "not a gpdmp movement CSV"),
        (lambda ls: ["# gpdmp-movements-csv 2", *ls[1:]], "newer than this gpdmp"),
        (lambda ls: [ls[0], "a,b,c", *ls[2:]], "unexpected header"),
        (lambda ls: _edit(ls, 4, 3, "oops"), "line 5: column shoulder_roll_rad is not a number"),
        (lambda ls: _edit(ls, 7, 2, "nan"), "line 8: column shoulder_pitch_rad is not finite"),
        (lambda ls: [*ls[:5], ls[5] + ",1", *ls[6:]], "line 6 has 15 fields"),
        (lambda ls: _edit(ls, 3, 1, "0.5"), "line 4: time_s 0.5 does not match sample 1"),
        (lambda ls: _edit(ls, 4, 6, "9.0"), "line 5: endpoint or rate_hz differ"),
        (lambda ls: [*ls[:7], ls[3], *ls[7:]], "not contiguous"),
        (lambda ls: ls[:3] + ls[6:], "at least 2 samples"),
        (lambda ls: ls[:2], "no demonstrations"),
    ],
)
def test_import_bad_csv_raises_and_writes_nothing(tmp_path, db, change, message):
    good, lines = _good_csv(tmp_path)
    db.add(make_demo(7))
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(change(lines)) + "\n")
    with pytest.raises(DatabaseError) as info:
        db.import_from(bad)
    assert message in str(info.value)
    assert db.ids() == [1]
    assert db.import_from(good) == [2, 3]  # the untouched file imports fine


def _npz_arrays(tmp_path: Path) -> dict[str, np.ndarray]:
    path = tmp_path / "good.npz"
    write_npz([make_demo(1), make_demo(2, endpoint=None)], path)
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda a: {"x": np.zeros(3)}, "not a gpdmp movement .npz"),
        (lambda a: {**a, "format_version": np.array(2)}, "newer than this gpdmp"),
        (lambda a: {**a, "offsets": a["offsets"][:-1]}, "offsets"),
        (lambda a: {**a, "offsets": a["offsets"] + 1}, "offsets"),
        (lambda a: {**a, "positions": a["positions"][:, :3]}, "positions"),
        (lambda a: {**a, "endpoint_m": a["endpoint_m"][:1]}, "endpoint_m"),
        (
            lambda a: {**a, "positions": np.where(a["positions"] > 1, np.inf, a["positions"])},
            "finite",
        ),
        (lambda a: {**a, "metadata_json": np.array(["{}", "{bad"])}, "demonstration 1"),
        (lambda a: {**a, "metadata_json": np.array([{}, {}], dtype=object)}, "pickle"),
    ],
)
def test_import_bad_npz_raises_and_writes_nothing(tmp_path, db, change, message):
    arrays = change(_npz_arrays(tmp_path))
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    with pytest.raises(DatabaseError) as info:
        db.import_from(bad)
    assert message in str(info.value)
    assert len(db) == 0


def test_import_truncated_or_foreign_files(tmp_path, db):
    path = tmp_path / "good.npz"
    write_npz([make_demo(1)], path)
    data = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(DatabaseError, match="npz"):
        read_npz(tmp_path / "cut.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(DatabaseError):
        read_npz(tmp_path / "text.npz")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(DatabaseError, match=r"not a gpdmp movement CSV|UTF-8"):
        read_csv(tmp_path / "bin.csv")
    (tmp_path / "notes.db").write_text("not sqlite " * 100)
    with pytest.raises(DatabaseError, match="not a usable SQLite"):
        read_movements(tmp_path / "notes.db")
    with pytest.raises(DatabaseError, match="no such file"):
        db.import_from(tmp_path / "absent.csv")
    assert len(db) == 0


# --------------------------------------------------------------------------- CLI


def test_cli_info_list_export_import(tmp_path):
    path = tmp_path / "cli.sqlite"
    with MovementDatabase(path) as db:
        db.add_many([make_demo(s) for s in range(5)])
        db.set_camera_endpoint(1, (0.1, 0.1, 0.1))
    runner = CliRunner()
    result = runner.invoke(main, ["db", "info", "--db", str(path)])
    assert result.exit_code == 0, result.output
    out = result.output
    assert "demonstrations: 5" in out and f"schema version: {SCHEMA_VERSION}" in out
    assert "joints: shoulder_pitch, shoulder_roll, shoulder_yaw, elbow" in out
    assert "rate: 120 Hz" in out and "camera endpoints known: 1 of 5" in out
    assert "endpoint x:" in out

    result = runner.invoke(main, ["db", "list", "--db", str(path), "--limit", "2"])
    assert result.exit_code == 0, result.output
    rows = result.output.splitlines()
    assert rows[1].split()[0] == "1" and rows[2].split()[0] == "2"
    assert '"seed": 1' in rows[2] and "(2 of 5 shown)" in rows[3]

    for suffix in (".csv", ".npz"):
        out_file = tmp_path / f"e{suffix}"
        result = runner.invoke(main, ["db", "export", "--db", str(path), "--out", str(out_file)])
        assert result.exit_code == 0 and "exported 5" in result.output, result.output
        target = tmp_path / f"copy{suffix}.sqlite"
        result = runner.invoke(main, ["db", "import", "--db", str(target), "--in", str(out_file)])
        assert result.exit_code == 0 and "imported 5" in result.output, result.output
        with MovementDatabase.open(target) as copy, MovementDatabase.open(path) as orig:
            for a, b in zip(copy.all(), orig.all(), strict=True):
                assert_same(a, b)


def test_cli_errors_exit_2_with_one_line(tmp_path):
    runner = CliRunner()
    junk = tmp_path / "junk.csv"
    junk.write_text("a,b\n1,2\n")
    good = tmp_path / "good.sqlite"
    with MovementDatabase(good) as db:
        db.add(make_demo(1))
    cases = [
        ["db", "info", "--db", str(tmp_path / "absent.sqlite")],
        ["db", "info", "--db", str(junk)],
        ["db", "list", "--db", str(junk)],
        ["db", "import", "--db", str(good), "--in", str(junk)],
        ["db", "export", "--db", str(good), "--out", str(tmp_path / "x.txt")],
    ]
    for args in cases:
        result = runner.invoke(main, args)
        assert result.exit_code == 2, (args, result.output)
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    result = runner.invoke(
        main, ["db", "import", "--db", str(tmp_path / "new.sqlite"), "--in", str(junk)]
    )
    assert result.exit_code == 2 and "not a gpdmp movement CSV" in result.output
    assert not (tmp_path / "absent.sqlite").exists()
    assert not (tmp_path / "new.sqlite").exists()  # a bad file creates nothing
    with MovementDatabase.open(good) as db:
        assert db.ids() == [1]
