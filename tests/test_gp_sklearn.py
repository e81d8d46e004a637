"""Tests of the scikit-learn estimator gpdmp.GPRegressor."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C
from sklearn.model_selection import cross_val_score
from sklearn.utils.estimator_checks import check_estimator

import gpdmp
from gpdmp.core.gp import Hyperparameters
from gpdmp.core.gp_sklearn import GPRegressor


def _data(n: int = 40, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform([-0.15, -0.15, -0.05], [0.15, 0.15, 0.05], size=(n, 3))
    Y = np.column_stack([np.sin(8 * X[:, 0]), 3 + np.cos(6 * X[:, 1]) * X[:, 2] * 10])
    return X, Y + 0.01 * rng.standard_normal(Y.shape)


def test_check_estimator_passes() -> None:
    # raises on the first failing check; restarts off only to keep the test fast
    check_estimator(GPRegressor(n_restarts=0))


def test_exported_lazily_from_package() -> None:
    assert gpdmp.GPRegressor is GPRegressor


@pytest.mark.parametrize("multi", [True, False])
def test_matches_sklearn_at_fixed_hyperparameters(multi: bool) -> None:
    X, Y = _data()
    Y = Y if multi else Y[:, 0]
    hp = Hyperparameters(1.2, 0.1, (0.1, 0.2, 0.05))
    kernel = C(hp.signal_std**2) * RBF(np.array(hp.lengthscales)) + WhiteKernel(hp.noise_std**2)
    sk = GaussianProcessRegressor(kernel, optimizer=None, normalize_y=True, alpha=0.0).fit(X, Y)
    ours = GPRegressor(optimize=False, init=hp).fit(X, Y)
    Xq = _data(8, seed=1)[0]
    m_sk, s_sk = sk.predict(Xq, return_std=True)
    m, s = ours.predict(Xq, return_std=True, noise=True)
    np.testing.assert_allclose(m, m_sk, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(s, s_sk, rtol=1e-8)
    assert ours.log_marginal_likelihood_value_ == pytest.approx(
        sk.log_marginal_likelihood_value_, rel=1e-8
    )


def test_params_clone_and_cross_validation() -> None:
    X, Y = _data(30)
    est = GPRegressor(groups="per_output", mean="linear", n_restarts=0, random_state=3)
    params = est.get_params()
    assert params["groups"] == "per_output" and params["mean"] == "linear"
    twin = clone(est).set_params(mean="zero")
    assert twin.mean == "zero" and est.mean == "linear"
    scores = cross_val_score(est, X, Y, cv=3)
    assert np.all(scores > 0.9)  # smooth function, 1 % noise


def test_multi_output_shapes_and_attributes() -> None:
    X, Y = _data(25)
    est = GPRegressor(groups={"a": [0], "b": [1]}, n_restarts=0).fit(X, Y)
    assert est.predict(X[:5]).shape == (5, 2)
    assert est.predict(X[:5], return_std=True)[1].shape == (5, 2)
    assert est.predict(X[:5], return_cov=True)[1].shape == (5, 5, 2)
    assert set(est.hyperparameters_) == {"a", "b"}
    assert est.n_features_in_ == 3 and est.n_iter_ >= 1
    assert est.score(X, Y) > 0.99
