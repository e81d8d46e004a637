"""gpdmp.perception on images rendered by the MuJoCo simulator (gpdmp.sim).

One simulator is shared by the module (plus one with anti-aliasing for the
chessboard calibration, as real cameras blur their edges too).
"""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from click.testing import CliRunner

from gpdmp.apps.cli import main
from gpdmp.perception import (
    Chessboard,
    StereoCalibration,
    StereoRig,
    VisionErrorModel,
    calibrate_on_robot,
    calibrate_stereo,
    camera_endpoints,
    chessboard_poses,
    detect_ball,
    locate_points,
    measure_bias,
    observe,
    track_and_locate,
    triangulate_rig,
    workspace_grid,
)
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.sim import MujocoRobot, SceneConfig, look_at_angles

FAR_AWAY = np.array([2.0, 2.0, -2.0])


@pytest.fixture(scope="module")
def sim() -> MujocoRobot:
    robot = MujocoRobot()
    yield robot
    robot.close()


@pytest.fixture(scope="module")
def truth(sim: MujocoRobot) -> StereoRig:
    return StereoRig.perfect(sim.kinematics)


@pytest.fixture(scope="module")
def aa_sim() -> MujocoRobot:
    """A simulator with anti-aliased rendering (chessboard corners twice as precise)."""
    robot = MujocoRobot(scene=SceneConfig(antialias_samples=4))
    robot.set_ball(FAR_AWAY)
    robot.set_head_joints([0.0, -0.3])
    yield robot
    robot.close()


@pytest.fixture(scope="module")
def chessboard_pairs(aa_sim: MujocoRobot) -> tuple[list[np.ndarray], list[np.ndarray], Chessboard]:
    """14 rendered chessboard pairs (the paper: boards at ~45 degree tilts)."""
    spec = aa_sim.scene.chessboard
    board = Chessboard(*spec.inner_corners, spec.square_m)
    head = aa_sim.read_head()
    poses = chessboard_poses(StereoRig.perfect(aa_sim.kinematics), head, board, 14)
    # the planner's board frame is the simulator's: the corners land where planned
    aa_sim.pose_chessboard(poses[0])
    np.testing.assert_allclose(
        aa_sim.chessboard_corners()[[0, -1]],
        (poses[0][:3, :3] @ (board.object_points()[[0, -1]] - board.object_points().mean(0)).T).T
        + poses[0][:3, 3],
        atol=1e-6,  # the object points are float32
    )
    lefts, rights = [], []
    for pose in poses:
        aa_sim.pose_chessboard(pose)
        left, right = aa_sim.grab_images()
        lefts.append(left)
        rights.append(right)
    aa_sim.hide_chessboard()
    return lefts, rights, board


@pytest.fixture(scope="module")
def sim_calibration(chessboard_pairs) -> StereoCalibration:
    lefts, rights, board = chessboard_pairs
    # the eyes are 320 x 240: a cornerSubPix window below half a square
    return calibrate_stereo(lefts, rights, board, subpix_window=(4, 4))


@pytest.fixture(scope="module")
def sim_points(truth: StereoRig) -> np.ndarray:
    """Workspace points the head can look at (10 cm spacing, inside the head's range)."""
    grid = workspace_grid(spacing_m=0.05)
    seen = measure_bias(grid, truth).seen
    return grid[seen][::4]


@pytest.fixture(scope="module")
def sim_sightings(sim: MujocoRobot, sim_points: np.ndarray) -> list[tuple[np.ndarray, tuple]]:
    """For each point: the head angles and the rendered image pair with the ball there."""
    out = []
    for p in sim_points:
        sim.set_ball(p)
        head = sim.look_at(p, teleport=True)
        out.append((sim.read_head(), sim.grab_images()))
    assert np.allclose(out[-1][0], head, atol=1e-9)
    return out


def _locate_all(sightings, rig: StereoRig) -> np.ndarray:
    est = []
    for head, (left, right) in sightings:
        s = observe(left, right, head, rig)
        assert s.position_m is not None, s.reason
        est.append(s.position_m)
    return np.array(est)


# --------------------------------------------------------------------------- calibration


@pytest.mark.slow
def test_rendered_chessboard_calibration_within_1pct_of_the_true_intrinsics(
    sim_calibration: StereoCalibration,
) -> None:
    true = StereoRig.perfect(HOAP3())
    cal = sim_calibration
    assert cal.n_pairs == 14
    for c, k in ((cal.left, true.left), (cal.right, true.right)):
        e = c.intrinsics
        assert e.fx == pytest.approx(k.fx, rel=0.01)
        assert e.fy == pytest.approx(k.fy, rel=0.01)
        assert e.cx == pytest.approx(k.cx, rel=0.01)
        assert e.cy == pytest.approx(k.cy, rel=0.01)
        assert c.rms_px < 0.3
    assert cal.baseline_m == pytest.approx(true.baseline_m, rel=0.01)
    assert cal.rotation_deg < 1.0
    assert cal.rms_px < 0.3


@pytest.mark.slow
def test_cli_calibrate_on_rendered_images(chessboard_pairs, tmp_path: Path) -> None:
    lefts, rights, board = chessboard_pairs
    for i, (left, right) in enumerate(zip(lefts, rights, strict=True)):
        iio.imwrite(tmp_path / f"left{i:02d}.png", left)
        iio.imwrite(tmp_path / f"right{i:02d}.png", right)
    out = tmp_path / "sim.json"
    args = [
        "calibrate",
        "--left",
        str(tmp_path / "left*.png"),
        "--right",
        str(tmp_path / "right*.png"),
    ]
    args += ["--board", f"{board.columns}x{board.rows}", "--square", str(board.square_m)]
    result = CliRunner().invoke(main, [*args, "--out", str(out), "--subpix-window", "4"])
    assert result.exit_code == 0, result.output
    cal = StereoCalibration.load(out)
    assert cal.subpix_window == (4, 4)
    assert cal.left.intrinsics.fx == pytest.approx(StereoRig.perfect().left.fx, rel=0.01)
    assert cal.baseline_m == pytest.approx(0.06, rel=0.01)


@pytest.mark.slow
def test_calibrate_on_robot(aa_sim: MujocoRobot) -> None:
    spec = aa_sim.scene.chessboard
    board = Chessboard(*spec.inner_corners, spec.square_m)
    cal = calibrate_on_robot(aa_sim, aa_sim.pose_chessboard, board, n=8, subpix_window=(4, 4))
    aa_sim.hide_chessboard()
    assert cal.n_pairs == 8 and cal.sources[0] == "view 0"
    assert cal.left.intrinsics.fx == pytest.approx(StereoRig.perfect().left.fx, rel=0.01)
    assert cal.baseline_m == pytest.approx(0.06, rel=0.01)


# --------------------------------------------------------------------------- triangulation


def test_sim_triangulation_with_a_perfect_model_is_within_a_few_mm(
    sim_sightings, sim_points: np.ndarray, truth: StereoRig
) -> None:
    est = _locate_all(sim_sightings, truth)
    err = np.linalg.norm(est - sim_points, axis=1)
    assert len(err) >= 6
    assert err.max() < 0.003, err


@pytest.mark.slow
def test_sim_triangulation_with_the_calibrated_cameras(
    sim_sightings, sim_points: np.ndarray, sim_calibration: StereoCalibration, sim: MujocoRobot
) -> None:
    rig = VisionErrorModel("true", (0.0, 0.0), calibration=sim_calibration).rig(sim.kinematics)
    err = np.linalg.norm(_locate_all(sim_sightings, rig) - sim_points, axis=1)
    assert err.max() < 0.005, err


def test_sim_bias_of_the_default_imperfect_model(
    sim_sightings, sim_points: np.ndarray, truth: StereoRig, sim: MujocoRobot
) -> None:
    rig = VisionErrorModel().rig(sim.kinematics)
    est = _locate_all(sim_sightings, rig)
    err = np.linalg.norm(est - sim_points, axis=1)
    assert 0.020 < err.mean() < 0.120, err  # the paper: 63 mm on average
    # the rendered images give what the geometry predicts for the same head angles
    heads = np.array([h for h, _ in sim_sightings])
    uv_l, uv_r = truth.project(sim_points, heads)
    predicted = triangulate_rig(uv_l, uv_r, rig, heads)
    np.testing.assert_allclose(est, predicted, atol=0.003)


# --------------------------------------------------------------------------- servo


def test_sim_servo_centres_the_ball(sim: MujocoRobot, truth: StereoRig) -> None:
    p = np.array([0.20, -0.10, 0.05])
    sim.set_ball(p)
    start = look_at_angles(sim.kinematics, p) + np.array([0.25, 0.15])
    sim.set_head_joints(start)
    _, right = sim.grab_images()
    first = detect_ball(right)
    assert first is not None and np.hypot(first.u_px - 159.5, first.v_px - 119.5) > 40
    res = track_and_locate(sim, truth, tolerance_px=1.0, max_updates=60)
    assert res.position_m is not None and res.error_px is not None
    assert res.error_px <= 1.0
    assert np.linalg.norm(res.position_m - p) < 0.003
    assert res.n_updates < 40


def test_sim_ball_beyond_the_heads_range_is_taken_where_it_is(
    sim: MujocoRobot, truth: StereoRig
) -> None:
    """A ball below the lowest tilt: the head rests on its limit (sagging a little under
    gravity, the command trembling with the detection's noise) and the ball is taken
    where it is, not centred, in a few updates (not after all of them)."""
    p = np.array([0.10, -0.15, 0.0])
    sim.set_ball(p)
    sim.look_at(p, teleport=True)
    lowest = sim.kinematics.head_limits[1, 0]
    assert sim.read_head()[1] == pytest.approx(lowest)
    res = track_and_locate(sim, truth, max_updates=40)
    assert res.position_m is not None and not res.centred
    assert res.n_updates <= 12, res.n_updates
    assert res.error_px is not None and res.error_px > 10
    assert abs(res.head_q[1] - lowest) < 0.01
    assert np.linalg.norm(res.position_m - p) < 0.003
    sim.set_ball(FAR_AWAY)


@pytest.mark.slow
def test_sim_search_finds_the_ball_out_of_view(sim: MujocoRobot, truth: StereoRig) -> None:
    p = np.array([0.15, -0.20, 0.02])
    sim.set_ball(p)
    sim.set_head_joints([0.9, 0.2])  # looking up and left
    left, right = sim.grab_images()
    assert detect_ball(left) is None and detect_ball(right) is None
    res = track_and_locate(sim, truth, max_updates=400)
    assert res.position_m is not None
    assert np.linalg.norm(res.position_m - p) < 0.003


# --------------------------------------------------------------------------- Fig. 7


def _ball_in_hand(robot: MujocoRobot, q: np.ndarray) -> None:
    robot.set_ball(robot.hand_position())


@pytest.mark.slow
def test_sim_camera_endpoints_carry_the_same_bias_as_a_target(
    sim: MujocoRobot, truth: StereoRig
) -> None:
    """Fig. 7: the ball in the hand is seen where the cameras will also see a target there."""
    postures = np.array([[0.5, -0.3, 0.1, -1.2], [0.3, -0.5, 0.0, -1.0]])
    ends = sim.kinematics.forward_kinematics(postures)
    seen_true = camera_endpoints(sim, postures, truth, _ball_in_hand, move_time_s=0.5)
    assert all(s is not None for s in seen_true)
    np.testing.assert_allclose(np.array(seen_true), ends, atol=0.003)  # partly hidden by the hand
    rig = VisionErrorModel().rig(sim.kinematics)
    seen = np.array(camera_endpoints(sim, postures, rig, _ball_in_hand, move_time_s=0.5))
    shift = np.linalg.norm(seen - ends, axis=1)
    assert np.all(shift > 0.02), shift
    # a free ball at the same places, with the arm out of the way, is seen with the same bias
    sim.set_arm_joints(sim.kinematics.initial_posture_rad)
    target = []
    for p in ends:
        sim.set_ball(p)
        res = track_and_locate(sim, rig)
        assert res.position_m is not None
        target.append(res.position_m)
    np.testing.assert_allclose(np.array(target), seen, atol=0.003)
    sim.set_ball(FAR_AWAY)


@pytest.mark.slow
def test_sim_bias_measured_with_servoing_matches_the_geometry(sim: MujocoRobot) -> None:
    """locate_points (servo + triangulate on rendered images) agrees with measure_bias."""
    rig = VisionErrorModel().rig(sim.kinematics)
    points = np.array([[0.15, -0.05, 0.03], [0.22, -0.18, 0.06], [0.12, -0.20, 0.02]])
    measured = locate_points(sim, points, rig, lambda robot, p: robot.set_ball(p))
    predicted = measure_bias(points, rig)
    assert measured.n_seen == 3 and predicted.n_seen == 3
    np.testing.assert_allclose(measured.estimates_m, predicted.estimates_m, atol=0.003)
    assert 0.020 < measured.mean_error_m < 0.120
    sim.set_ball(FAR_AWAY)


def test_aim_head_shows_a_known_point_in_both_images(truth: StereoRig) -> None:
    from gpdmp.perception.active import aim_head

    believed = VisionErrorModel().rig(truth.kinematics)
    for rig in (truth, believed):
        for p in ([0.15, -0.15, 0.05], [0.12, -0.30, -0.05], [0.18, -0.05, 0.20]):
            head = aim_head(rig, p)
            assert head is not None
            lim = rig.kinematics.head_limits
            assert np.all(head >= lim[:, 0] - 1e-12) and np.all(head <= lim[:, 1] + 1e-12)
            ul, ur = rig.project(np.asarray(p)[None], head)
            assert rig.left.contains(ul, 10.0).all() and rig.right.contains(ur, 10.0).all()
            # nearest the right image's centre: the servo's fixed point, or the range's end
            err = float(np.hypot(ur[0, 0] - rig.right.cx, ur[0, 1] - rig.right.cy))
            at_end = np.any(np.isclose(head, lim[:, 0])) or np.any(np.isclose(head, lim[:, 1]))
            assert err < 1.0 or at_end
    # behind the head: no angles show it
    assert aim_head(truth, [-0.3, 0.0, 0.2]) is None


@pytest.mark.parametrize("max_tilt", [45.0, 30.0])
def test_chessboard_tilt_as_seen_respects_its_limit(truth: StereoRig, max_tilt: float) -> None:
    from gpdmp.perception.active import board_tilt_deg

    board = Chessboard(9, 6, 0.02)
    head = np.array([0.0, -0.3])
    pl, pr = truth.camera_poses(head)
    eyes = 0.5 * (pl[:3, 3] + pr[:3, 3])
    tilts = []
    for seed in range(3):
        poses = chessboard_poses(truth, head, board, 14, max_tilt_deg=max_tilt, seed=seed)
        tilts += [board_tilt_deg(p, eyes) for p in poses]
    assert max(tilts) <= max_tilt
    assert max(tilts) > 0.8 * max_tilt  # still tilted as far as allowed
    assert board_tilt_deg(np.eye(4), np.array([0.0, 0.0, 1.0])) == pytest.approx(0.0)
