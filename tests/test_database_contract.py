"""The movement-database contract, run against both backends (SQLite file, PostgreSQL server).

Every test takes ``target`` (a SQLite path or a ``postgresql://`` URL of an empty
database on the throwaway server of ``conftest.pg_server``) and ``raw`` (a function
running one SQL statement behind the library's back, for hand-edited rows).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sqlite3
import threading
import time

import numpy as np
import pytest
from conftest import PG_PASSWORD

from gpdmp.errors import DatabaseError
from gpdmp.learning.database import (
    SCHEMA_VERSION,
    Demonstration,
    MovementDatabase,
    describe_target,
    is_database_url,
    open_database,
)


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def backend(request, tmp_path):
    if request.param == "sqlite":
        path = str(tmp_path / "demos.sqlite")

        def raw(sql: str, params=()):
            with sqlite3.connect(path) as conn:
                conn.execute(sql.replace("%s", "?"), params)

        return path, raw
    url = request.getfixturevalue("pg_url")

    def raw(sql: str, params=()):
        import psycopg

        with psycopg.connect(url, autocommit=True) as conn:
            conn.execute(sql, params)

    return url, raw


@pytest.fixture
def target(backend):
    return backend[0]


@pytest.fixture
def raw(backend):
    return backend[1]


def demo(k: int = 0, *, robot: str | None = "r1", task: str | None = "reach", **meta):
    q = np.linspace([0.0, 0.1 * (k % 7)], [0.5, -0.2 + 1e-7 * k], 30)
    return Demonstration(
        q,
        rate_hz=120.0,
        joint_names=("a", "b"),
        endpoint=(0.2, -0.1, 0.05 + 1e-7 * k),
        metadata={"k": k, "source": "contract", **meta},
        robot=robot,
        task=task,
    )


# --------------------------------------------------------------------------- basics


def test_add_get_roundtrip(target):
    with MovementDatabase(target) as db:
        d = demo(1, camera="x")
        ident = db.add(d)
        back = db.get(ident)
        assert back.id == ident
        np.testing.assert_array_equal(back.positions, d.positions)
        assert back.endpoint is not None
        np.testing.assert_array_equal(back.endpoint, d.endpoint)
        assert back.metadata == d.metadata
        assert (back.robot, back.task) == ("r1", "reach")
        assert back.content_hash == d.content_hash
        assert ident in db and 10**9 not in db
        with pytest.raises(DatabaseError, match="no demonstration with id"):
            db.get(ident + 1000)


def test_list_info_select_query(target):
    with MovementDatabase(target) as db:
        ids = db.add_many(
            [demo(1), demo(2, robot="r2"), demo(3, task=None), demo(4, robot=None, flag=True)]
        )
        assert len(ids) == 4 and len(db) == 4
        assert [s.id for s in db.list()] == ids
        assert [s.id for s in db.list(limit=2)] == ids[:2]
        assert db.select(robot="r1") == [ids[0], ids[2]]
        assert db.select(robot="r2") == [ids[1]]
        assert db.select(robot="") == [ids[3]]
        assert db.select(task="") == [ids[2]]
        assert db.ids(k=2) == [ids[1]]
        assert db.ids(k=2.0) == [ids[1]]
        assert db.ids(flag=True) == [ids[3]]
        assert db.ids(flag=1) == []
        assert db.ids(source="contract") == ids
        assert [d.id for d in db.query({"k": 3})] == [ids[2]]
        info = db.info()
        assert info.count == 4 and info.schema_version == SCHEMA_VERSION
        assert info.joint_sets == (("a", "b"),)
        assert info.n_with_endpoint == 4
        groups = {(g.robot, g.task): g.count for g in info.groups}
        assert groups == {
            ("r1", "reach"): 1,
            ("r2", "reach"): 1,
            ("r1", None): 1,
            (None, "reach"): 1,
        }
        assert next((g.robot, g.task) for g in info.groups) == (None, "reach")  # NULL first
        with pytest.raises(DatabaseError):
            db.ids(k=float("nan"))


def test_delete_and_ids_not_reused(target):
    with MovementDatabase(target) as db:
        ids = db.add_many([demo(k) for k in range(4)])
        db.delete(ids[1])
        assert db.ids() == [ids[0], ids[2], ids[3]]
        with pytest.raises(DatabaseError, match="nothing was deleted"):
            db.delete_many([ids[0], 10**6])
        assert len(db) == 3
        assert db.delete_many([ids[0], ids[2]]) == 2
        new = db.add(demo(99))
        assert new > ids[3]
        with pytest.raises(DatabaseError, match="no demonstration"):
            db.delete(ids[1])


def test_duplicates_skipped(target):
    with MovementDatabase(target) as db:
        first = db.add(demo(1))
        assert db.add(demo(1)) == first
        result = db.add_many([demo(2), demo(1), demo(2)])
        assert len(result) == 1 and result.skipped_duplicates == 2
        assert len(db) == 2
        forced = db.add_many([demo(1)], allow_duplicates=True)
        assert len(forced) == 1 and len(db) == 3


def test_updates_keep_checksums(target):
    with MovementDatabase(target) as db:
        ident = db.add(demo(1))
        db.set_camera_endpoint(ident, (0.1, 0.2, 0.3))
        assert db.update_metadata(ident, {"note": "ok"})["note"] == "ok"
        assert db.set_labels([ident], robot="r9", task=None) == 1
        back = db.get(ident)
        assert back.camera_endpoint is not None
        assert (back.robot, back.task, back.metadata["note"]) == ("r9", None, "ok")
        db.integrity_check()


def test_checksum_refuses_hand_edited_row(target, raw):
    with MovementDatabase(target) as db:
        ident = db.add(demo(1))
        other = db.add(demo(2))
    raw("UPDATE demonstrations SET endpoint_x = 0.25 WHERE id = %s", (ident,))
    with MovementDatabase(target) as db:
        with pytest.raises(DatabaseError, match=rf"id {ident}\).*checksum"):
            db.get(ident)
        assert db.get(other).id == other  # the other row is fine
        with pytest.raises(DatabaseError, match="checksum"):
            db.integrity_check()
        with pytest.raises(DatabaseError, match="checksum"):
            db.update_metadata(ident, {"x": 1})  # an update never seals damage


def test_schema_version_and_newer_refused(target, raw):
    with MovementDatabase(target) as db:
        assert db.schema_version == SCHEMA_VERSION
        db.upgrade()
    if is_database_url(target):
        raw("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    else:
        raw("PRAGMA user_version = 99")
    with pytest.raises(DatabaseError, match="newer than this gpdmp"):
        MovementDatabase.open(target)


def test_open_missing_and_readonly(target):
    with pytest.raises(DatabaseError, match=r"no (movement )?database"):
        MovementDatabase.open(target)
    with MovementDatabase(target) as db:
        ident = db.add(demo(1))
    with MovementDatabase.open(target, readonly=True) as db:
        assert db.readonly and db.get(ident).id == ident
        with pytest.raises(DatabaseError, match="read-only"):
            db.add(demo(2))
        with pytest.raises(DatabaseError, match="read-only"):
            db.delete(ident)
    with MovementDatabase.open(target) as db:
        assert len(db) == 1


def test_snapshot_is_stable_while_another_writer_adds(target):
    with MovementDatabase(target) as reader, MovementDatabase(target) as writer:
        writer.add(demo(0))
        with reader.snapshot():
            n = len(reader)
            writer.add(demo(1))  # committed by another connection
            assert len(reader) == n == len(reader.ids()) == len(reader.all())
            with pytest.raises(DatabaseError, match="inside snapshot"):
                reader.add(demo(2))
        assert len(reader) == n + 1


def test_factory_and_describe(target):
    with open_database(target) as db:
        db.add(demo(1))
        assert isinstance(db, MovementDatabase)
        assert PG_PASSWORD not in repr(db)
        assert PG_PASSWORD not in str(db.path)
        assert PG_PASSWORD not in describe_target(target)


# --------------------------------------------------------------------------- PostgreSQL errors


@pytest.mark.postgres
def test_pg_errors_are_clear_and_masked(pg_server):
    cases = [
        (pg_server.url(password="not-the-pw-123"), "authentication failed"),
        (pg_server.url("no_such_db"), "database does not exist"),
        (f"postgresql://gpdmp:{PG_PASSWORD}@127.0.0.1:{_closed_port()}/x", "refused"),
    ]
    for url, reason in cases:
        with pytest.raises(DatabaseError, match=reason) as err:
            MovementDatabase(url, timeout_s=3)
        assert PG_PASSWORD not in str(err.value) and "not-the-pw-123" not in str(err.value)
        assert "***" in str(err.value)


def _closed_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.postgres
def test_pg_not_ours(pg_server, pg_url):
    pg_server.admin("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)", "gpdmp_test")
    pg_server.admin("CREATE TABLE demonstrations (id INT)", "gpdmp_test")
    with pytest.raises(DatabaseError, match="not a gpdmp movement database"):
        MovementDatabase(pg_url)


# --------------------------------------------------------------------------- concurrency


def _writer(target: str, writer: int, n: int, start: mp.Event) -> None:  # type: ignore[valid-type]
    start.wait(60)
    with MovementDatabase(target, timeout_s=60) as db:
        for i in range(n):
            db.add(demo(writer * 100000 + i, robot=f"w{writer}"))


def _learner(target: str, stop: threading.Event, seen: list, problems: list) -> None:
    with MovementDatabase.open(target, readonly=True, timeout_s=60) as db:
        last = 0
        while not stop.is_set():
            with db.snapshot():
                n = len(db)
                ids = db.ids()
                summaries = db.list()
                tail = db.get_many(ids[-5:])
            if not (n == len(ids) == len(summaries) and [s.id for s in summaries] == ids):
                problems.append(f"inconsistent snapshot: {n}, {len(ids)}, {len(summaries)}")
            if n < last:
                problems.append(f"snapshot went back from {last} to {n}")
            if [d.id for d in tail] != ids[-5:]:
                problems.append("get_many disagrees with ids")
            last = n
            seen.append(n)
            time.sleep(0.2)


@pytest.mark.slow
def test_eight_writers_500_adds_with_a_learner(target):
    n_writers, n_each = 8, 500
    with MovementDatabase(target) as db:
        db.add(demo(-1))  # the schema exists before the writers start
        db.delete(db.ids()[0])
    ctx = mp.get_context("fork")
    start = ctx.Event()
    procs = [ctx.Process(target=_writer, args=(target, w, n_each, start)) for w in range(n_writers)]
    for p in procs:
        p.start()
    stop, seen, problems = threading.Event(), [], []
    learner = threading.Thread(target=_learner, args=(target, stop, seen, problems))
    learner.start()
    t0 = time.perf_counter()
    start.set()
    for p in procs:
        p.join(120)
    elapsed = time.perf_counter() - t0
    stop.set()
    learner.join(30)
    assert all(p.exitcode == 0 for p in procs), [p.exitcode for p in procs]
    with MovementDatabase.open(target, readonly=True) as db:
        demos = db.all()  # every row decoded and checksum-verified
        assert len(demos) == n_writers * n_each
        hashes = {d.content_hash for d in demos}
        assert len(hashes) == len(demos)
        assert {int(d.metadata["k"]) for d in demos} == {
            w * 100000 + i for w in range(n_writers) for i in range(n_each)
        }
    assert not problems, problems[:3]
    assert len(seen) >= 2 and seen[-1] <= n_writers * n_each
    print(
        f"\n{'postgresql' if is_database_url(target) else 'sqlite'}: {n_writers * n_each} adds in {elapsed:.1f} s "
        f"= {n_writers * n_each / elapsed:.0f} adds/s; learner took {len(seen)} snapshots"
    )


def test_concurrent_writers_of_the_same_demo_store_it_once(target):
    with MovementDatabase(target) as db:
        db.add(demo(-5))
    ctx = mp.get_context("fork")
    start = ctx.Event()

    def same(target: str) -> None:
        start.wait(30)
        with MovementDatabase(target, timeout_s=60) as db:
            for k in range(40):
                db.add(demo(k))

    procs = [ctx.Process(target=same, args=(target,)) for _ in range(4)]
    for p in procs:
        p.start()
    start.set()
    for p in procs:
        p.join(60)
    assert all(p.exitcode == 0 for p in procs)
    with MovementDatabase.open(target) as db:
        assert len(db) == 41


def _metadata_writer(target: str, ident: int, writer: int, n: int, start) -> None:
    start.wait(30)
    with MovementDatabase(target, timeout_s=60) as db:
        for i in range(n):
            db.update_metadata(ident, {f"w{writer}-{i}": i})


def test_concurrent_metadata_updates_lose_nothing(target):
    with MovementDatabase(target) as db:
        ident = db.add(demo(1))
    ctx = mp.get_context("fork")
    start = ctx.Event()
    procs = [
        ctx.Process(target=_metadata_writer, args=(target, ident, w, 25, start)) for w in range(4)
    ]
    for p in procs:
        p.start()
    start.set()
    for p in procs:
        p.join(60)
    assert all(p.exitcode == 0 for p in procs)
    with MovementDatabase.open(target) as db:
        meta = db.get(ident).metadata  # checksum verified
    assert {f"w{w}-{i}" for w in range(4) for i in range(25)} <= set(meta)


def _killed_writer(target: str, committed, inside, n: int) -> None:
    import gpdmp.learning.database.rows as database  # where _insert_demos finds _seal

    seal = database._seal
    sealed = [0]

    def seal_and_count(conn, ident):  # tells the parent when the batch is half-written
        seal(conn, ident)
        sealed[0] += 1
        if sealed[0] == n + 100:
            inside.set()
            time.sleep(60)  # killed here, inside the transaction

    database._seal = seal_and_count
    with MovementDatabase(target, timeout_s=60) as db:
        for i in range(n):
            db.add(demo(500000 + i))
            committed.value = i + 1
        # a big batch, killed while it is being written
        db.add_many(demo(600000 + i) for i in range(500))


def test_writer_killed_mid_transaction_loses_nothing_committed(target):
    with MovementDatabase(target) as db:
        db.add(demo(-7))
    ctx = mp.get_context("fork")
    committed, inside = ctx.Value("i", 0), ctx.Event()
    p = ctx.Process(target=_killed_writer, args=(target, committed, inside, 30))
    p.start()
    assert inside.wait(60), "the writer never got inside its batch"
    os.kill(p.pid, signal.SIGKILL)  # 100 of 500 rows of the batch written, not committed
    p.join(10)
    assert committed.value == 30
    with MovementDatabase.open(target) as db:
        demos = db.all()
        ks = sorted(int(d.metadata["k"]) for d in demos)
        # every committed add is there, nothing of the killed batch
        assert ks == [-7, *range(500000, 500030)], (len(ks), ks[-3:])
        db.integrity_check()
        db.add(demo(1))  # and the database still takes writes


@pytest.mark.postgres
def test_pg_server_restart_clear_errors_then_recovery(pg_server, pg_url):
    db = MovementDatabase(pg_url, timeout_s=3)
    try:
        db.add(demo(1))
        pg_server.stop("fast")
        try:
            for attempt in (lambda: db.add(demo(2)), lambda: len(db)):
                with pytest.raises(DatabaseError, match="cannot") as err:
                    attempt()
                assert PG_PASSWORD not in str(err.value)
                assert "postgresql://gpdmp:***@" in str(err.value)
        finally:
            pg_server.start()
        deadline = time.monotonic() + 20
        while True:  # the pool reconnects by itself
            try:
                ident = db.add(demo(3))
                break
            except DatabaseError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        assert [int(d.metadata["k"]) for d in db.all()] == [1, 3]
        assert db.get(ident).id == ident
    finally:
        db.close()


@pytest.mark.postgres
def test_pg_server_stopped_mid_transaction_writes_nothing(pg_server, pg_url, monkeypatch):
    import gpdmp.learning.database.rows as database  # where _insert_demos finds _seal

    seal = database._seal
    sealed = [0]

    def seal_then_stop(conn, ident):  # the server goes away after 50 rows of the batch
        seal(conn, ident)
        sealed[0] += 1
        if sealed[0] == 51:
            pg_server.stop("immediate")

    with MovementDatabase(pg_url, timeout_s=3) as db:
        db.add(demo(1))
        monkeypatch.setattr(database, "_seal", seal_then_stop)
        try:
            with pytest.raises(DatabaseError, match="nothing was written") as err:
                db.add_many(demo(1000 + i) for i in range(200))
            assert PG_PASSWORD not in str(err.value)
        finally:
            monkeypatch.setattr(database, "_seal", seal)
            pg_server.start()
    with MovementDatabase(pg_url, timeout_s=10) as db:
        assert [int(d.metadata["k"]) for d in db.all()] == [1]  # nothing of the batch


def test_without_postgresql_the_server_tests_are_skipped_with_the_reason(tmp_path):
    import subprocess
    import sys

    env = {**os.environ, "GPDMP_PG_BINDIR": str(tmp_path / "no-postgresql-here")}
    here = os.path.dirname(os.path.abspath(__file__))
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-n",
            "0",
            "-q",
            "-rs",
            "-p",
            "no:cacheprovider",
            f"{here}/test_database_contract.py",
            "-k",
            "test_add_get_roundtrip",
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout[-2000:]
    assert "1 passed, 1 skipped" in out.stdout, out.stdout[-2000:]
    assert "apt-get install postgresql" in out.stdout


@pytest.mark.postgres
def test_pg_older_schema_without_a_migration_step_is_refused_on_write(pg_server, pg_url):
    # PostgreSQL databases start at version 3; an older version has no migration step,
    # so the write that would migrate it is refused with nothing changed
    with MovementDatabase(pg_url) as db:
        ident = db.add(demo(1))
    pg_server.admin("UPDATE meta SET value = '2' WHERE key = 'schema_version'", "gpdmp_test")
    with MovementDatabase.open(pg_url) as db:
        assert db.schema_version == 2
        with pytest.raises(DatabaseError, match="no migration from schema version 2"):
            db.add(demo(2))
        assert db.ids() == [ident]
