"""HOAP-3 kinematics against the manual's test vectors, the robot protocols and the kinematic robot."""

import numpy as np
import pytest

from gpdmp.errors import RobotError
from gpdmp.robot.hoap3 import HOAP3, HOAP3Dimensions
from gpdmp.robot.protocols import KinematicRobot, Robot

DEG = np.pi / 180
# (q in degrees, hand in metres) from ../shared/reference/hoap3.md
EXACT = [
    ((0, 0, 0, 0), (0.24700, -0.11100, 0.12500)),
    ((90, 0, 0, 0), (-0.03500, -0.11100, -0.15700)),
    ((0, -90, 0, 0), (-0.03500, -0.39300, 0.12500)),
    ((0, 0, 0, -90), (0.07600, -0.11100, 0.29600)),
    ((0, 0, 90, -90), (0.07600, -0.28200, 0.12500)),
]
ROUNDED = [  # printed to 5 decimals in the reference: agreement within the rounding
    ((30, -20, 10, -60), (0.19021, -0.20237, 0.16337)),
    ((45, -30, -20, -80), (0.18342, -0.13147, 0.13038)),
]


@pytest.fixture(scope="module")
def robot():
    return HOAP3()


@pytest.mark.parametrize(("q_deg", "hand"), EXACT)
def test_fk_exact_vectors(robot, q_deg, hand):
    np.testing.assert_allclose(robot.forward_kinematics(np.array(q_deg) * DEG), hand, atol=1e-9)


@pytest.mark.parametrize(("q_deg", "hand"), ROUNDED)
def test_fk_rounded_vectors(robot, q_deg, hand):
    np.testing.assert_allclose(robot.forward_kinematics(np.array(q_deg) * DEG), hand, atol=5e-6)


def test_fk_batched_any_shape(robot):
    q = np.random.default_rng(0).uniform(-1, 0.5, (3, 5, 4))
    p = robot.forward_kinematics(q)
    assert p.shape == (3, 5, 3)
    np.testing.assert_allclose(p[1, 2], robot.forward_kinematics(q[1, 2]), atol=1e-15)


def test_jacobian_matches_finite_differences(robot):
    q = np.random.default_rng(1).uniform(-1.0, 0.5, (20, 4))
    jac = robot.jacobian(q)
    eps = 1e-6
    num = np.stack(
        [
            (robot.forward_kinematics(q + eps * e) - robot.forward_kinematics(q - eps * e))
            / (2 * eps)
            for e in np.eye(4)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(jac, num, atol=1e-8)


def test_ik_round_trip_within_limits(robot):
    rng = np.random.default_rng(2)
    lim = robot.joint_limits
    # random postures in a comfortable part of the ranges, reached from the natural posture
    q_true = rng.uniform(
        lim[:, 0] * 0.6 + lim[:, 1] * 0.4, lim[:, 0] * 0.4 + lim[:, 1] * 0.6, (50, 4)
    )
    q_true[:, 3] = rng.uniform(-1.9, -0.6, 50)
    target = robot.forward_kinematics(q_true)
    q = robot.inverse_kinematics(target, strict=False)
    assert robot.within_limits(q).all()
    miss = np.linalg.norm(robot.forward_kinematics(q) - target, axis=-1)
    assert np.median(miss) < 1e-6
    assert np.mean(miss < 1e-5) > 0.9


def test_ik_is_deterministic(robot):
    p = np.array([0.15, -0.15, 0.05])
    np.testing.assert_array_equal(robot.inverse_kinematics(p), robot.inverse_kinematics(p))


def test_ik_unreachable_raises(robot):
    with pytest.raises(RobotError, match="out of reach"):
        robot.inverse_kinematics([0.6, -0.1, 0.1])


@pytest.mark.parametrize("bad", [[0.1, 0.2], [np.nan, 0, 0, 0]])
def test_bad_joint_input(robot, bad):
    with pytest.raises(RobotError):
        robot.forward_kinematics(bad)


def test_head_and_cameras(robot):
    left, right = robot.camera_poses([0.0, 0.0])
    # eyes 5 cm in front of and 4 mm below the tilt axis at (-0.020, 0, 0.228), 6 cm apart
    np.testing.assert_allclose(left[:3, 3], [0.03, 0.03, 0.224], atol=1e-12)
    np.testing.assert_allclose(right[:3, 3], [0.03, -0.03, 0.224], atol=1e-12)
    np.testing.assert_allclose(right[:3, 2], [1, 0, 0], atol=1e-12)  # optical axis forward
    np.testing.assert_allclose(right[:3, 0], [0, -1, 0], atol=1e-12)  # image x to the right
    # a negative tilt looks down, a positive pan looks left
    down = robot.camera_pose([0.0, -0.5])
    assert down[2, 2] < -0.4
    leftward = robot.camera_pose([0.5, 0.0])
    assert leftward[1, 2] > 0.4


def test_kinematic_robot_follows_commands():
    bot = KinematicRobot()
    assert isinstance(bot, Robot)
    q = bot.read_arm()
    bot.command_arm(q + 0.1)
    np.testing.assert_array_equal(bot.read_arm(), q)
    bot.wait_tick()
    np.testing.assert_allclose(bot.read_arm(), q + 0.1)
    assert bot.time_s == pytest.approx(1 / 120)
    with pytest.raises(RobotError, match="no cameras"):
        bot.grab_images()


def test_camera_spec_is_consistent(robot):
    cam = robot.camera
    a = cam.camera_matrix()
    assert a[0, 0] == a[1, 1] == pytest.approx(cam.focal_px)
    assert 2 * np.degrees(np.arctan(0.5 * cam.height_px / a[1, 1])) == pytest.approx(cam.fovy_deg)
    assert cam.fovx_deg > cam.fovy_deg


def test_ik_strict_tolerance_is_in_metres(robot):
    # a loose convergence tolerance must not loosen the reachability check
    with pytest.raises(RobotError, match="out of reach"):
        robot.inverse_kinematics([0.5, 0.0, 0.0], tol_m=1e-3)
    q = robot.inverse_kinematics([0.15, -0.15, 0.05], tol_m=1e-3)
    assert np.linalg.norm(robot.forward_kinematics(q) - [0.15, -0.15, 0.05]) < 1e-3


def test_camera_spec_project_matches_the_vision_pinhole():
    from gpdmp.perception import CameraIntrinsics
    from gpdmp.robot.hoap3 import CameraSpec

    spec = CameraSpec()
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-0.2, 0.2, (50, 2)), rng.uniform(0.1, 1.0, 50)])
    pixels, depth = spec.project(pts.reshape(5, 10, 3))
    assert pixels.shape == (5, 10, 2) and depth.shape == (5, 10)
    np.testing.assert_array_equal(depth.ravel(), pts[:, 2])
    expected = CameraIntrinsics.from_spec(spec).project(pts)
    np.testing.assert_allclose(pixels.reshape(-1, 2), expected, rtol=0, atol=1e-9)
    # the optical axis hits the image centre; a point 1 m ahead, 1 focal-length-pixel right
    centre, _ = spec.project([0.0, 0.0, 2.0])
    np.testing.assert_allclose(centre, [(spec.width_px - 1) / 2, (spec.height_px - 1) / 2])
    right, _ = spec.project([1.0 / spec.focal_px, 0.0, 1.0])
    assert right[0] == pytest.approx(centre[0] + 1.0)
    with pytest.raises(RobotError, match=r"\(\.\.\., 3\)"):
        spec.project(np.zeros((4, 2)))


def test_hoap3_implements_the_arm_model_protocol() -> None:
    from gpdmp.robot.arm import ArmModel, HOAP3Arm
    from gpdmp.robot.protocols import ActiveHead, StereoCameras

    kin = HOAP3()
    assert isinstance(kin, ArmModel)
    assert (kin.name, kin.n_joints, kin.velocity_limits_rad_s) == ("hoap3", 4, None)
    np.testing.assert_array_equal(kin.joint_limits_rad, kin.joint_limits)
    assert kin.description_hash == HOAP3Arm(kin).description_hash
    longer = HOAP3(dimensions=HOAP3Dimensions(arm_link3_m=0.2))
    assert longer.description_hash != kin.description_hash
    robot = KinematicRobot(kin)
    assert isinstance(robot, Robot) and isinstance(robot, ActiveHead)
    assert isinstance(robot, StereoCameras)  # the method exists (it raises without render=)
    assert robot.has_head and robot.read_head().shape == (2,)
    robot.command_head([0.1, -0.2])
    robot.wait_tick()
    np.testing.assert_allclose(robot.read_head(), [0.1, -0.2])
    robot.command_head([5.0, -5.0])  # clipped into the head ranges
    robot.wait_tick()
    np.testing.assert_allclose(robot.read_head(), [kin.head_limits[0, 1], kin.head_limits[1, 0]])


def test_the_protocols_live_in_one_place_and_import_from_the_old_paths() -> None:
    import gpdmp.robot
    import gpdmp.robot.hoap3
    import gpdmp.robot.protocols

    names = (
        "Robot",
        "ActiveHead",
        "StereoCameras",
        "HeadKinematics",
        "SinglePoseHeadKinematics",
        "KinematicRobot",
        "head_joint_count",
        "arm_joint_count",
        "arm_limits_rad",
    )
    for name in names:
        obj = getattr(gpdmp.robot.protocols, name)
        assert getattr(gpdmp.robot, name) is obj, name
        assert getattr(gpdmp.robot.hoap3, name) is obj, name
        assert obj.__module__ == "gpdmp.robot.protocols", name


def test_hoap3_poses_a_camera_for_one_posture_as_its_batched_chain() -> None:
    from gpdmp.robot.protocols import HeadKinematics, SinglePoseHeadKinematics

    kin = HOAP3()
    assert isinstance(kin, HeadKinematics) and isinstance(kin, SinglePoseHeadKinematics)
    rng = np.random.default_rng(4)
    lim = kin.head_limits
    for eye in ("left", "right"):
        for head in rng.uniform(lim[:, 0], lim[:, 1], size=(25, 2)):
            np.testing.assert_allclose(
                kin.camera_pose_single(head, eye), kin.camera_pose(head, eye), rtol=0, atol=1e-12
            )
    other = HOAP3(dimensions=HOAP3Dimensions(head_link1_m=0.2))  # its own rows, not the default's
    head = np.array([0.3, -0.2])
    np.testing.assert_allclose(
        other.camera_pose_single(head, "right"), other.camera_pose(head, "right"), atol=1e-12
    )
    assert not np.allclose(other.camera_pose_single(head), kin.camera_pose_single(head))
    with pytest.raises(RobotError, match="eye"):
        kin.camera_pose_single(head, "middle")
