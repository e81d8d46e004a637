"""The database of example movements: demonstrations stored in one SQLite file.

The paper accumulates the robot's motor knowledge "as a database of example
movements" (Sec. I and IV): joint trajectories recorded at 120 Hz by kinesthetic
guiding, each with the 3-D endpoint it reached. :class:`MovementDatabase` keeps
them in one SQLite file (standard library, WAL mode) that never loses or
half-writes a demonstration:

* each :meth:`MovementDatabase.add` / :meth:`MovementDatabase.add_many` is one
  transaction, validated completely before anything is written, so a crash, a
  killed process or a bad array leaves the file as it was;
* readers in other threads or processes see a consistent snapshot while a writer
  appends (WAL; every read runs inside a read transaction);
* arrays are stored as little-endian float64 BLOBs with their shape and a CRC-32,
  and every row carries a sha256 checksum over all its stored fields (schema 3:
  including the robot and the task), checked on every read, so a corrupted or hand-edited row is reported (naming
  its id and, for a wrong type, the column), never returned;
* numbers must be plausible, not just finite (:class:`PlausibilityLimits`:
  ``|q| <= 4 pi`` rad, 1 .. 10000 Hz, at most 600 s, endpoints within 10 m), in
  :class:`Demonstration` and in every reader;
* a demonstration whose content is already stored is skipped (content hash,
  indexed), so importing a file twice adds nothing the second time;
* ``readonly=True`` (automatic on an unwritable file or folder) reads without
  ever writing; opening never creates a file, only a write or :meth:`create` does;
* one file holds several robots and tasks: every demonstration records its
  ``robot`` and ``task`` (indexed columns, schema 3), :meth:`MovementDatabase.select`
  picks them, :meth:`MovementDatabase.delete_many` removes several in one
  transaction, and :meth:`MovementDatabase.add_stream` stores a long stream in
  bounded memory, one transaction per batch.

Import and export move data to a documented CSV long format and to ``.npz``
(see :func:`write_csv`, :func:`write_npz`, and the README section "The CSV long format").

Examples
--------
>>> import numpy as np, tempfile, os
>>> from gpdmp.learning.database import Demonstration, MovementDatabase
>>> q = np.linspace([0.0, 0.0], [0.5, -0.2], 121)          # (T, D) radians
>>> demo = Demonstration(q, rate_hz=120.0, joint_names=("a", "b"),
...                      endpoint=(0.2, -0.1, 0.05), metadata={"source": "doc"})
>>> path = os.path.join(tempfile.mkdtemp(), "demos.sqlite")
>>> with MovementDatabase(path) as db:
...     new_id = db.add(demo)
...     back = db.get(new_id)
...     len(db), back.duration, db.query(source="doc")[0].id == new_id
(1, 1.0, True)
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import json
import math
import operator
import os
import sqlite3
import struct
import threading
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import KW_ONLY, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp._io import atomic_write
from gpdmp.errors import DatabaseError

__all__ = [
    "CSV_FORMAT_VERSION",
    "DEFAULT_LIMITS",
    "NPZ_FORMAT_VERSION",
    "SCHEMA_VERSION",
    "AddResult",
    "DatabaseInfo",
    "DatabaseURL",
    "DemoSummary",
    "Demonstration",
    "GroupInfo",
    "MovementDatabase",
    "PlausibilityLimits",
    "describe_target",
    "is_database_url",
    "open_database",
    "read_csv",
    "read_movements",
    "read_npz",
    "write_csv",
    "write_movements",
    "write_npz",
]

#: Version of the SQLite schema (``PRAGMA user_version``); checked on open.
SCHEMA_VERSION = 3
#: ``PRAGMA application_id`` of our files: ASCII "GPDM".
APPLICATION_ID = 0x4750444D
#: Version of the CSV long format (first line ``# gpdmp-movements-csv 1``).
CSV_FORMAT_VERSION = 1
#: Version of the ``.npz`` layout (array ``format_version``).
NPZ_FORMAT_VERSION = 1

DEFAULT_RATE_HZ = 120.0
_CSV_MAGIC = "# gpdmp-movements-csv"
_NPZ_MAGIC = "gpdmp-movements"
_ENDPOINT_COLUMNS = ("endpoint_x_m", "endpoint_y_m", "endpoint_z_m")
_CAMERA_COLUMNS = ("camera_endpoint_x_m", "camera_endpoint_y_m", "camera_endpoint_z_m")
_TAIL_COLUMNS = (*_ENDPOINT_COLUMNS, *_CAMERA_COLUMNS, "rate_hz", "metadata_json")
_RESERVED = frozenset(("demo_id", "time_s", *_TAIL_COLUMNS))
_DTYPE = np.dtype("<f8")
#: Longest robot or task label, characters.
MAX_LABEL_CHARS = 200


# --------------------------------------------------------------------------- plausibility


@dataclass(frozen=True)
class PlausibilityLimits:
    """Bounds outside which a finite number is treated as a mistake, not as data.

    A demonstration whose values break one of these bounds is refused with a
    :class:`~gpdmp.errors.DatabaseError` naming the field (and the file, line or
    demonstration when it comes from a file), so a wrong unit or a typo never
    becomes a motion. The defaults (:data:`DEFAULT_LIMITS`) are far outside what a
    real arm produces; pass your own instance as ``limits=`` to
    :class:`Demonstration`, the readers, :class:`MovementDatabase` and
    :meth:`MovementDatabase.import_from` to tighten or widen them.

    Parameters
    ----------
    max_abs_joint_rad : float
        Largest allowed ``|q|`` of a joint angle, radians (default ``4 pi``: two turns).
    min_rate_hz, max_rate_hz : float
        Allowed sampling rate range, Hz (default 1 .. 10000).
    max_duration_s : float
        Longest allowed demonstration, seconds (default 600).
    max_abs_position_m : float
        Largest allowed ``|x|``, ``|y|``, ``|z|`` of an endpoint or camera
        endpoint in the base frame, metres (default 10).

    Raises
    ------
    DatabaseError
        If a bound is not a positive finite number or ``min_rate_hz > max_rate_hz``.
    """

    max_abs_joint_rad: float = 4.0 * math.pi
    min_rate_hz: float = 1.0
    max_rate_hz: float = 10000.0
    max_duration_s: float = 600.0
    max_abs_position_m: float = 10.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise DatabaseError(f"PlausibilityLimits.{f.name} must be a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value) or value <= 0.0:
                raise DatabaseError(
                    f"PlausibilityLimits.{f.name} must be positive and finite, got {value}"
                )
            object.__setattr__(self, f.name, value)
        if self.min_rate_hz > self.max_rate_hz:
            raise DatabaseError(
                f"PlausibilityLimits: min_rate_hz {self.min_rate_hz} > max_rate_hz "
                f"{self.max_rate_hz}"
            )


#: The limits every reader and :class:`Demonstration` use unless given ``limits=``.
DEFAULT_LIMITS = PlausibilityLimits()


def _clean_limits(limits: Any) -> PlausibilityLimits:
    if limits is None:
        return DEFAULT_LIMITS
    if not isinstance(limits, PlausibilityLimits):
        raise DatabaseError(f"limits must be a PlausibilityLimits, got {type(limits).__name__}")
    return limits


# --------------------------------------------------------------------------- validation


def _vector3(
    value: Any, what: str, limits: PlausibilityLimits = DEFAULT_LIMITS
) -> np.ndarray | None:
    if value is None:
        return None
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DatabaseError(f"{what} must be 3 numbers in metres, got {value!r}") from exc
    if arr.shape != (3,):
        raise DatabaseError(f"{what} must have shape (3,) (x, y, z in metres), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DatabaseError(f"{what} must be finite, got {arr.tolist()}")
    bound = limits.max_abs_position_m
    for axis, v in zip("xyz", arr.tolist(), strict=True):
        if abs(v) > bound:
            raise DatabaseError(
                f"{what} {axis} = {v!r} m is implausible: more than {bound:g} m from the base "
                "(PlausibilityLimits.max_abs_position_m; a value in mm or cm?)"
            )
    arr.setflags(write=False)
    return arr


def _check_joint_range(
    q: np.ndarray, names: Sequence[str], limits: PlausibilityLimits
) -> tuple[int, int] | None:
    """(sample, joint) of the first angle beyond ``max_abs_joint_rad``, or ``None``."""
    bad = np.argwhere(np.abs(q) > limits.max_abs_joint_rad)
    if bad.size == 0:
        return None
    return int(bad[0][0]), int(bad[0][1])


def _joint_range_message(q: np.ndarray, names: Sequence[str], k: int, j: int, bound: float) -> str:
    return (
        f"positions: sample {k}, joint {names[j]} is {float(q[k, j])!r} rad, implausible "
        f"(|q| <= {bound:.6g} rad, PlausibilityLimits.max_abs_joint_rad; degrees?)"
    )


#: How deeply metadata JSON may nest (objects and lists); deeper is refused, not recursed.
MAX_METADATA_DEPTH = 32


def _metadata_depth_ok(value: Any, depth: int = 0) -> bool:
    """Whether ``value`` nests at most :data:`MAX_METADATA_DEPTH` deep (iteratively)."""
    stack = [(value, depth)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, Mapping | list | tuple):
            if d >= MAX_METADATA_DEPTH:
                return False
            items = v.values() if isinstance(v, Mapping) else v
            stack.extend((item, d + 1) for item in items)
    return True


def parse_metadata_json(text: str, where: str) -> dict[str, Any]:
    """A demonstration's metadata from JSON text: an object, bounded in depth and size."""
    from gpdmp._io import load_json

    try:
        value = load_json(
            str(text), max_depth=MAX_METADATA_DEPTH, error_cls=DatabaseError, what=where
        )
    except DatabaseError:
        raise
    except (ValueError, RecursionError) as exc:
        raise DatabaseError(f"{where}: bad metadata JSON: {exc}") from None
    if not isinstance(value, dict):
        raise DatabaseError(f"{where}: metadata must be a JSON object")
    return value


def _clean_metadata(metadata: Any) -> dict[str, Any]:
    if metadata is None:
        return {}
    if isinstance(metadata, Mapping) and not _metadata_depth_ok(metadata):
        raise DatabaseError(f"metadata nests deeper than {MAX_METADATA_DEPTH} levels")
    if not isinstance(metadata, Mapping):
        raise DatabaseError(f"metadata must be a dict, got {type(metadata).__name__}")
    for key in metadata:
        if not isinstance(key, str):
            raise DatabaseError(f"metadata keys must be strings, got {key!r}")
    try:
        text = json.dumps(dict(metadata), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise DatabaseError(f"metadata must be JSON-serializable (no NaN/inf): {exc}") from exc
    return json.loads(text)


def _clean_joint_names(names: Any, n_joints: int) -> tuple[str, ...]:
    if names is None:
        return tuple(f"joint_{i}" for i in range(n_joints))
    if isinstance(names, str):
        raise DatabaseError("joint_names must be a sequence of names, not one string")
    try:
        names = tuple(names)
    except TypeError as exc:
        raise DatabaseError(f"joint_names must be a sequence of strings, got {names!r}") from exc
    if len(names) != n_joints:
        raise DatabaseError(
            f"joint_names has {len(names)} names but positions have {n_joints} joints (columns)"
        )
    for name in names:
        if not isinstance(name, str) or not name.strip() or name != name.strip():
            raise DatabaseError(
                f"joint names must be non-empty strings without edge spaces: {name!r}"
            )
        if any(ord(c) < 32 for c in name):
            raise DatabaseError(f"joint name {name!r} contains a control character")
        if name in _RESERVED or f"{name}_rad" in _RESERVED:
            raise DatabaseError(f"joint name {name!r} is reserved (a CSV column name)")
    if len(set(names)) != len(names):
        raise DatabaseError(f"joint names must be unique, got {names}")
    return names


def _clean_label(value: Any, what: str) -> str | None:
    """A robot or task label: ``None`` (unknown) or a short one-line string."""
    if value is None:
        return None
    if not isinstance(value, str):
        raise DatabaseError(f"{what} must be a string or None, got {type(value).__name__}")
    if not value.strip() or value != value.strip():
        raise DatabaseError(f"{what} must be a non-empty string without edge spaces: {value!r}")
    if any(ord(c) < 32 for c in value):
        raise DatabaseError(f"{what} {value!r} contains a control character")
    if len(value) > MAX_LABEL_CHARS:
        raise DatabaseError(f"{what} is longer than {MAX_LABEL_CHARS} characters")
    return value


def _clean_id(value: Any) -> int:
    if isinstance(value, bool):
        raise DatabaseError(f"a demonstration id must be an integer, got {value!r}")
    try:
        ident = operator.index(value)
    except TypeError as exc:
        raise DatabaseError(f"a demonstration id must be an integer, got {value!r}") from exc
    if ident < 1:
        raise DatabaseError(f"a demonstration id is a positive integer, got {ident}")
    return ident


# --------------------------------------------------------------------------- records


def _content_hash(
    names: Sequence[str],
    rate_hz: float,
    n_samples: int,
    n_joints: int,
    blob: bytes,
    endpoint: Sequence[float] | None,
    camera_endpoint: Sequence[float] | None,
) -> str:
    """sha256 (hex) of a demonstration's content; ids, metadata and times excluded."""
    h = hashlib.sha256(b"gpdmp-demonstration-content-1\0")
    h.update(json.dumps(list(names), ensure_ascii=True, separators=(",", ":")).encode("ascii"))
    h.update(struct.pack("<dqq", float(rate_hz), int(n_samples), int(n_joints)))
    h.update(blob)
    for v in (endpoint, camera_endpoint):
        h.update(b"\0" if v is None else b"\1" + struct.pack("<3d", *(float(c) for c in v)))
    return h.hexdigest()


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


# --------------------------------------------------------------------------- SQLite

# Schema version 3 (new files): STRICT tables, so SQLite itself refuses text in a
# number column; every row carries a content hash (duplicate detection, indexed),
# its robot and task (indexed; NULL when unknown) and a checksum over every other
# stored field. Version-1 and version-2 files are migrated on their first write
# (:meth:`MovementDatabase._migrate`).
_SCHEMA = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
) STRICT;
CREATE TABLE demonstrations (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    n_samples    INTEGER NOT NULL CHECK (n_samples >= 2),
    n_joints     INTEGER NOT NULL CHECK (n_joints >= 1),
    rate_hz      REAL    NOT NULL CHECK (rate_hz > 0),
    duration_s   REAL    NOT NULL,
    joint_names  TEXT    NOT NULL CHECK (json_valid(joint_names)),
    positions    BLOB    NOT NULL,
    crc32        INTEGER NOT NULL,
    endpoint_x   REAL, endpoint_y REAL, endpoint_z REAL,
    camera_x     REAL, camera_y   REAL, camera_z   REAL,
    metadata     TEXT    NOT NULL DEFAULT '{}' CHECK (json_valid(metadata)),
    created_utc  TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    content_hash TEXT    NOT NULL DEFAULT '',
    row_checksum TEXT    NOT NULL DEFAULT '',
    robot        TEXT,
    task         TEXT
) STRICT;
CREATE INDEX demonstrations_content_hash ON demonstrations (content_hash);
CREATE INDEX demonstrations_robot_task ON demonstrations (robot, task);
"""

_MIGRATE_1_TO_2 = (
    "ALTER TABLE demonstrations ADD COLUMN content_hash TEXT NOT NULL DEFAULT ''",
    "ALTER TABLE demonstrations ADD COLUMN row_checksum TEXT NOT NULL DEFAULT ''",
    "CREATE INDEX demonstrations_content_hash ON demonstrations (content_hash)",
)
_MIGRATE_2_TO_3 = (
    "ALTER TABLE demonstrations ADD COLUMN robot TEXT",
    "ALTER TABLE demonstrations ADD COLUMN task TEXT",
    "CREATE INDEX demonstrations_robot_task ON demonstrations (robot, task)",
)

# column -> SQL type; the trailing "?" marks a nullable column
_COLUMN_TYPES: dict[str, str] = {
    "id": "INTEGER",
    "n_samples": "INTEGER",
    "n_joints": "INTEGER",
    "rate_hz": "REAL",
    "duration_s": "REAL",
    "joint_names": "TEXT",
    "positions": "BLOB",
    "crc32": "INTEGER",
    "endpoint_x": "REAL?",
    "endpoint_y": "REAL?",
    "endpoint_z": "REAL?",
    "camera_x": "REAL?",
    "camera_y": "REAL?",
    "camera_z": "REAL?",
    "metadata": "TEXT",
    "created_utc": "TEXT",
    "content_hash": "TEXT",
    "robot": "TEXT?",
    "task": "TEXT?",
    "row_checksum": "TEXT",
}
_V1_COLUMNS = tuple(
    c for c in _COLUMN_TYPES if c not in ("content_hash", "robot", "task", "row_checksum")
)
_V2_COLUMNS = (*_V1_COLUMNS, "content_hash", "row_checksum")
_V3_COLUMNS = tuple(_COLUMN_TYPES)  # row_checksum last
# what row_checksum covers: every other column of that version
_SEALED_COLUMNS = {2: _V2_COLUMNS[:-1], 3: _V3_COLUMNS[:-1]}
_PY_TYPES: dict[str, tuple[type, ...]] = {
    "INTEGER": (int,),
    "REAL": (float, int),
    "TEXT": (str,),
    "BLOB": (bytes,),
}
_SQL_TYPEOF = {
    "INTEGER": "'integer'",
    "REAL": "'real', 'integer'",
    "TEXT": "'text'",
    "BLOB": "'blob'",
}

_INSERT = (
    "INSERT INTO demonstrations (n_samples, n_joints, rate_hz, duration_s, joint_names, "
    "positions, crc32, endpoint_x, endpoint_y, endpoint_z, camera_x, camera_y, camera_z, "
    "metadata, robot, task, content_hash) "
    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
)

#: bounds so wide that only the structural checks act (used to migrate old rows as they are)
_NO_LIMITS = PlausibilityLimits(1e300, 1e-300, 1e300, 1e300, 1e300)


def _columns(version: int, *, with_positions: bool = True) -> tuple[str, ...]:
    cols = _V1_COLUMNS if version < 2 else _V2_COLUMNS if version == 2 else _V3_COLUMNS
    return cols if with_positions else tuple(c for c in cols if c != "positions")


def _select(version: int, *, with_positions: bool = True) -> str:
    return (
        f"SELECT {', '.join(_columns(version, with_positions=with_positions))} FROM demonstrations"
    )


def _xyz_or_nones(v: np.ndarray | None) -> tuple[float | None, float | None, float | None]:
    if v is None:
        return (None, None, None)
    return (float(v[0]), float(v[1]), float(v[2]))


def _row_params(demo: Demonstration) -> tuple[Any, ...]:
    blob = np.ascontiguousarray(demo.positions, dtype=_DTYPE).tobytes()
    return (
        demo.n_samples,
        demo.n_joints,
        demo.rate_hz,
        demo.duration,
        json.dumps(list(demo.joint_names)),
        sqlite3.Binary(blob),
        zlib.crc32(blob),
        *_xyz_or_nones(demo.endpoint),
        *_xyz_or_nones(demo.camera_endpoint),
        json.dumps(demo.metadata, allow_nan=False, sort_keys=True),
        demo.robot,
        demo.task,
        demo.content_hash,  # last: add_many reads it there
    )


def _row_checksum(row: Mapping[str, Any], version: int = SCHEMA_VERSION) -> str:
    """sha256 (hex) over every stored column but ``row_checksum``, typed and length-prefixed.

    ``version`` 3 (the current schema) also covers ``robot`` and ``task``;
    version 2 is what schema-2 files carry (checked before their migration).
    """
    h = hashlib.sha256(b"gpdmp-row-3\0" if version >= 3 else b"gpdmp-row-2\0")
    for col in _SEALED_COLUMNS[3 if version >= 3 else 2]:
        v = row[col]
        if v is None:
            h.update(b"n")
        elif _COLUMN_TYPES[col].startswith("REAL"):
            h.update(b"r" + struct.pack("<d", float(v)))
        elif isinstance(v, int):
            h.update(b"i" + struct.pack("<q", v))
        else:
            data = v.encode("utf-8", "surrogatepass") if isinstance(v, str) else bytes(v)
            h.update((b"t" if isinstance(v, str) else b"b") + struct.pack("<q", len(data)) + data)
    return h.hexdigest()


def _fetch_row(conn: sqlite3.Connection, version: int, ident: int) -> dict[str, Any] | None:
    cols = _columns(version)
    row = conn.execute(f"{_select(version)} WHERE id = ?", (ident,)).fetchone()
    return None if row is None else dict(zip(cols, row, strict=True))


def _seal(conn: sqlite3.Connection, ident: int) -> None:
    """Recompute the content hash and the row checksum of a row (inside a write)."""
    row = _fetch_row(conn, SCHEMA_VERSION, ident)
    if row is None:  # pragma: no cover - callers pass ids they just wrote
        raise DatabaseError(f"no demonstration with id {ident}")
    demo = _decode_row("", row, 1, _NO_LIMITS)  # v1 rules: types, CRC-32 and structure
    row["content_hash"] = demo.content_hash
    conn.execute(
        "UPDATE demonstrations SET content_hash = ?, row_checksum = ? WHERE id = ?",
        (row["content_hash"], _row_checksum(row, SCHEMA_VERSION), ident),
    )


def _insert_demos(conn: sqlite3.Connection, rows: Sequence[tuple[Any, ...]]) -> list[int]:
    """Insert prepared rows inside the caller's transaction and seal them; return the new ids."""
    ids = []
    for row in rows:
        cur = conn.execute(_INSERT, row)
        ident = int(cur.lastrowid)
        _seal(conn, ident)
        ids.append(ident)
    return ids


def _describe(value: Any) -> str:
    if isinstance(value, bytes):
        return f"a BLOB of {len(value)} bytes"
    kind = {str: "text", int: "an integer", float: "a real"}.get(type(value), type(value).__name__)
    text = repr(value)
    return f"{kind} {text[:40]}{'...' if len(text) > 40 else ''}"


def _check_types(where: str, row: Mapping[str, Any]) -> int:
    """The row's id, after checking every column holds its SQL type (hand-edited files)."""
    ident = row["id"]
    if not isinstance(ident, int) or isinstance(ident, bool):
        raise DatabaseError(f"{where}corrupted row: id is {_describe(ident)}")
    for col, value in row.items():
        kind = _COLUMN_TYPES[col]
        if value is None and kind.endswith("?"):
            continue
        expected = kind.rstrip("?")
        if value is None or isinstance(value, bool) or not isinstance(value, _PY_TYPES[expected]):
            shown = "NULL" if value is None else _describe(value)
            raise DatabaseError(
                f"{where}corrupted row (id {ident}): column {col} holds {shown}, "
                f"expected {expected}"
            )
    return ident


def _xyz_from_row(x: Any, y: Any, z: Any, ident: int, what: str) -> np.ndarray | None:
    vals = (x, y, z)
    if all(v is None for v in vals):
        return None
    if any(v is None for v in vals):
        raise DatabaseError(f"corrupted row (id {ident}): {what} is partly missing")
    return np.array(vals, dtype=np.float64)


def _json_fields(where: str, row: Mapping[str, Any], ident: int) -> tuple[Any, Any]:
    try:
        return json.loads(row["joint_names"]), json.loads(row["metadata"])
    except ValueError as exc:
        raise DatabaseError(f"{where}corrupted row (id {ident}): bad JSON ({exc})") from exc


def _summary_from_row(where: str, row: Mapping[str, Any]) -> DemoSummary:
    ident = _check_types(where, row)
    names, metadata = _json_fields(where, row, ident)
    if not isinstance(names, list) or not isinstance(metadata, dict):
        raise DatabaseError(f"{where}corrupted row (id {ident}): joint_names or metadata JSON")
    end = _xyz_from_row(row["endpoint_x"], row["endpoint_y"], row["endpoint_z"], ident, "endpoint")
    cam = _xyz_from_row(row["camera_x"], row["camera_y"], row["camera_z"], ident, "camera endpoint")
    return DemoSummary(
        id=ident,
        n_samples=row["n_samples"],
        n_joints=row["n_joints"],
        rate_hz=float(row["rate_hz"]),
        duration=float(row["duration_s"]),
        joint_names=tuple(names),
        endpoint=None if end is None else (float(end[0]), float(end[1]), float(end[2])),
        camera_endpoint=None if cam is None else (float(cam[0]), float(cam[1]), float(cam[2])),
        metadata=metadata,
        robot=row.get("robot"),
        task=row.get("task"),
    )


def _decode_row(
    where: str, row: Mapping[str, Any], version: int, limits: PlausibilityLimits
) -> Demonstration:
    """A stored row as a validated Demonstration; DatabaseError naming the id if damaged.

    Version 2 rows must match their whole-row checksum; every row's positions BLOB
    must match its length and CRC-32 (the only check of a version-1 file).
    """
    ident = _check_types(where, row)
    n, d = row["n_samples"], row["n_joints"]
    blob = row["positions"]
    if n < 2 or d < 1 or len(blob) != n * d * _DTYPE.itemsize:
        raise DatabaseError(
            f"{where}corrupted row (id {ident}): positions BLOB has {len(blob)} bytes, "
            f"expected {n} x {d} x 8 = {n * d * 8}"
        )
    if zlib.crc32(blob) != row["crc32"]:
        raise DatabaseError(f"{where}corrupted row (id {ident}): positions fail their CRC-32 check")
    if version >= 2 and row["row_checksum"] != _row_checksum(row, version):
        raise DatabaseError(
            f"{where}corrupted row (id {ident}): the row fails its checksum (a stored field "
            "- positions, endpoint, camera endpoint, rate, joint names, metadata, robot, "
            "task, ... - "
            "was changed or damaged)"
        )
    names, metadata = _json_fields(where, row, ident)
    try:
        return Demonstration(
            np.frombuffer(blob, dtype=_DTYPE).reshape(n, d),
            rate_hz=row["rate_hz"],
            joint_names=names,
            endpoint=_xyz_from_row(
                row["endpoint_x"], row["endpoint_y"], row["endpoint_z"], ident, "endpoint"
            ),
            camera_endpoint=_xyz_from_row(
                row["camera_x"], row["camera_y"], row["camera_z"], ident, "camera endpoint"
            ),
            metadata=metadata,
            robot=row.get("robot"),
            task=row.get("task"),
            id=ident,
            limits=limits,
        )
    except (TypeError, ValueError) as exc:  # DatabaseError is a ValueError
        if str(exc).startswith("corrupted row"):
            raise DatabaseError(f"{where}{exc}") from exc
        raise DatabaseError(f"{where}corrupted row (id {ident}): {exc}") from exc


def _type_check_sql() -> str:
    """SQL finding the first row with a value of the wrong type (works on v1 and v2)."""
    tests = []
    for col in _V1_COLUMNS:
        kind = _COLUMN_TYPES[col]
        allowed = _SQL_TYPEOF[kind.rstrip("?")] + (", 'null'" if kind.endswith("?") else "")
        tests.append((col, f"typeof({col}) NOT IN ({allowed})"))
    case = " ".join(f"WHEN {t} THEN '{c}'" for c, t in tests)
    return (
        f"SELECT id, CASE {case} END FROM demonstrations "
        f"WHERE {' OR '.join(t for _, t in tests)} ORDER BY id LIMIT 1"
    )


_TYPE_CHECK_SQL = _type_check_sql()


def _metadata_filter(
    where: Mapping[str, Any] | None, equals: Mapping[str, Any]
) -> tuple[str, list]:
    """SQL WHERE clause (with leading ' WHERE ') for metadata key == value tests."""
    conditions: dict[str, Any] = {}
    for source in (where or {}), equals:
        if not isinstance(source, Mapping):
            raise DatabaseError(f"where must be a dict of metadata key -> value, got {source!r}")
        conditions.update(source)
    clauses: list[str] = []
    params: list[Any] = []
    for key, value in conditions.items():
        if not isinstance(key, str) or not key or '"' in key:
            raise DatabaseError(f"bad metadata key {key!r} (non-empty string without '\"')")
        path = f'$."{key}"'
        if value is None:
            clauses.append("json_type(metadata, ?) = 'null'")
            params.append(path)
        elif isinstance(value, bool):
            clauses.append("json_type(metadata, ?) = ?")
            params += [path, "true" if value else "false"]
        elif isinstance(value, int | float | np.integer | np.floating):
            if not math.isfinite(float(value)):
                raise DatabaseError(f"metadata value for {key!r} must be finite, got {value}")
            clauses.append(
                "json_type(metadata, ?) IN ('integer', 'real') AND json_extract(metadata, ?) = ?"
            )
            params += [path, path, value.item() if isinstance(value, np.generic) else value]
        elif isinstance(value, str):
            clauses.append("json_type(metadata, ?) = 'text' AND json_extract(metadata, ?) = ?")
            params += [path, path, value]
        else:
            raise DatabaseError(
                f"metadata query values must be str, int, float, bool or None; "
                f"got {type(value).__name__} for {key!r}"
            )
    if not clauses:
        return "", []
    return " WHERE " + " AND ".join(f"({c})" for c in clauses), params


#: URL schemes that name a PostgreSQL server instead of a SQLite file
DATABASE_URL_SCHEMES = ("postgresql://", "postgres://")


def is_database_url(target: Any) -> bool:
    """Whether ``target`` is a ``postgresql://`` (or ``postgres://``) URL, not a file path."""
    return isinstance(target, str) and target.lower().startswith(DATABASE_URL_SCHEMES)


class DatabaseURL(str):
    """A ``postgresql://`` URL that prints with its password masked.

    ``str()``, ``repr()`` and f-strings show ``postgresql://user:***@host/db``;
    :attr:`unmasked` (what :class:`MovementDatabase` connects with) keeps the
    password. The CLI's ``--db`` gives one, so no message can print the password.
    """

    __slots__ = ()

    @property
    def unmasked(self) -> str:
        """The URL with its password."""
        return str.__str__(self)

    def __str__(self) -> str:
        return describe_target(str.__str__(self))

    def __repr__(self) -> str:
        return repr(str(self))

    def __format__(self, spec: str) -> str:
        return format(str(self), spec)


def open_database(target: str | os.PathLike[str], **kwargs: Any) -> MovementDatabase:
    """Open the movement database at a SQLite path or a ``postgresql://`` URL.

    The same as ``MovementDatabase(target, **kwargs)``; a URL such as
    ``postgresql://user:password@host:5432/dbname`` opens the shared PostgreSQL
    backend (``pip install gpdmp[postgres]``), anything else a SQLite file.
    """
    return MovementDatabase(target, **kwargs)


def describe_target(target: str | os.PathLike[str]) -> str:
    """A path as it is, a URL with its password masked (safe to print)."""
    if is_database_url(target):
        from gpdmp.learning.postgres import mask_url

        return mask_url(str(target))
    return str(target)


class _Keep:
    """Sentinel of :meth:`MovementDatabase.set_labels`: leave this label as it is."""


class MovementDatabase:
    """A database of example movements in one SQLite file (WAL mode).

    Parameters
    ----------
    path : str or Path
        The database file. Created (with the schema) if missing or empty and
        ``create`` is true.
    create : bool
        Allow creating a new database. :meth:`open` passes ``False``.
    timeout_s : float
        How long a connection waits for a lock held by another writer (busy timeout).
    readonly : bool or None
        ``True``: open an existing database for reading only (SQLite ``mode=ro``;
        ``immutable=1`` when the folder is read-only and no write-ahead log is
        left); nothing is ever created or written, every write method raises
        DatabaseError "read-only". ``None`` (default): read-only if the file or its
        folder is not writable (``os.access``), else read-write. ``False``: read-write.
    limits : PlausibilityLimits, optional
        The plausibility bounds applied to demonstrations read from this database
        and to files imported by :meth:`import_from` (default :data:`DEFAULT_LIMITS`).

    Raises
    ------
    DatabaseError
        If the file is not a SQLite database, is a SQLite file that is not ours,
        has a newer schema than this gpdmp understands, or does not exist (or is
        empty) and ``create`` is false or ``readonly`` is true.

    Notes
    -----
    One object can be shared by threads: each thread gets its own connection.
    Every write is one ``BEGIN IMMEDIATE ... COMMIT`` transaction with
    ``synchronous=FULL``; every read runs in a read transaction, so it sees a
    consistent snapshot even while another process appends. Use
    :meth:`snapshot` to make several reads see the same state.

    A schema-version-1 file is read as it is (its positions CRC-32 checked) and
    migrated to version 2 by the first write (or :meth:`upgrade`): content hashes
    and whole-row checksums are computed for every existing row in the same
    transaction as that write. Opening never writes.
    """

    #: builds the metadata WHERE clause (the PostgreSQL backend has its own JSON functions)
    _filter = staticmethod(_metadata_filter)

    def __new__(cls, path: str | os.PathLike[str] = "", *args: Any, **kwargs: Any) -> Any:
        # a ``postgresql://`` URL opens the PostgreSQL backend (gpdmp.learning.postgres), a
        # subclass that shares every query, validation, checksum and row encoding
        if cls is MovementDatabase and is_database_url(path):
            from gpdmp.learning.postgres import PostgresMovementDatabase

            return super().__new__(PostgresMovementDatabase)
        return super().__new__(cls)

    def _lock_hashes(self, conn: Any, digests: Sequence[str]) -> None:
        """Serialise writers of the same content (SQLite: BEGIN IMMEDIATE already does)."""

    def _lock_row(self, conn: Any, ident: int) -> None:
        """Lock a row for a read-modify-write (SQLite: BEGIN IMMEDIATE already does)."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        create: bool = True,
        timeout_s: float = 30.0,
        readonly: bool | None = None,
        limits: PlausibilityLimits | None = None,
    ):
        self._path = Path(path)
        self._timeout_s = float(timeout_s)
        self._limits = _clean_limits(limits)
        self._local = threading.local()
        self._lock = threading.Lock()
        # (owner thread, process id, connection): one connection per thread and process
        self._connections: list[tuple[threading.Thread, int, sqlite3.Connection]] = []
        self._closed = False
        self._immutable = False
        if self._path.is_dir():
            raise DatabaseError(f"{self._path} is a directory, not a database file")
        exists = self._path.exists()
        if readonly is None:
            readonly = exists and not _writable(self._path)
        self._readonly = bool(readonly)
        if not exists and (not create or self._readonly):
            raise DatabaseError(f"no database at {self._path}")
        if not exists and not self._path.parent.is_dir():
            raise DatabaseError(f"cannot create {self._path}: folder {self._path.parent} missing")
        try:
            self._initialise(create and not self._readonly)
        except BaseException:
            self.close()
            raise

    # -- construction

    @classmethod
    def create(cls, path: str | os.PathLike[str], **kwargs: Any) -> MovementDatabase:
        """Create a new, empty database; fails if ``path`` exists and is not empty."""
        if is_database_url(path):
            db = cls(path, create=True, **kwargs)
            if len(db):
                db.close()
                raise DatabaseError(
                    f"{describe_target(path)} already holds demonstrations; "
                    "use MovementDatabase.open to open it"
                )
            return db
        p = Path(path)
        if p.exists() and (p.is_dir() or p.stat().st_size > 0):
            raise DatabaseError(f"{p} already exists; use MovementDatabase.open to open it")
        return cls(p, create=True, **kwargs)

    @classmethod
    def open(cls, path: str | os.PathLike[str], **kwargs: Any) -> MovementDatabase:
        """Open an existing database; fails if it does not exist, is empty or is not ours.

        Never creates or changes a file by opening. Pass ``readonly=True`` for
        read-only access (what ``info``, ``list``, ``export`` and learning need).
        """
        return cls(path, create=False, **kwargs)

    def _connect(self) -> sqlite3.Connection:
        try:
            if self._readonly:
                uri = Path(os.path.abspath(self._path)).as_uri() + "?mode=ro"
                if self._immutable:
                    uri += "&immutable=1"
                target: Any = uri
            else:
                target = self._path
            conn = sqlite3.connect(
                target,
                timeout=self._timeout_s,
                isolation_level=None,  # we issue BEGIN/COMMIT ourselves
                check_same_thread=False,  # one connection per thread; close() may run elsewhere
                uri=self._readonly,
            )
        except sqlite3.Error as exc:
            raise DatabaseError(f"cannot open {self._path}: {exc}") from exc
        with self._lock:
            alive = []
            for owner, pid, other in self._connections:  # close those of finished threads
                if owner.is_alive() or pid != os.getpid():
                    alive.append((owner, pid, other))
                else:
                    with contextlib.suppress(sqlite3.Error):
                        other.close()
            alive.append((threading.current_thread(), os.getpid(), conn))
            self._connections = alive
        return conn

    def _configure(self, conn: sqlite3.Connection) -> None:
        conn.execute(f"PRAGMA busy_timeout = {int(self._timeout_s * 1000)}")
        conn.execute("PRAGMA synchronous = FULL")
        conn.execute("PRAGMA foreign_keys = ON")

    def _initialise(self, create: bool) -> None:
        conn = self._connect()
        try:
            try:
                self._configure(conn)
                app_id, version, n_objects = self._header(conn)
            except sqlite3.OperationalError:
                # a read-only folder without the -shm file: SQLite cannot open the WAL
                # index; with no log left (a cleanly closed file) the file alone is
                # complete, so read it as immutable
                wal = Path(str(self._path) + "-wal")
                has_log = wal.exists() and wal.stat().st_size > 0
                if not self._readonly or self._immutable or has_log:
                    raise
                conn.close()
                self._immutable = True
                conn = self._connect()
                self._configure(conn)
                app_id, version, n_objects = self._header(conn)
            if app_id == 0 and version == 0 and n_objects == 0:
                if not create:
                    raise DatabaseError(f"{self._path} is an empty file, not a movement database")
                mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                if str(mode).lower() != "wal":
                    raise DatabaseError(f"{self._path}: cannot enable WAL mode (got {mode!r})")
                conn.execute("BEGIN IMMEDIATE")
                try:
                    app_id, version, n_objects = self._header(conn)
                    if app_id == 0 and version == 0 and n_objects == 0:
                        for statement in _SCHEMA.split(";"):
                            if statement.strip():
                                conn.execute(statement)
                        conn.execute(
                            "INSERT INTO meta (key, value) VALUES ('format', 'gpdmp movement database')"
                        )
                        conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
                    conn.execute("COMMIT")
                except BaseException:
                    conn.execute("ROLLBACK")
                    raise
                app_id, version, n_objects = self._header(conn)
            self._check_header(app_id, version)
            if not self._readonly:
                mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                if str(mode).lower() != "wal":
                    raise DatabaseError(f"{self._path}: cannot enable WAL mode (got {mode!r})")
            tables = {
                r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
            }
            if not {"meta", "demonstrations"} <= tables:
                raise DatabaseError(f"{self._path} is damaged: its tables are missing")
        except sqlite3.Error as exc:
            raise DatabaseError(f"{self._path} is not a usable SQLite database: {exc}") from exc
        self._local.conn = conn
        self._local.pid = os.getpid()

    @staticmethod
    def _header(conn: sqlite3.Connection) -> tuple[int, int, int]:
        app_id = int(conn.execute("PRAGMA application_id").fetchone()[0])
        version = int(conn.execute("PRAGMA user_version").fetchone()[0])
        n_objects = int(conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0])
        return app_id, version, n_objects

    def _check_header(self, app_id: int, version: int) -> None:
        if app_id != APPLICATION_ID:
            raise DatabaseError(
                f"{self._path} is a SQLite database but not a gpdmp movement database"
            )
        if version > SCHEMA_VERSION:
            raise DatabaseError(
                f"{self._path} has schema version {version}, newer than this gpdmp "
                f"understands ({SCHEMA_VERSION}); upgrade gpdmp"
            )
        if version < 1:
            raise DatabaseError(f"{self._path} has an invalid schema version {version}")

    @staticmethod
    def _version(conn: sqlite3.Connection) -> int:
        return int(conn.execute("PRAGMA user_version").fetchone()[0])

    def _conn(self) -> sqlite3.Connection:
        if self._closed:
            raise DatabaseError(f"the database {self._path} is closed")
        conn = getattr(self._local, "conn", None)
        if conn is None or self._local.pid != os.getpid():
            conn = self._connect()
            try:
                self._configure(conn)
            except sqlite3.Error as exc:
                raise DatabaseError(f"cannot open {self._path}: {exc}") from exc
            self._local.conn = conn
            self._local.pid = os.getpid()
        return conn

    @contextlib.contextmanager
    def _read(self) -> Iterator[sqlite3.Connection]:
        conn = self._conn()
        if conn.in_transaction:  # inside snapshot(): reuse it
            yield conn
            return
        try:
            conn.execute("BEGIN")
        except sqlite3.Error as exc:
            raise DatabaseError(f"cannot read {self._path}: {exc}") from exc
        try:
            yield conn
        except sqlite3.Error as exc:
            raise DatabaseError(f"cannot read {self._path}: {exc}") from exc
        finally:
            if conn.in_transaction:
                conn.execute("COMMIT")

    @contextlib.contextmanager
    def _write(self, what: str = "write") -> Iterator[sqlite3.Connection]:
        if self._readonly:
            raise DatabaseError(
                f"cannot {what}: {self._path} is open read-only (readonly=True, or the file "
                "or its folder is not writable)"
            )
        conn = self._conn()
        if conn.in_transaction:
            raise DatabaseError("cannot write inside snapshot(); leave the snapshot first")
        try:
            conn.execute("BEGIN IMMEDIATE")
        except sqlite3.Error as exc:
            raise DatabaseError(f"cannot write {self._path}: {exc}") from exc
        try:
            if self._version(conn) < SCHEMA_VERSION:
                self._migrate(conn)
            yield conn
            conn.execute("COMMIT")
        except BaseException as exc:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            if isinstance(exc, sqlite3.Error):
                raise DatabaseError(f"cannot write {self._path}: {exc}") from exc
            raise

    def _migrate(self, conn: sqlite3.Connection) -> None:
        """Schema 1 or 2 -> 3 inside the caller's write transaction: check, then seal every row.

        Every old row is checked first (types, positions CRC-32, finite values;
        a version-2 row also its version-2 whole-row checksum); a damaged one
        stops the migration (and the write) with nothing changed. Then the new
        columns are added (1 -> 2: content hash and row checksum; 2 -> 3: robot
        and task, filled from the metadata keys ``"robot"`` / ``"task"`` when they
        hold a valid label) and every row is sealed with the version-3 checksum.
        Plausibility limits are not applied here: old rows are kept as they are.
        """
        version = self._version(conn)
        where = f"{self._path}: cannot upgrade to schema version {SCHEMA_VERSION}: "
        cols = _columns(version)
        rows = [dict(zip(cols, v, strict=True)) for v in conn.execute(_select(version))]
        for row in rows:
            _decode_row(where, row, version, _NO_LIMITS)
        statements = (_MIGRATE_1_TO_2 if version < 2 else ()) + _MIGRATE_2_TO_3
        for statement in statements:
            conn.execute(statement)
        for row in rows:
            metadata = json.loads(row["metadata"])
            labels = []
            for key in ("robot", "task"):
                try:
                    labels.append(_clean_label(metadata.get(key), key))
                except DatabaseError:
                    labels.append(None)
            conn.execute(
                "UPDATE demonstrations SET robot = ?, task = ? WHERE id = ?", (*labels, row["id"])
            )
            _seal(conn, int(row["id"]))
        conn.execute(
            "INSERT OR REPLACE INTO meta (key, value) VALUES ('migrated_from_schema', ?)",
            (str(version),),
        )
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    def upgrade(self) -> int:
        """Migrate an old-schema file to the current schema now (one transaction).

        Returns the schema version afterwards. Any write does this implicitly.
        """
        with self._write("upgrade the schema"):
            pass
        return self.schema_version

    @contextlib.contextmanager
    def snapshot(self) -> Iterator[MovementDatabase]:
        """Make every read inside the ``with`` block see the same state.

        Examples
        --------
        ``with db.snapshot(): n, demos = len(db), db.all()`` gives ``n == len(demos)``
        even while another process appends.
        """
        conn = self._conn()
        if conn.in_transaction:
            yield self
            return
        conn.execute("BEGIN")
        try:
            conn.execute("SELECT count(*) FROM demonstrations").fetchone()  # pin the snapshot
            yield self
        finally:
            if conn.in_transaction:
                conn.execute("COMMIT")

    def close(self) -> None:
        """Close every connection of this object (all threads). Idempotent."""
        self._closed = True
        with self._lock:
            conns, self._connections = self._connections, []
        for _, pid, conn in conns:
            if pid == os.getpid():  # a forked child leaves its parent's connections alone
                with contextlib.suppress(sqlite3.Error):
                    conn.close()

    def __enter__(self) -> MovementDatabase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else f"{len(self)} demonstrations"
        mode = ", read-only" if self._readonly and not self._closed else ""
        return f"MovementDatabase({str(self._path)!r}, {state}{mode})"

    # -- properties

    @property
    def path(self) -> Path:
        """The database file."""
        return self._path

    @property
    def readonly(self) -> bool:
        """Whether this object was opened read-only (asked for, or the file is not writable)."""
        return self._readonly

    @property
    def limits(self) -> PlausibilityLimits:
        """The plausibility bounds applied when reading and importing."""
        return self._limits

    @property
    def schema_version(self) -> int:
        """The file's schema version (``PRAGMA user_version``): 1 until an old file's first write."""
        with self._read() as conn:
            return self._version(conn)

    # -- writing

    def add(self, demo: Demonstration, *, allow_duplicates: bool = False) -> int:
        """Store one demonstration in one transaction; return its id.

        ``demo.id`` is ignored: the database assigns ids (never reused after
        :meth:`delete`). If a demonstration with the same content
        (:attr:`Demonstration.content_hash`) is already stored, nothing is added
        and the id of the stored one is returned, unless ``allow_duplicates``.
        """
        result = self.add_many([demo], allow_duplicates=allow_duplicates)
        return result[0] if result else result.duplicates[0][1]

    def add_many(
        self, demos: Iterable[Demonstration], *, allow_duplicates: bool = False
    ) -> AddResult:
        """Store several demonstrations in ONE transaction; return the new ids in order.

        Every demonstration is validated and encoded before anything is written:
        if one is bad, or the process dies mid-way, none is stored. A
        demonstration whose content (:attr:`Demonstration.content_hash`) is
        already stored, or repeats an earlier one of the batch, is skipped and
        listed in the result's ``duplicates`` (``allow_duplicates=True`` stores it
        anyway).

        Returns
        -------
        AddResult
            A ``list`` of the new ids, with ``skipped_duplicates`` and ``duplicates``.
        """
        demos = list(demos)
        for i, demo in enumerate(demos):
            if not isinstance(demo, Demonstration):
                raise DatabaseError(
                    f"item {i} is a {type(demo).__name__}, not a Demonstration; nothing was stored"
                )
        rows = [_row_params(d) for d in demos]
        if not rows:
            return AddResult()
        with self._write() as conn:
            if not allow_duplicates:
                self._lock_hashes(conn, sorted({row[-1] for row in rows}))
            keep: list[tuple[Any, ...]] = []
            stored: list[tuple[int, int]] = []  # (input index, id already in the file)
            in_batch: list[tuple[int, int]] = []  # (input index, index in keep)
            first_of: dict[str, int] = {}  # content hash -> index in keep
            for i, row in enumerate(rows):
                digest = row[-1]  # _row_params ends with the content hash
                if not allow_duplicates:
                    if digest in first_of:
                        in_batch.append((i, first_of[digest]))
                        continue
                    found = conn.execute(
                        "SELECT min(id) FROM demonstrations WHERE content_hash = ?", (digest,)
                    ).fetchone()[0]
                    if found is not None:
                        stored.append((i, int(found)))
                        continue
                first_of.setdefault(digest, len(keep))
                keep.append(row)
            ids = _insert_demos(conn, keep) if keep else []
        duplicates = sorted(stored + [(i, ids[k]) for i, k in in_batch])
        return AddResult(ids, duplicates)

    def delete(self, demo_id: int) -> None:
        """Remove a demonstration; raises DatabaseError if there is no such id."""
        ident = _clean_id(demo_id)
        with self._write("delete") as conn:
            if conn.execute("DELETE FROM demonstrations WHERE id = ?", (ident,)).rowcount == 0:
                raise DatabaseError(f"no demonstration with id {ident}")

    def delete_many(self, demo_ids: Iterable[int]) -> int:
        """Remove several demonstrations in ONE transaction; return how many.

        Every id is checked first: an unknown id raises DatabaseError and
        nothing is deleted (a crash mid-way also deletes nothing). Ids are never
        reused afterwards.
        """
        idents = sorted({_clean_id(i) for i in demo_ids})
        if not idents:
            return 0
        with self._write("delete") as conn:
            missing = [
                i
                for i in idents
                if conn.execute("SELECT 1 FROM demonstrations WHERE id = ?", (i,)).fetchone()
                is None
            ]
            if missing:
                shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
                raise DatabaseError(f"no demonstration with id {shown}; nothing was deleted")
            conn.executemany("DELETE FROM demonstrations WHERE id = ?", [(i,) for i in idents])
        return len(idents)

    def set_labels(
        self,
        demo_ids: Iterable[int],
        *,
        robot: str | type[_Keep] | None = _Keep,
        task: str | type[_Keep] | None = _Keep,
    ) -> int:
        """Set the robot and/or task of several demonstrations in ONE transaction.

        Leave an argument out to keep that label; pass ``None`` to clear it.
        Every row is verified first (an update never seals damage); an unknown id
        aborts the whole update. Returns how many rows were updated.
        """
        idents = sorted({_clean_id(i) for i in demo_ids})
        sets: list[str] = []
        params: list[Any] = []
        if robot is not _Keep:
            sets.append("robot = ?")
            params.append(_clean_label(robot, "robot"))
        if task is not _Keep:
            sets.append("task = ?")
            params.append(_clean_label(task, "task"))
        if not idents or not sets:
            return 0
        with self._write("set labels") as conn:
            for ident in idents:
                self._verified(conn, ident, "; nothing was updated")
                conn.execute(
                    f"UPDATE demonstrations SET {', '.join(sets)} WHERE id = ?", (*params, ident)
                )
                _seal(conn, ident)
        return len(idents)

    def add_stream(
        self,
        demos: Iterable[Demonstration],
        *,
        batch_size: int = 64,
        allow_duplicates: bool = False,
        on_batch: Callable[[AddResult, int], None] | None = None,
    ) -> AddResult:
        """Store a stream of demonstrations in bounded memory, ONE transaction per batch.

        ``demos`` is consumed lazily: at most ``batch_size`` demonstrations are
        held at a time; each batch is validated completely and then stored by
        :meth:`add_many` (all of it or none of it). A bad item stops the stream
        with DatabaseError; the batches stored before it stay (per-batch
        atomicity), and a re-run skips them as duplicates. To refuse a whole
        import before anything is written, validate the stream first, as
        :func:`gpdmp.formats.import_demonstrations` does.

        Parameters
        ----------
        demos
            Demonstrations, e.g. a generator reading a large file.
        batch_size
            Demonstrations per transaction (>= 1).
        allow_duplicates
            As in :meth:`add_many`.
        on_batch
            Called after each committed batch with that batch's result and the
            number of demonstrations consumed so far.

        Returns
        -------
        AddResult
            The new ids in stream order; ``duplicates`` hold stream indices.
        """
        if isinstance(batch_size, bool) or operator.index(batch_size) < 1:
            raise DatabaseError(f"batch_size must be a positive integer, got {batch_size!r}")
        ids: list[int] = []
        duplicates: list[tuple[int, int]] = []
        batch: list[Demonstration] = []
        consumed = 0

        def flush() -> None:
            result = self.add_many(batch, allow_duplicates=allow_duplicates)
            ids.extend(result)
            start = consumed - len(batch)
            duplicates.extend((start + i, ident) for i, ident in result.duplicates)
            batch.clear()
            if on_batch is not None:
                on_batch(result, consumed)

        for demo in demos:
            batch.append(demo)
            consumed += 1
            if len(batch) >= batch_size:
                flush()
        if batch:
            flush()
        return AddResult(ids, duplicates)

    def _verified(self, conn: sqlite3.Connection, ident: int, nothing: str) -> dict[str, Any]:
        """The current row (inside a write), checked so an update never seals damage."""
        self._lock_row(conn, ident)
        row = _fetch_row(conn, SCHEMA_VERSION, ident)
        if row is None:
            raise DatabaseError(f"no demonstration with id {ident}{nothing}")
        _decode_row(f"{self._path}: ", row, SCHEMA_VERSION, _NO_LIMITS)
        return row

    def set_camera_endpoint(self, demo_id: int, xyz: Any) -> None:
        """Record the endpoint as the cameras saw it (metres, base frame); ``None`` clears it."""
        ident = _clean_id(demo_id)
        row = (*_xyz_or_nones(_vector3(xyz, "camera_endpoint", self._limits)), ident)
        self._set_cameras([row], "")

    def set_camera_endpoints(self, endpoints: Mapping[int, Any]) -> None:
        """Set many camera endpoints (id -> xyz metres or ``None``) in ONE transaction.

        All values are validated first; an unknown id aborts the whole update.
        """
        if not isinstance(endpoints, Mapping):
            raise DatabaseError("endpoints must be a dict of demonstration id -> (x, y, z)")
        rows = [
            (
                *_xyz_or_nones(_vector3(xyz, f"camera_endpoint of id {i}", self._limits)),
                _clean_id(i),
            )
            for i, xyz in endpoints.items()
        ]
        self._set_cameras(rows, "; nothing was updated")

    def _set_cameras(self, rows: Sequence[tuple[Any, ...]], nothing: str) -> None:
        with self._write("set camera endpoints") as conn:
            for row in rows:
                self._verified(conn, row[3], nothing)
                conn.execute(
                    "UPDATE demonstrations SET camera_x = ?, camera_y = ?, camera_z = ? "
                    "WHERE id = ?",
                    row,
                )
                _seal(conn, row[3])

    def update_metadata(self, demo_id: int, changes: Mapping[str, Any]) -> dict[str, Any]:
        """Merge ``changes`` into a demonstration's metadata (one transaction); return the result."""
        ident = _clean_id(demo_id)
        changes = _clean_metadata(changes)
        with self._write("update metadata") as conn:
            row = self._verified(conn, ident, "")
            merged = {**json.loads(row["metadata"]), **changes}
            conn.execute(
                "UPDATE demonstrations SET metadata = ? WHERE id = ?",
                (json.dumps(merged, allow_nan=False, sort_keys=True), ident),
            )
            _seal(conn, ident)
        return merged

    # -- reading

    def __len__(self) -> int:
        with self._read() as conn:
            return int(conn.execute("SELECT count(*) FROM demonstrations").fetchone()[0])

    def __contains__(self, demo_id: object) -> bool:
        try:
            ident = _clean_id(demo_id)
        except DatabaseError:
            return False
        with self._read() as conn:
            sql = "SELECT 1 FROM demonstrations WHERE id = ?"
            return conn.execute(sql, (ident,)).fetchone() is not None

    def __iter__(self) -> Iterator[DemoSummary]:
        """Iterate over lightweight summaries (no trajectories), in id order."""
        return iter(self.list())

    def _decode(self, version: int, values: Sequence[Any]) -> Demonstration:
        row = dict(zip(_columns(version), values, strict=True))
        return _decode_row(f"{self._path}: ", row, version, self._limits)

    def get(self, demo_id: int) -> Demonstration:
        """The demonstration with this id; DatabaseError if absent or corrupted."""
        ident = _clean_id(demo_id)
        with self._read() as conn:
            version = self._version(conn)
            row = conn.execute(f"{_select(version)} WHERE id = ?", (ident,)).fetchone()
        if row is None:
            raise DatabaseError(f"no demonstration with id {ident}")
        return self._decode(version, row)

    def ids(self, where: Mapping[str, Any] | None = None, **metadata_equals: Any) -> list[int]:
        """Ids in increasing order, optionally only those whose metadata match (see :meth:`query`)."""
        clause, params = self._filter(where, metadata_equals)
        with self._read() as conn:
            sql = f"SELECT id FROM demonstrations{clause} ORDER BY id"
            return [int(r[0]) for r in conn.execute(sql, params)]

    def select(
        self,
        *,
        robot: str | None = None,
        task: str | None = None,
        where: Mapping[str, Any] | None = None,
    ) -> list[int]:
        """Ids (increasing) of the demonstrations of one robot and/or task.

        ``robot`` / ``task``: ``None`` matches any; ``""`` matches demonstrations
        that did not record one; another string must be equal. ``where``: metadata
        key -> value tests as in :meth:`query`.
        """
        clause, params = self._filter(where, {})
        tests = [clause[len(" WHERE ") :]] if clause else []
        for col, value in (("robot", robot), ("task", task)):
            if value is None:
                continue
            if not isinstance(value, str):
                raise DatabaseError(f"{col} must be a string, got {type(value).__name__}")
            if value == "":
                tests.append(f"{col} IS NULL")
            else:
                tests.append(f"{col} = ?")
                params.append(value)
        sql = "SELECT id FROM demonstrations"
        if tests:
            sql += " WHERE " + " AND ".join(tests)
        with self._read() as conn:
            if self._version(conn) < 3 and (robot or task):
                return []  # an old file records no robot or task
            if self._version(conn) < 3:
                sql = sql.replace("robot IS NULL", "1").replace("task IS NULL", "1")
            return [int(r[0]) for r in conn.execute(sql + " ORDER BY id", params)]

    def get_many(self, demo_ids: Iterable[int]) -> list[Demonstration]:
        """The demonstrations with these ids, in the given order, from one snapshot."""
        idents = [_clean_id(i) for i in demo_ids]
        with self.snapshot():
            return [self.get(i) for i in idents]

    def list(
        self,
        limit: int | None = None,
        where: Mapping[str, Any] | None = None,
        **metadata_equals: Any,
    ) -> list[DemoSummary]:
        """Summaries (id, n_samples, duration, endpoints, metadata) in id order, no trajectories."""
        clause, params = self._filter(where, metadata_equals)
        suffix = f"{clause} ORDER BY id"
        if limit is not None:
            try:
                bad = isinstance(limit, bool) or operator.index(limit) < 0
            except TypeError:
                bad = True
            if bad:
                raise DatabaseError(f"limit must be a non-negative integer, got {limit!r}")
            suffix += f" LIMIT {operator.index(limit)}"
        with self._read() as conn:
            version = self._version(conn)
            cols = _columns(version, with_positions=False)
            rows = conn.execute(_select(version, with_positions=False) + suffix, params).fetchall()
        where_ = f"{self._path}: "
        return [_summary_from_row(where_, dict(zip(cols, r, strict=True))) for r in rows]

    def query(
        self, where: Mapping[str, Any] | None = None, **metadata_equals: Any
    ) -> list[Demonstration]:
        """Demonstrations whose metadata have the given top-level values, in id order.

        ``db.query(source="teach")`` or ``db.query({"plate distance": 0.2})``.
        Types must match (``True`` does not match ``1``, ``None`` matches JSON
        null but not a missing key). Values: str, int, float, bool or None.
        """
        clause, params = self._filter(where, metadata_equals)
        with self._read() as conn:
            version = self._version(conn)
            rows = conn.execute(f"{_select(version)}{clause} ORDER BY id", params).fetchall()
        return [self._decode(version, r) for r in rows]

    def all(self) -> list[Demonstration]:
        """Every demonstration, in id order, read in one query (one consistent snapshot)."""
        return self.query()

    def _check_column_types(self, conn: sqlite3.Connection) -> None:
        bad = conn.execute(_TYPE_CHECK_SQL).fetchone()
        if bad is not None:
            ident, col = bad
            value = conn.execute(
                f"SELECT {col} FROM demonstrations WHERE id = ?", (ident,)
            ).fetchone()[0]
            shown = "NULL" if value is None else _describe(value)
            expected = _COLUMN_TYPES[col].rstrip("?")
            raise DatabaseError(
                f"{self._path}: corrupted row (id {ident}): column {col} holds {shown}, "
                f"expected {expected}"
            )
        self._check_partial_points(conn)

    def _check_partial_points(self, conn: Any) -> None:
        for what, cols in (("endpoint", "endpoint_"), ("camera endpoint", "camera_")):
            x, y, z = (f"{cols}{a}" for a in "xyz")
            partial = conn.execute(
                f"SELECT min(id) FROM demonstrations WHERE NOT (({x} IS NULL AND {y} IS NULL "
                f"AND {z} IS NULL) OR ({x} IS NOT NULL AND {y} IS NOT NULL AND {z} IS NOT NULL))"
            ).fetchone()[0]
            if partial is not None:
                raise DatabaseError(
                    f"{self._path}: corrupted row (id {partial}): {what} is partly missing"
                )

    def info(self) -> DatabaseInfo:
        """Counts, joint sets, rates, duration range and endpoint bounding box."""
        with self._read() as conn:
            version = self._version(conn)
            self._check_column_types(conn)
            agg = conn.execute(
                "SELECT count(*), min(duration_s), max(duration_s), min(n_samples), "
                "max(n_samples), min(endpoint_x), min(endpoint_y), min(endpoint_z), "
                "max(endpoint_x), max(endpoint_y), max(endpoint_z), count(endpoint_x), "
                "count(camera_x) FROM demonstrations"
            ).fetchone()
            joint_sets = []
            for ident, names in conn.execute(
                "SELECT min(id), joint_names FROM demonstrations GROUP BY joint_names "
                "ORDER BY min(id)"
            ):
                try:
                    joint_sets.append(tuple(json.loads(names)))
                except (TypeError, ValueError) as exc:
                    raise DatabaseError(
                        f"{self._path}: corrupted row (id {ident}): bad joint_names JSON ({exc})"
                    ) from exc
            rates = tuple(
                float(r[0])
                for r in conn.execute("SELECT DISTINCT rate_hz FROM demonstrations ORDER BY 1")
            )
            groups = self._groups(conn, version)
        count = int(agg[0])
        has_end = int(agg[11]) > 0
        return DatabaseInfo(
            path=str(self._path),
            schema_version=version,
            count=count,
            joint_sets=tuple(joint_sets),
            rates_hz=rates,
            duration_range=(float(agg[1]), float(agg[2])) if count else None,
            samples_range=(int(agg[3]), int(agg[4])) if count else None,
            endpoint_min=tuple(float(v) for v in agg[5:8]) if has_end else None,
            endpoint_max=tuple(float(v) for v in agg[8:11]) if has_end else None,
            n_with_endpoint=int(agg[11]),
            n_with_camera_endpoint=int(agg[12]),
            groups=groups,
        )

    def _groups(self, conn: sqlite3.Connection, version: int) -> tuple[GroupInfo, ...]:
        labels = "robot, task" if version >= 3 else "NULL, NULL"
        rows = conn.execute(
            f"SELECT {labels}, joint_names, count(*), count(endpoint_x), min(id) "
            "FROM demonstrations GROUP BY 1, 2, 3 ORDER BY 1 NULLS FIRST, 2 NULLS FIRST, min(id)"
        ).fetchall()
        merged: dict[tuple[Any, Any], list[Any]] = {}
        for robot, task, names, count, n_end, ident in rows:
            for what, value in (("robot", robot), ("task", task)):
                if value is not None and not isinstance(value, str):
                    raise DatabaseError(
                        f"{self._path}: corrupted row (id {ident}): column {what} holds "
                        f"{_describe(value)}, expected TEXT"
                    )
            try:
                joint_set = tuple(json.loads(names))
            except (TypeError, ValueError) as exc:
                raise DatabaseError(
                    f"{self._path}: corrupted row (id {ident}): bad joint_names JSON ({exc})"
                ) from exc
            entry = merged.setdefault((robot, task), [0, [], 0])
            entry[0] += int(count)
            entry[1].append(joint_set)
            entry[2] += int(n_end)
        return tuple(
            GroupInfo(robot, task, n, tuple(sets), n_end)
            for (robot, task), (n, sets, n_end) in merged.items()
        )

    def integrity_check(self) -> None:
        """Run SQLite's integrity check and decode every row; DatabaseError on any damage.

        Checks value types, every row's checksum (schema 2; the positions CRC-32
        on schema 1) and the plausibility limits.
        """
        with self._read() as conn:
            result = [r[0] for r in conn.execute("PRAGMA integrity_check")]
            if result != ["ok"]:
                raise DatabaseError(f"{self._path} is damaged: {'; '.join(result[:3])}")
            self._check_column_types(conn)
        self.all()

    # -- import / export

    def _own_files(self) -> list[Path]:
        return [Path(str(self._path) + s) for s in ("", "-wal", "-shm", "-journal")]

    def _is_own_file(self, other: str | os.PathLike[str]) -> bool:
        """Whether ``other`` is this database file or one of its SQLite side files."""
        target = Path(other)
        for own in self._own_files():
            if os.path.abspath(target) == os.path.abspath(own):
                return True
            with contextlib.suppress(OSError):
                if target.resolve() == own.resolve():
                    return True
                if target.exists() and own.exists() and os.path.samefile(target, own):
                    return True
        return False

    def export(self, path: str | os.PathLike[str], ids: Iterable[int] | None = None) -> int:
        """Write demonstrations to ``.csv`` or ``.npz`` (chosen by suffix); return how many.

        The file is written to a temporary name and renamed (shared
        :func:`gpdmp._io.atomic_write`), so an interrupted export never leaves a
        partial file. Every row is verified first (checksum, types, limits).

        Raises
        ------
        DatabaseError
            If ``path`` is this database file (or its ``-wal``/``-shm``/``-journal``),
            a row is damaged, or the demonstrations have different joints.
        """
        if self._is_own_file(path):
            raise DatabaseError(
                f"cannot export to {str(path)!r}: it is the database file {str(self._path)!r} "
                "itself (or one of its -wal/-shm files); choose another file name"
            )
        if ids is None:
            demos = self.all()
        else:
            with self.snapshot():
                demos = [self.get(i) for i in ids]
        write_movements(demos, path)
        return len(demos)

    def import_from(
        self,
        path: str | os.PathLike[str],
        *,
        limits: PlausibilityLimits | None = None,
        allow_duplicates: bool = False,
    ) -> AddResult:
        """Add every demonstration of a ``.csv``, ``.npz`` or another movement database.

        The whole file is read and validated first (against ``limits``, default
        this database's :attr:`limits`), then inserted in one transaction: a bad
        file raises DatabaseError and stores nothing. Ids are reassigned; the new
        ids are returned in file order. Demonstrations already stored (same
        content) are skipped and counted in ``skipped_duplicates``, so importing a
        file twice adds nothing the second time (unless ``allow_duplicates``).
        """
        if self._readonly:
            with self._write("import"):
                pass  # raises the read-only error
        if self._is_own_file(path):
            raise DatabaseError(
                f"cannot import {str(path)!r} into itself: it is the database file "
                f"{str(self._path)!r}"
            )
        demos = read_movements(path, limits=self._limits if limits is None else limits)
        return self.add_many(demos, allow_duplicates=allow_duplicates)


def _writable(path: Path) -> bool:
    """Whether SQLite can write ``path``: the file and its folder (for -wal/-shm)."""
    parent = path.parent if str(path.parent) else Path(".")
    return os.access(path, os.W_OK) and os.access(parent, os.W_OK)


# --------------------------------------------------------------------------- files


def _common_joints(demos: Sequence[Demonstration], fmt: str) -> tuple[str, ...]:
    if not demos:
        raise DatabaseError(f"nothing to export: no demonstrations ({fmt})")
    names = demos[0].joint_names
    for d in demos[1:]:
        if d.joint_names != names:
            raise DatabaseError(
                f"cannot export to {fmt}: demonstrations have different joints "
                f"({names} vs {d.joint_names}); export them separately"
            )
    return names  # type: ignore[return-value]


def _atomic_output(path: Path, mode: str, **kwargs: Any) -> contextlib.AbstractContextManager[Any]:
    """Temporary file, fsync, rename (shared :func:`gpdmp._io.atomic_write`)."""
    return atomic_write(path, mode, error_cls=DatabaseError, **kwargs)


def _demo_label(demo: Demonstration, i: int) -> int:
    return demo.id if demo.id is not None else i + 1


def write_csv(demos: Sequence[Demonstration], path: str | os.PathLike[str]) -> None:
    """Write demonstrations to the CSV long format (one row per sample).

    Layout (README, "The CSV long format"): line 1 ``# gpdmp-movements-csv 1``;
    line 2 the header ``demo_id, time_s, <joint>_rad..., endpoint_x_m,
    endpoint_y_m, endpoint_z_m, camera_endpoint_x_m, camera_endpoint_y_m,
    camera_endpoint_z_m, rate_hz, metadata_json``; then one row per sample.
    Endpoints repeat on every row of a demonstration (empty when unknown);
    ``metadata_json`` is on the first row of each demonstration only. Floats are
    written with 17 significant digits, so a round trip is exact.
    """
    demos = list(demos)
    names = _common_joints(demos, "CSV")
    path = Path(path)
    header = ["demo_id", "time_s", *(f"{n}_rad" for n in names), *_TAIL_COLUMNS]
    labels = [_demo_label(d, i) for i, d in enumerate(demos)]
    if len(set(labels)) != len(labels):
        labels = list(range(1, len(demos) + 1))
    with _atomic_output(path, "w", newline="", encoding="utf-8") as f:
        f.write(f"{_CSV_MAGIC} {CSV_FORMAT_VERSION}\n")
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(header)
        for label, demo in zip(labels, demos, strict=True):
            end = ["" if v is None else repr(v) for v in _xyz_or_nones(demo.endpoint)]
            cam = ["" if v is None else repr(v) for v in _xyz_or_nones(demo.camera_endpoint)]
            rate = repr(demo.rate_hz)
            meta = json.dumps(demo.metadata, allow_nan=False, sort_keys=True)
            for k, (t, q) in enumerate(
                zip(demo.times.tolist(), demo.positions.tolist(), strict=True)
            ):
                writer.writerow(
                    [label, repr(t), *map(repr, q), *end, *cam, rate, meta if k == 0 else ""]
                )


def _parse_float(path: Path, text: str, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise DatabaseError(
            f"{path}: line {line}: column {column} is not a number: {text!r}"
        ) from None
    if not math.isfinite(value):
        raise DatabaseError(f"{path}: line {line}: column {column} is not finite: {text!r}")
    return value


def _parse_xyz(
    path: Path, fields: Sequence[str], line: int, columns: Sequence[str]
) -> tuple | None:
    if all(f == "" for f in fields):
        return None
    if any(f == "" for f in fields):
        raise DatabaseError(
            f"{path}: line {line}: {', '.join(columns)} must be all empty or all numbers"
        )
    return tuple(_parse_float(path, f, line, c) for f, c in zip(fields, columns, strict=True))


def read_csv(
    path: str | os.PathLike[str], *, limits: PlausibilityLimits | None = None
) -> list[Demonstration]:
    """Read the CSV long format written by :func:`write_csv`; validate every row.

    A UTF-8 byte-order mark at the start (as Excel writes) is accepted.

    Parameters
    ----------
    path
        The ``.csv`` file.
    limits
        Plausibility bounds (default :data:`DEFAULT_LIMITS`).

    Raises
    ------
    DatabaseError
        If the file is not ours, has a newer format version, or any row is bad
        (wrong field count, non-numbers, NaN/inf, implausible values, times that
        do not follow ``rate_hz``, endpoints that change within a demonstration,
        rows of one demonstration that are not contiguous). The message names
        the file, the line and the column.
    """
    path = Path(path)
    limits = _clean_limits(limits)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            first = f.readline().rstrip("\r\n")
            if not first.startswith(_CSV_MAGIC):
                raise DatabaseError(
                    f"{path} is not a gpdmp movement CSV (line 1 must be '{_CSV_MAGIC} N')"
                )
            try:
                version = int(first[len(_CSV_MAGIC) :].strip())
            except ValueError:
                raise DatabaseError(f"{path}: bad format line {first!r}") from None
            if version > CSV_FORMAT_VERSION:
                raise DatabaseError(
                    f"{path} has CSV format version {version}, newer than this gpdmp "
                    f"understands ({CSV_FORMAT_VERSION}); upgrade gpdmp"
                )
            if version < 1:
                raise DatabaseError(f"{path}: bad CSV format version {version}")
            rows = csv.reader(f)
            header = next(rows, None)
            return _parse_csv_rows(path, header, rows, limits)
    except UnicodeDecodeError as exc:
        raise DatabaseError(f"{path} is not a UTF-8 text CSV: {exc}") from exc
    except csv.Error as exc:
        raise DatabaseError(f"{path}: malformed CSV: {exc}") from exc


def _parse_csv_rows(
    path: Path, header: list[str] | None, rows: Iterator[list[str]], limits: PlausibilityLimits
) -> list[Demonstration]:
    if header is None:
        raise DatabaseError(f"{path}: the header line is missing")
    n_tail = len(_TAIL_COLUMNS)
    if (
        len(header) < 3 + n_tail
        or header[:2] != ["demo_id", "time_s"]
        or tuple(header[-n_tail:]) != _TAIL_COLUMNS
    ):
        raise DatabaseError(
            f"{path}: unexpected header; expected demo_id, time_s, <joint>_rad..., "
            f"{', '.join(_TAIL_COLUMNS)}"
        )
    joint_cols = header[2:-n_tail]
    if not all(c.endswith("_rad") and len(c) > 4 for c in joint_cols):
        raise DatabaseError(f"{path}: joint columns must be named <joint>_rad, got {joint_cols}")
    names = tuple(c[:-4] for c in joint_cols)
    d = len(names)
    groups: list[dict[str, Any]] = []
    seen: set[str] = set()
    current: dict[str, Any] | None = None
    for line_no, fields in enumerate(rows, start=3):
        if not fields:
            continue  # blank line
        if len(fields) != len(header):
            raise DatabaseError(
                f"{path}: line {line_no} has {len(fields)} fields, the header has {len(header)}"
            )
        label = fields[0].strip()
        if not label:
            raise DatabaseError(f"{path}: line {line_no}: demo_id is empty")
        tail = fields[-n_tail:]
        if current is None or label != current["label"]:
            if label in seen:
                raise DatabaseError(
                    f"{path}: line {line_no}: rows of demo_id {label} are not contiguous"
                )
            seen.add(label)
            where = f"{path}: line {line_no}: metadata_json"
            metadata = parse_metadata_json(tail[7], where) if tail[7].strip() else {}
            current = {
                "label": label,
                "line": line_no,
                "tail": tail[:7],
                "times": [],
                "q": [],
                "lines": [],
                "metadata": metadata,
            }
            groups.append(current)
        else:
            if tail[:7] != current["tail"]:
                raise DatabaseError(
                    f"{path}: line {line_no}: endpoint or rate_hz differ from the first row of "
                    f"demo_id {label} (line {current['line']})"
                )
            if tail[7].strip():
                raise DatabaseError(
                    f"{path}: line {line_no}: metadata_json belongs on the first row of a demo only"
                )
        current["lines"].append(line_no)
        current["times"].append(_parse_float(path, fields[1], line_no, "time_s"))
        current["q"].append(
            [
                _parse_float(path, v, line_no, c)
                for v, c in zip(fields[2 : 2 + d], joint_cols, strict=True)
            ]
        )
    if not groups:
        raise DatabaseError(f"{path} contains no demonstrations")
    demos = []
    for g in groups:
        line, tail = g["line"], g["tail"]
        rate = _parse_float(path, tail[6], line, "rate_hz")
        q = np.array(g["q"], dtype=np.float64)
        bad = _check_joint_range(q, names, limits)
        if bad is not None:
            k, j = bad
            raise DatabaseError(
                f"{path}: line {g['lines'][k]}: column {joint_cols[j]}: demo_id {g['label']} "
                + _joint_range_message(q, names, k, j, limits.max_abs_joint_rad)
            )
        try:
            demo = Demonstration(
                q,
                rate_hz=rate,
                joint_names=names,
                endpoint=_parse_xyz(path, tail[0:3], line, _ENDPOINT_COLUMNS),
                camera_endpoint=_parse_xyz(path, tail[3:6], line, _CAMERA_COLUMNS),
                metadata=g["metadata"],
                limits=limits,
            )
        except DatabaseError as exc:
            raise DatabaseError(f"{path}: demo_id {g['label']} (line {line}): {exc}") from exc
        times = np.array(g["times"])
        worst = np.max(np.abs(times - demo.times))
        if worst > 1e-3 / rate:
            k = int(np.argmax(np.abs(times - demo.times)))
            raise DatabaseError(
                f"{path}: line {g['lines'][k]}: time_s {float(times[k])!r} does not match sample {k} "
                f"at {rate:g} Hz ({float(demo.times[k])!r} s)"
            )
        demos.append(demo)
    return demos


def write_npz(demos: Sequence[Demonstration], path: str | os.PathLike[str]) -> None:
    """Write demonstrations to a compressed ``.npz`` (no pickled objects).

    Arrays: ``format`` ("gpdmp-movements"), ``format_version`` (1),
    ``joint_names`` (D,), ``positions`` (sum of T, D) radians, all trajectories
    stacked, ``offsets`` (N + 1,) so demonstration ``i`` is
    ``positions[offsets[i]:offsets[i + 1]]``, ``rate_hz`` (N,), ``demo_id`` (N,),
    ``endpoint_m`` and ``camera_endpoint_m`` (N, 3) with NaN rows when unknown,
    ``metadata_json`` (N,) JSON strings.
    """
    demos = list(demos)
    names = _common_joints(demos, "npz")
    path = Path(path)
    if path.suffix != ".npz":
        raise DatabaseError(f"an npz file name must end in .npz, got {path.name}")

    def xyz(v: np.ndarray | None) -> np.ndarray:
        return np.full(3, np.nan) if v is None else v

    arrays = {
        "format": np.array(_NPZ_MAGIC),
        "format_version": np.array(NPZ_FORMAT_VERSION, dtype=np.int64),
        "joint_names": np.array(names, dtype=str),
        "positions": np.concatenate([d.positions for d in demos]).astype(_DTYPE),
        "offsets": np.concatenate([[0], np.cumsum([d.n_samples for d in demos])]).astype(np.int64),
        "rate_hz": np.array([d.rate_hz for d in demos], dtype=np.float64),
        "demo_id": np.array([_demo_label(d, i) for i, d in enumerate(demos)], dtype=np.int64),
        "endpoint_m": np.array([xyz(d.endpoint) for d in demos], dtype=np.float64),
        "camera_endpoint_m": np.array([xyz(d.camera_endpoint) for d in demos], dtype=np.float64),
        "metadata_json": np.array(
            [json.dumps(d.metadata, allow_nan=False, sort_keys=True) for d in demos], dtype=str
        ),
    }
    with _atomic_output(path, "wb") as f:
        np.savez_compressed(f, **arrays)


_NPZ_KEYS = (
    "format",
    "format_version",
    "joint_names",
    "positions",
    "offsets",
    "rate_hz",
    "demo_id",
    "endpoint_m",
    "camera_endpoint_m",
    "metadata_json",
)


def read_npz(
    path: str | os.PathLike[str], *, limits: PlausibilityLimits | None = None
) -> list[Demonstration]:
    """Read a ``.npz`` written by :func:`write_npz` (``allow_pickle=False``); validate all.

    Every demonstration is checked against ``limits`` (default
    :data:`DEFAULT_LIMITS`); a bad one raises DatabaseError naming the file, the
    demonstration and the field.
    """
    path = Path(path)
    limits = _clean_limits(limits)
    try:
        with np.load(path, allow_pickle=False) as data:
            if not hasattr(data, "files"):
                raise DatabaseError(f"{path} is a single .npy array, not a gpdmp movement .npz")
            if "format" not in data.files or str(data["format"][()]) != _NPZ_MAGIC:
                raise DatabaseError(f"{path} is not a gpdmp movement .npz (no 'format' marker)")
            version = int(data["format_version"][()]) if "format_version" in data.files else 0
            if version > NPZ_FORMAT_VERSION:
                raise DatabaseError(
                    f"{path} has npz format version {version}, newer than this gpdmp "
                    f"understands ({NPZ_FORMAT_VERSION}); upgrade gpdmp"
                )
            missing = [k for k in _NPZ_KEYS if k not in data.files]
            if missing or version < 1:
                raise DatabaseError(f"{path}: missing arrays {missing} or bad format_version")
            arrays = {k: data[k] for k in _NPZ_KEYS}
    except DatabaseError:
        raise
    except (OSError, ValueError, EOFError, KeyError, TypeError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise DatabaseError(f"{path} is not a readable .npz file: {exc}") from exc
    except Exception as exc:  # zipfile.BadZipFile and friends from a damaged archive
        raise DatabaseError(f"{path} is a damaged .npz file: {exc}") from exc
    return _demos_from_npz(path, arrays, limits)


def _demos_from_npz(
    path: Path, a: Mapping[str, np.ndarray], limits: PlausibilityLimits
) -> list[Demonstration]:
    names = a["joint_names"]
    positions, offsets = a["positions"], a["offsets"]
    n = a["rate_hz"].shape[0] if a["rate_hz"].ndim == 1 else -1
    problems = []
    n_names = names.shape[0] if names.ndim == 1 else -1
    if names.ndim != 1 or names.dtype.kind != "U":
        problems.append(f"joint_names must be a 1-D string array, got shape {names.shape}")
    if positions.ndim != 2 or positions.dtype.kind != "f" or positions.shape[1] != n_names:
        problems.append(f"positions must be float (sum T, {n_names}), got {positions.shape}")
    if a["rate_hz"].dtype.kind not in "fiu":
        problems.append("rate_hz must be numbers")
    for key in ("endpoint_m", "camera_endpoint_m"):
        if a[key].dtype.kind != "f":
            problems.append(f"{key} must be floats (NaN for none)")
    if offsets.ndim != 1 or offsets.dtype.kind not in "iu" or offsets.shape[0] != n + 1 or n < 1:
        problems.append("offsets must be integers of length N + 1")
    elif (
        positions.ndim < 1
        or offsets[0] != 0
        or offsets[-1] != positions.shape[0]
        or np.any(np.diff(offsets) < 2)
    ):
        problems.append("offsets must start at 0, end at len(positions), and step by >= 2")
    for key, shape in (
        ("demo_id", (n,)),
        ("endpoint_m", (n, 3)),
        ("camera_endpoint_m", (n, 3)),
        ("metadata_json", (n,)),
    ):
        if a[key].shape != shape:
            problems.append(f"{key} must have shape {shape}, got {a[key].shape}")
    if a["metadata_json"].dtype.kind != "U":
        problems.append("metadata_json must be strings")
    if problems:
        raise DatabaseError(f"{path}: corrupted arrays: {'; '.join(problems)}")
    demos = []
    for i in range(n):

        def xyz(v: np.ndarray, what: str, i: int = i) -> np.ndarray | None:
            if np.all(np.isnan(v)):
                return None
            if np.any(np.isnan(v)):
                raise DatabaseError(f"{what} is partly NaN")
            return v

        try:
            metadata = parse_metadata_json(
                str(a["metadata_json"][i]), f"{path}: demonstration {i}: metadata_json"
            )
            demos.append(
                Demonstration(
                    positions[offsets[i] : offsets[i + 1]],
                    rate_hz=float(a["rate_hz"][i]),
                    joint_names=tuple(str(s) for s in names),
                    endpoint=xyz(a["endpoint_m"][i], "endpoint"),
                    camera_endpoint=xyz(a["camera_endpoint_m"][i], "camera endpoint"),
                    metadata=metadata,
                    limits=limits,
                )
            )
        except ValueError as exc:  # includes DatabaseError and JSON errors
            raise DatabaseError(
                f"{path}: demonstration {i} (demo_id {a['demo_id'][i]}): {exc}"
            ) from exc
    return demos


def write_movements(demos: Sequence[Demonstration], path: str | os.PathLike[str]) -> None:
    """Write to ``.csv`` or ``.npz`` according to the suffix."""
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        write_csv(demos, path)
    elif suffix == ".npz":
        write_npz(demos, path)
    else:
        raise DatabaseError(f"unknown export format {suffix!r}: use a .csv or .npz file name")


def read_movements(
    path: str | os.PathLike[str], *, limits: PlausibilityLimits | None = None
) -> list[Demonstration]:
    """Read every demonstration of a ``.csv``, ``.npz`` or movement database file.

    The format is chosen by suffix (``.csv``, ``.npz``; anything else is opened
    as a movement database, ``readonly=True``: the file is never changed).
    ``limits`` as in :func:`read_csv` (default :data:`DEFAULT_LIMITS`).
    """
    p = Path(path)
    if not p.is_file():
        raise DatabaseError(f"no such file: {p}")
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return read_csv(p, limits=limits)
    if suffix == ".npz":
        return read_npz(p, limits=limits)
    with MovementDatabase.open(p, readonly=True, limits=limits) as other:
        demos = other.all()
    return demos
