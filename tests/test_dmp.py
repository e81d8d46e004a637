"""Tests of the DMP engine on the reference demonstration of the notes.

4 joints, 240 samples at 120 Hz, minimum-jerk curve plus a bump
(the formulation notes of the project), 25 basis functions.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

import gpdmp
from gpdmp import DMP, DMPError, DMPRunner, DMPState
from gpdmp.core.dmp import INTEGRATORS

DT = 1.0 / 120.0
Y0 = np.array([0.1, -0.3, 0.2, -0.5])
G = np.array([0.8, -0.9, 0.5, -1.4])
BUMP = np.array([1.0, -1.0, 0.5, 0.8])


def reference_demo(y0: np.ndarray = Y0, g: np.ndarray = G, n: int = 240) -> np.ndarray:
    t = np.arange(n) * DT
    s = (t / t[-1])[:, None]
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    bump = 0.15 * np.sin(np.pi * s) * np.exp(-(((s - 0.5) / 0.2) ** 2)) * BUMP
    return y0 + (g - y0) * mj + bump


def rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


@pytest.fixture(scope="module")
def demo() -> np.ndarray:
    return reference_demo()


@pytest.fixture(scope="module")
def dmp_rk4(demo: np.ndarray) -> DMP:
    return DMP.fit(demo, DT, n_basis=25)


@pytest.fixture(scope="module")
def dmp_euler(demo: np.ndarray) -> DMP:
    return DMP.fit(demo, DT, n_basis=25, integrator="euler")


# ------------------------------------------------------------------ reproduction


def test_fit_keeps_start_goal_duration_weights(demo: np.ndarray, dmp_rk4: DMP) -> None:
    np.testing.assert_array_equal(dmp_rk4.y0, demo[0])
    np.testing.assert_array_equal(dmp_rk4.goal, demo[-1])
    assert dmp_rk4.duration == pytest.approx(239 / 120, rel=1e-15)
    assert dmp_rk4.weights.shape == (25, 4)
    assert dmp_rk4.n_basis == 25 and dmp_rk4.n_dims == 4


def test_accurate_reproduction_rms_below_1e4(demo: np.ndarray, dmp_rk4: DMP) -> None:
    for integrator in ("rk4", "exact"):
        y = dmp_rk4.rollout(DT, integrator=integrator)
        assert y.shape == demo.shape
        assert rms(y, demo) <= 1e-4, integrator
    # measured 8.7e-6 rad; the bound above is the specification's, keep a tighter guard too
    assert rms(dmp_rk4.rollout(DT), demo) <= 3e-5


def test_euler_reproduction_rms_below_1e3_at_120hz(demo: np.ndarray, dmp_euler: DMP) -> None:
    y = dmp_euler.rollout(DT)  # default integrator of an Euler fit is Euler
    assert dmp_euler.integrator == "euler"
    assert rms(y, demo) <= 1e-3
    assert rms(y, demo) <= 3e-5  # measured 7.6e-6 rad
    # The same weights played by an integrator they were not fitted for are off
    # by the Euler error (~3e-3 rad): the consistency is what buys the accuracy.
    assert rms(dmp_euler.rollout(DT, integrator="rk4"), demo) > 1e-3


def test_naive_euler_on_continuous_weights_is_worse(demo: np.ndarray, dmp_rk4: DMP) -> None:
    # Guards that the Euler test above is not vacuous.
    assert rms(dmp_rk4.rollout(DT, integrator="euler"), demo) > 1e-3


def test_euler_rollout_is_the_papers_recursion(dmp_euler: DMP) -> None:
    # eqs. 14-16 with an explicit dt, evaluated in order, forcing at the old phase
    d = dmp_euler
    tau, az, bz, ax = d.duration, d.alpha_z, d.beta_z, d.alpha_x
    x, y, z = 1.0, d.y0.copy(), np.zeros(4)
    out = [y.copy()]
    for _ in range(239):
        f = d.forcing(x)[0]
        x_new = x + (-ax * x) / tau * DT
        z = z + (az * (bz * (d.goal - y) - z) + f) / tau * DT
        y = y + z / tau * DT
        x = x_new
        out.append(y.copy())
    np.testing.assert_allclose(d.rollout(DT), np.array(out), rtol=0, atol=1e-12)


def test_zero_forcing_matches_closed_form() -> None:
    # Without forcing, eqs. 10-11 are a critically damped spring:
    # y(t) = g + (y0 - g)(1 + w t) exp(-w t), w = alpha_z / (2 tau).
    d = DMP(y0=[0.3, -0.2], goal=[1.0, 0.4], duration=1.5, weights=np.zeros((10, 2)))
    t = np.arange(0, 181) * DT
    w = d.alpha_z / (2 * d.duration)
    expected = d.goal + (d.y0 - d.goal) * ((1 + w * t) * np.exp(-w * t))[:, None]
    np.testing.assert_allclose(d.rollout(DT, integrator="exact"), expected, atol=1e-12)
    np.testing.assert_allclose(d.rollout(DT / 10, integrator="rk4")[::10], expected, atol=1e-9)


def test_many_basis_functions_long_rollout_stays_finite(demo: np.ndarray) -> None:
    # with 200 narrow basis functions every psi underflows far below x = 0.01
    d = DMP.fit(demo, DT, n_basis=200)
    tr = d.trajectory(DT, t_end=4 * d.duration)
    assert np.all(np.isfinite(tr.y)) and np.abs(tr.y[-1] - d.goal).max() < 1e-6
    runner = d.runner(DT)
    tr2 = runner.run(len(tr.t) - 1)
    np.testing.assert_allclose(tr2.y, tr.y, atol=1e-9)


def test_trajectory_derivatives_are_consistent(dmp_rk4: DMP) -> None:
    dt = 1 / 1200
    tr = dmp_rk4.trajectory(dt)
    np.testing.assert_allclose(np.gradient(tr.y, dt, axis=0)[1:-1], tr.yd[1:-1], atol=2e-5)
    np.testing.assert_allclose(np.gradient(tr.yd, dt, axis=0)[1:-1], tr.ydd[1:-1], atol=2e-3)
    assert tr.t[-1] == pytest.approx(dmp_rk4.duration, abs=dt)
    assert tr.x[0] == 1.0 and tr.x[-1] == pytest.approx(0.01, rel=1e-3)


# ------------------------------------------------------------------ goals


@pytest.mark.parametrize("which", ["rk4", "euler"])
@pytest.mark.parametrize("goal_kind", ["learned", "inside", "plus_0.2", "minus_0.5"])
def test_rollout_ends_at_goal_and_converges(
    demo: np.ndarray, dmp_rk4: DMP, dmp_euler: DMP, which: str, goal_kind: str
) -> None:
    d = dmp_rk4 if which == "rk4" else dmp_euler
    goal = {
        "learned": G,
        "inside": demo[120],  # inside the demonstrated range on every joint
        "plus_0.2": G + 0.2,
        "minus_0.5": G - 0.5,
    }[goal_kind]
    tr = d.trajectory(DT, goal=goal, t_end=3 * d.duration)
    err = np.abs(tr.y - goal).max(axis=1)
    k_end = round(d.duration / DT)
    assert err[k_end] <= 1e-3
    assert err[k_end:].max() <= 1e-3  # stays close after the end
    assert err[-1] <= 1e-5  # and converges
    assert np.all(np.abs(tr.yd[-1]) < 1e-4)


def _goal_change_run(d: DMP, goal_filter: str, change: bool, alpha_g: float = 10.0):
    runner = d.runner(DT, goal_filter=goal_filter, alpha_g=alpha_g)
    n = round(1.5 * d.duration / DT)
    ys, accs = [runner.y.copy()], [runner.ydd]
    for k in range(1, n + 1):
        if change and k == 120:
            runner.set_goal(d.goal + 0.2)
        runner.step()
        ys.append(runner.y.copy())
        accs.append(runner.ydd)
    return np.array(ys), np.array(accs)


@pytest.mark.parametrize("which", ["rk4", "euler"])
@pytest.mark.parametrize(("goal_filter", "alpha_g"), [("first", 10.0), ("second", 20.0)])
def test_goal_change_keeps_acceleration_continuous(
    dmp_rk4: DMP, dmp_euler: DMP, which: str, goal_filter: str, alpha_g: float
) -> None:
    d = dmp_rk4 if which == "rk4" else dmp_euler
    _, acc0 = _goal_change_run(d, goal_filter, change=False, alpha_g=alpha_g)
    ys, acc = _goal_change_run(d, goal_filter, change=True, alpha_g=alpha_g)
    jump0 = np.abs(np.diff(acc0, axis=0)).max()
    ratio = np.abs(np.diff(acc, axis=0)).max() / jump0
    assert ratio <= 3.0  # measured 1.6-1.8 (first order), 1.0-1.1 (second order)
    assert np.abs(ys[-1] - (d.goal + 0.2)).max() <= 1e-3


def test_instant_goal_switch_jumps(dmp_rk4: DMP) -> None:
    # Without the filter the acceleration jumps (~35x): the filter test can fail.
    _, acc0 = _goal_change_run(dmp_rk4, "none", change=False)
    _, acc = _goal_change_run(dmp_rk4, "none", change=True)
    assert np.abs(np.diff(acc, axis=0)).max() / np.abs(np.diff(acc0, axis=0)).max() > 10


def test_weights_vary_smoothly_with_goal() -> None:
    # Weights are linear in the demonstration: the weights of a demo halfway
    # between two goals are the average, whatever g - y0 is (also g close to y0).
    for g_a, g_b in [(G, G + 0.4), (Y0 - 0.01, Y0 + 0.01)]:
        da, db = DMP.fit(reference_demo(g=g_a), DT), DMP.fit(reference_demo(g=g_b), DT)
        mid_demo = reference_demo(g=(g_a + g_b) / 2)
        dm = DMP.fit(mid_demo, DT)
        np.testing.assert_allclose(dm.weights, (da.weights + db.weights) / 2, atol=1e-9)
        # a DMP built directly from interpolated parameters plays the midway demo
        built = DMP(
            y0=Y0,
            goal=(da.goal + db.goal) / 2,
            duration=da.duration,
            weights=(da.weights + db.weights) / 2,
        )
        assert rms(built.rollout(DT), mid_demo) <= 1e-4
    # g == y0 (pure bump): nothing blows up
    d0 = DMP.fit(reference_demo(g=Y0), DT)
    assert np.abs(d0.weights).max() < 1e3
    assert rms(d0.rollout(DT), reference_demo(g=Y0)) <= 1e-4


# ------------------------------------------------------------------ temporal scaling


@pytest.mark.parametrize("integrator", ["rk4", "exact"])
def test_temporal_scaling(dmp_rk4: DMP, integrator: str) -> None:
    base = dmp_rk4.rollout(DT, integrator=integrator)
    slow = dmp_rk4.rollout(DT, duration=2 * dmp_rk4.duration, integrator=integrator)
    assert slow.shape == (479, 4)
    assert np.abs(slow[::2] - base).max() <= 1e-3
    # measured 9e-9 (rk4), 1e-5 (exact: forcing taken linear over each step)
    assert np.abs(slow[::2] - base).max() <= (1e-6 if integrator == "rk4" else 3e-5)
    fast = dmp_rk4.rollout(DT / 2, duration=dmp_rk4.duration / 2, integrator=integrator)
    assert np.abs(fast - base).max() <= 1e-9  # same dt / tau: same numbers


def test_rollout_at_other_rates(demo: np.ndarray, dmp_rk4: DMP) -> None:
    y = dmp_rk4.rollout(DT / 4)
    assert np.abs(y[::4] - demo).max() <= 1e-4
    y = dmp_rk4.rollout(DT * 2)
    assert np.abs(y[:120] - demo[::2]).max() <= 1e-3


# ------------------------------------------------------------------ step by step


@pytest.mark.parametrize("integrator", sorted(INTEGRATORS))
def test_runner_matches_vectorized_rollout(dmp_rk4: DMP, integrator: str) -> None:
    goal = G + np.array([0.1, -0.2, 0.05, 0.3])
    ref = dmp_rk4.trajectory(DT, goal=goal, integrator=integrator, t_end=2.5)
    runner = dmp_rk4.runner(DT, goal=goal, integrator=integrator)
    tr = runner.run(len(ref.t) - 1)
    np.testing.assert_allclose(tr.y, ref.y, atol=1e-10)
    np.testing.assert_allclose(tr.yd, ref.yd, atol=1e-9)
    np.testing.assert_allclose(tr.ydd, ref.ydd, atol=1e-8)
    np.testing.assert_allclose(tr.x, ref.x, rtol=1e-12)


@pytest.mark.parametrize("integrator", sorted(INTEGRATORS))
def test_first_rollout_after_fit_reuses_fit_features_bit_identically(
    demo: np.ndarray, integrator: str
) -> None:
    from gpdmp.core import dmp as dmp_module

    cache = dmp_module._rollout_features_cached
    dmp_module._fit_operator.cache_clear()
    cache.cache_clear()
    d = DMP.fit(demo, DT, integrator=integrator)
    assert len(cache._data) == 1  # the fit handed its features on
    seeded = d.trajectory(DT)
    assert len(cache._data) == 1  # and the rollout used them
    cache.cache_clear()
    fresh = d.trajectory(DT)
    for name in ("y", "yd", "ydd", "x"):
        np.testing.assert_array_equal(getattr(seeded, name), getattr(fresh, name))


def test_runner_state_snapshot_resumes_exactly(dmp_rk4: DMP) -> None:
    a = dmp_rk4.runner(DT, goal_filter="second", alpha_g=20.0)
    for _ in range(100):
        a.step()
    a.set_goal(G - 0.1)
    for _ in range(20):
        a.step()
    snap = a.state()
    assert isinstance(snap, DMPState)
    restored = DMPState.from_dict(json.loads(json.dumps(snap.to_dict())))
    b = DMPRunner(dmp_rk4, DT, goal_filter="second", alpha_g=20.0, state=restored)
    for _ in range(50):
        np.testing.assert_array_equal(a.step(), b.step())
    assert a.t == b.t and a.x == b.x
    np.testing.assert_array_equal(a.target, G - 0.1)


def test_runner_y_is_read_only(dmp_rk4: DMP) -> None:
    runner = dmp_rk4.runner(DT)
    y = runner.step()
    with pytest.raises(ValueError):
        y[0] = 1.0


def test_phase_stopping_slows_the_phase(dmp_rk4: DMP) -> None:
    free = dmp_rk4.runner(DT, phase_stop=100.0)
    held = dmp_rk4.runner(DT, phase_stop=100.0)
    stuck = dmp_rk4.y0.copy()  # the robot does not move
    for _ in range(60):
        free.step()  # no measurement: no phase stopping
        held.step(y_actual=stuck)
    assert held.x > free.x
    assert free.x == pytest.approx(math.exp(-dmp_rk4.alpha_x * 60 * DT / dmp_rk4.duration))
    # a robot that follows exactly does not slow the phase
    follow = dmp_rk4.runner(DT, phase_stop=100.0)
    for _ in range(60):
        follow.step(y_actual=follow.y.copy())
    assert follow.x == pytest.approx(free.x, rel=1e-12)


# ------------------------------------------------------------------ persistence


def test_dict_json_npz_round_trip_exact(tmp_path, dmp_rk4: DMP, dmp_euler: DMP) -> None:
    for d in (dmp_rk4, dmp_euler):
        assert DMP.from_dict(d.to_dict()) == d
        data = json.loads(json.dumps(d.to_dict()))
        back = DMP.from_dict(data)
        assert back == d
        np.testing.assert_array_equal(back.weights, d.weights)
        assert DMP.from_json(d.to_json()) == d
        for suffix in (".json", ".npz"):
            path = d.save(tmp_path / f"dmp{suffix}")
            loaded = DMP.load(path)
            assert loaded == d
            np.testing.assert_array_equal(loaded.rollout(DT), d.rollout(DT))
    assert not list(tmp_path.glob("*.tmp"))


def test_direct_construction_equals_fit(dmp_rk4: DMP) -> None:
    d = DMP(dmp_rk4.y0, dmp_rk4.goal, dmp_rk4.duration, dmp_rk4.weights)
    assert d == dmp_rk4
    np.testing.assert_array_equal(d.rollout(DT), dmp_rk4.rollout(DT))
    moved = dmp_rk4.with_params(goal=(G + 0.1).tolist())
    np.testing.assert_array_equal(moved.goal, G + 0.1)
    with pytest.raises(DMPError, match="unknown DMP fields"):
        dmp_rk4.with_params(colour="red")


def test_dmp_is_immutable(dmp_rk4: DMP) -> None:
    with pytest.raises(AttributeError):
        dmp_rk4.goal = G  # type: ignore[misc]
    with pytest.raises(ValueError):
        dmp_rk4.weights[0, 0] = 1.0


def test_public_names_are_exported() -> None:
    assert gpdmp.DMP is DMP and gpdmp.DMPRunner is DMPRunner and gpdmp.DMPState is DMPState
    assert issubclass(DMPError, ValueError)


# ------------------------------------------------------------------ noise


def test_noise_robust_fit(demo: np.ndarray) -> None:
    rng = np.random.default_rng(3)
    noisy = demo + rng.normal(0.0, 1e-4, demo.shape)
    euler = DMP.fit(noisy, DT, integrator="euler")
    smooth = DMP.fit(noisy, DT, window=15, order=3)
    # played back closer to the clean curve than the noise itself (1e-4 rad)
    assert rms(euler.rollout(DT), demo) <= 1e-4  # measured 4.1e-5
    assert rms(smooth.rollout(DT), demo) <= 1e-4  # measured 6.4e-5 (5e-5..8e-5 over seeds)


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("positions", "dt", "kwargs", "match"),
    [
        ("nan", DT, {}, "NaN or inf"),
        ("inf", DT, {}, "NaN or inf"),
        ("short", DT, {}, "fewer than"),
        ("1d", DT, {}, "shape"),
        ("3d", DT, {}, "shape"),
        ("nojoint", DT, {}, "at least one joint"),
        ("text", DT, {}, "array of numbers"),
        ("ok", 0.0, {}, "dt must be positive"),
        ("ok", -DT, {}, "dt must be positive"),
        ("ok", float("nan"), {}, "dt must be finite"),
        ("ok", DT, {"n_basis": 0}, "n_basis"),
        ("ok", DT, {"n_basis": 2.5}, "n_basis"),
        ("ok", DT, {"integrator": "leapfrog"}, "unknown integrator"),
        ("ok", DT, {"window": 10}, "window"),
        ("ok", DT, {"regularization": -1.0}, "regularization"),
    ],
)
def test_fit_rejects_bad_input(positions, dt, kwargs, match, demo: np.ndarray) -> None:
    data = {
        "ok": demo,
        "nan": np.where(np.arange(240)[:, None] == 17, np.nan, demo),
        "inf": np.where(np.arange(240)[:, None] == 3, np.inf, demo),
        "short": demo[:20],
        "1d": demo[:, 0],
        "3d": demo[None],
        "nojoint": np.empty((240, 0)),
        "text": [["a", "b"]] * 30,
    }[positions]
    with pytest.raises(DMPError, match=match):
        DMP.fit(data, dt, **kwargs)


def test_nan_message_names_the_row(demo: np.ndarray) -> None:
    bad = demo.copy()
    bad[17, 2] = np.nan
    with pytest.raises(DMPError, match="row 17"):
        DMP.fit(bad, DT)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 0.0}, "dt must be positive"),
        ({"dt": -0.01}, "dt must be positive"),
        ({"dt": DT, "duration": 0.0}, "duration must be positive"),
        ({"dt": DT, "duration": -1.0}, "duration must be positive"),
        ({"dt": DT, "duration": float("inf")}, "duration must be finite"),
        ({"dt": DT, "goal": [1.0, 2.0]}, "goal must have shape"),
        ({"dt": DT, "goal": [np.nan] * 4}, "goal contains NaN"),
        ({"dt": DT, "integrator": "magic"}, "unknown integrator"),
        ({"dt": DT, "t_end": -1.0}, "t_end must be positive"),
        ({"dt": 10.0}, "shorter than one step"),
        ({"dt": 1.0, "t_end": 5.0, "integrator": "euler"}, "too large for the Euler phase"),
    ],
)
def test_rollout_rejects_bad_input(dmp_rk4: DMP, kwargs, match) -> None:
    with pytest.raises(DMPError, match=match):
        dmp_rk4.rollout(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration": 0.0}, "duration must be positive"),
        ({"duration": -2.0}, "duration must be positive"),
        ({"weights": np.zeros((25, 3))}, r"weights must have shape \(N, 4\)"),
        ({"weights": np.zeros(25)}, "weights must have shape"),
        ({"weights": np.full((25, 4), np.nan)}, "weights contain NaN"),
        ({"goal": [0.0, 0.0]}, "goal must have shape"),
        ({"y0": [[0.0]]}, "y0 must have shape"),
        ({"alpha_z": 0.0}, "alpha_z must be positive"),
        ({"integrator": "rk5"}, "unknown integrator"),
    ],
)
def test_constructor_rejects_bad_input(kwargs, match) -> None:
    params = {"y0": Y0, "goal": G, "duration": 2.0, "weights": np.zeros((25, 4)), **kwargs}
    with pytest.raises(DMPError, match=match):
        DMP(**params)


def test_runner_and_loading_reject_bad_input(tmp_path, dmp_rk4: DMP) -> None:
    with pytest.raises(DMPError, match="dt must be positive"):
        dmp_rk4.runner(0.0)
    with pytest.raises(DMPError, match="unknown goal filter"):
        dmp_rk4.runner(DT, goal_filter="kalman")
    with pytest.raises(DMPError, match="phase_stop"):
        dmp_rk4.runner(DT, phase_stop=-1.0)
    runner = dmp_rk4.runner(DT)
    with pytest.raises(DMPError, match="goal must have shape"):
        runner.set_goal([1.0])
    stopping = dmp_rk4.runner(DT, phase_stop=10.0)
    with pytest.raises(DMPError, match="y_actual must have shape"):
        stopping.step(y_actual=[0.0, 0.0])
    with pytest.raises(DMPError, match="y_actual contains NaN"):
        stopping.step(y_actual=[np.nan] * 4)
    with pytest.raises(DMPError, match="missing the key 'weights'"):
        DMP.from_dict({"y0": [0.0], "goal": [1.0], "duration": 1.0})
    with pytest.raises(DMPError, match=r"not a gpdmp\.DMP"):
        DMP.from_dict({**dmp_rk4.to_dict(), "format": "other"})
    with pytest.raises(DMPError, match="invalid DMP JSON"):
        DMP.from_json("{not json")
    with pytest.raises(DMPError, match=r"\.json or \.npz"):
        dmp_rk4.save(tmp_path / "dmp.pkl")
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(DMPError, match="not a gpdmp DMP file"):
        DMP.load(other)


def test_minimum_jerk_profile():
    from gpdmp.core.dmp import minimum_jerk
    from gpdmp.teach.hoap3 import minimum_jerk as teach_minimum_jerk

    assert teach_minimum_jerk is minimum_jerk  # one definition, re-exported
    u = np.linspace(0.0, 1.0, 1001)
    s = minimum_jerk(u)
    np.testing.assert_allclose(s, 10 * u**3 - 15 * u**4 + 6 * u**5, atol=1e-15)
    assert s[0] == 0.0 and s[-1] == 1.0 and s[500] == pytest.approx(0.5)
    ds = np.gradient(s, u)
    assert abs(ds[0]) < 1e-5 and abs(ds[-1]) < 1e-5 and ds.max() == pytest.approx(1.875, rel=1e-4)
    np.testing.assert_array_equal(minimum_jerk([-1.0, 2.0]), [0.0, 1.0])  # clipped


def test_dmp_json_is_read_bounded(tmp_path):
    with pytest.raises(DMPError, match=r"invalid DMP JSON.*nested too deeply"):
        DMP.from_json("[" * 30_000 + "]" * 30_000)
    p = tmp_path / "deep.json"
    p.write_text("[" * 30_000 + "]" * 30_000)
    with pytest.raises(DMPError, match=r"not a gpdmp DMP file.*nested too deeply"):
        DMP.load(p)
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    exc = _call_in_thread(lambda: DMP.load(fifo))
    assert isinstance(exc, DMPError) and "not a regular file" in str(exc)


def _call_in_thread(fn, timeout_s: float = 20.0) -> BaseException | None:
    """Run ``fn`` in a daemon thread: the exception it raised; fails the test if it blocks."""
    import threading

    box: list[BaseException | None] = []

    def run() -> None:
        try:
            fn()
            box.append(None)
        except BaseException as exc:
            box.append(exc)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(timeout_s)
    assert not t.is_alive(), "the call blocked on a FIFO"
    return box[0]


# --------------------------------------------------------------------------- bounded rollouts
@pytest.mark.parametrize(
    ("dt", "t_end"),
    [(5e-324, None), (1e-300, None), (1e-9, None), (1.0, 1e300), (DT, 2e6 * DT)],
)
def test_rollout_longer_than_the_step_limit_is_a_dmp_error(
    dmp_rk4: DMP, dt: float, t_end: float | None
) -> None:
    """More than MAX_ROLLOUT_STEPS steps (or inf of them): DMPError, never OverflowError."""
    with pytest.raises(DMPError, match="MAX_ROLLOUT_STEPS"):
        dmp_rk4.trajectory(dt, t_end=t_end)


def test_step_limit_is_documented_and_reachable(dmp_rk4: DMP) -> None:
    from gpdmp.core.dmp import MAX_ROLLOUT_STEPS

    assert MAX_ROLLOUT_STEPS == 1_000_000
    assert "MAX_ROLLOUT_STEPS" in (DMP.trajectory.__doc__ or "")
    dt = dmp_rk4.duration / MAX_ROLLOUT_STEPS
    with pytest.raises(DMPError, match="MAX_ROLLOUT_STEPS"):
        dmp_rk4.trajectory(dt / 1.01)
    runner = dmp_rk4.runner(DT)
    with pytest.raises(DMPError):
        runner.run(MAX_ROLLOUT_STEPS + 1)


@pytest.mark.parametrize(("dt", "duration"), [(1e-300, 1e-300), (1e-310, 1e-310)])
def test_rollout_that_overflows_is_a_dmp_error(dmp_rk4: DMP, dt: float, duration: float) -> None:
    """A duration of 1e-300 s makes ydd = .../tau^2 overflow: an error, not inf or NaN."""
    with pytest.raises(DMPError, match="overflowed"):
        dmp_rk4.trajectory(dt, duration)


def test_long_rollout_computes_the_forcing_in_chunks(
    dmp_rk4: DMP, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Above 5000 samples the forcing is computed chunk by chunk: same result as at once."""
    import gpdmp.core.dmp.rollout as dmp_module

    whole = dmp_rk4.trajectory(DT / 40)  # 9560 steps, 19121 rk4 input samples
    monkeypatch.setattr(dmp_module, "_FEATURE_CHUNK", 1000)
    chunked = dmp_rk4.trajectory(DT / 40)
    assert whole.y.shape == (240 * 40 - 39, 4)
    np.testing.assert_allclose(chunked.y, whole.y, rtol=0, atol=1e-14)
    np.testing.assert_allclose(chunked.ydd, whole.ydd, rtol=1e-12, atol=1e-9)
    assert np.isfinite(whole.ydd).all()


@pytest.mark.parametrize("integrator", sorted(INTEGRATORS))
@pytest.mark.parametrize(("dt", "duration"), [(1e-300, 1e-300), (1e300, None), (1e-310, 1e-310)])
def test_runner_with_absurd_step_is_a_dmp_error(
    dmp_rk4: DMP, integrator: str, dt: float, duration: float | None
) -> None:
    with pytest.raises(DMPError):
        dmp_rk4.runner(dt, duration=duration, integrator=integrator)


def test_from_parameters_shares_the_gains_and_checks_the_parameters(dmp_rk4: DMP) -> None:
    goal = dmp_rk4.goal + 0.1
    weights = dmp_rk4.weights * 1.5
    new = DMP.from_parameters(dmp_rk4, goal=goal, weights=weights, duration=1.3, y0=Y0 + 0.2)
    slow = DMP(
        y0=Y0 + 0.2,
        goal=goal,
        duration=1.3,
        weights=weights,
        alpha_z=dmp_rk4.alpha_z,
        beta_z=dmp_rk4.beta_z,
        alpha_x=dmp_rk4.alpha_x,
        integrator=dmp_rk4.integrator,
    )
    assert new == slow
    np.testing.assert_array_equal(new.rollout(DT), slow.rollout(DT))
    assert not new.goal.flags.writeable and not new.weights.flags.writeable
    same = DMP.from_parameters(dmp_rk4)
    assert same == dmp_rk4 and same is not dmp_rk4
    bad = {
        "goal": {"goal": np.full(3, 0.1)},
        "weights": {"weights": np.ones((24, 4))},
        "NaN or inf": {"weights": np.full_like(weights, np.nan)},
        "duration": {"duration": 0.0},
        "y0": {"y0": [np.inf, 0.0, 0.0, 0.0]},
    }
    for message, change in bad.items():
        with pytest.raises(DMPError, match=message):
            DMP.from_parameters(dmp_rk4, **change)
