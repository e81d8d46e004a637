"""What the two simulated robots share: timing, servo ticks, props, cameras, renderers, recording."""

from __future__ import annotations

import os
import weakref
from typing import Any, Self

import mujoco
import numpy as np

from gpdmp.errors import SimulationError
from gpdmp.sim.hoap3_scene import CHESSBOARD_GROUP, CV_TO_MJ_CAMERA
from gpdmp.sim.props import Ball, BallPath, ChessboardProp
from gpdmp.sim.recording import Recorder, SimRecording


def control_substeps(control_rate_hz: float, physics_dt_s: float) -> tuple[float, int]:
    """The control period (seconds) and the whole number of physics steps in it."""
    if not (np.isfinite(control_rate_hz) and control_rate_hz > 0):
        raise SimulationError(f"control_rate_hz must be positive, got {control_rate_hz}")
    if not (np.isfinite(physics_dt_s) and physics_dt_s > 0):
        raise SimulationError(f"physics_dt_s must be positive, got {physics_dt_s}")
    period = 1.0 / control_rate_hz
    n = round(period / physics_dt_s)
    if n < 1 or abs(n * physics_dt_s - period) > 1e-9 * period:
        raise SimulationError(
            f"the control period {period:.6g} s must be a whole number of physics steps "
            f"({physics_dt_s:.6g} s)"
        )
    return period, n


def recorder(record_frames_every: int, record_view_every: int) -> Recorder:
    """A :class:`Recorder` for the simulators' ``record_*_every`` arguments (checked)."""
    for name, v in (
        ("record_frames_every", record_frames_every),
        ("record_view_every", record_view_every),
    ):
        if int(v) != v or v < 0:
            raise SimulationError(f"{name} must be a non-negative integer, got {v}")
    return Recorder(record_frames_every, record_view_every)


def _close_renderers(renderers: dict[Any, mujoco.Renderer]) -> None:
    for r in list(renderers.values()):
        try:
            r.close()
        except Exception:
            pass
    renderers.clear()


class _SimulatedRobot:
    """The members :class:`gpdmp.sim.MujocoRobot` (the HOAP-3) and
    :class:`gpdmp.sim.MujocoArmRobot` (any arm) share.

    A subclass sets ``model``, ``data``, ``_rate``, ``_substeps``, ``_interpolate``,
    the arm servo indices (``_arm_qadr``, ``_arm_dadr``, ``_arm_act``), ``_ff_gain``,
    ``_eye_ids`` (eye -> camera id), ``_grasp_radius_m``, ``_recorder`` and calls
    :meth:`_init_props` and :meth:`_init_rendering`; it provides ``read_head``,
    ``grab_images``, ``render``, ``hand_closure`` and ``_head_command``.
    """

    #: How to fix a failing off-screen renderer (the end of the error message).
    _RENDER_HINT = "Headless Linux needs Mesa (EGL or OSMesa); try MUJOCO_GL=osmesa."

    model: mujoco.MjModel
    data: mujoco.MjData

    def _init_props(self, ball_body: str, hand_site: str, board_body: str, board_spec: Any) -> None:
        self._option = mujoco.MjvOption()
        self._ball = Ball(self.model, self.data, ball_body, hand_site)
        self._board = ChessboardProp(
            self.model, self.data, self._option, board_body, board_spec, CHESSBOARD_GROUP
        )
        self._hand_site = self._ball.hand_site

    def _init_rendering(self) -> None:
        self._renderers: dict[Any, mujoco.Renderer] = {}
        self._finalizer = weakref.finalize(self, _close_renderers, self._renderers)

    # ------------------------------------------------------------ timing
    @property
    def control_rate_hz(self) -> float:
        """Control ticks per second (120 Hz by default)."""
        return self._rate

    @property
    def time_s(self) -> float:
        """Simulated time since :meth:`reset`, seconds (ticks / rate)."""
        return self._ticks / self._rate

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return self._substeps

    @property
    def physics_dt_s(self) -> float:
        """MuJoCo's time step, seconds."""
        return float(self.model.opt.timestep)

    def read_arm(self) -> np.ndarray:
        """Measured arm joint values (n,), radians (MuJoCo's qpos, no noise)."""
        return self.data.qpos[self._arm_qadr].copy()

    def read_arm_velocity(self) -> np.ndarray:
        """Measured arm joint velocities (n,), rad/s."""
        return self.data.qvel[self._arm_dadr].copy()

    def wait_tick(self) -> None:
        """Advance the physics by one control period (``substeps`` MuJoCo steps)."""
        m, d = self.model, self.data
        n = self._substeps
        q0, q1 = self._q_prev, self._q_cmd
        if self._interpolate:
            v_ff = self._ff_gain * (q1 - q0) * self._rate
            for k in range(1, n + 1):
                d.ctrl[self._arm_act] = q0 + (k / n) * (q1 - q0) + v_ff
                self._ball.update()
                mujoco.mj_step(m, d)
        else:
            d.ctrl[self._arm_act] = q1
            for _ in range(n):
                self._ball.update()
                mujoco.mj_step(m, d)
        if not np.all(np.isfinite(d.qpos)):
            raise SimulationError("the simulation diverged (non-finite joint values)")
        self._q_prev = q1.copy()
        self._ticks += 1
        self._sync()
        self._check_grasp()
        self._record()

    def step(self, duration_s: float) -> None:
        """Hold the current commands for ``duration_s`` seconds (whole ticks, rounded)."""
        if not (np.isfinite(duration_s) and duration_s >= 0):
            raise SimulationError(f"duration_s must be >= 0, got {duration_s}")
        for _ in range(round(duration_s * self._rate)):
            self.wait_tick()

    def _sync(self) -> None:
        """Make everything (hand site, held or scripted ball, cameras) consistent with qpos."""
        mujoco.mj_kinematics(self.model, self.data)
        self._ball.update()
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------ hand and ball
    @property
    def hand_closed(self) -> bool:
        """Whether the hand is commanded closed."""
        return self._hand_closed

    @property
    def ball_held(self) -> bool:
        """Whether the hand holds the ball (it then follows the hand)."""
        return self._ball.held

    def hand_position(self) -> np.ndarray:
        """The hand site (the arm model's hand point) in the base frame, (3,) metres."""
        return self.data.site_xpos[self._hand_site].copy()

    def ball_position(self) -> np.ndarray:
        """The ball's centre in the base frame, (3,) metres."""
        return self._ball.position()

    def set_ball(self, position_m: object) -> None:
        """Put the ball at ``position_m`` (3,) metres and keep it there.

        This ends a scripted path and takes the ball out of the hand (a closed
        hand grasps it again at the next tick if it is within reach).
        """
        self._ball.put(position_m)
        self._sync()
        self._retake_start()

    def set_ball_path(self, path: BallPath) -> None:
        """Script the ball: ``path(t)`` -> (3,) metres, ``t`` seconds since this call.

        Evaluated at every physics step until :meth:`set_ball`, a grasp or the
        hand opening. Takes the ball out of the hand.
        """
        self._ball.follow(path)
        self._sync()
        self._retake_start()

    def _check_grasp(self) -> None:
        if not self._hand_closed or self._ball.held:
            return
        if self.hand_closure() < 0.8:
            return
        self._ball.try_grasp(self._grasp_radius_m)

    # ------------------------------------------------------------ chessboard
    @property
    def chessboard_visible(self) -> bool:
        """Whether the chessboard is posed and drawn."""
        return self._board.visible

    def pose_chessboard(self, T_base_board: object) -> None:
        """Show the chessboard at pose ``T_base_board`` (4, 4) (base <- board, see :class:`ChessboardSpec`)."""
        self._board.pose(T_base_board)

    def hide_chessboard(self) -> None:
        """Hide the chessboard (park it below the floor and stop drawing it)."""
        self._board.hide()

    def chessboard_corners(self) -> np.ndarray:
        """The board's inner corners in the base frame, (nx * ny, 3) metres, x index fastest."""
        return self._board.corners()

    # ------------------------------------------------------------ cameras
    def camera_pose(self, eye: str) -> np.ndarray:
        """Pose of a stereo camera (``"left"``/``"right"``) in the base frame as simulated, (4, 4), OpenCV axes."""
        if eye not in self._eye_ids:
            raise SimulationError(f"eye must be 'left' or 'right', got {eye!r}")
        cid = self._eye_ids[eye]
        T = np.eye(4)
        T[:3, :3] = self.data.cam_xmat[cid].reshape(3, 3) @ CV_TO_MJ_CAMERA
        T[:3, 3] = self.data.cam_xpos[cid]
        return T

    def _render_pair(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        r = self._renderer(width, height)
        images = []
        for eye in ("left", "right"):
            r.update_scene(self.data, camera=self._eye_ids[eye], scene_option=self._option)
            images.append(r.render())
        return images[0], images[1]

    def _render_camera(self, camera_id: int, width: int, height: int) -> np.ndarray:
        g = self.model.vis.global_
        if width > g.offwidth or height > g.offheight or width < 1 or height < 1:
            raise SimulationError(
                f"render size {width} x {height} exceeds the offscreen buffer "
                f"{g.offwidth} x {g.offheight}"
            )
        r = self._renderer(width, height)
        r.update_scene(self.data, camera=camera_id, scene_option=self._option)
        return r.render()

    def _renderer(self, width: int, height: int) -> mujoco.Renderer:
        r = self._renderers.get((width, height))
        if r is None:
            try:
                r = mujoco.Renderer(self.model, height=height, width=width)
            except Exception as err:
                backend = os.environ.get("MUJOCO_GL", "(unset)")
                raise SimulationError(
                    f"off-screen rendering failed with MUJOCO_GL={backend}: {err}. "
                    + self._RENDER_HINT
                ) from err
            self._renderers[(width, height)] = r
        return r

    def close(self) -> None:
        """Free the off-screen renderers (also done when the object is collected)."""
        _close_renderers(self._renderers)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ recording
    def _retake_start(self) -> None:
        """Hook: a scene change before the first tick (the HOAP-3 re-records its start row)."""

    def _record(self) -> None:
        self._recorder.record(self, self._ticks, self._q_cmd, self._head_command())

    def recording(self) -> SimRecording:
        """Everything recorded since :meth:`reset` (one row per tick, plus the start)."""
        return self._recorder.recording()
