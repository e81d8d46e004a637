"""Content hashes (duplicate detection) and whole-row checksums (damage detection)."""

from __future__ import annotations

import hashlib
import json
import struct
from collections.abc import Mapping, Sequence
from typing import Any

from gpdmp.learning.database.schema import _COLUMN_TYPES, _SEALED_COLUMNS, SCHEMA_VERSION


def _content_hash(
    names: Sequence[str],
    rate_hz: float,
    n_samples: int,
    n_joints: int,
    blob: bytes,
    endpoint: Sequence[float] | None,
    camera_endpoint: Sequence[float] | None,
) -> str:
    """sha256 (hex) of a demonstration's content; ids, metadata and times excluded."""
    h = hashlib.sha256(b"gpdmp-demonstration-content-1\0")
    h.update(json.dumps(list(names), ensure_ascii=True, separators=(",", ":")).encode("ascii"))
    h.update(struct.pack("<dqq", float(rate_hz), int(n_samples), int(n_joints)))
    h.update(blob)
    for v in (endpoint, camera_endpoint):
        h.update(b"\0" if v is None else b"\1" + struct.pack("<3d", *(float(c) for c in v)))
    return h.hexdigest()


def _row_checksum(row: Mapping[str, Any], version: int = SCHEMA_VERSION) -> str:
    """sha256 (hex) over every stored column but ``row_checksum``, typed and length-prefixed.

    ``version`` 3 (the current schema) also covers ``robot`` and ``task``;
    version 2 is what schema-2 files carry (checked before their migration).
    """
    h = hashlib.sha256(b"gpdmp-row-3\0" if version >= 3 else b"gpdmp-row-2\0")
    for col in _SEALED_COLUMNS[3 if version >= 3 else 2]:
        v = row[col]
        if v is None:
            h.update(b"n")
        elif _COLUMN_TYPES[col].startswith("REAL"):
            h.update(b"r" + struct.pack("<d", float(v)))
        elif isinstance(v, int):
            h.update(b"i" + struct.pack("<q", v))
        else:
            data = v.encode("utf-8", "surrogatepass") if isinstance(v, str) else bytes(v)
            h.update((b"t" if isinstance(v, str) else b"b") + struct.pack("<q", len(data)) + data)
    return h.hexdigest()
