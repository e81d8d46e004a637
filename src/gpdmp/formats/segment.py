"""Splitting one long recording into demonstrations, in bounded memory.

``ros2 bag record`` (or a logger) runs for minutes and holds many reaches. A
:class:`Segmenter` takes the samples one at a time (:meth:`Segmenter.push`) and
hands back each finished demonstration as soon as it ends, so memory is bounded
by the longest demonstration, not by the recording. Methods
(:class:`Segmentation`):

``"none"``
    The whole recording is one demonstration.
``"gap"``
    A new demonstration starts wherever no sample arrived for more than
    ``gap_s`` seconds (the recorder was paused, or the arm's driver stopped
    publishing between reaches).
``"velocity"``
    Movement detection with hysteresis (a pause longer than ``gap_s`` also
    ends a movement; no speed is computed across it): the speed of a sample is the largest
    joint speed ``max_j |q_j(k) - q_j(k-1)| / dt`` (rad/s). A movement starts
    when the speed rises above ``start_rad_s``; it begins at the last sample
    whose speed was below the lower ``stop_rad_s`` (the rest before the slow
    onset), and ends once the speed has stayed below ``stop_rad_s`` for
    ``hold_s`` seconds (at the first of those quiet samples). The two thresholds keep sensor noise around one threshold from
    chopping a movement into pieces.
``"marker"``
    Marker messages split the recording: a ``start`` / ``stop`` marker
    (``std_msgs/String`` "start" / "stop", ``std_msgs/Bool`` true / false)
    opens or closes a demonstration; any other marker message ends the current
    demonstration and starts the next (samples before the first marker are
    dropped).

Demonstrations shorter than ``min_duration_s`` are dropped and counted in
:attr:`Segmenter.dropped` (a twitch, or the tail of a pause).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from gpdmp.errors import DatabaseError

__all__ = ["SEGMENT_METHODS", "Segment", "Segmentation", "Segmenter"]

SegmentMethod = Literal["none", "gap", "velocity", "marker"]
#: The methods of :class:`Segmentation`.
SEGMENT_METHODS: tuple[str, ...] = ("none", "gap", "velocity", "marker")
#: velocity: at most this many samples before the threshold crossing are kept
_MAX_PREROLL = 100_000


@dataclass(frozen=True)
class Segmentation:
    """How to split a recording (see the module docstring).

    Parameters
    ----------
    method : {"none", "gap", "velocity", "marker"}
    gap_s : float
        ``"gap"`` and ``"velocity"``: a pause longer than this (s) separates two
        demonstrations.
    start_rad_s, stop_rad_s : float
        ``"velocity"``: the speed (rad/s) above which a movement starts, and the
        lower one below which it may stop (``stop_rad_s < start_rad_s``).
    hold_s : float
        ``"velocity"``: how long (s) the speed must stay below ``stop_rad_s``.
    min_duration_s : float
        Shorter demonstrations are dropped (s).
    """

    method: SegmentMethod = "none"
    gap_s: float = 0.5
    start_rad_s: float = 0.1
    stop_rad_s: float = 0.03
    hold_s: float = 0.2
    min_duration_s: float = 0.2

    def __post_init__(self) -> None:
        if self.method not in SEGMENT_METHODS:
            raise DatabaseError(
                f"unknown segmentation {self.method!r}; use one of {', '.join(SEGMENT_METHODS)}"
            )
        for name in ("gap_s", "start_rad_s", "stop_rad_s", "hold_s", "min_duration_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise DatabaseError(f"Segmentation.{name} must be a number, got {value!r}")
            if not math.isfinite(value) or value < 0:
                raise DatabaseError(f"Segmentation.{name} must be >= 0 and finite, got {value}")
            object.__setattr__(self, name, float(value))
        if self.method == "gap" and self.gap_s <= 0:
            raise DatabaseError("Segmentation.gap_s must be positive")
        if self.method == "velocity" and not 0 < self.stop_rad_s < self.start_rad_s:
            raise DatabaseError(
                f"Segmentation: need 0 < stop_rad_s ({self.stop_rad_s:g}) < start_rad_s "
                f"({self.start_rad_s:g}) (the hysteresis)"
            )


@dataclass(frozen=True)
class Segment:
    """One demonstration cut from a recording: times (s, recording clock) and samples."""

    index: int
    times: np.ndarray
    values: np.ndarray

    @property
    def start_s(self) -> float:
        return float(self.times[0])

    @property
    def end_s(self) -> float:
        return float(self.times[-1])


class Segmenter:
    """Cut a stream of samples into :class:`Segment` objects (bounded memory).

    Push samples in time order with :meth:`push` (and markers with :meth:`marker`);
    each call returns the segments it finished; :meth:`finish` returns the last.
    """

    def __init__(self, segmentation: Segmentation | None = None) -> None:
        self.config = segmentation or Segmentation()
        self._t: list[float] = []
        self._q: list[np.ndarray] = []
        self._last: tuple[float, np.ndarray] | None = None
        self._open = self.config.method in ("none", "gap")  # collecting a segment?
        self._quiet_since: int | None = None  # velocity: index of the first quiet sample
        self._pre: list[tuple[float, np.ndarray]] = []  # velocity: samples since the last quiet one
        self._count = 0
        #: how many segments were shorter than ``min_duration_s`` and dropped
        self.dropped = 0

    def _emit(self, upto: int | None = None) -> list[Segment]:
        """Close the current segment (its first ``upto`` samples); keep nothing else."""
        n = len(self._t) if upto is None else upto
        out: list[Segment] = []
        if n >= 2:
            times = np.array(self._t[:n])
            if times[-1] - times[0] >= self.config.min_duration_s:
                out.append(Segment(self._count, times, np.array(self._q[:n])))
                self._count += 1
            else:
                self.dropped += 1
        elif n == 1:
            self.dropped += 1
        self._t, self._q = [], []
        self._quiet_since = None
        return out

    def push(self, t: float, q: Sequence[float] | np.ndarray) -> list[Segment]:
        """Add one sample (time in s, joint values); return the segments it finished."""
        q = np.asarray(q, dtype=np.float64)
        cfg = self.config
        out: list[Segment] = []
        last = self._last
        self._last = (t, q)
        if last is not None and t < last[0]:
            raise DatabaseError(
                f"time stamps go backwards: {last[0]!r} s then {t!r} s (sort the recording)"
            )
        if cfg.method == "gap":
            if last is not None and t - last[0] > cfg.gap_s:
                out = self._emit()
            self._t.append(t)
            self._q.append(q)
        elif cfg.method == "velocity":
            if last is not None and t - last[0] > cfg.gap_s:  # a pause in the recording
                if self._open:
                    upto = None if self._quiet_since is None else self._quiet_since + 1
                    out = self._emit(upto)
                    self._open = False
                last = None  # no speed across a gap
            speed = 0.0
            if last is not None and t > last[0]:
                speed = float(np.abs(q - last[1]).max()) / (t - last[0])
            if not self._open:
                if last is None or speed < cfg.stop_rad_s:
                    self._pre = [(t, q)]  # the last quiet sample: where a movement would start
                elif len(self._pre) < _MAX_PREROLL:
                    self._pre.append((t, q))
                if speed > cfg.start_rad_s:
                    self._open = True
                    pre = self._pre if len(self._pre) > 1 else [last, (t, q)]  # type: ignore[list-item]
                    self._t = [s[0] for s in pre]
                    self._q = [s[1] for s in pre]
                    self._pre = []
            else:
                self._t.append(t)
                self._q.append(q)
                if speed < cfg.stop_rad_s:
                    if self._quiet_since is None:
                        self._quiet_since = len(self._t) - 1
                    elif t - self._t[self._quiet_since] >= cfg.hold_s:
                        out = self._emit(self._quiet_since + 1)
                        self._open = False
                else:
                    self._quiet_since = None
        elif self._open:  # "none", or "marker" between markers
            self._t.append(t)
            self._q.append(q)
        return out

    def marker(
        self, t: float, kind: Literal["start", "stop", "boundary"] = "boundary"
    ) -> list[Segment]:
        """A marker at time ``t`` (s); only the ``"marker"`` method uses markers."""
        if self.config.method != "marker":
            return []
        out: list[Segment] = []
        if kind == "start":
            out = self._emit() if self._open else []
            self._open = True
        elif kind == "stop":
            out = self._emit() if self._open else []
            self._open = False
        else:
            out = self._emit() if self._open else []
            self._open = True
        self._t, self._q = [], []
        return out

    def finish(self) -> list[Segment]:
        """End of the recording: the segment still open (if long enough)."""
        if self.config.method == "velocity" and self._open and self._quiet_since is not None:
            return self._emit(self._quiet_since + 1)
        return self._emit() if self._open or self.config.method == "gap" else []

    @property
    def pending_samples(self) -> int:
        """Samples currently held (bounded by the longest demonstration)."""
        return len(self._t)
