"""Shared data and checks of the format tests (tests/test_formats_*.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from gpdmp.apps.cli import main
from gpdmp.learning.database import MovementDatabase
from gpdmp.robot.arm import load_arm

ARM = load_arm("hoap3")
JOINTS = tuple(ARM.joint_names)  # shoulder_pitch, shoulder_roll, shoulder_yaw, elbow


def reach_goals(n: int = 6) -> np.ndarray:
    """n goal postures (rad) of the HOAP-3 arm, spread like the paper's reaches."""
    p = np.linspace(0.75, 1.35, n)
    r = np.where(np.arange(n) % 2 == 0, -0.35, -0.22)
    e = np.linspace(-1.75, -1.35, n)[::-1]
    return np.stack([p, r, 0.3 * (p - 1.0), e], axis=-1)


def min_jerk(t: np.ndarray, q0: np.ndarray, g: np.ndarray, duration: float) -> np.ndarray:
    """Minimum-jerk positions (T, D) at times t (s) from q0 to g."""
    s = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)[:, None]
    return q0 + (g - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def reaches(n: int = 6, rate_hz: float = 120.0, duration: float = 1.0) -> list[np.ndarray]:
    """n uniform-rate reach trajectories (T, 4) from the initial posture."""
    q0 = np.asarray(ARM.initial_posture_rad, dtype=float)
    t = np.arange(round(duration * rate_hz) + 1) / rate_hz
    return [min_jerk(t, q0, g, duration) for g in reach_goals(n)]


def fk(q_last: np.ndarray) -> np.ndarray:
    return np.asarray(ARM.forward_kinematics(q_last), dtype=float)


def run(args: list[str]):
    """Invoke the CLI (stderr kept apart)."""
    return CliRunner().invoke(main, [str(a) for a in args])


def ok(args: list[str]):
    result = run(args)
    assert result.exit_code == 0, (result.output, result.stderr)
    return result


def one_error(args: list[str]) -> str:
    """The single 'error: ...' line of a failed command (exit code 2)."""
    result = run(args)
    assert result.exit_code == 2, (result.exit_code, result.output)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def learn_and_query(db: Path, out: Path, extra: list[str] = ()) -> dict:
    """gpdmp learn, then gpdmp query at the first demonstration's endpoint; the JSON answer."""
    ok(["learn", "--db", db, "--out", out, "--n-basis", "6", "--hyperparameters", "shared", *extra])
    with MovementDatabase.open(db, readonly=True) as d:
        target = d.get(d.ids()[0]).endpoint
    result = ok(["query", "--skill", out, "--target", *map(repr, target.tolist()), "--json"])
    return json.loads(result.stdout)


def stored(db: Path) -> list:
    with MovementDatabase.open(db, readonly=True) as d:
        return d.all()
