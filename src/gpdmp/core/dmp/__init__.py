"""Discrete dynamic movement primitives for D degrees of freedom at once.

The formulation is the paper's (eqs. 6-11) with the forcing term in the
Ijspeert normalised form and *no* ``(g - y0)`` scaling::

    tau z' = alpha_z (beta_z (g - y) - z) + f(x)          (eq. 10)
    tau y' = z                                             (eq. 11)
    tau x' = -alpha_x x,  x(0) = 1                         (eq. 9)
    f(x)   = sum_i w_i psi_i(x) x / sum_i psi_i(x)         (eq. 8, normalised)
    psi_i  = exp(-h_i (x - c_i)^2)

Without the ``(g - y0)`` factor the forcing term is expressed in joint units
(rad), so the fitted weights are a *linear* function of the demonstrated
positions: demonstrations with nearby goals give nearby weights, which is what
a regressor needs to interpolate them, and nothing blows up or mirrors when
``g`` is close to ``y0``.

Everything is vectorized over the D joints; the gains are shared by all joints,
so the linear part of the system is one 2x2 matrix for every joint.

Integrators (registry :data:`INTEGRATORS`) all reduce, for this linear system
with a known input, to ``s_{k+1} = A s_k + G0 u(t_k) + Gh u(t_k + h/2) +
G1 u(t_k + h)`` with ``s = (y, z)`` and ``u = alpha_z beta_z g + f(x)``:

* ``"euler"``: the paper's eqs. 14-16 with an explicit step ``h``, evaluated in
  the paper's order (the y update uses the z just computed: semi-implicit
  Euler), phase by eq. 14, forcing at the phase of the start of the step.
* ``"rk4"``: classic Runge-Kutta 4 with the phase taken at the right times
  (start, middle and end of the step; the phase is integrated exactly).
* ``"exact"``: the exact discretization of the linear system (matrix
  exponential), the input taken linear over each step.

A vectorized rollout therefore runs as a second-order IIR filter
(:func:`scipy.signal.lfilter`) instead of a Python loop; the step-by-step
:class:`DMPRunner` uses the same matrices, so both agree to round-off.

Fitting (:meth:`DMP.fit`) uses the same recursion backwards: the rollout of the
chosen integrator at the demonstration's own rate obeys
``y_{k+2} - tr(A) y_{k+1} + det(A) y_k = (FIR of u)_k``, linear in the weights,
so the weights are the ridge solution of one equation per sample on the
recorded positions: no velocity or acceleration is estimated, and the chosen
integrator reproduces the demonstration to the accuracy of the basis (fit and
integrate consistently). The demonstration is taken to rest at its goal for
half a duration more (zero-forcing rows), so nothing pushes the DMP off the
goal after ``tau``.
"""

from gpdmp.core.dmp.basis import (
    DEFAULT_ALPHA_G,
    DEFAULT_ALPHA_X,
    DEFAULT_ALPHA_Z,
    FORMAT_VERSION,
    _basis,
    _features,
    minimum_jerk,
)
from gpdmp.core.dmp.fitting import _fit_operator, _savgol_tables
from gpdmp.core.dmp.integrators import GOAL_FILTERS, INTEGRATORS, _discretization
from gpdmp.core.dmp.primitive import DMP, DMPState, Trajectory
from gpdmp.core.dmp.rollout import MAX_ROLLOUT_STEPS, _rollout_features_cached
from gpdmp.core.dmp.runner import DMPRunner

__all__ = [
    "DEFAULT_ALPHA_G",
    "DEFAULT_ALPHA_X",
    "DEFAULT_ALPHA_Z",
    "DMP",
    "FORMAT_VERSION",
    "GOAL_FILTERS",
    "INTEGRATORS",
    "MAX_ROLLOUT_STEPS",
    "DMPRunner",
    "DMPState",
    "Trajectory",
    "_basis",
    "_discretization",
    "_features",
    "_fit_operator",
    "_rollout_features_cached",
    "_savgol_tables",
    "minimum_jerk",
]
