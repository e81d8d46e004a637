"""Learning a redundant arm: a representation in which neighbouring demonstrations agree.

A person guiding a redundant arm (7 joints, or any arm with more than 3 joints
reaching a point) does not put the redundant degrees of freedom -- the elbow
swivel, the hand's orientation -- where a smooth law would: between
neighbouring demonstrations they differ by several degrees. The GP of the paper
regresses the goal angles as they were demonstrated, so it sees that as noise
and smooths the whole field, the part that places the hand too.

This module removes the redundancy from the data before regression and
re-solves it at query time, with a kinematic model of the arm (it may be an
imperfect model: its errors are calibrated out by the demonstrations):

* :func:`canonical_goals` -- each demonstrated goal moved along its self-motion
  (hand fixed *in the model*) to the posture nearest a reference posture (the
  arm's initial posture by default): a smooth function of the target;
* :func:`fit_canonical_skill` -- a :class:`~gpdmp.learning.skill.Skill` on the DMPs with
  those goals. With ``refine=True`` it also learns where the model puts each
  demonstrated hand (``FK_model(goal)``; the skill's ``"endpoint"`` outputs)
  and refines the predicted goal in the model towards the model's image of the
  target (the GP's prediction of ``FK_model`` at the target): the model's
  error, a smooth function of the posture, is calibrated by the demonstrations'
  true endpoints and cancels.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from gpdmp.core.dmp import DMP
from gpdmp.errors import SkillError
from gpdmp.learning.skill import Skill

__all__ = [
    "ImperfectModel",
    "canonical_dmps",
    "canonical_goals",
    "fit_canonical_skill",
    "imperfect_hoap3",
    "imperfect_model",
]


def canonical_goals(
    kinematics: Any,
    goals_rad: Any,
    reference_rad: Any | None = None,
    *,
    iterations: int = 100,
    gain: float = 0.5,
) -> np.ndarray:
    """Goals (N, n) moved along the self-motion to the posture nearest ``reference_rad``.

    Damped least-squares steps with the hand held at ``FK(goal)`` of the model
    and the null-space part pulled towards the reference (gain ``gain`` per
    step), clipped into the joint limits; starts from each goal, so each stays
    on its own inverse-kinematics branch.

    Parameters
    ----------
    kinematics
        ``forward_kinematics``, ``jacobian`` and (optional) ``clip_to_limits``;
        reference default: its ``initial_posture_rad``.
    goals_rad
        (N, n) goal postures.
    reference_rad
        (n,) the reference posture.

    Returns
    -------
    (N, n) canonical postures: the model puts the hand where it put it for the
    original goals (to about a micrometre).
    """
    g = np.array(goals_rad, dtype=float)
    if g.ndim != 2:
        raise SkillError(f"goals must have shape (N, n), got {g.shape}")
    n = g.shape[1]
    ref = np.asarray(
        getattr(kinematics, "initial_posture_rad", None)
        if reference_rad is None
        else reference_rad,
        dtype=float,
    )
    if ref.shape != (n,):
        raise SkillError(f"the reference posture must have {n} angles, got shape {ref.shape}")
    clip = getattr(kinematics, "clip_to_limits", None)
    target = np.asarray(kinematics.forward_kinematics(g), dtype=float)
    q = g.copy()
    eye_n, eye3 = np.eye(n), np.eye(3)
    for _ in range(int(iterations)):
        err = target - np.asarray(kinematics.forward_kinematics(q), dtype=float)
        jac = np.asarray(kinematics.jacobian(q), dtype=float)
        jt = np.swapaxes(jac, -1, -2)
        pinv = jt @ np.linalg.inv(jac @ jt + 1e-6 * eye3)
        step = (pinv @ err[..., None])[..., 0]
        step += gain * ((eye_n - pinv @ jac) @ (ref - q)[..., None])[..., 0]
        size = np.linalg.norm(step, axis=-1, keepdims=True)
        q = q + step * np.minimum(1.0, 0.2 / np.maximum(size, 1e-12))
        if clip is not None:
            q = np.asarray(clip(q), dtype=float)
    return q


def canonical_dmps(
    kinematics: Any, dmps: Sequence[DMP], reference_rad: Any | None = None
) -> list[DMP]:
    """The DMPs with their goals replaced by :func:`canonical_goals` (weights, duration kept)."""
    goals = np.stack([d.goal for d in dmps])
    new = canonical_goals(kinematics, goals, reference_rad)
    return [d.with_params(goal=g) for d, g in zip(dmps, new, strict=True)]


def fit_canonical_skill(
    queries: Any,
    dmps: Sequence[DMP],
    model: Any,
    *,
    endpoints: Any | None = None,
    refine: bool = True,
    reference_rad: Any | None = None,
    **skill_options: Any,
) -> Skill:
    """A skill that learns the canonical goals, optionally refined with a (possibly imperfect) model.

    Parameters
    ----------
    queries
        (N, 3) training queries (the demonstrations' endpoints), metres.
    dmps
        Their DMPs.
    model
        The kinematic model used by the method (``forward_kinematics``,
        ``jacobian``); it need not be the arm that scores the result.
    endpoints
        (N, 3) true endpoints (default the queries).
    refine
        Refine each predicted goal in the model towards the model's image of
        the target (see the module docstring). The skill is built with
        ``kinematics=model`` and ``query_kind="camera_endpoint"``: the
        machinery that aims the refinement at the GP-predicted endpoint
        outputs (here: ``FK_model`` of the goals) instead of the query itself.
    reference_rad
        The reference posture of the canonical goals (default the model's
        initial posture).
    skill_options
        Passed to :meth:`Skill.from_dmps` (``hyperparameters``, ``gp_options``,
        ``joint_names``, ...).
    """
    canon = canonical_dmps(model, dmps, reference_rad)
    if not refine:
        return Skill.from_dmps(queries, canon, endpoints=endpoints, **skill_options)
    return Skill.from_dmps(
        queries,
        canon,
        endpoints=endpoints,
        kinematics=model,
        query_kind="camera_endpoint",
        **skill_options,
    )


class ImperfectModel:
    """An imperfect kinematic model of an arm: what a method knows of it, not the arm itself.

    ``FK'(q) = base + scale * FK(q + offsets)``, ``J'(q) = scale * J(q + offsets)``:
    joint offsets (the encoders' zero positions off), a scale (every link a
    little longer or shorter) and a base offset (the base frame off). Works
    with any arm of the protocol: ``forward_kinematics``, ``jacobian`` and
    ``forward_kinematics_and_jacobian`` are the model's; the names, limits and
    initial posture (:attr:`SHARED`) are the arm's; nothing else is offered (an
    arm's own inverse kinematics would not be the model's).
    """

    def __init__(
        self, arm: Any, joint_offsets_rad: Any, scale: float = 1.0, base_offset_m: Any = (0, 0, 0)
    ) -> None:
        self.arm = arm
        self.joint_offsets_rad = np.asarray(joint_offsets_rad, dtype=float)
        self.scale = float(scale)
        self.base_offset_m = np.asarray(base_offset_m, dtype=float).reshape(3)
        self.name = f"{getattr(arm, 'name', 'arm')} (imperfect model)"

    #: What is taken from the arm as it is (no kinematics: everything that computes
    #: positions is the model's own, so that no call reaches the true arm's).
    SHARED = (
        "joint_names",
        "n_joints",
        "joint_limits_rad",
        "joint_limits",
        "velocity_limits_rad_s",
        "initial_posture_rad",
        "clip_to_limits",
        "within_limits",
        "check_joints",
    )

    def __getattr__(self, name: str) -> Any:
        if name in ImperfectModel.SHARED and "arm" in self.__dict__:
            return getattr(self.arm, name)
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    def forward_kinematics(self, q: Any) -> np.ndarray:
        p = np.asarray(self.arm.forward_kinematics(np.asarray(q, float) + self.joint_offsets_rad))
        return self.base_offset_m + self.scale * p

    def jacobian(self, q: Any) -> np.ndarray:
        return self.scale * np.asarray(
            self.arm.jacobian(np.asarray(q, float) + self.joint_offsets_rad)
        )

    def forward_kinematics_and_jacobian(self, q: Any) -> tuple[np.ndarray, np.ndarray]:
        """Both at once (what the single-query refinement calls)."""
        return self.forward_kinematics(q), self.jacobian(q)

    @property
    def description_hash(self) -> str:
        import hashlib

        base = str(getattr(self.arm, "description_hash", ""))
        extra = np.concatenate([self.joint_offsets_rad, [self.scale], self.base_offset_m]).tobytes()
        return hashlib.sha256(base.encode() + extra).hexdigest()


def imperfect_model(
    arm: Any,
    seed: int = 0,
    *,
    joint_offset_std_rad: float = np.pi / 180.0,
    length_std_m: float = 0.002,
    reach_m: float | None = None,
) -> ImperfectModel:
    """A seeded :class:`ImperfectModel` of ``arm``: joint offsets ~1 deg, lengths ~2 mm off.

    Joint offsets ``N(0, joint_offset_std_rad)``; the scale ``1 + N(0,
    length_std_m / reach_m)`` (a length error of ``length_std_m`` over the
    arm's reach, default estimated from the hand's distance from the base in
    the initial posture, at least 0.1 m); the base offset ``N(0, length_std_m)``
    per axis.

    For the HOAP-3 (a :class:`~gpdmp.robot.arm.HOAP3Arm` or a
    :class:`~gpdmp.robot.hoap3.HOAP3`) the link lengths are perturbed one by one
    instead (:func:`imperfect_hoap3`): a real robot's links are each a little
    off, not all by the same factor.
    """
    from gpdmp.robot.arm import HOAP3Arm
    from gpdmp.robot.hoap3 import HOAP3

    if isinstance(arm, (HOAP3Arm, HOAP3)) and reach_m is None:
        return imperfect_hoap3(
            seed, joint_offset_std_rad=joint_offset_std_rad, length_std_m=length_std_m, arm=arm
        )
    rng = np.random.default_rng([int(seed), 2718])
    n = int(arm.n_joints)
    if reach_m is None:
        hand = np.asarray(arm.forward_kinematics(np.asarray(arm.initial_posture_rad, float)))
        reach_m = max(float(np.linalg.norm(hand)), 0.1)
    return ImperfectModel(
        arm,
        rng.normal(0.0, joint_offset_std_rad, n),
        1.0 + float(rng.normal(0.0, length_std_m / reach_m)),
        rng.normal(0.0, length_std_m, 3),
    )


#: The HOAP-3's link lengths that :func:`imperfect_hoap3` perturbs (the arm's chain
#: from the base: waist to shoulder height, chest depth, chest to shoulder, upper
#: arm, forearm to the hand end).
HOAP3_ARM_LINKS = ("body_link1_m", "body_link2_m", "arm_link1_m", "arm_link2_m", "arm_link3_m")


def imperfect_hoap3(
    seed: int = 0,
    *,
    joint_offset_std_rad: float = np.pi / 180.0,
    length_std_m: float = 0.002,
    arm: Any | None = None,
) -> ImperfectModel:
    """A seeded imperfect kinematic model of the HOAP-3: what a method would know of a real one.

    Each of the five lengths of the arm's chain (:data:`HOAP3_ARM_LINKS`) is off
    by ``N(0, length_std_m)`` (default 2 mm: what a tape measure and a CAD
    drawing leave) and each joint's zero by ``N(0, joint_offset_std_rad)``
    (default 1 degree: an encoder zeroed by eye). Deterministic in ``seed``.

    Parameters
    ----------
    seed
        Seeds the draws.
    joint_offset_std_rad, length_std_m
        Standard deviations of the joint offsets (radians) and of the length
        errors (metres); both must be finite and >= 0.
    arm
        The true arm: a :class:`~gpdmp.robot.arm.HOAP3Arm` (default) or a
        :class:`~gpdmp.robot.hoap3.HOAP3`; the model has the same type inside.

    Returns
    -------
    ImperfectModel
        ``FK'(q) = FK_perturbed(q + offsets)``: the perturbed HOAP-3 with the
        joint offsets (scale 1, no base offset: the base is the waist joint,
        whose errors are the body links').
    """
    from dataclasses import replace

    from gpdmp.robot.arm import HOAP3Arm
    from gpdmp.robot.hoap3 import HOAP3

    for name, v in (("joint_offset_std_rad", joint_offset_std_rad), ("length_std_m", length_std_m)):
        if not (np.isfinite(v) and v >= 0):
            raise SkillError(f"{name} must be finite and >= 0, got {v}")
    arm = HOAP3Arm() if arm is None else arm
    robot = arm.robot if isinstance(arm, HOAP3Arm) else arm
    if not isinstance(robot, HOAP3):
        raise SkillError(f"imperfect_hoap3 needs a HOAP3Arm or a HOAP3, got {type(arm).__name__}")
    rng = np.random.default_rng([int(seed), 2718])
    offsets = rng.normal(0.0, joint_offset_std_rad, 4)
    errors = rng.normal(0.0, length_std_m, len(HOAP3_ARM_LINKS))
    dims = robot.dimensions
    wrong = replace(
        dims,
        **{k: getattr(dims, k) + float(e) for k, e in zip(HOAP3_ARM_LINKS, errors, strict=True)},
    )
    model_robot = replace(robot, dimensions=wrong)
    inner = HOAP3Arm(model_robot) if isinstance(arm, HOAP3Arm) else model_robot
    model = ImperfectModel(inner, offsets)
    model.name = "hoap3 (imperfect model)"
    model.link_errors_m = dict(zip(HOAP3_ARM_LINKS, map(float, errors), strict=True))
    return model
