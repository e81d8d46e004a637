"""Validation of the numbers given to a DMP (DMPError naming the fault)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gpdmp.errors import DMPError

# --------------------------------------------------------------------------- validation


def _as_float(value: Any, name: str, *, positive: bool = False) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise DMPError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(out):
        raise DMPError(f"{name} must be finite, got {out}")
    if positive and out <= 0.0:
        raise DMPError(f"{name} must be positive, got {out}")
    return out


def _as_vector(value: Any, name: str, n_dims: int | None = None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DMPError(f"{name} must be an array of numbers") from exc
    if arr.ndim == 0 and n_dims is not None:
        arr = np.full(n_dims, float(arr))
    if arr.ndim != 1 or arr.size == 0:
        raise DMPError(f"{name} must have shape (D,), got shape {arr.shape}")
    if n_dims is not None and arr.shape[0] != n_dims:
        raise DMPError(f"{name} must have shape ({n_dims},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DMPError(f"{name} contains NaN or inf")
    return arr


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


def _check_positions(positions: Any) -> np.ndarray:
    try:
        y = np.array(positions, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DMPError("positions must be an array of numbers of shape (T, D)") from exc
    if y.ndim != 2:
        hint = " (use positions.reshape(-1, 1) for one joint)" if y.ndim == 1 else ""
        raise DMPError(f"positions must have shape (T, D), got shape {y.shape}{hint}")
    if y.shape[1] < 1:
        raise DMPError(f"positions must have at least one joint, got shape {y.shape}")
    if not np.isfinite(y).all():
        bad = ~np.isfinite(y)
        row = int(np.argwhere(bad)[0, 0])
        raise DMPError(
            f"positions contain NaN or inf ({int(bad.sum())} values, first at row {row})"
        )
    return y


def _check_window(window: int | None, order: int, n_samples: int) -> tuple[int | None, int]:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise DMPError(f"Savitzky-Golay order must be an integer >= 1, got {order!r}")
    if window is None:
        return None, int(order)
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)):
        raise DMPError(f"Savitzky-Golay window must be an odd integer, got {window!r}")
    window = int(window)
    if window % 2 == 0 or window <= order or window > n_samples:
        raise DMPError(
            f"Savitzky-Golay window must be odd, > order={order} and <= the "
            f"{n_samples} samples, got {window}"
        )
    return window, int(order)
