"""The command line's shared behaviour."""

from click.testing import CliRunner

from gpdmp import __version__
from gpdmp.cli import main


def test_version():
    result = CliRunner().invoke(main, ["--version"])
    assert result.exit_code == 0
    assert __version__ in result.output


def test_unknown_verb_exits_2():
    result = CliRunner().invoke(main, ["no-such-verb"])
    assert result.exit_code == 2
