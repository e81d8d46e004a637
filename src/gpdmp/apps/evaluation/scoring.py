"""Scoring: the reaching error of the movements a method plays, and its DMPs from parameters.

Every method answers with DMPs (one per query); the error of an answer is the
distance between the true endpoint and the forward kinematics of the DMP's final
state, rolled out at the evaluation's rate (eqs. 10-11).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from gpdmp.core.dmp import DMP
from gpdmp.errors import SkillError
from gpdmp.learning.skill import Skill

__all__ = ["parameter_movements", "reach_errors"]

#: Shortest duration a baseline's prediction is clamped to, seconds.
_MIN_DURATION_S = 0.05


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
    """Reaching error of each DMP (q,), metres: how every evaluation method is scored.

    The distance between ``truths_m[i]`` and the forward kinematics of the final
    state of ``dmps[i]`` rolled out at ``rate_hz`` for its duration: the error of
    :func:`gpdmp.learning.skill.reach_error` and
    :func:`gpdmp.learning.skill.loo_reach_error`, for any list of DMPs (a skill's
    answers, a baseline's, explicit leave-one-out refits).
    """
    truth = np.asarray(truths_m, dtype=float).reshape(-1, 3)
    if len(dmps) != len(truth):
        raise SkillError(f"got {len(dmps)} DMPs but {len(truth)} targets")
    if not len(dmps):
        return np.zeros(0)
    ends = np.stack([d.rollout(1.0 / rate_hz)[-1] for d in dmps])
    hand = np.asarray(kinematics.forward_kinematics(ends))
    return np.linalg.norm(hand - truth, axis=1)


def parameter_movements(skill: Skill, params: Any) -> list[DMP]:
    """The DMPs of predicted parameter vectors (k, P) in ``skill``'s layout, durations clamped.

    How a method that predicts parameter vectors (LWR, the shared-kernel GP, an
    explicit leave-one-out refit) answers: each duration is clamped to
    ``[0.5 min, 2 max]`` of the demonstrated durations (:func:`_dmp_from`).
    """
    limits = _duration_range(skill)
    return [_dmp_from(skill, p, limits) for p in np.asarray(params, dtype=float)]


def _param_errors(
    skill: Skill, params: np.ndarray, truths: np.ndarray, kinematics: Any, rate_hz: float
) -> np.ndarray:
    return reach_errors(parameter_movements(skill, params), truths, kinematics, rate_hz=rate_hz)
