"""Damaged files raise our errors; saved files have normal permissions (gpdmp._io users)."""

from __future__ import annotations

import os
import stat
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from gpdmp import _io
from gpdmp.core.dmp import DMP
from gpdmp.core.gp import GaussianProcess
from gpdmp.errors import (
    DatabaseError,
    DMPError,
    GpdmpError,
    GPError,
    ReachError,
    SimulationError,
    SkillError,
    VisionError,
)
from gpdmp.learning.database import read_npz, write_npz
from gpdmp.learning.skill import Skill
from gpdmp.learning.workspace import Workspace
from gpdmp.perception import StereoCalibration
from gpdmp.reach.controller import ReachLog, TargetPath
from gpdmp.sim.recording import SimRecording, write_gif


def _toy_skill() -> Skill:
    t = np.linspace(0.0, 1.0, 61)[:, None]
    mj = 10 * t**3 - 15 * t**4 + 6 * t**5
    targets = np.array([[x, y, 0.1] for x in (0.1, 0.15, 0.2) for y in (-0.1, 0.0, 0.1)])
    goals = np.column_stack([targets[:, 0] * 3, targets[:, 1] * 2])
    return Skill.from_dmps(targets, [DMP.fit(mj * g, 1 / 60, 6) for g in goals])


@pytest.fixture(scope="module")
def skill() -> Skill:
    return _toy_skill()


def _dmp() -> DMP:
    t = np.linspace(0.0, 1.0, 61)[:, None]
    return DMP.fit(np.hstack([t**2, np.sin(t)]), 1 / 60, 8)


def _gp() -> GaussianProcess:
    rng = np.random.default_rng(0)
    x = rng.uniform(size=(12, 3))
    return GaussianProcess(optimize=False).fit(x, np.sin(x.sum(axis=1)))


def _recording() -> SimRecording:
    n = 5
    return SimRecording(
        time_s=np.arange(n) / 120.0,
        q_command_rad=np.zeros((n, 4)),
        q_measured_rad=np.zeros((n, 4)),
        head_command_rad=np.zeros((n, 2)),
        head_measured_rad=np.zeros((n, 2)),
        ball_m=np.zeros((n, 3)),
        hand_m=np.zeros((n, 3)),
        hand_closed=np.zeros(n, dtype=bool),
        ball_held=np.zeros(n, dtype=bool),
    )


def _demo_npz(path: Path) -> None:
    from gpdmp.learning.database import Demonstration

    q = np.linspace(0.0, 1.0, 20)[:, None] * np.ones((1, 4))
    write_npz([Demonstration(q, rate_hz=120.0, joint_names=("a", "b", "c", "d"))], path)


# name -> (write a good file at the path, read it back, the error type we promise)
_NPZ_LOADERS: dict[str, tuple[Callable[[Path], object], Callable[[Path], object], type]] = {
    "dmp": (lambda p: _dmp().save(p), DMP.load, DMPError),
    "gp": (lambda p: _gp().save(p), GaussianProcess.load, GPError),
    "reach_log": (lambda p: ReachLog(4, 120.0).save(p), ReachLog.load, ReachError),
    "recording": (lambda p: _recording().save(p), SimRecording.load, SimulationError),
    "movements": (_demo_npz, read_npz, DatabaseError),
}


def _damage(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "garbage":
        path.write_bytes(np.random.default_rng(1).bytes(400))
    elif how == "zip_header_only":
        path.write_bytes(data[:40])
    elif how == "npy":
        with path.open("wb") as fh:
            np.save(fh, np.ones(3))
    elif how == "corrupt_member":
        # a valid zip directory whose first member's bytes are overwritten
        with zipfile.ZipFile(path) as z:
            info = z.infolist()[0]
        start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
        buf = bytearray(data)
        buf[start : start + 64] = bytes(range(64))[: len(buf[start : start + 64])]
        path.write_bytes(bytes(buf))
    else:  # pragma: no cover
        raise AssertionError(how)


DAMAGE = ["truncated", "empty", "garbage", "zip_header_only", "npy", "corrupt_member"]


@pytest.mark.parametrize("how", DAMAGE)
@pytest.mark.parametrize("name", sorted(_NPZ_LOADERS))
def test_damaged_npz_raises_our_error(tmp_path, name, how):
    write, load, error = _NPZ_LOADERS[name]
    path = tmp_path / "file.npz"
    write(path)
    load(path)  # the good file reads
    _damage(path, how)
    with pytest.raises(error) as info:
        load(path)
    assert isinstance(info.value, GpdmpError)
    message = str(info.value)
    assert "file.npz" in message
    assert len(message.splitlines()) == 1


@pytest.mark.parametrize("member", ["data.npz", "gp.npz"])
@pytest.mark.parametrize("how", ["truncated", "empty", "garbage", "corrupt_member"])
def test_damaged_skill_folder_raises_skill_error(tmp_path, skill, member, how):
    folder = skill.save(tmp_path / "skill")
    Skill.load(folder)
    _damage(folder / member, how)
    with pytest.raises(SkillError, match=member.replace(".", r"\.")):
        Skill.load(folder)


@pytest.mark.parametrize(
    ("load", "error", "suffix"),
    [
        (Skill.load, SkillError, None),
        (Workspace.load, SkillError, ".json"),
        (StereoCalibration.load, VisionError, ".json"),
        (DMP.load, DMPError, ".json"),
        (GaussianProcess.load, GPError, ".json"),
        (ReachLog.load, ReachError, ".json"),
    ],
)
def test_binary_json_raises_our_error(tmp_path, load, error, suffix):
    binary = b"\xff\xfe\x00\x81garbage\x00"
    if suffix is None:  # a skill folder whose skill.json is binary
        path = tmp_path / "skill"
        path.mkdir()
        (path / "skill.json").write_bytes(binary)
    else:
        path = tmp_path / f"file{suffix}"
        path.write_bytes(binary)
    with pytest.raises(error):
        load(path)


def test_load_npz_reports_missing_arrays(tmp_path):
    path = tmp_path / "a.npz"
    np.savez(path, x=np.ones(2))
    assert set(_io.load_npz(path, SkillError, "thing", required=("x",))) == {"x"}
    with pytest.raises(SkillError, match=r"missing arrays \['y'\]"):
        _io.load_npz(path, SkillError, "thing", required=("x", "y"))
    with pytest.raises(FileNotFoundError):
        _io.load_npz(tmp_path / "nope.npz", SkillError, "thing")


def test_load_npz_refuses_pickles(tmp_path):
    path = tmp_path / "p.npz"
    np.savez(path, x=np.array([{"a": 1}], dtype=object))
    with pytest.raises(SkillError, match="not a readable thing"):
        _io.load_npz(path, SkillError, "thing")


# ----------------------------------------------------------------------------- atomic writes
@pytest.fixture
def umask_027():
    old = os.umask(0o027)
    try:
        yield 0o027
    finally:
        os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def _save_figure(path: Path) -> None:
    from gpdmp.apps import plots

    plots._save(plots._figure(1.0, 1.0), path)


_SAVERS: dict[str, tuple[str, Callable[[Path], object]]] = {
    "dmp_npz": (".npz", lambda p: _dmp().save(p)),
    "dmp_json": (".json", lambda p: _dmp().save(p)),
    "gp": (".npz", lambda p: _gp().save(p)),
    "reach_log": (".npz", lambda p: ReachLog(4, 120.0).save(p)),
    "recording": (".npz", lambda p: _recording().save(p)),
    "target_path": (".csv", lambda p: TargetPath.static([0.1, 0.0, 0.1]).to_csv(p)),
    "movements": (".npz", _demo_npz),
    "figure": (".png", _save_figure),
    "gif": (".gif", lambda p: write_gif(p, np.zeros((2, 8, 8, 3), dtype=np.uint8))),
}


@pytest.mark.parametrize("name", sorted(_SAVERS))
def test_saved_files_have_normal_permissions(tmp_path, umask_027, name):
    suffix, save = _SAVERS[name]
    path = tmp_path / f"out{suffix}"
    save(path)
    assert _mode(path) == 0o666 & ~umask_027
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary left


def test_overwrite_keeps_the_existing_mode(tmp_path):
    path = tmp_path / "w.json"
    path.write_text("{}")
    path.chmod(0o600)
    _dmp().save(path)
    assert _mode(path) == 0o600
    assert DMP.load(path) == _dmp()


def test_skill_folder_has_normal_permissions(tmp_path, skill, umask_027):
    folder = skill.save(tmp_path / "skill")
    assert _mode(folder) == 0o777 & ~umask_027
    for name in ("skill.json", "data.npz", "gp.npz"):
        assert _mode(folder / name) == 0o666 & ~umask_027
    skill.workspace.save(tmp_path / "ws.json")
    assert _mode(tmp_path / "ws.json") == 0o666 & ~umask_027
    assert sorted(p.name for p in tmp_path.iterdir()) == ["skill", "ws.json"]


def test_failed_write_leaves_nothing_and_keeps_the_old_file(tmp_path):
    path = tmp_path / "keep.txt"
    path.write_text("old")
    with pytest.raises(RuntimeError), _io.atomic_write(path, "w") as fh:
        fh.write("new, half")
        raise RuntimeError("disk full")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


def test_atomic_write_refuses_a_directory_or_a_missing_folder(tmp_path):
    with pytest.raises(ReachError, match="directory"):
        _io.atomic_write_text(tmp_path, "x", error_cls=ReachError)
    with pytest.raises(DMPError, match=r"folder .*nope.* does not exist"):
        _dmp().save(tmp_path / "nope" / "d.json")
    assert list(tmp_path.iterdir()) == []


def test_skill_save_restores_the_old_skill_when_the_final_rename_fails(
    tmp_path, skill, monkeypatch
):
    folder = skill.save(tmp_path / "skill")
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    real_replace = os.replace

    def failing_replace(src, dst):
        if Path(src).name.endswith(".tmp") and Path(dst) == folder:
            raise OSError("simulated failure of the final rename")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="simulated"):
        skill.save(folder)
    monkeypatch.setattr(os, "replace", real_replace)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["skill"]
    Skill.load(folder)


def test_current_umask_matches_the_process(umask_027):
    assert _io.current_umask() == 0o027


# ----------------------------------------------------------------------------- bounded reading
def _in_thread(fn: Callable[[], object], timeout_s: float = 20.0) -> BaseException | None:
    """Run ``fn`` in a daemon thread; the exception it raised (fails if it never returns)."""
    import threading

    box: list[BaseException | None] = []

    def run() -> None:
        try:
            fn()
            box.append(None)
        except BaseException as exc:
            box.append(exc)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(timeout_s)
    assert not t.is_alive(), "the call blocked (a FIFO must never be waited on)"
    return box[0]


def test_load_npz_refuses_a_fifo_without_blocking(tmp_path) -> None:
    fifo = tmp_path / "data.npz"
    os.mkfifo(fifo)
    exc = _in_thread(lambda: _io.load_npz(fifo, SkillError, "gpdmp skill data file"))
    assert isinstance(exc, SkillError) and "not a regular file" in str(exc)


def test_load_npz_and_load_json_refuse_a_device() -> None:
    with pytest.raises(DatabaseError, match="not a regular file"):
        _io.load_npz("/dev/zero", DatabaseError, "data file")
    with pytest.raises(DatabaseError, match="not a regular file"):
        _io.load_json(Path("/dev/zero"), error_cls=DatabaseError)


def test_load_json_refuses_a_fifo_without_blocking(tmp_path) -> None:
    fifo = tmp_path / "skill.json"
    os.mkfifo(fifo)
    exc = _in_thread(lambda: _io.load_json(fifo, error_cls=SkillError))
    assert isinstance(exc, SkillError) and "not a regular file" in str(exc)


def _forged_npz(path: Path, shape: tuple[int, ...], payload: bytes = b"\0" * 64) -> None:
    """An .npz whose single member's .npy header declares ``shape`` (float64) over ``payload``."""
    import io

    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        head, {"descr": "<f8", "fortran_order": False, "shape": shape}
    )
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("a.npy", head.getvalue() + payload)


@pytest.mark.parametrize("shape", [(1_600_000_000,), (2**48, 2**3)], ids=["12.8GB", "2PiB"])
def test_load_npz_refuses_forged_sizes_before_allocating(tmp_path, shape) -> None:
    p = tmp_path / "forged.npz"
    _forged_npz(p, shape)
    with pytest.raises(DatabaseError, match=r"declares .* bytes of data but the archive"):
        _io.load_npz(p, DatabaseError, "data file")


def test_load_npz_refuses_a_consistent_archive_above_the_limit(tmp_path) -> None:
    # a real zip bomb in small: 40 MB of zeros in a ~40 kB file, declared honestly
    p = tmp_path / "bomb.npz"
    np.savez_compressed(p, a=np.zeros(5_000_000))
    assert p.stat().st_size < 1_000_000
    with pytest.raises(DatabaseError, match=r"declare .* above the limit"):
        _io.load_npz(p, DatabaseError, "data file", max_bytes=10_000_000)
    assert _io.load_npz(p, DatabaseError, "data file", max_bytes=40_001_000)["a"].shape == (
        5_000_000,
    )
    sizes = _io.npz_declared_sizes(zipfile.ZipFile(p))
    assert sizes["a"][0] == (5_000_000,) and sizes["a"][2] == 40_000_000


def test_load_npz_refuses_object_arrays_without_unpickling(tmp_path) -> None:
    p = tmp_path / "obj.npz"
    np.savez(p, a=np.array([{"x": 1}], dtype=object))
    with pytest.raises(DatabaseError, match="Python objects"):
        _io.load_npz(p, DatabaseError, "data file")


def test_require_ndim_names_the_array() -> None:
    arrays = {"t": np.array(3.0)}
    with pytest.raises(DatabaseError, match=r"'t' must have 1 dimension.*shape \(\)"):
        _io.require_ndim(arrays, "t", 1, DatabaseError, "x.npz")
    assert _io.require_ndim({"t": np.zeros(2)}, "t", 1, DatabaseError, "x.npz").shape == (2,)


def test_load_json_bounds_depth_and_size(tmp_path) -> None:
    deep = "[" * 30_000 + "]" * 30_000  # 60 kB: RecursionError in json.loads
    with pytest.raises(SkillError, match="nested too deeply"):
        _io.load_json(deep, error_cls=SkillError)
    with pytest.raises(SkillError, match="nested too deeply"):
        _io.load_json("[" * 65 + "]" * 65, error_cls=SkillError)
    assert _io.load_json("[" * 64 + "]" * 64, error_cls=SkillError) is not None
    assert _io.load_json('{"a": [1, 2, {"b": null}]}') == {"a": [1, 2, {"b": None}]}
    assert _io.load_json(b"[1, 2]", max_depth=1) == [1, 2]
    with pytest.raises(GpdmpError, match="above the limit"):
        _io.load_json("[1, 2, 3]", max_bytes=4)
    p = tmp_path / "x.json"
    p.write_text('{"a": ' * 100 + "1" + "}" * 100)
    with pytest.raises(SkillError, match=r"x\.json.*nested too deeply"):
        _io.load_json(p, error_cls=SkillError)
    p.write_text("[1]" + " " * 100)
    with pytest.raises(SkillError, match="above the limit"):
        _io.load_json(p, error_cls=SkillError, max_bytes=50)
    with pytest.raises(SkillError, match="NaN"):
        _io.load_json("[NaN]", error_cls=SkillError)
    assert np.isnan(_io.load_json("[NaN]", allow_nan=True)[0])
    with pytest.raises(SkillError, match=r"not a JSON .*pathlib\.Path"):
        _io.load_json(str(p), error_cls=SkillError)  # a str is text, not a path
    with pytest.raises(SkillError, match="UTF-8"):
        _io.load_json(b"\xff\xfe", error_cls=SkillError)


def test_atomic_write_removes_stale_temp_files_of_dead_writers(tmp_path) -> None:
    import subprocess
    import sys
    import time

    # a writer killed mid-write (SIGKILL) leaves its temp file; its PID is in the name
    code = (
        "import os, sys, time\n"
        "from gpdmp import _io\n"
        "with _io.atomic_write(sys.argv[1], 'wb') as f:\n"
        "    f.write(b'x' * 1000); f.flush(); print('ready', flush=True); time.sleep(60)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(tmp_path / "out.bin")], stdout=subprocess.PIPE, env=env
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == b"ready"
    finally:
        proc.kill()
        proc.wait()
    stale = [p for p in tmp_path.iterdir() if p.name.startswith(".out.bin.")]
    assert len(stale) == 1 and f".gpdmp-{proc.pid}-" in stale[0].name
    # a live writer's temp file, an old one of a live PID, and other hidden files
    live = tmp_path / f".other.gpdmp-{os.getpid()}-abc.tmp"
    live.write_bytes(b"y")
    old = tmp_path / f".old.gpdmp-{os.getppid()}-abc.tmp"
    old.write_bytes(b"z")
    os.utime(old, (time.time() - 2 * _io.STALE_TEMP_AGE_S,) * 2)
    foreign = tmp_path / ".out.bin.keep.tmp"
    foreign.write_bytes(b"mine")
    _io.atomic_write_bytes(tmp_path / "next.bin", b"data")
    names = {p.name for p in tmp_path.iterdir()}
    assert stale[0].name not in names and old.name not in names
    assert {live.name, foreign.name, "next.bin"} <= names
    assert not (tmp_path / "out.bin").exists()


def test_stale_old_folder_is_kept_while_it_holds_the_only_copy(tmp_path) -> None:
    dead = 2**22 + 12345  # above the default pid_max: no such process
    old = tmp_path / f".skill.gpdmp-{dead}-abc.old"
    (old / "skill").mkdir(parents=True)
    tmp = tmp_path / f".skill.gpdmp-{dead}-def.tmp"
    tmp.mkdir()
    removed = _io.clean_stale_temps(tmp_path)
    assert removed == [tmp] and old.is_dir()  # "skill" is missing: keep the previous copy
    (tmp_path / "skill").mkdir()
    assert _io.clean_stale_temps(tmp_path) == [old]
