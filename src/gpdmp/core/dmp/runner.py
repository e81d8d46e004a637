"""The step-by-step DMP of a control loop (:class:`DMPRunner`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gpdmp.core.dmp.basis import _TINY, DEFAULT_ALPHA_G
from gpdmp.core.dmp.checks import _as_float, _as_vector
from gpdmp.core.dmp.integrators import GOAL_FILTERS, _check_integrator, _discretization
from gpdmp.core.dmp.primitive import DMP, DMPState, Trajectory
from gpdmp.core.dmp.rollout import _MAX_STEPS
from gpdmp.errors import DMPError

# --------------------------------------------------------------------------- runner


def _goal_coefficients(kind: str, alpha_g: float, sigma: float) -> np.ndarray:
    """Exact goal filter over ``sigma`` of scaled time, as a (2, 3) matrix.

    Rows give ``g(sigma)`` and ``tau g'(sigma)`` as combinations of
    ``(g, tau g', target)`` at ``sigma = 0``.
    """
    if kind == "none":
        return np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    e = math.exp(-alpha_g * sigma)
    if kind == "first":  # e(s) = e0 exp(-a s)
        return np.array([[e, 0.0, 1.0 - e], [0.0, 0.0, 0.0]])
    # critically damped: e(s) = (e0 + (e0' + a e0) s) exp(-a s)
    c = e * (1.0 + alpha_g * sigma)
    k = alpha_g * alpha_g * sigma * e
    return np.array([[c, sigma * e, 1.0 - c], [-k, e * (1.0 - alpha_g * sigma), k]])


def _step_matrix(
    disc: Any, goal_filter: str, alpha_g: float, r: float, ab: float, n: int
) -> np.ndarray:
    """The matrix of one step of the linear state for ``n`` joints (goal filter included)."""
    # one step: ext' = S ext, ext = (y, z, g, tau g', target, f0, fh, f1)
    gh = _goal_coefficients(goal_filter, alpha_g, 0.5 * r)
    g1 = _goal_coefficients(goal_filter, alpha_g, r)
    small = np.zeros((5, 8))
    small[:2, :2] = disc.a
    small[:2, 2] += ab * disc.g0
    small[:2, 2:5] += ab * (np.outer(disc.gh, gh[0]) + np.outer(disc.g1, g1[0]))
    small[:2, 5] = disc.g0
    small[:2, 6] = disc.gh
    small[:2, 7] = disc.g1
    small[2:4, 2:5] = g1
    small[4, 4] = 1.0
    return np.kron(small, np.eye(n))


class DMPRunner:
    """Step-by-step execution of a :class:`DMP` for a control loop.

    Each :meth:`step` advances one tick of ``dt`` seconds with the same
    discretization as :meth:`DMP.trajectory` (without goal changes the two agree
    to round-off). :meth:`set_goal` may be called at any tick: the goal moves to
    the new target through the goal filter (:data:`GOAL_FILTERS`; ``"first"``:
    ``tau g' = alpha_g (g_target - g)``, ``"second"``: critically damped, ``"none"``:
    at once), solved exactly at the times each integrator needs, so that the
    acceleration stays continuous.

    Phase stopping (``phase_stop = alpha_px > 0``): when :meth:`step` gets the
    measured positions, the phase advances as
    ``tau x' = -alpha_x x / (1 + alpha_px |y_actual - y|^2)``.

    The whole linear state ``(y, z, g, tau g', target)`` and the forcing samples
    live in one preallocated vector; a step is two (Euler: one) forcing
    evaluations written in place and one small matrix-vector product.
    :attr:`y` is a read-only view valid until the next-but-one step (copy it to
    keep it); :meth:`state` returns an immutable snapshot.
    """

    def __init__(
        self,
        dmp: DMP,
        dt: float,
        *,
        duration: float | None = None,
        goal: Any = None,
        integrator: str | None = None,
        goal_filter: str = "first",
        alpha_g: float = DEFAULT_ALPHA_G,
        phase_stop: float = 0.0,
        y0: Any = None,
        state: DMPState | None = None,
    ) -> None:
        if not isinstance(dmp, DMP):
            raise DMPError(f"DMPRunner needs a DMP, got {type(dmp).__name__}")
        self.dmp = dmp
        self.dt = _as_float(dt, "dt", positive=True)
        self.tau = (
            dmp.duration if duration is None else _as_float(duration, "duration", positive=True)
        )
        self.integrator = dmp.integrator if integrator is None else _check_integrator(integrator)
        if goal_filter not in GOAL_FILTERS:
            raise DMPError(
                f"unknown goal filter {goal_filter!r}; choose one of {list(GOAL_FILTERS)}"
            )
        self.goal_filter = goal_filter
        self.alpha_g = _as_float(alpha_g, "alpha_g", positive=True)
        self.phase_stop = _as_float(phase_stop, "phase_stop")
        if self.phase_stop < 0:
            raise DMPError(f"phase_stop must be >= 0, got {self.phase_stop}")
        n = dmp.n_dims
        r = self.dt / self.tau
        tau2 = self.tau * self.tau
        if not (math.isfinite(r) and tau2 > 0.0 and math.isfinite(1.0 / tau2)):
            raise DMPError(
                f"dt={self.dt:.3g} s and duration={self.tau:.3g} s are too extreme: the "
                "runner's step (dt / duration) or accelerations (1 / duration^2) overflow"
            )
        self._r = r
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            disc = _discretization(self.integrator, r, dmp.alpha_z, dmp.beta_z)
        if not all(np.all(np.isfinite(m)) for m in (disc.a, disc.g0, disc.gh, disc.g1)):
            raise DMPError(
                f"dt={self.dt:.3g} s is too large for duration={self.tau:.3g} s: the "
                f"{self.integrator} step overflows"
            )
        if disc.euler_phase and dmp.alpha_x * r >= 1.0:
            raise DMPError(f"dt={dt} s is too large for the Euler phase (needs dt < tau / alpha_x)")
        self._euler_phase = disc.euler_phase
        self._midpoint = disc.uses_midpoint
        self._end_forcing = disc.uses_midpoint or bool(disc.g1.any())
        ab = dmp.alpha_z * dmp.beta_z
        self._ab = ab
        self._alpha_x = dmp.alpha_x
        self._big = _step_matrix(disc, goal_filter, self.alpha_g, r, ab, n)
        self._allocate(dmp)
        self._cur = 0
        self._n = n
        blocks = self._blocks[0]
        if state is not None:
            self._restore(state)
        else:
            self._t = 0.0
            self._x = 1.0
            blocks[0][:] = dmp.y0 if y0 is None else _as_vector(y0, "y0", n)
            blocks[4][:] = dmp.goal if goal is None else _as_vector(goal, "goal", n)
            blocks[2][:] = blocks[4]
        self._forcing_into(self._x, self._blocks[self._cur][5])

    def _allocate(self, dmp: DMP) -> None:
        """The forcing coefficients and the preallocated buffers of the steps."""
        n = dmp.n_dims
        # forcing: psi_i = exp(-h_i (x - c_i)^2) = exp(q_i . (1, x, x^2))
        c, h = dmp._centres, dmp._widths
        self._quad = np.stack([-h * c * c, 2.0 * h * c, -h], axis=1)
        self._powers = np.ones(3)
        self._w_aug = np.hstack([dmp.weights, np.ones((dmp.n_basis, 1))])
        self._psi = np.empty(dmp.n_basis)
        self._acc = np.empty(n + 1)
        self._acc_head = self._acc[:n]
        # two phases at once (middle and end of a step): columns of (3, 2) powers
        self._quad2 = np.ascontiguousarray(self._quad)
        self._powers2 = np.ones((3, 2))
        self._psi2 = np.empty((dmp.n_basis, 2))
        self._w_aug_t = np.ascontiguousarray(self._w_aug.T)
        self._acc2 = np.empty((n + 1, 2))
        self._acc2_head = self._acc2[:n]
        self._acc2_sum = self._acc2[n]
        self._xs = np.empty(2)
        self._bufs = [np.zeros(8 * n), np.zeros(8 * n)]
        self._heads = [b[: 5 * n] for b in self._bufs]
        self._blocks = [[b[i * n : (i + 1) * n] for i in range(8)] for b in self._bufs]
        self._y_views = []
        for blocks in self._blocks:
            view = blocks[0].view()
            view.flags.writeable = False
            self._y_views.append(view)
        # (D, 2) views of the (fh, f1) blocks of each buffer
        self._pair_views = [b[6 * n : 8 * n].reshape(2, n).T for b in self._bufs]

    # ------------------------------------------------------------------ internals

    def _restore(self, state: DMPState) -> None:
        n = self._n
        if not isinstance(state, DMPState):
            raise DMPError(f"state must be a DMPState, got {type(state).__name__}")
        if state.y.shape != (n,):
            raise DMPError(f"state has {state.y.size} joints, the DMP has {n}")
        self._t = float(state.t)
        self._x = float(state.x)
        blocks = self._blocks[self._cur]
        blocks[0][:] = state.y
        blocks[1][:] = state.z
        blocks[2][:] = state.goal
        blocks[3][:] = state.goal_rate
        blocks[4][:] = state.target

    def _forcing_into(self, x: float, out: np.ndarray) -> None:
        """Normalised forcing term of eq. 8 at phase ``x``, written into ``out`` (D,)."""
        powers = self._powers
        powers[1] = x
        powers[2] = x * x
        psi = self._psi
        np.dot(self._quad, powers, out=psi)
        np.exp(psi, out=psi)
        acc = self._acc
        np.dot(psi, self._w_aug, out=acc)
        np.multiply(self._acc_head, x / (acc[-1] + _TINY), out=out)

    def _forcing2_into(self, x_half: float, x_end: float, cur: int) -> None:
        """Forcing at two phases in one pass, into the ``fh`` and ``f1`` blocks."""
        powers = self._powers2
        powers[1, 0] = x_half
        powers[1, 1] = x_end
        powers[2, 0] = x_half * x_half
        powers[2, 1] = x_end * x_end
        psi = self._psi2
        np.dot(self._quad2, powers, out=psi)
        np.exp(psi, out=psi)
        np.dot(self._w_aug_t, psi, out=self._acc2)
        xs = self._xs
        xs[0] = x_half
        xs[1] = x_end
        xs /= self._acc2_sum + _TINY
        np.multiply(self._acc2_head, xs, out=self._pair_views[cur])

    # ------------------------------------------------------------------ public

    def step(self, y_actual: Any = None) -> np.ndarray:
        """Advance one tick of ``dt``; return the new positions (read-only view, rad).

        ``y_actual`` (D,): measured positions (rad), used for phase stopping when
        ``phase_stop > 0``.
        """
        cur = self._cur
        blocks = self._blocks[cur]
        r = self._r
        if self.phase_stop > 0.0 and y_actual is not None:
            if np.shape(y_actual) != (self._n,):
                raise DMPError(f"y_actual must have shape ({self._n},), got {np.shape(y_actual)}")
            err = np.subtract(y_actual, blocks[0])
            sq = float(err @ err)
            if not math.isfinite(sq):
                raise DMPError("y_actual contains NaN or inf")
            r = r / (1.0 + self.phase_stop * sq)
        x = self._x
        if self._euler_phase:
            x_new = x * (1.0 - self._alpha_x * r)
        else:
            x_new = x * math.exp(-self._alpha_x * r)
        nxt = 1 - cur
        if self._end_forcing:
            if self._midpoint:
                self._forcing2_into(x * math.exp(-0.5 * self._alpha_x * r), x_new, cur)
            else:
                self._forcing_into(x_new, blocks[7])
            np.dot(self._big, self._bufs[cur], out=self._heads[nxt])
            self._blocks[nxt][5][:] = blocks[7]
        else:
            np.dot(self._big, self._bufs[cur], out=self._heads[nxt])
            self._forcing_into(x_new, self._blocks[nxt][5])
        self._cur = nxt
        self._x = x_new
        self._t += self.dt
        return self._y_views[nxt]

    def set_goal(self, goal: Any) -> None:
        """Change the goal (D,) in rad from this tick on (through the goal filter)."""
        blocks = self._blocks[self._cur]
        blocks[4][:] = _as_vector(goal, "goal", self._n)
        if self.goal_filter == "none":
            blocks[2][:] = blocks[4]

    def run(self, n_steps: int) -> Trajectory:
        """Run ``n_steps`` ticks; return them, with the current tick first."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)):
            raise DMPError(f"n_steps must be an integer, got {n_steps!r}")
        n = int(n_steps)
        if n < 0 or n > _MAX_STEPS:
            raise DMPError(f"n_steps must be in [0, {_MAX_STEPS}], got {n}")
        d = self._n
        out = np.empty((n + 1, 8 * d))
        t = np.empty(n + 1)
        x = np.empty(n + 1)
        out[0] = self._bufs[self._cur]
        t[0], x[0] = self._t, self._x
        for k in range(1, n + 1):
            self.step()
            out[k] = self._bufs[self._cur]
            t[k], x[k] = self._t, self._x
        y, z, g, f0 = out[:, :d], out[:, d : 2 * d], out[:, 2 * d : 3 * d], out[:, 5 * d : 6 * d]
        tau = self.tau
        ydd = (self._ab * (g - y) - self.dmp.alpha_z * z + f0) / (tau * tau)
        return Trajectory(t=t, y=y.copy(), yd=z / tau, ydd=ydd, x=x, goal=g.copy())

    @property
    def t(self) -> float:
        """Time since the start (s)."""
        return self._t

    @property
    def x(self) -> float:
        """Phase (eq. 9)."""
        return self._x

    @property
    def y(self) -> np.ndarray:
        """Planned positions (rad), read-only view."""
        return self._y_views[self._cur]

    @property
    def yd(self) -> np.ndarray:
        """Planned velocities ``z / tau`` (rad/s), a new array."""
        return self._blocks[self._cur][1] / self.tau

    @property
    def ydd(self) -> np.ndarray:
        """Planned accelerations of eq. 10 (rad/s^2), a new array."""
        y, z, g, _, _, f0, _, _ = self._blocks[self._cur]
        return (self._ab * (g - y) - self.dmp.alpha_z * z + f0) / (self.tau * self.tau)

    @property
    def goal(self) -> np.ndarray:
        """The filtered goal in use (rad), a copy."""
        return self._blocks[self._cur][2].copy()

    @property
    def target(self) -> np.ndarray:
        """The goal being approached (rad), a copy."""
        return self._blocks[self._cur][4].copy()

    def state(self) -> DMPState:
        """Immutable snapshot; ``DMPRunner(dmp, dt, state=s)`` resumes from it."""
        y, z, g, gd, target = (b.copy() for b in self._blocks[self._cur][:5])
        return DMPState(t=self._t, x=self._x, y=y, z=z, goal=g, goal_rate=gd, target=target)
