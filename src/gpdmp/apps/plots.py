"""Figures of the paper, from data: PNG files written with matplotlib's Agg canvas.

Each function takes arrays (metres) and an output path, draws one figure and
returns the path. Nothing here touches :mod:`matplotlib.pyplot` or a display:
figures are :class:`matplotlib.figure.Figure` objects rendered by the Agg
canvas, so the functions are safe on headless machines and in threads, and do
not change the user's matplotlib state. Axes are in centimetres, as the paper's
figures.

* :func:`plot_demonstrations_3d` -- Fig. 2: targets (red), starts (green) and
  hand trajectories (blue) in 3-D;
* :func:`plot_workspace` -- Fig. 4: learned endpoints (black) and the fitted
  workspace, its ellipsoids and bounding planes;
* :func:`plot_learning_curve` -- reaching error against the number of
  demonstrations, one line per order;
* :func:`plot_camera_shift` -- Fig. 7: true endpoints (blue), as the cameras see
  them (red), the shift (green lines);
* :func:`plot_moving_target` -- Fig. 5: the hand path of the static reach (light
  blue) and of the reach that follows a moving target (red).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp._io import atomic_write
from gpdmp.errors import PlotError

__all__ = [
    "plot_camera_shift",
    "plot_demonstrations_3d",
    "plot_learning_curve",
    "plot_moving_target",
    "plot_workspace",
    "wants_log_axis",
]

_CM = 100.0
_LIGHT_BLUE = "#7fc8f8"


# ----------------------------------------------------------------------------- helpers
def _figure(width_in: float = 7.0, height_in: float = 5.5) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: str | os.PathLike[str]) -> Path:
    """Write the figure as PNG atomically (temporary file, then rename)."""
    out = Path(path)
    if out.suffix.lower() != ".png":
        raise PlotError(f"figures are written as PNG: {str(out)!r} does not end in .png")
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(out, "wb", error_cls=PlotError) as fh:
        fig.savefig(fh, format="png", bbox_inches="tight")
    return out


def _points(value: Any, what: str, *, allow_empty: bool = True) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PlotError(f"{what} must be an array of numbers (metres)") from exc
    if arr.ndim == 1 and arr.size == 3:
        arr = arr[None, :]
    if arr.size == 0 and allow_empty:
        return np.zeros((0, 3))
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise PlotError(f"{what} must have shape (n, 3) in metres, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PlotError(f"{what} contain NaN or inf")
    if not allow_empty and len(arr) == 0:
        raise PlotError(f"{what} are empty")
    return arr


def _paths(value: Any, what: str) -> list[np.ndarray]:
    if isinstance(value, np.ndarray) and value.ndim == 2:
        value = [value]
    out = [_points(p, f"{what}[{i}]", allow_empty=False) for i, p in enumerate(value)]
    if not out:
        raise PlotError(f"{what}: no trajectories")
    return out


def _axes3d(fig: Any, position: Any = 111, *, elev: float = 22.0, azim: float = -130.0) -> Any:
    ax = fig.add_subplot(position, projection="3d")
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_zlabel("z (cm)")
    return ax


def _equal_3d(ax: Any, pts_cm: np.ndarray) -> None:
    lo, hi = pts_cm.min(axis=0), pts_cm.max(axis=0)
    mid = (lo + hi) / 2
    half = max(float(np.max(hi - lo)) / 2, 1.0)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    try:
        ax.set_box_aspect((1, 1, 1))
    except AttributeError:  # pragma: no cover - very old matplotlib
        pass


# ----------------------------------------------------------------------------- Fig. 2
def plot_demonstrations_3d(
    trajectories_m: Sequence[Any],
    path: str | os.PathLike[str],
    *,
    targets_m: Any | None = None,
    starts_m: Any | None = None,
    title: str | None = "Demonstrations: targets (red), starts (green), hand paths (blue)",
    elev: float = 22.0,
    azim: float = -130.0,
) -> Path:
    """Paper Fig. 2: demonstrated hand trajectories in 3-D.

    Parameters
    ----------
    trajectories_m
        Hand paths, each (T_i, 3), metres (e.g. :func:`gpdmp.apps.evaluation.hand_paths`).
    path
        Output PNG file.
    targets_m
        Goals of the movements (n, 3), metres; default the last point of each path.
    starts_m
        Starting positions (n, 3), metres; default the first point of each path.
    title, elev, azim
        Title and viewing angles (degrees).
    """
    paths = _paths(trajectories_m, "trajectories_m")
    targets = (
        np.stack([p[-1] for p in paths]) if targets_m is None else _points(targets_m, "targets_m")
    )
    starts = np.stack([p[0] for p in paths]) if starts_m is None else _points(starts_m, "starts_m")
    fig = _figure()
    ax = _axes3d(fig, elev=elev, azim=azim)
    for i, p in enumerate(paths):
        c = p * _CM
        ax.plot(c[:, 0], c[:, 1], c[:, 2], color="tab:blue", lw=0.7, alpha=0.7,
                label="trajectories" if i == 0 else None)  # fmt: skip
    if len(targets):
        t = targets * _CM
        ax.scatter(t[:, 0], t[:, 1], t[:, 2], color="red", s=10, depthshade=False, label="targets")
    if len(starts):
        s = starts * _CM
        ax.scatter(s[:, 0], s[:, 1], s[:, 2], color="green", s=14, depthshade=False, label="starts")
    _equal_3d(ax, np.concatenate([*paths, targets, starts]) * _CM)
    ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return _save(fig, path)


# ----------------------------------------------------------------------------- Fig. 4
def _ellipsoid_mesh(
    center: np.ndarray, rotation: np.ndarray, radii: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = np.linspace(0.0, 2.0 * np.pi, 2 * n)
    v = np.linspace(0.0, np.pi, n)
    sphere = np.stack(
        [
            np.outer(np.cos(u), np.sin(v)),
            np.outer(np.sin(u), np.sin(v)),
            np.outer(np.ones_like(u), np.cos(v)),
        ],
        axis=-1,
    )  # (2n, n, 3)
    pts = center + (sphere * radii) @ rotation.T
    return pts[..., 0], pts[..., 1], pts[..., 2]


def plot_workspace(
    endpoints_m: Any,
    workspace: Any,
    path: str | os.PathLike[str],
    *,
    mesh: int = 18,
    show_planes: bool = True,
    title: str | None = "Learned endpoints and the fitted workspace",
    elev: float = 22.0,
    azim: float = -130.0,
) -> Path:
    """Paper Fig. 4: endpoints (black dots) enclosed by the workspace's ellipsoids and planes.

    Parameters
    ----------
    endpoints_m
        The learned endpoints (n, 3), metres.
    workspace
        A :class:`gpdmp.learning.workspace.Workspace` (anything with ``centers_m``,
        ``rotations``, ``radii_m``, ``plane_normals``, ``plane_offsets_m``).
    path
        Output PNG file.
    mesh
        Resolution of the ellipsoid wireframes.
    show_planes
        Draw the bounding planes (translucent squares) too.

    Notes
    -----
    The part of each ellipsoid beyond a bounding plane is not drawn: what is
    drawn is the region's boundary (up to the overlap of the ellipsoids).
    """
    pts = _points(endpoints_m, "endpoints_m")
    try:
        centers = np.asarray(workspace.centers_m, dtype=float)
        rotations = np.asarray(workspace.rotations, dtype=float)
        radii = np.asarray(workspace.radii_m, dtype=float)
        normals = np.asarray(workspace.plane_normals, dtype=float).reshape(-1, 3)
        offsets = np.asarray(workspace.plane_offsets_m, dtype=float).reshape(-1)
    except AttributeError as exc:
        raise PlotError(f"workspace must be a gpdmp Workspace ({exc})") from exc
    fig = _figure()
    ax = _axes3d(fig, elev=elev, azim=azim)
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:cyan"]
    drawn = [pts]
    for k in range(len(centers)):
        x, y, z = _ellipsoid_mesh(centers[k], rotations[k], radii[k], mesh)
        xyz = np.stack([x, y, z], axis=-1)
        if len(normals):
            outside = np.any(xyz @ normals.T - offsets > 0, axis=-1)
            x, y, z = (np.where(outside, np.nan, a) for a in (x, y, z))
        ax.plot_wireframe(x * _CM, y * _CM, z * _CM, color=colors[k % len(colors)], lw=0.4,
                          alpha=0.45, label=f"ellipsoid {k + 1}")  # fmt: skip
        drawn.append(xyz.reshape(-1, 3))
    if show_planes and len(normals):
        every = np.concatenate(drawn)
        mid = every.mean(axis=0)
        half = 0.5 * float(np.max(every.max(axis=0) - every.min(axis=0)))
        for j, (nrm, off) in enumerate(zip(normals, offsets, strict=True)):
            a = np.cross(nrm, [1.0, 0.0, 0.0] if abs(nrm[0]) < 0.9 else [0.0, 1.0, 0.0])
            a /= np.linalg.norm(a)
            b = np.cross(nrm, a)
            origin = mid - (mid @ nrm - off) * nrm
            s = np.linspace(-half, half, 2)
            grid = origin + s[:, None, None] * a + s[None, :, None] * b
            ax.plot_surface(grid[..., 0] * _CM, grid[..., 1] * _CM, grid[..., 2] * _CM,
                            color="gray", alpha=0.15, label="planes" if j == 0 else None)  # fmt: skip
    if len(pts):
        c = pts * _CM
        ax.scatter(
            c[:, 0], c[:, 1], c[:, 2], color="black", s=8, depthshade=False, label="endpoints"
        )
    _equal_3d(ax, np.concatenate(drawn) * _CM)
    ax.legend(loc="upper left", fontsize=7)
    if title:
        ax.set_title(title, fontsize=10)
    return _save(fig, path)


# ----------------------------------------------------------------------------- learning curve
def _curve_arrays(name: str, curve: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    if hasattr(curve, "n_demos") and hasattr(curve, "mean_error_m"):
        n = np.asarray(curve.n_demos, dtype=float)
        e = np.asarray(curve.mean_error_m, dtype=float)
        med = getattr(curve, "median_error_m", None)
        med = None if med is None else np.asarray(med, dtype=float)
    else:
        try:
            n, e = (np.asarray(a, dtype=float) for a in curve)
        except (TypeError, ValueError) as exc:
            raise PlotError(
                f"curve {name!r} must be a LearningCurve or a pair (n_demos, errors_m)"
            ) from exc
        med = None
    if n.ndim != 1 or n.shape != e.shape or n.size == 0:
        raise PlotError(f"curve {name!r}: n_demos and errors must be 1-D arrays of one length")
    if not (np.all(np.isfinite(n)) and np.all(np.isfinite(e))):
        raise PlotError(f"curve {name!r} contains NaN or inf")
    return n, e, med


def wants_log_axis(values: Any, ratio: float = 20.0) -> bool:
    """Whether positive ``values`` span more than ``ratio`` (a log axis shows them better)."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v) & (v > 0)]
    return bool(v.size) and float(v.max() / v.min()) > ratio


def plot_learning_curve(
    curves: Mapping[str, Any],
    path: str | os.PathLike[str],
    *,
    threshold_mm: float | None = 8.0,
    goal_mm: float | None = 3.0,
    show_median: bool = True,
    log_y: bool | None = None,
    title: str | None = "Reaching error against the number of demonstrations",
) -> Path:
    """Mean reaching error (mm) against the number of demonstrations, one line per order.

    Parameters
    ----------
    curves
        Name -> :class:`gpdmp.apps.evaluation.LearningCurve`, or name -> pair
        ``(n_demos, mean_errors_m)``.
    path
        Output PNG file.
    threshold_mm
        Horizontal reference line (the paper's 8 mm); ``None`` for none.
    goal_mm
        A second reference line (our 3 mm aim); ``None`` for none.
    show_median
        Also draw the medians (dashed) when the curves have them.
    log_y
        Logarithmic error axis; ``None`` (default): when the mean errors span more
        than a factor 20 (:func:`wants_log_axis`), e.g. a grid order that starts on
        one plate at 200 mm next to curves that end at 4 mm.
    """
    if not curves:
        raise PlotError("no learning curves to plot")
    fig = _figure(7.0, 4.5)
    ax = fig.add_subplot(111)
    colors = {
        "grid": "tab:gray",
        "random": "tab:blue",
        "active": "tab:red",
        "active_ivr": "tab:purple",
    }
    arrays = {name: _curve_arrays(name, curve) for name, curve in curves.items()}
    if log_y is None:
        log_y = wants_log_axis(np.concatenate([a[1] for a in arrays.values()]))
    for i, (name, (n, e, med)) in enumerate(arrays.items()):
        color = colors.get(name, f"C{i}")
        ax.plot(n, e * 1000, "o-", color=color, label=f"{name} order (mean)")
        if show_median and med is not None and med.shape == n.shape:
            ax.plot(n, med * 1000, "--", color=color, alpha=0.6, label=f"{name} (median)")
    if threshold_mm is not None:
        ax.axhline(threshold_mm, color="black", lw=0.8, ls=":", label=f"paper: {threshold_mm:g} mm")
    if goal_mm is not None:
        ax.axhline(goal_mm, color="tab:green", lw=0.8, ls=":", label=f"aim: {goal_mm:g} mm")
    if log_y:
        ax.set_yscale("log")
    else:
        ax.set_ylim(bottom=0)
    ax.set_xlabel("number of demonstrations")
    ax.set_ylabel("reaching error at held-out targets (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return _save(fig, path)


# ----------------------------------------------------------------------------- Fig. 7
def plot_camera_shift(
    true_m: Any,
    seen_m: Any,
    path: str | os.PathLike[str],
    *,
    title: str | None = "Endpoints (blue) and as the cameras see them (red)",
    elev: float = 22.0,
    azim: float = -130.0,
) -> Path:
    """Paper Fig. 7: true endpoints (blue), camera-seen endpoints (red), shifts (green lines).

    Parameters
    ----------
    true_m, seen_m
        Matching points (n, 3), metres.
    path
        Output PNG file.
    """
    a = _points(true_m, "true_m", allow_empty=False)
    b = _points(seen_m, "seen_m", allow_empty=False)
    if a.shape != b.shape:
        raise PlotError(f"true_m and seen_m must match, got {a.shape} and {b.shape}")
    fig = _figure()
    ax = _axes3d(fig, elev=elev, azim=azim)
    ac, bc = a * _CM, b * _CM
    for i in range(len(a)):
        ax.plot([ac[i, 0], bc[i, 0]], [ac[i, 1], bc[i, 1]], [ac[i, 2], bc[i, 2]], color="green",
                lw=0.7, label="shift" if i == 0 else None)  # fmt: skip
    ax.scatter(ac[:, 0], ac[:, 1], ac[:, 2], color="blue", s=9, depthshade=False, label="endpoints")
    ax.scatter(
        bc[:, 0],
        bc[:, 1],
        bc[:, 2],
        color="red",
        s=9,
        depthshade=False,
        label="seen by the cameras",
    )
    shift = np.linalg.norm(a - b, axis=1) * 1000
    _equal_3d(ax, np.concatenate([ac, bc]))
    ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(
            f"{title}\nmean shift {shift.mean():.1f} mm, max {shift.max():.1f} mm", fontsize=10
        )
    return _save(fig, path)


# ----------------------------------------------------------------------------- Fig. 5
def _hand_path(value: Any) -> Any:
    """A path array, or the ``hand_m`` of a reach log (duck-typed: no import of gpdmp.reach.controller)."""
    return value.hand_m if hasattr(value, "hand_m") else value


def plot_moving_target(
    static_path_m: Any,
    moving_path_m: Any,
    path: str | os.PathLike[str],
    *,
    target_path_m: Any | None = None,
    projections: bool = False,
    title: str | None = "Hand path: static target (light blue), moving target (red)",
    elev: float = 22.0,
    azim: float = -130.0,
) -> Path:
    """Paper Fig. 5: the hand path for a static target and for a target that moves.

    Parameters
    ----------
    static_path_m
        Hand path (T, 3), metres, of the reach if the object did not move, or a
        :class:`gpdmp.reach.controller.ReachLog` (its ``hand_m``).
    moving_path_m
        Hand path (T', 3), metres, of the reach that tracks the moving object, or
        its ``ReachLog``.
    path
        Output PNG file.
    target_path_m
        Where the object was (K, 3), metres (drawn as black dots); default the
        known rows of the moving log's ``true_target_m`` when a log is given.
    projections
        Three 2-D projections (x-y, x-z, y-z) instead of one 3-D view.
    """
    if target_path_m is None and hasattr(moving_path_m, "true_target_m"):
        known = np.asarray(moving_path_m.true_target_m, dtype=float).reshape(-1, 3)
        target_path_m = known[np.all(np.isfinite(known), axis=1)]
    s = _points(_hand_path(static_path_m), "static_path_m", allow_empty=False) * _CM
    m = _points(_hand_path(moving_path_m), "moving_path_m", allow_empty=False) * _CM
    t = None if target_path_m is None else _points(target_path_m, "target_path_m") * _CM
    if projections:
        fig = _figure(12.0, 4.2)
        pairs = ((0, 1), (0, 2), (1, 2))
        names = "xyz"
        for k, (i, j) in enumerate(pairs):
            ax = fig.add_subplot(1, 3, k + 1)
            ax.plot(s[:, i], s[:, j], color=_LIGHT_BLUE, lw=2.0, label="static target")
            ax.plot(m[:, i], m[:, j], color="red", lw=1.4, label="moving target")
            if t is not None and len(t):
                ax.plot(t[:, i], t[:, j], "k.", ms=3, label="object")
            ax.plot(s[0, i], s[0, j], "go", ms=5, label="start")
            ax.set_xlabel(f"{names[i]} (cm)")
            ax.set_ylabel(f"{names[j]} (cm)")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(alpha=0.3)
            if k == 0:
                ax.legend(fontsize=7)
        if title:
            fig.suptitle(title, fontsize=10)
        return _save(fig, path)
    fig = _figure()
    ax = _axes3d(fig, elev=elev, azim=azim)
    ax.plot(s[:, 0], s[:, 1], s[:, 2], color=_LIGHT_BLUE, lw=2.2, label="static target")
    ax.plot(m[:, 0], m[:, 1], m[:, 2], color="red", lw=1.5, label="moving target")
    every = [s, m]
    if t is not None and len(t):
        ax.plot(t[:, 0], t[:, 1], t[:, 2], "k.", ms=3, label="object")
        every.append(t)
    ax.scatter(
        [s[0, 0]], [s[0, 1]], [s[0, 2]], color="green", s=20, depthshade=False, label="start"
    )
    _equal_3d(ax, np.concatenate(every))
    ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return _save(fig, path)
