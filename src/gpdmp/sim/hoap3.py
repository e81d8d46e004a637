"""The simulated HOAP-3: :class:`MujocoRobot` implements :class:`gpdmp.robot.hoap3.Robot`."""

from __future__ import annotations

import mujoco
import numpy as np

from gpdmp.errors import RobotError, SimulationError
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.sim.base import _SimulatedRobot, control_substeps, recorder
from gpdmp.sim.hoap3_scene import (
    PLATE_PARKED_Z_M,
    SceneConfig,
    ServoConfig,
    _check_plate_distance,
    build_mjcf,
)
from gpdmp.sim.props import as_vec


def look_at_angles(kinematics: HOAP3, point_m: object, *, iterations: int = 20) -> np.ndarray:
    """Head angles (pan, tilt) in radians that centre ``point_m`` between the eyes.

    Newton's method on the normalised image coordinates of the point in the
    "cyclopean" camera (midway between the eyes, same orientation), so the
    point lands on both optical axes' mid-line; the result is clipped into the
    head's ranges (a point outside them is looked at as well as possible).

    Parameters
    ----------
    kinematics
        The kinematic model.
    point_m
        Point in the base frame, (3,) metres.
    iterations
        Newton iterations (it converges in about five).
    """
    p = np.asarray(point_m, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise RobotError(f"look-at point must be 3 finite numbers, got shape {p.shape}")
    mid = kinematics.camera_in_head("left").copy()
    mid[:3, 3] = 0.5 * (mid[:3, 3] + kinematics.camera_in_head("right")[:3, 3])
    lim = kinematics.head_limits

    def residual(h: np.ndarray) -> np.ndarray:
        T = kinematics.head_frame(h) @ mid
        c = T[:3, :3].T @ (p - T[:3, 3])
        if c[2] <= 1e-6:
            raise RobotError(f"cannot look at {p.tolist()}: it is behind the head")
        return c[:2] / c[2]

    h = np.zeros(2)
    eps = 1e-7
    for _ in range(iterations):
        r = residual(h)
        if np.max(np.abs(r)) < 1e-12:
            break
        J = np.column_stack([(residual(h + eps * e) - r) / eps for e in np.eye(2)])
        h = np.clip(h - np.linalg.solve(J, r), lim[:, 0], lim[:, 1])
    return h


def sphere_image_centre(
    camera_pose: object, camera_matrix: object, centre_m: object, radius_m: float
) -> np.ndarray:
    """Centre (u, v) in pixels of the image of a sphere, an ellipse, under a pinhole camera.

    The image of a sphere is not centred on the projection of its centre: the
    tangent cone of half-angle ``alpha = arcsin(r / d)`` around the viewing
    direction (angle ``theta`` to the optical axis) cuts the image plane in an
    ellipse whose centre lies radially at ``f (tan(theta + alpha) + tan(theta - alpha)) / 2``
    instead of ``f tan(theta)``; the difference grows towards the image corners.

    Parameters
    ----------
    camera_pose
        Base <- camera pose (4, 4), OpenCV axes (e.g. ``HOAP3.camera_pose``).
    camera_matrix
        Intrinsics A (3, 3), square pixels (paper eq. 18).
    centre_m, radius_m
        The sphere in the base frame, metres.
    """
    T = np.asarray(camera_pose, dtype=float)
    A = np.asarray(camera_matrix, dtype=float)
    p = T[:3, :3].T @ (as_vec(centre_m, 3, "sphere centre") - T[:3, 3])
    d = float(np.linalg.norm(p))
    if not (0 < radius_m < d) or p[2] <= 0:
        raise SimulationError("the sphere must lie in front of the camera and not contain it")
    alpha = np.arcsin(radius_m / d)
    theta = np.arccos(np.clip(p[2] / d, -1.0, 1.0))
    if theta + alpha >= np.pi / 2:
        raise SimulationError("the sphere's image is not bounded (it reaches 90 degrees off axis)")
    lateral = float(np.linalg.norm(p[:2]))
    radial = p[:2] / lateral if lateral > 0 else np.zeros(2)
    rho = 0.5 * (np.tan(theta + alpha) + np.tan(theta - alpha))
    return A[:2, 2] + np.array([A[0, 0], A[1, 1]]) * rho * radial


class MujocoRobot(_SimulatedRobot):
    """The HOAP-3 upper body simulated in MuJoCo, behind the :class:`~gpdmp.robot.hoap3.Robot` interface.

    The model is generated from ``kinematics`` by :func:`gpdmp.sim.build_mjcf`,
    so the joint readings are the kinematic model's ``q`` and the hand site is
    its hand point. Each control tick (1/120 s by default) is simulated in
    ``round(1 / (control_rate_hz * physics_dt_s))`` physics steps of
    ``physics_dt_s`` (1/1200 s by default, implicit-fast integrator). Arm
    commands are position targets reached at the end of the tick; with
    ``interpolate=True`` the servo reference moves linearly from the previous
    target across the substeps (with its velocity as feed-forward), otherwise
    it jumps to the new target at the start of the tick.

    Parameters
    ----------
    kinematics
        The kinematic model (default :class:`~gpdmp.robot.hoap3.HOAP3`).
    scene
        Table, plate, ball, chessboard and view camera (:class:`SceneConfig`).
    servo
        Servo gains, torque limits, masses, hand (:class:`ServoConfig`).
    control_rate_hz
        Control rate; :meth:`wait_tick` advances the physics by one period.
    physics_dt_s
        Physics time step; the control period must be a whole number of steps.
    interpolate
        Interpolate arm targets across the substeps (see above).
    q0_rad, head0_rad
        Initial arm posture (default the model's ``initial_posture_rad``) and
        head angles (default: looking at the plate centre).
    record_frames_every, record_view_every
        Store the eye images / third-person renders every that many ticks in
        the recording (0: never; rendering costs time).

    Examples
    --------
    >>> sim = MujocoRobot()                                  # doctest: +SKIP
    >>> sim.command_arm(sim.read_arm() + 0.01); sim.wait_tick()  # doctest: +SKIP
    >>> left, right = sim.grab_images()                      # doctest: +SKIP
    """

    _RENDER_HINT = (
        "Headless Linux needs Mesa (apt: libegl1 libegl-mesa0 libgl1-mesa-dri "
        "libopengl0 libosmesa6); try MUJOCO_GL=osmesa (set it before importing gpdmp.sim)."
    )

    def __init__(
        self,
        kinematics: HOAP3 | None = None,
        scene: SceneConfig | None = None,
        servo: ServoConfig | None = None,
        *,
        control_rate_hz: float = 120.0,
        physics_dt_s: float = 1.0 / 1200.0,
        interpolate: bool = True,
        q0_rad: object | None = None,
        head0_rad: object | None = None,
        record_frames_every: int = 0,
        record_view_every: int = 0,
    ) -> None:
        period, n = control_substeps(control_rate_hz, physics_dt_s)
        self._recorder = recorder(record_frames_every, record_view_every)
        self._kin = kinematics or HOAP3()
        self._scene = scene or SceneConfig()
        self._servo = servo or ServoConfig()
        self._rate = float(control_rate_hz)
        self._substeps = n
        self._interpolate = bool(interpolate)
        self.mjcf = build_mjcf(self._kin, self._scene, self._servo, physics_dt_s)
        try:
            self.model = mujoco.MjModel.from_xml_string(self.mjcf)
        except ValueError as err:
            raise SimulationError(f"the generated MJCF does not compile: {err}") from err
        self.model.opt.timestep = period / n
        self.data = mujoco.MjData(self.model)
        self._find_servos()
        self._init_props("ball", "hand", "chessboard", self._scene.chessboard)
        m = self.model
        self._plate_mocap = (
            int(m.body_mocapid[m.body("plate").id]) if self._scene.plate_upright else None
        )
        self._eye_ids = {eye: m.camera(f"{eye}_eye").id for eye in ("left", "right")}
        self._grasp_radius_m = self._servo.grasp_radius_m
        self._ff_gain = np.asarray(self._servo.arm_kv_nms_per_rad) / np.asarray(
            self._servo.arm_kp_nm_per_rad
        )
        self._init_rendering()
        self.reset(q0_rad, head0_rad)

    def _find_servos(self) -> None:
        """The qpos/qvel addresses and actuator ids of the arm, head and finger joints."""
        m = self.model

        def addresses(names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return (
                np.array([m.jnt_qposadr[m.joint(j).id] for j in names]),
                np.array([m.jnt_dofadr[m.joint(j).id] for j in names]),
                np.array([m.actuator(j).id for j in names]),
            )

        self._arm_qadr, self._arm_dadr, self._arm_act = addresses(tuple(self._kin.joint_names))
        self._head_qadr, self._head_dadr, self._head_act = addresses(
            tuple(self._kin.head_joint_names)
        )
        self._finger_qadr, self._finger_dadr, self._finger_act = addresses(("finger_a", "finger_b"))
        self._finger_travel = float(m.jnt_range[m.joint("finger_a").id][1])

    # ------------------------------------------------------------ Robot protocol
    @property
    def kinematics(self) -> HOAP3:
        """The kinematic model the simulation was built from."""
        return self._kin

    def command_arm(self, q_rad: np.ndarray) -> None:
        """Command arm positions (4,) radians for the end of the next tick; clipped into the ranges."""
        q = self._kin.check_joints(q_rad)
        if q.shape != (4,):
            raise RobotError(f"arm command must have shape (4,), got {q.shape}")
        self._q_cmd = self._kin.clip_to_limits(q)

    def read_head(self) -> np.ndarray:
        """Measured head angles (pan, tilt), radians."""
        return self.data.qpos[self._head_qadr].copy()

    def command_head(self, pan_tilt_rad: np.ndarray) -> None:
        """Command head angles (pan, tilt) in radians, clipped into the ranges (servoed, not instant)."""
        head = self._kin.check_head(pan_tilt_rad)
        if head.shape != (2,):
            raise RobotError(f"head command must have shape (2,), got {head.shape}")
        self._head_cmd = self._kin.clip_head(head)
        self.data.ctrl[self._head_act] = self._head_cmd

    def _head_command(self) -> np.ndarray:
        return self._head_cmd

    def set_hand(self, closed: bool) -> None:
        """Close (True) or open (False) the two-jaw hand; opening releases a held ball."""
        self._hand_closed = bool(closed)
        self.data.ctrl[self._finger_act] = self._finger_travel if self._hand_closed else 0.0
        if not self._hand_closed:
            self._ball.release()

    def grab_images(self) -> tuple[np.ndarray, np.ndarray]:
        """Render the left and right eye images, each (240, 320, 3) uint8 RGB (row 0 at the top)."""
        cam = self._kin.camera
        return self._render_pair(cam.width_px, cam.height_px)

    # ------------------------------------------------------------ extras

    @property
    def scene(self) -> SceneConfig:
        """The scene the model was built with."""
        return self._scene

    @property
    def servo(self) -> ServoConfig:
        """The servo settings the model was built with."""
        return self._servo

    def hand_closure(self) -> float:
        """How far the fingers are closed: 0 open, 1 touching a ball of the scene's radius."""
        return float(np.mean(self.data.qpos[self._finger_qadr]) / self._finger_travel)

    def play(self, q_rad: object, head_rad: object | None = None) -> np.ndarray:
        """Command a joint trajectory, one row per tick, and return the measured joints.

        Parameters
        ----------
        q_rad
            (T, 4) arm positions, radians; row ``k`` is reached at the end of tick ``k``.
        head_rad
            Optional (T, 2) head angles.

        Returns
        -------
        numpy.ndarray
            (T, 4) measured arm joints at the end of each tick.
        """
        q = self._kin.check_joints(q_rad)
        if q.ndim != 2:
            raise RobotError(f"trajectory must have shape (T, 4), got {q.shape}")
        head = None if head_rad is None else self._kin.check_head(head_rad)
        if head is not None and head.shape != (len(q), 2):
            raise RobotError(f"head trajectory must have shape ({len(q)}, 2), got {head.shape}")
        out = np.empty_like(q)
        for k in range(len(q)):
            self.command_arm(q[k])
            if head is not None:
                self.command_head(head[k])
            self.wait_tick()
            out[k] = self.read_arm()
        return out

    def set_arm_joints(self, q_rad: object) -> None:
        """Teleport the arm to ``q_rad`` (4,) radians at rest (also the new command); no time passes.

        Raises :class:`~gpdmp.errors.RobotError` if ``q_rad`` is outside the ranges.
        """
        q = self._kin.check_joints(q_rad)
        if q.shape != (4,):
            raise RobotError(f"arm joints must have shape (4,), got {q.shape}")
        if not self._kin.within_limits(q):
            raise RobotError(
                f"arm joints {np.round(q, 4).tolist()} rad are outside the joint ranges"
            )
        d = self.data
        d.qpos[self._arm_qadr] = q
        d.qvel[self._arm_dadr] = 0.0
        d.ctrl[self._arm_act] = q
        self._q_cmd = q.copy()
        self._q_prev = q.copy()
        self._sync()
        self._retake_start()

    def set_head_joints(self, pan_tilt_rad: object) -> None:
        """Teleport the head to (pan, tilt) radians at rest (also the new command)."""
        head = self._kin.check_head(pan_tilt_rad)
        if head.shape != (2,):
            raise RobotError(f"head joints must have shape (2,), got {head.shape}")
        lim = self._kin.head_limits
        if np.any(head < lim[:, 0] - 1e-9) or np.any(head > lim[:, 1] + 1e-9):
            raise RobotError(
                f"head joints {np.round(head, 4).tolist()} rad are outside the head ranges"
            )
        d = self.data
        d.qpos[self._head_qadr] = head
        d.qvel[self._head_dadr] = 0.0
        self._head_cmd = head.copy()
        d.ctrl[self._head_act] = head
        self._sync()
        self._retake_start()

    def look_at(self, point_m: object, *, teleport: bool = False) -> np.ndarray:
        """Point the head at ``point_m`` (base frame, metres); returns the (pan, tilt) used.

        With ``teleport=True`` the head is put there at once, otherwise it is
        commanded and the servos move it over the next ticks.
        """
        head = look_at_angles(self._kin, point_m)
        if teleport:
            self.set_head_joints(head)
        else:
            self.command_head(head)
        return head

    def reset(self, q0_rad: object | None = None, head0_rad: object | None = None) -> None:
        """Back to time 0: arm at ``q0_rad`` (default the initial posture), hand open,
        ball at the scene's start, chessboard hidden, recording cleared."""
        self._resetting = True
        mujoco.mj_resetData(self.model, self.data)
        self._plate_distance = self._scene.plate_distance_m if self._scene.plate_upright else None
        self._ticks = 0
        self._hand_closed = False
        self._ball.reset(self._scene.default_ball_position())
        self.hide_chessboard()
        self._recorder.clear()
        self.data.ctrl[self._finger_act] = 0.0
        q0 = self._kin.initial_posture_rad if q0_rad is None else q0_rad
        self.set_arm_joints(self._kin.clip_to_limits(np.asarray(q0, dtype=float)))
        if head0_rad is None and self._scene.plate_upright:
            head0 = look_at_angles(self._kin, self._scene.default_ball_position())
        elif head0_rad is None:
            c, _ = self._scene.plate_box()
            head0 = look_at_angles(self._kin, [c[0], c[1], self._scene.plate_top_z_m])
        else:
            head0 = self._kin.clip_head(np.asarray(head0_rad, dtype=float))
        self.set_head_joints(head0)
        self._resetting = False
        self._retake_start()

    # ------------------------------------------------------------ ball
    def place_ball_in_hand(self, offset_m: object | None = None) -> None:
        """Teleport the ball into the hand: jaws closed, held, centre on the hand site.

        The paper's way of finding where the cameras see an endpoint: put the
        ball in the hand at the end of a reach and look at it. No time passes.

        Parameters
        ----------
        offset_m
            Where the ball's centre sits relative to the hand site, in the hand
            frame (the forearm frame of :meth:`gpdmp.robot.hoap3.HOAP3.hand_frame`),
            metres; default (0, 0, 0): between the jaws. Another offset is a
            ball held on the outside of the hand (where the cameras see it when
            the palm hides the jaws); the hand frame times the offset is then
            the ball's place relative to the hand point.
        """
        off = np.zeros(3) if offset_m is None else as_vec(offset_m, 3, "ball offset in the hand")
        if np.linalg.norm(off) > 0.1:
            raise SimulationError(f"the ball offset in the hand must be within 10 cm, got {off}")
        d = self.data
        d.qpos[self._finger_qadr] = self._finger_travel
        d.qvel[self._finger_dadr] = 0.0
        self._hand_closed = True
        d.ctrl[self._finger_act] = self._finger_travel
        self._ball.hold(off.copy())
        self._sync()
        self._ball.rest_here()
        self._retake_start()

    # ------------------------------------------------------------ upright plate
    @property
    def plate_distance_m(self) -> float | None:
        """x of the targets on the upright plate's face now (None: parked or no upright plate)."""
        return self._plate_distance

    def plate_face_x_m(self) -> float | None:
        """x of the upright plate's face now (distance + standoff), or None without a plate."""
        return (
            None
            if self._plate_distance is None
            else self._scene.plate_face_x_m(self._plate_distance)
        )

    def set_plate(self, distance_m: float | None) -> None:
        """Move the upright plate so that its targets lie at x = ``distance_m`` (None: park it).

        The teacher moved the plate between four distances (0.09-0.18 m); its
        face is :attr:`SceneConfig.standoff_m` behind the targets. Needs
        ``SceneConfig(plate_upright=True)``. No time passes.
        """
        if self._plate_mocap is None:
            raise SimulationError(
                "set_plate needs the upright plate (SceneConfig(plate_upright=True))"
            )
        if distance_m is not None:
            distance_m = float(distance_m)
        _check_plate_distance(distance_m)
        yc, zc = self._scene.plate_center_yz_m
        face = self._scene.plate_face_x_m(distance_m) if distance_m is not None else None
        pos = [face, yc, zc] if face is not None else [0.2, yc, PLATE_PARKED_Z_M]
        self.data.mocap_pos[self._plate_mocap] = pos
        self._plate_distance = distance_m
        self._sync()
        self._retake_start()

    def render(
        self, camera: str = "view", width: int | None = None, height: int | None = None
    ) -> np.ndarray:
        """Render one camera (``"view"``, ``"left"`` or ``"right"``), (H, W, 3) uint8 RGB.

        The default size is the scene's ``view_size_px`` for the view camera and
        the eye cameras' resolution for the eyes.
        """
        if camera in ("left", "right"):
            cid = self._eye_ids[camera]
            dw, dh = self._kin.camera.width_px, self._kin.camera.height_px
        elif camera == "view":
            cid = self.model.camera("view").id
            dw, dh = self._scene.view_size_px
        else:
            raise SimulationError(f"camera must be 'view', 'left' or 'right', got {camera!r}")
        return self._render_camera(cid, int(width or dw), int(height or dh))

    # ------------------------------------------------------------ recording
    def _retake_start(self) -> None:
        """Before the first tick, the recording's start row shows the scene as it is now.

        The scene is set after :meth:`reset` (head, ball, plate); the first
        GIF frame must show it as set, not as it was at the reset.
        """
        if getattr(self, "_resetting", True) or self._ticks != 0:
            return
        self._recorder.clear()
        self._record()
