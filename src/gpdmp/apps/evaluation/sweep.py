"""Sensitivity to the teacher: the reaching errors against the elbow-swivel jitter.

:func:`swivel_sweep` teaches the paper's set at several elbow-swivel jitters and
seeds and tabulates the GP, the best method and the baselines (:class:`SweepResult`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.apps.evaluation.evaluate import evaluate_skill
from gpdmp.apps.evaluation.methods import registered_methods
from gpdmp.errors import SkillError

__all__ = ["SWEEP_METHODS", "SweepResult", "swivel_sweep"]

#: Methods of the sensitivity table, in column order: the paper's GP, the best
#: method with the imperfect model, the baselines.
SWEEP_METHODS = ("gp", "gp_calibrated", "gp_canonical_calibrated", "lwr", "nearest", "shared_gp")


#: Column heads of the sensitivity table.
_SHORT_LABELS = {
    "gp": "GP (paper's method)",
    "gp_refined": "GP + refinement (imperfect model)",
    "gp_calibrated": "GP + calibrated refinement (imperfect model)",
    "gp_canonical": "GP, canonical goals (imperfect model)",
    "gp_canonical_calibrated": "canonical + calibrated (imperfect model)",
    "nearest": "nearest demonstration",
    "lwr": "LWR",
    "shared_gp": "shared-kernel GP",
}


@dataclass(frozen=True, eq=False)
class SweepResult:
    """Reaching error against the teacher's elbow-swivel jitter (:func:`swivel_sweep`).

    Attributes
    ----------
    jitters_deg
        The swivel jitters taught (J,), degrees.
    seeds
        The seeds (S,): each one teaches its own set, draws its own held-out
        targets and its own imperfect model.
    methods
        Method keys (M,) (:data:`METHODS`), in table order.
    labels
        Method key -> description.
    loo_mean_mm, heldout_mean_mm
        (J, S, M) mean leave-one-out and held-out errors, millimetres.
    settings
        The teacher (all fields but the jitter), held-out count, model, time.
    """

    jitters_deg: tuple[float, ...]
    seeds: tuple[int, ...]
    methods: tuple[str, ...]
    labels: dict[str, str]
    loo_mean_mm: np.ndarray
    heldout_mean_mm: np.ndarray
    settings: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (what ``docs/results/sweep.json`` holds); :meth:`from_dict` reads it."""
        return {
            "format": "gpdmp-swivel-sweep/1",
            "jitters_deg": [float(j) for j in self.jitters_deg],
            "seeds": [int(s) for s in self.seeds],
            "methods": list(self.methods),
            "labels": dict(self.labels),
            "loo_mean_mm": np.round(self.loo_mean_mm, 4).tolist(),
            "heldout_mean_mm": np.round(self.heldout_mean_mm, 4).tolist(),
            "settings": self.settings,
        }

    @classmethod
    def from_dict(cls, data: Any) -> SweepResult:
        """Read :meth:`to_dict`'s output back; :class:`SkillError` naming what is wrong."""
        if not isinstance(data, dict) or data.get("format") != "gpdmp-swivel-sweep/1":
            raise SkillError("not a swivel sweep (format 'gpdmp-swivel-sweep/1' expected)")
        try:
            jit = tuple(float(j) for j in data["jitters_deg"])
            seeds = tuple(int(s) for s in data["seeds"])
            methods = tuple(str(m) for m in data["methods"])
            labels = {str(k): str(v) for k, v in data["labels"].items()}
            loo = np.array(data["loo_mean_mm"], dtype=float)
            held = np.array(data["heldout_mean_mm"], dtype=float)
            settings = dict(data.get("settings") or {})
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise SkillError(f"swivel sweep: bad or missing field ({exc})") from None
        shape = (len(jit), len(seeds), len(methods))
        if loo.shape != shape or held.shape != shape:
            raise SkillError(f"swivel sweep: error arrays must have shape {shape}")
        return cls(jit, seeds, methods, labels, loo, held, settings)

    def summary(self) -> dict[str, dict[str, dict[str, float]]]:
        """Method -> ``"<jitter>"`` -> mean, min and max over the seeds (LOO and held-out), mm."""
        out: dict[str, dict[str, dict[str, float]]] = {}
        for m, key in enumerate(self.methods):
            out[key] = {}
            for j, jit in enumerate(self.jitters_deg):
                lo, ho = self.loo_mean_mm[j, :, m], self.heldout_mean_mm[j, :, m]
                out[key][f"{jit:g}"] = {
                    "loo_mean_mm": float(np.mean(lo)),
                    "loo_min_mm": float(np.min(lo)),
                    "loo_max_mm": float(np.max(lo)),
                    "heldout_mean_mm": float(np.mean(ho)),
                    "heldout_min_mm": float(np.min(ho)),
                    "heldout_max_mm": float(np.max(ho)),
                }
        return out

    def table(self) -> str:
        """Markdown table: one row per jitter, per method "LOO / held-out" mean over the seeds
        and their range (min-max over the seeds), millimetres."""
        head = ["swivel jitter"] + [
            _SHORT_LABELS.get(m, self.labels.get(m, m)) for m in self.methods
        ]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for j, jit in enumerate(self.jitters_deg):
            cells = [f"{jit:g} deg"]
            for m in range(len(self.methods)):
                lo, ho = self.loo_mean_mm[j, :, m], self.heldout_mean_mm[j, :, m]
                cells.append(
                    f"{np.mean(lo):.1f} / {np.mean(ho):.1f} "
                    f"({np.min(lo):.1f}-{np.max(lo):.1f} / {np.min(ho):.1f}-{np.max(ho):.1f})"
                )
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)


def swivel_sweep(
    jitters_deg: Sequence[float] = (0, 3, 5, 10, 15),
    seeds: Sequence[int] = (0, 1, 2),
    *,
    base: Any | None = None,
    methods: Sequence[str] = SWEEP_METHODS,
    n_heldout: int = 30,
    progress: Callable[[int, int], None] | None = None,
    **evaluate_options: Any,
) -> SweepResult:
    """The reaching error of the GP, the best method and the baselines against the swivel jitter.

    For each jitter and seed: teach the paper's set (:func:`gpdmp.teach.hoap3.teach_paper_set`)
    with ``base`` (default the realistic :class:`~gpdmp.teach.hoap3.TeachingConfig`) but
    ``swivel_jitter_rad`` set to the jitter, and evaluate it
    (:func:`evaluate_skill`: no learning curve, ``n_heldout`` held-out targets
    demonstrated by the default teacher (see :attr:`EvaluationOptions.teacher`),
    the kinematics-using methods with the imperfect model of the HOAP-3 of that
    seed, no exact-model refinement).

    Parameters
    ----------
    jitters_deg
        Swivel jitters, degrees (finite, >= 0).
    seeds
        Seeds (non-negative integers).
    base
        The teacher of every other parameter.
    methods
        Method keys to keep (:func:`registered_methods`; the table's columns).
    n_heldout
        Held-out targets per evaluation (>= 1).
    progress
        Called with ``(done, total)`` evaluations.
    evaluate_options
        Passed to :func:`evaluate_skill` (``hyperparameters``, ``shared_backend``, ...).

    Returns
    -------
    SweepResult

    Raises
    ------
    SkillError
        Empty or bad jitters, seeds or methods.
    """
    from dataclasses import replace

    from gpdmp.teach.hoap3 import TeachingConfig, teach_paper_set

    jit, seed_list, keys = _checked(jitters_deg, seeds, methods, n_heldout)
    base = base or TeachingConfig()
    t0 = time.perf_counter()
    loo = np.full((len(jit), len(seed_list), len(keys)), np.nan)
    held = np.full_like(loo, np.nan)
    labels: dict[str, str] = {}
    total, done = len(jit) * len(seed_list), 0
    options = {"curve_sizes": (), "refined": "gp_refined" in keys, **evaluate_options}
    for j, deg in enumerate(jit):
        cfg = replace(base, swivel_jitter_rad=math.radians(deg))
        for s, seed in enumerate(seed_list):
            demos = teach_paper_set(seed, cfg).demonstrations
            ev = evaluate_skill(demos, seed=seed, n_heldout=int(n_heldout), teacher=cfg, **options)
            for m, key in enumerate(keys):
                if key in ev.methods:
                    loo[j, s, m] = ev.methods[key].loo.mean_error_mm
                    held[j, s, m] = ev.methods[key].heldout.mean_error_mm
                    labels[key] = ev.methods[key].label
            done += 1
            if progress is not None:
                progress(done, total)
    teacher = base.to_dict()
    teacher.pop("swivel_jitter_rad")
    settings = {
        "teacher": teacher,
        "n_heldout": int(n_heldout),
        "model": "gpdmp.robot.redundancy.imperfect_hoap3(seed): joint zeros ~1 deg, links ~2 mm off",
        "error": "mean over the demonstrations (LOO) and over the held-out targets, mm",
        "time_s": round(time.perf_counter() - t0, 1),
    }
    return SweepResult(jit, seed_list, keys, labels, loo, held, settings)


def _checked(
    jitters_deg: Sequence[float], seeds: Sequence[int], methods: Sequence[str], n_heldout: int
) -> tuple[tuple[float, ...], tuple[int, ...], tuple[str, ...]]:
    """The sweep's jitters, seeds and method keys; :class:`SkillError` naming a bad one."""
    jit = tuple(float(j) for j in jitters_deg)
    if not jit or not all(math.isfinite(j) and j >= 0 for j in jit):
        raise SkillError(f"jitters_deg must be finite numbers >= 0, got {list(jitters_deg)}")
    seed_list = tuple(int(s) for s in seeds)
    if not seed_list or any(s < 0 for s in seed_list):
        raise SkillError(f"seeds must be non-negative integers, got {list(seeds)}")
    keys = tuple(methods)
    known = registered_methods()
    bad = [m for m in keys if m not in known]
    if not keys or bad:
        raise SkillError(f"unknown method(s) {bad}; known: {', '.join(known)}")
    if int(n_heldout) < 1:
        raise SkillError(f"n_heldout must be >= 1, got {n_heldout}")
    return jit, seed_list, keys
