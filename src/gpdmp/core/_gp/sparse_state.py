"""State of the sparse Gaussian process: its groups, sufficient statistics, inducing inputs."""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import blas, solve_triangular

from gpdmp.core.kernels import ARDKernel, SquaredExponential

#: Rows of the training data handled at once (memory: chunk x m per group).
_CHUNK = 4096
#: Points the k-means of the inducing inputs runs on at most (a seeded subsample).
_KMEANS_SAMPLE = 40000


def _kmeans(Xn: np.ndarray, m: int, seed: int, n_iter: int) -> np.ndarray:
    """m centres of the rows of Xn: k-means++ start and Lloyd iterations (seeded)."""
    rng = np.random.default_rng(seed)
    S = Xn if len(Xn) <= _KMEANS_SAMPLE else Xn[rng.choice(len(Xn), _KMEANS_SAMPLE, replace=False)]
    S = np.ascontiguousarray(S)
    centres = np.empty((m, S.shape[1]))
    centres[0] = S[rng.integers(len(S))]
    d2 = np.sum((S - centres[0]) ** 2, axis=1)
    for k in range(1, m):
        total = float(d2.sum())
        if total <= 0.0:  # fewer distinct points than centres (caller prevents this)
            centres[k] = S[rng.integers(len(S))]
        else:
            centres[k] = S[
                min(int(np.searchsorted(np.cumsum(d2), rng.random() * total)), len(S) - 1)
            ]
        np.minimum(d2, np.sum((S - centres[k]) ** 2, axis=1), out=d2)
    for _ in range(n_iter):
        lab = np.empty(len(S), dtype=np.intp)
        for a in range(0, len(S), _CHUNK):
            b = min(len(S), a + _CHUNK)
            cross = S[a:b] @ centres.T
            lab[a:b] = np.argmin(np.sum(centres**2, axis=1) - 2.0 * cross, axis=1)
        counts = np.bincount(lab, minlength=m)
        sums = np.zeros_like(centres)
        np.add.at(sums, lab, S)
        nonempty = counts > 0
        new = centres.copy()
        new[nonempty] = sums[nonempty] / counts[nonempty, None]
        if np.allclose(new, centres, rtol=0.0, atol=1e-10):
            centres = new
            break
        centres = new
    return centres


class _SGroup:
    """State of one group of outputs sharing a kernel in the sparse model."""

    __slots__ = (
        "LB",
        "Luu",
        "P",
        "b",
        "c",
        "cols",
        "jitter",
        "kernel",
        "name",
        "sel",
        "theta",
        "w",
    )

    def __init__(
        self, name: str, cols: np.ndarray, theta: np.ndarray, kernel: ARDKernel | None = None
    ) -> None:
        self.name = name
        self.cols = cols
        contiguous = cols.size and np.array_equal(cols, np.arange(cols[0], cols[0] + cols.size))
        self.sel: slice | np.ndarray = (
            slice(int(cols[0]), int(cols[0]) + cols.size) if contiguous else cols
        )
        self.theta = np.asarray(theta, dtype=float)
        proto = SquaredExponential() if kernel is None else kernel
        self.kernel = proto.with_params(math.sqrt(self.sf2), np.exp(self.theta[2:]))
        self.jitter = 0.0
        self.Luu = np.empty((0, 0))
        self.P = np.empty((0, 0))  # A A^T
        self.b = np.empty((0, cols.size))  # A y / sn
        self.LB = np.empty((0, 0))  # chol(I + P)
        self.c = np.empty((0, cols.size))  # LB^-1 b
        self.w = np.empty((0, cols.size))  # Luu^-T LB^-T c: mean = k_u(x)^T w

    @property
    def sf2(self) -> float:
        return math.exp(2.0 * self.theta[0])

    @property
    def sn2(self) -> float:
        return math.exp(2.0 * self.theta[1])

    @property
    def ell(self) -> np.ndarray:
        return np.exp(self.theta[2:])


def _statistics(
    g: _SGroup, Z: np.ndarray, Xn: np.ndarray, Ys: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """P = A A^T and b = A y / sn over the rows of (Xn, Ys), chunk by chunk."""
    m = len(Z)
    sn = math.sqrt(g.sn2)
    P = np.zeros((m, m), order="F")
    b = np.zeros((m, g.cols.size))
    for a in range(0, len(Xn), _CHUNK):
        e = min(len(Xn), a + _CHUNK)
        Kuf = g.kernel(Z, Xn[a:e])
        A = solve_triangular(g.Luu, Kuf, lower=True, check_finite=False)
        A *= 1.0 / sn
        P = blas.dsyrk(1.0, A, beta=1.0, c=P, lower=1, overwrite_c=1)
        b += A @ (Ys[a:e] * (1.0 / sn))
    P = np.tril(P) + np.tril(P, -1).T
    return P, b
