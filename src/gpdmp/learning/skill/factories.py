"""Building a skill: from fitted DMPs (arrays), from demonstrations, from a database.

The paper's generalization (Sec. IV): the DMPs' parameters are stacked into a
parameter field, a Gaussian process maps each movement's 3-D endpoint (and the
context columns, beyond the paper) to it, and the workspace is fitted to the
endpoints.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from gpdmp.core.dmp import DMP
from gpdmp.core.gp import GPBounds, Hyperparameters
from gpdmp.core.gp_sparse import choose_gp_kind, make_gp
from gpdmp.errors import GPError, SkillError
from gpdmp.learning.skill.checks import (
    _check_parameters,
    _check_positions,
    _checked_targets,
    _jsonable,
)
from gpdmp.learning.skill.context import (
    SkillContext,
    _context_spec,
    _demo_keys,
    _demo_rotations,
    _demo_yaws,
    _fit_context_range,
)
from gpdmp.learning.skill.demos import _demo_query, _fit_demo
from gpdmp.learning.skill.kinematics import DEFAULT_REFINE_STEPS, RefiningKinematics
from gpdmp.learning.skill.layout import ParameterLayout, SkillRobot, _generic_names
from gpdmp.learning.skill.refusal import RefusalPolicy
from gpdmp.learning.workspace import Workspace

if TYPE_CHECKING:
    from gpdmp.learning.skill.model import Skill

QueryKind = Literal["endpoint", "camera_endpoint"]
HyperparameterMode = Literal["per_group", "shared", "per_output"]

#: Lengthscale bounds of the GP, relative to each input's spread (the GP normalises
#: its inputs): below 0.2 x the spread of the demonstrated targets (a few cm), a
#: lengthscale only interpolates noise.
DEFAULT_LENGTHSCALE_BOUNDS = (0.2, 1e3)
#: Name of the GP group of the three extra outputs "true endpoint" (metres).
ENDPOINT_GROUP = "endpoint"


@dataclass(frozen=True)
class GPSettings:
    """How the skill's GP is built (the ``from_dmps`` keywords of the same names).

    Attributes
    ----------
    hyperparameters
        ``"per_group"`` (goal, weights of each joint, duration), ``"shared"``,
        ``"per_output"`` or a mapping group name -> columns.
    gp_options
        Extra keyword arguments of the GP (over ``mean="linear"``, ``n_restarts=2``
        and :data:`DEFAULT_LENGTHSCALE_BOUNDS`).
    init, optimize
        Hyperparameters to start from (or to keep when ``optimize=False``).
    gp
        ``"auto"``, ``"exact"`` or ``"sparse"``.
    """

    hyperparameters: HyperparameterMode | Mapping[str, Sequence[int]] = "per_group"
    gp_options: Mapping[str, Any] | None = None
    init: Hyperparameters | Mapping[str, Hyperparameters] | None = None
    optimize: bool = True
    gp: str = "auto"


@dataclass(frozen=True)
class DemoRecord:
    """What the skill keeps of its demonstrations beyond the DMPs (``from_dmps`` keywords)."""

    endpoints: Any | None = None
    joint_names: Sequence[str] | None = None
    query_kind: str = "endpoint"
    demo_ids: Sequence[int | None] | None = None
    robot: Any | None = None


@dataclass(frozen=True)
class ContextSpec:
    """A context given to ``from_dmps``: name (or keys), columns (n, k), chart."""

    context: Any = "position"
    context_columns: Any | None = None
    chart: Any | None = None


@dataclass(frozen=True)
class BuildOptions:
    """The keywords of :meth:`Skill.from_dmps` grouped by what they set."""

    record: DemoRecord = field(default_factory=DemoRecord)
    gp: GPSettings = field(default_factory=GPSettings)
    workspace_options: Mapping[str, Any] | None = None
    refusal: RefusalPolicy = field(default_factory=RefusalPolicy)
    kinematics: RefiningKinematics | None = None
    refine_steps: int = DEFAULT_REFINE_STEPS
    context: ContextSpec = field(default_factory=ContextSpec)

    @classmethod
    def from_keywords(cls, **keywords: Any) -> BuildOptions:
        """The options of the flat keyword arguments of :meth:`Skill.from_dmps`.

        Each keyword is a field of one of the groups (:class:`DemoRecord`,
        :class:`GPSettings`, :class:`RefusalPolicy`, :class:`ContextSpec`) or of
        this class; an unknown one is a TypeError, as for any function.
        """
        groups: dict[str, dict[str, Any]] = {name: {} for name in _GROUP_TYPES}
        own: dict[str, Any] = {}
        for key, value in keywords.items():
            group = _KEYWORD_GROUP.get(key)
            if group is None:
                raise TypeError(f"from_dmps() got an unexpected keyword argument {key!r}")
            (own if group == "" else groups[group])[key] = value
        made = {name: kind(**groups[name]) for name, kind in _GROUP_TYPES.items()}
        return cls(**made, **own)


_GROUP_TYPES: dict[str, Any] = {
    "record": DemoRecord,
    "gp": GPSettings,
    "refusal": RefusalPolicy,
    "context": ContextSpec,
}
#: The group of each keyword of :meth:`Skill.from_dmps` ("": a field of BuildOptions).
_KEYWORD_GROUP = {
    **{f: "record" for f in ("endpoints", "joint_names", "query_kind", "demo_ids", "robot")},
    **{f: "gp" for f in ("hyperparameters", "gp_options", "init", "optimize", "gp")},
    **{f: "refusal" for f in ("max_goal_std_rad", "max_relative_std")},
    **{f: "context" for f in ("context", "context_columns", "chart")},
    **{f: "" for f in ("workspace_options", "kinematics", "refine_steps")},
}


def _gp_groups(mode: Any, layout: ParameterLayout) -> Any:
    if isinstance(mode, Mapping):
        return {str(k): list(v) for k, v in mode.items()}
    if mode == "per_group":
        return layout.groups()
    if mode in ("shared", "per_output"):
        return mode
    raise SkillError(
        f"hyperparameters must be 'per_group', 'shared', 'per_output' or a mapping, got {mode!r}"
    )


def _check_dmps(dmps: list[DMP], n: int) -> DMP:
    """The first DMP, after checking that all ``n`` are alike (joints, basis, gains)."""
    if len(dmps) != n:
        raise SkillError(f"got {n} queries but {len(dmps)} DMPs")
    if n < 2:
        raise SkillError(f"a skill needs at least 2 demonstrations, got {n}")
    first = dmps[0]
    for i, d in enumerate(dmps):
        if not isinstance(d, DMP):
            raise SkillError(f"dmps[{i}] is not a gpdmp DMP")
        if (d.n_dims, d.n_basis, d.alpha_z, d.beta_z, d.alpha_x, d.integrator) != (
            first.n_dims,
            first.n_basis,
            first.alpha_z,
            first.beta_z,
            first.alpha_x,
            first.integrator,
        ):
            raise SkillError(
                f"dmps[{i}] differs from dmps[0] in joints, basis functions, gains or integrator"
            )
    return first


def _robot_and_names(
    robot: Any | None, joint_names: Sequence[str] | None, n_dims: int
) -> tuple[SkillRobot | None, tuple[str, ...]]:
    """The robot record and the joint names of a skill (checked against each other)."""
    record = None if robot is None else SkillRobot.from_arm(robot)
    if record is not None and len(record.joint_names) != n_dims:
        raise SkillError(
            f"the robot {record.describe()} does not match the demonstrations' {n_dims} joints"
        )
    if joint_names is not None:
        names = tuple(str(n) for n in joint_names)
        if record is not None and names != record.joint_names:
            raise SkillError(
                f"the demonstrations' joints ({', '.join(names)}) are not those of the "
                f"robot {record.describe()}"
            )
        if record is None:
            record = SkillRobot(None, names, None)
        return record, names
    if record is not None:
        return record, record.joint_names
    return None, _generic_names(n_dims)


def _outputs_and_groups(
    params: np.ndarray,
    q: np.ndarray,
    layout: ParameterLayout,
    groups: Any,
    kinematics: RefiningKinematics | None,
) -> tuple[np.ndarray, Any]:
    """The GP's outputs (the parameters, then the endpoint by the kinematics) and groups."""
    if kinematics is None:
        return params, groups
    fk = np.asarray(kinematics.forward_kinematics(params[:, layout.goal]), dtype=float)
    if fk.shape != q.shape:
        raise SkillError(
            f"kinematics.forward_kinematics returned shape {fk.shape}, expected {q.shape}"
        )
    extra = list(range(layout.n_params, layout.n_params + 3))
    if groups == "shared":
        groups = {"shared": list(range(layout.n_params)), ENDPOINT_GROUP: extra}
    elif isinstance(groups, dict):
        if ENDPOINT_GROUP in groups:
            raise SkillError(f"the group name {ENDPOINT_GROUP!r} is reserved")
        groups = {**groups, ENDPOINT_GROUP: extra}
    return np.hstack([params, fk]), groups


def _fit_gp(
    settings: GPSettings,
    gp_kind: str,
    inputs: np.ndarray,
    outputs: np.ndarray,
    groups: Any,
    options: dict[str, Any],
) -> Any:
    """The fitted GP (of kind ``gp_kind``) of the skill (SkillError on a failure)."""
    try:
        gp = make_gp(
            len(inputs),
            gp_kind,
            groups=groups,
            optimize=settings.optimize,
            init=settings.init,
            **options,
        )
        gp.fit(inputs, outputs)
    except GPError as exc:
        raise SkillError(f"cannot fit the skill's Gaussian process: {exc}") from exc
    except ValueError as exc:  # columns of the wrong length
        raise SkillError(f"the context columns do not fit the queries: {exc}") from exc
    return gp


def from_dmps(cls: type[Skill], queries: Any, dmps: Sequence[DMP], opts: BuildOptions) -> Skill:
    """:meth:`Skill.from_dmps` with its keywords grouped in ``opts``."""
    from gpdmp.learning.skill.model import Refinement, SkillData

    rec, spec = opts.record, opts.context
    ctx_kind, ctx_keys = _context_spec(spec.context)
    ctx_cols = (
        np.zeros((len(np.asarray(queries)), 0))
        if spec.context_columns is None
        else np.asarray(spec.context_columns, dtype=float)
    )
    q = _checked_targets(queries)
    gp_kind = choose_gp_kind_checked(len(q), opts.gp.gp)
    dmps = list(dmps)
    first = _check_dmps(dmps, len(q))
    record, names = _robot_and_names(rec.robot, rec.joint_names, first.n_dims)
    layout = ParameterLayout(first.n_dims, first.n_basis, names)
    params = np.stack([layout.pack(d) for d in dmps])
    starts = np.stack([d.y0 for d in dmps])
    _check_parameters(params, starts, layout)
    ends = q.copy() if rec.endpoints is None else _checked_targets(rec.endpoints)
    if ends.shape != q.shape:
        raise SkillError(f"endpoints must have shape {q.shape}, got {ends.shape}")
    _check_positions(q, "the queries")
    _check_positions(ends, "the endpoints")
    options: dict[str, Any] = {
        "mean": "linear",
        "n_restarts": 2,
        "bounds": GPBounds(lengthscale=DEFAULT_LENGTHSCALE_BOUNDS),
    }
    options.update(opts.gp.gp_options or {})
    groups = _gp_groups(opts.gp.hyperparameters, layout)
    outputs, groups = _outputs_and_groups(params, q, layout, groups, opts.kinematics)
    inputs = q if ctx_cols.shape[1] == 0 else np.hstack([q, ctx_cols])
    gp = _fit_gp(opts.gp, gp_kind, inputs, outputs, groups, options)
    ws = Workspace.fit(q, **dict(opts.workspace_options or {}))
    hyper = opts.gp.hyperparameters
    settings = {
        "hyperparameters": hyper
        if isinstance(hyper, str)
        else {k: list(v) for k, v in hyper.items()},
        "gp_options": {k: v for k, v in options.items() if _jsonable(v)},
        "workspace_options": dict(opts.workspace_options or {}),
        "gp": gp_kind,
    }
    data = SkillData(
        layout=layout,
        template=DMP.from_parameters(first, y0=starts.mean(axis=0)),
        queries=q,
        parameters=params,
        starts=starts,
        endpoints=ends,
        query_kind=rec.query_kind,
        demo_ids=rec.demo_ids,
    )
    context = SkillContext.build(
        spec.context,
        len(q),
        None if ctx_kind == "position" else ctx_cols,
        spec.chart,
        _fit_context_range(ctx_kind, ctx_keys, ctx_cols, spec.chart),
    )
    return cls(
        data,
        gp,
        ws,
        refusal=opts.refusal,
        refinement=Refinement(
            opts.kinematics, opts.kinematics is not None, None, opts.refine_steps
        ),
        context=context,
        robot=record,
        settings=settings,
    )


def choose_gp_kind_checked(n: int, gp: str) -> str:
    """:func:`gpdmp.core.gp_sparse.choose_gp_kind`, a SkillError on a bad choice."""
    try:
        return choose_gp_kind(n, gp)
    except GPError as exc:
        raise SkillError(str(exc)) from None


def _context_columns(
    kind: str, keys: tuple[str, ...], demos: list[Any], arm: Any | None
) -> tuple[np.ndarray | None, Any | None]:
    """The training context columns and chart of demonstrations (None, None for positions)."""
    from gpdmp.core import rotation as rot

    if kind == "position_yaw":
        return rot.yaw_to_cs(_demo_yaws(demos, arm)), None
    if kind == "pose":
        rs = _demo_rotations(demos, arm)
        chart = rot.TangentChart.fit(rs)
        return chart.to_vector(rs), chart
    if kind == "keys":
        return _demo_keys(demos, keys), None
    return None, None


def from_demonstrations(
    cls: type[Skill],
    demos: Iterable[Any],
    *,
    query: QueryKind,
    n_basis: int,
    hyperparameters: Any,
    dmp_options: Mapping[str, Any] | None,
    context: Any,
    kwargs: dict[str, Any],
) -> Skill:
    """:meth:`Skill.from_demonstrations`; ``kwargs`` those passed on to ``from_dmps``."""
    ctx_kind, ctx_keys = _context_spec(context)
    if query not in ("endpoint", "camera_endpoint"):
        raise SkillError(f"query must be 'endpoint' or 'camera_endpoint', got {query!r}")
    demos = list(demos)
    if len(demos) < 2:
        raise SkillError(f"a skill needs at least 2 demonstrations, got {len(demos)}")
    names = demos[0].joint_names
    for d in demos:
        if d.joint_names != names:
            raise SkillError(
                f"demonstration {d.id} has joints {d.joint_names}, the first one {names}"
            )
    queries = np.stack([_demo_query(d, query) for d in demos])
    endpoints = np.stack(
        [
            _demo_query(d, "endpoint") if getattr(d, "endpoint", None) is not None else q
            for d, q in zip(demos, queries, strict=True)
        ]
    )
    opts = dict(dmp_options or {})
    dmps = [_fit_demo(d, n_basis, opts) for d in demos]
    cols, chart = _context_columns(ctx_kind, ctx_keys, demos, kwargs.get("robot"))
    skill = cls.from_dmps(
        queries,
        dmps,
        endpoints=endpoints,
        joint_names=names,
        hyperparameters=hyperparameters,
        query_kind=query,
        demo_ids=[d.id for d in demos],
        **kwargs,
        **(
            {}
            if ctx_kind == "position"
            else {"context": context, "context_columns": cols, "chart": chart}
        ),
    )
    skill.settings["n_basis"] = int(n_basis)
    skill.settings["dmp_options"] = opts
    rates = [float(d.rate_hz) for d in demos]
    skill.settings["rate_hz"] = float(np.median(rates))  # the demonstrations' own rate
    return skill


def database_demonstrations(db: Any) -> list[Any]:
    """Every demonstration of an open database, its SQLite path or a ``postgresql://`` URL."""
    if not isinstance(db, (str, os.PathLike)):
        demos = db.all()
    else:
        from gpdmp.learning.database import MovementDatabase, is_database_url

        if not is_database_url(db) and not Path(db).is_file():
            raise SkillError(f"database file {str(db)!r} does not exist")
        with MovementDatabase.open(db, readonly=True) as opened:
            demos = opened.all()
    if len(demos) < 2:
        raise SkillError(f"the database holds {len(demos)} demonstrations; a skill needs 2")
    return demos
