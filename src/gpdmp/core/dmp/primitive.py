"""The DMP (eqs. 6-11), its rollout result and the state of a running one."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gpdmp._io import atomic_write, atomic_write_text, load_json, load_npz
from gpdmp.core.dmp.basis import (
    DEFAULT_ALPHA_G,
    DEFAULT_ALPHA_X,
    DEFAULT_ALPHA_Z,
    FORMAT_VERSION,
    _basis,
    _features,
)
from gpdmp.core.dmp.checks import _as_float, _as_vector, _check_positions, _check_window, _readonly
from gpdmp.core.dmp.fitting import _fit_operator, _savgol, _solve
from gpdmp.core.dmp.integrators import _check_integrator, _discretization
from gpdmp.core.dmp.rollout import _linear_rollout, _rollout_forcing, _step_count
from gpdmp.errors import DMPError

if TYPE_CHECKING:
    from gpdmp.core.dmp.runner import DMPRunner


# --------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A rollout with its derivatives, all sampled at ``t`` (s).

    Attributes
    ----------
    t : (K,) times in seconds from the start.
    y : (K, D) positions (rad). ``yd`` (rad/s) and ``ydd`` (rad/s^2) are the
        velocity ``z / tau`` and the acceleration of eq. 10 at each sample.
    x : (K,) phase. ``goal`` : (K, D) the (filtered) goal used at each sample.
    """

    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    x: np.ndarray
    goal: np.ndarray


@dataclass(frozen=True, eq=False)
class DMPState:
    """A snapshot of a running DMP (see :meth:`DMPRunner.state`).

    ``t`` time (s), ``x`` phase, ``y`` positions (rad), ``z`` scaled velocity
    ``tau y'`` (rad), ``goal`` the filtered goal and ``goal_rate`` its scaled
    rate ``tau g'`` (rad), ``target`` the goal being approached (rad).
    """

    t: float
    x: float
    y: np.ndarray
    z: np.ndarray
    goal: np.ndarray
    goal_rate: np.ndarray
    target: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python dict (JSON-ready)."""
        return {
            "t": self.t,
            "x": self.x,
            "y": self.y.tolist(),
            "z": self.z.tolist(),
            "goal": self.goal.tolist(),
            "goal_rate": self.goal_rate.tolist(),
            "target": self.target.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DMPState:
        """Inverse of :meth:`to_dict`."""
        try:
            y = _as_vector(data["y"], "y")
            n = y.size
            return cls(
                t=_as_float(data["t"], "t"),
                x=_as_float(data["x"], "x"),
                y=y,
                z=_as_vector(data["z"], "z", n),
                goal=_as_vector(data["goal"], "goal", n),
                goal_rate=_as_vector(data["goal_rate"], "goal_rate", n),
                target=_as_vector(data["target"], "target", n),
            )
        except KeyError as exc:
            raise DMPError(f"DMP state dict is missing the key {exc.args[0]!r}") from exc


# --------------------------------------------------------------------------- the DMP


@dataclass(frozen=True, eq=False)
class DMP:
    """A discrete DMP for D joints (paper eqs. 6-11), immutable.

    Parameters
    ----------
    y0 : (D,) start positions (rad).
    goal : (D,) goal, the attractor ``g`` of eq. 10 (rad).
    duration : movement duration ``tau`` (s), eq. 9-11.
    weights : (N, D) forcing-term weights ``w_i`` per joint (eq. 8), in rad
        (no ``(g - y0)`` scaling).
    alpha_z, beta_z : gains of eq. 10; ``beta_z`` defaults to ``alpha_z / 4``
        (critical damping).
    alpha_x : phase decay of eq. 9; default ``ln 100`` so that ``x(tau) = 0.01``.
    integrator : the integrator the weights are consistent with (the default of
        :meth:`rollout`); see :meth:`fit`.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 1.0, 121)[:, None]
    >>> demo = 0.5 * (10 * t**3 - 15 * t**4 + 6 * t**5)
    >>> dmp = DMP.fit(demo, dt=1 / 120)
    >>> bool(np.abs(dmp.rollout(1 / 120) - demo).max() < 1e-4)
    True
    """

    y0: np.ndarray
    goal: np.ndarray
    duration: float
    weights: np.ndarray
    alpha_z: float = DEFAULT_ALPHA_Z
    beta_z: float | None = None
    alpha_x: float = DEFAULT_ALPHA_X
    integrator: str = "rk4"
    _centres: np.ndarray = field(init=False, repr=False)
    _widths: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        y0 = _readonly(_as_vector(self.y0, "y0"))
        n_dims = y0.size
        goal = _readonly(_as_vector(self.goal, "goal", n_dims))
        try:
            weights = np.array(self.weights, dtype=float)
        except (TypeError, ValueError) as exc:
            raise DMPError("weights must be an array of numbers") from exc
        if weights.ndim != 2 or weights.shape[1] != n_dims or weights.shape[0] < 1:
            raise DMPError(f"weights must have shape (N, {n_dims}), got shape {weights.shape}")
        if not np.all(np.isfinite(weights)):
            raise DMPError("weights contain NaN or inf")
        alpha_z = _as_float(self.alpha_z, "alpha_z", positive=True)
        beta_z = alpha_z / 4 if self.beta_z is None else self.beta_z
        set_ = object.__setattr__
        set_(self, "y0", y0)
        set_(self, "goal", goal)
        set_(self, "duration", _as_float(self.duration, "duration", positive=True))
        set_(self, "weights", _readonly(weights))
        set_(self, "alpha_z", alpha_z)
        set_(self, "beta_z", _as_float(beta_z, "beta_z", positive=True))
        set_(self, "alpha_x", _as_float(self.alpha_x, "alpha_x", positive=True))
        set_(self, "integrator", _check_integrator(self.integrator))
        centres, widths = _basis(weights.shape[0], self.alpha_x)
        set_(self, "_centres", centres)
        set_(self, "_widths", widths)

    # ------------------------------------------------------------------ properties

    @property
    def n_dims(self) -> int:
        """Number of joints D."""
        return self.y0.size

    @property
    def n_basis(self) -> int:
        """Number of basis functions N per joint."""
        return self.weights.shape[0]

    # ------------------------------------------------------------------ learning

    @classmethod
    def fit(
        cls,
        positions: Any,
        dt: float,
        n_basis: int = 25,
        *,
        integrator: str = "rk4",
        alpha_z: float = DEFAULT_ALPHA_Z,
        beta_z: float | None = None,
        alpha_x: float = DEFAULT_ALPHA_X,
        regularization: float = 1e-9,
        window: int | None = None,
        order: int = 3,
    ) -> DMP:
        """Learn a DMP from one demonstration.

        Parameters
        ----------
        positions : (T, D) joint positions (rad) sampled every ``dt``.
        dt : sampling period (s). The duration is ``tau = (T - 1) dt``; ``y0`` and
            ``goal`` are the first and last samples.
        n_basis : N basis functions per joint (the paper uses 25).
        integrator : the integrator the DMP will be played with (``"rk4"``,
            ``"exact"`` or ``"euler"``), stored as the DMP's default. The weights
            are fitted so that *this* integrator, run at the demonstration's own
            rate, reproduces the demonstration: its rollout obeys the linear
            recursion ``y_{k+2} - tr(A) y_{k+1} + det(A) y_k = sum_j c_j u_j``
            (``u = alpha_z beta_z g + f(x)``, eq. 10 discretized), so the weights
            solve a least-squares problem on the positions themselves. No
            derivative is estimated: the second difference of the recording is
            matched by a 25-function forcing term, which averages the noise out.
            For ``"rk4"``/``"exact"``
            the result is (to ~1e-5 rad) the continuous DMP, so any accurate
            integrator at any rate and duration plays it; an ``"euler"`` fit is
            exact for Euler at the demonstration's ``dt / tau``.
        alpha_z, beta_z, alpha_x : gains (see :class:`DMP`).
        regularization : ridge factor, relative to the mean diagonal of the
            Gram matrix.
        window, order : optional Savitzky-Golay pre-smoothing of the positions
            (odd window in samples, polynomial order; default no smoothing). With
            smoothing, ``y0`` and ``goal`` are the smoothed first and last samples.

        Returns
        -------
        DMP
            With ``weights`` from regularized least squares, vectorized over
            samples, basis functions and joints.
        """
        y = _check_positions(positions)
        dt = _as_float(dt, "dt", positive=True)
        name = _check_integrator(integrator)
        n_basis = _check_n_basis(n_basis, y.shape[0])
        alpha_z = _as_float(alpha_z, "alpha_z", positive=True)
        beta_z = alpha_z / 4 if beta_z is None else _as_float(beta_z, "beta_z", positive=True)
        alpha_x = _as_float(alpha_x, "alpha_x", positive=True)
        regularization = _as_float(regularization, "regularization")
        if regularization < 0:
            raise DMPError(f"regularization must be >= 0, got {regularization}")
        n_samples = y.shape[0]
        window, order = _check_window(window, order, n_samples)
        steps = n_samples - 1  # tau / dt
        if name == "euler" and alpha_x >= steps:
            raise DMPError(
                f"alpha_x={alpha_x} is too large for an Euler phase with "
                f"{n_samples} samples (needs alpha_x < T - 1)"
            )
        if window is not None:
            y_fit = _savgol(y, window, order, np.array([1.0, 0.0, 0.0]))
        else:
            y_fit = y
        op = _fit_operator(n_samples, n_basis, alpha_x, regularization, name, alpha_z, beta_z)
        goal = y_fit[-1]
        rhs = _fit_rhs(op, y_fit, alpha_z * beta_z)
        return cls._trusted(
            y_fit[0].copy(),
            goal.copy(),
            steps * dt,
            _solve(op.gram, op.design_t @ rhs),
            alpha_z,
            beta_z,
            alpha_x,
            name,
        )

    @classmethod
    def _trusted(
        cls,
        y0: np.ndarray,
        goal: np.ndarray,
        duration: float,
        weights: np.ndarray,
        alpha_z: float,
        beta_z: float,
        alpha_x: float,
        integrator: str,
    ) -> DMP:
        """Build from already validated float arrays (skips ``__post_init__``)."""
        self = object.__new__(cls)
        set_ = object.__setattr__
        set_(self, "y0", _readonly(y0))
        set_(self, "goal", _readonly(goal))
        set_(self, "duration", float(duration))
        set_(self, "weights", _readonly(weights))
        set_(self, "alpha_z", float(alpha_z))
        set_(self, "beta_z", float(beta_z))
        set_(self, "alpha_x", float(alpha_x))
        set_(self, "integrator", integrator)
        centres, widths = _basis(weights.shape[0], float(alpha_x))
        set_(self, "_centres", centres)
        set_(self, "_widths", widths)
        return self

    @classmethod
    def from_parameters(
        cls,
        template: DMP,
        *,
        y0: Any = None,
        goal: Any = None,
        weights: Any = None,
        duration: float | None = None,
    ) -> DMP:
        """A DMP with the gains, basis and integrator of ``template`` and new parameters.

        What a regressor of DMP parameters needs (the skill's GP predicts a goal,
        weights and a duration for every query): each given parameter is checked
        for its shape (``y0`` and ``goal`` (D,), ``weights`` (N, D)) and for
        finite values (``duration`` positive); an omitted one is the template's.
        The gains, the integrator and the basis are the template's, already
        validated, so this is cheaper than the constructor.

        Raises
        ------
        DMPError
            A parameter of the wrong shape, non-finite, or a non-positive duration.
        """
        n_basis, n_dims = template.weights.shape
        start = template.y0 if y0 is None else _as_vector(y0, "y0", n_dims)
        g = template.goal if goal is None else _as_vector(goal, "goal", n_dims)
        if weights is None:
            w = template.weights
        else:
            try:
                w = np.array(weights, dtype=float)
            except (TypeError, ValueError) as exc:
                raise DMPError("weights must be an array of numbers") from exc
            if w.shape != (n_basis, n_dims):
                raise DMPError(f"weights must have shape ({n_basis}, {n_dims}), got {w.shape}")
            if not np.all(np.isfinite(w)):
                raise DMPError("weights contain NaN or inf")
        tau = (
            template.duration
            if duration is None
            else _as_float(duration, "duration", positive=True)
        )
        return cls._trusted(
            start,
            g,
            tau,
            w,
            template.alpha_z,
            template.beta_z,
            template.alpha_x,
            template.integrator,
        )

    # ------------------------------------------------------------------ forcing

    def forcing(self, x: Any) -> np.ndarray:
        """Forcing term ``f(x)`` of eq. 8 (normalised), shape (K, D), for phases ``x``."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        return _features(x, self._centres, self._widths) @ self.weights

    # ------------------------------------------------------------------ rollout

    def trajectory(
        self,
        dt: float,
        duration: float | None = None,
        goal: Any = None,
        *,
        integrator: str | None = None,
        t_end: float | None = None,
        y0: Any = None,
    ) -> Trajectory:
        """Vectorized rollout with velocities and accelerations.

        Parameters
        ----------
        dt : time step (s), any rate.
        duration : ``tau`` (s); default the learned duration. A different value
            plays the same shape faster or slower (temporal scaling).
        goal : (D,) goal (rad); default the learned one.
        integrator : ``"euler"``, ``"rk4"`` or ``"exact"``; default
            :attr:`integrator`.
        t_end : how long to integrate (s), default ``duration``; longer shows the
            convergence to the goal afterwards.
        y0 : (D,) start positions (rad); default the learned ones. The start is
            at rest.

        Returns
        -------
        Trajectory
            Samples at ``t_k = k dt`` for ``k = 0 .. round(t_end / dt)``.

        Raises
        ------
        DMPError
            A non-finite or non-positive ``dt``, ``duration`` or ``t_end``; more than
            :data:`MAX_ROLLOUT_STEPS` steps (``t_end / dt``; the memory of a rollout
            grows with it, about 100 bytes per step and joint); fewer than one step;
            a bad goal, start or integrator; or values so extreme (a duration of
            1e-300 s, a goal of 1e300 rad) that the rollout overflows: a non-finite
            result is never returned.
        """
        dt = _as_float(dt, "dt", positive=True)
        tau = self.duration if duration is None else _as_float(duration, "duration", positive=True)
        t_end = tau if t_end is None else _as_float(t_end, "t_end", positive=True)
        n_steps = _step_count(t_end, dt)
        g = self.goal if goal is None else _as_vector(goal, "goal", self.n_dims)
        start = self.y0 if y0 is None else _as_vector(y0, "y0", self.n_dims)
        name = self.integrator if integrator is None else _check_integrator(integrator)
        r = dt / tau
        disc = _discretization(name, r, self.alpha_z, self.beta_z)
        if disc.euler_phase and self.alpha_x * r >= 1.0:
            raise DMPError(f"dt={dt} s is too large for the Euler phase (needs dt < tau / alpha_x)")
        sub = 2 if disc.uses_midpoint else 1  # input samples per step
        ab = self.alpha_z * self.beta_z
        with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
            # forcing at every input sample
            f, x = _rollout_forcing(
                sub * n_steps + 1,
                r / sub,
                self.alpha_x,
                self.weights,
                disc.euler_phase,
            )
            u = f + ab * g
            y, z = _linear_rollout(disc, u, start)
            f = f[::sub]
            ydd = (ab * (g - y) - self.alpha_z * z + f) / (tau * tau)
            yd = z / tau
            t = np.arange(n_steps + 1) * dt
        for name, arr in (("y", y), ("yd", yd), ("ydd", ydd), ("t", t)):
            if not np.all(np.isfinite(arr)):
                raise DMPError(
                    f"the rollout overflowed (non-finite {name}): dt={dt:.3g} s, "
                    f"duration={tau:.3g} s, t_end={t_end:.3g} s and the goal or start "
                    "are too extreme"
                )
        goals = np.broadcast_to(g, y.shape)
        return Trajectory(t=t, y=y, yd=yd, ydd=ydd, x=x[::sub], goal=goals)

    def rollout(
        self,
        dt: float,
        duration: float | None = None,
        goal: Any = None,
        integrator: str | None = None,
        *,
        t_end: float | None = None,
        y0: Any = None,
    ) -> np.ndarray:
        """Positions (K, D) in rad from the start to the end of ``duration``.

        Same arguments as :meth:`trajectory`, which also returns velocities and
        accelerations.
        """
        return self.trajectory(dt, duration, goal, integrator=integrator, t_end=t_end, y0=y0).y

    def runner(
        self,
        dt: float,
        *,
        duration: float | None = None,
        goal: Any = None,
        integrator: str | None = None,
        goal_filter: str = "first",
        alpha_g: float = DEFAULT_ALPHA_G,
        phase_stop: float = 0.0,
        y0: Any = None,
    ) -> DMPRunner:
        """A :class:`DMPRunner` for a control loop at period ``dt`` (s)."""
        from gpdmp.core.dmp.runner import DMPRunner

        return DMPRunner(
            self,
            dt,
            duration=duration,
            goal=goal,
            integrator=integrator,
            goal_filter=goal_filter,
            alpha_g=alpha_g,
            phase_stop=phase_stop,
            y0=y0,
        )

    # ------------------------------------------------------------------ changes

    def with_params(self, **changes: Any) -> DMP:
        """A copy with some fields changed (``goal=...``, ``duration=...``)."""
        fields = self.to_dict()
        unknown = set(changes) - set(fields)
        if unknown:
            raise DMPError(f"unknown DMP fields {sorted(unknown)}")
        fields.update(changes)
        return DMP.from_dict(fields)

    # ------------------------------------------------------------------ persistence

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python dict (lists and floats); JSON round trip is exact."""
        return {
            "format": "gpdmp.DMP",
            "version": FORMAT_VERSION,
            "y0": self.y0.tolist(),
            "goal": self.goal.tolist(),
            "duration": self.duration,
            "weights": self.weights.tolist(),
            "alpha_z": self.alpha_z,
            "beta_z": self.beta_z,
            "alpha_x": self.alpha_x,
            "integrator": self.integrator,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DMP:
        """Inverse of :meth:`to_dict`; also accepts arrays as values."""
        if not isinstance(data, Mapping):
            raise DMPError(f"a DMP dict must be a mapping, got {type(data).__name__}")
        fmt = data.get("format", "gpdmp.DMP")
        if fmt != "gpdmp.DMP":
            raise DMPError(f"not a gpdmp.DMP dict (format={fmt!r})")
        version = data.get("version", FORMAT_VERSION)
        if version != FORMAT_VERSION:
            raise DMPError(f"unsupported DMP format version {version!r}")
        try:
            return cls(
                y0=data["y0"],
                goal=data["goal"],
                duration=data["duration"],
                weights=data["weights"],
                alpha_z=data.get("alpha_z", DEFAULT_ALPHA_Z),
                beta_z=data.get("beta_z"),
                alpha_x=data.get("alpha_x", DEFAULT_ALPHA_X),
                integrator=data.get("integrator", "rk4"),
            )
        except KeyError as exc:
            raise DMPError(f"DMP dict is missing the key {exc.args[0]!r}") from exc

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`."""
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> DMP:
        """Inverse of :meth:`to_json`."""
        try:  # bounded: deeply nested JSON is an error, not a RecursionError
            data = load_json(text, error_cls=DMPError, what="DMP", allow_nan=True)
        except DMPError as exc:
            raise DMPError(f"invalid DMP JSON: {exc}") from None
        return cls.from_dict(data)

    def save(self, path: str | Path) -> Path:
        """Write to ``.json`` or ``.npz`` (by suffix), atomically (temp file + rename)."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".json", ".npz"):
            raise DMPError(f"DMP files end in .json or .npz, got {path.name!r}")
        if suffix == ".json":
            atomic_write_text(path, self.to_json(), error_cls=DMPError)
        else:
            d = self.to_dict()
            with atomic_write(path, "wb", error_cls=DMPError) as fh:
                np.savez(
                    fh,
                    y0=self.y0,
                    goal=self.goal,
                    weights=self.weights,
                    scalars=np.array([d["duration"], d["alpha_z"], d["beta_z"], d["alpha_x"]]),
                    integrator=np.array(self.integrator),
                    version=np.array(FORMAT_VERSION),
                )
        return path

    @classmethod
    def load(cls, path: str | Path) -> DMP:
        """Read a file written by :meth:`save` (no pickle)."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".json":  # a regular file only, bounded size and depth
            try:
                data = load_json(path, error_cls=DMPError, what="gpdmp DMP file", allow_nan=True)
            except DMPError as exc:
                raise DMPError(f"{path.name} is not a gpdmp DMP file: {exc}") from None
            return cls.from_dict(data)
        if suffix != ".npz":
            raise DMPError(f"DMP files end in .json or .npz, got {path.name!r}")
        npz = load_npz(
            path,
            DMPError,
            "gpdmp DMP file",
            required=("y0", "goal", "weights", "scalars", "integrator", "version"),
        )
        try:
            scalars = npz["scalars"]
            return cls.from_dict(
                {
                    "version": int(npz["version"]),
                    "y0": npz["y0"],
                    "goal": npz["goal"],
                    "weights": npz["weights"],
                    "duration": float(scalars[0]),
                    "alpha_z": float(scalars[1]),
                    "beta_z": float(scalars[2]),
                    "alpha_x": float(scalars[3]),
                    "integrator": str(npz["integrator"]),
                }
            )
        except (KeyError, IndexError, ValueError, TypeError) as exc:
            if isinstance(exc, DMPError):
                raise
            raise DMPError(f"{path.name} is not a gpdmp DMP file: {exc}") from exc

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DMP):
            return NotImplemented
        return (
            np.array_equal(self.y0, other.y0)
            and np.array_equal(self.goal, other.goal)
            and np.array_equal(self.weights, other.weights)
            and self.duration == other.duration
            and self.alpha_z == other.alpha_z
            and self.beta_z == other.beta_z
            and self.alpha_x == other.alpha_x
            and self.integrator == other.integrator
        )

    __hash__ = None  # type: ignore[assignment]


def _check_n_basis(n_basis: Any, n_samples: int) -> int:
    """The number of basis functions, an integer >= 1 that ``n_samples`` samples can fit."""
    if isinstance(n_basis, bool) or not isinstance(n_basis, (int, np.integer)):
        raise DMPError(f"n_basis must be an integer, got {n_basis!r}")
    n_basis = int(n_basis)
    if n_basis < 1:
        raise DMPError(f"n_basis must be at least 1, got {n_basis}")
    if n_samples < max(n_basis, 3):
        raise DMPError(
            f"demonstration has {n_samples} samples, fewer than the "
            f"{max(n_basis, 3)} needed for {n_basis} basis functions"
        )
    return n_basis


def _fit_rhs(op: Any, y_fit: np.ndarray, ab: float) -> np.ndarray:
    """The right-hand side of the fit's recursion, one row per sample (and the resting tail).

    ``(p2 - tr p1) + det p0 - c g`` on the positions padded with the goal
    (``ab = alpha_z beta_z``).
    """
    n_samples = y_fit.shape[0]
    goal = y_fit[-1]
    padded = np.empty((n_samples + op.n_tail, y_fit.shape[1]))
    padded[:n_samples] = y_fit
    padded[n_samples:] = goal
    rhs = np.empty((padded.shape[0] - 1, y_fit.shape[1]))
    rhs[0] = y_fit[1] - op.a00 * y_fit[0] - (ab * op.first_sum) * goal
    body = rhs[1:]  # (p2 - tr p1) + det p0 - c g, written in place
    np.multiply(padded[1:-1], op.tr, out=body)
    np.subtract(padded[2:], body, out=body)
    body += op.det * padded[:-2]
    body -= (ab * op.taps_sum) * goal
    return rhs
