"""Hyperparameter fit of one output group: L-BFGS-B on the log marginal likelihood.

The objective is the log marginal likelihood (R&W eq. 5.8) plus the optional
log-normal priors, with its analytic gradient (R&W eq. 5.9), maximised over
``theta = [log sf, log sn, log l_1, ..., log l_D]`` within the bounds, from the
given start and seeded log-uniform restarts.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.optimize import minimize

from gpdmp.core._gp.linalg import _lml_grad
from gpdmp.core.gp_params import GPBounds, GPPriors
from gpdmp.errors import GPError


def log_bounds(bounds: GPBounds, D: int) -> np.ndarray:
    """Bounds of theta (D + 2, 2) in log space."""
    ls = np.tile(np.log(bounds.lengthscale), (D, 1))
    return np.vstack([np.log(bounds.signal_std), np.log(bounds.noise_std), ls])


def log_prior(priors: GPPriors | None, theta: np.ndarray) -> tuple[float, np.ndarray]:
    """Log density of the priors at theta and its gradient (zero without priors)."""
    lp, g = 0.0, np.zeros_like(theta)
    if priors is None:
        return lp, g
    for sl, prior in (
        (slice(0, 1), priors.signal_std),
        (slice(1, 2), priors.noise_std),
        (slice(2, None), priors.lengthscale),
    ):
        if prior is not None:
            v, d = prior.log_density(theta[sl])
            lp += v
            g[sl] = d
    return lp, g


def _starts(gp: Any, theta0: np.ndarray, bounds: np.ndarray) -> list[np.ndarray]:
    """The first start (clipped) and the seeded restarts."""
    rng = np.random.default_rng(gp.seed)
    # restart box: sf in [0.3, 3], sn in [1e-3, 0.3], l in [0.1, 10] x input spread
    box = np.vstack(
        [
            np.log([0.3, 3.0]),
            np.log([1e-3, 0.3]),
            np.log(gp._spread_n)[:, None] + np.log([0.1, 10.0]),
        ]
    )
    box[:, 0] = np.clip(box[:, 0], bounds[:, 0], bounds[:, 1])
    box[:, 1] = np.clip(box[:, 1], bounds[:, 0], bounds[:, 1])
    starts = [np.clip(theta0, bounds[:, 0], bounds[:, 1])]
    starts += [rng.uniform(box[:, 0], box[:, 1]) for _ in range(gp.n_restarts)]
    return starts


def optimize_group(
    gp: Any, Ys: np.ndarray, theta0: np.ndarray, name: str, D2: np.ndarray
) -> tuple[np.ndarray, int]:
    """Best theta of one group from every start, and the L-BFGS-B iterations spent.

    ``gp`` supplies the options (``bounds``, ``priors``, ``seed``, ``n_restarts``,
    ``max_iter``, ``kernel``) and the input spread; ``D2`` holds the squared
    differences of the normalised inputs (shared by every group).
    """
    bounds = log_bounds(gp.bounds, D2.shape[0])
    Ys = np.ascontiguousarray(Ys)
    scale = float(Ys.size)  # objective per output value keeps L-BFGS-B tolerances sane
    kernel = gp.kernel

    def objective(theta: np.ndarray) -> tuple[float, np.ndarray]:
        lml, g = _lml_grad(theta, D2, Ys, True, kernel)
        lp, gp_ = log_prior(gp.priors, theta)
        return -(lml + lp) / scale, -(g + gp_) / scale

    best_f, best_x, n_iter = math.inf, None, 0
    for x0 in _starts(gp, theta0, bounds):
        try:
            res = minimize(
                objective,
                x0,
                jac=True,
                method="L-BFGS-B",
                bounds=bounds,
                options={"maxiter": gp.max_iter},
            )
        except GPError:
            continue
        n_iter += int(res.nit)
        if np.isfinite(res.fun) and res.fun < best_f:
            best_f, best_x = float(res.fun), np.asarray(res.x)
    if best_x is None:
        raise GPError(f"group {name!r}: hyperparameter optimization failed from every start")
    return best_x, n_iter
