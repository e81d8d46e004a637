"""Progress on stderr (a terminal only, not with ``--quiet``) and the verbs' one-line summaries."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import click

from gpdmp.apps.cli.errors import _one_line

_QUIET_KEY = "gpdmp.quiet"
"""``ctx.meta`` key set by ``--quiet`` (before or after the verb)."""
_STARTED_KEY = "gpdmp.started"
"""``ctx.meta`` key of the start time (``time.perf_counter``) of the summary's elapsed seconds."""


def _stderr_is_terminal() -> bool:
    """Whether stderr is a terminal (progress is shown only there)."""
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def _progress_wanted() -> bool:
    """Progress is shown on a terminal's stderr unless ``--quiet`` was given."""
    ctx = click.get_current_context(silent=True)
    if ctx is not None and ctx.meta.get(_QUIET_KEY):
        return False
    return _stderr_is_terminal()


class _Progress:
    """Rich progress on stderr, one line per stage; every call does nothing when not shown."""

    def __init__(self, bar: Any | None) -> None:
        self._bar = bar
        self._tasks: dict[str, Any] = {}

    @property
    def shown(self) -> bool:
        return self._bar is not None

    def update(self, stage: str, done: float = 0, total: float | None = None) -> None:
        """Stage ``stage``: ``done`` of ``total`` (None: a spinner without a count)."""
        if self._bar is None:
            return
        if stage not in self._tasks:
            self._tasks[stage] = self._bar.add_task(stage, total=total)
        self._bar.update(self._tasks[stage], completed=done, total=total)

    def counter(self, stage: str) -> Callable[[int, int], None]:
        """A ``progress(done, total)`` callback for the library's long loops."""
        return lambda done, total: self.update(stage, done, total)

    def finish(self, stage: str) -> None:
        """Mark ``stage`` complete (its spinner stops)."""
        if self._bar is not None and stage in self._tasks:
            task = self._tasks[stage]
            total = self._bar.tasks[task].total if task < len(self._bar.tasks) else None
            self._bar.update(task, total=total or 1, completed=total or 1)


@contextmanager
def _progress() -> Iterator[_Progress]:
    """Progress on stderr while the block runs (transient); nothing when quiet or not a terminal."""
    if not _progress_wanted():
        yield _Progress(None)
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
    )

    console = Console(file=sys.stderr, force_terminal=True)
    with Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=True,
    ) as bar:
        yield _Progress(bar)


@contextmanager
def _step(stage: str) -> Iterator[_Progress]:
    """One step without a count (a spinner with the elapsed time)."""
    with _progress() as bar:
        bar.update(stage)
        yield bar


def _elapsed_s() -> float:
    import time

    ctx = click.get_current_context(silent=True)
    started = None if ctx is None else ctx.meta.get(_STARTED_KEY)
    return 0.0 if started is None else time.perf_counter() - float(started)


def _summary(verb: str, text: str) -> None:
    """The final one-line summary of a verb: ``VERB: TEXT (N.N s)``."""
    click.echo(_one_line(f"{verb}: {text} ({_elapsed_s():.1f} s)"))


def _echo_block(text: str, err: bool = False) -> None:
    """Echo a multi-line text without its leading blank lines (no output starts blank)."""
    lines = text.rstrip().splitlines()
    while lines and not lines[0].strip():
        lines.pop(0)
    if lines:
        click.echo("\n".join(lines), err=err)


@contextmanager
def _import_progress(
    wanted: bool,
) -> Iterator[Callable[[str, int, int | None, float], None] | None]:
    """A rich progress bar on stderr while importing; none when stderr is not a terminal."""
    if not wanted or not _stderr_is_terminal():
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.fields[done]} demonstrations"),
        TimeElapsedColumn(),
        console=Console(file=sys.stderr, force_terminal=True),
        transient=True,
    ) as bar:
        tasks: dict[str, Any] = {}

        def update(phase: str, done: int, total: int | None, fraction: float) -> None:
            if phase not in tasks:
                tasks[phase] = bar.add_task(phase, total=1.0, done=0)
            value = done / total if total else fraction
            bar.update(tasks[phase], completed=value, done=done)

        yield update
