"""``gpdmp teach``: the demonstration set of a robot (HOAP-3: the paper's)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from gpdmp.apps.cli.errors import UserError
from gpdmp.apps.cli.files import _check_output_file, _is_url, _new_database
from gpdmp.apps.cli.options import (
    _db_option,
    _Decorator,
    _quiet_option,
    _robot_options,
    _seed_option,
)
from gpdmp.apps.cli.progress import _echo_block, _progress, _step, _summary
from gpdmp.apps.cli.robots import _describe_joints, _is_hoap3, _load_robot
from gpdmp.errors import GpdmpError


def _teacher_options() -> _Decorator:
    """``--teacher FILE.json`` into ``teacher_path`` and ``--careful-teacher``."""

    def decorate(f: Callable[..., Any]) -> Callable[..., Any]:
        f = click.option(
            "--careful-teacher",
            is_flag=True,
            help="The careful teacher (TeachingConfig.careful(): a steady elbow swivel, "
            "little noise); HOAP-3 only.",
        )(f)
        return click.option(
            "--teacher",
            "teacher_path",
            default=None,
            metavar="FILE",
            type=click.Path(exists=True, dir_okay=False),
            help="The teacher's settings, a JSON file of TeachingConfig fields "
            "(TeachingConfig.to_json; missing fields: defaults); HOAP-3 only.",
        )(f)

    return decorate


def _teacher_config(teacher_path: str | None, careful: bool) -> Any | None:
    """The :class:`gpdmp.teach.hoap3.TeachingConfig` of ``--teacher`` / ``--careful-teacher`` (or None)."""
    if teacher_path is not None and careful:
        raise UserError("give --teacher FILE or --careful-teacher, not both")
    if teacher_path is None and not careful:
        return None
    from gpdmp.teach.hoap3 import TeachingConfig

    if careful:
        return TeachingConfig.careful()
    try:
        return TeachingConfig.from_json(teacher_path)  # type: ignore[arg-type]
    except GpdmpError as exc:
        detail = str(exc)
        raise UserError(
            detail if str(teacher_path) in detail else f"--teacher {teacher_path}: {detail}"
        ) from exc


@click.command(name="teach")
@_db_option("The movement database file (SQLite); created if missing.", exists=False)
@_seed_option("Seeds every draw.")
@click.option(
    "--append",
    is_flag=True,
    help="Add to a database that already holds demonstrations of the same joints "
    "(default: refuse).",
)
@_teacher_options()
@_robot_options(
    "Default: hoap3 (the paper's 148 targets). Any other arm: the paper's kind of layout "
    "(a plate of targets at four distances) placed in that arm's reachable workspace, "
    "demonstrated by gpdmp.teach.arm's synthetic kinesthetic teacher."
)
@click.option(
    "--grasp",
    type=click.Choice(["point", "top"]),
    default="point",
    show_default=True,
    help="point: the paper's reach to a point; top: the tool straight down at yaws within "
    "+-60 deg of the arm's front (arms with orientation, e.g. --robot panda); learn such a set "
    "with `gpdmp learn --context position_yaw`.",
)
@_quiet_option()
def teach_command(
    db_path: str,
    seed: int,
    append: bool,
    teacher_path: str | None,
    careful_teacher: bool,
    robot_spec: str | None,
    tip: str | None,
    grasp: str,
) -> None:
    """Create a demonstration set for the robot (HOAP-3: the paper's 148 targets).

    The demonstrations' joint names are the robot's own (e.g. panda_joint1 ...).
    --teacher FILE.json or --careful-teacher set the HOAP-3 teacher's settings
    (gpdmp.teach.hoap3.TeachingConfig: swivel, noise, speed ...).
    """
    from gpdmp.learning.database import MovementDatabase

    if tip is not None and robot_spec is None:
        raise UserError("--tip needs --robot (the description file the tip belongs to)")
    config = _teacher_config(teacher_path, careful_teacher)
    arm = _load_robot(robot_spec or "hoap3", tip)
    if config is not None and not _is_hoap3(arm):
        raise UserError(
            f"--teacher and --careful-teacher set the HOAP-3's teacher; the {arm.name} is "
            "taught by gpdmp.teach.arm"
        )
    if grasp == "top" and (_is_hoap3(arm) or not hasattr(arm, "tip_pose")):
        raise UserError(
            f"--grasp top needs an arm with a tool orientation (e.g. --robot panda), "
            f"not the {arm.name}"
        )
    _check_teach_database(db_path, arm, append)  # before the long teaching
    result = _teach_set(arm, config, grasp, seed)
    # the database file is created only now, so a failed teaching leaves none behind
    with _new_database(db_path), MovementDatabase(db_path) as db:
        _refuse_if_full(db, db_path, arm, append)
        ids = db.add_many(result.demonstrations)
        total = len(db)
    _echo_block(result.summary())
    for d in result.dropped:
        xyz = " ".join(f"{c:+.3f}" for c in d.position_m)
        click.echo(f"  dropped #{d.index} ({d.label}, {xyz} m): {d.reason}")
    if config is not None:
        click.echo(f"teacher: {'careful' if careful_teacher else teacher_path}")
    span = f" (ids {ids[0]}..{ids[-1]})" if ids else ""
    click.echo(f"stored {len(ids)} demonstrations{span}; {db_path} now holds {total}")
    if not _is_hoap3(arm):
        click.echo(f"joints: {', '.join(arm.joint_names)}")
    _summary("teach", f"{len(ids)} demonstrations of the {arm.name} stored in {db_path}")


def _refuse_if_full(db: Any, db_path: str, arm: Any, append: bool) -> None:
    """A database that holds demonstrations (without ``--append``) or another robot's: refused."""
    names = tuple(arm.joint_names)
    if len(db) and not append:
        raise UserError(
            f"{db_path} already holds {len(db)} demonstrations; pass --append to add to it"
        )
    other = [s for s in db.info().joint_sets if tuple(s) != names]
    if other:
        raise UserError(
            f"{db_path} holds demonstrations of {_describe_joints(tuple(other[0]))}, "
            f"not those of the robot {arm.name!r} ({_describe_joints(names)}); "
            "use another database"
        )


def _check_teach_database(db_path: str, arm: Any, append: bool) -> None:
    """Check ``--db`` before teaching: an existing one with :func:`_refuse_if_full`, a new one's folder."""
    from gpdmp.learning.database import MovementDatabase

    if _is_url(db_path):  # a server database: create the tables if there are none
        with MovementDatabase(db_path) as db:
            _refuse_if_full(db, db_path, arm, append)
    elif Path(db_path).exists():
        with MovementDatabase.open(db_path) as db:
            _refuse_if_full(db, db_path, arm, append)
    else:
        _check_output_file(db_path, "--db")


def _teach_set(arm: Any, config: Any | None, grasp: str, seed: int) -> Any:
    """The teacher's result: the HOAP-3's paper set, or any other arm's (at least one demonstration)."""
    if _is_hoap3(arm):
        from gpdmp.teach.hoap3 import teach_paper_set

        with _progress() as bar:
            bar.update("teaching the HOAP-3")
            return teach_paper_set(
                seed=seed, config=config, progress=bar.counter("teaching the HOAP-3")
            )
    from gpdmp.teach.arm import ArmTeachingConfig, teach_arm_set

    with _step(f"teaching the {arm.name}"):
        result = teach_arm_set(arm, ArmTeachingConfig(grasp=grasp), seed=seed)
    if not result.demonstrations:
        raise UserError(
            f"the teacher could not demonstrate any target for the robot {arm.name!r} "
            f"({result.summary()}); nothing was written"
        )
    return result
