"""Rows of the ``demonstrations`` table: encoding, sealing, type checks, decoding and metadata filters."""

from __future__ import annotations

import json
import math
import sqlite3
import zlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gpdmp.errors import DatabaseError
from gpdmp.learning.database.hashing import _row_checksum
from gpdmp.learning.database.limits import _NO_LIMITS, PlausibilityLimits
from gpdmp.learning.database.records import Demonstration, DemoSummary
from gpdmp.learning.database.schema import (
    _COLUMN_TYPES,
    _DTYPE,
    _INSERT,
    _PY_TYPES,
    SCHEMA_VERSION,
    _columns,
    _select,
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
