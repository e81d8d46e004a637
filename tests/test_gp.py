"""Tests of the Gaussian-process engine (gpdmp.core.gp) against scikit-learn and the maths."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
import sklearn.gaussian_process as sk_gp
import sklearn.gaussian_process.kernels as sk_kernels
import threadpoolctl

from gpdmp.core.gp import (
    GaussianProcess,
    GPBounds,
    GPJitterWarning,
    GPPriors,
    Hyperparameters,
    LogNormalPrior,
    log_marginal_likelihood_and_gradient,
    se_kernel,
)
from gpdmp.errors import GPError

HP = Hyperparameters(signal_std=1.3, noise_std=0.07, lengthscales=(0.08, 0.11, 0.05))
RAW = {"mean": "zero", "standardize": False, "normalize_x": False, "optimize": False}


@pytest.fixture(autouse=True)
def _single_threaded_blas():
    """Run BLAS single-threaded (scikit-learn too): the cores are shared in CI."""
    with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
        yield


def _data(n: int = 40, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Targets in a 30 x 30 x 10 cm box (metres) -> 3 outputs of different scales."""
    rng = np.random.default_rng(seed)
    X = rng.uniform([-0.15, -0.15, -0.05], [0.15, 0.15, 0.05], size=(n, 3))
    Y = np.column_stack(
        [
            np.sin(8 * X[:, 0]) + 2 * X[:, 1],
            50.0 + 30.0 * np.cos(6 * X[:, 1]) * X[:, 2] * 10,
            0.01 * X[:, 0] * X[:, 1] / 0.02,
        ]
    )
    # demonstrations are noisy: 1 % of each output's spread
    return X, Y + 0.01 * Y.std(0) * rng.standard_normal(Y.shape)


def _sklearn(hp: Hyperparameters, normalize_y: bool, optimizer: str | None = None, **kw):
    k = sk_kernels
    kernel = k.ConstantKernel(hp.signal_std**2) * k.RBF(np.array(hp.lengthscales)) + (
        k.WhiteKernel(hp.noise_std**2)
    )
    return sk_gp.GaussianProcessRegressor(
        kernel, optimizer=optimizer, normalize_y=normalize_y, alpha=0.0, **kw
    )


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(a) - b)) / max(np.max(np.abs(b)), 1e-300))


# ------------------------------------------------------------------ versus scikit-learn


@pytest.mark.parametrize("normalize_y", [True, False])
@pytest.mark.parametrize("multi", [True, False])
def test_fixed_hyperparameters_equal_sklearn(normalize_y: bool, multi: bool) -> None:
    X, Y = _data()
    Y = Y if multi else Y[:, 0]
    Xq = _data(12, seed=5)[0]
    sk = _sklearn(HP, normalize_y).fit(X, Y)
    cfg = {"mean": "constant", "standardize": True} if normalize_y else {}
    gp = GaussianProcess(**{**RAW, **cfg}, init=HP).fit(X, Y)
    m_sk, s_sk = sk.predict(Xq, return_std=True)
    m, s = gp.predict(Xq, return_std=True, noise=True)  # sklearn's std includes WhiteKernel
    assert m.shape == m_sk.shape and s.shape == s_sk.shape
    assert _rel(m, m_sk) < 1e-8
    assert _rel(s, s_sk) < 1e-8
    _, c_sk = sk.predict(Xq, return_cov=True)
    _, c = gp.predict(Xq, return_cov=True, noise=True)
    assert c.shape == c_sk.shape
    assert _rel(c, c_sk) < 1e-8
    lml_sk = sk.log_marginal_likelihood_value_
    assert abs(gp.log_marginal_likelihood() - lml_sk) < 1e-8 * abs(lml_sk)
    # normalising the inputs only reparametrises the lengthscales: same answers
    gp_n = GaussianProcess(**{**RAW, **cfg, "normalize_x": True}, init=HP).fit(X, Y)
    assert _rel(gp_n.predict(Xq), m_sk) < 1e-8
    assert abs(gp_n.log_marginal_likelihood() - lml_sk) < 1e-8 * abs(lml_sk)


def test_latent_variance_is_noisy_variance_minus_noise() -> None:
    X, Y = _data()
    gp = GaussianProcess(**RAW, init=HP).fit(X, Y)
    Xq = _data(6, seed=3)[0]
    _, s_lat = gp.predict(Xq, return_std=True)
    _, s_noisy = gp.predict(Xq, return_std=True, noise=True)
    np.testing.assert_allclose(s_noisy**2 - s_lat**2, HP.noise_std**2, rtol=1e-9)


@pytest.mark.parametrize("multi", [True, False])
def test_optimized_lml_at_least_sklearn(multi: bool) -> None:
    X, Y = _data(50, seed=2)
    Y = Y + 0.05 * Y.std(0) * np.random.default_rng(3).standard_normal(Y.shape)  # noisy
    Y = Y if multi else Y[:, 1]
    start = Hyperparameters(1.0, 0.3, (0.1, 0.1, 0.1))
    sk = _sklearn(start, True, optimizer="fmin_l_bfgs_b", n_restarts_optimizer=2, random_state=0)
    sk.fit(X, Y)
    gp = GaussianProcess(mean="constant", n_restarts=2, seed=0).fit(X, Y)
    lml_sk = sk.log_marginal_likelihood_value_
    assert gp.log_marginal_likelihood() >= lml_sk - 1e-6 * abs(lml_sk)
    # and the reported value is sklearn's likelihood at our hyperparameters
    hp = gp.hyperparameters["all"]
    theta = np.log([hp.signal_std**2, *hp.lengthscales, hp.noise_std**2])
    assert abs(sk.log_marginal_likelihood(theta) - gp.log_marginal_likelihood()) < 1e-8 * abs(
        lml_sk
    )


# ------------------------------------------------------------------ the maths


@pytest.mark.parametrize("m", [1, 3])
def test_gradient_matches_finite_differences(m: int) -> None:
    X, Y = _data(25, seed=1)
    Y = (Y - Y.mean(0)) / Y.std(0)
    theta = np.log([0.9, 0.2, 0.07, 0.12, 0.04])
    lml, grad = log_marginal_likelihood_and_gradient(theta, X, Y[:, :m])
    h = 1e-6
    fd = np.array(
        [
            (
                log_marginal_likelihood_and_gradient(theta + h * e, X, Y[:, :m], gradient=False)[0]
                - log_marginal_likelihood_and_gradient(theta - h * e, X, Y[:, :m], gradient=False)[
                    0
                ]
            )
            / (2 * h)
            for e in np.eye(len(theta))
        ]
    )
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6 * abs(lml))


def test_lml_formula_matches_dense_computation() -> None:
    X, Y = _data(20, seed=4)
    theta = np.log([1.1, 0.3, 0.1, 0.1, 0.05])
    K = se_kernel(X, X, 1.1, np.array([0.1, 0.1, 0.05])) + 0.09 * np.eye(20)
    sign, logdet = np.linalg.slogdet(K)
    y = Y[:, 0]
    expected = -0.5 * y @ np.linalg.solve(K, y) - 0.5 * logdet - 10 * np.log(2 * np.pi)
    assert sign > 0
    lml, _ = log_marginal_likelihood_and_gradient(theta, X, y)
    assert abs(lml - expected) < 1e-9 * abs(expected)


@pytest.mark.parametrize("groups", ["shared", {"a": [0, 2], "b": [1]}])
def test_loo_equals_explicit_refits(groups) -> None:
    X, Y = _data(30, seed=6)
    init = {"a": HP, "b": Hyperparameters(0.8, 0.2, (0.2, 0.1, 0.3)), "all": HP}
    cfg = {**RAW, "groups": groups, "init": init}
    loo = GaussianProcess(**cfg).fit(X, Y).loo()
    for i in range(len(X)):
        keep = np.arange(len(X)) != i
        gp_i = GaussianProcess(**cfg).fit(X[keep], Y[keep])
        mean, std = gp_i.predict(X[i], return_std=True, noise=True)
        np.testing.assert_allclose(loo.mean[i], mean, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(loo.std[i], std, rtol=1e-9)
    np.testing.assert_allclose(loo.residual, Y - loo.mean)


def test_loo_uses_preprocessing_consistently() -> None:
    # with standardisation and a linear mean, LOO equals refits that keep the
    # full-data preprocessing: checked through the residual GP it defines
    X, Y = _data(30, seed=7)
    gp = GaussianProcess(mean="linear", optimize=False, init=HP).fit(X, Y)
    loo = gp.loo()
    # an explicit leave-one-out at point 0 with fixed preprocessing, by hand
    pre = gp._pre
    Xn, Ys = pre.xn(X), pre.ys(pre.xn(X), Y)
    g = gp._groups[0]
    K = se_kernel(Xn, Xn, np.sqrt(g.sf2), g.ell) + g.sn2 * np.eye(len(X))
    k = K[0, 1:]
    mu = k @ np.linalg.solve(K[1:, 1:], Ys[1:])
    var = K[0, 0] - k @ np.linalg.solve(K[1:, 1:], k)
    np.testing.assert_allclose(loo.mean[0], pre.prior_mean(Xn[:1])[0] + mu * pre.y_scale, rtol=1e-9)
    np.testing.assert_allclose(loo.std[0], np.sqrt(var) * pre.y_scale, rtol=1e-9)


# ------------------------------------------------------------------ incremental learning


@pytest.mark.parametrize("groups", ["shared", "per_output", {"g0": [1], "g1": [0, 2]}])
def test_add_equals_full_recomputation(groups) -> None:
    X, Y = _data(45, seed=8)
    gp = GaussianProcess(groups=groups, mean="constant", n_restarts=0).fit(X[:30], Y[:30])
    hp_before = gp.hyperparameters
    gp.add(X[30], Y[30])  # one point
    gp.add(X[31:45], Y[31:45])  # a block
    assert gp.n_train == 45
    assert gp.hyperparameters == hp_before
    Xq = _data(9, seed=9)[0]
    m_inc, s_inc = gp.predict(Xq, return_std=True)
    lml_inc = gp.log_marginal_likelihood()
    loo_inc = gp.loo()
    gp.recompute()
    m_full, s_full = gp.predict(Xq, return_std=True)
    scale = np.abs(Y).max(axis=0)  # compare relative to each output's scale
    np.testing.assert_allclose(m_inc / scale, m_full / scale, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s_inc / scale, s_full / scale, rtol=0, atol=1e-9)
    # the likelihood sums n m terms: compare per term
    assert abs(lml_inc - gp.log_marginal_likelihood()) < 1e-9 * Y.size
    np.testing.assert_allclose(loo_inc.mean / scale, gp.loo().mean / scale, rtol=0, atol=1e-9)


def test_add_equals_fresh_fit_at_same_hyperparameters() -> None:
    X, Y = _data(40, seed=10)
    gp = GaussianProcess(**RAW, init=HP).fit(X[:25], Y[:25]).add(X[25:], Y[25:])
    fresh = GaussianProcess(**RAW, init=HP).fit(X, Y)
    Xq = _data(7, seed=11)[0]
    for a, b in zip(
        gp.predict(Xq, return_std=True), fresh.predict(Xq, return_std=True), strict=True
    ):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    assert abs(gp.log_marginal_likelihood() - fresh.log_marginal_likelihood()) < 1e-9 * abs(
        fresh.log_marginal_likelihood()
    )


def test_add_single_output_and_refit() -> None:
    X, Y = _data(30, seed=12)
    gp = GaussianProcess(n_restarts=0).fit(X[:20], Y[:20, 0])
    gp.add(X[20:29], Y[20:29, 0])
    gp.add(X[29], Y[29, 0])  # one point, scalar output
    assert gp.Y_train.shape == (30,)
    lml_before = gp.log_marginal_likelihood()
    gp.refit()
    # refitting re-optimises from the current values: the likelihood cannot drop much
    # (the preprocessing is re-estimated, so it is compared to a fresh fit instead)
    fresh = GaussianProcess(n_restarts=0).fit(X, Y[:, 0])
    assert gp.log_marginal_likelihood() >= fresh.log_marginal_likelihood() - 1e-6 * abs(lml_before)


# ------------------------------------------------------------------ groups, means


def test_per_output_equals_separate_processes() -> None:
    X, Y = _data(35, seed=13)
    gp = GaussianProcess(groups="per_output", n_restarts=1).fit(X, Y)
    Xq = _data(5, seed=14)[0]
    mean, std = gp.predict(Xq, return_std=True)
    for j in range(3):
        single = GaussianProcess(n_restarts=1).fit(X, Y[:, j])
        # same objective and starts; equal up to the optimizer's tolerance
        hp, hp1 = gp.hyperparameters[f"y{j}"], single.hyperparameters["all"]
        assert hp.signal_std == pytest.approx(hp1.signal_std, rel=1e-3)
        assert hp.lengthscales == pytest.approx(hp1.lengthscales, rel=1e-3)
        m1, s1 = single.predict(Xq, return_std=True)
        np.testing.assert_allclose(mean[:, j], m1, rtol=1e-5, atol=1e-6 * np.abs(m1).max())
        np.testing.assert_allclose(std[:, j], s1, rtol=1e-3)


def test_named_groups_validation() -> None:
    X, Y = _data(10)
    with pytest.raises(GPError, match="in no group"):
        GaussianProcess(groups={"a": [0, 1]}).fit(X, Y)
    with pytest.raises(GPError, match="twice"):
        GaussianProcess(groups={"a": [0, 1], "b": [1, 2]}).fit(X, Y)
    with pytest.raises(GPError, match=r"0\.\.2"):
        GaussianProcess(groups={"a": [0, 1, 2, 3]}).fit(X, Y)
    with pytest.raises(GPError, match="groups"):
        GaussianProcess(groups="everything")
    gp = GaussianProcess(groups={"a": range(0, 2), "b": 2}, optimize=False).fit(X, Y)
    assert {k: v.tolist() for k, v in gp.group_columns.items()} == {"a": [0, 1], "b": [2]}


def test_linear_mean_extrapolates_linear_function() -> None:
    rng = np.random.default_rng(15)
    X = rng.uniform(-0.1, 0.1, size=(30, 3))
    Y = 0.3 + X @ np.array([2.0, -1.0, 0.5]) + 0.02 * np.cos(30 * X[:, 0])
    far = np.array([[3.0, 3.0, 3.0]])  # many x0-lengthscales away
    lin = GaussianProcess(mean="linear").fit(X, Y)
    zero = GaussianProcess(mean="zero", standardize=False).fit(X, Y)
    ols = np.linalg.lstsq(np.column_stack([np.ones(len(X)), X]), Y, rcond=None)[0]
    assert lin.predict(far)[0] == pytest.approx(ols[0] + far[0] @ ols[1:], rel=1e-6)
    assert lin.predict(far)[0] == pytest.approx(0.3 + 4.5, rel=0.05)
    assert abs(zero.predict(far)[0]) < 1e-6  # a zero-mean GP falls back to 0


def test_prior_pulls_hyperparameter_to_its_median() -> None:
    X, Y = _data(30, seed=16)
    strong = GPPriors(noise_std=LogNormalPrior(median=0.5, log_std=1e-3))
    gp = GaussianProcess(priors=strong, n_restarts=0).fit(X, Y[:, 0])
    assert gp.hyperparameters["all"].noise_std == pytest.approx(0.5, rel=1e-2)
    free = GaussianProcess(n_restarts=0).fit(X, Y[:, 0])
    assert free.hyperparameters["all"].noise_std < 0.2


def test_bounds_are_respected() -> None:
    X, Y = _data(30, seed=17)
    b = GPBounds(noise_std=(0.2, 0.3), lengthscale=(2.0, 5.0))
    hp = GaussianProcess(bounds=b, n_restarts=1).fit(X, Y).hyperparameters["all"]
    assert 0.2 - 1e-12 <= hp.noise_std <= 0.3 + 1e-12
    spread = X.std(axis=0)
    assert np.all(np.array(hp.lengthscales) >= 2.0 * spread * (1 - 1e-12))


# ------------------------------------------------------------------ prediction paths


@pytest.mark.parametrize(
    "cfg",
    [
        {"mean": "constant"},
        {"mean": "linear"},
        {"mean": "zero", "standardize": False},
        {"mean": "linear", "groups": {"a": [0], "b": [1, 2]}},
        {"mean": "constant", "groups": "per_output"},
    ],
)
def test_predict_one_equals_batch(cfg) -> None:
    X, Y = _data(40, seed=18)
    gp = GaussianProcess(**cfg, n_restarts=0, max_iter=30).fit(X, Y)
    for x in [*_data(5, seed=19)[0], np.array([3.0, -2.0, 1.0])]:  # last: far, safe path
        m1, s1 = gp.predict_one(x, return_std=True)
        m2, s2 = gp.predict(x, return_std=True)
        np.testing.assert_allclose(m1, m2, rtol=1e-10, atol=1e-12 * np.abs(Y).max())
        np.testing.assert_allclose(s1, s2, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(gp.predict_one(x), m2, rtol=1e-10, atol=1e-12 * np.abs(Y).max())
    single = GaussianProcess(n_restarts=0).fit(X, Y[:, 0])
    m, s = single.predict_one(X[0], return_std=True)
    assert np.ndim(m) == 0 and np.ndim(s) == 0
    assert m == pytest.approx(single.predict(X[:1])[0], rel=1e-10)


def test_shapes() -> None:
    X, Y = _data(20)
    gp = GaussianProcess(n_restarts=0).fit(X, Y)
    assert gp.predict(X[:4]).shape == (4, 3)
    assert gp.predict(X[0]).shape == (3,)
    assert gp.predict(X[:4], return_cov=True)[1].shape == (4, 4, 3)
    assert gp.mean_gradient(X[:4]).shape == (4, 3, 3)
    assert gp.mean_gradient(X[0]).shape == (3, 3)
    g1 = GaussianProcess(n_restarts=0).fit(X, Y[:, 0])
    assert g1.predict(X[:4]).shape == (4,)
    m, s = g1.predict(X[0], return_std=True)
    assert np.ndim(m) == 0 and np.ndim(s) == 0
    assert g1.predict(X[:4], return_cov=True)[1].shape == (4, 4)
    assert g1.mean_gradient(X[:4]).shape == (4, 3)


@pytest.mark.parametrize("mean", ["zero", "constant", "linear"])
def test_mean_gradient_matches_finite_differences(mean: str) -> None:
    X, Y = _data(30, seed=20)
    gp = GaussianProcess(mean=mean, groups={"a": [0, 1], "b": [2]}, n_restarts=0).fit(X, Y)
    xq = np.array([0.01, -0.02, 0.005])
    G = gp.mean_gradient(xq)
    h = 1e-6
    fd = np.stack(
        [(gp.predict(xq + h * e) - gp.predict(xq - h * e)) / (2 * h) for e in np.eye(3)], axis=-1
    )
    np.testing.assert_allclose(G, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_batch_chunks_agree() -> None:
    X, Y = _data(20)
    gp = GaussianProcess(n_restarts=0).fit(X, Y)
    Xq = np.random.default_rng(0).uniform(-0.2, 0.2, size=(2500, 3))  # > one chunk
    m, s = gp.predict(Xq, return_std=True)
    m1, s1 = gp.predict(Xq[2100:2110], return_std=True)
    np.testing.assert_allclose(m[2100:2110], m1, rtol=1e-12)
    np.testing.assert_allclose(s[2100:2110], s1, rtol=1e-12)


# ------------------------------------------------------------------ persistence


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_save_load_round_trip_exact(tmp_path, suffix: str) -> None:
    X, Y = _data(30, seed=21)
    gp = GaussianProcess(groups={"a": [0], "b": [1, 2]}, mean="linear", n_restarts=0)
    gp.fit(X[:25], Y[:25]).add(X[25:], Y[25:])
    path = gp.save(tmp_path / f"gp{suffix}")
    back = GaussianProcess.load(path)
    Xq = _data(6, seed=22)[0]
    for a, b in zip(
        gp.predict(Xq, return_std=True), back.predict(Xq, return_std=True), strict=True
    ):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(gp.predict_one(Xq[0]), back.predict_one(Xq[0]))
    assert back.hyperparameters == gp.hyperparameters
    assert back.log_marginal_likelihood() == gp.log_marginal_likelihood()
    back.add(Xq[:1], Y[:1])  # a loaded process keeps learning
    assert back.n_train == 31
    assert not list(tmp_path.glob("*.tmp"))


def test_load_rejects_bad_files(tmp_path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(GPError, match="not a saved"):
        GaussianProcess.load(bad)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(GPError, match="cannot read"):
        GaussianProcess.load(tmp_path / "junk.npz")
    with pytest.raises(GPError, match="cannot read"):
        GaussianProcess.load(tmp_path / "missing.npz")
    X, Y = _data(10)
    with pytest.raises(GPError, match=r"\.npz or \.json"):
        GaussianProcess(optimize=False).fit(X, Y).save(tmp_path / "gp.pkl")


# ------------------------------------------------------------------ bad input, edge cases


def test_bad_input_raises_gperror() -> None:
    X, Y = _data(10)
    gp = GaussianProcess(optimize=False)
    Xnan = X.copy()
    Xnan[3, 1] = np.nan
    Yinf = Y.copy()
    Yinf[2, 0] = np.inf
    with pytest.raises(GPError, match="NaN"):
        gp.fit(Xnan, Y)
    with pytest.raises(GPError, match="NaN or infinite"):
        gp.fit(X, Yinf)
    with pytest.raises(GPError, match="2-D"):
        gp.fit(X[:, 0], Y)
    with pytest.raises(GPError, match="rows"):
        gp.fit(X, Y[:5])
    with pytest.raises(GPError, match="at least 2"):
        gp.fit(X[:1], Y[:1])
    with pytest.raises(GPError, match="numeric"):
        gp.fit([["a", "b", "c"]] * 3, Y[:3])
    with pytest.raises(GPError, match="not fitted"):
        gp.predict(X)
    gp.fit(X, Y)
    with pytest.raises(GPError, match="input dimensions"):
        gp.predict(X[:, :2])
    with pytest.raises(GPError, match=r"shape \(3,\)"):
        gp.predict_one(X[0, :2])
    with pytest.raises(GPError, match="NaN"):
        gp.predict(Xnan)
    with pytest.raises(GPError, match="NaN"):
        gp.predict_one(Xnan[3])
    with pytest.raises(GPError, match="outputs"):
        gp.add(X[:2], Y[:2, :2])
    with pytest.raises(GPError, match="not both"):
        gp.predict(X, return_std=True, return_cov=True)
    with pytest.raises(GPError, match="mean"):
        GaussianProcess(mean="quadratic")
    with pytest.raises(GPError, match="> 0"):
        Hyperparameters(1.0, -0.1, (1.0,))
    with pytest.raises(GPError, match="lengthscales"):
        GaussianProcess(init=Hyperparameters(1.0, 0.1, (1.0, 1.0)), optimize=False).fit(X, Y)


def test_duplicates_and_constant_outputs_do_not_crash() -> None:
    X, Y = _data(20)
    X = np.vstack([X, X[:5]])  # exact duplicates
    Y = np.vstack([Y, Y[:5]])
    Y[:, 1] = 4.2  # a constant output
    gp = GaussianProcess(groups="per_output").fit(X, Y)
    mean, std = gp.predict(X[:3], return_std=True)
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(std))
    np.testing.assert_allclose(mean[:, 1], 4.2, rtol=1e-9)
    assert np.all(np.isfinite(gp.loo().mean))
    gp.add(X[:2], Y[:2])  # duplicate again, incrementally
    assert np.all(np.isfinite(gp.predict(X[:3])))


def test_jitter_is_added_and_reported() -> None:
    X, Y = _data(15)
    X = np.vstack([X, X])
    Y = np.vstack([Y, Y])
    hp = Hyperparameters(1.0, 1e-12, (0.3, 0.3, 0.3))  # noise far below rounding
    with pytest.warns(GPJitterWarning, match="jitter"):
        gp = GaussianProcess(**RAW, init=hp).fit(X, Y)
    assert gp.jitter["all"] > 0
    assert np.all(np.isfinite(gp.predict(X[:2])))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ok = GaussianProcess(**RAW, init=HP).fit(*_data(15))
    assert ok.jitter["all"] == 0.0


def test_import_gpdmp_does_not_import_sklearn() -> None:
    code = (
        "import sys, gpdmp; gp = gpdmp.GaussianProcess; "
        "print('sklearn' in sys.modules, 'gpdmp.core.gp' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]


def test_docstring_examples_run() -> None:
    import doctest

    import gpdmp.core.gp
    import gpdmp.core.gp_sklearn

    for mod in (gpdmp.core.gp, gpdmp.core.gp_sklearn):
        result = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
        assert result.failed == 0 and result.attempted > 0, mod.__name__


def test_public_names_resolve_lazily() -> None:
    import gpdmp

    for name in ("GaussianProcess", "Hyperparameters", "GPBounds", "GPPriors"):
        assert getattr(gpdmp, name) is getattr(__import__("gpdmp.core.gp").core.gp, name)
    for name in ("LogNormalPrior", "LOOResult", "GPJitterWarning"):
        assert getattr(gpdmp, name) is getattr(__import__("gpdmp.core.gp").core.gp, name)


# ----------------------------------------------------------------------------- finite boundaries
def test_fit_refuses_absurd_values_and_names_them() -> None:
    X, Y = _data(12)
    with pytest.raises(GPError, match=r"^X contains a value of magnitude 1\.\d+e\+299"):
        GaussianProcess(optimize=False).fit(X * 1e300, Y)
    with pytest.raises(GPError, match=r"^Y contains a value of magnitude"):
        GaussianProcess(optimize=False).fit(X, Y * 1e200)
    with pytest.raises(GPError, match="NaN"):
        GaussianProcess(optimize=False).fit(X, np.where(Y > 0, np.nan, Y))
    gp = GaussianProcess(optimize=False).fit(X, Y)
    with pytest.raises(GPError, match="magnitude"):
        gp.add(X[0] * 1e300, Y[0])


def test_an_overflow_during_the_fit_is_a_gperror() -> None:
    X, Y = _data(12)
    huge = Hyperparameters(signal_std=1e200, noise_std=0.1, lengthscales=(0.1, 0.1, 0.1))
    with pytest.raises(GPError, match="overflow"):
        GaussianProcess(optimize=False, init=huge).fit(X, Y)


def _broken(groups: str, part: str) -> GaussianProcess:
    X, Y = _data(15)
    gp = GaussianProcess(groups=groups, optimize=False).fit(X, Y)
    g = gp._groups[0]
    if part == "alpha":
        gp._A[3, 0] = np.nan  # the fast path's copy of alpha
        g.alpha_y[3, 0] = np.nan
    else:
        g.L[4, 2] = np.nan
    return gp


@pytest.mark.parametrize("groups", ["shared", "per_output"])
@pytest.mark.parametrize("part", ["alpha", "L"])
def test_a_nonfinite_prediction_is_never_returned(groups: str, part: str) -> None:
    gp = _broken(groups, part)
    x = np.array([0.01, 0.02, 0.0])
    with pytest.raises(GPError, match="non-finite"):
        gp.predict_one(x, return_std=True)
    with pytest.raises(GPError, match="non-finite"):
        gp.predict(np.stack([x, x + 0.01]), return_std=True)


def test_memory_is_estimated_before_the_kernel_matrices_are_allocated(monkeypatch) -> None:
    from gpdmp.core import gp as gp_mod

    X = np.random.default_rng(0).uniform(size=(200_000, 3))
    with pytest.raises(GPError, match=r"n = 200000 training points need ~\d+\.\d GiB"):
        GaussianProcess(optimize=False).fit(X, X[:, 0])
    monkeypatch.setattr(gp_mod, "MEMORY_LIMIT_BYTES", 300 * 2**20, raising=False)
    with pytest.raises(GPError, match=r"n = 6000 .* more than the 0\.3 GiB available"):
        GaussianProcess(optimize=False).fit(X[:6000], X[:6000, 0])
    assert gp_mod.kernel_memory_bytes(6000, 3, 1, False) == 2 * 8 * 6000**2
    assert gp_mod.kernel_memory_bytes(6000, 3, 6, True) == 7 * 8 * 6000**2


def test_memory_check_counts_the_address_space_limit(monkeypatch) -> None:
    """RLIMIT_AS / RLIMIT_DATA minus what the process maps already bound a fit (GPError)."""
    import resource

    from gpdmp.core._gp import resources as gp_mod  # the memory probes live there

    limits = {
        resource.RLIMIT_AS: (2**30, resource.RLIM_INFINITY),
        resource.RLIMIT_DATA: (resource.RLIM_INFINITY, resource.RLIM_INFINITY),
    }
    monkeypatch.setattr(resource, "getrlimit", lambda which: limits[which])
    monkeypatch.setattr(gp_mod, "_process_vm", lambda: {"VmSize": 200 * 2**20, "VmData": 0})
    assert gp_mod._rlimit_room() == 2**30 - 200 * 2**20
    assert gp_mod._available_memory() <= 2**30 - 200 * 2**20
    X = np.random.default_rng(0).uniform(size=(8000, 3))  # 2 x 0.48 GiB of kernel matrices
    with pytest.raises(GPError, match=r"n = 8000 .*0\.8 GiB available .*RLIMIT_AS"):
        GaussianProcess(optimize=False).fit(X, X[:, 0])
    limits[resource.RLIMIT_AS] = (resource.RLIM_INFINITY,) * 2
    limits[resource.RLIMIT_DATA] = (300 * 2**20, resource.RLIM_INFINITY)
    monkeypatch.setattr(gp_mod, "_process_vm", lambda: {"VmSize": 2**40, "VmData": 100 * 2**20})
    assert gp_mod._rlimit_room() == 200 * 2**20
    limits[resource.RLIMIT_DATA] = (resource.RLIM_INFINITY,) * 2
    assert gp_mod._rlimit_room() is None  # no limit: only the free memory counts


def test_memory_error_during_a_fit_is_a_gp_error(monkeypatch) -> None:
    from gpdmp.core import gp as gp_mod

    def no_memory(*args, **kwargs):
        raise MemoryError("Unable to allocate 2.98 GiB for an array")

    monkeypatch.setattr(gp_mod, "_factor", no_memory)
    X, Y = _data(30)
    gp = GaussianProcess(optimize=False)
    with pytest.raises(GPError, match="out of memory fitting n = 30"):
        gp.fit(X, Y)
    with pytest.raises(GPError, match="not fitted"):  # no half-fitted state left
        gp.predict(X[:2])


def test_large_problems_factorize_single_threaded(monkeypatch) -> None:
    """scipy's bundled OpenBLAS crashes in threaded dpotrf at n >= 16000: one thread there."""
    from gpdmp.core import gp as gp_mod

    seen: list[int] = []
    real = gp_mod._cholesky

    def spy(*args, **kwargs):
        info = threadpoolctl.threadpool_info()
        seen.append(max(i["num_threads"] for i in info if i["user_api"] == "blas"))
        return real(*args, **kwargs)

    monkeypatch.setattr(gp_mod, "_cholesky", spy)
    monkeypatch.setattr(gp_mod, "SMALL_N_SINGLE_THREAD", 10)
    X, Y = _data(60)
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        monkeypatch.setattr(gp_mod, "LARGE_N_SINGLE_THREAD", 1000, raising=False)
        GaussianProcess(optimize=False).fit(X, Y)
        assert seen == [2]  # between the thresholds: BLAS's own threads
        monkeypatch.setattr(gp_mod, "LARGE_N_SINGLE_THREAD", 50)
        GaussianProcess(optimize=False).fit(X, Y)
        assert seen == [2, 1]  # n = 60 >= the large threshold: one thread
    assert gp_mod.LARGE_N_SINGLE_THREAD <= 16000


def _tampered(tmp_path, edit) -> str:
    X, Y = _data(20)
    gp = GaussianProcess(groups="per_output", optimize=False).fit(X, Y)
    path = tmp_path / "gp.npz"
    gp.save(path)
    arrays = dict(np.load(path, allow_pickle=False))
    edit(arrays)
    np.savez(path, **arrays)
    return str(path)


def _scale_diag(a: dict) -> None:
    a["g0_L"] = a["g0_L"] * 0.5


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda a: a["g0_alpha"].__setitem__(0, np.nan), "'g0_alpha' contains NaN"),
        (lambda a: a["g0_theta"].__setitem__(0, np.nan), "'g0_theta' contains NaN"),
        (lambda a: a["g0_L"].__setitem__((3, 3), np.nan), "'g0_L' contains NaN"),
        (lambda a: a["y_scale"].__setitem__(0, 0.0), "'y_scale' must be positive"),
        (lambda a: a["g1_L"].__setitem__((0, 5), 1.0), "g1_L is not lower-triangular"),
        (lambda a: a["g1_L"].__setitem__((2, 2), -a["g1_L"][2, 2]), "positive diagonal"),
        (_scale_diag, "factor of group 'y0' does not match"),
        (lambda a: a["g2_alpha"].__setitem__(1, 5.0), "alpha of group 'y2' does not match"),
        (lambda a: a["y_scale"].__setitem__(1, 10 * a["y_scale"][1]), "Ys does not match"),
        (lambda a: a.__setitem__("g0_theta", np.zeros(3)), "g0_theta must be 5"),
        (lambda a: a.__setitem__("X", a["X"][:5]), "X .* and Y .* must be"),
    ],
)
def test_load_validates_every_array(tmp_path, edit, message) -> None:
    path = _tampered(tmp_path, edit)
    with pytest.raises(GPError, match=message):
        GaussianProcess.load(path)


def test_load_refuses_wrong_typed_header_fields(tmp_path) -> None:
    def edit(a: dict) -> None:
        meta = json.loads(str(a["meta"]))
        meta["version"] = "abc"
        a["meta"] = np.array(json.dumps(meta))

    with pytest.raises(GPError, match="format version 'abc'"):
        GaussianProcess.load(_tampered(tmp_path, edit))

    def edit2(a: dict) -> None:
        meta = json.loads(str(a["meta"]))
        meta["config"]["n_restarts"] = "2"
        a["meta"] = np.array(json.dumps(meta))

    with pytest.raises(GPError, match="'n_restarts' must be an integer"):
        GaussianProcess.load(_tampered(tmp_path, edit2))

    def edit3(a: dict) -> None:
        a["meta"] = np.array("[" * 5000 + "]" * 5000)

    with pytest.raises(GPError, match="nested too deeply"):
        GaussianProcess.load(_tampered(tmp_path, edit3))


def test_a_valid_saved_process_loads_bit_identical(tmp_path) -> None:
    X, Y = _data(25)
    gp = GaussianProcess(groups="per_output").fit(X, Y)
    gp.add(X[:3] + 0.01, Y[:3])
    gp.save(tmp_path / "gp.npz")
    back = GaussianProcess.load(tmp_path / "gp.npz")
    Xq = X[:7] + 0.003
    for a, b in zip(
        gp.predict(Xq, return_std=True), back.predict(Xq, return_std=True), strict=True
    ):
        assert np.array_equal(a, b)


# ------------------------------------------------------------------ kernels, one path, posterior


def test_matern_gp_fits_predicts_and_its_loo_matches_refits(tmp_path) -> None:
    from gpdmp.core.kernels import Matern52

    X, Y = _data(30)
    gp = GaussianProcess(kernel=Matern52(), groups="per_output", n_restarts=0).fit(X, Y)
    assert gp.kernel_name == "matern52"
    se = GaussianProcess(groups="per_output", n_restarts=0).fit(X, Y)
    assert gp.log_marginal_likelihood() != pytest.approx(se.log_marginal_likelihood())
    # the fitted state is the Matern posterior: compare with scikit-learn at the same values
    hp = gp.hyperparameters["y0"]
    k = sk_kernels
    kern = k.ConstantKernel(hp.signal_std**2) * k.Matern(np.array(hp.lengthscales), nu=2.5)
    kern = kern + k.WhiteKernel(hp.noise_std**2)
    sk = sk_gp.GaussianProcessRegressor(kern, optimizer=None, normalize_y=True, alpha=0.0)
    sk.fit(X, Y[:, 0])
    Xq = _data(10, seed=4)[0]
    m, s = gp.predict(Xq, return_std=True, noise=True)
    m_sk, s_sk = sk.predict(Xq, return_std=True)
    assert _rel(m[:, 0], m_sk) < 1e-8 and _rel(s[:, 0], s_sk) < 1e-8
    loo = gp.loo()  # (equal to refits: test_matern_loo_equals_explicit_refits)
    assert np.all(np.isfinite(loo.std)) and loo.rmse.shape == (3,)
    # incremental add equals recomputing, and save/load is exact with the kernel's name
    gp.add(Xq[:3], Y[:3])
    m1 = gp.predict(Xq, return_std=True)
    gp.recompute()
    m2 = gp.predict(Xq, return_std=True)
    for a, b in zip(m1, m2, strict=True):
        assert _rel(a, b) < 1e-9
    for suffix in (".npz", ".json"):
        gp.save(tmp_path / f"m{suffix}")
        back = GaussianProcess.load(tmp_path / f"m{suffix}")
        assert back.kernel_name == "matern52"
        np.testing.assert_array_equal(back.predict(Xq), gp.predict(Xq))


def test_matern_loo_equals_explicit_refits() -> None:
    from gpdmp.core.kernels import Matern52

    X, Y = _data(25)
    gp = GaussianProcess(kernel=Matern52(), **RAW, init=HP).fit(X, Y)
    loo = gp.loo()
    for i in (0, 11, 24):
        keep = np.arange(len(X)) != i
        ref = GaussianProcess(kernel=Matern52(), **RAW, init=HP).fit(X[keep], Y[keep])
        np.testing.assert_allclose(loo.mean[i], ref.predict(X[i]), rtol=1e-8, atol=1e-10)
        _, s = ref.predict(X[i], return_std=True, noise=True)
        np.testing.assert_allclose(loo.std[i], s, rtol=1e-8)


def test_matern_likelihood_gradient_matches_finite_differences() -> None:
    from gpdmp.core.kernels import Matern52

    X, Y = _data(20)
    Ys = (Y - Y.mean(0)) / Y.std(0)
    theta = np.log([1.2, 0.1, 0.09, 0.13, 0.06])
    f, g = log_marginal_likelihood_and_gradient(theta, X, Ys, kernel=Matern52())
    h = 1e-6
    for i in range(len(theta)):
        e = np.zeros_like(theta)
        e[i] = h
        fp = log_marginal_likelihood_and_gradient(
            theta + e, X, Ys, gradient=False, kernel=Matern52()
        )[0]
        fm = log_marginal_likelihood_and_gradient(
            theta - e, X, Ys, gradient=False, kernel=Matern52()
        )[0]
        assert g[i] == pytest.approx((fp - fm) / (2 * h), rel=1e-5, abs=1e-6)
    # and the value is the Gaussian log density with the Matern covariance
    k = Matern52(1.2, (0.09, 0.13, 0.06))
    K = k(X) + 0.01 * np.eye(len(X))
    _, logdet = np.linalg.slogdet(K)
    ref = sum(
        -0.5 * y @ np.linalg.solve(K, y) - 0.5 * logdet - 0.5 * len(X) * np.log(2 * np.pi)
        for y in Ys.T
    )
    assert f == pytest.approx(ref, rel=1e-10)


def test_matern_mean_gradient_matches_finite_differences() -> None:
    from gpdmp.core.kernels import Matern52

    X, Y = _data(20)
    gp = GaussianProcess(kernel="matern52", mean="linear", groups="per_output", optimize=False)
    gp.fit(X, Y)
    x = np.array([0.02, -0.03, 0.01])
    G = gp.mean_gradient(x)
    h = 1e-6
    for d in range(3):
        e = np.zeros(3)
        e[d] = h
        fd = (gp.predict(x + e) - gp.predict(x - e)) / (2 * h)
        np.testing.assert_allclose(G[:, d], fd, rtol=1e-5, atol=1e-6 * np.abs(Y).max())
    assert isinstance(gp.kernel, Matern52)


@pytest.mark.parametrize("kernel", ["squared_exponential", "matern52"])
@pytest.mark.parametrize("groups", ["shared", "per_output"])
def test_predict_on_one_query_equals_the_batch(kernel: str, groups: str) -> None:
    X, Y = _data(30)
    gp = GaussianProcess(kernel=kernel, groups=groups, mean="linear", optimize=False).fit(X, Y)
    Xq = np.vstack([_data(6, seed=2)[0], [[3.0, -2.0, 1.0]]])  # the last one far away
    M, S = gp._batch(Xq, False, True, False, False)  # the batch route, forced
    _, Sn = gp._batch(Xq, False, True, False, True)
    for i, x in enumerate(Xq):
        for call in (gp.predict, gp.predict_one):
            m, s = call(x, return_std=True)
            np.testing.assert_allclose(m, M[i], rtol=1e-10, atol=1e-12 * np.abs(Y).max())
            np.testing.assert_allclose(s, S[i], rtol=1e-9, atol=1e-12 * np.abs(Y).max())
        m2, s2 = gp.predict(x[None], return_std=True)
        assert m2.shape == (1, 3) and s2.shape == (1, 3)
        np.testing.assert_array_equal(m2[0], gp.predict(x))
        _, sn = gp.predict(x, return_std=True, noise=True)
        np.testing.assert_allclose(sn, Sn[i], rtol=1e-9)
        assert gp.predict(list(x)).shape == (3,)
    with pytest.raises(GPError, match="Xq contains NaN"):
        gp.predict(np.array([0.0, np.nan, 0.0]))
    single = GaussianProcess(kernel=kernel, optimize=False).fit(X, Y[:, 0])
    m, s = single.predict(X[0], return_std=True)
    assert np.ndim(m) == 0 and np.ndim(s) == 0


def _rederived_covariance(gp: GaussianProcess, A: np.ndarray, B: np.ndarray, name: str):
    """What evaluation.integrated_variance_picks computes today with se_kernel."""
    from scipy.linalg import cho_factor, cho_solve

    X = gp.X_train
    hp = gp.hyperparameters[name]
    ell = np.asarray(hp.lengthscales)
    kxx = se_kernel(X, X, hp.signal_std, ell) + hp.noise_std**2 * np.eye(len(X))
    fac = cho_factor(kxx, lower=True)
    kxa, kxb = se_kernel(X, A, hp.signal_std, ell), se_kernel(X, B, hp.signal_std, ell)
    return se_kernel(A, B, hp.signal_std, ell) - kxa.T @ cho_solve(fac, kxb)


@pytest.mark.parametrize("groups", ["shared", {"a": [0, 2], "b": [1]}])
def test_posterior_covariance_equals_the_rederivation(groups) -> None:
    X, Y = _data(30)
    gp = GaussianProcess(groups=groups, n_restarts=0).fit(X, Y)
    cand, ref = _data(12, seed=5)[0], _data(20, seed=6)[0]
    s_cc = gp.posterior_covariance(cand)
    s_rc = gp.posterior_covariance(ref, cand)
    for name in gp.group_columns:
        assert s_cc[name].shape == (12, 12) and s_rc[name].shape == (20, 12)
        scale = gp.hyperparameters[name].signal_std ** 2
        np.testing.assert_allclose(
            s_cc[name], _rederived_covariance(gp, cand, cand, name), rtol=0, atol=1e-10 * scale
        )
        np.testing.assert_allclose(
            s_rc[name], _rederived_covariance(gp, ref, cand, name), rtol=0, atol=1e-10 * scale
        )
    # in output units it is predict's covariance; its diagonal predict's variance
    _, cov = gp.predict(cand, return_cov=True)
    _, std = gp.predict(cand, return_std=True)
    for name, cols in gp.group_columns.items():
        for j in cols:
            ys2 = gp.output_scales[j] ** 2
            np.testing.assert_allclose(s_cc[name] * ys2, cov[:, :, j], rtol=1e-10, atol=1e-20)
            tol = 1e-10 * gp.hyperparameters[name].signal_std ** 2 * ys2  # cancellation
            np.testing.assert_allclose(np.diag(s_cc[name]) * ys2, std[:, j] ** 2, rtol=0, atol=tol)
    noisy = gp.posterior_covariance(cand, noise=True, groups=[next(iter(gp.group_columns))])
    name = next(iter(noisy))
    sn2 = gp.hyperparameters[name].noise_std ** 2 + gp.jitter[name]
    np.testing.assert_allclose(np.diag(noisy[name]) - np.diag(s_cc[name]), sn2, rtol=1e-10)
    with pytest.raises(GPError, match="only with Xb=None"):
        gp.posterior_covariance(cand, ref, noise=True)
    with pytest.raises(GPError, match="unknown groups"):
        gp.posterior_covariance(cand, groups=["nope"])


def test_greedy_variance_picks_from_the_posterior_covariance_equal_fantasized_adds() -> None:
    """The replacement of Skill.suggest_targets' copy-and-add loop gives the same picks."""
    import copy

    X, Y = _data(25)
    gp = GaussianProcess(groups={"a": [0], "b": [1, 2]}, n_restarts=0).fit(X, Y)
    cand = _data(40, seed=9)[0]
    rep = np.array([0, 1])
    prior = np.array([gp.hyperparameters[n].signal_std ** 2 for n in ("a", "b")])
    prior = prior * gp.output_scales[rep] ** 2
    # today: a copy of the process, predict, add the predicted mean, repeat
    work = copy.deepcopy(gp)
    old: list[int] = []
    for _ in range(5):
        mean, std = work.predict(cand, return_std=True)
        score = np.mean(std[:, rep] ** 2 / prior, axis=1)
        score[old] = -np.inf
        old.append(int(np.argmax(score)))
        work.add(cand[old[-1]], mean[old[-1]])
    # with the posterior covariance: rank-one downdates of the candidates' variances
    names = ["a", "b"]
    _, std = gp.predict(cand, return_std=True)
    var = std[:, rep] ** 2 / prior
    unit = gp.output_scales[rep] ** 2 / prior
    noise = gp.noise_variances
    for n in names:
        assert noise[n] == pytest.approx(gp.hyperparameters[n].noise_std ** 2 + gp.jitter[n])
    us: dict[str, list[np.ndarray]] = {n: [] for n in names}
    new: list[int] = []
    for _ in range(5):
        score = var.mean(axis=1)
        score[new] = -np.inf
        i = int(np.argmax(score))
        new.append(i)
        col = gp.posterior_covariance(cand, cand[i], groups=names)
        for j, n in enumerate(names):
            c = col[n][:, 0] - sum(u * u[i] for u in us[n])
            u = c / np.sqrt(max(c[i], 0.0) + noise[n])
            us[n].append(u)
            var[:, j] -= u * u * unit[j]
    assert new == old


def test_kernel_name_is_saved_only_when_not_the_default(tmp_path) -> None:
    X, Y = _data(15)
    GaussianProcess(optimize=False).fit(X, Y).save(tmp_path / "se.json")
    GaussianProcess(kernel="matern52", optimize=False).fit(X, Y).save(tmp_path / "m.json")
    assert "kernel" not in json.loads((tmp_path / "se.json").read_text())["config"]
    assert json.loads((tmp_path / "m.json").read_text())["config"]["kernel"] == "matern52"
    assert GaussianProcess.load(tmp_path / "se.json").kernel_name == "squared_exponential"
    doc = json.loads((tmp_path / "m.json").read_text())
    doc["config"]["kernel"] = "cubic"
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(GPError, match="unknown kernel 'cubic'"):
        GaussianProcess.load(tmp_path / "bad.json")
    # a Matern file's factor does not match the squared exponential: refused if relabelled
    del doc["config"]["kernel"]
    (tmp_path / "relabelled.json").write_text(json.dumps(doc))
    with pytest.raises(GPError, match="does not match"):
        GaussianProcess.load(tmp_path / "relabelled.json")


def test_settings_and_keywords_configure_the_same_process() -> None:
    from gpdmp.core.gp import GPSettings

    X, Y = _data(15)
    a = GaussianProcess(GPSettings(mean="zero", groups="per_output"), optimize=False).fit(X, Y)
    b = GaussianProcess(mean="zero", groups="per_output", optimize=False).fit(X, Y)
    np.testing.assert_array_equal(a.predict(X), b.predict(X))
    assert a.settings == b.settings
    with pytest.raises(TypeError, match="unexpected keyword arguments \\['nosuch'\\]"):
        GaussianProcess(nosuch=1)
    with pytest.raises(GPError, match="stationary ARD kernel"):
        GaussianProcess(kernel=object())
