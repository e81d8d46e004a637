"""The command line as a workflow and the teacher options.

Progress on a terminal only (and never with ``--quiet``), one final summary
line, no output starting with a blank line, the help's one-line descriptions
and "a typical session", consistent metavars, "does not exist" for missing
paths, the unit hints and the up-front workspace check of ``reach``, the grasp
and tick overruns it prints, ``locate`` and ``--calibration``, ``teach
--teacher/--careful-teacher``, ``evaluate --teacher/--exact-model/--sweep``. The
slow test runs calibrate -> locate -> learn --camera -> reach end to end.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

import gpdmp.apps.cli as cli
from gpdmp.apps.cli import main
from gpdmp.errors import GpdmpError
from gpdmp.learning.database import Demonstration, MovementDatabase
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.teach.hoap3 import TeachingConfig

RATE = 120.0
VERBS = ["calibrate", "db", "evaluate", "experiment", "learn", "locate", "query", "reach", "teach"]


# ----------------------------------------------------------------------------- fixtures
def _hoap3_demos() -> list[Demonstration]:
    """Minimum-jerk reaches of the HOAP-3 to a grid of goals; endpoints by FK, no camera ones."""
    robot = HOAP3()
    p, r, e = np.meshgrid(
        np.linspace(0.7, 1.4, 3), np.linspace(-0.4, -0.2, 2), np.linspace(-1.8, -1.3, 2),
        indexing="ij",
    )  # fmt: skip
    goals = np.stack([p, r, 0.3 * (p - 1.0), e], axis=-1).reshape(-1, 4)
    q0 = np.asarray(robot.initial_posture_rad)
    demos = []
    for g in goals:
        t = np.arange(round(1.2 * RATE) + 1) / RATE
        s = (t / t[-1])[:, None]
        q = q0 + (g - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
        demos.append(
            Demonstration(
                q, rate_hz=RATE, joint_names=robot.joint_names,
                endpoint=robot.forward_kinematics(q[-1]),
            )
        )  # fmt: skip
    return demos


@pytest.fixture(scope="module")
def db(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("db") / "demos.db"
    with MovementDatabase(path) as d:
        d.add_many(_hoap3_demos())
    return path


@pytest.fixture(scope="module")
def skill(db, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("skill") / "skill"
    res = CliRunner().invoke(main, ["learn", "--db", str(db), "--out", str(out), "--n-basis", "8"])
    assert res.exit_code == 0, res.output
    return out


def _inside(skill_path: Path) -> list[str]:
    """A target inside the skill's workspace: the mean of its demonstrated endpoints."""
    from gpdmp.learning.skill import Skill

    q = Skill.load(skill_path).queries
    return [f"{v:.4f}" for v in q.mean(axis=0)]


def _error(result: Any) -> str:
    """The single ``error:`` line of a failed command (exit 2, nothing on stdout)."""
    assert result.exit_code == 2, (result.exit_code, result.output)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert result.stdout == "", result.stdout
    return lines[0]


def _no_blank_start(text: str) -> None:
    assert not text.startswith("\n") and not text.startswith(" \n"), repr(text[:40])
    if text:
        assert text.splitlines()[0].strip(), repr(text[:40])


@pytest.fixture
def terminal(monkeypatch):
    """Pretend stderr is a terminal (progress is shown only there)."""
    monkeypatch.setattr(cli.progress, "_stderr_is_terminal", lambda: True)


class _NoSimulator(GpdmpError):
    pass


@pytest.fixture
def no_simulator(monkeypatch):
    """Any start of the simulator raises ``_NoSimulator`` (proves a check came first)."""
    import gpdmp.sim

    def refuse(*_a: Any, **_k: Any) -> None:
        raise _NoSimulator("the simulator was started")

    monkeypatch.setattr(gpdmp.sim, "MujocoRobot", refuse)
    monkeypatch.setattr(gpdmp.sim, "MujocoArmRobot", refuse)


# ----------------------------------------------------------------------------- help
def test_help_lists_every_verb_on_one_line_that_fits_and_a_typical_session():
    res = CliRunner().invoke(main, ["--help"], terminal_width=80)
    assert res.exit_code == 0
    out = res.output
    commands = out[out.index("Commands:") :].splitlines()[1:]
    rows = {ln.split()[0]: ln for ln in commands if ln.startswith("  ") and ln.split()}
    for verb in VERBS:
        assert verb in rows, verb
        line = rows[verb]
        assert len(line) <= 80 and "..." not in line, line
        assert cli._SHORT_HELP[verb] in line  # the whole description, not a cut one
    session = out[out.index("A typical session") :]
    order = [session.index(f"gpdmp {v}") for v in ("teach", "learn", "evaluate", "query", "reach")]
    assert order == sorted(order)
    cam = session[session.index("With the cameras") :]
    order = [cam.index(s) for s in ("gpdmp calibrate", "gpdmp locate", "--camera", "gpdmp reach")]
    assert order == sorted(order)
    assert max(len(ln) for ln in out.splitlines()) <= 80


def test_db_help_lines_fit_too():
    res = CliRunner().invoke(main, ["db", "--help"], terminal_width=80)
    assert res.exit_code == 0
    for verb in ("info", "list", "export", "import", "delete", "filter"):
        line = next(ln for ln in res.output.splitlines() if ln.startswith(f"  {verb} "))
        assert cli._SHORT_HELP[verb] in line and len(line) <= 80


METAVARS = {
    "teach": ["--db FILE", "--seed N", "--teacher FILE"],
    "learn": ["--db FILE", "--out DIR"],
    "evaluate": ["--db FILE", "--out DIR", "--seed N", "--heldout N", "--teacher FILE"],
    "query": ["--skill DIR"],
    "reach": ["--skill DIR", "--moving FILE", "--calibration FILE", "--max-time SECONDS"],
    "locate": ["--db FILE", "--calibration FILE", "--every N"],
    "calibrate": ["--out FILE"],
    "experiment": ["--out DIR", "--seed N", "--calibration FILE"],
    "db info": ["--db FILE"],
    "db export": ["--out FILE|DIR", "--db FILE"],
}


@pytest.mark.parametrize("verb", sorted(METAVARS))
def test_metavars_are_consistent(verb):
    res = CliRunner().invoke(main, [*verb.split(), "--help"], terminal_width=200)
    assert res.exit_code == 0
    for metavar in METAVARS[verb]:
        assert metavar in res.output, (verb, metavar)
    for bad in ("--seed INTEGER", "--skill PATH", "--skill DIRECTORY", "--db PATH", "--out PATH"):
        assert bad not in res.output, (verb, bad)


# ----------------------------------------------------------------------------- missing paths
MISSING = {
    "learn --db": ["learn", "--db", "MISSING", "--out", "OUT"],
    "evaluate --db": ["evaluate", "--db", "MISSING", "--out", "OUT"],
    "evaluate --teacher": ["evaluate", "--db", "DB", "--teacher", "MISSING", "--out", "OUT"],
    "db info --db": ["db", "info", "--db", "MISSING"],
    "db list --db": ["db", "list", "--db", "MISSING"],
    "db import --in": ["db", "import", "--db", "OUT.db", "--in", "MISSING"],
    "locate --db": ["locate", "--db", "MISSING", "--calibration", "MISSING"],
    "locate --calibration": ["locate", "--db", "DB", "--calibration", "MISSING"],
    "reach --skill": ["reach", "--skill", "MISSING", "--target", "0.1", "0", "0"],
    "reach --moving": ["reach", "--skill", "SKILL", "--moving", "MISSING"],
    "reach --calibration": ["reach", "--skill", "SKILL", "--calibration", "MISSING"],
    "query --skill": ["query", "--skill", "MISSING", "--target", "0.1", "0", "0"],
    "teach --teacher": ["teach", "--db", "OUT.db", "--teacher", "MISSING"],
    "experiment --calibration": ["experiment", "--out", "OUT", "--calibration", "MISSING"],
}


@pytest.mark.parametrize("case", sorted(MISSING))
def test_a_missing_path_does_not_exist(case, tmp_path, db, skill):
    subs = {
        "MISSING": str(tmp_path / "no-such-thing"),
        "OUT": str(tmp_path / "out"),
        "OUT.db": str(tmp_path / "out.db"),
        "DB": str(db),
        "SKILL": str(skill),
    }
    args = [subs.get(a, a) for a in MISSING[case]]
    line = _error(CliRunner().invoke(main, args))
    assert "does not exist" in line and "no-such-thing" in line, line
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.db").exists()


# ----------------------------------------------------------------------------- progress, summary
def test_learn_shows_progress_on_a_terminal_only_and_ends_with_a_summary(db, tmp_path, terminal):
    runner = CliRunner()
    res = runner.invoke(main, ["learn", "--db", str(db), "--out", str(tmp_path / "a")])
    assert res.exit_code == 0, res.output
    assert "learning from 12 demonstrations" in res.stderr  # the rich spinner's line
    _no_blank_start(res.stdout)
    last = res.stdout.splitlines()[-1]
    assert re.fullmatch(
        r"learn: a skill of 12 demonstrations \(endpoint\) written to .+ \(\d+\.\d s\)", last
    )
    for args in (["learn", "--quiet"], ["--quiet", "learn"], ["-q", "learn"]):
        out = tmp_path / f"q{len(args[0])}{args[0]}"
        res = runner.invoke(main, [*args, "--db", str(db), "--out", str(out)])
        assert res.exit_code == 0, res.output
        assert res.stderr == "", args
        assert res.stdout.splitlines()[-1].startswith("learn: ")


def test_no_progress_when_stderr_is_not_a_terminal(db, tmp_path):
    res = CliRunner().invoke(main, ["learn", "--db", str(db), "--out", str(tmp_path / "s")])
    assert res.exit_code == 0, res.output
    assert res.stderr == ""


class _FakeTeaching:
    """What ``teach_paper_set`` returns, with the given demonstrations."""

    def __init__(self, demos: list[Demonstration], config: Any) -> None:
        self.demonstrations = tuple(demos)
        self.dropped: tuple[Any, ...] = ()
        self.config = config

    def summary(self) -> str:
        return f"\n{len(self.demonstrations)} of 12 targets kept; dropped: none"  # blank start


@pytest.fixture
def fake_teach(monkeypatch):
    """``teach_paper_set`` replaced: records its arguments, reports progress, returns 12 demos."""
    import gpdmp.teach.hoap3

    calls: list[dict[str, Any]] = []

    def fake(seed: int = 0, config: Any = None, progress: Any = False, **_k: Any) -> Any:
        calls.append({"seed": seed, "config": config})
        if callable(progress):
            for i in range(3):
                progress(i + 1, 3)
                time.sleep(0.01)
        return _FakeTeaching(_hoap3_demos(), config)

    monkeypatch.setattr(gpdmp.teach.hoap3, "teach_paper_set", fake)
    return calls


def test_teach_progress_summary_and_no_blank_first_line(tmp_path, fake_teach, terminal):
    res = CliRunner().invoke(main, ["teach", "--db", str(tmp_path / "t.db"), "--seed", "4"])
    assert res.exit_code == 0, res.output
    assert "teaching the HOAP-3" in res.stderr
    _no_blank_start(res.stdout)
    assert res.stdout.splitlines()[0] == "12 of 12 targets kept; dropped: none"
    assert res.stdout.splitlines()[-1].startswith("teach: 12 demonstrations of the hoap3 stored")
    assert fake_teach == [{"seed": 4, "config": None}]


def test_progress_object_shown_only_on_a_terminal(monkeypatch):
    with cli._progress() as bar:  # stderr is not a terminal under pytest
        assert not bar.shown
        bar.update("a", 1, 2)
        bar.finish("a")
    monkeypatch.setattr(cli.progress, "_stderr_is_terminal", lambda: True)
    with cli._progress() as bar:
        assert bar.shown
        bar.update("starting")
        bar.finish("starting")
        count = bar.counter("counting")
        count(1, 3)
        count(3, 3)
        bar.finish("never started")  # an unknown stage is ignored


def test_db_export_progress_and_quiet(db, tmp_path, terminal):
    res = CliRunner().invoke(
        main, ["db", "export", "--db", str(db), "--out", str(tmp_path / "a.csv")]
    )
    assert res.exit_code == 0, res.output
    assert "exporting to" in res.stderr
    res = CliRunner().invoke(
        main, ["db", "export", "-q", "--db", str(db), "--out", str(tmp_path / "b.csv")]
    )
    assert res.exit_code == 0 and res.stderr == ""
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()


# ----------------------------------------------------------------------------- teacher
def test_teach_teacher_file_and_careful_teacher(tmp_path, fake_teach):
    cfg = TeachingConfig(swivel_jitter_rad=0.01)
    path = tmp_path / "teacher.json"
    cfg.to_json(path)
    runner = CliRunner()
    res = runner.invoke(main, ["teach", "--db", str(tmp_path / "a.db"), "--teacher", str(path)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(main, ["teach", "--db", str(tmp_path / "b.db"), "--careful-teacher"])
    assert res.exit_code == 0, res.output
    assert fake_teach[0]["config"] == TeachingConfig.from_json(path)
    assert fake_teach[0]["config"].swivel_jitter_rad == pytest.approx(0.01)
    assert fake_teach[1]["config"] == TeachingConfig.careful()


def test_teacher_option_errors(tmp_path, fake_teach):
    runner = CliRunner()
    good = tmp_path / "t.json"
    TeachingConfig().to_json(good)
    bad = tmp_path / "bad.json"
    bad.write_text('{"swivel_jitter_rad": "lots"}')
    both = ["teach", "--db", str(tmp_path / "x.db"), "--teacher", str(good), "--careful-teacher"]
    assert "not both" in _error(runner.invoke(main, both))
    line = _error(
        runner.invoke(main, ["teach", "--db", str(tmp_path / "x.db"), "--teacher", str(bad)])
    )
    assert "swivel_jitter_rad" in line
    panda = ["teach", "--db", str(tmp_path / "x.db"), "--careful-teacher", "--robot", "panda"]
    assert "HOAP-3" in _error(runner.invoke(main, panda))
    assert fake_teach == [] and not (tmp_path / "x.db").exists()


class _Stop(GpdmpError):
    pass


def test_evaluate_passes_the_teacher_and_the_exact_model(db, tmp_path, monkeypatch):
    import gpdmp.apps.evaluation

    seen: dict[str, Any] = {}

    def fake(demos: Any, **kwargs: Any) -> Any:
        seen.update(kwargs, n=len(demos))
        raise _Stop("stopped after the call")

    monkeypatch.setattr(gpdmp.apps.evaluation, "evaluate_skill", fake)
    path = tmp_path / "teacher.json"
    TeachingConfig.careful().to_json(path)
    args = ["evaluate", "--db", str(db), "--out", str(tmp_path / "ev"), "--teacher", str(path)]
    assert "stopped after the call" in _error(CliRunner().invoke(main, [*args, "--exact-model"]))
    assert seen["teacher"] == TeachingConfig.careful()
    assert seen["model_kinematics"] == "exact"
    assert seen["n"] == 12
    seen.clear()
    _error(CliRunner().invoke(main, ["evaluate", "--db", str(db), "--out", str(tmp_path / "ev")]))
    assert "teacher" not in seen and "model_kinematics" not in seen
    assert not (tmp_path / "ev").exists()


def test_evaluate_camera_without_camera_endpoints_says_run_locate(db, tmp_path):
    out = tmp_path / "ev"
    line = _error(
        CliRunner().invoke(main, ["evaluate", "--db", str(db), "--out", str(out), "--camera"])
    )
    assert "gpdmp locate" in line and "no demonstration has a camera-seen endpoint" in line
    assert not out.exists()
    line = _error(
        CliRunner().invoke(main, ["learn", "--db", str(db), "--out", str(out), "--camera"])
    )
    assert "gpdmp locate" in line


def test_evaluate_sweep_swivel(tmp_path, monkeypatch):
    import gpdmp.apps.evaluation
    from gpdmp.apps.evaluation import SweepResult

    calls: list[tuple[Any, ...]] = []

    def fake(jitters: Any, seeds: Any, *, base: Any, progress: Any, **options: Any) -> Any:
        calls.append((tuple(jitters), tuple(seeds), base, options))
        for k in range(len(jitters) * len(seeds)):
            progress(k + 1, len(jitters) * len(seeds))
        shape = (len(jitters), len(seeds), 1)
        loo = np.arange(np.prod(shape), dtype=float).reshape(shape) + 1.0
        return SweepResult(
            tuple(jitters), tuple(seeds), ("gp",), {"gp": "GP"}, loo, loo * 2, {"n": 1}
        )

    monkeypatch.setattr(gpdmp.apps.evaluation, "swivel_sweep", fake)
    teacher = tmp_path / "t.json"
    TeachingConfig.careful().to_json(teacher)
    out = tmp_path / "sweep"
    args = [
        "evaluate",
        "--sweep",
        "swivel",
        "--jitters",
        "0,3",
        "--seeds",
        "0,1",
        "--out",
        str(out),
    ]
    res = CliRunner().invoke(
        main, [*args, "--heldout", "5", "--teacher", str(teacher), "--exact-model"]
    )
    assert res.exit_code == 0, res.output
    (jit, seeds, base, options) = calls[0]
    assert jit == (0.0, 3.0) and seeds == (0, 1) and base == TeachingConfig.careful()
    assert options == {"n_heldout": 5, "model_kinematics": "exact"}
    data = json.loads((out / "sweep.json").read_text())
    assert data["format"] == "gpdmp-swivel-sweep/1" and data["loo_mean_mm"][1][1] == [4.0]
    assert "| swivel jitter |" in res.stdout and "3 deg" in res.stdout
    assert res.stdout.splitlines()[-1].startswith("evaluate: swivel sweep of 2 jitters x 2 seeds")
    # the defaults: jitters 0,3,5,10,15 deg, seeds 0,1,2, 30 held-out targets, the imperfect model
    res = CliRunner().invoke(main, ["evaluate", "--sweep", "swivel", "--out", str(tmp_path / "d")])
    assert res.exit_code == 0, res.output
    assert calls[1][:3] == ((0.0, 3.0, 5.0, 10.0, 15.0), (0, 1, 2), None)
    assert calls[1][3] == {"n_heldout": 30}


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--jitters", "0,x"], "'x' is not a number"),
        (["--jitters", "-1"], ">= 0"),
        (["--jitters", "inf"], ">= 0"),
        (["--seeds", "0,1.5"], "not an integer"),
        (["--seeds", ""], "at least one"),
        (["--db", "DB"], "no --db"),
        (["--camera"], "no --camera"),
        (["--heldout", "0"], "at least 1"),
    ],
)
def test_evaluate_sweep_errors(extra, needle, tmp_path, db, monkeypatch):
    import gpdmp.apps.evaluation

    monkeypatch.setattr(gpdmp.apps.evaluation, "swivel_sweep", lambda *a, **k: pytest.fail("ran"))
    extra = [str(db) if a == "DB" else a for a in extra]
    out = tmp_path / "o"
    line = _error(
        CliRunner().invoke(main, ["evaluate", "--sweep", "swivel", "--out", str(out), *extra])
    )
    assert needle in line
    assert not out.exists()


def test_evaluate_without_db_or_sweep_says_so(tmp_path):
    line = _error(CliRunner().invoke(main, ["evaluate", "--out", str(tmp_path / "o")]))
    assert "--db" in line


# ----------------------------------------------------------------------------- reach checks
class _Workspace:
    """A box workspace: (0.0, -0.3, -0.1) .. (0.25, 0.0, 0.3) m."""

    def bounds(self) -> np.ndarray:
        return np.array([[0.0, -0.3, -0.1], [0.25, 0.0, 0.3]])


@pytest.mark.parametrize(
    ("target", "unit", "metres"),
    [
        ((140.0, -200.0, 100.0), "mm", "0.140 -0.200 0.100"),
        ((14.0, -20.0, 10.0), "cm", "0.140 -0.200 0.100"),
        ((0.5, 0.5, 0.5), None, None),  # outside, but not a unit slip
        ((0.1, -0.1, 0.1), None, None),  # inside
    ],
)
def test_unit_hint(target, unit, metres):
    hint = cli._unit_hint(target, _Workspace())
    if unit is None:
        assert hint is None
    else:
        assert hint is not None and f"looks like {unit}" in hint and metres in hint
        assert "metres" in hint


def test_no_unit_hint_when_no_unit_slip_explains_the_target():
    class Small:  # a 5 cm box
        def bounds(self) -> np.ndarray:
            return np.array([[0.10, -0.10, 0.00], [0.15, -0.05, 0.05]])

    assert cli._unit_hint((90.0, 90.0, 90.0), Small()) is None  # 0.09 m off in mm, 0.9 in cm
    assert "looks like mm" in cli._unit_hint((120.0, -70.0, 20.0), Small())


def test_unit_hint_with_a_real_workspace(skill):
    from gpdmp.learning.skill import Skill

    ws = Skill.load(skill).workspace
    centre = ws.bounds().mean(axis=0)
    assert cli._unit_hint(centre, ws) is None
    assert "looks like mm" in cli._unit_hint(centre * 1000, ws)
    assert "looks like cm" in cli._unit_hint(centre * 100, ws)


def test_reach_refuses_outside_the_workspace_before_the_simulator(skill, no_simulator):
    runner = CliRunner()
    inside = np.array(_inside(skill), dtype=float)
    far = ["reach", "--skill", str(skill), "--target", "0.5", "0.5", "0.5"]
    line = _error(runner.invoke(main, far))
    assert "outside the skill's workspace" in line and "--extrapolate" in line
    cm = [f"{v * 100:.2f}" for v in inside]
    line = _error(runner.invoke(main, ["reach", "--skill", str(skill), "--target", *cm]))
    assert "looks like cm" in line and "did you mean --target" in line
    line = _error(
        runner.invoke(main, ["reach", "--skill", str(skill), "--target", "140", "0", "0"])
    )
    assert "mm or cm" in line  # beyond the ±100 m bound: the bound's own hint
    # with --extrapolate (or inside the workspace) the check passes and the simulator starts
    res = runner.invoke(main, [*far, "--extrapolate"])
    assert res.exit_code == 2 and "the simulator was started" in res.stderr
    assert "note: the target is outside the skill's workspace: extrapolating" in res.stdout
    res = runner.invoke(main, ["reach", "--skill", str(skill), "--target", *_inside(skill)])
    assert res.exit_code == 2 and "the simulator was started" in res.stderr


def test_reach_checks_every_waypoint_of_a_moving_target(skill, tmp_path, no_simulator):
    x, y, z = _inside(skill)
    csv = tmp_path / "path.csv"
    csv.write_text(f"time_s,x_m,y_m,z_m\n0,{x},{y},{z}\n1,0.5,0.5,0.5\n")
    line = _error(CliRunner().invoke(main, ["reach", "--skill", str(skill), "--moving", str(csv)]))
    assert "waypoint 2 of --moving" in line


def test_reach_calibration_errors(skill, tmp_path, no_simulator):
    bad = tmp_path / "cal.json"
    bad.write_text("{not json")
    args = ["reach", "--skill", str(skill), "--target", *_inside(skill), "--calibration", str(bad)]
    assert "invalid JSON" in _error(CliRunner().invoke(main, args))
    line = _error(CliRunner().invoke(main, [*args, "--camera", "oracle"]))
    assert "--camera oracle does not use one" in line


def test_overruns_counts_the_ticks_over_the_budget():
    class Log:
        control_s = np.array([0.001, 0.009, np.nan, 0.020, 0.004])
        estimate_s = np.array([0.0, 0.0, 0.05, np.nan, 0.006])

    over = cli._overruns(Log())
    assert over["ticks"] == 4
    assert over["controller"] == (2, pytest.approx(0.020))
    assert over["with_estimator"] == (3, pytest.approx(0.020))
    assert cli._overruns(Log(), budget_s=1.0)["controller"] == (0, None)


def test_reach_prints_the_grasp_the_error_the_ticks_and_a_summary(skill):
    """The small skill is too uncertain at its centre: --extrapolate answers, the reach is done."""
    args = ["reach", "--skill", str(skill), "--target", *_inside(skill), "--camera", "oracle"]
    res = CliRunner().invoke(main, [*args, "--extrapolate"])
    assert res.exit_code == 0, res.output
    out = res.stdout
    _no_blank_start(out)
    assert "outcome: done" in out
    assert re.search(r"^grasp: the ball is held$", out, re.M)
    err = re.search(r"^final hand error: (\d+\.\d) mm", out, re.M)
    assert err is not None and float(err.group(1)) < 30.0
    assert "per-tick timing over" in out
    m = re.search(
        r"^ticks over the 8\.33 ms budget: controller (\d+)(?: \(max (\d+\.\d+) ms\))? of (\d+)",
        out,
        re.M,
    )
    assert m is not None, out
    n_over, n_ticks = int(m.group(1)), int(m.group(3))
    assert 0 <= n_over <= n_ticks and n_ticks > 100 and (m.group(2) is None) == (n_over == 0)
    if m.group(2) is not None:
        assert float(m.group(2)) > 8.33
    last = out.splitlines()[-1]
    assert re.fullmatch(
        rf"reach: done, ball held, final hand error {err.group(1)} mm, {n_over} controller "
        r"ticks over 8\.33 ms \(\d+\.\d s\)",
        last,
    ), last
    assert res.stderr == ""


def test_reach_without_extrapolate_stops_safely_and_says_which_option(skill):
    args = ["reach", "--skill", str(skill), "--target", *_inside(skill), "--camera", "oracle"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 1, res.output
    assert "STOPPED (query_refused)" in res.stdout and "--extrapolate" in res.stdout
    assert "extrapolate=True" not in res.stdout
    assert "grasp: the ball is NOT held" in res.stdout
    assert res.stdout.splitlines()[-1].startswith("reach: stopped (query_refused), ball not held")


def test_experiment_passes_the_calibration(tmp_path, monkeypatch):
    import gpdmp.apps.experiment

    seen: dict[str, Any] = {}

    def fake(out_dir: Any, **kwargs: Any) -> Any:
        seen.update(kwargs)
        raise _Stop("stopped")

    monkeypatch.setattr(gpdmp.apps.experiment, "run_experiment", fake)
    cal = tmp_path / "cal.json"
    cal.write_text("{}")
    res = CliRunner().invoke(
        main, ["experiment", "--out", str(tmp_path / "e"), "--calibration", str(cal)]
    )
    _error(res)
    assert seen["calibration"] == str(cal) and seen["progress"] is False  # not a terminal
    assert not (tmp_path / "e").exists()


def test_run_experiment_refuses_a_bad_calibration_before_anything(tmp_path):
    from gpdmp.apps.experiment import run_experiment
    from gpdmp.errors import VisionError

    bad = tmp_path / "cal.json"
    bad.write_text("[1, 2]")
    with pytest.raises(VisionError):
        run_experiment(tmp_path / "out", quick=True, calibration=bad, progress=False)
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- locate
def test_locate_needs_a_calibration_for_the_hoap3(db, no_simulator):
    line = _error(CliRunner().invoke(main, ["locate", "--db", str(db)]))
    assert "--calibration FILE is needed" in line and "gpdmp calibrate" in line


def test_locate_refuses_a_bad_calibration_before_the_simulator(db, tmp_path, no_simulator):
    bad = tmp_path / "cal.json"
    bad.write_text("{}")
    line = _error(CliRunner().invoke(main, ["locate", "--db", str(db), "--calibration", str(bad)]))
    assert "the simulator was started" not in line
    with MovementDatabase.open(db) as d:
        assert all(x.camera_endpoint is None for x in d.all())


# ----------------------------------------------------------------------------- the workflow
def _render_chessboards(folder: Path, n: int) -> tuple[tuple[int, int], float]:
    """Chessboard pairs as the HOAP-3's eyes see them in the simulator, written as PNG files."""
    import cv2

    from gpdmp.perception import Chessboard, StereoRig, chessboard_poses
    from gpdmp.sim import MujocoRobot, SceneConfig

    scene = SceneConfig.paper(antialias_samples=4, plate_distance_m=None, plate_marks=False)
    sim = MujocoRobot(scene=scene)
    try:
        sim.set_ball((2.0, 2.0, -2.0))  # out of sight
        sim.set_head_joints([0.0, -0.3])
        spec = sim.scene.chessboard
        board = Chessboard(*spec.inner_corners, spec.square_m)
        poses = chessboard_poses(
            StereoRig.perfect(sim.kinematics), sim.read_head(), board, n, max_tilt_deg=45.0, seed=0
        )
        for i, pose in enumerate(poses):
            sim.pose_chessboard(pose)
            left, right = sim.grab_images()
            cv2.imwrite(str(folder / f"left_{i:02d}.png"), cv2.cvtColor(left, cv2.COLOR_RGB2BGR))
            cv2.imwrite(str(folder / f"right_{i:02d}.png"), cv2.cvtColor(right, cv2.COLOR_RGB2BGR))
    finally:
        sim.close()
    return tuple(spec.inner_corners), float(spec.square_m)


@pytest.mark.slow
def test_calibrate_locate_learn_camera_reach(tmp_path):
    """The camera workflow end to end: the camera-trained skill reaches the true ball.

    The cameras see every endpoint ~5 cm off (the paper's bias); learned on those
    and reaching with the same calibrated cameras, the bias cancels and the hand
    ends within a few mm of the true ball.
    """
    runner = CliRunner()
    db = tmp_path / "demos.db"
    res = runner.invoke(main, ["teach", "--db", str(db)])
    assert res.exit_code == 0, res.output
    images = tmp_path / "images"
    images.mkdir()
    (cols, rows), square = _render_chessboards(images, 6)
    cal = tmp_path / "cal.json"
    res = runner.invoke(
        main,
        [
            "calibrate", "--left", f"{images}/left_*.png", "--right", f"{images}/right_*.png",
            "--board", f"{cols}x{rows}", "--square", str(square), "--subpix-window", "4",
            "--out", str(cal),
        ],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert res.stdout.splitlines()[-1].startswith("calibrate: stereo RMS")

    res = runner.invoke(
        main, ["locate", "--db", str(db), "--calibration", str(cal), "--every", "14"]
    )
    assert res.exit_code == 0, res.output
    m = re.search(r"^located (\d+) of (\d+) endpoints", res.stdout, re.M)
    assert m is not None and int(m.group(2)) >= 10 and int(m.group(1)) >= int(m.group(2)) - 2, (
        res.stdout
    )
    shift = re.search(r"camera-seen minus kinematic endpoint: mean (\d+\.\d) mm", res.stdout)
    assert shift is not None and 20.0 < float(shift.group(1)) < 120.0  # the cameras' bias
    with MovementDatabase.open(db) as d:
        assert sum(x.camera_endpoint is not None for x in d.all()) == int(m.group(1))

    skill = tmp_path / "skill-camera"
    res = runner.invoke(main, ["learn", "--db", str(db), "--camera", "--out", str(skill)])
    assert res.exit_code == 0, res.output
    assert "query: camera_endpoint" in res.stdout and "left out" in res.stdout

    with MovementDatabase.open(db) as d:  # the ball where a located demonstration ended
        ends = np.array([x.endpoint for x in d.all() if x.camera_endpoint is not None])
    target = ends[np.argmin(np.linalg.norm(ends - ends.mean(axis=0), axis=1))]
    args = ["reach", "--skill", str(skill), "--calibration", str(cal), "--vision-every", "4"]
    res = runner.invoke(main, [*args, "--target", *[f"{v:.4f}" for v in target]])
    assert res.exit_code == 0, res.output
    assert "calibrated (" in res.stdout and "grasp: the ball is held" in res.stdout
    err = re.search(r"^final hand error: (\d+\.\d) mm \(to the true ball\)", res.stdout, re.M)
    assert err is not None and float(err.group(1)) < 20.0, res.stdout
    assert res.stdout.splitlines()[-1].startswith("reach: done, ball held")


@pytest.mark.slow
def test_locate_with_the_fixed_pair_of_another_arm(tmp_path):
    """The Panda has no head: the scene's fixed pair (exact) locates the ball in its hand."""
    runner = CliRunner()
    db = tmp_path / "panda.db"
    res = runner.invoke(main, ["teach", "--db", str(db), "--robot", "panda"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(main, ["locate", "--db", str(db), "--every", "20"])
    assert res.exit_code == 0, res.output
    m = re.search(
        r"^located (\d+) of (\d+) endpoints with the cameras of the panda", res.stdout, re.M
    )
    assert m is not None, res.stdout
    located, tried = int(m.group(1)), int(m.group(2))
    assert 1 <= located <= tried
    shift = re.search(r"kinematic endpoint: mean (\d+\.\d) mm", res.stdout)
    assert shift is not None and float(shift.group(1)) < 10.0  # the exact pair: no bias
    with MovementDatabase.open(db) as d:
        assert sum(x.camera_endpoint is not None for x in d.all()) == located
    assert res.stdout.splitlines()[-1].startswith(f"locate: {located} camera-seen endpoints")


def test_query_hints_units_and_writes_at_the_skills_own_rate(tmp_path) -> None:
    """A target typed in cm gets a unit hint; --csv defaults to the demonstrations' rate."""
    import numpy as np
    from click.testing import CliRunner

    from gpdmp.apps.cli import main
    from gpdmp.learning.database import Demonstration, MovementDatabase
    from gpdmp.robot.hoap3 import HOAP3

    robot, rate = HOAP3(), 100.0
    q0 = np.asarray(robot.initial_posture_rad)
    rng = np.random.default_rng(0)
    demos = []
    for _ in range(12):
        g = q0 + rng.uniform([-0.3, -0.2, -0.1, -0.6], [0.1, 0.0, 0.1, -0.2])
        s = np.linspace(0.0, 1.0, 101)[:, None]
        q = q0 + (g - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
        demos.append(Demonstration(q, rate_hz=rate, endpoint=robot.forward_kinematics(q[-1])))
    db, skill = tmp_path / "d.db", tmp_path / "s"
    with MovementDatabase(db) as d:
        d.add_many(demos)
    runner = CliRunner()
    learned = runner.invoke(main, ["learn", "--db", str(db), "--out", str(skill), "--n-basis", "5"])
    assert learned.exit_code == 0, learned.output
    target = demos[0].endpoint
    cm = [f"{100 * v:.2f}" for v in target]
    hinted = runner.invoke(main, ["query", "--skill", str(skill), "--target", *cm])
    assert hinted.exit_code == 2 and "cm" in hinted.output, hinted.output
    csv = tmp_path / "q.csv"
    ok = runner.invoke(
        main,
        [
            "query",
            "--skill",
            str(skill),
            "--target",
            *map(str, target),
            "--csv",
            str(csv),
            "--extrapolate",
        ],
    )
    assert ok.exit_code == 0, ok.output
    t = np.loadtxt(csv, delimiter=",", skiprows=1)[:, 0]
    np.testing.assert_allclose(np.diff(t), 1.0 / rate, rtol=1e-6)
