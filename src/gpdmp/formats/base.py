"""The reader interface, the registry of formats, auto-detection and the streaming import.

Every format is a :class:`Reader`: constructed from a path and keyword options
(checked at construction: a missing file, a missing optional dependency, an
unknown feature/topic/column or joint is an error *before* anything is read),
then iterated, possibly twice, yielding validated
:class:`~gpdmp.learning.database.Demonstration` objects one at a time (bounded memory).

:func:`open_reader` picks the reader by name or by looking at the path
(:func:`detect_format`); :func:`import_demonstrations` runs the streaming
import: a first pass reads and validates every demonstration (nothing is kept
but a count), and only if all are good a second pass writes them, one
transaction per batch (:meth:`~gpdmp.learning.database.MovementDatabase.add_stream`).
So a bad episode anywhere refuses the whole import before anything is written.
Should the source change between the two passes (or the process be killed in
the second), the batches written so far stay and a re-run skips them as
duplicates (content hash); nothing half-written is ever stored.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
import os
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, ClassVar

import numpy as np

from gpdmp.errors import DatabaseError
from gpdmp.formats.resample import RESAMPLE_METHODS, estimate_rate, is_uniform, resample_uniform
from gpdmp.learning.database import (
    AddResult,
    Demonstration,
    MovementDatabase,
    PlausibilityLimits,
)

__all__ = [
    "POSE_SHAPES",
    "QUAT_ORDERS",
    "DemoBuilder",
    "FormatError",
    "ImportReport",
    "MissingDependencyError",
    "Reader",
    "available_formats",
    "detect_format",
    "import_demonstrations",
    "open_reader",
    "pose_metadata",
    "register_reader",
    "require",
]


class FormatError(DatabaseError):
    """A data file of another tool that cannot be read as asked (names the file and the part)."""


class MissingDependencyError(FormatError):
    """A format's optional dependency is not installed; the message names the pip extra."""


def require(module: str, extra: str, what: str) -> ModuleType:
    """Import an optional dependency, or raise MissingDependencyError naming ``gpdmp[extra]``."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(
            f"{what} needs the Python package {module.split('.')[0]!r}, which is not "
            f"installed: pip install 'gpdmp[{extra}]'"
        ) from exc


#: the quaternion component orders a pose source may use (ROS: x, y, z, w)
QUAT_ORDERS = ("xyzw", "wxyz")

#: the shapes of a pose value accepted by :func:`pose_metadata`
POSE_SHAPES = (
    "4: a quaternion (in --quat-order)",
    "7: a position (x, y, z, metres) then a quaternion (in --quat-order)",
    "9 or 3x3: a rotation matrix (row-major)",
)

#: how far from 1 the norm of a stored quaternion may be (after the conversion)
POSE_NORM_TOLERANCE = 1e-3


def check_quat_order(quat_order: str) -> str:
    """``quat_order`` if it is one of :data:`QUAT_ORDERS`, else a FormatError."""
    if quat_order not in QUAT_ORDERS:
        raise FormatError(f"--quat-order must be xyzw or wxyz, got {quat_order!r}")
    return quat_order


def pose_metadata(value: Any, *, quat_order: str = "xyzw", where: str = "") -> dict[str, Any]:
    """The final hand orientation of a demonstration as metadata.

    Parameters
    ----------
    value : array_like
        A quaternion (4,), a position and a quaternion (7,), or a rotation
        matrix (9,) row-major or (3, 3), in the robot's base frame.
    quat_order : {"xyzw", "wxyz"}
        The order of the quaternion's components (ROS and scipy: ``xyzw``).
    where : str
        The start of an error message (the file and the demonstration).

    Returns
    -------
    dict
        ``final_quat_wxyz`` (unit, sign-canonical, :func:`gpdmp.core.rotation.canonical`)
        and ``final_yaw_rad`` (:func:`gpdmp.core.rotation.yaw_of`, radians in [-pi, pi)).

    Raises
    ------
    FormatError
        Non-finite values, another shape, a quaternion whose norm is not within
        :data:`POSE_NORM_TOLERANCE` of 1, a matrix that is not a rotation (within
        1e-3), or a tool x axis that is vertical (no yaw).
    """
    from gpdmp.core import rotation as rot

    check_quat_order(quat_order)
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FormatError(f"{where}the hand pose is not numeric: {exc}") from None
    if not np.all(np.isfinite(a)):
        shown = ", ".join(f"{v:.4g}" for v in a.ravel())
        raise FormatError(f"{where}the hand pose [{shown}] is not finite")
    shape = a.shape
    a = a.ravel()
    try:
        if a.size in (4, 7) and len(shape) == 1:
            q = a[-4:]
            wxyz = q if quat_order == "wxyz" else q[[3, 0, 1, 2]]
            norm = float(np.linalg.norm(wxyz))
            if abs(norm - 1.0) > POSE_NORM_TOLERANCE:
                shown = ", ".join(f"{v:.4g}" for v in q)
                raise FormatError(
                    f"{where}the hand quaternion ({quat_order}) [{shown}] has norm "
                    f"{norm:.6f}: not a unit quaternion (within {POSE_NORM_TOLERANCE:g})"
                )
            quat = rot.canonical(wxyz)
            R = rot.to_matrix(quat)
        elif a.size == 9 and shape in ((9,), (3, 3)):
            R = rot.check_rotation(a.reshape(3, 3), tol=POSE_NORM_TOLERANCE / 10)
            quat = rot.to_quaternion(R)
            R = rot.to_matrix(quat)
        else:
            raise FormatError(
                f"{where}the hand pose has shape {shape}; accepted: {'; '.join(POSE_SHAPES)}"
            )
        yaw = float(rot.yaw_of(R))
    except rot.RotationError as exc:
        raise FormatError(f"{where}the hand pose: {exc}") from None
    return {"final_quat_wxyz": [float(c) for c in quat], "final_yaw_rad": yaw}


# --------------------------------------------------------------------------- helpers


class EndpointFK:
    """The hand endpoint by the forward kinematics of a robot (``gpdmp.robot.arm.load_arm``).

    The arm's joints are looked up by name among a demonstration's joints, so the
    order of the recorded joints does not matter; a missing joint is an error.
    """

    def __init__(self, robot: str) -> None:
        from gpdmp.robot.arm import load_arm

        try:
            self.arm = load_arm(robot)
        except (ValueError, OSError) as exc:
            raise FormatError(
                f"--robot {robot!r}: cannot load the arm for the endpoints: {exc}"
            ) from exc
        self._index: dict[tuple[str, ...], np.ndarray] = {}

    def __call__(self, names: Sequence[str], q_last: np.ndarray, where: str = "") -> np.ndarray:
        key = tuple(names)
        index = self._index.get(key)
        if index is None:
            missing = [n for n in self.arm.joint_names if n not in key]
            if missing:
                raise FormatError(
                    f"{where}the endpoint by forward kinematics of {self.arm.name!r} needs "
                    f"the joints {', '.join(self.arm.joint_names)}; missing: "
                    f"{', '.join(missing)} (have {', '.join(key)})"
                )
            index = np.array([key.index(n) for n in self.arm.joint_names])
            self._index[key] = index
        return np.asarray(self.arm.forward_kinematics(np.asarray(q_last)[index]), dtype=float)

    def pose(self, names: Sequence[str], q_last: np.ndarray, where: str = "") -> np.ndarray:
        """The tool's rotation (3, 3) in the base frame at ``q_last`` (``arm.tip_pose``)."""
        if not hasattr(self.arm, "tip_pose"):
            raise FormatError(
                f"{where}--pose fk: the arm {self.arm.name!r} gives no tool orientation "
                "(no tip_pose); take the pose from the data instead"
            )
        self(names, q_last, where)  # checks the joints
        index = self._index[tuple(names)]
        pose = np.asarray(self.arm.tip_pose(np.asarray(q_last)[index]), dtype=float)
        return pose[:3, :3]


def robot_label(robot: str | None) -> str | None:
    """The label stored for ``--robot``: the name, or a description file's stem."""
    if robot is None:
        return None
    if "/" in robot or robot.endswith((".xml", ".urdf", ".mjcf")):
        return Path(robot).stem
    return robot


def relabel(demo: Demonstration, robot: str | None, task: str | None) -> Demonstration:
    """``demo`` with ``robot`` / ``task`` set where given (None keeps the stored label)."""
    if robot is None and task is None:
        return demo
    return dataclasses.replace(
        demo,
        robot=demo.robot if robot is None else robot,
        task=demo.task if task is None else task,
    )


def select_columns(
    available: Sequence[str], wanted: Sequence[str] | None, where: str, what: str = "joints"
) -> list[int]:
    """Indices of ``wanted`` names in ``available`` (all, in order, when None)."""
    if wanted is None:
        return list(range(len(available)))
    if len(set(wanted)) != len(wanted):
        raise FormatError(f"--joints names a joint twice: {', '.join(wanted)}")
    missing = [n for n in wanted if n not in available]
    if missing:
        raise FormatError(
            f"{where}no {what} named {', '.join(missing)}; available: {', '.join(available)}"
        )
    return [list(available).index(n) for n in wanted]


def endpoint_fk(
    option: str, value: str | None, robot: str | None, reuse: EndpointFK | None = None
) -> EndpointFK | None:
    """The forward kinematics an option asks for with ``fk`` (``--endpoint fk``), else None.

    ``fk`` needs the robot (``--robot NAME``); ``reuse`` is an EndpointFK of the
    same robot already loaded (the endpoint's, for the pose), used instead of a second.
    """
    if value != "fk":
        return None
    if robot is None:
        raise FormatError(f"{option} fk needs --robot NAME (the arm's kinematics)")
    return reuse if reuse is not None else EndpointFK(robot)


@dataclass(frozen=True)
class DemoBuilder:
    """How a reader turns recorded samples into demonstrations: the options all readers share.

    Attributes
    ----------
    rate_hz : float or None
        The rate to store, Hz (``--rate``): samples at other or non-uniform
        times are resampled onto it; None keeps a uniform recording's own rate.
    resample : str
        The resampling method (:data:`~gpdmp.formats.resample.RESAMPLE_METHODS`).
    robot, task : str or None
        The labels stored with every demonstration (a reader may relabel one, :meth:`labelled`).
    limits : PlausibilityLimits or None
        The plausibility limits every demonstration is checked against (None: the defaults).
    quat_order : str
        The order of a recorded quaternion's components, ``"xyzw"`` or ``"wxyz"``.
    fk, pose_fk : EndpointFK or None
        The forward kinematics giving the endpoint / the final hand orientation
        at the last sample, when the data does not record them.
    """

    rate_hz: float | None = None
    resample: str = "pchip"
    robot: str | None = None
    task: str | None = None
    limits: PlausibilityLimits | None = None
    quat_order: str = "xyzw"
    fk: EndpointFK | None = None
    pose_fk: EndpointFK | None = None

    def __post_init__(self) -> None:
        check_quat_order(self.quat_order)

    def labelled(self, robot: str | None, task: str | None) -> DemoBuilder:
        """This builder with other robot and task labels."""
        return dataclasses.replace(self, robot=robot, task=task)

    def build(
        self,
        q: np.ndarray,
        names: Sequence[str],
        *,
        where: str,
        times_s: np.ndarray | None = None,
        rate_hz: float | None = None,
        endpoint: Sequence[float] | np.ndarray | None = None,
        pose: Any | None = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> Demonstration:
        """A validated Demonstration from recorded samples, resampled when needed.

        Samples at uniform times (``times_s`` following the recorded ``rate_hz``,
        or no times) are stored as they are; otherwise they are resampled onto a
        uniform grid at :attr:`rate_hz` (default the recorded rate, else the
        median rate) with :func:`~gpdmp.formats.resample.resample_uniform`. The
        endpoint is given, or by :attr:`fk` at the last sample. The final hand
        orientation (metadata ``final_quat_wxyz`` and ``final_yaw_rad``,
        :func:`pose_metadata`) is ``pose`` (a quaternion in :attr:`quat_order`,
        position + quaternion, or a rotation matrix), or by :attr:`pose_fk` at the
        last sample, or not recorded. Every error is a FormatError starting with
        ``where`` (the file and the demonstration).
        """
        meta = dict(metadata or {})
        try:
            q, rate_out = self._uniform(
                np.asarray(q, dtype=np.float64), names, times_s, rate_hz, meta
            )
            end = endpoint
            if end is None and self.fk is not None and np.all(np.isfinite(q[-1])):
                end = self.fk(names, q[-1])
            if pose is not None:
                meta.update(pose_metadata(pose, quat_order=self.quat_order, where=where))
            elif self.pose_fk is not None and np.all(np.isfinite(q[-1])):
                meta.update(pose_metadata(self.pose_fk.pose(names, q[-1], where), where=where))
            return Demonstration(
                q,
                rate_hz=rate_out,
                joint_names=tuple(names),
                endpoint=None if end is None else np.asarray(end, dtype=np.float64),
                metadata=meta,
                robot=self.robot,
                task=self.task,
                limits=self.limits if self.limits is not None else PlausibilityLimits(),
            )
        except FormatError as exc:
            if str(exc).startswith(where):
                raise
            raise FormatError(f"{where}{exc}") from exc
        except DatabaseError as exc:
            raise FormatError(f"{where}{exc}") from exc

    def _uniform(
        self,
        q: np.ndarray,
        names: Sequence[str],
        times_s: np.ndarray | None,
        rate_hz: float | None,
        meta: dict[str, Any],
    ) -> tuple[np.ndarray, float]:
        """The samples on a uniform grid and its rate, Hz; a resampling is noted in ``meta``."""
        if q.ndim != 2 or q.shape[0] < 2:
            raise DatabaseError(f"need at least 2 samples of {len(names)} joints, got {q.shape}")
        target_rate_hz = self.rate_hz
        if times_s is None:
            if rate_hz is None:
                raise DatabaseError("no time stamps and no rate: give the rate (--rate HZ)")
            rate_out = float(rate_hz)
            if target_rate_hz is not None and not math.isclose(target_rate_hz, rate_out):
                times = np.arange(q.shape[0]) / rate_out
                _, q = resample_uniform(times, q, target_rate_hz, method=self.resample)  # type: ignore[arg-type]
                meta["resampled"] = {"method": self.resample, "from_rate_hz": rate_out}
                rate_out = float(target_rate_hz)
            return q, rate_out
        times = np.asarray(times_s, dtype=np.float64)
        if times.shape != (q.shape[0],):
            raise DatabaseError(f"{times.shape[0]} time stamps for {q.shape[0]} samples")
        rate = rate_hz if rate_hz is not None else estimate_rate(times)
        target = float(target_rate_hz) if target_rate_hz is not None else float(rate)
        if is_uniform(times, rate) and math.isclose(target, rate, rel_tol=1e-12):
            return q, float(rate)
        if not np.all(np.isfinite(q)):
            bad = np.argwhere(~np.isfinite(q))[0]
            raise DatabaseError(f"sample {bad[0]}, joint {names[bad[1]]} is not finite")
        _, q = resample_uniform(times, q, target, method=self.resample)  # type: ignore[arg-type]
        meta["resampled"] = {"method": self.resample, "from_samples": int(times.shape[0])}
        return q, target


# --------------------------------------------------------------------------- readers


class Reader(ABC):
    """A source of demonstrations in some tool's format.

    Subclasses set :attr:`name` (the ``--format`` value), :attr:`extra` (the pip
    extra of their dependency, or None), :attr:`summary`, implement
    :meth:`detect` and :meth:`__iter__`, and take their options as keyword
    arguments of ``__init__`` (so :func:`open_reader` can name an option that
    does not apply).

    Common options (each reader takes those that apply):
    ``joints`` (names, in the order to store), ``robot`` (label; with
    ``endpoint="fk"`` also the arm whose forward kinematics gives the endpoint),
    ``task`` (label), ``endpoint`` (``None``: unknown; ``"fk"``; or the name of
    a feature / topic / column / dataset holding it), ``rate_hz`` (resample
    onto this rate), ``resample`` (method), ``limits``; the final hand
    orientation: ``pose_feature`` (lerobot), ``pose`` (rosbag: a topic or
    ``"fk"``; csv: ``"fk"`` or ``"columns"``), ``pose_dataset`` (hdf5), with
    ``quat_order`` (``"xyzw"`` or ``"wxyz"``) where the numbers are unnamed.
    """

    name: ClassVar[str] = ""
    extra: ClassVar[str | None] = None
    summary: ClassVar[str] = ""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise FormatError(f"no such file or folder: {self.path}")
        #: progress of the current pass, 0 .. 1 (for a progress bar)
        self.fraction = 0.0
        #: notes for the user (dropped segments, ...), filled while iterating
        self.notes: list[str] = []

    @classmethod
    @abstractmethod
    def detect(cls, path: Path) -> bool:
        """Whether ``path`` looks like this format (cheap: names and a few bytes)."""

    @abstractmethod
    def __iter__(self) -> Iterator[Demonstration]:
        """Read the demonstrations one at a time (a new pass on each call)."""

    def count(self) -> int | None:
        """How many demonstrations a pass yields, when known without reading them."""
        return None


_REGISTRY: dict[str, type[Reader]] = {}


def register_reader(cls: type[Reader]) -> type[Reader]:
    """Class decorator: make a Reader available as ``--format cls.name``."""
    if not cls.name:
        raise TypeError("a Reader needs a name")
    _REGISTRY[cls.name] = cls
    return cls


def _load_builtin() -> None:
    for module in ("lerobot", "rosbag", "hdf5", "csv_table", "gpdmp_files"):
        importlib.import_module(f"gpdmp.formats.{module}")


def available_formats() -> dict[str, type[Reader]]:
    """``--format`` name -> Reader class (built-in ones plus registered ones)."""
    _load_builtin()
    return dict(_REGISTRY)


#: the order in which :func:`detect_format` asks the readers
_DETECT_ORDER = ("lerobot", "rosbag", "hdf5", "db", "npz", "csv")


def detect_format(path: str | os.PathLike[str]) -> str:
    """The format of ``path`` by its layout, suffix or first bytes; FormatError if unknown."""
    p = Path(path)
    if not p.exists():
        raise FormatError(f"no such file or folder: {p}")
    formats = available_formats()
    order = [n for n in _DETECT_ORDER if n in formats] + sorted(set(formats) - set(_DETECT_ORDER))
    for name in order:
        if formats[name].detect(p):
            return name
    raise FormatError(
        f"cannot tell the format of {p}: give --format "
        f"({'|'.join(sorted(formats))}); a LeRobot dataset is a folder with "
        "meta/info.json, a ROS 2 bag a folder with metadata.yaml"
    )


#: reader keyword -> the ``gpdmp db import`` option (for error messages)
OPTION_NAMES = {
    "rate_hz": "--rate",
    "gap_s": "--gap",
    "start_rad_s": "--start-speed",
    "stop_rad_s": "--stop-speed",
    "hold_s": "--hold",
    "min_duration_s": "--min-duration",
}


def open_reader(path: str | os.PathLike[str], format: str = "auto", **options: Any) -> Reader:
    """The reader of ``path`` in ``format`` (``"auto"``: :func:`detect_format`).

    Options that are ``None`` are left out; an option the format does not take
    is an error naming it (``--topic`` for a LeRobot dataset, ...).
    """
    formats = available_formats()
    name = detect_format(path) if format == "auto" else format
    if name not in formats:
        raise FormatError(f"unknown format {format!r}; use one of {', '.join(sorted(formats))}")
    cls = formats[name]
    given = {k: v for k, v in options.items() if v is not None}
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "path"}
    unknown = sorted(set(given) - accepted)
    if unknown:
        shown = ", ".join(OPTION_NAMES.get(k, "--" + k.replace("_", "-")) for k in unknown)
        raise FormatError(f"{shown} does not apply to --format {name} ({cls.summary})")
    if "resample" in given and given["resample"] not in RESAMPLE_METHODS:
        raise FormatError(f"unknown resampling method {given['resample']!r}")
    return cls(path, **given)


# --------------------------------------------------------------------------- import


@dataclass(frozen=True)
class ImportReport:
    """What :func:`import_demonstrations` did.

    Attributes
    ----------
    result : AddResult
        New ids (in reading order) and the skipped duplicates.
    n_read : int
        Demonstrations read (and validated) from the source.
    seconds : float
        Wall time of both passes, seconds.
    notes : tuple of str
        The reader's remarks (dropped short segments, resampling, ...).
    """

    result: AddResult
    n_read: int
    seconds: float
    notes: tuple[str, ...] = ()


Progress = Callable[[str, int, "int | None", float], None]


def import_demonstrations(
    db: MovementDatabase,
    reader: Reader,
    *,
    batch_size: int = 64,
    allow_duplicates: bool = False,
    validate_first: bool = True,
    progress: Progress | None = None,
) -> ImportReport:
    """Stream a reader's demonstrations into a database in bounded memory.

    Pass 1 (``validate_first``, the default) reads and validates every
    demonstration, keeping none: a bad one raises and nothing is written. Pass
    2 reads them again and stores them ``batch_size`` at a time, one
    transaction per batch. ``progress(phase, done, total, fraction)`` is called
    after each demonstration (``phase`` "checking" or "importing").

    Raises
    ------
    DatabaseError
        A bad demonstration (FormatError naming the file and the episode), a
        read-only database, or a source that changed between the passes.
    """
    if db.readonly:
        raise DatabaseError(f"cannot import: {db.path} is open read-only")
    start = time.perf_counter()
    total = reader.count()
    n_read = 0
    if validate_first:
        for _demo in reader:
            n_read += 1
            if progress is not None:
                progress("checking", n_read, total, reader.fraction)
        total = n_read
    seen = 0

    def stream() -> Iterator[Demonstration]:
        nonlocal seen
        for demo in reader:
            seen += 1
            if validate_first and seen > n_read:
                raise FormatError(
                    f"{reader.path} changed while importing: more demonstrations than the "
                    f"{n_read} checked; the batches stored so far stay"
                )
            yield demo
            if progress is not None:
                progress("importing", seen, total, reader.fraction)

    result = db.add_stream(stream(), batch_size=batch_size, allow_duplicates=allow_duplicates)
    if not validate_first:
        n_read = seen
    notes = tuple(dict.fromkeys(reader.notes))
    return ImportReport(result, n_read, time.perf_counter() - start, notes)
