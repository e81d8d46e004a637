"""The ``gpdmp`` command line.

Every verb has ``--help``. An error never shows a traceback: a user error (bad
argument, bad file, impossible request) prints one line ``error: ...`` on stderr
and exits with code 2; an unexpected exception prints one line ``error: internal
error: ...`` with exit code 2 too. ``gpdmp --debug VERB ...`` (or the
environment variable ``GPDMP_DEBUG=1``) prints the full traceback before that
line. Ctrl-C prints ``interrupted`` and exits with 130; a closed pipe
(``gpdmp db list ... | head``) ends the command quietly with 141.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

# Before numpy is imported: gpdmp's linear algebra is made of many small
# problems, for which one BLAS thread is fastest (and several are much slower
# on a busy machine). The user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import click

from gpdmp import __version__
from gpdmp.errors import GpdmpError

USER_ERROR_EXIT_CODE = 2
"""Exit code of every error (user error or internal error)."""
INTERRUPTED_EXIT_CODE = 130
"""Exit code after Ctrl-C (128 + SIGINT, the shell convention)."""
BROKEN_PIPE_EXIT_CODE = 141
"""Exit code when the reader of stdout went away (128 + SIGPIPE, the shell convention)."""
DEBUG_ENV = "GPDMP_DEBUG"
"""Environment variable that turns on ``--debug`` (``1``, ``true``, ``yes`` or ``on``)."""
MAX_MESSAGE_CHARS = 400
"""An error line longer than this is cut (a message is one readable line)."""
MAX_TARGET_M = 100.0
"""Largest magnitude of a ``--target`` component, metres (far beyond any arm's reach)."""

_REPORT_HINT = (
    "please report it at the project's issue tracker; "
    f"run with --debug or {DEBUG_ENV}=1 for the traceback"
)


def _one_line(message: str) -> str:
    """The first line of ``message``, cut to :data:`MAX_MESSAGE_CHARS`."""
    lines = message.strip().splitlines()
    line = lines[0].strip() if lines else ""
    if len(line) > MAX_MESSAGE_CHARS:
        line = line[: MAX_MESSAGE_CHARS - 3] + "..."
    return line


class UserError(click.ClickException):
    """A user error: one line on stderr, exit code 2."""

    exit_code = USER_ERROR_EXIT_CODE

    def __init__(self, message: str) -> None:
        super().__init__(_one_line(message))

    def show(self, file: Any = None) -> None:
        try:
            click.echo(f"error: {self.format_message()}", err=True, file=file)
        except OSError:  # stderr itself is gone: nothing left to tell
            pass


class Interrupted(UserError):
    """Ctrl-C: one line ``interrupted`` on stderr, exit code 130."""

    exit_code = INTERRUPTED_EXIT_CODE

    def __init__(self) -> None:
        super().__init__("interrupted")

    def show(self, file: Any = None) -> None:
        try:
            click.echo("interrupted", err=True, file=file)
        except OSError:
            pass


# `gpdmp` / `gpdmp db` without arguments show the help (click >= 8.2 raises this)
_SHOWS_HELP: tuple[type[BaseException], ...] = tuple(
    c for c in (getattr(click.exceptions, "NoArgsIsHelpError", None),) if c is not None
)


def _usage_error(exc: click.UsageError) -> UserError:
    """Click's usage error (4 lines: usage, hint, blank, error) as one line."""
    message = " ".join(exc.format_message().split())
    hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
    return UserError(f"{message}{hint}")


def debug_requested(ctx: click.Context | None = None) -> bool:
    """Whether ``--debug`` was given (on ``ctx``'s root) or ``GPDMP_DEBUG`` is set to a true value."""
    if os.environ.get(DEBUG_ENV, "").strip().lower() in ("1", "true", "yes", "on"):
        return True
    if ctx is not None:
        return bool(ctx.find_root().params.get("debug", False))
    return False


def _quiet_broken_pipe() -> NoReturn:
    """The reader of stdout went away (``| head``): end quietly, as a pipeline expects.

    The Python documentation's recipe: stdout is pointed at the null device so
    that the interpreter's final flush does not fail a second time.
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # not a real file (tests), already closed
        pass
    raise click.exceptions.Exit(BROKEN_PIPE_EXIT_CODE)


def _as_click_exception(exc: BaseException, ctx: click.Context | None) -> BaseException:
    """The exception to raise instead of ``exc``: one line on stderr and the right exit code.

    Click's own exceptions (help, exit, usage errors already converted) pass
    unchanged; ``SystemExit`` too (a verb's own exit code).
    """
    if isinstance(exc, click.UsageError):
        return exc if isinstance(exc, _SHOWS_HELP) else _usage_error(exc)
    if isinstance(exc, click.ClickException | click.exceptions.Exit | click.Abort | SystemExit):
        return exc
    if isinstance(exc, BrokenPipeError):
        _quiet_broken_pipe()
    if isinstance(exc, KeyboardInterrupt):
        return Interrupted()
    if not isinstance(exc, Exception):  # GeneratorExit and other interpreter signals
        return exc
    if debug_requested(ctx):
        import traceback

        try:
            traceback.print_exception(exc, file=sys.stderr)
        except OSError:
            pass
    detail = _one_line(str(exc))
    if isinstance(exc, GpdmpError | OSError):
        return UserError(detail or type(exc).__name__)
    if isinstance(exc, MemoryError):
        what = f" ({detail})" if detail else ""
        return UserError(f"out of memory{what}: the request needs more memory than is available")
    if isinstance(exc, RecursionError):
        return UserError(f"the input is nested too deeply ({type(exc).__name__}: {detail})")
    what = f"{type(exc).__name__}: {detail}" if detail else type(exc).__name__
    return UserError(f"internal error: {what} ({_REPORT_HINT})")


class _Group(click.Group):
    """A click group that turns every exception into one line on stderr and an exit code.

    Usage errors of the group's own options come from :meth:`make_context`, those
    of a sub-command (and unknown verbs) and every error of a verb from
    :meth:`invoke`: see :func:`_as_click_exception`.
    """

    def make_context(
        self,
        info_name: str | None,
        args: list[str],
        parent: click.Context | None = None,
        **extra: Any,
    ) -> click.Context:
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except BaseException as exc:
            new = _as_click_exception(exc, parent)
            if new is exc:
                raise
            raise new from exc

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The verbs, each with its one-line description (never cut)."""
        rows = []
        for name in self.list_commands(ctx):
            cmd = self.get_command(ctx, name)
            if cmd is None or cmd.hidden:
                continue
            rows.append((name, _SHORT_HELP.get(name) or cmd.get_short_help_str(limit=10_000)))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except BaseException as exc:
            new = _as_click_exception(exc, ctx)
            if new is exc:
                raise
            raise new from exc


def _parent_folder(p: Path) -> Path:
    return p.parent if str(p.parent) else Path(".")


def _check_writable_folder(folder: Path, option: str, path: str) -> None:
    """Prove ``folder`` writable by creating (and removing) a temporary file in it."""
    import tempfile

    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise UserError(
            f"{option} {path!r}: cannot write in the folder {str(folder)!r} ({exc.strerror or exc})"
        ) from None


def _check_output_folder(path: str, option: str) -> Path:
    """Check an output folder before any long computation; create nothing.

    The folder may exist (then it must be a writable folder) or not (then its
    parent folder must exist and be writable: parent folders are never created).
    Create it with :func:`_created_folder` when the results are ready.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise UserError(
            f"{option} {path!r} exists and is not a folder (an output folder is needed)"
        )
    if out.is_dir():
        _check_writable_folder(out, option, path)
        return out
    parent = _parent_folder(out)
    if not parent.is_dir():
        raise UserError(
            f"{option} {path!r}: cannot create the output folder: "
            f"the folder {str(parent)!r} does not exist"
        )
    _check_writable_folder(parent, option, path)
    return out


@contextmanager
def _created_folder(out: Path, create: bool = True) -> Iterator[Path]:
    """Create the output folder ``out`` (not its parents); remove it again on error if empty.

    With ``create=False`` the code inside creates it; it is still removed on error
    if it did not exist before and is empty.
    """
    created = not out.exists()
    if create:
        out.mkdir(exist_ok=True)
    try:
        yield out
    except BaseException:
        if created:
            try:
                out.rmdir()  # only if empty: complete files written so far stay
            except OSError:
                pass
        raise


def _check_output_file(path: str, option: str, suffixes: tuple[str, ...] | None = None) -> None:
    """Check an output file's suffix and folder, before any long computation; create nothing."""
    p = Path(path)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise UserError(f"{option} must end in {' or '.join(suffixes)}, got {path!r}")
    if p.is_dir():
        raise UserError(f"{option} {path!r} is a folder, expected a file name")
    if p.exists() and not p.is_file():
        raise UserError(f"{option} {path!r} exists and is not a regular file")
    parent = _parent_folder(p)
    if not parent.is_dir():
        raise UserError(f"{option} {path!r}: the folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"{option} {path!r}: the folder {str(parent)!r} is not writable")


def _is_url(target: Any) -> bool:
    from gpdmp.learning.database import is_database_url

    return is_database_url(target)


@contextmanager
def _new_database(path: str) -> Iterator[None]:
    """Remove the database file (and SQLite's side files) on error if it did not exist before."""
    created = not _is_url(path) and not os.path.lexists(path)
    try:
        yield
    except BaseException:
        if created:
            for suffix in ("", "-journal", "-wal", "-shm"):
                try:
                    os.unlink(path + suffix)
                except OSError:
                    pass
        raise


def _same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two path spellings name one file (resolved paths, or the same inode)."""
    pa, pb = Path(a), Path(b)
    try:
        if pa.resolve() == pb.resolve():
            return True
        return pa.exists() and pb.exists() and os.path.samefile(pa, pb)
    except OSError:
        return False


class _BoundedFloat(click.ParamType):
    """A finite float in ``[lo, hi]`` (``(lo, hi]`` when ``lo_open``); numbers shown with %g."""

    name = "float"

    def __init__(
        self, lo: float, hi: float, *, lo_open: bool = False, unit: str = "", hint: str = ""
    ) -> None:
        self.lo, self.hi, self.lo_open, self.unit, self.hint = lo, hi, lo_open, unit, hint

    def _interval(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]{unit}"

    def get_metavar(self, param: click.Parameter, ctx: click.Context | None = None) -> str:
        return "FLOAT"

    def convert(
        self, value: Any, param: click.Parameter | None, ctx: click.Context | None
    ) -> float:
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            self.fail(f"{_one_line(str(value))!r} is not a number", param, ctx)
        if not math.isfinite(v):
            self.fail(f"{v:g} is not a finite number (expected {self._interval()})", param, ctx)
        if v < self.lo or v > self.hi or (self.lo_open and v == self.lo):
            hint = f" ({self.hint})" if self.hint else ""
            self.fail(f"{v:g} is not in {self._interval()}{hint}", param, ctx)
        return v


TARGET_M = _BoundedFloat(
    -MAX_TARGET_M,
    MAX_TARGET_M,
    unit="m",
    hint="the target is in metres: a number this large was probably typed in mm or cm",
)

TICK_BUDGET_S = 1.0 / 120.0
"""The controller's tick budget at 120 Hz, seconds (8.33 ms): longer ticks are reported."""
REACH_MAX_TIME_S = 30.0
"""Default of ``reach --max-time``, seconds (``ReachConfig.max_time_s``; a test keeps them equal)."""
UNIT_HINT_FACTOR = 10.0
"""A target this many workspace sizes away (or more) that a unit mix-up (x1000 mm, x100 cm)
would explain gets a hint about its unit."""

# ----------------------------------------------------------------------------- progress, summary
_QUIET_KEY = "gpdmp.quiet"
_STARTED_KEY = "gpdmp.started"


def _set_quiet(ctx: click.Context, param: click.Parameter, value: bool) -> bool:
    if value:
        ctx.meta[_QUIET_KEY] = True
    return value


def _quiet_option() -> _Decorator:
    """``--quiet`` / ``-q`` (also before the verb: ``gpdmp --quiet VERB``): no progress display."""
    return click.option(
        "--quiet",
        "-q",
        is_flag=True,
        expose_value=False,
        callback=_set_quiet,
        help="No progress display on stderr (there is none when stderr is not a terminal).",
    )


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


# the one-line descriptions of `gpdmp --help` and `gpdmp db --help` (each fits in 80 columns)
_SHORT_HELP = {
    "calibrate": "Calibrate the stereo cameras from chessboard image pairs.",
    "db": "Inspect the movement database; import and export.",
    "evaluate": "Score the skill and the baselines; figures, JSON.",
    "experiment": "Reproduce the paper's experiment in simulation.",
    "learn": "Learn a reaching skill from a database (paper Sec. IV).",
    "locate": "Record camera-seen endpoints of the demonstrations.",
    "query": "Predict the movement to a target: goal, duration.",
    "reach": "Reach for a ball in the simulator and grasp it.",
    "teach": "Create the demonstration set (HOAP-3: the paper's).",
    "suggest": "Where a new demonstration helps most (active learning).",
    "copy": "Copy a whole database (SQLite <-> PostgreSQL).",
    "info": "Counts, joints, rates, endpoints, per robot and task.",
    "list": "One line per demonstration.",
    "export": "Write demonstrations to CSV, NPZ or LeRobot v3.",
    "import": "Add the demonstrations of a dataset, bag or file.",
    "delete": "Delete demonstrations by id (one transaction).",
    "filter": "List (or delete) the demonstrations that match.",
}

_EPILOG = """\b
A typical session (the HOAP-3 in the simulator):
  gpdmp teach --db demos.db
  gpdmp learn --db demos.db --out skill
  gpdmp evaluate --db demos.db --out evaluation
  gpdmp query --skill skill --target 0.15 -0.05 0.05
  gpdmp reach --skill skill --target 0.15 -0.05 0.05

\b
With the cameras (the paper's Fig. 7: camera-seen endpoints):
  gpdmp calibrate --left 'left/*.png' --right 'right/*.png' \\
      --board 6x5 --square 0.02 --subpix-window 4 --out cal.json
  gpdmp locate --db demos.db --calibration cal.json
  gpdmp learn --db demos.db --camera --out skill-camera
  gpdmp reach --skill skill-camera --calibration cal.json \\
      --target 0.15 -0.05 0.05

Every verb: VERB --help. Progress is shown on a terminal (not with --quiet).
"""


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]}, epilog=_EPILOG)
@click.version_option(__version__, prog_name="gpdmp")
@click.option(
    "--debug",
    is_flag=True,
    help=f"On an error, print the full traceback (also: environment variable {DEBUG_ENV}=1).",
)
@click.option(
    "--quiet",
    "-q",
    is_flag=True,
    expose_value=False,
    callback=_set_quiet,
    help="No progress display on stderr (also after the verb).",
)
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """gpdmp: teach a robot arm to reach by generalizing demonstrated movements."""
    import time

    ctx.meta.setdefault(_STARTED_KEY, time.perf_counter())


def run() -> None:  # pragma: no cover - thin wrapper for `python -m gpdmp`
    sys.exit(main())


# --------------------------------------------------------------------------- shared options

_Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]


class _DbTarget(click.Path):
    """A SQLite file (``click.Path``) or a ``postgresql://`` URL (a password-masking str)."""

    def convert(self, value: Any, param: Any, ctx: Any) -> Any:
        from gpdmp.learning.database import DatabaseURL, is_database_url

        if is_database_url(value):
            return DatabaseURL(value)
        return super().convert(value, param, ctx)


def _db_option(
    help: str = "The movement database file (SQLite).", exists: bool = True, required: bool = True
) -> _Decorator:
    """``--db FILE|postgresql://URL`` into ``db_path``; ``exists``: a file must exist."""
    return click.option(
        "--db",
        "db_path",
        required=required,
        metavar="FILE|URL",
        type=_DbTarget(exists=exists, dir_okay=False),
        help=help + " Or a postgresql://user@host/dbname URL (a shared server).",
    )


def _out_option(dest: str, help: str, **kwargs: Any) -> _Decorator:
    """``--out`` into ``dest``; ``kwargs`` (type, required, default...) go to click.option.

    The metavar is ``DIR`` for a folder, ``FILE`` for a file, ``FILE|DIR`` for either.
    """
    if "metavar" not in kwargs:
        kind = kwargs.get("type")
        folder = not isinstance(kind, click.Path) or kind.dir_okay
        file = not isinstance(kind, click.Path) or kind.file_okay
        kwargs["metavar"] = "FILE|DIR" if folder and file else "DIR" if folder else "FILE"
    return click.option("--out", dest, help=help, **kwargs)


def _skill_option(path_type: click.Path, help: str) -> _Decorator:
    """``--skill DIR`` (required) into ``skill_path``."""
    return click.option(
        "--skill", "skill_path", required=True, metavar="DIR", type=path_type, help=help
    )


def _target_option(help: str, required: bool = False) -> _Decorator:
    """``--target X Y Z`` (metres, each within ±100 m) into ``target``; None when not given."""
    return click.option(
        "--target",
        required=required,
        type=TARGET_M,
        nargs=3,
        default=None,
        metavar="X Y Z",
        help=f"{help} Each within ±{MAX_TARGET_M:g} m.",
    )


def _seed_option(help: str, **kwargs: Any) -> _Decorator:
    """``--seed`` (default 0, shown); ``kwargs`` override the type, default or metavar."""
    settings: dict[str, Any] = {
        "type": click.IntRange(min=0),
        "default": 0,
        "show_default": True,
        "metavar": "N",
        **kwargs,
    }
    return click.option("--seed", help=help, **settings)


def _flag_option(name: str, help: str) -> _Decorator:
    """A boolean flag such as ``--quick`` or ``--camera``."""
    return click.option(name, is_flag=True, help=help)


_DB_OPTION = _db_option()


# --------------------------------------------------------------------------- gpdmp db


@main.group(name="db", cls=_Group)
def db_group() -> None:
    """Inspect the database of example movements and move data in and out."""


def _group_label(robot: str | None, task: str | None) -> str:
    return f"robot {robot or '-'}, task {task or '-'}"


def _parse_where(text: str | None) -> dict[str, Any]:
    """``robot=panda,task=reach,key=value`` -> {"robot": ..., "task": ..., "where": {...}}."""
    import json

    out: dict[str, Any] = {"robot": None, "task": None, "where": {}}
    if text is None:
        return out
    for item in text.split(","):
        if not item.strip():
            continue
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key:
            raise UserError(f"--where: {item!r} is not KEY=VALUE (e.g. robot=panda,task=reach)")
        if key in ("robot", "task"):
            out[key] = value  # "" selects demonstrations that did not record one
        else:
            try:
                out["where"][key] = json.loads(value)
            except ValueError:
                out["where"][key] = value
    return out


def _select_ids(db: Any, where: str | None) -> list[int]:
    sel = _parse_where(where)
    return db.select(robot=sel["robot"], task=sel["task"], where=sel["where"] or None)


def _parse_ids(values: tuple[str, ...]) -> list[int]:
    """``--id 3 --id 5,7-9`` -> [3, 5, 7, 8, 9]."""
    ids: list[int] = []
    for value in values:
        for part in value.split(","):
            part = part.strip()
            lo, sep, hi = part.partition("-")
            try:
                if sep:
                    a, b = int(lo), int(hi)
                    if b < a or b - a > 1_000_000:
                        raise ValueError
                    ids.extend(range(a, b + 1))
                elif part:
                    ids.append(int(part))
            except ValueError:
                raise UserError(f"--id: {part!r} is not an id or a range A-B") from None
    if not ids:
        raise UserError("--id: give at least one id")
    return ids


@db_group.command(name="info")
@_DB_OPTION
def db_info(db_path: str) -> None:
    """Count, joints, rate, duration range, endpoint bounding box, schema version; per robot and task."""
    from gpdmp.learning.database import MovementDatabase

    with MovementDatabase.open(db_path) as db:
        info = db.info()
    click.echo(f"database: {info.path}")
    click.echo(f"schema version: {info.schema_version}")
    click.echo(f"demonstrations: {info.count}")
    for names in info.joint_sets:
        click.echo(f"joints: {', '.join(names)}")
    if info.rates_hz:
        click.echo(f"rate: {', '.join(f'{r:g}' for r in info.rates_hz)} Hz")
    if info.duration_range is not None and info.samples_range is not None:
        (d0, d1), (n0, n1) = info.duration_range, info.samples_range
        click.echo(f"duration: {d0:.3f} .. {d1:.3f} s ({n0} .. {n1} samples)")
    if info.endpoint_min is not None and info.endpoint_max is not None:
        click.echo(f"endpoints known: {info.n_with_endpoint} of {info.count}")
        for axis, lo, hi in zip("xyz", info.endpoint_min, info.endpoint_max, strict=True):
            click.echo(f"endpoint {axis}: {lo:+.4f} .. {hi:+.4f} m ({(hi - lo) * 100:.1f} cm)")
    else:
        click.echo("endpoints known: 0")
    click.echo(f"camera endpoints known: {info.n_with_camera_endpoint} of {info.count}")
    if any(g.robot is not None or g.task is not None for g in info.groups):
        for g in info.groups:
            joints = "; ".join(", ".join(names) for names in g.joint_sets)
            click.echo(
                f"{_group_label(g.robot, g.task)}: {g.count} demonstrations "
                f"({g.n_with_endpoint} with endpoint), joints {joints}"
            )


@db_group.command(name="list")
@_DB_OPTION
@click.option("--limit", type=click.IntRange(min=0), default=None, help="Show at most N.")
@click.option(
    "--where",
    default=None,
    metavar="KEY=VALUE,...",
    help="Only these: robot=NAME, task=NAME (empty: not recorded), other keys match metadata.",
)
def db_list(db_path: str, limit: int | None, where: str | None) -> None:
    """One line per demonstration: id, samples, duration, endpoint, metadata; grouped by robot and task."""
    import json

    from gpdmp.learning.database import MovementDatabase

    with MovementDatabase.open(db_path) as db, db.snapshot():
        if where is None:
            rows = db.list(limit=limit)
            total = len(db)
        else:
            chosen = set(_select_ids(db, where))
            rows = [s for s in db.list() if s.id in chosen]
            total = len(rows)
            rows = rows if limit is None else rows[:limit]

    def xyz(v: tuple[float, float, float] | None) -> str:
        return "-" if v is None else " ".join(f"{c:+.4f}" for c in v)

    labelled = any(s.robot is not None or s.task is not None for s in rows)
    if labelled:  # grouped: robot, then task, then id
        rows = sorted(rows, key=lambda s: (s.robot or "", s.task or "", s.id))
    click.echo(f"{'id':>6} {'samples':>7} {'dur_s':>6}  {'endpoint_m (x y z)':<23}  metadata")
    group: tuple[str | None, str | None] | None = None
    for s in rows:
        if labelled and (s.robot, s.task) != group:
            group = (s.robot, s.task)
            click.echo(f"# {_group_label(*group)}")
        meta = json.dumps(s.metadata, sort_keys=True)
        if len(meta) > 60:
            meta = meta[:57] + "..."
        click.echo(f"{s.id:>6} {s.n_samples:>7} {s.duration:>6.3f}  {xyz(s.endpoint):<23}  {meta}")
    if len(rows) < total:
        click.echo(f"({len(rows)} of {total} shown)")


@db_group.command(name="export")
@_DB_OPTION
@_out_option(
    "out_path",
    "Output: a .csv (long format) or .npz file, or a new folder for --format lerobot.",
    required=True,
    type=click.Path(),
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["auto", "csv", "npz", "lerobot"]),
    default="auto",
    show_default=True,
    help="auto: by the --out suffix (.csv, .npz); lerobot: a LeRobotDataset v3 folder.",
)
@click.option(
    "--where", default=None, metavar="KEY=VALUE,...", help="Export only these (as db list)."
)
@_quiet_option()
def db_export(db_path: str, out_path: str, fmt: str, where: str | None) -> None:
    """Write demonstrations to a .csv (long format), an .npz, or a LeRobot v3 dataset."""
    from gpdmp.learning.database import MovementDatabase

    if _same_file(out_path, db_path):
        raise UserError(f"--out is the database itself ({db_path!r}): nothing was written")
    if fmt == "lerobot":
        from gpdmp.formats.lerobot import write_lerobot

        out = Path(out_path)
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise UserError(f"--out {out_path!r} exists and is not an empty folder")
        _check_output_folder(out_path, "--out")
        with (
            _step("exporting to a LeRobot v3 dataset"),
            MovementDatabase.open(db_path, readonly=True) as db,
            db.snapshot(),
        ):
            ids = db.ids() if where is None else _select_ids(db, where)
            n = write_lerobot((db.get(i) for i in ids), out)  # one at a time
        click.echo(f"exported {n} demonstrations to the LeRobot v3 dataset {out_path}")
        return
    suffixes = (".csv", ".npz") if fmt == "auto" else (f".{fmt}",)
    _check_output_file(out_path, "--out", suffixes)
    with _step(f"exporting to {out_path}"), MovementDatabase.open(db_path) as db:
        n = db.export(out_path, ids=None if where is None else _select_ids(db, where))
    click.echo(f"exported {n} demonstrations to {out_path}")


_IMPORT_FORMATS = ["auto", "lerobot", "rosbag", "hdf5", "csv", "npz", "db"]


@db_group.command(name="import")
@_db_option("The movement database file (SQLite); created if missing.", exists=False)
@click.option(
    "--in",
    "in_path",
    required=True,
    type=click.Path(exists=True),
    help="Input: a LeRobot dataset folder, a ROS 2 bag (folder), an HDF5, CSV or .npz file, "
    "or another movement database.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(_IMPORT_FORMATS),
    default="auto",
    show_default=True,
    help="The input's format; auto: told by its layout, suffix or first bytes.",
)
@click.option(
    "--allow-duplicates",
    is_flag=True,
    help="Also add demonstrations the database already holds (default: skip them).",
)
@click.option(
    "--joints", default=None, metavar="NAME,...", help="Joints to store, by name, in this order."
)
@click.option(
    "--robot",
    default=None,
    help="Robot label (and, with --endpoint fk, the arm: a built-in name or an MJCF/URDF file).",
)
@click.option("--task", default=None, help="Task label of every imported demonstration.")
@click.option(
    "--endpoint",
    default=None,
    metavar="SOURCE",
    help="Where the endpoint comes from: none, fk (forward kinematics of --robot), or a "
    "feature (lerobot), topic (rosbag), dataset (hdf5); csv: map endpoint_x,... in --columns.",
)
@click.option(
    "--pose",
    default=None,
    metavar="SOURCE",
    help="rosbag: the final hand orientation from a topic (PoseStamped, Pose, "
    "TransformStamped, QuaternionStamped, Quaternion) or fk (tip_pose of --robot); csv: fk, "
    "or map qw,qx,qy,qz in --columns. An --endpoint pose topic gives it too.",
)
@click.option(
    "--pose-feature",
    default=None,
    metavar="NAME|fk",
    help="lerobot: the feature of the final hand orientation: a quaternion [4], position + "
    "quaternion [7] or a rotation matrix [9] / [3, 3]; or fk.",
)
@click.option(
    "--pose-dataset",
    default=None,
    metavar="PATH|fk",
    help="hdf5: the dataset (per demo group) of the hand orientation, rows as --pose-feature.",
)
@click.option(
    "--quat-order",
    type=click.Choice(["xyzw", "wxyz"]),
    default=None,
    help="lerobot/hdf5: the quaternion's component order [xyzw, as ROS and scipy].",
)
@click.option(
    "--rate",
    "rate_hz",
    type=_BoundedFloat(1.0, 10_000.0, unit="Hz"),
    default=None,
    help="Resample onto this uniform rate, Hz (default: the recording's).",
)
@click.option(
    "--resample",
    type=click.Choice(["pchip", "linear", "cubic"]),
    default=None,
    help="Interpolation of non-uniform samples (default pchip: never overshoots).",
)
@click.option(
    "--feature", default=None, help="lerobot: the joint-position feature [observation.state]."
)
@click.option(
    "--topic", default=None, help="rosbag: the sensor_msgs/JointState topic [/joint_states]."
)
@click.option(
    "--segment",
    type=click.Choice(["none", "gap", "velocity", "marker"]),
    default=None,
    help="rosbag: split the recording by gaps, by speed (hysteresis) or by a marker topic.",
)
@click.option(
    "--gap",
    "gap_s",
    type=_BoundedFloat(0.0, 3600.0, lo_open=True, unit="s"),
    default=None,
    help="rosbag/csv: a pause longer than this starts a new demonstration, s.",
)
@click.option(
    "--start-speed",
    "start_rad_s",
    type=_BoundedFloat(0.0, 100.0, lo_open=True, unit="rad/s"),
    default=None,
    help="rosbag --segment velocity: a movement starts above this joint speed.",
)
@click.option(
    "--stop-speed",
    "stop_rad_s",
    type=_BoundedFloat(0.0, 100.0, lo_open=True, unit="rad/s"),
    default=None,
    help="rosbag --segment velocity: ... and stops below this one.",
)
@click.option(
    "--hold",
    "hold_s",
    type=_BoundedFloat(0.0, 60.0, unit="s"),
    default=None,
    help="rosbag --segment velocity: for this long, s.",
)
@click.option(
    "--min-duration",
    "min_duration_s",
    type=_BoundedFloat(0.0, 600.0, unit="s"),
    default=None,
    help="rosbag: drop shorter demonstrations, s.",
)
@click.option("--marker-topic", default=None, help="rosbag --segment marker: the marker topic.")
@click.option(
    "--time-source",
    type=click.Choice(["header", "log"]),
    default=None,
    help="rosbag: sample times from header.stamp (default) or the log time.",
)
@click.option(
    "--dataset", default=None, help="hdf5: the datasets' path pattern [data/demo_*/obs/joint_pos]."
)
@click.option(
    "--time", default=None, help="hdf5: the time-stamp dataset, relative to each demo group."
)
@click.option(
    "--columns",
    default=None,
    metavar="KEY=COL,...|FILE",
    help="csv: column mapping, e.g. time=t,demo=episode,shoulder=q1 (or a .json/.toml file).",
)
@click.option(
    "--angle-unit",
    type=click.Choice(["rad", "deg"]),
    default=None,
    help="csv: unit of the joint columns [rad].",
)
@click.option(
    "--time-unit",
    type=click.Choice(["s", "ms", "us", "ns"]),
    default=None,
    help="csv: unit of the time column [s].",
)
@click.option(
    "--length-unit",
    type=click.Choice(["m", "cm", "mm"]),
    default=None,
    help="csv: unit of the endpoint columns [m].",
)
@click.option("--delimiter", default=None, help="csv: the field separator (default: sniffed).")
@click.option(
    "--batch-size",
    type=click.IntRange(1, 100_000),
    default=64,
    show_default=True,
    help="Demonstrations per transaction.",
)
@click.option(
    "--no-progress",
    is_flag=True,
    help="No progress bar (as --quiet; there is none when stderr is not a terminal).",
)
@_quiet_option()
def db_import(
    db_path: str,
    in_path: str,
    fmt: str,
    allow_duplicates: bool,
    joints: str | None,
    batch_size: int,
    no_progress: bool,
    **options: Any,
) -> None:
    """Add the demonstrations of a dataset, bag or file (all checked before any is written).

    Examples: --format lerobot --in DATASET --robot panda --endpoint fk;
    --format rosbag --in BAG --joints j1,j2 --segment velocity --endpoint /target;
    --format hdf5 --in demo.hdf5 --dataset 'data/demo_*/obs/joint_pos' --rate 20;
    --format csv --in log.csv --columns time=t,shoulder=q1,elbow=q2 --angle-unit deg.
    The final hand orientation (for learn --context position_yaw|pose): --pose-feature
    (lerobot), --pose TOPIC|fk (rosbag), --pose-dataset (hdf5), qw,qx,qy,qz in --columns (csv).
    """
    from gpdmp.formats import import_demonstrations, open_reader
    from gpdmp.learning.database import MovementDatabase

    if _same_file(in_path, db_path):
        raise UserError(f"--in and --db are the same file ({db_path!r}): nothing to import")
    if _is_url(db_path):
        pass  # a server database: MovementDatabase creates the tables
    elif not Path(db_path).exists():
        _check_output_file(db_path, "--db")
    elif not Path(db_path).is_file():
        raise UserError(f"--db {db_path!r} is not a regular file")
    if joints is not None:
        options["joints"] = [j.strip() for j in joints.split(",") if j.strip()]
    # the reader checks its options, the file's layout, topics and joints before reading
    reader = open_reader(in_path, fmt, **options)
    kwargs: dict[str, Any] = {"allow_duplicates": True} if allow_duplicates else {}
    with _import_progress(not no_progress and _progress_wanted()) as progress:
        with _new_database(db_path), MovementDatabase(db_path) as db:
            report = import_demonstrations(
                db, reader, batch_size=batch_size, progress=progress, **kwargs
            )
            total = len(db)
    ids = report.result.ids
    skipped = report.result.skipped_duplicates
    span = f" (ids {ids[0]}..{ids[-1]})" if ids else ""
    dup = f", skipped {skipped} already in the database" if skipped else ""
    click.echo(f"imported {len(ids)} demonstrations{span}{dup}; {db_path} now holds {total}")
    for note in report.notes:
        click.echo(f"note: {note}")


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


@db_group.command(name="delete")
@_DB_OPTION
@click.option(
    "--id",
    "id_values",
    multiple=True,
    required=True,
    metavar="ID[,ID|A-B...]",
    help="The demonstrations to delete (repeatable; lists and ranges).",
)
def db_delete(db_path: str, id_values: tuple[str, ...]) -> None:
    """Delete demonstrations by id, in one transaction (an unknown id deletes nothing)."""
    from gpdmp.learning.database import MovementDatabase

    ids = _parse_ids(id_values)
    with MovementDatabase.open(db_path) as db:
        n = db.delete_many(ids)
        total = len(db)
    click.echo(f"deleted {n} demonstrations; {db_path} now holds {total}")


@db_group.command(name="filter")
@_DB_OPTION
@click.option(
    "--where",
    required=True,
    metavar="KEY=VALUE,...",
    help="robot=NAME, task=NAME (empty: not recorded), other keys match metadata values.",
)
@click.option(
    "--delete", "delete", is_flag=True, help="Delete the matching demonstrations (one transaction)."
)
def db_filter(db_path: str, where: str, delete: bool) -> None:
    """List the ids of the demonstrations that match (or delete them with --delete)."""
    from gpdmp.learning.database import MovementDatabase

    with MovementDatabase.open(db_path, readonly=not delete) as db:
        ids = _select_ids(db, where)
        if delete:
            n = db.delete_many(ids)
            total = len(db)
            click.echo(f"deleted {n} demonstrations; {db_path} now holds {total}")
            return
    click.echo(" ".join(map(str, ids)) if ids else "(none)")
    click.echo(f"{len(ids)} demonstrations match", err=True)


@main.command()
@click.option(
    "--left", "left_glob", required=True, help="Glob of the left camera's images (quote it)."
)
@click.option(
    "--right", "right_glob", required=True, help="Glob of the right camera's images (quote it)."
)
@click.option("--board", default="9x6", show_default=True, help="Inner corners, columns x rows.")
@click.option(
    "--square",
    "square_m",
    type=_BoundedFloat(0.0, 10.0, lo_open=True, unit="m"),
    required=True,
    help="Side of one square, metres.",
)
@_out_option("out_path", "Calibration file (JSON).", required=True, type=click.Path(dir_okay=False))
@click.option(
    "--subpix-window",
    type=click.IntRange(1, 50),
    default=11,
    show_default=True,
    help="cornerSubPix winSize (half-size); keep it below half a square in pixels.",
)
@_quiet_option()
def calibrate(
    left_glob: str, right_glob: str, board: str, square_m: float, out_path: str, subpix_window: int
) -> None:
    """Calibrate the stereo cameras from chessboard image pairs; print the RMS errors, write JSON.

    The images are paired in sorted file-name order. Corner detection uses the
    pinned settings of gpdmp.perception (cornerSubPix window 11x11, 30 iterations,
    eps 1e-3); small images (the simulator's 320 x 240 eyes) need a smaller
    --subpix-window, e.g. 4.
    """
    from gpdmp.perception import Chessboard, calibrate_stereo_files, expand_glob

    _check_output_file(out_path, "--out", (".json",))
    chessboard = Chessboard.parse(board, square_m)
    left = expand_glob(left_glob)
    right = expand_glob(right_glob)
    window = (subpix_window, subpix_window)
    with _step(f"calibrating on {len(left)} image pairs"):
        calibration = calibrate_stereo_files(left, right, chessboard, subpix_window=window)
        calibration.save(out_path)
    _echo_block(calibration.summary())
    click.echo(f"wrote {out_path}")
    _summary(
        "calibrate",
        f"stereo RMS {calibration.rms_px:.3f} px over {calibration.n_pairs} pairs; "
        f"next: gpdmp locate --db FILE --calibration {out_path}",
    )


# --------------------------------------------------------------------------- any arm (issue 13)
ROBOT_HELP = (
    "The robot: a built-in arm (hoap3, panda) or the path of its URDF (.urdf) or MJCF "
    "(.xml) description."
)
TIP_HELP = (
    "The arm's end point in a description file: a site, body or link name "
    "(default: the last body of a single chain; the built-in panda: 'tcp')."
)


def _robot_options(default_help: str) -> _Decorator:
    """``--robot NAME|PATH`` into ``robot`` (None when not given) and ``--tip NAME`` into ``tip``."""

    def decorate(f: Callable[..., Any]) -> Callable[..., Any]:
        f = click.option("--tip", default=None, metavar="NAME", help=TIP_HELP)(f)
        return click.option(
            "--robot",
            "robot_spec",
            default=None,
            metavar="hoap3|panda|PATH",
            help=f"{ROBOT_HELP} {default_help}",
        )(f)

    return decorate


def _load_robot(robot: str, tip: str | None) -> Any:
    """The arm of ``--robot``/``--tip`` (:func:`gpdmp.robot.arm.load_arm`); a one-line error if unusable."""
    from gpdmp.robot.arm import load_arm

    if tip is not None and not tip.strip():
        raise UserError("--tip must name a site, body or link, got an empty name")
    try:
        return load_arm(robot, tip=tip)
    except GpdmpError as exc:
        detail = str(exc)
        raise UserError(detail if robot in detail else f"--robot {robot}: {detail}") from exc


def _is_hoap3(arm: Any) -> bool:
    from gpdmp.robot.arm import HOAP3Arm

    return isinstance(arm, HOAP3Arm)


def _builtin_arm_for(names: tuple[str, ...]) -> Any | None:
    """The built-in arm whose joint names are ``names``, or None."""
    from gpdmp.robot.arm import builtin_arms, load_arm

    for name in builtin_arms():
        arm = load_arm(name)
        if tuple(arm.joint_names) == tuple(names):
            return arm
    return None


def _joint_sets(demos: Any) -> list[tuple[str, ...]]:
    """The distinct joint-name tuples of ``demos``, in order of first appearance."""
    sets: list[tuple[str, ...]] = []
    for d in demos:
        names = tuple(d.joint_names)
        if names not in sets:
            sets.append(names)
    return sets


def _describe_joints(names: tuple[str, ...]) -> str:
    return f"{len(names)} joints ({', '.join(names)})"


def _database_robot(
    db_path: str,
    robot: str | None,
    tip: str | None,
    *,
    need_arm: bool,
    what: str,
    task: str | None = None,
) -> tuple[list[Any], Any | None, int]:
    """The demonstrations of a database for one arm: (demos, arm or None, skipped).

    With ``--task`` only that task's demonstrations are considered; without it
    the database must hold one task (or none recorded). With ``--robot`` the
    demonstrations with that arm's joints are used (the others are counted in
    ``skipped``); none is an error. Without it the database must hold one joint
    set; the arm is the built-in one with those joints, or None (an error when
    ``need_arm``).
    """
    from gpdmp.learning.database import MovementDatabase

    if tip is not None and robot is None:
        raise UserError("--tip needs --robot (the description file the tip belongs to)")
    with MovementDatabase.open(db_path, readonly=True) as db, db.snapshot():
        if task is not None:
            demos = db.get_many(db.select(task=task))
            if not demos:
                tasks = sorted({g.task or "(none)" for g in db.info().groups})
                raise UserError(
                    f"{db_path} holds no demonstration of the task {task!r}; its tasks: "
                    + ", ".join(tasks)
                )
        else:
            demos = db.all()

    def one_task(demos: list[Any]) -> list[Any]:
        tasks = sorted({d.task for d in demos if getattr(d, "task", None) is not None})
        if task is None and len(tasks) > 1:
            raise UserError(
                f"{db_path} holds demonstrations of {len(tasks)} tasks ({', '.join(tasks)}): "
                f"choose one with --task NAME to {what}"
            )
        return demos

    sets = _joint_sets(demos)
    if robot is not None:
        arm = _load_robot(robot, tip)
        names = tuple(arm.joint_names)
        # that arm's joints, and its own or no robot label (an unlabelled demonstration)
        keep = [
            d
            for d in demos
            if tuple(d.joint_names) == names and getattr(d, "robot", None) in (None, arm.name)
        ]
        if demos and not keep:
            held = "; ".join(_describe_joints(s) for s in sets)
            raise UserError(
                f"{db_path}: no demonstration has the joints of the robot {arm.name!r} "
                f"({_describe_joints(names)}); the database holds {held}"
            )
        return one_task(keep), arm, len(demos) - len(keep)
    one_task(demos)
    if len(sets) > 1:
        held = " and ".join(_describe_joints(s) for s in sets)
        raise UserError(
            f"{db_path} holds demonstrations of {len(sets)} different joint sets: {held}; "
            f"pass --robot to {what} one robot's demonstrations only"
        )
    arm = _builtin_arm_for(sets[0]) if sets else None
    if need_arm and arm is None and sets:
        raise UserError(
            f"the demonstrations' {_describe_joints(sets[0])} are not a built-in arm's; "
            f"pass --robot PATH (its URDF or MJCF file) and --tip NAME to {what} them"
        )
    return demos, arm, 0


def _skill_robot(
    skill: Any, robot: str | None, tip: str | None, *, required: bool
) -> tuple[Any | None, bool]:
    """The arm for a loaded skill, checked against it: (arm or None, known).

    ``--robot`` given: that arm, which the skill must match. Not given: the
    built-in arm the skill records; else the HOAP-3 for a skill of its joints
    (or of 4 unnamed joints, as before the record existed); else None (the
    skill's robot is not at hand: an error when ``required``). ``known``: the
    arm's joint names are the skill's (then the expected hand position means
    something).
    """
    from gpdmp.robot.arm import builtin_arms
    from gpdmp.robot.hoap3 import HOAP3

    if tip is not None and robot is None:
        raise UserError("--tip needs --robot (the description file the tip belongs to)")
    names = tuple(skill.joint_names)
    record = getattr(skill, "robot", None)
    given = robot is not None
    if robot is None:
        name = None if record is None else record.name
        if name in builtin_arms():
            robot = name
        elif names == tuple(HOAP3().joint_names) or (
            record is None and names == tuple(f"joint_{j}" for j in range(4))
        ):
            robot = "hoap3"
        elif required:
            who = "an unknown robot" if record is None else record.describe()
            raise UserError(
                f"the skill was learned for {who}, not a built-in arm: pass --robot PATH "
                "(its URDF or MJCF file) and --tip NAME"
            )
        else:
            return None, False
    arm = _load_robot(robot, tip)
    try:
        skill.check_robot(arm)
    except GpdmpError as exc:
        hint = "" if given else "; pass --robot (and --tip) for the skill's robot"
        raise UserError(f"{exc}{hint}") from exc
    return arm, tuple(arm.joint_names) == names or given


def _load_skill_for_robot(
    skill_path: str, robot: str | None, tip: str | None, *, required: bool
) -> tuple[Any, Any | None, bool]:
    """Load a skill for ``--robot``: (skill with its robot's kinematics, arm or None, known).

    A skill learned with ``--refine`` refines again through the robot's
    kinematics (the HOAP-3's :class:`gpdmp.robot.hoap3.HOAP3`, or the arm's); without
    its robot it is refused.
    """
    from gpdmp.learning.skill import Skill

    skill = Skill.load(skill_path)
    arm, known = _skill_robot(skill, robot, tip, required=required)
    if arm is None:
        if skill.endpoint_outputs:
            who = "an unknown robot" if skill.robot is None else skill.robot.describe()
            raise UserError(
                f"the skill refines its goals through the kinematics of {who}: pass --robot "
                "PATH (its URDF or MJCF file) and --tip NAME"
            )
        return skill, None, False
    kinematics = arm.robot if _is_hoap3(arm) else arm  # the HOAP-3: its own model, as before
    return Skill.load(skill_path, kinematics=kinematics), arm, known


# --------------------------------------------------------------------------- gpdmp locate
@main.command()
@_db_option(
    "The movement database (SQLite): the camera-seen endpoints of its demonstrations are "
    "written into it (one transaction, at the end)."
)
@click.option(
    "--calibration",
    "calibration_path",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    metavar="FILE",
    help="The cameras' calibration written by `gpdmp calibrate` (the rig the robot believes "
    "in). Needed for the HOAP-3; any other arm: default the scene's fixed pair, exactly.",
)
@click.option(
    "--every",
    type=click.IntRange(1, 100_000),
    default=1,
    show_default=True,
    metavar="N",
    help="Locate every N-th demonstration only (1: all); `learn --camera` then learns from those.",
)
@_robot_options(
    "Default: the built-in arm with the database's joints. The HOAP-3 (the paper's "
    "simulated humanoid) looks with its head cameras and servos onto the ball in its hand; "
    "any other arm is simulated with the scene's fixed stereo pair."
)
@_quiet_option()
def locate(
    db_path: str,
    calibration_path: str | None,
    every: int,
    robot_spec: str | None,
    tip: str | None,
) -> None:
    """Record the camera-seen endpoints of the demonstrations (the paper's Fig. 7), in the simulator.

    Each demonstration's final posture is taken, the ball put in the hand and
    located by the cameras; where the cameras see it is stored as the
    demonstration's camera endpoint (None where they did not see it). A skill
    learned on them (`gpdmp learn --camera`) carries the cameras' bias in its
    targets, so that it cancels when reaching with the same cameras.
    """
    import numpy as np

    from gpdmp.learning.database import MovementDatabase

    calibration = None
    if calibration_path is not None:
        from gpdmp.perception import StereoCalibration

        calibration = StereoCalibration.load(calibration_path)
    demos, arm, skipped = _database_robot(db_path, robot_spec, tip, need_arm=True, what="locate")
    if not demos:
        raise UserError(f"{db_path} holds no demonstration to locate")
    hoap3 = _is_hoap3(arm)
    if hoap3 and calibration is None:
        raise UserError(
            "--calibration FILE is needed for the HOAP-3's head cameras: write one with "
            "`gpdmp calibrate` (see 'gpdmp --help', a typical session)"
        )
    if not os.access(db_path, os.W_OK):
        raise UserError(f"--db {db_path!r} is not writable: the endpoints could not be stored")
    chosen = demos[::every]
    stage = f"locating {len(chosen)} endpoints with the cameras"
    info: dict[int, dict[str, Any]] = {}
    with _progress() as bar:
        bar.update("starting the simulator")
        if hoap3:
            from gpdmp.apps.experiment import ExperimentConfig, _locate_endpoints
            from gpdmp.perception import VisionErrorModel
            from gpdmp.sim import MujocoRobot, SceneConfig

            sim = MujocoRobot(scene=SceneConfig.paper(plate_marks=False))
            try:
                bar.finish("starting the simulator")
                rig = VisionErrorModel(calibration=calibration).rig(sim.kinematics)
                seen, info = _locate_endpoints(
                    sim,
                    chosen,
                    rig,
                    ExperimentConfig(locate_every=1),
                    lambda done, total: bar.update(stage, done, total),
                )
            finally:
                sim.close()
        else:
            from gpdmp.perception import FixedStereoRig, locate_endpoints
            from gpdmp.sim import MujocoArmRobot

            robot = MujocoArmRobot(arm)
            try:
                bar.finish("starting the simulator")
                if calibration is not None:
                    rig = FixedStereoRig.from_calibration(calibration, robot.camera_pose("left"))
                else:
                    rig = FixedStereoRig.from_robot(robot)
                found = locate_endpoints(robot, chosen, rig, progress=bar.counter(stage))
            finally:
                robot.close()
            seen = {int(d.id): p for d, p in zip(chosen, found, strict=True)}
    with MovementDatabase(db_path) as db:  # one transaction: all or nothing
        db.set_camera_endpoints(seen)
    located = [d for d in chosen if seen.get(int(d.id)) is not None]
    not_seen = len(chosen) - len(located)
    who = f"the {arm.name}" + (f" ({calibration_path})" if calibration_path else "")
    click.echo(
        f"located {len(located)} of {len(chosen)} endpoints with the cameras of {who}"
        + (f"; {not_seen} not seen (no camera endpoint)" if not_seen else "")
        + (f"; skipped {skipped} demonstrations of other joints" if skipped else "")
    )
    if info:
        hows = [v["how"] for v in info.values()]
        for how in sorted(set(hows)):
            click.echo(f"  {hows.count(how):4d} {how}")
    shifts = [
        float(np.linalg.norm(np.asarray(seen[int(d.id)]) - np.asarray(d.endpoint))) * 1e3
        for d in located
        if d.endpoint is not None
    ]
    if shifts:
        click.echo(
            f"camera-seen minus kinematic endpoint: mean {np.mean(shifts):.1f} mm, "
            f"median {np.median(shifts):.1f} mm, max {np.max(shifts):.1f} mm"
        )
    _summary(
        "locate",
        f"{len(located)} camera-seen endpoints stored in {db_path}; next: gpdmp learn "
        f"--db {db_path} --camera --out DIR",
    )


def _gp_mean_option() -> _Decorator:
    return click.option(
        "--gp-mean",
        type=click.Choice(["auto", "linear", "constant"]),
        default="auto",
        show_default=True,
        help="Mean function of the GP: auto is linear for the HOAP-3 (the paper's setting) "
        "and constant for every other arm (on the Panda's teaching set: held-out 5.7 mm "
        "with the constant mean, 10.9 mm with the linear one).",
    )


def _gp_options(gp_mean: str, arm: Any | None) -> dict[str, Any] | None:
    """``gp_options`` of the skill for ``--gp-mean`` (None: the library's default, linear)."""
    if gp_mean == "auto":
        gp_mean = "linear" if arm is not None and _is_hoap3(arm) else "constant"
    return None if gp_mean == "linear" else {"mean": gp_mean}


def _unit_hint(target_m: Any, workspace: Any) -> str | None:
    """A hint when a target looks typed in millimetres or centimetres, else None.

    A target :data:`UNIT_HINT_FACTOR` (10) workspace sizes or more away from
    the workspace's box that comes within one workspace size of it when divided
    by 1000 (typed in mm) or 100 (typed in cm) is probably in that unit: the
    hint names the unit and the target in metres.

    Parameters
    ----------
    target_m
        The target (3,), as given (meant in metres).
    workspace
        Anything with ``bounds()`` -> (2, 3) (min, max) corners, metres, e.g. a
        :class:`gpdmp.learning.workspace.Workspace`.
    """
    import numpy as np

    x = np.asarray(target_m, dtype=float).reshape(3)
    try:
        lo, hi = np.asarray(workspace.bounds(), dtype=float).reshape(2, 3)
    except (AttributeError, TypeError, ValueError):
        return None
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return None
    size = max(float(np.max(hi - lo)), 0.01)

    def away(p: np.ndarray) -> float:
        return float(np.linalg.norm(np.maximum(lo - p, 0.0) + np.maximum(p - hi, 0.0)))

    if away(x) < UNIT_HINT_FACTOR * size:
        return None
    sd = getattr(workspace, "signed_distance", None)

    def outside(p: np.ndarray) -> float:  # 0 inside; the workspace's own shape when known
        if sd is not None:
            try:
                return max(float(np.asarray(sd(p[None, :]), dtype=float).reshape(-1)[0]), 0.0)
            except (TypeError, ValueError):
                pass
        return away(p)

    centre = 0.5 * (lo + hi)
    unit, scale = min(
        (("mm", 1000.0), ("cm", 100.0)),
        key=lambda u: (outside(x / u[1]), float(np.linalg.norm(x / u[1] - centre))),
    )
    if away(x / scale) > size:
        return None
    metres = " ".join(f"{v:.3f}" for v in x / scale)
    return (
        f"--target is in metres; {' '.join(f'{v:g}' for v in x)} looks like {unit}: "
        f"did you mean --target {metres}?"
    )


CAMERA_BIAS_MARGIN_M = 0.1
"""The up-front workspace check's tolerance for a camera-trained skill, metres: its workspace
is where the cameras see the demonstrated endpoints (the paper's bias: ~6 cm off the true
ones), the target is a true position; the controller checks the seen target during the run."""


def _workspace_problem(skill: Any, points_m: Any, margin_m: float = 0.0) -> str | None:
    """Why a target (or the first of a path's waypoints) is outside the skill's workspace, or None.

    ``margin_m``: a target at most this far outside is let through.
    """
    import numpy as np

    pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
    dist = np.asarray(skill.workspace.signed_distance(pts), dtype=float).reshape(-1)
    outside = np.flatnonzero(~(dist <= margin_m))
    if outside.size == 0:
        return None
    i = int(outside[0])
    lo, hi = np.asarray(skill.workspace.bounds(), dtype=float)
    which = "--target" if len(pts) == 1 else f"waypoint {i + 1} of --moving"
    message = (
        "{} ({:.3f}, {:.3f}, {:.3f}) m is {:.0f} mm outside the skill's workspace "
        "(box ({:.3f}, {:.3f}, {:.3f}) .. ({:.3f}, {:.3f}, {:.3f}) m)".format(
            which, *pts[i], float(dist[i]) * 1e3, *lo, *hi
        )
    )
    hint = _unit_hint(pts[i], skill.workspace)
    return f"{message}; {hint}" if hint else f"{message}; pass --extrapolate to reach for it anyway"


class _Extrapolating:
    """A skill that answers outside its workspace (``reach --extrapolate``).

    The controller asks only ``query``; every command it sends still passes the
    safety checks (joint limits, speed), so extrapolating changes the goal, not
    the safety.
    """

    def __init__(self, skill: Any) -> None:
        self._skill = skill

    def query(self, target_m: Any) -> Any:
        return self._skill.query(target_m, extrapolate=True)


def _overruns(log: Any, budget_s: float = TICK_BUDGET_S) -> dict[str, Any]:
    """Ticks over the budget: of the controller alone and with the estimator (count, max s)."""
    import numpy as np

    control = np.asarray(log.control_s, dtype=float)
    estimate = np.nan_to_num(np.asarray(log.estimate_s, dtype=float), nan=0.0)
    known = np.isfinite(control)
    c = control[known]
    total = c + estimate[: control.size][known]
    out: dict[str, Any] = {"ticks": int(c.size)}
    for name, v in (("controller", c), ("with_estimator", total)):
        over = v[v > budget_s]
        out[name] = (int(over.size), float(over.max()) if over.size else None)
    return out


@main.command()
@_skill_option(click.Path(exists=True, file_okay=False), "A skill saved by `gpdmp learn`.")
@_target_option("Static ball position in the robot's base frame, metres.")
@click.option(
    "--moving",
    "moving_path",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    metavar="FILE",
    help="CSV of ball waypoints: header time_s,x_m,y_m,z_m, then one row per waypoint "
    "(seconds since the start, metres, base frame), linearly interpolated.",
)
@click.option(
    "--video",
    "video_path",
    type=click.Path(dir_okay=False),
    default=None,
    metavar="FILE",
    help="Write a GIF.",
)
@click.option(
    "--log",
    "log_path",
    type=click.Path(dir_okay=False),
    default=None,
    metavar="FILE",
    help="Reach log .npz/.json.",
)
@click.option(
    "--camera",
    type=click.Choice(["auto", "paper", "perfect", "oracle"]),
    default="auto",
    show_default=True,
    help="paper: the paper's imperfect camera model (pair it with a camera-trained skill, "
    "`gpdmp learn --camera`); perfect: exact camera model; oracle: no images, the true ball "
    "position; auto: paper for a camera-trained skill (or with --calibration), else perfect. "
    "An arm other than the HOAP-3 has no head: it sees the ball with the scene's fixed "
    "stereo pair (auto, perfect: its exact camera model) or uses the oracle (paper is the "
    "HOAP-3's head only).",
)
@click.option(
    "--calibration",
    "calibration_path",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    metavar="FILE",
    help="The cameras' calibration written by `gpdmp calibrate`: the estimator's believed "
    "rig (HOAP-3: its intrinsics with the paper's camera model; any other arm: the fixed "
    "pair's intrinsics and baseline from the left camera's place).",
)
@click.option(
    "--integrator",
    type=click.Choice(["euler", "rk4", "exact", "dmp"]),
    default="euler",
    show_default=True,
    help="DMP integrator at the control rate (dmp: the one the weights were fitted for).",
)
@click.option(
    "--vision-every",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    metavar="N",
    help="Run the vision every N ticks.",
)
@click.option(
    "--max-time",
    "max_time_s",
    type=_BoundedFloat(0.0, 3600.0, lo_open=True, unit="s"),
    default=REACH_MAX_TIME_S,
    show_default=True,
    metavar="SECONDS",
    help="Stop the run after this many seconds (at most 3600).",
)
@click.option(
    "--extrapolate",
    is_flag=True,
    help="Reach for a target outside the skill's workspace (default: refused before the "
    "simulator starts) or above its deviation threshold (default: a safe stop); the safety "
    "checks of every command stay on.",
)
@click.option(
    "--rerun",
    "rerun_target",
    default=None,
    metavar="FILE.rrd|spawn|URL",
    help="Log the reach to the Rerun viewer: an .rrd file, `spawn` (start a viewer) or a "
    "rerun+http:// URL of a running one. The arm's links, the ball, the planned and executed "
    "hand paths, the GP's deviation as an ellipsoid around each goal, the camera images. "
    "Needs `pip install gpdmp[viz]`.",
)
@_flag_option("--view", "Watch the simulation in MuJoCo's interactive viewer (needs a display).")
@_robot_options(
    "Default: the built-in arm the skill was learned for, else hoap3. The HOAP-3 is the "
    "paper's simulated humanoid (cameras in its head); any other arm is simulated from its "
    "description with a fixed stereo pair. A skill learned for other joints is refused."
)
@_quiet_option()
def reach(
    skill_path: str,
    target: tuple[float, float, float] | None,
    moving_path: str | None,
    video_path: str | None,
    log_path: str | None,
    camera: str,
    calibration_path: str | None,
    integrator: str,
    vision_every: int,
    max_time_s: float,
    extrapolate: bool,
    rerun_target: str | None,
    view: bool,
    robot_spec: str | None,
    tip: str | None,
) -> None:
    """Reach for a ball in the MuJoCo simulator: look, reach, follow, grasp, return.

    Prints the outcome, the grasp, the final hand error (mm), the per-tick
    timing and the ticks over the 8.33 ms budget. A target outside the skill's
    workspace is refused before the simulator starts (--extrapolate reaches for
    it). Exit code 0 when the reach was done, 1 when the controller stopped
    safely (the reason is printed), 2 on bad input.
    """
    import numpy as np

    from gpdmp.reach.controller import (
        KnownTargetEstimator,
        ReachConfig,
        ReachController,
        StereoEstimator,
        TargetPath,
    )
    from gpdmp.sim import MujocoRobot

    if (target is None) == (moving_path is None):
        raise UserError("give exactly one of --target X Y Z or --moving FILE")
    # check the outputs before the run, not after it
    if video_path is not None:
        _check_output_file(video_path, "--video", (".gif",))
    if log_path is not None:
        _check_output_file(log_path, "--log", (".npz", ".json"))
    rerun_file, rerun_spawn, rerun_url = _rerun_sink(rerun_target)
    if view:
        _check_display()
    calibration = None
    if calibration_path is not None:
        if camera in ("perfect", "oracle"):
            raise UserError(
                f"--calibration is the believed camera model; --camera {camera} does not use "
                "one (use --camera auto or paper)"
            )
        from gpdmp.perception import StereoCalibration

        calibration = StereoCalibration.load(calibration_path)
    path = TargetPath.static(target) if target is not None else TargetPath.from_csv(moving_path)
    # a skill learned with --refine refines again through its robot's kinematics
    skill, arm, _ = _load_skill_for_robot(skill_path, robot_spec, tip, required=True)
    camera_trained = (
        skill.settings.get("queries", getattr(skill, "query_kind", "endpoint")) == "camera_endpoint"
    )
    margin_m = CAMERA_BIAS_MARGIN_M if camera_trained else 0.0
    if not extrapolate:  # at once, not after the simulator has searched for seconds
        problem = _workspace_problem(skill, path.points_m, margin_m)
        if problem is not None:
            raise UserError(problem)
    hoap3 = _is_hoap3(arm)
    if not hoap3 and camera == "paper":
        raise UserError(
            f"--camera paper is the HOAP-3's head camera model; the {arm.name} sees the ball "
            "with the fixed stereo pair (--camera perfect or auto) or uses --camera oracle"
        )
    if camera == "auto":
        camera = "paper" if hoap3 and (camera_trained or calibration is not None) else "perfect"
    if calibration is not None:
        model = f"{camera}, calibrated ({calibration_path})"
    else:
        model = camera
    click.echo(
        f"skill: {skill_path} ({'camera-seen' if camera_trained else 'kinematic'} endpoints); "
        f"camera model: {model}"
        + ("" if hoap3 or camera == "oracle" else " (the scene's fixed stereo pair)")
        + ("" if hoap3 else f"; robot: {arm.name}")
    )
    if camera == "paper" and not camera_trained:
        click.echo(
            "note: the paper's imperfect cameras with a skill learned on kinematic endpoints: "
            "expect the camera bias (several cm) in the hand error"
        )
    if extrapolate and _workspace_problem(skill, path.points_m) is not None:
        click.echo("note: the target is outside the skill's workspace: extrapolating")
    config = ReachConfig(
        integrator=integrator, estimate_every_ticks=vision_every, max_time_s=max_time_s
    )
    view_every = 4 if video_path else 0
    frames_every = 12 if rerun_target else 0  # eye images for the Rerun recording
    with _step("starting the simulator"):
        if hoap3:
            robot = MujocoRobot(record_view_every=view_every, record_frames_every=frames_every)
        else:
            from gpdmp.sim import MujocoArmRobot

            robot = MujocoArmRobot(
                arm, record_view_every=view_every, record_frames_every=frames_every
            )
    ball_held: bool | None = None
    try:
        robot.set_ball_path(path.position)
        truth = lambda r: r.ball_position()  # noqa: E731
        if camera == "oracle":
            estimator = KnownTargetEstimator(path)
        elif not hoap3:
            from gpdmp.perception import FixedStereoEstimator, FixedStereoRig

            if calibration is not None:
                rig = FixedStereoRig.from_calibration(calibration, robot.camera_pose("left"))
            else:
                rig = FixedStereoRig.from_robot(robot)
            estimator = FixedStereoEstimator(rig)
        else:
            rig = None
            if calibration is not None:
                from gpdmp.perception import VisionErrorModel

                rig = VisionErrorModel(calibration=calibration).rig(robot.kinematics)
            elif camera == "perfect":
                from gpdmp.perception import VisionErrorModel

                rig = VisionErrorModel.perfect().rig(robot.kinematics)
            estimator = StereoEstimator(rig, kinematics=robot.kinematics, truth=truth)
        asked = _Extrapolating(skill) if extrapolate else skill
        controller = ReachController(robot, asked, estimator, config, truth=truth)
        with _step("reaching (simulated 120 Hz control)"):
            if view:
                from gpdmp.apps.viz import viewing

                with viewing(robot):
                    outcome = controller.run()
            else:
                outcome = controller.run()
        ball_held = bool(getattr(robot, "ball_held", False))
        with _step("writing the outputs"):
            if log_path:
                controller.log.save(log_path)
            if video_path:
                robot.recording().write_gif(video_path)
            logged = None
            if rerun_target is not None:
                from gpdmp.apps.viz import goal_answers, log_reach

                logged = log_reach(
                    controller.log,
                    robot.kinematics,
                    rerun_file,
                    images=robot.recording(),
                    skill_answer=goal_answers(controller.log, skill),
                    spawn=rerun_spawn,
                    connect=rerun_url,
                )
    finally:
        robot.close()
    reason = str(outcome.reason).replace("extrapolate=True", "--extrapolate")
    status = "done" if outcome.success else f"STOPPED ({outcome.stop_kind}): {reason}"
    click.echo(f"outcome: {status}")
    for event in controller.log.events:
        if "phase" in event:
            click.echo(f"  {event['time_s']:6.3f} s  {event['phase']}")
    if outcome.target_m is not None:
        click.echo("target estimate: ({:.4f}, {:.4f}, {:.4f}) m".format(*outcome.target_m))
    click.echo(f"goal changes during the reach: {outcome.goal_changes}")
    click.echo(f"grasp: {'the ball is held' if ball_held else 'the ball is NOT held'}")
    if outcome.final_error_m is not None:
        click.echo(f"final hand error: {outcome.final_error_m * 1e3:.1f} mm (to the true ball)")
    if outcome.final_error_to_estimate_m is not None:
        click.echo(
            f"final hand error to the estimate: {outcome.final_error_to_estimate_m * 1e3:.1f} mm"
        )
    _echo_block(outcome.timing.table())
    over = _overruns(controller.log)
    budget_ms = TICK_BUDGET_S * 1e3

    def overrun(n: int, worst: float | None) -> str:
        return f"{n} (max {worst * 1e3:.2f} ms)" if worst is not None else "0"

    click.echo(
        f"ticks over the {budget_ms:.2f} ms budget: controller {overrun(*over['controller'])} "
        f"of {over['ticks']}; with the estimator {overrun(*over['with_estimator'])}"
    )
    if log_path:
        click.echo(f"wrote {log_path}")
    if video_path:
        click.echo(f"wrote {video_path}")
    if logged is not None:
        where = rerun_file if rerun_file is not None else rerun_target
        click.echo(f"logged {logged.ticks} ticks and {logged.goals} goals to Rerun ({where})")
    error = (
        f", final hand error {outcome.final_error_m * 1e3:.1f} mm"
        if outcome.final_error_m is not None
        else ""
    )
    _summary(
        "reach",
        ("done" if outcome.success else f"stopped ({outcome.stop_kind})")
        + f", ball {'held' if ball_held else 'not held'}{error}, "
        f"{over['controller'][0]} controller ticks over {budget_ms:.2f} ms",
    )
    if not np.isfinite(outcome.timing.control_median_s) or not outcome.success:
        sys.exit(1)


def _rerun_sink(target: str | None) -> tuple[str | None, bool, str | None]:
    """``--rerun``: (file, spawn, url); the SDK and the file are checked before the run."""
    if target is None:
        return None, False, None
    from gpdmp.apps.viz import check_rerun_output

    if target == "spawn":
        check_rerun_output(None)
        return None, True, None
    if target.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        check_rerun_output(None)
        return None, False, target
    if not target.endswith(".rrd"):
        raise UserError(f"--rerun takes FILE.rrd, spawn or a rerun+http:// URL, got {target!r}")
    _check_output_file(target, "--rerun", (".rrd",))
    check_rerun_output(target)
    return target, False, None


def _check_display() -> None:
    """``--view`` needs a display: say so before the run, not after it."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UserError("--view needs a display (DISPLAY or WAYLAND_DISPLAY is not set)")


# ----------------------------------------------------------------------------- skill
def _follow_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``learn --follow``: keep learning as demonstrations arrive (gpdmp.learning.follow)."""
    for option in reversed(
        [
            click.option(
                "--follow",
                is_flag=True,
                help="Keep the skill current: poll the database, add new demonstrations "
                "incrementally and publish each new skill atomically (--out becomes a link to "
                "the newest version in OUT.versions/). Ends on Ctrl-C, --max-updates or "
                "--stop-file.",
            ),
            click.option(
                "--poll",
                "poll_s",
                type=_BoundedFloat(0.0, 3600.0, lo_open=True, unit="s"),
                default=1.0,
                show_default=True,
                help="--follow: seconds between polls.",
            ),
            click.option(
                "--refit-drop",
                type=_BoundedFloat(0.0, 1e9, unit="nats"),
                default=0.05,
                show_default=True,
                help="--follow: refit the hyperparameters when the log marginal likelihood per "
                "training value drops by more than this since the last fit.",
            ),
            click.option(
                "--max-updates",
                type=click.IntRange(1, None),
                default=None,
                help="--follow: stop after this many published skills.",
            ),
            click.option(
                "--stop-file",
                type=click.Path(dir_okay=False),
                default=None,
                help="--follow: stop when this file exists.",
            ),
        ]
    ):
        f = option(f)
    return f


def _follow(skill: Any, db_path: str, out_path: str, task: str | None, opts: dict) -> None:
    """Publish ``skill`` and follow the database (``learn --follow``) until stopped."""
    from gpdmp.learning.follow import follow_database, publish_skill

    publish_skill(skill, out_path, 0)
    click.echo(f"following {db_path}: published {skill.n_demos} demonstrations at {out_path}")

    def done(s: Any, path: Path) -> None:
        click.echo(f"published {s.n_demos} demonstrations -> {path}")

    updates = follow_database(
        db_path,
        out_path,
        skill=skill,
        task=task,
        poll_s=opts["poll_s"],
        refit_drop=opts["refit_drop"],
        max_updates=opts["max_updates"],
        stop_file=opts["stop_file"],
        on_publish=done,
        on_event=lambda msg: click.echo(msg, err=True),
    )
    n_refit = sum(u.refit for u in updates)
    click.echo(f"stopped after {len(updates)} updates ({n_refit} refits); {out_path} is current")


@main.command()
@_db_option("Movement database (SQLite).")
@_out_option("out_path", "Skill folder to write.", required=True, type=click.Path(file_okay=False))
@_flag_option("--camera", "Learn from the camera-seen endpoints instead of the kinematic ones.")
@click.option(
    "--hyperparameters",
    type=click.Choice(["per_group", "shared", "per_output"]),
    default="per_group",
    show_default=True,
    help="Which DMP parameters share GP hyperparameters.",
)
@click.option(
    "--n-basis",
    type=click.IntRange(1, 1000),
    default=25,
    show_default=True,
    help="Basis functions per joint.",
)
@click.option(
    "--refine",
    is_flag=True,
    help="Opt-in kinematic refinement through the robot's kinematics (`gpdmp query` and "
    "`gpdmp reach` then refine too). HOAP-3: the GP also predicts the hand endpoint and each "
    "query corrects the goal by Gauss-Newton steps until the hand is at the target. Any other "
    "arm: the calibrated refinement (the GP also predicts where the kinematic model puts the "
    "hand, and the goal is refined in the model towards that prediction, so that the model's "
    "own error, a real robot's imperfect description, is calibrated by the demonstrations).",
)
@_robot_options(
    "Default: the built-in arm with the database's joints (else an unnamed robot, recorded "
    "by its joint names). With --robot only the demonstrations with its joints are learned."
)
@click.option(
    "--task",
    default=None,
    metavar="NAME",
    help="Learn only from the demonstrations of this task (`gpdmp db info` lists them).",
)
@_gp_mean_option()
@click.option(
    "--context",
    type=click.Choice(["position", "position_yaw", "pose"]),
    default="position",
    show_default=True,
    help="Task parameters of the query: the position (the paper), position and tool yaw, or "
    "position and full tool rotation (from the robot's kinematics, else the demonstrations' "
    "metadata final_yaw_rad / final_quat_wxyz); query with --yaw or --quat.",
)
@_follow_options
@_quiet_option()
def learn(
    db_path: str,
    out_path: str,
    camera: bool,
    hyperparameters: str,
    n_basis: int,
    refine: bool,
    robot_spec: str | None,
    tip: str | None,
    task: str | None,
    gp_mean: str,
    context: str,
    **follow_opts: Any,
) -> None:
    """Learn a reaching skill from every demonstration of a database (paper Sec. IV).

    The skill records the robot it was learned for (name, joint names, a hash of
    its kinematic description); `gpdmp query` and `gpdmp reach` refuse another
    robot. The GP's mean is linear for the HOAP-3 and constant for any other arm
    (--gp-mean).
    """
    import time

    from gpdmp.learning.skill import Skill

    _check_output_folder(out_path, "--out")  # before the learning, and creating nothing
    if Path(out_path).is_dir() and any(Path(out_path).iterdir()):
        if not (Path(out_path) / "skill.json").is_file():
            raise UserError(f"--out {out_path!r} is a folder that is not a saved gpdmp skill")
    demos, arm, skipped = _database_robot(
        db_path, robot_spec, tip, need_arm=refine, what="learn from", task=task
    )
    left_out = 0
    if camera:  # the demonstrations the cameras did not see are left out, as in the paper
        demos, left_out = _camera_demos(demos, db_path)
    if len(demos) < 2:
        raise UserError(f"the database holds {len(demos)} demonstrations; a skill needs 2")
    query = "camera_endpoint" if camera else "endpoint"
    kwargs: dict[str, Any] = {}
    gp_options = _gp_options(gp_mean, arm)
    if gp_options is not None:
        kwargs["gp_options"] = gp_options
    if arm is not None:
        kwargs["robot"] = arm
    if context != "position":
        if refine:
            raise UserError("--refine is for position skills; --context learns the orientation")
        kwargs["context"] = context
    start = time.perf_counter()
    with _step(f"learning from {len(demos)} demonstrations"):
        if refine and not _is_hoap3(arm):
            skill = _calibrated_skill(demos, arm, query, n_basis, hyperparameters, kwargs)
        else:
            if refine:
                from gpdmp.robot.hoap3 import HOAP3

                kwargs["kinematics"] = HOAP3()
            skill = Skill.from_demonstrations(
                demos,
                query=query,  # type: ignore[arg-type]
                n_basis=n_basis,
                hyperparameters=hyperparameters,  # type: ignore[arg-type]
                **kwargs,
            )
    if follow_opts.pop("follow"):
        return _follow(skill, db_path, out_path, task, follow_opts)
    with _step("saving the skill"):
        skill.save(out_path)
    took = time.perf_counter() - start
    if left_out:
        click.echo(f"note: {left_out} demonstrations have no camera-seen endpoint: left out")
    lo, hi = skill.workspace.bounds()
    on = ""
    if skill.refine:
        on = "; kinematic refinement on" + (
            " (calibrated)" if skill.settings.get("refinement") == "calibrated" else ""
        )
    record = skill.robot
    who = "an unnamed robot" if record is None or record.name is None else record.name
    click.echo(
        f"learned {skill.n_demos} demonstrations ({skill.layout.n_params} parameters each) "
        f"in {took:.1f} s; query: {query}{on}"
    )
    mean = skill.settings.get("gp_options", {}).get("mean", "linear")
    click.echo(
        f"robot: {who}, {_describe_joints(skill.joint_names)}; GP mean: {mean}"
        + (f"; skipped {skipped} demonstrations of other joints" if skipped else "")
    )
    click.echo(
        "workspace: {} ellipsoids, {} planes, box ({:.3f}, {:.3f}, {:.3f}) .. ({:.3f}, {:.3f}, {:.3f}) m".format(
            skill.workspace.n_ellipsoids, skill.workspace.plane_normals.shape[0], *lo, *hi
        )
    )
    click.echo(f"wrote {out_path}")
    _summary("learn", f"a skill of {skill.n_demos} demonstrations ({query}) written to {out_path}")


def _calibrated_skill(
    demos: list[Any],
    arm: Any,
    query: str,
    n_basis: int,
    hyperparameters: str,
    kwargs: dict[str, Any],
) -> Any:
    """The calibrated refinement for any arm (the evaluation's ``gp_calibrated`` method).

    The GP learns the DMP parameters and where ``arm`` (the kinematic model)
    puts each demonstrated goal; a query refines the goal in the model towards
    the GP's prediction of that model position at the target
    (``query_kind="camera_endpoint"`` machinery of :class:`~gpdmp.learning.skill.Skill`).
    """
    import numpy as np

    from gpdmp.learning.skill import Skill, _demo_query, _fit_demo

    queries = np.stack([_demo_query(d, query) for d in demos])
    ends = np.stack([_demo_query(d, "endpoint") for d in demos])
    dmps = [_fit_demo(d, n_basis, {}) for d in demos]
    skill = Skill.from_dmps(
        queries,
        dmps,
        endpoints=ends,
        joint_names=tuple(demos[0].joint_names),
        hyperparameters=hyperparameters,  # type: ignore[arg-type]
        query_kind="camera_endpoint",
        demo_ids=[d.id for d in demos],
        kinematics=arm,
        **kwargs,
    )
    skill.settings["n_basis"] = int(n_basis)
    skill.settings["dmp_options"] = {}
    skill.settings["rate_hz"] = float(np.median([float(d.rate_hz) for d in demos]))
    skill.settings["queries"] = query
    skill.settings["refinement"] = "calibrated"
    return skill


@main.command()
@_skill_option(click.Path(exists=True, file_okay=False), "Skill folder (gpdmp learn).")
@_target_option("Target position, metres, base frame.", required=True)
@click.option(
    "--csv",
    "csv_path",
    type=click.Path(dir_okay=False),
    help="Write the joint trajectory (120 Hz) here.",
)
@click.option(
    "--json", "as_json", is_flag=True, help="Print goal, duration and deviations as JSON."
)
@click.option(
    "--extrapolate",
    is_flag=True,
    help="Answer outside the workspace / above the deviation threshold.",
)
@click.option(
    "--rate",
    type=_BoundedFloat(1.0, 10_000.0, unit="Hz"),
    default=None,
    show_default="the skill's demonstrations' rate, else 120",
    help="Trajectory rate of --csv, Hz (1 to 10000).",
)
@click.option(
    "--yaw",
    "yaw_deg",
    type=_BoundedFloat(-360.0, 360.0, unit="deg"),
    default=None,
    help="The hand's yaw about the vertical, degrees (a skill learned with an orientation).",
)
@click.option(
    "--quat",
    "quat",
    type=float,
    nargs=4,
    default=None,
    metavar="W X Y Z",
    help="The hand's rotation as a quaternion (a skill learned with an orientation).",
)
@_robot_options(
    "Default: the built-in arm the skill was learned for, else hoap3. A skill learned for "
    "other joints is refused."
)
def query(
    skill_path: str,
    target: tuple[float, float, float],
    csv_path: str | None,
    as_json: bool,
    extrapolate: bool,
    rate: float | None,
    yaw_deg: float | None,
    quat: tuple[float, float, float, float] | None,
    robot_spec: str | None,
    tip: str | None,
) -> None:
    """Predict the movement that reaches a target: goal angles, duration, trajectory.

    Also prints where the robot's kinematics put the hand at the predicted goal
    and its distance from the target (mm), when the skill's robot is known, with
    the hand's yaw and its predicted deviation (mm). A skill learned with an
    orientation (context position_yaw or pose) needs --yaw or --quat.
    """
    import json

    import numpy as np

    from gpdmp.errors import OutsideWorkspaceError, UncertainQueryError

    if csv_path is not None:
        _check_output_file(csv_path, "--csv")
    # a skill learned with --refine refines again through its robot's kinematics
    skill, arm, known = _load_skill_for_robot(skill_path, robot_spec, tip, required=False)
    if yaw_deg is not None and quat is not None:
        raise UserError("give the hand's orientation as --yaw or --quat, not both")
    context = getattr(skill, "context", "position")
    if context == "position" and (yaw_deg is not None or quat is not None):
        raise UserError(
            f"{skill_path!r} was learned from positions only: it takes no "
            f"{'--yaw' if yaw_deg is not None else '--quat'} (learn it with --context "
            "position_yaw or pose)"
        )
    if context in ("position_yaw", "pose") and yaw_deg is None and quat is None:
        raise UserError(
            f"{skill_path!r} was learned with the context {context}: give the hand's "
            "orientation with --yaw DEG or --quat W X Y Z"
        )
    if context == "keys":
        raise UserError(
            f"{skill_path!r} was learned with the metadata keys {list(skill.context_keys)} as "
            "context; query it from Python (Skill.query(..., context=...))"
        )
    orientation: dict[str, Any] = {}
    if yaw_deg is not None:
        orientation["yaw_rad"] = float(np.deg2rad(yaw_deg))
    if quat is not None:
        if not (np.all(np.isfinite(quat)) and 0.5 < float(np.linalg.norm(quat)) < 2.0):
            raise UserError(
                f"--quat {' '.join(map(str, quat))}: not a unit quaternion (w, x, y, z)"
            )
        orientation["quat_wxyz"] = np.asarray(quat, dtype=float)
    try:
        answer = skill.query(np.array(target, dtype=float), extrapolate=extrapolate, **orientation)
    except (OutsideWorkspaceError, UncertainQueryError) as exc:
        message = str(exc).replace("extrapolate=True", "--extrapolate")
        hint = _unit_hint(np.array(target, dtype=float), skill.workspace)
        raise UserError(message + (f"; {hint}" if hint else "")) from exc
    if rate is None:
        rate = float(skill.settings.get("rate_hz", 120.0))
    n_joints = len(skill.joint_names)
    goal = np.asarray(answer.goal, dtype=float)
    if goal.shape != (n_joints,) or not np.all(np.isfinite(goal)):
        raise UserError(
            f"{skill_path!r}: the predicted goal has shape {goal.shape} for {n_joints} "
            "joints or is not finite: the skill's files are inconsistent"
        )
    if csv_path is not None:
        traj = answer.dmp.trajectory(1.0 / rate)
        t, y = np.asarray(traj.t, dtype=float), np.asarray(traj.y, dtype=float)
        if y.ndim != 2 or y.shape != (t.shape[0], n_joints):
            raise UserError(
                f"{skill_path!r}: the trajectory has shape {y.shape} but the skill names "
                f"{n_joints} joints (its start or goal was edited?); nothing was written"
            )
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(t))):
            raise UserError(f"{skill_path!r}: the trajectory is not finite; nothing was written")
        data = np.column_stack([t, y])
        header = ",".join(["time_s", *(f"{n}_rad" for n in skill.joint_names)])
        from gpdmp._io import atomic_write

        with atomic_write(csv_path, "w", encoding="utf-8", newline="") as fh:
            np.savetxt(fh, data, delimiter=",", header=header, comments="", fmt="%.9g")
    hand = None
    if known:
        hand = np.asarray(arm.forward_kinematics(goal), dtype=float).reshape(3)
        deviation_mm = float(np.linalg.norm(hand - np.asarray(target, dtype=float))) * 1e3
    if as_json:
        out = answer.to_dict()
        out.pop("dmp")
        out["joint_names"] = list(skill.joint_names)
        if hand is not None:
            out["robot"] = str(arm.name)
            out["hand_m"] = hand.tolist()
            out["hand_deviation_mm"] = deviation_mm
        click.echo(json.dumps(out, indent=1))
    else:
        goal = ", ".join(
            f"{n}={v:+.4f}" for n, v in zip(skill.joint_names, answer.goal, strict=True)
        )
        click.echo(
            "target ({:.3f}, {:.3f}, {:.3f}) m {}".format(
                *target,
                "inside the workspace" if answer.inside else "OUTSIDE the workspace (extrapolated)",
            )
        )
        click.echo(f"goal (rad): {goal}")
        click.echo(f"goal std (rad): max {answer.goal_std_rad.max():.4f}")
        click.echo(f"duration: {answer.duration_s:.3f} s (std {answer.duration_std_s:.3f} s)")
        if hand is not None:
            click.echo(
                "hand at the goal ({}): ({:.4f}, {:.4f}, {:.4f}) m, {:.2f} mm from the "
                "target".format(arm.name, *hand, deviation_mm)
            )
        yaw_out = getattr(answer, "yaw_rad", None)
        if yaw_out is not None:
            want = orientation.get("yaw_rad")
            if want is None and "quat_wxyz" in orientation:
                from gpdmp.core import rotation as rot

                want = float(rot.yaw_of(rot.to_matrix(orientation["quat_wxyz"])))
            miss = ""
            if want is not None:
                from gpdmp.core.rotation import yaw_difference

                miss = f", {abs(np.rad2deg(float(yaw_difference(yaw_out, want)))):.2f} deg from the wanted yaw"
            click.echo(f"hand yaw at the goal: {np.rad2deg(yaw_out):.2f} deg{miss}")
        hand_std = getattr(answer, "hand_std_m", None)
        if hand_std is not None:
            click.echo(f"hand deviation (1 sigma, worst direction): {hand_std * 1e3:.2f} mm")
    if csv_path is not None:
        click.echo(f"wrote {csv_path}", err=as_json)


# --------------------------------------------------------------------------- gpdmp evaluate


MAX_SWEEP_VALUES = 50
"""Most values in ``--jitters`` or ``--seeds``."""


def _number_list(text: str, option: str, *, integer: bool) -> tuple[float, ...] | tuple[int, ...]:
    """``0,3,5`` -> (0.0, 3.0, 5.0) (or ints); each finite and >= 0; at most 50 values."""
    values: list[Any] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            v = int(part) if integer else float(part)
        except ValueError:
            kind = "an integer" if integer else "a number"
            raise UserError(f"{option}: {part!r} is not {kind} (e.g. {option} 0,1,2)") from None
        if not math.isfinite(v) or v < 0:
            raise UserError(f"{option}: {part!r} must be a finite number >= 0")
        values.append(v)
    if not values:
        raise UserError(f"{option}: give at least one value (e.g. {option} 0,1,2)")
    if len(values) > MAX_SWEEP_VALUES:
        raise UserError(f"{option}: at most {MAX_SWEEP_VALUES} values, got {len(values)}")
    return tuple(values)


def _camera_demos(demos: list[Any], db_path: str) -> tuple[list[Any], int]:
    """The demonstrations with a camera-seen endpoint (the others are left out, as the paper did).

    None at all: the vision step has not run, and the error says how to run it.
    """
    seen = [d for d in demos if getattr(d, "camera_endpoint", None) is not None]
    if demos and not seen:
        raise UserError(
            f"{db_path}: no demonstration has a camera-seen endpoint; run the vision step "
            f"first: gpdmp locate --db {db_path} --calibration FILE"
        )
    return seen, len(demos) - len(seen)


@main.command()
@_db_option("Movement database (SQLite); not with --sweep.", required=False)
@_out_option(
    "out_dir",
    "Folder for the figures and evaluation.json (sweep.json with --sweep).",
    default="evaluation",
    show_default=True,
    type=click.Path(file_okay=False),
)
@_flag_option("--quick", "Fewer held-out targets, coarser learning curve.")
@_seed_option("Seed of the held-out targets and the random order.")
@_flag_option(
    "--camera", "Learn from the camera-seen endpoints (errors stay against the true ones)."
)
@click.option("--no-curve", is_flag=True, help="Skip the learning curve.")
@click.option(
    "--heldout",
    "n_heldout",
    type=click.IntRange(0, 10_000),
    default=None,
    metavar="N",
    help="Number of held-out targets [default: 60, 20 with --quick; 30 with --sweep].",
)
@click.option(
    "--teacher",
    "teacher_path",
    default=None,
    metavar="FILE",
    type=click.Path(exists=True, dir_okay=False),
    help="The teacher of the demonstrations (a TeachingConfig JSON file, as for `gpdmp teach "
    "--teacher`): it also demonstrates the held-out targets (HOAP-3; with --sweep: the "
    "teacher of every setting but the swivel jitter).",
)
@click.option(
    "--exact-model",
    is_flag=True,
    help="Give the methods that use a kinematic model the true arm (default: an imperfect "
    "model, as a real robot's description is).",
)
@click.option(
    "--sweep",
    type=click.Choice(["swivel"]),
    default=None,
    help="swivel: teach the paper's set at each --jitters swivel jitter and each --seeds seed, "
    "evaluate each (HOAP-3), print the table and write sweep.json (no --db).",
)
@click.option(
    "--jitters",
    default="0,3,5,10,15",
    show_default=True,
    metavar="DEG,...",
    help="--sweep swivel: the teacher's elbow-swivel jitters, degrees.",
)
@click.option(
    "--seeds",
    default="0,1,2",
    show_default=True,
    metavar="N,...",
    help="--sweep swivel: the seeds (each teaches its own set).",
)
@_robot_options(
    "Default: the built-in arm with the database's joints. It scores every method; the "
    "methods that use a kinematic model get an imperfect model of it (joint offsets ~1 deg, "
    "lengths ~2 mm off, seeded by --seed), as a real robot's description is."
)
@_gp_mean_option()
@_quiet_option()
def evaluate(
    db_path: str | None,
    out_dir: str,
    quick: bool,
    seed: int,
    camera: bool,
    no_curve: bool,
    n_heldout: int | None,
    teacher_path: str | None,
    exact_model: bool,
    sweep: str | None,
    jitters: str,
    seeds: str,
    robot_spec: str | None,
    tip: str | None,
    gp_mean: str,
) -> None:
    """Reaching error of the GP skill and of baselines (LOO, held-out targets, learning curve).

    Prints the table and writes fig2_demonstrations.png, fig4_workspace.png,
    learning_curve.png (and fig7_camera_shift.png with --camera) and
    evaluation.json to --out. For an arm other than the HOAP-3 the held-out
    targets are demonstrated by that arm's teacher (gpdmp.teach.arm), and the
    redundancy methods get their rows (gp_calibrated, gp_canonical,
    gp_canonical_calibrated). --sweep swivel measures the sensitivity to the
    teacher instead (no --db).
    """
    import json

    from gpdmp._io import atomic_write_text
    from gpdmp.apps import plots
    from gpdmp.apps.evaluation import evaluate_skill, hand_paths

    teacher = _teacher_config(teacher_path, False)
    if sweep is not None:
        _evaluate_sweep(
            db_path, out_dir, jitters, seeds, n_heldout, teacher, exact_model, robot_spec, camera
        )
        return
    if db_path is None:
        raise UserError(
            "missing option --db FILE (the movement database; see 'gpdmp evaluate --help')"
        )
    out = _check_output_folder(out_dir, "--out")  # before the long computation
    demos, arm, skipped = _database_robot(db_path, robot_spec, tip, need_arm=True, what="evaluate")
    left_out = 0
    if camera:  # before anything is written: no empty output folder on this error
        demos, left_out = _camera_demos(demos, db_path)
    if len(demos) < 4:
        raise UserError(f"the database holds {len(demos)} demonstrations; the evaluation needs 4")
    if teacher is not None and arm is not None and not _is_hoap3(arm):
        raise UserError(
            f"--teacher is the HOAP-3's teacher; the {arm.name}'s held-out targets are "
            "demonstrated by gpdmp.teach.arm"
        )
    query = "camera_endpoint" if camera else "endpoint"
    kwargs: dict[str, Any] = {}
    gp_options = _gp_options(gp_mean, arm)
    if gp_options is not None:
        kwargs["gp_options"] = gp_options
    if teacher is not None:
        kwargs["teacher"] = teacher
    kinematics = None
    if arm is not None and not _is_hoap3(arm):
        from gpdmp.robot.redundancy import imperfect_model
        from gpdmp.teach.arm import heldout_teacher

        kinematics = arm
        kwargs["kinematics"] = arm
        kwargs["model_kinematics"] = imperfect_model(arm, seed)
        kwargs["heldout_teacher"] = heldout_teacher(arm)
    if exact_model:
        kwargs["model_kinematics"] = "exact"
    if arm is not None and (robot_spec is not None or not _is_hoap3(arm)):
        mean = (gp_options or {}).get("mean", "linear")
        click.echo(
            f"robot: {arm.name}, {_describe_joints(tuple(arm.joint_names))}; GP mean: {mean}"
            + (f"; skipped {skipped} demonstrations of other joints" if skipped else "")
        )
    if left_out:
        click.echo(f"note: {left_out} demonstrations have no camera-seen endpoint: left out")
    with _progress() as bar:
        result = evaluate_skill(
            demos,
            seed=seed,
            quick=quick,
            query=query,
            n_heldout=n_heldout,
            curve_sizes=() if no_curve else None,
            progress=lambda stage, done, total: bar.update(f"evaluating: {stage}", done, total),
            **kwargs,
        )
    _echo_block(result.table())
    with _step("writing the figures"), _created_folder(out):  # removed again if nothing written
        written = [
            plots.plot_demonstrations_3d(
                hand_paths(demos, kinematics), out / "fig2_demonstrations.png"
            ),
        ]
        written.append(
            plots.plot_workspace(
                result.loo_queries_m, result.skill.workspace, out / "fig4_workspace.png"
            )
        )
        if result.curves:
            written.append(plots.plot_learning_curve(result.curves, out / "learning_curve.png"))
        if camera:
            written.append(
                plots.plot_camera_shift(
                    result.loo_targets_m, result.loo_queries_m, out / "fig7_camera_shift.png"
                )
            )
        atomic_write_text(out / "evaluation.json", json.dumps(result.to_dict(), indent=1))
        written.append(out / "evaluation.json")
    for p in written:
        click.echo(f"wrote {p}")
    gp = result.methods.get("gp")
    score = ""
    if gp is not None:
        parts = [
            f"{name} mean {v:.1f} mm"
            for name, v in (("held-out", gp.heldout.mean_error_mm), ("LOO", gp.loo.mean_error_mm))
            if v is not None and math.isfinite(v)
        ]
        score = f"; GP {', '.join(parts)}" if parts else ""
    _summary("evaluate", f"{len(demos)} demonstrations{score}; {len(written)} files in {out}")


def _evaluate_sweep(
    db_path: str | None,
    out_dir: str,
    jitters: str,
    seeds: str,
    n_heldout: int | None,
    teacher: Any | None,
    exact_model: bool,
    robot_spec: str | None,
    camera: bool,
) -> None:
    """``evaluate --sweep swivel``: :func:`gpdmp.apps.evaluation.swivel_sweep`, its table, sweep.json."""
    import json

    from gpdmp._io import atomic_write_text
    from gpdmp.apps.evaluation import swivel_sweep

    if db_path is not None:
        raise UserError("--sweep teaches its own demonstration sets: it takes no --db")
    if robot_spec is not None and robot_spec != "hoap3":
        raise UserError("--sweep swivel teaches the HOAP-3 (the paper's set): it takes no --robot")
    if camera:
        raise UserError("--sweep swivel scores the kinematic endpoints: it takes no --camera")
    jit = _number_list(jitters, "--jitters", integer=False)
    seed_list = _number_list(seeds, "--seeds", integer=True)
    if n_heldout == 0:
        raise UserError("--heldout must be at least 1 with --sweep")
    out = _check_output_folder(out_dir, "--out")  # before the long computation
    options: dict[str, Any] = {"n_heldout": 30 if n_heldout is None else n_heldout}
    if exact_model:
        options["model_kinematics"] = "exact"
    with _progress() as bar:
        stage = f"swivel sweep: {len(jit)} jitters x {len(seed_list)} seeds"
        bar.update(stage, 0, len(jit) * len(seed_list))
        result = swivel_sweep(jit, seed_list, base=teacher, progress=bar.counter(stage), **options)
    _echo_block(result.table())
    with _created_folder(out):
        path = out / "sweep.json"
        atomic_write_text(path, json.dumps(result.to_dict(), indent=1))
    click.echo(f"wrote {path}")
    _summary(
        "evaluate",
        f"swivel sweep of {len(jit)} jitters x {len(seed_list)} seeds written to {path}",
    )


def _teacher_options() -> _Decorator:
    """``--teacher FILE.json`` into ``teacher_path`` and ``--careful-teacher``."""

    def decorate(f: Callable[..., Any]) -> Callable[..., Any]:
        f = click.option(
            "--careful-teacher",
            is_flag=True,
            help="The careful teacher (TeachingConfig.careful(): a steady elbow swivel, "
            "little noise); HOAP-3 only.",
        )(f)
        return click.option(
            "--teacher",
            "teacher_path",
            default=None,
            metavar="FILE",
            type=click.Path(exists=True, dir_okay=False),
            help="The teacher's settings, a JSON file of TeachingConfig fields "
            "(TeachingConfig.to_json; missing fields: defaults); HOAP-3 only.",
        )(f)

    return decorate


def _teacher_config(teacher_path: str | None, careful: bool) -> Any | None:
    """The :class:`gpdmp.teach.hoap3.TeachingConfig` of ``--teacher`` / ``--careful-teacher`` (or None)."""
    if teacher_path is not None and careful:
        raise UserError("give --teacher FILE or --careful-teacher, not both")
    if teacher_path is None and not careful:
        return None
    from gpdmp.teach.hoap3 import TeachingConfig

    if careful:
        return TeachingConfig.careful()
    try:
        return TeachingConfig.from_json(teacher_path)  # type: ignore[arg-type]
    except GpdmpError as exc:
        detail = str(exc)
        raise UserError(
            detail if str(teacher_path) in detail else f"--teacher {teacher_path}: {detail}"
        ) from exc


@main.command(name="teach")
@_db_option("The movement database file (SQLite); created if missing.", exists=False)
@_seed_option("Seeds every draw.")
@click.option(
    "--append",
    is_flag=True,
    help="Add to a database that already holds demonstrations of the same joints "
    "(default: refuse).",
)
@_teacher_options()
@_robot_options(
    "Default: hoap3 (the paper's 148 targets). Any other arm: the paper's kind of layout "
    "(a plate of targets at four distances) placed in that arm's reachable workspace, "
    "demonstrated by gpdmp.teach.arm's synthetic kinesthetic teacher."
)
@click.option(
    "--grasp",
    type=click.Choice(["point", "top"]),
    default="point",
    show_default=True,
    help="point: the paper's reach to a point; top: the tool straight down at yaws within "
    "+-60 deg of the arm's front (arms with orientation, e.g. --robot panda); learn such a set "
    "with `gpdmp learn --context position_yaw`.",
)
@_quiet_option()
def teach_command(
    db_path: str,
    seed: int,
    append: bool,
    teacher_path: str | None,
    careful_teacher: bool,
    robot_spec: str | None,
    tip: str | None,
    grasp: str,
) -> None:
    """Create a demonstration set for the robot (HOAP-3: the paper's 148 targets).

    The demonstrations' joint names are the robot's own (e.g. panda_joint1 ...).
    --teacher FILE.json or --careful-teacher set the HOAP-3 teacher's settings
    (gpdmp.teach.hoap3.TeachingConfig: swivel, noise, speed ...).
    """
    from gpdmp.learning.database import MovementDatabase

    if tip is not None and robot_spec is None:
        raise UserError("--tip needs --robot (the description file the tip belongs to)")
    config = _teacher_config(teacher_path, careful_teacher)
    arm = _load_robot(robot_spec or "hoap3", tip)
    names = tuple(arm.joint_names)
    if config is not None and not _is_hoap3(arm):
        raise UserError(
            f"--teacher and --careful-teacher set the HOAP-3's teacher; the {arm.name} is "
            "taught by gpdmp.teach.arm"
        )
    if grasp == "top" and (_is_hoap3(arm) or not hasattr(arm, "tip_pose")):
        raise UserError(
            f"--grasp top needs an arm with a tool orientation (e.g. --robot panda), "
            f"not the {arm.name}"
        )

    def refuse_if_full(db: MovementDatabase) -> None:
        if len(db) and not append:
            raise UserError(
                f"{db_path} already holds {len(db)} demonstrations; pass --append to add to it"
            )
        other = [s for s in db.info().joint_sets if tuple(s) != names]
        if other:
            raise UserError(
                f"{db_path} holds demonstrations of {_describe_joints(tuple(other[0]))}, "
                f"not those of the robot {arm.name!r} ({_describe_joints(names)}); "
                "use another database"
            )

    if _is_url(db_path):  # a server database: create the tables if there are none
        with MovementDatabase(db_path) as db:
            refuse_if_full(db)
    elif Path(db_path).exists():  # check an existing database before the long teaching
        with MovementDatabase.open(db_path) as db:
            refuse_if_full(db)
    else:
        _check_output_file(db_path, "--db")
    if _is_hoap3(arm):
        from gpdmp.teach.hoap3 import teach_paper_set

        with _progress() as bar:
            bar.update("teaching the HOAP-3")
            result = teach_paper_set(
                seed=seed, config=config, progress=bar.counter("teaching the HOAP-3")
            )
    else:
        from gpdmp.teach.arm import ArmTeachingConfig, teach_arm_set

        with _step(f"teaching the {arm.name}"):
            result = teach_arm_set(arm, ArmTeachingConfig(grasp=grasp), seed=seed)
        if not result.demonstrations:
            raise UserError(
                f"the teacher could not demonstrate any target for the robot {arm.name!r} "
                f"({result.summary()}); nothing was written"
            )
    # the database file is created only now, so a failed teaching leaves none behind
    with _new_database(db_path), MovementDatabase(db_path) as db:
        refuse_if_full(db)
        ids = db.add_many(result.demonstrations)
        total = len(db)
    _echo_block(result.summary())
    for d in result.dropped:
        xyz = " ".join(f"{c:+.3f}" for c in d.position_m)
        click.echo(f"  dropped #{d.index} ({d.label}, {xyz} m): {d.reason}")
    if config is not None:
        click.echo(f"teacher: {'careful' if careful_teacher else teacher_path}")
    span = f" (ids {ids[0]}..{ids[-1]})" if ids else ""
    click.echo(f"stored {len(ids)} demonstrations{span}; {db_path} now holds {total}")
    if not _is_hoap3(arm):
        click.echo(f"joints: {', '.join(names)}")
    _summary("teach", f"{len(ids)} demonstrations of the {arm.name} stored in {db_path}")


# --------------------------------------------------------------------------- gpdmp experiment (issue 9)
def _arm_experiment(arm: Any, out_dir: str, quick: bool, seed: str, no_progress: bool) -> None:
    """``gpdmp experiment --robot ARM`` for an arm other than the HOAP-3 (issue 13)."""
    try:
        seed_value = int(seed)
    except ValueError:
        raise UserError(f"--seed must be an integer >= 0, got {seed!r}") from None
    if seed_value < 0:
        raise UserError(f"--seed must be an integer >= 0, got {seed_value}")
    from rich.console import Console
    from rich.table import Table

    from gpdmp.apps.arm_experiment import arm_table_rows, run_arm_experiment

    out = _check_output_folder(out_dir, "--out")
    with _created_folder(out, create=False):
        result = run_arm_experiment(
            arm, out_dir, quick=quick, seed=seed_value, progress=not no_progress
        )
    r = result.results
    table = Table(
        title=f"gpdmp experiment, {arm.name} ({'quick' if quick else 'full'}, seed {seed_value})"
    )
    table.add_column("quantity")
    table.add_column(f"gpdmp ({arm.name})", justify="right")
    for row in arm_table_rows(r):
        table.add_row(*row)
    console = Console(width=max(100, Console().width))
    console.print(table)
    console.print(
        f"wall time {r['total_wall_time_s']:.1f} s; "
        f"wrote {result.results_path} and {result.report_path}"
    )


@main.command(name="experiment")
@_out_option(
    "out_dir",
    "Output folder: database, calibration, skills, figures, GIF, results.json, report.md.",
    default="gpdmp-results",
    show_default=True,
    metavar="DIR",
)
@_flag_option("--quick", "The same pipeline, smaller (well under a minute).")
@_seed_option("Seeds every draw (integer >= 0).", type=None, default="0", metavar="N")
@click.option(
    "--calibration",
    "calibration_path",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    metavar="FILE",
    help="Use this calibration (`gpdmp calibrate`) instead of calibrating on rendered chessboards.",
)
@click.option("--no-progress", is_flag=True, help="No progress bars (as --quiet).")
@_quiet_option()
@_robot_options(
    "Default: hoap3, the paper's experiment; any other arm runs the same pipeline with "
    "its teacher, simulator and fixed stereo pair (gpdmp.apps.arm_experiment)."
)
def experiment_command(
    out_dir: str,
    quick: bool,
    seed: str,
    calibration_path: str | None,
    no_progress: bool,
    robot_spec: str | None = None,
    tip: str | None = None,
) -> None:
    """Reproduce the paper's experiment in simulation and print it beside the paper.

    Teaches the 148 demonstrations, calibrates the cameras on rendered
    chessboards, locates every endpoint with the cameras (Fig. 7), learns the
    skill on true and on camera-seen endpoints, evaluates it (LOO, held-out
    targets, learning curve), reaches for static and moving targets with the
    vision in the loop, grasps and returns, and writes everything to --out.
    With --robot panda|PATH: the same for that arm (its teacher, its simulator
    with a fixed stereo pair, the evaluation with an imperfect kinematic model).
    """
    if tip is not None and robot_spec is None:
        raise UserError("--tip needs --robot (the arm's description file)")
    if robot_spec is not None:
        arm = _load_robot(robot_spec, tip)
        if not _is_hoap3(arm):
            if calibration_path is not None:
                raise UserError(
                    "--calibration is the HOAP-3's head cameras; the experiment for another "
                    "arm calibrates its fixed stereo pair itself"
                )
            _arm_experiment(arm, out_dir, quick, seed, no_progress or not _progress_wanted())
            return
        if tip is not None:
            raise UserError("--tip does not apply to --robot hoap3")
    try:
        seed_value = int(seed)
    except ValueError:
        raise UserError(f"--seed must be an integer >= 0, got {seed!r}") from None
    if seed_value < 0:
        raise UserError(f"--seed must be an integer >= 0, got {seed_value}")
    from rich.console import Console
    from rich.table import Table

    from gpdmp.apps.experiment import paper_table_rows, run_experiment

    out = _check_output_folder(out_dir, "--out")  # before the long run, creating nothing
    with _created_folder(out, create=False):  # an empty folder is not left behind on error
        result = run_experiment(
            out_dir,
            quick=quick,
            seed=seed_value,
            progress=not no_progress and _progress_wanted(),
            calibration=calibration_path,
        )
    r = result.results
    table = Table(
        title=f"gpdmp experiment ({'quick' if quick else 'full'}, seed {seed_value}) beside the paper"
    )
    table.add_column("quantity")
    table.add_column("paper", justify="right")
    table.add_column("gpdmp (simulation)", justify="right")
    for row in paper_table_rows(r):
        table.add_row(*row)
    console = Console(width=max(100, Console().width))
    console.print(table)
    console.print(
        f"wall time {r['total_wall_time_s']:.1f} s; "
        f"wrote {result.results_path} and {result.report_path}"
    )


# --------------------------------------------------------------------------- gpdmp suggest


@main.command()
@_skill_option(click.Path(exists=True, file_okay=False), "Skill folder (gpdmp learn).")
@click.option(
    "-n",
    "n_targets",
    type=click.IntRange(1, 1000),
    default=5,
    show_default=True,
    help="How many targets to suggest (1 to 1000).",
)
@click.option(
    "--spacing",
    "spacing_m",
    type=_BoundedFloat(0.002, 1.0, unit="m"),
    default=0.015,
    show_default=True,
    help="Spacing of the candidate grid inside the workspace, metres.",
)
def suggest(skill_path: str, n_targets: int, spacing_m: float) -> None:
    """Print the targets where a new demonstration helps the skill most (active learning).

    Greedy largest predictive variance (Skill.suggest_targets), positions in metres;
    for a skill learned with an orientation, each target's yaw (deg) too.
    """
    from gpdmp.learning.skill import Skill

    skill = Skill.load(skill_path)
    rows = skill.suggest_targets(n_targets, spacing_m=spacing_m)
    for i, row in enumerate(rows, 1):
        extra = skill.context_description(row)
        click.echo(
            "{:d}: ({:.4f}, {:.4f}, {:.4f}) m{}".format(
                i, row[0], row[1], row[2], f", {extra}" if extra else ""
            )
        )


# --------------------------------------------------------------------------- gpdmp db copy
@db_group.command(name="copy")
@click.option(
    "--from",
    "src",
    required=True,
    type=_DbTarget(exists=True, dir_okay=False),
    help="The database to copy: a SQLite file or a postgresql:// URL.",
)
@click.option(
    "--to",
    "dst",
    required=True,
    type=_DbTarget(dir_okay=False),
    help="Where to copy it: a SQLite file (created if missing) or a postgresql:// URL.",
)
@click.option(
    "--batch-size",
    type=click.IntRange(1, 100000),
    default=256,
    show_default=True,
    help="Demonstrations per transaction at the destination.",
)
def db_copy(src: str, dst: str, batch_size: int) -> None:
    """Copy every demonstration of one database into another (SQLite <-> PostgreSQL).

    The source is read in one snapshot (writers may go on); every row is
    verified (checksums, limits) before it is written; robots, tasks, metadata
    and camera endpoints come along, ids are reassigned. Demonstrations already
    in the destination are skipped, so a copy interrupted half-way can be run
    again.
    """
    from gpdmp.learning.database import MovementDatabase

    if str(src) == str(dst) or (not _is_url(src) and not _is_url(dst) and _same_file(src, dst)):
        raise UserError(f"--from and --to are the same database ({src}): nothing to copy")
    if not _is_url(dst) and not Path(dst).exists():
        _check_output_file(dst, "--to")
    with MovementDatabase.open(src, readonly=True) as source, source.snapshot():
        ids = source.ids()
        with _new_database(dst), MovementDatabase(dst) as dest:
            result = dest.add_stream((source.get(i) for i in ids), batch_size=batch_size)
            total = len(dest)
    dup = (
        f", skipped {result.skipped_duplicates} already there" if result.skipped_duplicates else ""
    )
    click.echo(
        f"copied {len(result)} of {len(ids)} demonstrations from {src} to {dst}{dup}; "
        f"{dst} now holds {total}"
    )
