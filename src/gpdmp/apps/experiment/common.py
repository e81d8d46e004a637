"""What the HOAP-3 experiment and the experiment for any arm share.

The stage-result base (:class:`StageResult`: a dataclass whose fields are its
``results.json`` entries, in order, beside internal objects the next stages need), the
run's bookkeeping (output folder, progress and wall time, machine and versions, the
JSON-ready conversion and atomic writes), and the stage parts both pipelines do the
same way: storing the demonstrations, removing the unseen ones, the stereo shift of
the camera-seen endpoints, the evaluation's per-method entries, the camera-trained
skill, the reaches and their per-tick timing, the figures.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import platform
import string
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from gpdmp._io import atomic_write_text
from gpdmp.errors import ExperimentError

# ----------------------------------------------------------------------------- stage results


#: The metadata of a stage-result field that the next stages use but ``results.json`` does
#: not hold: ``x: Any = field(repr=False, metadata=INTERNAL)``.
INTERNAL: Mapping[str, bool] = MappingProxyType({"internal": True})


class StageResult:
    """Base of the stages' dataclasses: their ``results.json`` entries are their fields.

    Every field whose metadata is not :data:`INTERNAL` is one entry of ``results.json``, named as
    the field (units in the name) and in the order of the fields.
    """

    def results(self) -> dict[str, Any]:
        """The stage's entries of ``results.json`` (not yet JSON-ready), in order."""
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)  # type: ignore[arg-type]
            if not f.metadata.get("internal")
        }


# ----------------------------------------------------------------------------- bookkeeping


def _fmt(v: Any, digits: int = 1, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:.{digits}f}{unit}"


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


@dataclass
class RunClock:
    """When the run started, on which machine: the run's timing entries of ``results.json``."""

    steps: _Steps
    started_s: float = field(default_factory=time.perf_counter)
    date_utc: str = field(
        default_factory=lambda: _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    )
    machine: dict[str, Any] = field(default_factory=_machine)

    def results(self) -> dict[str, Any]:
        """``step_wall_time_s``, ``total_wall_time_s``, ``date_utc``, ``machine``, ``versions``."""
        return {
            "step_wall_time_s": dict(self.steps.times_s),
            "total_wall_time_s": time.perf_counter() - self.started_s,
            "date_utc": self.date_utc,
            "machine": self.machine,
            "versions": _versions(),
        }


def write_results(
    out: Path, r: dict[str, Any], files: dict[str, Path], report: Callable[[dict[str, Any]], str]
) -> dict[str, Any]:
    """Write ``results.json`` and ``report.md`` (rendered from the results); the JSON-ready results."""
    r = _json_ready(r)
    files["results"] = _write_text(out / "results.json", json.dumps(r, indent=1))
    files["report"] = _write_text(out / "report.md", report(r))
    return r


def file_entries(files: dict[str, Path], out: Path) -> dict[str, str]:
    """The ``files`` entry of ``results.json``: each file relative to the output folder."""
    return {k: str(Path(v).relative_to(out)) if Path(v).is_relative_to(out) else str(v)
            for k, v in files.items()}  # fmt: skip


def _stats_mm(errors_m: Any) -> dict[str, float | None]:
    e = np.asarray(errors_m, dtype=float)
    e = e[np.isfinite(e)] * 1e3
    if e.size == 0:
        return {"mean": None, "median": None, "max": None}
    return {"mean": float(e.mean()), "median": float(np.median(e)), "max": float(e.max())}


def _known(points: Any) -> np.ndarray:
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return p[np.all(np.isfinite(p), axis=1)]


def _reach_part(log: Any, phase: Any) -> np.ndarray:
    """The hand path (T, 3) of a log from its first REACH tick to its last (the movement)."""
    rows = np.flatnonzero(log.phase == int(phase))
    hand = log.hand_m
    if rows.size < 2:
        return hand
    return hand[rows[0] : rows[-1] + 1]


# ----------------------------------------------------------------------------- shared stage parts


def store_demonstrations(db_path: Path, demonstrations: Sequence[Any]) -> list[Any]:
    """A fresh ``demonstrations.db`` holding ``demonstrations``; the stored ones (with ids)."""
    from gpdmp.learning.database import MovementDatabase

    for suffix in ("", "-wal", "-shm", "-journal"):
        p = Path(str(db_path) + suffix)
        if p.exists():
            p.unlink()
    with MovementDatabase(db_path) as db:
        db.add_many(demonstrations)
        return db.all()


def keep_seen(db_path: Path, seen: dict[int, np.ndarray | None]) -> list[Any]:
    """Remove the demonstrations whose ball was not seen, store the camera-seen endpoints.

    ``seen`` maps a demonstration id to its camera-seen endpoint (None: not seen).
    Returns the demonstrations kept.
    """
    from gpdmp.learning.database import MovementDatabase

    with MovementDatabase(db_path) as db:
        for i, p in seen.items():
            if p is None:
                db.delete(i)
        db.set_camera_endpoints({i: p for i, p in seen.items() if p is not None})
        return db.all()


@dataclass(frozen=True, eq=False)
class StereoShift:
    """The camera-seen endpoints against the true ones, of the located demonstrations."""

    located: list[Any]
    true_end_m: np.ndarray
    camera_end_m: np.ndarray

    @classmethod
    def of(cls, demos: Sequence[Any]) -> StereoShift:
        located = [d for d in demos if d.camera_endpoint is not None]
        true_end = np.array([d.endpoint for d in located])
        cam_end = np.array([d.camera_endpoint for d in located])
        return cls(located, true_end, cam_end)

    @property
    def shift_m(self) -> np.ndarray:
        return np.linalg.norm(self.camera_end_m - self.true_end_m, axis=1)

    @property
    def offset_mean_mm(self) -> list[float]:
        return ((self.camera_end_m - self.true_end_m).mean(axis=0) * 1e3).tolist()


def method_entries(evaluation: Any) -> dict[str, Any]:
    """``{method}_{loo,heldout}_{mean,median,max}_error_mm`` of every evaluated method."""
    r: dict[str, Any] = {}
    for name, m in evaluation.methods.items():
        for part in ("loo", "heldout"):
            res = getattr(m, part)
            r[f"{name}_{part}_mean_error_mm"] = res.mean_error_mm
            r[f"{name}_{part}_median_error_mm"] = res.median_error_mm
            r[f"{name}_{part}_max_error_mm"] = res.max_error_mm
    return r


def curve_entries(evaluation: Any, *, median: bool) -> dict[str, Any]:
    """The ``learning_curve`` entry: per order, the sizes and errors (mm), demos to 8 mm."""
    out: dict[str, Any] = {}
    for order, c in evaluation.curves.items():
        entry: dict[str, Any] = {
            "n_demos": np.asarray(c.n_demos).tolist(),
            "mean_error_mm": (np.asarray(c.mean_error_m) * 1e3).tolist(),
        }
        if median:
            entry["median_error_mm"] = (np.asarray(c.median_error_m) * 1e3).tolist()
        entry["demos_to_8mm"] = c.demos_to_reach(0.008)
        out[order] = entry
    return out


def save_evaluation(evaluation: Any, out: Path) -> Path:
    """``evaluation.json``: everything the evaluation computed."""
    return _write_text(
        out / "evaluation.json", json.dumps(_json_ready(evaluation.to_dict()), indent=1)
    )


def camera_skill_loo(
    shift: StereoShift,
    kinematics: Any,
    path: Path,
    update: Callable[..., None],
    **skill_options: Any,
) -> tuple[Any, np.ndarray]:
    """The camera-trained skill (saved to ``path``) and its LOO errors against the TRUE endpoints, m.

    The skill learns from the camera-seen endpoints; each left-out demonstration's
    generated movement is scored against where the ball really was.
    """
    from gpdmp.apps.evaluation import explicit_gp_loo, reach_errors
    from gpdmp.learning.skill import Skill

    skill = Skill.from_demonstrations(shift.located, query="camera_endpoint", **skill_options)
    skill.save(path)
    update(1)
    params = explicit_gp_loo(skill)
    dmps = [skill.dmp_from_parameters(p) for p in params]
    errors = reach_errors(dmps, shift.true_end_m, kinematics)
    update(2)
    return skill, errors


@dataclass(frozen=True, eq=False)
class CameraSkill(StageResult):
    """The camera-trained skill (``skill-camera/``), its LOO against the TRUE endpoints."""

    camera_skill_demonstrations: int
    gp_camera_skill_loo_mean_error_mm: float
    gp_camera_skill_loo_median_error_mm: float
    gp_camera_skill_loo_max_error_mm: float
    skill: Any = field(repr=False, metadata=INTERNAL)


# ----------------------------------------------------------------------------- reaches


def reach_record(
    outcome: Any, log: Any, robot: Any, target_m: Any, extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    """One reach's entry of ``results.json`` (``extra`` goes before its duration)."""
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
        **(extra or {}),
        "duration_s": float(log.time_s[-1] - log.time_s[0]) if len(log) else None,
    }


#: One reach: (skill, target) -> (its record, its log).
ReachOne = Callable[[Any, np.ndarray], tuple[dict[str, Any], Any]]


def static_reaches(
    plan: Sequence[tuple[str, Any, Sequence[np.ndarray]]],
    reach_one: ReachOne,
    update: Callable[..., None],
) -> tuple[dict[str, list[dict[str, Any]]], list[Any], Any]:
    """Reach every (label, skill, targets) of ``plan``: the records by label, the logs, and
    the log of the first reach (the start of the moving target)."""
    records: dict[str, list[dict[str, Any]]] = {label: [] for label, _, _ in plan}
    logs: list[Any] = []
    first_log = None
    for label, skill, targets in plan:
        for t in targets:
            record, log = reach_one(skill, t)
            records[label].append(record)
            logs.append(log)
            if first_log is None:
                first_log = log
            update(len(logs))
    assert first_log is not None
    return records, logs, first_log


def moving_start_s(static_log: Any, fallback_s: float) -> float:
    """When the moving target starts: 0.1 s after the static reach started its movement."""
    from gpdmp.reach.controller import ReachPhase

    rows = np.flatnonzero(static_log.phase == int(ReachPhase.REACH))
    return float(static_log.time_s[rows[0]]) + 0.1 if rows.size else fallback_s


@dataclass(frozen=True, eq=False)
class Reaches(StageResult):
    """The static reaches with both skills and the moving-target reach."""

    records: dict[str, list[dict[str, Any]]]
    targets_m: np.ndarray
    moving_end_m: np.ndarray
    moving_time_s: float
    moving_record: dict[str, Any]
    logs: list[Any] = field(repr=False, metadata=INTERNAL)
    static_log: Any = field(repr=False, metadata=INTERNAL)
    moving_log: Any = field(repr=False, metadata=INTERNAL)

    def results(self) -> dict[str, Any]:
        r: dict[str, Any] = {}
        for label in ("camera_skill", "true_skill"):
            rows = self.records[label]
            errs = [np.nan if x["final_error_mm"] is None else x["final_error_mm"] / 1e3
                    for x in rows]  # fmt: skip
            s = _stats_mm(errs)
            r[f"reach_error_{label}_mean_mm"] = s["mean"]
            r[f"reach_error_{label}_max_mm"] = s["max"]
            r[f"reach_error_{label}_per_target_mm"] = [x["final_error_mm"] for x in rows]
            r[f"reaches_{label}"] = len(rows)
            r[f"reaches_done_{label}"] = sum(x["reach_done"] for x in rows)
            r[f"grasps_{label}"] = sum(x["grasped"] for x in rows)
        moving = self.moving_record
        r["reach_targets_m"] = self.targets_m.tolist()
        r["reaches"] = self.records
        r["moving_target_error_mm"] = moving["final_error_mm"]
        r["moving_target_travel_mm"] = float(
            np.linalg.norm(self.moving_end_m - self.targets_m[0]) * 1e3
        )
        r["moving_target_time_s"] = self.moving_time_s
        r["moving_target_goal_changes"] = moving["goal_changes"]
        r["moving_target_grasped"] = bool(moving["grasped"])
        r["moving_target_reach"] = moving
        return r

    def all_records(self) -> list[dict[str, Any]]:
        """Every reach's record: the static ones, then the moving one."""
        return [*self.records["camera_skill"], *self.records["true_skill"], self.moving_record]


@dataclass(frozen=True)
class TickTiming(StageResult):
    """The controller's per-tick time and the vision's per-pair time over every reach."""

    control_rate_hz: float
    control_ticks: int
    tick_time_median_ms: float
    tick_time_p99_ms: float
    tick_time_max_ms: float
    tick_cpu_time_median_ms: float
    tick_cpu_time_p99_ms: float
    tick_budget_ms: float
    vision_time_median_ms: float | None
    vision_time_p99_ms: float | None
    vision_rate_hz: float

    @classmethod
    def of(cls, logs: Sequence[Any], control_rate_hz: float, vision_every_ticks: int) -> TickTiming:
        control = np.concatenate([np.asarray(lg.control_s, dtype=float) for lg in logs])
        cpu = np.concatenate([np.asarray(lg.control_cpu_s, dtype=float) for lg in logs])
        est = np.concatenate([np.asarray(lg.estimate_s, dtype=float) for lg in logs])
        control, cpu = control[np.isfinite(control)], cpu[np.isfinite(cpu)]
        est = est[np.isfinite(est) & (est > 0)]
        rate = float(control_rate_hz)
        return cls(
            control_rate_hz=rate,
            control_ticks=int(control.size),
            tick_time_median_ms=float(np.median(control) * 1e3),
            tick_time_p99_ms=float(np.percentile(control, 99) * 1e3),
            tick_time_max_ms=float(control.max() * 1e3),
            tick_cpu_time_median_ms=float(np.median(cpu) * 1e3),
            tick_cpu_time_p99_ms=float(np.percentile(cpu, 99) * 1e3),
            tick_budget_ms=1e3 / rate,
            vision_time_median_ms=float(np.median(est) * 1e3) if est.size else None,
            vision_time_p99_ms=float(np.percentile(est, 99) * 1e3) if est.size else None,
            vision_rate_hz=rate / vision_every_ticks,
        )


# ----------------------------------------------------------------------------- figures


@dataclass(frozen=True, eq=False)
class FigureInputs:
    """What the figures show: demonstrated hand paths, endpoints, reaches, learning curves."""

    hand_paths_m: list[np.ndarray]
    endpoints_m: np.ndarray
    workspace: Any
    shift: StereoShift
    reaches: Reaches
    curves: dict[str, Any]


#: The figures, in their order: (kind, file stem). The HOAP-3 names them by the paper's figures.
FigureNames = Sequence[tuple[str, str]]


def draw_figures(
    inputs: FigureInputs, names: FigureNames, out: Path, update: Callable[..., None]
) -> dict[str, Path]:
    """Draw each figure of ``names`` to ``out/<stem>.png``; file stem -> path (none without curves)."""
    from gpdmp.apps import plots
    from gpdmp.reach.controller import ReachPhase

    def draw(kind: str, path: Path) -> Path | None:
        if kind == "demonstrations":
            return plots.plot_demonstrations_3d(inputs.hand_paths_m, path)
        if kind == "workspace":
            return plots.plot_workspace(inputs.endpoints_m, inputs.workspace, path)
        if kind == "camera_shift":
            return plots.plot_camera_shift(inputs.shift.true_end_m, inputs.shift.camera_end_m, path)
        if kind == "moving_target":
            moving = inputs.reaches.moving_log
            return plots.plot_moving_target(
                _reach_part(inputs.reaches.static_log, ReachPhase.REACH),
                _reach_part(moving, ReachPhase.REACH),
                path,
                target_path_m=_known(
                    np.asarray(moving.true_target_m)[moving.phase <= int(ReachPhase.REACH)]
                ),
            )
        if kind == "learning_curve":
            return plots.plot_learning_curve(inputs.curves, path) if inputs.curves else None
        raise ValueError(f"unknown figure kind {kind!r}")  # pragma: no cover

    figs: dict[str, Path] = {}
    for i, (kind, stem) in enumerate(names):
        path = draw(kind, out / f"{stem}.png")
        if path is not None:
            figs[stem] = Path(path)
        update(i + 1)
    return figs


# ----------------------------------------------------------------------------- report templates


class _ReportFormatter(string.Formatter):
    """``str.format`` for the report templates: a number with a format spec that is missing
    or not finite reads ``n/a``; every field must exist (a typo is a KeyError)."""

    def format_field(self, value: Any, format_spec: str) -> str:
        if format_spec and (
            value is None or (isinstance(value, float) and not math.isfinite(value))
        ):
            return "n/a"
        return format(value, format_spec)


def render_template(template: str, results: dict[str, Any], derived: dict[str, Any]) -> str:
    """Fill a report template: its fields are the entries of ``results`` (``{key:.2f}``,
    ``{figures[workspace]}``) and the ``derived`` texts (tables and sentences built in code)."""
    clash = set(results) & set(derived)
    if clash:  # pragma: no cover - a programming error
        raise ValueError(f"derived report fields shadow results entries: {sorted(clash)}")
    return _ReportFormatter().vformat(template, (), {**results, **derived})
