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

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import math
import os
import shutil
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from gpdmp._io import atomic_write, atomic_write_text, load_json, load_npz, make_temp_dir
from gpdmp.core.dmp import DMP
from gpdmp.core.gp import GaussianProcess, GPBounds, Hyperparameters
from gpdmp.core.gp_sparse import choose_gp_kind, gp_from_npz_arrays, make_gp
from gpdmp.errors import (
    GpdmpError,
    GPError,
    OutsideWorkspaceError,
    SkillError,
    UncertainQueryError,
)
from gpdmp.learning.workspace import ContextRange, Workspace

__all__ = [
    "DEFAULT_LENGTHSCALE_BOUNDS",
    "DEFAULT_MAX_RELATIVE_STD",
    "DEFAULT_REFINE_STEPS",
    "HASH_KEY",
    "MAX_ANGLE_RAD",
    "MAX_DURATION_S",
    "MAX_POSITION_M",
    "MAX_WEIGHT",
    "SKILL_FORMAT_VERSION",
    "ParameterLayout",
    "RefiningKinematics",
    "Skill",
    "SkillBatch",
    "SkillQuery",
    "SkillRobot",
    "content_hash",
    "loo_reach_error",
    "reach_error",
    "refine_goals",
]

#: Version of the folder layout written by :meth:`Skill.save`.
SKILL_FORMAT_VERSION = 1
_MAGIC = "gpdmp-skill"
#: Default refusal threshold: the goal's predictive deviation relative to the GP's
#: prior deviation of the same joint (1 = the GP knows nothing there). Measured on the
#: teaching set: 0.5 refuses 3 % of the workspace, where the reaching error is twice
#: the rest's; an absolute threshold in radians does not transfer between data sets.
DEFAULT_MAX_RELATIVE_STD = 0.5

#: Lengthscale bounds of the GP, relative to each input's spread (the GP normalises
#: its inputs): below 0.2 x the spread of the demonstrated targets (a few cm), a
#: lengthscale only interpolates noise. On the teaching set this halves the
#: leave-one-out reaching error and the trajectory error (see the README, "The reaching skill").
DEFAULT_LENGTHSCALE_BOUNDS = (0.2, 1e3)

#: Gauss-Newton steps of the kinematic refinement (:meth:`Skill.query` with
#: ``refine=True``); the GP's goal is within a few mm, two steps bring the hand to
#: within a micrometre.
DEFAULT_REFINE_STEPS = 2
_REFINE_DAMPING2 = 1e-6  # (1 mm)^2: damping of the refinement's least-squares step
#: Largest refinement step (norm over the joints), rad: the GP's goal is a few mm
#: (hundredths of a radian, 0.1 rad at the worst) off; a larger step means an
#: unreachable target.
_REFINE_MAX_STEP_RAD = 0.25
#: Name of the GP group of the three extra outputs "true endpoint" (metres).
ENDPOINT_GROUP = "endpoint"

#: Plausibility bounds of a skill's data, checked when it is built and loaded:
#: joint angles (goals and starts) within +-MAX_ANGLE_RAD, durations in
#: (0, MAX_DURATION_S], forcing-term weights within +-MAX_WEIGHT, positions
#: (queries, endpoints) within +-MAX_POSITION_M of the base.
MAX_ANGLE_RAD = 100.0
MAX_DURATION_S = 1e4
MAX_WEIGHT = 1e12
MAX_POSITION_M = 100.0
#: Key of the content hash in skill.json (sha256 over skill.json and every array).
HASH_KEY = "content_sha256"

QueryKind = Literal["endpoint", "camera_endpoint"]
HyperparameterMode = Literal["per_group", "shared", "per_output"]

_HEX = frozenset("0123456789abcdef")


@dataclass(frozen=True)
class SkillRobot:
    """Which robot a skill was learned for (saved in skill.json, inside the content hash).

    Attributes
    ----------
    name
        The arm's name (``"hoap3"``, ``"panda"``, a description's model name), or
        None when only the demonstrations' joint names are known.
    joint_names
        The arm's joint names, in the skill's joint order.
    description_hash
        sha256 (hex) of the arm's kinematic description
        (:attr:`gpdmp.robot.arm.ArmModel.description_hash`), or None when unknown.
    """

    name: str | None
    joint_names: tuple[str, ...]
    description_hash: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_names", tuple(str(n) for n in self.joint_names))
        if self.name is not None and not isinstance(self.name, str):
            raise SkillError(f"the robot's name must be a string or None, got {self.name!r}")
        h = self.description_hash
        if h is not None and not (isinstance(h, str) and len(h) == 64 and set(h) <= _HEX):
            raise SkillError(
                f"the robot's description_hash must be 64 lowercase hex digits or None, got {h!r}"[
                    :300
                ]
            )

    @classmethod
    def from_arm(cls, arm: Any) -> SkillRobot:
        """The record of an arm of the :class:`gpdmp.robot.arm.ArmModel` protocol (or a record)."""
        if isinstance(arm, SkillRobot):
            return arm
        try:
            names = tuple(str(n) for n in arm.joint_names)
        except (AttributeError, TypeError):
            raise SkillError(
                f"robot= must be an arm with joint_names (gpdmp.robot.arm.ArmModel), got {type(arm).__name__}"
            ) from None
        name = getattr(arm, "name", None)
        h = getattr(arm, "description_hash", None)
        return cls(
            None if name is None else str(name),
            names,
            h if isinstance(h, str) and len(h) == 64 and set(h) <= _HEX else None,
        )

    def describe(self) -> str:
        """``name (n joints: a, b, ...)`` for messages."""
        who = self.name if self.name is not None else "an unnamed robot"
        return f"{who} ({len(self.joint_names)} joints: {', '.join(self.joint_names)})"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: name, joint_names, description_hash."""
        return {
            "name": self.name,
            "joint_names": list(self.joint_names),
            "description_hash": self.description_hash,
        }

    @classmethod
    def from_dict(cls, d: Any) -> SkillRobot:
        """Inverse of :meth:`to_dict` (SkillError on a malformed record)."""
        if not isinstance(d, dict) or set(d) != {"name", "joint_names", "description_hash"}:
            raise SkillError(
                "skill.json: 'robot' must be null or an object with name, joint_names "
                f"and description_hash, got {d!r}"[:300]
            )
        names = d["joint_names"]
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise SkillError(
                f"skill.json: 'robot.joint_names' must be a list of names, got {names!r}"[:300]
            )
        return cls(d["name"], tuple(names), d["description_hash"])


def _generic_names(n: int) -> tuple[str, ...]:
    return tuple(f"joint_{j}" for j in range(n))


class Kinematics(Protocol):
    """What :func:`reach_error` needs of a robot model (e.g. :class:`gpdmp.robot.hoap3.HOAP3`)."""

    def forward_kinematics(self, q: Any) -> np.ndarray:
        """Hand positions (..., 3) in metres for joint angles (..., D) in radians."""
        ...


class RefiningKinematics(Kinematics, Protocol):
    """What the kinematic refinement needs (e.g. :class:`gpdmp.robot.hoap3.HOAP3`).

    ``clip_to_limits(q)``, if the object has it, keeps refined goals in the joint ranges;
    ``forward_kinematics_and_jacobian(q)``, if it has it, is used for single queries
    (one call instead of two: the refinement runs in the control loop).
    """

    def jacobian(self, q: Any) -> np.ndarray:
        """Positional Jacobians (..., 3, D), metres per radian, for joint angles (..., D)."""
        ...


# ----------------------------------------------------------------------------- layout
@dataclass(frozen=True)
class ParameterLayout:
    """Where the goal, the weights and the duration sit in a parameter vector.

    Parameters
    ----------
    n_joints
        Number of joints D.
    n_basis
        Number of basis functions N per joint.
    joint_names
        One name per joint (used to name the weight groups ``weights_<name>``).
    """

    n_joints: int
    n_basis: int
    joint_names: tuple[str, ...]

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.joint_names)
        object.__setattr__(self, "joint_names", names)
        if int(self.n_joints) < 1 or int(self.n_basis) < 1:
            raise SkillError(
                f"need n_joints >= 1 and n_basis >= 1, got {self.n_joints}, {self.n_basis}"
            )
        if len(names) != self.n_joints or len(set(names)) != len(names):
            raise SkillError(f"need {self.n_joints} distinct joint names, got {names}")

    @property
    def n_params(self) -> int:
        """Length P of a parameter vector: ``D + N D + 1``."""
        return self.n_joints * (self.n_basis + 1) + 1

    @property
    def goal(self) -> slice:
        """Columns of the goal angles (rad)."""
        return slice(0, self.n_joints)

    @property
    def weights(self) -> slice:
        """Columns of all weights (joint-major: the N weights of joint 1, then joint 2, ...)."""
        return slice(self.n_joints, self.n_joints * (self.n_basis + 1))

    @property
    def duration(self) -> int:
        """Column of the duration (s)."""
        return self.n_params - 1

    def weight_columns(self, joint: int) -> slice:
        """Columns of the N weights of joint ``joint`` (0-based)."""
        start = self.n_joints + joint * self.n_basis
        return slice(start, start + self.n_basis)

    def groups(self) -> dict[str, list[int]]:
        """The default hyperparameter groups: goal, weights of each joint, duration."""
        out = {"goal": list(range(self.n_joints))}
        for j, name in enumerate(self.joint_names):
            cols = self.weight_columns(j)
            out[f"weights_{name}"] = list(range(cols.start, cols.stop))
        out["duration"] = [self.duration]
        return out

    def pack(self, dmp: DMP) -> np.ndarray:
        """The parameter vector (P,) of a DMP."""
        if dmp.n_dims != self.n_joints or dmp.n_basis != self.n_basis:
            raise SkillError(
                f"DMP has {dmp.n_dims} joints and {dmp.n_basis} basis functions, the skill "
                f"{self.n_joints} and {self.n_basis}"
            )
        return np.concatenate([dmp.goal, dmp.weights.T.ravel(), [dmp.duration]])

    def unpack(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Goal (..., D), weights (..., N, D) and duration (...,) of parameter vectors (..., P)."""
        p = np.asarray(params, dtype=float)
        lead = p.shape[:-1]
        goal = p[..., self.goal]
        weights = np.swapaxes(
            p[..., self.weights].reshape(*lead, self.n_joints, self.n_basis), -1, -2
        )
        return goal, weights, p[..., self.duration]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {
            "n_joints": self.n_joints,
            "n_basis": self.n_basis,
            "joint_names": list(self.joint_names),
        }


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class SkillQuery:
    """The skill's answer for one target.

    Attributes
    ----------
    target_m
        The query (3,), metres, base frame.
    dmp
        The predicted DMP: goal (D,) rad, weights (N, D) rad, duration s; it
        starts from the skill's start posture (or the ``start`` of the query).
    goal_std_rad
        Predictive standard deviation of each goal angle (D,), rad (latent function,
        eq. 5).
    weights_std
        Predictive standard deviation of each weight (N, D), rad.
    duration_std_s
        Predictive standard deviation of the duration, s.
    inside
        Whether the target is inside the learned workspace.
    endpoint_m
        Where the hand is predicted to end (3,), metres: the GP's prediction of the
        true endpoint (skills built with ``kinematics``), else None.
    refined
        Whether the goal was moved by the kinematic refinement.
    context
        The query's context columns beyond the position (a skill with a context:
        (cos yaw, sin yaw), the tangent coordinates of the rotation, or the user's
        columns), else None.
    yaw_rad
        The tool's yaw at the predicted goal by the skill's kinematics (an arm with
        ``tip_pose``), rad, else None.
    quat_wxyz
        The tool's rotation at the predicted goal (4,), unit quaternion (w, x, y, z),
        by the skill's kinematics, else None.
    hand_cov_m2
        Covariance of the hand position (3, 3), m^2: the goal deviation through the
        kinematics' Jacobian (:func:`gpdmp.core.uncertainty.hand_covariance`), else None.
    hand_std_m
        The hand's 1-sigma deviation along its worst direction, metres, else None.
    """

    target_m: np.ndarray
    dmp: DMP
    goal_std_rad: np.ndarray
    weights_std: np.ndarray
    duration_std_s: float
    inside: bool
    endpoint_m: np.ndarray | None = None
    refined: bool = False
    context: np.ndarray | None = None
    yaw_rad: float | None = None
    quat_wxyz: np.ndarray | None = None
    hand_cov_m2: np.ndarray | None = None
    hand_std_m: float | None = None

    @property
    def goal(self) -> np.ndarray:
        """Predicted final joint angles (D,), rad."""
        return self.dmp.goal

    @property
    def duration_s(self) -> float:
        """Predicted movement duration, s."""
        return self.dmp.duration

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (what ``gpdmp query --json`` prints)."""
        return {
            "target_m": self.target_m.tolist(),
            "inside_workspace": bool(self.inside),
            "goal_rad": self.dmp.goal.tolist(),
            "goal_std_rad": self.goal_std_rad.tolist(),
            "refined": bool(self.refined),
            "endpoint_m": None if self.endpoint_m is None else self.endpoint_m.tolist(),
            "duration_s": float(self.dmp.duration),
            "duration_std_s": float(self.duration_std_s),
            "weights_std_max": float(self.weights_std.max()),
            "start_rad": self.dmp.y0.tolist(),
            "dmp": self.dmp.to_dict(),
            **({} if self.context is None else {"context": self.context.tolist()}),
            **({} if self.yaw_rad is None else {"yaw_rad": self.yaw_rad}),
            **({} if self.quat_wxyz is None else {"quat_wxyz": self.quat_wxyz.tolist()}),
            **({} if self.hand_cov_m2 is None else {"hand_cov_m2": self.hand_cov_m2.tolist()}),
            **({} if self.hand_std_m is None else {"hand_std_m": self.hand_std_m}),
        }


@dataclass(frozen=True, eq=False)
class SkillBatch:
    """The skill's answers for a batch of q targets (arrays stacked on the first axis).

    Attributes
    ----------
    targets_m : (q, 3) queries, metres.
    goals_rad : (q, D) predicted goals; ``goal_std_rad`` (q, D) their deviations.
    weights : (q, N, D) predicted weights; ``weights_std`` (q, N, D).
    durations_s : (q,) predicted durations; ``duration_std_s`` (q,).
    inside : (q,) whether each target is in the workspace.
    signed_distance_m : (q,) signed distance to the workspace boundary (negative inside).
    start_rad : (D,) the start posture of every DMP.
    endpoints_m : (q, 3) predicted true endpoints (skills built with ``kinematics``) or None.
    refined : whether the goals were moved by the kinematic refinement.
    """

    targets_m: np.ndarray
    goals_rad: np.ndarray
    goal_std_rad: np.ndarray
    weights: np.ndarray
    weights_std: np.ndarray
    durations_s: np.ndarray
    duration_std_s: np.ndarray
    inside: np.ndarray
    signed_distance_m: np.ndarray
    start_rad: np.ndarray
    _template: DMP
    endpoints_m: np.ndarray | None = None
    refined: bool = False

    def __len__(self) -> int:
        return len(self.targets_m)

    def dmp(self, i: int) -> DMP:
        """The DMP of target ``i``."""
        return _build_dmp(self._template, self.goals_rad[i], self.weights[i], self.durations_s[i])

    def dmps(self) -> list[DMP]:
        """All DMPs, in target order."""
        return [self.dmp(i) for i in range(len(self))]

    def __getitem__(self, i: int) -> SkillQuery:
        return SkillQuery(
            self.targets_m[i],
            self.dmp(i),
            self.goal_std_rad[i],
            self.weights_std[i],
            float(self.duration_std_s[i]),
            bool(self.inside[i]),
            None if self.endpoints_m is None else self.endpoints_m[i],
            self.refined,
        )


# ----------------------------------------------------------------------------- helpers
def _build_dmp(template: DMP, goal: np.ndarray, weights: np.ndarray, duration: float) -> DMP:
    """A DMP like ``template`` with new goal, weights and duration, built without re-validation.

    The skill's predictions are finite arrays of the right shapes by construction,
    so the validating constructor (tens of microseconds) is skipped: the new object
    shares the template's gains and basis and gets read-only copies of the arrays.
    """
    duration = float(duration)
    if not 0.0 < duration < math.inf:
        raise SkillError(
            f"the predicted duration is {duration:.3g} s (not positive): the target is too far "
            "from the demonstrations"
        )
    g = np.array(goal, dtype=float)
    w = np.array(weights, dtype=float)
    g.flags.writeable = False
    w.flags.writeable = False
    new = object.__new__(DMP)
    state = new.__dict__
    state.update(template.__dict__)
    state["goal"] = g
    state["weights"] = w
    state["duration"] = duration
    return new


def refine_goals(
    kinematics: RefiningKinematics,
    goals: Any,
    targets: Any,
    steps: int = DEFAULT_REFINE_STEPS,
) -> np.ndarray:
    """Move goal angles so that their forward kinematics hits the targets (minimal change).

    ``steps`` Gauss-Newton steps ``g <- g + J^T (J J^T + lambda^2 I)^-1 (t - FK(g))``
    (``lambda`` = 1 mm): the minimal-norm correction, so the redundant degree of
    freedom the GP predicted (the elbow swivel) is kept. The result is clipped
    into the joint ranges when the kinematics has ``clip_to_limits``.

    Parameters
    ----------
    kinematics
        Anything with ``forward_kinematics(q)`` and ``jacobian(q)``.
    goals
        Joint angles (..., D), rad.
    targets
        Hand positions (..., 3), metres.
    steps
        Number of Gauss-Newton steps.

    Returns
    -------
    Refined joint angles (..., D), rad.
    """
    g = np.array(goals, dtype=float)
    t = np.asarray(targets, dtype=float)
    clip = getattr(kinematics, "clip_to_limits", None)
    both = getattr(kinematics, "forward_kinematics_and_jacobian", None)
    if g.ndim == 1 and both is not None:
        return _refine_one(both, clip, g, t, int(steps))
    eye3 = np.eye(3)
    best_g, best_err = g, np.full(g.shape[:-1], np.inf)
    active = np.ones(g.shape[:-1], dtype=bool)
    for _ in range(int(steps)):
        hand = np.asarray(kinematics.forward_kinematics(g), dtype=float)
        err = np.linalg.norm(t - hand, axis=-1)
        worse = err > best_err  # that step did not help (an unreachable target): undo it
        g = np.where(worse[..., None], best_g, g)
        active = active & ~worse
        if not np.any(active):
            break
        best_g = np.where(active[..., None], g, best_g)
        best_err = np.where(active, err, best_err)
        jac = np.asarray(kinematics.jacobian(g), dtype=float)
        jt = np.swapaxes(jac, -1, -2)
        a = jac @ jt + _REFINE_DAMPING2 * eye3
        step = (jt @ np.linalg.solve(a, (t - hand)[..., None]))[..., 0]
        size = np.linalg.norm(step, axis=-1, keepdims=True)
        step = step * np.minimum(1.0, _REFINE_MAX_STEP_RAD / np.maximum(size, 1e-300))
        g = g + np.where(active[..., None], step, 0.0)
        if clip is not None:
            g = np.asarray(clip(g), dtype=float)
    if np.any(active):  # the last step, checked
        err = np.linalg.norm(t - np.asarray(kinematics.forward_kinematics(g), dtype=float), axis=-1)
        g = np.where((err > best_err)[..., None], best_g, g)
    return g


def _refine_one(both: Any, clip: Any, g: np.ndarray, t: np.ndarray, steps: int) -> np.ndarray:
    """:func:`refine_goals` for one posture: the 3 x 3 solve by hand (the control-loop path)."""
    prev_g, prev_err = g, math.inf
    doubt = False  # a limited or clipped step: check that it helped
    for _ in range(steps):
        hand, jac = both(g)
        e0, e1, e2 = (t - hand).tolist()
        err = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if err > prev_err:  # that step did not help (an unreachable target): undo it
            return prev_g
        prev_g, prev_err = g, err
        (a, b, c), (_, d, e), (_, _, f) = (jac @ jac.T).tolist()
        a += _REFINE_DAMPING2
        d += _REFINE_DAMPING2
        f += _REFINE_DAMPING2
        # symmetric 3 x 3 system A y = e by the adjugate
        c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
        det = a * c00 + b * c01 + c * c02
        c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
        y = (
            np.array(
                [
                    c00 * e0 + c01 * e1 + c02 * e2,
                    c01 * e0 + c11 * e1 + c12 * e2,
                    c02 * e0 + c12 * e1 + c22 * e2,
                ]
            )
            / det
        )
        step = y @ jac
        size = math.sqrt(float(step @ step))
        doubt = size > _REFINE_MAX_STEP_RAD
        if doubt:
            step = step * (_REFINE_MAX_STEP_RAD / size)
        g = g + step
        if clip is not None:
            clipped = np.asarray(clip(g), dtype=float)
            doubt = doubt or not np.array_equal(clipped, g)
            g = clipped
    if doubt and np.linalg.norm(t - both(g)[0]) > prev_err:
        return prev_g
    return g


def _checked_target(target: Any) -> np.ndarray:
    x = np.asarray(target, dtype=float)
    if x.shape != (3,):
        raise SkillError(f"a target must have shape (3,) in metres, got {x.shape}")
    if not (math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2])):
        raise SkillError("the target contains NaN or inf")
    return x


def _checked_targets(targets: Any) -> np.ndarray:
    x = np.asarray(targets, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != 3:
        raise SkillError(f"targets must have shape (q, 3) in metres, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise SkillError("the targets contain NaN or inf")
    return x


def _check_parameters(
    params: np.ndarray, starts: np.ndarray, layout: ParameterLayout, what: str = "dmps"
) -> None:
    """SkillError naming the first demonstration whose DMP is non-finite or implausible."""
    goal, weights, duration = layout.unpack(params)
    checks = (
        ("goal", goal.reshape(len(params), -1), MAX_ANGLE_RAD, "rad"),
        ("start", starts.reshape(len(params), -1), MAX_ANGLE_RAD, "rad"),
        ("weights", weights.reshape(len(params), -1), MAX_WEIGHT, ""),
    )
    for name, arr, bound, unit in checks:
        with np.errstate(invalid="ignore"):
            bad = ~np.all(np.isfinite(arr) & (np.abs(arr) <= bound), axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            worst = arr[i][np.argmax(np.where(np.isfinite(arr[i]), np.abs(arr[i]), np.inf))]
            raise SkillError(
                f"{what}[{i}]: the {name} holds {worst:.3g} {unit}".rstrip()
                + f", not a finite value within +-{bound:g} (wrong units or a damaged "
                "demonstration?)"
            )
    with np.errstate(invalid="ignore"):
        bad = ~((duration > 0.0) & (duration <= MAX_DURATION_S))
    if bad.any():
        i = int(np.argmax(bad))
        raise SkillError(
            f"{what}[{i}]: the duration is {duration[i]:.3g} s, not in (0, {MAX_DURATION_S:g}] s "
            "(a wrong sampling rate?)"
        )


def _check_positions(x: np.ndarray, what: str) -> None:
    if x.size and not float(np.max(np.abs(x))) <= MAX_POSITION_M:
        raise SkillError(
            f"{what} hold {float(np.max(np.abs(x))):.3g} m, beyond the plausible "
            f"+-{MAX_POSITION_M:g} m (wrong units?)"
        )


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


def _fit_demo(demo: Any, n_basis: int, opts: Mapping[str, Any]) -> DMP:
    """The DMP of one demonstration, its joint values and rate checked first."""
    ident = getattr(demo, "id", None)
    name = f"demonstration {ident if ident is not None else '(unsaved)'}"
    try:
        rate = float(demo.rate_hz)
    except (TypeError, ValueError):
        raise SkillError(f"{name}: the rate {demo.rate_hz!r} is not a number (Hz)") from None
    if not 1e-3 <= rate <= 1e6:
        raise SkillError(f"{name}: the rate {rate:.3g} Hz is not in [0.001, 1e6] Hz")
    pos = np.asarray(demo.positions, dtype=float)
    with np.errstate(invalid="ignore"):
        ok = bool(np.all(np.isfinite(pos) & (np.abs(pos) <= MAX_ANGLE_RAD)))
    if not ok:
        raise SkillError(
            f"{name}: the joint values must be finite and within +-{MAX_ANGLE_RAD:g} rad "
            f"(largest magnitude {float(np.nanmax(np.abs(pos))) if pos.size else 0:.3g})"
        )
    return DMP.fit(pos, 1.0 / rate, n_basis, **opts)


def _demo_query(demo: Any, kind: str) -> np.ndarray:
    value = getattr(demo, kind, None)
    if value is None:
        ident = getattr(demo, "id", None)
        raise SkillError(
            f"demonstration {ident if ident is not None else '(unsaved)'} has no {kind}; "
            + (
                "run the vision step first or learn from 'endpoint'"
                if kind == "camera_endpoint"
                else ""
            )
        )
    return np.asarray(value, dtype=float)


# ----------------------------------------------------------------------------- context
#: The built-in contexts (task parameters) of :meth:`Skill.from_demonstrations`.
CONTEXTS = ("position", "position_yaw", "pose")


def _context_spec(context: Any) -> tuple[str, tuple[str, ...]]:
    """(kind, keys) of a ``context=`` argument: a built-in name or a list of metadata keys."""
    if isinstance(context, str):
        if context not in CONTEXTS:
            raise SkillError(
                f"context must be 'position', 'position_yaw', 'pose' or a list of metadata "
                f"keys, got {context!r}"
            )
        return context, ()
    try:
        keys = tuple(context)
    except TypeError:
        raise SkillError(
            f"context must be a name or a list of metadata keys, got {context!r}"
        ) from None
    if not keys or not all(isinstance(k, str) and k for k in keys) or len(set(keys)) != len(keys):
        raise SkillError(f"context keys must be distinct non-empty strings, got {context!r}")
    return "keys", keys


def _context_width(kind: str, keys: Sequence[str]) -> int:
    return {"position": 0, "position_yaw": 2, "pose": 3}.get(kind, len(keys))


def _demo_rotations(demos: Sequence[Any], arm: Any | None) -> np.ndarray:
    """The final tool rotation of each demonstration (n, 3, 3): the arm's, else the metadata's."""
    from gpdmp.core import rotation as rot

    if arm is not None and hasattr(arm, "tip_pose"):
        q_end = np.stack([np.asarray(d.positions, dtype=float)[-1] for d in demos])
        return np.asarray(arm.tip_pose(q_end), dtype=float)[:, :3, :3]
    out = []
    for d in demos:
        quat = (getattr(d, "metadata", None) or {}).get("final_quat_wxyz")
        if quat is None:
            raise SkillError(
                f"demonstration {d.id} has no final hand orientation: its metadata lacks "
                "'final_quat_wxyz' and no robot with tip_pose was given (robot=...)"
            )
        out.append(rot.to_matrix(np.asarray(quat, dtype=float)))
    return np.stack(out)


def _demo_yaws(demos: Sequence[Any], arm: Any | None) -> np.ndarray:
    """The final tool yaw of each demonstration (n,), rad."""
    from gpdmp.core import rotation as rot

    if arm is not None and hasattr(arm, "tip_pose"):
        return np.asarray(rot.yaw_of(_demo_rotations(demos, arm)), dtype=float)
    out = []
    for d in demos:
        meta = getattr(d, "metadata", None) or {}
        if "final_yaw_rad" in meta:
            out.append(float(meta["final_yaw_rad"]))
        elif "final_quat_wxyz" in meta:
            out.append(float(rot.yaw_of(_demo_rotations([d], None)[0])))
        else:
            raise SkillError(
                f"demonstration {d.id} has no final yaw: its metadata lacks 'final_yaw_rad' "
                "and no robot with tip_pose was given (robot=...)"
            )
    return np.asarray(out, dtype=float)


def _demo_keys(demos: Sequence[Any], keys: Sequence[str]) -> np.ndarray:
    out = np.empty((len(demos), len(keys)))
    for i, d in enumerate(demos):
        meta = getattr(d, "metadata", None) or {}
        for j, k in enumerate(keys):
            v = meta.get(k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise SkillError(
                    f"demonstration {d.id}: the context key {k!r} must be a finite number in "
                    f"its metadata, got {v!r}"
                )
            out[i, j] = float(v)
    return out


def _fit_context_range(
    kind: str, keys: Sequence[str], cols: np.ndarray, chart: Any | None
) -> ContextRange | None:
    from gpdmp.core import rotation as rot

    if kind == "position":
        return None
    if kind == "position_yaw":
        return ContextRange.fit_yaw(rot.cs_to_yaw(cols))
    if kind == "pose":
        # the log map's norm is the geodesic angle from the chart's reference
        ref = rot.to_quaternion(chart.reference)
        return ContextRange.fit_pose(ref, np.linalg.norm(cols, axis=1))
    return ContextRange.fit_columns(keys, cols)


# ----------------------------------------------------------------------------- the skill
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
        *,
        layout: ParameterLayout,
        gp: GaussianProcess,
        workspace: Workspace,
        template: DMP,
        queries: np.ndarray,
        parameters: np.ndarray,
        starts: np.ndarray,
        endpoints: np.ndarray,
        query_kind: str = "endpoint",
        max_goal_std_rad: float | None = None,
        max_relative_std: float = DEFAULT_MAX_RELATIVE_STD,
        demo_ids: Sequence[int | None] | None = None,
        settings: Mapping[str, Any] | None = None,
        kinematics: RefiningKinematics | None = None,
        endpoint_outputs: bool = False,
        refine: bool | None = None,
        refine_steps: int = DEFAULT_REFINE_STEPS,
        robot: SkillRobot | None = None,
        context: Any = "position",
        context_columns: Any | None = None,
        chart: Any | None = None,
        context_range: ContextRange | None = None,
    ) -> None:
        self.layout = layout
        kind, keys = _context_spec(context)
        self.context = kind
        self.context_keys = keys
        width = _context_width(kind, keys)
        n_q = len(np.asarray(queries))
        cols = np.zeros((n_q, 0)) if context_columns is None else context_columns
        cols = np.asarray(cols, dtype=float)
        if cols.shape != (n_q, width) or not np.all(np.isfinite(cols)):
            raise SkillError(
                f"the context {kind!r} needs finite context columns of shape ({n_q}, {width}), "
                f"got {cols.shape}"
            )
        if kind == "pose" and chart is None:
            raise SkillError("a 'pose' skill needs its tangent chart")
        self._ctx = cols
        self.chart = chart
        self.context_range = context_range
        if robot is not None and robot.joint_names != layout.joint_names:
            raise SkillError(
                f"the robot record names the joints {robot.joint_names}, "
                f"the skill {layout.joint_names}"
            )
        self.robot = robot
        self.kinematics = kinematics
        self.endpoint_outputs = bool(endpoint_outputs)
        self.refine = (kinematics is not None) if refine is None else bool(refine)
        self.refine_steps = int(refine_steps)
        if self.refine_steps < 1:
            raise SkillError(f"refine_steps must be >= 1, got {refine_steps}")
        p = layout.n_params
        self._ecols = slice(p, p + 3)
        self.gp = gp
        self.workspace = workspace
        self._template = template
        self._queries = np.asarray(queries, dtype=float)
        self._parameters = np.asarray(parameters, dtype=float)
        self._starts = np.asarray(starts, dtype=float)
        self._endpoints = np.asarray(endpoints, dtype=float)
        self.query_kind = str(query_kind)
        self.max_goal_std_rad = None if max_goal_std_rad is None else float(max_goal_std_rad)
        self.max_relative_std = float(max_relative_std)
        if not 0 < self.max_relative_std < math.inf or (
            self.max_goal_std_rad is not None and not 0 < self.max_goal_std_rad < math.inf
        ):
            raise SkillError("the refusal thresholds must be positive and finite")
        self._update_prior()
        n = len(self._queries)
        self.demo_ids: list[int | None] = list(demo_ids) if demo_ids is not None else [None] * n
        self.settings: dict[str, Any] = dict(settings or {})
        d = layout.n_joints
        self._g = layout.goal
        self._wsl = layout.weights
        self._nd = (d, layout.n_basis)
        self._dur = layout.duration

    # ------------------------------------------------------------------ building
    @classmethod
    def from_dmps(
        cls,
        queries: Any,
        dmps: Sequence[DMP],
        *,
        endpoints: Any | None = None,
        joint_names: Sequence[str] | None = None,
        hyperparameters: HyperparameterMode | Mapping[str, Sequence[int]] = "per_group",
        gp_options: Mapping[str, Any] | None = None,
        workspace_options: Mapping[str, Any] | None = None,
        max_goal_std_rad: float | None = None,
        max_relative_std: float = DEFAULT_MAX_RELATIVE_STD,
        query_kind: str = "endpoint",
        demo_ids: Sequence[int | None] | None = None,
        init: Hyperparameters | Mapping[str, Hyperparameters] | None = None,
        optimize: bool = True,
        kinematics: RefiningKinematics | None = None,
        refine_steps: int = DEFAULT_REFINE_STEPS,
        robot: Any | None = None,
        context: Any = "position",
        context_columns: Any | None = None,
        chart: Any | None = None,
        gp: str = "auto",
    ) -> Skill:
        """Fit a skill from queries and already fitted DMPs (the array-level entry point).

        Parameters
        ----------
        queries
            Training queries (n, 3), metres (the endpoint of each movement, or as the
            cameras saw it), n >= 2.
        dmps
            One DMP per query, all with the same joints, basis and gains.
        endpoints
            True hand endpoints (n, 3), metres, used by :func:`loo_reach_error`;
            default the queries.
        joint_names
            Names of the D joints; default the robot's (``robot``), else ``joint_0 ..``.
        hyperparameters
            ``"per_group"`` (default: goal, weights of each joint, duration),
            ``"shared"``, ``"per_output"``, or a mapping group name -> columns.
        gp_options
            Extra keyword arguments of :class:`~gpdmp.core.gp.GaussianProcess`
            (default ``mean="linear"``, ``n_restarts=2``, lengthscales bounded
            below by :data:`DEFAULT_LENGTHSCALE_BOUNDS`).
        workspace_options
            Keyword arguments of :meth:`Workspace.fit` (``n_ellipsoids``,
            ``margin_m``, ...).
        max_goal_std_rad, max_relative_std
            Default refusal thresholds of :meth:`query` (see :class:`Skill`).
        init, optimize
            Hyperparameters to start from (or to use as they are when
            ``optimize=False``), by group name.
        kinematics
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
        refine_steps
            Gauss-Newton steps of the refinement.
        robot
            The arm the skill is learned for (:class:`gpdmp.robot.arm.ArmModel`, or a
            :class:`SkillRobot`): recorded as :attr:`Skill.robot` (name, joint
            names, description hash); its joint names must be ``joint_names``
            and its joint count the DMPs'. Default: a record of ``joint_names``
            alone when they are given, else none.
        context, context_columns, chart
            The task parameters beyond the position (see
            :meth:`from_demonstrations`): the context's name (or metadata keys),
            its columns (n, k) (``"position_yaw"``: cos, sin of the yaw;
            ``"pose"``: ``chart.to_vector`` of the final rotations) and, for
            ``"pose"``, the :class:`gpdmp.core.rotation.TangentChart`. Default
            ``"position"``: the paper's 3-D query.
        gp
            ``"auto"`` (default): the exact GP for up to
            :data:`gpdmp.core.gp_sparse.EXACT_MAX_N` demonstrations, the sparse GP
            (:class:`~gpdmp.core.gp_sparse.SparseGaussianProcess`) above; ``"exact"`` or
            ``"sparse"`` force one. ``gp_options`` may then also hold ``n_inducing``,
            ``subset_size`` and ``kmeans_iter`` (used by the sparse GP only).
        """
        ctx_kind, ctx_keys = _context_spec(context)
        ctx_cols = (
            np.zeros((len(np.asarray(queries)), 0))
            if context_columns is None
            else np.asarray(context_columns, dtype=float)
        )
        q = _checked_targets(queries)
        try:
            gp_kind = choose_gp_kind(len(q), gp)
        except GPError as exc:
            raise SkillError(str(exc)) from None
        dmps = list(dmps)
        if len(dmps) != len(q):
            raise SkillError(f"got {len(q)} queries but {len(dmps)} DMPs")
        if len(q) < 2:
            raise SkillError(f"a skill needs at least 2 demonstrations, got {len(q)}")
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
        record = None if robot is None else SkillRobot.from_arm(robot)
        if record is not None and len(record.joint_names) != first.n_dims:
            raise SkillError(
                f"the robot {record.describe()} does not match the demonstrations' "
                f"{first.n_dims} joints"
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
        elif record is not None:
            names = record.joint_names
        else:
            names = _generic_names(first.n_dims)
        layout = ParameterLayout(first.n_dims, first.n_basis, names)
        params = np.stack([layout.pack(d) for d in dmps])
        starts = np.stack([d.y0 for d in dmps])
        _check_parameters(params, starts, layout)
        ends = q.copy() if endpoints is None else _checked_targets(endpoints)
        if ends.shape != q.shape:
            raise SkillError(f"endpoints must have shape {q.shape}, got {ends.shape}")
        _check_positions(q, "the queries")
        _check_positions(ends, "the endpoints")
        options: dict[str, Any] = {
            "mean": "linear",
            "n_restarts": 2,
            "bounds": GPBounds(lengthscale=DEFAULT_LENGTHSCALE_BOUNDS),
        }
        options.update(gp_options or {})
        groups = _gp_groups(hyperparameters, layout)
        outputs = params
        if kinematics is not None:
            fk = np.asarray(kinematics.forward_kinematics(params[:, layout.goal]), dtype=float)
            if fk.shape != q.shape:
                raise SkillError(
                    f"kinematics.forward_kinematics returned shape {fk.shape}, expected {q.shape}"
                )
            outputs = np.hstack([params, fk])
            extra = list(range(layout.n_params, layout.n_params + 3))
            if groups == "shared":
                groups = {"shared": list(range(layout.n_params)), ENDPOINT_GROUP: extra}
            elif isinstance(groups, dict):
                if ENDPOINT_GROUP in groups:
                    raise SkillError(f"the group name {ENDPOINT_GROUP!r} is reserved")
                groups = {**groups, ENDPOINT_GROUP: extra}
        try:
            gp = make_gp(len(q), gp_kind, groups=groups, optimize=optimize, init=init, **options)
            gp.fit(q if ctx_cols.shape[1] == 0 else np.hstack([q, ctx_cols]), outputs)
        except GPError as exc:
            raise SkillError(f"cannot fit the skill's Gaussian process: {exc}") from exc
        except ValueError as exc:  # columns of the wrong length
            raise SkillError(f"the context columns do not fit the queries: {exc}") from exc
        ws = Workspace.fit(q, **dict(workspace_options or {}))
        template = _build_dmp(first, first.goal, first.weights, first.duration)
        object.__setattr__(template, "y0", _readonly(starts.mean(axis=0)))
        settings = {
            "hyperparameters": hyperparameters
            if isinstance(hyperparameters, str)
            else {k: list(v) for k, v in hyperparameters.items()},
            "gp_options": {k: v for k, v in options.items() if _jsonable(v)},
            "workspace_options": dict(workspace_options or {}),
            "gp": gp_kind,
        }
        return cls(
            layout=layout,
            gp=gp,
            workspace=ws,
            template=template,
            queries=q,
            parameters=params,
            starts=starts,
            endpoints=ends,
            query_kind=query_kind,
            max_goal_std_rad=max_goal_std_rad,
            max_relative_std=max_relative_std,
            demo_ids=demo_ids,
            settings=settings,
            kinematics=kinematics,
            endpoint_outputs=kinematics is not None,
            refine_steps=refine_steps,
            robot=record,
            context=context,
            context_columns=None if ctx_kind == "position" else ctx_cols,
            chart=chart,
            context_range=_fit_context_range(ctx_kind, ctx_keys, ctx_cols, chart),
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
        from gpdmp.core import rotation as rot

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
        arm = kwargs.get("robot")
        chart = None
        cols = None
        if ctx_kind == "position_yaw":
            cols = rot.yaw_to_cs(_demo_yaws(demos, arm))
        elif ctx_kind == "pose":
            rs = _demo_rotations(demos, arm)
            chart = rot.TangentChart.fit(rs)
            cols = chart.to_vector(rs)
        elif ctx_kind == "keys":
            cols = _demo_keys(demos, ctx_keys)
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

    @classmethod
    def from_database(cls, db: Any, *, query: QueryKind = "endpoint", **kwargs: Any) -> Skill:
        """Learn from every demonstration of a :class:`~gpdmp.learning.database.MovementDatabase`.

        ``db`` is an open database, the path of its SQLite file or a
        ``postgresql://`` URL; other arguments as in :meth:`from_demonstrations`.
        """
        if isinstance(db, (str, os.PathLike)):
            from gpdmp.learning.database import MovementDatabase, is_database_url

            if is_database_url(db):
                with MovementDatabase.open(db, readonly=True) as opened:
                    demos = opened.all()
                if len(demos) < 2:
                    raise SkillError(
                        f"the database holds {len(demos)} demonstrations; a skill needs 2"
                    )
                return cls.from_demonstrations(demos, query=query, **kwargs)
            if not Path(db).is_file():
                raise SkillError(f"database file {str(db)!r} does not exist")
            with MovementDatabase.open(db, readonly=True) as opened:
                demos = opened.all()
        else:
            demos = db.all()
        if len(demos) < 2:
            raise SkillError(f"the database holds {len(demos)} demonstrations; a skill needs 2")
        return cls.from_demonstrations(demos, query=query, **kwargs)

    # ------------------------------------------------------------------ thresholds
    def _update_prior(self) -> None:
        """The GP's prior deviation of every output (far from all data), for the thresholds."""
        q = self._gp_inputs()
        far = q.mean(axis=0) + 1e3 * (q.std(axis=0) + 1.0)
        try:
            self._prior_std = np.asarray(self.gp.predict(far, return_std=True)[1], dtype=float)
        except GPError:
            self._prior_std = np.full(self.gp.n_outputs, np.nan)
        prior = self._prior_std[self.layout.goal]
        # the relative refusal needs finite, positive limits; else every query is refused
        self._prior_ok = bool(np.all(np.isfinite(prior)) and np.all(prior > 0.0))

    def _gp_inputs(self) -> np.ndarray:
        """The GP's training inputs: the queries, then the context columns (if any)."""
        if self._ctx.shape[1] == 0:
            return self._queries
        return np.hstack([self._queries, self._ctx])

    @property
    def context_columns(self) -> np.ndarray:
        """The training context columns beyond the position (n, k) (a copy; k = 0 for
        a position skill)."""
        return self._ctx.copy()

    @property
    def goal_prior_std_rad(self) -> np.ndarray:
        """Prior (no-data) predictive deviation of each goal angle (D,), rad."""
        return self._prior_std[self._g].copy()

    def _limit(self, max_std: float | None) -> np.ndarray:
        """The refusal limits (D,), rad: always finite and positive, else the query is refused."""
        if max_std is not None:
            limit = float(max_std)
            if not 0.0 < limit < math.inf:
                raise SkillError(f"max_std must be a positive number of radians, got {max_std!r}")
            return np.full(self.layout.n_joints, limit)
        if self.max_goal_std_rad is not None:
            return np.full(self.layout.n_joints, self.max_goal_std_rad)
        if not self._prior_ok:
            raise UncertainQueryError(
                "the refusal limit cannot be computed: the GP's prior deviation of the goal "
                f"({self._prior_std[self._g].tolist()} rad) is not finite and positive "
                "(a damaged skill?); refusing the query (pass extrapolate=True to answer anyway)"
            )
        return self.max_relative_std * self._prior_std[self._g]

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
        t = _build_dmp(self._template, self._template.goal, self._template.weights, 1.0)
        object.__setattr__(t, "y0", _readonly(y0.copy()))
        return t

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
        x = np.asarray(target, dtype=float)
        if x.ndim == 2:
            return self.query_batch(  # type: ignore[return-value]
                x,
                extrapolate=extrapolate,
                max_std=max_std,
                start=start,
                refine=refine,
                yaw_rad=yaw_rad,
                quat_wxyz=quat_wxyz,
                context=context,
            )
        x = _checked_target(x)
        cols, yaws, rots = self._context_rows(1, yaw_rad, quat_wxyz, context, batch=False)
        inside = self.workspace.contains_point(x)
        if not inside and not extrapolate:
            d = float(self.workspace.signed_distance(x))
            raise OutsideWorkspaceError(
                f"target ({x[0]:.3f}, {x[1]:.3f}, {x[2]:.3f}) m is {d * 1000:.0f} mm outside the "
                "learned workspace (pass extrapolate=True to answer anyway)"
            )
        if cols is not None:
            ok = self._context_inside(cols, yaws, rots, extrapolate, x[None, :])
            inside = inside and bool(ok[0])
        xin = x if cols is None else np.concatenate([x, cols[0]])
        try:
            mean, std = self.gp.predict_one(xin, return_std=True)
        except GPError as exc:
            raise SkillError(f"the skill cannot answer this target: {exc}") from exc
        gstd = std[self._g]
        if not extrapolate:
            limit = self._limit(max_std)
            if (gstd > limit).any():
                j = int(np.argmax(gstd / limit))
                raise UncertainQueryError(
                    f"target ({x[0]:.3f}, {x[1]:.3f}, {x[2]:.3f}) m: predictive deviation of "
                    f"the goal angle {self.layout.joint_names[j]} {gstd[j]:.3g} rad is above the "
                    f"threshold {limit[j]:.3g} rad (pass extrapolate=True to answer anyway)"
                )
        d, n = self._nd
        weights = mean[self._wsl].reshape(d, n).T
        goal = mean[self._g]
        endpoint = mean[self._ecols] if self.endpoint_outputs else None
        refined = self._refining(refine)
        if refined:
            aim = endpoint if self.query_kind != "endpoint" and endpoint is not None else x
            if self._pose_refining():
                goal = self._pose_refine(goal[None], aim[None], yaws, rots)[0]
            else:
                goal = refine_goals(self.kinematics, goal, aim, self.refine_steps)  # type: ignore[arg-type]
            if not np.all(np.isfinite(goal)):
                raise SkillError("the kinematic refinement gave a non-finite goal")
        template = self._template if start is None else self._template_for(start)
        dmp = _build_dmp(template, goal, weights, mean[self._dur])
        yaw_out, quat_out, cov, hstd = self._hand_answer(goal, gstd)
        return SkillQuery(
            x,
            dmp,
            gstd,
            std[self._wsl].reshape(d, n).T,
            float(std[self._dur]),
            inside,
            endpoint,
            refined,
            None if cols is None else cols[0],
            yaw_out,
            quat_out,
            cov,
            hstd,
        )

    # ------------------------------------------------------------------ context
    def _context_rows(
        self,
        n: int,
        yaw_rad: Any | None,
        quat_wxyz: Any | None,
        context: Any | None,
        *,
        batch: bool = True,
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """(context columns (n, k), wanted yaws (n,), wanted rotations (n, 3, 3)) of a query.

        None for what the skill's context does not use; a SkillError for a
        missing or unexpected value.
        """
        from gpdmp.core import rotation as rot

        kind = self.context
        given = [
            name
            for name, v in (("yaw_rad", yaw_rad), ("quat_wxyz", quat_wxyz), ("context", context))
            if v is not None
        ]
        if kind == "position":
            if given:
                raise SkillError(
                    f"this skill was learned from positions only; it takes no {given[0]} "
                    "(learn it with context='position_yaw' or 'pose' to reach an orientation)"
                )
            return None, None, None
        if kind == "keys":
            if yaw_rad is not None or quat_wxyz is not None:
                raise SkillError(
                    f"this skill's context is the metadata keys {list(self.context_keys)}; "
                    "it takes no orientation"
                )
            if context is None:
                raise SkillError(f"this skill needs context= values for {list(self.context_keys)}")
            if isinstance(context, Mapping):
                missing = [k for k in self.context_keys if k not in context]
                extra = [k for k in context if k not in self.context_keys]
                if missing or extra:
                    raise SkillError(
                        f"context: missing keys {missing}, unknown keys {extra}; the skill's "
                        f"keys are {list(self.context_keys)}"
                    )
                context = [context[k] for k in self.context_keys]
            try:
                c = np.asarray(context, dtype=float)
            except (TypeError, ValueError):
                raise SkillError(f"context values must be numbers, got {context!r}") from None
            k = len(self.context_keys)
            c = c.reshape(1, k) if c.shape == (k,) and not (batch and n != 1) else c
            if c.shape != (n, k) or not np.all(np.isfinite(c)):
                raise SkillError(
                    f"context must be {k} finite numbers per target ({list(self.context_keys)}), "
                    f"got shape {np.shape(context)}"
                )
            return c, None, None
        if context is not None:
            raise SkillError(f"a {kind!r} skill takes yaw_rad or quat_wxyz, not context=")
        if yaw_rad is not None and quat_wxyz is not None:
            raise SkillError("give the orientation as yaw_rad or quat_wxyz, not both")
        if yaw_rad is None and quat_wxyz is None:
            raise SkillError(
                f"this skill was learned with the context {kind!r}: the query needs the hand's "
                "orientation (yaw_rad=... or quat_wxyz=...)"
            )
        yaws = rots = None
        if yaw_rad is not None:
            y = np.asarray(yaw_rad, dtype=float).reshape(-1)
            if y.shape != (n,) or not np.all(np.isfinite(y)):
                raise SkillError(f"yaw_rad must be {n} finite angle(s) in rad, got {yaw_rad!r}")
            yaws = rot.wrap_angle(y)
            if kind == "pose":
                rots = rot.top_grasp(yaws)
        else:
            q = (
                np.asarray(quat_wxyz, dtype=float).reshape(-1, 4)
                if np.size(quat_wxyz) % 4 == 0
                else None
            )
            if q is None or q.shape != (n, 4):
                raise SkillError(f"quat_wxyz must be {n} quaternion(s) (w, x, y, z)")
            rots = rot.to_matrix(q)  # RotationError (a GpdmpError) for a zero or NaN quaternion
            yaws = np.asarray(rot.yaw_of(rots), dtype=float).reshape(n)
        if kind == "position_yaw":
            return rot.yaw_to_cs(yaws).reshape(n, 2), yaws, rots
        return np.asarray(self.chart.to_vector(rots), dtype=float).reshape(n, 3), yaws, rots

    def _context_inside(
        self,
        cols: np.ndarray,
        yaws: np.ndarray | None,
        rots: np.ndarray | None,
        extrapolate: bool,
        x: np.ndarray,
    ) -> np.ndarray:
        """Whether each query's context is inside the demonstrated range (n,); raises
        OutsideWorkspaceError for the first outside one unless ``extrapolate``."""
        r = self.context_range
        if r is None:
            return np.ones(len(cols), dtype=bool)
        if r.kind == "position_yaw":
            out = r.yaw_outside_rad(yaws)
        elif r.kind == "pose":
            out = r.angle_outside_rad(rots)
        else:
            out = r.columns_outside(cols)
        out = np.asarray(out, dtype=float).reshape(len(cols))
        ok = out <= 0.0
        if not extrapolate and not ok.all():
            i = int(np.argmax(~ok))
            p = x[i]
            where = f"target ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m"
            if len(cols) > 1:
                where = f"{int((~ok).sum())} of {len(cols)} targets; #{i}, {where}"
            if r.kind in ("position_yaw", "pose"):
                what = (
                    f"yaw {math.degrees(float(yaws[i])):.1f} deg is "
                    f"{math.degrees(float(out[i])):.1f} deg"
                )
                if r.kind == "pose":
                    what = (
                        f"orientation (yaw {math.degrees(float(yaws[i])):.1f} deg) is "
                        f"{math.degrees(float(out[i])):.1f} deg"
                    )
            else:
                what = f"context {cols[i].tolist()} is {float(out[i]):.3g}"
            raise OutsideWorkspaceError(
                f"{where}: the {what} outside the demonstrated range ({r.describe()}) "
                "(pass extrapolate=True to answer anyway)"
            )
        return ok

    def _pose_refining(self) -> bool:
        return self.context in ("position_yaw", "pose") and hasattr(self.kinematics, "tip_pose")

    def _pose_refine(
        self, goals: np.ndarray, aims: np.ndarray, yaws: np.ndarray | None, rots: np.ndarray | None
    ) -> np.ndarray:
        """Pose IK from each GP goal to the wanted position and orientation (the refinement)."""
        from gpdmp.core import rotation as rot
        from gpdmp.errors import RobotError
        from gpdmp.robot.ik import solve_pose_ik

        kin = self.kinematics
        out = np.empty_like(goals)
        for i, (g, p) in enumerate(zip(goals, aims, strict=True)):
            if self.context == "pose":
                want = rots[i]  # type: ignore[index]
            else:  # the predicted tool frame, turned about the vertical to the wanted yaw
                have = np.asarray(kin.tip_pose(g), dtype=float)[:3, :3]  # type: ignore[union-attr]
                turn = float(rot.yaw_difference(yaws[i], rot.yaw_of(have)))  # type: ignore[index]
                want = rot.from_yaw(turn) @ have
            try:
                out[i] = solve_pose_ik(kin, p, want, q0=g)
            except RobotError as exc:
                raise SkillError(f"the pose refinement failed: {exc}") from exc
        return out

    def _hand_answer(
        self, goal: np.ndarray, gstd: np.ndarray
    ) -> tuple[float | None, np.ndarray | None, np.ndarray | None, float | None]:
        """(tool yaw, quaternion, hand covariance, hand deviation) at a goal, by the kinematics."""
        kin = self.kinematics
        if kin is None:
            return None, None, None, None
        from gpdmp.core import rotation as rot
        from gpdmp.core.uncertainty import hand_covariance

        yaw = quat = None
        if hasattr(kin, "tip_pose"):
            r = np.asarray(kin.tip_pose(goal), dtype=float)[:3, :3]
            yaw = float(rot.yaw_of(r))
            quat = np.asarray(rot.to_quaternion(r), dtype=float)
        try:
            cov = np.asarray(hand_covariance(kin, goal, gstd), dtype=float)
        except GpdmpError:
            return yaw, quat, None, None
        scales = self.hand_scales
        if scales is not None:
            cov = _scale_eigen(cov, scales)
        hstd = float(np.sqrt(max(float(np.linalg.eigvalsh(cov)[-1]), 0.0)))
        return yaw, quat, cov, hstd

    def _refining(self, refine: bool | None) -> bool:
        """Whether to refine, checking that the skill can."""
        do = self.refine if refine is None else bool(refine)
        if do and self.kinematics is None:
            raise SkillError(
                "the kinematic refinement needs a kinematic model: build the skill with "
                "kinematics=... (e.g. gpdmp.robot.hoap3.HOAP3()) or set skill.kinematics"
            )
        if do and self.query_kind != "endpoint" and not self.endpoint_outputs:
            raise SkillError(
                "refining a skill learned from camera-seen endpoints needs its GP to predict "
                "the true endpoint: build it with kinematics=..."
            )
        return do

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
        x = _checked_targets(targets)
        cols, yaws, rots = self._context_rows(len(x), yaw_rad, quat_wxyz, context)
        dist = self.workspace.signed_distance(x)
        inside = dist <= 0.0
        if not extrapolate and not inside.all():
            i = int(np.argmax(~inside))
            raise OutsideWorkspaceError(
                f"{int((~inside).sum())} of {len(x)} targets are outside the learned workspace, "
                f"the first (#{i}) by {dist[i] * 1000:.0f} mm (pass extrapolate=True)"
            )
        xin = x
        if cols is not None:
            inside = inside & self._context_inside(cols, yaws, rots, extrapolate, x)
            xin = np.hstack([x, cols])
        try:
            mean, std = self.gp.predict(xin, return_std=True)
        except GPError as exc:
            raise SkillError(f"the skill cannot answer these targets: {exc}") from exc
        return self._batch(
            x, mean, std, inside, dist, extrapolate, max_std, start, refine, yaws, rots
        )

    def _batch(
        self,
        x: np.ndarray,
        mean: np.ndarray,
        std: np.ndarray,
        inside: np.ndarray,
        dist: np.ndarray,
        extrapolate: bool,
        max_std: float | None,
        start: Any | None,
        refine: bool | None = None,
        yaws: np.ndarray | None = None,
        rots: np.ndarray | None = None,
    ) -> SkillBatch:
        goal, weights, duration = self.layout.unpack(mean)
        gstd, wstd, dstd = self.layout.unpack(std)
        if not extrapolate and len(x):
            limit = self._limit(max_std)
            bad = np.any(gstd > limit, axis=1)
            if bad.any():
                i = int(np.argmax(bad))
                j = int(np.argmax(gstd[i] / limit))
                raise UncertainQueryError(
                    f"{int(bad.sum())} of {len(x)} targets are too uncertain; target #{i}: "
                    f"deviation of the goal angle {self.layout.joint_names[j]} {gstd[i, j]:.3g} rad "
                    f"is above the threshold {limit[j]:.3g} rad (pass extrapolate=True)"
                )
        endpoints = mean[:, self._ecols] if self.endpoint_outputs else None
        refined = self._refining(refine)
        if refined and len(x):
            aim = endpoints if self.query_kind != "endpoint" and endpoints is not None else x
            if self._pose_refining() and (yaws is not None or rots is not None):
                goal = self._pose_refine(goal, aim, yaws, rots)
            else:
                goal = refine_goals(self.kinematics, goal, aim, self.refine_steps)  # type: ignore[arg-type]
            if not np.all(np.isfinite(goal)):
                raise SkillError("the kinematic refinement gave a non-finite goal")
        template = self._template_for(start)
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
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
            raise SkillError(f"rate must be a positive number of Hz, got {rate!r}")
        answer = self.query(target, extrapolate=extrapolate, max_std=max_std, start=start)
        traj = answer.dmp.trajectory(1.0 / rate, t_end=t_end)
        if not np.all(np.isfinite(traj.y)):
            raise SkillError("the predicted DMP gives a non-finite trajectory (overflow)")
        return traj.t, traj.y

    # ------------------------------------------------------------------ LOO
    def loo(self, *, refine: bool | None = None) -> SkillBatch:
        """Leave-one-out predictions at the training queries, closed form (R&W eq. 5.12).

        Hyperparameters and preprocessing are held at their full-data values. The
        deviations include the noise (those of a held-out observation). ``refine``
        as in :meth:`query` (the refinement aims at the left-out query, or at the
        left-out prediction of the true endpoint for a camera-trained skill).
        """
        try:
            res = self.gp.loo()
        except GPError as exc:
            raise SkillError(f"leave-one-out failed: {exc}") from exc
        x = self._queries
        dist = self.workspace.signed_distance(x)
        yaws, rots = self._training_orientations()
        return self._batch(
            x, res.mean, res.std, dist <= 0, dist, True, None, None, refine, yaws, rots
        )

    def _training_orientations(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The demonstrations' yaws (n,) and rotations (n, 3, 3) from the context columns."""
        from gpdmp.core import rotation as rot

        if self.context == "position_yaw":
            return np.asarray(rot.cs_to_yaw(self._ctx), dtype=float), None
        if self.context == "pose":
            rots = self.chart.to_rotation(self._ctx)
            return np.asarray(rot.yaw_of(rots), dtype=float), rots
        return None, None

    def demo_context(self, demos: Iterable[Any]) -> np.ndarray:
        """The context columns (n, k) of demonstrations, as this skill computes them.

        From each demonstration's metadata (``final_yaw_rad``, ``final_quat_wxyz`` or
        the skill's keys), or from the final posture through the skill's kinematics
        when it has ``tip_pose``; (n, 0) for a position skill.
        """
        from gpdmp.core import rotation as rot

        demos = list(demos)
        arm = self.kinematics if hasattr(self.kinematics, "tip_pose") else None
        if self.context == "position_yaw":
            return np.asarray(rot.yaw_to_cs(_demo_yaws(demos, arm)), dtype=float).reshape(-1, 2)
        if self.context == "pose":
            return np.asarray(
                self.chart.to_vector(_demo_rotations(demos, arm)), dtype=float
            ).reshape(-1, 3)
        if self.context == "keys":
            return _demo_keys(demos, self.context_keys)
        return np.zeros((len(demos), 0))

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
        demos = list(demos)
        if not demos:
            return self.n_demos
        names = self.layout.joint_names
        opts = dict(self.settings.get("dmp_options", {}))
        opts.setdefault("integrator", self._template.integrator)
        opts.setdefault("alpha_z", self._template.alpha_z)
        opts.setdefault("beta_z", self._template.beta_z)
        opts.setdefault("alpha_x", self._template.alpha_x)
        dmps, queries, ends, ids = [], [], [], []
        for d in demos:
            if (
                d.joint_names is not None
                and tuple(d.joint_names) != names
                and not all(n.startswith("joint_") for n in names)
            ):
                raise SkillError(
                    f"demonstration {d.id} has joints {d.joint_names}, the skill {names}"
                )
            q = _demo_query(d, self.query_kind)
            queries.append(q)
            ends.append(
                _demo_query(d, "endpoint") if getattr(d, "endpoint", None) is not None else q
            )
            dmps.append(_fit_demo(d, self.layout.n_basis, opts))
            ids.append(d.id)
        cols = None if self.context == "position" else self.demo_context(demos)
        return self.add_dmps(
            np.stack(queries), dmps, endpoints=np.stack(ends), demo_ids=ids, context_columns=cols
        )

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
        q = _checked_targets(queries)
        k = self._ctx.shape[1]
        if k:
            if context_columns is None:
                raise SkillError(
                    f"this skill's context is {self.context!r}: add_dmps needs context_columns"
                )
            new_cols = np.asarray(context_columns, dtype=float)
            if new_cols.shape != (len(q), k) or not np.all(np.isfinite(new_cols)):
                raise SkillError(
                    f"context_columns must be finite with shape ({len(q)}, {k}), "
                    f"got {new_cols.shape}"
                )
        elif context_columns is not None and np.size(context_columns):
            raise SkillError("a position skill takes no context_columns")
        dmps = list(dmps)
        if len(dmps) != len(q):
            raise SkillError(f"got {len(q)} queries but {len(dmps)} DMPs")
        t = self._template
        for i, d in enumerate(dmps):
            if (d.alpha_z, d.beta_z, d.alpha_x, d.integrator) != (
                t.alpha_z,
                t.beta_z,
                t.alpha_x,
                t.integrator,
            ):
                raise SkillError(f"dmps[{i}] has other gains or integrator than the skill")
        params = np.stack([self.layout.pack(d) for d in dmps])
        _check_parameters(params, np.stack([d.y0 for d in dmps]), self.layout)
        ends = q.copy() if endpoints is None else _checked_targets(endpoints)
        _check_positions(q, "the queries")
        _check_positions(ends, "the endpoints")
        outputs = params
        if self.endpoint_outputs:
            fk = (
                np.asarray(self.kinematics.forward_kinematics(params[:, self._g]), dtype=float)
                if self.kinematics is not None
                else ends
            )
            outputs = np.hstack([params, fk])
        try:
            self.gp.add(q if not k else np.hstack([q, new_cols]), outputs)
        except GPError as exc:
            raise SkillError(f"cannot add to the skill's Gaussian process: {exc}") from exc
        if k:
            self._ctx = np.vstack([self._ctx, new_cols])
            self.context_range = _fit_context_range(
                self.context, self.context_keys, self._ctx, self.chart
            )
        self._queries = np.vstack([self._queries, q])
        self._parameters = np.vstack([self._parameters, params])
        self._starts = np.vstack([self._starts, np.stack([d.y0 for d in dmps])])
        self._endpoints = np.vstack([self._endpoints, ends])
        self.demo_ids.extend(demo_ids if demo_ids is not None else [None] * len(q))
        template = _build_dmp(t, t.goal, t.weights, t.duration)
        object.__setattr__(template, "y0", _readonly(self._starts.mean(axis=0)))
        self._template = template
        self.workspace = self.workspace.refit(self._queries)
        return self.n_demos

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
        other = SkillRobot.from_arm(arm)
        names = self.layout.joint_names
        mine = self.robot or SkillRobot(None, names, None)
        if self.robot is not None and self.robot.name is not None:
            who = f"the robot {self.robot.name!r}"
        else:
            who = "a robot"
        them = f"the robot {other.name!r}" if other.name is not None else "the robot"
        if len(other.joint_names) != len(names):
            raise SkillError(
                f"the skill was learned for {who} with {len(names)} joints "
                f"({', '.join(names)}); {them} has {len(other.joint_names)} "
                f"({', '.join(other.joint_names)})"
            )
        generic = self.robot is None and names == _generic_names(len(names))
        if not generic and other.joint_names != names:
            raise SkillError(
                f"the skill was learned for {who} with the joints {', '.join(names)}; "
                f"{them} has the joints {', '.join(other.joint_names)}"
            )
        if (
            mine.description_hash is not None
            and other.description_hash is not None
            and mine.description_hash != other.description_hash
        ):
            raise SkillError(
                f"the skill was learned for {who} whose kinematic description has the hash "
                f"{mine.description_hash[:12]}...; {them} has {other.description_hash[:12]}... "
                "(same joint names, different kinematics: another arm, tip or limits)"
            )

    def copy(self) -> Skill:
        """An independent copy (e.g. to fantasize demonstrations)."""
        new = copy.copy(self)
        new.gp = copy.deepcopy(self.gp)
        new._template = _build_dmp(
            self._template, self._template.goal, self._template.weights, self._template.duration
        )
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
        if int(k) < 0:
            raise SkillError(f"k must be >= 0, got {k}")
        k = int(k)
        width = self._ctx.shape[1]
        if not width:
            cand = (
                self.workspace.grid(spacing_m)
                if candidates is None
                else _checked_targets(candidates)
            )
        elif candidates is None:
            grid = self.workspace.grid(spacing_m)
            ctx = self._context_samples(int(n_context))
            cand = np.hstack([np.repeat(grid, len(ctx), axis=0), np.tile(ctx, (len(grid), 1))])
        else:
            cand = np.asarray(candidates, dtype=float)
            if cand.ndim != 2 or cand.shape[1] != 3 + width or not np.all(np.isfinite(cand)):
                raise SkillError(
                    f"candidates of a {self.context!r} skill must be finite rows (c, {3 + width}): "
                    "position then context columns"
                )
        if len(cand) == 0:
            raise SkillError("no candidate targets")
        k = min(k, len(cand))
        cols = self.gp.group_columns
        names = list(cols) if groups is None else list(groups)
        unknown = set(names) - set(cols)
        if unknown:
            raise SkillError(f"unknown GP groups {sorted(unknown)}; the skill has {sorted(cols)}")
        rep = np.array([cols[n][0] for n in names])  # one column per group: same variance
        gp = copy.deepcopy(self.gp)
        prior = self._prior_std[rep] ** 2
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
        return (cand[idx], idx) if return_indices else cand[idx]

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
        from gpdmp.core import rotation as rot
        from gpdmp.core.uncertainty import hand_covariance

        if self.kinematics is None:
            raise SkillError("calibrate_hand needs the skill's kinematics (skill.kinematics)")
        demos = list(demos)
        if len(demos) < int(min_demos):
            raise SkillError(
                f"calibrate_hand needs at least {min_demos} held-out demonstrations, "
                f"got {len(demos)}"
            )
        x = np.stack([_demo_query(d, "endpoint") for d in demos])
        cols = self.demo_context(demos)
        kw: dict[str, Any] = {}
        if self.context == "position_yaw":
            kw["yaw_rad"] = np.asarray(rot.cs_to_yaw(cols))
        elif self.context == "pose":
            kw["quat_wxyz"] = rot.to_quaternion(self.chart.to_rotation(cols))
        elif self.context == "keys":
            kw["context"] = cols
        b = self.query_batch(x, extrapolate=True, refine=False, **kw)
        err = np.asarray(self.kinematics.forward_kinematics(b.goals_rad), dtype=float) - x
        cov = np.asarray(hand_covariance(self.kinematics, b.goals_rad, b.goal_std_rad))
        w, v = np.linalg.eigh(cov)
        z = np.einsum("nij,ni->nj", v, err) / np.sqrt(np.maximum(w, 1e-30))
        k = np.mean(z**2, axis=0)
        if not np.all(np.isfinite(k)) or not np.all(k > 0):
            raise SkillError(f"calibrate_hand: the factors {k.tolist()} are not positive")
        self.settings["hand_calibration"] = [float(v) for v in k]
        return k

    def _context_samples(self, m: int) -> np.ndarray:
        """``m`` context rows spread over the demonstrated range (m, k)."""
        from gpdmp.core import rotation as rot

        m = max(1, m)
        r = self.context_range
        if self.context == "position_yaw" and r is not None:
            half = min(r.half_span_rad - r.margin_rad, math.pi)
            yaws = r.center_rad + np.linspace(-half, half, m, endpoint=half < math.pi)
            return np.asarray(rot.yaw_to_cs(yaws), dtype=float).reshape(-1, 2)
        # pose / keys: demonstrated context rows, evenly spread along the first column
        order = np.argsort(self._ctx[:, 0], kind="stable")
        pick = order[np.unique(np.linspace(0, len(order) - 1, m).round().astype(int))]
        return self._ctx[pick]

    def context_description(self, row: Any) -> str:
        """A query row's context in words: the yaw (deg), the quaternion or the key values."""
        from gpdmp.core import rotation as rot

        c = np.asarray(row, dtype=float).reshape(-1)[3:]
        if self.context == "position_yaw":
            return f"yaw {math.degrees(float(rot.cs_to_yaw(c))):.1f} deg"
        if self.context == "pose":
            r = self.chart.to_rotation(c)
            q = rot.to_quaternion(r)
            return f"yaw {math.degrees(float(rot.yaw_of(r))):.1f} deg, quat " + " ".join(
                f"{v:.4f}" for v in q
            )
        if self.context == "keys":
            return ", ".join(f"{k}={v:.4g}" for k, v in zip(self.context_keys, c, strict=True))
        return ""

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Save to a folder ``path`` (``skill.json``, ``data.npz``, ``gp.npz``); no pickle.

        The folder is written under a temporary name and moved into place, so an
        existing skill is replaced whole or not at all. A non-empty folder that is
        not a saved skill is never overwritten.
        """
        path = Path(path)
        if path.exists():
            if not path.is_dir() or (any(path.iterdir()) and not (path / "skill.json").is_file()):
                raise SkillError(f"{str(path)!r} exists and is not a saved gpdmp skill")
        parent = path.parent if str(path.parent) else Path(".")
        parent.mkdir(parents=True, exist_ok=True)
        tmp = make_temp_dir(parent, path.name)
        old: Path | None = None
        try:
            meta = {
                "format": _MAGIC,
                "version": SKILL_FORMAT_VERSION,
                "layout": self.layout.to_dict(),
                "query_kind": self.query_kind,
                "max_goal_std_rad": self.max_goal_std_rad,
                "max_relative_std": self.max_relative_std,
                "endpoint_outputs": self.endpoint_outputs,
                "refine": self.refine,
                "refine_steps": self.refine_steps,
                "demo_ids": self.demo_ids,
                "settings": self.settings,
                "template": self._template.to_dict(),
                "workspace": self.workspace.to_dict(),
                "robot": None if self.robot is None else self.robot.to_dict(),
            }
            data = {
                "queries": self._queries,
                "parameters": self._parameters,
                "starts": self._starts,
                "endpoints": self._endpoints,
                "start": self._template.y0,
            }
            if self.context != "position":  # position skills keep the earlier layout
                meta["context"] = {
                    "kind": self.context,
                    "keys": list(self.context_keys),
                    "chart": None if self.chart is None else self.chart.to_dict(),
                    "range": None if self.context_range is None else self.context_range.to_dict(),
                }
                data["context"] = self._ctx
            gp_arrays = self.gp.npz_arrays()
            meta = json.loads(json.dumps(meta))  # the form it has when read back
            meta[HASH_KEY] = content_hash(meta, data, gp_arrays)
            with atomic_write(tmp / "data.npz", "wb", error_cls=SkillError) as fh:
                np.savez(fh, **data)
            GaussianProcess._save_npz(tmp / "gp.npz", gp_arrays)
            atomic_write_text(tmp / "skill.json", json.dumps(meta, indent=1), error_cls=SkillError)
            if path.exists():
                old = make_temp_dir(parent, path.name, ".old")
                os.replace(path, old / "skill")
            os.replace(tmp, path)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            if old is not None:
                # the final rename failed: put the previous skill back where it was
                if (old / "skill").exists() and not path.exists():
                    with contextlib.suppress(OSError):
                        os.replace(old / "skill", path)
                if not (old / "skill").exists():
                    shutil.rmtree(old, ignore_errors=True)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return path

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
        path = Path(path)
        where = str(path)
        if not (path / "skill.json").is_file():
            raise SkillError(f"{where!r} is not a saved gpdmp skill (no skill.json)")
        meta = load_json(
            path / "skill.json", error_cls=SkillError, what="skill.json", allow_nan=True
        )
        if not isinstance(meta, dict) or meta.get("format") != _MAGIC:
            raise SkillError(f"{where!r} is not a saved gpdmp skill")
        version = meta.get("version")
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise SkillError(f"{where!r}: skill.json has an invalid version {version!r}")
        if version > SKILL_FORMAT_VERSION:
            raise SkillError(
                f"skill format version {version} is newer than this gpdmp's "
                f"({SKILL_FORMAT_VERSION})"
            )
        try:
            arrays = load_npz(
                path / "data.npz",
                SkillError,
                "gpdmp skill data file",
                required=("queries", "parameters", "starts", "endpoints", "start"),
            )
            gp_arrays = load_npz(
                path / "gp.npz", SkillError, "saved gpdmp Gaussian process", required=("meta",)
            )
        except OSError as exc:
            raise SkillError(f"{where!r} is an incomplete or damaged skill: {exc}") from exc
        stored = meta.get(HASH_KEY)
        if stored is not None:
            if not isinstance(stored, str) or stored != content_hash(meta, arrays, gp_arrays):
                raise SkillError(
                    f"skill file {where!r} was modified or damaged (hash mismatch): "
                    "skill.json, data.npz or gp.npz changed after it was saved"
                )
        try:
            _validate_meta(meta)
            lay = meta["layout"]
            layout = ParameterLayout(lay["n_joints"], lay["n_basis"], tuple(lay["joint_names"]))
            _validate_data(arrays, layout, meta)
            gp = gp_from_npz_arrays(gp_arrays, str(path / "gp.npz"))
            base = DMP.from_dict(meta["template"])
            if (base.n_dims, base.n_basis) != (layout.n_joints, layout.n_basis):
                raise SkillError("the template DMP does not match the layout")
            template = _build_dmp(base, base.goal, base.weights, base.duration)
            object.__setattr__(template, "y0", _readonly(arrays["start"]))
            skill = cls(
                layout=layout,
                gp=gp,
                workspace=Workspace.from_dict(meta["workspace"]),
                template=template,
                queries=arrays["queries"],
                parameters=arrays["parameters"],
                starts=arrays["starts"],
                endpoints=arrays["endpoints"],
                query_kind=meta["query_kind"],
                max_goal_std_rad=meta["max_goal_std_rad"],
                max_relative_std=float(meta.get("max_relative_std", DEFAULT_MAX_RELATIVE_STD)),
                demo_ids=meta["demo_ids"],
                settings=meta["settings"],
                kinematics=kinematics,
                endpoint_outputs=bool(meta.get("endpoint_outputs", False)),
                refine=bool(meta.get("refine", False)) and kinematics is not None,
                refine_steps=int(meta.get("refine_steps", DEFAULT_REFINE_STEPS)),
                robot=None if meta.get("robot") is None else SkillRobot.from_dict(meta["robot"]),
                **_load_context(meta, arrays),
            )
        except (KeyError, TypeError, ValueError, OSError, AttributeError) as exc:
            if isinstance(exc, GpdmpError):
                raise SkillError(f"{where!r}: {exc}") from exc
            raise SkillError(f"{where!r} is an incomplete or damaged skill: {exc}") from exc
        n_out = layout.n_params + (3 if skill.endpoint_outputs else 0)
        if gp.n_outputs != n_out or gp.n_train != len(skill._queries):
            raise SkillError(f"{where!r}: the GP does not match the skill's data")
        Y = gp._Y
        if not (
            np.array_equal(gp._X, skill._gp_inputs())
            and np.array_equal(Y[:, : layout.n_params], skill._parameters)
        ):
            raise SkillError(f"{where!r}: the GP's training data differ from the skill's data")
        if not skill._prior_ok:
            raise SkillError(
                f"{where!r}: the GP's prior deviation of the goal "
                f"{skill._prior_std[layout.goal].tolist()} rad is not finite and positive, "
                "so the uncertainty refusal cannot work (a damaged skill)"
            )
        return skill

    def __repr__(self) -> str:
        return (
            f"Skill({self.n_demos} demonstrations, {self.layout.n_joints} joints x "
            f"{self.layout.n_basis} basis functions, query={self.query_kind!r}, {self.workspace!r})"
        )


def content_hash(
    meta: Mapping[str, Any], data: Mapping[str, np.ndarray], gp_arrays: Mapping[str, np.ndarray]
) -> str:
    """The sha256 (hex) of a saved skill: skill.json without its hash, then every array.

    Canonical order: skill.json as ``json.dumps(sort_keys=True)`` without
    :data:`HASH_KEY`, then the arrays of ``data.npz`` and of ``gp.npz``, each sorted by
    name, each as its name, dtype, shape and C-order bytes.
    """
    h = hashlib.sha256(b"gpdmp-skill-hash-v1\0skill.json\0")
    body = {k: v for k, v in meta.items() if k != HASH_KEY}
    h.update(json.dumps(body, sort_keys=True, separators=(",", ":")).encode("utf-8"))
    for fname, arrs in (("data.npz", data), ("gp.npz", gp_arrays)):
        h.update(f"\0{fname}\0{len(arrs)}\0".encode())
        for name in sorted(arrs):
            a = np.asarray(arrs[name])
            h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
            flat = np.ascontiguousarray(a).reshape(-1)
            h.update(memoryview(flat.view(np.uint8)))
    return h.hexdigest()


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_pos(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < math.inf


def _validate_meta(meta: Mapping[str, Any]) -> None:
    """Types and ranges of skill.json's fields (SkillError naming the first bad one)."""

    def bad(key: str, value: Any, want: str) -> SkillError:
        return SkillError(f"skill.json: {key!r} must be {want}, got {value!r}"[:300])

    lay = meta["layout"]
    if not isinstance(lay, dict):
        raise bad("layout", lay, "an object")
    for key in ("n_joints", "n_basis"):
        if not _is_int(lay.get(key)) or not 1 <= lay[key] <= 10_000:
            raise bad(f"layout.{key}", lay.get(key), "an integer in 1..10000")
    names = lay.get("joint_names")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise bad("layout.joint_names", names, "a list of names")
    if meta["query_kind"] not in ("endpoint", "camera_endpoint"):
        raise bad("query_kind", meta["query_kind"], "'endpoint' or 'camera_endpoint'")
    v = meta["max_goal_std_rad"]
    if v is not None and not _is_pos(v):
        raise bad("max_goal_std_rad", v, "null or a positive finite number (rad)")
    v = meta.get("max_relative_std", DEFAULT_MAX_RELATIVE_STD)
    if not _is_pos(v):
        raise bad("max_relative_std", v, "a positive finite number")
    for key in ("endpoint_outputs", "refine"):
        if not isinstance(meta.get(key, False), bool):
            raise bad(key, meta.get(key), "true or false")
    v = meta.get("refine_steps", DEFAULT_REFINE_STEPS)
    if not _is_int(v) or not 1 <= v <= 1000:
        raise bad("refine_steps", v, "an integer in 1..1000")
    ids = meta["demo_ids"]
    if not isinstance(ids, list) or not all(i is None or _is_int(i) for i in ids):
        raise bad("demo_ids", ids, "a list of integers or nulls")
    for key in ("settings", "template", "workspace"):
        if not isinstance(meta[key], dict):
            raise bad(key, meta[key], "an object")


def _validate_data(
    arrays: Mapping[str, np.ndarray], layout: ParameterLayout, meta: Mapping[str, Any]
) -> None:
    """Shapes, finiteness and plausibility of data.npz (SkillError naming the fault)."""
    q = arrays["queries"]
    n = q.shape[0] if q.ndim == 2 else -1
    d, p = layout.n_joints, layout.n_params
    shapes = {
        "queries": (n, 3),
        "parameters": (n, p),
        "starts": (n, d),
        "endpoints": (n, 3),
        "start": (d,),
    }
    for key, shape in shapes.items():
        a = arrays[key]
        if a.dtype.kind != "f" or a.shape != shape or n < 2:
            raise SkillError(
                f"data.npz: {key!r} must be a float array of shape {shape} (n >= 2), "
                f"got {a.dtype} {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise SkillError(f"data.npz: {key!r} contains NaN or inf")
    if len(meta["demo_ids"]) != n:
        raise SkillError(f"skill.json: {len(meta['demo_ids'])} demo_ids for {n} demonstrations")
    _check_positions(q, "data.npz: the queries")
    _check_positions(arrays["endpoints"], "data.npz: the endpoints")
    _check_parameters(arrays["parameters"], arrays["starts"], layout, "data.npz: demonstration")
    if not np.all(np.abs(arrays["start"]) <= MAX_ANGLE_RAD):
        raise SkillError(f"data.npz: the start posture is beyond +-{MAX_ANGLE_RAD:g} rad")


def _scale_eigen(cov: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """``cov`` (..., 3, 3) with its eigenvalues (ascending) multiplied by ``scales`` (3,)."""
    w, v = np.linalg.eigh(cov)
    return np.einsum("...ij,...j,...kj->...ik", v, np.maximum(w, 0.0) * scales, v)


def _load_context(meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """The context arguments of a loaded skill (a skill saved without one: ``"position"``)."""
    from gpdmp.core import rotation as rot

    ctx = meta.get("context")
    if ctx is None:
        if "context" in arrays:
            raise SkillError("data.npz has context columns but skill.json no context")
        return {}
    if not isinstance(ctx, dict):
        raise SkillError("skill.json: 'context' must be an object")
    kind = ctx.get("kind")
    context: Any = list(ctx.get("keys") or []) if kind == "keys" else kind
    _context_spec(context)
    cols = arrays.get("context")
    if cols is None or cols.dtype.kind != "f" or cols.ndim != 2:
        raise SkillError("data.npz: the context columns are missing or not a 2-D float array")
    chart = None if ctx.get("chart") is None else rot.TangentChart.from_dict(ctx["chart"])
    rng = None if ctx.get("range") is None else ContextRange.from_dict(ctx["range"])
    if rng is None or rng.kind != kind:
        raise SkillError("skill.json: the context's range is missing or of another kind")
    return {"context": context, "context_columns": cols, "chart": chart, "context_range": rng}


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=float)
    arr.flags.writeable = False
    return arr


def _jsonable(value: Any) -> bool:
    try:
        json.dumps(value)
    except (TypeError, ValueError):
        return False
    return True


# ----------------------------------------------------------------------------- evaluation
def _rollout_ends(batch: SkillBatch, rate_hz: float) -> np.ndarray:
    return np.stack([batch.dmp(i).rollout(1.0 / rate_hz)[-1] for i in range(len(batch))])


def reach_error(
    skill: Skill,
    targets: Any,
    kinematics: Kinematics,
    *,
    true_positions: Any | None = None,
    rate_hz: float = 120.0,
    extrapolate: bool = True,
    refine: bool | None = None,
) -> np.ndarray:
    """Reaching error: distance from target to the hand at the end of the generated movement.

    The hand is the forward kinematics of the DMP's final state (the last sample of
    the rollout at ``rate_hz``, at the end of the predicted duration).

    Parameters
    ----------
    skill
        The skill to evaluate.
    targets
        Queries (q, 3), metres (what the skill is asked).
    kinematics
        Anything with ``forward_kinematics(q)`` (e.g. :class:`gpdmp.robot.hoap3.HOAP3`).
    true_positions
        Where the hand should end (q, 3), metres; default the targets (differs
        when the skill was learned from camera-seen endpoints).
    rate_hz
        Rollout rate, Hz.
    extrapolate
        Answer targets outside the workspace too (default True).
    refine
        Kinematic refinement of the goals (default: the skill's :attr:`Skill.refine`).

    Returns
    -------
    (q,) ndarray of errors, metres.
    """
    batch = skill.query_batch(targets, extrapolate=extrapolate, refine=refine)
    truth = batch.targets_m if true_positions is None else _checked_targets(true_positions)
    if truth.shape != batch.targets_m.shape:
        raise SkillError(
            f"true_positions must have shape {batch.targets_m.shape}, got {truth.shape}"
        )
    hand = np.asarray(kinematics.forward_kinematics(_rollout_ends(batch, rate_hz)))
    return np.linalg.norm(hand - truth, axis=1)


def loo_reach_error(
    skill: Skill, kinematics: Kinematics, *, rate_hz: float = 120.0, refine: bool | None = None
) -> np.ndarray:
    """Leave-one-out reaching error (n,), metres, from the GP's closed form (:meth:`Skill.loo`).

    Each demonstration's parameters are predicted from the others; the error is the
    distance between its true endpoint and the forward kinematics of the rollout end.
    ``refine``: kinematic refinement (default: the skill's :attr:`Skill.refine`).
    """
    batch = skill.loo(refine=refine)
    hand = np.asarray(kinematics.forward_kinematics(_rollout_ends(batch, rate_hz)))
    return np.linalg.norm(hand - skill.endpoints, axis=1)
