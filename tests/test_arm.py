"""Arms from MJCF / URDF (gpdmp.robot.arm): the Panda against its published DH table, a
generic 6-joint URDF against its own transform chain, the HOAP-3 adapter, errors."""

import math
import struct
from pathlib import Path

import numpy as np
import pytest

from gpdmp.errors import ArmDescriptionError, GpdmpError, RobotError
from gpdmp.robot.arm import (
    ARMS,
    ArmModel,
    HOAP3Arm,
    MujocoArm,
    OrientedArmModel,
    builtin_arms,
    load_arm,
)
from gpdmp.robot.hoap3 import HOAP3, HOAP3Dimensions

DATA = Path(__file__).resolve().parent / "data"
ARM6_URDF = DATA / "arm6.urdf"
ARM6_MJCF = DATA / "arm6.xml"

# ---------------------------------------------------------------- Panda, published numbers
# Franka Emika's modified (Craig) DH table: (a_{i-1} m, d_i m, alpha_{i-1} rad), theta_i = q_i.
PANDA_DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
)
PANDA_FLANGE_D_M = 0.107
PANDA_FINGERTIP_M = 0.1034
PANDA_LIMITS_RAD = (
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
)
PANDA_VELOCITY_RAD_S = (2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100)


def _mdh(a, d, alpha, theta):
    """Batched Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d), (..., 4, 4)."""
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    t = np.zeros((*theta.shape, 4, 4))
    t[..., 0, 0], t[..., 0, 1], t[..., 0, 3] = ct, -st, a
    t[..., 1, 0], t[..., 1, 1], t[..., 1, 2], t[..., 1, 3] = ca * st, ca * ct, -sa, -sa * d
    t[..., 2, 0], t[..., 2, 1], t[..., 2, 2], t[..., 2, 3] = sa * st, sa * ct, ca, ca * d
    t[..., 3, 3] = 1.0
    return t


def panda_dh_forward_kinematics(q):
    """The Panda's flange and fingertip-centre frames from the published table, (..., 4, 4) each.

    Independent of MuJoCo and of gpdmp: the product of the table's transforms, the
    flange (d = 0.107 m), the hand (flange rotated by -pi/4 about z) and the point
    0.1034 m along the hand's z axis.
    """
    q = np.asarray(q, dtype=float)
    t = np.broadcast_to(np.eye(4), (*q.shape[:-1], 4, 4))
    for i, (a, d, alpha) in enumerate(PANDA_DH):
        t = t @ _mdh(a, d, alpha, q[..., i])
    flange = t @ _mdh(0.0, PANDA_FLANGE_D_M, 0.0, np.zeros(q.shape[:-1]))
    hand = flange @ _mdh(0.0, PANDA_FINGERTIP_M, 0.0, np.full(q.shape[:-1], -math.pi / 4))
    return flange, hand


@pytest.fixture(scope="module")
def panda():
    return load_arm("panda")


def _postures(arm, n, seed):
    lim = arm.joint_limits_rad
    return np.random.default_rng(seed).uniform(lim[:, 0], lim[:, 1], (n, arm.n_joints))


def _fd_jacobian(fk, q, h=1e-6):
    cols = [(fk(q + h * e) - fk(q - h * e)) / (2 * h) for e in np.eye(q.shape[-1])]
    return np.stack(cols, axis=-1)


def test_builtin_registry():
    assert builtin_arms() == ("hoap3", "panda")
    assert set(ARMS) == {"hoap3", "panda"}
    assert all(ARMS[n].summary for n in ARMS)


def test_panda_limits_are_the_published_table(panda):
    assert panda.name == "panda"
    assert panda.n_joints == 7
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    np.testing.assert_array_equal(panda.joint_limits_rad, PANDA_LIMITS_RAD)
    np.testing.assert_array_equal(panda.velocity_limits_rad_s, PANDA_VELOCITY_RAD_S)
    assert bool(panda.within_limits(panda.initial_posture_rad))
    np.testing.assert_allclose(
        panda.initial_posture_rad, [0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4]
    )


def test_panda_tcp_and_flange_match_the_dh_table(panda):
    q = _postures(panda, 1000, 0)
    flange_dh, hand_dh = panda_dh_forward_kinematics(q)
    np.testing.assert_allclose(panda.forward_kinematics(q), hand_dh[:, :3, 3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(panda.tip_pose(q), hand_dh, rtol=0, atol=1e-9)
    flange = load_arm("panda", tip="flange")
    np.testing.assert_allclose(flange.tip_pose(q), flange_dh, rtol=0, atol=1e-9)
    link8 = load_arm("panda", tip="panda_link8")  # the flange as a body
    np.testing.assert_allclose(link8.forward_kinematics(q), flange_dh[:, :3, 3], rtol=0, atol=1e-9)


def test_panda_dh_reference_at_zero_is_the_known_pose():
    # at q = 0 the flange is at x = a4 + a7 + (a5 = -a4) ... = 0.088, z = 0.333 + 0.316 + 0.384 - 0.107
    flange, hand = panda_dh_forward_kinematics(np.zeros(7))
    np.testing.assert_allclose(
        flange[:3, 3], [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107], atol=1e-12
    )
    np.testing.assert_allclose(hand[:3, 3], [0.088, 0.0, 0.926 - 0.1034], atol=1e-12)


def test_panda_jacobians_match_central_differences(panda):
    q = _postures(panda, 100, 1)
    jac = panda.jacobian(q)
    num = _fd_jacobian(panda.forward_kinematics, q)
    assert np.abs(jac - num).max() <= 1e-6 * np.abs(jac).max()
    fk, jac2 = panda.forward_kinematics_and_jacobian(q)
    np.testing.assert_array_equal(jac2, jac)
    np.testing.assert_array_equal(fk, panda.forward_kinematics(q))
    j6 = panda.jacobian_6d(q)
    np.testing.assert_array_equal(j6[:, :3], jac)
    # angular rows: dR/dq_k R^T is the skew matrix of column k
    h = 1e-6
    rot = panda.tip_pose(q)[:, :3, :3]
    for k in range(7):
        e = np.eye(7)[k]
        d_rot = (panda.tip_pose(q + h * e)[:, :3, :3] - panda.tip_pose(q - h * e)[:, :3, :3]) / (
            2 * h
        )
        skew = d_rot @ np.swapaxes(rot, -1, -2)
        omega = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=-1)
        np.testing.assert_allclose(j6[:, 3:, k], omega, atol=1e-8)


def test_batched_shapes(panda):
    q = _postures(panda, 10, 2).reshape(2, 5, 7)
    assert panda.forward_kinematics(q).shape == (2, 5, 3)
    assert panda.jacobian(q).shape == (2, 5, 3, 7)
    assert panda.jacobian_6d(q).shape == (2, 5, 6, 7)
    assert panda.tip_pose(q).shape == (2, 5, 4, 4)
    assert panda.forward_kinematics(q[1, 3]).shape == (3,)
    np.testing.assert_array_equal(
        panda.forward_kinematics(q)[1, 3], panda.forward_kinematics(q[1, 3])
    )


def test_panda_ik_round_trip(panda):
    q_true = _postures(panda, 40, 3)
    targets = panda.forward_kinematics(q_true)
    for target in targets:
        q = panda.inverse_kinematics(target)
        assert q.shape == (7,)
        assert bool(panda.within_limits(q))
        assert np.linalg.norm(panda.forward_kinematics(q) - target) < 1e-5


def test_panda_ik_prefers_the_solution_near_q0(panda):
    q_true = _postures(panda, 10, 4)
    rng = np.random.default_rng(5)
    for q in q_true:
        q0 = panda.clip_to_limits(q + rng.normal(0, 0.02, 7))
        solution = panda.inverse_kinematics(panda.forward_kinematics(q), q0)
        assert np.linalg.norm(solution - q0) < 0.2  # the redundant arm moves little from q0


def test_ik_batched_targets(panda):
    targets = panda.forward_kinematics(_postures(panda, 4, 6)).reshape(2, 2, 3)
    q = panda.inverse_kinematics(targets)
    assert q.shape == (2, 2, 7)
    np.testing.assert_allclose(panda.forward_kinematics(q), targets, atol=1e-5)


def test_ik_unreachable_raises(panda):
    with pytest.raises(RobotError, match="out of reach of panda"):
        panda.inverse_kinematics([1.5, 0.0, 0.5])
    with pytest.raises(RobotError, match="shape"):
        panda.inverse_kinematics([0.5, 0.0])
    with pytest.raises(RobotError, match="NaN"):
        panda.inverse_kinematics([0.5, np.nan, 0.3])
    with pytest.raises(RobotError, match="tol_m"):
        panda.inverse_kinematics([0.5, 0.0, 0.3], tol_m=0.0)


def test_joint_checks(panda):
    with pytest.raises(RobotError, match=r"\(\.\.\., 7\)"):
        panda.forward_kinematics(np.zeros(6))
    with pytest.raises(RobotError, match="NaN"):
        panda.jacobian(np.full(7, np.nan))
    q = np.array(PANDA_LIMITS_RAD)[:, 1] + 0.1
    assert not bool(panda.within_limits(q))
    np.testing.assert_array_equal(panda.clip_to_limits(q), np.array(PANDA_LIMITS_RAD)[:, 1])
    assert issubclass(RobotError, GpdmpError)
    assert issubclass(ArmDescriptionError, RobotError)


def test_protocols():
    for arm in (load_arm("panda"), load_arm("hoap3"), load_arm(ARM6_URDF, tip="tool0")):
        assert isinstance(arm, ArmModel)
        assert isinstance(arm, OrientedArmModel)
        assert len(arm.description_hash) == 64
        assert arm.joint_limits_rad.shape == (arm.n_joints, 2)
        assert arm.initial_posture_rad.shape == (arm.n_joints,)
    hoap3 = HOAP3()  # the HOAP-3's own model implements the protocol itself
    assert isinstance(hoap3, ArmModel)
    assert hoap3.description_hash == load_arm("hoap3").description_hash
    assert not isinstance(object(), ArmModel)


def test_description_hash_follows_the_kinematics(panda):
    assert load_arm("panda").description_hash == panda.description_hash
    assert load_arm("panda", name="other").description_hash == panda.description_hash
    assert load_arm("panda", tip="flange").description_hash != panda.description_hash
    reordered = load_arm("panda", joints=[f"panda_joint{i}" for i in (2, 1, 3, 4, 5, 6, 7)])
    assert reordered.description_hash != panda.description_hash


def test_joint_selection_reorders_and_holds(panda):
    order = [f"panda_joint{i}" for i in (7, 6, 5, 4, 3, 2, 1)]
    reordered = load_arm("panda", joints=order)
    assert reordered.joint_names == tuple(order)
    q = _postures(panda, 20, 7)
    np.testing.assert_allclose(
        reordered.forward_kinematics(q[:, ::-1]), panda.forward_kinematics(q), atol=1e-12
    )
    np.testing.assert_allclose(
        reordered.jacobian(q[:, ::-1]), panda.jacobian(q)[..., ::-1], atol=1e-12
    )
    np.testing.assert_array_equal(reordered.joint_limits_rad, panda.joint_limits_rad[::-1])
    # a subset: the other joints are held at the "home" keyframe
    sub = load_arm("panda", joints=["panda_joint1", "panda_joint2", "panda_joint4"])
    q_full = np.tile(panda.initial_posture_rad, (20, 1))
    q_full[:, [0, 1, 3]] = q[:, [0, 1, 3]]
    np.testing.assert_allclose(
        sub.forward_kinematics(q[:, [0, 1, 3]]), panda.forward_kinematics(q_full), atol=1e-12
    )
    assert sub.jacobian(q[0, [0, 1, 3]]).shape == (3, 3)


def test_copy_is_independent(panda):
    other = panda.copy()
    assert other.description_hash == panda.description_hash
    q = _postures(panda, 5, 8)
    np.testing.assert_array_equal(other.forward_kinematics(q), panda.forward_kinematics(q))


# ---------------------------------------------------------------- HOAP-3 adapter
def test_hoap3_adapter_matches_hoap3():
    robot = HOAP3()
    arm = load_arm("hoap3")
    assert isinstance(arm, HOAP3Arm)
    assert arm.name == "hoap3"
    assert arm.n_joints == 4
    assert arm.joint_names == robot.joint_names
    assert arm.velocity_limits_rad_s is None
    np.testing.assert_array_equal(arm.joint_limits_rad, robot.joint_limits)
    np.testing.assert_array_equal(arm.initial_posture_rad, robot.initial_posture_rad)
    q = _postures(arm, 50, 9)
    np.testing.assert_array_equal(arm.forward_kinematics(q), robot.forward_kinematics(q))
    np.testing.assert_array_equal(arm.jacobian(q), robot.jacobian(q))
    j6 = arm.jacobian_6d(q)
    np.testing.assert_array_equal(j6[:, :3], robot.jacobian(q))
    h = 1e-6
    rot = arm.tip_pose(q)[:, :3, :3]
    for k in range(4):
        e = np.eye(4)[k]
        d_rot = (arm.tip_pose(q + h * e)[:, :3, :3] - arm.tip_pose(q - h * e)[:, :3, :3]) / (2 * h)
        skew = d_rot @ np.swapaxes(rot, -1, -2)
        omega = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=-1)
        np.testing.assert_allclose(j6[:, 3:, k], omega, atol=1e-8)


def test_hoap3_adapter_ik_and_hash():
    arm = HOAP3Arm()
    targets = arm.forward_kinematics(_postures(arm, 30, 10))
    q = arm.inverse_kinematics(targets)  # a batch of targets, one after the other
    assert q.shape == (30, 4)
    assert np.all(arm.within_limits(q))
    assert np.linalg.norm(arm.forward_kinematics(q) - targets, axis=-1).max() < 1e-5
    with pytest.raises(RobotError, match="out of reach of hoap3"):
        arm.inverse_kinematics([1.0, 0.0, 0.0])
    longer = HOAP3Arm(HOAP3(dimensions=HOAP3Dimensions(arm_link3_m=0.2)))
    assert longer.description_hash != arm.description_hash
    assert HOAP3Arm().description_hash == arm.description_hash
    with pytest.raises(ArmDescriptionError, match="hoap3"):
        load_arm("hoap3", tip="hand")


# ---------------------------------------------------------------- a generic 6-joint URDF
def _rot(axis, angle):
    c, s = math.cos(angle), math.sin(angle)
    x, y, z = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.array(
        [
            [c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
            [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
            [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)],
        ]
    )


def _urdf_origin(xyz, rpy):
    """URDF <origin>: translation xyz, then fixed-axis roll-pitch-yaw (R = Rz Ry Rx)."""
    t = np.eye(4)
    t[:3, :3] = _rot((0, 0, 1), rpy[2]) @ _rot((0, 1, 0), rpy[1]) @ _rot((1, 0, 0), rpy[0])
    t[:3, 3] = xyz
    return t


HALF_PI = math.pi / 2
# arm6.urdf written out again: (origin xyz, origin rpy, axis) of each joint, then the tool.
ARM6_JOINTS = (
    ((0, 0, 0.15), (0, 0, 0), (0, 0, 1)),
    ((0, 0.05, 0.1), (0, 0, 0), (0, 1, 0)),
    ((0, -0.02, 0.35), (0, 0, 0), (0, 1, 0)),
    ((0.3, 0, 0.03), (0, HALF_PI, 0), (0, 0, 1)),
    ((0, 0, 0.05), (0, -HALF_PI, 0), (0, 1, 0)),
    ((0.08, 0, 0), (0, 0, 0), (1, 0, 0)),
)
ARM6_TOOL = ((0.06, 0, 0.01), (0.1, 0.2, 0.3))
ARM6_LIMITS = ((-2.9, 2.9), (-1.9, 1.9), (-2.5, 2.5), (-3.0, 3.0), (-2.0, 2.0), (-math.pi, math.pi))
ARM6_VELOCITY = (2.0, 2.0, 2.5, 3.0, 3.0, 4.0)


def arm6_tool_pose(q):
    """Pose of arm6's tool0 link for joint values q (6,): the URDF's transform chain."""
    t = np.eye(4)
    for (xyz, rpy, axis), angle in zip(ARM6_JOINTS, q, strict=True):
        joint = np.eye(4)
        joint[:3, :3] = _rot(axis, angle)
        t = t @ _urdf_origin(xyz, rpy) @ joint
    return t @ _urdf_origin(*ARM6_TOOL)


@pytest.fixture(scope="module")
def arm6():
    return load_arm(ARM6_URDF, tip="tool0")


def test_arm6_urdf_joints_limits_velocities(arm6):
    assert isinstance(arm6, MujocoArm)
    assert arm6.name == "arm6"
    assert arm6.joint_names == tuple(f"joint{i}" for i in range(1, 7))
    np.testing.assert_allclose(arm6.joint_limits_rad, ARM6_LIMITS, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(arm6.velocity_limits_rad_s, ARM6_VELOCITY)
    np.testing.assert_array_equal(arm6.initial_posture_rad, np.zeros(6))
    assert arm6.model.nmesh == 0  # the package:// meshes were stripped
    assert arm6.model.ngeom == 1  # the base's collision cylinder stays


def test_arm6_fk_matches_the_urdf_chain(arm6):
    q = _postures(arm6, 200, 11)
    expected = np.array([arm6_tool_pose(row) for row in q])
    np.testing.assert_allclose(arm6.tip_pose(q), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(arm6.forward_kinematics(np.zeros(6)), [0.49, 0.03, 0.64], atol=1e-15)
    jac = arm6.jacobian(q)
    assert np.abs(jac - _fd_jacobian(arm6.forward_kinematics, q)).max() <= 1e-6 * np.abs(jac).max()


def test_arm6_ik_round_trip(arm6):
    for target in arm6.forward_kinematics(_postures(arm6, 10, 12)):
        q = arm6.inverse_kinematics(target)
        assert np.linalg.norm(arm6.forward_kinematics(q) - target) < 1e-5


def test_arm6_mjcf_variant_is_the_same_arm(arm6):
    mjcf = load_arm(ARM6_MJCF, tip="tool0")
    q = _postures(arm6, 200, 13)
    np.testing.assert_allclose(mjcf.tip_pose(q), arm6.tip_pose(q), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(mjcf.joint_limits_rad, arm6.joint_limits_rad)
    np.testing.assert_array_equal(mjcf.velocity_limits_rad_s, arm6.velocity_limits_rad_s)
    assert mjcf.description_hash == arm6.description_hash
    site = load_arm(ARM6_MJCF, tip="tcp")  # a site at tool0's origin
    assert site.tip_kind == "site"
    np.testing.assert_allclose(site.tip_pose(q), arm6.tip_pose(q), rtol=0, atol=1e-12)


def test_arm6_camera_branch_and_joint_errors():
    camera = load_arm(ARM6_URDF, tip="camera_link")
    assert camera.joint_names == ("joint1",)
    with pytest.raises(ArmDescriptionError, match=r"one chain.*tool0, camera_link"):
        load_arm(ARM6_URDF)
    with pytest.raises(ArmDescriptionError, match=r"arm6\.urdf.*unknown tip 'tool'"):
        load_arm(ARM6_URDF, tip="tool")
    with pytest.raises(ArmDescriptionError, match=r"unknown joint\(s\) 'jointX'.*joint1, joint2"):
        load_arm(ARM6_URDF, tip="tool0", joints=["joint1", "jointX"])
    with pytest.raises(ArmDescriptionError, match="'joint3' does not move the tip 'camera_link'"):
        load_arm(ARM6_URDF, tip="camera_link", joints=["joint1", "joint3"])
    with pytest.raises(ArmDescriptionError, match="no movable"):
        load_arm(ARM6_URDF, tip="base_link")
    with pytest.raises(ArmDescriptionError, match="selected twice: joint1"):
        load_arm(ARM6_URDF, tip="tool0", joints=["joint1", "joint1"])


def test_continuous_range_option():
    wide = load_arm(ARM6_URDF, tip="tool0", continuous_range_rad=(-2 * math.pi, 2 * math.pi))
    np.testing.assert_array_equal(wide.joint_limits_rad[5], [-2 * math.pi, 2 * math.pi])
    with pytest.raises(ArmDescriptionError, match="'joint6' is an unbounded continuous hinge"):
        load_arm(ARM6_URDF, tip="tool0", continuous_range_rad=None)


def test_velocity_and_posture_overrides():
    arm = load_arm(ARM6_URDF, tip="tool0", velocity_limits_rad_s=[1, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(arm.velocity_limits_rad_s, np.ones(6))
    with pytest.raises(ArmDescriptionError, match=r"'joint2' has velocity limit 0\.0"):
        load_arm(ARM6_URDF, tip="tool0", velocity_limits_rad_s={"joint2": 0.0})
    partial = load_arm(ARM6_URDF, tip="tool0", velocity_limits_rad_s={"joint2": 1.5})
    np.testing.assert_array_equal(partial.velocity_limits_rad_s, [np.inf, 1.5, *[np.inf] * 4])
    posture = load_arm(ARM6_URDF, tip="tool0", initial_posture_rad=[0.1] * 6)
    np.testing.assert_array_equal(posture.initial_posture_rad, [0.1] * 6)
    with pytest.raises(ArmDescriptionError, match="outside the joint limits"):
        load_arm(ARM6_URDF, tip="tool0", initial_posture_rad=[3.0] * 6)


# ---------------------------------------------------------------- file errors and meshes
def test_file_errors(tmp_path):
    with pytest.raises(ArmDescriptionError, match=r"missing\.urdf: no such file"):
        load_arm(tmp_path / "missing.urdf", tip="tool0")
    broken = tmp_path / "broken.urdf"
    broken.write_text(ARM6_URDF.read_text()[:-40])
    with pytest.raises(ArmDescriptionError, match=r"broken\.urdf: not valid XML"):
        load_arm(broken, tip="tool0")
    other = tmp_path / "other.xml"
    other.write_text("<svg/>")
    with pytest.raises(ArmDescriptionError, match=r"root element <svg> is neither"):
        load_arm(other)
    with pytest.raises(ArmDescriptionError, match="no built-in arm and no file named 'kuka'"):
        load_arm("kuka")
    with pytest.raises(ArmDescriptionError, match="panda' takes no mesh_dirs"):
        load_arm("panda", mesh_dirs=[tmp_path])


def test_mujoco_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text(
        '<mujoco><worldbody><body><joint type="hinge" range="1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(ArmDescriptionError, match=r"bad\.xml: MuJoCo cannot"):
        load_arm(bad)
    slide = tmp_path / "slide.xml"
    slide.write_text(
        '<mujoco><worldbody><body name="cart"><joint name="rail" type="slide"/>'
        '<geom size="0.1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(
        ArmDescriptionError, match=r"slide\.xml: joint 'rail' is an unbounded slide joint"
    ):
        load_arm(slide)
    bounded = slide.read_text().replace('type="slide"', 'type="slide" range="-0.5 0.5"')
    slide.write_text(bounded)
    cart = load_arm(slide)  # one chain: the tip defaults to the last body
    assert cart.tip == "cart"
    np.testing.assert_array_equal(cart.joint_limits_rad, [[-0.5, 0.5]])
    np.testing.assert_allclose(cart.jacobian([0.2]), [[0.0], [0.0], [1.0]], atol=1e-15)  # along z
    assert cart.velocity_limits_rad_s is None


def _write_tetrahedron_stl(path, size):
    vertices = np.array([[0, 0, 0], [size, 0, 0], [0, size, 0], [0, 0, size]], dtype=float)
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(faces)))
        for face in faces:
            a, b, c = vertices[list(face)]
            normal = np.cross(b - a, c - a)
            f.write(struct.pack("<12fH", *normal / np.linalg.norm(normal), *a, *b, *c, 0))


def test_meshes_resolved_from_mesh_dirs(tmp_path, arm6):
    with pytest.raises(
        ArmDescriptionError,
        match=r"mesh file 'package://arm6_description/meshes/link2\.stl' not found",
    ):
        load_arm(ARM6_URDF, tip="tool0", mesh_dirs=[tmp_path])
    with pytest.raises(ArmDescriptionError, match="no such directory"):
        load_arm(ARM6_URDF, tip="tool0", mesh_dirs=[tmp_path / "nowhere"])
    _write_tetrahedron_stl(tmp_path / "arm6_description" / "meshes" / "link2.stl", 100.0)
    with_mesh = load_arm(ARM6_URDF, tip="tool0", mesh_dirs=[tmp_path])
    assert with_mesh.model.nmesh == 1
    q = _postures(arm6, 20, 14)
    np.testing.assert_array_equal(with_mesh.forward_kinematics(q), arm6.forward_kinematics(q))
    assert with_mesh.description_hash == arm6.description_hash


def test_hash_ignores_form_but_not_kinematics(tmp_path, arm6):
    text = ARM6_URDF.read_text()
    cosmetic = tmp_path / "cosmetic.urdf"
    cosmetic.write_text(text.replace('<robot name="arm6">', '<robot name="renamed">\n  <!-- x -->'))
    assert load_arm(cosmetic, tip="tool0").description_hash == arm6.description_hash
    for old, new in (
        ('lower="-1.9" upper="1.9"', 'lower="-1.9" upper="1.8"'),  # a limit
        ('velocity="2.5"', 'velocity="2.4"'),  # a speed limit
        ('xyz="0 -0.02 0.35"', 'xyz="0 -0.02 0.36"'),  # a link length
        ('rpy="0.1 0.2 0.3"', 'rpy="0.1 0.2 0.31"'),  # the tool's orientation
    ):
        assert old in text
        changed = tmp_path / "changed.urdf"
        changed.write_text(text.replace(old, new))
        assert load_arm(changed, tip="tool0").description_hash != arm6.description_hash, new


def test_bad_velocity_in_urdf(tmp_path):
    bad = tmp_path / "bad_velocity.urdf"
    bad.write_text(ARM6_URDF.read_text().replace('velocity="2.5"', 'velocity="fast"'))
    with pytest.raises(
        ArmDescriptionError, match=r"bad_velocity\.urdf: joint 'joint3' has velocity limit 'fast'"
    ):
        load_arm(bad, tip="tool0")
    zero = tmp_path / "zero_velocity.urdf"
    zero.write_text(ARM6_URDF.read_text().replace('velocity="2.5"', 'velocity="0"'))
    with pytest.raises(
        ArmDescriptionError, match=r"zero_velocity\.urdf: joint 'joint3' has velocity limit 0"
    ):
        load_arm(zero, tip="tool0")


def test_reversed_or_missing_limits_are_errors(tmp_path):
    reversed_range = tmp_path / "reversed.xml"
    reversed_range.write_text(
        '<mujoco><worldbody><body name="a"><joint name="j" type="hinge" range="1 0.5"/>'
        '<geom size="0.1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(
        ArmDescriptionError, match=r"reversed\.xml: joint 'j' has limits \[1\.0, 0\.5\]"
    ):
        load_arm(reversed_range)
    text = ARM6_URDF.read_text()
    no_limit = tmp_path / "no_limit.urdf"
    no_limit.write_text(
        text.replace('<limit lower="-2.5" upper="2.5" effort="30" velocity="2.5"/>', "")
    )
    with pytest.raises(
        ArmDescriptionError, match=r"revolute joint 'joint3' has limits \[0\.0, 0\.0\]"
    ):
        load_arm(no_limit, tip="tool0")
    load_arm(no_limit, tip="tool0", joints=["joint1", "joint2"])  # joint3 not an arm joint: fine
    ball = tmp_path / "ball.xml"
    ball.write_text(
        '<mujoco><worldbody><body name="a"><joint name="j" type="hinge" range="-1 1"/><geom size="0.1"/>'
        '<body name="b" pos="0.2 0 0"><joint name="wrist" type="ball"/><geom size="0.1"/>'
        "</body></body></worldbody></mujoco>"
    )
    arm = load_arm(ball)  # the ball joint is held
    assert arm.joint_names == ("j",)
    with pytest.raises(ArmDescriptionError, match="'wrist' is a ball joint"):
        load_arm(ball, joints=["j", "wrist"])
    with pytest.raises(ArmDescriptionError, match="got the string"):
        load_arm(ball, joints="j")  # type: ignore[arg-type]
