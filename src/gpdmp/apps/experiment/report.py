"""The HOAP-3 experiment's report: the table beside the paper and ``report.md`` from a template.

:data:`REPORT_TEMPLATE` is the report's text with ``str.format`` fields: the entries of
``results.json`` (``{stereo_error_mean_mm:.1f}``, ``{figures[fig2_demonstrations]}``) and
a few texts built here (the tables, lists and either-or sentences). A number that is
missing reads ``n/a``.
"""

from __future__ import annotations

from typing import Any

from gpdmp.apps.experiment.common import _fmt, render_template
from gpdmp.apps.experiment.config import PAPER


def paper_table_rows(r: dict[str, Any]) -> list[tuple[str, str, str]]:
    """The table printed beside the paper: (quantity, paper, gpdmp in simulation)."""
    rows = [
        (
            "demonstrations kept",
            f"{PAPER['demonstrations_kept']} of {PAPER['demonstrations_total']}",
            f"{r['demonstrations_kept']} of {r['demonstrations_total']}",
        ),
        (
            "GP generalization error, leave-one-out",
            "8 mm",
            _fmt(r.get("gp_loo_mean_error_mm"), 1, " mm"),
        ),
        (
            "GP generalization error, held-out",
            "8 mm",
            _fmt(r.get("gp_heldout_mean_error_mm"), 1, " mm"),
        ),
        (
            "stereo error before correction",
            "63 mm",
            _fmt(r.get("stereo_error_mean_mm"), 1, " mm"),
        ),
        (
            "reach error, camera-trained skill",
            "GP + camera noise",
            _fmt(r.get("reach_error_camera_skill_mean_mm"), 1, " mm"),
        ),
        (
            "reach error, endpoint-trained skill",
            "~ stereo error",
            _fmt(r.get("reach_error_true_skill_mean_mm"), 1, " mm"),
        ),
        (
            "reach error, moving target",
            "reached (Fig. 5)",
            _fmt(r.get("moving_target_error_mm"), 1, " mm"),
        ),
        (
            "grasped and returned",
            "yes (Fig. 6)",
            f"{r.get('grasps_camera_skill', 0)} of {r.get('reaches_camera_skill', 0)} static, moving: "
            f"{'yes' if r.get('moving_target_grasped') else 'no'}",
        ),
        ("control rate", "120 Hz", _fmt(r.get("control_rate_hz"), 0, " Hz")),
        (
            "controller time per tick, median/p99",
            "< 8.3 ms",
            f"{_fmt(r.get('tick_time_median_ms'), 3)} / {_fmt(r.get('tick_time_p99_ms'), 3)} ms",
        ),
        (
            "controller CPU time per tick, p99",
            "-",
            _fmt(r.get("tick_cpu_time_p99_ms"), 3, " ms"),
        ),
        (
            "stereo vision per image pair",
            "-",
            _fmt(r.get("vision_time_median_ms"), 1, " ms"),
        ),
        ("camera calibration RMS", "-", _fmt(r.get("calibration_rms_px"), 3, " px")),
    ]
    return rows


def learning_curve_lines(r: dict[str, Any]) -> list[str]:
    """The report's learning-curve section (markdown lines) from the results, or none."""
    if not r.get("learning_curve"):
        return []
    lines = ["### Learning curve (held-out mean error, mm)", ""]
    for order, c in r["learning_curve"].items():
        pairs = ", ".join(
            f"{n}: {_fmt(e, 1)}" for n, e in zip(c["n_demos"], c["mean_error_mm"], strict=True)
        )
        lines.append(f"- {order}: {pairs} (to 8 mm: {c['demos_to_8mm'] or 'never'})")
    if "learning_curve" in r["figures"]:
        lines += ["", f"![learning curve]({r['figures']['learning_curve']})"]
    lines.append("")
    return lines


#: ``report.md``: every ``{field}`` is an entry of ``results.json`` or a text of :func:`_derived`.
REPORT_TEMPLATE = """\
# gpdmp: the paper's experiment in simulation

Run {date_utc}, seed {seed}, {mode} mode, {total_wall_time_s:.0f} s wall time on {machine[cpu_count]} cores ({machine[cpu]}), gpdmp {versions[gpdmp]}.

## Beside the paper

| quantity | paper | gpdmp (simulation) |
|---|---|---|
{paper_table}

## Demonstrations (Fig. 2)

{demonstrations_total} targets on the plate layout; {demonstrations_taught} taught ({demonstrations_dropped_not_reachable} out of the arm's reach, {demonstrations_dropped_not_visible_geometry} outside the cameras' view); of the {camera_endpoints_attempted} whose ball the cameras looked for, {camera_endpoints_seen} were seen ({camera_endpoints_centred} centred in the right camera, {camera_endpoints_at_head_limit} with the head at the end of its range, {camera_endpoints_between_eyes} looked at between the eyes; {camera_endpoints_outer_side} of them with the ball on the hand's outer side, where the palm hid it between the jaws) and {camera_endpoints_not_seen} were not seen and were removed: **{demonstrations_kept} kept** ({demonstrations_taught} - {camera_endpoints_not_seen}; the paper: 140 of 148). Mean duration {demonstration_duration_mean_s:.2f} s. How the endpoints were located: {located_by_method}. Not seen (endpoint, m): {not_seen_points}.

The plate stands upright in front of the robot at the teacher's four distances, its 7 x 7 marks on its face; {demonstrations_hand_through_plate} of the {demonstrations_taught} taught hand paths pass behind its face on the way to their mark (deepest {demonstrations_hand_through_plate_max_mm:.1f} mm).

![Fig. 2]({figures[fig2_demonstrations]})

## Camera calibration

{calibration_opening}{calibration_rms_px:.3f} px, left fx {calibration_left_fx_px:.2f} px (true {calibration_true_fx_px:.2f}), baseline {calibration_baseline_mm:.2f} mm (true 60). Saved as `calibration.json`.

## Stereo error before correction (Fig. 7)

The believed rig: the paper's camera mounting (Fig. 3, without the eyes' forward offset), head encoder offsets {vision_error_model[head_offset_deg]} degrees, the calibrated intrinsics. Ball in the hand at {camera_endpoints_located} final postures, located with the cameras: mean **{stereo_error_mean_mm:.1f} mm** (median {stereo_error_median_mm:.1f}, max {stereo_error_max_mm:.1f}; the paper: 63 mm), mean offset {stereo_offset_rounded_mm} mm; the geometric prediction (`measure_bias`) is {stereo_error_geometric_prediction_mean_mm:.1f} mm.

![Fig. 7]({figures[fig7_camera_shift]})

## Generalization error (paper: 8 mm)

Skill learned on {demonstrations_kept} true endpoints (`skill/`); reaching error of the generated movement (forward kinematics of the DMP's end) in mm, {heldout_targets} held-out targets:

| method | LOO mean | LOO median | LOO max | held-out mean | held-out median | held-out max |
|---|---|---|---|---|---|---|
{method_rows}

Camera-trained skill (`skill-camera/`, {camera_skill_demonstrations} demonstrations, learned on the camera-seen endpoints), leave-one-out against the TRUE endpoints: mean {gp_camera_skill_loo_mean_error_mm:.2f} mm, median {gp_camera_skill_loo_median_error_mm:.2f}, max {gp_camera_skill_loo_max_error_mm:.2f} mm.

![Fig. 4]({figures[fig4_workspace]})

{learning_curve_section}## Reaching in the simulator, vision in the loop

Rendered 320 x 240 stereo images, the believed (imperfect) rig, vision every {config[vision_every_ticks]} ticks ({vision_rate_hz:.0f} Hz), control at {control_rate_hz:.0f} Hz. Each reach: search, servo, estimate, reach, grasp, return. The targets are held-out points whose ball stays whole in both images and lies, both where it is and where the biased cameras see it, inside both skills' workspaces; the endpoint-trained skill may extrapolate (a filtered estimate near the workspace's edge is answered, not refused), so that its miss is measured.

| target (m) | camera-trained skill: error (mm) | grasped | endpoint-trained skill: error (mm) | grasped |
|---|---|---|---|---|
{reach_rows}
| **mean** | **{reach_error_camera_skill_mean_mm:.1f}** | {grasps_camera_skill} of {reaches_camera_skill} | **{reach_error_true_skill_mean_mm:.1f}** | {grasps_true_skill} of {reaches_true_skill} |

### Moving target (Fig. 5)

The ball moves {moving_target_travel_mm:.0f} mm in {moving_target_time_s} s during the reach: final error **{moving_target_error_mm:.1f} mm**, {moving_target_goal_changes} goal changes, grasped: {moving_target_grasped_text}. The GIF shows this reach.

![Fig. 5]({figures[fig5_moving_target]})

![reach](reach.gif)

### Per-tick time

Over {control_ticks} control ticks of every reach (the controller's own work: robot reads and commands, filter, skill queries, DMP step; without the vision and the physics):

| | median | p99 | max |
|---|---|---|---|
| controller, wall clock (ms) | {tick_time_median_ms:.3f} | {tick_time_p99_ms:.3f} | {tick_time_max_ms:.3f} |
| controller, CPU time (ms) | {tick_cpu_time_median_ms:.3f} | {tick_cpu_time_p99_ms:.3f} | |
| stereo vision: render + detect + triangulate (ms) | {vision_time_median_ms:.1f} | {vision_time_p99_ms:.1f} | |

Tick budget at 120 Hz: {tick_budget_ms:.2f} ms.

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


def method_rows(r: dict[str, Any]) -> str:
    """The methods' table: LOO and held-out mean, median, max error (mm) of each method."""
    return "\n".join(
        f"| {label} | "
        + " | ".join(
            _fmt(r.get(f"{name}_{p}_{s}_error_mm"), 2)
            for p in ("loo", "heldout")
            for s in ("mean", "median", "max")
        )
        + " |"
        for name, label in r["methods"].items()
    )


def run_facts(r: dict[str, Any]) -> dict[str, str]:
    """The report's texts about the run itself: its mode, step times, files and versions."""
    return {
        "mode": "quick" if r["quick"] else "full",
        "step_rows": "\n".join(f"| {k} | {v:.1f} |" for k, v in r["step_wall_time_s"].items()),
        "file_lines": "\n".join(f"- `{v}`" for v in r["files"].values()),
        "versions_text": ", ".join(f"{k} {x}" for k, x in r["versions"].items()),
    }


def _derived(r: dict[str, Any]) -> dict[str, str]:
    """The report's texts that are built, not looked up: tables, lists, either-or sentences."""
    cal_opening = (
        f"{r['calibration_views']} rendered chessboard pairs, tilts up to "
        f"{_fmt(r.get('calibration_board_tilt_max_deg'), 0)} degrees (the paper: about 45): RMS "
        if r.get("calibration_source") != "given"
        else f"The given calibration ({r['calibration_views']} chessboard pairs): RMS "
    )
    not_seen = ", ".join(
        "({:.3f}, {:.3f}, {:.3f})".format(*p) for p in r["camera_endpoints_not_seen_m"]
    )
    reach_rows = "\n".join(
        f"| ({t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}) | {_fmt(a['final_error_mm'])} | "
        f"{_yes(a['grasped'])} | {_fmt(b['final_error_mm'])} | {_yes(b['grasped'])} |"
        for t, a, b in zip(
            r["reach_targets_m"], r["reaches"]["camera_skill"], r["reaches"]["true_skill"],
            strict=True,
        )
    )  # fmt: skip
    lc = learning_curve_lines(r)
    return {
        **run_facts(r),
        "paper_table": "\n".join(f"| {a} | {b} | {c} |" for a, b, c in paper_table_rows(r)),
        "located_by_method": ", ".join(
            f"{k}: {v}" for k, v in r["camera_endpoints_by_method"].items()
        ),
        "not_seen_points": not_seen or "none",
        "calibration_opening": cal_opening,
        "stereo_offset_rounded_mm": str([round(v, 1) for v in r["stereo_offset_mean_mm"]]),
        "method_rows": method_rows(r),
        "learning_curve_section": "\n".join(lc) + "\n" if lc else "",
        "reach_rows": reach_rows,
        "moving_target_grasped_text": _yes(r["moving_target_grasped"]),
    }


def render_report(r: dict[str, Any]) -> str:
    """``report.md`` from the (JSON-ready) results: :data:`REPORT_TEMPLATE` filled."""
    return render_template(REPORT_TEMPLATE, r, _derived(r))
