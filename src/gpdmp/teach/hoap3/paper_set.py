"""The paper's whole demonstration set, seeded (:func:`teach_paper_set`), and what it
holds (:class:`TeachingResult`)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpdmp.errors import RobotError
from gpdmp.learning.database import Demonstration
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.teach.hoap3.config import TeachingConfig
from gpdmp.teach.hoap3.demonstrate import demonstrate_many
from gpdmp.teach.hoap3.layout import (
    DroppedTarget,
    TargetLayout,
    TargetSelection,
    select_targets,
    target_layout,
)


@dataclass(frozen=True)
class TeachingResult:
    """The paper's demonstration set.

    Attributes
    ----------
    demonstrations
        One per kept target, in layout order.
    selection
        The layout and which targets were kept or dropped, and why.
    seed
        The seed everything was drawn from.
    config
        The parameters used.
    """

    demonstrations: tuple[Demonstration, ...]
    selection: TargetSelection
    seed: int
    config: TeachingConfig = field(default_factory=TeachingConfig)

    @property
    def layout(self) -> TargetLayout:
        return self.selection.layout

    @property
    def targets_m(self) -> np.ndarray:
        """(K, 3) intended targets of the demonstrations."""
        return self.layout.positions_m[self.selection.kept_index]

    @property
    def endpoints_m(self) -> np.ndarray:
        """(K, 3) endpoints (forward kinematics of the recorded final angles)."""
        return np.array([d.endpoint for d in self.demonstrations]).reshape(-1, 3)

    @property
    def dropped(self) -> tuple[DroppedTarget, ...]:
        return self.selection.dropped

    def summary(self) -> str:
        """One line: how many targets were kept and dropped, and why."""
        n = len(self.layout)
        counts = self.selection.counts()
        why = ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) or "none"
        return f"{len(self.demonstrations)} of {n} targets kept; dropped: {why}"


def placement_drift(layout: TargetLayout, seed: int, config: TeachingConfig) -> np.ndarray:
    """The teacher's swivel offset of each layout target (N,), radians: one draw per placement.

    Every plate placement (label ``"plate k"``) and the side points get one
    offset ``N(0, config.swivel_placement_drift_rad)``, drawn from their own
    stream of ``seed`` (the per-demonstration draws are unchanged by it); all
    zeros when the drift is 0.
    """
    n = len(layout)
    if config.swivel_placement_drift_rad == 0 or n == 0:
        return np.zeros(n)
    rng = np.random.default_rng([int(seed), 0x5D1F7])
    names = sorted(set(layout.labels))
    offset = dict(
        zip(names, rng.normal(0.0, config.swivel_placement_drift_rad, len(names)), strict=True)
    )
    return np.array([offset[label] for label in layout.labels], dtype=float)


def teach_paper_set(
    seed: int = 0,
    config: TeachingConfig | None = None,
    progress: bool | Callable[[int, int], None] = False,
    robot: HOAP3 | None = None,
    chunk: int = 148,
) -> TeachingResult:
    """Produce the paper's demonstration set (Sec. IV): 148 targets, the visible ones taught.

    Parameters
    ----------
    seed
        Seeds every draw; demonstration ``i`` uses its own stream, so results do
        not depend on ``chunk``.
    config
        The parameters (default :class:`TeachingConfig`).
    progress
        ``True`` shows a rich progress bar; a callable gets ``(done, total)``.
    robot
        The kinematic model (default :class:`HOAP3`).
    chunk
        How many demonstrations are computed together (vectorized).

    Returns
    -------
    TeachingResult
        The demonstrations (metadata: ``label``, ``plate_distance_m``,
        ``target_index``, ``seed`` and the draws) and the selection.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise RobotError(f"seed must be an integer, got {seed!r}")
    if chunk < 1:
        raise RobotError(f"chunk must be >= 1, got {chunk}")
    config = config or TeachingConfig()
    robot = robot or HOAP3()
    layout = target_layout(config, robot)
    selection = select_targets(layout, robot, config)
    kept = selection.kept_index
    streams = np.random.SeedSequence(int(seed)).spawn(len(layout))
    drift = placement_drift(layout, int(seed), config)
    demos: list[Demonstration] = []
    with _progress_callback(progress, len(kept)) as callback:
        for lo in range(0, len(kept), chunk):
            idx = kept[lo : lo + chunk]
            rngs = [np.random.default_rng(streams[i]) for i in idx]
            done = len(demos)

            def step(frac: float, done: int = done, size: int = len(idx)) -> None:
                if callback is not None:
                    callback(done + round(frac * size), len(kept))

            demos += demonstrate_many(
                robot,
                layout.positions_m[idx],
                rngs,
                config,
                metadata=[_target_metadata(layout, int(i), int(seed)) for i in idx],
                progress=step,
                swivel_offset_rad=drift[idx],
                plate_x_m=layout.plate_distance_m[idx],
            )
    return TeachingResult(tuple(demos), selection, int(seed), config)


def _target_metadata(layout: TargetLayout, i: int, seed: int) -> dict[str, Any]:
    """What a demonstration records about its layout target: label, plate, index, seed."""
    d = layout.plate_distance_m[i]
    return {
        "label": layout.labels[i],
        "plate_distance_m": None if np.isnan(d) else float(d),
        "target_index": i,
        "seed": seed,
    }


@contextlib.contextmanager
def _progress_callback(
    progress: bool | Callable[[int, int], None], total: int
) -> Iterator[Callable[[int, int], None] | None]:
    """``(done, total)`` progress: a rich bar (``True``), the caller's callable, or none."""
    if progress is True:
        from rich.progress import Progress

        bar = Progress(transient=False)
        task = bar.add_task("teaching", total=total)
        bar.start()
        try:
            yield lambda done, _total: bar.update(task, completed=done)
        finally:
            bar.stop()
    else:
        yield progress if callable(progress) else None
