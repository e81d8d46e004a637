"""``gpdmp reach``: reach for a ball in the simulator, grasp it and return."""

from __future__ import annotations

import os
import sys
from typing import Any, NamedTuple

import click

from gpdmp.apps.cli.errors import UserError
from gpdmp.apps.cli.files import _check_output_file
from gpdmp.apps.cli.options import (
    _BoundedFloat,
    _calibration_option,
    _flag_option,
    _quiet_option,
    _robot_options,
    _skill_option,
    _target_option,
)
from gpdmp.apps.cli.progress import _echo_block, _step, _summary
from gpdmp.apps.cli.robots import _is_hoap3, _load_calibration, _load_skill_for_robot
from gpdmp.apps.cli.targets import CAMERA_BIAS_MARGIN_M, _workspace_problem

TICK_BUDGET_S = 1.0 / 120.0
"""The controller's tick budget at 120 Hz, seconds (8.33 ms): longer ticks are reported."""
REACH_MAX_TIME_S = 30.0
"""Default of ``reach --max-time``, seconds (``ReachConfig.max_time_s``; a test keeps them equal)."""


class _Extrapolating:
    """A skill that answers outside its workspace (``reach --extrapolate``).

    The controller asks only ``query``; every command it sends still passes the
    safety checks (joint limits, speed), so extrapolating changes the goal, not
    the safety.
    """

    def __init__(self, skill: Any) -> None:
        self._skill = skill

    def query(self, target_m: Any) -> Any:
        return self._skill.query(target_m, extrapolate=True)


def _overruns(log: Any, budget_s: float = TICK_BUDGET_S) -> dict[str, Any]:
    """Ticks over the budget: of the controller alone and with the estimator (count, max s)."""
    import numpy as np

    control = np.asarray(log.control_s, dtype=float)
    estimate = np.nan_to_num(np.asarray(log.estimate_s, dtype=float), nan=0.0)
    known = np.isfinite(control)
    c = control[known]
    total = c + estimate[: control.size][known]
    out: dict[str, Any] = {"ticks": int(c.size)}
    for name, v in (("controller", c), ("with_estimator", total)):
        over = v[v > budget_s]
        out[name] = (int(over.size), float(over.max()) if over.size else None)
    return out


@click.command()
@_skill_option(click.Path(exists=True, file_okay=False), "A skill saved by `gpdmp learn`.")
@_target_option("Static ball position in the robot's base frame, metres.")
@click.option(
    "--moving",
    "moving_path",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    metavar="FILE",
    help="CSV of ball waypoints: header time_s,x_m,y_m,z_m, then one row per waypoint "
    "(seconds since the start, metres, base frame), linearly interpolated.",
)
@click.option(
    "--video",
    "video_path",
    type=click.Path(dir_okay=False),
    default=None,
    metavar="FILE",
    help="Write a GIF.",
)
@click.option(
    "--log",
    "log_path",
    type=click.Path(dir_okay=False),
    default=None,
    metavar="FILE",
    help="Reach log .npz/.json.",
)
@click.option(
    "--camera",
    type=click.Choice(["auto", "paper", "perfect", "oracle"]),
    default="auto",
    show_default=True,
    help="paper: the paper's imperfect camera model (pair it with a camera-trained skill, "
    "`gpdmp learn --camera`); perfect: exact camera model; oracle: no images, the true ball "
    "position; auto: paper for a camera-trained skill (or with --calibration), else perfect. "
    "An arm other than the HOAP-3 has no head: it sees the ball with the scene's fixed "
    "stereo pair (auto, perfect: its exact camera model) or uses the oracle (paper is the "
    "HOAP-3's head only).",
)
@_calibration_option(
    "The cameras' calibration written by `gpdmp calibrate`: the estimator's believed "
    "rig (HOAP-3: its intrinsics with the paper's camera model; any other arm: the fixed "
    "pair's intrinsics and baseline from the left camera's place)."
)
@click.option(
    "--integrator",
    type=click.Choice(["euler", "rk4", "exact", "dmp"]),
    default="euler",
    show_default=True,
    help="DMP integrator at the control rate (dmp: the one the weights were fitted for).",
)
@click.option(
    "--vision-every",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    metavar="N",
    help="Run the vision every N ticks.",
)
@click.option(
    "--max-time",
    "max_time_s",
    type=_BoundedFloat(0.0, 3600.0, lo_open=True, unit="s"),
    default=REACH_MAX_TIME_S,
    show_default=True,
    metavar="SECONDS",
    help="Stop the run after this many seconds (at most 3600).",
)
@_flag_option(
    "--extrapolate",
    "Reach for a target outside the skill's workspace (default: refused before the "
    "simulator starts) or above its deviation threshold (default: a safe stop); the safety "
    "checks of every command stay on.",
)
@click.option(
    "--rerun",
    "rerun_target",
    default=None,
    metavar="FILE.rrd|spawn|URL",
    help="Log the reach to the Rerun viewer: an .rrd file, `spawn` (start a viewer) or a "
    "rerun+http:// URL of a running one. The arm's links, the ball, the planned and executed "
    "hand paths, the GP's deviation as an ellipsoid around each goal, the camera images. "
    "Needs `pip install gpdmp[viz]`.",
)
@_flag_option("--view", "Watch the simulation in MuJoCo's interactive viewer (needs a display).")
@_robot_options(
    "Default: the built-in arm the skill was learned for, else hoap3. The HOAP-3 is the "
    "paper's simulated humanoid (cameras in its head); any other arm is simulated from its "
    "description with a fixed stereo pair. A skill learned for other joints is refused."
)
@_quiet_option()
def reach(
    skill_path: str,
    target: tuple[float, float, float] | None,
    moving_path: str | None,
    video_path: str | None,
    log_path: str | None,
    camera: str,
    calibration_path: str | None,
    integrator: str,
    vision_every: int,
    max_time_s: float,
    extrapolate: bool,
    rerun_target: str | None,
    view: bool,
    robot_spec: str | None,
    tip: str | None,
) -> None:
    """Reach for a ball in the MuJoCo simulator: look, reach, follow, grasp, return.

    Prints the outcome, the grasp, the final hand error (mm), the per-tick
    timing and the ticks over the 8.33 ms budget. A target outside the skill's
    workspace is refused before the simulator starts (--extrapolate reaches for
    it). Exit code 0 when the reach was done, 1 when the controller stopped
    safely (the reason is printed), 2 on bad input.
    """
    if (target is None) == (moving_path is None):
        raise UserError("give exactly one of --target X Y Z or --moving FILE")
    sink = _check_outputs(video_path, log_path, rerun_target, view)  # before the run
    calibration = _believed_calibration(calibration_path, camera)
    skill, arm, path, camera_trained = _reach_setup(
        skill_path, target, moving_path, robot_spec, tip, extrapolate
    )
    hoap3 = _is_hoap3(arm)
    camera = _camera_model(camera, arm, camera_trained, calibration is not None)
    _echo_setup(skill_path, camera, calibration_path, camera_trained, arm)
    if extrapolate and _workspace_problem(skill, path.points_m) is not None:
        click.echo("note: the target is outside the skill's workspace: extrapolating")
    from gpdmp.reach.controller import ReachConfig

    config = ReachConfig(
        integrator=integrator, estimate_every_ticks=vision_every, max_time_s=max_time_s
    )
    robot = _start_robot(arm, hoap3, video=bool(video_path), rerun=bool(rerun_target))
    try:
        robot.set_ball_path(path.position)
        estimator = _estimator(robot, path, camera, calibration, hoap3)
        asked = _Extrapolating(skill) if extrapolate else skill
        controller, outcome = _run_controller(robot, asked, estimator, config, view)
        ball_held = bool(getattr(robot, "ball_held", False))
        with _step("writing the outputs"):
            logged = _write_outputs(controller, robot, skill, log_path, video_path, sink)
    finally:
        robot.close()
    over = _print_outcome(controller, outcome, ball_held)
    for written in (log_path, video_path):
        if written:
            click.echo(f"wrote {written}")
    if logged is not None:
        where = sink.file if sink.file is not None else sink.target
        click.echo(f"logged {logged.ticks} ticks and {logged.goals} goals to Rerun ({where})")
    _reach_summary(outcome, ball_held, over)
    import numpy as np

    if not np.isfinite(outcome.timing.control_median_s) or not outcome.success:
        sys.exit(1)


class _RerunSink(NamedTuple):
    """Where ``--rerun`` logs: a file, a spawned viewer or a URL; ``target`` as given."""

    file: str | None
    spawn: bool
    url: str | None
    target: str | None


def _rerun_sink(target: str | None) -> _RerunSink:
    """``--rerun``: (file, spawn, url, target); the SDK and the file are checked before the run."""
    if target is None:
        return _RerunSink(None, False, None, None)
    from gpdmp.apps.viz import check_rerun_output

    if target == "spawn":
        check_rerun_output(None)
        return _RerunSink(None, True, None, target)
    if target.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        check_rerun_output(None)
        return _RerunSink(None, False, target, target)
    if not target.endswith(".rrd"):
        raise UserError(f"--rerun takes FILE.rrd, spawn or a rerun+http:// URL, got {target!r}")
    _check_output_file(target, "--rerun", (".rrd",))
    check_rerun_output(target)
    return _RerunSink(target, False, None, target)


def _check_display() -> None:
    """``--view`` needs a display: say so before the run, not after it."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UserError("--view needs a display (DISPLAY or WAYLAND_DISPLAY is not set)")


def _check_outputs(
    video_path: str | None, log_path: str | None, rerun_target: str | None, view: bool
) -> _RerunSink:
    """Check ``--video``, ``--log``, ``--rerun`` and ``--view`` before the run, not after it."""
    if video_path is not None:
        _check_output_file(video_path, "--video", (".gif",))
    if log_path is not None:
        _check_output_file(log_path, "--log", (".npz", ".json"))
    sink = _rerun_sink(rerun_target)
    if view:
        _check_display()
    return sink


def _believed_calibration(calibration_path: str | None, camera: str) -> Any | None:
    """The ``--calibration`` the estimator believes in (None when not given)."""
    if calibration_path is None:
        return None
    if camera in ("perfect", "oracle"):
        raise UserError(
            f"--calibration is the believed camera model; --camera {camera} does not use "
            "one (use --camera auto or paper)"
        )
    return _load_calibration(calibration_path)


def _reach_setup(
    skill_path: str,
    target: tuple[float, float, float] | None,
    moving_path: str | None,
    robot_spec: str | None,
    tip: str | None,
    extrapolate: bool,
) -> tuple[Any, Any, Any, bool]:
    """(skill, arm, ball path, camera-trained), the target checked against the workspace.

    Outside the workspace is refused at once (unless ``extrapolate``), not after
    the simulator has searched for seconds.
    """
    from gpdmp.reach.controller import TargetPath

    path = TargetPath.static(target) if target is not None else TargetPath.from_csv(moving_path)
    # a skill learned with --refine refines again through its robot's kinematics
    skill, arm, _ = _load_skill_for_robot(skill_path, robot_spec, tip, required=True)
    camera_trained = (
        skill.settings.get("queries", getattr(skill, "query_kind", "endpoint")) == "camera_endpoint"
    )
    margin_m = CAMERA_BIAS_MARGIN_M if camera_trained else 0.0
    if not extrapolate:
        problem = _workspace_problem(skill, path.points_m, margin_m)
        if problem is not None:
            raise UserError(problem)
    return skill, arm, path, camera_trained


def _camera_model(camera: str, arm: Any, camera_trained: bool, calibrated: bool) -> str:
    """``--camera`` checked for the arm; ``auto`` resolved to ``paper`` or ``perfect``."""
    hoap3 = _is_hoap3(arm)
    if not hoap3 and camera == "paper":
        raise UserError(
            f"--camera paper is the HOAP-3's head camera model; the {arm.name} sees the ball "
            "with the fixed stereo pair (--camera perfect or auto) or uses --camera oracle"
        )
    if camera == "auto":
        return "paper" if hoap3 and (camera_trained or calibrated) else "perfect"
    return camera


def _echo_setup(
    skill_path: str, camera: str, calibration_path: str | None, camera_trained: bool, arm: Any
) -> None:
    """The first lines of ``reach``: the skill, the camera model, the robot; a bias note."""
    hoap3 = _is_hoap3(arm)
    if calibration_path is not None:
        model = f"{camera}, calibrated ({calibration_path})"
    else:
        model = camera
    click.echo(
        f"skill: {skill_path} ({'camera-seen' if camera_trained else 'kinematic'} endpoints); "
        f"camera model: {model}"
        + ("" if hoap3 or camera == "oracle" else " (the scene's fixed stereo pair)")
        + ("" if hoap3 else f"; robot: {arm.name}")
    )
    if camera == "paper" and not camera_trained:
        click.echo(
            "note: the paper's imperfect cameras with a skill learned on kinematic endpoints: "
            "expect the camera bias (several cm) in the hand error"
        )


def _start_robot(arm: Any, hoap3: bool, *, video: bool, rerun: bool) -> Any:
    """The simulator: the HOAP-3's scene or the arm's; recording views for a GIF, eyes for Rerun."""
    from gpdmp.sim import MujocoRobot

    view_every = 4 if video else 0
    frames_every = 12 if rerun else 0  # eye images for the Rerun recording
    with _step("starting the simulator"):
        if hoap3:
            return MujocoRobot(record_view_every=view_every, record_frames_every=frames_every)
        from gpdmp.sim import MujocoArmRobot

        return MujocoArmRobot(arm, record_view_every=view_every, record_frames_every=frames_every)


def _estimator(robot: Any, path: Any, camera: str, calibration: Any | None, hoap3: bool) -> Any:
    """The target estimator of ``--camera``: the oracle, the fixed pair or the HOAP-3's head."""
    from gpdmp.reach.controller import KnownTargetEstimator, StereoEstimator

    if camera == "oracle":
        return KnownTargetEstimator(path)
    if not hoap3:
        from gpdmp.perception import FixedStereoEstimator, FixedStereoRig

        if calibration is not None:
            rig = FixedStereoRig.from_calibration(calibration, robot.camera_pose("left"))
        else:
            rig = FixedStereoRig.from_robot(robot)
        return FixedStereoEstimator(rig)
    rig = None
    if calibration is not None:
        from gpdmp.perception import VisionErrorModel

        rig = VisionErrorModel(calibration=calibration).rig(robot.kinematics)
    elif camera == "perfect":
        from gpdmp.perception import VisionErrorModel

        rig = VisionErrorModel.perfect().rig(robot.kinematics)
    return StereoEstimator(rig, kinematics=robot.kinematics, truth=_true_ball)


def _true_ball(robot: Any) -> Any:
    """The simulator's true ball position (the controller logs its error to it)."""
    return robot.ball_position()


def _run_controller(
    robot: Any, skill: Any, estimator: Any, config: Any, view: bool
) -> tuple[Any, Any]:
    """Run the reach controller to its end: (controller, outcome); in the viewer with ``view``."""
    from gpdmp.reach.controller import ReachController

    controller = ReachController(robot, skill, estimator, config, truth=_true_ball)
    with _step("reaching (simulated 120 Hz control)"):
        if view:
            from gpdmp.apps.viz import viewing

            with viewing(robot):
                return controller, controller.run()
        return controller, controller.run()


def _write_outputs(
    controller: Any,
    robot: Any,
    skill: Any,
    log_path: str | None,
    video_path: str | None,
    sink: _RerunSink,
) -> Any | None:
    """Write ``--log``, ``--video`` and ``--rerun``; what was logged to Rerun (or None)."""
    if log_path:
        controller.log.save(log_path)
    if video_path:
        robot.recording().write_gif(video_path)
    if sink.target is None:
        return None
    from gpdmp.apps.viz import goal_answers, log_reach

    return log_reach(
        controller.log,
        robot.kinematics,
        sink.file,
        images=robot.recording(),
        skill_answer=goal_answers(controller.log, skill),
        spawn=sink.spawn,
        connect=sink.url,
    )


def _overrun_text(n: int, worst: float | None) -> str:
    return f"{n} (max {worst * 1e3:.2f} ms)" if worst is not None else "0"


def _print_outcome(controller: Any, outcome: Any, ball_held: bool) -> dict[str, Any]:
    """The outcome, its phases, the grasp, the hand errors, the timing; the overruns."""
    reason = str(outcome.reason).replace("extrapolate=True", "--extrapolate")
    status = "done" if outcome.success else f"STOPPED ({outcome.stop_kind}): {reason}"
    click.echo(f"outcome: {status}")
    for event in controller.log.events:
        if "phase" in event:
            click.echo(f"  {event['time_s']:6.3f} s  {event['phase']}")
    if outcome.target_m is not None:
        click.echo("target estimate: ({:.4f}, {:.4f}, {:.4f}) m".format(*outcome.target_m))
    click.echo(f"goal changes during the reach: {outcome.goal_changes}")
    click.echo(f"grasp: {'the ball is held' if ball_held else 'the ball is NOT held'}")
    if outcome.final_error_m is not None:
        click.echo(f"final hand error: {outcome.final_error_m * 1e3:.1f} mm (to the true ball)")
    if outcome.final_error_to_estimate_m is not None:
        click.echo(
            f"final hand error to the estimate: {outcome.final_error_to_estimate_m * 1e3:.1f} mm"
        )
    _echo_block(outcome.timing.table())
    over = _overruns(controller.log)
    click.echo(
        f"ticks over the {TICK_BUDGET_S * 1e3:.2f} ms budget: controller "
        f"{_overrun_text(*over['controller'])} of {over['ticks']}; "
        f"with the estimator {_overrun_text(*over['with_estimator'])}"
    )
    return over


def _reach_summary(outcome: Any, ball_held: bool, over: dict[str, Any]) -> None:
    error = (
        f", final hand error {outcome.final_error_m * 1e3:.1f} mm"
        if outcome.final_error_m is not None
        else ""
    )
    _summary(
        "reach",
        ("done" if outcome.success else f"stopped ({outcome.stop_kind})")
        + f", ball {'held' if ball_held else 'not held'}{error}, "
        f"{over['controller'][0]} controller ticks over {TICK_BUDGET_S * 1e3:.2f} ms",
    )
