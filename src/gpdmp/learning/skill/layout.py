"""What a skill is shaped like: the parameter layout and the record of its robot."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.core.dmp import DMP
from gpdmp.errors import SkillError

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


def check_robot(robot: SkillRobot | None, names: tuple[str, ...], arm: Any) -> None:
    """SkillError unless ``arm`` is the robot a skill with ``robot`` and joints ``names`` is for.

    See :meth:`gpdmp.learning.skill.Skill.check_robot`.
    """
    other = SkillRobot.from_arm(arm)
    mine = robot or SkillRobot(None, names, None)
    if robot is not None and robot.name is not None:
        who = f"the robot {robot.name!r}"
    else:
        who = "a robot"
    them = f"the robot {other.name!r}" if other.name is not None else "the robot"
    if len(other.joint_names) != len(names):
        raise SkillError(
            f"the skill was learned for {who} with {len(names)} joints "
            f"({', '.join(names)}); {them} has {len(other.joint_names)} "
            f"({', '.join(other.joint_names)})"
        )
    generic = robot is None and names == _generic_names(len(names))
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
