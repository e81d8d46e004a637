"""Simulated Franka Panda: the fixed stereo pair sees the ball, gpdmp's controller reaches and grasps it; a GIF.

Builds the Panda's scene (its own description with position servos, a two-jaw
hand, a ball on a plate, a fixed stereo pair in front of the workspace), learns
a skill from 50 synthetic reaches (inverse kinematics of a 5 x 5 grid around the
ball at two heights, minimum-jerk joint paths of 1.5 s at 120 Hz), then runs
:class:`gpdmp.ReachController` on the simulated robot with
:class:`gpdmp.perception.FixedStereoEstimator`: the arm has no head, so the
controller goes straight to ESTIMATE (the pair's images, every tick), then
CHECK, REACH (the DMP at 120 Hz, following the ball), GRASP (the hand closes)
and RETURN (back to the start posture, carrying the ball). The cameras are the
simulator's true ones, or ``--calibrate`` calibrates the pair on the robot
first. With ``--moving`` the ball rolls 4 cm across the plate during the reach
and comes to rest; the DMP's goal follows it.

Writes the third-person view as ``DIR/panda_reach.gif`` (``panda_reach_moving.gif``
with ``--moving``), one frame at the grasp as ``DIR/panda_reach_frame.png`` and,
with ``--stereo``, the pair's images as ``DIR/panda_reach_stereo.gif``.

Run: ``python examples/panda_reach_gif.py --out DIR [--calibrate] [--stereo] [--moving]``
(about 15 s on two cores, most of it rendering).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp import ReachController
from gpdmp.core.dmp import minimum_jerk
from gpdmp.errors import GpdmpError
from gpdmp.learning.database import Demonstration
from gpdmp.learning.skill import Skill
from gpdmp.perception import FixedStereoEstimator, FixedStereoRig, calibrate_fixed_pair
from gpdmp.reach.controller import Phase
from gpdmp.robot.arm import load_arm
from gpdmp.sim import ArmSceneConfig, MujocoArmRobot, write_gif

RATE_HZ = 120.0
EVERY = 4  # a view frame every 4 ticks: 30 frames per second of simulated time


def learn_skill(arm: Any, ball_m: np.ndarray, duration_s: float = 1.5) -> Skill:
    """A skill from synthetic reaches to a 5 x 5 grid (12 cm) around the ball, at its height and 4 cm up."""
    q0 = np.asarray(arm.initial_posture_rad, dtype=float)
    u = np.linspace(-0.06, 0.06, 5)
    targets = [ball_m + np.array([x, y, z]) for z in (0.0, 0.04) for x in u for y in u]
    n = round(duration_s * RATE_HZ)
    s = minimum_jerk(np.arange(n + 1) / n)[:, None]
    demos = []
    for p in targets:
        q = q0 + s * (arm.inverse_kinematics(p, q0) - q0)
        demos.append(Demonstration(q, rate_hz=RATE_HZ, joint_names=arm.joint_names,
                                   endpoint=arm.forward_kinematics(q[-1])))  # fmt: skip
    return Skill.from_demonstrations(demos, n_basis=15)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=Path("."), metavar="DIR", help="output folder [.]"
    )
    parser.add_argument("--calibrate", action="store_true", help="calibrate the pair first")
    parser.add_argument("--stereo", action="store_true", help="also write the stereo images")
    parser.add_argument(
        "--moving", action="store_true", help="the ball rolls 4 cm across the plate (4 cm/s)"
    )
    args = parser.parse_args()
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        arm = load_arm("panda")
        scene = ArmSceneConfig(view_size_px=(400, 300))
        robot = MujocoArmRobot(arm, scene)
        if args.calibrate:
            rig = calibrate_fixed_pair(robot)
            print(
                f"calibrated: stereo RMS {rig.stereo_rms_px:.3f} px, hand-eye RMS "
                f"{rig.hand_eye_rms_m * 1000:.2f} mm, fx {rig.left.fx:.2f} px"
            )
        else:
            rig = FixedStereoRig.from_robot(robot)
        ball = robot.ball_position()
        robot.close()
        skill = learn_skill(arm, ball)
        print(f"skill: {skill.n_demos} demonstrations around the ball at {np.round(ball, 3)} m")

        robot = MujocoArmRobot(
            arm,
            scene,
            record_view_every=EVERY,
            record_frames_every=EVERY if args.stereo else 0,
        )
        if args.moving:
            start = ball + np.array([0.0, -0.04, 0.0])
            roll = np.array([0.0, 0.04, 0.0])  # 4 cm at 4 cm/s from 0.3 s, then still
            robot.set_ball_path(lambda t: start + roll * min(max(t - 0.3, 0.0), 1.0))
        controller = ReachController(robot, skill, FixedStereoEstimator(rig))
        outcome = controller.run(max_time_s=12.0)
        log = controller.log
        print(f"outcome: {outcome.reason}; {len(log)} ticks, {outcome.goal_changes} goal changes")
        if outcome.final_error_m is not None:
            print(f"final hand error: {outcome.final_error_m * 1000:.2f} mm to the true ball")
        grasp = np.flatnonzero(log.phase == int(Phase.GRASP))
        print(f"ball held: {robot.ball_held}; lifted by "
              f"{(robot.ball_position()[2] - ball[2]) * 100:.1f} cm")  # fmt: skip
        print(outcome.timing.table())
        rec = robot.recording()
        name = "panda_reach_moving" if args.moving else "panda_reach"
        gif = rec.write_gif(args.out / f"{name}.gif", source="view")
        frames = rec.view_frames
        k = int(grasp[-1]) // EVERY if grasp.size else len(frames) - 1
        import imageio.v3 as iio

        iio.imwrite(args.out / f"{name}_frame.png", frames[min(k, len(frames) - 1)])
        print(f"wrote {gif} ({len(frames)} frames) and {args.out / f'{name}_frame.png'}")
        if args.stereo:
            pair = np.concatenate([rec.frames_left, rec.frames_right], axis=2)
            print(f"wrote {write_gif(args.out / f'{name}_stereo.gif', pair, fps=30.0)}")
        robot.close()
        if not outcome.success:
            return 1
    except GpdmpError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
