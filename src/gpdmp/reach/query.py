"""Asking the skill for a movement: the workspace, the answer's checks and its uncertainty.

:func:`ask_skill` is the gate every skill answer passes before it may move the
arm: the target must be in the skill's workspace, the skill must answer, the
DMP must be finite and fit the run, and (when the settings ask for it) the
hand deviation of the answer decides whether it is refused or slowed. It
returns an :class:`Answer` or a :class:`Refusal` (the stop kind and the reason
the controller stops with).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.core.uncertainty import hand_std_m
from gpdmp.errors import GpdmpError, OutsideWorkspaceError, ReachError, UncertainQueryError
from gpdmp.reach.config import ReachConfig
from gpdmp.reach.movement import slow_factor

__all__ = [
    "Answer",
    "Refusal",
    "ask_skill",
    "check_skill_joints",
    "dmp_of",
    "goal_of",
    "in_workspace",
    "movement_problem",
]


@dataclass(frozen=True)
class Answer:
    """A skill answer that may move the arm.

    Attributes
    ----------
    dmp
        The movement (a :class:`gpdmp.core.dmp.DMP`).
    hand_std_m
        The hand-space deviation of the answer, metres (NaN: unknown or not asked for).
    slow_factor
        The duration factor the deviation asks for (1.0: not slowed).
    """

    dmp: Any
    hand_std_m: float = math.nan
    slow_factor: float = 1.0


@dataclass(frozen=True)
class Refusal:
    """Why a skill answer may not move the arm: a stop kind (:data:`gpdmp.reach.STOP_KINDS`) and a reason."""

    kind: str
    reason: str


def dmp_of(result: Any) -> Any:
    """The DMP of a skill's answer (a DMP, or an object with a ``.dmp``)."""
    return getattr(result, "dmp", result)


def goal_of(dmp: Any) -> np.ndarray:
    """A DMP's goal joint angles as a float array (rad)."""
    return np.asarray(dmp.goal, dtype=float)


def in_workspace(skill: Any, p: np.ndarray) -> bool:
    """Whether ``p`` is in the skill's workspace (True if the skill has none)."""
    for owner in (skill, getattr(skill, "workspace", None)):
        if owner is None:
            continue
        fast = getattr(owner, "contains_point", None)
        if fast is not None:
            return bool(fast(p))
        contains = getattr(owner, "contains", None)
        if contains is not None:
            return bool(np.all(contains(p)))
    return True


def movement_problem(dmp: Any, n_joints: int, max_time_s: float) -> str | None:
    """What is wrong with a skill's DMP (None: nothing): checked before it moves the arm.

    The goal must be one finite angle per joint, the weights (when it has them)
    finite, the duration finite, positive and within the run's time limit
    ``max_time_s``. A goal beyond a joint limit is allowed: the command is held
    at the limit.
    """
    goal = np.asarray(dmp.goal, dtype=float)
    if goal.shape != (n_joints,):
        return f"the goal has shape {goal.shape}, expected ({n_joints},)"
    if not np.all(np.isfinite(goal)):
        return f"the goal is not finite: {goal.tolist()}"
    weights = getattr(dmp, "weights", None)
    if weights is not None and not np.all(np.isfinite(np.asarray(weights, dtype=float))):
        return "the forcing-term weights are not finite"
    duration = getattr(dmp, "duration", None)
    if duration is not None:
        duration = float(duration)
        if not (math.isfinite(duration) and 0 < duration <= max_time_s):
            return (
                f"the duration {duration!r} s is not in (0, {max_time_s:g}] s "
                "(the run's time limit)"
            )
    return None


def ask_skill(
    skill: Any, target: np.ndarray, kinematics: Any, config: ReachConfig, n_joints: int
) -> Answer | Refusal:
    """Ask ``skill`` for a movement to ``target`` (3,) metres and check the answer.

    A target outside the workspace, a skill that refuses (a
    :class:`gpdmp.errors.GpdmpError`), a DMP that :func:`movement_problem` finds
    wrong and, with ``refuse_std_m`` set, an answer too uncertain (or without a
    ``goal_std_rad``) are a :class:`Refusal`. Any other exception of the skill
    propagates (the controller makes it a fault).
    """
    if not in_workspace(skill, target):
        return Refusal(
            "outside_workspace",
            "target at ({:.3f}, {:.3f}, {:.3f}) m is outside the workspace".format(*target),
        )
    try:
        answer = skill.query(target)
        dmp = dmp_of(answer)
    except OutsideWorkspaceError as exc:
        return Refusal("outside_workspace", f"target outside the workspace: {exc}")
    except UncertainQueryError as exc:
        return Refusal("query_refused", f"skill refused the target: {exc}")
    except GpdmpError as exc:
        return Refusal("query_refused", f"skill query failed: {exc}")
    problem = movement_problem(dmp, n_joints, config.max_time_s)
    if problem is not None:
        return Refusal("query_refused", f"skill answer refused: {problem}")
    if config.slow_std_m is None and config.refuse_std_m is None:
        return Answer(dmp)
    return _weigh_uncertainty(answer, dmp, target, kinematics, config)


def _weigh_uncertainty(
    answer: Any, dmp: Any, target: np.ndarray, kinematics: Any, config: ReachConfig
) -> Answer | Refusal:
    """Refuse or slow an answer by its hand deviation (see :class:`gpdmp.reach.ReachConfig`)."""
    std = getattr(answer, "goal_std_rad", None)
    if std is None:
        if config.refuse_std_m is not None:
            return Refusal(
                "query_refused",
                "the skill's answer gives no goal deviation (goal_std_rad), so its "
                f"hand deviation cannot be checked against refuse_std_m "
                f"({config.refuse_std_m * 1000:.1f} mm)",
            )
        return Answer(dmp)
    try:
        sigma = float(hand_std_m(kinematics, goal_of(dmp), std))
    except GpdmpError as exc:
        return Refusal("query_refused", f"the answer's deviation cannot be used: {exc}")
    if config.refuse_std_m is not None and not sigma <= config.refuse_std_m:
        return Refusal(
            "query_refused",
            f"target ({target[0]:.3f}, {target[1]:.3f}, {target[2]:.3f}) m is too uncertain: "
            f"the hand deviation is {sigma * 1000:.1f} mm, above refuse_std_m "
            f"{config.refuse_std_m * 1000:.1f} mm",
        )
    return Answer(dmp, sigma, slow_factor(sigma, config))


def check_skill_joints(skill: Any, n_joints: int, joint_names: tuple[str, ...]) -> None:
    """Refuse a skill learned for another arm: its joint count or joint names differ.

    Raises
    ------
    ReachError
        The skill's ``n_joints`` (or its layout's) or its ``joint_names`` are not
        the robot's (generic names ``joint_0``, ... mean "not recorded" and pass).
    """
    layout = getattr(skill, "layout", None)
    skill_n = getattr(skill, "n_joints", None)
    if skill_n is None and layout is not None:
        skill_n = getattr(layout, "n_joints", None)
    skill_names = getattr(skill, "joint_names", None)
    if skill_names is not None:
        skill_names = tuple(str(x) for x in skill_names)
        if skill_n is None:
            skill_n = len(skill_names)
    if skill_n is not None and int(skill_n) != n_joints:
        raise ReachError(
            f"the skill moves {int(skill_n)} joints {list(skill_names or ())}, "
            f"the robot has {n_joints} joints {list(joint_names)}"
        )
    generic = skill_names == tuple(f"joint_{j}" for j in range(n_joints))  # names not recorded
    if skill_names is not None and joint_names and not generic and skill_names != joint_names:
        raise ReachError(
            f"the skill was learned for the joints {list(skill_names)}, "
            f"the robot has the joints {list(joint_names)}"
        )
