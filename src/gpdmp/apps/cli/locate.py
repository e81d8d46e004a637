"""``gpdmp locate``: the camera-seen endpoints of the demonstrations (the paper's Fig. 7)."""

from __future__ import annotations

import os
from typing import Any

import click

from gpdmp.apps.cli.errors import UserError
from gpdmp.apps.cli.options import _calibration_option, _db_option, _quiet_option, _robot_options
from gpdmp.apps.cli.progress import _Progress, _progress, _summary
from gpdmp.apps.cli.robots import _database_robot, _is_hoap3, _load_calibration


@click.command()
@_db_option(
    "The movement database (SQLite): the camera-seen endpoints of its demonstrations are "
    "written into it (one transaction, at the end)."
)
@_calibration_option(
    "The cameras' calibration written by `gpdmp calibrate` (the rig the robot believes "
    "in). Needed for the HOAP-3; any other arm: default the scene's fixed pair, exactly."
)
@click.option(
    "--every",
    type=click.IntRange(1, 100_000),
    default=1,
    show_default=True,
    metavar="N",
    help="Locate every N-th demonstration only (1: all); `learn --camera` then learns from those.",
)
@_robot_options(
    "Default: the built-in arm with the database's joints. The HOAP-3 (the paper's "
    "simulated humanoid) looks with its head cameras and servos onto the ball in its hand; "
    "any other arm is simulated with the scene's fixed stereo pair."
)
@_quiet_option()
def locate(
    db_path: str,
    calibration_path: str | None,
    every: int,
    robot_spec: str | None,
    tip: str | None,
) -> None:
    """Record the camera-seen endpoints of the demonstrations (the paper's Fig. 7), in the simulator.

    Each demonstration's final posture is taken, the ball put in the hand and
    located by the cameras; where the cameras see it is stored as the
    demonstration's camera endpoint (None where they did not see it). A skill
    learned on them (`gpdmp learn --camera`) carries the cameras' bias in its
    targets, so that it cancels when reaching with the same cameras.
    """
    calibration = _load_calibration(calibration_path)
    demos, arm, skipped = _database_robot(db_path, robot_spec, tip, need_arm=True, what="locate")
    if not demos:
        raise UserError(f"{db_path} holds no demonstration to locate")
    hoap3 = _is_hoap3(arm)
    if hoap3 and calibration is None:
        raise UserError(
            "--calibration FILE is needed for the HOAP-3's head cameras: write one with "
            "`gpdmp calibrate` (see 'gpdmp --help', a typical session)"
        )
    if not os.access(db_path, os.W_OK):
        raise UserError(f"--db {db_path!r} is not writable: the endpoints could not be stored")
    chosen = demos[::every]
    stage = f"locating {len(chosen)} endpoints with the cameras"
    with _progress() as bar:
        bar.update("starting the simulator")
        if hoap3:
            seen, info = _locate_hoap3(chosen, calibration, bar, stage)
        else:
            seen, info = _locate_arm(arm, chosen, calibration, bar, stage), {}
    from gpdmp.learning.database import MovementDatabase

    with MovementDatabase(db_path) as db:  # one transaction: all or nothing
        db.set_camera_endpoints(seen)
    located = [d for d in chosen if seen.get(int(d.id)) is not None]
    not_seen = len(chosen) - len(located)
    who = f"the {arm.name}" + (f" ({calibration_path})" if calibration_path else "")
    click.echo(
        f"located {len(located)} of {len(chosen)} endpoints with the cameras of {who}"
        + (f"; {not_seen} not seen (no camera endpoint)" if not_seen else "")
        + (f"; skipped {skipped} demonstrations of other joints" if skipped else "")
    )
    _echo_located(info, seen, located)
    _summary(
        "locate",
        f"{len(located)} camera-seen endpoints stored in {db_path}; next: gpdmp learn "
        f"--db {db_path} --camera --out DIR",
    )


def _locate_hoap3(
    chosen: list[Any], calibration: Any, bar: _Progress, stage: str
) -> tuple[dict[int, Any], dict[int, dict[str, Any]]]:
    """The HOAP-3 looks with its head cameras: (seen endpoint by id, how each was seen)."""
    from gpdmp.apps.experiment import ExperimentConfig, _locate_endpoints
    from gpdmp.perception import VisionErrorModel
    from gpdmp.sim import MujocoRobot, SceneConfig

    sim = MujocoRobot(scene=SceneConfig.paper(plate_marks=False))
    try:
        bar.finish("starting the simulator")
        rig = VisionErrorModel(calibration=calibration).rig(sim.kinematics)
        return _locate_endpoints(
            sim,
            chosen,
            rig,
            ExperimentConfig(locate_every=1),
            lambda done, total: bar.update(stage, done, total),
        )
    finally:
        sim.close()


def _locate_arm(
    arm: Any, chosen: list[Any], calibration: Any | None, bar: _Progress, stage: str
) -> dict[int, Any]:
    """Any other arm is seen by the scene's fixed stereo pair: the seen endpoint by id."""
    from gpdmp.perception import FixedStereoRig, locate_endpoints
    from gpdmp.sim import MujocoArmRobot

    robot = MujocoArmRobot(arm)
    try:
        bar.finish("starting the simulator")
        if calibration is not None:
            rig = FixedStereoRig.from_calibration(calibration, robot.camera_pose("left"))
        else:
            rig = FixedStereoRig.from_robot(robot)
        found = locate_endpoints(robot, chosen, rig, progress=bar.counter(stage))
    finally:
        robot.close()
    return {int(d.id): p for d, p in zip(chosen, found, strict=True)}


def _echo_located(
    info: dict[int, dict[str, Any]], seen: dict[int, Any], located: list[Any]
) -> None:
    """How the endpoints were seen (HOAP-3) and how far the cameras put them, mm."""
    import numpy as np

    if info:
        hows = [v["how"] for v in info.values()]
        for how in sorted(set(hows)):
            click.echo(f"  {hows.count(how):4d} {how}")
    shifts = [
        float(np.linalg.norm(np.asarray(seen[int(d.id)]) - np.asarray(d.endpoint))) * 1e3
        for d in located
        if d.endpoint is not None
    ]
    if shifts:
        click.echo(
            f"camera-seen minus kinematic endpoint: mean {np.mean(shifts):.1f} mm, "
            f"median {np.median(shifts):.1f} mm, max {np.max(shifts):.1f} mm"
        )
