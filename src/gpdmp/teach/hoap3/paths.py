"""The guided movement's hand path and timing: Fitts-like duration
(:func:`movement_duration`), minimum jerk with a bulge (:func:`hand_path`) or through
via points (:func:`via_times`, :func:`minimum_jerk_via`, Flash and Hogan 1985), and the
via points around the upright plate (:func:`plate_via_points`)."""

from __future__ import annotations

import itertools
import math
from functools import lru_cache

import numpy as np

from gpdmp.core.dmp import minimum_jerk
from gpdmp.errors import RobotError
from gpdmp.teach.hoap3.config import _MAX_VIA_REACH_M, TeachingConfig


def movement_duration(distance_m: object, config: TeachingConfig | None = None) -> np.ndarray:
    """Fitts-like duration of a guided movement, seconds: ``a + b log2(1 + D / W)``.

    ``a = config.duration_intercept_s``, ``b = config.duration_slope_s``,
    ``W = config.fitts_width_m``, ``D`` the hand travel in metres (before jitter).
    """
    config = config or TeachingConfig()
    d = np.asarray(distance_m, dtype=float)
    return config.duration_intercept_s + config.duration_slope_s * np.log2(
        1.0 + d / config.fitts_width_m
    )


def hand_path(
    start_m: np.ndarray,
    end_m: np.ndarray,
    bulge_m: np.ndarray,
    u: np.ndarray,
    warp: np.ndarray | float = 1.0,
) -> np.ndarray:
    """Human-like hand path: minimum-jerk along the line plus a via-point bulge.

    ``p(u) = start + (end - start) s + 64 s^3 (1 - s)^3 bulge``, with
    ``s = minimum_jerk(u^warp)``: zero velocity and acceleration at both ends,
    a bell-shaped speed profile, and the path passing ``bulge`` off the
    straight line at mid-movement.

    Parameters
    ----------
    start_m, end_m, bulge_m
        (..., 3) metres.
    u
        (..., T) normalized time in [0, 1].
    warp
        (...) time-warp exponent (1: speed peak at mid-time).

    Returns
    -------
    numpy.ndarray
        (..., T, 3) hand positions, metres.
    """
    start_m, end_m, bulge_m = (np.asarray(v, dtype=float) for v in (start_m, end_m, bulge_m))
    warp = np.asarray(warp, dtype=float)[..., None]
    s = minimum_jerk(np.clip(u, 0.0, 1.0) ** warp)[..., None]
    b = 64.0 * s**3 * (1.0 - s) ** 3
    return start_m[..., None, :] + (end_m - start_m)[..., None, :] * s + bulge_m[..., None, :] * b


def _power_rows(t: np.ndarray, times: tuple[float, ...], d: int) -> np.ndarray:
    """Rows of the d-th derivative of ``[1, t, ..., t^5, (t - t_j)^5_+ ...]`` at ``t`` (...)."""
    t = np.asarray(t, dtype=float)
    out = np.zeros((*t.shape, 6 + len(times)))
    for k in range(d, 6):
        out[..., k] = math.perm(k, d) * t ** (k - d)
    for j, tj in enumerate(times):
        out[..., 6 + j] = math.perm(5, d) * np.clip(t - tj, 0.0, None) ** (5 - d)
    return out


@lru_cache(maxsize=1024)
def _via_coefficients(times: tuple[float, ...]) -> np.ndarray:
    """(6 + m, m + 2): the polynomial coefficients of the minimum-jerk path through ``m`` via points.

    The path ``x(t) = sum_k a_k t^k + sum_j c_j (t - t_j)^5_+`` (a quintic spline,
    continuous up to the fourth derivative at the via times: Flash and Hogan
    1985) starts and ends at rest (zero velocity and acceleration) and passes
    the via points at ``times``; its coefficients are this matrix times the
    points ``[start, via_1, ..., via_m, end]``.
    """
    m = len(times)
    rows = [_power_rows(np.array(0.0), times, d) for d in range(3)]
    rows += [_power_rows(np.array(1.0), times, d) for d in range(3)]
    rows += [_power_rows(np.array(tj), times, 0) for tj in times]
    rhs = np.zeros((6 + m, m + 2))
    rhs[0, 0] = rhs[3, -1] = 1.0
    for j in range(m):
        rhs[6 + j, 1 + j] = 1.0
    return np.linalg.solve(np.array(rows), rhs)


@lru_cache(maxsize=1024)
def _jerk_gram(times: tuple[float, ...]) -> np.ndarray:
    """(m + 2, m + 2): the integrated squared jerk of the via-point path as a quadratic form."""
    t = (np.arange(400) + 0.5) / 400
    jerk = _power_rows(t, times, 3) @ _via_coefficients(times)
    return jerk.T @ jerk / len(t)


_VIA_GRID = np.round(np.arange(0.1, 0.901, 0.05), 2)


def via_times(points_m: np.ndarray) -> tuple[float, ...]:
    """When a minimum-jerk path passes its via points: the times of least jerk.

    ``points_m`` is (m + 2, 3): start, the via points, end. The via times (in
    normalized time, 0.05 apart, at least 0.1 from each other and from the
    ends) minimize the integrated squared jerk, as Flash and Hogan's model of
    a person's via-point movement does.
    """
    pts = np.asarray(points_m, dtype=float)
    m = len(pts) - 2
    if m < 1:
        return ()
    best, best_cost = (), np.inf
    for combo in itertools.combinations(_VIA_GRID, m):
        times = tuple(float(c) for c in combo)
        if np.any(np.diff((0.0, *times, 1.0)) < 0.1 - 1e-9):
            continue
        cost = float(np.einsum("ia,ij,ja->", pts, _jerk_gram(times), pts))
        if cost < best_cost:
            best, best_cost = times, cost
    return best


def minimum_jerk_via(points_m: np.ndarray, times: tuple[float, ...], tau: np.ndarray) -> np.ndarray:
    """The minimum-jerk path from rest to rest through via points (Flash and Hogan 1985).

    Parameters
    ----------
    points_m
        (m + 2, 3) start, via points, end; metres.
    times
        The ``m`` via times in (0, 1), increasing (e.g. :func:`via_times`).
    tau
        (T,) normalized time, clipped to [0, 1].

    Returns
    -------
    numpy.ndarray
        (T, 3) positions: a quintic spline with zero velocity and acceleration
        at both ends, passing each via point at its time.
    """
    pts = np.asarray(points_m, dtype=float)
    times = tuple(float(t) for t in times)
    if len(times) != len(pts) - 2:
        raise RobotError(f"need one time per via point: {len(times)} for {len(pts) - 2}")
    if len(times) == 0:
        s = minimum_jerk(tau)[..., None]
        return pts[0] + (pts[-1] - pts[0]) * s
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return _power_rows(tau, times, 0) @ _via_coefficients(times) @ pts


def plate_via_points(
    start_m: np.ndarray,
    end_m: np.ndarray,
    plate_x_m: float,
    config: TeachingConfig,
    shoulder_m: np.ndarray,
    jitter: np.ndarray | None = None,
) -> np.ndarray:
    """The via points of a guided movement to a target on the upright plate, (m, 3) metres.

    How a person guides the hand onto a mark on a plate facing the robot: from
    the robot's side, never through the plate.

    * The **approach point**: ``config.approach_m`` in front of the target's
      plane ``x = plate_x_m`` (towards the robot), above the target by
      ``config.curvature`` of the travel (the hand arcs over, it does not
      bulge forwards), shifted by ``jitter`` (2,) times the travel (up,
      sideways: the path's curvature varies). The hand then pushes the last
      bit forwards onto the mark. Nearer to the shoulder than
      ``config.path_clearance_m`` (where the elbow cannot fold enough) the
      approach is shortened, down to nothing.
    * If the start lies behind the plate's face (``config.plate_standoff_m``
      behind the target's plane: the hand starts under the plate), the hand
      is first drawn back towards the robot to the approach plane, at the
      start's height, below the plate's lower edge: it goes around the plate,
      not through it. (With the default placements the start hand is in
      front of every plate.)
    """
    start, end = np.asarray(start_m, dtype=float), np.asarray(end_m, dtype=float)
    travel = float(np.linalg.norm(end - start))
    j = np.zeros(2) if jitter is None else np.asarray(jitter, dtype=float)
    approach = config.approach_m
    lift = travel * np.array([0.0, j[1], config.curvature + j[0]])
    clearance = min(config.path_clearance_m, float(np.linalg.norm(end - shoulder_m)))
    for a in np.linspace(approach, 0.0, 13):
        via = np.array([plate_x_m - a, end[1], end[2]]) + lift
        if np.linalg.norm(via - shoulder_m) >= clearance or a == 0.0:
            break
    approach_x = plate_x_m - float(a)
    vias = [np.array([approach_x, end[1], end[2]]) + lift]
    if start[0] > plate_x_m + config.plate_standoff_m:
        vias.insert(0, np.array([min(approach_x, start[0]), start[1], start[2]]))
    # around the shoulder, not through it: where the path would pass nearer than
    # the clearance (the elbow cannot fold enough), a via point there is pushed
    # away from the shoulder outwards / up or down (never forwards: the plate;
    # never inwards: the right arm cannot cross the body)
    clear = min(
        config.path_clearance_m,
        float(np.linalg.norm(vias[-1] - shoulder_m)),
        float(np.linalg.norm(start - shoulder_m)),
    )
    return _around_the_shoulder(start, end, vias, shoulder_m, clear)


def _around_the_shoulder(
    start: np.ndarray, end: np.ndarray, vias: list[np.ndarray], shoulder_m: np.ndarray, clear: float
) -> np.ndarray:
    """The via points with one more that keeps the path ``clear`` (m) of the shoulder.

    Up to six rounds: where the minimum-jerk path through the via points passes
    nearest the shoulder (before the push onto the mark), a via point is put (then
    moved) out of the shoulder's reach sideways or up/down, never inwards, and kept
    within the arm's comfortable reach. The via points that kept the path clearest win.
    """
    tau = np.linspace(0.0, 1.0, 101)
    extra: int | None = None
    best, best_dist = list(vias), -np.inf
    for _ in range(6):
        pts = np.array([start, *vias, end])
        times = via_times(pts)
        path = minimum_jerk_via(pts, times, tau)
        dist = np.linalg.norm(path - shoulder_m, axis=-1)
        dist[tau > times[-1]] = np.inf  # past the approach point: the push onto the mark
        k = int(np.argmin(dist))
        if dist[k] > best_dist:  # the via points that keep the path clearest so far
            best, best_dist = list(vias), float(dist[k])
        if dist[k] >= clear - 1e-3:
            break
        rel = path[k] - shoulder_m
        # the right arm cannot swing across the body: never inwards of the shoulder
        side = np.array([0.0, min(rel[1], 0.0), rel[2]])
        norm = float(np.linalg.norm(side))
        if norm < 0.02:
            side, norm = np.array([0.0, -1.0, 0.0]), 1.0
        need = np.sqrt(max(clear**2 - rel[0] ** 2, 0.0)) + 0.005
        point = shoulder_m + np.array([rel[0], 0.0, 0.0]) + side / norm * need
        if extra is None:
            extra = len(vias) - 1
            vias.insert(extra, point)
        else:
            vias[extra] = vias[extra] + 0.5 * (point - path[k])
        # within the arm's comfortable reach (it spans 0.16-0.28 m from the shoulder)
        rel = vias[extra] - shoulder_m
        r = float(np.linalg.norm(rel))
        vias[extra] = shoulder_m + rel * min(1.0, _MAX_VIA_REACH_M / r)
    return np.array(best)
