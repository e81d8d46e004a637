"""The reaching error of a skill: where the hand ends after the generated movement."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from gpdmp.errors import SkillError
from gpdmp.learning.skill.checks import _checked_targets
from gpdmp.learning.skill.kinematics import Kinematics
from gpdmp.learning.skill.results import SkillBatch

if TYPE_CHECKING:
    from gpdmp.learning.skill.model import Skill


def _rollout_ends(batch: SkillBatch, rate_hz: float) -> np.ndarray:
    return np.stack([batch.dmp(i).rollout(1.0 / rate_hz)[-1] for i in range(len(batch))])


def reach_error(
    skill: Skill,
    targets: Any,
    kinematics: Kinematics,
    *,
    true_positions: Any | None = None,
    rate_hz: float = 120.0,
    extrapolate: bool = True,
    refine: bool | None = None,
) -> np.ndarray:
    """Reaching error: distance from target to the hand at the end of the generated movement.

    The hand is the forward kinematics of the DMP's final state (the last sample of
    the rollout at ``rate_hz``, at the end of the predicted duration).

    Parameters
    ----------
    skill
        The skill to evaluate.
    targets
        Queries (q, 3), metres (what the skill is asked).
    kinematics
        Anything with ``forward_kinematics(q)`` (e.g. :class:`gpdmp.robot.hoap3.HOAP3`).
    true_positions
        Where the hand should end (q, 3), metres; default the targets (differs
        when the skill was learned from camera-seen endpoints).
    rate_hz
        Rollout rate, Hz.
    extrapolate
        Answer targets outside the workspace too (default True).
    refine
        Kinematic refinement of the goals (default: the skill's :attr:`Skill.refine`).

    Returns
    -------
    (q,) ndarray of errors, metres.
    """
    batch = skill.query_batch(targets, extrapolate=extrapolate, refine=refine)
    truth = batch.targets_m if true_positions is None else _checked_targets(true_positions)
    if truth.shape != batch.targets_m.shape:
        raise SkillError(
            f"true_positions must have shape {batch.targets_m.shape}, got {truth.shape}"
        )
    hand = np.asarray(kinematics.forward_kinematics(_rollout_ends(batch, rate_hz)))
    return np.linalg.norm(hand - truth, axis=1)


def loo_reach_error(
    skill: Skill, kinematics: Kinematics, *, rate_hz: float = 120.0, refine: bool | None = None
) -> np.ndarray:
    """Leave-one-out reaching error (n,), metres, from the GP's closed form (:meth:`Skill.loo`).

    Each demonstration's parameters are predicted from the others; the error is the
    distance between its true endpoint and the forward kinematics of the rollout end.
    ``refine``: kinematic refinement (default: the skill's :attr:`Skill.refine`).
    """
    batch = skill.loo(refine=refine)
    hand = np.asarray(kinematics.forward_kinematics(_rollout_ends(batch, rate_hz)))
    return np.linalg.norm(hand - skill.endpoints, axis=1)
