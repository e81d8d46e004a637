"""Finding the coloured ball in an image, with a sub-pixel centre or a clear "not seen".

The ball is segmented by colour in HSV (:class:`BallColor`), the largest blob
is kept and checked (minimum area, roundness). A blob clear of the image
border gives its centre by the moments of the filled blob; a blob cut by the
border is fitted with a circle through its boundary points that are NOT on the
border, so a partly visible ball still gives its true centre (which may lie
outside the image). Anything that does not look like a ball gives ``None``,
never a wrong point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import cv2
import numpy as np

from gpdmp.errors import VisionError


@dataclass(frozen=True)
class BallColor:
    """HSV thresholds of the ball's colour.

    The defaults select saturated red (the simulator's ball, the only saturated
    red in its scene) and reject the brownish table (hue about 28 degrees,
    saturation about 105).

    Parameters
    ----------
    hue_deg
        Centre of the hue band, degrees (0 red, 30 orange, 60 yellow, 120 green, 240 blue).
    hue_tolerance_deg
        Half-width of the hue band, degrees (the band wraps around 0/360).
    min_saturation, min_value
        Lowest saturation and value, 0-255 (rejects grey, white and dark pixels).
    max_value
        Highest value, 0-255.

    Examples
    --------
    >>> BallColor.named("green").hue_deg
    120.0
    """

    hue_deg: float = 0.0
    hue_tolerance_deg: float = 18.0
    min_saturation: int = 150
    min_value: int = 40
    max_value: int = 255

    def __post_init__(self) -> None:
        for name in ("hue_deg", "hue_tolerance_deg"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise VisionError(f"{name} must be finite, got {v}")
            object.__setattr__(self, name, v)
        if not 0.0 < self.hue_tolerance_deg <= 180.0:
            raise VisionError(
                f"hue_tolerance_deg must be in (0, 180], got {self.hue_tolerance_deg}"
            )
        for name in ("min_saturation", "min_value", "max_value"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or not 0 <= int(v) <= 255:
                raise VisionError(f"{name} must be a whole number in 0..255, got {v!r}")
            object.__setattr__(self, name, int(v))
        if self.min_value > self.max_value:
            raise VisionError("min_value must not exceed max_value")

    @classmethod
    def named(cls, name: str) -> BallColor:
        """A preset: ``red`` (the default), ``orange``, ``yellow``, ``green``, ``blue``."""
        hues = {"red": 0.0, "orange": 25.0, "yellow": 58.0, "green": 120.0, "blue": 225.0}
        if name not in hues:
            raise VisionError(f"unknown colour {name!r}; choose one of {', '.join(hues)}")
        return cls(hue_deg=hues[name])

    def mask(self, image: np.ndarray) -> np.ndarray:
        """Binary mask (H, W) uint8 (0/255) of the pixels of this colour in an RGB image."""
        hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)  # hue in 0..179 (degrees / 2)
        lo_deg = self.hue_deg - self.hue_tolerance_deg
        hi_deg = self.hue_deg + self.hue_tolerance_deg
        if hi_deg - lo_deg >= 360.0:
            bands = [(0.0, 180.0)]
        else:
            lo, hi = (lo_deg % 360.0) / 2.0, (hi_deg % 360.0) / 2.0
            bands = [(lo, hi)] if lo <= hi else [(lo, 180.0), (0.0, hi)]
        mask = np.zeros(image.shape[:2], np.uint8)
        for a, b in bands:
            low = np.array([math.ceil(a - 1e-9), self.min_saturation, self.min_value], np.uint8)
            high = np.array([min(math.floor(b + 1e-9), 179), 255, self.max_value], np.uint8)
            mask |= cv2.inRange(hsv, low, high)
        return mask


@dataclass(frozen=True, eq=False)
class Detection:
    """The ball found in one image.

    Attributes
    ----------
    u_px, v_px
        Centre of the ball's image in pixels (sub-pixel; pixel centres at
        integers): the blob's centroid, or for a ball cut by the image border
        the centre of a circle fitted to its edge (it may lie outside the image).
        Under perspective the centroid of a sphere's image is slightly off the
        image of the sphere's centre; :func:`ball_direction` corrects for that.
    radius_px
        Apparent radius, pixels.
    area_px
        Visible area of the blob, pixels.
    roundness
        Blob area over the area of the fitted circle within the image (1 for a
        perfect disc).
    partial
        Whether the ball is cut by the image border.
    edge_px
        Points on the ball's visible outline (K, 2), pixels, at the cracks
        between ball and background pixels; never on the image border.
    """

    u_px: float
    v_px: float
    radius_px: float
    area_px: float
    roundness: float
    partial: bool = False
    edge_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def uv(self) -> np.ndarray:
        """The centre ``(u, v)`` in pixels, shape (2,)."""
        return np.array([self.u_px, self.v_px])

    def __repr__(self) -> str:
        return (
            f"Detection(u_px={self.u_px:.3f}, v_px={self.v_px:.3f}, radius_px={self.radius_px:.2f}, "
            f"area_px={self.area_px:.0f}, roundness={self.roundness:.2f}, partial={self.partial})"
        )


def edge_points(mask: np.ndarray) -> np.ndarray:
    """Sub-pixel outline of a binary mask: midpoints between inside and outside neighbours (K, 2).

    Only pairs of pixels inside the image count, so the image border is never
    taken for an edge of the object.
    """
    m = mask > 0
    ys, xs = np.nonzero(m[:, :-1] != m[:, 1:])
    horiz = np.column_stack([xs + 0.5, ys])
    ys, xs = np.nonzero(m[:-1, :] != m[1:, :])
    vert = np.column_stack([xs, ys + 0.5])
    return np.concatenate([horiz, vert]).astype(float)


def _cone_lsq(b: np.ndarray) -> np.ndarray | None:
    """Least-squares cone axis through unit rays ``b`` (K, 3): ``w`` with ``b . w = 1``."""
    w, *_ = np.linalg.lstsq(b, np.ones(len(b)), rcond=None)
    return w if np.all(np.isfinite(w)) and w[2] > 0 else None


def _cone_residual(b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Angle of each ray from the cone's surface, radians (first order: (b.w - 1) / |w| sin a)."""
    n = np.linalg.norm(w)
    sin_a = math.sqrt(max(1.0 - 1.0 / (n * n), 1e-12))
    return np.abs(b @ w - 1.0) / (n * sin_a)


def ball_direction(detection: Detection, intrinsics: Any, tolerance_px: float = 0.7) -> np.ndarray:
    """Normalized coordinates ``(x/z, y/z)`` of the ray through the ball's centre.

    The rays grazing a sphere form a circular cone whose axis passes through
    the sphere's centre, so every outline ray ``b_i`` (unit vector) satisfies
    ``b_i . d = cos(alpha)`` for the centre direction ``d``. Solving
    ``B w = 1`` in least squares gives ``d = w / |w|``: exact under
    perspective and lens distortion (the outline is undistorted first), and it
    uses only the visible outline, so a ball cut by the border works too.
    Outline points farther than ``tolerance_px`` (as an angle, ``tolerance_px
    / f``) from the cone, such as the edge of something hiding part of the
    ball, are left out by a RANSAC step. Falls back to the undistorted pixel
    centre with fewer than 6 outline points.

    Parameters
    ----------
    detection
        A detection with its outline (:attr:`Detection.edge_px`).
    intrinsics
        The camera's :class:`~gpdmp.perception.CameraIntrinsics`.
    tolerance_px
        Inlier tolerance of the outline, pixels.
    """
    edge = detection.edge_px
    fallback = intrinsics.normalize(detection.uv)
    if len(edge) < 6:
        return fallback
    xy = intrinsics.normalize(edge)
    b = np.column_stack([xy, np.ones(len(xy))])
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    tol = tolerance_px / max(intrinsics.fx, intrinsics.fy)
    w = _cone_lsq(b)
    if w is None:
        return fallback
    if np.percentile(_cone_residual(b, w), 95) > tol:
        # RANSAC over minimal triples (deterministic), then refine on the inliers
        rng = np.random.default_rng(54321)
        mats = b[rng.integers(0, len(b), size=(120, 3))]
        ok = np.abs(np.linalg.det(mats)) > 1e-15
        if np.any(ok):
            ws = np.linalg.solve(mats[ok], np.ones((int(ok.sum()), 3, 1)))[..., 0]
            ws = ws[(ws[:, 2] > 0) & (np.linalg.norm(ws, axis=1) > 1.0 + 1e-12)]
            if len(ws):
                n = np.linalg.norm(ws, axis=1)
                scale = n * np.sqrt(1.0 - 1.0 / (n * n))
                res = np.abs(b @ ws.T - 1.0) / scale
                inliers = res[:, int(np.argmax(np.count_nonzero(res <= tol, axis=0)))] <= tol
                for _ in range(3):
                    if np.count_nonzero(inliers) < 6:
                        break
                    w_new = _cone_lsq(b[inliers])
                    if w_new is None:
                        break
                    w = w_new
                    inliers = _cone_residual(b, w) <= tol
    return w[:2] / w[2]


def check_rgb(image: object, what: str = "image") -> np.ndarray:
    """Validate an (H, W, 3) uint8 RGB image; raise :class:`VisionError` naming the problem."""
    if not isinstance(image, np.ndarray):
        raise VisionError(f"{what} must be a numpy array, got {type(image).__name__}")
    if image.size == 0:
        raise VisionError(f"{what} is empty (shape {image.shape})")
    if image.ndim != 3 or image.shape[2] != 3:
        raise VisionError(f"{what} must be (H, W, 3) RGB, got shape {image.shape}")
    if image.dtype != np.uint8:
        raise VisionError(f"{what} must be uint8, got {image.dtype}")
    return image


def fit_circle(points: np.ndarray) -> tuple[float, float, float, float]:
    """Algebraic least-squares circle through 2-D points (Kasa fit).

    Returns ``(u, v, radius, rms_residual)`` in the points' units.
    """
    p = np.asarray(points, dtype=float)
    mean = p.mean(axis=0)
    q = p - mean
    a = np.column_stack([q, np.ones(len(q))])
    b = np.sum(q * q, axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    cu, cv = sol[0] / 2.0, sol[1] / 2.0
    r = math.sqrt(max(sol[2] + cu * cu + cv * cv, 0.0))
    resid = np.hypot(q[:, 0] - cu, q[:, 1] - cv) - r
    return float(cu + mean[0]), float(cv + mean[1]), r, float(np.sqrt(np.mean(resid**2)))


def _robust_circle(
    points: np.ndarray, tol_px: float, n_trials: int = 300
) -> tuple[float, float, float, np.ndarray] | None:
    """RANSAC circle through 2-D points: ``(u, v, r, inlier mask)``, refined by least squares.

    Deterministic (fixed seed). Straight outline pieces (an occluding edge)
    end up as outliers.
    """
    n = len(points)
    if n < 6:
        return None
    rng = np.random.default_rng(12345)
    idx = rng.integers(0, n, size=(n_trials, 3))
    p1, p2, p3 = points[idx[:, 0]], points[idx[:, 1]], points[idx[:, 2]]
    # circumcentre of each triple
    ax, ay = p1[:, 0], p1[:, 1]
    bx, by = p2[:, 0], p2[:, 1]
    cx, cy = p3[:, 0], p3[:, 1]
    d = 2.0 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ok = np.abs(d) > 1e-9
    if not np.any(ok):
        return None
    a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d
        uy = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d
    r = np.hypot(ax - ux, ay - uy)
    ux, uy, r = ux[ok], uy[ok], r[ok]
    dist = np.abs(
        np.hypot(points[None, :, 0] - ux[:, None], points[None, :, 1] - uy[:, None]) - r[:, None]
    )
    counts = np.count_nonzero(dist <= tol_px, axis=1)
    k = int(np.argmax(counts))
    inliers = dist[k] <= tol_px
    u, v, rad = float(ux[k]), float(uy[k]), float(r[k])
    for _ in range(3):  # refine on the inliers, then re-select them
        if np.count_nonzero(inliers) < 6:
            return None
        u, v, rad, _ = fit_circle(points[inliers])
        inliers = np.abs(np.hypot(points[:, 0] - u, points[:, 1] - v) - rad) <= tol_px
    return u, v, rad, inliers


def _ellipse_misfit_px(points: np.ndarray) -> float:
    """How far outline points are from their best ellipse: 95th percentile, pixels (approx.)."""
    if len(points) < 6:
        return math.inf
    (cu, cv), (w, h), angle = cv2.fitEllipse(points.astype(np.float32))
    a, b = 0.5 * w, 0.5 * h
    if not (a > 0 and b > 0):
        return math.inf
    t = math.radians(angle)
    d = points - (cu, cv)
    x = d[:, 0] * math.cos(t) + d[:, 1] * math.sin(t)
    y = -d[:, 0] * math.sin(t) + d[:, 1] * math.cos(t)
    rho = np.sqrt((x / a) ** 2 + (y / b) ** 2)
    return float(np.percentile(np.abs(rho - 1.0) * np.hypot(x, y) / np.maximum(rho, 1e-9), 95))


def _arc_span_deg(points: np.ndarray, u: float, v: float) -> float:
    """Angle covered by points around (u, v): 360 minus the largest empty gap, degrees."""
    ang = np.sort(np.arctan2(points[:, 1] - v, points[:, 0] - u))
    gaps = np.diff(np.concatenate([ang, ang[:1] + 2 * np.pi]))
    return float(360.0 - np.degrees(gaps.max()))


@dataclass(frozen=True)
class DetectionSettings:
    """The checks a blob must pass to be taken for the ball (each also a keyword of :func:`detect_ball`).

    Attributes
    ----------
    min_area_px
        Smallest visible blob taken for a ball, pixels.
    min_roundness
        Lowest ratio of the blob's area to the area of its enclosing circle for
        an unoccluded ball (whose outline must also fit an ellipse); other
        blobs are treated as partly hidden.
    min_solidity
        Lowest fraction of the filled blob that has the colour (holes such as a
        highlight are filled; a ring is rejected).
    min_arc_points, min_arc_deg, min_inlier_fraction
        A partly visible ball needs at least this many outline points on its
        circle, spanning this angle, and this fraction of the blob's outline.
    max_fit_residual_px
        Largest RMS distance of the outline points from the fitted circle
        (scaled up for big balls: ``max(max_fit_residual_px, 0.08 * radius)``).
    min_visible_fraction
        A partly visible ball must show at least this fraction of its disc.
    """

    min_area_px: float = 12.0
    min_roundness: float = 0.7
    min_solidity: float = 0.7
    min_arc_points: int = 12
    min_arc_deg: float = 100.0
    min_inlier_fraction: float = 0.4
    max_fit_residual_px: float = 0.6
    min_visible_fraction: float = 0.15


_SETTING_NAMES = tuple(f.name for f in fields(DetectionSettings))


def detect_ball(
    image: np.ndarray,
    color: BallColor | None = None,
    *,
    settings: DetectionSettings | None = None,
    **thresholds: float,
) -> Detection | None:
    """Find the ball in an RGB image.

    A round blob clear of the image border gives its centroid. A blob cut by
    the border or partly hidden (the ball held in the hand) is fitted with a
    circle through its outline by RANSAC, so that the border and straight
    occluding edges do not count; the circle must cover at least
    ``min_arc_deg`` of outline.

    Parameters
    ----------
    image
        (H, W, 3) uint8 RGB.
    color
        The ball's colour (default :class:`BallColor`, saturated red).
    settings
        The blob checks (default :class:`DetectionSettings`).
    **thresholds
        Any field of :class:`DetectionSettings` (``min_area_px``, ``min_roundness``,
        ``min_solidity``, ``min_arc_points``, ``min_arc_deg``, ``min_inlier_fraction``,
        ``max_fit_residual_px``, ``min_visible_fraction``), overriding ``settings``.

    Returns
    -------
    Detection or None
        ``None`` when no blob of the colour passes the checks.
    """
    unknown = sorted(set(thresholds) - set(_SETTING_NAMES))
    if unknown:
        raise TypeError(f"detect_ball() got an unexpected keyword argument {unknown[0]!r}")
    s = replace(settings or DetectionSettings(), **thresholds)
    check_rgb(image)
    blob = _largest_blob(image, color or BallColor(), s)
    if blob is None:
        return None
    h, w = image.shape[:2]
    best, filled, (x0, y0), area = blob
    edge = edge_points(filled) + np.array([x0, y0], dtype=float)
    pts = best.reshape(-1, 2)
    on_border = (pts[:, 0] <= 0) | (pts[:, 0] >= w - 1) | (pts[:, 1] <= 0) | (pts[:, 1] >= h - 1)
    if not np.any(on_border):
        whole = _whole_ball(best, filled, (x0, y0), area, edge, s)
        if whole is not None:
            return whole
    return _partial_ball(filled, (x0, y0), area, edge, (h, w), s)


def _largest_blob(
    image: np.ndarray, color: BallColor, s: DetectionSettings
) -> tuple[np.ndarray, np.ndarray, tuple[int, int], float] | None:
    """The largest blob of the colour: contour, filled mask of its box (plus a pixel),
    the box's corner (x0, y0) and its area; None if there is none, too small or hollow."""
    h, w = image.shape[:2]
    mask = color.mask(image)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    best = max(contours, key=cv2.contourArea)
    bx, by, bw, bh = cv2.boundingRect(best)
    x0, y0 = max(bx - 1, 0), max(by - 1, 0)
    x1, y1 = min(bx + bw + 1, w), min(by + bh + 1, h)
    filled = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.drawContours(filled, [best], -1, 255, thickness=cv2.FILLED, offset=(-x0, -y0))
    area = float(np.count_nonzero(filled))
    if area < s.min_area_px:
        return None
    # holes (a highlight) are filled, but a hollow blob is no ball
    if np.count_nonzero(mask[y0:y1, x0:x1] & filled) < s.min_solidity * area:
        return None
    return best, filled, (x0, y0), area


def _whole_ball(
    best: np.ndarray,
    filled: np.ndarray,
    corner: tuple[int, int],
    area: float,
    edge: np.ndarray,
    s: DetectionSettings,
) -> Detection | None:
    """A round blob clear of the border: its centroid, or None if it looks cut."""
    x0, y0 = corner
    (_, _), r_enc = cv2.minEnclosingCircle(best)
    roundness = area / (math.pi * (r_enc + 0.5) ** 2)
    # a whole ball's outline is an ellipse (a circle seen in perspective);
    # a ball cut by an occluding edge's is not
    whole = _ellipse_misfit_px(edge) <= max(0.75, 0.04 * r_enc)
    if not (roundness >= s.min_roundness and whole):
        return None
    m = cv2.moments(filled, binaryImage=True)
    u, v = m["m10"] / m["m00"] + x0, m["m01"] / m["m00"] + y0
    radius = math.sqrt(area / math.pi)
    return Detection(float(u), float(v), radius, area, float(roundness), False, edge)


def _partial_ball(
    filled: np.ndarray,
    corner: tuple[int, int],
    area: float,
    edge: np.ndarray,
    image_hw: tuple[int, int],
    s: DetectionSettings,
) -> Detection | None:
    """A partly visible ball: a circle through the outline, the border and occluders left out."""
    x0, y0 = corner
    h, w = image_hw
    fit = _robust_circle(edge, tol_px=0.8)
    if fit is None:
        return None
    u, v, r, inliers = fit
    arc = edge[inliers]
    if len(arc) < s.min_arc_points or len(arc) < s.min_inlier_fraction * len(edge):
        return None
    if not (2.0 <= r <= 2.0 * max(h, w)):
        return None
    resid = float(np.sqrt(np.mean((np.hypot(arc[:, 0] - u, arc[:, 1] - v) - r) ** 2)))
    if resid > max(s.max_fit_residual_px, 0.08 * r) or _arc_span_deg(arc, u, v) < s.min_arc_deg:
        return None
    # the blob must lie inside its circle (up to a pixel) and show enough of it
    ys, xs = np.nonzero(filled)
    outside = np.hypot(xs + x0 - u, ys + y0 - v) > r + 1.0
    if np.count_nonzero(outside) > 0.03 * area or area < s.min_visible_fraction * math.pi * r * r:
        return None
    disc = np.zeros((h, w), np.uint8)
    shift = 4
    cv2.circle(
        disc,
        (round(u * 2**shift), round(v * 2**shift)),
        round(r * 2**shift),
        255,
        thickness=-1,
        shift=shift,
    )
    roundness = area / max(float(np.count_nonzero(disc)), 1.0)
    return Detection(u, v, r, area, float(roundness), True, arc)
