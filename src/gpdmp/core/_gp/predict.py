"""Prediction of the exact Gaussian process: mean (eq. 4), deviation and covariance (eq. 5).

One path: :meth:`PredictMixin.predict` validates the queries once; one query goes to
:meth:`PredictMixin._one` (a few BLAS level-2 calls on precomputed arrays, for the
control loop), a batch to :meth:`PredictMixin._batch` (chunks of BLAS level-3 calls).
Both refuse a non-finite answer with a GPError. :meth:`PredictMixin.posterior_covariance`
gives the posterior covariance between two query sets per output group, the quantity
active learning works with.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any

import numpy as np
from scipy.linalg import blas, solve_triangular

from gpdmp.core._gp.checks import _as_array, _inputs, _nonfinite_prediction
from gpdmp.core.kernels import SquaredExponential
from gpdmp.errors import GPError

#: Queries are predicted in chunks of this many rows to bound memory in batch mode.
_CHUNK = 2048


def _batch_limit(n: int, q: int) -> contextlib.AbstractContextManager[Any]:
    from gpdmp.core import gp

    return gp._batch_limit(n, q)


class PredictMixin:
    """Prediction methods of :class:`~gpdmp.core.gp.GaussianProcess` (fitted state in
    ``_X``, ``_Xn``, ``_pre``, ``_groups``, ``_single``)."""

    # ------------------------------------------------------------------ precomputation

    def _build_fast(self) -> None:
        """Precompute the arrays of the single-query path (raw input units)."""
        pre = self._pre
        n, D = self._X.shape
        m = self._Y.shape[1]
        self._D, self._m = D, m
        self._xoff = pre.x_offset.copy()
        Xc = self._X - pre.x_offset  # centred raw inputs
        self._Xc = Xc
        G = len(self._groups)
        W = np.empty((D, G))  # -1/2 / l^2 in raw units, one column per group
        A = np.empty((n, m))  # sf^2 alpha y_scale, original column order
        gidx = np.empty(m, dtype=np.intp)
        for gi, g in enumerate(self._groups):
            ell_raw = g.ell * pre.x_scale
            W[:, gi] = -0.5 / ell_raw**2
            g.alpha_y = np.ascontiguousarray(g.alpha * (g.sf2 * pre.y_scale[g.cols]))
            A[:, g.cols] = g.alpha_y
            gidx[g.cols] = gi
        self._W, self._gidx = W, gidx
        self._arange_m = np.arange(m)
        self._A = np.asfortranarray(A)
        # mean function in centred raw units: c0 + xc @ B (xn = xc / x_scale)
        B = None
        if pre.mean == "zero":
            c0 = np.zeros(m)
        else:
            c0 = pre.coef[0].copy()
            if pre.mean == "linear":
                B = np.asfortranarray(pre.coef[1:] / pre.x_scale[:, None])
        self._c0, self._B = c0, B
        # the squared exponential with one group: the exponent expanded around the data
        self._se1 = G == 1 and isinstance(self._groups[0].kernel, SquaredExponential)
        if self._se1:
            w = W[:, 0]
            self._Gx = np.asfortranarray(-2.0 * Xc * w)
            self._g0 = (Xc * Xc) @ w
            self._wl = w.tolist()
            g = self._groups[0]
            self._sf2_1, self._L1 = g.sf2, g.L
        self._shape1 = (D,)
        self._WT = np.ascontiguousarray(W.T)  # (G, D)
        self._Lsf2 = [(g.L, g.sf2, g.sn2) for g in self._groups]
        self._ys = pre.y_scale.copy()

    # ------------------------------------------------------------------ one query

    def predict_one(self, x: Any, return_std: bool = False) -> Any:
        """One query, shape (D,): ``predict(x, return_std)`` without its 2-D forms.

        Returns
        -------
        mean : ndarray, shape (m,) (a 0-d value for a single-output process)
        std : ndarray, same shape, only when ``return_std`` (latent function, eq. 5)
        """
        if not self._fitted:
            self._check_fitted()
        xa = np.asarray(x, dtype=float)
        if xa.shape != self._shape1:
            raise GPError(f"query must have shape ({self._D},), got {xa.shape}")
        return self._one_out(self._one(xa, return_std, False, "query"), return_std)

    def _one_out(self, res: tuple[np.ndarray, np.ndarray | None], return_std: bool) -> Any:
        mean, std = res
        if self._single:
            return (mean[0], std[0]) if return_std else mean[0]
        return (mean, std) if return_std else mean

    def _one(
        self, xa: np.ndarray, return_std: bool, noise: bool, what: str
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Mean (m,) and std (m,) or None of one query (D,), raw units; finite or GPError."""
        if self._se1:
            res = self._one_se(xa, return_std, noise)
            if res is not None:
                return res
        if not np.all(np.isfinite(xa)):
            raise GPError(f"{what} contains NaN or infinite values")
        u = xa - self._xoff
        d = u - self._Xc
        d *= d
        E = self._WT @ d.T  # (G, n): one contiguous row of -r^2/2 per group
        kern = self._groups[0].kernel
        if isinstance(kern, SquaredExponential):
            np.exp(E, out=E)
        else:
            E *= -2.0
            E = kern.profile(E)
        G = len(E)
        if G == 1:
            mean = E[0] @ self._A
        elif G <= 16:  # one small GEMM, then each column's own group
            mean = (E @ self._A)[self._gidx, self._arange_m]
        else:
            mean = np.einsum("ij,ji->i", E[self._gidx], self._A)
        mean += self._c0
        if self._B is not None:
            mean += u @ self._B
        if not math.isfinite(float(mean.sum())):
            raise _nonfinite_prediction("mean")
        if not return_std:
            return mean, None
        var = np.empty(G)
        for gi, (L, sf2, sn2) in enumerate(self._Lsf2):
            v = blas.dtrsv(L, E[gi], lower=1, overwrite_x=1)  # the row is not needed again
            vg = sf2 + (sn2 if noise else 0.0) - sf2 * sf2 * float(blas.ddot(v, v))
            if not vg > 0.0:
                if vg != vg:
                    raise _nonfinite_prediction("deviation")
                vg = 0.0
            var[gi] = vg
        np.sqrt(var, out=var)
        return mean, self._ys * var[self._gidx]

    def _one_se(
        self, xa: np.ndarray, return_std: bool, noise: bool
    ) -> tuple[np.ndarray, np.ndarray | None] | None:
        """The squared exponential with one group; None for a NaN or far query."""
        u = xa - self._xoff  # centred query, raw units
        s = 0.0
        for a, w in zip(u.tolist(), self._wl, strict=True):
            s += w * a * a
        if s != s or s < -700.0:  # NaN query, or far away: the overflow-safe route
            return None
        # exponent minus the query-only term s: g0_i - 2 sum_d w_d x_d X_id, exp in place
        e = blas.dgemv(1.0, self._Gx, u, beta=1.0, y=self._g0)
        np.exp(e, out=e)
        es = math.exp(s)
        if self._B is None:
            mean = blas.dgemv(es, self._A, e, beta=1.0, y=self._c0, trans=1)
        else:
            c = blas.dgemv(1.0, self._B, u, beta=1.0, y=self._c0, trans=1)
            mean = blas.dgemv(es, self._A, e, beta=1.0, y=c, trans=1, overwrite_y=1)
        if not math.isfinite(float(mean.sum())):
            raise _nonfinite_prediction("mean")
        if not return_std:
            return mean, None
        v = blas.dtrsv(self._L1, e, lower=1, overwrite_x=1)  # e is not needed any more
        sf2 = self._sf2_1
        k2 = sf2 * es
        var = sf2 - k2 * k2 * float(blas.ddot(v, v))
        if noise:
            var += self._Lsf2[0][2]
        if not var > 0.0:
            if var != var:
                raise _nonfinite_prediction("deviation")
            var = 0.0
        return mean, self._ys * math.sqrt(var)

    # ------------------------------------------------------------------ any number

    def predict(
        self,
        Xq: Any,
        return_std: bool = False,
        return_cov: bool = False,
        noise: bool = False,
    ) -> Any:
        """Predictive mean (eq. 4) and optionally deviation or covariance (eq. 5).

        Parameters
        ----------
        Xq : array_like, shape (q, D) or (D,)
            Queries; a 1-D array is one query and drops the query axis of the results.
        return_std : bool
            Also return the predictive standard deviation.
        return_cov : bool
            Also return the full predictive covariance of the batch (not with
            ``return_std``).
        noise : bool
            Include the noise variance sn^2 (distribution of a new observation rather
            than of the latent function).

        Returns
        -------
        mean : ndarray, shape (q, m) ((q,) for a single-output process)
        std : ndarray, same shape as mean, when ``return_std``
        cov : ndarray, shape (q, q, m) ((q, q) for a single output), when ``return_cov``
        """
        if not self._fitted:
            self._check_fitted()
        if return_std and return_cov:
            raise GPError("ask for return_std or return_cov, not both")
        if (
            not return_cov
            and type(Xq) is np.ndarray
            and Xq.dtype == np.float64
            and Xq.shape == self._shape1
        ):
            return self._one_out(self._one(Xq, return_std, noise, "Xq"), return_std)
        Xa = _as_array("Xq", Xq)
        one = Xa.ndim == 1
        Xa = _inputs("Xq", Xa[None, :] if one else Xa, self._D)
        if len(Xa) == 1 and not return_cov:
            res = self._one_out(self._one(Xa[0], return_std, noise, "Xq"), return_std)
            if one:
                return res
            return tuple(np.asarray(r)[None] for r in res) if return_std else np.asarray(res)[None]
        return self._batch(Xa, one, return_std, return_cov, noise)

    def _batch(
        self, Xa: np.ndarray, one: bool, return_std: bool, return_cov: bool, noise: bool
    ) -> Any:
        Xn = self._pre.xn(Xa)
        q, m = len(Xa), self._m
        mean = np.empty((q, m))
        std = np.empty((q, m)) if return_std else None
        cov = np.empty((q, q, m)) if return_cov else None
        chunk = q if return_cov else _CHUNK
        with _batch_limit(len(self._Xn), q):
            for a in range(0, max(q, 1), chunk):
                b = min(q, a + chunk)
                self._chunk(Xn[a:b], slice(a, b), mean, std, cov, noise)
        return self._batch_result(mean, std, cov, one)

    def _chunk(
        self,
        Xb: np.ndarray,
        rows: slice,
        mean: np.ndarray,
        std: np.ndarray | None,
        cov: np.ndarray | None,
        noise: bool,
    ) -> None:
        """Fill the ``rows`` of ``mean`` and of ``std`` or ``cov`` (output units)."""
        ys = self._pre.y_scale
        mean[rows] = self._pre.prior_mean(Xb)
        for g in self._groups:
            sel = g.sel
            E = g.kernel.unit(Xb, self._Xn)  # k(x*, X) / sf^2
            mean[rows, sel] += E @ g.alpha_y
            if std is None and cov is None:
                continue
            V = solve_triangular(g.L, E.T, lower=True, check_finite=False)
            extra = g.sn2 if noise else 0.0
            if std is not None:
                var = g.sf2 + extra - (g.sf2 * g.sf2) * np.einsum("ij,ij->j", V, V)
                std[rows, sel] = np.sqrt(np.maximum(var, 0.0))[:, None] * ys[sel]
            else:
                C = self._group_cov(g, Xb, Xb, V, V)
                C.flat[:: len(Xb) + 1] += extra
                cov[:, :, sel] = C[:, :, None] * (ys[sel] ** 2)

    def _group_cov(
        self, g: Any, Xa: np.ndarray, Xb: np.ndarray, Va: np.ndarray, Vb: np.ndarray
    ) -> np.ndarray:
        """Posterior covariance of group g between normalised Xa and Xb (standardised units).

        ``Va = L^-1 k(X, Xa) / sf^2`` and likewise ``Vb``: ``k(Xa, Xb) - k(Xa, X) K^-1
        k(X, Xb)`` (eq. 5 between two sets).
        """
        return g.sf2 * g.kernel.unit(Xa, Xb) - (g.sf2 * g.sf2) * (Va.T @ Vb)

    def _group_posterior(self, g: Any, Xa: np.ndarray, Xb: np.ndarray | None) -> np.ndarray:
        """Posterior covariance of group g between normalised Xa and Xb (None: Xa)."""
        Va = solve_triangular(g.L, g.kernel.unit(self._Xn, Xa), lower=True, check_finite=False)
        if Xb is None:
            return self._group_cov(g, Xa, Xa, Va, Va)
        Vb = solve_triangular(g.L, g.kernel.unit(self._Xn, Xb), lower=True, check_finite=False)
        return self._group_cov(g, Xa, Xb, Va, Vb)

    @property
    def noise_variances(self) -> dict[str, float]:
        """Variance of a new observation's noise per group, standardised units: sn^2 plus
        the jitter the factor carries."""
        self._check_fitted()
        return {g.name: g.sn2 + g.jitter for g in self._groups}

    # ------------------------------------------------------------------ gradient

    def mean_gradient(self, Xq: Any) -> np.ndarray:
        """Gradient of the predictive mean with respect to the query.

        Parameters
        ----------
        Xq : array_like, shape (q, D) or (D,)

        Returns
        -------
        ndarray, shape (q, m, D) (or (m, D) for one query; the m axis is dropped for a
        single-output process): d mean_j / d x_d in output units per input unit.
        """
        self._check_fitted()
        Xa = _as_array("Xq", Xq)
        one = Xa.ndim == 1
        if one:
            Xa = Xa[None, :]
        Xa = _inputs("Xq", Xa, self._D)
        with _batch_limit(len(self._Xn), len(Xa)):
            return self._mean_gradient(Xa, one)

    def _mean_gradient(self, Xa: np.ndarray, one: bool) -> np.ndarray:
        Xn = self._pre.xn(Xa)
        q, D, m = len(Xa), self._D, self._m
        grad = np.empty((q, m, D))
        for g in self._groups:
            H = g.kernel.slope_matrix(Xn, self._Xn)  # (q, n): dk/dx_d = -H (x_d - X_d) / l_d^2
            M = H @ g.alpha  # (q, mg)
            mg = g.cols.size
            XA = (self._Xn[:, :, None] * g.alpha[:, None, :]).reshape(len(self._Xn), D * mg)
            KXA = (H @ XA).reshape(q, D, mg)
            # d/dxn_d sum_i k_i a_i = -(xn_d M - (H X_d a)) / l_d^2
            gd = -(Xn[:, :, None] * M[:, None, :] - KXA) / (g.ell**2)[None, :, None]
            grad[:, g.cols, :] = np.transpose(gd, (0, 2, 1))
        pre = self._pre
        grad *= pre.y_scale[None, :, None]
        if pre.mean == "linear":
            grad += pre.coef[1:].T[None, :, :]
        grad /= pre.x_scale[None, None, :]
        if self._single:
            grad = grad[:, 0, :]
        return grad[0] if one else grad
