"""Evaluation methods: one class per method behind one small protocol, and their registry.

A method is fitted on the :class:`~gpdmp.apps.evaluation.data.TrainingData` and
answers with DMPs, the movements it would play: one per demonstration left out
(:meth:`Fitted.loo`) and one per held-out query (:meth:`Fitted.predict`). The
evaluation scores every answer in the same way
(:func:`~gpdmp.apps.evaluation.scoring.reach_errors`), so a method never sees
the arm that scores it. Adding a method is one class::

    @register_method
    class Replay(EvaluationMethod):
        name = "replay"

        def fit(self, data):
            return ReplayAnswers(data)   # a Fitted: label, details, loo(), predict()

The registry's order is the table's order; :data:`METHODS` are the built-in ones.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from gpdmp.apps.evaluation.baselines import (
    LocallyWeightedRegression,
    NearestDemonstration,
    SharedKernelGP,
    explicit_gp_loo,
)
from gpdmp.apps.evaluation.data import TrainingData
from gpdmp.apps.evaluation.scoring import parameter_movements
from gpdmp.core.dmp import DMP
from gpdmp.errors import SkillError
from gpdmp.learning.skill import Skill, refine_goals

__all__ = [
    "METHODS",
    "EvaluationMethod",
    "Fitted",
    "Scorer",
    "method_class",
    "register_method",
    "registered_methods",
    "unregister_method",
]

#: ``(movements, truths_m) -> errors_m``: the evaluation's scoring of DMPs against
#: where the hand must end (q, 3).
Scorer = Callable[[Sequence[DMP], np.ndarray], np.ndarray]


@dataclass(eq=False)
class Fitted(abc.ABC):
    """A method fitted on all demonstrations: its answers, label and details.

    Attributes
    ----------
    label
        Human-readable description (what was used).
    details
        Method settings (bandwidth, backend, hyperparameters, ...), JSON-ready.
    settings
        Entries the method adds to the evaluation's settings, JSON-ready.
    fit_time_s
        The fitting time, seconds, when the fit happened before
        :meth:`EvaluationMethod.fit` (None: the evaluation times ``fit``).
    """

    label: str
    details: dict[str, Any] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    fit_time_s: float | None = None

    @abc.abstractmethod
    def loo(self) -> Sequence[DMP]:
        """Leave-one-out answers (n): each demonstration's movement from the others."""

    @abc.abstractmethod
    def predict(self, queries_m: np.ndarray) -> Sequence[DMP]:
        """The movement for each query (q, 3), metres."""

    def finish(self, score: Scorer) -> None:  # noqa: B027 - an optional hook
        """Diagnostics that need the scoring (into :attr:`details`, :attr:`settings`)."""


class EvaluationMethod(abc.ABC):
    """One evaluation method: a name, what it needs, and ``fit(data) -> Fitted``.

    Class attributes
    ----------------
    name
        Key of the method's row (and of the registry).
    needs_model
        Whether it uses a kinematic model with ``jacobian`` (skipped without one).
    switch
        The :class:`~gpdmp.apps.evaluation.EvaluationOptions` flag that turns it
        on (``"refined"``, ``"nullspace"``), or None (always on).
    stage
        The ``timing_s`` entry its time is added to.
    """

    name: ClassVar[str]
    needs_model: ClassVar[bool] = False
    switch: ClassVar[str | None] = None
    stage: ClassVar[str] = "baselines"

    @abc.abstractmethod
    def fit(self, data: TrainingData) -> Fitted:
        """Fit on all demonstrations."""


# ----------------------------------------------------------------------------- the registry
_REGISTRY: dict[str, type[EvaluationMethod]] = {}


def register_method(cls: type[EvaluationMethod]) -> type[EvaluationMethod]:
    """Register an :class:`EvaluationMethod` subclass under its ``name`` (a class decorator).

    Raises
    ------
    SkillError
        Not an :class:`EvaluationMethod` with a name, or the name is taken.
    """
    name = getattr(cls, "name", None)
    if not (isinstance(cls, type) and issubclass(cls, EvaluationMethod)):
        raise SkillError(f"{cls!r} is not an EvaluationMethod subclass")
    if not isinstance(name, str) or not name:
        raise SkillError(f"{cls.__name__} has no name")
    if name in _REGISTRY:
        raise SkillError(f"an evaluation method named {name!r} is already registered")
    _REGISTRY[name] = cls
    return cls


def unregister_method(name: str) -> None:
    """Remove the method ``name`` from the registry (KeyError if it is not there)."""
    del _REGISTRY[name]


def registered_methods() -> tuple[str, ...]:
    """Names of the registered methods, in table order."""
    return tuple(_REGISTRY)


def method_class(name: str) -> type[EvaluationMethod]:
    """The class registered as ``name`` (:class:`SkillError` naming the known ones)."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise SkillError(f"unknown method {name!r}; known: {', '.join(_REGISTRY)}") from None


# ----------------------------------------------------------------------------- GP skills
def _movements(batch: Any) -> list[DMP]:
    return [batch.dmp(i) for i in range(len(batch))]


@dataclass(eq=False, kw_only=True)
class SkillAnswers(Fitted):
    """The answers of a GP skill: its queries, and its leave-one-out (closed form or refits).

    ``refine``: the kinematic refinement of the goals (None: the skill's own setting).
    """

    skill: Skill
    data: TrainingData
    refine: bool | None = None

    def loo(self) -> Sequence[DMP]:
        """Closed form (R&W eq. 5.12) or explicit refits (:func:`explicit_gp_loo`)."""
        skill, data = self.skill, self.data
        if data.closed_form_loo:
            return _movements(skill.loo(refine=self.refine))
        if not self.refine:
            return parameter_movements(skill, explicit_gp_loo(skill))
        return self._refined_refits()

    def _refined_refits(self) -> list[DMP]:
        skill, data = self.skill, self.data
        if data.report:
            data.report("GP leave-one-out refits (refined)", 0, 1)
        out = explicit_gp_loo(skill)
        n_params = skill.layout.n_params
        p_loo = out[:, :n_params].copy()
        # aimed at the left-out query, or at the left-out prediction of the true
        # endpoint (camera-trained skill), as Skill.loo
        aim = data.queries_m if skill.query_kind == "endpoint" else out[:, n_params:]
        goal = skill.layout.goal
        p_loo[:, goal] = refine_goals(
            skill.kinematics,  # type: ignore[arg-type]
            p_loo[:, goal],
            aim,
            skill.refine_steps,
        )
        if data.report:
            data.report("GP leave-one-out refits (refined)", 1, 1)
        return [skill.dmp_from_parameters(p) for p in p_loo]

    def predict(self, queries_m: np.ndarray) -> Sequence[DMP]:
        """The skill's answers (extrapolating outside its workspace)."""
        return _movements(self.skill.query_batch(queries_m, extrapolate=True, refine=self.refine))


@dataclass(eq=False, kw_only=True)
class PaperGPAnswers(SkillAnswers):
    """The paper's GP: its explicit LOO refits are reported and checked against the closed form."""

    _explicit: np.ndarray | None = field(default=None, init=False, repr=False)

    def loo(self) -> Sequence[DMP]:
        """As :meth:`SkillAnswers.loo`; explicit refits keep their parameters for the check."""
        skill, data = self.skill, self.data
        if data.closed_form_loo:
            return super().loo()
        if data.report:
            data.report("GP leave-one-out refits", 0, 1)
        self._explicit = explicit_gp_loo(skill)
        if data.report:
            data.report("GP leave-one-out refits", 1, 1)
        return parameter_movements(skill, self._explicit)

    def finish(self, score: Scorer) -> None:
        """The closed-form LOO error, and the closed form against explicit refits."""
        skill, data = self.skill, self.data
        closed = np.asarray(skill.gp.loo().mean)
        closed_err = score(_movements(skill.loo()), data.endpoints_m)
        self.details["closed_form_loo_mean_error_mm"] = float(closed_err.mean() * 1000)
        self.settings["gp_loo_check"] = self._check(closed, closed_err, score)

    def _check(self, closed: np.ndarray, closed_err: np.ndarray, score: Scorer) -> Any:
        skill, data = self.skill, self.data
        n = len(data.dmps)
        k = max(0, min(data.options.n_loo_check, n))
        idx = np.unique(np.linspace(0, n - 1, k).astype(int))
        if not len(idx):
            return None
        explicit = (
            self._explicit[idx] if self._explicit is not None else explicit_gp_loo(skill, idx)
        )
        e_exp = score(parameter_movements(skill, explicit), data.endpoints_m[idx])
        return {
            "n_points": len(idx),
            "indices": idx.tolist(),
            "mean_function": skill.gp.mean,
            "max_difference_mm": float(np.max(np.abs(e_exp - closed_err[idx])) * 1000),
            "max_parameter_difference": float(np.max(np.abs(explicit - closed[idx]))),
            "closed_form_mean_error_mm": float(closed_err.mean() * 1000),
        }


@register_method
class PaperGP(EvaluationMethod):
    """The paper's method: the GP skill of the parameter field, no kinematics."""

    name = "gp"
    stage = "gp"

    def fit(self, data: TrainingData) -> Fitted:
        """The reference skill itself (fitted once, before the held-out targets are drawn)."""
        skill = data.reference
        hyper = data.options.hyperparameters
        details = {
            "hyperparameters": {
                k: {
                    "signal_std": v.signal_std,
                    "noise_std": v.noise_std,
                    "lengthscales_m": list(v.lengthscales),
                }
                for k, v in skill.gp.hyperparameters.items()
            },
            "mean": skill.gp.mean,
            "loo": data.loo_kind,
        }
        label = (
            "GP per-group hyperparameters (gpdmp)"
            if hyper == "per_group"
            else f"GP hyperparameters={hyper!r} (gpdmp)"
        )
        return PaperGPAnswers(
            label, details, fit_time_s=data.reference_fit_s, skill=skill, data=data
        )


@register_method
class RefinedGP(EvaluationMethod):
    """The GP with the opt-in kinematic refinement of its goals towards the query."""

    name = "gp_refined"
    needs_model = True
    switch = "refined"
    stage = "gp_refined"

    def fit(self, data: TrainingData) -> Fitted:
        """A skill with the model as its kinematics (it refines every answer)."""
        skill = data.skill(kinematics=data.model)
        details = {
            "refine_steps": int(skill.refine_steps),
            "loo": data.loo_kind + "; goals refined towards the left-out query",
            "outputs": "the parameter field + the true endpoint (group 'endpoint')",
            "beyond_the_paper": True,
            **data.model_note,
        }
        label = "GP + kinematic refinement" + (data.exact_tag or ", imperfect model")
        return SkillAnswers(label, details, skill=skill, data=data, refine=True)


def _canonical_dmps(data: TrainingData) -> list[DMP]:
    from gpdmp.robot.redundancy import canonical_dmps

    return data.cached("canonical_dmps", lambda: canonical_dmps(data.model, data.dmps))


@register_method
class CalibratedGP(EvaluationMethod):
    """The GP refined towards the model's image of the target (the model's error calibrated)."""

    name = "gp_calibrated"
    needs_model = True
    switch = "nullspace"
    stage = "gp_redundancy"

    def fit(self, data: TrainingData) -> Fitted:
        """A skill that also predicts FK_model(goal) and refines towards that prediction."""
        skill = data.skill(query_kind="camera_endpoint", kinematics=data.model)
        details = {
            "outputs": "the parameter field + FK_model(goal) (group 'endpoint')",
            "refinement": "the goal refined in the model towards the GP's prediction of "
            "FK_model at the target: the model's error is calibrated by the demonstrations",
            "loo": data.loo_kind,
            "beyond_the_paper": True,
            **data.model_note,
        }
        label = "GP + refinement aimed at the model's image of the target" + data.exact_tag
        return SkillAnswers(label, details, skill=skill, data=data, refine=True)


@register_method
class CanonicalGP(EvaluationMethod):
    """The GP on canonical null-space goals (:func:`gpdmp.robot.redundancy.canonical_dmps`)."""

    name = "gp_canonical"
    needs_model = True
    switch = "nullspace"
    stage = "gp_redundancy"

    def fit(self, data: TrainingData) -> Fitted:
        """A skill on the demonstrations' DMPs with their goals moved to the canonical posture."""
        skill = data.skill(_canonical_dmps(data))
        details = {
            "goals": "each demonstrated goal moved along its self-motion (hand fixed in the "
            "model) to the posture nearest the model's initial posture",
            "loo": data.loo_kind,
            "beyond_the_paper": True,
            **data.model_note,
        }
        label = "GP on canonical null-space goals" + data.exact_tag
        return SkillAnswers(label, details, skill=skill, data=data)


@register_method
class CanonicalCalibratedGP(EvaluationMethod):
    """Canonical goals and the calibrated refinement together."""

    name = "gp_canonical_calibrated"
    needs_model = True
    switch = "nullspace"
    stage = "gp_redundancy"

    def fit(self, data: TrainingData) -> Fitted:
        """The calibrated skill on the canonical DMPs."""
        skill = data.skill(
            _canonical_dmps(data), query_kind="camera_endpoint", kinematics=data.model
        )
        details = {"loo": data.loo_kind, "beyond_the_paper": True, **data.model_note}
        label = "GP canonical goals + calibrated refinement" + data.exact_tag
        return SkillAnswers(label, details, skill=skill, data=data, refine=True)


# ----------------------------------------------------------------------------- baselines
@dataclass(eq=False, kw_only=True)
class ModelAnswers(Fitted):
    """The answers of a model with ``loo()`` and ``predict(queries)``.

    ``to_movements`` turns the model's output (DMPs or parameter vectors) into DMPs.
    """

    model: Any
    to_movements: Callable[[Any], Sequence[DMP]] = list

    def loo(self) -> Sequence[DMP]:
        """The model's leave-one-out answers."""
        return self.to_movements(self.model.loo())

    def predict(self, queries_m: np.ndarray) -> Sequence[DMP]:
        """The model's answers at the queries."""
        return self.to_movements(self.model.predict(queries_m))


@register_method
class Nearest(EvaluationMethod):
    """Play the demonstration whose query is nearest the target (its own DMP)."""

    name = "nearest"

    def fit(self, data: TrainingData) -> Fitted:
        """:class:`~gpdmp.apps.evaluation.NearestDemonstration`."""
        near = NearestDemonstration(data.queries_m, data.dmps)
        details = {
            "dmp": "the nearest demonstration's own DMP (its start, goal, weights, duration)"
        }
        return ModelAnswers("nearest demonstration", details, model=near)


@register_method
class LWR(EvaluationMethod):
    """Locally weighted regression of the parameters (Ude et al. 2010), bandwidth by LOO."""

    name = "lwr"

    def fit(self, data: TrainingData) -> Fitted:
        """:class:`~gpdmp.apps.evaluation.LocallyWeightedRegression`; the bandwidth minimises
        the mean hand error (in the model) of the leave-one-out goals."""
        ref, model, ends = data.reference, data.model, data.endpoints_m
        gcols = ref.layout.goal

        def goal_score(p: np.ndarray) -> float:
            return float(
                np.mean(np.linalg.norm(model.forward_kinematics(p[:, gcols]) - ends, axis=1))
            )

        lwr = LocallyWeightedRegression(data.queries_m, ref.parameters, score=goal_score)
        widths = lwr.bandwidths_m
        details = {
            "bandwidth_m": lwr.bandwidth_m,
            "bandwidth_choice": "leave-one-out over "
            f"{len(widths)} widths {widths[0]:.3f}-{widths[-1]:.3f} m "
            "(mean hand error of the predicted goal)",
        }
        return ModelAnswers(
            "locally weighted regression (Ude 2010)",
            details,
            {"lwr_bandwidth_m": lwr.bandwidth_m},
            model=lwr,
            to_movements=lambda p: parameter_movements(ref, p),
        )


@register_method
class SharedGP(EvaluationMethod):
    """A GP with one kernel shared by all outputs (scikit-learn's, or gpdmp's)."""

    name = "shared_gp"

    def fit(self, data: TrainingData) -> Fitted:
        """:class:`~gpdmp.apps.evaluation.SharedKernelGP` with two optimizer restarts."""
        ref, opts = data.reference, data.options
        shared = SharedKernelGP(
            data.queries_m,
            ref.parameters,
            backend=opts.shared_backend,
            seed=opts.seed,
            n_restarts=2,
        )
        return ModelAnswers(
            shared.label,
            shared.describe(),
            {"shared_gp_backend": shared.backend},
            model=shared,
            to_movements=lambda p: parameter_movements(ref, p),
        )


#: Method keys of the built-in methods, in table order.
METHODS: tuple[str, ...] = registered_methods()
