"""The evaluation: held-out queries, every method fitted and scored, learning curves, settings.

:func:`evaluate_skill` is a composition: fit the demonstrations' DMPs and the
reference GP skill, select the held-out set, run each registered method
(:mod:`gpdmp.apps.evaluation.methods`) and score its answers with the true arm,
then the learning curves.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from gpdmp.apps.evaluation.curve import learning_curve
from gpdmp.apps.evaluation.data import TrainingData, prepare_training
from gpdmp.apps.evaluation.heldout import HeldoutSet, select_heldout
from gpdmp.apps.evaluation.methods import EvaluationMethod, method_class, registered_methods
from gpdmp.apps.evaluation.options import EvaluationOptions, ProgressCallback
from gpdmp.apps.evaluation.results import EvaluationResult, LearningCurve, MethodResult
from gpdmp.apps.evaluation.scoring import reach_errors
from gpdmp.core.dmp import DMP
from gpdmp.errors import SkillError

__all__ = ["evaluate_skill", "selected_methods"]

#: Settings the methods add, in the order they are written ahead of any others.
_METHOD_SETTINGS_ORDER = ("shared_gp_backend", "lwr_bandwidth_m", "gp_loo_check")


def evaluate_skill(
    demos: Sequence[Any], options: EvaluationOptions | None = None, **keywords: Any
) -> EvaluationResult:
    """Measure the reaching error of the GP skill and of every registered method.

    Parameters
    ----------
    demos
        The demonstrations (:class:`~gpdmp.learning.database.Demonstration`), e.g.
        ``teach_paper_set(seed).demonstrations`` or a database's ``all()``.
    options
        The settings (:class:`EvaluationOptions`); default all defaults.
    **keywords
        Fields of :class:`EvaluationOptions` (``seed=``, ``quick=``, ``kinematics=``,
        ...), replacing those of ``options``.

    Returns
    -------
    EvaluationResult

    Raises
    ------
    SkillError
        Fewer than 4 demonstrations, a bad option, an unknown method, or held-out
        targets asked for an arm that is neither the HOAP-3 nor follows the arm
        protocol, without ``heldout_teacher`` or ``heldout``.
    """
    t_total = time.perf_counter()
    opts = EvaluationOptions.of(options, keywords)
    demos = list(demos)
    if len(demos) < 4:
        raise SkillError(f"the evaluation needs at least 4 demonstrations, got {len(demos)}")
    opts.check()
    kin = opts.scoring_arm
    model_kinematics = _model_kinematics(opts, kin)
    model = kin if model_kinematics is None else model_kinematics
    chosen = selected_methods(opts, model)
    report, bar = _progress_reporter(opts.progress)
    timing: dict[str, float] = {}
    try:
        data, timing["fit_dmps"] = prepare_training(
            demos, opts, model, model_kinematics is None, report
        )
        t0 = time.perf_counter()
        held = select_heldout(data.reference.workspace, data.queries_m, opts, report)
        timing["heldout_demos"] = time.perf_counter() - t0
        methods, method_settings = _run_methods(chosen, data, held, kin, timing)
        t0 = time.perf_counter()
        curves = _curves(data, held, kin)
        timing["learning_curve"] = time.perf_counter() - t0
    finally:
        if bar is not None:
            bar.stop()
    timing["total"] = time.perf_counter() - t_total
    settings = _settings(data, held, method_settings, kin, model_kinematics)
    return EvaluationResult(
        methods, curves, data.endpoints_m, data.queries_m, held.truths_m, timing, settings,
        data.reference,
    )  # fmt: skip


def selected_methods(options: EvaluationOptions, model: Any) -> list[type[EvaluationMethod]]:
    """The method classes an evaluation runs, in registry order (``"gp"`` always first).

    Those of ``options.methods`` (default all registered), less those whose
    switch is off and, without a ``jacobian`` on ``model``, those that need one.
    """
    names = registered_methods() if options.methods is None else tuple(options.methods)
    for name in names:
        method_class(name)  # SkillError naming an unknown method
    order = ["gp", *(n for n in registered_methods() if n in names and n != "gp")]
    chosen = []
    for name in order:
        cls = method_class(name)
        if not options.enabled(cls.switch):
            continue
        if cls.needs_model and not hasattr(model, "jacobian"):
            continue
        chosen.append(cls)
    return chosen


def _model_kinematics(opts: EvaluationOptions, kin: Any) -> Any:
    """The methods' kinematic model, or None when they use the scoring arm itself."""
    mk = opts.model_kinematics
    if isinstance(mk, str):  # "exact" (checked)
        return None
    if mk is None and opts.on_hoap3:
        from gpdmp.robot.redundancy import imperfect_hoap3

        return imperfect_hoap3(int(opts.seed), arm=kin)
    return mk


def _run_methods(
    chosen: Sequence[type[EvaluationMethod]],
    data: TrainingData,
    held: HeldoutSet,
    kin: Any,
    timing: dict[str, float],
) -> tuple[dict[str, MethodResult], dict[str, Any]]:
    """Fit each method, score its answers; its row and the settings it adds."""
    rate = data.options.rate_hz

    def score(movements: Sequence[DMP], truths_m: np.ndarray) -> np.ndarray:
        return reach_errors(movements, truths_m, kin, rate_hz=rate)

    rows: dict[str, MethodResult] = {}
    added: dict[str, Any] = {}
    for i, cls in enumerate(chosen):
        t0 = time.perf_counter()
        fitted = cls().fit(data)
        fit_s = time.perf_counter() - t0 if fitted.fit_time_s is None else fitted.fit_time_s
        loo = score(fitted.loo(), data.endpoints_m)
        heldout = score(fitted.predict(held.queries_m), held.truths_m) if len(held) else np.zeros(0)
        fitted.finish(score)
        rows[cls.name] = MethodResult(cls.name, fitted.label, loo, heldout, fit_s, fitted.details)
        added.update(fitted.settings)
        spent = time.perf_counter() - t0 + (fitted.fit_time_s or 0.0)
        timing[cls.stage] = timing.get(cls.stage, 0.0) + spent
        if data.report:
            data.report("methods", i + 1, len(chosen))
    return rows, added


def _curve_sizes(options: EvaluationOptions, n: int) -> list[int]:
    sizes = options.curve_sizes
    if sizes is None:
        sizes = (
            [20, 60, 100, n]
            if options.quick
            else [*range(20, min(n, 81), 10), *range(100, n, 20), n]
        )
    return [int(s) for s in sizes if 2 <= int(s) <= n]


def _curves(data: TrainingData, held: HeldoutSet, kin: Any) -> dict[str, LearningCurve]:
    """The learning curves of :attr:`EvaluationOptions.curve_orders` on the held-out set."""
    opts = data.options
    sizes = _curve_sizes(opts, len(data.dmps))
    if not sizes or not len(held):
        return {}
    copts = dict(data.skill_options)
    if opts.quick:
        copts["gp_options"] = {**copts["gp_options"], "n_restarts": 1}
    total = len(sizes) * len(opts.curve_orders)
    done = [0]

    def tick() -> None:
        done[0] += 1
        if data.report:
            data.report("learning curves", done[0], total)

    return {
        order: learning_curve(
            data.queries_m,
            data.dmps,
            held.queries_m,
            held.truths_m,
            kin,
            order=order,
            sizes=sizes,
            seed=opts.seed,
            endpoints=data.endpoints_m,
            joint_names=data.joint_names,
            skill_options=copts,
            rate_hz=opts.rate_hz,
            progress=tick,
        )
        for order in opts.curve_orders
    }


def _model_settings(model_kinematics: Any) -> dict[str, Any]:
    if model_kinematics is None:
        return {"model": "exact (the scoring arm itself: not a fair comparison)"}
    out: dict[str, Any] = {
        "model": str(getattr(model_kinematics, "name", type(model_kinematics).__name__))
    }
    if hasattr(model_kinematics, "link_errors_m"):
        out["model_link_errors_m"] = model_kinematics.link_errors_m
    if hasattr(model_kinematics, "joint_offsets_rad"):
        out["model_joint_offsets_rad"] = np.asarray(model_kinematics.joint_offsets_rad).tolist()
    return out


def _settings(
    data: TrainingData,
    held: HeldoutSet,
    method_settings: dict[str, Any],
    kin: Any,
    model_kinematics: Any,
) -> dict[str, Any]:
    """The result's settings (JSON-ready), in a fixed order."""
    opts = data.options
    first = [k for k in _METHOD_SETTINGS_ORDER if k in method_settings]
    added = {k: method_settings[k] for k in [*first, *method_settings] if k in method_settings}
    # the teacher is recorded unless the held-out demonstrations were made here
    # (by the default teacher)
    teacher = opts.teacher if opts.on_hoap3 and not held.generated else None
    hyper = opts.hyperparameters
    return {
        "seed": int(opts.seed),
        "quick": bool(opts.quick),
        "query": opts.query,
        "n_demos": len(data.dmps),
        "n_heldout": len(held),
        "n_basis": int(opts.n_basis),
        "rate_hz": float(opts.rate_hz),
        "hyperparameters": hyper if isinstance(hyper, str) else "custom",
        **added,
        "heldout_selection": held.info,
        **({} if opts.on_hoap3 else {"robot": str(getattr(kin, "name", type(kin).__name__))}),
        **_model_settings(model_kinematics),
        **({"teacher": teacher.to_dict()} if teacher is not None else {}),
        "error": "distance from the true endpoint to the forward kinematics of the DMP's "
        f"final state (rollout at {opts.rate_hz:g} Hz for the predicted duration)",
    }


def _progress_reporter(progress: bool | ProgressCallback) -> tuple[ProgressCallback | None, Any]:
    if callable(progress):
        return progress, None
    if not progress:
        return None, None
    from rich.progress import Progress

    bar = Progress(transient=True)
    tasks: dict[str, Any] = {}

    def report(stage: str, done: int, total: int) -> None:
        if stage not in tasks:
            tasks[stage] = bar.add_task(stage, total=total)
        bar.update(tasks[stage], completed=done, total=total)

    bar.start()
    return report, bar
