"""The option declarations shared by the verbs.

Each ``_..._option`` function returns a click decorator; a verb stacks them, so
that an option such as ``--db``, ``--robot``/``--tip`` or ``--quiet`` is declared
once, with one help text and one metavar, for every verb that takes it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import click

from gpdmp.apps.cli.errors import DEBUG_ENV, _one_line
from gpdmp.apps.cli.progress import _QUIET_KEY

_Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]

MAX_TARGET_M = 100.0
"""Largest magnitude of a ``--target`` component, metres (far beyond any arm's reach)."""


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


def _set_quiet(ctx: click.Context, param: click.Parameter, value: bool) -> bool:
    if value:
        ctx.meta[_QUIET_KEY] = True
    return value


def _quiet_option(
    help: str = "No progress display on stderr (there is none when stderr is not a terminal).",
) -> _Decorator:
    """``--quiet`` / ``-q`` (also before the verb: ``gpdmp --quiet VERB``): no progress display."""
    return click.option(
        "--quiet", "-q", is_flag=True, expose_value=False, callback=_set_quiet, help=help
    )


def _debug_option() -> _Decorator:
    """``gpdmp --debug``: the full traceback of an error (see :mod:`.errors`)."""
    return click.option(
        "--debug",
        is_flag=True,
        help=f"On an error, print the full traceback (also: environment variable {DEBUG_ENV}=1).",
    )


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


def _calibration_option(help: str) -> _Decorator:
    """``--calibration FILE`` (written by ``gpdmp calibrate``) into ``calibration_path``."""
    return click.option(
        "--calibration",
        "calibration_path",
        type=click.Path(exists=True, dir_okay=False),
        default=None,
        metavar="FILE",
        help=help,
    )


def _where_option(help: str, required: bool = False) -> _Decorator:
    """``--where KEY=VALUE,...`` (see :func:`gpdmp.apps.cli.db._parse_where`) into ``where``."""
    return click.option(
        "--where", required=required, default=None, metavar="KEY=VALUE,...", help=help
    )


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
