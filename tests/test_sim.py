"""The simulated HOAP-3 (gpdmp.sim): kinematic agreement, tracking, cameras, hand, scene."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gpdmp.errors import RobotError, SimulationError
from gpdmp.robot.hoap3 import HOAP3, Robot
from gpdmp.sim import (
    ChessboardSpec,
    MujocoRobot,
    SceneConfig,
    SimRecording,
    build_mjcf,
    look_at_angles,
    sphere_image_centre,
)

BALL = np.array([0.15, -0.12, 0.02])


@pytest.fixture(scope="module")
def shared_sim():
    sim = MujocoRobot()
    yield sim
    sim.close()


@pytest.fixture()
def sim(shared_sim: MujocoRobot) -> MujocoRobot:
    shared_sim.reset()
    return shared_sim


def minimum_jerk(q0: np.ndarray, q1: np.ndarray, duration_s: float, rate_hz: float) -> np.ndarray:
    """Rows reached at the end of ticks 1..n of a minimum-jerk move from q0 to q1."""
    n = round(duration_s * rate_hz)
    s = np.arange(1, n + 1) / n
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    return q0 + (q1 - q0) * blend[:, None]


def red_centroid(image: np.ndarray) -> tuple[np.ndarray, int]:
    """Centroid (u, v) in pixels of the saturated-red pixels and their count."""
    rgb = image.astype(int)
    mask = (
        (rgb[..., 0] > 120)
        & (rgb[..., 1] < 0.45 * rgb[..., 0])
        & (rgb[..., 2] < 0.45 * rgb[..., 0])
    )
    v, u = np.nonzero(mask)
    if len(u) == 0:
        return np.full(2, np.nan), 0
    return np.array([u.mean(), v.mean()]), len(u)


def project(kin: HOAP3, head: np.ndarray, eye: str, point: np.ndarray) -> np.ndarray:
    """Pinhole projection (paper eq. 18) of a base-frame point into one eye, pixels."""
    T = kin.camera_pose(head, eye)
    p = T[:3, :3].T @ (point - T[:3, 3])
    uvw = kin.camera.camera_matrix() @ p
    return uvw[:2] / uvw[2]


# ------------------------------------------------------------------ model
def test_implements_robot_protocol(sim: MujocoRobot) -> None:
    assert isinstance(sim, Robot)
    assert sim.control_rate_hz == 120.0
    assert sim.substeps == 10
    assert sim.physics_dt_s == pytest.approx(1 / 1200, abs=1e-15)


def test_hand_site_equals_forward_kinematics(sim: MujocoRobot) -> None:
    kin = sim.kinematics
    lim = kin.joint_limits
    rng = np.random.default_rng(1)
    qs = rng.uniform(lim[:, 0], lim[:, 1], size=(200, 4))
    worst = 0.0
    for q in qs:
        sim.set_arm_joints(q)
        assert np.array_equal(sim.read_arm(), q)
        worst = max(worst, float(np.max(np.abs(sim.hand_position() - kin.forward_kinematics(q)))))
    assert worst < 1e-9
    # the joint bodies are the DH frames themselves (orientation too, so qpos == q)
    q = qs[0]
    sim.set_arm_joints(q)
    frames = kin.link_frames(q)
    for k, name in enumerate(kin.joint_names):
        body = sim.data.body(f"{name}_link")
        assert np.allclose(body.xpos, frames[k + 2, :3, 3], atol=1e-12)
        assert np.allclose(body.xmat.reshape(3, 3), frames[k + 2, :3, :3], atol=1e-12)


def test_model_follows_the_kinematic_module() -> None:
    # one source of truth: other link lengths and eye placement give a matching simulator
    from gpdmp.robot.hoap3 import HOAP3Dimensions

    kin = HOAP3(
        dimensions=HOAP3Dimensions(arm_link2_m=0.13, arm_link3_m=0.2, eye_half_baseline_m=0.04)
    )
    sim = MujocoRobot(kin)
    rng = np.random.default_rng(4)
    lim = kin.joint_limits
    for q in rng.uniform(lim[:, 0], lim[:, 1], size=(20, 4)):
        sim.set_arm_joints(q)
        assert np.allclose(sim.hand_position(), kin.forward_kinematics(q), atol=1e-12)
    head = np.array([0.2, -0.3])
    sim.set_head_joints(head)
    assert np.allclose(sim.camera_pose("right"), kin.camera_pose(head, "right"), atol=1e-12)
    sim.close()


def test_reference_test_vectors(sim: MujocoRobot) -> None:
    # hoap3.md forward-kinematics table, via the simulator
    cases = [
        ((0, 0, 0, 0), (0.24700, -0.11100, 0.12500)),
        ((90, 0, 0, 0), (-0.03500, -0.11100, -0.15700)),
        ((0, -90, 0, 0), (-0.03500, -0.39300, 0.12500)),
        ((0, 0, 90, -90), (0.07600, -0.28200, 0.12500)),
        ((30, -20, 10, -60), (0.19021, -0.20237, 0.16337)),
    ]
    for q_deg, hand in cases:
        sim.set_arm_joints(np.radians(q_deg))
        assert np.allclose(sim.hand_position(), hand, atol=6e-6)


def test_camera_poses_equal_kinematic_model(sim: MujocoRobot) -> None:
    kin = sim.kinematics
    rng = np.random.default_rng(2)
    hl = kin.head_limits
    for head in rng.uniform(hl[:, 0], hl[:, 1], size=(20, 2)):
        sim.set_head_joints(head)
        for eye in ("left", "right"):
            assert np.allclose(sim.camera_pose(eye), kin.camera_pose(head, eye), atol=1e-12)
    sim.set_head_joints([0.0, 0.0])
    baseline = sim.camera_pose("left")[:3, 3] - sim.camera_pose("right")[:3, 3]
    assert np.linalg.norm(baseline) == pytest.approx(0.06, abs=1e-12)
    assert sim.model.cam_fovy[sim.model.camera("left_eye").id] == pytest.approx(kin.camera.fovy_deg)


def test_joint_ranges_and_torque_limits_in_model(sim: MujocoRobot) -> None:
    kin = sim.kinematics
    m = sim.model
    for k, name in enumerate(kin.joint_names):
        j = m.joint(name).id
        assert m.jnt_limited[j]
        assert np.allclose(m.jnt_range[j], kin.joint_limits[k])
        a = m.actuator(name).id
        assert m.actuator_forcelimited[a]
        assert np.allclose(m.actuator_forcerange[a], [-3.0, 3.0])
    masses = [m.body_mass[m.body(f"{n}_link").id] for n in kin.joint_names]
    assert all(0.15 <= mass <= 0.4 for mass in masses)


def test_joint_limits_enforced(sim: MujocoRobot) -> None:
    kin = sim.kinematics
    lim = kin.joint_limits
    beyond = lim[:, 1] + 0.5  # far past every upper limit
    with pytest.raises(RobotError, match="outside the joint ranges"):
        sim.set_arm_joints(beyond)
    q0 = sim.read_arm()
    sim.play(minimum_jerk(q0, beyond, 0.8, 120.0))
    sim.step(0.3)
    q = sim.read_arm()
    assert np.all(q <= lim[:, 1] + np.radians(0.5))
    assert np.allclose(q, lim[:, 1], atol=np.radians(1.0))  # it did go to the limits
    with pytest.raises(RobotError):
        sim.command_arm([0.0, 0.0, np.nan, 0.0])
    with pytest.raises(RobotError):
        sim.command_arm([0.0, 0.0, 0.0])


# ------------------------------------------------------------------ tracking
def test_minimum_jerk_reach_tracked_at_120hz(sim: MujocoRobot) -> None:
    kin = sim.kinematics
    q0 = sim.read_arm()
    q1 = kin.inverse_kinematics(BALL)
    reach = minimum_jerk(q0, q1, 1.5, sim.control_rate_hz)
    traj = np.vstack([reach, np.repeat(q1[None], 30, axis=0)])
    measured = sim.play(traj)
    assert sim.time_s == pytest.approx(len(traj) / 120.0)
    assert sim.data.time == pytest.approx(sim.time_s, abs=1e-9)
    err = np.abs(measured - traj)
    # the servos track the planned path closely, but not perfectly
    assert np.max(err) < np.radians(0.3)
    assert np.max(err) > np.radians(0.01)  # it is a physical servo, not a teleport
    assert np.linalg.norm(sim.hand_position() - BALL) < 2e-3
    rec = sim.recording()
    assert len(rec) == len(traj) + 1
    assert np.allclose(rec.q_command_rad[1:], traj)
    assert np.allclose(rec.q_measured_rad[1:], measured)
    assert np.allclose(rec.tracking_error_rad()[1:], measured - traj)


def test_tracking_bound_rejects_a_worse_servo_mode() -> None:
    # the same reach without interpolating the reference (a step per tick) is worse
    sim = MujocoRobot(interpolate=False)
    q0 = sim.read_arm()
    q1 = sim.kinematics.inverse_kinematics(BALL)
    traj = minimum_jerk(q0, q1, 1.5, sim.control_rate_hz)
    err = np.abs(sim.play(traj) - traj)
    assert np.max(err) > np.radians(0.3)


def test_head_servo_reaches_command(sim: MujocoRobot) -> None:
    sim.set_head_joints([0.0, 0.0])
    sim.command_head([0.3, -0.3])
    sim.step(0.3)
    assert np.allclose(sim.read_head(), [0.3, -0.3], atol=np.radians(0.5))
    sim.command_head([5.0, -5.0])  # clipped into the ranges
    sim.step(0.6)
    lim = sim.kinematics.head_limits
    assert np.allclose(sim.read_head(), [lim[0, 1], lim[1, 0]], atol=np.radians(1.0))


# ------------------------------------------------------------------ cameras
@pytest.mark.parametrize(
    ("ball", "look"),
    [
        (BALL, BALL),
        (np.array([0.20, -0.06, 0.03]), BALL),
        (np.array([0.12, -0.20, 0.05]), np.array([0.13, -0.17, 0.03])),
    ],
)
def test_both_cameras_see_ball_at_projected_centre(
    sim: MujocoRobot, ball: np.ndarray, look: np.ndarray
) -> None:
    sim.set_ball(ball)
    sim.look_at(look, teleport=True)
    left, right = sim.grab_images()
    cam = sim.kinematics.camera
    for image, eye in ((left, "left"), (right, "right")):
        assert image.shape == (cam.height_px, cam.width_px, 3)
        assert image.dtype == np.uint8
        centre, count = red_centroid(image)
        assert count > 100, f"{eye} eye does not see the ball"
        expected = project(sim.kinematics, sim.read_head(), eye, ball)
        assert np.linalg.norm(centre - expected) < 1.0, (eye, centre, expected)
        pose = sim.kinematics.camera_pose(sim.read_head(), eye)
        ellipse = sphere_image_centre(pose, cam.camera_matrix(), ball, sim.scene.ball_radius_m)
        assert np.linalg.norm(centre - ellipse) < 0.25


def test_ball_centroid_is_the_sphere_image_centre(sim: MujocoRobot) -> None:
    # the exact image of a sphere (an ellipse) is what is rendered, anywhere in the image
    rng = np.random.default_rng(3)
    sim.look_at(BALL, teleport=True)
    A = sim.kinematics.camera.camera_matrix()
    checked, off_centre = 0, []
    for ball in BALL + rng.uniform([-0.06, -0.06, 0.0], [0.06, 0.06, 0.08], size=(8, 3)):
        sim.set_ball(ball)
        for image, eye in zip(sim.grab_images(), ("left", "right"), strict=True):
            pose = sim.kinematics.camera_pose(sim.read_head(), eye)
            ellipse = sphere_image_centre(pose, A, ball, sim.scene.ball_radius_m)
            if not (25 < ellipse[0] < 295 and 25 < ellipse[1] < 215):
                continue  # clipped by the image border
            centre, _ = red_centroid(image)
            assert np.linalg.norm(centre - ellipse) < 0.25
            off_centre.append(
                np.linalg.norm(ellipse - project(sim.kinematics, sim.read_head(), eye, ball))
            )
            checked += 1
    assert checked >= 8
    assert max(off_centre) > 0.3  # the perspective offset is real, and modelled


def test_no_red_without_ball(sim: MujocoRobot) -> None:
    sim.set_ball([0.15, -0.12, -5.0])  # below the floor
    sim.look_at(BALL, teleport=True)
    for image in sim.grab_images():
        assert red_centroid(image)[1] == 0


def test_camera_frame_convention(sim: MujocoRobot) -> None:
    sim.set_head_joints([0.0, 0.0])
    T = sim.kinematics.camera_pose([0.0, 0.0], "left")
    A = sim.kinematics.camera.camera_matrix()
    ahead = T[:3, 3] + 0.35 * T[:3, 2]
    for offset, axis, sign in ((0.05, 0, 1), (-0.05, 0, -1), (0.04, 1, 1)):
        sim.set_ball(ahead + offset * T[:3, axis])
        centre, count = red_centroid(sim.grab_images()[0])
        assert count > 50
        # camera x right -> larger u; camera y down -> larger v
        assert sign * (centre[axis] - A[axis, 2]) > 20


def test_look_at_centres_point_between_eyes(sim: MujocoRobot) -> None:
    kin = sim.kinematics
    target = np.array([0.25, -0.05, 0.12])
    head = look_at_angles(kin, target)
    u_left = project(kin, head, "left", target)
    u_right = project(kin, head, "right", target)
    cx = kin.camera.camera_matrix()[:2, 2]
    assert np.allclose((u_left + u_right) / 2, cx, atol=1e-6)
    with pytest.raises(RobotError):
        look_at_angles(kin, [-1.0, 0.0, 0.2])


def test_chessboard_renders_and_is_found(sim: MujocoRobot) -> None:
    sim.set_head_joints([0.0, 0.0])
    cam = sim.camera_pose("left")
    T = np.eye(4)
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    tilt = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    T[:3, :3] = cam[:3, :3] @ np.diag([1.0, -1.0, -1.0]) @ tilt  # facing the camera, 20 deg tilt
    T[:3, 3] = cam[:3, 3] + 0.33 * cam[:3, 2] + 0.03 * cam[:3, 0]  # between the eyes
    sim.pose_chessboard(T)
    assert sim.chessboard_visible
    corners_3d = sim.chessboard_corners()
    assert corners_3d.shape == (54, 3)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    for image, eye in zip(sim.grab_images(), ("left", "right"), strict=True):
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        found, corners = cv2.findChessboardCorners(gray, (9, 6))
        assert found, f"{eye}: no 9x6 chessboard found"
        corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria).reshape(-1, 2)
        expected = np.array([project(sim.kinematics, sim.read_head(), eye, p) for p in corners_3d])
        nearest = np.linalg.norm(corners[:, None, :] - expected[None, :, :], axis=-1).argmin(axis=1)
        assert len(set(nearest.tolist())) == 54
        diff = corners - expected[nearest]
        # every found corner is a true corner: within a pixel and unbiased
        assert np.max(np.linalg.norm(diff, axis=1)) < 1.0
        assert np.all(np.abs(diff.mean(axis=0)) < 0.3)
    sim.hide_chessboard()
    assert not sim.chessboard_visible
    gray = cv2.cvtColor(sim.grab_images()[0], cv2.COLOR_RGB2GRAY)
    assert not cv2.findChessboardCorners(gray, (9, 6))[0]


# ------------------------------------------------------------------ hand and ball
def test_hand_closes_and_carries_ball(sim: MujocoRobot) -> None:
    kin = sim.kinematics
    q = kin.inverse_kinematics(BALL)
    sim.set_arm_joints(q)
    sim.set_ball(BALL)
    sim.step(0.1)
    assert not sim.ball_held  # an open hand holds nothing
    sim.set_hand(True)
    sim.step(0.25)
    assert sim.hand_closure() > 0.8
    assert sim.ball_held
    offset = sim.ball_position() - sim.hand_position()
    q2 = kin.inverse_kinematics([0.2, -0.2, 0.08])
    sim.play(minimum_jerk(q, q2, 1.0, 120.0))
    assert np.linalg.norm(sim.ball_position() - BALL) > 0.08  # it moved with the hand
    assert np.linalg.norm(sim.ball_position() - sim.hand_position()) == pytest.approx(
        np.linalg.norm(offset), abs=1e-9
    )
    sim.set_hand(False)
    dropped = sim.ball_position()
    sim.play(minimum_jerk(q2, q, 0.5, 120.0))
    assert not sim.ball_held
    assert np.allclose(sim.ball_position(), dropped)


def test_place_ball_in_hand(sim: MujocoRobot) -> None:
    kin = sim.kinematics
    q = kin.inverse_kinematics([0.18, -0.15, 0.05])
    sim.set_arm_joints(q)
    sim.place_ball_in_hand()
    assert sim.ball_held and sim.hand_closed
    assert np.allclose(sim.ball_position(), kin.forward_kinematics(q), atol=1e-12)
    sim.step(0.2)  # stays held while the servos hold the posture
    assert np.allclose(sim.ball_position(), sim.hand_position(), atol=1e-12)
    assert sim.hand_closure() > 0.8


def test_closing_far_from_ball_does_not_grasp(sim: MujocoRobot) -> None:
    sim.set_ball(BALL + np.array([0.0, 0.0, 0.06]))
    sim.set_arm_joints(sim.kinematics.inverse_kinematics(BALL))
    sim.set_hand(True)
    sim.step(0.3)
    assert not sim.ball_held


def test_scripted_ball_path(sim: MujocoRobot) -> None:
    start, velocity = BALL.copy(), np.array([0.0, 0.1, 0.0])
    sim.set_ball_path(lambda t: start + velocity * t)
    sim.step(0.5)
    assert np.allclose(sim.ball_position(), start + velocity * 0.5, atol=velocity[1] / 1200 + 1e-12)
    rec = sim.recording()
    assert np.allclose(np.diff(rec.ball_m[:, 1]), velocity[1] / 120.0, atol=1e-9)
    sim.set_ball(BALL)
    sim.step(0.1)
    assert np.allclose(sim.ball_position(), BALL)
    with pytest.raises(SimulationError):
        sim.set_ball_path(lambda t: [0.0, 1.0])
    sim.step(0.1)  # a rejected path leaves the ball as it was
    assert np.allclose(sim.ball_position(), BALL)


# ------------------------------------------------------------------ recording, scene, validation
def test_recording_roundtrip_and_gif(tmp_path) -> None:
    sim = MujocoRobot(
        record_frames_every=6, record_view_every=6, scene=SceneConfig(view_size_px=(160, 120))
    )
    q0 = sim.read_arm()
    sim.play(minimum_jerk(q0, q0 + np.array([0.1, -0.1, 0.1, -0.1]), 0.2, 120.0))
    rec = sim.recording()
    assert len(rec) == 25
    assert rec.frames_left is not None and rec.frames_left.shape == (5, 240, 320, 3)
    assert rec.view_frames is not None and rec.view_frames.shape == (5, 120, 160, 3)
    path = rec.save(tmp_path / "run.npz")
    back = SimRecording.load(path)
    assert np.array_equal(back.q_measured_rad, rec.q_measured_rad)
    assert np.array_equal(back.view_frames, rec.view_frames)
    gif = rec.write_gif(tmp_path / "run.gif")
    assert gif.stat().st_size > 1000
    import imageio.v3 as iio

    assert iio.imread(gif, index=None).shape[0] == 5
    with pytest.raises(SimulationError):
        rec.save(tmp_path / "run.pickle")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(SimulationError):
        SimRecording.load(tmp_path / "bad.npz")
    sim.close()


def test_marked_points_and_scene_validation() -> None:
    pts = np.array([[0.10, -0.15, 0.0], [0.15, -0.10, 0.0], [0.20, -0.05, 0.0]])
    xml = build_mjcf(scene=SceneConfig(marked_points_m=pts))
    assert xml.count('name="mark') == 3
    _, size = SceneConfig(marked_points_m=pts).plate_box()
    assert np.all(size >= np.ptp(pts[:, :2], axis=0))
    with pytest.raises(SimulationError, match="marked_points_m"):
        SceneConfig(marked_points_m=np.zeros((3, 2)))
    with pytest.raises(SimulationError, match="ball_radius_m"):
        SceneConfig(ball_radius_m=0.5)
    with pytest.raises(SimulationError, match="whole number"):
        MujocoRobot(physics_dt_s=1 / 1000.0 * 0.7)
    with pytest.raises(SimulationError, match="inner_corners"):
        ChessboardSpec(inner_corners=(1, 6))
    assert ChessboardSpec().corners_in_board().shape == (54, 3)


# ---------------------------------------------------------------------- the paper's scene


@pytest.fixture(scope="module")
def paper_sim():
    sim = MujocoRobot(scene=SceneConfig.paper(view_size_px=(160, 120)), record_view_every=1)
    yield sim
    sim.close()


def test_upright_plate_stands_in_front_at_the_teachers_distances(paper_sim: MujocoRobot) -> None:
    from gpdmp.teach.hoap3 import TeachingConfig, target_layout

    sim, scene = paper_sim, paper_sim.scene
    sim.reset()
    r = scene.ball_radius_m
    layout = target_layout()
    for d in TeachingConfig().plate_distances_m:
        sim.set_plate(d)
        assert sim.plate_distance_m == d
        assert sim.plate_face_x_m() == pytest.approx(d + r)
        box = sim.model.geom("plate").id
        centre = sim.data.geom_xpos[box]
        half = sim.model.geom_size[box]
        # upright: thin along x, its face (the side towards the robot) at d + r
        assert half[0] < 0.01 < half[1] and half[2] > 0.1
        assert centre[0] - half[0] == pytest.approx(d + r)
        # every taught target of this placement lies on the face, inside the plate
        on = layout.positions_m[np.asarray(layout.plate_distance_m) == d]
        assert len(on) > 20 and np.allclose(on[:, 0], d)
        assert np.all(np.abs(on[:, 1] - centre[1]) < half[1] - 0.02)
        assert np.all(np.abs(on[:, 2] - centre[2]) < half[2] - 0.02)
        # the marks lie on the face (not in the air), one on each target
        marks = np.array([sim.data.geom_xpos[sim.model.geom(f"mark{k}").id] for k in range(49)])
        assert np.all(np.abs(marks[:, 0] - (d + r)) < 1e-3)
        dist = np.linalg.norm(on[:, None, 1:] - marks[None, :, 1:], axis=-1).min(axis=1)
        assert dist.max() < 1e-9
    sim.set_plate(None)
    assert sim.plate_distance_m is None and sim.plate_face_x_m() is None
    assert sim.data.geom_xpos[sim.model.geom("plate").id][2] < -1.0  # parked below the floor


def test_ball_rests_on_the_plate_face_not_in_it(paper_sim: MujocoRobot) -> None:
    sim, scene = paper_sim, paper_sim.scene
    sim.reset()
    ball = sim.ball_position()
    face = sim.plate_face_x_m()
    assert ball[0] + scene.ball_radius_m == pytest.approx(face)
    assert scene.depth_behind_plate_m(ball, scene.plate_distance_m)[0] == 0.0
    # on a target (a mark): touching the face, the mark right behind its centre
    sim.set_plate(0.15)
    sim.set_ball([0.15, -0.146, 0.05])
    assert sim.ball_position()[0] + scene.ball_radius_m == pytest.approx(sim.plate_face_x_m())


def test_depth_behind_plate() -> None:
    scene = SceneConfig.paper()
    r = scene.ball_radius_m
    pts = np.array(
        [
            [0.10, -0.2, 0.1],  # in front of the plate at 0.12
            [0.12 + r + 0.01, -0.2, 0.1],  # 1 cm behind its face
            [0.20, -0.2, -0.3],  # below the plate: not through it
            [0.20, 0.3, 0.1],  # beside it
        ]
    )
    depth = scene.depth_behind_plate_m(pts, 0.12)
    assert depth == pytest.approx([0.0, 0.01, 0.0, 0.0])
    assert np.all(scene.depth_behind_plate_m(pts, None) == 0.0)
    with pytest.raises(SimulationError, match="NaN"):
        scene.depth_behind_plate_m([np.nan, 0, 0], 0.12)


def test_taught_hand_paths_never_pass_through_the_plate() -> None:
    from gpdmp.teach.hoap3 import teach_paper_set

    demos = [
        d
        for d in teach_paper_set(seed=0).demonstrations
        if d.metadata.get("plate_distance_m") is not None
    ]
    assert len(demos) > 100
    scene, kin = SceneConfig.paper(), HOAP3()
    r = scene.ball_radius_m
    deepest = 0.0
    for d in demos:
        hand = kin.forward_kinematics(np.asarray(d.positions))
        depth = scene.depth_behind_plate_m(hand, d.metadata["plate_distance_m"])
        assert depth.max() <= r, (d.metadata["plate_distance_m"], depth.max())
        deepest = max(deepest, float(depth.max()))
    # the hand comes from the robot's side: nearly every path stays in front of the face
    assert deepest < r / 2


def test_set_plate_errors() -> None:
    with MujocoRobot() as flat, pytest.raises(SimulationError, match="upright"):
        flat.set_plate(0.12)
    with MujocoRobot(scene=SceneConfig.paper(plate_marks=False)) as up:
        for bad in (-0.1, 0.7, float("nan")):
            with pytest.raises(SimulationError, match="plate distance"):
                up.set_plate(bad)
    with pytest.raises(SimulationError, match="marked_points_m"):
        SceneConfig.paper(marked_points_m=[[0.1, -0.1, 0.0]])
    with pytest.raises(SimulationError, match="plate_grid"):
        SceneConfig.paper(plate_grid=(0, 7))
    with pytest.raises(SimulationError, match="plate distance"):
        SceneConfig.paper(plate_distance_m=2.0)


def test_first_recorded_frame_shows_the_scene_as_set(paper_sim: MujocoRobot) -> None:
    sim = paper_sim
    sim.reset()
    before = sim.recording().view_frames[0].copy()
    ball = np.array([0.12, -0.10, 0.05])
    sim.set_plate(0.12)
    sim.set_ball(ball)
    sim.look_at(ball, teleport=True)
    rec = sim.recording()
    assert len(rec) == 1 and len(rec.view_frames) == 1
    assert np.allclose(rec.ball_m[0], ball)
    assert np.allclose(rec.head_measured_rad[0], sim.read_head())
    now = sim.render("view")
    assert np.array_equal(rec.view_frames[0], now)
    assert not np.array_equal(before, now)  # the stale frame would have shown the old scene
    # once time runs the start row stays what it was
    sim.wait_tick()
    sim.set_ball(ball + 0.02)
    rec = sim.recording()
    assert len(rec) == 2 and np.allclose(rec.ball_m[0], ball)


def test_ball_held_on_the_hands_outer_side(sim: MujocoRobot) -> None:
    kin = sim.kinematics
    q = np.array([0.3, -0.4, 0.2, -1.2])
    sim.set_arm_joints(q)
    off = np.array([0.04, 0.0, 0.0])
    sim.place_ball_in_hand(off)
    frame = kin.hand_frame(q)
    assert np.allclose(sim.ball_position(), frame[:3, 3] + frame[:3, :3] @ off, atol=1e-9)
    assert sim.ball_held
    # it stays there while the arm moves
    sim.command_arm(q + 0.05)
    sim.step(0.3)
    frame = kin.hand_frame(sim.read_arm())
    assert np.allclose(sim.ball_position(), frame[:3, 3] + frame[:3, :3] @ off, atol=1e-6)
    with pytest.raises(SimulationError, match="offset"):
        sim.place_ball_in_hand([0.3, 0.0, 0.0])
    with pytest.raises(SimulationError, match="offset"):
        sim.place_ball_in_hand([np.nan, 0.0, 0.0])
