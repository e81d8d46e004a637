"""The HOAP-3 humanoid's kinematics: the right arm and the pan-tilt head with its two cameras.

The right arm (shoulder pitch, roll, yaw and elbow) and the pan-tilt head are
built from the modified (Craig) Denavit-Hartenberg table of the HOAP-3 manual
(Fujitsu 2006, Table 6.1-2), joint ranges from its Table 6.4-1. The base frame
is the waist joint: x forward, y left, z up. Units: metres and radians.

:class:`HOAP3` is batched: joint arrays of shape ``(..., 4)`` give results of
shape ``(..., 3)`` (positions), ``(..., 4, 4)`` (frames) or ``(..., 3, 4)``
(Jacobians). It implements the :class:`gpdmp.robot.arm.ArmModel` protocol (``name``,
``joint_names``, ``n_joints``, ``joint_limits_rad``, ``velocity_limits_rad_s``,
``initial_posture_rad``, ``description_hash`` and the kinematics methods), so
it can be used wherever any arm can, and the head protocol
:class:`gpdmp.robot.protocols.SinglePoseHeadKinematics`.

The robot protocols (:class:`Robot`, :class:`ActiveHead`, :class:`StereoCameras`,
:class:`KinematicRobot` and the joint-count helpers) live in
:mod:`gpdmp.robot.protocols`; they are re-exported here.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpdmp.errors import RobotError
from gpdmp.robot.protocols import (
    ActiveHead,
    HeadKinematics,
    KinematicRobot,
    Robot,
    SinglePoseHeadKinematics,
    StereoCameras,
    arm_joint_count,
    arm_limits_rad,
    head_joint_count,
)

__all__ = [
    "ARM_JOINT_NAMES",
    "HEAD_JOINT_NAMES",
    "HOAP3",
    "ActiveHead",
    "CameraSpec",
    "DHRow",
    "HOAP3Dimensions",
    "HeadKinematics",
    "JointLimits",
    "KinematicRobot",
    "Robot",
    "SinglePoseHeadKinematics",
    "StereoCameras",
    "arm_joint_count",
    "arm_limits_rad",
    "dh_transform",
    "head_joint_count",
]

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


def _dh_single(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    """One modified-DH transform (4, 4) in scalar maths: the same matrix as :func:`dh_transform`."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [ca * st, ca * ct, -sa, -sa * d],
            [sa * st, sa * ct, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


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
        posture (shape (4,)) a scalar path without the batched array machinery, for
        the skill's kinematic refinement in the control loop.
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
        # the cross products u x v by hand (np.cross is slow on single vectors)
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
        q = self._damped_least_squares(
            target, self.clip_to_limits(q), natural, (posture_gain, damping, tol_m), max_iterations
        )
        if strict:
            miss = np.linalg.norm(target - self.forward_kinematics(q), axis=-1)
            if np.any(miss > strict_tol_m):
                worst = float(np.max(miss))
                raise RobotError(
                    f"target out of reach: inverse kinematics misses by {worst * 1000:.1f} mm "
                    "within the joint ranges"
                )
        return q

    def _damped_least_squares(
        self,
        target: np.ndarray,
        q: np.ndarray,
        natural: np.ndarray,
        gains: tuple[float, float, float],
        max_iterations: int,
    ) -> np.ndarray:
        """The iteration of :meth:`inverse_kinematics` from ``q``; ``gains``: (posture gain, damping, tolerance)."""
        posture_gain, damping, tol_m = gains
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

    @functools.cached_property
    def _head_chains(self) -> dict[str, tuple[np.ndarray, DHRow, DHRow, np.ndarray]]:
        """Per eye: the fixed chest transform, the pan and tilt rows and the camera in the tilt frame."""
        chest, pan, tilt = self.head_dh
        chest_tf = _dh_single(chest.a_m, chest.alpha_rad, chest.d_m, chest.theta_offset_rad)
        chest_tf.flags.writeable = False
        chains = {}
        for eye in ("left", "right"):
            cam = self.camera_in_head(eye)
            cam.flags.writeable = False
            chains[eye] = (chest_tf, pan, tilt, cam)
        return chains

    def camera_pose_single(self, head_q: Any, eye: str = "right") -> np.ndarray:
        """Pose of one eye's camera (4, 4) for one head posture (pan, tilt) in radians, unchecked.

        The same transform as :meth:`camera_pose` (:attr:`head_dh` and
        :meth:`camera_in_head`), written out in scalar maths for one posture: what
        the reaching controller's head camera evaluates every control tick
        (:class:`gpdmp.robot.protocols.SinglePoseHeadKinematics`).
        """
        chain = self._head_chains.get(eye)
        if chain is None:
            raise RobotError(f"eye must be 'left' or 'right', got {eye!r}")
        chest, pan_row, tilt_row, cam = chain
        pan = _dh_single(
            pan_row.a_m,
            pan_row.alpha_rad,
            pan_row.d_m,
            pan_row.theta_offset_rad + pan_row.sign * float(head_q[0]),
        )
        tilt = _dh_single(
            tilt_row.a_m,
            tilt_row.alpha_rad,
            tilt_row.d_m,
            tilt_row.theta_offset_rad + tilt_row.sign * float(head_q[1]),
        )
        return chest @ pan @ tilt @ cam

    def camera_poses(self, head_q: object) -> tuple[np.ndarray, np.ndarray]:
        """Poses (left, right) of both cameras in the base frame, each (..., 4, 4)."""
        head = self.head_frame(head_q)
        return head @ self.camera_in_head("left"), head @ self.camera_in_head("right")

    def clip_head(self, head_q: object) -> np.ndarray:
        """Head angles clipped into their ranges."""
        head_q = self.check_head(head_q)
        lim = self.head_limits
        return np.clip(head_q, lim[:, 0], lim[:, 1])
