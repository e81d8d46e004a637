"""ROS 2 bag import, on bags written with rosbags' Writer in SQLite3 and MCAP storage."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from _formats_helpers import (
    ARM,
    JOINTS,
    fk,
    learn_and_query,
    min_jerk,
    ok,
    one_error,
    reach_goals,
    stored,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from gpdmp.formats import MissingDependencyError, open_reader

TS = get_typestore(Stores.ROS2_HUMBLE)
JointState = TS.types["sensor_msgs/msg/JointState"]
PointStamped = TS.types["geometry_msgs/msg/PointStamped"]
Point = TS.types["geometry_msgs/msg/Point"]
String = TS.types["std_msgs/msg/String"]
Header = TS.types["std_msgs/msg/Header"]
Time = TS.types["builtin_interfaces/msg/Time"]
RATE = 200.0
T0 = 1_700_000_000.0  # a ROS time, s
MSG_ORDER = ["gripper", "elbow", "shoulder_yaw", "shoulder_pitch", "shoulder_roll"]  # not ours


def _stamp(t: float) -> Time:
    ns = round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def recording(n: int, *, rest: float = 0.3, move: float = 1.0, returns: bool = False):
    """(times s, positions (N, 4), pieces): rest, reach, rest [, return] per goal at RATE.

    ``pieces`` lists (start s, end s, goal) of each reach. Without ``returns``
    every reach starts at the initial posture after a 1 s pause (no messages).
    """
    q0 = np.asarray(ARM.initial_posture_rad, dtype=float)
    times, qs, pieces = [], [], []
    t = T0
    dt = 1.0 / RATE
    for g in reach_goals(n):
        k = np.arange(round((2 * rest + move) * RATE) + 1)
        local = k * dt
        q = min_jerk(local - rest, q0, g, move)
        if returns:
            back = np.arange(1, round((move + rest) * RATE) + 1) * dt
            q = np.vstack([q, min_jerk(back, g, q0, move)])
            local = np.concatenate([local, local[-1] + back])
        times.append(t + local)
        qs.append(q)
        pieces.append((t, t + local[-1], g))
        t = t + local[-1] + (dt if returns else 1.0)
    return np.concatenate(times), np.vstack(qs), pieces


def write_bag(
    path: Path,
    storage: StoragePlugin,
    times: np.ndarray,
    q: np.ndarray,
    pieces,
    *,
    jitter: np.ndarray | None = None,
    target: bool = True,
    markers: bool = False,
    names: list[str] = MSG_ORDER,
) -> Path:
    """A rosbag2 bag with /joint_states (names in another order, one extra joint),
    /target (PointStamped, the reach's endpoint) and /marker (String start/stop)."""
    with Writer(path, version=9, storage_plugin=storage) as w:
        js = w.add_connection("/joint_states", JointState.__msgtype__, typestore=TS)
        tg = w.add_connection("/target", PointStamped.__msgtype__, typestore=TS) if target else None
        mk = w.add_connection("/marker", String.__msgtype__, typestore=TS) if markers else None
        events = []
        for start, end, g in pieces:
            if tg is not None:
                p = fk(g)
                msg = PointStamped(
                    header=Header(stamp=_stamp(start), frame_id="base_link"),
                    point=Point(x=p[0], y=p[1], z=p[2]),
                )
                events.append((start, tg, TS.serialize_cdr(msg, msg.__msgtype__)))
            if mk is not None:
                for t, word in ((start - 0.01, "start"), (end + 0.01, "stop")):
                    events.append((t, mk, TS.serialize_cdr(String(data=word), String.__msgtype__)))
        order = [JOINTS.index(n) if n in JOINTS else None for n in names]
        for k, t in enumerate(times):
            stamp = t + (0.0 if jitter is None else jitter[k])
            pos = np.array([0.04 if i is None else q[k, i] for i in order])
            msg = JointState(
                header=Header(stamp=_stamp(stamp), frame_id=""),
                name=list(names),
                position=pos,
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            events.append((stamp + 0.002, js, TS.serialize_cdr(msg, msg.__msgtype__)))
        events.sort(key=lambda e: e[0])
        for t, conn, raw in events:
            w.write(conn, round(t * 1e9), raw)
    return path


STORAGES = [StoragePlugin.SQLITE3, StoragePlugin.MCAP]


@pytest.mark.parametrize("storage", STORAGES, ids=["sqlite3", "mcap"])
def test_round_trip_gap_segmentation_endpoint_topic_learn_query(tmp_path, storage):
    times, q, pieces = recording(6)
    bag = write_bag(tmp_path / "bag", storage, times, q, pieces)
    db = tmp_path / "demos.sqlite"
    result = ok(
        ["db", "import", "--db", db, "--in", bag, "--topic", "/joint_states",
         "--joints", ",".join(JOINTS), "--segment", "gap", "--endpoint", "/target",
         "--robot", "hoap3", "--task", "reach"]
    )  # fmt: skip
    assert "imported 6 demonstrations" in result.output
    demos = stored(db)
    for (start, end, g), d in zip(pieces, demos, strict=True):
        inside = (times >= start - 1e-9) & (times <= end + 1e-9)
        np.testing.assert_array_equal(d.positions, q[inside])  # uniform stamps: no resampling
        assert d.rate_hz == RATE and d.joint_names == JOINTS
        np.testing.assert_allclose(d.endpoint, fk(g), atol=1e-12)
        assert d.metadata["endpoint_frame"] == "base_link" and "resampled" not in d.metadata
        assert (d.robot, d.task) == ("hoap3", "reach")
    answer = learn_and_query(db, tmp_path / "skill")
    np.testing.assert_allclose(answer["goal_rad"], demos[0].positions[-1], atol=0.05)


@pytest.mark.parametrize("storage", STORAGES, ids=["sqlite3", "mcap"])
def test_velocity_segmentation_with_hysteresis_and_fk_endpoint(tmp_path, storage):
    times, q, pieces = recording(3, returns=True)
    noise = np.random.default_rng(1).normal(0.0, 2e-5, q.shape)  # sensor noise at rest
    bag = write_bag(tmp_path / "bag", storage, times, q + noise, pieces, target=False)
    reader = open_reader(bag, joints=list(JOINTS), segment="velocity", endpoint="fk", robot="hoap3")
    demos = list(reader)
    assert len(demos) == 6  # 3 reaches and 3 returns, the noisy rests never split them
    for k, (_, _, g) in enumerate(pieces):
        reach = demos[2 * k]
        np.testing.assert_allclose(reach.positions[-1], g, atol=1e-3)
        np.testing.assert_allclose(reach.positions[0], ARM.initial_posture_rad, atol=1e-3)
        np.testing.assert_allclose(reach.endpoint, fk(reach.positions[-1]), atol=1e-12)
        assert 0.9 <= reach.duration <= 1.05  # the slow ends below stop_rad_s are trimmed
    # without hysteresis (stop == start) the threshold noise would chop: refused
    with pytest.raises(ValueError, match="hysteresis"):
        open_reader(bag, joints=list(JOINTS), segment="velocity", start_rad_s=0.1, stop_rad_s=0.1)


def test_marker_segmentation(tmp_path):
    times, q, pieces = recording(3)
    bag = write_bag(tmp_path / "bag", StoragePlugin.MCAP, times, q, pieces, markers=True)
    demos = list(open_reader(bag, joints=list(JOINTS), marker_topic="/marker", endpoint="/target"))
    assert len(demos) == 3
    for (start, end, g), d in zip(pieces, demos, strict=True):
        inside = (times >= start) & (times <= end + 1e-9)
        np.testing.assert_array_equal(d.positions, q[inside])
        np.testing.assert_allclose(d.endpoint, fk(g))


def test_jittered_stamps_are_resampled_within_the_measured_error(tmp_path):
    times, _, pieces = recording(2)
    q0 = np.asarray(ARM.initial_posture_rad)
    # a logger stamps each sample a little early or late: the position AT the stamped time
    stamped = times + np.random.default_rng(0).uniform(-0.3, 0.3, times.shape) / RATE
    q = np.vstack(
        [min_jerk(stamped[(times >= s) & (times <= e)] - s - 0.3, q0, g, 1.0) for s, e, g in pieces]
    )
    bag = write_bag(tmp_path / "bag", StoragePlugin.SQLITE3, stamped, q, pieces)
    demos = list(open_reader(bag, joints=list(JOINTS), segment="gap", rate_hz=RATE))
    assert len(demos) == 2
    for (start, _, g), d in zip(pieces, demos, strict=True):
        assert d.metadata["resampled"]["method"] == "pchip" and d.rate_hz == RATE
        t_abs = d.metadata["start_time_s"] + d.times  # the grid on the bag's clock
        truth = min_jerk(t_abs - start - 0.3, q0, g, 1.0)
        err = np.max(np.abs(d.positions - truth))
        assert err < 1e-4, err  # the resampling error (0.5 rad reach, +-30 % jitter)
        assert err > 0.0  # it was resampled, not copied


@pytest.mark.parametrize("storage", STORAGES, ids=["sqlite3", "mcap"])
@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("missing_topic", "no topic '/robot/joint_states'; the bag has: /joint_states"),
        ("wrong_joints", "has no joint wrist_1"),
        ("missing_target", "--endpoint: no topic '/goal'"),
        ("truncated", "bag"),
        ("fk_without_robot", "--endpoint fk needs --robot"),
        ("option_of_other_format", "--columns does not apply to --format rosbag"),
    ],
)
def test_broken_bags_and_options_are_clear_errors_nothing_written(tmp_path, storage, case, message):
    times, q, pieces = recording(2)
    bag = write_bag(tmp_path / "bag", storage, times, q, pieces)
    args = ["--joints", ",".join(JOINTS), "--segment", "gap"]
    if case == "missing_topic":
        args += ["--topic", "/robot/joint_states"]
    elif case == "wrong_joints":
        args = ["--joints", "shoulder_pitch,wrist_1", "--segment", "gap"]
    elif case == "missing_target":
        args += ["--endpoint", "/goal"]
    elif case == "truncated":
        data = next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
        raw = data.read_bytes()
        data.write_bytes(raw[: len(raw) // 3])
    elif case == "fk_without_robot":
        args += ["--endpoint", "fk"]
    else:
        args += ["--columns", "time=t"]
    db = tmp_path / "demos.sqlite"
    line = one_error(["db", "import", "--db", db, "--in", bag, "--format", "rosbag", *args])
    assert message in line, line
    assert not db.exists()


def test_missing_rosbags_names_the_extra(tmp_path, monkeypatch):
    times, q, pieces = recording(1)
    bag = write_bag(tmp_path / "bag", StoragePlugin.SQLITE3, times, q, pieces)
    for name in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'gpdmp\[ros\]'"):
        open_reader(bag, "rosbag")
    assert "gpdmp[ros]" in one_error(["db", "import", "--db", tmp_path / "d.sqlite", "--in", bag])
