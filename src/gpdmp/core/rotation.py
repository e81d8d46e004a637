"""Rotations done right: SO(3) for orientation contexts, IK and comparisons.

Conventions
-----------
* Rotation matrices ``R`` are (..., 3, 3), proper (``det R = +1``), mapping a
  vector in the rotated (tool) frame to the base frame.
* Quaternions are (..., 4) in the order **(w, x, y, z)**, unit norm and
  *sign-canonical*: ``q`` and ``-q`` are the same rotation; :func:`canonical`
  picks the one with ``w > 0`` (ties broken by the first non-zero of x, y, z),
  so equal rotations give equal arrays.
* Rotation vectors (axis-angle) are (..., 3): axis times angle, angle in
  [0, pi] radians (:func:`log`, :func:`exp`).
* Yaw is the rotation about the base's vertical (+z) axis, radians, wrapped into
  [-pi, pi) (:func:`wrap_angle`); differences of yaws are always wrapped
  (:func:`yaw_difference`), so 179 deg and -179 deg are 2 deg apart.

Distances are geodesic: :func:`geodesic_distance` is the angle of ``R_a^T R_b``
(radians, in [0, pi]), symmetric and independent of the quaternion sign.

Regression-friendly representations (a GP needs a continuous vector):

* :class:`TangentChart` -- the log map at a reference rotation (the mean of the
  demonstrations, :func:`mean_rotation`): ``v = log(R_ref^T R)``, 3 numbers,
  exact for rotations within pi of the reference, inverse ``R_ref exp(v)``;
* :func:`to_6d` / :func:`from_6d` -- the first two columns of ``R`` (Zhou et al.
  2019, continuous everywhere), projected back by Gram-Schmidt;
* :func:`yaw_to_cs` / :func:`cs_to_yaw` -- a yaw as (cos, sin) (no jump at
  +-pi).

All functions accept batches and return float arrays; bad input (wrong shape,
non-finite numbers, a zero quaternion, a matrix that is not a rotation) raises
:class:`gpdmp.errors.RotationError`.

Examples
--------
>>> import numpy as np
>>> R = from_yaw(np.deg2rad(179.0))
>>> S = from_yaw(np.deg2rad(-179.0))
>>> round(float(np.rad2deg(geodesic_distance(R, S))), 6)
2.0
>>> q = to_quaternion(R)
>>> bool(np.allclose(to_matrix(-q), R))
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpdmp.errors import GpdmpError

__all__ = [
    "TOP_GRASP_ZERO",
    "RotationError",
    "TangentChart",
    "canonical",
    "check_rotation",
    "cs_to_yaw",
    "exp",
    "from_6d",
    "from_axis_angle",
    "from_yaw",
    "geodesic_distance",
    "log",
    "mean_rotation",
    "quaternion_distance",
    "to_6d",
    "to_matrix",
    "to_quaternion",
    "top_grasp",
    "top_grasp_yaw",
    "wrap_angle",
    "yaw_difference",
    "yaw_of",
    "yaw_to_cs",
]

#: Largest deviation of ``R^T R`` from I (and of ``det R`` from 1) accepted as a rotation.
ROTATION_TOLERANCE = 1e-6


class RotationError(GpdmpError):
    """A rotation, quaternion or angle that is not what was asked (shape, NaN, not SO(3))."""


# ----------------------------------------------------------------------------- checks
def _finite(a: object, what: str, last: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise RotationError(f"{what} must be numbers: {exc}") from None
    if arr.shape[arr.ndim - len(last) :] != last or arr.ndim < len(last):
        raise RotationError(
            f"{what} must have shape (..., {', '.join(map(str, last))}), got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise RotationError(f"{what} contains NaN or inf")
    return arr


def check_rotation(R: object, tol: float = ROTATION_TOLERANCE) -> np.ndarray:
    """``R`` as a float array (..., 3, 3) of proper rotations, else :class:`RotationError`.

    A rotation has ``R^T R = I`` and ``det R = 1`` within ``tol``.
    """
    arr = _finite(R, "a rotation matrix", (3, 3))
    ortho = np.abs(np.swapaxes(arr, -1, -2) @ arr - np.eye(3)).max(initial=0.0)
    det = np.linalg.det(arr) if arr.size else np.ones(0)
    if ortho > 10 * tol or np.any(np.abs(det - 1.0) > 10 * tol):
        raise RotationError(
            f"not a rotation matrix: |R^T R - I| = {ortho:.2e}, det = "
            f"{np.atleast_1d(det).ravel()[:3].round(6).tolist()} (need orthonormal, det +1)"
        )
    return arr


def wrap_angle(angle_rad: object) -> np.ndarray:
    """Angles wrapped into [-pi, pi), radians (``pi`` maps to ``-pi``)."""
    a = np.asarray(angle_rad, dtype=float)
    if not np.all(np.isfinite(a)):
        raise RotationError("angle contains NaN or inf")
    return (a + np.pi) % (2 * np.pi) - np.pi


def yaw_difference(a_rad: object, b_rad: object) -> np.ndarray:
    """``a - b`` wrapped into [-pi, pi), radians: the shortest signed turn from b to a."""
    return wrap_angle(np.asarray(a_rad, dtype=float) - np.asarray(b_rad, dtype=float))


def yaw_to_cs(yaw_rad: object) -> np.ndarray:
    """A yaw as (cos, sin), (..., 2): continuous at +-pi (for regression)."""
    y = np.asarray(yaw_rad, dtype=float)
    if not np.all(np.isfinite(y)):
        raise RotationError("yaw contains NaN or inf")
    return np.stack([np.cos(y), np.sin(y)], axis=-1)


def cs_to_yaw(cs: object) -> np.ndarray:
    """The yaw (radians, [-pi, pi)) of (cos, sin) pairs (..., 2), normalized first.

    Raises
    ------
    RotationError
        A pair of (near) zero length: it has no direction.
    """
    c = _finite(cs, "a (cos, sin) pair", (2,))
    norm = np.linalg.norm(c, axis=-1)
    if np.any(norm < 1e-9):
        raise RotationError("a (cos, sin) pair of zero length has no yaw")
    return wrap_angle(np.arctan2(c[..., 1], c[..., 0]))


# ----------------------------------------------------------------------------- quaternions
def canonical(q: object) -> np.ndarray:
    """Unit quaternions (..., 4) (w, x, y, z) with the sign fixed: w > 0, else the first
    non-zero of x, y, z positive. ``q`` and ``-q`` give the same array.

    Raises
    ------
    RotationError
        Wrong shape, non-finite, or a (near) zero quaternion.
    """
    a = _finite(q, "a quaternion (w, x, y, z)", (4,))
    norm = np.linalg.norm(a, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise RotationError("a zero quaternion is not a rotation")
    a = a / norm
    eps = 1e-12
    sign = np.ones(a.shape[:-1])
    decided = np.zeros(a.shape[:-1], dtype=bool)
    for k in range(4):
        comp = a[..., k]
        here = ~decided & (np.abs(comp) > eps)
        sign = np.where(here & (comp < 0), -1.0, sign)
        decided |= here
    return a * sign[..., None]


def to_matrix(q: object) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) (w, x, y, z; normalized first)."""
    w, x, y, z = np.moveaxis(canonical(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def to_quaternion(R: object) -> np.ndarray:
    """Sign-canonical unit quaternions (..., 4) (w, x, y, z) of rotations (..., 3, 3).

    Shepperd's method (the largest of the four squared components first):
    accurate for every rotation, near pi too.
    """
    m = check_rotation(R)
    tr = np.trace(m, axis1=-2, axis2=-1)
    d = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], axis=-1)
    k = np.argmax(d, axis=-1)
    q = np.empty((*m.shape[:-2], 4))
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    m01, m02, m10 = m[..., 0, 1], m[..., 0, 2], m[..., 1, 0]
    m12, m20, m21 = m[..., 1, 2], m[..., 2, 0], m[..., 2, 1]
    cands = []
    s = 2.0 * np.sqrt(np.maximum(1.0 + tr, 1e-300))
    cands.append(np.stack([0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s], -1))
    s = 2.0 * np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 1e-300))
    cands.append(np.stack([(m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s], -1))
    s = 2.0 * np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 1e-300))
    cands.append(np.stack([(m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s], -1))
    s = 2.0 * np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 1e-300))
    cands.append(np.stack([(m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s], -1))
    for j in range(4):
        q = np.where((k == j)[..., None], cands[j], q)
    return canonical(q)


def quaternion_distance(qa: object, qb: object) -> np.ndarray:
    """Geodesic angle (radians, [0, pi]) between the rotations of quaternions (..., 4).

    ``2 acos(|<qa, qb>|)``: the sign of either quaternion does not matter.
    """
    a, b = canonical(qa), canonical(qb)
    # acos is ill-conditioned near 1: 4 atan2(|a - b|, |a + b|) with b on a's side
    sgn = np.where(np.sum(a * b, axis=-1) < 0, -1.0, 1.0)[..., None]
    diff = np.linalg.norm(a - sgn * b, axis=-1)
    summ = np.linalg.norm(a + sgn * b, axis=-1)
    return 4.0 * np.arctan2(diff, summ)


# ----------------------------------------------------------------------------- log / exp
def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = np.moveaxis(v, -1, 0)
    o = np.zeros_like(x)
    return np.stack(
        [np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2
    )


def exp(rotvec: object) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) (axis x angle, radians).

    Rodrigues' formula with Taylor series near zero.
    """
    v = _finite(rotvec, "a rotation vector", (3,))
    th = np.linalg.norm(v, axis=-1)[..., None, None]
    small = th < 1e-6
    th_safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(th_safe) / th_safe)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(th_safe)) / th_safe**2)
    K = _skew(v)
    return np.eye(3) + a * K + b * (K @ K)


def from_axis_angle(axis: object, angle_rad: object) -> np.ndarray:
    """Rotations (..., 3, 3) by ``angle_rad`` about ``axis`` (..., 3) (normalized first)."""
    ax = _finite(axis, "an axis", (3,))
    n = np.linalg.norm(ax, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise RotationError("a zero axis has no direction")
    ang = np.asarray(angle_rad, dtype=float)
    if not np.all(np.isfinite(ang)):
        raise RotationError("angle contains NaN or inf")
    return exp(ax / n * ang[..., None])


def log(R: object) -> np.ndarray:
    """Rotation vectors (..., 3) (axis x angle, angle in [0, pi]) of rotations (..., 3, 3).

    Through the quaternion (``2 atan2(|v|, w) v / |v|`` with ``w >= 0``): accurate near
    0 and near pi, where the matrix formula loses the axis. At exactly pi the axis
    sign is the canonical quaternion's (both signs are the same rotation).
    """
    q = to_quaternion(R)
    w = np.maximum(q[..., 0], 0.0)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-12
    scale = np.where(small, 2.0 / np.maximum(w, 1e-300), angle / np.where(small, 1.0, s))
    return v * scale[..., None]


def geodesic_distance(Ra: object, Rb: object) -> np.ndarray:
    """The angle of the rotation taking ``Ra`` to ``Rb`` (radians, [0, pi]), (...).

    ``|log(Ra^T Rb)|``: symmetric, zero only for equal rotations, accurate near 0
    (unlike ``acos((tr - 1) / 2)``).
    """
    a, b = check_rotation(Ra), check_rotation(Rb)
    return np.linalg.norm(log(np.swapaxes(a, -1, -2) @ b), axis=-1)


# ----------------------------------------------------------------------------- yaw, top grasps
def from_yaw(yaw_rad: object) -> np.ndarray:
    """Rotations (..., 3, 3) about the base's vertical (+z) by ``yaw_rad``."""
    y = np.asarray(yaw_rad, dtype=float)
    if not np.all(np.isfinite(y)):
        raise RotationError("yaw contains NaN or inf")
    c, s = np.cos(y), np.sin(y)
    o, i = np.zeros_like(y), np.ones_like(y)
    return np.stack(
        [np.stack([c, -s, o], -1), np.stack([s, c, o], -1), np.stack([o, o, i], -1)], -2
    )


#: A top grasp at yaw 0: the tool's z axis points down (-z of the base), its x axis
#: along the base's +x (so the tool's y axis is the base's -y).
TOP_GRASP_ZERO = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
TOP_GRASP_ZERO.setflags(write=False)


def top_grasp(yaw_rad: object) -> np.ndarray:
    """The tool frame (..., 3, 3) of a top grasp at ``yaw_rad``: tool z straight down,
    tool x at angle ``yaw_rad`` from the base's +x about the vertical.

    ``from_yaw(yaw) @ TOP_GRASP_ZERO``.
    """
    return from_yaw(yaw_rad) @ TOP_GRASP_ZERO


def yaw_of(R: object) -> np.ndarray:
    """The yaw (radians, [-pi, pi)) of the tool's x axis about the vertical, (...).

    ``atan2(R[1, 0], R[0, 0])``: the heading of the tool x axis projected on the
    horizontal plane. For a top grasp this inverts :func:`top_grasp`. Undefined
    (an error) when the tool x axis is vertical.
    """
    m = check_rotation(R)
    c, s = m[..., 0, 0], m[..., 1, 0]
    if np.any(np.hypot(c, s) < 1e-9):
        raise RotationError("the tool x axis is vertical: its yaw is undefined")
    return wrap_angle(np.arctan2(s, c))


def top_grasp_yaw(R: object) -> tuple[np.ndarray, np.ndarray]:
    """The yaw of a (near) top grasp and how far it is from one.

    Returns
    -------
    (yaw_rad (...), tilt_rad (...)) -- ``yaw_of(R)`` and the angle between the
    tool z axis and the straight-down direction (0 for an exact top grasp).
    """
    m = check_rotation(R)
    tilt = np.arccos(np.clip(-m[..., 2, 2], -1.0, 1.0))
    return yaw_of(m), tilt


# ----------------------------------------------------------------------------- means, 6-D
def mean_rotation(
    R: object, weights: object | None = None, *, iterations: int = 50, tol_rad: float = 1e-12
) -> np.ndarray:
    """The Karcher (geodesic L2) mean of rotations (N, 3, 3), started at the chordal mean.

    The chordal mean is the rotation nearest ``sum w_i R_i`` (Frobenius; by SVD);
    then Gauss-Newton steps ``M <- M exp(mean_i w_i log(M^T R_i))`` until the step is
    below ``tol_rad``. For rotations within pi/2 of each other the mean is unique.

    Raises
    ------
    RotationError
        No rotation, bad weights, or a set whose chordal mean is undefined
        (e.g. rotations spread evenly over all of SO(3)).
    """
    m = check_rotation(R).reshape(-1, 3, 3)
    if len(m) == 0:
        raise RotationError("the mean of no rotation is undefined")
    if weights is None:
        w = np.full(len(m), 1.0 / len(m))
    else:
        w = np.asarray(weights, dtype=float).reshape(-1)
        if w.shape != (len(m),) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise RotationError(f"weights must be {len(m)} non-negative numbers, not all zero")
        w = w / w.sum()
    u, sv, vt = np.linalg.svd(np.einsum("n,nij->ij", w, m))
    if sv[1] < 1e-9:
        raise RotationError("the rotations are spread too evenly: their mean is undefined")
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    mean = u @ d @ vt
    for _ in range(int(iterations)):
        step = np.einsum("n,ni->i", w, log(mean.T[None] @ m))
        mean = mean @ exp(step)
        if float(np.linalg.norm(step)) < tol_rad:
            break
    return mean


def to_6d(R: object) -> np.ndarray:
    """The continuous 6-D representation (..., 6): the first two columns of ``R``."""
    m = check_rotation(R)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def from_6d(v: object) -> np.ndarray:
    """Rotations (..., 3, 3) from 6-D vectors (..., 6), by Gram-Schmidt (any regressed
    vector maps to the nearest-in-spirit rotation; exact inverse of :func:`to_6d`).

    Raises
    ------
    RotationError
        Columns of (near) zero length or (near) parallel.
    """
    a = _finite(v, "a 6-D rotation", (6,))
    a1, a2 = a[..., :3], a[..., 3:]
    n1 = np.linalg.norm(a1, axis=-1, keepdims=True)
    if np.any(n1 < 1e-9):
        raise RotationError("a 6-D rotation with a zero first column")
    b1 = a1 / n1
    u2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    n2 = np.linalg.norm(u2, axis=-1, keepdims=True)
    if np.any(n2 < 1e-9):
        raise RotationError("a 6-D rotation with parallel columns")
    b2 = u2 / n2
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


@dataclass(frozen=True)
class TangentChart:
    """The log map at a reference rotation: a 3-vector per rotation, for regression.

    ``v = log(reference^T R)`` (radians; the rotation from the reference, in the
    reference's frame), ``R = reference exp(v)``. Exact and smooth for rotations
    less than pi from the reference; build it at the demonstrations' mean
    (:meth:`fit`) so their spread is far from that cut. Projecting a regressed
    vector back (:meth:`to_rotation`) always gives a rotation.

    Attributes
    ----------
    reference
        (3, 3) the chart's centre.
    """

    reference: np.ndarray

    def __post_init__(self) -> None:
        ref = check_rotation(self.reference)
        if ref.shape != (3, 3):
            raise RotationError(f"a chart's reference is one rotation (3, 3), got {ref.shape}")
        ref = ref.copy()
        ref.setflags(write=False)
        object.__setattr__(self, "reference", ref)

    @classmethod
    def fit(cls, R: object, weights: object | None = None) -> TangentChart:
        """The chart at the Karcher mean of rotations (N, 3, 3)."""
        return cls(mean_rotation(R, weights))

    def to_vector(self, R: object) -> np.ndarray:
        """Tangent coordinates (..., 3), radians."""
        return log(self.reference.T @ check_rotation(R))

    def to_rotation(self, v: object) -> np.ndarray:
        """Rotations (..., 3, 3) of tangent coordinates (..., 3)."""
        return self.reference @ exp(v)

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-ready: the reference as a quaternion (w, x, y, z)."""
        return {"reference_quat_wxyz": to_quaternion(self.reference).tolist()}

    @classmethod
    def from_dict(cls, d: object) -> TangentChart:
        """From :meth:`to_dict`; a bad quaternion is a :class:`RotationError`."""
        if not isinstance(d, dict) or "reference_quat_wxyz" not in d:
            raise RotationError("a tangent chart needs 'reference_quat_wxyz'")
        q = _finite(d["reference_quat_wxyz"], "reference_quat_wxyz", (4,))
        if q.shape != (4,):
            raise RotationError("reference_quat_wxyz must be 4 numbers")
        return cls(to_matrix(q))
