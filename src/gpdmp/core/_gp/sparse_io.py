"""Saving and loading the sparse Gaussian process (``.npz``, validated at load)."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from typing import Any

import numpy as np

from gpdmp.core._gp.checks import _not_absurd, _resolve_groups
from gpdmp.core._gp.io import config_options
from gpdmp.core._gp.sparse_state import _SGroup, _statistics
from gpdmp.core._gp.state import _Preprocessing
from gpdmp.core.gp_params import MEAN_FUNCTIONS
from gpdmp.core.kernels import SquaredExponential
from gpdmp.errors import GPError

FORMAT = "gpdmp.SparseGaussianProcess"
FORMAT_VERSION = 1
#: Relative tolerance of the load-time recomputation of the sufficient statistics.
_CONSISTENCY_RTOL = 1e-6


def sparse_config(gp: Any) -> dict[str, Any]:
    """The ``config`` of a saved sparse process (the kernel's name unless the default)."""
    cfg = {
        "groups": {g.name: g.cols.tolist() for g in gp._groups},
        "mean": gp.mean,
        "normalize_x": gp.normalize_x,
        "standardize": gp.standardize,
        "optimize": gp.optimize,
        "n_restarts": gp.n_restarts,
        "seed": gp.seed,
        "bounds": asdict(gp.bounds),
        "priors": None if gp.priors is None else asdict(gp.priors),
        "max_iter": gp.max_iter,
        "n_inducing": gp.n_inducing,
        "subset_size": gp.subset_size,
        "kmeans_iter": gp.kmeans_iter,
    }
    if not isinstance(gp.kernel, SquaredExponential):
        cfg["kernel"] = gp.kernel.name
    return cfg


def sparse_npz_arrays(gp: Any) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` file (``meta`` is the JSON header)."""
    meta = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "config": sparse_config(gp),
        "single": gp._single,
        "group_names": [g.name for g in gp._groups],
        "jitter": [g.jitter for g in gp._groups],
        "n_iter": gp._n_iter,
    }
    arrays = {
        "X": gp._X,
        "Y": gp._Y,
        "Z": gp._Z,
        "x_offset": gp._pre.x_offset,
        "x_scale": gp._pre.x_scale,
        "coef": gp._pre.coef,
        "y_scale": gp._pre.y_scale,
    }
    for i, g in enumerate(gp._groups):
        arrays[f"g{i}_theta"] = g.theta
        arrays[f"g{i}_P"] = np.ascontiguousarray(g.P)
        arrays[f"g{i}_b"] = g.b
    return {"meta": np.array(json.dumps(meta)), **arrays}


def _check_arrays(arrays: dict[str, np.ndarray], cfg: Any, n_inducing: int) -> tuple[int, int]:
    """Types, shapes and signs of the saved arrays; (D, p) on success."""
    for k, v in arrays.items():
        if not isinstance(v, np.ndarray) or v.dtype.kind not in "fiu":
            raise GPError(f"array {k!r} is not numeric")
        if not np.all(np.isfinite(v)):
            raise GPError(f"array {k!r} contains NaN or inf")
    X, Y, Z = arrays["X"], arrays["Y"], arrays["Z"]
    if X.ndim != 2 or Y.ndim != 2 or len(X) != len(Y) or len(X) < 2 or X.shape[1] < 1:
        raise GPError(f"X {X.shape} and Y {Y.shape} must be (n, D) and (n, m)")
    n, D = X.shape
    m_out = Y.shape[1]
    if m_out < 1:
        raise GPError("Y has no outputs")
    if Z.ndim != 2 or Z.shape[1] != D or not 1 <= len(Z) <= min(n, n_inducing):
        raise GPError(f"Z has shape {Z.shape}, expected (m, {D}) with 1 <= m <= {n_inducing}")
    if cfg["mean"] not in MEAN_FUNCTIONS:
        raise GPError(f"unknown mean function {cfg['mean']!r}")
    p = MEAN_FUNCTIONS[cfg["mean"]](D)
    for k, shape in {
        "x_offset": (D,),
        "x_scale": (D,),
        "coef": (p, m_out),
        "y_scale": (m_out,),
    }.items():
        if arrays[k].shape != shape:
            raise GPError(f"array {k!r} has shape {arrays[k].shape}, expected {shape}")
    for k in ("x_scale", "y_scale"):
        if not np.all(arrays[k] > 0):
            raise GPError(f"array {k!r} must be positive, got {arrays[k].tolist()}")
    _not_absurd("X", X)
    _not_absurd("Y", Y)
    return D, p


def _check_meta(meta: dict[str, Any], cols: dict[str, np.ndarray]) -> int:
    """The group names, jitters and iteration count of the header; n_iter."""
    names, jit = meta["group_names"], meta["jitter"]
    if not isinstance(names, list) or not isinstance(jit, list) or len(names) != len(jit):
        raise GPError("group_names and jitter must be lists of the same length")
    if sorted(names) != sorted(cols) or len(set(names)) != len(names):
        raise GPError(f"group_names {names} do not match the groups {sorted(cols)}")
    for name, j in zip(names, jit, strict=True):
        if not isinstance(j, (int, float)) or isinstance(j, bool) or not 0.0 < j < math.inf:
            raise GPError(f"jitter of group {name!r} must be a finite number > 0, got {j!r}")
    n_iter = meta.get("n_iter", 0)
    if not isinstance(n_iter, int) or isinstance(n_iter, bool) or n_iter < 0:
        raise GPError(f"n_iter must be an integer >= 0, got {n_iter!r}")
    return n_iter


def _restore_group(
    gp: Any, i: int, name: str, cols: np.ndarray, arrays: dict[str, Any], jitter: float
) -> None:
    """One group from its saved theta, P and b; P and b are recomputed and compared."""
    D, m = gp._X.shape[1], len(gp._Z)
    theta = arrays[f"g{i}_theta"].astype(float)
    if theta.shape != (D + 2,) or not np.all(np.abs(theta) < 300.0):
        raise GPError(
            f"g{i}_theta must be {D + 2} log-hyperparameters of moderate size, got {theta}"
        )
    g = _SGroup(name, cols, theta, gp.kernel)
    P, b = arrays[f"g{i}_P"].astype(float), arrays[f"g{i}_b"].astype(float)
    if P.shape != (m, m) or b.shape != (m, g.cols.size):
        raise GPError(f"g{i}_P or g{i}_b has the wrong shape")
    gp._factor_uu(g, float(jitter))
    P2, b2 = _statistics(g, gp._Z, gp._Xn, gp._Ys[:, g.cols])
    scale = float(np.max(np.abs(np.diag(P2)))) + 1.0
    if not np.all(np.abs(P - P2) <= _CONSISTENCY_RTOL * scale):
        raise GPError(f"g{i}_P does not match the data (edited or damaged)")
    bscale = float(np.max(np.abs(b2))) + 1.0
    if not np.all(np.abs(b - b2) <= _CONSISTENCY_RTOL * bscale):
        raise GPError(f"g{i}_b does not match the data (edited or damaged)")
    g.P, g.b = np.asfortranarray(P), np.ascontiguousarray(b)
    gp._finish_group(g)
    gp._groups.append(g)


def rebuild_sparse(cls: Any, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> Any:
    """A fitted sparse process from a validated header and arrays (GPError otherwise)."""
    from gpdmp.core.gp import _blas_limit

    cfg = meta["config"]
    for key in ("n_inducing", "subset_size", "kmeans_iter"):
        if not isinstance(cfg[key], int) or isinstance(cfg[key], bool):
            raise GPError(f"config {key!r} must be an integer, got {cfg[key]!r}")
    if not isinstance(meta["single"], bool):
        raise GPError(f"'single' must be true or false, got {meta['single']!r}")
    opts = config_options(cfg)
    gp = cls(
        n_inducing=cfg["n_inducing"],
        subset_size=cfg["subset_size"],
        kmeans_iter=cfg["kmeans_iter"],
        **opts,
    )
    _, p = _check_arrays(arrays, cfg, gp.n_inducing)
    X, Y = arrays["X"], arrays["Y"]
    cols = _resolve_groups(gp.groups, Y.shape[1])
    gp._n_iter = _check_meta(meta, cols)
    gp._X, gp._Y = np.ascontiguousarray(X, dtype=float), np.ascontiguousarray(Y, dtype=float)
    gp._Z = np.ascontiguousarray(arrays["Z"], dtype=float)
    gp._pre = _Preprocessing(
        arrays["x_offset"].astype(float),
        arrays["x_scale"].astype(float),
        cfg["mean"],
        arrays["coef"].astype(float).reshape(p, Y.shape[1]),
        arrays["y_scale"].astype(float),
    )
    gp._single = meta["single"]
    gp._Xn = gp._pre.xn(gp._X)
    gp._Ys = gp._pre.ys(gp._Xn, gp._Y)
    gp._groups = []
    with _blas_limit(len(X)):
        for i, name in enumerate(meta["group_names"]):
            _restore_group(gp, i, name, cols[name], arrays, meta["jitter"][i])
    gp._fitted = True
    gp._build_fast()
    bad = gp._nonfinite_state()
    if bad:
        raise GPError(f"non-finite {bad}")
    return gp
