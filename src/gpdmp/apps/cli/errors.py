"""The command line's error handling: one line on stderr, exit code 2, never a traceback.

A user error (bad argument, bad file, impossible request) prints one line
``error: ...`` on stderr and exits with code 2; an unexpected exception prints one
line ``error: internal error: ...`` with exit code 2 too. ``gpdmp --debug VERB ...``
(or the environment variable ``GPDMP_DEBUG=1``) prints the full traceback before
that line. Ctrl-C prints ``interrupted`` and exits with 130; a closed pipe
(``gpdmp db list ... | head``) ends the command quietly with 141.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Any, NoReturn

import click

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


_interrupted = threading.Event()


def _on_sigint(signum: int, frame: Any) -> None:
    _interrupted.set()
    raise KeyboardInterrupt


def watch_interrupts() -> None:
    """Note every Ctrl-C of this command (then raise KeyboardInterrupt, as Python does).

    A Ctrl-C that lands while an extension module initializes (numpy's import at
    the start of a verb) surfaces as an ImportError, not a KeyboardInterrupt; the
    note makes it an interruption (exit 130) all the same.
    """
    _interrupted.clear()
    if threading.current_thread() is threading.main_thread():
        try:
            signal.signal(signal.SIGINT, _on_sigint)
        except ValueError:  # not the main interpreter
            pass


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
    if isinstance(exc, KeyboardInterrupt) or _interrupted.is_set():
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


class _ErrorHandlingGroup(click.Group):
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

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except BaseException as exc:
            new = _as_click_exception(exc, ctx)
            if new is exc:
                raise
            raise new from exc
