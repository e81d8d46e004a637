"""Recording a finished reach to Rerun: :func:`log_reach` and its :class:`RerunOptions`."""

from __future__ import annotations

import dataclasses
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.apps.viz._common import _COLORS, ENTITIES, TICKS, TIMELINE, _rerun
from gpdmp.apps.viz.geometry import _quaternion_xyzw, arm_points, goal_ellipsoid
from gpdmp.errors import VizError


@dataclass(frozen=True)
class RerunOptions:
    """Where :func:`log_reach` logs to and how it draws (each also a keyword of :func:`log_reach`).

    Attributes
    ----------
    recording
        A ``rerun.RecordingStream`` to log into, with its own sinks (then
        ``path_rrd``, ``spawn`` and ``connect`` must not be given; flushing and
        closing it are the caller's); default a new one with ``app_id``.
    app_id
        The Rerun application id of a new recording.
    spawn
        Also start a Rerun viewer and stream to it.
    connect
        Also stream to a running viewer at this gRPC URL
        (e.g. ``"rerun+http://127.0.0.1:9876/proxy"``).
    n_sigma
        The deviation ellipsoid's half-axes in standard deviations.
    jpeg_quality
        Camera images are stored JPEG-compressed at this quality (1-100);
        None stores them raw.
    """

    recording: Any = None
    app_id: str = "gpdmp"
    spawn: bool = False
    connect: str | None = None
    n_sigma: float = 1.0
    jpeg_quality: int | None = 90


_OPTION_NAMES = tuple(f.name for f in dataclasses.fields(RerunOptions))


@dataclass(frozen=True)
class LoggedReach:
    """What :func:`log_reach` wrote.

    Attributes
    ----------
    path
        The ``.rrd`` file written, or None when streaming to a viewer / into a
        given recording.
    ticks
        Ticks logged (rows of ``world/arm``).
    goals
        Skill answers logged (deviation ellipsoids).
    images
        Image pairs logged.
    entities
        The entity paths written.
    """

    path: Path | None
    ticks: int
    goals: int
    images: int
    entities: tuple[str, ...] = field(default=())


def check_rerun_output(path_rrd: str | os.PathLike[str] | None = None) -> Path | None:
    """Check, before a run, that :func:`log_reach` will be able to log: rerun-sdk is
    installed and ``path_rrd`` (if given) is a writable ``.rrd`` path.

    Returns the path (expanded), or None. Raises :class:`VizError` as :func:`log_reach` would.
    """
    _rerun()
    return None if path_rrd is None else _check_rrd_path(path_rrd)


def _check_rrd_path(path: str | os.PathLike[str]) -> Path:
    out = Path(path).expanduser()
    if out.suffix.lower() != ".rrd":
        raise VizError(f"a Rerun recording is written as .rrd, got {str(out)!r}")
    if out.is_dir():
        raise VizError(f"{out} is a directory, not a .rrd file")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise VizError(f"cannot write {out}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise VizError(f"cannot write {out}: the folder {parent} is not writable")
    return out


def _answers(skill_answer: Any, log: Any) -> list[tuple[float, Any]]:
    if skill_answer is None:
        return []
    if hasattr(skill_answer, "goal_std_rad"):
        goal = np.asarray(log.goal_rad, dtype=float)
        finite = np.flatnonzero(np.all(np.isfinite(goal), axis=1)) if goal.size else []
        t = float(log.time_s[finite[0]]) if len(finite) else float(log.time_s[0])
        return [(t, skill_answer)]
    try:
        pairs = [(float(t), a) for t, a in skill_answer]
    except (TypeError, ValueError) as exc:
        raise VizError(
            "skill_answer must be a SkillQuery or a sequence of (time_s, SkillQuery) pairs"
        ) from exc
    for t, a in pairs:
        if not np.isfinite(t) or not hasattr(a, "goal_std_rad"):
            raise VizError(
                "skill_answer pairs must be (finite time_s, SkillQuery with goal_std_rad)"
            )
    return pairs


def _goal_of(answer: Any) -> np.ndarray:
    goal = getattr(answer, "goal", None)
    if goal is None:
        goal = answer.dmp.goal
    return np.asarray(goal, dtype=float)


def _image_pairs(images: Any) -> list[tuple[float, np.ndarray, np.ndarray, Any]]:
    """Normalise ``images`` to [(time_s, left, right, detection)]."""
    if images is None:
        return []
    if hasattr(images, "frames_left") and hasattr(images, "frame_time_s"):
        if images.frames_left is None or images.frames_right is None:
            return []
        from gpdmp.perception import detect_ball

        out = []
        for t, left, right in zip(
            images.frame_time_s, images.frames_left, images.frames_right, strict=True
        ):
            out.append((float(t), left, right, (detect_ball(left), detect_ball(right))))
        return out
    out = []
    for i, item in enumerate(images):
        try:
            t, left, right, detection = item
        except (TypeError, ValueError) as exc:
            raise VizError(f"images[{i}] must be a (time_s, left, right, detection) tuple") from exc
        left, right = np.asarray(left), np.asarray(right)
        for eye, img in (("left", left), ("right", right)):
            if img.ndim not in (2, 3) or img.dtype != np.uint8 or img.size == 0:
                raise VizError(
                    f"images[{i}] {eye}: an image must be (H, W) or (H, W, 3) uint8, "
                    f"got {img.shape} {img.dtype}"
                )
        if not np.isfinite(float(t)):
            raise VizError(f"images[{i}]: time_s must be finite, got {t!r}")
        out.append((float(t), left, right, detection))
    return out


def _scene_frames(images: Any) -> list[tuple[float, np.ndarray]]:
    """A simulator recording's third-person frames [(time_s, frame)], else []."""
    frames = getattr(images, "view_frames", None)
    times = getattr(images, "view_time_s", None)
    if frames is None or times is None:
        return []
    return [(float(t), np.asarray(f)) for t, f in zip(times, frames, strict=True)]


def _detections(detection: Any) -> tuple[Any, Any]:
    if detection is None:
        return None, None
    if hasattr(detection, "left") and hasattr(detection, "right"):
        return detection.left, detection.right
    left, right = detection
    return left, right


def _finite_rows(a: np.ndarray) -> np.ndarray:
    return np.all(np.isfinite(a), axis=-1)


def log_reach(
    log: Any,
    kinematics: Any | None = None,
    path_rrd: str | os.PathLike[str] | None = None,
    *,
    images: Any = None,
    skill_answer: Any = None,
    options: RerunOptions | None = None,
    **option_keywords: Any,
) -> LoggedReach:
    """Log a reach to Rerun: an ``.rrd`` file, a spawned viewer or a running one.

    Parameters
    ----------
    log
        The run's :class:`gpdmp.reach.controller.ReachLog` (``controller.log``).
    kinematics
        The arm's kinematics (default ``log.kinematics``), for the links, the
        hand paths and the deviation ellipsoid; its joint count must be the log's.
    path_rrd
        The ``.rrd`` file to write. It is written to a temporary file in the same
        folder and renamed when complete: an existing file is replaced only by a
        whole recording.
    images
        Camera images: a sequence of ``(time_s, left, right, detection)`` with
        (H, W, 3) uint8 images and ``detection`` None, a
        :class:`gpdmp.perception.Sighting` or a pair of :class:`gpdmp.perception.Detection`
        (each may be None); or a :class:`gpdmp.sim.SimRecording` (its eye frames,
        the ball detected with :func:`gpdmp.perception.detect_ball`, and its
        third-person view frames).
    skill_answer
        A :class:`gpdmp.learning.skill.SkillQuery` (logged at the first tick with a goal),
        or ``[(time_s, SkillQuery), ...]`` (:func:`goal_answers`): the predicted
        goal's hand and its deviation ellipsoid.
    options
        Sinks and drawing (:class:`RerunOptions`); default ``RerunOptions()``.
    **option_keywords
        Any field of :class:`RerunOptions` (``recording``, ``app_id``, ``spawn``,
        ``connect``, ``n_sigma``, ``jpeg_quality``), overriding ``options``.

    Returns
    -------
    LoggedReach
        The file written, and what was logged.

    Raises
    ------
    VizError
        No rerun-sdk ("pip install gpdmp[viz]"), nowhere to log to, a path not
        ending in .rrd or in a folder that does not exist, an empty log, a
        kinematics of another joint count, bad images or skill answers, or a
        failure of the SDK.
    TypeError
        A keyword that is no field of :class:`RerunOptions`.
    """
    opts = _options(options, option_keywords)
    rr = _rerun()
    kin = _check_log(log, kinematics)
    _check_jpeg_quality(opts.jpeg_quality)
    out = _check_rrd_path(path_rrd) if path_rrd is not None else None
    _check_sinks(out, opts)
    answers = _answers(skill_answer, log)
    pairs = _image_pairs(images)
    scenes = _scene_frames(images)

    rec = opts.recording if opts.recording is not None else rr.RecordingStream(opts.app_id)
    tmp: Path | None = None
    try:
        if opts.recording is None:
            rec.set_log_time_enabled(False)
            rec.set_log_tick_enabled(False)
        tmp = _set_sinks(rr, rec, out, opts)
        entities = _ReachLogger(rr, rec, log, kin, opts).log_all(answers, pairs, scenes)
        rec.flush()
        if out is not None and tmp is not None:
            rec.disconnect()  # closes the file (and writes its footer)
            os.replace(tmp, out)
            tmp = None
    except VizError:
        raise
    except Exception as exc:
        raise VizError(f"logging the reach to Rerun failed: {type(exc).__name__}: {exc}") from exc
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
    return LoggedReach(out, len(log), len(answers), len(pairs), tuple(sorted(entities)))


def _options(options: RerunOptions | None, keywords: dict[str, Any]) -> RerunOptions:
    unknown = sorted(set(keywords) - set(_OPTION_NAMES))
    if unknown:
        raise TypeError(f"log_reach() got an unexpected keyword argument {unknown[0]!r}")
    return dataclasses.replace(options or RerunOptions(), **keywords)


def _check_log(log: Any, kinematics: Any | None) -> Any:
    """The kinematics to draw the log with (default the log's), checked against the log."""
    kin = kinematics if kinematics is not None else getattr(log, "kinematics", None)
    if kin is None:
        raise VizError("log_reach needs the arm's kinematics (the log has none)")
    if len(log) == 0:
        raise VizError("the reach log is empty: nothing to log")
    n_log = int(np.asarray(log.q_meas_rad).shape[1])
    n_kin = int(getattr(kin, "n_joints", n_log))
    if n_kin != n_log:
        raise VizError(f"the log has {n_log} arm joints but the kinematics {n_kin}")
    return kin


def _check_jpeg_quality(jpeg_quality: Any) -> None:
    if jpeg_quality is not None and not (
        isinstance(jpeg_quality, int)
        and not isinstance(jpeg_quality, bool)
        and 1 <= jpeg_quality <= 100
    ):
        raise VizError(f"jpeg_quality must be an integer in [1, 100] or None, got {jpeg_quality!r}")


def _check_sinks(out: Path | None, opts: RerunOptions) -> None:
    if out is None and opts.recording is None and not opts.spawn and opts.connect is None:
        raise VizError("log_reach: give path_rrd, spawn=True, connect=URL or a recording")
    if opts.recording is not None and (out is not None or opts.spawn or opts.connect is not None):
        raise VizError(
            "log_reach: a given recording logs to its own sinks; do not also give "
            "path_rrd, spawn or connect"
        )


def _set_sinks(rr: Any, rec: Any, out: Path | None, opts: RerunOptions) -> Path | None:
    """Point ``rec`` at its sinks; returns the temporary ``.rrd`` file written (or None)."""
    sinks: list[Any] = []
    tmp: Path | None = None
    if out is not None:
        fd, name = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".rrd", dir=out.parent)
        os.close(fd)
        tmp = Path(name)
        sinks.append(rr.FileSink(str(tmp)))
    if opts.connect is not None:
        sinks.append(rr.GrpcSink(opts.connect))
    if opts.spawn:
        rec.spawn(connect=False)
        if opts.connect is None:
            sinks.append(rr.GrpcSink())
    if sinks:
        rec.set_sinks(*sinks)
    return tmp


class _ReachLogger:
    """Logs one reach into a recording; per-tick data as columns (one ``send_columns`` per entity)."""

    def __init__(self, rr: Any, rec: Any, log: Any, kin: Any, opts: RerunOptions) -> None:
        self.rr, self.rec, self.log, self.kin, self.opts = rr, rec, log, kin, opts
        self.times = np.asarray(log.time_s, dtype=float)
        self.ticks = np.arange(len(self.times))
        self.written: set[str] = set()
        self.camera = _camera_model(kin, log)

    def index(self, rows: np.ndarray) -> list[Any]:
        return [
            self.rr.TimeColumn(TIMELINE, duration=self.times[rows]),
            self.rr.TimeColumn(TICKS, sequence=self.ticks[rows]),
        ]

    def at(self, k: int) -> None:
        self.rec.set_time(TIMELINE, duration=float(self.times[k]))
        self.rec.set_time(TICKS, sequence=int(k))

    def log_all(
        self,
        answers: list[tuple[float, Any]],
        pairs: list[tuple[float, np.ndarray, np.ndarray, Any]],
        scenes: list[tuple[float, np.ndarray]],
    ) -> set[str]:
        """Log everything; returns the entity paths written."""
        q_meas = np.asarray(self.log.q_meas_rad, dtype=float)
        q_cmd = np.asarray(self.log.q_cmd_rad, dtype=float)
        hand = np.asarray(self.kin.forward_kinematics(q_meas), dtype=float)
        hand_cmd = np.asarray(self.kin.forward_kinematics(q_cmd), dtype=float)
        self.arm_and_hand(arm_points(self.kin, q_meas), hand, hand_cmd)
        true_target = self.balls()
        self.hand_error(np.linalg.norm(hand - true_target, axis=1))
        self.cameras()
        self.events()
        self.goals(answers)
        self.images(pairs)
        self.scenes(scenes)
        return self.written

    def arm_and_hand(self, arm: np.ndarray, hand: np.ndarray, hand_cmd: np.ndarray) -> None:
        """The arm's links and the measured and commanded hand, every tick; both hand paths."""
        rr, rec, e = self.rr, self.rec, ENTITIES
        every = np.ones(len(self.times), dtype=bool)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for key, path, color in (
            ("path_executed", hand, _COLORS["measured"]),
            ("path_planned", hand_cmd, _COLORS["commanded"]),
        ):
            rec.log(e[key], rr.LineStrips3D([path], colors=[color], radii=0.002), static=True)
        rec.log(
            e["arm"], rr.LineStrips3D.from_fields(colors=[_COLORS["arm"]], radii=0.004), static=True
        )
        rec.send_columns(e["arm"], self.index(every), rr.LineStrips3D.columns(strips=arm))
        for key, pts, color, radius in (
            ("hand_measured", hand, _COLORS["measured"], 0.008),
            ("hand_commanded", hand_cmd, _COLORS["commanded"], 0.005),
        ):
            rec.log(e[key], rr.Points3D.from_fields(colors=[color], radii=radius), static=True)
            rec.send_columns(e[key], self.index(every), rr.Points3D.columns(positions=pts))
        self.written |= {"world", e["arm"], e["hand_measured"], e["hand_commanded"]}
        self.written |= {e["path_executed"], e["path_planned"]}

    def balls(self) -> np.ndarray:
        """The true, filtered and estimated ball where known (cleared when lost); returns the true one."""
        rr, rec, e, log = self.rr, self.rec, ENTITIES, self.log
        balls = {
            "ball_true": (np.asarray(log.true_target_m, dtype=float), _COLORS["true"], 0.02),
            "ball_filtered": (np.asarray(log.filtered_m, dtype=float), _COLORS["filtered"], 0.006),
            "ball_estimate": (np.asarray(log.estimate_m, dtype=float), _COLORS["estimate"], 0.003),
        }
        for key, (pts, color, radius) in balls.items():
            seen = _finite_rows(pts)
            if not seen.any():
                continue
            rec.log(e[key], rr.Points3D.from_fields(colors=[color], radii=radius), static=True)
            rec.send_columns(e[key], self.index(seen), rr.Points3D.columns(positions=pts[seen]))
            for k in np.flatnonzero(seen[:-1] & ~seen[1:]) + 1:  # lost: clear it
                self.at(int(k))
                rec.log(e[key], rr.Clear(recursive=False))
            self.written.add(e[key])
        return balls["ball_true"][0]

    def hand_error(self, error: np.ndarray) -> None:
        """The hand's distance to the true target where it is known."""
        known = np.isfinite(error)
        if known.any():
            self.rec.send_columns(
                ENTITIES["hand_error"],
                self.index(known),
                self.rr.Scalars.columns(scalars=error[known]),
            )
            self.written.add(ENTITIES["hand_error"])

    def cameras(self) -> None:
        """The eye cameras' pinholes and, where the head is known, their poses."""
        if self.camera is None:
            return
        rr, rec = self.rr, self.rec
        head = np.asarray(self.log.head_rad, dtype=float)
        pose_of, (k_matrix, width, height) = self.camera
        good = _finite_rows(head)
        for eye in ("left", "right"):
            rec.log(
                f"world/camera/{eye}/image",
                rr.Pinhole(image_from_camera=k_matrix, width=width, height=height),
                static=True,
            )
            self.written.add(f"world/camera/{eye}/image")
            if good.any():
                poses = np.asarray(pose_of(head[good], eye), dtype=float)
                rec.send_columns(
                    f"world/camera/{eye}",
                    self.index(good),
                    rr.Transform3D.columns(
                        translation=poses[:, :3, 3],
                        quaternion=_quaternion_xyzw(poses[:, :3, :3]),
                    ),
                )
                self.written.add(f"world/camera/{eye}")

    def events(self) -> None:
        """The log's events as text, each at its tick (else at the end)."""
        n = len(self.times)
        for ev in getattr(self.log, "events", None) or []:
            tick = ev.get("tick") if isinstance(ev, dict) else None
            self.at(tick if isinstance(tick, int) and 0 <= tick < n else n - 1)
            self.rec.log(ENTITIES["events"], self.rr.TextLog(_event_text(ev)))
            self.written.add(ENTITIES["events"])

    def goals(self, answers: list[tuple[float, Any]]) -> None:
        """Each skill answer: the hand at its goal and the deviation ellipsoid there."""
        rr, rec, e = self.rr, self.rec, ENTITIES
        for t, answer in answers:
            centre, half, axes = goal_ellipsoid(
                self.kin, _goal_of(answer), answer.goal_std_rad, n_sigma=self.opts.n_sigma
            )
            rec.set_time(TIMELINE, duration=t)
            rec.log(e["goal_hand"], rr.Points3D([centre], colors=[_COLORS["goal"]], radii=0.004))
            rec.log(
                e["goal_deviation"],
                rr.Ellipsoids3D(
                    centers=[centre],
                    half_sizes=[half],
                    quaternions=[rr.Quaternion(xyzw=_quaternion_xyzw(axes))],
                    colors=[_COLORS["goal"]],
                ),
            )
            self.written |= {e["goal_hand"], e["goal_deviation"]}

    def images(self, pairs: list[tuple[float, np.ndarray, np.ndarray, Any]]) -> None:
        """The camera images and the ball detected in each (cleared when not detected)."""
        rr, rec = self.rr, self.rec
        for t, left, right, detection in pairs:
            rec.set_time(TIMELINE, duration=t)
            dets = _detections(detection)
            for eye, img, det in (("left", left, dets[0]), ("right", right, dets[1])):
                base = f"world/camera/{eye}/image" if self.camera is not None else f"cameras/{eye}"
                rec.log(base, _image(rr, img, self.opts.jpeg_quality))
                if det is not None:
                    rec.log(
                        f"{base}/ball",
                        rr.Points2D(
                            [[float(det.u_px), float(det.v_px)]],
                            radii=max(float(getattr(det, "radius_px", 3.0)), 1.0),
                            colors=[_COLORS["filtered"]],
                        ),
                    )
                else:
                    rec.log(f"{base}/ball", rr.Clear(recursive=False))
                self.written |= {base, f"{base}/ball"}

    def scenes(self, scenes: list[tuple[float, np.ndarray]]) -> None:
        """A simulator recording's third-person frames."""
        for t, frame in scenes:
            self.rec.set_time(TIMELINE, duration=t)
            self.rec.log(ENTITIES["scene"], _image(self.rr, frame, self.opts.jpeg_quality))
            self.written.add(ENTITIES["scene"])


def _image(rr: Any, img: np.ndarray, jpeg_quality: int | None) -> Any:
    image = rr.Image(img)
    if jpeg_quality is not None and img.ndim == 3 and img.shape[-1] == 3:
        image = image.compress(jpeg_quality=jpeg_quality)
    return image


def _camera_model(kin: Any, log: Any) -> tuple[Any, tuple[np.ndarray, int, int]] | None:
    """(camera_pose(head, eye), (K, width, height)) for kinematics with eye cameras, else None."""
    robot = getattr(kin, "robot", kin)
    pose = getattr(robot, "camera_pose", None)
    spec = getattr(robot, "camera", None)
    if pose is None or spec is None or not hasattr(spec, "camera_matrix"):
        return None
    if np.asarray(log.head_rad).shape[1] == 0:
        return None
    return pose, (np.asarray(spec.camera_matrix(), float), int(spec.width_px), int(spec.height_px))


def _event_text(event: Any) -> str:
    """One line for a log event: ``"phase REACH: target_m=[0.170, -0.110, 0.040], ..."``."""
    if not isinstance(event, dict):
        return str(event)
    if "event" in event:
        head = str(event["event"])
    elif "phase" in event:
        head = f"phase {event['phase']}"
    else:
        head = "event"
    skip = {"event", "tick", "time_s"} | ({"phase"} if "event" not in event else set())

    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        if isinstance(v, list | tuple):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        return str(v)

    rest = ", ".join(f"{k}={fmt(v)}" for k, v in event.items() if k not in skip)
    return f"{head}: {rest}" if rest else head
