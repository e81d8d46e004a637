"""The paper's whole experiment (Sec. IV) in simulation, with its numbers beside the paper's.

:func:`run_experiment` (CLI: ``gpdmp experiment``) chains every layer of gpdmp:

1. **teach** the 148 demonstrations of the paper's plate layout (:mod:`gpdmp.teach.hoap3`)
   into ``demonstrations.db`` (:class:`gpdmp.learning.database.MovementDatabase`);
2. build the MuJoCo HOAP-3 (:mod:`gpdmp.sim`) in the paper's scene: the plate
   upright in front of the robot, moved between the teacher's four distances,
   its grid of marks on its face (:meth:`gpdmp.sim.SceneConfig.paper`);
3. **calibrate** the stereo cameras on rendered chessboards tilted by up to 45
   degrees (:func:`gpdmp.perception.calibrate_on_robot`; the paper: "approximately 45
   degrees tilt") and save ``calibration.json``;
4. build the rig the robot *believes* in: the paper's imperfect cameras
   (:class:`gpdmp.perception.VisionErrorModel`, camera mounting of Fig. 3 plus head
   encoder offsets) with the calibrated intrinsics;
5. **locate every endpoint with the cameras**: the arm at the demonstration's
   final posture, the ball in the hand, the head servoed onto it (eqs. 12-13),
   triangulated (eqs. 17-18): the paper's Fig. 7. Demonstrations whose ball the
   cameras cannot see are removed (the paper: 8 of 148). The mean distance
   between seen and true endpoints is the stereo error before correction (the
   paper: 63 mm);
6. **learn** the skill (GP regression of the DMP parameters, eq. 4) on the true
   endpoints (``skill/``) and on the camera-seen ones (``skill-camera/``);
7. **evaluate** the GP's generalization error (leave-one-out and held-out
   targets; the paper: 8 mm) against baselines, and its learning curve
   (:func:`gpdmp.apps.evaluation.evaluate_skill`);
8. **reach** in the simulator with the real vision loop
   (:class:`gpdmp.reach.controller.ReachController` + :class:`gpdmp.reach.controller.StereoEstimator`
   on rendered images) for static held-out targets, with the camera-trained and
   with the endpoint-trained skill (the bias cancellation), and for a target that
   moves 6 cm during the reach (Fig. 5); each reach grasps and returns; the
   controller's per-tick time is measured (the paper: 120 Hz control);
9. write ``results.json`` (every figure, units in the key names), the figures
   (Figs. 2, 4, 5, 7 and the learning curve) as PNG, a GIF of one reach and
   ``report.md``.

The package: :mod:`~gpdmp.apps.experiment.config` (settings, the paper's figures, the
result), :mod:`~gpdmp.apps.experiment.stages` (each step a function returning a
dataclass of its results), :mod:`~gpdmp.apps.experiment.locate` (step 5),
:mod:`~gpdmp.apps.experiment.targets` (the reach targets and one reach),
:mod:`~gpdmp.apps.experiment.run` (:func:`run_experiment`: the stages composed),
:mod:`~gpdmp.apps.experiment.report` (the table beside the paper, ``report.md`` from a
template) and :mod:`~gpdmp.apps.experiment.common` (what the experiment for any arm,
:mod:`gpdmp.apps.arm_experiment`, shares).

Examples
--------
>>> from gpdmp.apps.experiment import run_experiment            # doctest: +SKIP
>>> result = run_experiment("gpdmp-results", quick=True)    # doctest: +SKIP
>>> result.results["stereo_error_mean_mm"]                  # doctest: +SKIP
54.1
"""

from __future__ import annotations

from gpdmp.apps.experiment.common import (  # noqa: F401 - used by the arm experiment
    _check_out_dir,
    _fmt,
    _json_ready,
    _known,
    _machine,
    _reach_part,
    _stats_mm,
    _Steps,
    _versions,
    _write_text,
)
from gpdmp.apps.experiment.config import PAPER, ExperimentConfig, ExperimentResult
from gpdmp.apps.experiment.locate import _locate_endpoints  # noqa: F401 - used by the CLI
from gpdmp.apps.experiment.report import learning_curve_lines, paper_table_rows  # noqa: F401
from gpdmp.apps.experiment.run import run_experiment
from gpdmp.errors import ExperimentError

__all__ = [
    "PAPER",
    "ExperimentConfig",
    "ExperimentError",
    "ExperimentResult",
    "paper_table_rows",
    "run_experiment",
]
