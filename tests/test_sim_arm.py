"""The simulator for any arm: scene builder and MujocoArmRobot (Panda and a 6-joint URDF)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gpdmp.core.dmp import minimum_jerk
from gpdmp.errors import RobotError, SimulationError
from gpdmp.perception import detect_ball, project_points
from gpdmp.robot.arm import HOAP3Arm, load_arm
from gpdmp.sim import (
    ArmSceneConfig,
    ArmServoConfig,
    MujocoArmRobot,
    SimRecording,
    build_arm_scene,
    description_spec,
)

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def panda():
    return load_arm("panda")


@pytest.fixture(scope="module")
def sim(panda):
    robot = MujocoArmRobot(panda, ArmSceneConfig(view_size_px=(160, 120)))
    yield robot
    robot.close()


def test_panda_scene_builds_with_servos_hand_and_cameras(panda):
    scene = build_arm_scene(panda)
    m = scene.model
    assert scene.arm_joints == panda.joint_names
    assert m.nu == panda.n_joints + 2  # arm servos and the two jaws
    for cam in ("gpdmp_left", "gpdmp_right", "gpdmp_view"):
        assert m.camera(cam).id >= 0
    assert np.all(scene.kp > 0) and np.all(scene.kv > 0) and np.all(scene.force_limit > 0)
    # the pair: the requested baseline, in front of and above the task centre
    left, right = scene.camera_poses["left"], scene.camera_poses["right"]
    assert np.linalg.norm(left[:3, 3] - right[:3, 3]) == pytest.approx(0.12, abs=1e-9)
    centre = scene.workspace.centre_m
    assert left[0, 3] > centre[0] and left[2, 3] > centre[2]
    # parallel cameras; the optical axis of the pair's midpoint goes through the task centre
    assert np.abs(left[:3, :3] - right[:3, :3]).max() < 1e-12
    mid = 0.5 * (left[:3, 3] + right[:3, 3])
    assert (centre - mid) / np.linalg.norm(centre - mid) == pytest.approx(left[:3, 2], abs=1e-9)
    # the baseline is along the cameras' x axis, the left camera on the left (-x)
    assert (right[:3, 3] - left[:3, 3]) / 0.12 == pytest.approx(left[:3, 0], abs=1e-9)
    # the ball rests on the plate at the task centre
    assert scene.ball_start_m == pytest.approx(centre, abs=1e-9)
    assert scene.plate_centre_m[2] == pytest.approx(centre[2] - scene.config.ball_radius_m)


def test_hand_site_is_the_arm_models_tip(sim, panda):
    rng = np.random.default_rng(3)
    lim = panda.joint_limits_rad
    for q in rng.uniform(lim[:, 0], lim[:, 1], size=(20, panda.n_joints)):
        sim.set_arm_joints(q)
        assert np.abs(sim.hand_position() - panda.forward_kinematics(q)).max() < 1e-9
        assert np.array_equal(sim.read_arm(), q)
    sim.reset()


def test_servo_tracks_a_minimum_jerk_reach_within_one_degree(sim, panda):
    sim.reset()
    ball = sim.ball_position()
    q0 = sim.read_arm()
    q1 = panda.inverse_kinematics(ball, q0)
    n = round(1.5 * sim.control_rate_hz)
    ref = q0 + minimum_jerk(np.arange(1, n + 1) / n)[:, None] * (q1 - q0)
    measured = sim.play(ref)
    err_deg = np.degrees(np.abs(measured - ref))
    assert np.abs(q1 - q0).max() > 0.3  # a real movement
    assert err_deg.max() < 1.0
    sim.step(0.2)
    assert np.linalg.norm(sim.hand_position() - ball) < 1e-3
    rec = sim.recording()
    assert isinstance(rec, SimRecording)
    assert rec.q_measured_rad.shape == (n + 25, panda.n_joints)
    assert rec.head_measured_rad.shape == (n + 25, 0)


def test_hand_grasps_carries_and_releases_the_ball(sim, panda):
    sim.reset()
    ball = sim.ball_position()
    sim.set_arm_joints(panda.inverse_kinematics(ball))
    assert not sim.ball_held
    sim.set_hand(True)
    sim.step(0.3)
    assert sim.ball_held and sim.hand_closure() > 0.8
    q = sim.read_arm()
    target = q + np.array([0.3, 0, 0, 0, 0, 0, 0])
    sim.play(q + np.linspace(0, 1, 60)[:, None] * (target - q))
    assert np.linalg.norm(sim.ball_position() - sim.hand_position()) < 1e-4  # held where grasped
    assert np.linalg.norm(sim.ball_position() - ball) > 0.05
    sim.set_hand(False)
    released = sim.ball_position()
    sim.step(0.1)
    assert not sim.ball_held
    assert sim.ball_position() == pytest.approx(released)


def test_attached_ball_follows_the_tip_at_its_offset(sim, panda):
    sim.reset()
    sim.attach_ball([0.0, 0.0, 0.04])
    assert sim.ball_held and not sim.hand_closed
    q = sim.read_arm() + 0.2
    sim.set_arm_joints(q)
    tip = panda.tip_pose(q)
    assert sim.ball_position() == pytest.approx(tip[:3, :3] @ [0, 0, 0.04] + tip[:3, 3], abs=1e-9)
    sim.set_hand(False)
    assert not sim.ball_held
    sim.reset()


def test_open_hand_does_not_grasp_a_far_ball(sim):
    sim.reset()
    sim.set_hand(True)
    sim.step(0.3)
    assert not sim.ball_held  # the ball is on the plate, the hand above at home


def test_ball_path_is_followed(sim):
    sim.reset()
    start = sim.ball_position()
    sim.set_ball_path(lambda t: start + np.array([0.0, 0.1 * t, 0.0]))
    sim.step(0.5)
    assert sim.ball_position()[1] == pytest.approx(start[1] + 0.05, abs=1e-3)
    sim.set_ball(start)
    assert np.array_equal(sim.ball_position(), start)


def test_ball_is_seen_where_it_projects_in_both_images(sim):
    sim.reset()
    left, right = sim.grab_images()
    assert left.shape == right.shape == (240, 320, 3) and left.dtype == np.uint8
    intr = sim.scene.intrinsics
    for eye, image in (("left", left), ("right", right)):
        det = detect_ball(image)
        assert det is not None
        expected = project_points(sim.ball_position(), sim.camera_pose(eye), intr)
        assert np.linalg.norm(det.uv - expected) < 1.0
    # the simulated cameras are where the scene says they are
    assert np.abs(sim.camera_pose("left") - sim.scene.camera_poses["left"]).max() < 1e-9


def test_chessboard_pose_and_corners(sim):
    T = np.eye(4)
    T[:3, 3] = sim.scene.workspace.centre_m
    sim.pose_chessboard(T)
    assert sim.chessboard_visible
    corners = sim.chessboard_corners()
    assert corners.mean(axis=0) == pytest.approx(T[:3, 3])
    sim.hide_chessboard()
    assert not sim.chessboard_visible
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(SimulationError, match="rotation"):
        sim.pose_chessboard(bad)


def test_robot_interface_refuses_bad_commands(sim, panda):
    assert sim.read_head().shape == (0,)
    sim.command_head(np.zeros(0))
    with pytest.raises(RobotError, match="no head"):
        sim.command_head(np.zeros(2))
    with pytest.raises(RobotError, match=r"shape \(7,\)"):
        sim.command_arm(np.zeros(4))
    with pytest.raises(RobotError, match="NaN"):
        sim.command_arm(np.full(7, np.nan))
    with pytest.raises(RobotError, match="outside"):
        sim.set_arm_joints(panda.joint_limits_rad[:, 1] + 0.1)
    with pytest.raises(SimulationError, match="camera"):
        sim.render("top")
    with pytest.raises(SimulationError, match="ball position"):
        sim.set_ball([0.0, np.inf, 0.0])
    # out-of-range commands are clipped into the limits
    sim.command_arm(panda.joint_limits_rad[:, 1] + 1.0)
    sim.wait_tick()
    assert np.all(panda.within_limits(sim._q_cmd))
    sim.reset()


def test_six_joint_urdf_builds_a_scene_and_holds_a_posture():
    arm = load_arm(DATA / "arm6.urdf", tip="tool0")
    with MujocoArmRobot(arm, ArmSceneConfig(view_size_px=(64, 48))) as robot:
        assert robot.n_joints == 6
        assert np.abs(robot.hand_position() - arm.forward_kinematics(robot.read_arm())).max() < 1e-9
        q = robot.read_arm().copy()
        robot.step(0.5)
        assert np.degrees(np.abs(robot.read_arm() - q)).max() < 0.2
        assert robot.render("view").shape == (48, 64, 3)
        left, right = robot.grab_images()  # the fixed pair sees the ball in front of this arm
        assert detect_ball(left) is not None and detect_ball(right) is not None


def test_mjcf_and_urdf_descriptions_read_as_specs():
    for path in (DATA / "arm6.urdf", DATA / "arm6.xml"):
        spec = description_spec(path)
        assert spec.compile().njnt >= 6


def test_bad_settings_and_arms_are_simulation_errors(panda, tmp_path):
    with pytest.raises(SimulationError, match="baseline_m"):
        ArmSceneConfig(baseline_m=-0.1)
    with pytest.raises(SimulationError, match="camera_size_px"):
        ArmSceneConfig(camera_size_px=(320,))
    with pytest.raises(SimulationError, match="ball_radius_m"):
        ArmSceneConfig(ball_radius_m=float("nan"))
    with pytest.raises(SimulationError, match="hand"):
        ArmServoConfig(hand="magnet")
    with pytest.raises(SimulationError, match="bandwidth_hz"):
        ArmServoConfig(bandwidth_hz=0.0)
    with pytest.raises(SimulationError, match="one per arm joint"):
        build_arm_scene(panda, servo=ArmServoConfig(kp_nm_per_rad=(1.0, 2.0)))
    with pytest.raises(SimulationError, match="HOAP-3 has its own simulator"):
        build_arm_scene(HOAP3Arm())
    with pytest.raises(SimulationError, match="whole number of physics steps"):
        MujocoArmRobot(panda, control_rate_hz=7.0)
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint/></body></worldbody>")
    with pytest.raises(SimulationError, match=r"bad\.xml"):
        description_spec(bad)


def test_recorded_view_frames_make_a_gif(panda, tmp_path):
    with MujocoArmRobot(panda, ArmSceneConfig(view_size_px=(64, 48)), record_view_every=6) as r:
        r.step(0.2)
        rec = r.recording()
    assert rec.view_frames.shape == (5, 48, 64, 3)  # ticks 0, 6, ..., 24
    gif = rec.write_gif(tmp_path / "arm.gif")
    assert gif.stat().st_size > 0
    back = SimRecording.load(rec.save(tmp_path / "rec.npz"))
    assert np.array_equal(back.q_measured_rad, rec.q_measured_rad)


def test_marked_points_are_drawn_on_a_plate_that_covers_them(panda):
    marks = [(0.40, -0.05, 0.25), (0.50, 0.05, 0.25), (0.45, 0.0, 0.25)]
    scene = build_arm_scene(panda, ArmSceneConfig(marked_points_m=marks, plate_top_z_m=0.25))
    m = scene.model
    for k, p in enumerate(marks):
        assert m.geom(f"gpdmp_mark{k}").pos[:2] == pytest.approx(p[:2])
    lo = scene.plate_centre_m[:2] - scene.plate_size_m / 2
    hi = scene.plate_centre_m[:2] + scene.plate_size_m / 2
    assert np.all(np.asarray(marks)[:, :2] > lo) and np.all(np.asarray(marks)[:, :2] < hi)
    assert scene.ball_start_m[2] == pytest.approx(0.25 + scene.config.ball_radius_m)
