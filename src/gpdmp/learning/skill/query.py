"""A skill's answers: one target, a batch, the leave-one-out batch and a trajectory.

The GP's prediction at the query (paper eq. 4) becomes a DMP, its deviations (eq.
5) are checked by the refusal policy (:mod:`gpdmp.learning.skill.refusal`), and the
goal is optionally refined through the kinematics
(:mod:`gpdmp.learning.skill.kinematics`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from gpdmp.errors import GPError, SkillError
from gpdmp.learning.skill import refusal
from gpdmp.learning.skill.checks import _checked_target, _checked_targets
from gpdmp.learning.skill.kinematics import hand_answer, pose_refine, refine_goals
from gpdmp.learning.skill.results import SkillBatch, SkillQuery, _build_dmp

if TYPE_CHECKING:
    from gpdmp.learning.skill.model import Skill


def refining(skill: Skill, refine: bool | None) -> bool:
    """Whether to refine (``refine``, default the skill's), checking that the skill can."""
    do = skill.refine if refine is None else bool(refine)
    if do and skill.kinematics is None:
        raise SkillError(
            "the kinematic refinement needs a kinematic model: build the skill with "
            "kinematics=... (e.g. gpdmp.robot.hoap3.HOAP3()) or set skill.kinematics"
        )
    if do and skill.query_kind != "endpoint" and not skill.endpoint_outputs:
        raise SkillError(
            "refining a skill learned from camera-seen endpoints needs its GP to predict "
            "the true endpoint: build it with kinematics=..."
        )
    return do


def _pose_refining(skill: Skill) -> bool:
    return skill.context in ("position_yaw", "pose") and hasattr(skill.kinematics, "tip_pose")


def _refined_goals(
    skill: Skill,
    goal: np.ndarray,
    aim: np.ndarray,
    yaws: np.ndarray | None,
    rots: np.ndarray | None,
) -> np.ndarray:
    """The refined goals (q, D) (or (D,) for one target aimed at ``aim``)."""
    one = goal.ndim == 1
    if _pose_refining(skill) and (one or yaws is not None or rots is not None):
        g = goal[None] if one else goal
        a = aim[None] if one else aim
        out = pose_refine(skill.kinematics, skill.context, g, a, yaws, rots)
        goal = out[0] if one else out
    else:
        goal = refine_goals(skill.kinematics, goal, aim, skill.refine_steps)  # type: ignore[arg-type]
    if not np.all(np.isfinite(goal)):
        raise SkillError("the kinematic refinement gave a non-finite goal")
    return goal


def query_one(skill: Skill, x: np.ndarray, options: dict[str, Any]) -> SkillQuery:
    """:meth:`Skill.query` of one target (3,); ``options`` its keyword arguments."""
    x = _checked_target(x)
    extrapolate = options["extrapolate"]
    cols, yaws, rots = skill._context.rows(
        1, options["yaw_rad"], options["quat_wxyz"], options["context"], batch=False
    )
    inside = skill.workspace.contains_point(x)
    if not inside and not extrapolate:
        refusal.refuse_outside(skill.workspace, x)
    if cols is not None:
        ok = skill._context.inside(cols, yaws, rots, extrapolate, x[None, :])
        inside = inside and bool(ok[0])
    xin = x if cols is None else np.concatenate([x, cols[0]])
    try:
        mean, std = skill.gp.predict_one(xin, return_std=True)
    except GPError as exc:
        raise SkillError(f"the skill cannot answer this target: {exc}") from exc
    gstd = std[skill._g]
    if not extrapolate:
        limit = skill._limit(options["max_std"])
        refusal.refuse_uncertain(x, gstd, limit, skill.layout.joint_names)
    d, n = skill._nd
    weights = mean[skill._wsl].reshape(d, n).T
    goal = mean[skill._g]
    endpoint = mean[skill._ecols] if skill.endpoint_outputs else None
    refined = refining(skill, options["refine"])
    if refined:
        aim = endpoint if skill.query_kind != "endpoint" and endpoint is not None else x
        goal = _refined_goals(skill, goal, aim, yaws, rots)
    start = options["start"]
    template = skill._template if start is None else skill._template_for(start)
    dmp = _build_dmp(template, goal, weights, mean[skill._dur])
    yaw_out, quat_out, cov, hstd = hand_answer(skill.kinematics, goal, gstd, skill.hand_scales)
    return SkillQuery(
        x,
        dmp,
        gstd,
        std[skill._wsl].reshape(d, n).T,
        float(std[skill._dur]),
        inside,
        endpoint,
        refined,
        None if cols is None else cols[0],
        yaw_out,
        quat_out,
        cov,
        hstd,
    )


def query_batch(skill: Skill, targets: Any, options: dict[str, Any]) -> SkillBatch:
    """:meth:`Skill.query_batch`; ``options`` its keyword arguments."""
    x = _checked_targets(targets)
    extrapolate = options["extrapolate"]
    cols, yaws, rots = skill._context.rows(
        len(x), options["yaw_rad"], options["quat_wxyz"], options["context"]
    )
    dist = skill.workspace.signed_distance(x)
    inside = dist <= 0.0
    if not extrapolate:
        refusal.refuse_outside_batch(x, dist, inside)
    xin = x
    if cols is not None:
        inside = inside & skill._context.inside(cols, yaws, rots, extrapolate, x)
        xin = np.hstack([x, cols])
    try:
        mean, std = skill.gp.predict(xin, return_std=True)
    except GPError as exc:
        raise SkillError(f"the skill cannot answer these targets: {exc}") from exc
    return batch_answer(
        skill,
        (x, mean, std, inside, dist),
        extrapolate=extrapolate,
        max_std=options["max_std"],
        start=options["start"],
        refine=options["refine"],
        orientations=(yaws, rots),
    )


def batch_answer(
    skill: Skill,
    prediction: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    *,
    extrapolate: bool,
    max_std: float | None,
    start: Any | None,
    refine: bool | None = None,
    orientations: tuple[np.ndarray | None, np.ndarray | None] = (None, None),
) -> SkillBatch:
    """The :class:`SkillBatch` of a GP prediction ``(x, mean, std, inside, dist)``.

    Refuses too uncertain targets unless ``extrapolate``, refines the goals as asked;
    ``orientations``: the wanted yaws (q,) and rotations (q, 3, 3), or None.
    """
    x, mean, std, inside, dist = prediction
    yaws, rots = orientations
    goal, weights, duration = skill.layout.unpack(mean)
    gstd, wstd, dstd = skill.layout.unpack(std)
    if not extrapolate and len(x):
        limit = skill._limit(max_std)
        refusal.refuse_uncertain_batch(len(x), gstd, limit, skill.layout.joint_names)
    endpoints = mean[:, skill._ecols] if skill.endpoint_outputs else None
    refined = refining(skill, refine)
    if refined and len(x):
        aim = endpoints if skill.query_kind != "endpoint" and endpoints is not None else x
        goal = _refined_goals(skill, goal, aim, yaws, rots)
    template = skill._template_for(start)
    return SkillBatch(
        x,
        goal,
        gstd,
        weights,
        wstd,
        duration,
        dstd,
        inside,
        dist,
        template.y0,
        template,
        endpoints,
        refined,
    )


def loo(skill: Skill, refine: bool | None) -> SkillBatch:
    """:meth:`Skill.loo`: the closed-form leave-one-out batch at the training queries."""
    try:
        res = skill.gp.loo()
    except GPError as exc:
        raise SkillError(f"leave-one-out failed: {exc}") from exc
    x = skill._queries
    dist = skill.workspace.signed_distance(x)
    return batch_answer(
        skill,
        (x, res.mean, res.std, dist <= 0, dist),
        extrapolate=True,
        max_std=None,
        start=None,
        refine=refine,
        orientations=skill._context.training_orientations(),
    )


def trajectory(
    skill: Skill, target: Any, rate: float, t_end: float | None, options: dict[str, Any]
) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`Skill.trajectory`: times (T,) s and positions (T, D) rad at ``rate`` Hz."""
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise SkillError(f"rate must be a positive number of Hz, got {rate!r}")
    answer = skill.query(target, **options)
    traj = answer.dmp.trajectory(1.0 / rate, t_end=t_end)
    if not np.all(np.isfinite(traj.y)):
        raise SkillError("the predicted DMP gives a non-finite trajectory (overflow)")
    return traj.t, traj.y
