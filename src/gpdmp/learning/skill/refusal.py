"""When a skill answers and when it refuses: the workspace and the uncertainty tests.

A query outside the learned workspace (:class:`~gpdmp.learning.workspace.Workspace`)
is refused with :class:`~gpdmp.errors.OutsideWorkspaceError`; one whose goal is too
uncertain (a goal angle's predictive deviation above the limit) with
:class:`~gpdmp.errors.UncertainQueryError`; both unless the caller passes
``extrapolate=True``. The limit is absolute (``max_goal_std_rad``, rad) or relative
to the GP's prior deviation of each joint (``max_relative_std``: 1 means the GP
knows nothing there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.errors import GPError, OutsideWorkspaceError, SkillError, UncertainQueryError

#: Default refusal threshold: the goal's predictive deviation relative to the GP's
#: prior deviation of the same joint (1 = the GP knows nothing there). Relative
#: because an absolute threshold in radians does not transfer between data sets.
DEFAULT_MAX_RELATIVE_STD = 0.5


@dataclass(frozen=True)
class RefusalPolicy:
    """The refusal thresholds of a skill's queries.

    Attributes
    ----------
    max_goal_std_rad
        Absolute threshold on each goal angle's predictive deviation, rad; None
        (default): the relative threshold.
    max_relative_std
        Threshold on each goal angle's deviation divided by its prior deviation,
        used when ``max_goal_std_rad`` is None.
    """

    max_goal_std_rad: float | None = None
    max_relative_std: float = DEFAULT_MAX_RELATIVE_STD

    def __post_init__(self) -> None:
        absolute = self.max_goal_std_rad
        object.__setattr__(self, "max_goal_std_rad", None if absolute is None else float(absolute))
        object.__setattr__(self, "max_relative_std", float(self.max_relative_std))
        if not 0 < self.max_relative_std < math.inf or (
            self.max_goal_std_rad is not None and not 0 < self.max_goal_std_rad < math.inf
        ):
            raise SkillError("the refusal thresholds must be positive and finite")

    def limits(
        self, max_std: float | None, prior_goal_std: np.ndarray, prior_ok: bool
    ) -> np.ndarray:
        """The refusal limits (D,), rad: always finite and positive, else the query is refused.

        ``max_std`` (rad) overrides the policy for one query; ``prior_goal_std`` (D,) is
        the GP's prior deviation of the goal angles, ``prior_ok`` whether it is
        finite and positive.
        """
        n = len(prior_goal_std)
        if max_std is not None:
            limit = float(max_std)
            if not 0.0 < limit < math.inf:
                raise SkillError(f"max_std must be a positive number of radians, got {max_std!r}")
            return np.full(n, limit)
        if self.max_goal_std_rad is not None:
            return np.full(n, self.max_goal_std_rad)
        if not prior_ok:
            raise UncertainQueryError(
                "the refusal limit cannot be computed: the GP's prior deviation of the goal "
                f"({prior_goal_std.tolist()} rad) is not finite and positive "
                "(a damaged skill?); refusing the query (pass extrapolate=True to answer anyway)"
            )
        return self.max_relative_std * prior_goal_std


def prior_std(gp: Any, inputs: np.ndarray) -> np.ndarray:
    """The GP's prior deviation of every output (far from all data); NaN when it fails."""
    far = inputs.mean(axis=0) + 1e3 * (inputs.std(axis=0) + 1.0)
    try:
        return np.asarray(gp.predict(far, return_std=True)[1], dtype=float)
    except GPError:
        return np.full(gp.n_outputs, np.nan)


def prior_usable(prior_goal_std: np.ndarray) -> bool:
    """Whether the relative refusal can work: finite, positive prior deviations."""
    return bool(np.all(np.isfinite(prior_goal_std)) and np.all(prior_goal_std > 0.0))


def refuse_outside(workspace: Any, x: np.ndarray) -> None:
    """OutsideWorkspaceError for one target ``x`` (3,) outside the workspace."""
    d = float(workspace.signed_distance(x))
    raise OutsideWorkspaceError(
        f"target ({x[0]:.3f}, {x[1]:.3f}, {x[2]:.3f}) m is {d * 1000:.0f} mm outside the "
        "learned workspace (pass extrapolate=True to answer anyway)"
    )


def refuse_outside_batch(x: np.ndarray, dist: np.ndarray, inside: np.ndarray) -> None:
    """OutsideWorkspaceError naming the first of targets (q, 3) outside the workspace."""
    if inside.all():
        return
    i = int(np.argmax(~inside))
    raise OutsideWorkspaceError(
        f"{int((~inside).sum())} of {len(x)} targets are outside the learned workspace, "
        f"the first (#{i}) by {dist[i] * 1000:.0f} mm (pass extrapolate=True)"
    )


def refuse_uncertain(
    x: np.ndarray, gstd: np.ndarray, limit: np.ndarray, names: tuple[str, ...]
) -> None:
    """UncertainQueryError when a goal deviation (D,) of one target is above its limit."""
    if (gstd > limit).any():
        j = int(np.argmax(gstd / limit))
        raise UncertainQueryError(
            f"target ({x[0]:.3f}, {x[1]:.3f}, {x[2]:.3f}) m: predictive deviation of "
            f"the goal angle {names[j]} {gstd[j]:.3g} rad is above the "
            f"threshold {limit[j]:.3g} rad (pass extrapolate=True to answer anyway)"
        )


def refuse_uncertain_batch(
    n: int, gstd: np.ndarray, limit: np.ndarray, names: tuple[str, ...]
) -> None:
    """UncertainQueryError naming the first of ``n`` targets with a goal deviation (n, D) too high."""
    bad = np.any(gstd > limit, axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        j = int(np.argmax(gstd[i] / limit))
        raise UncertainQueryError(
            f"{int(bad.sum())} of {n} targets are too uncertain; target #{i}: "
            f"deviation of the goal angle {names[j]} {gstd[i, j]:.3g} rad "
            f"is above the threshold {limit[j]:.3g} rad (pass extrapolate=True)"
        )
