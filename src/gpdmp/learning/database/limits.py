"""Plausibility limits: bounds outside which a finite number is a mistake, not data."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.errors import DatabaseError

# --------------------------------------------------------------------------- plausibility


@dataclass(frozen=True)
class PlausibilityLimits:
    """Bounds outside which a finite number is treated as a mistake, not as data.

    A demonstration whose values break one of these bounds is refused with a
    :class:`~gpdmp.errors.DatabaseError` naming the field (and the file, line or
    demonstration when it comes from a file), so a wrong unit or a typo never
    becomes a motion. The defaults (:data:`DEFAULT_LIMITS`) are far outside what a
    real arm produces; pass your own instance as ``limits=`` to
    :class:`Demonstration`, the readers, :class:`MovementDatabase` and
    :meth:`MovementDatabase.import_from` to tighten or widen them.

    Parameters
    ----------
    max_abs_joint_rad : float
        Largest allowed ``|q|`` of a joint angle, radians (default ``4 pi``: two turns).
    min_rate_hz, max_rate_hz : float
        Allowed sampling rate range, Hz (default 1 .. 10000).
    max_duration_s : float
        Longest allowed demonstration, seconds (default 600).
    max_abs_position_m : float
        Largest allowed ``|x|``, ``|y|``, ``|z|`` of an endpoint or camera
        endpoint in the base frame, metres (default 10).

    Raises
    ------
    DatabaseError
        If a bound is not a positive finite number or ``min_rate_hz > max_rate_hz``.
    """

    max_abs_joint_rad: float = 4.0 * math.pi
    min_rate_hz: float = 1.0
    max_rate_hz: float = 10000.0
    max_duration_s: float = 600.0
    max_abs_position_m: float = 10.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise DatabaseError(f"PlausibilityLimits.{f.name} must be a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value) or value <= 0.0:
                raise DatabaseError(
                    f"PlausibilityLimits.{f.name} must be positive and finite, got {value}"
                )
            object.__setattr__(self, f.name, value)
        if self.min_rate_hz > self.max_rate_hz:
            raise DatabaseError(
                f"PlausibilityLimits: min_rate_hz {self.min_rate_hz} > max_rate_hz "
                f"{self.max_rate_hz}"
            )


#: The limits every reader and :class:`Demonstration` use unless given ``limits=``.
DEFAULT_LIMITS = PlausibilityLimits()


def _clean_limits(limits: Any) -> PlausibilityLimits:
    if limits is None:
        return DEFAULT_LIMITS
    if not isinstance(limits, PlausibilityLimits):
        raise DatabaseError(f"limits must be a PlausibilityLimits, got {type(limits).__name__}")
    return limits


#: bounds so wide that only the structural checks act (used to migrate old rows as they are)
_NO_LIMITS = PlausibilityLimits(1e300, 1e-300, 1e300, 1e300, 1e300)
