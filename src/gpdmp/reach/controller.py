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

:class:`ReachController` runs against any :class:`gpdmp.robot.protocols.Robot`, one
tick at a time, through two small interfaces:

* a *skill*: any object with ``query(target_m)`` returning a DMP (or an object
  with a ``.dmp``), e.g. :class:`gpdmp.learning.skill.Skill`; its workspace is checked with
  ``skill.contains(p)`` or ``skill.workspace.contains(p)`` when it has one;
* a *target estimator* (:class:`gpdmp.reach.estimators.TargetEstimator`):
  ``estimate(robot)`` returns the object's position in the base frame (metres)
  or ``None`` when it is not seen.

The controller is a small loop over parts of one idea each: the phases and
their handlers (:mod:`gpdmp.reach.phases`), the shared context
(:mod:`gpdmp.reach.context`), the target tracker (:mod:`gpdmp.reach.tracking`),
the guarded commands (:mod:`gpdmp.reach.commands`), the skill's answer
(:mod:`gpdmp.reach.query`), the log (:mod:`gpdmp.reach.log`) and the outcome
(:mod:`gpdmp.reach.outcome`). The names other modules import from
``gpdmp.reach.controller`` are importable from here too.

Safety: the controller always talks to the robot through a
:class:`gpdmp.robot.safety.GuardedRobot` (it wraps the robot it is given unless it is
already guarded): no command that is not finite, outside the joint ranges, too
fast or accelerating too hard is ever sent. A refused command (stop kind
``"safety"``) and any exception during a tick (``"fault"``: the estimator, the
robot's readings, images or commands, the skill) end in the same braking stop;
:meth:`ReachController.step` and :meth:`ReachController.run` do not raise for
them: the outcome reports the reason and keeps the exception
(:attr:`ReachOutcome.error`).

Every run is logged in a :class:`gpdmp.reach.log.ReachLog` (per tick: time, phase,
estimates, true target when known, commanded and measured joints, head, goal,
timing), savable as ``.npz`` or JSON, and convertible to a
:class:`gpdmp.learning.database.Demonstration` for successful reaches (the paper's
"improves with time").

Examples
--------
Any object with ``query(target) -> DMP`` is a skill; here one fixed movement:

>>> import numpy as np
>>> from gpdmp.core.dmp import DMP
>>> from gpdmp.robot.protocols import KinematicRobot
>>> from gpdmp.reach import KnownTargetEstimator, ReachController
>>> robot = KinematicRobot()
>>> target = np.array([0.2, -0.15, 0.05])                     # metres, base frame
>>> q0, goal = robot.read_arm(), robot.kinematics.inverse_kinematics(target)
>>> s = np.linspace(0.0, 1.0, 145)[:, None]                   # 1.2 s at 120 Hz
>>> dmp = DMP.fit(q0 + (goal - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5), 1 / 120)
>>> class OneMovement:
...     def query(self, target_m):
...         return dmp
>>> outcome = ReachController(robot, OneMovement(), KnownTargetEstimator(target)).run()
>>> outcome.success, outcome.final_error_m < 1e-3
(True, True)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gpdmp.errors import ReachError
from gpdmp.reach.config import MAX_RUN_TIME_S, ReachConfig
from gpdmp.reach.context import ReachContext
from gpdmp.reach.estimators import KnownTargetEstimator, StereoEstimator, TargetEstimator
from gpdmp.reach.filter import AlphaBetaFilter
from gpdmp.reach.head_camera import HeadCamera
from gpdmp.reach.log import (
    LOG_FORMAT_VERSION,
    LOG_INITIAL_ROWS,
    LOG_MAX_INITIAL_ROWS,
    ReachLog,
    ReachTick,
)
from gpdmp.reach.movement import slow_factor
from gpdmp.reach.outcome import STOP_KINDS, ReachOutcome, final_errors
from gpdmp.reach.phases import (
    Observation,
    Phase,
    ReachHandler,
    ReachPhase,
    Transition,
    phase_handlers,
)
from gpdmp.reach.query import check_skill_joints
from gpdmp.reach.target_path import (
    MAX_PATH_POSITION_M,
    MAX_PATH_TIME_S,
    MIN_WAYPOINT_STEP_S,
    TargetPath,
)
from gpdmp.reach.timing import TickTiming
from gpdmp.reach.tracking import TargetTracker
from gpdmp.robot.protocols import Robot
from gpdmp.robot.safety import GuardedRobot, guarded

__all__ = [
    "LOG_FORMAT_VERSION",
    "LOG_INITIAL_ROWS",
    "LOG_MAX_INITIAL_ROWS",
    "MAX_PATH_POSITION_M",
    "MAX_PATH_TIME_S",
    "MAX_RUN_TIME_S",
    "MIN_WAYPOINT_STEP_S",
    "STOP_KINDS",
    "AlphaBetaFilter",
    "HeadCamera",
    "KnownTargetEstimator",
    "Phase",
    "ReachConfig",
    "ReachController",
    "ReachLog",
    "ReachOutcome",
    "ReachPhase",
    "ReachTick",
    "StereoEstimator",
    "TargetEstimator",
    "TargetPath",
    "TickTiming",
    "slow_factor",
]


class ReachController:
    """The paper's reaching behaviour as a 120 Hz state machine over any :class:`Robot`.

    Parameters
    ----------
    robot
        Any :class:`gpdmp.robot.protocols.Robot` (its ``control_rate_hz`` sets dt). Unless
        it is a :class:`gpdmp.robot.safety.GuardedRobot` already, it is wrapped in one
        with the default :class:`gpdmp.robot.safety.SafetyLimits` (:attr:`robot` is the
        guard; pass your own ``GuardedRobot(robot, SafetyLimits(...))`` for other
        limits).
    skill
        Object with ``query(target_m)`` -> DMP (or an object with ``.dmp``), e.g.
        :class:`gpdmp.learning.skill.Skill`; workspace via ``contains`` when available.
    estimator
        A :class:`gpdmp.reach.estimators.TargetEstimator`.
    config
        :class:`gpdmp.reach.config.ReachConfig`.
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
        self.kinematics = robot.kinematics
        self._truth = truth if truth is not None else getattr(estimator, "truth", None)
        self._check_skill(skill)
        self._next_skill = skill
        n_head = int(self.robot.head_range_rad.shape[0])
        rate = robot.control_rate_hz
        capacity = min(math.ceil(self.config.max_time_s * rate) + 2, LOG_INITIAL_ROWS)
        self.log = ReachLog(
            capacity, rate, self.kinematics, n_joints=self.robot.n_joints, n_head=n_head
        )
        self.log.meta["config"] = self.config.to_dict()
        self.log.meta["has_head"] = n_head > 0
        tracker = TargetTracker(estimator, self.config)
        self._ctx = ReachContext(self.robot, self.kinematics, self.config, self.log, tracker, skill)
        self._reach = ReachHandler(self.robot.arm_range_rad)
        self._handlers = phase_handlers(self._reach)
        self.outcome: ReachOutcome | None = None
        self._q_meas_prev = self._ctx.commands.q_start.copy()
        self._nan_q = _nan_vector(self.robot.n_joints)
        self._nan_head = _nan_vector(n_head)

    # ------------------------------------------------------------------ public
    @property
    def dt(self) -> float:
        """The control period, seconds (1 / the robot's control rate)."""
        return self._ctx.dt

    @property
    def has_head(self) -> bool:
        """Whether the robot has a moving head (head joints > 0); without one the
        controller skips SEARCH and SERVO and starts in ESTIMATE."""
        return self._ctx.has_head

    @property
    def filter(self) -> AlphaBetaFilter:
        """The filter of the target's estimates."""
        return self._ctx.tracker.filter

    @property
    def phase(self) -> ReachPhase:
        """The current phase."""
        return self._ctx.phase

    @property
    def reason(self) -> str:
        """Why the run stopped ("done" on success, "" while running)."""
        return self._ctx.reason

    @property
    def stop_kind(self) -> str | None:
        """One of :data:`STOP_KINDS` once stopped, else None."""
        return self._ctx.stop_kind

    @property
    def error(self) -> BaseException | None:
        """The exception behind a fault or safety stop (the first one), else None."""
        return self._ctx.error

    @property
    def skill(self) -> Any:
        """The skill in use (a swapped one becomes current at the next tick)."""
        return self._ctx.skill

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
        names = tuple(str(x) for x in getattr(self.kinematics, "joint_names", ()) or ())
        check_skill_joints(skill, self.robot.n_joints, names)

    @property
    def finished(self) -> bool:
        """True once DONE or STOPPED."""
        return self._ctx.finished

    # ------------------------------------------------------------------ the loop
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
        interrupted: KeyboardInterrupt | None = None
        try:
            self._run_until_finished(float(limit))
        except KeyboardInterrupt as exc:
            interrupted = exc
            if not self.finished:
                self._ctx.stop("interrupted", "interrupted (KeyboardInterrupt); braking to rest")
        commands = self._ctx.commands
        # a safe stop brakes the arm to rest (bounded: the guard's braking always ends)
        for _ in range(2 * self.robot.stopping_ticks_bound(commands.decay)):
            if not commands.braking or commands.gave_up:
                break
            self.step()
            commands.wait()
        for _ in range(self.config.tail_ticks):  # log the held arm for a moment
            if commands.gave_up:
                break
            self.step()
            commands.wait()
        self.outcome = self._make_outcome()
        if interrupted is not None:
            raise interrupted
        return self.outcome

    def _run_until_finished(self, limit_s: float) -> None:
        """Step and wait until DONE or STOPPED, or ``limit_s`` of the robot's clock (or ticks)."""
        ctx = self._ctx
        tick_limit = ctx.tick + math.ceil(limit_s * self.robot.control_rate_hz - 1e-9) + 1
        while not self.finished:
            try:
                now = float(self.robot.time_s)
            except Exception as exc:
                ctx.fault(exc)
                return
            if now - ctx.start_s >= limit_s or ctx.tick >= tick_limit:
                ctx.now = now
                ctx.stop("timeout", f"run took longer than {limit_s:g} s")
                return
            self.step()
            ctx.commands.wait()

    def step(self) -> ReachPhase:
        """One control tick: estimate, decide, command the head and the arm. No waiting.

        Never raises for a fault of the robot, the estimator or the skill: the
        tick then ends in (or continues) the braking stop (see the class notes).
        """
        t_begin = time.perf_counter()
        c_begin = time.thread_time()
        ctx = self._ctx
        phase_at_start = ctx.phase
        q_meas, head = self._nan_q, self._nan_head
        ctx.tracker.begin_tick()
        try:
            ctx.now = float(self.robot.time_s)
        except Exception as exc:
            ctx.now += ctx.dt
            ctx.fault(exc)
        try:
            self._take_new_skill()
            q_meas = self.robot.read_arm()
            head = self.robot.read_head()
            self._look()
            self._dispatch(Observation(ctx.tracker.seen, head, q_meas, self._q_meas_prev))
        except Exception as exc:
            ctx.fault(exc)
        # DONE: hold; STOPPED: brake to rest from the last accepted command, then hold
        if ctx.stopped:
            ctx.commands.brake()
        ctx.commands.send()
        self._q_meas_prev = q_meas
        truth, truth_s, truth_cpu_s = self._true_target()
        tracker = ctx.tracker
        tick = ReachTick(
            time_s=ctx.now,
            phase=phase_at_start,
            estimate_m=tracker.estimate_m,
            filtered_m=tracker.filter.best if tracker.filter.initialized else None,
            true_target_m=truth,
            goal_target_m=self._reach.goal_target_m,
            q_cmd_rad=ctx.commands.q_cmd,
            q_meas_rad=q_meas,
            goal_rad=self._reach.goal_rad if phase_at_start.moves_to_target else None,
            head_rad=head,
            target_speed_m_s=tracker.filter.speed_m_s,
            # the controller's own work: everything but the estimator and the truth look-up
            control_s=time.perf_counter() - t_begin - tracker.estimate_s - truth_s,
            control_cpu_s=time.thread_time() - c_begin - tracker.estimate_cpu_s - truth_cpu_s,
            estimate_s=tracker.estimate_s,
        )
        self.log.record(tick)
        ctx.tick += 1
        if self.finished and self.outcome is None:
            self.outcome = self._make_outcome()
        return ctx.phase

    def _take_new_skill(self) -> None:
        """A skill handed over by :meth:`swap_skill` becomes current at this tick boundary."""
        ctx = self._ctx
        skill = self._next_skill
        if skill is not ctx.skill:
            ctx.skill = skill
            ctx.event("skill_swap")
            self._handlers[ctx.phase].on_skill_swap(ctx)

    def _look(self) -> None:
        """The eyes work until the hand has the object; a target too fast for too long stops."""
        ctx = self._ctx
        if ctx.phase.uses_vision and ctx.tracker.look(self.robot, ctx.tick, ctx.now):
            reason = ctx.tracker.too_fast(ctx.phase)
            if reason is not None:
                ctx.stop("target_too_fast", reason)

    def _dispatch(self, obs: Observation) -> None:
        """Run the current phase's handler; enter the phase it returns (a stop inside wins)."""
        ctx = self._ctx
        phase = ctx.phase
        nxt = self._handlers[phase].step(ctx, obs)
        if ctx.phase is not phase:  # the handler stopped the run
            return
        nxt_phase, info = (nxt.phase, nxt.info) if isinstance(nxt, Transition) else (nxt, {})
        if nxt_phase is not phase:
            ctx.enter(nxt_phase, **info)
            self._handlers[nxt_phase].enter(ctx, obs)

    def _true_target(self) -> tuple[np.ndarray | None, float, float]:
        """The true target (or None) and the wall and CPU seconds its look-up took."""
        if self._truth is None:
            return None, 0.0, 0.0
        truth = None
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            truth = self._truth(self.robot)
        except Exception as exc:  # the next tick brakes
            self._ctx.fault(exc)
        return truth, time.perf_counter() - t0, time.thread_time() - c0

    def _make_outcome(self) -> ReachOutcome:
        ctx = self._ctx
        err_true, err_est = final_errors(self.log, self.kinematics, self._reach.end_tick)
        target = None
        if self.filter.initialized:
            target = tuple(float(v) for v in self.filter.best)
        success = ctx.phase is ReachPhase.DONE
        reason = "done" if success else ctx.reason
        goal_changes = self._reach.goal_changes
        self.log.meta.update(
            success=success,
            reason=reason,
            stop_kind=ctx.stop_kind,
            final_error_mm=None if err_true is None else err_true * 1e3,
            final_error_to_estimate_mm=None if err_est is None else err_est * 1e3,
            goal_changes=goal_changes,
        )
        if ctx.error is not None:
            self.log.meta["error"] = f"{type(ctx.error).__name__}: {ctx.error}"
        return ReachOutcome(
            success=success,
            phase=ctx.phase,
            reason=reason,
            stop_kind=ctx.stop_kind,
            final_error_m=err_true,
            final_error_to_estimate_m=err_est,
            target_m=target,  # type: ignore[arg-type]
            goal_changes=goal_changes,
            ticks=self.log.n,
            timing=self.log.timing(),
            error=ctx.error,
        )


def _nan_vector(n: int) -> np.ndarray:
    """A read-only NaN vector (n,): what a tick whose reading failed logs."""
    out = np.full(n, np.nan)
    out.setflags(write=False)
    return out
