"""The arm teacher's targets: an upright plate with a grid at several distances in front
of the arm, placed and sized to its reachable workspace, plus points at its side
(:func:`arm_target_layout`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.errors import RobotError
from gpdmp.teach.arm.config import NEAR_EDGE, NOT_REACHABLE, ArmTeachingConfig
from gpdmp.teach.arm.postures import preferred_postures, reach_with_margin, sample_workspace
from gpdmp.teach.hoap3 import (
    SIDE_LABEL,
    TargetLayout,
    TargetSelection,
)


@dataclass(frozen=True)
class PlateFrame:
    """Where the plate stands: its frame in the arm's base frame.

    Attributes
    ----------
    center_m
        (3,) centre of the grid on the nearest placement, metres.
    normal
        (3,) horizontal unit vector from the arm towards the plate (the plate
        faces the arm; placements step along it).
    lateral
        (3,) horizontal unit vector along the plate's rows (``up x normal``:
        the arm's left).
    distances_m
        Distance along ``normal`` of each placement from the base axis, metres.
    score
        Fraction of the plate grid reachable with margin at this placement.
    """

    center_m: np.ndarray
    normal: np.ndarray
    lateral: np.ndarray
    distances_m: tuple[float, ...]
    score: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "center_m": [float(c) for c in self.center_m],
            "normal": [float(c) for c in self.normal],
            "lateral": [float(c) for c in self.lateral],
            "distances_m": list(self.distances_m),
            "reachable_fraction": self.score,
        }


def _front(arm: Any) -> np.ndarray:
    hand = np.asarray(arm.forward_kinematics(np.asarray(arm.initial_posture_rad, float)), float)
    f = np.array([hand[0], hand[1], 0.0])
    norm = np.linalg.norm(f)
    return f / norm if norm > 1e-6 else np.array([1.0, 0.0, 0.0])


def _plate_points(
    center_h: float, height: float, front: np.ndarray, config: ArmTeachingConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Grid points (P, 3) of every placement and their plate index (P,)."""
    lateral = np.cross([0.0, 0.0, 1.0], front)
    s = config.grid_spacing_m
    rows = (np.arange(config.plate_rows) - (config.plate_rows - 1) / 2.0) * s
    cols = (np.arange(config.plate_columns) - (config.plate_columns - 1) / 2.0) * s
    pts, idx = [], []
    for k in range(config.n_plates):
        dist = center_h + k * config.plate_step_m
        zz, yy = np.meshgrid(rows, cols[::-1], indexing="ij")  # rows bottom-up, right to left
        p = (
            dist * front
            + yy.ravel()[:, None] * lateral
            + (height + zz.ravel())[:, None] * np.array([0.0, 0.0, 1.0])
        )
        pts.append(p)
        idx += [k] * len(p)
    return np.concatenate(pts), np.array(idx)


def arm_target_layout(
    arm: Any, config: ArmTeachingConfig | None = None
) -> tuple[TargetSelection, PlateFrame]:
    """The targets for ``arm``: plate grids at four distances plus side points, and which to keep.

    Placement rule: hand positions of ``config.workspace_samples`` random
    postures within the limits sample the reachable workspace. The plate faces
    the arm along its *front* (the horizontal direction of the hand in the
    initial posture). Among ``placement_candidates x placement_candidates``
    candidates -- nearest-plate distances between the 15th and 60th percentile
    of the front sector's horizontal reach, heights between the 25th and 75th
    percentile of its heights -- the one whose grid (all placements) has the
    most points reachable with margin (:func:`reach_with_margin`, tested on
    every other row and column) wins; ties go to the candidate nearest the
    initial hand position. At the winner every grid point and the side points
    are tested; those not reachable (``"not reachable"``) or not with margin
    (``"near the edge of the reach"``) are dropped.

    Returns
    -------
    (TargetSelection, PlateFrame)
        The selection's ``layout`` has labels ``"plate 1"`` (nearest) ...
        ``"plate N"`` and ``"side"``, ``plate_distance_m`` the placement's
        distance along the front (NaN for side points); ``posture_rad`` the
        law posture of each kept target; ``head_rad`` is (N, 0) (no head).
    """
    config = config or ArmTeachingConfig()
    front = _front(arm)
    lateral = np.cross([0.0, 0.0, 1.0], front)
    cloud = sample_workspace(arm, config.workspace_samples, config.workspace_seed)
    d_best, h_best, score = _best_placement(arm, front, lateral, cloud, config)
    plate, plate_idx = _plate_points(d_best, h_best, front, config)
    side_arr = _side_points(d_best, h_best, front, lateral, config)
    positions = np.concatenate([plate, side_arr])
    labels = tuple(f"plate {k + 1}" for k in plate_idx) + (SIDE_LABEL,) * len(side_arr)
    pdist = np.concatenate(
        [d_best + plate_idx * config.plate_step_m, np.full(len(side_arr), np.nan)]
    )
    reach, margin = reach_with_margin(arm, positions, config, cloud=cloud)
    law, miss = preferred_postures(arm, positions, config)
    law_ok = miss < config.reach_tolerance_m
    kept = reach & margin & law_ok
    reasons = tuple(
        None if k else (NOT_REACHABLE if not r else NEAR_EDGE)
        for k, r in zip(kept, reach, strict=True)
    )
    positions.setflags(write=False)
    pdist.setflags(write=False)
    layout = TargetLayout(positions, labels, pdist)
    posture = np.where(kept[:, None], law, np.nan)
    frame = PlateFrame(
        d_best * front + np.array([0.0, 0.0, h_best]),
        front,
        lateral,
        tuple(float(d_best + k * config.plate_step_m) for k in range(config.n_plates)),
        score,
    )
    selection = TargetSelection(layout, kept, reasons, np.zeros((len(positions), 0)), posture)
    return selection, frame


def _best_placement(
    arm: Any,
    front: np.ndarray,
    lateral: np.ndarray,
    cloud: Any,
    config: ArmTeachingConfig,
) -> tuple[float, float, float]:
    """The plate placement whose grid has the most points reachable with margin: its
    nearest distance along the front (m), its height (m) and that fraction."""
    cp = cloud[1]
    horiz = cp[:, 0] * front[0] + cp[:, 1] * front[1]
    side = cp[:, 0] * lateral[0] + cp[:, 1] * lateral[1]
    angle = np.abs(np.arctan2(side, horiz))
    sector = (angle <= config.front_sector_rad) & (horiz > 0)
    if np.sum(sector) < 20:
        raise RobotError(
            f"arm {getattr(arm, 'name', '?')!r}: too few sampled hand positions in front of "
            "the arm to place the plate"
        )
    n_c = config.placement_candidates
    dists = (
        np.quantile(horiz[sector], np.linspace(0.15, 0.6, n_c))
        if n_c > 1
        else [float(np.median(horiz[sector]))]
    )
    heights = (
        np.quantile(cp[sector, 2], np.linspace(0.25, 0.75, n_c))
        if n_c > 1
        else [float(np.median(cp[sector, 2]))]
    )
    hand0 = np.asarray(arm.forward_kinematics(np.asarray(arm.initial_posture_rad, float)), float)
    sub = np.zeros((config.plate_rows, config.plate_columns), bool)
    sub[::2, ::2] = True
    sub_mask = np.tile(sub.ravel(), config.n_plates)
    cands, probes = [], []
    for d in dists:
        for h in heights:
            pts, _ = _plate_points(float(d), float(h), front, config)
            cands.append((float(d), float(h)))
            probes.append(pts[sub_mask])
    _, margin_ok = reach_with_margin(arm, np.concatenate(probes), config, cloud=cloud)
    scores = margin_ok.reshape(len(cands), -1).mean(axis=1)
    centre_pts = np.array([d * front + np.array([0, 0, h]) for d, h in cands])
    tie = np.linalg.norm(centre_pts - hand0, axis=1)
    best = int(np.lexsort((tie, -np.round(scores, 6)))[0])
    return cands[best][0], cands[best][1], float(scores[best])


def _side_points(
    d_best: float, h_best: float, front: np.ndarray, lateral: np.ndarray, config: ArmTeachingConfig
) -> np.ndarray:
    """The side points (S, 3) m: beside the plate on the arm's right, at the nearest
    placements' depths."""
    half_w = 0.5 * (config.plate_columns - 1) * config.grid_spacing_m
    s = config.grid_spacing_m
    side_pts = []
    for kd in range(config.side_depths):
        for kc in range(config.side_columns):
            for kr in range(config.side_rows):
                dist = d_best - (kd + 1) * config.plate_step_m
                lat = -(half_w + config.side_gap_m + kc * s)
                z = h_best + (kr - (config.side_rows - 1) / 2.0) * s
                side_pts.append(dist * front + lat * lateral + np.array([0.0, 0.0, z]))
    return np.array(side_pts).reshape(-1, 3)
