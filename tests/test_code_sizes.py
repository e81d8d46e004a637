"""tools/code_sizes.py: the size report counts lines and parameters as it says."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

TOOL = Path(__file__).resolve().parents[1] / "tools" / "code_sizes.py"


def _tool():
    spec = importlib.util.spec_from_file_location("code_sizes", TOOL)
    module = importlib.util.module_from_spec(spec)
    sys.modules["code_sizes"] = module
    spec.loader.exec_module(module)
    return module


def test_it_measures_lines_and_parameters(tmp_path: Path, capsys) -> None:
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "m.py").write_text(
        "class C:\n"
        "    def method(self, a, b=1, *args, c, **kw):\n"
        "        return a\n"
        "\n"
        "def long(x):\n" + "    y = x\n" * 90 + "    return y\n"
    )
    tool = _tool()
    modules, functions = tool.measure(pkg)
    assert modules == {"pkg/m.py": 96}
    by_name = {f.where.split()[-1]: f for f in functions}
    assert (by_name["method"].lines, by_name["method"].params) == (2, 5)
    assert (by_name["long"].lines, by_name["long"].params) == (92, 1)
    assert tool.main([str(pkg), "--function-lines", "80"]) == 0
    out = capsys.readouterr().out
    assert "functions over 80 lines: 1" in out and "pkg/m.py:5 long" in out


def test_a_missing_folder_is_exit_code_2(tmp_path: Path) -> None:
    assert _tool().main([str(tmp_path / "nope")]) == 2
