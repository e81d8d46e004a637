"""LeRobotDataset v3 import and export, on datasets written with pyarrow in LeRobot's layout."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from _formats_helpers import JOINTS, fk, learn_and_query, ok, one_error, reaches, stored  # noqa: E402

from gpdmp.formats import FormatError, MissingDependencyError, open_reader  # noqa: E402
from gpdmp.formats.lerobot import write_lerobot  # noqa: E402
from gpdmp.learning.database import Demonstration, MovementDatabase  # noqa: E402

FPS = 30
NAMES = [*JOINTS, "gripper"]  # the dataset's state has one more joint than the arm


def write_dataset(
    root: Path,
    trajectories: list[np.ndarray],
    *,
    tasks: list[str] | None = None,
    fixed_size: bool = False,
    with_ee: bool = True,
    version: str = "v3.0",
    episode_tasks: bool = True,
) -> Path:
    """A LeRobotDataset v3 folder, written with pyarrow as LeRobot lays it out (float32 state)."""
    tasks = tasks or ["reach the red ball"] * len(trajectories)
    task_index = {t: i for i, t in enumerate(dict.fromkeys(tasks))}
    d = len(NAMES)
    vec = pa.list_(pa.float32(), d) if fixed_size else pa.list_(pa.float32())
    rows: dict[str, list] = {
        k: []
        for k in (
            "observation.state",
            "action",
            "observation.ee_pos",
            "timestamp",
            "frame_index",
            "episode_index",
            "index",
            "task_index",
        )
    }
    episodes = []
    total = 0
    for e, q in enumerate(trajectories):
        t = q.shape[0]
        state = np.column_stack([q, np.full(t, 0.04)]).astype(np.float32)
        ee = np.tile(fk(q[-1].astype(np.float32).astype(float)), (t, 1)).astype(np.float32)
        rows["observation.state"] += list(state)
        rows["action"] += list(np.vstack([state[1:], state[-1:]]))
        rows["observation.ee_pos"] += list(ee)
        rows["timestamp"] += list((np.arange(t) / FPS).astype(np.float32))
        rows["frame_index"] += list(range(t))
        rows["episode_index"] += [e] * t
        rows["index"] += list(range(total, total + t))
        rows["task_index"] += [task_index[tasks[e]]] * t
        episode = {
            "episode_index": e,
            "length": t,
            "data/chunk_index": 0,
            "data/file_index": 0,
            "dataset_from_index": total,
            "dataset_to_index": total + t,
        }
        if episode_tasks:
            episode["tasks"] = [tasks[e]]
        episodes.append(episode)
        total += t
    columns = {
        "observation.state": pa.array(rows["observation.state"], type=vec),
        "action": pa.array(rows["action"], type=vec),
        "timestamp": pa.array(rows["timestamp"], type=pa.float32()),
        "frame_index": pa.array(rows["frame_index"], type=pa.int64()),
        "episode_index": pa.array(rows["episode_index"], type=pa.int64()),
        "index": pa.array(rows["index"], type=pa.int64()),
        "task_index": pa.array(rows["task_index"], type=pa.int64()),
    }
    if with_ee:
        columns["observation.ee_pos"] = pa.array(
            rows["observation.ee_pos"], type=pa.list_(pa.float32())
        )
    (root / "data" / "chunk-000").mkdir(parents=True)
    pq.write_table(
        pa.table(columns), root / "data" / "chunk-000" / "file-000.parquet", row_group_size=50
    )
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    pq.write_table(
        pa.Table.from_pylist(episodes), root / "meta/episodes/chunk-000/file-000.parquet"
    )
    pq.write_table(
        pa.table({"task_index": list(task_index.values()), "task": list(task_index)}),
        root / "meta" / "tasks.parquet",
    )
    features = {
        "observation.state": {"dtype": "float32", "shape": [d], "names": NAMES},
        "action": {"dtype": "float32", "shape": [d], "names": NAMES},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }
    if with_ee:
        features["observation.ee_pos"] = {
            "dtype": "float32",
            "shape": [3],
            "names": ["x", "y", "z"],
        }
    info = {
        "codebase_version": version,
        "robot_type": "hoap3",
        "total_episodes": len(trajectories),
        "total_frames": total,
        "total_tasks": len(task_index),
        "chunks_size": 1000,
        "fps": FPS,
        "splits": {"train": f"0:{len(trajectories)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": None,
        "features": features,
    }
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=4))
    return root


@pytest.fixture
def dataset(tmp_path) -> tuple[Path, list[np.ndarray]]:
    trajectories = reaches(6, rate_hz=FPS, duration=1.2)
    return write_dataset(tmp_path / "ds", trajectories), trajectories


def test_round_trip_import_learn_query(dataset, tmp_path):
    root, trajectories = dataset
    db = tmp_path / "demos.sqlite"
    joints = ",".join(JOINTS)
    result = ok(
        ["db", "import", "--db", db, "--in", root, "--joints", joints, "--robot", "hoap3",
         "--endpoint", "fk", "--no-progress"]
    )  # fmt: skip
    assert "imported 6 demonstrations" in result.output
    demos = stored(db)
    assert len(demos) == 6
    for q, d in zip(trajectories, demos, strict=True):
        expected = q.astype(np.float32).astype(np.float64)  # what the dataset holds
        np.testing.assert_array_equal(d.positions, expected)
        assert d.rate_hz == FPS and d.joint_names == JOINTS
        np.testing.assert_allclose(d.endpoint, fk(expected[-1]), atol=1e-12)
        assert d.robot == "hoap3" and d.task == "reach the red ball"
        assert d.metadata["source"] == "lerobot"
    answer = learn_and_query(db, tmp_path / "skill")
    np.testing.assert_allclose(answer["goal_rad"], demos[0].positions[-1], atol=0.05)
    # importing again adds nothing (content hash)
    result = ok(["db", "import", "--db", db, "--in", root, "--joints", joints, "--robot", "hoap3",
                 "--endpoint", "fk"])  # fmt: skip
    assert "imported 0" in result.output and "skipped 6" in result.output


def test_endpoint_from_a_feature_and_joint_order_by_name(dataset):
    root, trajectories = dataset
    reader = open_reader(
        root, "lerobot", joints=["elbow", "shoulder_pitch"], endpoint="observation.ee_pos"
    )
    demos = list(reader)
    assert demos[0].joint_names == ("elbow", "shoulder_pitch")
    q = trajectories[2].astype(np.float32).astype(float)
    np.testing.assert_array_equal(demos[2].positions, q[:, [3, 0]])
    np.testing.assert_allclose(demos[2].endpoint, fk(q[-1]), atol=1e-6)  # float32 feature
    assert reader.count() == 6
    all_joints = next(iter(open_reader(root)))
    assert all_joints.joint_names == tuple(NAMES) and all_joints.endpoint is None


def test_fixed_size_list_columns_and_tasks_from_tasks_parquet(tmp_path):
    traj = reaches(3, rate_hz=FPS)
    root = write_dataset(
        tmp_path / "ds", traj, tasks=["a", "b", "a"], fixed_size=True, episode_tasks=False
    )
    demos = list(open_reader(root, joints=list(JOINTS)))
    assert [d.task for d in demos] == ["a", "b", "a"]
    np.testing.assert_array_equal(demos[1].positions, traj[1].astype(np.float32).astype(float))


def test_export_to_lerobot_and_back_is_exact(tmp_path):
    demos = [
        Demonstration(q, rate_hz=120.0, joint_names=JOINTS, endpoint=fk(q[-1]), robot="hoap3",
                      task="reach", metadata={"seed": i})
        for i, q in enumerate(reaches(4))
    ]  # fmt: skip
    demos.append(Demonstration(reaches(5)[4], rate_hz=120.0, joint_names=JOINTS))  # no labels
    db = tmp_path / "src.sqlite"
    with MovementDatabase(db) as d:
        d.add_many(demos)
    out = tmp_path / "exported"
    result = ok(["db", "export", "--db", db, "--out", out, "--format", "lerobot"])
    assert "exported 5" in result.output
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 120 and info["total_episodes"] == 5
    assert info["features"]["observation.state"]["names"] == list(JOINTS)
    assert (out / "meta" / "stats.json").is_file() and (out / "meta" / "tasks.parquet").is_file()
    frames = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    assert {"episode_index", "frame_index", "timestamp", "index", "task_index", "action"} <= set(
        frames.column_names
    )
    back_db = tmp_path / "back.sqlite"
    ok(["db", "import", "--db", back_db, "--in", out, "--endpoint", "observation.endpoint"])
    back = stored(back_db)
    for a, b in zip(demos, back, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
        assert a.rate_hz == b.rate_hz and a.joint_names == b.joint_names
        assert (a.robot, a.task, a.metadata) == (b.robot, b.task, b.metadata)
        if a.endpoint is None:
            assert b.endpoint is None
        else:
            np.testing.assert_array_equal(a.endpoint, b.endpoint)
    # the export refuses to overwrite a non-empty folder
    assert "not an empty folder" in one_error(
        ["db", "export", "--db", db, "--out", out, "--format", "lerobot"]
    )


def test_export_refuses_mixed_joints_and_leaves_nothing(tmp_path):
    db = tmp_path / "mixed.sqlite"
    with MovementDatabase(db) as d:
        d.add(Demonstration(reaches(1)[0], joint_names=JOINTS))
        d.add(Demonstration(reaches(1)[0][:, :2], joint_names=("a", "b")))
    out = tmp_path / "out"
    assert "joints" in one_error(["db", "export", "--db", db, "--out", out, "--format", "lerobot"])
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if not p.name.startswith("mixed.sqlite")] == []
    with pytest.raises(FormatError, match="no demonstrations"):
        write_lerobot([], tmp_path / "empty")


def _assert_nothing_written(db: Path) -> None:
    assert not db.exists() and not Path(str(db) + "-wal").exists()


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("no_info", "meta/info.json is missing"),
        ("v2", "only LeRobotDataset v3"),
        ("bad_json", "info.json"),
        ("truncated", "truncated"),
        ("no_episodes", "meta/episodes"),
        ("short_episode", "meta/episodes says"),
        ("nan", "must be finite"),
        ("degrees", "implausible"),
    ],
)
def test_broken_datasets_are_one_clear_error_and_nothing_is_written(
    dataset, tmp_path, damage, message
):
    root, trajectories = dataset
    data = root / "data" / "chunk-000" / "file-000.parquet"
    info_path = root / "meta" / "info.json"
    if damage == "no_info":
        info_path.unlink()
    elif damage == "v2":
        info = json.loads(info_path.read_text())
        info["codebase_version"] = "v2.1"
        info_path.write_text(json.dumps(info))
    elif damage == "bad_json":
        info_path.write_text('{"codebase_version": "v3.0", ')
    elif damage == "truncated":
        raw = data.read_bytes()
        data.write_bytes(raw[: len(raw) // 2])
    elif damage == "no_episodes":
        (root / "meta" / "episodes" / "chunk-000" / "file-000.parquet").unlink()
    elif damage == "short_episode":
        table = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
        table[3]["length"] += 1
        pq.write_table(
            pa.Table.from_pylist(table), root / "meta/episodes/chunk-000/file-000.parquet"
        )
    else:  # one bad value in the LAST episode: the earlier ones must not be written either
        bad = [q.copy() for q in trajectories]
        bad[-1][5, 1] = np.nan if damage == "nan" else 57.0  # a value in degrees
        root = write_dataset(tmp_path / "bad", bad)
    db = tmp_path / "demos.sqlite"
    line = one_error(["db", "import", "--db", db, "--in", root, "--format", "lerobot",
                      "--joints", ",".join(JOINTS)])  # fmt: skip
    assert message in line, line
    _assert_nothing_written(db)


def test_bad_episode_leaves_an_existing_database_unchanged(tmp_path):
    trajectories = reaches(4, rate_hz=FPS)
    good = write_dataset(tmp_path / "good", trajectories[:2])
    bad_traj = [q.copy() for q in trajectories]
    bad_traj[3][2, 0] = 40.0
    bad = write_dataset(tmp_path / "bad", bad_traj)
    db = tmp_path / "demos.sqlite"
    ok(["db", "import", "--db", db, "--in", good, "--joints", ",".join(JOINTS)])
    before = db.read_bytes()
    line = one_error(["db", "import", "--db", db, "--in", bad, "--joints", ",".join(JOINTS),
                      "--batch-size", "1"])  # fmt: skip
    assert "episode 3" in line
    with MovementDatabase.open(db, readonly=True) as d:
        assert len(d) == 2  # none of the bad dataset's first 3 (good) episodes was written
    assert db.read_bytes() == before


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--joints", "shoulder_pitch,wrist"], "no joints in observation.state named wrist"),
        (["--feature", "observation.joints"], "no feature 'observation.joints'"),
        (["--endpoint", "fk"], "--endpoint fk needs --robot"),
        (["--endpoint", "observation.tip"], "no feature 'observation.tip'"),
        (["--topic", "/joint_states"], "--topic does not apply to --format lerobot"),
        (["--robot", "hoap3", "--endpoint", "fk"], "missing: shoulder_pitch"),
    ],
)
def test_wrong_options_are_clear_errors(dataset, tmp_path, options, message):
    root, _ = dataset
    if options == ["--robot", "hoap3", "--endpoint", "fk"]:
        info_path = root / "meta" / "info.json"
        info = json.loads(info_path.read_text())
        info["features"]["observation.state"]["names"] = None  # joint_0 .. joint_4
        info_path.write_text(json.dumps(info))
    db = tmp_path / "demos.sqlite"
    line = one_error(["db", "import", "--db", db, "--in", root, *options])
    assert message in line, line
    _assert_nothing_written(db)


def test_missing_pyarrow_names_the_extra(dataset, tmp_path, monkeypatch):
    root, _ = dataset
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'gpdmp\[lerobot\]'"):
        open_reader(root)
    line = one_error(["db", "import", "--db", tmp_path / "d.sqlite", "--in", root])
    assert "gpdmp[lerobot]" in line
