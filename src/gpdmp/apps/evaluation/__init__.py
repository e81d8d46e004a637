"""Evaluation of the reaching skill: how far from the target does the hand end?

The paper reports one number for its generalization (Sec. IV): the GP "causes the
average error of 8 mm". This module measures that error, and the same error for
the usual alternatives on the same data, so that the claim can be checked:

* the **reaching error** of a movement is the distance between the target and the
  hand at the end of the generated movement: the forward kinematics of the final
  state of the DMP (eqs. 10-11) rolled out at 120 Hz for its predicted duration;
* **leave-one-out** over the demonstrations: each demonstration's movement is
  predicted from the others and compared with its true endpoint. For the GP the
  closed form of Rasmussen & Williams (eq. 5.12) gives the held-out parameters
  (hyperparameters and preprocessing at their full-data values, as R&W 5.4.2);
  :func:`explicit_gp_loo` refits on a few points to check it;
* **held-out targets** spread through the learned workspace, not on the
  demonstration grid: new synthetic demonstrations (:mod:`gpdmp.teach.hoap3`) at random
  points of the workspace that the arm can reach within its joint ranges and the
  cameras can see (:func:`draw_heldout_targets` counts the rejected candidates);
  their endpoint (the forward kinematics of the recorded final angles, so always
  reachable) is the target;
* the **kinematics-using methods** (beyond the paper) next to the pure GP, which
  stays the paper's method: the kinematic refinement (``gp_refined``) and the
  redundancy methods of :mod:`gpdmp.robot.redundancy` (``gp_calibrated``,
  ``gp_canonical``, ``gp_canonical_calibrated``). On the HOAP-3 they use an
  **imperfect model** of it by default (:func:`gpdmp.robot.redundancy.imperfect_hoap3`:
  joint zeros about 1 degree off, link lengths about 2 mm off) and are scored
  with the true HOAP-3, so that no method is scored by the kinematics it uses
  (``model_kinematics="exact"`` gives them the true arm, labelled "exact model
  (not a fair comparison)"); every row is scored as
  :func:`gpdmp.learning.skill.reach_error` and :func:`gpdmp.learning.skill.loo_reach_error`
  score a skill (:func:`reach_errors` of the movements each method plays);
* **baselines** on the same data: the nearest demonstration (its own DMP with its
  own goal), locally weighted regression of the parameters (Ude et al. 2010;
  bandwidth by leave-one-out) and a GP with one kernel shared by all outputs
  (scikit-learn's :class:`~sklearn.gaussian_process.GaussianProcessRegressor`
  when it is installed, else gpdmp's GP with ``groups="shared"``);
* a **learning curve**: held-out error against the number of demonstrations, with
  the demonstrations taken in grid order, in random order, and in the order
  active learning picks them (:meth:`gpdmp.learning.skill.Skill.suggest_targets` on the
  remaining demonstrations' targets).

**Any arm** (``kinematics=`` an arm of the :mod:`gpdmp.robot.arm` protocol, not the
HOAP-3): the errors are scored with that arm; the held-out demonstrations come
from its own teacher (:mod:`gpdmp.teach.arm`, targets inside its layout region,
or ``heldout_teacher=``); ``model_kinematics=`` is the kinematic model the
methods use (e.g. an imperfect model of the arm,
:func:`gpdmp.robot.redundancy.imperfect_model`), so that a method that uses a model is
not scored by that same model; and the **redundancy methods** of
:mod:`gpdmp.robot.redundancy` get their rows (``gp_calibrated``: refinement aimed at
the model's image of the target; ``gp_canonical``: the GP on canonical
null-space goals; ``gp_canonical_calibrated``: both).

**Methods behind one protocol**: each method (the GP, the kinematics-using GPs,
the baselines) is one :class:`EvaluationMethod` class in a registry
(:func:`register_method`); :func:`evaluate_skill` fits and scores every registered
method the same way, so adding a baseline is one class (:mod:`.methods`).

**Sensitivity to the teacher**: :func:`swivel_sweep` teaches the paper's set at
several elbow-swivel jitters and seeds and tabulates the GP, the best method and
the baselines (:class:`SweepResult`).

Units: metres in every array (``*_m``), millimetres only in the summaries
(``*_mm``).

Examples
--------
>>> from gpdmp.teach.hoap3 import teach_paper_set              # doctest: +SKIP
>>> from gpdmp.apps.evaluation import evaluate_skill          # doctest: +SKIP
>>> result = evaluate_skill(teach_paper_set(0).demonstrations, quick=True)  # doctest: +SKIP
>>> print(result.table())                                # doctest: +SKIP

Modules: :mod:`.results` (the result dataclasses), :mod:`.scoring` (reaching
errors of DMPs), :mod:`.baselines` (the baselines' regressors), :mod:`.methods`
(the protocol, the registry and the methods), :mod:`.heldout` (held-out targets),
:mod:`.curve` (learning curves), :mod:`.evaluate` (the composition),
:mod:`.sweep` (the swivel sweep).
"""

from gpdmp.apps.evaluation.baselines import (
    LocallyWeightedRegression,
    NearestDemonstration,
    SharedKernelGP,
    explicit_gp_loo,
    explicit_gp_loo_gp,
)
from gpdmp.apps.evaluation.curve import (
    ACTIVE_ORDERS,
    ORDERS,
    LearningCurveOptions,
    integrated_variance_picks,
    learning_curve,
)
from gpdmp.apps.evaluation.data import TrainingData
from gpdmp.apps.evaluation.evaluate import evaluate_skill, selected_methods
from gpdmp.apps.evaluation.heldout import (
    HeldoutDraw,
    HeldoutSet,
    HeldoutTeacher,
    draw_heldout_targets,
    hand_paths,
    heldout_demonstrations,
)
from gpdmp.apps.evaluation.methods import (
    METHODS,
    EvaluationMethod,
    Fitted,
    Scorer,
    method_class,
    register_method,
    registered_methods,
    unregister_method,
)
from gpdmp.apps.evaluation.options import EvaluationOptions, ProgressCallback
from gpdmp.apps.evaluation.results import (
    PAPER_ERROR_MM,
    ErrorStats,
    EvaluationResult,
    LearningCurve,
    MethodResult,
)
from gpdmp.apps.evaluation.scoring import parameter_movements, reach_errors
from gpdmp.apps.evaluation.sweep import SWEEP_METHODS, SweepResult, swivel_sweep

__all__ = [
    "ACTIVE_ORDERS",
    "METHODS",
    "ORDERS",
    "PAPER_ERROR_MM",
    "SWEEP_METHODS",
    "ErrorStats",
    "EvaluationMethod",
    "EvaluationOptions",
    "EvaluationResult",
    "Fitted",
    "HeldoutDraw",
    "HeldoutSet",
    "HeldoutTeacher",
    "LearningCurve",
    "LearningCurveOptions",
    "LocallyWeightedRegression",
    "MethodResult",
    "NearestDemonstration",
    "ProgressCallback",
    "Scorer",
    "SharedKernelGP",
    "SweepResult",
    "TrainingData",
    "draw_heldout_targets",
    "evaluate_skill",
    "explicit_gp_loo",
    "explicit_gp_loo_gp",
    "hand_paths",
    "heldout_demonstrations",
    "integrated_variance_picks",
    "learning_curve",
    "method_class",
    "parameter_movements",
    "reach_errors",
    "register_method",
    "registered_methods",
    "selected_methods",
    "swivel_sweep",
    "unregister_method",
]
