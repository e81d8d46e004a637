"""Benchmark of the Gaussian-process engine against scikit-learn and GPy.

A smooth 3-D -> 105-output function (4 "goal angles" in rad, 100 "DMP weights" of
scales 1-200, 1 "duration" in s; 1 % observation noise) is sampled on a
7 x 5 x 4 = 140-point grid over a 30 x 30 x 10 cm box, then at n = 1000 and 3000
uniform points in the same box. For each library, side by side in one run:

- fit time with one kernel shared by all 105 outputs (one optimizer start each),
- the log marginal likelihood reached, evaluated by one formula for all libraries
  (R&W eq. 5.8 on the standardised outputs, at each library's hyperparameters),
- one-query latency, mean only and mean + standard deviation (ours through both
  ``predict_one(x)`` and the public ``predict(x)``; the peers through ``predict``),
- 1000-query batch time (mean + standard deviation), the libraries timed in turn
  (best of several rounds) so that the machine's load hits them alike,
- at n = 140: per-output hyperparameters for all 105 outputs (105 separate fits
  for the peers), and our peak memory of the fit.

BLAS runs single-threaded for every library (``--threads`` changes it) so that the
comparison does not depend on what else runs on the machine. Peers at n = 3000 only
with ``--peers-3000`` (scikit-learn needs ~1000 s and ~8 GiB there).

Usage::

    .venv/bin/python benchmarks/bench_gp.py              # n = 140, 1000; ours at 3000
    .venv/bin/python benchmarks/bench_gp.py --sizes 140  # quick
    .venv/bin/python benchmarks/bench_gp.py --peers-3000
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import time
import tracemalloc
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gpdmp.core.gp import GaussianProcess, log_marginal_likelihood_and_gradient

M_OUT = 105
BOX_LO = np.array([0.10, -0.15, 0.00])  # metres, in front of the robot
BOX_HI = BOX_LO + np.array([0.30, 0.30, 0.10])


def make_data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Inputs (n, 3) in metres and a smooth 105-output function of them, 1 % noise."""
    rng = np.random.default_rng(seed)
    if n == 140:
        axes = [np.linspace(lo, hi, k) for lo, hi, k in zip(BOX_LO, BOX_HI, (7, 5, 4), strict=True)]
        X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    else:
        X = rng.uniform(BOX_LO, BOX_HI, size=(n, 3))
    frng = np.random.default_rng(1234)  # the function is the same for every n
    k = frng.normal(size=(3, M_OUT)) * np.array([6.0, 6.0, 15.0])[:, None]  # rad/m
    phase = frng.uniform(0, 2 * np.pi, M_OUT)
    amp = np.concatenate([np.full(4, 0.6), frng.uniform(1.0, 200.0, 100), [0.3]])
    lin = frng.normal(size=(3, M_OUT)) * amp / 0.3
    off = np.concatenate([frng.uniform(-1, 1, 4), frng.normal(0, 20, 100), [1.5]])
    Xc = X - (BOX_LO + BOX_HI) / 2
    Y = off + amp * np.sin(Xc @ k + phase) + 0.3 * Xc @ lin
    Y += 0.01 * Y.std(axis=0) * rng.standard_normal(Y.shape)
    return X, Y


def best_time(f: Callable[[], object], repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def per_call_us(f: Callable[[np.ndarray], object], queries: np.ndarray, repeat: int = 3) -> float:
    def loop() -> None:
        for x in queries:
            f(x)

    return best_time(loop, repeat) / len(queries) * 1e6


def standardised_lml(X: np.ndarray, Y: np.ndarray, sf: float, sn: float, ell) -> float:
    """R&W eq. 5.8 of per-output standardised Y (scikit-learn's normalize_y=True)."""
    Ys = (Y - Y.mean(0)) / Y.std(0)
    theta = np.log([sf, sn, *np.ravel(ell)])
    return log_marginal_likelihood_and_gradient(theta, X, Ys, gradient=False)[0]


@dataclass
class Row:
    n: int
    lib: str
    fit: float = math.nan
    lml: float = math.nan
    one_mean: float = math.nan
    one_std: float = math.nan
    via_predict: float = math.nan  # ours: predict(x) with the deviation, one query
    batch: float = math.nan
    notes: list[str] = field(default_factory=list)
    batch_call: Callable[[], object] | None = None  # the 1000-query batch, for the duel


# ------------------------------------------------------------------ libraries


def run_ours(X, Y, Xq, repeat) -> tuple[Row, GaussianProcess]:
    row = Row(len(X), "gpdmp")
    gp = GaussianProcess(n_restarts=0)
    row.fit = best_time(lambda: gp.fit(X, Y), repeat)
    hp = gp.hyperparameters["all"]
    row.lml = standardised_lml(X, Y, hp.signal_std, hp.noise_std, hp.lengthscales)
    assert abs(row.lml - gp.log_marginal_likelihood()) < 1e-6 * abs(row.lml)
    nq = 2000 if len(X) <= 1000 else 500
    row.one_mean = per_call_us(gp.predict_one, Xq[:nq])
    row.one_std = per_call_us(lambda x: gp.predict_one(x, return_std=True), Xq[:nq])
    row.via_predict = per_call_us(lambda x: gp.predict(x, return_std=True), Xq[:nq])
    row.batch_call = lambda: gp.predict(Xq[:1000], return_std=True)
    return row, gp


def run_sklearn(X, Y, Xq, repeat) -> Row:
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, WhiteKernel
    from sklearn.gaussian_process.kernels import ConstantKernel as C

    row = Row(len(X), "scikit-learn")
    kernel = C(1.0) * RBF(X.std(axis=0)) + WhiteKernel(0.01)  # same start as ours

    def fit():
        return GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=0).fit(X, Y)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        sk = fit()
        row.fit = time.perf_counter() - t0
        if repeat > 1:
            row.fit = min(row.fit, best_time(fit, repeat - 1))
    k = sk.kernel_
    sf = math.sqrt(k.k1.k1.constant_value)
    sn = math.sqrt(k.k2.noise_level)
    row.lml = standardised_lml(X, Y, sf, sn, k.k1.k2.length_scale)
    nq = 300 if len(X) <= 1000 else 50
    row.one_mean = per_call_us(lambda x: sk.predict(x[None]), Xq[:nq])
    row.one_std = per_call_us(lambda x: sk.predict(x[None], return_std=True), Xq[:nq])
    row.batch_call = lambda: sk.predict(Xq[:1000], return_std=True)
    return row


def run_gpy(X, Y, Xq, repeat) -> Row:
    import GPy

    row = Row(len(X), "GPy")
    Ys = (Y - Y.mean(0)) / Y.std(0)  # GPy has no per-output standardisation of its own

    def fit():
        kern = GPy.kern.RBF(3, ARD=True, variance=1.0, lengthscale=X.std(axis=0))
        m = GPy.models.GPRegression(X, Ys, kern, noise_var=0.01)
        m.optimize()
        return m

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        m = fit()
        row.fit = time.perf_counter() - t0
        if repeat > 1:
            row.fit = min(row.fit, best_time(fit, repeat - 1))
    sf = math.sqrt(float(m.kern.variance.values[0]))
    sn = math.sqrt(float(m.Gaussian_noise.variance.values[0]))
    row.lml = standardised_lml(X, Y, sf, sn, m.kern.lengthscale.values)
    nq = 300 if len(X) <= 1000 else 50
    # GPy has no mean-only prediction: predict() always returns mean and variance
    row.one_mean = per_call_us(lambda x: m.predict_noiseless(x[None], full_cov=False), Xq[:nq])
    row.one_std = row.one_mean
    row.notes.append("GPy always computes mean and variance")
    row.batch_call = lambda: m.predict_noiseless(Xq[:1000])
    return row


def batch_duel(rows: list[Row], repeat: int = 5) -> None:
    """Time the libraries' 1000-query batches in turn, best of ``repeat`` rounds each.

    Interleaved so that a change of the machine's load hits every library alike.
    """
    best = [math.inf] * len(rows)
    for _ in range(repeat):
        for i, r in enumerate(rows):
            if r.batch_call is not None:
                best[i] = min(best[i], best_time(r.batch_call, 1))
    for r, b in zip(rows, best, strict=True):
        r.batch = b * 1e3
        r.batch_call = None


def per_output_fits(X, Y, peers: list[str]) -> dict[str, float]:
    out = {}
    t0 = time.perf_counter()
    GaussianProcess(groups="per_output", n_restarts=0).fit(X, Y)
    out["gpdmp"] = time.perf_counter() - t0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if "scikit-learn" in peers:
            from sklearn.gaussian_process import GaussianProcessRegressor
            from sklearn.gaussian_process.kernels import RBF, WhiteKernel
            from sklearn.gaussian_process.kernels import ConstantKernel as C

            t0 = time.perf_counter()
            for j in range(Y.shape[1]):
                kernel = C(1.0) * RBF(X.std(axis=0)) + WhiteKernel(0.01)
                GaussianProcessRegressor(kernel, normalize_y=True).fit(X, Y[:, j])
            out["scikit-learn"] = time.perf_counter() - t0
        if "GPy" in peers:
            import GPy

            Ys = (Y - Y.mean(0)) / Y.std(0)
            t0 = time.perf_counter()
            for j in range(Y.shape[1]):
                kern = GPy.kern.RBF(3, ARD=True, lengthscale=X.std(axis=0))
                GPy.models.GPRegression(X, Ys[:, j : j + 1], kern, noise_var=0.01).optimize()
            out["GPy"] = time.perf_counter() - t0
    return out


def peak_memory_mib(X, Y) -> float:
    tracemalloc.start()
    GaussianProcess(n_restarts=0, max_iter=3).fit(X, Y)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


# ------------------------------------------------------------------ main


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def fmt(v: float, spec: str) -> str:
    return "-" if not math.isfinite(v) else format(v, spec)


def ratio(peer: float, ours: float) -> str:
    if not (math.isfinite(peer) and math.isfinite(ours)):
        return ""
    r = peer / ours
    return f" ({r:.0f}x)" if r >= 10 else f" ({r:.1f}x)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[140, 1000, 3000])
    ap.add_argument("--peers", nargs="*", default=["scikit-learn", "GPy"])
    ap.add_argument("--peers-3000", action="store_true", help="run the peers at n >= 3000 too")
    ap.add_argument("--threads", type=int, default=1, help="BLAS threads for every library")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many (n <= 140)")
    args = ap.parse_args()

    import numpy
    import scipy

    versions = [f"numpy {numpy.__version__}", f"scipy {scipy.__version__}"]
    for mod in ("sklearn", "GPy"):
        try:
            versions.append(f"{mod} {__import__(mod).__version__}")
        except ImportError:
            args.peers = [p for p in args.peers if p.lower() != mod.lower()]
    from threadpoolctl import threadpool_limits

    print(f"# bench_gp  {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC")
    print(f"# machine: {machine()}; load average {os.getloadavg()[0]:.1f}")
    print(f"# {', '.join(versions)}; BLAS threads: {args.threads} for every library")
    print(f"# data: smooth 3-D -> {M_OUT}-output function, 30 x 30 x 10 cm box, 1 % noise")
    print("# fit: one kernel shared by all outputs, one optimizer start, same initial values")
    rows: list[Row] = []
    extra: list[str] = []
    with threadpool_limits(limits=args.threads, user_api="blas"):
        for n in args.sizes:
            X, Y = make_data(n)
            Xq = np.random.default_rng(7).uniform(BOX_LO, BOX_HI, size=(2000, 3))
            repeat = args.repeat if n <= 140 else 1
            ours, _ = run_ours(X, Y, Xq, repeat)
            rows.append(ours)
            print(f"  n={n}: gpdmp fit {ours.fit:.3f} s", flush=True)
            if n < 3000 or args.peers_3000:
                for peer in args.peers:
                    fn = run_sklearn if peer == "scikit-learn" else run_gpy
                    rows.append(fn(X, Y, Xq, repeat))
                    print(f"  n={n}: {peer} fit {rows[-1].fit:.3f} s", flush=True)
            batch_duel([r for r in rows if r.n == n], repeat=max(3, repeat))
            if n == 140:
                po = per_output_fits(X, Y, args.peers)
                parts = [f"{k} {v:.2f} s" + ratio(v, po["gpdmp"]) for k, v in po.items()]
                extra.append(
                    f"per-output hyperparameters, all {M_OUT} outputs, n=140: " + ", ".join(parts)
                )
            if n >= 1000:
                mib = peak_memory_mib(X, Y)
                est = (4 * n * n + 6 * n * M_OUT) * 8 / 2**20
                extra.append(
                    f"gpdmp peak memory of the fit at n={n}: {mib:.0f} MiB "
                    f"(4 n^2 + 6 n m doubles = {est:.0f} MiB)"
                )

    report(rows, extra)


def report(rows: list[Row], extra: list[str]) -> None:
    """The table, the ratios and the notes."""
    head = (
        "| n | library | fit [s] | LML reached | 1 query mean [us] | 1 query mean+std [us] "
        "| 1000 queries mean+std [ms] |"
    )
    print()
    print(head)
    print("|" + "---|" * 7)
    for r in rows:
        ref = next(o for o in rows if o.n == r.n and o.lib == "gpdmp")
        peer = r.lib != "gpdmp"
        print(
            f"| {r.n} | {r.lib} | {fmt(r.fit, '.3f')}{ratio(r.fit, ref.fit) if peer else ''} "
            f"| {fmt(r.lml, '.2f')} "
            f"| {fmt(r.one_mean, '.1f')}{ratio(r.one_mean, ref.one_mean) if peer else ''} "
            f"| {fmt(r.one_std, '.1f')}{ratio(r.one_std, ref.one_std) if peer else ''} "
            f"| {fmt(r.batch, '.1f')}{ratio(r.batch, ref.batch) if peer else ''} |"
        )
    print()
    for r in rows:
        if r.lib == "gpdmp":
            extra.append(
                f"n={r.n}: gpdmp predict(x) mean+std {r.via_predict:.1f} us = "
                f"{r.via_predict / r.one_std:.2f} x predict_one(x)"
            )
    for r in rows:
        ref = next(o for o in rows if o.n == r.n and o.lib == "gpdmp")
        if r.lib != "gpdmp":
            extra.append(
                f"n={r.n}: 1000-query batch, {r.lib} / gpdmp = {r.batch / ref.batch:.2f}; "
                f"one query mean+std, {r.lib} / gpdmp predict(x) = {r.one_std / ref.via_predict:.1f}"
            )
    print("(x) = peer / gpdmp (time ratios; > 1 means gpdmp is faster).")
    for line in extra:
        print(line)
    notes = {note for r in rows for note in r.notes}
    for note in sorted(notes):
        print(f"note: {note}")


if __name__ == "__main__":
    main()
