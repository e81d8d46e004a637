"""Any arm simulated in MuJoCo: :class:`MujocoArmRobot` (the arm part of :class:`gpdmp.robot.hoap3.Robot`)."""

from __future__ import annotations

import math
import os
import weakref
from typing import Any

import mujoco
import numpy as np

from gpdmp.errors import RobotError, SimulationError
from gpdmp.sim.arm_scene import (
    BALL_BODY,
    BOARD_BODY,
    HAND_SITE,
    JAW_JOINTS,
    LEFT_CAMERA,
    PREFIX,
    RIGHT_CAMERA,
    VIEW_CAMERA,
    ArmScene,
    ArmSceneConfig,
    ArmServoConfig,
    build_arm_scene,
)
from gpdmp.sim.hoap3 import BallPath, _as_vec, _close_renderers, _SimulatedRobot
from gpdmp.sim.hoap3_scene import CHESSBOARD_GROUP, CV_TO_MJ_CAMERA
from gpdmp.sim.recording import _ARRAYS, _OPTIONAL, SimRecording

_REC_KEYS = _ARRAYS + _OPTIONAL


class MujocoArmRobot(_SimulatedRobot):
    """Any arm loaded from its description, simulated in MuJoCo with a fixed stereo pair.

    The scene is :func:`gpdmp.sim.build_arm_scene`: the arm's own MJCF/URDF with
    position servos, a two-jaw hand at the tip, a ball, a plate, a chessboard, a
    fixed stereo pair and a view camera. Each control tick (1/120 s by default)
    is ``round(1 / (control_rate_hz * physics_dt_s))`` physics steps; the servo
    reference moves linearly from the previous command to the new one across
    them, with its velocity as feed-forward (as :class:`gpdmp.sim.MujocoRobot`).

    The arm has no head: :meth:`read_head` returns an empty array (0,) and
    :meth:`command_head` accepts only an empty array; the cameras are fixed in
    the world (:meth:`camera_pose`).

    Parameters
    ----------
    arm
        A :class:`gpdmp.robot.arm.MujocoArm` loaded from a file (``load_arm("panda")``).
    scene, servo
        :class:`ArmSceneConfig`, :class:`ArmServoConfig`.
    control_rate_hz, physics_dt_s
        Control rate and MuJoCo step; the period must be a whole number of steps.
    q0_rad
        Initial posture (default the arm's ``initial_posture_rad``).
    record_frames_every, record_view_every
        Store the stereo images / third-person renders every that many ticks
        in the recording (0: never).
    mesh_dirs
        Passed to :func:`build_arm_scene`.
    """

    def __init__(
        self,
        arm: Any,
        scene: ArmSceneConfig | None = None,
        servo: ArmServoConfig | None = None,
        *,
        control_rate_hz: float = 120.0,
        physics_dt_s: float = 1.0 / 1200.0,
        q0_rad: object | None = None,
        record_frames_every: int = 0,
        record_view_every: int = 0,
        mesh_dirs: tuple[str, ...] = (),
    ) -> None:
        if not (math.isfinite(control_rate_hz) and control_rate_hz > 0):
            raise SimulationError(f"control_rate_hz must be positive, got {control_rate_hz}")
        if not (math.isfinite(physics_dt_s) and physics_dt_s > 0):
            raise SimulationError(f"physics_dt_s must be positive, got {physics_dt_s}")
        period = 1.0 / control_rate_hz
        n = round(period / physics_dt_s)
        if n < 1 or abs(n * physics_dt_s - period) > 1e-9 * period:
            raise SimulationError(
                f"the control period {period:.6g} s must be a whole number of physics steps "
                f"({physics_dt_s:.6g} s)"
            )
        for name, v in (
            ("record_frames_every", record_frames_every),
            ("record_view_every", record_view_every),
        ):
            if int(v) != v or v < 0:
                raise SimulationError(f"{name} must be a non-negative integer, got {v}")
        self._arm = arm
        self._scene_built: ArmScene = build_arm_scene(
            arm, scene, servo, physics_dt_s=period / n, mesh_dirs=mesh_dirs
        )
        self._rate = float(control_rate_hz)
        self._substeps = n
        self._frames_every = int(record_frames_every)
        self._view_every = int(record_view_every)
        self.model = self._scene_built.model
        self.data = mujoco.MjData(self.model)
        m = self.model
        joints = self._scene_built.arm_joints
        self._n = len(joints)
        self._qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in joints], dtype=int)
        self._dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in joints], dtype=int)
        self._act = np.array([m.actuator(PREFIX + j).id for j in joints], dtype=int)
        self._hold = [
            (int(m.jnt_qposadr[m.joint(j).id]), int(m.actuator(PREFIX + j).id), v)
            for j, v in self._scene_built.hold_joints.items()
        ]
        self._travel = self._scene_built.jaw_travel_m
        if self._travel > 0:
            self._jaw_qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in JAW_JOINTS])
            self._jaw_dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in JAW_JOINTS])
            self._jaw_act = np.array([m.actuator(PREFIX + j).id for j in JAW_JOINTS])
        self._ball_mocap = int(m.body_mocapid[m.body(BALL_BODY).id])
        self._board_mocap = int(m.body_mocapid[m.body(BOARD_BODY).id])
        self._board_parked = m.body_pos[m.body(BOARD_BODY).id].copy()
        self._hand_site = m.site(HAND_SITE).id
        self._cams = {
            "left": m.camera(LEFT_CAMERA).id,
            "right": m.camera(RIGHT_CAMERA).id,
            "view": m.camera(VIEW_CAMERA).id,
        }
        self._ff_gain = self._scene_built.kv / self._scene_built.kp
        self._empty = np.zeros(0)
        self._option = mujoco.MjvOption()
        self._renderers: dict[Any, mujoco.Renderer] = {}
        self._finalizer = weakref.finalize(self, _close_renderers, self._renderers)
        self.reset(q0_rad)

    # ------------------------------------------------------------ Robot protocol
    @property
    def kinematics(self) -> Any:
        """The arm model (:class:`gpdmp.robot.arm.ArmModel`) the scene was built from."""
        return self._arm

    @property
    def control_rate_hz(self) -> float:
        """Control ticks per second."""
        return self._rate

    @property
    def time_s(self) -> float:
        """Simulated time since :meth:`reset`, seconds."""
        return self._ticks / self._rate

    @property
    def n_joints(self) -> int:
        """Number of arm joints."""
        return self._n

    def read_arm(self) -> np.ndarray:
        """Measured arm joint values (n,), radians (metres for slides)."""
        return self.data.qpos[self._qadr].copy()

    def read_arm_velocity(self) -> np.ndarray:
        """Measured arm joint velocities (n,), rad/s."""
        return self.data.qvel[self._dadr].copy()

    def _joints(self, q_rad: object, what: str) -> np.ndarray:
        try:
            q = np.asarray(q_rad, dtype=float)
        except (TypeError, ValueError):
            raise RobotError(f"{what} must be {self._n} numbers, got {q_rad!r}") from None
        if q.shape != (self._n,):
            raise RobotError(f"{what} must have shape ({self._n},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise RobotError(f"{what} contains NaN or inf")
        return q

    def command_arm(self, q_rad: np.ndarray) -> None:
        """Command arm positions (n,) for the end of the next tick; clipped into the limits.

        Raises :class:`~gpdmp.errors.RobotError` for a wrong shape or NaN/inf.
        """
        q = self._joints(q_rad, "arm command")
        self._q_cmd = self._arm.clip_to_limits(q)

    def read_head(self) -> np.ndarray:
        """The arm has no head: an empty array (0,)."""
        return self._empty.copy()

    def command_head(self, pan_tilt_rad: np.ndarray) -> None:
        """The arm has no head: only an empty command (0,) is accepted (and ignored)."""
        head = np.asarray(pan_tilt_rad, dtype=float)
        if head.size != 0:
            raise RobotError(
                f"this robot has no head (fixed cameras): head command must be empty, got {head.shape}"
            )

    def set_hand(self, closed: bool) -> None:
        """Close (True) or open (False) the hand; opening releases a held (or attached) ball."""
        self._hand_closed = bool(closed)
        if self._travel > 0:
            self.data.ctrl[self._jaw_act] = self._travel if self._hand_closed else 0.0
        if not self._hand_closed and self._held_offset is not None:
            self._held_offset = None
            self._ball_static = self.ball_position()
            self._ball_path = None

    def grab_images(self) -> tuple[np.ndarray, np.ndarray]:
        """Render the fixed pair: (left, right), each (H, W, 3) uint8 RGB (row 0 at the top)."""
        w, h = self._scene_built.config.camera_size_px
        r = self._renderer(w, h)
        images = []
        for eye in ("left", "right"):
            r.update_scene(self.data, camera=self._cams[eye], scene_option=self._option)
            images.append(r.render())
        return images[0], images[1]

    def wait_tick(self) -> None:
        """Advance the physics by one control period."""
        m, d = self.model, self.data
        n = self._substeps
        q0, q1 = self._q_prev, self._q_cmd
        v_ff = self._ff_gain * (q1 - q0) * self._rate
        for k in range(1, n + 1):
            d.ctrl[self._act] = q0 + (k / n) * (q1 - q0) + v_ff
            self._update_ball()
            mujoco.mj_step(m, d)
        if not np.all(np.isfinite(d.qpos)):
            raise SimulationError("the simulation diverged (non-finite joint values)")
        self._q_prev = q1.copy()
        self._ticks += 1
        self._sync()
        self._check_grasp()
        self._record()

    # ------------------------------------------------------------ extras
    @property
    def scene(self) -> ArmScene:
        """The built scene (model, settings, workspace, true camera poses, gains)."""
        return self._scene_built

    @property
    def ball_held(self) -> bool:
        """Whether the hand holds the ball."""
        return self._held_offset is not None

    def hand_closure(self) -> float:
        """How far the jaws are closed: 0 open, 1 touching a ball of the scene's radius (1 or 0 without jaws)."""
        if self._travel <= 0:
            return 1.0 if self._hand_closed else 0.0
        return float(np.mean(self.data.qpos[self._jaw_qadr]) / self._travel)

    def step(self, duration_s: float) -> None:
        """Hold the current commands for ``duration_s`` seconds (whole ticks)."""
        if not (math.isfinite(duration_s) and duration_s >= 0):
            raise SimulationError(f"duration_s must be >= 0, got {duration_s}")
        for _ in range(round(duration_s * self._rate)):
            self.wait_tick()

    def play(self, q_rad: object) -> np.ndarray:
        """Command a joint trajectory (T, n), one row per tick; return the measured joints (T, n)."""
        q = np.asarray(q_rad, dtype=float)
        if q.ndim != 2 or q.shape[1] != self._n:
            raise RobotError(f"trajectory must have shape (T, {self._n}), got {q.shape}")
        out = np.empty_like(q)
        for k in range(len(q)):
            self.command_arm(q[k])
            self.wait_tick()
            out[k] = self.read_arm()
        return out

    def set_arm_joints(self, q_rad: object) -> None:
        """Teleport the arm to ``q_rad`` (n,) at rest (also the new command); no time passes."""
        q = self._joints(q_rad, "arm joints")
        if not np.all(self._arm.within_limits(q)):
            raise RobotError(f"arm joints {np.round(q, 4).tolist()} are outside the joint limits")
        d = self.data
        d.qpos[self._qadr] = q
        d.qvel[self._dadr] = 0.0
        d.ctrl[self._act] = q
        self._q_cmd = q.copy()
        self._q_prev = q.copy()
        self._sync()

    def reset(self, q0_rad: object | None = None) -> None:
        """Back to time 0: arm at ``q0_rad`` (default the initial posture), hand open, ball at
        the scene's start, chessboard hidden, recording cleared."""
        mujoco.mj_resetData(self.model, self.data)
        self._ticks = 0
        self._hand_closed = False
        self._held_offset: np.ndarray | None = None
        self._ball_path: BallPath | None = None
        self._ball_t0 = 0.0
        self._ball_static = self._scene_built.ball_start_m.copy()
        self.hide_chessboard()
        self._rec: dict[str, list[Any]] = {k: [] for k in _REC_KEYS}
        for qadr, act, value in self._hold:
            self.data.qpos[qadr] = value
            self.data.ctrl[act] = value
        if self._travel > 0:
            self.data.ctrl[self._jaw_act] = 0.0
        q0 = self._arm.initial_posture_rad if q0_rad is None else q0_rad
        self.set_arm_joints(self._arm.clip_to_limits(self._joints(q0, "initial posture")))
        self._record()

    # ------------------------------------------------------------ ball
    def set_ball(self, position_m: object) -> None:
        """Put the ball at ``position_m`` (3,) metres and keep it there (out of the hand)."""
        p = _as_vec(position_m, 3, "ball position")
        self._ball_path = None
        self._held_offset = None
        self._ball_static = p
        self._sync()

    def set_ball_path(self, path: BallPath) -> None:
        """Script the ball: ``path(t)`` -> (3,) metres, ``t`` seconds since this call.

        Evaluated at every physics step until :meth:`set_ball`, a grasp or the
        hand opening.
        """
        if not callable(path):
            raise SimulationError("ball path must be a callable t -> (x, y, z)")
        _as_vec(path(0.0), 3, "ball path output")
        self._ball_t0 = float(self.data.time)
        self._ball_path = path
        self._held_offset = None
        self._sync()

    def place_ball_in_hand(self) -> None:
        """Teleport the ball into the hand (centre on the tip, jaws closed on it, held)."""
        d = self.data
        self._ball_path = None
        if self._travel > 0:
            d.qpos[self._jaw_qadr] = self._travel
            d.qvel[self._jaw_dadr] = 0.0
            d.ctrl[self._jaw_act] = self._travel
        self._hand_closed = True
        self._held_offset = np.zeros(3)
        self._sync()
        self._ball_static = self.ball_position()

    def attach_ball(self, offset_m: object = (0.0, 0.0, 0.0)) -> None:
        """Fix the ball to the tip at ``offset_m`` (3,) metres in the tip frame; the jaws stay as they are.

        A calibration marker on the tool: the ball then follows the tip until
        :meth:`set_ball`, :meth:`set_ball_path` or :meth:`set_hand` (False). No time passes.
        """
        offset = _as_vec(offset_m, 3, "ball offset")
        self._ball_path = None
        self._held_offset = offset
        self._sync()
        self._ball_static = self.ball_position()

    def hand_position(self) -> np.ndarray:
        """The tip (the arm model's forward kinematics point) in the base frame, (3,) metres."""
        return self.data.site_xpos[self._hand_site].copy()

    def _sync(self) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        self._update_ball()
        mujoco.mj_forward(self.model, self.data)

    def _check_grasp(self) -> None:
        if not self._hand_closed or self._held_offset is not None:
            return
        if self.hand_closure() < 0.8:
            return
        d = self.data
        hand = d.site_xpos[self._hand_site]
        ball = d.mocap_pos[self._ball_mocap]
        if np.linalg.norm(ball - hand) <= self._scene_built.servo.grasp_radius_m:
            R = d.site_xmat[self._hand_site].reshape(3, 3)
            self._held_offset = R.T @ (ball - hand)
            self._ball_path = None

    # ------------------------------------------------------------ chessboard
    def pose_chessboard(self, T_base_board: object) -> None:
        """Show the chessboard at pose ``T_base_board`` (4, 4) (base <- board, see ``ChessboardSpec``)."""
        T = np.asarray(T_base_board, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise SimulationError(f"chessboard pose must be a finite (4, 4) matrix, got {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise SimulationError("chessboard pose's rotation is not a rotation matrix")
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
        self.data.mocap_pos[self._board_mocap] = T[:3, 3]
        self.data.mocap_quat[self._board_mocap] = q
        self._option.geomgroup[CHESSBOARD_GROUP] = 1
        mujoco.mj_kinematics(self.model, self.data)

    def hide_chessboard(self) -> None:
        """Hide the chessboard (park it below the floor, stop drawing it)."""
        self.data.mocap_pos[self._board_mocap] = self._board_parked
        self.data.mocap_quat[self._board_mocap] = (1.0, 0.0, 0.0, 0.0)
        self._option.geomgroup[CHESSBOARD_GROUP] = 0
        mujoco.mj_kinematics(self.model, self.data)

    def chessboard_corners(self) -> np.ndarray:
        """The board's inner corners in the base frame, (nx * ny, 3) metres, x index fastest."""
        pts = self._scene_built.config.chessboard.corners_in_board()
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, self.data.mocap_quat[self._board_mocap])
        return pts @ mat.reshape(3, 3).T + self.data.mocap_pos[self._board_mocap]

    # ------------------------------------------------------------ cameras
    def camera_pose(self, eye: str) -> np.ndarray:
        """True pose of a stereo camera (``"left"``/``"right"``) in the base frame, (4, 4), OpenCV axes."""
        if eye not in ("left", "right"):
            raise SimulationError(f"eye must be 'left' or 'right', got {eye!r}")
        cid = self._cams[eye]
        T = np.eye(4)
        T[:3, :3] = self.data.cam_xmat[cid].reshape(3, 3) @ CV_TO_MJ_CAMERA
        T[:3, 3] = self.data.cam_xpos[cid]
        return T

    def render(
        self, camera: str = "view", width: int | None = None, height: int | None = None
    ) -> np.ndarray:
        """Render ``"view"``, ``"left"`` or ``"right"``, (H, W, 3) uint8 RGB."""
        if camera not in self._cams:
            raise SimulationError(f"camera must be 'view', 'left' or 'right', got {camera!r}")
        cfg = self._scene_built.config
        dw, dh = cfg.view_size_px if camera == "view" else cfg.camera_size_px
        w, h = int(width or dw), int(height or dh)
        g = self.model.vis.global_
        if not (1 <= w <= g.offwidth and 1 <= h <= g.offheight):
            raise SimulationError(
                f"render size {w} x {h} exceeds the offscreen buffer {g.offwidth} x {g.offheight}"
            )
        r = self._renderer(w, h)
        r.update_scene(self.data, camera=self._cams[camera], scene_option=self._option)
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
                    "Headless Linux needs Mesa (EGL or OSMesa); try MUJOCO_GL=osmesa."
                ) from err
            self._renderers[(width, height)] = r
        return r

    def __enter__(self) -> MujocoArmRobot:
        return self

    # ------------------------------------------------------------ recording
    def _record(self) -> None:
        rec = self._rec
        t = self.time_s
        rec["time_s"].append(t)
        rec["q_command_rad"].append(self._q_cmd.copy())
        rec["q_measured_rad"].append(self.read_arm())
        rec["head_command_rad"].append(self._empty.copy())
        rec["head_measured_rad"].append(self._empty.copy())
        rec["ball_m"].append(self.ball_position())
        rec["hand_m"].append(self.hand_position())
        rec["hand_closed"].append(self._hand_closed)
        rec["ball_held"].append(self.ball_held)
        if self._frames_every and self._ticks % self._frames_every == 0:
            left, right = self.grab_images()
            rec["frame_time_s"].append(t)
            rec["frames_left"].append(left)
            rec["frames_right"].append(right)
        if self._view_every and self._ticks % self._view_every == 0:
            rec["view_time_s"].append(t)
            rec["view_frames"].append(self.render("view"))

    def recording(self) -> SimRecording:
        """Everything recorded since :meth:`reset` (one row per tick, plus the start).

        The arm columns are (T, n); the head columns are (T, 0) (no head).
        """
        rec = self._rec
        kw: dict[str, Any] = {}
        for k in _ARRAYS:
            kw[k] = np.asarray(rec[k])
        kw["head_command_rad"] = np.zeros((len(rec["time_s"]), 0))
        kw["head_measured_rad"] = np.zeros((len(rec["time_s"]), 0))
        for k in _OPTIONAL:
            kw[k] = np.asarray(rec[k]) if rec[k] else None
        return SimRecording(**kw)
