"""The ``.npz`` layout: every trajectory stacked, no pickled objects (:func:`write_npz`, :func:`read_npz`)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from gpdmp.errors import DatabaseError
from gpdmp.learning.database.fileio import _atomic_output, _common_joints, _demo_label
from gpdmp.learning.database.limits import PlausibilityLimits, _clean_limits
from gpdmp.learning.database.records import Demonstration
from gpdmp.learning.database.schema import _DTYPE, _NPZ_MAGIC, NPZ_FORMAT_VERSION
from gpdmp.learning.database.validation import parse_metadata_json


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
