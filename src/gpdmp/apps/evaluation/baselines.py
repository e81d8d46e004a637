"""The baselines' regressors: nearest demonstration, LWR, a shared-kernel GP; explicit GP LOO.

These are the plain models; :mod:`gpdmp.apps.evaluation.methods` wraps each in an
evaluation method.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from gpdmp.core.dmp import DMP
from gpdmp.core.gp import GaussianProcess
from gpdmp.errors import SkillError
from gpdmp.learning.skill import Skill

__all__ = [
    "LocallyWeightedRegression",
    "NearestDemonstration",
    "SharedKernelGP",
    "explicit_gp_loo",
    "explicit_gp_loo_gp",
]


class NearestDemonstration:
    """Baseline: play the demonstration whose query is nearest the target (its own DMP).

    Parameters
    ----------
    queries
        Training queries (n, 3), metres.
    dmps
        Each demonstration's DMP (its own start, goal, weights and duration).
    """

    def __init__(self, queries: Any, dmps: Sequence[DMP]) -> None:
        self.queries = np.asarray(queries, dtype=float).reshape(-1, 3)
        self.dmps = list(dmps)
        if len(self.dmps) != len(self.queries) or len(self.dmps) < 2:
            raise SkillError("nearest demonstration needs n >= 2 queries and as many DMPs")

    def nearest(self, targets: Any, *, exclude_self: bool = False) -> np.ndarray:
        """Index of the nearest demonstration for each target (q,)."""
        t = np.asarray(targets, dtype=float).reshape(-1, 3)
        d = np.linalg.norm(t[:, None, :] - self.queries[None, :, :], axis=-1)
        if exclude_self:
            np.fill_diagonal(d, np.inf)
        return np.argmin(d, axis=1)

    def predict(self, targets: Any) -> list[DMP]:
        """The nearest demonstration's DMP for each target."""
        return [self.dmps[i] for i in self.nearest(targets)]

    def loo(self) -> list[DMP]:
        """For each demonstration, the nearest *other* demonstration's DMP."""
        return [self.dmps[i] for i in self.nearest(self.queries, exclude_self=True)]


class LocallyWeightedRegression:
    """Baseline: locally weighted linear regression of the parameter field (Ude et al. 2010).

    For a query ``x*`` every demonstration gets the weight
    ``w_i = exp(-|x_i - x*|^2 / (2 h^2))`` and the parameters are fitted by
    weighted least squares with a model linear in ``x - x*`` (a small ridge on the
    slopes keeps sparse neighbourhoods stable); the prediction is the intercept.

    Parameters
    ----------
    queries, params
        Training queries (n, 3), metres, and parameter vectors (n, P).
    bandwidth_m
        Kernel width h, metres; ``None`` chooses it from ``bandwidths_m`` by
        leave-one-out (of ``score``, default the mean squared standardised
        parameter error).
    bandwidths_m
        Candidate widths, metres.
    ridge
        Ridge factor on the slopes, relative to the weighted spread of the queries.
    score
        Function of the leave-one-out parameters (n, P) returning a number to
        minimise (e.g. the mean reaching error).
    """

    def __init__(
        self,
        queries: Any,
        params: Any,
        *,
        bandwidth_m: float | None = None,
        bandwidths_m: Sequence[float] | None = None,
        ridge: float = 1e-3,
        score: Callable[[np.ndarray], float] | None = None,
    ) -> None:
        self.queries = np.asarray(queries, dtype=float).reshape(-1, 3)
        self.params = np.asarray(params, dtype=float)
        if self.params.ndim != 2 or len(self.params) != len(self.queries) or len(self.queries) < 2:
            raise SkillError("LWR needs n >= 2 queries (n, 3) and parameters (n, P)")
        self.ridge = float(ridge)
        self.bandwidths_m = np.asarray(
            bandwidths_m if bandwidths_m is not None else np.geomspace(0.01, 0.3, 16), dtype=float
        )
        self.scores: dict[float, float] = {}
        if bandwidth_m is None:
            if score is None:
                scale = self.params.std(axis=0)
                scale[scale == 0] = 1.0

                def score(p: np.ndarray) -> float:
                    return float(np.mean(((p - self.params) / scale) ** 2))

            for h in self.bandwidths_m:
                self.bandwidth_m = float(h)
                self.scores[float(h)] = float(score(self.loo()))
            bandwidth_m = min(self.scores, key=lambda k: self.scores[k])
        if not (math.isfinite(bandwidth_m) and bandwidth_m > 0):
            raise SkillError(f"bandwidth_m must be positive, got {bandwidth_m}")
        self.bandwidth_m = float(bandwidth_m)

    def _solve(self, targets: np.ndarray, exclude_self: bool) -> np.ndarray:
        x = self.queries
        diff = x[None, :, :] - targets[:, None, :]  # (q, n, 3)
        w = np.exp(-0.5 * np.sum(diff**2, axis=-1) / self.bandwidth_m**2)
        if exclude_self:
            np.fill_diagonal(w, 0.0)
        w = w + 1e-300
        h = np.concatenate([np.ones((*diff.shape[:2], 1)), diff], axis=-1)  # (q, n, 4)
        hw = h * w[..., None]
        a = np.einsum("qni,qnj->qij", hw, h)
        reg = (
            self.ridge * np.einsum("qii->q", a[:, 1:, 1:])[:, None, None] / 3.0
            + 1e-12 * a[:, :1, :1]
        )
        a[:, 1:, 1:] += reg * np.eye(3)
        b = np.einsum("qni,np->qip", hw, self.params)
        beta = np.linalg.solve(a, b)
        return beta[:, 0, :]

    def predict(self, targets: Any) -> np.ndarray:
        """Predicted parameters (q, P) at targets (q, 3), metres."""
        t = np.asarray(targets, dtype=float).reshape(-1, 3)
        return self._solve(t, exclude_self=False)

    def loo(self) -> np.ndarray:
        """Leave-one-out predictions (n, P): each demonstration from the others."""
        return self._solve(self.queries, exclude_self=True)


def _sklearn_available() -> bool:
    try:
        import sklearn.gaussian_process  # noqa: F401
    except ImportError:
        return False
    return True


class SharedKernelGP:
    """Baseline: a GP with one kernel shared by all outputs (what scikit-learn offers).

    With scikit-learn: ``GaussianProcessRegressor(ConstantKernel * RBF(ARD) +
    WhiteKernel, normalize_y=True)`` with ``n_restarts`` optimizer restarts; its
    leave-one-out predictions are explicit refits with the fitted kernel held
    fixed. Without scikit-learn: :class:`gpdmp.core.gp.GaussianProcess` with
    ``groups="shared"`` and a constant mean (scikit-learn's ``normalize_y``),
    closed-form leave-one-out.

    Parameters
    ----------
    queries, params
        Training queries (n, 3), metres, and parameter vectors (n, P).
    backend
        ``"auto"`` (scikit-learn if importable), ``"scikit-learn"`` or ``"gpdmp"``.
    n_restarts, seed
        Optimizer restarts and their seed.
    """

    def __init__(
        self,
        queries: Any,
        params: Any,
        *,
        backend: str = "auto",
        n_restarts: int = 2,
        seed: int = 0,
    ) -> None:
        self.queries = np.asarray(queries, dtype=float).reshape(-1, 3)
        self.params = np.asarray(params, dtype=float)
        self.fallback = False
        if backend == "auto":
            backend = "scikit-learn" if _sklearn_available() else "gpdmp"
            self.fallback = backend == "gpdmp"
        if backend not in ("scikit-learn", "gpdmp"):
            raise SkillError(f"backend must be 'auto', 'scikit-learn' or 'gpdmp', got {backend!r}")
        self.backend = backend
        if backend == "scikit-learn":
            from sklearn.gaussian_process import GaussianProcessRegressor
            from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

            spread = np.maximum(self.queries.std(axis=0), 1e-3)
            kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(spread, (1e-3, 10.0)) + WhiteKernel(
                1e-2, (1e-8, 1.0)
            )
            self.model = GaussianProcessRegressor(
                kernel, normalize_y=True, n_restarts_optimizer=int(n_restarts), random_state=seed
            )
            with _single_thread():
                self.model.fit(self.queries, self.params)
            self.kernel = self.model.kernel_
        else:
            self.model = GaussianProcess(
                groups="shared", mean="constant", n_restarts=int(n_restarts), seed=seed
            ).fit(self.queries, self.params)
            self.kernel = self.model.hyperparameters["all"]

    @property
    def label(self) -> str:
        """Which implementation was used."""
        if self.backend == "scikit-learn":
            return "GP shared kernel (scikit-learn)"
        if self.fallback:
            return "GP shared kernel (gpdmp groups='shared'; scikit-learn not installed)"
        return "GP shared kernel (gpdmp, groups='shared')"

    def predict(self, targets: Any) -> np.ndarray:
        """Predicted parameters (q, P) at targets (q, 3), metres."""
        t = np.asarray(targets, dtype=float).reshape(-1, 3)
        return np.asarray(self.model.predict(t)).reshape(len(t), -1)

    def loo(self) -> np.ndarray:
        """Leave-one-out predictions (n, P) in closed form (R&W eq. 5.12).

        The kernel and the output normalisation are held at their full-data fit
        (:meth:`loo_explicit` refits the normalisation).
        """
        if self.backend == "gpdmp":
            return np.asarray(self.model.loo().mean)
        y = self.params
        mean = y.mean(axis=0)
        std = y.std(axis=0)
        std[std == 0] = 1.0
        y_n = (y - mean) / std
        k_inv = _sklearn_inverse_kernel_matrix(self.model)
        alpha = k_inv @ y_n
        mu = y_n - alpha / np.diag(k_inv)[:, None]
        return mu * std + mean

    def loo_explicit(self, indices: Sequence[int]) -> np.ndarray:
        """Leave-one-out predictions (k, P) at ``indices`` by refitting (kernel fixed)."""
        if self.backend == "gpdmp":
            return explicit_gp_loo_gp(self.model, indices)
        from sklearn.gaussian_process import GaussianProcessRegressor

        out = []
        for i in indices:
            keep = np.arange(len(self.queries)) != int(i)
            m = GaussianProcessRegressor(self.kernel, normalize_y=True, optimizer=None)
            m.fit(self.queries[keep], self.params[keep])
            out.append(m.predict(self.queries[int(i) : int(i) + 1])[0])
        return np.array(out)

    def describe(self) -> dict[str, Any]:
        """Backend and fitted kernel, JSON-ready."""
        out = {"backend": self.backend, "kernel": str(self.kernel)}
        if self.fallback:
            out["note"] = (
                "scikit-learn is not installed: gpdmp's GP with one kernel shared by all "
                "outputs (groups='shared', constant mean) stands in for it"
            )
        return out


def _sklearn_inverse_kernel_matrix(model: Any) -> np.ndarray:
    """``(K + sn^2 I)^-1`` (n, n) of a fitted scikit-learn GP, from its Cholesky factor ``L_``."""
    from scipy.linalg import cho_solve

    return cho_solve((model.L_, True), np.eye(len(model.L_)))


# ----------------------------------------------------------------------------- GP LOO check
def explicit_gp_loo_gp(gp: GaussianProcess, indices: Iterable[int]) -> np.ndarray:
    """:func:`explicit_gp_loo` for a bare :class:`~gpdmp.core.gp.GaussianProcess`, (k, m)."""
    X, Y = gp.X_train, gp.Y_train
    out = []
    for i in indices:
        keep = np.arange(len(X)) != int(i)
        refit = GaussianProcess(
            groups=gp.groups,
            mean=gp.mean,
            normalize_x=gp.normalize_x,
            standardize=gp.standardize,
            optimize=False,
            init=gp.hyperparameters,
        ).fit(X[keep], Y[keep])
        out.append(np.asarray(refit.predict(X[int(i)][None, :])).reshape(-1))
    return np.array(out).reshape(-1, Y.shape[1] if Y.ndim == 2 else 1)


def explicit_gp_loo(skill: Skill, indices: Iterable[int] | None = None) -> np.ndarray:
    """Parameters of demonstrations ``indices`` predicted by refitting without them, (k, P).

    The GP is refitted on the other n - 1 demonstrations with the skill's
    hyperparameters held fixed; the preprocessing (input scaling, the mean
    function's coefficients, output scales) is refitted. With a zero mean this
    equals the closed form (R&W eq. 5.12, :meth:`Skill.loo`) to round-off; with a
    linear or constant mean the closed form keeps the held-out point in the mean's
    least-squares fit, so both differ a little. Default: every demonstration.
    """
    idx = range(skill.n_demos) if indices is None else indices
    return explicit_gp_loo_gp(skill.gp, idx)


def _single_thread() -> Any:
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")
