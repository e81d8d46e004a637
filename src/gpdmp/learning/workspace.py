"""The learned workspace: a region that encloses every learned endpoint.

The paper describes the operating range of the right hand "analytically with
four ellipsoids and two planes so that the surface area includes all of the
endpoints of learned trajectories" (Sec. IV, Fig. 4). :class:`Workspace` is that
region, fitted automatically from the endpoints:

1. the endpoints are split into ``n_ellipsoids`` clusters by k-means (seeded,
   deterministic; with the paper's layout the clusters are the plate distances);
2. each cluster gets the ellipsoid of its (regularised) covariance, scaled so that
   every point of the cluster lies inside, then enlarged by ``margin_m`` on every
   semi-axis;
3. the union of the ellipsoids is cut by two parallel planes perpendicular to the
   thinnest direction of the point cloud (its last principal axis; or a normal the
   caller gives, e.g. ``(0, 0, 1)`` for a floor and a ceiling), placed ``margin_m``
   beyond the extreme endpoints.

Every endpoint used for the fit is inside by construction. The signed distance
(metres, negative inside) is exact for the planes and, for an ellipsoid, the
*radial* distance: the distance from the point to the ellipsoid surface along the
ray from the ellipsoid's centre. It has the sign of the true distance, equals it
on a sphere and along the principal axes, and overestimates the true distance of
an outside point by at most the ellipsoid's axis ratio. The region's distance is
``max(min_k d_ellipsoid_k, d_plane_1, d_plane_2)`` and :meth:`Workspace.contains`
is exactly ``signed_distance <= 0``, so both always agree.

Examples
--------
>>> import numpy as np
>>> from gpdmp.learning.workspace import Workspace
>>> rng = np.random.default_rng(0)
>>> pts = rng.uniform([0.1, -0.2, 0.0], [0.3, 0.1, 0.1], size=(60, 3))
>>> ws = Workspace.fit(pts)
>>> bool(ws.contains(pts).all()), bool(ws.contains([1.0, 1.0, 1.0]))
(True, False)
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp._io import atomic_write_text, load_json
from gpdmp.errors import SkillError

__all__ = [
    "DEFAULT_YAW_MARGIN_RAD",
    "MAX_CENTER_M",
    "MAX_RADIUS_M",
    "WORKSPACE_FORMAT_VERSION",
    "ContextRange",
    "Workspace",
    "WorkspaceOptions",
    "kmeans",
]

#: Version of the JSON layout written by :meth:`Workspace.save`.
WORKSPACE_FORMAT_VERSION = 1
#: Largest ellipsoid semi-axis, metres: an arm's workspace is well below this, and a
#: radius of 1e6 m (a damaged or edited file) would put every target inside.
MAX_RADIUS_M = 10.0
#: Largest distance of an ellipsoid centre or a bounding plane from the origin, metres.
MAX_CENTER_M = 100.0
#: Tolerance of the orthonormality of the rotations (a scaled "rotation" would
#: shrink or grow the region as a large radius does).
_ORTHO_TOL = 1e-6
_MAGIC = "gpdmp-workspace"


# ----------------------------------------------------------------------------- maths
def kmeans(
    points: np.ndarray, k: int, *, seed: int = 0, restarts: int = 8, iterations: int = 100
) -> np.ndarray:
    """Deterministic k-means (k-means++ seeding, Lloyd iterations, best of ``restarts``).

    Parameters
    ----------
    points
        Points of shape (n, d).
    k
        Number of clusters (clipped to the number of distinct points).
    seed
        Seed of the k-means++ initialisation.
    restarts, iterations
        Number of seeded restarts and Lloyd iterations per restart.

    Returns
    -------
    numpy.ndarray
        Cluster label of every point, shape (n,), values ``0 .. k'-1`` with every
        label used (empty clusters are dropped).
    """
    pts = np.asarray(points, dtype=float)
    n = pts.shape[0]
    k = int(min(k, len(np.unique(pts, axis=0))))
    if k <= 1:
        return np.zeros(n, dtype=int)
    rng = np.random.default_rng(seed)
    best_labels: np.ndarray | None = None
    best_inertia = np.inf
    for _ in range(restarts):
        centers = np.empty((k, pts.shape[1]))
        centers[0] = pts[rng.integers(n)]
        d2 = np.sum((pts - centers[0]) ** 2, axis=1)
        for j in range(1, k):
            total = d2.sum()
            idx = rng.choice(n, p=d2 / total) if total > 0 else rng.integers(n)
            centers[j] = pts[idx]
            d2 = np.minimum(d2, np.sum((pts - centers[j]) ** 2, axis=1))
        labels = np.full(n, -1)
        for _ in range(iterations):
            dist = np.sum((pts[:, None, :] - centers[None]) ** 2, axis=2)
            new = np.argmin(dist, axis=1)
            if np.array_equal(new, labels):
                break
            labels = new
            for j in range(k):
                members = pts[labels == j]
                if len(members):
                    centers[j] = members.mean(axis=0)
        inertia = float(np.sum((pts - centers[labels]) ** 2))
        if inertia < best_inertia - 1e-15:
            best_inertia, best_labels = inertia, labels
    assert best_labels is not None
    _, relabelled = np.unique(best_labels, return_inverse=True)
    return relabelled.reshape(-1)


def _bridge(
    pts: np.ndarray,
    centers: np.ndarray,
    rotations: np.ndarray,
    radii: np.ndarray,
    bridge_m: float | None,
) -> None:
    """Scale ellipsoids (``radii`` in place) so that midpoints of close pairs are covered."""
    n = len(pts)
    if n < 2 or bridge_m == 0:
        return
    dist = np.sqrt(np.sum((pts[:, None, :] - pts[None, :, :]) ** 2, axis=2))
    if bridge_m is None:
        off = dist + np.diag(np.full(n, np.inf))
        nearest = off.min(axis=1)
        nearest = nearest[nearest > 0]
        if not len(nearest):
            return
        bridge_m = 1.5 * float(np.median(nearest))
    i, j = np.nonzero(np.triu((dist > 0) & (dist <= bridge_m), 1))
    if not len(i):
        return
    mids = 0.5 * (pts[i] + pts[j])

    def rho(points: np.ndarray) -> np.ndarray:
        local = np.einsum("kji,mkj->mki", rotations, points[:, None, :] - centers[None])
        return np.sqrt(np.sum((local / radii[None]) ** 2, axis=2))  # (m, K)

    r = rho(mids)
    for _ in range(len(mids)):
        best = r.min(axis=1)
        missing = np.nonzero(best > 1.0)[0]
        if not len(missing):
            return
        m = missing[0]
        k = int(np.argmin(r[m]))
        radii[k] *= r[m, k] * (1 + 1e-9)
        r = rho(mids)


def _check_points(points: Any, what: str = "points") -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise SkillError(f"{what} must have shape (..., 3) in metres, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SkillError(f"{what} contain NaN or inf")
    return arr


def _all_numbers(value: Any, depth: int = 0) -> bool:
    """Whether ``value`` is (nested lists of) real numbers, not bools or strings."""
    if isinstance(value, list):
        return depth < 4 and all(_all_numbers(v, depth + 1) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


# ----------------------------------------------------------------------------- region
@dataclass(frozen=True, eq=False)
class Workspace:
    """Union of ellipsoids intersected with half-spaces (paper Fig. 4).

    A point ``x`` is inside when it is inside at least one ellipsoid
    ``|diag(1/radii_k) R_k^T (x - c_k)| <= 1`` and on the inner side of every
    plane ``n_j . x <= b_j``.

    Parameters
    ----------
    centers_m
        Ellipsoid centres, shape (K, 3), metres.
    rotations
        Ellipsoid principal axes as the columns of rotation matrices, shape (K, 3, 3).
    radii_m
        Ellipsoid semi-axes along those columns, shape (K, 3), metres (> 0).
    plane_normals
        Unit outward normals of the bounding planes, shape (P, 3) (P may be 0).
    plane_offsets_m
        Plane offsets ``b_j`` (metres), shape (P,): inside is ``n_j . x <= b_j``.
    settings
        The fitting settings (for :meth:`refit`); informative only.
    """

    centers_m: np.ndarray
    rotations: np.ndarray
    radii_m: np.ndarray
    plane_normals: np.ndarray
    plane_offsets_m: np.ndarray
    settings: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        c = np.array(self.centers_m, dtype=float, ndmin=2)
        r = np.array(self.rotations, dtype=float, ndmin=3)
        a = np.array(self.radii_m, dtype=float, ndmin=2)
        n = np.array(self.plane_normals, dtype=float).reshape(-1, 3)
        b = np.array(self.plane_offsets_m, dtype=float).reshape(-1)
        k = c.shape[0]
        if c.shape != (k, 3) or k < 1:
            raise SkillError(f"workspace centers must have shape (K, 3), K >= 1, got {c.shape}")
        if r.shape != (k, 3, 3):
            raise SkillError(f"workspace rotations must have shape ({k}, 3, 3), got {r.shape}")
        if a.shape != (k, 3):
            raise SkillError(f"workspace radii must have shape ({k}, 3), got {a.shape}")
        if n.shape[0] != b.shape[0]:
            raise SkillError("workspace needs one offset per plane normal")
        for name, arr in (
            ("centers", c),
            ("rotations", r),
            ("radii", a),
            ("planes", n),
            ("offsets", b),
        ):
            if not np.all(np.isfinite(arr)):
                raise SkillError(f"workspace {name} contain NaN or inf")
        if np.any(a <= 0):
            raise SkillError("workspace radii must be positive (metres)")
        if np.any(a > MAX_RADIUS_M):
            raise SkillError(
                f"workspace radius {float(a.max()):.3g} m is above the plausible "
                f"{MAX_RADIUS_M:g} m (gpdmp.learning.workspace.MAX_RADIUS_M): a damaged file or wrong units"
            )
        if np.any(np.abs(c) > MAX_CENTER_M) or np.any(np.abs(b) > MAX_CENTER_M):
            raise SkillError(
                f"workspace centres and plane offsets must lie within {MAX_CENTER_M:g} m of the "
                "origin (gpdmp.learning.workspace.MAX_CENTER_M)"
            )
        if np.any(np.abs(np.swapaxes(r, 1, 2) @ r - np.eye(3)) > _ORTHO_TOL):
            raise SkillError("workspace rotations must be orthonormal matrices")
        norms = np.linalg.norm(n, axis=1)
        if np.any(norms < 1e-12):
            raise SkillError("workspace plane normals must be non-zero")
        n = n / norms[:, None]
        for name, arr in (
            ("centers_m", c),
            ("rotations", r),
            ("radii_m", a),
            ("plane_normals", n),
            ("plane_offsets_m", b),
        ):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "settings", dict(self.settings))
        # whitening maps stacked: z = M x - o, shape (3K,), so one matvec tests all ellipsoids
        whiten = np.swapaxes(r, 1, 2) / a[:, :, None]  # (K, 3, 3): diag(1/a) R^T
        object.__setattr__(self, "_m", whiten.reshape(3 * k, 3).copy())
        object.__setattr__(self, "_o", np.einsum("kij,kj->ki", whiten, c).reshape(3 * k))
        # fast single-point path: ellipsoid rows then plane rows in one matvec
        object.__setattr__(self, "_m_all", np.vstack([self._m, n]))
        object.__setattr__(self, "_o_all", np.concatenate([self._o, b]))
        object.__setattr__(self, "_sum", np.kron(np.eye(k), np.ones((3, 1))))
        object.__setattr__(self, "_k3", 3 * k)

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(
        cls, points: Any, *, options: WorkspaceOptions | None = None, **keywords: Any
    ) -> Workspace:
        """Fit the region to endpoints (paper Fig. 4: four ellipsoids and two planes).

        Parameters
        ----------
        points
            The learned endpoints, shape (n, 3), metres, n >= 1.
        options
            The keywords below as one :class:`WorkspaceOptions` (not together with them).
        Other Parameters
        ----------------
        n_ellipsoids : int
            Number of ellipsoids K (k-means clusters); at most the number of
            distinct points.
        margin_m : float
            Added to every semi-axis, and the planes' distance beyond the extreme
            points, metres (>= 0).
        regularization_m : float
            Standard deviation added in every direction of a cluster's covariance
            (metres, > 0), so that flat clusters (points on a plate) still get a
            thickness and single points a sphere.
        plane_normal : array_like (3,) or None
            Normal of the two bounding planes; default the thinnest principal
            direction of the points.
        n_planes : int
            2 (both sides, as the paper), 0 (ellipsoids only).
        seed : int
            Seed of the k-means initialisation (the fit is deterministic).
        bridge_m : float or None
            Every midpoint of two points closer than this (metres) is made part of
            the region: an ellipsoid that misses it is scaled up until it contains it
            (the smallest scaling among the ellipsoids). This closes the seams
            between neighbouring clusters. Default 1.5 x the median nearest-neighbour
            distance of the points; 0 disables it.

        min_points : int
            At least this many points per ellipsoid on average: with few points
            the number of ellipsoids is ``max(1, min(n_ellipsoids, n // min_points))``
            (a sparse set is better covered by one ellipsoid than by four slivers).

        Returns
        -------
        Workspace
            A region that contains every point of ``points``.
        """
        pts = _check_points(points, "workspace points")
        if pts.ndim != 2 or pts.shape[0] < 1:
            raise SkillError(f"workspace points must have shape (n, 3), n >= 1, got {pts.shape}")
        if options is not None and keywords:
            raise TypeError("give Workspace.fit either options= or its keywords, not both")
        opt = WorkspaceOptions(**keywords) if options is None else options
        k_eff = max(1, min(int(opt.n_ellipsoids), len(pts) // int(opt.min_points)))
        labels = kmeans(pts, k_eff, seed=opt.seed)
        centers, rotations, radii = _fit_ellipsoids(pts, labels, opt)
        normal, normals, offsets = _fit_planes(pts, opt)
        _bridge(pts, centers, rotations, radii, opt.bridge_m)
        settings = {
            "bridge_m": None if opt.bridge_m is None else float(opt.bridge_m),
            "n_ellipsoids": int(opt.n_ellipsoids),
            "min_points": int(opt.min_points),
            "margin_m": float(opt.margin_m),
            "regularization_m": float(opt.regularization_m),
            "plane_normal": None if opt.plane_normal is None else [float(v) for v in normal],
            "n_planes": int(opt.n_planes),
            "seed": int(opt.seed),
        }
        return cls(centers, rotations, radii, normals, offsets, settings)

    def refit(self, points: Any) -> Workspace:
        """Fit a new region to ``points`` with this region's settings."""
        return Workspace.fit(points, **self.settings)

    # ------------------------------------------------------------------ queries
    @property
    def n_ellipsoids(self) -> int:
        """Number of ellipsoids K."""
        return int(self.centers_m.shape[0])

    def ellipsoid_radial(self, points: Any) -> np.ndarray:
        """Normalised radius ``|diag(1/a_k) R_k^T (x - c_k)|`` per ellipsoid, shape (..., K).

        Below 1 inside ellipsoid k, 1 on its surface.
        """
        x = _check_points(points)
        z = x @ self._m.T - self._o  # (..., 3K)
        z = z.reshape(*x.shape[:-1], self.n_ellipsoids, 3)
        return np.sqrt(np.sum(z * z, axis=-1))

    def signed_distance(self, points: Any) -> np.ndarray:
        """Signed distance to the region's boundary, metres, shape (...,); negative inside.

        Exact for the planes; radial for the ellipsoids (see the module docstring).
        """
        x = _check_points(points)
        rho = self.ellipsoid_radial(x)  # (..., K)
        # radius of ellipsoid k in the direction of x - c_k: |x - c_k| / rho
        dist = np.linalg.norm(x[..., None, :] - self.centers_m, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            ray = np.where(rho > 1e-12, dist / np.maximum(rho, 1e-300), self.radii_m.min(axis=1))
        d = np.min((rho - 1.0) * ray, axis=-1)
        if self.plane_normals.shape[0]:
            dp = x @ self.plane_normals.T - self.plane_offsets_m
            d = np.maximum(d, np.max(dp, axis=-1))
        return d

    def contains(self, points: Any) -> np.ndarray:
        """Whether each point (..., 3), metres, is inside: exactly ``signed_distance <= 0``."""
        return self.signed_distance(points) <= 0.0

    def contains_point(self, point: np.ndarray) -> bool:
        """Fast test of one point (3,), metres, already validated (the control-loop path)."""
        z = self._m_all @ point - self._o_all
        e = z[: self._k3]
        if len(z) > self._k3 and z[self._k3 :].max() > 0.0:
            return False
        return bool(((e * e) @ self._sum).min() <= 1.0)

    def bounds(self) -> np.ndarray:
        """Axis-aligned box around the ellipsoids, shape (2, 3): (min, max) corners, metres."""
        # half-extent of an ellipsoid along axis i: sqrt(sum_j (R_ij a_j)^2)
        half = np.sqrt(np.sum((self.rotations * self.radii_m[:, None, :]) ** 2, axis=2))
        return np.stack([(self.centers_m - half).min(axis=0), (self.centers_m + half).max(axis=0)])

    def grid(self, spacing_m: float = 0.01) -> np.ndarray:
        """Points of a regular grid (``spacing_m`` apart) that are inside, shape (m, 3)."""
        if not (np.isfinite(spacing_m) and spacing_m > 0):
            raise SkillError(f"spacing_m must be > 0, got {spacing_m}")
        lo, hi = self.bounds()
        axes = [np.arange(lo[i], hi[i] + 0.5 * spacing_m, spacing_m) for i in range(3)]
        if np.prod([len(a) for a in axes]) > 5_000_000:
            raise SkillError(f"grid spacing {spacing_m} m is too fine for this workspace")
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        return pts[self.contains(pts)]

    def sample(self, n: int, seed: int | np.random.Generator | None = 0) -> np.ndarray:
        """``n`` points drawn uniformly inside the region (rejection sampling), shape (n, 3)."""
        if int(n) < 0:
            raise SkillError(f"n must be >= 0, got {n}")
        rng = np.random.default_rng(seed)
        lo, hi = self.bounds()
        out: list[np.ndarray] = []
        have = 0
        for _ in range(1000):
            if have >= n:
                break
            cand = rng.uniform(lo, hi, size=(max(64, 4 * (n - have)), 3))
            keep = cand[self.contains(cand)]
            out.append(keep)
            have += len(keep)
        if have < n:
            raise SkillError("could not sample the workspace (is it empty?)")
        return np.concatenate(out)[: int(n)] if out else np.zeros((0, 3))

    def volume_m3(self, n_samples: int = 200_000, seed: int = 0) -> float:
        """Monte-Carlo estimate of the region's volume, cubic metres."""
        rng = np.random.default_rng(seed)
        lo, hi = self.bounds()
        cand = rng.uniform(lo, hi, size=(int(n_samples), 3))
        return float(np.prod(hi - lo) * np.mean(self.contains(cand)))

    # ------------------------------------------------------------------ persistence
    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON description (lists of floats); round trip exact with :meth:`from_dict`."""
        return {
            "format": _MAGIC,
            "version": WORKSPACE_FORMAT_VERSION,
            "centers_m": self.centers_m.tolist(),
            "rotations": self.rotations.tolist(),
            "radii_m": self.radii_m.tolist(),
            "plane_normals": self.plane_normals.tolist(),
            "plane_offsets_m": self.plane_offsets_m.tolist(),
            "settings": dict(self.settings),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Workspace:
        """Rebuild a region from :meth:`to_dict` output."""
        if not isinstance(data, dict) or data.get("format") != _MAGIC:
            raise SkillError("not a gpdmp workspace description")
        version = data.get("version", 1)
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise SkillError(f"workspace description: invalid version {version!r}")
        if version > WORKSPACE_FORMAT_VERSION:
            raise SkillError(
                f"workspace format version {version} is newer than this gpdmp "
                f"({WORKSPACE_FORMAT_VERSION})"
            )
        settings = data.get("settings", {})
        if not isinstance(settings, dict):
            raise SkillError(f"workspace settings must be an object, got {settings!r}"[:200])
        try:
            arrays = []
            for key in ("centers_m", "rotations", "radii_m", "plane_normals", "plane_offsets_m"):
                value = data[key]
                if not isinstance(value, list) or not _all_numbers(value):
                    raise SkillError(f"workspace {key!r} must be nested lists of numbers")
                arrays.append(np.array(value, dtype=float))
            return cls(
                arrays[0],
                arrays[1],
                arrays[2],
                arrays[3].reshape(-1, 3),
                arrays[4].reshape(-1),
                dict(settings),
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, SkillError):
                raise
            raise SkillError(f"bad workspace description: {exc}") from exc

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the region as JSON (atomically: a temporary file then a rename)."""
        path = Path(path)
        atomic_write_text(path, json.dumps(self.to_dict(), indent=1), error_cls=SkillError)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Workspace:
        """Read a region written by :meth:`save`."""
        data = load_json(Path(path), error_cls=SkillError, what="workspace file")
        return cls.from_dict(data)

    def __repr__(self) -> str:
        lo, hi = self.bounds()
        size = np.round((hi - lo) * 100, 1)
        return (
            f"Workspace({self.n_ellipsoids} ellipsoids, {self.plane_normals.shape[0]} planes, "
            f"box {size[0]} x {size[1]} x {size[2]} cm)"
        )


# ----------------------------------------------------------------------------- context range
#: Margin of the orientation range beyond the demonstrated orientations, radians (5 deg).
DEFAULT_YAW_MARGIN_RAD = math.radians(5.0)


def _wrap(a: Any) -> Any:
    return (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class ContextRange:
    """The range of the non-positional context a skill has seen (beside :class:`Workspace`).

    * ``kind="position_yaw"``: a circular yaw interval, ``center_rad +- half_span_rad``
      (the shortest arc holding every demonstrated yaw, wrap-safe at +-180 deg) widened
      by ``margin_rad``; ``half_span_rad >= pi`` means every yaw.
    * ``kind="pose"``: the geodesic ball around the tangent chart's reference
      ``reference_quat_wxyz`` of radius ``max_angle_rad`` (the largest demonstrated
      angle from it) plus ``margin_rad``.
    * ``kind="keys"``: a box over the user's context columns, ``low``..``high``
      (each widened by 5 % of its range).
    """

    kind: str
    margin_rad: float = DEFAULT_YAW_MARGIN_RAD
    center_rad: float = 0.0
    half_span_rad: float = math.pi
    reference_quat_wxyz: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)
    max_angle_rad: float = math.pi
    keys: tuple[str, ...] = ()
    low: tuple[float, ...] = ()
    high: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in ("position_yaw", "pose", "keys"):
            raise SkillError(f"context range: unknown kind {self.kind!r}")
        nums = [self.margin_rad, self.center_rad, self.half_span_rad, self.max_angle_rad]
        nums += [*self.reference_quat_wxyz, *self.low, *self.high]
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in nums):
            raise SkillError("context range: every number must be finite")
        if (
            not 0.0 <= self.margin_rad <= math.pi
            or self.half_span_rad < 0
            or self.max_angle_rad < 0
        ):
            raise SkillError("context range: negative or too large span or margin")
        if len(self.reference_quat_wxyz) != 4 or not (
            abs(math.sqrt(sum(v * v for v in self.reference_quat_wxyz)) - 1.0) < 1e-6
        ):
            raise SkillError("context range: the reference must be a unit quaternion (w, x, y, z)")
        if len(self.low) != len(self.high) or (
            self.kind == "keys" and len(self.keys) != len(self.low)
        ):
            raise SkillError("context range: keys, low and high must have the same length")
        if any(lo > hi for lo, hi in zip(self.low, self.high, strict=True)):
            raise SkillError("context range: a low bound is above its high bound")

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit_yaw(cls, yaws_rad: Any, margin_rad: float = DEFAULT_YAW_MARGIN_RAD) -> ContextRange:
        """The shortest circular arc holding every yaw (rad), widened by ``margin_rad``."""
        y = np.sort(_wrap(np.asarray(yaws_rad, dtype=float).ravel()))
        if y.size == 0 or not np.all(np.isfinite(y)):
            raise SkillError("context range: the yaws must be finite and at least one")
        gaps = np.diff(np.concatenate([y, [y[0] + 2.0 * math.pi]]))
        i = int(np.argmax(gaps))  # the largest empty arc goes from y[i] to y[i+1]
        span = 2.0 * math.pi - float(gaps[i])
        start = float(y[(i + 1) % y.size])
        center = float(_wrap(start + span / 2.0))
        half = span / 2.0 + margin_rad
        return cls("position_yaw", float(margin_rad), center, min(half, math.pi))

    @classmethod
    def fit_pose(
        cls, reference_quat_wxyz: Any, angles_rad: Any, margin_rad: float = DEFAULT_YAW_MARGIN_RAD
    ) -> ContextRange:
        """The ball of the largest geodesic angle (rad) from the chart's reference."""
        a = np.asarray(angles_rad, dtype=float)
        q = tuple(float(v) for v in np.asarray(reference_quat_wxyz, dtype=float).ravel())
        return cls("pose", float(margin_rad), reference_quat_wxyz=q, max_angle_rad=float(a.max()))

    @classmethod
    def fit_columns(cls, keys: Any, columns: Any) -> ContextRange:
        """The box of user context columns (n, k), each widened by 5 % of its range."""
        c = np.asarray(columns, dtype=float)
        lo, hi = c.min(axis=0), c.max(axis=0)
        pad = 0.05 * (hi - lo)
        return cls(
            "keys",
            keys=tuple(str(k) for k in keys),
            low=tuple(float(v) for v in lo - pad),
            high=tuple(float(v) for v in hi + pad),
        )

    # ------------------------------------------------------------------ tests
    def yaw_outside_rad(self, yaw_rad: Any) -> np.ndarray:
        """How far yaws (...) are beyond the interval, rad (<= 0 inside); wrap-safe."""
        d = np.abs(_wrap(np.asarray(yaw_rad, dtype=float) - self.center_rad))
        return d - self.half_span_rad

    def angle_outside_rad(self, rotations: Any) -> np.ndarray:
        """How far rotations (..., 3, 3) are beyond the ball, rad (<= 0 inside)."""
        from gpdmp.core import rotation as rot

        ref = rot.to_matrix(np.asarray(self.reference_quat_wxyz))
        return rot.geodesic_distance(ref, rotations) - (self.max_angle_rad + self.margin_rad)

    def columns_outside(self, columns: Any) -> np.ndarray:
        """How far columns (..., k) are beyond the box (largest excess, <= 0 inside)."""
        c = np.asarray(columns, dtype=float)
        lo, hi = np.asarray(self.low), np.asarray(self.high)
        return np.max(np.maximum(lo - c, c - hi), axis=-1)

    def describe(self) -> str:
        """The range in words (degrees for orientations)."""
        if self.kind == "position_yaw":
            if self.half_span_rad >= math.pi:
                return "every yaw"
            lo = math.degrees(float(_wrap(self.center_rad - self.half_span_rad)))
            hi = math.degrees(float(_wrap(self.center_rad + self.half_span_rad)))
            return f"yaws from {lo:.1f} to {hi:.1f} deg"
        if self.kind == "pose":
            lim = math.degrees(self.max_angle_rad + self.margin_rad)
            return f"orientations within {lim:.1f} deg of the demonstrations' mean"
        return ", ".join(
            f"{k} in [{lo:.4g}, {hi:.4g}]"
            for k, lo, hi in zip(self.keys, self.low, self.high, strict=True)
        )

    # ------------------------------------------------------------------ persistence
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "kind": self.kind,
            "margin_rad": self.margin_rad,
            "center_rad": self.center_rad,
            "half_span_rad": self.half_span_rad,
            "reference_quat_wxyz": list(self.reference_quat_wxyz),
            "max_angle_rad": self.max_angle_rad,
            "keys": list(self.keys),
            "low": list(self.low),
            "high": list(self.high),
        }

    @classmethod
    def from_dict(cls, d: Any) -> ContextRange:
        """From :meth:`to_dict`; anything wrong is a :class:`SkillError`."""
        if not isinstance(d, dict):
            raise SkillError("context range: expected a JSON object")
        try:
            return cls(
                str(d["kind"]),
                float(d["margin_rad"]),
                float(d["center_rad"]),
                float(d["half_span_rad"]),
                tuple(float(v) for v in d["reference_quat_wxyz"]),
                float(d["max_angle_rad"]),
                tuple(str(v) for v in d["keys"]),
                tuple(float(v) for v in d["low"]),
                tuple(float(v) for v in d["high"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, SkillError):
                raise
            raise SkillError(f"context range: damaged ({exc})") from None


@dataclass(frozen=True)
class WorkspaceOptions:
    """How :meth:`Workspace.fit` fits the region (its keywords of the same names)."""

    n_ellipsoids: int = 4
    margin_m: float = 0.01
    regularization_m: float = 0.01
    plane_normal: Any | None = None
    n_planes: int = 2
    seed: int = 0
    bridge_m: float | None = None
    min_points: int = 8

    def __post_init__(self) -> None:
        margin_m, regularization_m, bridge_m = self.margin_m, self.regularization_m, self.bridge_m
        if int(self.n_ellipsoids) < 1:
            raise SkillError(f"n_ellipsoids must be >= 1, got {self.n_ellipsoids}")
        if not (np.isfinite(margin_m) and margin_m >= 0):
            raise SkillError(f"margin_m must be a finite number >= 0, got {margin_m}")
        if not (np.isfinite(regularization_m) and regularization_m > 0):
            raise SkillError(f"regularization_m must be > 0 (metres), got {regularization_m}")
        if self.n_planes not in (0, 2):
            raise SkillError(f"n_planes must be 0 or 2, got {self.n_planes}")
        if bridge_m is not None and not (np.isfinite(bridge_m) and bridge_m >= 0):
            raise SkillError(f"bridge_m must be a finite number >= 0 (metres), got {bridge_m}")
        if int(self.min_points) < 1:
            raise SkillError(f"min_points must be >= 1, got {self.min_points}")


def _fit_ellipsoids(
    pts: np.ndarray, labels: np.ndarray, opt: WorkspaceOptions
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (K, 3), rotations (K, 3, 3) and semi-axes (K, 3) of the clusters' ellipsoids."""
    centers, rotations, radii = [], [], []
    for j in range(int(labels.max()) + 1):
        members = pts[labels == j]
        c = members.mean(axis=0)
        d = members - c
        cov = d.T @ d / len(members) + opt.regularization_m**2 * np.eye(3)
        evals, evecs = np.linalg.eigh(cov)
        if np.linalg.det(evecs) < 0:
            evecs[:, 0] = -evecs[:, 0]
        sd = np.sqrt(evals)
        maha = np.linalg.norm((d @ evecs) / sd, axis=1)
        scale = max(1.0, float(maha.max()) * (1 + 1e-9))
        centers.append(c)
        rotations.append(evecs)
        radii.append(scale * sd + opt.margin_m)
    return np.array(centers), np.array(rotations), np.array(radii)


def _fit_planes(
    pts: np.ndarray, opt: WorkspaceOptions
) -> tuple[np.ndarray | None, np.ndarray, np.ndarray]:
    """(plane normal, normals (m, 3), offsets (m,)) of the bounding planes (m = 0 or 2)."""
    if opt.n_planes == 0:
        return None, np.zeros((0, 3)), np.zeros(0)
    if opt.plane_normal is None:
        centred = pts - pts.mean(axis=0)
        _, evecs = np.linalg.eigh(centred.T @ centred + 1e-18 * np.eye(3))
        normal = evecs[:, 0]
        normal = normal * (1.0 if normal[np.argmax(np.abs(normal))] > 0 else -1.0)
    else:
        normal = np.asarray(_check_points(opt.plane_normal, "plane_normal"), dtype=float)
        if normal.shape != (3,) or np.linalg.norm(normal) < 1e-12:
            raise SkillError("plane_normal must be a non-zero vector of shape (3,)")
        normal = normal / np.linalg.norm(normal)
    proj = pts @ normal
    # + 1 nm so that rounding never puts an extreme point outside when margin_m = 0
    offsets = np.array([proj.max() + opt.margin_m, -proj.min() + opt.margin_m]) + 1e-9
    return normal, np.stack([normal, -normal]), offsets
