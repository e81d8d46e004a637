"""Database files as gpdmp's schema version 1 wrote them (no STRICT tables, no row checksum).

Schema 2 files refuse text in number columns at the SQLite level, so tests of how
the library treats hand-edited, badly typed rows build a version-1 file with raw
sqlite3, exactly as the old code did.
"""

from __future__ import annotations

import json
import sqlite3
import zlib
from pathlib import Path

import numpy as np

V1_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE demonstrations (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    n_samples   INTEGER NOT NULL CHECK (n_samples >= 2),
    n_joints    INTEGER NOT NULL CHECK (n_joints >= 1),
    rate_hz     REAL    NOT NULL CHECK (rate_hz > 0),
    duration_s  REAL    NOT NULL,
    joint_names TEXT    NOT NULL CHECK (json_valid(joint_names)),
    positions   BLOB    NOT NULL,
    crc32       INTEGER NOT NULL,
    endpoint_x  REAL, endpoint_y REAL, endpoint_z REAL,
    camera_x    REAL, camera_y   REAL, camera_z   REAL,
    metadata    TEXT    NOT NULL DEFAULT '{}' CHECK (json_valid(metadata)),
    created_utc TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
"""


def make_v1_file(path: Path, demos, *, delete_last: bool = False) -> None:
    """Write ``demos`` to a schema-version-1 database at ``path`` with raw sqlite3."""
    conn = sqlite3.connect(path, isolation_level=None)
    conn.execute("PRAGMA journal_mode = WAL")
    conn.executescript(V1_SCHEMA)
    conn.execute("INSERT INTO meta VALUES ('format', 'gpdmp movement database')")
    conn.execute("PRAGMA application_id = 1196442701")  # "GPDM"
    conn.execute("PRAGMA user_version = 1")
    for d in demos:
        blob = np.ascontiguousarray(d.positions, dtype="<f8").tobytes()
        end = (None,) * 3 if d.endpoint is None else tuple(map(float, d.endpoint))
        cam = (None,) * 3 if d.camera_endpoint is None else tuple(map(float, d.camera_endpoint))
        conn.execute(
            "INSERT INTO demonstrations (n_samples, n_joints, rate_hz, duration_s, joint_names, "
            "positions, crc32, endpoint_x, endpoint_y, endpoint_z, camera_x, camera_y, camera_z, "
            "metadata) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                d.n_samples,
                d.n_joints,
                d.rate_hz,
                d.duration,
                json.dumps(list(d.joint_names)),
                blob,
                zlib.crc32(blob),
                *end,
                *cam,
                json.dumps(dict(d.metadata)),
            ),
        )
    if delete_last:
        conn.execute("DELETE FROM demonstrations WHERE id = (SELECT max(id) FROM demonstrations)")
    conn.close()
