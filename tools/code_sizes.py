"""Module and function sizes of gpdmp, measured with ``ast``.

Usage::

    python tools/code_sizes.py [src/gpdmp] [--module-lines 800] [--function-lines 80] [--params 8]

Prints the median and the largest sizes, then every module, function and method
over the limits (lines from ``def`` to its last line, docstring included;
parameters without ``self``/``cls``). Exit code 0: this is a report, not a gate.
"""

from __future__ import annotations

import argparse
import ast
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Function:
    """One function or method: where it is, its length in lines and its parameter count."""

    where: str
    lines: int
    params: int


def parameter_count(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Parameters of a function, ``*args``/``**kwargs`` counted once each, without self/cls."""
    a = node.args
    names = [*a.posonlyargs, *a.args, *a.kwonlyargs]
    n = len(names) + (a.vararg is not None) + (a.kwarg is not None)
    if names and names[0].arg in ("self", "cls"):
        n -= 1
    return n


def measure(root: Path) -> tuple[dict[str, int], list[Function]]:
    """Line counts of every module under ``root`` and the sizes of every function in them."""
    modules: dict[str, int] = {}
    functions: list[Function] = []
    for path in sorted(root.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        name = str(path.relative_to(root.parent))
        modules[name] = len(text.splitlines())
        for node in ast.walk(ast.parse(text, filename=str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = (node.end_lineno or node.lineno) - node.lineno + 1
                where = f"{name}:{node.lineno} {node.name}"
                functions.append(Function(where, lines, parameter_count(node)))
    return modules, functions


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", nargs="?", default="src/gpdmp", type=Path)
    parser.add_argument("--module-lines", type=int, default=800)
    parser.add_argument("--function-lines", type=int, default=80)
    parser.add_argument("--params", type=int, default=8)
    args = parser.parse_args(argv)
    if not args.root.is_dir():
        print(f"code_sizes: {args.root} is not a folder", file=sys.stderr)
        return 2
    modules, functions = measure(args.root)
    lines = [f.lines for f in functions]
    print(
        f"{len(modules)} modules, {sum(modules.values())} lines; median module "
        f"{statistics.median(modules.values()):.0f} lines, largest {max(modules.values())}"
    )
    print(
        f"{len(functions)} functions; median {statistics.median(lines):.0f} lines, largest "
        f"{max(lines)}; median parameters {statistics.median(f.params for f in functions):.0f}"
    )
    big_modules = sorted(
        ((n, m) for m, n in modules.items() if n > args.module_lines), reverse=True
    )
    print(f"\nmodules over {args.module_lines} lines: {len(big_modules)}")
    for n, m in big_modules:
        print(f"  {n:5d}  {m}")
    long = sorted((f for f in functions if f.lines > args.function_lines), key=lambda f: -f.lines)
    print(f"\nfunctions over {args.function_lines} lines: {len(long)}")
    for f in long:
        print(f"  {f.lines:5d}  {f.where}")
    wide = sorted((f for f in functions if f.params > args.params), key=lambda f: -f.params)
    print(f"\nfunctions over {args.params} parameters: {len(wide)}")
    for f in wide:
        print(f"  {f.params:5d}  {f.where}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
