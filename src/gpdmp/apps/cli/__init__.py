"""The ``gpdmp`` command line.

Every verb has ``--help``. An error never shows a traceback: a user error (bad
argument, bad file, impossible request) prints one line ``error: ...`` on stderr
and exits with code 2; an unexpected exception prints one line ``error: internal
error: ...`` with exit code 2 too. ``gpdmp --debug VERB ...`` (or the
environment variable ``GPDMP_DEBUG=1``) prints the full traceback before that
line. Ctrl-C prints ``interrupted`` and exits with 130; a closed pipe
(``gpdmp db list ... | head``) ends the command quietly with 141.

The package holds one module per verb (``teach``, ``learn``, ``query``, ``reach``,
``evaluate``, ``experiment``, ``locate``, ``calibrate``, ``suggest``, and ``db`` for the
``gpdmp db`` group), the shared option declarations (:mod:`.options`), the error
handling (:mod:`.errors`), the output checks (:mod:`.files`), the progress display
(:mod:`.progress`) and the robot and skill resolution (:mod:`.robots`). Heavy
modules (numpy, the simulator, the learning) are imported inside the verbs, so
that ``gpdmp --help`` stays fast.
"""

from __future__ import annotations

import os

# Before numpy is imported: gpdmp's linear algebra is made of many small
# problems, for which one BLAS thread is fastest (and several are much slower
# on a busy machine). The user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from gpdmp.apps.cli import calibrate as _calibrate
from gpdmp.apps.cli import db as _db
from gpdmp.apps.cli import evaluate as _evaluate
from gpdmp.apps.cli import experiment as _experiment
from gpdmp.apps.cli import learn as _learn
from gpdmp.apps.cli import locate as _locate
from gpdmp.apps.cli import query as _query
from gpdmp.apps.cli import reach as _reach
from gpdmp.apps.cli import suggest as _suggest
from gpdmp.apps.cli import teach as _teach
from gpdmp.apps.cli.app import _SHORT_HELP as _SHORT_HELP
from gpdmp.apps.cli.app import main, run
from gpdmp.apps.cli.errors import (
    BROKEN_PIPE_EXIT_CODE,
    DEBUG_ENV,
    INTERRUPTED_EXIT_CODE,
    MAX_MESSAGE_CHARS,
    USER_ERROR_EXIT_CODE,
    Interrupted,
    UserError,
    debug_requested,
)
from gpdmp.apps.cli.options import MAX_TARGET_M, TARGET_M

# names the tests use (private: not part of the API)
from gpdmp.apps.cli.progress import _progress as _progress
from gpdmp.apps.cli.progress import _stderr_is_terminal as _stderr_is_terminal
from gpdmp.apps.cli.reach import REACH_MAX_TIME_S, TICK_BUDGET_S
from gpdmp.apps.cli.reach import _overruns as _overruns
from gpdmp.apps.cli.targets import CAMERA_BIAS_MARGIN_M, UNIT_HINT_FACTOR
from gpdmp.apps.cli.targets import _unit_hint as _unit_hint

for _command in (
    _calibrate.calibrate,
    _db.db_group,
    _evaluate.evaluate,
    _experiment.experiment_command,
    _learn.learn,
    _locate.locate,
    _query.query,
    _reach.reach,
    _suggest.suggest,
    _teach.teach_command,
):
    main.add_command(_command)
del _command

__all__ = [
    "BROKEN_PIPE_EXIT_CODE",
    "CAMERA_BIAS_MARGIN_M",
    "DEBUG_ENV",
    "INTERRUPTED_EXIT_CODE",
    "MAX_MESSAGE_CHARS",
    "MAX_TARGET_M",
    "REACH_MAX_TIME_S",
    "TARGET_M",
    "TICK_BUDGET_S",
    "UNIT_HINT_FACTOR",
    "USER_ERROR_EXIT_CODE",
    "Interrupted",
    "UserError",
    "debug_requested",
    "main",
    "run",
]
