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
import os
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp._io import load_json
from gpdmp.formats.base import (
    POSE_SHAPES,
    DemoBuilder,
    FormatError,
    Reader,
    check_quat_order,
    endpoint_fk,
    register_reader,
    robot_label,
    select_columns,
)
from gpdmp.formats.lerobot_layout import (
    CODEBASE_VERSION,
    DATA_PATH,
    _pyarrow,
)
from gpdmp.formats.lerobot_write import write_lerobot
from gpdmp.learning.database import Demonstration, PlausibilityLimits

__all__ = ["CODEBASE_VERSION", "LeRobotReader", "write_lerobot"]


_BATCH_ROWS = 8192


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
