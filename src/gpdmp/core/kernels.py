"""Covariance functions (kernels) of the Gaussian processes, with log-space parameters.

A :class:`Kernel` gives the covariance matrix ``k(A, B)``, its diagonal ``diag(A)``,
the derivatives of ``k(A, A)`` with respect to its parameters ``theta`` (natural
logarithms of the positive parameters, as in scikit-learn's
``sklearn.gaussian_process.kernels``) and the box ``bounds`` of ``theta``. Kernels
compose: ``k1 + k2`` is a :class:`Sum` and ``k1 * k2`` a :class:`Product`.

The Gaussian processes of :mod:`gpdmp.core.gp` and :mod:`gpdmp.core.gp_sparse` take
an :class:`ARDKernel`: a stationary kernel ``sf^2 f(r^2)`` of the scaled squared
distance ``r^2 = sum_d (a_d - b_d)^2 / l_d^2``, with the signal deviation ``sf`` and
one lengthscale per input dimension (the noise ``sn`` is the process's own). Two are
provided:

- :class:`SquaredExponential` (the default, paper eq. 2): ``f(r^2) = exp(-r^2 / 2)``;
- :class:`Matern52`: ``f(r^2) = (1 + sqrt(5) r + 5 r^2 / 3) exp(-sqrt(5) r)``
  (Rasmussen & Williams 2006, eq. 4.17), twice differentiable sample paths.

An ARD kernel is written by its profile ``f`` and its slope ``h = -2 df/d(r^2)``:
``d k / d log l_d = sf^2 h(r^2) (a_d - b_d)^2 / l_d^2`` and
``d k / d a_d = -sf^2 h(r^2) (a_d - b_d) / l_d^2`` (for the squared exponential
``h = f``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np
from scipy.spatial.distance import cdist

from gpdmp.errors import GPError

__all__ = [
    "KERNELS",
    "ARDKernel",
    "Kernel",
    "Matern52",
    "Product",
    "SquaredExponential",
    "Sum",
    "kernel_from_name",
    "se_kernel",
]


def se_kernel(
    A: np.ndarray, B: np.ndarray, signal_std: float, lengthscales: np.ndarray
) -> np.ndarray:
    """ARD squared-exponential covariance without the noise term (paper eq. 2).

    Parameters
    ----------
    A : ndarray, shape (p, D)
    B : ndarray, shape (q, D)
    signal_std : float
        sf.
    lengthscales : ndarray, shape (D,)
        l_1..l_D in the units of ``A`` and ``B``.

    Returns
    -------
    ndarray, shape (p, q)
        ``sf^2 exp(-1/2 sum_d (a_d - b_d)^2 / l_d^2)``.
    """
    ell = np.asarray(lengthscales, dtype=float)
    r2 = cdist(A / ell, B / ell, metric="sqeuclidean")
    np.multiply(r2, -0.5, out=r2)
    np.exp(r2, out=r2)
    r2 *= signal_std * signal_std
    return r2


def _sqdiff(X: np.ndarray) -> np.ndarray:
    """Per-dimension squared differences of the rows of X, shape (D, n, n)."""
    Xt = np.ascontiguousarray(X.T)
    D2 = Xt[:, :, None] - Xt[:, None, :]
    D2 *= D2
    return D2


def _as_points(name: str, A: Any) -> np.ndarray:
    arr = np.asarray(A, dtype=float)
    if arr.ndim != 2:
        raise GPError(f"{name} must be a 2-D array (n_points, n_inputs), got shape {arr.shape}")
    return arr


class Kernel(ABC):
    """A covariance function with log-space parameters ``theta``.

    Subclasses implement :meth:`__call__`, :meth:`diag`, :meth:`gradient`, the
    ``theta`` property (get and set) and ``bounds``.
    """

    #: Name recorded in saved files.
    name: ClassVar[str] = ""

    @abstractmethod
    def __call__(self, A: Any, B: Any = None) -> np.ndarray:
        """Covariance matrix ``k(A, B)``, shape (p, q); ``B=None`` means ``B = A``."""

    @abstractmethod
    def diag(self, A: Any) -> np.ndarray:
        """``k(a, a)`` for every row a of A, shape (p,) (the diagonal of ``k(A, A)``)."""

    @abstractmethod
    def gradient(self, A: Any) -> np.ndarray:
        """Derivatives ``d k(A, A) / d theta_i``, shape (len(theta), p, p)."""

    @property
    @abstractmethod
    def theta(self) -> np.ndarray:
        """The parameters in log space, shape (k,)."""

    @theta.setter
    @abstractmethod
    def theta(self, value: np.ndarray) -> None: ...

    @property
    @abstractmethod
    def bounds(self) -> np.ndarray:
        """Box bounds of ``theta`` in log space, shape (k, 2) (lower, upper)."""

    def clone_with_theta(self, theta: Any) -> Kernel:
        """A copy of this kernel with the log-space parameters ``theta``."""
        import copy

        new = copy.deepcopy(self)
        new.theta = np.asarray(theta, dtype=float)
        return new

    def __add__(self, other: Kernel) -> Sum:
        return Sum(self, other)

    def __mul__(self, other: Kernel) -> Product:
        return Product(self, other)


class _Pair(Kernel):
    """Two kernels whose parameters are concatenated (``k1`` first)."""

    def __init__(self, k1: Kernel, k2: Kernel) -> None:
        if not (isinstance(k1, Kernel) and isinstance(k2, Kernel)):
            raise GPError("kernels combine only with kernels")
        self.k1, self.k2 = k1, k2

    @property
    def theta(self) -> np.ndarray:
        return np.concatenate([self.k1.theta, self.k2.theta])

    @theta.setter
    def theta(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=float)
        k = len(self.k1.theta)
        if value.shape != (k + len(self.k2.theta),):
            raise GPError(f"theta must have {k + len(self.k2.theta)} values, got {value.shape}")
        self.k1.theta, self.k2.theta = value[:k], value[k:]

    @property
    def bounds(self) -> np.ndarray:
        return np.vstack([self.k1.bounds, self.k2.bounds])


class Sum(_Pair):
    """``k1(A, B) + k2(A, B)``."""

    name = "sum"

    def __call__(self, A: Any, B: Any = None) -> np.ndarray:
        return self.k1(A, B) + self.k2(A, B)

    def diag(self, A: Any) -> np.ndarray:
        return self.k1.diag(A) + self.k2.diag(A)

    def gradient(self, A: Any) -> np.ndarray:
        return np.concatenate([self.k1.gradient(A), self.k2.gradient(A)])

    def __repr__(self) -> str:
        return f"{self.k1!r} + {self.k2!r}"


class Product(_Pair):
    """``k1(A, B) * k2(A, B)`` (elementwise)."""

    name = "product"

    def __call__(self, A: Any, B: Any = None) -> np.ndarray:
        return self.k1(A, B) * self.k2(A, B)

    def diag(self, A: Any) -> np.ndarray:
        return self.k1.diag(A) * self.k2.diag(A)

    def gradient(self, A: Any) -> np.ndarray:
        K1, K2 = self.k1(A), self.k2(A)
        return np.concatenate([self.k1.gradient(A) * K2, K1 * self.k2.gradient(A)])

    def __repr__(self) -> str:
        return f"({self.k1!r}) * ({self.k2!r})"


class ARDKernel(Kernel):
    """Stationary kernel ``sf^2 f(r^2)``, ``r^2 = sum_d (a_d - b_d)^2 / l_d^2``.

    Parameters
    ----------
    signal_std : float
        sf, the signal standard deviation (output units).
    lengthscales : float or sequence of float
        l_1..l_D in input units (one value: one input dimension).
    signal_std_bounds, lengthscale_bounds : (float, float)
        Bounds of sf and of every l_d (``bounds`` holds their logarithms).

    Notes
    -----
    ``theta = [log sf, log l_1, ..., log l_D]``. The Gaussian processes use the
    kernel's form only: they fit sf and the lengthscales per output group (within
    :class:`~gpdmp.core.gp.GPBounds`) and evaluate :meth:`with_params` copies.
    Subclasses define the profile :meth:`profile` and its slope :meth:`slope`.
    """

    def __init__(
        self,
        signal_std: float = 1.0,
        lengthscales: Any = 1.0,
        *,
        signal_std_bounds: tuple[float, float] = (1e-3, 1e3),
        lengthscale_bounds: tuple[float, float] = (1e-2, 1e3),
    ) -> None:
        ell = np.atleast_1d(np.asarray(lengthscales, dtype=float)).ravel()
        values = np.concatenate([[float(signal_std)], ell])
        if ell.size == 0 or not np.all(np.isfinite(values)) or not np.all(values > 0):
            raise GPError(
                f"{type(self).__name__}: signal_std and lengthscales must be finite and > 0, "
                f"got {signal_std}, {ell.tolist()}"
            )
        for what, (lo, hi) in (
            ("signal_std", signal_std_bounds),
            ("lengthscale", lengthscale_bounds),
        ):
            if not (0.0 < float(lo) <= float(hi) < math.inf):
                raise GPError(f"{what}_bounds must satisfy 0 < lower <= upper < inf, got {lo, hi}")
        self.signal_std = float(signal_std)
        self.lengthscales = ell
        self.signal_std_bounds = (float(signal_std_bounds[0]), float(signal_std_bounds[1]))
        self.lengthscale_bounds = (float(lengthscale_bounds[0]), float(lengthscale_bounds[1]))

    # ------------------------------------------------------------------ the profile

    @staticmethod
    @abstractmethod
    def profile(r2: np.ndarray) -> np.ndarray:
        """``f(r^2)`` (``k / sf^2``), computed in place in ``r2`` (which it returns)."""

    @staticmethod
    @abstractmethod
    def slope(r2: np.ndarray) -> np.ndarray:
        """``h(r^2) = -2 df/d(r^2)`` (a new array)."""

    # ------------------------------------------------------------------ parameters

    @property
    def theta(self) -> np.ndarray:
        return np.log(np.concatenate([[self.signal_std], self.lengthscales]))

    @theta.setter
    def theta(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=float)
        if value.shape != (1 + self.lengthscales.size,):
            raise GPError(f"theta must have {1 + self.lengthscales.size} values, got {value.shape}")
        self.signal_std = math.exp(value[0])
        self.lengthscales = np.exp(value[1:])

    @property
    def bounds(self) -> np.ndarray:
        ls = np.tile(np.log(self.lengthscale_bounds), (self.lengthscales.size, 1))
        return np.vstack([np.log(self.signal_std_bounds), ls])

    def with_params(self, signal_std: float, lengthscales: np.ndarray) -> ARDKernel:
        """A kernel of the same kind and bounds with these parameters."""
        new = object.__new__(type(self))
        new.signal_std = float(signal_std)
        new.lengthscales = np.asarray(lengthscales, dtype=float)
        new.signal_std_bounds = self.signal_std_bounds
        new.lengthscale_bounds = self.lengthscale_bounds
        return new

    # ------------------------------------------------------------------ values

    def _r2(self, A: Any, B: Any) -> np.ndarray:
        A = _as_points("A", A)
        B = A if B is None else _as_points("B", B)
        ell = self.lengthscales
        return cdist(A / ell, B / ell, metric="sqeuclidean")

    def unit(self, A: Any, B: Any = None) -> np.ndarray:
        """``k(A, B) / sf^2``: the correlation, shape (p, q)."""
        return self.profile(self._r2(A, B))

    def __call__(self, A: Any, B: Any = None) -> np.ndarray:
        K = self.profile(self._r2(A, B))
        K *= self.signal_std * self.signal_std
        return K

    def diag(self, A: Any) -> np.ndarray:
        return np.full(len(_as_points("A", A)), self.signal_std * self.signal_std)

    def slope_matrix(self, A: Any, B: Any = None) -> np.ndarray:
        """``sf^2 h(r^2)`` between A and B: ``d k / d a_d = -slope (a_d - b_d) / l_d^2``."""
        H = self.slope(self._r2(A, B))
        H *= self.signal_std * self.signal_std
        return H

    def gradient(self, A: Any) -> np.ndarray:
        A = _as_points("A", A)
        D2 = _sqdiff(A)
        K = self(A)
        H = self.slope_matrix(A)
        out = np.empty((1 + len(D2), len(A), len(A)))
        out[0] = 2.0 * K
        out[1:] = H[None] * D2 / (self.lengthscales**2)[:, None, None]
        return out

    def gram_from_sqdiff(
        self, w: np.ndarray, sf2: float, D2: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``k(X, X)`` and ``sf^2 h`` from the squared differences D2 (D, n, n) of X.

        ``w = -1 / (2 l_d^2)``; the optimizer's inner loop. The second array is the
        first itself when ``h = f`` (squared exponential).
        """
        n = D2.shape[1]
        r2 = ((-2.0 * w) @ D2.reshape(len(w), -1)).reshape(n, n)
        H = self.slope(r2)
        H *= sf2
        K = self.profile(r2)
        K *= sf2
        return K, H

    def __repr__(self) -> str:
        ls = ", ".join(f"{v:.3g}" for v in self.lengthscales)
        return f"{type(self).__name__}(signal_std={self.signal_std:.3g}, lengthscales=[{ls}])"


class SquaredExponential(ARDKernel):
    """ARD squared exponential ``sf^2 exp(-r^2 / 2)`` (paper eq. 2); the default."""

    name = "squared_exponential"

    @staticmethod
    def profile(r2: np.ndarray) -> np.ndarray:
        np.multiply(r2, -0.5, out=r2)
        np.exp(r2, out=r2)
        return r2

    @staticmethod
    def slope(r2: np.ndarray) -> np.ndarray:
        return SquaredExponential.profile(np.array(r2, dtype=float))

    def __call__(self, A: Any, B: Any = None) -> np.ndarray:
        A = _as_points("A", A)
        return se_kernel(
            A, A if B is None else _as_points("B", B), self.signal_std, self.lengthscales
        )

    def unit(self, A: Any, B: Any = None) -> np.ndarray:
        A = _as_points("A", A)
        return se_kernel(A, A if B is None else _as_points("B", B), 1.0, self.lengthscales)

    def slope_matrix(self, A: Any, B: Any = None) -> np.ndarray:
        return self(A, B)

    def gram_from_sqdiff(
        self, w: np.ndarray, sf2: float, D2: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        n = D2.shape[1]
        K = (w @ D2.reshape(len(w), -1)).reshape(n, n)  # -r^2 / 2
        np.exp(K, out=K)
        K *= sf2
        return K, K


_SQRT5 = math.sqrt(5.0)


class Matern52(ARDKernel):
    """ARD Matern 5/2 ``sf^2 (1 + sqrt(5) r + 5 r^2 / 3) exp(-sqrt(5) r)`` (R&W eq. 4.17)."""

    name = "matern52"

    @staticmethod
    def profile(r2: np.ndarray) -> np.ndarray:
        np.maximum(r2, 0.0, out=r2)
        s = np.sqrt(r2)
        s *= _SQRT5  # sqrt(5) r
        r2 *= 5.0 / 3.0
        r2 += s
        r2 += 1.0
        np.negative(s, out=s)
        np.exp(s, out=s)
        r2 *= s
        return r2

    @staticmethod
    def slope(r2: np.ndarray) -> np.ndarray:
        s = np.sqrt(np.maximum(r2, 0.0))
        s *= _SQRT5
        e = np.exp(-s)
        s += 1.0
        s *= e
        s *= 5.0 / 3.0
        return s


#: The ARD kernels by their saved name.
KERNELS: dict[str, type[ARDKernel]] = {
    SquaredExponential.name: SquaredExponential,
    Matern52.name: Matern52,
}


def kernel_from_name(name: Any) -> ARDKernel:
    """The ARD kernel of a saved name (GPError for an unknown one)."""
    if not isinstance(name, str) or name not in KERNELS:
        raise GPError(f"unknown kernel {name!r}; known: {sorted(KERNELS)}")
    return KERNELS[name]()
