"""A target moving through waypoints (:class:`TargetPath`) and its CSV file."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpdmp._io import atomic_write_text
from gpdmp.errors import ReachError

__all__ = ["MAX_PATH_POSITION_M", "MAX_PATH_TIME_S", "MIN_WAYPOINT_STEP_S", "TargetPath"]

#: Plausibility bounds of a target path: waypoint times (s), positions (m), time steps (s).
MAX_PATH_TIME_S = 1e6
MAX_PATH_POSITION_M = 100.0
MIN_WAYPOINT_STEP_S = 1e-6


@dataclass(frozen=True, eq=False)
class TargetPath:
    """A target moving through waypoints, linearly interpolated in time.

    Before the first waypoint's time the target is at the first point, after the
    last one at the last point.

    Parameters
    ----------
    times_s
        Strictly increasing waypoint times, seconds, shape (K,).
    points_m
        Waypoints in the robot's base frame, metres, shape (K, 3).
    """

    times_s: np.ndarray
    points_m: np.ndarray

    def __post_init__(self) -> None:
        t = np.array(self.times_s, dtype=float).reshape(-1)
        p = np.array(self.points_m, dtype=float)
        if p.ndim == 1 and p.shape == (3,) and t.size == 1:
            p = p[None, :]
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] != t.size or t.size < 1:
            raise ReachError(
                f"a target path needs K times and (K, 3) points, got times {t.shape} and "
                f"points {p.shape}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            raise ReachError("a target path must be finite (no NaN or inf)")
        if np.any(np.abs(t) > MAX_PATH_TIME_S):
            raise ReachError(
                f"waypoint times must lie within +-{MAX_PATH_TIME_S:g} s, got {np.abs(t).max():g} s"
            )
        if np.any(np.abs(p) > MAX_PATH_POSITION_M):
            raise ReachError(
                f"waypoints must lie within {MAX_PATH_POSITION_M:g} m of the base, got "
                f"{np.abs(p).max():g} m (millimetres?)"
            )
        if t.size > 1 and np.any(np.diff(t) < MIN_WAYPOINT_STEP_S):
            raise ReachError(
                "the waypoint times of a target path must be strictly increasing, at least "
                f"{MIN_WAYPOINT_STEP_S:g} s apart"
            )
        t.setflags(write=False)
        p.setflags(write=False)
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "points_m", p)

    @classmethod
    def static(cls, point_m: Sequence[float]) -> TargetPath:
        """A target that does not move."""
        return cls(np.zeros(1), np.asarray(point_m, dtype=float).reshape(1, 3))

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str]) -> TargetPath:
        """Read waypoints from a CSV file with the columns ``time_s,x_m,y_m,z_m``.

        One header row naming these four columns (in this order), then one waypoint
        per row: the time in seconds since the run started and the target position
        in metres in the robot's base frame (x forward, y left, z up). Lines starting
        with ``#`` are comments.
        """
        path = Path(path)
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except UnicodeDecodeError as exc:
            raise ReachError(f"{path}: not a text CSV file") from exc
        rows = [ln.strip() for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
        if not rows:
            raise ReachError(f"{path}: empty target path (expected time_s,x_m,y_m,z_m)")
        header = [h.strip() for h in rows[0].split(",")]
        if header != ["time_s", "x_m", "y_m", "z_m"]:
            raise ReachError(f"{path}: header must be 'time_s,x_m,y_m,z_m', got {rows[0]!r}")
        values = []
        for n, row in enumerate(rows[1:], start=2):
            parts = row.split(",")
            if len(parts) != 4:
                raise ReachError(f"{path}: row {n} must have 4 columns, got {len(parts)}")
            try:
                values.append([float(v) for v in parts])
            except ValueError as exc:
                raise ReachError(f"{path}: row {n} is not numeric: {row!r}") from exc
        if not values:
            raise ReachError(f"{path}: no waypoints after the header")
        arr = np.array(values)
        return cls(arr[:, 0], arr[:, 1:])

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the waypoints in the format :meth:`from_csv` reads."""
        lines = ["time_s,x_m,y_m,z_m"]
        lines += [
            f"{t!r},{p[0]!r},{p[1]!r},{p[2]!r}"
            for t, p in zip(self.times_s.tolist(), self.points_m.tolist(), strict=True)
        ]
        atomic_write_text(path, "\n".join(lines) + "\n", error_cls=ReachError)

    def position(self, t_s: float) -> np.ndarray:
        """The target position (3,) in metres at time ``t_s`` seconds."""
        t = self.times_s
        if t.size == 1 or t_s <= t[0]:
            return self.points_m[0].copy()
        if t_s >= t[-1]:
            return self.points_m[-1].copy()
        k = int(np.searchsorted(t, t_s, side="right")) - 1
        s = (t_s - t[k]) / (t[k + 1] - t[k])
        return self.points_m[k] + s * (self.points_m[k + 1] - self.points_m[k])

    @property
    def max_speed_m_s(self) -> float:
        """The largest speed between waypoints, m/s."""
        if self.times_s.size < 2:
            return 0.0
        v = np.linalg.norm(np.diff(self.points_m, axis=0), axis=1) / np.diff(self.times_s)
        return float(v.max())
