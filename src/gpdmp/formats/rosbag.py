"""ROS 2 bags (rosbag2, SQLite3 or MCAP storage) with the pure-Python ``rosbags`` reader.

No ROS installation is needed. The joint positions come from a
``sensor_msgs/msg/JointState`` topic (default ``/joint_states``), the joints
selected **by name** (``joints``, stored in that order; each message may list
its joints in any order, or more joints). Sample times are the messages'
``header.stamp`` (the log time when the stamp is zero; ``time_source="log"``
forces the log time). One long recording is split into demonstrations
(:mod:`gpdmp.formats.segment`: by gaps, by a velocity threshold with
hysteresis, or by a marker topic), each resampled onto a uniform grid
(:mod:`gpdmp.formats.resample`, at ``rate_hz`` or the median rate).

The endpoint is the latest message on ``endpoint`` (a topic of
``geometry_msgs/msg/PoseStamped``, ``PointStamped``, ``Pose``, ``Point``,
``TransformStamped`` or ``Vector3Stamped``; metres, and in the robot's base
frame) received up to the end of the demonstration, or the forward kinematics of
``robot`` at the last sample (``endpoint="fk"``).

The final hand orientation (metadata ``final_quat_wxyz``, ``final_yaw_rad``) is
the orientation of the latest message on ``pose`` (``PoseStamped``, ``Pose``,
``TransformStamped``, ``QuaternionStamped`` or ``Quaternion``) up to the end of
the demonstration, or ``robot``'s ``tip_pose`` at the last sample
(``pose="fk"``); without ``pose``, an ``endpoint`` topic that carries an
orientation (PoseStamped, Pose, TransformStamped) gives it too.

Messages are read one at a time in time order: memory is bounded by the longest
demonstration, not by the bag. Needs rosbags: ``pip install 'gpdmp[ros]'``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.formats.base import (
    DemoBuilder,
    FormatError,
    Reader,
    endpoint_fk,
    pose_metadata,
    register_reader,
    require,
    robot_label,
)
from gpdmp.formats.segment import Segmentation, Segmenter
from gpdmp.learning.database import Demonstration, PlausibilityLimits

__all__ = ["RosbagReader"]

_JOINT_STATE = "sensor_msgs/msg/JointState"
_ENDPOINT_TYPES = {
    "geometry_msgs/msg/PoseStamped": lambda m: m.pose.position,
    "geometry_msgs/msg/PointStamped": lambda m: m.point,
    "geometry_msgs/msg/Pose": lambda m: m.position,
    "geometry_msgs/msg/Point": lambda m: m,
    "geometry_msgs/msg/TransformStamped": lambda m: m.transform.translation,
    "geometry_msgs/msg/Vector3Stamped": lambda m: m.vector,
}
#: message type -> its orientation (a geometry_msgs/Quaternion, fields x, y, z, w)
_POSE_TYPES = {
    "geometry_msgs/msg/PoseStamped": lambda m: m.pose.orientation,
    "geometry_msgs/msg/Pose": lambda m: m.orientation,
    "geometry_msgs/msg/TransformStamped": lambda m: m.transform.rotation,
    "geometry_msgs/msg/QuaternionStamped": lambda m: m.quaternion,
    "geometry_msgs/msg/Quaternion": lambda m: m,
}


def _rosbags() -> tuple[Any, Any]:
    highlevel = require("rosbags.highlevel", "ros", "reading a ROS 2 bag")
    typesys = require("rosbags.typesys", "ros", "reading a ROS 2 bag")
    return highlevel, typesys


def _stamp_s(msg: Any) -> float | None:
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    if stamp is None:
        return None
    value = int(stamp.sec) + int(stamp.nanosec) * 1e-9
    return value if value > 0 else None


def _segmentation(
    segment: str | None, marker_topic: str | None, **given: float | None
) -> Segmentation:
    """The segmentation asked for: ``segment``, or told by the settings given.

    ``--gap`` means ``gap``, ``--start-speed``/``--stop-speed``/``--hold`` mean
    ``velocity``, ``--marker-topic`` means ``marker``; none of them, ``none``.
    """
    settings = {k: v for k, v in given.items() if v is not None}
    if segment is None:
        segment = (
            "marker"
            if marker_topic is not None
            else "gap"
            if "gap_s" in settings
            else "velocity"
            if {"start_rad_s", "stop_rad_s", "hold_s"} & set(settings)
            else "none"
        )
    return Segmentation(segment, **settings)  # type: ignore[arg-type]


@register_reader
class RosbagReader(Reader):
    """A ROS 2 bag folder (or its .db3 / .mcap file): JointState samples -> demonstrations."""

    name = "rosbag"
    extra = "ros"
    summary = "a ROS 2 bag (SQLite3 or MCAP), sensor_msgs/JointState"

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        topic: str = "/joint_states",
        joints: Iterable[str] | None = None,
        segment: str | None = None,
        gap_s: float | None = None,
        start_rad_s: float | None = None,
        stop_rad_s: float | None = None,
        hold_s: float | None = None,
        min_duration_s: float | None = None,
        marker_topic: str | None = None,
        endpoint: str | None = None,
        robot: str | None = None,
        task: str | None = None,
        rate_hz: float | None = None,
        resample: str = "pchip",
        time_source: str = "header",
        limits: PlausibilityLimits | None = None,
        pose: str | None = None,
    ) -> None:
        super().__init__(path)
        self._highlevel, typesys = _rosbags()
        self._typestore = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
        bag = self.path
        if (
            bag.is_file()
            and bag.suffix in (".db3", ".mcap")
            and (bag.parent / "metadata.yaml").is_file()
        ):
            bag = bag.parent
        self._bag = bag
        self._segmentation = _segmentation(
            segment,
            marker_topic,
            gap_s=gap_s,
            start_rad_s=start_rad_s,
            stop_rad_s=stop_rad_s,
            hold_s=hold_s,
            min_duration_s=min_duration_s,
        )
        segment = self._segmentation.method
        if segment == "marker" and marker_topic is None:
            raise FormatError("--segment marker needs --marker-topic TOPIC")
        if marker_topic is not None and segment != "marker":
            raise FormatError("--marker-topic needs --segment marker")
        if time_source not in ("header", "log"):
            raise FormatError(f"--time-source must be header or log, got {time_source!r}")
        self._time_source = time_source
        self._joints = None if joints is None else tuple(joints)
        if self._joints is not None and len(set(self._joints)) != len(self._joints):
            raise FormatError(f"--joints names a joint twice: {', '.join(self._joints)}")
        self._topic, self._marker_topic = topic, marker_topic
        fk = endpoint_fk("--endpoint", endpoint, robot)
        self._endpoint_topic = None if endpoint in (None, "none", "fk") else endpoint
        pose_fk = endpoint_fk("--pose", pose, robot, reuse=fk)
        if pose_fk is not None and not hasattr(pose_fk.arm, "tip_pose"):
            raise FormatError(
                f"--pose fk: the arm {pose_fk.arm.name!r} gives no tool orientation "
                "(no tip_pose); take the pose from a topic instead"
            )
        self._pose_topic: str | None = None if pose in (None, "none", "fk") else pose
        self._pose_auto = False  # the orientation of the --endpoint topic, not asked for
        self._builder = DemoBuilder(
            rate_hz=rate_hz,
            resample=resample,
            robot=robot_label(robot),
            task=task,
            limits=limits,
            fk=fk,
            pose_fk=pose_fk,
        )
        with self._open() as reader:  # check the topics now, before any reading
            topics = {c.topic: c.msgtype for c in reader.connections}
            self._duration = max(int(reader.duration), 1)
            self._start = int(reader.start_time)
            self._message_count = int(reader.message_count)
        self._check_topics(topics, pose)

    def _check_topics(self, topics: Mapping[str, str], pose: str | None) -> None:
        """Every topic asked for is in the bag with a message type we read."""
        where = f"{self.path}: "
        topic = self._topic
        if topic not in topics:
            raise FormatError(f"{where}no topic {topic!r}; the bag has: {self._list(topics)}")
        if topics[topic] != _JOINT_STATE:
            raise FormatError(f"{where}topic {topic} is {topics[topic]}, expected {_JOINT_STATE}")
        named = (
            ("--endpoint", self._endpoint_topic),
            ("--pose", self._pose_topic),
            ("--marker-topic", self._marker_topic),
        )
        for what, name in named:
            if name is not None and name not in topics:
                raise FormatError(
                    f"{where}{what}: no topic {name!r}; the bag has: {self._list(topics)}"
                )
        end = self._endpoint_topic
        if end is not None and topics[end] not in _ENDPOINT_TYPES:
            raise FormatError(
                f"{where}--endpoint topic {end} is {topics[end]}; "
                f"expected one of {', '.join(t.split('/')[-1] for t in _ENDPOINT_TYPES)}"
            )
        if self._pose_topic is not None and topics[self._pose_topic] not in _POSE_TYPES:
            raise FormatError(
                f"{where}--pose topic {self._pose_topic} is {topics[self._pose_topic]}; "
                f"expected one of {', '.join(t.split('/')[-1] for t in _POSE_TYPES)}"
            )
        if pose is None and end is not None and topics[end] in _POSE_TYPES:
            self._pose_topic = end  # its orientation too
            self._pose_auto = True

    @staticmethod
    def _list(topics: dict[str, str]) -> str:
        return ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())) or "no topics"

    def _open(self) -> Any:
        try:
            reader = self._highlevel.AnyReader([self._bag], default_typestore=self._typestore)
            reader.open()
        except Exception as exc:  # rosbags' errors share no base class (ReaderError, ...)
            raise FormatError(f"{self.path}: not a readable ROS 2 bag: {exc}") from exc
        return _Closing(reader)

    @classmethod
    def detect(cls, path: Path) -> bool:
        if path.is_dir():
            return (path / "metadata.yaml").is_file() or any(
                p.suffix in (".db3", ".mcap") for p in path.iterdir()
            )
        return path.suffix in (".db3", ".mcap")

    def __iter__(self) -> Iterator[Demonstration]:
        self.notes = []
        segmenter = Segmenter(self._segmentation)
        endpoints: list[tuple[float, np.ndarray, str]] = []  # (time s, xyz m, frame)
        poses: list[tuple[float, np.ndarray, int]] = []  # (time s, wxyz, message number)
        index_of: dict[tuple[str, ...], np.ndarray] = {}
        names_out: tuple[str, ...] | None = self._joints
        where = f"{self.path}: "
        count = 0
        with self._open() as reader:
            wanted = {
                self._topic,
                self._endpoint_topic,
                self._pose_topic,
                self._marker_topic,
            } - {None}
            connections = [c for c in reader.connections if c.topic in wanted]
            try:
                messages = reader.messages(connections=connections)
                for connection, log_ns, raw in messages:
                    count += 1
                    if count % 256 == 0:
                        self.fraction = min(max((log_ns - self._start) / self._duration, 0.0), 1.0)
                    try:
                        msg = reader.deserialize(raw, connection.msgtype)
                    except Exception as exc:
                        raise FormatError(
                            f"{where}message {count} on {connection.topic} cannot be decoded "
                            f"(damaged bag?): {exc}"
                        ) from exc
                    t_log = log_ns * 1e-9
                    stamp = None if self._time_source == "log" else _stamp_s(msg)
                    t = stamp if stamp is not None else t_log
                    if connection.topic == self._topic:
                        names = tuple(msg.name)
                        index = index_of.get(names)
                        if index is None:
                            if names_out is None:
                                names_out = names
                            missing = [n for n in names_out if n not in names]
                            if missing:
                                raise FormatError(
                                    f"{where}{self._topic} message at {t:.6f} s has no joint "
                                    f"{', '.join(missing)}; it has {', '.join(names) or 'none'}"
                                )
                            index = np.array([names.index(n) for n in names_out])
                            index_of[names] = index
                        position = np.asarray(msg.position, dtype=np.float64)
                        if position.shape[0] != len(names):
                            raise FormatError(
                                f"{where}{self._topic} message at {t:.6f} s has {len(names)} names "
                                f"but {position.shape[0]} positions"
                            )
                        for seg in segmenter.push(t, position[index]):
                            yield self._demo(seg, names_out, endpoints, poses)
                        continue
                    used = False
                    if connection.topic == self._endpoint_topic:
                        p = _ENDPOINT_TYPES[connection.msgtype](msg)
                        frame = getattr(getattr(msg, "header", None), "frame_id", "") or ""
                        endpoints.append((t, np.array([p.x, p.y, p.z], dtype=np.float64), frame))
                        if len(endpoints) > 64:  # keep the recent ones only (bounded)
                            del endpoints[:-64]
                        used = True
                    if connection.topic == self._pose_topic:
                        o = _POSE_TYPES[connection.msgtype](msg)
                        poses.append((t, np.array([o.w, o.x, o.y, o.z], dtype=np.float64), count))
                        if len(poses) > 64:
                            del poses[:-64]
                        used = True
                    if not used:
                        for seg in segmenter.marker(t, _marker_kind(msg)):
                            yield self._demo(seg, names_out, endpoints, poses)
            except FormatError:
                raise
            except Exception as exc:
                raise FormatError(
                    f"{where}cannot read the bag (truncated or damaged?): {exc}"
                ) from exc
            for seg in segmenter.finish():
                yield self._demo(seg, names_out, endpoints, poses)
        self.fraction = 1.0
        if segmenter.dropped:
            self.notes.append(
                f"dropped {segmenter.dropped} segments shorter than "
                f"{self._segmentation.min_duration_s:g} s"
            )
        if names_out is None:
            raise FormatError(f"{where}topic {self._topic} has no messages")

    def _demo(
        self,
        seg: Any,
        names: tuple[str, ...] | None,
        endpoints: list[tuple[float, np.ndarray, str]],
        poses: list[tuple[float, np.ndarray, int]],
    ) -> Demonstration:
        assert names is not None
        where = f"{self.path}: demonstration {seg.index} ({seg.start_s:.3f} .. {seg.end_s:.3f} s): "
        endpoint = None
        metadata: dict[str, Any] = {
            "source": "rosbag",
            "bag": self.path.name,
            "topic": self._topic,
            "segment": seg.index,
            "start_time_s": seg.start_s,
        }
        if self._endpoint_topic is not None:
            before = [e for e in endpoints if e[0] <= seg.end_s + 1e-9]
            if not before:
                raise FormatError(
                    f"{where}no message on {self._endpoint_topic} before its end (the endpoint)"
                )
            endpoint = before[-1][1]
            if before[-1][2]:
                metadata["endpoint_frame"] = before[-1][2]
        if self._pose_topic is not None:
            latest = [p for p in poses if p[0] <= seg.end_s + 1e-9]
            if not latest:
                raise FormatError(
                    f"{where}no message on {self._pose_topic} before its end (the hand pose)"
                )
            t_pose, quat, _number = latest[-1]
            try:
                pose = pose_metadata(
                    quat,
                    quat_order="wxyz",
                    where=f"{where}the {self._pose_topic} message at {t_pose:.6f} s: ",
                )
            except FormatError as exc:
                if not self._pose_auto:
                    raise
                raise FormatError(
                    f"{exc} (the orientation of the --endpoint topic; --pose none imports "
                    "without it)"
                ) from None
            metadata.update(pose)
        return self._builder.build(
            seg.values,
            names,
            where=where,
            times_s=seg.times - seg.times[0],
            endpoint=endpoint,
            metadata=metadata,
        )


def _marker_kind(msg: Any) -> str:
    data = getattr(msg, "data", None)
    if isinstance(data, bool):
        return "start" if data else "stop"
    if isinstance(data, str) and data.strip().lower() in ("start", "stop"):
        return data.strip().lower()
    return "boundary"


class _Closing:
    """``with`` support for an opened AnyReader (closes it)."""

    def __init__(self, reader: Any) -> None:
        self.reader = reader

    def __enter__(self) -> Any:
        return self.reader

    def __exit__(self, *exc: object) -> None:
        self.reader.close()
