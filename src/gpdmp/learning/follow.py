"""Learning that follows the database: keep a skill current while demonstrations arrive.

:func:`follow_database` polls a movement database (a SQLite file or a shared
``postgresql://`` server that many robots write to) for new demonstration ids,
adds them to the skill incrementally (:meth:`gpdmp.learning.skill.Skill.add_many`: the
GP's Cholesky factors are extended in O(n^2), the hyperparameters kept), refits
the hyperparameters (O(n^3)) only when the log marginal likelihood per training
value has dropped by more than ``refit_drop`` nats since the last fit, and
publishes every new skill atomically:

* each version is saved whole into ``OUT.versions/skill-NNNNNN`` (by
  :meth:`Skill.save`, itself written under a temporary name and renamed);
* then ``OUT`` - a symbolic link - is switched to it with one ``rename``
  (``os.replace`` of a fresh link), so a reader opening ``OUT`` always finds a
  complete skill, the previous or the new one, never a mix or nothing;
* :func:`load_published` resolves the link once and loads that version, so a
  switch during the load cannot mix two versions (the last ``keep`` versions
  stay on disk);
* ``on_publish(skill, path)`` hands each new skill (an object the follower never
  changes again) to, e.g., :meth:`gpdmp.reach.controller.ReachController.swap_skill`, which
  takes it at its next tick boundary.

Every poll reads in one snapshot (``REPEATABLE READ`` on PostgreSQL, a read
transaction on SQLite), so the follower never sees half of another writer's
batch. A database error (the server restarting) is reported through
``on_event`` and retried at the next poll; the follower ends after
``max_updates`` publications, when ``stop_file`` exists, when ``stop`` (a
:class:`threading.Event`) is set, or on Ctrl-C (SIGINT).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gpdmp.errors import DatabaseError, SkillError

__all__ = ["FollowSettings", "FollowUpdate", "follow_database", "load_published", "publish_skill"]

#: default refit threshold: nats per training value (see :func:`follow_database`)
DEFAULT_REFIT_DROP = 0.05


@dataclass(frozen=True)
class FollowUpdate:
    """One published skill version.

    Attributes
    ----------
    version : int
        1, 2, ... in publication order.
    n_demos : int
        Demonstrations the skill holds.
    added : int
        Demonstrations new in this version.
    skipped : int
        New demonstrations not learned (other joints than the skill's).
    refit : bool
        Whether the hyperparameters were (re)fitted for this version.
    lml_per_value : float
        Log marginal likelihood per training value (nats) after this update.
    path : Path
        The version's folder (``OUT.versions/skill-NNNNNN``).
    latency_s : float
        Seconds from the poll that saw the new ids to the switched link.
    """

    version: int
    n_demos: int
    added: int
    skipped: int
    refit: bool
    lml_per_value: float
    path: Path
    latency_s: float


def _lml_per_value(skill: Any) -> float:
    gp = skill.gp
    n = int(gp.n_train) * int(gp.n_outputs)
    return float(gp.log_marginal_likelihood()) / max(n, 1)


def _versions_dir(out: Path) -> Path:
    return out.parent / f"{out.name}.versions"


def publish_skill(skill: Any, out: str | os.PathLike[str], version: int, *, keep: int = 3) -> Path:
    """Save ``skill`` as version ``version`` and switch the link ``out`` to it atomically.

    Returns the version's folder. ``out`` must be a symbolic link made by an
    earlier call, absent, or (the first time) a saved skill folder, which is
    moved into the versions folder as version 0. Older versions beyond the last
    ``keep`` are removed.
    """
    out = Path(out)
    versions = _versions_dir(out)
    versions.mkdir(parents=True, exist_ok=True)
    if out.exists() and not out.is_symlink():
        if not (out / "skill.json").is_file():
            raise SkillError(f"{str(out)!r} exists and is not a saved gpdmp skill or its link")
        os.replace(out, versions / "skill-000000")  # the skill learned before following
        os.symlink(os.path.join(versions.name, "skill-000000"), out)
    target = versions / f"skill-{version:06d}"
    skill.save(target)
    link = out.parent / f".{out.name}.link-{os.getpid()}-{version}"
    with contextlib.suppress(FileNotFoundError):
        os.unlink(link)
    os.symlink(os.path.join(versions.name, target.name), link)  # relative: the folder can move
    os.replace(link, out)  # the atomic switch
    old = sorted(p for p in versions.iterdir() if p.name.startswith("skill-"))
    for p in old[: max(0, len(old) - max(1, keep))]:
        if p != target:
            shutil.rmtree(p, ignore_errors=True)
    return target


def load_published(out: str | os.PathLike[str], **kwargs: Any) -> Any:
    """Load the skill a follower published at ``out`` (resolving the link once)."""
    from gpdmp.learning.skill import Skill

    return Skill.load(os.path.realpath(out), **kwargs)


@dataclass(frozen=True)
class FollowSettings:
    """What :func:`follow_database` follows, how often, and when it stops.

    The fields are the keywords of :func:`follow_database` of the same names.
    """

    task: str | None = None
    robot: str | None = None
    poll_s: float = 1.0
    refit_drop: float = DEFAULT_REFIT_DROP
    max_updates: int | None = None
    stop_file: str | os.PathLike[str] | None = None
    stop: threading.Event | None = None
    keep: int = 3
    timeout_s: float | None = None

    def __post_init__(self) -> None:
        poll_s, refit_drop, max_updates = self.poll_s, self.refit_drop, self.max_updates
        if not (isinstance(poll_s, int | float) and 0 < poll_s < math.inf):
            raise SkillError(f"poll_s must be a positive number of seconds, got {poll_s!r}")
        if not (isinstance(refit_drop, int | float) and refit_drop >= 0):
            raise SkillError(f"refit_drop must be >= 0 nats, got {refit_drop!r}")
        if max_updates is not None and (isinstance(max_updates, bool) or int(max_updates) < 1):
            raise SkillError(f"max_updates must be a positive integer, got {max_updates!r}")


class _Follower:
    """The state of one :func:`follow_database` run: the skill, the ids learned, the updates."""

    def __init__(
        self,
        database: Any,
        out: Path,
        skill: Any | None,
        settings: FollowSettings,
        hooks: tuple[Mapping[str, Any], Callable[[str], None], Callable[[Any, Path], None] | None],
    ) -> None:
        self.database = database
        self.out = out
        self.skill = skill
        self.settings = settings
        self.learn, self.say, self.on_publish = hooks
        self.updates: list[FollowUpdate] = []
        self.known: set[int] = (
            set() if skill is None else {i for i in skill.demo_ids if i is not None}
        )
        self.baseline = None if skill is None else _lml_per_value(skill)
        self.version = 0
        self.started = time.monotonic()

    def should_stop(self) -> bool:
        cfg = self.settings
        if cfg.stop is not None and cfg.stop.is_set():
            return True
        if cfg.stop_file is not None and os.path.exists(cfg.stop_file):
            return True
        if cfg.timeout_s is not None and time.monotonic() - self.started > cfg.timeout_s:
            return True
        return cfg.max_updates is not None and len(self.updates) >= int(cfg.max_updates)

    def poll(self) -> list[Any] | None:
        """The new demonstrations, read in one snapshot (None after a database error)."""
        cfg = self.settings
        try:
            with self.database.snapshot():
                ids = self.database.select(robot=cfg.robot, task=cfg.task)
                new = [i for i in ids if i not in self.known]
                return self.database.get_many(new) if new else []
        except DatabaseError as exc:
            self.say(f"poll failed, retrying in {cfg.poll_s:g} s: {exc}")
            return None

    def learn_from(self, demos: list[Any]) -> tuple[Any, list[Any], int, bool] | None:
        """(next skill, demonstrations learned, skipped, refit), None to wait for more."""
        from gpdmp.learning.skill import Skill

        skill = self.skill
        if skill is None:
            if len(demos) + len(self.known) < 2:
                return None
            return Skill.from_demonstrations(demos, **dict(self.learn)), demos, 0, True
        names = tuple(skill.joint_names)
        learned = [d for d in demos if tuple(d.joint_names) == names]
        skipped = len(demos) - len(learned)
        if skipped:
            self.say(f"skipped {skipped} new demonstrations of other joints than {names}")
        next_skill = skill.copy()
        refit = False
        if learned:
            next_skill.add_many(learned)
            assert self.baseline is not None
            if self.baseline - _lml_per_value(next_skill) > self.settings.refit_drop:
                next_skill.refit()
                refit = True
        return next_skill, learned, skipped, refit

    def publish(
        self, skill: Any, learned: list[Any], skipped: int, refit: bool, t_poll: float
    ) -> None:
        """Publish a new version and record its update."""
        self.skill = skill
        lml = _lml_per_value(skill)
        if refit:
            self.baseline = lml
        self.version += 1
        path = publish_skill(skill, self.out, self.version, keep=self.settings.keep)
        self.updates.append(
            FollowUpdate(
                self.version,
                skill.n_demos,
                len(learned),
                skipped,
                refit,
                lml,
                path,
                time.monotonic() - t_poll,
            )
        )
        if self.on_publish is not None:
            self.on_publish(skill, path)

    def run(self) -> None:
        poll_s = self.settings.poll_s
        while not self.should_stop():
            t_poll = time.monotonic()
            demos = self.poll()
            if demos:
                step = self.learn_from(demos)
                if step is None:
                    _sleep(poll_s, self.should_stop)
                    continue
                next_skill, learned, skipped, refit = step
                self.known.update(d.id for d in demos)
                if learned:
                    self.publish(next_skill, learned, skipped, refit, t_poll)
                    continue  # poll again at once: more may have arrived meanwhile
            _sleep(poll_s, self.should_stop)


def follow_database(
    db: Any,
    out: str | os.PathLike[str],
    *,
    skill: Any | None = None,
    learn: Mapping[str, Any] | None = None,
    on_publish: Callable[[Any, Path], None] | None = None,
    on_event: Callable[[str], None] | None = None,
    settings: FollowSettings | None = None,
    **keywords: Any,
) -> list[FollowUpdate]:
    """Keep a skill current while demonstrations arrive in ``db``; return the updates.

    Parameters
    ----------
    db
        An open :class:`~gpdmp.learning.database.MovementDatabase`, or its path / URL
        (opened read-only here).
    out
        Where the current skill is published: a symbolic link to the newest
        version in ``OUT.versions/`` (see the module notes). ``gpdmp query
        --skill OUT`` and :func:`load_published` read it.
    skill
        The skill to start from (its ``demo_ids`` are taken as already learned);
        ``None``: learn one from the first poll with at least 2 demonstrations.
    learn
        Keyword arguments of :meth:`Skill.from_demonstrations` for that first
        skill (``query``, ``n_basis``, ``hyperparameters``, ``robot``, ...).
    on_publish
        Called with each published skill and its folder.
    on_event
        Called with one-line messages (a failed poll, skipped demonstrations).
    settings
        The keywords below as one :class:`FollowSettings` (not together with them).
    task, robot
        Follow only these demonstrations (as :meth:`MovementDatabase.select`).
    poll_s
        Seconds between polls (> 0).
    refit_drop
        Refit the hyperparameters when the log marginal likelihood per training
        value (nats, at the kept hyperparameters) is more than this below its
        value just after the last fit; ``math.inf`` never refits, ``0`` refits
        whenever it drops. Default 0.05 nats.
    max_updates
        Stop after this many publications (``None``: no limit).
    stop_file
        Stop when this file exists (checked every poll).
    stop
        Stop when this event is set.
    keep
        Versions kept on disk (>= 1).
    timeout_s
        Stop after this many seconds (``None``: no limit).

    Returns
    -------
    list of FollowUpdate
        One per publication, in order.

    Raises
    ------
    SkillError
        A new demonstration cannot be learned (bad data), or ``out`` is in the way.
    DatabaseError
        The database cannot be opened at all.
    """
    from gpdmp.learning.database import MovementDatabase

    if settings is not None and keywords:
        raise TypeError("give follow_database either settings= or its keywords, not both")
    cfg = FollowSettings(**keywords) if settings is None else settings
    say = on_event or (lambda _msg: None)
    owned = not hasattr(db, "snapshot")
    database = MovementDatabase.open(db, readonly=True) if owned else db
    follower = _Follower(database, Path(out), skill, cfg, (learn or {}, say, on_publish))
    try:
        follower.run()
    except KeyboardInterrupt:  # Ctrl-C ends following cleanly; the last skill stays published
        say("interrupted")
    finally:
        if owned:
            database.close()
    return follower.updates


def _sleep(seconds: float, should_stop: Callable[[], bool]) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end and not should_stop():
        time.sleep(min(0.05, max(0.0, end - time.monotonic())))
