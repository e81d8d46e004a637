"""Cholesky factors and the log marginal likelihood with its gradient (R&W eqs. 5.8, 5.9)."""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import blas, lapack

from gpdmp.core.kernels import ARDKernel, SquaredExponential, _sqdiff
from gpdmp.errors import GPError

LOG_2PI = math.log(2.0 * math.pi)
#: Jitter tried, relative to the mean diagonal of K, when a factorization fails.
_JITTERS = (0.0, 1e-12, 1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4)


def _cholesky(
    Kf: np.ndarray, diag_add: float, kscale: float | None = None
) -> tuple[np.ndarray, float]:
    """Lower Cholesky factor (Fortran order) of ``Kf + diag_add I``, with jitter on failure.

    ``Kf`` (symmetric) is not modified. When the factorization fails, jitter of
    1e-12, 1e-11, ... 1e-4 times the mean diagonal is added on top of ``diag_add``.
    Returns the factor and the jitter added (0.0 when none was needed).
    """
    n = Kf.shape[0]
    scale = (float(np.mean(np.diag(Kf))) if kscale is None else kscale) + diag_add
    for rel in _JITTERS:
        jit = rel * scale
        A = np.array(Kf.T, order="F")  # symmetric: same matrix, Fortran layout, no transpose
        A.flat[:: n + 1] += diag_add + jit
        L, info = lapack.dpotrf(A, lower=1, clean=1, overwrite_a=1)
        if info == 0:
            return L, jit
    raise GPError(
        "the covariance matrix is not positive definite even with jitter "
        f"{_JITTERS[-1]:.0e} x its mean diagonal (inputs or hyperparameters degenerate)"
    )


_SE = SquaredExponential()


def log_marginal_likelihood_and_gradient(
    log_params: np.ndarray,
    X: np.ndarray,
    Y: np.ndarray,
    *,
    gradient: bool = True,
    kernel: ARDKernel | None = None,
) -> tuple[float, np.ndarray]:
    """Log marginal likelihood of a zero-mean GP and its gradient (R&W eqs. 5.8, 5.9).

    Parameters
    ----------
    log_params : ndarray, shape (D + 2,)
        ``[log sf, log sn, log l_1, ..., log l_D]``.
    X : ndarray, shape (n, D)
        Training inputs.
    Y : ndarray, shape (n,) or (n, m)
        Training targets; the columns share the kernel and their likelihoods add.
    gradient : bool
        Compute the gradient too (otherwise an empty array is returned for it).
    kernel : ARDKernel or None
        The kernel's form (its own parameter values are not used); default the
        squared exponential.

    Returns
    -------
    lml : float
        ``sum_j [-1/2 y_j^T K^-1 y_j - 1/2 log|K| - n/2 log 2 pi]`` with
        ``K = sf^2 f(r^2) + sn^2 I`` (plus jitter if the factorization needed it).
    grad : ndarray, shape (D + 2,)
        d lml / d log_params: ``1/2 tr((alpha alpha^T - m K^-1) dK/dtheta)``.
    """
    theta = np.asarray(log_params, dtype=float)
    Y2 = np.ascontiguousarray(np.reshape(Y, (len(Y), -1)), dtype=float)
    D2 = _sqdiff(np.asarray(X, dtype=float))
    return _lml_grad(theta, D2, Y2, gradient, _SE if kernel is None else kernel)


def _lml_grad(
    theta: np.ndarray, D2: np.ndarray, Y: np.ndarray, gradient: bool, kernel: ARDKernel = _SE
) -> tuple[float, np.ndarray]:
    """LML and gradient from the squared differences ``D2`` (D, n, n); see above."""
    n, m = Y.shape
    sf2 = math.exp(2.0 * theta[0])
    sn2 = math.exp(2.0 * theta[1])
    w = -0.5 * np.exp(-2.0 * theta[2:])  # -1 / (2 l_d^2)
    Kf, H = kernel.gram_from_sqdiff(w, sf2, D2)  # H = sf^2 h(r^2) (Kf itself for the SE)
    L, _ = _cholesky(Kf, sn2, sf2)
    alpha, _ = lapack.dpotrs(L, Y, lower=1)
    lml = (
        -0.5 * float(np.vdot(Y, alpha))
        - m * float(np.sum(np.log(L.diagonal())))
        - 0.5 * n * m * LOG_2PI
    )
    if not gradient:
        return lml, np.empty(0)
    R, _ = lapack.dpotri(L, lower=1, overwrite_c=1)  # lower triangle of K^-1, upper zero
    dR = R.diagonal()
    trW = float(np.vdot(alpha, alpha)) - m * float(dR.sum())  # tr(alpha alpha^T - m K^-1)
    W = alpha * alpha.T if m == 1 else alpha @ alpha.T  # (outer product: no GEMM for m = 1)
    # Only sums of W times symmetric matrices are needed, in which K^-1 weighs like twice
    # its lower triangle minus its diagonal: one contiguous pass over the transposed
    # (C-ordered) view of the factor, no explicit full inverse.
    W = blas.daxpy(R.T.reshape(-1), W.reshape(-1), a=-2.0 * m).reshape(n, n)
    W.flat[:: n + 1] += m * dR
    # elementwise: 1/2 tr(W dK/dtheta) for every theta is a weighted sum of W
    WH = W if H is Kf else W * H
    W *= Kf
    grad = np.empty(len(theta))
    grad[0] = float(W.sum())  # dK/dlog sf = 2 Kf
    grad[1] = sn2 * trW  # dK/dlog sn = 2 sn^2 I
    # dK/dlog l_d = sf^2 h(r^2) (x_d - x'_d)^2 / l_d^2
    grad[2:] = (D2.reshape(len(w), -1) @ WH.reshape(-1)) * (-w)
    return lml, grad
