"""What a simulated run leaves behind: joint trajectories, ball path, frames, GIFs."""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp._io import atomic_write, atomic_write_bytes, load_npz
from gpdmp.errors import SimulationError

_ARRAYS = (
    "time_s",
    "q_command_rad",
    "q_measured_rad",
    "head_command_rad",
    "head_measured_rad",
    "ball_m",
    "hand_m",
    "hand_closed",
    "ball_held",
)
_OPTIONAL = ("frame_time_s", "frames_left", "frames_right", "view_time_s", "view_frames")
_REC_KEYS = _ARRAYS + _OPTIONAL  # every field of a SimRecording, required ones first


@dataclass(frozen=True)
class SimRecording:
    """A recorded run of :class:`gpdmp.sim.MujocoRobot`, one row per control tick.

    Row ``k`` is taken at the end of tick ``k`` (time ``time_s[k]``): the arm
    command in force during that tick (the position to be reached at its end)
    and the measured joints, head, ball and hand site at that instant.

    Attributes
    ----------
    time_s
        (T,) seconds.
    q_command_rad, q_measured_rad
        (T, 4) commanded and measured arm joints, radians.
    head_command_rad, head_measured_rad
        (T, 2) pan and tilt, radians.
    ball_m, hand_m
        (T, 3) ball centre and hand site in the base frame, metres.
    hand_closed, ball_held
        (T,) whether the hand was commanded closed and whether it held the ball.
    frame_time_s, frames_left, frames_right
        Eye images (K, H, W, 3) uint8 taken every ``record_frames_every`` ticks, or None.
    view_time_s, view_frames
        Third-person images (K, h, w, 3) uint8 taken every ``record_view_every`` ticks, or None.
    """

    time_s: np.ndarray
    q_command_rad: np.ndarray
    q_measured_rad: np.ndarray
    head_command_rad: np.ndarray
    head_measured_rad: np.ndarray
    ball_m: np.ndarray
    hand_m: np.ndarray
    hand_closed: np.ndarray
    ball_held: np.ndarray
    frame_time_s: np.ndarray | None = None
    frames_left: np.ndarray | None = None
    frames_right: np.ndarray | None = None
    view_time_s: np.ndarray | None = None
    view_frames: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.time_s)

    def tracking_error_rad(self) -> np.ndarray:
        """Measured minus commanded arm joints, (T, 4) radians."""
        return self.q_measured_rad - self.q_command_rad

    def save(self, path: str | Path) -> Path:
        """Write the recording to an ``.npz`` file (no pickles); returns the path.

        The file is written to a temporary name first and renamed, so a failed
        write never leaves a half-written file behind.
        """
        path = Path(path)
        if path.suffix != ".npz":
            raise SimulationError(f"recordings are saved as .npz, got {path.name!r}")
        arrays = {
            f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None
        }
        with atomic_write(path, "wb", error_cls=SimulationError) as fh:
            np.savez_compressed(fh, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimRecording:
        """Read a recording written by :meth:`save`."""
        path = Path(path)
        try:
            data = load_npz(path, SimulationError, "gpdmp recording", required=_ARRAYS)
        except OSError as err:
            raise SimulationError(f"cannot read recording {path}: {err}") from err
        return cls(**{k: data[k] for k in (*_ARRAYS, *_OPTIONAL) if k in data})

    def write_gif(
        self, path: str | Path, *, source: str = "view", fps: float | None = None
    ) -> Path:
        """Write an animated GIF of the recorded frames (imageio).

        Parameters
        ----------
        path
            Output ``.gif`` file.
        source
            ``"view"`` (third-person camera), ``"left"``, ``"right"`` or
            ``"stereo"`` (left and right side by side).
        fps
            Frames per second; default real time from the frame times.
        """
        if source == "view":
            frames, times = self.view_frames, self.view_time_s
        elif source in ("left", "right", "stereo"):
            times = self.frame_time_s
            if self.frames_left is None or self.frames_right is None:
                frames = None
            elif source == "stereo":
                frames = np.concatenate([self.frames_left, self.frames_right], axis=2)
            else:
                frames = self.frames_left if source == "left" else self.frames_right
        else:
            raise SimulationError(
                f"source must be 'view', 'left', 'right' or 'stereo', got {source!r}"
            )
        if frames is None or len(frames) == 0:
            raise SimulationError(
                f"no {source} frames were recorded (set record_view_every / record_frames_every)"
            )
        return write_gif(path, frames, fps=fps if fps is not None else _fps(times))


class Recorder:
    """Collects a simulated run tick by tick and hands it out as a :class:`SimRecording`.

    Parameters
    ----------
    frames_every, view_every
        Store the eye images / third-person renders every that many ticks (0: never).
    """

    def __init__(self, frames_every: int = 0, view_every: int = 0) -> None:
        self.frames_every = int(frames_every)
        self.view_every = int(view_every)
        self.clear()

    def clear(self) -> None:
        """Forget every row."""
        self._rows: dict[str, list[Any]] = {k: [] for k in _REC_KEYS}

    def record(
        self, robot: Any, tick: int, q_command: np.ndarray, head_command: np.ndarray
    ) -> None:
        """Append the row of ``robot`` (a simulator) at control tick ``tick``."""
        rec = self._rows
        t = robot.time_s
        rec["time_s"].append(t)
        rec["q_command_rad"].append(q_command.copy())
        rec["q_measured_rad"].append(robot.read_arm())
        rec["head_command_rad"].append(head_command.copy())
        rec["head_measured_rad"].append(robot.read_head())
        rec["ball_m"].append(robot.ball_position())
        rec["hand_m"].append(robot.hand_position())
        rec["hand_closed"].append(robot.hand_closed)
        rec["ball_held"].append(robot.ball_held)
        if self.frames_every and tick % self.frames_every == 0:
            left, right = robot.grab_images()
            rec["frame_time_s"].append(t)
            rec["frames_left"].append(left)
            rec["frames_right"].append(right)
        if self.view_every and tick % self.view_every == 0:
            rec["view_time_s"].append(t)
            rec["view_frames"].append(robot.render("view"))

    def recording(self, *, no_head: bool = False) -> SimRecording:
        """The rows so far; ``no_head``: the head columns are (T, 0)."""
        rec = self._rows
        kw: dict[str, Any] = {k: np.asarray(rec[k]) for k in _ARRAYS}
        if no_head:
            kw["head_command_rad"] = np.zeros((len(rec["time_s"]), 0))
            kw["head_measured_rad"] = np.zeros((len(rec["time_s"]), 0))
        for k in _OPTIONAL:
            kw[k] = np.asarray(rec[k]) if rec[k] else None
        return SimRecording(**kw)


def _fps(times: np.ndarray | None) -> float:
    if times is None or len(times) < 2:
        return 10.0
    return float(1.0 / np.median(np.diff(times)))


def write_gif(path: str | Path, frames: np.ndarray | list[np.ndarray], fps: float = 15.0) -> Path:
    """Write RGB frames (K, H, W, 3) uint8 as a looping animated GIF; returns the path."""
    import imageio.v3 as iio

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise SimulationError(f"GIF path must end in .gif, got {path.name!r}")
    arr = np.asarray(frames)
    if arr.ndim != 4 or arr.shape[-1] != 3 or arr.dtype != np.uint8 or len(arr) == 0:
        raise SimulationError(f"frames must be (K, H, W, 3) uint8, got {arr.shape} {arr.dtype}")
    if not (np.isfinite(fps) and fps > 0):
        raise SimulationError(f"fps must be positive, got {fps}")
    data = iio.imwrite("<bytes>", arr, extension=".gif", duration=1000.0 / fps, loop=0)
    return atomic_write_bytes(path, data, error_cls=SimulationError)
