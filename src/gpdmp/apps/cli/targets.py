"""Checks of a ``--target`` against a skill's workspace, with a hint on a unit mix-up."""

from __future__ import annotations

from typing import Any

UNIT_HINT_FACTOR = 10.0
"""A target this many workspace sizes away (or more) that a unit mix-up (x1000 mm, x100 cm)
would explain gets a hint about its unit."""


def _unit_hint(target_m: Any, workspace: Any) -> str | None:
    """A hint when a target looks typed in millimetres or centimetres, else None.

    A target :data:`UNIT_HINT_FACTOR` (10) workspace sizes or more away from
    the workspace's box that comes within one workspace size of it when divided
    by 1000 (typed in mm) or 100 (typed in cm) is probably in that unit: the
    hint names the unit and the target in metres.

    Parameters
    ----------
    target_m
        The target (3,), as given (meant in metres).
    workspace
        Anything with ``bounds()`` -> (2, 3) (min, max) corners, metres, e.g. a
        :class:`gpdmp.learning.workspace.Workspace`.
    """
    import numpy as np

    x = np.asarray(target_m, dtype=float).reshape(3)
    try:
        lo, hi = np.asarray(workspace.bounds(), dtype=float).reshape(2, 3)
    except (AttributeError, TypeError, ValueError):
        return None
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return None
    size = max(float(np.max(hi - lo)), 0.01)

    def away(p: np.ndarray) -> float:
        return float(np.linalg.norm(np.maximum(lo - p, 0.0) + np.maximum(p - hi, 0.0)))

    if away(x) < UNIT_HINT_FACTOR * size:
        return None
    sd = getattr(workspace, "signed_distance", None)

    def outside(p: np.ndarray) -> float:  # 0 inside; the workspace's own shape when known
        if sd is not None:
            try:
                return max(float(np.asarray(sd(p[None, :]), dtype=float).reshape(-1)[0]), 0.0)
            except (TypeError, ValueError):
                pass
        return away(p)

    centre = 0.5 * (lo + hi)
    unit, scale = min(
        (("mm", 1000.0), ("cm", 100.0)),
        key=lambda u: (outside(x / u[1]), float(np.linalg.norm(x / u[1] - centre))),
    )
    if away(x / scale) > size:
        return None
    metres = " ".join(f"{v:.3f}" for v in x / scale)
    return (
        f"--target is in metres; {' '.join(f'{v:g}' for v in x)} looks like {unit}: "
        f"did you mean --target {metres}?"
    )


CAMERA_BIAS_MARGIN_M = 0.1
"""The up-front workspace check's tolerance for a camera-trained skill, metres: its workspace
is where the cameras see the demonstrated endpoints (the paper's bias: ~6 cm off the true
ones), the target is a true position; the controller checks the seen target during the run."""


def _workspace_problem(skill: Any, points_m: Any, margin_m: float = 0.0) -> str | None:
    """Why a target (or the first of a path's waypoints) is outside the skill's workspace, or None.

    ``margin_m``: a target at most this far outside is let through.
    """
    import numpy as np

    pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
    dist = np.asarray(skill.workspace.signed_distance(pts), dtype=float).reshape(-1)
    outside = np.flatnonzero(~(dist <= margin_m))
    if outside.size == 0:
        return None
    i = int(outside[0])
    lo, hi = np.asarray(skill.workspace.bounds(), dtype=float)
    which = "--target" if len(pts) == 1 else f"waypoint {i + 1} of --moving"
    message = (
        "{} ({:.3f}, {:.3f}, {:.3f}) m is {:.0f} mm outside the skill's workspace "
        "(box ({:.3f}, {:.3f}, {:.3f}) .. ({:.3f}, {:.3f}, {:.3f}) m)".format(
            which, *pts[i], float(dist[i]) * 1e3, *lo, *hi
        )
    )
    hint = _unit_hint(pts[i], skill.workspace)
    return f"{message}; {hint}" if hint else f"{message}; pass --extrapolate to reach for it anyway"
