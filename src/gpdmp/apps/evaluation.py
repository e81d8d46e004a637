"""Evaluation of the reaching skill: how far from the target does the hand end?

The paper reports one number for its generalization (Sec. IV): the GP "causes the
average error of 8 mm". This module measures that error, and the same error for
the usual alternatives on the same data, so that the claim can be checked:

* the **reaching error** of a movement is the distance between the target and the
  hand at the end of the generated movement: the forward kinematics of the final
  state of the DMP (eqs. 10-11) rolled out at 120 Hz for its predicted duration;
* **leave-one-out** over the demonstrations: each demonstration's movement is
  predicted from the others and compared with its true endpoint. For the GP the
  closed form of Rasmussen & Williams (eq. 5.12) gives the held-out parameters
  (hyperparameters and preprocessing at their full-data values, as R&W 5.4.2);
  :func:`explicit_gp_loo` refits on a few points to check it;
* **held-out targets** spread through the learned workspace, not on the
  demonstration grid: new synthetic demonstrations (:mod:`gpdmp.teach.hoap3`) at random
  points of the workspace that the arm can reach within its joint ranges and the
  cameras can see (:func:`draw_heldout_targets` counts the rejected candidates);
  their endpoint (the forward kinematics of the recorded final angles, so always
  reachable) is the target;
* the **kinematics-using methods** (beyond the paper) next to the pure GP, which
  stays the paper's method: the kinematic refinement (``gp_refined``) and the
  redundancy methods of :mod:`gpdmp.robot.redundancy` (``gp_calibrated``,
  ``gp_canonical``, ``gp_canonical_calibrated``). On the HOAP-3 they use an
  **imperfect model** of it by default (:func:`gpdmp.robot.redundancy.imperfect_hoap3`:
  joint zeros about 1 degree off, link lengths about 2 mm off) and are scored
  with the true HOAP-3, so that no method is scored by the kinematics it uses
  (``model_kinematics="exact"`` gives them the true arm, labelled "exact model
  (not a fair comparison)"); the GP rows go through :func:`gpdmp.learning.skill.reach_error`
  and :func:`gpdmp.learning.skill.loo_reach_error`;
* **baselines** on the same data: the nearest demonstration (its own DMP with its
  own goal), locally weighted regression of the parameters (Ude et al. 2010;
  bandwidth by leave-one-out) and a GP with one kernel shared by all outputs
  (scikit-learn's :class:`~sklearn.gaussian_process.GaussianProcessRegressor`
  when it is installed, else gpdmp's GP with ``groups="shared"``);
* a **learning curve**: held-out error against the number of demonstrations, with
  the demonstrations taken in grid order, in random order, and in the order
  active learning picks them (:meth:`gpdmp.learning.skill.Skill.suggest_targets` on the
  remaining demonstrations' targets).

**Any arm** (``kinematics=`` an arm of the :mod:`gpdmp.robot.arm` protocol, not the
HOAP-3): the errors are scored with that arm; the held-out demonstrations come
from its own teacher (:mod:`gpdmp.teach.arm`, targets inside its layout region,
or ``heldout_teacher=``); ``model_kinematics=`` is the kinematic model the
methods use (e.g. an imperfect model of the arm,
:func:`gpdmp.robot.redundancy.imperfect_model`), so that a method that uses a model is
not scored by that same model; and the **redundancy methods** of
:mod:`gpdmp.robot.redundancy` get their rows (``gp_calibrated``: refinement aimed at
the model's image of the target; ``gp_canonical``: the GP on canonical
null-space goals; ``gp_canonical_calibrated``: both).

**Sensitivity to the teacher**: :func:`swivel_sweep` teaches the paper's set at
several elbow-swivel jitters and seeds and tabulates the GP, the best method and
the baselines (:class:`SweepResult`).

Units: metres in every array (``*_m``), millimetres only in the summaries
(``*_mm``).

Examples
--------
>>> from gpdmp.teach.hoap3 import teach_paper_set              # doctest: +SKIP
>>> from gpdmp.apps.evaluation import evaluate_skill          # doctest: +SKIP
>>> result = evaluate_skill(teach_paper_set(0).demonstrations, quick=True)  # doctest: +SKIP
>>> print(result.table())                                # doctest: +SKIP
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpdmp.core.dmp import DMP
from gpdmp.core.gp import GaussianProcess
from gpdmp.errors import RobotError, SkillError
from gpdmp.learning.skill import Skill, loo_reach_error, reach_error, refine_goals
from gpdmp.robot.hoap3 import HOAP3

__all__ = [
    "PAPER_ERROR_MM",
    "SWEEP_METHODS",
    "ErrorStats",
    "EvaluationResult",
    "HeldoutDraw",
    "LearningCurve",
    "LocallyWeightedRegression",
    "MethodResult",
    "NearestDemonstration",
    "SharedKernelGP",
    "SweepResult",
    "draw_heldout_targets",
    "evaluate_skill",
    "explicit_gp_loo",
    "explicit_gp_loo_gp",
    "hand_paths",
    "heldout_demonstrations",
    "integrated_variance_picks",
    "learning_curve",
    "reach_errors",
    "swivel_sweep",
]

#: The paper's mean generalization error (Sec. IV), millimetres.
PAPER_ERROR_MM = 8.0
#: Method keys, in table order.
METHODS = (
    "gp",
    "gp_refined",
    "gp_calibrated",
    "gp_canonical",
    "gp_canonical_calibrated",
    "nearest",
    "lwr",
    "shared_gp",
)
#: Learning-curve orders; the active ones start from the random order's first picks.
ORDERS = ("grid", "random", "active", "active_ivr")
ACTIVE_ORDERS = ("active", "active_ivr")
#: Shortest duration a baseline's prediction is clamped to, seconds.
_MIN_DURATION_S = 0.05

ProgressCallback = Callable[[str, int, int], None]
#: ``(n, seed, exclude_m) -> (held-out demonstrations, counts)``
HeldoutTeacher = Callable[[int, int, np.ndarray], tuple[Sequence[Any], dict[str, Any]]]


def _is_arm(kin: Any) -> bool:
    """Whether ``kin`` follows the arm protocol far enough for :mod:`gpdmp.teach.arm`."""
    return all(
        hasattr(kin, a)
        for a in (
            "n_joints",
            "joint_names",
            "joint_limits_rad",
            "initial_posture_rad",
            "forward_kinematics",
            "jacobian",
        )
    )


# ----------------------------------------------------------------------------- results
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
        the imperfect model by default), ``"nearest"``, ``"lwr"`` or ``"shared_gp"``.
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
        Method key -> :class:`MethodResult` (``"gp"`` first, then ``"gp_refined"``
        when measured, then the baselines).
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
        ``baselines``, ``learning_curve``, ``total``).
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


# ----------------------------------------------------------------------------- rollouts
def _duration_range(skill: Skill) -> tuple[float, float]:
    known = skill.parameters[:, skill.layout.duration]
    lo = max(_MIN_DURATION_S, 0.5 * float(known.min()))
    return lo, max(lo, 2.0 * float(known.max()))


def _dmp_from(skill: Skill, params: np.ndarray, limits: tuple[float, float]) -> DMP:
    """The DMP of a predicted parameter vector, its duration clamped to ``limits`` (s).

    A regressor far from its data can predict a duration that is negative or
    absurdly long. The DMP's path is invariant to its duration (eqs. 9-11 in
    ``t / tau``), so the final state, hence the reaching error, does not depend on
    it: the duration is clamped to ``[0.5 min, 2 max]`` of the demonstrated
    durations only so that every rollout can be played and stays short.
    """
    p = np.array(params, dtype=float)
    dur = skill.layout.duration
    lo, hi = limits
    p[dur] = min(max(p[dur], lo), hi) if np.isfinite(p[dur]) else hi
    return skill.dmp_from_parameters(p)


def reach_errors(
    dmps: Sequence[DMP], truths_m: Any, kinematics: Any, *, rate_hz: float = 120.0
) -> np.ndarray:
    """Reaching error of each DMP (q,), metres, for DMPs that are not a skill's answer.

    The distance between ``truths_m[i]`` and the forward kinematics of the final
    state of ``dmps[i]`` rolled out at ``rate_hz`` for its duration: the error of
    :func:`gpdmp.learning.skill.reach_error`, for a list of DMPs (the baselines, explicit
    leave-one-out refits). A skill's own answers are measured with
    :func:`gpdmp.learning.skill.reach_error` / :func:`gpdmp.learning.skill.loo_reach_error`.
    """
    truth = np.asarray(truths_m, dtype=float).reshape(-1, 3)
    if len(dmps) != len(truth):
        raise SkillError(f"got {len(dmps)} DMPs but {len(truth)} targets")
    if not len(dmps):
        return np.zeros(0)
    ends = np.stack([d.rollout(1.0 / rate_hz)[-1] for d in dmps])
    hand = np.asarray(kinematics.forward_kinematics(ends))
    return np.linalg.norm(hand - truth, axis=1)


def _param_errors(
    skill: Skill, params: np.ndarray, truths: np.ndarray, kinematics: Any, rate_hz: float
) -> np.ndarray:
    limits = _duration_range(skill)
    dmps = [_dmp_from(skill, p, limits) for p in params]
    return reach_errors(dmps, truths, kinematics, rate_hz=rate_hz)


# ----------------------------------------------------------------------------- baselines
class NearestDemonstration:
    """Baseline: play the demonstration whose query is nearest the target (its own DMP).

    Parameters
    ----------
    queries
        Training queries (n, 3), metres.
    dmps
        Each demonstration's DMP (its own start, goal, weights and duration).
    """

    def __init__(self, queries: Any, dmps: Sequence[DMP]) -> None:
        self.queries = np.asarray(queries, dtype=float).reshape(-1, 3)
        self.dmps = list(dmps)
        if len(self.dmps) != len(self.queries) or len(self.dmps) < 2:
            raise SkillError("nearest demonstration needs n >= 2 queries and as many DMPs")

    def nearest(self, targets: Any, *, exclude_self: bool = False) -> np.ndarray:
        """Index of the nearest demonstration for each target (q,)."""
        t = np.asarray(targets, dtype=float).reshape(-1, 3)
        d = np.linalg.norm(t[:, None, :] - self.queries[None, :, :], axis=-1)
        if exclude_self:
            np.fill_diagonal(d, np.inf)
        return np.argmin(d, axis=1)

    def predict(self, targets: Any) -> list[DMP]:
        """The nearest demonstration's DMP for each target."""
        return [self.dmps[i] for i in self.nearest(targets)]

    def loo(self) -> list[DMP]:
        """For each demonstration, the nearest *other* demonstration's DMP."""
        return [self.dmps[i] for i in self.nearest(self.queries, exclude_self=True)]


class LocallyWeightedRegression:
    """Baseline: locally weighted linear regression of the parameter field (Ude et al. 2010).

    For a query ``x*`` every demonstration gets the weight
    ``w_i = exp(-|x_i - x*|^2 / (2 h^2))`` and the parameters are fitted by
    weighted least squares with a model linear in ``x - x*`` (a small ridge on the
    slopes keeps sparse neighbourhoods stable); the prediction is the intercept.

    Parameters
    ----------
    queries, params
        Training queries (n, 3), metres, and parameter vectors (n, P).
    bandwidth_m
        Kernel width h, metres; ``None`` chooses it from ``bandwidths_m`` by
        leave-one-out (of ``score``, default the mean squared standardised
        parameter error).
    bandwidths_m
        Candidate widths, metres.
    ridge
        Ridge factor on the slopes, relative to the weighted spread of the queries.
    score
        Function of the leave-one-out parameters (n, P) returning a number to
        minimise (e.g. the mean reaching error).
    """

    def __init__(
        self,
        queries: Any,
        params: Any,
        *,
        bandwidth_m: float | None = None,
        bandwidths_m: Sequence[float] | None = None,
        ridge: float = 1e-3,
        score: Callable[[np.ndarray], float] | None = None,
    ) -> None:
        self.queries = np.asarray(queries, dtype=float).reshape(-1, 3)
        self.params = np.asarray(params, dtype=float)
        if self.params.ndim != 2 or len(self.params) != len(self.queries) or len(self.queries) < 2:
            raise SkillError("LWR needs n >= 2 queries (n, 3) and parameters (n, P)")
        self.ridge = float(ridge)
        self.bandwidths_m = np.asarray(
            bandwidths_m if bandwidths_m is not None else np.geomspace(0.01, 0.3, 16), dtype=float
        )
        self.scores: dict[float, float] = {}
        if bandwidth_m is None:
            if score is None:
                scale = self.params.std(axis=0)
                scale[scale == 0] = 1.0

                def score(p: np.ndarray) -> float:
                    return float(np.mean(((p - self.params) / scale) ** 2))

            for h in self.bandwidths_m:
                self.bandwidth_m = float(h)
                self.scores[float(h)] = float(score(self.loo()))
            bandwidth_m = min(self.scores, key=lambda k: self.scores[k])
        if not (math.isfinite(bandwidth_m) and bandwidth_m > 0):
            raise SkillError(f"bandwidth_m must be positive, got {bandwidth_m}")
        self.bandwidth_m = float(bandwidth_m)

    def _solve(self, targets: np.ndarray, exclude_self: bool) -> np.ndarray:
        x = self.queries
        diff = x[None, :, :] - targets[:, None, :]  # (q, n, 3)
        w = np.exp(-0.5 * np.sum(diff**2, axis=-1) / self.bandwidth_m**2)
        if exclude_self:
            np.fill_diagonal(w, 0.0)
        w = w + 1e-300
        h = np.concatenate([np.ones((*diff.shape[:2], 1)), diff], axis=-1)  # (q, n, 4)
        hw = h * w[..., None]
        a = np.einsum("qni,qnj->qij", hw, h)
        reg = (
            self.ridge * np.einsum("qii->q", a[:, 1:, 1:])[:, None, None] / 3.0
            + 1e-12 * a[:, :1, :1]
        )
        a[:, 1:, 1:] += reg * np.eye(3)
        b = np.einsum("qni,np->qip", hw, self.params)
        beta = np.linalg.solve(a, b)
        return beta[:, 0, :]

    def predict(self, targets: Any) -> np.ndarray:
        """Predicted parameters (q, P) at targets (q, 3), metres."""
        t = np.asarray(targets, dtype=float).reshape(-1, 3)
        return self._solve(t, exclude_self=False)

    def loo(self) -> np.ndarray:
        """Leave-one-out predictions (n, P): each demonstration from the others."""
        return self._solve(self.queries, exclude_self=True)


def _sklearn_available() -> bool:
    try:
        import sklearn.gaussian_process  # noqa: F401
    except ImportError:
        return False
    return True


class SharedKernelGP:
    """Baseline: a GP with one kernel shared by all outputs (what scikit-learn offers).

    With scikit-learn: ``GaussianProcessRegressor(ConstantKernel * RBF(ARD) +
    WhiteKernel, normalize_y=True)`` with ``n_restarts`` optimizer restarts; its
    leave-one-out predictions are explicit refits with the fitted kernel held
    fixed. Without scikit-learn: :class:`gpdmp.core.gp.GaussianProcess` with
    ``groups="shared"`` and a constant mean (scikit-learn's ``normalize_y``),
    closed-form leave-one-out.

    Parameters
    ----------
    queries, params
        Training queries (n, 3), metres, and parameter vectors (n, P).
    backend
        ``"auto"`` (scikit-learn if importable), ``"scikit-learn"`` or ``"gpdmp"``.
    n_restarts, seed
        Optimizer restarts and their seed.
    """

    def __init__(
        self,
        queries: Any,
        params: Any,
        *,
        backend: str = "auto",
        n_restarts: int = 2,
        seed: int = 0,
    ) -> None:
        self.queries = np.asarray(queries, dtype=float).reshape(-1, 3)
        self.params = np.asarray(params, dtype=float)
        self.fallback = False
        if backend == "auto":
            backend = "scikit-learn" if _sklearn_available() else "gpdmp"
            self.fallback = backend == "gpdmp"
        if backend not in ("scikit-learn", "gpdmp"):
            raise SkillError(f"backend must be 'auto', 'scikit-learn' or 'gpdmp', got {backend!r}")
        self.backend = backend
        if backend == "scikit-learn":
            from sklearn.gaussian_process import GaussianProcessRegressor
            from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

            spread = np.maximum(self.queries.std(axis=0), 1e-3)
            kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(spread, (1e-3, 10.0)) + WhiteKernel(
                1e-2, (1e-8, 1.0)
            )
            self.model = GaussianProcessRegressor(
                kernel, normalize_y=True, n_restarts_optimizer=int(n_restarts), random_state=seed
            )
            with _single_thread():
                self.model.fit(self.queries, self.params)
            self.kernel = self.model.kernel_
        else:
            self.model = GaussianProcess(
                groups="shared", mean="constant", n_restarts=int(n_restarts), seed=seed
            ).fit(self.queries, self.params)
            self.kernel = self.model.hyperparameters["all"]

    @property
    def label(self) -> str:
        """Which implementation was used."""
        if self.backend == "scikit-learn":
            return "GP shared kernel (scikit-learn)"
        if self.fallback:
            return "GP shared kernel (gpdmp groups='shared'; scikit-learn not installed)"
        return "GP shared kernel (gpdmp, groups='shared')"

    def predict(self, targets: Any) -> np.ndarray:
        """Predicted parameters (q, P) at targets (q, 3), metres."""
        t = np.asarray(targets, dtype=float).reshape(-1, 3)
        return np.asarray(self.model.predict(t)).reshape(len(t), -1)

    def loo(self) -> np.ndarray:
        """Leave-one-out predictions (n, P) in closed form (R&W eq. 5.12).

        The kernel and the output normalisation are held at their full-data fit
        (:meth:`loo_explicit` refits the normalisation).
        """
        if self.backend == "gpdmp":
            return np.asarray(self.model.loo().mean)
        from scipy.linalg import cho_solve

        m = self.model
        y = self.params
        mean = y.mean(axis=0)
        std = y.std(axis=0)
        std[std == 0] = 1.0
        y_n = (y - mean) / std
        k_inv = cho_solve((m.L_, True), np.eye(len(y)))
        alpha = k_inv @ y_n
        mu = y_n - alpha / np.diag(k_inv)[:, None]
        return mu * std + mean

    def loo_explicit(self, indices: Sequence[int]) -> np.ndarray:
        """Leave-one-out predictions (k, P) at ``indices`` by refitting (kernel fixed)."""
        if self.backend == "gpdmp":
            return explicit_gp_loo_gp(self.model, indices)
        from sklearn.gaussian_process import GaussianProcessRegressor

        out = []
        for i in indices:
            keep = np.arange(len(self.queries)) != int(i)
            m = GaussianProcessRegressor(self.kernel, normalize_y=True, optimizer=None)
            m.fit(self.queries[keep], self.params[keep])
            out.append(m.predict(self.queries[int(i) : int(i) + 1])[0])
        return np.array(out)

    def describe(self) -> dict[str, Any]:
        """Backend and fitted kernel, JSON-ready."""
        out = {"backend": self.backend, "kernel": str(self.kernel)}
        if self.fallback:
            out["note"] = (
                "scikit-learn is not installed: gpdmp's GP with one kernel shared by all "
                "outputs (groups='shared', constant mean) stands in for it"
            )
        return out


# ----------------------------------------------------------------------------- GP LOO check
def explicit_gp_loo_gp(gp: GaussianProcess, indices: Iterable[int]) -> np.ndarray:
    """:func:`explicit_gp_loo` for a bare :class:`~gpdmp.core.gp.GaussianProcess`, (k, m)."""
    X, Y = gp.X_train, gp.Y_train
    out = []
    for i in indices:
        keep = np.arange(len(X)) != int(i)
        refit = GaussianProcess(
            groups=gp.groups,
            mean=gp.mean,
            normalize_x=gp.normalize_x,
            standardize=gp.standardize,
            optimize=False,
            init=gp.hyperparameters,
        ).fit(X[keep], Y[keep])
        out.append(np.asarray(refit.predict(X[int(i)][None, :])).reshape(-1))
    return np.array(out).reshape(-1, Y.shape[1] if Y.ndim == 2 else 1)


def explicit_gp_loo(skill: Skill, indices: Iterable[int] | None = None) -> np.ndarray:
    """Parameters of demonstrations ``indices`` predicted by refitting without them, (k, P).

    The GP is refitted on the other n - 1 demonstrations with the skill's
    hyperparameters held fixed; the preprocessing (input scaling, the mean
    function's coefficients, output scales) is refitted. With a zero mean this
    equals the closed form (R&W eq. 5.12, :meth:`Skill.loo`) to round-off; with a
    linear or constant mean the closed form keeps the held-out point in the mean's
    least-squares fit, so both differ a little. Default: every demonstration.
    """
    idx = range(skill.n_demos) if indices is None else indices
    return explicit_gp_loo_gp(skill.gp, idx)


def _single_thread() -> Any:
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


# ----------------------------------------------------------------------------- held-out targets
@dataclass(frozen=True, eq=False)
class HeldoutDraw:
    """Held-out targets drawn in the workspace, and how many candidates were rejected.

    Attributes
    ----------
    targets_m
        The kept targets (h, 3), metres: inside the workspace, at least
        ``min_distance_m`` from every training query, reachable, visible.
    n_candidates
        Points drawn uniformly inside the workspace.
    n_near_training
        Rejected: nearer than ``min_distance_m`` to a training query.
    n_unreachable
        Rejected: no posture within the joint ranges puts the hand there
        (:func:`gpdmp.teach.hoap3.reach_postures`), though inside the fitted envelope.
    n_not_visible
        Rejected: reachable, but no head posture lets both cameras see it.
    n_surplus
        Acceptable candidates beyond the ``n`` asked for (not used).
    """

    targets_m: np.ndarray
    n_candidates: int
    n_near_training: int
    n_unreachable: int
    n_not_visible: int
    n_surplus: int

    def to_dict(self) -> dict[str, Any]:
        """Counts, JSON-ready."""
        judged = self.n_candidates - self.n_near_training
        return {
            "candidates": self.n_candidates,
            "near_training": self.n_near_training,
            "unreachable": self.n_unreachable,
            "not_visible": self.n_not_visible,
            "kept": len(self.targets_m),
            "surplus": self.n_surplus,
            "unreachable_fraction": self.n_unreachable / judged if judged else None,
        }


def draw_heldout_targets(
    workspace: Any,
    n: int,
    *,
    seed: int | np.random.Generator = 0,
    exclude_m: Any | None = None,
    min_distance_m: float = 0.01,
    robot: HOAP3 | None = None,
    config: Any | None = None,
) -> HeldoutDraw:
    """``n`` random points of ``workspace`` that the arm can reach and the cameras can see.

    Candidates are drawn uniformly in the workspace (:meth:`Workspace.sample`);
    those nearer than ``min_distance_m`` to any of ``exclude_m`` (the training
    queries: "not on the demonstration grid"), those no posture within the joint
    ranges reaches (:func:`gpdmp.teach.hoap3.reach_postures`, the teacher's tolerance)
    and those the cameras cannot see (:func:`gpdmp.teach.hoap3.visible_head_posture`)
    are rejected and counted: the fitted envelope (ellipsoids and planes) is
    larger than the arm's reach near its edges.

    Raises
    ------
    SkillError
        Fewer than ``n`` acceptable points after 20 rounds of drawing.
    """
    from gpdmp.teach import hoap3 as teach

    robot = robot or HOAP3()
    config = config or teach.TeachingConfig()
    rng = np.random.default_rng(seed)
    ex = None if exclude_m is None else np.asarray(exclude_m, dtype=float).reshape(-1, 3)
    kept: list[np.ndarray] = []
    counts = {"cand": 0, "near": 0, "unreach": 0, "unseen": 0}
    have = 0
    for _ in range(20):
        if have >= n:
            break
        cand = workspace.sample(max(4 * (n - have), 16), seed=rng)
        counts["cand"] += len(cand)
        if ex is not None and len(ex):
            d = np.min(np.linalg.norm(cand[:, None, :] - ex[None, :, :], axis=-1), axis=1)
            counts["near"] += int(np.sum(d < min_distance_m))
            cand = cand[d >= min_distance_m]
        if not len(cand):
            continue
        reach = np.all(
            np.isfinite(teach.reach_postures(robot, cand, tol_m=config.reach_tolerance_m)), axis=1
        )
        seen = np.all(np.isfinite(teach.visible_head_posture(robot, cand, config)), axis=1)
        counts["unreach"] += int(np.sum(~reach))
        counts["unseen"] += int(np.sum(reach & ~seen))
        kept.append(cand[reach & seen])
        have += int(np.sum(reach & seen))
    pool = np.concatenate(kept) if kept else np.zeros((0, 3))
    if len(pool) < n:
        raise SkillError(
            f"found only {len(pool)} of {n} reachable, visible held-out targets in the workspace "
            f"({counts['unreach']} of {counts['cand']} candidates unreachable)"
        )
    return HeldoutDraw(
        pool[:n],
        counts["cand"],
        counts["near"],
        counts["unreach"],
        counts["unseen"],
        len(pool) - n,
    )


def heldout_demonstrations(
    workspace: Any,
    n: int,
    *,
    seed: int = 0,
    exclude_m: Any | None = None,
    min_distance_m: float = 0.01,
    robot: HOAP3 | None = None,
    config: Any | None = None,
    draw: HeldoutDraw | None = None,
) -> list[Any]:
    """New synthetic demonstrations at ``n`` random reachable, visible points of ``workspace``.

    The targets come from :func:`draw_heldout_targets` (or ``draw``); each is
    demonstrated by the teacher (:func:`gpdmp.teach.hoap3.demonstrate_many`, with its
    placement error and elbow-swivel law). A demonstration's ``endpoint`` (the
    forward kinematics of its recorded final angles, hence reachable) is the
    target the generated movement must reach. A target the teacher cannot
    demonstrate (its placement error pushed it out of reach) is dropped alone.
    """
    from gpdmp.teach import hoap3 as teach

    robot = robot or HOAP3()
    config = config or teach.TeachingConfig()
    if draw is None:
        draw = draw_heldout_targets(
            workspace,
            n,
            seed=seed,
            exclude_m=exclude_m,
            min_distance_m=min_distance_m,
            robot=robot,
            config=config,
        )
    targets = draw.targets_m
    streams = np.random.SeedSequence([int(seed), 7919]).spawn(len(targets))
    meta = [{"source": "evaluation held-out", "heldout_index": i} for i in range(len(targets))]

    def demonstrate(idx: np.ndarray) -> list[Any]:
        # a target whose placement error puts it out of reach fails its whole batch:
        # halve the batch until the failing targets are alone, and drop only those
        try:
            return teach.demonstrate_many(
                robot,
                targets[idx],
                [np.random.default_rng(streams[i]) for i in idx],  # fresh: same draws
                config,
                metadata=[meta[i] for i in idx],
            )
        except RobotError:
            if len(idx) == 1:
                return []
            half = len(idx) // 2
            return demonstrate(idx[:half]) + demonstrate(idx[half:])

    return demonstrate(np.arange(len(targets))) if len(targets) else []


def hand_paths(demos: Iterable[Any], kinematics: Any | None = None) -> list[np.ndarray]:
    """Hand trajectory (T_i, 3), metres, of each demonstration by forward kinematics."""
    kin = kinematics or HOAP3()
    return [np.asarray(kin.forward_kinematics(np.asarray(d.positions, dtype=float))) for d in demos]


# ----------------------------------------------------------------------------- learning curve
def _fit_skill(
    queries: np.ndarray,
    dmps: Sequence[DMP],
    endpoints: np.ndarray,
    names: Sequence[str],
    **opts: Any,
) -> Skill:
    return Skill.from_dmps(queries, dmps, endpoints=endpoints, joint_names=names, **opts)


def integrated_variance_picks(
    skill: Skill,
    candidates_m: Any,
    reference_m: Any,
    k: int,
    *,
    groups: Sequence[str] | None = None,
) -> np.ndarray:
    """Active learning by integrated variance reduction: indices of ``k`` candidates, greedy.

    Where :meth:`Skill.suggest_targets` picks the candidate of largest predictive
    variance (which favours the edges of the region), this picks the candidate
    whose demonstration would most reduce the predictive variance *summed over
    the reference points* (the targets the skill will be asked for: e.g. the
    whole pool). For each GP group ``g`` (hyperparameters fixed) with posterior
    covariance ``S_g``, adding candidate ``c`` reduces the variance at ``r`` by
    ``S_g(r, c)^2 / (S_g(c, c) + sn_g^2)`` (the variance does not depend on the
    observed values); the score is that reduction summed over the reference,
    relative to the prior variance ``sf_g^2`` and averaged over the groups. After
    each pick the covariances are updated by the rank-one downdate of that
    observation.

    Parameters
    ----------
    skill
        The current skill (its GP's training inputs and hyperparameters).
    candidates_m
        Candidate targets (c, 3), metres.
    reference_m
        Points (r, 3), metres, over which the variance is integrated.
    k
        Number of picks (at most c).
    groups
        GP groups to score (default all).

    Returns
    -------
    (k,) int ndarray of indices into ``candidates_m``.
    """
    from scipy.linalg import cho_factor, cho_solve

    from gpdmp.core.gp import se_kernel

    cand = np.asarray(candidates_m, dtype=float).reshape(-1, 3)
    ref = np.asarray(reference_m, dtype=float).reshape(-1, 3)
    k = min(int(k), len(cand))
    if k <= 0:
        return np.zeros(0, dtype=int)
    X = np.asarray(skill.gp.X_train, dtype=float)
    hps = skill.gp.hyperparameters
    names = list(hps) if groups is None else list(groups)
    state = []
    for name in names:
        hp = hps[name]
        ell = np.asarray(hp.lengthscales)
        sn2 = hp.noise_std**2
        kxx = se_kernel(X, X, hp.signal_std, ell) + sn2 * np.eye(len(X))
        fac = cho_factor(kxx, lower=True)
        kxc = se_kernel(X, cand, hp.signal_std, ell)
        kxr = se_kernel(X, ref, hp.signal_std, ell)
        s_cc = se_kernel(cand, cand, hp.signal_std, ell) - kxc.T @ cho_solve(fac, kxc)
        s_rc = se_kernel(ref, cand, hp.signal_std, ell) - kxr.T @ cho_solve(fac, kxc)
        state.append([s_rc, s_cc, sn2, hp.signal_std**2])
    chosen: list[int] = []
    taken = np.zeros(len(cand), dtype=bool)
    for _ in range(k):
        score = np.zeros(len(cand))
        for s_rc, s_cc, sn2, sf2 in state:
            denom = np.maximum(np.diag(s_cc), 0.0) + sn2
            score += np.sum(s_rc**2, axis=0) / denom / (len(ref) * sf2)
        score[taken] = -np.inf
        i = int(np.argmax(score))
        chosen.append(i)
        taken[i] = True
        for st in state:
            s_rc, s_cc, sn2, _ = st
            d = s_cc[i, i] + sn2
            st[0] = s_rc - np.outer(s_rc[:, i], s_cc[i]) / d
            st[1] = s_cc - np.outer(s_cc[:, i], s_cc[i]) / d
    return np.array(chosen, dtype=int)


def learning_curve(
    queries: Any,
    dmps: Sequence[DMP],
    test_queries: Any,
    test_truths: Any,
    kinematics: Any,
    *,
    order: str = "random",
    sizes: Sequence[int] = (20, 40, 60, 80, 100, 120, 140),
    seed: int = 0,
    endpoints: Any | None = None,
    joint_names: Sequence[str] | None = None,
    skill_options: Mapping[str, Any] | None = None,
    rate_hz: float = 120.0,
    start_order: Sequence[int] | None = None,
    progress: Callable[[], None] | None = None,
) -> LearningCurve:
    """Held-out error of skills learned from the first ``s`` demonstrations of an order.

    Parameters
    ----------
    queries, dmps
        The pool: training queries (n, 3), metres, and their DMPs.
    test_queries, test_truths
        Held-out queries (h, 3) and where the hand must end (h, 3), metres.
    kinematics
        Forward kinematics of the arm.
    order
        ``"grid"`` (the pool's own order: the demonstration grid, plate by plate),
        ``"random"`` (a seeded permutation), ``"active"``: the first ``sizes[0]``
        demonstrations of ``start_order`` (default the random order), then, up to
        each next size, those the skill's :meth:`~gpdmp.learning.skill.Skill.suggest_targets`
        picks among the remaining demonstrations' queries (highest predictive
        variance, greedy with fantasized observations), or ``"active_ivr"``: the
        same start, then the picks of :func:`integrated_variance_picks` (largest
        reduction of the predictive variance integrated over the whole pool).
    sizes
        Numbers of demonstrations (clipped to the pool size; at least 2).
    skill_options
        Keyword arguments of :meth:`Skill.from_dmps` (hyperparameters are refitted
        at every size).
    """
    q = np.asarray(queries, dtype=float).reshape(-1, 3)
    n = len(q)
    ends = q if endpoints is None else np.asarray(endpoints, dtype=float).reshape(-1, 3)
    names = (
        tuple(joint_names)
        if joint_names is not None
        else tuple(f"joint_{j}" for j in range(dmps[0].n_dims))
    )
    sizes_arr = np.unique(np.clip(np.asarray(sizes, dtype=int), 2, n))
    opts = dict(skill_options or {})
    rng = np.random.default_rng(seed)
    random_order = rng.permutation(n)
    if order == "grid":
        perm = np.arange(n)
    elif order == "random":
        perm = random_order
    elif order in ACTIVE_ORDERS:
        perm = np.asarray(start_order if start_order is not None else random_order, dtype=int)
    else:
        raise SkillError(f"order must be one of {ORDERS}, got {order!r}")
    picked: list[int] = []
    means, medians, maxes = [], [], []
    for s in sizes_arr:
        if order not in ACTIVE_ORDERS or not picked:
            picked = [int(i) for i in perm[:s]]
        else:
            skill_now = _fit_skill(
                q[picked], [dmps[i] for i in picked], ends[picked], names, **opts
            )
            rest = np.setdiff1d(np.arange(n), picked)
            k = int(s) - len(picked)
            if order == "active":
                _, idx = skill_now.suggest_targets(k, candidates=q[rest], return_indices=True)
            else:
                idx = integrated_variance_picks(skill_now, q[rest], q, k)
            picked += [int(rest[i]) for i in idx]
        skill = _fit_skill(q[picked], [dmps[i] for i in picked], ends[picked], names, **opts)
        # a skill on a few demonstrations (one plate of the grid) extrapolates: its
        # predicted durations can be absurd, so they are clamped (_dmp_from) as for
        # the baselines (skill.reach_error would roll those out at 120 Hz)
        params = skill.gp.predict(np.asarray(test_queries, dtype=float).reshape(-1, 3))
        err = _param_errors(
            skill,
            params[:, : skill.layout.n_params],
            np.asarray(test_truths, dtype=float),
            kinematics,
            rate_hz,
        )
        means.append(err.mean())
        medians.append(np.median(err))
        maxes.append(err.max())
        if progress is not None:
            progress()
    return LearningCurve(
        order,
        sizes_arr,
        np.array(means),
        np.array(medians),
        np.array(maxes),
        np.array(picked, dtype=int),
    )


# ----------------------------------------------------------------------------- the evaluation
def _progress_reporter(progress: bool | ProgressCallback) -> tuple[ProgressCallback | None, Any]:
    if callable(progress):
        return progress, None
    if not progress:
        return None, None
    from rich.progress import Progress

    bar = Progress(transient=True)
    tasks: dict[str, Any] = {}

    def report(stage: str, done: int, total: int) -> None:
        if stage not in tasks:
            tasks[stage] = bar.add_task(stage, total=total)
        bar.update(tasks[stage], completed=done, total=total)

    bar.start()
    return report, bar


def evaluate_skill(
    demos: Sequence[Any],
    *,
    seed: int = 0,
    quick: bool = False,
    query: str = "endpoint",
    n_heldout: int | None = None,
    heldout: Sequence[Any] | None = None,
    curve_sizes: Sequence[int] | None = None,
    curve_orders: Sequence[str] = ("grid", "random", "active"),
    kinematics: Any | None = None,
    n_basis: int = 25,
    hyperparameters: Any = "per_group",
    gp_options: Mapping[str, Any] | None = None,
    shared_backend: str = "auto",
    rate_hz: float = 120.0,
    n_loo_check: int = 3,
    gp_loo: str = "auto",
    refined: bool = True,
    progress: bool | ProgressCallback = False,
    model_kinematics: Any | None = None,
    heldout_teacher: HeldoutTeacher | None = None,
    nullspace: bool | None = None,
    teacher: Any | None = None,
) -> EvaluationResult:
    """Measure the reaching error of the GP skill and of the baselines (issue 5).

    Parameters
    ----------
    demos
        The demonstrations (:class:`~gpdmp.learning.database.Demonstration`), e.g.
        ``teach_paper_set(seed).demonstrations`` or a database's ``all()``.
    seed
        Seeds the held-out targets, the random order and the optimizer restarts.
    quick
        Fewer held-out targets (20 instead of 60), a coarser learning curve
        (sizes 20, 60, 100, all) and one optimizer restart in the curve.
    query
        ``"endpoint"`` or ``"camera_endpoint"`` (learn from where the cameras saw
        the hand; the errors stay against the true endpoints). Held-out targets
        need a camera view, so with ``"camera_endpoint"`` only LOO is measured
        unless ``heldout`` demonstrations with camera endpoints are given.
    n_heldout
        Number of held-out targets (default 60, quick 20; 0 for none).
    heldout
        Held-out demonstrations to use instead of generating them.
    curve_sizes
        Learning-curve sizes (default 20, 30, ..., 80, then 100, 120, ... and all
        demonstrations; ``()`` for no curve).
    curve_orders
        Orders of the learning curve (:data:`ORDERS`; ``"active_ivr"``, integrated
        variance reduction, is measured on request).
    kinematics
        The arm that scores every method: forward kinematics (default
        :class:`~gpdmp.robot.hoap3.HOAP3`), or any arm of the :mod:`gpdmp.robot.arm`
        protocol (see ``heldout_teacher``, ``model_kinematics``, ``nullspace``).
    n_basis, hyperparameters, gp_options
        The skill's settings (:meth:`Skill.from_demonstrations`).
    shared_backend
        Backend of the shared-kernel baseline (:class:`SharedKernelGP`).
    rate_hz
        Rollout rate, Hz (the paper: 120).
    n_loo_check
        Points on which the GP's closed-form LOO is compared with explicit refits.
    gp_loo
        How the GP's leave-one-out parameters are computed: ``"closed_form"``
        (R&W eq. 5.12, hyperparameters and preprocessing at their full-data
        values), ``"explicit"`` (refit without each demonstration, hyperparameters
        fixed: :func:`explicit_gp_loo`) or ``"auto"``: the closed form where it is
        exact (zero mean function), else explicit (about 2 s for 140
        demonstrations).
    refined
        Also measure the GP with the opt-in kinematic refinement (method
        ``"gp_refined"``, :meth:`Skill.from_dmps` with ``kinematics``); needs a
        kinematic model with ``jacobian`` (skipped otherwise).
    progress
        ``True`` for rich progress bars, or a callable ``(stage, done, total)``.
    model_kinematics
        The kinematic model the *methods* use (the refinement, the redundancy
        methods, LWR's bandwidth choice), when it is not the arm that scores
        them (``kinematics``): e.g. an imperfect model of the arm
        (:func:`gpdmp.robot.redundancy.imperfect_model`). Default: for the HOAP-3 (no
        ``kinematics``, or a :class:`~gpdmp.robot.hoap3.HOAP3`) an imperfect model of
        it, :func:`gpdmp.robot.redundancy.imperfect_hoap3` ``(seed)`` (joint zeros
        about 1 degree off, link lengths about 2 mm off), so that no method is
        scored by the kinematics it uses; for another arm: ``kinematics``.
        ``"exact"``: the methods use the scoring arm itself (rows labelled
        "exact model (not a fair comparison)").
    heldout_teacher
        Makes the held-out demonstrations for an arm that is not the HOAP-3:
        a callable ``(n, seed, exclude_m) -> (demonstrations, counts)``, e.g.
        :func:`gpdmp.teach.arm.heldout_teacher` ``(arm)``. Default: for a
        HOAP-3 (or no ``kinematics``) the HOAP-3 teacher of
        :mod:`gpdmp.teach.hoap3`; for any other arm with the arm protocol
        (``joint_limits_rad``, ``initial_posture_rad``, ...) the teacher of
        :mod:`gpdmp.teach.arm` with its default settings, its targets inside
        that arm's layout region.
    nullspace
        Also measure the redundancy methods (:mod:`gpdmp.robot.redundancy`; rows
        ``"gp_calibrated"``, ``"gp_canonical"``, ``"gp_canonical_calibrated"``).
        Default: always (with the imperfect model of the HOAP-3, or the model
        given).
    teacher
        The :class:`~gpdmp.teach.hoap3.TeachingConfig` of the HOAP-3's held-out
        demonstrations (default the realistic default teacher); pass the
        demonstrations' own teacher.

    Returns
    -------
    EvaluationResult

    Raises
    ------
    SkillError
        Held-out targets are asked for an arm that is neither the HOAP-3 nor
        follows the arm protocol, without ``heldout_teacher`` or ``heldout``.
    """
    t_total = time.perf_counter()
    demos = list(demos)
    if len(demos) < 4:
        raise SkillError(f"the evaluation needs at least 4 demonstrations, got {len(demos)}")
    if query not in ("endpoint", "camera_endpoint"):
        raise SkillError(f"query must be 'endpoint' or 'camera_endpoint', got {query!r}")
    if gp_loo not in ("auto", "closed_form", "explicit"):
        raise SkillError(f"gp_loo must be 'auto', 'closed_form' or 'explicit', got {gp_loo!r}")
    kin = kinematics or HOAP3()
    on_hoap3 = kinematics is None or isinstance(kin, HOAP3)
    exact_model = isinstance(model_kinematics, str) and model_kinematics == "exact"
    if isinstance(model_kinematics, str) and not exact_model:
        raise SkillError(
            f"model_kinematics must be a kinematic model or 'exact', got {model_kinematics!r}"
        )
    if exact_model:
        model_kinematics = None
    elif model_kinematics is None and on_hoap3:
        from gpdmp.robot.redundancy import imperfect_hoap3

        model_kinematics = imperfect_hoap3(int(seed), arm=kin)
    report, bar = _progress_reporter(progress)
    timing: dict[str, float] = {}
    try:
        # --- DMPs of every demonstration (once; every method uses the same)
        t0 = time.perf_counter()
        names = tuple(demos[0].joint_names)
        dmps = []
        for i, d in enumerate(demos):
            dmps.append(DMP.fit(d.positions, 1.0 / d.rate_hz, n_basis))
            if report and (i % 10 == 9 or i == len(demos) - 1):
                report("fitting DMPs", i + 1, len(demos))
        queries = np.stack([_attr3(d, query) for d in demos])
        ends = np.stack([_attr3(d, "endpoint") for d in demos])
        timing["fit_dmps"] = time.perf_counter() - t0

        # --- the GP skill
        t0 = time.perf_counter()
        opts: dict[str, Any] = {"hyperparameters": hyperparameters}
        gopts = {"seed": int(seed)}
        gopts.update(gp_options or {})
        opts["gp_options"] = gopts
        skill = _fit_skill(queries, dmps, ends, names, query_kind=query, **opts)
        gp_fit = time.perf_counter() - t0

        # --- held-out targets
        t0 = time.perf_counter()
        heldout_info: dict[str, Any] = {"source": "given" if heldout is not None else "none"}
        if heldout is None:
            h = (20 if quick else 60) if n_heldout is None else int(n_heldout)
            if h > 0 and query == "endpoint":
                if report:
                    report("held-out demonstrations", 0, 1)
                teacher = heldout_teacher
                if teacher is None and kinematics is not None and not isinstance(kin, HOAP3):
                    if not _is_arm(kin):
                        raise SkillError(
                            "held-out targets for an arm other than the HOAP-3 need "
                            "heldout_teacher= (e.g. gpdmp.teach.arm.heldout_teacher(arm)), "
                            "heldout= demonstrations, or n_heldout=0; "
                            f"{type(kin).__name__} does not follow the arm protocol"
                        )
                    from gpdmp.teach.arm import heldout_teacher as _arm_teacher

                    teacher = _arm_teacher(kin)
                if teacher is not None:
                    heldout, heldout_info = teacher(h, int(seed), queries)
                    heldout = list(heldout)
                else:
                    robot = kin if isinstance(kin, HOAP3) else None
                    draw = draw_heldout_targets(
                        skill.workspace,
                        h,
                        seed=seed,
                        exclude_m=queries,
                        robot=robot,
                        config=teacher,
                    )
                    heldout = heldout_demonstrations(
                        skill.workspace, h, seed=seed, robot=robot, draw=draw, config=teacher
                    )
                    heldout_info = {
                        **draw.to_dict(),
                        "demonstrated": len(heldout),
                        "source": "gpdmp.teach.hoap3 demonstrations at random reachable, visible "
                        "workspace points, >= 1 cm from every training query",
                    }
                if report:
                    report("held-out demonstrations", 1, 1)
            else:
                heldout = []
        heldout = list(heldout)
        h_queries = np.stack([_attr3(d, query) for d in heldout]) if heldout else np.zeros((0, 3))
        h_truth = (
            np.stack([_attr3(d, "endpoint") for d in heldout]) if heldout else np.zeros((0, 3))
        )
        timing["heldout_demos"] = time.perf_counter() - t0

        # --- GP: closed-form LOO, held-out, explicit check
        t0 = time.perf_counter()
        methods: dict[str, MethodResult] = {}
        closed = np.asarray(skill.gp.loo().mean)
        closed_err = loo_reach_error(skill, kin, rate_hz=rate_hz)
        exact_closed = skill.gp.mean == "zero"
        if gp_loo == "closed_form" or (gp_loo == "auto" and exact_closed):
            loo_params, loo_kind = closed, "closed form (R&W eq. 5.12)"
            gp_loo_err = closed_err
        else:
            if report:
                report("GP leave-one-out refits", 0, 1)
            loo_params = explicit_gp_loo(skill)
            loo_kind = "explicit refit per demonstration, hyperparameters fixed"
            gp_loo_err = _param_errors(skill, loo_params, ends, kin, rate_hz)
            if report:
                report("GP leave-one-out refits", 1, 1)
        gp_held = (
            reach_error(skill, h_queries, kin, true_positions=h_truth, rate_hz=rate_hz)
            if len(h_queries)
            else np.zeros(0)
        )
        check_idx = np.unique(
            np.linspace(0, len(demos) - 1, max(0, min(n_loo_check, len(demos)))).astype(int)
        )
        check = None
        if len(check_idx):
            explicit = (
                loo_params[check_idx]
                if loo_kind.startswith("explicit")
                else explicit_gp_loo(skill, check_idx)
            )
            e_exp = _param_errors(skill, explicit, ends[check_idx], kin, rate_hz)
            check = {
                "n_points": len(check_idx),
                "indices": check_idx.tolist(),
                "mean_function": skill.gp.mean,
                "max_difference_mm": float(np.max(np.abs(e_exp - closed_err[check_idx])) * 1000),
                "max_parameter_difference": float(np.max(np.abs(explicit - closed[check_idx]))),
                "closed_form_mean_error_mm": float(closed_err.mean() * 1000),
            }
        timing["gp"] = gp_fit + time.perf_counter() - t0
        hp = skill.gp.hyperparameters
        methods["gp"] = MethodResult(
            "gp",
            "GP per-group hyperparameters (gpdmp)"
            if hyperparameters == "per_group"
            else f"GP hyperparameters={hyperparameters!r} (gpdmp)",
            gp_loo_err,
            gp_held,
            gp_fit,
            {
                "hyperparameters": {
                    k: {
                        "signal_std": v.signal_std,
                        "noise_std": v.noise_std,
                        "lengthscales_m": list(v.lengthscales),
                    }
                    for k, v in hp.items()
                },
                "mean": skill.gp.mean,
                "loo": loo_kind,
                "closed_form_loo_mean_error_mm": float(closed_err.mean() * 1000),
            },
        )

        # --- GP + kinematic refinement (opt-in, beyond the paper), same data and GP settings
        model = kin if model_kinematics is None else model_kinematics
        model_note = (
            {"model": "exact (the scoring arm itself: not a fair comparison)"}
            if model_kinematics is None
            else {"model": str(getattr(model, "name", type(model).__name__))}
        )
        exact_tag = " [exact model (not a fair comparison)]" if model_kinematics is None else ""
        if refined and hasattr(model, "jacobian"):
            t0 = time.perf_counter()
            fine = _fit_skill(
                queries, dmps, ends, names, query_kind=query, kinematics=model, **opts
            )
            fine_fit = time.perf_counter() - t0
            fine_loo, fine_held = _refined_errors(
                fine, loo_kind, queries, ends, h_queries, h_truth, kin, rate_hz, report
            )
            methods["gp_refined"] = MethodResult(
                "gp_refined",
                "GP + kinematic refinement" + (exact_tag or ", imperfect model"),
                fine_loo,
                fine_held,
                fine_fit,
                {
                    "refine_steps": int(fine.refine_steps),
                    "loo": loo_kind + "; goals refined towards the left-out query",
                    "outputs": "the parameter field + the true endpoint (group 'endpoint')",
                    "beyond_the_paper": True,
                    **model_note,
                },
            )
            timing["gp_refined"] = time.perf_counter() - t0
        if nullspace is None:
            nullspace = True
        if nullspace and hasattr(model, "jacobian"):
            t0 = time.perf_counter()
            _redundancy_rows(
                methods,
                model,
                model_note,
                exact_tag,
                loo_kind,
                queries,
                dmps,
                ends,
                names,
                query,
                opts,
                h_queries,
                h_truth,
                kin,
                rate_hz,
                report,
            )
            timing["gp_redundancy"] = time.perf_counter() - t0
        if report:
            report("baselines", 1, 4)

        # --- baselines
        t0 = time.perf_counter()
        params = skill.parameters
        tb = time.perf_counter()
        near = NearestDemonstration(queries, dmps)
        near_fit = time.perf_counter() - tb
        methods["nearest"] = MethodResult(
            "nearest",
            "nearest demonstration",
            reach_errors(near.loo(), ends, kin, rate_hz=rate_hz),
            reach_errors(near.predict(h_queries), h_truth, kin, rate_hz=rate_hz)
            if len(h_queries)
            else np.zeros(0),
            near_fit,
            {"dmp": "the nearest demonstration's own DMP (its start, goal, weights, duration)"},
        )
        if report:
            report("baselines", 2, 4)
        tb = time.perf_counter()
        gcols = skill.layout.goal

        def goal_score(p: np.ndarray) -> float:
            return float(
                np.mean(np.linalg.norm(model.forward_kinematics(p[:, gcols]) - ends, axis=1))
            )

        lwr = LocallyWeightedRegression(queries, params, score=goal_score)
        lwr_fit = time.perf_counter() - tb
        methods["lwr"] = MethodResult(
            "lwr",
            "locally weighted regression (Ude 2010)",
            _param_errors(skill, lwr.loo(), ends, kin, rate_hz),
            _param_errors(skill, lwr.predict(h_queries), h_truth, kin, rate_hz)
            if len(h_queries)
            else np.zeros(0),
            lwr_fit,
            {
                "bandwidth_m": lwr.bandwidth_m,
                "bandwidth_choice": "leave-one-out over "
                f"{len(lwr.bandwidths_m)} widths {lwr.bandwidths_m[0]:.3f}-{lwr.bandwidths_m[-1]:.3f} m "
                "(mean hand error of the predicted goal)",
            },
        )
        if report:
            report("baselines", 3, 4)
        tb = time.perf_counter()
        shared = SharedKernelGP(queries, params, backend=shared_backend, seed=seed, n_restarts=2)
        shared_fit = time.perf_counter() - tb
        methods["shared_gp"] = MethodResult(
            "shared_gp",
            shared.label,
            _param_errors(skill, shared.loo(), ends, kin, rate_hz),
            _param_errors(skill, shared.predict(h_queries), h_truth, kin, rate_hz)
            if len(h_queries)
            else np.zeros(0),
            shared_fit,
            shared.describe(),
        )
        if report:
            report("baselines", 4, 4)
        timing["baselines"] = time.perf_counter() - t0

        # --- learning curves
        t0 = time.perf_counter()
        curves: dict[str, LearningCurve] = {}
        n = len(demos)
        if curve_sizes is None:
            curve_sizes = (
                [20, 60, 100, n] if quick else [*range(20, min(n, 81), 10), *range(100, n, 20), n]
            )
        curve_sizes = [int(s) for s in curve_sizes if 2 <= int(s) <= n]
        if curve_sizes and len(h_queries):
            copts = dict(opts)
            if quick:
                copts["gp_options"] = {**gopts, "n_restarts": 1}
            total = len(curve_sizes) * len(curve_orders)
            done = [0]

            def tick() -> None:
                done[0] += 1
                if report:
                    report("learning curves", done[0], total)

            for order in curve_orders:
                curves[order] = learning_curve(
                    queries,
                    dmps,
                    h_queries,
                    h_truth,
                    kin,
                    order=order,
                    sizes=curve_sizes,
                    seed=seed,
                    endpoints=ends,
                    joint_names=names,
                    skill_options=copts,
                    rate_hz=rate_hz,
                    progress=tick,
                )
        timing["learning_curve"] = time.perf_counter() - t0
    finally:
        if bar is not None:
            bar.stop()
    timing["total"] = time.perf_counter() - t_total
    settings = {
        "seed": int(seed),
        "quick": bool(quick),
        "query": query,
        "n_demos": len(demos),
        "n_heldout": len(h_queries),
        "n_basis": int(n_basis),
        "rate_hz": float(rate_hz),
        "hyperparameters": hyperparameters if isinstance(hyperparameters, str) else "custom",
        "shared_gp_backend": shared.backend,
        "lwr_bandwidth_m": lwr.bandwidth_m,
        "gp_loo_check": check,
        "heldout_selection": heldout_info,
        **(
            {}
            if kinematics is None or isinstance(kin, HOAP3)
            else {"robot": str(getattr(kin, "name", type(kin).__name__))}
        ),
        "model": (
            "exact (the scoring arm itself: not a fair comparison)"
            if model_kinematics is None
            else str(getattr(model_kinematics, "name", type(model_kinematics).__name__))
        ),
        **(
            {"model_link_errors_m": model_kinematics.link_errors_m}
            if hasattr(model_kinematics, "link_errors_m")
            else {}
        ),
        **(
            {"model_joint_offsets_rad": np.asarray(model_kinematics.joint_offsets_rad).tolist()}
            if hasattr(model_kinematics, "joint_offsets_rad")
            else {}
        ),
        **({"teacher": teacher.to_dict()} if teacher is not None and on_hoap3 else {}),
        "error": "distance from the true endpoint to the forward kinematics of the DMP's "
        f"final state (rollout at {rate_hz:g} Hz for the predicted duration)",
    }
    return EvaluationResult(methods, curves, ends, queries, h_truth, timing, settings, skill)


def _refined_errors(
    fine: Skill,
    loo_kind: str,
    queries: np.ndarray,
    ends: np.ndarray,
    h_queries: np.ndarray,
    h_truth: np.ndarray,
    kin: Any,
    rate_hz: float,
    report: ProgressCallback | None,
) -> tuple[np.ndarray, np.ndarray]:
    """LOO and held-out errors (scored with ``kin``) of a skill that refines its goals."""
    if loo_kind.startswith("closed"):
        fine_loo = loo_reach_error(fine, kin, rate_hz=rate_hz, refine=True)
    else:
        if report:
            report("GP leave-one-out refits (refined)", 0, 1)
        out = explicit_gp_loo(fine)
        p_loo = out[:, : fine.layout.n_params].copy()
        # the refinement aims at the left-out query, or at the left-out
        # prediction of the true endpoint (camera-trained skill), as Skill.loo
        aim = queries if fine.query_kind == "endpoint" else out[:, fine.layout.n_params :]
        p_loo[:, fine.layout.goal] = refine_goals(
            fine.kinematics,  # type: ignore[arg-type]
            p_loo[:, fine.layout.goal],
            aim,
            fine.refine_steps,
        )
        fine_loo = reach_errors(
            [fine.dmp_from_parameters(p) for p in p_loo], ends, kin, rate_hz=rate_hz
        )
        if report:
            report("GP leave-one-out refits (refined)", 1, 1)
    fine_held = (
        reach_error(fine, h_queries, kin, true_positions=h_truth, rate_hz=rate_hz, refine=True)
        if len(h_queries)
        else np.zeros(0)
    )
    return fine_loo, fine_held


def _redundancy_rows(
    methods: dict[str, MethodResult],
    model: Any,
    model_note: dict[str, Any],
    exact_tag: str,
    loo_kind: str,
    queries: np.ndarray,
    dmps: Sequence[DMP],
    ends: np.ndarray,
    names: Sequence[str],
    query: str,
    opts: Mapping[str, Any],
    h_queries: np.ndarray,
    h_truth: np.ndarray,
    kin: Any,
    rate_hz: float,
    report: ProgressCallback | None,
) -> None:
    """The rows of the redundancy methods (:mod:`gpdmp.robot.redundancy`), all scored with ``kin``."""
    from gpdmp.robot.redundancy import canonical_dmps

    def gp_errors(skill: Skill) -> tuple[np.ndarray, np.ndarray]:
        if loo_kind.startswith("closed"):
            loo = loo_reach_error(skill, kin, rate_hz=rate_hz)
        else:
            loo = _param_errors(skill, explicit_gp_loo(skill), ends, kin, rate_hz)
        held = (
            reach_error(skill, h_queries, kin, true_positions=h_truth, rate_hz=rate_hz)
            if len(h_queries)
            else np.zeros(0)
        )
        return loo, held

    t0 = time.perf_counter()
    calibrated = _fit_skill(
        queries, dmps, ends, names, query_kind="camera_endpoint", kinematics=model, **opts
    )
    fit = time.perf_counter() - t0
    loo, held = _refined_errors(
        calibrated, loo_kind, queries, ends, h_queries, h_truth, kin, rate_hz, report
    )
    methods["gp_calibrated"] = MethodResult(
        "gp_calibrated",
        "GP + refinement aimed at the model's image of the target" + exact_tag,
        loo,
        held,
        fit,
        {
            "outputs": "the parameter field + FK_model(goal) (group 'endpoint')",
            "refinement": "the goal refined in the model towards the GP's prediction of "
            "FK_model at the target: the model's error is calibrated by the demonstrations",
            "loo": loo_kind,
            "beyond_the_paper": True,
            **model_note,
        },
    )
    t0 = time.perf_counter()
    canon = canonical_dmps(model, dmps)
    skill = _fit_skill(queries, canon, ends, names, query_kind=query, **opts)
    fit = time.perf_counter() - t0
    loo, held = gp_errors(skill)
    methods["gp_canonical"] = MethodResult(
        "gp_canonical",
        "GP on canonical null-space goals" + exact_tag,
        loo,
        held,
        fit,
        {
            "goals": "each demonstrated goal moved along its self-motion (hand fixed in the "
            "model) to the posture nearest the model's initial posture",
            "loo": loo_kind,
            "beyond_the_paper": True,
            **model_note,
        },
    )
    t0 = time.perf_counter()
    both = _fit_skill(
        queries, canon, ends, names, query_kind="camera_endpoint", kinematics=model, **opts
    )
    fit = time.perf_counter() - t0
    loo, held = _refined_errors(
        both, loo_kind, queries, ends, h_queries, h_truth, kin, rate_hz, report
    )
    methods["gp_canonical_calibrated"] = MethodResult(
        "gp_canonical_calibrated",
        "GP canonical goals + calibrated refinement" + exact_tag,
        loo,
        held,
        fit,
        {"loo": loo_kind, "beyond_the_paper": True, **model_note},
    )


def _attr3(demo: Any, name: str) -> np.ndarray:
    v = getattr(demo, name, None)
    if v is None:
        ident = getattr(demo, "id", None)
        raise SkillError(
            f"demonstration {ident if ident is not None else '(unsaved)'} has no {name}"
            + ("; run the vision step first" if name == "camera_endpoint" else "")
        )
    return np.asarray(v, dtype=float).reshape(3)


# ----------------------------------------------------------------------------- sensitivity
#: Methods of the sensitivity table, in column order: the paper's GP, the best
#: method with the imperfect model, the baselines.
SWEEP_METHODS = ("gp", "gp_calibrated", "gp_canonical_calibrated", "lwr", "nearest", "shared_gp")


#: Column heads of the sensitivity table.
_SHORT_LABELS = {
    "gp": "GP (paper's method)",
    "gp_refined": "GP + refinement (imperfect model)",
    "gp_calibrated": "GP + calibrated refinement (imperfect model)",
    "gp_canonical": "GP, canonical goals (imperfect model)",
    "gp_canonical_calibrated": "canonical + calibrated (imperfect model)",
    "nearest": "nearest demonstration",
    "lwr": "LWR",
    "shared_gp": "shared-kernel GP",
}


@dataclass(frozen=True, eq=False)
class SweepResult:
    """Reaching error against the teacher's elbow-swivel jitter (:func:`swivel_sweep`).

    Attributes
    ----------
    jitters_deg
        The swivel jitters taught (J,), degrees.
    seeds
        The seeds (S,): each one teaches its own set, draws its own held-out
        targets and its own imperfect model.
    methods
        Method keys (M,) (:data:`METHODS`), in table order.
    labels
        Method key -> description.
    loo_mean_mm, heldout_mean_mm
        (J, S, M) mean leave-one-out and held-out errors, millimetres.
    settings
        The teacher (all fields but the jitter), held-out count, model, time.
    """

    jitters_deg: tuple[float, ...]
    seeds: tuple[int, ...]
    methods: tuple[str, ...]
    labels: dict[str, str]
    loo_mean_mm: np.ndarray
    heldout_mean_mm: np.ndarray
    settings: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (what ``docs/results/sweep.json`` holds); :meth:`from_dict` reads it."""
        return {
            "format": "gpdmp-swivel-sweep/1",
            "jitters_deg": [float(j) for j in self.jitters_deg],
            "seeds": [int(s) for s in self.seeds],
            "methods": list(self.methods),
            "labels": dict(self.labels),
            "loo_mean_mm": np.round(self.loo_mean_mm, 4).tolist(),
            "heldout_mean_mm": np.round(self.heldout_mean_mm, 4).tolist(),
            "settings": self.settings,
        }

    @classmethod
    def from_dict(cls, data: Any) -> SweepResult:
        """Read :meth:`to_dict`'s output back; :class:`SkillError` naming what is wrong."""
        if not isinstance(data, dict) or data.get("format") != "gpdmp-swivel-sweep/1":
            raise SkillError("not a swivel sweep (format 'gpdmp-swivel-sweep/1' expected)")
        try:
            jit = tuple(float(j) for j in data["jitters_deg"])
            seeds = tuple(int(s) for s in data["seeds"])
            methods = tuple(str(m) for m in data["methods"])
            labels = {str(k): str(v) for k, v in data["labels"].items()}
            loo = np.array(data["loo_mean_mm"], dtype=float)
            held = np.array(data["heldout_mean_mm"], dtype=float)
            settings = dict(data.get("settings") or {})
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise SkillError(f"swivel sweep: bad or missing field ({exc})") from None
        shape = (len(jit), len(seeds), len(methods))
        if loo.shape != shape or held.shape != shape:
            raise SkillError(f"swivel sweep: error arrays must have shape {shape}")
        return cls(jit, seeds, methods, labels, loo, held, settings)

    def summary(self) -> dict[str, dict[str, dict[str, float]]]:
        """Method -> ``"<jitter>"`` -> mean, min and max over the seeds (LOO and held-out), mm."""
        out: dict[str, dict[str, dict[str, float]]] = {}
        for m, key in enumerate(self.methods):
            out[key] = {}
            for j, jit in enumerate(self.jitters_deg):
                lo, ho = self.loo_mean_mm[j, :, m], self.heldout_mean_mm[j, :, m]
                out[key][f"{jit:g}"] = {
                    "loo_mean_mm": float(np.mean(lo)),
                    "loo_min_mm": float(np.min(lo)),
                    "loo_max_mm": float(np.max(lo)),
                    "heldout_mean_mm": float(np.mean(ho)),
                    "heldout_min_mm": float(np.min(ho)),
                    "heldout_max_mm": float(np.max(ho)),
                }
        return out

    def table(self) -> str:
        """Markdown table: one row per jitter, per method "LOO / held-out" mean over the seeds
        and their range (min-max over the seeds), millimetres."""
        head = ["swivel jitter"] + [
            _SHORT_LABELS.get(m, self.labels.get(m, m)) for m in self.methods
        ]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for j, jit in enumerate(self.jitters_deg):
            cells = [f"{jit:g} deg"]
            for m in range(len(self.methods)):
                lo, ho = self.loo_mean_mm[j, :, m], self.heldout_mean_mm[j, :, m]
                cells.append(
                    f"{np.mean(lo):.1f} / {np.mean(ho):.1f} "
                    f"({np.min(lo):.1f}-{np.max(lo):.1f} / {np.min(ho):.1f}-{np.max(ho):.1f})"
                )
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)


def swivel_sweep(
    jitters_deg: Sequence[float] = (0, 3, 5, 10, 15),
    seeds: Sequence[int] = (0, 1, 2),
    *,
    base: Any | None = None,
    methods: Sequence[str] = SWEEP_METHODS,
    n_heldout: int = 30,
    progress: Callable[[int, int], None] | None = None,
    **evaluate_options: Any,
) -> SweepResult:
    """The reaching error of the GP, the best method and the baselines against the swivel jitter.

    For each jitter and seed: teach the paper's set (:func:`gpdmp.teach.hoap3.teach_paper_set`)
    with ``base`` (default the realistic :class:`~gpdmp.teach.hoap3.TeachingConfig`) but
    ``swivel_jitter_rad`` set to the jitter, and evaluate it
    (:func:`evaluate_skill`: no learning curve, ``n_heldout`` held-out targets
    demonstrated by the same teacher, the kinematics-using methods with the
    imperfect model of the HOAP-3 of that seed, no exact-model refinement).

    Parameters
    ----------
    jitters_deg
        Swivel jitters, degrees (finite, >= 0).
    seeds
        Seeds (non-negative integers).
    base
        The teacher of every other parameter.
    methods
        Method keys to keep (:data:`METHODS`; the table's columns).
    n_heldout
        Held-out targets per evaluation (>= 1).
    progress
        Called with ``(done, total)`` evaluations.
    evaluate_options
        Passed to :func:`evaluate_skill` (``hyperparameters``, ``shared_backend``, ...).

    Returns
    -------
    SweepResult

    Raises
    ------
    SkillError
        Empty or bad jitters, seeds or methods.
    """
    from dataclasses import replace

    from gpdmp.teach.hoap3 import TeachingConfig, teach_paper_set

    jit = tuple(float(j) for j in jitters_deg)
    if not jit or not all(math.isfinite(j) and j >= 0 for j in jit):
        raise SkillError(f"jitters_deg must be finite numbers >= 0, got {list(jitters_deg)}")
    seed_list = tuple(int(s) for s in seeds)
    if not seed_list or any(s < 0 for s in seed_list):
        raise SkillError(f"seeds must be non-negative integers, got {list(seeds)}")
    keys = tuple(methods)
    bad = [m for m in keys if m not in METHODS]
    if not keys or bad:
        raise SkillError(f"unknown method(s) {bad}; known: {', '.join(METHODS)}")
    if int(n_heldout) < 1:
        raise SkillError(f"n_heldout must be >= 1, got {n_heldout}")
    base = base or TeachingConfig()
    t0 = time.perf_counter()
    loo = np.full((len(jit), len(seed_list), len(keys)), np.nan)
    held = np.full_like(loo, np.nan)
    labels: dict[str, str] = {}
    total, done = len(jit) * len(seed_list), 0
    options = {"curve_sizes": (), "refined": "gp_refined" in keys, **evaluate_options}
    for j, deg in enumerate(jit):
        cfg = replace(base, swivel_jitter_rad=math.radians(deg))
        for s, seed in enumerate(seed_list):
            demos = teach_paper_set(seed, cfg).demonstrations
            ev = evaluate_skill(demos, seed=seed, n_heldout=int(n_heldout), teacher=cfg, **options)
            for m, key in enumerate(keys):
                if key in ev.methods:
                    loo[j, s, m] = ev.methods[key].loo.mean_error_mm
                    held[j, s, m] = ev.methods[key].heldout.mean_error_mm
                    labels[key] = ev.methods[key].label
            done += 1
            if progress is not None:
                progress(done, total)
    teacher = base.to_dict()
    teacher.pop("swivel_jitter_rad")
    settings = {
        "teacher": teacher,
        "n_heldout": int(n_heldout),
        "model": "gpdmp.robot.redundancy.imperfect_hoap3(seed): joint zeros ~1 deg, links ~2 mm off",
        "error": "mean over the demonstrations (LOO) and over the held-out targets, mm",
        "time_s": round(time.perf_counter() - t0, 1),
    }
    return SweepResult(jit, seed_list, keys, labels, loo, held, settings)
