"""A sparse Gaussian process for many demonstrations (inducing points, Titsias 2009).

The exact :class:`gpdmp.core.gp.GaussianProcess` costs O(n^3) time and O(n^2) memory per
hyperparameter group, which puts 10^4..10^5 demonstrations out of reach.
:class:`SparseGaussianProcess` replaces it above
:data:`EXACT_MAX_N` training points by the variational sparse GP of Titsias (2009)
("SGPR", the deterministic-training-conditional predictive of Quinonero-Candela &
Rasmussen 2005):

- ``m`` inducing inputs ``Z`` (default :data:`DEFAULT_N_INDUCING`) are placed by
  k-means (k-means++ start, seeded) on the normalised 3-D inputs; one set of inducing
  inputs is shared by every hyperparameter group, each group has its own kernel.
- The hyperparameters of each group are those of an exact
  :class:`~gpdmp.core.gp.GaussianProcess` fitted (with the same options and kernel) on a
  seeded random subset of :data:`DEFAULT_SUBSET_SIZE` training points: in three input
  dimensions that many points pin the lengthscales, signal and noise down, without
  optimising a bound over all n points for each of the skill's groups.
- With ``A = Luu^-1 Kuf / sn`` (``Luu Luu^T = Kuu``), the sufficient statistics
  ``P = A A^T`` (m x m) and ``b = A y / sn`` (m x outputs) are accumulated over chunks
  of the training data, so a fit never holds more than a chunk x m block: memory is
  O(n (D + outputs) + G m^2 + chunk m) (:func:`sparse_memory_bytes`) and time
  O(G n m^2) after the subset fit.
- Predictions (per group, standardised units): with ``LB LB^T = I + P``,
  ``c = LB^-1 b``, ``v1 = Luu^-1 k_u(x)`` and ``v2 = LB^-1 v1``,

      mean = v2^T c,       var = sf^2 - |v1|^2 + |v2|^2,

  which tends to the prior deviation far from the data (no over-confidence there).
- :meth:`SparseGaussianProcess.add` adds points exactly in this model in
  O(p m^2 + m^3) per group: P and b gain the new columns; the inducing inputs,
  hyperparameters and preprocessing stay (:meth:`~SparseGaussianProcess.refit`
  re-places and re-estimates them).

:func:`make_gp` chooses: the exact GP for n <= :data:`EXACT_MAX_N`, the sparse one
above, unless forced with ``kind="exact"`` or ``kind="sparse"``. :func:`gp_from_npz_arrays`
and :func:`load_gp` read either kind from its ``.npz`` file (no pickle).

Units as in :mod:`gpdmp.core.gp`: inputs and outputs in the caller's units (metres for
targets), lengthscales in input units, signal and noise deviations relative to each
output's scale.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.linalg import lapack, solve_triangular

from gpdmp._io import atomic_write, load_npz
from gpdmp.core import gp as _gp
from gpdmp.core._gp import sparse_io as _gp_sparse_io
from gpdmp.core._gp.checks import (
    _as_array,
    _inputs,
    _nonfinite_prediction,
    _nonzero_scale,
    _not_absurd,
    _resolve_groups,
    _targets,
)
from gpdmp.core._gp.io import split_header
from gpdmp.core._gp.linalg import LOG_2PI as _LOG_2PI
from gpdmp.core._gp.linalg import _cholesky
from gpdmp.core._gp.sparse_state import _CHUNK, _kmeans, _SGroup, _statistics
from gpdmp.core._gp.state import _FittedGP, _Preprocessing
from gpdmp.core.gp import GaussianProcess, _blas_limit
from gpdmp.core.gp_params import (
    MEAN_FUNCTIONS,
    GPJitterWarning,
    GPSettings,
    Hyperparameters,
    LOOResult,
)
from gpdmp.core.kernels import SquaredExponential
from gpdmp.errors import GPError

__all__ = [
    "DEFAULT_N_INDUCING",
    "DEFAULT_SUBSET_SIZE",
    "EXACT_MAX_N",
    "GPKind",
    "SparseGaussianProcess",
    "choose_gp_kind",
    "gp_from_npz_arrays",
    "load_gp",
    "make_gp",
    "sparse_memory_bytes",
]

GPKind = Literal["auto", "exact", "sparse"]
#: Largest training set :func:`make_gp` gives to the exact GP in ``"auto"`` mode (above
#: it the sparse fit is an order of magnitude faster at nearly the same held-out error:
#: ``benchmarks/bench_gp_scaling.py``).
EXACT_MAX_N = 3000
#: Default number of inducing inputs.
DEFAULT_N_INDUCING = 600
#: Default size of the random subset whose exact fit gives the hyperparameters.
DEFAULT_SUBSET_SIZE = 1000
#: Options of :class:`SparseGaussianProcess` that the exact GP does not take.
SPARSE_ONLY_OPTIONS = ("n_inducing", "subset_size", "kmeans_iter")
#: Relative diagonal jitter on the inducing-point kernel Kuu (times sf^2).
_KUU_JITTER = 1e-8
_FORMAT = _gp_sparse_io.FORMAT
_FORMAT_VERSION = _gp_sparse_io.FORMAT_VERSION


def sparse_memory_bytes(
    n: int, n_inputs: int, n_outputs: int, n_inducing: int, n_groups: int
) -> int:
    """Estimated peak memory (bytes) of a sparse fit: O(n (D + m_out) + G m^2 + chunk m).

    The training data (raw, normalised and standardised copies), three m x m matrices
    per group (Luu, P, LB) and one chunk x m kernel block with its solve.
    """
    n, d, mo, m, g = (int(v) for v in (n, n_inputs, n_outputs, n_inducing, n_groups))
    data = 8 * n * 2 * (d + mo)
    per_group = 8 * (3 * m * m + 3 * m * mo)
    work = 8 * 3 * min(n, _CHUNK) * m
    return data + g * per_group + work


def choose_gp_kind(n: int, kind: str = "auto", threshold: int = EXACT_MAX_N) -> str:
    """``"exact"`` or ``"sparse"`` for n training points.

    ``kind="auto"``: exact for ``n <= threshold``, sparse above; ``"exact"`` and
    ``"sparse"`` force one.
    """
    if kind not in ("auto", "exact", "sparse"):
        raise GPError(f"the GP kind must be 'auto', 'exact' or 'sparse', got {kind!r}")
    if isinstance(threshold, bool) or not isinstance(threshold, int) or threshold < 2:
        raise GPError(f"the exact-GP threshold must be an integer >= 2, got {threshold!r}")
    if kind != "auto":
        return kind
    return "exact" if int(n) <= threshold else "sparse"


def make_gp(
    n: int, kind: str = "auto", *, threshold: int = EXACT_MAX_N, **options: Any
) -> GaussianProcess | SparseGaussianProcess:
    """An unfitted Gaussian process for n training points, chosen by :func:`choose_gp_kind`.

    ``options`` are the keyword arguments of :class:`~gpdmp.core.gp.GaussianProcess`; the
    sparse-only ones (:data:`SPARSE_ONLY_OPTIONS`: ``n_inducing``, ``subset_size``,
    ``kmeans_iter``) apply only when the sparse GP is chosen.
    """
    chosen = choose_gp_kind(n, kind, threshold)
    if chosen == "exact":
        exact_opts = {k: v for k, v in options.items() if k not in SPARSE_ONLY_OPTIONS}
        return GaussianProcess(**exact_opts)
    return SparseGaussianProcess(**options)


def gp_from_npz_arrays(
    arrays: Mapping[str, np.ndarray], where: str
) -> GaussianProcess | SparseGaussianProcess:
    """Rebuild an exact or sparse process from its ``npz_arrays`` (by the header's format)."""
    meta_text = arrays.get("meta")
    fmt = None
    if isinstance(meta_text, np.ndarray) and meta_text.ndim == 0 and meta_text.dtype.kind == "U":
        try:
            head = json.loads(str(meta_text))
        except ValueError:
            head = None
        if isinstance(head, dict):
            fmt = head.get("format")
    if fmt == _FORMAT:
        return SparseGaussianProcess.from_npz_arrays(arrays, where)
    return GaussianProcess.from_npz_arrays(arrays, where)


def load_gp(path: str | os.PathLike[str]) -> GaussianProcess | SparseGaussianProcess:
    """Load an exact (``.npz``/``.json``) or sparse (``.npz``) process saved by ``save``."""
    path = Path(path)
    if path.suffix.lower() != ".npz":
        return GaussianProcess.load(path)
    try:
        arrays = load_npz(path, GPError, "saved gpdmp Gaussian process", required=("meta",))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise GPError(f"cannot read Gaussian process file {str(path)!r}: {exc}") from None
    return gp_from_npz_arrays(arrays, str(path))


# ----------------------------------------------------------------------------- helpers


# ----------------------------------------------------------------------------- the process


class SparseGaussianProcess(_FittedGP):
    """Sparse multi-output GP regression (inducing points, Titsias 2009); see the module.

    Parameters
    ----------
    settings : GPSettings or None
        As in :class:`~gpdmp.core.gp.GaussianProcess`; the hyperparameters are fitted
        (``optimize=True``) by an exact GP with these options on a random subset of
        ``subset_size`` training points, or taken from ``init`` (``optimize=False``).
    kernel : ARDKernel, str or None
        As in :class:`~gpdmp.core.gp.GaussianProcess` (the kernel's form is shared).
    n_inducing : int
        Number m of inducing inputs (at most the number of distinct training inputs).
    subset_size : int
        Size of the seeded random subset of the hyperparameter fit (>= 2).
    kmeans_iter : int
        Lloyd iterations of the k-means placing the inducing inputs.

    Other Parameters
    ----------------
    groups, mean, normalize_x, standardize, optimize, n_restarts, seed, bounds, priors, init, max_iter : see GPSettings
        The fields of :class:`~gpdmp.core.gp.GPSettings`, as in
        :class:`~gpdmp.core.gp.GaussianProcess`; each replaces its field of ``settings``.

    Notes
    -----
    Memory O(n (D + outputs) + G m^2): the n x m kernel block between data and
    inducing inputs is never held whole (:func:`sparse_memory_bytes`). The predictive
    variance is that of the latent function unless ``noise=True``. With m equal to
    the number of distinct training inputs the model equals the exact GP at the same
    hyperparameters (to the jitter on Kuu).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> Q = rng.uniform(-0.15, 0.15, size=(400, 3))          # targets, metres
    >>> P = np.column_stack([np.sin(5 * Q[:, 0]), Q[:, 1] * Q[:, 2]])
    >>> gp = SparseGaussianProcess(mean="linear", n_inducing=50, subset_size=100).fit(Q, P)
    >>> mean, std = gp.predict(Q[:2], return_std=True)
    >>> mean.shape, std.shape
    ((2, 2), (2, 2))
    """

    def __init__(
        self,
        settings: GPSettings | None = None,
        *,
        kernel: Any = None,
        n_inducing: int = DEFAULT_N_INDUCING,
        subset_size: int = DEFAULT_SUBSET_SIZE,
        kmeans_iter: int = 25,
        **options: Any,
    ) -> None:
        st = GPSettings.of(settings, options, "SparseGaussianProcess")
        if st.mean not in MEAN_FUNCTIONS:
            raise GPError(f"mean must be one of {sorted(MEAN_FUNCTIONS)}, got {st.mean!r}")
        for name, v, lo in (
            ("n_restarts", st.n_restarts, 0),
            ("max_iter", st.max_iter, 1),
            ("n_inducing", n_inducing, 1),
            ("subset_size", subset_size, 2),
            ("kmeans_iter", kmeans_iter, 0),
        ):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or int(v) < lo:
                raise GPError(f"{name} must be an integer >= {lo}, got {v!r}")
        self._take_settings(st, kernel)
        self.n_inducing = int(n_inducing)
        self.subset_size = int(subset_size)
        self.kmeans_iter = int(kmeans_iter)
        self._fitted = False
        self._n_iter = 0

    # ------------------------------------------------------------------ fitting

    def fit(self, X: Any, Y: Any) -> SparseGaussianProcess:
        """Fit the preprocessing, hyperparameters, inducing inputs and statistics.

        Parameters
        ----------
        X : array_like, shape (n, D)
            Training inputs (e.g. target positions in metres), n >= 2.
        Y : array_like, shape (n, m) or (n,)
            Training outputs.

        Returns
        -------
        SparseGaussianProcess
            ``self``.
        """
        X = _inputs("X", X, None)
        if X.shape[0] < 2:
            raise GPError(f"need at least 2 training points, got {X.shape[0]}")
        if X.shape[1] == 0:
            raise GPError("X has no input dimensions")
        single = np.ndim(Y) == 1
        Y = _targets(Y, X.shape[0], None)
        _not_absurd("X", X)
        _not_absurd("Y", Y)
        n_groups = len(_resolve_groups(self.groups, Y.shape[1]))
        need = sparse_memory_bytes(
            X.shape[0], X.shape[1], Y.shape[1], min(self.n_inducing, X.shape[0]), n_groups
        )
        if need >= 2**28:
            cap = (
                _gp.MEMORY_LIMIT_BYTES
                if _gp.MEMORY_LIMIT_BYTES is not None
                else _gp._available_memory()
            )
            if cap is not None and need > cap:
                raise GPError(
                    f"n = {X.shape[0]} training points with {self.n_inducing} inducing points "
                    f"need ~{need / 2**30:.1f} GiB, more than the {cap / 2**30:.1f} GiB "
                    "available (gpdmp.core.gp.MEMORY_LIMIT_BYTES): use fewer inducing points"
                )
        self._fit_checked(X.copy(), Y.copy(), single, warm=None)
        return self

    _GROUP_STATE = ("theta", "P", "b", "w")

    def _extra_state(self) -> tuple[tuple[str, np.ndarray], ...]:
        return (("inducing inputs", self._Z),)

    def _exact_options(self) -> dict[str, Any]:
        return {
            "groups": self.groups,
            "mean": self.mean,
            "normalize_x": self.normalize_x,
            "standardize": self.standardize,
            "optimize": self.optimize,
            "n_restarts": self.n_restarts,
            "seed": self.seed,
            "bounds": self.bounds,
            "priors": self.priors,
            "max_iter": self.max_iter,
            "kernel": self.kernel,
        }

    def _fit(
        self, X: np.ndarray, Y: np.ndarray, single: bool, warm: dict[str, Hyperparameters] | None
    ) -> None:
        n, D = X.shape
        m_out = Y.shape[1]
        groups = _resolve_groups(self.groups, m_out)
        spread = _nonzero_scale(X.std(axis=0), np.abs(X).max(axis=0))
        pre_x = (X.mean(axis=0), spread) if self.normalize_x else (np.zeros(D), np.ones(D))
        Xn = (X - pre_x[0]) / pre_x[1]
        p = MEAN_FUNCTIONS[self.mean](D)
        if p == 0:
            coef = np.zeros((0, m_out))
        else:
            H = np.ones((n, p))
            if p > 1:
                H[:, 1:] = Xn
            coef = np.linalg.lstsq(H, Y, rcond=None)[0]
        pre = _Preprocessing(pre_x[0], pre_x[1], self.mean, coef, np.ones(m_out))
        if self.standardize:
            R = Y - pre.prior_mean(Xn)
            y_scale = _nonzero_scale(R.std(axis=0), np.abs(Y).max(axis=0))
        else:
            y_scale = np.ones(m_out)
        self._pre = _Preprocessing(pre_x[0], pre_x[1], self.mean, coef, y_scale)
        self._X, self._Y, self._single = X, Y, single
        self._Xn, self._Ys = self._pre.xn(X), self._pre.ys(self._pre.xn(X), Y)
        # hyperparameters: an exact fit on a seeded subset (or init/warm as given)
        rng = np.random.default_rng(self.seed)
        self._n_iter = 0
        if self.optimize:
            sub = np.sort(rng.choice(n, min(n, self.subset_size), replace=False))
            exact = GaussianProcess(**self._exact_options())
            if warm is not None:
                exact.init = warm
            elif self.init is not None:
                exact.init = self.init
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", GPJitterWarning)
                exact.fit(X[sub], Y[sub])
            hps = exact.hyperparameters
            self._n_iter = exact.n_iter
        else:
            hps = {}
        self._groups: list[_SGroup] = []
        for name, cols in groups.items():
            hp = hps.get(name) if hps else self._init_for(name)
            self._groups.append(_SGroup(name, cols, self._theta_from(hp, D), self.kernel))
        # inducing inputs: k-means on the distinct normalised inputs
        uniq = np.unique(self._Xn, axis=0)
        m = min(self.n_inducing, len(uniq))
        if m == len(uniq):
            Z = uniq
        else:
            Z = _kmeans(self._Xn, m, self.seed, self.kmeans_iter)
        self._Z = np.ascontiguousarray(Z)
        self._fitted = True
        self.recompute()

    def _theta_from(self, hp: Hyperparameters | None, D: int) -> np.ndarray:
        if hp is None:
            spread_n = _nonzero_scale(self._Xn.std(axis=0), np.abs(self._Xn).max(axis=0))
            return np.concatenate([[0.0, math.log(0.1)], np.log(spread_n)])
        if len(hp.lengthscales) != D:
            raise GPError(f"init has {len(hp.lengthscales)} lengthscales for {D} input dimensions")
        ell = np.asarray(hp.lengthscales) / self._pre.x_scale
        return np.concatenate([[math.log(hp.signal_std), math.log(hp.noise_std)], np.log(ell)])

    def _factor_uu(self, g: _SGroup, jitter: float | None = None) -> None:
        Kuu = g.kernel(self._Z, self._Z)
        base = _KUU_JITTER * g.sf2
        if jitter is None:
            L, extra = _cholesky(Kuu, base)
            g.jitter = base + extra
        else:
            A = np.array(Kuu, order="F")
            A.flat[:: len(A) + 1] += jitter
            L, info = lapack.dpotrf(A, lower=1, clean=1, overwrite_a=1)
            if info != 0:
                raise GPError(
                    f"the inducing-point kernel of group {g.name!r} is not positive definite"
                )
            g.jitter = jitter
        g.Luu = L

    def _finish_group(self, g: _SGroup) -> None:
        """LB, c and w from P and b."""
        m = len(self._Z)
        B = np.array(g.P, order="F")
        B.flat[:: m + 1] += 1.0
        LB, info = lapack.dpotrf(B, lower=1, clean=1, overwrite_a=1)
        if info != 0:
            raise GPError(f"group {g.name!r}: I + P is not positive definite (damaged state)")
        g.LB = LB
        g.c = solve_triangular(LB, g.b, lower=True, check_finite=False)
        t = solve_triangular(LB, g.c, lower=True, trans="T", check_finite=False)
        g.w = np.ascontiguousarray(
            solve_triangular(g.Luu, t, lower=True, trans="T", check_finite=False)
        )

    def recompute(self) -> SparseGaussianProcess:
        """Recompute every factor and statistic from the data at the current hyperparameters.

        The preprocessing and the inducing inputs are kept. After :meth:`add` this gives
        the same predictions to rounding error.
        """
        self._check_fitted()
        with _blas_limit(len(self._X)):
            for g in self._groups:
                self._factor_uu(g)
                g.P, g.b = _statistics(g, self._Z, self._Xn, self._Ys[:, g.cols])
                self._finish_group(g)
        self._build_fast()
        return self

    def refit(self) -> SparseGaussianProcess:
        """Re-estimate preprocessing, hyperparameters (warm start) and inducing inputs."""
        self._check_fitted()
        warm = self.hyperparameters
        self._fit_checked(self._X.copy(), self._Y.copy(), self._single, warm=warm)
        return self

    # ------------------------------------------------------------------ incremental

    def add(self, X: Any, Y: Any) -> SparseGaussianProcess:
        """Add training points: O(p m^2 + m^3) per group, exact in the sparse model.

        Inducing inputs, hyperparameters and preprocessing stay as they are (call
        :meth:`refit` to re-place and re-estimate them). Shapes as in
        :meth:`gpdmp.core.gp.GaussianProcess.add`.
        """
        self._check_fitted()
        Xa, Ya = self._new_points(X, Y)
        if len(Xa) == 0:
            return self
        _not_absurd("X", Xa)
        _not_absurd("Y", Ya)
        Xn_new = self._pre.xn(Xa)
        Ys_new = self._pre.ys(Xn_new, Ya)
        new_state = []
        with _blas_limit(len(self._X) + len(Xa)):
            for g in self._groups:
                dP, db = _statistics(g, self._Z, Xn_new, Ys_new[:, g.cols])
                new_state.append((g.P + dP, g.b + db))
            for g, (P, b) in zip(self._groups, new_state, strict=True):
                g.P, g.b = P, b
                self._finish_group(g)
        self._X = np.vstack([self._X, Xa])
        self._Y = np.vstack([self._Y, Ya])
        self._Xn = np.vstack([self._Xn, Xn_new])
        self._Ys = np.vstack([self._Ys, Ys_new])
        self._build_fast()
        return self

    # ------------------------------------------------------------------ prediction

    def _build_fast(self) -> None:
        """Precompute the arrays of the single-query path."""
        self._D, self._m = self._X.shape[1], self._Y.shape[1]
        self._shape1 = (self._D,)
        G = len(self._groups)
        W = np.empty((self._D, G))  # -1/2 / l^2 (normalised units), one column per group
        A = np.empty((len(self._Z), self._m))  # sf^2 w y_scale, original column order
        gidx = np.empty(self._m, dtype=np.intp)
        ys = self._pre.y_scale
        for gi, g in enumerate(self._groups):
            W[:, gi] = -0.5 / g.ell**2
            A[:, g.cols] = g.w * (g.sf2 * ys[g.cols])
            gidx[g.cols] = gi
        self._W, self._A, self._gidx = W, A, gidx
        self._arange_m = np.arange(self._m)
        # var = sf^2 - k^T C k with C = Luu^-T (I - (I + P)^-1) Luu^-1 = Kuu^-1 - Sigma
        m = len(self._Z)
        C = np.empty((G, m, m))
        for gi, g in enumerate(self._groups):
            Li, _ = lapack.dtrtri(g.Luu, lower=1)
            M = solve_triangular(g.LB, Li, lower=True, check_finite=False)
            C[gi] = (Li.T @ Li - M.T @ M) * (g.sf2 * g.sf2)
        self._C = C
        self._sf2 = np.array([g.sf2 for g in self._groups])

    def predict_one(self, x: Any, return_std: bool = False) -> Any:
        """One query (shape (D,)): mean (m,), and std (m,) when ``return_std``."""
        self._check_fitted()
        xa = np.asarray(x, dtype=float)
        if xa.shape != self._shape1:
            raise GPError(f"query must have shape ({self._D},), got {xa.shape}")
        if not np.all(np.isfinite(xa)):
            raise GPError("query contains NaN or infinite values")
        pre = self._pre
        xn = (xa - pre.x_offset) / pre.x_scale
        d = self._Z - xn
        d *= d
        E = d @ self._W  # (m, G): -r^2 / 2 per group
        if isinstance(self.kernel, SquaredExponential):
            np.exp(E, out=E)
        else:
            E *= -2.0
            E = self.kernel.profile(E)
        if len(self._groups) == 1:
            mean = E[:, 0] @ self._A
        else:
            mean = (E.T @ self._A)[self._gidx, self._arange_m]
        mean += pre.prior_mean(xn[None, :])[0]
        if not math.isfinite(float(mean.sum())):
            raise _nonfinite_prediction("mean")
        if not return_std:
            return mean[0] if self._single else mean
        Et = E.T[:, :, None]  # (G, m, 1): k_u / sf^2 per group
        var = self._sf2 - (np.matmul(self._C, Et) * Et).sum(axis=(1, 2))
        if not np.all(var > 0.0):
            if np.any(var != var):
                raise _nonfinite_prediction("deviation")
            var = np.maximum(var, 0.0)
        np.sqrt(var, out=var)
        std = pre.y_scale * var[self._gidx]
        return (mean[0], std[0]) if self._single else (mean, std)

    def predict(
        self,
        Xq: Any,
        return_std: bool = False,
        return_cov: bool = False,
        noise: bool = False,
    ) -> Any:
        """Predictive mean and optionally deviation or covariance (shapes as the exact GP).

        Parameters
        ----------
        Xq : array_like, shape (q, D) or (D,)
        return_std, return_cov, noise
            As in :meth:`gpdmp.core.gp.GaussianProcess.predict`.
        """
        self._check_fitted()
        if return_std and return_cov:
            raise GPError("ask for return_std or return_cov, not both")
        Xa = _as_array("Xq", Xq)
        one = Xa.ndim == 1
        if one:
            Xa = Xa[None, :]
        Xa = _inputs("Xq", Xa, self._D)
        Xn = self._pre.xn(Xa)
        q, m_out = len(Xa), self._m
        mean = np.empty((q, m_out))
        std = np.empty((q, m_out)) if return_std else None
        cov = np.empty((q, q, m_out)) if return_cov else None
        chunk = q if return_cov else _CHUNK
        ys = self._pre.y_scale
        with _blas_limit(len(self._X)) if q >= 64 else contextlib.nullcontext():
            for a in range(0, max(q, 1), chunk):
                b = min(q, a + chunk)
                Xb = Xn[a:b]
                mean[a:b] = self._pre.prior_mean(Xb)
                for g in self._groups:
                    sel = g.sel
                    Ku = g.kernel(self._Z, Xb)  # (m, qb)
                    mean[a:b, sel] += (Ku.T @ g.w) * ys[sel]
                    if not (return_std or return_cov):
                        continue
                    V1 = solve_triangular(g.Luu, Ku, lower=True, check_finite=False)
                    V2 = solve_triangular(g.LB, V1, lower=True, check_finite=False)
                    extra = g.sn2 if noise else 0.0
                    if return_std:
                        var = (
                            g.sf2
                            + extra
                            - np.einsum("ij,ij->j", V1, V1)
                            + np.einsum("ij,ij->j", V2, V2)
                        )
                        std[a:b, sel] = np.sqrt(np.maximum(var, 0.0))[:, None] * ys[sel]
                    else:
                        C = g.kernel(Xb, Xb) - V1.T @ V1 + V2.T @ V2
                        C = 0.5 * (C + C.T)
                        C.flat[:: len(Xb) + 1] += extra
                        cov[:, :, sel] = C[:, :, None] * (ys[sel] ** 2)
        return self._batch_result(mean, std, cov, one)

    def _group_posterior(self, g: _SGroup, Xa: np.ndarray, Xb: np.ndarray | None) -> np.ndarray:
        """Posterior covariance of the sparse model for group g (normalised inputs)."""

        def parts(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            V1 = solve_triangular(g.Luu, g.kernel(self._Z, X), lower=True, check_finite=False)
            return V1, solve_triangular(g.LB, V1, lower=True, check_finite=False)

        V1a, V2a = parts(Xa)
        V1b, V2b = (V1a, V2a) if Xb is None else parts(Xb)
        return g.kernel(Xa, Xa if Xb is None else Xb) - V1a.T @ V1b + V2a.T @ V2b

    @property
    def noise_variances(self) -> dict[str, float]:
        """Variance of a new observation's noise per group (sn^2, standardised units)."""
        self._check_fitted()
        return {g.name: g.sn2 for g in self._groups}

    # ------------------------------------------------------------------ likelihood, LOO

    def log_marginal_likelihood(self) -> float:
        """Titsias's collapsed lower bound on the log marginal likelihood (standardised).

        ``log N(y | 0, Q + sn^2 I) - tr(K - Q) / (2 sn^2)`` summed over groups and
        outputs, at the fitted hyperparameters and inducing inputs.
        """
        self._check_fitted()
        n = len(self._X)
        total = 0.0
        for g in self._groups:
            Yg = self._Ys[:, g.cols]
            mg = g.cols.size
            quad = (float(np.vdot(Yg, Yg)) / g.sn2 - float(np.vdot(g.c, g.c))) * 0.5
            logdet = mg * (float(np.sum(np.log(np.diag(g.LB)))) + 0.5 * n * math.log(g.sn2))
            trace = 0.5 * mg * (n * g.sf2 / g.sn2 - float(np.trace(g.P)))
            total += -quad - logdet - 0.5 * n * mg * _LOG_2PI - trace
        return total

    def loo(self) -> LOOResult:
        """Leave-one-out predictions of the sparse model (covariance Q + sn^2 I), O(n m^2).

        The closed form of R&W eq. 5.12 applied to the approximate covariance, by the
        Woodbury identity; hyperparameters, inducing inputs and preprocessing held.
        """
        self._check_fitted()
        n, m_out = self._Y.shape
        mu = np.empty((n, m_out))
        var = np.empty((n, m_out))
        with _blas_limit(n):
            for g in self._groups:
                sn = math.sqrt(g.sn2)
                t = solve_triangular(g.LB, g.c, lower=True, trans="T", check_finite=False)
                for a in range(0, n, _CHUNK):
                    e = min(n, a + _CHUNK)
                    Kuf = g.kernel(self._Z, self._Xn[a:e])
                    A = solve_triangular(g.Luu, Kuf, lower=True, check_finite=False) / sn
                    V = solve_triangular(g.LB, A, lower=True, check_finite=False)
                    d = (1.0 - np.einsum("ij,ij->j", V, V)) / g.sn2  # diag of (Q + sn^2 I)^-1
                    Yc = self._Ys[a:e, g.cols]
                    alpha = (Yc - (A.T @ t) * sn) / g.sn2
                    mu[a:e, g.cols] = Yc - alpha / d[:, None]
                    var[a:e, g.cols] = (1.0 / d)[:, None]
        if not np.all(var > 0):  # the approximation's variances: positive, or no answer
            raise _nonfinite_prediction("leave-one-out prediction")
        # the same assembly as the exact GP's (same attribute names for the data)
        return self._loo_result(mu, var)

    # ------------------------------------------------------------------ properties

    @property
    def n_inducing_points(self) -> int:
        """Number m of inducing inputs actually used."""
        self._check_fitted()
        return len(self._Z)

    @property
    def inducing_points(self) -> np.ndarray:
        """The inducing inputs in input units (a copy), shape (m, D)."""
        self._check_fitted()
        return self._Z * self._pre.x_scale + self._pre.x_offset

    @property
    def n_iter(self) -> int:
        """L-BFGS-B iterations of the subset's hyperparameter fit."""
        self._check_fitted()
        return self._n_iter

    @property
    def jitter(self) -> dict[str, float]:
        """Diagonal jitter on the inducing-point kernel Kuu per group."""
        self._check_fitted()
        return {g.name: g.jitter for g in self._groups}

    def memory_bytes(self) -> int:
        """:func:`sparse_memory_bytes` of this fitted process."""
        self._check_fitted()
        return sparse_memory_bytes(len(self._X), self._D, self._m, len(self._Z), len(self._groups))

    def __repr__(self) -> str:
        state = (
            f"n={len(self._X)}, m={self._Y.shape[1]}, inducing={len(self._Z)}"
            if self._fitted
            else "unfitted"
        )
        return f"SparseGaussianProcess(groups={self.groups!r}, mean={self.mean!r}, {state})"

    # ------------------------------------------------------------------ persistence

    def npz_arrays(self) -> dict[str, np.ndarray]:
        """Every array :meth:`save` writes (``meta`` is the JSON header)."""
        self._check_fitted()
        return _gp_sparse_io.sparse_npz_arrays(self)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Save to ``.npz`` (atomically: an existing file is never left half-written)."""
        path = Path(path)
        if path.suffix.lower() != ".npz":
            raise GPError(f"a sparse GP is saved to .npz, got {path.name!r}")
        arrays = self.npz_arrays()
        with atomic_write(path, "wb", error_cls=GPError) as fh:
            np.savez(fh, **arrays)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SparseGaussianProcess:
        """Load a process written by :meth:`save`; every array is validated.

        The statistics P and b are recomputed from the data and compared with the
        stored ones, so an edited file raises :class:`~gpdmp.errors.GPError`.
        """
        path = Path(path)
        try:
            arrays = load_npz(path, GPError, "saved gpdmp Gaussian process", required=("meta",))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise GPError(f"cannot read Gaussian process file {str(path)!r}: {exc}") from None
        return cls.from_npz_arrays(arrays, str(path))

    @classmethod
    def from_npz_arrays(cls, arrays: Mapping[str, np.ndarray], where: str) -> SparseGaussianProcess:
        """Rebuild a process from :meth:`npz_arrays` (validated as in :meth:`load`)."""
        meta, arrays = split_header(arrays, where)
        if not isinstance(meta, dict) or meta.get("format") != _FORMAT:
            raise GPError(f"{where!r} is not a saved gpdmp sparse Gaussian process")
        if meta.get("version") != _FORMAT_VERSION or isinstance(meta.get("version"), bool):
            raise GPError(f"{where!r} has format version {meta.get('version')!r}, expected 1")
        try:
            return _gp_sparse_io.rebuild_sparse(cls, meta, arrays)
        except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
            if isinstance(exc, GPError):
                raise GPError(f"{where!r} is a damaged Gaussian process file: {exc}") from None
            raise GPError(f"{where!r} is an incomplete Gaussian process file: {exc}") from None
