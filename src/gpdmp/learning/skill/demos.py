"""A demonstration's DMP and query, checked (the skill's view of a demonstration)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gpdmp.core.dmp import DMP
from gpdmp.errors import SkillError
from gpdmp.learning.skill.checks import MAX_ANGLE_RAD


def _fit_demo(demo: Any, n_basis: int, opts: Mapping[str, Any]) -> DMP:
    """The DMP of one demonstration, its joint values and rate checked first."""
    ident = getattr(demo, "id", None)
    name = f"demonstration {ident if ident is not None else '(unsaved)'}"
    try:
        rate = float(demo.rate_hz)
    except (TypeError, ValueError):
        raise SkillError(f"{name}: the rate {demo.rate_hz!r} is not a number (Hz)") from None
    if not 1e-3 <= rate <= 1e6:
        raise SkillError(f"{name}: the rate {rate:.3g} Hz is not in [0.001, 1e6] Hz")
    pos = np.asarray(demo.positions, dtype=float)
    with np.errstate(invalid="ignore"):
        ok = bool(np.all(np.isfinite(pos) & (np.abs(pos) <= MAX_ANGLE_RAD)))
    if not ok:
        raise SkillError(
            f"{name}: the joint values must be finite and within +-{MAX_ANGLE_RAD:g} rad "
            f"(largest magnitude {float(np.nanmax(np.abs(pos))) if pos.size else 0:.3g})"
        )
    return DMP.fit(pos, 1.0 / rate, n_basis, **opts)


def _demo_query(demo: Any, kind: str) -> np.ndarray:
    value = getattr(demo, kind, None)
    if value is None:
        ident = getattr(demo, "id", None)
        raise SkillError(
            f"demonstration {ident if ident is not None else '(unsaved)'} has no {kind}; "
            + (
                "run the vision step first or learn from 'endpoint'"
                if kind == "camera_endpoint"
                else ""
            )
        )
    return np.asarray(value, dtype=float)
