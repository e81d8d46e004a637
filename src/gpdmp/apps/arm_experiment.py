"""The experiment for any arm: teach, calibrate, see, learn, evaluate and reach, in simulation.

:func:`run_arm_experiment` (CLI: ``gpdmp experiment --robot panda|PATH [--tip NAME]``)
runs the paper's pipeline (:mod:`gpdmp.apps.experiment` does it for the HOAP-3) on any
arm that :func:`gpdmp.robot.arm.load_arm` loads from a description file:

1. **teach** the synthetic kinesthetic teacher's set for that arm
   (:func:`gpdmp.teach.arm.teach_arm_set`, realistic defaults: 7 deg of
   null-space variation) into ``demonstrations.db``;
2. build the arm's simulator (:class:`gpdmp.sim.MujocoArmRobot`) with its fixed
   stereo pair aimed at the centre of the demonstrated endpoints, and
   **calibrate** the pair there (:func:`gpdmp.perception.calibrate_fixed_pair`:
   chessboards, then the hand-eye pose from a ball on the tool); save
   ``calibration.json``; measure the calibrated pair's triangulation error at
   the demonstrated endpoints (the ball alone);
3. **locate every endpoint with the cameras** (:func:`gpdmp.perception.locate_endpoints`:
   the arm at the final posture, the ball in the hand, triangulated). Demonstrations
   whose ball the pair cannot see are removed, as in the paper;
4. **learn** the skill (constant GP mean, the default for any arm but the HOAP-3) on
   the true endpoints (``skill/``) and on the camera-seen ones (``skill-camera/``);
5. **evaluate** (:func:`gpdmp.apps.evaluation.evaluate_skill`): the pure GP, the methods
   that use an imperfect kinematic model (:func:`gpdmp.robot.redundancy.imperfect_model`,
   scored with the true arm), the baselines; leave-one-out and held-out targets
   demonstrated by the same teacher;
6. **reach** in the simulator with the fixed pair in the loop
   (:class:`gpdmp.ReachController` + :class:`gpdmp.perception.FixedStereoEstimator`,
   no head: it starts in ESTIMATE) for static held-out targets, with the
   camera-trained and with the endpoint-trained skill, and for a target that moves
   during the reach; each reach grasps and returns; the controller's per-tick time
   is measured; a GIF of the moving-target reach;
7. write ``results.json`` (units in the key names), ``evaluation.json``, the figures
   (demonstrations, workspace, camera shift, moving target, learning curve) and
   ``report.md`` (generated from the results).

Examples
--------
>>> from gpdmp.robot.arm import load_arm                                   # doctest: +SKIP
>>> from gpdmp.apps.arm_experiment import run_arm_experiment              # doctest: +SKIP
>>> result = run_arm_experiment(load_arm("panda"), "panda-results", quick=True)  # doctest: +SKIP
>>> result.results["gp_heldout_mean_error_mm"]                       # doctest: +SKIP
5.7
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.apps.experiment import (
    _check_out_dir,
    _fmt,
    _json_ready,
    _known,
    _machine,
    _reach_part,
    _stats_mm,
    _Steps,
    _versions,
    _write_text,
    learning_curve_lines,
)
from gpdmp.errors import ExperimentError

__all__ = [
    "ArmExperimentConfig",
    "ArmExperimentResult",
    "arm_table_rows",
    "run_arm_experiment",
]

#: The GP options of every skill of this experiment (the default for any arm but the HOAP-3).
GP_OPTIONS: dict[str, Any] = {"mean": "constant"}


@dataclass(frozen=True)
class ArmExperimentConfig:
    """Settings of :func:`run_arm_experiment` (SI units). :meth:`full` and :meth:`quick_preset`.

    Attributes
    ----------
    seed
        Seeds the teacher, the calibration, the held-out targets and the imperfect
        model (``seed + 1``).
    quick
        The quick preset was used (recorded in the results).
    calibration_views, hand_postures
        Chessboard views and hand postures (ball on the tool) of the calibration.
    accuracy_every
        Measure the calibrated pair's triangulation error at every n-th demonstrated
        endpoint (the ball alone, no hand).
    locate_every
        Locate the camera-seen endpoint of every n-th demonstration (1: all).
    locate_move_time_s
        Time the arm takes to move to each final posture before the pair looks.
    n_heldout
        Held-out targets of the evaluation.
    quick_evaluation, curve_orders
        The evaluation's quick mode and its learning-curve orders.
    plate_rows, plate_columns, n_plates
        The teacher's layout (:class:`gpdmp.teach.arm.ArmTeachingConfig`; 6 x 6 points on
        4 placements by default, the paper's kind of set; the quick preset 5 x 5 on 3).
        Every other teacher setting is the realistic default.
    n_static_targets
        Static held-out targets reached with the camera-trained skill.
    true_skill_targets
        How many of them are also reached with the endpoint-trained skill (None: all).
    moving_distance_m, moving_time_s
        How far and for how long the ball moves during the moving-target reach.
    lost_timeout_s
        How long the controller may lose the ball before it holds the arm
        (:attr:`gpdmp.reach.controller.ReachConfig.lost_timeout_s`). A fixed pair sees the ball
        past the arm, which can hide it for a moment as the hand closes in: 1 s
        (the controller's default, 0.5 s, suits cameras that follow the ball).
    vision_every_ticks
        The pair's images are processed every that many control ticks (4: 30 Hz).
    gif_every_ticks
        A third-person GIF frame every that many ticks.
    """

    seed: int = 0
    quick: bool = False
    calibration_views: int = 24
    hand_postures: int = 14
    accuracy_every: int = 1
    locate_every: int = 1
    locate_move_time_s: float = 0.5
    n_heldout: int = 60
    plate_rows: int = 6
    plate_columns: int = 6
    n_plates: int = 4
    quick_evaluation: bool = False
    curve_orders: tuple[str, ...] = ("grid", "random", "active")
    n_static_targets: int = 4
    true_skill_targets: int | None = None
    moving_distance_m: float = 0.06
    moving_time_s: float = 0.6
    lost_timeout_s: float = 1.0
    vision_every_ticks: int = 4
    gif_every_ticks: int = 4

    def __post_init__(self) -> None:
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, (int, np.integer))
            or self.seed < 0
        ):
            raise ExperimentError(f"seed must be a non-negative integer, got {self.seed!r}")
        for name in ("calibration_views", "hand_postures", "accuracy_every", "locate_every",
                     "n_heldout", "n_static_targets", "plate_rows", "plate_columns", "n_plates", "vision_every_ticks",
                     "gif_every_ticks"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ExperimentError(f"{name} must be a positive integer, got {v!r}")
        t = self.true_skill_targets
        if t is not None and (isinstance(t, bool) or not isinstance(t, (int, np.integer)) or t < 0):
            raise ExperimentError(f"true_skill_targets must be None or >= 0, got {t!r}")
        if self.calibration_views < 4:
            raise ExperimentError("calibration_views must be at least 4")
        if self.hand_postures < 4:
            raise ExperimentError("hand_postures must be at least 4")
        if not (0.1 <= self.lost_timeout_s <= 5.0):
            raise ExperimentError(
                f"lost_timeout_s must be in [0.1, 5] s, got {self.lost_timeout_s}"
            )
        if not (0.1 <= self.locate_move_time_s <= 5.0):
            raise ExperimentError(
                f"locate_move_time_s must be in [0.1, 5] s, got {self.locate_move_time_s}"
            )
        if not (0.0 < self.moving_distance_m <= 0.15 and 0.1 <= self.moving_time_s <= 3.0):
            raise ExperimentError(
                "moving_distance_m must be in (0, 0.15] m and moving_time_s in [0.1, 3] s"
            )

    @classmethod
    def full(cls, seed: int = 0) -> ArmExperimentConfig:
        """The whole experiment: every endpoint located, 60 held-out targets, 4 static reaches."""
        return cls(seed=seed)

    @classmethod
    def quick_preset(cls, seed: int = 0) -> ArmExperimentConfig:
        """The same pipeline, smaller: 83 demonstrations (5 x 5 on 3 placements, plus 8 beside),
        12 held-out targets, a coarse evaluation, 2 + 1 static reaches."""
        return cls(
            seed=seed,
            quick=True,
            calibration_views=12,
            hand_postures=10,
            accuracy_every=4,
            locate_move_time_s=0.4,
            n_heldout=12,
            plate_rows=5,
            plate_columns=5,
            n_plates=3,
            true_skill_targets=1,
            quick_evaluation=True,
            curve_orders=("random",),
            n_static_targets=2,
        )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["curve_orders"] = list(self.curve_orders)
        return d


@dataclass(frozen=True, eq=False)
class ArmExperimentResult:
    """What :func:`run_arm_experiment` produced.

    Attributes
    ----------
    out_dir
        The output folder.
    results
        Everything in ``results.json`` (units in the key names).
    files
        Name -> path of every file written.
    """

    out_dir: Path
    results: dict[str, Any]
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def results_path(self) -> Path:
        return self.out_dir / "results.json"

    @property
    def report_path(self) -> Path:
        return self.out_dir / "report.md"

    def table_rows(self) -> list[tuple[str, str]]:
        """(quantity, this run) rows of the summary table."""
        return arm_table_rows(self.results)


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


# ----------------------------------------------------------------------------- steps


def _teach(arm: Any, cfg: ArmExperimentConfig, db_path: Path) -> tuple[Any, list[Any]]:
    from gpdmp.learning.database import MovementDatabase
    from gpdmp.teach.arm import teach_arm_set

    taught = teach_arm_set(arm, _teacher(cfg), seed=cfg.seed)
    if not taught.demonstrations:
        raise ExperimentError(f"the teacher demonstrated no target for {arm.name}")
    for suffix in ("", "-wal", "-shm", "-journal"):
        p = Path(str(db_path) + suffix)
        if p.exists():
            p.unlink()
    with MovementDatabase(db_path) as db:
        db.add_many(taught.demonstrations)
        demos = db.all()
    return taught, demos


def _teacher(cfg: ArmExperimentConfig) -> Any:
    from gpdmp.teach.arm import ArmTeachingConfig

    return ArmTeachingConfig(
        plate_rows=cfg.plate_rows, plate_columns=cfg.plate_columns, n_plates=cfg.n_plates
    )


def _scene(endpoints_m: np.ndarray) -> Any:
    """The arm's scene with the fixed pair aimed at the centre of the demonstrated endpoints.

    The simulator's horizontal plate on its post is left out: the teacher's plate
    stands upright at four distances, and the post would hide endpoints.
    """
    from gpdmp.sim import ArmSceneConfig

    lo, hi = endpoints_m.min(axis=0), endpoints_m.max(axis=0)
    centre = tuple(float(v) for v in (lo + hi) / 2.0)
    return ArmSceneConfig(plate=False, camera_target_m=centre)


def _rig_errors(rig: Any, truth: Any) -> dict[str, float]:
    """Calibrated against the true pair: left camera position (mm), rotation (deg), fx (%)."""
    cal_l = np.asarray(rig.camera_poses()[0], dtype=float)
    true_l = np.asarray(truth.camera_poses()[0], dtype=float)
    dr = cal_l[:3, :3].T @ true_l[:3, :3]
    angle = math.degrees(math.acos(float(np.clip((np.trace(dr) - 1.0) / 2.0, -1.0, 1.0))))
    return {
        "calibration_left_position_error_mm": float(np.linalg.norm(cal_l[:3, 3] - true_l[:3, 3]))
        * 1e3,
        "calibration_left_rotation_error_deg": angle,
        "calibration_left_fx_px": float(rig.left.fx),
        "calibration_true_fx_px": float(truth.left.fx),
    }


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
    for e in p0 + distance_m * dirs:
        path = p0 + s[:, None] * (e - p0)
        if np.all(rig.sees(path)) and all(np.all(sk.contains(path)) for sk in skills):
            return e
    for frac in (0.5, 0.25):  # a shorter move when the workspace is thin there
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


def _reach_record(outcome: Any, log: Any, robot: Any, target_m: Any) -> dict[str, Any]:
    return {
        "target_m": np.asarray(target_m, dtype=float),
        "reach_done": bool(outcome.success),
        "grasped": bool(outcome.success and robot.ball_held),
        "reason": outcome.reason,
        "stop_kind": outcome.stop_kind,
        "final_error_mm": None if outcome.final_error_m is None else outcome.final_error_m * 1e3,
        "final_error_to_estimate_mm": None
        if outcome.final_error_to_estimate_m is None
        else outcome.final_error_to_estimate_m * 1e3,
        "target_estimate_m": outcome.target_m,
        "goal_changes": int(outcome.goal_changes),
        "ticks": int(outcome.ticks),
        "ball_held_at_end": bool(robot.ball_held),
        "duration_s": float(log.time_s[-1] - log.time_s[0]) if len(log) else None,
    }


# ----------------------------------------------------------------------------- the experiment


def run_arm_experiment(
    arm: Any,
    out_dir: str | os.PathLike[str] = "gpdmp-arm-results",
    *,
    quick: bool = False,
    seed: int = 0,
    progress: bool = True,
    config: ArmExperimentConfig | None = None,
) -> ArmExperimentResult:
    """Run the experiment for ``arm`` in simulation and write every result to ``out_dir``.

    Parameters
    ----------
    arm
        An arm loaded from a description file (:func:`gpdmp.robot.arm.load_arm`, e.g.
        ``load_arm("panda")``); the HOAP-3 has :func:`gpdmp.apps.experiment.run_experiment`.
    out_dir
        Output folder (created). Its ``demonstrations.db``, ``calibration.json``,
        ``skill/``, ``skill-camera/``, ``evaluation.json``, ``results.json``,
        ``report.md``, figures and ``reach.gif`` are replaced.
    quick
        The quick preset (:meth:`ArmExperimentConfig.quick_preset`).
    seed
        Seeds every draw (non-negative).
    progress
        Show rich progress bars.
    config
        Explicit settings (override ``quick`` and ``seed``).

    Returns
    -------
    ArmExperimentResult

    Raises
    ------
    ExperimentError
        Bad settings, an arm without a description file, or an unwritable output
        folder (before any work is done); no usable reach target.
    """
    from gpdmp.robot.arm import HOAP3Arm

    if config is None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ExperimentError(f"seed must be a non-negative integer, got {seed!r}")
        config = (
            ArmExperimentConfig.quick_preset(int(seed))
            if quick
            else ArmExperimentConfig.full(int(seed))
        )
    if isinstance(arm, HOAP3Arm) or getattr(arm, "name", None) == "hoap3":
        raise ExperimentError(
            "the HOAP-3 has its own experiment (gpdmp.apps.experiment.run_experiment, "
            "`gpdmp experiment` without --robot)"
        )
    out = Path(out_dir)
    _check_out_dir(out)
    started = time.perf_counter()
    date = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    machine = _machine()
    steps = _Steps(progress)
    try:
        r, files = _run(arm, config, out, steps)
    finally:
        steps.close()
    r["step_wall_time_s"] = dict(steps.times_s)
    r["total_wall_time_s"] = time.perf_counter() - started
    r["date_utc"] = date
    r["machine"] = machine
    r["versions"] = _versions()
    r = _json_ready(r)
    files["results"] = _write_text(out / "results.json", json.dumps(r, indent=1))
    files["report"] = _write_text(out / "report.md", _report(r))
    return ArmExperimentResult(out, r, files)


def _run(
    arm: Any, cfg: ArmExperimentConfig, out: Path, steps: _Steps
) -> tuple[dict[str, Any], dict[str, Path]]:
    from gpdmp.apps import plots
    from gpdmp.apps.evaluation import evaluate_skill, explicit_gp_loo, hand_paths, reach_errors
    from gpdmp.learning.database import MovementDatabase
    from gpdmp.learning.skill import Skill
    from gpdmp.perception import (
        FixedStereoRig,
        calibrate_fixed_pair,
        locate_endpoints,
        measure_fixed_accuracy,
    )
    from gpdmp.reach.controller import Phase, TargetPath
    from gpdmp.robot.redundancy import imperfect_model
    from gpdmp.sim import MujocoArmRobot
    from gpdmp.teach.arm import heldout_teacher

    r: dict[str, Any] = {
        "robot": arm.name,
        "joint_names": list(arm.joint_names),
        "n_joints": int(arm.n_joints),
        "description_hash": getattr(arm, "description_hash", None),
        "seed": cfg.seed,
        "quick": cfg.quick,
        "config": cfg.to_dict(),
        "gp_options": GP_OPTIONS,
    }
    files: dict[str, Path] = {}
    db_path = out / "demonstrations.db"

    # 1. teach ------------------------------------------------------------------------------
    with steps.step("teach", f"teaching the demonstrations ({arm.name})", None):
        taught, demos = _teach(arm, cfg, db_path)
    files["database"] = db_path
    r["demonstrations_total"] = len(taught.layout)
    r["demonstrations_taught"] = len(taught.demonstrations)
    r["demonstrations_dropped"] = {
        str(d.reason): sum(1 for x in taught.dropped if x.reason == d.reason)
        for d in taught.dropped
    }
    r["demonstration_duration_mean_s"] = float(np.mean([d.duration for d in demos]))
    endpoints = np.array([d.endpoint for d in demos], dtype=float)

    # 2. the simulator and the calibration ------------------------------------------------
    scene = _scene(endpoints)
    robot = MujocoArmRobot(arm, scene)
    try:
        with steps.step("calibration", "calibrating the fixed stereo pair", None):
            rig = calibrate_fixed_pair(
                robot, n_views=cfg.calibration_views, n_hand=cfg.hand_postures, seed=cfg.seed
            )
            rig.save(out / "calibration.json")
        files["calibration"] = out / "calibration.json"
        truth_rig = FixedStereoRig.from_robot(robot)
        r["calibration_rms_px"] = float(rig.stereo_rms_px)
        r["calibration_hand_eye_rms_mm"] = float(rig.hand_eye_rms_m) * 1e3
        r["calibration_baseline_mm"] = float(
            np.linalg.norm(rig.camera_poses()[1][:3, 3] - rig.camera_poses()[0][:3, 3]) * 1e3
        )
        r["calibration_true_baseline_mm"] = float(scene.baseline_m * 1e3)
        r.update(_rig_errors(rig, truth_rig))
        r["cameras_see_endpoints"] = int(np.count_nonzero(truth_rig.sees(endpoints)))
        robot.reset()
        with steps.step("triangulation", "triangulation error of the calibrated pair", None):
            acc = measure_fixed_accuracy(robot, rig, points_m=endpoints[:: cfg.accuracy_every])
        tri = np.linalg.norm(
            np.asarray(acc.estimates_m, dtype=float) - np.asarray(acc.points_m, dtype=float),
            axis=1,
        )
        tri = tri[np.isfinite(tri)]
        r["triangulation_points"] = len(endpoints[:: cfg.accuracy_every])
        r["triangulation_points_seen"] = int(tri.size)
        r["triangulation_error_mean_mm"] = float(tri.mean() * 1e3) if tri.size else None
        r["triangulation_error_max_mm"] = float(tri.max() * 1e3) if tri.size else None

        # 3. camera-seen endpoints -------------------------------------------------------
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
        not_seen = [d.id for d, p in zip(to_locate, seen, strict=True) if p is None]
        with MovementDatabase(db_path) as db:
            for i in not_seen:
                db.delete(i)
            db.set_camera_endpoints(
                {d.id: p for d, p in zip(to_locate, seen, strict=True) if p is not None}
            )
            demos = db.all()
        located = [d for d in demos if d.camera_endpoint is not None]
        if len(located) < 4:
            raise ExperimentError(
                f"the cameras saw only {len(located)} of {len(to_locate)} endpoints"
            )
        true_end = np.array([d.endpoint for d in located])
        cam_end = np.array([d.camera_endpoint for d in located])
        shift = np.linalg.norm(cam_end - true_end, axis=1)
        r["camera_endpoints_attempted"] = len(to_locate)
        r["camera_endpoints_located"] = len(located)
        r["camera_endpoints_not_seen"] = len(not_seen)
        r["demonstrations_kept"] = len(demos)
        r["stereo_error_mean_mm"] = float(shift.mean() * 1e3)
        r["stereo_error_median_mm"] = float(np.median(shift) * 1e3)
        r["stereo_error_max_mm"] = float(shift.max() * 1e3)
        r["stereo_offset_mean_mm"] = ((cam_end - true_end).mean(axis=0) * 1e3).tolist()

        # 4.-5. learn and evaluate -----------------------------------------------------------
        model = imperfect_model(arm, cfg.seed + 1)
        probe = np.random.default_rng(cfg.seed).uniform(
            arm.joint_limits_rad[:, 0], arm.joint_limits_rad[:, 1], size=(500, arm.n_joints)
        )
        r["imperfect_model_seed"] = cfg.seed + 1
        r["imperfect_model_hand_error_mean_mm"] = float(
            np.linalg.norm(model.forward_kinematics(probe) - arm.forward_kinematics(probe), axis=1)
            .mean() * 1e3
        )  # fmt: skip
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
        skill_true = evaluation.skill
        if skill_true is None or getattr(skill_true, "robot", None) is None:
            skill_true = Skill.from_demonstrations(demos, robot=arm, gp_options=GP_OPTIONS)
        skill_true.save(out / "skill")
        files["skill"] = out / "skill"
        files["evaluation"] = _write_text(
            out / "evaluation.json", json.dumps(_json_ready(evaluation.to_dict()), indent=1)
        )
        for name, m in evaluation.methods.items():
            for part in ("loo", "heldout"):
                res = getattr(m, part)
                r[f"{name}_{part}_mean_error_mm"] = res.mean_error_mm
                r[f"{name}_{part}_median_error_mm"] = res.median_error_mm
                r[f"{name}_{part}_max_error_mm"] = res.max_error_mm
        r["methods"] = {name: m.label for name, m in evaluation.methods.items()}
        ranked = [
            n
            for n in evaluation.methods
            if n != "gp" and r.get(f"{n}_heldout_mean_error_mm") is not None
        ]
        r["best_method"] = (
            min(ranked, key=lambda n: r[f"{n}_heldout_mean_error_mm"]) if ranked else None
        )
        r["heldout_targets"] = len(evaluation.heldout_targets_m)
        r["learning_curve"] = {
            order: {
                "n_demos": np.asarray(c.n_demos).tolist(),
                "mean_error_mm": (np.asarray(c.mean_error_m) * 1e3).tolist(),
                "demos_to_8mm": c.demos_to_reach(0.008),
            }
            for order, c in evaluation.curves.items()
        }

        with steps.step("camera_skill", "learning the camera-trained skill", 2) as update:
            skill_cam = Skill.from_demonstrations(
                located, query="camera_endpoint", robot=arm, gp_options=GP_OPTIONS
            )
            skill_cam.save(out / "skill-camera")
            update(1)
            params = explicit_gp_loo(skill_cam)
            dmps = [skill_cam.dmp_from_parameters(p) for p in params]
            cam_loo = reach_errors(dmps, true_end, arm)
            update(2)
        files["skill_camera"] = out / "skill-camera"
        s = _stats_mm(cam_loo)
        r["camera_skill_demonstrations"] = len(located)
        r["gp_camera_skill_loo_mean_error_mm"] = s["mean"]
        r["gp_camera_skill_loo_median_error_mm"] = s["median"]
        r["gp_camera_skill_loo_max_error_mm"] = s["max"]

        # 6. reaching with the pair in the loop ---------------------------------------------
        skills = [skill_true, skill_cam]
        targets = _choose_targets(
            np.asarray(evaluation.heldout_targets_m, dtype=float),
            cfg.n_static_targets,
            skills,
            rig,
            cfg.seed,
        )
        p1 = _moving_end(targets[0], cfg.moving_distance_m, skills, rig)
        records: dict[str, list[dict[str, Any]]] = {"camera_skill": [], "true_skill": []}
        logs: list[Any] = []
        n_true = len(targets) if cfg.true_skill_targets is None else cfg.true_skill_targets
        n_true = min(n_true, len(targets))
        n_reach = len(targets) + n_true + 1
        static_log = None
        with steps.step("reaches", "reaching (fixed pair in the loop)", n_reach) as update:
            k = 0
            for label, skill, use in (
                ("camera_skill", skill_cam, targets),
                ("true_skill", skill_true, targets[:n_true]),
            ):
                for i, p in enumerate(use):
                    outcome, log = _reach(robot, skill, rig, cfg, p)
                    records[label].append(_reach_record(outcome, log, robot, p))
                    logs.append(log)
                    if label == "camera_skill" and i == 0:
                        static_log = log
                    k += 1
                    update(k)
            assert static_log is not None
            rows = np.flatnonzero(static_log.phase == int(Phase.REACH))
            t0 = float(static_log.time_s[rows[0]]) + 0.1 if rows.size else 0.5
            moving = TargetPath([t0, t0 + cfg.moving_time_s], [targets[0], p1])
            gif_robot = MujocoArmRobot(arm, scene, record_view_every=cfg.gif_every_ticks)
            try:
                outcome, moving_log = _reach(gif_robot, skill_cam, rig, cfg, moving.position)
                moving_record = _reach_record(outcome, moving_log, gif_robot, p1)
                files["gif"] = Path(
                    gif_robot.recording().write_gif(out / "reach.gif", source="view")
                )
            finally:
                gif_robot.close()
            logs.append(moving_log)
            update(n_reach)
        control_rate_hz = float(robot.control_rate_hz)
    finally:
        robot.close()

    for label in ("camera_skill", "true_skill"):
        errs = [np.nan if x["final_error_mm"] is None else x["final_error_mm"] / 1e3
                for x in records[label]]  # fmt: skip
        s = _stats_mm(errs)
        r[f"reach_error_{label}_mean_mm"] = s["mean"]
        r[f"reach_error_{label}_max_mm"] = s["max"]
        r[f"reach_error_{label}_per_target_mm"] = [x["final_error_mm"] for x in records[label]]
        r[f"reaches_{label}"] = len(records[label])
        r[f"reaches_done_{label}"] = sum(x["reach_done"] for x in records[label])
        r[f"grasps_{label}"] = sum(x["grasped"] for x in records[label])
    r["reach_targets_m"] = targets.tolist()
    r["reaches"] = records
    r["moving_target_error_mm"] = moving_record["final_error_mm"]
    r["moving_target_travel_mm"] = float(np.linalg.norm(p1 - targets[0]) * 1e3)
    r["moving_target_time_s"] = cfg.moving_time_s
    r["moving_target_goal_changes"] = moving_record["goal_changes"]
    r["moving_target_grasped"] = bool(moving_record["grasped"])
    r["moving_target_reach"] = moving_record
    control = np.concatenate([np.asarray(lg.control_s, dtype=float) for lg in logs])
    cpu = np.concatenate([np.asarray(lg.control_cpu_s, dtype=float) for lg in logs])
    est = np.concatenate([np.asarray(lg.estimate_s, dtype=float) for lg in logs])
    control, cpu = control[np.isfinite(control)], cpu[np.isfinite(cpu)]
    est = est[np.isfinite(est) & (est > 0)]
    r["control_rate_hz"] = control_rate_hz
    r["control_ticks"] = int(control.size)
    r["tick_time_median_ms"] = float(np.median(control) * 1e3)
    r["tick_time_p99_ms"] = float(np.percentile(control, 99) * 1e3)
    r["tick_time_max_ms"] = float(control.max() * 1e3)
    r["tick_cpu_time_median_ms"] = float(np.median(cpu) * 1e3)
    r["tick_cpu_time_p99_ms"] = float(np.percentile(cpu, 99) * 1e3)
    r["tick_budget_ms"] = 1e3 / control_rate_hz
    r["vision_time_median_ms"] = float(np.median(est) * 1e3) if est.size else None
    r["vision_time_p99_ms"] = float(np.percentile(est, 99) * 1e3) if est.size else None
    r["vision_rate_hz"] = control_rate_hz / cfg.vision_every_ticks

    # 7. figures ----------------------------------------------------------------------------
    with steps.step("figures", "drawing the figures", 5) as update:
        figs = {
            "demonstrations": plots.plot_demonstrations_3d(
                hand_paths(demos, arm), out / "demonstrations.png"
            )
        }
        update(1)
        figs["workspace"] = plots.plot_workspace(
            np.array([d.endpoint for d in demos]), skill_true.workspace, out / "workspace.png"
        )
        update(2)
        figs["camera_shift"] = plots.plot_camera_shift(true_end, cam_end, out / "camera_shift.png")
        update(3)
        figs["moving_target"] = plots.plot_moving_target(
            _reach_part(static_log, Phase.REACH), _reach_part(moving_log, Phase.REACH),
            out / "moving_target.png",
            target_path_m=_known(
                np.asarray(moving_log.true_target_m)[moving_log.phase <= int(Phase.REACH)]
            ),
        )  # fmt: skip
        update(4)
        if evaluation.curves:
            figs["learning_curve"] = plots.plot_learning_curve(
                evaluation.curves, out / "learning_curve.png"
            )
        update(5)
    files.update({k: Path(v) for k, v in figs.items()})
    r["figures"] = {k: Path(v).name for k, v in figs.items()}
    r["files"] = {k: str(Path(v).relative_to(out)) if Path(v).is_relative_to(out) else str(v)
                  for k, v in files.items()}  # fmt: skip
    return r, files


# ----------------------------------------------------------------------------- report


def _report(r: dict[str, Any]) -> str:
    def num(key: str, digits: int = 1) -> str:
        return _fmt(r.get(key), digits)

    mode = "quick" if r["quick"] else "full"
    lines = [
        f"# gpdmp: the experiment for the arm '{r['robot']}' in simulation",
        "",
        f"Run {r['date_utc']}, seed {r['seed']}, {mode} mode, "
        f"{r['total_wall_time_s']:.0f} s wall time on {r['machine']['cpu_count']} cores "
        f"({r['machine']['cpu']}), gpdmp {r['versions'].get('gpdmp')}. The arm: "
        f"{r['n_joints']} joints ({', '.join(r['joint_names'])}), description hash "
        f"`{str(r['description_hash'])[:16]}`.",
        "",
        "## Summary",
        "",
        f"| quantity | gpdmp ({r['robot']}) |",
        "|---|---|",
    ]
    lines += [f"| {a} | {b} |" for a, b in arm_table_rows(r)]
    dropped = ", ".join(f"{k}: {v}" for k, v in r["demonstrations_dropped"].items()) or "none"
    lines += [
        "",
        "## Demonstrations",
        "",
        f"The synthetic kinesthetic teacher (`gpdmp.teach.arm`, realistic defaults) placed "
        f"{r['demonstrations_total']} targets in the arm's workspace and demonstrated "
        f"{r['demonstrations_taught']} (dropped: {dropped}); mean duration "
        f"{num('demonstration_duration_mean_s', 2)} s. Of the {r['camera_endpoints_attempted']} "
        f"endpoints the fixed pair looked for, {r['camera_endpoints_located']} were seen and "
        f"{r['camera_endpoints_not_seen']} were not and were removed: "
        f"**{r['demonstrations_kept']} kept**.",
        "",
        f"![demonstrations]({r['figures']['demonstrations']})",
        "",
        "## The fixed stereo pair",
        "",
        f"Aimed at the centre of the demonstrated endpoints ({r['cameras_see_endpoints']} of "
        f"{r['demonstrations_taught']} in both true views). Calibrated in the simulator "
        f"(chessboards, then the ball on the tool): stereo RMS {num('calibration_rms_px', 3)} px, "
        f"left fx {num('calibration_left_fx_px', 2)} px (true {num('calibration_true_fx_px', 2)}), "
        f"baseline {num('calibration_baseline_mm', 2)} mm (true "
        f"{num('calibration_true_baseline_mm', 1)}), hand-eye RMS "
        f"{num('calibration_hand_eye_rms_mm', 2)} mm; the left camera is off by "
        f"{num('calibration_left_position_error_mm', 1)} mm and "
        f"{num('calibration_left_rotation_error_deg', 2)} deg. Saved as `calibration.json`.",
        "",
        f"Triangulation error of the calibrated pair, the ball alone at "
        f"{r['triangulation_points_seen']} of {r['triangulation_points']} demonstrated endpoints: "
        f"mean {num('triangulation_error_mean_mm', 2)} mm, max {num('triangulation_error_max_mm', 2)} mm. "
        f"Camera-seen endpoints (the ball in the hand, partly hidden by the jaws) against the "
        f"true ones: mean **{num('stereo_error_mean_mm', 2)} mm** (median "
        f"{num('stereo_error_median_mm', 2)}, max {num('stereo_error_max_mm', 2)}), mean offset "
        f"{[round(v, 2) for v in r['stereo_offset_mean_mm']]} mm.",
        "",
        f"![camera shift]({r['figures']['camera_shift']})",
        "",
        "## Generalization error",
        "",
        f"Skill learned on {r['demonstrations_kept']} true endpoints (`skill/`, GP options "
        f"{r['gp_options']}); reaching error of the generated movement (the true arm's forward "
        f"kinematics of the DMP's end) in mm, {r['heldout_targets']} held-out targets demonstrated "
        "by the same teacher. The methods that use a kinematic model get an imperfect model of the "
        f"arm (`imperfect_model(arm, {r['imperfect_model_seed']})`, hand error "
        f"{num('imperfect_model_hand_error_mean_mm', 1)} mm over random postures); the true arm "
        f"scores them. Best method: **{r['methods'].get(r['best_method'], r['best_method'])}**.",
        "",
        "| method | LOO mean | LOO median | LOO max | held-out mean | held-out median | held-out max |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, label in r["methods"].items():
        cells = [num(f"{name}_{p}_{s}_error_mm", 2) for p in ("loo", "heldout")
                 for s in ("mean", "median", "max")]  # fmt: skip
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"Camera-trained skill (`skill-camera/`, {r['camera_skill_demonstrations']} demonstrations "
        "learned on the camera-seen endpoints), leave-one-out against the TRUE endpoints: mean "
        f"{num('gp_camera_skill_loo_mean_error_mm', 2)} mm, median "
        f"{num('gp_camera_skill_loo_median_error_mm', 2)}, max "
        f"{num('gp_camera_skill_loo_max_error_mm', 2)} mm.",
        "",
        f"![workspace]({r['figures']['workspace']})",
        "",
    ]
    lines += learning_curve_lines(r)
    lines += [
        "## Reaching in the simulator, the fixed pair in the loop",
        "",
        f"The controller (`gpdmp.ReachController`, no head: it starts in ESTIMATE) with the "
        f"calibrated pair's rendered images every {r['config']['vision_every_ticks']} ticks "
        f"({num('vision_rate_hz', 0)} Hz), control at {num('control_rate_hz', 0)} Hz; each reach: "
        "estimate, check, reach, grasp, return. Targets: held-out points inside both skills' "
        "workspaces and in both views (the inner half of them); the error is the hand's "
        f"distance to the true ball at the end of the reach. The ball may be lost for "
        f"{r['config']['lost_timeout_s']} s (the arm can hide it from the fixed pair).",
        "",
        "| target (m) | camera-trained skill: error (mm) | grasped | endpoint-trained skill: error (mm) | grasped |",
        "|---|---|---|---|---|",
    ]
    true_rows = r["reaches"]["true_skill"]
    for i, (t, a) in enumerate(
        zip(r["reach_targets_m"], r["reaches"]["camera_skill"], strict=True)
    ):
        b = true_rows[i] if i < len(true_rows) else None
        lines.append(
            f"| ({t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}) | {_fmt(a['final_error_mm'])} | "
            f"{'yes' if a['grasped'] else 'no'} | "
            + ("- | - |" if b is None else
               f"{_fmt(b['final_error_mm'])} | {'yes' if b['grasped'] else 'no'} |")
        )  # fmt: skip
    lines += [
        f"| **mean** | **{num('reach_error_camera_skill_mean_mm')}** | "
        f"{r['grasps_camera_skill']} of {r['reaches_camera_skill']} | "
        f"**{num('reach_error_true_skill_mean_mm')}** | "
        f"{r['grasps_true_skill']} of {r['reaches_true_skill']} |",
        "",
        "### Moving target",
        "",
        f"The ball moves {num('moving_target_travel_mm', 0)} mm in {r['moving_target_time_s']} s "
        f"during the reach (camera-trained skill): final error **{num('moving_target_error_mm')} "
        f"mm**, {r['moving_target_goal_changes']} goal changes, grasped: "
        f"{'yes' if r['moving_target_grasped'] else 'no'}. The GIF shows this reach.",
        "",
        f"![moving target]({r['figures']['moving_target']})",
        "",
        "![reach](reach.gif)",
        "",
        "### Per-tick time",
        "",
        f"Over {r['control_ticks']} control ticks of every reach (the controller's own work, "
        "without the vision and the physics):",
        "",
        "| | median | p99 | max |",
        "|---|---|---|---|",
        f"| controller, wall clock (ms) | {num('tick_time_median_ms', 3)} | "
        f"{num('tick_time_p99_ms', 3)} | {num('tick_time_max_ms', 3)} |",
        f"| controller, CPU time (ms) | {num('tick_cpu_time_median_ms', 3)} | "
        f"{num('tick_cpu_time_p99_ms', 3)} | |",
        f"| stereo vision: render + detect + triangulate (ms) | {num('vision_time_median_ms', 1)} | "
        f"{num('vision_time_p99_ms', 1)} | |",
        "",
        f"Tick budget at {num('control_rate_hz', 0)} Hz: {num('tick_budget_ms', 2)} ms.",
        "",
        "## Wall time of each step (s)",
        "",
        "| step | s |",
        "|---|---|",
    ]
    lines += [f"| {k} | {v:.1f} |" for k, v in r["step_wall_time_s"].items()]
    lines += [f"| **total** | **{r['total_wall_time_s']:.1f}** |", "", "## Files", ""]
    lines += [f"- `{v}`" for v in r["files"].values()]
    lines += ["- `results.json`, `report.md`", ""]
    lines.append("Versions: " + ", ".join(f"{k} {x}" for k, x in r["versions"].items()) + ".")
    lines.append("")
    return "\n".join(lines)
