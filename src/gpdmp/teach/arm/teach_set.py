"""The arm teacher's whole set, seeded (:func:`teach_arm_set`), and new demonstrations
by the same teacher at held-out targets (:func:`heldout_arm_demonstrations`,
:func:`heldout_teacher`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpdmp.errors import RobotError
from gpdmp.learning.database import Demonstration
from gpdmp.teach.arm.config import ArmTeachingConfig
from gpdmp.teach.arm.demonstrate import demonstrate_arm
from gpdmp.teach.arm.layout import PlateFrame, arm_target_layout
from gpdmp.teach.arm.postures import reach_with_margin, sample_workspace
from gpdmp.teach.hoap3 import (
    TargetLayout,
    TargetSelection,
    TeachingResult,
)


@dataclass(frozen=True)
class ArmTeachingResult(TeachingResult):
    """The demonstration set of :func:`teach_arm_set` (a :class:`gpdmp.teach.hoap3.TeachingResult`).

    Attributes (beyond those of :class:`~gpdmp.teach.hoap3.TeachingResult`)
    ------------------------------------------------------------------
    plate
        Where the plate was placed (:class:`PlateFrame`).
    arm_name
        The arm's name.
    failed
        Kept layout targets whose movement could not be demonstrated: (index, reason).
    """

    plate: PlateFrame | None = None
    arm_name: str = ""
    failed: tuple[tuple[int, str], ...] = field(default_factory=tuple)

    @property
    def final_quat_wxyz(self) -> np.ndarray:
        """(K, 4) the final hand orientation of each demonstration (w, x, y, z), base frame.

        Recorded by top-grasp teaching (``grasp="top"``); NaN rows for
        demonstrations without it.
        """
        return np.array(
            [d.metadata.get("final_quat_wxyz", [np.nan] * 4) for d in self.demonstrations],
            dtype=float,
        ).reshape(-1, 4)

    @property
    def grasp_yaw_rad(self) -> np.ndarray:
        """(K,) the final yaw of each demonstration's top grasp (rad, [-pi, pi)), NaN without."""
        return np.array(
            [d.metadata.get("final_yaw_rad", np.nan) for d in self.demonstrations], dtype=float
        )

    def summary(self) -> str:
        base = super().summary()
        extra = f"; {len(self.failed)} failed while guiding" if self.failed else ""
        return f"{self.arm_name}: {base}{extra}"


def _habits(seed: int, labels: Sequence[str], n: int, std: float) -> dict[str, np.ndarray]:
    """One habit offset (n,) per plate placement (and one for the side points), seeded."""
    names = sorted(set(labels))
    streams = np.random.SeedSequence([int(seed), 31337]).spawn(len(names))
    return {
        name: np.random.default_rng(s).normal(0.0, std, n)
        for name, s in zip(names, streams, strict=True)
    }


def teach_arm_set(
    arm: Any,
    config: ArmTeachingConfig | None = None,
    seed: int = 0,
    *,
    layout: tuple[TargetSelection, PlateFrame] | None = None,
) -> ArmTeachingResult:
    """The paper's kind of demonstration set for ``arm``: the layout, then one movement per target.

    Parameters
    ----------
    arm
        Any arm of the protocol (see the module docstring).
    config
        The layout and the teacher (default :class:`ArmTeachingConfig`).
    seed
        Seeds every draw; target ``i`` of the layout has its own stream.
    layout
        A layout from :func:`arm_target_layout` for this arm and ``config``
        to reuse (it does not depend on the seed; computing it takes most of
        the time).

    Returns
    -------
    ArmTeachingResult
        The demonstrations (joint names = the arm's, ``config.rate_hz``,
        endpoint = forward kinematics of the final recorded posture; metadata:
        ``target_m``, ``label``, ``plate_distance_m``, ``target_index``,
        ``seed``, the draws and ``teacher`` = the settings), the selection
        (dropped targets with their reasons) and the plate's placement.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise RobotError(f"seed must be an integer, got {seed!r}")
    config = config or ArmTeachingConfig()
    selection, frame = arm_target_layout(arm, config) if layout is None else layout
    targets = selection.layout
    kept = selection.kept_index
    streams = np.random.SeedSequence(int(seed)).spawn(len(targets))
    n = int(arm.n_joints)
    habits = _habits(int(seed), targets.labels, n, config.plate_habit_rad)
    settings = config.to_dict()
    meta = [_target_metadata(targets, int(i), int(seed), settings) for i in kept]
    demos, reasons = demonstrate_arm(
        arm,
        targets.positions_m[kept],
        [np.random.default_rng(streams[i]) for i in kept],
        config,
        habit_rad=np.array([habits[targets.labels[i]] for i in kept]).reshape(-1, n),
        metadata=meta,
    )
    failed = tuple((int(kept[j]), r) for j, r in enumerate(reasons) if r is not None)
    good = tuple(d for d in demos if d is not None)
    if failed:
        selection = _without(selection, failed)
    return ArmTeachingResult(
        good,
        selection,
        int(seed),
        config,
        frame,
        str(getattr(arm, "name", "")),
        failed,  # type: ignore[arg-type]
    )


def _target_metadata(
    layout: TargetLayout, i: int, seed: int, settings: dict[str, Any]
) -> dict[str, Any]:
    """What a demonstration records about its layout target and its teacher."""
    d = layout.plate_distance_m[i]
    return {
        "label": layout.labels[i],
        "plate_distance_m": None if np.isnan(d) else float(d),
        "target_index": i,
        "seed": seed,
        "teacher": settings,
    }


def _without(selection: TargetSelection, failed: tuple[tuple[int, str], ...]) -> TargetSelection:
    """The selection with the targets that could not be demonstrated dropped, with why."""
    keep = selection.kept.copy()
    rs = list(selection.reasons)
    for i, r in failed:
        keep[i] = False
        rs[i] = r
    return TargetSelection(
        selection.layout, keep, tuple(rs), selection.head_rad, selection.posture_rad
    )


def heldout_arm_demonstrations(
    arm: Any,
    result: ArmTeachingResult,
    n: int,
    *,
    seed: int = 1,
    exclude_m: Any | None = None,
    min_distance_m: float = 0.01,
) -> tuple[list[Demonstration], dict[str, Any]]:
    """New demonstrations at ``n`` random points of the layout's region, by the same teacher.

    Candidates are drawn uniformly in the box the plate placements span (the
    grid's extent sideways and in height, the placements' depth), in the
    plate's frame; those within ``min_distance_m`` of ``exclude_m`` (the
    training queries) or not reachable with margin are rejected and counted.
    The kept targets are demonstrated by :func:`demonstrate_arm` with
    ``result.config`` and streams of ``seed`` (use a seed different from the
    teaching seed), with one fresh habit draw for the whole held-out session.

    Returns
    -------
    (demonstrations, counts) -- counts: ``candidates``, ``near_training``,
    ``unreachable``, ``kept``, ``demonstrated``, ``source``.

    Raises
    ------
    RobotError
        Fewer than ``n`` acceptable targets after 20 rounds.
    """
    config = result.config
    if not isinstance(config, ArmTeachingConfig) or result.plate is None:
        raise RobotError("held-out targets need a teach_arm_set result (its plate and config)")
    targets, counts = _heldout_targets(
        arm, result.plate, config, n, seed, exclude_m, min_distance_m
    )
    streams = np.random.SeedSequence([int(seed), 7919]).spawn(len(targets))
    habit = np.random.default_rng([int(seed), 31337]).normal(
        0.0, config.plate_habit_rad, int(arm.n_joints)
    )
    demos, _ = demonstrate_arm(
        arm,
        targets,
        [np.random.default_rng(s) for s in streams],
        config,
        habit_rad=habit[None, :],
        metadata=[{"source": "evaluation held-out", "heldout_index": i} for i in range(n)],
    )
    good = [d for d in demos if d is not None]
    info = {
        **counts,
        "kept": len(targets),
        "demonstrated": len(good),
        "source": "gpdmp.teach.arm demonstrations at random points of the layout region "
        "reachable with margin, >= 1 cm from every training query",
    }
    return good, info


def _heldout_targets(
    arm: Any,
    frame: PlateFrame,
    config: ArmTeachingConfig,
    n: int,
    seed: int,
    exclude_m: Any | None,
    min_distance_m: float,
) -> tuple[np.ndarray, dict[str, int]]:
    """``n`` random targets (n, 3) m in the box the plate placements span, reachable with
    margin and ``min_distance_m`` from ``exclude_m``; the candidates counted by fate."""
    half_w = 0.5 * (config.plate_columns - 1) * config.grid_spacing_m
    half_h = 0.5 * (config.plate_rows - 1) * config.grid_spacing_m
    d_lo, d_hi = min(frame.distances_m), max(frame.distances_m)
    height = float(frame.center_m[2])
    rng = np.random.default_rng([int(seed), 4242])
    ex = None if exclude_m is None else np.asarray(exclude_m, dtype=float).reshape(-1, 3)
    counts = {"candidates": 0, "near_training": 0, "unreachable": 0}
    pool: list[np.ndarray] = []
    have = 0
    cloud = sample_workspace(arm, config.workspace_samples, config.workspace_seed)
    for _ in range(20):
        if have >= n:
            break
        m = max(2 * (n - have), 16)
        u = rng.uniform(0.0, 1.0, (m, 3))
        cand = (
            (d_lo + (d_hi - d_lo) * u[:, :1]) * frame.normal
            + ((2 * u[:, 1:2] - 1) * half_w) * frame.lateral
            + (height + (2 * u[:, 2:3] - 1) * half_h) * np.array([0.0, 0.0, 1.0])
        )
        counts["candidates"] += m
        if ex is not None and len(ex):
            d = np.min(np.linalg.norm(cand[:, None, :] - ex[None, :, :], axis=-1), axis=1)
            counts["near_training"] += int(np.sum(d < min_distance_m))
            cand = cand[d >= min_distance_m]
        _, margin = reach_with_margin(arm, cand, config, cloud=cloud)
        counts["unreachable"] += int(np.sum(~margin))
        pool.append(cand[margin])
        have += int(np.sum(margin))
    targets = np.concatenate(pool)[:n] if pool else np.zeros((0, 3))
    if len(targets) < n:
        raise RobotError(
            f"found only {len(targets)} of {n} reachable held-out targets in the layout region"
        )
    return targets, counts


def heldout_teacher(
    arm: Any,
    config: ArmTeachingConfig | None = None,
    *,
    result: ArmTeachingResult | None = None,
) -> Any:
    """A held-out teacher for :func:`gpdmp.apps.evaluation.evaluate_skill` (``heldout_teacher=``).

    Returns a callable ``(n, seed, exclude_m) -> (demonstrations, counts)``
    that demonstrates ``n`` random targets of ``arm``'s layout region
    (:func:`heldout_arm_demonstrations`). ``result`` (a :func:`teach_arm_set`
    result) gives the layout and the teacher; without it the layout is
    computed once from ``config`` (default :class:`ArmTeachingConfig`) on the
    first call.
    """
    cache: dict[str, ArmTeachingResult] = {}
    if result is not None:
        cache["result"] = result

    def teach(n: int, seed: int, exclude_m: Any) -> tuple[list[Demonstration], dict[str, Any]]:
        if "result" not in cache:
            cfg = config or ArmTeachingConfig()
            selection, frame = arm_target_layout(arm, cfg)
            cache["result"] = ArmTeachingResult(
                (),
                selection,
                0,
                cfg,
                frame,
                str(getattr(arm, "name", "")),  # type: ignore[arg-type]
            )
        return heldout_arm_demonstrations(
            arm, cache["result"], int(n), seed=int(seed), exclude_m=exclude_m
        )

    return teach
