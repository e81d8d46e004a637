"""The 120 Hz reaching controller: look, estimate, reach, follow, grasp, return.

The paper's behaviour (Sec. IV, Figs. 5-6): the robot turns its head to look for
the object, centres it in the right camera by visual servoing (eqs. 12-13),
estimates its 3-D position with stereo vision, asks the learned skill (GP
regression of the DMP parameters, eq. 4) for a movement, and plays the DMP by
Euler integration (eqs. 14-16) at 120 Hz. The cameras keep tracking while the arm
moves; when the object moves, the DMP gets a new attractor point and "the form of
the movement trajectory will remain similar to the learning motion until the end
of the estimated duration time. Afterwards it takes the form dictated by the
critically damped system" (Fig. 5). At the end the hand closes and the arm moves
back to its initial posture.

:class:`ReachController` runs against any :class:`gpdmp.robot.hoap3.Robot`, one tick at a
time, through two small interfaces:

* a *skill*: any object with ``query(target_m)`` returning a DMP (or an object
  with a ``.dmp``), e.g. :class:`gpdmp.learning.skill.Skill`; its workspace is checked with
  ``skill.contains(p)`` or ``skill.workspace.contains(p)`` when it has one;
* a *target estimator* (:class:`TargetEstimator`): ``estimate(robot)`` returns the
  object's position in the base frame (metres) or ``None`` when it is not seen.
  :class:`KnownTargetEstimator` reads a known (possibly moving) target through a
  simulated field of view; :class:`StereoEstimator` uses the robot's cameras and
  :mod:`gpdmp.perception`.

Phases (:class:`Phase`): SEARCH (head scan until the object is seen), SERVO
(centre it in the right camera, eqs. 12-13), ESTIMATE (collect and filter
estimates), CHECK (workspace), REACH (play the DMP, follow the object), GRASP
(close the hand), RETURN (back to the initial posture), DONE, and STOPPED with a
reason (object outside the workspace, lost for too long, moving too fast, not
found, query refused, safety, fault): a safe stop that brakes the arm to rest
and holds it there.

Safety: the controller always talks to the robot through a
:class:`gpdmp.robot.safety.GuardedRobot` (it wraps the robot it is given unless it is
already guarded): no command that is not finite, outside the joint ranges, too
fast or accelerating too hard is ever sent. A refused command (stop kind
``"safety"``) and any exception during a tick (``"fault"``: the estimator, the
robot's readings, images or commands, the skill) end in the same braking stop;
:meth:`ReachController.step` and :meth:`ReachController.run` do not raise for
them: the outcome reports the reason and keeps the exception
(:attr:`ReachOutcome.error`).

Every run is logged in a :class:`ReachLog` (per tick: time, phase, estimates,
true target when known, commanded and measured joints, head, goal, timing),
savable as ``.npz`` or JSON, and convertible to a
:class:`gpdmp.learning.database.Demonstration` for successful reaches (the paper's
"improves with time").

Examples
--------
Any object with ``query(target) -> DMP`` is a skill; here one fixed movement:

>>> import numpy as np
>>> from gpdmp.core.dmp import DMP
>>> from gpdmp.robot.hoap3 import KinematicRobot
>>> from gpdmp.reach.controller import KnownTargetEstimator, ReachController
>>> robot = KinematicRobot()
>>> target = np.array([0.2, -0.15, 0.05])                     # metres, base frame
>>> q0, goal = robot.read_arm(), robot.kinematics.inverse_kinematics(target)
>>> s = np.linspace(0.0, 1.0, 145)[:, None]                   # 1.2 s at 120 Hz
>>> dmp = DMP.fit(q0 + (goal - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5), 1 / 120)
>>> class OneMovement:
...     def query(self, target_m):
...         return dmp
>>> outcome = ReachController(robot, OneMovement(), KnownTargetEstimator(target)).run()
>>> outcome.success, outcome.final_error_m < 1e-3, outcome.timing.control_median_s < 8.3e-3
(True, True, True)
"""

from __future__ import annotations

import enum
import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gpdmp._io import atomic_write, atomic_write_text, load_npz
from gpdmp.core.uncertainty import hand_std_m
from gpdmp.errors import (
    GpdmpError,
    OutsideWorkspaceError,
    ReachError,
    SafetyViolation,
    UncertainQueryError,
)
from gpdmp.robot.hoap3 import HOAP3, Robot, arm_joint_count, head_joint_count
from gpdmp.robot.safety import GuardedRobot, guarded

__all__ = [
    "AlphaBetaFilter",
    "HeadCamera",
    "KnownTargetEstimator",
    "Phase",
    "ReachConfig",
    "ReachController",
    "ReachLog",
    "ReachOutcome",
    "ReachPhase",
    "StereoEstimator",
    "TargetEstimator",
    "TargetPath",
    "TickTiming",
    "slow_factor",
]

LOG_FORMAT_VERSION = 1
_LOG_MAGIC = "gpdmp-reach-log"

#: The longest run :class:`ReachConfig` accepts (``max_time_s``), seconds.
MAX_RUN_TIME_S = 3600.0
#: Rows a run's :class:`ReachLog` starts with (8.5 s at 120 Hz); it doubles when full.
LOG_INITIAL_ROWS = 1024
#: The most rows a :class:`ReachLog` may be created with at once.
LOG_MAX_INITIAL_ROWS = 10_000_000


# --------------------------------------------------------------------------- phases


class ReachPhase(enum.IntEnum):
    """The controller's phases, in the order a successful run visits them (alias ``Phase``)."""

    SEARCH = 0
    SERVO = 1
    ESTIMATE = 2
    CHECK = 3
    REACH = 4
    GRASP = 5
    RETURN = 6
    DONE = 7
    STOPPED = 8


Phase = ReachPhase

#: Why a run stopped (:attr:`ReachOutcome.stop_kind`).
STOP_KINDS = (
    "outside_workspace",
    "target_lost",
    "target_too_fast",
    "not_found",
    "query_refused",
    "not_converged",
    "timeout",
    "safety",
    "fault",
    "interrupted",
)


# --------------------------------------------------------------------------- config


@dataclass(frozen=True)
class ReachConfig:
    """Settings of the :class:`ReachController` (SI units).

    Parameters
    ----------
    integrator
        ``"euler"`` (the paper's eqs. 14-16 with dt = 1 / control rate), an
        accurate one (``"rk4"`` or ``"exact"``, see :data:`gpdmp.core.dmp.INTEGRATORS`),
        or ``"dmp"``: the one the DMP's weights were fitted for.
    goal_filter
        How a new goal reaches the DMP (:data:`gpdmp.core.dmp.GOAL_FILTERS`):
        ``"second"`` (critically damped, continuous acceleration and jerk),
        ``"first"`` (``tau g' = alpha_g (g_new - g)``) or ``"none"`` (a jump).
    alpha_g
        Gain of the goal filter (the goal settles in about ``4 tau / alpha_g``).
    estimate_every_ticks
        Call the estimator every this many ticks (1: at the control rate). Vision
        slower than 120 Hz runs every few ticks; the filter uses the real interval.
    k_pitch, k_yaw
        Visual-servoing gains of eqs. 12-13 (dimensionless, per estimate).
    max_head_speed_rad_s
        Limit of the head's angular speed (servoing and search).
    search_speed_rad_s
        Pan speed of the search scan.
    search_tilts_rad
        Tilt rows of the search scan (one pan sweep per row, then the next row).
    search_timeout_s
        SEARCH gives up (STOPPED, ``not_found``) after this long.
    centre_tolerance_rad
        SERVO is done when the object is within this angle of the right camera's
        optical axis (or the head, at the end of its range, no longer moves) for
        ``centre_ticks`` consecutive estimates.
    centre_ticks
        See ``centre_tolerance_rad``.
    servo_timeout_s
        Longest SERVO; afterwards the controller estimates anyway.
    estimate_count
        Estimates collected in ESTIMATE; their per-axis median starts the filter
        and the reach.
    filter_alpha, filter_beta
        Gains of the alpha-beta filter of the estimates (:class:`AlphaBetaFilter`).
    gate_m
        An estimate farther than this from the filter's prediction is an outlier
        and is ignored; ``gate_reset_count`` outliers in a row re-seed the filter
        (the object really jumped).
    gate_reset_count
        See ``gate_m``.
    static_speed_m_s, static_gate_m
        The object counts as still (and its estimates are averaged, see
        :class:`AlphaBetaFilter`) while its filtered speed is below
        ``static_speed_m_s`` and it stays within ``static_gate_m`` of the average.
    goal_update_threshold_m
        During REACH, when the filtered estimate is this far from the target of the
        current goal, the skill is queried again and the DMP gets the new goal.
    max_target_speed_m_s
        An object whose filtered speed stays above this for ``speed_ticks``
        consecutive estimates stops the reach (``target_too_fast``).
    speed_ticks
        See ``max_target_speed_m_s``.
    lost_timeout_s
        An object not seen for this long stops the reach (``target_lost``); before
        the reach it sends the controller back to SEARCH.
    converge_tolerance_rad
        REACH ends (GRASP) after the DMP's duration once the commanded joints are
        within this of the goal and both the commanded and the measured joint
        speeds are below ``converge_speed_rad_s`` (a lagging arm is waited for).
    converge_speed_rad_s
        See ``converge_tolerance_rad``.
    max_reach_factor
        REACH that has not converged after this many DMP durations stops
        (``not_converged``).
    grasp_ticks
        Ticks to wait with the hand closed before returning.
    return_ticks_factor
        The return replays the reach's commanded path backwards, this many times
        slower (1.0: as fast as the reach).
    max_time_s
        Hard limit of a run (STOPPED, ``timeout``), at most :data:`MAX_RUN_TIME_S`
        (one hour). The log is not sized by it: it starts small and grows.
    tail_ticks
        :meth:`ReachController.run` keeps ticking (holding the arm) this many
        ticks after DONE or STOPPED, so the log shows the final, held state.
    brake_time_constant_s
        A safe stop during a movement does not freeze the command (a velocity
        jump): the commanded joint velocity decays as ``exp(-t / T)`` with this
        time constant (the arm travels ``v T`` more, about 1 cm at 0.2 m/s), then
        the posture is held. The braking never decelerates harder than the
        guard's acceleration limit and slows down earlier near a joint limit
        (:meth:`gpdmp.robot.safety.GuardedRobot.brake_command`). 0 brakes at the
        acceleration limit.
    phase_stop
        Phase stopping gain ``alpha_px`` of the DMP (``tau x' = -alpha_x x / (1 +
        alpha_px |q_measured - q_planned|^2)``): the movement waits for an arm
        that lags; 0 (default) disables it.
    max_command_failures
        After this many ticks in a row in which the robot raised on the arm
        command (or on ``wait_tick``), the controller stops commanding it and
        ends the run (the outcome says so): it never retries forever.
    slow_std_m, refuse_std_m
        Uncertainty the robot acts on (metres; None, the default: off). For each
        query the controller computes the hand-space deviation ``sigma`` of the
        skill's answer: :func:`gpdmp.core.uncertainty.hand_std_m` of the predicted
        goal and its ``goal_std_rad`` with the robot's kinematics (the 1-sigma
        semi-axis of the hand's uncertainty ellipsoid along its worst
        direction). Above ``refuse_std_m`` the query is refused (STOPPED,
        ``query_refused``, the reason gives sigma in mm). Above ``slow_std_m``
        the movement is slowed by temporal scaling of the DMP: its duration
        becomes ``tau x (1 + slow_gain x excess)`` with ``excess = (sigma -
        slow_std_m) / (refuse_std_m - slow_std_m)`` clipped to [0, 1] (without
        ``refuse_std_m``: ``(sigma - slow_std_m) / slow_std_m``, capped at
        ``max_slow_factor``). The scaling is chosen when the movement starts; a
        later goal change keeps it (as it keeps the weights), but is refused
        above ``refuse_std_m`` too. An answer without ``goal_std_rad`` (a bare
        DMP) is never slowed, and is refused when ``refuse_std_m`` is set (its
        deviation is unknown).
    slow_gain
        ``k`` of the slowing: 1.0 doubles the duration at ``refuse_std_m``.
    max_slow_factor
        The largest duration factor of the slowing (>= 1).
    """

    integrator: str = "euler"
    goal_filter: str = "second"
    alpha_g: float = 10.0
    estimate_every_ticks: int = 1
    k_pitch: float = 0.25
    k_yaw: float = 0.25
    max_head_speed_rad_s: float = 3.0
    search_speed_rad_s: float = 1.2
    search_tilts_rad: tuple[float, ...] = (-0.6, -0.3, 0.0)
    search_timeout_s: float = 10.0
    centre_tolerance_rad: float = 0.03
    centre_ticks: int = 3
    servo_timeout_s: float = 2.0
    estimate_count: int = 12
    filter_alpha: float = 0.25
    filter_beta: float = 0.02
    gate_m: float = 0.05
    gate_reset_count: int = 6
    static_speed_m_s: float = 0.05
    static_gate_m: float = 0.005
    goal_update_threshold_m: float = 0.002
    max_target_speed_m_s: float = 0.3
    speed_ticks: int = 6
    lost_timeout_s: float = 0.5
    converge_tolerance_rad: float = 5e-4
    converge_speed_rad_s: float = 0.02
    max_reach_factor: float = 3.0
    grasp_ticks: int = 24
    return_ticks_factor: float = 1.0
    max_time_s: float = 30.0
    tail_ticks: int = 12
    brake_time_constant_s: float = 0.03
    phase_stop: float = 0.0
    max_command_failures: int = 5
    slow_std_m: float | None = None
    refuse_std_m: float | None = None
    slow_gain: float = 1.0
    max_slow_factor: float = 3.0

    def __post_init__(self) -> None:
        for name in ("slow_std_m", "refuse_std_m"):
            value = getattr(self, name)
            if value is not None and not (
                isinstance(value, int | float)
                and not isinstance(value, bool)
                and math.isfinite(value)
                and value > 0
            ):
                raise ReachError(
                    f"{name} must be None or a positive number of metres, got {value!r}"
                )
        if (
            self.slow_std_m is not None
            and self.refuse_std_m is not None
            and not self.slow_std_m < self.refuse_std_m
        ):
            raise ReachError(
                f"slow_std_m ({self.slow_std_m!r} m) must be below refuse_std_m "
                f"({self.refuse_std_m!r} m)"
            )
        if not (
            isinstance(self.slow_gain, int | float)
            and math.isfinite(self.slow_gain)
            and self.slow_gain >= 0
        ):
            raise ReachError(f"slow_gain must be >= 0 and finite, got {self.slow_gain!r}")
        if not (
            isinstance(self.max_slow_factor, int | float)
            and math.isfinite(self.max_slow_factor)
            and self.max_slow_factor >= 1
        ):
            raise ReachError(
                f"max_slow_factor must be >= 1 and finite, got {self.max_slow_factor!r}"
            )
        if self.integrator not in ("euler", "rk4", "exact", "dmp"):
            raise ReachError(
                f"integrator must be 'euler', 'rk4', 'exact' or 'dmp', got {self.integrator!r}"
            )
        if self.goal_filter not in ("none", "first", "second"):
            raise ReachError(
                f"goal_filter must be 'none', 'first' or 'second', got {self.goal_filter!r}"
            )
        ints = (
            "estimate_every_ticks",
            "centre_ticks",
            "estimate_count",
            "gate_reset_count",
            "speed_ticks",
            "grasp_ticks",
            "max_command_failures",
        )
        for name in ints:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ReachError(f"{name} must be a positive integer, got {value!r}")
        tail = self.tail_ticks
        if isinstance(tail, bool) or not isinstance(tail, int | np.integer) or tail < 0:
            raise ReachError(f"tail_ticks must be a non-negative integer, got {tail!r}")
        for name in ("brake_time_constant_s", "phase_stop"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ReachError(f"{name} must be >= 0 and finite, got {value!r}")
        positive = (
            "max_head_speed_rad_s",
            "search_speed_rad_s",
            "search_timeout_s",
            "centre_tolerance_rad",
            "servo_timeout_s",
            "gate_m",
            "goal_update_threshold_m",
            "static_speed_m_s",
            "static_gate_m",
            "max_target_speed_m_s",
            "lost_timeout_s",
            "converge_tolerance_rad",
            "converge_speed_rad_s",
            "max_reach_factor",
            "alpha_g",
            "return_ticks_factor",
            "max_time_s",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ReachError(f"{name} must be positive and finite, got {value!r}")
        for name in ("k_pitch", "k_yaw", "filter_alpha", "filter_beta"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0 < value <= 1):
                raise ReachError(f"{name} must be in (0, 1], got {value!r}")
        if self.max_time_s > MAX_RUN_TIME_S:
            raise ReachError(
                f"max_time_s must be at most {MAX_RUN_TIME_S:g} s (one hour), "
                f"got {self.max_time_s!r}"
            )
        if not self.search_tilts_rad:
            raise ReachError("search_tilts_rad must have at least one tilt")

    def to_dict(self) -> dict[str, Any]:
        """The settings as a JSON-ready dict."""
        d = asdict(self)
        d["search_tilts_rad"] = list(self.search_tilts_rad)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ReachConfig:
        """Settings from :meth:`to_dict` (unknown keys are an error)."""
        if not isinstance(d, Mapping):
            raise ReachError(f"reach settings must be a JSON object, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ReachError(f"unknown reach settings: {sorted(unknown)}")
        d = dict(d)
        if "search_tilts_rad" in d:
            tilts = d["search_tilts_rad"]
            if isinstance(tilts, str) or not isinstance(tilts, Sequence):
                raise ReachError("reach setting search_tilts_rad must be a list of numbers")
            try:
                d["search_tilts_rad"] = tuple(float(v) for v in tilts)
            except (TypeError, ValueError) as exc:
                raise ReachError(f"reach setting search_tilts_rad: {exc}") from None
        try:
            return cls(**d)
        except TypeError as exc:  # a wrongly typed value that a comparison cannot take
            raise ReachError(f"bad reach settings: {exc}") from None


# --------------------------------------------------------------------------- target paths

#: Plausibility bounds of a target path: waypoint times (s), positions (m), time steps (s).
MAX_PATH_TIME_S = 1e6
MAX_PATH_POSITION_M = 100.0
MIN_WAYPOINT_STEP_S = 1e-6


@dataclass(frozen=True, eq=False)
class TargetPath:
    """A target moving through waypoints, linearly interpolated in time.

    Before the first waypoint's time the target is at the first point, after the
    last one at the last point.

    Parameters
    ----------
    times_s
        Strictly increasing waypoint times, seconds, shape (K,).
    points_m
        Waypoints in the robot's base frame, metres, shape (K, 3).
    """

    times_s: np.ndarray
    points_m: np.ndarray

    def __post_init__(self) -> None:
        t = np.array(self.times_s, dtype=float).reshape(-1)
        p = np.array(self.points_m, dtype=float)
        if p.ndim == 1 and p.shape == (3,) and t.size == 1:
            p = p[None, :]
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] != t.size or t.size < 1:
            raise ReachError(
                f"a target path needs K times and (K, 3) points, got times {t.shape} and "
                f"points {p.shape}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            raise ReachError("a target path must be finite (no NaN or inf)")
        if np.any(np.abs(t) > MAX_PATH_TIME_S):
            raise ReachError(
                f"waypoint times must lie within +-{MAX_PATH_TIME_S:g} s, got {np.abs(t).max():g} s"
            )
        if np.any(np.abs(p) > MAX_PATH_POSITION_M):
            raise ReachError(
                f"waypoints must lie within {MAX_PATH_POSITION_M:g} m of the base, got "
                f"{np.abs(p).max():g} m (millimetres?)"
            )
        if t.size > 1 and np.any(np.diff(t) < MIN_WAYPOINT_STEP_S):
            raise ReachError(
                "the waypoint times of a target path must be strictly increasing, at least "
                f"{MIN_WAYPOINT_STEP_S:g} s apart"
            )
        t.setflags(write=False)
        p.setflags(write=False)
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "points_m", p)

    @classmethod
    def static(cls, point_m: Sequence[float]) -> TargetPath:
        """A target that does not move."""
        return cls(np.zeros(1), np.asarray(point_m, dtype=float).reshape(1, 3))

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str]) -> TargetPath:
        """Read waypoints from a CSV file with the columns ``time_s,x_m,y_m,z_m``.

        One header row naming these four columns (in this order), then one waypoint
        per row: the time in seconds since the run started and the target position
        in metres in the robot's base frame (x forward, y left, z up). Lines starting
        with ``#`` are comments.
        """
        path = Path(path)
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except UnicodeDecodeError as exc:
            raise ReachError(f"{path}: not a text CSV file") from exc
        rows = [ln.strip() for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
        if not rows:
            raise ReachError(f"{path}: empty target path (expected time_s,x_m,y_m,z_m)")
        header = [h.strip() for h in rows[0].split(",")]
        if header != ["time_s", "x_m", "y_m", "z_m"]:
            raise ReachError(f"{path}: header must be 'time_s,x_m,y_m,z_m', got {rows[0]!r}")
        values = []
        for n, row in enumerate(rows[1:], start=2):
            parts = row.split(",")
            if len(parts) != 4:
                raise ReachError(f"{path}: row {n} must have 4 columns, got {len(parts)}")
            try:
                values.append([float(v) for v in parts])
            except ValueError as exc:
                raise ReachError(f"{path}: row {n} is not numeric: {row!r}") from exc
        if not values:
            raise ReachError(f"{path}: no waypoints after the header")
        arr = np.array(values)
        return cls(arr[:, 0], arr[:, 1:])

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the waypoints in the format :meth:`from_csv` reads."""
        lines = ["time_s,x_m,y_m,z_m"]
        lines += [
            f"{t!r},{p[0]!r},{p[1]!r},{p[2]!r}"
            for t, p in zip(self.times_s.tolist(), self.points_m.tolist(), strict=True)
        ]
        atomic_write_text(path, "\n".join(lines) + "\n", error_cls=ReachError)

    def position(self, t_s: float) -> np.ndarray:
        """The target position (3,) in metres at time ``t_s`` seconds."""
        t = self.times_s
        if t.size == 1 or t_s <= t[0]:
            return self.points_m[0].copy()
        if t_s >= t[-1]:
            return self.points_m[-1].copy()
        k = int(np.searchsorted(t, t_s, side="right")) - 1
        s = (t_s - t[k]) / (t[k + 1] - t[k])
        return self.points_m[k] + s * (self.points_m[k + 1] - self.points_m[k])

    @property
    def max_speed_m_s(self) -> float:
        """The largest speed between waypoints, m/s."""
        if self.times_s.size < 2:
            return 0.0
        v = np.linalg.norm(np.diff(self.points_m, axis=0), axis=1) / np.diff(self.times_s)
        return float(v.max())


# --------------------------------------------------------------------------- head camera


class HeadCamera:
    """Pose of one head camera from the head angles (for servoing in the tick).

    Any kinematics with a head: ``camera_pose(head_q, eye)`` (4, 4) and
    ``head_limits`` (h, 2); ``camera`` (a :class:`gpdmp.robot.hoap3.CameraSpec`) gives
    the field of view of :meth:`in_view` (without it, every point in front of
    the camera counts as in view). For the HOAP-3 the same transform as
    :meth:`gpdmp.robot.hoap3.HOAP3.camera_pose` (which it is tested against) is
    written out for one posture with scalar maths, so that the per-tick
    servoing costs microseconds instead of the batched version's ~150 us.
    """

    def __init__(self, kinematics: Any, eye: str = "right") -> None:
        self._kin = kinematics
        self._eye = eye
        self._fast = isinstance(kinematics, HOAP3)
        if self._fast:
            self._rows = kinematics.head_dh
            self._cam = kinematics.camera_in_head(eye)
            chest = self._rows[0]
            self._chest = _dh(chest.a_m, chest.alpha_rad, chest.d_m, chest.theta_offset_rad)
        elif not hasattr(kinematics, "camera_pose"):
            raise ReachError("a head camera needs kinematics with camera_pose(head_q, eye)")
        self._lim = np.asarray(kinematics.head_limits, dtype=float)

    def pose(self, head_q: np.ndarray) -> np.ndarray:
        """Camera pose in the base frame (base <- camera), (4, 4), for the head angles (radians)."""
        if not self._fast:
            return np.asarray(self._kin.camera_pose(np.asarray(head_q, dtype=float), self._eye))
        pan_row, tilt_row = self._rows[1], self._rows[2]
        pan = _dh(
            pan_row.a_m,
            pan_row.alpha_rad,
            pan_row.d_m,
            pan_row.theta_offset_rad + pan_row.sign * float(head_q[0]),
        )
        tilt = _dh(
            tilt_row.a_m,
            tilt_row.alpha_rad,
            tilt_row.d_m,
            tilt_row.theta_offset_rad + tilt_row.sign * float(head_q[1]),
        )
        return self._chest @ pan @ tilt @ self._cam

    def to_camera(self, head_q: np.ndarray, point_m: np.ndarray) -> np.ndarray:
        """A base-frame point (3,) in the camera frame (OpenCV axes: x right, y down, z forward)."""
        pose = self.pose(head_q)
        rot = pose[:3, :3]
        return rot.T @ (np.asarray(point_m, dtype=float) - pose[:3, 3])

    def servo(
        self,
        head_q: np.ndarray,
        point_m: np.ndarray,
        k_pitch: float,
        k_yaw: float,
        base_q: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float]:
        """Visual servoing step of paper eqs. 12-13 towards a base-frame point.

        ``pitch_new = pitch_old - (y / z) k_pitch`` and ``yaw_new = yaw_old - (x / z)
        k_yaw`` with (x, y, z) the point in the right camera's frame (the tilt is
        the pitch, the pan the yaw; our tilt is negative looking down and the pan
        positive looking left, so the signs are the paper's). The camera frame is
        that of the measured ``head_q``; the step is added to ``base_q`` (default
        ``head_q``): passing the previous *command* makes the servo integrate, so a
        head whose servo lags its command still ends centred. Returns the new
        (pan, tilt) clipped into the head's ranges and the angle between the point
        and the optical axis (radians).
        """
        x, y, z = self.to_camera(head_q, point_m)
        base = head_q if base_q is None else base_q
        if z <= 1e-6:  # behind the camera: turn towards it at the gains' pace
            z = 1e-6
        off = math.atan(math.hypot(x, y) / z)
        new = np.array([base[0] - (x / z) * k_yaw, base[1] - (y / z) * k_pitch])
        lim = self._lim
        return np.clip(new, lim[:, 0], lim[:, 1]), off

    def in_view(self, head_q: np.ndarray, point_m: np.ndarray, margin_px: float = 0.0) -> bool:
        """Whether a base-frame point projects inside this camera's image (pinhole model)."""
        x, y, z = self.to_camera(head_q, point_m)
        if z <= 0.02:
            return False
        cam = getattr(self._kin, "camera", None)
        if cam is None:
            return True
        f = cam.focal_px
        u = f * x / z + (cam.width_px - 1) / 2.0
        v = f * y / z + (cam.height_px - 1) / 2.0
        return bool(
            margin_px <= u <= cam.width_px - 1 - margin_px
            and margin_px <= v <= cam.height_px - 1 - margin_px
        )


def _dh(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [ca * st, ca * ct, -sa, -sa * d],
            [sa * st, sa * ct, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


# --------------------------------------------------------------------------- estimators


@runtime_checkable
class TargetEstimator(Protocol):
    """Where the object is: ``estimate(robot)`` -> position (3,) in metres, base frame, or None.

    ``None`` means "not seen this time" (never a wrong point). An estimator may also
    offer ``truth(robot)`` (the true position, for logs and tests) and
    ``right_direction(robot)``: the object's ``(x/z, y/z)`` in the right camera
    from its last image (what eqs. 12-13 servo on); without it the controller
    projects the 3-D estimate into the right camera through the kinematics.
    """

    def estimate(self, robot: Robot) -> np.ndarray | None:
        """The object's position (3,) in metres in the base frame, or None if not seen."""
        ...


class KnownTargetEstimator:
    """A "perfect" estimator for tests and benchmarks: a known target seen through the cameras' view.

    The target follows ``path`` (a :class:`TargetPath`, or one point) in the
    robot's time. It is reported only when it projects inside both eyes' images
    (pinhole model of :class:`gpdmp.robot.hoap3.CameraSpec`), so the head must look for
    it, plus optional Gaussian noise and a hidden interval. A robot without a
    head (fixed cameras, or none: its kinematics has no ``head_limits`` /
    ``camera_pose``) sees the target wherever it is.

    Parameters
    ----------
    path
        The target's path, or a fixed point (3,) in metres.
    noise_std_m
        Standard deviation of white noise added to each estimate, metres.
    bias_m
        A constant offset added to each estimate (a camera bias), metres.
    hidden_s
        Optional ``(start, end)`` times in seconds during which the target is not seen.
    require_view
        If False, the target is seen wherever the head looks.
    seed
        Seed of the noise.
    """

    def __init__(
        self,
        path: TargetPath | Sequence[float] | np.ndarray,
        *,
        noise_std_m: float = 0.0,
        bias_m: Sequence[float] | None = None,
        hidden_s: tuple[float, float] | None = None,
        require_view: bool = True,
        seed: int = 0,
    ) -> None:
        self.path = path if isinstance(path, TargetPath) else TargetPath.static(path)
        if not (math.isfinite(noise_std_m) and noise_std_m >= 0):
            raise ReachError(f"noise_std_m must be >= 0, got {noise_std_m}")
        self.noise_std_m = float(noise_std_m)
        self.bias_m = np.zeros(3) if bias_m is None else np.asarray(bias_m, dtype=float)
        if self.bias_m.shape != (3,):
            raise ReachError(f"bias_m must have shape (3,), got {self.bias_m.shape}")
        self.hidden_s = hidden_s
        self.require_view = require_view
        self._rng = np.random.default_rng(seed)
        self._cams: dict[int, tuple[HeadCamera, HeadCamera] | None] = {}

    def truth(self, robot: Robot) -> np.ndarray:
        """The true target position (3,) now, metres."""
        return self.path.position(robot.time_s)

    def _cameras(self, robot: Robot) -> tuple[HeadCamera, HeadCamera] | None:
        kin = robot.kinematics
        key = id(kin)
        if key not in self._cams:
            if head_joint_count(kin) == 0 or not hasattr(kin, "camera_pose"):
                self._cams[key] = None  # no head: fixed cameras see the whole workspace
            else:
                self._cams[key] = (HeadCamera(kin, "left"), HeadCamera(kin, "right"))
        return self._cams[key]

    def estimate(self, robot: Robot) -> np.ndarray | None:
        t = robot.time_s
        if self.hidden_s is not None and self.hidden_s[0] <= t < self.hidden_s[1]:
            return None
        p = self.path.position(t)
        cams = self._cameras(robot) if self.require_view else None
        if cams is not None:
            head = robot.read_head()  # type: ignore[attr-defined]
            left, right = cams
            if not (left.in_view(head, p) and right.in_view(head, p)):
                return None
        out = p + self.bias_m
        if self.noise_std_m > 0:
            out = out + self._rng.normal(0.0, self.noise_std_m, 3)
        return out


class StereoEstimator:
    """The paper's eyes: grab both images, find the ball, triangulate it through the head.

    Each call renders or grabs the stereo pair (``robot.grab_images()``), detects
    the ball in both images and triangulates it into the base frame with the
    rig the robot *believes* in (:func:`gpdmp.perception.observe`), using the head
    angles read at that moment.

    Parameters
    ----------
    rig
        A :class:`gpdmp.perception.StereoRig`; default
        ``gpdmp.perception.VisionErrorModel().rig(kinematics)``: the paper's imperfect
        camera model (mounting without the eyes' forward offset, head encoder
        offsets), whose bias a camera-trained skill cancels (paper Fig. 7).
    kinematics
        The robot's kinematic model, for the default rig.
    color
        The ball's colour (:class:`gpdmp.perception.BallColor`), default vision's.
    truth
        Optional ``truth(robot) -> position (3,)`` (e.g. the simulator's ball) for
        logs and the final error.

    Attributes
    ----------
    image_time_s, locate_time_s
        Time of the last call spent grabbing images (rendering, in simulation)
        and in detection + triangulation.
    last_sighting
        The last :class:`gpdmp.perception.Sighting` (why a ball was not located).
    """

    def __init__(
        self,
        rig: Any = None,
        *,
        kinematics: Any | None = None,
        color: Any = None,
        truth: Callable[[Robot], np.ndarray | None] | None = None,
    ) -> None:
        from gpdmp import perception as vision

        self._observe = vision.observe
        self.rig = rig if rig is not None else vision.VisionErrorModel().rig(kinematics)
        self.color = color
        self._truth = truth
        self.image_time_s = 0.0
        self.locate_time_s = 0.0
        self.last_sighting: Any = None

    def truth(self, robot: Robot) -> np.ndarray | None:
        """The true target (from the ``truth`` callable), or None."""
        return None if self._truth is None else self._truth(robot)

    def right_direction(self, robot: Robot) -> np.ndarray | None:
        """``(x/z, y/z)`` of the ball in the right camera (undistorted), from the last images."""
        det = None if self.last_sighting is None else self.last_sighting.right
        return None if det is None else self.rig.right.normalize(det.uv)

    def estimate(self, robot: Robot) -> np.ndarray | None:
        t0 = time.perf_counter()
        left, right = robot.grab_images()
        t1 = time.perf_counter()
        sighting = self._observe(left, right, robot.read_head(), self.rig, self.color)
        self.image_time_s = t1 - t0
        self.locate_time_s = time.perf_counter() - t1
        self.last_sighting = sighting
        return sighting.position_m


# --------------------------------------------------------------------------- filter


class AlphaBetaFilter:
    """An alpha-beta (g-h) filter of 3-D positions with outlier gating and static averaging.

    Tracking: predict ``p += v dt``; with the residual ``r = z - p``:
    ``p += alpha r``, ``v += (beta / dt) r``. A measurement farther than ``gate_m``
    from the prediction is ignored as an outlier; ``reset_count`` outliers in a
    row mean the object really jumped and re-seed the filter there.

    Static averaging: while the object is still (filtered speed below
    ``static_speed_m_s`` and the tracked position within ``static_gate_m`` of the
    running mean), the accepted measurements are averaged, so the noise of a
    resting object's estimate shrinks as ``1 / sqrt(n)`` instead of staying at the
    tracking filter's level; any motion restarts the average. :attr:`best` is
    that mean once it holds ``static_min_count`` measurements, else the tracked
    position. Mutable on purpose (updated in place every tick, no allocation).
    """

    def __init__(
        self,
        alpha: float,
        beta: float,
        gate_m: float,
        reset_count: int,
        *,
        static_speed_m_s: float = 0.05,
        static_gate_m: float = 0.005,
        static_min_count: int = 6,
    ) -> None:
        self.alpha, self.beta, self.gate_m, self.reset_count = alpha, beta, gate_m, reset_count
        self.static_speed_m_s = static_speed_m_s
        self.static_gate_m = static_gate_m
        self.static_min_count = static_min_count
        self.position = np.zeros(3)
        self.velocity = np.zeros(3)
        self.initialized = False
        self.outliers_in_row = 0
        self.last_time_s = 0.0
        self._sum = np.zeros(3)
        self._mean = np.zeros(3)
        self.static_count = 0

    def reset(self, position_m: np.ndarray, time_s: float) -> None:
        """Start again at ``position_m`` with zero velocity and an empty static average."""
        self.position[:] = position_m
        self.velocity[:] = 0.0
        self.initialized = True
        self.outliers_in_row = 0
        self.last_time_s = time_s
        self._sum[:] = position_m
        self._mean[:] = position_m
        self.static_count = 1

    def update(self, z: np.ndarray, time_s: float) -> bool:
        """Feed one measurement (3,) taken at ``time_s``; False if it was rejected as an outlier."""
        if not self.initialized:
            self.reset(z, time_s)
            return True
        dt = time_s - self.last_time_s
        if dt <= 0:
            dt = 1e-6
        pred = self.position + self.velocity * dt
        r = z - pred
        if math.sqrt(float(r @ r)) > self.gate_m:
            self.outliers_in_row += 1
            if self.outliers_in_row >= self.reset_count:
                self.reset(z, time_s)
                return True
            return False
        self.outliers_in_row = 0
        self.position[:] = pred + self.alpha * r
        self.velocity += (self.beta / dt) * r
        self.last_time_s = time_s
        d = self.position - self._mean
        if self.speed_m_s > self.static_speed_m_s or math.sqrt(float(d @ d)) > self.static_gate_m:
            self._sum[:] = self.position
            self.static_count = 1
        else:
            self._sum += z
            self.static_count += 1
        np.multiply(self._sum, 1.0 / self.static_count, out=self._mean)
        return True

    @property
    def best(self) -> np.ndarray:
        """The best position estimate (3,): the static mean when still, else the tracked position."""
        return self._mean if self.static_count >= self.static_min_count else self.position

    @property
    def speed_m_s(self) -> float:
        """The filtered speed, m/s."""
        return math.sqrt(float(self.velocity @ self.velocity))


# --------------------------------------------------------------------------- movement adapter


class _Movement:
    """A DMP being played one tick at a time (a thin adapter over :class:`gpdmp.core.dmp.DMPRunner`)."""

    def __init__(
        self, dmp: Any, y0: np.ndarray, dt: float, config: ReachConfig, slow_factor: float = 1.0
    ) -> None:
        integrator = dmp.integrator if config.integrator == "dmp" else config.integrator
        duration = None if slow_factor == 1.0 else float(dmp.duration) * slow_factor
        self.runner = dmp.runner(
            dt,
            duration=duration,
            integrator=integrator,
            goal_filter=config.goal_filter,
            alpha_g=config.alpha_g,
            phase_stop=config.phase_stop,
            y0=np.asarray(y0, dtype=float),
        )
        self.duration_s = float(self.runner.tau)
        self._phase_stop = config.phase_stop > 0

    def step(self, q_measured: np.ndarray) -> np.ndarray:
        return self.runner.step(q_measured if self._phase_stop else None)

    def set_goal(self, goal: np.ndarray) -> None:
        self.runner.set_goal(goal)

    @property
    def velocity(self) -> np.ndarray:
        return self.runner.yd

    @property
    def goal(self) -> np.ndarray:
        """The filtered goal in use (rad)."""
        return self.runner.goal

    @property
    def target_goal(self) -> np.ndarray:
        """The goal being approached (rad)."""
        return self.runner.target

    @property
    def t_s(self) -> float:
        return float(self.runner.t)


def slow_factor(hand_std_m: float, config: ReachConfig) -> float:
    """The duration factor of a movement whose hand deviation is ``hand_std_m`` (m).

    ``1 + slow_gain x excess``, ``excess = (sigma - slow_std_m) / (refuse_std_m -
    slow_std_m)`` clipped to [0, 1], or ``(sigma - slow_std_m) / slow_std_m`` without
    ``refuse_std_m``; at most ``max_slow_factor``; 1 when ``slow_std_m`` is None or
    sigma is not above it (see :class:`ReachConfig`).
    """
    lo = config.slow_std_m
    if lo is None or not math.isfinite(hand_std_m) or hand_std_m <= lo:
        return 1.0
    hi = config.refuse_std_m
    if hi is not None:
        excess = min(1.0, (hand_std_m - lo) / (hi - lo))
    else:
        excess = (hand_std_m - lo) / lo
    return float(min(1.0 + config.slow_gain * excess, config.max_slow_factor))


def _dmp_of(result: Any) -> Any:
    """The DMP of a skill's answer (a DMP, or an object with a ``.dmp``)."""
    return getattr(result, "dmp", result)


def _goal_of(dmp: Any) -> np.ndarray:
    return np.asarray(dmp.goal, dtype=float)


def _in_workspace(skill: Any, p: np.ndarray) -> bool:
    """Whether ``p`` is in the skill's workspace (True if the skill has none)."""
    for owner in (skill, getattr(skill, "workspace", None)):
        if owner is None:
            continue
        fast = getattr(owner, "contains_point", None)
        if fast is not None:
            return bool(fast(p))
        contains = getattr(owner, "contains", None)
        if contains is not None:
            return bool(np.all(contains(p)))
    return True


# --------------------------------------------------------------------------- log


_TICK_FIELDS: dict[str, int] = {
    # name -> width (0 = scalar); -1: one column per arm joint, -2: per head joint
    "time_s": 0,
    "phase": 0,
    "estimate_m": 3,
    "filtered_m": 3,
    "true_target_m": 3,
    "goal_target_m": 3,
    "q_cmd_rad": -1,
    "q_meas_rad": -1,
    "goal_rad": -1,
    "head_rad": -2,
    "target_speed_m_s": 0,
    "control_s": 0,
    "control_cpu_s": 0,
    "estimate_s": 0,
}


class ReachLog:
    """Everything a run did, tick by tick (arrays filled in place, doubled when full).

    Per-tick arrays (first axis: ticks): ``time_s``, ``phase`` (:class:`Phase`
    codes), ``estimate_m`` (raw estimate, NaN when not seen or not estimated),
    ``filtered_m`` (filter output), ``true_target_m`` (NaN when unknown),
    ``goal_target_m`` (the target whose skill query gave the current goal),
    ``q_cmd_rad`` / ``q_meas_rad`` (commanded and measured arm joints), ``goal_rad``
    (the DMP's goal, NaN outside REACH), ``head_rad``, ``target_speed_m_s``,
    ``control_s`` (controller work in the tick, wall-clock, without the
    estimator and the robot's wait), ``control_cpu_s`` (the same in the thread's
    CPU time: without the time the OS gave to other processes) and
    ``estimate_s`` (the estimator's wall-clock time: images and vision).
    Hand positions and errors are computed from them by forward kinematics
    (:attr:`hand_m`, :meth:`hand_error_m`). ``events`` lists phase changes, goal
    changes and the stop reason as JSON-ready dicts.

    ``capacity`` is the number of rows allocated at first (at most
    :data:`LOG_MAX_INITIAL_ROWS`); recording past it doubles the arrays, so a
    run's memory follows its length, not its time limit.

    The joint columns follow the robot: ``q_cmd_rad``, ``q_meas_rad`` and
    ``goal_rad`` have :attr:`n_joints` columns (the kinematics' ``n_joints``),
    ``head_rad`` has :attr:`n_head` (the rows of ``head_limits``; 0 for an arm
    without a head). ``kinematics`` defaults to the HOAP-3 (4 and 2).
    """

    def __init__(
        self,
        capacity: int,
        rate_hz: float,
        kinematics: Any | None = None,
        *,
        n_joints: int | None = None,
        n_head: int | None = None,
    ) -> None:
        if (
            isinstance(capacity, bool)
            or not isinstance(capacity, int | np.integer)
            or not 1 <= capacity <= LOG_MAX_INITIAL_ROWS
        ):
            raise ReachError(
                f"a reach log's capacity must be an integer in [1, {LOG_MAX_INITIAL_ROWS}], "
                f"got {capacity!r}"
            )
        capacity = int(capacity)
        self.rate_hz = float(rate_hz)
        self.kinematics = kinematics if kinematics is not None else HOAP3()
        n_arm = arm_joint_count(self.kinematics) if n_joints is None else int(n_joints)
        n_h = head_joint_count(self.kinematics) if n_head is None else int(n_head)
        if n_arm < 1 or n_h < 0:
            raise ReachError(f"a reach log needs n_joints >= 1 and n_head >= 0, got {n_arm}, {n_h}")
        self.n_joints = n_arm
        self.n_head = n_h
        self._widths = {
            k: (n_arm if w == -1 else n_h if w == -2 else w) for k, w in _TICK_FIELDS.items()
        }
        self.n = 0
        self.events: list[dict[str, Any]] = []
        self.meta: dict[str, Any] = {}
        for name, w in _TICK_FIELDS.items():
            width = self._widths[name]
            shape = (capacity,) if w == 0 else (capacity, width)
            dtype = np.int8 if name == "phase" else float
            setattr(
                self,
                "_" + name,
                np.full(shape, np.nan) if dtype is float else np.zeros(shape, dtype),
            )

    @property
    def capacity(self) -> int:
        """Rows allocated (recorded rows: ``len(log)``)."""
        return int(self._time_s.shape[0])

    @property
    def nbytes(self) -> int:
        """Bytes held by the per-tick arrays."""
        return sum(int(self.__dict__["_" + name].nbytes) for name in _TICK_FIELDS)

    def __len__(self) -> int:
        return self.n

    def __getattr__(self, name: str) -> np.ndarray:
        if name in _TICK_FIELDS:
            return self.__dict__["_" + name][: self.__dict__["n"]]
        raise AttributeError(name)

    def _grow(self) -> None:
        """Double the arrays (geometric growth: amortised O(1) per row)."""
        for name in _TICK_FIELDS:
            arr = self.__dict__["_" + name]
            extra = np.full_like(arr, np.nan) if arr.dtype.kind == "f" else np.zeros_like(arr)
            self.__dict__["_" + name] = np.concatenate([arr, extra])

    # ---- derived
    @property
    def hand_m(self) -> np.ndarray:
        """Measured hand positions (n, 3), metres (forward kinematics of ``q_meas_rad``)."""
        q = self.q_meas_rad
        return self.kinematics.forward_kinematics(q) if len(q) else np.zeros((0, 3))

    @property
    def hand_cmd_m(self) -> np.ndarray:
        """Commanded hand positions (n, 3), metres."""
        q = self.q_cmd_rad
        return self.kinematics.forward_kinematics(q) if len(q) else np.zeros((0, 3))

    def hand_error_m(self, against: str = "true") -> np.ndarray:
        """Distance hand - target per tick (n,), metres; ``against`` is "true" or "filtered"."""
        ref = self.true_target_m if against == "true" else self.filtered_m
        return np.linalg.norm(self.hand_m - ref, axis=1)

    def phase_slice(self, phase: Phase) -> slice:
        """Ticks of the first contiguous run of ``phase`` (empty slice if never visited)."""
        idx = np.flatnonzero(self.phase == int(phase))
        if idx.size == 0:
            return slice(0, 0)
        end = idx[0]
        while end + 1 < self.n and self.phase[end + 1] == int(phase):
            end += 1
        return slice(int(idx[0]), int(end) + 1)

    def timing(self) -> TickTiming:
        """Statistics of the per-tick controller and estimator times."""
        return TickTiming.from_samples(self.control_s, self.estimate_s, self.control_cpu_s)

    # ---- persistence
    def _arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in _TICK_FIELDS}

    def _header(self) -> dict[str, Any]:
        return {
            "format": _LOG_MAGIC,
            "format_version": LOG_FORMAT_VERSION,
            "rate_hz": self.rate_hz,
            "n_joints": self.n_joints,
            "n_head": self.n_head,
            "phases": [p.name for p in Phase],
            "events": self.events,
            "meta": self.meta,
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Save as ``.npz`` (arrays + a JSON header) or ``.json`` (by the suffix); atomic."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".npz", ".json"):
            raise ReachError(f"a reach log is saved as .npz or .json, got {path.name!r}")
        if suffix == ".npz":
            header = np.array(json.dumps(self._header(), allow_nan=False))
            with atomic_write(path, "wb", error_cls=ReachError) as fh:
                np.savez_compressed(fh, header_json=header, **self._arrays())
        else:
            doc = self._header()
            doc["ticks"] = {k: _nan_to_none(v) for k, v in self._arrays().items()}
            atomic_write_text(path, json.dumps(doc, allow_nan=False), error_cls=ReachError)

    @classmethod
    def load(cls, path: str | os.PathLike[str], kinematics: Any | None = None) -> ReachLog:
        """Read a log written by :meth:`save` (``kinematics``: the arm's, default the HOAP-3).

        The joint columns are the file's (older files without ``n_joints`` /
        ``n_head`` in the header: 4 and 2, the HOAP-3's).
        """
        path = Path(path)
        try:
            if path.suffix.lower() == ".npz":
                z = load_npz(path, ReachError, "gpdmp reach log", required=("header_json",))
                header = json.loads(str(z["header_json"]))
                arrays = {k: z[k] for k in _TICK_FIELDS}
            else:
                doc = json.loads(path.read_text(encoding="utf-8"))
                header = doc
                widths = _header_widths(header)
                arrays = {
                    k: np.array(
                        [np.nan if v is None else v for v in _flat(doc["ticks"][k])], dtype=float
                    ).reshape(_shape(doc["ticks"][k], w, widths))
                    for k, w in _TICK_FIELDS.items()
                }
        except ReachError:
            raise
        except (KeyError, ValueError, OSError, TypeError, json.JSONDecodeError) as exc:
            raise ReachError(f"{path}: not a readable gpdmp reach log ({exc})") from exc
        if header.get("format") != _LOG_MAGIC:
            raise ReachError(f"{path}: not a gpdmp reach log")
        if int(header.get("format_version", 0)) > LOG_FORMAT_VERSION:
            raise ReachError(f"{path}: reach log format {header['format_version']} is newer")
        n = int(arrays["time_s"].shape[0])
        n_arm, n_h = _header_widths(header)
        for k, w in _TICK_FIELDS.items():
            want = _shape([None] * n, w, (n_arm, n_h))
            if arrays[k].shape != want:
                raise ReachError(
                    f"{path}: reach log column {k!r} has shape {arrays[k].shape}, expected {want}"
                )
        if kinematics is not None and arm_joint_count(kinematics) != n_arm:
            raise ReachError(
                f"{path}: the log has {n_arm} arm joints, the kinematics "
                f"{arm_joint_count(kinematics)}"
            )
        log = cls(max(n, 1), float(header["rate_hz"]), kinematics, n_joints=n_arm, n_head=n_h)
        for k, arr in arrays.items():
            log.__dict__["_" + k][:n] = arr.astype(log.__dict__["_" + k].dtype)
        log.n = n
        log.events = list(header.get("events", []))
        log.meta = dict(header.get("meta", {}))
        return log

    # ---- learning
    def to_demonstration(self, *, use: str = "measured", settle_tolerance_rad: float = 1e-4) -> Any:
        """The reach as a :class:`gpdmp.learning.database.Demonstration` (successful runs only).

        Parameters
        ----------
        use
            ``"measured"`` (the joint angles the robot read, as kinesthetic
            recording does) or ``"commanded"``.
        settle_tolerance_rad
            The convergence tail is cut: the movement ends at the last sample
            farther than this from the final posture (so the learned duration is
            the movement's, not the settling's).

        Returns
        -------
        Demonstration
            Joint angles from the start posture to the end of the reach at the
            control rate; ``endpoint`` is the hand at the end (forward kinematics,
            as the paper computed its endpoints) and ``camera_endpoint`` the
            filtered estimate of the object there (where the cameras saw it: the
            paper's bias-cancelling training query, Fig. 7).
        """
        from gpdmp.learning.database import Demonstration

        if use not in ("measured", "commanded"):
            raise ReachError(f"use must be 'measured' or 'commanded', got {use!r}")
        if not self.meta.get("success", False):
            raise ReachError(
                "only a successful reach can become a demonstration "
                f"(this run: {self.meta.get('reason', 'unfinished')})"
            )
        sl = self.phase_slice(Phase.REACH)
        if sl.stop - sl.start < 2 or sl.start < 1:
            raise ReachError("the log has no reach movement to convert")
        if use == "measured":  # what the arm read from the start of the reach to its end
            q = self.q_meas_rad[sl.start : min(sl.stop + 1, self.n)]
        else:  # the posture before the first command, then the commands
            q = self.q_cmd_rad[sl.start - 1 : sl.stop]
        moving = np.flatnonzero(np.max(np.abs(q - q[-1]), axis=1) > settle_tolerance_rad)
        end = max(int(moving[-1]) + 2, 2) if moving.size else 2
        q = q[: min(end, len(q))]
        endpoint = self.kinematics.forward_kinematics(q[-1])
        cam = self.filtered_m[sl.stop - 1]
        truth = self.true_target_m[sl.stop - 1]
        return Demonstration(
            q,
            rate_hz=self.rate_hz,
            joint_names=self.kinematics.joint_names,
            endpoint=endpoint,
            camera_endpoint=cam if np.all(np.isfinite(cam)) else None,
            metadata={
                "source": "reach",
                "joints": use,
                "final_error_mm": self.meta.get("final_error_mm"),
                "goal_changes": self.meta.get("goal_changes"),
                "true_target_m": truth.tolist() if np.all(np.isfinite(truth)) else None,
            },
        )


def _nan_to_none(a: np.ndarray) -> list[Any]:
    out = a.astype(float).tolist()

    def fix(v: Any) -> Any:
        if isinstance(v, list):
            return [fix(x) for x in v]
        return None if (isinstance(v, float) and not math.isfinite(v)) else v

    return fix(out)


def _flat(v: Any) -> list[Any]:
    if isinstance(v, list):
        return [x for item in v for x in _flat(item)]
    return [v]


def _header_widths(header: dict[str, Any]) -> tuple[int, int]:
    """(arm joints, head joints) of a log's header (files before they were recorded: 4, 2)."""
    try:
        n_arm, n_h = int(header.get("n_joints", 4)), int(header.get("n_head", 2))
    except (TypeError, ValueError) as exc:
        raise ReachError(f"the reach log's joint counts are not integers ({exc})") from exc
    if n_arm < 1 or n_h < 0:
        raise ReachError(f"the reach log's joint counts {n_arm}, {n_h} are not valid")
    return n_arm, n_h


def _shape(v: list[Any], width: int, widths: tuple[int, int] = (4, 2)) -> tuple[int, ...]:
    if width == 0:
        return (len(v),)
    return (len(v), widths[0] if width == -1 else widths[1] if width == -2 else width)


# --------------------------------------------------------------------------- outcome


@dataclass(frozen=True)
class TickTiming:
    """Per-tick times in seconds: the controller's own work and the estimator's (vision).

    ``control_*`` is wall-clock time excluding the estimator call and the
    robot's ``wait_tick`` (physics, sleeping); ``control_cpu_*`` the same work
    in thread CPU time (on a loaded machine the wall-clock tail includes time
    the OS gave to other processes); ``estimate_*`` is the estimator (image
    grabbing/rendering and vision) alone, over the ticks that called it.
    """

    ticks: int
    control_median_s: float
    control_p99_s: float
    control_max_s: float
    control_cpu_median_s: float
    control_cpu_p99_s: float
    control_cpu_max_s: float
    estimate_median_s: float
    estimate_p99_s: float
    estimate_max_s: float

    @classmethod
    def from_samples(
        cls, control_s: np.ndarray, estimate_s: np.ndarray, control_cpu_s: np.ndarray | None = None
    ) -> TickTiming:
        """Statistics (median, 99th percentile, max) of per-tick samples (NaN ignored)."""
        c = np.asarray(control_s, dtype=float)
        c = c[np.isfinite(c)]
        cpu = np.asarray(control_cpu_s if control_cpu_s is not None else [], dtype=float)
        cpu = cpu[np.isfinite(cpu)]
        e = np.asarray(estimate_s, dtype=float)
        e = e[np.isfinite(e) & (e > 0)]

        def stats(a: np.ndarray) -> tuple[float, float, float]:
            if a.size == 0:
                return (math.nan, math.nan, math.nan)
            return (float(np.median(a)), float(np.percentile(a, 99)), float(a.max()))

        return cls(int(c.size), *stats(c), *stats(cpu), *stats(e))

    def table(self) -> str:
        """A small text table in milliseconds."""

        def ms(v: float) -> str:
            return "    n/a" if not math.isfinite(v) else f"{v * 1e3:7.3f}"

        rows = [
            ("controller, wall clock", self.control_median_s, self.control_p99_s,
             self.control_max_s),
            ("controller, CPU time", self.control_cpu_median_s, self.control_cpu_p99_s,
             self.control_cpu_max_s),
            ("estimator (images + vision)", self.estimate_median_s, self.estimate_p99_s,
             self.estimate_max_s),
        ]  # fmt: skip
        lines = [f"per-tick timing over {self.ticks} ticks (ms)      median      p99      max"]
        lines += [f"  {name:32s} {ms(a)}  {ms(b)}  {ms(c)}" for name, a, b, c in rows]
        return "\n".join(lines)


@dataclass(frozen=True)
class ReachOutcome:
    """How a run ended.

    Attributes
    ----------
    success
        True when the arm reached, grasped and returned (phase DONE).
    phase
        The final phase (DONE or STOPPED).
    reason
        Human-readable reason ("done" on success).
    stop_kind
        One of :data:`STOP_KINDS` when stopped, else None.
    final_error_m
        Hand - true target distance at the end of the reach (metres), or None if the
        truth is unknown or the reach did not finish.
    final_error_to_estimate_m
        Hand - filtered estimate distance at the end of the reach, or None.
    target_m
        The last filtered estimate of the target (3,), or None.
    goal_changes
        How many times the DMP got a new goal during the reach.
    ticks
        Ticks run.
    timing
        Per-tick timing statistics.
    error
        The exception behind a ``"fault"`` or ``"safety"`` stop (the first
        one; a :class:`gpdmp.errors.SafetyViolation` for ``"safety"``), else None.
    """

    success: bool
    phase: Phase
    reason: str
    stop_kind: str | None
    final_error_m: float | None
    final_error_to_estimate_m: float | None
    target_m: tuple[float, float, float] | None
    goal_changes: int
    ticks: int
    timing: TickTiming = field(repr=False)
    error: BaseException | None = field(default=None, repr=False, compare=False)


# --------------------------------------------------------------------------- controller


class ReachController:
    """The paper's reaching behaviour as a 120 Hz state machine over any :class:`Robot`.

    Parameters
    ----------
    robot
        Any :class:`gpdmp.robot.hoap3.Robot` (its ``control_rate_hz`` sets dt). Unless
        it is a :class:`gpdmp.robot.safety.GuardedRobot` already, it is wrapped in one
        with the default :class:`gpdmp.robot.safety.SafetyLimits` (:attr:`robot` is the
        guard; pass your own ``GuardedRobot(robot, SafetyLimits(...))`` for other
        limits).
    skill
        Object with ``query(target_m)`` -> DMP (or an object with ``.dmp``), e.g.
        :class:`gpdmp.learning.skill.Skill`; workspace via ``contains`` when available.
    estimator
        A :class:`TargetEstimator`.
    config
        :class:`ReachConfig`.
    truth
        Optional ``truth(robot) -> position (3,)``: the true target for the log and
        the final error (default: the estimator's ``truth`` if it has one).

    Notes
    -----
    Goal changes (the paper's policy): on a new target only the DMP's attractor
    point changes: the skill is queried for the new target and only the predicted
    goal joint angles are used; the weights and duration of the movement that
    started are kept (changing them mid-flight would jump the forcing term), and
    the new goal reaches the DMP through its goal filter so that the acceleration
    stays continuous. The forcing term fades with the phase, so the movement keeps
    the demonstrated shape until the estimated duration and then converges like
    the critically damped system (Fig. 5).

    A new skill (e.g. from a learner that added demonstrations in another thread)
    is handed over with :meth:`swap_skill`: a single reference assignment, picked
    up at the next tick boundary; the controller never waits for the learner. If
    it arrives during REACH, the current target is queried again with it and the
    new goal goes through the goal filter.

    Faults: an exception in any phase (estimator, readings, images, skill,
    commands, the truth callable) and a command the guard refuses end in a
    braking stop (``stop_kind`` ``"fault"`` or ``"safety"``, the reason naming the
    exception and its message, :attr:`error` keeping it); the skill's answer is
    checked before it moves the arm (a goal, weights or duration that is not
    finite, a goal outside the safe range: ``"query_refused"``). The braking
    starts from the last command the robot accepted, so it needs no reading. If
    the robot keeps rejecting commands (or its ``wait_tick`` keeps failing) for
    ``max_command_failures`` ticks, the controller stops commanding and
    :meth:`run` returns.
    """

    def __init__(
        self,
        robot: Robot,
        skill: Any,
        estimator: TargetEstimator,
        config: ReachConfig | None = None,
        *,
        truth: Callable[[Robot], np.ndarray | None] | None = None,
    ) -> None:
        if not hasattr(skill, "query"):
            raise ReachError("skill must have a query(target_m) method (e.g. gpdmp.Skill)")
        if not hasattr(estimator, "estimate"):
            raise ReachError("estimator must have an estimate(robot) method")
        self.robot: GuardedRobot = guarded(robot)
        self.config = config or ReachConfig()
        self.estimator = estimator
        self._skill = skill
        self._next_skill = skill
        self._truth = truth if truth is not None else getattr(estimator, "truth", None)
        self._direction = getattr(estimator, "right_direction", None)
        self.kinematics = robot.kinematics
        self.dt = 1.0 / float(robot.control_rate_hz)
        self._check_skill(skill)
        #: Whether the robot has a moving head (head joints > 0); without one the
        #: controller skips SEARCH and SERVO and starts in ESTIMATE.
        self.has_head = int(self.robot.head_range_rad.shape[0]) > 0
        self._camera: HeadCamera | None = None
        if self.has_head and hasattr(self.kinematics, "camera_pose"):
            self._camera = HeadCamera(self.kinematics, "right")
        cfg = self.config
        self.filter = AlphaBetaFilter(
            cfg.filter_alpha,
            cfg.filter_beta,
            cfg.gate_m,
            cfg.gate_reset_count,
            static_speed_m_s=cfg.static_speed_m_s,
            static_gate_m=cfg.static_gate_m,
        )
        capacity = min(math.ceil(cfg.max_time_s * robot.control_rate_hz) + 2, LOG_INITIAL_ROWS)
        self.log = ReachLog(
            capacity,
            robot.control_rate_hz,
            self.kinematics,
            n_joints=self.robot.n_joints,
            n_head=int(self.robot.head_range_rad.shape[0]),
        )
        self.log.meta["config"] = cfg.to_dict()
        self.log.meta["has_head"] = self.has_head
        self.phase = Phase.SEARCH if self.has_head else Phase.ESTIMATE
        self.reason = ""
        self.stop_kind: str | None = None
        self.outcome: ReachOutcome | None = None
        #: The exception behind a fault or safety stop (the first one), else None.
        self.error: BaseException | None = None
        self._tick = 0
        self._now = float(robot.time_s)
        self._phase_start_s = self._now
        self._start_s = self._now
        self._last_seen_s = -math.inf
        self._last_estimate_tick = -(10**9)
        self._centred = 0
        self._fast = 0
        self._samples: list[np.ndarray] = []
        self._movement: _Movement | None = None
        self._goal_target = np.full(3, np.nan)
        self._goal_changes = 0
        self._q_start = self.robot.read_arm()
        self._q_cmd = self._q_start.copy()
        self._q_sent = self._q_start.copy()
        self._q_meas_prev = self._q_start.copy()
        self._nan_q = np.full_like(self._q_start, np.nan)
        self._nan_q.setflags(write=False)
        self._braking = False
        tau = cfg.brake_time_constant_s
        self._decay = math.exp(-self.dt / tau) if tau > 0 else 0.0
        self._failures = {"command_arm": 0, "wait_tick": 0}  # ticks in a row that raised
        self._gave_up = False
        self._head_cmd = self.robot.read_head()
        self._head_sent = self._head_cmd.copy()
        safe = self.robot.arm_range_rad
        self._arm_lo, self._arm_hi = safe[:, 0].copy(), safe[:, 1].copy()
        self._clip_noted = False
        self._nan_head = np.full_like(self._head_cmd, np.nan)
        self._nan_head.setflags(write=False)
        self._grasp_ticks = 0
        self._return_path: np.ndarray | None = None
        self._return_k = 0.0
        self._reach_end_q: np.ndarray | None = None
        self._reach_end_index = -1
        self._scan_dir = -1.0  # look right first: the right arm works there
        self._scan_row = 0
        self._estimate_now = np.full(3, np.nan)
        #: The duration factor and the hand deviation (m) of the last query (NaN: unknown).
        self._slow_factor = 1.0
        self._hand_std_m = math.nan

    # ------------------------------------------------------------------ public
    @property
    def skill(self) -> Any:
        """The skill in use (a swapped one becomes current at the next tick)."""
        return self._skill

    def swap_skill(self, skill: Any) -> None:
        """Hand over a new skill; it takes effect at the next tick boundary (thread-safe, non-blocking).

        Raises
        ------
        ReachError
            The skill has no ``query`` or was learned for other joints (see the class).
        """
        if not hasattr(skill, "query"):
            raise ReachError("skill must have a query(target_m) method")
        self._check_skill(skill)
        self._next_skill = skill  # one reference assignment: atomic under the GIL

    def _check_skill(self, skill: Any) -> None:
        """Refuse a skill learned for another arm: its joint count or joint names differ."""
        n = self.robot.n_joints
        names = tuple(str(x) for x in getattr(self.kinematics, "joint_names", ()) or ())
        layout = getattr(skill, "layout", None)
        skill_n = getattr(skill, "n_joints", None)
        if skill_n is None and layout is not None:
            skill_n = getattr(layout, "n_joints", None)
        skill_names = getattr(skill, "joint_names", None)
        if skill_names is not None:
            skill_names = tuple(str(x) for x in skill_names)
            if skill_n is None:
                skill_n = len(skill_names)
        if skill_n is not None and int(skill_n) != n:
            raise ReachError(
                f"the skill moves {int(skill_n)} joints {list(skill_names or ())}, "
                f"the robot has {n} joints {list(names)}"
            )
        generic = skill_names == tuple(f"joint_{j}" for j in range(n))  # names not recorded
        if skill_names is not None and names and not generic and skill_names != names:
            raise ReachError(
                f"the skill was learned for the joints {list(skill_names)}, "
                f"the robot has the joints {list(names)}"
            )

    @property
    def finished(self) -> bool:
        """True once DONE or STOPPED."""
        return self.phase in (Phase.DONE, Phase.STOPPED)

    def run(self, max_time_s: float | None = None) -> ReachOutcome:
        """Tick until DONE or STOPPED (calling ``robot.wait_tick()`` between ticks).

        A safe stop then brakes the arm to rest, and the held arm is logged for
        ``tail_ticks`` ticks. Faults do not raise: the returned outcome (also
        :attr:`outcome`) has ``stop_kind`` ``"fault"`` or ``"safety"``, the reason
        and the exception (:attr:`ReachOutcome.error`). A ``KeyboardInterrupt``
        brakes the arm to rest first (``stop_kind="interrupted"``) and is then
        raised again. The run ends after ``max_time_s`` of the robot's clock (or
        as many ticks, should the clock not advance).
        """
        limit = self.config.max_time_s if max_time_s is None else max_time_s
        if not (
            isinstance(limit, int | float) and math.isfinite(limit) and 0 < limit <= MAX_RUN_TIME_S
        ):
            raise ReachError(f"max_time_s must be in (0, {MAX_RUN_TIME_S:g}] s, got {limit!r}")
        limit = float(limit)
        tick_limit = self._tick + math.ceil(limit * self.robot.control_rate_hz - 1e-9) + 1
        interrupted: KeyboardInterrupt | None = None
        try:
            while not self.finished:
                try:
                    now = float(self.robot.time_s)
                except Exception as exc:
                    self._fault(exc)
                    break
                if now - self._start_s >= limit or self._tick >= tick_limit:
                    self._now = now
                    self._stop("timeout", f"run took longer than {limit:g} s")
                    break
                self.step()
                self._wait()
        except KeyboardInterrupt as exc:
            interrupted = exc
            if not self.finished:
                self._stop("interrupted", "interrupted (KeyboardInterrupt); braking to rest")
        # a safe stop brakes the arm to rest (bounded: the guard's braking always ends)
        for _ in range(2 * self.robot.stopping_ticks_bound(self._decay)):
            if not self._braking or self._gave_up:
                break
            self.step()
            self._wait()
        for _ in range(self.config.tail_ticks):  # log the held arm for a moment
            if self._gave_up:
                break
            self.step()
            self._wait()
        self.outcome = self._make_outcome()
        if interrupted is not None:
            raise interrupted
        return self.outcome

    def _wait(self) -> None:
        """``robot.wait_tick()``; a failure is a fault, too many in a row end the commanding."""
        try:
            self.robot.wait_tick()
        except Exception as exc:
            self._fault(exc)
            self._failed("wait_tick")
        else:
            self._failures["wait_tick"] = 0

    def _failed(self, what: str) -> None:
        self._failures[what] += 1
        count = self._failures[what]
        if count >= self.config.max_command_failures and not self._gave_up:
            self._gave_up = True
            note = f"the robot's {what} failed {count} ticks in a row; stopped commanding it"
            self.log.events.append(
                {"tick": self._tick, "time_s": self._now, "event": "gave_up", "note": note}
            )
            self.reason = f"{self.reason}; {note}" if self.reason else note

    def _fault(self, exc: BaseException, kind: str = "fault") -> None:
        """An exception during a tick: log it; the first one stops the run (braking)."""
        text = f"{type(exc).__name__}: {exc}"
        self.log.events.append(
            {"tick": self._tick, "time_s": self._now, "event": kind, "error": text}
        )
        if self.finished:
            return
        self.error = exc
        if kind == "safety":
            reason = f"{exc}; braking to a stop"
        else:
            reason = f"{type(exc).__name__} during {self.phase.name}: {exc}; braking to a stop"
        self._stop(kind, reason)

    def step(self) -> Phase:
        """One control tick: estimate, decide, command the head and the arm. No waiting.

        Never raises for a fault of the robot, the estimator or the skill: the
        tick then ends in (or continues) the braking stop (see the class notes).
        """
        t_begin = time.perf_counter()
        c_begin = time.thread_time()
        robot = self.robot
        phase_at_start = self.phase
        q_meas, head = self._nan_q, self._nan_head
        est_time = est_cpu = 0.0
        self._estimate_now[:] = np.nan
        try:
            self._now = float(robot.time_s)
        except Exception as exc:
            self._now += self.dt
            self._fault(exc)
        now = self._now
        try:
            skill = self._next_skill
            if skill is not self._skill:
                self._skill = skill
                self._on_skill_swap()
            q_meas = robot.read_arm()
            head = robot.read_head()

            # ---- estimate (timed separately: images and vision)
            seen = False
            cfg = self.config
            # the eyes work until the hand has the object (no vision while grasping, returning)
            if self.phase <= Phase.REACH and (
                self._tick - self._last_estimate_tick >= cfg.estimate_every_ticks
            ):
                self._last_estimate_tick = self._tick
                t0, c0 = time.perf_counter(), time.thread_time()
                try:
                    z = self.estimator.estimate(robot)
                finally:
                    est_time, est_cpu = time.perf_counter() - t0, time.thread_time() - c0
                if z is not None:
                    z = np.asarray(z, dtype=float)
                    if z.shape == (3,) and np.all(np.isfinite(z)):
                        seen = True
                        self._estimate_now[:] = z
                        self._last_seen_s = now
                        if self.filter.update(z, now):
                            self._check_speed()
            if self.phase == Phase.STOPPED:  # (also a too-fast stop from _check_speed just now)
                pass
            elif self.phase == Phase.SEARCH:
                self._do_search(seen, head, now)
            elif self.phase == Phase.SERVO:
                self._do_servo(seen, head, now)
            elif self.phase == Phase.ESTIMATE:
                self._do_estimate(seen, head, now)
            elif self.phase == Phase.CHECK:
                self._do_check(q_meas)
            elif self.phase == Phase.REACH:
                self._do_reach(seen, head, now, q_meas)
            elif self.phase == Phase.GRASP:
                self._do_grasp()
            elif self.phase == Phase.RETURN:
                self._do_return()
        except Exception as exc:
            self._fault(exc)
        # DONE: hold; STOPPED: brake to rest from the last accepted command, then hold
        if self.phase == Phase.STOPPED:
            self._brake()
        self._send()
        self._q_meas_prev = q_meas
        truth_time, truth_cpu = self._record(phase_at_start, now, q_meas, head, est_time)
        # the controller's own work: everything but the estimator and the truth look-up
        d = self.log.__dict__
        d["_control_s"][self.log.n - 1] = time.perf_counter() - t_begin - est_time - truth_time
        d["_control_cpu_s"][self.log.n - 1] = time.thread_time() - c_begin - est_cpu - truth_cpu
        self._tick += 1
        if self.finished and self.outcome is None:
            self.outcome = self._make_outcome()
        return self.phase

    def _send(self) -> None:
        """Command the arm and the head through the guard; never raises.

        A refused arm command stops the run (``safety``) and is replaced, in the
        same tick, by the braking command; so is one the robot raised on
        (``fault``). If that fails too, the tick counts as failed and the robot
        keeps its last accepted command.
        """
        robot = self.robot
        if not self._gave_up:
            sent = False
            for attempt in (0, 1):
                try:
                    robot.command_arm(self._q_cmd)
                    sent = True
                    break
                except Exception as exc:
                    self._fault(exc, "safety" if isinstance(exc, SafetyViolation) else "fault")
                if attempt == 0:  # brake instead, in this tick
                    try:
                        self._q_cmd = robot.brake_command(self._decay)
                    except Exception as exc:
                        self._fault(exc)
                        break
            if sent:
                self._q_sent = self._q_cmd
                self._failures["command_arm"] = 0
                if self.phase == Phase.STOPPED:
                    self._braking = not self._at_rest()
            else:  # the robot keeps its last accepted command
                self._q_cmd = self._q_sent
                self._failed("command_arm")
        try:
            robot.command_head(self._head_cmd)
            self._head_sent = self._head_cmd
        except Exception as exc:
            self._fault(exc, "safety" if isinstance(exc, SafetyViolation) else "fault")
            self._head_cmd = self._head_sent

    # ------------------------------------------------------------------ phases
    def _set_phase(self, phase: Phase, **info: Any) -> None:
        self.phase = phase
        self._phase_start_s = self._now
        self.log.events.append(
            {"tick": self._tick, "time_s": self._now, "phase": phase.name, **info}
        )

    def _stop(self, kind: str, reason: str) -> None:
        """Safe stop: brake the arm to rest and hold it there, keep the head."""
        self._braking = not self._at_rest()
        self.stop_kind = kind
        self.reason = reason
        self._set_phase(Phase.STOPPED, kind=kind, reason=reason)

    def _at_rest(self) -> bool:
        """Whether the arm command in effect holds still (False if the robot cannot tell)."""
        try:
            return self.robot.at_rest
        except Exception:  # its clock failed: keep braking (the braking loop is bounded)
            return False

    def _brake(self) -> None:
        """One tick of the safe stop: the guard's braking command (exponential decay of the
        commanded velocity, capped by the acceleration limit and the room to the limits)."""
        try:
            self._q_cmd = self.robot.brake_command(self._decay)
        except Exception as exc:
            self._fault(exc)
            self._q_cmd = self._q_sent

    def _lost_for(self, now: float) -> float:
        return now - self._last_seen_s

    def _check_speed(self) -> None:
        cfg = self.config
        if self.phase not in (Phase.ESTIMATE, Phase.CHECK, Phase.REACH):
            self._fast = 0
            return
        speed = self.filter.speed_m_s
        if speed > cfg.max_target_speed_m_s:
            self._fast += 1
            if self._fast >= cfg.speed_ticks:
                self._stop(
                    "target_too_fast",
                    f"target moving at {speed:.2f} m/s, above the limit "
                    f"{cfg.max_target_speed_m_s:.2f} m/s",
                )
        else:
            self._fast = 0

    def _servo_head(self, head: np.ndarray, target: np.ndarray) -> float:
        """Eqs. 12-13 on this tick's observation; returns the angle off the optical axis.

        Without a head: nothing to servo (0.0)."""
        if not self.has_head:
            return 0.0
        cfg = self.config
        xy = self._direction(self.robot) if self._direction is not None else None
        if xy is None:  # no image direction: project the estimate into the right camera
            if self._camera is None:
                return 0.0
            new, off = self._camera.servo(head, target, cfg.k_pitch, cfg.k_yaw, self._head_cmd)
        else:
            x, y = float(xy[0]), float(xy[1])
            off = math.atan(math.hypot(x, y))
            lim = self.robot.head_range_rad
            new = np.clip(
                np.array([self._head_cmd[0] - x * cfg.k_yaw, self._head_cmd[1] - y * cfg.k_pitch]),
                lim[:, 0],
                lim[:, 1],
            )
        self._head_cmd = self._limit_head(self._head_cmd, new)
        return off

    def _limit_head(self, head: np.ndarray, new: np.ndarray) -> np.ndarray:
        step = self.config.max_head_speed_rad_s * self.dt
        return head + np.clip(new - head, -step, step)

    def _do_search(self, seen: bool, head: np.ndarray, now: float) -> None:
        cfg = self.config
        if seen:
            self._centred = 0
            self._set_phase(Phase.SERVO)
            self._servo_head(head, self.filter.position)
            return
        if now - self._phase_start_s > cfg.search_timeout_s:
            self._stop("not_found", f"target not found within {cfg.search_timeout_s:g} s of search")
            return
        lim = self.robot.head_range_rad
        tilt = float(
            np.clip(
                cfg.search_tilts_rad[self._scan_row % len(cfg.search_tilts_rad)],
                lim[1, 0],
                lim[1, 1],
            )
        )
        pan = float(self._head_cmd[0]) + self._scan_dir * cfg.search_speed_rad_s * self.dt
        if pan >= lim[0, 1] or pan <= lim[0, 0]:
            pan = float(np.clip(pan, lim[0, 0], lim[0, 1]))
            self._scan_dir = -self._scan_dir
            self._scan_row += 1
        self._head_cmd = self._limit_head(self._head_cmd, np.array([pan, tilt]))

    def _do_servo(self, seen: bool, head: np.ndarray, now: float) -> None:
        cfg = self.config
        if self._lost_for(now) > cfg.lost_timeout_s:
            self.filter.initialized = False
            self._set_phase(Phase.SEARCH, note="target lost while servoing")
            return
        if not seen:
            return
        previous = self._head_cmd.copy()
        off = self._servo_head(head, self.filter.position)
        # centred, or as centred as the head's range allows (the command no longer moves it)
        still = float(np.max(np.abs(self._head_cmd - previous))) < 1e-3
        self._centred = self._centred + 1 if (off < cfg.centre_tolerance_rad or still) else 0
        if self._centred >= cfg.centre_ticks or now - self._phase_start_s > cfg.servo_timeout_s:
            self._samples.clear()
            self._set_phase(Phase.ESTIMATE)

    def _do_estimate(self, seen: bool, head: np.ndarray, now: float) -> None:
        cfg = self.config
        if self._lost_for(now) > cfg.lost_timeout_s:
            if self.has_head:
                self.filter.initialized = False
                self._set_phase(Phase.SEARCH, note="target lost while estimating")
                return
            # no head to search with: keep looking with the fixed cameras
            if self.filter.initialized:
                self.filter.initialized = False
                self._samples.clear()
                self.log.events.append(
                    {"tick": self._tick, "time_s": now, "event": "target lost while estimating"}
                )
            if now - max(self._phase_start_s, self._last_seen_s) > cfg.search_timeout_s:
                self._stop(
                    "not_found",
                    f"target not seen by the cameras within {cfg.search_timeout_s:g} s",
                )
            return
        if not seen:
            return
        self._samples.append(self._estimate_now.copy())
        self._servo_head(head, self.filter.position)
        if len(self._samples) >= cfg.estimate_count:
            self._set_phase(Phase.CHECK, target_m=self.filter.best.tolist())

    def _query(self, target: np.ndarray) -> Any | None:
        """Ask the skill for a DMP; on refusal stop safely and return None."""
        if not _in_workspace(self._skill, target):
            self._stop(
                "outside_workspace",
                "target at ({:.3f}, {:.3f}, {:.3f}) m is outside the workspace".format(*target),
            )
            return None
        try:
            answer = self._skill.query(target)
            dmp = _dmp_of(answer)
        except OutsideWorkspaceError as exc:
            self._stop("outside_workspace", f"target outside the workspace: {exc}")
            return None
        except UncertainQueryError as exc:
            self._stop("query_refused", f"skill refused the target: {exc}")
            return None
        except GpdmpError as exc:
            self._stop("query_refused", f"skill query failed: {exc}")
            return None
        problem = self._movement_problem(dmp)
        if problem is not None:
            self._stop("query_refused", f"skill answer refused: {problem}")
            return None
        self._slow_factor, self._hand_std_m = 1.0, math.nan
        cfg = self.config
        if cfg.slow_std_m is None and cfg.refuse_std_m is None:
            return dmp
        std = getattr(answer, "goal_std_rad", None)
        if std is None:
            if cfg.refuse_std_m is not None:
                self._stop(
                    "query_refused",
                    "the skill's answer gives no goal deviation (goal_std_rad), so its "
                    f"hand deviation cannot be checked against refuse_std_m "
                    f"({cfg.refuse_std_m * 1000:.1f} mm)",
                )
                return None
            return dmp
        try:
            sigma = float(hand_std_m(self.kinematics, _goal_of(dmp), std))
        except GpdmpError as exc:
            self._stop("query_refused", f"the answer's deviation cannot be used: {exc}")
            return None
        self._hand_std_m = sigma
        if cfg.refuse_std_m is not None and not sigma <= cfg.refuse_std_m:
            self._stop(
                "query_refused",
                f"target ({target[0]:.3f}, {target[1]:.3f}, {target[2]:.3f}) m is too uncertain: "
                f"the hand deviation is {sigma * 1000:.1f} mm, above refuse_std_m "
                f"{cfg.refuse_std_m * 1000:.1f} mm",
            )
            return None
        self._slow_factor = slow_factor(sigma, cfg)
        return dmp

    def _movement_problem(self, dmp: Any) -> str | None:
        """What is wrong with a skill's DMP (None: nothing): checked before it moves the arm.

        The goal must be one finite angle per joint, the weights (when it has them)
        finite, the duration finite, positive and within the run's time limit. A
        goal beyond a joint limit is allowed: the command is held at the limit
        (see :meth:`_do_reach`).
        """
        goal = np.asarray(dmp.goal, dtype=float)
        n = self.robot.n_joints
        if goal.shape != (n,):
            return f"the goal has shape {goal.shape}, expected ({n},)"
        if not np.all(np.isfinite(goal)):
            return f"the goal is not finite: {goal.tolist()}"
        weights = getattr(dmp, "weights", None)
        if weights is not None and not np.all(np.isfinite(np.asarray(weights, dtype=float))):
            return "the forcing-term weights are not finite"
        duration = getattr(dmp, "duration", None)
        if duration is not None:
            duration = float(duration)
            if not (math.isfinite(duration) and 0 < duration <= self.config.max_time_s):
                return (
                    f"the duration {duration!r} s is not in (0, {self.config.max_time_s:g}] s "
                    "(the run's time limit)"
                )
        return None

    def _do_check(self, q_meas: np.ndarray) -> None:
        target = self.filter.best.copy()
        dmp = self._query(target)
        if dmp is None:
            return
        problem = None
        if self._slow_factor != 1.0:
            slowed = float(dmp.duration) * self._slow_factor
            if not slowed <= self.config.max_time_s:
                problem = (
                    f"the slowed duration {slowed:.2f} s is above the run's time limit "
                    f"{self.config.max_time_s:g} s"
                )
        if problem is not None:
            self._stop("query_refused", f"skill answer refused: {problem}")
            return
        self._movement = _Movement(dmp, self._q_cmd, self.dt, self.config, self._slow_factor)
        self._goal_target[:] = target
        info: dict[str, Any] = {}
        if math.isfinite(self._hand_std_m):
            info = {"hand_std_m": self._hand_std_m, "slow_factor": self._slow_factor}
        self._set_phase(
            Phase.REACH,
            target_m=target.tolist(),
            goal_rad=_goal_of(dmp).tolist(),
            duration_s=self._movement.duration_s,
            **info,
        )

    def _new_goal(self, target: np.ndarray, why: str) -> None:
        dmp = self._query(target)
        if dmp is None or self._movement is None:
            return
        goal = _goal_of(dmp)
        self._movement.set_goal(goal)
        self._goal_target[:] = target
        self._goal_changes += 1
        self.log.events.append(
            {
                "tick": self._tick,
                "time_s": self._now,
                "event": why,
                "target_m": target.tolist(),
                "goal_rad": goal.tolist(),
            }
        )

    def _on_skill_swap(self) -> None:
        self.log.events.append({"tick": self._tick, "time_s": self._now, "event": "skill_swap"})
        if self.phase == Phase.REACH and self._movement is not None:
            self._new_goal(self._goal_target.copy(), "goal_change_new_skill")

    def _do_reach(self, seen: bool, head: np.ndarray, now: float, q_meas: np.ndarray) -> None:
        cfg = self.config
        mv = self._movement
        assert mv is not None
        if self._lost_for(now) > cfg.lost_timeout_s:
            self._stop(
                "target_lost",
                f"target not seen for {self._lost_for(now):.2f} s "
                f"(limit {cfg.lost_timeout_s:g} s); holding the arm",
            )
            return
        if seen:
            self._servo_head(head, self.filter.position)
            d = self.filter.best - self._goal_target
            if math.sqrt(float(d @ d)) > cfg.goal_update_threshold_m:
                self._new_goal(self.filter.best.copy(), "goal_change")
                if self.phase != Phase.REACH:
                    return
        plan = np.asarray(mv.step(q_meas), dtype=float)
        # a plan beyond a joint limit is held at the limit (as the robots always clipped);
        # the guard checks that this stays within the velocity and acceleration limits
        self._q_cmd = np.clip(plan, self._arm_lo, self._arm_hi)
        if not self._clip_noted and np.any(np.isfinite(plan) & (self._q_cmd != plan)):
            self._clip_noted = True
            j = int(np.argmax(np.abs(self._q_cmd - plan)))
            self.log.events.append(
                {
                    "tick": self._tick,
                    "time_s": self._now,
                    "event": "held_at_joint_limit",
                    "joint": self.kinematics.joint_names[j],
                    "planned_rad": float(plan[j]),
                    "commanded_rad": float(self._q_cmd[j]),
                }
            )
        t = mv.t_s
        if t >= mv.duration_s:
            err = np.max(np.abs(plan - mv.target_goal))
            speed = np.max(np.abs(mv.velocity))
            # the measured arm has come to rest too (a lagging arm is waited for)
            arm_speed = np.max(np.abs(q_meas - self._q_meas_prev)) / self.dt
            d = self.filter.best - self._goal_target
            settled_target = math.sqrt(float(d @ d)) <= cfg.goal_update_threshold_m
            if (
                err < cfg.converge_tolerance_rad
                and speed < cfg.converge_speed_rad_s
                and arm_speed < cfg.converge_speed_rad_s
                and settled_target
            ):
                self._reach_end_q = self._q_cmd.copy()
                self._reach_end_index = self._tick
                self.robot.set_hand(True)
                self._grasp_ticks = 0
                self._set_phase(Phase.GRASP)
            elif t > cfg.max_reach_factor * mv.duration_s:
                self._stop(
                    "not_converged",
                    f"reach did not converge within "
                    f"{cfg.max_reach_factor:g} x its duration; holding the arm",
                )

    def _do_grasp(self) -> None:
        self._grasp_ticks += 1
        if self._grasp_ticks >= self.config.grasp_ticks:
            sl = self.log.phase_slice(Phase.REACH)
            path = self.log.q_cmd_rad[sl]
            # trim the settling tail: samples that no longer move
            moving = np.flatnonzero(np.max(np.abs(path - path[-1]), axis=1) > 1e-4)
            last = int(moving[-1]) + 1 if moving.size else 0
            rev = np.vstack([path[: last + 1][::-1], self._q_start[None, :]])
            self._return_path = rev
            self._return_k = 0.0
            self._set_phase(Phase.RETURN, samples=int(rev.shape[0]))

    def _do_return(self) -> None:
        path = self._return_path
        assert path is not None
        self._return_k += 1.0 / self.config.return_ticks_factor
        k = self._return_k
        if k >= path.shape[0] - 1:
            self._q_cmd = path[-1].copy()
            self._set_phase(Phase.DONE)
            self.reason = "done"
            return
        i = int(k)
        s = k - i
        self._q_cmd = path[i] + s * (path[i + 1] - path[i])

    # ------------------------------------------------------------------ bookkeeping
    def _record(
        self, phase: Phase, now: float, q_meas: np.ndarray, head: np.ndarray, est: float
    ) -> tuple[float, float]:
        """Log this tick; return the (wall, CPU) time spent looking up the true target."""
        log = self.log
        i = log.n
        if i >= log.capacity:
            log._grow()
        d = log.__dict__
        d["_time_s"][i] = now
        d["_phase"][i] = int(phase)
        d["_estimate_m"][i] = self._estimate_now
        if self.filter.initialized:
            d["_filtered_m"][i] = self.filter.best
        truth_time = truth_cpu = 0.0
        if self._truth is not None:
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                truth = self._truth(self.robot)
                if truth is not None:
                    d["_true_target_m"][i] = truth
            except Exception as exc:  # the next tick brakes
                self._fault(exc)
            truth_time, truth_cpu = time.perf_counter() - t0, time.thread_time() - c0
        d["_goal_target_m"][i] = self._goal_target
        d["_q_cmd_rad"][i] = self._q_cmd
        d["_q_meas_rad"][i] = q_meas
        if self._movement is not None and phase == Phase.REACH:
            d["_goal_rad"][i] = self._movement.goal
        d["_head_rad"][i] = head
        d["_target_speed_m_s"][i] = self.filter.speed_m_s
        d["_estimate_s"][i] = est
        log.n = i + 1
        return truth_time, truth_cpu

    def _make_outcome(self) -> ReachOutcome:
        log = self.log
        err_true = err_est = None
        target = None
        if self.filter.initialized:
            target = tuple(float(v) for v in self.filter.best)
        if self._reach_end_q is not None:
            i = self._reach_end_index
            hand = self.kinematics.forward_kinematics(log.q_meas_rad[i])
            hand_next = None
            if i + 1 < log.n:  # the measured posture after the last reach command
                hand_next = self.kinematics.forward_kinematics(log.q_meas_rad[i + 1])
            hand = hand if hand_next is None else hand_next
            truth = log.true_target_m[i]
            if np.all(np.isfinite(truth)):
                err_true = float(np.linalg.norm(hand - truth))
            est = log.filtered_m[i]
            if np.all(np.isfinite(est)):
                err_est = float(np.linalg.norm(hand - est))
        success = self.phase == Phase.DONE
        reason = "done" if success else self.reason
        log.meta.update(
            success=success,
            reason=reason,
            stop_kind=self.stop_kind,
            final_error_mm=None if err_true is None else err_true * 1e3,
            final_error_to_estimate_mm=None if err_est is None else err_est * 1e3,
            goal_changes=self._goal_changes,
        )
        if self.error is not None:
            log.meta["error"] = f"{type(self.error).__name__}: {self.error}"
        return ReachOutcome(
            success=success,
            phase=self.phase,
            reason=reason,
            stop_kind=self.stop_kind,
            final_error_m=err_true,
            final_error_to_estimate_m=err_est,
            target_m=target,  # type: ignore[arg-type]
            goal_changes=self._goal_changes,
            ticks=log.n,
            timing=log.timing(),
            error=self.error,
        )
