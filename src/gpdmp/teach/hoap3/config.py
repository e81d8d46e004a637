"""The HOAP-3 teacher's parameters: :class:`TeachingConfig` (layout, movement model,
recording), with its presets and its JSON file."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.errors import RobotError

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

        The teacher of the earlier default: swivel jitter 0.05 rad, no drift per
        plate placement, durations +-6 %, time warp 0.05, curvature jitter 0.04.
        ``changes`` override single fields.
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
