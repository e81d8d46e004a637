"""The basis functions of the forcing term (eq. 8), its features, the default gains."""

from __future__ import annotations

import itertools
import math
from functools import lru_cache
from typing import Any

import numpy as np

from gpdmp.core.dmp.checks import _readonly

DEFAULT_ALPHA_Z = 25.0
#: x(tau) = 0.01 at the end of the movement, as movement_primitives does.
DEFAULT_ALPHA_X = math.log(100.0)
DEFAULT_ALPHA_G = 10.0
FORMAT_VERSION = 1
_TINY = 1e-300  # keeps sum(psi) > 0 where every basis function underflows

# --------------------------------------------------------------------------- profiles


def minimum_jerk(u: Any) -> np.ndarray:
    """The minimum-jerk phase ``s(u) = 10 u^3 - 15 u^4 + 6 u^5`` (Flash and Hogan 1985).

    ``u`` is normalized time (any shape; clipped to [0, 1]); ``s`` rises from 0
    to 1 with zero velocity and acceleration at both ends and a bell-shaped
    speed profile, the smooth point-to-point movement the teacher and the
    calibration/vision moves use.
    """
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


# --------------------------------------------------------------------------- basis


@lru_cache(maxsize=64)
def _basis(n_basis: int, alpha_x: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres ``c_i`` and widths ``h_i`` of the basis functions (eq. 8).

    Centres sit at the phase of equally spaced times, ``c_i = exp(-alpha_x (i - 1) /
    (N - 1))``; widths ``h_i = 1 / (c_{i+1} - c_i)^2``, the last copying the one
    before, so neighbouring functions cross at ``exp(-1/4)`` of their peak.
    """
    # plain floats: a handful of numpy calls on N numbers costs more
    if n_basis == 1:
        centres, widths = [1.0], [1.0]
    else:
        step = 1.0 / (n_basis - 1)  # np.linspace(0, 1, N) samples, 1.0 exact at the end
        centres = [math.exp(i * step * -alpha_x) for i in range(n_basis - 1)]
        centres.append(math.exp(-alpha_x))
        widths = [1.0 / (c1 - c0) ** 2 for c0, c1 in itertools.pairwise(centres)]
        widths.append(widths[-1])
    return _readonly(np.array(centres)), _readonly(np.array(widths))


#: exp(e) rounds to exactly 0.0 below this; numpy's exp takes a slow path there
_EXP_ZERO = -746.0
#: design entries below this are dropped (their products would underflow)
_NEGLIGIBLE = 1e-150


def _features_t(x: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Normalised features ``psi_i(x) x / sum_j psi_j(x)`` (eq. 8), transposed: (N, K).

    Computed in place in one (N, K) buffer (rows of length K vectorize; a fresh
    array per step costs page faults on this size), exponents under
    :data:`_EXP_ZERO` set to 0 directly (the value ``exp`` rounds them to).
    """
    e = np.subtract.outer(centres, x)
    np.multiply(e, e, out=e)
    np.multiply(e, -widths[:, None], out=e)
    low = e < _EXP_ZERO
    np.exp(e, out=e, where=~low)
    np.copyto(e, 0.0, where=low)
    # + _TINY: far below the last centre every psi may underflow; f -> 0 there
    total = e.sum(axis=0)
    total += _TINY
    np.divide(x, total, out=total)
    e *= total
    return e


def _features(x: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Normalised features ``psi_i(x) x / sum_j psi_j(x)`` for phases ``x``, shape (K, N).

    A transposed (Fortran-ordered) view of :func:`_features_t`.
    """
    return _features_t(x, centres, widths).T
