"""The HOAP-3 experiment's stages: teach, calibrate, locate, evaluate, learn, reach, draw.

Each stage is a function that takes what it needs and returns a dataclass
(:class:`~gpdmp.apps.experiment.common.StageResult`) whose fields are its entries of
``results.json``, in order, beside the internal objects the next stages use (the
demonstrations, the rig, the skills, the logs). :func:`gpdmp.apps.experiment.run._run`
composes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.apps.experiment.common import (
    INTERNAL,
    CameraSkill,
    FigureInputs,
    Reaches,
    StageResult,
    StereoShift,
    TickTiming,
    _Steps,
    camera_skill_loo,
    curve_entries,
    draw_figures,
    keep_seen,
    method_entries,
    moving_start_s,
    reach_record,
    save_evaluation,
    static_reaches,
    store_demonstrations,
)
from gpdmp.apps.experiment.config import ExperimentConfig
from gpdmp.apps.experiment.locate import _FAR_AWAY_M, _locate_endpoints, _through_plate_mm
from gpdmp.apps.experiment.targets import (
    _behind_plate_mm,
    _candidate_targets,
    _choose_targets,
    _Extrapolating,
    _reach,
)
from gpdmp.errors import ExperimentError

# ----------------------------------------------------------------------------- teach


@dataclass(frozen=True, eq=False)
class Taught(StageResult):
    """The paper's demonstration set, taught and stored in ``demonstrations.db``."""

    demonstrations_total: int
    demonstrations_taught: int
    teacher: dict[str, Any]
    demonstrations_dropped_not_reachable: int
    demonstrations_dropped_not_visible_geometry: int
    demonstration_duration_mean_s: float
    demonstrations_hand_through_plate: int
    demonstrations_hand_through_plate_max_mm: float
    teaching: Any = field(repr=False, metadata=INTERNAL)
    demos: list[Any] = field(repr=False, metadata=INTERNAL)


def teach(cfg: ExperimentConfig, db_path: Path, steps: _Steps) -> Taught:
    """Teach the paper's plate layout (:func:`gpdmp.teach.hoap3.teach_paper_set`) into ``db_path``."""
    from gpdmp.teach.hoap3 import target_layout, teach_paper_set

    n_targets = len(target_layout())
    with steps.step("teach", "teaching the demonstrations", None) as update:

        def progress(done: int, total: int) -> None:
            # the bar counts the demonstrations taught (the visible, reachable targets)
            update(done, total, f"teaching {total} demonstrations ({n_targets} targets)")

        teaching = teach_paper_set(seed=cfg.seed, progress=progress)
        demos = store_demonstrations(db_path, teaching.demonstrations)
    reasons = [d.reason for d in teaching.dropped]
    # the hand paths against the upright plate at each demonstration's placement
    depth = _through_plate_mm(demos)
    return Taught(
        demonstrations_total=len(teaching.layout),
        demonstrations_taught=len(teaching.demonstrations),
        teacher=teaching.config.to_dict(),
        demonstrations_dropped_not_reachable=sum("reach" in x for x in reasons),
        demonstrations_dropped_not_visible_geometry=sum("visible" in x for x in reasons),
        demonstration_duration_mean_s=float(np.mean([d.duration for d in demos])),
        demonstrations_hand_through_plate=int(np.count_nonzero(depth > 0.0)),
        demonstrations_hand_through_plate_max_mm=float(depth.max()) if depth.size else 0.0,
        teaching=teaching,
        demos=demos,
    )


# ----------------------------------------------------------------------------- calibrate


@dataclass(frozen=True, eq=False)
class Calibrated(StageResult):
    """The stereo calibration (rendered chessboards or the user's), saved as ``calibration.json``."""

    calibration_source: str
    calibration_views: int
    calibration_rms_px: float
    calibration_left_fx_px: float
    calibration_true_fx_px: float
    calibration_baseline_mm: float
    calibration_board_tilt_max_deg: float | None
    calibration: Any = field(repr=False, metadata=INTERNAL)


def calibrate(
    cfg: ExperimentConfig,
    scene_kwargs: dict[str, Any],
    path: Path,
    steps: _Steps,
    given: Any | None = None,
) -> Calibrated:
    """Calibrate the head cameras on rendered chessboards, or keep the ``given`` calibration."""
    from gpdmp.robot.hoap3 import HOAP3

    if given is None:
        with steps.step(
            "calibration", "calibrating the cameras (chessboards)", cfg.calibration_views
        ) as update:
            cal, tilts = _calibrate(cfg, scene_kwargs, path, update)
        source = "rendered chessboards"
    else:  # the user's calibration (gpdmp calibrate), kept beside the results
        cal, tilts = given, []
        cal.save(path)
        source = "given"
    true_cam = HOAP3().camera
    return Calibrated(
        calibration_source=source,
        calibration_views=int(cal.n_pairs),
        calibration_rms_px=float(cal.rms_px),
        calibration_left_fx_px=float(cal.left.intrinsics.fx),
        calibration_true_fx_px=float(true_cam.camera_matrix()[0, 0]),
        calibration_baseline_mm=float(cal.baseline_m * 1e3),
        calibration_board_tilt_max_deg=float(max(tilts)) if tilts else None,
        calibration=cal,
    )


def _calibrate(cfg: ExperimentConfig, scene_kwargs: dict[str, Any], path: Path,
               update: Any) -> tuple[Any, list[float]]:  # fmt: skip
    """Render the chessboard pairs, calibrate and save; the calibration and the board tilts (deg)."""
    from gpdmp.perception import Chessboard, StereoRig, calibrate_stereo, chessboard_poses
    from gpdmp.perception.active import board_tilt_deg
    from gpdmp.sim import MujocoRobot, SceneConfig

    # the chessboard is shown where the plate would stand: no plate while calibrating
    scene = SceneConfig.paper(antialias_samples=4, plate_distance_m=None, **scene_kwargs)
    sim = MujocoRobot(scene=scene)
    try:
        sim.set_ball(_FAR_AWAY_M)
        sim.set_head_joints([0.0, -0.3])
        spec = sim.scene.chessboard
        board = Chessboard(*spec.inner_corners, spec.square_m)
        poses = chessboard_poses(
            StereoRig.perfect(sim.kinematics),
            sim.read_head(),
            board,
            cfg.calibration_views,
            max_tilt_deg=cfg.max_board_tilt_deg,
            seed=cfg.seed,
        )
        lefts, rights = [], []
        for i, pose in enumerate(poses):
            sim.pose_chessboard(pose)
            left, right = sim.grab_images()
            lefts.append(left)
            rights.append(right)
            update(i + 1, len(poses))
        sim.hide_chessboard()
        eyes = 0.5 * (sim.camera_pose("left")[:3, 3] + sim.camera_pose("right")[:3, 3])
    finally:
        sim.close()
    cal = calibrate_stereo(
        lefts, rights, board, names=[f"view {i}" for i in range(len(lefts))], subpix_window=(4, 4)
    )
    cal.save(path)
    # tilt: angle between the board's normal and its line of sight to the eyes
    return cal, [board_tilt_deg(p, eyes) for p in poses]


# ----------------------------------------------------------------------------- the believed rig


@dataclass(frozen=True, eq=False)
class BelievedRig(StageResult):
    """The rig the robot believes in: the paper's imperfect cameras, calibrated intrinsics."""

    vision_error_model: dict[str, Any]
    rig: Any = field(repr=False, metadata=INTERNAL)


def believed_rig(calibration: Any, kinematics: Any) -> BelievedRig:
    """The paper's camera mounting (Fig. 3) and head encoder offsets with ``calibration``."""
    from gpdmp.perception import VisionErrorModel

    error_model = VisionErrorModel(calibration=calibration)
    return BelievedRig(
        vision_error_model={
            "mounting": error_model.mounting,
            "head_offset_deg": [round(math.degrees(v), 3) for v in error_model.head_offset_rad],
            "calibrated_intrinsics": True,
        },
        rig=error_model.rig(kinematics),
    )


# ----------------------------------------------------------------------------- locate


@dataclass(frozen=True, eq=False)
class Located(StageResult):
    """The camera-seen endpoints (Fig. 7); the demonstrations whose ball was not seen removed."""

    camera_endpoints_attempted: int
    camera_endpoints_located: int
    camera_endpoints_not_seen: int
    camera_endpoints_not_centred: int
    camera_endpoints_seen: int
    camera_endpoints_centred: int
    camera_endpoints_at_head_limit: int
    camera_endpoints_between_eyes: int
    camera_endpoints_outer_side: int
    camera_endpoints_by_method: dict[str, int]
    camera_endpoints_not_seen_m: list[np.ndarray]
    demonstrations_kept: int
    stereo_error_mean_mm: float
    stereo_error_median_mm: float
    stereo_error_max_mm: float
    stereo_error_min_mm: float
    stereo_offset_mean_mm: list[float]
    stereo_error_geometric_prediction_mean_mm: float
    stereo_error_per_endpoint_mm: list[float]
    demos: list[Any] = field(repr=False, metadata=INTERNAL)
    shift: StereoShift = field(repr=False, metadata=INTERNAL)


def locate(
    sim: Any, demos: list[Any], rig: Any, cfg: ExperimentConfig, db_path: Path, steps: _Steps
) -> Located:
    """Locate every ``cfg.locate_every``-th endpoint with the cameras; keep the seen ones in the db."""
    from gpdmp.perception import measure_bias

    n_loc = len(demos[:: cfg.locate_every])
    with steps.step("camera_endpoints", "locating the endpoints with the cameras", n_loc) as update:
        seen, info = _locate_endpoints(sim, demos, rig, cfg, update)
    not_seen = [i for i, p in seen.items() if p is None]
    kept = keep_seen(db_path, seen)
    shift = StereoShift.of(kept)
    e = shift.shift_m
    hows = [v["how"] for v in info.values()]
    return Located(
        camera_endpoints_attempted=len(seen),
        camera_endpoints_located=len(shift.located),
        camera_endpoints_not_seen=len(not_seen),
        camera_endpoints_not_centred=sum(
            1 for i, v in info.items() if seen[i] is not None and not v["centred"]
        ),
        camera_endpoints_seen=len(seen) - len(not_seen),
        camera_endpoints_centred=sum(h.startswith("centred") for h in hows),
        camera_endpoints_at_head_limit=sum(h.startswith("head at the end") for h in hows),
        camera_endpoints_between_eyes=sum(h.startswith("between the eyes") for h in hows),
        camera_endpoints_outer_side=sum("outer side" in h for h in hows),
        camera_endpoints_by_method={h: hows.count(h) for h in sorted(set(hows))},
        camera_endpoints_not_seen_m=[info[i]["hand_m"] for i in not_seen],
        demonstrations_kept=len(kept),
        stereo_error_mean_mm=float(e.mean() * 1e3),
        stereo_error_median_mm=float(np.median(e) * 1e3),
        stereo_error_max_mm=float(e.max() * 1e3),
        stereo_error_min_mm=float(e.min() * 1e3),
        stereo_offset_mean_mm=shift.offset_mean_mm,
        stereo_error_geometric_prediction_mean_mm=(
            measure_bias(shift.true_end_m, rig).mean_error_m * 1e3
        ),
        stereo_error_per_endpoint_mm=(e * 1e3).tolist(),
        demos=kept,
        shift=shift,
    )


# ----------------------------------------------------------------------------- learn + evaluate


@dataclass(frozen=True, eq=False)
class Evaluated(StageResult):
    """The endpoint-trained skill (``skill/``) and its evaluation against the baselines."""

    method_errors_mm: dict[str, float | None]
    methods: dict[str, str]
    gp_loo_error_per_demo_mm: list[float]
    heldout_targets: int
    learning_curve: dict[str, Any]
    evaluation: Any = field(repr=False, metadata=INTERNAL)
    skill: Any = field(repr=False, metadata=INTERNAL)

    def results(self) -> dict[str, Any]:
        r = super().results()
        return {**r.pop("method_errors_mm"), **r}


def evaluate(
    demos: list[Any], teacher: Any, cfg: ExperimentConfig, out: Path, steps: _Steps
) -> Evaluated:
    """Learn the skill on the true endpoints and evaluate it (LOO, held-out, learning curve)."""
    from gpdmp.apps.evaluation import evaluate_skill
    from gpdmp.learning.skill import Skill

    stages: dict[str, int] = {}
    with steps.step("evaluation", "learning + evaluating (endpoint skill)", None) as update:

        def report(stage: str, done: int, total: int) -> None:
            stages.setdefault(stage, 0)
            update(done, total, f"evaluating: {stage}")

        evaluation = evaluate_skill(
            demos,
            seed=cfg.seed,
            quick=cfg.quick_evaluation,
            n_heldout=cfg.n_heldout,
            curve_orders=cfg.curve_orders,
            progress=report,
            teacher=teacher,
        )
    skill = evaluation.skill
    if skill is None:  # pragma: no cover - evaluate_skill always returns it
        skill = Skill.from_demonstrations(demos)
    skill.save(out / "skill")
    save_evaluation(evaluation, out)
    return Evaluated(
        method_errors_mm=method_entries(evaluation),
        methods={name: m.label for name, m in evaluation.methods.items()},
        gp_loo_error_per_demo_mm=(evaluation.gp.loo_error_m * 1e3).tolist(),
        heldout_targets=len(evaluation.heldout_targets_m),
        learning_curve=curve_entries(evaluation, median=True),
        evaluation=evaluation,
        skill=skill,
    )


def learn_camera_skill(
    shift: StereoShift, kinematics: Any, out: Path, steps: _Steps
) -> CameraSkill:
    """Learn the skill on the camera-seen endpoints (the paper's bias cancellation)."""
    with steps.step("camera_skill", "learning the camera-trained skill", 2) as update:
        skill, loo = camera_skill_loo(shift, kinematics, out / "skill-camera", update)
    return CameraSkill(
        camera_skill_demonstrations=int(skill.n_demos),
        gp_camera_skill_loo_mean_error_mm=float(np.mean(loo) * 1e3),
        gp_camera_skill_loo_median_error_mm=float(np.median(loo) * 1e3),
        gp_camera_skill_loo_max_error_mm=float(np.max(loo) * 1e3),
        skill=skill,
    )


# ----------------------------------------------------------------------------- reach


@dataclass(frozen=True, eq=False)
class ReachTargets(StageResult):
    """The static reach targets and where the moving target goes."""

    reach_targets_source: str
    targets_m: np.ndarray = field(repr=False, metadata=INTERNAL)
    moving_end_m: np.ndarray = field(repr=False, metadata=INTERNAL)


def choose_reach_targets(
    evaluated: Evaluated, skill_cam: Any, rig: Any, demos: list[Any], cfg: ExperimentConfig
) -> ReachTargets:
    """Held-out targets inside both workspaces; workspace samples too when they are too few."""
    candidates = np.asarray(evaluated.evaluation.heldout_targets_m, dtype=float).reshape(-1, 3)
    skill_true = evaluated.skill
    choose = (cfg.n_static_targets, skill_true, skill_cam, rig, cfg.seed, cfg.moving_distance_m)
    try:
        targets, p1 = _choose_targets(candidates, *choose)
        source = "evaluation held-out targets"
    except ExperimentError:
        candidates = _candidate_targets(evaluated.evaluation, skill_true, demos, cfg.seed)
        targets, p1 = _choose_targets(candidates, *choose)
        source = "held-out targets and workspace samples"
    return ReachTargets(source, targets, p1)


@dataclass(frozen=True, eq=False)
class Reached(StageResult):
    """Every reach with the vision in the loop and the controller's per-tick time."""

    reaches: Reaches
    timing: TickTiming
    gif_path: Path = field(repr=False, metadata=INTERNAL)

    def results(self) -> dict[str, Any]:
        return {
            **self.reaches.results(),
            "reaches_hand_behind_plate_max_mm": max(
                x["hand_behind_plate_max_mm"] for x in self.reaches.all_records()
            ),
            **self.timing.results(),
        }


def reach(
    sim: Any,
    skills: tuple[Any, Any],
    rig: Any,
    targets: ReachTargets,
    look_point_m: np.ndarray,
    cfg: ExperimentConfig,
    out: Path,
    steps: _Steps,
) -> Reached:
    """Reach the static targets with both skills (camera-trained, endpoint-trained), then the
    moving target with the camera-trained one in a simulator that records ``reach.gif``.

    ``skills`` is (camera-trained, endpoint-trained); the endpoint-trained skill may
    extrapolate, so that its miss under the biased cameras is measured.
    """
    from gpdmp.reach.controller import TargetPath
    from gpdmp.sim import MujocoRobot, SceneConfig

    skill_cam, skill_true = skills
    p0s, p1 = targets.targets_m, targets.moving_end_m

    def reach_one(robot: Any, skill: Any, path: Any, target_m: Any) -> tuple[dict[str, Any], Any]:
        outcome, log = _reach(robot, skill, rig, path, cfg, look_point_m)
        extra = {
            "plate_distance_m": getattr(robot, "plate_distance_m", None),
            "hand_behind_plate_max_mm": _behind_plate_mm(robot, log),
        }
        return reach_record(outcome, log, robot, target_m, extra), log

    n_reach = 2 * len(p0s) + 1
    plan = [("camera_skill", skill_cam, p0s), ("true_skill", _Extrapolating(skill_true), p0s)]
    with steps.step("reaches", "reaching (vision in the loop)", n_reach) as update:
        records, logs, static_log = static_reaches(
            plan, lambda s, t: reach_one(sim, s, TargetPath.static(t), t), update
        )
        # the moving target: starts at targets[0] when the static reach started its movement
        t_start = moving_start_s(static_log, 0.8)
        moving = TargetPath([t_start, t_start + cfg.moving_time_s], [p0s[0], p1])
        gif_sim = MujocoRobot(
            scene=SceneConfig.paper(plate_marks=True), record_view_every=cfg.gif_every_ticks
        )
        try:
            moving_record, moving_log = reach_one(gif_sim, skill_cam, moving, p1)
            gif = gif_sim.recording().write_gif(out / "reach.gif")
        finally:
            gif_sim.close()
        logs.append(moving_log)
        update(n_reach)
    reaches = Reaches(records, p0s, p1, cfg.moving_time_s, moving_record,
                      logs=logs, static_log=static_log, moving_log=moving_log)  # fmt: skip
    timing = TickTiming.of(logs, sim.control_rate_hz, cfg.vision_every_ticks)
    gif_path = Path(gif) if gif is not None else out / "reach.gif"
    return Reached(reaches, timing, gif_path=gif_path)


# ----------------------------------------------------------------------------- figures

#: The HOAP-3's figures, named by the paper's (kind, file stem).
FIGURES = (
    ("demonstrations", "fig2_demonstrations"),
    ("workspace", "fig4_workspace"),
    ("moving_target", "fig5_moving_target"),
    ("camera_shift", "fig7_camera_shift"),
    ("learning_curve", "learning_curve"),
)


def figures(
    located: Located, evaluated: Evaluated, reached: Reached, out: Path, steps: _Steps
) -> dict[str, Path]:
    """Figs. 2, 4, 5, 7 and the learning curve as PNG; file stem -> path."""
    from gpdmp.apps.evaluation import hand_paths

    demos = located.demos
    inputs = FigureInputs(
        hand_paths_m=hand_paths(demos),
        endpoints_m=np.array([d.endpoint for d in demos]),
        workspace=evaluated.skill.workspace,
        shift=located.shift,
        reaches=reached.reaches,
        curves=evaluated.evaluation.curves,
    )
    with steps.step("figures", "drawing the figures", len(FIGURES)) as update:
        return draw_figures(inputs, FIGURES, out, update)
