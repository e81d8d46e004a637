"""The LeRobotDataset v3.0 layout constants and the pyarrow import, shared by the reader and the writer."""

from __future__ import annotations

from typing import Any

from gpdmp.formats.base import require

#: The LeRobotDataset version written (and the major version read).
CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
CHUNKS_SIZE = 1000
_UNSPECIFIED_TASK = "unspecified task"


def _pyarrow() -> tuple[Any, Any]:
    pa = require("pyarrow", "lerobot", "reading or writing a LeRobot dataset")
    pq = require("pyarrow.parquet", "lerobot", "reading or writing a LeRobot dataset")
    return pa, pq
