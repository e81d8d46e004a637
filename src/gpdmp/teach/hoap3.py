"""The paper's demonstration set, produced as kinesthetic guiding records it.

Section IV of the paper: the teacher held the HOAP-3's right arm near the elbow
and guided it from a common initial posture to points 5 cm apart on a plate in
front of the robot, at four distances, plus some points at the robot's side
(148 movements); 8 endpoints the cameras could not see were dropped, 140 kept.
The four arm joints were recorded at 120 Hz and each endpoint was computed from
the recorded final joint angles with the robot's kinematics.

This module rebuilds that set on the kinematic :class:`~gpdmp.robot.hoap3.HOAP3`:

* :func:`target_layout` -- the 148 intended targets (a vertical plate with a
  5 cm grid at four distances, plus side points), with labels;
* :func:`select_targets` -- which targets the cameras can see (some head
  posture within the pan/tilt range puts the ball inside both images) and the
  arm can reach within its joint ranges, and why the others are dropped;
* :func:`demonstrate` / :func:`demonstrate_many` -- one guided movement each:
  a minimum-jerk hand path with a via point (a plate target is approached
  from the robot's side, through a point in front of its mark, so the hand
  never passes behind the plate's face: :func:`plate_via_points`,
  :func:`minimum_jerk_via`), Fitts-like duration,
  per-demonstration variability (path, timing, elbow swivel), a placement error
  at the end, then encoder noise and quantization of the recorded joints;
* :func:`teach_paper_set` -- all of it, seeded.

Every parameter is a field of the frozen :class:`TeachingConfig`; units are SI
(metres, radians, seconds).
"""

from __future__ import annotations

import itertools
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.core.dmp import minimum_jerk  # defined in the engine layer; re-exported here
from gpdmp.errors import RobotError
from gpdmp.learning.database import Demonstration
from gpdmp.robot.hoap3 import HOAP3, CameraSpec

__all__ = [
    "DroppedTarget",
    "TargetLayout",
    "TargetSelection",
    "TeachingConfig",
    "TeachingResult",
    "demonstrate",
    "demonstrate_many",
    "hand_path",
    "minimum_jerk",
    "minimum_jerk_via",
    "movement_duration",
    "placement_drift",
    "plate_via_points",
    "preferred_swivel",
    "reach_postures",
    "select_targets",
    "swivel_angle",
    "swivel_postures",
    "target_layout",
    "teach_paper_set",
    "via_times",
    "visible_head_posture",
]

_DEG = np.pi / 180.0
SIDE_LABEL = "side"
_MAX_SHORTFALL_M = 0.01  # a target the hand misses by more than this is an error
_MAX_VIA_REACH_M = 0.25  # a path's clearance via point stays this near the shoulder


@dataclass(frozen=True)
class TeachingConfig:
    """Every parameter of the target layout and of the simulated teacher.

    The defaults are a realistic teacher: a person whose elbow swivel varies by
    several degrees from one guided movement to the next and drifts per plate
    placement, with durations varying by about +-15 % (an assumption: the paper
    gives no numbers; see ``swivel_jitter_rad``). :meth:`careful` is the earlier,
    careful teacher (3 degrees, no drift). Files: :meth:`to_json` /
    :meth:`from_json`.

    Layout (paper Sec. IV, Fig. 2; the numbers the paper does not give are ours)
    -----------------------------------------------------------------------------
    grid_spacing_m : float
        Distance between neighbouring points on the plate (paper: 5 cm).
    plate_distances_m : tuple of float
        The four placements of the plate: x of its targets in the base frame
        (the plate stands upright, facing the robot, its face one ball radius
        behind the targets, and is moved away step by step, 3 cm each).
        Default 0.10, 0.13, 0.16, 0.19 m: the paper gives only the rough
        placement; we put the nearest plate just in front of the hand of the
        initial posture (x = 0.113 m, face at 0.1175 m), as a teacher standing
        in front of the robot would, so that every movement starts on the
        robot's side of the plate and no mark is so near the shoulder that the
        elbow cannot fold to it (at 0.09 m three plate-1 marks were out of
        reach or out of sight and the start hand was under the plate).
    plate_center_yz_m : (float, float)
        Centre of the plate's grid (y, z) in the base frame: 8.5 cm right of
        the right shoulder (y = -0.111 m; the arm cannot reach across the
        body: shoulder roll <= 1 deg) and 2.5 cm below it.
    plate_rows, plate_columns : int
        The plate carries a grid of this many rows (heights) and columns
        (sideways positions): 7 x 7 points, 30 x 30 cm.
    reach_band_m : (float, float)
        The teacher demonstrates the plate points whose distance from the right
        shoulder lies in this band (the arm spans 0.16-0.28 m; points at the
        very edge of the reach are not comfortable to guide to).
    side_x_m, side_y_m, side_z_m : tuple of float
        The points "at the side of the robot without the platform": the full
        grid of these coordinates (2 x 2 x 4 = 16 points, 5 cm apart in
        height). Default heights -0.025 to 0.125 m: 21.5 cm out to the side
        (y = -0.33 m) the stretched arm reaches down only to about z = -0.04 m,
        so the teacher holds the lowest side points 2.5 cm higher than a grid
        starting at -0.05 m would (two of those were out of reach).

    Visibility and reach (why targets are dropped)
    ----------------------------------------------
    ball_margin_px : float
        The ball's image must stay this far inside both images (about its radius).
    min_depth_m : float
        Points nearer than this to a camera along its optical axis are unseen.
    head_search_step_rad : float
        Resolution of the search over head pan/tilt postures.
    reach_tolerance_m : float
        A target is reachable if inverse kinematics within the joint ranges
        gets the hand this close.

    Movement (the demonstration model)
    ----------------------------------
    rate_hz : float
        Recording rate (paper: 120 Hz).
    duration_intercept_s, duration_slope_s, fitts_width_m : float
        Fitts-like duration ``T = a + b log2(1 + D / W)`` for a hand travel D;
        guided movements are slow: about 1.2-1.6 s here.
    duration_jitter : float
        Relative (log-normal) standard deviation of the duration. Default 0.15:
        a person repeating a guided reach varies its duration by about +-15 %
        (one standard deviation; the careful teacher: 6 %).
    timing_warp_std : float
        Standard deviation of the exponent ``e`` of the time warp ``u**e``
        (around 1) that moves the speed peak a little off the middle
        (default 0.08; the careful teacher: 0.05).
    curvature : float
        Mean via-point bulge of the hand path as a fraction of the travel,
        directed upwards-perpendicular to the straight line (hands arc over).
        For a plate target: how far above the mark its approach point lies
        (the hand arcs over and comes down onto the mark, never forwards
        through the plate).
    curvature_jitter : float
        Standard deviation of the bulge (fraction of the travel) in a random
        direction perpendicular to the straight line. Default 0.06: the path's
        curvature varies from one movement to the next by most of its mean
        (the careful teacher: 0.04).
    path_clearance_m : float
        A hand path whose mid-point would pass nearer than this to the
        shoulder arcs outwards (the elbow cannot fold beyond 115 degrees; a
        teacher swings the hand around, not through, the shoulder).
    approach_m : float
        A plate target is approached from the robot's side: the hand passes
        through a via point this far in front of the target's plane (towards
        the robot) and pushes the last bit onto the mark, so it never passes
        behind the plate's face (see :func:`plate_via_points`). Default 3 cm
        (shortened where that point would lie nearer than ``path_clearance_m``
        to the shoulder).
    plate_margin_m : float
        The plate's border around its grid of targets (the scene's plate is its
        grid plus this margin on every side): the hand must go around the plate
        within it, e.g. past its lower edge from the start posture.
    plate_standoff_m : float
        The plate's face lies this far behind its targets (the scene's: one
        ball radius, 17.5 mm, so a ball on a target rests on its mark). A start
        behind the face (under the plate) is first drawn back towards the robot.
    smoothing_s : float
        Standard deviation (seconds) of the Gaussian smoothing of the
        inverse-kinematics correction of the joint path (a human-guided arm
        never jerks where the path grazes a joint stop); 0 disables it.
    swivel_rad : float
        The teacher's elbow swivel at the reference point ``swivel_reference_m``:
        the angle of the elbow about the shoulder-hand axis, 0 with the elbow
        straight below that axis, positive turning it about the axis
        counter-clockwise (for a hand straight ahead: the elbow inwards, towards
        the body; see :func:`swivel_angle`). A person guiding the arm by the elbow keeps it in
        a steady, comfortable place, so the swivel -- the arm's one redundant
        degree of freedom -- varies smoothly with the target:
        ``phi(p) = swivel_rad + swivel_gradient_rad_per_m . (p - swivel_reference_m)``.
        The defaults are the least-squares plane through the swivels of the
        posture-optimal solutions (nearest the natural posture) over the 148
        targets: the same average postures, without their jumps.
    swivel_gradient_rad_per_m : (float, float, float)
        How the swivel changes with the target (x, y, z), rad per metre.
    swivel_reference_m : (float, float, float)
        Where ``swivel_rad`` applies: the centre of the plate placements.
    swivel_jitter_rad : float
        Standard deviation of the swivel of each demonstration around that law:
        how the teacher holds the elbow varies from one movement to the next.
        Default 0.12 rad (7 degrees; the elbow about 13 mm off its usual place
        on the 11 cm upper arm). This is an assumption: the paper gives no
        number. Our reasons: people reaching freely to the same point repeat
        their elbow swivel only to within several degrees (studies of the
        swivel angle of the human arm predict it from the hand's position to
        about 5-10 degrees at best), and in kinesthetic teaching the teacher
        does not even hold their own arm but a robot's, by its elbow, with no
        feedback on that redundant joint. :meth:`careful` keeps the earlier
        0.05 rad (3 degrees) of a careful teacher.
    swivel_placement_drift_rad : float
        Standard deviation of a swivel offset drawn once per plate placement
        (and once for the side points) and shared by every demonstration on it:
        the teacher's habit drifts during a session (after moving the plate,
        they hold the arm a little differently). Default 0.05 rad (3 degrees);
        the careful teacher: 0. An assumption, like the jitter.
    placement_error_m : float
        Standard deviation, per axis, of where the hand ends relative to the
        intended target (the teacher's placement error).
    encoder_noise_rad : float
        Standard deviation of the noise on each recorded joint angle (the arm
        shakes a little in the teacher's hand; electrical noise).
    encoder_resolution_rad : float
        Quantization step of the recorded joint angles. The HOAP-3 manual does
        not give it; 1 mrad is our choice (0.28 mm at the hand).
    ik_iterations : int
        Damped-least-squares iterations per sample when mapping the hand path
        to joint angles (differential inverse kinematics).
    ik_damping : float
        Damping of those steps (metres).
    """

    # layout
    grid_spacing_m: float = 0.05
    plate_distances_m: tuple[float, ...] = (0.10, 0.13, 0.16, 0.19)
    plate_center_yz_m: tuple[float, float] = (-0.196, 0.10)
    plate_rows: int = 7
    plate_columns: int = 7
    reach_band_m: tuple[float, float] = (0.165, 0.275)
    side_x_m: tuple[float, ...] = (0.03, 0.06)
    side_y_m: tuple[float, ...] = (-0.28, -0.33)
    side_z_m: tuple[float, ...] = (-0.025, 0.025, 0.075, 0.125)
    # visibility and reach
    ball_margin_px: float = 10.0
    min_depth_m: float = 0.05
    head_search_step_rad: float = 1.0 * _DEG
    reach_tolerance_m: float = 5e-4
    # movement
    rate_hz: float = 120.0
    duration_intercept_s: float = 0.45
    duration_slope_s: float = 0.28
    fitts_width_m: float = 0.02
    duration_jitter: float = 0.15
    timing_warp_std: float = 0.08
    curvature: float = 0.08
    curvature_jitter: float = 0.06
    path_clearance_m: float = 0.19
    approach_m: float = 0.03
    plate_margin_m: float = 0.04
    plate_standoff_m: float = 0.0175
    smoothing_s: float = 0.03
    swivel_rad: float = -0.19
    swivel_gradient_rad_per_m: tuple[float, float, float] = (-0.94, -2.18, 1.54)
    swivel_reference_m: tuple[float, float, float] = (0.135, -0.196, 0.10)
    swivel_jitter_rad: float = 0.12
    swivel_placement_drift_rad: float = 0.05
    placement_error_m: float = 0.0015
    encoder_noise_rad: float = 0.0005
    encoder_resolution_rad: float = 0.001
    ik_iterations: int = 3
    ik_damping: float = 1e-3

    def __post_init__(self) -> None:
        positive = {
            "grid_spacing_m": self.grid_spacing_m,
            "rate_hz": self.rate_hz,
            "duration_slope_s": self.duration_slope_s,
            "fitts_width_m": self.fitts_width_m,
            "head_search_step_rad": self.head_search_step_rad,
            "reach_tolerance_m": self.reach_tolerance_m,
            "ik_damping": self.ik_damping,
        }
        for name, value in positive.items():
            if not (np.isfinite(value) and value > 0):
                raise RobotError(f"TeachingConfig.{name} must be positive, got {value}")
        non_negative = {
            "duration_intercept_s": self.duration_intercept_s,
            "duration_jitter": self.duration_jitter,
            "timing_warp_std": self.timing_warp_std,
            "curvature_jitter": self.curvature_jitter,
            "approach_m": self.approach_m,
            "plate_margin_m": self.plate_margin_m,
            "plate_standoff_m": self.plate_standoff_m,
            "swivel_jitter_rad": self.swivel_jitter_rad,
            "swivel_placement_drift_rad": self.swivel_placement_drift_rad,
            "placement_error_m": self.placement_error_m,
            "path_clearance_m": self.path_clearance_m,
            "smoothing_s": self.smoothing_s,
            "encoder_noise_rad": self.encoder_noise_rad,
            "encoder_resolution_rad": self.encoder_resolution_rad,
            "ball_margin_px": self.ball_margin_px,
            "min_depth_m": self.min_depth_m,
        }
        for name, value in non_negative.items():
            if not (np.isfinite(value) and value >= 0):
                raise RobotError(f"TeachingConfig.{name} must be >= 0, got {value}")
        if len(self.swivel_gradient_rad_per_m) != 3 or len(self.swivel_reference_m) != 3:
            raise RobotError(
                "TeachingConfig.swivel_gradient_rad_per_m and swivel_reference_m need 3 numbers"
            )
        if not np.isfinite(self.swivel_rad):
            raise RobotError(f"TeachingConfig.swivel_rad must be finite, got {self.swivel_rad}")
        if not np.isfinite(self.curvature):
            raise RobotError(f"TeachingConfig.curvature must be finite, got {self.curvature}")
        if self.plate_rows < 1 or self.plate_columns < 1:
            raise RobotError("TeachingConfig.plate_rows and plate_columns must be >= 1")
        if self.ik_iterations < 1:
            raise RobotError("TeachingConfig.ik_iterations must be >= 1")
        lo, hi = self.reach_band_m
        if not (0 <= lo < hi):
            raise RobotError(
                f"TeachingConfig.reach_band_m must be (lo, hi) with 0 <= lo < hi, got {self.reach_band_m}"
            )
        for name in (
            "plate_distances_m",
            "side_x_m",
            "side_y_m",
            "side_z_m",
            "plate_center_yz_m",
            "swivel_gradient_rad_per_m",
            "swivel_reference_m",
        ):
            values = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(values)):
                raise RobotError(f"TeachingConfig.{name} must be finite numbers")

    # ------------------------------------------------------------------ presets and files

    @classmethod
    def careful(cls, **changes: Any) -> TeachingConfig:
        """The earlier default teacher: a careful one (swivel within 3 degrees, no drift).

        Reproduces the numbers measured before the realistic default: swivel
        jitter 0.05 rad, no drift per plate placement, durations +-6 %, time
        warp 0.05, curvature jitter 0.04. ``changes`` override single fields.
        """
        base = {
            "swivel_jitter_rad": 0.05,
            "swivel_placement_drift_rad": 0.0,
            "duration_jitter": 0.06,
            "timing_warp_std": 0.05,
            "curvature_jitter": 0.04,
        }
        base.update(changes)
        return cls(**base)

    def to_dict(self) -> dict[str, Any]:
        """Every field, JSON-ready (tuples become lists)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = [float(x) for x in v] if isinstance(v, tuple) else v
        return out

    @classmethod
    def from_dict(cls, data: Any, *, what: str = "teacher settings") -> TeachingConfig:
        """A configuration from a mapping of field names to values (missing fields: defaults).

        Start from the careful preset with ``{"preset": "careful", ...}``.

        Raises
        ------
        RobotError
            Not a mapping, an unknown field, a value of the wrong type (a number
            where a list is expected, a string, a boolean, a float for an
            integer field), or a value the configuration refuses.
        """
        if not isinstance(data, dict):
            raise RobotError(f"{what}: expected a JSON object of TeachingConfig fields")
        data = dict(data)
        preset = data.pop("preset", "default")
        if preset not in ("default", "careful"):
            raise RobotError(f"{what}: preset must be 'default' or 'careful', got {preset!r}")
        kinds = {f.name: f.type for f in fields(cls)}
        unknown = sorted(set(data) - set(kinds))
        if unknown:
            raise RobotError(
                f"{what}: unknown field(s) {', '.join(map(repr, unknown))}; "
                f"known: {', '.join(sorted(kinds))}"
            )
        values: dict[str, Any] = {}
        for name, raw in data.items():
            kind = str(kinds[name])
            if kind == "int":
                if isinstance(raw, bool) or not isinstance(raw, int):
                    raise RobotError(f"{what}: {name} must be an integer, got {raw!r}")
                values[name] = int(raw)
            elif kind == "float":
                if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                    raise RobotError(f"{what}: {name} must be a number, got {raw!r}")
                values[name] = float(raw)
            else:  # a tuple of floats, of a fixed length or any length
                if not isinstance(raw, list) or any(
                    isinstance(x, bool) or not isinstance(x, (int, float)) for x in raw
                ):
                    raise RobotError(f"{what}: {name} must be a list of numbers, got {raw!r}")
                default = getattr(cls(), name)
                if "..." not in kind and len(raw) != len(default):
                    raise RobotError(
                        f"{what}: {name} must have {len(default)} numbers, got {len(raw)}"
                    )
                values[name] = tuple(float(x) for x in raw)
        try:
            return cls.careful(**values) if preset == "careful" else cls(**values)
        except RobotError as exc:
            raise RobotError(f"{what}: {exc}") from None

    def to_json(self, path: str | os.PathLike[str] | None = None) -> str:
        """The configuration as JSON text (every field); written atomically to ``path`` if given."""
        text = json.dumps(self.to_dict(), indent=1) + "\n"
        if path is not None:
            from gpdmp._io import atomic_write_text

            atomic_write_text(Path(path), text)
        return text

    @classmethod
    def from_json(cls, path: str | os.PathLike[str]) -> TeachingConfig:
        """Read a configuration written by :meth:`to_json` (or a subset of its fields).

        The file is read with bounded size and depth (:func:`gpdmp._io.load_json`);
        NaN and infinity are refused.

        Raises
        ------
        RobotError
            Not JSON, not an object, an unknown field, a wrong type or a refused value.
        OSError
            The file cannot be read.
        """
        from gpdmp._io import load_json

        p = Path(path)
        data = load_json(p, error_cls=RobotError, what=f"teacher file {p}", max_bytes=1 << 20)
        return cls.from_dict(data, what=f"teacher file {p}")


# ---------------------------------------------------------------------- layout


@dataclass(frozen=True)
class TargetLayout:
    """The intended targets of the demonstrations.

    Attributes
    ----------
    positions_m : numpy.ndarray
        (N, 3) target positions in the base frame, metres.
    labels : tuple of str
        ``"plate 1"`` ... ``"plate 4"`` (nearest to farthest) or ``"side"``.
    plate_distance_m : numpy.ndarray
        (N,) x of the plate the target is on; NaN for side targets.
    """

    positions_m: np.ndarray
    labels: tuple[str, ...]
    plate_distance_m: np.ndarray

    def __len__(self) -> int:
        return int(self.positions_m.shape[0])

    @property
    def extent_m(self) -> np.ndarray:
        """Size of the targets' bounding box (x, y, z), metres."""
        return self.positions_m.max(axis=0) - self.positions_m.min(axis=0)


def _right_shoulder(robot: HOAP3) -> np.ndarray:
    """Position of the right shoulder (the pitch axis origin) in the base frame."""
    return robot.link_frames(np.zeros(4))[2, :3, 3]


def target_layout(config: TeachingConfig | None = None, robot: HOAP3 | None = None) -> TargetLayout:
    """The intended demonstration targets: plate points at four distances plus side points.

    The plate stands upright facing the robot (its face at ``x = d`` for each
    of ``config.plate_distances_m``) and carries an ``n x n`` grid of points
    ``config.grid_spacing_m`` apart centred on ``config.plate_center_yz_m``. At
    each distance the teacher demonstrates the grid points whose distance from
    the right shoulder lies in ``config.reach_band_m``. The side points are the
    grid of ``side_x_m x side_y_m x side_z_m``. With the defaults: 132 plate
    points (29, 37, 38, 28 from near to far) + 16 side points = 148, spanning
    15 x 30 x 30 cm (x, y, z): the plate is 30 x 30 cm and its four placements
    span 9 cm in depth (the paper's "about 30 x 30 x 10 cm").

    Returns
    -------
    TargetLayout
        Positions (N, 3) in metres, labels and plate distances, plate targets
        first (nearest plate first, rows bottom-up, columns right to left).
    """
    config = config or TeachingConfig()
    robot = robot or HOAP3()
    shoulder = _right_shoulder(robot)
    spacing = config.grid_spacing_m
    rows = (np.arange(config.plate_rows) - (config.plate_rows - 1) / 2.0) * spacing
    cols = (np.arange(config.plate_columns) - (config.plate_columns - 1) / 2.0) * spacing
    yc, zc = config.plate_center_yz_m
    lo, hi = config.reach_band_m
    points: list[np.ndarray] = []
    labels: list[str] = []
    dist: list[float] = []
    for k, x in enumerate(config.plate_distances_m):
        zz, yy = np.meshgrid(zc + rows, yc + cols, indexing="ij")
        grid = np.stack([np.full(zz.size, float(x)), yy.ravel(), zz.ravel()], axis=-1)
        r = np.linalg.norm(grid - shoulder, axis=-1)
        grid = grid[(r >= lo) & (r <= hi)]
        points.append(grid)
        labels += [f"plate {k + 1}"] * len(grid)
        dist += [float(x)] * len(grid)
    sx, sy, sz = np.meshgrid(config.side_x_m, config.side_y_m, config.side_z_m, indexing="ij")
    side = np.stack([sx.ravel(), sy.ravel(), sz.ravel()], axis=-1).astype(float)
    points.append(side)
    labels += [SIDE_LABEL] * len(side)
    dist += [float("nan")] * len(side)
    pos = np.concatenate(points, axis=0) if points else np.zeros((0, 3))
    pos.setflags(write=False)
    d = np.array(dist)
    d.setflags(write=False)
    return TargetLayout(pos, tuple(labels), d)


# ---------------------------------------------------------------------- visibility and reach


def head_postures(robot: HOAP3, step_rad: float) -> np.ndarray:
    """A grid of head postures (pan, tilt) over the head's range, (M, 2) radians."""
    lim = robot.head_limits
    pans = np.linspace(lim[0, 0], lim[0, 1], int(np.ceil((lim[0, 1] - lim[0, 0]) / step_rad)) + 1)
    tilts = np.linspace(lim[1, 0], lim[1, 1], int(np.ceil((lim[1, 1] - lim[1, 0]) / step_rad)) + 1)
    return np.stack(np.meshgrid(pans, tilts, indexing="ij"), axis=-1).reshape(-1, 2)


def _project(poses: np.ndarray, points: np.ndarray, camera: CameraSpec) -> tuple[np.ndarray, ...]:
    """Pixel coordinates (u, v) and depth of ``points`` (P, 3) in cameras ``poses`` (M, 4, 4): (M, P) each."""
    rot = poses[:, :3, :3]
    pc = np.einsum("mji,mpj->mpi", rot, points[None, :, :] - poses[:, None, :3, 3])
    uv, depth = camera.project(pc)
    return uv[..., 0], uv[..., 1], depth


def visible_head_posture(
    robot: HOAP3, points_m: np.ndarray, config: TeachingConfig | None = None
) -> np.ndarray:
    """For each point, a head posture that shows it in both cameras, or NaN.

    A point is seen if, for some (pan, tilt) within the head's range (searched
    on a ``config.head_search_step_rad`` grid), it projects (paper eq. 18, the
    true camera matrix) at least ``config.ball_margin_px`` inside both images
    and lies at least ``config.min_depth_m`` in front of both cameras. Of the
    postures that work, the one putting the point nearest the right image's
    centre is returned (what visual servoing, eqs. 12-13, converges to).

    Returns
    -------
    numpy.ndarray
        (P, 2) pan and tilt in radians; NaN rows for points no posture shows.
    """
    config = config or TeachingConfig()
    pts = np.atleast_2d(np.asarray(points_m, dtype=float))
    heads = head_postures(robot, config.head_search_step_rad)
    a = robot.camera.camera_matrix()
    w, h, m = robot.camera.width_px, robot.camera.height_px, config.ball_margin_px
    ok = np.ones((len(heads), len(pts)), dtype=bool)
    cost = None
    for pose in robot.camera_poses(heads):
        u, v, depth = _project(pose, pts, robot.camera)
        ok &= (depth >= max(config.min_depth_m, 1e-6)) & (u >= m) & (u <= w - 1 - m)
        ok &= (v >= m) & (v <= h - 1 - m)
        cost = (u - a[0, 2]) ** 2 + (v - a[1, 2]) ** 2  # the right camera comes last
    assert cost is not None
    cost = np.where(ok, cost, np.inf)
    best = np.argmin(cost, axis=0)
    out = heads[best].copy()
    out[~ok.any(axis=0)] = np.nan
    return out


_IK_STARTS = (
    (0.35, -0.35, 0.0, -1.2),
    (1.3, -0.15, 0.0, -0.5),
    (0.0, -0.5, 0.5, -1.0),
    (0.8, -1.0, 0.8, -0.8),
    (0.5, -0.2, -0.8, -1.5),
    (0.2, -0.8, -0.5, -1.8),
    (-0.5, -0.3, 0.0, -1.5),
    (1.0, -1.4, 0.0, -0.6),
    (1.2, -0.6, -1.0, -1.0),
    (-0.2, -0.1, -1.2, -1.9),
    (0.6, -0.05, 1.2, -1.6),
    (1.5, -0.9, 1.0, -0.3),
)


def reach_postures(
    robot: HOAP3,
    points_m: np.ndarray,
    posture_rad: np.ndarray | None = None,
    tol_m: float = 5e-4,
    *,
    best_effort: bool = False,
) -> np.ndarray:
    """Joint angles within the ranges that put the hand at each point.

    Damped least squares (:meth:`HOAP3.inverse_kinematics`) from the preferred
    posture and from 12 fixed starting postures at once (batched), the
    redundancy pulled towards ``posture_rad`` (default the robot's natural
    posture). Of the starts that reach a point within ``tol_m``, the solution
    nearest the preferred posture wins. Deterministic.

    Parameters
    ----------
    robot
        The kinematic model.
    points_m
        (P, 3) hand positions, metres.
    posture_rad
        (4,) or (P, 4) preferred postures, radians.
    tol_m
        Position tolerance, metres.
    best_effort
        For a point no start reaches, return the posture that gets the hand
        nearest to it (what a teacher pushing the arm against its joint stops
        gets) instead of NaN.

    Returns
    -------
    numpy.ndarray
        (P, 4) joint angles in radians; NaN rows for unreachable points
        (unless ``best_effort``).
    """
    pts = np.atleast_2d(np.asarray(points_m, dtype=float))
    n = len(pts)
    pref = np.broadcast_to(
        np.asarray(robot.natural_posture_rad if posture_rad is None else posture_rad, dtype=float),
        (n, 4),
    )
    starts = np.concatenate(
        [pref[None], np.broadcast_to(np.asarray(_IK_STARTS)[:, None, :], (len(_IK_STARTS), n, 4))]
    )
    s = len(starts)
    q = robot.inverse_kinematics(
        np.broadcast_to(pts, (s, n, 3)),
        q_start=starts,
        posture_rad=np.broadcast_to(pref, (s, n, 4)),
        strict=False,
        max_iterations=120,
    )
    miss = np.linalg.norm(robot.forward_kinematics(q) - pts, axis=-1)  # (S, P)
    cost = np.where(miss < tol_m, np.sum((q - pref) ** 2, axis=-1), np.inf)
    best = np.argmin(cost, axis=0)
    cols = np.arange(n)
    out = q[best, cols].copy()
    unreached = ~np.isfinite(cost[best, cols])
    if best_effort:
        nearest = np.argmin(miss, axis=0)
        out[unreached] = q[nearest, cols][unreached]
    else:
        out[unreached] = np.nan
    return out


def swivel_angle(robot: HOAP3, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The elbow swivel angle of postures ``q`` (..., 4) and their hand positions.

    The elbow lies on a circle about the shoulder-hand axis ``a``; the swivel is
    its angle on that circle, measured about ``a`` (right-handed) from the
    downward direction projected on the circle's plane: 0 with the elbow
    straight below the axis. Undefined (arbitrary) for a hand straight above or
    below the shoulder, which the layout never asks for.

    Returns
    -------
    (swivel (...,) radians in (-pi, pi], hand (..., 3) metres)
    """
    f = robot.link_frames(q)
    shoulder = f[..., 2, :3, 3]
    elbow = f[..., 5, :3, 3]
    hand = f[..., -1, :3, 3] + f[..., -1, :3, :3] @ robot.hand_offset_m
    a = hand - shoulder
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    e = elbow - shoulder
    e = e - np.sum(e * a, axis=-1, keepdims=True) * a
    down = np.array([0.0, 0.0, -1.0])
    ref = down - (a @ down)[..., None] * a
    phi = np.arctan2(np.sum(np.cross(ref, e) * a, axis=-1), np.sum(ref * e, axis=-1))
    return phi, hand


def preferred_swivel(points_m: np.ndarray, config: TeachingConfig | None = None) -> np.ndarray:
    """The teacher's elbow swivel for each target (P, 3): a smooth (affine) law, radians.

    ``phi(p) = config.swivel_rad + config.swivel_gradient_rad_per_m . (p - config.swivel_reference_m)``.
    """
    config = config or TeachingConfig()
    pts = np.asarray(points_m, dtype=float)
    grad = np.asarray(config.swivel_gradient_rad_per_m, dtype=float)
    return config.swivel_rad + (pts - np.asarray(config.swivel_reference_m, dtype=float)) @ grad


def swivel_postures(
    robot: HOAP3,
    points_m: np.ndarray,
    swivel_rad: np.ndarray,
    *,
    iterations: int = 20,
    tol_m: float = 5e-4,
) -> np.ndarray:
    """Joint angles putting the hand at each point with the elbow at the given swivel.

    Four equations (hand position, swivel angle :func:`swivel_angle`) in the
    four joints, solved by Gauss-Newton with steps limited to 0.3 rad and
    clipped into the ranges, from the natural posture (batched, deterministic).
    The solution is a smooth function of the point and the swivel. Where the
    ranges do not allow that swivel (the edge of the reach), the hand position
    wins: damped least squares from there, the posture pulled towards it
    (:meth:`HOAP3.inverse_kinematics`), as a teacher pushing the arm against its
    stops gets it.

    Parameters
    ----------
    robot
        The kinematic model.
    points_m
        (P, 3) hand positions, metres.
    swivel_rad
        (P,) or scalar elbow swivel angles, radians.
    iterations
        Gauss-Newton iterations (15 converge to 1e-9 on the layout).
    tol_m
        Position tolerance after which the fallback is used, metres.

    Returns
    -------
    numpy.ndarray
        (P, 4) joint angles in radians.
    """
    pts = np.atleast_2d(np.asarray(points_m, dtype=float))
    n = len(pts)
    phi = np.broadcast_to(np.asarray(swivel_rad, dtype=float), (n,))
    lim = robot.joint_limits
    q = np.broadcast_to(np.asarray(robot.natural_posture_rad, dtype=float), (n, 4)).copy()
    eye4 = np.eye(4)
    eps = 1e-6
    for _ in range(iterations):
        ph, hand = swivel_angle(robot, q)
        dphi = (phi - ph + np.pi) % (2.0 * np.pi) - np.pi
        res = np.concatenate([pts - hand, dphi[:, None]], axis=-1)
        jac = robot.jacobian(q)
        dsw = np.stack(
            [
                ((swivel_angle(robot, q + eps * eye4[k])[0] - ph + np.pi) % (2 * np.pi) - np.pi)
                / eps
                for k in range(4)
            ],
            axis=-1,
        )
        a = np.concatenate([jac, dsw[:, None, :]], axis=-2)
        at = np.swapaxes(a, -1, -2)
        step = np.linalg.solve(at @ a + 1e-8 * eye4, at @ res[..., None])[..., 0]
        size = np.linalg.norm(step, axis=-1, keepdims=True)
        step = step * np.minimum(1.0, 0.3 / np.maximum(size, 1e-12))
        q = np.clip(q + step, lim[:, 0], lim[:, 1])
    miss = np.linalg.norm(robot.forward_kinematics(q) - pts, axis=-1)
    bad = miss > tol_m
    if np.any(bad):
        q[bad] = robot.inverse_kinematics(
            pts[bad], q_start=q[bad], posture_rad=q[bad], strict=False, max_iterations=200
        )
    return q


@dataclass(frozen=True)
class DroppedTarget:
    """A layout target that was not demonstrated, and why."""

    index: int
    position_m: tuple[float, float, float]
    label: str
    reason: str  # "not visible" or "not reachable"


@dataclass(frozen=True)
class TargetSelection:
    """Which layout targets are kept for teaching.

    Attributes
    ----------
    layout
        The layout the selection was made on.
    kept
        (N,) bool: visible and reachable.
    reasons
        One entry per target: ``None`` if kept, else ``"not visible"`` or
        ``"not reachable"`` (a point both unseen and unreachable counts as not
        visible, as in the paper).
    head_rad
        (N, 2) a head posture (pan, tilt) that sees each target; NaN if none.
    posture_rad
        (N, 4) an arm posture reaching each target; NaN if none.
    """

    layout: TargetLayout
    kept: np.ndarray
    reasons: tuple[str | None, ...]
    head_rad: np.ndarray
    posture_rad: np.ndarray

    @property
    def kept_index(self) -> np.ndarray:
        """Indices (into the layout) of the kept targets."""
        return np.flatnonzero(self.kept)

    @property
    def dropped(self) -> tuple[DroppedTarget, ...]:
        """The targets not kept, with their reasons."""
        pos = self.layout.positions_m
        return tuple(
            DroppedTarget(int(i), tuple(float(c) for c in pos[i]), self.layout.labels[i], r)  # type: ignore[arg-type]
            for i, r in enumerate(self.reasons)
            if r is not None
        )

    def counts(self) -> dict[str, int]:
        """How many targets were dropped for each reason."""
        out: dict[str, int] = {}
        for r in self.reasons:
            if r is not None:
                out[r] = out.get(r, 0) + 1
        return out


def select_targets(
    layout: TargetLayout, robot: HOAP3 | None = None, config: TeachingConfig | None = None
) -> TargetSelection:
    """Keep the targets the cameras can see and the arm can reach (paper: 140 of 148).

    See :func:`visible_head_posture` for the camera test and
    :func:`reach_postures` for the reach test.
    """
    robot = robot or HOAP3()
    config = config or TeachingConfig()
    pts = layout.positions_m
    head = visible_head_posture(robot, pts, config) if len(pts) else np.zeros((0, 2))
    posture = (
        reach_postures(robot, pts, tol_m=config.reach_tolerance_m) if len(pts) else np.zeros((0, 4))
    )
    seen = np.all(np.isfinite(head), axis=-1)
    reach = np.all(np.isfinite(posture), axis=-1)
    reasons = tuple(
        None if (s and r) else ("not visible" if not s else "not reachable")
        for s, r in zip(seen, reach, strict=True)
    )
    return TargetSelection(layout, seen & reach, reasons, head, posture)


# ---------------------------------------------------------------------- movement model


def movement_duration(distance_m: object, config: TeachingConfig | None = None) -> np.ndarray:
    """Fitts-like duration of a guided movement, seconds: ``a + b log2(1 + D / W)``.

    ``a = config.duration_intercept_s``, ``b = config.duration_slope_s``,
    ``W = config.fitts_width_m``, ``D`` the hand travel in metres (before jitter).
    """
    config = config or TeachingConfig()
    d = np.asarray(distance_m, dtype=float)
    return config.duration_intercept_s + config.duration_slope_s * np.log2(
        1.0 + d / config.fitts_width_m
    )


def hand_path(
    start_m: np.ndarray,
    end_m: np.ndarray,
    bulge_m: np.ndarray,
    u: np.ndarray,
    warp: np.ndarray | float = 1.0,
) -> np.ndarray:
    """Human-like hand path: minimum-jerk along the line plus a via-point bulge.

    ``p(u) = start + (end - start) s + 64 s^3 (1 - s)^3 bulge``, with
    ``s = minimum_jerk(u^warp)``: zero velocity and acceleration at both ends,
    a bell-shaped speed profile, and the path passing ``bulge`` off the
    straight line at mid-movement.

    Parameters
    ----------
    start_m, end_m, bulge_m
        (..., 3) metres.
    u
        (..., T) normalized time in [0, 1].
    warp
        (...) time-warp exponent (1: speed peak at mid-time).

    Returns
    -------
    numpy.ndarray
        (..., T, 3) hand positions, metres.
    """
    start_m, end_m, bulge_m = (np.asarray(v, dtype=float) for v in (start_m, end_m, bulge_m))
    warp = np.asarray(warp, dtype=float)[..., None]
    s = minimum_jerk(np.clip(u, 0.0, 1.0) ** warp)[..., None]
    b = 64.0 * s**3 * (1.0 - s) ** 3
    return start_m[..., None, :] + (end_m - start_m)[..., None, :] * s + bulge_m[..., None, :] * b


def _power_rows(t: np.ndarray, times: tuple[float, ...], d: int) -> np.ndarray:
    """Rows of the d-th derivative of ``[1, t, ..., t^5, (t - t_j)^5_+ ...]`` at ``t`` (...)."""
    t = np.asarray(t, dtype=float)
    out = np.zeros((*t.shape, 6 + len(times)))
    for k in range(d, 6):
        out[..., k] = math.perm(k, d) * t ** (k - d)
    for j, tj in enumerate(times):
        out[..., 6 + j] = math.perm(5, d) * np.clip(t - tj, 0.0, None) ** (5 - d)
    return out


@lru_cache(maxsize=1024)
def _via_coefficients(times: tuple[float, ...]) -> np.ndarray:
    """(6 + m, m + 2): the polynomial coefficients of the minimum-jerk path through ``m`` via points.

    The path ``x(t) = sum_k a_k t^k + sum_j c_j (t - t_j)^5_+`` (a quintic spline,
    continuous up to the fourth derivative at the via times: Flash and Hogan
    1985) starts and ends at rest (zero velocity and acceleration) and passes
    the via points at ``times``; its coefficients are this matrix times the
    points ``[start, via_1, ..., via_m, end]``.
    """
    m = len(times)
    rows = [_power_rows(np.array(0.0), times, d) for d in range(3)]
    rows += [_power_rows(np.array(1.0), times, d) for d in range(3)]
    rows += [_power_rows(np.array(tj), times, 0) for tj in times]
    rhs = np.zeros((6 + m, m + 2))
    rhs[0, 0] = rhs[3, -1] = 1.0
    for j in range(m):
        rhs[6 + j, 1 + j] = 1.0
    return np.linalg.solve(np.array(rows), rhs)


@lru_cache(maxsize=1024)
def _jerk_gram(times: tuple[float, ...]) -> np.ndarray:
    """(m + 2, m + 2): the integrated squared jerk of the via-point path as a quadratic form."""
    t = (np.arange(400) + 0.5) / 400
    jerk = _power_rows(t, times, 3) @ _via_coefficients(times)
    return jerk.T @ jerk / len(t)


_VIA_GRID = np.round(np.arange(0.1, 0.901, 0.05), 2)


def via_times(points_m: np.ndarray) -> tuple[float, ...]:
    """When a minimum-jerk path passes its via points: the times of least jerk.

    ``points_m`` is (m + 2, 3): start, the via points, end. The via times (in
    normalized time, 0.05 apart, at least 0.1 from each other and from the
    ends) minimize the integrated squared jerk, as Flash and Hogan's model of
    a person's via-point movement does.
    """
    pts = np.asarray(points_m, dtype=float)
    m = len(pts) - 2
    if m < 1:
        return ()
    best, best_cost = (), np.inf
    for combo in itertools.combinations(_VIA_GRID, m):
        times = tuple(float(c) for c in combo)
        if np.any(np.diff((0.0, *times, 1.0)) < 0.1 - 1e-9):
            continue
        cost = float(np.einsum("ia,ij,ja->", pts, _jerk_gram(times), pts))
        if cost < best_cost:
            best, best_cost = times, cost
    return best


def minimum_jerk_via(points_m: np.ndarray, times: tuple[float, ...], tau: np.ndarray) -> np.ndarray:
    """The minimum-jerk path from rest to rest through via points (Flash and Hogan 1985).

    Parameters
    ----------
    points_m
        (m + 2, 3) start, via points, end; metres.
    times
        The ``m`` via times in (0, 1), increasing (e.g. :func:`via_times`).
    tau
        (T,) normalized time, clipped to [0, 1].

    Returns
    -------
    numpy.ndarray
        (T, 3) positions: a quintic spline with zero velocity and acceleration
        at both ends, passing each via point at its time.
    """
    pts = np.asarray(points_m, dtype=float)
    times = tuple(float(t) for t in times)
    if len(times) != len(pts) - 2:
        raise RobotError(f"need one time per via point: {len(times)} for {len(pts) - 2}")
    if len(times) == 0:
        s = minimum_jerk(tau)[..., None]
        return pts[0] + (pts[-1] - pts[0]) * s
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return _power_rows(tau, times, 0) @ _via_coefficients(times) @ pts


def plate_via_points(
    start_m: np.ndarray,
    end_m: np.ndarray,
    plate_x_m: float,
    config: TeachingConfig,
    shoulder_m: np.ndarray,
    jitter: np.ndarray | None = None,
) -> np.ndarray:
    """The via points of a guided movement to a target on the upright plate, (m, 3) metres.

    How a person guides the hand onto a mark on a plate facing the robot: from
    the robot's side, never through the plate.

    * The **approach point**: ``config.approach_m`` in front of the target's
      plane ``x = plate_x_m`` (towards the robot), above the target by
      ``config.curvature`` of the travel (the hand arcs over, it does not
      bulge forwards), shifted by ``jitter`` (2,) times the travel (up,
      sideways: the path's curvature varies). The hand then pushes the last
      bit forwards onto the mark. Nearer to the shoulder than
      ``config.path_clearance_m`` (where the elbow cannot fold enough) the
      approach is shortened, down to nothing.
    * If the start lies behind the plate's face (``config.plate_standoff_m``
      behind the target's plane: the hand starts under the plate), the hand
      is first drawn back towards the robot to the approach plane, at the
      start's height, below the plate's lower edge: it goes around the plate,
      not through it. (With the default placements the start hand is in
      front of every plate.)
    """
    start, end = np.asarray(start_m, dtype=float), np.asarray(end_m, dtype=float)
    travel = float(np.linalg.norm(end - start))
    j = np.zeros(2) if jitter is None else np.asarray(jitter, dtype=float)
    approach = config.approach_m
    lift = travel * np.array([0.0, j[1], config.curvature + j[0]])
    clearance = min(config.path_clearance_m, float(np.linalg.norm(end - shoulder_m)))
    for a in np.linspace(approach, 0.0, 13):
        via = np.array([plate_x_m - a, end[1], end[2]]) + lift
        if np.linalg.norm(via - shoulder_m) >= clearance or a == 0.0:
            break
    approach_x = plate_x_m - float(a)
    vias = [np.array([approach_x, end[1], end[2]]) + lift]
    if start[0] > plate_x_m + config.plate_standoff_m:
        vias.insert(0, np.array([min(approach_x, start[0]), start[1], start[2]]))
    # around the shoulder, not through it: where the path would pass nearer than
    # the clearance (the elbow cannot fold enough), a via point there is pushed
    # away from the shoulder outwards / up or down (never forwards: the plate;
    # never inwards: the right arm cannot cross the body)
    clear = min(
        config.path_clearance_m,
        float(np.linalg.norm(vias[-1] - shoulder_m)),
        float(np.linalg.norm(start - shoulder_m)),
    )
    tau = np.linspace(0.0, 1.0, 101)
    extra: int | None = None
    best, best_dist = list(vias), -np.inf
    for _ in range(6):
        pts = np.array([start, *vias, end])
        times = via_times(pts)
        path = minimum_jerk_via(pts, times, tau)
        dist = np.linalg.norm(path - shoulder_m, axis=-1)
        dist[tau > times[-1]] = np.inf  # past the approach point: the push onto the mark
        k = int(np.argmin(dist))
        if dist[k] > best_dist:  # the via points that keep the path clearest so far
            best, best_dist = list(vias), float(dist[k])
        if dist[k] >= clear - 1e-3:
            break
        rel = path[k] - shoulder_m
        # the right arm cannot swing across the body: never inwards of the shoulder
        side = np.array([0.0, min(rel[1], 0.0), rel[2]])
        norm = float(np.linalg.norm(side))
        if norm < 0.02:
            side, norm = np.array([0.0, -1.0, 0.0]), 1.0
        need = np.sqrt(max(clear**2 - rel[0] ** 2, 0.0)) + 0.005
        point = shoulder_m + np.array([rel[0], 0.0, 0.0]) + side / norm * need
        if extra is None:
            extra = len(vias) - 1
            vias.insert(extra, point)
        else:
            vias[extra] = vias[extra] + 0.5 * (point - path[k])
        # within the arm's comfortable reach (it spans 0.16-0.28 m from the shoulder)
        rel = vias[extra] - shoulder_m
        r = float(np.linalg.norm(rel))
        vias[extra] = shoulder_m + rel * min(1.0, _MAX_VIA_REACH_M / r)
    return np.array(best)


@dataclass(frozen=True)
class _Variation:
    """The random draws of one demonstration."""

    placement_error_m: np.ndarray  # (3,)
    bulge_m: np.ndarray  # (3,)
    duration_factor: float
    warp: float
    swivel_rad: float
    via_m: np.ndarray  # (m, 3): via points of a plate target's path; (0, 3) otherwise


def _draw(
    rng: np.random.Generator,
    start: np.ndarray,
    target: np.ndarray,
    config: TeachingConfig,
    shoulder: np.ndarray,
    plate_x: float = float("nan"),
) -> _Variation:
    err = rng.normal(0.0, config.placement_error_m, 3)
    end = target + err
    line = end - start
    travel = float(np.linalg.norm(line))
    direction = line / travel if travel > 0 else np.array([1.0, 0.0, 0.0])
    up = np.array([0.0, 0.0, 1.0]) - direction[2] * direction
    if np.linalg.norm(up) < 1e-6:  # a vertical movement bulges forwards
        up = np.array([1.0, 0.0, 0.0]) - direction[0] * direction
    up /= np.linalg.norm(up)
    side = np.cross(direction, up)
    jitter = rng.normal(0.0, config.curvature_jitter, 2)
    bulge = travel * (config.curvature * up + jitter[0] * up + jitter[1] * side)
    # the hand keeps clear of the shoulder: a path that would pass nearer than
    # path_clearance_m (where the elbow cannot fold enough) arcs outwards
    mid = 0.5 * (start + end) + bulge
    away = mid - shoulder
    away -= (away @ direction) * direction
    gap = config.path_clearance_m - float(np.linalg.norm(mid - shoulder))
    if gap > 0 and np.linalg.norm(away) > 1e-9:
        bulge = bulge + gap * away / np.linalg.norm(away)
    factor = float(np.exp(rng.normal(0.0, config.duration_jitter)))
    warp = float(np.exp(rng.normal(0.0, config.timing_warp_std)))
    swivel = float(rng.normal(0.0, config.swivel_jitter_rad))
    if np.isfinite(plate_x):
        vias = plate_via_points(start, end, plate_x, config, shoulder, jitter)
        bulge = np.zeros(3)
    else:
        vias = np.zeros((0, 3))
    return _Variation(err, bulge, factor, warp, swivel, vias)


def _track(
    robot: HOAP3,
    path: np.ndarray,
    q_ref: np.ndarray,
    config: TeachingConfig,
    progress: Callable[[float], None] | None = None,
) -> np.ndarray:
    """Differential IK: joint angles (N, T, 4) following ``path`` (N, T, 3).

    At every sample the hand error is corrected with damped least-squares steps
    from the previous sample's posture, and the redundant degree of freedom is
    set towards the reference posture ``q_ref`` (N, T, 4) in the null space.
    """
    lim = robot.joint_limits
    n, t_len, _ = path.shape
    q = np.empty((n, t_len, 4))
    cur = q_ref[:, 0].copy()
    eye3, eye4 = np.eye(3), np.eye(4)
    damp2 = config.ik_damping**2
    for k in range(t_len):
        for _ in range(config.ik_iterations):
            frames = robot.link_frames(cur)
            hand = frames[:, -1, :3, 3] + frames[:, -1, :3, :3] @ robot.hand_offset_m
            jac = np.stack(
                [np.cross(frames[:, j, :3, 2], hand - frames[:, j, :3, 3]) for j in range(2, 6)],
                axis=-1,
            )
            err = path[:, k] - hand
            jt = np.swapaxes(jac, -1, -2)
            pinv = jt @ np.linalg.inv(jac @ jt + damp2 * eye3)
            step = (pinv @ err[..., None])[..., 0]
            step += ((eye4 - pinv @ jac) @ (q_ref[:, k] - cur)[..., None])[..., 0]
            cur = np.clip(cur + step, lim[:, 0], lim[:, 1])
        q[:, k] = cur
        if progress is not None and (k % 10 == 9 or k == t_len - 1):
            progress((k + 1) / t_len)
    return q


def demonstrate_many(
    robot: HOAP3,
    targets_m: np.ndarray,
    rngs: list[np.random.Generator],
    config: TeachingConfig | None = None,
    *,
    metadata: list[dict[str, Any]] | None = None,
    progress: Callable[[float], None] | None = None,
    swivel_offset_rad: Any | None = None,
    plate_x_m: Any | None = None,
) -> list[Demonstration]:
    """Kinesthetic demonstrations to several targets at once (vectorized).

    Parameters
    ----------
    robot
        The kinematic model; every movement starts at ``robot.initial_posture_rad``.
    targets_m
        (N, 3) intended targets, metres, base frame.
    rngs
        One generator per target (its variability; see :func:`demonstrate`).
    config
        The teaching parameters.
    metadata
        Extra metadata per demonstration (merged into each one's metadata).
    progress
        Called with the fraction of the joint paths computed so far.
    swivel_offset_rad
        (N,) or scalar offset added to each demonstration's elbow swivel, radians:
        the teacher's drifting habit (:func:`teach_paper_set` draws one per plate
        placement, ``config.swivel_placement_drift_rad``). Default 0.
    plate_x_m
        (N,) or scalar: x of the upright plate's targets (the target's plane) for
        each target, NaN for a target with no plate (default: none). A plate
        target is approached from the robot's side through the via points of
        :func:`plate_via_points` (:func:`minimum_jerk_via`), so the hand never
        passes behind the plate's face; the others follow :func:`hand_path`.

    Returns
    -------
    list of Demonstration
        Recorded joint angles (T_i, 4) at ``config.rate_hz``, the endpoint from
        forward kinematics of the recorded final angles, metadata describing
        the draws (intended target, placement error, duration, ...).

    Raises
    ------
    RobotError
        If a target (with its placement error) cannot be reached within the
        joint ranges.
    """
    config = config or TeachingConfig()
    targets = np.atleast_2d(np.asarray(targets_m, dtype=float))
    if targets.ndim != 2 or targets.shape[1] != 3:
        raise RobotError(f"targets must have shape (N, 3) in metres, got {targets.shape}")
    if not np.all(np.isfinite(targets)):
        raise RobotError("targets contain NaN or inf")
    n = len(targets)
    if len(rngs) != n:
        raise RobotError(f"need one random generator per target: {len(rngs)} for {n} targets")
    if metadata is not None and len(metadata) != n:
        raise RobotError(f"metadata must have one dict per target: {len(metadata)} for {n}")
    if n == 0:
        return []
    q0 = robot.clip_to_limits(np.asarray(robot.initial_posture_rad, dtype=float))
    p0 = robot.forward_kinematics(q0)
    shoulder = _right_shoulder(robot)
    plate_x = np.full(n, np.nan)
    if plate_x_m is not None:
        plate_x = np.broadcast_to(np.asarray(plate_x_m, dtype=float), (n,)).copy()
        if np.any(np.isinf(plate_x)):
            raise RobotError("plate_x_m contains inf (NaN means no plate)")
    draws = [
        _draw(g, p0, t, config, shoulder, float(x))
        for g, t, x in zip(rngs, targets, plate_x, strict=True)
    ]
    ends = targets + np.array([d.placement_error_m for d in draws])
    # the final posture: the teacher holds the elbow at a swivel that varies
    # smoothly with the target, plus a little from one movement to the next
    drift = np.zeros(n)
    if swivel_offset_rad is not None:
        drift = np.broadcast_to(np.asarray(swivel_offset_rad, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(drift)):
            raise RobotError("swivel_offset_rad contains NaN or inf")
    swivel = preferred_swivel(ends, config) + np.array([d.swivel_rad for d in draws]) + drift
    q_end = swivel_postures(robot, ends, swivel, tol_m=config.reach_tolerance_m)
    # at the edge of the reach the teacher pushes the arm against its stops: the
    # hand ends where the joint ranges let it, as near the aimed point as it gets
    reached = robot.forward_kinematics(q_end)
    short = np.linalg.norm(reached - ends, axis=-1)
    if np.any(short > _MAX_SHORTFALL_M):
        i = int(np.argmax(short))
        raise RobotError(
            f"target {targets[i].round(4).tolist()} m cannot be reached within the joint "
            f"ranges (the hand stays {short[i] * 1000:.1f} mm short)"
        )
    ends = np.where((short > config.reach_tolerance_m)[:, None], reached, ends)
    travel = np.linalg.norm(ends - p0, axis=-1)
    duration = movement_duration(travel, config) * np.array([d.duration_factor for d in draws])
    n_samples = np.maximum(np.rint(duration * config.rate_hz).astype(int) + 1, 3)
    t_len = int(n_samples.max())
    u = np.arange(t_len)[None, :] / (n_samples[:, None] - 1.0)  # clipped to 1 past each end
    warp = np.array([d.warp for d in draws])
    path = hand_path(p0[None, :], ends, np.array([d.bulge_m for d in draws]), u, warp)
    times: list[tuple[float, ...]] = []
    for i, d in enumerate(draws):
        pts = np.concatenate([p0[None], d.via_m, ends[i][None]])
        times.append(via_times(pts))
        if len(d.via_m):
            path[i] = minimum_jerk_via(pts, times[i], np.clip(u[i], 0.0, 1.0) ** warp[i])
    s = minimum_jerk(np.clip(u, 0.0, 1.0) ** warp[:, None])[..., None]
    q_ref = q0[None, None, :] + (q_end - q0)[:, None, :] * s
    q_true = _track(robot, path, q_ref, config, progress)
    if config.smoothing_s > 0:
        from scipy.ndimage import gaussian_filter1d

        resid = q_true - q_ref
        smooth = gaussian_filter1d(
            resid, config.smoothing_s * config.rate_hz, axis=1, mode="nearest"
        )
        # keep the start and the end exact: remove the filter's end offsets linearly in time
        last = n_samples - 1
        cols = np.arange(t_len)[None, :]
        w = np.clip(cols / last[:, None], 0.0, 1.0)[..., None]
        first_off = smooth[:, :1] - resid[:, :1]
        end_off = smooth[np.arange(n), last][:, None] - resid[np.arange(n), last][:, None]
        smooth = smooth - (1.0 - w) * first_off - w * end_off
        q_true = np.clip(q_ref + smooth, robot.joint_limits[:, 0], robot.joint_limits[:, 1])
    # the last samples: make sure the hand is settled on the end point
    q_true[:, -1] = robot.inverse_kinematics(
        ends, q_start=q_true[:, -1], posture_rad=q_end, strict=False, max_iterations=50
    )
    out: list[Demonstration] = []
    lim = robot.joint_limits
    for i in range(n):
        m = int(n_samples[i])
        q = q_true[i, :m].copy()
        q[-1] = q_true[i, -1]
        miss = float(np.linalg.norm(robot.forward_kinematics(q[-1]) - ends[i]))
        if miss > 10 * config.reach_tolerance_m:
            raise RobotError(
                f"guiding to {targets[i].round(4).tolist()} m failed: the hand ends "
                f"{miss * 1000:.1f} mm off"
            )
        noisy = q + rngs[i].normal(0.0, config.encoder_noise_rad, q.shape)
        if config.encoder_resolution_rad > 0:
            res = config.encoder_resolution_rad
            noisy = np.rint(noisy / res) * res
            # a reading never leaves the range (rounded inwards onto the grid)
            lo = np.ceil(lim[:, 0] / res - 1e-9) * res
            hi = np.floor(lim[:, 1] / res + 1e-9) * res
            recorded = np.clip(noisy, lo, hi)
        else:
            recorded = np.clip(noisy, lim[:, 0], lim[:, 1])
        endpoint = robot.forward_kinematics(recorded[-1])
        meta: dict[str, Any] = {
            "source": "teach",
            "target_m": [float(c) for c in targets[i]],
            "placement_error_m": [float(c) for c in draws[i].placement_error_m],
            "planned_duration_s": float(duration[i]),
            "path_bulge_m": [float(c) for c in draws[i].bulge_m],
            "path_via_m": [[float(c) for c in v] for v in draws[i].via_m],
            "path_via_times": list(times[i]),
            "time_warp": draws[i].warp,
            "swivel_rad": float(swivel[i]),
            "swivel_jitter_rad": draws[i].swivel_rad,
            "swivel_drift_rad": float(drift[i]),
            "encoder_resolution_rad": config.encoder_resolution_rad,
        }
        if metadata is not None:
            meta.update(metadata[i])
        out.append(
            Demonstration(
                recorded,
                rate_hz=config.rate_hz,
                joint_names=robot.joint_names,
                endpoint=endpoint,
                metadata=meta,
            )
        )
    return out


def demonstrate(
    robot: HOAP3,
    target_m: object,
    rng: np.random.Generator | int | None = None,
    config: TeachingConfig | None = None,
    *,
    plate_x_m: float | None = None,
) -> Demonstration:
    """One kinesthetic demonstration from the initial posture to ``target_m``.

    The hand follows :func:`hand_path` (minimum-jerk speed, a bulge of
    ``config.curvature`` of the travel plus random jitter) or, for a plate
    target (``plate_x_m`` of :func:`demonstrate_many`), the minimum-jerk path
    through the approach point of :func:`plate_via_points`, for a Fitts-like
    :func:`movement_duration` (randomly stretched); it ends at the target plus
    a placement error; the redundant degree of freedom (elbow swivel) varies
    per demonstration. Joint angles come from differential inverse kinematics
    along the path (smooth, within the ranges) and are recorded with encoder
    noise and quantization at ``config.rate_hz``. The stored endpoint is the
    forward kinematics of the recorded final angles (as in the paper).

    Parameters
    ----------
    robot
        The kinematic model.
    target_m
        (3,) intended target, metres, base frame.
    rng
        A numpy Generator or a seed.
    config
        The teaching parameters.
    plate_x_m
        x of the upright plate's targets if the target is on it (approached
        from the robot's side); ``None``: no plate.
    """
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    target = np.asarray(target_m, dtype=float)
    if target.shape != (3,):
        raise RobotError(f"target must have shape (3,) in metres, got {target.shape}")
    plate = np.nan if plate_x_m is None else float(plate_x_m)
    return demonstrate_many(robot, target[None, :], [gen], config, plate_x_m=plate)[0]


# ---------------------------------------------------------------------- the paper's set


@dataclass(frozen=True)
class TeachingResult:
    """The paper's demonstration set.

    Attributes
    ----------
    demonstrations
        One per kept target, in layout order.
    selection
        The layout and which targets were kept or dropped, and why.
    seed
        The seed everything was drawn from.
    config
        The parameters used.
    """

    demonstrations: tuple[Demonstration, ...]
    selection: TargetSelection
    seed: int
    config: TeachingConfig = field(default_factory=TeachingConfig)

    @property
    def layout(self) -> TargetLayout:
        return self.selection.layout

    @property
    def targets_m(self) -> np.ndarray:
        """(K, 3) intended targets of the demonstrations."""
        return self.layout.positions_m[self.selection.kept_index]

    @property
    def endpoints_m(self) -> np.ndarray:
        """(K, 3) endpoints (forward kinematics of the recorded final angles)."""
        return np.array([d.endpoint for d in self.demonstrations]).reshape(-1, 3)

    @property
    def dropped(self) -> tuple[DroppedTarget, ...]:
        return self.selection.dropped

    def summary(self) -> str:
        """One line: how many targets were kept and dropped, and why."""
        n = len(self.layout)
        counts = self.selection.counts()
        why = ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) or "none"
        return f"{len(self.demonstrations)} of {n} targets kept; dropped: {why}"


def placement_drift(layout: TargetLayout, seed: int, config: TeachingConfig) -> np.ndarray:
    """The teacher's swivel offset of each layout target (N,), radians: one draw per placement.

    Every plate placement (label ``"plate k"``) and the side points get one
    offset ``N(0, config.swivel_placement_drift_rad)``, drawn from their own
    stream of ``seed`` (the per-demonstration draws are unchanged by it); all
    zeros when the drift is 0.
    """
    n = len(layout)
    if config.swivel_placement_drift_rad == 0 or n == 0:
        return np.zeros(n)
    rng = np.random.default_rng([int(seed), 0x5D1F7])
    names = sorted(set(layout.labels))
    offset = dict(
        zip(names, rng.normal(0.0, config.swivel_placement_drift_rad, len(names)), strict=True)
    )
    return np.array([offset[label] for label in layout.labels], dtype=float)


def teach_paper_set(
    seed: int = 0,
    config: TeachingConfig | None = None,
    progress: bool | Callable[[int, int], None] = False,
    robot: HOAP3 | None = None,
    chunk: int = 148,
) -> TeachingResult:
    """Produce the paper's demonstration set (Sec. IV): 148 targets, the visible ones taught.

    Parameters
    ----------
    seed
        Seeds every draw; demonstration ``i`` uses its own stream, so results do
        not depend on ``chunk``.
    config
        The parameters (default :class:`TeachingConfig`).
    progress
        ``True`` shows a rich progress bar; a callable gets ``(done, total)``.
    robot
        The kinematic model (default :class:`HOAP3`).
    chunk
        How many demonstrations are computed together (vectorized).

    Returns
    -------
    TeachingResult
        The demonstrations (metadata: ``label``, ``plate_distance_m``,
        ``target_index``, ``seed`` and the draws) and the selection.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise RobotError(f"seed must be an integer, got {seed!r}")
    if chunk < 1:
        raise RobotError(f"chunk must be >= 1, got {chunk}")
    config = config or TeachingConfig()
    robot = robot or HOAP3()
    layout = target_layout(config, robot)
    selection = select_targets(layout, robot, config)
    kept = selection.kept_index
    streams = np.random.SeedSequence(int(seed)).spawn(len(layout))
    drift = placement_drift(layout, int(seed), config)
    demos: list[Demonstration] = []
    bar = None
    callback: Callable[[int, int], None] | None
    if progress is True:
        from rich.progress import Progress

        bar = Progress(transient=False)
        task = bar.add_task("teaching", total=len(kept))
        bar.start()

        def callback(done: int, total: int) -> None:
            bar.update(task, completed=done)

    elif callable(progress):
        callback = progress
    else:
        callback = None
    try:
        for lo in range(0, len(kept), chunk):
            idx = kept[lo : lo + chunk]
            meta = [
                {
                    "label": layout.labels[i],
                    "plate_distance_m": None
                    if np.isnan(layout.plate_distance_m[i])
                    else float(layout.plate_distance_m[i]),
                    "target_index": int(i),
                    "seed": int(seed),
                }
                for i in idx
            ]
            rngs = [np.random.default_rng(streams[i]) for i in idx]
            done = len(demos)

            def step(frac: float, done: int = done, size: int = len(idx)) -> None:
                if callback is not None:
                    callback(done + round(frac * size), len(kept))

            demos += demonstrate_many(
                robot,
                layout.positions_m[idx],
                rngs,
                config,
                metadata=meta,
                progress=step,
                swivel_offset_rad=drift[idx],
                plate_x_m=layout.plate_distance_m[idx],
            )
    finally:
        if bar is not None:
            bar.stop()
    return TeachingResult(tuple(demos), selection, int(seed), config)
