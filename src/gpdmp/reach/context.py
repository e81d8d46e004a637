"""What the phase handlers of one run share (:class:`ReachContext`).

The guarded robot and its kinematics, the settings, the clock (time and tick),
the current phase and how the run stopped, the target tracker, the commands,
the skill, the log, and the helpers every phase uses: logging an event,
entering a phase, the safe stop, asking the skill, servoing the head.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from gpdmp.reach.commands import GuardedCommands
from gpdmp.reach.config import ReachConfig
from gpdmp.reach.head_camera import HeadCamera
from gpdmp.reach.log import ReachLog
from gpdmp.reach.phases import ReachPhase
from gpdmp.reach.query import Answer, ask_skill
from gpdmp.reach.tracking import TargetTracker
from gpdmp.robot.safety import GuardedRobot

__all__ = ["ReachContext"]


class ReachContext:
    """The shared state of one run and the helpers of its phases.

    Parameters
    ----------
    robot
        The guard around the robot (every command goes through it).
    kinematics
        The robot's kinematic model.
    config
        The run's settings.
    log
        The run's log (events are appended here).
    tracker
        The target tracker (estimator and filter).
    skill
        The skill in use (replaced at a tick boundary by the controller).
    """

    def __init__(
        self,
        robot: GuardedRobot,
        kinematics: Any,
        config: ReachConfig,
        log: ReachLog,
        tracker: TargetTracker,
        skill: Any,
    ) -> None:
        self.robot = robot
        self.kinematics = kinematics
        self.config = config
        self.log = log
        self.tracker = tracker
        self.skill = skill
        self.dt = 1.0 / float(robot.control_rate_hz)
        #: Whether the robot has a moving head; without one SEARCH and SERVO are skipped.
        self.has_head = int(robot.head_range_rad.shape[0]) > 0
        self.camera: HeadCamera | None = None
        if self.has_head and hasattr(kinematics, "camera_pose"):
            self.camera = HeadCamera(kinematics, "right")
        self.direction: Callable[[Any], Any] | None = getattr(
            tracker.estimator, "right_direction", None
        )
        self.tick = 0
        self.now = float(robot.time_s)
        self.start_s = self.now
        self.phase = ReachPhase.SEARCH if self.has_head else ReachPhase.ESTIMATE
        self.phase_start_s = self.now
        self.reason = ""
        self.stop_kind: str | None = None
        #: The exception behind a fault or safety stop (the first one), else None.
        self.error: BaseException | None = None
        self.commands = GuardedCommands(robot, config, self.dt, self)

    # ------------------------------------------------------------------ state
    @property
    def finished(self) -> bool:
        """True once DONE or STOPPED."""
        return self.phase.is_final

    @property
    def stopped(self) -> bool:
        """True in the safe stop (STOPPED)."""
        return self.phase is ReachPhase.STOPPED

    @property
    def in_phase_s(self) -> float:
        """Seconds since the current phase was entered."""
        return self.now - self.phase_start_s

    # ------------------------------------------------------------------ events, phases, stops
    def event(self, name: str, **info: Any) -> None:
        """Log an event of this tick (``{"tick", "time_s", "event": name, **info}``)."""
        self.log.events.append({"tick": self.tick, "time_s": self.now, "event": name, **info})

    def enter(self, phase: ReachPhase, **info: Any) -> None:
        """Make ``phase`` current now and log the change with ``info``."""
        self.phase = phase
        self.phase_start_s = self.now
        self.log.events.append({"tick": self.tick, "time_s": self.now, "phase": phase.name, **info})

    def stop(self, kind: str, reason: str) -> ReachPhase:
        """Safe stop: brake the arm to rest and hold it there, keep the head. Returns STOPPED."""
        self.commands.start_braking()
        self.stop_kind = kind
        self.reason = reason
        self.enter(ReachPhase.STOPPED, kind=kind, reason=reason)
        return ReachPhase.STOPPED

    def fault(self, exc: BaseException, kind: str = "fault") -> None:
        """An exception during a tick: log it; the first one stops the run (braking)."""
        self.event(kind, error=f"{type(exc).__name__}: {exc}")
        if self.finished:
            return
        self.error = exc
        if kind == "safety":
            reason = f"{exc}; braking to a stop"
        else:
            reason = f"{type(exc).__name__} during {self.phase.name}: {exc}; braking to a stop"
        self.stop(kind, reason)

    def give_up(self, note: str) -> None:
        """The robot failed too often: log it and add it to the reason."""
        self.event("gave_up", note=note)
        self.reason = f"{self.reason}; {note}" if self.reason else note

    # ------------------------------------------------------------------ skill and head
    def query(self, target_m: np.ndarray) -> Answer | None:
        """Ask the skill for ``target_m`` (:func:`gpdmp.reach.query.ask_skill`); a refusal stops (None)."""
        result = ask_skill(self.skill, target_m, self.kinematics, self.config, self.robot.n_joints)
        if isinstance(result, Answer):
            return result
        self.stop(result.kind, result.reason)
        return None

    def limit_head(self, new: np.ndarray) -> np.ndarray:
        """A head command toward ``new`` from the current one, within the head's speed limit."""
        head = self.commands.head_cmd
        step = self.config.max_head_speed_rad_s * self.dt
        return head + np.clip(new - head, -step, step)

    def servo_head(self, head_rad: np.ndarray, target_m: np.ndarray) -> float:
        """Eqs. 12-13 on this tick's observation; returns the angle off the optical axis.

        The estimator's image direction of the object (``right_direction``) when it
        gives one, else the estimate projected into the right camera. Without a
        head: nothing to servo (0.0).
        """
        if not self.has_head:
            return 0.0
        cfg = self.config
        cmd = self.commands.head_cmd
        xy = self.direction(self.robot) if self.direction is not None else None
        if xy is None:  # no image direction: project the estimate into the right camera
            if self.camera is None:
                return 0.0
            new, off = self.camera.servo(head_rad, target_m, cfg.k_pitch, cfg.k_yaw, cmd)
        else:
            x, y = float(xy[0]), float(xy[1])
            off = math.atan(math.hypot(x, y))
            lim = self.robot.head_range_rad
            new = np.clip(
                np.array([cmd[0] - x * cfg.k_yaw, cmd[1] - y * cfg.k_pitch]),
                lim[:, 0],
                lim[:, 1],
            )
        self.commands.head_cmd = self.limit_head(new)
        return off
