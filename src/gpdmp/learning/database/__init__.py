"""The database of example movements: demonstrations stored in one SQLite file.

The paper accumulates the robot's motor knowledge "as a database of example
movements" (Sec. I and IV): joint trajectories recorded at 120 Hz by kinesthetic
guiding, each with the 3-D endpoint it reached. :class:`MovementDatabase` keeps
them in one SQLite file (standard library, WAL mode) that never loses or
half-writes a demonstration:

* each :meth:`MovementDatabase.add` / :meth:`MovementDatabase.add_many` is one
  transaction, validated completely before anything is written, so a crash, a
  killed process or a bad array leaves the file as it was;
* readers in other threads or processes see a consistent snapshot while a writer
  appends (WAL; every read runs inside a read transaction);
* arrays are stored as little-endian float64 BLOBs with their shape and a CRC-32,
  and every row carries a sha256 checksum over all its stored fields (schema 3:
  including the robot and the task), checked on every read, so a corrupted or hand-edited row is reported (naming
  its id and, for a wrong type, the column), never returned;
* numbers must be plausible, not just finite (:class:`PlausibilityLimits`:
  ``|q| <= 4 pi`` rad, 1 .. 10000 Hz, at most 600 s, endpoints within 10 m), in
  :class:`Demonstration` and in every reader;
* a demonstration whose content is already stored is skipped (content hash,
  indexed), so importing a file twice adds nothing the second time;
* ``readonly=True`` (automatic on an unwritable file or folder) reads without
  ever writing; opening never creates a file, only a write or :meth:`create` does;
* one file holds several robots and tasks: every demonstration records its
  ``robot`` and ``task`` (indexed columns, schema 3), :meth:`MovementDatabase.select`
  picks them, :meth:`MovementDatabase.delete_many` removes several in one
  transaction, and :meth:`MovementDatabase.add_stream` stores a long stream in
  bounded memory, one transaction per batch.

Import and export move data to a documented CSV long format and to ``.npz``
(see :func:`write_csv`, :func:`write_npz`, and the README section "The CSV long format").

Examples
--------
>>> import numpy as np, tempfile, os
>>> from gpdmp.learning.database import Demonstration, MovementDatabase
>>> q = np.linspace([0.0, 0.0], [0.5, -0.2], 121)          # (T, D) radians
>>> demo = Demonstration(q, rate_hz=120.0, joint_names=("a", "b"),
...                      endpoint=(0.2, -0.1, 0.05), metadata={"source": "doc"})
>>> path = os.path.join(tempfile.mkdtemp(), "demos.sqlite")
>>> with MovementDatabase(path) as db:
...     new_id = db.add(demo)
...     back = db.get(new_id)
...     len(db), back.duration, db.query(source="doc")[0].id == new_id
(1, 1.0, True)
"""

from __future__ import annotations

# The package is split by idea (see each module's docstring); every name of the
# former single module stays importable from here. Names not in __all__ (the
# format constants, and private helpers the PostgreSQL backend and the tests use)
# are re-exported with ``as`` to say so.
from gpdmp._io import atomic_write as atomic_write
from gpdmp.learning.database.csv_file import read_csv, write_csv
from gpdmp.learning.database.files import read_movements, write_movements
from gpdmp.learning.database.hashing import _row_checksum as _row_checksum
from gpdmp.learning.database.limits import _NO_LIMITS as _NO_LIMITS
from gpdmp.learning.database.limits import DEFAULT_LIMITS, PlausibilityLimits
from gpdmp.learning.database.limits import _clean_limits as _clean_limits
from gpdmp.learning.database.npz_file import read_npz, write_npz
from gpdmp.learning.database.records import (
    AddResult,
    DatabaseInfo,
    Demonstration,
    DemoSummary,
    GroupInfo,
)
from gpdmp.learning.database.rows import _decode_row as _decode_row
from gpdmp.learning.database.rows import _insert_demos as _insert_demos
from gpdmp.learning.database.rows import _metadata_filter as _metadata_filter
from gpdmp.learning.database.rows import _seal as _seal
from gpdmp.learning.database.schema import _MIGRATE_1_TO_2 as _MIGRATE_1_TO_2
from gpdmp.learning.database.schema import _V2_COLUMNS as _V2_COLUMNS
from gpdmp.learning.database.schema import _V3_COLUMNS as _V3_COLUMNS
from gpdmp.learning.database.schema import APPLICATION_ID as APPLICATION_ID
from gpdmp.learning.database.schema import CSV_FORMAT_VERSION, NPZ_FORMAT_VERSION, SCHEMA_VERSION
from gpdmp.learning.database.schema import DEFAULT_RATE_HZ as DEFAULT_RATE_HZ
from gpdmp.learning.database.schema import _select as _select
from gpdmp.learning.database.store import MovementDatabase
from gpdmp.learning.database.url import DATABASE_URL_SCHEMES as DATABASE_URL_SCHEMES
from gpdmp.learning.database.url import (
    DatabaseURL,
    describe_target,
    is_database_url,
    open_database,
)
from gpdmp.learning.database.validation import MAX_LABEL_CHARS as MAX_LABEL_CHARS
from gpdmp.learning.database.validation import MAX_METADATA_DEPTH as MAX_METADATA_DEPTH
from gpdmp.learning.database.validation import parse_metadata_json as parse_metadata_json

__all__ = [
    "CSV_FORMAT_VERSION",
    "DEFAULT_LIMITS",
    "NPZ_FORMAT_VERSION",
    "SCHEMA_VERSION",
    "AddResult",
    "DatabaseInfo",
    "DatabaseURL",
    "DemoSummary",
    "Demonstration",
    "GroupInfo",
    "MovementDatabase",
    "PlausibilityLimits",
    "describe_target",
    "is_database_url",
    "open_database",
    "read_csv",
    "read_movements",
    "read_npz",
    "write_csv",
    "write_movements",
    "write_npz",
]
