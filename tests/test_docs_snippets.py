"""Every code snippet of README.md and docs/ runs, or says why it cannot.

* ``python`` blocks run, page by page: the blocks of one page in order, in one
  namespace, in a new temporary folder. A page may start from a named setup
  (``<!-- snippet-setup: NAME -->`` anywhere in the page; :data:`SETUPS`), which
  gives its snippets the objects and files they name (a small skill, its database).
* ``bash``, ``sh`` and ``console`` blocks: every ``gpdmp`` command in them must exist
  with every option it uses (checked against the command line's own definition, the
  one ``--help`` prints, including the values of choice options); ``python FILE``
  and ``pytest FILE`` must name files of the repository; ``pip install`` extras must
  be extras of ``pyproject.toml``. Other commands (``rerun``, ``createdb``, ...) are
  listed in the inventory.
* A python block that is ``--8<-- "PATH"`` (the site includes the file PATH) counts as
  the whole file PATH, which must be an example that ``tests/test_examples.py`` runs.
* A block that cannot run has ``<!-- no-run: REASON -->`` on the line before it; it
  becomes a skipped test with its reason (pytest's ``-ra`` lists them), never a
  silent pass. A block with ``<!-- snippet: PATH -->`` before it must be a slice of
  the file PATH, byte for byte, and PATH an example that ``tests/test_examples.py``
  runs.
* Code may not hide in a fence without a language, and no snippet uses a module
  path that moved (``gpdmp._moved.MOVED``).

``python tests/test_docs_snippets.py`` prints the inventory: blocks per page, what
runs, what is only checked, and every no-run block with its reason.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shlex
import shutil
import sys
import tomllib
import warnings
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
RUN_LANGS = {"python"}
COMMAND_LANGS = {"bash", "sh", "console"}
OTHER_LANGS = {"", "text", "json", "toml", "yaml", "csv", "markdown"}

_FENCE = re.compile(r"^(?P<indent> *)(?P<fence>```+)(?P<lang>[\w+-]*)\s*$")
_MARK = re.compile(r"^\s*<!--\s*(?P<kind>no-run|snippet):\s*(?P<arg>.*?)\s*-->\s*$")
_INCLUDE = re.compile(r'^--8<-- "(?P<path>[^"]+)"\n$')
_SETUP = re.compile(r"<!--\s*snippet-setup:\s*(?P<names>[\w, -]+?)\s*-->")


@dataclasses.dataclass(frozen=True)
class Block:
    page: Path
    line: int  # of the opening fence, 1-based
    lang: str
    code: str
    no_run: str | None = None  # the reason
    source: str | None = None  # <!-- snippet: PATH -->

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks_of(page: Path) -> list[Block]:
    """The fenced blocks of a markdown page, with their markers."""
    lines = page.read_text(encoding="utf-8").split("\n")
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence = len(m["indent"]), m["fence"]
        j = i + 1
        while j < len(lines) and not (
            lines[j].strip() == fence and len(lines[j]) - len(lines[j].lstrip()) <= indent + 3
        ):
            j += 1
        code = "\n".join(ln[indent:] for ln in lines[i + 1 : j]) + "\n"
        k = i - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        mark = _MARK.match(lines[k]) if k >= 0 else None
        no_run = mark["arg"] if mark and mark["kind"] == "no-run" else None
        source = mark["arg"] if mark and mark["kind"] == "snippet" else None
        include = _INCLUDE.match(code) if m["lang"].lower() in RUN_LANGS else None
        if include:  # the site includes the whole file (pymdownx.snippets)
            source = include["path"]
            code = (ROOT / source).read_text(encoding="utf-8") if (ROOT / source).is_file() else ""
        out.append(Block(page, i + 1, m["lang"].lower(), code, no_run, source))
        i = j + 1
    return out


def setups_of(page: Path) -> list[str]:
    names: list[str] = []
    for m in _SETUP.finditer(page.read_text(encoding="utf-8")):
        names += [n.strip() for n in m["names"].split(",") if n.strip()]
    return names


ALL = [b for page in PAGES for b in blocks_of(page)]


def _rel(page: Path) -> str:
    return str(page.relative_to(ROOT))


# ----------------------------------------------------------------------------- setups
def _hoap3_demos() -> list:
    """36 HOAP-3 reaches (minimum-jerk joint paths at 120 Hz) around one posture."""
    import numpy as np

    import gpdmp
    from gpdmp.core.dmp import minimum_jerk
    from gpdmp.robot.hoap3 import HOAP3

    robot = HOAP3()
    q0 = np.asarray(robot.initial_posture_rad)
    s = minimum_jerk(np.arange(181) / 180)[:, None]
    centre = np.radians([30.0, -20.0, 10.0, -60.0])
    demos = []
    for d1 in np.radians([-12, -4, 4, 12]):
        for d2 in np.radians([-10, 0, 10]):
            for d4 in np.radians([-10, 0, 10]):
                goal = centre + np.array([d1, d2, 0.0, d4])
                demos.append(
                    gpdmp.Demonstration(
                        q0 + s * (goal - q0),
                        rate_hz=120.0,
                        joint_names=robot.joint_names,
                        endpoint=robot.forward_kinematics(goal),
                    )
                )
    return demos


@pytest.fixture(scope="session")
def hoap3_cache(tmp_path_factory) -> Path:
    """A folder with the small HOAP-3 set (35 demonstrations): demos.db, demos.sqlite,
    reach.skill (once per worker)."""
    import gpdmp

    folder = tmp_path_factory.mktemp("hoap3-skill")
    demos = _hoap3_demos()[:-1]  # the last one is the setup's new_demo
    with gpdmp.MovementDatabase(folder / "demos.db") as db:
        db.add_many(demos)
    shutil.copy(folder / "demos.db", folder / "demos.sqlite")
    gpdmp.Skill.from_demonstrations(demos).save(folder / "reach.skill")
    return folder


def _setup_hoap3_skill(ns: dict, cache: Path) -> None:
    """``demos``, ``new_demo``, ``skill``, ``target``, ``targets``; files demos.db,
    demos.sqlite (the same 35 demonstrations), the skill folder reach.skill and
    reach.npy (one demonstration's joint angles, (T, 4) rad at 120 Hz)."""
    import numpy as np

    import gpdmp
    from gpdmp.robot.hoap3 import HOAP3

    for name in ("demos.db", "demos.sqlite"):
        shutil.copy(cache / name, name)
    shutil.copytree(cache / "reach.skill", "reach.skill")
    demos = _hoap3_demos()
    np.save("reach.npy", demos[0].positions)
    robot = HOAP3()
    ns.update(
        demos=demos[:-1],
        new_demo=demos[-1],
        skill=gpdmp.Skill.load("reach.skill"),
        target=robot.forward_kinematics(np.radians([32.0, -17.0, 10.0, -64.0])),
        targets=robot.forward_kinematics(
            np.radians([[30.0, -20.0, 10.0, -60.0], [25.0, -15.0, 10.0, -55.0]])
        ),
    )


def _setup_my_arm(ns: dict, cache: Path) -> None:
    """``my_arm.urdf``: the 6-joint arm of examples/arm6.urdf (tip link ``tool0``)."""
    shutil.copy(ROOT / "examples" / "arm6.urdf", "my_arm.urdf")


def _setup_recordings_csv(ns: dict, cache: Path) -> None:
    """``long_recordings.csv``: the small HOAP-3 set in the CSV long format."""
    import gpdmp

    with gpdmp.MovementDatabase.open(cache / "demos.db", readonly=True) as db:
        db.export("long_recordings.csv")


def _setup_bad_calibration(ns: dict, cache: Path) -> None:
    """``cal.json``: a stereo calibration whose rotation is a reflection."""
    import json

    import numpy as np

    from gpdmp.perception import CameraCalibration, CameraIntrinsics, Chessboard, StereoCalibration

    intr = CameraIntrinsics(300.0, 301.0, 159.5, 119.5, 320, 240, (0.01, -0.02, 0.0, 0.0, 0.0))
    cam = CameraCalibration(intr, 0.12, 3, (0.1, 0.12, 0.13))
    cal = StereoCalibration(cam, cam, np.eye(3), np.array([-0.06, 0, 0]), 0.2, 3, Chessboard())
    cal.save("cal.json")
    data = json.loads(Path("cal.json").read_text())
    data["rotation"] = [[1, 0, 0], [0, 1, 0], [0, 0, -1]]
    Path("cal.json").write_text(json.dumps(data))


SETUPS: dict[str, Callable[[dict, Path], None]] = {
    "hoap3-skill": _setup_hoap3_skill,
    "my-arm": _setup_my_arm,
    "recordings-csv": _setup_recordings_csv,
    "bad-calibration": _setup_bad_calibration,
}
"""name -> function(namespace, cache folder) run in the page's folder first."""


# ----------------------------------------------------------------------------- python
def _python_pages() -> list[Path]:
    return [
        p
        for p in PAGES
        if any(b.lang in RUN_LANGS and not b.no_run and not b.source for b in blocks_of(p))
    ]


@pytest.mark.parametrize("page", _python_pages(), ids=_rel)
def test_python_snippets_of_page_run(page: Path, tmp_path, monkeypatch, request) -> None:
    """The page's python blocks run in order in one namespace, in a new folder."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    ns: dict = {"__name__": "__docs__"}
    for name in setups_of(page):
        assert name in SETUPS, f"{_rel(page)}: unknown snippet-setup {name!r}"
        cache = request.getfixturevalue("hoap3_cache") if name != "my-arm" else tmp_path
        SETUPS[name](ns, cache)
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "error", message=r".* moved to gpdmp\.", category=DeprecationWarning
        )
        for block in blocks_of(page):
            if block.lang not in RUN_LANGS or block.no_run or block.source:
                continue
            code = compile(block.code, block.where, "exec")
            try:
                exec(code, ns)
            except Exception as exc:
                pytest.fail(f"{block.where}: {type(exc).__name__}: {exc}")


@pytest.mark.parametrize(
    "block",
    [b for b in ALL if b.no_run is not None],
    ids=[b.where for b in ALL if b.no_run is not None],
)
def test_marked_no_run(block: Block) -> None:
    """A block marked no-run is listed as skipped with its reason (and has a reason)."""
    assert block.no_run.strip(), f"{block.where}: a no-run marker needs a reason"
    assert block.lang in RUN_LANGS, f"{block.where}: only python blocks run, no marker needed"
    compile(block.code, block.where, "exec")  # it is python, at least
    for named in re.findall(r"tests/\w+\.py", block.no_run):
        assert (ROOT / named).is_file(), f"{block.where}: the reason names a missing {named}"
    pytest.skip(f"{block.where}: no-run: {block.no_run}")


@pytest.mark.parametrize(
    "block",
    [b for b in ALL if b.source is not None],
    ids=[b.where for b in ALL if b.source is not None],
)
def test_snippet_is_a_slice_of_an_example_run_in_ci(block: Block) -> None:
    from test_examples import EXAMPLES

    path = ROOT / block.source
    assert path.is_file(), f"{block.where}: {block.source} does not exist"
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    text = "".join(lines)
    assert block.code in text, f"{block.where}: not a slice of {block.source} (byte for byte)"
    assert block.code.splitlines(keepends=True)[0] in lines, "the slice starts at a line start"
    assert path.parent.name == "examples" and path.name in [e[0] for e in EXAMPLES], (
        f"{block.source} is not an example that tests/test_examples.py runs"
    )


# ----------------------------------------------------------------------------- commands
def command_lines(block: Block) -> list[str]:
    """The commands of a shell block: continuations joined, prompts and output dropped."""
    out, cur = [], ""
    for raw in block.code.split("\n"):
        line = raw.rstrip()
        if block.lang == "console":
            if not line.startswith("$ ") and not cur:
                continue  # output
            if line.startswith("$ "):
                line = line[2:]
        if cur:
            line = cur + " " + line.strip()
            cur = ""
        if line.endswith("\\"):
            cur = line[:-1].rstrip()
            continue
        if line.strip() and not line.lstrip().startswith("#"):
            out.append(line.strip())
    return out


def split_commands(line: str) -> list[list[str]]:
    """Words of each command of a line (split at ``&&``, ``||``, ``;``, ``|``; comments,
    environment assignments and redirections dropped)."""
    lexer = shlex.shlex(line, posix=True, punctuation_chars=";&|<>")
    lexer.whitespace_split = True
    lexer.commenters = "#"
    commands, cur, skip_next = [], [], False
    for tok in lexer:
        if skip_next:
            skip_next = False
            continue
        if tok in (";", "&&", "||", "|", "&"):
            commands.append(cur)
            cur = []
        elif tok in (">", ">>", "<", "2>"):
            skip_next = True
        elif not cur and re.match(r"^[A-Za-z_]\w*=", tok):
            continue
        else:
            cur.append(tok)
    commands.append(cur)
    return [c for c in commands if c]


def _click_command(words: list[str]):
    """(the click command of ``gpdmp WORDS...``, the words after its name)."""
    import click

    from gpdmp.apps.cli import main

    cmd, rest = main, list(words)
    while isinstance(cmd, click.Group) and rest and not rest[0].startswith("-"):
        sub = cmd.commands.get(rest[0])
        if sub is None:
            return None, rest
        cmd, rest = sub, rest[1:]
    return cmd, rest


_HELP: dict[int, str] = {}


def _help_of(cmd) -> str:
    """What ``gpdmp ... VERB --help`` prints (rendered once per command)."""
    import click

    if id(cmd) not in _HELP:
        with click.Context(cmd, info_name=cmd.name, terminal_width=200) as ctx:
            _HELP[id(cmd)] = cmd.get_help(ctx)
    return _HELP[id(cmd)]


def check_gpdmp(words: list[str]) -> str | None:
    """None when ``gpdmp WORDS`` names an existing verb with existing options (and
    valid choice values); else what is wrong."""
    import click

    cmd, rest = _click_command(words)
    if cmd is None:
        return f"no verb {rest[0]!r}"
    params = {}
    for p in cmd.params:
        for opt in (*p.opts, *p.secondary_opts):
            params[opt] = p
    params["--help"] = None
    i = 0
    while i < len(rest):
        word = rest[i]
        if word.startswith("-") and not re.match(r"^-\d", word) and word not in ("-", "..."):
            name, _, value = word.partition("=")
            if name not in params:
                return f"gpdmp {cmd.name}: no option {name}"
            if name not in _help_of(cmd):
                return f"gpdmp {cmd.name} --help does not show {name}"
            p = params[name]
            if p is not None and not p.is_flag and p.nargs == 1 and not value:
                value = rest[i + 1] if i + 1 < len(rest) else ""
                i += 1
            if p is not None and isinstance(p.type, click.Choice) and value:
                if value not in p.type.choices and not value.startswith("["):
                    return f"gpdmp {cmd.name} {name}: {value!r} is not one of {p.type.choices}"
        i += 1
    return None


def check_synopsis(line: str) -> str | None:
    """None when every option of a usage line ``gpdmp VERB [--opt A|B] ...`` exists
    (and every listed value of a choice option is a choice)."""
    words = line.split()
    if words[0] != "gpdmp":
        return f"a synopsis of {words[0]!r}, not of gpdmp"
    verb = [w for w in words[1:3] if re.match(r"^[a-z]+$", w)]
    cmd, _ = _click_command(verb)
    if cmd is None:
        return f"no verb {verb}"
    for m in re.finditer(r"(?<![\w-])(--?[a-z][\w-]*)(?:[ =]([a-z0-9]+(?:\|[a-z0-9]+)+))?", line):
        name, values = m[1], m[2]
        words = [name] + ([values.split("|")[0]] if values else [])
        why = check_gpdmp([*verb, *words])
        if why:
            return why
        for v in values.split("|")[1:] if values else []:
            why = check_gpdmp([*verb, name, v])
            if why:
                return why
    return None


def _extras() -> set[str]:
    with open(ROOT / "pyproject.toml", "rb") as f:
        return set(tomllib.load(f)["project"]["optional-dependencies"])


OTHER_TOOLS = {"rerun", "createdb", "export", "cp", "head", "echo", "ros2", "mkdocs", "ruff"}
"""Commands of the docs that are not gpdmp's: listed in the inventory, not run."""


def check_command(words: list[str]) -> str | None:
    """None when the command is what the docs promise (see the module docstring)."""
    tool = words[0]
    if tool == "gpdmp":
        return check_gpdmp(words[1:])
    if tool in ("python", "python3"):
        args = words[1:]
        if args[:2] == ["-m", "pytest"]:
            return check_command(["pytest", *args[2:]])
        if args and args[0] == "-c":
            compile(args[1], "python -c", "exec")
            return None
        if not args or not (ROOT / args[0]).is_file():
            return f"python: no file {args[:1]}"
        return None
    if tool == "pytest":
        missing = [w for w in words[1:] if w.startswith("tests/") and not (ROOT / w).exists()]
        return f"pytest: no {missing}" if missing else None
    if tool == "pip":
        for w in words[2:]:
            m = re.search(r"\[([\w,-]+)\]", w)
            if m and not set(m[1].split(",")) <= _extras():
                return f"pip: no extra {m[1]} in pyproject.toml"
        return None
    if tool in OTHER_TOOLS:
        return None
    return f"unknown command {tool!r}: add it to OTHER_TOOLS if the docs mean it"


@pytest.mark.parametrize(
    "block",
    [b for b in ALL if b.lang in COMMAND_LANGS],
    ids=[b.where for b in ALL if b.lang in COMMAND_LANGS],
)
def test_commands_and_options_exist(block: Block) -> None:
    problems = []
    for line in command_lines(block):
        if re.search(r"[\[(]-", line):  # a synopsis: gpdmp VERB [--opt A|B] (--x | --y)
            why = check_synopsis(line)
            if why:
                problems.append(f"{line!r}: {why}")
            continue
        for words in split_commands(line):
            why = check_command(words)
            if why:
                problems.append(f"{line!r}: {why}")
    assert not problems, f"{block.where}: " + "; ".join(problems)


def test_the_command_check_can_fail() -> None:
    assert check_gpdmp(["learn", "--db", "x", "--out", "y"]) is None
    assert "no option --nonsense" in check_gpdmp(["learn", "--nonsense"])
    assert "no verb" in check_gpdmp(["lurn"])
    assert "is not one of" in check_gpdmp(["db", "import", "--in", "x", "--format", "xls"])
    assert check_command(["python", "benchmarks/no_such_bench.py"])
    assert check_command(["pip", "install", "gpdmp[nonsense]"])
    assert check_command(["sudo", "rm"])
    assert check_synopsis("gpdmp reach --skill DIR [--camera auto|paper]") is None
    assert "is not one of" in check_synopsis("gpdmp reach --skill DIR [--camera auto|nope]")
    assert "no option --nope" in check_synopsis("gpdmp query --skill DIR [--nope N]")


# ----------------------------------------------------------------------------- hygiene
def test_no_code_hides_in_a_fence_without_language() -> None:
    code_like = re.compile(r"^(\$ )?(gpdmp |import |from gpdmp|>>> |pip install)")
    python_like = re.compile(r"^(import |from gpdmp|>>> )")
    hidden = [
        b.where
        for b in ALL
        if b.lang in OTHER_LANGS
        and any((python_like if b.lang else code_like).match(ln) for ln in b.code.split("\n"))
    ]
    assert not hidden, f"code in fences without python/bash/console: {hidden}"
    unknown = sorted({b.lang for b in ALL} - RUN_LANGS - COMMAND_LANGS - OTHER_LANGS)
    assert not unknown, f"fence languages the test does not know: {unknown}"


def test_snippets_use_the_new_module_paths() -> None:
    from gpdmp._moved import MOVED

    pattern = re.compile(
        r"\b(?:from|import)\s+(" + "|".join(re.escape(m) for m in MOVED) + r")\b(?!\.)"
    )
    old = [
        f"{b.where}: {m[1]}"
        for b in ALL
        if b.lang in RUN_LANGS
        for m in [pattern.search(b.code)]
        if m
    ]
    assert not old, f"old module paths (they warn): {old}"


OLD_PATHS_NAMED_ON = {"docs/api/index.md", "docs/developing.md"}
"""Pages that name old module paths on purpose (to say where they went)."""


def test_every_dotted_gpdmp_name_in_the_docs_exists() -> None:
    """``gpdmp.a.b.Name`` in any page's text is a module (not a deprecated path) or an
    attribute of one: the docs follow the code when it moves."""
    import importlib

    refs: dict[str, str] = {}
    for page in PAGES:
        for m in re.finditer(r"\b(gpdmp(?:\.[A-Za-z_]\w*)+)", page.read_text(encoding="utf-8")):
            refs.setdefault(m[1], _rel(page))
    bad = []
    for ref, page in sorted(refs.items()):
        parts = ref.split(".")
        for i in range(len(parts), 0, -1):
            name = ".".join(parts[:i])
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", DeprecationWarning)
                try:
                    obj = importlib.import_module(name)
                except ImportError:
                    continue
            if any("moved to" in str(w.message) for w in caught) and page not in (
                OLD_PATHS_NAMED_ON
            ):
                bad.append(f"{page}: {ref} (a deprecated path)")
            break
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            bad.append(f"{page}: {ref} (no such name)")
    assert not bad, "; ".join(bad)


def test_the_api_reference_lists_every_public_name() -> None:
    import gpdmp

    listed = "\n".join(p.read_text() for p in (ROOT / "docs" / "api").glob("*.md"))
    names = set(re.findall(r"^::: ([\w.]+)$", listed, re.M))
    missing = []
    for name in gpdmp.__all__:
        if name == "__version__":
            continue
        module = gpdmp._LAZY.get(name, "gpdmp.errors")
        if f"{module}.{name}" not in names:
            missing.append(f"{module}.{name}")
    assert not missing, f"public names missing from docs/api/: {missing}"


def test_the_readme_starts_with_the_two_commands_and_ci_ends_with_the_test_command() -> None:
    first = next(b for b in blocks_of(ROOT / "README.md") if b.lang in COMMAND_LANGS)
    main_job, tests = command_lines(first)
    assert main_job.startswith("pip install -e . && gpdmp experiment")
    test_command = tests.split("#")[0].strip()
    assert test_command == 'pip install -e ".[test]" && pytest'
    ci = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines() if ln.strip()]
    assert ci[-1].strip() == test_command, ".ci/run must end with the README's test command"
    assert any("mkdocs build --strict" in ln for ln in ci), ".ci/run builds the docs strictly"


def test_the_readme_stays_short() -> None:
    size = len((ROOT / "README.md").read_bytes())
    assert size <= 15 * 1024, f"README.md is {size} bytes: move detail to docs/"


# ----------------------------------------------------------------------------- inventory
def inventory() -> str:
    lines = []
    runs = [b for b in ALL if b.lang in RUN_LANGS and not b.no_run and not b.source]
    checked = [b for b in ALL if b.lang in COMMAND_LANGS]
    marked = [b for b in ALL if b.no_run]
    sliced = [b for b in ALL if b.source]
    lines.append(
        f"{len(runs)} python blocks run ({len(_python_pages())} pages), "
        f"{len(sliced)} example slices (run by tests/test_examples.py), "
        f"{len(checked)} command blocks checked, {len(marked)} marked no-run"
    )
    for b in marked:
        lines.append(f"  no-run {b.where}: {b.no_run}")
    others = sorted(
        {
            w[0]
            for b in checked
            for ln in command_lines(b)
            for w in split_commands(ln)
            if w[0] in OTHER_TOOLS
        }
    )
    lines.append(f"other tools named, not run: {', '.join(others)}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "src"))
    os.chdir(ROOT)
    print(inventory())
