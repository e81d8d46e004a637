"""`gpdmp query --yaw/--quat` and `gpdmp suggest`."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from gpdmp.apps.cli import main
from gpdmp.core import rotation as rot
from gpdmp.learning.skill import Skill

pytestmark = pytest.mark.slow  # the module's fixture teaches and fits two Panda skills (~15 s)


@pytest.fixture(scope="module")
def skills(tmp_path_factory):
    from gpdmp.robot.arm import load_arm
    from gpdmp.teach.arm import ArmTeachingConfig, teach_arm_set

    arm = load_arm("panda")
    demos = list(teach_arm_set(arm, ArmTeachingConfig(grasp="top"), seed=0).demonstrations)
    root = tmp_path_factory.mktemp("skills")
    yaw = Skill.from_demonstrations(demos, context="position_yaw", robot=arm).save(root / "yaw")
    pos = Skill.from_demonstrations(demos, robot=arm).save(root / "pos")
    d = demos[5]
    return str(yaw), str(pos), d.endpoint, float(d.metadata["final_yaw_rad"])


def _run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_query_with_yaw_prints_hand_yaw_and_deviation(skills):
    yaw, _, p, y = skills
    r = _run("query", "--skill", yaw, "--target", *p, "--yaw", np.rad2deg(y))
    assert r.exit_code == 0, r.output
    assert "hand yaw at the goal" in r.output and "hand deviation" in r.output
    line = next(s for s in r.output.splitlines() if s.startswith("hand yaw"))
    got = float(line.split(":")[1].split("deg")[0])
    assert abs(float(rot.yaw_difference(np.deg2rad(got), y))) < np.deg2rad(3)
    q = rot.to_quaternion(rot.top_grasp(y))
    r2 = _run("query", "--skill", yaw, "--target", *p, "--quat", *(-q))  # either sign
    assert r2.exit_code == 0, r2.output
    assert "hand yaw at the goal" in r2.output


def test_query_orientation_errors(skills):
    yaw, pos, p, _ = skills
    r = _run("query", "--skill", yaw, "--target", *p)
    assert r.exit_code == 2 and "--yaw" in r.output and "Traceback" not in r.output
    r = _run("query", "--skill", pos, "--target", *p, "--yaw", 10)
    assert r.exit_code == 2 and "positions only" in r.output
    r = _run("query", "--skill", yaw, "--target", *p, "--yaw", 10, "--quat", 1, 0, 0, 0)
    assert r.exit_code == 2 and "not both" in r.output
    r = _run("query", "--skill", yaw, "--target", *p, "--yaw", 150)
    assert r.exit_code == 2 and "150.0 deg" in r.output and "--extrapolate" in r.output
    r = _run("query", "--skill", yaw, "--target", *p, "--quat", 0, 0, 0, 0)
    assert r.exit_code == 2 and "quaternion" in r.output
    # a position skill still answers as before
    r = _run("query", "--skill", pos, "--target", *p)
    assert r.exit_code == 0, r.output


def test_suggest_prints_targets(skills):
    yaw, pos, _, _ = skills
    r = _run("suggest", "--skill", pos, "-n", 3, "--spacing", 0.04)
    assert r.exit_code == 0, r.output
    lines = [s for s in r.output.splitlines() if s.strip()]
    assert len(lines) == 3 and all(" m" in s for s in lines)
    r = _run("suggest", "--skill", yaw, "-n", 2, "--spacing", 0.04)
    assert r.exit_code == 0, r.output
    assert r.output.count("yaw") == 2
    r = _run("suggest", "--skill", yaw, "-n", 0)
    assert r.exit_code == 2


@pytest.mark.slow
def test_teach_top_grasps_then_learn_with_the_yaw_context(tmp_path) -> None:
    """`teach --grasp top` -> `learn --context position_yaw` -> `query --yaw`."""
    from click.testing import CliRunner

    from gpdmp.apps.cli import main

    runner = CliRunner()
    db, skill = tmp_path / "top.db", tmp_path / "s"
    assert (
        runner.invoke(
            main, ["teach", "--robot", "panda", "--grasp", "top", "--db", str(db)]
        ).exit_code
        == 0
    )
    learned = runner.invoke(
        main, ["learn", "--db", str(db), "--out", str(skill), "--context", "position_yaw"]
    )
    assert learned.exit_code == 0, learned.output
    out = runner.invoke(
        main, ["query", "--skill", str(skill), "--target", "0.4", "0.0", "0.5", "--yaw", "20"]
    )
    assert out.exit_code == 0, out.output
    line = next(x for x in out.output.splitlines() if x.startswith("hand yaw at the goal"))
    assert float(line.split(",")[1].split()[0]) < 5.0  # deg from the wanted yaw


def test_teach_top_grasps_needs_an_arm_with_orientation(tmp_path) -> None:
    from click.testing import CliRunner

    from gpdmp.apps.cli import main

    result = CliRunner().invoke(main, ["teach", "--grasp", "top", "--db", str(tmp_path / "h.db")])
    assert result.exit_code == 2 and "--grasp top" in result.output
    assert not (tmp_path / "h.db").exists()
