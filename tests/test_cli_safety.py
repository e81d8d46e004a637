"""The command line's envelope: no traceback ever, bounded options, outputs checked first.

Every failure is one line on stderr and exit code 2 (Ctrl-C: 130; a closed pipe:
141, quietly); ``--debug`` / ``GPDMP_DEBUG=1`` show the traceback. Some cases run
``python -m gpdmp`` in a real subprocess (pipes, warnings, the interpreter's exit).
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from legacy_db import make_v1_file

import gpdmp
from gpdmp.apps.cli import MAX_MESSAGE_CHARS, main
from gpdmp.errors import GpdmpError
from gpdmp.learning.database import Demonstration, MovementDatabase
from gpdmp.robot.hoap3 import HOAP3

RATE = 120.0
SRC = str(Path(gpdmp.__file__).resolve().parents[1])  # the gpdmp under test, for subprocesses


def _demos(n: int = 8) -> list[Demonstration]:
    """Minimum-jerk reaches of HOAP-3 to ``n`` goals, endpoints by forward kinematics."""
    robot = HOAP3()
    q0 = np.asarray(robot.initial_posture_rad)
    rng = np.random.default_rng(0)
    demos = []
    for _ in range(n):
        g = q0 + rng.uniform([-0.3, -0.2, -0.1, -0.6], [0.1, 0.0, 0.1, -0.2])
        t = np.arange(round(1.0 * RATE) + 1) / RATE
        s = (t / t[-1])[:, None]
        q = q0 + (g - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
        end = robot.forward_kinematics(q[-1])
        demos.append(
            Demonstration(
                q, rate_hz=RATE, joint_names=robot.joint_names, endpoint=end, camera_endpoint=end
            )
        )
    return demos


@pytest.fixture(scope="module")
def db_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("db") / "demos.sqlite"
    with MovementDatabase(path) as db:
        db.add_many(_demos())
    return path


@pytest.fixture()
def db_copy(db_file, tmp_path) -> Path:
    copy = tmp_path / "copy.sqlite"
    copy.write_bytes(db_file.read_bytes())
    return copy


@pytest.fixture(scope="module")
def skill_dir(db_file, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("skill") / "hoap3"
    args = ["learn", "--db", str(db_file), "--out", str(out), "--n-basis", "5"]
    result = CliRunner().invoke(main, [*args, "--hyperparameters", "shared"])
    assert result.exit_code == 0, result.output
    return out


def _one_error_line(result, exit_code: int = 2) -> str:
    """The single stderr line of a failed command; no traceback anywhere."""
    assert result.exit_code == exit_code, (result.exit_code, result.output)
    assert "Traceback" not in result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: "), result.stderr
    return lines[0]


def _run(args: list[str], **kwargs):
    return CliRunner().invoke(main, args, **kwargs)


def _gpdmp(args: list[str], env: dict[str, str] | None = None, **kwargs):
    """``python -m gpdmp ARGS`` in a subprocess, text output."""
    full_env = {k: v for k, v in os.environ.items() if k != "GPDMP_DEBUG"}
    full_env.update({"PYTHONPATH": SRC, **(env or {})})
    return subprocess.run(
        [sys.executable, "-m", "gpdmp", *args],
        env=full_env,
        capture_output=True,
        text=True,
        timeout=120,
        **kwargs,
    )


# ----------------------------------------------------------------------------- the handler
def _break_db_info(monkeypatch, exc: BaseException) -> None:
    def broken(self):
        raise exc

    monkeypatch.setattr(MovementDatabase, "info", broken)


def test_unexpected_exception_is_one_line_internal_error(db_file, monkeypatch):
    monkeypatch.delenv("GPDMP_DEBUG", raising=False)
    _break_db_info(monkeypatch, ZeroDivisionError("float division by zero"))
    line = _one_error_line(_run(["db", "info", "--db", str(db_file)]))
    assert line.startswith("error: internal error: ZeroDivisionError: float division by zero")
    assert "issue tracker" in line and "--debug" in line and "GPDMP_DEBUG=1" in line


def test_unexpected_exception_in_a_top_level_verb(db_file, tmp_path, monkeypatch):
    import gpdmp.learning.skill

    def broken(*_args, **_kwargs):
        raise KeyError("layout")

    monkeypatch.setattr(gpdmp.learning.skill.Skill, "from_demonstrations", broken)
    line = _one_error_line(_run(["learn", "--db", str(db_file), "--out", str(tmp_path / "s")]))
    assert "internal error: KeyError: 'layout'" in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("how", ["flag", "env"])
def test_debug_shows_the_traceback(db_file, monkeypatch, how):
    _break_db_info(monkeypatch, ZeroDivisionError("float division by zero"))
    if how == "flag":
        monkeypatch.delenv("GPDMP_DEBUG", raising=False)
        result = _run(["--debug", "db", "info", "--db", str(db_file)])
    else:
        result = _run(["db", "info", "--db", str(db_file)], env={"GPDMP_DEBUG": "1"})
    assert result.exit_code == 2
    assert "Traceback (most recent call last)" in result.stderr
    assert "ZeroDivisionError: float division by zero" in result.stderr
    assert result.stderr.splitlines()[-1].startswith("error: internal error: ZeroDivisionError")


def test_debug_env_zero_is_off(db_file, monkeypatch):
    _break_db_info(monkeypatch, ZeroDivisionError("x"))
    _one_error_line(_run(["db", "info", "--db", str(db_file)], env={"GPDMP_DEBUG": "0"}))


def test_debug_also_shows_the_traceback_of_a_user_error(db_file, monkeypatch):
    _break_db_info(monkeypatch, GpdmpError("a clear message"))
    monkeypatch.delenv("GPDMP_DEBUG", raising=False)
    assert _one_error_line(_run(["db", "info", "--db", str(db_file)])) == "error: a clear message"
    result = _run(["--debug", "db", "info", "--db", str(db_file)])
    assert result.exit_code == 2 and "Traceback" in result.stderr
    assert result.stderr.splitlines()[-1] == "error: a clear message"


def test_debug_is_in_the_help():
    result = _run(["--help"])
    assert result.exit_code == 0 and "--debug" in result.output and "GPDMP_DEBUG" in result.output


@pytest.mark.parametrize(
    ("exc", "needle"),
    [
        (MemoryError(), "out of memory"),
        (MemoryError("Unable to allocate 7.28 TiB"), "7.28 TiB"),
        (RecursionError("maximum recursion depth exceeded"), "nested too deeply"),
        (OSError(28, "No space left on device"), "No space left on device"),
        (ValueError("line one\nline two\nline three"), "line one"),
    ],
)
def test_special_exceptions_are_one_line(db_file, monkeypatch, exc, needle):
    monkeypatch.delenv("GPDMP_DEBUG", raising=False)
    _break_db_info(monkeypatch, exc)
    line = _one_error_line(_run(["db", "info", "--db", str(db_file)]))
    assert needle in line
    assert "line two" not in line


def test_a_huge_message_is_cut(db_file, monkeypatch):
    monkeypatch.delenv("GPDMP_DEBUG", raising=False)
    _break_db_info(monkeypatch, GpdmpError("target (" + "1" * 5000 + ") is far"))
    line = _one_error_line(_run(["db", "info", "--db", str(db_file)]))
    assert len(line) <= len("error: ") + MAX_MESSAGE_CHARS
    assert line.endswith("...")


def test_keyboard_interrupt_exits_130_with_one_line(db_file, monkeypatch):
    _break_db_info(monkeypatch, KeyboardInterrupt())
    result = _run(["db", "info", "--db", str(db_file)])
    assert result.exit_code == 130
    assert result.stderr == "interrupted\n"
    assert "Aborted" not in result.output


def test_broken_pipe_is_quiet(db_file, monkeypatch):
    _break_db_info(monkeypatch, BrokenPipeError(32, "Broken pipe"))
    result = _run(["db", "info", "--db", str(db_file)])
    assert result.exit_code == 141
    assert result.stderr == ""


# ----------------------------------------------------------------------------- real processes
def test_subprocess_internal_error_has_no_traceback(tmp_path):
    # a database whose REAL column holds text (hand-edited): whatever the library
    # raises, the command line prints one line
    db = tmp_path / "edited.sqlite"
    make_v1_file(db, _demos(3))  # a schema-2 file refuses text in REAL columns itself
    with sqlite3.connect(db) as con:
        con.execute("UPDATE demonstrations SET duration_s = 'long', endpoint_x = 'left'")
    for verb in (["db", "list"], ["db", "info"]):
        proc = _gpdmp([*verb, "--db", str(db)])
        assert proc.returncode == 2, (verb, proc.stderr)
        assert "Traceback" not in proc.stderr
        assert len(proc.stderr.splitlines()) == 1, proc.stderr
        assert proc.stderr.startswith("error: ")
        debug = _gpdmp(["--debug", *verb, "--db", str(db)])
        assert debug.returncode == 2
        assert "Traceback (most recent call last)" in debug.stderr
        assert debug.stderr.splitlines()[-1].startswith("error: ")


@pytest.fixture(scope="module")
def big_db(tmp_path_factory) -> Path:
    """A database whose `db list` is far longer than a pipe's buffer (64 KiB)."""
    path = tmp_path_factory.mktemp("big") / "big.sqlite"
    q = np.linspace(0.0, 1.0, 3)[:, None]
    demos = [
        Demonstration(q * (1 + i * 1e-3), rate_hz=10.0, joint_names=["j"], endpoint=(0.1, 0, 0))
        for i in range(1500)
    ]
    with MovementDatabase(path) as db:
        db.add_many(demos)
    return path


def test_pipe_into_head_is_quiet(big_db):
    cmd = f"'{sys.executable}' -m gpdmp db list --db '{big_db}' | head -2"
    proc = subprocess.run(
        ["bash", "-o", "pipefail", "-c", cmd],
        env={**os.environ, "PYTHONPATH": SRC},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert len(proc.stdout.splitlines()) == 2
    assert proc.stderr == "", proc.stderr
    assert proc.returncode in (0, 141), proc.returncode  # 141: gpdmp saw the closed pipe


def test_closed_pipe_is_quiet_and_exits_141(big_db):
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before gpdmp writes a byte
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "gpdmp", "db", "list", "--db", str(big_db)],
            env={**os.environ, "PYTHONPATH": SRC},
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(write_end)
    assert proc.stderr == "", proc.stderr
    assert proc.returncode == 141


def test_subprocess_huge_target_one_line_no_warning(skill_dir):
    for target in (["1e308", "0", "0"], ["0", "-inf", "0"], ["nan", "0", "0"]):
        proc = _gpdmp(["query", "--skill", str(skill_dir), "--target", *target, "--extrapolate"])
        assert proc.returncode == 2, proc.stderr
        assert "Warning" not in proc.stderr
        lines = proc.stderr.splitlines()
        assert len(lines) == 1 and "--target" in lines[0], proc.stderr
        assert len(lines[0]) < 200 and "0000000000" not in lines[0]
        assert "'gpdmp query --help'" in lines[0]  # the program's name, not `python -m ...`


def test_subprocess_reach_max_time_bounded(skill_dir):
    proc = _gpdmp(
        ["reach", "--skill", str(skill_dir), "--target", "0.1", "0", "0.1", "--max-time", "1e7"]
    )
    assert proc.returncode == 2
    assert len(proc.stderr.splitlines()) == 1 and "--max-time" in proc.stderr
    assert "1e+07" in proc.stderr and "3600" in proc.stderr


# ----------------------------------------------------------------------------- bounded options
@pytest.mark.parametrize("rate", ["0", "-1", "nan", "inf", "1e5", "0.5"])
@pytest.mark.parametrize("with_csv", [False, True])
def test_rate_is_checked_with_and_without_csv(skill_dir, tmp_path, rate, with_csv):
    args = ["query", "--skill", str(skill_dir), "--target", "0.1", "-0.1", "0.1", "--rate", rate]
    csv = tmp_path / "t.csv"
    line = _one_error_line(
        _run([*args, "--extrapolate", *(["--csv", str(csv)] if with_csv else [])])
    )
    assert "--rate" in line
    assert not csv.exists()


@pytest.mark.parametrize("value", ["1e308", "-1e308", "inf", "nan", "101", "1e5"])
@pytest.mark.parametrize("verb", ["query", "reach"])
def test_target_is_finite_and_bounded(skill_dir, recwarn, value, verb):
    args = [verb, "--skill", str(skill_dir), "--target", "0.1", value, "0.1"]
    line = _one_error_line(_run(args + (["--extrapolate"] if verb == "query" else [])))
    assert "--target" in line and "100" in line
    assert len(line) < 200
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_a_far_but_sane_target_still_answers(skill_dir):
    result = _run(
        [
            "query",
            "--skill",
            str(skill_dir),
            "--target",
            "50",
            "-50",
            "50",
            "--extrapolate",
            "--json",
        ]
    )
    # either an answer or a clear refusal of the library, never a crash
    assert result.exit_code in (0, 2)
    assert "Traceback" not in result.output


@pytest.mark.parametrize("value", ["1e7", "0", "-5", "nan", "inf", "3601"])
def test_reach_max_time_is_bounded(skill_dir, value):
    args = ["reach", "--skill", str(skill_dir), "--target", "0.1", "0", "0.1", "--max-time", value]
    line = _one_error_line(_run(args))
    assert "--max-time" in line and "3600" in line


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["teach", "--db", "DB_NEW", "--seed", "-1"], "--seed"),
        (["evaluate", "--db", "DB", "--seed", "-3"], "--seed"),
        (["learn", "--db", "DB", "--out", "OUT", "--n-basis", "0"], "--n-basis"),
        (["learn", "--db", "DB", "--out", "OUT", "--n-basis", "1000000000"], "--n-basis"),
        (
            ["calibrate", "--left", "a", "--right", "b", "--square", "nan", "--out", "c.json"],
            "--square",
        ),
        (
            ["calibrate", "--left", "a", "--right", "b", "--square", "-1", "--out", "c.json"],
            "--square",
        ),
    ],
)
def test_other_numbers_are_bounded(db_file, tmp_path, args, needle):
    subs = {"DB": str(db_file), "DB_NEW": str(tmp_path / "n.db"), "OUT": str(tmp_path / "o")}
    line = _one_error_line(_run([subs.get(a, a) for a in args]))
    assert needle in line
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- missing inputs
@pytest.mark.parametrize(
    "args",
    [
        ["query", "--skill", "NOPE", "--target", "0.1", "0", "0.1"],
        ["reach", "--skill", "NOPE", "--target", "0.1", "0", "0.1"],
        ["reach", "--skill", "SKILL", "--moving", "NOPE"],
        ["db", "info", "--db", "NOPE"],
        ["db", "list", "--db", "NOPE"],
        ["db", "export", "--db", "NOPE", "--out", "OUT.csv"],
        ["db", "import", "--db", "OUT.db", "--in", "NOPE"],
        ["learn", "--db", "NOPE", "--out", "OUT"],
        ["evaluate", "--db", "NOPE", "--out", "OUT"],
    ],
)
def test_a_missing_input_does_not_exist(skill_dir, tmp_path, args):
    nope = tmp_path / "nope"
    subs = {
        "NOPE": str(nope),
        "SKILL": str(skill_dir),
        "OUT": str(tmp_path / "out"),
        "OUT.csv": str(tmp_path / "out.csv"),
        "OUT.db": str(tmp_path / "out.db"),
    }
    line = _one_error_line(_run([subs.get(a, a) for a in args]))
    assert "does not exist" in line and str(nope) in line
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- outputs
def _no_long_work(monkeypatch) -> None:
    """Make every long computation fail the test if it starts."""
    import gpdmp.apps.evaluation
    import gpdmp.apps.experiment
    import gpdmp.learning.skill
    import gpdmp.perception
    import gpdmp.teach.hoap3

    def must_not_run(*_args, **_kwargs):
        raise AssertionError("the long work started before the output was checked")

    monkeypatch.setattr(gpdmp.learning.skill.Skill, "from_database", must_not_run)
    monkeypatch.setattr(gpdmp.apps.evaluation, "evaluate_skill", must_not_run)
    monkeypatch.setattr(gpdmp.apps.experiment, "run_experiment", must_not_run)
    monkeypatch.setattr(gpdmp.teach.hoap3, "teach_paper_set", must_not_run)
    monkeypatch.setattr(gpdmp.perception, "calibrate_stereo_files", must_not_run)
    monkeypatch.setattr(MovementDatabase, "export", must_not_run)


OUTPUTS = {
    "learn --out": ["learn", "--db", "DB", "--out", "MISSING/skill"],
    "evaluate --out": ["evaluate", "--db", "DB", "--out", "MISSING/eval"],
    "experiment --out": ["experiment", "--out", "MISSING/results"],
    "teach --db": ["teach", "--db", "MISSING/new.db"],
    "calibrate --out": [
        "calibrate",
        "--left",
        "L",
        "--right",
        "R",
        "--square",
        "0.02",
        "--out",
        "MISSING/c.json",
    ],
    "db export --out": ["db", "export", "--db", "DB", "--out", "MISSING/x.csv"],
    "db import --db": ["db", "import", "--db", "MISSING/new.db", "--in", "DB"],
    "query --csv": [
        "query",
        "--skill",
        "SKILL",
        "--target",
        "0.1",
        "-0.1",
        "0.1",
        "--extrapolate",
        "--csv",
        "MISSING/t.csv",
    ],
    "reach --log": [
        "reach",
        "--skill",
        "SKILL",
        "--target",
        "0.1",
        "0",
        "0.1",
        "--log",
        "MISSING/l.npz",
    ],
}


@pytest.mark.parametrize("case", sorted(OUTPUTS))
def test_every_output_refuses_a_missing_folder_before_working(
    case, db_file, skill_dir, tmp_path, monkeypatch
):
    _no_long_work(monkeypatch)
    images = tmp_path / "img"
    images.mkdir()
    (images / "l.png").write_bytes(b"x")
    subs = {
        "DB": str(db_file),
        "SKILL": str(skill_dir),
        "L": str(images / "l.png"),
        "R": str(images / "l.png"),
    }
    args = [subs.get(a, a.replace("MISSING", str(tmp_path / "missing"))) for a in OUTPUTS[case]]
    line = _one_error_line(_run(args))
    assert "does not exist" in line and "missing" in line
    assert case.split()[-1] in line  # names the option
    assert not (tmp_path / "missing").exists()  # no parent folder was created


def test_learn_does_not_create_parent_folders(db_file, tmp_path):
    out = tmp_path / "a" / "b" / "skill"
    line = _one_error_line(_run(["learn", "--db", str(db_file), "--out", str(out)]))
    assert "does not exist" in line
    assert not (tmp_path / "a").exists()


def test_evaluate_failure_leaves_no_empty_folder(db_file, tmp_path, monkeypatch):
    import gpdmp.apps.evaluation

    def failing(*_args, **_kwargs):
        raise GpdmpError("the evaluation fell over")

    monkeypatch.setattr(gpdmp.apps.evaluation, "evaluate_skill", failing)
    out = tmp_path / "eval"
    line = _one_error_line(_run(["evaluate", "--db", str(db_file), "--out", str(out)]))
    assert "fell over" in line
    assert not out.exists()


def test_evaluate_failure_while_writing_removes_the_new_empty_folder(
    db_file, tmp_path, monkeypatch
):
    import gpdmp.apps.evaluation
    import gpdmp.apps.plots

    class Result:
        skill = None
        curves = ()
        loo_queries_m = loo_targets_m = np.zeros((1, 3))

        def table(self) -> str:
            return "table"

    def plot_fails(*_args, **_kwargs):
        raise GpdmpError("cannot draw")

    monkeypatch.setattr(gpdmp.apps.evaluation, "evaluate_skill", lambda *a, **k: Result())
    monkeypatch.setattr(gpdmp.apps.plots, "plot_demonstrations_3d", plot_fails)
    out = tmp_path / "eval"
    result = _run(["evaluate", "--db", str(db_file), "--out", str(out)])
    assert result.exit_code == 2 and "cannot draw" in result.stderr
    assert not out.exists()


def test_experiment_failure_leaves_no_empty_folder(tmp_path, monkeypatch):
    import gpdmp.apps.experiment

    def failing(out_dir, **_kwargs):
        Path(out_dir).mkdir()
        raise GpdmpError("the experiment fell over")

    monkeypatch.setattr(gpdmp.apps.experiment, "run_experiment", failing)
    out = tmp_path / "results"
    line = _one_error_line(_run(["experiment", "--out", str(out), "--no-progress"]))
    assert "fell over" in line
    assert not out.exists()


def test_experiment_out_must_not_be_a_file(tmp_path, monkeypatch):
    _no_long_work(monkeypatch)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    line = _one_error_line(_run(["experiment", "--out", str(blocker)]))
    assert "not a folder" in line


def test_query_csv_checked_before_the_query(skill_dir, tmp_path, monkeypatch):
    import gpdmp.learning.skill

    def must_not_load(*_args, **_kwargs):
        raise AssertionError("the skill was loaded before --csv was checked")

    monkeypatch.setattr(gpdmp.learning.skill.Skill, "load", must_not_load)
    csv = tmp_path / "missing" / "t.csv"
    line = _one_error_line(
        _run(["query", "--skill", str(skill_dir), "--target", "0.1", "0", "0.1", "--csv", str(csv)])
    )
    assert "--csv" in line and "does not exist" in line


# ----------------------------------------------------------------------------- --out is the db
def _spellings(db: Path) -> list[str]:
    link = db.with_name("link.npz")
    link.symlink_to(db)
    hard = db.with_name("hard.npz")
    os.link(db, hard)
    return [str(db), f"{db.parent}/./{db.name}", str(link), str(hard)]


def test_export_onto_the_database_itself_is_refused(db_file, tmp_path):
    db = tmp_path / "demos.npz"  # a database named like an export: the dangerous case
    db.write_bytes(db_file.read_bytes())
    before = db.read_bytes()
    for out in _spellings(db):
        line = _one_error_line(_run(["db", "export", "--db", str(db), "--out", out]))
        assert "--out is the database itself" in line
        assert db.read_bytes() == before
    with MovementDatabase.open(db) as d:
        assert len(d) == len(_demos())


def test_export_onto_the_database_with_its_own_suffix(db_copy):
    line = _one_error_line(_run(["db", "export", "--db", str(db_copy), "--out", str(db_copy)]))
    assert "--out is the database itself" in line


def test_export_still_works(db_file, tmp_path):
    out = tmp_path / "e.npz"
    result = _run(["db", "export", "--db", str(db_file), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.is_file()


# ----------------------------------------------------------------------------- skills and files
def test_skill_with_a_7_joint_start_writes_no_csv(skill_dir, tmp_path):
    edited = tmp_path / "edited"
    edited.mkdir()
    for f in skill_dir.iterdir():
        (edited / f.name).write_bytes(f.read_bytes())
    meta = json.loads((edited / "skill.json").read_text())
    meta["template"]["y0"] = [*meta["template"]["y0"], 0.1, 0.2, 0.3]
    (edited / "skill.json").write_text(json.dumps(meta))
    csv = tmp_path / "t.csv"
    args = ["query", "--skill", str(edited), "--target", "0.12", "-0.12", "0.15"]
    line = _one_error_line(_run([*args, "--extrapolate", "--csv", str(csv)]))
    assert "7" in line or "shape" in line
    assert not csv.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["edited"]


def test_query_csv_columns_match_the_joints(skill_dir, tmp_path):
    csv = tmp_path / "t.csv"
    args = ["query", "--skill", str(skill_dir), "--target", "0.12", "-0.12", "0.15"]
    result = _run([*args, "--extrapolate", "--csv", str(csv), "--rate", "60"])
    assert result.exit_code == 0, result.output
    header = csv.read_text().splitlines()[0].split(",")
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert header[0] == "time_s" and len(header) == 5 and data.shape[1] == 5
    np.testing.assert_allclose(np.diff(data[:, 0]), 1 / 60, atol=1e-6)


def _deep(depth: int = 50_000) -> str:
    return "[" * depth + "]" * depth


@pytest.fixture()
def edited_files(db_file, tmp_path) -> dict[str, Path]:
    """Hand-edited files of every kind, each broken in a way a library may not foresee."""
    files: dict[str, Path] = {}
    real_text = tmp_path / "real_text.sqlite"
    with MovementDatabase.open(db_file, readonly=True) as db:
        make_v1_file(real_text, db.all())  # schema 2 refuses text in REAL columns itself
    with sqlite3.connect(real_text) as con:
        con.execute("UPDATE demonstrations SET rate_hz = 'fast', endpoint_y = 'up'")
    files["real_text"] = real_text

    csv = tmp_path / "e.csv"
    assert _run(["db", "export", "--db", str(db_file), "--out", str(csv)]).exit_code == 0
    lines = csv.read_text().splitlines()
    lines[2] = lines[2].rsplit(",", 1)[0] + "," + json.dumps(_deep())
    deep_csv = tmp_path / "deep.csv"
    deep_csv.write_text("\n".join(lines) + "\n")
    files["deep_csv"] = deep_csv

    npz = tmp_path / "e.npz"
    assert _run(["db", "export", "--db", str(db_file), "--out", str(npz)]).exit_code == 0
    with np.load(npz, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    deep_meta = arrays["metadata_json"].astype(object)
    deep_meta[0] = _deep()
    np.savez(tmp_path / "deep.npz", **{**arrays, "metadata_json": deep_meta.astype(str)})
    files["deep_npz"] = tmp_path / "deep.npz"
    np.savez(tmp_path / "scalar_names.npz", **{**arrays, "joint_names": np.array("elbow")})
    files["scalar_names_npz"] = tmp_path / "scalar_names.npz"
    return files


@pytest.mark.parametrize("verb", ["db list", "db info", "learn"])
def test_text_in_real_columns_is_one_line(edited_files, tmp_path, verb):
    args = [*verb.split(), "--db", str(edited_files["real_text"])]
    if verb == "learn":
        args += ["--out", str(tmp_path / "skill")]
    _one_error_line(_run(args))
    assert not (tmp_path / "skill").exists()


@pytest.mark.parametrize("kind", ["deep_csv", "deep_npz", "scalar_names_npz"])
def test_broken_import_files_are_one_line(edited_files, tmp_path, kind):
    db = tmp_path / "target.sqlite"
    _one_error_line(_run(["db", "import", "--db", str(db), "--in", str(edited_files[kind])]))
    assert not db.exists()


def test_deeply_nested_skill_json_is_one_line(skill_dir, tmp_path):
    edited = tmp_path / "deep"
    edited.mkdir()
    for f in skill_dir.iterdir():
        (edited / f.name).write_bytes(f.read_bytes())
    text = (edited / "skill.json").read_text()
    meta = json.loads(text)
    meta["settings"] = "@@"
    (edited / "skill.json").write_text(json.dumps(meta).replace('"@@"', _deep()))
    for verb in ("query", "reach"):
        args = [verb, "--skill", str(edited), "--target", "0.12", "-0.12", "0.15"]
        _one_error_line(_run(args + (["--camera", "oracle"] if verb == "reach" else [])))


def test_import_has_the_allow_duplicates_flag():
    result = _run(["db", "import", "--help"])
    assert result.exit_code == 0 and "--allow-duplicates" in result.output


def test_import_without_the_flag_still_imports(db_file, tmp_path):
    db = tmp_path / "new.sqlite"
    result = _run(["db", "import", "--db", str(db), "--in", str(db_file)])
    assert result.exit_code == 0, result.output
    with MovementDatabase.open(db) as d:
        assert len(d) == len(_demos())


# ----------------------------------------------------------------------------- calibrate images
def _png_header(width: int, height: int) -> bytes:
    import struct
    import zlib

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return (
        b"\x89PNG\r\n\x1a\n"
        + struct.pack(">I", len(ihdr))
        + chunk
        + struct.pack(">I", zlib.crc32(chunk))
        + b"\x00" * 64
    )


def test_calibrate_refuses_a_huge_png_before_decoding(tmp_path):
    (tmp_path / "l0.png").write_bytes(_png_header(60000, 60000))
    (tmp_path / "r0.png").write_bytes(_png_header(60000, 60000))
    args = ["calibrate", "--left", str(tmp_path / "l*.png"), "--right", str(tmp_path / "r*.png")]
    line = _one_error_line(_run([*args, "--square", "0.02", "--out", str(tmp_path / "c.json")]))
    assert "60000 x 60000" in line
    assert not (tmp_path / "c.json").exists()


def test_calibrate_refuses_a_non_regular_image(tmp_path):
    fifo = tmp_path / "l0.png"
    os.mkfifo(fifo)  # reading it would block forever
    (tmp_path / "r0.png").write_bytes(_png_header(10, 10))
    args = ["calibrate", "--left", str(fifo), "--right", str(tmp_path / "r0.png")]
    line = _one_error_line(_run([*args, "--square", "0.02", "--out", str(tmp_path / "c.json")]))
    assert "regular file" in line or "no files match" in line


def test_subprocess_ctrl_c_exits_130_with_one_line(tmp_path):
    import signal
    import time

    db = tmp_path / "t.sqlite"
    env = {**os.environ, "PYTHONPATH": SRC}
    proc = subprocess.Popen(
        [sys.executable, "-m", "gpdmp", "teach", "--db", str(db)],  # a long run
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(3.0)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (proc.returncode, stderr)
    assert stderr == "interrupted\n"
    assert not db.exists()  # the teaching was interrupted before the database was created


@pytest.mark.parametrize("verb", ["db import", "teach"])
def test_a_failed_store_leaves_no_new_database(db_file, tmp_path, monkeypatch, verb):
    import gpdmp.teach.hoap3

    def failing_add(self, demos, **_kwargs):
        raise GpdmpError("the disk said no")

    class Taught:
        demonstrations = _demos(2)

    monkeypatch.setattr(MovementDatabase, "add_many", failing_add)
    monkeypatch.setattr(gpdmp.teach.hoap3, "teach_paper_set", lambda **_k: Taught())
    db = tmp_path / "new.sqlite"
    args = ["--in", str(db_file)] if verb == "db import" else []
    line = _one_error_line(_run([*verb.split(), "--db", str(db), *args]))
    assert "the disk said no" in line
    assert list(tmp_path.iterdir()) == []


def test_a_failed_import_keeps_an_existing_database(db_copy, db_file, monkeypatch):
    def failing_add(self, demos, **_kwargs):
        raise GpdmpError("the disk said no")

    monkeypatch.setattr(MovementDatabase, "add_many", failing_add)
    _one_error_line(_run(["db", "import", "--db", str(db_copy), "--in", str(db_file)]))
    with MovementDatabase.open(db_copy) as d:
        assert len(d) == len(_demos())


def test_learn_refuses_a_folder_that_is_not_a_skill_before_learning(db_file, tmp_path, monkeypatch):
    _no_long_work(monkeypatch)
    out = tmp_path / "photos"
    out.mkdir()
    (out / "holiday.jpg").write_bytes(b"precious")
    line = _one_error_line(_run(["learn", "--db", str(db_file), "--out", str(out)]))
    assert "not a saved gpdmp skill" in line
    assert (out / "holiday.jpg").read_bytes() == b"precious"


def test_learn_replaces_an_existing_skill(db_file, skill_dir, tmp_path):
    out = tmp_path / "again"
    out.mkdir()
    for f in skill_dir.iterdir():
        (out / f.name).write_bytes(f.read_bytes())
    args = ["learn", "--db", str(db_file), "--out", str(out), "--n-basis", "6"]
    result = _run([*args, "--hyperparameters", "shared"])
    assert result.exit_code == 0, result.output
    assert json.loads((out / "skill.json").read_text())["layout"]["n_basis"] == 6


def test_a_ctrl_c_during_an_import_is_an_interruption():
    """A Ctrl-C landing in an extension's initialization surfaces as an ImportError: still 130."""
    import signal

    from gpdmp.apps.cli import errors

    previous = signal.getsignal(signal.SIGINT)
    try:
        errors.watch_interrupts()
        assert not isinstance(
            errors._as_click_exception(ImportError("initialization failed"), None),
            errors.Interrupted,
        )  # without a Ctrl-C an ImportError is an internal error
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)  # the signal is delivered before this ends
        out = errors._as_click_exception(ImportError("initialization failed"), None)
        assert isinstance(out, errors.Interrupted)
        errors.watch_interrupts()  # the next command starts without the note
        assert not errors._interrupted.is_set()
    finally:
        signal.signal(signal.SIGINT, previous)
        errors._interrupted.clear()
