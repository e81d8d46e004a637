"""The arm experiment's stages: teach, calibrate, triangulate, locate, evaluate, learn, reach.

Each stage is a function that takes what it needs and returns a dataclass
(:class:`~gpdmp.apps.experiment.common.StageResult`) whose fields are its entries of
``results.json``, in order, beside the internal objects the next stages use. The parts
the HOAP-3 experiment does the same way come from :mod:`gpdmp.apps.experiment.common`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.apps.arm_experiment.config import GP_OPTIONS, ArmExperimentConfig
from gpdmp.apps.experiment.common import (
    INTERNAL,
    CameraSkill,
    FigureInputs,
    Reaches,
    StageResult,
    StereoShift,
    TickTiming,
    _stats_mm,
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
from gpdmp.errors import ExperimentError

# ----------------------------------------------------------------------------- teach


@dataclass(frozen=True, eq=False)
class ArmTaught(StageResult):
    """The synthetic teacher's set for the arm, stored in ``demonstrations.db``."""

    demonstrations_total: int
    demonstrations_taught: int
    demonstrations_dropped: dict[str, int]
    demonstration_duration_mean_s: float
    taught: Any = field(repr=False, metadata=INTERNAL)
    demos: list[Any] = field(repr=False, metadata=INTERNAL)

    @property
    def endpoints_m(self) -> np.ndarray:
        return np.array([d.endpoint for d in self.demos], dtype=float)


def teach(arm: Any, cfg: ArmExperimentConfig, db_path: Path, steps: _Steps) -> ArmTaught:
    """Teach the arm's set (:func:`gpdmp.teach.arm.teach_arm_set`, realistic defaults)."""
    from gpdmp.teach.arm import ArmTeachingConfig, teach_arm_set

    teacher = ArmTeachingConfig(
        plate_rows=cfg.plate_rows, plate_columns=cfg.plate_columns, n_plates=cfg.n_plates
    )
    with steps.step("teach", f"teaching the demonstrations ({arm.name})", None):
        taught = teach_arm_set(arm, teacher, seed=cfg.seed)
        if not taught.demonstrations:
            raise ExperimentError(f"the teacher demonstrated no target for {arm.name}")
        demos = store_demonstrations(db_path, taught.demonstrations)
    return ArmTaught(
        demonstrations_total=len(taught.layout),
        demonstrations_taught=len(taught.demonstrations),
        demonstrations_dropped={
            str(d.reason): sum(1 for x in taught.dropped if x.reason == d.reason)
            for d in taught.dropped
        },
        demonstration_duration_mean_s=float(np.mean([d.duration for d in demos])),
        taught=taught,
        demos=demos,
    )


def scene_for(endpoints_m: np.ndarray) -> Any:
    """The arm's scene with the fixed pair aimed at the centre of the demonstrated endpoints.

    The simulator's horizontal plate on its post is left out: the teacher's plate
    stands upright at four distances, and the post would hide endpoints.
    """
    from gpdmp.sim import ArmSceneConfig

    lo, hi = endpoints_m.min(axis=0), endpoints_m.max(axis=0)
    centre = tuple(float(v) for v in (lo + hi) / 2.0)
    return ArmSceneConfig(plate=False, camera_target_m=centre)


# ----------------------------------------------------------------------------- calibrate


@dataclass(frozen=True, eq=False)
class ArmCalibrated(StageResult):
    """The fixed pair calibrated in the simulator (``calibration.json``) against the true pair."""

    calibration_rms_px: float
    calibration_hand_eye_rms_mm: float
    calibration_baseline_mm: float
    calibration_true_baseline_mm: float
    calibration_left_position_error_mm: float
    calibration_left_rotation_error_deg: float
    calibration_left_fx_px: float
    calibration_true_fx_px: float
    cameras_see_endpoints: int
    rig: Any = field(repr=False, metadata=INTERNAL)


def calibrate(
    robot: Any, scene: Any, endpoints_m: np.ndarray, cfg: ArmExperimentConfig, path: Path,
    steps: _Steps,
) -> ArmCalibrated:  # fmt: skip
    """Chessboards, then the hand-eye pose from a ball on the tool
    (:func:`gpdmp.perception.calibrate_fixed_pair`); saved to ``path``."""
    from gpdmp.perception import FixedStereoRig, calibrate_fixed_pair

    with steps.step("calibration", "calibrating the fixed stereo pair", None):
        rig = calibrate_fixed_pair(
            robot, n_views=cfg.calibration_views, n_hand=cfg.hand_postures, seed=cfg.seed
        )
        rig.save(path)
    truth = FixedStereoRig.from_robot(robot)
    poses = rig.camera_poses()
    cal_l, true_l = (
        np.asarray(poses[0], dtype=float),
        np.asarray(truth.camera_poses()[0], dtype=float),
    )
    dr = cal_l[:3, :3].T @ true_l[:3, :3]
    return ArmCalibrated(
        calibration_rms_px=float(rig.stereo_rms_px),
        calibration_hand_eye_rms_mm=float(rig.hand_eye_rms_m) * 1e3,
        calibration_baseline_mm=float(np.linalg.norm(poses[1][:3, 3] - poses[0][:3, 3]) * 1e3),
        calibration_true_baseline_mm=float(scene.baseline_m * 1e3),
        calibration_left_position_error_mm=float(np.linalg.norm(cal_l[:3, 3] - true_l[:3, 3]))
        * 1e3,
        calibration_left_rotation_error_deg=math.degrees(
            math.acos(float(np.clip((np.trace(dr) - 1.0) / 2.0, -1.0, 1.0)))
        ),
        calibration_left_fx_px=float(rig.left.fx),
        calibration_true_fx_px=float(truth.left.fx),
        cameras_see_endpoints=int(np.count_nonzero(truth.sees(endpoints_m))),
        rig=rig,
    )


@dataclass(frozen=True)
class Triangulation(StageResult):
    """The calibrated pair's triangulation error at the demonstrated endpoints (the ball alone)."""

    triangulation_points: int
    triangulation_points_seen: int
    triangulation_error_mean_mm: float | None
    triangulation_error_max_mm: float | None


def triangulate(
    robot: Any, rig: Any, endpoints_m: np.ndarray, cfg: ArmExperimentConfig, steps: _Steps
) -> Triangulation:
    """Measure the triangulation error at every ``cfg.accuracy_every``-th endpoint."""
    from gpdmp.perception import measure_fixed_accuracy

    points = endpoints_m[:: cfg.accuracy_every]
    robot.reset()
    with steps.step("triangulation", "triangulation error of the calibrated pair", None):
        acc = measure_fixed_accuracy(robot, rig, points_m=points)
    tri = np.linalg.norm(
        np.asarray(acc.estimates_m, dtype=float) - np.asarray(acc.points_m, dtype=float), axis=1
    )
    tri = tri[np.isfinite(tri)]
    return Triangulation(
        triangulation_points=len(points),
        triangulation_points_seen=int(tri.size),
        triangulation_error_mean_mm=float(tri.mean() * 1e3) if tri.size else None,
        triangulation_error_max_mm=float(tri.max() * 1e3) if tri.size else None,
    )


# ----------------------------------------------------------------------------- locate


@dataclass(frozen=True, eq=False)
class ArmLocated(StageResult):
    """The camera-seen endpoints; the demonstrations whose ball was not seen removed."""

    camera_endpoints_attempted: int
    camera_endpoints_located: int
    camera_endpoints_not_seen: int
    demonstrations_kept: int
    stereo_error_mean_mm: float
    stereo_error_median_mm: float
    stereo_error_max_mm: float
    stereo_offset_mean_mm: list[float]
    demos: list[Any] = field(repr=False, metadata=INTERNAL)
    shift: StereoShift = field(repr=False, metadata=INTERNAL)


def locate(
    robot: Any, demos: list[Any], rig: Any, cfg: ArmExperimentConfig, db_path: Path, steps: _Steps
) -> ArmLocated:
    """The arm at each final posture, the ball in the hand, triangulated by the fixed pair."""
    from gpdmp.perception import locate_endpoints

    to_locate = demos[:: cfg.locate_every]
    with steps.step(
        "camera_endpoints", "locating the endpoints with the cameras", len(to_locate)
    ) as update:
        robot.reset()
        seen = locate_endpoints(
            robot,
            to_locate,
            rig,
            move_time_s=cfg.locate_move_time_s,
            progress=lambda done, total: update(done, total),
        )
    kept = keep_seen(db_path, {d.id: p for d, p in zip(to_locate, seen, strict=True)})
    shift = StereoShift.of(kept)
    if len(shift.located) < 4:
        raise ExperimentError(
            f"the cameras saw only {len(shift.located)} of {len(to_locate)} endpoints"
        )
    e = shift.shift_m
    return ArmLocated(
        camera_endpoints_attempted=len(to_locate),
        camera_endpoints_located=len(shift.located),
        camera_endpoints_not_seen=sum(p is None for p in seen),
        demonstrations_kept=len(kept),
        stereo_error_mean_mm=float(e.mean() * 1e3),
        stereo_error_median_mm=float(np.median(e) * 1e3),
        stereo_error_max_mm=float(e.max() * 1e3),
        stereo_offset_mean_mm=shift.offset_mean_mm,
        demos=kept,
        shift=shift,
    )


# ----------------------------------------------------------------------------- learn + evaluate


@dataclass(frozen=True, eq=False)
class ImperfectModel(StageResult):
    """The imperfect kinematic model the model-based methods get (scored with the true arm)."""

    imperfect_model_seed: int
    imperfect_model_hand_error_mean_mm: float
    model: Any = field(repr=False, metadata=INTERNAL)


def imperfect(arm: Any, seed: int) -> ImperfectModel:
    """``imperfect_model(arm, seed + 1)`` and its mean hand error over 500 random postures."""
    from gpdmp.robot.redundancy import imperfect_model

    model = imperfect_model(arm, seed + 1)
    probe = np.random.default_rng(seed).uniform(
        arm.joint_limits_rad[:, 0], arm.joint_limits_rad[:, 1], size=(500, arm.n_joints)
    )
    error = np.linalg.norm(model.forward_kinematics(probe) - arm.forward_kinematics(probe), axis=1)
    return ImperfectModel(seed + 1, float(error.mean() * 1e3), model)


@dataclass(frozen=True, eq=False)
class ArmEvaluated(StageResult):
    """The endpoint-trained skill (``skill/``) and its evaluation against the baselines."""

    method_errors_mm: dict[str, float | None]
    methods: dict[str, str]
    best_method: str | None
    heldout_targets: int
    learning_curve: dict[str, Any]
    evaluation: Any = field(repr=False, metadata=INTERNAL)
    skill: Any = field(repr=False, metadata=INTERNAL)

    def results(self) -> dict[str, Any]:
        r = super().results()
        return {**r.pop("method_errors_mm"), **r}


def evaluate(
    arm: Any, located: ArmLocated, model: Any, taught: Any, cfg: ArmExperimentConfig, out: Path,
    steps: _Steps,
) -> ArmEvaluated:  # fmt: skip
    """The pure GP, the methods with the imperfect model and the baselines: LOO and held-out
    targets demonstrated by the same teacher (``taught``)."""
    from gpdmp.apps.evaluation import evaluate_skill
    from gpdmp.learning.skill import Skill
    from gpdmp.teach.arm import heldout_teacher

    demos = located.demos
    with steps.step("evaluation", "learning + evaluating (endpoint skill)", None) as update:

        def report(stage: str, done: int, total: int) -> None:
            update(done, total, f"evaluating: {stage}")

        with warnings.catch_warnings():
            # scikit-learn's baseline warns when its lengthscales run to their bound
            warnings.filterwarnings("ignore", message=".*close to the specified .* bound")
            evaluation = evaluate_skill(
                demos,
                seed=cfg.seed,
                quick=cfg.quick_evaluation,
                n_heldout=cfg.n_heldout,
                curve_orders=cfg.curve_orders,
                kinematics=arm,
                model_kinematics=model,
                heldout_teacher=heldout_teacher(arm, result=taught),
                gp_options=GP_OPTIONS,
                progress=report,
            )
    skill = evaluation.skill
    if skill is None or getattr(skill, "robot", None) is None:
        skill = Skill.from_demonstrations(demos, robot=arm, gp_options=GP_OPTIONS)
    skill.save(out / "skill")
    save_evaluation(evaluation, out)
    errors = method_entries(evaluation)
    ranked = [n for n in evaluation.methods
              if n != "gp" and errors.get(f"{n}_heldout_mean_error_mm") is not None]  # fmt: skip
    return ArmEvaluated(
        method_errors_mm=errors,
        methods={name: m.label for name, m in evaluation.methods.items()},
        best_method=min(ranked, key=lambda n: errors[f"{n}_heldout_mean_error_mm"])
        if ranked
        else None,
        heldout_targets=len(evaluation.heldout_targets_m),
        learning_curve=curve_entries(evaluation, median=False),
        evaluation=evaluation,
        skill=skill,
    )


def learn_camera_skill(shift: StereoShift, arm: Any, out: Path, steps: _Steps) -> CameraSkill:
    """Learn the skill on the camera-seen endpoints; its LOO against the true endpoints."""
    with steps.step("camera_skill", "learning the camera-trained skill", 2) as update:
        skill, loo = camera_skill_loo(
            shift, arm, out / "skill-camera", update, robot=arm, gp_options=GP_OPTIONS
        )
    s = _stats_mm(loo)
    return CameraSkill(len(shift.located), s["mean"], s["median"], s["max"], skill)


# ----------------------------------------------------------------------------- reach


@dataclass(frozen=True, eq=False)
class ArmTargets:
    """The static reach targets (m), where the moving target goes, how many the
    endpoint-trained skill reaches."""

    targets_m: np.ndarray
    moving_end_m: np.ndarray
    n_true: int


def choose_reach_targets(
    heldout_m: np.ndarray, skills: list[Any], rig: Any, cfg: ArmExperimentConfig
) -> ArmTargets:
    """Spread-out held-out targets inside every workspace and seen by the pair, and the
    moving target's end."""
    targets = _choose_targets(
        np.asarray(heldout_m, dtype=float), cfg.n_static_targets, skills, rig, cfg.seed
    )
    p1 = _moving_end(targets[0], cfg.moving_distance_m, skills, rig)
    n_true = len(targets) if cfg.true_skill_targets is None else cfg.true_skill_targets
    return ArmTargets(targets, p1, min(n_true, len(targets)))


def _choose_targets(
    candidates: np.ndarray, n: int, skills: list[Any], rig: Any, seed: int
) -> np.ndarray:
    """``n`` spread-out candidates inside every skill's workspace and seen by the pair.

    Of the usable candidates, the inner half (nearest their centroid) is kept: the
    reaches show the controller and the vision at typical targets; the evaluation
    scores the whole region, its edges included.
    """
    ok = np.ones(len(candidates), dtype=bool)
    for s in skills:
        ok &= np.asarray(s.contains(candidates), dtype=bool)
    ok &= np.asarray(rig.sees(candidates), dtype=bool)
    pool = candidates[ok]
    if len(pool) == 0:
        raise ExperimentError(
            "no held-out target lies inside the learned workspaces and in the cameras' view"
        )
    if len(pool) >= 2 * n:
        d = np.linalg.norm(pool - pool.mean(axis=0), axis=1)
        pool = pool[d <= np.median(d)]
    rng = np.random.default_rng(seed)
    chosen = [int(rng.integers(len(pool)))]
    while len(chosen) < min(n, len(pool)):  # farthest-point: spread over the region
        d = np.min(np.linalg.norm(pool[:, None] - pool[chosen][None], axis=2), axis=1)
        chosen.append(int(np.argmax(d)))
    return pool[chosen]


def _moving_end(p0: np.ndarray, distance_m: float, skills: list[Any], rig: Any) -> np.ndarray:
    """Where the ball moves to: ``distance_m`` from ``p0``, its path inside the workspaces and seen."""
    dirs = np.array([[0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0],
                     [0, 1, 1], [0, -1, 1], [0, 1, -1], [0, -1, -1]], dtype=float)  # fmt: skip
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    s = np.linspace(0.0, 1.0, 7)[1:]
    for frac in (1.0, 0.5, 0.25):  # a shorter move when the workspace is thin there
        for e in p0 + frac * distance_m * dirs:
            path = p0 + s[:, None] * (e - p0)
            if np.all(rig.sees(path)) and all(np.all(sk.contains(path)) for sk in skills):
                return e
    raise ExperimentError(f"no path of the moving target from {np.round(p0, 3).tolist()} m")


def _reach(
    robot: Any, skill: Any, rig: Any, cfg: ArmExperimentConfig, path: Any
) -> tuple[Any, Any]:
    """One reach with the fixed pair in the loop: estimate, reach, grasp, return."""
    from gpdmp.perception import FixedStereoEstimator
    from gpdmp.reach.controller import ReachConfig, ReachController

    robot.reset()
    if callable(path):
        robot.set_ball_path(path)
    else:
        robot.set_ball(path)
    truth = lambda r: r.ball_position()  # noqa: E731
    config = ReachConfig(
        estimate_every_ticks=cfg.vision_every_ticks,
        lost_timeout_s=cfg.lost_timeout_s,
        max_time_s=15.0,
    )
    controller = ReachController(robot, skill, FixedStereoEstimator(rig), config, truth=truth)
    outcome = controller.run()
    return outcome, controller.log


@dataclass(frozen=True, eq=False)
class ArmReached(StageResult):
    """Every reach with the fixed pair in the loop and the controller's per-tick time."""

    reaches: Reaches
    timing: TickTiming
    gif_path: Path = field(repr=False, metadata=INTERNAL)

    def results(self) -> dict[str, Any]:
        return {**self.reaches.results(), **self.timing.results()}


def reach(
    robot: Any,
    gif_robot: Callable[[], Any],
    skills: tuple[Any, Any],
    rig: Any,
    targets: ArmTargets,
    cfg: ArmExperimentConfig,
    out: Path,
    steps: _Steps,
) -> ArmReached:
    """Reach the static targets with both skills (camera-trained, endpoint-trained), then the
    moving target with the camera-trained one on a ``gif_robot()`` that records ``reach.gif``."""
    from gpdmp.reach.controller import TargetPath

    skill_cam, skill_true = skills
    p0s, p1 = targets.targets_m, targets.moving_end_m

    def reach_one(on: Any, skill: Any, path: Any, target_m: Any) -> tuple[dict[str, Any], Any]:
        outcome, log = _reach(on, skill, rig, cfg, path)
        return reach_record(outcome, log, on, target_m), log

    n_reach = len(p0s) + targets.n_true + 1
    plan = [("camera_skill", skill_cam, p0s), ("true_skill", skill_true, p0s[: targets.n_true])]
    with steps.step("reaches", "reaching (fixed pair in the loop)", n_reach) as update:
        records, logs, static_log = static_reaches(
            plan, lambda s, t: reach_one(robot, s, t, t), update
        )
        t0 = moving_start_s(static_log, 0.5)
        moving = TargetPath([t0, t0 + cfg.moving_time_s], [p0s[0], p1])
        recorder = gif_robot()
        try:
            moving_record, moving_log = reach_one(recorder, skill_cam, moving.position, p1)
            gif_path = Path(recorder.recording().write_gif(out / "reach.gif", source="view"))
        finally:
            recorder.close()
        logs.append(moving_log)
        update(n_reach)
    reaches = Reaches(records, p0s, p1, cfg.moving_time_s, moving_record,
                      logs=logs, static_log=static_log, moving_log=moving_log)  # fmt: skip
    timing = TickTiming.of(logs, robot.control_rate_hz, cfg.vision_every_ticks)
    return ArmReached(reaches, timing, gif_path=gif_path)


# ----------------------------------------------------------------------------- figures

#: The arm's figures: (kind, file stem).
FIGURES = (
    ("demonstrations", "demonstrations"),
    ("workspace", "workspace"),
    ("camera_shift", "camera_shift"),
    ("moving_target", "moving_target"),
    ("learning_curve", "learning_curve"),
)


def figures(
    arm: Any, located: ArmLocated, evaluated: ArmEvaluated, reached: ArmReached, out: Path,
    steps: _Steps,
) -> dict[str, Path]:  # fmt: skip
    """The demonstrations, the workspace, the camera shift, the moving target and the
    learning curve as PNG; file stem -> path."""
    from gpdmp.apps.evaluation import hand_paths

    demos = located.demos
    inputs = FigureInputs(
        hand_paths_m=hand_paths(demos, arm),
        endpoints_m=np.array([d.endpoint for d in demos]),
        workspace=evaluated.skill.workspace,
        shift=located.shift,
        reaches=reached.reaches,
        curves=evaluated.evaluation.curves,
    )
    with steps.step("figures", "drawing the figures", len(FIGURES)) as update:
        return draw_figures(inputs, FIGURES, out, update)
