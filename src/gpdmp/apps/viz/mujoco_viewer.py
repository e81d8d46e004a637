"""MuJoCo's own interactive viewer on a simulation: :func:`view_in_mujoco`, :func:`viewing`."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from typing import Any

from gpdmp.errors import VizError


def _mujoco_model_data(obj: Any) -> tuple[Any, Any]:
    import mujoco

    seen = 0
    while seen < 4:
        if isinstance(obj, mujoco.MjModel):
            return obj, mujoco.MjData(obj)
        model = getattr(obj, "model", None)
        if isinstance(model, mujoco.MjModel):
            data = getattr(obj, "data", None)
            return model, data if isinstance(data, mujoco.MjData) else mujoco.MjData(model)
        inner = next(
            (getattr(obj, a) for a in ("robot", "inner", "_robot") if hasattr(obj, a)), None
        )
        if inner is None or inner is obj:
            break
        obj, seen = inner, seen + 1
    raise VizError(
        f"cannot view {type(obj).__name__} in MuJoCo: give a MujocoRobot, MujocoArmRobot, "
        "MujocoArm or mujoco.MjModel"
    )


def view_in_mujoco(robot_or_model: Any, **options: Any) -> Any:
    """Open MuJoCo's interactive viewer (``mujoco.viewer.launch_passive``) on a simulation.

    Parameters
    ----------
    robot_or_model
        A :class:`gpdmp.sim.MujocoRobot` or :class:`gpdmp.sim.MujocoArmRobot`
        (its live ``model`` and ``data``: call ``handle.sync()`` after each tick
        to show the new state), a wrapper of one (a
        :class:`gpdmp.robot.safety.GuardedRobot`), a :class:`gpdmp.robot.arm.MujocoArm` or a
        ``mujoco.MjModel`` (a fresh ``MjData``).
    options
        Passed to ``launch_passive`` (e.g. ``show_left_ui=False``).

    Returns
    -------
    mujoco.viewer.Handle
        The passive viewer (a context manager; ``handle.is_running()``,
        ``handle.sync()``, ``handle.close()``).

    Raises
    ------
    VizError
        No display (neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` set), an object
        without a MuJoCo model, or a viewer that cannot start.
    """
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise VizError(
            "no display: MuJoCo's viewer needs a desktop session (DISPLAY or WAYLAND_DISPLAY "
            "is not set); log to a file with --rerun FILE.rrd instead"
        )
    model, data = _mujoco_model_data(robot_or_model)
    try:
        import mujoco.viewer

        return mujoco.viewer.launch_passive(model, data, **options)
    except Exception as exc:
        raise VizError(f"MuJoCo's viewer could not start: {type(exc).__name__}: {exc}") from exc


@contextlib.contextmanager
def viewing(robot: Any, **options: Any) -> Iterator[Any]:
    """Show a simulated robot in MuJoCo's viewer while it runs: ``with viewing(sim): ctl.run()``.

    Opens the viewer with :func:`view_in_mujoco` and, inside the ``with`` block,
    makes ``robot.wait_tick()`` also show the new state (``handle.sync()``, while
    the window is open; closing the window does not stop the run). On leaving the
    block the robot's own ``wait_tick`` is restored and the viewer closed. Give
    the simulator itself (the object whose ``wait_tick`` the controller ends up
    calling), not a :class:`gpdmp.robot.safety.GuardedRobot` around it.

    Raises
    ------
    VizError
        As :func:`view_in_mujoco` (no display, no MuJoCo model).
    """
    handle = view_in_mujoco(robot, **options)
    had_own = "wait_tick" in vars(robot)
    original = robot.wait_tick

    def wait_tick() -> None:
        original()
        if handle.is_running():
            handle.sync()

    robot.wait_tick = wait_tick
    try:
        yield handle
    finally:
        if had_own:
            robot.wait_tick = original
        else:
            del robot.wait_tick
        handle.close()
