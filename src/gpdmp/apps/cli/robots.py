"""What a verb works on: the robot (``--robot``/``--tip``), skill, demonstrations and cameras.

Each is resolved and checked against the data (the database's joint sets and tasks,
the robot the skill records) before any long computation, with a one-line error.
"""

from __future__ import annotations

from typing import Any

from gpdmp.apps.cli.errors import UserError
from gpdmp.errors import GpdmpError


def _load_robot(robot: str, tip: str | None) -> Any:
    """The arm of ``--robot``/``--tip`` (:func:`gpdmp.robot.arm.load_arm`); a one-line error if unusable."""
    from gpdmp.robot.arm import load_arm

    if tip is not None and not tip.strip():
        raise UserError("--tip must name a site, body or link, got an empty name")
    try:
        return load_arm(robot, tip=tip)
    except GpdmpError as exc:
        detail = str(exc)
        raise UserError(detail if robot in detail else f"--robot {robot}: {detail}") from exc


def _is_hoap3(arm: Any) -> bool:
    from gpdmp.robot.arm import HOAP3Arm

    return isinstance(arm, HOAP3Arm)


def _builtin_arm_for(names: tuple[str, ...]) -> Any | None:
    """The built-in arm whose joint names are ``names``, or None."""
    from gpdmp.robot.arm import builtin_arms, load_arm

    for name in builtin_arms():
        arm = load_arm(name)
        if tuple(arm.joint_names) == tuple(names):
            return arm
    return None


def _joint_sets(demos: Any) -> list[tuple[str, ...]]:
    """The distinct joint-name tuples of ``demos``, in order of first appearance."""
    sets: list[tuple[str, ...]] = []
    for d in demos:
        names = tuple(d.joint_names)
        if names not in sets:
            sets.append(names)
    return sets


def _describe_joints(names: tuple[str, ...]) -> str:
    return f"{len(names)} joints ({', '.join(names)})"


def _database_robot(
    db_path: str,
    robot: str | None,
    tip: str | None,
    *,
    need_arm: bool,
    what: str,
    task: str | None = None,
) -> tuple[list[Any], Any | None, int]:
    """The demonstrations of a database for one arm: (demos, arm or None, skipped).

    With ``--task`` only that task's demonstrations are considered; without it
    the database must hold one task (or none recorded). With ``--robot`` the
    demonstrations with that arm's joints are used (the others are counted in
    ``skipped``); none is an error. Without it the database must hold one joint
    set; the arm is the built-in one with those joints, or None (an error when
    ``need_arm``).
    """
    from gpdmp.learning.database import MovementDatabase

    if tip is not None and robot is None:
        raise UserError("--tip needs --robot (the description file the tip belongs to)")
    with MovementDatabase.open(db_path, readonly=True) as db, db.snapshot():
        if task is not None:
            demos = db.get_many(db.select(task=task))
            if not demos:
                tasks = sorted({g.task or "(none)" for g in db.info().groups})
                raise UserError(
                    f"{db_path} holds no demonstration of the task {task!r}; its tasks: "
                    + ", ".join(tasks)
                )
        else:
            demos = db.all()

    def one_task(demos: list[Any]) -> list[Any]:
        tasks = sorted({d.task for d in demos if getattr(d, "task", None) is not None})
        if task is None and len(tasks) > 1:
            raise UserError(
                f"{db_path} holds demonstrations of {len(tasks)} tasks ({', '.join(tasks)}): "
                f"choose one with --task NAME to {what}"
            )
        return demos

    sets = _joint_sets(demos)
    if robot is not None:
        arm = _load_robot(robot, tip)
        names = tuple(arm.joint_names)
        # that arm's joints, and its own or no robot label (an unlabelled demonstration)
        keep = [
            d
            for d in demos
            if tuple(d.joint_names) == names and getattr(d, "robot", None) in (None, arm.name)
        ]
        if demos and not keep:
            held = "; ".join(_describe_joints(s) for s in sets)
            raise UserError(
                f"{db_path}: no demonstration has the joints of the robot {arm.name!r} "
                f"({_describe_joints(names)}); the database holds {held}"
            )
        return one_task(keep), arm, len(demos) - len(keep)
    one_task(demos)
    if len(sets) > 1:
        held = " and ".join(_describe_joints(s) for s in sets)
        raise UserError(
            f"{db_path} holds demonstrations of {len(sets)} different joint sets: {held}; "
            f"pass --robot to {what} one robot's demonstrations only"
        )
    arm = _builtin_arm_for(sets[0]) if sets else None
    if need_arm and arm is None and sets:
        raise UserError(
            f"the demonstrations' {_describe_joints(sets[0])} are not a built-in arm's; "
            f"pass --robot PATH (its URDF or MJCF file) and --tip NAME to {what} them"
        )
    return demos, arm, 0


def _skill_robot(
    skill: Any, robot: str | None, tip: str | None, *, required: bool
) -> tuple[Any | None, bool]:
    """The arm for a loaded skill, checked against it: (arm or None, known).

    ``--robot`` given: that arm, which the skill must match. Not given: the
    built-in arm the skill records; else the HOAP-3 for a skill of its joints
    (or of 4 unnamed joints, as before the record existed); else None (the
    skill's robot is not at hand: an error when ``required``). ``known``: the
    arm's joint names are the skill's (then the expected hand position means
    something).
    """
    from gpdmp.robot.arm import builtin_arms
    from gpdmp.robot.hoap3 import HOAP3

    if tip is not None and robot is None:
        raise UserError("--tip needs --robot (the description file the tip belongs to)")
    names = tuple(skill.joint_names)
    record = getattr(skill, "robot", None)
    given = robot is not None
    if robot is None:
        name = None if record is None else record.name
        if name in builtin_arms():
            robot = name
        elif names == tuple(HOAP3().joint_names) or (
            record is None and names == tuple(f"joint_{j}" for j in range(4))
        ):
            robot = "hoap3"
        elif required:
            who = "an unknown robot" if record is None else record.describe()
            raise UserError(
                f"the skill was learned for {who}, not a built-in arm: pass --robot PATH "
                "(its URDF or MJCF file) and --tip NAME"
            )
        else:
            return None, False
    arm = _load_robot(robot, tip)
    try:
        skill.check_robot(arm)
    except GpdmpError as exc:
        hint = "" if given else "; pass --robot (and --tip) for the skill's robot"
        raise UserError(f"{exc}{hint}") from exc
    return arm, tuple(arm.joint_names) == names or given


def _load_skill_for_robot(
    skill_path: str, robot: str | None, tip: str | None, *, required: bool
) -> tuple[Any, Any | None, bool]:
    """Load a skill for ``--robot``: (skill with its robot's kinematics, arm or None, known).

    A skill learned with ``--refine`` refines again through the robot's
    kinematics (the HOAP-3's :class:`gpdmp.robot.hoap3.HOAP3`, or the arm's); without
    its robot it is refused.
    """
    from gpdmp.learning.skill import Skill

    skill = Skill.load(skill_path)
    arm, known = _skill_robot(skill, robot, tip, required=required)
    if arm is None:
        if skill.endpoint_outputs:
            who = "an unknown robot" if skill.robot is None else skill.robot.describe()
            raise UserError(
                f"the skill refines its goals through the kinematics of {who}: pass --robot "
                "PATH (its URDF or MJCF file) and --tip NAME"
            )
        return skill, None, False
    kinematics = arm.robot if _is_hoap3(arm) else arm  # the HOAP-3: its own model, as before
    return Skill.load(skill_path, kinematics=kinematics), arm, known


def _gp_options(gp_mean: str, arm: Any | None) -> dict[str, Any] | None:
    """``gp_options`` of the skill for ``--gp-mean`` (None: the library's default, linear)."""
    if gp_mean == "auto":
        gp_mean = "linear" if arm is not None and _is_hoap3(arm) else "constant"
    return None if gp_mean == "linear" else {"mean": gp_mean}


def _camera_demos(demos: list[Any], db_path: str) -> tuple[list[Any], int]:
    """The demonstrations with a camera-seen endpoint (the others are left out, as the paper did).

    None at all: the vision step has not run, and the error says how to run it.
    """
    seen = [d for d in demos if getattr(d, "camera_endpoint", None) is not None]
    if demos and not seen:
        raise UserError(
            f"{db_path}: no demonstration has a camera-seen endpoint; run the vision step "
            f"first: gpdmp locate --db {db_path} --calibration FILE"
        )
    return seen, len(demos) - len(seen)


def _load_calibration(calibration_path: str | None) -> Any | None:
    """The :class:`gpdmp.perception.StereoCalibration` of ``--calibration`` (None when not given)."""
    if calibration_path is None:
        return None
    from gpdmp.perception import StereoCalibration

    return StereoCalibration.load(calibration_path)
