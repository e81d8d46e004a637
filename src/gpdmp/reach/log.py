"""The record of a reach, tick by tick (:class:`ReachLog`), and its ``.npz`` / JSON files.

The controller appends one :class:`ReachTick` per control tick with
:meth:`ReachLog.record`. A log file holds the per-tick columns and a JSON
header (``format``, ``format_version``, ``rate_hz``, the joint counts, the
phase names, the events and the run's metadata); :meth:`ReachLog.load` reads
every version written so far.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp._io import atomic_write, atomic_write_text, load_npz
from gpdmp.errors import ReachError
from gpdmp.reach.phases import ReachPhase
from gpdmp.reach.timing import TickTiming
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.robot.protocols import arm_joint_count, head_joint_count

__all__ = [
    "LOG_FORMAT_VERSION",
    "LOG_INITIAL_ROWS",
    "LOG_MAX_INITIAL_ROWS",
    "ReachLog",
    "ReachTick",
]

LOG_FORMAT_VERSION = 1
_LOG_MAGIC = "gpdmp-reach-log"

#: Rows a run's :class:`ReachLog` starts with (8.5 s at 120 Hz); it doubles when full.
LOG_INITIAL_ROWS = 1024
#: The most rows a :class:`ReachLog` may be created with at once.
LOG_MAX_INITIAL_ROWS = 10_000_000

_TICK_FIELDS: dict[str, int] = {
    # name -> width (0 = scalar); -1: one column per arm joint, -2: per head joint
    "time_s": 0,
    "phase": 0,
    "estimate_m": 3,
    "filtered_m": 3,
    "true_target_m": 3,
    "goal_target_m": 3,
    "q_cmd_rad": -1,
    "q_meas_rad": -1,
    "goal_rad": -1,
    "head_rad": -2,
    "target_speed_m_s": 0,
    "control_s": 0,
    "control_cpu_s": 0,
    "estimate_s": 0,
}


@dataclass(frozen=True, slots=True)
class ReachTick:
    """One control tick as the log records it (the columns of :class:`ReachLog`).

    Arrays are copied into the log; None records NaN.

    Attributes
    ----------
    time_s
        The robot's time at the tick, seconds.
    phase
        The phase the tick started in.
    estimate_m
        The raw estimate (3,) of this tick, metres (NaN when not seen or not estimated).
    filtered_m
        The filter's best estimate (3,), or None before the first sighting.
    true_target_m
        The true target (3,) when known, else None.
    goal_target_m
        The target (3,) whose skill query gave the current goal (NaN before the reach).
    q_cmd_rad, q_meas_rad
        Commanded and measured arm joints (n,).
    goal_rad
        The DMP's (filtered) goal (n,) while moving to the target, else None.
    head_rad
        Measured head joints (h,).
    target_speed_m_s
        The filtered target speed.
    control_s, control_cpu_s
        The controller's own work in the tick: wall-clock and thread CPU seconds.
    estimate_s
        The estimator's wall-clock time in the tick (0 when it was not called).
    """

    time_s: float
    phase: ReachPhase
    estimate_m: np.ndarray
    filtered_m: np.ndarray | None
    true_target_m: np.ndarray | None
    goal_target_m: np.ndarray
    q_cmd_rad: np.ndarray
    q_meas_rad: np.ndarray
    goal_rad: np.ndarray | None
    head_rad: np.ndarray
    target_speed_m_s: float
    control_s: float
    control_cpu_s: float
    estimate_s: float


class ReachLog:
    """Everything a run did, tick by tick (arrays filled in place, doubled when full).

    Per-tick arrays (first axis: ticks): ``time_s``, ``phase`` (:class:`ReachPhase`
    codes), ``estimate_m`` (raw estimate, NaN when not seen or not estimated),
    ``filtered_m`` (filter output), ``true_target_m`` (NaN when unknown),
    ``goal_target_m`` (the target whose skill query gave the current goal),
    ``q_cmd_rad`` / ``q_meas_rad`` (commanded and measured arm joints), ``goal_rad``
    (the DMP's goal, NaN outside REACH), ``head_rad``, ``target_speed_m_s``,
    ``control_s`` (controller work in the tick, wall-clock, without the
    estimator and the robot's wait), ``control_cpu_s`` (the same in the thread's
    CPU time: without the time the OS gave to other processes) and
    ``estimate_s`` (the estimator's wall-clock time: images and vision).
    Hand positions and errors are computed from them by forward kinematics
    (:attr:`hand_m`, :meth:`hand_error_m`). ``events`` lists phase changes, goal
    changes and the stop reason as JSON-ready dicts.

    ``capacity`` is the number of rows allocated at first (at most
    :data:`LOG_MAX_INITIAL_ROWS`); recording past it doubles the arrays, so a
    run's memory follows its length, not its time limit.

    The joint columns follow the robot: ``q_cmd_rad``, ``q_meas_rad`` and
    ``goal_rad`` have :attr:`n_joints` columns (the kinematics' ``n_joints``),
    ``head_rad`` has :attr:`n_head` (the rows of ``head_limits``; 0 for an arm
    without a head). ``kinematics`` defaults to the HOAP-3 (4 and 2).
    """

    def __init__(
        self,
        capacity: int,
        rate_hz: float,
        kinematics: Any | None = None,
        *,
        n_joints: int | None = None,
        n_head: int | None = None,
    ) -> None:
        if (
            isinstance(capacity, bool)
            or not isinstance(capacity, int | np.integer)
            or not 1 <= capacity <= LOG_MAX_INITIAL_ROWS
        ):
            raise ReachError(
                f"a reach log's capacity must be an integer in [1, {LOG_MAX_INITIAL_ROWS}], "
                f"got {capacity!r}"
            )
        capacity = int(capacity)
        self.rate_hz = float(rate_hz)
        self.kinematics = kinematics if kinematics is not None else HOAP3()
        n_arm = arm_joint_count(self.kinematics) if n_joints is None else int(n_joints)
        n_h = head_joint_count(self.kinematics) if n_head is None else int(n_head)
        if n_arm < 1 or n_h < 0:
            raise ReachError(f"a reach log needs n_joints >= 1 and n_head >= 0, got {n_arm}, {n_h}")
        self.n_joints = n_arm
        self.n_head = n_h
        self._widths = {
            k: (n_arm if w == -1 else n_h if w == -2 else w) for k, w in _TICK_FIELDS.items()
        }
        self.n = 0
        self.events: list[dict[str, Any]] = []
        self.meta: dict[str, Any] = {}
        self._columns: dict[str, np.ndarray] = {}
        for name, w in _TICK_FIELDS.items():
            shape = (capacity,) if w == 0 else (capacity, self._widths[name])
            self._columns[name] = (
                np.zeros(shape, np.int8) if name == "phase" else np.full(shape, np.nan)
            )

    @property
    def capacity(self) -> int:
        """Rows allocated (recorded rows: ``len(log)``)."""
        return int(self._columns["time_s"].shape[0])

    @property
    def nbytes(self) -> int:
        """Bytes held by the per-tick arrays."""
        return sum(int(arr.nbytes) for arr in self._columns.values())

    def __len__(self) -> int:
        return self.n

    def __getattr__(self, name: str) -> np.ndarray:
        columns = self.__dict__.get("_columns")
        if columns is not None and name in _TICK_FIELDS:
            return columns[name][: self.__dict__["n"]]
        raise AttributeError(name)

    def record(self, tick: ReachTick) -> None:
        """Append one tick (a :class:`ReachTick`); the arrays double when full.

        A column given as None is recorded as NaN (not seen, unknown, not moving).

        Raises
        ------
        ValueError
            A value whose shape does not fit its column (e.g. the wrong joint count).
        """
        i = self.n
        if i >= self.capacity:
            self._grow()
        columns = self._columns
        for name in _TICK_FIELDS:
            value = getattr(tick, name)
            columns[name][i] = np.nan if value is None else value
        self.n = i + 1

    def _grow(self) -> None:
        """Double the arrays (geometric growth: amortised O(1) per row)."""
        for name, arr in self._columns.items():
            extra = np.full_like(arr, np.nan) if arr.dtype.kind == "f" else np.zeros_like(arr)
            self._columns[name] = np.concatenate([arr, extra])

    # ---- derived
    @property
    def hand_m(self) -> np.ndarray:
        """Measured hand positions (n, 3), metres (forward kinematics of ``q_meas_rad``)."""
        q = self.q_meas_rad
        return self.kinematics.forward_kinematics(q) if len(q) else np.zeros((0, 3))

    @property
    def hand_cmd_m(self) -> np.ndarray:
        """Commanded hand positions (n, 3), metres."""
        q = self.q_cmd_rad
        return self.kinematics.forward_kinematics(q) if len(q) else np.zeros((0, 3))

    def hand_error_m(self, against: str = "true") -> np.ndarray:
        """Distance hand - target per tick (n,), metres; ``against`` is "true" or "filtered"."""
        ref = self.true_target_m if against == "true" else self.filtered_m
        return np.linalg.norm(self.hand_m - ref, axis=1)

    def phase_slice(self, phase: ReachPhase) -> slice:
        """Ticks of the first contiguous run of ``phase`` (empty slice if never visited)."""
        idx = np.flatnonzero(self.phase == int(phase))
        if idx.size == 0:
            return slice(0, 0)
        end = idx[0]
        while end + 1 < self.n and self.phase[end + 1] == int(phase):
            end += 1
        return slice(int(idx[0]), int(end) + 1)

    def timing(self) -> TickTiming:
        """Statistics of the per-tick controller and estimator times."""
        return TickTiming.from_samples(self.control_s, self.estimate_s, self.control_cpu_s)

    # ---- persistence
    def _arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in _TICK_FIELDS}

    def _header(self) -> dict[str, Any]:
        return {
            "format": _LOG_MAGIC,
            "format_version": LOG_FORMAT_VERSION,
            "rate_hz": self.rate_hz,
            "n_joints": self.n_joints,
            "n_head": self.n_head,
            "phases": [p.name for p in ReachPhase],
            "events": self.events,
            "meta": self.meta,
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Save as ``.npz`` (arrays + a JSON header) or ``.json`` (by the suffix); atomic."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".npz", ".json"):
            raise ReachError(f"a reach log is saved as .npz or .json, got {path.name!r}")
        if suffix == ".npz":
            header = np.array(json.dumps(self._header(), allow_nan=False))
            with atomic_write(path, "wb", error_cls=ReachError) as fh:
                np.savez_compressed(fh, header_json=header, **self._arrays())
        else:
            doc = self._header()
            doc["ticks"] = {k: _nan_to_none(v) for k, v in self._arrays().items()}
            atomic_write_text(path, json.dumps(doc, allow_nan=False), error_cls=ReachError)

    @classmethod
    def load(cls, path: str | os.PathLike[str], kinematics: Any | None = None) -> ReachLog:
        """Read a log written by :meth:`save` (``kinematics``: the arm's, default the HOAP-3).

        The joint columns are the file's (older files without ``n_joints`` /
        ``n_head`` in the header: 4 and 2, the HOAP-3's).
        """
        path = Path(path)
        try:
            if path.suffix.lower() == ".npz":
                z = load_npz(path, ReachError, "gpdmp reach log", required=("header_json",))
                header = json.loads(str(z["header_json"]))
                arrays = {k: z[k] for k in _TICK_FIELDS}
            else:
                doc = json.loads(path.read_text(encoding="utf-8"))
                header = doc
                widths = _header_widths(header)
                arrays = {
                    k: np.array(
                        [np.nan if v is None else v for v in _flat(doc["ticks"][k])], dtype=float
                    ).reshape(_shape(doc["ticks"][k], w, widths))
                    for k, w in _TICK_FIELDS.items()
                }
        except ReachError:
            raise
        except (KeyError, ValueError, OSError, TypeError, json.JSONDecodeError) as exc:
            raise ReachError(f"{path}: not a readable gpdmp reach log ({exc})") from exc
        if header.get("format") != _LOG_MAGIC:
            raise ReachError(f"{path}: not a gpdmp reach log")
        if int(header.get("format_version", 0)) > LOG_FORMAT_VERSION:
            raise ReachError(f"{path}: reach log format {header['format_version']} is newer")
        n = int(arrays["time_s"].shape[0])
        n_arm, n_h = _header_widths(header)
        for k, w in _TICK_FIELDS.items():
            want = _shape([None] * n, w, (n_arm, n_h))
            if arrays[k].shape != want:
                raise ReachError(
                    f"{path}: reach log column {k!r} has shape {arrays[k].shape}, expected {want}"
                )
        if kinematics is not None and arm_joint_count(kinematics) != n_arm:
            raise ReachError(
                f"{path}: the log has {n_arm} arm joints, the kinematics "
                f"{arm_joint_count(kinematics)}"
            )
        log = cls(max(n, 1), float(header["rate_hz"]), kinematics, n_joints=n_arm, n_head=n_h)
        for k, arr in arrays.items():
            log._columns[k][:n] = arr.astype(log._columns[k].dtype)
        log.n = n
        log.events = list(header.get("events", []))
        log.meta = dict(header.get("meta", {}))
        return log

    # ---- learning
    def to_demonstration(self, *, use: str = "measured", settle_tolerance_rad: float = 1e-4) -> Any:
        """The reach as a :class:`gpdmp.learning.database.Demonstration` (successful runs only).

        Parameters
        ----------
        use
            ``"measured"`` (the joint angles the robot read, as kinesthetic
            recording does) or ``"commanded"``.
        settle_tolerance_rad
            The convergence tail is cut: the movement ends at the last sample
            farther than this from the final posture (so the learned duration is
            the movement's, not the settling's).

        Returns
        -------
        Demonstration
            Joint angles from the start posture to the end of the reach at the
            control rate; ``endpoint`` is the hand at the end (forward kinematics,
            as the paper computed its endpoints) and ``camera_endpoint`` the
            filtered estimate of the object there (where the cameras saw it: the
            paper's bias-cancelling training query, Fig. 7).
        """
        from gpdmp.learning.database import Demonstration

        if use not in ("measured", "commanded"):
            raise ReachError(f"use must be 'measured' or 'commanded', got {use!r}")
        if not self.meta.get("success", False):
            raise ReachError(
                "only a successful reach can become a demonstration "
                f"(this run: {self.meta.get('reason', 'unfinished')})"
            )
        sl = self.phase_slice(ReachPhase.REACH)
        if sl.stop - sl.start < 2 or sl.start < 1:
            raise ReachError("the log has no reach movement to convert")
        if use == "measured":  # what the arm read from the start of the reach to its end
            q = self.q_meas_rad[sl.start : min(sl.stop + 1, self.n)]
        else:  # the posture before the first command, then the commands
            q = self.q_cmd_rad[sl.start - 1 : sl.stop]
        moving = np.flatnonzero(np.max(np.abs(q - q[-1]), axis=1) > settle_tolerance_rad)
        end = max(int(moving[-1]) + 2, 2) if moving.size else 2
        q = q[: min(end, len(q))]
        endpoint = self.kinematics.forward_kinematics(q[-1])
        cam = self.filtered_m[sl.stop - 1]
        truth = self.true_target_m[sl.stop - 1]
        return Demonstration(
            q,
            rate_hz=self.rate_hz,
            joint_names=self.kinematics.joint_names,
            endpoint=endpoint,
            camera_endpoint=cam if np.all(np.isfinite(cam)) else None,
            metadata={
                "source": "reach",
                "joints": use,
                "final_error_mm": self.meta.get("final_error_mm"),
                "goal_changes": self.meta.get("goal_changes"),
                "true_target_m": truth.tolist() if np.all(np.isfinite(truth)) else None,
            },
        )


def _nan_to_none(a: np.ndarray) -> list[Any]:
    out = a.astype(float).tolist()

    def fix(v: Any) -> Any:
        if isinstance(v, list):
            return [fix(x) for x in v]
        return None if (isinstance(v, float) and not math.isfinite(v)) else v

    return fix(out)


def _flat(v: Any) -> list[Any]:
    if isinstance(v, list):
        return [x for item in v for x in _flat(item)]
    return [v]


def _header_widths(header: dict[str, Any]) -> tuple[int, int]:
    """(arm joints, head joints) of a log's header (files before they were recorded: 4, 2)."""
    try:
        n_arm, n_h = int(header.get("n_joints", 4)), int(header.get("n_head", 2))
    except (TypeError, ValueError) as exc:
        raise ReachError(f"the reach log's joint counts are not integers ({exc})") from exc
    if n_arm < 1 or n_h < 0:
        raise ReachError(f"the reach log's joint counts {n_arm}, {n_h} are not valid")
    return n_arm, n_h


def _shape(v: list[Any], width: int, widths: tuple[int, int] = (4, 2)) -> tuple[int, ...]:
    if width == 0:
        return (len(v),)
    return (len(v), widths[0] if width == -1 else widths[1] if width == -2 else width)
