"""The SQLite connection, transaction and schema-header layer of the movement database."""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gpdmp.errors import DatabaseError
from gpdmp.learning.database.limits import _NO_LIMITS, PlausibilityLimits, _clean_limits
from gpdmp.learning.database.rows import _decode_row, _seal
from gpdmp.learning.database.schema import (
    _MIGRATE_1_TO_2,
    _MIGRATE_2_TO_3,
    _SCHEMA,
    APPLICATION_ID,
    SCHEMA_VERSION,
    _columns,
    _select,
)
from gpdmp.learning.database.validation import _clean_label

if TYPE_CHECKING:  # the store imports this module
    from gpdmp.learning.database.store import MovementDatabase


class _SQLiteBackend:
    """The connection, transaction and schema-header layer of :class:`MovementDatabase` (SQLite).

    One connection per thread and process; every read runs in a read
    transaction, every write in one ``BEGIN IMMEDIATE ... COMMIT``; an old schema
    is migrated by the first write. The PostgreSQL backend
    (:class:`gpdmp.learning.postgres.PostgresMovementDatabase`) replaces this layer.
    """

    def _lock_hashes(self, conn: Any, digests: Sequence[str]) -> None:
        """Serialise writers of the same content (SQLite: BEGIN IMMEDIATE already does)."""

    def _lock_row(self, conn: Any, ident: int) -> None:
        """Lock a row for a read-modify-write (SQLite: BEGIN IMMEDIATE already does)."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        create: bool = True,
        timeout_s: float = 30.0,
        readonly: bool | None = None,
        limits: PlausibilityLimits | None = None,
    ):
        self._path = Path(path)
        self._timeout_s = float(timeout_s)
        self._limits = _clean_limits(limits)
        self._local = threading.local()
        self._lock = threading.Lock()
        # (owner thread, process id, connection): one connection per thread and process
        self._connections: list[tuple[threading.Thread, int, sqlite3.Connection]] = []
        self._closed = False
        self._immutable = False
        if self._path.is_dir():
            raise DatabaseError(f"{self._path} is a directory, not a database file")
        exists = self._path.exists()
        if readonly is None:
            readonly = exists and not _writable(self._path)
        self._readonly = bool(readonly)
        if not exists and (not create or self._readonly):
            raise DatabaseError(f"no database at {self._path}")
        if not exists and not self._path.parent.is_dir():
            raise DatabaseError(f"cannot create {self._path}: folder {self._path.parent} missing")
        try:
            self._initialise(create and not self._readonly)
        except BaseException:
            self.close()
            raise

    def _connect(self) -> sqlite3.Connection:
        try:
            if self._readonly:
                uri = Path(os.path.abspath(self._path)).as_uri() + "?mode=ro"
                if self._immutable:
                    uri += "&immutable=1"
                target: Any = uri
            else:
                target = self._path
            conn = sqlite3.connect(
                target,
                timeout=self._timeout_s,
                isolation_level=None,  # we issue BEGIN/COMMIT ourselves
                check_same_thread=False,  # one connection per thread; close() may run elsewhere
                uri=self._readonly,
            )
        except sqlite3.Error as exc:
            raise DatabaseError(f"cannot open {self._path}: {exc}") from exc
        with self._lock:
            alive = []
            for owner, pid, other in self._connections:  # close those of finished threads
                if owner.is_alive() or pid != os.getpid():
                    alive.append((owner, pid, other))
                else:
                    with contextlib.suppress(sqlite3.Error):
                        other.close()
            alive.append((threading.current_thread(), os.getpid(), conn))
            self._connections = alive
        return conn

    def _configure(self, conn: sqlite3.Connection) -> None:
        conn.execute(f"PRAGMA busy_timeout = {int(self._timeout_s * 1000)}")
        conn.execute("PRAGMA synchronous = FULL")
        conn.execute("PRAGMA foreign_keys = ON")

    def _initialise(self, create: bool) -> None:
        conn = self._connect()
        try:
            try:
                self._configure(conn)
                app_id, version, n_objects = self._header(conn)
            except sqlite3.OperationalError:
                # a read-only folder without the -shm file: SQLite cannot open the WAL
                # index; with no log left (a cleanly closed file) the file alone is
                # complete, so read it as immutable
                wal = Path(str(self._path) + "-wal")
                has_log = wal.exists() and wal.stat().st_size > 0
                if not self._readonly or self._immutable or has_log:
                    raise
                conn.close()
                self._immutable = True
                conn = self._connect()
                self._configure(conn)
                app_id, version, n_objects = self._header(conn)
            if app_id == 0 and version == 0 and n_objects == 0:
                if not create:
                    raise DatabaseError(f"{self._path} is an empty file, not a movement database")
                mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                if str(mode).lower() != "wal":
                    raise DatabaseError(f"{self._path}: cannot enable WAL mode (got {mode!r})")
                conn.execute("BEGIN IMMEDIATE")
                try:
                    app_id, version, n_objects = self._header(conn)
                    if app_id == 0 and version == 0 and n_objects == 0:
                        for statement in _SCHEMA.split(";"):
                            if statement.strip():
                                conn.execute(statement)
                        conn.execute(
                            "INSERT INTO meta (key, value) VALUES ('format', 'gpdmp movement database')"
                        )
                        conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
                    conn.execute("COMMIT")
                except BaseException:
                    conn.execute("ROLLBACK")
                    raise
                app_id, version, n_objects = self._header(conn)
            self._check_header(app_id, version)
            if not self._readonly:
                mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                if str(mode).lower() != "wal":
                    raise DatabaseError(f"{self._path}: cannot enable WAL mode (got {mode!r})")
            tables = {
                r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
            }
            if not {"meta", "demonstrations"} <= tables:
                raise DatabaseError(f"{self._path} is damaged: its tables are missing")
        except sqlite3.Error as exc:
            raise DatabaseError(f"{self._path} is not a usable SQLite database: {exc}") from exc
        self._local.conn = conn
        self._local.pid = os.getpid()

    @staticmethod
    def _header(conn: sqlite3.Connection) -> tuple[int, int, int]:
        app_id = int(conn.execute("PRAGMA application_id").fetchone()[0])
        version = int(conn.execute("PRAGMA user_version").fetchone()[0])
        n_objects = int(conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0])
        return app_id, version, n_objects

    def _check_header(self, app_id: int, version: int) -> None:
        if app_id != APPLICATION_ID:
            raise DatabaseError(
                f"{self._path} is a SQLite database but not a gpdmp movement database"
            )
        if version > SCHEMA_VERSION:
            raise DatabaseError(
                f"{self._path} has schema version {version}, newer than this gpdmp "
                f"understands ({SCHEMA_VERSION}); upgrade gpdmp"
            )
        if version < 1:
            raise DatabaseError(f"{self._path} has an invalid schema version {version}")

    @staticmethod
    def _version(conn: sqlite3.Connection) -> int:
        return int(conn.execute("PRAGMA user_version").fetchone()[0])

    def _conn(self) -> sqlite3.Connection:
        if self._closed:
            raise DatabaseError(f"the database {self._path} is closed")
        conn = getattr(self._local, "conn", None)
        if conn is None or self._local.pid != os.getpid():
            conn = self._connect()
            try:
                self._configure(conn)
            except sqlite3.Error as exc:
                raise DatabaseError(f"cannot open {self._path}: {exc}") from exc
            self._local.conn = conn
            self._local.pid = os.getpid()
        return conn

    @contextlib.contextmanager
    def _read(self) -> Iterator[sqlite3.Connection]:
        conn = self._conn()
        if conn.in_transaction:  # inside snapshot(): reuse it
            yield conn
            return
        try:
            conn.execute("BEGIN")
        except sqlite3.Error as exc:
            raise DatabaseError(f"cannot read {self._path}: {exc}") from exc
        try:
            yield conn
        except sqlite3.Error as exc:
            raise DatabaseError(f"cannot read {self._path}: {exc}") from exc
        finally:
            if conn.in_transaction:
                conn.execute("COMMIT")

    @contextlib.contextmanager
    def _write(self, what: str = "write") -> Iterator[sqlite3.Connection]:
        if self._readonly:
            raise DatabaseError(
                f"cannot {what}: {self._path} is open read-only (readonly=True, or the file "
                "or its folder is not writable)"
            )
        conn = self._conn()
        if conn.in_transaction:
            raise DatabaseError("cannot write inside snapshot(); leave the snapshot first")
        try:
            conn.execute("BEGIN IMMEDIATE")
        except sqlite3.Error as exc:
            raise DatabaseError(f"cannot write {self._path}: {exc}") from exc
        try:
            if self._version(conn) < SCHEMA_VERSION:
                self._migrate(conn)
            yield conn
            conn.execute("COMMIT")
        except BaseException as exc:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            if isinstance(exc, sqlite3.Error):
                raise DatabaseError(f"cannot write {self._path}: {exc}") from exc
            raise

    def _migrate(self, conn: sqlite3.Connection) -> None:
        """Schema 1 or 2 -> 3 inside the caller's write transaction: check, then seal every row.

        Every old row is checked first (types, positions CRC-32, finite values;
        a version-2 row also its version-2 whole-row checksum); a damaged one
        stops the migration (and the write) with nothing changed. Then the new
        columns are added (1 -> 2: content hash and row checksum; 2 -> 3: robot
        and task, filled from the metadata keys ``"robot"`` / ``"task"`` when they
        hold a valid label) and every row is sealed with the version-3 checksum.
        Plausibility limits are not applied here: old rows are kept as they are.
        """
        version = self._version(conn)
        where = f"{self._path}: cannot upgrade to schema version {SCHEMA_VERSION}: "
        cols = _columns(version)
        rows = [dict(zip(cols, v, strict=True)) for v in conn.execute(_select(version))]
        for row in rows:
            _decode_row(where, row, version, _NO_LIMITS)
        statements = (_MIGRATE_1_TO_2 if version < 2 else ()) + _MIGRATE_2_TO_3
        for statement in statements:
            conn.execute(statement)
        for row in rows:
            metadata = json.loads(row["metadata"])
            labels = []
            for key in ("robot", "task"):
                try:
                    labels.append(_clean_label(metadata.get(key), key))
                except DatabaseError:
                    labels.append(None)
            conn.execute(
                "UPDATE demonstrations SET robot = ?, task = ? WHERE id = ?", (*labels, row["id"])
            )
            _seal(conn, int(row["id"]))
        conn.execute(
            "INSERT OR REPLACE INTO meta (key, value) VALUES ('migrated_from_schema', ?)",
            (str(version),),
        )
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    def upgrade(self) -> int:
        """Migrate an old-schema file to the current schema now (one transaction).

        Returns the schema version afterwards. Any write does this implicitly.
        """
        with self._write("upgrade the schema"):
            pass
        return self.schema_version

    @contextlib.contextmanager
    def snapshot(self) -> Iterator[MovementDatabase]:
        """Make every read inside the ``with`` block see the same state.

        Examples
        --------
        ``with db.snapshot(): n, demos = len(db), db.all()`` gives ``n == len(demos)``
        even while another process appends.
        """
        conn = self._conn()
        if conn.in_transaction:
            yield self
            return
        conn.execute("BEGIN")
        try:
            conn.execute("SELECT count(*) FROM demonstrations").fetchone()  # pin the snapshot
            yield self
        finally:
            if conn.in_transaction:
                conn.execute("COMMIT")

    def close(self) -> None:
        """Close every connection of this object (all threads). Idempotent."""
        self._closed = True
        with self._lock:
            conns, self._connections = self._connections, []
        for _, pid, conn in conns:
            if pid == os.getpid():  # a forked child leaves its parent's connections alone
                with contextlib.suppress(sqlite3.Error):
                    conn.close()

    def __enter__(self) -> MovementDatabase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else f"{len(self)} demonstrations"
        mode = ", read-only" if self._readonly and not self._closed else ""
        return f"MovementDatabase({str(self._path)!r}, {state}{mode})"

    @property
    def path(self) -> Path:
        """The database file."""
        return self._path

    @property
    def readonly(self) -> bool:
        """Whether this object was opened read-only (asked for, or the file is not writable)."""
        return self._readonly

    @property
    def limits(self) -> PlausibilityLimits:
        """The plausibility bounds applied when reading and importing."""
        return self._limits

    @property
    def schema_version(self) -> int:
        """The file's schema version (``PRAGMA user_version``): 1 until an old file's first write."""
        with self._read() as conn:
            return self._version(conn)


def _writable(path: Path) -> bool:
    """Whether SQLite can write ``path``: the file and its folder (for -wal/-shm)."""
    parent = path.parent if str(path.parent) else Path(".")
    return os.access(path, os.W_OK) and os.access(parent, os.W_OK)
