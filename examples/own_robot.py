"""Bring your own robot: a 6-joint arm from its URDF, its own CSV demonstrations, the controller.

A robot that is not the HOAP-3: the arm of ``examples/arm6.urdf`` (6 revolute
joints, no head, no cameras), loaded with :func:`gpdmp.robot.arm.load_arm`. This
script

1. records 16 reaches of that arm (synthetic here: inverse kinematics of points
   on a plate at two distances, minimum-jerk joint paths of 1.5 s at 120 Hz) and
   writes them as a CSV file in gpdmp's long format, as a recording tool of
   yours would;
2. reads the CSV back as a user would (:func:`gpdmp.learning.database.read_csv`, with its
   checks), stores it in a movement database, learns a skill from it and
   queries the skill for a new target;
3. runs the 120 Hz reaching controller on a robot of that arm: ``LaggyArm``
   implements only the arm part of :class:`gpdmp.robot.hoap3.Robot` (no head, no
   cameras): the controller skips SEARCH and SERVO and starts at ESTIMATE.

    python examples/own_robot.py [--out DIR]   (default: a new temporary folder)
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

import gpdmp
from gpdmp.core.dmp import minimum_jerk
from gpdmp.learning.database import Demonstration, read_csv, write_csv
from gpdmp.robot.arm import load_arm

HERE = Path(__file__).resolve().parent
RATE_HZ = 120.0


class LaggyArm:
    """A robot whose joints follow the commands with a 20 ms time constant (the arm part only)."""

    def __init__(self, kinematics: Any, rate_hz: float = RATE_HZ, lag_s: float = 0.02) -> None:
        self._kin = kinematics
        self._rate = rate_hz
        self._blend = 1.0 - np.exp(-1.0 / (rate_hz * lag_s))
        self._q = np.array(kinematics.initial_posture_rad, dtype=float)
        self._q_cmd = self._q.copy()
        self._ticks = 0
        self.hand_closed = False

    # the Robot protocol ---------------------------------------------------
    @property
    def kinematics(self) -> Any:
        return self._kin

    @property
    def control_rate_hz(self) -> float:
        return self._rate

    @property
    def time_s(self) -> float:
        return self._ticks / self._rate

    def read_arm(self) -> np.ndarray:
        return self._q.copy()

    def command_arm(self, q_rad: np.ndarray) -> None:
        self._q_cmd = self._kin.clip_to_limits(q_rad)

    def set_hand(self, closed: bool) -> None:
        self.hand_closed = closed

    def wait_tick(self) -> None:  # a real robot sleeps until its next deadline here
        self._q += self._blend * (self._q_cmd - self._q)
        self._ticks += 1


def record_reaches(arm: Any, duration_s: float = 1.5) -> list[Demonstration]:
    """Reaches from the start posture to points on a 12 x 12 cm plate at two distances."""
    q0 = np.asarray(arm.initial_posture_rad, dtype=float)
    centre = arm.forward_kinematics(q0) + np.array([0.08, 0.0, 0.0])
    u = np.linspace(-0.06, 0.06, 4)
    points = [centre + np.array([x, y, z]) for x in (-0.03, 0.03) for y in u for z in u[::2] + 0.02]
    n = round(duration_s * RATE_HZ)
    s = minimum_jerk(np.arange(n + 1) / n)[:, None]
    demos = []
    for p in points:
        q = q0 + s * (arm.inverse_kinematics(p, q0) - q0)
        demos.append(Demonstration(q, rate_hz=RATE_HZ, joint_names=arm.joint_names,
                                   endpoint=arm.forward_kinematics(q[-1])))  # fmt: skip
    return demos


def main(out_dir: Path) -> int:
    out_dir.mkdir(parents=True, exist_ok=True)
    arm = load_arm(HERE / "arm6.urdf", tip="tool0", initial_posture_rad=[0, 0.3, 0.6, 0, 0.5, 0])
    print(f"arm {arm.name}: {arm.n_joints} joints {', '.join(arm.joint_names)}")

    # 1. your recordings, in gpdmp's CSV long format (demo_id, time_s, <joint>_rad..., endpoint)
    csv_path = out_dir / "recordings.csv"
    write_csv(record_reaches(arm), csv_path)

    # 2. read them back as a user would, store, learn, query
    demos = read_csv(csv_path)
    print(f"read {len(demos)} demonstrations from {csv_path.name}")
    with gpdmp.MovementDatabase(out_dir / "mine.db") as db:
        db.add_many(demos)
        skill = gpdmp.Skill.from_database(db)
    target = skill.queries.mean(axis=0) + np.array([0.0, 0.022, 0.013])
    goal = skill.query(target).dmp.goal
    print(f"query at {np.round(target, 3)} m: goal reaches it within "
          f"{np.linalg.norm(arm.forward_kinematics(goal) - target) * 1000:.2f} mm")  # fmt: skip

    # 3. the 120 Hz controller on the arm (no head: straight to ESTIMATE)
    robot = LaggyArm(arm)
    assert isinstance(robot, gpdmp.robot.hoap3.Robot)
    estimator = gpdmp.KnownTargetEstimator(target)
    controller = gpdmp.ReachController(robot, skill, estimator)
    outcome = controller.run(max_time_s=15.0)
    print(f"outcome: {outcome.reason}")
    if outcome.final_error_m is not None:
        print(f"final hand error: {outcome.final_error_m * 1000:.2f} mm "
              f"(median controller tick {outcome.timing.control_median_s * 1e3:.3f} ms)")  # fmt: skip
    controller.log.save(out_dir / "run.npz")
    print(f"log: {out_dir / 'run.npz'} ({controller.log.n_joints} joint columns)")
    return 0 if outcome.success else 1


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder")
    args = parser.parse_args()
    raise SystemExit(
        main(args.out if args.out is not None else Path(tempfile.mkdtemp(prefix="gpdmp-")))
    )
