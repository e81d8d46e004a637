"""The CSV long format: one row per sample (:func:`write_csv`, :func:`read_csv`)."""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.errors import DatabaseError
from gpdmp.learning.database.fileio import _atomic_output, _common_joints, _demo_label
from gpdmp.learning.database.limits import PlausibilityLimits, _clean_limits
from gpdmp.learning.database.records import Demonstration
from gpdmp.learning.database.rows import _xyz_or_nones
from gpdmp.learning.database.schema import (
    _CAMERA_COLUMNS,
    _CSV_MAGIC,
    _ENDPOINT_COLUMNS,
    _TAIL_COLUMNS,
    CSV_FORMAT_VERSION,
)
from gpdmp.learning.database.validation import (
    _check_joint_range,
    _joint_range_message,
    parse_metadata_json,
)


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
    """Every demonstration of the rows after the header, each checked against ``limits``."""
    joint_cols = _csv_joint_columns(path, header)
    groups = _csv_groups(path, len(header), rows, joint_cols)  # type: ignore[arg-type]
    if not groups:
        raise DatabaseError(f"{path} contains no demonstrations")
    return [_csv_demo(path, g, joint_cols, limits) for g in groups]


def _csv_joint_columns(path: Path, header: list[str] | None) -> list[str]:
    """The ``<joint>_rad`` columns of a header checked against the layout."""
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
    return joint_cols


def _csv_groups(
    path: Path, n_fields: int, rows: Iterator[list[str]], joint_cols: list[str]
) -> list[dict[str, Any]]:
    """The rows grouped by demo_id (contiguous): times and angles parsed, with line numbers."""
    n_tail = len(_TAIL_COLUMNS)
    groups: list[dict[str, Any]] = []
    seen: set[str] = set()
    current: dict[str, Any] | None = None
    for line_no, fields in enumerate(rows, start=3):
        if not fields:
            continue  # blank line
        if len(fields) != n_fields:
            raise DatabaseError(
                f"{path}: line {line_no} has {len(fields)} fields, the header has {n_fields}"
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
            current = {"label": label, "line": line_no, "tail": tail[:7], "metadata": metadata}
            current.update(times=[], q=[], lines=[])
            groups.append(current)
        else:
            _check_repeated_tail(path, line_no, tail, current)
        current["lines"].append(line_no)
        current["times"].append(_parse_float(path, fields[1], line_no, "time_s"))
        current["q"].append(
            [
                _parse_float(path, v, line_no, c)
                for v, c in zip(fields[2 : 2 + len(joint_cols)], joint_cols, strict=True)
            ]
        )
    return groups


def _check_repeated_tail(
    path: Path, line_no: int, tail: list[str], current: dict[str, Any]
) -> None:
    """A later row of a demonstration repeats the first's endpoints and rate, no metadata."""
    if tail[:7] != current["tail"]:
        raise DatabaseError(
            f"{path}: line {line_no}: endpoint or rate_hz differ from the first row of "
            f"demo_id {current['label']} (line {current['line']})"
        )
    if tail[7].strip():
        raise DatabaseError(
            f"{path}: line {line_no}: metadata_json belongs on the first row of a demo only"
        )


def _csv_demo(
    path: Path, g: dict[str, Any], joint_cols: list[str], limits: PlausibilityLimits
) -> Demonstration:
    """One group of rows as a :class:`Demonstration`; its times must follow its rate."""
    names = tuple(c[:-4] for c in joint_cols)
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
    return demo
