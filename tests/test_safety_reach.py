"""The safety envelope: the guard (gpdmp.robot.safety) and the reach controller's braking stops.

Every reach here runs against a recording robot that keeps every arm command it
actually received; the safety claims (finite, inside the joint ranges, within the
velocity and acceleration limits, at rest at the end) are measured on that record,
not on the controller's own log.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gpdmp.core.dmp import DMP
from gpdmp.errors import GpdmpError, ReachError, RobotError, SafetyViolation
from gpdmp.reach import (
    LOG_INITIAL_ROWS,
    KnownTargetEstimator,
    Phase,
    ReachConfig,
    ReachController,
    ReachLog,
    ReachTick,
)
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.robot.protocols import KinematicRobot, Robot
from gpdmp.robot.safety import (
    DEFAULT_MAX_ACCELERATION_RAD_S2,
    DEFAULT_MAX_VELOCITY_RAD_S,
    GuardedRobot,
    SafetyLimits,
    guarded,
)

KIN = HOAP3()
LIM = KIN.joint_limits
Q0 = np.array(KIN.initial_posture_rad)
RATE = 120.0
DT = 1.0 / RATE
TARGET = np.array([0.20, -0.15, 0.05])
VMAX = DEFAULT_MAX_VELOCITY_RAD_S
AMAX = DEFAULT_MAX_ACCELERATION_RAD_S2


# --------------------------------------------------------------------------- helpers


class LineSkill:
    """IK goal + a DMP fitted to a minimum-jerk joint path from the initial posture."""

    def __init__(self, duration_s: float = 1.2, n_basis: int = 25) -> None:
        self.duration_s = duration_s
        self.n_basis = n_basis
        self.calls = 0

    def dmp(self, target: np.ndarray) -> DMP:
        goal = KIN.inverse_kinematics(np.asarray(target, dtype=float))
        s = np.linspace(0.0, 1.0, round(self.duration_s / DT) + 1)[:, None]
        path = Q0 + (goal - Q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
        return DMP.fit(path, DT, self.n_basis, integrator="euler")

    def query(self, target: np.ndarray) -> DMP:
        self.calls += 1
        return self.dmp(target)


def poisoned(dmp: DMP, what: str) -> DMP:
    """The same DMP with a NaN goal, NaN weights or an infinite duration (bypassing its checks)."""
    if what == "goal":
        object.__setattr__(dmp, "goal", np.full(dmp.n_dims, np.nan))
    elif what == "weights":
        object.__setattr__(dmp, "weights", np.full_like(dmp.weights, np.nan))
    else:
        object.__setattr__(dmp, "duration", math.inf)
    return dmp


class PoisonedSkill(LineSkill):
    def __init__(self, what: str) -> None:
        super().__init__()
        self.what = what

    def query(self, target: np.ndarray) -> DMP:
        return poisoned(super().query(target), self.what)


class RecordingRobot(KinematicRobot):
    """A kinematic robot that keeps every arm command it received (and can misbehave).

    ``received``: (tick, q) of every ``command_arm`` call that reached it, also the
    rejected ones; ``applied``: those it accepted. ``reject(robot, q)`` may return an
    exception to raise instead of accepting; ``fail_read(robot)`` an exception for
    ``read_arm``.
    """

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self.received: list[tuple[int, np.ndarray]] = []
        self.applied: list[tuple[int, np.ndarray]] = []
        self.head_received: list[np.ndarray] = []
        self.reject = None
        self.fail_read = None

    @property
    def tick(self) -> int:
        return self._ticks

    def command_arm(self, q_rad) -> None:
        q = np.array(q_rad, dtype=float, copy=True)
        self.received.append((self._ticks, q))
        if self.reject is not None:
            exc = self.reject(self, q)
            if exc is not None:
                raise exc
        super().command_arm(q)
        self.applied.append((self._ticks, q))

    def command_head(self, pan_tilt_rad) -> None:
        self.head_received.append(np.array(pan_tilt_rad, dtype=float, copy=True))
        super().command_head(pan_tilt_rad)

    def read_arm(self) -> np.ndarray:
        if self.fail_read is not None:
            exc = self.fail_read(self)
            if exc is not None:
                raise exc
        return super().read_arm()


def profile(robot: RecordingRobot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The command in effect at every tick (the last accepted; a tick without one holds),
    with its velocity and acceleration (the robot starts at rest at Q0)."""
    last_tick = robot.tick
    q = np.empty((last_tick + 1, KIN.joint_limits.shape[0]))
    current = Q0.copy()
    by_tick = {}
    for tick, cmd in robot.applied:
        by_tick[tick] = cmd
    for k in range(last_tick + 1):
        if k in by_tick:
            current = by_tick[k]
        q[k] = current
    q = np.vstack([Q0, q])
    v = np.diff(q, axis=0) / DT
    a = np.diff(np.vstack([np.zeros(q.shape[1]), v]), axis=0) / DT
    return q, v, a


def assert_safe(robot: RecordingRobot, *, rest_ticks: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Everything the robot received is finite and in range; the commands in effect stay
    within the velocity and acceleration limits and end at rest. Returns (q, v) per tick."""
    received = np.array([q for _, q in robot.received])
    assert received.ndim == 2 and received.shape[1] == 4
    assert np.all(np.isfinite(received)), "a non-finite command reached the robot"
    assert np.all(received >= LIM[:, 0] - 1e-9) and np.all(received <= LIM[:, 1] + 1e-9)
    q, v, a = profile(robot)
    assert np.max(np.abs(v)) <= VMAX * (1 + 1e-9) + 1e-9
    assert np.max(np.abs(a)) <= AMAX * (1 + 1e-9) + 1e-6
    assert np.all(v[-rest_ticks:] == 0.0), "the arm was not braked to rest"
    np.testing.assert_array_equal(KinematicRobot.read_arm(robot), q[-1])  # it is there
    return q, v


def reach_ticks(ctl: ReachController) -> int:
    sl = ctl.log.phase_slice(Phase.REACH)
    return sl.stop - sl.start


class FailingEstimator(KnownTargetEstimator):
    """Sees the target, then raises ``exc`` on its ``after``-th call during REACH."""

    def __init__(self, exc: BaseException, after: int = 40) -> None:
        super().__init__(TARGET)
        self.exc = exc
        self.after = after
        self.ctl: ReachController | None = None
        self.calls_in_reach = 0

    def estimate(self, robot):
        if self.ctl is not None and self.ctl.phase == Phase.REACH:
            self.calls_in_reach += 1
            if self.calls_in_reach >= self.after:
                raise self.exc
        return super().estimate(robot)


def moving_at_stop(ctl: ReachController, v: np.ndarray) -> float:
    """The commanded speed in the tick before the stop was decided."""
    stop_tick = ctl.log.phase_slice(Phase.STOPPED).start - 1
    return float(np.max(np.abs(v[stop_tick])))


# --------------------------------------------------------------------------- faults in a reach


def test_normal_reach_never_trips_the_guard():
    robot = RecordingRobot()
    ctl = ReachController(robot, LineSkill(), KnownTargetEstimator(TARGET))
    out = ctl.run()
    assert out.success, out.reason
    assert isinstance(ctl.robot, GuardedRobot) and ctl.robot.inner is robot
    assert ctl.robot.violation_count == 0 and out.error is None
    assert ctl.robot.arm_commands_sent == len(robot.applied) == len(ctl.log)
    assert_safe(robot)


def test_estimator_raising_mid_reach_brakes_to_a_stop():
    robot = RecordingRobot()
    est = FailingEstimator(RuntimeError("camera unplugged"))
    ctl = ReachController(robot, LineSkill(), est)
    est.ctl = ctl
    out = ctl.run()  # does not raise
    assert out.phase == Phase.STOPPED and not out.success
    assert out.stop_kind == "fault"
    assert "RuntimeError" in out.reason and "camera unplugged" in out.reason
    assert "REACH" in out.reason
    assert out.error is est.exc and ctl.log.meta["error"] == "RuntimeError: camera unplugged"
    _, v = assert_safe(robot)
    assert moving_at_stop(ctl, v) > 0.1  # it was moving, and braked
    # the stop is a braking, not a freeze: at most the allowed deceleration per tick
    assert reach_ticks(ctl) == est.after


@pytest.mark.parametrize("what", ["goal", "weights", "duration"])
def test_poisoned_skill_is_refused_before_moving(what):
    robot = RecordingRobot()
    ctl = ReachController(robot, PoisonedSkill(what), KnownTargetEstimator(TARGET))
    out = ctl.run()
    assert out.stop_kind == "query_refused", out.reason
    assert "skill answer refused" in out.reason
    assert {"goal": "goal", "weights": "weights", "duration": "duration"}[what] in out.reason
    assert_safe(robot)
    np.testing.assert_array_equal(robot.read_arm(), Q0)  # the arm never moved


def test_poisoned_skill_swapped_in_mid_reach_brakes():
    robot = RecordingRobot()
    ctl = ReachController(robot, LineSkill(), KnownTargetEstimator(TARGET))
    while ctl.phase != Phase.REACH:
        ctl.step()
        ctl.robot.wait_tick()
    for _ in range(50):
        ctl.step()
        ctl.robot.wait_tick()
    ctl.swap_skill(PoisonedSkill("goal"))  # the re-query for the current target returns NaN
    out = ctl.run()
    assert out.stop_kind == "query_refused" and "not finite" in out.reason
    _, v = assert_safe(robot)
    assert moving_at_stop(ctl, v) > 0.1


def test_skill_raising_an_unexpected_error_is_a_fault():
    class Broken(LineSkill):
        def query(self, target):
            raise ZeroDivisionError("bad kernel")

    robot = RecordingRobot()
    out = ReachController(robot, Broken(), KnownTargetEstimator(TARGET)).run()
    assert out.stop_kind == "fault"
    assert "ZeroDivisionError during CHECK: bad kernel" in out.reason
    assert isinstance(out.error, ZeroDivisionError)
    assert_safe(robot)


def test_read_arm_raising_once_during_reach():
    robot = RecordingRobot()
    ctl = ReachController(robot, LineSkill(), KnownTargetEstimator(TARGET))
    state = {"reach_reads": 0}

    def fail(r):
        if ctl.phase == Phase.REACH:
            state["reach_reads"] += 1
            if state["reach_reads"] == 60:
                return OSError("encoder bus timeout")
        return None

    robot.fail_read = fail
    out = ctl.run()
    assert out.stop_kind == "fault" and "OSError" in out.reason and "encoder bus" in out.reason
    robot.fail_read = None
    _, v = assert_safe(robot)
    assert moving_at_stop(ctl, v) > 0.1
    # the failed reading is logged as unknown (NaN), the command of that tick is finite
    stop_tick = ctl.log.phase_slice(Phase.STOPPED).start - 1
    assert np.all(np.isnan(ctl.log.q_meas_rad[stop_tick]))
    assert np.all(np.isfinite(ctl.log.q_cmd_rad))


def test_read_arm_failing_for_good_still_brakes_from_the_last_command():
    robot = RecordingRobot()
    ctl = ReachController(robot, LineSkill(), KnownTargetEstimator(TARGET))
    # fail from the 40th REACH tick on: the braking never gets a reading
    calls = {"n": 0}

    def fail(r):
        if ctl.phase == Phase.REACH:
            calls["n"] += 1
        if calls["n"] >= 40:
            return RuntimeError("arm offline")
        return None

    robot.fail_read = fail
    out = ctl.run()
    assert out.stop_kind == "fault" and "arm offline" in out.reason
    robot.fail_read = None
    _, v = assert_safe(robot)
    assert moving_at_stop(ctl, v) > 0.1


def test_user_robot_rejecting_one_command_gets_the_brake_in_the_same_tick():
    robot = RecordingRobot()
    ctl = ReachController(robot, LineSkill(), KnownTargetEstimator(TARGET))
    state = {"n": 0}

    def reject(r, q):
        if ctl.phase == Phase.REACH:
            state["n"] += 1
            if state["n"] == 50:
                return RuntimeError("servo 3 over temperature")
        return None

    robot.reject = reject
    out = ctl.run()
    assert out.stop_kind == "fault" and "servo 3 over temperature" in out.reason
    assert len(robot.received) == len(robot.applied) + 1  # the rejected one, then the brake
    ticks = [t for t, _ in robot.received]
    assert len(ticks) == len(set(ticks)) + 1  # two commands in the tick of the fault
    _, v = assert_safe(robot)
    assert moving_at_stop(ctl, v) > 0.1


@pytest.mark.parametrize("error", [RobotError("arm command rejected"), RuntimeError("bus off")])
def test_robot_rejecting_every_command_is_given_up_on_after_a_bound(error):
    robot = RecordingRobot()
    cfg = ReachConfig(max_command_failures=4)
    ctl = ReachController(robot, LineSkill(), KnownTargetEstimator(TARGET), cfg)
    robot.reject = lambda r, q: error if ctl.phase != Phase.SEARCH or r.tick > 30 else None
    out = ctl.run()
    assert out.stop_kind == "fault" and out.error is error
    assert "stopped commanding" in out.reason
    # two attempts per tick (the command, then the brake), for max_command_failures ticks
    rejected = len(robot.received) - len(robot.applied)
    assert rejected == 2 * cfg.max_command_failures
    assert robot.tick < 60  # it ended soon, not after the run's time limit
    received = np.array([q for _, q in robot.received])
    assert np.all(np.isfinite(received))


def test_nan_from_the_movement_is_refused_by_the_guard_not_the_robot():
    """A DMP that turns NaN in flight: the guard refuses it (safety), the robot's own
    NaN check (a RobotError, which used to escape run()) is never reached."""

    class NanRunner:
        def __init__(self, runner, after):
            self._r, self._after, self._n = runner, after, 0

        def step(self, y=None):
            self._n += 1
            y = np.array(self._r.step(y))
            return y * np.nan if self._n >= self._after else y

        def __getattr__(self, name):
            return getattr(self._r, name)

    class NanDMP:
        def __init__(self, dmp):
            self._dmp = dmp

        def runner(self, *a, **k):
            return NanRunner(self._dmp.runner(*a, **k), after=45)

        def __getattr__(self, name):
            return getattr(self._dmp, name)

    class Skill(LineSkill):
        def query(self, target):
            return NanDMP(super().query(target))

    robot = RecordingRobot()
    ctl = ReachController(robot, Skill(), KnownTargetEstimator(TARGET))
    out = ctl.run()
    assert out.stop_kind == "safety"
    assert isinstance(out.error, SafetyViolation) and out.error.check == "finite"
    assert "not finite" in out.reason and "shoulder_pitch" in out.reason
    _, v = assert_safe(robot)
    assert moving_at_stop(ctl, v) > 0.1


def test_too_fast_movement_is_refused_and_braked():
    robot = RecordingRobot()
    out = ReachController(robot, LineSkill(0.1, n_basis=8), KnownTargetEstimator(TARGET)).run()
    assert out.stop_kind == "safety", out.reason
    assert out.error.check in ("velocity", "acceleration")
    assert "rad/s" in out.reason and out.error.limit in (VMAX, AMAX)
    assert_safe(robot)


def test_head_command_over_the_head_speed_limit_stops():
    robot = RecordingRobot()
    guard = GuardedRobot(robot, SafetyLimits(max_head_velocity_rad_s=0.5))
    ctl = ReachController(guard, LineSkill(), KnownTargetEstimator(TARGET))
    assert ctl.robot is guard  # an existing guard is used as it is
    out = ctl.run()
    assert out.stop_kind == "safety" and out.error.part == "head"
    assert out.error.joint in KIN.head_joint_names and out.error.check == "velocity"
    assert f"{out.error.joint} would move at" in out.reason and "0.500 rad/s" in out.reason
    heads = np.array(robot.head_received)
    assert np.max(np.abs(np.diff(heads, axis=0))) / DT <= 0.5 + 1e-9
    assert_safe(robot)


def test_wait_tick_failing_for_good_ends_the_run():
    class Dying(RecordingRobot):
        def wait_tick(self):
            if self._ticks >= 20:
                raise RuntimeError("clock lost")
            super().wait_tick()

    robot = Dying()
    out = ReachController(robot, LineSkill(), KnownTargetEstimator(TARGET)).run()
    assert out.stop_kind == "fault" and "clock lost" in out.reason
    assert "wait_tick failed 5 ticks in a row" in out.reason
    assert out.ticks <= 21 + ReachConfig().max_command_failures


def test_keyboard_interrupt_brakes_then_raises():
    robot = RecordingRobot()
    est = FailingEstimator(KeyboardInterrupt(), after=40)
    ctl = ReachController(robot, LineSkill(), est)
    est.ctl = ctl
    with pytest.raises(KeyboardInterrupt):
        ctl.run()
    assert ctl.outcome is not None and ctl.outcome.stop_kind == "interrupted"
    _, v = assert_safe(robot)
    assert moving_at_stop(ctl, v) > 0.1


def test_braking_with_zero_time_constant_uses_the_acceleration_limit():
    robot = RecordingRobot()
    est = FailingEstimator(RuntimeError("x"), after=50)
    ctl = ReachController(robot, LineSkill(), est, ReachConfig(brake_time_constant_s=0.0))
    est.ctl = ctl
    ctl.run()
    _, v = assert_safe(robot)
    stop = ctl.log.phase_slice(Phase.STOPPED).start - 1
    speed = np.max(np.abs(v[stop - 1]))
    braking = np.flatnonzero(np.any(v[stop:] != 0, axis=1))
    # from `speed` to rest at the acceleration limit: ceil(speed / (a dt)) ticks at most
    assert len(braking) <= math.ceil(speed / (AMAX * DT))


# --------------------------------------------------------------------------- the guard itself


def guard_at(q0=Q0, **limits) -> tuple[GuardedRobot, KinematicRobot]:
    robot = KinematicRobot(q0_rad=np.asarray(q0, dtype=float))
    return GuardedRobot(robot, SafetyLimits(**limits) if limits else None), robot


@pytest.mark.parametrize(
    ("command", "check", "match"),
    [
        (np.array([np.nan, -0.15, 0.0, -0.5]), "finite", "shoulder_pitch is nan"),
        (np.array([1.3, -0.15, np.inf, -0.5]), "finite", "shoulder_yaw is inf"),
        (np.array([1.3, -0.15, 0.0]), "shape", r"expected 4 joint angles .* got shape \(3,\)"),
        (np.zeros((4, 1)), "shape", r"got shape \(4, 1\)"),
        ("1.3 0 0 0", "shape", "not an array of numbers"),
    ],
)
def test_guard_refuses_malformed_commands(command, check, match):
    guard, robot = guard_at()
    with pytest.raises(SafetyViolation, match=match) as info:
        guard.command_arm(command)
    assert info.value.check == check and info.value.part == "arm"
    assert isinstance(info.value, GpdmpError)
    assert guard.violation_count == 1 and guard.violations[-1] is info.value
    assert guard.arm_commands_sent == 0
    robot.wait_tick()
    np.testing.assert_array_equal(robot.read_arm(), Q0)  # nothing was sent


def test_guard_refuses_a_command_outside_the_range():
    q0 = Q0.copy()
    q0[1] = LIM[1, 1] - 0.001  # roll 1 mrad under its upper limit
    guard, _ = guard_at(q0)
    bad = q0.copy()
    bad[1] = LIM[1, 1] + 0.002
    with pytest.raises(SafetyViolation) as info:
        guard.command_arm(bad)
    exc = info.value
    assert exc.check == "position" and exc.joint == "shoulder_roll"
    assert exc.value == pytest.approx(bad[1]) and exc.limit == pytest.approx(LIM[1, 1])
    assert "shoulder_roll at 0.0195 rad is above its safe limit 0.0175 rad" in str(exc)
    # with a margin the safe range shrinks, and the message says so
    guard, _ = guard_at(Q0, margin_rad=0.05)
    np.testing.assert_allclose(guard.arm_range_rad, LIM + np.array([0.05, -0.05]))
    far = Q0.copy()
    far[0] = LIM[0, 1] - 0.01  # resting inside the margin
    guard2, _ = guard_at(far, margin_rad=0.05)
    out = np.array([0.001, 0.0, 0.0, 0.0])
    with pytest.raises(SafetyViolation, match=r"minus the 0\.05 rad margin"):
        guard2.command_arm(far + out)  # farther out of the safe range: refused
    guard2.command_arm(far)  # holding where it rests is allowed
    guard2.command_arm(far - out)  # and coming back


def test_guard_refuses_too_fast_and_too_hard_commands():
    guard, robot = guard_at()
    step = np.array([1.0, 0.0, 0.0, 0.0])
    with pytest.raises(SafetyViolation) as info:  # 7.2 rad/s
        guard.command_arm(Q0 + step * 0.06)
    assert info.value.check == "velocity" and info.value.limit == VMAX
    assert "shoulder_pitch would move at 7.200 rad/s, above the limit 6.000 rad/s" in str(
        info.value
    )
    # from rest, 1.2 rad/s in one tick is 144 rad/s^2: refused, 0.9 rad/s (108 rad/s^2) passes
    with pytest.raises(SafetyViolation) as info:
        guard.command_arm(Q0 + step * 1.2 * DT)
    assert info.value.check == "acceleration" and "144.00 rad/s^2" in str(info.value)
    guard.command_arm(Q0 + step * 0.9 * DT)
    robot.wait_tick()
    np.testing.assert_allclose(guard.arm_velocity_rad_s, step * 0.9)
    # keeping 0.9 rad/s is fine; reversing to -0.9 rad/s is an acceleration of 216 rad/s^2
    q1 = Q0 + step * 0.9 * DT
    with pytest.raises(SafetyViolation, match="would accelerate"):
        guard.command_arm(q1 - step * 0.9 * DT)
    guard.command_arm(q1 + step * 0.9 * DT)


def test_guard_refuses_a_command_that_cannot_stop_before_the_limit():
    q0 = Q0.copy()
    q0[0] = LIM[0, 1] - 0.2  # 0.2 rad below the pitch limit
    guard, robot = guard_at(q0)
    q, v = q0.copy(), 0.0
    for _ in range(10):  # accelerate towards the limit at 100 rad/s^2
        v += 100.0 * DT
        q = q + np.array([v * DT, 0, 0, 0])
        try:
            guard.command_arm(q)
        except SafetyViolation as exc:
            assert exc.check == "stopping" and exc.joint == "shoulder_pitch"
            assert "cannot stop before its safe limit" in str(exc)
            break
        robot.wait_tick()
    else:
        pytest.fail("the guard let the joint run into its limit")
    # and the brake from the last accepted state stops inside the range
    for _ in range(guard.stopping_ticks_bound()):
        guard.command_arm(guard.brake_command())
        robot.wait_tick()
        if guard.at_rest:
            break
    assert guard.at_rest and robot.read_arm()[0] <= LIM[0, 1]


def test_guard_tick_accounting():
    guard, robot = guard_at()
    d = np.array([0.0, 0.0, 0.0, 0.004])  # 0.48 rad/s per tick: 57.6 rad/s^2 from rest
    guard.command_arm(Q0 + d)
    guard.command_arm(Q0 + 0.5 * d)  # the same tick: replaces it, checked against rest at Q0
    robot.wait_tick()
    np.testing.assert_allclose(guard.last_arm_command, Q0 + 0.5 * d)
    robot.wait_tick()  # a tick without a command: the robot held it, the next starts from rest
    np.testing.assert_array_equal(guard.arm_velocity_rad_s, np.zeros(4))
    guard.command_arm(Q0 + 1.5 * d)
    robot.wait_tick()
    robot._ticks = 0  # the clock went back (a reset): the guard starts again from the reading
    guard.command_arm(robot.read_arm())
    assert guard.violation_count == 0


def test_guard_checks_readings_and_forwards_the_rest():
    class Broken(KinematicRobot):
        def read_arm(self):
            return np.array([np.nan, 0.0, 0.0, 0.0])

    guard = GuardedRobot(Broken())
    with pytest.raises(RobotError, match="arm reading is not finite"):
        guard.read_arm()
    ok = GuardedRobot(KinematicRobot())
    assert isinstance(ok, Robot)
    ok.set_hand(True)
    assert ok.hand_closed is True  # forwarded to the robot
    assert guarded(ok) is ok and guarded(KinematicRobot()) is not ok
    with pytest.raises(RobotError, match="already guarded"):
        GuardedRobot(ok)
    with pytest.raises(SafetyViolation, match=r"head_tilt at 0\.5000 rad is above") as info:
        ok.command_head([0.0, 0.5])
    assert info.value.part == "head"
    with pytest.raises(SafetyViolation, match="expected 2 joint angles"):
        ok.command_head([0.0, 0.0, 0.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"margin_rad": -0.1}, "margin_rad"),
        ({"margin_rad": float("nan")}, "margin_rad"),
        ({"max_velocity_rad_s": 0.0}, "positive"),
        ({"max_acceleration_rad_s2": (1.0, float("inf"))}, "finite"),
    ],
)
def test_safety_limits_validation(kwargs, match):
    with pytest.raises(RobotError, match=match):
        SafetyLimits(**kwargs)


def test_guard_limits_need_the_joint_count_and_a_range():
    with pytest.raises(RobotError, match="4 numbers"):
        GuardedRobot(KinematicRobot(), SafetyLimits(max_velocity_rad_s=(1.0, 2.0)))
    with pytest.raises(RobotError, match="no safe range for shoulder_roll"):
        GuardedRobot(KinematicRobot(), SafetyLimits(margin_rad=1.0))


class SixJointKinematics:
    """A 6-joint arm with its own speed limits (the guard takes them from here)."""

    joint_names = tuple(f"j{i}" for i in range(6))
    head_joint_names = ("pan", "tilt")
    joint_limits = np.array([[-2.0, 2.0]] * 6)
    head_limits = np.array([[-1.0, 1.0], [-0.5, 0.5]])
    velocity_limits_rad_s = (1.0, 1.0, 2.0, 2.0, 3.0, 3.0)
    acceleration_limits_rad_s2 = 50.0


class SixJointRobot:
    kinematics = SixJointKinematics()
    control_rate_hz = 100.0

    def __init__(self):
        self.ticks = 0
        self.q = np.zeros(6)
        self.sent = []

    @property
    def time_s(self):
        return self.ticks / 100.0

    def read_arm(self):
        return self.q.copy()

    def read_head(self):
        return np.zeros(2)

    def command_arm(self, q):
        self.sent.append(q)
        self.q = q

    def wait_tick(self):
        self.ticks += 1


def test_guard_works_for_any_number_of_joints():
    robot = SixJointRobot()
    guard = GuardedRobot(robot)
    np.testing.assert_array_equal(guard.max_velocity_rad_s, [1, 1, 2, 2, 3, 3])
    np.testing.assert_array_equal(guard.max_acceleration_rad_s2, np.full(6, 50.0))
    assert guard.n_joints == 6
    with pytest.raises(SafetyViolation, match="expected 6 joint angles"):
        guard.command_arm(np.zeros(4))
    with pytest.raises(SafetyViolation, match="j4 is nan"):
        guard.command_arm([0, 0, 0, 0, np.nan, 0])
    v = np.array([0.4, 0.4, 0.4, 0.4, 0.4, 0.4])  # 40 rad/s^2 from rest
    guard.command_arm(v * 0.01)
    robot.wait_tick()
    with pytest.raises(SafetyViolation, match=r"j0 would move at 1\.200 rad/s"):
        guard.command_arm(v * 0.01 + np.array([0.012, 0, 0, 0, 0, 0]))
    for _ in range(guard.stopping_ticks_bound(0.5)):
        guard.command_arm(guard.brake_command(0.5))
        robot.wait_tick()
    assert guard.at_rest and len(robot.sent) > 1


# --------------------------------------------------------------------------- property


def _drive(guard, robot, actions):
    """Feed a random command sequence; return the commands that reached the robot per tick."""
    for kind, x in actions:
        q = guard.last_arm_command
        q = robot.read_arm() if q is None else q
        if kind == "step":  # a random step of up to 1.5 x the velocity limit
            cmd = q + np.asarray(x) * VMAX * DT * 1.5
        elif kind == "jump":
            cmd = np.asarray(x) * 3.0
        elif kind == "nan":
            cmd = q.copy()
            cmd[int(abs(x[0]) * 3.99)] = np.nan
        elif kind == "brake":
            cmd = guard.brake_command(abs(float(x[0])))
        else:  # skip the tick
            cmd = None
        if cmd is not None:
            try:
                guard.command_arm(cmd)
            except SafetyViolation:
                guard.command_arm(guard.brake_command(0.75))  # a stop is always possible
        robot.wait_tick()


vec = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4)
action = st.tuples(st.sampled_from(["step", "step", "step", "jump", "nan", "brake", "skip"]), vec)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    start=st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4),
    actions=st.lists(action, min_size=1, max_size=60),
)
def test_property_what_reaches_the_robot_is_always_safe(start, actions):
    q0 = LIM[:, 0] + np.asarray(start) * (LIM[:, 1] - LIM[:, 0])
    robot = RecordingRobot(q0_rad=q0)
    guard = GuardedRobot(robot)
    _drive(guard, robot, actions)
    # then a safe stop: every braking command passes, and it ends at rest within the bound
    for _ in range(guard.stopping_ticks_bound(0.75)):
        if guard.at_rest:
            break
        guard.command_arm(guard.brake_command(0.75))
        robot.wait_tick()
    assert guard.at_rest
    robot.wait_tick()
    received = np.array([q for _, q in robot.received]).reshape(-1, 4)
    assert np.all(np.isfinite(received))
    assert np.all(received >= LIM[:, 0] - 1e-9) and np.all(received <= LIM[:, 1] + 1e-9)
    by_tick = dict(robot.applied)
    current, v_prev = q0.copy(), np.zeros(4)
    for k in range(robot.tick):
        new = by_tick.get(k, current)
        v = (new - current) / DT if k in by_tick else np.zeros(4)
        assert np.all(np.abs(v) <= VMAX * (1 + 1e-9) + 1e-9)
        assert np.all(np.abs(v - v_prev) / DT <= AMAX * (1 + 1e-9) + 1e-6)
        current, v_prev = new, v


# --------------------------------------------------------------------------- log memory


def test_log_does_not_allocate_the_time_limit_up_front():
    ctl = ReachController(KinematicRobot(), LineSkill(), KnownTargetEstimator(TARGET),
                          ReachConfig(max_time_s=3600.0))  # fmt: skip
    assert ctl.log.capacity <= LOG_INITIAL_ROWS
    assert ctl.log.nbytes < 1_000_000  # one hour at 120 Hz would be 140 MB
    with pytest.raises(ReachError, match="at most 3600 s"):
        ReachConfig(max_time_s=1e7)
    with pytest.raises(ReachError, match="capacity"):
        ReachLog(10**9, 120.0)
    log = ReachLog(4, 120.0)
    nan3 = np.full(3, np.nan)
    tick = ReachTick(0.0, Phase.SEARCH, nan3, None, None, nan3, Q0, Q0, None, np.zeros(2),
                     0.0, 0.0, 0.0, 0.0)  # fmt: skip
    for _ in range(17):
        log.record(tick)
    assert (len(log), log.capacity) == (17, 32)  # doubling: 4, 8, 16, 32


def test_run_argument_is_bounded():
    ctl = ReachController(KinematicRobot(), LineSkill(), KnownTargetEstimator(TARGET))
    with pytest.raises(ReachError, match="max_time_s"):
        ctl.run(max_time_s=1e9)
    with pytest.raises(ReachError, match="max_time_s"):
        ctl.run(max_time_s=float("nan"))


# --------------------------------------------------------------------------- more parts of a tick


def test_goal_beyond_a_joint_limit_is_held_at_the_limit():
    """As the robots always clipped: the plan past the elbow's limit is commanded at it."""

    class BeyondSkill(LineSkill):
        def dmp(self, target):
            goal = KIN.inverse_kinematics(np.asarray(target, dtype=float))
            goal[3] = LIM[3, 0] - 0.05  # 5 cm-rad past the elbow's lower limit
            s = np.linspace(0.0, 1.0, round(self.duration_s / DT) + 1)[:, None]
            path = Q0 + (goal - Q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
            return DMP.fit(path, DT, integrator="euler")

    robot = RecordingRobot()
    ctl = ReachController(robot, BeyondSkill(), KnownTargetEstimator(TARGET))
    out = ctl.run()
    assert out.success, out.reason
    assert ctl.robot.violation_count == 0
    held = [e for e in ctl.log.events if e.get("event") == "held_at_joint_limit"]
    assert held and held[0]["joint"] == "elbow"
    received = np.array([q for _, q in robot.received])
    assert received[:, 3].min() == LIM[3, 0]  # at the limit, never beyond
    assert_safe(robot)


def test_truth_callable_raising_is_a_fault():
    calls = {"n": 0}

    def truth(robot):
        calls["n"] += 1
        if calls["n"] == 100:
            raise KeyError("ball")
        return TARGET

    robot = RecordingRobot()
    out = ReachController(robot, LineSkill(), KnownTargetEstimator(TARGET), truth=truth).run()
    assert out.stop_kind == "fault" and "KeyError" in out.reason
    assert_safe(robot)


def test_clock_failing_ends_in_a_bounded_run():
    class NoClock(RecordingRobot):
        broken = False

        @property
        def time_s(self):
            if self.broken:
                raise RuntimeError("clock lost")
            return self._ticks / self._rate

    robot = NoClock()
    ctl = ReachController(robot, LineSkill(), KnownTargetEstimator(TARGET))
    for _ in range(150):
        ctl.step()
        robot.wait_tick()
    robot.broken = True
    out = ctl.run()
    assert out.stop_kind == "fault" and "clock lost" in out.reason
    received = np.array([q for _, q in robot.received])
    assert np.all(np.isfinite(received))
    assert out.ticks < 150 + 20
