"""The PostgreSQL backend of the movement database (a fleet of robots, one database).

:class:`PostgresMovementDatabase` is what ``MovementDatabase("postgresql://...")``
returns. It subclasses :class:`gpdmp.learning.database.MovementDatabase` and replaces only
the connection, transaction and schema-header layer: every query, the
validation, the content hashes, the whole-row checksums and the row encoding are
the SQLite backend's own code, run through a thin adapter (:class:`_Conn`) that
turns ``?`` placeholders into psycopg's ``%s``.

Guarantees (the same as the SQLite file's):

* every write is ONE transaction (``BEGIN ... COMMIT``, READ COMMITTED); a
  connection that dies mid-way (killed writer, server stopped) commits nothing;
* duplicates: writers take a transaction-scoped advisory lock per content hash
  (``pg_advisory_xact_lock``, in sorted order, so no deadlock) before looking for
  the hash, so two writers of the same demonstration never both store it, while
  ``allow_duplicates=True`` still can (a UNIQUE index would forbid that);
* reads run in ``REPEATABLE READ READ ONLY`` transactions, and :meth:`snapshot`
  keeps one open, so a learner sees one consistent set while writers add;
* the schema version lives in the ``meta`` table (``schema_version``); a newer
  one is refused, an older one migrated by the first write;
* errors are :class:`~gpdmp.errors.DatabaseError` with the reason (refused
  connection, wrong password, missing database, lost connection) and the URL with
  its password masked; the password never appears in a message or a ``repr``.

psycopg 3 with :mod:`psycopg_pool`: one pool per object and process, each
thread checks a connection out per transaction; the pool checks a connection
before handing it out, so a restarted server is reconnected to transparently.
"""

from __future__ import annotations

import contextlib
import os
import re
import threading
from collections.abc import Iterator, Sequence
from typing import Any
from urllib.parse import quote, unquote, urlsplit, urlunsplit

from gpdmp.errors import DatabaseError
from gpdmp.learning.database.limits import _NO_LIMITS, PlausibilityLimits, _clean_limits
from gpdmp.learning.database.rows import _decode_row, _seal
from gpdmp.learning.database.schema import _V3_COLUMNS, APPLICATION_ID, SCHEMA_VERSION, _select
from gpdmp.learning.database.store import MovementDatabase

try:  # optional dependency: pip install gpdmp[postgres]
    import psycopg
    import psycopg_pool
except ImportError:  # pragma: no cover - tested by the skip path
    psycopg = None  # type: ignore[assignment]
    psycopg_pool = None  # type: ignore[assignment]

__all__ = ["PostgresMovementDatabase", "mask_url"]

_FORMAT = "gpdmp movement database"

# Schema version 3 on PostgreSQL: the SQLite schema's columns with PostgreSQL types
# (BIGINT for INTEGER, DOUBLE PRECISION for REAL, BYTEA for BLOB); the JSON columns
# are TEXT (their exact bytes are checksummed) checked to be valid JSON.
_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS demonstrations (
    id           BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    n_samples    BIGINT NOT NULL CHECK (n_samples >= 2),
    n_joints     BIGINT NOT NULL CHECK (n_joints >= 1),
    rate_hz      DOUBLE PRECISION NOT NULL CHECK (rate_hz > 0),
    duration_s   DOUBLE PRECISION NOT NULL,
    joint_names  TEXT NOT NULL CHECK ((joint_names::jsonb) IS NOT NULL),
    positions    BYTEA NOT NULL,
    crc32        BIGINT NOT NULL,
    endpoint_x   DOUBLE PRECISION, endpoint_y DOUBLE PRECISION, endpoint_z DOUBLE PRECISION,
    camera_x     DOUBLE PRECISION, camera_y DOUBLE PRECISION, camera_z DOUBLE PRECISION,
    metadata     TEXT NOT NULL DEFAULT '{}' CHECK ((metadata::jsonb) IS NOT NULL),
    created_utc  TEXT NOT NULL DEFAULT
        to_char(clock_timestamp() AT TIME ZONE 'UTC', 'YYYY-MM-DD"T"HH24:MI:SS.MS"Z"'),
    content_hash TEXT NOT NULL DEFAULT '',
    row_checksum TEXT NOT NULL DEFAULT '',
    robot        TEXT,
    task         TEXT
);
CREATE INDEX IF NOT EXISTS demonstrations_content_hash ON demonstrations (content_hash);
CREATE INDEX IF NOT EXISTS demonstrations_robot_task ON demonstrations (robot, task)
"""

#: schema migrations: from version k, the statements that make it k + 1. PostgreSQL
#: databases start at version 3, so there is none yet; a later schema adds its step
#: here and every row is re-sealed by :meth:`PostgresMovementDatabase._migrate`.
_MIGRATIONS: dict[int, tuple[str, ...]] = {}

# advisory lock namespace of schema creation (one creator at a time)
_CREATE_LOCK = APPLICATION_ID


def mask_url(url: str) -> str:
    """``url`` with its password (in the user part or a ``password=`` parameter) as ``***``."""
    try:
        parts = urlsplit(url)
    except ValueError:
        return "postgresql://***"
    netloc = parts.netloc
    if "@" in netloc:
        userinfo, host = netloc.rsplit("@", 1)
        if ":" in userinfo:
            userinfo = userinfo.split(":", 1)[0] + ":***"
        netloc = f"{userinfo}@{host}"
    query = re.sub(r"(?i)(password=)[^&]*", r"\1***", parts.query)
    return urlunsplit((parts.scheme, netloc, parts.path, query, parts.fragment))


def _password(url: str) -> str | None:
    with contextlib.suppress(ValueError):
        parts = urlsplit(url)
        if parts.password:
            return parts.password
        m = re.search(r"(?i)password=([^&]*)", parts.query)
        if m:
            return unquote(m.group(1))
    return None


def _reason(exc: BaseException) -> str:
    """A one-line reason for a psycopg error, naming the common cases."""
    text = " ".join(str(exc).split())
    low = text.lower()
    if "password authentication failed" in low or "no password supplied" in low:
        return f"authentication failed (wrong user name or password): {text}"
    if re.search(r'database ".*" does not exist', low):
        return f"the database does not exist (create it with createdb): {text}"
    if "connection refused" in low:
        return f"the server refused the connection (is PostgreSQL running there?): {text}"
    if "terminating connection" in low or "server closed the connection" in low:
        return f"the server closed the connection (stopped or restarted?): {text}"
    if "consuming input failed" in low or "connection is lost" in low or "is closed" in low:
        return f"the connection to the server was lost: {text}"
    return text or type(exc).__name__


class _Cursor:
    """The sqlite3-cursor subset the shared code uses, over a psycopg cursor."""

    def __init__(self, cur: Any, lastrowid: int | None = None):
        self._cur = cur
        self.lastrowid = lastrowid

    @property
    def rowcount(self) -> int:
        return int(self._cur.rowcount)

    def fetchone(self) -> Any:
        return self._cur.fetchone()

    def fetchall(self) -> list[Any]:
        return self._cur.fetchall()

    def __iter__(self) -> Iterator[Any]:
        return iter(self._cur.fetchall())


class _Conn:
    """A psycopg connection that speaks the SQL of the shared code (``?`` placeholders)."""

    def __init__(self, raw: Any):
        self.raw = raw

    @staticmethod
    def _sql(sql: str) -> str:
        return sql.replace("%", "%%").replace("?", "%s")

    def execute(self, sql: str, params: Sequence[Any] = ()) -> _Cursor:
        text = self._sql(sql)
        returning = sql.lstrip().upper().startswith("INSERT INTO DEMONSTRATIONS")
        if returning:
            text += " RETURNING id"
        cur = self.raw.execute(text, tuple(params))
        if returning:
            return _Cursor(cur, int(cur.fetchone()[0]))
        return _Cursor(cur)

    def executemany(self, sql: str, seq: Sequence[Sequence[Any]]) -> None:
        with self.raw.cursor() as cur:
            cur.executemany(self._sql(sql), [tuple(p) for p in seq])


def _pg_metadata_filter(where: Any, equals: Any) -> tuple[str, list[Any]]:
    """The SQLite backend's metadata filter, in PostgreSQL's JSON functions."""
    from gpdmp.learning.database.rows import _metadata_filter

    clause, params = _metadata_filter(where, equals)  # validates, builds the SQLite form
    if not clause:
        return clause, params
    # rebuild the same tests for jsonb: one clause per key, in order
    out: list[str] = []
    new_params: list[Any] = []
    i = 0
    for test in clause[len(" WHERE ") :].split(") AND ("):
        test = test.strip("()")
        key = params[i][3:-1]  # '$."key"' -> key
        kind = "jsonb_typeof(metadata::jsonb -> ?)"
        if test == "json_type(metadata, ?) = 'null'":
            out.append(f"{kind} = 'null'")
            new_params.append(key)
            i += 1
        elif test == "json_type(metadata, ?) = ?":
            out.append(f"{kind} = 'boolean' AND (metadata::jsonb ->> ?) = ?")
            new_params += [key, key, params[i + 1]]
            i += 2
        elif test.startswith("json_type(metadata, ?) IN ('integer', 'real')"):
            out.append(f"{kind} = 'number' AND (metadata::jsonb ->> ?)::double precision = ?")
            new_params += [key, key, float(params[i + 2])]
            i += 3
        else:  # text
            out.append(f"{kind} = 'string' AND (metadata::jsonb ->> ?) = ?")
            new_params += [key, key, params[i + 2]]
            i += 3
    return " WHERE " + " AND ".join(f"({c})" for c in out), new_params


class PostgresMovementDatabase(MovementDatabase):
    """A movement database on a PostgreSQL server; use ``MovementDatabase(url)``.

    Parameters
    ----------
    url : str
        ``postgresql://user[:password]@host[:port]/dbname[?options]`` (libpq's
        URL; ``PGPASSWORD`` or ``~/.pgpass`` also supply a password).
    create : bool
        Create the tables if the database has none (the database itself must
        exist: ``createdb``).
    timeout_s : float
        How long to wait for a connection (connect timeout and pool checkout),
        seconds.
    readonly : bool or None
        ``True``: every write method raises DatabaseError "read-only" and every
        transaction is READ ONLY on the server too. ``None`` means ``False``.
    limits : PlausibilityLimits, optional
        As for the SQLite backend.
    pool_size : int
        Most connections this object opens at once (threads beyond wait).
    """

    _filter = staticmethod(_pg_metadata_filter)

    def __init__(
        self,
        path: str,
        *,
        create: bool = True,
        timeout_s: float = 30.0,
        readonly: bool | None = None,
        limits: PlausibilityLimits | None = None,
        pool_size: int = 4,
    ):
        if psycopg is None or psycopg_pool is None:
            raise DatabaseError(
                "a postgresql:// database needs psycopg 3 and psycopg-pool: "
                "pip install 'gpdmp[postgres]'"
            )
        self._url = str.__str__(path)  # a DatabaseURL prints masked; connect with the real one
        self._secret = _password(self._url)
        self._path = mask_url(self._url)  # type: ignore[assignment]  # what messages show
        self._timeout_s = float(timeout_s)
        if not self._timeout_s > 0:
            raise DatabaseError(f"timeout_s must be positive, got {timeout_s!r}")
        self._limits = _clean_limits(limits)
        self._readonly = bool(readonly)
        self._pool_size = max(1, int(pool_size))
        self._local = threading.local()
        self._lock = threading.Lock()
        self._pools: dict[int, Any] = {}
        self._closed = False
        self._immutable = False
        try:
            self._initialise(create and not self._readonly)
        except BaseException:
            self.close()
            raise

    # -- messages never carry the password

    def _mask(self, text: str) -> str:
        if self._secret:
            text = text.replace(self._secret, "***")
            text = text.replace(quote(self._secret, safe=""), "***")
        return text

    def _error(self, what: str, exc: BaseException, tail: str = "") -> DatabaseError:
        return DatabaseError(self._mask(f"cannot {what} {self._path}: {_reason(exc)}{tail}"))

    # -- connections

    def _connect_once(self) -> Any:
        """One direct connection (autocommit), with a clear error for every failure."""
        try:
            return psycopg.connect(
                self._url, autocommit=True, connect_timeout=max(1, round(self._timeout_s))
            )
        except psycopg.Error as exc:
            raise self._error("connect to", exc) from None
        except Exception as exc:  # a malformed URL is a ProgrammingError or ValueError
            raise DatabaseError(
                self._mask(f"cannot connect to {self._path}: {type(exc).__name__}: {exc}")
            ) from None

    def _configure_raw(self, raw: Any) -> None:
        if self._readonly:
            raw.execute("SET default_transaction_read_only = on")

    def _pool(self) -> Any:
        if self._closed:
            raise DatabaseError(f"the database {self._path} is closed")
        pid = os.getpid()
        pool = self._pools.get(pid)
        if pool is None:
            with self._lock:
                pool = self._pools.get(pid)
                if pool is None:
                    pool = psycopg_pool.ConnectionPool(
                        self._url,
                        min_size=1,
                        max_size=self._pool_size,
                        kwargs={
                            "autocommit": True,
                            "connect_timeout": max(1, round(self._timeout_s)),
                        },
                        configure=self._configure_raw,
                        check=psycopg_pool.ConnectionPool.check_connection,
                        timeout=self._timeout_s,
                        reconnect_timeout=max(self._timeout_s, 60.0),
                        name=self._path,
                        open=False,
                    )
                    pool.open(wait=False)
                    self._pools[pid] = pool
        return pool

    @contextlib.contextmanager
    def _checkout(self, what: str) -> Iterator[Any]:
        pool = self._pool()
        try:
            cm = pool.connection(timeout=self._timeout_s)
            raw = cm.__enter__()
        except psycopg_pool.PoolTimeout:
            # say why: try one connection by hand (refused, password, missing database)
            probe = self._connect_once()
            probe.close()
            raise DatabaseError(
                f"cannot {what} {self._path}: no connection within {self._timeout_s:g} s"
            ) from None
        except psycopg.Error as exc:
            raise self._error(what, exc) from None
        try:
            yield raw
        except BaseException as exc:
            with contextlib.suppress(Exception):
                cm.__exit__(type(exc), exc, exc.__traceback__)
            raise
        else:
            cm.__exit__(None, None, None)

    def _initialise(self, create: bool) -> None:
        raw = self._connect_once()
        try:
            conn = _Conn(raw)
            try:
                tables = conn.execute(
                    "SELECT to_regclass('meta') IS NOT NULL, "
                    "to_regclass('demonstrations') IS NOT NULL"
                ).fetchone()
                if not any(tables):
                    if not create:
                        raise DatabaseError(
                            f"no movement database at {self._path}: the database has no "
                            "gpdmp tables (a write, e.g. gpdmp teach --db URL, creates them)"
                        )
                    raw.execute("BEGIN")
                    try:
                        raw.execute("SELECT pg_advisory_xact_lock(%s)", (_CREATE_LOCK,))
                        for statement in _SCHEMA.split(";"):
                            if statement.strip():
                                raw.execute(statement)
                        for key, value in (
                            ("format", _FORMAT),
                            ("application_id", str(APPLICATION_ID)),
                            ("schema_version", str(SCHEMA_VERSION)),
                        ):
                            raw.execute(
                                "INSERT INTO meta (key, value) VALUES (%s, %s) "
                                "ON CONFLICT (key) DO NOTHING",
                                (key, value),
                            )
                        raw.execute("COMMIT")
                    except BaseException:
                        with contextlib.suppress(Exception):
                            raw.execute("ROLLBACK")
                        raise
                elif not all(tables):
                    raise DatabaseError(f"{self._path} is damaged: its tables are missing")
                meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
                if meta.get("format") != _FORMAT:
                    raise DatabaseError(
                        f"{self._path} has a table 'meta' but is not a gpdmp movement database"
                    )
                try:
                    app_id = int(meta.get("application_id", "0"))
                    version = int(meta.get("schema_version", "0"))
                except ValueError:
                    raise DatabaseError(
                        f"{self._path}: its schema version is not a number"
                    ) from None
                self._check_header(app_id, version)
            except psycopg.Error as exc:
                raise self._error("open", exc) from None
        finally:
            with contextlib.suppress(Exception):
                raw.close()

    @staticmethod
    def _version(conn: Any) -> int:
        row = conn.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        return int(row[0]) if row is not None else 0

    # -- transactions

    @contextlib.contextmanager
    def _read(self) -> Iterator[Any]:
        held = getattr(self._local, "snapshot", None)
        if held is not None and getattr(self._local, "pid", None) == os.getpid():
            yield held
            return
        with self._checkout("read") as raw:
            try:
                raw.execute("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")
                yield _Conn(raw)
                raw.execute("COMMIT")
            except psycopg.Error as exc:
                with contextlib.suppress(Exception):
                    raw.execute("ROLLBACK")
                raise self._error("read", exc) from None
            except BaseException:
                with contextlib.suppress(Exception):
                    raw.execute("ROLLBACK")
                raise

    @contextlib.contextmanager
    def _write(self, what: str = "write") -> Iterator[Any]:
        if self._readonly:
            raise DatabaseError(f"cannot {what}: {self._path} is open read-only (readonly=True)")
        if getattr(self._local, "snapshot", None) is not None:
            raise DatabaseError("cannot write inside snapshot(); leave the snapshot first")
        with self._checkout(what) as raw:
            committing = False
            try:
                raw.execute("BEGIN")
                conn = _Conn(raw)
                if self._version(conn) < SCHEMA_VERSION:
                    self._migrate(conn)
                yield conn
                committing = True
                raw.execute("COMMIT")
            except psycopg.Error as exc:
                with contextlib.suppress(Exception):
                    raw.execute("ROLLBACK")
                tail = (
                    "; the connection was lost while committing: the write may or may not "
                    "have been stored (adding it again is safe: duplicates are skipped)"
                    if committing
                    else "; nothing was written"
                )
                raise self._error(what, exc, tail) from None
            except BaseException:
                with contextlib.suppress(Exception):
                    raw.execute("ROLLBACK")
                raise

    def _lock_hashes(self, conn: Any, digests: Sequence[str]) -> None:
        """Serialise writers of the same content: one advisory lock per hash, in key order.

        One statement for the whole batch; every writer takes its keys in the same
        (sorted) order, so two batches sharing hashes cannot deadlock.
        """
        if digests:
            conn.execute(
                "SELECT count(pg_advisory_xact_lock(k)) FROM (SELECT DISTINCT "
                "hashtextextended(h, 0) AS k FROM unnest(?::text[]) AS h ORDER BY k) AS keys",
                (list(digests),),
            )

    def _lock_row(self, conn: Any, ident: int) -> None:
        """Row lock for a read-modify-write (update_metadata, set_labels): no lost update."""
        conn.execute("SELECT 1 FROM demonstrations WHERE id = ? FOR UPDATE", (ident,))

    def _migrate(self, conn: Any) -> None:
        """Older schema -> :data:`SCHEMA_VERSION` inside the caller's write: check, step, re-seal."""
        conn.execute("SELECT pg_advisory_xact_lock(?)", (_CREATE_LOCK,))
        version = self._version(conn)
        if version >= SCHEMA_VERSION:
            return
        where = f"{self._path}: cannot upgrade to schema version {SCHEMA_VERSION}: "
        steps = []
        for v in range(version, SCHEMA_VERSION):
            if v not in _MIGRATIONS:
                raise DatabaseError(f"{where}no migration from schema version {v}")
            steps.extend(_MIGRATIONS[v])
        cols = _V3_COLUMNS
        rows = [dict(zip(cols, r, strict=True)) for r in conn.execute(_select(SCHEMA_VERSION))]
        for row in rows:
            _decode_row(where, row, SCHEMA_VERSION, _NO_LIMITS)
        for statement in steps:
            conn.execute(statement)
        for row in rows:
            _seal(conn, int(row["id"]))
        conn.execute(
            "UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),)
        )

    @contextlib.contextmanager
    def snapshot(self) -> Iterator[MovementDatabase]:
        """Make every read of this thread inside the block see one state (REPEATABLE READ)."""
        if getattr(self._local, "snapshot", None) is not None:
            yield self
            return
        with self._checkout("read") as raw:
            try:
                raw.execute("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")
                raw.execute("SELECT count(*) FROM demonstrations").fetchone()  # pin it
            except psycopg.Error as exc:
                with contextlib.suppress(Exception):
                    raw.execute("ROLLBACK")
                raise self._error("read", exc) from None
            self._local.snapshot = _Conn(raw)
            self._local.pid = os.getpid()
            try:
                yield self
            except psycopg.Error as exc:
                raise self._error("read", exc) from None
            finally:
                self._local.snapshot = None
                with contextlib.suppress(Exception):
                    raw.execute("COMMIT")

    def close(self) -> None:
        """Close this object's connection pool (this process's). Idempotent."""
        self._closed = True
        with self._lock:
            pool = self._pools.pop(os.getpid(), None)
            self._pools.clear()  # a forked child leaves its parent's pools alone
        if pool is not None:
            with contextlib.suppress(Exception):
                pool.close(timeout=2.0)

    def __repr__(self) -> str:
        # no query here: a repr must not wait for a server that went away
        state = "closed" if self._closed else "PostgreSQL"
        mode = ", read-only" if self._readonly and not self._closed else ""
        return f"MovementDatabase({self._path!r}, {state}{mode})"

    @property
    def path(self) -> str:  # type: ignore[override]
        """The server URL with its password masked."""
        return str(self._path)

    @property
    def url(self) -> str:
        """The server URL with its password masked (safe to print)."""
        return str(self._path)

    # -- checks

    def _check_column_types(self, conn: Any) -> None:
        # PostgreSQL enforces the column types itself; only the point triples remain
        self._check_partial_points(conn)

    def integrity_check(self) -> None:
        """Decode and verify every row (types, checksums, limits); DatabaseError on damage."""
        with self._read() as conn:
            self._check_column_types(conn)
        self.all()

    def _own_files(self) -> list[Any]:
        return []
