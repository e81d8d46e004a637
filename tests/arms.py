"""Test arms: a small pure-numpy arm from a modified (Craig) DH table.

:class:`DHArm` implements the arm protocol of ``gpdmp.robot.arm`` (name, joint names,
limits, batched forward kinematics and geometric Jacobian of a tip point, damped
least-squares inverse kinematics with limits and restarts, a description hash)
independently of gpdmp, so that the teacher and the evaluation can be tested on
arms other than the HOAP-3 before (and without) the MuJoCo loader:

* :func:`panda` -- the Franka Emika Panda from Franka's published modified-DH
  parameters and joint limits; the tip is the point between the fingertips;
* :func:`six_joint_arm` -- a generic 6-joint arm with UR5e-like dimensions
  (converted from the standard-DH table to modified DH), a 5 cm tool point.

:meth:`DHArm.perturbed` gives the "imperfect model" of an arm (joint offsets and
link lengths off by a seeded random amount), to measure a method that uses a
kinematic model with a model that does not score it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence

import numpy as np

from gpdmp.errors import RobotError

_DEG = np.pi / 180.0


def _rot_x_trans_x(alpha: float, a: float) -> np.ndarray:
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0, 0, a], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


class DHArm:
    """A serial arm of revolute joints from a modified (Craig) DH table.

    Joint ``i`` contributes ``RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i + offset_i)
    TransZ(d_i)``; ``tip`` (4, 4) is the fixed transform from the last joint frame
    to the tip point (only its position is used).

    Parameters
    ----------
    name
        The arm's name.
    a_m, d_m, alpha_rad
        One entry per joint (``a`` and ``alpha`` of the row of joint ``i``
        are ``a_{i-1}``, ``alpha_{i-1}``, as in Franka's table), metres / radians.
    limits_rad
        (n, 2) joint limits.
    initial_posture_rad
        (n,) the posture every demonstration starts from.
    tip
        (4, 4) last joint frame -> tip.
    velocity_limits_rad_s
        (n,) or None.
    offsets_rad
        (n,) constant joint offsets added to the angles (0 for the true arm).
    joint_names
        Default ``<name>_joint1`` ...
    """

    def __init__(
        self,
        name: str,
        a_m: Sequence[float],
        d_m: Sequence[float],
        alpha_rad: Sequence[float],
        limits_rad: Sequence[Sequence[float]],
        initial_posture_rad: Sequence[float],
        tip: np.ndarray,
        *,
        velocity_limits_rad_s: Sequence[float] | None = None,
        offsets_rad: Sequence[float] | None = None,
        joint_names: Sequence[str] | None = None,
    ) -> None:
        self.name = str(name)
        self.a_m = np.asarray(a_m, dtype=float)
        self.d_m = np.asarray(d_m, dtype=float)
        self.alpha_rad = np.asarray(alpha_rad, dtype=float)
        n = len(self.a_m)
        self.n_joints = n
        self.joint_limits_rad = np.asarray(limits_rad, dtype=float).reshape(n, 2)
        self.initial_posture_rad = np.asarray(initial_posture_rad, dtype=float).reshape(n)
        self.tip = np.asarray(tip, dtype=float).reshape(4, 4)
        self.velocity_limits_rad_s = (
            None
            if velocity_limits_rad_s is None
            else np.asarray(velocity_limits_rad_s, dtype=float).reshape(n)
        )
        self.offsets_rad = np.zeros(n) if offsets_rad is None else np.asarray(offsets_rad, float)
        self.joint_names = tuple(
            joint_names if joint_names is not None else [f"{name}_joint{i + 1}" for i in range(n)]
        )
        self._fixed = np.stack(
            [_rot_x_trans_x(al, a) for al, a in zip(self.alpha_rad, self.a_m, strict=True)]
        )

    # ------------------------------------------------------------------ protocol
    @property
    def joint_limits(self) -> np.ndarray:
        return self.joint_limits_rad

    @property
    def description_hash(self) -> str:
        desc = {
            "a": self.a_m.tolist(),
            "d": self.d_m.tolist(),
            "alpha": self.alpha_rad.tolist(),
            "offsets": self.offsets_rad.tolist(),
            "tip": self.tip.tolist(),
            "limits": self.joint_limits_rad.tolist(),
        }
        return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()

    def frames(self, q: object) -> np.ndarray:
        """Joint frames (..., n + 1, 4, 4): frame 1 ... n, then the tip frame."""
        q = np.asarray(q, dtype=float)
        th = q + self.offsets_rad
        c, s = np.cos(th), np.sin(th)
        batch = q.shape[:-1]
        m = np.zeros((*batch, self.n_joints, 4, 4))
        m[..., 0, 0] = c
        m[..., 0, 1] = -s
        m[..., 1, 0] = s
        m[..., 1, 1] = c
        m[..., 2, 2] = 1.0
        m[..., 2, 3] = self.d_m
        m[..., 3, 3] = 1.0
        local = self._fixed @ m  # (..., n, 4, 4)
        out = np.empty((*batch, self.n_joints + 1, 4, 4))
        t = local[..., 0, :, :]
        out[..., 0, :, :] = t
        for i in range(1, self.n_joints):
            t = t @ local[..., i, :, :]
            out[..., i, :, :] = t
        out[..., -1, :, :] = t @ self.tip
        return out

    def forward_kinematics(self, q: object) -> np.ndarray:
        """Tip positions (..., 3), metres."""
        return self.frames(q)[..., -1, :3, 3]

    def jacobian(self, q: object) -> np.ndarray:
        """Geometric positional Jacobian (..., 3, n): column i = z_i x (tip - o_i)."""
        f = self.frames(q)
        tip = f[..., -1, :3, 3]
        z = f[..., :-1, :3, 2]
        o = f[..., :-1, :3, 3]
        cols = np.cross(z, tip[..., None, :] - o)  # (..., n, 3)
        return np.swapaxes(cols, -1, -2)

    def forward_kinematics_and_jacobian(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """Both at once (one pass over the chain)."""
        f = self.frames(q)
        tip = f[..., -1, :3, 3]
        cols = np.cross(f[..., :-1, :3, 2], tip[..., None, :] - f[..., :-1, :3, 3])
        return tip, np.swapaxes(cols, -1, -2)

    def clip_to_limits(self, q: object) -> np.ndarray:
        lim = self.joint_limits_rad
        return np.clip(np.asarray(q, dtype=float), lim[:, 0], lim[:, 1])

    def within_limits(self, q: object, tol_rad: float = 1e-9) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        lim = self.joint_limits_rad
        return np.all((q >= lim[:, 0] - tol_rad) & (q <= lim[:, 1] + tol_rad), axis=-1)

    def check_joints(self, q: object) -> np.ndarray:
        arr = np.asarray(q, dtype=float)
        if arr.shape[-1:] != (self.n_joints,):
            raise RobotError(
                f"{self.name} joint angles must have shape (..., {self.n_joints}), got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise RobotError(f"{self.name} joint angles contain NaN or inf")
        if not np.all(self.within_limits(arr)):
            raise RobotError(f"{self.name} joint angles outside the joint limits")
        return arr

    def inverse_kinematics(
        self,
        target_m: object,
        q0: object | None = None,
        *,
        tol_m: float = 1e-6,
        restarts: int = 16,
        iterations: int = 200,
        seed: int = 0,
    ) -> np.ndarray:
        """Joint angles (n,) within the limits putting the tip at ``target_m`` (3,).

        Damped least squares (steps limited to 0.2 rad, clipped into the limits)
        from ``q0`` (default the initial posture) and ``restarts`` seeded random
        postures at once; the reaching solution nearest ``q0`` wins.

        Raises
        ------
        RobotError
            No start reaches the target within ``tol_m``.
        """
        t = np.asarray(target_m, dtype=float).reshape(3)
        start = self.initial_posture_rad if q0 is None else np.asarray(q0, dtype=float)
        rng = np.random.default_rng(seed)
        lim = self.joint_limits_rad
        starts = np.concatenate(
            [start[None], rng.uniform(lim[:, 0], lim[:, 1], (restarts, self.n_joints))]
        )
        q = starts.copy()
        eye3 = np.eye(3)
        for _ in range(iterations):
            err = t - self.forward_kinematics(q)
            jac = self.jacobian(q)
            jt = np.swapaxes(jac, -1, -2)
            step = (jt @ np.linalg.solve(jac @ jt + 1e-6 * eye3, err[..., None]))[..., 0]
            size = np.linalg.norm(step, axis=-1, keepdims=True)
            step = step * np.minimum(1.0, 0.2 / np.maximum(size, 1e-12))
            q = self.clip_to_limits(q + step)
        miss = np.linalg.norm(t - self.forward_kinematics(q), axis=-1)
        ok = miss < tol_m
        if not np.any(ok):
            raise RobotError(
                f"{self.name}: target {t.round(4).tolist()} m is not reachable within the "
                f"joint limits (nearest {miss.min() * 1000:.1f} mm)"
            )
        cost = np.where(ok, np.sum((q - start) ** 2, axis=-1), np.inf)
        return q[int(np.argmin(cost))]

    # ------------------------------------------------------------------ tests' helpers
    def perturbed(
        self, seed: int, joint_offset_std_rad: float = 1.0 * _DEG, length_std_m: float = 0.002
    ) -> DHArm:
        """The same arm with seeded errors: an imperfect kinematic model of it.

        Every joint gets an offset ``N(0, joint_offset_std_rad)``; every non-zero
        link length (``a``, ``d`` and the tip's offset) is off by
        ``N(0, length_std_m)``.
        """
        rng = np.random.default_rng(seed)
        n = self.n_joints
        a = self.a_m + np.where(self.a_m != 0, rng.normal(0, length_std_m, n), 0.0)
        d = self.d_m + np.where(self.d_m != 0, rng.normal(0, length_std_m, n), 0.0)
        tip = self.tip.copy()
        nz = tip[:3, 3] != 0
        tip[:3, 3] += np.where(nz, rng.normal(0, length_std_m, 3), 0.0)
        return DHArm(
            self.name + "_model",
            a,
            d,
            self.alpha_rad,
            self.joint_limits_rad,
            self.initial_posture_rad,
            tip,
            velocity_limits_rad_s=self.velocity_limits_rad_s,
            offsets_rad=self.offsets_rad + rng.normal(0, joint_offset_std_rad, n),
            joint_names=self.joint_names,
        )


def _trans_z(d: float) -> np.ndarray:
    m = np.eye(4)
    m[2, 3] = d
    return m


def _rot_z(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


def panda() -> DHArm:
    """The Franka Emika Panda (Franka's published modified-DH table and limits).

    Tip: the flange (0.107 m along joint 7's z), the hand frame rotated -pi/4
    about z, the point between the fingertips 0.1034 m further along z.
    """
    h = np.pi / 2
    tip = _trans_z(0.107) @ _rot_z(-np.pi / 4) @ _trans_z(0.1034)
    return DHArm(
        "panda",
        a_m=[0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088],
        d_m=[0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0],
        alpha_rad=[0.0, -h, h, h, -h, h, h],
        limits_rad=[
            [-2.8973, 2.8973],
            [-1.7628, 1.7628],
            [-2.8973, 2.8973],
            [-3.0718, -0.0698],
            [-2.8973, 2.8973],
            [-0.0175, 3.7525],
            [-2.8973, 2.8973],
        ],
        initial_posture_rad=[0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4],
        tip=tip,
        velocity_limits_rad_s=[2.175] * 4 + [2.61] * 3,
    )


def six_joint_arm() -> DHArm:
    """A generic 6-joint arm with UR5e-like dimensions, in modified DH.

    The UR5e's standard-DH table (d1 0.1625, a2 -0.425, a3 -0.3922, d4 0.1333,
    d5 0.0997, d6 0.0996; alpha pi/2, 0, 0, pi/2, -pi/2, 0) regrouped into
    modified DH (row i takes a_{i-1}, alpha_{i-1} of the standard table), with a
    5 cm tool point beyond the flange and joint ranges of +-170 deg (the elbow
    +-160 deg).
    """
    h = np.pi / 2
    lim = 170 * _DEG
    return DHArm(
        "six",
        a_m=[0.0, 0.0, -0.425, -0.3922, 0.0, 0.0],
        d_m=[0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996],
        alpha_rad=[0.0, h, 0.0, 0.0, h, -h],
        limits_rad=[[-lim, lim], [-lim, lim], [-160 * _DEG, 160 * _DEG]] + [[-lim, lim]] * 3,
        initial_posture_rad=[0.0, -1.9, 1.9, -1.57, -1.57, 0.0],
        tip=_trans_z(0.05),
        velocity_limits_rad_s=[3.14] * 6,
    )
