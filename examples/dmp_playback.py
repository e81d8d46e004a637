"""Fit a DMP to one demonstration and play it back: both integrators, a new goal,
a goal change in the middle of the movement.

The demonstration is the reference one of ``dmp-gp-notes.md``: 4 joints, 240
samples at 120 Hz (minimum-jerk curve plus a bump), 25 basis functions.

Run::

    python examples/dmp_playback.py              # prints the errors
    python examples/dmp_playback.py --out DIR    # also saves DIR/dmp_playback.png (matplotlib)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import gpdmp

DT = 1.0 / 120.0  # s, the paper's control rate


def reference_demo() -> np.ndarray:
    """(240, 4) joint angles (rad): minimum jerk from y0 to g plus a bump."""
    t = np.arange(240) * DT
    s = (t / t[-1])[:, None]
    y0 = np.array([0.1, -0.3, 0.2, -0.5])
    g = np.array([0.8, -0.9, 0.5, -1.4])
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    bump = 0.15 * np.sin(np.pi * s) * np.exp(-(((s - 0.5) / 0.2) ** 2))
    return y0 + (g - y0) * mj + bump * np.array([1.0, -1.0, 0.5, 0.8])


def rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=None, metavar="DIR", help="save dmp_playback.png there"
    )
    args = parser.parse_args(argv[1:])
    demo = reference_demo()

    # Accurate playback: fit for RK4 (the default), play at 120 Hz.
    dmp = gpdmp.DMP.fit(demo, DT, n_basis=25)
    y_rk4 = dmp.rollout(DT)
    # The paper's Euler steps (eqs. 14-16): fit for Euler, play at the same rate.
    dmp_euler = gpdmp.DMP.fit(demo, DT, n_basis=25, integrator="euler")
    y_euler = dmp_euler.rollout(DT)
    print(f"duration {dmp.duration:.3f} s, weights {dmp.weights.shape}")
    print(f"reproduction RMS, rk4   fit + rk4   rollout: {rms(y_rk4, demo):.2e} rad")
    print(f"reproduction RMS, euler fit + euler rollout: {rms(y_euler, demo):.2e} rad")
    print(
        "(rk4 weights played with Euler: "
        f"{rms(dmp.rollout(DT, integrator='euler'), demo):.2e} rad: fit and integrate alike)"
    )

    # A new goal, and the same movement twice as slow.
    new_goal = dmp.goal + 0.2
    moved = dmp.trajectory(DT, goal=new_goal)
    print(f"goal +0.2 rad: end error {np.abs(moved.y[-1] - new_goal).max():.1e} rad")
    slow = dmp.rollout(DT, duration=2 * dmp.duration)
    print(f"twice as slow, resampled: max difference {np.abs(slow[::2] - y_rk4).max():.1e} rad")

    # Step by step, as a 120 Hz controller does: goal change at tick 120.
    runner = dmp.runner(DT, goal_filter="first", alpha_g=10.0)
    ticks = round(1.5 * dmp.duration / DT)
    ys, accs = [runner.y.copy()], [runner.ydd]
    for k in range(1, ticks + 1):
        if k == 120:
            runner.set_goal(new_goal)
        ys.append(runner.step().copy())
        accs.append(runner.ydd)
    ys = np.array(ys)
    print(
        f"goal change at tick 120: end error {np.abs(ys[-1] - new_goal).max():.1e} rad "
        f"after {ticks * DT:.2f} s, largest acceleration step "
        f"{np.abs(np.diff(np.array(accs), axis=0)).max():.3f} rad/s^2"
    )

    if args.out is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t = np.arange(len(demo)) * DT
        fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
        for j, ax in enumerate(axes.flat):
            ax.plot(t, demo[:, j], "k", lw=3, alpha=0.3, label="demonstration")
            ax.plot(t, y_rk4[:, j], "C0", label="rk4")
            ax.plot(t, y_euler[:, j], "C1--", label="euler")
            ax.plot(np.arange(len(ys)) * DT, ys[:, j], "C2", label="goal change at 1 s")
            ax.set_title(f"joint {j + 1}")
            ax.set_ylabel("rad")
        for ax in axes[1]:
            ax.set_xlabel("s")
        axes[0, 0].legend(fontsize=8)
        fig.tight_layout()
        args.out.mkdir(parents=True, exist_ok=True)
        path = args.out / "dmp_playback.png"
        fig.savefig(path, dpi=100)
        print(f"saved {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
