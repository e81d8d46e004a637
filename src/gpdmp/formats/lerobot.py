"""LeRobot datasets (LeRobotDataset v3.0) from a local folder, read and written with pyarrow.

The layout (LeRobot's documented v3 format)::

    meta/info.json                         codebase_version "v3.0", fps, features, data_path, ...
    meta/episodes/chunk-000/file-000.parquet   one row per episode: episode_index, tasks,
                                           length, data/chunk_index, data/file_index,
                                           dataset_from_index, dataset_to_index
    meta/tasks.parquet                     task_index and the task string
    meta/stats.json                        per-feature statistics
    data/chunk-000/file-000.parquet        one row per frame: episode_index, frame_index,
                                           timestamp, index, task_index, observation.state, action

Each episode becomes one demonstration: the joint positions are a feature
(default ``observation.state``), optionally only some of its joints (``joints``,
by the names in ``meta/info.json``); the endpoint comes from a feature (its first
three values at the last frame, metres), from the forward kinematics of
``robot`` (``endpoint="fk"``) or is unknown. The final hand orientation
(metadata ``final_quat_wxyz``, ``final_yaw_rad``) comes from ``pose_feature``
at the last frame -- a quaternion ``[4]`` (in ``quat_order``, default ``xyzw``),
a position and quaternion ``[7]``, or a rotation matrix ``[9]`` (row-major) or
``[3, 3]`` -- or from ``robot``'s ``tip_pose`` (``pose_feature="fk"``). The robot label is ``robot`` or the
dataset's ``robot_type``; the task label is the episode's first task. The data
files are read in record batches, so memory is bounded by the longest episode.

Needs pyarrow: ``pip install 'gpdmp[lerobot]'``.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp._io import atomic_write_text, load_json, make_temp_dir
from gpdmp.formats.base import (
    POSE_SHAPES,
    DemoBuilder,
    FormatError,
    Reader,
    check_quat_order,
    endpoint_fk,
    register_reader,
    require,
    robot_label,
    select_columns,
)
from gpdmp.learning.database import Demonstration, PlausibilityLimits

__all__ = ["CODEBASE_VERSION", "LeRobotReader", "write_lerobot"]

#: The LeRobotDataset version written (and the major version read).
CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
CHUNKS_SIZE = 1000
_BATCH_ROWS = 8192
_UNSPECIFIED_TASK = "unspecified task"


def _pyarrow() -> tuple[Any, Any]:
    pa = require("pyarrow", "lerobot", "reading or writing a LeRobot dataset")
    pq = require("pyarrow.parquet", "lerobot", "reading or writing a LeRobot dataset")
    return pa, pq


def _feature_names(spec: Mapping[str, Any], key: str, width: int) -> list[str]:
    names = spec.get("names")
    if isinstance(names, Mapping) and len(names) == 1:
        names = next(iter(names.values()))
    if isinstance(names, list) and len(names) == width and all(isinstance(n, str) for n in names):
        return list(names)
    return [f"joint_{i}" for i in range(width)]


def _width(spec: Any, key: str, where: str) -> int:
    shape = spec.get("shape") if isinstance(spec, Mapping) else None
    if (
        not isinstance(shape, list)
        or len(shape) != 1
        or not isinstance(shape[0], int)
        or shape[0] < 1
    ):
        raise FormatError(f"{where}feature {key!r} has shape {shape!r}, expected [N] (a vector)")
    return int(shape[0])


def _vectors(pa: Any, column: Any, width: int, where: str) -> np.ndarray:
    """A list / fixed-size-list column of ``width`` numbers as an (n, width) float64 array."""
    if isinstance(column, pa.ChunkedArray):
        column = column.combine_chunks()
    kind = column.type
    if pa.types.is_fixed_size_list(kind):
        if kind.list_size != width:
            raise FormatError(f"{where}has {kind.list_size} values per frame, expected {width}")
    elif pa.types.is_list(kind) or pa.types.is_large_list(kind):
        lengths = np.asarray(column.value_lengths().fill_null(-1))
        if lengths.size and (lengths.min() != width or lengths.max() != width):
            k = int(np.argmax(lengths != width))
            raise FormatError(f"{where}frame {k} has {lengths[k]} values, expected {width}")
    else:
        raise FormatError(f"{where}is of type {kind}, expected a list of numbers")
    if column.null_count:
        raise FormatError(f"{where}has missing (null) frames")
    flat = column.flatten()
    if flat.null_count:
        raise FormatError(f"{where}has missing (null) values")
    try:
        values = np.asarray(flat.to_numpy(zero_copy_only=False), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FormatError(f"{where}is not numeric: {exc}") from exc
    return values.reshape(len(column), width)


def _read_info(root: Path) -> dict[str, Any]:
    """A LeRobotDataset v3's meta/info.json, checked (version, fps); else a FormatError."""
    where = f"{root}: "
    if not root.is_dir():
        raise FormatError(f"{root} is not a folder: a LeRobot dataset is a folder")
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise FormatError(f"{where}not a LeRobot dataset: meta/info.json is missing")
    info = load_json(info_path, error_cls=FormatError, what="LeRobot meta/info.json")
    if not isinstance(info, dict):
        raise FormatError(f"{info_path}: expected a JSON object")
    version = info.get("codebase_version")
    if not isinstance(version, str) or not version.startswith("v3"):
        raise FormatError(
            f"{info_path}: codebase_version {version!r}: only LeRobotDataset v3 is read "
            "(convert an older dataset with LeRobot's v2.1 -> v3.0 converter)"
        )
    fps = info.get("fps")
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not fps > 0:
        raise FormatError(f"{info_path}: fps must be a positive number, got {fps!r}")
    return info


def _endpoint_width(features: Mapping[str, Any], endpoint: str, where: str) -> int:
    """The width of the ``--endpoint`` feature (at least 3 values); else a FormatError."""
    if endpoint not in features:
        raise FormatError(f"{where}--endpoint: no feature {endpoint!r}")
    width = _width(features[endpoint], endpoint, where)
    if width < 3:
        raise FormatError(f"{where}--endpoint feature {endpoint!r} has fewer than 3 values")
    return width


def _pose_shape(features: Mapping[str, Any], pose_feature: str, where: str) -> tuple[int, ...]:
    """The shape of the ``--pose-feature`` feature (one of :data:`POSE_SHAPES`)."""
    if pose_feature not in features:
        raise FormatError(f"{where}--pose-feature: no feature {pose_feature!r}")
    spec = features[pose_feature]
    shape = spec.get("shape") if isinstance(spec, Mapping) else None
    if shape not in ([4], [7], [9], [3, 3]):
        raise FormatError(
            f"{where}--pose-feature {pose_feature!r} has shape {shape!r}; accepted: "
            f"{'; '.join(POSE_SHAPES)}"
        )
    return tuple(shape)


@register_reader
class LeRobotReader(Reader):
    """A LeRobotDataset v3 folder: one demonstration per episode."""

    name = "lerobot"
    extra = "lerobot"
    summary = "a LeRobotDataset v3 folder (meta/info.json, Parquet data)"

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        feature: str = "observation.state",
        joints: Iterable[str] | None = None,
        endpoint: str | None = None,
        robot: str | None = None,
        task: str | None = None,
        rate_hz: float | None = None,
        resample: str = "pchip",
        limits: PlausibilityLimits | None = None,
        pose_feature: str | None = None,
        quat_order: str = "xyzw",
    ) -> None:
        super().__init__(path)
        root = self.path
        where = f"{root}: "
        info = _read_info(root)
        info_path = root / "meta" / "info.json"
        self._fps = float(info["fps"])
        features = info.get("features")
        if not isinstance(features, dict):
            raise FormatError(f"{info_path}: 'features' is missing")
        if feature not in features:
            vectors = [
                k
                for k, v in features.items()
                if isinstance(v, dict) and "float" in str(v.get("dtype"))
            ]
            raise FormatError(
                f"{where}no feature {feature!r}; numeric features: {', '.join(vectors) or 'none'}"
            )
        width = _width(features[feature], feature, where)
        available = _feature_names(features[feature], feature, width)
        chosen = select_columns(
            available, None if joints is None else list(joints), where, f"joints in {feature}"
        )
        self._feature, self._width = feature, width
        self._index = np.array(chosen)
        self._names = tuple(available[i] for i in chosen)
        fk = endpoint_fk("--endpoint", endpoint, robot)
        self._endpoint_feature: str | None = None
        if endpoint not in (None, "none", "fk"):
            self._endpoint_width = _endpoint_width(features, endpoint, where)
            self._endpoint_feature = endpoint
        quat_order = check_quat_order(quat_order)
        pose_fk = endpoint_fk("--pose-feature", pose_feature, robot, reuse=fk)
        self._pose_feature: str | None = None
        self._pose_shape: tuple[int, ...] = ()
        if pose_feature not in (None, "none", "fk"):
            self._pose_shape = _pose_shape(features, pose_feature, where)
            self._pose_feature = pose_feature
        label = robot_label(robot) if robot is not None else info.get("robot_type")
        self._builder = DemoBuilder(
            rate_hz=rate_hz,
            resample=resample,
            robot=label if isinstance(label, str) else None,
            task=task,
            limits=limits,
            quat_order=quat_order,
            fk=fk,
            pose_fk=pose_fk,
        )
        self._data_path = (
            info.get("data_path") if isinstance(info.get("data_path"), str) else DATA_PATH
        )
        self._pa, self._pq = _pyarrow()
        self._episodes = self._read_episodes()
        self._tasks: dict[int, str] | None = None

    @classmethod
    def detect(cls, path: Path) -> bool:
        return path.is_dir() and (path / "meta" / "info.json").is_file()

    def count(self) -> int:
        return len(self._episodes)

    # -- metadata

    def _table(self, path: Path, columns: list[str] | None = None) -> Any:
        try:
            return self._pq.read_table(path, columns=columns)
        except (OSError, self._pa.ArrowException) as exc:
            raise FormatError(f"{path}: not a readable Parquet file: {exc}") from exc

    def _read_episodes(self) -> list[dict[str, Any]]:
        folder = self.path / "meta" / "episodes"
        files = sorted(folder.glob("chunk-*/file-*.parquet")) if folder.is_dir() else []
        if not files:
            raise FormatError(f"{self.path}: meta/episodes/chunk-*/file-*.parquet is missing")
        needed = ["episode_index", "length", "data/chunk_index", "data/file_index"]
        optional = ["tasks", "gpdmp/robot", "gpdmp/task", "gpdmp/metadata_json"]
        episodes: list[dict[str, Any]] = []
        for f in files:
            try:
                schema = self._pq.read_schema(f)
            except (OSError, self._pa.ArrowException) as exc:
                raise FormatError(f"{f}: not a readable Parquet file: {exc}") from exc
            missing = [c for c in needed if c not in schema.names]
            if missing:
                raise FormatError(f"{f}: episode metadata without the columns {', '.join(missing)}")
            cols = needed + [c for c in optional if c in schema.names]
            episodes.extend(self._table(f, cols).to_pylist())
        episodes.sort(key=lambda e: e["episode_index"])
        indices = [e["episode_index"] for e in episodes]
        if len(set(indices)) != len(indices):
            raise FormatError(f"{self.path}: meta/episodes lists an episode twice")
        return episodes

    def _task_names(self) -> dict[int, str]:
        if self._tasks is None:
            path = self.path / "meta" / "tasks.parquet"
            self._tasks = {}
            if path.is_file():
                table = self._table(path)
                text = next(
                    (c for c in ("task", "__index_level_0__") if c in table.column_names), None
                )
                if text is not None and "task_index" in table.column_names:
                    for row in table.select(["task_index", text]).to_pylist():
                        self._tasks[int(row["task_index"])] = str(row[text])
        return self._tasks

    # -- data

    def __iter__(self) -> Iterator[Demonstration]:
        self.notes = []
        by_file: dict[tuple[int, int], list[dict[str, Any]]] = {}
        for e in self._episodes:
            by_file.setdefault((int(e["data/chunk_index"]), int(e["data/file_index"])), []).append(
                e
            )
        done = 0
        for (chunk, file), episodes in by_file.items():
            try:
                rel = self._data_path.format(chunk_index=chunk, file_index=file)
            except (KeyError, IndexError, ValueError) as exc:
                raise FormatError(
                    f"{self.path}: bad data_path template {self._data_path!r}"
                ) from exc
            for demo in self._read_file(self.path / rel, episodes):
                done += 1
                self.fraction = done / max(len(self._episodes), 1)
                yield demo

    def _read_file(self, path: Path, episodes: list[dict[str, Any]]) -> Iterator[Demonstration]:
        pa = self._pa
        pf, columns = self._open_data(path, episodes)
        expected = {int(e["episode_index"]): e for e in episodes}
        current: dict[str, Any] | None = None
        finished: set[int] = set()
        try:
            # one row group at a time, in batches: memory bounded by _BATCH_ROWS frames
            batches = (
                batch
                for group in range(pf.num_row_groups)
                for batch in pf.iter_batches(
                    batch_size=_BATCH_ROWS, columns=columns, row_groups=[group], use_threads=False
                )
            )
            for batch in batches:
                cols = self._batch_columns(batch, path, columns)
                ep = cols["episode_index"]
                cuts = np.flatnonzero(np.diff(ep)) + 1
                for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, len(ep)], strict=True):
                    if hi <= lo:
                        continue
                    index = int(ep[lo])
                    if current is not None and current["index"] != index:
                        yield self._finish(path, current, expected)
                        finished.add(current["index"])
                        current = None
                    if current is None:
                        current = self._new_episode(path, index, expected, finished, cols, lo)
                    self._extend(current, cols, lo, hi)
        except (OSError, pa.ArrowException) as exc:
            raise FormatError(
                f"{path}: cannot read the data (truncated or damaged?): {exc}"
            ) from exc
        if current is not None:
            yield self._finish(path, current, expected)
            finished.add(current["index"])
        absent = sorted(set(expected) - finished)
        if absent:
            raise FormatError(f"{path}: episode {absent[0]} listed in meta/episodes has no frames")

    def _open_data(self, path: Path, episodes: list[dict[str, Any]]) -> tuple[Any, list[str]]:
        """The Parquet file and the columns to read from it (each checked to be there)."""
        pa = self._pa
        if not path.is_file():
            raise FormatError(
                f"{path}: the data file of episode {episodes[0]['episode_index']} is missing"
            )
        try:
            pf = self._pq.ParquetFile(path)
        except (OSError, pa.ArrowException) as exc:
            raise FormatError(f"{path}: not a readable Parquet file (truncated?): {exc}") from exc
        names = pf.schema_arrow.names
        columns = ["episode_index", self._feature]
        for optional in ("timestamp", "frame_index", "task_index"):
            if optional in names:
                columns.append(optional)
        if self._endpoint_feature is not None:
            columns.append(self._endpoint_feature)
        if self._pose_feature is not None and self._pose_feature not in columns:
            columns.append(self._pose_feature)
        missing = [c for c in columns if c not in names]
        if missing:
            raise FormatError(f"{path}: no column {', '.join(missing)}")
        return pf, columns

    def _batch_columns(self, batch: Any, path: Path, columns: list[str]) -> dict[str, Any]:
        """One batch's columns as arrays (None for a column not read)."""
        pa = self._pa

        def plain(name: str, dtype: Any = None) -> np.ndarray | None:
            if name not in columns:
                return None
            return np.asarray(batch.column(name).to_numpy(zero_copy_only=False), dtype=dtype)

        state = _vectors(
            pa, batch.column(self._feature), self._width, f"{path}: column {self._feature!r} "
        )
        end = None
        if self._endpoint_feature is not None:
            end = _vectors(
                pa,
                batch.column(self._endpoint_feature),
                self._endpoint_width,
                f"{path}: column {self._endpoint_feature!r} ",
            )
        return {
            "episode_index": plain("episode_index"),
            "state": state,
            "times": plain("timestamp", np.float64),
            "end": end,
            "pose": self._pose_column(batch, path),
            "tasks": plain("task_index"),
        }

    def _pose_column(self, batch: Any, path: Path) -> np.ndarray | None:
        """The hand pose of every frame of a batch, (n, 4 | 7 | 9), or None when not read."""
        if self._pose_feature is None:
            return None
        pa = self._pa
        what = f"{path}: column {self._pose_feature!r} "
        column = batch.column(self._pose_feature)
        if self._pose_shape != (3, 3):
            return _vectors(pa, column, self._pose_shape[0], what)
        if isinstance(column, pa.ChunkedArray):
            column = column.combine_chunks()
        if column.null_count:
            raise FormatError(f"{what}has missing (null) frames")
        inner = column.flatten()
        if len(inner) != 3 * len(column):
            raise FormatError(f"{what}has frames that are not 3 x 3 matrices")
        return _vectors(pa, inner, 3, what).reshape(len(column), 9)

    @staticmethod
    def _new_episode(
        path: Path,
        index: int,
        expected: Mapping[int, Any],
        finished: set[int],
        cols: Mapping[str, Any],
        lo: int,
    ) -> dict[str, Any]:
        """The record of episode ``index`` whose first frame is row ``lo`` of the batch."""
        if index in finished:
            raise FormatError(f"{path}: the frames of episode {index} are not contiguous")
        if index not in expected:
            raise FormatError(f"{path}: episode {index} is not in meta/episodes")
        tasks = cols["tasks"]
        return {
            "index": index,
            "q": [],
            "t": [],
            "end": None,
            "task": None if tasks is None else int(tasks[lo]),
            "pose": None,
        }

    def _extend(self, current: dict[str, Any], cols: Mapping[str, Any], lo: int, hi: int) -> None:
        """Append rows ``lo:hi`` of a batch to the episode being read."""
        current["q"].append(cols["state"][lo:hi][:, self._index])
        if cols["times"] is not None:
            current["t"].append(cols["times"][lo:hi])
        if cols["end"] is not None:
            current["end"] = cols["end"][hi - 1, :3]
        if cols["pose"] is not None:
            current["pose"] = cols["pose"][hi - 1]

    def _finish(
        self, path: Path, current: dict[str, Any], expected: Mapping[int, Any]
    ) -> Demonstration:
        index = current["index"]
        meta_row = expected[index]
        where = f"{self.path}: episode {index}: "
        q = np.concatenate(current["q"])
        if q.shape[0] != int(meta_row["length"]):
            raise FormatError(
                f"{where}{q.shape[0]} frames in {path.name}, meta/episodes says "
                f"{meta_row['length']} (a truncated or edited file?)"
            )
        times = np.concatenate(current["t"]) if current["t"] else None
        if times is not None:
            times = times - times[0]
            # float32 time stamps (LeRobot's dtype) are k / fps within their rounding
            expected = np.arange(times.shape[0]) / self._fps
            tolerance = 1e-3 / self._fps + 2.5e-7 * float(np.max(np.abs(times)))
            if np.max(np.abs(times - expected)) <= tolerance:
                times = None  # uniform at fps: stored as they are
        task = self._builder.task
        if task is None:
            if "gpdmp/task" in meta_row:
                task = meta_row["gpdmp/task"]
            elif meta_row.get("tasks"):
                task = str(meta_row["tasks"][0])
            elif current["task"] is not None:
                task = self._task_names().get(current["task"])
        robot = self._builder.robot
        if meta_row.get("gpdmp/robot") is not None and robot is None:
            robot = meta_row["gpdmp/robot"]
        metadata: dict[str, Any] = {
            "source": "lerobot",
            "dataset": self.path.name,
            "episode_index": index,
        }
        if meta_row.get("gpdmp/metadata_json"):
            try:
                stored = json.loads(meta_row["gpdmp/metadata_json"])
            except ValueError as exc:
                raise FormatError(f"{where}bad gpdmp/metadata_json: {exc}") from exc
            if isinstance(stored, dict):
                metadata = stored
        end = current["end"]
        if end is not None and np.all(np.isnan(end)):
            end = None
        return self._builder.labelled(robot, task).build(
            q,
            self._names,
            where=where,
            times_s=times,
            rate_hz=self._fps,
            endpoint=end,
            pose=current["pose"],
            metadata=metadata,
        )


# --------------------------------------------------------------------------- writing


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
