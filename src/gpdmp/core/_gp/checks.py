"""Validation of the Gaussian processes' inputs (GPError naming the fault)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gpdmp.errors import GPError

#: Inputs and outputs larger than this in magnitude are refused as absurd: their
#: squares and variances would overflow.
MAX_ABS_VALUE = 1e100


def _nonfinite_prediction(what: str) -> GPError:
    return GPError(
        f"the Gaussian process predicted a non-finite {what} (NaN or inf): its state is "
        "damaged or overflowed; refusing to return it"
    )


def _as_array(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise GPError(f"{name} must be numeric, got {type(value).__name__}: {exc}") from None
    if arr.size and not np.all(np.isfinite(arr)):
        raise GPError(f"{name} contains NaN or infinite values")
    return arr


def _not_absurd(name: str, arr: np.ndarray) -> None:
    """GPError when values are too large to square (|v| > :data:`MAX_ABS_VALUE`)."""
    if arr.size:
        big = float(np.max(np.abs(arr)))
        if big > MAX_ABS_VALUE:
            raise GPError(
                f"{name} contains a value of magnitude {big:.3g}, above {MAX_ABS_VALUE:.0e}: "
                "absurd for a regression (wrong units or a damaged value?)"
            )


def _inputs(name: str, value: Any, n_inputs: int | None) -> np.ndarray:
    X = _as_array(name, value)
    if X.ndim != 2:
        raise GPError(f"{name} must be a 2-D array (n_points, n_inputs), got shape {X.shape}")
    if n_inputs is not None and X.shape[1] != n_inputs:
        raise GPError(
            f"{name} has {X.shape[1]} input dimensions, the process was fitted on {n_inputs}"
        )
    return X


def _targets(value: Any, n: int, n_outputs: int | None) -> np.ndarray:
    Y = _as_array("Y", value)
    if Y.ndim == 1:
        Y = Y[:, None]
    if Y.ndim != 2:
        raise GPError(f"Y must be 1-D (n,) or 2-D (n, m), got shape {Y.shape}")
    if Y.shape[0] != n:
        raise GPError(f"X has {n} points but Y has {Y.shape[0]} rows")
    if Y.shape[1] == 0:
        raise GPError("Y has no output columns")
    if n_outputs is not None and Y.shape[1] != n_outputs:
        raise GPError(f"Y has {Y.shape[1]} outputs, the process was fitted on {n_outputs}")
    return Y


def _resolve_groups(groups: Any, m: int) -> dict[str, np.ndarray]:
    if groups is None or (isinstance(groups, str) and groups == "shared"):
        return {"all": np.arange(m)}
    if isinstance(groups, str):
        if groups == "per_output":
            return {f"y{j}": np.array([j]) for j in range(m)}
        raise GPError(f"groups must be 'shared', 'per_output' or a mapping, got {groups!r}")
    if not isinstance(groups, Mapping) or not groups:
        raise GPError(
            "groups must be 'shared', 'per_output' or a non-empty mapping name -> columns"
        )
    out: dict[str, np.ndarray] = {}
    owner = np.full(m, -1)
    for gi, (name, cols) in enumerate(groups.items()):
        if not isinstance(name, str) or not name:
            raise GPError(f"group names must be non-empty strings, got {name!r}")
        if isinstance(cols, slice):
            idx = np.arange(m)[cols]
        else:
            try:
                idx = np.atleast_1d(np.asarray(list(cols) if not np.isscalar(cols) else [cols]))
            except TypeError:
                raise GPError(f"group {name!r}: columns must be integers, got {cols!r}") from None
        if idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
            raise GPError(f"group {name!r}: columns must be a non-empty list of integers")
        if idx.min() < 0 or idx.max() >= m:
            raise GPError(f"group {name!r}: columns must lie in 0..{m - 1}, got {idx.tolist()}")
        taken = idx[owner[idx] >= 0]
        if taken.size or len(np.unique(idx)) != idx.size:
            raise GPError(f"group {name!r}: columns {taken.tolist() or idx.tolist()} appear twice")
        owner[idx] = gi
        out[name] = idx.astype(np.intp)
    missing = np.flatnonzero(owner < 0)
    if missing.size:
        raise GPError(f"output columns {missing.tolist()} are in no group")
    return out


def _nonzero_scale(s: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Replace scales that are zero (up to rounding) by 1, as scikit-learn does."""
    s = np.array(s, dtype=float)
    s[s <= 10.0 * np.finfo(float).eps * np.maximum(1.0, ref)] = 1.0
    return s
