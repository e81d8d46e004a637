"""Bring your own robot: implement the `Robot` protocol, import demonstrations from CSV.

A real robot needs only the handful of methods of `gpdmp.robot.Robot`: read and
command the arm and the head, open and close the hand, grab images, and wait for
the next control tick. This toy robot follows its joint commands with a
first-order lag (as a position-controlled arm does) and keeps a 120 Hz clock.

Its demonstrations arrive as a CSV file in gpdmp's long format (here exported
from a database, as a recording tool of yours would write it), are imported into
a database, learned, and the 120 Hz controller reaches for a target with it.

    python examples/own_robot.py [OUT_DIR]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

import gpdmp
from gpdmp.robot import HOAP3


class LaggyArm:
    """A robot whose joints follow the commands with a 20 ms time constant."""

    def __init__(self, kinematics: HOAP3, rate_hz: float = 120.0, lag_s: float = 0.02) -> None:
        self._kin = kinematics
        self._rate = rate_hz
        self._blend = 1.0 - np.exp(-1.0 / (rate_hz * lag_s))
        self._q = np.array(kinematics.initial_posture_rad)
        self._q_cmd = self._q.copy()
        self._head = np.zeros(2)
        self._ticks = 0

    # the Robot protocol ---------------------------------------------------
    @property
    def kinematics(self) -> HOAP3:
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

    def read_head(self) -> np.ndarray:
        return self._head.copy()

    def command_head(self, pan_tilt_rad: np.ndarray) -> None:
        self._head = self._kin.clip_head(pan_tilt_rad)

    def set_hand(self, closed: bool) -> None:
        self.hand_closed = closed

    def grab_images(self) -> tuple[np.ndarray, np.ndarray]:
        raise gpdmp.RobotError("this toy robot has no cameras")

    def wait_tick(self) -> None:  # a real robot sleeps until its next deadline here
        self._q += self._blend * (self._q_cmd - self._q)
        self._ticks += 1


def main(out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    kin = HOAP3()

    # Your recordings, in gpdmp's CSV long format (demo_id, time_s, one column per joint, endpoint).
    csv_path = out_dir / "recordings.csv"
    with gpdmp.MovementDatabase(out_dir / "source.db") as src:
        src.add_many(gpdmp.teach_paper_set(seed=1).demonstrations)
        src.export(csv_path)
    with gpdmp.MovementDatabase(out_dir / "mine.db") as db:
        ids = db.import_from(csv_path)
        print(f"imported {len(ids)} demonstrations from {csv_path.name}")
        skill = gpdmp.Skill.from_database(db)

    robot = LaggyArm(kin)
    assert isinstance(robot, gpdmp.robot.Robot)
    target = skill.queries[len(skill.queries) // 2] + np.array([0.0, 0.01, 0.01])
    estimator = gpdmp.KnownTargetEstimator(target, require_view=False)
    controller = gpdmp.ReachController(robot, skill, estimator, truth=lambda r: target)
    outcome = controller.run(max_time_s=15.0)
    print(f"outcome: {outcome.reason}")
    print(f"final hand error: {outcome.final_error_m * 1000:.2f} mm")
    controller.log.save(out_dir / "run.npz")
    print(f"log: {out_dir / 'run.npz'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="gpdmp-")))
