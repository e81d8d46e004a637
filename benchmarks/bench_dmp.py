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

Run: ``.venv/bin/python benchmarks/bench_dmp.py [--repeats 100]``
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

from gpdmp.core import dmp as gdmp  # noqa: E402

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


class Case:
    """The three timed calls of one library, plus its reproduction error."""

    def __init__(
        self,
        fit: Callable[[], object],
        rollout: Callable[[], object],
        steps: Callable[[], object],
        rms: float,
        setup: Callable[[], None] | None = None,
        weight: int = 1,
        prime: bool = False,
    ) -> None:
        self.calls = {"fit": fit, "rollout": rollout, "step": steps}
        self.rms = rms
        self.setup = setup
        self.weight = weight  # slow peers: time 1 round in `weight`
        self.prime = prime  # call once untimed first (re-warms caches the cold rows cleared)
        self.times: dict[str, list[float]] = {k: [] for k in self.calls}


def run_interleaved(cases: dict[str, Case], rounds: int) -> dict[str, dict]:
    """Median wall time (s) of every call, the libraries interleaved round by round.

    Interleaving spreads changes of machine load (shared cores) over all
    libraries alike; ``setup`` (cache clearing for the cold rows) and the priming
    call of the warm rows are not timed.
    """
    for i in range(rounds):
        for case in cases.values():
            if i % case.weight:
                continue
            for key, fn in case.calls.items():
                if case.setup is not None:
                    case.setup()
                if case.prime:
                    fn()
                t0 = time.perf_counter()
                fn()
                case.times[key].append(time.perf_counter() - t0)
    return {
        name: {**{k: statistics.median(v) for k, v in c.times.items()}, "rms": c.rms}
        for name, c in cases.items()
    }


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


def case_gpdmp(demo: np.ndarray, integrator: str, cold: bool) -> Case:
    dmp = gdmp.DMP.fit(demo, DT, N_BASIS, integrator=integrator)

    def loop() -> None:
        runner = dmp.runner(DT)
        for _ in range(N_SAMPLES - 1):
            runner.step()

    y = dmp.rollout(DT)
    return Case(
        fit=lambda: gdmp.DMP.fit(demo, DT, N_BASIS, integrator=integrator),
        rollout=lambda: dmp.rollout(DT),
        steps=loop,
        rms=rms_on_demo_time(np.arange(len(y)) * DT, y, demo),
        setup=clear_gpdmp_caches if cold else None,
        prime=not cold,
    )


def case_movement_primitives(demo: np.ndarray, step_function: str, weight: int) -> Case:
    from movement_primitives.dmp import DMP

    t = np.arange(N_SAMPLES) * DT
    tau = t[-1]

    def make() -> DMP:
        d = DMP(n_dims=4, execution_time=tau, dt=DT, n_weights_per_dim=N_BASIS)
        d.imitate(t, demo)
        d.configure(start_y=demo[0], goal_y=demo[-1])
        return d

    d = make()

    def loop() -> None:
        d.reset()
        y, yd = demo[0].copy(), np.zeros(4)
        for _ in range(N_SAMPLES - 1):
            y, yd = d.step(y, yd, step_function=step_function)

    tt, yy = d.open_loop(step_function=step_function)
    return Case(
        fit=make,
        rollout=lambda: d.open_loop(step_function=step_function),
        steps=loop,
        rms=rms_on_demo_time(tt, yy, demo),
        weight=weight,
    )


def case_pydmps(demo: np.ndarray, weight: int) -> Case:
    from pydmps.dmp_discrete import DMPs_discrete

    # pydmps runs on a normalised time of 1: dt = 1 / 240 gives 240 steps.
    dt_norm = 1.0 / N_SAMPLES

    def make() -> DMPs_discrete:
        d = DMPs_discrete(n_dmps=4, n_bfs=N_BASIS, dt=dt_norm)
        d.imitate_path(y_des=demo.T.copy())
        return d

    d = make()

    def loop() -> None:
        d.reset_state()
        for _ in range(N_SAMPLES - 1):
            d.step()

    y, _, _ = d.rollout()
    # y[k] is the state after k + 1 steps of dt_norm; the demo spans 239 steps.
    y = np.vstack([demo[0], y])
    t = np.arange(len(y)) * dt_norm * (N_SAMPLES - 1) * DT
    return Case(
        fit=make,
        rollout=d.rollout,
        steps=loop,
        rms=rms_on_demo_time(t, y, demo),
        weight=weight,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=100, help="rounds")
    args = parser.parse_args()
    demo = reference_demo()
    cases = {
        "gpdmp rk4 (warm)": case_gpdmp(demo, "rk4", cold=False),
        "gpdmp rk4 (cold)": case_gpdmp(demo, "rk4", cold=True),
        "gpdmp euler (warm)": case_gpdmp(demo, "euler", cold=False),
        "gpdmp euler (cold)": case_gpdmp(demo, "euler", cold=True),
        "movement_primitives rk4-cython": case_movement_primitives(demo, "rk4-cython", 1),
        "movement_primitives euler-cython": case_movement_primitives(demo, "euler-cython", 4),
        "movement_primitives rk4 (python)": case_movement_primitives(demo, "rk4", 4),
        "pydmps": case_pydmps(demo, 2),
    }
    rows = run_interleaved(cases, args.repeats)
    ref = rows["gpdmp rk4 (warm)"]
    ref_cold = rows["gpdmp rk4 (cold)"]
    print(
        f"# bench_dmp  {datetime.now(UTC):%Y-%m-%d %H:%M} UTC  {platform.processor() or ''}"
        f" {platform.machine()}  python {platform.python_version()}  numpy {np.__version__}"
    )
    print(
        "# demo: 4 joints, 240 samples at 120 Hz, 25 basis functions; medians of "
        f"{args.repeats} interleaved rounds; load average {os.getloadavg()[0]:.1f} "
        f"on {os.cpu_count()} cores"
    )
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
