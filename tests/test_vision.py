"""Tests of gpdmp.perception on synthetic images (drawn from the projection model) and OpenCV's samples."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from gpdmp.apps.cli import main
from gpdmp.errors import VisionError
from gpdmp.perception import (
    BallColor,
    CameraIntrinsics,
    Chessboard,
    Detection,
    DetectionSettings,
    HeadServo,
    ServoGains,
    StereoCalibration,
    StereoRig,
    TrackSettings,
    VisionErrorModel,
    ball_direction,
    calibrate_camera_from_corners,
    calibrate_stereo,
    calibrate_stereo_files,
    camera_endpoints,
    detect_ball,
    find_chessboard,
    fit_circle,
    locate,
    measure_bias,
    observe,
    project_points,
    read_image,
    search_pattern,
    servo_onto_points,
    servo_step,
    to_camera_frame,
    track_and_locate,
    triangulate,
    workspace_grid,
)
from gpdmp.robot.hoap3 import HOAP3, KinematicRobot

DEG = np.pi / 180
ROBOT = HOAP3()
TRUTH = StereoRig.perfect(ROBOT)
BALL_R = 0.0175
RED = (230, 20, 15)
BACKGROUND = (110, 112, 118)

# Published / measured numbers of tests/data/opencv-stereo/PROVENANCE.md
PUBLISHED_LEFT_F = 535.9157  # CALIB_FIX_ASPECT_RATIO, OpenCV's left_intrinsics.yml
PUBLISHED_LEFT_RMS = 0.392591
MEASURED = {
    "left": {"rms": 0.4087, "fx": 536.07, "fy": 536.02, "cx": 342.37, "cy": 235.54},
    "right": {"rms": 0.4586, "fx": 542.35, "fy": 541.62, "cx": 328.32, "cy": 246.95},
}
MEASURED_STEREO_RMS = 0.4478
MEASURED_BASELINE_SQUARES = 3.345
MEASURED_ROTATION_DEG = 0.31


# --------------------------------------------------------------------------- synthetic images


def render_ball_view(
    intr: CameraIntrinsics,
    pose: np.ndarray,
    centre_m: np.ndarray | None,
    radius_m: float = BALL_R,
    color: tuple[int, int, int] = RED,
    background: tuple[int, int, int] = BACKGROUND,
) -> np.ndarray:
    """Exact silhouette of a sphere: a pixel is red if its (undistorted) ray hits the ball."""
    img = np.empty((intr.height, intr.width, 3), np.uint8)
    img[:] = background
    if centre_m is None:
        return img
    c = to_camera_frame(centre_m, pose)
    if c[2] <= radius_m:
        return img
    # only the pixels near the ball's image (a generous box around it)
    uv = intr.project(c)
    half = 1.6 * max(intr.fx, intr.fy) * radius_m / (c[2] - radius_m) + 4
    u0, u1 = max(int(uv[0] - half), 0), min(int(uv[0] + half) + 1, intr.width)
    v0, v1 = max(int(uv[1] - half), 0), min(int(uv[1] + half) + 1, intr.height)
    if u0 >= u1 or v0 >= v1:
        return img
    vv, uu = np.mgrid[v0:v1, u0:u1]
    xy = intr.normalize(np.stack([uu, vv], -1).astype(float))
    d = np.concatenate([xy, np.ones((*xy.shape[:2], 1))], -1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    along = d @ c
    miss2 = np.sum(c * c) - along**2
    hit = (miss2 <= radius_m**2) & (along > 0)
    shade = 0.75 + 0.25 * (1.0 - np.clip(miss2 / radius_m**2, 0.0, 1.0))
    patch = img[v0:v1, u0:u1]
    for k in range(3):
        patch[..., k] = np.where(hit, np.clip(color[k] * shade, 0, 255), patch[..., k])
    return img


def render_pair(
    truth: StereoRig, head_q: np.ndarray, centre_m: np.ndarray | None, **kwargs: object
) -> tuple[np.ndarray, np.ndarray]:
    pl, pr = truth.camera_poses(head_q)
    return (
        render_ball_view(truth.left, pl, centre_m, **kwargs),  # type: ignore[arg-type]
        render_ball_view(truth.right, pr, centre_m, **kwargs),  # type: ignore[arg-type]
    )


def disc_image(u: float, v: float, r: float, size=(240, 320), color=RED) -> np.ndarray:
    """An exactly rasterized disc: a pixel is ball if its centre is within ``r`` of ``(u, v)``."""
    img = np.empty((*size, 3), np.uint8)
    img[:] = BACKGROUND
    yy, xx = np.mgrid[0 : size[0], 0 : size[1]]
    img[(xx - u) ** 2 + (yy - v) ** 2 <= r * r] = color
    return img


# --------------------------------------------------------------------------- camera model


DISTORTED = CameraIntrinsics(
    300.0, 305.0, 162.0, 118.0, 320, 240, (-0.25, 0.08, 0.001, -0.0015, 0.02)
)


def test_intrinsics_from_spec_match_robot_camera() -> None:
    cam = CameraIntrinsics.from_spec(ROBOT.camera)
    np.testing.assert_allclose(cam.matrix, ROBOT.camera.camera_matrix(), atol=1e-12)
    assert cam.image_size == (320, 240)
    assert not cam.has_distortion


def test_intrinsics_json_round_trip() -> None:
    text = json.dumps(DISTORTED.to_dict())
    back = CameraIntrinsics.from_dict(json.loads(text))
    assert back == DISTORTED


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"fx": -1.0}, "focal"),
        ({"width": 0}, "width"),
        ({"dist": (0.1, 0.2)}, "5 coefficients"),
        ({"cx": float("nan")}, "finite"),
    ],
)
def test_intrinsics_validation(kwargs: dict, message: str) -> None:
    base = {"fx": 300.0, "fy": 300.0, "cx": 160.0, "cy": 120.0, "width": 320, "height": 240}
    base.update(kwargs)
    with pytest.raises(VisionError, match=message):
        CameraIntrinsics(**base)
    with pytest.raises(VisionError, match="lack"):
        CameraIntrinsics.from_dict({"fx": 1.0})


def test_projection_matches_opencv_with_distortion() -> None:
    rng = np.random.default_rng(1)
    pts = np.column_stack(
        [rng.uniform(-0.2, 0.2, 50), rng.uniform(-0.15, 0.15, 50), rng.uniform(0.3, 1, 50)]
    )
    ours = DISTORTED.project(pts)
    ref, _ = cv2.projectPoints(
        pts, np.zeros(3), np.zeros(3), DISTORTED.matrix, DISTORTED.dist_coeffs
    )
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-9)
    # normalize() inverts the lens model
    np.testing.assert_allclose(DISTORTED.normalize(ours), pts[:, :2] / pts[:, 2:], atol=1e-9)
    # points behind the camera do not project
    assert np.all(np.isnan(DISTORTED.project([0.0, 0.0, -1.0])))


def test_eq17_projection_of_the_optical_axis_is_the_principal_point() -> None:
    head = np.array([0.3, -0.4])
    pose = ROBOT.camera_pose(head, "right")
    point = pose[:3, 3] + 0.4 * pose[:3, 2]  # 40 cm along the right camera's optical axis
    np.testing.assert_allclose(project_points(point, pose, TRUTH.right), [159.5, 119.5], atol=1e-9)
    # and the rig places its cameras exactly as the robot model does
    left, right = TRUTH.camera_poses(head)
    np.testing.assert_allclose(left, ROBOT.camera_pose(head, "left"), atol=1e-12)
    np.testing.assert_allclose(right, pose, atol=1e-12)


def test_paper_rig_is_the_papers_fig3_transform() -> None:
    """The paper's base-to-camera (-2, 3, 22.4) cm: tilt axis + sideways offset, no forward offset."""
    rig = StereoRig.paper(ROBOT)
    left, _ = rig.camera_poses([0.0, 0.0])
    np.testing.assert_allclose(left[:3, 3], [-0.02, 0.03, 0.224], atol=1e-12)
    true_left, _ = TRUTH.camera_poses([0.0, 0.0])
    np.testing.assert_allclose(
        true_left[:3, 3] - left[:3, 3], [ROBOT.dimensions.eye_forward_m, 0, 0], atol=1e-12
    )
    assert rig.baseline_m == pytest.approx(0.06)


def test_rig_json_round_trip_and_head_offset() -> None:
    rig = VisionErrorModel(focal_scale=0.99).rig(ROBOT)
    back = StereoRig.from_dict(json.loads(json.dumps(rig.to_dict())))
    head = np.array([0.2, -0.3])
    for a, b in zip(rig.camera_poses(head), back.camera_poses(head), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    assert back.left == rig.left
    # the encoder offset is added to the measured angles
    shifted = rig.with_head_offset((0.0, 0.0)).camera_poses(head + np.array(rig.head_offset_rad))
    np.testing.assert_allclose(shifted[1], rig.camera_poses(head)[1], atol=1e-12)


# --------------------------------------------------------------------------- triangulation


@pytest.mark.parametrize("method", ["linear", "midpoint"])
@pytest.mark.parametrize("intr", [TRUTH.right, DISTORTED], ids=["pinhole", "distorted"])
def test_triangulation_inverts_projection(method: str, intr: CameraIntrinsics) -> None:
    rng = np.random.default_rng(2)
    heads = np.column_stack([rng.uniform(-0.5, 0.5, 40), rng.uniform(-0.7, 0.1, 40)])
    pl, pr = ROBOT.camera_poses(heads)
    # points 20-60 cm in front of the right camera
    local = np.column_stack(
        [rng.uniform(-0.05, 0.05, 40), rng.uniform(-0.05, 0.05, 40), rng.uniform(0.2, 0.6, 40)]
    )
    pts = pr[:, :3, 3] + (pr[:, :3, :3] @ local[..., None])[..., 0]
    uv_l = project_points(pts, pl, intr)
    uv_r = project_points(pts, pr, intr)
    est = triangulate(uv_l, uv_r, intr, intr, pl, pr, method=method)
    np.testing.assert_allclose(est, pts, atol=1e-9)


def test_triangulation_bad_input() -> None:
    with pytest.raises(VisionError, match="shape"):
        triangulate([1.0, 2.0, 3.0], [1.0, 2.0], TRUTH.left, TRUTH.right, np.eye(4), np.eye(4))
    with pytest.raises(VisionError, match="method"):
        triangulate(
            [1.0, 2.0], [1.0, 2.0], TRUTH.left, TRUTH.right, np.eye(4), np.eye(4), method="x"
        )
    with pytest.raises(VisionError, match="rotation"):
        triangulate([1.0, 2.0], [1.0, 2.0], TRUTH.left, TRUTH.right, 2 * np.eye(4), np.eye(4))


# --------------------------------------------------------------------------- detection


@pytest.mark.parametrize(
    "u, v, r", [(160.3, 120.7, 9.0), (40.55, 200.2, 5.0), (250.9, 30.35, 14.0)]
)
def test_detection_subpixel_centre(u: float, v: float, r: float) -> None:
    det = detect_ball(disc_image(u, v, r))
    assert det is not None and not det.partial
    assert np.hypot(det.u_px - u, det.v_px - v) < 0.1
    assert det.radius_px == pytest.approx(r, rel=0.05)
    assert det.roundness > 0.8
    # the outline lies on the circle, to pixel quantization
    assert np.all(np.abs(np.hypot(*(det.edge_px - [u, v]).T) - r) < 0.75)


@pytest.mark.parametrize(
    "u, v, r, tol",
    [
        (-4.0, 100.3, 12.0, 0.6),  # a third of the ball outside the left edge
        (325.2, 50.6, 11.0, 0.6),  # centre outside the right edge
        (160.4, -6.1, 13.0, 0.6),
        (100.7, 238.0, 10.0, 0.6),
        (5.0, 120.0, 10.0, 0.6),
        (2.0, 3.0, 9.0, 1.0),  # in a corner: only a short arc is visible
    ],
)
def test_detection_of_a_ball_cut_by_the_border(u: float, v: float, r: float, tol: float) -> None:
    det = detect_ball(disc_image(u, v, r))
    assert det is not None and det.partial
    assert np.hypot(det.u_px - u, det.v_px - v) < tol, det
    assert det.radius_px == pytest.approx(r, abs=tol)
    assert len(det.edge_px) > 12 and det.edge_px.min() >= 0.0


@pytest.mark.parametrize(
    "cut", ["below", "left", "diagonal"], ids=["palm-below", "finger-left", "diagonal-edge"]
)
def test_detection_of_a_ball_partly_hidden(cut: str) -> None:
    """A ball held in the hand: part of it is hidden behind a straight edge."""
    u, v, r = 150.3, 110.6, 16.0
    img = disc_image(u, v, r)
    yy, xx = np.mgrid[0:240, 0:320]
    hidden = {
        "below": yy > v + 3.0,
        "left": xx < u - 8.0,
        "diagonal": (xx - u) + (yy - v) > 4.0,
    }[cut]
    img[hidden] = (40, 40, 45)  # the dark palm
    det = detect_ball(img)
    assert det is not None and det.partial
    assert np.hypot(det.u_px - u, det.v_px - v) < 0.5, det
    assert det.radius_px == pytest.approx(r, abs=0.5)
    # the outline used for the centre avoids the hiding edge
    assert np.all(np.abs(np.hypot(*(det.edge_px - [u, v]).T) - r) < 1.0)


def test_detection_rejects_red_shapes_that_are_not_balls() -> None:
    for corners in (
        [(100, 80), (140, 80), (140, 120), (100, 120)],
        [(50, 50), (120, 60), (60, 110)],
    ):
        img = np.empty((240, 320, 3), np.uint8)
        img[:] = BACKGROUND
        cv2.fillPoly(img, [np.array(corners, np.int32)], RED)
        assert detect_ball(img) is None, corners
    # a ball hidden but for a thin crescent is not trusted either
    img = disc_image(150.0, 110.0, 16.0)
    img[np.mgrid[0:240, 0:320][0] > 97] = (40, 40, 45)
    assert detect_ball(img) is None


def test_ball_direction_is_exact_under_perspective() -> None:
    """The sphere's image centroid is off the image of its centre; the cone fit is not."""
    rng = np.random.default_rng(3)
    cam = TRUTH.right
    moments_err, cone_err = [], []
    for _ in range(12):
        z = rng.uniform(0.25, 0.45)
        centre = np.array([rng.uniform(-0.45, 0.45) * z, rng.uniform(-0.3, 0.3) * z, z])
        img = render_ball_view(cam, np.eye(4), centre)
        det = detect_ball(img)
        assert det is not None
        true_uv = cam.project(centre)
        xy = ball_direction(det, cam)
        cone_err.append(np.hypot(*(cam.project(np.array([*xy, 1.0])) - true_uv)))
        moments_err.append(np.hypot(*(det.uv - true_uv)))
    assert np.mean(cone_err) < 0.08 and max(cone_err) < 0.15
    assert np.mean(moments_err) > 2 * np.mean(cone_err)


def test_detection_not_seen_cases() -> None:
    assert detect_ball(disc_image(0, 0, 0.0)) is None  # nothing
    assert detect_ball(disc_image(100, 100, 1.2)) is None  # too small
    assert detect_ball(disc_image(-10.0, 120.0, 11.0)) is None  # a sliver at the border
    bar = np.empty((240, 320, 3), np.uint8)
    bar[:] = BACKGROUND
    bar[100:106, 40:200] = RED  # elongated
    assert detect_ball(bar) is None
    ring = disc_image(160, 120, 20)
    cv2.circle(ring, (160, 120), 15, BACKGROUND, -1)
    assert detect_ball(ring) is None  # hollow
    # the simulator's brown table colour is not the ball
    table = np.full((240, 320, 3), (148, 117, 87), np.uint8)
    assert detect_ball(table) is None
    # another colour only with that colour
    green = disc_image(160, 120, 10, color=(20, 200, 30))
    assert detect_ball(green) is None
    assert detect_ball(green, BallColor.named("green")) is not None


def test_detection_hue_wraps_around_red() -> None:
    magenta_red = disc_image(100.0, 80.0, 8.0, color=(230, 10, 40))  # hue about 350 degrees
    det = detect_ball(magenta_red)
    assert det is not None and det.u_px == pytest.approx(100.0, abs=0.2)


def test_detection_bad_images() -> None:
    for bad, msg in [
        (np.zeros((0, 0, 3), np.uint8), "empty"),
        (np.zeros((240, 320), np.uint8), "RGB"),
        (np.zeros((240, 320, 3), np.float32), "uint8"),
        ([[1, 2, 3]], "numpy array"),
    ]:
        with pytest.raises(VisionError, match=msg):
            detect_ball(bad)  # type: ignore[arg-type]
    with pytest.raises(VisionError, match="unknown colour"):
        BallColor.named("purple")
    with pytest.raises(VisionError, match=r"0\.\.255"):
        BallColor(min_saturation=300)


def test_fit_circle_exact() -> None:
    t = np.linspace(0.2, 1.4, 30)
    u, v, r, res = fit_circle(np.column_stack([3 + 7 * np.cos(t), -2 + 7 * np.sin(t)]))
    assert (u, v, r) == pytest.approx((3, -2, 7), abs=1e-9) and res < 1e-9


# --------------------------------------------------------------------------- locate


WORKSPACE = workspace_grid()


def test_locate_with_a_perfect_rig_is_within_a_millimetre() -> None:
    pts = WORKSPACE[::5]
    head, err = servo_onto_points(pts, TRUTH)
    errors = []
    for p, h, e in zip(pts, head, err, strict=True):
        if e > 1.0:
            continue  # outside the head's range
        left, right = render_pair(TRUTH, h, p)
        pos = locate(left, right, h, TRUTH)
        assert pos is not None
        errors.append(np.linalg.norm(pos - p))
    assert len(errors) >= 8
    assert max(errors) < 1.0e-3, errors


def test_locate_not_seen_by_one_camera_or_two_objects() -> None:
    p = np.array([0.18, -0.12, 0.05])
    (h,), _ = servo_onto_points(p[None], TRUTH)
    left, right = render_pair(TRUTH, h, p)
    blank_left, blank_right = render_pair(TRUTH, h, None)
    assert locate(blank_left, right, h, TRUTH) is None
    assert locate(left, blank_right, h, TRUTH) is None
    sighting = observe(blank_left, blank_right, h, TRUTH)
    assert not sighting.seen and "both" in sighting.reason
    # two different balls in the two images: the rays miss, so no (wrong) point
    other_left, _ = render_pair(TRUTH, h, p + np.array([0.0, 0.0, 0.06]))
    sighting = observe(other_left, right, h, TRUTH)
    assert sighting.position_m is None and "miss" in sighting.reason
    # an image of the wrong size is an error, not "not seen"
    with pytest.raises(VisionError, match="320x240"):
        locate(left[:100], right, h, TRUTH)


# --------------------------------------------------------------------------- servo


def test_servo_signs_follow_robot_conventions() -> None:
    head = np.array([0.1, -0.2])
    right_of_centre = servo_step(head, [0.2, 0.0])
    below_centre = servo_step(head, [0.0, 0.3])
    assert right_of_centre[0] < head[0] and right_of_centre[1] == head[1]  # pan right = negative
    assert below_centre[1] < head[1] and below_centre[0] == head[0]  # tilt down = negative
    # and that agrees with the kinematics: a negative pan turns the optical axis right (-y)
    axis = ROBOT.camera_pose([-0.3, 0.0], "right")[:3, 2]
    assert axis[1] < 0
    axis = ROBOT.camera_pose([0.0, -0.3], "right")[:3, 2]
    assert axis[2] < 0
    # eqs. 12-13 with the gains, and clipping into the head range
    np.testing.assert_allclose(
        servo_step(head, [0.1, -0.05], ServoGains(0.5, 0.7)), [0.1 - 0.07, -0.2 + 0.025]
    )
    lim = ROBOT.head_limits
    np.testing.assert_allclose(servo_step([0.0, 0.0], [-5.0, 5.0]), [lim[0, 1], lim[1, 0]])


def test_servo_geometry_converges_over_the_workspace() -> None:
    head, err = servo_onto_points(WORKSPACE, TRUTH)
    inside = np.all(
        (head > ROBOT.head_limits[:, 0] + 1e-6) & (head < ROBOT.head_limits[:, 1] - 1e-6), axis=1
    )
    assert inside.sum() >= 0.7 * len(WORKSPACE)
    assert np.all(err[inside] < 0.01)


def _servo_run(
    point: np.ndarray, start: np.ndarray, n: int = 25
) -> tuple[np.ndarray, float | None, bool]:
    servo = HeadServo(TRUTH.right, ROBOT.head_limits)
    head = start.copy()
    for _ in range(n):
        right = render_ball_view(TRUTH.right, TRUTH.camera_pose(head), point)
        head = servo.update(head, detect_ball(right))  # a robot that reaches its command at once
    right = render_ball_view(TRUTH.right, TRUTH.camera_pose(head), point)
    servo.update(head, detect_ball(right))
    return head, servo.error_px, servo.searching


def test_servo_converges_from_any_start_where_the_ball_is_visible() -> None:
    point = np.array([0.17, -0.08, 0.06])
    lim = ROBOT.head_limits
    starts = np.stack(
        np.meshgrid(np.linspace(lim[0, 0], lim[0, 1], 7), np.linspace(lim[1, 0], lim[1, 1], 5)), -1
    ).reshape(-1, 2)
    tried = 0
    for start in starts:
        _, right = render_pair(TRUTH, start, point)
        if detect_ball(right) is None:
            continue
        tried += 1
        _, error_px, _ = _servo_run(point, start, n=15)
        assert error_px is not None and error_px < 1.0, (start, error_px)
    assert tried >= 5  # the ball is visible from several starts


@pytest.mark.slow
def test_search_finds_a_ball_out_of_view() -> None:
    point = np.array([0.15, -0.20, 0.02])
    start = np.array([0.9, 0.2])  # looking up and left: the ball is not in view
    _, right = render_pair(TRUTH, start, point)
    assert detect_ball(right) is None
    _, error_px, searching = _servo_run(point, start, n=120)
    assert not searching and error_px is not None and error_px < 1.0


def test_search_pattern_covers_the_head_range() -> None:
    wp = search_pattern(ROBOT.head_limits, 5, 3)
    assert wp.shape == (15, 2)
    lim = ROBOT.head_limits
    assert np.all(wp >= lim[:, 0]) and np.all(wp <= lim[:, 1])
    assert wp[0, 1] == wp[:, 1].min()  # starts looking down
    assert np.ptp(wp[:, 0]) > 1.5


# --------------------------------------------------------------------------- bias


def test_bias_perfect_model_is_zero() -> None:
    report = measure_bias(WORKSPACE, VisionErrorModel.perfect().rig(ROBOT))
    assert report.n_seen >= 0.7 * len(WORKSPACE)
    assert report.mean_error_m < 1e-9


def test_bias_of_the_papers_camera_placement() -> None:
    """Leaving out the eyes' 5 cm forward offset shifts every point by exactly 5 cm."""
    report = measure_bias(WORKSPACE, VisionErrorModel(head_offset_rad=(0.0, 0.0)).rig(ROBOT))
    np.testing.assert_allclose(report.distances_m, ROBOT.dimensions.eye_forward_m, atol=1e-9)


def test_default_imperfect_model_gives_a_bias_of_the_papers_order() -> None:
    report = measure_bias(WORKSPACE, VisionErrorModel().rig(ROBOT))
    assert 0.020 < report.mean_error_m < 0.120, report.summary()  # the paper: 63 mm
    # the bias is systematic: mostly a common offset, not noise
    assert report.spread_m < 0.5 * report.mean_error_m
    # head encoder errors alone give a smaller bias that grows with the offset
    small = measure_bias(WORKSPACE, VisionErrorModel("true", (1 * DEG, 1 * DEG)).rig(ROBOT))
    large = measure_bias(WORKSPACE, VisionErrorModel("true", (3 * DEG, 3 * DEG)).rig(ROBOT))
    assert 0.0 < small.mean_error_m < large.mean_error_m < report.mean_error_m


def test_focal_error_changes_depth() -> None:
    report = measure_bias(
        WORKSPACE, VisionErrorModel("true", (0.0, 0.0), focal_scale=0.98).rig(ROBOT)
    )
    # a 2% shorter focal length puts every point about 2% closer to the cameras
    d = np.linalg.norm(
        report.points_m[report.seen] - TRUTH.camera_poses(report.head_q[report.seen])[1][:, :3, 3],
        axis=1,
    )
    np.testing.assert_allclose(report.distances_m / d, 0.02, atol=0.003)


def test_error_model_validation() -> None:
    with pytest.raises(VisionError, match="mounting"):
        VisionErrorModel(mounting="sideways")
    with pytest.raises(VisionError, match="focal_scale"):
        VisionErrorModel(focal_scale=0.0)


# --------------------------------------------------------------------------- on a Robot


class _BallWorld:
    """A KinematicRobot with synthetic cameras and a ball that can be put in the hand."""

    def __init__(self) -> None:
        self.ball: np.ndarray | None = None
        self.robot = KinematicRobot(ROBOT, render=self.render)

    def render(self, robot: KinematicRobot) -> tuple[np.ndarray, np.ndarray]:
        return render_pair(TRUTH, robot.read_head(), self.ball)

    def put_ball_in_hand(self, robot: KinematicRobot, q: np.ndarray) -> None:
        self.ball = ROBOT.forward_kinematics(q)


def test_detection_settings_are_the_keywords() -> None:
    """A DetectionSettings object and the same thresholds as keywords give the same answer."""
    img = disc_image(160.3, 120.7, 4.0)  # about 50 pixels
    assert detect_ball(img) is not None
    strict = DetectionSettings(min_area_px=80.0)
    assert detect_ball(img, settings=strict) is None
    assert detect_ball(img, min_area_px=80.0) is None
    # a keyword overrides the settings object
    a, b = detect_ball(img, settings=strict, min_area_px=12.0), detect_ball(img)
    assert a is not None and b is not None and (a.u_px, a.v_px) == (b.u_px, b.v_px)
    with pytest.raises(TypeError, match="min_area"):
        detect_ball(img, min_area=3.0)


def test_track_settings_are_the_keywords() -> None:
    world = _BallWorld()
    world.ball = np.array([0.2, -0.1, 0.04])
    by_keyword = track_and_locate(world.robot, TRUTH, ticks_per_update=1, n_average=2)
    world = _BallWorld()
    world.ball = np.array([0.2, -0.1, 0.04])
    by_settings = track_and_locate(
        world.robot, TRUTH, settings=TrackSettings(ticks_per_update=1, n_average=2)
    )
    assert by_keyword.n_updates == by_settings.n_updates
    np.testing.assert_array_equal(by_keyword.position_m, by_settings.position_m)
    with pytest.raises(VisionError, match="at least 1"):
        TrackSettings(n_average=0)


def test_track_and_locate_on_a_robot() -> None:
    world = _BallWorld()
    world.ball = np.array([0.2, -0.1, 0.04])
    res = track_and_locate(world.robot, TRUTH, ticks_per_update=1)
    assert res.position_m is not None
    assert np.linalg.norm(res.position_m - world.ball) < 1.5e-3
    assert res.error_px is not None and res.error_px < 1.5
    world.ball = None
    res = track_and_locate(world.robot, TRUTH, ticks_per_update=1, max_updates=20)
    assert res.position_m is None


class _JitteryBallWorld(_BallWorld):
    """A ball that trembles by 0.1 mm from image to image (like a detector's sub-pixel noise)."""

    def __init__(self) -> None:
        super().__init__()
        self.rng = np.random.default_rng(0)

    def render(self, robot: KinematicRobot) -> tuple[np.ndarray, np.ndarray]:
        ball = None if self.ball is None else self.ball + self.rng.normal(0.0, 1e-4, 3)
        return render_pair(TRUTH, robot.read_head(), ball)


def test_track_and_locate_takes_the_ball_where_it_is_at_the_end_of_the_heads_range() -> None:
    """A ball below the lowest tilt: seen by both cameras, never centred; accepted once settled.

    The detection's noise makes the command tremble: a settle test on the command
    (unchanged to 1e-6 rad) would never fire and the loop would run all its updates.
    """
    world = _JitteryBallWorld()
    world.ball = np.array([0.10, -0.15, 0.0])
    head, err = servo_onto_points(world.ball[None], TRUTH, TRUTH.right)
    assert head[0, 1] == ROBOT.head_limits[1, 0] and err[0] > 10  # tilt at its lowest
    world.robot.command_head(head[0] + np.array([0.1, 0.1]))
    world.robot.wait_tick()
    res = track_and_locate(world.robot, TRUTH, ticks_per_update=1, max_updates=60)
    assert res.position_m is not None and not res.centred
    assert res.n_updates <= 15, res.n_updates  # not all 60
    assert res.head_q[1] == pytest.approx(ROBOT.head_limits[1, 0], abs=1e-6)
    assert res.error_px is not None and res.error_px > 10
    assert np.linalg.norm(res.position_m - world.ball) < 3e-3
    # a ball that can be centred is reported as centred
    world.ball = np.array([0.2, -0.1, 0.04])
    res = track_and_locate(world.robot, TRUTH, ticks_per_update=1)
    assert res.position_m is not None and res.centred
    with pytest.raises(VisionError, match="settle_rad"):
        track_and_locate(world.robot, TRUTH, settle_rad=0.0)


def test_servo_at_limit_only_when_the_step_is_clipped() -> None:
    servo = HeadServo(TRUTH.right, ROBOT.head_limits)
    cx, cy = TRUTH.right.cx, TRUTH.right.cy
    below = Detection(cx, cy + 60.0, 5.0, 80, 1.0)
    lowest = ROBOT.head_limits[1, 0]
    servo.update([0.0, lowest], below)  # wants to tilt further down
    assert servo.at_limit and servo.command[1] == lowest
    servo.update([0.0, lowest], Detection(cx, cy - 60.0, 5.0, 80, 1.0))  # wants up
    assert not servo.at_limit
    servo.update([0.0, lowest], None)
    assert not servo.at_limit


@pytest.mark.slow
def test_camera_endpoints_see_the_bias_of_the_imperfect_model() -> None:
    world = _BallWorld()
    postures = np.array([[0.3, -0.3, 0.0, -1.0], [0.5, -0.2, 0.2, -1.3], [0.6, -0.5, 0.1, -1.1]])
    ends = ROBOT.forward_kinematics(postures)
    seen_true = camera_endpoints(
        world.robot, postures, TRUTH, world.put_ball_in_hand, move_time_s=0.05, ticks_per_update=1
    )
    rig = VisionErrorModel().rig(ROBOT)
    seen_paper = camera_endpoints(
        world.robot, postures, rig, world.put_ball_in_hand, move_time_s=0.05, ticks_per_update=1
    )
    assert all(s is not None for s in seen_true + seen_paper)
    np.testing.assert_allclose(np.array(seen_true), ends, atol=1.5e-3)
    # with the imperfect rig the endpoints are shifted like measure_bias predicts
    predicted = measure_bias(ends, rig)
    np.testing.assert_allclose(np.array(seen_paper), predicted.estimates_m, atol=3e-3)
    assert np.all(np.linalg.norm(np.array(seen_paper) - ends, axis=1) > 0.03)
    with pytest.raises(VisionError, match="shape"):
        camera_endpoints(world.robot, postures[:, :3], TRUTH, world.put_ball_in_hand)


# --------------------------------------------------------------------------- calibration


@pytest.fixture(scope="module")
def sample_dir(data_dir: Path) -> Path:
    return data_dir / "opencv-stereo"


@pytest.fixture(scope="module")
def sample_calibration(sample_dir: Path) -> StereoCalibration:
    left = sorted(sample_dir.glob("left*.jpg"))
    right = sorted(sample_dir.glob("right*.jpg"))
    assert len(left) == len(right) == 13
    return calibrate_stereo_files(left, right, Chessboard(9, 6, 1.0))


def test_opencv_sample_calibration_reproduces_the_measured_numbers(
    sample_calibration: StereoCalibration,
) -> None:
    cal = sample_calibration
    assert cal.n_pairs == 13 and cal.left.n_views == 13 and cal.right.n_views == 13
    for eye in ("left", "right"):
        c = getattr(cal, eye)
        ref = MEASURED[eye]
        assert c.rms_px == pytest.approx(ref["rms"], abs=0.02)
        assert c.intrinsics.fx == pytest.approx(ref["fx"], rel=0.005)
        assert c.intrinsics.fy == pytest.approx(ref["fy"], rel=0.005)
        assert c.intrinsics.cx == pytest.approx(ref["cx"], abs=2.0)
        assert c.intrinsics.cy == pytest.approx(ref["cy"], abs=2.0)
    assert cal.rms_px == pytest.approx(MEASURED_STEREO_RMS, abs=0.02)
    assert cal.baseline_m == pytest.approx(MEASURED_BASELINE_SQUARES, rel=0.01)  # square = 1
    assert cal.rotation_deg == pytest.approx(MEASURED_ROTATION_DEG, abs=0.05)


def test_opencv_sample_calibration_matches_the_published_left_intrinsics(sample_dir: Path) -> None:
    board = Chessboard(9, 6, 0.025)
    corners = [find_chessboard(read_image(p), board) for p in sorted(sample_dir.glob("left*.jpg"))]
    assert all(c is not None for c in corners)
    cal = calibrate_camera_from_corners(
        corners, board, (640, 480), flags=cv2.CALIB_FIX_ASPECT_RATIO
    )  # type: ignore[arg-type]
    assert cal.intrinsics.fx == pytest.approx(PUBLISHED_LEFT_F, rel=0.005)
    assert cal.intrinsics.fy == pytest.approx(PUBLISHED_LEFT_F, rel=0.005)
    assert cal.intrinsics.cx == pytest.approx(342.2832, abs=2.0)
    assert cal.intrinsics.cy == pytest.approx(235.5708, abs=2.0)
    assert cal.rms_px == pytest.approx(PUBLISHED_LEFT_RMS, abs=0.02)
    np.testing.assert_allclose(
        cal.intrinsics.dist[:4], [-0.266373, -0.038589, 0.001783, -0.000281], atol=0.01
    )


def test_stereo_calibration_json_round_trip(
    sample_calibration: StereoCalibration, tmp_path: Path
) -> None:
    path = sample_calibration.save(tmp_path / "cal.json")
    back = StereoCalibration.load(path)
    assert back.left.intrinsics == sample_calibration.left.intrinsics
    assert back.right.intrinsics == sample_calibration.right.intrinsics
    np.testing.assert_array_equal(back.rotation, sample_calibration.rotation)
    np.testing.assert_array_equal(back.translation_m, sample_calibration.translation_m)
    assert back.rms_px == sample_calibration.rms_px and back.sources == sample_calibration.sources
    (tmp_path / "bad.json").write_text('{"format": "something else"}')
    with pytest.raises(VisionError, match="not a gpdmp stereo calibration"):
        StereoCalibration.load(tmp_path / "bad.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(VisionError, match="JSON"):
        StereoCalibration.load(tmp_path / "broken.json")


def test_rig_with_calibration_uses_the_stereo_extrinsics(
    sample_calibration: StereoCalibration,
) -> None:
    rig = StereoRig.perfect(ROBOT).with_calibration(sample_calibration)
    assert rig.baseline_m == pytest.approx(sample_calibration.baseline_m)
    assert rig.left == sample_calibration.left.intrinsics


def test_calibration_bad_images(sample_dir: Path, tmp_path: Path) -> None:
    left = [read_image(p) for p in sorted(sample_dir.glob("left*.jpg"))[:4]]
    right = [read_image(p) for p in sorted(sample_dir.glob("right*.jpg"))[:4]]
    board = Chessboard(9, 6, 0.025)
    with pytest.raises(VisionError, match="320x240, the others are 640x480"):
        calibrate_stereo(left, [*right[:3], cv2.resize(right[3], (320, 240))], board)
    with pytest.raises(VisionError, match="4 left images but 3"):
        calibrate_stereo(left, right[:3], board)
    blank = np.full_like(left[0], 128)
    with pytest.raises(VisionError, match="not found in 3 of 4"):
        calibrate_stereo([left[0], blank, blank, blank], right, board)
    with pytest.raises(VisionError, match="empty"):
        calibrate_stereo([np.zeros((0, 0), np.uint8)] * 4, right, board)
    (tmp_path / "empty.jpg").write_bytes(b"")
    with pytest.raises(VisionError, match="empty file"):
        read_image(tmp_path / "empty.jpg")
    (tmp_path / "junk.jpg").write_bytes(b"not a jpeg at all")
    with pytest.raises(VisionError, match="not a readable image"):
        read_image(tmp_path / "junk.jpg")
    with pytest.raises(VisionError, match="9x6"):
        Chessboard.parse("nine by six", 0.025)


def test_cli_calibrate(sample_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "stereo.json"
    runner = CliRunner()
    args = [
        "calibrate",
        "--left", str(sample_dir / "left*.jpg"),
        "--right", str(sample_dir / "right*.jpg"),
        "--board", "9x6",
        "--square", "0.025",
        "--out", str(out),
    ]  # fmt: skip
    result = runner.invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "RMS 0.40" in result.output and "RMS 0.45" in result.output
    cal = StereoCalibration.load(out)
    assert cal.baseline_m == pytest.approx(MEASURED_BASELINE_SQUARES * 0.025, rel=0.01)


def test_cli_calibrate_bad_images_exit_2(sample_dir: Path, tmp_path: Path) -> None:
    # pairs where most images hold no chessboard
    for i, src in enumerate(sorted(sample_dir.glob("left*.jpg"))[:4]):
        shutil.copy(src, tmp_path / f"l{i}.jpg")
        blank = np.full((480, 640), 100, np.uint8)
        cv2.imwrite(str(tmp_path / f"r{i}.png"), blank if i else cv2.imread(str(src)))
    out = tmp_path / "cal.json"
    runner = CliRunner()
    base = ["calibrate", "--square", "0.025", "--out", str(out)]
    result = runner.invoke(
        main, [*base, "--left", str(tmp_path / "l*.jpg"), "--right", str(tmp_path / "r*.png")]
    )
    assert result.exit_code == 2 and "not found in 3 of 4" in result.output
    assert not out.exists()
    result = runner.invoke(
        main, [*base, "--left", str(tmp_path / "nothing*.jpg"), "--right", str(tmp_path / "r*.png")]
    )
    assert result.exit_code == 2 and "no files match" in result.output
    (tmp_path / "r9.png").write_bytes(b"")
    (tmp_path / "l9.jpg").write_bytes(b"")
    result = runner.invoke(
        main, [*base, "--left", str(tmp_path / "l*.jpg"), "--right", str(tmp_path / "r*.png")]
    )
    assert result.exit_code == 2 and "empty file" in result.output
    result = runner.invoke(
        main,
        [
            *base,
            "--board",
            "9-6",
            "--left",
            str(tmp_path / "l*.jpg"),
            "--right",
            str(tmp_path / "r*.png"),
        ],
    )
    assert result.exit_code == 2 and "9x6" in result.output


# --------------------------------------------------------------------------- Fig. 7 with a GP


@pytest.mark.slow
def test_training_on_camera_endpoints_cancels_the_bias() -> None:
    """Paper Fig. 7: a GP trained on camera-seen endpoints reaches camera-seen targets.

    Demonstration endpoints on the 5 cm plate grid, the final postures from
    inverse kinematics; GP (eq. 4) from endpoint to final posture; reaching error
    = distance from the hand (forward kinematics of the predicted posture) to
    the true target.
    """
    from gpdmp.core.gp import GaussianProcess

    grid = workspace_grid()
    q = ROBOT.inverse_kinematics(grid, strict=False, max_iterations=40)
    reach = np.linalg.norm(ROBOT.forward_kinematics(q) - grid, axis=1) < 1e-3
    rig = VisionErrorModel().rig(ROBOT)
    demos = measure_bias(grid[reach], rig)
    ends, postures = grid[reach][demos.seen], q[reach][demos.seen]
    camera_ends = demos.estimates_m[demos.seen]
    assert len(ends) >= 25
    rng = np.random.default_rng(1)
    targets = np.column_stack(
        [rng.uniform(0.11, 0.24, 150), rng.uniform(-0.24, -0.01, 150), rng.uniform(0.01, 0.09, 150)]
    )
    qt = ROBOT.inverse_kinematics(targets, strict=False, max_iterations=40)
    targets = targets[np.linalg.norm(ROBOT.forward_kinematics(qt) - targets, axis=1) < 1e-3]
    seen = measure_bias(targets, rig)
    targets, camera_targets = targets[seen.seen], seen.estimates_m[seen.seen]
    assert len(targets) >= 80

    def reach_error(train_x: np.ndarray, query: np.ndarray) -> float:
        gp = GaussianProcess(mean="linear").fit(train_x, postures)
        hand = ROBOT.forward_kinematics(gp.predict(query))
        return float(np.mean(np.linalg.norm(hand - targets, axis=1)))

    perfect = reach_error(ends, targets)  # GP error alone (the paper: 8 mm)
    biased = reach_error(ends, camera_targets)  # trained on true endpoints
    cancelled = reach_error(camera_ends, camera_targets)  # trained on camera endpoints
    assert perfect < 0.012
    assert biased > 0.030  # the camera bias (the paper: 63 mm)
    assert cancelled < 0.012 and abs(cancelled - perfect) < 0.003


def test_bias_tools_validate_their_input() -> None:
    rig = VisionErrorModel().rig(ROBOT)
    with pytest.raises(VisionError, match=r"\(N, 3\)"):
        measure_bias(np.zeros((4, 2)), rig)
    with pytest.raises(VisionError, match="NaN"):
        measure_bias([[0.2, np.nan, 0.0]], rig)
    with pytest.raises(VisionError, match="spacing_m"):
        workspace_grid(spacing_m=0.0)
    with pytest.raises(VisionError, match="low <= high"):
        workspace_grid(x_m=(0.3, 0.1))
    world = _BallWorld()
    with pytest.raises(VisionError, match="callable"):
        camera_endpoints(world.robot, np.zeros((1, 4)), rig, None)  # type: ignore[arg-type]


def test_record_camera_endpoints_in_a_database(tmp_path: Path) -> None:
    from gpdmp.learning.database import Demonstration, MovementDatabase
    from gpdmp.perception import record_camera_endpoints

    world = _BallWorld()
    finals = np.array([[0.3, -0.3, 0.0, -1.0], [0.5, -0.2, 0.2, -1.3], [-1.5, -0.1, 0.0, -0.1]])
    start = np.array(ROBOT.initial_posture_rad)
    with MovementDatabase(tmp_path / "demos.db") as db:
        ids = [
            db.add(
                Demonstration(
                    np.linspace(start, q, 20),
                    joint_names=ROBOT.joint_names,
                    endpoint=ROBOT.forward_kinematics(q),
                )
            )
            for q in finals
        ]
        seen = record_camera_endpoints(
            db, world.robot, TRUTH, world.put_ball_in_hand, move_time_s=0.05, ticks_per_update=1,
            max_updates=40,
        )  # fmt: skip
        assert set(seen) == set(ids)
        for i, q in zip(ids[:2], finals[:2], strict=True):
            stored = db.get(i).camera_endpoint
            assert stored is not None
            np.testing.assert_allclose(stored, ROBOT.forward_kinematics(q), atol=1.5e-3)
            np.testing.assert_allclose(stored, seen[i], atol=1e-12)
        # the arm raised behind and above the head: the cameras cannot see the hand
        assert seen[ids[2]] is None and db.get(ids[2]).camera_endpoint is None
        db.add(Demonstration(np.zeros((5, 3))))
        with pytest.raises(VisionError, match="3 joints"):
            record_camera_endpoints(db, world.robot, TRUTH, world.put_ball_in_hand)


# ----------------------------------------------------------------------------- image size from the header
def _png_with_header(width: int, height: int) -> bytes:
    import struct
    import zlib

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    crc = struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    return b"\x89PNG\r\n\x1a\n" + struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr + crc


@pytest.mark.parametrize(
    ("suffix", "params", "channels"),
    [
        (".png", [], 1),
        (".png", [], 3),
        (".jpg", [], 1),
        (".jpg", [], 3),
        (".jpg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1], 3),
        (".bmp", [], 1),
        (".bmp", [], 3),
        (".pgm", [], 1),
        (".ppm", [], 3),
    ],
)
def test_header_size_matches_the_decoded_image(tmp_path, suffix, params, channels):
    from gpdmp.perception.image_files import image_size_from_header

    rng = np.random.default_rng(len(suffix) + channels)
    shape = (37, 53) if channels == 1 else (37, 53, 3)
    path = tmp_path / f"img{suffix}"
    assert cv2.imwrite(str(path), rng.integers(0, 255, shape, dtype=np.uint8), params)
    width, height = image_size_from_header(path)
    assert (width, height) == (53, 37)
    assert read_image(path).shape[:2] == (37, 53)


def test_read_image_refuses_a_huge_png_header_before_decoding(tmp_path, monkeypatch):
    path = tmp_path / "huge.png"
    path.write_bytes(_png_with_header(60000, 60000) + b"\x00" * 100)

    def must_not_decode(*_args, **_kwargs):
        raise AssertionError("decoded although the header is too large")

    monkeypatch.setattr(cv2, "imread", must_not_decode)
    with pytest.raises(VisionError, match="60000 x 60000"):
        read_image(path)


def test_read_image_refuses_a_huge_jpeg_header(tmp_path, monkeypatch):
    ok, data = cv2.imencode(".jpg", np.zeros((8, 8), np.uint8))
    assert ok
    data = bytearray(data.tobytes())
    sof = data.index(b"\xff\xc0")  # baseline frame header: length, precision, height, width
    data[sof + 5 : sof + 9] = (50000).to_bytes(2, "big") + (40000).to_bytes(2, "big")
    path = tmp_path / "huge.jpg"
    path.write_bytes(bytes(data))
    monkeypatch.setattr(cv2, "imread", lambda *a, **k: pytest.fail("decoded"))
    with pytest.raises(VisionError, match="40000 x 50000"):
        read_image(path)


def test_check_image_file_limits(tmp_path):
    from gpdmp.perception.image_files import MAX_IMAGE_SIDE_PX, check_image_file

    edge = tmp_path / "edge.png"
    edge.write_bytes(_png_with_header(MAX_IMAGE_SIDE_PX, MAX_IMAGE_SIDE_PX))
    assert check_image_file(edge) == (MAX_IMAGE_SIDE_PX, MAX_IMAGE_SIDE_PX)
    wide = tmp_path / "wide.png"
    wide.write_bytes(_png_with_header(MAX_IMAGE_SIDE_PX + 1, 1))
    with pytest.raises(VisionError, match="larger than"):
        check_image_file(wide)
    zero = tmp_path / "zero.png"
    zero.write_bytes(_png_with_header(0, 10))
    with pytest.raises(VisionError, match="0 x 10"):
        check_image_file(zero)


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (b"\xff\xd8", "frame header"),  # a JPEG cut after its first marker
        (b"\xff\xd8\xff\xe0\x00\x10JFIF", "frame header"),
        (b"\x89PNG\r\n\x1a\n\x00\x00", "PNG"),
        (b"P5\n# only a comment\n", "PNM"),
        (b"II*\x00\x08\x00\x00\x00", "not a readable image"),  # TIFF: not supported
    ],
)
def test_damaged_headers_are_vision_errors(tmp_path, content, needle):
    path = tmp_path / "bad.img"
    path.write_bytes(content)
    with pytest.raises(VisionError, match=needle):
        read_image(path)


def test_read_image_refuses_non_regular_files(tmp_path):
    import os

    with pytest.raises(VisionError, match="not a regular file"):
        read_image(tmp_path)
    fifo = tmp_path / "fifo.png"
    os.mkfifo(fifo)  # opening it for reading would block forever
    with pytest.raises(VisionError, match="not a regular file"):
        read_image(fifo)
    with pytest.raises(VisionError, match="no such image file"):
        read_image(tmp_path / "missing.png")


@pytest.mark.parametrize("text", ["100000x100000", "1001x6", "1x6", "9x" + "9" * 5000])
def test_chessboard_size_is_bounded(text):
    with pytest.raises(VisionError, match=r"chessboard|board must look like"):
        Chessboard.parse(text, 0.025)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), 2.5, True, "9"])
def test_chessboard_corners_must_be_whole_numbers(value):
    with pytest.raises(VisionError, match="whole number"):
        Chessboard(value, 6, 0.025)


# --------------------------------------------------------------------------- calibration files
def _good_calibration() -> StereoCalibration:
    from gpdmp.perception import CameraCalibration

    intr = CameraIntrinsics(300.0, 301.0, 159.5, 119.5, 320, 240, (0.01, -0.02, 0.0, 0.0, 0.0))
    cam = CameraCalibration(intr, 0.12, 3, (0.1, 0.12, 0.13))
    return StereoCalibration(cam, cam, np.eye(3), np.array([-0.06, 0, 0]), 0.2, 3, Chessboard())


_C, _S = np.cos(0.1), np.sin(0.1)


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (("rotation",), [[1, 0, 0], [0, 1, 0], [0, 0, -1]], "rotation is not a rotation"),
        (("rotation",), [[1, 0, 0], [0, 1, 0], [0, 0, 1.001]], "rotation is not a rotation"),
        (("rotation",), [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], r"rotation must be a 3 x 3"),
        (("rotation",), "eye", "rotation must be a 3 x 3"),
        (("translation_m",), [1e-6, 0, 0], "baseline"),
        (("translation_m",), [1e6, 0, 0], "baseline"),
        (("translation_m",), [0.06, 0], "translation_m must be 3 numbers"),
        (("rms_px",), -0.5, "rms_px must be >= 0"),
        (("rms_px",), "0.2", "rms_px must be a number"),
        (("n_pairs",), 0, "n_pairs must be a whole number"),
        (("n_pairs",), 2.5, "n_pairs must be a whole number"),
        (("n_pairs",), True, "n_pairs must be a whole number"),
        (("board", "columns"), 1, "board: chessboard columns"),
        (("board", "square_m"), -0.025, "board: square_m"),
        (("board", "square_m"), "0.025", "board: square_m"),
        (("left", "rms_px"), float("inf"), "left: rms_px must be finite"),
        (("left", "n_views"), -1, "left: n_views"),
        (("right", "per_view_rms_px"), [0.1, -1.0, 0.1], r"right: per_view_rms_px\[1\]"),
        (("right", "per_view_rms_px"), [0.1], "right: per_view_rms_px has 1 values"),
        (("left", "intrinsics", "fx"), 0.0, "left: intrinsics: focal lengths must be positive"),
        (("left", "intrinsics", "fy"), float("nan"), "left: intrinsics: fy must be finite"),
        (("left", "intrinsics", "width"), 1e300, "left: intrinsics: width"),
        (("right", "intrinsics", "dist"), [0.0, 0.0], "right: intrinsics: dist must hold"),
        (("right", "intrinsics"), None, "right: intrinsics: camera intrinsics must be"),
        (("corner_settings", "subpix_window"), [11, 0], "subpix_window"),
        (("sources",), "pair 0", "sources must be a list"),
    ],
)
def test_calibration_file_field_checks_name_the_field(
    tmp_path: Path, path: tuple[str, ...], value: object, message: str
) -> None:
    doc = _good_calibration().to_dict()
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    file = tmp_path / "cal.json"
    file.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(VisionError, match=message) as err:
        StereoCalibration.load(file)
    assert str(file) in str(err.value)


def test_calibration_file_round_trip_and_a_real_rotation_load(tmp_path: Path) -> None:
    rot = np.array([[_C, 0.0, _S], [0.0, 1.0, 0.0], [-_S, 0.0, _C]])  # 5.7 degrees about y
    good = _good_calibration()
    doc = good.to_dict()
    doc["rotation"] = rot.tolist()
    file = tmp_path / "cal.json"
    file.write_text(json.dumps(doc), encoding="utf-8")
    back = StereoCalibration.load(file)
    np.testing.assert_array_equal(back.rotation, rot)
    assert back.n_pairs == 3 and back.baseline_m == pytest.approx(0.06)
    assert back.left.per_view_rms_px == (0.1, 0.12, 0.13)
    saved = back.save(tmp_path / "again.json")
    assert StereoCalibration.load(saved).to_dict() == back.to_dict()


def test_calibration_constructor_checks_too() -> None:
    good = _good_calibration()
    with pytest.raises(VisionError, match="rotation"):
        StereoCalibration(
            good.left, good.right, 2 * np.eye(3), good.translation_m, 0.2, 3, good.board
        )
    with pytest.raises(VisionError, match="baseline"):
        StereoCalibration(good.left, good.right, np.eye(3), np.zeros(3), 0.2, 3, good.board)


def test_calibration_file_too_deep_or_not_a_regular_file(tmp_path: Path) -> None:
    file = tmp_path / "cal.json"
    doc = json.dumps({**_good_calibration().to_dict(), "left": "__DEEP__"})
    file.write_text(doc.replace('"__DEEP__"', "[" * 5000 + "]" * 5000), encoding="utf-8")
    with pytest.raises(VisionError, match="nested too deeply"):
        StereoCalibration.load(file)
    import os

    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    with pytest.raises(VisionError, match="not a regular file"):
        StereoCalibration.load(fifo)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("left_pose", np.diag([1.0, 1.0, -1.0, 1.0]).tolist(), "not a rotation|proper rotation"),
        ("right_pose", [[1, 0, 0, float("nan")], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "NaN"),
        ("right_pose", [[1, 0, 0, 1e6], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "from the base"),
        ("stereo_rms_px", -1.0, "stereo_rms_px must be >= 0"),
        ("hand_eye_rms_m", "x", "hand_eye_rms_m must be a number"),
        ("n_views", -3, "n_views"),
        ("n_points", 1.5, "n_points"),
        ("name", 7, "name must be a string"),
        ("left", {"fx": 300.0}, "left: camera intrinsics lack"),
    ],
)
def test_fixed_rig_file_field_checks(tmp_path: Path, key: str, value: object, message: str) -> None:
    from gpdmp.perception import FixedStereoRig

    intr = CameraIntrinsics(300.0, 301.0, 159.5, 119.5, 320, 240)
    right = np.eye(4)
    right[0, 3] = 0.06
    rig = FixedStereoRig(intr, intr, np.eye(4), right, stereo_rms_px=0.2, n_views=3)
    for suffix in (".json", ".npz"):
        saved = rig.save(tmp_path / f"rig{suffix}")
        assert FixedStereoRig.load(saved).to_dict() == rig.to_dict()
        doc = rig.to_dict()
        doc[key] = value
        if suffix == ".json":
            saved.write_text(json.dumps(doc), encoding="utf-8")
        else:
            np.savez(saved, rig_json=np.array(json.dumps(doc)))
        with pytest.raises(VisionError, match=message):
            FixedStereoRig.load(saved)
