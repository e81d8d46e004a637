"""Every example in ``examples/`` runs to completion (headless) and says what it shows.

Add yours to ``EXAMPLES``: (script, arguments, text that must be printed, files it
writes). Every example takes ``--out DIR``; ``{tmp}`` in an argument is replaced by
a new folder inside a temporary directory.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

EXAMPLES: list[tuple[str, list[str], str, list[str]]] = [
    ("dmp_playback.py", ["--out", "{tmp}"], "reproduction RMS", ["dmp_playback.png"]),
    ("sim_reach_gif.py", ["--out", "{tmp}"], "ball held: True", ["sim_reach.gif"]),
    ("quickstart.py", ["--out", "{tmp}"], "reaching error:", ["demos.db", "reach.skill"]),
    ("own_robot.py", ["--out", "{tmp}"], "outcome: done", ["recordings.csv", "run.npz"]),
    ("panda_reach_gif.py", ["--out", "{tmp}"], "ball held: True", []),
]
"""(script, arguments, text it must print, files it must write in --out DIR)."""


@pytest.mark.slow
@pytest.mark.parametrize(
    ("script", "args", "expected", "files"), EXAMPLES, ids=[e[0] for e in EXAMPLES]
)
def test_example_runs(
    tmp_path: Path, script: str, args: list[str], expected: str, files: list[str]
) -> None:
    out = tmp_path / "out"  # not there yet: every example creates its --out DIR
    env = {**os.environ, "MPLBACKEND": "Agg", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    argv = [a.replace("{tmp}", str(out)) for a in args]
    proc = subprocess.run(
        [sys.executable, str(REPO / "examples" / script), *argv],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert expected in proc.stdout
    assert out.is_dir(), f"{script} did not create --out {out}"
    for name in files:
        assert (out / name).exists(), f"{script} did not write {name} in --out DIR"
    assert any(out.iterdir()), f"{script} wrote nothing in --out DIR"


@pytest.mark.parametrize("script", [e[0] for e in EXAMPLES])
def test_every_example_takes_out_dir(script: str) -> None:
    """``--help`` of every example names ``--out DIR`` (one way to give the output folder)."""
    proc = subprocess.run(
        [sys.executable, str(REPO / "examples" / script), "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "--out DIR" in proc.stdout
