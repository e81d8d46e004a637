"""`gpdmp experiment --quick` end to end: every figure present, computed, and within bounds.

One quick run (about a minute) feeds every test of the module; the bounds are
ones a broken pipeline fails: a GP that does not generalize (> 20 mm), cameras
without their bias (< 20 mm) or with a wrong model (> 150 mm), a camera-trained
skill that does not cancel the bias, a controller that does not finish.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import gpdmp
from gpdmp.apps.cli import main
from gpdmp.apps.experiment import (
    ExperimentConfig,
    ExperimentError,
    paper_table_rows,
    run_experiment,
)

# slow, and on one xdist worker (the run is shared by the module; no worker waits for it)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("experiment")]

FIGURES = (
    "fig2_demonstrations.png",
    "fig4_workspace.png",
    "fig5_moving_target.png",
    "fig7_camera_shift.png",
    "learning_curve.png",
)

KEYS = (
    "seed",
    "quick",
    "date_utc",
    "machine",
    "versions",
    "step_wall_time_s",
    "total_wall_time_s",
    "demonstrations_total",
    "demonstrations_taught",
    "demonstrations_kept",
    "camera_endpoints_attempted",
    "camera_endpoints_located",
    "calibration_rms_px",
    "calibration_views",
    "calibration_baseline_mm",
    "stereo_error_mean_mm",
    "stereo_error_max_mm",
    "stereo_error_per_endpoint_mm",
    "stereo_error_geometric_prediction_mean_mm",
    "gp_loo_mean_error_mm",
    "gp_heldout_mean_error_mm",
    "nearest_loo_mean_error_mm",
    "lwr_heldout_mean_error_mm",
    "gp_camera_skill_loo_mean_error_mm",
    "learning_curve",
    "reach_error_camera_skill_mean_mm",
    "reach_error_true_skill_mean_mm",
    "reach_error_camera_skill_per_target_mm",
    "reach_error_true_skill_per_target_mm",
    "grasps_camera_skill",
    "reaches_done_camera_skill",
    "camera_endpoints_seen",
    "camera_endpoints_centred",
    "camera_endpoints_at_head_limit",
    "camera_endpoints_between_eyes",
    "camera_endpoints_outer_side",
    "demonstrations_hand_through_plate",
    "reaches_hand_behind_plate_max_mm",
    "moving_target_error_mm",
    "moving_target_travel_mm",
    "moving_target_goal_changes",
    "control_rate_hz",
    "tick_time_median_ms",
    "tick_time_p99_ms",
    "tick_cpu_time_p99_ms",
    "vision_time_median_ms",
    "figures",
    "paper",
)


def _quick_run(out: Path) -> str:
    res = CliRunner().invoke(main, ["experiment", "--quick", "--out", str(out), "--seed", "0"])
    assert res.exit_code == 0, (res.output, res.exception)
    return res.output


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory, worker_id: str) -> tuple[Path, dict, str]:
    """One quick run, shared by the pytest-xdist workers (the first one runs it, the others wait)."""
    if worker_id == "master":
        out = tmp_path_factory.mktemp("experiment") / "results"
        output = _quick_run(out)
    else:
        root = tmp_path_factory.getbasetemp().parent
        out = root / "experiment-quick"
        done, failed = root / "experiment-quick.done", root / "experiment-quick.failed"
        try:
            os.close(os.open(root / "experiment-quick.lock", os.O_CREAT | os.O_EXCL))
            owner = True
        except FileExistsError:
            owner = False
        if owner:
            try:
                output = _quick_run(out)
            except BaseException:
                failed.write_text("failed")
                raise
            done.write_text(output)
        else:
            deadline = time.monotonic() + 600
            while not done.exists():
                if failed.exists() or time.monotonic() > deadline:
                    pytest.fail("the quick experiment run (in another worker) failed")
                time.sleep(0.5)
            output = done.read_text()
    results = json.loads((out / "results.json").read_text())
    return out, results, output


def test_prints_the_table_beside_the_paper(run) -> None:
    _, r, output = run
    for text in ("140 of 148", "63 mm", "8 mm", "120 Hz", "stereo error before correction"):
        assert text in output
    assert f"{r['demonstrations_kept']} of 148" in output
    assert f"{r['stereo_error_mean_mm']:.1f} mm" in output


def test_results_json_has_every_figure(run) -> None:
    _, r, _ = run
    missing = [k for k in KEYS if k not in r]
    assert not missing, missing
    for k in KEYS:
        if k.endswith(("_mm", "_px", "_hz", "_s")) and not isinstance(r[k], (list, dict)):
            assert isinstance(r[k], (int, float)) and math.isfinite(r[k]), (k, r[k])
    assert r["quick"] is True and r["seed"] == 0
    assert r["demonstrations_total"] == 148
    assert set(r["step_wall_time_s"]) >= {"teach", "calibration", "camera_endpoints", "reaches"}
    assert r["versions"]["gpdmp"] == gpdmp.__version__


def test_figures_are_computed_not_constant(run) -> None:
    _, r, _ = run
    stereo = np.array(r["stereo_error_per_endpoint_mm"])
    assert len(stereo) == r["camera_endpoints_located"] >= 20
    assert stereo.std() > 0.3  # the bias varies over the workspace
    loo = np.array(r["gp_loo_error_per_demo_mm"])
    assert len(loo) == r["demonstrations_kept"] and loo.std() > 0.1
    cam = r["reach_error_camera_skill_per_target_mm"]
    true = r["reach_error_true_skill_per_target_mm"]
    assert len(cam) == len(true) >= 2 and len(set(np.round(cam, 6))) == len(cam)
    assert r["reach_error_camera_skill_mean_mm"] == pytest.approx(np.mean(cam))
    # the measured stereo error agrees with the geometric prediction of the same rig
    assert r["stereo_error_mean_mm"] == pytest.approx(
        r["stereo_error_geometric_prediction_mean_mm"], abs=5.0
    )
    curve = next(iter(r["learning_curve"].values()))
    assert curve["mean_error_mm"][0] > curve["mean_error_mm"][-1]


def test_figures_are_within_bounds(run) -> None:
    _, r, _ = run
    assert 100 <= r["demonstrations_kept"] <= r["demonstrations_taught"] <= 148
    assert r["gp_loo_mean_error_mm"] < 20.0
    assert r["gp_heldout_mean_error_mm"] < 20.0
    assert r["gp_loo_mean_error_mm"] < r["nearest_loo_mean_error_mm"]
    assert 20.0 < r["stereo_error_mean_mm"] < 150.0
    assert r["calibration_rms_px"] < 0.5
    assert r["calibration_baseline_mm"] == pytest.approx(60.0, abs=1.0)
    # the bias cancellation: the camera-trained skill reaches, the endpoint-trained one
    # misses by about the stereo error
    assert r["reach_error_camera_skill_mean_mm"] < 20.0
    assert r["reach_error_true_skill_mean_mm"] > 20.0
    assert r["reach_error_camera_skill_mean_mm"] < 0.5 * r["reach_error_true_skill_mean_mm"]
    assert r["grasps_camera_skill"] == r["reaches_camera_skill"]
    assert r["moving_target_error_mm"] < 25.0
    assert r["moving_target_travel_mm"] > 30.0 and r["moving_target_goal_changes"] >= 1
    assert r["control_rate_hz"] == 120.0
    assert 0.0 < r["tick_time_median_ms"] <= r["tick_time_p99_ms"] < 1e3


def test_reaches_say_reach_done_and_grasped(run) -> None:
    out, r, _ = run
    records = [*r["reaches"]["camera_skill"], *r["reaches"]["true_skill"], r["moving_target_reach"]]
    for x in records:
        assert "success" not in x
        assert isinstance(x["reach_done"], bool) and isinstance(x["grasped"], bool)
        assert x["grasped"] == (x["reach_done"] and x["ball_held_at_end"])
    for label in ("camera_skill", "true_skill"):
        assert r[f"reaches_done_{label}"] == sum(x["reach_done"] for x in r["reaches"][label])
        assert r[f"grasps_{label}"] == sum(x["grasped"] for x in r["reaches"][label])
        assert f"reach_success_{label}" not in r
    assert r["moving_target_grasped"] == r["moving_target_reach"]["grasped"]
    report = (out / "report.md").read_text()
    assert f"{r['grasps_camera_skill']} of {r['reaches_camera_skill']}" in report


def test_located_endpoints_add_up(run) -> None:
    out, r, _ = run
    assert (
        r["camera_endpoints_seen"] + r["camera_endpoints_not_seen"]
        == r["camera_endpoints_attempted"]
    )
    assert r["camera_endpoints_seen"] == r["camera_endpoints_located"]
    assert (
        r["camera_endpoints_centred"]
        + r["camera_endpoints_at_head_limit"]
        + r["camera_endpoints_between_eyes"]
        == r["camera_endpoints_seen"]
    )
    assert (
        r["camera_endpoints_not_centred"]
        == r["camera_endpoints_seen"] - r["camera_endpoints_centred"]
    )
    assert sum(r["camera_endpoints_by_method"].values()) == r["camera_endpoints_attempted"]
    assert r["camera_endpoints_outer_side"] <= r["camera_endpoints_seen"]
    assert r["demonstrations_kept"] == r["demonstrations_taught"] - r["camera_endpoints_not_seen"]
    assert (
        r["demonstrations_taught"]
        + r["demonstrations_dropped_not_reachable"]
        + r["demonstrations_dropped_not_visible_geometry"]
        == r["demonstrations_total"]
    )
    assert len(r["camera_endpoints_not_seen_m"]) == r["camera_endpoints_not_seen"]
    # every endpoint taught is seen (the paper dropped 8 of 148 here)
    assert r["camera_endpoints_not_seen"] <= 1
    report = (out / "report.md").read_text()
    sentence = (
        f"{r['camera_endpoints_seen']} were seen ({r['camera_endpoints_centred']} centred in the "
        f"right camera, {r['camera_endpoints_at_head_limit']} with the head at the end of its range, "
        f"{r['camera_endpoints_between_eyes']} looked at between the eyes;"
    )
    assert sentence in report
    assert f"**{r['demonstrations_kept']} kept** ({r['demonstrations_taught']} - " in report


def test_calibration_board_tilt_within_its_limit(run) -> None:
    _, r, _ = run
    limit = r["config"]["max_board_tilt_deg"]
    assert 0.5 * limit < r["calibration_board_tilt_max_deg"] <= limit


def test_the_hand_stays_in_front_of_the_plate_when_reaching(run) -> None:
    _, r, _ = run
    ball_radius_mm = 17.5
    records = [*r["reaches"]["camera_skill"], *r["reaches"]["true_skill"], r["moving_target_reach"]]
    for x in records:
        assert x["plate_distance_m"] is None or x["plate_distance_m"] >= x["target_m"][0]
        assert x["hand_behind_plate_max_mm"] <= ball_radius_mm
    assert r["reaches_hand_behind_plate_max_mm"] == max(
        x["hand_behind_plate_max_mm"] for x in records
    )


def test_files_are_written(run) -> None:
    from gpdmp.learning.database import MovementDatabase
    from gpdmp.learning.skill import Skill
    from gpdmp.perception import StereoCalibration

    out, r, _ = run
    for name in FIGURES:
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
    gif = (out / "reach.gif").read_bytes()
    assert gif[:6] in (b"GIF89a", b"GIF87a") and len(gif) > 10_000
    with MovementDatabase.open(out / "demonstrations.db") as db:
        info = db.info()
    assert info.count == r["demonstrations_kept"]
    assert info.n_with_camera_endpoint == r["camera_endpoints_located"]
    assert StereoCalibration.load(out / "calibration.json").rms_px == pytest.approx(
        r["calibration_rms_px"]
    )
    assert Skill.load(out / "skill").query_kind == "endpoint"
    assert Skill.load(out / "skill-camera").query_kind == "camera_endpoint"
    assert json.loads((out / "evaluation.json").read_text())
    assert not list(out.glob("*.tmp"))


def test_report_shows_everything(run) -> None:
    out, r, _ = run
    report = (out / "report.md").read_text()
    for name in (*FIGURES, "reach.gif"):
        assert f"]({name})" in report, name
    for quantity, paper, ours in paper_table_rows(r):
        assert f"| {quantity} | {paper} | {ours} |" in report
    assert f"{r['gp_loo_mean_error_mm']:.2f}" in report


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--seed", "-1"], "--seed"),
        (["--seed", "abc"], "--seed"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    res = CliRunner().invoke(main, ["experiment", "--out", str(tmp_path / "o"), *args])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0]
    assert not (tmp_path / "o").exists()


def test_unwritable_out_dir_exits_2(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    for out in (blocker, blocker / "sub"):
        res = CliRunner().invoke(main, ["experiment", "--quick", "--out", str(out)])
        assert res.exit_code == 2, res.output
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:") and "output folder" in lines[0]
    assert blocker.read_text() == "not a folder"


def test_api_validates_before_working(tmp_path: Path) -> None:
    with pytest.raises(ExperimentError, match="seed"):
        run_experiment(tmp_path / "x", seed=-3)
    with pytest.raises(ExperimentError, match="calibration_views"):
        ExperimentConfig(calibration_views=0)
    assert not (tmp_path / "x").exists()
    assert gpdmp.run_experiment is run_experiment
    assert ExperimentConfig.quick_preset(3).seed == 3 and ExperimentConfig.quick_preset().quick


def test_report_is_rendered_from_the_results_alone(run) -> None:
    from gpdmp.apps.experiment.report import render_report

    out, r, _ = run
    assert render_report(r) == (out / "report.md").read_text()


# ----------------------------------------------------------------------------- stage results


def test_stage_results_are_their_json_fields_in_order() -> None:
    from dataclasses import dataclass, field

    from gpdmp.apps.experiment.common import INTERNAL, StageResult

    @dataclass(frozen=True)
    class Stage(StageResult):
        b_mm: float
        a_count: int
        hidden: object = field(repr=False, metadata=INTERNAL)

    s = Stage(1.5, 2, hidden=object())
    assert list(s.results().items()) == [("b_mm", 1.5), ("a_count", 2)]


def test_report_template_reads_n_a_for_missing_numbers_and_refuses_unknown_fields() -> None:
    from gpdmp.apps.experiment.common import render_template

    text = render_template(
        "{x:.2f} / {y:.1f} / {z} / {w[k]} / {t}", {"x": None, "y": math.nan, "z": None, "w": {"k": 3}},
        {"t": "built"},
    )  # fmt: skip
    assert text == "n/a / n/a / None / 3 / built"
    with pytest.raises(KeyError):
        render_template("{missing:.1f}", {}, {})
