"""``gpdmp experiment``: the paper's experiment reproduced in simulation."""

from __future__ import annotations

from typing import Any

import click

from gpdmp.apps.cli.errors import UserError
from gpdmp.apps.cli.files import _check_output_folder, _created_folder
from gpdmp.apps.cli.options import (
    _calibration_option,
    _flag_option,
    _out_option,
    _quiet_option,
    _robot_options,
    _seed_option,
)
from gpdmp.apps.cli.progress import _progress_wanted
from gpdmp.apps.cli.robots import _is_hoap3, _load_robot


def _seed_value(seed: str) -> int:
    """``--seed`` as an integer >= 0 (the option is text, so that its error says so)."""
    try:
        seed_value = int(seed)
    except ValueError:
        raise UserError(f"--seed must be an integer >= 0, got {seed!r}") from None
    if seed_value < 0:
        raise UserError(f"--seed must be an integer >= 0, got {seed_value}")
    return seed_value


def _print_table(title: str, columns: list[tuple[str, str]], rows: Any, result: Any) -> None:
    """The result table (rich, at least 100 columns wide) and the files written."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    for name, justify in columns:
        table.add_column(name, justify=justify)  # type: ignore[arg-type]
    for row in rows:
        table.add_row(*row)
    console = Console(width=max(100, Console().width))
    console.print(table)
    console.print(
        f"wall time {result.results['total_wall_time_s']:.1f} s; "
        f"wrote {result.results_path} and {result.report_path}"
    )


def _arm_experiment(arm: Any, out_dir: str, quick: bool, seed: str, no_progress: bool) -> None:
    """``gpdmp experiment --robot ARM`` for an arm other than the HOAP-3."""
    seed_value = _seed_value(seed)
    from gpdmp.apps.arm_experiment import arm_table_rows, run_arm_experiment

    out = _check_output_folder(out_dir, "--out")
    with _created_folder(out, create=False):
        result = run_arm_experiment(
            arm, out_dir, quick=quick, seed=seed_value, progress=not no_progress
        )
    _print_table(
        f"gpdmp experiment, {arm.name} ({'quick' if quick else 'full'}, seed {seed_value})",
        [("quantity", "left"), (f"gpdmp ({arm.name})", "right")],
        arm_table_rows(result.results),
        result,
    )


@click.command(name="experiment")
@_out_option(
    "out_dir",
    "Output folder: database, calibration, skills, figures, GIF, results.json, report.md.",
    default="gpdmp-results",
    show_default=True,
    metavar="DIR",
)
@_flag_option("--quick", "The same pipeline, smaller (well under a minute).")
@_seed_option("Seeds every draw (integer >= 0).", type=None, default="0", metavar="N")
@_calibration_option(
    "Use this calibration (`gpdmp calibrate`) instead of calibrating on rendered chessboards."
)
@click.option("--no-progress", is_flag=True, help="No progress bars (as --quiet).")
@_quiet_option()
@_robot_options(
    "Default: hoap3, the paper's experiment; any other arm runs the same pipeline with "
    "its teacher, simulator and fixed stereo pair (gpdmp.apps.arm_experiment)."
)
def experiment_command(
    out_dir: str,
    quick: bool,
    seed: str,
    calibration_path: str | None,
    no_progress: bool,
    robot_spec: str | None = None,
    tip: str | None = None,
) -> None:
    """Reproduce the paper's experiment in simulation and print it beside the paper.

    Teaches the 148 demonstrations, calibrates the cameras on rendered
    chessboards, locates every endpoint with the cameras (Fig. 7), learns the
    skill on true and on camera-seen endpoints, evaluates it (LOO, held-out
    targets, learning curve), reaches for static and moving targets with the
    vision in the loop, grasps and returns, and writes everything to --out.
    With --robot panda|PATH: the same for that arm (its teacher, its simulator
    with a fixed stereo pair, the evaluation with an imperfect kinematic model).
    """
    if tip is not None and robot_spec is None:
        raise UserError("--tip needs --robot (the arm's description file)")
    if robot_spec is not None:
        arm = _load_robot(robot_spec, tip)
        if not _is_hoap3(arm):
            if calibration_path is not None:
                raise UserError(
                    "--calibration is the HOAP-3's head cameras; the experiment for another "
                    "arm calibrates its fixed stereo pair itself"
                )
            _arm_experiment(arm, out_dir, quick, seed, no_progress or not _progress_wanted())
            return
        if tip is not None:
            raise UserError("--tip does not apply to --robot hoap3")
    seed_value = _seed_value(seed)
    from gpdmp.apps.experiment import paper_table_rows, run_experiment

    out = _check_output_folder(out_dir, "--out")  # before the long run, creating nothing
    with _created_folder(out, create=False):  # an empty folder is not left behind on error
        result = run_experiment(
            out_dir,
            quick=quick,
            seed=seed_value,
            progress=not no_progress and _progress_wanted(),
            calibration=calibration_path,
        )
    _print_table(
        f"gpdmp experiment ({'quick' if quick else 'full'}, seed {seed_value}) beside the paper",
        [("quantity", "left"), ("paper", "right"), ("gpdmp (simulation)", "right")],
        paper_table_rows(result.results),
        result,
    )
