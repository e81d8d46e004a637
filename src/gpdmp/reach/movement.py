"""A skill's DMP played one control tick at a time, and its slowing by the answer's uncertainty."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gpdmp.reach.config import ReachConfig

__all__ = ["Movement", "slow_factor"]


class Movement:
    """A DMP being played one tick at a time (a thin adapter over :class:`gpdmp.core.dmp.DMPRunner`)."""

    def __init__(
        self, dmp: Any, y0: np.ndarray, dt: float, config: ReachConfig, slow_factor: float = 1.0
    ) -> None:
        integrator = dmp.integrator if config.integrator == "dmp" else config.integrator
        duration = None if slow_factor == 1.0 else float(dmp.duration) * slow_factor
        self.runner = dmp.runner(
            dt,
            duration=duration,
            integrator=integrator,
            goal_filter=config.goal_filter,
            alpha_g=config.alpha_g,
            phase_stop=config.phase_stop,
            y0=np.asarray(y0, dtype=float),
        )
        self.duration_s = float(self.runner.tau)
        self._phase_stop = config.phase_stop > 0

    def step(self, q_measured: np.ndarray) -> np.ndarray:
        """One tick: the planned joint angles (rad); ``q_measured`` feeds the phase stopping."""
        return self.runner.step(q_measured if self._phase_stop else None)

    def set_goal(self, goal: np.ndarray) -> None:
        """A new goal (rad); it reaches the DMP through the goal filter."""
        self.runner.set_goal(goal)

    @property
    def velocity(self) -> np.ndarray:
        """The planned joint velocity (rad/s)."""
        return self.runner.yd

    @property
    def goal(self) -> np.ndarray:
        """The filtered goal in use (rad)."""
        return self.runner.goal

    @property
    def target_goal(self) -> np.ndarray:
        """The goal being approached (rad)."""
        return self.runner.target

    @property
    def t_s(self) -> float:
        """Time since the movement started (s)."""
        return float(self.runner.t)


def slow_factor(hand_std_m: float, config: ReachConfig) -> float:
    """The duration factor of a movement whose hand deviation is ``hand_std_m`` (m).

    ``1 + slow_gain x excess``, ``excess = (sigma - slow_std_m) / (refuse_std_m -
    slow_std_m)`` clipped to [0, 1], or ``(sigma - slow_std_m) / slow_std_m`` without
    ``refuse_std_m``; at most ``max_slow_factor``; 1 when ``slow_std_m`` is None or
    sigma is not above it (see :class:`ReachConfig`).
    """
    lo = config.slow_std_m
    if lo is None or not math.isfinite(hand_std_m) or hand_std_m <= lo:
        return 1.0
    hi = config.refuse_std_m
    if hi is not None:
        excess = min(1.0, (hand_std_m - lo) / (hi - lo))
    else:
        excess = (hand_std_m - lo) / lo
    return float(min(1.0 + config.slow_gain * excess, config.max_slow_factor))
