"""One test per fault the library must survive, plus the CLI's bad values (Hypothesis) and the reach faults.

Each case expects a clear gpdmp error (a ``GpdmpError`` subclass in the API; one
line ``error: ...`` on stderr and exit code 2 in the CLI, never a traceback) or
a correct result. The cases that could hang, crash the interpreter or exhaust
memory run in a subprocess with a timeout and an address-space limit, so that a
regression fails the test instead of the test run.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import select
import shutil
import signal
import sqlite3
import struct
import subprocess
import sys
import tempfile
import textwrap
import time
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gpdmp
from gpdmp.apps.cli import main
from gpdmp.core.dmp import DMP
from gpdmp.core.gp import GaussianProcess
from gpdmp.errors import (
    DatabaseError,
    GpdmpError,
    GPError,
    ReachError,
    SkillError,
    VisionError,
)
from gpdmp.learning.database import (
    Demonstration,
    MovementDatabase,
    read_csv,
    read_movements,
    read_npz,
    write_csv,
    write_npz,
)
from gpdmp.learning.skill import Skill
from gpdmp.reach import (
    KnownTargetEstimator,
    Phase,
    ReachConfig,
    ReachController,
    ReachLog,
    TargetPath,
)
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.robot.protocols import KinematicRobot

settings.register_profile(
    "gpdmp-faults",
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)

REPO = Path(__file__).resolve().parent.parent
SRC = Path(gpdmp.__file__).resolve().parent.parent  # the gpdmp these tests import
RATE = 60.0
KIN = HOAP3()
LIMITS = KIN.joint_limits  # (4, 2) rad
MAX_SPEED_RAD_S = 10.0  # a generous bound on any joint's commanded speed (HOAP-3 servos: ~6)


# ----------------------------------------------------------------------------- helpers
def one_error_line(result: Any) -> str:
    """The single ``error:`` line of a failed command: exit 2, no traceback, nothing else."""
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: "), result.stderr
    return lines[0]


def run_cli(*args: Any) -> Any:
    return CliRunner().invoke(main, [str(a) for a in args])


def subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(SRC) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def run_python(
    code: str, *, timeout: float = 120, limit_gib: float | None = None, env: dict | None = None
) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter (optionally under an address-space limit)."""
    prelude = ""
    if limit_gib is not None:
        n = int(limit_gib * 2**30)
        prelude = f"import resource\nresource.setrlimit(resource.RLIMIT_AS, ({n}, {n}))\n"
    return subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env or subprocess_env(),
        cwd=REPO,
    )


def run_gpdmp(*args: Any, timeout: float = 120, limit_gib: float | None = None, **kw: Any):
    """``python -m gpdmp ARGS`` in a subprocess (for hangs, crashes and memory limits)."""
    argv = [str(a) for a in args]
    return run_python(
        f"import sys\nsys.argv = ['gpdmp', *{argv!r}]\nfrom gpdmp.apps.cli import main\nmain()\n",
        timeout=timeout,
        limit_gib=limit_gib,
        **kw,
    )


def assert_one_line_exit_2(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-2000:], proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr[-3000:]
    assert lines[0].startswith("error: ")
    return lines[0]


def _demo(scale: float, n: int = 31, seed: int = 0) -> Demonstration:
    t = np.linspace(0.0, 1.0, n)[:, None]
    mj = 10 * t**3 - 15 * t**4 + 6 * t**5
    q = mj * np.array([[0.5 * scale, -0.3 * scale]]) + 0.01 * seed
    return Demonstration(
        q,
        rate_hz=RATE,
        joint_names=("j1", "j2"),
        endpoint=(0.0895 * scale, -0.05, 0.2),
        camera_endpoint=(0.09 * scale, -0.04, 0.21),
        metadata={"source": "faults", "k": seed},
    )


def small_demos(n: int = 4) -> list[Demonstration]:
    return [_demo(1.0 + 0.2 * i, n=25 + 2 * i, seed=i) for i in range(n)]


def make_db(path: Path, demos: list[Demonstration] | None = None) -> Path:
    with MovementDatabase(path) as db:
        db.add_many(demos or small_demos())
    return path


def csv_rows(path: Path) -> list[list[str]]:
    """The CSV long format as rows (line 1, the magic, kept as a one-field row)."""
    text = path.read_text(encoding="utf-8")
    first, rest = text.split("\n", 1)
    return [[first], *csv.reader(io.StringIO(rest))]


def write_rows(path: Path, rows: list[list[str]]) -> None:
    buf = io.StringIO()
    buf.write(rows[0][0] + "\n")
    csv.writer(buf, lineterminator="\n").writerows(rows[1:])
    path.write_text(buf.getvalue(), encoding="utf-8")


def npz_replace(path: Path, **changes: Any) -> None:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())


DEEP = "[" * 30_000 + "]" * 30_000  # 60 KB of nested JSON


@pytest.fixture(scope="module")
def toy_skill(tmp_path_factory) -> Path:
    t = np.linspace(0.0, 1.0, 61)[:, None]
    mj = 10 * t**3 - 15 * t**4 + 6 * t**5
    targets = np.array([[x, y, 0.1] for x in (0.1, 0.15, 0.2) for y in (-0.1, 0.0, 0.1)])
    goals = np.column_stack([targets[:, 0] * 3, targets[:, 1] * 2])
    skill = Skill.from_dmps(targets, [DMP.fit(mj * g, 1 / 60, 6) for g in goals])
    return skill.save(tmp_path_factory.mktemp("skill") / "toy")


INSIDE = (0.15, 0.0, 0.1)  # a training target of the toy skill


def copy_skill(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# ============================================================================= database
def test_import_refuses_absurd_joint_values(tmp_path):
    path = tmp_path / "d.csv"
    write_csv(small_demos(2), path)
    rows = csv_rows(path)
    rows[2][2] = "1e300"  # first sample, first joint: 1e300 rad
    write_rows(path, rows)
    with pytest.raises(DatabaseError, match=r"d\.csv"):
        read_csv(path)
    db = tmp_path / "db.sqlite"
    make_db(db)
    one_error_line(run_cli("db", "import", "--db", db, "--in", path))
    with MovementDatabase.open(db) as opened:
        assert len(opened) == 4


@pytest.mark.parametrize("rate", ["1e-300", "5e-324", "1e300", "0.001"])
def test_import_refuses_absurd_rates(tmp_path, rate):
    path = tmp_path / "d.csv"
    write_csv(small_demos(1), path)
    rows = csv_rows(path)
    for row in rows[2:]:  # every row of the demonstration (rate_hz must not vary)
        row[-2] = rate
    write_rows(path, rows)
    # (at 1e-300 Hz the time column still "matches" its rate within 1e-3 / rate)
    with pytest.raises(DatabaseError):
        read_csv(path)
    npz = tmp_path / "d.npz"
    write_npz(small_demos(2), npz)
    npz_replace(npz, rate_hz=np.array([float(rate), RATE]))
    with pytest.raises(DatabaseError):
        read_npz(npz)


def test_import_refuses_absurd_endpoints(tmp_path):
    npz = tmp_path / "d.npz"
    write_npz(small_demos(2), npz)
    npz_replace(npz, endpoint_m=np.array([[1e300, 0.0, 0.0], [0.1, 0.0, 0.1]]))
    with pytest.raises(DatabaseError):
        read_npz(npz)


def _absurd_db(path: Path) -> tuple[Path, bool]:
    """A database holding 1e300-rad demonstrations, if the library lets one be stored."""
    demos = small_demos(3)
    try:
        bad = [
            Demonstration(d.positions * 1e300, rate_hz=d.rate_hz, joint_names=d.joint_names,
                          endpoint=d.endpoint)
            for d in demos
        ]  # fmt: skip
        make_db(path, bad)
    except GpdmpError:
        make_db(path, demos)
        return path, False
    return path, True


def test_learn_on_absurd_demonstrations_is_a_clear_error(tmp_path):
    db, stored = _absurd_db(tmp_path / "a.sqlite")
    out = tmp_path / "skill"
    result = run_cli("learn", "--db", db, "--out", out, "--n-basis", "5")
    if stored:
        one_error_line(result)
        assert not out.exists()
    else:  # the database refused the absurd rows: the learning is an ordinary one
        assert result.exit_code == 0, result.output
        answer = Skill.load(out).query(Skill.load(out).queries[0])
        assert np.all(np.isfinite(answer.goal))


def test_skill_from_absurd_demonstrations_refuses_or_is_finite():
    try:
        demos = [
            Demonstration(d.positions * 1e300, rate_hz=d.rate_hz, endpoint=d.endpoint)
            for d in small_demos(3)
        ]
    except GpdmpError:
        return  # refused at the boundary: the clear error
    try:
        skill = Skill.from_demonstrations(demos, n_basis=5)
    except GpdmpError:
        return
    answer = skill.query(skill.queries[0], extrapolate=True)
    assert np.all(np.isfinite(answer.goal)) and np.all(np.isfinite(answer.goal_std_rad))


@pytest.mark.parametrize("scale", [1e300, 1e154, 1e-300])
def test_gp_on_absurd_values_refuses_or_is_finite(scale):
    rng = np.random.default_rng(0)
    X = rng.uniform(-0.2, 0.2, (10, 3))
    Y = np.column_stack([X.sum(1), X[:, 0] ** 2]) * scale
    try:
        gp = GaussianProcess(n_restarts=0).fit(X, Y)
    except GPError:
        return
    mean, std = gp.predict(X[:3] + 0.01, return_std=True)
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(std))


# The schema of gpdmp's first database format (schema version 1), to build legacy files
_V1_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE demonstrations (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    n_samples   INTEGER NOT NULL CHECK (n_samples >= 2),
    n_joints    INTEGER NOT NULL CHECK (n_joints >= 1),
    rate_hz     REAL    NOT NULL CHECK (rate_hz > 0),
    duration_s  REAL    NOT NULL,
    joint_names TEXT    NOT NULL CHECK (json_valid(joint_names)),
    positions   BLOB    NOT NULL,
    crc32       INTEGER NOT NULL,
    endpoint_x  REAL, endpoint_y REAL, endpoint_z REAL,
    camera_x    REAL, camera_y   REAL, camera_z   REAL,
    metadata    TEXT    NOT NULL DEFAULT '{}' CHECK (json_valid(metadata)),
    created_utc TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
"""


def make_v1_db(path: Path, demos: list[Demonstration] | None = None) -> Path:
    """A database file in the version-1 format (as gpdmp 0.1.0 wrote it)."""
    with contextlib.closing(sqlite3.connect(path)) as conn:
        conn.executescript(_V1_SCHEMA)
        conn.execute("INSERT INTO meta VALUES ('format', 'gpdmp movement database')")
        for d in demos or small_demos():
            blob = np.ascontiguousarray(d.positions, dtype="<f8").tobytes()
            end = [None] * 3 if d.endpoint is None else [float(v) for v in d.endpoint]
            cam = [None] * 3 if d.camera_endpoint is None else [float(v) for v in d.camera_endpoint]
            conn.execute(
                "INSERT INTO demonstrations (n_samples, n_joints, rate_hz, duration_s, "
                "joint_names, positions, crc32, endpoint_x, endpoint_y, endpoint_z, camera_x, "
                "camera_y, camera_z, metadata) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (d.n_samples, d.n_joints, d.rate_hz, d.duration, json.dumps(list(d.joint_names)),
                 blob, zlib.crc32(blob), *end, *cam, json.dumps(d.metadata, sort_keys=True)),
            )  # fmt: skip
        conn.execute("PRAGMA application_id = 1196442701")  # "GPDM"
        conn.execute("PRAGMA user_version = 1")
        conn.commit()
    return path


def edit_cell(db: Path, column: str, value: Any, ident: int = 1) -> bool:
    """Edit one cell with sqlite3 (a hand edit); False if the file's schema refuses it."""
    with contextlib.closing(sqlite3.connect(db)) as conn:
        try:
            with conn:
                conn.execute(f"UPDATE demonstrations SET {column} = ? WHERE id = ?", (value, ident))
        except sqlite3.IntegrityError:
            return False  # a typed (STRICT) column cannot hold the bad value: nothing to read
    return True


def test_v1_database_reads_back(tmp_path):
    """The legacy builder is faithful: an untouched version-1 file reads back exactly."""
    db = make_v1_db(tmp_path / "v1.sqlite")
    with MovementDatabase.open(db) as opened:
        back = opened.all()
    assert [d.metadata for d in back] == [d.metadata for d in small_demos()]
    for a, b in zip(back, small_demos(), strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)


@pytest.mark.parametrize("fmt", ["current", "v1"])
def test_text_in_numeric_columns_is_a_clear_error(tmp_path, fmt):
    db = (make_db if fmt == "current" else make_v1_db)(tmp_path / "d.sqlite")
    if not edit_cell(db, "rate_hz", "abc", ident=2):
        return  # the schema refuses the edit: the case cannot arise
    with MovementDatabase.open(db) as opened:
        for name in ("list", "info", "all"):
            with pytest.raises(DatabaseError):
                getattr(opened, name)()
    for args in (["db", "list"], ["db", "info"], ["learn", "--out", tmp_path / "s"]):
        one_error_line(run_cli(*args, "--db", db))
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("fmt", ["current", "v1"])
@pytest.mark.parametrize("column", ["n_samples", "n_joints", "duration_s", "endpoint_x"])
def test_text_in_other_numeric_columns_is_a_clear_error(tmp_path, column, fmt):
    db = (make_db if fmt == "current" else make_v1_db)(tmp_path / "d.sqlite")
    if not edit_cell(db, column, "abc"):
        return  # the schema refuses the edit: the case cannot arise
    for args in (["db", "list"], ["db", "info"]):
        result = run_cli(*args, "--db", db)
        if result.exit_code != 0:
            one_error_line(result)
        else:  # an answer is only right if it does not show the damaged value
            assert "abc" not in result.output and "nan" not in result.output.lower()


def test_deeply_nested_metadata_in_csv(tmp_path):
    path = tmp_path / "d.csv"
    write_csv(small_demos(1), path)
    rows = csv_rows(path)
    rows[2][-1] = DEEP
    write_rows(path, rows)
    with pytest.raises(DatabaseError):
        read_csv(path)
    one_error_line(run_cli("db", "import", "--db", tmp_path / "n.sqlite", "--in", path))
    assert not (tmp_path / "n.sqlite").exists() or (tmp_path / "n.sqlite").stat().st_size == 0


def test_deeply_nested_metadata_in_npz(tmp_path):
    path = tmp_path / "d.npz"
    write_npz(small_demos(1), path)
    npz_replace(path, metadata_json=np.array([DEEP]))
    with pytest.raises(DatabaseError):
        read_npz(path)
    one_error_line(run_cli("db", "import", "--db", tmp_path / "n.sqlite", "--in", path))


@pytest.mark.parametrize(
    "names", [np.array("j1"), np.array([["j1", "j2"]]), np.array([1, 2]), np.array([])]
)
def test_bad_joint_names_array_in_npz(tmp_path, names):
    path = tmp_path / "d.npz"
    write_npz(small_demos(1), path)
    npz_replace(path, joint_names=names)
    with pytest.raises(DatabaseError):
        read_npz(path)
    one_error_line(run_cli("db", "import", "--db", tmp_path / "n.sqlite", "--in", path))


def test_flipped_endpoint_fails_the_integrity_check(tmp_path):
    db = make_db(tmp_path / "d.sqlite")
    assert edit_cell(db, "endpoint_x", 0.0448)  # was 8.95 cm
    with MovementDatabase.open(db) as opened:
        with pytest.raises(DatabaseError):
            opened.integrity_check()
        with pytest.raises(DatabaseError):
            opened.get(1)
        with pytest.raises(DatabaseError):
            opened.export(tmp_path / "out.csv")
        assert opened.get(2).endpoint is not None  # the other rows stay readable
    assert not (tmp_path / "out.csv").exists()


@pytest.mark.parametrize(
    ("column", "value"),
    [
        ("camera_x", 0.5),
        ("rate_hz", 61.0),
        ("joint_names", '["a", "b"]'),
        ("metadata", '{"source": "forged"}'),
        ("crc32", 0),
    ],
)
def test_every_stored_field_is_covered_by_the_checksum(tmp_path, column, value):
    db = make_db(tmp_path / "d.sqlite")
    assert edit_cell(db, column, value)
    with MovementDatabase.open(db) as opened:
        with pytest.raises(DatabaseError):
            opened.get(1)
        with pytest.raises(DatabaseError):
            opened.integrity_check()


def test_export_refuses_to_overwrite_its_own_database(tmp_path):
    db = make_db(tmp_path / "d.csv")  # a database file that happens to be named .csv
    before = db.read_bytes()
    one_error_line(run_cli("db", "export", "--db", db, "--out", db))
    one_error_line(run_cli("db", "export", "--db", db, "--out", f"{tmp_path}/./d.csv"))
    with MovementDatabase.open(db) as opened:
        assert len(opened) == 4
        with pytest.raises(DatabaseError):
            opened.export(db)
        assert len(opened) == 4
    assert db.read_bytes()[:16] == before[:16] == b"SQLite format 3\x00"


_KILLED_EXPORT = """
import os, sys, time
import gpdmp._io
real_fsync = os.fsync

def fsync_then_hang(fd):
    # the export's temporary file is complete but not yet renamed: tell the parent and wait
    # to be killed (a SIGKILL now is a SIGKILL in the middle of the export)
    name = os.path.basename(os.readlink(f"/proc/self/fd/{fd}"))
    if name.startswith(".out.csv."):
        print("writing", name, flush=True)
        time.sleep(600)
    real_fsync(fd)

gpdmp._io.os.fsync = fsync_then_hang
sys.argv = ["gpdmp", "db", "export", "--db", sys.argv[1], "--out", sys.argv[2]]
from gpdmp.apps.cli import main
main()
"""


def test_stale_export_temp_file_is_cleaned_on_the_next_write(tmp_path):
    """A real ``gpdmp db export`` SIGKILLed before its rename: the next export removes its file."""
    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc/self/fd to stop the export at its temporary file")
    demos = [_demo(1.0 + 0.01 * i, n=25, seed=i) for i in range(40)]
    db = make_db(tmp_path / "d.sqlite", demos)
    out = tmp_path / "out.csv"
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_EXPORT, str(db), str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=subprocess_env(),
        cwd=tmp_path,
    )
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 120)
        line = proc.stdout.readline() if ready else ""
        assert line.startswith("writing "), (line, proc.poll())
    finally:
        proc.kill()  # SIGKILL: no cleanup handler runs
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL, (proc.returncode, err[-2000:])
    leftover = tmp_path / line.split()[1]
    assert re.fullmatch(rf"\.out\.csv\.gpdmp-{proc.pid}-\w+\.tmp", leftover.name), leftover
    assert leftover.stat().st_size > 10_000, "the killed export had written its rows"
    assert not out.exists(), "a killed export must not leave a half-written destination"
    # what the next write must leave alone: a live writer's fresh temp file (this
    # process's PID) and a file not named like gpdmp's temporaries
    live = tmp_path / f".out.csv.gpdmp-{os.getpid()}-live1.tmp"
    live.write_bytes(b"another export in progress")
    foreign = tmp_path / ".out.csv.k1ll3d_x.tmp"
    foreign.write_bytes(b"not ours")
    # and what it must remove although its PID lives: untouched for 2 days (PID reused)
    old = tmp_path / f".out.csv.gpdmp-{os.getpid()}-old1.tmp"
    old.write_bytes(b"half an export" * 1000)
    two_days_ago = time.time() - 2 * 86400
    os.utime(old, (two_days_ago, two_days_ago))
    with MovementDatabase.open(db) as opened:
        opened.export(out)
    assert len(read_movements(out)) == len(demos)
    assert not leftover.exists(), "the temporary file of the killed export is still there"
    assert not old.exists(), "a temporary file untouched for 2 days is still there"
    assert live.exists(), "the fresh temporary file of a live writer was removed"
    assert foreign.exists(), "a file not named like gpdmp's temporaries was removed"


@contextlib.contextmanager
def read_only(folder: Path) -> Iterator[None]:
    """Make ``folder`` and its files unwritable, even for root (immutable attribute)."""
    paths = [*folder.iterdir(), folder]
    if os.geteuid() == 0:
        subprocess.run(["chattr", "+i", *map(str, paths)], check=True)
        try:
            yield
        finally:
            subprocess.run(["chattr", "-i", *map(str, paths)], check=True)
    else:
        modes = {p: p.stat().st_mode for p in paths}
        for p in paths:
            p.chmod(0o555 if p.is_dir() else 0o444)
        try:
            yield
        finally:
            for p, mode in modes.items():
                p.chmod(mode)


def test_read_only_database_can_be_read(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    db = make_db(folder / "d.sqlite")
    with read_only(folder):
        with pytest.raises(OSError):
            (folder / "probe").write_text("x")  # the folder really is read-only
        with MovementDatabase.open(db) as opened:
            assert len(opened) == 4
            assert len(opened.list()) == 4 and len(opened.all()) == 4
        result = run_cli("db", "info", "--db", db)
        assert result.exit_code == 0, result.output
        assert "demonstrations: 4" in result.stdout


def test_readers_never_write_an_empty_file(tmp_path):
    empty = tmp_path / "empty.sqlite"
    empty.touch()
    one_error_line(run_cli("learn", "--db", empty, "--out", tmp_path / "s"))
    assert empty.stat().st_size == 0, "learn wrote a schema into the file it only reads"
    with pytest.raises(GpdmpError):
        Skill.from_database(empty)
    assert empty.stat().st_size == 0
    with pytest.raises(DatabaseError):
        MovementDatabase.open(empty)
    for args in (["db", "info"], ["db", "list"], ["db", "export", "--out", tmp_path / "o.csv"]):
        one_error_line(run_cli(*args, "--db", empty))
    assert empty.stat().st_size == 0
    assert not list(tmp_path.glob("empty.sqlite-*"))  # no -wal / -shm beside it either


def test_utf8_bom_csv_is_read(tmp_path):
    path = tmp_path / "d.csv"
    demos = small_demos(2)
    write_csv(demos, path)
    plain = read_csv(path)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())  # as Excel writes it
    with_bom = read_csv(path)
    assert len(with_bom) == len(plain) == 2
    for a, b in zip(with_bom, plain, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
        assert a.rate_hz == b.rate_hz and a.metadata == b.metadata


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "NaN"])
@pytest.mark.parametrize("column", [1, 2, -3])  # time_s, a joint, an endpoint
def test_non_finite_csv_messages_name_the_file(tmp_path, value, column):
    path = tmp_path / "named_file.csv"
    write_csv(small_demos(1), path)
    rows = csv_rows(path)
    for row in rows[2:] if column == -3 else rows[2:3]:  # endpoints repeat on every row
        row[column] = value
    write_rows(path, rows)
    with pytest.raises(DatabaseError, match=r"named_file\.csv"):
        read_csv(path)


def test_importing_the_same_file_twice_adds_nothing(tmp_path):
    src = tmp_path / "d.csv"
    write_csv(small_demos(3), src)
    db = tmp_path / "db.sqlite"
    with MovementDatabase(db) as opened:
        opened.import_from(src)
        assert len(opened) == 3
        try:
            again = opened.import_from(src)
        except DatabaseError as exc:
            assert "duplicate" in str(exc).lower()
        else:
            assert again == []
        assert len(opened) == 3, "the same demonstrations were stored twice"
    result = run_cli("db", "import", "--db", db, "--in", src)
    assert result.exit_code in (0, 2), result.output
    assert "Traceback" not in result.stderr
    said = (result.stdout + result.stderr).lower()
    assert "duplicate" in said or "already" in said, f"it must say so: {said!r}"
    with MovementDatabase.open(db) as opened:
        assert len(opened) == 3


# ============================================================================= skill files
def _tamper(folder: Path, how: str) -> None:
    gp, data = folder / "gp.npz", folder / "data.npz"
    with np.load(gp, allow_pickle=False) as z:
        g = {k: z[k] for k in z.files}
    with np.load(data, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    nan_at = lambda a: np.where(np.arange(a.size).reshape(a.shape) == 0, np.nan, a)  # noqa: E731
    if how in ("g0_alpha NaN", "g0_theta NaN", "g0_L NaN", "g0_z NaN"):
        key = how.split()[0]
        npz_replace(gp, **{key: nan_at(g[key].astype(float))})
    elif how == "y_scale zero":
        npz_replace(gp, y_scale=np.zeros_like(g["y_scale"]))
    elif how == "x_scale zero":
        npz_replace(gp, x_scale=np.zeros_like(g["x_scale"]))
    elif how == "g0_alpha changed slightly":
        npz_replace(gp, g0_alpha=g["g0_alpha"] * (1 + 1e-6))
    elif how == "queries changed slightly":
        q = d["queries"].copy()
        q[0, 0] += 1e-3
        npz_replace(data, queries=q)
    elif how == "start with 7 joints":
        npz_replace(data, start=np.zeros(7))
    elif how == "start NaN":
        npz_replace(data, start=nan_at(d["start"]))
    else:
        meta = json.loads((folder / "skill.json").read_text(encoding="utf-8"))
        if how == "workspace radii 1e6":
            meta["workspace"]["radii_m"] = (np.asarray(meta["workspace"]["radii_m"]) * 1e6).tolist()
        elif how == "workspace radii NaN":
            meta["workspace"]["radii_m"][0][0] = math.nan
        elif how == "version abc":
            meta["version"] = "abc"
        elif how == "max_relative_std 1e300":
            meta["max_relative_std"] = 1e300
        elif how == "template weights NaN":
            meta["template"]["weights"][0][0] = math.nan
        text = json.dumps(meta)
        if how == "deeply nested settings":
            text = json.dumps({**meta, "settings": "__DEEP__"}).replace('"__DEEP__"', DEEP)
        (folder / "skill.json").write_text(text, encoding="utf-8")


SKILL_TAMPERS = [
    "g0_alpha NaN",
    "g0_theta NaN",
    "g0_L NaN",
    "g0_z NaN",
    "y_scale zero",
    "x_scale zero",
    "g0_alpha changed slightly",
    "queries changed slightly",
    "start with 7 joints",
    "start NaN",
    "workspace radii 1e6",
    "workspace radii NaN",
    "version abc",
    "max_relative_std 1e300",
    "template weights NaN",
    "deeply nested settings",
]


@pytest.mark.parametrize("how", SKILL_TAMPERS)
def test_tampered_skill_is_refused_at_load(toy_skill, tmp_path, how):
    folder = copy_skill(toy_skill, tmp_path / "s")
    _tamper(folder, how)
    with pytest.raises(SkillError):
        Skill.load(folder)
    out = tmp_path / "traj.csv"
    one_error_line(run_cli("query", "--skill", folder, "--target", *INSIDE, "--csv", out))
    assert not out.exists(), "a CSV was written from a tampered skill"


def test_query_csv_of_a_skill_with_a_7_joint_start_writes_nothing(toy_skill, tmp_path):
    folder = copy_skill(toy_skill, tmp_path / "s")
    _tamper(folder, "start with 7 joints")
    out = tmp_path / "traj.csv"
    one_error_line(run_cli("query", "--skill", folder, "--target", *INSIDE, "--csv", out))
    assert not out.exists()


def test_untampered_skill_loads_bit_identical(toy_skill, tmp_path):
    original = Skill.load(toy_skill)
    copy = Skill.load(copy_skill(toy_skill, tmp_path / "s"))
    a, b = original.query(INSIDE), copy.query(INSIDE)
    np.testing.assert_array_equal(a.goal, b.goal)
    np.testing.assert_array_equal(a.goal_std_rad, b.goal_std_rad)
    assert np.all(np.isfinite(a.dmp.rollout(1 / 120)))


def _declared_npz(path: Path, member: str, shape: tuple[int, ...], data_bytes: int = 64) -> None:
    """An .npz whose member declares ``shape`` float64 but holds only ``data_bytes``."""
    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
    text = repr(header).encode("latin1")
    pad = 64 - (10 + len(text) + 1) % 64
    npy = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text) + pad + 1) + text + b" " * pad + b"\n"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as zf:
        zf.writestr(member + ".npy", npy + b"\x00" * data_bytes)


PIB2 = (2**48,)  # 2 PiB of float64


def test_npz_declaring_2_pib_is_refused_by_every_loader(tmp_path, toy_skill):
    movements = tmp_path / "m.npz"
    _declared_npz(movements, "positions", PIB2)
    with pytest.raises(DatabaseError):
        read_npz(movements)
    gp = tmp_path / "gp.npz"
    _declared_npz(gp, "X", PIB2)
    with pytest.raises(GPError):
        GaussianProcess.load(gp)
    log = tmp_path / "log.npz"
    _declared_npz(log, "header_json", PIB2)
    with pytest.raises(ReachError):
        ReachLog.load(log)
    dmp = tmp_path / "dmp.npz"
    _declared_npz(dmp, "weights", PIB2)
    with pytest.raises(GpdmpError):
        DMP.load(dmp)
    folder = copy_skill(toy_skill, tmp_path / "s")
    _declared_npz(folder / "data.npz", "queries", PIB2)
    with pytest.raises(SkillError):
        Skill.load(folder)
    out = tmp_path / "traj.csv"
    one_error_line(run_cli("query", "--skill", folder, "--target", *INSIDE, "--csv", out))
    assert not out.exists(), "a CSV was written from a tampered skill"


def test_npz_declaring_12_gb_is_refused_quickly_and_cheaply(tmp_path):
    """12 MB of data declaring 12.8 GB: refused before allocating (3 GiB address space)."""
    path = tmp_path / "big.npz"
    _declared_npz(path, "positions", (1_600_000_000,), data_bytes=12 * 2**20)
    gp = tmp_path / "gp.npz"
    _declared_npz(gp, "X", (1_600_000_000,), data_bytes=12 * 2**20)
    code = f"""
        import time
        from gpdmp.learning.database import read_npz
        from gpdmp.core.gp import GaussianProcess
        from gpdmp.errors import GpdmpError
        for load, p in ((read_npz, {str(path)!r}), (GaussianProcess.load, {str(gp)!r})):
            t = time.perf_counter()
            try:
                load(p)
                print("loaded")
            except GpdmpError as exc:
                print("refused", type(exc).__name__, round(time.perf_counter() - t, 1))
    """
    proc = run_python(code, timeout=120, limit_gib=3)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    assert [ln.split()[:2] for ln in lines] == [
        ["refused", "DatabaseError"],
        ["refused", "GPError"],
    ], proc.stdout


def test_fifo_in_place_of_skill_data_does_not_hang(toy_skill, tmp_path):
    for name in ("data.npz", "gp.npz", "skill.json"):
        folder = copy_skill(toy_skill, tmp_path / name.replace(".", "_"))
        (folder / name).unlink()
        os.mkfifo(folder / name)
        try:
            proc = run_gpdmp("query", "--skill", folder, "--target", *INSIDE, timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail(f"gpdmp query hangs on a FIFO in place of {name}")
        assert_one_line_exit_2(proc)


def test_fifo_in_place_of_an_import_file_does_not_hang(tmp_path):
    fifo = tmp_path / "in.csv"
    os.mkfifo(fifo)
    try:
        proc = run_gpdmp("db", "import", "--db", tmp_path / "d.sqlite", "--in", fifo, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("gpdmp db import hangs on a FIFO")
    assert_one_line_exit_2(proc)


# ============================================================================= gp
def test_large_fit_is_a_clear_error_not_a_crash():
    """n = 20000 with 2 BLAS threads in 2 GiB: a GPError (no segfault, no MemoryError)."""
    env = subprocess_env()
    env["OPENBLAS_NUM_THREADS"] = "2"
    env["OMP_NUM_THREADS"] = "2"
    code = """
        import numpy as np
        from gpdmp.core.gp import GaussianProcess
        from gpdmp.errors import GPError
        X = np.random.default_rng(0).uniform(-0.2, 0.2, (20000, 3))
        try:
            gp = GaussianProcess(optimize=False).fit(X, X.sum(1))
        except GPError as exc:
            print("GPError", exc)
        else:
            print("fitted", bool(np.isfinite(gp.predict(X[:5])).all()))
    """
    proc = run_python(code, timeout=300, limit_gib=2, env=env)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-3000:])
    assert proc.stdout.startswith(("GPError", "fitted True")), proc.stdout


# ============================================================================= vision
def _png_declaring(width: int, height: int) -> bytes:
    def chunk(kind: bytes, body: bytes) -> bytes:
        return (
            struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 1000)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def test_png_declaring_60000_squared_is_refused(tmp_path):
    big = tmp_path / "left_01.png"
    big.write_bytes(_png_declaring(60000, 60000))
    shutil.copy(big, tmp_path / "right_01.png")
    code = f"""
        from gpdmp.errors import VisionError
        from gpdmp.perception import read_image
        try:
            read_image({str(big)!r})
            print("read")
        except VisionError as exc:
            print("VisionError", exc)
    """
    proc = run_python(code, timeout=120, limit_gib=4)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.startswith("VisionError"), proc.stdout
    proc = run_gpdmp(
        "calibrate",
        "--left",
        tmp_path / "left_*.png",
        "--right",
        tmp_path / "right_*.png",
        "--square",
        "0.025",
        "--out",
        tmp_path / "cal.json",
        timeout=120,
        limit_gib=4,
    )
    assert_one_line_exit_2(proc)
    assert not (tmp_path / "cal.json").exists()


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("rotation", [[math.nan, 0, 0], [0, 1, 0], [0, 0, 1]]),
        ("translation_m", [math.inf, 0, 0]),
        ("translation_m", [0, 0, 0]),
        ("rotation", [[2, 0, 0], [0, 1, 0], [0, 0, 1]]),
        ("rms_px", math.nan),
        ("n_pairs", -1),
        ("rotation", [1, 2]),
        ("board", {"columns": 9, "rows": 6, "square_m": math.nan}),
    ],
)
def test_bad_calibration_file_is_a_vision_error(tmp_path, field, value):
    from gpdmp.perception import CameraCalibration, CameraIntrinsics, Chessboard, StereoCalibration

    intr = CameraIntrinsics(300.0, 301.0, 159.5, 119.5, 320, 240)
    cam = CameraCalibration(intr, 0.12, 5)
    good = StereoCalibration(cam, cam, np.eye(3), np.array([-0.06, 0, 0]), 0.2, 5, Chessboard())
    doc = good.to_dict()
    doc[field] = value
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(VisionError):
        StereoCalibration.load(path)
    path.write_text(json.dumps({**good.to_dict(), "left": "__DEEP__"}).replace('"__DEEP__"', DEEP))
    with pytest.raises(VisionError):
        StereoCalibration.load(path)


# ============================================================================= reach faults
def _one_movement() -> tuple[DMP, np.ndarray]:
    target = np.array([0.2, -0.15, 0.05])
    q0, goal = np.array(KIN.initial_posture_rad), KIN.inverse_kinematics(target)
    s = np.linspace(0.0, 1.0, 145)[:, None]
    return DMP.fit(q0 + (goal - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5), 1 / 120), target


GOOD_DMP, TARGET = _one_movement()
REACH_START_S = 0.375  # when REACH starts with KnownTargetEstimator(TARGET) (checked below)
FAULT_S = REACH_START_S + 0.4  # mid-reach, the arm moving fast


class RecordingRobot(KinematicRobot):
    """A KinematicRobot that records every arm command it receives; optional read faults."""

    def __init__(self, read_fault_at_s: float | None = None) -> None:
        super().__init__()
        self.commands: list[np.ndarray] = []
        self._read_fault_at_s = read_fault_at_s

    def command_arm(self, q_rad: np.ndarray) -> None:
        self.commands.append(np.array(q_rad, dtype=float, copy=True))
        super().command_arm(q_rad)

    def read_arm(self) -> np.ndarray:
        if self._read_fault_at_s is not None and self.time_s >= self._read_fault_at_s:
            self._read_fault_at_s = None
            raise OSError("encoder bus timeout")
        return super().read_arm()


class RaisingEstimator(KnownTargetEstimator):
    def __init__(self, target: Any, at_s: float, exc: Exception) -> None:
        super().__init__(target)
        self.at_s, self.exc = at_s, exc

    def estimate(self, robot: Any) -> Any:
        if robot.time_s >= self.at_s:
            raise self.exc
        return super().estimate(robot)


def _poisoned(dmp: DMP, goal: np.ndarray) -> DMP:
    """A DMP whose goal bypassed validation (what a NaN in gp.npz used to produce)."""
    bad = dmp.with_params()
    object.__setattr__(bad, "goal", np.asarray(goal, dtype=float))
    return bad


class PoisonedSkill:
    """Answers the first query well, then (or always) with a poisoned goal."""

    def __init__(self, goal: np.ndarray, first_ok: bool) -> None:
        self.goal, self.first_ok, self.calls = goal, first_ok, 0

    def query(self, target_m: Any) -> DMP:
        self.calls += 1
        if self.first_ok and self.calls == 1:
            return GOOD_DMP
        return _poisoned(GOOD_DMP, self.goal)


def _moving_target() -> TargetPath:
    t0 = FAULT_S
    return TargetPath([t0, t0 + 0.4], [TARGET, TARGET + np.array([0.0, 0.02, 0.0])])


def _run(robot: RecordingRobot, skill: Any, estimator: Any) -> tuple[Any, BaseException | None]:
    ctl = ReachController(robot, skill, estimator, ReachConfig(max_time_s=8.0))
    try:
        return ctl.run(), None
    except Exception as exc:  # re-raising after the safe stop is allowed
        return None, exc


def assert_safe_stop(robot: RecordingRobot, outcome: Any, exc: BaseException | None) -> None:
    cmds = np.array(robot.commands)
    assert len(cmds) > 2
    assert np.all(np.isfinite(cmds)), f"{int((~np.isfinite(cmds)).any(1).sum())} NaN commands"
    inside = (cmds >= LIMITS[:, 0] - 1e-9) & (cmds <= LIMITS[:, 1] + 1e-9)
    assert inside.all(), f"{int((~inside).any(1).sum())} commands outside the joint limits"
    step = np.abs(np.diff(cmds, axis=0)).max() * robot.control_rate_hz
    assert step <= MAX_SPEED_RAD_S, f"a command {step:.1f} rad/s away from the previous one"
    speed = np.max(np.abs(cmds[-1] - cmds[-2])) * robot.control_rate_hz
    assert speed < 1e-3, f"the arm is left moving at {speed:.3f} rad/s"
    if exc is None:
        assert not outcome.success
        assert outcome.reason, "a stop without a reason"


@pytest.fixture(scope="module")
def reach_start_checked() -> None:
    robot = RecordingRobot()
    ctl = ReachController(robot, PoisonedSkill(GOOD_DMP.goal, True), KnownTargetEstimator(TARGET))
    outcome = ctl.run()
    assert outcome.success, outcome.reason
    start = ctl.log.phase_slice(Phase.REACH).start
    assert ctl.log.time_s[start] == pytest.approx(REACH_START_S, abs=0.02)
    v = np.abs(np.diff(np.array(robot.commands), axis=0)).max(1) * 120
    assert v[round(FAULT_S * 120) - 2] > 0.3  # the fault hits a fast-moving arm


@pytest.mark.parametrize("exc", [RuntimeError("vision thread died"), ValueError("bad frame")])
def test_raising_estimator_mid_reach_brakes(reach_start_checked, exc):
    robot = RecordingRobot()
    outcome, raised = _run(
        robot, PoisonedSkill(GOOD_DMP.goal, True), RaisingEstimator(TARGET, FAULT_S, exc)
    )
    assert_safe_stop(robot, outcome, raised)
    assert robot.time_s > FAULT_S


def test_raising_robot_read_mid_reach_brakes(reach_start_checked):
    robot = RecordingRobot(read_fault_at_s=FAULT_S)
    outcome, raised = _run(robot, PoisonedSkill(GOOD_DMP.goal, True), KnownTargetEstimator(TARGET))
    assert_safe_stop(robot, outcome, raised)


@pytest.mark.parametrize(
    "goal",
    [
        np.full(4, np.nan),
        np.array([np.nan, 0.0, 0.0, -1.0]),
        np.array([10.0, 10.0, 10.0, 10.0]),  # finite, far outside the joint limits
        np.array([np.inf, 0.0, 0.0, -1.0]),
    ],
    ids=["nan", "one-nan", "outside-limits", "inf"],
)
@pytest.mark.parametrize("first_ok", [False, True], ids=["first-query", "goal-change"])
def test_poisoned_skill_never_reaches_the_arm(reach_start_checked, goal, first_ok):
    robot = RecordingRobot()
    est = KnownTargetEstimator(_moving_target()) if first_ok else KnownTargetEstimator(TARGET)
    outcome, raised = _run(robot, PoisonedSkill(goal, first_ok), est)
    assert_safe_stop(robot, outcome, raised)


def test_max_time_does_not_allocate_up_front():
    """max_time_s = 1e7 s (26.8 GiB of log at 120 Hz): refused, or runs in 3 GiB of address space."""
    code = """
        import numpy as np
        from gpdmp.core.dmp import DMP
        from gpdmp.reach.controller import KnownTargetEstimator, ReachConfig, ReachController
        from gpdmp.robot.hoap3 import KinematicRobot
        robot = KinematicRobot()
        target = np.array([0.2, -0.15, 0.05])
        q0, goal = robot.read_arm(), robot.kinematics.inverse_kinematics(target)
        s = np.linspace(0.0, 1.0, 145)[:, None]
        dmp = DMP.fit(q0 + (goal - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5), 1 / 120)
        class One:
            def query(self, target_m):
                return dmp
        from gpdmp.errors import ReachError
        try:
            config = ReachConfig(max_time_s=1e7)
        except ReachError as exc:  # a bounded max_time_s is a clear error too
            print("refused", exc)
        else:
            ctl = ReachController(robot, One(), KnownTargetEstimator(target), config)
            print(ctl.run().success)
    """
    proc = run_python(code, timeout=120, limit_gib=3)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip() == "True" or proc.stdout.startswith("refused"), proc.stdout


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0", "-inf", "1e400"])
def test_reach_bad_max_time_is_one_line(toy_skill, value):
    one_error_line(run_cli("reach", "--skill", toy_skill, "--target", *INSIDE, "--max-time", value))


# ============================================================================= cli
def test_query_rate_is_checked_without_csv(toy_skill):
    for rate in ("-1", "0", "nan", "inf"):
        line = one_error_line(
            run_cli("query", "--skill", toy_skill, "--target", *INSIDE, "--rate", rate)
        )
        assert "--rate" in line


@pytest.mark.parametrize("target", [("1e308", "0", "0"), ("-1e308", "1e308", "0"), ("1e300",) * 3])
def test_huge_target_is_one_short_line(toy_skill, target):
    result = run_cli("query", "--skill", toy_skill, "--target", *target)
    line = one_error_line(result)
    assert "RuntimeWarning" not in result.stderr and "Warning" not in result.output
    assert len(line) < 300 and not re.search(r"\d{40}", line), line


def test_learn_refuses_a_missing_output_folder(tmp_path):
    db = make_db(tmp_path / "d.sqlite")
    out = tmp_path / "missing" / "x.skill"
    one_error_line(run_cli("learn", "--db", db, "--out", out, "--n-basis", "5"))
    assert not (tmp_path / "missing").exists()


def test_db_list_into_a_closed_pipe_is_quiet(tmp_path):
    demos = small_demos(1) * 1500  # > 64 KB of listing: the writer meets the closed pipe
    db = make_db(tmp_path / "big.sqlite", demos)
    code = f"import sys\nsys.argv = ['gpdmp', 'db', 'list', '--db', {str(db)!r}]\n"
    code += "from gpdmp.apps.cli import main\nmain()\n"
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=subprocess_env(),
    )
    assert proc.stdout is not None and proc.stderr is not None
    head = [proc.stdout.readline(), proc.stdout.readline()]  # like `| head -2`
    proc.stdout.close()
    err = proc.stderr.read().decode()
    rc = proc.wait(timeout=60)
    assert all(head), head
    assert "Broken pipe" not in err and "Traceback" not in err and "error" not in err, err
    assert rc in (0, 1, 128 + signal.SIGPIPE, -signal.SIGPIPE), rc


def test_unexpected_exception_is_one_internal_error_line(tmp_path, monkeypatch):
    db = make_db(tmp_path / "d.sqlite")

    def broken(self):
        raise RuntimeError("simulated bug")

    monkeypatch.setattr(MovementDatabase, "info", broken)
    line = one_error_line(run_cli("db", "info", "--db", db))
    assert "internal error" in line.lower()


def test_debug_shows_the_traceback_of_an_unexpected_exception(tmp_path, monkeypatch):
    """``--debug`` (or the environment variable the CLI documents) shows the traceback."""
    db = make_db(tmp_path / "d.sqlite")

    def broken(self):
        raise RuntimeError("simulated bug")

    monkeypatch.setattr(MovementDatabase, "info", broken)
    flag = CliRunner().invoke(main, ["--debug", "db", "info", "--db", str(db)])
    env = CliRunner(env={"GPDMP_DEBUG": "1"}).invoke(main, ["db", "info", "--db", str(db)])
    shown = [r for r in (flag, env) if "Traceback" in r.stderr and "simulated bug" in r.stderr]
    assert shown, (flag.stderr, env.stderr)
    for r in shown:
        assert r.exit_code == 2
        assert r.stderr.splitlines()[-1].startswith("error: ")


def test_cli_reach_max_time_1e7_is_bounded(toy_skill):
    """``gpdmp reach --max-time 1e7`` in 4 GiB: refused in one line, or a run without a traceback."""
    try:
        proc = run_gpdmp(
            "reach", "--skill", toy_skill, "--target", *INSIDE, "--max-time", "1e7",
            "--camera", "oracle", timeout=300, limit_gib=4,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        pytest.fail("gpdmp reach --max-time 1e7 did not finish in 300 s")
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert "MemoryError" not in proc.stderr
    if proc.returncode == 2:
        assert_one_line_exit_2(proc)
    else:
        assert proc.returncode in (0, 1), (proc.returncode, proc.stderr[-2000:])


def test_suite_is_self_contained():
    """The tests need nothing outside the repository (no ../shared folder)."""
    offenders = []
    for path in sorted((REPO / "tests").glob("test_*.py")):
        if path.name == Path(__file__).name:
            continue
        if re.search(r"\bshared_dir\b", path.read_text(encoding="utf-8")):  # the fixture
            offenders.append(path.name)
    assert offenders == [], f"tests that need ../shared: {offenders}"


# ----------------------------------------------------------------------------- cli fuzz
BAD_NUMBERS = ["nan", "NaN", "inf", "-inf", "1e400", "-1", "0", "-0", "abc", "", " ", "0x10",
               "1e-320", "1,5", "--", "1e308"]  # fmt: skip


@contextlib.contextmanager
def scratch() -> Iterator[Path]:
    folder = Path(tempfile.mkdtemp(prefix="gpdmp-cli-fuzz-"))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def assert_clean(result: Any) -> None:
    """Exit 0 with finite output, or exit 2 with one error line; never a traceback."""
    assert result.exit_code in (0, 2), (result.exit_code, result.output, result.exception)
    assert "Traceback" not in result.output
    if result.exit_code == 2:
        one_error_line(result)
    else:
        assert not re.search(r"\b(nan|inf)\b", result.stdout, re.IGNORECASE), result.stdout


@settings(settings.get_profile("gpdmp-faults"), max_examples=40)
@given(
    target=st.lists(
        st.sampled_from(BAD_NUMBERS) | st.floats(-1, 1).map(repr), min_size=3, max_size=3
    ),
    rate=st.none() | st.sampled_from(BAD_NUMBERS),
    as_json=st.booleans(),
    extrapolate=st.booleans(),
)
def test_cli_query_with_bad_values(toy_skill, target, rate, as_json, extrapolate):
    args = ["query", "--skill", toy_skill, "--target", *target]
    if rate is not None:
        args += ["--rate", rate]
    args += ["--json"] * as_json + ["--extrapolate"] * extrapolate
    result = run_cli(*args)
    assert_clean(result)
    if result.exit_code == 0 and as_json:
        answer = json.loads(result.stdout)
        assert np.all(np.isfinite(answer["goal_rad"]))


@settings(settings.get_profile("gpdmp-faults"), max_examples=30)
@given(
    verb=st.sampled_from(["list-limit", "learn-n-basis", "reach-max-time", "reach-vision",
                          "reach-target", "experiment-seed", "calibrate-square"]),
    value=st.sampled_from(BAD_NUMBERS),
)  # fmt: skip
def test_cli_verbs_with_bad_values(toy_skill, verb, value):
    if verb.startswith("reach") or verb == "experiment-seed":
        with contextlib.suppress(ValueError):
            if math.isfinite(float(value)) and not (verb == "experiment-seed" and value == "-1"):
                return  # a plausible value: would run the simulator (tested elsewhere)
    with scratch() as tmp:
        db = make_db(tmp / "d.sqlite", small_demos(3))
        args = {
            "list-limit": ["db", "list", "--db", db, "--limit", value],
            "learn-n-basis": ["learn", "--db", db, "--out", tmp / "s", "--n-basis", value],
            "reach-max-time": ["reach", "--skill", toy_skill, "--target", *INSIDE, "--max-time", value],
            "reach-vision": ["reach", "--skill", toy_skill, "--target", *INSIDE, "--vision-every", value],
            "reach-target": ["reach", "--skill", toy_skill, "--target", value, "0", "0.1"],
            "experiment-seed": ["experiment", "--out", tmp / "e", "--seed", value, "--quick"],
            "calibrate-square": ["calibrate", "--left", tmp / "l*.png", "--right", tmp / "r*.png",
                                 "--square", value, "--out", tmp / "c.json"],
        }[verb]  # fmt: skip
        result = run_cli(*args)
        if verb == "list-limit" and value in ("0", "-0"):
            assert result.exit_code == 0, result.output
            return
        one_error_line(result)
