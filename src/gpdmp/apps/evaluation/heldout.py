"""Held-out targets: new demonstrations at random reachable, visible points of the workspace.

The targets are spread through the learned workspace, not on the demonstration
grid; each is demonstrated by a teacher (the HOAP-3's, :mod:`gpdmp.teach.hoap3`, or
an arm's, :mod:`gpdmp.teach.arm`), and its endpoint (the forward kinematics of
the recorded final angles, so always reachable) is what the hand must reach.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp.errors import RobotError, SkillError
from gpdmp.robot.hoap3 import HOAP3

__all__ = [
    "HeldoutDraw",
    "HeldoutSet",
    "HeldoutTeacher",
    "draw_heldout_targets",
    "hand_paths",
    "heldout_demonstrations",
    "select_heldout",
]

#: ``(n, seed, exclude_m) -> (held-out demonstrations, counts)``
HeldoutTeacher = Callable[[int, int, np.ndarray], tuple[Sequence[Any], dict[str, Any]]]
ProgressCallback = Callable[[str, int, int], None]


@dataclass(frozen=True, eq=False)
class HeldoutDraw:
    """Held-out targets drawn in the workspace, and how many candidates were rejected.

    Attributes
    ----------
    targets_m
        The kept targets (h, 3), metres: inside the workspace, at least
        ``min_distance_m`` from every training query, reachable, visible.
    n_candidates
        Points drawn uniformly inside the workspace.
    n_near_training
        Rejected: nearer than ``min_distance_m`` to a training query.
    n_unreachable
        Rejected: no posture within the joint ranges puts the hand there
        (:func:`gpdmp.teach.hoap3.reach_postures`), though inside the fitted envelope.
    n_not_visible
        Rejected: reachable, but no head posture lets both cameras see it.
    n_surplus
        Acceptable candidates beyond the ``n`` asked for (not used).
    """

    targets_m: np.ndarray
    n_candidates: int
    n_near_training: int
    n_unreachable: int
    n_not_visible: int
    n_surplus: int

    def to_dict(self) -> dict[str, Any]:
        """Counts, JSON-ready."""
        judged = self.n_candidates - self.n_near_training
        return {
            "candidates": self.n_candidates,
            "near_training": self.n_near_training,
            "unreachable": self.n_unreachable,
            "not_visible": self.n_not_visible,
            "kept": len(self.targets_m),
            "surplus": self.n_surplus,
            "unreachable_fraction": self.n_unreachable / judged if judged else None,
        }


def draw_heldout_targets(
    workspace: Any,
    n: int,
    *,
    seed: int | np.random.Generator = 0,
    exclude_m: Any | None = None,
    min_distance_m: float = 0.01,
    robot: HOAP3 | None = None,
    config: Any | None = None,
) -> HeldoutDraw:
    """``n`` random points of ``workspace`` that the arm can reach and the cameras can see.

    Candidates are drawn uniformly in the workspace (:meth:`Workspace.sample`);
    those nearer than ``min_distance_m`` to any of ``exclude_m`` (the training
    queries: "not on the demonstration grid"), those no posture within the joint
    ranges reaches (:func:`gpdmp.teach.hoap3.reach_postures`, the teacher's tolerance)
    and those the cameras cannot see (:func:`gpdmp.teach.hoap3.visible_head_posture`)
    are rejected and counted: the fitted envelope (ellipsoids and planes) is
    larger than the arm's reach near its edges.

    Raises
    ------
    SkillError
        Fewer than ``n`` acceptable points after 20 rounds of drawing.
    """
    from gpdmp.teach import hoap3 as teach

    robot = robot or HOAP3()
    config = config or teach.TeachingConfig()
    rng = np.random.default_rng(seed)
    ex = None if exclude_m is None else np.asarray(exclude_m, dtype=float).reshape(-1, 3)
    kept: list[np.ndarray] = []
    counts = {"cand": 0, "near": 0, "unreach": 0, "unseen": 0}
    have = 0
    for _ in range(20):
        if have >= n:
            break
        cand = workspace.sample(max(4 * (n - have), 16), seed=rng)
        counts["cand"] += len(cand)
        if ex is not None and len(ex):
            d = np.min(np.linalg.norm(cand[:, None, :] - ex[None, :, :], axis=-1), axis=1)
            counts["near"] += int(np.sum(d < min_distance_m))
            cand = cand[d >= min_distance_m]
        if not len(cand):
            continue
        reach = np.all(
            np.isfinite(teach.reach_postures(robot, cand, tol_m=config.reach_tolerance_m)), axis=1
        )
        seen = np.all(np.isfinite(teach.visible_head_posture(robot, cand, config)), axis=1)
        counts["unreach"] += int(np.sum(~reach))
        counts["unseen"] += int(np.sum(reach & ~seen))
        kept.append(cand[reach & seen])
        have += int(np.sum(reach & seen))
    pool = np.concatenate(kept) if kept else np.zeros((0, 3))
    if len(pool) < n:
        raise SkillError(
            f"found only {len(pool)} of {n} reachable, visible held-out targets in the workspace "
            f"({counts['unreach']} of {counts['cand']} candidates unreachable)"
        )
    return HeldoutDraw(
        pool[:n],
        counts["cand"],
        counts["near"],
        counts["unreach"],
        counts["unseen"],
        len(pool) - n,
    )


def heldout_demonstrations(
    workspace: Any,
    n: int,
    *,
    seed: int = 0,
    exclude_m: Any | None = None,
    min_distance_m: float = 0.01,
    robot: HOAP3 | None = None,
    config: Any | None = None,
    draw: HeldoutDraw | None = None,
) -> list[Any]:
    """New synthetic demonstrations at ``n`` random reachable, visible points of ``workspace``.

    The targets come from :func:`draw_heldout_targets` (or ``draw``); each is
    demonstrated by the teacher (:func:`gpdmp.teach.hoap3.demonstrate_many`, with its
    placement error and elbow-swivel law). A demonstration's ``endpoint`` (the
    forward kinematics of its recorded final angles, hence reachable) is the
    target the generated movement must reach. A target the teacher cannot
    demonstrate (its placement error pushed it out of reach) is dropped alone.
    """
    from gpdmp.teach import hoap3 as teach

    robot = robot or HOAP3()
    config = config or teach.TeachingConfig()
    if draw is None:
        draw = draw_heldout_targets(
            workspace,
            n,
            seed=seed,
            exclude_m=exclude_m,
            min_distance_m=min_distance_m,
            robot=robot,
            config=config,
        )
    targets = draw.targets_m
    streams = np.random.SeedSequence([int(seed), 7919]).spawn(len(targets))
    meta = [{"source": "evaluation held-out", "heldout_index": i} for i in range(len(targets))]

    def demonstrate(idx: np.ndarray) -> list[Any]:
        # a target whose placement error puts it out of reach fails its whole batch:
        # halve the batch until the failing targets are alone, and drop only those
        try:
            return teach.demonstrate_many(
                robot,
                targets[idx],
                [np.random.default_rng(streams[i]) for i in idx],  # fresh: same draws
                config,
                metadata=[meta[i] for i in idx],
            )
        except RobotError:
            if len(idx) == 1:
                return []
            half = len(idx) // 2
            return demonstrate(idx[:half]) + demonstrate(idx[half:])

    return demonstrate(np.arange(len(targets))) if len(targets) else []


def hand_paths(demos: Iterable[Any], kinematics: Any | None = None) -> list[np.ndarray]:
    """Hand trajectory (T_i, 3), metres, of each demonstration by forward kinematics."""
    kin = kinematics or HOAP3()
    return [np.asarray(kin.forward_kinematics(np.asarray(d.positions, dtype=float))) for d in demos]


# ----------------------------------------------------------------------------- evaluation's set
@dataclass(frozen=True, eq=False)
class HeldoutSet:
    """The held-out demonstrations of one evaluation, what is asked and where the hand must end.

    Attributes
    ----------
    queries_m
        What each method is asked (h, 3), metres: the endpoints, or the
        camera-seen endpoints.
    truths_m
        Where the hand must end (h, 3), metres: the true endpoints.
    info
        Where they came from (``"source"``) and, when drawn here, the counts of
        :class:`HeldoutDraw` (JSON-ready).
    generated
        Whether a teacher demonstrated them during this evaluation.
    """

    queries_m: np.ndarray
    truths_m: np.ndarray
    info: dict[str, Any]
    generated: bool = False

    def __len__(self) -> int:
        return len(self.queries_m)


def attr3(demo: Any, name: str) -> np.ndarray:
    """A demonstration's 3-vector ``name`` (``"endpoint"``, ``"camera_endpoint"``), metres."""
    v = getattr(demo, name, None)
    if v is None:
        ident = getattr(demo, "id", None)
        raise SkillError(
            f"demonstration {ident if ident is not None else '(unsaved)'} has no {name}"
            + ("; run the vision step first" if name == "camera_endpoint" else "")
        )
    return np.asarray(v, dtype=float).reshape(3)


def is_arm(kin: Any) -> bool:
    """Whether ``kin`` follows the arm protocol far enough for :mod:`gpdmp.teach.arm`."""
    return all(
        hasattr(kin, a)
        for a in (
            "n_joints",
            "joint_names",
            "joint_limits_rad",
            "initial_posture_rad",
            "forward_kinematics",
            "jacobian",
        )
    )


def _arm_teacher(options: Any) -> HeldoutTeacher | None:
    """The teacher of the held-out demonstrations: given, the arm's, or None (the HOAP-3's)."""
    kin = options.kinematics
    if options.heldout_teacher is not None or kin is None or isinstance(kin, HOAP3):
        return options.heldout_teacher
    if not is_arm(kin):
        raise SkillError(
            "held-out targets for an arm other than the HOAP-3 need "
            "heldout_teacher= (e.g. gpdmp.teach.arm.heldout_teacher(arm)), "
            "heldout= demonstrations, or n_heldout=0; "
            f"{type(kin).__name__} does not follow the arm protocol"
        )
    from gpdmp.teach.arm import heldout_teacher

    return heldout_teacher(kin)


def _hoap3_heldout(workspace: Any, n: int, train_m: np.ndarray, options: Any) -> tuple[list, dict]:
    """``n`` HOAP-3 held-out demonstrations >= 1 cm from every training query, and their counts.

    They are demonstrated by the default teacher (:class:`~gpdmp.teach.hoap3.TeachingConfig`),
    whatever ``options.teacher`` is.
    """
    kin = options.kinematics
    robot = kin if isinstance(kin, HOAP3) else None
    seed = options.seed
    draw = draw_heldout_targets(workspace, n, seed=seed, exclude_m=train_m, robot=robot)
    demos = heldout_demonstrations(workspace, n, seed=seed, robot=robot, draw=draw)
    info = {
        **draw.to_dict(),
        "demonstrated": len(demos),
        "source": "gpdmp.teach.hoap3 demonstrations at random reachable, visible "
        "workspace points, >= 1 cm from every training query",
    }
    return demos, info


def select_heldout(
    workspace: Any,
    train_m: np.ndarray,
    options: Any,
    report: ProgressCallback | None = None,
) -> HeldoutSet:
    """The held-out set of an evaluation (:class:`~gpdmp.apps.evaluation.EvaluationOptions`).

    ``options.heldout`` when given; otherwise, for endpoint queries, ``n_heldout``
    new demonstrations (default 60, quick 20) by ``heldout_teacher``, the arm's
    teacher, or the HOAP-3's teacher in ``workspace`` away from the training
    queries ``train_m`` (n, 3); none for camera queries (a held-out target needs
    a camera view).
    """
    demos = options.heldout
    info: dict[str, Any] = {"source": "given" if demos is not None else "none"}
    generated = False
    if demos is None:
        h = (20 if options.quick else 60) if options.n_heldout is None else int(options.n_heldout)
        demos = []
        if h > 0 and options.query == "endpoint":
            generated = True
            if report:
                report("held-out demonstrations", 0, 1)
            teacher = _arm_teacher(options)
            if teacher is not None:
                demos, info = teacher(h, int(options.seed), train_m)
            else:
                demos, info = _hoap3_heldout(workspace, h, train_m, options)
            if report:
                report("held-out demonstrations", 1, 1)
    demos = list(demos)
    if not demos:
        return HeldoutSet(np.zeros((0, 3)), np.zeros((0, 3)), info, generated)
    queries = np.stack([attr3(d, options.query) for d in demos])
    truths = np.stack([attr3(d, "endpoint") for d in demos])
    return HeldoutSet(queries, truths, info, generated)
