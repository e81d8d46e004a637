"""Uniform resampling of time-stamped joint samples (loggers' jittered timestamps).

A :class:`~gpdmp.learning.database.Demonstration` is sampled at one fixed rate; recordings
are not: a ROS ``/joint_states`` topic, a CSV logger or a teleoperation rig
timestamps each sample when it arrives, a little early or late. This module puts
such samples onto a uniform grid.

The method (documented, and its error measured in ``tests/test_formats_resample.py``):

* the grid is ``t0 + k / rate_hz`` for ``k = 0 .. floor((t_end - t0) * rate_hz)``
  (``t0`` the first sample's time; the last grid point is at most one period
  before the last sample);
* each joint is interpolated separately onto the grid, by default with a
  piecewise-cubic Hermite interpolant (``"pchip"``, :class:`scipy.interpolate.
  PchipInterpolator`): C1, exact at every recorded sample, and *shape
  preserving*, so between two samples it never goes beyond them: a resampled
  angle never leaves the range the robot actually visited (no overshoot
  towards a joint limit, unlike an unconstrained cubic spline). ``"linear"``
  and ``"cubic"`` (a not-a-knot cubic spline) are the alternatives;
* timestamps must increase; an exact repeat of a sample (same time, same
  values) is dropped, a repeated time with other values is an error; a gap
  longer than ``max_gap_s`` (default: 5 median periods) is an error, because
  interpolating across it would invent a movement (split the recording first,
  :mod:`gpdmp.formats.segment`).

For a smooth movement (a 1.2 s minimum-jerk reach of 1 rad) logged at 100 Hz with
timestamps jittered by up to ±30 % of a period, the ``"pchip"`` resampling error
is below 1e-4 rad (the test asserts the bound).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from gpdmp.errors import DatabaseError

__all__ = [
    "RESAMPLE_METHODS",
    "estimate_rate",
    "is_uniform",
    "resample_uniform",
]

ResampleMethod = Literal["pchip", "linear", "cubic"]
#: The interpolation methods :func:`resample_uniform` accepts.
RESAMPLE_METHODS: tuple[str, ...] = ("pchip", "linear", "cubic")
#: Default largest allowed gap, in median sample periods.
GAP_PERIODS = 5.0


def _check_times(times: np.ndarray, where: str) -> None:
    if times.ndim != 1 or times.shape[0] < 2:
        raise DatabaseError(f"{where}need at least 2 time stamps, got {times.shape}")
    if not np.all(np.isfinite(times)):
        k = int(np.argmax(~np.isfinite(times)))
        raise DatabaseError(f"{where}time stamp {k} is not finite ({times[k]})")


def estimate_rate(times: np.ndarray) -> float:
    """The sampling rate of time stamps (s), Hz.

    The mean rate ``(N - 1) / (t_end - t0)`` (jitter does not accumulate) when
    no interval is longer than 2 median periods, else ``1 / median(diff)``.
    Rounded to a whole number of Hz when that is within 0.2 % (a logger at
    "100 Hz" gives 100.0, not 99.97), else to 0.01 Hz.
    """
    times = np.asarray(times, dtype=np.float64)
    _check_times(times, "")
    dt = np.diff(times)
    dt = dt[dt > 0]
    if dt.size == 0:
        raise DatabaseError("cannot estimate a sampling rate: the time stamps do not increase")
    median = float(np.median(dt))
    if np.max(dt) < 2.0 * median:  # no dropped samples: the mean period, unbiased by jitter
        rate = (times.shape[0] - 1) / float(times[-1] - times[0])
    else:
        rate = 1.0 / median
    whole = round(rate)
    if whole >= 1 and abs(rate - whole) <= 0.002 * rate:
        return float(whole)
    return round(rate, 2)


def is_uniform(times: np.ndarray, rate_hz: float, *, tolerance: float = 1e-3) -> bool:
    """Whether ``times[k] == times[0] + k / rate_hz`` within ``tolerance`` periods."""
    times = np.asarray(times, dtype=np.float64)
    if times.ndim != 1 or times.shape[0] < 2:
        return False
    expected = times[0] + np.arange(times.shape[0]) / float(rate_hz)
    return bool(np.max(np.abs(times - expected)) <= tolerance / float(rate_hz))


def resample_uniform(
    times: np.ndarray,
    values: np.ndarray,
    rate_hz: float,
    *,
    method: ResampleMethod = "pchip",
    max_gap_s: float | None = None,
    where: str = "",
) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate samples at increasing ``times`` (s) onto a uniform grid at ``rate_hz``.

    Parameters
    ----------
    times : array_like, shape (N,)
        Sample times, seconds, increasing.
    values : array_like, shape (N, D)
        One row per sample (joint angles in radians, ...).
    rate_hz : float
        Rate of the uniform grid, Hz.
    method : {"pchip", "linear", "cubic"}
        Interpolation (see the module docstring); ``"pchip"`` never overshoots.
    max_gap_s : float, optional
        Largest allowed interval between two samples, seconds; default 5 median
        sample periods.
    where : str
        Prefix of error messages (the file and the demonstration).

    Returns
    -------
    grid : ndarray, shape (M,)
        ``times[0] + arange(M) / rate_hz``.
    resampled : ndarray, shape (M, D)

    Raises
    ------
    DatabaseError
        Non-finite or decreasing times, a repeated time with different values, a
        gap longer than ``max_gap_s``, fewer than 2 grid points, an unknown method.
    """
    if method not in RESAMPLE_METHODS:
        raise DatabaseError(
            f"{where}unknown resampling method {method!r}; use one of {', '.join(RESAMPLE_METHODS)}"
        )
    t = np.asarray(times, dtype=np.float64)
    y = np.asarray(values, dtype=np.float64)
    _check_times(t, where)
    if y.ndim != 2 or y.shape[0] != t.shape[0]:
        raise DatabaseError(f"{where}values must have shape ({t.shape[0]}, D), got {y.shape}")
    rate = float(rate_hz)
    if not math.isfinite(rate) or rate <= 0.0:
        raise DatabaseError(f"{where}the resampling rate must be positive, got {rate_hz!r} Hz")
    dt = np.diff(t)
    if np.any(dt < 0):
        k = int(np.argmax(dt < 0)) + 1
        raise DatabaseError(
            f"{where}time stamps go backwards at sample {k} ({t[k - 1]!r} s then {t[k]!r} s)"
        )
    repeat = dt == 0
    if np.any(repeat):
        same = np.all(y[1:][repeat] == y[:-1][repeat], axis=1)
        if not np.all(same):
            k = int(np.flatnonzero(repeat)[np.argmin(same)]) + 1
            raise DatabaseError(
                f"{where}sample {k} repeats the time {t[k]!r} s with different values"
            )
        keep = np.concatenate([[True], ~repeat])
        t, y = t[keep], y[keep]
        dt = np.diff(t)
        if t.shape[0] < 2:
            raise DatabaseError(f"{where}need at least 2 distinct time stamps")
    limit = GAP_PERIODS * float(np.median(dt)) if max_gap_s is None else float(max_gap_s)
    if np.max(dt) > limit:
        k = int(np.argmax(dt)) + 1
        raise DatabaseError(
            f"{where}a gap of {dt[k - 1]:.6g} s between samples {k - 1} and {k} "
            f"(at {t[k - 1]:.6g} s) is longer than {limit:.6g} s: interpolating across "
            "it would invent a movement; split the recording at gaps (segmentation)"
        )
    n = math.floor((t[-1] - t[0]) * rate + 1e-9) + 1
    if n < 2:
        raise DatabaseError(
            f"{where}the recording lasts {t[-1] - t[0]:.6g} s: less than 2 samples at {rate:g} Hz"
        )
    grid = t[0] + np.arange(n) / rate
    grid[-1] = min(grid[-1], t[-1])  # rounding never steps past the data
    if method == "linear":
        out = np.column_stack([np.interp(grid, t, y[:, j]) for j in range(y.shape[1])])
    else:
        from scipy.interpolate import CubicSpline, PchipInterpolator

        if method == "cubic" and t.shape[0] >= 4:
            out = CubicSpline(t, y, axis=0)(grid)
        elif method == "cubic":
            out = np.column_stack([np.interp(grid, t, y[:, j]) for j in range(y.shape[1])])
        else:
            out = PchipInterpolator(t, y, axis=0)(grid)
    return grid, np.asarray(out, dtype=np.float64).reshape(n, y.shape[1])
