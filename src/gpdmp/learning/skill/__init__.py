"""The reaching skill: from a database of demonstrations to a DMP for any target.

The paper's generalization (Sec. IV): every demonstration is encoded as a DMP
(eqs. 6-11, 25 basis functions per joint), its parameters are stacked into a
*parameter field* (final joint angles = the DMP goal, the forcing-term weights,
the movement duration) and a Gaussian process (eqs. 1-5) maps the 3-D endpoint of
the movement to that field. For a new target the GP predicts a goal, weights and a
duration: a DMP ready to run.

Layout of the parameter vector (``P = D + N D + 1`` columns; 105 for the paper's
4 joints and 25 basis functions), see :class:`ParameterLayout`::

    [ goal_1 .. goal_D | w_1,1 .. w_N,1 | ... | w_1,D .. w_N,D | duration ]
       rad                rad (joint 1)          rad (joint D)    s

By default the GP gets one set of hyperparameters per *group* of outputs: the goal
angles, the weights of each joint, and the duration (``hyperparameters=
"per_group"``: 2 + D groups), because these quantities vary on different scales
with the target; ``"shared"`` (one kernel for all, as scikit-learn) and
``"per_output"`` are available.

A query is checked against the learned :class:`~gpdmp.learning.workspace.Workspace` (the
paper's ellipsoids and planes, Fig. 4) and against the GP's predictive deviation of
the goal: outside the workspace, or too uncertain, it is refused with
:class:`~gpdmp.errors.OutsideWorkspaceError` /
:class:`~gpdmp.errors.UncertainQueryError` unless ``extrapolate=True``.

The package splits the skill by job: :mod:`~gpdmp.learning.skill.model` (the
:class:`Skill` class and its data), :mod:`~gpdmp.learning.skill.factories` (building
one), :mod:`~gpdmp.learning.skill.query` and :mod:`~gpdmp.learning.skill.refusal`
(answering, or refusing), :mod:`~gpdmp.learning.skill.context` (yaw, pose and
metadata contexts), :mod:`~gpdmp.learning.skill.kinematics` (the refinement),
:mod:`~gpdmp.learning.skill.active` (incremental and active learning),
:mod:`~gpdmp.learning.skill.persistence` (save and load) and
:mod:`~gpdmp.learning.skill.reaching` (the reaching error).

Beyond the paper: incremental learning (:meth:`Skill.add`, the paper's
conclusion), active learning (:meth:`Skill.suggest_targets`: where to demonstrate
next), closed-form leave-one-out (:meth:`Skill.loo`), the reaching error helper
(:func:`reach_error`) that the evaluation uses, and an opt-in kinematic refinement
(``kinematics=`` / ``refine=``; :func:`refine_goals`): the GP also predicts the true
endpoint and a few minimal-norm Gauss-Newton steps put the goal's forward
kinematics on it, keeping the predicted redundancy. Off by default: the paper's
pure GP.

Examples
--------
>>> import numpy as np
>>> from gpdmp.learning.skill import Skill
>>> t = np.linspace(0.0, 1.0, 121)[:, None]
>>> mj = 10 * t**3 - 15 * t**4 + 6 * t**5
>>> targets = np.array([[x, y, 0.1] for x in (0.1, 0.15, 0.2) for y in (-0.1, 0.0, 0.1)])
>>> goals = np.column_stack([targets[:, 0] * 3, targets[:, 1] * 2])   # toy "inverse kinematics"
>>> demos = [mj * g for g in goals]                                    # (T, 2) joint paths
>>> from gpdmp.core.dmp import DMP
>>> skill = Skill.from_dmps(targets, [DMP.fit(d, 1 / 120, 10) for d in demos])
>>> answer = skill.query([0.16, 0.02, 0.1])
>>> answer.dmp.goal.round(2), answer.goal_std_rad.max() < 0.05
(array([0.48, 0.04]), np.True_)
"""

from gpdmp.learning.skill.checks import (
    MAX_ANGLE_RAD,
    MAX_DURATION_S,
    MAX_POSITION_M,
    MAX_WEIGHT,
)
from gpdmp.learning.skill.context import CONTEXTS, SkillContext
from gpdmp.learning.skill.demos import _demo_query, _fit_demo
from gpdmp.learning.skill.factories import (
    DEFAULT_LENGTHSCALE_BOUNDS,
    ENDPOINT_GROUP,
    BuildOptions,
    ContextSpec,
    DemoRecord,
    GPSettings,
    HyperparameterMode,
    QueryKind,
)
from gpdmp.learning.skill.kinematics import (
    DEFAULT_REFINE_STEPS,
    Kinematics,
    RefiningKinematics,
    refine_goals,
)
from gpdmp.learning.skill.layout import ParameterLayout, SkillRobot
from gpdmp.learning.skill.model import Refinement, Skill, SkillData
from gpdmp.learning.skill.persistence import HASH_KEY, SKILL_FORMAT_VERSION, content_hash
from gpdmp.learning.skill.reaching import loo_reach_error, reach_error
from gpdmp.learning.skill.refusal import DEFAULT_MAX_RELATIVE_STD, RefusalPolicy
from gpdmp.learning.skill.results import SkillBatch, SkillQuery, _build_dmp

__all__ = [
    "CONTEXTS",
    "DEFAULT_LENGTHSCALE_BOUNDS",
    "DEFAULT_MAX_RELATIVE_STD",
    "DEFAULT_REFINE_STEPS",
    "ENDPOINT_GROUP",
    "HASH_KEY",
    "MAX_ANGLE_RAD",
    "MAX_DURATION_S",
    "MAX_POSITION_M",
    "MAX_WEIGHT",
    "SKILL_FORMAT_VERSION",
    "BuildOptions",
    "ContextSpec",
    "DemoRecord",
    "GPSettings",
    "HyperparameterMode",
    "Kinematics",
    "ParameterLayout",
    "QueryKind",
    "Refinement",
    "RefiningKinematics",
    "RefusalPolicy",
    "Skill",
    "SkillBatch",
    "SkillContext",
    "SkillData",
    "SkillQuery",
    "SkillRobot",
    "_build_dmp",
    "_demo_query",
    "_fit_demo",
    "content_hash",
    "loo_reach_error",
    "reach_error",
    "refine_goals",
]
