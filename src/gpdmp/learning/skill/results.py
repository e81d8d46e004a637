"""The skill's answers: one target (:class:`SkillQuery`) or a batch (:class:`SkillBatch`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.core.dmp import DMP
from gpdmp.errors import DMPError, SkillError


@dataclass(frozen=True, eq=False)
class SkillQuery:
    """The skill's answer for one target.

    Attributes
    ----------
    target_m
        The query (3,), metres, base frame.
    dmp
        The predicted DMP: goal (D,) rad, weights (N, D) rad, duration s; it
        starts from the skill's start posture (or the ``start`` of the query).
    goal_std_rad
        Predictive standard deviation of each goal angle (D,), rad (latent function,
        eq. 5).
    weights_std
        Predictive standard deviation of each weight (N, D), rad.
    duration_std_s
        Predictive standard deviation of the duration, s.
    inside
        Whether the target is inside the learned workspace.
    endpoint_m
        Where the hand is predicted to end (3,), metres: the GP's prediction of the
        true endpoint (skills built with ``kinematics``), else None.
    refined
        Whether the goal was moved by the kinematic refinement.
    context
        The query's context columns beyond the position (a skill with a context:
        (cos yaw, sin yaw), the tangent coordinates of the rotation, or the user's
        columns), else None.
    yaw_rad
        The tool's yaw at the predicted goal by the skill's kinematics (an arm with
        ``tip_pose``), rad, else None.
    quat_wxyz
        The tool's rotation at the predicted goal (4,), unit quaternion (w, x, y, z),
        by the skill's kinematics, else None.
    hand_cov_m2
        Covariance of the hand position (3, 3), m^2: the goal deviation through the
        kinematics' Jacobian (:func:`gpdmp.core.uncertainty.hand_covariance`), else None.
    hand_std_m
        The hand's 1-sigma deviation along its worst direction, metres, else None.
    """

    target_m: np.ndarray
    dmp: DMP
    goal_std_rad: np.ndarray
    weights_std: np.ndarray
    duration_std_s: float
    inside: bool
    endpoint_m: np.ndarray | None = None
    refined: bool = False
    context: np.ndarray | None = None
    yaw_rad: float | None = None
    quat_wxyz: np.ndarray | None = None
    hand_cov_m2: np.ndarray | None = None
    hand_std_m: float | None = None

    @property
    def goal(self) -> np.ndarray:
        """Predicted final joint angles (D,), rad."""
        return self.dmp.goal

    @property
    def duration_s(self) -> float:
        """Predicted movement duration, s."""
        return self.dmp.duration

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (what ``gpdmp query --json`` prints)."""
        return {
            "target_m": self.target_m.tolist(),
            "inside_workspace": bool(self.inside),
            "goal_rad": self.dmp.goal.tolist(),
            "goal_std_rad": self.goal_std_rad.tolist(),
            "refined": bool(self.refined),
            "endpoint_m": None if self.endpoint_m is None else self.endpoint_m.tolist(),
            "duration_s": float(self.dmp.duration),
            "duration_std_s": float(self.duration_std_s),
            "weights_std_max": float(self.weights_std.max()),
            "start_rad": self.dmp.y0.tolist(),
            "dmp": self.dmp.to_dict(),
            **({} if self.context is None else {"context": self.context.tolist()}),
            **({} if self.yaw_rad is None else {"yaw_rad": self.yaw_rad}),
            **({} if self.quat_wxyz is None else {"quat_wxyz": self.quat_wxyz.tolist()}),
            **({} if self.hand_cov_m2 is None else {"hand_cov_m2": self.hand_cov_m2.tolist()}),
            **({} if self.hand_std_m is None else {"hand_std_m": self.hand_std_m}),
        }


@dataclass(frozen=True, eq=False)
class SkillBatch:
    """The skill's answers for a batch of q targets (arrays stacked on the first axis).

    Attributes
    ----------
    targets_m : (q, 3) queries, metres.
    goals_rad : (q, D) predicted goals; ``goal_std_rad`` (q, D) their deviations.
    weights : (q, N, D) predicted weights; ``weights_std`` (q, N, D).
    durations_s : (q,) predicted durations; ``duration_std_s`` (q,).
    inside : (q,) whether each target is in the workspace.
    signed_distance_m : (q,) signed distance to the workspace boundary (negative inside).
    start_rad : (D,) the start posture of every DMP.
    endpoints_m : (q, 3) predicted true endpoints (skills built with ``kinematics``) or None.
    refined : whether the goals were moved by the kinematic refinement.
    """

    targets_m: np.ndarray
    goals_rad: np.ndarray
    goal_std_rad: np.ndarray
    weights: np.ndarray
    weights_std: np.ndarray
    durations_s: np.ndarray
    duration_std_s: np.ndarray
    inside: np.ndarray
    signed_distance_m: np.ndarray
    start_rad: np.ndarray
    _template: DMP
    endpoints_m: np.ndarray | None = None
    refined: bool = False

    def __len__(self) -> int:
        return len(self.targets_m)

    def dmp(self, i: int) -> DMP:
        """The DMP of target ``i``."""
        return _build_dmp(self._template, self.goals_rad[i], self.weights[i], self.durations_s[i])

    def dmps(self) -> list[DMP]:
        """All DMPs, in target order."""
        return [self.dmp(i) for i in range(len(self))]

    def __getitem__(self, i: int) -> SkillQuery:
        return SkillQuery(
            self.targets_m[i],
            self.dmp(i),
            self.goal_std_rad[i],
            self.weights_std[i],
            float(self.duration_std_s[i]),
            bool(self.inside[i]),
            None if self.endpoints_m is None else self.endpoints_m[i],
            self.refined,
        )


def _build_dmp(template: DMP, goal: np.ndarray, weights: np.ndarray, duration: float) -> DMP:
    """A DMP like ``template`` (gains, basis, start) with a predicted goal, weights and duration.

    Built by :meth:`gpdmp.core.dmp.DMP.from_parameters`: the shapes and finite values
    are checked, the gains and the basis are the template's.
    """
    duration = float(duration)
    if not 0.0 < duration < math.inf:
        raise SkillError(
            f"the predicted duration is {duration:.3g} s (not positive): the target is too far "
            "from the demonstrations"
        )
    try:
        return DMP.from_parameters(template, goal=goal, weights=weights, duration=duration)
    except DMPError as exc:
        raise SkillError(f"the skill predicted a non-finite or invalid DMP: {exc}") from exc
