"""The paper's whole experiment (Sec. IV) in simulation, with its numbers beside the paper's.

:func:`run_experiment` (CLI: ``gpdmp experiment``) chains every layer of gpdmp:

1. **teach** the 148 demonstrations of the paper's plate layout (:mod:`gpdmp.teach.hoap3`)
   into ``demonstrations.db`` (:class:`gpdmp.learning.database.MovementDatabase`);
2. build the MuJoCo HOAP-3 (:mod:`gpdmp.sim`) in the paper's scene: the plate
   upright in front of the robot, moved between the teacher's four distances,
   its grid of marks on its face (:meth:`gpdmp.sim.SceneConfig.paper`);
3. **calibrate** the stereo cameras on rendered chessboards tilted by up to 45
   degrees (:func:`gpdmp.perception.calibrate_on_robot`; the paper: "approximately 45
   degrees tilt") and save ``calibration.json``;
4. build the rig the robot *believes* in: the paper's imperfect cameras
   (:class:`gpdmp.perception.VisionErrorModel`, camera mounting of Fig. 3 plus head
   encoder offsets) with the calibrated intrinsics;
5. **locate every endpoint with the cameras**: the arm at the demonstration's
   final posture, the ball in the hand, the head servoed onto it (eqs. 12-13),
   triangulated (eqs. 17-18): the paper's Fig. 7. Demonstrations whose ball the
   cameras cannot see are removed (the paper: 8 of 148). The mean distance
   between seen and true endpoints is the stereo error before correction (the
   paper: 63 mm);
6. **learn** the skill (GP regression of the DMP parameters, eq. 4) on the true
   endpoints (``skill/``) and on the camera-seen ones (``skill-camera/``);
7. **evaluate** the GP's generalization error (leave-one-out and held-out
   targets; the paper: 8 mm) against baselines, and its learning curve
   (:func:`gpdmp.apps.evaluation.evaluate_skill`);
8. **reach** in the simulator with the real vision loop
   (:class:`gpdmp.reach.controller.ReachController` + :class:`gpdmp.reach.controller.StereoEstimator`
   on rendered images) for static held-out targets, with the camera-trained and
   with the endpoint-trained skill (the bias cancellation), and for a target that
   moves 6 cm during the reach (Fig. 5); each reach grasps and returns; the
   controller's per-tick time is measured (the paper: 120 Hz control);
9. write ``results.json`` (every figure, units in the key names), the figures
   (Figs. 2, 4, 5, 7 and the learning curve) as PNG, a GIF of one reach and
   ``report.md``.

Examples
--------
>>> from gpdmp.apps.experiment import run_experiment            # doctest: +SKIP
>>> result = run_experiment("gpdmp-results", quick=True)    # doctest: +SKIP
>>> result.results["stereo_error_mean_mm"]                  # doctest: +SKIP
54.1
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import platform
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp._io import atomic_write_text
from gpdmp.errors import ExperimentError, GpdmpError

__all__ = [
    "PAPER",
    "ExperimentConfig",
    "ExperimentError",
    "ExperimentResult",
    "paper_table_rows",
    "run_experiment",
]


#: The paper's figures (Sec. IV) that the experiment reproduces.
PAPER: dict[str, Any] = {
    "demonstrations_total": 148,
    "demonstrations_kept": 140,
    "gp_mean_error_mm": 8.0,
    "stereo_error_mean_mm": 63.0,
    "control_rate_hz": 120.0,
    "n_basis": 25,
}

_FAR_AWAY_M = (2.0, 2.0, -2.0)
#: Reach targets keep their centre this far inside both images once the head is on them:
#: the ball's image (about 20 px in radius at 25 cm) stays whole, so it is not lost.
_IMAGE_MARGIN_PX = 40.0


@dataclass(frozen=True)
class ExperimentConfig:
    """Settings of :func:`run_experiment` (SI units). :meth:`quick` and :meth:`full` are the presets.

    Attributes
    ----------
    seed
        Seeds the demonstrations, held-out targets, board poses and reach targets.
    quick
        The quick preset was used (recorded in the results).
    calibration_views
        Chessboard pairs rendered for the calibration.
    max_board_tilt_deg
        Largest board tilt (the paper: about 45 degrees).
    locate_every
        Locate the camera-seen endpoint of every n-th demonstration (1: all). The
        camera-trained skill learns from the located ones only.
    locate_max_updates
        Images the head servo may take per endpoint before giving up.
    n_static_targets
        Static held-out targets reached with each skill.
    moving_distance_m, moving_time_s
        How far and for how long the ball moves during the moving-target reach.
    vision_every_ticks
        The stereo vision runs every that many 120 Hz control ticks (4: 30 Hz,
        a camera's frame rate); the controller runs every tick.
    n_heldout
        Held-out targets of the evaluation.
    curve_orders, quick_evaluation
        Learning-curve orders and the evaluation's quick mode (coarse curve).
    gif_every_ticks
        Third-person frame every that many ticks in the GIF.
    marks_everywhere
        Draw the upright plate's 49 marks in every simulator, not only in the
        one that records the GIF (they cost software render time and do not
        change what the vision sees).
    """

    seed: int = 0
    quick: bool = False
    calibration_views: int = 14
    max_board_tilt_deg: float = 45.0
    locate_every: int = 1
    locate_max_updates: int = 14
    n_static_targets: int = 4
    moving_distance_m: float = 0.06
    moving_time_s: float = 0.6
    vision_every_ticks: int = 4
    n_heldout: int = 60
    curve_orders: tuple[str, ...] = ("grid", "random", "active")
    quick_evaluation: bool = False
    gif_every_ticks: int = 4
    marks_everywhere: bool = False

    def __post_init__(self) -> None:
        if int(self.seed) != self.seed or self.seed < 0:
            raise ExperimentError(f"seed must be a non-negative integer, got {self.seed!r}")
        for name in ("calibration_views", "locate_every", "locate_max_updates",
                     "n_static_targets", "vision_every_ticks", "gif_every_ticks"):  # fmt: skip
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ExperimentError(f"{name} must be a positive integer, got {v!r}")
        if self.calibration_views < 4:
            raise ExperimentError("calibration_views must be at least 4")
        if self.n_heldout < 1:
            raise ExperimentError(f"n_heldout must be at least 1, got {self.n_heldout}")
        if not (0.0 < self.max_board_tilt_deg <= 70.0):
            raise ExperimentError(
                f"max_board_tilt_deg must be in (0, 70], got {self.max_board_tilt_deg}"
            )
        if not (0.0 < self.moving_distance_m <= 0.15 and 0.1 <= self.moving_time_s <= 3.0):
            raise ExperimentError(
                "moving_distance_m must be in (0, 0.15] m and moving_time_s in [0.1, 3] s"
            )

    @classmethod
    def full(cls, seed: int = 0) -> ExperimentConfig:
        """The whole experiment: every endpoint located, 4 static targets, full evaluation."""
        return cls(seed=seed)

    @classmethod
    def quick_preset(cls, seed: int = 0) -> ExperimentConfig:
        """The same pipeline, smaller: 6 calibration views, every 3rd endpoint, 2 targets."""
        return cls(
            seed=seed,
            quick=True,
            calibration_views=6,
            locate_every=3,
            locate_max_updates=12,
            n_static_targets=2,
            n_heldout=12,
            curve_orders=("random",),
            quick_evaluation=True,
        )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["curve_orders"] = list(self.curve_orders)
        return d


@dataclass(frozen=True, eq=False)
class ExperimentResult:
    """What :func:`run_experiment` produced.

    Attributes
    ----------
    out_dir
        The output folder.
    results
        Everything in ``results.json`` (units in the key names).
    files
        Name -> path of every file written (database, calibration, skills,
        figures, GIF, results, report).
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

    def table_rows(self) -> list[tuple[str, str, str]]:
        """(quantity, paper, this run) rows of the comparison table."""
        return paper_table_rows(self.results)


# ----------------------------------------------------------------------------- helpers


def _fmt(v: Any, digits: int = 1, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:.{digits}f}{unit}"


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


def _json_ready(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _json_ready(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_ready(x) for x in v]
    if isinstance(v, np.ndarray):
        return _json_ready(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, Path):
        return str(v)
    return v


def _write_text(path: Path, text: str) -> Path:
    return atomic_write_text(path, text, error_cls=ExperimentError)


def _versions() -> dict[str, str]:
    from importlib import metadata

    out = {"python": platform.python_version()}
    for name in ("gpdmp", "numpy", "scipy", "mujoco", "opencv-python-headless", "matplotlib",
                 "scikit-learn"):  # fmt: skip
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _machine() -> dict[str, Any]:
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover - not on every platform
        load = None
    cpu = platform.processor() or ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return {
        "system": platform.system(),
        "release": platform.release(),
        "machine": platform.machine(),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "load_average_1min_at_start": load,
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
    }


def _check_out_dir(out_dir: Path) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise ExperimentError(f"output folder {str(out_dir)!r} exists and is not a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".gpdmp-write-test"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise ExperimentError(
            f"cannot write to the output folder {str(out_dir)!r}: {exc.strerror or exc}"
        ) from exc


class _Steps:
    """Wall time of each step, and one rich progress display for the whole run."""

    def __init__(self, progress: bool) -> None:
        self.times_s: dict[str, float] = {}
        self._bar: Any = None
        self._stack = contextlib.ExitStack()
        if progress:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            self._bar = self._stack.enter_context(
                Progress(
                    TextColumn("{task.description:<44}"),
                    BarColumn(),
                    MofNCompleteColumn(),
                    TimeElapsedColumn(),
                    transient=False,
                )
            )

    def close(self) -> None:
        self._stack.close()

    @contextlib.contextmanager
    def step(
        self, name: str, description: str, total: int | None = None
    ) -> Iterator[Callable[..., None]]:
        task = None if self._bar is None else self._bar.add_task(description, total=total)

        def update(done: int, total_: int | None = None, text: str | None = None) -> None:
            if self._bar is not None and task is not None:
                kw: dict[str, Any] = {"completed": done}
                if total_ is not None:
                    kw["total"] = total_
                if text is not None:
                    kw["description"] = text
                self._bar.update(task, **kw)

        t0 = time.perf_counter()
        try:
            yield update
        finally:
            self.times_s[name] = time.perf_counter() - t0
            if self._bar is not None and task is not None:
                t = self._bar.tasks[[x.id for x in self._bar.tasks].index(task)]
                self._bar.update(task, completed=t.total if t.total is not None else 1,
                                 total=t.total if t.total is not None else 1)  # fmt: skip


class _Extrapolating:
    """A skill that answers every target (the endpoint-trained skill under biased cameras).

    With the paper's imperfect cameras a target is seen about 5 cm away from
    where it is, often outside the workspace learned from the true endpoints;
    the controller would then refuse. To *measure* how far that skill misses
    (the error the paper removed), it is asked to extrapolate.
    """

    def __init__(self, skill: Any) -> None:
        self._skill = skill

    def query(self, target_m: Any) -> Any:
        return self._skill.query(target_m, extrapolate=True)


def _stats_mm(errors_m: Any) -> dict[str, float | None]:
    e = np.asarray(errors_m, dtype=float)
    e = e[np.isfinite(e)] * 1e3
    if e.size == 0:
        return {"mean": None, "median": None, "max": None}
    return {"mean": float(e.mean()), "median": float(np.median(e)), "max": float(e.max())}


# ----------------------------------------------------------------------------- steps


def _teach(
    cfg: ExperimentConfig, db_path: Path, update: Callable[..., None]
) -> tuple[Any, list[Any]]:
    from gpdmp.learning.database import MovementDatabase
    from gpdmp.teach.hoap3 import target_layout, teach_paper_set

    n_targets = len(target_layout())

    def progress(done: int, total: int) -> None:
        # the bar counts the demonstrations taught (the visible, reachable targets)
        update(done, total, f"teaching {total} demonstrations ({n_targets} targets)")

    result = teach_paper_set(seed=cfg.seed, progress=progress)
    for suffix in ("", "-wal", "-shm", "-journal"):
        p = Path(str(db_path) + suffix)
        if p.exists():
            p.unlink()
    with MovementDatabase(db_path) as db:
        db.add_many(result.demonstrations)
        demos = db.all()
    return result, demos


def _calibrate(cfg: ExperimentConfig, scene_kwargs: dict[str, Any], path: Path,
               update: Callable[..., None]) -> Any:  # fmt: skip
    from gpdmp.perception import Chessboard, StereoRig, calibrate_stereo, chessboard_poses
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
    from gpdmp.perception.active import board_tilt_deg

    return cal, [board_tilt_deg(p, eyes) for p in poses]


#: Where a person puts the ball on the outside of the hand when the palm hides it between
#: the jaws: in the hand frame (forearm along +y, the jaws closing along z), metres. The
#: palm is 4 cm wide (x), the jaws 2 cm past the hand point (y) and 2.55 cm out (z).
_OUTER_SIDE_OFFSETS_M = (
    (0.0405, 0.0, 0.0),
    (-0.0405, 0.0, 0.0),
    (0.0, 0.0405, 0.0),
    (0.0, 0.0, 0.045),
    (0.0, 0.0, -0.045),
)


def _through_plate_mm(demos: list[Any]) -> np.ndarray:
    """How deep each demonstration's hand went behind its plate's face, mm (0: never)."""
    from gpdmp.robot.hoap3 import HOAP3
    from gpdmp.sim import SceneConfig

    scene, kin = SceneConfig.paper(), HOAP3()
    out = []
    for d in demos:
        dist = (d.metadata or {}).get("plate_distance_m")
        if dist is None or not math.isfinite(float(dist)):
            out.append(0.0)
            continue
        hand = kin.forward_kinematics(np.asarray(d.positions, dtype=float))
        out.append(float(scene.depth_behind_plate_m(hand, float(dist)).max()) * 1e3)
    return np.asarray(out)


def _plate_for(sim: Any, demo: Any) -> None:
    """Put the upright plate where the teacher had it for this demonstration (none: parked)."""
    if not sim.scene.plate_upright:
        return
    d = (demo.metadata or {}).get("plate_distance_m")
    sim.set_plate(float(d) if d is not None and math.isfinite(float(d)) else None)


def _locate_endpoints(
    sim: Any, demos: list[Any], rig: Any, cfg: ExperimentConfig, update: Callable[..., None]
) -> tuple[dict[int, np.ndarray | None], dict[int, dict[str, Any]]]:
    """Fig. 7: the ball in the hand at each final posture, located by the cameras.

    The ball sits between the jaws (the paper's way). The arm's forward
    kinematics say where it must be, so the head is put where its model of the
    cameras shows that point (:func:`gpdmp.perception.active.aim_head`) and servos
    from there (eqs. 12-13). Close to the eyes, where centring the ball in the
    right camera pushes it out of the left image, the head looks at it between
    the eyes instead. Where the palm or the forearm hides the ball between the
    jaws, the person puts it on the outside of the hand facing the head (one of
    :data:`_OUTER_SIDE_OFFSETS_M`), and the camera-seen endpoint is the seen ball
    minus that known place in the hand (the hand frame from the arm's model).
    """
    from gpdmp.perception import observe, track_and_locate
    from gpdmp.perception.active import aim_head

    seen: dict[int, np.ndarray | None] = {}
    info: dict[int, dict[str, Any]] = {}
    chosen = demos[:: cfg.locate_every]
    kin = sim.kinematics
    for k, d in enumerate(chosen):
        q = np.asarray(d.positions[-1], dtype=float)
        sim.set_arm_joints(q)
        _plate_for(sim, d)
        frame = kin.hand_frame(q)
        hand, rot = frame[:3, 3], frame[:3, :3]
        eyes = 0.5 * (sim.camera_pose("left")[:3, 3] + sim.camera_pose("right")[:3, 3])
        to_eyes = (eyes - hand) / np.linalg.norm(eyes - hand)
        outer = sorted(
            (np.asarray(o, dtype=float) for o in _OUTER_SIDE_OFFSETS_M),
            key=lambda o: -float((rot @ o) @ to_eyes) / float(np.linalg.norm(o)),
        )
        pos: np.ndarray | None = None
        centred = False
        how = "not seen"
        res = None
        ball_m = hand
        for attempt, offset in enumerate([np.zeros(3), *outer[:2]]):
            sim.place_ball_in_hand(offset)
            expected = hand + rot @ offset
            ball_m = sim.ball_position()
            head0 = aim_head(rig, expected)
            if head0 is not None:
                sim.set_head_joints(head0)
            else:
                with contextlib.suppress(GpdmpError):  # a point the head cannot face
                    sim.look_at(expected, teleport=True)
            res = track_and_locate(sim, rig, max_updates=cfg.locate_max_updates)
            pos = res.position_m
            centred = pos is not None and res.centred
            how = "centred in the right camera" if centred else "head at the end of its range"
            if pos is None and res.last is not None and res.last.position_m is not None:
                # seen by both cameras but not centred (head at the end of its range)
                pos = res.last.position_m
                how = "head at the end of its range"
            if pos is None:
                # close to the eyes, centring the ball in the right camera pushes it out of
                # the left image: look at the hand between the eyes instead and triangulate
                with contextlib.suppress(GpdmpError):
                    sim.look_at(expected, teleport=False)
                    for _ in range(3):
                        for _ in range(6):
                            sim.wait_tick()
                        left, right = sim.grab_images()
                        sighting = observe(left, right, sim.read_head(), rig)
                        if sighting.position_m is not None:
                            pos = sighting.position_m
                            how = "between the eyes"
                            break
            if pos is not None:
                if attempt > 0:
                    how += ", ball on the hand's outer side"
                    pos = np.asarray(pos, dtype=float) - rot @ offset
                break
        assert res is not None
        seen[int(d.id)] = None if pos is None else np.asarray(pos, dtype=float)
        info[int(d.id)] = {
            "centred": centred,
            "how": how if pos is not None else "not seen",
            "updates": int(res.n_updates),
            "error_px": res.error_px,
            "ball_m": ball_m,
            "hand_m": hand,
        }
        update(k + 1, len(chosen))
    sim.set_ball(_FAR_AWAY_M)
    sim.reset()
    return seen, info


def _choose_targets(
    candidates_m: np.ndarray,
    n: int,
    skill_true: Any,
    skill_cam: Any,
    rig: Any,
    seed: int,
    moving_distance_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Held-out targets inside both workspaces, also where the biased cameras will see them."""
    from gpdmp.perception import measure_bias

    cand = np.asarray(candidates_m, dtype=float).reshape(-1, 3)
    seen = measure_bias(cand, rig, centred_px=3.0, margin_px=_IMAGE_MARGIN_PX).estimates_m
    ok = np.all(np.isfinite(seen), axis=1)
    ok &= np.asarray(skill_true.contains(cand), dtype=bool)
    ok[ok] &= np.asarray(skill_cam.contains(seen[ok]), dtype=bool)
    # where the biased cameras see it must be inside the endpoint-trained skill's workspace
    # too: that skill then reaches where the cameras say, and its error is the camera bias
    ok[ok] &= np.asarray(skill_true.contains(seen[ok]), dtype=bool)
    idx = np.flatnonzero(ok)
    if len(idx) < n:
        raise ExperimentError(
            f"only {len(idx)} of {len(cand)} held-out targets lie inside both workspaces "
            f"(also as the cameras see them); {n} are needed"
        )
    rng = np.random.default_rng(seed + 101)
    order = rng.permutation(idx)
    # the first target is also the start of the moving target: it needs a path that stays in
    for k, i in enumerate(order):
        end = _moving_end(cand[i], moving_distance_m, skill_true, skill_cam, rig)
        if end is not None:
            rest = np.delete(order, k)[: n - 1]
            if len(rest) < n - 1:
                break
            return np.concatenate([cand[i][None], cand[np.sort(rest)]]), end
    raise ExperimentError(
        f"no held-out target has a {moving_distance_m * 100:.0f} cm path inside the workspace"
    )


def _candidate_targets(evaluation: Any, skill_true: Any, demos: list[Any], seed: int) -> np.ndarray:
    """The evaluation's held-out targets, then more reachable, visible workspace points."""
    from gpdmp.robot.hoap3 import HOAP3
    from gpdmp.teach import hoap3 as teach

    held = np.asarray(evaluation.heldout_targets_m, dtype=float).reshape(-1, 3)
    extra = skill_true.workspace.sample(200, seed=np.random.default_rng(seed + 202))
    ends = np.array([d.endpoint for d in demos])
    d = np.min(np.linalg.norm(extra[:, None, :] - ends[None, :, :], axis=-1), axis=1)
    extra = extra[d >= 0.01]
    robot = HOAP3()
    reach = teach.reach_postures(robot, extra, tol_m=teach.TeachingConfig().reach_tolerance_m)
    head = teach.visible_head_posture(robot, extra, teach.TeachingConfig())
    ok = np.all(np.isfinite(reach), axis=1) & np.all(np.isfinite(head), axis=1)
    return np.concatenate([held, extra[ok]])


def _moving_end(
    p0: np.ndarray, distance_m: float, skill_true: Any, skill_cam: Any, rig: Any
) -> np.ndarray | None:
    """Where the ball moves to: ``distance_m`` from ``p0``, inside both workspaces."""
    from gpdmp.perception import measure_bias

    dirs = np.array([[0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0],
                     [0, 1, 1], [0, -1, 1], [0, 1, -1], [0, -1, -1]], dtype=float)  # fmt: skip
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ends = p0 + distance_m * dirs
    s = np.linspace(0.0, 1.0, 7)[1:]
    for e in ends:
        path = p0 + s[:, None] * (e - p0)
        seen = measure_bias(path, rig, centred_px=3.0, margin_px=_IMAGE_MARGIN_PX).estimates_m
        if (
            np.all(np.isfinite(seen))
            and np.all(skill_true.contains(path))
            and np.all(skill_cam.contains(seen))
        ):
            return e
    return None


def _reach(
    sim: Any,
    skill: Any,
    rig: Any,
    path: Any,
    cfg: ExperimentConfig,
    look_point_m: Any,
) -> tuple[Any, Any]:
    """One reach in the simulator with the stereo vision in the loop: look, reach, grasp, return.

    The head starts looking at ``look_point_m`` (the middle of the demonstrated
    area); the controller then searches for the ball and servos onto it.
    """
    from gpdmp.reach.controller import ReachConfig, ReachController, StereoEstimator

    sim.reset()
    _plate_behind(sim, path)
    sim.look_at(look_point_m, teleport=True)
    sim.set_ball_path(path.position)
    truth = lambda r: r.ball_position()  # noqa: E731
    estimator = StereoEstimator(rig, kinematics=sim.kinematics, truth=truth)
    config = ReachConfig(estimate_every_ticks=cfg.vision_every_ticks, max_time_s=15.0)
    controller = ReachController(sim, skill, estimator, config, truth=truth)
    outcome = controller.run()
    return outcome, controller.log


def _plate_behind(sim: Any, path: Any) -> float | None:
    """Put the upright plate at the nearest of the teacher's distances behind a target path.

    The targets of a reach are held-out points, not marks: the ball is held in
    front of the plate (its face at least the ball's radius behind every point
    of the path), so the hand never reaches through it; beyond the farthest
    placement there is no plate. Returns the distance used (None: parked).
    """
    if not sim.scene.plate_upright:
        return None
    from gpdmp.teach.hoap3 import TeachingConfig

    times = np.linspace(0.0, 15.0, 301)
    far = max(float(np.asarray(path.position(t), dtype=float)[0]) for t in times)
    behind = [d for d in sorted(TeachingConfig().plate_distances_m) if d >= far]
    distance = behind[0] if behind else None
    sim.set_plate(distance)
    return distance


def _behind_plate_mm(sim: Any, log: Any) -> float:
    """How deep the hand went behind the upright plate's face during a reach, mm (0: never)."""
    if not sim.scene.plate_upright or sim.plate_distance_m is None or not len(log):
        return 0.0
    hand = _known(log.hand_m)
    if not len(hand):
        return 0.0
    return float(sim.scene.depth_behind_plate_m(hand, sim.plate_distance_m).max()) * 1e3


def _reach_record(outcome: Any, log: Any, sim: Any, target_m: Any) -> dict[str, Any]:
    return {
        "target_m": np.asarray(target_m, dtype=float),
        "reach_done": bool(outcome.success),
        "grasped": bool(outcome.success and sim.ball_held),
        "reason": outcome.reason,
        "stop_kind": outcome.stop_kind,
        "final_error_mm": None if outcome.final_error_m is None else outcome.final_error_m * 1e3,
        "final_error_to_estimate_mm": None
        if outcome.final_error_to_estimate_m is None
        else outcome.final_error_to_estimate_m * 1e3,
        "target_estimate_m": outcome.target_m,
        "goal_changes": int(outcome.goal_changes),
        "ticks": int(outcome.ticks),
        "ball_held_at_end": bool(sim.ball_held),
        "plate_distance_m": getattr(sim, "plate_distance_m", None),
        "hand_behind_plate_max_mm": _behind_plate_mm(sim, log),
        "duration_s": float(log.time_s[-1] - log.time_s[0]) if len(log) else None,
    }


# ----------------------------------------------------------------------------- the experiment


def run_experiment(
    out_dir: str | os.PathLike[str] = "gpdmp-results",
    *,
    quick: bool = False,
    seed: int = 0,
    progress: bool = True,
    config: ExperimentConfig | None = None,
    calibration: str | os.PathLike[str] | None = None,
) -> ExperimentResult:
    """Run the paper's experiment in simulation and write every result to ``out_dir``.

    Parameters
    ----------
    out_dir
        Output folder (created). Its ``demonstrations.db``, ``calibration.json``,
        ``skill/``, ``skill-camera/``, ``results.json``, ``report.md``, figures
        and GIF are replaced.
    quick
        The quick preset (:meth:`ExperimentConfig.quick_preset`): the same
        pipeline with fewer calibration views, every third endpoint located,
        two static targets, a coarse learning curve.
    seed
        Seeds every draw (non-negative).
    progress
        Show rich progress bars.
    config
        Explicit settings (overrides ``quick`` and ``seed``).
    calibration
        A stereo calibration file (``gpdmp calibrate``,
        :meth:`gpdmp.perception.StereoCalibration.save`) to use instead of
        calibrating on rendered chessboards; copied to ``calibration.json``.

    Returns
    -------
    ExperimentResult

    Raises
    ------
    ExperimentError
        Bad settings or an unwritable output folder (before any work is done).
    VisionError
        ``calibration`` is not a readable stereo calibration (before anything is done).
    """
    if config is None:
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
            raise ExperimentError(f"seed must be a non-negative integer, got {seed!r}")
        config = (
            ExperimentConfig.quick_preset(int(seed)) if quick else ExperimentConfig.full(int(seed))
        )
    cfg = config
    out = Path(out_dir)
    given_cal = None
    if calibration is not None:  # a bad file is an error before anything is done
        from gpdmp.perception import StereoCalibration

        given_cal = StereoCalibration.load(calibration)
    _check_out_dir(out)
    started = time.perf_counter()
    date = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    machine = _machine()
    steps = _Steps(progress)
    try:
        r, files = _run(cfg, out, steps, calibration=given_cal)
    finally:
        steps.close()
    r["step_wall_time_s"] = dict(steps.times_s)
    r["total_wall_time_s"] = time.perf_counter() - started
    r["date_utc"] = date
    r["machine"] = machine
    r["versions"] = _versions()
    r = _json_ready(r)
    files["results"] = _write_text(out / "results.json", json.dumps(r, indent=1, sort_keys=False))
    files["report"] = _write_text(out / "report.md", _report(r, files, out))
    return ExperimentResult(out, r, files)


def _run(
    cfg: ExperimentConfig, out: Path, steps: _Steps, calibration: Any | None = None
) -> tuple[dict[str, Any], dict[str, Path]]:
    from gpdmp.apps import plots
    from gpdmp.apps.evaluation import evaluate_skill, explicit_gp_loo, hand_paths, reach_errors
    from gpdmp.learning.database import MovementDatabase
    from gpdmp.learning.skill import Skill
    from gpdmp.perception import VisionErrorModel, measure_bias
    from gpdmp.reach.controller import ReachPhase, TargetPath
    from gpdmp.sim import MujocoRobot, SceneConfig

    r: dict[str, Any] = {
        "seed": cfg.seed,
        "quick": cfg.quick,
        "config": cfg.to_dict(),
        "paper": PAPER,
    }
    files: dict[str, Path] = {}
    db_path = out / "demonstrations.db"

    # 1. teach ------------------------------------------------------------------------------
    with steps.step("teach", "teaching the demonstrations", None) as update:
        teaching, demos = _teach(cfg, db_path, update)
    r["demonstrations_total"] = len(teaching.layout)
    r["demonstrations_taught"] = len(teaching.demonstrations)
    r["teacher"] = teaching.config.to_dict()
    reasons = [d.reason for d in teaching.dropped]
    r["demonstrations_dropped_not_reachable"] = sum("reach" in x for x in reasons)
    r["demonstrations_dropped_not_visible_geometry"] = sum("visible" in x for x in reasons)
    r["demonstration_duration_mean_s"] = float(np.mean([d.duration for d in demos]))
    # the hand paths against the upright plate at each demonstration's placement
    depth = _through_plate_mm(demos)
    r["demonstrations_hand_through_plate"] = int(np.count_nonzero(depth > 0.0))
    r["demonstrations_hand_through_plate_max_mm"] = float(depth.max()) if depth.size else 0.0
    files["database"] = db_path

    # 2.-3. simulator: the paper's scene; calibration -------------------------------------------
    points = np.asarray(teaching.layout.positions_m, dtype=float)
    # the plate stands upright in front of the robot and is moved between the teacher's four
    # distances (set_plate); its 7 x 7 marks (dark, unsaturated) do not change what the vision
    # sees but cost render time: drawn only in the simulator that records the GIF
    scene_kwargs: dict[str, Any] = {"plate_marks": bool(cfg.marks_everywhere)}
    marked_kwargs: dict[str, Any] = {"plate_marks": True}
    look_point = points.mean(axis=0)
    if calibration is None:
        with steps.step(
            "calibration", "calibrating the cameras (chessboards)", cfg.calibration_views
        ) as update:
            cal, tilts = _calibrate(cfg, scene_kwargs, out / "calibration.json", update)
        r["calibration_source"] = "rendered chessboards"
    else:  # the user's calibration (gpdmp calibrate), kept beside the results
        cal, tilts = calibration, []
        cal.save(out / "calibration.json")
        r["calibration_source"] = "given"
    files["calibration"] = out / "calibration.json"
    from gpdmp.robot.hoap3 import HOAP3

    true_cam = HOAP3().camera
    r["calibration_views"] = int(cal.n_pairs)
    r["calibration_rms_px"] = float(cal.rms_px)
    r["calibration_left_fx_px"] = float(cal.left.intrinsics.fx)
    r["calibration_true_fx_px"] = float(true_cam.camera_matrix()[0, 0])
    r["calibration_baseline_mm"] = float(cal.baseline_m * 1e3)
    r["calibration_board_tilt_max_deg"] = float(max(tilts)) if tilts else None

    # 4. the believed (imperfect) rig ---------------------------------------------------------
    error_model = VisionErrorModel(calibration=cal)
    sim = MujocoRobot(scene=SceneConfig.paper(**scene_kwargs))
    try:
        rig = error_model.rig(sim.kinematics)
        r["vision_error_model"] = {
            "mounting": error_model.mounting,
            "head_offset_deg": [round(math.degrees(v), 3) for v in error_model.head_offset_rad],
            "calibrated_intrinsics": True,
        }

        # 5. camera-seen endpoints (Fig. 7) ---------------------------------------------------
        n_loc = len(demos[:: cfg.locate_every])
        with steps.step(
            "camera_endpoints", "locating the endpoints with the cameras", n_loc
        ) as update:
            seen, info = _locate_endpoints(sim, demos, rig, cfg, update)
        not_seen = [i for i, p in seen.items() if p is None]
        with MovementDatabase(db_path) as db:
            for i in not_seen:
                db.delete(i)
            db.set_camera_endpoints({i: p for i, p in seen.items() if p is not None})
            demos = db.all()
        located = [d for d in demos if d.camera_endpoint is not None]
        true_end = np.array([d.endpoint for d in located])
        cam_end = np.array([d.camera_endpoint for d in located])
        shift = np.linalg.norm(cam_end - true_end, axis=1)
        r["camera_endpoints_attempted"] = len(seen)
        r["camera_endpoints_located"] = len(located)
        r["camera_endpoints_not_seen"] = len(not_seen)
        r["camera_endpoints_not_centred"] = sum(
            1 for i, v in info.items() if seen[i] is not None and not v["centred"]
        )
        hows = [v["how"] for v in info.values()]
        r["camera_endpoints_seen"] = len(seen) - len(not_seen)
        r["camera_endpoints_centred"] = sum(h.startswith("centred") for h in hows)
        r["camera_endpoints_at_head_limit"] = sum(h.startswith("head at the end") for h in hows)
        r["camera_endpoints_between_eyes"] = sum(h.startswith("between the eyes") for h in hows)
        r["camera_endpoints_outer_side"] = sum("outer side" in h for h in hows)
        r["camera_endpoints_by_method"] = {h: hows.count(h) for h in sorted(set(hows))}
        r["camera_endpoints_not_seen_m"] = [info[i]["hand_m"] for i in not_seen]
        r["demonstrations_kept"] = len(demos)
        r["stereo_error_mean_mm"] = float(shift.mean() * 1e3)
        r["stereo_error_median_mm"] = float(np.median(shift) * 1e3)
        r["stereo_error_max_mm"] = float(shift.max() * 1e3)
        r["stereo_error_min_mm"] = float(shift.min() * 1e3)
        r["stereo_offset_mean_mm"] = ((cam_end - true_end).mean(axis=0) * 1e3).tolist()
        r["stereo_error_geometric_prediction_mean_mm"] = (
            measure_bias(true_end, rig).mean_error_m * 1e3
        )
        r["stereo_error_per_endpoint_mm"] = (shift * 1e3).tolist()

        # 6.-7. learn and evaluate -----------------------------------------------------------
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
                teacher=teaching.config,
            )
        skill_true = evaluation.skill
        if skill_true is None:  # pragma: no cover - evaluate_skill always returns it
            skill_true = Skill.from_demonstrations(demos)
        skill_true.save(out / "skill")
        files["skill"] = out / "skill"
        _write_text(
            out / "evaluation.json", json.dumps(_json_ready(evaluation.to_dict()), indent=1)
        )
        files["evaluation"] = out / "evaluation.json"
        for name, m in evaluation.methods.items():
            r[f"{name}_loo_mean_error_mm"] = m.loo.mean_error_mm
            r[f"{name}_loo_median_error_mm"] = m.loo.median_error_mm
            r[f"{name}_loo_max_error_mm"] = m.loo.max_error_mm
            r[f"{name}_heldout_mean_error_mm"] = m.heldout.mean_error_mm
            r[f"{name}_heldout_median_error_mm"] = m.heldout.median_error_mm
            r[f"{name}_heldout_max_error_mm"] = m.heldout.max_error_mm
        r["methods"] = {name: m.label for name, m in evaluation.methods.items()}
        r["gp_loo_error_per_demo_mm"] = (evaluation.gp.loo_error_m * 1e3).tolist()
        r["heldout_targets"] = len(evaluation.heldout_targets_m)
        r["learning_curve"] = {
            order: {
                "n_demos": np.asarray(c.n_demos).tolist(),
                "mean_error_mm": (np.asarray(c.mean_error_m) * 1e3).tolist(),
                "median_error_mm": (np.asarray(c.median_error_m) * 1e3).tolist(),
                "demos_to_8mm": c.demos_to_reach(0.008),
            }
            for order, c in evaluation.curves.items()
        }

        with steps.step("camera_skill", "learning the camera-trained skill", 2) as update:
            skill_cam = Skill.from_demonstrations(located, query="camera_endpoint")
            skill_cam.save(out / "skill-camera")
            update(1)
            params = explicit_gp_loo(skill_cam)
            dmps = [skill_cam.dmp_from_parameters(p) for p in params]
            cam_loo = reach_errors(dmps, true_end, sim.kinematics)
            update(2)
        files["skill_camera"] = out / "skill-camera"
        r["camera_skill_demonstrations"] = int(skill_cam.n_demos)
        r["gp_camera_skill_loo_mean_error_mm"] = float(np.mean(cam_loo) * 1e3)
        r["gp_camera_skill_loo_median_error_mm"] = float(np.median(cam_loo) * 1e3)
        r["gp_camera_skill_loo_max_error_mm"] = float(np.max(cam_loo) * 1e3)

        # 8. reaches with the vision in the loop ---------------------------------------------
        candidates = np.asarray(evaluation.heldout_targets_m, dtype=float).reshape(-1, 3)
        choose = (cfg.n_static_targets, skill_true, skill_cam, rig, cfg.seed, cfg.moving_distance_m)
        try:
            targets, p1 = _choose_targets(candidates, *choose)
            r["reach_targets_source"] = "evaluation held-out targets"
        except ExperimentError:
            candidates = _candidate_targets(evaluation, skill_true, demos, cfg.seed)
            targets, p1 = _choose_targets(candidates, *choose)
            r["reach_targets_source"] = "held-out targets and workspace samples"
        n_reach = 2 * len(targets) + 1
        records: dict[str, list[dict[str, Any]]] = {"camera_skill": [], "true_skill": []}
        logs: list[Any] = []
        static_log = None
        with steps.step("reaches", "reaching (vision in the loop)", n_reach) as update:
            k = 0
            for label, skill in (
                ("camera_skill", skill_cam),
                ("true_skill", _Extrapolating(skill_true)),
            ):
                for j, t in enumerate(targets):
                    outcome, log = _reach(sim, skill, rig, TargetPath.static(t), cfg, look_point)
                    records[label].append(_reach_record(outcome, log, sim, t))
                    logs.append(log)
                    if label == "camera_skill" and j == 0:
                        static_log = log
                    k += 1
                    update(k)
            # the moving target: starts at targets[0] when the static reach started its movement
            assert static_log is not None
            reach_rows = np.flatnonzero(static_log.phase == int(ReachPhase.REACH))
            t_start = float(static_log.time_s[reach_rows[0]]) + 0.1 if reach_rows.size else 0.8
            moving = TargetPath([t_start, t_start + cfg.moving_time_s], [targets[0], p1])
            gif_sim = MujocoRobot(
                scene=SceneConfig.paper(**marked_kwargs), record_view_every=cfg.gif_every_ticks
            )
            try:
                outcome, moving_log = _reach(gif_sim, skill_cam, rig, moving, cfg, look_point)
                moving_record = _reach_record(outcome, moving_log, gif_sim, p1)
                gif = gif_sim.recording().write_gif(out / "reach.gif")
            finally:
                gif_sim.close()
            logs.append(moving_log)
            update(n_reach)
        files["gif"] = Path(gif) if gif is not None else out / "reach.gif"
    finally:
        sim.close()

    def mean_of(rows: list[dict[str, Any]]) -> dict[str, float | None]:
        return _stats_mm(
            [np.nan if x["final_error_mm"] is None else x["final_error_mm"] / 1e3 for x in rows]
        )

    for label in ("camera_skill", "true_skill"):
        s = mean_of(records[label])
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
    r["reaches_hand_behind_plate_max_mm"] = max(
        x["hand_behind_plate_max_mm"]
        for x in [*records["camera_skill"], *records["true_skill"], moving_record]
    )
    control = np.concatenate([np.asarray(lg.control_s, dtype=float) for lg in logs])
    cpu = np.concatenate([np.asarray(lg.control_cpu_s, dtype=float) for lg in logs])
    est = np.concatenate([np.asarray(lg.estimate_s, dtype=float) for lg in logs])
    control, cpu = control[np.isfinite(control)], cpu[np.isfinite(cpu)]
    est = est[np.isfinite(est) & (est > 0)]
    r["control_rate_hz"] = float(sim.control_rate_hz)
    r["control_ticks"] = int(control.size)
    r["tick_time_median_ms"] = float(np.median(control) * 1e3)
    r["tick_time_p99_ms"] = float(np.percentile(control, 99) * 1e3)
    r["tick_time_max_ms"] = float(control.max() * 1e3)
    r["tick_cpu_time_median_ms"] = float(np.median(cpu) * 1e3)
    r["tick_cpu_time_p99_ms"] = float(np.percentile(cpu, 99) * 1e3)
    r["tick_budget_ms"] = 1e3 / float(sim.control_rate_hz)
    r["vision_time_median_ms"] = float(np.median(est) * 1e3) if est.size else None
    r["vision_time_p99_ms"] = float(np.percentile(est, 99) * 1e3) if est.size else None
    r["vision_rate_hz"] = float(sim.control_rate_hz) / cfg.vision_every_ticks

    # 9. figures ----------------------------------------------------------------------------
    with steps.step("figures", "drawing the figures", 5) as update:
        figs = {
            "fig2_demonstrations": plots.plot_demonstrations_3d(
                hand_paths(demos), out / "fig2_demonstrations.png"
            ),
        }
        update(1)
        figs["fig4_workspace"] = plots.plot_workspace(
            np.array([d.endpoint for d in demos]), skill_true.workspace, out / "fig4_workspace.png"
        )
        update(2)
        figs["fig5_moving_target"] = plots.plot_moving_target(
            _reach_part(static_log, ReachPhase.REACH), _reach_part(moving_log, ReachPhase.REACH),
            out / "fig5_moving_target.png",
            target_path_m=_known(
                np.asarray(moving_log.true_target_m)[moving_log.phase <= int(ReachPhase.REACH)]
            ),
        )  # fmt: skip
        update(3)
        figs["fig7_camera_shift"] = plots.plot_camera_shift(
            true_end, cam_end, out / "fig7_camera_shift.png"
        )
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
    r["files"]["gif"] = "reach.gif"
    return r, files


def _reach_part(log: Any, phase: Any) -> np.ndarray:
    """The hand path (T, 3) of a log from its first REACH tick to its last (the movement)."""
    rows = np.flatnonzero(log.phase == int(phase))
    hand = log.hand_m
    if rows.size < 2:
        return hand
    return hand[rows[0] : rows[-1] + 1]


def _known(points: Any) -> np.ndarray:
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return p[np.all(np.isfinite(p), axis=1)]


# ----------------------------------------------------------------------------- report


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


def _report(r: dict[str, Any], files: dict[str, Path], out: Path) -> str:
    def num(key: str, digits: int = 1) -> str:
        return _fmt(r.get(key), digits)

    lines = [
        "# gpdmp: the paper's experiment in simulation",
        "",
        f"Run {r['date_utc']}, seed {r['seed']}, {'quick' if r['quick'] else 'full'} mode, "
        f"{r['total_wall_time_s']:.0f} s wall time on {r['machine']['cpu_count']} cores "
        f"({r['machine']['cpu']}), gpdmp {r['versions'].get('gpdmp')}.",
        "",
        "## Beside the paper",
        "",
        "| quantity | paper | gpdmp (simulation) |",
        "|---|---|---|",
    ]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in paper_table_rows(r)]
    lines += [
        "",
        "## Demonstrations (Fig. 2)",
        "",
        f"{r['demonstrations_total']} targets on the plate layout; {r['demonstrations_taught']} taught "
        f"({r['demonstrations_dropped_not_reachable']} out of the arm's reach, "
        f"{r['demonstrations_dropped_not_visible_geometry']} outside the cameras' view); of the "
        f"{r['camera_endpoints_attempted']} whose ball the cameras looked for, "
        f"{r['camera_endpoints_seen']} were seen ({r['camera_endpoints_centred']} centred in the "
        f"right camera, {r['camera_endpoints_at_head_limit']} with the head at the end of its range, "
        f"{r['camera_endpoints_between_eyes']} looked at between the eyes; "
        f"{r['camera_endpoints_outer_side']} of them with the ball on the hand's outer side, where "
        f"the palm hid it between the jaws) and {r['camera_endpoints_not_seen']} were not seen and "
        f"were removed: **{r['demonstrations_kept']} kept** ({r['demonstrations_taught']} - "
        f"{r['camera_endpoints_not_seen']}; the paper: 140 of 148). "
        f"Mean duration {num('demonstration_duration_mean_s', 2)} s. How the endpoints were "
        "located: "
        + ", ".join(f"{k}: {v}" for k, v in r["camera_endpoints_by_method"].items())
        + ". Not seen (endpoint, m): "
        + (
            ", ".join(
                "({:.3f}, {:.3f}, {:.3f})".format(*p) for p in r["camera_endpoints_not_seen_m"]
            )
            or "none"
        )
        + ".",
        "",
        f"The plate stands upright in front of the robot at the teacher's four distances, its "
        f"7 x 7 marks on its face; {r['demonstrations_hand_through_plate']} of the "
        f"{r['demonstrations_taught']} taught hand paths pass behind its face on the way to their "
        f"mark (deepest {num('demonstrations_hand_through_plate_max_mm')} mm).",
        "",
        f"![Fig. 2]({r['figures']['fig2_demonstrations']})",
        "",
        "## Camera calibration",
        "",
        (
            f"{r['calibration_views']} rendered chessboard pairs, tilts up to "
            f"{num('calibration_board_tilt_max_deg', 0)} degrees (the paper: about 45): RMS "
            if r.get("calibration_source") != "given"
            else f"The given calibration ({r['calibration_views']} chessboard pairs): RMS "
        )
        + f"{num('calibration_rms_px', 3)} px, left fx {num('calibration_left_fx_px', 2)} px "
        f"(true {num('calibration_true_fx_px', 2)}), baseline {num('calibration_baseline_mm', 2)} mm "
        "(true 60). Saved as `calibration.json`.",
        "",
        "## Stereo error before correction (Fig. 7)",
        "",
        "The believed rig: the paper's camera mounting (Fig. 3, without the eyes' forward offset), "
        f"head encoder offsets {r['vision_error_model']['head_offset_deg']} degrees, the calibrated "
        f"intrinsics. Ball in the hand at {r['camera_endpoints_located']} final postures, located "
        f"with the cameras: mean **{num('stereo_error_mean_mm')} mm** (median "
        f"{num('stereo_error_median_mm')}, max {num('stereo_error_max_mm')}; the paper: 63 mm), mean "
        f"offset {[round(v, 1) for v in r['stereo_offset_mean_mm']]} mm; the geometric prediction "
        f"(`measure_bias`) is {num('stereo_error_geometric_prediction_mean_mm')} mm.",
        "",
        f"![Fig. 7]({r['figures']['fig7_camera_shift']})",
        "",
        "## Generalization error (paper: 8 mm)",
        "",
        f"Skill learned on {r['demonstrations_kept']} true endpoints (`skill/`); reaching error of "
        f"the generated movement (forward kinematics of the DMP's end) in mm, "
        f"{r['heldout_targets']} held-out targets:",
        "",
        "| method | LOO mean | LOO median | LOO max | held-out mean | held-out median | held-out max |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, label in r["methods"].items():
        lines.append(
            f"| {label} | {num(name + '_loo_mean_error_mm', 2)} | {num(name + '_loo_median_error_mm', 2)} | "
            f"{num(name + '_loo_max_error_mm', 2)} | {num(name + '_heldout_mean_error_mm', 2)} | "
            f"{num(name + '_heldout_median_error_mm', 2)} | {num(name + '_heldout_max_error_mm', 2)} |"
        )
    lines += [
        "",
        f"Camera-trained skill (`skill-camera/`, {r['camera_skill_demonstrations']} demonstrations, "
        "learned on the camera-seen endpoints), leave-one-out against the TRUE endpoints: mean "
        f"{num('gp_camera_skill_loo_mean_error_mm', 2)} mm, median "
        f"{num('gp_camera_skill_loo_median_error_mm', 2)}, max {num('gp_camera_skill_loo_max_error_mm', 2)} mm.",
        "",
        f"![Fig. 4]({r['figures']['fig4_workspace']})",
        "",
    ]
    lines += learning_curve_lines(r)
    lines += [
        "## Reaching in the simulator, vision in the loop",
        "",
        f"Rendered 320 x 240 stereo images, the believed (imperfect) rig, vision every "
        f"{r['config']['vision_every_ticks']} ticks ({num('vision_rate_hz', 0)} Hz), control at "
        f"{num('control_rate_hz', 0)} Hz. Each reach: search, servo, estimate, reach, grasp, return. "
        "The targets are held-out points whose ball stays whole in both images and lies, both where "
        "it is and where the biased cameras see it, inside both skills' workspaces; the "
        "endpoint-trained skill may extrapolate (a filtered estimate near the workspace's edge is "
        "answered, not refused), so that its miss is measured.",
        "",
        "| target (m) | camera-trained skill: error (mm) | grasped | endpoint-trained skill: error (mm) | grasped |",
        "|---|---|---|---|---|",
    ]
    for t, a, b in zip(
        r["reach_targets_m"], r["reaches"]["camera_skill"], r["reaches"]["true_skill"], strict=True
    ):
        lines.append(
            f"| ({t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}) | {_fmt(a['final_error_mm'])} | "
            f"{'yes' if a['grasped'] else 'no'} | {_fmt(b['final_error_mm'])} | "
            f"{'yes' if b['grasped'] else 'no'} |"
        )
    lines += [
        f"| **mean** | **{num('reach_error_camera_skill_mean_mm')}** | "
        f"{r['grasps_camera_skill']} of {r['reaches_camera_skill']} | **{num('reach_error_true_skill_mean_mm')}** | "
        f"{r['grasps_true_skill']} of {r['reaches_true_skill']} |",
        "",
        "### Moving target (Fig. 5)",
        "",
        f"The ball moves {num('moving_target_travel_mm', 0)} mm in {r['moving_target_time_s']} s during "
        f"the reach: final error **{num('moving_target_error_mm')} mm**, "
        f"{r['moving_target_goal_changes']} goal changes, grasped: "
        f"{'yes' if r['moving_target_grasped'] else 'no'}. The GIF shows this reach.",
        "",
        f"![Fig. 5]({r['figures']['fig5_moving_target']})",
        "",
        "![reach](reach.gif)",
        "",
        "### Per-tick time",
        "",
        f"Over {r['control_ticks']} control ticks of every reach (the controller's own work: robot "
        "reads and commands, filter, skill queries, DMP step; without the vision and the physics):",
        "",
        "| | median | p99 | max |",
        "|---|---|---|---|",
        f"| controller, wall clock (ms) | {num('tick_time_median_ms', 3)} | {num('tick_time_p99_ms', 3)} | "
        f"{num('tick_time_max_ms', 3)} |",
        f"| controller, CPU time (ms) | {num('tick_cpu_time_median_ms', 3)} | {num('tick_cpu_time_p99_ms', 3)} | |",
        f"| stereo vision: render + detect + triangulate (ms) | {num('vision_time_median_ms', 1)} | "
        f"{num('vision_time_p99_ms', 1)} | |",
        "",
        f"Tick budget at 120 Hz: {num('tick_budget_ms', 2)} ms.",
        "",
        "## Wall time of each step (s)",
        "",
        "| step | s |",
        "|---|---|",
    ]
    lines += [f"| {k} | {v:.1f} |" for k, v in r["step_wall_time_s"].items()]
    lines += [f"| **total** | **{r['total_wall_time_s']:.1f}** |", "", "## Files", ""]
    lines += [f"- `{v}`" for k, v in r["files"].items()]
    lines += ["- `results.json`, `report.md`", ""]
    v = r["versions"]
    lines.append("Versions: " + ", ".join(f"{k} {x}" for k, x in v.items()) + ".")
    lines.append("")
    return "\n".join(lines)
