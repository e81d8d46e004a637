"""Quickstart: demonstrations -> database -> skill -> query -> trajectory.

Teaches the paper's demonstration set (simulated kinesthetic teaching), stores it
in a SQLite database, learns the reaching skill (DMP parameters by Gaussian
process regression) and generates a movement for a new target, with the
predictive deviation that says how far to trust it.

    python examples/quickstart.py [--out DIR]   (default: a new temporary folder)
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import gpdmp
from gpdmp.robot.hoap3 import HOAP3


def main(out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)

    # 1. The database of example movements (here: the simulated teacher's).
    taught = gpdmp.teach_paper_set(seed=0)
    with gpdmp.MovementDatabase(out_dir / "demos.db") as db:
        db.add_many(taught.demonstrations)
        print(f"database: {len(db)} demonstrations ({taught.summary().splitlines()[0]})")

        # 2. The skill: one DMP per demonstration, a GP from the 3-D endpoint to
        #    the DMP's goal, weights and duration.
        skill = gpdmp.Skill.from_database(db)
    print(f"skill: {skill.n_demos} demonstrations, {skill.layout.n_params} DMP parameters each")

    # 3. A new target (metres, base frame): a DMP ready to run, with deviations.
    target = skill.queries.mean(axis=0) + np.array([0.01, -0.01, 0.005])
    answer = skill.query(target)
    print("goal (rad):", np.round(answer.dmp.goal, 4), "+-", np.round(answer.goal_std_rad, 4))
    print(f"duration: {answer.dmp.duration:.3f} s +- {answer.duration_std_s:.3f} s")

    # 4. The joint trajectory at 120 Hz, and where the hand ends.
    times, q = skill.trajectory(target, rate=120.0)
    hand = HOAP3().forward_kinematics(q[-1])
    print(f"trajectory: {len(times)} samples over {times[-1]:.2f} s")
    print(f"reaching error: {np.linalg.norm(hand - target) * 1000:.2f} mm")

    # 5. Save the skill (no pickle) and load it back.
    skill.save(out_dir / "reach.skill")
    again = gpdmp.Skill.load(out_dir / "reach.skill")
    assert np.allclose(again.query(target).dmp.goal, answer.dmp.goal)
    print(f"saved to {out_dir / 'reach.skill'}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder")
    args = parser.parse_args()
    main(args.out if args.out is not None else Path(tempfile.mkdtemp(prefix="gpdmp-")))
