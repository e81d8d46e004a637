"""The arm experiment's settings (:class:`ArmExperimentConfig`), its GP options and what a
run produced (:class:`ArmExperimentResult`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.errors import ExperimentError

#: The GP options of every skill of this experiment (the default for any arm but the HOAP-3).
GP_OPTIONS: dict[str, Any] = {"mean": "constant"}


@dataclass(frozen=True)
class ArmExperimentConfig:
    """Settings of :func:`run_arm_experiment` (SI units). :meth:`full` and :meth:`quick_preset`.

    Attributes
    ----------
    seed
        Seeds the teacher, the calibration, the held-out targets and the imperfect
        model (``seed + 1``).
    quick
        The quick preset was used (recorded in the results).
    calibration_views, hand_postures
        Chessboard views and hand postures (ball on the tool) of the calibration.
    accuracy_every
        Measure the calibrated pair's triangulation error at every n-th demonstrated
        endpoint (the ball alone, no hand).
    locate_every
        Locate the camera-seen endpoint of every n-th demonstration (1: all).
    locate_move_time_s
        Time the arm takes to move to each final posture before the pair looks.
    n_heldout
        Held-out targets of the evaluation.
    quick_evaluation, curve_orders
        The evaluation's quick mode and its learning-curve orders.
    plate_rows, plate_columns, n_plates
        The teacher's layout (:class:`gpdmp.teach.arm.ArmTeachingConfig`; 6 x 6 points on
        4 placements by default, the paper's kind of set; the quick preset 5 x 5 on 3).
        Every other teacher setting is the realistic default.
    n_static_targets
        Static held-out targets reached with the camera-trained skill.
    true_skill_targets
        How many of them are also reached with the endpoint-trained skill (None: all).
    moving_distance_m, moving_time_s
        How far and for how long the ball moves during the moving-target reach.
    lost_timeout_s
        How long the controller may lose the ball before it holds the arm
        (:attr:`gpdmp.reach.controller.ReachConfig.lost_timeout_s`). A fixed pair sees the ball
        past the arm, which can hide it for a moment as the hand closes in: 1 s
        (the controller's default, 0.5 s, suits cameras that follow the ball).
    vision_every_ticks
        The pair's images are processed every that many control ticks (4: 30 Hz).
    gif_every_ticks
        A third-person GIF frame every that many ticks.
    """

    seed: int = 0
    quick: bool = False
    calibration_views: int = 24
    hand_postures: int = 14
    accuracy_every: int = 1
    locate_every: int = 1
    locate_move_time_s: float = 0.5
    n_heldout: int = 60
    plate_rows: int = 6
    plate_columns: int = 6
    n_plates: int = 4
    quick_evaluation: bool = False
    curve_orders: tuple[str, ...] = ("grid", "random", "active")
    n_static_targets: int = 4
    true_skill_targets: int | None = None
    moving_distance_m: float = 0.06
    moving_time_s: float = 0.6
    lost_timeout_s: float = 1.0
    vision_every_ticks: int = 4
    gif_every_ticks: int = 4

    def __post_init__(self) -> None:
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, (int, np.integer))
            or self.seed < 0
        ):
            raise ExperimentError(f"seed must be a non-negative integer, got {self.seed!r}")
        for name in ("calibration_views", "hand_postures", "accuracy_every", "locate_every",
                     "n_heldout", "n_static_targets", "plate_rows", "plate_columns", "n_plates", "vision_every_ticks",
                     "gif_every_ticks"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ExperimentError(f"{name} must be a positive integer, got {v!r}")
        t = self.true_skill_targets
        if t is not None and (isinstance(t, bool) or not isinstance(t, (int, np.integer)) or t < 0):
            raise ExperimentError(f"true_skill_targets must be None or >= 0, got {t!r}")
        if self.calibration_views < 4:
            raise ExperimentError("calibration_views must be at least 4")
        if self.hand_postures < 4:
            raise ExperimentError("hand_postures must be at least 4")
        if not (0.1 <= self.lost_timeout_s <= 5.0):
            raise ExperimentError(
                f"lost_timeout_s must be in [0.1, 5] s, got {self.lost_timeout_s}"
            )
        if not (0.1 <= self.locate_move_time_s <= 5.0):
            raise ExperimentError(
                f"locate_move_time_s must be in [0.1, 5] s, got {self.locate_move_time_s}"
            )
        if not (0.0 < self.moving_distance_m <= 0.15 and 0.1 <= self.moving_time_s <= 3.0):
            raise ExperimentError(
                "moving_distance_m must be in (0, 0.15] m and moving_time_s in [0.1, 3] s"
            )

    @classmethod
    def full(cls, seed: int = 0) -> ArmExperimentConfig:
        """The whole experiment: every endpoint located, 60 held-out targets, 4 static reaches."""
        return cls(seed=seed)

    @classmethod
    def quick_preset(cls, seed: int = 0) -> ArmExperimentConfig:
        """The same pipeline, smaller: 83 demonstrations (5 x 5 on 3 placements, plus 8 beside),
        12 held-out targets, a coarse evaluation, 2 + 1 static reaches."""
        return cls(
            seed=seed,
            quick=True,
            calibration_views=12,
            hand_postures=10,
            accuracy_every=4,
            locate_move_time_s=0.4,
            n_heldout=12,
            plate_rows=5,
            plate_columns=5,
            n_plates=3,
            true_skill_targets=1,
            quick_evaluation=True,
            curve_orders=("random",),
            n_static_targets=2,
        )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["curve_orders"] = list(self.curve_orders)
        return d


@dataclass(frozen=True, eq=False)
class ArmExperimentResult:
    """What :func:`run_arm_experiment` produced.

    Attributes
    ----------
    out_dir
        The output folder.
    results
        Everything in ``results.json`` (units in the key names).
    files
        Name -> path of every file written.
    """

    out_dir: Path
    results: dict[str, Any]
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def results_path(self) -> Path:
        return self.out_dir / "results.json"

    @property
    def report_path(self) -> Path:
        return self.out_dir / "report.md"

    def table_rows(self) -> list[tuple[str, str]]:
        """(quantity, this run) rows of the summary table."""
        from gpdmp.apps.arm_experiment.report import arm_table_rows

        return arm_table_rows(self.results)
