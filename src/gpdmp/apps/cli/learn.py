"""``gpdmp learn``: a reaching skill from a database (paper Sec. IV), optionally followed."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from gpdmp.apps.cli.errors import UserError
from gpdmp.apps.cli.files import _check_output_folder
from gpdmp.apps.cli.options import (
    _BoundedFloat,
    _db_option,
    _flag_option,
    _gp_mean_option,
    _out_option,
    _quiet_option,
    _robot_options,
)
from gpdmp.apps.cli.progress import _step, _summary
from gpdmp.apps.cli.robots import (
    _camera_demos,
    _database_robot,
    _describe_joints,
    _gp_options,
    _is_hoap3,
)


def _follow_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``learn --follow``: keep learning as demonstrations arrive (gpdmp.learning.follow)."""
    for option in reversed(
        [
            click.option(
                "--follow",
                is_flag=True,
                help="Keep the skill current: poll the database, add new demonstrations "
                "incrementally and publish each new skill atomically (--out becomes a link to "
                "the newest version in OUT.versions/). Ends on Ctrl-C, --max-updates or "
                "--stop-file.",
            ),
            click.option(
                "--poll",
                "poll_s",
                type=_BoundedFloat(0.0, 3600.0, lo_open=True, unit="s"),
                default=1.0,
                show_default=True,
                help="--follow: seconds between polls.",
            ),
            click.option(
                "--refit-drop",
                type=_BoundedFloat(0.0, 1e9, unit="nats"),
                default=0.05,
                show_default=True,
                help="--follow: refit the hyperparameters when the log marginal likelihood per "
                "training value drops by more than this since the last fit.",
            ),
            click.option(
                "--max-updates",
                type=click.IntRange(1, None),
                default=None,
                help="--follow: stop after this many published skills.",
            ),
            click.option(
                "--stop-file",
                type=click.Path(dir_okay=False),
                default=None,
                help="--follow: stop when this file exists.",
            ),
        ]
    ):
        f = option(f)
    return f


def _follow(skill: Any, db_path: str, out_path: str, task: str | None, opts: dict) -> None:
    """Publish ``skill`` and follow the database (``learn --follow``) until stopped."""
    from gpdmp.learning.follow import follow_database, publish_skill

    publish_skill(skill, out_path, 0)
    click.echo(f"following {db_path}: published {skill.n_demos} demonstrations at {out_path}")

    def done(s: Any, path: Path) -> None:
        click.echo(f"published {s.n_demos} demonstrations -> {path}")

    updates = follow_database(
        db_path,
        out_path,
        skill=skill,
        task=task,
        poll_s=opts["poll_s"],
        refit_drop=opts["refit_drop"],
        max_updates=opts["max_updates"],
        stop_file=opts["stop_file"],
        on_publish=done,
        on_event=lambda msg: click.echo(msg, err=True),
    )
    n_refit = sum(u.refit for u in updates)
    click.echo(f"stopped after {len(updates)} updates ({n_refit} refits); {out_path} is current")


@click.command()
@_db_option("Movement database (SQLite).")
@_out_option("out_path", "Skill folder to write.", required=True, type=click.Path(file_okay=False))
@_flag_option("--camera", "Learn from the camera-seen endpoints instead of the kinematic ones.")
@click.option(
    "--hyperparameters",
    type=click.Choice(["per_group", "shared", "per_output"]),
    default="per_group",
    show_default=True,
    help="Which DMP parameters share GP hyperparameters.",
)
@click.option(
    "--n-basis",
    type=click.IntRange(1, 1000),
    default=25,
    show_default=True,
    help="Basis functions per joint.",
)
@click.option(
    "--refine",
    is_flag=True,
    help="Opt-in kinematic refinement through the robot's kinematics (`gpdmp query` and "
    "`gpdmp reach` then refine too). HOAP-3: the GP also predicts the hand endpoint and each "
    "query corrects the goal by Gauss-Newton steps until the hand is at the target. Any other "
    "arm: the calibrated refinement (the GP also predicts where the kinematic model puts the "
    "hand, and the goal is refined in the model towards that prediction, so that the model's "
    "own error, a real robot's imperfect description, is calibrated by the demonstrations).",
)
@_robot_options(
    "Default: the built-in arm with the database's joints (else an unnamed robot, recorded "
    "by its joint names). With --robot only the demonstrations with its joints are learned."
)
@click.option(
    "--task",
    default=None,
    metavar="NAME",
    help="Learn only from the demonstrations of this task (`gpdmp db info` lists them).",
)
@_gp_mean_option()
@click.option(
    "--context",
    type=click.Choice(["position", "position_yaw", "pose"]),
    default="position",
    show_default=True,
    help="Task parameters of the query: the position (the paper), position and tool yaw, or "
    "position and full tool rotation (from the robot's kinematics, else the demonstrations' "
    "metadata final_yaw_rad / final_quat_wxyz); query with --yaw or --quat.",
)
@_follow_options
@_quiet_option()
def learn(
    db_path: str,
    out_path: str,
    camera: bool,
    hyperparameters: str,
    n_basis: int,
    refine: bool,
    robot_spec: str | None,
    tip: str | None,
    task: str | None,
    gp_mean: str,
    context: str,
    **follow_opts: Any,
) -> None:
    """Learn a reaching skill from every demonstration of a database (paper Sec. IV).

    The skill records the robot it was learned for (name, joint names, a hash of
    its kinematic description); `gpdmp query` and `gpdmp reach` refuse another
    robot. The GP's mean is linear for the HOAP-3 and constant for any other arm
    (--gp-mean).
    """
    import time

    _check_skill_folder(out_path)  # before the learning, and creating nothing
    demos, arm, skipped = _database_robot(
        db_path, robot_spec, tip, need_arm=refine, what="learn from", task=task
    )
    left_out = 0
    if camera:  # the demonstrations the cameras did not see are left out, as in the paper
        demos, left_out = _camera_demos(demos, db_path)
    if len(demos) < 2:
        raise UserError(f"the database holds {len(demos)} demonstrations; a skill needs 2")
    query = "camera_endpoint" if camera else "endpoint"
    kwargs = _skill_options(gp_mean, arm, context, refine)
    start = time.perf_counter()
    with _step(f"learning from {len(demos)} demonstrations"):
        skill = _learn_skill(demos, arm, query, n_basis, hyperparameters, refine, kwargs)
    if follow_opts.pop("follow"):
        return _follow(skill, db_path, out_path, task, follow_opts)
    with _step("saving the skill"):
        skill.save(out_path)
    took = time.perf_counter() - start
    if left_out:
        click.echo(f"note: {left_out} demonstrations have no camera-seen endpoint: left out")
    _echo_learned(skill, query, took, skipped)
    click.echo(f"wrote {out_path}")
    _summary("learn", f"a skill of {skill.n_demos} demonstrations ({query}) written to {out_path}")


def _check_skill_folder(out_path: str) -> None:
    """``--out`` is a new folder, an empty one or a saved skill (which is replaced)."""
    _check_output_folder(out_path, "--out")
    if Path(out_path).is_dir() and any(Path(out_path).iterdir()):
        if not (Path(out_path) / "skill.json").is_file():
            raise UserError(f"--out {out_path!r} is a folder that is not a saved gpdmp skill")


def _skill_options(gp_mean: str, arm: Any | None, context: str, refine: bool) -> dict[str, Any]:
    """The keyword arguments of the skill's factory for ``--gp-mean``, the arm and ``--context``."""
    kwargs: dict[str, Any] = {}
    gp_options = _gp_options(gp_mean, arm)
    if gp_options is not None:
        kwargs["gp_options"] = gp_options
    if arm is not None:
        kwargs["robot"] = arm
    if context != "position":
        if refine:
            raise UserError("--refine is for position skills; --context learns the orientation")
        kwargs["context"] = context
    return kwargs


def _learn_skill(
    demos: list[Any],
    arm: Any | None,
    query: str,
    n_basis: int,
    hyperparameters: str,
    refine: bool,
    kwargs: dict[str, Any],
) -> Any:
    """The skill; with ``--refine`` the HOAP-3's Gauss-Newton or any arm's calibrated refinement."""
    from gpdmp.learning.skill import Skill

    if refine and not _is_hoap3(arm):
        return _calibrated_skill(demos, arm, query, n_basis, hyperparameters, kwargs)
    if refine:
        from gpdmp.robot.hoap3 import HOAP3

        kwargs["kinematics"] = HOAP3()
    return Skill.from_demonstrations(
        demos,
        query=query,  # type: ignore[arg-type]
        n_basis=n_basis,
        hyperparameters=hyperparameters,  # type: ignore[arg-type]
        **kwargs,
    )


def _echo_learned(skill: Any, query: str, took: float, skipped: int) -> None:
    """What was learned: demonstrations, parameters, refinement, robot, GP mean, workspace."""
    lo, hi = skill.workspace.bounds()
    on = ""
    if skill.refine:
        on = "; kinematic refinement on" + (
            " (calibrated)" if skill.settings.get("refinement") == "calibrated" else ""
        )
    record = skill.robot
    who = "an unnamed robot" if record is None or record.name is None else record.name
    click.echo(
        f"learned {skill.n_demos} demonstrations ({skill.layout.n_params} parameters each) "
        f"in {took:.1f} s; query: {query}{on}"
    )
    mean = skill.settings.get("gp_options", {}).get("mean", "linear")
    click.echo(
        f"robot: {who}, {_describe_joints(skill.joint_names)}; GP mean: {mean}"
        + (f"; skipped {skipped} demonstrations of other joints" if skipped else "")
    )
    click.echo(
        "workspace: {} ellipsoids, {} planes, box ({:.3f}, {:.3f}, {:.3f}) .. ({:.3f}, {:.3f}, {:.3f}) m".format(
            skill.workspace.n_ellipsoids, skill.workspace.plane_normals.shape[0], *lo, *hi
        )
    )


def _calibrated_skill(
    demos: list[Any],
    arm: Any,
    query: str,
    n_basis: int,
    hyperparameters: str,
    kwargs: dict[str, Any],
) -> Any:
    """The calibrated refinement for any arm (the evaluation's ``gp_calibrated`` method).

    The GP learns the DMP parameters and where ``arm`` (the kinematic model)
    puts each demonstrated goal; a query refines the goal in the model towards
    the GP's prediction of that model position at the target
    (``query_kind="camera_endpoint"`` machinery of :class:`~gpdmp.learning.skill.Skill`).
    """
    import numpy as np

    from gpdmp.learning.skill import Skill, _demo_query, _fit_demo

    queries = np.stack([_demo_query(d, query) for d in demos])
    ends = np.stack([_demo_query(d, "endpoint") for d in demos])
    dmps = [_fit_demo(d, n_basis, {}) for d in demos]
    skill = Skill.from_dmps(
        queries,
        dmps,
        endpoints=ends,
        joint_names=tuple(demos[0].joint_names),
        hyperparameters=hyperparameters,  # type: ignore[arg-type]
        query_kind="camera_endpoint",
        demo_ids=[d.id for d in demos],
        kinematics=arm,
        **kwargs,
    )
    skill.settings["n_basis"] = int(n_basis)
    skill.settings["dmp_options"] = {}
    skill.settings["rate_hz"] = float(np.median([float(d.rate_hz) for d in demos]))
    skill.settings["queries"] = query
    skill.settings["refinement"] = "calibrated"
    return skill
