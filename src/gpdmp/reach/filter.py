"""The alpha-beta filter of the target's 3-D position estimates (:class:`AlphaBetaFilter`)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["AlphaBetaFilter"]


class AlphaBetaFilter:
    """An alpha-beta (g-h) filter of 3-D positions with outlier gating and static averaging.

    Tracking: predict ``p += v dt``; with the residual ``r = z - p``:
    ``p += alpha r``, ``v += (beta / dt) r``. A measurement farther than ``gate_m``
    from the prediction is ignored as an outlier; ``reset_count`` outliers in a
    row mean the object really jumped and re-seed the filter there.

    Static averaging: while the object is still (filtered speed below
    ``static_speed_m_s`` and the tracked position within ``static_gate_m`` of the
    running mean), the accepted measurements are averaged, so the noise of a
    resting object's estimate shrinks as ``1 / sqrt(n)`` instead of staying at the
    tracking filter's level; any motion restarts the average. :attr:`best` is
    that mean once it holds ``static_min_count`` measurements, else the tracked
    position. Mutable on purpose (updated in place every tick, no allocation).
    """

    def __init__(
        self,
        alpha: float,
        beta: float,
        gate_m: float,
        reset_count: int,
        *,
        static_speed_m_s: float = 0.05,
        static_gate_m: float = 0.005,
        static_min_count: int = 6,
    ) -> None:
        self.alpha, self.beta, self.gate_m, self.reset_count = alpha, beta, gate_m, reset_count
        self.static_speed_m_s = static_speed_m_s
        self.static_gate_m = static_gate_m
        self.static_min_count = static_min_count
        self.position = np.zeros(3)
        self.velocity = np.zeros(3)
        self.initialized = False
        self.outliers_in_row = 0
        self.last_time_s = 0.0
        self._sum = np.zeros(3)
        self._mean = np.zeros(3)
        self.static_count = 0

    def reset(self, position_m: np.ndarray, time_s: float) -> None:
        """Start again at ``position_m`` with zero velocity and an empty static average."""
        self.position[:] = position_m
        self.velocity[:] = 0.0
        self.initialized = True
        self.outliers_in_row = 0
        self.last_time_s = time_s
        self._sum[:] = position_m
        self._mean[:] = position_m
        self.static_count = 1

    def update(self, z: np.ndarray, time_s: float) -> bool:
        """Feed one measurement (3,) taken at ``time_s``; False if it was rejected as an outlier."""
        if not self.initialized:
            self.reset(z, time_s)
            return True
        dt = time_s - self.last_time_s
        if dt <= 0:
            dt = 1e-6
        pred = self.position + self.velocity * dt
        r = z - pred
        if math.sqrt(float(r @ r)) > self.gate_m:
            self.outliers_in_row += 1
            if self.outliers_in_row >= self.reset_count:
                self.reset(z, time_s)
                return True
            return False
        self.outliers_in_row = 0
        self.position[:] = pred + self.alpha * r
        self.velocity += (self.beta / dt) * r
        self.last_time_s = time_s
        d = self.position - self._mean
        if self.speed_m_s > self.static_speed_m_s or math.sqrt(float(d @ d)) > self.static_gate_m:
            self._sum[:] = self.position
            self.static_count = 1
        else:
            self._sum += z
            self.static_count += 1
        np.multiply(self._sum, 1.0 / self.static_count, out=self._mean)
        return True

    @property
    def best(self) -> np.ndarray:
        """The best position estimate (3,): the static mean when still, else the tracked position."""
        return self._mean if self.static_count >= self.static_min_count else self.position

    @property
    def speed_m_s(self) -> float:
        """The filtered speed, m/s."""
        return math.sqrt(float(self.velocity @ self.velocity))
