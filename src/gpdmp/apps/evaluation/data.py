"""What every evaluation method is fitted on: the demonstrations' DMPs and the reference skill."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpdmp.apps.evaluation.heldout import attr3
from gpdmp.apps.evaluation.options import EvaluationOptions, ProgressCallback
from gpdmp.core.dmp import DMP
from gpdmp.learning.skill import Skill

__all__ = ["TrainingData", "fit_skill", "prepare_training"]

#: How the GP-based methods' leave-one-out is computed.
CLOSED_FORM_LOO = "closed form (R&W eq. 5.12)"
EXPLICIT_LOO = "explicit refit per demonstration, hyperparameters fixed"


def fit_skill(
    queries: np.ndarray,
    dmps: Sequence[DMP],
    endpoints: np.ndarray,
    names: Sequence[str],
    **opts: Any,
) -> Skill:
    """:meth:`Skill.from_dmps` of the queries (n, 3), DMPs, true endpoints (n, 3) and joints."""
    return Skill.from_dmps(queries, dmps, endpoints=endpoints, joint_names=names, **opts)


@dataclass(frozen=True, eq=False)
class TrainingData:
    """The training set every method learns from, and the model of the arm it may use.

    Attributes
    ----------
    queries_m
        What the skill is asked for each demonstration (n, 3), metres.
    endpoints_m
        Each demonstration's true endpoint (n, 3), metres: where its
        leave-one-out movement must end.
    dmps
        Each demonstration's DMP (the same for every method).
    joint_names
        The joints, in the DMPs' order.
    skill_options
        Keyword arguments of :meth:`Skill.from_dmps` the GP-based methods share
        (``hyperparameters``, ``gp_options``).
    reference
        The paper's GP skill on all demonstrations: its parameter layout and
        demonstrated durations serve the methods that predict parameters.
    reference_fit_s
        Seconds it took to fit ``reference``.
    loo_kind
        How the GP-based methods compute leave-one-out: :data:`CLOSED_FORM_LOO`
        or :data:`EXPLICIT_LOO`.
    model
        The kinematic model the methods may use (an imperfect model of the
        scoring arm, or the scoring arm itself when ``model_is_exact``).
    model_is_exact
        Whether ``model`` is the arm that scores the methods (not a fair comparison).
    options
        The evaluation's options (each method reads its own settings).
    report
        Progress callback ``(stage, done, total)``, or None.
    """

    queries_m: np.ndarray
    endpoints_m: np.ndarray
    dmps: list[DMP]
    joint_names: tuple[str, ...]
    skill_options: dict[str, Any]
    reference: Skill
    reference_fit_s: float
    loo_kind: str
    model: Any
    model_is_exact: bool
    options: EvaluationOptions
    report: ProgressCallback | None = None
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def query_kind(self) -> str:
        """``"endpoint"`` or ``"camera_endpoint"``."""
        return self.options.query

    @property
    def closed_form_loo(self) -> bool:
        """Whether the GP-based methods use the closed-form leave-one-out."""
        return self.loo_kind == CLOSED_FORM_LOO

    @property
    def model_note(self) -> dict[str, Any]:
        """The ``"model"`` detail of a method that uses :attr:`model`."""
        if self.model_is_exact:
            return {"model": "exact (the scoring arm itself: not a fair comparison)"}
        return {"model": str(getattr(self.model, "name", type(self.model).__name__))}

    @property
    def exact_tag(self) -> str:
        """Label suffix of a method that uses the scoring arm as its model."""
        return " [exact model (not a fair comparison)]" if self.model_is_exact else ""

    def skill(self, dmps: Sequence[DMP] | None = None, **opts: Any) -> Skill:
        """A GP skill on these demonstrations (or on ``dmps``), the shared options plus ``opts``."""
        kw = {"query_kind": self.query_kind, **opts, **self.skill_options}
        return fit_skill(
            self.queries_m,
            self.dmps if dmps is None else dmps,
            self.endpoints_m,
            self.joint_names,
            **kw,
        )

    def cached(self, key: str, make: Callable[[], Any]) -> Any:
        """``make()`` once per evaluation under ``key`` (e.g. DMPs two methods share)."""
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]


def prepare_training(
    demos: Sequence[Any],
    options: EvaluationOptions,
    model: Any,
    model_is_exact: bool,
    report: ProgressCallback | None,
) -> tuple[TrainingData, float]:
    """Fit each demonstration's DMP and the reference GP skill; and the DMP fitting time, s."""
    t0 = time.perf_counter()
    names = tuple(demos[0].joint_names)
    dmps = []
    for i, d in enumerate(demos):
        dmps.append(DMP.fit(d.positions, 1.0 / d.rate_hz, options.n_basis))
        if report and (i % 10 == 9 or i == len(demos) - 1):
            report("fitting DMPs", i + 1, len(demos))
    queries = np.stack([attr3(d, options.query) for d in demos])
    ends = np.stack([attr3(d, "endpoint") for d in demos])
    fit_dmps_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    skill_options: dict[str, Any] = {
        "hyperparameters": options.hyperparameters,
        "gp_options": {"seed": int(options.seed), **(options.gp_options or {})},
    }
    reference = fit_skill(queries, dmps, ends, names, query_kind=options.query, **skill_options)
    reference_fit_s = time.perf_counter() - t0
    exact = reference.gp.mean == "zero"
    closed = options.gp_loo == "closed_form" or (options.gp_loo == "auto" and exact)
    data = TrainingData(
        queries,
        ends,
        dmps,
        names,
        skill_options,
        reference,
        reference_fit_s,
        CLOSED_FORM_LOO if closed else EXPLICIT_LOO,
        model,
        model_is_exact,
        options,
        report,
    )
    return data, fit_dmps_s
