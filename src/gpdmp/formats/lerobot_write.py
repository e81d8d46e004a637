"""Writing demonstrations as a LeRobotDataset v3.0 folder (pyarrow); the layout is in :mod:`gpdmp.formats.lerobot`.

Needs pyarrow: ``pip install 'gpdmp[lerobot]'``.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp._io import atomic_write_text, make_temp_dir
from gpdmp.formats.base import FormatError
from gpdmp.formats.lerobot_layout import (
    _UNSPECIFIED_TASK,
    CHUNKS_SIZE,
    CODEBASE_VERSION,
    DATA_PATH,
    EPISODES_PATH,
    _pyarrow,
)
from gpdmp.learning.database import Demonstration

__all__ = ["write_lerobot"]


class _Stats:
    """Streaming min / max / mean / std / count of a vector feature (NaN ignored)."""

    def __init__(self, width: int) -> None:
        self.n = np.zeros(width)
        self.sum = np.zeros(width)
        self.sq = np.zeros(width)
        self.min = np.full(width, np.inf)
        self.max = np.full(width, -np.inf)

    def add(self, x: np.ndarray) -> None:
        ok = ~np.isnan(x)
        self.n += ok.sum(axis=0)
        z = np.where(ok, x, 0.0)
        self.sum += z.sum(axis=0)
        self.sq += (z * z).sum(axis=0)
        self.min = np.minimum(self.min, np.where(ok, x, np.inf).min(axis=0))
        self.max = np.maximum(self.max, np.where(ok, x, -np.inf).max(axis=0))

    def to_json(self) -> dict[str, Any]:
        n = np.maximum(self.n, 1)
        mean = self.sum / n
        std = np.sqrt(np.maximum(self.sq / n - mean * mean, 0.0))
        clean = lambda a: [float(v) if math.isfinite(v) else 0.0 for v in a]  # noqa: E731
        return {
            "min": clean(self.min),
            "max": clean(self.max),
            "mean": clean(mean),
            "std": clean(std),
            "count": [int(self.n.max()) if self.n.size else 0],
        }


def write_lerobot(
    demos: Iterable[Demonstration],
    folder: str | os.PathLike[str],
    *,
    robot_type: str | None = None,
    feature: str = "observation.state",
    endpoint_feature: str = "observation.endpoint",
    frames_per_file: int = 1_000_000,
) -> int:
    """Write demonstrations as a LeRobotDataset v3 folder; return the number of episodes.

    Streams: one episode at a time is held, frames go to Parquet files of at most
    ``frames_per_file`` frames (new file and, every 1000 files, new chunk). The
    folder is written under a temporary name next to ``folder`` and renamed at
    the end, so an interrupted export leaves no partial dataset.

    Layout: per frame ``episode_index``, ``frame_index``, ``timestamp``
    (float32, s), ``index``, ``task_index``, ``feature`` (the joint angles,
    float64 so a round trip is exact, names = joint names), ``action`` (the next
    frame's angles: the position command), and ``endpoint_feature`` (the
    endpoint, metres, repeated on every frame; NaN when unknown). Per episode
    (``meta/episodes``) LeRobot's columns plus ``gpdmp/robot``, ``gpdmp/task``,
    ``gpdmp/metadata_json``. ``robot_type`` (default: the demonstrations' robot
    when they all share one) goes to ``meta/info.json``.

    Raises
    ------
    FormatError
        No demonstrations, demonstrations with different joints or rates (a
        dataset has one ``fps``), or ``folder`` exists and is not empty.
    """
    pa, pq = _pyarrow()
    out = Path(folder)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FormatError(f"{out} exists and is not an empty folder; nothing was written")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise FormatError(f"{out}: the folder {parent} does not exist")
    tmp = make_temp_dir(parent, out.name)
    try:
        n = _write_into(pa, pq, demos, tmp, robot_type, feature, endpoint_feature, frames_per_file)
        if out.exists():
            out.rmdir()
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return n


def _write_into(
    pa: Any,
    pq: Any,
    demos: Iterable[Demonstration],
    root: Path,
    robot_type: str | None,
    feature: str,
    endpoint_feature: str,
    frames_per_file: int,
) -> int:
    writer = _DatasetWriter(pa, pq, root, (feature, endpoint_feature), frames_per_file)
    try:
        for k, demo in enumerate(demos):
            writer.add(k, demo)
    finally:
        writer.close()
    writer.write_meta(robot_type)
    return len(writer.episodes)


_EPISODE_COLUMNS = (
    ("episode_index", "int64"),
    ("tasks", "list<string>"),
    ("length", "int64"),
    ("data/chunk_index", "int64"),
    ("data/file_index", "int64"),
    ("dataset_from_index", "int64"),
    ("dataset_to_index", "int64"),
    ("meta/episodes/chunk_index", "int64"),
    ("meta/episodes/file_index", "int64"),
    ("gpdmp/robot", "string"),
    ("gpdmp/task", "string"),
    ("gpdmp/metadata_json", "string"),
)

#: pandas metadata of meta/tasks.parquet, so that pandas.read_parquet gives LeRobot's
#: task-indexed frame
_TASKS_PANDAS_META = {
    "index_columns": ["task"],
    "column_indexes": [],
    "columns": [
        {
            "name": "task_index",
            "field_name": "task_index",
            "pandas_type": "int64",
            "numpy_type": "int64",
            "metadata": None,
        },
        {
            "name": "task",
            "field_name": "task",
            "pandas_type": "unicode",
            "numpy_type": "object",
            "metadata": None,
        },
    ],
    "creator": {"library": "gpdmp"},
    "pandas_version": "2.2.0",
}


class _DatasetWriter:
    """Streams episodes into a LeRobotDataset v3 folder: data files first, metadata last."""

    def __init__(
        self, pa: Any, pq: Any, root: Path, features: tuple[str, str], frames_per_file: int
    ) -> None:
        self.pa, self.pq, self.root = pa, pq, root
        self.feature, self.endpoint_feature = features
        self.frames_per_file = frames_per_file
        self.names: tuple[str, ...] | None = None
        self.fps: float | None = None
        self.schema: Any = None
        self.writer: Any = None
        self.file_index, self.frames_in_file, self.total = 0, 0, 0
        self.episodes: list[dict[str, Any]] = []
        self.tasks: dict[str, int] = {}
        self.robots: set[str | None] = set()
        self.stats: dict[str, _Stats] = {}

    def _data_path(self, index: int) -> Path:
        p = self.root / DATA_PATH.format(
            chunk_index=index // CHUNKS_SIZE, file_index=index % CHUNKS_SIZE
        )
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def _start(self, demo: Demonstration) -> None:
        """The schema and statistics, from the first demonstration's joints and rate."""
        pa = self.pa
        self.names, self.fps = demo.joint_names, demo.rate_hz
        d = len(self.names)
        self.schema = pa.schema(
            [
                ("episode_index", pa.int64()),
                ("frame_index", pa.int64()),
                ("timestamp", pa.float32()),
                ("index", pa.int64()),
                ("task_index", pa.int64()),
                (self.feature, pa.list_(pa.float64())),
                ("action", pa.list_(pa.float64())),
                (self.endpoint_feature, pa.list_(pa.float64())),
            ]
        )
        self.stats = {
            self.feature: _Stats(d),
            "action": _Stats(d),
            self.endpoint_feature: _Stats(3),
        }

    def _check(self, k: int, demo: Demonstration) -> None:
        if demo.joint_names != self.names:
            raise FormatError(
                f"cannot export demonstration {demo.id or k + 1} to one LeRobot dataset: its "
                f"joints {demo.joint_names} differ from {self.names}; export them separately "
                "(gpdmp db filter)"
            )
        if demo.rate_hz != self.fps:
            raise FormatError(
                f"cannot export demonstration {demo.id or k + 1}: its rate {demo.rate_hz:g} Hz "
                f"differs from {self.fps:g} Hz and a LeRobot dataset has one fps"
            )

    def add(self, k: int, demo: Demonstration) -> None:
        """Write episode ``k``'s frames (a new data file when the current one is full)."""
        if self.names is None:
            self._start(demo)
        self._check(k, demo)
        if self.writer is None or self.frames_in_file >= self.frames_per_file:
            if self.writer is not None:
                self.writer.close()
                self.file_index += 1
            self.writer = self.pq.ParquetWriter(self._data_path(self.file_index), self.schema)
            self.frames_in_file = 0
        q, t = demo.positions, demo.n_samples
        task = demo.task if demo.task is not None else _UNSPECIFIED_TASK
        task_index = self.tasks.setdefault(task, len(self.tasks))
        action = np.vstack([q[1:], q[-1:]])
        end = np.full((t, 3), np.nan) if demo.endpoint is None else np.tile(demo.endpoint, (t, 1))
        table = self.pa.table(
            {
                "episode_index": np.full(t, k, dtype=np.int64),
                "frame_index": np.arange(t, dtype=np.int64),
                "timestamp": (np.arange(t) / demo.rate_hz).astype(np.float32),
                "index": np.arange(self.total, self.total + t, dtype=np.int64),
                "task_index": np.full(t, task_index, dtype=np.int64),
                self.feature: self.pa.array(list(q)),
                "action": self.pa.array(list(action)),
                self.endpoint_feature: self.pa.array(list(end)),
            },
            schema=self.schema,
        )
        self.writer.write_table(table)
        self.stats[self.feature].add(q)
        self.stats["action"].add(action)
        self.stats[self.endpoint_feature].add(end)
        self.episodes.append(self._episode_row(k, demo, task, t))
        self.robots.add(demo.robot)
        self.total += t
        self.frames_in_file += t

    def _episode_row(self, k: int, demo: Demonstration, task: str, t: int) -> dict[str, Any]:
        return {
            "episode_index": k,
            "tasks": [task],
            "length": t,
            "data/chunk_index": self.file_index // CHUNKS_SIZE,
            "data/file_index": self.file_index % CHUNKS_SIZE,
            "dataset_from_index": self.total,
            "dataset_to_index": self.total + t,
            "meta/episodes/chunk_index": 0,
            "meta/episodes/file_index": 0,
            "gpdmp/robot": demo.robot,
            "gpdmp/task": demo.task,
            "gpdmp/metadata_json": json.dumps(demo.metadata, sort_keys=True, allow_nan=False),
        }

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def write_meta(self, robot_type: str | None) -> None:
        """meta/episodes, meta/tasks.parquet, meta/info.json and meta/stats.json."""
        if self.names is None or self.fps is None:
            raise FormatError("nothing to export: no demonstrations")
        pa, pq = self.pa, self.pq
        types = {"int64": pa.int64(), "string": pa.string(), "list<string>": pa.list_(pa.string())}
        ep_schema = pa.schema([(name, types[kind]) for name, kind in _EPISODE_COLUMNS])
        ep_path = self.root / EPISODES_PATH.format(chunk_index=0, file_index=0)
        ep_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(self.episodes, schema=ep_schema), ep_path)
        task_rows = sorted(self.tasks.items(), key=lambda kv: kv[1])
        task_table = pa.table(
            {"task_index": [i for _, i in task_rows], "task": [t for t, _ in task_rows]},
            schema=pa.schema([("task_index", pa.int64()), ("task", pa.string())]),
        ).replace_schema_metadata({"pandas": json.dumps(_TASKS_PANDAS_META)})
        pq.write_table(task_table, self.root / "meta" / "tasks.parquet")
        if robot_type is None and len(self.robots) == 1:
            robot_type = next(iter(self.robots))
        info = self._info(robot_type)
        atomic_write_text(self.root / "meta" / "info.json", json.dumps(info, indent=4) + "\n")
        atomic_write_text(
            self.root / "meta" / "stats.json",
            json.dumps({k: s.to_json() for k, s in self.stats.items()}, indent=2) + "\n",
        )

    def _info(self, robot_type: str | None) -> dict[str, Any]:
        """meta/info.json: the dataset's size, rate and features."""
        names = list(self.names or ())
        fps = float(self.fps or 0.0)

        def vector(width: int, labels: list[str]) -> dict[str, Any]:
            return {"dtype": "float64", "shape": [width], "names": labels}

        def scalar(dtype: str) -> dict[str, Any]:
            return {"dtype": dtype, "shape": [1], "names": None}

        return {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": robot_type,
            "total_episodes": len(self.episodes),
            "total_frames": self.total,
            "total_tasks": len(self.tasks),
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200,
            "fps": int(fps) if fps.is_integer() else fps,
            "splits": {"train": f"0:{len(self.episodes)}"},
            "data_path": DATA_PATH,
            "video_path": None,
            "features": {
                self.feature: vector(len(names), names),
                "action": vector(len(names), names),
                self.endpoint_feature: vector(3, ["x", "y", "z"]),
                "timestamp": scalar("float32"),
                "frame_index": scalar("int64"),
                "episode_index": scalar("int64"),
                "index": scalar("int64"),
                "task_index": scalar("int64"),
            },
        }
