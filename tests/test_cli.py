"""The command line's shared behaviour: one-line errors, early output checks, refinement."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from gpdmp import __version__
from gpdmp.apps.cli import main
from gpdmp.core.dmp import DMP
from gpdmp.errors import GpdmpError
from gpdmp.learning.database import Demonstration, MovementDatabase
from gpdmp.learning.skill import Skill
from gpdmp.robot.hoap3 import HOAP3

RATE = 120.0


def test_version():
    result = CliRunner().invoke(main, ["--version"])
    assert result.exit_code == 0
    assert __version__ in result.output


def test_unknown_verb_exits_2():
    result = CliRunner().invoke(main, ["no-such-verb"])
    assert result.exit_code == 2


def test_no_arguments_still_show_the_help():
    for args in ([], ["db"]):
        result = CliRunner().invoke(main, args)
        assert "Usage:" in result.output and "Commands:" in result.output, args


# ----------------------------------------------------------------------------- fixtures
def _hoap3_demos(n_pitch: int = 3, n_roll: int = 2, n_elbow: int = 2) -> list[Demonstration]:
    """Minimum-jerk reaches from the initial posture to a grid of goals, endpoints by FK."""
    robot = HOAP3()
    p, r, e = np.meshgrid(
        np.linspace(0.7, 1.4, n_pitch),
        np.linspace(-0.4, -0.2, n_roll),
        np.linspace(-1.8, -1.3, n_elbow),
        indexing="ij",
    )
    goals = np.stack([p, r, 0.3 * (p - 1.0), e], axis=-1).reshape(-1, 4)
    q0 = np.asarray(robot.initial_posture_rad)
    demos = []
    for g in goals:
        t = np.arange(round(1.2 * RATE) + 1) / RATE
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
def hoap3_db(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("db") / "demos.sqlite"
    with MovementDatabase(path) as db:
        db.add_many(_hoap3_demos())
    return path


@pytest.fixture(scope="module")
def toy_skill(tmp_path_factory) -> Path:
    t = np.linspace(0.0, 1.0, 61)[:, None]
    mj = 10 * t**3 - 15 * t**4 + 6 * t**5
    targets = np.array([[x, y, 0.1] for x in (0.1, 0.15, 0.2) for y in (-0.1, 0.0, 0.1)])
    goals = np.column_stack([targets[:, 0] * 3, targets[:, 1] * 2])
    skill = Skill.from_dmps(targets, [DMP.fit(mj * g, 1 / 60, 6) for g in goals])
    return skill.save(tmp_path_factory.mktemp("skill") / "toy")


@pytest.fixture(scope="module")
def broken_skill(toy_skill, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("broken") / "skill"
    folder.mkdir()
    for f in toy_skill.iterdir():
        (folder / f.name).write_bytes(f.read_bytes())
    data = (folder / "data.npz").read_bytes()
    (folder / "data.npz").write_bytes(data[: len(data) // 2])
    return folder


def _one_error_line(result) -> str:
    """The single stderr line of a failed command (exit code 2, nothing on stdout)."""
    assert result.exit_code == 2, (result.exit_code, result.output)
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: "), result.stderr
    assert result.stdout.strip() == "", result.stdout  # (a transient progress bar leaves "\n")
    return lines[0]


# ----------------------------------------------------------------------------- one-line errors
USAGE_ERRORS = {
    "bad number": (["query", "--skill", "SKILL", "--target", "a", "0", "0"], "--target"),
    "bad rate": (["query", "--skill", "SKILL", "--target", "0", "0", "0", "--rate", "x"], "--rate"),
    "too few values": (["reach", "--skill", "SKILL", "--target", "0", "0"], "--target"),
    "missing option": (["learn", "--out", "OUT"], "--db"),
    "folder for a file": (["db", "info", "--db", "TMP"], "directory"),
    "folder for the database": (["evaluate", "--db", "TMP"], "directory"),
    "bad seed": (["teach", "--db", "OUT", "--seed", "x"], "--seed"),
    "missing calibration option": (["calibrate", "--left", "a*.png"], "--right"),
    "bad choice": (["reach", "--skill", "SKILL", "--camera", "fisheye"], "--camera"),
    "unknown option": (["--bogus"], "--bogus"),
    "unknown verb": (["nope"], "nope"),
    "unknown sub-verb": (["db", "nope"], "nope"),
}


def _args(args: list[str], tmp_path: Path, skill: Path) -> list[str]:
    subs = {"SKILL": str(skill), "TMP": str(tmp_path), "OUT": str(tmp_path / "out")}
    return [subs.get(a, a) for a in args]


@pytest.mark.parametrize("case", sorted(USAGE_ERRORS))
def test_usage_error_is_one_line_exit_2(case, tmp_path, toy_skill):
    args, needle = USAGE_ERRORS[case]
    line = _one_error_line(CliRunner().invoke(main, _args(args, tmp_path, toy_skill)))
    assert needle in line
    assert "Usage:" not in line


def _junk(tmp_path: Path) -> Path:
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"\x00\x01 not a database " * 20)
    return junk


GPDMP_ERRORS = {
    "damaged skill (query)": (["query", "--skill", "BROKEN", "--target", "0.1", "0", "0.1"], "npz"),
    "damaged skill (reach)": (
        ["reach", "--skill", "BROKEN", "--target", "0.1", "0", "0.1", "--camera", "oracle"],
        "npz",
    ),
    "outside the workspace": (
        ["query", "--skill", "SKILL", "--target", "0.5", "0.5", "0.5"],
        "--extrapolate",
    ),
    "junk database (info)": (["db", "info", "--db", "JUNK"], "JUNK"),
    "junk database (learn)": (["learn", "--db", "JUNK", "--out", "OUT"], "JUNK"),
    "junk database (evaluate)": (["evaluate", "--db", "JUNK", "--out", "OUT"], "JUNK"),
    "import into itself": (["db", "import", "--db", "JUNK", "--in", "JUNK"], "same file"),
    "log suffix": (
        ["reach", "--skill", "SKILL", "--target", "0.1", "0", "0.1", "--log", "LOG.txt"],
        ".npz or .json",
    ),
    "log folder missing": (
        ["reach", "--skill", "SKILL", "--target", "0.1", "0", "0.1", "--log", "MISSING/l.npz"],
        "does not exist",
    ),
    "video folder missing": (
        ["reach", "--skill", "SKILL", "--target", "0.1", "0", "0.1", "--video", "MISSING/v.gif"],
        "does not exist",
    ),
}


@pytest.mark.parametrize("case", sorted(GPDMP_ERRORS))
def test_gpdmp_error_is_one_line_exit_2(case, tmp_path, toy_skill, broken_skill):
    args, needle = GPDMP_ERRORS[case]
    junk = _junk(tmp_path)
    subs = {
        "BROKEN": str(broken_skill),
        "JUNK": str(junk),
        "LOG.txt": str(tmp_path / "log.txt"),
        "MISSING/l.npz": str(tmp_path / "missing" / "l.npz"),
        "MISSING/v.gif": str(tmp_path / "missing" / "v.gif"),
    }
    args = [subs.get(a, a) for a in _args(args, tmp_path, toy_skill)]
    line = _one_error_line(CliRunner().invoke(main, args))
    assert needle.replace("JUNK", str(junk)) in line
    assert "extrapolate=True" not in line
    assert not (tmp_path / "missing").exists()


def test_import_into_itself_leaves_the_database_alone(hoap3_db, tmp_path):
    copy = tmp_path / "copy.sqlite"
    copy.write_bytes(hoap3_db.read_bytes())
    line = _one_error_line(
        CliRunner().invoke(
            main, ["db", "import", "--db", str(copy), "--in", f"{tmp_path}/./copy.sqlite"]
        )
    )
    assert "same file" in line
    with MovementDatabase.open(copy) as db:
        assert len(db) == len(_hoap3_demos())


# ----------------------------------------------------------------------------- early checks
def test_evaluate_checks_the_output_folder_before_computing(hoap3_db, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = CliRunner().invoke(
        main, ["evaluate", "--db", str(hoap3_db), "--out", f"{blocker}/sub"]
    )
    line = _one_error_line(result)  # stdout empty: no table was computed
    assert "--out" in line and "sub" in line


def test_teach_failure_leaves_no_database_file(tmp_path, monkeypatch):
    import gpdmp.teach.hoap3

    def failing_teach(**_kwargs):
        raise GpdmpError("the teacher fell over")

    monkeypatch.setattr(gpdmp.teach.hoap3, "teach_paper_set", failing_teach)
    db = tmp_path / "demos.sqlite"
    line = _one_error_line(CliRunner().invoke(main, ["teach", "--db", str(db)]))
    assert "fell over" in line
    assert list(tmp_path.iterdir()) == []


def test_teach_refuses_a_full_database_before_teaching(hoap3_db, monkeypatch):
    import gpdmp.teach.hoap3

    def must_not_run(**_kwargs):
        raise AssertionError("taught although the database is full")

    monkeypatch.setattr(gpdmp.teach.hoap3, "teach_paper_set", must_not_run)
    line = _one_error_line(CliRunner().invoke(main, ["teach", "--db", str(hoap3_db)]))
    assert "--append" in line


def test_reach_max_time_default_is_the_config_default():
    from gpdmp.apps.cli import REACH_MAX_TIME_S
    from gpdmp.reach.controller import ReachConfig

    assert ReachConfig.max_time_s == ReachConfig().max_time_s == REACH_MAX_TIME_S
    result = CliRunner().invoke(main, ["reach", "--help"], terminal_width=200)
    assert result.exit_code == 0
    line = next(ln for ln in result.output.splitlines() if "--max-time" in ln)
    assert f"[default: {REACH_MAX_TIME_S}]" in line
    assert "ReachConfig" not in result.output


# ----------------------------------------------------------------------------- --refine
def test_learn_refine_and_query_refines(hoap3_db, tmp_path):
    runner = CliRunner()
    common = ["--db", str(hoap3_db), "--hyperparameters", "shared", "--n-basis", "5"]
    plain, refined = tmp_path / "plain", tmp_path / "refined"
    res = runner.invoke(main, ["learn", *common, "--out", str(plain)])
    assert res.exit_code == 0, res.output
    assert "refinement" not in res.output
    res = runner.invoke(main, ["learn", *common, "--out", str(refined), "--refine"])
    assert res.exit_code == 0, res.output
    assert "kinematic refinement on" in res.output
    assert json.loads((refined / "skill.json").read_text())["refine"] is True
    assert json.loads((plain / "skill.json").read_text())["refine"] is False

    queries = Skill.load(plain).queries
    target = 0.5 * (queries[0] + queries[1])  # between two demonstrations
    answers = {}
    for name, folder in (("plain", plain), ("refined", refined)):
        args = ["query", "--skill", str(folder), "--target", *map(str, target), "--json"]
        res = runner.invoke(main, [*args, "--extrapolate"])
        assert res.exit_code == 0, res.output
        answers[name] = json.loads(res.stdout)
    assert answers["plain"]["refined"] is False
    assert answers["refined"]["refined"] is True
    expected = Skill.load(refined, kinematics=HOAP3()).query(target, extrapolate=True)
    np.testing.assert_allclose(answers["refined"]["goal_rad"], expected.goal, atol=1e-12)
