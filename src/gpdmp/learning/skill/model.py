"""The reaching skill: a GP from targets to DMP parameters, with its workspace.

:class:`Skill` holds the learned state (the demonstrations' data, the GP, the
workspace, the context) and composes the modules of this package for its jobs:
building (:mod:`~gpdmp.learning.skill.factories`), answering
(:mod:`~gpdmp.learning.skill.query`, with the refusal policy of
:mod:`~gpdmp.learning.skill.refusal`), learning more
(:mod:`~gpdmp.learning.skill.active`) and saving
(:mod:`~gpdmp.learning.skill.persistence`).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.core.dmp import DMP
from gpdmp.errors import SkillError
from gpdmp.learning.skill import active, factories, persistence, refusal
from gpdmp.learning.skill import query as _query
from gpdmp.learning.skill.context import SkillContext
from gpdmp.learning.skill.factories import HyperparameterMode, QueryKind
from gpdmp.learning.skill.kinematics import DEFAULT_REFINE_STEPS, RefiningKinematics
from gpdmp.learning.skill.layout import ParameterLayout, SkillRobot, check_robot
from gpdmp.learning.skill.refusal import RefusalPolicy
from gpdmp.learning.skill.results import SkillBatch, SkillQuery, _build_dmp
from gpdmp.learning.workspace import ContextRange, Workspace


@dataclass
class SkillData:
    """The demonstrations a skill learned, as arrays (what :meth:`Skill.save` writes).

    Attributes
    ----------
    layout
        Columns of the parameter field.
    template
        The DMP whose gains, basis and start (the mean demonstrated start) every
        prediction shares.
    queries, endpoints
        The training queries and the true hand endpoints (n, 3), metres.
    parameters
        The parameter field (n, P): goal, weights, duration of each demonstration.
    starts
        The start posture of each demonstration (n, D), rad.
    query_kind
        What the queries are: ``"endpoint"`` or ``"camera_endpoint"``.
    demo_ids
        The database id of each demonstration (None when unsaved); default all None.
    """

    layout: ParameterLayout
    template: DMP
    queries: np.ndarray
    parameters: np.ndarray
    starts: np.ndarray
    endpoints: np.ndarray
    query_kind: str = "endpoint"
    demo_ids: Sequence[int | None] | None = None


@dataclass(frozen=True)
class Refinement:
    """The opt-in kinematic refinement of a skill's goals (beyond the paper).

    Attributes
    ----------
    kinematics
        The kinematic model (:class:`RefiningKinematics`), or None; not saved.
    endpoint_outputs
        Whether the GP also predicts the true endpoint (3 outputs after the P
        parameters, group ``"endpoint"``).
    refine
        Default of :meth:`Skill.query`'s ``refine``; None: True with kinematics.
    steps
        Gauss-Newton steps of the refinement (>= 1).
    """

    kinematics: RefiningKinematics | None = None
    endpoint_outputs: bool = False
    refine: bool | None = None
    steps: int = DEFAULT_REFINE_STEPS


class Skill:
    """A reaching skill: a GP from 3-D targets to DMP parameters, with its workspace.

    Build one with :meth:`from_database`, :meth:`from_demonstrations` or
    :meth:`from_dmps` (arrays; what an evaluation uses), or :meth:`load` one.

    Attributes
    ----------
    layout : ParameterLayout
        Columns of the parameter field.
    gp : GaussianProcess
        The regression from targets (metres) to parameters.
    workspace : Workspace
        The region of the training queries.
    start_rad : (D,) ndarray
        The start posture of predicted DMPs: the mean start of the demonstrations.
    max_goal_std_rad : float or None
        Absolute refusal threshold on each goal angle's predictive deviation (rad);
        None (default): the relative threshold ``max_relative_std``.
    max_relative_std : float
        Refusal threshold on each goal angle's deviation divided by its prior
        deviation (:attr:`goal_prior_std_rad`), used when ``max_goal_std_rad`` is None.
    kinematics : RefiningKinematics or None
        The kinematic model of the opt-in refinement (not saved; pass it to :meth:`load`).
    refine : bool
        Default of :meth:`query`'s ``refine`` (True when built with ``kinematics``).
    endpoint_outputs : bool
        Whether the GP also predicts the true endpoint (3 outputs after the P
        parameters, group ``"endpoint"``).
    robot : SkillRobot or None
        The robot the skill was learned for (saved): name, joint names and the
        hash of its kinematic description when known (``robot=`` of the
        builders), else the demonstrations' joint names only; None when nothing
        is known (generic joint names, or a file saved before the record
        existed). :meth:`check_robot` compares it with an arm.
    """

    def __init__(
        self,
        data: SkillData,
        gp: Any,
        workspace: Workspace,
        *,
        refusal: RefusalPolicy | None = None,
        refinement: Refinement | None = None,
        context: SkillContext | None = None,
        robot: SkillRobot | None = None,
        settings: Mapping[str, Any] | None = None,
    ) -> None:
        layout = data.layout
        self.layout = layout
        n = len(np.asarray(data.queries))
        self._context = SkillContext.build("position", n) if context is None else context
        if robot is not None and robot.joint_names != layout.joint_names:
            raise SkillError(
                f"the robot record names the joints {robot.joint_names}, "
                f"the skill {layout.joint_names}"
            )
        self.robot = robot
        fine = refinement or Refinement()
        self.kinematics = fine.kinematics
        self.endpoint_outputs = bool(fine.endpoint_outputs)
        self.refine = (fine.kinematics is not None) if fine.refine is None else bool(fine.refine)
        self.refine_steps = int(fine.steps)
        if self.refine_steps < 1:
            raise SkillError(f"refine_steps must be >= 1, got {fine.steps}")
        p = layout.n_params
        self._ecols = slice(p, p + 3)
        self.gp = gp
        self.workspace = workspace
        self._template = data.template
        self._queries = np.asarray(data.queries, dtype=float)
        self._parameters = np.asarray(data.parameters, dtype=float)
        self._starts = np.asarray(data.starts, dtype=float)
        self._endpoints = np.asarray(data.endpoints, dtype=float)
        self.query_kind = str(data.query_kind)
        self.refusal = RefusalPolicy() if refusal is None else refusal
        self._update_prior()
        ids = data.demo_ids
        self.demo_ids: list[int | None] = list(ids) if ids is not None else [None] * n
        self.settings: dict[str, Any] = dict(settings or {})
        self._g = layout.goal
        self._wsl = layout.weights
        self._nd = (layout.n_joints, layout.n_basis)
        self._dur = layout.duration

    # ------------------------------------------------------------------ building
    @classmethod
    def from_dmps(cls, queries: Any, dmps: Sequence[DMP], **keywords: Any) -> Skill:
        """Fit a skill from queries and already fitted DMPs (the array-level entry point).

        Keywords (grouped by :class:`~gpdmp.learning.skill.factories.BuildOptions`):
        ``endpoints``, ``joint_names``, ``hyperparameters``, ``gp_options``,
        ``workspace_options``, ``max_goal_std_rad``, ``max_relative_std``,
        ``query_kind``, ``demo_ids``, ``init``, ``optimize``, ``kinematics``,
        ``refine_steps``, ``robot``, ``context``, ``context_columns``, ``chart``, ``gp``.

        Parameters
        ----------
        queries
            Training queries (n, 3), metres (the endpoint of each movement, or as the
            cameras saw it), n >= 2.
        dmps
            One DMP per query, all with the same joints, basis and gains.
        Other Parameters
        ----------------
        endpoints : array_like or None
            True hand endpoints (n, 3), metres, used by :func:`loo_reach_error`;
            default the queries.
        joint_names : sequence of str or None
            Names of the D joints; default the robot's (``robot``), else ``joint_0 ..``.
        hyperparameters : str or mapping
            ``"per_group"`` (default: goal, weights of each joint, duration),
            ``"shared"``, ``"per_output"``, or a mapping group name -> columns.
        gp_options : mapping or None
            Extra keyword arguments of :class:`~gpdmp.core.gp.GaussianProcess`
            (default ``mean="linear"``, ``n_restarts=2``, lengthscales bounded
            below by :data:`DEFAULT_LENGTHSCALE_BOUNDS`).
        workspace_options : mapping or None
            Keyword arguments of :meth:`Workspace.fit` (``n_ellipsoids``,
            ``margin_m``, ...).
        max_goal_std_rad, max_relative_std : float or None, float
            Default refusal thresholds of :meth:`query` (see :class:`Skill`).
        init, optimize : Hyperparameters or mapping, bool
            Hyperparameters to start from (or to use as they are when
            ``optimize=False``), by group name.
        kinematics : object or None
            Opt-in kinematic refinement (beyond the paper): any object with
            ``forward_kinematics(q)`` and ``jacobian(q)`` (e.g. ``gpdmp.robot.hoap3.HOAP3()``).
            The GP then also predicts the true endpoint (3 extra outputs, the
            forward kinematics of each DMP's goal, in their own group
            ``"endpoint"``), and queries refine the predicted goal by
            ``refine_steps`` minimal-norm Gauss-Newton steps (:func:`refine_goals`)
            until its forward kinematics hits the target (a skill learned from
            endpoints) or the predicted true endpoint (a skill learned from
            camera-seen endpoints: this cancels the cameras' bias). Default None:
            the paper's pure GP.
        refine_steps : int
            Gauss-Newton steps of the refinement.
        robot : object or None
            The arm the skill is learned for (:class:`gpdmp.robot.arm.ArmModel`, or a
            :class:`SkillRobot`): recorded as :attr:`Skill.robot` (name, joint
            names, description hash); its joint names must be ``joint_names``
            and its joint count the DMPs'. Default: a record of ``joint_names``
            alone when they are given, else none.
        context, context_columns, chart : str, array_like or TangentChart
            The task parameters beyond the position (see
            :meth:`from_demonstrations`): the context's name (or metadata keys),
            its columns (n, k) (``"position_yaw"``: cos, sin of the yaw;
            ``"pose"``: ``chart.to_vector`` of the final rotations) and, for
            ``"pose"``, the :class:`gpdmp.core.rotation.TangentChart`. Default
            ``"position"``: the paper's 3-D query.
        gp : str
            ``"auto"`` (default): the exact GP for up to
            :data:`gpdmp.core.gp_sparse.EXACT_MAX_N` demonstrations, the sparse GP
            (:class:`~gpdmp.core.gp_sparse.SparseGaussianProcess`) above; ``"exact"`` or
            ``"sparse"`` force one. ``gp_options`` may then also hold ``n_inducing``,
            ``subset_size`` and ``kmeans_iter`` (used by the sparse GP only).
        """
        return factories.from_dmps(
            cls, queries, dmps, factories.BuildOptions.from_keywords(**keywords)
        )

    @classmethod
    def from_demonstrations(
        cls,
        demos: Iterable[Any],
        *,
        query: QueryKind = "endpoint",
        n_basis: int = 25,
        hyperparameters: HyperparameterMode | Mapping[str, Sequence[int]] = "per_group",
        dmp_options: Mapping[str, Any] | None = None,
        context: Any = "position",
        **kwargs: Any,
    ) -> Skill:
        """Fit each demonstration's DMP, then the GP and the workspace (paper Sec. IV).

        Parameters
        ----------
        demos
            :class:`~gpdmp.learning.database.Demonstration` objects (positions (T, D) rad at
            ``rate_hz``, ``endpoint`` and optionally ``camera_endpoint``, metres).
        query
            ``"endpoint"`` (the hand endpoint by forward kinematics) or
            ``"camera_endpoint"`` (the endpoint as the cameras saw it: the paper's
            way of cancelling the stereo bias).
        n_basis
            Basis functions per joint (the paper: 25).
        hyperparameters
            See :meth:`from_dmps`.
        dmp_options
            Extra keyword arguments of :meth:`gpdmp.core.dmp.DMP.fit` (``integrator``,
            ``window``, ...).
        **kwargs
            Passed to :meth:`from_dmps` (``gp_options``, ``workspace_options``,
            ``max_goal_std_rad``, ``kinematics`` (the opt-in refinement),
            ``robot`` (the arm the skill is for: its joint names must be the
            demonstrations'), ...).
        context
            The task parameters, the GP's query (beyond the paper, which uses the
            position only):

            * ``"position"`` (default): the 3-D position, as in the paper;
            * ``"position_yaw"``: (x, y, z, cos yaw, sin yaw), the yaw of the final
              tool frame about the vertical, from ``robot.tip_pose`` of the final
              posture when ``robot`` has one, else ``metadata["final_yaw_rad"]``;
            * ``"pose"``: the position and the full final tool rotation as the
              3 tangent coordinates of a :class:`gpdmp.core.rotation.TangentChart` at
              the demonstrations' mean rotation (saved with the skill); rotations
              from ``robot.tip_pose`` or ``metadata["final_quat_wxyz"]``;
            * a list of metadata keys: the position and those numbers (e.g. an
              object's size).
        """
        return factories.from_demonstrations(
            cls,
            demos,
            query=query,
            n_basis=n_basis,
            hyperparameters=hyperparameters,
            dmp_options=dmp_options,
            context=context,
            kwargs=kwargs,
        )

    @classmethod
    def from_database(cls, db: Any, *, query: QueryKind = "endpoint", **kwargs: Any) -> Skill:
        """Learn from every demonstration of a :class:`~gpdmp.learning.database.MovementDatabase`.

        ``db`` is an open database, the path of its SQLite file or a
        ``postgresql://`` URL; other arguments as in :meth:`from_demonstrations`.
        """
        return cls.from_demonstrations(factories.database_demonstrations(db), query=query, **kwargs)

    # ------------------------------------------------------------------ thresholds
    def _update_prior(self) -> None:
        """The GP's prior deviation of every output (far from all data), for the thresholds."""
        self._prior_std = refusal.prior_std(self.gp, self._gp_inputs())
        self._prior_ok = refusal.prior_usable(self._prior_std[self.layout.goal])

    def _gp_inputs(self) -> np.ndarray:
        """The GP's training inputs: the queries, then the context columns (if any)."""
        if self._context.width == 0:
            return self._queries
        return np.hstack([self._queries, self._context.columns])

    def _limit(self, max_std: float | None) -> np.ndarray:
        """The refusal limits (D,), rad (:meth:`RefusalPolicy.limits`)."""
        return self.refusal.limits(max_std, self._prior_std[self._g], self._prior_ok)

    @property
    def max_goal_std_rad(self) -> float | None:
        """Absolute refusal threshold on each goal angle's deviation (rad), or None."""
        return self.refusal.max_goal_std_rad

    @max_goal_std_rad.setter
    def max_goal_std_rad(self, value: float | None) -> None:
        self.refusal = RefusalPolicy(value, self.refusal.max_relative_std)

    @property
    def max_relative_std(self) -> float:
        """Refusal threshold relative to the prior deviation of each goal angle."""
        return self.refusal.max_relative_std

    @max_relative_std.setter
    def max_relative_std(self, value: float) -> None:
        self.refusal = RefusalPolicy(self.refusal.max_goal_std_rad, value)

    @property
    def goal_prior_std_rad(self) -> np.ndarray:
        """Prior (no-data) predictive deviation of each goal angle (D,), rad."""
        return self._prior_std[self._g].copy()

    # ------------------------------------------------------------------ context
    @property
    def context(self) -> str:
        """The context's kind: ``"position"``, ``"position_yaw"``, ``"pose"`` or ``"keys"``."""
        return self._context.kind

    @property
    def context_keys(self) -> tuple[str, ...]:
        """The metadata keys of a ``"keys"`` context, else ()."""
        return self._context.keys

    @property
    def chart(self) -> Any | None:
        """The tangent chart of a ``"pose"`` context, else None."""
        return self._context.chart

    @property
    def context_range(self) -> ContextRange | None:
        """The demonstrated range of the context, None for a position skill."""
        return self._context.range

    @context_range.setter
    def context_range(self, value: ContextRange | None) -> None:
        self._context.range = value

    @property
    def context_columns(self) -> np.ndarray:
        """The training context columns beyond the position (n, k) (a copy; k = 0 for
        a position skill)."""
        return self._context.columns.copy()

    def demo_context(self, demos: Iterable[Any]) -> np.ndarray:
        """The context columns (n, k) of demonstrations, as this skill computes them.

        From each demonstration's metadata (``final_yaw_rad``, ``final_quat_wxyz`` or
        the skill's keys), or from the final posture through the skill's kinematics
        when it has ``tip_pose``; (n, 0) for a position skill.
        """
        return self._context.demo_columns(demos, self.kinematics)

    def context_description(self, row: Any) -> str:
        """A query row's context in words: the yaw (deg), the quaternion or the key values."""
        return self._context.describe(row)

    # ------------------------------------------------------------------ data
    @property
    def queries(self) -> np.ndarray:
        """The training queries (n, 3), metres (a copy)."""
        return self._queries.copy()

    @property
    def endpoints(self) -> np.ndarray:
        """The true hand endpoints of the demonstrations (n, 3), metres (a copy)."""
        return self._endpoints.copy()

    @property
    def parameters(self) -> np.ndarray:
        """The parameter field (n, P): goal, weights, duration of each demonstration."""
        return self._parameters.copy()

    @property
    def starts(self) -> np.ndarray:
        """Start posture of each demonstration (n, D), rad."""
        return self._starts.copy()

    @property
    def start_rad(self) -> np.ndarray:
        """Start posture of predicted DMPs (D,), rad: the mean demonstrated start."""
        return self._template.y0.copy()

    @property
    def n_demos(self) -> int:
        """Number of demonstrations learned."""
        return len(self._queries)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the joints, in the order of every joint array."""
        return self.layout.joint_names

    @property
    def template(self) -> DMP:
        """The DMP whose gains, basis and start every prediction shares."""
        return self._template

    def contains(self, points: Any) -> np.ndarray:
        """Whether points (..., 3), metres, are inside the learned workspace."""
        return self.workspace.contains(points)

    def contains_point(self, point: np.ndarray) -> bool:
        """Fast workspace test of one validated point (3,), metres."""
        return self.workspace.contains_point(np.asarray(point, dtype=float))

    def dmp_from_parameters(self, params: Any, start: Any | None = None) -> DMP:
        """The DMP of one parameter vector (P,) (goal, weights, duration)."""
        p = np.asarray(params, dtype=float)
        if p.shape != (self.layout.n_params,):
            raise SkillError(f"parameters must have shape ({self.layout.n_params},), got {p.shape}")
        goal, weights, duration = self.layout.unpack(p)
        template = self._template_for(start)
        return _build_dmp(template, goal, weights, float(duration))

    def _template_for(self, start: Any | None) -> DMP:
        if start is None:
            return self._template
        y0 = np.asarray(start, dtype=float)
        if y0.shape != (self.layout.n_joints,) or not np.all(np.isfinite(y0)):
            raise SkillError(f"start must be {self.layout.n_joints} finite joint angles (rad)")
        return DMP.from_parameters(self._template, y0=y0, duration=1.0)

    # ------------------------------------------------------------------ queries
    def query(
        self,
        target: Any,
        *,
        extrapolate: bool = False,
        max_std: float | None = None,
        start: Any | None = None,
        refine: bool | None = None,
        yaw_rad: Any | None = None,
        quat_wxyz: Any | None = None,
        context: Any | None = None,
    ) -> SkillQuery:
        """Predict the DMP that reaches ``target`` (paper eq. 4), with its deviations (eq. 5).

        Parameters
        ----------
        target
            Target position (3,), metres, base frame (or camera-seen, as learned).
            An array (q, 3) is passed to :meth:`query_batch`.
        extrapolate
            Answer even outside the workspace or above the deviation threshold.
        max_std
            Refusal threshold on every goal angle's deviation, rad (default
            :attr:`max_goal_std_rad`, or if None :attr:`max_relative_std` times
            the prior deviation of each joint).
        start
            Start posture of the DMP (D,), rad (default :attr:`start_rad`); e.g.
            the robot's current posture.
        refine
            Apply the kinematic refinement to the goal (see :meth:`from_dmps`,
            ``kinematics``); default :attr:`refine` (True for a skill built with
            ``kinematics``, else False: the paper's pure GP). For a skill with an
            orientation context and kinematics with ``tip_pose`` (an
            :class:`~gpdmp.robot.arm.OrientedArmModel`), the refinement is a pose IK
            (:func:`gpdmp.robot.ik.solve_pose_ik`) started from the GP's goal.
        yaw_rad
            The tool's wanted yaw about the vertical, rad: required by a
            ``"position_yaw"`` skill (or ``quat_wxyz``); for a ``"pose"`` skill it
            means the top grasp :func:`gpdmp.core.rotation.top_grasp` at that yaw.
        quat_wxyz
            The tool's wanted rotation, a quaternion (w, x, y, z) (either sign):
            required by a ``"pose"`` skill (or ``yaw_rad``); a ``"position_yaw"``
            skill uses its yaw.
        context
            The user's context values of a skill learned with metadata keys: a
            sequence in the keys' order or a mapping key -> value.

        Returns
        -------
        SkillQuery

        Raises
        ------
        SkillError
            A missing or unexpected orientation / context.
        OutsideWorkspaceError
            The target is outside the learned workspace, or its orientation outside
            the range of the demonstrations (the message gives the yaw in degrees).
        UncertainQueryError
            The goal's predictive deviation is above ``max_std``.
        """
        options = {
            "extrapolate": extrapolate,
            "max_std": max_std,
            "start": start,
            "refine": refine,
            "yaw_rad": yaw_rad,
            "quat_wxyz": quat_wxyz,
            "context": context,
        }
        x = np.asarray(target, dtype=float)
        if x.ndim == 2:
            return _query.query_batch(self, x, options)  # type: ignore[return-value]
        return _query.query_one(self, x, options)

    def query_batch(
        self,
        targets: Any,
        *,
        extrapolate: bool = False,
        max_std: float | None = None,
        start: Any | None = None,
        refine: bool | None = None,
        yaw_rad: Any | None = None,
        quat_wxyz: Any | None = None,
        context: Any | None = None,
    ) -> SkillBatch:
        """Vectorized :meth:`query` for targets (q, 3), metres.

        Without ``extrapolate`` the whole batch is refused when any target is outside
        the workspace or too uncertain (the error names the first one). ``yaw_rad``
        (q,), ``quat_wxyz`` (q, 4) or ``context`` (q, k) as in :meth:`query`, one per
        target.
        """
        options = {
            "extrapolate": extrapolate,
            "max_std": max_std,
            "start": start,
            "refine": refine,
            "yaw_rad": yaw_rad,
            "quat_wxyz": quat_wxyz,
            "context": context,
        }
        return _query.query_batch(self, targets, options)

    def trajectory(
        self,
        target: Any,
        rate: float = 120.0,
        *,
        extrapolate: bool = False,
        max_std: float | None = None,
        start: Any | None = None,
        t_end: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The joint trajectory that reaches ``target``: times (T,) s and positions (T, D) rad.

        Sampled at ``rate`` Hz (the paper's controller runs at 120 Hz) from the start
        to the end of the predicted duration (or ``t_end`` seconds), integrated with
        the DMPs' integrator.
        """
        options = {"extrapolate": extrapolate, "max_std": max_std, "start": start}
        return _query.trajectory(self, target, rate, t_end, options)

    def loo(self, *, refine: bool | None = None) -> SkillBatch:
        """Leave-one-out predictions at the training queries, closed form (R&W eq. 5.12).

        Hyperparameters and preprocessing are held at their full-data values. The
        deviations include the noise (those of a held-out observation). ``refine``
        as in :meth:`query` (the refinement aims at the left-out query, or at the
        left-out prediction of the true endpoint for a camera-trained skill).
        """
        return _query.loo(self, refine)

    # ------------------------------------------------------------------ learning
    def add(self, demo: Any) -> int:
        """Learn one more demonstration without refitting hyperparameters (paper's conclusion).

        The demonstration's DMP is fitted with the skill's settings, the GP's Cholesky
        factors are extended in O(n^2) (:meth:`GaussianProcess.add`) and the workspace
        is refitted to all queries. Returns the new number of demonstrations.

        The skill is changed in place and is not safe to query from another thread
        meanwhile: to learn while a controller runs, add to :meth:`copy` and hand
        the copy over (e.g. :meth:`gpdmp.reach.controller.ReachController.swap_skill`).
        """
        return self.add_many([demo])

    def add_many(self, demos: Iterable[Any]) -> int:
        """:meth:`add` for several demonstrations at once (one factor update)."""
        return active.add_many(self, demos)

    def add_dmps(
        self,
        queries: Any,
        dmps: Sequence[DMP],
        *,
        endpoints: Any | None = None,
        demo_ids: Sequence[int | None] | None = None,
        context_columns: Any | None = None,
    ) -> int:
        """:meth:`add` at the array level: queries (p, 3) metres and their fitted DMPs.

        A skill with a context also needs the new ``context_columns`` (p, k)
        (:meth:`demo_context`).
        """
        return active.add_dmps(self, queries, dmps, endpoints, demo_ids, context_columns)

    def refit(self) -> Skill:
        """Re-optimise the GP's hyperparameters on all demonstrations (explicit, O(n^3))."""
        self.gp.refit()
        self._update_prior()
        self.workspace = self.workspace.refit(self._queries)
        return self

    def recompute(self) -> Skill:
        """Refactorize the GP from scratch at the current hyperparameters (checks :meth:`add`)."""
        self.gp.recompute()
        return self

    def check_robot(self, arm: Any) -> None:
        """Refuse an arm the skill was not learned for.

        The arm's joint names (and so their count) must be the skill's; when both
        the skill's record (:attr:`robot`) and the arm have a description hash,
        the hashes must be equal too. A skill with generic joint names
        (``joint_0 ..``) and no record is compared by the joint count only.

        Parameters
        ----------
        arm
            An arm of the :class:`gpdmp.robot.arm.ArmModel` protocol (``joint_names``,
            optional ``name`` and ``description_hash``) or a :class:`SkillRobot`.

        Raises
        ------
        SkillError
            Naming the skill's robot and the arm, and what differs.
        """
        check_robot(self.robot, self.layout.joint_names, arm)

    def copy(self) -> Skill:
        """An independent copy (e.g. to fantasize demonstrations)."""
        new = copy.copy(self)
        new.gp = copy.deepcopy(self.gp)
        new._template = DMP.from_parameters(self._template)
        new._context = copy.copy(self._context)
        new.demo_ids = list(self.demo_ids)
        new.settings = copy.deepcopy(self.settings)
        return new

    # ------------------------------------------------------------------ active learning
    def suggest_targets(
        self,
        k: int = 1,
        candidates: Any | None = None,
        *,
        spacing_m: float = 0.015,
        groups: Sequence[str] | None = None,
        return_indices: bool = False,
        n_context: int = 7,
    ) -> Any:
        """The next ``k`` targets to demonstrate: highest predictive variance (active learning).

        Greedy: pick the candidate of largest score, *fantasize* a demonstration
        there (the GP variance does not depend on the observed values, so the
        predicted mean is added as if observed, hyperparameters fixed), recompute the
        variance, pick again. The score is the posterior variance relative to the
        prior variance, averaged over the hyperparameter groups (all groups weigh
        the same, whatever their size).

        For a skill with a context, the candidates and the answer are full query
        rows (c, 3 + k): the position (metres) then the context columns
        (``"position_yaw"``: cos, sin of the yaw, :meth:`context_description`
        turns them into degrees); the default candidates are the grid times
        ``n_context`` context values spread over the demonstrated range.

        Parameters
        ----------
        k
            Number of targets.
        candidates
            Candidate targets (c, 3) (or (c, 3 + k) with a context), metres, used
            as given; default a grid of ``spacing_m`` inside the workspace.
        spacing_m
            Spacing of the default grid, metres.
        groups
            Restrict the score to these GP groups (e.g. ``["goal"]``).
        return_indices
            Also return the indices of the picks in ``candidates``.

        Returns
        -------
        targets : (k, 3) ndarray, metres (and indices (k,) when ``return_indices``)
        """
        picks, idx = active.suggest_targets(self, k, candidates, spacing_m, groups, n_context)
        return (picks, idx) if return_indices else picks

    @property
    def hand_scales(self) -> np.ndarray | None:
        """The per-direction calibration of the hand covariance (3,), or None.

        Factors of the covariance's eigenvalues, smallest eigenvalue first
        (:meth:`calibrate_hand`); saved with the skill (``settings``).
        """
        raw = self.settings.get("hand_calibration")
        if raw is None:
            return None
        k = np.asarray(raw, dtype=float)
        if k.shape != (3,) or not np.all(np.isfinite(k)) or not np.all(k > 0):
            raise SkillError(
                f"settings['hand_calibration'] must be 3 positive finite factors, got {raw!r}"
            )
        return k

    def calibrate_hand(self, demos: Iterable[Any], *, min_demos: int = 10) -> np.ndarray:
        """Calibrate the hand covariance of the answers per direction, on held-out demonstrations.

        For each demonstration (not among the training ones: its final posture is the
        teacher's, its endpoint the target) the skill is queried (pure GP, no
        refinement), the hand error ``FK(goal) - endpoint`` is expressed in the
        eigenbasis of the predicted hand covariance and each direction's factor is
        the mean squared standardized error (smallest eigenvalue first). The factors
        are stored in ``settings["hand_calibration"]`` (saved, inside the content
        hash) and scale every later :attr:`SkillQuery.hand_cov_m2` and
        :attr:`SkillQuery.hand_std_m`. Needs :attr:`kinematics`.

        Returns
        -------
        (3,) ndarray, the factors.
        """
        return active.calibrate_hand(self, demos, min_demos)

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Save to a folder ``path`` (``skill.json``, ``data.npz``, ``gp.npz``); no pickle.

        The folder is written under a temporary name and moved into place, so an
        existing skill is replaced whole or not at all. A non-empty folder that is
        not a saved skill is never overwritten.
        """
        return persistence.save(self, path)

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], *, kinematics: RefiningKinematics | None = None
    ) -> Skill:
        """Load a skill saved by :meth:`save`; predictions are bit-identical.

        The kinematic model is not saved: pass ``kinematics`` to refine queries
        (a skill saved with the refinement on refines again only with it).

        The content hash in ``skill.json`` (sha256 over it and every array of
        ``data.npz`` and ``gp.npz``) must match: any change to a file raises
        :class:`~gpdmp.errors.SkillError` ("... was modified or damaged (hash
        mismatch)"). Independently of the hash, every field is validated (types,
        finite values, consistent shapes, plausible ranges, a GP whose arrays agree
        with each other and with the skill's data, a finite positive prior deviation
        for the refusal). Skills saved before the hash existed load with the same
        validation.
        """
        return persistence.load(cls, path, kinematics)

    def __repr__(self) -> str:
        return (
            f"Skill({self.n_demos} demonstrations, {self.layout.n_joints} joints x "
            f"{self.layout.n_basis} basis functions, query={self.query_kind!r}, {self.workspace!r})"
        )
