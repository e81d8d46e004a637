"""Validation of a demonstration's fields: end points, joint names and ranges, metadata, labels, ids."""

from __future__ import annotations

import json
import operator
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gpdmp.errors import DatabaseError
from gpdmp.learning.database.limits import DEFAULT_LIMITS, PlausibilityLimits
from gpdmp.learning.database.schema import _RESERVED

#: Longest robot or task label, characters.
MAX_LABEL_CHARS = 200


# --------------------------------------------------------------------------- validation


def _vector3(
    value: Any, what: str, limits: PlausibilityLimits = DEFAULT_LIMITS
) -> np.ndarray | None:
    if value is None:
        return None
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DatabaseError(f"{what} must be 3 numbers in metres, got {value!r}") from exc
    if arr.shape != (3,):
        raise DatabaseError(f"{what} must have shape (3,) (x, y, z in metres), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DatabaseError(f"{what} must be finite, got {arr.tolist()}")
    bound = limits.max_abs_position_m
    for axis, v in zip("xyz", arr.tolist(), strict=True):
        if abs(v) > bound:
            raise DatabaseError(
                f"{what} {axis} = {v!r} m is implausible: more than {bound:g} m from the base "
                "(PlausibilityLimits.max_abs_position_m; a value in mm or cm?)"
            )
    arr.setflags(write=False)
    return arr


def _check_joint_range(
    q: np.ndarray, names: Sequence[str], limits: PlausibilityLimits
) -> tuple[int, int] | None:
    """(sample, joint) of the first angle beyond ``max_abs_joint_rad``, or ``None``."""
    bad = np.argwhere(np.abs(q) > limits.max_abs_joint_rad)
    if bad.size == 0:
        return None
    return int(bad[0][0]), int(bad[0][1])


def _joint_range_message(q: np.ndarray, names: Sequence[str], k: int, j: int, bound: float) -> str:
    return (
        f"positions: sample {k}, joint {names[j]} is {float(q[k, j])!r} rad, implausible "
        f"(|q| <= {bound:.6g} rad, PlausibilityLimits.max_abs_joint_rad; degrees?)"
    )


#: How deeply metadata JSON may nest (objects and lists); deeper is refused, not recursed.
MAX_METADATA_DEPTH = 32


def _metadata_depth_ok(value: Any, depth: int = 0) -> bool:
    """Whether ``value`` nests at most :data:`MAX_METADATA_DEPTH` deep (iteratively)."""
    stack = [(value, depth)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, Mapping | list | tuple):
            if d >= MAX_METADATA_DEPTH:
                return False
            items = v.values() if isinstance(v, Mapping) else v
            stack.extend((item, d + 1) for item in items)
    return True


def parse_metadata_json(text: str, where: str) -> dict[str, Any]:
    """A demonstration's metadata from JSON text: an object, bounded in depth and size."""
    from gpdmp._io import load_json

    try:
        value = load_json(
            str(text), max_depth=MAX_METADATA_DEPTH, error_cls=DatabaseError, what=where
        )
    except DatabaseError:
        raise
    except (ValueError, RecursionError) as exc:
        raise DatabaseError(f"{where}: bad metadata JSON: {exc}") from None
    if not isinstance(value, dict):
        raise DatabaseError(f"{where}: metadata must be a JSON object")
    return value


def _clean_metadata(metadata: Any) -> dict[str, Any]:
    if metadata is None:
        return {}
    if isinstance(metadata, Mapping) and not _metadata_depth_ok(metadata):
        raise DatabaseError(f"metadata nests deeper than {MAX_METADATA_DEPTH} levels")
    if not isinstance(metadata, Mapping):
        raise DatabaseError(f"metadata must be a dict, got {type(metadata).__name__}")
    for key in metadata:
        if not isinstance(key, str):
            raise DatabaseError(f"metadata keys must be strings, got {key!r}")
    try:
        text = json.dumps(dict(metadata), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise DatabaseError(f"metadata must be JSON-serializable (no NaN/inf): {exc}") from exc
    return json.loads(text)


def _clean_joint_names(names: Any, n_joints: int) -> tuple[str, ...]:
    if names is None:
        return tuple(f"joint_{i}" for i in range(n_joints))
    if isinstance(names, str):
        raise DatabaseError("joint_names must be a sequence of names, not one string")
    try:
        names = tuple(names)
    except TypeError as exc:
        raise DatabaseError(f"joint_names must be a sequence of strings, got {names!r}") from exc
    if len(names) != n_joints:
        raise DatabaseError(
            f"joint_names has {len(names)} names but positions have {n_joints} joints (columns)"
        )
    for name in names:
        if not isinstance(name, str) or not name.strip() or name != name.strip():
            raise DatabaseError(
                f"joint names must be non-empty strings without edge spaces: {name!r}"
            )
        if any(ord(c) < 32 for c in name):
            raise DatabaseError(f"joint name {name!r} contains a control character")
        if name in _RESERVED or f"{name}_rad" in _RESERVED:
            raise DatabaseError(f"joint name {name!r} is reserved (a CSV column name)")
    if len(set(names)) != len(names):
        raise DatabaseError(f"joint names must be unique, got {names}")
    return names


def _clean_label(value: Any, what: str) -> str | None:
    """A robot or task label: ``None`` (unknown) or a short one-line string."""
    if value is None:
        return None
    if not isinstance(value, str):
        raise DatabaseError(f"{what} must be a string or None, got {type(value).__name__}")
    if not value.strip() or value != value.strip():
        raise DatabaseError(f"{what} must be a non-empty string without edge spaces: {value!r}")
    if any(ord(c) < 32 for c in value):
        raise DatabaseError(f"{what} {value!r} contains a control character")
    if len(value) > MAX_LABEL_CHARS:
        raise DatabaseError(f"{what} is longer than {MAX_LABEL_CHARS} characters")
    return value


def _clean_id(value: Any) -> int:
    if isinstance(value, bool):
        raise DatabaseError(f"a demonstration id must be an integer, got {value!r}")
    try:
        ident = operator.index(value)
    except TypeError as exc:
        raise DatabaseError(f"a demonstration id must be an integer, got {value!r}") from exc
    if ident < 1:
        raise DatabaseError(f"a demonstration id is a positive integer, got {ident}")
    return ident
