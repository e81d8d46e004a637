"""The reaching controller's settings (:class:`ReachConfig`) and their validation."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from gpdmp.errors import ReachError

__all__ = ["MAX_RUN_TIME_S", "ReachConfig"]

#: The longest run :class:`ReachConfig` accepts (``max_time_s``), seconds.
MAX_RUN_TIME_S = 3600.0

#: Settings that are counts (positive integers).
_COUNTS = (
    "estimate_every_ticks",
    "centre_ticks",
    "estimate_count",
    "gate_reset_count",
    "speed_ticks",
    "grasp_ticks",
    "max_command_failures",
)
#: Settings that are positive, finite numbers.
_POSITIVE = (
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
#: Gains in (0, 1].
_GAINS = ("k_pitch", "k_yaw", "filter_alpha", "filter_beta")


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
        _check_uncertainty(self)
        _check_choices(self)
        _check_counts(self)
        _check_numbers(self)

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


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


def _check_uncertainty(cfg: ReachConfig) -> None:
    """``slow_std_m`` / ``refuse_std_m`` (None or positive, ordered), ``slow_gain``, ``max_slow_factor``."""
    for name in ("slow_std_m", "refuse_std_m"):
        value = getattr(cfg, name)
        if value is not None and not (
            isinstance(value, int | float)
            and not isinstance(value, bool)
            and math.isfinite(value)
            and value > 0
        ):
            raise ReachError(f"{name} must be None or a positive number of metres, got {value!r}")
    if (
        cfg.slow_std_m is not None
        and cfg.refuse_std_m is not None
        and not cfg.slow_std_m < cfg.refuse_std_m
    ):
        raise ReachError(
            f"slow_std_m ({cfg.slow_std_m!r} m) must be below refuse_std_m ({cfg.refuse_std_m!r} m)"
        )
    if not (_is_number(cfg.slow_gain) and cfg.slow_gain >= 0):
        raise ReachError(f"slow_gain must be >= 0 and finite, got {cfg.slow_gain!r}")
    if not (_is_number(cfg.max_slow_factor) and cfg.max_slow_factor >= 1):
        raise ReachError(f"max_slow_factor must be >= 1 and finite, got {cfg.max_slow_factor!r}")


def _check_choices(cfg: ReachConfig) -> None:
    """The integrator and the goal filter are known names."""
    if cfg.integrator not in ("euler", "rk4", "exact", "dmp"):
        raise ReachError(
            f"integrator must be 'euler', 'rk4', 'exact' or 'dmp', got {cfg.integrator!r}"
        )
    if cfg.goal_filter not in ("none", "first", "second"):
        raise ReachError(
            f"goal_filter must be 'none', 'first' or 'second', got {cfg.goal_filter!r}"
        )


def _check_counts(cfg: ReachConfig) -> None:
    """Counts are positive integers; ``tail_ticks`` may be 0."""
    for name in _COUNTS:
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ReachError(f"{name} must be a positive integer, got {value!r}")
    tail = cfg.tail_ticks
    if isinstance(tail, bool) or not isinstance(tail, int | np.integer) or tail < 0:
        raise ReachError(f"tail_ticks must be a non-negative integer, got {tail!r}")


def _check_numbers(cfg: ReachConfig) -> None:
    """Times, speeds, tolerances and gains are finite and in range; the run is at most an hour."""
    for name in ("brake_time_constant_s", "phase_stop"):
        value = getattr(cfg, name)
        if not (_is_number(value) and value >= 0):
            raise ReachError(f"{name} must be >= 0 and finite, got {value!r}")
    for name in _POSITIVE:
        value = getattr(cfg, name)
        if not (_is_number(value) and value > 0):
            raise ReachError(f"{name} must be positive and finite, got {value!r}")
    for name in _GAINS:
        value = getattr(cfg, name)
        if not (isinstance(value, int | float) and 0 < value <= 1):
            raise ReachError(f"{name} must be in (0, 1], got {value!r}")
    if cfg.max_time_s > MAX_RUN_TIME_S:
        raise ReachError(
            f"max_time_s must be at most {MAX_RUN_TIME_S:g} s (one hour), got {cfg.max_time_s!r}"
        )
    if not cfg.search_tilts_rad:
        raise ReachError("search_tilts_rad must have at least one tilt")
