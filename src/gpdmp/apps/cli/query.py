"""``gpdmp query``: the movement the skill predicts for a target."""

from __future__ import annotations

from typing import Any

import click

from gpdmp.apps.cli.errors import UserError
from gpdmp.apps.cli.files import _check_output_file
from gpdmp.apps.cli.options import (
    _BoundedFloat,
    _flag_option,
    _robot_options,
    _skill_option,
    _target_option,
)
from gpdmp.apps.cli.robots import _load_skill_for_robot
from gpdmp.apps.cli.targets import _unit_hint


@click.command()
@_skill_option(click.Path(exists=True, file_okay=False), "Skill folder (gpdmp learn).")
@_target_option("Target position, metres, base frame.", required=True)
@click.option(
    "--csv",
    "csv_path",
    type=click.Path(dir_okay=False),
    help="Write the joint trajectory (120 Hz) here.",
)
@click.option(
    "--json", "as_json", is_flag=True, help="Print goal, duration and deviations as JSON."
)
@_flag_option("--extrapolate", "Answer outside the workspace / above the deviation threshold.")
@click.option(
    "--rate",
    type=_BoundedFloat(1.0, 10_000.0, unit="Hz"),
    default=None,
    show_default="the skill's demonstrations' rate, else 120",
    help="Trajectory rate of --csv, Hz (1 to 10000).",
)
@click.option(
    "--yaw",
    "yaw_deg",
    type=_BoundedFloat(-360.0, 360.0, unit="deg"),
    default=None,
    help="The hand's yaw about the vertical, degrees (a skill learned with an orientation).",
)
@click.option(
    "--quat",
    "quat",
    type=float,
    nargs=4,
    default=None,
    metavar="W X Y Z",
    help="The hand's rotation as a quaternion (a skill learned with an orientation).",
)
@_robot_options(
    "Default: the built-in arm the skill was learned for, else hoap3. A skill learned for "
    "other joints is refused."
)
def query(
    skill_path: str,
    target: tuple[float, float, float],
    csv_path: str | None,
    as_json: bool,
    extrapolate: bool,
    rate: float | None,
    yaw_deg: float | None,
    quat: tuple[float, float, float, float] | None,
    robot_spec: str | None,
    tip: str | None,
) -> None:
    """Predict the movement that reaches a target: goal angles, duration, trajectory.

    Also prints where the robot's kinematics put the hand at the predicted goal
    and its distance from the target (mm), when the skill's robot is known, with
    the hand's yaw and its predicted deviation (mm). A skill learned with an
    orientation (context position_yaw or pose) needs --yaw or --quat.
    """
    import numpy as np

    if csv_path is not None:
        _check_output_file(csv_path, "--csv")
    # a skill learned with --refine refines again through its robot's kinematics
    skill, arm, known = _load_skill_for_robot(skill_path, robot_spec, tip, required=False)
    orientation = _orientation(skill, skill_path, yaw_deg, quat)
    answer = _ask(skill, target, extrapolate, orientation)
    if rate is None:
        rate = float(skill.settings.get("rate_hz", 120.0))
    n_joints = len(skill.joint_names)
    goal = np.asarray(answer.goal, dtype=float)
    if goal.shape != (n_joints,) or not np.all(np.isfinite(goal)):
        raise UserError(
            f"{skill_path!r}: the predicted goal has shape {goal.shape} for {n_joints} "
            "joints or is not finite: the skill's files are inconsistent"
        )
    if csv_path is not None:
        _write_trajectory(answer, skill.joint_names, skill_path, rate, csv_path)
    hand = None
    if known:
        hand = np.asarray(arm.forward_kinematics(goal), dtype=float).reshape(3)
    if as_json:
        _echo_json(answer, skill, arm, hand, target)
    else:
        _echo_answer(answer, skill, arm, hand, target, orientation)
    if csv_path is not None:
        click.echo(f"wrote {csv_path}", err=as_json)


def _orientation(
    skill: Any,
    skill_path: str,
    yaw_deg: float | None,
    quat: tuple[float, float, float, float] | None,
) -> dict[str, Any]:
    """The orientation keywords of the query (``yaw_rad``, ``quat_wxyz``), checked for the skill."""
    import numpy as np

    if yaw_deg is not None and quat is not None:
        raise UserError("give the hand's orientation as --yaw or --quat, not both")
    context = getattr(skill, "context", "position")
    if context == "position" and (yaw_deg is not None or quat is not None):
        raise UserError(
            f"{skill_path!r} was learned from positions only: it takes no "
            f"{'--yaw' if yaw_deg is not None else '--quat'} (learn it with --context "
            "position_yaw or pose)"
        )
    if context in ("position_yaw", "pose") and yaw_deg is None and quat is None:
        raise UserError(
            f"{skill_path!r} was learned with the context {context}: give the hand's "
            "orientation with --yaw DEG or --quat W X Y Z"
        )
    if context == "keys":
        raise UserError(
            f"{skill_path!r} was learned with the metadata keys {list(skill.context_keys)} as "
            "context; query it from Python (Skill.query(..., context=...))"
        )
    orientation: dict[str, Any] = {}
    if yaw_deg is not None:
        orientation["yaw_rad"] = float(np.deg2rad(yaw_deg))
    if quat is not None:
        if not (np.all(np.isfinite(quat)) and 0.5 < float(np.linalg.norm(quat)) < 2.0):
            raise UserError(
                f"--quat {' '.join(map(str, quat))}: not a unit quaternion (w, x, y, z)"
            )
        orientation["quat_wxyz"] = np.asarray(quat, dtype=float)
    return orientation


def _ask(
    skill: Any, target: tuple[float, float, float], extrapolate: bool, orientation: dict[str, Any]
) -> Any:
    """The skill's answer; outside the workspace or too uncertain: one line, with a unit hint."""
    import numpy as np

    from gpdmp.errors import OutsideWorkspaceError, UncertainQueryError

    try:
        return skill.query(np.array(target, dtype=float), extrapolate=extrapolate, **orientation)
    except (OutsideWorkspaceError, UncertainQueryError) as exc:
        message = str(exc).replace("extrapolate=True", "--extrapolate")
        hint = _unit_hint(np.array(target, dtype=float), skill.workspace)
        raise UserError(message + (f"; {hint}" if hint else "")) from exc


def _write_trajectory(
    answer: Any, joint_names: Any, skill_path: str, rate: float, csv_path: str
) -> None:
    """``--csv``: the joint trajectory at ``rate`` Hz, checked before it is written (atomically)."""
    import numpy as np

    from gpdmp._io import atomic_write

    n_joints = len(joint_names)
    traj = answer.dmp.trajectory(1.0 / rate)
    t, y = np.asarray(traj.t, dtype=float), np.asarray(traj.y, dtype=float)
    if y.ndim != 2 or y.shape != (t.shape[0], n_joints):
        raise UserError(
            f"{skill_path!r}: the trajectory has shape {y.shape} but the skill names "
            f"{n_joints} joints (its start or goal was edited?); nothing was written"
        )
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(t))):
        raise UserError(f"{skill_path!r}: the trajectory is not finite; nothing was written")
    data = np.column_stack([t, y])
    header = ",".join(["time_s", *(f"{n}_rad" for n in joint_names)])
    with atomic_write(csv_path, "w", encoding="utf-8", newline="") as fh:
        np.savetxt(fh, data, delimiter=",", header=header, comments="", fmt="%.9g")


def _hand_deviation_mm(hand: Any, target: tuple[float, float, float]) -> float:
    import numpy as np

    return float(np.linalg.norm(hand - np.asarray(target, dtype=float))) * 1e3


def _echo_json(
    answer: Any, skill: Any, arm: Any, hand: Any | None, target: tuple[float, float, float]
) -> None:
    """``--json``: the answer without its DMP, the joint names and where the hand is."""
    import json

    out = answer.to_dict()
    out.pop("dmp")
    out["joint_names"] = list(skill.joint_names)
    if hand is not None:
        out["robot"] = str(arm.name)
        out["hand_m"] = hand.tolist()
        out["hand_deviation_mm"] = _hand_deviation_mm(hand, target)
    click.echo(json.dumps(out, indent=1))


def _echo_answer(
    answer: Any,
    skill: Any,
    arm: Any,
    hand: Any | None,
    target: tuple[float, float, float],
    orientation: dict[str, Any],
) -> None:
    """The answer as text: the target, the goal and its deviation, the duration, the hand."""
    goal = ", ".join(f"{n}={v:+.4f}" for n, v in zip(skill.joint_names, answer.goal, strict=True))
    click.echo(
        "target ({:.3f}, {:.3f}, {:.3f}) m {}".format(
            *target,
            "inside the workspace" if answer.inside else "OUTSIDE the workspace (extrapolated)",
        )
    )
    click.echo(f"goal (rad): {goal}")
    click.echo(f"goal std (rad): max {answer.goal_std_rad.max():.4f}")
    click.echo(f"duration: {answer.duration_s:.3f} s (std {answer.duration_std_s:.3f} s)")
    if hand is not None:
        click.echo(
            "hand at the goal ({}): ({:.4f}, {:.4f}, {:.4f}) m, {:.2f} mm from the target".format(
                arm.name, *hand, _hand_deviation_mm(hand, target)
            )
        )
    _echo_yaw(answer, orientation)
    hand_std = getattr(answer, "hand_std_m", None)
    if hand_std is not None:
        click.echo(f"hand deviation (1 sigma, worst direction): {hand_std * 1e3:.2f} mm")


def _echo_yaw(answer: Any, orientation: dict[str, Any]) -> None:
    """The hand's yaw at the goal (a skill with an orientation) and its miss of the wanted one."""
    import numpy as np

    yaw_out = getattr(answer, "yaw_rad", None)
    if yaw_out is None:
        return
    want = orientation.get("yaw_rad")
    if want is None and "quat_wxyz" in orientation:
        from gpdmp.core import rotation as rot

        want = float(rot.yaw_of(rot.to_matrix(orientation["quat_wxyz"])))
    miss = ""
    if want is not None:
        from gpdmp.core.rotation import yaw_difference

        miss = (
            f", {abs(np.rad2deg(float(yaw_difference(yaw_out, want)))):.2f} deg from the wanted yaw"
        )
    click.echo(f"hand yaw at the goal: {np.rad2deg(yaw_out):.2f} deg{miss}")
