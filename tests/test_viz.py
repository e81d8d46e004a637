"""Tests of gpdmp.apps.viz: a reach logged to Rerun, read back from the .rrd; the viewer helpers."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest

from gpdmp.apps.viz import arm_points, goal_answers, goal_ellipsoid, log_reach, view_in_mujoco
from gpdmp.errors import GpdmpError, VizError
from gpdmp.reach.controller import KnownTargetEstimator, ReachController, ReachLog
from gpdmp.robot.hoap3 import HOAP3, KinematicRobot

KIN = HOAP3()
Q0 = np.array(KIN.initial_posture_rad)
DT = 1.0 / 120.0
TARGET = np.array([0.17, -0.14, 0.04])
HAVE_RERUN = importlib.util.find_spec("rerun") is not None
needs_rerun = pytest.mark.skipif(
    not HAVE_RERUN,
    reason="rerun-sdk is not installed (pip install gpdmp[viz]); the .rrd round trip needs it",
)


def light_demonstrations(seed: int = 0) -> list:
    """A light version of test_reach's synthetic set: 3 x 3 x 2 grid, min-jerk + bump, 120 Hz."""
    from gpdmp.learning.database import Demonstration

    rng = np.random.default_rng(seed)
    grid = np.array(
        [
            [x, y, z]
            for x in np.linspace(0.14, 0.20, 3)
            for y in np.linspace(-0.22, -0.06, 3)
            for z in np.linspace(0.0, 0.08, 2)
        ]
    )
    goals = KIN.inverse_kinematics(grid, strict=False)
    ok = np.linalg.norm(KIN.forward_kinematics(goals) - grid, axis=1) < 1e-4
    hand0 = KIN.forward_kinematics(Q0)
    demos = []
    for g in goals[ok]:
        g = g + rng.normal(0.0, 0.03, 4)
        duration = 0.8 + 1.5 * np.linalg.norm(KIN.forward_kinematics(g) - hand0)
        s = np.linspace(0.0, 1.0, round(duration / DT) + 1)[:, None]
        mj = 10 * s**3 - 15 * s**4 + 6 * s**5
        bump = 6.4 * (s * (1 - s)) ** 3 * np.array([1.0, -1.0, 0.5, 0.8])
        q = Q0 + (g - Q0) * mj + bump
        demos.append(
            Demonstration(
                q,
                rate_hz=120.0,
                joint_names=KIN.joint_names,
                endpoint=KIN.forward_kinematics(q[-1]),
            )
        )
    return demos


@pytest.fixture(scope="module")
def skill():
    from gpdmp.learning.skill import Skill

    return Skill.from_demonstrations(
        light_demonstrations(), dmp_options={"integrator": "euler"}, gp_options={"n_restarts": 0}
    )


@pytest.fixture(scope="module")
def reach(skill):
    ctl = ReachController(KinematicRobot(), skill, KnownTargetEstimator(TARGET))
    outcome = ctl.run()
    assert outcome.success, outcome.reason
    return ctl.log


def ball_image(u: int, v: int) -> np.ndarray:
    import cv2

    img = np.full((240, 320, 3), 90, np.uint8)
    cv2.circle(img, (u, v), 12, (220, 20, 20), -1)
    return img


# --------------------------------------------------------------------------- geometry


def test_arm_points_run_from_the_base_to_the_hand(reach):
    q = reach.q_meas_rad
    pts = arm_points(KIN, q)
    assert pts.shape == (len(reach), 8, 3)
    np.testing.assert_array_equal(pts[:, 0], 0.0)
    np.testing.assert_allclose(pts[:, -1], KIN.forward_kinematics(q), atol=1e-12)
    np.testing.assert_allclose(pts[:, 1:-1], KIN.link_frames(q)[..., :3, 3], atol=1e-12)
    from gpdmp.robot.arm import HOAP3Arm

    np.testing.assert_allclose(arm_points(HOAP3Arm(KIN), q[:3]), pts[:3])


def test_arm_points_of_a_mujoco_arm_and_a_tip_only_arm():
    from gpdmp.robot.arm import load_arm

    panda = load_arm("panda")
    q = np.stack([panda.initial_posture_rad, panda.initial_posture_rad + 0.1])
    pts = arm_points(panda, q)
    assert pts.shape[0] == 2 and pts.shape[1] >= panda.n_joints + 1
    np.testing.assert_allclose(pts[:, -1], panda.forward_kinematics(q), atol=1e-9)
    # the links move with the joints (not a fixed picture)
    assert np.abs(pts[1] - pts[0]).max() > 1e-3

    class TipOnly:
        n_joints = 4

        def check_joints(self, q):
            return np.asarray(q, dtype=float)

        def forward_kinematics(self, q):
            return KIN.forward_kinematics(q)

    tip = arm_points(TipOnly(), Q0)
    assert tip.shape == (2, 3)
    np.testing.assert_allclose(tip[1], KIN.forward_kinematics(Q0))


def test_goal_ellipsoid_matches_the_sampled_hand_spread():
    goal = np.array(KIN.natural_posture_rad)
    std = np.array([0.004, 0.002, 0.006, 0.003])
    centre, half, axes = goal_ellipsoid(KIN, goal, std)
    np.testing.assert_allclose(centre, KIN.forward_kinematics(goal))
    np.testing.assert_allclose(axes.T @ axes, np.eye(3), atol=1e-12)
    assert np.linalg.det(axes) == pytest.approx(1.0)
    assert half[0] >= half[1] >= half[2] >= 0
    rng = np.random.default_rng(3)
    hands = KIN.forward_kinematics(goal + rng.normal(size=(40000, 4)) * std)
    spread = np.sqrt(np.linalg.eigvalsh(np.cov(hands.T)))[::-1]
    np.testing.assert_allclose(half[:2], spread[:2], rtol=0.03)
    # 4 joints onto 3 axes: the smallest axis too (it is not degenerate here)
    assert half[2] == pytest.approx(spread[2], rel=0.05)
    _, half2, _ = goal_ellipsoid(KIN, goal, std, n_sigma=2.0)
    np.testing.assert_allclose(half2, 2 * half)


@pytest.mark.parametrize(
    ("goal", "std", "match"),
    [
        (np.zeros(4), np.zeros(3), r"\(n,\) arrays"),
        (np.zeros(4), np.array([0.1, -0.1, 0.1, 0.1]), ">= 0"),
        (np.array([0, 0, np.nan, 0]), np.full(4, 0.1), "finite"),
        (np.zeros(3), np.zeros(3), "Jacobian|joint"),
    ],
)
def test_goal_ellipsoid_refuses_bad_input(goal, std, match):
    with pytest.raises(GpdmpError, match=match):
        goal_ellipsoid(KIN, goal, std)


# --------------------------------------------------------------------------- the recording


@needs_rerun
def test_the_rrd_holds_the_reach(reach, skill, tmp_path):
    from gpdmp.apps.viz import read_rrd

    answers = goal_answers(reach, skill)
    assert len(answers) >= 1
    detections = []
    images = []
    from gpdmp.perception import detect_ball

    for k, t in enumerate([0.1, 0.5]):
        left, right = ball_image(140 + 10 * k, 100), ball_image(170, 110 + 5 * k)
        det = (detect_ball(left), None)  # the ball not found in the right image
        detections.append(det)
        images.append((t, left, right, det))
    out = tmp_path / "reach.rrd"
    res = log_reach(reach, KIN, out, images=images, skill_answer=answers)
    assert res.path == out and out.is_file() and res.ticks == len(reach) == reach.n
    assert res.goals == len(answers) and res.images == 2
    assert not [p for p in tmp_path.iterdir() if p != out]  # no temporary file left behind

    data = read_rrd(out)
    # the SDK's own reader sees the same entities
    import rerun.chunk

    raw = {
        str(c.entity_path).lstrip("/")
        for c in rerun.chunk.RrdReader(str(out)).store().stream().to_chunks()
    }
    assert set(res.entities) <= raw
    assert set(res.entities) == {k for k in data}

    arm = data["world/arm"]
    assert len(arm) == len(reach)
    np.testing.assert_allclose(arm.time_s, reach.time_s, atol=1e-9)
    strips = np.stack([s[0] for s in arm.values("LineStrips3D:strips")])
    assert strips.shape == (len(reach), 8, 3)
    np.testing.assert_allclose(strips, arm_points(KIN, reach.q_meas_rad), atol=1e-6)

    hand = np.stack([p[0] for p in data["world/hand/measured"].values("Points3D:positions")])
    np.testing.assert_allclose(hand, reach.hand_m, atol=1e-6)
    cmd = np.stack([p[0] for p in data["world/hand/commanded"].values("Points3D:positions")])
    np.testing.assert_allclose(cmd, reach.hand_cmd_m, atol=1e-6)
    planned = data["world/paths/planned"].static["LineStrips3D:strips"][0]
    np.testing.assert_allclose(planned, reach.hand_cmd_m, atol=1e-6)
    executed = data["world/paths/executed"].static["LineStrips3D:strips"][0]
    np.testing.assert_allclose(executed, reach.hand_m, atol=1e-6)

    true = data["world/ball/true"]
    np.testing.assert_allclose(
        np.stack([p[0] for p in true.values("Points3D:positions")]), reach.true_target_m, atol=1e-6
    )
    seen = np.all(np.isfinite(reach.filtered_m), axis=1)
    assert 0 < seen.sum() < len(reach)  # some ticks before the first estimate
    filt = data["world/ball/filtered"]
    assert len(filt) == seen.sum()
    np.testing.assert_allclose(filt.time_s, reach.time_s[seen], atol=1e-9)
    np.testing.assert_allclose(
        np.stack([p[0] for p in filt.values("Points3D:positions")]),
        reach.filtered_m[seen],
        atol=1e-6,
    )

    ell = data["world/goal/deviation"]
    assert len(ell) == len(answers)
    t0, first = answers[0]
    assert ell.time_s[0] == pytest.approx(t0)
    centre, half, _ = goal_ellipsoid(KIN, first.goal, first.goal_std_rad)
    np.testing.assert_allclose(ell.values("Ellipsoids3D:centers")[0][0], centre, atol=1e-6)
    np.testing.assert_allclose(ell.values("Ellipsoids3D:half_sizes")[0][0], half, rtol=1e-5)
    assert half.max() > 1e-4  # a real deviation, not a point

    err = np.array([v[0] for v in data["plots/hand_error_m"].values("Scalars:scalars")])
    np.testing.assert_allclose(err, reach.hand_error_m(), atol=1e-12)

    cams = data["world/camera/left"]
    assert len(cams) == len(reach)
    pose = KIN.camera_pose(reach.head_rad[-1], "left")
    np.testing.assert_allclose(
        cams.values("Transform3D:translation")[-1][0], pose[:3, 3], atol=1e-6
    )
    img = data["world/camera/left/image"]
    assert len(img) == 2 and "Pinhole:image_from_camera" in img.static
    np.testing.assert_allclose(img.time_s, [0.1, 0.5])
    ball = data["world/camera/left/image/ball"]
    uv = np.stack([p[0] for p in ball.values("Points2D:positions")])
    np.testing.assert_allclose(uv, [[d[0].u_px, d[0].v_px] for d in detections], atol=1e-4)
    # the right image had no detection: its ball entity is cleared, no position
    right = data["world/camera/right/image/ball"]
    assert all(v is None for v in right.components.get("Points2D:positions", [None] * len(right)))
    events = data["events"]
    assert len(events) == len(reach.events)


@needs_rerun
def test_a_sim_recording_gives_images_with_detections_and_the_scene(reach, tmp_path):
    from gpdmp.apps.viz import read_rrd
    from gpdmp.sim.recording import SimRecording

    n = 3
    frames = np.stack([ball_image(120 + 20 * k, 120) for k in range(n)])
    zeros3 = np.zeros((n, 3))
    rec = SimRecording(
        time_s=np.arange(n) * DT,
        q_command_rad=np.tile(Q0, (n, 1)),
        q_measured_rad=np.tile(Q0, (n, 1)),
        head_command_rad=np.zeros((n, 2)),
        head_measured_rad=np.zeros((n, 2)),
        ball_m=zeros3,
        hand_m=zeros3,
        hand_closed=np.zeros(n, bool),
        ball_held=np.zeros(n, bool),
        frame_time_s=np.array([0.0, 0.2, 0.4]),
        frames_left=frames,
        frames_right=frames[::-1].copy(),
        view_time_s=np.array([0.0, 0.4]),
        view_frames=frames[:2, :120, :160].copy(),
    )
    out = tmp_path / "sim.rrd"
    res = log_reach(reach, None, out, images=rec, jpeg_quality=None)
    assert res.images == n
    data = read_rrd(out)
    uv = np.stack([p[0] for p in data["world/camera/left/image/ball"].values("Points2D:positions")])
    np.testing.assert_allclose(uv[:, 0], [120, 140, 160], atol=0.5)
    buf = data["world/camera/left/image"].values("Image:buffer")
    assert len(buf) == n and buf[0].size == frames[0].size  # raw RGB, not compressed
    np.testing.assert_array_equal(buf[1].reshape(frames[1].shape), frames[1])
    assert len(data["views/scene"]) == 2


@needs_rerun
def test_bad_paths_and_inputs_give_clear_errors(reach, tmp_path):
    with pytest.raises(VizError, match=r"\.rrd"):
        log_reach(reach, KIN, tmp_path / "reach.txt")
    with pytest.raises(VizError, match="does not exist"):
        log_reach(reach, KIN, tmp_path / "missing" / "reach.rrd")
    with pytest.raises(VizError, match="directory"):
        (tmp_path / "d.rrd").mkdir()
        log_reach(reach, KIN, tmp_path / "d.rrd")
    with pytest.raises(VizError, match="path_rrd, spawn"):
        log_reach(reach, KIN)
    with pytest.raises(VizError, match="empty"):
        log_reach(ReachLog(8, 120.0), KIN, tmp_path / "e.rrd")
    from gpdmp.robot.arm import load_arm

    with pytest.raises(VizError, match="4 arm joints but the kinematics 7"):
        log_reach(reach, load_arm("panda"), tmp_path / "p.rrd")
    # bad images are refused before anything is written: an existing file stays as it was
    keep = tmp_path / "keep.rrd"
    keep.write_bytes(b"old")
    with pytest.raises(VizError, match=r"images\[0\] left"):
        log_reach(reach, KIN, keep, images=[(0.0, np.zeros((4, 4)), np.zeros((4, 4)), None)])
    with pytest.raises(VizError, match="SkillQuery"):
        log_reach(reach, KIN, keep, skill_answer=[(0.0, object())])
    assert keep.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.rrd", "keep.rrd"]

    from gpdmp.apps.viz import read_rrd

    with pytest.raises(VizError, match="does not exist"):
        read_rrd(tmp_path / "nope.rrd")
    with pytest.raises(VizError, match="not a readable Rerun recording"):
        read_rrd(keep)


@needs_rerun
def test_rerun_options_are_the_keywords(reach, tmp_path):
    from gpdmp.apps.viz import RerunOptions, read_rrd

    img = ball_image(100, 120)
    pairs = [(0.0, img, img, None)]
    by_keyword = log_reach(reach, KIN, tmp_path / "k.rrd", images=pairs, jpeg_quality=None)
    by_options = log_reach(
        reach, KIN, tmp_path / "o.rrd", images=pairs, options=RerunOptions(jpeg_quality=None)
    )
    jpeg = log_reach(reach, KIN, tmp_path / "j.rrd", images=pairs)

    def image_rows(path):
        entity = read_rrd(path)["world/camera/left/image"]
        return {
            c: [
                v.tobytes() if getattr(v, "dtype", None) not in (None, object) else repr(v)
                for v in values
            ]
            for c, values in entity.components.items()
        }

    assert by_keyword.entities == by_options.entities
    assert image_rows(by_keyword.path) == image_rows(by_options.path)
    assert image_rows(by_keyword.path) != image_rows(jpeg.path)  # the option took effect
    with pytest.raises(VizError, match="jpeg_quality"):  # a keyword overrides the options
        log_reach(reach, KIN, tmp_path / "x.rrd", options=RerunOptions(), jpeg_quality=0)
    with pytest.raises(TypeError, match="jpeg"):
        log_reach(reach, KIN, tmp_path / "x.rrd", jpeg=50)
    assert not (tmp_path / "x.rrd").exists()


@needs_rerun
def test_logging_into_a_given_recording(reach, tmp_path):
    import rerun as rr

    from gpdmp.apps.viz import read_rrd

    rec = rr.RecordingStream("gpdmp-test")
    with pytest.raises(VizError, match="own sinks"):
        log_reach(reach, KIN, tmp_path / "x.rrd", recording=rec)
    out = tmp_path / "mine.rrd"
    rec.save(out)
    res = log_reach(reach, recording=rec)
    rec.flush()
    rec.disconnect()
    assert res.path is None
    assert len(read_rrd(out)["world/arm"]) == len(reach)


# --------------------------------------------------------------------------- without rerun, display


def test_without_rerun_the_error_says_how_to_install(reach, tmp_path, monkeypatch):
    import gpdmp.apps.viz

    monkeypatch.setitem(sys.modules, "rerun", None)  # "import rerun" raises ImportError
    monkeypatch.setitem(sys.modules, "rerun.chunk", None)
    with pytest.raises(VizError, match=r"pip install gpdmp\[viz\]"):
        gpdmp.apps.viz.log_reach(reach, KIN, tmp_path / "r.rrd")
    with pytest.raises(VizError, match=r"pip install gpdmp\[viz\]"):
        gpdmp.apps.viz.read_rrd(tmp_path / "r.rrd")
    assert not (tmp_path / "r.rrd").exists()


def test_importing_gpdmp_viz_needs_no_rerun():
    code = (
        "import sys; sys.modules['rerun'] = None\n"
        "import gpdmp.apps.viz\n"
        "print('rerun' in sys.modules and sys.modules['rerun'] is not None)\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_view_in_mujoco_without_a_display_says_so(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    import mujoco

    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    with pytest.raises(VizError, match="no display"):
        view_in_mujoco(model)


def test_viewing_syncs_the_viewer_every_tick_and_restores_the_robot(monkeypatch):
    import mujoco
    import mujoco.viewer

    class FakeHandle:
        def __init__(self):
            self.syncs, self.closed = 0, False

        def is_running(self):
            return not self.closed

        def sync(self):
            self.syncs += 1

        def close(self):
            self.closed = True

    opened = []

    def launch_passive(model, data, **options):
        assert isinstance(model, mujoco.MjModel) and isinstance(data, mujoco.MjData)
        opened.append(FakeHandle())
        return opened[-1]

    class Sim:
        def __init__(self):
            self.model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
            self.data = mujoco.MjData(self.model)
            self.ticks = 0

        def wait_tick(self):
            self.ticks += 1

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch_passive)
    from gpdmp.apps.viz import viewing
    from gpdmp.robot.safety import GuardedRobot

    sim = Sim()
    with viewing(sim) as handle:
        for _ in range(5):
            sim.wait_tick()
    assert sim.ticks == 5 and handle.syncs == 5 and handle.closed
    assert "wait_tick" not in vars(sim)  # the class's own method again
    sim.wait_tick()
    assert handle.syncs == 5
    # a guard around a simulator is unwrapped to find the model
    with pytest.raises(VizError, match="cannot view"):
        view_in_mujoco(GuardedRobot(KinematicRobot()))
    inner = KinematicRobot()
    inner.model = sim.model  # stands in for a MujocoRobot's model
    assert view_in_mujoco(GuardedRobot(inner)) is opened[-1]


@pytest.mark.slow
def test_cli_reach_writes_a_rerun_recording(tmp_path) -> None:
    """`gpdmp reach --rerun FILE.rrd` logs the reach, and the file reads back."""
    pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install gpdmp[viz])")
    from click.testing import CliRunner

    from gpdmp.apps.cli import main

    runner = CliRunner()
    db, skill, rrd = tmp_path / "d.db", tmp_path / "s", tmp_path / "reach.rrd"
    assert runner.invoke(main, ["teach", "--robot", "panda", "--db", str(db)]).exit_code == 0
    assert runner.invoke(main, ["learn", "--db", str(db), "--out", str(skill)]).exit_code == 0
    result = runner.invoke(
        main,
        [
            "reach",
            "--skill",
            str(skill),
            "--robot",
            "panda",
            "--camera",
            "oracle",
            "--target",
            "0.45",
            "0.0",
            "0.45",
            "--rerun",
            str(rrd),
        ],
    )
    assert "logged" in result.output and rrd.is_file(), result.output
    from gpdmp.apps.viz import read_rrd

    entities = read_rrd(rrd)
    assert "world/arm" in entities


def test_cli_rerun_and_view_are_checked_before_the_run(tmp_path, monkeypatch) -> None:
    from click.testing import CliRunner

    from gpdmp.apps.cli import main

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    runner = CliRunner()
    skill = tmp_path / "missing-skill"
    skill.mkdir()
    bad = runner.invoke(
        main, ["reach", "--skill", str(skill), "--target", "0.1", "0.1", "0.1", "--rerun", "x.txt"]
    )
    assert bad.exit_code == 2 and "--rerun" in bad.output
    view = runner.invoke(
        main, ["reach", "--skill", str(skill), "--target", "0.1", "0.1", "0.1", "--view"]
    )
    assert view.exit_code == 2 and "display" in view.output
