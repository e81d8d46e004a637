"""Learning curves: held-out error against the number of demonstrations, in several orders.

The demonstrations are taken in grid order, in random order, or in the order
active learning picks them: largest predictive variance
(:meth:`gpdmp.learning.skill.Skill.suggest_targets`) or largest reduction of the
variance integrated over the pool (:func:`integrated_variance_picks`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.apps.evaluation.data import fit_skill
from gpdmp.apps.evaluation.options import with_keywords
from gpdmp.apps.evaluation.results import LearningCurve
from gpdmp.apps.evaluation.scoring import _param_errors
from gpdmp.core.dmp import DMP
from gpdmp.errors import SkillError
from gpdmp.learning.skill import Skill

__all__ = [
    "ACTIVE_ORDERS",
    "ORDERS",
    "LearningCurveOptions",
    "integrated_variance_picks",
    "learning_curve",
]

#: Learning-curve orders; the active ones start from the random order's first picks.
ORDERS = ("grid", "random", "active", "active_ivr")
ACTIVE_ORDERS = ("active", "active_ivr")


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
    cand = np.asarray(candidates_m, dtype=float).reshape(-1, 3)
    ref = np.asarray(reference_m, dtype=float).reshape(-1, 3)
    k = min(int(k), len(cand))
    if k <= 0:
        return np.zeros(0, dtype=int)
    gp = skill.gp
    hps = gp.hyperparameters
    names = list(hps) if groups is None else list(groups)
    s_cc = gp.posterior_covariance(cand, groups=names)  # R&W eq. 2.24, per group
    s_rc = gp.posterior_covariance(ref, cand, groups=names)
    state = [[s_rc[n], s_cc[n], hps[n].noise_std ** 2, hps[n].signal_std ** 2] for n in names]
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


@dataclass(frozen=True, eq=False)
class LearningCurveOptions:
    """The keyword arguments of :func:`learning_curve`.

    Attributes
    ----------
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
    seed
        Seeds the random order.
    endpoints
        The pool's true endpoints (n, 3), metres (default the queries).
    joint_names
        The joints (default ``joint_0``, ...).
    skill_options
        Keyword arguments of :meth:`Skill.from_dmps` (hyperparameters are refitted
        at every size).
    rate_hz
        Rollout rate, Hz.
    start_order
        The active orders' starting order (default the random order).
    progress
        Called after each size.
    """

    order: str = "random"
    sizes: Sequence[int] = (20, 40, 60, 80, 100, 120, 140)
    seed: int = 0
    endpoints: Any | None = None
    joint_names: Sequence[str] | None = None
    skill_options: Mapping[str, Any] | None = None
    rate_hz: float = 120.0
    start_order: Sequence[int] | None = None
    progress: Callable[[], None] | None = None


def _permutation(o: LearningCurveOptions, n: int) -> np.ndarray:
    """The order's permutation of the pool (for the active orders: their start)."""
    random_order = np.random.default_rng(o.seed).permutation(n)
    if o.order == "grid":
        return np.arange(n)
    if o.order == "random":
        return random_order
    if o.order in ACTIVE_ORDERS:
        return np.asarray(o.start_order if o.start_order is not None else random_order, dtype=int)
    raise SkillError(f"order must be one of {ORDERS}, got {o.order!r}")


class _Pool:
    """The pool of a learning curve: queries, DMPs, endpoints, joints and skill options."""

    def __init__(self, queries: Any, dmps: Sequence[DMP], o: LearningCurveOptions) -> None:
        self.q = np.asarray(queries, dtype=float).reshape(-1, 3)
        self.dmps = dmps
        self.ends = (
            self.q if o.endpoints is None else np.asarray(o.endpoints, dtype=float).reshape(-1, 3)
        )
        self.names = (
            tuple(o.joint_names)
            if o.joint_names is not None
            else tuple(f"joint_{j}" for j in range(dmps[0].n_dims))
        )
        self.opts = dict(o.skill_options or {})

    def skill(self, picked: Sequence[int]) -> Skill:
        """The skill learned from the demonstrations ``picked``."""
        dmps = [self.dmps[i] for i in picked]
        return fit_skill(self.q[picked], dmps, self.ends[picked], self.names, **self.opts)

    def more(self, picked: list[int], size: int, order: str) -> list[int]:
        """``picked`` grown to ``size`` by the active order's picks among the rest."""
        skill_now = self.skill(picked)
        rest = np.setdiff1d(np.arange(len(self.q)), picked)
        k = int(size) - len(picked)
        if order == "active":
            _, idx = skill_now.suggest_targets(k, candidates=self.q[rest], return_indices=True)
        else:
            idx = integrated_variance_picks(skill_now, self.q[rest], self.q, k)
        return picked + [int(rest[i]) for i in idx]


def learning_curve(
    queries: Any,
    dmps: Sequence[DMP],
    test_queries: Any,
    test_truths: Any,
    kinematics: Any,
    options: LearningCurveOptions | None = None,
    **keywords: Any,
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
    options
        :class:`LearningCurveOptions` (order, sizes, seed, ...); default all defaults.
    **keywords
        Fields of :class:`LearningCurveOptions`, replacing those of ``options``.
    """
    o = with_keywords(LearningCurveOptions, options, keywords, "learning_curve")
    pool = _Pool(queries, dmps, o)
    n = len(pool.q)
    sizes_arr = np.unique(np.clip(np.asarray(o.sizes, dtype=int), 2, n))
    perm = _permutation(o, n)
    tq = np.asarray(test_queries, dtype=float).reshape(-1, 3)
    truths = np.asarray(test_truths, dtype=float)
    picked: list[int] = []
    means, medians, maxes = [], [], []
    for s in sizes_arr:
        if o.order not in ACTIVE_ORDERS or not picked:
            picked = [int(i) for i in perm[:s]]
        else:
            picked = pool.more(picked, s, o.order)
        skill = pool.skill(picked)
        # a skill on a few demonstrations extrapolates: its predicted durations are
        # clamped (_dmp_from) as for the baselines
        params = skill.gp.predict(tq)
        err = _param_errors(
            skill, params[:, : skill.layout.n_params], truths, kinematics, o.rate_hz
        )
        means.append(err.mean())
        medians.append(np.median(err))
        maxes.append(err.max())
        if o.progress is not None:
            o.progress()
    return LearningCurve(
        o.order,
        sizes_arr,
        np.array(means),
        np.array(medians),
        np.array(maxes),
        np.array(picked, dtype=int),
    )
