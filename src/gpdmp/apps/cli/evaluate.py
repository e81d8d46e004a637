"""``gpdmp evaluate``: the skill and the baselines scored; figures and JSON."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click

from gpdmp.apps.cli.errors import UserError
from gpdmp.apps.cli.files import _check_output_folder, _created_folder
from gpdmp.apps.cli.options import (
    _db_option,
    _flag_option,
    _gp_mean_option,
    _out_option,
    _quiet_option,
    _robot_options,
    _seed_option,
)
from gpdmp.apps.cli.progress import _echo_block, _progress, _step, _summary
from gpdmp.apps.cli.robots import (
    _camera_demos,
    _database_robot,
    _describe_joints,
    _gp_options,
    _is_hoap3,
)
from gpdmp.apps.cli.teach import _teacher_config

MAX_SWEEP_VALUES = 50
"""Most values in ``--jitters`` or ``--seeds``."""


def _number_list(text: str, option: str, *, integer: bool) -> tuple[float, ...] | tuple[int, ...]:
    """``0,3,5`` -> (0.0, 3.0, 5.0) (or ints); each finite and >= 0; at most 50 values."""
    values: list[Any] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            v = int(part) if integer else float(part)
        except ValueError:
            kind = "an integer" if integer else "a number"
            raise UserError(f"{option}: {part!r} is not {kind} (e.g. {option} 0,1,2)") from None
        if not math.isfinite(v) or v < 0:
            raise UserError(f"{option}: {part!r} must be a finite number >= 0")
        values.append(v)
    if not values:
        raise UserError(f"{option}: give at least one value (e.g. {option} 0,1,2)")
    if len(values) > MAX_SWEEP_VALUES:
        raise UserError(f"{option}: at most {MAX_SWEEP_VALUES} values, got {len(values)}")
    return tuple(values)


@click.command()
@_db_option("Movement database (SQLite); not with --sweep.", required=False)
@_out_option(
    "out_dir",
    "Folder for the figures and evaluation.json (sweep.json with --sweep).",
    default="evaluation",
    show_default=True,
    type=click.Path(file_okay=False),
)
@_flag_option("--quick", "Fewer held-out targets, coarser learning curve.")
@_seed_option("Seed of the held-out targets and the random order.")
@_flag_option(
    "--camera", "Learn from the camera-seen endpoints (errors stay against the true ones)."
)
@click.option("--no-curve", is_flag=True, help="Skip the learning curve.")
@click.option(
    "--heldout",
    "n_heldout",
    type=click.IntRange(0, 10_000),
    default=None,
    metavar="N",
    help="Number of held-out targets [default: 60, 20 with --quick; 30 with --sweep].",
)
@click.option(
    "--teacher",
    "teacher_path",
    default=None,
    metavar="FILE",
    type=click.Path(exists=True, dir_okay=False),
    help="The teacher of the demonstrations (a TeachingConfig JSON file, as for `gpdmp teach "
    "--teacher`): it also demonstrates the held-out targets (HOAP-3; with --sweep: the "
    "teacher of every setting but the swivel jitter).",
)
@click.option(
    "--exact-model",
    is_flag=True,
    help="Give the methods that use a kinematic model the true arm (default: an imperfect "
    "model, as a real robot's description is).",
)
@click.option(
    "--sweep",
    type=click.Choice(["swivel"]),
    default=None,
    help="swivel: teach the paper's set at each --jitters swivel jitter and each --seeds seed, "
    "evaluate each (HOAP-3), print the table and write sweep.json (no --db).",
)
@click.option(
    "--jitters",
    default="0,3,5,10,15",
    show_default=True,
    metavar="DEG,...",
    help="--sweep swivel: the teacher's elbow-swivel jitters, degrees.",
)
@click.option(
    "--seeds",
    default="0,1,2",
    show_default=True,
    metavar="N,...",
    help="--sweep swivel: the seeds (each teaches its own set).",
)
@_robot_options(
    "Default: the built-in arm with the database's joints. It scores every method; the "
    "methods that use a kinematic model get an imperfect model of it (joint offsets ~1 deg, "
    "lengths ~2 mm off, seeded by --seed), as a real robot's description is."
)
@_gp_mean_option()
@_quiet_option()
def evaluate(
    db_path: str | None,
    out_dir: str,
    quick: bool,
    seed: int,
    camera: bool,
    no_curve: bool,
    n_heldout: int | None,
    teacher_path: str | None,
    exact_model: bool,
    sweep: str | None,
    jitters: str,
    seeds: str,
    robot_spec: str | None,
    tip: str | None,
    gp_mean: str,
) -> None:
    """Reaching error of the GP skill and of baselines (LOO, held-out targets, learning curve).

    Prints the table and writes fig2_demonstrations.png, fig4_workspace.png,
    learning_curve.png (and fig7_camera_shift.png with --camera) and
    evaluation.json to --out. For an arm other than the HOAP-3 the held-out
    targets are demonstrated by that arm's teacher (gpdmp.teach.arm), and the
    redundancy methods get their rows (gp_calibrated, gp_canonical,
    gp_canonical_calibrated). --sweep swivel measures the sensitivity to the
    teacher instead (no --db).
    """
    teacher = _teacher_config(teacher_path, False)
    if sweep is not None:
        _refuse_with_sweep(db_path, robot_spec, camera)
        _evaluate_sweep(out_dir, jitters, seeds, n_heldout, teacher, exact_model)
        return
    if db_path is None:
        raise UserError(
            "missing option --db FILE (the movement database; see 'gpdmp evaluate --help')"
        )
    out = _check_output_folder(out_dir, "--out")  # before the long computation
    demos, arm, skipped = _database_robot(db_path, robot_spec, tip, need_arm=True, what="evaluate")
    left_out = 0
    if camera:  # before anything is written: no empty output folder on this error
        demos, left_out = _camera_demos(demos, db_path)
    if len(demos) < 4:
        raise UserError(f"the database holds {len(demos)} demonstrations; the evaluation needs 4")
    if teacher is not None and arm is not None and not _is_hoap3(arm):
        raise UserError(
            f"--teacher is the HOAP-3's teacher; the {arm.name}'s held-out targets are "
            "demonstrated by gpdmp.teach.arm"
        )
    kwargs = _evaluation_options(arm, gp_mean, teacher, seed, exact_model)
    if arm is not None and (robot_spec is not None or not _is_hoap3(arm)):
        mean = kwargs.get("gp_options", {}).get("mean", "linear")
        click.echo(
            f"robot: {arm.name}, {_describe_joints(tuple(arm.joint_names))}; GP mean: {mean}"
            + (f"; skipped {skipped} demonstrations of other joints" if skipped else "")
        )
    if left_out:
        click.echo(f"note: {left_out} demonstrations have no camera-seen endpoint: left out")
    query = "camera_endpoint" if camera else "endpoint"
    result = _run_evaluation(demos, seed, quick, query, n_heldout, no_curve, kwargs)
    _echo_block(result.table())
    with _step("writing the figures"), _created_folder(out):  # removed again if nothing written
        written = _write_evaluation(result, demos, kwargs.get("kinematics"), camera, out)
    for p in written:
        click.echo(f"wrote {p}")
    gp = result.methods.get("gp")
    score = ""
    if gp is not None:
        parts = [
            f"{name} mean {v:.1f} mm"
            for name, v in (("held-out", gp.heldout.mean_error_mm), ("LOO", gp.loo.mean_error_mm))
            if v is not None and math.isfinite(v)
        ]
        score = f"; GP {', '.join(parts)}" if parts else ""
    _summary("evaluate", f"{len(demos)} demonstrations{score}; {len(written)} files in {out}")


def _evaluation_options(
    arm: Any | None, gp_mean: str, teacher: Any | None, seed: int, exact_model: bool
) -> dict[str, Any]:
    """The keyword arguments of :func:`gpdmp.apps.evaluation.evaluate_skill` for the arm.

    An arm other than the HOAP-3 brings its kinematics, an imperfect model of them
    (seeded by ``seed``; the true arm with ``exact_model``) and its held-out teacher.
    """
    kwargs: dict[str, Any] = {}
    gp_options = _gp_options(gp_mean, arm)
    if gp_options is not None:
        kwargs["gp_options"] = gp_options
    if teacher is not None:
        kwargs["teacher"] = teacher
    if arm is not None and not _is_hoap3(arm):
        from gpdmp.robot.redundancy import imperfect_model
        from gpdmp.teach.arm import heldout_teacher

        kwargs["kinematics"] = arm
        kwargs["model_kinematics"] = imperfect_model(arm, seed)
        kwargs["heldout_teacher"] = heldout_teacher(arm)
    if exact_model:
        kwargs["model_kinematics"] = "exact"
    return kwargs


def _run_evaluation(
    demos: list[Any],
    seed: int,
    quick: bool,
    query: str,
    n_heldout: int | None,
    no_curve: bool,
    kwargs: dict[str, Any],
) -> Any:
    """:func:`gpdmp.apps.evaluation.evaluate_skill` with a progress display."""
    from gpdmp.apps.evaluation import evaluate_skill

    with _progress() as bar:
        return evaluate_skill(
            demos,
            seed=seed,
            quick=quick,
            query=query,
            n_heldout=n_heldout,
            curve_sizes=() if no_curve else None,
            progress=lambda stage, done, total: bar.update(f"evaluating: {stage}", done, total),
            **kwargs,
        )


def _write_evaluation(
    result: Any, demos: list[Any], kinematics: Any | None, camera: bool, out: Path
) -> list[Path]:
    """The figures and evaluation.json in ``out``: the paths written, in order."""
    import json

    from gpdmp._io import atomic_write_text
    from gpdmp.apps import plots
    from gpdmp.apps.evaluation import hand_paths

    written = [
        plots.plot_demonstrations_3d(
            hand_paths(demos, kinematics), out / "fig2_demonstrations.png"
        ),
        plots.plot_workspace(
            result.loo_queries_m, result.skill.workspace, out / "fig4_workspace.png"
        ),
    ]
    if result.curves:
        written.append(plots.plot_learning_curve(result.curves, out / "learning_curve.png"))
    if camera:
        written.append(
            plots.plot_camera_shift(
                result.loo_targets_m, result.loo_queries_m, out / "fig7_camera_shift.png"
            )
        )
    atomic_write_text(out / "evaluation.json", json.dumps(result.to_dict(), indent=1))
    written.append(out / "evaluation.json")
    return written


def _refuse_with_sweep(db_path: str | None, robot_spec: str | None, camera: bool) -> None:
    """The options ``--sweep swivel`` does not take."""
    if db_path is not None:
        raise UserError("--sweep teaches its own demonstration sets: it takes no --db")
    if robot_spec is not None and robot_spec != "hoap3":
        raise UserError("--sweep swivel teaches the HOAP-3 (the paper's set): it takes no --robot")
    if camera:
        raise UserError("--sweep swivel scores the kinematic endpoints: it takes no --camera")


def _evaluate_sweep(
    out_dir: str,
    jitters: str,
    seeds: str,
    n_heldout: int | None,
    teacher: Any | None,
    exact_model: bool,
) -> None:
    """``evaluate --sweep swivel``: :func:`gpdmp.apps.evaluation.swivel_sweep`, its table, sweep.json."""
    import json

    from gpdmp._io import atomic_write_text
    from gpdmp.apps.evaluation import swivel_sweep

    jit = _number_list(jitters, "--jitters", integer=False)
    seed_list = _number_list(seeds, "--seeds", integer=True)
    if n_heldout == 0:
        raise UserError("--heldout must be at least 1 with --sweep")
    out = _check_output_folder(out_dir, "--out")  # before the long computation
    options: dict[str, Any] = {"n_heldout": 30 if n_heldout is None else n_heldout}
    if exact_model:
        options["model_kinematics"] = "exact"
    with _progress() as bar:
        stage = f"swivel sweep: {len(jit)} jitters x {len(seed_list)} seeds"
        bar.update(stage, 0, len(jit) * len(seed_list))
        result = swivel_sweep(jit, seed_list, base=teacher, progress=bar.counter(stage), **options)
    _echo_block(result.table())
    with _created_folder(out):
        path = out / "sweep.json"
        atomic_write_text(path, json.dumps(result.to_dict(), indent=1))
    click.echo(f"wrote {path}")
    _summary(
        "evaluate",
        f"swivel sweep of {len(jit)} jitters x {len(seed_list)} seeds written to {path}",
    )
