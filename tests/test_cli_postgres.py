"""The command line against a PostgreSQL server: teach, learn (--follow), query, db copy."""

from __future__ import annotations

import json
import threading
import time

import pytest
from click.testing import CliRunner
from conftest import PG_PASSWORD

from gpdmp.apps.cli import main
from gpdmp.learning.database import MovementDatabase
from gpdmp.learning.follow import load_published

pytestmark = [pytest.mark.postgres, pytest.mark.slow]


def _run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def _ok(*args) -> str:
    res = _run(*args)
    assert res.exit_code == 0, res.output
    assert PG_PASSWORD not in res.output
    return res.output


@pytest.fixture(scope="module")
def taught(pg_server, tmp_path_factory):
    """``gpdmp teach --db postgresql://...``: the paper's set on the server."""
    pg_server.reset()
    url = pg_server.url()
    out = _ok("teach", "--db", url)
    assert "stored" in out and "postgresql://gpdmp:***@" in out
    return url, tmp_path_factory.mktemp("pgcli")


def test_teach_learn_query_against_the_server(taught):
    url, tmp = taught
    with MovementDatabase.open(url, readonly=True) as db:
        n = len(db)
    assert n > 100
    info = _ok("db", "info", "--db", url)
    assert f"{n}" in info
    skill = tmp / "skill"
    out = _ok("learn", "--db", url, "--out", skill)
    assert f"learned {n} demonstrations" in out
    res = _ok("query", "--skill", skill, "--target", "0.15", "-0.12", "0.20", "--json")
    assert json.loads(res)["inside_workspace"] is True
    # and the simulated robot reaches with it (oracle vision: no camera model needed)
    res = _ok("reach", "--skill", skill, "--target", "0.15", "-0.12", "0.20", "--camera", "oracle")
    assert "outcome: done" in res
    hand_mm = float(res.split("final hand error:")[1].split("mm")[0])
    assert hand_mm < 20.0
    # teaching again without --append is refused, naming the masked URL
    res = _run("teach", "--db", url)
    assert res.exit_code == 2 and "--append" in res.output and PG_PASSWORD not in res.output


def test_db_copy_both_ways(taught):
    url, tmp = taught
    lite = tmp / "copy.sqlite"
    out = _ok("db", "copy", "--from", url, "--to", lite)
    assert "copied" in out
    with MovementDatabase.open(url) as a, MovementDatabase.open(lite) as b:
        da, db_ = a.all(), b.all()
        assert [d.content_hash for d in da] == [d.content_hash for d in db_]
        assert [(d.robot, d.task, d.metadata) for d in da] == [
            (d.robot, d.task, d.metadata) for d in db_
        ]
    # back into an empty server database, then again: nothing new
    back = url.rsplit("/", 1)[0] + "/gpdmp_copy"
    import psycopg

    with psycopg.connect(url, autocommit=True) as conn:
        conn.execute("DROP DATABASE IF EXISTS gpdmp_copy")
        conn.execute("CREATE DATABASE gpdmp_copy")
    _ok("db", "copy", "--from", lite, "--to", back)
    again = _ok("db", "copy", "--from", lite, "--to", back)
    assert f"copied 0 of {len(da)}" in again and "skipped" in again
    with MovementDatabase.open(back) as c:
        assert [d.content_hash for d in c.all()] == [d.content_hash for d in da]
    res = _run("db", "copy", "--from", url, "--to", url)
    assert res.exit_code == 2 and "same database" in res.output


def test_connection_errors_are_one_line_without_the_password(pg_server, tmp_path):
    for url, reason in (
        (pg_server.url(password="wrong-pw-xyz"), "authentication failed"),
        (pg_server.url("missing_db"), "does not exist"),
    ):
        res = _run("learn", "--db", url, "--out", tmp_path / "s")
        assert res.exit_code == 2, res.output
        assert reason in res.output and "Traceback" not in res.output
        assert "wrong-pw-xyz" not in res.output and PG_PASSWORD not in res.output


def test_learn_follow_picks_up_new_demonstrations(pg_server, tmp_path):
    from test_skill import goal_postures, make_demos

    pg_server.reset()
    url = pg_server.url()
    demos = make_demos(goal_postures(4, 3, 3))
    with MovementDatabase(url) as db:
        db.add_many(demos[:10])

    def writer() -> None:
        time.sleep(1.0)
        with MovementDatabase(url) as db:
            db.add_many(demos[10:20])
            time.sleep(0.5)
            db.add_many(demos[20:])

    thread = threading.Thread(target=writer)
    thread.start()
    out = tmp_path / "skill"
    res = _ok("learn", "--db", url, "--out", out, "--follow", "--poll", "0.1", "--max-updates", "2")
    thread.join()
    assert "following postgresql://gpdmp:***@" in res
    assert "stopped after 2 updates" in res
    skill = load_published(out)
    assert skill.n_demos == len(demos)
    # gpdmp query reads the published link
    _ok("query", "--skill", out, "--target", *map(str, demos[5].endpoint))
