"""The controller's commands to the arm and the head, all through the safety guard.

:class:`GuardedCommands` holds the command of the tick (:attr:`~GuardedCommands.q_cmd`,
:attr:`~GuardedCommands.head_cmd`) and the last ones the robot accepted, sends
them through the :class:`gpdmp.robot.safety.GuardedRobot`, replaces a refused
arm command by the guard's braking command in the same tick, and stops
commanding a robot that keeps failing (``max_command_failures`` ticks in a row).
Every failure is reported to the run (its :class:`Supervisor`), which turns the
first one into a braking stop.
"""

from __future__ import annotations

import math
from typing import Protocol

from gpdmp.errors import SafetyViolation
from gpdmp.reach.config import ReachConfig
from gpdmp.robot.safety import GuardedRobot

__all__ = ["GuardedCommands", "Supervisor"]


class Supervisor(Protocol):
    """What the commands report to: the run's faults and giving up on the robot."""

    @property
    def stopped(self) -> bool:
        """Whether the run is in its safe stop (STOPPED)."""
        ...

    def fault(self, exc: BaseException, kind: str = "fault") -> None:
        """An exception during the tick (``kind`` ``"fault"`` or ``"safety"``)."""
        ...

    def give_up(self, note: str) -> None:
        """The robot failed too often: it is no longer commanded."""
        ...


class GuardedCommands:
    """The arm and head commands of a run, sent through the guard; braking and giving up.

    Parameters
    ----------
    robot
        The guard around the robot.
    config
        The run's settings (``brake_time_constant_s``, ``max_command_failures``).
    dt
        The control period, seconds.
    supervisor
        Where faults and giving up are reported.
    """

    def __init__(
        self, robot: GuardedRobot, config: ReachConfig, dt: float, supervisor: Supervisor
    ) -> None:
        self.robot = robot
        self._max_failures = config.max_command_failures
        self._supervisor = supervisor
        #: The arm posture at the start of the run (where RETURN ends), radians.
        self.q_start = robot.read_arm()
        self.q_cmd = self.q_start.copy()
        self.q_sent = self.q_start.copy()
        self.head_cmd = robot.read_head()
        self.head_sent = self.head_cmd.copy()
        tau = config.brake_time_constant_s
        #: Per-tick decay of the commanded velocity while braking (0: at the acceleration limit).
        self.decay = math.exp(-dt / tau) if tau > 0 else 0.0
        #: Whether a safe stop is still braking the arm.
        self.braking = False
        #: Whether the robot failed too often and is no longer commanded.
        self.gave_up = False
        self._failures = {"command_arm": 0, "wait_tick": 0}  # ticks in a row that raised

    def at_rest(self) -> bool:
        """Whether the arm command in effect holds still (False if the robot cannot tell)."""
        try:
            return self.robot.at_rest
        except Exception:  # its clock failed: keep braking (the braking loop is bounded)
            return False

    def start_braking(self) -> None:
        """A safe stop begins: brake unless the arm already rests."""
        self.braking = not self.at_rest()

    def brake(self) -> None:
        """One tick of the safe stop: the guard's braking command (exponential decay of the
        commanded velocity, capped by the acceleration limit and the room to the limits)."""
        try:
            self.q_cmd = self.robot.brake_command(self.decay)
        except Exception as exc:
            self._supervisor.fault(exc)
            self.q_cmd = self.q_sent

    def send(self) -> None:
        """Command the arm and the head through the guard; never raises.

        A refused arm command stops the run (``safety``) and is replaced, in the
        same tick, by the braking command; so is one the robot raised on
        (``fault``). If that fails too, the tick counts as failed and the robot
        keeps its last accepted command.
        """
        if not self.gave_up:
            self._send_arm()
        try:
            self.robot.command_head(self.head_cmd)
            self.head_sent = self.head_cmd
        except Exception as exc:
            self._supervisor.fault(exc, _kind(exc))
            self.head_cmd = self.head_sent

    def _send_arm(self) -> None:
        sent = False
        for attempt in (0, 1):
            try:
                self.robot.command_arm(self.q_cmd)
                sent = True
                break
            except Exception as exc:
                self._supervisor.fault(exc, _kind(exc))
            if attempt == 0:  # brake instead, in this tick
                try:
                    self.q_cmd = self.robot.brake_command(self.decay)
                except Exception as exc:
                    self._supervisor.fault(exc)
                    break
        if sent:
            self.q_sent = self.q_cmd
            self._failures["command_arm"] = 0
            if self._supervisor.stopped:
                self.braking = not self.at_rest()
        else:  # the robot keeps its last accepted command
            self.q_cmd = self.q_sent
            self._failed("command_arm")

    def wait(self) -> None:
        """``robot.wait_tick()``; a failure is a fault, too many in a row end the commanding."""
        try:
            self.robot.wait_tick()
        except Exception as exc:
            self._supervisor.fault(exc)
            self._failed("wait_tick")
        else:
            self._failures["wait_tick"] = 0

    def _failed(self, what: str) -> None:
        self._failures[what] += 1
        count = self._failures[what]
        if count >= self._max_failures and not self.gave_up:
            self.gave_up = True
            self._supervisor.give_up(
                f"the robot's {what} failed {count} ticks in a row; stopped commanding it"
            )


def _kind(exc: BaseException) -> str:
    return "safety" if isinstance(exc, SafetyViolation) else "fault"
