"""The safety envelope between every controller and every robot: :class:`GuardedRobot`.

A :class:`GuardedRobot` wraps any :class:`gpdmp.robot.hoap3.Robot` and checks every
command before the robot sees it. An arm command must be

* a finite array of ``n`` joint angles, ``n`` being the number of rows of the
  kinematics' ``joint_limits_rad`` (``(n, 2)``, any ``n``; ``joint_limits`` for a
  model without it);
* inside the joint ranges shrunk by a margin (:attr:`SafetyLimits.margin_rad`);
* within the per-joint velocity and acceleration limits, the velocity and
  acceleration being finite differences of the commands at the control period;
* *stoppable*: from the commanded posture and velocity, braking at the
  acceleration limit must come to rest inside the range. This is what makes a
  stop always possible: every accepted command leaves the arm in a state from
  which :meth:`GuardedRobot.brake_command` can brake it to rest with commands
  that the guard itself accepts.

A head command must be finite, of the head's shape, inside the head ranges and
within the head velocity limit. A kinematics without ``head_limits`` means a
robot without a head: the head has 0 joints, its only valid reading and command
are empty arrays ``(0,)``. A command that fails is **not sent**: the guard
raises a :class:`gpdmp.errors.SafetyViolation` naming the joint, the value and
the limit, and keeps it in :attr:`GuardedRobot.violations`. The caller (the
:class:`gpdmp.reach.controller.ReachController` does this) then brakes with
:meth:`GuardedRobot.brake_command`.

Ticks are told apart by the robot's clock (``time_s``, one control period per
tick): several commands in one tick replace each other (each is checked
against the state at the start of the tick); a tick without a command means the
robot held its last target, so the next command starts from rest there; a clock
that goes back (a simulator reset) starts the guard afresh from the measured arm.

Readings are checked too: :meth:`GuardedRobot.read_arm` and
:meth:`GuardedRobot.read_head` raise :class:`gpdmp.errors.RobotError` on a
reading that is not finite or has the wrong shape.

Examples
--------
>>> import numpy as np
>>> from gpdmp.robot.hoap3 import KinematicRobot
>>> from gpdmp.robot.safety import GuardedRobot
>>> robot = GuardedRobot(KinematicRobot())
>>> q = robot.read_arm()
>>> robot.command_arm(q + 0.001)                 # 0.12 rad/s from rest: accepted
>>> try:
...     robot.command_arm(q + [0.5, 0.0, 0.0, 0.0])   # 60 rad/s in one tick: refused
... except Exception as exc:
...     print(type(exc).__name__, exc.check, exc.joint)
SafetyViolation velocity shoulder_pitch
>>> robot.violations[-1].limit
6.0
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.errors import RobotError, SafetyViolation

__all__ = [
    "DEFAULT_MAX_ACCELERATION_RAD_S2",
    "DEFAULT_MAX_HEAD_VELOCITY_RAD_S",
    "DEFAULT_MAX_VELOCITY_RAD_S",
    "GuardedRobot",
    "SafetyLimits",
    "guarded",
]

#: Default joint speed limit (rad/s) when the kinematics has no ``velocity_limits_rad_s``.
#: The fastest command of the HOAP-3 reaches (tests and the experiment, the return
#: included) is 2.64 rad/s (shoulder pitch); 6 rad/s leaves a factor 2.3.
DEFAULT_MAX_VELOCITY_RAD_S = 6.0
#: Default joint acceleration limit (rad/s^2) when the kinematics has no
#: ``acceleration_limits_rad_s2``. Free movements of the HOAP-3 reaches command at
#: most 12.6 rad/s^2 with the goal filter and 19.4 rad/s^2 with ``goal_filter="none"``;
#: the hardest is one experiment reach whose goal lies beyond the elbow's range: the
#: command, held at the limit, stops there from 0.6 rad/s in one tick (72.4 rad/s^2).
#: 120 rad/s^2 (a joint may stop from 1 rad/s in one tick at 120 Hz) leaves a factor
#: 1.66 over that. The default safe stop (exponential braking, 30 ms) decelerates at
#: 29 x the speed (77 rad/s^2 at the fastest commanded 2.64 rad/s).
DEFAULT_MAX_ACCELERATION_RAD_S2 = 120.0
#: Default head speed limit (rad/s); the controller servos the head at most at 3 rad/s.
DEFAULT_MAX_HEAD_VELOCITY_RAD_S = 6.0

_POS_TOL_RAD = 1e-9  # round-off allowance of the position checks
_VEL_TOL = 1e-9  # relative and absolute (rad/s) allowance of the velocity check
_ACC_TOL = (
    1e-6  # absolute allowance of the acceleration check (rad/s^2), round-off of 2nd differences
)


def _per_joint(value: Any, n: int, what: str, *, positive: bool = True) -> np.ndarray:
    """A scalar or a length-n sequence as a float array (n,), finite and positive (or >= 0)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise RobotError(f"{what} must be a number or {n} numbers, got {value!r}") from exc
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise RobotError(f"{what} must be a number or {n} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise RobotError(f"{what} must be finite, got {arr.tolist()}")
    if positive and np.any(arr <= 0):
        raise RobotError(f"{what} must be positive, got {arr.tolist()}")
    if not positive and np.any(arr < 0):
        raise RobotError(f"{what} must be >= 0, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class SafetyLimits:
    """The limits a :class:`GuardedRobot` enforces (SI units).

    Every value is a scalar (all joints alike) or one number per joint. A limit
    left at None comes from the robot's kinematics when it has the attribute
    (``velocity_limits_rad_s`` (entries that are inf: the default), ``acceleration_limits_rad_s2``,
    ``head_velocity_limits_rad_s``; scalar or one per joint), else from the
    module defaults :data:`DEFAULT_MAX_VELOCITY_RAD_S` (6 rad/s),
    :data:`DEFAULT_MAX_ACCELERATION_RAD_S2` (120 rad/s^2) and
    :data:`DEFAULT_MAX_HEAD_VELOCITY_RAD_S` (6 rad/s). The defaults are above
    everything the HOAP-3 reaching controller commands in a normal run (at most
    2.64 rad/s and 72.4 rad/s^2), so they never fire in one.

    Parameters
    ----------
    margin_rad
        The arm's safe range is the joint range (``kinematics.joint_limits_rad``)
        shrunk by this much at both ends. Default 0: the ranges of the manual.
        (A normal run of the HOAP-3 experiment commands the elbow exactly at its
        lower limit: the skill's goal for one camera-biased estimate lies 0.085
        rad beyond it and the command is held at the limit, so any margin would
        change that run. Set one for your robot.)
    max_velocity_rad_s
        Largest joint speed of the commands, rad/s.
    max_acceleration_rad_s2
        Largest change of the commanded joint speed, rad/s^2; also the
        deceleration that the stoppability check and the braking assume.
    head_margin_rad
        Margin of the head's safe range (default 0: the head ranges as they are).
    max_head_velocity_rad_s
        Largest head joint speed of the commands, rad/s.
    """

    margin_rad: float = 0.0
    max_velocity_rad_s: float | tuple[float, ...] | None = None
    max_acceleration_rad_s2: float | tuple[float, ...] | None = None
    head_margin_rad: float = 0.0
    max_head_velocity_rad_s: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("margin_rad", "head_margin_rad"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise RobotError(f"{name} must be a number, got {value!r}")
            if not (math.isfinite(value) and value >= 0):
                raise RobotError(f"{name} must be >= 0 and finite, got {value!r}")
        for name in ("max_velocity_rad_s", "max_acceleration_rad_s2", "max_head_velocity_rad_s"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = _per_joint(value, int(np.size(value)), name)
            object.__setattr__(self, name, float(arr[0]) if np.ndim(value) == 0 else tuple(arr))


@dataclass(frozen=True)
class _Envelope:
    """Resolved per-joint limits of one part (arm or head)."""

    part: str
    names: tuple[str, ...]
    lo: np.ndarray  # safe range, (n,)
    hi: np.ndarray
    hard: np.ndarray  # the kinematics' range, (n, 2)
    margin: float
    vmax: np.ndarray  # (n,)
    amax: np.ndarray | None  # (n,), arm only


def _limit_array(kinematics: Any, attr: str, part: str) -> np.ndarray:
    if part == "head" and getattr(kinematics, attr, None) is None:
        return np.zeros((0, 2))  # no head: an empty head envelope
    try:
        lim = np.array(getattr(kinematics, attr), dtype=float)
    except (AttributeError, TypeError, ValueError) as exc:
        raise RobotError(f"the robot's kinematics has no usable {attr} ({exc})") from exc
    least = 0 if part == "head" else 1
    if lim.ndim != 2 or lim.shape[1] != 2 or lim.shape[0] < least:
        raise RobotError(f"kinematics.{attr} must have shape (n, 2), got {lim.shape}")
    if not np.all(np.isfinite(lim)) or np.any(lim[:, 0] >= lim[:, 1]):
        raise RobotError(f"kinematics.{attr} must be finite (min, max) rows, got {lim.tolist()}")
    return lim


def _names(kinematics: Any, attr: str, n: int, prefix: str) -> tuple[str, ...]:
    names = getattr(kinematics, attr, None)
    if names is not None:
        try:
            names = tuple(str(x) for x in names)
        except TypeError:
            names = None
    if names is None or len(names) != n:
        names = tuple(f"{prefix} {i}" for i in range(n))
    return names


def _envelope(
    kinematics: Any,
    part: str,
    margin: float,
    vmax: Any,
    amax: Any,
) -> _Envelope:
    if part == "arm":
        attr = "joint_limits_rad" if hasattr(kinematics, "joint_limits_rad") else "joint_limits"
    else:
        attr = "head_limits"
    hard = _limit_array(kinematics, attr, part)
    n = hard.shape[0]
    names = _names(kinematics, "joint_names" if part == "arm" else "head_joint_names", n, part)
    lo, hi = hard[:, 0] + margin, hard[:, 1] - margin
    if np.any(lo >= hi):
        j = int(np.argmax(lo >= hi))
        raise RobotError(
            f"the {margin:g} rad margin leaves no safe range for {names[j]} "
            f"(joint range {hard[j, 0]:.4f} .. {hard[j, 1]:.4f} rad)"
        )
    what = "head velocity" if part == "head" else "velocity"
    v = _per_joint(vmax, n, f"the {part} {what} limit (rad/s)")
    a = None if amax is None else _per_joint(amax, n, f"the {part} acceleration limit (rad/s^2)")
    for arr in (lo, hi, hard, v) + (() if a is None else (a,)):
        arr.setflags(write=False)
    return _Envelope(part, names, lo, hi, hard, float(margin), v, a)


def _from_kinematics(kinematics: Any, attr: str, given: Any, default: float) -> Any:
    """``given``, else the kinematics' ``attr`` (entries that are inf or NaN: ``default``),
    else ``default``."""
    if given is not None:
        return given
    value = getattr(kinematics, attr, None)
    if value is None:
        return default
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        return value  # refused with a clear message by _per_joint
    return np.where(np.isfinite(arr), arr, default) if arr.ndim else value


def _stopping_distance(speed: np.ndarray, amax: np.ndarray, dt: float) -> np.ndarray:
    """Travel (rad) while braking from ``speed`` (>= 0) by ``amax dt`` per tick to rest.

    ``dt * sum_k max(speed - k amax dt, 0)``: the commands after this one, each
    slower by the largest allowed step, until zero (at most ``speed^2 / (2 amax)``).
    """
    step = amax * dt
    m = np.floor(speed / step)
    return dt * (m * speed - step * m * (m + 1.0) / 2.0)


class GuardedRobot:
    """A :class:`gpdmp.robot.hoap3.Robot` whose every command passes the safety checks first.

    It implements the :class:`~gpdmp.robot.hoap3.Robot` protocol itself (so it can be
    used wherever a robot is), forwards readings and ticks to the wrapped robot
    and sends it only the commands that pass (see the module documentation).
    Any other attribute is the wrapped robot's (e.g. a simulator's
    ``ball_position``); :attr:`inner` is the robot itself, unguarded.

    Parameters
    ----------
    robot
        The robot to protect (anything with the :class:`~gpdmp.robot.hoap3.Robot`
        methods and a kinematics with ``joint_limits`` (n, 2) and ``head_limits``).
    limits
        :class:`SafetyLimits` (default: ``SafetyLimits()``, limits from the
        kinematics where it has them, else the documented defaults).
    max_recorded
        How many of the latest violations :attr:`violations` keeps.

    Raises
    ------
    RobotError
        When the robot has no usable kinematics, control rate or limits.
    """

    def __init__(
        self, robot: Any, limits: SafetyLimits | None = None, *, max_recorded: int = 100
    ) -> None:
        if isinstance(robot, GuardedRobot):
            raise RobotError("this robot is already guarded (use it as it is)")
        if limits is not None and not isinstance(limits, SafetyLimits):
            raise RobotError(f"limits must be a SafetyLimits, got {type(limits).__name__}")
        self._inner = robot
        self.limits = limits or SafetyLimits()
        try:
            rate = float(robot.control_rate_hz)
            kin = robot.kinematics
        except Exception as exc:
            raise RobotError(f"the robot has no usable control_rate_hz/kinematics ({exc})") from exc
        if not (math.isfinite(rate) and rate > 0):
            raise RobotError(f"the robot's control_rate_hz must be positive, got {rate}")
        self._rate = rate
        self._dt = 1.0 / rate
        lim = self.limits
        self._arm = _envelope(
            kin,
            "arm",
            lim.margin_rad,
            _from_kinematics(kin, "velocity_limits_rad_s", lim.max_velocity_rad_s,
                             DEFAULT_MAX_VELOCITY_RAD_S),
            _from_kinematics(kin, "acceleration_limits_rad_s2", lim.max_acceleration_rad_s2,
                             DEFAULT_MAX_ACCELERATION_RAD_S2),
        )  # fmt: skip
        self._head = _envelope(
            kin,
            "head",
            lim.head_margin_rad,
            _from_kinematics(kin, "head_velocity_limits_rad_s", lim.max_head_velocity_rad_s,
                             DEFAULT_MAX_HEAD_VELOCITY_RAD_S),
            None,
        )  # fmt: skip
        self._fast_arm = self._fast_table(self._arm)
        self._fast_head = self._fast_table(self._head)
        self.violations: deque[SafetyViolation] = deque(maxlen=max(int(max_recorded), 1))
        self.violation_count = 0
        self.arm_commands_sent = 0
        self.head_commands_sent = 0
        # per part: the tick the reference belongs to, the reference (q, v) for
        # commands in that tick, and the command accepted in it (None: none yet)
        self._state: dict[str, list[Any]] = {
            "arm": [None, None, None, None],
            "head": [None, None, None, None],
        }

    def _fast_table(self, env: _Envelope) -> tuple[list[float], ...]:
        """Per-joint bounds as Python floats for :meth:`_passes` (with the tolerances)."""
        vlim = env.vmax * (1 + _VEL_TOL) + _VEL_TOL
        if env.amax is None:
            alim = step = np.zeros_like(vlim)
        else:
            alim = env.amax * (1 + _VEL_TOL) + _ACC_TOL
            step = env.amax * self._dt
        return (env.lo.tolist(), env.hi.tolist(), vlim.tolist(), alim.tolist(), step.tolist())

    # ------------------------------------------------------------------ introspection
    @property
    def inner(self) -> Any:
        """The wrapped robot (unguarded: commands sent to it directly are not checked)."""
        return self._inner

    @property
    def arm_range_rad(self) -> np.ndarray:
        """The arm's safe range (n, 2), radians: the joint ranges shrunk by the margin."""
        return np.stack([self._arm.lo, self._arm.hi], axis=1)

    @property
    def head_range_rad(self) -> np.ndarray:
        """The head's safe range (m, 2), radians."""
        return np.stack([self._head.lo, self._head.hi], axis=1)

    @property
    def max_velocity_rad_s(self) -> np.ndarray:
        """The arm joints' speed limits (n,), rad/s."""
        return self._arm.vmax.copy()

    @property
    def max_acceleration_rad_s2(self) -> np.ndarray:
        """The arm joints' acceleration limits (n,), rad/s^2."""
        assert self._arm.amax is not None
        return self._arm.amax.copy()

    @property
    def max_head_velocity_rad_s(self) -> np.ndarray:
        """The head joints' speed limits (m,), rad/s."""
        return self._head.vmax.copy()

    @property
    def n_joints(self) -> int:
        """Number of arm joints."""
        return int(self._arm.lo.size)

    @property
    def last_arm_command(self) -> np.ndarray | None:
        """The arm command in effect (the last one sent), or None before the first."""
        peek = self._peek("arm")
        if peek is None:
            return None
        ref_q, _, last = peek
        return (ref_q if last is None else last).copy()

    @property
    def arm_velocity_rad_s(self) -> np.ndarray:
        """Commanded arm velocity (n,) rad/s now: that of a command sent in this tick,
        else the one the next command is checked against (zero after a tick without a
        command, and before the first)."""
        peek = self._peek("arm")
        if peek is None:
            return np.zeros(self.n_joints)
        ref_q, ref_v, last = peek
        return ref_v.copy() if last is None else (last - ref_q) / self._dt

    def stopping_ticks_bound(self, decay: float = 0.0, rest_speed_rad_s: float = 1e-4) -> int:
        """An upper bound of the ticks :meth:`brake_command` takes from any allowed speed to rest."""
        amax = self._arm.amax
        assert amax is not None
        vmax = float(np.max(self._arm.vmax))
        linear = math.ceil(float(np.max(self._arm.vmax / (amax * self._dt)))) + 1
        if 0.0 < decay < 1.0:
            expo = math.ceil(
                math.log(max(vmax, rest_speed_rad_s) / rest_speed_rad_s) / -math.log(decay)
            )
        else:
            expo = 0
        return linear + expo + 2

    # ------------------------------------------------------------------ ticks and references
    def _tick(self) -> int:
        t = float(self._inner.time_s)
        if not math.isfinite(t):
            raise RobotError(f"the robot's clock time_s is not finite ({t})")
        return round(t * self._rate)

    def _peek(self, part: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
        """(reference q, reference v, command sent in this tick or None) now, without
        changing anything; None before the first command or after the clock went back."""
        base_tick, base_q, base_v, last = self._state[part]
        if base_q is None:
            return None
        tick = self._tick()
        if tick < base_tick:
            return None
        if tick == base_tick:
            return base_q, base_v, last
        if last is None:
            return base_q, np.zeros_like(base_q), None
        if tick == base_tick + 1:
            return last, (last - base_q) / self._dt, None
        return last, np.zeros_like(last), None

    def _reference(self, part: str, tick: int) -> tuple[np.ndarray, np.ndarray]:
        """The (position, velocity) that commands of this tick are checked against."""
        st = self._state[part]
        base_tick, base_q, _, last = st
        if base_q is None or tick < base_tick:  # first command, or the clock went back
            q = self.read_arm() if part == "arm" else self.read_head()
            st[:] = [tick, q, np.zeros_like(q), None]
        elif tick > base_tick:
            if last is None:  # no command in the reference tick: still holding base_q
                st[:] = [tick, base_q, np.zeros_like(base_q), None]
            elif tick == base_tick + 1:
                st[:] = [tick, last, (last - base_q) / self._dt, None]
            else:  # ticks without a command: the robot held the last target
                st[:] = [tick, last, np.zeros_like(last), None]
        return st[1], st[2]

    # ------------------------------------------------------------------ checks
    def _refuse(self, message: str, **info: Any) -> SafetyViolation:
        exc = SafetyViolation(message, **info)
        self.violations.append(exc)
        self.violation_count += 1
        return exc

    def _as_command(self, env: _Envelope, value: Any) -> np.ndarray:
        part = env.part
        n = env.lo.size
        try:
            q = np.array(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise self._refuse(
                f"{part} command refused: not an array of numbers ({exc})", part=part, check="shape"
            ) from None
        if q.shape != (n,):
            raise self._refuse(
                f"{part} command refused: expected {n} joint angles (shape ({n},)), got shape "
                f"{q.shape}",
                part=part,
                check="shape",
            )
        if all(map(math.isfinite, q.tolist())):
            return q
        bad = ~np.isfinite(q)
        if np.any(bad):
            j = int(np.argmax(bad))
            raise self._refuse(
                f"{part} command refused: {env.names[j]} is {q[j]} (not finite)",
                part=part,
                check="finite",
                joint=env.names[j],
                value=float(q[j]),
            )
        return q

    def _check_position(self, env: _Envelope, q: np.ndarray, ref_q: np.ndarray) -> None:
        # never farther out than the reference: a robot resting outside may hold or come back
        lo = np.minimum(env.lo, ref_q) - _POS_TOL_RAD
        hi = np.maximum(env.hi, ref_q) + _POS_TOL_RAD
        over = np.maximum(q - hi, lo - q)
        if np.any(over > 0):
            j = int(np.argmax(over))
            above = q[j] > hi[j]
            side, limit = ("above", env.hi[j]) if above else ("below", env.lo[j])
            hard = env.hard[j, 1] if above else env.hard[j, 0]
            margin = (
                f" (joint limit {hard:.4f} rad {'minus' if above else 'plus'} the "
                f"{env.margin:g} rad margin)"
                if env.margin > 0
                else ""
            )
            raise self._refuse(
                f"{env.part} command refused: {env.names[j]} at {q[j]:.4f} rad is {side} its "
                f"safe limit {limit:.4f} rad{margin}",
                part=env.part,
                check="position",
                joint=env.names[j],
                value=float(q[j]),
                limit=float(limit),
            )

    def _check_velocity(self, env: _Envelope, v: np.ndarray) -> None:
        excess = np.abs(v) - (env.vmax * (1 + _VEL_TOL) + _VEL_TOL)
        if np.any(excess > 0):
            j = int(np.argmax(excess / env.vmax))
            raise self._refuse(
                f"{env.part} command refused: {env.names[j]} would move at {v[j]:.3f} rad/s, "
                f"above the limit {env.vmax[j]:.3f} rad/s",
                part=env.part,
                check="velocity",
                joint=env.names[j],
                value=float(v[j]),
                limit=float(env.vmax[j]),
            )

    def check_arm(self, q_rad: Any) -> np.ndarray:
        """Check an arm command against the limits now, without sending it.

        Returns the command as a new float array (n,); raises
        :class:`~gpdmp.errors.SafetyViolation` (also recorded in
        :attr:`violations`) when it fails.
        """
        env = self._arm
        q = self._as_command(env, q_rad)
        ref_q, ref_v = self._reference("arm", self._tick())
        if self._passes(self._fast_arm, q.tolist(), ref_q.tolist(), ref_v.tolist()):
            return q
        self._diagnose_arm(env, q, ref_q, ref_v)
        raise self._refuse("arm command refused by the limit checks", part="arm", check="position")

    def _passes(
        self,
        fast: tuple[list[float], ...],
        q: list[float],
        ref_q: list[float],
        ref_v: list[float] | None,
    ) -> bool:
        """The checks of :meth:`_diagnose_arm` in scalar arithmetic (the same operations, so
        the same verdict), a few microseconds for a handful of joints."""
        lo_l, hi_l, vlim_l, alim_l, step_l = fast
        dt = self._dt
        tol = _POS_TOL_RAD
        for j, x in enumerate(q):
            r = ref_q[j]
            lo = lo_l[j] if lo_l[j] < r else r
            hi = hi_l[j] if hi_l[j] > r else r
            if x - (hi + tol) > 0 or (lo - tol) - x > 0:
                return False
            v = (x - r) / dt
            if abs(v) - vlim_l[j] > 0:
                return False
            if ref_v is None:
                continue
            if abs((v - ref_v[j]) / dt) - alim_l[j] > 0:
                return False
            if v != 0.0:
                speed = abs(v)
                step = step_l[j]
                m = math.floor(speed / step)
                need = dt * (m * speed - step * m * (m + 1.0) / 2.0)
                room = hi - x if v > 0 else x - lo
                if need - (room if room > 0.0 else 0.0) - tol > 0:
                    return False
        return True

    def _diagnose_arm(
        self, env: _Envelope, q: np.ndarray, ref_q: np.ndarray, ref_v: np.ndarray
    ) -> None:
        """Raise the violation (worst joint of the first failing check) of a refused command."""
        self._check_position(env, q, ref_q)
        v = (q - ref_q) / self._dt
        self._check_velocity(env, v)
        amax = env.amax
        assert amax is not None
        a = (v - ref_v) / self._dt
        excess = np.abs(a) - (amax * (1 + _VEL_TOL) + _ACC_TOL)
        if np.any(excess > 0):
            j = int(np.argmax(excess / amax))
            raise self._refuse(
                f"arm command refused: {env.names[j]} would accelerate at {a[j]:.2f} rad/s^2, "
                f"above the limit {amax[j]:.2f} rad/s^2",
                part="arm",
                check="acceleration",
                joint=env.names[j],
                value=float(a[j]),
                limit=float(amax[j]),
            )
        # stoppable: braking at the limit from (q, v) stays inside the range
        lo = np.minimum(env.lo, ref_q)
        hi = np.maximum(env.hi, ref_q)
        room = np.where(v > 0, hi - q, q - lo)
        need = _stopping_distance(np.abs(v), amax, self._dt)
        short = need - np.maximum(room, 0.0) - _POS_TOL_RAD
        if np.any(short > 0):
            j = int(np.argmax(short))
            limit = hi[j] if v[j] > 0 else lo[j]
            raise self._refuse(
                f"arm command refused: {env.names[j]} at {v[j]:.3f} rad/s cannot stop before its "
                f"safe limit {limit:.4f} rad (braking needs {need[j]:.4f} rad, "
                f"{max(room[j], 0.0):.4f} rad left)",
                part="arm",
                check="stopping",
                joint=env.names[j],
                value=float(v[j]),
                limit=float(limit),
            )

    def check_head(self, pan_tilt_rad: Any) -> np.ndarray:
        """Check a head command now, without sending it (see :meth:`check_arm`)."""
        env = self._head
        h = self._as_command(env, pan_tilt_rad)
        ref_h, _ = self._reference("head", self._tick())
        if self._passes(self._fast_head, h.tolist(), ref_h.tolist(), None):
            return h
        self._check_position(env, h, ref_h)
        self._check_velocity(env, (h - ref_h) / self._dt)
        raise self._refuse(
            "head command refused by the limit checks", part="head", check="position"
        )

    # ------------------------------------------------------------------ braking
    def brake_command(self, decay: float = 0.0, rest_speed_rad_s: float = 1e-4) -> np.ndarray:
        """The next command of a safe stop: slower than the command in effect, always accepted.

        Per joint the speed ``s`` of the command in effect becomes
        ``max(s - a_max dt, min(s * decay, s_room))``: the exponential decay
        ``decay`` per tick (``exp(-dt / T)``; 0 brakes at the acceleration limit),
        but never a harder deceleration than the limit allows, and slower when the
        room left before the safe limit asks for it (``s_room``: the speed from
        which braking at the limit still stops in the room). A speed below
        ``rest_speed_rad_s`` that may stop at once does: the command then holds
        the posture. Every command this returns passes :meth:`check_arm` (the
        stoppability of the accepted commands guarantees it); send it with
        :meth:`command_arm` in the same tick.

        Returns
        -------
        numpy.ndarray
            The arm command (n,), radians.
        """
        if not (0.0 <= decay <= 1.0):
            raise RobotError(f"decay must be in [0, 1], got {decay}")
        env = self._arm
        amax = env.amax
        assert amax is not None
        q, v = self._reference("arm", self._tick())
        dt = self._dt
        speed = np.abs(v)
        lo = np.minimum(env.lo, q)
        hi = np.maximum(env.hi, q)
        room = np.maximum(np.where(v > 0, hi - q, q - lo), 0.0)
        s_room = amax * (np.sqrt(dt * dt + 2.0 * room / amax) - dt)
        s_min = np.maximum(speed - amax * dt, 0.0)
        s = np.maximum(s_min, np.minimum(speed * decay, s_room))
        s = np.where((s < rest_speed_rad_s) & (s_min == 0.0), 0.0, s)
        out = q + np.sign(v) * s * dt
        return np.clip(out, lo, hi)

    @property
    def at_rest(self) -> bool:
        """Whether the arm command in effect holds still (zero commanded velocity)."""
        peek = self._peek("arm")
        if peek is None:
            return True
        ref_q, ref_v, last = peek
        if last is None:
            return not any(ref_v.tolist())
        return last.tolist() == ref_q.tolist()

    # ------------------------------------------------------------------ the Robot protocol
    @property
    def kinematics(self) -> Any:
        """The wrapped robot's kinematic model."""
        return self._inner.kinematics

    @property
    def control_rate_hz(self) -> float:
        """The wrapped robot's control rate."""
        return self._rate

    @property
    def time_s(self) -> float:
        """The wrapped robot's clock, seconds."""
        return self._inner.time_s

    def _reading(self, value: Any, env: _Envelope, what: str) -> np.ndarray:
        n = env.lo.size
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise RobotError(f"the robot's {what} reading is not numeric ({exc})") from exc
        if arr.shape != (n,):
            raise RobotError(f"the robot's {what} reading has shape {arr.shape}, expected ({n},)")
        if not all(map(math.isfinite, arr.tolist())):
            raise RobotError(f"the robot's {what} reading is not finite: {arr.tolist()}")
        return arr

    def read_arm(self) -> np.ndarray:
        """The measured arm joints (n,), radians; RobotError if not finite or the wrong shape."""
        return self._reading(self._inner.read_arm(), self._arm, "arm")

    def read_head(self) -> np.ndarray:
        """The measured head joints (m,), radians; RobotError if not finite or the wrong shape.

        A robot without a head (no ``head_limits`` in its kinematics) and without a
        ``read_head`` method reads an empty array (0,).
        """
        if self._head.lo.size == 0 and not hasattr(self._inner, "read_head"):
            return np.zeros(0)
        return self._reading(self._inner.read_head(), self._head, "head")

    def command_arm(self, q_rad: Any) -> None:
        """Send an arm command (n,) radians if it passes :meth:`check_arm`, else raise.

        Raises
        ------
        SafetyViolation
            The command failed a check; it was not sent.
        Exception
            Whatever the wrapped robot's ``command_arm`` raised (the guard then
            counts the command as not sent).
        """
        q = self.check_arm(q_rad)
        self._inner.command_arm(q.copy())
        self._state["arm"][3] = q
        self.arm_commands_sent += 1

    def command_head(self, pan_tilt_rad: Any) -> None:
        """Send a head command if it passes :meth:`check_head`, else raise SafetyViolation."""
        h = self.check_head(pan_tilt_rad)
        if h.size == 0 and not hasattr(self._inner, "command_head"):
            return  # no head: nothing to send
        self._inner.command_head(h.copy())
        self._state["head"][3] = h
        self.head_commands_sent += 1

    def set_hand(self, closed: bool) -> None:
        """Close (True) or open (False) the hand (not checked)."""
        self._inner.set_hand(bool(closed))

    def grab_images(self) -> tuple[np.ndarray, np.ndarray]:
        """The wrapped robot's camera images."""
        return self._inner.grab_images()

    def wait_tick(self) -> None:
        """The wrapped robot's tick."""
        self._inner.wait_tick()

    def __getattr__(self, name: str) -> Any:
        inner = self.__dict__.get("_inner")
        if inner is None or name.startswith("__"):
            raise AttributeError(name)
        return getattr(inner, name)

    def __repr__(self) -> str:
        return f"GuardedRobot({self._inner!r})"


def guarded(robot: Any, limits: SafetyLimits | None = None) -> GuardedRobot:
    """``robot`` behind a :class:`GuardedRobot` (itself if it is already guarded).

    ``limits`` applies only when a new guard is made; an existing guard keeps its own.
    """
    if isinstance(robot, GuardedRobot):
        return robot
    return GuardedRobot(robot, limits)
