"""Gaussian-process regression engine (paper section II, eqs. 1-5).

A Gaussian process with the ARD squared-exponential covariance of the paper's eq. (2),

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
leave-one-out predictions R&W eq. (5.12), and adding training points extends the
factor by a block update in O(n^2) per point.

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
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.linalg import blas, lapack, solve_triangular
from scipy.optimize import minimize
from scipy.spatial.distance import cdist

from gpdmp._io import atomic_write, load_json, load_npz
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
    "GaussianProcess",
    "Hyperparameters",
    "LOOResult",
    "LogNormalPrior",
    "kernel_memory_bytes",
    "log_marginal_likelihood_and_gradient",
    "se_kernel",
]

MeanKind = Literal["zero", "constant", "linear"]
#: The mean functions: name -> number of regression coefficients given D inputs.
MEAN_FUNCTIONS: dict[str, Any] = {
    "zero": lambda d: 0,
    "constant": lambda d: 1,
    "linear": lambda d: d + 1,
}

_LOG_2PI = math.log(2.0 * math.pi)
_FORMAT = "gpdmp.GaussianProcess"
_FORMAT_VERSION = 1
#: Jitter tried, relative to the mean diagonal of K, when a factorization fails.
_JITTERS = (0.0, 1e-12, 1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4)
#: Largest Gaussian-process .json file read by :meth:`GaussianProcess.load`, bytes (the
#: factors are stored as text there: about 20 bytes per value).
_MAX_JSON_FILE = 2**30
#: Queries are predicted in chunks of this many rows to bound memory in batch mode.
_CHUNK = 2048


#: Below this many training points BLAS runs single-threaded during fits and batch
#: work: threads cost more than they give on small matrices, and far more when the
#: cores are shared (measured 30x slower fits at n = 30 with 2 busy cores).
SMALL_N_SINGLE_THREAD = 1500
#: From this many training points BLAS and LAPACK run single-threaded again: the
#: OpenBLAS bundled with scipy crashes (segmentation fault) in its multi-threaded
#: Cholesky ``dpotrf`` for n >= 16000 (n = 20000 crashes on every fit); one thread
#: is safe. Between the two thresholds BLAS uses its default threads.
LARGE_N_SINGLE_THREAD = 12000
#: Memory the kernel matrices of a fit may use, bytes; None: what this process can
#: still get: the least of the memory the system has available (``MemAvailable`` of
#: /proc/meminfo, the cgroup limit, ``os.sysconf``) and the room left under the
#: process's address-space and data-segment limits (``RLIMIT_AS``, ``RLIMIT_DATA``
#: minus what it already maps, ``VmSize``/``VmData`` of /proc/self/status).
MEMORY_LIMIT_BYTES: int | None = None
#: Inputs and outputs larger than this in magnitude are refused as absurd: their
#: squares and variances would overflow.
MAX_ABS_VALUE = 1e100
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


def _available_memory() -> int | None:
    """Bytes of memory available to this process (None if unknown)."""
    found: list[int] = []
    with contextlib.suppress(OSError, ValueError, IndexError):
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    found.append(int(line.split()[1]) * 1024)
    with contextlib.suppress(OSError, ValueError):
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
            found.append(max(0, int(limit) - used))
    if not found:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    room = _rlimit_room()
    if room is not None:
        found.append(room)
    return min(found) if found else None


def _process_vm() -> dict[str, int]:
    """``VmSize`` and ``VmData`` of /proc/self/status, bytes (empty where unknown)."""
    out: dict[str, int] = {}
    with contextlib.suppress(OSError, ValueError, IndexError):
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                key = line.split(":", 1)[0]
                if key in ("VmSize", "VmData"):
                    out[key] = int(line.split()[1]) * 1024
    return out


def _rlimit_room() -> int | None:
    """Bytes this process can still map under ``RLIMIT_AS`` / ``RLIMIT_DATA`` (None: no limit).

    The soft limit minus the current address-space size (``VmSize``) or data
    segment (``VmData``); where the current size is unknown, the limit itself.
    """
    try:
        import resource
    except ImportError:  # not POSIX
        return None
    vm: dict[str, int] | None = None
    room: list[int] = []
    for name, key in (("RLIMIT_AS", "VmSize"), ("RLIMIT_DATA", "VmData")):
        which = getattr(resource, name, None)
        if which is None:
            continue
        try:
            soft, _ = resource.getrlimit(which)
        except (OSError, ValueError):
            continue
        if soft == resource.RLIM_INFINITY or soft < 0:
            continue
        if vm is None:
            vm = _process_vm()
        room.append(max(0, int(soft) - vm.get(key, 0)))
    return min(room) if room else None


def kernel_memory_bytes(n: int, n_inputs: int, n_groups: int, optimize: bool) -> int:
    """Estimated peak memory (bytes) of a fit: the n x n matrices it holds at once.

    ``n_groups`` stored Cholesky factors plus the kernel matrix being factorized;
    the optimizer holds ``n_inputs`` squared-difference matrices plus four working ones.
    """
    per = 8 * int(n) * int(n)
    return per * max(int(n_groups) + 1, (int(n_inputs) + 4) if optimize else 0)


def _check_memory(n: int, n_inputs: int, n_groups: int, optimize: bool) -> None:
    """GPError (not a MemoryError halfway through) when the kernel matrices cannot fit."""
    need = kernel_memory_bytes(n, n_inputs, n_groups, optimize)
    if need < 2**28:  # 256 MiB: never worth asking
        return
    cap = MEMORY_LIMIT_BYTES if MEMORY_LIMIT_BYTES is not None else _available_memory()
    if cap is not None and need > cap:
        raise GPError(
            f"n = {n} training points need ~{need / 2**30:.1f} GiB for the kernel matrices "
            f"({n_groups} group(s){', optimizing' if optimize else ''}), more than the "
            f"{cap / 2**30:.1f} GiB available to this process (free memory and room "
            "under its RLIMIT_AS/RLIMIT_DATA limits; gpdmp.core.gp.MEMORY_LIMIT_BYTES): use fewer "
            "points or fewer groups"
        )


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


def _nonfinite_prediction(what: str) -> GPError:
    return GPError(
        f"the Gaussian process predicted a non-finite {what} (NaN or inf): its state is "
        "damaged or overflowed; refusing to return it"
    )


class GPJitterWarning(RuntimeWarning):
    """A covariance matrix needed extra diagonal jitter to be factorized."""


# ----------------------------------------------------------------------------------
# parameters
# ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Hyperparameters:
    """Hyperparameters of the ARD squared-exponential kernel (paper eq. 2).

    Parameters
    ----------
    signal_std : float
        sf, the signal standard deviation, relative to the output scale (1 = one
        standard deviation of the standardised output; the output's own units when
        the process does not standardise).
    noise_std : float
        sn, the noise standard deviation, in the same units as ``signal_std``.
    lengthscales : tuple of float
        l_1..l_D in input units (metres for target positions).
    """

    signal_std: float
    noise_std: float
    lengthscales: tuple[float, ...]

    def __post_init__(self) -> None:
        ls = tuple(float(v) for v in np.atleast_1d(np.asarray(self.lengthscales, float)))
        object.__setattr__(self, "signal_std", float(self.signal_std))
        object.__setattr__(self, "noise_std", float(self.noise_std))
        object.__setattr__(self, "lengthscales", ls)
        values = (self.signal_std, self.noise_std, *ls)
        if not ls or not all(math.isfinite(v) and v > 0.0 for v in values):
            raise GPError(
                "hyperparameters must be finite and > 0, got "
                f"signal_std={self.signal_std}, noise_std={self.noise_std}, lengthscales={ls}"
            )


@dataclass(frozen=True)
class GPBounds:
    """Box bounds (lower, upper) of the hyperparameters for the optimizer.

    Lengthscale bounds are relative to each input's standard deviation when the
    process normalises its inputs (``normalize_x=True``), absolute otherwise; signal
    and noise bounds are relative to the output scale like :class:`Hyperparameters`.
    """

    signal_std: tuple[float, float] = (1e-3, 1e3)
    noise_std: tuple[float, float] = (1e-4, 1e1)
    lengthscale: tuple[float, float] = (1e-2, 1e3)

    def __post_init__(self) -> None:
        for name in ("signal_std", "noise_std", "lengthscale"):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (0.0 < lo <= hi < math.inf):
                raise GPError(f"bounds.{name} must satisfy 0 < lower <= upper < inf, got {lo, hi}")
            object.__setattr__(self, name, (lo, hi))


@dataclass(frozen=True)
class LogNormalPrior:
    """A log-normal prior: ``log(value) ~ N(log(median), log_std^2)``.

    Parameters
    ----------
    median : float
        Median of the prior (same units as the matching :class:`GPBounds` entry).
    log_std : float
        Standard deviation of the logarithm.
    """

    median: float
    log_std: float

    def __post_init__(self) -> None:
        if not (self.median > 0 and self.log_std > 0 and math.isfinite(self.median)):
            raise GPError(f"LogNormalPrior needs median > 0 and log_std > 0, got {self}")

    def log_density(self, log_value: np.ndarray) -> tuple[float, np.ndarray]:
        """Log density of ``log(value)`` (up to a constant) and its derivative."""
        r = (np.asarray(log_value) - math.log(self.median)) / self.log_std
        return float(-0.5 * np.sum(r * r)), -r / self.log_std


@dataclass(frozen=True)
class GPPriors:
    """Optional priors on the hyperparameters (turning the fit into a MAP estimate).

    The lengthscale prior applies to every lengthscale, in the units of
    :class:`GPBounds` (relative to the input deviation when inputs are normalised).
    """

    signal_std: LogNormalPrior | None = None
    noise_std: LogNormalPrior | None = None
    lengthscale: LogNormalPrior | None = None


@dataclass(frozen=True)
class LOOResult:
    """Leave-one-out predictions in closed form (Rasmussen & Williams eq. 5.12).

    Attributes
    ----------
    mean : ndarray, shape (n, m) or (n,)
        Prediction at each training input from the other n - 1 points.
    std : ndarray, shape (n, m) or (n,)
        Predictive standard deviation of the held-out observation (noise included).
    residual : ndarray, shape (n, m) or (n,)
        ``Y - mean``.
    log_predictive : float
        Sum over points and outputs of the log predictive density of the held-out
        observations (R&W eq. 5.10), in the output units.
    """

    mean: np.ndarray
    std: np.ndarray
    residual: np.ndarray
    log_predictive: float

    @property
    def rmse(self) -> np.ndarray:
        """Root-mean-square leave-one-out error per output."""
        return np.sqrt(np.mean(self.residual**2, axis=0))


# ----------------------------------------------------------------------------------
# pure maths
# ----------------------------------------------------------------------------------


def se_kernel(
    A: np.ndarray, B: np.ndarray, signal_std: float, lengthscales: np.ndarray
) -> np.ndarray:
    """ARD squared-exponential covariance without the noise term (paper eq. 2).

    Parameters
    ----------
    A : ndarray, shape (p, D)
    B : ndarray, shape (q, D)
    signal_std : float
        sf.
    lengthscales : ndarray, shape (D,)
        l_1..l_D in the units of ``A`` and ``B``.

    Returns
    -------
    ndarray, shape (p, q)
        ``sf^2 exp(-1/2 sum_d (a_d - b_d)^2 / l_d^2)``.
    """
    ell = np.asarray(lengthscales, dtype=float)
    r2 = cdist(A / ell, B / ell, metric="sqeuclidean")
    np.multiply(r2, -0.5, out=r2)
    np.exp(r2, out=r2)
    r2 *= signal_std * signal_std
    return r2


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


def _factor(Xn: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Kernel matrix without noise, the Cholesky factor of K + sn^2 I, and the jitter."""
    sf = math.exp(theta[0])
    sn2 = math.exp(2.0 * theta[1])
    Kf = se_kernel(Xn, Xn, sf, np.exp(theta[2:]))
    L, jit = _cholesky(Kf, sn2)
    return Kf, L, jit


def _sqdiff(X: np.ndarray) -> np.ndarray:
    """Per-dimension squared differences, shape (D, n, n): the optimizer's workspace."""
    Xt = np.ascontiguousarray(X.T)
    D2 = Xt[:, :, None] - Xt[:, None, :]
    D2 *= D2
    return D2


def log_marginal_likelihood_and_gradient(
    log_params: np.ndarray, X: np.ndarray, Y: np.ndarray, *, gradient: bool = True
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

    Returns
    -------
    lml : float
        ``sum_j [-1/2 y_j^T K^-1 y_j - 1/2 log|K| - n/2 log 2 pi]`` with
        ``K = sf^2 exp(...) + sn^2 I`` (plus jitter if the factorization needed it).
    grad : ndarray, shape (D + 2,)
        d lml / d log_params: ``1/2 tr((alpha alpha^T - m K^-1) dK/dtheta)``.
    """
    theta = np.asarray(log_params, dtype=float)
    Y2 = np.ascontiguousarray(np.reshape(Y, (len(Y), -1)), dtype=float)
    return _lml_grad(theta, _sqdiff(np.asarray(X, dtype=float)), Y2, gradient)


def _lml_grad(
    theta: np.ndarray, D2: np.ndarray, Y: np.ndarray, gradient: bool
) -> tuple[float, np.ndarray]:
    """LML and gradient from the squared differences ``D2`` (D, n, n); see above."""
    n, m = Y.shape
    sf2 = math.exp(2.0 * theta[0])
    sn2 = math.exp(2.0 * theta[1])
    w = -0.5 * np.exp(-2.0 * theta[2:])  # -1 / (2 l_d^2)
    Kf = (w @ D2.reshape(len(w), -1)).reshape(n, n)  # -r^2 / 2
    np.exp(Kf, out=Kf)
    Kf *= sf2
    L, _ = _cholesky(Kf, sn2, sf2)
    alpha, _ = lapack.dpotrs(L, Y, lower=1)
    lml = (
        -0.5 * float(np.vdot(Y, alpha))
        - m * float(np.sum(np.log(L.diagonal())))
        - 0.5 * n * m * _LOG_2PI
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
    W *= Kf  # elementwise: 1/2 tr(W dK/dtheta) for every theta is a weighted sum of W
    grad = np.empty(len(theta))
    grad[0] = float(W.sum())  # dK/dlog sf = 2 Kf
    grad[1] = sn2 * trW  # dK/dlog sn = 2 sn^2 I
    # dK/dlog l_d = Kf (x_d - x'_d)^2 / l_d^2
    grad[2:] = (D2.reshape(len(w), -1) @ W.reshape(-1)) * (-w)
    return lml, grad


# ----------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------


def _as_array(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise GPError(f"{name} must be numeric, got {type(value).__name__}: {exc}") from None
    if arr.size and not np.all(np.isfinite(arr)):
        raise GPError(f"{name} contains NaN or infinite values")
    return arr


def _not_absurd(name: str, arr: np.ndarray) -> None:
    """GPError when values are too large to square (|v| > :data:`MAX_ABS_VALUE`)."""
    if arr.size:
        big = float(np.max(np.abs(arr)))
        if big > MAX_ABS_VALUE:
            raise GPError(
                f"{name} contains a value of magnitude {big:.3g}, above {MAX_ABS_VALUE:.0e}: "
                "absurd for a regression (wrong units or a damaged value?)"
            )


def _inputs(name: str, value: Any, n_inputs: int | None) -> np.ndarray:
    X = _as_array(name, value)
    if X.ndim != 2:
        raise GPError(f"{name} must be a 2-D array (n_points, n_inputs), got shape {X.shape}")
    if n_inputs is not None and X.shape[1] != n_inputs:
        raise GPError(
            f"{name} has {X.shape[1]} input dimensions, the process was fitted on {n_inputs}"
        )
    return X


def _targets(value: Any, n: int, n_outputs: int | None) -> np.ndarray:
    Y = _as_array("Y", value)
    if Y.ndim == 1:
        Y = Y[:, None]
    if Y.ndim != 2:
        raise GPError(f"Y must be 1-D (n,) or 2-D (n, m), got shape {Y.shape}")
    if Y.shape[0] != n:
        raise GPError(f"X has {n} points but Y has {Y.shape[0]} rows")
    if Y.shape[1] == 0:
        raise GPError("Y has no output columns")
    if n_outputs is not None and Y.shape[1] != n_outputs:
        raise GPError(f"Y has {Y.shape[1]} outputs, the process was fitted on {n_outputs}")
    return Y


def _resolve_groups(groups: Any, m: int) -> dict[str, np.ndarray]:
    if groups is None or (isinstance(groups, str) and groups == "shared"):
        return {"all": np.arange(m)}
    if isinstance(groups, str):
        if groups == "per_output":
            return {f"y{j}": np.array([j]) for j in range(m)}
        raise GPError(f"groups must be 'shared', 'per_output' or a mapping, got {groups!r}")
    if not isinstance(groups, Mapping) or not groups:
        raise GPError(
            "groups must be 'shared', 'per_output' or a non-empty mapping name -> columns"
        )
    out: dict[str, np.ndarray] = {}
    owner = np.full(m, -1)
    for gi, (name, cols) in enumerate(groups.items()):
        if not isinstance(name, str) or not name:
            raise GPError(f"group names must be non-empty strings, got {name!r}")
        if isinstance(cols, slice):
            idx = np.arange(m)[cols]
        else:
            try:
                idx = np.atleast_1d(np.asarray(list(cols) if not np.isscalar(cols) else [cols]))
            except TypeError:
                raise GPError(f"group {name!r}: columns must be integers, got {cols!r}") from None
        if idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
            raise GPError(f"group {name!r}: columns must be a non-empty list of integers")
        if idx.min() < 0 or idx.max() >= m:
            raise GPError(f"group {name!r}: columns must lie in 0..{m - 1}, got {idx.tolist()}")
        taken = idx[owner[idx] >= 0]
        if taken.size or len(np.unique(idx)) != idx.size:
            raise GPError(f"group {name!r}: columns {taken.tolist() or idx.tolist()} appear twice")
        owner[idx] = gi
        out[name] = idx.astype(np.intp)
    missing = np.flatnonzero(owner < 0)
    if missing.size:
        raise GPError(f"output columns {missing.tolist()} are in no group")
    return out


def _nonzero_scale(s: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Replace scales that are zero (up to rounding) by 1, as scikit-learn does."""
    s = np.array(s, dtype=float)
    s[s <= 10.0 * np.finfo(float).eps * np.maximum(1.0, ref)] = 1.0
    return s


# ----------------------------------------------------------------------------------
# the process
# ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Preprocessing:
    """Affine input normalisation, the mean function and per-output scales."""

    x_offset: np.ndarray  # (D,)
    x_scale: np.ndarray  # (D,)
    mean: str
    coef: np.ndarray  # (p, m) regression coefficients on [1, xn] (p = 0, 1, D + 1)
    y_scale: np.ndarray  # (m,)

    def xn(self, X: np.ndarray) -> np.ndarray:
        return (X - self.x_offset) / self.x_scale

    def prior_mean(self, Xn: np.ndarray) -> np.ndarray:
        if self.mean == "zero":
            return np.zeros((len(Xn), self.y_scale.size))
        if self.mean == "constant":
            return np.broadcast_to(self.coef[0], (len(Xn), self.y_scale.size))
        return self.coef[0] + Xn @ self.coef[1:]

    def ys(self, Xn: np.ndarray, Y: np.ndarray) -> np.ndarray:
        return (Y - self.prior_mean(Xn)) / self.y_scale


class _Group:
    """State of one group of outputs sharing a kernel (one Cholesky factor)."""

    __slots__ = ("L", "alpha", "alpha_y", "cols", "jitter", "name", "sel", "theta", "z")

    def __init__(self, name: str, cols: np.ndarray, theta: np.ndarray) -> None:
        self.name = name
        self.cols = cols
        # a slice when the columns are contiguous (cheaper indexing in batch prediction)
        contiguous = cols.size and np.array_equal(cols, np.arange(cols[0], cols[0] + cols.size))
        self.sel: slice | np.ndarray = (
            slice(int(cols[0]), int(cols[0]) + cols.size) if contiguous else cols
        )
        self.alpha_y = np.empty((0, cols.size))  # sf^2 K^-1 y times the output scales
        self.theta = np.asarray(theta, dtype=float)
        self.L = np.empty((0, 0))
        self.z = np.empty((0, cols.size))  # L^-1 y
        self.alpha = np.empty((0, cols.size))  # K^-1 y
        self.jitter = 0.0

    @property
    def sf2(self) -> float:
        return math.exp(2.0 * self.theta[0])

    @property
    def sn2(self) -> float:
        return math.exp(2.0 * self.theta[1])

    @property
    def ell(self) -> np.ndarray:
        return np.exp(self.theta[2:])

    def lml(self) -> float:
        n, m = self.z.shape
        return (
            -0.5 * float(np.vdot(self.z, self.z))
            - m * float(np.sum(np.log(np.diag(self.L))))
            - 0.5 * n * m * _LOG_2PI
        )


class _FittedGP:
    """What the exact and the sparse GP share once fitted: the training data and each
    group's hyperparameters (attributes ``_fitted``, ``_X``, ``_Y``, ``_single``,
    ``_groups``, ``_pre``)."""

    def _check_fitted(self) -> None:
        if not self._fitted:
            raise GPError("the Gaussian process is not fitted yet: call fit(X, Y) first")

    @property
    def n_train(self) -> int:
        """Number of training points."""
        self._check_fitted()
        return len(self._X)

    @property
    def n_inputs(self) -> int:
        """Input dimension D."""
        self._check_fitted()
        return self._X.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs m."""
        self._check_fitted()
        return self._Y.shape[1]

    @property
    def X_train(self) -> np.ndarray:
        """Training inputs (a copy)."""
        self._check_fitted()
        return self._X.copy()

    @property
    def Y_train(self) -> np.ndarray:
        """Training outputs (a copy, (n,) for a single-output process)."""
        self._check_fitted()
        return self._Y[:, 0].copy() if self._single else self._Y.copy()

    @property
    def group_columns(self) -> dict[str, np.ndarray]:
        """Output columns of each group."""
        self._check_fitted()
        return {g.name: g.cols.copy() for g in self._groups}

    @property
    def hyperparameters(self) -> dict[str, Hyperparameters]:
        """Fitted hyperparameters per group (lengthscales in input units)."""
        self._check_fitted()
        out = {}
        for g in self._groups:
            ell = g.ell * self._pre.x_scale
            out[g.name] = Hyperparameters(
                math.exp(g.theta[0]), math.exp(g.theta[1]), tuple(ell.tolist())
            )
        return out


class GaussianProcess(_FittedGP):
    """Multi-output Gaussian-process regression with the ARD SE kernel (paper eqs. 1-5).

    Parameters
    ----------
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
        self,
        *,
        groups: str | Mapping[str, Any] | None = "shared",
        mean: MeanKind = "constant",
        normalize_x: bool = True,
        standardize: bool = True,
        optimize: bool = True,
        n_restarts: int = 2,
        seed: int = 0,
        bounds: GPBounds | None = None,
        priors: GPPriors | None = None,
        init: Hyperparameters | Mapping[str, Hyperparameters] | None = None,
        max_iter: int = 500,
    ) -> None:
        if mean not in MEAN_FUNCTIONS:
            raise GPError(f"mean must be one of {sorted(MEAN_FUNCTIONS)}, got {mean!r}")
        if int(n_restarts) < 0 or int(max_iter) < 1:
            raise GPError("n_restarts must be >= 0 and max_iter >= 1")
        if isinstance(groups, str) and groups not in ("shared", "per_output"):
            raise GPError(f"groups must be 'shared', 'per_output' or a mapping, got {groups!r}")
        self.groups = groups
        self.mean = mean
        self.normalize_x = bool(normalize_x)
        self.standardize = bool(standardize)
        self.optimize = bool(optimize)
        self.n_restarts = int(n_restarts)
        self.seed = int(seed)
        self.bounds = bounds if bounds is not None else GPBounds()
        self.priors = priors
        self.init = init
        self.max_iter = int(max_iter)
        self._fitted = False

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

    def _fit_checked(
        self, X: np.ndarray, Y: np.ndarray, single: bool, warm: dict[str, Hyperparameters] | None
    ) -> None:
        """:meth:`_fit`, with an overflow anywhere and a non-finite result as GPError."""
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                self._fit(X, Y, single, warm)
        except (OverflowError, FloatingPointError, np.linalg.LinAlgError) as exc:
            self._fitted = False
            raise GPError(f"the fit overflowed ({type(exc).__name__}: {exc})") from None
        except MemoryError as exc:  # past the estimate of _check_memory
            self._fitted = False
            raise _out_of_memory(len(X), exc) from None
        bad = self._nonfinite_state()
        if bad:
            self._fitted = False
            raise GPError(
                f"the fit produced non-finite {bad} (overflow: inputs or outputs too large "
                "or degenerate)"
            )

    def _nonfinite_state(self) -> str:
        """Name of the first non-finite part of the fitted state ('' if all finite)."""
        pre = self._pre
        for name, arr in (
            ("x_scale", pre.x_scale),
            ("coef", pre.coef),
            ("y_scale", pre.y_scale),
            ("Ys", self._Ys),
        ):
            if not np.all(np.isfinite(arr)):
                return name
        for g in self._groups:
            for name, arr in (("theta", g.theta), ("L", g.L), ("alpha", g.alpha)):
                if not np.all(np.isfinite(arr)):
                    return f"{name} of group {g.name!r}"
        return ""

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

    def _fit(
        self, X: np.ndarray, Y: np.ndarray, single: bool, warm: dict[str, Hyperparameters] | None
    ) -> None:
        n, D = X.shape
        m = Y.shape[1]
        groups = _resolve_groups(self.groups, m)
        spread = X.std(axis=0)
        spread = _nonzero_scale(spread, np.abs(X).max(axis=0))
        if self.normalize_x:
            pre_x = (X.mean(axis=0), spread)
        else:
            pre_x = (np.zeros(D), np.ones(D))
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
        self._X, self._Y, self._Xn = X, Y, Xn
        self._Ys = R / y_scale
        self._single = single
        self._spread_n = spread / pre_x[1]  # input spread in internal units
        self._groups: list[_Group] = []
        self._n_iter = 0
        D2 = _sqdiff(Xn) if self.optimize else None  # shared by every group's optimizer
        for name, cols in groups.items():
            start = warm.get(name) if warm else None
            theta0 = self._theta_from(start if start is not None else self._init_for(name), D)
            if self.optimize:
                theta = self._optimize(self._Ys[:, cols], theta0, name, D2)
            else:
                theta = theta0
            self._groups.append(_Group(name, cols, theta))
        self._fitted = True
        self.recompute()

    def _init_for(self, name: str) -> Hyperparameters | None:
        if self.init is None or isinstance(self.init, Hyperparameters):
            return self.init
        if not isinstance(self.init, Mapping):
            raise GPError(
                "init must be Hyperparameters, a mapping group -> Hyperparameters or None"
            )
        return self.init.get(name)

    def _theta_from(self, hp: Hyperparameters | None, D: int) -> np.ndarray:
        if hp is None:
            return np.concatenate([[0.0, math.log(0.1)], np.log(self._spread_n)])
        if len(hp.lengthscales) != D:
            raise GPError(f"init has {len(hp.lengthscales)} lengthscales for {D} input dimensions")
        ell = np.asarray(hp.lengthscales) / self._pre.x_scale
        return np.concatenate([[math.log(hp.signal_std), math.log(hp.noise_std)], np.log(ell)])

    def _log_bounds(self, D: int) -> np.ndarray:
        b = self.bounds
        ls = np.log(b.lengthscale)
        if not self.normalize_x:
            ls = ls[None, :] + np.zeros((D, 1))
        else:
            ls = np.tile(ls, (D, 1))
        return np.vstack([np.log(b.signal_std), np.log(b.noise_std), ls])

    def _log_prior(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        lp, g = 0.0, np.zeros_like(theta)
        if self.priors is None:
            return lp, g
        for sl, prior in (
            (slice(0, 1), self.priors.signal_std),
            (slice(1, 2), self.priors.noise_std),
            (slice(2, None), self.priors.lengthscale),
        ):
            if prior is not None:
                v, d = prior.log_density(theta[sl])
                lp += v
                g[sl] = d
        return lp, g

    def _optimize(
        self, Ys: np.ndarray, theta0: np.ndarray, name: str, D2: np.ndarray | None = None
    ) -> np.ndarray:
        D = self._Xn.shape[1]
        bounds = self._log_bounds(D)
        if D2 is None:
            D2 = _sqdiff(self._Xn)
        Ys = np.ascontiguousarray(Ys)
        scale = float(Ys.size)  # objective per output value keeps L-BFGS-B tolerances sane

        def objective(theta: np.ndarray) -> tuple[float, np.ndarray]:
            lml, g = _lml_grad(theta, D2, Ys, True)
            lp, gp = self._log_prior(theta)
            return -(lml + lp) / scale, -(g + gp) / scale

        rng = np.random.default_rng(self.seed)
        # restart box: sf in [0.3, 3], sn in [1e-3, 0.3], l in [0.1, 10] x input spread
        box = np.vstack(
            [
                np.log([0.3, 3.0]),
                np.log([1e-3, 0.3]),
                np.log(self._spread_n)[:, None] + np.log([0.1, 10.0]),
            ]
        )
        box[:, 0] = np.clip(box[:, 0], bounds[:, 0], bounds[:, 1])
        box[:, 1] = np.clip(box[:, 1], bounds[:, 0], bounds[:, 1])
        starts = [np.clip(theta0, bounds[:, 0], bounds[:, 1])]
        starts += [rng.uniform(box[:, 0], box[:, 1]) for _ in range(self.n_restarts)]
        best_f, best_x = math.inf, starts[0]
        for x0 in starts:
            try:
                res = minimize(
                    objective,
                    x0,
                    jac=True,
                    method="L-BFGS-B",
                    bounds=bounds,
                    options={"maxiter": self.max_iter},
                )
            except GPError:
                continue
            self._n_iter += int(res.nit)
            if np.isfinite(res.fun) and res.fun < best_f:
                best_f, best_x = float(res.fun), np.asarray(res.x)
        if not math.isfinite(best_f):
            raise GPError(f"group {name!r}: hyperparameter optimization failed from every start")
        return best_x

    @_small_blas
    def recompute(self) -> GaussianProcess:
        """Recompute every Cholesky factor from scratch at the current hyperparameters.

        The preprocessing (normalisation, mean function, scales) is kept. After
        :meth:`add` this gives the same predictions to rounding error.
        """
        self._check_fitted()
        for g in self._groups:
            _, L, jit = _factor(self._Xn, g.theta)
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
        D, m = self._X.shape[1], self._Y.shape[1]
        Xa = _as_array("X", X)
        if Xa.ndim == 1:
            Xa = Xa[None, :]
        Xa = _inputs("X", Xa, D)
        Ya = _as_array("Y", Y)
        if Ya.ndim == 0 and self._single:
            Ya = Ya.reshape(1, 1)
        if Ya.ndim == 1:
            Ya = Ya[:, None] if (self._single and m == 1 and Ya.size == len(Xa)) else Ya[None, :]
        Ya = _targets(Ya, len(Xa), m)
        if len(Xa) == 0:
            return self
        _not_absurd("X", Xa)
        _not_absurd("Y", Ya)
        _check_memory(len(self._X) + len(Xa), D, len(self._groups), False)
        Xn_new = self._pre.xn(Xa)
        Ys_new = self._pre.ys(Xn_new, Ya)
        n, p = len(self._X), len(Xa)
        for g in self._groups:
            sf = math.sqrt(g.sf2)
            K12 = se_kernel(self._Xn, Xn_new, sf, g.ell)
            K22 = se_kernel(Xn_new, Xn_new, sf, g.ell)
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

    # ------------------------------------------------------------------ prediction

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
        # mean function in centred raw units: c0 + xc @ B
        if pre.mean == "zero":
            c0, B = np.zeros(m), None
        elif pre.mean == "constant":
            c0, B = pre.coef[0].copy(), None
        else:
            # xn = xc / x_scale
            c0, B = pre.coef[0].copy(), pre.coef[1:] / pre.x_scale[:, None]
        self._c0, self._B = c0, (None if B is None else np.asfortranarray(B))
        if G == 1:
            w = W[:, 0]
            self._Gx = np.asfortranarray(-2.0 * Xc * w)
            self._g0 = (Xc * Xc) @ w
            self._wl = w.tolist()
            g = self._groups[0]
            self._sf2_1, self._L1 = g.sf2, g.L
        self._shape1 = (D,)
        self._WT = np.ascontiguousarray(W.T)  # (G, D)
        self._Lsf2 = [(g.L, g.sf2) for g in self._groups]
        self._offl = pre.x_offset.tolist()
        self._ys2 = pre.y_scale**2
        self._ys = pre.y_scale.copy()

    def predict_one(self, x: Any, return_std: bool = False) -> Any:
        """Fast path for one query (the 120 Hz control loop).

        Parameters
        ----------
        x : array_like, shape (D,)
            The query (e.g. a target position in metres).
        return_std : bool
            Also return the predictive standard deviation (latent function, eq. 5).

        Returns
        -------
        mean : ndarray, shape (m,) (a 0-d array for a single-output process)
        std : ndarray, same shape, only when ``return_std``
        """
        if not self._fitted:
            self._check_fitted()
        xa = np.asarray(x, dtype=float)
        if xa.shape != self._shape1:
            raise GPError(f"query must have shape ({self._D},), got {xa.shape}")
        if len(self._groups) != 1:
            return self._predict_one_safe(xa, return_std)
        u = xa - self._xoff  # centred query, raw units
        s = 0.0
        for a, w in zip(u.tolist(), self._wl, strict=True):
            s += w * a * a
        if s != s or s < -700.0:  # NaN query, or far away: overflow-safe route
            return self._predict_one_safe(xa, return_std)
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
            return mean[0] if self._single else mean
        v = blas.dtrsv(self._L1, e, lower=1, overwrite_x=1)  # e is not needed any more
        sf2 = self._sf2_1
        k2 = sf2 * es
        var = sf2 - k2 * k2 * float(blas.ddot(v, v))
        if not var > 0.0:
            if var != var:
                raise _nonfinite_prediction("deviation")
            var = 0.0
        std = self._ys * math.sqrt(var)
        return (mean[0], std[0]) if self._single else (mean, std)

    def _predict_one_safe(self, xa: np.ndarray, return_std: bool) -> Any:
        """One query for any number of groups, overflow-safe (differences, then exp)."""
        if not np.all(np.isfinite(xa)):
            raise GPError("query contains NaN or infinite values")
        u = xa - self._xoff
        d = u - self._Xc
        d *= d
        E = self._WT @ d.T  # (G, n): one contiguous row of exponents per group
        np.exp(E, out=E)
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
            return mean[0] if self._single else mean
        var = np.empty(G)
        for gi, (L, sf2) in enumerate(self._Lsf2):
            v = blas.dtrsv(L, E[gi], lower=1, overwrite_x=1)  # the row is not needed again
            vg = sf2 - sf2 * sf2 * float(blas.ddot(v, v))
            if not vg > 0.0:
                if vg != vg:
                    raise _nonfinite_prediction("deviation")
                vg = 0.0
            var[gi] = vg
        np.sqrt(var, out=var)
        std = self._ys * var[self._gidx]
        return (mean[0], std[0]) if self._single else (mean, std)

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
        self._check_fitted()
        if return_std and return_cov:
            raise GPError("ask for return_std or return_cov, not both")
        Xa = _as_array("Xq", Xq)
        one = Xa.ndim == 1
        if one:
            Xa = Xa[None, :]
        Xa = _inputs("Xq", Xa, self._D)
        Xn = self._pre.xn(Xa)
        q, m = len(Xa), self._m
        mean = np.empty((q, m))
        std = np.empty((q, m)) if return_std else None
        cov = np.empty((q, q, m)) if return_cov else None
        chunk = q if return_cov else _CHUNK
        with _batch_limit(len(self._Xn), q):
            self._predict_chunks(Xn, mean, std, cov, chunk, noise)
        for what, arr in (("mean", mean), ("deviation", std), ("covariance", cov)):
            if arr is not None and not np.all(np.isfinite(arr)):
                raise _nonfinite_prediction(what)
        out: list[np.ndarray] = [mean]
        if return_std:
            out.append(std)
        if return_cov:
            out.append(cov)
        if self._single:
            out = [o[..., 0] for o in out]
        if one:
            out = [o[0] if i == 0 or return_std else o[0, 0] for i, o in enumerate(out)]
        return out[0] if len(out) == 1 else tuple(out)

    def _predict_chunks(
        self,
        Xn: np.ndarray,
        mean: np.ndarray,
        std: np.ndarray | None,
        cov: np.ndarray | None,
        chunk: int,
        noise: bool,
    ) -> None:
        """Fill ``mean`` and ``std``/``cov`` (output units) chunk by chunk."""
        q = len(Xn)
        return_std, return_cov = std is not None, cov is not None
        ys = self._pre.y_scale
        for a in range(0, max(q, 1), chunk):
            b = min(q, a + chunk)
            Xb = Xn[a:b]
            mean[a:b] = self._pre.prior_mean(Xb)
            for g in self._groups:
                sel = g.sel
                E = se_kernel(Xb, self._Xn, 1.0, g.ell)  # k(x*, X) / sf^2
                mean[a:b, sel] += E @ g.alpha_y
                if return_std or return_cov:
                    V = solve_triangular(g.L, E.T, lower=True, check_finite=False)
                    extra = g.sn2 if noise else 0.0
                    if return_std:
                        var = g.sf2 + extra - (g.sf2 * g.sf2) * np.einsum("ij,ij->j", V, V)
                        std[a:b, sel] = np.sqrt(np.maximum(var, 0.0))[:, None] * ys[sel]
                    else:
                        C = g.sf2 * se_kernel(Xb, Xb, 1.0, g.ell) - (g.sf2 * g.sf2) * (V.T @ V)
                        C.flat[:: len(Xb) + 1] += extra
                        cov[:, :, sel] = C[:, :, None] * (ys[sel] ** 2)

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
            Ks = se_kernel(Xn, self._Xn, math.sqrt(g.sf2), g.ell)  # (q, n)
            M = Ks @ g.alpha  # (q, mg)
            mg = g.cols.size
            XA = (self._Xn[:, :, None] * g.alpha[:, None, :]).reshape(len(self._Xn), D * mg)
            KXA = (Ks @ XA).reshape(q, D, mg)
            # d/dxn_d sum_i k_i a_i = -(xn_d M - (K X_d a)) / l_d^2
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
            total += _lml_grad(self._theta_from(hp, D), D2, Ys, False)[0]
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

    def _loo_result(self, mu: np.ndarray, var: np.ndarray) -> LOOResult:
        """The :class:`LOOResult` from leave-one-out means and variances (n, m) in the
        standardised output space: back to the data's units, with the log predictive
        density. Shared by the exact and the sparse GP."""
        if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(var))):
            raise _nonfinite_prediction("leave-one-out prediction")
        n = self._Y.shape[0]
        ys = self._pre.y_scale
        r_s = self._Ys - mu
        lpd = float(np.sum(-0.5 * np.log(var) - 0.5 * r_s**2 / var - 0.5 * _LOG_2PI))
        lpd -= n * float(np.sum(np.log(ys)))
        mean = self._pre.prior_mean(self._Xn) + mu * ys
        std = np.sqrt(var) * ys
        res = self._Y - mean
        if self._single:
            mean, std, res = mean[:, 0], std[:, 0], res[:, 0]
        return LOOResult(mean=mean, std=std, residual=res, log_predictive=lpd)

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
        return f"GaussianProcess(groups={self.groups!r}, mean={self.mean!r}, {state})"

    # ------------------------------------------------------------------ persistence

    def _state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        self._check_fitted()
        meta = {
            "format": _FORMAT,
            "version": _FORMAT_VERSION,
            "config": {
                "groups": {g.name: g.cols.tolist() for g in self._groups},
                "mean": self.mean,
                "normalize_x": self.normalize_x,
                "standardize": self.standardize,
                "optimize": self.optimize,
                "n_restarts": self.n_restarts,
                "seed": self.seed,
                "bounds": asdict(self.bounds),
                "priors": None if self.priors is None else asdict(self.priors),
                "max_iter": self.max_iter,
            },
            "single": self._single,
            "group_names": [g.name for g in self._groups],
            "jitter": [g.jitter for g in self._groups],
        }
        arrays = {
            "X": self._X,
            "Y": self._Y,
            "Xn": self._Xn,
            "Ys": self._Ys,
            "spread_n": self._spread_n,
            "x_offset": self._pre.x_offset,
            "x_scale": self._pre.x_scale,
            "coef": self._pre.coef,
            "y_scale": self._pre.y_scale,
        }
        for i, g in enumerate(self._groups):
            arrays[f"g{i}_theta"] = g.theta
            arrays[f"g{i}_L"] = np.ascontiguousarray(g.L)
            arrays[f"g{i}_z"] = g.z
            arrays[f"g{i}_alpha"] = g.alpha
        return meta, arrays

    def npz_arrays(self) -> dict[str, np.ndarray]:
        """Every array :meth:`save` writes to an ``.npz`` file (``meta`` is the JSON header).

        Used by :meth:`gpdmp.learning.skill.Skill.save` to hash exactly what is written.
        """
        meta, arrays = self._state()
        return {"meta": np.array(json.dumps(meta)), **arrays}

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Save to ``.npz`` or ``.json`` (chosen by the suffix); loading is exact.

        The file is written to a temporary name and moved into place, so an existing
        file is never left half-written.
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
        arrays = dict(arrays)
        try:
            meta_text = arrays.pop("meta")
            if meta_text.ndim != 0 or meta_text.dtype.kind != "U":
                raise GPError("its 'meta' array is not a JSON text")
            meta = load_json(str(meta_text), error_cls=GPError, what="Gaussian process header")
        except (KeyError, ValueError) as exc:
            raise GPError(f"cannot read Gaussian process file {where!r}: {exc}") from None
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
            pri = cfg["priors"]
            priors = None
            if pri is not None:
                priors = GPPriors(
                    **{k: (None if v is None else LogNormalPrior(**v)) for k, v in pri.items()}
                )
            for key in ("normalize_x", "standardize", "optimize"):
                if not isinstance(cfg[key], bool):
                    raise GPError(f"config {key!r} must be true or false, got {cfg[key]!r}")
            for key in ("n_restarts", "seed", "max_iter"):
                if not isinstance(cfg[key], int) or isinstance(cfg[key], bool):
                    raise GPError(f"config {key!r} must be an integer, got {cfg[key]!r}")
            if not isinstance(cfg["groups"], dict) or not isinstance(cfg["mean"], str):
                raise GPError("config 'groups' must be a mapping and 'mean' a name")
            gp = cls(
                groups={k: list(v) for k, v in cfg["groups"].items()},
                mean=cfg["mean"],
                normalize_x=cfg["normalize_x"],
                standardize=cfg["standardize"],
                optimize=cfg["optimize"],
                n_restarts=cfg["n_restarts"],
                seed=cfg["seed"],
                bounds=GPBounds(**{k: tuple(v) for k, v in cfg["bounds"].items()}),
                priors=priors,
                max_iter=cfg["max_iter"],
            )
            _validate_arrays(arrays, meta, cfg)
            gp._X, gp._Y = arrays["X"], arrays["Y"]
            gp._X, gp._Y = np.ascontiguousarray(gp._X), np.ascontiguousarray(gp._Y)
            gp._Xn, gp._Ys = np.ascontiguousarray(arrays["Xn"]), np.ascontiguousarray(arrays["Ys"])
            gp._spread_n = arrays["spread_n"]
            m = gp._Y.shape[1]
            gp._pre = _Preprocessing(
                arrays["x_offset"],
                arrays["x_scale"],
                cfg["mean"],
                arrays["coef"].reshape(-1, m),
                arrays["y_scale"],
            )
            gp._single = bool(meta["single"])
            gp._groups = []
            cols = _resolve_groups(gp.groups, m)
            for i, name in enumerate(meta["group_names"]):
                g = _Group(name, cols[name], arrays[f"g{i}_theta"])
                g.L = np.asfortranarray(arrays[f"g{i}_L"])
                g.z = np.ascontiguousarray(arrays[f"g{i}_z"].reshape(len(gp._X), -1))
                g.alpha = np.ascontiguousarray(arrays[f"g{i}_alpha"].reshape(len(gp._X), -1))
                g.jitter = float(meta["jitter"][i])
                gp._groups.append(g)
            _validate_consistency(gp)
        except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
            if isinstance(exc, GPError):
                raise GPError(f"{path!r} is a damaged Gaussian process file: {exc}") from None
            raise GPError(f"{path!r} is an incomplete Gaussian process file: {exc}") from None
        gp._fitted = True
        gp._build_fast()
        return gp


def _validate_arrays(arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any], cfg: Any) -> None:
    """Shapes, finiteness and signs of a saved process's arrays (GPError naming the first fault)."""
    for k, v in arrays.items():
        if not isinstance(v, np.ndarray) or v.dtype.kind not in "fiu":
            raise GPError(f"array {k!r} is not numeric")
        if not np.all(np.isfinite(v)):
            raise GPError(f"array {k!r} contains NaN or inf")
    X, Y = arrays["X"], arrays["Y"]
    if X.ndim != 2 or Y.ndim != 2 or len(X) != len(Y) or len(X) < 1 or X.shape[1] < 1:
        raise GPError(f"X {X.shape} and Y {Y.shape} must be (n, D) and (n, m)")
    n, D = X.shape
    m = Y.shape[1]
    if m < 1:
        raise GPError("Y has no outputs")
    p = MEAN_FUNCTIONS[cfg["mean"]](D) if cfg["mean"] in MEAN_FUNCTIONS else -1
    expect = {
        "Xn": (n, D),
        "Ys": (n, m),
        "spread_n": (D,),
        "x_offset": (D,),
        "x_scale": (D,),
        "coef": (p, m),
        "y_scale": (m,),
    }
    for k, shape in expect.items():
        if arrays[k].shape != shape:
            raise GPError(f"array {k!r} has shape {arrays[k].shape}, expected {shape}")
    for k in ("x_scale", "y_scale", "spread_n"):
        if not np.all(arrays[k] > 0):
            raise GPError(f"array {k!r} must be positive, got {arrays[k].tolist()}")
    names = meta["group_names"]
    jit = meta["jitter"]
    if not isinstance(names, list) or not isinstance(jit, list) or len(names) != len(jit):
        raise GPError("group_names and jitter must be lists of the same length")
    if not isinstance(meta["single"], bool):
        raise GPError(f"'single' must be true or false, got {meta['single']!r}")
    cols = _resolve_groups({k: list(v) for k, v in cfg["groups"].items()}, m)
    if sorted(names) != sorted(cols) or len(set(names)) != len(names):
        raise GPError(f"group_names {names} do not match the groups {sorted(cols)}")
    for i, name in enumerate(names):
        j = jit[i]
        if not isinstance(j, (int, float)) or isinstance(j, bool) or not (0.0 <= j < math.inf):
            raise GPError(f"jitter of group {name!r} must be a finite number >= 0, got {j!r}")
        mg = cols[name].size
        theta = arrays[f"g{i}_theta"]
        if theta.shape != (D + 2,) or not np.all(np.abs(theta) < 300.0):
            raise GPError(
                f"g{i}_theta must be {D + 2} log-hyperparameters of moderate size, got {theta}"
            )
        L = arrays[f"g{i}_L"]
        if L.shape != (n, n):
            raise GPError(f"g{i}_L has shape {L.shape}, expected ({n}, {n})")
        for r in range(0, n, 1024):  # in row blocks: no n x n temporary
            if np.any(np.triu(L[r : r + 1024], r + 1)):
                raise GPError(f"g{i}_L is not lower-triangular")
        if not np.all(np.diagonal(L) > 0):
            raise GPError(f"g{i}_L does not have a positive diagonal")
        for k in ("z", "alpha"):
            if arrays[f"g{i}_{k}"].size != n * mg:
                raise GPError(f"g{i}_{k} has {arrays[f'g{i}_{k}'].size} values, expected {n * mg}")


#: Relative tolerance of the load-time consistency checks (rounding is ~1e-13).
_CONSISTENCY_RTOL = 1e-6


def _validate_consistency(gp: GaussianProcess) -> None:
    """The saved arrays must agree with each other (an edited file is refused).

    Checked: the normalised inputs and scaled outputs against the raw data; for every
    group, the factor against the kernel (the diagonal, and a few rows, of L L^T =
    K + (sn^2 + jitter) I) and ``z``/``alpha`` against the factor (residuals of
    ``L z = Ys`` and ``L^T alpha = z``). O(n^2) per group and output.
    """
    pre = gp._pre
    tol = _CONSISTENCY_RTOL

    def close(name: str, a: np.ndarray, b: np.ndarray, scale: np.ndarray | float) -> None:
        if not np.all(np.abs(a - b) <= tol * (np.abs(scale) + 1e-300) + 1e-12):
            raise GPError(f"{name} does not match the rest of the file (edited or damaged)")

    Xn = pre.xn(gp._X)
    close("Xn", gp._Xn, Xn, np.abs(gp._X).max(axis=0) / pre.x_scale + np.abs(Xn))
    Ys = pre.ys(gp._Xn, gp._Y)
    close("Ys", gp._Ys, Ys, (np.abs(gp._Y).max(axis=0) + 1.0) / pre.y_scale)
    n = len(gp._X)
    rows = np.unique(np.linspace(0, n - 1, min(n, 4)).astype(int))
    for g in gp._groups:
        L = g.L
        diag = g.sf2 + g.sn2 + g.jitter
        row2 = np.einsum("ij,ij->i", L, L)
        close(f"the factor of group {g.name!r}", row2, diag, diag)
        K = se_kernel(gp._Xn[rows], gp._Xn, math.sqrt(g.sf2), g.ell)
        K[np.arange(len(rows)), rows] += g.sn2 + g.jitter
        close(f"the factor of group {g.name!r}", L[rows] @ L.T, K, diag)
        Yg = gp._Ys[:, g.cols]
        # residual bounds by Cauchy-Schwarz (|L_i . z| <= |L_i| |z|): no |L| temporary
        zn = np.sqrt(np.einsum("ij,ij->j", g.z, g.z))
        an = np.sqrt(np.einsum("ij,ij->j", g.alpha, g.alpha))
        col = np.sqrt(np.einsum("ij,ij->j", L, L))
        close(f"z of group {g.name!r}", L @ g.z, Yg, np.sqrt(row2)[:, None] * zn + np.abs(Yg))
        close(f"alpha of group {g.name!r}", L.T @ g.alpha, g.z, col[:, None] * an)
