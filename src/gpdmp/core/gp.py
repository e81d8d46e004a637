"""Gaussian-process regression engine (paper section II, eqs. 1-5).

A Gaussian process with a stationary ARD covariance (:mod:`gpdmp.core.kernels`; by
default the squared exponential of the paper's eq. 2) plus noise,

    k(x, x') = sf^2 exp(-1/2 sum_d (x_d - x'_d)^2 / l_d^2) + sn^2 delta(x, x'),

whose hyperparameters (sf, sn, l_1..l_D) maximise the log marginal likelihood
(Rasmussen & Williams 2006, eq. 5.8) with its analytic gradient (R&W eq. 5.9), by
L-BFGS-B on their logarithms, within bounds, from seeded restarts, optionally with
log-normal priors (a MAP estimate).

Multi-output: the outputs are split into *groups*; the outputs of one group share one
set of hyperparameters, hence one covariance matrix and one Cholesky factor, and their
log marginal likelihoods add. ``groups="shared"`` puts every output in one group (as
scikit-learn does), ``groups="per_output"`` gives every output its own, and a mapping
``{"goal": [0, 1, 2, 3], "w_j1": range(4, 29), ...}`` names the groups.

Everything goes through Cholesky factors (LAPACK ``potrf``/``potrs``/``potri`` and
triangular solves): the predictive mean is eq. (4), the variance eq. (5), the
posterior covariance between query sets its matrix form, the leave-one-out
predictions R&W eq. (5.12), and adding training points extends the factor by a block
update in O(n^2) per point.

Units: inputs and outputs are in whatever units the caller uses (the skills pass
target positions in metres and DMP parameters in radians/seconds); lengthscales are
reported in input units, signal and noise deviations relative to each output's scale
(see :class:`GaussianProcess`).
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from scipy.linalg import lapack, solve_triangular

from gpdmp._io import atomic_write, load_json, load_npz
from gpdmp.core._gp import io as _gp_io
from gpdmp.core._gp.checks import (
    MAX_ABS_VALUE,
    _inputs,
    _nonfinite_prediction,
    _nonzero_scale,
    _not_absurd,
    _resolve_groups,
    _targets,
)
from gpdmp.core._gp.io import split_header
from gpdmp.core._gp.linalg import (
    LOG_2PI,
    _cholesky,
    _lml_grad,
    log_marginal_likelihood_and_gradient,
)
from gpdmp.core._gp.optimize import optimize_group
from gpdmp.core._gp.predict import PredictMixin
from gpdmp.core._gp.resources import (
    _available_memory,
    _process_vm,
    _rlimit_room,
    kernel_memory_bytes,
)
from gpdmp.core._gp.state import _FittedGP, _Group, _Preprocessing
from gpdmp.core.gp_params import (
    MEAN_FUNCTIONS,
    GPBounds,
    GPJitterWarning,
    GPPriors,
    GPSettings,
    Hyperparameters,
    LogNormalPrior,
    LOOResult,
    MeanKind,
)
from gpdmp.core.kernels import Kernel, Matern52, SquaredExponential, _sqdiff, se_kernel
from gpdmp.errors import GPError

try:  # optional (installed with scikit-learn): keeps small factorizations single-threaded
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - exercised only without threadpoolctl
    ThreadpoolController = None

__all__ = [
    "MEAN_FUNCTIONS",
    "GPBounds",
    "GPJitterWarning",
    "GPPriors",
    "GPSettings",
    "GaussianProcess",
    "Hyperparameters",
    "Kernel",
    "LOOResult",
    "LogNormalPrior",
    "Matern52",
    "SquaredExponential",
    "kernel_memory_bytes",
    "log_marginal_likelihood_and_gradient",
    "se_kernel",
]

# names kept importable from here (moved to the modules above)
_LOG_2PI = LOG_2PI
_REEXPORTED = (
    _available_memory,
    _process_vm,
    _rlimit_room,
    _sqdiff,
    _nonfinite_prediction,
    MAX_ABS_VALUE,
    MeanKind,
    Kernel,
    Matern52,
    se_kernel,
    LogNormalPrior,
    log_marginal_likelihood_and_gradient,
)
_FORMAT = _gp_io.FORMAT
_FORMAT_VERSION = _gp_io.FORMAT_VERSION
#: Largest Gaussian-process .json file read by :meth:`GaussianProcess.load`, bytes (the
#: factors are stored as text there: about 20 bytes per value).
_MAX_JSON_FILE = 2**30

#: Below this many training points BLAS runs single-threaded during fits and batch
#: work: threads cost more than they give on small matrices, and far more when the
#: cores are shared.
SMALL_N_SINGLE_THREAD = 1500
#: From this many training points BLAS and LAPACK run single-threaded again: the
#: OpenBLAS bundled with scipy crashes (segmentation fault) in its multi-threaded
#: Cholesky ``dpotrf`` for n >= 16000; one thread is safe. Between the two thresholds
#: BLAS uses its default threads.
LARGE_N_SINGLE_THREAD = 12000
#: Memory the kernel matrices of a fit may use, bytes; None: what this process can
#: still get: the least of the memory the system has available (``MemAvailable`` of
#: /proc/meminfo, the cgroup limit, ``os.sysconf``) and the room left under the
#: process's address-space and data-segment limits (``RLIMIT_AS``, ``RLIMIT_DATA``
#: minus what it already maps, ``VmSize``/``VmData`` of /proc/self/status).
MEMORY_LIMIT_BYTES: int | None = None
_CONTROLLER: Any = None


def _single_thread(n: int) -> bool:
    """Whether a problem of n training points runs BLAS single-threaded."""
    return n < SMALL_N_SINGLE_THREAD or n >= LARGE_N_SINGLE_THREAD


def _blas_limit(n: int) -> contextlib.AbstractContextManager[Any]:
    """Context limiting BLAS to one thread for small and very large problems.

    Small: threads cost more than they give. Very large (``n >=
    LARGE_N_SINGLE_THREAD``): scipy's bundled OpenBLAS crashes in threaded ``dpotrf``.
    """
    global _CONTROLLER
    if not _single_thread(n):
        return contextlib.nullcontext()
    if ThreadpoolController is None:
        if n >= LARGE_N_SINGLE_THREAD:
            raise GPError(
                f"n = {n} training points need threadpoolctl (pip install threadpoolctl): "
                "the multi-threaded OpenBLAS Cholesky crashes at this size"
            )
        return contextlib.nullcontext()
    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1, user_api="blas")


def _batch_limit(n: int, q: int) -> contextlib.AbstractContextManager[Any]:
    """:func:`_blas_limit` for batches of q queries (a few queries are not worth its cost)."""
    return _blas_limit(n) if q >= 64 else contextlib.nullcontext()


def _check_memory(n: int, n_inputs: int, n_groups: int, optimize: bool) -> None:
    """GPError (not a MemoryError halfway through) when the kernel matrices cannot fit."""
    need = kernel_memory_bytes(n, n_inputs, n_groups, optimize)
    if need < 2**28:  # 256 MiB: never worth asking
        return
    cap = MEMORY_LIMIT_BYTES if MEMORY_LIMIT_BYTES is not None else _gp_resources_available()
    if cap is not None and need > cap:
        raise GPError(
            f"n = {n} training points need ~{need / 2**30:.1f} GiB for the kernel matrices "
            f"({n_groups} group(s){', optimizing' if optimize else ''}), more than the "
            f"{cap / 2**30:.1f} GiB available to this process (free memory and room "
            "under its RLIMIT_AS/RLIMIT_DATA limits; gpdmp.core.gp.MEMORY_LIMIT_BYTES): use fewer "
            "points or fewer groups"
        )


def _gp_resources_available() -> int | None:
    from gpdmp.core._gp import resources as _gp_resources

    return _gp_resources._available_memory()


def _out_of_memory(n: int, exc: MemoryError) -> GPError:
    return GPError(
        f"out of memory fitting n = {n} training points ({type(exc).__name__}: {exc}): "
        "use fewer points or fewer groups"
    )


def _small_blas(method: Any) -> Any:
    """Run a GaussianProcess method under :func:`_blas_limit` of its training size."""

    @functools.wraps(method)
    def wrapper(self: GaussianProcess, *args: Any, **kwargs: Any) -> Any:
        n = len(self._X) if getattr(self, "_fitted", False) else 0
        with _blas_limit(n):
            return method(self, *args, **kwargs)

    return wrapper


def _factor(Xn: np.ndarray, g: _Group) -> tuple[np.ndarray, np.ndarray, float]:
    """Kernel matrix without noise, the Cholesky factor of K + sn^2 I, and the jitter."""
    Kf = g.kernel.with_params(math.exp(g.theta[0]), g.ell)(Xn, Xn)  # sf = exp(log sf)
    L, jit = _cholesky(Kf, g.sn2)
    return Kf, L, jit


class GaussianProcess(PredictMixin, _FittedGP):
    """Multi-output Gaussian-process regression with an ARD kernel (paper eqs. 1-5).

    Parameters
    ----------
    settings : GPSettings or None
        All options at once; the keyword arguments below replace its fields.
    kernel : ARDKernel, str or None
        The covariance's form: :class:`~gpdmp.core.kernels.SquaredExponential`
        (default, paper eq. 2) or :class:`~gpdmp.core.kernels.Matern52` (or their
        names). Its own parameter values are not used: sf and the lengthscales are
        fitted per group.
    Other Parameters
    ----------------
    groups : "shared", "per_output" or mapping of str to column indices
        Which outputs share hyperparameters (and one Cholesky factor). A mapping must
        put every output column in exactly one group, e.g.
        ``{"goal": [0, 1, 2, 3], "w_j1": range(4, 29), ...}``.
    mean : {"zero", "constant", "linear"}
        Prior mean function, fitted per output by least squares before the GP models
        the residuals. "constant" with ``standardize=True`` is scikit-learn's
        ``normalize_y=True``; "zero" without standardisation is its default.
    normalize_x : bool
        Express inputs relative to their mean and standard deviation; lengthscale
        bounds, priors and restarts are then relative to each input's spread.
    standardize : bool
        Divide each output's residual by its standard deviation, so that outputs of
        very different scales (joint angles, DMP weights, durations) can share a
        kernel.
    optimize : bool
        Fit the hyperparameters by maximising the log marginal likelihood; when
        False, ``init`` (or the default start) is used as given.
    n_restarts : int
        Additional optimizer starts drawn log-uniformly (seeded) besides ``init``.
    seed : int
        Seed of the restarts.
    bounds : GPBounds
        Box bounds of the hyperparameters.
    priors : GPPriors or None
        Optional log-normal priors (the objective becomes the log posterior).
    init : Hyperparameters, mapping of group name to Hyperparameters, or None
        First optimizer start (or the fixed values when ``optimize=False``).
        Default: sf = 1, sn = 0.1, l_d = standard deviation of input d.
    max_iter : int
        Maximum L-BFGS-B iterations per start.

    Notes
    -----
    The reported log marginal likelihood is that of the standardised residuals
    (what the optimizer maximises, and what scikit-learn reports with
    ``normalize_y=True``). The predictive variance is that of the latent function
    (eq. 5 without the noise term) unless ``noise=True`` is passed to
    :meth:`predict`. Memory: one n x n factor per group plus O(n m).

    Examples
    --------
    >>> import numpy as np
    >>> from gpdmp.core.gp import GaussianProcess
    >>> rng = np.random.default_rng(0)
    >>> Q = rng.uniform(-0.15, 0.15, size=(40, 3))          # targets, metres
    >>> P = np.column_stack([np.sin(5 * Q[:, 0]), Q[:, 1] * Q[:, 2]])
    >>> gp = GaussianProcess(mean="linear").fit(Q, P)
    >>> mean, std = gp.predict(Q[:2], return_std=True)
    >>> mean.shape, std.shape
    ((2, 2), (2, 2))
    """

    def __init__(
        self, settings: GPSettings | None = None, *, kernel: Any = None, **options: Any
    ) -> None:
        s = GPSettings.of(settings, options, "GaussianProcess")
        if s.mean not in MEAN_FUNCTIONS:
            raise GPError(f"mean must be one of {sorted(MEAN_FUNCTIONS)}, got {s.mean!r}")
        if int(s.n_restarts) < 0 or int(s.max_iter) < 1:
            raise GPError("n_restarts must be >= 0 and max_iter >= 1")
        self._take_settings(s, kernel)

    @property
    def settings(self) -> GPSettings:
        """The current options as one :class:`GPSettings`."""
        return GPSettings(
            groups=self.groups,
            mean=self.mean,
            normalize_x=self.normalize_x,
            standardize=self.standardize,
            optimize=self.optimize,
            n_restarts=self.n_restarts,
            seed=self.seed,
            bounds=self.bounds,
            priors=self.priors,
            init=self.init,
            max_iter=self.max_iter,
        )

    # ------------------------------------------------------------------ fitting

    def fit(self, X: Any, Y: Any) -> GaussianProcess:
        """Fit the preprocessing, the hyperparameters and the Cholesky factors.

        Parameters
        ----------
        X : array_like, shape (n, D)
            Training inputs (e.g. target positions in metres), n >= 2.
        Y : array_like, shape (n, m) or (n,)
            Training outputs (e.g. DMP parameters).

        Returns
        -------
        GaussianProcess
            ``self``.

        Raises
        ------
        GPError
            Bad or absurd inputs; kernel matrices that would not fit in the memory this
            process can still use (checked before allocating them, see
            :data:`MEMORY_LIMIT_BYTES`), or a ``MemoryError`` during the fit; an
            overflow or a non-finite fitted state.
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
        _check_memory(X.shape[0], X.shape[1], n_groups, self.optimize)
        try:
            with _blas_limit(X.shape[0]):
                self._fit_checked(X.copy(), Y.copy(), single, warm=None)
        except MemoryError as exc:
            self._fitted = False
            raise _out_of_memory(X.shape[0], exc) from None
        return self

    def _out_of_memory_error(self, n: int, exc: MemoryError) -> BaseException:
        return _out_of_memory(n, exc)  # past the estimate of _check_memory

    _GROUP_STATE = ("theta", "L", "alpha")

    def _extra_state(self) -> tuple[tuple[str, np.ndarray], ...]:
        return (("Ys", self._Ys),)

    @_small_blas
    def refit(self) -> GaussianProcess:
        """Re-estimate preprocessing and hyperparameters on all current training data.

        The current hyperparameters are the first optimizer start. This is the explicit
        (O(n^3) per optimizer step) counterpart of :meth:`add`.
        """
        self._check_fitted()
        warm = self.hyperparameters
        self._fit_checked(self._X.copy(), self._Y.copy(), self._single, warm=warm)
        return self

    def _preprocess(self, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fit the normalisation, mean function and scales; the inputs' spread and R."""
        n, D = X.shape
        m = Y.shape[1]
        spread = _nonzero_scale(X.std(axis=0), np.abs(X).max(axis=0))
        pre_x = (X.mean(axis=0), spread) if self.normalize_x else (np.zeros(D), np.ones(D))
        Xn = (X - pre_x[0]) / pre_x[1]
        p = MEAN_FUNCTIONS[self.mean](D)
        if p == 0:
            coef = np.zeros((0, m))
            R = Y
        else:
            H = np.ones((n, p))
            if p > 1:
                H[:, 1:] = Xn
            coef = np.linalg.lstsq(H, Y, rcond=None)[0]
            R = Y - H @ coef
        if self.standardize:
            y_scale = _nonzero_scale(R.std(axis=0), np.abs(Y).max(axis=0))
        else:
            y_scale = np.ones(m)
        self._pre = _Preprocessing(pre_x[0], pre_x[1], self.mean, coef, y_scale)
        return Xn, R / y_scale

    def _fit(
        self, X: np.ndarray, Y: np.ndarray, single: bool, warm: dict[str, Hyperparameters] | None
    ) -> None:
        D = X.shape[1]
        groups = _resolve_groups(self.groups, Y.shape[1])
        Xn, Ys = self._preprocess(X, Y)
        self._X, self._Y, self._Xn, self._Ys = X, Y, Xn, Ys
        self._single = single
        self._spread_n = _nonzero_scale(X.std(axis=0), np.abs(X).max(axis=0)) / self._pre.x_scale
        self._groups: list[_Group] = []
        self._n_iter = 0
        D2 = _sqdiff(Xn) if self.optimize else None  # shared by every group's optimizer
        for name, cols in groups.items():
            start = warm.get(name) if warm else None
            theta = self._theta_from(start if start is not None else self._init_for(name), D)
            if D2 is not None:
                theta, nit = optimize_group(self, self._Ys[:, cols], theta, name, D2)
                self._n_iter += nit
            self._groups.append(_Group(name, cols, theta, self.kernel))
        self._fitted = True
        self.recompute()

    def _theta_from(self, hp: Hyperparameters | None, D: int) -> np.ndarray:
        if hp is None:
            return np.concatenate([[0.0, math.log(0.1)], np.log(self._spread_n)])
        if len(hp.lengthscales) != D:
            raise GPError(f"init has {len(hp.lengthscales)} lengthscales for {D} input dimensions")
        ell = np.asarray(hp.lengthscales) / self._pre.x_scale
        return np.concatenate([[math.log(hp.signal_std), math.log(hp.noise_std)], np.log(ell)])

    @_small_blas
    def recompute(self) -> GaussianProcess:
        """Recompute every Cholesky factor from scratch at the current hyperparameters.

        The preprocessing (normalisation, mean function, scales) is kept. After
        :meth:`add` this gives the same predictions to rounding error.
        """
        self._check_fitted()
        for g in self._groups:
            _, L, jit = _factor(self._Xn, g)
            g.L, g.jitter = L, jit
            g.z = np.ascontiguousarray(
                solve_triangular(L, self._Ys[:, g.cols], lower=True, check_finite=False)
            )
            g.alpha = np.ascontiguousarray(
                solve_triangular(L, g.z, lower=True, trans="T", check_finite=False)
            )
            if jit > 0.0:
                warnings.warn(
                    f"GP group {g.name!r}: added jitter {jit:.3g} to the diagonal "
                    f"(noise variance {g.sn2:.3g}) to factorize the covariance",
                    GPJitterWarning,
                    stacklevel=3,
                )
        self._build_fast()
        return self

    # ------------------------------------------------------------------ incremental

    @_small_blas
    def add(self, X: Any, Y: Any) -> GaussianProcess:
        """Add training points, updating the Cholesky factors in O(n^2) per point.

        Hyperparameters and preprocessing stay as they are (call :meth:`refit` to
        re-optimise them). The result equals :meth:`recompute` to rounding error.

        Parameters
        ----------
        X : array_like, shape (p, D) or (D,)
        Y : array_like, shape (p, m), (m,) or, for a single-output process, (p,)
        """
        self._check_fitted()
        Xa, Ya = self._new_points(X, Y)
        if len(Xa) == 0:
            return self
        _not_absurd("X", Xa)
        _not_absurd("Y", Ya)
        _check_memory(len(self._X) + len(Xa), Xa.shape[1], len(self._groups), False)
        Xn_new = self._pre.xn(Xa)
        Ys_new = self._pre.ys(Xn_new, Ya)
        n, p = len(self._X), len(Xa)
        for g in self._groups:
            K12 = g.kernel(self._Xn, Xn_new)
            K22 = g.kernel(Xn_new, Xn_new)
            K22.flat[:: p + 1] += g.sn2 + g.jitter
            B = solve_triangular(g.L, K12, lower=True, check_finite=False)  # (n, p)
            S = K22 - B.T @ B
            S = 0.5 * (S + S.T)
            L22, info = lapack.dpotrf(np.asfortranarray(S), lower=1, clean=1)
            if info != 0:  # the new points are (numerically) duplicates: refactorize
                self._append_data(Xa, Ya, Xn_new, Ys_new)
                return self.recompute()
            L = np.zeros((n + p, n + p), order="F")
            L[:n, :n] = g.L
            L[n:, :n] = B.T
            L[n:, n:] = L22
            z2 = solve_triangular(
                L22, Ys_new[:, g.cols] - B.T @ g.z, lower=True, check_finite=False
            )
            g.L = L
            g.z = np.ascontiguousarray(np.vstack([g.z, z2]))
            g.alpha = np.ascontiguousarray(
                solve_triangular(L, g.z, lower=True, trans="T", check_finite=False)
            )
        self._append_data(Xa, Ya, Xn_new, Ys_new)
        self._build_fast()
        return self

    def _append_data(self, X: np.ndarray, Y: np.ndarray, Xn: np.ndarray, Ys: np.ndarray) -> None:
        self._X = np.vstack([self._X, X])
        self._Y = np.vstack([self._Y, Y])
        self._Xn = np.vstack([self._Xn, Xn])
        self._Ys = np.vstack([self._Ys, Ys])

    # ------------------------------------------------------------------ likelihood, LOO

    @_small_blas
    def log_marginal_likelihood(
        self, hyperparameters: Hyperparameters | Mapping[str, Hyperparameters] | None = None
    ) -> float:
        """Log marginal likelihood of the standardised residuals (R&W eq. 5.8).

        Summed over groups and outputs; at the fitted hyperparameters unless others
        are given (one set for every group, or a mapping by group name).
        """
        self._check_fitted()
        if hyperparameters is None:
            return float(sum(g.lml() for g in self._groups))
        total = 0.0
        D = self._D
        D2 = _sqdiff(self._Xn)
        for g in self._groups:
            hp = (
                hyperparameters
                if isinstance(hyperparameters, Hyperparameters)
                else hyperparameters[g.name]
            )
            Ys = np.ascontiguousarray(self._Ys[:, g.cols])
            total += _lml_grad(self._theta_from(hp, D), D2, Ys, False, self.kernel)[0]
        return total

    @_small_blas
    def loo(self) -> LOOResult:
        """Leave-one-out predictions in closed form (R&W eq. 5.12), no refitting.

        Hyperparameters and preprocessing (mean function, scales) are held at their
        full-data values, as in R&W section 5.4.2.
        """
        self._check_fitted()
        n, m = self._Y.shape
        mu = np.empty((n, m))
        var = np.empty((n, m))
        for g in self._groups:
            Kinv, _ = lapack.dpotri(g.L, lower=1)
            d = np.diag(Kinv).copy()
            mu[:, g.cols] = self._Ys[:, g.cols] - g.alpha / d[:, None]
            var[:, g.cols] = (1.0 / d)[:, None]
        return self._loo_result(mu, var)

    # ------------------------------------------------------------------ properties

    @property
    def n_iter(self) -> int:
        """L-BFGS-B iterations of the last hyperparameter fit (all starts and groups)."""
        self._check_fitted()
        return getattr(self, "_n_iter", 0)

    @property
    def jitter(self) -> dict[str, float]:
        """Diagonal jitter added on top of sn^2 per group (0.0 when none was needed)."""
        self._check_fitted()
        return {g.name: g.jitter for g in self._groups}

    def __repr__(self) -> str:
        state = f"n={len(self._X)}, m={self._Y.shape[1]}" if self._fitted else "unfitted"
        kern = (
            "" if isinstance(self.kernel, SquaredExponential) else f", kernel={self.kernel.name!r}"
        )
        return f"GaussianProcess(groups={self.groups!r}, mean={self.mean!r}{kern}, {state})"

    # ------------------------------------------------------------------ persistence

    def _state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        self._check_fitted()
        return _gp_io.gp_state(self)

    def npz_arrays(self) -> dict[str, np.ndarray]:
        """Every array :meth:`save` writes to an ``.npz`` file (``meta`` is the JSON header).

        Used by :meth:`gpdmp.learning.skill.Skill.save` to hash exactly what is written.
        """
        meta, arrays = self._state()
        return {"meta": np.array(json.dumps(meta)), **arrays}

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Save to ``.npz`` or ``.json`` (chosen by the suffix); loading is exact.

        The file is written to a temporary name and moved into place, so an existing
        file is never left half-written. The kernel's name is recorded (files without
        it hold the squared exponential).
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".npz", ".json"):
            raise GPError(f"save path must end in .npz or .json, got {path.name!r}")
        if suffix == ".npz":
            return self._save_npz(path, self.npz_arrays())
        meta, arrays = self._state()
        with atomic_write(path, "wb", error_cls=GPError) as fh:
            doc = dict(meta)
            doc["arrays"] = {
                k: {"shape": list(v.shape), "data": v.ravel().tolist()} for k, v in arrays.items()
            }
            fh.write(json.dumps(doc).encode())
        return path

    @staticmethod
    def _save_npz(path: Path, arrays: Mapping[str, np.ndarray]) -> Path:
        with atomic_write(path, "wb", error_cls=GPError) as fh:
            np.savez(fh, **arrays)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> GaussianProcess:
        """Load a process written by :meth:`save` (``.npz`` or ``.json``).

        Every array is validated (finite, consistent shapes, positive scales, a
        lower-triangular factor with a positive diagonal that matches the kernel,
        ``alpha`` and ``z`` that solve the factor's systems), so a damaged or edited
        file raises :class:`~gpdmp.errors.GPError` instead of giving NaN or
        over-confident predictions.
        """
        path = Path(path)
        try:
            if path.suffix.lower() == ".npz":
                arrays = load_npz(path, GPError, "saved gpdmp Gaussian process", required=("meta",))
            else:
                arrays = None
                meta = load_json(
                    path, error_cls=GPError, what="Gaussian process file", max_bytes=_MAX_JSON_FILE
                )
        except (OSError, ValueError, KeyError, TypeError) as exc:  # GPError from load_npz too
            raise GPError(f"cannot read Gaussian process file {str(path)!r}: {exc}") from None
        if arrays is not None:
            return cls.from_npz_arrays(arrays, str(path))
        return cls._from_meta(meta, None, str(path))

    @classmethod
    def from_npz_arrays(cls, arrays: Mapping[str, np.ndarray], where: str) -> GaussianProcess:
        """Rebuild a process from :meth:`npz_arrays` (validated as in :meth:`load`)."""
        meta, arrays = split_header(arrays, where)
        return cls._from_meta(meta, arrays, where)

    @classmethod
    def _from_meta(
        cls, meta: Any, arrays: dict[str, np.ndarray] | None, where: str
    ) -> GaussianProcess:
        path = where
        if not isinstance(meta, dict) or meta.get("format") != _FORMAT:
            raise GPError(f"{path!r} is not a saved gpdmp Gaussian process")
        if meta.get("version") != _FORMAT_VERSION or isinstance(meta.get("version"), bool):
            raise GPError(f"{path!r} has format version {meta.get('version')!r}, expected 1")
        try:
            if arrays is None:
                arrays = {
                    k: np.array(v["data"], dtype=float).reshape(v["shape"])
                    for k, v in meta["arrays"].items()
                }
            cfg = meta["config"]
            gp = cls(**_gp_io.config_options(cfg))
            _gp_io.restore_state(gp, meta, arrays, cfg)
        except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
            if isinstance(exc, GPError):
                raise GPError(f"{path!r} is a damaged Gaussian process file: {exc}") from None
            raise GPError(f"{path!r} is an incomplete Gaussian process file: {exc}") from None
        gp._fitted = True
        gp._build_fast()
        return gp
