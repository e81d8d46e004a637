"""Joint-array checks shared by every arm model, and the description hash."""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np

from gpdmp.errors import RobotError


def as_joints(q: object, n: int, what: str) -> np.ndarray:
    """``q`` as a float array of shape (..., n), finite; else :class:`RobotError`."""
    arr = np.asarray(q, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise RobotError(f"{what} must have shape (..., {n}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise RobotError(f"{what} contains NaN or inf")
    return arr


def as_targets(target_m: object) -> np.ndarray:
    """Target position(s) as a float array of shape (..., 3), finite; else :class:`RobotError`."""
    target = np.asarray(target_m, dtype=float)
    if target.ndim == 0 or target.shape[-1] != 3:
        raise RobotError(f"target position must have shape (..., 3), got {target.shape}")
    if not np.all(np.isfinite(target)):
        raise RobotError("target position contains NaN or inf")
    return target


class JointLimitsMixin:
    """``check_joints``, ``within_limits`` and ``clip_to_limits`` from ``n_joints`` and
    ``joint_limits_rad`` (the semantics of :class:`gpdmp.robot.hoap3.HOAP3`'s)."""

    n_joints: int
    joint_limits_rad: np.ndarray

    def check_joints(self, q: object) -> np.ndarray:
        """Validate joint values (radians, metres for slide joints), shape (..., n); return them as an array.

        Raises
        ------
        RobotError
            Wrong last dimension, or NaN / inf.
        """
        return as_joints(q, self.n_joints, "arm joint angles q")

    def within_limits(self, q: object, tol_rad: float = 1e-9) -> np.ndarray:
        """Whether each posture ``q`` (..., n) is inside the joint limits (bool array (...))."""
        q = self.check_joints(q)
        lim = self.joint_limits_rad
        return np.all((q >= lim[:, 0] - tol_rad) & (q <= lim[:, 1] + tol_rad), axis=-1)

    def clip_to_limits(self, q: object) -> np.ndarray:
        """``q`` (..., n) with every joint clipped into its limits."""
        q = self.check_joints(q)
        lim = self.joint_limits_rad
        return np.clip(q, lim[:, 0], lim[:, 1])


def _canonical(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        return _canonical(value.tolist())
    if isinstance(value, bool | str) or value is None:
        return value
    if isinstance(value, int | np.integer):
        return int(value)
    x = float(value)
    if not np.isfinite(x):
        return str(x)
    return round(x, 12) + 0.0  # 12 decimals (sub-picometre), and no negative zero


def description_hash(description: dict[str, Any]) -> str:
    """sha256 (hex) of a canonical JSON of ``description`` (floats rounded to 1e-12)."""
    text = json.dumps(_canonical(description), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
