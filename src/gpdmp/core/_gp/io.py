"""Validation of saved Gaussian processes: a damaged or edited file is refused at load."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict
from typing import Any

import numpy as np

from gpdmp._io import load_json
from gpdmp.core._gp.checks import _resolve_groups
from gpdmp.core._gp.state import _Group, _Preprocessing
from gpdmp.core.gp_params import MEAN_FUNCTIONS, GPBounds, GPPriors, LogNormalPrior
from gpdmp.core.kernels import SquaredExponential, kernel_from_name
from gpdmp.errors import GPError

FORMAT = "gpdmp.GaussianProcess"
FORMAT_VERSION = 1


def gp_state(gp: Any) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The JSON header and the arrays that :meth:`GaussianProcess.save` writes.

    The kernel's name is recorded (``config["kernel"]``) only when it is not the
    squared exponential, so the files of the default kernel are those of earlier
    versions.
    """
    config: dict[str, Any] = {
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
    }
    if not isinstance(gp.kernel, SquaredExponential):
        config["kernel"] = gp.kernel.name
    meta = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "config": config,
        "single": gp._single,
        "group_names": [g.name for g in gp._groups],
        "jitter": [g.jitter for g in gp._groups],
    }
    pre = gp._pre
    arrays = {
        "X": gp._X,
        "Y": gp._Y,
        "Xn": gp._Xn,
        "Ys": gp._Ys,
        "spread_n": gp._spread_n,
        "x_offset": pre.x_offset,
        "x_scale": pre.x_scale,
        "coef": pre.coef,
        "y_scale": pre.y_scale,
    }
    for i, g in enumerate(gp._groups):
        arrays[f"g{i}_theta"] = g.theta
        arrays[f"g{i}_L"] = np.ascontiguousarray(g.L)
        arrays[f"g{i}_z"] = g.z
        arrays[f"g{i}_alpha"] = g.alpha
    return meta, arrays


def config_options(cfg: Any) -> dict[str, Any]:
    """Constructor keywords of a saved process's ``config`` (GPError on a bad entry)."""
    pri = cfg["priors"]
    priors = None
    if pri is not None:
        priors = GPPriors(
            **{k: (None if v is None else LogNormalPrior(**v)) for k, v in pri.items()}
        )
    for key in ("normalize_x", "standardize", "optimize"):
        if not isinstance(cfg[key], bool):
            raise GPError(f"config {key!r} must be true or false, got {cfg[key]!r}")
    for key in ("n_restarts", "seed", "max_iter"):
        if not isinstance(cfg[key], int) or isinstance(cfg[key], bool):
            raise GPError(f"config {key!r} must be an integer, got {cfg[key]!r}")
    if not isinstance(cfg["groups"], dict) or not isinstance(cfg["mean"], str):
        raise GPError("config 'groups' must be a mapping and 'mean' a name")
    return {
        "groups": {k: list(v) for k, v in cfg["groups"].items()},
        "mean": cfg["mean"],
        "normalize_x": cfg["normalize_x"],
        "standardize": cfg["standardize"],
        "optimize": cfg["optimize"],
        "n_restarts": cfg["n_restarts"],
        "seed": cfg["seed"],
        "bounds": GPBounds(**{k: tuple(v) for k, v in cfg["bounds"].items()}),
        "priors": priors,
        "max_iter": cfg["max_iter"],
        # files written before kernels were selectable hold the squared exponential
        "kernel": kernel_from_name(cfg.get("kernel", SquaredExponential.name)),
    }


def restore_state(gp: Any, meta: Any, arrays: dict[str, np.ndarray], cfg: Any) -> None:
    """Fill an unfitted process with the validated arrays of a saved one."""
    validate_arrays(arrays, meta, cfg)
    gp._X, gp._Y = np.ascontiguousarray(arrays["X"]), np.ascontiguousarray(arrays["Y"])
    gp._Xn, gp._Ys = np.ascontiguousarray(arrays["Xn"]), np.ascontiguousarray(arrays["Ys"])
    gp._spread_n = arrays["spread_n"]
    m = gp._Y.shape[1]
    gp._pre = _Preprocessing(
        arrays["x_offset"],
        arrays["x_scale"],
        cfg["mean"],
        arrays["coef"].reshape(-1, m),
        arrays["y_scale"],
    )
    gp._single = bool(meta["single"])
    gp._groups = []
    cols = _resolve_groups(gp.groups, m)
    for i, name in enumerate(meta["group_names"]):
        g = _Group(name, cols[name], arrays[f"g{i}_theta"], gp.kernel)
        g.L = np.asfortranarray(arrays[f"g{i}_L"])
        g.z = np.ascontiguousarray(arrays[f"g{i}_z"].reshape(len(gp._X), -1))
        g.alpha = np.ascontiguousarray(arrays[f"g{i}_alpha"].reshape(len(gp._X), -1))
        g.jitter = float(meta["jitter"][i])
        gp._groups.append(g)
    validate_consistency(gp)


def validate_arrays(arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any], cfg: Any) -> None:
    """Shapes, finiteness and signs of a saved process's arrays (GPError naming the first fault)."""
    for k, v in arrays.items():
        if not isinstance(v, np.ndarray) or v.dtype.kind not in "fiu":
            raise GPError(f"array {k!r} is not numeric")
        if not np.all(np.isfinite(v)):
            raise GPError(f"array {k!r} contains NaN or inf")
    X, Y = arrays["X"], arrays["Y"]
    if X.ndim != 2 or Y.ndim != 2 or len(X) != len(Y) or len(X) < 1 or X.shape[1] < 1:
        raise GPError(f"X {X.shape} and Y {Y.shape} must be (n, D) and (n, m)")
    n, D = X.shape
    m = Y.shape[1]
    if m < 1:
        raise GPError("Y has no outputs")
    p = MEAN_FUNCTIONS[cfg["mean"]](D) if cfg["mean"] in MEAN_FUNCTIONS else -1
    expect = {
        "Xn": (n, D),
        "Ys": (n, m),
        "spread_n": (D,),
        "x_offset": (D,),
        "x_scale": (D,),
        "coef": (p, m),
        "y_scale": (m,),
    }
    for k, shape in expect.items():
        if arrays[k].shape != shape:
            raise GPError(f"array {k!r} has shape {arrays[k].shape}, expected {shape}")
    for k in ("x_scale", "y_scale", "spread_n"):
        if not np.all(arrays[k] > 0):
            raise GPError(f"array {k!r} must be positive, got {arrays[k].tolist()}")
    names = meta["group_names"]
    jit = meta["jitter"]
    if not isinstance(names, list) or not isinstance(jit, list) or len(names) != len(jit):
        raise GPError("group_names and jitter must be lists of the same length")
    if not isinstance(meta["single"], bool):
        raise GPError(f"'single' must be true or false, got {meta['single']!r}")
    cols = _resolve_groups({k: list(v) for k, v in cfg["groups"].items()}, m)
    if sorted(names) != sorted(cols) or len(set(names)) != len(names):
        raise GPError(f"group_names {names} do not match the groups {sorted(cols)}")
    for i, name in enumerate(names):
        j = jit[i]
        if not isinstance(j, (int, float)) or isinstance(j, bool) or not (0.0 <= j < math.inf):
            raise GPError(f"jitter of group {name!r} must be a finite number >= 0, got {j!r}")
        mg = cols[name].size
        theta = arrays[f"g{i}_theta"]
        if theta.shape != (D + 2,) or not np.all(np.abs(theta) < 300.0):
            raise GPError(
                f"g{i}_theta must be {D + 2} log-hyperparameters of moderate size, got {theta}"
            )
        L = arrays[f"g{i}_L"]
        if L.shape != (n, n):
            raise GPError(f"g{i}_L has shape {L.shape}, expected ({n}, {n})")
        for r in range(0, n, 1024):  # in row blocks: no n x n temporary
            if np.any(np.triu(L[r : r + 1024], r + 1)):
                raise GPError(f"g{i}_L is not lower-triangular")
        if not np.all(np.diagonal(L) > 0):
            raise GPError(f"g{i}_L does not have a positive diagonal")
        for k in ("z", "alpha"):
            if arrays[f"g{i}_{k}"].size != n * mg:
                raise GPError(f"g{i}_{k} has {arrays[f'g{i}_{k}'].size} values, expected {n * mg}")


#: Relative tolerance of the load-time consistency checks (rounding is ~1e-13).
_CONSISTENCY_RTOL = 1e-6


def validate_consistency(gp: Any) -> None:
    """The saved arrays must agree with each other (an edited file is refused).

    Checked: the normalised inputs and scaled outputs against the raw data; for every
    group, the factor against the kernel (the diagonal, and a few rows, of L L^T =
    K + (sn^2 + jitter) I) and ``z``/``alpha`` against the factor (residuals of
    ``L z = Ys`` and ``L^T alpha = z``). O(n^2) per group and output.
    """
    pre = gp._pre
    tol = _CONSISTENCY_RTOL

    def close(name: str, a: np.ndarray, b: np.ndarray, scale: np.ndarray | float) -> None:
        if not np.all(np.abs(a - b) <= tol * (np.abs(scale) + 1e-300) + 1e-12):
            raise GPError(f"{name} does not match the rest of the file (edited or damaged)")

    Xn = pre.xn(gp._X)
    close("Xn", gp._Xn, Xn, np.abs(gp._X).max(axis=0) / pre.x_scale + np.abs(Xn))
    Ys = pre.ys(gp._Xn, gp._Y)
    close("Ys", gp._Ys, Ys, (np.abs(gp._Y).max(axis=0) + 1.0) / pre.y_scale)
    n = len(gp._X)
    rows = np.unique(np.linspace(0, n - 1, min(n, 4)).astype(int))
    for g in gp._groups:
        L = g.L
        diag = g.sf2 + g.sn2 + g.jitter
        row2 = np.einsum("ij,ij->i", L, L)
        close(f"the factor of group {g.name!r}", row2, diag, diag)
        K = g.kernel(gp._Xn[rows], gp._Xn)
        K[np.arange(len(rows)), rows] += g.sn2 + g.jitter
        close(f"the factor of group {g.name!r}", L[rows] @ L.T, K, diag)
        Yg = gp._Ys[:, g.cols]
        # residual bounds by Cauchy-Schwarz (|L_i . z| <= |L_i| |z|): no |L| temporary
        zn = np.sqrt(np.einsum("ij,ij->j", g.z, g.z))
        an = np.sqrt(np.einsum("ij,ij->j", g.alpha, g.alpha))
        col = np.sqrt(np.einsum("ij,ij->j", L, L))
        close(f"z of group {g.name!r}", L @ g.z, Yg, np.sqrt(row2)[:, None] * zn + np.abs(Yg))
        close(f"alpha of group {g.name!r}", L.T @ g.alpha, g.z, col[:, None] * an)


def split_header(arrays: Mapping[str, np.ndarray], where: str) -> tuple[Any, dict[str, np.ndarray]]:
    """The JSON header of a saved GP (its ``meta`` array) and the other arrays; else GPError."""
    arrays = dict(arrays)
    try:
        meta_text = arrays.pop("meta")
        if meta_text.ndim != 0 or meta_text.dtype.kind != "U":
            raise GPError("its 'meta' array is not a JSON text")
        meta = load_json(str(meta_text), error_cls=GPError, what="Gaussian process header")
    except (KeyError, ValueError) as exc:
        raise GPError(f"cannot read Gaussian process file {where!r}: {exc}") from None
    return meta, arrays
