"""Simulated Franka Panda: see the ball with the fixed stereo pair, reach it, grasp it; write a GIF.

Builds the Panda's scene (its own description with position servos, a two-jaw
hand, a ball on a plate, a fixed stereo pair in front of the workspace), finds
the ball with the fixed pair (true camera poses, or ``--calibrate`` to calibrate
the pair on the robot first), plans the reach in joint space (inverse kinematics
of the seen ball, a 1.5 s minimum-jerk profile at 120 Hz), closes the hand,
lifts the ball and writes the third-person view as ``DIR/panda_reach.gif`` (and
``DIR/panda_reach_frame.png``, one frame at the grasp, and
``DIR/panda_reach_stereo.gif`` with ``--stereo``). With ``--moving`` the ball
rolls across the plate at 5 cm/s: two sightings give its velocity, the reach
goes where the ball will be and the hand closes as it arrives
(``panda_reach_moving.gif``).

The reach is a plain joint-space path; to drive it with gpdmp's controller
instead, replace :func:`joint_space_reach` by a ``gpdmp.ReachController`` run on
the same robot (``MujocoArmRobot`` implements the arm part of ``gpdmp.robot.Robot``).

Run: ``python examples/panda_reach_gif.py --out DIR [--calibrate] [--stereo] [--moving]``
(about 10 s on two cores, most of it rendering).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gpdmp.arm import load_arm
from gpdmp.dmp import minimum_jerk
from gpdmp.errors import GpdmpError
from gpdmp.sim import ArmSceneConfig, MujocoArmRobot, write_gif
from gpdmp.vision import FixedStereoEstimator, FixedStereoRig, calibrate_fixed_pair


def joint_space_reach(robot: MujocoArmRobot, target_m: np.ndarray, duration_s: float) -> np.ndarray:
    """Move the tip to ``target_m`` along a minimum-jerk joint path; return the tracking error (T, n)."""
    arm = robot.kinematics
    q0 = robot.read_arm()
    q1 = arm.inverse_kinematics(target_m, q0)
    n = round(duration_s * robot.control_rate_hz)
    ref = q0 + minimum_jerk(np.arange(1, n + 1) / n)[:, None] * (q1 - q0)
    return robot.play(ref) - ref


def intercept(
    robot: MujocoArmRobot, estimator: FixedStereoEstimator, duration_s: float
) -> np.ndarray | None:
    """Reach a moving ball: two sightings give its velocity, the reach goes where it will be.

    The hand is told to close 0.2 s before the arrival, so that the jaws close as
    the tip meets the ball. Returns the tracking error (T, n), or None if the
    ball was not seen.
    """
    first = estimator.estimate(robot)
    robot.step(0.25)
    second = estimator.estimate(robot)
    if first is None or second is None:
        return None
    velocity = (second - first) / 0.25
    target = second + velocity * duration_s
    arm = robot.kinematics
    q0 = robot.read_arm()
    q1 = arm.inverse_kinematics(target, q0)
    n = round(duration_s * robot.control_rate_hz)
    ref = q0 + minimum_jerk(np.arange(1, n + 1) / n)[:, None] * (q1 - q0)
    close_at = n - round(0.2 * robot.control_rate_hz)
    measured = np.empty_like(ref)
    for k, q in enumerate(ref):
        if k == close_at:
            robot.set_hand(True)
        robot.command_arm(q)
        robot.wait_tick()
        measured[k] = robot.read_arm()
    return measured - ref


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("."), help="output directory")
    parser.add_argument("--calibrate", action="store_true", help="calibrate the pair first")
    parser.add_argument("--stereo", action="store_true", help="also write the stereo images")
    parser.add_argument(
        "--moving", action="store_true", help="the ball rolls across the plate (5 cm/s)"
    )
    args = parser.parse_args()
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        arm = load_arm("panda")
        every = 4  # 30 frames per second of simulated time
        robot = MujocoArmRobot(arm, ArmSceneConfig(view_size_px=(400, 300)))
        if args.calibrate:
            rig = calibrate_fixed_pair(robot)
            print(
                f"calibrated: stereo RMS {rig.stereo_rms_px:.3f} px, hand-eye RMS "
                f"{rig.hand_eye_rms_m * 1000:.2f} mm, fx {rig.left.fx:.2f} px"
            )
            robot.reset()
        else:
            rig = FixedStereoRig.from_robot(robot)
        robot = MujocoArmRobot(
            arm,
            ArmSceneConfig(view_size_px=(400, 300)),
            record_view_every=every,
            record_frames_every=every if args.stereo else 0,
        )
        estimator = FixedStereoEstimator(rig)
        seen = estimator.estimate(robot)
        if seen is None:
            print(f"the cameras do not see the ball: {estimator.last.reason}", file=sys.stderr)
            return 1
        truth = robot.ball_position()
        print(f"ball seen at {np.round(seen, 4)} m (true {np.round(truth, 4)}; "
              f"error {np.linalg.norm(seen - truth) * 1000:.1f} mm)")  # fmt: skip
        if args.moving:
            start = truth - np.array([0.0, 0.08, 0.0])
            robot.set_ball_path(lambda t: start + np.array([0.0, 0.05 * t, 0.0]))
            moving_error = intercept(robot, estimator, 1.5)
            if moving_error is None:
                print("the cameras lost the moving ball", file=sys.stderr)
                return 1
            error = moving_error
            robot.step(0.2)
            truth = robot.ball_position()
            seen = truth
        else:
            error = joint_space_reach(robot, seen, 1.5)
            robot.step(0.1)
            robot.set_hand(True)
            robot.step(0.3)
        frame = robot.render("view")
        lift = seen + np.array([0.0, 0.0, 0.12])
        joint_space_reach(robot, lift, 1.0)
        robot.step(0.3)
        deg = np.degrees(np.abs(error))
        print(f"reach tracking error: max {deg.max():.3f} deg, mean {deg.mean():.3f} deg")
        print(f"ball held: {robot.ball_held}; lifted by "
              f"{(robot.ball_position()[2] - truth[2]) * 100:.1f} cm")  # fmt: skip
        rec = robot.recording()
        name = "panda_reach_moving" if args.moving else "panda_reach"
        gif = rec.write_gif(args.out / f"{name}.gif", source="view")
        import imageio.v3 as iio

        iio.imwrite(args.out / f"{name}_frame.png", frame)
        print(f"wrote {gif} ({len(rec.view_frames)} frames) and {args.out / f'{name}_frame.png'}")
        if args.stereo:
            frames = np.concatenate([rec.frames_left, rec.frames_right], axis=2)
            print(f"wrote {write_gif(args.out / f'{name}_stereo.gif', frames, fps=30.0)}")
        robot.close()
    except GpdmpError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
