"""A scikit-learn compatible estimator around :class:`gpdmp.core.gp.GaussianProcess`.

This is the only gpdmp module that imports scikit-learn (an optional dependency, in
the ``test`` and ``bench`` extras); ``import gpdmp`` does not load it.

Examples
--------
>>> import numpy as np
>>> from gpdmp.core.gp_sklearn import GPRegressor
>>> X = np.random.default_rng(0).uniform(-0.15, 0.15, size=(30, 3))
>>> y = np.sin(10 * X[:, 0]) + X[:, 1]
>>> model = GPRegressor(n_restarts=0).fit(X, y)
>>> mean, std = model.predict(X[:2], return_std=True)
>>> mean.shape, std.shape
((2,), (2,))
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted, validate_data

from gpdmp.core.gp import GaussianProcess, GPBounds, GPPriors, Hyperparameters

__all__ = ["GPRegressor"]


class GPRegressor(MultiOutputMixin, RegressorMixin, BaseEstimator):
    """Gaussian-process regressor (ARD squared-exponential kernel, paper eqs. 2-5).

    A thin scikit-learn estimator over :class:`gpdmp.core.gp.GaussianProcess`: same
    parameters, same maths, scikit-learn's input validation and conventions
    (``fit``/``predict``/``score``/``get_params``, multi-output targets).

    Parameters
    ----------
    groups : "shared", "per_output" or mapping of str to column indices
        Which outputs share hyperparameters (see :class:`~gpdmp.core.gp.GaussianProcess`).
    mean : {"zero", "constant", "linear"}
        Prior mean function, fitted by least squares.
    normalize_x : bool
        Normalise inputs (bounds and restarts relative to each input's spread).
    standardize : bool
        Standardise each output's residual.
    optimize : bool
        Maximise the log marginal likelihood over the hyperparameters.
    n_restarts : int
        Extra optimizer starts.
    random_state : int, RandomState or None
        Seed of the restarts.
    bounds : GPBounds or None
        Hyperparameter bounds (default :class:`~gpdmp.core.gp.GPBounds`).
    priors : GPPriors or None
        Optional log-normal priors.
    init : Hyperparameters, mapping or None
        First optimizer start (the fixed values when ``optimize=False``).
    max_iter : int
        L-BFGS-B iterations per start.

    Attributes
    ----------
    gp_ : GaussianProcess
        The fitted process.
    hyperparameters_ : dict of str to Hyperparameters
        Fitted hyperparameters per group (lengthscales in input units).
    log_marginal_likelihood_value_ : float
        Log marginal likelihood of the standardised residuals at the optimum.
    n_features_in_ : int
        Number of input features.
    n_iter_ : int
        L-BFGS-B iterations, summed over starts and groups.
    """

    def __init__(
        self,
        groups: str | Mapping[str, Any] = "shared",
        mean: str = "constant",
        normalize_x: bool = True,
        standardize: bool = True,
        optimize: bool = True,
        n_restarts: int = 2,
        random_state: Any = None,
        bounds: GPBounds | None = None,
        priors: GPPriors | None = None,
        init: Hyperparameters | Mapping[str, Hyperparameters] | None = None,
        max_iter: int = 500,
    ) -> None:
        self.groups = groups
        self.mean = mean
        self.normalize_x = normalize_x
        self.standardize = standardize
        self.optimize = optimize
        self.n_restarts = n_restarts
        self.random_state = random_state
        self.bounds = bounds
        self.priors = priors
        self.init = init
        self.max_iter = max_iter

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = True
        return tags

    def fit(self, X: Any, y: Any) -> GPRegressor:
        """Fit the Gaussian process.

        Parameters
        ----------
        X : array_like, shape (n_samples, n_features)
        y : array_like, shape (n_samples,) or (n_samples, n_targets)

        Returns
        -------
        GPRegressor
            ``self``.
        """
        X, y = validate_data(
            self,
            X,
            y,
            multi_output=True,
            y_numeric=True,
            ensure_min_samples=2,
            dtype=np.float64,
        )
        seed = int(check_random_state(self.random_state).randint(np.iinfo(np.int32).max))
        self.gp_ = GaussianProcess(
            groups=self.groups,
            mean=self.mean,
            normalize_x=self.normalize_x,
            standardize=self.standardize,
            optimize=self.optimize,
            n_restarts=self.n_restarts,
            seed=seed,
            bounds=self.bounds,
            priors=self.priors,
            init=self.init,
            max_iter=self.max_iter,
        ).fit(X, y)
        self.hyperparameters_ = self.gp_.hyperparameters
        self.log_marginal_likelihood_value_ = self.gp_.log_marginal_likelihood()
        self.n_iter_ = self.gp_.n_iter
        return self

    def predict(
        self, X: Any, return_std: bool = False, return_cov: bool = False, noise: bool = False
    ) -> Any:
        """Predictive mean, optionally with the standard deviation or covariance.

        Parameters
        ----------
        X : array_like, shape (n_samples, n_features)
        return_std, return_cov : bool
            Also return the deviation (same shape as the mean) or the covariance
            ((n, n) or (n, n, n_targets)).
        noise : bool
            Include the noise variance (scikit-learn's GaussianProcessRegressor does
            when its kernel has a WhiteKernel); default: the latent function.

        Returns
        -------
        mean : ndarray, shape (n_samples,) or (n_samples, n_targets)
        std or cov : ndarray, when asked for
        """
        check_is_fitted(self, "gp_")
        X = validate_data(self, X, reset=False, dtype=np.float64)
        return self.gp_.predict(X, return_std=return_std, return_cov=return_cov, noise=noise)

    def log_marginal_likelihood(self) -> float:
        """Log marginal likelihood at the fitted hyperparameters."""
        check_is_fitted(self, "gp_")
        return self.gp_.log_marginal_likelihood()
