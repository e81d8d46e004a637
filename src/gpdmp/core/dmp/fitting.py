"""Fitting a DMP: the least-squares operator on the recorded positions, the smoothing."""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
import scipy.linalg
import scipy.ndimage

from gpdmp.core.dmp.basis import _NEGLIGIBLE, _basis, _features_t
from gpdmp.core.dmp.checks import _readonly
from gpdmp.core.dmp.integrators import _Discretization, _discretization
from gpdmp.core.dmp.rollout import _MAX_CACHED_POINTS, _rollout_features_cached
from gpdmp.errors import DMPError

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
