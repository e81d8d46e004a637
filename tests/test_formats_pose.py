"""The final hand orientation from the importers (LeRobot, ROS 2 bags, HDF5, CSV).

The data are Panda top grasps solved by inverse kinematics (position and tool
rotation) at yaws spread over +-60 deg about the front, and a second set whose
yaws cross +-180 deg (a linear treatment of the yaw would split it in two).
Each set is written in the other tool's format, imported with the pose taken
from a feature / topic / dataset / columns, learned with
``Skill.from_demonstrations(..., context="position_yaw")`` (no robot: the yaw
comes from the imported metadata) and queried at held-out positions and yaws;
the predicted goal posture's yaw by the Panda's ``tip_pose`` must be the queried one.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
pytest.importorskip("rosbags")

from _formats_helpers import min_jerk, ok, one_error, stored  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from gpdmp.core import rotation as rot  # noqa: E402
from gpdmp.formats import FormatError, open_reader  # noqa: E402
from gpdmp.formats.base import pose_metadata  # noqa: E402
from gpdmp.learning.skill import Skill  # noqa: E402
from gpdmp.robot.arm import load_arm  # noqa: E402
from gpdmp.teach.arm import solve_pose_postures  # noqa: E402

ARM = load_arm("panda")
NAMES = tuple(ARM.joint_names)
FPS = 50
DURATION_S = 1.5
Q0 = np.asarray(ARM.initial_posture_rad, dtype=float)
#: start postures: the initial one (tool yaw 0), and one turned by pi about the flange
START = {"front": Q0, "back": Q0 - np.r_[0, 0, 0, 0, 0, 0, np.pi]}
#: yaw ranges (deg) of the two sets: +-60 about the front; 150 .. 200 (crosses +-180)
YAWS_DEG = {"front": (-60.0, 60.0), "back": (150.0, 200.0)}


def _lo_hi(kind: str) -> tuple[np.ndarray, np.ndarray]:
    return np.array([0.40, -0.12, 0.18]), np.array([0.58, 0.12, 0.34])


def panda_top_grasps(kind: str, n: int, seed: int) -> tuple[list[np.ndarray], np.ndarray]:
    """n reaches (T, 7) rad to top grasps, and their final tool poses (n, 4, 4)."""
    rng = np.random.default_rng(seed)
    lo, hi = _lo_hi(kind)
    # a product design: every position of a 3 x 3 x 2 grid at three yaws (low, middle,
    # high of the range, each jittered by up to +-5 deg), so that the held-out
    # (position, yaw) queries inside are covered by the workspace model
    grid = np.stack(np.meshgrid(*[np.linspace(0, 1, k) for k in (3, 3, 2)], indexing="ij"), -1)
    a, b = YAWS_DEG[kind]
    levels = np.array([a + 5, 0.5 * (a + b), b - 5])
    cells = [(g, y) for g in grid.reshape(-1, 3) for y in levels]
    chosen = rng.permutation(len(cells))[:n]
    pos = lo + (hi - lo) * np.array([cells[i][0] for i in chosen])
    yaw = np.deg2rad([cells[i][1] + rng.uniform(-5, 5) for i in chosen])
    q_goal, miss_m, miss_rad = solve_pose_postures(
        ARM, pos, rot.top_grasp(yaw), START[kind], START[kind], iterations=300
    )
    # near a joint limit a grasp may miss by a degree: the stored pose is the FK anyway
    assert miss_m.max() < 1e-3 and miss_rad.max() < 0.05, (miss_m.max(), miss_rad.max())
    t = np.arange(round(DURATION_S * FPS) + 1) / FPS
    trajectories = [min_jerk(t, START[kind], g, DURATION_S) for g in q_goal]
    poses = np.asarray(ARM.tip_pose(np.stack([q[-1] for q in trajectories])), dtype=float)
    return trajectories, poses


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    return rot.to_quaternion(R)


def to_xyzw(q_wxyz: np.ndarray, flip: bool) -> np.ndarray:
    q = np.asarray(q_wxyz)[[1, 2, 3, 0]]
    return -q if flip else q  # the same rotation: the stored one must not change


# --------------------------------------------------------------------------- LeRobot


def write_lerobot_dataset(
    root: Path, trajectories: list[np.ndarray], poses: np.ndarray, *, bad: dict | None = None
) -> Path:
    """A LeRobotDataset v3 folder written with pyarrow, with the hand pose as features.

    ``observation.ee_quat`` (x, y, z, w; every other episode's sign flipped),
    ``observation.ee_pose`` (x, y, z, qx, qy, qz, qw), ``observation.ee_rot``
    ([3, 3]), ``observation.ee_quat_wxyz`` (w, x, y, z), repeated on every frame.
    ``bad`` = {episode: quaternion xyzw} replaces the ee_quat of those episodes.
    """
    cols: dict[str, list] = {
        k: []
        for k in (
            "observation.state",
            "observation.ee_quat",
            "observation.ee_pose",
            "observation.ee_rot",
            "observation.ee_quat_wxyz",
            "timestamp",
            "frame_index",
            "episode_index",
            "index",
            "task_index",
        )
    }
    episodes, total = [], 0
    for e, (q, pose) in enumerate(zip(trajectories, poses, strict=True)):
        t = q.shape[0]
        qw = quat_wxyz(pose[:3, :3])
        xyzw = to_xyzw(qw, flip=e % 2 == 1)
        if bad and e in bad:
            xyzw = np.asarray(bad[e], dtype=float)
        cols["observation.state"] += list(q)
        cols["observation.ee_quat"] += [xyzw] * t
        cols["observation.ee_pose"] += [np.r_[pose[:3, 3], to_xyzw(qw, False)]] * t
        cols["observation.ee_rot"] += [[list(r) for r in pose[:3, :3]]] * t
        cols["observation.ee_quat_wxyz"] += [qw] * t
        cols["timestamp"] += list((np.arange(t) / FPS).astype(np.float32))
        cols["frame_index"] += list(range(t))
        cols["episode_index"] += [e] * t
        cols["index"] += list(range(total, total + t))
        cols["task_index"] += [0] * t
        episodes.append(
            {
                "episode_index": e,
                "tasks": ["top grasp"],
                "length": t,
                "data/chunk_index": 0,
                "data/file_index": 0,
                "dataset_from_index": total,
                "dataset_to_index": total + t,
            }
        )
        total += t
    vec = pa.list_(pa.float64())
    table = pa.table(
        {
            "observation.state": pa.array(cols["observation.state"], type=vec),
            "observation.ee_quat": pa.array(cols["observation.ee_quat"], type=vec),
            "observation.ee_pose": pa.array(cols["observation.ee_pose"], type=vec),
            "observation.ee_rot": pa.array(cols["observation.ee_rot"], type=pa.list_(vec)),
            "observation.ee_quat_wxyz": pa.array(cols["observation.ee_quat_wxyz"], type=vec),
            "timestamp": pa.array(cols["timestamp"], type=pa.float32()),
            "frame_index": pa.array(cols["frame_index"], type=pa.int64()),
            "episode_index": pa.array(cols["episode_index"], type=pa.int64()),
            "index": pa.array(cols["index"], type=pa.int64()),
            "task_index": pa.array(cols["task_index"], type=pa.int64()),
        }
    )
    (root / "data" / "chunk-000").mkdir(parents=True)
    pq.write_table(table, root / "data/chunk-000/file-000.parquet", row_group_size=64)
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    pq.write_table(
        pa.Table.from_pylist(episodes), root / "meta/episodes/chunk-000/file-000.parquet"
    )
    pq.write_table(
        pa.table({"task_index": [0], "task": ["top grasp"]}), root / "meta" / "tasks.parquet"
    )
    scalar = {"shape": [1], "names": None}
    features = {
        "observation.state": {"dtype": "float64", "shape": [7], "names": list(NAMES)},
        "observation.ee_quat": {"dtype": "float64", "shape": [4], "names": list("xyzw")},
        "observation.ee_pose": {"dtype": "float64", "shape": [7], "names": None},
        "observation.ee_rot": {"dtype": "float64", "shape": [3, 3], "names": None},
        "observation.ee_quat_wxyz": {"dtype": "float64", "shape": [4], "names": list("wxyz")},
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
    }
    info = {
        "codebase_version": "v3.0",
        "robot_type": "panda",
        "total_episodes": len(trajectories),
        "total_frames": total,
        "total_tasks": 1,
        "chunks_size": 1000,
        "fps": FPS,
        "splits": {"train": f"0:{len(trajectories)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": None,
        "features": features,
    }
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=4))
    return root


def _check_stored(demos, poses: np.ndarray, atol: float = 1e-9) -> None:
    assert len(demos) == len(poses)
    for d, pose in zip(demos, poses, strict=True):
        want = rot.canonical(quat_wxyz(pose[:3, :3]))
        np.testing.assert_allclose(d.metadata["final_quat_wxyz"], want, atol=atol)
        assert d.metadata["final_quat_wxyz"][0] >= 0  # sign-canonical
        assert abs(rot.yaw_difference(d.metadata["final_yaw_rad"], rot.yaw_of(pose[:3, :3]))) < 1e-7


def _heldout_yaw_errors(demos, kind: str, seed: int = 99, n: int = 8) -> tuple[float, float]:
    """Learn a position_yaw skill (yaw from the metadata), query held-out top grasps.

    Returns the largest yaw error (deg) of the predicted goal through the Panda's
    tip_pose and the largest position error (m).
    """
    skill = Skill.from_demonstrations(
        demos,
        context="position_yaw",
        n_basis=8,
        hyperparameters="shared",
        workspace_options={"n_ellipsoids": 1},  # the grid is one box
    )
    rng = np.random.default_rng(seed)
    lo, hi = _lo_hi(kind)
    a, b = YAWS_DEG[kind]
    shrink = 0.25  # inside the demonstrations' box and yaw range
    worst_yaw, worst_pos = 0.0, 0.0
    for _ in range(n):
        p = lo + (hi - lo) * (shrink + (1 - 2 * shrink) * rng.random(3))
        yaw = np.deg2rad(a + (b - a) * (shrink + (1 - 2 * shrink) * rng.random()))
        yaw = float(rot.wrap_angle(yaw))  # near 180 deg this is sometimes -179.x
        answer = skill.query(p, yaw_rad=yaw)
        pose = np.asarray(ARM.tip_pose(answer.goal), dtype=float)
        err = abs(float(rot.yaw_difference(rot.yaw_of(pose[:3, :3]), yaw)))
        worst_yaw = max(worst_yaw, np.rad2deg(err))
        worst_pos = max(worst_pos, float(np.linalg.norm(pose[:3, 3] - p)))
    return worst_yaw, worst_pos


@pytest.fixture(scope="module")
def front():
    return panda_top_grasps("front", 54, seed=1)


@pytest.fixture(scope="module")
def back():
    return panda_top_grasps("back", 54, seed=2)


def test_pose_metadata_shapes_orders_and_sign():
    R = rot.top_grasp(np.deg2rad(179.0))
    q = rot.to_quaternion(R)
    want = {"final_quat_wxyz": list(rot.canonical(q)), "final_yaw_rad": float(rot.yaw_of(R))}
    assert abs(np.rad2deg(want["final_yaw_rad"]) - 179.0) < 1e-9
    for value, order in (
        (q, "wxyz"),
        (-q, "wxyz"),
        (to_xyzw(q, False), "xyzw"),
        (to_xyzw(q, True), "xyzw"),
        (np.r_[0.5, 0.1, 0.2, to_xyzw(q, True)], "xyzw"),
        (R, "xyzw"),
        (R.ravel(), "xyzw"),
    ):
        got = pose_metadata(value, quat_order=order)
        np.testing.assert_allclose(got["final_quat_wxyz"], want["final_quat_wxyz"], atol=1e-12)
        assert abs(got["final_yaw_rad"] - want["final_yaw_rad"]) < 1e-12
    # a yaw just past -180: the other side of the cut, stored as about -179 deg
    got = pose_metadata(rot.top_grasp(np.deg2rad(181.0)))
    assert abs(np.rad2deg(got["final_yaw_rad"]) + 179.0) < 1e-9


@pytest.mark.parametrize(
    "value, message",
    [
        ([0.0, 0.0, 0.0, 0.0], "norm 0.000000"),
        ([0.0, 0.0, 0.0, 0.99], "not a unit quaternion"),
        ([0.0, 0.0, 0.0, 1.01], "not a unit quaternion"),
        ([np.nan, 0.0, 0.0, 1.0], "not finite"),
        ([np.inf, 0.0, 0.0, 1.0], "not finite"),
        ([0.0, 0.0, 1.0], "shape (3,)"),
        (np.diag([1.0, 1.0, -1.0]), "not a rotation matrix"),
        (2 * np.eye(3), "not a rotation matrix"),
        ([0.0, 0.0, 0.0, 1.0, 0.0], "shape (5,)"),
    ],
)
def test_bad_poses_are_refused(value, message):
    with pytest.raises(FormatError, match=r"^ep 3: ") as info:
        pose_metadata(value, where="ep 3: ")
    assert message in str(info.value)
    # a quaternion whose norm is within 1e-3 of 1 is taken (and normalized)
    got = pose_metadata([0.0, 0.0, 0.0, 1.0009])
    np.testing.assert_allclose(got["final_quat_wxyz"], [1, 0, 0, 0])


@pytest.mark.parametrize(
    "kind, options",
    [
        ("front", ["--pose-feature", "observation.ee_quat"]),
        ("back", ["--pose-feature", "observation.ee_quat"]),
        ("front", ["--pose-feature", "observation.ee_pose", "--quat-order", "xyzw"]),
        ("front", ["--pose-feature", "observation.ee_rot"]),
        ("back", ["--pose-feature", "observation.ee_quat_wxyz", "--quat-order", "wxyz"]),
        ("back", ["--pose-feature", "fk", "--robot", "panda"]),
    ],
    ids=["quat-front", "quat-back", "pose7", "matrix", "wxyz", "fk"],
)
def test_lerobot_pose_feature_learn_query_yaw(kind, options, front, back, tmp_path):
    trajectories, poses = front if kind == "front" else back
    root = write_lerobot_dataset(tmp_path / "ds", trajectories, poses)
    db = tmp_path / "demos.sqlite"
    result = ok(["db", "import", "--db", db, "--in", root, "--endpoint", "observation.ee_pose",
                 *options])  # fmt: skip
    assert f"imported {len(poses)} demonstrations" in result.output
    demos = stored(db)
    _check_stored(demos, poses, atol=1e-9)
    yaws = np.rad2deg([d.metadata["final_yaw_rad"] for d in demos])
    if kind == "back":  # the set straddles the cut at +-180 deg
        assert yaws.max() > 170 and yaws.min() < -160
    worst_yaw_deg, worst_pos_m = _heldout_yaw_errors(demos, kind)
    assert worst_yaw_deg < 3.0, worst_yaw_deg
    assert worst_pos_m < 0.02, worst_pos_m


def test_lerobot_pose_fk_equals_the_forward_kinematics(front, tmp_path):
    trajectories, poses = front
    root = write_lerobot_dataset(tmp_path / "ds", trajectories[:6], poses[:6])
    reader = open_reader(root, pose_feature="fk", robot="panda")
    for d in reader:
        R = np.asarray(ARM.tip_pose(d.positions[-1]), dtype=float)[:3, :3]
        np.testing.assert_allclose(
            d.metadata["final_quat_wxyz"], rot.canonical(rot.to_quaternion(R)), atol=1e-12
        )
        assert d.metadata["final_yaw_rad"] == pytest.approx(float(rot.yaw_of(R)), abs=1e-12)


@pytest.mark.parametrize(
    "bad, message",
    [
        ([0.0, 0.0, 0.0, 0.9], "episode 3: the hand quaternion (xyzw)"),
        ([np.nan, 0.0, 0.0, 1.0], "episode 3: the hand pose"),
        ([0.0, 0.0, 0.0, 0.0], "episode 3: the hand quaternion"),
    ],
)
def test_lerobot_bad_quaternion_refused_nothing_written(front, tmp_path, bad, message):
    trajectories, poses = front
    root = write_lerobot_dataset(tmp_path / "ds", trajectories[:5], poses[:5], bad={3: bad})
    db = tmp_path / "demos.sqlite"
    line = one_error(
        ["db", "import", "--db", db, "--in", root, "--pose-feature", "observation.ee_quat"]
    )
    assert message in line and "not" in line
    assert not db.exists() or stored(db) == []


@pytest.mark.parametrize(
    "options, message",
    [
        (["--pose-feature", "observation.nope"], "--pose-feature: no feature 'observation.nope'"),
        (["--pose-feature", "timestamp"], "has shape [1]; accepted: 4: a quaternion"),
        (["--pose-feature", "fk"], "--pose-feature fk needs --robot"),
        (["--pose", "/tool"], "--pose does not apply to --format lerobot"),
    ],
)
def test_lerobot_wrong_pose_options(front, tmp_path, options, message):
    trajectories, poses = front
    root = write_lerobot_dataset(tmp_path / "ds", trajectories[:2], poses[:2])
    line = one_error(["db", "import", "--db", tmp_path / "d.sqlite", "--in", root, *options])
    assert message in line


def test_lerobot_state_feature_of_width_7_is_taken_as_a_pose_only_when_a_rotation(front, tmp_path):
    # observation.state has 7 values: read as position + quaternion its "quaternion" is
    # joints 4..7, not of unit norm: refused (not silently stored)
    trajectories, poses = front
    root = write_lerobot_dataset(tmp_path / "ds", trajectories[:2], poses[:2])
    line = one_error(
        ["db", "import", "--db", tmp_path / "d.sqlite", "--in", root,
         "--pose-feature", "observation.state"]
    )  # fmt: skip
    assert "episode 0: the hand quaternion" in line and "not a unit quaternion" in line


# --------------------------------------------------------------------------- ROS 2 bags

TS = get_typestore(Stores.ROS2_HUMBLE)
JointState = TS.types["sensor_msgs/msg/JointState"]
PoseStamped = TS.types["geometry_msgs/msg/PoseStamped"]
Pose = TS.types["geometry_msgs/msg/Pose"]
Point = TS.types["geometry_msgs/msg/Point"]
Quaternion = TS.types["geometry_msgs/msg/Quaternion"]
TransformStamped = TS.types["geometry_msgs/msg/TransformStamped"]
Transform = TS.types["geometry_msgs/msg/Transform"]
Vector3 = TS.types["geometry_msgs/msg/Vector3"]
Header = TS.types["std_msgs/msg/Header"]
Time = TS.types["builtin_interfaces/msg/Time"]
T0 = 1_700_000_000.0


def _stamp(t: float) -> Time:
    ns = round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def write_pose_bag(
    path: Path,
    trajectories: list[np.ndarray],
    poses: np.ndarray,
    *,
    bad: dict | None = None,
    storage: StoragePlugin = StoragePlugin.SQLITE3,
) -> Path:
    """/joint_states, /tool_pose (PoseStamped at each reach's end) and /tool_tf
    (TransformStamped, the same pose, sign flipped), one reach after another with
    1 s pauses. ``bad`` = {reach: quaternion xyzw} for /tool_tf."""
    with Writer(path, version=9, storage_plugin=storage) as w:
        js = w.add_connection("/joint_states", JointState.__msgtype__, typestore=TS)
        ps = w.add_connection("/tool_pose", PoseStamped.__msgtype__, typestore=TS)
        tf = w.add_connection("/tool_tf", TransformStamped.__msgtype__, typestore=TS)
        events = []
        t0 = T0
        for k, (q, pose) in enumerate(zip(trajectories, poses, strict=True)):
            times = t0 + np.arange(q.shape[0]) / FPS
            for t, row in zip(times, q, strict=True):
                msg = JointState(
                    header=Header(stamp=_stamp(t), frame_id=""),
                    name=list(NAMES),
                    position=row,
                    velocity=np.zeros(0),
                    effort=np.zeros(0),
                )
                events.append((t, js, TS.serialize_cdr(msg, msg.__msgtype__)))
            x, y, z, qw = *pose[:3, 3], quat_wxyz(pose[:3, :3])
            o = to_xyzw(qw, False)
            msg = PoseStamped(
                header=Header(stamp=_stamp(times[-1] - 0.1), frame_id="panda_link0"),
                pose=Pose(
                    position=Point(x=x, y=y, z=z),
                    orientation=Quaternion(x=o[0], y=o[1], z=o[2], w=o[3]),
                ),
            )
            events.append((times[-1] - 0.1, ps, TS.serialize_cdr(msg, msg.__msgtype__)))
            o = to_xyzw(qw, True) if not (bad and k in bad) else np.asarray(bad[k], dtype=float)
            msg = TransformStamped(
                header=Header(stamp=_stamp(times[-1] - 0.05), frame_id="panda_link0"),
                child_frame_id="panda_hand",
                transform=Transform(
                    translation=Vector3(x=x, y=y, z=z),
                    rotation=Quaternion(x=o[0], y=o[1], z=o[2], w=o[3]),
                ),
            )
            events.append((times[-1] - 0.05, tf, TS.serialize_cdr(msg, msg.__msgtype__)))
            t0 = times[-1] + 1.0
        events.sort(key=lambda e: e[0])
        for t, conn, raw in events:
            w.write(conn, round(t * 1e9), raw)
    return path


@pytest.mark.parametrize(
    "kind, options",
    [
        ("front", ["--endpoint", "/tool_pose"]),
        ("back", ["--endpoint", "/tool_pose"]),
        ("back", ["--endpoint", "fk", "--robot", "panda", "--pose", "/tool_tf"]),
        ("front", ["--endpoint", "fk", "--robot", "panda", "--pose", "fk"]),
    ],
    ids=["endpoint-pose-front", "endpoint-pose-back", "pose-topic", "pose-fk"],
)
def test_rosbag_pose_learn_query_yaw(kind, options, front, back, tmp_path):
    trajectories, poses = front if kind == "front" else back
    bag = write_pose_bag(tmp_path / "bag", trajectories, poses)
    db = tmp_path / "demos.sqlite"
    result = ok(["db", "import", "--db", db, "--in", bag, "--gap", "0.5", *options])
    assert f"imported {len(poses)} demonstrations" in result.output
    demos = stored(db)
    _check_stored(demos, poses, atol=1e-9)
    for d, pose in zip(demos, poses, strict=True):
        np.testing.assert_allclose(d.endpoint, pose[:3, 3], atol=1e-9)
    worst_yaw_deg, worst_pos_m = _heldout_yaw_errors(demos, kind)
    assert worst_yaw_deg < 3.0, worst_yaw_deg
    assert worst_pos_m < 0.02, worst_pos_m


def test_rosbag_pose_fk_equals_the_forward_kinematics(back, tmp_path):
    trajectories, poses = back
    bag = write_pose_bag(tmp_path / "bag", trajectories[:5], poses[:5], storage=StoragePlugin.MCAP)
    demos = list(open_reader(bag, gap_s=0.5, pose="fk", robot="panda"))
    assert len(demos) == 5
    for d in demos:
        R = np.asarray(ARM.tip_pose(d.positions[-1]), dtype=float)[:3, :3]
        np.testing.assert_allclose(
            d.metadata["final_quat_wxyz"], rot.canonical(rot.to_quaternion(R)), atol=1e-12
        )
        assert d.endpoint is None  # --pose fk gives the orientation only


def test_rosbag_bad_quaternion_refused_nothing_written(front, tmp_path):
    trajectories, poses = front
    bag = write_pose_bag(tmp_path / "bag", trajectories[:4], poses[:4], bad={2: [0, 0, 0, 0.5]})
    db = tmp_path / "demos.sqlite"
    line = one_error(
        ["db", "import", "--db", db, "--in", bag, "--gap", "0.5", "--pose", "/tool_tf"]
    )
    assert "demonstration 2" in line and "/tool_tf message at" in line
    assert "not a unit quaternion" in line
    assert not db.exists() or stored(db) == []


def test_rosbag_bad_endpoint_orientation_names_pose_none(front, tmp_path):
    # /tool_tf as the --endpoint: its (bad) orientation is taken too unless --pose none
    trajectories, poses = front
    bag = write_pose_bag(tmp_path / "bag", trajectories[:3], poses[:3], bad={1: [0, 0, 0, 0]})
    db = tmp_path / "demos.sqlite"
    args = ["db", "import", "--db", db, "--in", bag, "--gap", "0.5", "--endpoint", "/tool_tf"]
    line = one_error(args)
    assert "demonstration 1" in line and "--pose none imports without it" in line
    assert not db.exists() or stored(db) == []
    ok([*args, "--pose", "none"])
    demos = stored(db)
    assert len(demos) == 3 and all("final_quat_wxyz" not in d.metadata for d in demos)


@pytest.mark.parametrize(
    "options, message",
    [
        (["--pose", "/nope"], "--pose: no topic '/nope'"),
        (["--pose", "/joint_states"], "--pose topic /joint_states is sensor_msgs/msg/JointState"),
        (["--pose", "fk"], "--pose fk needs --robot"),
        (["--pose-feature", "x"], "--pose-feature does not apply to --format rosbag"),
    ],
)
def test_rosbag_wrong_pose_options(front, tmp_path, options, message):
    trajectories, poses = front
    bag = write_pose_bag(tmp_path / "bag", trajectories[:2], poses[:2])
    line = one_error(["db", "import", "--db", tmp_path / "d.sqlite", "--in", bag, *options])
    assert message in line


# --------------------------------------------------------------------------- HDF5, CSV


def test_hdf5_pose_dataset(front, tmp_path):
    h5py = pytest.importorskip("h5py")
    trajectories, poses = front
    path = tmp_path / "demos.hdf5"
    with h5py.File(path, "w") as f:
        for k, (q, pose) in enumerate(zip(trajectories[:6], poses[:6], strict=True)):
            g = f.create_group(f"data/demo_{k}/obs")
            ds = g.create_dataset("joint_pos", data=q)
            ds.attrs["joint_names"] = list(NAMES)
            quat = to_xyzw(quat_wxyz(pose[:3, :3]), flip=k % 2 == 0)  # robomimic: x, y, z, w
            g.create_dataset("robot0_eef_quat", data=np.tile(quat, (q.shape[0], 1)))
            g.create_dataset("robot0_eef_rot", data=np.tile(pose[:3, :3], (q.shape[0], 1, 1)))
    db = tmp_path / "a.sqlite"
    ok(["db", "import", "--db", db, "--in", path, "--rate", FPS,
        "--pose-dataset", "obs/robot0_eef_quat"])  # fmt: skip
    _check_stored(stored(db), poses[:6])
    db = tmp_path / "b.sqlite"
    ok(["db", "import", "--db", db, "--in", path, "--rate", FPS,
        "--pose-dataset", "obs/robot0_eef_rot"])  # fmt: skip
    _check_stored(stored(db), poses[:6])
    # read as w, x, y, z the same numbers are another rotation (still unit): the order matters
    db = tmp_path / "c.sqlite"
    ok(["db", "import", "--db", db, "--in", path, "--rate", FPS,
        "--pose-dataset", "obs/robot0_eef_quat", "--quat-order", "wxyz"])  # fmt: skip
    with pytest.raises(AssertionError):
        _check_stored(stored(db), poses[:6])
    line = one_error(
        ["db", "import", "--db", tmp_path / "d.sqlite", "--in", path, "--rate", FPS,
         "--pose-dataset", "obs/joint_pos"]
    )  # fmt: skip
    assert "demo_0/obs/joint_pos: the hand quaternion" in line


def test_csv_quaternion_columns(front, tmp_path):
    trajectories, poses = front
    path = tmp_path / "log.csv"
    lines = ["t,episode," + ",".join(f"q{i}" for i in range(7)) + ",qw,qx,qy,qz"]
    for k, (q, pose) in enumerate(zip(trajectories[:4], poses[:4], strict=True)):
        qw = quat_wxyz(pose[:3, :3]) * (-1 if k == 1 else 1)
        for i, row in enumerate(q):
            lines.append(
                f"{i / FPS!r},{k},"
                + ",".join(repr(float(v)) for v in row)
                + ","
                + ",".join(repr(float(v)) for v in qw)
            )
    path.write_text("\n".join(lines) + "\n")
    joints = ",".join(f"{n}=q{i}" for i, n in enumerate(NAMES))
    db = tmp_path / "a.sqlite"
    ok(["db", "import", "--db", db, "--in", path,
        "--columns", f"time=t,demo=episode,{joints},qw=qw,qx=qx,qy=qy,qz=qz"])  # fmt: skip
    _check_stored(stored(db), poses[:4])
    db = tmp_path / "b.sqlite"
    ok(["db", "import", "--db", db, "--in", path, "--columns", f"time=t,demo=episode,{joints}",
        "--pose", "fk", "--robot", "panda"])  # fmt: skip
    _check_stored(stored(db), poses[:4], atol=1e-9)
    line = one_error(
        ["db", "import", "--db", tmp_path / "c.sqlite", "--in", path,
         "--columns", f"time=t,demo=episode,{joints},qw=qw,qx=qx"]
    )  # fmt: skip
    assert "give all of qw, qx, qy, qz" in line
    # a bad quaternion on the last row of demo 2: refused, naming it
    bad = path.read_text().splitlines()
    last = max(i for i, s in enumerate(bad) if s.split(",")[1:2] == ["2"])
    bad[last] = ",".join([*bad[last].split(",")[:-4], "0.5", "0", "0", "0"])
    path.write_text("\n".join(bad) + "\n")
    db = tmp_path / "d.sqlite"
    line = one_error(["db", "import", "--db", db, "--in", path,
                      "--columns", f"time=t,demo=episode,{joints},qw=qw,qx=qx,qy=qy,qz=qz"])  # fmt: skip
    assert "demo '2'" in line and "not a unit quaternion" in line
    assert not db.exists() or stored(db) == []
