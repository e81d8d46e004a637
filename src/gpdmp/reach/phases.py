"""The controller's phases (:class:`ReachPhase`) and one handler per phase.

A run visits SEARCH (head scan until the object is seen), SERVO (centre it in
the right camera, paper eqs. 12-13), ESTIMATE (collect and filter estimates),
CHECK (workspace and the skill's answer), REACH (play the DMP, follow the
object), GRASP (close the hand), RETURN (back to the initial posture) and DONE;
or it ends in STOPPED with a reason (a safe stop that brakes the arm to rest).

Each phase has a :class:`PhaseHandler` that owns the phase's own state; its
:meth:`~PhaseHandler.step` runs one control tick of the phase on the shared
:class:`gpdmp.reach.context.ReachContext` and returns the next phase (itself
to stay, or a :class:`Transition` carrying the event's details). A handler
that stops calls :meth:`~gpdmp.reach.context.ReachContext.stop`, which enters
STOPPED at once.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from gpdmp.reach.movement import Movement
from gpdmp.reach.query import goal_of

if TYPE_CHECKING:
    from gpdmp.reach.context import ReachContext
    from gpdmp.reach.log import ReachLog

__all__ = [
    "CheckHandler",
    "EstimateHandler",
    "GraspHandler",
    "HoldHandler",
    "Observation",
    "Phase",
    "PhaseHandler",
    "ReachHandler",
    "ReachPhase",
    "ReturnHandler",
    "SearchHandler",
    "ServoHandler",
    "Transition",
    "phase_handlers",
]


class ReachPhase(enum.IntEnum):
    """The controller's phases, in the order a successful run visits them (alias ``Phase``).

    The values are the codes of the log's ``phase`` column.
    """

    SEARCH = 0
    SERVO = 1
    ESTIMATE = 2
    CHECK = 3
    REACH = 4
    GRASP = 5
    RETURN = 6
    DONE = 7
    STOPPED = 8

    @property
    def uses_vision(self) -> bool:
        """Whether the target is estimated in this phase (the eyes work until the hand has it)."""
        return self in _USES_VISION

    @property
    def checks_target_speed(self) -> bool:
        """Whether a target moving too fast stops the run in this phase (the reach is planned or under way)."""
        return self in _CHECKS_TARGET_SPEED

    @property
    def moves_to_target(self) -> bool:
        """Whether the arm plays the skill's movement toward the target in this phase."""
        return self is ReachPhase.REACH

    @property
    def is_final(self) -> bool:
        """Whether the run has ended (DONE or STOPPED): the arm is held (after braking)."""
        return self in _FINAL


Phase = ReachPhase

_USES_VISION = frozenset(
    {ReachPhase.SEARCH, ReachPhase.SERVO, ReachPhase.ESTIMATE, ReachPhase.CHECK, ReachPhase.REACH}
)
_CHECKS_TARGET_SPEED = frozenset({ReachPhase.ESTIMATE, ReachPhase.CHECK, ReachPhase.REACH})
_FINAL = frozenset({ReachPhase.DONE, ReachPhase.STOPPED})


@dataclass(frozen=True)
class Transition:
    """The next phase and the details its phase-change event records."""

    phase: ReachPhase
    info: Mapping[str, Any] = field(default_factory=dict)


def to(phase: ReachPhase, **info: Any) -> Transition:
    """A :class:`Transition` to ``phase`` whose event records ``info``."""
    return Transition(phase, info)


@dataclass(frozen=True, slots=True)
class Observation:
    """What a tick read before its phase ran: the sighting and the measured joints."""

    seen: bool
    head_rad: np.ndarray
    q_meas_rad: np.ndarray
    q_meas_prev_rad: np.ndarray


class PhaseHandler:
    """One phase's behaviour and state; the base holds the phase (no state, no work)."""

    phase: ReachPhase

    def enter(self, ctx: ReachContext, obs: Observation) -> None:
        """Called in the tick the phase is entered, after its event is logged."""

    def step(self, ctx: ReachContext, obs: Observation) -> ReachPhase | Transition:
        """One tick of the phase; returns the next phase (its own phase to stay)."""
        return self.phase

    def on_skill_swap(self, ctx: ReachContext) -> None:
        """A new skill became current at this tick."""


class HoldHandler(PhaseHandler):
    """DONE and STOPPED: hold the arm (a stopped arm is braked by the controller first)."""

    def __init__(self, phase: ReachPhase) -> None:
        self.phase = phase


class SearchHandler(PhaseHandler):
    """SEARCH: scan the head row by row until the object is seen; not found in time stops."""

    phase = ReachPhase.SEARCH

    def __init__(self) -> None:
        self.scan_dir = -1.0  # look right first: the right arm works there
        self.scan_row = 0

    def step(self, ctx: ReachContext, obs: Observation) -> ReachPhase | Transition:
        cfg = ctx.config
        if obs.seen:
            return ReachPhase.SERVO
        if ctx.in_phase_s > cfg.search_timeout_s:
            return ctx.stop(
                "not_found", f"target not found within {cfg.search_timeout_s:g} s of search"
            )
        lim = ctx.robot.head_range_rad
        tilts = cfg.search_tilts_rad
        tilt = float(np.clip(tilts[self.scan_row % len(tilts)], lim[1, 0], lim[1, 1]))
        head_cmd = ctx.commands.head_cmd
        pan = float(head_cmd[0]) + self.scan_dir * cfg.search_speed_rad_s * ctx.dt
        if pan >= lim[0, 1] or pan <= lim[0, 0]:
            pan = float(np.clip(pan, lim[0, 0], lim[0, 1]))
            self.scan_dir = -self.scan_dir
            self.scan_row += 1
        ctx.commands.head_cmd = ctx.limit_head(np.array([pan, tilt]))
        return ReachPhase.SEARCH


class ServoHandler(PhaseHandler):
    """SERVO: centre the object in the right camera (eqs. 12-13); lost for too long: SEARCH."""

    phase = ReachPhase.SERVO

    def __init__(self) -> None:
        self.centred = 0

    def enter(self, ctx: ReachContext, obs: Observation) -> None:
        """Start counting centred ticks, and take the first servo step in this tick."""
        self.centred = 0
        ctx.servo_head(obs.head_rad, ctx.tracker.filter.position)

    def step(self, ctx: ReachContext, obs: Observation) -> ReachPhase | Transition:
        cfg = ctx.config
        if ctx.tracker.lost_for_s(ctx.now) > cfg.lost_timeout_s:
            ctx.tracker.filter.initialized = False
            return to(ReachPhase.SEARCH, note="target lost while servoing")
        if not obs.seen:
            return ReachPhase.SERVO
        previous = ctx.commands.head_cmd.copy()
        off = ctx.servo_head(obs.head_rad, ctx.tracker.filter.position)
        # centred, or as centred as the head's range allows (the command no longer moves it)
        still = float(np.max(np.abs(ctx.commands.head_cmd - previous))) < 1e-3
        self.centred = self.centred + 1 if (off < cfg.centre_tolerance_rad or still) else 0
        if self.centred >= cfg.centre_ticks or ctx.in_phase_s > cfg.servo_timeout_s:
            return ReachPhase.ESTIMATE
        return ReachPhase.SERVO


class EstimateHandler(PhaseHandler):
    """ESTIMATE: collect ``estimate_count`` sightings while servoing; lost: SEARCH (or wait, headless)."""

    phase = ReachPhase.ESTIMATE

    def __init__(self) -> None:
        self.samples = 0

    def enter(self, ctx: ReachContext, obs: Observation) -> None:
        """Start collecting again."""
        self.samples = 0

    def step(self, ctx: ReachContext, obs: Observation) -> ReachPhase | Transition:
        cfg = ctx.config
        tracker = ctx.tracker
        if tracker.lost_for_s(ctx.now) > cfg.lost_timeout_s:
            return self._lost(ctx)
        if not obs.seen:
            return ReachPhase.ESTIMATE
        self.samples += 1
        ctx.servo_head(obs.head_rad, tracker.filter.position)
        if self.samples >= cfg.estimate_count:
            return to(ReachPhase.CHECK, target_m=tracker.filter.best.tolist())
        return ReachPhase.ESTIMATE

    def _lost(self, ctx: ReachContext) -> ReachPhase | Transition:
        cfg = ctx.config
        tracker = ctx.tracker
        if ctx.has_head:
            tracker.filter.initialized = False
            return to(ReachPhase.SEARCH, note="target lost while estimating")
        # no head to search with: keep looking with the fixed cameras
        if tracker.filter.initialized:
            tracker.filter.initialized = False
            self.samples = 0
            ctx.event("target lost while estimating")
        if ctx.now - max(ctx.phase_start_s, tracker.last_seen_s) > cfg.search_timeout_s:
            return ctx.stop(
                "not_found", f"target not seen by the cameras within {cfg.search_timeout_s:g} s"
            )
        return ReachPhase.ESTIMATE


class ReachHandler(PhaseHandler):
    """REACH: play the DMP, move its goal with the object, hand over to GRASP once converged.

    Owns the movement, the target of its current goal (logged every tick), the
    count of goal changes and where the reach ended (for the outcome).
    """

    phase = ReachPhase.REACH

    def __init__(self, arm_range_rad: np.ndarray) -> None:
        self._lo = arm_range_rad[:, 0].copy()
        self._hi = arm_range_rad[:, 1].copy()
        self.movement: Movement | None = None
        self.goal_target_m = np.full(3, np.nan)
        self.goal_changes = 0
        #: The tick (= log row) of the last reach command, once converged.
        self.end_tick: int | None = None
        self._clip_noted = False

    def start(self, movement: Movement, target_m: np.ndarray) -> None:
        """The movement to play, planned for ``target_m`` (3,)."""
        self.movement = movement
        self.goal_target_m[:] = target_m

    @property
    def goal_rad(self) -> np.ndarray | None:
        """The filtered goal in use (rad), None before the movement starts."""
        return None if self.movement is None else self.movement.goal

    def step(self, ctx: ReachContext, obs: Observation) -> ReachPhase | Transition:
        cfg = ctx.config
        tracker = ctx.tracker
        mv = self.movement
        assert mv is not None
        lost = tracker.lost_for_s(ctx.now)
        if lost > cfg.lost_timeout_s:
            return ctx.stop(
                "target_lost",
                f"target not seen for {lost:.2f} s (limit {cfg.lost_timeout_s:g} s); holding the arm",
            )
        if obs.seen:
            ctx.servo_head(obs.head_rad, tracker.filter.position)
            if self._off_goal_m(ctx) > cfg.goal_update_threshold_m:
                self.new_goal(ctx, tracker.filter.best.copy(), "goal_change")
                if ctx.phase is not ReachPhase.REACH:
                    return ctx.phase
        plan = np.asarray(mv.step(obs.q_meas_rad), dtype=float)
        self._command(ctx, plan)
        if mv.t_s < mv.duration_s:
            return ReachPhase.REACH
        if self._converged(ctx, obs, plan):
            self.end_tick = ctx.tick
            ctx.robot.set_hand(True)
            return ReachPhase.GRASP
        if mv.t_s > cfg.max_reach_factor * mv.duration_s:
            return ctx.stop(
                "not_converged",
                f"reach did not converge within {cfg.max_reach_factor:g} x its duration; "
                "holding the arm",
            )
        return ReachPhase.REACH

    def _off_goal_m(self, ctx: ReachContext) -> float:
        d = ctx.tracker.filter.best - self.goal_target_m
        return math.sqrt(float(d @ d))

    def _command(self, ctx: ReachContext, plan: np.ndarray) -> None:
        """Command the plan, held at the joint limits (the guard checks speed and acceleration)."""
        q_cmd = np.clip(plan, self._lo, self._hi)
        ctx.commands.q_cmd = q_cmd
        if not self._clip_noted and np.any(np.isfinite(plan) & (q_cmd != plan)):
            self._clip_noted = True
            j = int(np.argmax(np.abs(q_cmd - plan)))
            ctx.event(
                "held_at_joint_limit",
                joint=ctx.kinematics.joint_names[j],
                planned_rad=float(plan[j]),
                commanded_rad=float(q_cmd[j]),
            )

    def _converged(self, ctx: ReachContext, obs: Observation, plan: np.ndarray) -> bool:
        """At the goal, the plan and the measured arm at rest (a lagging arm is waited for), the target settled."""
        cfg = ctx.config
        mv = self.movement
        assert mv is not None
        err = np.max(np.abs(plan - mv.target_goal))
        speed = np.max(np.abs(mv.velocity))
        arm_speed = np.max(np.abs(obs.q_meas_rad - obs.q_meas_prev_rad)) / ctx.dt
        settled_target = self._off_goal_m(ctx) <= cfg.goal_update_threshold_m
        return bool(
            err < cfg.converge_tolerance_rad
            and speed < cfg.converge_speed_rad_s
            and arm_speed < cfg.converge_speed_rad_s
            and settled_target
        )

    def new_goal(self, ctx: ReachContext, target_m: np.ndarray, why: str) -> None:
        """Query the skill for ``target_m``; only the goal of the answer moves the DMP."""
        answer = ctx.query(target_m)
        if answer is None or self.movement is None:
            return
        goal = goal_of(answer.dmp)
        self.movement.set_goal(goal)
        self.goal_target_m[:] = target_m
        self.goal_changes += 1
        ctx.event(why, target_m=target_m.tolist(), goal_rad=goal.tolist())

    def on_skill_swap(self, ctx: ReachContext) -> None:
        """Query the current target again with the new skill (the goal moves through the filter)."""
        if self.movement is not None:
            self.new_goal(ctx, self.goal_target_m.copy(), "goal_change_new_skill")


class CheckHandler(PhaseHandler):
    """CHECK: ask the skill for the filtered target; an accepted answer starts the REACH."""

    phase = ReachPhase.CHECK

    def __init__(self, reach: ReachHandler) -> None:
        self._reach = reach

    def step(self, ctx: ReachContext, obs: Observation) -> ReachPhase | Transition:
        cfg = ctx.config
        target = ctx.tracker.filter.best.copy()
        answer = ctx.query(target)
        if answer is None:
            return ReachPhase.STOPPED
        dmp = answer.dmp
        if answer.slow_factor != 1.0:
            slowed = float(dmp.duration) * answer.slow_factor
            if not slowed <= cfg.max_time_s:
                return ctx.stop(
                    "query_refused",
                    f"skill answer refused: the slowed duration {slowed:.2f} s is above the "
                    f"run's time limit {cfg.max_time_s:g} s",
                )
        movement = Movement(dmp, ctx.commands.q_cmd, ctx.dt, cfg, answer.slow_factor)
        self._reach.start(movement, target)
        info: dict[str, Any] = {}
        if math.isfinite(answer.hand_std_m):
            info = {"hand_std_m": answer.hand_std_m, "slow_factor": answer.slow_factor}
        return to(
            ReachPhase.REACH,
            target_m=target.tolist(),
            goal_rad=goal_of(dmp).tolist(),
            duration_s=movement.duration_s,
            **info,
        )


class ReturnHandler(PhaseHandler):
    """RETURN: replay the reach's commanded path backwards to the start posture, then DONE."""

    phase = ReachPhase.RETURN

    def __init__(self) -> None:
        self.path: np.ndarray | None = None
        self._k = 0.0

    @staticmethod
    def path_back(log: ReachLog, q_start: np.ndarray) -> np.ndarray:
        """The reach's commanded path without its settling tail, reversed, ending at ``q_start``."""
        sl = log.phase_slice(ReachPhase.REACH)
        path = log.q_cmd_rad[sl]
        moving = np.flatnonzero(np.max(np.abs(path - path[-1]), axis=1) > 1e-4)
        last = int(moving[-1]) + 1 if moving.size else 0
        return np.vstack([path[: last + 1][::-1], q_start[None, :]])

    def start(self, path: np.ndarray) -> None:
        """The path to play, (k, n) joint angles."""
        self.path = path
        self._k = 0.0

    def step(self, ctx: ReachContext, obs: Observation) -> ReachPhase | Transition:
        path = self.path
        assert path is not None
        self._k += 1.0 / ctx.config.return_ticks_factor
        k = self._k
        if k >= path.shape[0] - 1:
            ctx.commands.q_cmd = path[-1].copy()
            ctx.reason = "done"
            return ReachPhase.DONE
        i = int(k)
        s = k - i
        ctx.commands.q_cmd = path[i] + s * (path[i + 1] - path[i])
        return ReachPhase.RETURN


class GraspHandler(PhaseHandler):
    """GRASP: the hand closed (by REACH), wait ``grasp_ticks``, then plan the RETURN."""

    phase = ReachPhase.GRASP

    def __init__(self, back: ReturnHandler) -> None:
        self._back = back
        self.ticks = 0

    def enter(self, ctx: ReachContext, obs: Observation) -> None:
        """Start waiting."""
        self.ticks = 0

    def step(self, ctx: ReachContext, obs: Observation) -> ReachPhase | Transition:
        self.ticks += 1
        if self.ticks < ctx.config.grasp_ticks:
            return ReachPhase.GRASP
        path = ReturnHandler.path_back(ctx.log, ctx.commands.q_start)
        self._back.start(path)
        return to(ReachPhase.RETURN, samples=int(path.shape[0]))


def phase_handlers(reach: ReachHandler) -> dict[ReachPhase, PhaseHandler]:
    """A fresh handler for every phase of one run, around its REACH handler."""
    back = ReturnHandler()
    handlers: list[PhaseHandler] = [
        SearchHandler(),
        ServoHandler(),
        EstimateHandler(),
        CheckHandler(reach),
        reach,
        GraspHandler(back),
        back,
        HoldHandler(ReachPhase.DONE),
        HoldHandler(ReachPhase.STOPPED),
    ]
    return {h.phase: h for h in handlers}
