"""The records: :class:`Demonstration`, the summaries of :meth:`MovementDatabase.info` and :class:`AddResult`."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np

from gpdmp.errors import DatabaseError
from gpdmp.learning.database.hashing import _content_hash
from gpdmp.learning.database.limits import DEFAULT_LIMITS, PlausibilityLimits, _clean_limits
from gpdmp.learning.database.schema import _DTYPE, DEFAULT_RATE_HZ
from gpdmp.learning.database.validation import (
    _check_joint_range,
    _clean_id,
    _clean_joint_names,
    _clean_label,
    _clean_metadata,
    _joint_range_message,
    _vector3,
)


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One demonstrated movement: a joint trajectory sampled at a fixed rate.

    Parameters
    ----------
    positions : array_like, shape (T, D)
        Joint angles in radians, one row per sample (T >= 2), one column per joint.
        Stored as a read-only float64 copy.
    rate_hz : float
        Sampling rate in Hz (the paper records at 120 Hz).
    joint_names : sequence of str, optional
        One unique name per column; ``joint_0, joint_1, ...`` if omitted.
    endpoint : array_like, shape (3,), optional
        Where the hand ended, in metres in the robot's base frame (the paper
        computes it from the final joint angles by forward kinematics). ``None``
        if unknown.
    camera_endpoint : array_like, shape (3,), optional
        The endpoint as the stereo cameras saw it, in metres in the base frame;
        ``None`` until the vision step fills it in.
    metadata : dict, optional
        Free-form JSON-serializable data (stored as JSON; tuples come back as lists).
    robot : str, optional
        Which robot was demonstrated (``"panda"``, ``"hoap3"``, a LeRobot
        ``robot_type``); ``None`` if unknown. Stored in an indexed column.
    task : str, optional
        Which task was demonstrated (``"reach"``, a LeRobot task string);
        ``None`` if unknown. Stored in an indexed column.
    id : int, optional
        The database id; ``None`` until the demonstration is stored.
    limits : PlausibilityLimits, optional
        The plausibility bounds checked here (default :data:`DEFAULT_LIMITS`:
        ``|q| <= 4 pi`` rad, 1 .. 10000 Hz, at most 600 s, endpoints within 10 m).

    Raises
    ------
    DatabaseError
        If an array has the wrong shape or a non-finite value, there are fewer
        than 2 samples, a value breaks ``limits`` (joint angle, rate, duration,
        endpoint), the names do not match the columns, or the metadata is not JSON.
    """

    positions: np.ndarray
    _: KW_ONLY
    rate_hz: float = DEFAULT_RATE_HZ
    joint_names: tuple[str, ...] | None = None
    endpoint: np.ndarray | None = None
    camera_endpoint: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    robot: str | None = None
    task: str | None = None
    id: int | None = None
    limits: PlausibilityLimits = field(default=DEFAULT_LIMITS, repr=False, compare=False)

    def __post_init__(self) -> None:
        limits = _clean_limits(self.limits)
        try:
            q = np.array(self.positions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DatabaseError(f"positions must be numbers (radians): {exc}") from exc
        if q.ndim != 2:
            raise DatabaseError(
                f"positions must have shape (T, D) (samples x joints), got shape {q.shape}; "
                "for one joint use positions.reshape(-1, 1)"
            )
        if q.shape[0] < 2:
            raise DatabaseError(f"a demonstration needs at least 2 samples, got {q.shape[0]}")
        if q.shape[1] < 1:
            raise DatabaseError("positions must have at least one joint column")
        if not np.all(np.isfinite(q)):
            bad = np.argwhere(~np.isfinite(q))[0]
            raise DatabaseError(
                f"positions must be finite; sample {bad[0]}, joint {bad[1]} is {q[tuple(bad)]}"
            )
        q.setflags(write=False)
        names = _clean_joint_names(self.joint_names, q.shape[1])
        bad_joint = _check_joint_range(q, names, limits)
        if bad_joint is not None:
            raise DatabaseError(
                _joint_range_message(q, names, *bad_joint, limits.max_abs_joint_rad)
            )
        if isinstance(self.rate_hz, bool):
            raise DatabaseError(f"rate_hz must be a number in Hz, got {self.rate_hz!r}")
        try:
            rate = float(self.rate_hz)
        except (TypeError, ValueError) as exc:
            raise DatabaseError(f"rate_hz must be a number in Hz, got {self.rate_hz!r}") from exc
        if not math.isfinite(rate) or rate <= 0.0:
            raise DatabaseError(f"rate_hz must be positive and finite, got {rate}")
        if not limits.min_rate_hz <= rate <= limits.max_rate_hz:
            raise DatabaseError(
                f"rate_hz = {rate!r} Hz is implausible (PlausibilityLimits: "
                f"{limits.min_rate_hz:g} .. {limits.max_rate_hz:g} Hz)"
            )
        duration = (q.shape[0] - 1) / rate
        if duration > limits.max_duration_s:
            raise DatabaseError(
                f"duration {duration:.6g} s ({q.shape[0]} samples at {rate:g} Hz) is implausible "
                f"(PlausibilityLimits.max_duration_s = {limits.max_duration_s:g} s)"
            )
        set_ = object.__setattr__
        set_(self, "limits", limits)
        set_(self, "positions", q)
        set_(self, "rate_hz", rate)
        set_(self, "joint_names", names)
        set_(self, "endpoint", _vector3(self.endpoint, "endpoint", limits))
        set_(self, "camera_endpoint", _vector3(self.camera_endpoint, "camera_endpoint", limits))
        set_(self, "metadata", _clean_metadata(self.metadata))
        set_(self, "robot", _clean_label(self.robot, "robot"))
        set_(self, "task", _clean_label(self.task, "task"))
        if self.id is not None:
            set_(self, "id", _clean_id(self.id))

    @property
    def n_samples(self) -> int:
        """Number of samples T."""
        return int(self.positions.shape[0])

    @property
    def n_joints(self) -> int:
        """Number of joints D."""
        return int(self.positions.shape[1])

    @property
    def duration(self) -> float:
        """Duration in seconds, ``(T - 1) / rate_hz``."""
        return (self.n_samples - 1) / self.rate_hz

    @property
    def times(self) -> np.ndarray:
        """Sample times in seconds, shape (T,): ``arange(T) / rate_hz``."""
        return np.arange(self.n_samples) / self.rate_hz

    @property
    def content_hash(self) -> str:
        """sha256 (hex) of the content: joint names, rate, positions, endpoint, camera endpoint.

        Not the id, the metadata, the robot nor the task: two recordings of the
        same movement have the same hash. :meth:`MovementDatabase.add_many` uses it to skip duplicates.
        """
        return _content_hash(
            self.joint_names or (),
            self.rate_hz,
            self.n_samples,
            self.n_joints,
            np.ascontiguousarray(self.positions, dtype=_DTYPE).tobytes(),
            None if self.endpoint is None else self.endpoint.tolist(),
            None if self.camera_endpoint is None else self.camera_endpoint.tolist(),
        )

    def __repr__(self) -> str:
        end = None if self.endpoint is None else np.round(self.endpoint, 4).tolist()
        return (
            f"Demonstration(id={self.id}, n_samples={self.n_samples}, "
            f"n_joints={self.n_joints}, rate_hz={self.rate_hz:g}, "
            f"duration={self.duration:.3f} s, endpoint={end}"
            + (f", robot={self.robot!r}" if self.robot is not None else "")
            + (f", task={self.task!r}" if self.task is not None else "")
            + ")"
        )


@dataclass(frozen=True)
class DemoSummary:
    """A stored demonstration without its trajectory (from :meth:`MovementDatabase.list`)."""

    id: int
    n_samples: int
    n_joints: int
    rate_hz: float
    duration: float
    joint_names: tuple[str, ...]
    endpoint: tuple[float, float, float] | None
    camera_endpoint: tuple[float, float, float] | None
    metadata: dict[str, Any]
    robot: str | None = None
    task: str | None = None


@dataclass(frozen=True)
class GroupInfo:
    """The demonstrations of one (robot, task) pair (from :meth:`MovementDatabase.info`).

    ``robot`` / ``task`` are ``None`` for demonstrations that did not record them.
    """

    robot: str | None
    task: str | None
    count: int
    joint_sets: tuple[tuple[str, ...], ...]
    n_with_endpoint: int


@dataclass(frozen=True)
class DatabaseInfo:
    """Aggregate facts about a database (from :meth:`MovementDatabase.info`).

    Durations in seconds, endpoints in metres (base frame); the bounding box is
    ``None`` when no demonstration has a known endpoint.
    """

    path: str
    schema_version: int
    count: int
    joint_sets: tuple[tuple[str, ...], ...]
    rates_hz: tuple[float, ...]
    duration_range: tuple[float, float] | None
    samples_range: tuple[int, int] | None
    endpoint_min: tuple[float, float, float] | None
    endpoint_max: tuple[float, float, float] | None
    n_with_endpoint: int
    n_with_camera_endpoint: int
    groups: tuple[GroupInfo, ...] = ()


class AddResult(list):  # type: ignore[type-arg]
    """The ids of newly stored demonstrations (a ``list[int]``), plus the skipped duplicates.

    Returned by :meth:`MovementDatabase.add_many` and
    :meth:`MovementDatabase.import_from`; it *is* the list of new ids in input
    order (``len(result)``, ``result[0]`` work as before).

    Attributes
    ----------
    duplicates : tuple of (int, int)
        ``(input index, id of the stored demonstration with the same content)``
        for every input that was not stored because its content was already in
        the database or earlier in the same batch.
    """

    def __init__(self, ids: Iterable[int] = (), duplicates: Iterable[tuple[int, int]] = ()):
        super().__init__(ids)
        self.duplicates: tuple[tuple[int, int], ...] = tuple(duplicates)

    @property
    def ids(self) -> list[int]:
        """The new ids as a plain list."""
        return list(self)

    @property
    def skipped_duplicates(self) -> int:
        """How many inputs were skipped as duplicates."""
        return len(self.duplicates)

    def __repr__(self) -> str:
        return f"AddResult(ids={list(self)!r}, skipped_duplicates={self.skipped_duplicates})"
