"""Tests of the sparse Gaussian process and the automatic exact/sparse choice."""

from __future__ import annotations

import json
import tracemalloc

import numpy as np
import pytest

from gpdmp.core.gp import GaussianProcess, Hyperparameters, kernel_memory_bytes
from gpdmp.core.gp_sparse import (
    EXACT_MAX_N,
    SparseGaussianProcess,
    choose_gp_kind,
    gp_from_npz_arrays,
    load_gp,
    make_gp,
    sparse_memory_bytes,
)
from gpdmp.errors import GPError, SkillError

GROUPS = {"goal": [0, 1], "weights": [2, 3, 4], "duration": [5]}
HP = {
    "goal": Hyperparameters(1.0, 0.05, (0.12, 0.12, 0.08)),
    "weights": Hyperparameters(1.2, 0.05, (0.10, 0.15, 0.10)),
    "duration": Hyperparameters(0.8, 0.1, (0.2, 0.2, 0.2)),
}


def data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Targets (metres) in a 30 x 30 x 10 cm box and 6 smooth outputs of them."""
    rng = np.random.default_rng(seed)
    X = rng.uniform([0.1, -0.15, 0.0], [0.4, 0.15, 0.1], size=(n, 3))
    c = X - [0.25, 0.0, 0.05]
    Y = np.column_stack(
        [
            0.6 * np.sin(6 * c[:, 0]) + c[:, 2],
            0.4 * np.cos(5 * c[:, 1] + 3 * c[:, 2]),
            50 * np.sin(4 * c[:, 0] + 4 * c[:, 1]),
            20 * c[:, 0] * c[:, 1] * 30,
            100 + 80 * np.cos(7 * c[:, 2]) * np.sin(3 * c[:, 0]),
            1.2 + 2 * np.linalg.norm(c, axis=1),
        ]
    )
    Y += 0.005 * Y.std(axis=0) * rng.standard_normal(Y.shape)
    return X, Y


def fixed(kind: str, **kw):
    opts = dict(groups=GROUPS, mean="linear", optimize=False, init=HP)
    if kind == "exact":
        return GaussianProcess(**opts)
    return SparseGaussianProcess(**opts, **kw)


@pytest.fixture(scope="module")
def train() -> tuple[np.ndarray, np.ndarray]:
    return data(400)


@pytest.fixture(scope="module")
def sparse(train) -> SparseGaussianProcess:
    return fixed("sparse", n_inducing=120).fit(*train)


# ----------------------------------------------------------------------------- accuracy
def test_all_points_inducing_equals_exact(train) -> None:
    X, Y = train
    ex = fixed("exact").fit(X, Y)
    sp = fixed("sparse", n_inducing=len(X)).fit(X, Y)
    assert sp.n_inducing_points == len(X)
    Xq, _ = data(50, seed=5)
    m1, s1 = ex.predict(Xq, return_std=True)
    m2, s2 = sp.predict(Xq, return_std=True)
    np.testing.assert_allclose(m2, m1, rtol=0, atol=1e-5 * np.abs(Y).max())
    np.testing.assert_allclose(s2, s1, rtol=1e-3, atol=1e-6 * Y.std(axis=0).max())
    # leave-one-out of the sparse model = the exact closed form when Z = X
    lo1, lo2 = ex.loo(), sp.loo()
    np.testing.assert_allclose(lo2.mean, lo1.mean, rtol=0, atol=1e-4 * np.abs(Y).max())
    np.testing.assert_allclose(lo2.std, lo1.std, rtol=1e-3)
    # Titsias's bound is tight when Z = X (to the jitter) ...
    assert abs(sp.log_marginal_likelihood() - ex.log_marginal_likelihood()) < 1e-3 * abs(
        ex.log_marginal_likelihood()
    )


def test_few_inducing_points_close_to_exact_and_bound_below(train, sparse) -> None:
    X, Y = train
    ex = fixed("exact").fit(X, Y)
    Xq, Yq = data(300, seed=7)
    m1, s1 = ex.predict(Xq, return_std=True)
    m2, s2 = sparse.predict(Xq, return_std=True)
    scale = Y.std(axis=0)
    # mean within 2 % of each output's spread of the exact GP's, held-out error within 10 %
    assert np.max(np.abs(m2 - m1) / scale) < 0.02
    e1 = np.sqrt(np.mean((m1 - Yq) ** 2, axis=0)) / scale
    e2 = np.sqrt(np.mean((m2 - Yq) ** 2, axis=0)) / scale
    assert np.all(e2 <= 1.10 * e1 + 1e-3)
    # the sparse model is not more confident than the exact one (to 1 %), nor much less
    assert np.all(s2 >= 0.99 * s1) and np.median(s2 / s1) < 1.2
    # ... and the collapsed bound lies below the exact log marginal likelihood
    assert sparse.log_marginal_likelihood() < ex.log_marginal_likelihood()


def test_std_positive_finite_and_larger_far_from_data(sparse, train) -> None:
    X, _ = train
    _, near = sparse.predict(X[:20], return_std=True)
    far_q = X[:20] + np.array([1.0, 1.0, 1.0])
    _, far = sparse.predict(far_q, return_std=True)
    assert np.all(np.isfinite(near)) and np.all(near > 0)
    assert np.all(far > 5 * near)
    # far away the deviation is the prior's: sf times each output's scale
    prior = np.array([HP[g].signal_std for g in ("goal",) * 2 + ("weights",) * 3 + ("duration",)])
    np.testing.assert_allclose(far, np.tile(prior * sparse._pre.y_scale, (20, 1)), rtol=1e-6)


def test_predict_one_matches_batch(sparse, train) -> None:
    X, _ = train
    for x in (X[3], X[3] + 0.01, X[3] + 0.5):
        m1, s1 = sparse.predict_one(x, return_std=True)
        m2, s2 = sparse.predict(x, return_std=True)
        np.testing.assert_allclose(m1, m2, rtol=1e-10, atol=1e-10 * np.abs(m2).max())
        np.testing.assert_allclose(s1, s2, rtol=1e-4, atol=1e-6 * s2.max())
        np.testing.assert_array_equal(sparse.predict_one(x), m1)


def test_single_output_and_covariance(train) -> None:
    X, Y = train
    sp = SparseGaussianProcess(n_inducing=60, subset_size=150, n_restarts=0).fit(X, Y[:, 0])
    mean, std = sp.predict(X[:5], return_std=True)
    assert mean.shape == (5,) and std.shape == (5,)
    _, cov = sp.predict(X[:5], return_cov=True)
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), std, rtol=1e-6)
    assert np.ndim(sp.predict_one(X[0])) == 0


# ----------------------------------------------------------------------------- fit
def test_optimized_hyperparameters_from_subset(train) -> None:
    X, Y = train
    sp = SparseGaussianProcess(
        groups=GROUPS, mean="linear", n_restarts=0, n_inducing=100, subset_size=150
    ).fit(X, Y)
    sub_exact = GaussianProcess(groups=GROUPS, mean="linear", n_restarts=0)
    idx = np.sort(np.random.default_rng(0).choice(len(X), 150, replace=False))
    sub_exact.fit(X[idx], Y[idx])
    for name, hp in sub_exact.hyperparameters.items():
        got = sp.hyperparameters[name]
        np.testing.assert_allclose(
            [got.signal_std, got.noise_std, *got.lengthscales],
            [hp.signal_std, hp.noise_std, *hp.lengthscales],
            rtol=1e-12,
        )
    assert sp.n_iter == sub_exact.n_iter > 0
    Xq, Yq = data(200, seed=3)
    err = np.sqrt(np.mean((sp.predict(Xq) - Yq) ** 2, axis=0)) / Y.std(axis=0)
    assert np.all(err < 0.05)


def test_add_equals_recompute(train) -> None:
    X, Y = train
    sp = fixed("sparse", n_inducing=80).fit(X[:300], Y[:300])
    sp.add(X[300:350], Y[300:350])
    sp.add(X[350], Y[350])
    sp.add(X[351:], Y[351:])
    assert sp.n_train == len(X)
    Xq, _ = data(40, seed=9)
    m1, s1 = sp.predict(Xq, return_std=True)
    P = [g.P.copy() for g in sp._groups]
    sp.recompute()
    m2, s2 = sp.predict(Xq, return_std=True)
    np.testing.assert_allclose(m1, m2, rtol=1e-9, atol=1e-9 * np.abs(m2).max())
    np.testing.assert_allclose(s1, s2, rtol=1e-7)
    for a, g in zip(P, sp._groups, strict=True):
        np.testing.assert_allclose(a, g.P, rtol=1e-10, atol=1e-10 * np.abs(g.P).max())
    # refit re-estimates everything on all the data
    sp2 = SparseGaussianProcess(
        groups=GROUPS, mean="linear", n_restarts=0, n_inducing=80, subset_size=100
    ).fit(X[:300], Y[:300])
    sp2.add(X[300:], Y[300:])
    sp2.refit()
    assert sp2.n_train == len(X) and np.all(np.isfinite(sp2.predict(Xq)))


# ----------------------------------------------------------------------------- persistence
def test_save_load_round_trip_exact(tmp_path, sparse, train) -> None:
    X, Y = train
    Xq, _ = data(30, seed=11)
    path = sparse.save(tmp_path / "sp.npz")
    for back in (SparseGaussianProcess.load(path), load_gp(path)):
        assert isinstance(back, SparseGaussianProcess)
        for a, b in zip(
            back.predict(Xq, return_std=True), sparse.predict(Xq, return_std=True), strict=True
        ):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(back.predict_one(Xq[0]), sparse.predict_one(Xq[0]))
        assert back.hyperparameters == sparse.hyperparameters
        np.testing.assert_array_equal(back.inducing_points, sparse.inducing_points)
    # after add as well (the stored statistics are used, checked against the data)
    sp = fixed("sparse", n_inducing=50).fit(X[:200], Y[:200]).add(X[200:260], Y[200:260])
    back = SparseGaussianProcess.load(sp.save(tmp_path / "added.npz"))
    np.testing.assert_array_equal(back.predict(Xq), sp.predict(Xq))
    # the exact GP still loads through the dispatcher
    ex = fixed("exact").fit(X[:50], Y[:50])
    assert isinstance(load_gp(ex.save(tmp_path / "ex.npz")), GaussianProcess)
    assert isinstance(gp_from_npz_arrays(ex.npz_arrays(), "x"), GaussianProcess)
    with np.load(path, allow_pickle=False) as f:
        assert all(f[k].dtype != object for k in f.files)


def _edited(tmp_path, sp, name, change) -> str:
    arrays = dict(sp.npz_arrays())
    change(arrays)
    p = tmp_path / f"{name}.npz"
    np.savez(p, **arrays)
    return str(p)


def test_damaged_files_are_refused(tmp_path, sparse) -> None:
    def bump(key, i=0):
        def f(a):
            v = a[key].copy()
            v.flat[i] += 1e-3 * (abs(v.flat[i]) + 1)
            a[key] = v

        return f

    def nan(key):
        def f(a):
            v = a[key].astype(float)
            v.flat[0] = np.nan
            a[key] = v

        return f

    def meta(edit):
        def f(a):
            m = json.loads(str(a["meta"]))
            edit(m)
            a["meta"] = np.array(json.dumps(m))

        return f

    cases = {
        "P": (bump("g1_P", 5), "does not match"),
        "b": (bump("g0_b"), "does not match"),
        "Y": (bump("Y", 7), "does not match"),
        "nan": (nan("Z"), "NaN"),
        "scale": (lambda a: a.__setitem__("y_scale", -a["y_scale"]), "positive"),
        "Z": (lambda a: a.__setitem__("Z", a["Z"][:, :2]), "Z has shape"),
        "version": (meta(lambda m: m.__setitem__("version", 2)), "version"),
        "missing": (lambda a: a.pop("g2_theta"), "incomplete"),
        "jitter": (meta(lambda m: m.__setitem__("jitter", [-1, 1, 1])), "jitter"),
    }
    for name, (change, msg) in cases.items():
        with pytest.raises(GPError, match=msg):
            SparseGaussianProcess.load(_edited(tmp_path, sparse, name, change))
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(GPError):
        load_gp(tmp_path / "junk.npz")
    with pytest.raises(GPError, match=r"\.npz"):
        sparse.save(tmp_path / "sp.json")


# ----------------------------------------------------------------------------- bad input
def test_bad_inputs_raise_gperror(train, sparse) -> None:
    X, Y = train
    bad = X.copy()
    bad[3, 1] = np.nan
    with pytest.raises(GPError, match="NaN"):
        SparseGaussianProcess().fit(bad, Y)
    with pytest.raises(GPError, match="magnitude"):
        SparseGaussianProcess().fit(X, Y * 1e200)
    with pytest.raises(GPError, match="rows"):
        SparseGaussianProcess().fit(X, Y[:-1])
    with pytest.raises(GPError, match="at least 2"):
        SparseGaussianProcess().fit(X[:1], Y[:1])
    for kw in ({"n_inducing": 0}, {"subset_size": 1}, {"n_inducing": 2.5}, {"mean": "cubic"}):
        with pytest.raises(GPError):
            SparseGaussianProcess(**kw)
    with pytest.raises(GPError, match="not fitted"):
        SparseGaussianProcess().predict(X[:2])
    with pytest.raises(GPError, match="NaN"):
        sparse.predict_one(np.array([0.2, np.nan, 0.0]))
    with pytest.raises(GPError, match="shape"):
        sparse.predict_one(X[:2])
    with pytest.raises(GPError, match="input dimensions"):
        sparse.predict(X[:, :2])
    with pytest.raises(GPError, match="outputs"):
        sparse.add(X[:2], Y[:2, :3])
    with pytest.raises(GPError, match="not both"):
        sparse.predict(X[:2], return_std=True, return_cov=True)


# ----------------------------------------------------------------------------- selection
def test_automatic_choice_threshold() -> None:
    assert EXACT_MAX_N == 3000
    assert choose_gp_kind(EXACT_MAX_N) == "exact"
    assert choose_gp_kind(EXACT_MAX_N + 1) == "sparse"
    assert choose_gp_kind(10, "sparse") == "sparse"
    assert choose_gp_kind(10**6, "exact") == "exact"
    assert choose_gp_kind(100, threshold=99) == "sparse"
    with pytest.raises(GPError, match="kind"):
        choose_gp_kind(10, "approximate")
    with pytest.raises(GPError, match="threshold"):
        choose_gp_kind(10, threshold=1)
    ex = make_gp(EXACT_MAX_N, n_inducing=10, mean="linear")
    assert type(ex) is GaussianProcess and ex.mean == "linear"
    sp = make_gp(EXACT_MAX_N + 1, n_inducing=10, mean="linear")
    assert isinstance(sp, SparseGaussianProcess) and sp.n_inducing == 10


def test_skill_uses_the_chosen_gp(tmp_path) -> None:
    from gpdmp.core.dmp import DMP
    from gpdmp.learning.skill import Skill

    rng = np.random.default_rng(0)
    q = rng.uniform([0.1, -0.1, 0.0], [0.25, 0.1, 0.1], size=(40, 3))
    t = np.linspace(0, 1, 60)[:, None]
    dmps = []
    for x in q:
        goal = np.array([1.0 + x[0], -0.3 + x[1], 0.1 + x[2], -1.5 + x[0] * x[1]])
        path = goal * (10 * t**3 - 15 * t**4 + 6 * t**5)
        dmps.append(DMP.fit(path, 1.0 / 60, 8))
    opts = {"n_restarts": 0, "n_inducing": 25, "subset_size": 20}
    auto = Skill.from_dmps(q, dmps, gp_options=opts)
    assert type(auto.gp) is GaussianProcess and auto.settings["gp"] == "exact"
    sk = Skill.from_dmps(q, dmps, gp_options=opts, gp="sparse")
    assert isinstance(sk.gp, SparseGaussianProcess) and sk.settings["gp"] == "sparse"
    assert sk.gp.n_inducing_points == 25
    res = sk.query(q[3])
    np.testing.assert_allclose(res.goal, auto.query(q[3]).goal, atol=0.02)
    back = Skill.load(sk.save(tmp_path / "skill"))
    assert isinstance(back.gp, SparseGaussianProcess)
    np.testing.assert_array_equal(back.query(q[3]).goal, res.goal)
    with pytest.raises(SkillError, match="kind"):
        Skill.from_dmps(q, dmps, gp="approximate")


# ----------------------------------------------------------------------------- memory
def test_memory_limit_refuses_before_fitting(monkeypatch, train) -> None:
    import gpdmp.core.gp as gpmod

    X, Y = train
    need = sparse_memory_bytes(10**6, 3, 6, 5000, 3)
    assert need > 2**28
    monkeypatch.setattr(gpmod, "MEMORY_LIMIT_BYTES", need - 1)
    big_X = np.repeat(X, 2500, axis=0)[: 10**6]
    with pytest.raises(GPError, match="GiB"):
        SparseGaussianProcess(groups=GROUPS, n_inducing=5000).fit(big_X, Y[np.arange(10**6) % 400])


def test_memory_is_linear_in_n() -> None:
    est = [sparse_memory_bytes(n, 3, 105, 500, 6) for n in (10**4, 2 * 10**4, 3 * 10**4)]
    assert est[1] - est[0] == est[2] - est[1] > 0  # O(n) for fixed m
    assert (
        sparse_memory_bytes(10**5, 3, 105, 500, 6) < kernel_memory_bytes(10**5, 3, 6, False) / 100
    )
    assert sparse_memory_bytes(10**4, 3, 105, 1000, 6) > sparse_memory_bytes(10**4, 3, 105, 500, 6)
    peaks = []
    for n in (4000, 16000):
        X, Y = data(n, seed=2)
        tracemalloc.start()
        sp = fixed("sparse", n_inducing=60).fit(X, Y)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        assert peaks[-1] < 2 * sp.memory_bytes()
    assert peaks[1] < 6 * peaks[0]  # 4x the data: not 16x


# ----------------------------------------------------------------------------- kernels
def test_matern_sparse_with_every_input_inducing_equals_the_exact_matern(tmp_path) -> None:
    from gpdmp.core.kernels import Matern52

    X, Y = data(120)
    opts = dict(groups=GROUPS, mean="linear", optimize=False, init=HP, kernel=Matern52())
    ex = GaussianProcess(**opts).fit(X, Y)
    sp = SparseGaussianProcess(**opts, n_inducing=len(X)).fit(X, Y)
    assert sp.kernel_name == "matern52"
    Xq, _ = data(30, seed=5)
    m1, s1 = ex.predict(Xq, return_std=True)
    m2, s2 = sp.predict(Xq, return_std=True)
    np.testing.assert_allclose(m2, m1, rtol=0, atol=1e-5 * np.abs(Y).max())
    np.testing.assert_allclose(s2, s1, rtol=1e-3, atol=1e-6 * Y.std(axis=0).max())
    # and differs from the squared exponential at the same hyperparameters
    se = fixed("sparse", n_inducing=len(X)).fit(X, Y)
    assert np.max(np.abs(se.predict(Xq) - m2)) > 1e-4 * np.abs(Y).max()
    for x in Xq[:5]:  # the single-query path takes the kernel too
        a, b = sp.predict_one(x, return_std=True)
        np.testing.assert_allclose(a, sp.predict(x), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(b, sp.predict(x, return_std=True)[1], rtol=1e-8)
    sp.add(Xq[:4], Y[:4])
    sp.save(tmp_path / "m.npz")
    back = load_gp(tmp_path / "m.npz")
    assert isinstance(back, SparseGaussianProcess) and back.kernel_name == "matern52"
    np.testing.assert_array_equal(back.predict(Xq), sp.predict(Xq))
    meta = json.loads(str(np.load(tmp_path / "m.npz")["meta"]))
    assert meta["config"]["kernel"] == "matern52"
    se.save(tmp_path / "se.npz")
    assert "kernel" not in json.loads(str(np.load(tmp_path / "se.npz")["meta"]))["config"]


def test_sparse_posterior_covariance_is_its_predictive_covariance(sparse, train) -> None:
    Xq, _ = data(15, seed=8)
    S = sparse.posterior_covariance(Xq)
    _, cov = sparse.predict(Xq, return_cov=True)
    for name, cols in sparse.group_columns.items():
        for j in cols:
            ys2 = sparse.output_scales[j] ** 2
            np.testing.assert_allclose(S[name] * ys2, cov[:, :, j], rtol=1e-9, atol=1e-12 * ys2)
    cross = sparse.posterior_covariance(Xq[:4], Xq[4:])
    for name in S:
        np.testing.assert_allclose(cross[name], S[name][:4, 4:], rtol=1e-9, atol=1e-12)
    noisy = sparse.posterior_covariance(Xq, noise=True, groups=["goal"])
    np.testing.assert_allclose(
        np.diag(noisy["goal"]) - np.diag(S["goal"]), sparse.noise_variances["goal"], rtol=1e-9
    )
