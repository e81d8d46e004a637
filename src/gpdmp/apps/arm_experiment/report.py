"""The arm experiment's report: its summary table and ``report.md`` from a template.

:data:`REPORT_TEMPLATE` is the report's text with ``str.format`` fields: the entries of
``results.json`` and a few texts built here (tables, lists); a missing number reads
``n/a``.
"""

from __future__ import annotations

from typing import Any

from gpdmp.apps.experiment.common import _fmt, render_template
from gpdmp.apps.experiment.report import learning_curve_lines, method_rows, run_facts


def _mm3(r: dict[str, Any], key: str) -> str:
    """``mean / median / max mm`` of ``key_{mean,median,max}_...``."""
    parts = [_fmt(r.get(key.format(s)), 2) for s in ("mean", "median", "max")]
    return " / ".join(parts) + " mm"


def arm_table_rows(r: dict[str, Any]) -> list[tuple[str, str]]:
    """The summary table (quantity, gpdmp for this arm), like the HOAP-3's beside the paper."""
    best = r.get("best_method")
    best_label = r.get("methods", {}).get(best, best) if best else None
    rows = [
        (
            "demonstrations kept",
            f"{r['demonstrations_kept']} of {r['demonstrations_total']}",
        ),
        ("GP error, leave-one-out (mean/median/max)", _mm3(r, "gp_loo_{}_error_mm")),
        ("GP error, held-out (mean/median/max)", _mm3(r, "gp_heldout_{}_error_mm")),
    ]
    if best:
        rows += [
            (
                f"best method, held-out: {best_label}",
                _mm3(r, f"{best}_heldout_{{}}_error_mm"),
            ),
            (f"best method, leave-one-out: {best}", _mm3(r, f"{best}_loo_{{}}_error_mm")),
        ]
    rows += [
        (
            "imperfect kinematic model, hand error",
            _fmt(r.get("imperfect_model_hand_error_mean_mm"), 1, " mm"),
        ),
        (
            "GP + refinement through the imperfect model, held-out",
            _fmt(r.get("gp_refined_heldout_mean_error_mm"), 2, " mm"),
        ),
        (
            "locally weighted regression, held-out",
            _fmt(r.get("lwr_heldout_mean_error_mm"), 2, " mm"),
        ),
        (
            "nearest demonstration, held-out",
            _fmt(r.get("nearest_heldout_mean_error_mm"), 2, " mm"),
        ),
        ("camera calibration RMS", _fmt(r.get("calibration_rms_px"), 3, " px")),
        ("hand-eye calibration RMS", _fmt(r.get("calibration_hand_eye_rms_mm"), 2, " mm")),
        (
            "triangulation error, calibrated pair (mean/max)",
            f"{_fmt(r.get('triangulation_error_mean_mm'), 2)} / "
            f"{_fmt(r.get('triangulation_error_max_mm'), 2)} mm",
        ),
        (
            "camera-seen endpoints vs true (mean/max)",
            f"{_fmt(r.get('stereo_error_mean_mm'), 2)} / {_fmt(r.get('stereo_error_max_mm'), 2)} mm",
        ),
        (
            "reach error, camera-trained skill",
            _fmt(r.get("reach_error_camera_skill_mean_mm"), 1, " mm"),
        ),
        (
            "reach error, endpoint-trained skill",
            _fmt(r.get("reach_error_true_skill_mean_mm"), 1, " mm"),
        ),
        (
            "reach error, moving target",
            _fmt(r.get("moving_target_error_mm"), 1, " mm"),
        ),
        (
            "grasped and returned",
            f"{r.get('grasps_camera_skill', 0)} + {r.get('grasps_true_skill', 0)} of "
            f"{r.get('reaches_camera_skill', 0)} + {r.get('reaches_true_skill', 0)} static, "
            f"moving: {'yes' if r.get('moving_target_grasped') else 'no'}",
        ),
        ("control rate", _fmt(r.get("control_rate_hz"), 0, " Hz")),
        (
            "controller time per tick, median/p99",
            f"{_fmt(r.get('tick_time_median_ms'), 3)} / {_fmt(r.get('tick_time_p99_ms'), 3)} ms",
        ),
        ("controller CPU time per tick, p99", _fmt(r.get("tick_cpu_time_p99_ms"), 3, " ms")),
        ("stereo vision per image pair", _fmt(r.get("vision_time_median_ms"), 1, " ms")),
    ]
    return rows


#: ``report.md``: every ``{field}`` is an entry of ``results.json`` or a text of :func:`_derived`.
REPORT_TEMPLATE = """\
# gpdmp: the experiment for the arm '{robot}' in simulation

Run {date_utc}, seed {seed}, {mode} mode, {total_wall_time_s:.0f} s wall time on {machine[cpu_count]} cores ({machine[cpu]}), gpdmp {versions[gpdmp]}. The arm: {n_joints} joints ({joint_names_text}), description hash `{description_hash_short}`.

## Summary

| quantity | gpdmp ({robot}) |
|---|---|
{summary_table}

## Demonstrations

The synthetic kinesthetic teacher (`gpdmp.teach.arm`, realistic defaults) placed {demonstrations_total} targets in the arm's workspace and demonstrated {demonstrations_taught} (dropped: {dropped_text}); mean duration {demonstration_duration_mean_s:.2f} s. Of the {camera_endpoints_attempted} endpoints the fixed pair looked for, {camera_endpoints_located} were seen and {camera_endpoints_not_seen} were not and were removed: **{demonstrations_kept} kept**.

![demonstrations]({figures[demonstrations]})

## The fixed stereo pair

Aimed at the centre of the demonstrated endpoints ({cameras_see_endpoints} of {demonstrations_taught} in both true views). Calibrated in the simulator (chessboards, then the ball on the tool): stereo RMS {calibration_rms_px:.3f} px, left fx {calibration_left_fx_px:.2f} px (true {calibration_true_fx_px:.2f}), baseline {calibration_baseline_mm:.2f} mm (true {calibration_true_baseline_mm:.1f}), hand-eye RMS {calibration_hand_eye_rms_mm:.2f} mm; the left camera is off by {calibration_left_position_error_mm:.1f} mm and {calibration_left_rotation_error_deg:.2f} deg. Saved as `calibration.json`.

Triangulation error of the calibrated pair, the ball alone at {triangulation_points_seen} of {triangulation_points} demonstrated endpoints: mean {triangulation_error_mean_mm:.2f} mm, max {triangulation_error_max_mm:.2f} mm. Camera-seen endpoints (the ball in the hand, partly hidden by the jaws) against the true ones: mean **{stereo_error_mean_mm:.2f} mm** (median {stereo_error_median_mm:.2f}, max {stereo_error_max_mm:.2f}), mean offset {stereo_offset_rounded_mm} mm.

![camera shift]({figures[camera_shift]})

## Generalization error

Skill learned on {demonstrations_kept} true endpoints (`skill/`, GP options {gp_options}); reaching error of the generated movement (the true arm's forward kinematics of the DMP's end) in mm, {heldout_targets} held-out targets demonstrated by the same teacher. The methods that use a kinematic model get an imperfect model of the arm (`imperfect_model(arm, {imperfect_model_seed})`, hand error {imperfect_model_hand_error_mean_mm:.1f} mm over random postures); the true arm scores them. Best method: **{best_method_label}**.

| method | LOO mean | LOO median | LOO max | held-out mean | held-out median | held-out max |
|---|---|---|---|---|---|---|
{method_rows}

Camera-trained skill (`skill-camera/`, {camera_skill_demonstrations} demonstrations learned on the camera-seen endpoints), leave-one-out against the TRUE endpoints: mean {gp_camera_skill_loo_mean_error_mm:.2f} mm, median {gp_camera_skill_loo_median_error_mm:.2f}, max {gp_camera_skill_loo_max_error_mm:.2f} mm.

![workspace]({figures[workspace]})

{learning_curve_section}## Reaching in the simulator, the fixed pair in the loop

The controller (`gpdmp.ReachController`, no head: it starts in ESTIMATE) with the calibrated pair's rendered images every {config[vision_every_ticks]} ticks ({vision_rate_hz:.0f} Hz), control at {control_rate_hz:.0f} Hz; each reach: estimate, check, reach, grasp, return. Targets: held-out points inside both skills' workspaces and in both views (the inner half of them); the error is the hand's distance to the true ball at the end of the reach. The ball may be lost for {config[lost_timeout_s]} s (the arm can hide it from the fixed pair).

| target (m) | camera-trained skill: error (mm) | grasped | endpoint-trained skill: error (mm) | grasped |
|---|---|---|---|---|
{reach_rows}
| **mean** | **{reach_error_camera_skill_mean_mm:.1f}** | {grasps_camera_skill} of {reaches_camera_skill} | **{reach_error_true_skill_mean_mm:.1f}** | {grasps_true_skill} of {reaches_true_skill} |

### Moving target

The ball moves {moving_target_travel_mm:.0f} mm in {moving_target_time_s} s during the reach (camera-trained skill): final error **{moving_target_error_mm:.1f} mm**, {moving_target_goal_changes} goal changes, grasped: {moving_target_grasped_text}. The GIF shows this reach.

![moving target]({figures[moving_target]})

![reach](reach.gif)

### Per-tick time

Over {control_ticks} control ticks of every reach (the controller's own work, without the vision and the physics):

| | median | p99 | max |
|---|---|---|---|
| controller, wall clock (ms) | {tick_time_median_ms:.3f} | {tick_time_p99_ms:.3f} | {tick_time_max_ms:.3f} |
| controller, CPU time (ms) | {tick_cpu_time_median_ms:.3f} | {tick_cpu_time_p99_ms:.3f} | |
| stereo vision: render + detect + triangulate (ms) | {vision_time_median_ms:.1f} | {vision_time_p99_ms:.1f} | |

Tick budget at {control_rate_hz:.0f} Hz: {tick_budget_ms:.2f} ms.

## Wall time of each step (s)

| step | s |
|---|---|
{step_rows}
| **total** | **{total_wall_time_s:.1f}** |

## Files

{file_lines}
- `results.json`, `report.md`

Versions: {versions_text}.
"""


def _yes(v: Any) -> str:
    return "yes" if v else "no"


def _reach_rows(r: dict[str, Any]) -> str:
    """One row per static target: both skills' errors (the endpoint-trained may reach fewer)."""
    true_rows = r["reaches"]["true_skill"]
    rows = []
    for i, (t, a) in enumerate(
        zip(r["reach_targets_m"], r["reaches"]["camera_skill"], strict=True)
    ):
        b = true_rows[i] if i < len(true_rows) else None
        other = "- | - |" if b is None else f"{_fmt(b['final_error_mm'])} | {_yes(b['grasped'])} |"
        rows.append(
            f"| ({t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}) | {_fmt(a['final_error_mm'])} | "
            f"{_yes(a['grasped'])} | " + other
        )
    return "\n".join(rows)


def _derived(r: dict[str, Any]) -> dict[str, str]:
    """The report's texts that are built, not looked up: tables, lists, names."""
    lc = learning_curve_lines(r)
    return {
        **run_facts(r),
        "joint_names_text": ", ".join(r["joint_names"]),
        "description_hash_short": str(r["description_hash"])[:16],
        "summary_table": "\n".join(f"| {a} | {b} |" for a, b in arm_table_rows(r)),
        "dropped_text": ", ".join(f"{k}: {v}" for k, v in r["demonstrations_dropped"].items())
        or "none",
        "stereo_offset_rounded_mm": str([round(v, 2) for v in r["stereo_offset_mean_mm"]]),
        "best_method_label": str(r["methods"].get(r["best_method"], r["best_method"])),
        "method_rows": method_rows(r),
        "learning_curve_section": "\n".join(lc) + "\n" if lc else "",
        "reach_rows": _reach_rows(r),
        "moving_target_grasped_text": _yes(r["moving_target_grasped"]),
    }


def render_report(r: dict[str, Any]) -> str:
    """``report.md`` from the (JSON-ready) results: :data:`REPORT_TEMPLATE` filled."""
    return render_template(REPORT_TEMPLATE, r, _derived(r))
