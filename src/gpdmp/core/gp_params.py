"""Hyperparameters, bounds, priors and results of the Gaussian processes (paper eq. 2).

The signal and noise deviations are relative to each output's scale, lengthscales are
in input units (see :class:`gpdmp.core.gp.GaussianProcess`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any, Literal

import numpy as np

from gpdmp.errors import GPError

__all__ = [
    "MEAN_FUNCTIONS",
    "GPBounds",
    "GPJitterWarning",
    "GPPriors",
    "GPSettings",
    "Hyperparameters",
    "LOOResult",
    "LogNormalPrior",
    "MeanKind",
]

MeanKind = Literal["zero", "constant", "linear"]
#: The mean functions: name -> number of regression coefficients given D inputs.
MEAN_FUNCTIONS: dict[str, Any] = {
    "zero": lambda d: 0,
    "constant": lambda d: 1,
    "linear": lambda d: d + 1,
}


class GPJitterWarning(RuntimeWarning):
    """A covariance matrix needed extra diagonal jitter to be factorized."""


# ----------------------------------------------------------------------------------
# parameters
# ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Hyperparameters:
    """Hyperparameters of the ARD squared-exponential kernel (paper eq. 2).

    Parameters
    ----------
    signal_std : float
        sf, the signal standard deviation, relative to the output scale (1 = one
        standard deviation of the standardised output; the output's own units when
        the process does not standardise).
    noise_std : float
        sn, the noise standard deviation, in the same units as ``signal_std``.
    lengthscales : tuple of float
        l_1..l_D in input units (metres for target positions).
    """

    signal_std: float
    noise_std: float
    lengthscales: tuple[float, ...]

    def __post_init__(self) -> None:
        ls = tuple(float(v) for v in np.atleast_1d(np.asarray(self.lengthscales, float)))
        object.__setattr__(self, "signal_std", float(self.signal_std))
        object.__setattr__(self, "noise_std", float(self.noise_std))
        object.__setattr__(self, "lengthscales", ls)
        values = (self.signal_std, self.noise_std, *ls)
        if not ls or not all(math.isfinite(v) and v > 0.0 for v in values):
            raise GPError(
                "hyperparameters must be finite and > 0, got "
                f"signal_std={self.signal_std}, noise_std={self.noise_std}, lengthscales={ls}"
            )


@dataclass(frozen=True)
class GPBounds:
    """Box bounds (lower, upper) of the hyperparameters for the optimizer.

    Lengthscale bounds are relative to each input's standard deviation when the
    process normalises its inputs (``normalize_x=True``), absolute otherwise; signal
    and noise bounds are relative to the output scale like :class:`Hyperparameters`.
    """

    signal_std: tuple[float, float] = (1e-3, 1e3)
    noise_std: tuple[float, float] = (1e-4, 1e1)
    lengthscale: tuple[float, float] = (1e-2, 1e3)

    def __post_init__(self) -> None:
        for name in ("signal_std", "noise_std", "lengthscale"):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (0.0 < lo <= hi < math.inf):
                raise GPError(f"bounds.{name} must satisfy 0 < lower <= upper < inf, got {lo, hi}")
            object.__setattr__(self, name, (lo, hi))


@dataclass(frozen=True)
class LogNormalPrior:
    """A log-normal prior: ``log(value) ~ N(log(median), log_std^2)``.

    Parameters
    ----------
    median : float
        Median of the prior (same units as the matching :class:`GPBounds` entry).
    log_std : float
        Standard deviation of the logarithm.
    """

    median: float
    log_std: float

    def __post_init__(self) -> None:
        if not (self.median > 0 and self.log_std > 0 and math.isfinite(self.median)):
            raise GPError(f"LogNormalPrior needs median > 0 and log_std > 0, got {self}")

    def log_density(self, log_value: np.ndarray) -> tuple[float, np.ndarray]:
        """Log density of ``log(value)`` (up to a constant) and its derivative."""
        r = (np.asarray(log_value) - math.log(self.median)) / self.log_std
        return float(-0.5 * np.sum(r * r)), -r / self.log_std


@dataclass(frozen=True)
class GPPriors:
    """Optional priors on the hyperparameters (turning the fit into a MAP estimate).

    The lengthscale prior applies to every lengthscale, in the units of
    :class:`GPBounds` (relative to the input deviation when inputs are normalised).
    """

    signal_std: LogNormalPrior | None = None
    noise_std: LogNormalPrior | None = None
    lengthscale: LogNormalPrior | None = None


@dataclass(frozen=True)
class LOOResult:
    """Leave-one-out predictions in closed form (Rasmussen & Williams eq. 5.12).

    Attributes
    ----------
    mean : ndarray, shape (n, m) or (n,)
        Prediction at each training input from the other n - 1 points.
    std : ndarray, shape (n, m) or (n,)
        Predictive standard deviation of the held-out observation (noise included).
    residual : ndarray, shape (n, m) or (n,)
        ``Y - mean``.
    log_predictive : float
        Sum over points and outputs of the log predictive density of the held-out
        observations (R&W eq. 5.10), in the output units.
    """

    mean: np.ndarray
    std: np.ndarray
    residual: np.ndarray
    log_predictive: float

    @property
    def rmse(self) -> np.ndarray:
        """Root-mean-square leave-one-out error per output."""
        return np.sqrt(np.mean(self.residual**2, axis=0))


@dataclass(frozen=True)
class GPSettings:
    """The options of :class:`~gpdmp.core.gp.GaussianProcess` (its keyword arguments).

    See :class:`~gpdmp.core.gp.GaussianProcess` for each field.
    """

    groups: str | Mapping[str, Any] | None = "shared"
    mean: MeanKind = "constant"
    normalize_x: bool = True
    standardize: bool = True
    optimize: bool = True
    n_restarts: int = 2
    seed: int = 0
    bounds: GPBounds | None = None
    priors: GPPriors | None = None
    init: Hyperparameters | Mapping[str, Hyperparameters] | None = None
    max_iter: int = 500

    @classmethod
    def of(cls, settings: GPSettings | None, options: Mapping[str, Any], who: str) -> GPSettings:
        """``settings`` (default all defaults) with the keyword ``options`` replacing fields."""
        base = cls() if settings is None else settings
        if not isinstance(base, cls):
            raise TypeError(f"{who}: settings must be a GPSettings, got {type(base).__name__}")
        unknown = sorted(set(options) - {f.name for f in fields(cls)})
        if unknown:
            raise TypeError(f"{who}() got unexpected keyword arguments {unknown}")
        return replace(base, **options) if options else base
