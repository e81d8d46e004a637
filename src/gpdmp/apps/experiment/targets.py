"""The HOAP-3's reach targets and one reach with its head cameras in the loop.

Held-out targets are chosen inside both skills' workspaces, also where the biased
cameras see them; the first one also starts the moving target. Each reach puts the
upright plate behind its target, looks, searches, servos, reaches, grasps and returns.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gpdmp.apps.experiment.common import _known
from gpdmp.apps.experiment.config import ExperimentConfig
from gpdmp.errors import ExperimentError

#: Reach targets keep their centre this far inside both images once the head is on them:
#: the ball's image (about 20 px in radius at 25 cm) stays whole, so it is not lost.
_IMAGE_MARGIN_PX = 40.0


class _Extrapolating:
    """A skill that answers every target (the endpoint-trained skill under biased cameras).

    With the paper's imperfect cameras a target is seen about 5 cm away from
    where it is, often outside the workspace learned from the true endpoints;
    the controller would then refuse. To *measure* how far that skill misses
    (the error the paper removed), it is asked to extrapolate.
    """

    def __init__(self, skill: Any) -> None:
        self._skill = skill

    def query(self, target_m: Any) -> Any:
        return self._skill.query(target_m, extrapolate=True)


def _choose_targets(
    candidates_m: np.ndarray,
    n: int,
    skill_true: Any,
    skill_cam: Any,
    rig: Any,
    seed: int,
    moving_distance_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Held-out targets inside both workspaces, also where the biased cameras will see them."""
    from gpdmp.perception import measure_bias

    cand = np.asarray(candidates_m, dtype=float).reshape(-1, 3)
    seen = measure_bias(cand, rig, centred_px=3.0, margin_px=_IMAGE_MARGIN_PX).estimates_m
    ok = np.all(np.isfinite(seen), axis=1)
    ok &= np.asarray(skill_true.contains(cand), dtype=bool)
    ok[ok] &= np.asarray(skill_cam.contains(seen[ok]), dtype=bool)
    # where the biased cameras see it must be inside the endpoint-trained skill's workspace
    # too: that skill then reaches where the cameras say, and its error is the camera bias
    ok[ok] &= np.asarray(skill_true.contains(seen[ok]), dtype=bool)
    idx = np.flatnonzero(ok)
    if len(idx) < n:
        raise ExperimentError(
            f"only {len(idx)} of {len(cand)} held-out targets lie inside both workspaces "
            f"(also as the cameras see them); {n} are needed"
        )
    rng = np.random.default_rng(seed + 101)
    order = rng.permutation(idx)
    # the first target is also the start of the moving target: it needs a path that stays in
    for k, i in enumerate(order):
        end = _moving_end(cand[i], moving_distance_m, skill_true, skill_cam, rig)
        if end is not None:
            rest = np.delete(order, k)[: n - 1]
            if len(rest) < n - 1:
                break
            return np.concatenate([cand[i][None], cand[np.sort(rest)]]), end
    raise ExperimentError(
        f"no held-out target has a {moving_distance_m * 100:.0f} cm path inside the workspace"
    )


def _candidate_targets(evaluation: Any, skill_true: Any, demos: list[Any], seed: int) -> np.ndarray:
    """The evaluation's held-out targets, then more reachable, visible workspace points."""
    from gpdmp.robot.hoap3 import HOAP3
    from gpdmp.teach import hoap3 as teach

    held = np.asarray(evaluation.heldout_targets_m, dtype=float).reshape(-1, 3)
    extra = skill_true.workspace.sample(200, seed=np.random.default_rng(seed + 202))
    ends = np.array([d.endpoint for d in demos])
    d = np.min(np.linalg.norm(extra[:, None, :] - ends[None, :, :], axis=-1), axis=1)
    extra = extra[d >= 0.01]
    robot = HOAP3()
    reach = teach.reach_postures(robot, extra, tol_m=teach.TeachingConfig().reach_tolerance_m)
    head = teach.visible_head_posture(robot, extra, teach.TeachingConfig())
    ok = np.all(np.isfinite(reach), axis=1) & np.all(np.isfinite(head), axis=1)
    return np.concatenate([held, extra[ok]])


def _moving_end(
    p0: np.ndarray, distance_m: float, skill_true: Any, skill_cam: Any, rig: Any
) -> np.ndarray | None:
    """Where the ball moves to: ``distance_m`` from ``p0``, inside both workspaces."""
    from gpdmp.perception import measure_bias

    dirs = np.array([[0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0],
                     [0, 1, 1], [0, -1, 1], [0, 1, -1], [0, -1, -1]], dtype=float)  # fmt: skip
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ends = p0 + distance_m * dirs
    s = np.linspace(0.0, 1.0, 7)[1:]
    for e in ends:
        path = p0 + s[:, None] * (e - p0)
        seen = measure_bias(path, rig, centred_px=3.0, margin_px=_IMAGE_MARGIN_PX).estimates_m
        if (
            np.all(np.isfinite(seen))
            and np.all(skill_true.contains(path))
            and np.all(skill_cam.contains(seen))
        ):
            return e
    return None


def _reach(
    sim: Any,
    skill: Any,
    rig: Any,
    path: Any,
    cfg: ExperimentConfig,
    look_point_m: Any,
) -> tuple[Any, Any]:
    """One reach in the simulator with the stereo vision in the loop: look, reach, grasp, return.

    The head starts looking at ``look_point_m`` (the middle of the demonstrated
    area); the controller then searches for the ball and servos onto it.
    """
    from gpdmp.reach.controller import ReachConfig, ReachController, StereoEstimator

    sim.reset()
    _plate_behind(sim, path)
    sim.look_at(look_point_m, teleport=True)
    sim.set_ball_path(path.position)
    truth = lambda r: r.ball_position()  # noqa: E731
    estimator = StereoEstimator(rig, kinematics=sim.kinematics, truth=truth)
    config = ReachConfig(estimate_every_ticks=cfg.vision_every_ticks, max_time_s=15.0)
    controller = ReachController(sim, skill, estimator, config, truth=truth)
    outcome = controller.run()
    return outcome, controller.log


def _plate_behind(sim: Any, path: Any) -> float | None:
    """Put the upright plate at the nearest of the teacher's distances behind a target path.

    The targets of a reach are held-out points, not marks: the ball is held in
    front of the plate (its face at least the ball's radius behind every point
    of the path), so the hand never reaches through it; beyond the farthest
    placement there is no plate. Returns the distance used (None: parked).
    """
    if not sim.scene.plate_upright:
        return None
    from gpdmp.teach.hoap3 import TeachingConfig

    times = np.linspace(0.0, 15.0, 301)
    far = max(float(np.asarray(path.position(t), dtype=float)[0]) for t in times)
    behind = [d for d in sorted(TeachingConfig().plate_distances_m) if d >= far]
    distance = behind[0] if behind else None
    sim.set_plate(distance)
    return distance


def _behind_plate_mm(sim: Any, log: Any) -> float:
    """How deep the hand went behind the upright plate's face during a reach, mm (0: never)."""
    if not sim.scene.plate_upright or sim.plate_distance_m is None or not len(log):
        return 0.0
    hand = _known(log.hand_m)
    if not len(hand):
        return 0.0
    return float(sim.scene.depth_behind_plate_m(hand, sim.plate_distance_m).max()) * 1e3
