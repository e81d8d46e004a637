"""The vectorized rollout: the forcing at every sample and the IIR filter of the linear part."""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from gpdmp.core.dmp.basis import _basis, _features
from gpdmp.core.dmp.checks import _readonly
from gpdmp.core.dmp.integrators import _Discretization
from gpdmp.errors import DMPError

#: Most steps one rollout (:meth:`DMP.trajectory`, :meth:`DMP.rollout`,
#: :meth:`DMPRunner.run`) may produce: ``t_end / dt`` above it is a DMPError, never a
#: huge allocation. One million steps is 1000 s at 1 kHz (the experiment's movements
#: are about 150 steps); a rollout needs about 100 bytes per step and joint.
MAX_ROLLOUT_STEPS: int = 1_000_000
_MAX_STEPS = MAX_ROLLOUT_STEPS
_MAX_CACHED_POINTS = 5000  # rollout features cached up to this many samples
_FEATURE_CHUNK = 65536  # longer rollouts compute their forcing in chunks of this many samples


def _step_count(t_end: float, dt: float) -> int:
    """``round(t_end / dt)``, checked to be 1 .. :data:`MAX_ROLLOUT_STEPS` (else DMPError)."""
    steps = t_end / dt  # inf for a subnormal dt: refused below, never round(inf)
    if not math.isfinite(steps) or steps > MAX_ROLLOUT_STEPS + 0.5:
        raise DMPError(
            f"t_end / dt = {t_end:.6g} s / {dt:.6g} s = {steps:.3g} steps is more than the "
            f"{MAX_ROLLOUT_STEPS} steps a rollout may have (gpdmp.core.dmp.MAX_ROLLOUT_STEPS): "
            "use a larger dt or a shorter t_end"
        )
    n_steps = round(steps)
    if n_steps < 1:
        raise DMPError(f"t_end={t_end:.6g} s is shorter than one step dt={dt:.6g} s")
    return n_steps


class _SeedableCache:
    """An LRU cache like :func:`functools.lru_cache` that can also be given values.

    :func:`_fit_operator` computes the features of the demonstration's own time
    grid anyway; it hands them to the rollout cache, so the first rollout after
    a fit at the demo's rate and duration does not compute them again.
    """

    def __init__(self, fn: Callable[..., Any], maxsize: int) -> None:
        self.__wrapped__ = fn
        self.__doc__ = fn.__doc__
        self._maxsize = maxsize
        self._data: OrderedDict[tuple, Any] = OrderedDict()
        self._lock = threading.Lock()

    def __call__(self, *key: Any) -> Any:
        with self._lock:
            if key in self._data:
                self._data.move_to_end(key)
                return self._data[key]
        value = self.__wrapped__(*key)
        self.seed(key, value)
        return value

    def seed(self, key: tuple, value: Any) -> None:
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self._maxsize:
                self._data.popitem(last=False)

    def cache_clear(self) -> None:
        with self._lock:
            self._data.clear()


def _compute_rollout_features(
    n_points: int, r: float, alpha_x: float, n_basis: int, euler: bool
) -> tuple[np.ndarray, np.ndarray]:
    k = np.arange(n_points)
    x = (1.0 - alpha_x * r) ** k if euler else np.exp(-alpha_x * r * k)
    centres, widths = _basis(n_basis, alpha_x)
    return _readonly(_features(x, centres, widths)), _readonly(x)


_rollout_features_cached = _SeedableCache(_compute_rollout_features, maxsize=16)


def _rollout_features(
    n_points: int, r: float, alpha_x: float, n_basis: int, euler: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Features (K, N) and phases (K,) at ``n_points`` samples ``r`` of scaled time apart.

    Cached for rollouts up to 5000 samples (same rate and duration again: only a
    matrix product is left).
    """
    if n_points <= _MAX_CACHED_POINTS:
        return _rollout_features_cached(n_points, r, alpha_x, n_basis, euler)
    return _rollout_features_cached.__wrapped__(n_points, r, alpha_x, n_basis, euler)


def _rollout_forcing(
    n_points: int, r: float, alpha_x: float, weights: np.ndarray, euler: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Forcing (K, D) and phases (K,) at ``n_points`` samples ``r`` of scaled time apart.

    Up to :data:`_MAX_CACHED_POINTS` samples through the cached features; longer
    rollouts in chunks, so that memory stays O(K D), never the (K, N) feature matrix.
    """
    n_basis = weights.shape[0]
    if n_points <= _MAX_CACHED_POINTS:
        phi, x = _rollout_features(n_points, r, alpha_x, n_basis, euler)
        return phi @ weights, x
    k = np.arange(n_points)
    x = (1.0 - alpha_x * r) ** k if euler else np.exp(-alpha_x * r * k)
    centres, widths = _basis(n_basis, alpha_x)
    f = np.empty((n_points, weights.shape[1]))
    for i in range(0, n_points, _FEATURE_CHUNK):
        sl = slice(i, i + _FEATURE_CHUNK)
        f[sl] = _features(x[sl], centres, widths) @ weights
    return f, _readonly(x)


def _linear_rollout(
    disc: _Discretization, u: np.ndarray, y0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Run ``s_{k+1} = A s_k + w_k`` for every joint at once, as an IIR filter.

    ``w_k = G0 u_k + Gh u_{k+1/2} + G1 u_{k+1}``; ``u`` holds the input at every
    tick, or at every half tick when the integrator uses the midpoint. By
    Cayley-Hamilton each row q of s obeys ``q_{k+2} = tr q_{k+1} - det q_k + v_k``
    with ``v_k = e^T w_{k+1} + e^T (A - tr I) w_k``, a short FIR of ``u``;
    :func:`scipy.signal.lfilter` runs the recursion in C. Returns y and z, (K+1, D),
    starting at rest at ``y0``.
    """
    a, tr, det, taps = disc.a, disc.tr, disc.det, disc.taps
    g0, gh, g1 = disc.g0, disc.gh, disc.g1
    n_dims = u.shape[1]
    if disc.uses_midpoint:
        n_steps = (u.shape[0] - 1) // 2
        # taps on u_k, u_{k+1/2}, u_{k+1}, u_{k+3/2}, u_{k+2}
        stride = 2
        w0 = np.outer(g0, u[0]) + np.outer(gh, u[1]) + np.outer(g1, u[2])
    else:
        n_steps = u.shape[0] - 1
        stride = 1
        w0 = np.outer(g0, u[0]) + np.outer(g1, u[1])
    q = np.empty((n_steps + 1, 2, n_dims))
    q[0, 0] = y0
    q[0, 1] = 0.0
    q[1] = a @ q[0] + w0
    if n_steps >= 2:
        s0, s1 = u.strides
        n_taps = taps.shape[1]
        windows = np.lib.stride_tricks.as_strided(
            u, shape=(n_steps - 1, n_taps, n_dims), strides=(stride * s0, s0, s1), writeable=False
        )
        v = (taps @ windows).reshape(n_steps - 1, 2 * n_dims)
        zi = np.stack([tr * q[1] - det * q[0], -det * q[1]]).reshape(2, 2 * n_dims)
        # imported here: `import scipy.signal` costs ~0.8 s (it pulls scipy.stats)
        from scipy.signal import lfilter

        out = lfilter([1.0], [1.0, -tr, det], v, axis=0, zi=zi)[0]
        q[2:] = out.reshape(n_steps - 1, 2, n_dims)
    return np.ascontiguousarray(q[:, 0]), np.ascontiguousarray(q[:, 1])
