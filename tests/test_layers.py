"""The layer rule: every module imports only gpdmp modules of its own layer or below.

1 engines (``gpdmp.core``), 2 learning (``gpdmp.learning``), 3 robots and perception
(``gpdmp.robot``, ``gpdmp.perception``, ``gpdmp.teach``, ``gpdmp.formats``), 4 behaviour
and apps (``gpdmp.reach``, ``gpdmp.sim``, ``gpdmp.apps``). The foundation (``gpdmp.errors``,
``gpdmp._io``) is layer 0. Imports inside functions count: a lazy import is still a
dependency.
"""

from __future__ import annotations

import ast
import warnings
from pathlib import Path

import pytest

import gpdmp

SRC = Path(gpdmp.__file__).resolve().parent

LAYERS = {
    "gpdmp.errors": 0,
    "gpdmp._io": 0,
    "gpdmp._moved": 0,
    "gpdmp.core": 1,
    "gpdmp.learning": 2,
    "gpdmp.robot": 3,
    "gpdmp.perception": 3,
    "gpdmp.teach": 3,
    "gpdmp.formats": 3,
    "gpdmp.reach": 4,
    "gpdmp.sim": 4,
    "gpdmp.apps": 4,
    "gpdmp.__main__": 4,
}


def layer_of(module: str) -> int:
    """The layer of a gpdmp module (by its longest listed prefix)."""
    parts = module.split(".")
    for i in range(len(parts), 0, -1):
        if ".".join(parts[:i]) in LAYERS:
            return LAYERS[".".join(parts[:i])]
    raise KeyError(f"{module} is in no layer: add its subpackage to LAYERS")


def module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path) -> set[str]:
    """Every gpdmp module ``path`` imports; ``from gpdmp import Name`` resolves the lazy name."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("gpdmp."))
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "gpdmp":
                for a in node.names:
                    if a.name in gpdmp._LAZY:
                        out.add(gpdmp._LAZY[a.name])
                    elif a.name not in ("__version__",) and not a.name[0].isupper():
                        out.add(f"gpdmp.{a.name}")
            elif node.module.startswith("gpdmp."):
                out.add(node.module)
    return out


#: upward imports still to be removed: (module, imported module)
KNOWN_UPWARD: set[tuple[str, str]] = set()

MODULES = sorted(p for p in SRC.rglob("*.py") if p.name != "__init__.py" or p.parent != SRC)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: module_name(p))
def test_a_module_imports_only_its_layer_or_below(path: Path) -> None:
    me = module_name(path)
    mine = layer_of(me)
    upward = sorted(
        m for m in imported_modules(path) if layer_of(m) > mine and (me, m) not in KNOWN_UPWARD
    )
    assert not upward, f"{me} (layer {mine}) imports from a higher layer: {upward}"


def test_every_subpackage_has_a_layer() -> None:
    for p in SRC.iterdir():
        if p.is_dir() and (p / "__init__.py").exists():
            layer_of(f"gpdmp.{p.name}")


def test_the_rule_catches_an_upward_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from gpdmp.reach import ReachController\n")
    assert layer_of("gpdmp.core.dmp") < max(layer_of(m) for m in imported_modules(bad))


def test_a_moved_module_path_still_imports_and_warns() -> None:
    import importlib
    import sys

    from gpdmp import _moved

    for old, new in _moved.MOVED.items():
        sys.modules.pop(old, None)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            mod = importlib.import_module(old)
        assert mod is importlib.import_module(new), old
        assert any(
            issubclass(w.category, DeprecationWarning) and new in str(w.message) for w in caught
        ), old
        sys.modules.pop(old, None)
