""":func:`run_experiment`: the HOAP-3 experiment's stages composed, its results written."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp.apps.experiment import stages
from gpdmp.apps.experiment.common import (
    RunClock,
    _check_out_dir,
    _Steps,
    file_entries,
    write_results,
)
from gpdmp.apps.experiment.config import PAPER, ExperimentConfig, ExperimentResult
from gpdmp.errors import ExperimentError


def run_experiment(
    out_dir: str | os.PathLike[str] = "gpdmp-results",
    *,
    quick: bool = False,
    seed: int = 0,
    progress: bool = True,
    config: ExperimentConfig | None = None,
    calibration: str | os.PathLike[str] | None = None,
) -> ExperimentResult:
    """Run the paper's experiment in simulation and write every result to ``out_dir``.

    Parameters
    ----------
    out_dir
        Output folder (created). Its ``demonstrations.db``, ``calibration.json``,
        ``skill/``, ``skill-camera/``, ``results.json``, ``report.md``, figures
        and GIF are replaced.
    quick
        The quick preset (:meth:`ExperimentConfig.quick_preset`): the same
        pipeline with fewer calibration views, every third endpoint located,
        two static targets, a coarse learning curve.
    seed
        Seeds every draw (non-negative).
    progress
        Show rich progress bars.
    config
        Explicit settings (overrides ``quick`` and ``seed``).
    calibration
        A stereo calibration file (``gpdmp calibrate``,
        :meth:`gpdmp.perception.StereoCalibration.save`) to use instead of
        calibrating on rendered chessboards; copied to ``calibration.json``.

    Returns
    -------
    ExperimentResult

    Raises
    ------
    ExperimentError
        Bad settings or an unwritable output folder (before any work is done).
    VisionError
        ``calibration`` is not a readable stereo calibration (before anything is done).
    """
    from gpdmp.apps.experiment.report import render_report

    if config is None:
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
            raise ExperimentError(f"seed must be a non-negative integer, got {seed!r}")
        config = (
            ExperimentConfig.quick_preset(int(seed)) if quick else ExperimentConfig.full(int(seed))
        )
    out = Path(out_dir)
    given_cal = None
    if calibration is not None:  # a bad file is an error before anything is done
        from gpdmp.perception import StereoCalibration

        given_cal = StereoCalibration.load(calibration)
    _check_out_dir(out)
    clock = RunClock(_Steps(progress))
    try:
        r, files = _run(config, out, clock.steps, calibration=given_cal)
    finally:
        clock.steps.close()
    r.update(clock.results())
    r = write_results(out, r, files, render_report)
    return ExperimentResult(out, r, files)


def _run(
    cfg: ExperimentConfig, out: Path, steps: _Steps, calibration: Any | None = None
) -> tuple[dict[str, Any], dict[str, Path]]:
    """The stages in order; the results (not yet JSON-ready) and every file written."""
    from gpdmp.sim import MujocoRobot, SceneConfig

    db_path = out / "demonstrations.db"
    # the upright plate's 7 x 7 marks do not change what the vision sees but cost render
    # time: drawn only in the simulator that records the GIF
    scene_kwargs: dict[str, Any] = {"plate_marks": bool(cfg.marks_everywhere)}
    taught = stages.teach(cfg, db_path, steps)
    calibrated = stages.calibrate(cfg, scene_kwargs, out / "calibration.json", steps, calibration)
    sim = MujocoRobot(scene=SceneConfig.paper(**scene_kwargs))
    try:
        believed = stages.believed_rig(calibrated.calibration, sim.kinematics)
        rig = believed.rig
        located = stages.locate(sim, taught.demos, rig, cfg, db_path, steps)
        evaluated = stages.evaluate(located.demos, taught.teaching.config, cfg, out, steps)
        camera = stages.learn_camera_skill(located.shift, sim.kinematics, out, steps)
        targets = stages.choose_reach_targets(evaluated, camera.skill, rig, located.demos, cfg)
        look_point = np.asarray(taught.teaching.layout.positions_m, dtype=float).mean(axis=0)
        reached = stages.reach(sim, (camera.skill, evaluated.skill), rig, targets, look_point,
                               cfg, out, steps)  # fmt: skip
    finally:
        sim.close()
    files: dict[str, Path] = {
        "database": db_path,
        "calibration": out / "calibration.json",
        "skill": out / "skill",
        "evaluation": out / "evaluation.json",
        "skill_camera": out / "skill-camera",
        "gif": reached.gif_path,
    }
    figs = stages.figures(located, evaluated, reached, out, steps)
    files.update(figs)
    r: dict[str, Any] = {
        "seed": cfg.seed,
        "quick": cfg.quick,
        "config": cfg.to_dict(),
        "paper": PAPER,
    }
    for stage in (taught, calibrated, believed, located, evaluated, camera, targets, reached):
        r.update(stage.results())
    r["figures"] = {k: v.name for k, v in figs.items()}
    r["files"] = {**file_entries(files, out), "gif": "reach.gif"}
    return r, files
