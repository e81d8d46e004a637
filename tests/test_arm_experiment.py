"""The experiment for any arm (`gpdmp experiment --robot`, :mod:`gpdmp.apps.arm_experiment`)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from gpdmp.apps.arm_experiment import (
    ArmExperimentConfig,
    arm_table_rows,
    run_arm_experiment,
)
from gpdmp.apps.cli import main
from gpdmp.errors import ExperimentError, GpdmpError
from gpdmp.robot.arm import load_arm

os.environ.setdefault("MUJOCO_GL", "egl")


# ----------------------------------------------------------------------------- bad settings

# the quick Panda run is a module fixture: keep the module on one xdist worker
pytestmark = pytest.mark.xdist_group("arm_experiment")


def test_out_dir_that_is_a_file_is_an_experiment_error(tmp_path: Path) -> None:
    f = tmp_path / "results"
    f.write_text("not a folder")
    with pytest.raises(ExperimentError, match="not a folder"):
        run_arm_experiment(load_arm("panda"), f, quick=True, progress=False)
    assert f.read_text() == "not a folder"


def test_out_dir_below_a_file_is_an_experiment_error(tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ExperimentError, match="cannot write"):
        run_arm_experiment(load_arm("panda"), f / "sub", quick=True, progress=False)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"n_heldout": 0}, "n_heldout"),
        ({"calibration_views": 3}, "calibration_views"),
        ({"true_skill_targets": -1}, "true_skill_targets"),
        ({"locate_move_time_s": 0.0}, "locate_move_time_s"),
        ({"moving_distance_m": 0.5}, "moving_distance_m"),
    ],
)
def test_bad_settings_are_experiment_errors(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ExperimentError, match=match):
        ArmExperimentConfig(**kwargs)


def test_bad_seed_and_hoap3_are_refused_before_any_work(tmp_path: Path) -> None:
    out = tmp_path / "never"
    with pytest.raises(ExperimentError, match="seed"):
        run_arm_experiment(load_arm("panda"), out, seed=-2, progress=False)
    with pytest.raises(ExperimentError, match="HOAP-3 has its own experiment"):
        run_arm_experiment(load_arm("hoap3"), out, progress=False)
    assert not out.exists()
    assert issubclass(ExperimentError, GpdmpError)


def _one_error_line(result: Any) -> str:
    assert result.exit_code == 2, result.output
    text = result.output.strip()
    assert "Traceback" not in text
    assert len(text.splitlines()) == 1, text
    return text


def test_cli_bad_out_dir_exits_2_with_one_line(tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    line = _one_error_line(
        CliRunner().invoke(
            main, ["experiment", "--robot", "panda", "--quick", "--no-progress", "--out", str(f)]
        )
    )
    assert "error" in line.lower()
    assert f.read_text() == "x"


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--tip", "tcp"], "--tip needs --robot"),
        (["--robot", "no-such-arm.urdf"], "no-such-arm"),
        (["--robot", "panda", "--tip", "no_such_site"], "no_such_site"),
        (["--robot", "panda", "--seed", "-1"], "--seed"),
    ],
)
def test_cli_bad_robot_options_exit_2(tmp_path: Path, args: list[str], match: str) -> None:
    out = tmp_path / "out"
    line = _one_error_line(
        CliRunner().invoke(main, ["experiment", "--no-progress", "--out", str(out), *args])
    )
    assert match in line
    assert not out.exists()


# ----------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def quick_panda(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Path]:
    """`gpdmp experiment --robot panda --quick --out DIR`, once for the module."""
    out = tmp_path_factory.mktemp("panda-quick") / "results"
    result = CliRunner().invoke(
        main, ["experiment", "--robot", "panda", "--quick", "--no-progress", "--out", str(out)]
    )
    return result, out


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@pytest.mark.slow
def test_cli_quick_panda_runs_and_prints_the_table(quick_panda: tuple[Any, Path]) -> None:
    result, out = quick_panda
    assert result.exit_code == 0, result.output
    assert "panda" in result.output
    for quantity in ("demonstrations kept", "GP error, held-out", "reach error, moving target"):
        assert quantity in result.output
    for name in ("results.json", "report.md", "evaluation.json", "calibration.json",
                 "demonstrations.db", "reach.gif", "demonstrations.png", "workspace.png",
                 "camera_shift.png", "moving_target.png"):  # fmt: skip
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert (out / "skill").is_dir() and (out / "skill-camera").is_dir()
    assert (out / "reach.gif").read_bytes()[:6] in (b"GIF87a", b"GIF89a")


@pytest.mark.slow
def test_quick_panda_results_are_plausible(quick_panda: tuple[Any, Path]) -> None:
    result, out = quick_panda
    assert result.exit_code == 0, result.output
    r = json.loads((out / "results.json").read_text())
    assert r["robot"] == "panda" and r["n_joints"] == 7 and r["quick"] is True
    assert r["joint_names"] == [f"panda_joint{i}" for i in range(1, 8)]
    # demonstrations: most kept, the lost ones are the endpoints the pair did not see
    assert 0.8 * r["demonstrations_total"] <= r["demonstrations_kept"] <= r["demonstrations_total"]
    assert r["demonstrations_kept"] == r["demonstrations_taught"] - r["camera_endpoints_not_seen"]
    for key in ("gp_loo_mean_error_mm", "gp_heldout_mean_error_mm", "gp_heldout_max_error_mm",
                "calibration_rms_px", "calibration_hand_eye_rms_mm", "stereo_error_mean_mm",
                "triangulation_error_mean_mm", "reach_error_camera_skill_mean_mm",
                "reach_error_true_skill_mean_mm", "moving_target_error_mm",
                "tick_time_median_ms", "tick_cpu_time_p99_ms", "vision_time_median_ms",
                "gp_camera_skill_loo_mean_error_mm", "imperfect_model_hand_error_mean_mm",
                "total_wall_time_s"):  # fmt: skip
        assert _finite(r[key]) and r[key] >= 0.0, key
    # the pure GP, the paper's method, with the realistic teacher
    assert r["gp_heldout_mean_error_mm"] < 15.0
    assert r["gp_loo_median_error_mm"] < 15.0
    # the best method, with a kinematic model that is not the scoring one
    best = r["best_method"]
    assert best in r["methods"] and best != "gp"
    assert r[f"{best}_heldout_mean_error_mm"] < 3.0
    assert r["gp_calibrated_heldout_mean_error_mm"] < 3.0
    assert r["imperfect_model_hand_error_mean_mm"] > 3.0  # the model really is imperfect
    for name in ("gp", "gp_refined", "gp_calibrated", "gp_canonical", "nearest", "lwr"):
        assert name in r["methods"], name
    # the fixed pair, calibrated in the simulator
    assert r["calibration_rms_px"] < 1.0
    assert r["triangulation_error_mean_mm"] < 10.0
    assert r["stereo_error_mean_mm"] < 15.0
    # reaching with the vision in the loop, grasped
    assert r["reaches_camera_skill"] >= 2 and r["reaches_true_skill"] >= 1
    reaches = [*r["reaches"]["camera_skill"], *r["reaches"]["true_skill"], r["moving_target_reach"]]
    for x in reaches:
        assert x["reason"] == "done" and x["grasped"], x
        assert _finite(x["final_error_mm"]) and x["final_error_mm"] < 15.0, x
    assert r["moving_target_grasped"] and r["moving_target_goal_changes"] >= 1
    assert r["moving_target_travel_mm"] > 0.0
    assert r["control_rate_hz"] == 120.0 and r["control_ticks"] > 100
    # the report is generated from the results
    report = (out / "report.md").read_text()
    assert f"{r['gp_heldout_mean_error_mm']:.2f}" in report
    assert f"**{r['demonstrations_kept']} kept**" in report
    rows = dict(arm_table_rows(r))
    assert (
        rows["demonstrations kept"] == f"{r['demonstrations_kept']} of {r['demonstrations_total']}"
    )
    assert set(r["files"]) >= {"database", "calibration", "skill", "skill_camera", "gif"}


@pytest.mark.slow
def test_quick_panda_report_is_rendered_from_the_results_alone(
    quick_panda: tuple[Any, Path],
) -> None:
    from gpdmp.apps.arm_experiment.report import render_report

    result, out = quick_panda
    assert result.exit_code == 0, result.output
    r = json.loads((out / "results.json").read_text())
    assert render_report(r) == (out / "report.md").read_text()
