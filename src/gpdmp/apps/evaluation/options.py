"""The settings of one evaluation (:func:`~gpdmp.apps.evaluation.evaluate_skill`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, TypeVar

from gpdmp.errors import SkillError
from gpdmp.robot.hoap3 import HOAP3

__all__ = ["EvaluationOptions", "ProgressCallback", "with_keywords"]

ProgressCallback = Callable[[str, int, int], None]
T = TypeVar("T")


def with_keywords(cls: type[T], options: T | None, keywords: Mapping[str, Any], caller: str) -> T:
    """The dataclass ``options`` (default ``cls()``) with ``keywords`` replacing fields.

    Raises
    ------
    TypeError
        A keyword that is not a field of ``cls`` (as for ``caller``'s unknown keyword).
    """
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    bad = sorted(set(keywords) - set(names))
    if bad:
        raise TypeError(f"{caller}() got an unexpected keyword argument {bad[0]!r}")
    base = {k: getattr(options, k) for k in names} if options is not None else {}
    return cls(**{**base, **keywords})


@dataclass(frozen=True, eq=False)
class EvaluationOptions:
    """The keyword arguments of :func:`~gpdmp.apps.evaluation.evaluate_skill`.

    Attributes
    ----------
    seed
        Seeds the held-out targets, the random order, the optimizer restarts and
        the imperfect HOAP-3 model.
    quick
        Fewer held-out targets (20 instead of 60), a coarser learning curve
        (sizes 20, 60, 100, all) and one optimizer restart in the curve.
    query
        ``"endpoint"`` or ``"camera_endpoint"`` (learn from where the cameras saw
        the hand; the errors stay against the true endpoints). Held-out targets
        need a camera view, so with ``"camera_endpoint"`` only LOO is measured
        unless ``heldout`` demonstrations with camera endpoints are given.
    n_heldout
        Number of held-out targets (default 60, quick 20; 0 for none).
    heldout
        Held-out demonstrations to use instead of generating them.
    curve_sizes
        Learning-curve sizes (default 20, 30, ..., 80, then 100, 120, ... and all
        demonstrations; ``()`` for no curve).
    curve_orders
        Orders of the learning curve (:data:`~gpdmp.apps.evaluation.ORDERS`;
        ``"active_ivr"``, integrated variance reduction, is measured on request).
    kinematics
        The arm that scores every method: forward kinematics (default
        :class:`~gpdmp.robot.hoap3.HOAP3`), or any arm of the :mod:`gpdmp.robot.arm`
        protocol (see ``heldout_teacher``, ``model_kinematics``, ``nullspace``).
    n_basis, hyperparameters, gp_options
        The skill's settings (:meth:`~gpdmp.learning.skill.Skill.from_demonstrations`).
    shared_backend
        Backend of the shared-kernel baseline
        (:class:`~gpdmp.apps.evaluation.SharedKernelGP`).
    rate_hz
        Rollout rate, Hz (the paper: 120).
    n_loo_check
        Points on which the GP's closed-form LOO is compared with explicit refits.
    gp_loo
        How the GP's leave-one-out parameters are computed: ``"closed_form"``
        (R&W eq. 5.12, hyperparameters and preprocessing at their full-data
        values), ``"explicit"`` (refit without each demonstration, hyperparameters
        fixed: :func:`~gpdmp.apps.evaluation.explicit_gp_loo`) or ``"auto"``: the
        closed form where it is exact (zero mean function), else explicit.
    refined
        Also measure the GP with the opt-in kinematic refinement (method
        ``"gp_refined"``); needs a kinematic model with ``jacobian``.
    progress
        ``True`` for rich progress bars, or a callable ``(stage, done, total)``.
    model_kinematics
        The kinematic model the *methods* use (the refinement, the redundancy
        methods, LWR's bandwidth choice), when it is not the arm that scores
        them: e.g. an imperfect model of the arm
        (:func:`gpdmp.robot.redundancy.imperfect_model`). Default: for the HOAP-3
        an imperfect model of it, :func:`gpdmp.robot.redundancy.imperfect_hoap3`
        ``(seed)`` (joint zeros about 1 degree off, link lengths about 2 mm off),
        so that no method is scored by the kinematics it uses; for another arm:
        ``kinematics``. ``"exact"``: the methods use the scoring arm itself (rows
        labelled "exact model (not a fair comparison)").
    heldout_teacher
        Makes the held-out demonstrations for an arm that is not the HOAP-3: a
        callable ``(n, seed, exclude_m) -> (demonstrations, counts)``, e.g.
        :func:`gpdmp.teach.arm.heldout_teacher` ``(arm)``. Default: the HOAP-3
        teacher for the HOAP-3; for another arm with the arm protocol
        (``joint_limits_rad``, ``initial_posture_rad``, ...) the teacher of
        :mod:`gpdmp.teach.arm`, its targets inside that arm's layout region.
    nullspace
        Also measure the redundancy methods (:mod:`gpdmp.robot.redundancy`; rows
        ``"gp_calibrated"``, ``"gp_canonical"``, ``"gp_canonical_calibrated"``).
        Default (None): measured.
    teacher
        The :class:`~gpdmp.teach.hoap3.TeachingConfig` the demonstrations were
        taught with, recorded in the settings when the held-out demonstrations
        are given or none are made (made ones come from the default teacher).
    methods
        Names of the methods to measure (:func:`~gpdmp.apps.evaluation.registered_methods`),
        in the registry's order; default all. ``"gp"`` is always measured.
    """

    seed: int = 0
    quick: bool = False
    query: str = "endpoint"
    n_heldout: int | None = None
    heldout: Sequence[Any] | None = None
    curve_sizes: Sequence[int] | None = None
    curve_orders: Sequence[str] = ("grid", "random", "active")
    kinematics: Any | None = None
    n_basis: int = 25
    hyperparameters: Any = "per_group"
    gp_options: Mapping[str, Any] | None = None
    shared_backend: str = "auto"
    rate_hz: float = 120.0
    n_loo_check: int = 3
    gp_loo: str = "auto"
    refined: bool = True
    progress: bool | ProgressCallback = False
    model_kinematics: Any | None = None
    heldout_teacher: Any | None = None
    nullspace: bool | None = None
    teacher: Any | None = None
    methods: Sequence[str] | None = None

    @classmethod
    def of(
        cls, options: EvaluationOptions | None, keywords: Mapping[str, Any]
    ) -> EvaluationOptions:
        """``options`` (default all defaults) with ``keywords`` replacing fields.

        Raises
        ------
        TypeError
            A keyword that is not a field (as for a function's unknown keyword).
        """
        return with_keywords(cls, options, keywords, "evaluate_skill")

    def check(self) -> None:
        """:class:`SkillError` naming the first bad setting."""
        if self.query not in ("endpoint", "camera_endpoint"):
            raise SkillError(f"query must be 'endpoint' or 'camera_endpoint', got {self.query!r}")
        if self.gp_loo not in ("auto", "closed_form", "explicit"):
            raise SkillError(
                f"gp_loo must be 'auto', 'closed_form' or 'explicit', got {self.gp_loo!r}"
            )
        mk = self.model_kinematics
        if isinstance(mk, str) and mk != "exact":
            raise SkillError(f"model_kinematics must be a kinematic model or 'exact', got {mk!r}")

    @property
    def scoring_arm(self) -> Any:
        """The arm that scores every method (``kinematics``, default the HOAP-3)."""
        return self.kinematics or HOAP3()

    @property
    def on_hoap3(self) -> bool:
        """Whether the scoring arm is the HOAP-3."""
        return self.kinematics is None or isinstance(self.kinematics, HOAP3)

    def enabled(self, switch: str | None) -> bool:
        """Whether the boolean field ``switch`` is on (None counts as on; no switch: on)."""
        value = None if switch is None else getattr(self, switch)
        return True if value is None else bool(value)
