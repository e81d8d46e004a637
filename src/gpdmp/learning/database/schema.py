"""The stored formats: the SQLite schema (version 3) and its migrations, the CSV and ``.npz`` layout constants."""

from __future__ import annotations

import numpy as np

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


def _columns(version: int, *, with_positions: bool = True) -> tuple[str, ...]:
    cols = _V1_COLUMNS if version < 2 else _V2_COLUMNS if version == 2 else _V3_COLUMNS
    return cols if with_positions else tuple(c for c in cols if c != "positions")


def _select(version: int, *, with_positions: bool = True) -> str:
    return (
        f"SELECT {', '.join(_columns(version, with_positions=with_positions))} FROM demonstrations"
    )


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
