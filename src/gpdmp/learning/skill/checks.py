"""The plausibility checks of a skill's data (when it is built, added to and loaded)."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from gpdmp.errors import SkillError
from gpdmp.learning.skill.layout import ParameterLayout

#: Plausibility bounds of a skill's data, checked when it is built and loaded:
#: joint angles (goals and starts) within +-MAX_ANGLE_RAD, durations in
#: (0, MAX_DURATION_S], forcing-term weights within +-MAX_WEIGHT, positions
#: (queries, endpoints) within +-MAX_POSITION_M of the base.
MAX_ANGLE_RAD = 100.0
MAX_DURATION_S = 1e4
MAX_WEIGHT = 1e12
MAX_POSITION_M = 100.0


def _checked_target(target: Any) -> np.ndarray:
    x = np.asarray(target, dtype=float)
    if x.shape != (3,):
        raise SkillError(f"a target must have shape (3,) in metres, got {x.shape}")
    if not (math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2])):
        raise SkillError("the target contains NaN or inf")
    return x


def _checked_targets(targets: Any) -> np.ndarray:
    x = np.asarray(targets, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != 3:
        raise SkillError(f"targets must have shape (q, 3) in metres, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise SkillError("the targets contain NaN or inf")
    return x


def _check_parameters(
    params: np.ndarray, starts: np.ndarray, layout: ParameterLayout, what: str = "dmps"
) -> None:
    """SkillError naming the first demonstration whose DMP is non-finite or implausible."""
    goal, weights, duration = layout.unpack(params)
    checks = (
        ("goal", goal.reshape(len(params), -1), MAX_ANGLE_RAD, "rad"),
        ("start", starts.reshape(len(params), -1), MAX_ANGLE_RAD, "rad"),
        ("weights", weights.reshape(len(params), -1), MAX_WEIGHT, ""),
    )
    for name, arr, bound, unit in checks:
        with np.errstate(invalid="ignore"):
            bad = ~np.all(np.isfinite(arr) & (np.abs(arr) <= bound), axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            worst = arr[i][np.argmax(np.where(np.isfinite(arr[i]), np.abs(arr[i]), np.inf))]
            raise SkillError(
                f"{what}[{i}]: the {name} holds {worst:.3g} {unit}".rstrip()
                + f", not a finite value within +-{bound:g} (wrong units or a damaged "
                "demonstration?)"
            )
    with np.errstate(invalid="ignore"):
        bad = ~((duration > 0.0) & (duration <= MAX_DURATION_S))
    if bad.any():
        i = int(np.argmax(bad))
        raise SkillError(
            f"{what}[{i}]: the duration is {duration[i]:.3g} s, not in (0, {MAX_DURATION_S:g}] s "
            "(a wrong sampling rate?)"
        )


def _check_positions(x: np.ndarray, what: str) -> None:
    if x.size and not float(np.max(np.abs(x))) <= MAX_POSITION_M:
        raise SkillError(
            f"{what} hold {float(np.max(np.abs(x))):.3g} m, beyond the plausible "
            f"+-{MAX_POSITION_M:g} m (wrong units?)"
        )


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=float)
    arr.flags.writeable = False
    return arr


def _jsonable(value: Any) -> bool:
    try:
        json.dumps(value)
    except (TypeError, ValueError):
        return False
    return True
