"""How a reach ended (:class:`ReachOutcome`), and its final errors from the log."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpdmp.reach.log import ReachLog
from gpdmp.reach.phases import ReachPhase
from gpdmp.reach.timing import TickTiming

__all__ = ["STOP_KINDS", "ReachOutcome", "final_errors"]

#: Why a run stopped (:attr:`ReachOutcome.stop_kind`).
STOP_KINDS = (
    "outside_workspace",
    "target_lost",
    "target_too_fast",
    "not_found",
    "query_refused",
    "not_converged",
    "timeout",
    "safety",
    "fault",
    "interrupted",
)


@dataclass(frozen=True)
class ReachOutcome:
    """How a run ended.

    Attributes
    ----------
    success
        True when the arm reached, grasped and returned (phase DONE).
    phase
        The final phase (DONE or STOPPED).
    reason
        Human-readable reason ("done" on success).
    stop_kind
        One of :data:`STOP_KINDS` when stopped, else None.
    final_error_m
        Hand - true target distance at the end of the reach (metres), or None if the
        truth is unknown or the reach did not finish.
    final_error_to_estimate_m
        Hand - filtered estimate distance at the end of the reach, or None.
    target_m
        The last filtered estimate of the target (3,), or None.
    goal_changes
        How many times the DMP got a new goal during the reach.
    ticks
        Ticks run.
    timing
        Per-tick timing statistics.
    error
        The exception behind a ``"fault"`` or ``"safety"`` stop (the first
        one; a :class:`gpdmp.errors.SafetyViolation` for ``"safety"``), else None.
    """

    success: bool
    phase: ReachPhase
    reason: str
    stop_kind: str | None
    final_error_m: float | None
    final_error_to_estimate_m: float | None
    target_m: tuple[float, float, float] | None
    goal_changes: int
    ticks: int
    timing: TickTiming = field(repr=False)
    error: BaseException | None = field(default=None, repr=False, compare=False)


def final_errors(
    log: ReachLog, kinematics: Any, end_tick: int | None
) -> tuple[float | None, float | None]:
    """The hand's distance (m) to the true target and to the filtered estimate at the end of the reach.

    The hand is the measured posture after the last reach command (row
    ``end_tick + 1``, or ``end_tick`` when the log ends there). None where the
    reach did not finish (``end_tick`` None) or the target is unknown.
    """
    if end_tick is None:
        return None, None
    i = end_tick
    hand = kinematics.forward_kinematics(log.q_meas_rad[i])
    if i + 1 < log.n:  # the measured posture after the last reach command
        hand = kinematics.forward_kinematics(log.q_meas_rad[i + 1])
    err_true = err_est = None
    truth = log.true_target_m[i]
    if np.all(np.isfinite(truth)):
        err_true = float(np.linalg.norm(hand - truth))
    est = log.filtered_m[i]
    if np.all(np.isfinite(est)):
        err_est = float(np.linalg.norm(hand - est))
    return err_true, err_est
