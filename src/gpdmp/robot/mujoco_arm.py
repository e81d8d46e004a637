"""An arm's kinematics from a compiled MuJoCo model (:class:`MujocoArm`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import mujoco
import numpy as np

from gpdmp.errors import ArmDescriptionError
from gpdmp.robot.common import JointLimitsMixin, description_hash
from gpdmp.robot.ik import IKSettings, solve_ik, solve_pose_ik

_MOVABLE = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}
_JOINT_TYPES = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, obj, i) or f"#{i}"


def _index(indices: list[int]) -> slice | np.ndarray:
    """A slice when ``indices`` are consecutive (much faster to index with), else an array."""
    if indices == list(range(indices[0], indices[0] + len(indices))):
        return slice(indices[0], indices[0] + len(indices))
    return np.array(indices, dtype=int)


class MujocoArm(JointLimitsMixin):
    """Kinematics of one serial chain of a MuJoCo model: from its root body to a tip.

    The arm's joints are the selected hinge and slide joints on the chain from the
    world to the tip; every other joint of the model (other branches, fingers, a
    free base, ball joints on the chain) is held at the reference posture (the
    ``"home"`` keyframe if the model has one, else ``qpos0``). Joint values are
    MuJoCo's ``qpos`` entries: radians for hinges, metres for slides. Positions are
    in the model's world frame (for a URDF: the root link's frame), metres.

    Batched methods loop over the postures with one private ``MjData``
    (``mj_kinematics``, plus ``mj_comPos`` and ``mj_jacSite`` / ``mj_jacBody`` for
    Jacobians). An instance is therefore not thread-safe: give each thread its own
    (:meth:`copy`).

    Parameters
    ----------
    model
        A compiled MuJoCo model (it is not modified).
    tip
        Name of a site, else a body, of ``model``: the point whose position is the
        arm's "hand" (a site: its position and frame; a body: its frame origin).
        None picks the last body when the model's bodies form one chain.
    joints
        Joint names, in the order of every joint array; default the movable joints
        on the chain from the root to the tip, in chain order.
    name
        The arm's name; default the model's name.
    velocity_limits_rad_s
        Joint name -> velocity limit (rad/s, m/s for slides), or an (n,) array in the
        order of ``joints``. Joints without one get ``inf``; if no joint has one,
        :attr:`velocity_limits_rad_s` is None.
    initial_posture_rad
        The start posture (n,); default the reference posture's values (a
        ``"home"`` keyframe must lie within the limits; ``qpos0`` is clipped into them).
    continuous_range_rad
        The range given to a hinge without limits (a URDF ``continuous`` joint).
        None makes such a joint an error.
    source
        Where the model came from (for error messages), e.g. the description file.

    Raises
    ------
    ArmDescriptionError
        Unknown tip or joints, no movable joint to the tip, a joint that does not
        move the tip, unbounded or empty limits, bad velocity limits or a bad
        initial posture.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        tip: str | None = None,
        *,
        joints: Sequence[str] | None = None,
        name: str | None = None,
        velocity_limits_rad_s: Mapping[str, float] | Sequence[float] | np.ndarray | None = None,
        initial_posture_rad: Sequence[float] | np.ndarray | None = None,
        continuous_range_rad: tuple[float, float] | None = (-math.pi, math.pi),
        source: str | Path | None = None,
    ) -> None:
        self._source = str(source) if source is not None else "MuJoCo model"
        self._model = model
        self._data = mujoco.MjData(model)
        self._continuous_range = continuous_range_rad

        self.tip, self.tip_kind, self._tip_id = self._find_tip(tip)
        body = model.site_bodyid[self._tip_id] if self.tip_kind == "site" else self._tip_id
        self._chain = self._chain_bodies(int(body))
        chain_joints = [
            j
            for b in self._chain
            for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])
        ]
        self._jnt = self._select_joints(chain_joints, joints)
        self.joint_names: tuple[str, ...] = tuple(
            _name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in self._jnt
        )
        self.n_joints: int = len(self._jnt)
        self.name: str = name or model.names[: model.names.index(b"\0")].decode() or "arm"
        self._qadr = _index([int(model.jnt_qposadr[j]) for j in self._jnt])
        self._dofadr = _index([int(model.jnt_dofadr[j]) for j in self._jnt])

        self.joint_limits_rad: np.ndarray = self._limits()
        self.joint_limits_rad.flags.writeable = False
        self.velocity_limits_rad_s: np.ndarray | None = self._velocity_limits(velocity_limits_rad_s)
        self._reference = self._reference_qpos()
        self._data.qpos[:] = self._reference
        self.initial_posture_rad: np.ndarray = self._initial_posture(initial_posture_rad)
        self.initial_posture_rad.flags.writeable = False
        self.description_hash: str = description_hash(self._kinematic_description())

        if self.tip_kind == "site":
            self._xpos = self._data.site_xpos[self._tip_id]
            self._xmat = self._data.site_xmat[self._tip_id]
        else:
            self._xpos = self._data.xpos[self._tip_id]
            self._xmat = self._data.xmat[self._tip_id]
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    # ------------------------------------------------------------------ building
    def _error(self, message: str) -> ArmDescriptionError:
        return ArmDescriptionError(f"arm description {self._source}: {message}")

    def _find_tip(self, tip: str | None) -> tuple[str, str, int]:
        m = self._model
        if tip is None:
            children = np.bincount(m.body_parentid[1:], minlength=m.nbody)
            leaves = [b for b in range(1, m.nbody) if children[b] == 0]
            if m.nbody > 1 and len(leaves) == 1 and np.all(children[1:] <= 1):
                return _name(m, mujoco.mjtObj.mjOBJ_BODY, leaves[0]), "body", leaves[0]
            names = [_name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in leaves]
            raise self._error(
                "the bodies do not form one chain: name the tip (a site or a body), "
                f"e.g. one of the end bodies {', '.join(names)}"
            )
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, tip)
        if site >= 0:
            return tip, "site", site
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, tip)
        if body > 0:
            return tip, "body", body
        sites = [_name(m, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(m.nsite)]
        bodies = [_name(m, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, m.nbody)]
        known = ", ".join([*sites, *bodies][:40])
        raise self._error(
            f"unknown tip {tip!r}: no site, body or link of that name (known: {known})"
        )

    def _chain_bodies(self, body: int) -> list[int]:
        chain = []
        while body > 0:
            chain.append(body)
            body = int(self._model.body_parentid[body])
        return chain[::-1]

    def _select_joints(self, chain_joints: list[int], joints: Sequence[str] | None) -> list[int]:
        m = self._model
        movable = [j for j in chain_joints if int(m.jnt_type[j]) in _MOVABLE]
        if joints is None:
            if not movable:
                raise self._error(
                    f"no movable (hinge or slide) joint between the root and tip {self.tip!r}"
                )
            return movable
        if isinstance(joints, str):
            raise self._error(
                f"joints must be a sequence of joint names, got the string {joints!r}"
            )
        if len(joints) == 0:
            raise self._error("joints is empty: select at least one joint")
        duplicates = sorted({j for j in joints if list(joints).count(j) > 1})
        if duplicates:
            raise self._error(f"joint(s) selected twice: {', '.join(duplicates)}")
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, str(j)) for j in joints]
        unknown = [str(j) for j, i in zip(joints, ids, strict=True) if i < 0]
        if unknown:
            names = ", ".join(_name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in movable)
            raise self._error(
                f"unknown joint(s) {', '.join(map(repr, unknown))} "
                f"(movable joints to tip {self.tip!r}: {names or 'none'})"
            )
        for j, i in zip(joints, ids, strict=True):
            if int(m.jnt_type[i]) not in _MOVABLE:
                raise self._error(
                    f"joint {j!r} is a {_JOINT_TYPES[int(m.jnt_type[i])]} joint: only hinge and "
                    "slide joints can be arm joints"
                )
            if i not in chain_joints:
                raise self._error(
                    f"joint {j!r} does not move the tip {self.tip!r} (not on its chain)"
                )
        return ids

    def _limits(self) -> np.ndarray:
        m = self._model
        rows = []
        for k, j in enumerate(self._jnt):
            name = self.joint_names[k]
            kind = _MOVABLE[int(m.jnt_type[j])]
            lo, hi = (float(v) for v in m.jnt_range[j])
            written = (lo, hi) != (0.0, 0.0)  # MuJoCo leaves a reversed range unlimited
            if m.jnt_limited[j] or (written and not lo < hi):
                if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                    raise self._error(f"joint {name!r} has limits [{lo}, {hi}]: need lower < upper")
            elif kind == "hinge" and self._continuous_range is not None:
                lo, hi = (float(v) for v in self._continuous_range)
                if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                    raise self._error(
                        f"continuous_range_rad must be finite with lower < upper, got {self._continuous_range}"
                    )
            else:
                what = "continuous hinge" if kind == "hinge" else "slide joint"
                raise self._error(
                    f"joint {name!r} is an unbounded {what}: give it limits in the description"
                    + (" (or pass continuous_range_rad)" if kind == "hinge" else "")
                )
            rows.append((lo, hi))
        return np.array(rows, dtype=float)

    def _velocity_limits(self, given: object) -> np.ndarray | None:
        if given is None:
            return None
        if isinstance(given, Mapping):  # limits of joints that are not arm joints are ignored
            if not any(n in given for n in self.joint_names):
                return None
            values = np.array([float(given.get(n, math.inf)) for n in self.joint_names])
        else:
            values = np.asarray(given, dtype=float)
            if values.shape != (self.n_joints,):
                raise self._error(
                    f"velocity_limits_rad_s must have shape ({self.n_joints},), got {values.shape}"
                )
        for name, v in zip(self.joint_names, values, strict=True):
            if np.isnan(v) or v <= 0:
                raise self._error(f"joint {name!r} has velocity limit {v}: must be positive")
        values.flags.writeable = False
        return values

    def _reference_qpos(self) -> np.ndarray:
        m = self._model
        key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
        return (m.key_qpos[key] if key >= 0 else m.qpos0).astype(float).copy()

    def _initial_posture(self, given: object) -> np.ndarray:
        has_home = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_KEY, "home") >= 0
        if given is None:
            q = self._reference[self._qadr].copy()
            if not has_home:
                return np.clip(q, self.joint_limits_rad[:, 0], self.joint_limits_rad[:, 1])
            what = "the 'home' keyframe"
        else:
            q = np.asarray(given, dtype=float).copy()
            if q.shape != (self.n_joints,) or not np.all(np.isfinite(q)):
                raise self._error(
                    f"initial_posture_rad must be {self.n_joints} finite numbers, got {given!r}"
                )
            what = "initial_posture_rad"
        if not np.all(self.within_limits(q)):
            raise self._error(f"{what} {np.round(q, 4).tolist()} is outside the joint limits")
        return q

    def _kinematic_description(self) -> dict[str, object]:
        m = self._model
        chain = []
        for b in self._chain:
            joints = []
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                adr, width = int(m.jnt_qposadr[j]), {0: 7, 1: 4}.get(int(m.jnt_type[j]), 1)
                entry: dict[str, object] = {
                    "type": _JOINT_TYPES[int(m.jnt_type[j])],
                    "pos": m.jnt_pos[j],
                    "axis": m.jnt_axis[j],
                    "qpos0": m.qpos0[adr : adr + width],
                }
                if j in self._jnt:
                    entry["arm_joint"] = self._jnt.index(j)
                else:
                    entry["held_at"] = self._reference[adr : adr + width]
                joints.append(entry)
            chain.append({"pos": m.body_pos[b], "quat": m.body_quat[b], "joints": joints})
        tip = (
            {"site_pos": m.site_pos[self._tip_id], "site_quat": m.site_quat[self._tip_id]}
            if self.tip_kind == "site"
            else {"body_origin": True}
        )
        return {
            "format": "gpdmp-arm-kinematics/1",
            "joint_names": list(self.joint_names),
            "chain": chain,
            "tip": tip,
            "joint_limits": self.joint_limits_rad,
            "velocity_limits": self.velocity_limits_rad_s,
        }

    # ------------------------------------------------------------------ info
    @property
    def model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model (do not modify it)."""
        return self._model

    @property
    def source(self) -> str:
        """Where the description came from (a file path, or ``"MuJoCo model"``)."""
        return self._source

    def copy(self) -> MujocoArm:
        """An independent arm on the same model (its own ``MjData``), e.g. for another thread."""
        return MujocoArm(
            self._model,
            self.tip,
            joints=list(self.joint_names),
            name=self.name,
            velocity_limits_rad_s=self.velocity_limits_rad_s,
            initial_posture_rad=self.initial_posture_rad,
            continuous_range_rad=self._continuous_range,
            source=self._source,
        )

    def __repr__(self) -> str:
        return (
            f"MujocoArm(name={self.name!r}, tip={self.tip!r}, joints={list(self.joint_names)}, "
            f"source={self._source!r})"
        )

    # ------------------------------------------------------------------ kinematics
    def _set(self, q: np.ndarray) -> None:
        self._data.qpos[self._qadr] = q
        mujoco.mj_kinematics(self._model, self._data)

    def _jac(self) -> None:
        mujoco.mj_comPos(self._model, self._data)
        if self.tip_kind == "site":
            mujoco.mj_jacSite(self._model, self._data, self._jacp, self._jacr, self._tip_id)
        else:
            mujoco.mj_jacBody(self._model, self._data, self._jacp, self._jacr, self._tip_id)

    def _flat(self, q: object) -> tuple[np.ndarray, tuple[int, ...]]:
        arr = self.check_joints(q)
        return arr.reshape(-1, self.n_joints), arr.shape[:-1]

    def forward_kinematics(self, q: object) -> np.ndarray:
        """Tip position in the world frame, metres, shape (..., 3), for joint values ``q`` (..., n)."""
        flat, lead = self._flat(q)
        out = np.empty((len(flat), 3))
        for i, row in enumerate(flat):
            self._set(row)
            out[i] = self._xpos
        return out.reshape(*lead, 3)

    def tip_pose(self, q: object) -> np.ndarray:
        """Tip frame in the world frame, shape (..., 4, 4): rotation (site or body axes) and position (m)."""
        flat, lead = self._flat(q)
        out = np.zeros((len(flat), 4, 4))
        out[:, 3, 3] = 1.0
        for i, row in enumerate(flat):
            self._set(row)
            out[i, :3, :3] = self._xmat.reshape(3, 3)
            out[i, :3, 3] = self._xpos
        return out.reshape(*lead, 4, 4)

    def jacobian(self, q: object) -> np.ndarray:
        """Positional Jacobian d(tip)/dq, shape (..., 3, n): metres per radian (per metre for slides)."""
        flat, lead = self._flat(q)
        out = np.empty((len(flat), 3, self.n_joints))
        for i, row in enumerate(flat):
            self._set(row)
            self._jac()
            out[i] = self._jacp[:, self._dofadr]
        return out.reshape(*lead, 3, self.n_joints)

    def jacobian_6d(self, q: object) -> np.ndarray:
        """Geometric Jacobian, shape (..., 6, n): rows 0-2 the tip's linear velocity (m/rad),
        rows 3-5 its angular velocity (rad/rad), both in the world frame."""
        flat, lead = self._flat(q)
        out = np.empty((len(flat), 6, self.n_joints))
        for i, row in enumerate(flat):
            self._set(row)
            self._jac()
            out[i, :3] = self._jacp[:, self._dofadr]
            out[i, 3:] = self._jacr[:, self._dofadr]
        return out.reshape(*lead, 6, self.n_joints)

    def pose_inverse_kinematics(
        self, target_m: object, rotation: object, q0: object | None = None
    ) -> np.ndarray:
        """Joint values putting the tip at a position and rotation (:func:`gpdmp.robot.ik.solve_pose_ik`)."""
        return solve_pose_ik(self, target_m, rotation, q0=q0)

    def forward_kinematics_and_jacobian(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (..., 3) metres and positional Jacobian (..., 3, n) in one pass."""
        flat, lead = self._flat(q)
        pos = np.empty((len(flat), 3))
        jac = np.empty((len(flat), 3, self.n_joints))
        for i, row in enumerate(flat):
            self._set(row)
            self._jac()
            pos[i] = self._xpos
            jac[i] = self._jacp[:, self._dofadr]
        return pos.reshape(*lead, 3), jac.reshape(*lead, 3, self.n_joints)

    def _fk_jac_one(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._set(q)
        self._jac()
        return self._xpos.copy(), self._jacp[:, self._dofadr].copy()

    def inverse_kinematics(
        self,
        target_m: object,
        q0: object | None = None,
        *,
        tol_m: float = 1e-5,
        settings: IKSettings | None = None,
    ) -> np.ndarray:
        """Joint values within the limits that put the tip at ``target_m`` (position only).

        Damped least squares (Levenberg-Marquardt with adaptive damping) with the
        joint limits as bounds, started from ``q0`` and, if that fails, from seeded
        random postures inside the limits; the converged solution nearest ``q0`` is
        returned (see :func:`gpdmp.robot.ik.solve_position_ik`). Deterministic (seeded).

        Parameters
        ----------
        target_m
            Target tip position(s) in the world frame, metres: (3,) or (..., 3); a
            batch is solved one target after the other.
        q0
            Start and preferred posture, (n,) or (..., n); default
            :attr:`initial_posture_rad`.
        tol_m
            Required accuracy, metres (overrides ``settings.tol_m``).
        settings
            Solver settings (:class:`IKSettings`).

        Returns
        -------
        numpy.ndarray
            Joint values (..., n) within the limits.

        Raises
        ------
        RobotError
            A bad target or ``q0``, or a target that no start reaches within ``tol_m``.
        """
        start = self.initial_posture_rad if q0 is None else q0
        return solve_ik(self, self._fk_jac_one, target_m, start, tol_m, settings)
