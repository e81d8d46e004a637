"""The ``gpdmp`` group: its options and its help page (the verbs are added in ``__init__``)."""

from __future__ import annotations

import sys

import click

from gpdmp import __version__
from gpdmp.apps.cli.errors import _ErrorHandlingGroup, watch_interrupts
from gpdmp.apps.cli.options import _debug_option, _quiet_option
from gpdmp.apps.cli.progress import _STARTED_KEY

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


class _Group(_ErrorHandlingGroup):
    """The group of ``gpdmp`` and ``gpdmp db``: errors as one line, verbs listed uncut."""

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
@_debug_option()
@_quiet_option("No progress display on stderr (also after the verb).")
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """gpdmp: teach a robot arm to reach by generalizing demonstrated movements."""
    import time

    ctx.meta.setdefault(_STARTED_KEY, time.perf_counter())
    watch_interrupts()


def run() -> None:  # pragma: no cover - thin wrapper for `python -m gpdmp`
    sys.exit(main())
