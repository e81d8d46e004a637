"""Following the ball with the head: :func:`track_and_locate` (eqs. 12-13) and its settings."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from gpdmp.errors import VisionError
from gpdmp.perception.camera import StereoRig
from gpdmp.perception.detection import BallColor
from gpdmp.perception.servo import HeadServo, ServoGains
from gpdmp.perception.stereo import Sighting, observe
from gpdmp.robot.hoap3 import Robot


@dataclass(frozen=True, eq=False)
class TrackResult:
    """Outcome of :func:`track_and_locate`.

    Attributes
    ----------
    position_m
        The ball in the base frame (3,), metres, averaged over the centred
        frames; ``None`` if it was not located.
    head_q
        Head angles at the end, radians.
    error_px
        Last distance of the ball from the right image's centre (``None`` if not seen).
    n_updates
        Images processed.
    last
        The last :class:`Sighting`.
    centred
        Whether the ball was centred (within the tolerance) in the right
        image; ``False`` when it was taken where it is because the head rests
        at the end of its range (or when it was not located).
    """

    position_m: np.ndarray | None
    head_q: np.ndarray
    error_px: float | None
    n_updates: int
    last: Sighting | None
    centred: bool = False


@dataclass(frozen=True)
class TrackSettings:
    """How :func:`track_and_locate` servos and when it takes the ball (each also a keyword of it).

    Attributes
    ----------
    gains
        The head servo's gains (default :class:`ServoGains`).
    search
        The search pattern's head angles when the ball is not seen (default
        :func:`search_pattern`).
    tolerance_px
        The ball counts as centred within this distance of the right image's centre, pixels.
    max_updates
        Give up (``position_m = None``) after this many images.
    ticks_per_update
        Control ticks between two images.
    n_average
        Centred (or settled-at-the-limit) images in a row whose positions are averaged.
    settle_rad
        The head counts as settled at its limit when no measured angle moved
        by more than this since the previous image, radians.
    """

    gains: ServoGains | None = None
    search: Any = None
    tolerance_px: float = 1.5
    max_updates: int = 120
    ticks_per_update: int = 4
    n_average: int = 3
    settle_rad: float = 1e-3

    def __post_init__(self) -> None:
        if self.n_average < 1 or self.max_updates < 1 or self.ticks_per_update < 1:
            raise VisionError("n_average, max_updates and ticks_per_update must be at least 1")
        if not (math.isfinite(self.settle_rad) and self.settle_rad > 0):
            raise VisionError(f"settle_rad must be a positive angle, got {self.settle_rad}")


_TRACK_NAMES = tuple(f.name for f in fields(TrackSettings))


def track_and_locate(
    robot: Robot,
    rig: StereoRig,
    color: BallColor | None = None,
    *,
    settings: TrackSettings | None = None,
    **keywords: Any,
) -> TrackResult:
    """Servo the head onto the ball (eqs. 12-13, searching if needed) and triangulate it.

    Each update grabs both images, reads the head, locates the ball
    (:func:`observe`), commands the head (:class:`HeadServo` on the right
    camera) and lets ``ticks_per_update`` control ticks pass. Once the ball has
    been within ``tolerance_px`` of the right image's centre for ``n_average``
    updates in a row, their triangulated positions are averaged. A ball that
    cannot be centred because the head is at the end of its range is taken
    where it is (``centred=False`` in the result), once the head has settled
    there: eqs. 12-13 push against a limit and the measured head moved by at
    most ``settle_rad`` since the previous image, for ``n_average`` images in
    a row.

    Parameters
    ----------
    robot
        Any :class:`~gpdmp.robot.hoap3.Robot` with cameras (``grab_images``).
    rig
        What the robot believes about its cameras.
    color
        The ball's colour.
    settings
        Servoing and averaging (:class:`TrackSettings`; default ``TrackSettings()``).
    **keywords
        Fields of :class:`TrackSettings` (``gains``, ``search``, ``tolerance_px``,
        ``max_updates``, ``ticks_per_update``, ``n_average``, ``settle_rad``),
        overriding ``settings``; any other keyword goes to :func:`observe`.
    """
    track = {k: keywords.pop(k) for k in _TRACK_NAMES if k in keywords}
    cfg = replace(settings or TrackSettings(), **track)
    servo = HeadServo(
        rig.right,
        robot.kinematics.head_limits,
        cfg.gains,
        cfg.search,
        tolerance_px=cfg.tolerance_px,
    )
    tracker = _Tracker(cfg, servo)
    head = np.asarray(robot.read_head(), dtype=float)
    for k in range(1, cfg.max_updates + 1):
        left, right = robot.grab_images()
        head = np.asarray(robot.read_head(), dtype=float)
        sighting = observe(left, right, head, rig, color, **keywords)
        command = servo.update(head, sighting.right)
        pos = tracker.update(head, sighting)
        if pos is not None:
            return TrackResult(pos, head, servo.error_px, k, sighting, tracker.found_centred)
        robot.command_head(command)
        for _ in range(cfg.ticks_per_update):
            robot.wait_tick()
    return TrackResult(None, head, servo.error_px, cfg.max_updates, tracker.last, False)


class _Tracker:
    """The averaging of :func:`track_and_locate`: the positions of the last centred
    (or settled-at-the-limit) images in a row."""

    def __init__(self, cfg: TrackSettings, servo: HeadServo) -> None:
        self.cfg, self.servo = cfg, servo
        self.found: list[np.ndarray] = []
        self.found_centred = True
        self.last: Sighting | None = None
        self.previous: np.ndarray | None = None

    def update(self, head: np.ndarray, sighting: Sighting) -> np.ndarray | None:
        """Take one image's sighting (after the servo's update); the averaged position when done."""
        self.last = sighting
        # the ball cannot be centred beyond the head's range: take it where it is
        # once eqs. 12-13 push against a limit and the measured head has stopped
        # moving (compared with the last reading, not with the command: the
        # measured head sags under gravity and the command jitters with the
        # detection's sub-pixel noise)
        at_limit = (
            self.servo.at_limit
            and self.previous is not None
            and float(np.max(np.abs(head - self.previous))) <= self.cfg.settle_rad
        )
        self.previous = head
        centred = self.servo.centred
        if (centred or at_limit) and sighting.position_m is not None:
            self.found.append(sighting.position_m)
            self.found_centred = self.found_centred and centred
            if len(self.found) >= self.cfg.n_average:
                return np.mean(self.found, axis=0)
        else:
            self.found.clear()
            self.found_centred = True
        return None
