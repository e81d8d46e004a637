"""The eyes' part of a control tick: estimate the target, filter it, watch for loss and speed."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from gpdmp.reach.config import ReachConfig
from gpdmp.reach.filter import AlphaBetaFilter
from gpdmp.reach.phases import ReachPhase

__all__ = ["TargetTracker"]


class TargetTracker:
    """Calls the estimator every ``estimate_every_ticks`` ticks and filters what it sees.

    Remembers when the target was last seen (:meth:`lost_for_s`) and for how many
    accepted estimates in a row it has moved faster than ``max_target_speed_m_s``
    (:meth:`too_fast`). Per tick: :attr:`seen`, :attr:`estimate_m` (the raw
    estimate, NaN when none) and the estimator's wall-clock and CPU time
    (:attr:`estimate_s`, :attr:`estimate_cpu_s`; set even when it raised).
    """

    def __init__(self, estimator: Any, config: ReachConfig) -> None:
        self.estimator = estimator
        self.config = config
        self.filter = AlphaBetaFilter(
            config.filter_alpha,
            config.filter_beta,
            config.gate_m,
            config.gate_reset_count,
            static_speed_m_s=config.static_speed_m_s,
            static_gate_m=config.static_gate_m,
        )
        self.last_seen_s = -math.inf
        self._last_estimate_tick = -(10**9)
        self._fast = 0
        self.seen = False
        self.estimate_m = np.full(3, np.nan)
        self.estimate_s = 0.0
        self.estimate_cpu_s = 0.0

    def begin_tick(self) -> None:
        """Forget the last tick's sighting and times."""
        self.seen = False
        self.estimate_m[:] = np.nan
        self.estimate_s = self.estimate_cpu_s = 0.0

    def lost_for_s(self, now_s: float) -> float:
        """Seconds since the target was last seen (inf: never)."""
        return now_s - self.last_seen_s

    def look(self, robot: Any, tick: int, now_s: float) -> bool:
        """Estimate (when due) and filter; True when the filter accepted a new estimate.

        An estimate that is None, not of shape (3,) or not finite is "not seen".
        The estimator's exceptions propagate (the tick's fault).
        """
        if tick - self._last_estimate_tick < self.config.estimate_every_ticks:
            return False
        self._last_estimate_tick = tick
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            z = self.estimator.estimate(robot)
        finally:
            self.estimate_s = time.perf_counter() - t0
            self.estimate_cpu_s = time.thread_time() - c0
        if z is None:
            return False
        z = np.asarray(z, dtype=float)
        if z.shape != (3,) or not np.all(np.isfinite(z)):
            return False
        self.seen = True
        self.estimate_m[:] = z
        self.last_seen_s = now_s
        return self.filter.update(z, now_s)

    def too_fast(self, phase: ReachPhase) -> str | None:
        """After an accepted estimate: the stop reason once the target moved too fast too long.

        Only phases that :attr:`~ReachPhase.checks_target_speed` count; any other
        phase, or a slower target, resets the count.
        """
        cfg = self.config
        if not phase.checks_target_speed:
            self._fast = 0
            return None
        speed = self.filter.speed_m_s
        if not speed > cfg.max_target_speed_m_s:
            self._fast = 0
            return None
        self._fast += 1
        if self._fast < cfg.speed_ticks:
            return None
        return (
            f"target moving at {speed:.2f} m/s, above the limit {cfg.max_target_speed_m_s:.2f} m/s"
        )
