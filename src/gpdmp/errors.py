"""The error types of gpdmp.

Every error raised for bad input is a subclass of :class:`GpdmpError`, itself a
:class:`ValueError`, so callers can catch ``ValueError`` or ours.
"""

from __future__ import annotations


class GpdmpError(ValueError):
    """Base class of every gpdmp error about bad input or an impossible request."""


class DMPError(GpdmpError):
    """Bad input to the movement-primitive engine (:mod:`gpdmp.core.dmp`)."""


class GPError(GpdmpError):
    """Bad input to the Gaussian-process engine (:mod:`gpdmp.core.gp`)."""


class DatabaseError(GpdmpError):
    """A database or data file that cannot be read or written as asked."""


class RobotError(GpdmpError):
    """Bad joint values, unreachable positions or a robot that cannot do what is asked."""


class ArmDescriptionError(RobotError):
    """An arm description file (MJCF or URDF) that cannot be loaded as asked."""


class SafetyViolation(RobotError):
    """A command the safety guard (:class:`gpdmp.robot.safety.GuardedRobot`) refused to send.

    The command was not sent. The message names the joint, its value and the
    limit; the same facts are kept as attributes.

    Attributes
    ----------
    part
        ``"arm"`` or ``"head"``.
    check
        What failed: ``"shape"``, ``"finite"``, ``"position"``, ``"velocity"``,
        ``"acceleration"`` or ``"stopping"`` (the joint could not stop before its
        limit at the allowed deceleration).
    joint
        The joint's name, or None when the whole command is wrong (shape).
    value, limit
        The offending value and the limit it broke (SI units: rad, rad/s,
        rad/s^2), or None.
    """

    def __init__(
        self,
        message: str,
        *,
        part: str = "arm",
        check: str = "position",
        joint: str | None = None,
        value: float | None = None,
        limit: float | None = None,
    ) -> None:
        super().__init__(message)
        self.part = part
        self.check = check
        self.joint = joint
        self.value = value
        self.limit = limit


class SkillError(GpdmpError):
    """A skill that cannot be built, loaded or queried as asked."""


class OutsideWorkspaceError(SkillError):
    """A query outside the learned workspace (pass ``extrapolate=True`` to allow it)."""


class UncertainQueryError(SkillError):
    """A query whose predictive deviation is above the allowed threshold."""


class VisionError(GpdmpError):
    """Bad images, failed calibration or an object that cannot be located."""


class SimulationError(GpdmpError):
    """The MuJoCo simulation cannot be built or run as asked."""


class ReachError(GpdmpError):
    """The reaching controller cannot start or was given bad settings."""


class PlotError(GpdmpError):
    """Data that cannot be drawn as the figure asked for (shape, NaN, file type)."""


class ExperimentError(GpdmpError):
    """The experiment cannot run (bad settings, unwritable output folder)."""


class VizError(GpdmpError):
    """A reach that cannot be shown or logged as asked (:mod:`gpdmp.apps.viz`): no rerun-sdk
    ("pip install gpdmp[viz]"), a bad ``.rrd`` path, no display for the viewer."""


__all__ = [
    "ArmDescriptionError",
    "DMPError",
    "DatabaseError",
    "ExperimentError",
    "GPError",
    "GpdmpError",
    "OutsideWorkspaceError",
    "PlotError",
    "ReachError",
    "RobotError",
    "SafetyViolation",
    "SimulationError",
    "SkillError",
    "UncertainQueryError",
    "VisionError",
    "VizError",
]
