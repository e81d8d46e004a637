"""Every example in ``examples/`` runs to completion (headless) and says what it shows.

Add yours to ``EXAMPLES``: (script, extra arguments, text that must be printed).
``{tmp}`` in an argument is replaced by a temporary directory.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

EXAMPLES: list[tuple[str, list[str], str]] = [
    ("dmp_playback.py", ["{tmp}/dmp_playback.png"], "reproduction RMS"),
    ("sim_reach_gif.py", ["--out", "{tmp}/sim_reach.gif"], "ball held: True"),
    ("quickstart.py", ["{tmp}/quickstart"], "reaching error:"),
    ("own_robot.py", ["{tmp}/own_robot"], "outcome: done"),
    ("panda_reach_gif.py", ["--out", "{tmp}/panda"], "ball held: True"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("script", "args", "expected"), EXAMPLES, ids=[e[0] for e in EXAMPLES])
def test_example_runs(tmp_path: Path, script: str, args: list[str], expected: str) -> None:
    env = {**os.environ, "MPLBACKEND": "Agg", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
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
    for a in argv:
        if a.startswith(str(tmp_path)) and Path(a).suffix:
            assert Path(a).is_file(), f"{script} did not write {a}"
