"""Scaling benchmark: exact GP vs the sparse GP, and GPyTorch's SGPR on CPU.

The smooth synthetic 3-D -> 105-output function of ``benchmarks/bench_gp.py`` (4 "goal
angles" in rad, 100 "DMP weights", 1 "duration"; 1 % noise; targets uniform in a
30 x 30 x 10 cm box) with the skill's hyperparameter groups (goal, the 25 weights of
each of the 4 joints, duration: 6 groups), for n = 10^3, 3*10^3, 10^4, 10^5. Each
(method, n) runs in its own subprocess (so that its peak memory, ru_maxrss minus the
baseline after making the data, is its own), BLAS and torch single-threaded:

- fit time (hyperparameters included), one-query time (``predict_one`` mean + std),
- held-out error on 2000 fresh points: RMSE per output over that output's standard
  deviation, averaged over the 105 outputs, against the noisy observations (``nrmse``;
  1 % is the noise floor) and against the noiseless function (``latent``; where the
  approximation's cost shows), the same over the 4 goal outputs (``goal``,
  ``goal_latent``), and the goal error as a hand position through the HOAP-3 forward
  kinematics, ``|FK(predicted goal) - FK(true goal)|`` (mean, mm),
- peak memory.

Methods: ``exact`` (:class:`gpdmp.core.gp.GaussianProcess`, up to ``--exact-max``),
``sparse`` (:class:`gpdmp.core.gp_sparse.SparseGaussianProcess` with ``--inducing`` m and
``--subset`` points for the hyperparameters), ``gpytorch`` (SGPR,
``gpytorch.kernels.InducingPointKernel``, the 4 goal outputs only as a batch of 4
independent GPs, ARD RBF, m inducing points initialised at k-means centres, Adam on the
exact SGPR marginal likelihood; needs ``pip install torch==2.13.0 gpytorch``, CPU build;
up to ``--torch-max``).

``--json FILE`` appends each row to FILE; ``--table FILE`` prints the table of such a
file again.

Usage::

    python benchmarks/bench_gp_scaling.py                      # everything (~45 min)
    python benchmarks/bench_gp_scaling.py --sizes 1000 3000 --methods exact sparse
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_gp import BOX_HI, BOX_LO, M_OUT, machine
from bench_gp import make_data as _bench_gp_data

N_JOINTS, N_BASIS = 4, 25
GROUPS = {
    "goal": list(range(N_JOINTS)),
    **{
        f"weights_j{j}": list(range(N_JOINTS + N_BASIS * j, N_JOINTS + N_BASIS * (j + 1)))
        for j in range(N_JOINTS)
    },
    "duration": [N_JOINTS + N_BASIS * N_JOINTS],
}
N_TEST = 2000


def make_data(n: int, seed: int = 0, noise: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``bench_gp.make_data`` (uniform points), optionally without its 1 % noise."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(BOX_LO, BOX_HI, size=(n, 3))
    frng = np.random.default_rng(1234)  # the function is the same for every n
    k = frng.normal(size=(3, M_OUT)) * np.array([6.0, 6.0, 15.0])[:, None]  # rad/m
    phase = frng.uniform(0, 2 * np.pi, M_OUT)
    amp = np.concatenate([np.full(4, 0.6), frng.uniform(1.0, 200.0, 100), [0.3]])
    lin = frng.normal(size=(3, M_OUT)) * amp / 0.3
    off = np.concatenate([frng.uniform(-1, 1, 4), frng.normal(0, 20, 100), [1.5]])
    Xc = X - (BOX_LO + BOX_HI) / 2
    Y = off + amp * np.sin(Xc @ k + phase) + 0.3 * Xc @ lin
    if noise:
        Y += 0.01 * Y.std(axis=0) * rng.standard_normal(Y.shape)
    return X, Y


def _maxrss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _errors(
    pred: np.ndarray, Yt: np.ndarray, Ft: np.ndarray, goal_only: bool = False
) -> dict[str, float]:
    """Held-out errors against the noisy observations Yt and the noiseless function Ft."""
    from gpdmp.robot.hoap3 import HOAP3

    sd = Yt.std(axis=0)
    nr = np.sqrt(np.mean((pred - Yt) ** 2, axis=0)) / sd
    lat = np.sqrt(np.mean((pred - Ft) ** 2, axis=0)) / sd
    arm = HOAP3()
    g = slice(0, N_JOINTS)
    hand = arm.forward_kinematics(pred[:, g]) - arm.forward_kinematics(Ft[:, g])
    out = {
        "goal": float(np.mean(nr[g])),
        "goal_latent": float(np.mean(lat[g])),
        "hand_mm": float(np.mean(np.linalg.norm(hand, axis=1)) * 1e3),
    }
    out["nrmse"] = math.nan if goal_only else float(np.mean(nr))
    out["latent"] = math.nan if goal_only else float(np.mean(lat))
    return out


def worker(method: str, n: int, args: argparse.Namespace) -> dict[str, float]:
    """Fit and measure one method at one size (run in a subprocess)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    X, Y = make_data(n, seed=0)
    Xt, Yt = make_data(N_TEST, seed=99)
    Ft = make_data(N_TEST, seed=99, noise=False)[1]
    assert np.array_equal(X, _bench_gp_data(n, seed=0)[0]) or n == 140
    base = _maxrss_mib()
    row: dict[str, float] = {"n": n}
    if method in ("exact", "sparse"):
        from gpdmp.core.gp import GaussianProcess
        from gpdmp.core.gp_sparse import SparseGaussianProcess

        opts = {"groups": GROUPS, "mean": "linear", "n_restarts": 0}
        t0 = time.perf_counter()
        if method == "exact":
            gp = GaussianProcess(**opts).fit(X, Y)
        else:
            gp = SparseGaussianProcess(
                n_inducing=args.inducing, subset_size=args.subset, **opts
            ).fit(X, Y)
        row["fit_s"] = time.perf_counter() - t0
        row["mem_mib"] = _maxrss_mib() - base
        pred, std = gp.predict(Xt, return_std=True)
        row.update(_errors(pred, Yt, Ft))
        row["std_median"] = float(np.median(std[:, :N_JOINTS]))
        t0 = time.perf_counter()
        for x in Xt[:200]:
            gp.predict_one(x, return_std=True)
        row["query_us"] = (time.perf_counter() - t0) / 200 * 1e6
    elif method == "gpytorch":
        row.update(_gpytorch(X, Y, Xt, Yt, Ft, args, base))
    else:
        raise SystemExit(f"unknown method {method!r}")
    return row


def _gpytorch(X, Y, Xt, Yt, Ft, args, base) -> dict[str, float]:
    import gpytorch
    import torch

    from gpdmp.core.gp_sparse import _kmeans

    torch.set_num_threads(1)
    torch.manual_seed(0)
    mu, sd = X.mean(0), X.std(0)
    Yg = Y[:, :N_JOINTS]
    ym, ys = Yg.mean(0), Yg.std(0)
    tx = torch.tensor((X - mu) / sd)
    ty = torch.tensor(((Yg - ym) / ys).T.copy())  # (4, n): a batch of 4 GPs
    m = min(args.inducing, len(X))
    Z = torch.tensor(_kmeans((X - mu) / sd, m, 0, 25))
    batch = torch.Size([N_JOINTS])

    class SGPR(gpytorch.models.ExactGP):
        def __init__(self, x, y, lik):
            super().__init__(x, y, lik)
            self.mean_module = gpytorch.means.LinearMean(3, batch_shape=batch)
            base_k = gpytorch.kernels.ScaleKernel(
                gpytorch.kernels.RBFKernel(ard_num_dims=3, batch_shape=batch), batch_shape=batch
            )
            self.covar_module = gpytorch.kernels.InducingPointKernel(
                base_k, inducing_points=Z.clone(), likelihood=lik
            )

        def forward(self, x):
            return gpytorch.distributions.MultivariateNormal(
                self.mean_module(x), self.covar_module(x)
            )

    lik = gpytorch.likelihoods.GaussianLikelihood(batch_shape=batch)
    model = SGPR(tx, ty, lik).double()
    lik.double()
    t0 = time.perf_counter()
    model.train()
    lik.train()
    opt = torch.optim.Adam(model.parameters(), lr=0.05)
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(lik, model)
    for _ in range(args.torch_iter):
        opt.zero_grad()
        loss = -mll(model(tx), ty).sum()
        loss.backward()
        opt.step()
    model.eval()
    lik.eval()
    with torch.no_grad(), gpytorch.settings.fast_pred_var():
        model(tx[:2]).mean  # noqa: B018  (the prediction caches are built here)
    fit = time.perf_counter() - t0
    mem = _maxrss_mib() - base
    with torch.no_grad(), gpytorch.settings.fast_pred_var():
        out = model(torch.tensor((Xt - mu) / sd))
        pred = out.mean.numpy().T * ys + ym
        std = out.variance.sqrt().numpy().T * ys
        t0 = time.perf_counter()
        for x in Xt[:200]:
            o = model(torch.tensor(((x - mu) / sd)[None, :]))
            o.mean, o.variance  # noqa: B018
        q_us = (time.perf_counter() - t0) / 200 * 1e6
    err = _errors(pred, Yt[:, :N_JOINTS], Ft[:, :N_JOINTS], goal_only=True)
    return {
        "fit_s": fit,
        "mem_mib": mem,
        "query_us": q_us,
        "std_median": float(np.median(std)),
        **err,
    }


def fmt(v: float, spec: str) -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 3000, 10000, 100000])
    ap.add_argument("--methods", nargs="+", default=["sparse", "exact", "gpytorch"])
    ap.add_argument("--exact-max", type=int, default=3000, help="largest n for the exact GP")
    ap.add_argument("--inducing", type=int, default=None, help="m (default: gpdmp's)")
    ap.add_argument("--subset", type=int, default=None, help="subset size (default: gpdmp's)")
    ap.add_argument("--torch-iter", type=int, default=50, help="Adam steps of GPyTorch")
    ap.add_argument("--torch-max", type=int, default=10000, help="largest n for GPyTorch")
    ap.add_argument(
        "--table", type=Path, default=None, help="only print the table of a --json file"
    )
    ap.add_argument("--json", type=Path, default=None, help="append the rows to this file")
    ap.add_argument("--worker", nargs=2, metavar=("METHOD", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    from gpdmp.core.gp_sparse import DEFAULT_N_INDUCING, DEFAULT_SUBSET_SIZE

    args.inducing = args.inducing or DEFAULT_N_INDUCING
    args.subset = args.subset or DEFAULT_SUBSET_SIZE
    if args.worker:
        print(json.dumps(worker(args.worker[0], int(args.worker[1]), args)))
        return
    if args.table is None:
        print(f"# {machine()}; BLAS and torch single-threaded")
        print(f"# sparse: m = {args.inducing} inducing points, hyperparameters from {args.subset}")
    rows = []
    if args.table:
        rows = [json.loads(line) for line in args.table.read_text().splitlines() if line.strip()]
    for method in [] if args.table else args.methods:
        for n in args.sizes:
            if (method == "exact" and n > args.exact_max) or (
                method == "gpytorch" and n > args.torch_max
            ):
                continue
            cmd = [sys.executable, __file__, "--worker", method, str(n)]
            cmd += ["--inducing", str(args.inducing), "--subset", str(args.subset)]
            cmd += ["--torch-iter", str(args.torch_iter), "--torch-max", str(args.torch_max)]
            proc = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
            if proc.returncode != 0:
                print(f"# {method} n={n} failed: {proc.stderr.strip().splitlines()[-1:]}")
                continue
            row = json.loads(proc.stdout.strip().splitlines()[-1])
            row["method"] = method
            rows.append(row)
            print("# " + json.dumps(row), flush=True)
            if args.json:
                with args.json.open("a") as fh:
                    fh.write(json.dumps(row) + "\n")
    rows.sort(key=lambda r: (r["n"], ["exact", "sparse", "gpytorch"].index(r["method"])))
    exact = {r["n"]: r for r in rows if r["method"] == "exact"}
    print()
    print(
        "| method | n | fit s | query us | nrmse % | latent % | goal latent % | hand mm "
        "| peak MiB | latent error / exact |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        e = exact.get(r["n"])
        rel = ""
        if e is not None and r["method"] != "exact":
            key = "latent" if math.isfinite(r.get("latent", math.nan)) else "goal_latent"
            rel = f"{r[key] / e[key]:.3f}" + ("" if key == "latent" else " (goal)")
        print(
            f"| {r['method']} | {r['n']} | {fmt(r['fit_s'], '.1f')} | {fmt(r['query_us'], '.0f')} "
            f"| {fmt(100 * r['nrmse'], '.3f')} | {fmt(100 * r['latent'], '.3f')} "
            f"| {fmt(100 * r['goal_latent'], '.3f')} | {fmt(r['hand_mm'], '.3f')} "
            f"| {fmt(r['mem_mib'], '.0f')} | {rel} |"
        )


if __name__ == "__main__":
    main()
