"""Any arm simulated in MuJoCo: :class:`MujocoArmRobot` (the arm part of :class:`gpdmp.robot.hoap3.Robot`)."""

from __future__ import annotations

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
from gpdmp.sim.base import _SimulatedRobot, control_substeps, recorder
from gpdmp.sim.props import as_vec
from gpdmp.sim.recording import SimRecording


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
        period, n = control_substeps(control_rate_hz, physics_dt_s)
        self._recorder = recorder(record_frames_every, record_view_every)
        self._arm = arm
        self._scene_built: ArmScene = build_arm_scene(
            arm, scene, servo, physics_dt_s=period / n, mesh_dirs=mesh_dirs
        )
        self._rate = float(control_rate_hz)
        self._substeps = n
        self._interpolate = True
        self.model = self._scene_built.model
        self.data = mujoco.MjData(self.model)
        self._find_servos()
        self._init_props(BALL_BODY, HAND_SITE, BOARD_BODY, self._scene_built.config.chessboard)
        m = self.model
        self._cams = {
            "left": m.camera(LEFT_CAMERA).id,
            "right": m.camera(RIGHT_CAMERA).id,
            "view": m.camera(VIEW_CAMERA).id,
        }
        self._eye_ids = {"left": self._cams["left"], "right": self._cams["right"]}
        self._grasp_radius_m = self._scene_built.servo.grasp_radius_m
        self._ff_gain = self._scene_built.kv / self._scene_built.kp
        self._empty = np.zeros(0)
        self._init_rendering()
        self.reset(q0_rad)

    def _find_servos(self) -> None:
        """The qpos/qvel addresses and actuator ids of the arm, held and jaw joints."""
        m = self.model
        joints = self._scene_built.arm_joints
        self._n = len(joints)
        self._arm_qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in joints], dtype=int)
        self._arm_dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in joints], dtype=int)
        self._arm_act = np.array([m.actuator(PREFIX + j).id for j in joints], dtype=int)
        self._hold = [
            (int(m.jnt_qposadr[m.joint(j).id]), int(m.actuator(PREFIX + j).id), v)
            for j, v in self._scene_built.hold_joints.items()
        ]
        self._travel = self._scene_built.jaw_travel_m
        if self._travel > 0:
            self._jaw_qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in JAW_JOINTS])
            self._jaw_dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in JAW_JOINTS])
            self._jaw_act = np.array([m.actuator(PREFIX + j).id for j in JAW_JOINTS])

    # ------------------------------------------------------------ Robot protocol
    @property
    def kinematics(self) -> Any:
        """The arm model (:class:`gpdmp.robot.arm.ArmModel`) the scene was built from."""
        return self._arm

    @property
    def n_joints(self) -> int:
        """Number of arm joints."""
        return self._n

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
        if not self._hand_closed:
            self._ball.release()

    def grab_images(self) -> tuple[np.ndarray, np.ndarray]:
        """Render the fixed pair: (left, right), each (H, W, 3) uint8 RGB (row 0 at the top)."""
        w, h = self._scene_built.config.camera_size_px
        return self._render_pair(w, h)

    def _head_command(self) -> np.ndarray:
        return self._empty

    # ------------------------------------------------------------ extras
    @property
    def scene(self) -> ArmScene:
        """The built scene (model, settings, workspace, true camera poses, gains)."""
        return self._scene_built

    def hand_closure(self) -> float:
        """How far the jaws are closed: 0 open, 1 touching a ball of the scene's radius (1 or 0 without jaws)."""
        if self._travel <= 0:
            return 1.0 if self._hand_closed else 0.0
        return float(np.mean(self.data.qpos[self._jaw_qadr]) / self._travel)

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
        d.qpos[self._arm_qadr] = q
        d.qvel[self._arm_dadr] = 0.0
        d.ctrl[self._arm_act] = q
        self._q_cmd = q.copy()
        self._q_prev = q.copy()
        self._sync()

    def reset(self, q0_rad: object | None = None) -> None:
        """Back to time 0: arm at ``q0_rad`` (default the initial posture), hand open, ball at
        the scene's start, chessboard hidden, recording cleared."""
        mujoco.mj_resetData(self.model, self.data)
        self._ticks = 0
        self._hand_closed = False
        self._ball.reset(self._scene_built.ball_start_m.copy())
        self.hide_chessboard()
        self._recorder.clear()
        for qadr, act, value in self._hold:
            self.data.qpos[qadr] = value
            self.data.ctrl[act] = value
        if self._travel > 0:
            self.data.ctrl[self._jaw_act] = 0.0
        q0 = self._arm.initial_posture_rad if q0_rad is None else q0_rad
        self.set_arm_joints(self._arm.clip_to_limits(self._joints(q0, "initial posture")))
        self._record()

    # ------------------------------------------------------------ ball
    def place_ball_in_hand(self) -> None:
        """Teleport the ball into the hand (centre on the tip, jaws closed on it, held)."""
        d = self.data
        if self._travel > 0:
            d.qpos[self._jaw_qadr] = self._travel
            d.qvel[self._jaw_dadr] = 0.0
            d.ctrl[self._jaw_act] = self._travel
        self._hand_closed = True
        self._ball.hold(np.zeros(3))
        self._sync()
        self._ball.rest_here()

    def attach_ball(self, offset_m: object = (0.0, 0.0, 0.0)) -> None:
        """Fix the ball to the tip at ``offset_m`` (3,) metres in the tip frame; the jaws stay as they are.

        A calibration marker on the tool: the ball then follows the tip until
        :meth:`set_ball`, :meth:`set_ball_path` or :meth:`set_hand` (False). No time passes.
        """
        offset = as_vec(offset_m, 3, "ball offset")
        self._ball.hold(offset)
        self._sync()
        self._ball.rest_here()

    # ------------------------------------------------------------ cameras
    def render(
        self, camera: str = "view", width: int | None = None, height: int | None = None
    ) -> np.ndarray:
        """Render ``"view"``, ``"left"`` or ``"right"``, (H, W, 3) uint8 RGB."""
        if camera not in self._cams:
            raise SimulationError(f"camera must be 'view', 'left' or 'right', got {camera!r}")
        cfg = self._scene_built.config
        dw, dh = cfg.view_size_px if camera == "view" else cfg.camera_size_px
        return self._render_camera(self._cams[camera], int(width or dw), int(height or dh))

    # ------------------------------------------------------------ recording
    def recording(self) -> SimRecording:
        """Everything recorded since :meth:`reset` (one row per tick, plus the start).

        The arm columns are (T, n); the head columns are (T, 0) (no head).
        """
        return self._recorder.recording(no_head=True)
