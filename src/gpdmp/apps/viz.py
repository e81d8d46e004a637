"""Look at the robot: a reach logged to the Rerun viewer (optional extra ``gpdmp[viz]``).

:func:`log_reach` writes a finished reach (a :class:`gpdmp.reach.controller.ReachLog`) to a
Rerun recording: an ``.rrd`` file, a viewer it spawns, or a running viewer it
connects to. On the timeline ``time`` (the log's ``time_s``, seconds; also the
sequence ``tick``) the recording holds:

========================== ============== ==================================================
entity                     archetype      what
========================== ============== ==================================================
``world/arm``              LineStrips3D   the arm's joints/links, base to hand, every tick
``world/hand/measured``    Points3D       the hand (forward kinematics of the measured joints)
``world/hand/commanded``   Points3D       the hand of the commanded joints
``world/paths/executed``   LineStrips3D   the whole measured hand path (static)
``world/paths/planned``    LineStrips3D   the whole commanded (planned) hand path (static)
``world/ball/true``        Points3D       the true target, when known
``world/ball/filtered``    Points3D       the filtered estimate
``world/ball/estimate``    Points3D       the raw estimate (when seen)
``world/goal/hand``        Points3D       the hand at the predicted goal (skill answers)
``world/goal/deviation``   Ellipsoids3D   the GP's deviation there (1 sigma, metres)
``world/camera/<eye>``     Transform3D    the eye camera's pose (robots with a head)
``.../<eye>/image``        Pinhole, Image the camera image (``cameras/<eye>`` without a pose)
``.../<eye>/image/ball``   Points2D       the ball detected in it
``views/scene``            Image          a simulator recording's third-person view
``plots/hand_error_m``     Scalars        hand - true target distance, metres
``events``                 TextLog        the log's events (phase changes, goals, the stop)
========================== ============== ==================================================

The arm's links: for the HOAP-3 (:class:`gpdmp.robot.hoap3.HOAP3`, or
:class:`gpdmp.robot.arm.HOAP3Arm`) the origins of its DH frames
(:meth:`~gpdmp.robot.hoap3.HOAP3.link_frames`) and the hand; for a
:class:`gpdmp.robot.arm.MujocoArm` the origins of the bodies on its chain and the tip;
for any other :class:`gpdmp.robot.arm.ArmModel` the base origin and the tip only.

The deviation ellipsoid (:func:`goal_ellipsoid`) propagates a skill answer's
``goal_std_rad`` through the arm's positional Jacobian at the predicted goal:
hand covariance ``J diag(std^2) J^T``, half-axes the square roots of its
eigenvalues along its eigenvectors.

Importing this module needs no Rerun; calling :func:`log_reach` or
:func:`read_rrd` without it raises :class:`gpdmp.errors.VizError` ("pip install
gpdmp[viz]"). :func:`view_in_mujoco` and :func:`viewing` open MuJoCo's own
interactive viewer.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.errors import VizError

__all__ = [
    "ENTITIES",
    "LoggedReach",
    "RrdEntity",
    "VizError",
    "arm_points",
    "check_rerun_output",
    "goal_answers",
    "goal_ellipsoid",
    "log_reach",
    "read_rrd",
    "view_in_mujoco",
    "viewing",
]

INSTALL_HINT = "pip install gpdmp[viz]"
TIMELINE = "time"
TICKS = "tick"

#: The entity paths :func:`log_reach` writes (images: see the module docstring).
ENTITIES: dict[str, str] = {
    "arm": "world/arm",
    "hand_measured": "world/hand/measured",
    "hand_commanded": "world/hand/commanded",
    "path_executed": "world/paths/executed",
    "path_planned": "world/paths/planned",
    "ball_true": "world/ball/true",
    "ball_filtered": "world/ball/filtered",
    "ball_estimate": "world/ball/estimate",
    "goal_hand": "world/goal/hand",
    "goal_deviation": "world/goal/deviation",
    "scene": "views/scene",
    "hand_error": "plots/hand_error_m",
    "events": "events",
}

_COLORS = {
    "arm": (90, 110, 140),
    "measured": (30, 120, 220),
    "commanded": (250, 150, 30),
    "true": (220, 30, 30),
    "filtered": (30, 170, 60),
    "estimate": (150, 150, 150),
    "goal": (170, 60, 200),
}


def _rerun() -> Any:
    """The ``rerun`` module, or :class:`VizError` with the install hint."""
    try:
        return importlib.import_module("rerun")
    except ImportError as exc:
        raise VizError(
            f"logging to the Rerun viewer needs the Rerun SDK (rerun-sdk): {INSTALL_HINT}"
        ) from exc


def _rerun_chunk() -> Any:
    _rerun()
    try:
        return importlib.import_module("rerun.chunk")
    except ImportError as exc:  # an SDK too old to read .rrd files back
        raise VizError(
            f"reading .rrd files needs rerun-sdk >= 0.46 (rerun.chunk): {INSTALL_HINT}"
        ) from exc


# --------------------------------------------------------------------------- geometry


def arm_points(kinematics: Any, q_rad: Any) -> np.ndarray:
    """Joint/link positions of the arm from its base to the hand, metres, (..., P, 3).

    Parameters
    ----------
    kinematics
        :class:`gpdmp.robot.hoap3.HOAP3` or :class:`gpdmp.robot.arm.HOAP3Arm` (the base
        origin, the origins of the DH frames of :meth:`~gpdmp.robot.hoap3.HOAP3.link_frames`
        and the hand: P = 8), a :class:`gpdmp.robot.arm.MujocoArm` (the bodies on the
        chain and the tip), or any :class:`gpdmp.robot.arm.ArmModel` (base origin and
        tip: P = 2).
    q_rad
        Arm joints (..., n), radians.

    Raises
    ------
    RobotError
        ``q_rad`` of the wrong shape or not finite (the kinematics' check).
    """
    robot = getattr(kinematics, "robot", kinematics)
    if hasattr(robot, "link_frames") and hasattr(robot, "forward_kinematics"):
        q = robot.check_joints(q_rad)
        frames = robot.link_frames(q)
        origin = np.zeros((*q.shape[:-1], 1, 3))
        hand = robot.forward_kinematics(q)[..., None, :]
        return np.concatenate([origin, frames[..., :3, 3], hand], axis=-2)
    chain = _mujoco_chain(kinematics, q_rad)
    if chain is not None:
        return chain
    q = kinematics.check_joints(q_rad)
    tip = np.asarray(kinematics.forward_kinematics(q), dtype=float)[..., None, :]
    return np.concatenate([np.zeros_like(tip), tip], axis=-2)


def _mujoco_chain(kinematics: Any, q_rad: Any) -> np.ndarray | None:
    """Body origins along a :class:`MujocoArm`'s chain and its tip, or None for other arms."""
    try:
        from gpdmp.robot.mujoco_arm import MujocoArm
    except ImportError:  # pragma: no cover - mujoco is a core dependency
        return None
    if not isinstance(kinematics, MujocoArm):
        return None
    import mujoco

    q = kinematics.check_joints(q_rad)
    flat = q.reshape(-1, kinematics.n_joints)
    model = kinematics.model
    data = mujoco.MjData(model)
    data.qpos[:] = kinematics._reference_qpos()
    chain = list(kinematics._chain)
    out = np.empty((len(flat), len(chain) + 1, 3))
    for i, row in enumerate(flat):
        data.qpos[kinematics._qadr] = row
        mujoco.mj_kinematics(model, data)
        out[i, :-1] = data.xpos[chain]
        out[i, -1] = (
            data.site_xpos[kinematics._tip_id]
            if kinematics.tip_kind == "site"
            else data.xpos[kinematics._tip_id]
        )
    return out.reshape(*q.shape[:-1], len(chain) + 1, 3)


def goal_ellipsoid(
    kinematics: Any, goal_rad: Any, goal_std_rad: Any, *, n_sigma: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hand's deviation at a predicted goal: centre, half-axes and axes.

    The goal angles' deviations (independent, as the GP predicts each joint
    alone) are propagated through the positional Jacobian ``J`` at the goal:
    the hand covariance is ``C = J diag(std^2) J^T`` (m^2).

    Parameters
    ----------
    kinematics
        The arm (``forward_kinematics_and_jacobian``, or ``forward_kinematics``
        and ``jacobian``).
    goal_rad
        The predicted goal (n,), radians.
    goal_std_rad
        Its standard deviations (n,), radians (:attr:`gpdmp.learning.skill.SkillQuery.goal_std_rad`).
    n_sigma
        Scale of the half-axes (1: one standard deviation).

    Returns
    -------
    centre_m
        The hand at the goal (3,), metres.
    half_axes_m
        ``n_sigma`` times the square roots of C's eigenvalues (3,), metres, largest first.
    axes
        (3, 3) rotation whose columns are the matching eigenvectors (det +1).

    Raises
    ------
    VizError
        Shapes that do not match the arm, non-finite or negative deviations,
        a bad ``n_sigma``.
    """
    goal = np.asarray(goal_rad, dtype=float)
    std = np.asarray(goal_std_rad, dtype=float)
    if goal.ndim != 1 or std.shape != goal.shape:
        raise VizError(
            f"goal_rad and goal_std_rad must be two (n,) arrays, got {goal.shape} and {std.shape}"
        )
    if not (np.all(np.isfinite(goal)) and np.all(np.isfinite(std)) and np.all(std >= 0)):
        raise VizError("goal_rad must be finite and goal_std_rad finite and >= 0")
    if not (np.isfinite(n_sigma) and n_sigma > 0):
        raise VizError(f"n_sigma must be positive, got {n_sigma}")
    if hasattr(kinematics, "forward_kinematics_and_jacobian"):
        centre, jac = kinematics.forward_kinematics_and_jacobian(goal)
    else:
        centre, jac = kinematics.forward_kinematics(goal), kinematics.jacobian(goal)
    jac = np.asarray(jac, dtype=float)
    if jac.shape != (3, goal.shape[0]):
        raise VizError(f"the goal has {goal.shape[0]} joints but the arm's Jacobian is {jac.shape}")
    cov = (jac * std**2) @ jac.T
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    order = np.argsort(w)[::-1]
    w, v = np.clip(w[order], 0.0, None), v[:, order]
    if np.linalg.det(v) < 0:
        v[:, 2] = -v[:, 2]
    return np.asarray(centre, dtype=float), n_sigma * np.sqrt(w), v


def _quaternion_xyzw(rotation: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rotation).as_quat()


def goal_answers(log: Any, skill: Any, **query_options: Any) -> list[tuple[float, Any]]:
    """The skill's answers for the log's goals: ``[(time_s, SkillQuery), ...]``.

    One per goal change: each tick where the log's ``goal_target_m`` (the target
    whose query gave the current goal) takes a new finite value. The skill is
    queried again: ``skill.query(target, extrapolate=True, **query_options)`` (the
    controller already accepted these targets; a skill whose ``query`` takes no
    ``extrapolate`` is called without it). Pass the result as ``skill_answer`` to
    :func:`log_reach`.
    """
    options = {"extrapolate": True, **query_options}

    def ask(target: np.ndarray) -> Any:
        try:
            return skill.query(target, **options)
        except TypeError:
            if query_options:
                raise
            return skill.query(target)

    targets = np.asarray(log.goal_target_m, dtype=float)
    times = np.asarray(log.time_s, dtype=float)
    out: list[tuple[float, Any]] = []
    last: np.ndarray | None = None
    for k in range(len(targets)):
        t = targets[k]
        if not np.all(np.isfinite(t)) or (last is not None and np.array_equal(t, last)):
            continue
        last = t
        out.append((float(times[k]), ask(t)))
    return out


# --------------------------------------------------------------------------- logging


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
    recording: Any = None,
    app_id: str = "gpdmp",
    spawn: bool = False,
    connect: str | None = None,
    n_sigma: float = 1.0,
    jpeg_quality: int | None = 90,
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
        The ellipsoid's half-axes in standard deviations.
    jpeg_quality
        Camera images are stored JPEG-compressed at this quality (1-100);
        None stores them raw.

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
    """
    rr = _rerun()
    kin = kinematics if kinematics is not None else getattr(log, "kinematics", None)
    if kin is None:
        raise VizError("log_reach needs the arm's kinematics (the log has none)")
    n = len(log)
    if n == 0:
        raise VizError("the reach log is empty: nothing to log")
    n_log = int(np.asarray(log.q_meas_rad).shape[1])
    n_kin = int(getattr(kin, "n_joints", n_log))
    if n_kin != n_log:
        raise VizError(f"the log has {n_log} arm joints but the kinematics {n_kin}")
    if jpeg_quality is not None and not (
        isinstance(jpeg_quality, int)
        and not isinstance(jpeg_quality, bool)
        and 1 <= jpeg_quality <= 100
    ):
        raise VizError(f"jpeg_quality must be an integer in [1, 100] or None, got {jpeg_quality!r}")
    out = _check_rrd_path(path_rrd) if path_rrd is not None else None
    if out is None and recording is None and not spawn and connect is None:
        raise VizError("log_reach: give path_rrd, spawn=True, connect=URL or a recording")
    if recording is not None and (out is not None or spawn or connect is not None):
        raise VizError(
            "log_reach: a given recording logs to its own sinks; do not also give "
            "path_rrd, spawn or connect"
        )
    answers = _answers(skill_answer, log)
    pairs = _image_pairs(images)
    scenes = _scene_frames(images)

    rec = recording if recording is not None else rr.RecordingStream(app_id)
    tmp: Path | None = None
    try:
        if recording is None:
            rec.set_log_time_enabled(False)
            rec.set_log_tick_enabled(False)
        sinks: list[Any] = []
        if out is not None:
            fd, name = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".rrd", dir=out.parent)
            os.close(fd)
            tmp = Path(name)
            sinks.append(rr.FileSink(str(tmp)))
        if connect is not None:
            sinks.append(rr.GrpcSink(connect))
        if spawn:
            rec.spawn(connect=False)
            if connect is None:
                sinks.append(rr.GrpcSink())
        if sinks:
            rec.set_sinks(*sinks)
        entities = _log_all(rr, rec, log, kin, answers, pairs, scenes, n_sigma, jpeg_quality)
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
    return LoggedReach(out, n, len(answers), len(pairs), tuple(sorted(entities)))


def _log_all(
    rr: Any,
    rec: Any,
    log: Any,
    kin: Any,
    answers: list[tuple[float, Any]],
    pairs: list[tuple[float, np.ndarray, np.ndarray, Any]],
    scenes: list[tuple[float, np.ndarray]],
    n_sigma: float,
    jpeg_quality: int | None,
) -> set[str]:
    """Log everything; per-tick data as columns (``send_columns``: one call per entity)."""
    e = ENTITIES
    times = np.asarray(log.time_s, dtype=float)
    ticks = np.arange(len(times))
    q_meas = np.asarray(log.q_meas_rad, dtype=float)
    q_cmd = np.asarray(log.q_cmd_rad, dtype=float)
    arm = arm_points(kin, q_meas)
    hand = np.asarray(kin.forward_kinematics(q_meas), dtype=float)
    hand_cmd = np.asarray(kin.forward_kinematics(q_cmd), dtype=float)
    balls = {
        "ball_true": (np.asarray(log.true_target_m, dtype=float), _COLORS["true"], 0.02),
        "ball_filtered": (np.asarray(log.filtered_m, dtype=float), _COLORS["filtered"], 0.006),
        "ball_estimate": (np.asarray(log.estimate_m, dtype=float), _COLORS["estimate"], 0.003),
    }
    error = np.linalg.norm(hand - balls["ball_true"][0], axis=1)
    written: set[str] = set()

    def index(rows: np.ndarray) -> list[Any]:
        return [
            rr.TimeColumn(TIMELINE, duration=times[rows]),
            rr.TimeColumn(TICKS, sequence=ticks[rows]),
        ]

    def at(k: int) -> None:
        rec.set_time(TIMELINE, duration=float(times[k]))
        rec.set_time(TICKS, sequence=int(k))

    every = np.ones(len(times), dtype=bool)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for key, path, color in (
        ("path_executed", hand, _COLORS["measured"]),
        ("path_planned", hand_cmd, _COLORS["commanded"]),
    ):
        rec.log(e[key], rr.LineStrips3D([path], colors=[color], radii=0.002), static=True)
    rec.log(
        e["arm"], rr.LineStrips3D.from_fields(colors=[_COLORS["arm"]], radii=0.004), static=True
    )
    rec.send_columns(e["arm"], index(every), rr.LineStrips3D.columns(strips=arm))
    for key, pts, color, radius in (
        ("hand_measured", hand, _COLORS["measured"], 0.008),
        ("hand_commanded", hand_cmd, _COLORS["commanded"], 0.005),
    ):
        rec.log(e[key], rr.Points3D.from_fields(colors=[color], radii=radius), static=True)
        rec.send_columns(e[key], index(every), rr.Points3D.columns(positions=pts))
    written |= {"world", e["arm"], e["hand_measured"], e["hand_commanded"]}
    written |= {e["path_executed"], e["path_planned"]}

    for key, (pts, color, radius) in balls.items():
        seen = _finite_rows(pts)
        if not seen.any():
            continue
        rec.log(e[key], rr.Points3D.from_fields(colors=[color], radii=radius), static=True)
        rec.send_columns(e[key], index(seen), rr.Points3D.columns(positions=pts[seen]))
        for k in np.flatnonzero(seen[:-1] & ~seen[1:]) + 1:  # lost: clear it
            at(int(k))
            rec.log(e[key], rr.Clear(recursive=False))
        written.add(e[key])

    known = np.isfinite(error)
    if known.any():
        rec.send_columns(e["hand_error"], index(known), rr.Scalars.columns(scalars=error[known]))
        written.add(e["hand_error"])

    camera = _camera_model(kin, log)
    head = np.asarray(log.head_rad, dtype=float)
    if camera is not None:
        pose_of, (k_matrix, width, height) = camera
        good = _finite_rows(head)
        for eye in ("left", "right"):
            rec.log(
                f"world/camera/{eye}/image",
                rr.Pinhole(image_from_camera=k_matrix, width=width, height=height),
                static=True,
            )
            written.add(f"world/camera/{eye}/image")
            if good.any():
                poses = np.asarray(pose_of(head[good], eye), dtype=float)
                rec.send_columns(
                    f"world/camera/{eye}",
                    index(good),
                    rr.Transform3D.columns(
                        translation=poses[:, :3, 3],
                        quaternion=_quaternion_xyzw(poses[:, :3, :3]),
                    ),
                )
                written.add(f"world/camera/{eye}")

    for ev in getattr(log, "events", None) or []:
        tick = ev.get("tick") if isinstance(ev, dict) else None
        at(tick if isinstance(tick, int) and 0 <= tick < len(times) else len(times) - 1)
        rec.log(e["events"], rr.TextLog(_event_text(ev)))
        written.add(e["events"])

    for t, answer in answers:
        centre, half, axes = goal_ellipsoid(
            kin, _goal_of(answer), answer.goal_std_rad, n_sigma=n_sigma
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
        written |= {e["goal_hand"], e["goal_deviation"]}

    for t, left, right, detection in pairs:
        rec.set_time(TIMELINE, duration=t)
        dets = _detections(detection)
        for eye, img, det in (("left", left, dets[0]), ("right", right, dets[1])):
            base = f"world/camera/{eye}/image" if camera is not None else f"cameras/{eye}"
            rec.log(base, _image(rr, img, jpeg_quality))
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
            written |= {base, f"{base}/ball"}

    for t, frame in scenes:
        rec.set_time(TIMELINE, duration=t)
        rec.log(e["scene"], _image(rr, frame, jpeg_quality))
        written.add(e["scene"])
    return written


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


# --------------------------------------------------------------------------- reading back


@dataclass(frozen=True)
class RrdEntity:
    """One entity of an ``.rrd`` file, as :func:`read_rrd` returns it.

    Attributes
    ----------
    path
        The entity path (without the leading ``/``).
    time_s
        (R,) the ``time`` (seconds) of its R rows on the timeline, in time order;
        empty for an entity with static data only.
    components
        Component name (e.g. ``"Points3D:positions"``) -> list of R values, each
        a numpy array (float32 positions, uint8 image bytes, ...) or None where
        that row has no value (e.g. a ``Clear`` row).
    static
        Component name -> its static value (numpy array), e.g. colours and radii
        logged once, or a path logged as a whole.
    """

    path: str
    time_s: np.ndarray
    components: dict[str, list[Any]]
    static: dict[str, Any]

    def __len__(self) -> int:
        """Rows on the timeline."""
        return len(self.time_s)

    def values(self, component: str) -> list[Any]:
        """The rows' values of ``component`` (``KeyError`` naming the ones there are)."""
        if component not in self.components:
            raise KeyError(
                f"{self.path} has no timed component {component!r} "
                f"(it has {sorted(self.components)}; static: {sorted(self.static)})"
            )
        return self.components[component]


def _to_numpy(value: Any) -> Any:
    if value is None:
        return None
    try:
        return np.asarray(value)
    except (TypeError, ValueError):  # ragged lists of lists
        return value


def read_rrd(path_rrd: str | os.PathLike[str]) -> dict[str, RrdEntity]:
    """Read an ``.rrd`` file's first recording back: entity path -> :class:`RrdEntity`.

    Rows of one entity from several chunks are merged in time order. Needs
    rerun-sdk >= 0.46 (``rerun.chunk.RrdReader``).

    Raises
    ------
    VizError
        No rerun-sdk, a missing file, or a file Rerun cannot read.
    """
    chunk_mod = _rerun_chunk()
    path = Path(path_rrd).expanduser()
    if not path.is_file():
        raise VizError(f"{path} does not exist" if not path.exists() else f"{path} is not a file")
    try:
        chunks = list(chunk_mod.RrdReader(str(path)).store().stream().to_chunks())
    except Exception as exc:
        raise VizError(f"{path}: not a readable Rerun recording ({exc})") from exc
    rows: dict[str, list[tuple[float, int, dict[str, Any]]]] = {}
    static: dict[str, dict[str, Any]] = {}
    order = 0
    for chunk in chunks:
        entity = str(chunk.entity_path).lstrip("/")
        if entity.startswith("__"):
            continue
        batch = chunk.to_record_batch()
        names = [nm for nm in batch.schema.names if ":" in nm]
        cols = {nm: batch.column(nm).to_pylist() for nm in names}
        static.setdefault(entity, {})
        rows.setdefault(entity, [])
        if TIMELINE not in batch.schema.names:
            for nm in names:
                static[entity][nm] = _to_numpy(cols[nm][-1])
            continue
        t = batch.column(TIMELINE).cast("int64").to_numpy(zero_copy_only=False) * 1e-9
        for r in range(batch.num_rows):
            rows[entity].append((float(t[r]), order, {nm: cols[nm][r] for nm in names}))
            order += 1
    out: dict[str, RrdEntity] = {}
    for entity, items in rows.items():
        items.sort(key=lambda it: (it[0], it[1]))
        names = sorted({nm for _, _, row in items for nm in row})
        comps = {nm: [_to_numpy(row.get(nm)) for _, _, row in items] for nm in names}
        times = np.array([t for t, _, _ in items], dtype=float)
        out[entity] = RrdEntity(entity, times, comps, static[entity])
    return out


# --------------------------------------------------------------------------- MuJoCo viewer


def _mujoco_model_data(obj: Any) -> tuple[Any, Any]:
    import mujoco

    seen = 0
    while seen < 4:
        if isinstance(obj, mujoco.MjModel):
            return obj, mujoco.MjData(obj)
        model = getattr(obj, "model", None)
        if isinstance(model, mujoco.MjModel):
            data = getattr(obj, "data", None)
            return model, data if isinstance(data, mujoco.MjData) else mujoco.MjData(model)
        inner = next(
            (getattr(obj, a) for a in ("robot", "inner", "_robot") if hasattr(obj, a)), None
        )
        if inner is None or inner is obj:
            break
        obj, seen = inner, seen + 1
    raise VizError(
        f"cannot view {type(obj).__name__} in MuJoCo: give a MujocoRobot, MujocoArmRobot, "
        "MujocoArm or mujoco.MjModel"
    )


def view_in_mujoco(robot_or_model: Any, **options: Any) -> Any:
    """Open MuJoCo's interactive viewer (``mujoco.viewer.launch_passive``) on a simulation.

    Parameters
    ----------
    robot_or_model
        A :class:`gpdmp.sim.MujocoRobot` or :class:`gpdmp.sim.MujocoArmRobot`
        (its live ``model`` and ``data``: call ``handle.sync()`` after each tick
        to show the new state), a wrapper of one (a
        :class:`gpdmp.robot.safety.GuardedRobot`), a :class:`gpdmp.robot.arm.MujocoArm` or a
        ``mujoco.MjModel`` (a fresh ``MjData``).
    options
        Passed to ``launch_passive`` (e.g. ``show_left_ui=False``).

    Returns
    -------
    mujoco.viewer.Handle
        The passive viewer (a context manager; ``handle.is_running()``,
        ``handle.sync()``, ``handle.close()``).

    Raises
    ------
    VizError
        No display (neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` set), an object
        without a MuJoCo model, or a viewer that cannot start.
    """
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise VizError(
            "no display: MuJoCo's viewer needs a desktop session (DISPLAY or WAYLAND_DISPLAY "
            "is not set); log to a file with --rerun FILE.rrd instead"
        )
    model, data = _mujoco_model_data(robot_or_model)
    try:
        import mujoco.viewer

        return mujoco.viewer.launch_passive(model, data, **options)
    except Exception as exc:
        raise VizError(f"MuJoCo's viewer could not start: {type(exc).__name__}: {exc}") from exc


@contextlib.contextmanager
def viewing(robot: Any, **options: Any) -> Iterator[Any]:
    """Show a simulated robot in MuJoCo's viewer while it runs: ``with viewing(sim): ctl.run()``.

    Opens the viewer with :func:`view_in_mujoco` and, inside the ``with`` block,
    makes ``robot.wait_tick()`` also show the new state (``handle.sync()``, while
    the window is open; closing the window does not stop the run). On leaving the
    block the robot's own ``wait_tick`` is restored and the viewer closed. Give
    the simulator itself (the object whose ``wait_tick`` the controller ends up
    calling), not a :class:`gpdmp.robot.safety.GuardedRobot` around it.

    Raises
    ------
    VizError
        As :func:`view_in_mujoco` (no display, no MuJoCo model).
    """
    handle = view_in_mujoco(robot, **options)
    had_own = "wait_tick" in vars(robot)
    original = robot.wait_tick

    def wait_tick() -> None:
        original()
        if handle.is_running():
            handle.sync()

    robot.wait_tick = wait_tick
    try:
        yield handle
    finally:
        if had_own:
            robot.wait_tick = original
        else:
            del robot.wait_tick
        handle.close()
