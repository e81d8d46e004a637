""":class:`MovementDatabase`: store, select, read, summarise, verify, import and export demonstrations."""

from __future__ import annotations

import contextlib
import json
import operator
import os
import sqlite3
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from gpdmp.errors import DatabaseError
from gpdmp.learning.database.files import read_movements, write_movements
from gpdmp.learning.database.limits import _NO_LIMITS, PlausibilityLimits
from gpdmp.learning.database.records import (
    AddResult,
    DatabaseInfo,
    Demonstration,
    DemoSummary,
    GroupInfo,
)
from gpdmp.learning.database.rows import (
    _decode_row,
    _describe,
    _fetch_row,
    _insert_demos,
    _metadata_filter,
    _row_params,
    _seal,
    _summary_from_row,
    _xyz_or_nones,
)
from gpdmp.learning.database.schema import (
    _COLUMN_TYPES,
    _TYPE_CHECK_SQL,
    SCHEMA_VERSION,
    _columns,
    _select,
)
from gpdmp.learning.database.sqlite import _SQLiteBackend
from gpdmp.learning.database.url import describe_target, is_database_url
from gpdmp.learning.database.validation import _clean_id, _clean_label, _clean_metadata, _vector3


class _Keep:
    """Sentinel of :meth:`MovementDatabase.set_labels`: leave this label as it is."""


class MovementDatabase(_SQLiteBackend):
    """A database of example movements in one SQLite file (WAL mode).

    Parameters
    ----------
    path : str or Path
        The database file. Created (with the schema) if missing or empty and
        ``create`` is true.
    create : bool
        Allow creating a new database. :meth:`open` passes ``False``.
    timeout_s : float
        How long a connection waits for a lock held by another writer (busy timeout).
    readonly : bool or None
        ``True``: open an existing database for reading only (SQLite ``mode=ro``;
        ``immutable=1`` when the folder is read-only and no write-ahead log is
        left); nothing is ever created or written, every write method raises
        DatabaseError "read-only". ``None`` (default): read-only if the file or its
        folder is not writable (``os.access``), else read-write. ``False``: read-write.
    limits : PlausibilityLimits, optional
        The plausibility bounds applied to demonstrations read from this database
        and to files imported by :meth:`import_from` (default :data:`DEFAULT_LIMITS`).

    Raises
    ------
    DatabaseError
        If the file is not a SQLite database, is a SQLite file that is not ours,
        has a newer schema than this gpdmp understands, or does not exist (or is
        empty) and ``create`` is false or ``readonly`` is true.

    Notes
    -----
    One object can be shared by threads: each thread gets its own connection.
    Every write is one ``BEGIN IMMEDIATE ... COMMIT`` transaction with
    ``synchronous=FULL``; every read runs in a read transaction, so it sees a
    consistent snapshot even while another process appends. Use
    :meth:`snapshot` to make several reads see the same state.

    A schema-version-1 file is read as it is (its positions CRC-32 checked) and
    migrated to version 2 by the first write (or :meth:`upgrade`): content hashes
    and whole-row checksums are computed for every existing row in the same
    transaction as that write. Opening never writes.
    """

    #: builds the metadata WHERE clause (the PostgreSQL backend has its own JSON functions)
    _filter = staticmethod(_metadata_filter)

    def __new__(cls, path: str | os.PathLike[str] = "", *args: Any, **kwargs: Any) -> Any:
        # a ``postgresql://`` URL opens the PostgreSQL backend (gpdmp.learning.postgres), a
        # subclass that shares every query, validation, checksum and row encoding
        if cls is MovementDatabase and is_database_url(path):
            from gpdmp.learning.postgres import PostgresMovementDatabase

            return super().__new__(PostgresMovementDatabase)
        return super().__new__(cls)

    @classmethod
    def create(cls, path: str | os.PathLike[str], **kwargs: Any) -> MovementDatabase:
        """Create a new, empty database; fails if ``path`` exists and is not empty."""
        if is_database_url(path):
            db = cls(path, create=True, **kwargs)
            if len(db):
                db.close()
                raise DatabaseError(
                    f"{describe_target(path)} already holds demonstrations; "
                    "use MovementDatabase.open to open it"
                )
            return db
        p = Path(path)
        if p.exists() and (p.is_dir() or p.stat().st_size > 0):
            raise DatabaseError(f"{p} already exists; use MovementDatabase.open to open it")
        return cls(p, create=True, **kwargs)

    @classmethod
    def open(cls, path: str | os.PathLike[str], **kwargs: Any) -> MovementDatabase:
        """Open an existing database; fails if it does not exist, is empty or is not ours.

        Never creates or changes a file by opening. Pass ``readonly=True`` for
        read-only access (what ``info``, ``list``, ``export`` and learning need).
        """
        return cls(path, create=False, **kwargs)

    def add(self, demo: Demonstration, *, allow_duplicates: bool = False) -> int:
        """Store one demonstration in one transaction; return its id.

        ``demo.id`` is ignored: the database assigns ids (never reused after
        :meth:`delete`). If a demonstration with the same content
        (:attr:`Demonstration.content_hash`) is already stored, nothing is added
        and the id of the stored one is returned, unless ``allow_duplicates``.
        """
        result = self.add_many([demo], allow_duplicates=allow_duplicates)
        return result[0] if result else result.duplicates[0][1]

    def add_many(
        self, demos: Iterable[Demonstration], *, allow_duplicates: bool = False
    ) -> AddResult:
        """Store several demonstrations in ONE transaction; return the new ids in order.

        Every demonstration is validated and encoded before anything is written:
        if one is bad, or the process dies mid-way, none is stored. A
        demonstration whose content (:attr:`Demonstration.content_hash`) is
        already stored, or repeats an earlier one of the batch, is skipped and
        listed in the result's ``duplicates`` (``allow_duplicates=True`` stores it
        anyway).

        Returns
        -------
        AddResult
            A ``list`` of the new ids, with ``skipped_duplicates`` and ``duplicates``.
        """
        demos = list(demos)
        for i, demo in enumerate(demos):
            if not isinstance(demo, Demonstration):
                raise DatabaseError(
                    f"item {i} is a {type(demo).__name__}, not a Demonstration; nothing was stored"
                )
        rows = [_row_params(d) for d in demos]
        if not rows:
            return AddResult()
        with self._write() as conn:
            if not allow_duplicates:
                self._lock_hashes(conn, sorted({row[-1] for row in rows}))
            keep: list[tuple[Any, ...]] = []
            stored: list[tuple[int, int]] = []  # (input index, id already in the file)
            in_batch: list[tuple[int, int]] = []  # (input index, index in keep)
            first_of: dict[str, int] = {}  # content hash -> index in keep
            for i, row in enumerate(rows):
                digest = row[-1]  # _row_params ends with the content hash
                if not allow_duplicates:
                    if digest in first_of:
                        in_batch.append((i, first_of[digest]))
                        continue
                    found = conn.execute(
                        "SELECT min(id) FROM demonstrations WHERE content_hash = ?", (digest,)
                    ).fetchone()[0]
                    if found is not None:
                        stored.append((i, int(found)))
                        continue
                first_of.setdefault(digest, len(keep))
                keep.append(row)
            ids = _insert_demos(conn, keep) if keep else []
        duplicates = sorted(stored + [(i, ids[k]) for i, k in in_batch])
        return AddResult(ids, duplicates)

    def delete(self, demo_id: int) -> None:
        """Remove a demonstration; raises DatabaseError if there is no such id."""
        ident = _clean_id(demo_id)
        with self._write("delete") as conn:
            if conn.execute("DELETE FROM demonstrations WHERE id = ?", (ident,)).rowcount == 0:
                raise DatabaseError(f"no demonstration with id {ident}")

    def delete_many(self, demo_ids: Iterable[int]) -> int:
        """Remove several demonstrations in ONE transaction; return how many.

        Every id is checked first: an unknown id raises DatabaseError and
        nothing is deleted (a crash mid-way also deletes nothing). Ids are never
        reused afterwards.
        """
        idents = sorted({_clean_id(i) for i in demo_ids})
        if not idents:
            return 0
        with self._write("delete") as conn:
            missing = [
                i
                for i in idents
                if conn.execute("SELECT 1 FROM demonstrations WHERE id = ?", (i,)).fetchone()
                is None
            ]
            if missing:
                shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
                raise DatabaseError(f"no demonstration with id {shown}; nothing was deleted")
            conn.executemany("DELETE FROM demonstrations WHERE id = ?", [(i,) for i in idents])
        return len(idents)

    def set_labels(
        self,
        demo_ids: Iterable[int],
        *,
        robot: str | type[_Keep] | None = _Keep,
        task: str | type[_Keep] | None = _Keep,
    ) -> int:
        """Set the robot and/or task of several demonstrations in ONE transaction.

        Leave an argument out to keep that label; pass ``None`` to clear it.
        Every row is verified first (an update never seals damage); an unknown id
        aborts the whole update. Returns how many rows were updated.
        """
        idents = sorted({_clean_id(i) for i in demo_ids})
        sets: list[str] = []
        params: list[Any] = []
        if robot is not _Keep:
            sets.append("robot = ?")
            params.append(_clean_label(robot, "robot"))
        if task is not _Keep:
            sets.append("task = ?")
            params.append(_clean_label(task, "task"))
        if not idents or not sets:
            return 0
        with self._write("set labels") as conn:
            for ident in idents:
                self._verified(conn, ident, "; nothing was updated")
                conn.execute(
                    f"UPDATE demonstrations SET {', '.join(sets)} WHERE id = ?", (*params, ident)
                )
                _seal(conn, ident)
        return len(idents)

    def add_stream(
        self,
        demos: Iterable[Demonstration],
        *,
        batch_size: int = 64,
        allow_duplicates: bool = False,
        on_batch: Callable[[AddResult, int], None] | None = None,
    ) -> AddResult:
        """Store a stream of demonstrations in bounded memory, ONE transaction per batch.

        ``demos`` is consumed lazily: at most ``batch_size`` demonstrations are
        held at a time; each batch is validated completely and then stored by
        :meth:`add_many` (all of it or none of it). A bad item stops the stream
        with DatabaseError; the batches stored before it stay (per-batch
        atomicity), and a re-run skips them as duplicates. To refuse a whole
        import before anything is written, validate the stream first, as
        :func:`gpdmp.formats.import_demonstrations` does.

        Parameters
        ----------
        demos
            Demonstrations, e.g. a generator reading a large file.
        batch_size
            Demonstrations per transaction (>= 1).
        allow_duplicates
            As in :meth:`add_many`.
        on_batch
            Called after each committed batch with that batch's result and the
            number of demonstrations consumed so far.

        Returns
        -------
        AddResult
            The new ids in stream order; ``duplicates`` hold stream indices.
        """
        if isinstance(batch_size, bool) or operator.index(batch_size) < 1:
            raise DatabaseError(f"batch_size must be a positive integer, got {batch_size!r}")
        ids: list[int] = []
        duplicates: list[tuple[int, int]] = []
        batch: list[Demonstration] = []
        consumed = 0

        def flush() -> None:
            result = self.add_many(batch, allow_duplicates=allow_duplicates)
            ids.extend(result)
            start = consumed - len(batch)
            duplicates.extend((start + i, ident) for i, ident in result.duplicates)
            batch.clear()
            if on_batch is not None:
                on_batch(result, consumed)

        for demo in demos:
            batch.append(demo)
            consumed += 1
            if len(batch) >= batch_size:
                flush()
        if batch:
            flush()
        return AddResult(ids, duplicates)

    def _verified(self, conn: sqlite3.Connection, ident: int, nothing: str) -> dict[str, Any]:
        """The current row (inside a write), checked so an update never seals damage."""
        self._lock_row(conn, ident)
        row = _fetch_row(conn, SCHEMA_VERSION, ident)
        if row is None:
            raise DatabaseError(f"no demonstration with id {ident}{nothing}")
        _decode_row(f"{self._path}: ", row, SCHEMA_VERSION, _NO_LIMITS)
        return row

    def set_camera_endpoint(self, demo_id: int, xyz: Any) -> None:
        """Record the endpoint as the cameras saw it (metres, base frame); ``None`` clears it."""
        ident = _clean_id(demo_id)
        row = (*_xyz_or_nones(_vector3(xyz, "camera_endpoint", self._limits)), ident)
        self._set_cameras([row], "")

    def set_camera_endpoints(self, endpoints: Mapping[int, Any]) -> None:
        """Set many camera endpoints (id -> xyz metres or ``None``) in ONE transaction.

        All values are validated first; an unknown id aborts the whole update.
        """
        if not isinstance(endpoints, Mapping):
            raise DatabaseError("endpoints must be a dict of demonstration id -> (x, y, z)")
        rows = [
            (
                *_xyz_or_nones(_vector3(xyz, f"camera_endpoint of id {i}", self._limits)),
                _clean_id(i),
            )
            for i, xyz in endpoints.items()
        ]
        self._set_cameras(rows, "; nothing was updated")

    def _set_cameras(self, rows: Sequence[tuple[Any, ...]], nothing: str) -> None:
        with self._write("set camera endpoints") as conn:
            for row in rows:
                self._verified(conn, row[3], nothing)
                conn.execute(
                    "UPDATE demonstrations SET camera_x = ?, camera_y = ?, camera_z = ? "
                    "WHERE id = ?",
                    row,
                )
                _seal(conn, row[3])

    def update_metadata(self, demo_id: int, changes: Mapping[str, Any]) -> dict[str, Any]:
        """Merge ``changes`` into a demonstration's metadata (one transaction); return the result."""
        ident = _clean_id(demo_id)
        changes = _clean_metadata(changes)
        with self._write("update metadata") as conn:
            row = self._verified(conn, ident, "")
            merged = {**json.loads(row["metadata"]), **changes}
            conn.execute(
                "UPDATE demonstrations SET metadata = ? WHERE id = ?",
                (json.dumps(merged, allow_nan=False, sort_keys=True), ident),
            )
            _seal(conn, ident)
        return merged

    def __len__(self) -> int:
        with self._read() as conn:
            return int(conn.execute("SELECT count(*) FROM demonstrations").fetchone()[0])

    def __contains__(self, demo_id: object) -> bool:
        try:
            ident = _clean_id(demo_id)
        except DatabaseError:
            return False
        with self._read() as conn:
            sql = "SELECT 1 FROM demonstrations WHERE id = ?"
            return conn.execute(sql, (ident,)).fetchone() is not None

    def __iter__(self) -> Iterator[DemoSummary]:
        """Iterate over lightweight summaries (no trajectories), in id order."""
        return iter(self.list())

    def _decode(self, version: int, values: Sequence[Any]) -> Demonstration:
        row = dict(zip(_columns(version), values, strict=True))
        return _decode_row(f"{self._path}: ", row, version, self._limits)

    def get(self, demo_id: int) -> Demonstration:
        """The demonstration with this id; DatabaseError if absent or corrupted."""
        ident = _clean_id(demo_id)
        with self._read() as conn:
            version = self._version(conn)
            row = conn.execute(f"{_select(version)} WHERE id = ?", (ident,)).fetchone()
        if row is None:
            raise DatabaseError(f"no demonstration with id {ident}")
        return self._decode(version, row)

    def ids(self, where: Mapping[str, Any] | None = None, **metadata_equals: Any) -> list[int]:
        """Ids in increasing order, optionally only those whose metadata match (see :meth:`query`)."""
        clause, params = self._filter(where, metadata_equals)
        with self._read() as conn:
            sql = f"SELECT id FROM demonstrations{clause} ORDER BY id"
            return [int(r[0]) for r in conn.execute(sql, params)]

    def select(
        self,
        *,
        robot: str | None = None,
        task: str | None = None,
        where: Mapping[str, Any] | None = None,
    ) -> list[int]:
        """Ids (increasing) of the demonstrations of one robot and/or task.

        ``robot`` / ``task``: ``None`` matches any; ``""`` matches demonstrations
        that did not record one; another string must be equal. ``where``: metadata
        key -> value tests as in :meth:`query`.
        """
        clause, params = self._filter(where, {})
        tests = [clause[len(" WHERE ") :]] if clause else []
        for col, value in (("robot", robot), ("task", task)):
            if value is None:
                continue
            if not isinstance(value, str):
                raise DatabaseError(f"{col} must be a string, got {type(value).__name__}")
            if value == "":
                tests.append(f"{col} IS NULL")
            else:
                tests.append(f"{col} = ?")
                params.append(value)
        sql = "SELECT id FROM demonstrations"
        if tests:
            sql += " WHERE " + " AND ".join(tests)
        with self._read() as conn:
            if self._version(conn) < 3 and (robot or task):
                return []  # an old file records no robot or task
            if self._version(conn) < 3:
                sql = sql.replace("robot IS NULL", "1").replace("task IS NULL", "1")
            return [int(r[0]) for r in conn.execute(sql + " ORDER BY id", params)]

    def get_many(self, demo_ids: Iterable[int]) -> list[Demonstration]:
        """The demonstrations with these ids, in the given order, from one snapshot."""
        idents = [_clean_id(i) for i in demo_ids]
        with self.snapshot():
            return [self.get(i) for i in idents]

    def list(
        self,
        limit: int | None = None,
        where: Mapping[str, Any] | None = None,
        **metadata_equals: Any,
    ) -> list[DemoSummary]:
        """Summaries (id, n_samples, duration, endpoints, metadata) in id order, no trajectories."""
        clause, params = self._filter(where, metadata_equals)
        suffix = f"{clause} ORDER BY id"
        if limit is not None:
            try:
                bad = isinstance(limit, bool) or operator.index(limit) < 0
            except TypeError:
                bad = True
            if bad:
                raise DatabaseError(f"limit must be a non-negative integer, got {limit!r}")
            suffix += f" LIMIT {operator.index(limit)}"
        with self._read() as conn:
            version = self._version(conn)
            cols = _columns(version, with_positions=False)
            rows = conn.execute(_select(version, with_positions=False) + suffix, params).fetchall()
        where_ = f"{self._path}: "
        return [_summary_from_row(where_, dict(zip(cols, r, strict=True))) for r in rows]

    def query(
        self, where: Mapping[str, Any] | None = None, **metadata_equals: Any
    ) -> list[Demonstration]:
        """Demonstrations whose metadata have the given top-level values, in id order.

        ``db.query(source="teach")`` or ``db.query({"plate distance": 0.2})``.
        Types must match (``True`` does not match ``1``, ``None`` matches JSON
        null but not a missing key). Values: str, int, float, bool or None.
        """
        clause, params = self._filter(where, metadata_equals)
        with self._read() as conn:
            version = self._version(conn)
            rows = conn.execute(f"{_select(version)}{clause} ORDER BY id", params).fetchall()
        return [self._decode(version, r) for r in rows]

    def all(self) -> list[Demonstration]:
        """Every demonstration, in id order, read in one query (one consistent snapshot)."""
        return self.query()

    def _check_column_types(self, conn: sqlite3.Connection) -> None:
        bad = conn.execute(_TYPE_CHECK_SQL).fetchone()
        if bad is not None:
            ident, col = bad
            value = conn.execute(
                f"SELECT {col} FROM demonstrations WHERE id = ?", (ident,)
            ).fetchone()[0]
            shown = "NULL" if value is None else _describe(value)
            expected = _COLUMN_TYPES[col].rstrip("?")
            raise DatabaseError(
                f"{self._path}: corrupted row (id {ident}): column {col} holds {shown}, "
                f"expected {expected}"
            )
        self._check_partial_points(conn)

    def _check_partial_points(self, conn: Any) -> None:
        for what, cols in (("endpoint", "endpoint_"), ("camera endpoint", "camera_")):
            x, y, z = (f"{cols}{a}" for a in "xyz")
            partial = conn.execute(
                f"SELECT min(id) FROM demonstrations WHERE NOT (({x} IS NULL AND {y} IS NULL "
                f"AND {z} IS NULL) OR ({x} IS NOT NULL AND {y} IS NOT NULL AND {z} IS NOT NULL))"
            ).fetchone()[0]
            if partial is not None:
                raise DatabaseError(
                    f"{self._path}: corrupted row (id {partial}): {what} is partly missing"
                )

    def info(self) -> DatabaseInfo:
        """Counts, joint sets, rates, duration range and endpoint bounding box."""
        with self._read() as conn:
            version = self._version(conn)
            self._check_column_types(conn)
            agg = conn.execute(
                "SELECT count(*), min(duration_s), max(duration_s), min(n_samples), "
                "max(n_samples), min(endpoint_x), min(endpoint_y), min(endpoint_z), "
                "max(endpoint_x), max(endpoint_y), max(endpoint_z), count(endpoint_x), "
                "count(camera_x) FROM demonstrations"
            ).fetchone()
            joint_sets = []
            for ident, names in conn.execute(
                "SELECT min(id), joint_names FROM demonstrations GROUP BY joint_names "
                "ORDER BY min(id)"
            ):
                try:
                    joint_sets.append(tuple(json.loads(names)))
                except (TypeError, ValueError) as exc:
                    raise DatabaseError(
                        f"{self._path}: corrupted row (id {ident}): bad joint_names JSON ({exc})"
                    ) from exc
            rates = tuple(
                float(r[0])
                for r in conn.execute("SELECT DISTINCT rate_hz FROM demonstrations ORDER BY 1")
            )
            groups = self._groups(conn, version)
        count = int(agg[0])
        has_end = int(agg[11]) > 0
        return DatabaseInfo(
            path=str(self._path),
            schema_version=version,
            count=count,
            joint_sets=tuple(joint_sets),
            rates_hz=rates,
            duration_range=(float(agg[1]), float(agg[2])) if count else None,
            samples_range=(int(agg[3]), int(agg[4])) if count else None,
            endpoint_min=tuple(float(v) for v in agg[5:8]) if has_end else None,
            endpoint_max=tuple(float(v) for v in agg[8:11]) if has_end else None,
            n_with_endpoint=int(agg[11]),
            n_with_camera_endpoint=int(agg[12]),
            groups=groups,
        )

    def _groups(self, conn: sqlite3.Connection, version: int) -> tuple[GroupInfo, ...]:
        labels = "robot, task" if version >= 3 else "NULL, NULL"
        rows = conn.execute(
            f"SELECT {labels}, joint_names, count(*), count(endpoint_x), min(id) "
            "FROM demonstrations GROUP BY 1, 2, 3 ORDER BY 1 NULLS FIRST, 2 NULLS FIRST, min(id)"
        ).fetchall()
        merged: dict[tuple[Any, Any], list[Any]] = {}
        for robot, task, names, count, n_end, ident in rows:
            for what, value in (("robot", robot), ("task", task)):
                if value is not None and not isinstance(value, str):
                    raise DatabaseError(
                        f"{self._path}: corrupted row (id {ident}): column {what} holds "
                        f"{_describe(value)}, expected TEXT"
                    )
            try:
                joint_set = tuple(json.loads(names))
            except (TypeError, ValueError) as exc:
                raise DatabaseError(
                    f"{self._path}: corrupted row (id {ident}): bad joint_names JSON ({exc})"
                ) from exc
            entry = merged.setdefault((robot, task), [0, [], 0])
            entry[0] += int(count)
            entry[1].append(joint_set)
            entry[2] += int(n_end)
        return tuple(
            GroupInfo(robot, task, n, tuple(sets), n_end)
            for (robot, task), (n, sets, n_end) in merged.items()
        )

    def integrity_check(self) -> None:
        """Run SQLite's integrity check and decode every row; DatabaseError on any damage.

        Checks value types, every row's checksum (schema 2; the positions CRC-32
        on schema 1) and the plausibility limits.
        """
        with self._read() as conn:
            result = [r[0] for r in conn.execute("PRAGMA integrity_check")]
            if result != ["ok"]:
                raise DatabaseError(f"{self._path} is damaged: {'; '.join(result[:3])}")
            self._check_column_types(conn)
        self.all()

    def _own_files(self) -> list[Path]:
        return [Path(str(self._path) + s) for s in ("", "-wal", "-shm", "-journal")]

    def _is_own_file(self, other: str | os.PathLike[str]) -> bool:
        """Whether ``other`` is this database file or one of its SQLite side files."""
        target = Path(other)
        for own in self._own_files():
            if os.path.abspath(target) == os.path.abspath(own):
                return True
            with contextlib.suppress(OSError):
                if target.resolve() == own.resolve():
                    return True
                if target.exists() and own.exists() and os.path.samefile(target, own):
                    return True
        return False

    def export(self, path: str | os.PathLike[str], ids: Iterable[int] | None = None) -> int:
        """Write demonstrations to ``.csv`` or ``.npz`` (chosen by suffix); return how many.

        The file is written to a temporary name and renamed (shared
        :func:`gpdmp._io.atomic_write`), so an interrupted export never leaves a
        partial file. Every row is verified first (checksum, types, limits).

        Raises
        ------
        DatabaseError
            If ``path`` is this database file (or its ``-wal``/``-shm``/``-journal``),
            a row is damaged, or the demonstrations have different joints.
        """
        if self._is_own_file(path):
            raise DatabaseError(
                f"cannot export to {str(path)!r}: it is the database file {str(self._path)!r} "
                "itself (or one of its -wal/-shm files); choose another file name"
            )
        if ids is None:
            demos = self.all()
        else:
            with self.snapshot():
                demos = [self.get(i) for i in ids]
        write_movements(demos, path)
        return len(demos)

    def import_from(
        self,
        path: str | os.PathLike[str],
        *,
        limits: PlausibilityLimits | None = None,
        allow_duplicates: bool = False,
    ) -> AddResult:
        """Add every demonstration of a ``.csv``, ``.npz`` or another movement database.

        The whole file is read and validated first (against ``limits``, default
        this database's :attr:`limits`), then inserted in one transaction: a bad
        file raises DatabaseError and stores nothing. Ids are reassigned; the new
        ids are returned in file order. Demonstrations already stored (same
        content) are skipped and counted in ``skipped_duplicates``, so importing a
        file twice adds nothing the second time (unless ``allow_duplicates``).
        """
        if self._readonly:
            with self._write("import"):
                pass  # raises the read-only error
        if self._is_own_file(path):
            raise DatabaseError(
                f"cannot import {str(path)!r} into itself: it is the database file "
                f"{str(self._path)!r}"
            )
        demos = read_movements(path, limits=self._limits if limits is None else limits)
        return self.add_many(demos, allow_duplicates=allow_duplicates)
