"""What an evaluation measured: error statistics, per-method rows, learning curves, the result.

Errors are metres in every array (``*_m``) and millimetres in the summaries (``*_mm``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpdmp.learning.skill import Skill

__all__ = ["PAPER_ERROR_MM", "ErrorStats", "EvaluationResult", "LearningCurve", "MethodResult"]

#: The paper's mean generalization error (Sec. IV), millimetres.
PAPER_ERROR_MM = 8.0


@dataclass(frozen=True)
class ErrorStats:
    """Summary of reaching errors, millimetres."""

    n: int
    mean_error_mm: float
    median_error_mm: float
    p90_error_mm: float
    max_error_mm: float

    @classmethod
    def of(cls, errors_m: Any) -> ErrorStats:
        """Statistics of errors given in metres (NaN for an empty array)."""
        e = np.asarray(errors_m, dtype=float).ravel() * 1000.0
        if e.size == 0:
            return cls(0, math.nan, math.nan, math.nan, math.nan)
        return cls(
            int(e.size),
            float(e.mean()),
            float(np.median(e)),
            float(np.percentile(e, 90)),
            float(e.max()),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN becomes None)."""
        return {k: _json_float(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True, eq=False)
class MethodResult:
    """Reaching errors of one method (GP or a baseline).

    Attributes
    ----------
    name
        Key: ``"gp"`` (the paper's pure GP), ``"gp_refined"`` (the GP with the
        opt-in kinematic refinement), ``"gp_calibrated"``, ``"gp_canonical"``,
        ``"gp_canonical_calibrated"`` (the redundancy methods; all four use
        the imperfect model by default), ``"nearest"``, ``"lwr"``, ``"shared_gp"``,
        or the name of another registered method (:func:`register_method`).
    label
        Human-readable description (what was used).
    loo_error_m
        Leave-one-out error of each demonstration (n,), metres.
    heldout_error_m
        Error at each held-out target (h,), metres.
    fit_time_s
        Time to fit the method on all demonstrations, seconds.
    details
        Method settings (bandwidth, backend, hyperparameters, ...), JSON-ready.
    """

    name: str
    label: str
    loo_error_m: np.ndarray
    heldout_error_m: np.ndarray
    fit_time_s: float
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def loo(self) -> ErrorStats:
        """Leave-one-out statistics, mm."""
        return ErrorStats.of(self.loo_error_m)

    @property
    def heldout(self) -> ErrorStats:
        """Held-out statistics, mm."""
        return ErrorStats.of(self.heldout_error_m)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, errors in mm."""
        return {
            "label": self.label,
            "loo": self.loo.to_dict(),
            "heldout": self.heldout.to_dict(),
            "loo_errors_mm": (self.loo_error_m * 1000).round(4).tolist(),
            "heldout_errors_mm": (self.heldout_error_m * 1000).round(4).tolist(),
            "fit_time_s": round(self.fit_time_s, 4),
            "details": self.details,
        }


@dataclass(frozen=True, eq=False)
class LearningCurve:
    """Held-out reaching error against the number of demonstrations, for one order.

    Attributes
    ----------
    order
        ``"grid"``, ``"random"``, ``"active"`` or ``"active_ivr"``.
    n_demos
        Numbers of demonstrations (k,).
    mean_error_m, median_error_m, max_error_m
        Held-out error statistics at each size (k,), metres.
    picked
        Indices (into the pool) of the demonstrations, in the order they were used.
    """

    order: str
    n_demos: np.ndarray
    mean_error_m: np.ndarray
    median_error_m: np.ndarray
    max_error_m: np.ndarray
    picked: np.ndarray

    def demos_to_reach(self, threshold_m: float) -> int | None:
        """Fewest demonstrations at which the mean error is at or below ``threshold_m`` (or None)."""
        ok = np.flatnonzero(self.mean_error_m <= threshold_m)
        return int(self.n_demos[ok[0]]) if ok.size else None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, errors in mm."""
        return {
            "n_demos": self.n_demos.tolist(),
            "mean_error_mm": (self.mean_error_m * 1000).round(4).tolist(),
            "median_error_mm": (self.median_error_m * 1000).round(4).tolist(),
            "max_error_mm": (self.max_error_m * 1000).round(4).tolist(),
            "demos_to_reach_paper_8mm": self.demos_to_reach(PAPER_ERROR_MM / 1000),
            "demos_to_reach": {
                f"{mm:g}_mm": self.demos_to_reach(mm / 1000) for mm in (3.0, 5.0, 8.0, 10.0, 15.0)
            },
            "picked": self.picked.tolist(),
        }


@dataclass(frozen=True, eq=False)
class EvaluationResult:
    """Everything :func:`evaluate_skill` measured.

    Attributes
    ----------
    methods
        Method key -> :class:`MethodResult`, in the registry's order (``"gp"``
        first, then the kinematics-using GPs when measured, then the baselines).
    curves
        Order -> :class:`LearningCurve` (empty when the curve was not asked for).
    loo_targets_m
        The demonstrations' true endpoints (n, 3), metres.
    loo_queries_m
        What the skill was asked for them (n, 3): the endpoints, or the
        camera-seen endpoints.
    heldout_targets_m
        The held-out targets (h, 3), metres.
    timing_s
        Seconds per stage (``fit_dmps``, ``heldout_demos``, ``gp``, ``gp_refined``,
        ``gp_redundancy``, ``baselines``, ``learning_curve``, ``total``; a method's
        time goes to its :attr:`EvaluationMethod.stage`).
    settings
        Seed, quick mode, query kind, sizes, backends, the GP's LOO check, and
        ``heldout_selection``: how many workspace candidates were drawn and
        rejected (near a training query, unreachable, not visible).
    skill
        The GP skill fitted on all demonstrations (its workspace for Fig. 4).
    """

    methods: dict[str, MethodResult]
    curves: dict[str, LearningCurve]
    loo_targets_m: np.ndarray
    loo_queries_m: np.ndarray
    heldout_targets_m: np.ndarray
    timing_s: dict[str, float]
    settings: dict[str, Any]
    skill: Skill | None = None

    @property
    def gp(self) -> MethodResult:
        """The GP skill's result."""
        return self.methods["gp"]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (what ``gpdmp evaluate`` writes to ``evaluation.json``)."""
        return {
            "settings": self.settings,
            "paper_error_mm": PAPER_ERROR_MM,
            "methods": {k: m.to_dict() for k, m in self.methods.items()},
            "learning_curves": {k: c.to_dict() for k, c in self.curves.items()},
            "loo_targets_m": self.loo_targets_m.round(6).tolist(),
            "heldout_targets_m": self.heldout_targets_m.round(6).tolist(),
            "timing_s": {k: round(v, 3) for k, v in self.timing_s.items()},
        }

    def table(self) -> str:
        """The evaluation table (plain text): mean / median / max error per method, mm."""
        n = len(self.loo_targets_m)
        h = len(self.heldout_targets_m)
        lines = [
            f"Reaching error (mm): {n} demonstrations, {h} held-out targets, "
            f"query={self.settings.get('query')}, seed {self.settings.get('seed')}"
            + (" (quick)" if self.settings.get("quick") else ""),
        ]
        width = max(len(m.label) for m in self.methods.values())
        head = f"{'method':<{width}} | {'LOO mean':>8} {'median':>7} {'max':>7} | {'held-out mean':>13} {'median':>7} {'max':>7}"
        lines += [head, "-" * len(head)]
        for m in self.methods.values():
            lo, ho = m.loo, m.heldout
            lines.append(
                f"{m.label:<{width}} | {_fmt(lo.mean_error_mm):>8} {_fmt(lo.median_error_mm):>7} "
                f"{_fmt(lo.max_error_mm):>7} | {_fmt(ho.mean_error_mm):>13} "
                f"{_fmt(ho.median_error_mm):>7} {_fmt(ho.max_error_mm):>7}"
            )
        lines.append(f"(paper: {PAPER_ERROR_MM:.0f} mm mean)")
        sel = self.settings.get("heldout_selection") or {}
        if "candidates" in sel:
            lines.append(
                f"held-out targets: {sel['candidates']} candidates drawn in the workspace, "
                f"{sel['near_training']} within 1 cm of a training query, "
                f"{sel['unreachable']} unreachable (inside the envelope, beyond the arm's "
                f"reach or joint ranges), {sel.get('not_visible', 0)} not visible; "
                f"{sel.get('demonstrated', sel['kept'])} demonstrated"
            )
        if self.curves:
            lines.append("")
            lines.append(
                "Learning curve: mean held-out error (mm) against the number of demonstrations"
            )
            sizes = sorted({int(s) for c in self.curves.values() for s in c.n_demos})
            lines.append(f"{'order':<8} | " + " ".join(f"{s:>6d}" for s in sizes) + " | to 8 mm")
            for name, c in self.curves.items():
                by = {int(s): e for s, e in zip(c.n_demos, c.mean_error_m, strict=True)}
                cells = " ".join(f"{by[s] * 1000:6.2f}" if s in by else f"{'':>6}" for s in sizes)
                reach = c.demos_to_reach(PAPER_ERROR_MM / 1000)
                lines.append(f"{name:<8} | {cells} | {reach if reach is not None else 'never'}")
        check = self.settings.get("gp_loo_check")
        if check:
            lines.append("")
            lines.append(
                f"GP LOO: {self.gp.details.get('loo')}; closed form (R&W 5.12) vs explicit refit on "
                f"{check['n_points']} points: largest difference {check['max_difference_mm']:.3f} mm "
                f"(mean function {check['mean_function']!r})"
            )
        lines.append("time: " + ", ".join(f"{k} {v:.1f} s" for k, v in self.timing_s.items()))
        return "\n".join(lines)

    def print_table(self, file: Any = None) -> None:
        """Print :meth:`table` (to ``file``, default standard output)."""
        print(self.table(), file=file)


def _fmt(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.2f}"


def _json_float(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
