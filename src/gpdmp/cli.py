"""The ``gpdmp`` command line.

Every verb has ``--help``. A user error (bad argument, bad file, impossible
request) prints one line ``error: ...`` on stderr and exits with code 2; it never
shows a traceback.
"""

from __future__ import annotations

import sys
from typing import Any

import click

from gpdmp import __version__
from gpdmp.errors import GpdmpError

USER_ERROR_EXIT_CODE = 2


class UserError(click.ClickException):
    """A user error: one line on stderr, exit code 2."""

    exit_code = USER_ERROR_EXIT_CODE

    def show(self, file: Any = None) -> None:
        click.echo(f"error: {self.format_message()}", err=True, file=file)


class _Group(click.Group):
    """A click group that turns our errors and file errors into :class:`UserError`."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except (GpdmpError, OSError) as exc:
            message = str(exc) or type(exc).__name__
            raise UserError(message.splitlines()[0]) from exc


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gpdmp")
def main() -> None:
    """gpdmp: teach a robot arm to reach by generalizing demonstrated movements."""


def run() -> None:  # pragma: no cover - thin wrapper for `python -m gpdmp`
    sys.exit(main())
