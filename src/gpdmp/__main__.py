"""``python -m gpdmp``: the ``gpdmp`` command line (see :mod:`gpdmp.apps.cli`)."""

import sys

try:
    from gpdmp.apps.cli import main
except KeyboardInterrupt:  # Ctrl-C while the command line is still being imported
    sys.stderr.write("interrupted\n")
    sys.exit(130)

main(prog_name="gpdmp")
