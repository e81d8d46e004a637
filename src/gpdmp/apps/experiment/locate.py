"""Locating the HOAP-3's demonstrated endpoints with its head cameras (the paper's Fig. 7).

The ball sits in the hand at each demonstration's final posture; the head is aimed
where the arm's forward kinematics put it, servoed onto it and the ball triangulated.
Also the upright plate's placements: where the teacher had it for a demonstration,
and how deep a demonstrated hand path went behind its face.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from gpdmp.apps.experiment.config import ExperimentConfig
from gpdmp.errors import GpdmpError

#: Where the ball is parked when no one holds it (m, out of every camera's view).
_FAR_AWAY_M = (2.0, 2.0, -2.0)

#: Where a person puts the ball on the outside of the hand when the palm hides it between
#: the jaws: in the hand frame (forearm along +y, the jaws closing along z), metres. The
#: palm is 4 cm wide (x), the jaws 2 cm past the hand point (y) and 2.55 cm out (z).
_OUTER_SIDE_OFFSETS_M = (
    (0.0405, 0.0, 0.0),
    (-0.0405, 0.0, 0.0),
    (0.0, 0.0405, 0.0),
    (0.0, 0.0, 0.045),
    (0.0, 0.0, -0.045),
)


def _through_plate_mm(demos: list[Any]) -> np.ndarray:
    """How deep each demonstration's hand went behind its plate's face, mm (0: never)."""
    from gpdmp.robot.hoap3 import HOAP3
    from gpdmp.sim import SceneConfig

    scene, kin = SceneConfig.paper(), HOAP3()
    out = []
    for d in demos:
        dist = (d.metadata or {}).get("plate_distance_m")
        if dist is None or not math.isfinite(float(dist)):
            out.append(0.0)
            continue
        hand = kin.forward_kinematics(np.asarray(d.positions, dtype=float))
        out.append(float(scene.depth_behind_plate_m(hand, float(dist)).max()) * 1e3)
    return np.asarray(out)


def _plate_for(sim: Any, demo: Any) -> None:
    """Put the upright plate where the teacher had it for this demonstration (none: parked)."""
    if not sim.scene.plate_upright:
        return
    d = (demo.metadata or {}).get("plate_distance_m")
    sim.set_plate(float(d) if d is not None and math.isfinite(float(d)) else None)


def _locate_endpoints(
    sim: Any, demos: list[Any], rig: Any, cfg: ExperimentConfig, update: Callable[..., None]
) -> tuple[dict[int, np.ndarray | None], dict[int, dict[str, Any]]]:
    """Fig. 7: the ball in the hand at each final posture, located by the cameras.

    The ball sits between the jaws (the paper's way). The arm's forward
    kinematics say where it must be, so the head is put where its model of the
    cameras shows that point (:func:`gpdmp.perception.active.aim_head`) and servos
    from there (eqs. 12-13). Close to the eyes, where centring the ball in the
    right camera pushes it out of the left image, the head looks at it between
    the eyes instead. Where the palm or the forearm hides the ball between the
    jaws, the person puts it on the outside of the hand facing the head (one of
    :data:`_OUTER_SIDE_OFFSETS_M`), and the camera-seen endpoint is the seen ball
    minus that known place in the hand (the hand frame from the arm's model).

    Returns
    -------
    seen
        Demonstration id -> camera-seen endpoint (m; None: not seen), for every
        ``cfg.locate_every``-th demonstration.
    info
        Demonstration id -> how it was located: ``centred``, ``how``, ``updates``,
        ``error_px``, ``ball_m``, ``hand_m``.
    """
    seen: dict[int, np.ndarray | None] = {}
    info: dict[int, dict[str, Any]] = {}
    chosen = demos[:: cfg.locate_every]
    for k, d in enumerate(chosen):
        seen[int(d.id)], info[int(d.id)] = _locate_one(sim, d, rig, cfg)
        update(k + 1, len(chosen))
    sim.set_ball(_FAR_AWAY_M)
    sim.reset()
    return seen, info


def _locate_one(
    sim: Any, demo: Any, rig: Any, cfg: ExperimentConfig
) -> tuple[np.ndarray | None, dict[str, Any]]:
    """One demonstration's camera-seen endpoint: between the jaws, else on the hand's outer side."""
    q = np.asarray(demo.positions[-1], dtype=float)
    sim.set_arm_joints(q)
    _plate_for(sim, demo)
    frame = sim.kinematics.hand_frame(q)
    hand, rot = frame[:3, 3], frame[:3, :3]
    eyes = 0.5 * (sim.camera_pose("left")[:3, 3] + sim.camera_pose("right")[:3, 3])
    to_eyes = (eyes - hand) / np.linalg.norm(eyes - hand)
    outer = sorted(
        (np.asarray(o, dtype=float) for o in _OUTER_SIDE_OFFSETS_M),
        key=lambda o: -float((rot @ o) @ to_eyes) / float(np.linalg.norm(o)),
    )
    pos: np.ndarray | None = None
    centred, how, res, ball_m = False, "not seen", None, hand
    for attempt, offset in enumerate([np.zeros(3), *outer[:2]]):
        sim.place_ball_in_hand(offset)
        ball_m = sim.ball_position()
        pos, centred, how, res = _look_and_locate(sim, rig, hand + rot @ offset, cfg)
        if pos is not None:
            if attempt > 0:
                how += ", ball on the hand's outer side"
                pos = np.asarray(pos, dtype=float) - rot @ offset
            break
    assert res is not None
    info = {
        "centred": centred,
        "how": how if pos is not None else "not seen",
        "updates": int(res.n_updates),
        "error_px": res.error_px,
        "ball_m": ball_m,
        "hand_m": hand,
    }
    return (None if pos is None else np.asarray(pos, dtype=float)), info


def _look_and_locate(
    sim: Any, rig: Any, expected_m: np.ndarray, cfg: ExperimentConfig
) -> tuple[np.ndarray | None, bool, str, Any]:
    """Aim the head at where the ball should be, servo and triangulate: (position, centred,
    how, the tracking result)."""
    from gpdmp.perception import track_and_locate
    from gpdmp.perception.active import aim_head

    head0 = aim_head(rig, expected_m)
    if head0 is not None:
        sim.set_head_joints(head0)
    else:
        with contextlib.suppress(GpdmpError):  # a point the head cannot face
            sim.look_at(expected_m, teleport=True)
    res = track_and_locate(sim, rig, max_updates=cfg.locate_max_updates)
    pos = res.position_m
    centred = pos is not None and res.centred
    how = "centred in the right camera" if centred else "head at the end of its range"
    if pos is None and res.last is not None and res.last.position_m is not None:
        # seen by both cameras but not centred (head at the end of its range)
        pos = res.last.position_m
        how = "head at the end of its range"
    if pos is None:
        pos = _between_the_eyes(sim, rig, expected_m)
        if pos is not None:
            how = "between the eyes"
    return pos, centred, how, res


def _between_the_eyes(sim: Any, rig: Any, expected_m: np.ndarray) -> np.ndarray | None:
    """Close to the eyes, centring the ball in the right camera pushes it out of the left
    image: look at the hand between the eyes instead and triangulate (None: not seen)."""
    from gpdmp.perception import observe

    with contextlib.suppress(GpdmpError):
        sim.look_at(expected_m, teleport=False)
        for _ in range(3):
            for _ in range(6):
                sim.wait_tick()
            left, right = sim.grab_images()
            sighting = observe(left, right, sim.read_head(), rig)
            if sighting.position_m is not None:
                return sighting.position_m
    return None
