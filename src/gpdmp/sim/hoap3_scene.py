"""Generate the MJCF of the simulated HOAP-3 and its scene from :mod:`gpdmp.robot.hoap3`.

One source of truth: every body frame of the arm and head is the modified-DH
frame of :class:`gpdmp.robot.hoap3.HOAP3` at zero joint angle, and every hinge turns
about that frame's z axis with the row's sign, so MuJoCo's ``qpos`` equals the
kinematic model's ``q`` exactly (theta offsets are baked into the body
orientations, signs into the joint axes). The world frame is the robot's base
frame (the waist joint: x forward, y left, z up), metres.
"""

from __future__ import annotations

import numpy as np

from gpdmp.errors import SimulationError
from gpdmp.robot.hoap3 import HOAP3, DHRow, dh_transform
from gpdmp.sim.hoap3_config import (  # noqa: F401  (the settings' old home)
    CHESSBOARD_GROUP,
    HIDDEN_GROUP,
    PAPER_VIEW_POSITION_M,
    PAPER_VIEW_TARGET_M,
    PLATE_PARKED_Z_M,
    ChessboardSpec,
    SceneConfig,
    ServoConfig,
    _check_plate_distance,
)


# ---------------------------------------------------------------------- helpers
def _f(x: float) -> str:
    """A float that round-trips exactly through MJCF text."""
    v = float(x)
    return "0" if v == 0.0 else repr(v)


def _v(xs: object) -> str:
    return " ".join(_f(x) for x in np.ravel(np.asarray(xs, dtype=float)))


def _quat(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=float).ravel())
    return q


def _pose_attrs(T: np.ndarray) -> str:
    return f'pos="{_v(T[:3, 3])}" quat="{_v(_quat(T[:3, :3]))}"'


def _row_zero(row: DHRow) -> np.ndarray:
    """The row's transform at zero joint angle (theta = theta_offset)."""
    return dh_transform(row.a_m, row.alpha_rad, row.d_m, row.theta_offset_rad)


def look_at_rotation(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rotation of a MuJoCo camera at ``position`` looking at ``target`` (its -z), +y up-ish."""
    fwd = np.asarray(target, float) - np.asarray(position, float)
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    return np.column_stack([right, up, -fwd])


#: OpenCV camera axes (x right, y down, z forward) -> MuJoCo camera axes (x right, y up, -z forward).
CV_TO_MJ_CAMERA = np.diag([1.0, -1.0, -1.0])


def _inertia_rod(mass: float, length: float, radius: float, axis: int) -> np.ndarray:
    """Diagonal inertia of a solid cylinder along ``axis`` (0, 1, 2)."""
    along = 0.5 * mass * radius**2
    across = mass * (3 * radius**2 + length**2) / 12.0
    out = np.full(3, across)
    out[axis] = along
    return out


def _capsule(p0: np.ndarray, p1: np.ndarray, r: float, rgba: str, name: str = "") -> str:
    nm = f'name="{name}" ' if name else ""
    return f'<geom {nm}type="capsule" fromto="{_v(p0)} {_v(p1)}" size="{_f(r)}" rgba="{rgba}"/>'


_GREY = "0.82 0.83 0.86 1"
_BLUE = "0.22 0.36 0.72 1"
_DARK = "0.25 0.25 0.28 1"


# ---------------------------------------------------------------------- MJCF
def build_mjcf(
    kinematics: HOAP3 | None = None,
    scene: SceneConfig | None = None,
    servo: ServoConfig | None = None,
    physics_dt_s: float = 1.0 / 1200.0,
) -> str:
    """The MJCF (XML text) of the simulated HOAP-3 upper body and its scene.

    Parameters
    ----------
    kinematics
        The kinematic model the bodies are built from (default :class:`HOAP3`).
    scene
        Table, plate, ball, chessboard and view camera (default :class:`SceneConfig`).
    servo
        Servo gains, masses and hand geometry (default :class:`ServoConfig`).
    physics_dt_s
        MuJoCo's time step, seconds.

    Returns
    -------
    str
        MJCF text; load it with ``mujoco.MjModel.from_xml_string``. Names:
        joints and actuators ``shoulder_pitch .. elbow``, ``head_pan``,
        ``head_tilt``, ``finger_a``, ``finger_b``; site ``hand``; cameras
        ``left_eye``, ``right_eye``, ``view``; mocap bodies ``ball`` and
        ``chessboard``.
    """
    kin = kinematics or HOAP3()
    scene = scene or SceneConfig()
    servo = servo or ServoConfig()
    if not (np.isfinite(physics_dt_s) and 0 < physics_dt_s <= 0.01):
        raise SimulationError(f"physics_dt_s must be in (0, 0.01] s, got {physics_dt_s}")
    travel = _finger_travel(scene, servo)
    floor_z = scene.table_top_z_m - 0.45
    out = [
        '<mujoco model="hoap3_upper_body">',
        *_header(kin, scene, physics_dt_s),
        *_assets(scene),
        "  <worldbody>",
        *_room(scene, floor_z),
        *_table(scene, floor_z),
        *(_upright_plate(scene) if scene.plate_upright else _flat_plate(scene)),
        *_ball(scene),
        *_chessboard(scene.chessboard, floor_z),
        *_torso(kin, floor_z),
        *_head(kin),
        *_arm(kin, scene, servo),
        "      </body>",  # shoulder mount
        "    </body>",  # chest
        "  </worldbody>",
        *_actuators(kin, servo, travel),
        "</mujoco>",
    ]
    return "\n".join(out) + "\n"


def _finger_travel(scene: SceneConfig, servo: ServoConfig) -> float:
    """How far each jaw slides to close on the ball, metres."""
    travel = servo.finger_open_gap_m / 2 - scene.ball_radius_m
    if travel <= 0.002:
        raise SimulationError("finger_open_gap_m must exceed the ball diameter by more than 4 mm")
    return travel


def _header(kin: HOAP3, scene: SceneConfig, physics_dt_s: float) -> list[str]:
    """Compiler, physics options and the renderer's settings."""
    cam = kin.camera
    off_w = max(cam.width_px, scene.view_size_px[0], 640)
    off_h = max(cam.height_px, scene.view_size_px[1], 480)
    return [
        '  <compiler angle="radian" autolimits="true" inertiafromgeom="auto"/>',
        f'  <option timestep="{_f(physics_dt_s)}" integrator="implicitfast" gravity="0 0 -9.81"/>',
        '  <statistic extent="1.0" center="0.1 -0.1 0.0"/>',
        "  <visual>",
        f'    <global offwidth="{off_w}" offheight="{off_h}"/>',
        f'    <quality shadowsize="0" offsamples="{scene.antialias_samples}" numslices="16" numstacks="10"/>',
        '    <map znear="0.004" zfar="20"/>',
        '    <headlight ambient="0.3 0.3 0.3" diffuse="0.3 0.3 0.3" specular="0.05 0.05 0.05"/>',
        "  </visual>",
    ]


def _assets(scene: SceneConfig) -> list[str]:
    """Sky, the ball's and the chessboard's materials, and the defaults."""
    return [
        "  <asset>",
        '    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.78 0.84 0.92" rgb2="0.95 0.96 0.98" width="64" height="64"/>',
        '    <material name="ball" rgba="'
        + _v(scene.ball_rgba)
        + '" specular="0" shininess="0" emission="0.25"/>',
        '    <material name="white" rgba="1 1 1 1" specular="0" emission="0.35"/>',
        '    <material name="black" rgba="0.02 0.02 0.02 1" specular="0"/>',
        "  </asset>",
        "  <default>",
        '    <geom contype="0" conaffinity="0" group="1"/>',
        '    <site group="' + str(HIDDEN_GROUP) + '"/>',
        "  </default>",
    ]


def _room(scene: SceneConfig, floor_z: float) -> list[str]:
    """Lights, floor and the third-person view camera."""
    vp = np.asarray(scene.view_position_m, float)
    vr = look_at_rotation(vp, np.asarray(scene.view_target_m, float))
    return [
        '    <light name="key" pos="0.6 -0.4 1.4" dir="-0.4 0.3 -1" directional="true" diffuse="0.5 0.5 0.5" castshadow="false"/>',
        '    <light name="fill" pos="-0.5 0.6 1.0" dir="0.4 -0.5 -1" directional="true" diffuse="0.2 0.2 0.2" castshadow="false"/>',
        f'    <geom name="floor" type="plane" pos="0 0 {_f(floor_z)}" size="3 3 0.1" rgba="0.62 0.64 0.66 1" group="0"/>',
        f'    <camera name="view" pos="{_v(vp)}" quat="{_v(_quat(vr))}" fovy="45"/>',
    ]


def _table(scene: SceneConfig, floor_z: float) -> list[str]:
    """The table top around the plate and its four legs."""
    tz = scene.table_top_z_m
    if scene.plate_upright:
        half = scene.plate_half_size_yz_m()
        yc, _ = scene.plate_center_yz_m
        t_lo = np.array([0.04, yc - half[0] - 0.06])
        t_hi = np.array([0.36, yc + half[0] + 0.06])
    else:
        pc, ps = scene.plate_box()
        t_lo = np.array([min(0.04, pc[0] - ps[0] / 2 - 0.05), pc[1] - ps[1] / 2 - 0.1])
        t_hi = np.array([pc[0] + ps[0] / 2 + 0.1, pc[1] + ps[1] / 2 + 0.1])
    tc, th = (t_lo + t_hi) / 2, (t_hi - t_lo) / 2
    out = [
        f'    <geom name="table" type="box" pos="{_v([tc[0], tc[1], tz - 0.015])}" size="{_v([th[0], th[1], 0.015])}" rgba="0.58 0.46 0.34 1" group="0"/>'
    ]
    leg_h = (tz - 0.03 - floor_z) / 2
    for sx in (-1, 1):
        for sy in (-1, 1):
            lp = [tc[0] + sx * (th[0] - 0.03), tc[1] + sy * (th[1] - 0.03), floor_z + leg_h]
            out.append(
                f'    <geom type="box" pos="{_v(lp)}" size="{_v([0.02, 0.02, leg_h])}" rgba="0.45 0.36 0.27 1" group="0"/>'
            )
    return out


def _upright_plate(scene: SceneConfig) -> list[str]:
    """The upright plate: a mocap body with its frame at the face's centre, x away from
    the robot (the plate lies behind its face), moved between the teacher's placements
    by ``set_plate``; a post down to the table, and the marks on its face."""
    half = scene.plate_half_size_yz_m()
    yc, zc = scene.plate_center_yz_m
    th_p = scene.plate_thickness_m
    face = scene.plate_face_x_m()
    p0 = [face, yc, zc] if face is not None else [0.2, yc, PLATE_PARKED_Z_M]
    out = [
        f'    <body name="plate" mocap="true" pos="{_v(p0)}">',
        f'      <geom name="plate" type="box" pos="{_v([th_p / 2, 0, 0])}" size="{_v([th_p / 2, half[0], half[1]])}" rgba="0.78 0.79 0.76 1" group="0"/>',
    ]
    post_h = (zc - half[1] - scene.table_top_z_m) / 2
    if post_h > 0:
        out.append(
            f'      <geom name="plate_post" type="cylinder" pos="{_v([th_p + 0.012, 0, -half[1] - post_h])}" size="{_v([0.012, post_h])}" rgba="0.5 0.5 0.52 1" group="0"/>'
        )
    if scene.plate_marks:
        # discs lying on the face (cylinder axis along -x)
        for k, (my, mz) in enumerate(scene.plate_marks_yz_m()):
            out.append(
                f'      <geom name="mark{k}" type="cylinder" pos="{_v([-0.0004, my - yc, mz - zc])}" quat="0.7071067811865476 0 0.7071067811865476 0" size="0.005 0.0005" rgba="0.08 0.08 0.12 1" group="0"/>'
            )
    out.append("    </body>")
    return out


def _flat_plate(scene: SceneConfig) -> list[str]:
    """The flat plate on its post, and the marked points on it."""
    pc, ps = scene.plate_box()
    pz = scene.plate_top_z_m
    post_h = (pz - 0.01 - scene.table_top_z_m) / 2
    out = [
        f'    <geom name="plate" type="box" pos="{_v([pc[0], pc[1], pz - 0.005])}" size="{_v([ps[0] / 2, ps[1] / 2, 0.005])}" rgba="0.78 0.79 0.76 1" group="0"/>',
        f'    <geom name="plate_post" type="cylinder" pos="{_v([pc[0], pc[1], scene.table_top_z_m + post_h])}" size="{_v([0.02, post_h])}" rgba="0.5 0.5 0.52 1" group="0"/>',
    ]
    if scene.marked_points_m is not None:
        for k, p in enumerate(scene.marked_points_m):
            out.append(
                f'    <geom name="mark{k}" type="cylinder" pos="{_v([p[0], p[1], p[2] - 0.0004])}" size="0.005 0.0005" rgba="0.08 0.08 0.12 1" group="0"/>'
            )
    return out


def _ball(scene: SceneConfig) -> list[str]:
    """The ball: a mocap body (scripted), contacts off."""
    return [
        f'    <body name="ball" mocap="true" pos="{_v(scene.default_ball_position())}">',
        f'      <geom name="ball" type="sphere" size="{_f(scene.ball_radius_m)}" material="ball" group="0"/>',
        "    </body>",
    ]


def _chessboard(cb: ChessboardSpec, floor_z: float) -> list[str]:
    """The chessboard: a mocap body parked below the floor, drawn only when its geom group is on."""
    bw, bh = cb.size_m
    out = [
        f'    <body name="chessboard" mocap="true" pos="0 0 {_f(floor_z - 1.0)}">',
        f'      <geom name="board" type="box" pos="0 0 -0.0017" size="{_v([bw / 2, bh / 2, 0.0015])}" material="white" group="{CHESSBOARD_GROUP}"/>',
    ]
    nx, ny = cb.inner_corners
    s = cb.square_m
    for i in range(nx + 1):
        for j in range(ny + 1):
            if (i + j) % 2 == 0:
                cx = (i - nx / 2) * s
                cy = (j - ny / 2) * s
                out.append(
                    f'      <geom type="box" pos="{_v([cx, cy, -0.0001])}" size="{_v([s / 2, s / 2, 0.0001])}" material="black" group="{CHESSBOARD_GROUP}"/>'
                )
    out.append("    </body>")
    return out


def _torso(kin: HOAP3, floor_z: float) -> list[str]:
    """The stand and the chest body (left open: the head and the arm go inside)."""
    chest = _row_zero(kin.chest_row)
    link1 = kin.dimensions.head_link1_m
    return [
        f'    <geom name="stand" type="cylinder" pos="{_v([-0.05, 0, (floor_z - 0.06) / 2])}" size="{_v([0.05, (-0.06 - floor_z) / 2])}" rgba="{_DARK}" group="0"/>',
        f'    <body name="chest" {_pose_attrs(chest)}>',
        f'      <geom name="torso" type="box" pos="-0.01 0 -0.1" size="0.05 0.08 0.1" rgba="{_GREY}"/>',
        f'      <geom type="box" pos="0.045 0 -0.09" size="0.005 0.07 0.06" rgba="{_BLUE}"/>',
        f'      <geom name="neck" type="cylinder" pos="0 0 {_f(link1 / 2)}" size="{_v([0.018, link1 / 2])}" rgba="{_DARK}"/>',
    ]


def _head(kin: HOAP3) -> list[str]:
    """The head: pan then tilt (the chest row is shared with the arm), the eye cameras."""
    hlim = kin.head_limits
    head_rows = ((kin.head_dh[1], 0), (kin.head_dh[2], 1))
    out: list[str] = []
    indent = "      "
    for row, k in head_rows:
        T = _row_zero(row)
        out.append(f'{indent}<body name="{row.joint}_link" {_pose_attrs(T)}>')
        out.append(
            f'{indent}  <joint name="{row.joint}" type="hinge" axis="0 0 {_f(row.sign)}" range="{_v(hlim[k])}" armature="0.002" damping="0.01"/>'
        )
        if k == 0:
            out.append(
                f'{indent}  <inertial pos="0 0 0" mass="0.05" diaginertia="2e-5 2e-5 2e-5"/>'
            )
        indent += "  "
    # in the tilt frame: x forward, y down, z left (at zero)
    out += [
        f'{indent}<inertial pos="0.01 -0.03 0" mass="0.35" diaginertia="0.0006 0.0005 0.0006"/>',
        f'{indent}<geom name="head" type="box" pos="0.005 -0.035 0" size="0.036 0.05 0.06" rgba="{_GREY}"/>',
        f'{indent}<geom type="box" pos="0.036 0.004 0" size="0.006 0.014 0.05" rgba="{_DARK}"/>',
    ]
    for eye in ("left", "right"):
        out += _eye(kin, eye, indent)
    for _ in head_rows:
        indent = indent[:-2]
        out.append(f"{indent}</body>")
    return out


def _eye(kin: HOAP3, eye: str, indent: str) -> list[str]:
    """One eye: its camera (MuJoCo axes), a lens and a site."""
    Tc = kin.camera_in_head(eye)
    Rm = Tc[:3, :3] @ CV_TO_MJ_CAMERA
    lens = Tc[:3, 3] - np.array([0.007, 0.0, 0.0])
    return [
        f'{indent}<camera name="{eye}_eye" pos="{_v(Tc[:3, 3])}" quat="{_v(_quat(Rm))}" fovy="{_f(kin.camera.fovy_deg)}"/>',
        f'{indent}<geom type="cylinder" pos="{_v(lens)}" quat="0.7071067811865476 0 0.7071067811865476 0" size="0.009 0.0045" rgba="0.05 0.05 0.08 1"/>',
        f'{indent}<site name="{eye}_eye" pos="{_v(Tc[:3, 3])}" size="0.003"/>',
    ]


def _link_geoms(
    kin: HOAP3, servo: ServoConfig
) -> dict[str, tuple[list[str], list[float], np.ndarray]]:
    """Each arm joint frame's geoms, centre of mass and diagonal inertia."""
    masses = servo.link_masses_kg
    l2, l3 = kin.dimensions.arm_link2_m, kin.dimensions.arm_link3_m
    return {
        "shoulder_pitch": (
            [f'<geom type="cylinder" pos="0 0 0" size="0.028 0.02" rgba="{_GREY}"/>'],
            [0.0, 0.0, 0.0],
            _inertia_rod(masses[0], 0.04, 0.028, 2),
        ),
        "shoulder_roll": (
            [f'<geom type="sphere" size="0.03" rgba="{_BLUE}"/>'],
            [0.0, 0.0, 0.0],
            np.full(3, 0.4 * masses[1] * 0.03**2),
        ),
        # yaw frame: origin at the elbow, z along the upper arm (shoulder at z = -l2)
        "shoulder_yaw": (
            [_capsule(np.array([0, 0, -l2 + 0.02]), np.array([0, 0, -0.02]), 0.024, _GREY)],
            [0.0, 0.0, -l2 / 2],
            _inertia_rod(masses[2], l2, 0.024, 2),
        ),
        # elbow frame: forearm along +y, hand end at y = l3
        "elbow": (
            [
                f'<geom type="cylinder" size="0.026 0.024" rgba="{_BLUE}"/>',
                _capsule(np.array([0, 0.02, 0]), np.array([0, l3 - 0.05, 0]), 0.021, _GREY),
                f'<geom name="palm" type="box" pos="{_v([0, l3 - 0.03, 0])}" size="0.02 0.008 0.03" rgba="{_DARK}"/>',
                f'<site name="hand" pos="{_v(kin.hand_offset_m)}" size="0.004"/>',
            ],
            [0.0, 0.6 * l3, 0.0],
            _inertia_rod(masses[3], l3, 0.022, 1),
        ),
    }


def _arm(kin: HOAP3, scene: SceneConfig, servo: ServoConfig) -> list[str]:
    """The right arm: shoulder mount (fixed; left open), pitch, roll, yaw, elbow, fingers."""
    lim = kin.joint_limits
    grav = "1" if servo.gravity_compensation else "0"
    rows = kin.arm_dh[1:]
    out = [
        f'      <body name="shoulder_mount" {_pose_attrs(_row_zero(rows[0]))}>',
        f'        <geom type="cylinder" pos="0 0 0.02" size="0.03 0.02" rgba="{_BLUE}"/>',
    ]
    indent = "        "
    joint_rows = rows[1:]
    link_geoms = _link_geoms(kin, servo)
    for k, row in enumerate(joint_rows):
        T = _row_zero(row)
        geoms, com, inertia = link_geoms[row.joint]
        out.append(f'{indent}<body name="{row.joint}_link" {_pose_attrs(T)} gravcomp="{grav}">')
        out.append(
            f'{indent}  <joint name="{row.joint}" type="hinge" axis="0 0 {_f(row.sign)}" range="{_v(lim[k])}" '
            f'armature="{_f(servo.arm_armature_kgm2)}" damping="{_f(servo.arm_damping_nms_per_rad)}" '
            f'actuatorgravcomp="{"true" if servo.gravity_compensation else "false"}"/>'
        )
        out.append(
            f'{indent}  <inertial pos="{_v(com)}" mass="{_f(servo.link_masses_kg[k])}" diaginertia="{_v(inertia)}"/>'
        )
        out += [f"{indent}  {g}" for g in geoms]
        indent += "  "
    out += _fingers(kin, scene, servo, indent, grav)
    for _ in joint_rows:
        indent = indent[:-2]
        out.append(f"{indent}</body>")
    return out


def _fingers(
    kin: HOAP3, scene: SceneConfig, servo: ServoConfig, indent: str, grav: str
) -> list[str]:
    """Two jaws sliding along the elbow axis (z of the elbow frame), closing
    symmetrically around the hand site."""
    half_open = servo.finger_open_gap_m / 2
    jaw_half = 0.004
    travel = _finger_travel(scene, servo)
    out: list[str] = []
    for name, side in (("finger_a", 1.0), ("finger_b", -1.0)):
        pos = kin.hand_offset_m + np.array([0.0, 0.0, side * (half_open + jaw_half)])
        out += [
            f'{indent}<body name="{name}" pos="{_v(pos)}" gravcomp="{grav}">',
            f'{indent}  <joint name="{name}" type="slide" axis="0 0 {_f(-side)}" range="0 {_f(travel)}" armature="0.01" damping="0.2"/>',
            f'{indent}  <inertial pos="0 0 0" mass="0.02" diaginertia="4e-6 4e-6 4e-6"/>',
            f'{indent}  <geom type="box" pos="0 -0.012 0" size="{_v([0.011, 0.032, jaw_half])}" rgba="{_DARK}"/>',
            f"{indent}</body>",
        ]
    return out


def _actuators(kin: HOAP3, servo: ServoConfig, travel: float) -> list[str]:
    """Position servos of the arm, the head and the fingers."""
    hlim = kin.head_limits
    tl = servo.torque_limit_nm
    out = ["  <actuator>"]
    for k, name in enumerate(kin.joint_names):
        out.append(
            f'    <position name="{name}" joint="{name}" kp="{_f(servo.arm_kp_nm_per_rad[k])}" kv="{_f(servo.arm_kv_nms_per_rad[k])}" '
            f'forcerange="{_f(-tl)} {_f(tl)}"/>'
        )
    for k, name in enumerate(kin.head_joint_names):
        out.append(
            f'    <position name="{name}" joint="{name}" kp="{_f(servo.head_kp_nm_per_rad)}" '
            f'kv="{_f(servo.head_kv_nms_per_rad)}" forcerange="-1.5 1.5" ctrlrange="{_v(hlim[k])}"/>'
        )
    for name in ("finger_a", "finger_b"):
        out.append(
            f'    <position name="{name}" joint="{name}" kp="{_f(servo.finger_kp_n_per_m)}" '
            f'kv="{_f(servo.finger_kv_ns_per_m)}" forcerange="-5 5" ctrlrange="0 {_f(travel)}"/>'
        )
    out.append("  </actuator>")
    return out
