"""The paper's demonstration set: layout, target selection, the demonstration model, the CLI."""

import itertools
import json

import numpy as np
import pytest
from click.testing import CliRunner

from gpdmp.errors import RobotError
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.teach.hoap3 import (
    TeachingConfig,
    demonstrate,
    demonstrate_many,
    minimum_jerk,
    minimum_jerk_via,
    movement_duration,
    plate_via_points,
    preferred_swivel,
    reach_postures,
    swivel_angle,
    swivel_postures,
    target_layout,
    teach_paper_set,
    via_times,
    visible_head_posture,
)

# the module-scoped fixtures are computed once: every test of this file on one worker
pytestmark = pytest.mark.xdist_group("teach")


ROBOT = HOAP3()
# a small, fast configuration: one plate of 3 x 3 points, two side points
SMALL = TeachingConfig(
    plate_distances_m=(0.14,),
    plate_rows=3,
    plate_columns=3,
    plate_center_yz_m=(-0.186, 0.10),
    side_x_m=(0.06,),
    side_y_m=(-0.28,),
    side_z_m=(0.0, 0.05),
)


@pytest.fixture(scope="module")
def paper_set():
    return teach_paper_set(seed=0)


def hand_speed(demo, window=9):
    """Hand speed (m/s) from the recorded angles, averaged over ``window`` samples (encoder noise)."""
    p = ROBOT.forward_kinematics(demo.positions)
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) * demo.rate_hz
    return np.convolve(speed, np.ones(window) / window, mode="same")


# ---------------------------------------------------------------------- layout


def test_layout_148_targets_on_a_5cm_plate_at_four_distances_plus_side():
    layout = target_layout()
    assert len(layout) == 148
    labels = np.array(layout.labels)
    plates = sorted(set(labels) - {"side"})
    assert plates == ["plate 1", "plate 2", "plate 3", "plate 4"]
    assert 4 <= np.sum(labels == "side") <= 30
    distances = []
    for name in plates:
        pts = layout.positions_m[labels == name]
        assert len(pts) >= 20
        # an upright plate: one x per placement, y and z on a 5 cm grid
        assert np.ptp(pts[:, 0]) == 0.0
        distances.append(pts[0, 0])
        for axis in (1, 2):
            steps = np.diff(np.unique(np.round(pts[:, axis], 9)))
            np.testing.assert_allclose(steps, 0.05, atol=1e-9)
        gaps = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        np.fill_diagonal(gaps, np.inf)
        np.testing.assert_allclose(gaps.min(axis=1), 0.05, atol=1e-9)
    assert np.all(np.diff(distances) > 0)  # the plate moves away from the robot
    np.testing.assert_array_equal(np.isnan(layout.plate_distance_m), labels == "side")
    side = layout.positions_m[labels == "side"]
    assert np.all(side[:, 0] < min(distances))  # beside the robot, not in front of the plate
    assert np.all(side[:, 1] < -0.2)  # on the right arm's side
    ext = layout.extent_m
    assert np.all(ext > 0.1) and np.all(ext < 0.45)


def test_layout_follows_its_parameters():
    cfg = TeachingConfig(plate_distances_m=(0.12, 0.15), side_x_m=(), side_y_m=(), side_z_m=())
    layout = target_layout(cfg)
    assert set(layout.labels) == {"plate 1", "plate 2"}
    shoulder = ROBOT.link_frames(np.zeros(4))[2, :3, 3]
    np.testing.assert_allclose(shoulder, [-0.035, -0.111, 0.125], atol=1e-12)
    r = np.linalg.norm(layout.positions_m - shoulder, axis=-1)
    assert r.min() >= cfg.reach_band_m[0] and r.max() <= cfg.reach_band_m[1]


# ---------------------------------------------------------------------- selection


def test_visibility_test_on_obvious_points():
    pts = np.array([[0.4, 0.0, 0.2], [-0.3, 0.0, 0.2], [0.03, 0.0, 0.226]])
    head = visible_head_posture(ROBOT, pts)
    assert np.all(np.isfinite(head[0]))  # straight ahead
    assert np.all(np.isnan(head[1]))  # behind the robot
    assert np.all(np.isnan(head[2]))  # between the eyes


def test_reach_test_on_obvious_points():
    q = np.array([[0.5, -0.3, 0.2, -1.0], [0.1, -0.6, -0.3, -1.4]])
    pts = np.vstack(
        [ROBOT.forward_kinematics(q), [[0.35, -0.11, 0.125]]]
    )  # 0.385 m from the shoulder
    sol = reach_postures(ROBOT, pts)
    np.testing.assert_allclose(ROBOT.forward_kinematics(sol[:2]), pts[:2], atol=5e-4)
    assert ROBOT.within_limits(sol[:2]).all()
    assert np.all(np.isnan(sol[2]))


def test_selection_keeps_about_140_and_says_why(paper_set):
    sel = paper_set.selection
    n_kept = int(sel.kept.sum())
    assert 130 <= n_kept <= 146
    assert len(paper_set.demonstrations) == n_kept
    assert len(sel.dropped) == 148 - n_kept
    assert {d.reason for d in sel.dropped} <= {"not visible", "not reachable"}
    assert sum(sel.counts().values()) == 148 - n_kept
    # every kept target: the head posture found really shows it inside both images
    a = ROBOT.camera.camera_matrix()
    pts = sel.layout.positions_m[sel.kept]
    heads = sel.head_rad[sel.kept]
    for eye in ("left", "right"):
        pose = ROBOT.camera_pose(heads, eye)
        cam = np.einsum("nji,nj->ni", pose[:, :3, :3], pts - pose[:, :3, 3])
        assert np.all(cam[:, 2] > 0.05)
        u = a[0, 0] * cam[:, 0] / cam[:, 2] + a[0, 2]
        v = a[1, 1] * cam[:, 1] / cam[:, 2] + a[1, 2]
        assert np.all((u >= 10) & (u <= 309) & (v >= 10) & (v <= 229))
    assert np.all(ROBOT.head_limits[:, 0] - 1e-9 <= heads) and np.all(
        heads <= ROBOT.head_limits[:, 1] + 1e-9
    )
    # and the arm posture found reaches it within the ranges
    q = sel.posture_rad[sel.kept]
    assert ROBOT.within_limits(q).all()
    assert np.max(np.linalg.norm(ROBOT.forward_kinematics(q) - pts, axis=-1)) < 5e-4
    # dropped ones have no posture for their reason
    for d in sel.dropped:
        if d.reason == "not visible":
            assert np.all(np.isnan(sel.head_rad[d.index]))
        else:
            assert np.all(np.isnan(sel.posture_rad[d.index]))
    assert "kept" in paper_set.summary()


# ---------------------------------------------------------------------- demonstrations


def test_every_demo_starts_at_the_initial_posture_and_stays_in_range(paper_set):
    q0 = np.asarray(ROBOT.initial_posture_rad)
    cfg = paper_set.config
    tol = cfg.encoder_resolution_rad + 5 * cfg.encoder_noise_rad
    for demo in paper_set.demonstrations:
        assert demo.rate_hz == 120.0
        assert demo.joint_names == ROBOT.joint_names
        assert np.max(np.abs(demo.positions[0] - q0)) <= tol
        assert ROBOT.within_limits(demo.positions).all()


def test_endpoint_is_fk_of_the_recorded_final_angles_near_the_target(paper_set):
    ends, targets = [], []
    for demo in paper_set.demonstrations:
        np.testing.assert_array_equal(demo.endpoint, ROBOT.forward_kinematics(demo.positions[-1]))
        ends.append(demo.endpoint)
        targets.append(demo.metadata["target_m"])
    err = np.linalg.norm(np.array(ends) - np.array(targets), axis=-1)
    np.testing.assert_allclose(np.array(targets), paper_set.targets_m)
    assert err.max() < 0.012  # a few mm of placement error (1.5 mm per axis), not exactly 0
    assert 0.001 < err.mean() < 0.005


def test_speed_profile_is_bell_shaped(paper_set):
    peaks = []
    for demo in paper_set.demonstrations:
        speed = hand_speed(demo)
        k = int(np.argmax(speed))
        peaks.append(k / (len(speed) - 1))
        top = speed[k]
        assert speed[0] < 0.3 * top and speed[-1] < 0.3 * top  # encoder noise floor
        assert top > 0.08  # m/s: a real movement
    peaks = np.array(peaks)
    # the peak inside the movement; the plate targets' paths pass their approach point
    # late and push slowly onto the mark, so the speed peaks a little before mid-time
    # (aimed human reaches decelerate longer than they accelerate); a path swung around
    # the shoulder through a via point may peak early or late
    assert np.all((peaks > 0.15) & (peaks < 0.8))
    assert 0.35 < np.median(peaks) < 0.55


def test_durations_grow_with_distance(paper_set):
    p0 = ROBOT.forward_kinematics(np.asarray(ROBOT.initial_posture_rad))
    travel = np.linalg.norm(paper_set.endpoints_m - p0, axis=-1)
    dur = np.array([d.duration for d in paper_set.demonstrations])
    assert 0.8 < dur.min() and dur.max() < 2.5
    rank = lambda x: np.argsort(np.argsort(x))  # noqa: E731
    spearman = np.corrcoef(rank(travel), rank(dur))[0, 1]
    # the teacher's +-15 % (default) blurs the Fitts law over 1.2-1.6 s but does not hide
    # it: with no relation the rank correlation of 138 pairs is 0 +- 0.09
    assert spearman > 0.4
    # without the random stretch the duration is a strictly increasing function
    d = movement_duration(np.array([0.05, 0.1, 0.2, 0.3]))
    assert np.all(np.diff(d) > 0)


def test_quantization_visible_in_the_recordings(paper_set):
    q = np.concatenate([d.positions for d in paper_set.demonstrations])
    steps = q / paper_set.config.encoder_resolution_rad
    np.testing.assert_allclose(steps, np.rint(steps), atol=1e-6)
    assert len(np.unique(np.round(q, 9))) > 500  # not a handful of levels either
    fine = TeachingConfig(encoder_resolution_rad=0.0)
    demo = demonstrate(ROBOT, [0.14, -0.2, 0.1], np.random.default_rng(1), fine)
    steps = demo.positions / 0.001
    assert np.max(np.abs(steps - np.rint(steps))) > 0.1


def test_joint_paths_are_smooth_without_sensor_noise():
    clean = TeachingConfig(encoder_noise_rad=0.0, encoder_resolution_rad=0.0)
    layout = target_layout(SMALL)
    rngs = [np.random.default_rng(i) for i in range(len(layout))]
    demos = demonstrate_many(ROBOT, layout.positions_m, rngs, clean)
    for demo in demos:
        speed = hand_speed(demo, window=1)
        assert max(speed[0], speed[-1]) < 0.05 * speed.max()  # starts and ends at rest
        acc = np.diff(demo.positions, 2, axis=0) * demo.rate_hz**2
        assert np.max(np.abs(acc)) < 60.0  # rad/s^2: no jumps
        assert ROBOT.within_limits(demo.positions).all()


def test_demonstrations_vary_in_path_and_in_the_redundant_joint():
    target = [0.15, -0.196, 0.10]
    a = demonstrate(ROBOT, target, np.random.default_rng(1))
    b = demonstrate(ROBOT, target, np.random.default_rng(2))
    assert a.metadata["swivel_rad"] != b.metadata["swivel_rad"]
    assert abs(a.positions[-1, 2] - b.positions[-1, 2]) > 0.005  # shoulder yaw at the end
    pa = ROBOT.forward_kinematics(a.positions[len(a.positions) // 2])
    pb = ROBOT.forward_kinematics(b.positions[len(b.positions) // 2])
    assert np.linalg.norm(pa - pb) > 0.002


def test_seeded_reproducibility_and_progress():
    calls = []
    a = teach_paper_set(seed=3, config=SMALL, progress=lambda d, t: calls.append((d, t)))
    b = teach_paper_set(seed=3, config=SMALL, chunk=6)
    c = teach_paper_set(seed=4, config=SMALL)
    assert calls and calls[-1] == (len(a.demonstrations), len(a.demonstrations))
    assert all(d1 <= d2 for (d1, _), (d2, _) in itertools.pairwise(calls))
    assert len(a.demonstrations) == len(b.demonstrations) == len(c.demonstrations) >= 8
    for x, y in zip(a.demonstrations, b.demonstrations, strict=True):
        np.testing.assert_array_equal(x.positions, y.positions)
        assert x.metadata == y.metadata
    assert any(
        x.positions.shape != z.positions.shape or not np.array_equal(x.positions, z.positions)
        for x, z in zip(a.demonstrations, c.demonstrations, strict=True)
    )


def test_bad_input_is_refused():
    with pytest.raises(RobotError, match="rate_hz"):
        TeachingConfig(rate_hz=0.0)
    with pytest.raises(RobotError, match="placement_error_m"):
        TeachingConfig(placement_error_m=-1.0)
    with pytest.raises(RobotError, match="reach_band_m"):
        TeachingConfig(reach_band_m=(0.3, 0.2))
    with pytest.raises(RobotError, match="shape"):
        demonstrate(ROBOT, [0.1, 0.2], 0)
    with pytest.raises(RobotError, match="reached"):
        demonstrate(ROBOT, [0.6, -0.1, 0.1], 0)
    with pytest.raises(RobotError, match="seed"):
        teach_paper_set(seed=1.5)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- CLI


def test_cli_teach_fills_the_database_and_refuses_to_overwrite(tmp_path, paper_set):
    from gpdmp.apps.cli import main
    from gpdmp.learning.database import MovementDatabase

    db = tmp_path / "demos.sqlite"
    runner = CliRunner()
    out = runner.invoke(main, ["teach", "--db", str(db), "--seed", "0"])
    assert out.exit_code == 0, out.output
    n_kept = len(paper_set.demonstrations)
    assert f"{n_kept} of 148 targets kept" in out.output
    assert out.output.count("dropped #") == 148 - n_kept
    with MovementDatabase.open(db) as store:
        assert len(store) == n_kept
        demos = store.all()
    for stored, made in zip(demos, paper_set.demonstrations, strict=True):
        np.testing.assert_array_equal(stored.positions, made.positions)
        np.testing.assert_array_equal(stored.endpoint, made.endpoint)
        assert stored.metadata["label"] == made.metadata["label"]
    again = runner.invoke(main, ["teach", "--db", str(db)])
    assert again.exit_code == 2
    assert "--append" in again.output
    with MovementDatabase.open(db) as store:
        assert len(store) == n_kept


def test_teacher_postures_hit_the_target_at_the_asked_swivel():
    pts = target_layout().positions_m[::7]
    q = swivel_postures(ROBOT, pts, preferred_swivel(pts))
    phi, hand = swivel_angle(ROBOT, q)
    ok = np.linalg.norm(hand - pts, axis=1) < 5e-4
    assert ok.mean() > 0.8  # the rest are at the edge of the reach
    np.testing.assert_allclose(phi[ok], preferred_swivel(pts[ok]), atol=1e-6)
    assert ROBOT.within_limits(q).all()


def test_teacher_postures_are_smooth_in_the_target():
    # a line of targets 5 mm apart across the plate: neighbouring postures are close
    # and the change from one to the next varies slowly (no branch jumps)
    y = np.linspace(-0.30, -0.10, 41)
    pts = np.column_stack([np.full_like(y, 0.14), y, np.full_like(y, 0.10)])
    q = swivel_postures(ROBOT, pts, preferred_swivel(pts))
    np.testing.assert_allclose(ROBOT.forward_kinematics(q), pts, atol=5e-4)
    step = np.linalg.norm(np.diff(q, axis=0), axis=1)
    assert step.max() < 0.1  # rad per 5 mm
    assert np.abs(np.diff(q, n=2, axis=0)).max() < 0.02
    # the old posture-nearest multi-start solution jumps between branches on the same line
    old = reach_postures(ROBOT, pts)
    assert np.linalg.norm(np.diff(old, axis=0), axis=1).max() > step.max()


def test_swivel_jitter_moves_only_the_redundancy():
    pts = np.array([[0.14, -0.2, 0.1]])
    a = swivel_postures(ROBOT, pts, preferred_swivel(pts))
    b = swivel_postures(ROBOT, pts, preferred_swivel(pts) + 0.05)
    np.testing.assert_allclose(ROBOT.forward_kinematics(b), pts, atol=1e-6)
    assert 0.02 < np.abs(a - b).max() < 0.3


# ---------------------------------------------------------------------- the teacher model


def test_default_teacher_is_the_realistic_one_and_careful_the_earlier():
    d, c = TeachingConfig(), TeachingConfig.careful()
    deg = np.degrees
    # the default: several degrees of swivel per demonstration, a drift per placement,
    # durations +-15-20 %, path curvature that varies
    assert 5.0 <= deg(d.swivel_jitter_rad) <= 10.0
    assert deg(d.swivel_placement_drift_rad) > 1.0
    assert 0.15 <= d.duration_jitter <= 0.20
    assert d.curvature_jitter > c.curvature_jitter
    # the careful preset: the earlier defaults (3 degrees, no drift)
    assert deg(c.swivel_jitter_rad) == pytest.approx(2.865, abs=0.01)
    assert c.swivel_placement_drift_rad == 0.0 and c.duration_jitter == 0.06
    assert TeachingConfig.careful(swivel_jitter_rad=0.0).swivel_jitter_rad == 0.0
    assert c.plate_distances_m == d.plate_distances_m  # the same layout


def test_the_paper_set_shows_the_teachers_variability(paper_set):
    cfg = paper_set.config
    demos = paper_set.demonstrations
    jitter = np.array([x.metadata["swivel_jitter_rad"] for x in demos])
    assert 0.75 * cfg.swivel_jitter_rad < jitter.std() < 1.25 * cfg.swivel_jitter_rad
    # the swivel of each demonstration is the law plus its jitter plus its placement's drift
    drift = {}
    for x in demos:
        drift.setdefault(x.metadata["label"], set()).add(x.metadata["swivel_drift_rad"])
    assert all(len(v) == 1 for v in drift.values())  # one draw per placement
    assert len({v.pop() for v in drift.values()}) == len(drift) == 5  # 4 plates + side
    phi, _ = swivel_angle(ROBOT, np.array([x.positions[-1] for x in demos]))
    ends = paper_set.endpoints_m
    law = preferred_swivel(ends, cfg)
    meta = np.array([x.metadata["swivel_rad"] for x in demos])
    expect = law + jitter + np.array([x.metadata["swivel_drift_rad"] for x in demos])
    np.testing.assert_allclose(meta, expect, atol=0.02)  # the law at the aimed end point
    resid = (phi - law + np.pi) % (2 * np.pi) - np.pi
    assert np.median(np.abs(resid - (meta - law))) < 0.05  # recorded: the asked swivel
    # durations vary by about +-15 % around the Fitts law
    p0 = ROBOT.forward_kinematics(np.asarray(ROBOT.initial_posture_rad))
    planned = np.array([x.metadata["planned_duration_s"] for x in demos])
    ratio = np.log(planned / movement_duration(np.linalg.norm(ends - p0, axis=-1), cfg))
    assert 0.7 * cfg.duration_jitter < ratio.std() < 1.3 * cfg.duration_jitter


def test_careful_teacher_has_no_drift_and_less_jitter():
    a = teach_paper_set(seed=1, config=TeachingConfig.careful(**_small_fields()))
    b = teach_paper_set(seed=1, config=SMALL)
    assert all(x.metadata["swivel_drift_rad"] == 0.0 for x in a.demonstrations)
    assert any(x.metadata["swivel_drift_rad"] != 0.0 for x in b.demonstrations)
    ja = np.abs([x.metadata["swivel_jitter_rad"] for x in a.demonstrations])
    jb = np.abs([x.metadata["swivel_jitter_rad"] for x in b.demonstrations])
    # the same draws, scaled: the per-demonstration streams do not depend on the drift
    np.testing.assert_allclose(jb / ja, SMALL.swivel_jitter_rad / 0.05, rtol=1e-9)


def _small_fields():
    return {
        k: getattr(SMALL, k)
        for k in ("plate_distances_m", "plate_rows", "plate_columns", "plate_center_yz_m")
    } | {"side_x_m": SMALL.side_x_m, "side_y_m": SMALL.side_y_m, "side_z_m": SMALL.side_z_m}


def test_teacher_json_round_trip_and_clear_errors(tmp_path):
    path = tmp_path / "teacher.json"
    cfg = TeachingConfig(swivel_jitter_rad=0.1, plate_rows=5, plate_center_yz_m=(-0.2, 0.1))
    text = cfg.to_json(path)
    assert path.read_text() == text and json.loads(text)["plate_rows"] == 5
    assert TeachingConfig.from_json(path) == cfg
    part = tmp_path / "part.json"
    part.write_text('{"swivel_jitter_rad": 0.17}')
    assert TeachingConfig.from_json(part) == TeachingConfig(swivel_jitter_rad=0.17)
    part.write_text('{"preset": "careful", "duration_jitter": 0.1}')
    assert TeachingConfig.from_json(part) == TeachingConfig.careful(duration_jitter=0.1)
    bad = {
        '{"swivel_jitter": 0.1}': "unknown field",
        '{"swivel_jitter_rad": "3 deg"}': "must be a number",
        '{"swivel_jitter_rad": true}': "must be a number",
        '{"plate_rows": 7.5}': "must be an integer",
        '{"plate_center_yz_m": [0.1]}': "must have 2 numbers",
        '{"side_x_m": 0.1}': "list of numbers",
        '{"swivel_jitter_rad": -0.1}': "must be >= 0",
        '{"swivel_jitter_rad": NaN}': "",
        '{"preset": "sloppy"}': "preset",
        "[1, 2]": "JSON object",
        "{not json": "",
    }
    for body, words in bad.items():
        part.write_text(body)
        with pytest.raises(RobotError, match=words or None) as info:
            TeachingConfig.from_json(part)
        assert str(part) in str(info.value), body
    with pytest.raises(OSError):
        TeachingConfig.from_json(tmp_path / "missing.json")


# ---------------------------------------------------------------------- the path onto the plate


def test_minimum_jerk_via_passes_its_via_points_from_rest_to_rest():
    pts = np.array([[0.0, 0.0, 0.0], [0.05, 0.1, 0.02], [0.1, 0.0, 0.3], [0.2, 0.1, 0.1]])
    times = (0.3, 0.65)
    tau = np.linspace(0.0, 1.0, 2001)
    p = minimum_jerk_via(pts, times, tau)
    np.testing.assert_allclose(p[0], pts[0], atol=1e-12)
    np.testing.assert_allclose(p[-1], pts[-1], atol=1e-12)
    for k, t in enumerate(times):
        np.testing.assert_allclose(
            minimum_jerk_via(pts, times, np.array([t]))[0], pts[1 + k], atol=1e-12
        )
    dt = tau[1] - tau[0]
    v = np.gradient(p, dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    assert np.abs(v[[0, -1]]).max() < 1e-3 and np.abs(a[[0, -1]]).max() < 0.1
    # smooth through the via points: no jump in velocity or acceleration
    assert np.abs(np.diff(a, axis=0)).max() < 50 * dt * np.abs(a).max()
    # without via points it is the straight minimum-jerk movement
    np.testing.assert_allclose(
        minimum_jerk_via(pts[[0, -1]], (), tau),
        pts[0] + (pts[-1] - pts[0]) * minimum_jerk(tau)[:, None],
    )
    with pytest.raises(RobotError, match="one time per via point"):
        minimum_jerk_via(pts, (0.5,), tau)


def test_via_times_minimize_the_jerk():
    # a via point half-way on the line: passed at mid-time
    line = np.array([[0.0, 0, 0], [0.05, 0, 0], [0.1, 0, 0]])
    assert via_times(line) == (0.5,)
    # a via point near the start is passed early, near the end late
    early = via_times(np.array([[0.0, 0, 0], [0.02, 0, 0], [0.1, 0, 0]]))
    late = via_times(np.array([[0.0, 0, 0], [0.08, 0, 0], [0.1, 0, 0]]))
    assert early[0] < 0.5 < late[0]
    assert via_times(line[[0, 2]]) == ()


def test_plate_via_points_approach_from_the_robots_side():
    cfg = TeachingConfig()
    shoulder = ROBOT.link_frames(np.zeros(4))[2, :3, 3]
    start = np.array([0.113, -0.15, -0.10])
    end = np.array([0.16, -0.25, 0.15])
    via = plate_via_points(start, end, 0.16, cfg, shoulder)
    assert via.shape[1] == 3 and 1 <= len(via) <= 2  # (a point clear of the shoulder,) approach
    assert via[-1, 0] == pytest.approx(0.16 - cfg.approach_m)  # in front of the mark
    assert via[-1, 2] > end[2]  # above it: the hand arcs over
    assert np.all(via[:, 0] <= 0.16)  # never behind the mark's plane
    # a start behind the plate's face is first drawn back towards the robot
    near = plate_via_points(start, end, 0.1, cfg, shoulder)  # face at 0.1175: in front
    assert not np.allclose(near[0, 1:], start[1:])
    via = plate_via_points(start, np.array([0.09, -0.3, -0.05]), 0.09, cfg, shoulder)
    assert len(via) >= 2 and np.all(via[:, 0] <= 0.09 - 1e-9)
    np.testing.assert_allclose(via[0, 1:], start[1:])


def test_plate_paths_never_go_behind_the_targets_plane(paper_set):
    """The hand approaches each plate mark from the robot's side (the face is a ball radius behind)."""
    cfg = paper_set.config
    half = (np.array([cfg.plate_columns, cfg.plate_rows]) - 1) / 2 * cfg.grid_spacing_m
    half = half + cfg.plate_margin_m
    yc, zc = cfg.plate_center_yz_m
    ball_radius = 0.0175
    worst = []
    for demo in paper_set.demonstrations:
        x = demo.metadata["plate_distance_m"]
        if x is None:
            continue
        hand = ROBOT.forward_kinematics(demo.positions)
        inside = (np.abs(hand[:, 1] - yc) <= half[0]) & (np.abs(hand[:, 2] - zc) <= half[1])
        worst.append(np.max(np.where(inside, hand[:, 0] - x, -1.0)))
        assert len(demo.metadata["path_via_m"]) >= 1
    worst = np.array(worst)
    assert len(worst) > 100
    assert worst.max() < 2 * ball_radius  # never through the face by more than a ball radius
    # almost every path stays in front of the face (the start hand is in front of every plate)
    assert np.mean(worst < ball_radius) > 0.95
    assert np.median(worst) < 0.005  # at most the placement error past the mark
