"""Vision with a fixed stereo pair on the simulated Panda: rig, calibration, estimation, endpoints."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gpdmp.errors import VisionError
from gpdmp.perception import (
    CameraIntrinsics,
    FixedPairSettings,
    FixedStereoEstimator,
    FixedStereoRig,
    calibrate_fixed_pair,
    kabsch,
    locate_endpoints,
    measure_fixed_accuracy,
)
from gpdmp.robot.arm import load_arm
from gpdmp.sim import ArmSceneConfig, MujocoArmRobot


@pytest.fixture(scope="module")
def sim():
    robot = MujocoArmRobot(load_arm("panda"), ArmSceneConfig(view_size_px=(64, 48)))
    yield robot
    robot.close()


@pytest.fixture(scope="module")
def calibrated(sim):
    rig = calibrate_fixed_pair(sim)
    sim.reset()
    return rig


def _rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_true_rig_triangulates_the_ball_within_two_mm(sim):
    rig = FixedStereoRig.from_robot(sim)
    assert rig.baseline_m == pytest.approx(0.12)
    est = FixedStereoEstimator(rig)
    centre = sim.scene.workspace.centre_m
    for offset in ([0, 0, 0], [0.05, -0.05, 0.05], [-0.05, 0.06, 0.08]):
        sim.set_ball(centre + np.array(offset))
        p = est.estimate(sim)
        assert p is not None and est.last is not None and est.last.reason == "ok"
        assert np.linalg.norm(p - est.truth(sim)) < 2e-3
    sim.reset()


def test_ball_out_of_view_is_not_seen(sim):
    est = FixedStereoEstimator(FixedStereoRig.from_robot(sim))
    sim.set_ball([-1.5, 0.0, 0.2])  # behind the arm, far outside the view
    assert est.estimate(sim) is None
    sim.reset()


def test_kabsch_recovers_a_rigid_transform():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(8, 3))
    T = np.eye(4)
    T[:3, :3] = _rotation(1)
    T[:3, 3] = [0.3, -0.2, 1.0]
    b = a @ T[:3, :3].T + T[:3, 3]
    found, rms = kabsch(a, b)
    assert np.abs(found - T).max() < 1e-12 and rms < 1e-12
    with pytest.raises(VisionError, match="line"):
        kabsch(np.outer(np.arange(4), [1.0, 0, 0]), np.outer(np.arange(4), [1.0, 0, 0]))
    with pytest.raises(VisionError, match="point sets"):
        kabsch(a[:2], b[:2])


def test_rig_round_trips_through_json_and_npz(sim, tmp_path):
    rig = FixedStereoRig.from_robot(sim)
    for name in ("rig.json", "rig.npz"):
        back = FixedStereoRig.load(rig.save(tmp_path / name))
        assert np.array_equal(back.left_pose, rig.left_pose)
        assert np.array_equal(back.right_pose, rig.right_pose)
        assert back.left == rig.left and back.name == rig.name
    data = json.loads((tmp_path / "rig.json").read_text())
    assert data["format"] == "gpdmp-fixed-stereo-rig"
    with np.load(tmp_path / "rig.npz", allow_pickle=False) as npz:
        assert list(npz.keys()) == ["rig_json"]


def test_bad_rigs_and_files_are_vision_errors(sim, tmp_path):
    intr = CameraIntrinsics(250.0, 250.0, 159.5, 119.5, 320, 240)
    bad = np.eye(4)
    bad[:3, :3] *= 2.0
    with pytest.raises(VisionError, match="rotation"):
        FixedStereoRig(intr, intr, bad, np.eye(4))
    with pytest.raises(VisionError, match="coincide"):
        FixedStereoRig(intr, intr, np.eye(4), np.eye(4))
    rig = FixedStereoRig.from_robot(sim)
    with pytest.raises(VisionError, match="no head"):
        rig.camera_poses(np.zeros(2))
    with pytest.raises(VisionError, match=r"\.json or \.npz"):
        rig.save(tmp_path / "rig.txt")
    with pytest.raises(VisionError, match="no such"):
        FixedStereoRig.load(tmp_path / "missing.json")
    (tmp_path / "other.json").write_text('{"format": "something else"}')
    with pytest.raises(VisionError, match="not a gpdmp fixed stereo rig"):
        FixedStereoRig.load(tmp_path / "other.json")
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(VisionError, match="not a fixed stereo rig file"):
        FixedStereoRig.load(tmp_path / "broken.json")
    with pytest.raises(VisionError, match="FixedStereoRig"):
        FixedStereoEstimator("rig")  # type: ignore[arg-type]
    with pytest.raises(VisionError, match="final posture must have 7"):
        locate_endpoints(sim, [np.zeros((5, 4))], rig)
    with pytest.raises(VisionError, match="from_robot"):
        FixedStereoRig.from_robot(object())


def test_calibration_without_visible_boards_is_a_vision_error(sim):
    far = np.eye(4)
    far[:3, 3] = [-3.0, 0.0, 0.5]  # behind the arm, out of view
    with pytest.raises(VisionError, match="not found"):
        calibrate_fixed_pair(sim, board_poses=[far] * 4)
    with pytest.raises(VisionError, match="marker_offset_m"):
        calibrate_fixed_pair(sim, board_poses=[far] * 4, marker_offset_m=(0.0, 0.0))
    with pytest.raises(VisionError, match="marker_offset_m"):  # the same through the settings
        calibrate_fixed_pair(
            sim, settings=FixedPairSettings(board_poses=[far] * 4, marker_offset_m=(0.0, 0.0))
        )
    with pytest.raises(TypeError, match="n_view"):
        calibrate_fixed_pair(sim, n_view=3)
    sim.reset()


def test_camera_seen_endpoints_with_the_true_rig(sim):
    ws = sim.scene.workspace
    rig = FixedStereoRig.from_robot(sim)
    points = ws.task_points_m[rig.sees(ws.task_points_m, margin_px=30.0)]
    arm = sim.kinematics
    postures = np.array([arm.inverse_kinematics(p, arm.initial_posture_rad) for p in points[:3]])
    demos = [np.array([sim.kinematics.initial_posture_rad, q]) for q in postures]
    ends = locate_endpoints(sim, demos, rig, move_time_s=0.5)
    assert len(ends) == 3
    hands = sim.kinematics.forward_kinematics(postures)
    found = [(e, h) for e, h in zip(ends, hands, strict=True) if e is not None]
    assert len(found) >= 2  # the hand may hide the ball in one posture
    for e, h in found:  # the jaws hide part of the held ball: a few mm of bias
        assert np.linalg.norm(e - h) < 8e-3
    assert not sim.ball_held  # the hand opened again
    sim.reset()


@pytest.mark.slow
def test_calibration_recovers_focal_length_and_pose(sim, calibrated):
    truth = FixedStereoRig.from_robot(sim)
    for eye in ("left", "right"):
        got, want = getattr(calibrated, eye), truth.left
        assert got.fx == pytest.approx(want.fx, rel=0.01)
        assert got.fy == pytest.approx(want.fy, rel=0.01)
    assert calibrated.stereo_rms_px < 0.5
    assert calibrated.n_views >= 12 and calibrated.n_points >= 6
    assert calibrated.hand_eye_rms_m < 4e-3
    assert calibrated.baseline_m == pytest.approx(0.12, abs=2e-3)
    assert np.linalg.norm(calibrated.left_pose[:3, 3] - truth.left_pose[:3, 3]) < 0.01


@pytest.mark.slow
def test_calibrated_rig_triangulates_a_grid_within_a_few_mm(sim, calibrated):
    ws = sim.scene.workspace
    lo, hi = ws.box_lo_m, ws.box_hi_m
    axes = [np.linspace(a, b, 3) for a, b in zip(lo, hi, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    report = measure_fixed_accuracy(sim, calibrated, grid)
    assert report.n_seen >= 0.6 * len(grid)
    assert np.median(report.distances_m) < 3e-3
    sim.reset()
