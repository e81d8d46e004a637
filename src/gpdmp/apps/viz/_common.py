"""What the viewer modules share: the Rerun SDK import, the timelines, entity paths and colours."""

from __future__ import annotations

import importlib
from typing import Any

from gpdmp.errors import VizError

INSTALL_HINT = "pip install gpdmp[viz]"
TIMELINE = "time"
TICKS = "tick"

#: The entity paths :func:`log_reach` writes (images: see the module docstring).
ENTITIES: dict[str, str] = {
    "arm": "world/arm",
    "hand_measured": "world/hand/measured",
    "hand_commanded": "world/hand/commanded",
    "path_executed": "world/paths/executed",
    "path_planned": "world/paths/planned",
    "ball_true": "world/ball/true",
    "ball_filtered": "world/ball/filtered",
    "ball_estimate": "world/ball/estimate",
    "goal_hand": "world/goal/hand",
    "goal_deviation": "world/goal/deviation",
    "scene": "views/scene",
    "hand_error": "plots/hand_error_m",
    "events": "events",
}

_COLORS = {
    "arm": (90, 110, 140),
    "measured": (30, 120, 220),
    "commanded": (250, 150, 30),
    "true": (220, 30, 30),
    "filtered": (30, 170, 60),
    "estimate": (150, 150, 150),
    "goal": (170, 60, 200),
}


def _rerun() -> Any:
    """The ``rerun`` module, or :class:`VizError` with the install hint."""
    try:
        return importlib.import_module("rerun")
    except ImportError as exc:
        raise VizError(
            f"logging to the Rerun viewer needs the Rerun SDK (rerun-sdk): {INSTALL_HINT}"
        ) from exc


def _rerun_chunk() -> Any:
    _rerun()
    try:
        return importlib.import_module("rerun.chunk")
    except ImportError as exc:  # an SDK too old to read .rrd files back
        raise VizError(
            f"reading .rrd files needs rerun-sdk >= 0.46 (rerun.chunk): {INSTALL_HINT}"
        ) from exc
