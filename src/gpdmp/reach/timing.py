"""Statistics of the per-tick times of a reach (:class:`TickTiming`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["TickTiming"]


@dataclass(frozen=True)
class TickTiming:
    """Per-tick times in seconds: the controller's own work and the estimator's (vision).

    ``control_*`` is wall-clock time excluding the estimator call and the
    robot's ``wait_tick`` (physics, sleeping); ``control_cpu_*`` the same work
    in thread CPU time (on a loaded machine the wall-clock tail includes time
    the OS gave to other processes); ``estimate_*`` is the estimator (image
    grabbing/rendering and vision) alone, over the ticks that called it.
    """

    ticks: int
    control_median_s: float
    control_p99_s: float
    control_max_s: float
    control_cpu_median_s: float
    control_cpu_p99_s: float
    control_cpu_max_s: float
    estimate_median_s: float
    estimate_p99_s: float
    estimate_max_s: float

    @classmethod
    def from_samples(
        cls, control_s: np.ndarray, estimate_s: np.ndarray, control_cpu_s: np.ndarray | None = None
    ) -> TickTiming:
        """Statistics (median, 99th percentile, max) of per-tick samples (NaN ignored)."""
        c = np.asarray(control_s, dtype=float)
        c = c[np.isfinite(c)]
        cpu = np.asarray(control_cpu_s if control_cpu_s is not None else [], dtype=float)
        cpu = cpu[np.isfinite(cpu)]
        e = np.asarray(estimate_s, dtype=float)
        e = e[np.isfinite(e) & (e > 0)]

        def stats(a: np.ndarray) -> tuple[float, float, float]:
            if a.size == 0:
                return (math.nan, math.nan, math.nan)
            return (float(np.median(a)), float(np.percentile(a, 99)), float(a.max()))

        return cls(int(c.size), *stats(c), *stats(cpu), *stats(e))

    def table(self) -> str:
        """A small text table in milliseconds."""

        def ms(v: float) -> str:
            return "    n/a" if not math.isfinite(v) else f"{v * 1e3:7.3f}"

        rows = [
            ("controller, wall clock", self.control_median_s, self.control_p99_s,
             self.control_max_s),
            ("controller, CPU time", self.control_cpu_median_s, self.control_cpu_p99_s,
             self.control_cpu_max_s),
            ("estimator (images + vision)", self.estimate_median_s, self.estimate_p99_s,
             self.estimate_max_s),
        ]  # fmt: skip
        lines = [f"per-tick timing over {self.ticks} ticks (ms)      median      p99      max"]
        lines += [f"  {name:32s} {ms(a)}  {ms(b)}  {ms(c)}" for name, a, b, c in rows]
        return "\n".join(lines)
