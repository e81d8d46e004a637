"""SO(3): quaternions, log/exp, distances, yaw wrap-around, means, regression charts."""

from __future__ import annotations

import numpy as np
import pytest

from gpdmp.core import rotation as rot
from gpdmp.core.rotation import RotationError

DEG = np.pi / 180


def random_rotations(n: int, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return rot.to_matrix(q)


def test_matrices_are_rotations_and_quaternion_round_trip() -> None:
    R = random_rotations(500)
    assert np.allclose(np.swapaxes(R, -1, -2) @ R, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    q = rot.to_quaternion(R)
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0)
    assert np.all(q[:, 0] >= 0)
    assert np.allclose(rot.to_matrix(q), R, atol=1e-12)


def test_quaternion_sign_flip_is_the_same_rotation() -> None:
    rng = np.random.default_rng(1)
    q = rot.canonical(rng.normal(size=(200, 4)))
    assert np.allclose(rot.canonical(-q), q)
    assert np.allclose(rot.to_matrix(-q), rot.to_matrix(q))
    assert np.allclose(rot.quaternion_distance(q, -q), 0.0, atol=1e-7)
    # a path of rotations about z through 180 deg: w crosses zero, the canonical
    # quaternion flips sign there, and the distance between neighbours stays small
    angles = np.linspace(170, 190, 41) * DEG
    R = rot.from_axis_angle([0, 0, 1], angles)
    qs = rot.to_quaternion(R)
    assert np.any(np.diff(np.sign(qs[:, 3])) != 0)  # the flip happens
    d = rot.quaternion_distance(qs[:-1], qs[1:])
    assert np.allclose(d, 0.5 * DEG, atol=1e-9)
    g = rot.geodesic_distance(R[:-1], R[1:])
    assert np.allclose(g, 0.5 * DEG, atol=1e-9)


def test_canonical_ties_at_w_zero() -> None:
    q = np.array([0.0, -1.0, 0.0, 0.0])
    assert np.allclose(rot.canonical(q), [0, 1, 0, 0])
    assert np.allclose(rot.canonical([0.0, 0.0, -0.6, 0.8]), [0, 0, 0.6, -0.8])


def test_exp_log_round_trip_random_and_near_pi() -> None:
    R = random_rotations(1000, seed=2)
    v = rot.log(R)
    assert np.all(np.linalg.norm(v, axis=-1) <= np.pi + 1e-12)
    assert np.allclose(rot.exp(v), R, atol=1e-10)
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(300, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    for angle in (np.pi, np.pi - 1e-9, np.pi - 1e-4, 1e-9, 1e-5, 0.0):
        R = rot.exp(axes * angle)
        back = rot.exp(rot.log(R))
        assert np.allclose(back, R, atol=1e-9), angle
        assert np.allclose(np.linalg.norm(rot.log(R), axis=-1), angle, atol=1e-7)


def test_geodesic_distance_symmetric_and_exact() -> None:
    A, B = random_rotations(300, 4), random_rotations(300, 5)
    dab, dba = rot.geodesic_distance(A, B), rot.geodesic_distance(B, A)
    assert np.allclose(dab, dba, atol=1e-12)
    assert np.all((dab >= 0) & (dab <= np.pi + 1e-12))
    qa, qb = rot.to_quaternion(A), rot.to_quaternion(B)
    assert np.allclose(rot.quaternion_distance(qa, -qb), dab, atol=1e-9)
    # exact angles, small ones too (acos would lose them)
    for angle in (1e-7, 1e-3, 1.0, np.pi - 1e-6):
        R = rot.from_axis_angle([1, 2, 3], angle)
        assert rot.geodesic_distance(A[0], A[0] @ R) == pytest.approx(angle, rel=1e-6)
    # triangle inequality
    C = random_rotations(300, 6)
    assert np.all(rot.geodesic_distance(A, C) <= dab + rot.geodesic_distance(B, C) + 1e-9)


def test_yaw_wrap_around() -> None:
    a, b = 179 * DEG, -179 * DEG
    assert float(rot.yaw_difference(a, b)) == pytest.approx(-2 * DEG)
    assert float(rot.yaw_difference(b, a)) == pytest.approx(2 * DEG)
    assert float(rot.wrap_angle(np.pi)) == pytest.approx(-np.pi)
    assert float(rot.wrap_angle(3 * np.pi + 0.1)) == pytest.approx(-np.pi + 0.1)
    yaws = np.linspace(-720, 720, 2001) * DEG
    assert np.all((rot.wrap_angle(yaws) >= -np.pi) & (rot.wrap_angle(yaws) < np.pi))
    # yaw -> rotation -> yaw, near +-180 deg
    near = np.array([-180, -179.999, -179, 179, 179.999, 180]) * DEG
    back = rot.yaw_of(rot.from_yaw(near))
    assert np.allclose(rot.yaw_difference(back, near), 0.0, atol=1e-12)
    assert np.allclose(rot.geodesic_distance(rot.from_yaw(a), rot.from_yaw(b)), 2 * DEG)
    # (cos, sin) is continuous at +-180 deg and inverts
    cs = rot.yaw_to_cs(near)
    assert np.linalg.norm(cs[0] - cs[-1]) < 1e-12
    assert np.allclose(rot.yaw_difference(rot.cs_to_yaw(cs), near), 0.0, atol=1e-12)
    assert np.allclose(rot.cs_to_yaw(3.0 * cs), rot.cs_to_yaw(cs))


def test_top_grasp_yaw_round_trip() -> None:
    yaws = np.linspace(-179.5, 179.5, 80) * DEG
    R = rot.top_grasp(yaws)
    assert np.allclose(R[:, :, 2], [0, 0, -1])  # tool z down
    yaw, tilt = rot.top_grasp_yaw(R)
    assert np.allclose(rot.yaw_difference(yaw, yaws), 0.0, atol=1e-12)
    assert np.allclose(tilt, 0.0, atol=1e-6)
    tilted = R @ rot.from_axis_angle([1, 0, 0], 0.1)
    assert np.allclose(rot.top_grasp_yaw(tilted)[1], 0.1)


def test_mean_rotation_across_the_sign_flip() -> None:
    # rotations about z around 180 deg: half have w > 0 small, half the flipped sign;
    # a naive quaternion average would cancel out
    yaws = np.array([175, 178, 180, -178, -175]) * DEG
    M = rot.mean_rotation(rot.from_yaw(yaws))
    assert float(rot.geodesic_distance(M, rot.from_yaw(np.pi))) < 1e-9
    R = random_rotations(1, 7)[0]
    noise = rot.exp(np.random.default_rng(8).normal(0, 0.1, (50, 3)))
    S = R @ noise
    M = rot.mean_rotation(S)
    # the Karcher mean: the mean of the tangent vectors at M is zero
    assert np.linalg.norm(rot.log(M.T @ S).mean(axis=0)) < 1e-9
    assert float(rot.geodesic_distance(M, R)) < 0.05


def test_tangent_chart_and_6d_round_trip() -> None:
    R = random_rotations(1, 9)[0] @ rot.exp(np.random.default_rng(10).normal(0, 0.5, (200, 3)))
    chart = rot.TangentChart.fit(R)
    v = chart.to_vector(R)
    assert np.allclose(chart.to_rotation(v), R, atol=1e-10)
    assert np.linalg.norm(v.mean(axis=0)) < 1e-8
    again = rot.TangentChart.from_dict(chart.to_dict())
    assert np.allclose(again.reference, chart.reference)
    assert np.allclose(rot.from_6d(rot.to_6d(R)), R, atol=1e-12)
    # a perturbed 6-D vector projects back onto SO(3)
    v6 = rot.to_6d(R) + np.random.default_rng(11).normal(0, 0.05, (200, 6))
    P = rot.from_6d(v6)
    assert np.allclose(np.swapaxes(P, -1, -2) @ P, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(P), 1.0)


@pytest.mark.parametrize(
    ("call", "arg"),
    [
        (rot.to_quaternion, np.eye(3) * 2),
        (rot.to_quaternion, np.diag([1.0, 1.0, -1.0])),
        (rot.to_quaternion, np.full((3, 3), np.nan)),
        (rot.canonical, np.zeros(4)),
        (rot.canonical, np.zeros(3)),
        (rot.cs_to_yaw, np.zeros(2)),
        (rot.from_6d, np.zeros(6)),
        (rot.yaw_of, rot.from_axis_angle([0, 1, 0], np.pi / 2)),
        (rot.mean_rotation, np.zeros((0, 3, 3))),
    ],
)
def test_bad_input_is_a_clear_error(call, arg) -> None:
    with pytest.raises(RotationError):
        call(arg)
    assert issubclass(RotationError, ValueError)


# ----------------------------------------------------------------------------- pose IK
def test_pose_ik_round_trip_on_the_panda() -> None:
    from gpdmp.robot.arm import load_arm
    from gpdmp.robot.ik import solve_pose_ik

    arm = load_arm("panda")
    lim = arm.joint_limits_rad
    mid = lim.mean(axis=1)
    rng = np.random.default_rng(0)
    for _ in range(8):
        q = rng.uniform(0.9 * lim[:, 0] + 0.1 * mid, 0.9 * lim[:, 1] + 0.1 * mid)
        pose = arm.tip_pose(q)
        sol = solve_pose_ik(arm, pose[:3, 3], pose[:3, :3])
        assert bool(arm.within_limits(sol))
        back = arm.tip_pose(sol)
        assert np.linalg.norm(back[:3, 3] - pose[:3, 3]) < 1e-5
        assert float(rot.geodesic_distance(back[:3, :3], pose[:3, :3])) < 1e-4


def test_pose_ik_top_grasp_yaw_and_approach() -> None:
    from gpdmp.robot.arm import load_arm
    from gpdmp.robot.ik import solve_pose_ik

    arm = load_arm("panda")
    target = np.array([0.5, 0.1, 0.2])
    for yaw_deg in (-60.0, 0.0, 45.0, 179.5, -179.5):
        sol = solve_pose_ik(arm, target, yaw_rad=yaw_deg * DEG)
        pose = arm.tip_pose(sol)
        yaw, tilt = rot.top_grasp_yaw(pose[:3, :3])
        assert np.linalg.norm(pose[:3, 3] - target) < 1e-5
        assert abs(float(rot.yaw_difference(yaw, yaw_deg * DEG))) < 1e-4
        assert float(tilt) < 1e-4
    sol = solve_pose_ik(arm, target, approach=[0.0, 0.0, -2.0])
    pose = arm.tip_pose(sol)
    assert np.linalg.norm(pose[:3, 3] - target) < 1e-5
    assert np.arccos(np.clip(-pose[2, 2], -1, 1)) < 1e-4


def test_pose_ik_errors() -> None:
    from gpdmp.errors import RobotError
    from gpdmp.robot.arm import load_arm
    from gpdmp.robot.ik import PoseIKSettings, solve_pose_ik

    arm = load_arm("panda")
    with pytest.raises(RobotError, match="exactly one"):
        solve_pose_ik(arm, [0.5, 0, 0.2])
    with pytest.raises(RobotError, match="exactly one"):
        solve_pose_ik(arm, [0.5, 0, 0.2], np.eye(3), yaw_rad=0.0)
    with pytest.raises(RobotError, match="rotation"):
        solve_pose_ik(arm, [0.5, 0, 0.2], 2 * np.eye(3))
    with pytest.raises(RobotError, match="out of reach"):
        solve_pose_ik(arm, [3.0, 0, 0.2], yaw_rad=0.0, settings=PoseIKSettings(restarts=2))
    with pytest.raises(RobotError, match="positive"):
        PoseIKSettings(tol_rad=0.0)

    class PositionOnly:
        name = "point"

    with pytest.raises(RobotError, match="orientation"):
        solve_pose_ik(PositionOnly(), [0.5, 0, 0.2], yaw_rad=0.0)
