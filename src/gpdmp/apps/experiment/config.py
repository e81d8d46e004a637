"""The HOAP-3 experiment's settings (:class:`ExperimentConfig`), the paper's figures
(:data:`PAPER`) and what a run produced (:class:`ExperimentResult`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from gpdmp.errors import ExperimentError

#: The paper's figures (Sec. IV) that the experiment reproduces.
PAPER: dict[str, Any] = {
    "demonstrations_total": 148,
    "demonstrations_kept": 140,
    "gp_mean_error_mm": 8.0,
    "stereo_error_mean_mm": 63.0,
    "control_rate_hz": 120.0,
    "n_basis": 25,
}


@dataclass(frozen=True)
class ExperimentConfig:
    """Settings of :func:`run_experiment` (SI units). :meth:`quick` and :meth:`full` are the presets.

    Attributes
    ----------
    seed
        Seeds the demonstrations, held-out targets, board poses and reach targets.
    quick
        The quick preset was used (recorded in the results).
    calibration_views
        Chessboard pairs rendered for the calibration.
    max_board_tilt_deg
        Largest board tilt (the paper: about 45 degrees).
    locate_every
        Locate the camera-seen endpoint of every n-th demonstration (1: all). The
        camera-trained skill learns from the located ones only.
    locate_max_updates
        Images the head servo may take per endpoint before giving up.
    n_static_targets
        Static held-out targets reached with each skill.
    moving_distance_m, moving_time_s
        How far and for how long the ball moves during the moving-target reach.
    vision_every_ticks
        The stereo vision runs every that many 120 Hz control ticks (4: 30 Hz,
        a camera's frame rate); the controller runs every tick.
    n_heldout
        Held-out targets of the evaluation.
    curve_orders, quick_evaluation
        Learning-curve orders and the evaluation's quick mode (coarse curve).
    gif_every_ticks
        Third-person frame every that many ticks in the GIF.
    marks_everywhere
        Draw the upright plate's 49 marks in every simulator, not only in the
        one that records the GIF (they cost software render time and do not
        change what the vision sees).
    """

    seed: int = 0
    quick: bool = False
    calibration_views: int = 14
    max_board_tilt_deg: float = 45.0
    locate_every: int = 1
    locate_max_updates: int = 14
    n_static_targets: int = 4
    moving_distance_m: float = 0.06
    moving_time_s: float = 0.6
    vision_every_ticks: int = 4
    n_heldout: int = 60
    curve_orders: tuple[str, ...] = ("grid", "random", "active")
    quick_evaluation: bool = False
    gif_every_ticks: int = 4
    marks_everywhere: bool = False

    def __post_init__(self) -> None:
        if int(self.seed) != self.seed or self.seed < 0:
            raise ExperimentError(f"seed must be a non-negative integer, got {self.seed!r}")
        for name in ("calibration_views", "locate_every", "locate_max_updates",
                     "n_static_targets", "vision_every_ticks", "gif_every_ticks"):  # fmt: skip
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ExperimentError(f"{name} must be a positive integer, got {v!r}")
        if self.calibration_views < 4:
            raise ExperimentError("calibration_views must be at least 4")
        if self.n_heldout < 1:
            raise ExperimentError(f"n_heldout must be at least 1, got {self.n_heldout}")
        if not (0.0 < self.max_board_tilt_deg <= 70.0):
            raise ExperimentError(
                f"max_board_tilt_deg must be in (0, 70], got {self.max_board_tilt_deg}"
            )
        if not (0.0 < self.moving_distance_m <= 0.15 and 0.1 <= self.moving_time_s <= 3.0):
            raise ExperimentError(
                "moving_distance_m must be in (0, 0.15] m and moving_time_s in [0.1, 3] s"
            )

    @classmethod
    def full(cls, seed: int = 0) -> ExperimentConfig:
        """The whole experiment: every endpoint located, 4 static targets, full evaluation."""
        return cls(seed=seed)

    @classmethod
    def quick_preset(cls, seed: int = 0) -> ExperimentConfig:
        """The same pipeline, smaller: 6 calibration views, every 3rd endpoint, 2 targets."""
        return cls(
            seed=seed,
            quick=True,
            calibration_views=6,
            locate_every=3,
            locate_max_updates=12,
            n_static_targets=2,
            n_heldout=12,
            curve_orders=("random",),
            quick_evaluation=True,
        )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["curve_orders"] = list(self.curve_orders)
        return d


@dataclass(frozen=True, eq=False)
class ExperimentResult:
    """What :func:`run_experiment` produced.

    Attributes
    ----------
    out_dir
        The output folder.
    results
        Everything in ``results.json`` (units in the key names).
    files
        Name -> path of every file written (database, calibration, skills,
        figures, GIF, results, report).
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

    def table_rows(self) -> list[tuple[str, str, str]]:
        """(quantity, paper, this run) rows of the comparison table."""
        from gpdmp.apps.experiment.report import paper_table_rows

        return paper_table_rows(self.results)
