"""Discrete dynamic movement primitives for D degrees of freedom at once.

The formulation is the paper's (eqs. 6-11) with the forcing term in the
Ijspeert normalised form and *no* ``(g - y0)`` scaling::

    tau z' = alpha_z (beta_z (g - y) - z) + f(x)          (eq. 10)
    tau y' = z                                             (eq. 11)
    tau x' = -alpha_x x,  x(0) = 1                         (eq. 9)
    f(x)   = sum_i w_i psi_i(x) x / sum_i psi_i(x)         (eq. 8, normalised)
    psi_i  = exp(-h_i (x - c_i)^2)

Without the ``(g - y0)`` factor the forcing term is expressed in joint units
(rad), so the fitted weights are a *linear* function of the demonstrated
positions: demonstrations with nearby goals give nearby weights, which is what
a regressor needs to interpolate them, and nothing blows up or mirrors when
``g`` is close to ``y0``.

Everything is vectorized over the D joints; the gains are shared by all joints,
so the linear part of the system is one 2x2 matrix for every joint.

Integrators (registry :data:`INTEGRATORS`) all reduce, for this linear system
with a known input, to ``s_{k+1} = A s_k + G0 u(t_k) + Gh u(t_k + h/2) +
G1 u(t_k + h)`` with ``s = (y, z)`` and ``u = alpha_z beta_z g + f(x)``:

* ``"euler"``: the paper's eqs. 14-16 with an explicit step ``h``, evaluated in
  the paper's order (the y update uses the z just computed: semi-implicit
  Euler), phase by eq. 14, forcing at the phase of the start of the step.
* ``"rk4"``: classic Runge-Kutta 4 with the phase taken at the right times
  (start, middle and end of the step; the phase is integrated exactly).
* ``"exact"``: the exact discretization of the linear system (matrix
  exponential), the input taken linear over each step.

A vectorized rollout therefore runs as a second-order IIR filter
(:func:`scipy.signal.lfilter`) instead of a Python loop; the step-by-step
:class:`DMPRunner` uses the same matrices, so both agree to round-off.

Fitting (:meth:`DMP.fit`) uses the same recursion backwards: the rollout of the
chosen integrator at the demonstration's own rate obeys
``y_{k+2} - tr(A) y_{k+1} + det(A) y_k = (FIR of u)_k``, linear in the weights,
so the weights are the ridge solution of one equation per sample on the
recorded positions: no velocity or acceleration is estimated, and the chosen
integrator reproduces the demonstration to the accuracy of the basis (fit and
integrate consistently). The demonstration is taken to rest at its goal for
half a duration more (zero-forcing rows), so nothing pushes the DMP off the
goal after ``tau``.
"""

from __future__ import annotations

import itertools
import json
import math
import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg
import scipy.ndimage

from gpdmp._io import atomic_write, atomic_write_text, load_json, load_npz
from gpdmp.errors import DMPError

__all__ = [
    "DEFAULT_ALPHA_Z",
    "DMP",
    "GOAL_FILTERS",
    "INTEGRATORS",
    "MAX_ROLLOUT_STEPS",
    "DMPRunner",
    "DMPState",
    "Trajectory",
    "minimum_jerk",
]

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


# --------------------------------------------------------------------------- validation


def _as_float(value: Any, name: str, *, positive: bool = False) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise DMPError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(out):
        raise DMPError(f"{name} must be finite, got {out}")
    if positive and out <= 0.0:
        raise DMPError(f"{name} must be positive, got {out}")
    return out


def _as_vector(value: Any, name: str, n_dims: int | None = None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DMPError(f"{name} must be an array of numbers") from exc
    if arr.ndim == 0 and n_dims is not None:
        arr = np.full(n_dims, float(arr))
    if arr.ndim != 1 or arr.size == 0:
        raise DMPError(f"{name} must have shape (D,), got shape {arr.shape}")
    if n_dims is not None and arr.shape[0] != n_dims:
        raise DMPError(f"{name} must have shape ({n_dims},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DMPError(f"{name} contains NaN or inf")
    return arr


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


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


# --------------------------------------------------------------------------- derivatives


@lru_cache(maxsize=32)
def _savgol_tables(window: int, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Savitzky-Golay coefficients for value, 1st and 2nd derivative (unit step).

    Returns ``centre`` (w, 3) for interior samples and ``head``/``tail`` (m, w, 3)
    for the first/last ``m = w // 2`` samples, where the polynomial fitted to the
    first/last window is evaluated off-centre (scipy's ``mode="interp"``).
    """
    half = window // 2
    offsets = np.arange(window, dtype=float) - half
    q = np.arange(order + 1)
    pinv = np.linalg.pinv(offsets[:, None] ** q)  # (p+1, w): samples -> polynomial

    def evaluation(at: np.ndarray) -> np.ndarray:
        ev = np.zeros((at.size, order + 1, 3))
        ev[:, :, 0] = at[:, None] ** q
        ev[:, 1:, 1] = q[1:] * at[:, None] ** (q[1:] - 1)
        ev[:, 2:, 2] = q[2:] * (q[2:] - 1) * at[:, None] ** (q[2:] - 2)
        return np.einsum("kqd,qw->kwd", ev, pinv)

    centre = evaluation(np.zeros(1))[0]
    head = evaluation(offsets[:half])
    tail = evaluation(offsets[half + 1 :])
    return _readonly(centre), _readonly(head), _readonly(tail)


def _savgol(y: np.ndarray, window: int, order: int, combo: np.ndarray) -> np.ndarray:
    """``combo[0] y + combo[1] y' + combo[2] y''`` by Savitzky-Golay (unit step), (T, D).

    One correlation (:func:`scipy.ndimage.correlate1d`) for the interior, the
    off-centre polynomial fits for the first and last ``window // 2`` samples.
    """
    centre, head, tail = _savgol_tables(window, order)
    half = window // 2
    n = y.shape[0]
    out = np.empty_like(y)
    kernel = centre @ combo
    out[half : n - half] = scipy.ndimage.correlate1d(y, kernel, axis=0)[half : n - half]
    out[:half] = (head @ combo) @ y[:window]
    out[n - half :] = (tail @ combo) @ y[n - window :]
    return out


# --------------------------------------------------------------------------- fitting

#: Rows appended after the end of the demonstration, as a fraction of its
#: samples: the demonstration is taken to rest at its goal afterwards, so the
#: late basis functions do not push the DMP off the goal after ``tau``.
_TAIL_FRACTION = 0.5


def _solve(gram: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``gram^-1 rhs`` by LAPACK ``gesv`` (LU), without numpy.linalg's wrapper cost."""
    _, _, out, info = scipy.linalg.lapack.dgesv(gram, rhs)
    if info != 0:  # only with regularization=0 and a rank-deficient design
        raise DMPError("the fit's least-squares system is singular; use regularization > 0")
    return out


class _FitOperator(NamedTuple):
    """Everything of a fit that does not depend on the positions."""

    design_t: np.ndarray  # (N, rows): M^T
    gram: np.ndarray  # (N, N): M^T M + lambda I
    a00: float
    tr: float
    det: float
    first_sum: float  # sum of the taps of the first equation
    taps_sum: float  # sum of the taps of the recursion
    n_tail: int


def _filter_taps(disc: _Discretization) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Taps of ``y_{k+2} - tr y_{k+1} + det y_k`` (and the z row) on the input samples.

    Returns ``taps`` (2, n_taps) on ``u_k, [u_{k+1/2},] u_{k+1}, [u_{k+3/2},] u_{k+2}``,
    ``first`` (2, n_first): ``s_1 - A s_0`` on ``u_0, [u_{1/2},] u_1``, and tr, det of A
    (computed once with the discretization, :func:`_make_discretization`).
    """
    return disc.taps, disc.first, disc.tr, disc.det


@lru_cache(maxsize=64)
def _fit_operator(
    n_samples: int,
    n_basis: int,
    alpha_x: float,
    regularization: float,
    integrator: str,
    alpha_z: float,
    beta_z: float,
) -> _FitOperator:
    """Least-squares operator of a fit consistent with ``integrator`` at the demo's rate.

    The rollout of ``integrator`` at the demo's step ``r = dt / tau = 1 / (T - 1)``
    makes the positions obey ``y_1 - A_00 y_0 = first . u`` (start at rest) and
    ``y_{k+2} - tr y_{k+1} + det y_k = taps . u`` (see :func:`_linear_rollout`), with
    ``u = alpha_z beta_z g + Phi w``: linear equations in the weights ``w``, one
    row per sample, solved by ridge regression. The phase at every input sample is
    ``exp(-alpha_x j r / sub)`` (eq. 9 solved; ``sub = 2`` with a midpoint), or
    ``(1 - alpha_x r)^j`` for Euler (eq. 14). Depends only on the sample count,
    not on ``dt``.
    """
    steps = n_samples - 1
    r = 1.0 / steps
    disc = _discretization(integrator, r, alpha_z, beta_z)
    taps, first, tr, det = _filter_taps(disc)
    n_tail = round(_TAIL_FRACTION * steps)
    n_total = n_samples + n_tail
    sub = 2 if disc.uses_midpoint else 1
    n_rows = n_total - 1
    # input samples 0, 1/2, 1, ... (sub = 2), one more with a midpoint so that
    # the (whole, half) pairs reshape without a copy
    j = np.arange(sub * n_rows + sub)
    # same expression as the rollout's (:func:`_compute_rollout_features`)
    r_sub = r / sub
    x = (1.0 - alpha_x * r_sub) ** j if disc.euler_phase else np.exp(-alpha_x * r_sub * j)
    centres, widths = _basis(n_basis, alpha_x)
    phi_t = _readonly(_features_t(x, centres, widths))  # (N, input samples)
    # the first rollout at the demo's rate and duration uses the same features
    n_points = sub * steps + 1
    if n_points <= _MAX_CACHED_POINTS:
        _rollout_features_cached.seed(
            (n_points, r_sub, alpha_x, n_basis, disc.euler_phase),
            (phi_t[:, :n_points].T, _readonly(x)[:n_points]),
        )
    # design^T (N, rows): row 0 is the first step, row 1 + i the recursion at
    # sample i, sum_k taps_k phi(input sample sub i + k); no (rows, taps, N) stack.
    design_t = np.empty((n_basis, n_rows))
    design_t[:, 0] = phi_t[:, : first.shape[1]] @ first[0]
    body = design_t[:, 1:]
    t = taps[0]
    if sub == 2:
        # taps on samples i, i + 1/2 | i + 1, i + 3/2 | i + 2: one product with
        # the (whole, half) pairs, then two shifted sums
        pairs = phi_t.reshape(n_basis, n_rows + 1, 2)
        both = (phi_t.reshape(-1, 2) @ np.array([[t[0], t[2]], [t[1], t[3]]])).reshape(pairs.shape)
        np.add(both[:, :-2, 0], both[:, 1:-1, 1], out=body)
        if t[4] != 0.0:  # the y row of RK4 has no end-of-step input
            body += t[4] * pairs[:, 2:, 0]
    else:
        coefs = t.tolist()
        np.multiply(phi_t[:, : n_rows - 1], coefs[0], out=body)
        scratch = np.empty_like(body)
        for k in (1, 2):
            np.multiply(phi_t[:, k : k + n_rows - 1], coefs[k], out=scratch)
            body += scratch
    # Entries under 1e-150 (far tails of the basis) only make the products
    # below underflow, which x86 runs ~4x slower; they change no sum.
    np.copyto(design_t, 0.0, where=np.abs(design_t) < _NEGLIGIBLE)
    gram = design_t @ design_t.T
    diagonal = gram.reshape(-1)[:: n_basis + 1]  # a view
    diagonal += regularization * float(diagonal.sum()) / n_basis  # trace
    # The solve happens per fit, on D right-hand sides: LAPACK is much slower
    # on the (N, rows) right-hand side of an explicit ridge operator.
    return _FitOperator(
        design_t=_readonly(design_t),
        gram=_readonly(gram),
        a00=float(disc.a[0, 0]),
        tr=tr,
        det=det,
        first_sum=float(first[0].sum()),
        taps_sum=float(taps[0].sum()),
        n_tail=n_tail,
    )


# --------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A rollout with its derivatives, all sampled at ``t`` (s).

    Attributes
    ----------
    t : (K,) times in seconds from the start.
    y : (K, D) positions (rad). ``yd`` (rad/s) and ``ydd`` (rad/s^2) are the
        velocity ``z / tau`` and the acceleration of eq. 10 at each sample.
    x : (K,) phase. ``goal`` : (K, D) the (filtered) goal used at each sample.
    """

    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    x: np.ndarray
    goal: np.ndarray


@dataclass(frozen=True, eq=False)
class DMPState:
    """A snapshot of a running DMP (see :meth:`DMPRunner.state`).

    ``t`` time (s), ``x`` phase, ``y`` positions (rad), ``z`` scaled velocity
    ``tau y'`` (rad), ``goal`` the filtered goal and ``goal_rate`` its scaled
    rate ``tau g'`` (rad), ``target`` the goal being approached (rad).
    """

    t: float
    x: float
    y: np.ndarray
    z: np.ndarray
    goal: np.ndarray
    goal_rate: np.ndarray
    target: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python dict (JSON-ready)."""
        return {
            "t": self.t,
            "x": self.x,
            "y": self.y.tolist(),
            "z": self.z.tolist(),
            "goal": self.goal.tolist(),
            "goal_rate": self.goal_rate.tolist(),
            "target": self.target.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DMPState:
        """Inverse of :meth:`to_dict`."""
        try:
            y = _as_vector(data["y"], "y")
            n = y.size
            return cls(
                t=_as_float(data["t"], "t"),
                x=_as_float(data["x"], "x"),
                y=y,
                z=_as_vector(data["z"], "z", n),
                goal=_as_vector(data["goal"], "goal", n),
                goal_rate=_as_vector(data["goal_rate"], "goal_rate", n),
                target=_as_vector(data["target"], "target", n),
            )
        except KeyError as exc:
            raise DMPError(f"DMP state dict is missing the key {exc.args[0]!r}") from exc


# --------------------------------------------------------------------------- the DMP


@dataclass(frozen=True, eq=False)
class DMP:
    """A discrete DMP for D joints (paper eqs. 6-11), immutable.

    Parameters
    ----------
    y0 : (D,) start positions (rad).
    goal : (D,) goal, the attractor ``g`` of eq. 10 (rad).
    duration : movement duration ``tau`` (s), eq. 9-11.
    weights : (N, D) forcing-term weights ``w_i`` per joint (eq. 8), in rad
        (no ``(g - y0)`` scaling).
    alpha_z, beta_z : gains of eq. 10; ``beta_z`` defaults to ``alpha_z / 4``
        (critical damping).
    alpha_x : phase decay of eq. 9; default ``ln 100`` so that ``x(tau) = 0.01``.
    integrator : the integrator the weights are consistent with (the default of
        :meth:`rollout`); see :meth:`fit`.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 1.0, 121)[:, None]
    >>> demo = 0.5 * (10 * t**3 - 15 * t**4 + 6 * t**5)
    >>> dmp = DMP.fit(demo, dt=1 / 120)
    >>> bool(np.abs(dmp.rollout(1 / 120) - demo).max() < 1e-4)
    True
    """

    y0: np.ndarray
    goal: np.ndarray
    duration: float
    weights: np.ndarray
    alpha_z: float = DEFAULT_ALPHA_Z
    beta_z: float | None = None
    alpha_x: float = DEFAULT_ALPHA_X
    integrator: str = "rk4"
    _centres: np.ndarray = field(init=False, repr=False)
    _widths: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        y0 = _readonly(_as_vector(self.y0, "y0"))
        n_dims = y0.size
        goal = _readonly(_as_vector(self.goal, "goal", n_dims))
        try:
            weights = np.array(self.weights, dtype=float)
        except (TypeError, ValueError) as exc:
            raise DMPError("weights must be an array of numbers") from exc
        if weights.ndim != 2 or weights.shape[1] != n_dims or weights.shape[0] < 1:
            raise DMPError(f"weights must have shape (N, {n_dims}), got shape {weights.shape}")
        if not np.all(np.isfinite(weights)):
            raise DMPError("weights contain NaN or inf")
        alpha_z = _as_float(self.alpha_z, "alpha_z", positive=True)
        beta_z = alpha_z / 4 if self.beta_z is None else self.beta_z
        set_ = object.__setattr__
        set_(self, "y0", y0)
        set_(self, "goal", goal)
        set_(self, "duration", _as_float(self.duration, "duration", positive=True))
        set_(self, "weights", _readonly(weights))
        set_(self, "alpha_z", alpha_z)
        set_(self, "beta_z", _as_float(beta_z, "beta_z", positive=True))
        set_(self, "alpha_x", _as_float(self.alpha_x, "alpha_x", positive=True))
        set_(self, "integrator", _check_integrator(self.integrator))
        centres, widths = _basis(weights.shape[0], self.alpha_x)
        set_(self, "_centres", centres)
        set_(self, "_widths", widths)

    # ------------------------------------------------------------------ properties

    @property
    def n_dims(self) -> int:
        """Number of joints D."""
        return self.y0.size

    @property
    def n_basis(self) -> int:
        """Number of basis functions N per joint."""
        return self.weights.shape[0]

    # ------------------------------------------------------------------ learning

    @classmethod
    def fit(
        cls,
        positions: Any,
        dt: float,
        n_basis: int = 25,
        *,
        integrator: str = "rk4",
        alpha_z: float = DEFAULT_ALPHA_Z,
        beta_z: float | None = None,
        alpha_x: float = DEFAULT_ALPHA_X,
        regularization: float = 1e-9,
        window: int | None = None,
        order: int = 3,
    ) -> DMP:
        """Learn a DMP from one demonstration.

        Parameters
        ----------
        positions : (T, D) joint positions (rad) sampled every ``dt``.
        dt : sampling period (s). The duration is ``tau = (T - 1) dt``; ``y0`` and
            ``goal`` are the first and last samples.
        n_basis : N basis functions per joint (the paper uses 25).
        integrator : the integrator the DMP will be played with (``"rk4"``,
            ``"exact"`` or ``"euler"``), stored as the DMP's default. The weights
            are fitted so that *this* integrator, run at the demonstration's own
            rate, reproduces the demonstration: its rollout obeys the linear
            recursion ``y_{k+2} - tr(A) y_{k+1} + det(A) y_k = sum_j c_j u_j``
            (``u = alpha_z beta_z g + f(x)``, eq. 10 discretized), so the weights
            solve a least-squares problem on the positions themselves. No
            derivative is estimated: the second difference of the recording is
            matched by a 25-function forcing term, which averages the noise out
            (on the reference demo with 1e-4 rad white noise the Euler fit plays
            back within 4e-5 rad of the clean curve). For ``"rk4"``/``"exact"``
            the result is (to ~1e-5 rad) the continuous DMP, so any accurate
            integrator at any rate and duration plays it; an ``"euler"`` fit is
            exact for Euler at the demonstration's ``dt / tau``.
        alpha_z, beta_z, alpha_x : gains (see :class:`DMP`).
        regularization : ridge factor, relative to the mean diagonal of the
            Gram matrix.
        window, order : optional Savitzky-Golay pre-smoothing of the positions
            (odd window in samples, polynomial order; default no smoothing). With
            smoothing, ``y0`` and ``goal`` are the smoothed first and last samples.

        Returns
        -------
        DMP
            With ``weights`` from regularized least squares, vectorized over
            samples, basis functions and joints.
        """
        y = _check_positions(positions)
        dt = _as_float(dt, "dt", positive=True)
        name = _check_integrator(integrator)
        if isinstance(n_basis, bool) or not isinstance(n_basis, (int, np.integer)):
            raise DMPError(f"n_basis must be an integer, got {n_basis!r}")
        n_basis = int(n_basis)
        if n_basis < 1:
            raise DMPError(f"n_basis must be at least 1, got {n_basis}")
        n_samples = y.shape[0]
        if n_samples < max(n_basis, 3):
            raise DMPError(
                f"demonstration has {n_samples} samples, fewer than the "
                f"{max(n_basis, 3)} needed for {n_basis} basis functions"
            )
        alpha_z = _as_float(alpha_z, "alpha_z", positive=True)
        beta_z = alpha_z / 4 if beta_z is None else _as_float(beta_z, "beta_z", positive=True)
        alpha_x = _as_float(alpha_x, "alpha_x", positive=True)
        regularization = _as_float(regularization, "regularization")
        if regularization < 0:
            raise DMPError(f"regularization must be >= 0, got {regularization}")
        window, order = _check_window(window, order, n_samples)

        steps = n_samples - 1  # tau / dt
        if name == "euler" and alpha_x >= steps:
            raise DMPError(
                f"alpha_x={alpha_x} is too large for an Euler phase with "
                f"{n_samples} samples (needs alpha_x < T - 1)"
            )
        if window is not None:
            y_fit = _savgol(y, window, order, np.array([1.0, 0.0, 0.0]))
        else:
            y_fit = y
        op = _fit_operator(n_samples, n_basis, alpha_x, regularization, name, alpha_z, beta_z)
        goal = y_fit[-1]
        ab = alpha_z * beta_z
        padded = np.empty((n_samples + op.n_tail, y.shape[1]))
        padded[:n_samples] = y_fit
        padded[n_samples:] = goal
        rhs = np.empty((padded.shape[0] - 1, y.shape[1]))
        rhs[0] = y_fit[1] - op.a00 * y_fit[0] - (ab * op.first_sum) * goal
        body = rhs[1:]  # (p2 - tr p1) + det p0 - c g, written in place
        np.multiply(padded[1:-1], op.tr, out=body)
        np.subtract(padded[2:], body, out=body)
        body += op.det * padded[:-2]
        body -= (ab * op.taps_sum) * goal
        return cls._trusted(
            y_fit[0].copy(),
            goal.copy(),
            steps * dt,
            _solve(op.gram, op.design_t @ rhs),
            alpha_z,
            beta_z,
            alpha_x,
            name,
        )

    @classmethod
    def _trusted(
        cls,
        y0: np.ndarray,
        goal: np.ndarray,
        duration: float,
        weights: np.ndarray,
        alpha_z: float,
        beta_z: float,
        alpha_x: float,
        integrator: str,
    ) -> DMP:
        """Build from already validated float arrays (skips ``__post_init__``)."""
        self = object.__new__(cls)
        set_ = object.__setattr__
        set_(self, "y0", _readonly(y0))
        set_(self, "goal", _readonly(goal))
        set_(self, "duration", float(duration))
        set_(self, "weights", _readonly(weights))
        set_(self, "alpha_z", float(alpha_z))
        set_(self, "beta_z", float(beta_z))
        set_(self, "alpha_x", float(alpha_x))
        set_(self, "integrator", integrator)
        centres, widths = _basis(weights.shape[0], float(alpha_x))
        set_(self, "_centres", centres)
        set_(self, "_widths", widths)
        return self

    @classmethod
    def from_parameters(
        cls,
        template: DMP,
        *,
        y0: Any = None,
        goal: Any = None,
        weights: Any = None,
        duration: float | None = None,
    ) -> DMP:
        """A DMP with the gains, basis and integrator of ``template`` and new parameters.

        What a regressor of DMP parameters needs (the skill's GP predicts a goal,
        weights and a duration for every query): each given parameter is checked
        for its shape (``y0`` and ``goal`` (D,), ``weights`` (N, D)) and for
        finite values (``duration`` positive); an omitted one is the template's.
        The gains, the integrator and the basis are the template's, already
        validated, so this is cheaper than the constructor.

        Raises
        ------
        DMPError
            A parameter of the wrong shape, non-finite, or a non-positive duration.
        """
        n_basis, n_dims = template.weights.shape
        start = template.y0 if y0 is None else _as_vector(y0, "y0", n_dims)
        g = template.goal if goal is None else _as_vector(goal, "goal", n_dims)
        if weights is None:
            w = template.weights
        else:
            try:
                w = np.array(weights, dtype=float)
            except (TypeError, ValueError) as exc:
                raise DMPError("weights must be an array of numbers") from exc
            if w.shape != (n_basis, n_dims):
                raise DMPError(f"weights must have shape ({n_basis}, {n_dims}), got {w.shape}")
            if not np.all(np.isfinite(w)):
                raise DMPError("weights contain NaN or inf")
        tau = (
            template.duration
            if duration is None
            else _as_float(duration, "duration", positive=True)
        )
        return cls._trusted(
            start,
            g,
            tau,
            w,
            template.alpha_z,
            template.beta_z,
            template.alpha_x,
            template.integrator,
        )

    # ------------------------------------------------------------------ forcing

    def forcing(self, x: Any) -> np.ndarray:
        """Forcing term ``f(x)`` of eq. 8 (normalised), shape (K, D), for phases ``x``."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        return _features(x, self._centres, self._widths) @ self.weights

    # ------------------------------------------------------------------ rollout

    def trajectory(
        self,
        dt: float,
        duration: float | None = None,
        goal: Any = None,
        *,
        integrator: str | None = None,
        t_end: float | None = None,
        y0: Any = None,
    ) -> Trajectory:
        """Vectorized rollout with velocities and accelerations.

        Parameters
        ----------
        dt : time step (s), any rate.
        duration : ``tau`` (s); default the learned duration. A different value
            plays the same shape faster or slower (temporal scaling).
        goal : (D,) goal (rad); default the learned one.
        integrator : ``"euler"``, ``"rk4"`` or ``"exact"``; default
            :attr:`integrator`.
        t_end : how long to integrate (s), default ``duration``; longer shows the
            convergence to the goal afterwards.
        y0 : (D,) start positions (rad); default the learned ones. The start is
            at rest.

        Returns
        -------
        Trajectory
            Samples at ``t_k = k dt`` for ``k = 0 .. round(t_end / dt)``.

        Raises
        ------
        DMPError
            A non-finite or non-positive ``dt``, ``duration`` or ``t_end``; more than
            :data:`MAX_ROLLOUT_STEPS` steps (``t_end / dt``; the memory of a rollout
            grows with it, about 100 bytes per step and joint); fewer than one step;
            a bad goal, start or integrator; or values so extreme (a duration of
            1e-300 s, a goal of 1e300 rad) that the rollout overflows: a non-finite
            result is never returned.
        """
        dt = _as_float(dt, "dt", positive=True)
        tau = self.duration if duration is None else _as_float(duration, "duration", positive=True)
        t_end = tau if t_end is None else _as_float(t_end, "t_end", positive=True)
        n_steps = _step_count(t_end, dt)
        g = self.goal if goal is None else _as_vector(goal, "goal", self.n_dims)
        start = self.y0 if y0 is None else _as_vector(y0, "y0", self.n_dims)
        name = self.integrator if integrator is None else _check_integrator(integrator)
        r = dt / tau
        disc = _discretization(name, r, self.alpha_z, self.beta_z)
        if disc.euler_phase and self.alpha_x * r >= 1.0:
            raise DMPError(f"dt={dt} s is too large for the Euler phase (needs dt < tau / alpha_x)")
        sub = 2 if disc.uses_midpoint else 1  # input samples per step
        ab = self.alpha_z * self.beta_z
        with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
            # forcing at every input sample
            f, x = _rollout_forcing(
                sub * n_steps + 1,
                r / sub,
                self.alpha_x,
                self.weights,
                disc.euler_phase,
            )
            u = f + ab * g
            y, z = _linear_rollout(disc, u, start)
            f = f[::sub]
            ydd = (ab * (g - y) - self.alpha_z * z + f) / (tau * tau)
            yd = z / tau
            t = np.arange(n_steps + 1) * dt
        for name, arr in (("y", y), ("yd", yd), ("ydd", ydd), ("t", t)):
            if not np.all(np.isfinite(arr)):
                raise DMPError(
                    f"the rollout overflowed (non-finite {name}): dt={dt:.3g} s, "
                    f"duration={tau:.3g} s, t_end={t_end:.3g} s and the goal or start "
                    "are too extreme"
                )
        goals = np.broadcast_to(g, y.shape)
        return Trajectory(t=t, y=y, yd=yd, ydd=ydd, x=x[::sub], goal=goals)

    def rollout(
        self,
        dt: float,
        duration: float | None = None,
        goal: Any = None,
        integrator: str | None = None,
        *,
        t_end: float | None = None,
        y0: Any = None,
    ) -> np.ndarray:
        """Positions (K, D) in rad from the start to the end of ``duration``.

        Same arguments as :meth:`trajectory`, which also returns velocities and
        accelerations.
        """
        return self.trajectory(dt, duration, goal, integrator=integrator, t_end=t_end, y0=y0).y

    def runner(
        self,
        dt: float,
        *,
        duration: float | None = None,
        goal: Any = None,
        integrator: str | None = None,
        goal_filter: str = "first",
        alpha_g: float = DEFAULT_ALPHA_G,
        phase_stop: float = 0.0,
        y0: Any = None,
    ) -> DMPRunner:
        """A :class:`DMPRunner` for a control loop at period ``dt`` (s)."""
        return DMPRunner(
            self,
            dt,
            duration=duration,
            goal=goal,
            integrator=integrator,
            goal_filter=goal_filter,
            alpha_g=alpha_g,
            phase_stop=phase_stop,
            y0=y0,
        )

    # ------------------------------------------------------------------ changes

    def with_params(self, **changes: Any) -> DMP:
        """A copy with some fields changed (``goal=...``, ``duration=...``)."""
        fields = self.to_dict()
        unknown = set(changes) - set(fields)
        if unknown:
            raise DMPError(f"unknown DMP fields {sorted(unknown)}")
        fields.update(changes)
        return DMP.from_dict(fields)

    # ------------------------------------------------------------------ persistence

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python dict (lists and floats); JSON round trip is exact."""
        return {
            "format": "gpdmp.DMP",
            "version": FORMAT_VERSION,
            "y0": self.y0.tolist(),
            "goal": self.goal.tolist(),
            "duration": self.duration,
            "weights": self.weights.tolist(),
            "alpha_z": self.alpha_z,
            "beta_z": self.beta_z,
            "alpha_x": self.alpha_x,
            "integrator": self.integrator,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DMP:
        """Inverse of :meth:`to_dict`; also accepts arrays as values."""
        if not isinstance(data, Mapping):
            raise DMPError(f"a DMP dict must be a mapping, got {type(data).__name__}")
        fmt = data.get("format", "gpdmp.DMP")
        if fmt != "gpdmp.DMP":
            raise DMPError(f"not a gpdmp.DMP dict (format={fmt!r})")
        version = data.get("version", FORMAT_VERSION)
        if version != FORMAT_VERSION:
            raise DMPError(f"unsupported DMP format version {version!r}")
        try:
            return cls(
                y0=data["y0"],
                goal=data["goal"],
                duration=data["duration"],
                weights=data["weights"],
                alpha_z=data.get("alpha_z", DEFAULT_ALPHA_Z),
                beta_z=data.get("beta_z"),
                alpha_x=data.get("alpha_x", DEFAULT_ALPHA_X),
                integrator=data.get("integrator", "rk4"),
            )
        except KeyError as exc:
            raise DMPError(f"DMP dict is missing the key {exc.args[0]!r}") from exc

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`."""
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> DMP:
        """Inverse of :meth:`to_json`."""
        try:  # bounded: deeply nested JSON is an error, not a RecursionError
            data = load_json(text, error_cls=DMPError, what="DMP", allow_nan=True)
        except DMPError as exc:
            raise DMPError(f"invalid DMP JSON: {exc}") from None
        return cls.from_dict(data)

    def save(self, path: str | Path) -> Path:
        """Write to ``.json`` or ``.npz`` (by suffix), atomically (temp file + rename)."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".json", ".npz"):
            raise DMPError(f"DMP files end in .json or .npz, got {path.name!r}")
        if suffix == ".json":
            atomic_write_text(path, self.to_json(), error_cls=DMPError)
        else:
            d = self.to_dict()
            with atomic_write(path, "wb", error_cls=DMPError) as fh:
                np.savez(
                    fh,
                    y0=self.y0,
                    goal=self.goal,
                    weights=self.weights,
                    scalars=np.array([d["duration"], d["alpha_z"], d["beta_z"], d["alpha_x"]]),
                    integrator=np.array(self.integrator),
                    version=np.array(FORMAT_VERSION),
                )
        return path

    @classmethod
    def load(cls, path: str | Path) -> DMP:
        """Read a file written by :meth:`save` (no pickle)."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".json":  # a regular file only, bounded size and depth
            try:
                data = load_json(path, error_cls=DMPError, what="gpdmp DMP file", allow_nan=True)
            except DMPError as exc:
                raise DMPError(f"{path.name} is not a gpdmp DMP file: {exc}") from None
            return cls.from_dict(data)
        if suffix != ".npz":
            raise DMPError(f"DMP files end in .json or .npz, got {path.name!r}")
        npz = load_npz(
            path,
            DMPError,
            "gpdmp DMP file",
            required=("y0", "goal", "weights", "scalars", "integrator", "version"),
        )
        try:
            scalars = npz["scalars"]
            return cls.from_dict(
                {
                    "version": int(npz["version"]),
                    "y0": npz["y0"],
                    "goal": npz["goal"],
                    "weights": npz["weights"],
                    "duration": float(scalars[0]),
                    "alpha_z": float(scalars[1]),
                    "beta_z": float(scalars[2]),
                    "alpha_x": float(scalars[3]),
                    "integrator": str(npz["integrator"]),
                }
            )
        except (KeyError, IndexError, ValueError, TypeError) as exc:
            if isinstance(exc, DMPError):
                raise
            raise DMPError(f"{path.name} is not a gpdmp DMP file: {exc}") from exc

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DMP):
            return NotImplemented
        return (
            np.array_equal(self.y0, other.y0)
            and np.array_equal(self.goal, other.goal)
            and np.array_equal(self.weights, other.weights)
            and self.duration == other.duration
            and self.alpha_z == other.alpha_z
            and self.beta_z == other.beta_z
            and self.alpha_x == other.alpha_x
            and self.integrator == other.integrator
        )

    __hash__ = None  # type: ignore[assignment]


def _check_positions(positions: Any) -> np.ndarray:
    try:
        y = np.array(positions, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DMPError("positions must be an array of numbers of shape (T, D)") from exc
    if y.ndim != 2:
        hint = " (use positions.reshape(-1, 1) for one joint)" if y.ndim == 1 else ""
        raise DMPError(f"positions must have shape (T, D), got shape {y.shape}{hint}")
    if y.shape[1] < 1:
        raise DMPError(f"positions must have at least one joint, got shape {y.shape}")
    if not np.isfinite(y).all():
        bad = ~np.isfinite(y)
        row = int(np.argwhere(bad)[0, 0])
        raise DMPError(
            f"positions contain NaN or inf ({int(bad.sum())} values, first at row {row})"
        )
    return y


def _check_window(window: int | None, order: int, n_samples: int) -> tuple[int | None, int]:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise DMPError(f"Savitzky-Golay order must be an integer >= 1, got {order!r}")
    if window is None:
        return None, int(order)
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)):
        raise DMPError(f"Savitzky-Golay window must be an odd integer, got {window!r}")
    window = int(window)
    if window % 2 == 0 or window <= order or window > n_samples:
        raise DMPError(
            f"Savitzky-Golay window must be odd, > order={order} and <= the "
            f"{n_samples} samples, got {window}"
        )
    return window, int(order)


#: Most steps one rollout (:meth:`DMP.trajectory`, :meth:`DMP.rollout`,
#: :meth:`DMPRunner.run`) may produce: ``t_end / dt`` above it is a DMPError, never a
#: huge allocation. One million steps is 1000 s at 1 kHz (the experiment's movements
#: are about 150 steps); a rollout needs about 100 bytes per step and joint.
MAX_ROLLOUT_STEPS: int = 1_000_000
_MAX_STEPS = MAX_ROLLOUT_STEPS
_MAX_CACHED_POINTS = 5000  # rollout features cached up to this many samples
_FEATURE_CHUNK = 65536  # longer rollouts compute their forcing in chunks of this many samples


def _step_count(t_end: float, dt: float) -> int:
    """``round(t_end / dt)``, checked to be 1 .. :data:`MAX_ROLLOUT_STEPS` (else DMPError)."""
    steps = t_end / dt  # inf for a subnormal dt: refused below, never round(inf)
    if not math.isfinite(steps) or steps > MAX_ROLLOUT_STEPS + 0.5:
        raise DMPError(
            f"t_end / dt = {t_end:.6g} s / {dt:.6g} s = {steps:.3g} steps is more than the "
            f"{MAX_ROLLOUT_STEPS} steps a rollout may have (gpdmp.core.dmp.MAX_ROLLOUT_STEPS): "
            "use a larger dt or a shorter t_end"
        )
    n_steps = round(steps)
    if n_steps < 1:
        raise DMPError(f"t_end={t_end:.6g} s is shorter than one step dt={dt:.6g} s")
    return n_steps


class _SeedableCache:
    """An LRU cache like :func:`functools.lru_cache` that can also be given values.

    :func:`_fit_operator` computes the features of the demonstration's own time
    grid anyway; it hands them to the rollout cache, so the first rollout after
    a fit at the demo's rate and duration does not compute them again.
    """

    def __init__(self, fn: Callable[..., Any], maxsize: int) -> None:
        self.__wrapped__ = fn
        self.__doc__ = fn.__doc__
        self._maxsize = maxsize
        self._data: OrderedDict[tuple, Any] = OrderedDict()
        self._lock = threading.Lock()

    def __call__(self, *key: Any) -> Any:
        with self._lock:
            if key in self._data:
                self._data.move_to_end(key)
                return self._data[key]
        value = self.__wrapped__(*key)
        self.seed(key, value)
        return value

    def seed(self, key: tuple, value: Any) -> None:
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self._maxsize:
                self._data.popitem(last=False)

    def cache_clear(self) -> None:
        with self._lock:
            self._data.clear()


def _compute_rollout_features(
    n_points: int, r: float, alpha_x: float, n_basis: int, euler: bool
) -> tuple[np.ndarray, np.ndarray]:
    k = np.arange(n_points)
    x = (1.0 - alpha_x * r) ** k if euler else np.exp(-alpha_x * r * k)
    centres, widths = _basis(n_basis, alpha_x)
    return _readonly(_features(x, centres, widths)), _readonly(x)


_rollout_features_cached = _SeedableCache(_compute_rollout_features, maxsize=16)


def _rollout_features(
    n_points: int, r: float, alpha_x: float, n_basis: int, euler: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Features (K, N) and phases (K,) at ``n_points`` samples ``r`` of scaled time apart.

    Cached for rollouts up to 5000 samples (same rate and duration again: only a
    matrix product is left).
    """
    if n_points <= _MAX_CACHED_POINTS:
        return _rollout_features_cached(n_points, r, alpha_x, n_basis, euler)
    return _rollout_features_cached.__wrapped__(n_points, r, alpha_x, n_basis, euler)


def _rollout_forcing(
    n_points: int, r: float, alpha_x: float, weights: np.ndarray, euler: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Forcing (K, D) and phases (K,) at ``n_points`` samples ``r`` of scaled time apart.

    Up to :data:`_MAX_CACHED_POINTS` samples through the cached features; longer
    rollouts in chunks, so that memory stays O(K D), never the (K, N) feature matrix.
    """
    n_basis = weights.shape[0]
    if n_points <= _MAX_CACHED_POINTS:
        phi, x = _rollout_features(n_points, r, alpha_x, n_basis, euler)
        return phi @ weights, x
    k = np.arange(n_points)
    x = (1.0 - alpha_x * r) ** k if euler else np.exp(-alpha_x * r * k)
    centres, widths = _basis(n_basis, alpha_x)
    f = np.empty((n_points, weights.shape[1]))
    for i in range(0, n_points, _FEATURE_CHUNK):
        sl = slice(i, i + _FEATURE_CHUNK)
        f[sl] = _features(x[sl], centres, widths) @ weights
    return f, _readonly(x)


def _linear_rollout(
    disc: _Discretization, u: np.ndarray, y0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Run ``s_{k+1} = A s_k + w_k`` for every joint at once, as an IIR filter.

    ``w_k = G0 u_k + Gh u_{k+1/2} + G1 u_{k+1}``; ``u`` holds the input at every
    tick, or at every half tick when the integrator uses the midpoint. By
    Cayley-Hamilton each row q of s obeys ``q_{k+2} = tr q_{k+1} - det q_k + v_k``
    with ``v_k = e^T w_{k+1} + e^T (A - tr I) w_k``, a short FIR of ``u``;
    :func:`scipy.signal.lfilter` runs the recursion in C. Returns y and z, (K+1, D),
    starting at rest at ``y0``.
    """
    a, tr, det, taps = disc.a, disc.tr, disc.det, disc.taps
    g0, gh, g1 = disc.g0, disc.gh, disc.g1
    n_dims = u.shape[1]
    if disc.uses_midpoint:
        n_steps = (u.shape[0] - 1) // 2
        # taps on u_k, u_{k+1/2}, u_{k+1}, u_{k+3/2}, u_{k+2}
        stride = 2
        w0 = np.outer(g0, u[0]) + np.outer(gh, u[1]) + np.outer(g1, u[2])
    else:
        n_steps = u.shape[0] - 1
        stride = 1
        w0 = np.outer(g0, u[0]) + np.outer(g1, u[1])
    q = np.empty((n_steps + 1, 2, n_dims))
    q[0, 0] = y0
    q[0, 1] = 0.0
    q[1] = a @ q[0] + w0
    if n_steps >= 2:
        s0, s1 = u.strides
        n_taps = taps.shape[1]
        windows = np.lib.stride_tricks.as_strided(
            u, shape=(n_steps - 1, n_taps, n_dims), strides=(stride * s0, s0, s1), writeable=False
        )
        v = (taps @ windows).reshape(n_steps - 1, 2 * n_dims)
        zi = np.stack([tr * q[1] - det * q[0], -det * q[1]]).reshape(2, 2 * n_dims)
        # imported here: `import scipy.signal` costs ~0.8 s (it pulls scipy.stats)
        from scipy.signal import lfilter

        out = lfilter([1.0], [1.0, -tr, det], v, axis=0, zi=zi)[0]
        q[2:] = out.reshape(n_steps - 1, 2, n_dims)
    return np.ascontiguousarray(q[:, 0]), np.ascontiguousarray(q[:, 1])


# --------------------------------------------------------------------------- runner


def _goal_coefficients(kind: str, alpha_g: float, sigma: float) -> np.ndarray:
    """Exact goal filter over ``sigma`` of scaled time, as a (2, 3) matrix.

    Rows give ``g(sigma)`` and ``tau g'(sigma)`` as combinations of
    ``(g, tau g', target)`` at ``sigma = 0``.
    """
    if kind == "none":
        return np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    e = math.exp(-alpha_g * sigma)
    if kind == "first":  # e(s) = e0 exp(-a s)
        return np.array([[e, 0.0, 1.0 - e], [0.0, 0.0, 0.0]])
    # critically damped: e(s) = (e0 + (e0' + a e0) s) exp(-a s)
    c = e * (1.0 + alpha_g * sigma)
    k = alpha_g * alpha_g * sigma * e
    return np.array([[c, sigma * e, 1.0 - c], [-k, e * (1.0 - alpha_g * sigma), k]])


class DMPRunner:
    """Step-by-step execution of a :class:`DMP` for a control loop.

    Each :meth:`step` advances one tick of ``dt`` seconds with the same
    discretization as :meth:`DMP.trajectory` (without goal changes the two agree
    to round-off). :meth:`set_goal` may be called at any tick: the goal moves to
    the new target through the goal filter (:data:`GOAL_FILTERS`; ``"first"``:
    ``tau g' = alpha_g (g_target - g)``, ``"second"``: critically damped, ``"none"``:
    at once), solved exactly at the times each integrator needs, so that the
    acceleration stays continuous.

    Phase stopping (``phase_stop = alpha_px > 0``): when :meth:`step` gets the
    measured positions, the phase advances as
    ``tau x' = -alpha_x x / (1 + alpha_px |y_actual - y|^2)``.

    The whole linear state ``(y, z, g, tau g', target)`` and the forcing samples
    live in one preallocated vector; a step is two (Euler: one) forcing
    evaluations written in place and one small matrix-vector product.
    :attr:`y` is a read-only view valid until the next-but-one step (copy it to
    keep it); :meth:`state` returns an immutable snapshot.
    """

    def __init__(
        self,
        dmp: DMP,
        dt: float,
        *,
        duration: float | None = None,
        goal: Any = None,
        integrator: str | None = None,
        goal_filter: str = "first",
        alpha_g: float = DEFAULT_ALPHA_G,
        phase_stop: float = 0.0,
        y0: Any = None,
        state: DMPState | None = None,
    ) -> None:
        if not isinstance(dmp, DMP):
            raise DMPError(f"DMPRunner needs a DMP, got {type(dmp).__name__}")
        self.dmp = dmp
        self.dt = _as_float(dt, "dt", positive=True)
        self.tau = (
            dmp.duration if duration is None else _as_float(duration, "duration", positive=True)
        )
        self.integrator = dmp.integrator if integrator is None else _check_integrator(integrator)
        if goal_filter not in GOAL_FILTERS:
            raise DMPError(
                f"unknown goal filter {goal_filter!r}; choose one of {list(GOAL_FILTERS)}"
            )
        self.goal_filter = goal_filter
        self.alpha_g = _as_float(alpha_g, "alpha_g", positive=True)
        self.phase_stop = _as_float(phase_stop, "phase_stop")
        if self.phase_stop < 0:
            raise DMPError(f"phase_stop must be >= 0, got {self.phase_stop}")
        n = dmp.n_dims
        r = self.dt / self.tau
        tau2 = self.tau * self.tau
        if not (math.isfinite(r) and tau2 > 0.0 and math.isfinite(1.0 / tau2)):
            raise DMPError(
                f"dt={self.dt:.3g} s and duration={self.tau:.3g} s are too extreme: the "
                "runner's step (dt / duration) or accelerations (1 / duration^2) overflow"
            )
        self._r = r
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            disc = _discretization(self.integrator, r, dmp.alpha_z, dmp.beta_z)
        if not all(np.all(np.isfinite(m)) for m in (disc.a, disc.g0, disc.gh, disc.g1)):
            raise DMPError(
                f"dt={self.dt:.3g} s is too large for duration={self.tau:.3g} s: the "
                f"{self.integrator} step overflows"
            )
        if disc.euler_phase and dmp.alpha_x * r >= 1.0:
            raise DMPError(f"dt={dt} s is too large for the Euler phase (needs dt < tau / alpha_x)")
        self._euler_phase = disc.euler_phase
        self._midpoint = disc.uses_midpoint
        self._end_forcing = disc.uses_midpoint or bool(disc.g1.any())
        ab = dmp.alpha_z * dmp.beta_z
        self._ab = ab
        self._alpha_x = dmp.alpha_x
        # one step: ext' = S ext, ext = (y, z, g, tau g', target, f0, fh, f1)
        gh = _goal_coefficients(goal_filter, self.alpha_g, 0.5 * r)
        g1 = _goal_coefficients(goal_filter, self.alpha_g, r)
        small = np.zeros((5, 8))
        small[:2, :2] = disc.a
        small[:2, 2] += ab * disc.g0
        small[:2, 2:5] += ab * (np.outer(disc.gh, gh[0]) + np.outer(disc.g1, g1[0]))
        small[:2, 5] = disc.g0
        small[:2, 6] = disc.gh
        small[:2, 7] = disc.g1
        small[2:4, 2:5] = g1
        small[4, 4] = 1.0
        self._big = np.kron(small, np.eye(n))
        # forcing: psi_i = exp(-h_i (x - c_i)^2) = exp(q_i . (1, x, x^2))
        c, h = dmp._centres, dmp._widths
        self._quad = np.stack([-h * c * c, 2.0 * h * c, -h], axis=1)
        self._powers = np.ones(3)
        self._w_aug = np.hstack([dmp.weights, np.ones((dmp.n_basis, 1))])
        self._psi = np.empty(dmp.n_basis)
        self._acc = np.empty(n + 1)
        self._acc_head = self._acc[:n]
        # two phases at once (middle and end of a step): columns of (3, 2) powers
        self._quad2 = np.ascontiguousarray(self._quad)
        self._powers2 = np.ones((3, 2))
        self._psi2 = np.empty((dmp.n_basis, 2))
        self._w_aug_t = np.ascontiguousarray(self._w_aug.T)
        self._acc2 = np.empty((n + 1, 2))
        self._acc2_head = self._acc2[:n]
        self._acc2_sum = self._acc2[n]
        self._xs = np.empty(2)
        self._bufs = [np.zeros(8 * n), np.zeros(8 * n)]
        self._heads = [b[: 5 * n] for b in self._bufs]
        self._blocks = [[b[i * n : (i + 1) * n] for i in range(8)] for b in self._bufs]
        self._y_views = []
        for blocks in self._blocks:
            view = blocks[0].view()
            view.flags.writeable = False
            self._y_views.append(view)
        # (D, 2) views of the (fh, f1) blocks of each buffer
        self._pair_views = [b[6 * n : 8 * n].reshape(2, n).T for b in self._bufs]
        self._cur = 0
        self._n = n
        blocks = self._blocks[0]
        if state is not None:
            self._restore(state)
        else:
            self._t = 0.0
            self._x = 1.0
            blocks[0][:] = dmp.y0 if y0 is None else _as_vector(y0, "y0", n)
            blocks[4][:] = dmp.goal if goal is None else _as_vector(goal, "goal", n)
            blocks[2][:] = blocks[4]
        self._forcing_into(self._x, self._blocks[self._cur][5])

    # ------------------------------------------------------------------ internals

    def _restore(self, state: DMPState) -> None:
        n = self._n
        if not isinstance(state, DMPState):
            raise DMPError(f"state must be a DMPState, got {type(state).__name__}")
        if state.y.shape != (n,):
            raise DMPError(f"state has {state.y.size} joints, the DMP has {n}")
        self._t = float(state.t)
        self._x = float(state.x)
        blocks = self._blocks[self._cur]
        blocks[0][:] = state.y
        blocks[1][:] = state.z
        blocks[2][:] = state.goal
        blocks[3][:] = state.goal_rate
        blocks[4][:] = state.target

    def _forcing_into(self, x: float, out: np.ndarray) -> None:
        """Normalised forcing term of eq. 8 at phase ``x``, written into ``out`` (D,)."""
        powers = self._powers
        powers[1] = x
        powers[2] = x * x
        psi = self._psi
        np.dot(self._quad, powers, out=psi)
        np.exp(psi, out=psi)
        acc = self._acc
        np.dot(psi, self._w_aug, out=acc)
        np.multiply(self._acc_head, x / (acc[-1] + _TINY), out=out)

    def _forcing2_into(self, x_half: float, x_end: float, cur: int) -> None:
        """Forcing at two phases in one pass, into the ``fh`` and ``f1`` blocks."""
        powers = self._powers2
        powers[1, 0] = x_half
        powers[1, 1] = x_end
        powers[2, 0] = x_half * x_half
        powers[2, 1] = x_end * x_end
        psi = self._psi2
        np.dot(self._quad2, powers, out=psi)
        np.exp(psi, out=psi)
        np.dot(self._w_aug_t, psi, out=self._acc2)
        xs = self._xs
        xs[0] = x_half
        xs[1] = x_end
        xs /= self._acc2_sum + _TINY
        np.multiply(self._acc2_head, xs, out=self._pair_views[cur])

    # ------------------------------------------------------------------ public

    def step(self, y_actual: Any = None) -> np.ndarray:
        """Advance one tick of ``dt``; return the new positions (read-only view, rad).

        ``y_actual`` (D,): measured positions (rad), used for phase stopping when
        ``phase_stop > 0``.
        """
        cur = self._cur
        blocks = self._blocks[cur]
        r = self._r
        if self.phase_stop > 0.0 and y_actual is not None:
            if np.shape(y_actual) != (self._n,):
                raise DMPError(f"y_actual must have shape ({self._n},), got {np.shape(y_actual)}")
            err = np.subtract(y_actual, blocks[0])
            sq = float(err @ err)
            if not math.isfinite(sq):
                raise DMPError("y_actual contains NaN or inf")
            r = r / (1.0 + self.phase_stop * sq)
        x = self._x
        if self._euler_phase:
            x_new = x * (1.0 - self._alpha_x * r)
        else:
            x_new = x * math.exp(-self._alpha_x * r)
        nxt = 1 - cur
        if self._end_forcing:
            if self._midpoint:
                self._forcing2_into(x * math.exp(-0.5 * self._alpha_x * r), x_new, cur)
            else:
                self._forcing_into(x_new, blocks[7])
            np.dot(self._big, self._bufs[cur], out=self._heads[nxt])
            self._blocks[nxt][5][:] = blocks[7]
        else:
            np.dot(self._big, self._bufs[cur], out=self._heads[nxt])
            self._forcing_into(x_new, self._blocks[nxt][5])
        self._cur = nxt
        self._x = x_new
        self._t += self.dt
        return self._y_views[nxt]

    def set_goal(self, goal: Any) -> None:
        """Change the goal (D,) in rad from this tick on (through the goal filter)."""
        blocks = self._blocks[self._cur]
        blocks[4][:] = _as_vector(goal, "goal", self._n)
        if self.goal_filter == "none":
            blocks[2][:] = blocks[4]

    def run(self, n_steps: int) -> Trajectory:
        """Run ``n_steps`` ticks; return them, with the current tick first."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)):
            raise DMPError(f"n_steps must be an integer, got {n_steps!r}")
        n = int(n_steps)
        if n < 0 or n > _MAX_STEPS:
            raise DMPError(f"n_steps must be in [0, {_MAX_STEPS}], got {n}")
        d = self._n
        out = np.empty((n + 1, 8 * d))
        t = np.empty(n + 1)
        x = np.empty(n + 1)
        out[0] = self._bufs[self._cur]
        t[0], x[0] = self._t, self._x
        for k in range(1, n + 1):
            self.step()
            out[k] = self._bufs[self._cur]
            t[k], x[k] = self._t, self._x
        y, z, g, f0 = out[:, :d], out[:, d : 2 * d], out[:, 2 * d : 3 * d], out[:, 5 * d : 6 * d]
        tau = self.tau
        ydd = (self._ab * (g - y) - self.dmp.alpha_z * z + f0) / (tau * tau)
        return Trajectory(t=t, y=y.copy(), yd=z / tau, ydd=ydd, x=x, goal=g.copy())

    @property
    def t(self) -> float:
        """Time since the start (s)."""
        return self._t

    @property
    def x(self) -> float:
        """Phase (eq. 9)."""
        return self._x

    @property
    def y(self) -> np.ndarray:
        """Planned positions (rad), read-only view."""
        return self._y_views[self._cur]

    @property
    def yd(self) -> np.ndarray:
        """Planned velocities ``z / tau`` (rad/s), a new array."""
        return self._blocks[self._cur][1] / self.tau

    @property
    def ydd(self) -> np.ndarray:
        """Planned accelerations of eq. 10 (rad/s^2), a new array."""
        y, z, g, _, _, f0, _, _ = self._blocks[self._cur]
        return (self._ab * (g - y) - self.dmp.alpha_z * z + f0) / (self.tau * self.tau)

    @property
    def goal(self) -> np.ndarray:
        """The filtered goal in use (rad), a copy."""
        return self._blocks[self._cur][2].copy()

    @property
    def target(self) -> np.ndarray:
        """The goal being approached (rad), a copy."""
        return self._blocks[self._cur][4].copy()

    def state(self) -> DMPState:
        """Immutable snapshot; ``DMPRunner(dmp, dt, state=s)`` resumes from it."""
        y, z, g, gd, target = (b.copy() for b in self._blocks[self._cur][:5])
        return DMPState(t=self._t, x=self._x, y=y, z=z, goal=g, goal_rate=gd, target=target)
