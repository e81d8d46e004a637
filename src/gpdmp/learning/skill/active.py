"""Learning more: incremental demonstrations, active learning, hand calibration.

Beyond the paper: :func:`add_dmps` extends the GP's Cholesky factors in O(n^2)
without refitting the hyperparameters (the paper's conclusion), :func:`suggest_targets`
picks where to demonstrate next (highest predictive variance, greedily with
fantasized demonstrations), :func:`calibrate_hand` scales the hand covariance per
direction on held-out demonstrations.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from gpdmp.core.dmp import DMP
from gpdmp.errors import GPError, SkillError
from gpdmp.learning.skill.checks import _check_parameters, _check_positions, _checked_targets
from gpdmp.learning.skill.demos import _demo_query, _fit_demo

if TYPE_CHECKING:
    from gpdmp.learning.skill.model import Skill


def add_many(skill: Skill, demos: Iterable[Any]) -> int:
    """:meth:`Skill.add_many`: fit the demonstrations' DMPs with the skill's settings, add them."""
    demos = list(demos)
    if not demos:
        return skill.n_demos
    names = skill.layout.joint_names
    t = skill._template
    opts = dict(skill.settings.get("dmp_options", {}))
    opts.setdefault("integrator", t.integrator)
    opts.setdefault("alpha_z", t.alpha_z)
    opts.setdefault("beta_z", t.beta_z)
    opts.setdefault("alpha_x", t.alpha_x)
    dmps, queries, ends, ids = [], [], [], []
    for d in demos:
        if (
            d.joint_names is not None
            and tuple(d.joint_names) != names
            and not all(n.startswith("joint_") for n in names)
        ):
            raise SkillError(f"demonstration {d.id} has joints {d.joint_names}, the skill {names}")
        q = _demo_query(d, skill.query_kind)
        queries.append(q)
        ends.append(_demo_query(d, "endpoint") if getattr(d, "endpoint", None) is not None else q)
        dmps.append(_fit_demo(d, skill.layout.n_basis, opts))
        ids.append(d.id)
    cols = None if skill.context == "position" else skill.demo_context(demos)
    return skill.add_dmps(
        np.stack(queries), dmps, endpoints=np.stack(ends), demo_ids=ids, context_columns=cols
    )


def _new_columns(skill: Skill, n: int, context_columns: Any | None) -> np.ndarray | None:
    """The checked context columns (n, k) of new demonstrations (None for a position skill)."""
    k = skill._context.width
    if not k:
        if context_columns is not None and np.size(context_columns):
            raise SkillError("a position skill takes no context_columns")
        return None
    if context_columns is None:
        raise SkillError(
            f"this skill's context is {skill.context!r}: add_dmps needs context_columns"
        )
    new_cols = np.asarray(context_columns, dtype=float)
    if new_cols.shape != (n, k) or not np.all(np.isfinite(new_cols)):
        raise SkillError(
            f"context_columns must be finite with shape ({n}, {k}), got {new_cols.shape}"
        )
    return new_cols


def add_dmps(
    skill: Skill,
    queries: Any,
    dmps: Sequence[DMP],
    endpoints: Any | None,
    demo_ids: Sequence[int | None] | None,
    context_columns: Any | None,
) -> int:
    """:meth:`Skill.add_dmps`: queries (p, 3) metres and their fitted DMPs."""
    q = _checked_targets(queries)
    new_cols = _new_columns(skill, len(q), context_columns)
    dmps = list(dmps)
    if len(dmps) != len(q):
        raise SkillError(f"got {len(q)} queries but {len(dmps)} DMPs")
    t = skill._template
    for i, d in enumerate(dmps):
        if (d.alpha_z, d.beta_z, d.alpha_x, d.integrator) != (
            t.alpha_z,
            t.beta_z,
            t.alpha_x,
            t.integrator,
        ):
            raise SkillError(f"dmps[{i}] has other gains or integrator than the skill")
    params = np.stack([skill.layout.pack(d) for d in dmps])
    _check_parameters(params, np.stack([d.y0 for d in dmps]), skill.layout)
    ends = q.copy() if endpoints is None else _checked_targets(endpoints)
    _check_positions(q, "the queries")
    _check_positions(ends, "the endpoints")
    outputs = params
    if skill.endpoint_outputs:
        fk = (
            np.asarray(skill.kinematics.forward_kinematics(params[:, skill._g]), dtype=float)
            if skill.kinematics is not None
            else ends
        )
        outputs = np.hstack([params, fk])
    try:
        skill.gp.add(q if new_cols is None else np.hstack([q, new_cols]), outputs)
    except GPError as exc:
        raise SkillError(f"cannot add to the skill's Gaussian process: {exc}") from exc
    if new_cols is not None:
        skill._context.add(new_cols)
    skill._queries = np.vstack([skill._queries, q])
    skill._parameters = np.vstack([skill._parameters, params])
    skill._starts = np.vstack([skill._starts, np.stack([d.y0 for d in dmps])])
    skill._endpoints = np.vstack([skill._endpoints, ends])
    skill.demo_ids.extend(demo_ids if demo_ids is not None else [None] * len(q))
    skill._template = DMP.from_parameters(t, y0=skill._starts.mean(axis=0))
    skill.workspace = skill.workspace.refit(skill._queries)
    return skill.n_demos


def _candidates(
    skill: Skill, candidates: Any | None, spacing_m: float, n_context: int
) -> np.ndarray:
    """The candidate query rows (c, 3 + k) of :func:`suggest_targets`."""
    width = skill._context.width
    if not width:
        if candidates is None:
            return skill.workspace.grid(spacing_m)
        return _checked_targets(candidates)
    if candidates is None:
        grid = skill.workspace.grid(spacing_m)
        ctx = skill._context.samples(int(n_context))
        return np.hstack([np.repeat(grid, len(ctx), axis=0), np.tile(ctx, (len(grid), 1))])
    cand = np.asarray(candidates, dtype=float)
    if cand.ndim != 2 or cand.shape[1] != 3 + width or not np.all(np.isfinite(cand)):
        raise SkillError(
            f"candidates of a {skill.context!r} skill must be finite rows (c, {3 + width}): "
            "position then context columns"
        )
    return cand


def suggest_targets(
    skill: Skill,
    k: int,
    candidates: Any | None,
    spacing_m: float,
    groups: Sequence[str] | None,
    n_context: int,
) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`Skill.suggest_targets`: the picked rows (k, 3 + k') and their indices (k,)."""
    if int(k) < 0:
        raise SkillError(f"k must be >= 0, got {k}")
    k = int(k)
    cand = _candidates(skill, candidates, spacing_m, n_context)
    if len(cand) == 0:
        raise SkillError("no candidate targets")
    k = min(k, len(cand))
    cols = skill.gp.group_columns
    names = list(cols) if groups is None else list(groups)
    unknown = set(names) - set(cols)
    if unknown:
        raise SkillError(f"unknown GP groups {sorted(unknown)}; the skill has {sorted(cols)}")
    rep = np.array([cols[n][0] for n in names])  # one column per group: same variance
    gp = copy.deepcopy(skill.gp)
    prior = skill._prior_std[rep] ** 2
    prior = np.where(prior > 0, prior, 1.0)
    chosen: list[int] = []
    taken = np.zeros(len(cand), dtype=bool)
    for _ in range(k):
        mean, std = gp.predict(cand, return_std=True)
        score = np.mean(std[:, rep] ** 2 / prior, axis=1)
        score[taken] = -np.inf
        i = int(np.argmax(score))
        chosen.append(i)
        taken[i] = True
        gp.add(cand[i], mean[i])
    idx = np.array(chosen, dtype=int)
    return cand[idx], idx


def calibrate_hand(skill: Skill, demos: Iterable[Any], min_demos: int) -> np.ndarray:
    """:meth:`Skill.calibrate_hand`: the per-direction factors (3,), stored in the settings."""
    from gpdmp.core import rotation as rot
    from gpdmp.core.uncertainty import hand_covariance

    if skill.kinematics is None:
        raise SkillError("calibrate_hand needs the skill's kinematics (skill.kinematics)")
    demos = list(demos)
    if len(demos) < int(min_demos):
        raise SkillError(
            f"calibrate_hand needs at least {min_demos} held-out demonstrations, got {len(demos)}"
        )
    x = np.stack([_demo_query(d, "endpoint") for d in demos])
    cols = skill.demo_context(demos)
    kw: dict[str, Any] = {}
    if skill.context == "position_yaw":
        kw["yaw_rad"] = np.asarray(rot.cs_to_yaw(cols))
    elif skill.context == "pose":
        kw["quat_wxyz"] = rot.to_quaternion(skill.chart.to_rotation(cols))
    elif skill.context == "keys":
        kw["context"] = cols
    b = skill.query_batch(x, extrapolate=True, refine=False, **kw)
    err = np.asarray(skill.kinematics.forward_kinematics(b.goals_rad), dtype=float) - x
    cov = np.asarray(hand_covariance(skill.kinematics, b.goals_rad, b.goal_std_rad))
    w, v = np.linalg.eigh(cov)
    z = np.einsum("nij,ni->nj", v, err) / np.sqrt(np.maximum(w, 1e-30))
    factors = np.mean(z**2, axis=0)
    if not np.all(np.isfinite(factors)) or not np.all(factors > 0):
        raise SkillError(f"calibrate_hand: the factors {factors.tolist()} are not positive")
    skill.settings["hand_calibration"] = [float(f) for f in factors]
    return factors
