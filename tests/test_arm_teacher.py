"""Tests of gpdmp.teach.arm (the teacher for any arm) and gpdmp.robot.redundancy, on DH test arms."""

from __future__ import annotations

import numpy as np
import pytest
from arms import panda, six_joint_arm

from gpdmp.errors import GpdmpError, RobotError
from gpdmp.learning.skill import Skill
from gpdmp.robot.redundancy import canonical_goals, imperfect_model
from gpdmp.teach.arm import (
    NEAR_EDGE,
    NOT_REACHABLE,
    ArmTeachingConfig,
    arm_target_layout,
    heldout_arm_demonstrations,
    null_space_coordinates,
    preferred_postures,
    teach_arm_set,
)

_DEG = np.pi / 180.0
#: a small set (3 plates of 4 x 4, no side points) for the tests that only need some demonstrations
SMALL = ArmTeachingConfig(plate_rows=4, plate_columns=4, n_plates=3, side_depths=0)


@pytest.fixture(scope="module")
def panda_arm():
    return panda()


@pytest.fixture(scope="module")
def panda_set(panda_arm):
    return teach_arm_set(panda_arm, seed=0)


def _elbow_swivel(arm, q: np.ndarray) -> np.ndarray:
    """The Panda's elbow swivel (rad): the elbow (frame 4) about the shoulder (frame 2) - wrist (frame 5) axis."""
    f = arm.frames(q)
    s, e, w = f[..., 1, :3, 3], f[..., 3, :3, 3], f[..., 4, :3, 3]
    a = (w - s) / np.linalg.norm(w - s, axis=-1, keepdims=True)
    v = e - s
    v = v - np.sum(v * a, axis=-1, keepdims=True) * a
    down = np.array([0.0, 0.0, -1.0])
    ref = down - np.sum(a * down, axis=-1, keepdims=True) * a
    return np.arctan2(np.sum(np.cross(ref, v) * a, axis=-1), np.sum(ref * v, axis=-1))


# ----------------------------------------------------------------------------- the test arms
def test_dh_arms_jacobian_matches_finite_differences_and_panda_zero_posture() -> None:
    for arm in (panda(), six_joint_arm()):
        rng = np.random.default_rng(1)
        lim = arm.joint_limits_rad
        q = rng.uniform(lim[:, 0], lim[:, 1], (20, arm.n_joints))
        eps = 1e-6
        fd = np.stack(
            [
                (
                    arm.forward_kinematics(q + eps * np.eye(arm.n_joints)[k])
                    - arm.forward_kinematics(q - eps * np.eye(arm.n_joints)[k])
                )
                / (2 * eps)
                for k in range(arm.n_joints)
            ],
            axis=-1,
        )
        assert np.max(np.abs(arm.jacobian(q) - fd)) < 1e-7
    # at q = 0 the Panda's flange is at (0.088, 0, 0.926) m (Franka), pointing down
    np.testing.assert_allclose(
        panda().forward_kinematics(np.zeros(7)), [0.088, 0.0, 0.926 - 0.1034], atol=1e-9
    )


# ----------------------------------------------------------------------------- layout
def test_panda_layout_is_in_front_mostly_reachable_and_on_a_5cm_grid(panda_set, panda_arm) -> None:
    sel = panda_set.selection
    layout = sel.layout
    assert len(layout) == 4 * 36 + 8
    assert sel.kept.mean() >= 0.8
    plate = np.array([lab.startswith("plate") for lab in layout.labels])
    pos = layout.positions_m[plate]
    # upright plates facing the arm's front (+x for the Panda's ready posture): one x per plate
    frame = panda_set.plate
    assert frame is not None
    np.testing.assert_allclose(frame.normal, [1.0, 0.0, 0.0], atol=1e-9)
    xs = np.unique(np.round(pos[:, 0], 9))
    assert len(xs) == 4
    np.testing.assert_allclose(np.diff(xs), 0.05, atol=1e-9)
    first = pos[np.isclose(pos[:, 0], xs[0])]
    assert np.allclose(np.diff(np.unique(np.round(first[:, 1], 9))), 0.05)
    assert np.allclose(np.diff(np.unique(np.round(first[:, 2], 9))), 0.05)
    # the kept targets have law postures inside the limits whose hand is on the target
    kept = sel.kept_index
    q = sel.posture_rad[kept]
    assert np.all(panda_arm.within_limits(q))
    hand = panda_arm.forward_kinematics(q)
    assert np.max(np.linalg.norm(hand - layout.positions_m[kept], axis=1)) < 1e-3


def test_unreachable_targets_are_dropped_with_a_reason(panda_arm) -> None:
    # a 1.2 m plate: its corners are beyond the Panda's reach
    cfg = ArmTeachingConfig(
        grid_spacing_m=0.2, plate_rows=7, plate_columns=7, n_plates=1, side_depths=0
    )
    sel, _ = arm_target_layout(panda_arm, cfg)
    reasons = {r for r in sel.reasons if r is not None}
    assert reasons and reasons <= {NOT_REACHABLE, NEAR_EDGE}
    assert 0 < sel.kept.sum() < len(sel.layout)
    dropped = sel.dropped
    assert len(dropped) == len(sel.layout) - sel.kept.sum()
    far = max(np.linalg.norm(np.asarray(d.position_m) - [0, 0, 0.333]) for d in dropped)
    assert far > 0.9  # the corners, beyond the 0.855 m + fingers reach


# ----------------------------------------------------------------------------- demonstrations
def test_panda_demonstrations_end_near_their_targets_within_limits(panda_set, panda_arm) -> None:
    demos = panda_set.demonstrations
    assert len(demos) == len(panda_set.selection.kept_index) >= 120
    cfg = panda_set.config
    targets = np.array([d.metadata["target_m"] for d in demos])
    ends = np.array([d.endpoint for d in demos])
    miss = np.linalg.norm(ends - targets, axis=1)
    # the placement error (1.5 mm per axis: 2.4 mm rms in 3-D) and encoder noise, no more
    assert np.sqrt(np.mean(miss**2)) < 3.5e-3
    assert miss.max() < 10e-3
    vlim = cfg.speed_fraction * panda_arm.velocity_limits_rad_s
    for d in demos:
        assert d.joint_names == panda_arm.joint_names
        assert d.rate_hz == 120.0
        assert np.all(panda_arm.within_limits(d.positions))
        np.testing.assert_allclose(d.endpoint, panda_arm.forward_kinematics(d.positions[-1]))
        speed = np.abs(np.diff(d.positions, axis=0)) * d.rate_hz
        # encoder noise (0.5 mrad at 120 Hz) adds up to ~0.3 rad/s to a difference
        assert np.all(speed.max(axis=0) < vlim + 0.3)
        assert d.metadata["label"].startswith(("plate", "side"))
        assert d.metadata["teacher"]["null_space_jitter_rad"] == cfg.null_space_jitter_rad
        np.testing.assert_allclose(d.positions[0], panda_arm.initial_posture_rad, atol=5e-3)
    durations = np.array([d.duration for d in demos])
    assert 0.7 < durations.min() and durations.max() < 3.5
    # +-15 % timing variation: durations differ between neighbours of the same travel
    assert np.std(np.log(durations)) > 0.1


def test_null_space_variability_matches_the_configured_std(panda_set, panda_arm) -> None:
    """Fails if the teacher held the redundancy to the smooth law."""
    demos = panda_set.demonstrations
    cfg = panda_set.config
    q = np.array([d.positions[-1] for d in demos])
    ends = np.array([d.endpoint for d in demos])
    law, _ = preferred_postures(panda_arm, ends, cfg)
    c = null_space_coordinates(panda_arm, q, law)  # (N, 4)
    labels = np.array([d.metadata["label"] for d in demos])
    resid = c.copy()
    for lab in set(labels):  # remove each plate's habit
        resid[labels == lab] -= resid[labels == lab].mean(axis=0)
    std = resid.std()
    assert 0.8 * cfg.null_space_jitter_rad < std < 1.2 * cfg.null_space_jitter_rad
    # the elbow itself (an independent measure on the DH frames): several degrees off its law
    swivel = _elbow_swivel(panda_arm, q) - _elbow_swivel(panda_arm, law)
    swivel = np.angle(np.exp(1j * swivel))
    assert 3 * _DEG < swivel.std() < 10 * _DEG


def test_a_teacher_without_jitter_follows_the_law(panda_arm) -> None:
    cfg = ArmTeachingConfig(
        plate_rows=3,
        plate_columns=3,
        n_plates=2,
        side_depths=0,
        null_space_jitter_rad=0.0,
        plate_habit_rad=0.0,
    )
    res = teach_arm_set(panda_arm, cfg, seed=3)
    q = np.array([d.positions[-1] for d in res.demonstrations])
    law, _ = preferred_postures(panda_arm, np.array([d.endpoint for d in res.demonstrations]), cfg)
    c = null_space_coordinates(panda_arm, q, law)
    assert np.abs(c).max() < 0.5 * _DEG


def test_teaching_is_deterministic_by_seed(panda_arm) -> None:
    layout = arm_target_layout(panda_arm, SMALL)
    a = teach_arm_set(panda_arm, SMALL, seed=5)
    b = teach_arm_set(panda_arm, SMALL, seed=5, layout=layout)
    c = teach_arm_set(panda_arm, SMALL, seed=6, layout=layout)
    assert len(a.demonstrations) == len(b.demonstrations) == len(c.demonstrations) > 0
    for x, y in zip(a.demonstrations, b.demonstrations, strict=True):
        np.testing.assert_array_equal(x.positions, y.positions)
        assert x.metadata == y.metadata
    assert not np.allclose(a.demonstrations[0].endpoint, c.demonstrations[0].endpoint)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"null_space_jitter_rad": -0.1},
        {"plate_habit_rad": float("nan")},
        {"grid_spacing_m": 0.0},
        {"plate_rows": 0},
        {"n_plates": 2.5},
        {"side_rows": -1},
        {"speed_fraction": 1.5},
        {"rate_hz": True},
        {"front_sector_rad": 4.0},
        {"comfort_posture_rad": (0.0, float("inf"))},
    ],
)
def test_config_validation(kwargs) -> None:
    with pytest.raises(RobotError, match="ArmTeachingConfig"):
        ArmTeachingConfig(**kwargs)


def test_bad_arm_input_is_a_clear_error(panda_arm) -> None:
    with pytest.raises(RobotError, match="7 angles"):
        teach_arm_set(panda_arm, ArmTeachingConfig(comfort_posture_rad=(0.0, 0.0)))
    with pytest.raises(RobotError, match="seed"):
        teach_arm_set(panda_arm, SMALL, seed=1.5)  # type: ignore[arg-type]
    assert issubclass(RobotError, GpdmpError)


# ----------------------------------------------------------------------------- any arm, end to end
def test_six_joint_arm_teach_learn_query_reaches_the_targets() -> None:
    arm = six_joint_arm()
    res = teach_arm_set(arm, SMALL, seed=0)
    assert len(res.demonstrations) >= 40
    assert res.demonstrations[0].joint_names == arm.joint_names
    skill = Skill.from_demonstrations(res.demonstrations)
    held, info = heldout_arm_demonstrations(arm, res, 8, seed=1, exclude_m=skill.queries)
    assert info["demonstrated"] == len(held) == 8
    targets = np.array([d.endpoint for d in held])
    goals = np.array([skill.query(t, extrapolate=True).goal for t in targets])
    err = np.linalg.norm(arm.forward_kinematics(goals) - targets, axis=1)
    assert err.mean() < 5e-3  # mm-level through the arm's own kinematics
    # held-out targets lie in the plate region, off the training grid
    frame = res.plate
    depth = targets @ frame.normal
    assert np.all(depth >= min(frame.distances_m) - 1e-9)
    assert np.all(depth <= max(frame.distances_m) + 1e-9)
    d = np.min(np.linalg.norm(targets[:, None] - skill.queries[None], axis=-1), axis=1)
    assert np.all(d >= 0.0099)


# ----------------------------------------------------------------------------- redundancy tools
def test_canonical_goals_keep_the_model_hand_and_remove_the_jitter(panda_arm) -> None:
    model = imperfect_model(panda_arm, 3)
    pts = np.array([[0.35, 0.0, 0.5], [0.4, 0.05, 0.45]])
    law, _ = preferred_postures(panda_arm, pts)
    rng = np.random.default_rng(0)
    jittered = []
    for _k in range(6):  # the same hand positions, elbows elsewhere (self-motion)
        from gpdmp.teach.arm import solve_postures

        q, miss = solve_postures(panda_arm, pts, law, law + rng.normal(0, 7 * _DEG, law.shape))
        assert miss.max() < 1e-6
        jittered.append(q)
    jit = np.concatenate(jittered)
    canon = canonical_goals(model, jit)
    np.testing.assert_allclose(
        model.forward_kinematics(canon), model.forward_kinematics(jit), atol=1e-6
    )
    spread_before = np.std(jit.reshape(6, 2, 7), axis=0).max()
    spread_after = np.std(canon.reshape(6, 2, 7), axis=0).max()
    assert spread_before > 2 * _DEG
    assert spread_after < 0.05 * _DEG


def test_imperfect_model_is_seeded_consistent_and_off_by_millimetres(panda_arm) -> None:
    a, b, c = (imperfect_model(panda_arm, s) for s in (1, 1, 2))
    q = np.random.default_rng(0).uniform(
        panda_arm.joint_limits_rad[:, 0], panda_arm.joint_limits_rad[:, 1], (50, 7)
    )
    np.testing.assert_array_equal(a.forward_kinematics(q), b.forward_kinematics(q))
    assert not np.allclose(a.forward_kinematics(q), c.forward_kinematics(q))
    err = np.linalg.norm(a.forward_kinematics(q) - panda_arm.forward_kinematics(q), axis=1)
    assert 2e-3 < err.mean() < 40e-3
    eps = 1e-6
    fd = np.stack(
        [
            (
                a.forward_kinematics(q + eps * np.eye(7)[k])
                - a.forward_kinematics(q - eps * np.eye(7)[k])
            )
            / (2 * eps)
            for k in range(7)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(a.jacobian(q), fd, atol=1e-7)
    assert a.joint_names == panda_arm.joint_names  # the rest is the arm's


def test_fit_canonical_skill_removes_the_redundancy_noise(panda_arm) -> None:
    from gpdmp.core.dmp import DMP
    from gpdmp.robot.redundancy import fit_canonical_skill

    res = teach_arm_set(panda_arm, SMALL, seed=2)
    demos = res.demonstrations
    ends = np.array([d.endpoint for d in demos])
    dmps = [DMP.fit(d.positions, 1.0 / d.rate_hz, 15) for d in demos]
    model = imperfect_model(panda_arm, 4)
    opts = {"gp_options": {"n_restarts": 1}}
    skill = fit_canonical_skill(ends, dmps, model, endpoints=ends, refine=True, **opts)
    assert skill.refine and skill.kinematics is model
    # the canonical goals agree with a smooth law: the goal group's noise is small
    goals = skill.parameters[:, skill.layout.goal]
    raw = np.array([d.goal for d in dmps])
    law, _ = preferred_postures(model, model.forward_kinematics(goals))
    assert np.abs(goals - law).max() < np.abs(raw - law).max() / 5
    # interior targets (midpoints of the grid) are reached with the true arm
    mid = 0.5 * (ends[:-1] + ends[1:])[::4]
    q = np.array([skill.query(t, extrapolate=True).goal for t in mid])
    err = np.linalg.norm(panda_arm.forward_kinematics(q) - mid, axis=1)
    assert err.mean() < 3e-3


# ----------------------------------------------------------------------------- top grasps
TOP = ArmTeachingConfig(
    plate_rows=3, plate_columns=3, n_plates=2, side_depths=0, grasp="top", workspace_samples=1500
)


@pytest.fixture(scope="module")
def top_set():
    from gpdmp.robot.arm import load_arm

    arm = load_arm("panda")
    return arm, teach_arm_set(arm, TOP, seed=0)


def test_top_grasps_end_tool_down_at_their_yaw(top_set) -> None:
    from gpdmp.core import rotation as rot

    arm, res = top_set
    assert len(res.demonstrations) == 18 and not res.failed
    lo, hi = TOP.yaw_range_rad
    intended = np.array([d.metadata["grasp_yaw_rad"] for d in res.demonstrations])
    assert np.all((intended >= lo) & (intended <= hi))  # the Panda's front is +x: yaw 0
    assert np.ptp(intended) > 0.5 * (hi - lo)  # spread over the range, not one yaw
    for d in res.demonstrations:
        pose = arm.tip_pose(d.positions[-1])
        yaw, tilt = rot.top_grasp_yaw(pose[:3, :3])
        m = d.metadata
        assert m["grasp"] == "top"
        assert float(tilt) < 0.5 * _DEG  # tool z down within the encoder noise
        assert abs(float(rot.yaw_difference(yaw, m["grasp_yaw_rad"]))) < 0.5 * _DEG
        # the recorded pose is the recorded posture's, as the endpoint is
        assert m["final_yaw_rad"] == pytest.approx(float(yaw))
        assert m["final_tilt_rad"] == pytest.approx(float(tilt))
        q = np.array(m["final_quat_wxyz"])
        assert np.allclose(q, rot.to_quaternion(pose[:3, :3]))
        assert np.allclose(d.endpoint, pose[:3, 3])
        assert np.linalg.norm(d.endpoint - np.array(m["target_m"])) < 0.01
        assert bool(np.all(arm.within_limits(d.positions)))
    assert res.final_quat_wxyz.shape == (18, 4)
    assert np.allclose(res.grasp_yaw_rad, [d.metadata["final_yaw_rad"] for d in res.demonstrations])


def test_top_grasps_are_deterministic_and_held_out_ones_too(top_set) -> None:
    arm, res = top_set
    again = teach_arm_set(arm, TOP, seed=0)
    for a, b in zip(res.demonstrations, again.demonstrations, strict=True):
        assert np.array_equal(a.positions, b.positions)
    ho, info = heldout_arm_demonstrations(arm, res, 3, seed=5)
    assert info["demonstrated"] == 3
    assert all(d.metadata["grasp"] == "top" for d in ho)


def test_point_teaching_records_no_grasp_and_keeps_its_streams(panda_set) -> None:
    d = panda_set.demonstrations[0]
    assert "grasp" not in d.metadata and "final_quat_wxyz" not in d.metadata
    assert np.all(np.isnan(panda_set.final_quat_wxyz))


def test_top_grasps_need_an_oriented_arm(panda_arm) -> None:
    with pytest.raises(RobotError, match="orientation"):
        teach_arm_set(panda_arm, ArmTeachingConfig(grasp="top", plate_rows=2, plate_columns=2))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"grasp": "side"},
        {"yaw_range_rad": (1.0, -1.0)},
        {"yaw_range_rad": (0.0, 4.0)},
        {"yaw_range_rad": (0.0,)},
        {"yaw_range_rad": "wide"},
        {"orientation_tolerance_rad": 0.0},
        {"orientation_weight_m": float("nan")},
    ],
)
def test_grasp_config_validation(kwargs) -> None:
    with pytest.raises(RobotError, match="ArmTeachingConfig"):
        ArmTeachingConfig(**kwargs)
