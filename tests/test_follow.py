"""gpdmp.learning.follow: a skill that follows a growing database (SQLite and PostgreSQL)."""

from __future__ import annotations

import math
import os
import threading
import time

import numpy as np
import pytest
from test_skill import goal_postures, make_demos

from gpdmp.errors import SkillError
from gpdmp.learning.database import MovementDatabase
from gpdmp.learning.follow import (
    FollowSettings,
    follow_database,
    load_published,
    publish_skill,
)
from gpdmp.learning.skill import Skill


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def target(request, tmp_path):
    if request.param == "sqlite":
        return str(tmp_path / "demos.sqlite")
    return request.getfixturevalue("pg_url")


@pytest.fixture(scope="module")
def demos():
    return make_demos(goal_postures(4, 3, 3))  # 36 demonstrations


def test_follow_learns_every_demonstration_as_it_arrives(target, tmp_path, demos):
    out = tmp_path / "skill"
    with MovementDatabase(target) as db:
        db.add_many(demos[:6])

    published = []
    learned = threading.Semaphore(0)  # released once per published skill

    def writer() -> None:
        # each batch arrives after the previous one was learned and published, so the
        # follower sees every batch as its own update however slow the machine is
        with MovementDatabase(target) as db:
            for k in range(6, len(demos), 10):
                assert learned.acquire(timeout=60), "the follower published nothing"
                time.sleep(0.1)
                db.add_many(demos[k : k + 10])

    def on_publish(s, p) -> None:
        published.append((s.n_demos, p))
        learned.release()

    thread = threading.Thread(target=writer)
    thread.start()
    updates = follow_database(
        target,
        out,
        poll_s=0.05,
        timeout_s=60,
        stop=None,
        max_updates=4,
        keep=2,
        on_publish=on_publish,
    )
    thread.join()
    assert [u.n_demos for u in updates] == [6, 16, 26, 36]
    assert [u.added for u in updates] == [6, 10, 10, 10]
    assert updates[0].refit  # the first skill is fitted
    assert [n for n, _ in published] == [6, 16, 26, 36]
    assert os.path.islink(out)
    skill = load_published(out)
    with MovementDatabase.open(target) as db:
        assert sorted(skill.demo_ids) == db.ids()
    # the published skill reproduces a training target's goal
    q = demos[20].endpoint
    result = skill.query(q)
    np.testing.assert_allclose(result.goal, demos[20].positions[-1], atol=0.05)
    versions = sorted(p.name for p in (tmp_path / "skill.versions").iterdir())
    assert versions == ["skill-000003", "skill-000004"]  # keep=2
    print(
        "\nfollow latency (poll -> published), s: "
        + ", ".join(f"{u.latency_s:.2f}" for u in updates)
    )


def test_refit_threshold(tmp_path, demos):
    path = str(tmp_path / "d.sqlite")
    with MovementDatabase(path) as db:
        db.add_many(demos[:8])
        base = Skill.from_demonstrations(db.all())
    with MovementDatabase(path) as db:
        db.add_many(demos[8:30])
    never = follow_database(path, tmp_path / "a", skill=base, refit_drop=math.inf, max_updates=1)
    assert len(never) == 1 and not never[0].refit and never[0].n_demos == 30
    always = follow_database(path, tmp_path / "b", skill=base, refit_drop=0.0, max_updates=1)
    assert len(always) == 1
    # refitting only raises the likelihood at the new data
    assert always[0].lml_per_value >= never[0].lml_per_value - 1e-9
    assert always[0].refit == (
        never[0].lml_per_value
        < base.gp.log_marginal_likelihood() / (base.gp.n_train * base.gp.n_outputs)
    )


def test_stop_file_and_timeout(tmp_path, demos):
    path = str(tmp_path / "d.sqlite")
    with MovementDatabase(path) as db:
        db.add_many(demos[:4])
    stop = tmp_path / "STOP"
    threading.Timer(0.5, stop.touch).start()
    t0 = time.monotonic()
    updates = follow_database(path, tmp_path / "s", poll_s=0.05, stop_file=stop, timeout_s=30)
    assert time.monotonic() - t0 < 20
    assert len(updates) == 1  # published once, then idle until the stop file
    with pytest.raises(SkillError, match="poll_s"):
        follow_database(path, tmp_path / "s", poll_s=0)
    with pytest.raises(SkillError, match="poll_s"):
        FollowSettings(poll_s=math.inf)
    with pytest.raises(TypeError, match="not both"):
        follow_database(path, tmp_path / "s", settings=FollowSettings(), poll_s=0.05)


def test_publish_is_atomic_for_readers(tmp_path, demos):
    skill = Skill.from_demonstrations(demos[:6])
    out = tmp_path / "pub"
    publish_skill(skill, out, 1)
    errors, loads = [], [0]
    done = threading.Event()

    def reader() -> None:
        while not done.is_set():
            try:
                load_published(out)
                loads[0] += 1
            except Exception as exc:  # any failure is a torn publication
                errors.append(repr(exc))

    t = threading.Thread(target=reader)
    t.start()
    for v in range(2, 12):
        publish_skill(skill, out, v, keep=3)
    done.set()
    t.join()
    assert not errors, errors[:3]
    assert loads[0] > 0
    assert len(list((tmp_path / "pub.versions").iterdir())) == 3
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x").write_text("x")
    with pytest.raises(SkillError, match="not a saved gpdmp skill"):
        publish_skill(skill, tmp_path / "junk", 1)


@pytest.mark.postgres
def test_follow_survives_a_server_restart(pg_server, pg_url, tmp_path, demos):
    with MovementDatabase(pg_url) as db:
        db.add_many(demos[:5])
    events: list[str] = []
    result: list = []
    stop = threading.Event()
    with MovementDatabase.open(pg_url, readonly=True, timeout_s=2) as follower_db:

        def follow() -> None:
            result.extend(
                follow_database(
                    follower_db,
                    tmp_path / "s",
                    poll_s=0.1,
                    max_updates=2,
                    stop=stop,
                    timeout_s=90,
                    on_event=events.append,
                )
            )

        thread = threading.Thread(target=follow)
        thread.start()
        deadline = time.monotonic() + 30
        while not os.path.islink(tmp_path / "s") and time.monotonic() < deadline:
            time.sleep(0.05)
        pg_server.stop("fast")
        deadline = time.monotonic() + 30  # the server stays down until a poll has failed
        while not any("poll failed" in e for e in events) and time.monotonic() < deadline:
            time.sleep(0.1)
        pg_server.start()
        with MovementDatabase(pg_url, timeout_s=10) as db:
            db.add_many(demos[5:12])
        thread.join(90)
        stop.set()
    assert [u.n_demos for u in result] == [5, 12]
    assert any("poll failed" in e for e in events), events
    assert all("s3cret" not in e for e in events)
    assert load_published(tmp_path / "s").n_demos == 12
