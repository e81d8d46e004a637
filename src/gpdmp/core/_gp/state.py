"""Fitted state shared by the exact and the sparse Gaussian process."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.core._gp.checks import _as_array, _inputs, _nonfinite_prediction, _targets
from gpdmp.core._gp.linalg import LOG_2PI
from gpdmp.core.gp_params import GPBounds, GPSettings, Hyperparameters, LOOResult
from gpdmp.core.kernels import ARDKernel, SquaredExponential
from gpdmp.errors import GPError

_SE = SquaredExponential()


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

    __slots__ = (
        "L",
        "alpha",
        "alpha_y",
        "cols",
        "jitter",
        "kernel",
        "name",
        "sel",
        "theta",
        "z",
    )

    def __init__(
        self, name: str, cols: np.ndarray, theta: np.ndarray, kernel: ARDKernel | None = None
    ) -> None:
        self.name = name
        self.cols = cols
        # a slice when the columns are contiguous (cheaper indexing in batch prediction)
        contiguous = cols.size and np.array_equal(cols, np.arange(cols[0], cols[0] + cols.size))
        self.sel: slice | np.ndarray = (
            slice(int(cols[0]), int(cols[0]) + cols.size) if contiguous else cols
        )
        self.alpha_y = np.empty((0, cols.size))  # sf^2 K^-1 y times the output scales
        self.theta = np.asarray(theta, dtype=float)
        # the group's kernel at its fitted sf and lengthscales (normalised input units)
        proto = _SE if kernel is None else kernel
        self.kernel = proto.with_params(math.sqrt(self.sf2), np.exp(self.theta[2:]))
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
            - 0.5 * n * m * LOG_2PI
        )


def _as_kernel(kernel: Any) -> ARDKernel:
    """The GP's kernel: the squared exponential by default, an ARD kernel or its name."""
    if kernel is None:
        return SquaredExponential()
    if isinstance(kernel, str):
        from gpdmp.core.kernels import kernel_from_name

        return kernel_from_name(kernel)
    if not isinstance(kernel, ARDKernel):
        raise GPError(
            "kernel must be a stationary ARD kernel (gpdmp.core.kernels.SquaredExponential, "
            f"Matern52) or its name, got {type(kernel).__name__}"
        )
    return kernel


class _FittedGP:
    """What the exact and the sparse GP share once fitted: the training data and each
    group's hyperparameters (attributes ``_fitted``, ``_X``, ``_Y``, ``_single``,
    ``_groups``, ``_pre``)."""

    #: Attributes of a group that must be finite once fitted.
    _GROUP_STATE: tuple[str, ...] = ()

    def _take_settings(self, s: GPSettings, kernel: Any) -> None:
        """Keep the options both GPs share (checked here: the groups) and the kernel."""
        if isinstance(s.groups, str) and s.groups not in ("shared", "per_output"):
            raise GPError(f"groups must be 'shared', 'per_output' or a mapping, got {s.groups!r}")
        self.kernel = _as_kernel(kernel)
        self.groups = s.groups
        self.mean = s.mean
        self.normalize_x = bool(s.normalize_x)
        self.standardize = bool(s.standardize)
        self.optimize = bool(s.optimize)
        self.n_restarts = int(s.n_restarts)
        self.seed = int(s.seed)
        self.bounds = s.bounds if s.bounds is not None else GPBounds()
        self.priors = s.priors
        self.init = s.init
        self.max_iter = int(s.max_iter)
        self._fitted = False

    def _fit_checked(
        self, X: np.ndarray, Y: np.ndarray, single: bool, warm: dict[str, Hyperparameters] | None
    ) -> None:
        """``_fit``, with an overflow anywhere and a non-finite result as GPError.

        After any error the GP is not fitted (never half-fitted state).
        """
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                self._fit(X, Y, single, warm)  # type: ignore[attr-defined]
        except (OverflowError, FloatingPointError, np.linalg.LinAlgError) as exc:
            self._fitted = False
            raise GPError(f"the fit overflowed ({type(exc).__name__}: {exc})") from None
        except MemoryError as exc:
            self._fitted = False
            raise self._out_of_memory_error(len(X), exc) from None
        except GPError:
            self._fitted = False
            raise
        bad = self._nonfinite_state()
        if bad:
            self._fitted = False
            raise GPError(
                f"the fit produced non-finite {bad} (overflow: inputs or outputs too large "
                "or degenerate)"
            )

    def _out_of_memory_error(self, n: int, exc: MemoryError) -> BaseException:
        """The error a MemoryError of a fit on ``n`` points becomes (itself by default)."""
        return exc

    def _extra_state(self) -> tuple[tuple[str, np.ndarray], ...]:
        """Named arrays of the fitted state beyond the preprocessing (must be finite)."""
        return ()

    def _nonfinite_state(self) -> str:
        """Name of the first non-finite part of the fitted state ('' if all finite)."""
        pre = self._pre
        for name, arr in (
            ("x_scale", pre.x_scale),
            ("coef", pre.coef),
            ("y_scale", pre.y_scale),
            *self._extra_state(),
        ):
            if not np.all(np.isfinite(arr)):
                return name
        for g in self._groups:
            for name in self._GROUP_STATE:
                if not np.all(np.isfinite(getattr(g, name))):
                    return f"{name} of group {g.name!r}"
        return ""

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

    @property
    def output_scales(self) -> np.ndarray:
        """Scale of each output (m,): the standardised units times it are output units."""
        self._check_fitted()
        return self._pre.y_scale.copy()

    @property
    def kernel_name(self) -> str:
        """Name of the kernel (``"squared_exponential"``, ``"matern52"``)."""
        return self.kernel.name

    def _loo_result(self, mu: np.ndarray, var: np.ndarray) -> LOOResult:
        """The :class:`LOOResult` from leave-one-out means and variances (n, m) in the
        standardised output space: back to the data's units, with the log predictive
        density."""
        if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(var))):
            raise _nonfinite_prediction("leave-one-out prediction")
        n = self._Y.shape[0]
        ys = self._pre.y_scale
        r_s = self._Ys - mu
        lpd = float(np.sum(-0.5 * np.log(var) - 0.5 * r_s**2 / var - 0.5 * LOG_2PI))
        lpd -= n * float(np.sum(np.log(ys)))
        mean = self._pre.prior_mean(self._Xn) + mu * ys
        std = np.sqrt(var) * ys
        res = self._Y - mean
        if self._single:
            mean, std, res = mean[:, 0], std[:, 0], res[:, 0]
        return LOOResult(mean=mean, std=std, residual=res, log_predictive=lpd)

    def _init_for(self, name: str) -> Hyperparameters | None:
        if self.init is None or isinstance(self.init, Hyperparameters):
            return self.init
        if not isinstance(self.init, Mapping):
            raise GPError(
                "init must be Hyperparameters, a mapping group -> Hyperparameters or None"
            )
        return self.init.get(name)

    def _new_points(self, X: Any, Y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Validated points to add, (p, D) and (p, m)."""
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
        return Xa, _targets(Ya, len(Xa), m)

    def _batch_result(
        self, mean: np.ndarray, std: np.ndarray | None, cov: np.ndarray | None, one: bool
    ) -> Any:
        """What ``predict`` returns from the (q, m) mean and the std or (q, q, m) cov.

        A non-finite value anywhere is a GPError; a single-output process drops the
        output axis and one 1-D query the query axis.
        """
        for what, arr in (("mean", mean), ("deviation", std), ("covariance", cov)):
            if arr is not None and not np.all(np.isfinite(arr)):
                raise _nonfinite_prediction(what)
        out = [a for a in (mean, std, cov) if a is not None]
        if self._single:
            out = [o[..., 0] for o in out]
        if one:
            out = [o[0] if i == 0 or std is not None else o[0, 0] for i, o in enumerate(out)]
        return out[0] if len(out) == 1 else tuple(out)

    def posterior_covariance(
        self,
        Xa: Any,
        Xb: Any = None,
        *,
        noise: bool = False,
        groups: Sequence[str] | None = None,
    ) -> dict[str, np.ndarray]:
        """Posterior covariance of the latent function between query sets, per group.

        ``S_g(a, b) = k_g(a, b) - k_g(a, X) (K_g + sn_g^2 I)^-1 k_g(X, b)`` (eq. 5 for
        two sets), in each group's standardised units: the covariance of output j of
        group g in output units is ``S_g * output_scales[j] ** 2``, and the prior
        variance is ``sf_g^2`` (:attr:`hyperparameters`).

        Parameters
        ----------
        Xa : array_like, shape (p, D) or (D,)
            First query set (input units).
        Xb : array_like, shape (q, D) or (D,), or None
            Second query set; None: ``Xa`` again (a symmetric (p, p) matrix).
        noise : bool
            Add :attr:`noise_variances` to the diagonal: the covariance of new
            observations (only with ``Xb=None``).
        groups : sequence of str or None
            The groups to compute (default all).

        Returns
        -------
        dict of group name to ndarray, shape (p, q)
        """
        self._check_fitted()
        if noise and Xb is not None:
            raise GPError("noise=True adds to the diagonal: only with Xb=None")
        names = [g.name for g in self._groups] if groups is None else list(groups)
        unknown = sorted(set(names) - {g.name for g in self._groups})
        if unknown:
            raise GPError(f"unknown groups {unknown}; the process has {sorted(self.group_columns)}")
        Xna = self._query_set("Xa", Xa)
        Xnb = None if Xb is None else self._query_set("Xb", Xb)
        noise_var = self.noise_variances
        out: dict[str, np.ndarray] = {}
        from gpdmp.core.gp import _batch_limit

        with _batch_limit(len(self._Xn), len(Xna) + (0 if Xnb is None else len(Xnb))):
            for g in self._groups:
                if g.name not in names:
                    continue
                C = self._group_posterior(g, Xna, Xnb)
                if noise:
                    C.flat[:: len(Xna) + 1] += noise_var[g.name]
                if not np.all(np.isfinite(C)):
                    raise _nonfinite_prediction("covariance")
                out[g.name] = C
        return out

    def _query_set(self, name: str, X: Any) -> np.ndarray:
        Xa = _as_array(name, X)
        return self._pre.xn(_inputs(name, Xa[None, :] if Xa.ndim == 1 else Xa, self.n_inputs))
