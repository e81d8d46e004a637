"""Any arm: the :class:`ArmModel` protocol, arms loaded from MJCF or URDF, built-in arms.

gpdmp's reaching needs an arm's kinematics only: joint names and limits, the tip
position and its Jacobian, and inverse kinematics. :class:`ArmModel` is that
interface. Two implementations ship:

* :class:`MujocoArm`: any serial chain of an MJCF or URDF description, compiled
  with MuJoCo (:func:`load_arm`);
* :class:`HOAP3Arm`: the HOAP-3's right arm (:class:`gpdmp.robot.hoap3.HOAP3`) seen
  through the protocol.

Built-in arms are loaded by name (:func:`builtin_arms`): ``load_arm("panda")``
(the Franka Emika Panda from its published kinematics, tip at the point between
the fingertips) and ``load_arm("hoap3")``.

Units: metres and radians (metres for slide joints), seconds. Every joint array
has the arm's joint order (:attr:`ArmModel.joint_names`); batched methods accept
``(..., n)`` and return ``(..., 3)``, ``(..., 3, n)`` etc.

Examples
--------
>>> arm = load_arm("panda")
>>> arm.n_joints, arm.joint_names[0]
(7, 'panda_joint1')
>>> q = arm.inverse_kinematics([0.5, 0.0, 0.4])
>>> bool(abs(arm.forward_kinematics(q) - [0.5, 0.0, 0.4]).max() < 1e-5)
True
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Protocol, runtime_checkable

import numpy as np

from gpdmp.errors import ArmDescriptionError
from gpdmp.robot.common import JointLimitsMixin, description_hash
from gpdmp.robot.description import (
    VELOCITY_NUMERIC_PREFIX,
    check_urdf_limits,
    compile_description,
)
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.robot.ik import IKSettings, solve_ik, solve_pose_ik
from gpdmp.robot.mujoco_arm import MujocoArm

__all__ = [
    "ARMS",
    "VELOCITY_NUMERIC_PREFIX",
    "ArmDescriptionError",
    "ArmModel",
    "BuiltinArm",
    "HOAP3Arm",
    "IKSettings",
    "MujocoArm",
    "OrientedArmModel",
    "builtin_arms",
    "description_path",
    "load_arm",
]

_DESCRIPTIONS = Path(__file__).resolve().parent / "descriptions"


@runtime_checkable
class ArmModel(Protocol):
    """The kinematics of an arm, as gpdmp's reaching uses it.

    Attributes
    ----------
    name
        A short name of the arm (``"panda"``, ``"hoap3"``, a model's name).
    joint_names
        Names of the n arm joints, in the order of every joint array.
    n_joints
        n.
    joint_limits_rad
        (n, 2) array: (min, max) of each joint, radians (metres for slide joints).
    velocity_limits_rad_s
        (n,) array of the joints' speed limits (rad/s; ``inf`` where unknown), or
        None when the description gives none.
    initial_posture_rad
        (n,) array: the common start posture, within the limits.
    description_hash
        sha256 (hex) of the arm's kinematic description (chain geometry, joint
        axes, limits, tip): skills record it to refuse an arm they were not
        learned on.
    """

    name: str
    joint_names: tuple[str, ...]
    n_joints: int
    joint_limits_rad: np.ndarray
    velocity_limits_rad_s: np.ndarray | None
    initial_posture_rad: np.ndarray
    description_hash: str

    def forward_kinematics(self, q: object) -> np.ndarray:
        """Tip position, metres, (..., 3), for joint values ``q`` (..., n)."""
        ...

    def jacobian(self, q: object) -> np.ndarray:
        """Positional Jacobian d(tip)/dq, (..., 3, n)."""
        ...

    def forward_kinematics_and_jacobian(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """Both of the above, (..., 3) and (..., 3, n), in one pass."""
        ...

    def inverse_kinematics(self, target_m: object, q0: object | None = None) -> np.ndarray:
        """Joint values (n,) within the limits putting the tip at ``target_m`` (3,);
        :class:`RobotError` when unreachable."""
        ...

    def check_joints(self, q: object) -> np.ndarray:
        """``q`` as an array of shape (..., n), finite; else :class:`RobotError`."""
        ...

    def within_limits(self, q: object, tol_rad: float = 1e-9) -> np.ndarray:
        """Whether each posture (..., n) lies inside the limits (bool array (...))."""
        ...

    def clip_to_limits(self, q: object) -> np.ndarray:
        """``q`` with every joint clipped into its limits."""
        ...


@runtime_checkable
class OrientedArmModel(ArmModel, Protocol):
    """An :class:`ArmModel` that also gives the tip's orientation."""

    def tip_pose(self, q: object) -> np.ndarray:
        """Tip frame (rotation and position, metres), (..., 4, 4)."""
        ...

    def jacobian_6d(self, q: object) -> np.ndarray:
        """Geometric Jacobian (..., 6, n): linear rows 0-2, angular rows 3-5."""
        ...


class HOAP3Arm(JointLimitsMixin):
    """The HOAP-3's right arm (:class:`gpdmp.robot.hoap3.HOAP3`) as an :class:`ArmModel`.

    Kinematics, limits and validation are the wrapped model's; the tip is the hand
    end. The HOAP-3 documentation gives no joint speed limits
    (:attr:`velocity_limits_rad_s` is None).

    Parameters
    ----------
    robot
        The kinematic model (default ``HOAP3()``).
    """

    name = "hoap3"
    velocity_limits_rad_s: np.ndarray | None = None

    def __init__(self, robot: HOAP3 | None = None) -> None:
        self._robot = robot or HOAP3()
        self.joint_names: tuple[str, ...] = tuple(self._robot.joint_names)
        self.n_joints: int = len(self.joint_names)
        self.joint_limits_rad: np.ndarray = np.array(self._robot.joint_limits, dtype=float)
        self.joint_limits_rad.flags.writeable = False
        self.initial_posture_rad: np.ndarray = np.array(
            self._robot.initial_posture_rad, dtype=float
        )
        self.initial_posture_rad.flags.writeable = False
        self.description_hash: str = description_hash(
            {
                "format": "gpdmp-arm-kinematics/1",
                "model": "hoap3-modified-dh",
                "joint_names": list(self.joint_names),
                "arm_dh": [asdict(row) for row in self._robot.arm_dh],
                "hand_offset": self._robot.hand_offset_m,
                "joint_limits": self.joint_limits_rad,
                "velocity_limits": None,
            }
        )

    @property
    def robot(self) -> HOAP3:
        """The wrapped :class:`~gpdmp.robot.hoap3.HOAP3`."""
        return self._robot

    def __repr__(self) -> str:
        return f"HOAP3Arm({self._robot!r})"

    def check_joints(self, q: object) -> np.ndarray:
        """Validate joint angles (radians, shape (..., 4)), as :meth:`HOAP3.check_joints`."""
        return self._robot.check_joints(q)

    def forward_kinematics(self, q: object) -> np.ndarray:
        """Hand position, metres, (..., 3) (:meth:`HOAP3.forward_kinematics`)."""
        return self._robot.forward_kinematics(q)

    def jacobian(self, q: object) -> np.ndarray:
        """Positional Jacobian, (..., 3, 4), m/rad (:meth:`HOAP3.jacobian`)."""
        return self._robot.jacobian(q)

    def forward_kinematics_and_jacobian(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """Hand position and Jacobian (:meth:`HOAP3.forward_kinematics_and_jacobian`)."""
        return self._robot.forward_kinematics_and_jacobian(q)

    def tip_pose(self, q: object) -> np.ndarray:
        """Hand frame, (..., 4, 4) (:meth:`HOAP3.hand_frame`: the forearm frame's axes)."""
        return self._robot.hand_frame(q)

    def jacobian_6d(self, q: object) -> np.ndarray:
        """Geometric Jacobian of the hand, (..., 6, 4): linear rows 0-2, angular rows 3-5."""
        frames = self._robot.link_frames(q)
        joint_rows = [k for k, row in enumerate(self._robot.arm_dh) if row.joint is not None]
        signs = [self._robot.arm_dh[k].sign for k in joint_rows]
        angular = np.stack(
            [s * frames[..., k, :3, 2] for k, s in zip(joint_rows, signs, strict=True)], axis=-1
        )
        return np.concatenate([self._robot.jacobian(q), angular], axis=-2)

    def pose_inverse_kinematics(
        self, target_m: object, rotation: object, q0: object | None = None
    ) -> np.ndarray:
        """Joint values putting the tip at a position and rotation (:func:`gpdmp.robot.ik.solve_pose_ik`)."""
        return solve_pose_ik(self, target_m, rotation, q0=q0)

    def inverse_kinematics(
        self,
        target_m: object,
        q0: object | None = None,
        *,
        tol_m: float = 1e-5,
        settings: IKSettings | None = None,
    ) -> np.ndarray:
        """Joint angles (..., 4) within the ranges putting the hand at ``target_m`` (..., 3).

        The solver of :meth:`MujocoArm.inverse_kinematics` (damped least squares
        within the limits, from ``q0``, then seeded random restarts; the converged
        solution nearest ``q0``) on the HOAP-3's kinematics. ``q0`` defaults to
        :attr:`HOAP3.natural_posture_rad`. This is *not* :meth:`HOAP3.inverse_kinematics`
        (whose null-space term pulls the redundant degree of freedom towards the
        natural posture, as the HOAP-3 experiment uses it): call
        ``arm.robot.inverse_kinematics`` for that one.

        Raises
        ------
        RobotError
            Bad input, or a target not reached within ``tol_m`` metres.
        """
        start = self._robot.natural_posture_rad if q0 is None else q0
        return solve_ik(
            self, self._robot.forward_kinematics_and_jacobian, target_m, start, tol_m, settings
        )


@dataclass(frozen=True)
class BuiltinArm:
    """A built-in arm: its name, one line about it, and how to make it.

    Attributes
    ----------
    name
        The name :func:`load_arm` accepts.
    summary
        One line: the arm and where its numbers come from.
    factory
        ``factory(tip, joints, name, **options) -> ArmModel``.
    """

    name: str
    summary: str
    factory: Callable[..., ArmModel]


def description_path(name: str) -> Path:
    """Path of a description file shipped with gpdmp (e.g. ``"panda.xml"``)."""
    path = _DESCRIPTIONS / name
    if not path.is_file():
        raise ArmDescriptionError(f"no description {name!r} ships with gpdmp (in {_DESCRIPTIONS})")
    return path


def _panda(
    tip: str | None, joints: Sequence[str] | None, name: str | None, **options: object
) -> MujocoArm:
    return _load_file(
        description_path("panda.xml"), tip or "tcp", joints, name or "panda", (), **options
    )


def _hoap3(
    tip: str | None, joints: Sequence[str] | None, name: str | None, **options: object
) -> HOAP3Arm:
    if tip is not None or joints is not None or name is not None or options:
        raise ArmDescriptionError(
            "the built-in arm 'hoap3' takes no tip, joints, name, mesh_dirs or options "
            "(use HOAP3Arm(HOAP3(...)) to change it)"
        )
    return HOAP3Arm()


#: The built-in arms by name (read-only).
ARMS: Mapping[str, BuiltinArm] = MappingProxyType(
    {
        "hoap3": BuiltinArm(
            "hoap3",
            "Fujitsu HOAP-3 right arm, 4 joints (manual's DH table; gpdmp.robot.hoap3.HOAP3)",
            _hoap3,
        ),
        "panda": BuiltinArm(
            "panda",
            "Franka Emika Panda, 7 joints, tip 'tcp' between the fingertips "
            "(Franka's published DH parameters and limits)",
            _panda,
        ),
    }
)


def builtin_arms() -> tuple[str, ...]:
    """Names of the built-in arms, sorted: what :func:`load_arm` accepts instead of a file."""
    return tuple(sorted(ARMS))


def _load_file(
    path: Path,
    tip: str | None,
    joints: Sequence[str] | None,
    name: str | None,
    mesh_dirs: Sequence[str | Path],
    **options: object,
) -> MujocoArm:
    compiled = compile_description(path, tuple(Path(d) for d in mesh_dirs))
    velocity = options.pop("velocity_limits_rad_s", None)
    if velocity is None and compiled.velocity_limits_rad_s:
        velocity = compiled.velocity_limits_rad_s
    unknown = sorted(set(options) - {"initial_posture_rad", "continuous_range_rad"})
    if unknown:
        raise ArmDescriptionError(f"load_arm: unknown option(s) {', '.join(unknown)}")
    arm = MujocoArm(
        compiled.model,
        tip,
        joints=joints,
        name=name or compiled.model_name or path.stem,
        velocity_limits_rad_s=velocity,  # type: ignore[arg-type]
        source=path,
        **options,  # type: ignore[arg-type]
    )
    if compiled.urdf is not None:
        check_urdf_limits(path, compiled.urdf, arm.joint_names)
    return arm


def load_arm(
    path: str | Path,
    tip: str | None = None,
    joints: Sequence[str] | None = None,
    name: str | None = None,
    mesh_dirs: Sequence[str | Path] = (),
    *,
    velocity_limits_rad_s: Mapping[str, float] | Sequence[float] | np.ndarray | None = None,
    initial_posture_rad: Sequence[float] | np.ndarray | None = None,
    continuous_range_rad: tuple[float, float] | None = (-math.pi, math.pi),
) -> ArmModel:
    """Load an arm: a built-in one by name, or an MJCF (.xml) or URDF (.urdf) file.

    Parameters
    ----------
    path
        A name from :func:`builtin_arms` (a ``str`` equal to a built-in name always
        means the built-in arm), or the description file. The format is told by
        the root element: ``<mujoco>`` (MJCF) or ``<robot>`` (URDF).
    tip
        The arm's end point: a site name, else a body (URDF: link) name. Its
        position is the one forward kinematics returns. Default: the built-in
        arm's tip (the Panda: ``"tcp"``, between the fingertips); for a file, the
        last body if the bodies form one chain (else an error asks for it).
    joints
        The arm joints by name, in the order of every joint array; default the
        hinge and slide joints from the root to the tip, in chain order. Other
        joints are held at the ``"home"`` keyframe (MJCF) or their zero.
    name
        The arm's name; default the model's (``<mujoco model>``, ``<robot name>``),
        else the file name.
    mesh_dirs
        Empty (default): mesh geoms are removed before compiling (kinematics only;
        ``package://`` and absolute mesh paths then never matter). Given: every
        mesh is looked up next to the description, then in each directory
        (``package://pkg/rest`` as ``dir/pkg/rest``, ``dir/rest`` and
        ``dir/<file name>``), and one not found is an error.
    velocity_limits_rad_s
        Override of the speed limits: joint name -> rad/s, or an (n,) array.
        Default: URDF ``<limit velocity>``; MJCF ``<custom><numeric
        name="velocity_limit:JOINT" data="..."/>``.
    initial_posture_rad
        The start posture (n,) within the limits; default the ``"home"`` keyframe,
        else zero clipped into the limits.
    continuous_range_rad
        The limits given to a hinge without limits (URDF ``continuous``): default
        [-pi, pi] (every orientation once); None makes such a joint an error.

    Returns
    -------
    ArmModel
        A :class:`MujocoArm` (files, ``"panda"``) or :class:`HOAP3Arm` (``"hoap3"``).

    Raises
    ------
    ArmDescriptionError
        A missing file, not XML, neither MJCF nor URDF, MuJoCo's parse or compile
        error, an unknown tip or joint, no movable joint to the tip, an unbounded
        slide joint, empty limits, a non-positive velocity limit, a mesh not found
        in ``mesh_dirs``; each message names the file.
    """
    options: dict[str, object] = {}
    if velocity_limits_rad_s is not None:
        options["velocity_limits_rad_s"] = velocity_limits_rad_s
    if initial_posture_rad is not None:
        options["initial_posture_rad"] = initial_posture_rad
    if continuous_range_rad != (-math.pi, math.pi):
        options["continuous_range_rad"] = continuous_range_rad
    if isinstance(path, str) and path in ARMS:
        if tuple(mesh_dirs):
            raise ArmDescriptionError(f"the built-in arm {path!r} takes no mesh_dirs")
        return ARMS[path].factory(tip, joints, name, **options)
    if isinstance(path, str) and not path:
        raise ArmDescriptionError(
            f"load_arm: empty path; give a file or one of {', '.join(builtin_arms())}"
        )
    file = Path(path).expanduser()
    if not file.exists() and isinstance(path, str) and file.suffix == "" and "/" not in path:
        raise ArmDescriptionError(
            f"no built-in arm and no file named {path!r}; built-in arms: {', '.join(builtin_arms())}"
        )
    return _load_file(file, tip, joints, name, mesh_dirs, **options)
