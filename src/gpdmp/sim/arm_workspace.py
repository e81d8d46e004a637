"""Where an arm reaches: its sampled workspace and the task region in front of it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpdmp.errors import SimulationError


@dataclass(frozen=True, eq=False)
class ArmWorkspace:
    """Where an arm reaches, from forward kinematics of random postures (base frame, metres).

    Attributes
    ----------
    points_m
        The sampled tip positions, (N, 3).
    postures_rad
        The sampled postures, (N, n).
    front
        Unit horizontal direction of the tip in the initial posture (+x if none).
    reach_m
        Largest distance of a sample from the base origin.
    task_index
        Indices of the samples in the task region (see :class:`ArmSceneConfig`).
    centre_m
        Median of the task region.
    box_lo_m, box_hi_m
        20 % and 80 % quantiles of the task region per axis.
    """

    points_m: np.ndarray
    postures_rad: np.ndarray
    front: np.ndarray
    reach_m: float
    task_index: np.ndarray
    centre_m: np.ndarray
    box_lo_m: np.ndarray
    box_hi_m: np.ndarray

    @property
    def task_points_m(self) -> np.ndarray:
        """The samples of the task region, (K, 3)."""
        return self.points_m[self.task_index]

    @property
    def task_postures_rad(self) -> np.ndarray:
        """The postures of the task region's samples, (K, n)."""
        return self.postures_rad[self.task_index]


def arm_workspace(
    arm: object,
    n: int = 2000,
    *,
    seed: int = 0,
    floor_z_m: float = 0.0,
    wedge_deg: float = 40.0,
) -> ArmWorkspace:
    """Sample an arm's reachable workspace and find its task region in front.

    Parameters
    ----------
    arm
        An :class:`gpdmp.robot.arm.ArmModel`.
    n
        Random postures, uniform within the joint limits (seeded).
    floor_z_m
        Samples less than 5 % of the reach above this height are left out of
        the task region.
    wedge_deg
        Half-angle of the task region around the front direction, degrees.
    """
    limits = np.asarray(arm.joint_limits_rad, dtype=float)  # type: ignore[attr-defined]
    rng = np.random.default_rng(seed)
    q = rng.uniform(limits[:, 0], limits[:, 1], size=(int(n), len(limits)))
    pts = np.asarray(arm.forward_kinematics(q), dtype=float)  # type: ignore[attr-defined]
    home = np.asarray(
        arm.forward_kinematics(arm.initial_posture_rad),  # type: ignore[attr-defined]
        dtype=float,
    )
    front = np.array([home[0], home[1], 0.0])
    if np.linalg.norm(front) < 1e-6:
        front = np.array([1.0, 0.0, 0.0])
    front /= np.linalg.norm(front)
    reach = float(np.max(np.linalg.norm(pts, axis=1)))
    horiz = pts[:, :2]
    dist_h = np.linalg.norm(horiz, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_az = (horiz @ front[:2]) / dist_h
    dist = np.linalg.norm(pts, axis=1)
    ok = (
        (cos_az >= math.cos(math.radians(wedge_deg)))
        & (dist_h >= 0.15 * reach)
        & (dist <= 0.8 * reach)
        & (pts[:, 2] >= floor_z_m + 0.05 * reach)
        & (pts[:, 2] <= max(home[2], floor_z_m + 0.2 * reach))
    )
    idx = np.flatnonzero(ok)
    if len(idx) < 20:
        raise SimulationError(
            f"the arm reaches too little in front of it ({len(idx)} of {n} sampled postures "
            "in the task region); place the scene by hand (camera_position_m, ball_position_m)"
        )
    task = pts[idx]
    return ArmWorkspace(
        pts,
        q,
        front,
        reach,
        idx,
        np.median(task, axis=0),
        np.quantile(task, 0.2, axis=0),
        np.quantile(task, 0.8, axis=0),
    )
