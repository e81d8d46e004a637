"""The simulated scene for any arm: its own description plus servos, hand, ball, board and cameras.

:func:`build_arm_scene` reads the arm's MJCF or URDF file into a ``mujoco.MjSpec``
(through the same adaptation as :func:`gpdmp.robot.arm.load_arm`: meshes stripped unless
``mesh_dirs`` are given, URDF visuals and ``<mujoco>`` extensions dropped, static
bodies kept), so that the simulated joints are exactly the arm model's, and adds:

* position servos (``<position>`` actuators, kp/kv, force range) on the arm's joints
  (replacing actuators the description has on them) and holding servos on every
  other hinge or slide joint (fingers, other branches), at the ``"home"`` keyframe;
  gains from each joint's inertia at the initial posture (a bandwidth in Hz);
  gravity compensation through the actuators;
* a small two-jaw hand on the tip (site ``gpdmp_hand`` at the tip point), which the
  simulator uses to attach the ball when the jaws close near it;
* a ball, a plate with marked points on a post and a chessboard (mocap bodies),
  placed in front of the arm's reachable workspace, found by sampling random
  postures with forward kinematics (:func:`arm_workspace`);
* a fixed stereo pair (cameras ``gpdmp_left``, ``gpdmp_right``, a baseline of
  0.12 m by default, parallel optical axes, the pair's midpoint looking at the
  workspace's centre) in front of and above that workspace, on a mast,
  and a third-person camera ``gpdmp_view`` for GIFs.

Contacts are disabled: the ball is scripted and grasped by attachment, as in the
HOAP-3 simulator. The world frame is the arm's base frame (a URDF's root link),
metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from gpdmp.errors import ArmDescriptionError, SimulationError
from gpdmp.perception.camera import CameraIntrinsics
from gpdmp.robot.description import (
    _drop_image_textures,
    _kinematic_urdf,
    _prepare_meshes,
    _read_xml,
)
from gpdmp.sim.arm_config import ArmSceneConfig, ArmServoConfig
from gpdmp.sim.arm_workspace import ArmWorkspace, arm_workspace
from gpdmp.sim.hoap3_config import CHESSBOARD_GROUP, HIDDEN_GROUP, ChessboardSpec
from gpdmp.sim.hoap3_scene import CV_TO_MJ_CAMERA
from gpdmp.sim.hoap3_scene import look_at_rotation as _look_at

__all__ = [
    "BALL_BODY",
    "BOARD_BODY",
    "HAND_SITE",
    "JAW_JOINTS",
    "LEFT_CAMERA",
    "PREFIX",
    "RIGHT_CAMERA",
    "VIEW_CAMERA",
    "ArmScene",
    "ArmSceneConfig",
    "ArmServoConfig",
    "ArmWorkspace",
    "arm_workspace",
    "build_arm_scene",
    "description_spec",
]

#: Prefix of every element the scene builder adds to the arm's description.
PREFIX = "gpdmp_"
HAND_SITE = PREFIX + "hand"
LEFT_CAMERA = PREFIX + "left"
RIGHT_CAMERA = PREFIX + "right"
VIEW_CAMERA = PREFIX + "view"
BALL_BODY = PREFIX + "ball"
BOARD_BODY = PREFIX + "chessboard"
JAW_JOINTS = (PREFIX + "jaw_a", PREFIX + "jaw_b")

_MOVABLE = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)


@dataclass(frozen=True, eq=False)
class ArmScene:
    """A compiled scene for an arm and what the simulator needs to know about it.

    Attributes
    ----------
    model
        The compiled MuJoCo model.
    spec
        The ``MjSpec`` it was compiled from (``spec.to_xml()`` gives the MJCF).
    config, servo
        The settings used.
    workspace
        The sampled workspace and its task region.
    arm_joints
        The arm's joint names (its joint order).
    hold_joints
        Other hinge/slide joints of the description, held by servos, and their
        targets (name -> value).
    kp, kv, force_limit
        The arm servos' gains and force range, (n,) each.
    camera_poses
        Base <- camera poses (4, 4), OpenCV axes, of ``"left"`` and ``"right"``.
    intrinsics
        The stereo cameras' true intrinsics.
    ball_start_m
        The ball's start position.
    plate_centre_m, plate_size_m
        Plate centre (x, y, top z) and size (x, y); ``None`` without a plate.
    jaw_travel_m
        How far each jaw moves to close on the ball (0 without jaws).
    """

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    config: ArmSceneConfig
    servo: ArmServoConfig
    workspace: ArmWorkspace
    arm_joints: tuple[str, ...]
    hold_joints: dict[str, float]
    kp: np.ndarray
    kv: np.ndarray
    force_limit: np.ndarray
    camera_poses: dict[str, np.ndarray]
    intrinsics: CameraIntrinsics
    ball_start_m: np.ndarray
    plate_centre_m: np.ndarray | None
    plate_size_m: np.ndarray | None
    jaw_travel_m: float


# ---------------------------------------------------------------------- description
def description_spec(path: str | Path, mesh_dirs: Sequence[str | Path] = ()) -> mujoco.MjSpec:
    """An arm description (MJCF or URDF) as an editable ``MjSpec``, adapted as :func:`load_arm` does.

    Raises
    ------
    SimulationError
        The file cannot be read or parsed (the message names it).
    """
    file = Path(path)
    try:
        root = _read_xml(file)
        dirs = tuple(Path(d) for d in mesh_dirs)
        for d in dirs:
            if not d.is_dir():
                raise ArmDescriptionError(f"mesh directory {d}: no such directory")
        if root.tag == "robot":
            kind = "urdf"
            spec = mujoco.MjSpec.from_string(_kinematic_urdf(root))
        elif root.tag == "mujoco":
            kind = "mjcf"
            spec = mujoco.MjSpec.from_file(str(file))
        else:
            raise ArmDescriptionError(
                f"arm description {file}: root element <{root.tag}> is neither <robot> (URDF) "
                "nor <mujoco> (MJCF)"
            )
        _prepare_meshes(file, spec, dirs, kind)
    except ArmDescriptionError as err:
        raise SimulationError(str(err)) from None
    except ValueError as err:
        raise SimulationError(f"arm description {file}: MuJoCo cannot parse it: {err}") from None
    _drop_image_textures(spec)
    # MuJoCo's URDF reader discards geoms that do not collide ("visual" geoms) unless
    # told otherwise: every geom the scene adds is one
    spec.compiler.discardvisual = False
    spec.compiler.fusestatic = False
    spec.compiler.boundmass = max(spec.compiler.boundmass, 1e-6)
    spec.compiler.boundinertia = max(spec.compiler.boundinertia, 1e-9)
    spec.compiler.balanceinertia = True
    return spec


def _compile(spec: mujoco.MjSpec, what: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as err:
        raise SimulationError(f"{what} does not compile: {' '.join(str(err).split())}") from None


def _quat(rot: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=float).ravel())
    return q


def _per_joint(value: float | tuple[float, ...] | None, n: int, what: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.size == 1:
        return np.full(n, float(arr[0]))
    if arr.shape != (n,):
        raise SimulationError(
            f"{what} must be one value or {n} (one per arm joint), got {arr.size}"
        )
    return arr


def _geom(body: mujoco.MjsBody, **kw: object) -> mujoco.MjsGeom:
    """A geom with every attribute the description's default class could set given."""
    kw.setdefault("rgba", [0.5, 0.5, 0.5, 1.0])
    kw.setdefault("contype", 0)
    kw.setdefault("conaffinity", 0)
    kw.setdefault("group", 0)
    return body.add_geom(**kw)


def build_arm_scene(
    arm: object,
    scene: ArmSceneConfig | None = None,
    servo: ArmServoConfig | None = None,
    *,
    physics_dt_s: float = 1.0 / 1200.0,
    mesh_dirs: Sequence[str | Path] = (),
) -> ArmScene:
    """Build and compile the simulated scene for an arm loaded from its description.

    Parameters
    ----------
    arm
        A :class:`gpdmp.robot.arm.MujocoArm` loaded from a file (``load_arm(path)`` or
        ``load_arm("panda")``); its source file is read again, so the scene's
        joints, limits and tip are the arm model's.
    scene
        Cameras, ball, plate, chessboard, view (:class:`ArmSceneConfig`).
    servo
        Servos and hand (:class:`ArmServoConfig`).
    physics_dt_s
        MuJoCo's time step, seconds.
    mesh_dirs
        Where to find the description's meshes (as in :func:`gpdmp.robot.arm.load_arm`);
        empty: meshes are dropped, and bodies of the arm's chain left without
        any geom get a grey capsule to their child so that the arm is visible.

    Raises
    ------
    SimulationError
        Not a file-based arm (e.g. the HOAP-3: use :class:`gpdmp.sim.MujocoRobot`),
        a description that no longer matches the arm, a free joint in the chain,
        an arm without a workspace in front, or bad settings.
    """
    scene = scene or ArmSceneConfig()
    servo = servo or ArmServoConfig()
    source = _check_inputs(arm, scene, servo, physics_dt_s)
    spec = description_spec(source, mesh_dirs)
    base = _compile(spec, f"arm description {source}")
    arm_joints = tuple(str(j) for j in arm.joint_names)  # type: ignore[attr-defined]
    hold = _held_joints(base, source, arm_joints)
    tip_body, tip_pos, tip_quat = _tip_in_body(arm, base, source)
    ws = arm_workspace(arm, scene.workspace_samples, seed=scene.seed, floor_z_m=scene.floor_z_m)
    _clean_description(spec, arm_joints, hold)
    _set_options(spec, scene, physics_dt_s, ws)
    _tune_arm_joints(spec, tip_body, arm_joints, servo, ws.reach_m)
    travel = _add_hand(spec, tip_body, tip_pos, tip_quat, scene, servo)
    _add_room(spec, scene, ws.reach_m)
    world = spec.worldbody
    plate_centre, plate_size = _add_plate(world, scene, ws) if scene.plate else (None, None)
    ball0 = _add_ball(world, scene, ws.centre_m.copy(), plate_centre)
    _add_chessboard(world, scene.chessboard, scene.floor_z_m - 1.0)
    poses = _add_stereo_pair(world, scene, ws)
    _add_view_camera(world, scene, ws)
    _add_actuators(spec, arm_joints, hold, servo, travel)
    model = _compile(spec, f"the scene for arm description {source}")
    kp, kv, limit = _servo_gains(model, arm, arm_joints, hold, servo, ws)
    for k, name in enumerate(arm_joints):
        act = spec.actuator(PREFIX + name)
        act.set_to_position(kp=float(kp[k]), kv=float(kv[k]))
        act.forcerange = [-float(limit[k]), float(limit[k])]
    model = _compile(spec, f"the scene for arm description {source}")
    return ArmScene(
        model=model,
        spec=spec,
        config=scene,
        servo=servo,
        workspace=ws,
        arm_joints=arm_joints,
        hold_joints=hold,
        kp=np.asarray(kp, dtype=float),
        kv=np.asarray(kv, dtype=float),
        force_limit=np.asarray(limit, dtype=float),
        camera_poses=poses,
        intrinsics=scene.intrinsics(),
        ball_start_m=ball0,
        plate_centre_m=plate_centre,
        plate_size_m=plate_size,
        jaw_travel_m=travel,
    )


def _check_inputs(
    arm: object, scene: ArmSceneConfig, servo: ArmServoConfig, physics_dt_s: float
) -> Path:
    """The arm's description file, after checking the settings and the arm."""
    if not isinstance(scene, ArmSceneConfig):
        raise SimulationError(f"scene must be an ArmSceneConfig, got {type(scene).__name__}")
    if not isinstance(servo, ArmServoConfig):
        raise SimulationError(f"servo must be an ArmServoConfig, got {type(servo).__name__}")
    if not (math.isfinite(physics_dt_s) and 0 < physics_dt_s <= 0.01):
        raise SimulationError(f"physics_dt_s must be in (0, 0.01] s, got {physics_dt_s}")
    source = getattr(arm, "source", None)
    tip = getattr(arm, "tip", None)
    joints = getattr(arm, "joint_names", None)
    if source is None or tip is None or joints is None or not Path(str(source)).is_file():
        raise SimulationError(
            f"the arm {getattr(arm, 'name', arm)!r} has no description file to simulate "
            "(build_arm_scene takes a MujocoArm from gpdmp.robot.arm.load_arm; the HOAP-3 has its "
            "own simulator, gpdmp.sim.MujocoRobot)"
        )
    return Path(str(source))


def _held_joints(
    base: mujoco.MjModel, source: Path, arm_joints: tuple[str, ...]
) -> dict[str, float]:
    """The description's other hinge/slide joints and their ``"home"`` values (checking the arm's)."""
    for j in arm_joints:
        if mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_JOINT, j) < 0:
            raise SimulationError(f"arm description {source} has no joint {j!r} (the arm has)")
    if np.any(base.jnt_type == mujoco.mjtJoint.mjJNT_FREE):
        raise SimulationError(
            f"arm description {source} has a free joint (a floating base): fix the base first"
        )
    key = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_KEY, "home")
    ref_qpos = (base.key_qpos[key] if key >= 0 else base.qpos0).copy()
    hold: dict[str, float] = {}
    for j in range(base.njnt):
        name = mujoco.mj_id2name(base, mujoco.mjtObj.mjOBJ_JOINT, j)
        if base.jnt_type[j] in _MOVABLE and name not in arm_joints and name:
            hold[name] = float(ref_qpos[base.jnt_qposadr[j]])
    return hold


def _tip_in_body(
    arm: object, base: mujoco.MjModel, source: Path
) -> tuple[str, np.ndarray, np.ndarray]:
    """The tip's body, and its position and orientation (w, x, y, z) in that body."""
    tip = arm.tip  # type: ignore[attr-defined]
    if getattr(arm, "tip_kind", "site") == "site":
        sid = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_SITE, tip)
        if sid < 0:
            raise SimulationError(f"arm description {source} has no site {tip!r} (the arm's tip)")
        tip_body = mujoco.mj_id2name(base, mujoco.mjtObj.mjOBJ_BODY, int(base.site_bodyid[sid]))
        return tip_body, base.site_pos[sid].copy(), base.site_quat[sid].copy()
    if mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, tip) < 0:
        raise SimulationError(f"arm description {source} has no body {tip!r} (the arm's tip)")
    return tip, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])


def _clean_description(
    spec: mujoco.MjSpec, arm_joints: tuple[str, ...], hold: dict[str, float]
) -> None:
    """Drop the keys (sizes change) and the servos on the arm's and held joints; hide the sites."""
    for k in list(spec.keys):
        spec.delete(k)
    for s in spec.sites:
        s.group = HIDDEN_GROUP
    for a in list(spec.actuators):
        if a.target in arm_joints or a.target in hold:
            spec.delete(a)


def _set_options(
    spec: mujoco.MjSpec, scene: ArmSceneConfig, physics_dt_s: float, ws: ArmWorkspace
) -> None:
    """Physics (time step, integrator, contacts off, gravity) and the renderer's settings."""
    spec.option.timestep = float(physics_dt_s)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.visual.global_.offwidth = max(scene.camera_size_px[0], scene.view_size_px[0], 640)
    spec.visual.global_.offheight = max(scene.camera_size_px[1], scene.view_size_px[1], 480)
    spec.visual.quality.offsamples = scene.antialias_samples
    spec.visual.quality.shadowsize = 0
    spec.visual.map.znear = 0.002
    spec.visual.map.zfar = 50.0
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]
    spec.visual.headlight.specular = [0.05, 0.05, 0.05]
    spec.stat.extent = 2.0 * ws.reach_m
    spec.stat.center = ws.centre_m / 2.0


def _tune_arm_joints(
    spec: mujoco.MjSpec,
    tip_body: str,
    arm_joints: tuple[str, ...],
    servo: ArmServoConfig,
    reach_m: float,
) -> None:
    """Armature, damping and gravity compensation of the arm's joints; visible stand-ins."""
    chain_bodies = _chain(spec, tip_body)
    for body in chain_bodies:
        if servo.gravity_compensation:
            body.gravcomp = 1.0
    for j in spec.joints:
        if j.name in arm_joints:
            if j.armature == 0:
                j.armature = servo.armature_kgm2
            damping = np.atleast_1d(np.asarray(j.damping, dtype=float)).copy()
            if damping[0] == 0:
                damping[0] = servo.joint_damping_nms_per_rad
                j.damping = damping if damping.size > 1 else float(damping[0])
            j.actgravcomp = bool(servo.gravity_compensation)
    _add_stand_ins(spec, chain_bodies, reach_m)


def _add_hand(
    spec: mujoco.MjSpec,
    tip_body: str,
    tip_pos: np.ndarray,
    tip_quat: np.ndarray,
    scene: ArmSceneConfig,
    servo: ArmServoConfig,
) -> float:
    """The hand frame and site at the tip, and the two jaws; returns the jaws' travel (m)."""
    hand = spec.body(tip_body).add_body(name=PREFIX + "hand_frame", pos=tip_pos, quat=tip_quat)
    hand.gravcomp = 1.0 if servo.gravity_compensation else 0.0
    hand.add_site(name=HAND_SITE, size=[0.004, 0, 0], group=HIDDEN_GROUP)
    if servo.hand != "jaws":
        return 0.0
    r = scene.ball_radius_m
    half_open = servo.finger_open_gap_m / 2.0
    travel = half_open - r
    if travel <= 0.002:
        raise SimulationError("finger_open_gap_m must exceed the ball's diameter by more than 4 mm")
    jaw = 0.004
    length = max(0.02, 1.2 * r)
    for name, side in zip(JAW_JOINTS, (1.0, -1.0), strict=True):
        b = hand.add_body(name=name, pos=[0.0, side * (half_open + jaw), 0.0])
        b.gravcomp = hand.gravcomp
        b.add_joint(
            name=name,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0.0, -side, 0.0],
            range=[0.0, travel],
            armature=0.01,
            damping=0.2,
        )
        b.mass = 0.02
        b.inertia = [4e-6, 4e-6, 4e-6]
        b.explicitinertial = True
        _geom(
            b,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.7 * r, jaw, length],
            pos=[0.0, 0.0, -0.3 * length],
            rgba=[0.2, 0.2, 0.24, 1.0],
        )
    return travel


def _add_room(spec: mujoco.MjSpec, scene: ArmSceneConfig, reach_m: float) -> None:
    """Sky, lights, floor and the materials of the ball and the chessboard."""
    world = spec.worldbody
    spec.add_texture(
        name=PREFIX + "sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.78, 0.84, 0.92],
        rgb2=[0.95, 0.96, 0.98],
        width=64,
        height=64,
    )
    for name, pos, direction, diffuse in (
        ("key", [0.6, -0.4, 2.0], [-0.3, 0.2, -1.0], [0.5, 0.5, 0.5]),
        ("fill", [-0.5, 0.6, 1.5], [0.4, -0.5, -1.0], [0.2, 0.2, 0.2]),
    ):
        world.add_light(
            name=PREFIX + name,
            pos=pos,
            dir=direction,
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
            diffuse=diffuse,
            castshadow=False,
        )
    _geom(
        world,
        name=PREFIX + "floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        pos=[0.0, 0.0, scene.floor_z_m],
        size=[4.0 * reach_m + 2.0, 4.0 * reach_m + 2.0, 0.1],
        rgba=[0.62, 0.64, 0.66, 1.0],
    )
    spec.add_material(name=PREFIX + "ball", rgba=list(scene.ball_rgba), specular=0.0,
                      shininess=0.0, emission=0.25)  # fmt: skip
    spec.add_material(name=PREFIX + "white", rgba=[1, 1, 1, 1], specular=0.0, emission=0.35)
    spec.add_material(name=PREFIX + "black", rgba=[0.02, 0.02, 0.02, 1], specular=0.0)


def _plate_box(scene: ArmSceneConfig, ws: ArmWorkspace) -> tuple[np.ndarray, np.ndarray, float]:
    """The plate's centre (x, y), size (x, y) and top height, metres."""
    centre = ws.centre_m
    top = centre[2] - scene.ball_radius_m if scene.plate_top_z_m is None else scene.plate_top_z_m
    if scene.marked_points_m is not None:
        pts = np.asarray(scene.marked_points_m)[:, :2]
        lo, hi = pts.min(axis=0) - scene.plate_margin_m, pts.max(axis=0) + scene.plate_margin_m
        pc, ps = (lo + hi) / 2, hi - lo
    elif scene.plate_size_m is not None:
        pc, ps = centre[:2], np.asarray(scene.plate_size_m)
    else:
        extent = np.maximum(ws.box_hi_m[:2] - ws.box_lo_m[:2], 0.0)
        pc, ps = centre[:2], np.maximum(0.4 * extent, 0.2)
    if top <= scene.floor_z_m + 0.02:
        raise SimulationError(
            f"the plate's top ({top:.3f} m) must be above the floor ({scene.floor_z_m:.3f} m)"
        )
    return pc, ps, top


def _add_plate(
    world: mujoco.MjsBody, scene: ArmSceneConfig, ws: ArmWorkspace
) -> tuple[np.ndarray, np.ndarray]:
    """The plate on its post and its marked points; returns its centre (x, y, top z) and size."""
    pc, ps, top = _plate_box(scene, ws)
    fz = scene.floor_z_m
    _geom(
        world,
        name=PREFIX + "plate",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[pc[0], pc[1], top - 0.005],
        size=[ps[0] / 2, ps[1] / 2, 0.005],
        rgba=[0.78, 0.79, 0.76, 1.0],
    )
    post = (top - 0.01 - fz) / 2
    _geom(
        world,
        name=PREFIX + "plate_post",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        pos=[pc[0], pc[1], fz + post],
        size=[0.02, post, 0],
        rgba=[0.5, 0.5, 0.52, 1.0],
    )
    for k, p in enumerate(scene.marked_points_m or ()):
        _geom(
            world,
            name=f"{PREFIX}mark{k}",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            pos=[p[0], p[1], p[2] - 0.0004],
            size=[0.006, 0.0005, 0],
            rgba=[0.08, 0.08, 0.12, 1.0],
        )
    return np.array([pc[0], pc[1], top]), np.asarray(ps, dtype=float)


def _add_ball(
    world: mujoco.MjsBody,
    scene: ArmSceneConfig,
    centre: np.ndarray,
    plate_centre: np.ndarray | None,
) -> np.ndarray:
    """The ball (a mocap body) at its start: given, on the plate or at the task centre."""
    r = scene.ball_radius_m
    if scene.ball_position_m is not None:
        ball0 = np.asarray(scene.ball_position_m, dtype=float)
    elif plate_centre is not None:
        ball0 = plate_centre + np.array([0.0, 0.0, r])
    else:
        ball0 = centre
    ball = world.add_body(name=BALL_BODY, mocap=True, pos=ball0)
    _geom(ball, name=BALL_BODY, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0],
          material=PREFIX + "ball", rgba=list(scene.ball_rgba))  # fmt: skip
    return ball0


def _stereo_midpoint(scene: ArmSceneConfig, ws: ArmWorkspace) -> tuple[np.ndarray, np.ndarray]:
    """The stereo pair's midpoint and the point it looks at, metres."""
    centre = ws.centre_m
    target = centre if scene.camera_target_m is None else np.asarray(scene.camera_target_m)
    if scene.camera_position_m is not None:
        mid = np.asarray(scene.camera_position_m, dtype=float)
    else:
        el, az = math.radians(scene.camera_elevation_deg), math.radians(scene.camera_azimuth_deg)
        f = ws.front
        side = np.array([-f[1], f[0], 0.0])  # the arm's left
        horiz = math.cos(az) * f + math.sin(az) * side
        direction = math.cos(el) * horiz + np.array([0.0, 0.0, math.sin(el)])
        if scene.camera_distance_m is not None:
            dist = float(scene.camera_distance_m)
        else:
            half = 0.5 * float(np.max(ws.box_hi_m - ws.box_lo_m))
            fov = math.radians(scene.camera_fovy_deg)
            dist = max(0.35, 1.2 * half / math.tan(0.5 * fov))
        mid = target + dist * direction
    if np.linalg.norm(target - mid) < 0.05:
        raise SimulationError("the stereo pair must be at least 5 cm from its target")
    return mid, target


def _add_stereo_pair(
    world: mujoco.MjsBody, scene: ArmSceneConfig, ws: ArmWorkspace
) -> dict[str, np.ndarray]:
    """The two cameras with their housings, a bar and a mast; returns their poses (OpenCV axes)."""
    mid, target = _stereo_midpoint(scene, ws)
    rot = _look_at(mid, target)
    right_vec = rot[:, 0]
    poses: dict[str, np.ndarray] = {}
    for name, cam_name, sign in (("left", LEFT_CAMERA, -1.0), ("right", RIGHT_CAMERA, 1.0)):
        pos = mid + sign * 0.5 * scene.baseline_m * right_vec
        world.add_camera(name=cam_name, pos=pos, quat=_quat(rot), fovy=scene.camera_fovy_deg)
        pose = np.eye(4)
        pose[:3, :3] = rot @ CV_TO_MJ_CAMERA
        pose[:3, 3] = pos
        poses[name] = pose
        # a small housing behind each lens (outside the camera's view)
        _geom(
            world,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=pos + 0.03 * rot[:, 2],  # MuJoCo cameras look along -z
            quat=_quat(rot),
            size=[0.02, 0.015, 0.02],
            rgba=[0.15, 0.15, 0.18, 1.0],
        )
    # a bar joining the housings and a mast to the floor: the pair stands on something
    back = mid + 0.05 * rot[:, 2]
    half_bar = 0.5 * scene.baseline_m * right_vec
    _geom(world, type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[*(back - half_bar), *(back + half_bar)],
          size=[0.01, 0, 0], rgba=[0.3, 0.3, 0.33, 1.0])  # fmt: skip
    fz = scene.floor_z_m
    if back[2] > fz + 0.05:
        _geom(
            world,
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            fromto=[back[0], back[1], fz, back[0], back[1], back[2]],
            size=[0.012, 0, 0],
            rgba=[0.3, 0.3, 0.33, 1.0],
        )
    return poses


def _add_view_camera(world: mujoco.MjsBody, scene: ArmSceneConfig, ws: ArmWorkspace) -> None:
    """The third-person camera (for GIFs): given, or beside and above the arm."""
    fz, reach, centre = scene.floor_z_m, ws.reach_m, ws.centre_m
    if scene.view_position_m is not None:
        vp = np.asarray(scene.view_position_m, dtype=float)
    else:
        f = ws.front
        side = np.array([-f[1], f[0], 0.0])
        a = math.radians(-55.0)
        horiz = math.cos(a) * f + math.sin(a) * side
        vp = np.array([0.0, 0.0, fz]) + 1.45 * reach * horiz
        vp[2] = fz + 0.75 * reach
    vt = (
        np.array([centre[0] / 2, centre[1] / 2, fz + 0.35 * reach])
        if scene.view_target_m is None
        else np.asarray(scene.view_target_m)
    )
    world.add_camera(name=VIEW_CAMERA, pos=vp, quat=_quat(_look_at(vp, vt)), fovy=45.0)


def _add_actuators(
    spec: mujoco.MjSpec,
    arm_joints: tuple[str, ...],
    hold: dict[str, float],
    servo: ArmServoConfig,
    travel: float,
) -> None:
    """Position servos: the arm's (gains set later from the inertia), the held joints', the jaws'."""
    for name in arm_joints:
        a = spec.add_actuator(name=PREFIX + name, target=name)
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=1.0, kv=0.1)
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-1e6, 1e6]
    for name in hold:
        a = spec.add_actuator(name=PREFIX + name, target=name)
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=servo.hold_kp, dampratio=1.0)
    for name in JAW_JOINTS if servo.hand == "jaws" else ():
        a = spec.add_actuator(name=PREFIX + name, target=name)
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=40.0, kv=1.5)
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-5.0, 5.0]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = [0.0, travel]


def _servo_gains(
    model: mujoco.MjModel,
    arm: object,
    arm_joints: tuple[str, ...],
    hold: dict[str, float],
    servo: ArmServoConfig,
    ws: ArmWorkspace,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """kp, kv from the inertia at the initial posture, and the force range from gravity."""
    n = len(arm_joints)
    data = mujoco.MjData(model)
    qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in arm_joints])
    dadr = np.array([model.jnt_dofadr[model.joint(j).id] for j in arm_joints])
    for name, value in hold.items():
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    data.qpos[qadr] = arm.initial_posture_rad  # type: ignore[attr-defined]
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    inertia = np.diag(full)[dadr]
    w = 2.0 * math.pi * servo.bandwidth_hz
    kp = _per_joint(servo.kp_nm_per_rad, n, "kp_nm_per_rad")
    kp = inertia * w * w if kp is None else kp
    kv = _per_joint(servo.kv_nms_per_rad, n, "kv_nms_per_rad")
    kv = 2.0 * servo.damping_ratio * np.sqrt(kp * inertia) if kv is None else kv
    limit = _per_joint(servo.torque_limit_nm, n, "torque_limit_nm")
    if limit is None:
        grav = np.zeros(n)
        for q in ws.postures_rad[:200]:
            data.qpos[qadr] = q
            data.qvel[:] = 0.0
            mujoco.mj_forward(model, data)
            grav = np.maximum(grav, np.abs(data.qfrc_bias[dadr]))
        limit = grav + 0.35 * kp
    return kp, kv, limit


def _chain(spec: mujoco.MjSpec, tip_body: str) -> list[mujoco.MjsBody]:
    body = spec.body(tip_body)
    chain = []
    while body is not None and body.name != "world" and body != spec.worldbody:
        chain.append(body)
        body = body.parent
    return chain[::-1]


def _add_stand_ins(spec: mujoco.MjSpec, chain: list[mujoco.MjsBody], reach: float) -> None:
    """A capsule from each bare chain body to its child, so that a mesh-less arm is visible."""
    radius = max(0.01, 0.035 * reach)
    for k, body in enumerate(chain):
        if any(g.group <= 2 and g.rgba[3] > 0 for g in body.geoms):
            continue
        child = chain[k + 1] if k + 1 < len(chain) else None
        end = np.asarray(child.pos, dtype=float) if child is not None else np.zeros(3)
        if np.linalg.norm(end) < 1e-4:
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[radius, 0, 0],
                rgba=[0.85, 0.86, 0.88, 1.0],
                contype=0,
                conaffinity=0,
                group=1,
            )
        else:
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=[0.0, 0.0, 0.0, *end],
                size=[radius, 0, 0],
                rgba=[0.85, 0.86, 0.88, 1.0],
                contype=0,
                conaffinity=0,
                group=1,
            )


def _add_chessboard(world: mujoco.MjsBody, cb: ChessboardSpec, park_z: float) -> None:
    bw, bh = cb.size_m
    body = world.add_body(name=BOARD_BODY, mocap=True, pos=[0.0, 0.0, park_z])
    _geom(
        body,
        name=PREFIX + "board",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[0.0, 0.0, -0.0017],
        size=[bw / 2, bh / 2, 0.0015],
        material=PREFIX + "white",
        rgba=[1.0, 1.0, 1.0, 1.0],
        group=CHESSBOARD_GROUP,
    )
    nx, ny = cb.inner_corners
    s = cb.square_m
    for i in range(nx + 1):
        for j in range(ny + 1):
            if (i + j) % 2 == 0:
                _geom(
                    body,
                    type=mujoco.mjtGeom.mjGEOM_BOX,
                    pos=[(i - nx / 2) * s, (j - ny / 2) * s, -0.0001],
                    size=[s / 2, s / 2, 0.0001],
                    material=PREFIX + "black",
                    rgba=[0.02, 0.02, 0.02, 1.0],
                    group=CHESSBOARD_GROUP,
                )
