"""The integrators of the linear part (one 2x2 step per joint) and the goal filters."""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg
import scipy.ndimage

from gpdmp.core.dmp.checks import _readonly
from gpdmp.errors import DMPError

# --------------------------------------------------------------------------- integrators


class _Discretization(NamedTuple):
    """One step of the linear part: ``s' = A s + G0 u0 + Gh uh + G1 u1`` (s = (y, z)).

    ``taps`` (2, n_taps): the recursion ``q_{k+2} - tr q_{k+1} + det q_k`` of each
    row q of s on ``u_k, [u_{k+1/2},] u_{k+1}, [u_{k+3/2},] u_{k+2}``; ``first``
    (2, n_first): ``s_1 - A s_0`` on ``u_0, [u_{1/2},] u_1`` (see :func:`_filter_taps`).
    """

    a: np.ndarray  # (2, 2)
    g0: np.ndarray  # (2,)
    gh: np.ndarray  # (2,)
    g1: np.ndarray  # (2,)
    euler_phase: bool  # phase by eq. 14 (x *= 1 - alpha_x r) instead of exactly
    uses_midpoint: bool
    taps: np.ndarray  # (2, n_taps)
    first: np.ndarray  # (2, n_first)
    tr: float
    det: float


_Vec2 = tuple[float, float]
_Mat2 = tuple[float, float, float, float]  # row-major (m00, m01, m10, m11)


def _mv2(p: _Mat2, v: _Vec2) -> _Vec2:
    return (p[0] * v[0] + p[1] * v[1], p[2] * v[0] + p[3] * v[1])


def _make_discretization(
    a: _Mat2, g0: _Vec2, gh: _Vec2, g1: _Vec2, euler_phase: bool, uses_midpoint: bool
) -> _Discretization:
    """Assemble a discretization and the taps of its second-order recursion.

    By Cayley-Hamilton, ``A^2 - tr A + det I = 0``, so each row q of
    ``s_{k+1} = A s_k + w_k`` obeys ``q_{k+2} - tr q_{k+1} + det q_k = e^T w_{k+1}
    + e^T (A - tr I) w_k``: a short FIR of the input samples. Plain float
    arithmetic (2x2 numpy products cost more than the maths).
    """
    tr = a[0] + a[3]
    det = a[0] * a[3] - a[1] * a[2]
    b = (a[0] - tr, a[1], a[2], a[3] - tr)
    bg0, bg1 = _mv2(b, g0), _mv2(b, g1)
    if uses_midpoint:
        bgh = _mv2(b, gh)
        n_taps, n_first = 5, 3
        rows = (
            (bg0[0], bgh[0], g0[0] + bg1[0], gh[0], g1[0]),
            (bg0[1], bgh[1], g0[1] + bg1[1], gh[1], g1[1]),
            (g0[0], gh[0], g1[0], g0[1], gh[1], g1[1]),
        )
    else:
        n_taps, n_first = 3, 2
        rows = (
            (bg0[0], g0[0] + bg1[0], g1[0]),
            (bg0[1], g0[1] + bg1[1], g1[1]),
            (g0[0], g1[0], g0[1], g1[1]),
        )
    # one read-only buffer, everything else views of it (numpy calls dominate here)
    buf = _readonly(np.array(a + g0 + gh + g1 + rows[0] + rows[1] + rows[2]))
    k = 10 + 2 * n_taps
    return _Discretization(
        a=buf[:4].reshape(2, 2),
        g0=buf[4:6],
        gh=buf[6:8],
        g1=buf[8:10],
        euler_phase=euler_phase,
        uses_midpoint=uses_midpoint,
        taps=buf[10:k].reshape(2, n_taps),
        first=buf[k : k + 2 * n_first].reshape(2, n_first),
        tr=float(tr),
        det=float(det),
    )


def _system(alpha_z: float, beta_z: float) -> tuple[np.ndarray, np.ndarray]:
    """``ds/dsigma = M s + B u`` in scaled time ``sigma = t / tau`` (eqs. 10-11)."""
    m = np.array([[0.0, 1.0], [-alpha_z * beta_z, -alpha_z]])
    b = np.array([0.0, 1.0])
    return m, b


def _euler(r: float, alpha_z: float, beta_z: float) -> _Discretization:
    # z' = z + r (-ab y - a z + u0);  y' = y + r z'   (eqs. 15-16 in order)
    ab = alpha_z * beta_z
    a = (1.0 - r * r * ab, r * (1.0 - r * alpha_z), -r * ab, 1.0 - r * alpha_z)
    zero = (0.0, 0.0)
    return _make_discretization(a, (r * r, r), zero, zero, True, False)


def _rk4(r: float, alpha_z: float, beta_z: float) -> _Discretization:
    # M = [[0, 1], [-ab, -alpha_z]], B = (0, 1); A = sum_{k<=4} (r M)^k / k!
    # by Horner, P <- c I + (r M) P, written out (r M has a zero corner).
    ab = alpha_z * beta_z
    q10, q11 = r * -ab, r * -alpha_z  # second row of r M; first row (0, r)
    p00, p01, p10, p11 = 1.0 / 6, r / 24, q10 / 24, 1.0 / 6 + q11 / 24
    for c in (0.5, 1.0, 1.0):
        p00, p01, p10, p11 = (
            c + r * p10,
            r * p11,
            q10 * p00 + q11 * p10,
            c + (q10 * p01 + q11 * p11),
        )
    a = (p00, p01, p10, p11)
    # Contribution of each input sample, by linearity of the four stages;
    # M (v0, v1) = (v1, -ab v0 - alpha_z v1).
    h = r / 2
    k2 = (h, -alpha_z * h)
    k3 = (h * k2[1], -ab * (h * k2[0]) - alpha_z * (h * k2[1]))
    k4 = (r * k3[1], -ab * (r * k3[0]) - alpha_z * (r * k3[1]))
    c = r / 6
    g0 = (c * (2 * k2[0] + 2 * k3[0] + k4[0]), c * (1.0 + 2 * k2[1] + 2 * k3[1] + k4[1]))
    k3h0, k3h1 = k2[0], k2[1] + 1.0
    k4h = (r * k3h1, -ab * (r * k3h0) - alpha_z * (r * k3h1))
    gh = (c * (2 * k3h0 + k4h[0]), c * (2.0 + 2 * k3h1 + k4h[1]))
    return _make_discretization(a, g0, gh, (0.0, c), False, True)


def _exact(r: float, alpha_z: float, beta_z: float) -> _Discretization:
    # Van Loan: expm of [[M, B, 0], [0, 0, 1], [0, 0, 0]] r gives the integrals
    # of e^{M (r - s)} B against 1 and s / r (input linear over the step).
    m, b = _system(alpha_z, beta_z)
    big = np.zeros((4, 4))
    big[:2, :2] = m * r
    big[:2, 2] = b * r
    big[2, 3] = 1.0
    e = scipy.linalg.expm(big)
    a = e[:2, :2]
    gamma0 = e[:2, 2]  # int_0^r e^{M(r-s)} B ds
    gamma1 = e[:2, 3]  # int_0^r e^{M(r-s)} B s/r ds
    g0 = gamma0 - gamma1
    return _make_discretization(
        (float(a[0, 0]), float(a[0, 1]), float(a[1, 0]), float(a[1, 1])),
        (float(g0[0]), float(g0[1])),
        (0.0, 0.0),
        (float(gamma1[0]), float(gamma1[1])),
        False,
        False,
    )


#: Integrator name -> function ``(r = dt / tau, alpha_z, beta_z) -> discretization``.
INTEGRATORS: dict[str, Callable[[float, float, float], _Discretization]] = {
    "euler": _euler,
    "rk4": _rk4,
    "exact": _exact,
}


@lru_cache(maxsize=256)
def _discretization(name: str, r: float, alpha_z: float, beta_z: float) -> _Discretization:
    return INTEGRATORS[name](r, alpha_z, beta_z)


def _check_integrator(name: Any) -> str:
    if name not in INTEGRATORS:
        raise DMPError(f"unknown integrator {name!r}; choose one of {sorted(INTEGRATORS)}")
    return str(name)


# --------------------------------------------------------------------------- goal filters

#: Goal filter name -> description. ``"none"`` switches the goal at once,
#: ``"first"`` is ``tau g' = alpha_g (g_target - g)`` (Ijspeert et al. 2013),
#: ``"second"`` is the critically damped ``tau^2 g'' = alpha_g^2 (g_target - g) -
#: 2 alpha_g tau g'``, which also keeps the jerk continuous.
GOAL_FILTERS: dict[str, str] = {
    "none": "the goal jumps to the new value at once",
    "first": "tau g' = alpha_g (g_target - g)",
    "second": "tau^2 g'' = alpha_g^2 (g_target - g) - 2 alpha_g tau g'",
}
