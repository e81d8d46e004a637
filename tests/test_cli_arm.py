"""The command line for any arm: --robot/--tip on teach, learn, evaluate, query, reach.

Everything goes through click's CliRunner, as a user types it. The Panda is the
built-in 7-joint arm; the 6-joint arm is tests/data/arm6.urdf (tip ``tool0``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from gpdmp.apps.cli import main
from gpdmp.errors import SkillError
from gpdmp.learning.database import MovementDatabase
from gpdmp.learning.skill import HASH_KEY, Skill, SkillRobot, content_hash
from gpdmp.robot.arm import load_arm

# the module-scoped fixtures are computed once: every test of this file on one worker
pytestmark = pytest.mark.xdist_group("cli_arm")


ARM6 = Path(__file__).resolve().parent / "data" / "arm6.urdf"
PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))


def _run(args: list[str]):
    return CliRunner().invoke(main, [str(a) for a in args])


def _ok(args: list[str]) -> str:
    result = _run(args)
    assert result.exit_code == 0, (args, result.output)
    return result.output


def _error_line(args: list[str]) -> str:
    """The one stderr line of a refused command (exit 2, no traceback)."""
    result = _run(args)
    assert result.exit_code == 2, (args, result.output)
    assert "Traceback" not in result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def _endpoint(db_path: Path, index: int) -> np.ndarray:
    with MovementDatabase.open(db_path, readonly=True) as db:
        return np.asarray(db.all()[index].endpoint, dtype=float)


def _hand_line(output: str) -> tuple[np.ndarray, float]:
    m = re.search(
        r"hand at the goal \(.*\): \(([-\d.]+), ([-\d.]+), ([-\d.]+)\) m, ([\d.]+) mm", output
    )
    assert m, output
    return np.array([float(m.group(i)) for i in (1, 2, 3)]), float(m.group(4))


def _goal(output: str, names: tuple[str, ...]) -> np.ndarray:
    line = next(ln for ln in output.splitlines() if ln.startswith("goal (rad):"))
    values = dict(re.findall(r"(\w+)=([-+\d.]+)", line))
    assert tuple(values) == names, line
    return np.array([float(values[n]) for n in names])


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def panda_db(tmp_path_factory) -> Path:
    db = tmp_path_factory.mktemp("panda") / "d.db"
    out = _ok(["teach", "--robot", "panda", "--db", db])
    assert "stored" in out and "panda_joint1" in out
    return db


@pytest.fixture(scope="module")
def panda_skill(panda_db) -> Path:
    """``gpdmp learn`` without --robot: the Panda is recognised by the database's joints."""
    skill = panda_db.parent / "s"
    out = _ok(["learn", "--db", panda_db, "--out", skill])
    assert "robot: panda, 7 joints" in out and "GP mean: constant" in out
    return skill


@pytest.fixture(scope="module")
def arm6_db(tmp_path_factory) -> Path:
    db = tmp_path_factory.mktemp("arm6") / "a6.db"
    out = _ok(["teach", "--robot", ARM6, "--tip", "tool0", "--db", db])
    assert "joints: joint1, joint2, joint3, joint4, joint5, joint6" in out
    return db


# ----------------------------------------------------------------------------- the Panda
def test_teach_panda_stores_the_descriptions_joint_names(panda_db):
    with MovementDatabase.open(panda_db, readonly=True) as db:
        info = db.info()
        first = db.all()[0]
    assert [tuple(s) for s in info.joint_sets] == [PANDA_JOINTS]
    assert info.count > 100
    arm = load_arm("panda")
    # the stored endpoint is where the Panda's kinematics put the final posture
    assert np.allclose(arm.forward_kinematics(first.positions[-1]), first.endpoint, atol=1e-9)


def test_learn_records_the_panda(panda_skill):
    skill = Skill.load(panda_skill)
    arm = load_arm("panda")
    assert skill.robot == SkillRobot("panda", PANDA_JOINTS, arm.description_hash)
    assert skill.settings["gp_options"]["mean"] == "constant"
    meta = json.loads((panda_skill / "skill.json").read_text())
    assert meta["robot"]["description_hash"] == arm.description_hash
    skill.check_robot(arm)  # no error


def test_query_prints_the_hand_position_and_deviation(panda_db, panda_skill):
    target = _endpoint(panda_db, 40)
    out = _ok(["query", "--skill", panda_skill, "--robot", "panda", "--target", *target])
    hand, deviation_mm = _hand_line(out)
    # independently: FK of the printed goal
    fk = load_arm("panda").forward_kinematics(_goal(out, PANDA_JOINTS))
    assert np.allclose(hand, fk, atol=2e-4)  # the goal is printed to 1e-4 rad
    assert deviation_mm == pytest.approx(np.linalg.norm(hand - target) * 1e3, abs=0.3)
    assert deviation_mm < 25.0  # the pure GP, a demonstrated target
    # the default robot is the one the skill records; --json carries the same numbers
    data = json.loads(_ok(["query", "--skill", panda_skill, "--target", *target, "--json"]))
    assert data["robot"] == "panda"
    assert np.allclose(data["hand_m"], load_arm("panda").forward_kinematics(data["goal_rad"]))
    assert data["hand_deviation_mm"] == pytest.approx(
        np.linalg.norm(np.array(data["hand_m"]) - target) * 1e3
    )


def test_learn_refine_for_the_panda_is_the_calibrated_refinement(panda_db, panda_skill, tmp_path):
    out = _ok(["learn", "--db", panda_db, "--out", tmp_path / "r", "--robot", "panda", "--refine"])
    assert "kinematic refinement on (calibrated)" in out
    skill = Skill.load(tmp_path / "r", kinematics=load_arm("panda"))
    assert skill.refine and skill.settings["refinement"] == "calibrated"
    target = _endpoint(panda_db, 40)
    refined = _hand_line(
        _ok(["query", "--skill", tmp_path / "r", "--robot", "panda", "--target", *target])
    )[1]
    pure = _hand_line(
        _ok(["query", "--skill", panda_skill, "--robot", "panda", "--target", *target])
    )[1]
    assert refined < 1.0 < pure


def test_evaluate_panda_quick(panda_db, tmp_path):
    # a subset of the teaching set, so that the test stays short
    small = tmp_path / "small.db"
    with MovementDatabase.open(panda_db, readonly=True) as db, MovementDatabase(small) as out:
        out.add_many(db.all()[::6])
    out_dir = tmp_path / "ev"
    args = ["evaluate", "--robot", "panda", "--db", small, "--quick", "--no-curve"]
    out = _ok([*args, "--heldout", "5", "--out", out_dir])
    assert "robot: panda, 7 joints" in out
    assert "refinement aimed at the model's image of the target" in out  # gp_calibrated
    result = json.loads((out_dir / "evaluation.json").read_text())
    methods = result["methods"]
    assert {"gp", "gp_calibrated", "gp_canonical"} <= set(methods)
    # the calibrated refinement (what `learn --refine` builds) beats the pure GP
    gp_cal = methods["gp_calibrated"]["loo"]["mean_error_mm"]
    assert gp_cal < methods["gp"]["loo"]["mean_error_mm"]
    assert methods["gp_calibrated"]["heldout"]["n"] == 5


# ----------------------------------------------------------------------------- a 6-joint URDF
def test_arm6_urdf_teach_learn_query(arm6_db, tmp_path):
    with MovementDatabase.open(arm6_db, readonly=True) as db:
        names = tuple(db.all()[0].joint_names)
    assert names == tuple(f"joint{i}" for i in range(1, 7))
    robot = ["--robot", ARM6, "--tip", "tool0"]
    out = _ok(["learn", "--db", arm6_db, "--out", tmp_path / "s6", *robot])
    assert "robot: arm6, 6 joints" in out
    arm = load_arm(ARM6, tip="tool0")
    assert Skill.load(tmp_path / "s6").robot.description_hash == arm.description_hash
    target = _endpoint(arm6_db, 70)
    out = _ok(["query", "--skill", tmp_path / "s6", *robot, "--target", *target])
    hand, deviation_mm = _hand_line(out)
    assert np.allclose(hand, arm.forward_kinematics(_goal(out, names)), atol=2e-4)
    assert deviation_mm < 25.0
    csv = tmp_path / "t.csv"
    _ok(["query", "--skill", tmp_path / "s6", *robot, "--target", *target, "--csv", csv])
    assert csv.read_text().splitlines()[0] == "time_s," + ",".join(f"{n}_rad" for n in names)
    # the same file with another tip is another arm: refused by the description hash
    line = _error_line(
        [
            "query",
            "--skill",
            tmp_path / "s6",
            "--robot",
            ARM6,
            "--tip",
            "link6",
            "--target",
            *target,
        ]
    )
    assert "hash" in line and "arm6" in line
    # --refine needs the arm's kinematics: the joints are no built-in arm's
    line = _error_line(["learn", "--db", arm6_db, "--out", tmp_path / "x", "--refine"])
    assert "--robot" in line and "joint1" in line
    assert not (tmp_path / "x").exists()
    # and a refined skill is not queried without them
    _ok(["learn", "--db", arm6_db, "--out", tmp_path / "r6", "--refine", *robot])
    line = _error_line(["query", "--skill", tmp_path / "r6", "--target", *target])
    assert "--robot" in line and "arm6" in line


# ----------------------------------------------------------------------------- refusals
def test_a_skill_for_another_robot_is_refused(panda_db, panda_skill, tmp_path):
    target = [str(v) for v in _endpoint(panda_db, 3)]
    line = _error_line(["query", "--skill", panda_skill, "--robot", "hoap3", "--target", *target])
    assert "'panda'" in line and "'hoap3'" in line and "7 joints" in line
    line = _error_line(["reach", "--skill", panda_skill, "--robot", "hoap3", "--target", *target])
    assert "'panda'" in line and "'hoap3'" in line
    line = _error_line(
        ["query", "--skill", panda_skill, "--robot", ARM6, "--tip", "tool0", "--target", *target]
    )
    assert "panda" in line and "arm6" in line


def test_bad_robot_and_tip_are_one_line_errors(panda_skill, tmp_path):
    t = ["--target", "0.4", "0", "0.5"]
    line = _error_line(["query", "--skill", panda_skill, "--robot", tmp_path / "no.urdf", *t])
    assert "no.urdf" in line
    line = _error_line(["query", "--skill", panda_skill, "--robot", "pandaa", *t])
    assert "pandaa" in line and "panda" in line
    junk = tmp_path / "junk.urdf"
    junk.write_text("<robot name='x'><link name='a'/><joint")
    line = _error_line(["teach", "--robot", junk, "--db", tmp_path / "j.db"])
    assert "junk.urdf" in line
    assert not (tmp_path / "j.db").exists()
    line = _error_line(["teach", "--robot", ARM6, "--tip", "nosuch", "--db", tmp_path / "j.db"])
    assert "nosuch" in line and "tool0" in line  # the known names are listed
    line = _error_line(["query", "--skill", panda_skill, "--tip", "tcp", *t])
    assert "--tip needs --robot" in line
    line = _error_line(["teach", "--robot", "hoap3", "--tip", "hand", "--db", tmp_path / "j.db"])
    assert "hoap3" in line and "tip" in line


def _hoap3_demos(n: int = 12) -> list:
    """Minimum-jerk HOAP-3 reaches to a spread of goals, endpoints by forward kinematics."""
    from gpdmp.learning.database import Demonstration
    from gpdmp.robot.hoap3 import HOAP3

    robot = HOAP3()
    rng = np.random.default_rng(0)
    q0 = np.asarray(robot.initial_posture_rad)
    t = np.arange(145) / 120.0
    s = (t / t[-1])[:, None]
    demos = []
    for _ in range(n):
        g = np.array([1.0, -0.3, 0.0, -1.5]) + rng.uniform(-0.3, 0.3, 4)
        q = q0 + (g - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
        end = robot.forward_kinematics(q[-1])
        demos.append(Demonstration(q, rate_hz=120.0, joint_names=robot.joint_names, endpoint=end))
    return demos


def test_learn_refuses_two_joint_sets_unless_filtered(panda_db, tmp_path):
    mixed = tmp_path / "mixed.db"
    hoap = _hoap3_demos()
    with MovementDatabase.open(panda_db, readonly=True) as db, MovementDatabase(mixed) as out:
        panda = db.all()[::8]
        out.add_many(panda)
        out.add_many(hoap)
    line = _error_line(["learn", "--db", mixed, "--out", tmp_path / "s"])
    assert "panda_joint1" in line and "shoulder_pitch" in line and "--robot" in line
    assert not (tmp_path / "s").exists()
    out = _ok(["learn", "--db", mixed, "--out", tmp_path / "s", "--robot", "hoap3"])
    assert f"skipped {len(panda)} demonstrations of other joints" in out
    skill = Skill.load(tmp_path / "s")
    assert skill.robot.name == "hoap3" and skill.n_demos == len(hoap)
    assert skill.settings["gp_options"]["mean"] == "linear"  # the HOAP-3 keeps its settings
    # teach --append refuses another robot's joints
    line = _error_line(["teach", "--robot", "panda", "--db", mixed, "--append"])
    assert "'panda'" in line and "holds demonstrations of" in line


# ----------------------------------------------------------------------------- the skill's record
def test_old_skill_files_without_the_record_load(panda_skill, tmp_path):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(panda_skill, old)
    meta = json.loads((old / "skill.json").read_text())
    del meta["robot"]
    # as written before the record existed: its hash over the fields it had
    from gpdmp._io import load_npz

    data = load_npz(old / "data.npz", SkillError, "data")
    gp = load_npz(old / "gp.npz", SkillError, "gp")
    meta[HASH_KEY] = content_hash(meta, data, gp)
    (old / "skill.json").write_text(json.dumps(meta))
    skill = Skill.load(old)
    assert skill.robot is None
    skill.check_robot(load_arm("panda"))  # joint names still agree
    with pytest.raises(SkillError, match="7 joints"):
        skill.check_robot(load_arm("hoap3"))
    # an edited record is caught by the content hash
    meta = json.loads((panda_skill / "skill.json").read_text())
    meta["robot"]["name"] = "kuka"
    edited = tmp_path / "edited"
    shutil.copytree(panda_skill, edited)
    (edited / "skill.json").write_text(json.dumps(meta))
    with pytest.raises(SkillError, match="hash mismatch"):
        Skill.load(edited)


def test_builders_record_the_robot_and_refuse_other_joints(panda_db):
    with MovementDatabase.open(panda_db, readonly=True) as db:
        demos = db.all()[::10]
    with pytest.raises(SkillError, match=r"hoap3 .4 joints.*7 joints"):
        Skill.from_demonstrations(demos, robot=load_arm("hoap3"))
    with pytest.raises(SkillError, match=r"panda_joint1.*joint1"):
        Skill.from_demonstrations(
            [
                d.__class__(
                    d.positions[:, :6],
                    rate_hz=d.rate_hz,
                    joint_names=PANDA_JOINTS[:6],
                    endpoint=d.endpoint,
                )
                for d in demos
            ],
            robot=load_arm(ARM6, tip="tool0"),
        )
    skill = Skill.from_demonstrations(demos, gp_options={"n_restarts": 0})
    assert skill.robot == SkillRobot(None, PANDA_JOINTS, None)  # derived from the joint names
    with pytest.raises(SkillError, match="joints"):
        skill.check_robot(load_arm(ARM6, tip="tool0"))


# ----------------------------------------------------------------------------- reach (simulator)
@pytest.mark.slow
def test_reach_panda_oracle(panda_db, panda_skill):
    """End to end once the controller accepts any arm (branch `ctrl`)."""
    target = _endpoint(panda_db, 40)
    out = _ok(
        [
            *("reach", "--robot", "panda", "--skill", panda_skill, "--target", *target),
            *("--camera", "oracle", "--max-time", "8"),
        ]
    )
    assert "outcome: done" in out
    error_mm = float(re.search(r"final hand error: ([\d.]+) mm", out).group(1))
    assert error_mm < 30.0
