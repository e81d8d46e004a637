"""The HOAP-3 humanoid's kinematics and the robot protocols (:class:`Robot`, :class:`ActiveHead`,
:class:`StereoCameras`).

The right arm (shoulder pitch, roll, yaw and elbow) and the pan-tilt head are
built from the modified (Craig) Denavit-Hartenberg table of the HOAP-3 manual
(Fujitsu 2006, Table 6.1-2), joint ranges from its Table 6.4-1. The base frame
is the waist joint: x forward, y left, z up. Units: metres and radians.

:class:`HOAP3` is batched: joint arrays of shape ``(..., 4)`` give results of
shape ``(..., 3)`` (positions), ``(..., 4, 4)`` (frames) or ``(..., 3, 4)``
(Jacobians). It implements the :class:`gpdmp.robot.arm.ArmModel` protocol (``name``,
``joint_names``, ``n_joints``, ``joint_limits_rad``, ``velocity_limits_rad_s``,
``initial_posture_rad``, ``description_hash`` and the kinematics methods), so
it can be used wherever any arm can.

Bring your own robot
--------------------
The reaching controller (:class:`gpdmp.reach.controller.ReachController`) talks to three
separate, runtime-checkable protocols; implement the ones your robot has:

* :class:`Robot` (required), the arm: ``kinematics`` (any
  :class:`gpdmp.robot.arm.ArmModel`), ``control_rate_hz``, ``time_s``, ``read_arm()``
  -> (n,), ``command_arm(q (n,))``, ``set_hand(closed)``, ``wait_tick()``. These
  work on one posture at a time (not batched). The kinematics must give
  ``joint_names`` (n names), ``n_joints``, ``joint_limits_rad`` (n, 2),
  ``velocity_limits_rad_s`` ((n,) or None: the guard's default 6 rad/s),
  ``initial_posture_rad`` (n,), ``description_hash``, ``check_joints``,
  ``within_limits``, ``clip_to_limits``, ``inverse_kinematics(target_m, q0)``,
  and *batched* ``forward_kinematics(q (..., n)) -> (..., 3)``,
  ``jacobian(q) -> (..., 3, n)`` and ``forward_kinematics_and_jacobian`` (the
  skill's refinement and the log call them on many postures at once).
* :class:`ActiveHead` (optional), a moving head with the cameras: ``read_head()``
  -> (h,), ``command_head(head (h,))``; the kinematics then gives
  ``head_limits`` (h, 2) and ``camera_pose(head_q, eye)`` (4, 4) (base <-
  camera, OpenCV axes), and optionally ``camera`` (a :class:`CameraSpec`, for the
  field of view). **No head**: leave ``head_limits`` out of the kinematics and
  either omit the head methods or return an empty ``(0,)`` reading and accept an
  empty command (:class:`KinematicRobot` and :class:`gpdmp.sim.MujocoArmRobot`
  do the latter). The controller then skips SEARCH and SERVO.
* :class:`StereoCameras` (optional): ``grab_images()`` -> (left, right) RGB
  images, for the vision estimators (head cameras or a fixed pair).

:class:`KinematicRobot` implements them without physics for any arm
(commands are reached exactly at the next tick); the MuJoCo implementations
live in :mod:`gpdmp.sim`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gpdmp.errors import RobotError

ARM_JOINT_NAMES: tuple[str, ...] = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow")
HEAD_JOINT_NAMES: tuple[str, ...] = ("head_pan", "head_tilt")

_DEG = np.pi / 180.0


@dataclass(frozen=True)
class DHRow:
    """One row of a modified (Craig) DH table: ``T = RotX(alpha) TransX(a) RotZ(theta) TransZ(d)``.

    Attributes
    ----------
    a_m, alpha_rad, d_m, theta_offset_rad
        The row's constants; ``theta = q + theta_offset_rad`` for a joint row,
        ``theta = theta_offset_rad`` for a fixed one.
    joint
        Name of the joint that drives the row, or ``None`` for a fixed frame.
    sign
        +1 or -1: ``theta = sign * q + theta_offset_rad`` (the head tilt uses -1
        so that a negative tilt looks down, as in the public HOAP-3 URDF).
    """

    a_m: float
    alpha_rad: float
    d_m: float
    theta_offset_rad: float = 0.0
    joint: str | None = None
    sign: float = 1.0


@dataclass(frozen=True)
class HOAP3Dimensions:
    """Link lengths of the HOAP-3 (manual Table 6.1-2) and the eye placement (URDF), metres."""

    body_link1_m: float = 0.125  # waist joint up to shoulder height
    body_link2_m: float = 0.035  # chest lies this far behind the waist joint
    arm_link1_m: float = 0.111  # chest centre to shoulder, sideways
    arm_link2_m: float = 0.111  # upper arm
    arm_link3_m: float = 0.171  # forearm, elbow to hand end
    head_link1_m: float = 0.103  # chest up to the head pan axis
    head_link2_m: float = 0.015  # forward offset of the tilt axis
    eye_forward_m: float = 0.05  # eyes in front of the tilt axis
    eye_down_m: float = 0.004  # eyes below the tilt axis
    eye_half_baseline_m: float = 0.03  # each eye this far to the side (6 cm baseline)


@dataclass(frozen=True)
class CameraSpec:
    """The true (simulated) eye cameras: an ideal pinhole, no distortion.

    No intrinsics of the HOAP-3's USB cameras are published; these are the
    simulator's documented choice: 320 x 240 pixels, 45 degrees vertical field
    of view (about 58 degrees horizontal), square pixels, principal point at the
    image centre.
    """

    width_px: int = 320
    height_px: int = 240
    fovy_deg: float = 45.0

    @property
    def focal_px(self) -> float:
        """Focal length in pixels (fx = fy)."""
        return 0.5 * self.height_px / float(np.tan(0.5 * self.fovy_deg * _DEG))

    @property
    def fovx_deg(self) -> float:
        """Horizontal field of view, degrees."""
        return 2.0 * float(np.arctan(0.5 * self.width_px / self.focal_px)) / _DEG

    def camera_matrix(self) -> np.ndarray:
        """The 3 x 3 intrinsic matrix A of paper eq. 18 (pixels); pixel centres at integers."""
        f = self.focal_px
        return np.array(
            [
                [f, 0.0, (self.width_px - 1) / 2.0],
                [0.0, f, (self.height_px - 1) / 2.0],
                [0.0, 0.0, 1.0],
            ]
        )

    def project(self, points_cam_m: Any) -> tuple[np.ndarray, np.ndarray]:
        """Ideal pinhole projection (paper eq. 18, no distortion) of camera-frame points.

        Parameters
        ----------
        points_cam_m
            (..., 3) metres in the camera frame (x right, y down, z along the
            optical axis).

        Returns
        -------
        pixels : numpy.ndarray
            (..., 2) pixel coordinates (u, v), pixel centres at integers.
        depth_m : numpy.ndarray
            (...,) the z coordinate, metres. Points at or behind the camera
            (z <= 1e-9 m) are projected as if at z = 1e-9 m: check the depth.
        """
        p = np.asarray(points_cam_m, dtype=float)
        if p.ndim < 1 or p.shape[-1] != 3:
            raise RobotError(f"camera-frame points must have shape (..., 3), got {p.shape}")
        a = self.camera_matrix()
        depth = p[..., 2]
        safe = np.where(depth > 1e-9, depth, 1e-9)
        u = a[0, 0] * p[..., 0] / safe + a[0, 2]
        v = a[1, 1] * p[..., 1] / safe + a[1, 2]
        return np.stack([u, v], axis=-1), depth


def _deg(lo: float, hi: float) -> tuple[float, float]:
    return (lo * _DEG, hi * _DEG)


@dataclass(frozen=True)
class JointLimits:
    """Joint ranges in radians (manual Table 6.4-1, right side)."""

    arm_rad: tuple[tuple[float, float], ...] = (
        _deg(-91, 151),  # shoulder pitch
        _deg(-96, 1),  # shoulder roll
        _deg(-91, 91),  # shoulder yaw
        _deg(-115, 1),  # elbow
    )
    head_rad: tuple[tuple[float, float], ...] = (
        _deg(-60, 60),  # pan, positive looks left
        _deg(-45, 15),  # tilt, negative looks down
    )


def dh_transform(a: np.ndarray, alpha: np.ndarray, d: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Batched modified-DH transform ``RotX(alpha) TransX(a) RotZ(theta) TransZ(d)``.

    All arguments broadcast together; the result has shape ``(..., 4, 4)``.
    """
    a, alpha, d, theta = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (a, alpha, d, theta))
    )
    ca, sa = np.cos(alpha), np.sin(alpha)
    ct, st = np.cos(theta), np.sin(theta)
    out = np.zeros((*a.shape, 4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -st
    out[..., 0, 3] = a
    out[..., 1, 0] = ca * st
    out[..., 1, 1] = ca * ct
    out[..., 1, 2] = -sa
    out[..., 1, 3] = -sa * d
    out[..., 2, 0] = sa * st
    out[..., 2, 1] = sa * ct
    out[..., 2, 2] = ca
    out[..., 2, 3] = ca * d
    out[..., 3, 3] = 1.0
    return out


def _chain(rows: tuple[DHRow, ...], q: np.ndarray, joint_order: tuple[str, ...]) -> np.ndarray:
    """Frames after each row of ``rows`` for joint values ``q`` (..., n_joints): (..., len(rows), 4, 4)."""
    lead = q.shape[:-1]
    frames = np.empty((*lead, len(rows), 4, 4))
    current = np.broadcast_to(np.eye(4), (*lead, 4, 4))
    for k, row in enumerate(rows):
        theta = np.full(lead, row.theta_offset_rad)
        if row.joint is not None:
            theta = theta + row.sign * q[..., joint_order.index(row.joint)]
        current = current @ dh_transform(row.a_m, row.alpha_rad, row.d_m, theta)
        frames[..., k, :, :] = current
    return frames


def _as_joints(q: object, n: int, what: str) -> np.ndarray:
    arr = np.asarray(q, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise RobotError(f"{what} must have shape (..., {n}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise RobotError(f"{what} contains NaN or inf")
    return arr


@functools.lru_cache(maxsize=16)
def _arm_rows(
    robot: HOAP3,
) -> tuple[np.ndarray, tuple[tuple[float, float, float, float, float, int, float], ...]]:
    """The arm's DH chain as numbers: the product of the leading fixed rows (4, 4), then
    each later row as (cos alpha, sin alpha, a, d, theta offset, joint index or -1, sign)."""
    dh = robot.arm_dh
    k = 0
    while k < len(dh) and dh[k].joint is None:
        k += 1
    base = np.eye(4)
    for r in dh[:k]:
        base = base @ dh_transform(r.a_m, r.alpha_rad, r.d_m, r.theta_offset_rad)
    base.flags.writeable = False
    rows = tuple(
        (
            math.cos(r.alpha_rad),
            math.sin(r.alpha_rad),
            float(r.a_m),
            float(r.d_m),
            float(r.theta_offset_rad),
            -1 if r.joint is None else ARM_JOINT_NAMES.index(r.joint),
            float(r.sign),
        )
        for r in dh[k:]
    )
    return base, rows


@dataclass(frozen=True)
class HOAP3:
    """Kinematic model of the HOAP-3's right arm and pan-tilt head.

    Parameters
    ----------
    dimensions
        Link lengths and eye placement in metres (defaults: the manual's).
    limits
        Joint ranges in radians (defaults: the manual's).
    natural_posture_rad
        The posture that inverse kinematics prefers for the arm's redundant
        degree of freedom (shoulder pitch, roll, yaw, elbow in radians).
    camera
        The eye cameras' true intrinsics (both eyes alike).
    initial_posture_rad
        The common start of every reach: the arm hanging beside the body with
        the elbow slightly bent.

    Examples
    --------
    >>> robot = HOAP3()
    >>> robot.forward_kinematics([0.0, 0.0, 0.0, 0.0]).round(3)
    array([ 0.247, -0.111,  0.125])
    """

    dimensions: HOAP3Dimensions = field(default_factory=HOAP3Dimensions)
    limits: JointLimits = field(default_factory=JointLimits)
    camera: CameraSpec = field(default_factory=CameraSpec)
    natural_posture_rad: tuple[float, ...] = (0.35, -0.35, 0.0, -1.2)
    initial_posture_rad: tuple[float, ...] = (1.3, -0.15, 0.0, -0.5)

    # ------------------------------------------------------------------ ArmModel protocol
    #: The arm's short name (:class:`gpdmp.robot.arm.ArmModel`).
    name = "hoap3"
    #: Number of arm joints (:class:`gpdmp.robot.arm.ArmModel`).
    n_joints = 4
    #: The HOAP-3 documentation gives no joint speed limits (the guard's defaults apply).
    velocity_limits_rad_s = None

    @property
    def joint_limits_rad(self) -> np.ndarray:
        """Arm joint ranges, shape (4, 2): (min, max) in radians (same as :attr:`joint_limits`)."""
        return np.array(self.limits.arm_rad)

    @functools.cached_property
    def description_hash(self) -> str:
        """sha256 (hex) of the arm's kinematic description (DH rows, hand offset, limits).

        The same value as :attr:`gpdmp.robot.arm.HOAP3Arm.description_hash` for the same model.
        """
        from dataclasses import asdict

        from gpdmp.robot.common import description_hash

        return description_hash(
            {
                "format": "gpdmp-arm-kinematics/1",
                "model": "hoap3-modified-dh",
                "joint_names": list(self.joint_names),
                "arm_dh": [asdict(row) for row in self.arm_dh],
                "hand_offset": self.hand_offset_m,
                "joint_limits": self.joint_limits_rad,
                "velocity_limits": None,
            }
        )

    # ------------------------------------------------------------------ tables
    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the four arm joints, in the order of every joint array."""
        return ARM_JOINT_NAMES

    @property
    def head_joint_names(self) -> tuple[str, ...]:
        """Names of the two head joints (pan, tilt)."""
        return HEAD_JOINT_NAMES

    @property
    def joint_limits(self) -> np.ndarray:
        """Arm joint ranges, shape (4, 2): (min, max) in radians (alias of :attr:`joint_limits_rad`)."""
        return np.array(self.limits.arm_rad)

    @property
    def head_limits(self) -> np.ndarray:
        """Head joint ranges, shape (2, 2): (min, max) in radians for pan and tilt."""
        return np.array(self.limits.head_rad)

    @property
    def chest_row(self) -> DHRow:
        """The fixed chest frame, from the waist."""
        d = self.dimensions
        return DHRow(-d.body_link2_m, 0.0, d.body_link1_m)

    @property
    def arm_dh(self) -> tuple[DHRow, ...]:
        """DH rows of the right arm from the base: chest, shoulder mount, pitch, roll, yaw, elbow."""
        d = self.dimensions
        half = np.pi / 2
        return (
            self.chest_row,
            DHRow(0.0, -half, -d.arm_link1_m),
            DHRow(0.0, 0.0, 0.0, 0.0, "shoulder_pitch"),
            DHRow(0.0, half, 0.0, half, "shoulder_roll"),
            DHRow(0.0, half, d.arm_link2_m, half, "shoulder_yaw"),
            DHRow(0.0, half, 0.0, 0.0, "elbow"),
        )

    @property
    def hand_offset_m(self) -> np.ndarray:
        """The hand end in the elbow's frame: ARM_LINK3 along +y."""
        return np.array([0.0, self.dimensions.arm_link3_m, 0.0])

    @property
    def head_dh(self) -> tuple[DHRow, ...]:
        """DH rows of the head from the base: chest, pan, tilt (negative tilt looks down)."""
        d = self.dimensions
        return (
            self.chest_row,
            DHRow(0.0, 0.0, d.head_link1_m, 0.0, "head_pan"),
            DHRow(d.head_link2_m, -np.pi / 2, 0.0, 0.0, "head_tilt", sign=-1.0),
        )

    # ------------------------------------------------------------------ arm
    def check_joints(self, q: object) -> np.ndarray:
        """Validate arm joint values (radians, shape (..., 4)) and return them as an array."""
        return _as_joints(q, 4, "arm joint angles q")

    def link_frames(self, q: object) -> np.ndarray:
        """Frames after each arm DH row (see :attr:`arm_dh`), shape (..., 6, 4, 4)."""
        q = self.check_joints(q)
        return _chain(self.arm_dh, q, ARM_JOINT_NAMES)

    def hand_frame(self, q: object) -> np.ndarray:
        """Pose of the hand end in the base frame, shape (..., 4, 4) (orientation of the forearm frame)."""
        frames = self.link_frames(q)
        hand = frames[..., -1, :, :].copy()
        hand[..., :3, 3] += hand[..., :3, :3] @ self.hand_offset_m
        return hand

    def forward_kinematics(self, q: object) -> np.ndarray:
        """Hand position in the base frame, metres, shape (..., 3), for arm angles ``q`` (..., 4) in radians."""
        return self.hand_frame(q)[..., :3, 3]

    def jacobian(self, q: object) -> np.ndarray:
        """Positional Jacobian d(hand)/dq, shape (..., 3, 4), metres per radian."""
        frames = self.link_frames(q)
        hand = frames[..., -1, :3, 3] + frames[..., -1, :3, :3] @ self.hand_offset_m
        cols = []
        for k in range(2, 6):  # the four joint rows rotate about their own z axes
            axis = frames[..., k, :3, 2]
            origin = frames[..., k, :3, 3]
            cols.append(np.cross(axis, hand - origin))
        return np.stack(cols, axis=-1)

    def forward_kinematics_and_jacobian(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """Hand position (..., 3) metres and positional Jacobian (..., 3, 4) m/rad together.

        The same values as :meth:`forward_kinematics` and :meth:`jacobian`; for one
        posture (shape (4,)) a lean scalar path (a few tens of microseconds instead
        of hundreds), for the skill's kinematic refinement in the control loop.
        """
        qa = np.asarray(q, dtype=float)
        if qa.shape != (4,) or not np.all(np.isfinite(qa)):
            return self.forward_kinematics(q), self.jacobian(q)
        values = qa.tolist()
        base, rows = _arm_rows(self)
        frame = base
        axes, origins = [], []
        for ca, sa, a, d, offset, joint, sign in rows:
            theta = offset if joint < 0 else offset + sign * values[joint]
            ct, st = math.cos(theta), math.sin(theta)
            frame = frame @ np.array(
                [
                    [ct, -st, 0.0, a],
                    [ca * st, ca * ct, -sa, -sa * d],
                    [sa * st, sa * ct, ca, ca * d],
                    [0.0, 0.0, 0.0, 1.0],
                ]
            )
            if joint >= 0:
                axes.append(frame[:3, 2])
                origins.append(frame[:3, 3])
        hand = frame[:3, 3] + frame[:3, :3] @ np.array([0.0, self.dimensions.arm_link3_m, 0.0])
        u = np.array(axes)
        v = hand - np.array(origins)
        # the cross products u x v by hand (np.cross costs tens of microseconds)
        jac = (u[:, [1, 2, 0]] * v[:, [2, 0, 1]] - u[:, [2, 0, 1]] * v[:, [1, 2, 0]]).T
        return hand, jac

    def within_limits(self, q: object, tol_rad: float = 1e-9) -> np.ndarray:
        """Whether each posture ``q`` (..., 4) is inside the arm's ranges."""
        q = self.check_joints(q)
        lim = self.joint_limits
        return np.all((q >= lim[:, 0] - tol_rad) & (q <= lim[:, 1] + tol_rad), axis=-1)

    def clip_to_limits(self, q: object) -> np.ndarray:
        """``q`` with every joint clipped into its range."""
        q = self.check_joints(q)
        lim = self.joint_limits
        return np.clip(q, lim[:, 0], lim[:, 1])

    def inverse_kinematics(
        self,
        position_m: object,
        q_start: object | None = None,
        *,
        posture_rad: object | None = None,
        posture_gain: float = 0.1,
        damping: float = 1e-3,
        tol_m: float = 1e-6,
        max_iterations: int = 300,
        strict: bool = True,
        strict_tol_m: float = 1e-3,
    ) -> np.ndarray:
        """Joint angles that put the hand at ``position_m``, within the joint ranges.

        Damped least squares, ``dq = J^T (J J^T + damping^2 I)^-1 e + (I - J^+ J) k (q_n - q)``,
        where the null-space term pulls the redundant degree of freedom towards
        :attr:`natural_posture_rad`; every step is clipped into the ranges. The
        iteration is deterministic (same input, same answer).

        Parameters
        ----------
        position_m
            Target hand position(s) in the base frame, metres, shape (..., 3).
        q_start
            Initial guess (..., 4) in radians; default the preferred posture.
        posture_rad
            Preferred posture(s) for the redundant degree of freedom, (4,) or
            (..., 4) in radians; default :attr:`natural_posture_rad`.
        posture_gain
            Gain of the null-space pull towards the natural posture.
        damping
            Damping of the least-squares step (metres).
        tol_m
            Position tolerance in metres.
        max_iterations
            Iteration cap.
        strict
            If True, raise :class:`RobotError` when some target is not reached
            by more than ``strict_tol_m`` (it is outside the arm's reach or ranges).
        strict_tol_m
            The miss, in metres, above which ``strict`` raises (default 1 mm).

        Returns
        -------
        numpy.ndarray
            Joint angles (..., 4) in radians.
        """
        target = np.asarray(position_m, dtype=float)
        if target.ndim == 0 or target.shape[-1] != 3:
            raise RobotError(f"target position must have shape (..., 3), got {target.shape}")
        if not np.all(np.isfinite(target)):
            raise RobotError("target position contains NaN or inf")
        lead = target.shape[:-1]
        if posture_rad is None:
            natural = np.asarray(self.natural_posture_rad)
        else:
            natural = np.broadcast_to(self.check_joints(posture_rad), (*lead, 4))
        if q_start is None:
            q = np.broadcast_to(natural, (*lead, 4)).copy()
        else:
            q = np.broadcast_to(self.check_joints(q_start), (*lead, 4)).copy()
        q = self.clip_to_limits(q)
        lim = self.joint_limits
        eye3 = np.eye(3)
        eye4 = np.eye(4)
        for _ in range(max_iterations):
            err = target - self.forward_kinematics(q)
            if np.all(np.linalg.norm(err, axis=-1) < tol_m):
                break
            jac = self.jacobian(q)
            jjt = jac @ np.swapaxes(jac, -1, -2) + damping**2 * eye3
            pinv = np.swapaxes(jac, -1, -2) @ np.linalg.inv(jjt)
            step = (pinv @ err[..., None])[..., 0]
            null = eye4 - pinv @ jac
            step = step + (null @ (posture_gain * (natural - q))[..., None])[..., 0]
            q = np.clip(q + step, lim[:, 0], lim[:, 1])
        if strict:
            miss = np.linalg.norm(target - self.forward_kinematics(q), axis=-1)
            if np.any(miss > strict_tol_m):
                worst = float(np.max(miss))
                raise RobotError(
                    f"target out of reach: inverse kinematics misses by {worst * 1000:.1f} mm "
                    "within the joint ranges"
                )
        return q

    # ------------------------------------------------------------------ head
    def check_head(self, head_q: object) -> np.ndarray:
        """Validate head joint values (pan, tilt in radians, shape (..., 2))."""
        return _as_joints(head_q, 2, "head joint angles (pan, tilt)")

    def head_frame(self, head_q: object) -> np.ndarray:
        """Pose of the tilt frame in the base frame, shape (..., 4, 4).

        At zero pan and tilt its x axis points forward, y down and z left.
        """
        head_q = self.check_head(head_q)
        return _chain(self.head_dh, head_q, HEAD_JOINT_NAMES)[..., -1, :, :]

    def camera_in_head(self, eye: str) -> np.ndarray:
        """Pose of one eye's camera in the tilt frame, (4, 4), OpenCV axes.

        The camera frame follows OpenCV: x right in the image, y down, z along
        the optical axis (forward). ``eye`` is ``"left"`` or ``"right"``.
        """
        if eye not in ("left", "right"):
            raise RobotError(f"eye must be 'left' or 'right', got {eye!r}")
        d = self.dimensions
        side = d.eye_half_baseline_m if eye == "left" else -d.eye_half_baseline_m
        pose = np.eye(4)
        # columns: camera x (right) = -z_tilt, camera y (down) = y_tilt, camera z = x_tilt
        pose[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
        pose[:3, 3] = (d.eye_forward_m, d.eye_down_m, side)
        return pose

    def camera_pose(self, head_q: object, eye: str = "right") -> np.ndarray:
        """Pose of one eye's camera in the base frame (base <- camera), shape (..., 4, 4)."""
        return self.head_frame(head_q) @ self.camera_in_head(eye)

    def camera_poses(self, head_q: object) -> tuple[np.ndarray, np.ndarray]:
        """Poses (left, right) of both cameras in the base frame, each (..., 4, 4)."""
        head = self.head_frame(head_q)
        return head @ self.camera_in_head("left"), head @ self.camera_in_head("right")

    def clip_head(self, head_q: object) -> np.ndarray:
        """Head angles clipped into their ranges."""
        head_q = self.check_head(head_q)
        lim = self.head_limits
        return np.clip(head_q, lim[:, 0], lim[:, 1])


@runtime_checkable
class Robot(Protocol):
    """The arm part of a robot: what the reaching controller needs; implement it for yours.

    The controller runs one loop iteration per control tick: it reads the arm,
    commands the arm (and the head, when there is one), then calls
    :meth:`wait_tick`, which returns when the next tick starts (a real robot
    sleeps until its deadline; a simulator advances its physics by one tick).
    Units: radians (metres for slide joints) and seconds. Every method works on
    one posture (shape ``(n,)``); nothing here is batched.
    """

    @property
    def kinematics(self) -> Any:
        """The arm's kinematic model: any :class:`gpdmp.robot.arm.ArmModel` (e.g. :class:`HOAP3`)."""
        ...

    @property
    def control_rate_hz(self) -> float:
        """The fixed control rate (the HOAP-3 runs at 120 Hz)."""
        ...

    @property
    def time_s(self) -> float:
        """Time since the robot was started, seconds (one control period per tick)."""
        ...

    def read_arm(self) -> np.ndarray:
        """Measured arm joint angles (n,), radians."""
        ...

    def command_arm(self, q_rad: np.ndarray) -> None:
        """Command arm joint positions (n,), radians, to be reached at the next tick."""
        ...

    def set_hand(self, closed: bool) -> None:
        """Close (True) or open (False) the hand."""
        ...

    def wait_tick(self) -> None:
        """Block until the next control tick (simulators advance time here)."""
        ...


@runtime_checkable
class ActiveHead(Protocol):
    """A moving head carrying the cameras (the HOAP-3's pan-tilt head).

    Its joint ranges come from the kinematics (``kinematics.head_limits``, (h, 2)
    radians) and its camera poses from ``kinematics.camera_pose(head_q, eye)``.
    A robot without a head either lacks these methods or returns an empty
    reading: ``read_head()`` of shape ``(0,)`` and ``command_head`` accepting only
    an empty array (the convention of :class:`KinematicRobot` and
    :class:`gpdmp.sim.MujocoArmRobot`).
    """

    def read_head(self) -> np.ndarray:
        """Measured head joint angles (h,), radians (h = 0: no head)."""
        ...

    def command_head(self, head_rad: np.ndarray) -> None:
        """Command head joint angles (h,), radians."""
        ...


@runtime_checkable
class StereoCameras(Protocol):
    """A stereo camera pair (on a head, or fixed in the world)."""

    def grab_images(self) -> tuple[np.ndarray, np.ndarray]:
        """The current left and right camera images, each (H, W, 3) uint8 RGB."""
        ...


def head_joint_count(kinematics: Any) -> int:
    """Number of head joints of a kinematic model: rows of ``head_limits`` (0 when it has none)."""
    lim = getattr(kinematics, "head_limits", None)
    if lim is None:
        return 0
    arr = np.asarray(lim, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise RobotError(f"kinematics.head_limits must have shape (h, 2), got {arr.shape}")
    return int(arr.shape[0])


def arm_joint_count(kinematics: Any) -> int:
    """Number of arm joints of a kinematic model (``n_joints``, else the rows of its limits)."""
    n = getattr(kinematics, "n_joints", None)
    if n is not None:
        return int(n)
    lim = getattr(kinematics, "joint_limits_rad", None)
    if lim is None:
        lim = kinematics.joint_limits
    return int(np.asarray(lim).shape[0])


def arm_limits_rad(kinematics: Any) -> np.ndarray:
    """The arm's (n, 2) joint ranges: ``joint_limits_rad``, else ``joint_limits`` (older models)."""
    lim = getattr(kinematics, "joint_limits_rad", None)
    if lim is None:
        lim = kinematics.joint_limits
    return np.asarray(lim, dtype=float)


class KinematicRobot:
    """A robot without physics: commanded positions are reached at the next tick.

    Works for any arm (any :class:`gpdmp.robot.arm.ArmModel`, n joints). It has a head
    only when the kinematics describes one (``head_limits`` and ``camera_pose``,
    as :class:`HOAP3` does); otherwise :meth:`read_head` returns an empty array
    ``(0,)`` and :meth:`command_head` accepts only an empty array. It has no
    cameras unless ``render`` is given: a callable ``render(robot) -> (left, right)``.
    Useful to test controllers, and as a template for real robots.

    Parameters
    ----------
    kinematics
        The kinematic model (default :class:`HOAP3`): any ``ArmModel``.
    control_rate_hz
        The control rate; :meth:`wait_tick` advances time by one period.
    q0_rad
        Initial arm posture (n,) (default the model's ``initial_posture_rad``),
        clipped into the joint ranges.
    render
        Optional ``render(robot) -> (left, right)`` images for :meth:`grab_images`.

    Raises
    ------
    RobotError
        A bad control rate, or an initial posture of the wrong shape or not finite.
    """

    def __init__(
        self,
        kinematics: Any | None = None,
        control_rate_hz: float = 120.0,
        q0_rad: np.ndarray | None = None,
        render: object | None = None,
    ) -> None:
        if not (np.isfinite(control_rate_hz) and control_rate_hz > 0):
            raise RobotError(f"control_rate_hz must be positive, got {control_rate_hz}")
        self._kin = kinematics if kinematics is not None else HOAP3()
        self._rate = float(control_rate_hz)
        self._n = arm_joint_count(self._kin)
        q0 = self._kin.initial_posture_rad if q0_rad is None else q0_rad
        q0 = self._kin.check_joints(np.asarray(q0, dtype=float))
        if q0.shape != (self._n,):
            raise RobotError(f"q0_rad must have shape ({self._n},), got {q0.shape}")
        self._q = np.array(self._kin.clip_to_limits(q0), dtype=float)
        self._q_cmd = self._q.copy()
        self._h = head_joint_count(self._kin) if hasattr(self._kin, "camera_pose") else 0
        self._head = np.zeros(self._h)
        self._head_cmd = np.zeros(self._h)
        self._ticks = 0
        self._render = render
        self.hand_closed = False

    @property
    def kinematics(self) -> Any:
        return self._kin

    @property
    def control_rate_hz(self) -> float:
        return self._rate

    @property
    def time_s(self) -> float:
        return self._ticks / self._rate

    @property
    def n_joints(self) -> int:
        """Number of arm joints."""
        return self._n

    @property
    def has_head(self) -> bool:
        """Whether the robot has a moving head (the kinematics describes one)."""
        return self._h > 0

    def read_arm(self) -> np.ndarray:
        return self._q.copy()

    def command_arm(self, q_rad: np.ndarray) -> None:
        q = self._kin.check_joints(q_rad)
        if q.shape != (self._n,):
            raise RobotError(f"arm command must have shape ({self._n},), got {q.shape}")
        self._q_cmd = np.array(self._kin.clip_to_limits(q), dtype=float)

    def read_head(self) -> np.ndarray:
        return self._head.copy()

    def command_head(self, pan_tilt_rad: np.ndarray) -> None:
        if self._h == 0:
            head = np.asarray(pan_tilt_rad, dtype=float)
            if head.size != 0:
                raise RobotError(
                    f"this robot has no head: head command must be empty, got shape {head.shape}"
                )
            return
        head = np.asarray(pan_tilt_rad, dtype=float)
        if head.shape != (self._h,):
            raise RobotError(f"head command must have shape ({self._h},), got {head.shape}")
        if not np.all(np.isfinite(head)):
            raise RobotError("head joint angles contain NaN or inf")
        lim = np.asarray(self._kin.head_limits, dtype=float)
        self._head_cmd = np.clip(head, lim[:, 0], lim[:, 1])

    def set_hand(self, closed: bool) -> None:
        self.hand_closed = bool(closed)

    def grab_images(self) -> tuple[np.ndarray, np.ndarray]:
        if self._render is None:
            raise RobotError("this KinematicRobot has no cameras (pass render=...)")
        return self._render(self)  # type: ignore[operator]

    def wait_tick(self) -> None:
        self._q = self._q_cmd.copy()
        self._head = self._head_cmd.copy()
        self._ticks += 1
