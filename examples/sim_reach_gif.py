"""Simulated HOAP-3: reach for the ball, grasp it, lift it; write an animated GIF.

Builds the MuJoCo scene with a grid of marked points on the plate, puts the ball
on one of them, plans the reach in joint space (inverse kinematics of the ball,
a 1.5 s minimum-jerk profile at 120 Hz), closes the hand, lifts the ball and
writes the third-person view as a GIF (and, with ``--eyes``, the two eye
cameras side by side). Prints the tracking error and the final hand error.

Run: ``.venv/bin/python examples/sim_reach_gif.py [--out DIR] [--eyes]`` (writes
DIR/sim_reach.gif, and DIR/sim_reach_eyes.gif with ``--eyes``)
(about 5-10 s on two cores, most of it rendering).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gpdmp.sim import MujocoRobot, SceneConfig


def minimum_jerk(q0: np.ndarray, q1: np.ndarray, duration_s: float, rate_hz: float) -> np.ndarray:
    """Joint targets for ticks 1..n of a minimum-jerk move from ``q0`` to ``q1``."""
    n = round(duration_s * rate_hz)
    s = np.arange(1, n + 1) / n
    return q0 + (q1 - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=Path("."), metavar="DIR", help="output folder [.]"
    )
    parser.add_argument("--eyes", action="store_true", help="also write sim_reach_eyes.gif")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    # marked points 5 cm apart on the plate (as in the paper's Fig. 2)
    xs, ys = np.meshgrid([0.10, 0.15, 0.20], [-0.20, -0.15, -0.10, -0.05])
    marks = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
    scene = SceneConfig(marked_points_m=marks, view_size_px=(320, 240))
    every = 4  # 30 frames per second of simulated time
    sim = MujocoRobot(
        scene=scene, record_view_every=every, record_frames_every=every if args.eyes else 0
    )

    ball = np.array([0.15, -0.10, scene.ball_radius_m])
    sim.set_ball(ball)
    sim.look_at(ball, teleport=True)
    kin = sim.kinematics
    q_start = sim.read_arm()
    q_ball = kin.inverse_kinematics(ball)
    q_lift = kin.inverse_kinematics(ball + np.array([0.0, -0.03, 0.08]), q_start=q_ball)

    reach = minimum_jerk(q_start, q_ball, 1.5, sim.control_rate_hz)
    measured = sim.play(reach)
    sim.step(0.1)
    sim.set_hand(True)
    sim.step(0.3)
    sim.play(minimum_jerk(q_ball, q_lift, 1.0, sim.control_rate_hz))
    sim.step(0.3)

    err = np.degrees(np.abs(measured - reach))
    print(f"reach tracking error: max {err.max():.3f} deg, mean {err.mean():.3f} deg")
    print(
        f"ball held: {sim.ball_held}; lifted by {100 * (sim.ball_position()[2] - ball[2]):.1f} cm"
    )
    rec = sim.recording()
    path = rec.write_gif(args.out / "sim_reach.gif", source="view")
    print(f"wrote {path} ({len(rec.view_frames)} frames, {path.stat().st_size / 1e3:.0f} kB)")
    if args.eyes:
        eyes = rec.write_gif(args.out / "sim_reach_eyes.gif", source="stereo")
        print(f"wrote {eyes}")
    sim.close()


if __name__ == "__main__":
    main()
