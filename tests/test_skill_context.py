"""Skills with a context beyond the position: yaw, full pose, user metadata columns."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gpdmp.core import rotation as rot
from gpdmp.errors import OutsideWorkspaceError, SkillError
from gpdmp.learning.database import Demonstration
from gpdmp.learning.skill import Skill
from gpdmp.learning.workspace import ContextRange

# the module-scoped fixtures are computed once: every test of this file on one worker
pytestmark = pytest.mark.xdist_group("skill_context")


RNG = np.random.default_rng(7)


def _traj(goal: np.ndarray, n: int = 40) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None]
    return (3 * s**2 - 2 * s**3) * goal[None, :]


def _toy_demos(yaws_deg: np.ndarray, *, pose: bool = False) -> list[Demonstration]:
    """A toy 3-joint 'arm' whose goal depends smoothly on the position and (cos, sin) yaw."""
    out = []
    for i, y in enumerate(np.deg2rad(yaws_deg)):
        p = np.array([0.3, 0.0, 0.3]) + RNG.uniform(-0.05, 0.05, 3)
        goal = np.array([p[0] + 0.3 * np.cos(y), p[1] + 0.3 * np.sin(y), p[2]])
        meta = {"final_yaw_rad": float(y), "size_m": float(0.02 + 0.01 * (i % 3))}
        if pose:
            meta["final_quat_wxyz"] = rot.to_quaternion(rot.top_grasp(y)).tolist()
        out.append(Demonstration(_traj(goal), rate_hz=100.0, endpoint=p, metadata=meta, id=i + 1))
    return out


def _truth(p: np.ndarray, y: float) -> np.ndarray:
    return np.array([p[0] + 0.3 * np.cos(y), p[1] + 0.3 * np.sin(y), p[2]])


# ----------------------------------------------------------------------------- ranges
def test_yaw_range_is_circular_across_180():
    r = ContextRange.fit_yaw(np.deg2rad([170.0, 178.0, -179.0, -172.0]))
    assert abs(abs(np.rad2deg(r.center_rad)) - 179.0) < 0.01
    out = np.rad2deg(r.yaw_outside_rad(np.deg2rad([180.0, -180.0, 176.0, -168.0, 0.0, 90.0])))
    assert (out[:3] <= 0).all() and (out[3] <= 0)  # -168 is inside the 5 deg margin
    assert out[4] > 100 and out[5] > 50
    back = ContextRange.from_dict(json.loads(json.dumps(r.to_dict())))
    assert back == r
    with pytest.raises(SkillError):
        ContextRange.from_dict({**r.to_dict(), "center_rad": float("nan")})


def test_yaw_range_full_circle_when_demos_are_everywhere():
    r = ContextRange.fit_yaw(np.deg2rad(np.arange(-180, 180, 4.0)))
    assert r.half_span_rad == pytest.approx(np.pi)
    assert (r.yaw_outside_rad(np.linspace(-4, 4, 30)) <= 0).all()


# ----------------------------------------------------------------------------- wrap-around
def test_yaw_skill_near_plus_minus_180_has_no_wrap_bug():
    yaws = np.concatenate([np.linspace(160, 180, 10), np.linspace(-180, -160, 10)[1:]])
    demos = _toy_demos(yaws)
    sk = Skill.from_demonstrations(demos, context="position_yaw", n_basis=5)
    p = np.array([0.3, 0.0, 0.3])
    a = sk.query(p, yaw_rad=np.deg2rad(179.5))
    b = sk.query(p, yaw_rad=np.deg2rad(-179.5))
    c = sk.query(p, yaw_rad=np.deg2rad(179.5) - 2 * np.pi)  # the same yaw, another turn
    assert np.allclose(a.goal, c.goal, atol=1e-9)
    # 1 deg apart across the cut: the goals differ by about 0.3 m * 1 deg, never by 2 x 0.3 m
    assert np.linalg.norm(a.goal - b.goal) < 0.02
    assert np.linalg.norm(a.goal - _truth(p, np.deg2rad(179.5))) < 0.02
    # the range: both sides of the cut inside, the opposite side outside with degrees named
    with pytest.raises(OutsideWorkspaceError, match=r"yaw 0\.0 deg"):
        sk.query(p, yaw_rad=0.0)


def test_the_pose_refinement_needs_the_arms_own_pose_ik():
    class NoPoseIK:  # positions and a tool frame, but no pose_inverse_kinematics
        def forward_kinematics(self, q):
            return np.asarray(q, dtype=float)[..., :3]

        def jacobian(self, q):
            return np.broadcast_to(np.eye(3), (*np.shape(q)[:-1], 3, 3)).copy()

        def tip_pose(self, q):
            out = np.zeros((*np.shape(q)[:-1], 4, 4))
            out[..., :3, :3] = np.eye(3)
            out[..., :3, 3] = np.asarray(q, dtype=float)[..., :3]
            out[..., 3, 3] = 1.0
            return out

    demos = _toy_demos(np.linspace(-40, 40, 12))
    sk = Skill.from_demonstrations(demos, context="position_yaw", n_basis=5)
    sk.kinematics = NoPoseIK()
    p = np.array([0.3, 0.0, 0.3])
    assert sk.query(p, yaw_rad=0.1, refine=False).yaw_rad is not None
    with pytest.raises(SkillError, match="pose_inverse_kinematics"):
        sk.query(p, yaw_rad=0.1, refine=True)


def test_pose_skill_across_the_quaternion_sign_flip():
    # rotations about the vertical near 180 deg: their canonical quaternion flips sign there
    yaws = np.concatenate([np.linspace(165, 180, 8), np.linspace(-180, -165, 8)[1:]])
    demos = _toy_demos(yaws, pose=True)
    sk = Skill.from_demonstrations(demos, context="pose", n_basis=5)
    p = np.array([0.3, 0.0, 0.3])
    q = rot.to_quaternion(rot.top_grasp(np.deg2rad(179.0)))
    a = sk.query(p, quat_wxyz=q)
    b = sk.query(p, quat_wxyz=-q)  # the same rotation
    assert np.array_equal(a.goal, b.goal)
    c = sk.query(p, quat_wxyz=rot.to_quaternion(rot.top_grasp(np.deg2rad(-179.0))))
    assert np.linalg.norm(a.goal - c.goal) < 0.03
    assert np.linalg.norm(a.goal - _truth(p, np.deg2rad(179.0))) < 0.02
    assert np.linalg.norm(sk.query(p, yaw_rad=np.deg2rad(179.0)).goal - a.goal) < 1e-9
    with pytest.raises(OutsideWorkspaceError, match="deg"):
        sk.query(p, yaw_rad=np.deg2rad(90.0))


# ----------------------------------------------------------------------------- errors, keys, save
def test_wrong_orientation_arguments_are_clear_errors(tmp_path):
    demos = _toy_demos(np.linspace(-40, 40, 12))
    pos = Skill.from_demonstrations(demos, n_basis=5)
    yaw = Skill.from_demonstrations(demos, context="position_yaw", n_basis=5)
    p = np.array([0.3, 0.0, 0.3])
    with pytest.raises(SkillError, match="positions only"):
        pos.query(p, yaw_rad=0.1)
    with pytest.raises(SkillError, match="needs the hand's orientation"):
        yaw.query(p)
    with pytest.raises(SkillError, match="not both"):
        yaw.query(p, yaw_rad=0.1, quat_wxyz=[1, 0, 0, 0])
    with pytest.raises(SkillError):
        yaw.query(p, yaw_rad=float("nan"))
    with pytest.raises(SkillError, match="context"):
        Skill.from_demonstrations(demos, context="rpy")
    bad = _toy_demos(np.zeros(3))
    for d in bad:
        d.metadata.pop("final_yaw_rad")
    with pytest.raises(SkillError, match="final_yaw_rad"):
        Skill.from_demonstrations(bad, context="position_yaw", n_basis=5)


def test_default_context_is_unchanged_and_saves_as_before(tmp_path):
    demos = _toy_demos(np.linspace(-40, 40, 12))
    a = Skill.from_demonstrations(demos, n_basis=5)
    b = Skill.from_demonstrations(demos, n_basis=5, context="position")
    p = np.array([0.31, 0.01, 0.29])
    assert np.array_equal(a.query(p, extrapolate=True).goal, b.query(p, extrapolate=True).goal)
    a.save(tmp_path / "s")
    meta = json.loads((tmp_path / "s" / "skill.json").read_text())
    assert "context" not in meta
    assert Skill.load(tmp_path / "s").context == "position"


def test_context_save_load_and_tamper(tmp_path):
    demos = _toy_demos(np.linspace(-40, 40, 12), pose=True)
    for kind in ("position_yaw", "pose", ["size_m"]):
        sk = Skill.from_demonstrations(demos, context=kind, n_basis=5)
        path = sk.save(tmp_path / str(kind))
        back = Skill.load(path)
        p = np.array([0.3, 0.0, 0.3])
        kw = {"context": [0.03]} if isinstance(kind, list) else {"yaw_rad": 0.2}
        one, two = sk.query(p, extrapolate=True, **kw), back.query(p, extrapolate=True, **kw)
        assert np.array_equal(one.goal, two.goal)
        assert back.context == sk.context and back.context_range == sk.context_range
    meta = json.loads((path / "skill.json").read_text())
    meta["context"]["range"]["high"] = [10.0]
    (path / "skill.json").write_text(json.dumps(meta))
    with pytest.raises(SkillError, match="hash"):
        Skill.load(path)


def test_metadata_key_context_and_add():
    demos = _toy_demos(np.zeros(12))
    sk = Skill.from_demonstrations(demos, context=["size_m"], n_basis=5)
    p = np.array([0.3, 0.0, 0.3])
    a = sk.query(p, context={"size_m": 0.025}, extrapolate=True)
    assert np.allclose(a.context, [0.025])
    with pytest.raises(OutsideWorkspaceError, match="size_m"):
        sk.query(p, context=[0.5])
    with pytest.raises(SkillError, match="missing"):
        sk.query(p, context={"mass": 1.0})
    n = sk.add(_toy_demos(np.zeros(1))[0])
    assert n == 13 and sk.context_columns.shape == (13, 1)
    with pytest.raises(SkillError, match="context_columns"):
        sk.add_dmps(p[None], [sk.query(p, context=[0.02], extrapolate=True).dmp])


def test_suggest_targets_of_a_yaw_skill_are_inside_its_range():
    demos = _toy_demos(np.linspace(-40, 40, 12))
    sk = Skill.from_demonstrations(demos, context="position_yaw", n_basis=5)
    rows = sk.suggest_targets(3, spacing_m=0.03)
    assert rows.shape == (3, 5)
    yaws = rot.cs_to_yaw(rows[:, 3:])
    assert (sk.context_range.yaw_outside_rad(yaws) <= 0).all()
    assert "yaw" in sk.context_description(rows[0])


# ----------------------------------------------------------------------------- the Panda
@pytest.fixture(scope="module")
def panda_top():
    from gpdmp.robot.arm import load_arm
    from gpdmp.teach.arm import ArmTeachingConfig, heldout_arm_demonstrations, teach_arm_set

    arm = load_arm("panda")
    res = teach_arm_set(arm, ArmTeachingConfig(grasp="top"), seed=0)
    demos = list(res.demonstrations)
    ho, _ = heldout_arm_demonstrations(
        arm, res, 40, seed=1, exclude_m=np.array([d.endpoint for d in demos])
    )
    return arm, demos, ho


@pytest.mark.slow
def test_panda_top_grasps_heldout_position_and_yaw(panda_top):
    arm, demos, ho = panda_top
    sk = Skill.from_demonstrations(demos, context="position_yaw", robot=arm)
    P = np.array([d.endpoint for d in ho])
    Y = np.array([d.metadata["final_yaw_rad"] for d in ho])
    b = sk.query_batch(P, yaw_rad=Y, extrapolate=True)
    T = arm.tip_pose(b.goals_rad)
    pos_mm = np.linalg.norm(T[:, :3, 3] - P, axis=1) * 1e3
    yaw_deg = np.abs(np.rad2deg(rot.yaw_difference(rot.yaw_of(T[:, :3, :3]), Y)))
    assert pos_mm.mean() < 8.0 and yaw_deg.mean() < 3.0
    # with the kinematics the answer carries the tool yaw and the hand deviation
    sk.kinematics = arm
    a = sk.query(P[0], yaw_rad=Y[0], refine=False, extrapolate=True)
    assert a.yaw_rad is not None and abs(np.rad2deg(rot.yaw_difference(a.yaw_rad, Y[0]))) < 3
    assert a.hand_cov_m2.shape == (3, 3) and 0 < a.hand_std_m < 0.05
    # the pose refinement through the exact arm hits position and yaw
    r = sk.query(P[0], yaw_rad=Y[0], refine=True, extrapolate=True)
    t = arm.tip_pose(r.goal)
    assert np.linalg.norm(t[:3, 3] - P[0]) < 1e-4
    assert abs(float(rot.yaw_difference(rot.yaw_of(t[:3, :3]), Y[0]))) < 1e-3
    lim = arm.joint_limits_rad
    assert np.all(r.goal >= lim[:, 0] - 1e-9) and np.all(r.goal <= lim[:, 1] + 1e-9)


@pytest.mark.slow
def test_panda_top_per_direction_calibration(panda_top, tmp_path):
    from gpdmp.core.uncertainty import coverage
    from gpdmp.teach.arm import ArmTeachingConfig, heldout_arm_demonstrations, teach_arm_set

    arm, demos, ho = panda_top
    res = teach_arm_set(arm, ArmTeachingConfig(grasp="top"), seed=0)
    used = np.array([d.endpoint for d in [*demos, *ho]])
    cal, _ = heldout_arm_demonstrations(arm, res, 60, seed=2, exclude_m=used)
    sk = Skill.from_demonstrations(demos, context="position_yaw", robot=arm)
    sk.kinematics = arm

    def answers(s):
        out = [
            s.query(d.endpoint, yaw_rad=d.metadata["final_yaw_rad"], extrapolate=True) for d in ho
        ]
        err = np.array(
            [arm.forward_kinematics(a.goal) - d.endpoint for a, d in zip(out, ho, strict=True)]
        )
        return err, np.array([a.hand_cov_m2 for a in out])

    err, before = answers(sk)
    k = sk.calibrate_hand(cal)
    assert k.shape == (3,) and np.all(k > 0)
    err2, after = answers(sk)
    assert np.array_equal(err, err2)  # the goals are unchanged, only the covariance
    c0, c1 = coverage(err, before), coverage(err, after)
    assert c0[0.68] > 0.9  # the raw deviations are too wide on the Panda's top grasps
    assert abs(c1[0.68] - 0.68) < 0.15 and c1[0.95] > 0.85
    back = Skill.load(sk.save(tmp_path / "cal"), kinematics=arm)
    assert np.allclose(back.hand_scales, k)
    with pytest.raises(SkillError, match="kinematics"):
        Skill.from_demonstrations(demos[:20], context="position_yaw").calibrate_hand(cal)
