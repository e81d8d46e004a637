""":func:`run_arm_experiment`: the arm experiment's stages composed, its results written."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.apps.arm_experiment import stages
from gpdmp.apps.arm_experiment.config import GP_OPTIONS, ArmExperimentConfig, ArmExperimentResult
from gpdmp.apps.experiment.common import (
    RunClock,
    _check_out_dir,
    _Steps,
    file_entries,
    write_results,
)
from gpdmp.errors import ExperimentError


def run_arm_experiment(
    arm: Any,
    out_dir: str | os.PathLike[str] = "gpdmp-arm-results",
    *,
    quick: bool = False,
    seed: int = 0,
    progress: bool = True,
    config: ArmExperimentConfig | None = None,
) -> ArmExperimentResult:
    """Run the experiment for ``arm`` in simulation and write every result to ``out_dir``.

    Parameters
    ----------
    arm
        An arm loaded from a description file (:func:`gpdmp.robot.arm.load_arm`, e.g.
        ``load_arm("panda")``); the HOAP-3 has :func:`gpdmp.apps.experiment.run_experiment`.
    out_dir
        Output folder (created). Its ``demonstrations.db``, ``calibration.json``,
        ``skill/``, ``skill-camera/``, ``evaluation.json``, ``results.json``,
        ``report.md``, figures and ``reach.gif`` are replaced.
    quick
        The quick preset (:meth:`ArmExperimentConfig.quick_preset`).
    seed
        Seeds every draw (non-negative).
    progress
        Show rich progress bars.
    config
        Explicit settings (override ``quick`` and ``seed``).

    Returns
    -------
    ArmExperimentResult

    Raises
    ------
    ExperimentError
        Bad settings, an arm without a description file, or an unwritable output
        folder (before any work is done); no usable reach target.
    """
    from gpdmp.apps.arm_experiment.report import render_report
    from gpdmp.robot.arm import HOAP3Arm

    if config is None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ExperimentError(f"seed must be a non-negative integer, got {seed!r}")
        config = (
            ArmExperimentConfig.quick_preset(int(seed))
            if quick
            else ArmExperimentConfig.full(int(seed))
        )
    if isinstance(arm, HOAP3Arm) or getattr(arm, "name", None) == "hoap3":
        raise ExperimentError(
            "the HOAP-3 has its own experiment (gpdmp.apps.experiment.run_experiment, "
            "`gpdmp experiment` without --robot)"
        )
    out = Path(out_dir)
    _check_out_dir(out)
    clock = RunClock(_Steps(progress))
    try:
        r, files = _run(arm, config, out, clock.steps)
    finally:
        clock.steps.close()
    r.update(clock.results())
    r = write_results(out, r, files, render_report)
    return ArmExperimentResult(out, r, files)


def _run(
    arm: Any, cfg: ArmExperimentConfig, out: Path, steps: _Steps
) -> tuple[dict[str, Any], dict[str, Path]]:
    """The stages in order; the results (not yet JSON-ready) and every file written."""
    from gpdmp.sim import MujocoArmRobot

    db_path = out / "demonstrations.db"
    taught = stages.teach(arm, cfg, db_path, steps)
    endpoints = taught.endpoints_m
    scene = stages.scene_for(endpoints)
    robot = MujocoArmRobot(arm, scene)
    try:
        calibrated = stages.calibrate(robot, scene, endpoints, cfg, out / "calibration.json", steps)
        rig = calibrated.rig
        triangulation = stages.triangulate(robot, rig, endpoints, cfg, steps)
        located = stages.locate(robot, taught.demos, rig, cfg, db_path, steps)
        model = stages.imperfect(arm, cfg.seed)
        evaluated = stages.evaluate(arm, located, model.model, taught.taught, cfg, out, steps)
        camera = stages.learn_camera_skill(located.shift, arm, out, steps)
        skills = (camera.skill, evaluated.skill)
        targets = stages.choose_reach_targets(
            evaluated.evaluation.heldout_targets_m, [evaluated.skill, camera.skill], rig, cfg
        )
        gif_robot = lambda: MujocoArmRobot(arm, scene, record_view_every=cfg.gif_every_ticks)  # noqa: E731
        reached = stages.reach(robot, gif_robot, skills, rig, targets, cfg, out, steps)
    finally:
        robot.close()
    files: dict[str, Path] = {
        "database": db_path,
        "calibration": out / "calibration.json",
        "skill": out / "skill",
        "evaluation": out / "evaluation.json",
        "skill_camera": out / "skill-camera",
        "gif": reached.gif_path,
    }
    figs = stages.figures(arm, located, evaluated, reached, out, steps)
    files.update(figs)
    r: dict[str, Any] = {
        "robot": arm.name,
        "joint_names": list(arm.joint_names),
        "n_joints": int(arm.n_joints),
        "description_hash": getattr(arm, "description_hash", None),
        "seed": cfg.seed,
        "quick": cfg.quick,
        "config": cfg.to_dict(),
        "gp_options": GP_OPTIONS,
    }
    for stage in (taught, calibrated, triangulation, located, model, evaluated, camera, reached):
        r.update(stage.results())
    r["figures"] = {k: v.name for k, v in figs.items()}
    r["files"] = file_entries(files, out)
    return r, files
