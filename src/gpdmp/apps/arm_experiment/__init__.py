"""The experiment for any arm: teach, calibrate, see, learn, evaluate and reach, in simulation.

:func:`run_arm_experiment` (CLI: ``gpdmp experiment --robot panda|PATH [--tip NAME]``)
runs the paper's pipeline (:mod:`gpdmp.apps.experiment` does it for the HOAP-3) on any
arm that :func:`gpdmp.robot.arm.load_arm` loads from a description file:

1. **teach** the synthetic kinesthetic teacher's set for that arm
   (:func:`gpdmp.teach.arm.teach_arm_set`, realistic defaults: 7 deg of
   null-space variation) into ``demonstrations.db``;
2. build the arm's simulator (:class:`gpdmp.sim.MujocoArmRobot`) with its fixed
   stereo pair aimed at the centre of the demonstrated endpoints, and
   **calibrate** the pair there (:func:`gpdmp.perception.calibrate_fixed_pair`:
   chessboards, then the hand-eye pose from a ball on the tool); save
   ``calibration.json``; measure the calibrated pair's triangulation error at
   the demonstrated endpoints (the ball alone);
3. **locate every endpoint with the cameras** (:func:`gpdmp.perception.locate_endpoints`:
   the arm at the final posture, the ball in the hand, triangulated). Demonstrations
   whose ball the pair cannot see are removed, as in the paper;
4. **learn** the skill (constant GP mean, the default for any arm but the HOAP-3) on
   the true endpoints (``skill/``) and on the camera-seen ones (``skill-camera/``);
5. **evaluate** (:func:`gpdmp.apps.evaluation.evaluate_skill`): the pure GP, the methods
   that use an imperfect kinematic model (:func:`gpdmp.robot.redundancy.imperfect_model`,
   scored with the true arm), the baselines; leave-one-out and held-out targets
   demonstrated by the same teacher;
6. **reach** in the simulator with the fixed pair in the loop
   (:class:`gpdmp.ReachController` + :class:`gpdmp.perception.FixedStereoEstimator`,
   no head: it starts in ESTIMATE) for static held-out targets, with the
   camera-trained and with the endpoint-trained skill, and for a target that moves
   during the reach; each reach grasps and returns; the controller's per-tick time
   is measured; a GIF of the moving-target reach;
7. write ``results.json`` (units in the key names), ``evaluation.json``, the figures
   (demonstrations, workspace, camera shift, moving target, learning curve) and
   ``report.md`` (generated from the results).

The package: :mod:`~gpdmp.apps.arm_experiment.config` (settings, the result),
:mod:`~gpdmp.apps.arm_experiment.stages` (each step a function returning a dataclass of
its results), :mod:`~gpdmp.apps.arm_experiment.run` (:func:`run_arm_experiment`: the
stages composed) and :mod:`~gpdmp.apps.arm_experiment.report` (the summary table,
``report.md`` from a template); what it shares with the HOAP-3 experiment is in
:mod:`gpdmp.apps.experiment.common`.

Examples
--------
>>> from gpdmp.robot.arm import load_arm                                   # doctest: +SKIP
>>> from gpdmp.apps.arm_experiment import run_arm_experiment              # doctest: +SKIP
>>> result = run_arm_experiment(load_arm("panda"), "panda-results", quick=True)  # doctest: +SKIP
>>> result.results["gp_heldout_mean_error_mm"]                       # doctest: +SKIP
5.7
"""

from __future__ import annotations

from gpdmp.apps.arm_experiment.config import (  # noqa: F401 - GP_OPTIONS: the module constant
    GP_OPTIONS,
    ArmExperimentConfig,
    ArmExperimentResult,
)
from gpdmp.apps.arm_experiment.report import arm_table_rows
from gpdmp.apps.arm_experiment.run import run_arm_experiment

__all__ = [
    "ArmExperimentConfig",
    "ArmExperimentResult",
    "arm_table_rows",
    "run_arm_experiment",
]
