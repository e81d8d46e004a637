"""HDF5 files (robomimic-style ``data/demo_i/obs/...``) read with h5py.

``dataset`` is a path pattern with shell wildcards per component, e.g.
``data/demo_*/obs/joint_pos`` (the default, robomimic's layout); every matching
dataset of shape (T, D) is one demonstration, in natural order (``demo_2``
before ``demo_10``). The *demonstration group* is the match of the pattern up to
its last component with a wildcard (``data/demo_7``); other datasets are named
relative to it:

* ``time``: a dataset of T time stamps, seconds (else the rows are uniform at
  ``rate_hz``, or at the file's ``rate_hz`` / ``fps`` attribute, or robomimic's
  ``env_args`` ``control_freq``);
* ``endpoint``: a dataset (T, >= 3) whose first three values at the last row are
  the endpoint, metres (e.g. ``obs/robot0_eef_pos``), or ``"fk"`` with ``robot``.
* ``pose_dataset``: a dataset whose last row is the final hand orientation -- a
  quaternion (T, 4) in ``quat_order`` (default ``xyzw``, robomimic's
  ``obs/robot0_eef_quat``), a position and quaternion (T, 7), or rotation
  matrices (T, 9) / (T, 3, 3) -- or ``"fk"`` (``robot``'s ``tip_pose``); stored as
  metadata ``final_quat_wxyz`` and ``final_yaw_rad``.

Joint names: the dataset's ``joint_names`` (or ``names``) attribute, selected
by ``joints``; without the attribute ``joints`` names the columns. The task
label defaults to robomimic's ``env_args`` ``env_name``. Datasets are read one at
a time (bounded memory). Needs h5py: ``pip install 'gpdmp[hdf5]'``.
"""

from __future__ import annotations

import fnmatch
import json
import os
import re
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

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

__all__ = ["HDF5Reader"]

_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


def _natural(text: str) -> list[Any]:
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", text)]


def _h5py() -> Any:
    return require("h5py", "hdf5", "reading an HDF5 file")


def _text(value: Any) -> str:
    return value.decode("utf-8") if isinstance(value, bytes) else str(value)


@register_reader
class HDF5Reader(Reader):
    """An HDF5 file: every dataset matching a path pattern is one demonstration."""

    name = "hdf5"
    extra = "hdf5"
    summary = "an HDF5 file (robomimic-style data/demo_*/obs/...)"

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        dataset: str = "data/demo_*/obs/joint_pos",
        joints: Iterable[str] | None = None,
        time: str | None = None,
        endpoint: str | None = None,
        robot: str | None = None,
        task: str | None = None,
        rate_hz: float | None = None,
        resample: str = "pchip",
        limits: PlausibilityLimits | None = None,
        pose_dataset: str | None = None,
        quat_order: str = "xyzw",
    ) -> None:
        super().__init__(path)
        self._h5 = _h5py()
        parts = [p for p in dataset.strip("/").split("/") if p]
        if not parts:
            raise FormatError("--dataset must be a path pattern such as data/demo_*/obs/joint_pos")
        wild = [i for i, p in enumerate(parts) if any(c in p for c in "*?[")]
        self._parts = parts
        self._group_depth = (wild[-1] + 1) if wild else len(parts) - 1
        self._time = time
        self._joints = None if joints is None else list(joints)
        fk = endpoint_fk("--endpoint", endpoint, robot)
        self._endpoint = None if endpoint in (None, "none", "fk") else endpoint.strip("/")
        pose_fk = endpoint_fk("--pose-dataset", pose_dataset, robot, reuse=fk)
        self._pose = None if pose_dataset in (None, "none", "fk") else pose_dataset.strip("/")
        self._builder = DemoBuilder(
            rate_hz=rate_hz,
            resample=resample,
            robot=robot_label(robot),
            task=task,
            limits=limits,
            quat_order=check_quat_order(quat_order),
            fk=fk,
            pose_fk=pose_fk,
        )
        with self._file() as f:
            self._matches = self._find(f)
            if not self._matches:
                raise FormatError(f"{self.path}: no dataset matches {dataset!r}{self._hint(f)}")
            attrs = dict(f.attrs)
            data = f.get(parts[0])
            if data is not None and hasattr(data, "attrs"):
                attrs = {**dict(data.attrs), **attrs}
            self._file_rate = self._rate_from(attrs)
            self._env_name = self._env(attrs)
            first = f[self._matches[0]]
            self._columns = self._names(first, self._matches[0])
        if rate_hz is None and self._time is None and self._file_rate is None:
            raise FormatError(
                f"{self.path}: no time stamps and no rate: give --rate HZ or --time DATASET"
            )

    def _file(self) -> Any:
        try:
            return self._h5.File(self.path, "r")
        except OSError as exc:
            raise FormatError(f"{self.path}: not a readable HDF5 file (truncated?): {exc}") from exc

    def _find(self, f: Any) -> list[str]:
        found: list[str] = []

        def walk(group: Any, prefix: str, depth: int) -> None:
            pattern = self._parts[depth]
            keys = sorted(group.keys(), key=_natural)
            for key in keys:
                if not fnmatch.fnmatchcase(key, pattern):
                    continue
                item = group[key]
                path = f"{prefix}/{key}" if prefix else key
                if depth == len(self._parts) - 1:
                    if isinstance(item, self._h5.Dataset):
                        found.append(path)
                elif isinstance(item, self._h5.Group):
                    walk(item, path, depth + 1)

        walk(f, "", 0)
        return found

    def _hint(self, f: Any) -> str:
        names: list[str] = []
        f.visit(lambda n: names.append(n) if len(names) < 8 else None)
        return f"; the file holds {', '.join(names)} ..." if names else "; the file is empty"

    @staticmethod
    def _rate_from(attrs: dict[str, Any]) -> float | None:
        for key in ("rate_hz", "fps", "frequency_hz"):
            if key in attrs:
                try:
                    return float(np.asarray(attrs[key]).reshape(-1)[0])
                except (TypeError, ValueError, IndexError):
                    return None
        env = HDF5Reader._env_args(attrs)
        freq = env.get("env_kwargs", {}).get("control_freq") if isinstance(env, dict) else None
        return float(freq) if isinstance(freq, int | float) and freq > 0 else None

    @staticmethod
    def _env_args(attrs: dict[str, Any]) -> Any:
        if "env_args" not in attrs:
            return {}
        try:
            return json.loads(_text(attrs["env_args"]))
        except ValueError:
            return {}

    @staticmethod
    def _env(attrs: dict[str, Any]) -> str | None:
        env = HDF5Reader._env_args(attrs)
        name = env.get("env_name") if isinstance(env, dict) else None
        return name if isinstance(name, str) and name.strip() else None

    def _names(self, ds: Any, path: str) -> tuple[list[str], list[int]]:
        if ds.ndim != 2:
            raise FormatError(f"{self.path}: {path} has shape {ds.shape}, expected (T, joints)")
        width = int(ds.shape[1])
        stored = ds.attrs.get("joint_names", ds.attrs.get("names"))
        if stored is not None:
            available = [_text(n) for n in np.asarray(stored).reshape(-1)]
            if len(available) != width:
                raise FormatError(
                    f"{self.path}: {path}: {len(available)} joint names for {width} columns"
                )
            index = select_columns(available, self._joints, f"{self.path}: {path}: ")
            return [available[i] for i in index], index
        if self._joints is None:
            return [f"joint_{i}" for i in range(width)], list(range(width))
        if len(self._joints) != width:
            raise FormatError(
                f"{self.path}: {path} has {width} columns and no joint_names attribute: "
                f"--joints must name all {width} (got {len(self._joints)})"
            )
        return list(self._joints), list(range(width))

    @classmethod
    def detect(cls, path: Path) -> bool:
        if not path.is_file():
            return False
        with open(path, "rb") as f:
            return f.read(8) == _HDF5_MAGIC

    def count(self) -> int:
        return len(self._matches)

    def __iter__(self) -> Iterator[Demonstration]:
        self.notes = []
        with self._file() as f:
            for k, path in enumerate(self._matches):
                self.fraction = (k + 1) / len(self._matches)
                yield self._read(f, path)

    def _read(self, f: Any, path: str) -> Demonstration:
        where = f"{self.path}: {path}: "
        group = "/".join(path.split("/")[: self._group_depth])
        try:
            ds = f[path]
            names, index = self._names(ds, path)
            q = np.asarray(ds[()], dtype=np.float64)[:, index]
            times = None
            if self._time is not None:
                tpath = f"{group}/{self._time}" if group else self._time
                if tpath not in f:
                    raise FormatError(f"{where}no time dataset {tpath!r}")
                times = np.asarray(f[tpath][()], dtype=np.float64).reshape(-1)
                times = times - times[0] if times.size else times
            endpoint = None
            if self._endpoint is not None:
                epath = f"{group}/{self._endpoint}" if group else self._endpoint
                if epath not in f:
                    raise FormatError(f"{where}no endpoint dataset {epath!r}")
                e = np.asarray(f[epath][()], dtype=np.float64)
                if e.ndim != 2 or e.shape[1] < 3 or e.shape[0] < 1:
                    raise FormatError(
                        f"{where}endpoint dataset {epath} has shape {e.shape}, expected (T, >=3)"
                    )
                endpoint = e[-1, :3]
            pose = None
            if self._pose is not None:
                ppath = f"{group}/{self._pose}" if group else self._pose
                if ppath not in f:
                    raise FormatError(f"{where}no pose dataset {ppath!r}")
                e = np.asarray(f[ppath][()], dtype=np.float64)
                if e.ndim < 2 or e.shape[0] < 1 or e.shape[1:] not in ((4,), (7,), (9,), (3, 3)):
                    raise FormatError(
                        f"{where}pose dataset {ppath} has shape {e.shape}; accepted per row: "
                        f"{'; '.join(POSE_SHAPES)}"
                    )
                pose = e[-1]
        except FormatError:
            raise
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise FormatError(f"{where}cannot read (truncated or damaged?): {exc}") from exc
        builder = self._builder
        if builder.task is None and self._env_name is not None:
            builder = builder.labelled(builder.robot, self._env_name)
        return builder.build(
            q,
            names,
            where=where,
            times_s=times,
            rate_hz=None if times is not None else (builder.rate_hz or self._file_rate),
            endpoint=endpoint,
            pose=pose,
            metadata={"source": "hdf5", "file": self.path.name, "dataset": path},
        )
