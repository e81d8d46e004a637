"""Benchmark: gpdmp's DMP engine against movement_primitives and pydmps, in one run.

The reference demonstration of ``../shared/reference/dmp-gp-notes.md`` (4 joints,
240 samples at 120 Hz, minimum jerk plus a bump), 25 basis functions per joint.
For each library: median time to fit, to roll out 240 steps, to run the
step-by-step interface for 240 ticks, and the reproduction RMS error (rad) on
the demonstration's time base. Ratios are peer / gpdmp (rk4 row), so > 1 means
gpdmp is faster.

gpdmp caches what does not depend on the data (basis, ridge operator, features
of a rollout at a given rate and duration): ``warm`` rows repeat the same call,
``cold`` rows clear the caches before every call (a new demonstration length or
a new duration every time).

BLAS runs single-threaded for every library (``OPENBLAS_NUM_THREADS=1`` unless
set): on a shared 2-core machine OpenBLAS threads on tiny matrices only add
contention (a 25x25 solve took 50 ms instead of 1 ms under load).

Run: ``.venv/bin/python benchmarks/bench_dmp.py [--repeats 200]``
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from datetime import UTC, datetime  # noqa: E402

import numpy as np  # noqa: E402

from gpdmp import dmp as gdmp  # noqa: E402

DT = 1.0 / 120.0
N_SAMPLES = 240
N_BASIS = 25


def reference_demo() -> np.ndarray:
    t = np.arange(N_SAMPLES) * DT
    s = (t / t[-1])[:, None]
    y0 = np.array([0.1, -0.3, 0.2, -0.5])
    g = np.array([0.8, -0.9, 0.5, -1.4])
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    bump = 0.15 * np.sin(np.pi * s) * np.exp(-(((s - 0.5) / 0.2) ** 2))
    return y0 + (g - y0) * mj + bump * np.array([1.0, -1.0, 0.5, 0.8])


def median_time(fn: Callable[[], object], repeats: int, setup: Callable[[], None] | None = None):
    """Median wall time (s) of ``fn`` over ``repeats`` calls (``setup`` untimed)."""
    times = []
    for _ in range(repeats):
        if setup is not None:
            setup()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def rms_on_demo_time(t: np.ndarray, y: np.ndarray, demo: np.ndarray) -> float:
    """RMS error (rad) of a rollout sampled at times ``t`` against the demo."""
    t_demo = np.arange(N_SAMPLES) * DT
    yi = np.column_stack([np.interp(t_demo, t, y[:, d]) for d in range(y.shape[1])])
    return float(np.sqrt(np.mean((yi - demo) ** 2)))


def clear_gpdmp_caches() -> None:
    for fn in (
        gdmp._basis,
        gdmp._fit_operator,
        gdmp._discretization,
        gdmp._rollout_features_cached,
        gdmp._savgol_tables,
    ):
        fn.cache_clear()


def bench_gpdmp(demo: np.ndarray, repeats: int, integrator: str, cold: bool) -> dict:
    setup = clear_gpdmp_caches if cold else None
    n = repeats // 4 if cold else repeats
    fit = median_time(lambda: gdmp.DMP.fit(demo, DT, N_BASIS, integrator=integrator), n, setup)
    dmp = gdmp.DMP.fit(demo, DT, N_BASIS, integrator=integrator)
    roll = median_time(lambda: dmp.rollout(DT), n, setup)

    def loop() -> None:
        runner = dmp.runner(DT)
        for _ in range(N_SAMPLES - 1):
            runner.step()

    step = median_time(loop, max(n // 4, 5), setup)
    y = dmp.rollout(DT)
    err = rms_on_demo_time(np.arange(len(y)) * DT, y, demo)
    return {"fit": fit, "rollout": roll, "step": step, "rms": err}


def bench_movement_primitives(demo: np.ndarray, repeats: int, step_function: str) -> dict:
    from movement_primitives.dmp import DMP

    t = np.arange(N_SAMPLES) * DT
    tau = t[-1]

    def make() -> DMP:
        d = DMP(n_dims=4, execution_time=tau, dt=DT, n_weights_per_dim=N_BASIS)
        d.imitate(t, demo)
        d.configure(start_y=demo[0], goal_y=demo[-1])
        return d

    fit = median_time(make, repeats)
    d = make()
    roll = median_time(lambda: d.open_loop(step_function=step_function), repeats)

    def loop() -> None:
        d.reset()
        y, yd = demo[0].copy(), np.zeros(4)
        for _ in range(N_SAMPLES - 1):
            y, yd = d.step(y, yd, step_function=step_function)

    step = median_time(loop, max(repeats // 4, 5))
    tt, yy = d.open_loop(step_function=step_function)
    return {"fit": fit, "rollout": roll, "step": step, "rms": rms_on_demo_time(tt, yy, demo)}


def bench_pydmps(demo: np.ndarray, repeats: int) -> dict:
    from pydmps.dmp_discrete import DMPs_discrete

    # pydmps runs on a normalised time of 1: dt = 1 / 240 gives 240 steps.
    dt_norm = 1.0 / N_SAMPLES

    def make() -> DMPs_discrete:
        d = DMPs_discrete(n_dmps=4, n_bfs=N_BASIS, dt=dt_norm)
        d.imitate_path(y_des=demo.T.copy())
        return d

    fit = median_time(make, max(repeats // 4, 5))
    d = make()
    roll = median_time(lambda: d.rollout(), max(repeats // 4, 5))

    def loop() -> None:
        d.reset_state()
        for _ in range(N_SAMPLES - 1):
            d.step()

    step = median_time(loop, max(repeats // 4, 5))
    y, _, _ = d.rollout()
    # y[k] is the state after k + 1 steps of dt_norm; the demo spans 239 steps.
    y = np.vstack([demo[0], y])
    t = np.arange(len(y)) * dt_norm * (N_SAMPLES - 1) * DT
    return {"fit": fit, "rollout": roll, "step": step, "rms": rms_on_demo_time(t, y, demo)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    demo = reference_demo()
    rows = {
        "gpdmp rk4 (warm)": bench_gpdmp(demo, args.repeats, "rk4", cold=False),
        "gpdmp rk4 (cold)": bench_gpdmp(demo, args.repeats, "rk4", cold=True),
        "gpdmp euler (warm)": bench_gpdmp(demo, args.repeats, "euler", cold=False),
        "gpdmp euler (cold)": bench_gpdmp(demo, args.repeats, "euler", cold=True),
        "movement_primitives rk4-cython": bench_movement_primitives(
            demo, args.repeats, "rk4-cython"
        ),
        "movement_primitives euler-cython": bench_movement_primitives(
            demo, args.repeats, "euler-cython"
        ),
        "movement_primitives rk4 (python)": bench_movement_primitives(
            demo, max(args.repeats // 10, 5), "rk4"
        ),
        "pydmps": bench_pydmps(demo, args.repeats),
    }
    ref = rows["gpdmp rk4 (warm)"]
    ref_cold = rows["gpdmp rk4 (cold)"]
    print(
        f"# bench_dmp  {datetime.now(UTC):%Y-%m-%d %H:%M} UTC  {platform.processor() or ''}"
        f" {platform.machine()}  python {platform.python_version()}  numpy {np.__version__}"
    )
    print("# demo: 4 joints, 240 samples at 120 Hz, 25 basis functions; times are medians")
    header = (
        f"| {'library':34s} | {'fit ms':>8s} | {'rollout ms':>10s} | {'240 steps ms':>12s} "
        f"| {'RMS rad':>9s} | {'fit x':>6s} | {'roll x':>6s} | {'step x':>6s} |"
    )
    print(header)
    print("|" + "|".join("-" * (len(c)) for c in header.split("|")[1:-1]) + "|")
    for name, r in rows.items():
        base = ref_cold if "cold" in name else ref
        ratio = "" if name.startswith("gpdmp") else None
        cells = [
            f"{r['fit'] / base['fit']:6.1f}",
            f"{r['rollout'] / base['rollout']:6.1f}",
            f"{r['step'] / base['step']:6.1f}",
        ]
        if ratio is not None:
            cells = ["     -"] * 3
        print(
            f"| {name:34s} | {r['fit'] * 1e3:8.3f} | {r['rollout'] * 1e3:10.3f} "
            f"| {r['step'] * 1e3:12.3f} | {r['rms']:9.2e} | " + " | ".join(cells) + " |"
        )
    peers = {k: v for k, v in rows.items() if not k.startswith("gpdmp")}
    fastest_fit = min(peers.items(), key=lambda kv: kv[1]["fit"])
    fastest_roll = min(peers.items(), key=lambda kv: kv[1]["rollout"])
    for label, g in (("warm", ref), ("cold", ref_cold)):
        print(
            f"# gpdmp rk4 ({label}) vs fastest peer: fit {fastest_fit[1]['fit'] / g['fit']:.1f}x"
            f" ({fastest_fit[0]}), rollout {fastest_roll[1]['rollout'] / g['rollout']:.1f}x"
            f" ({fastest_roll[0]}); targets fit >= 5x, rollout >= 10x"
        )


if __name__ == "__main__":
    main()
