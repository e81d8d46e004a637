"""Tests of gpdmp.apps.evaluation: the numbers are computed, only bounds a broken skill fails."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from gpdmp.apps.evaluation import (
    ErrorStats,
    LocallyWeightedRegression,
    NearestDemonstration,
    SharedKernelGP,
    draw_heldout_targets,
    evaluate_skill,
    explicit_gp_loo,
    heldout_demonstrations,
    integrated_variance_picks,
    learning_curve,
    reach_errors,
)
from gpdmp.core.dmp import DMP
from gpdmp.errors import SkillError
from gpdmp.learning.database import Demonstration
from gpdmp.learning.skill import Skill
from gpdmp.robot.hoap3 import HOAP3

# the module-scoped fixtures are computed once: every test of this file on one worker
pytestmark = pytest.mark.xdist_group("evaluation")


ROBOT = HOAP3()
LO = np.array([0.13, -0.19, 0.02])
HI = np.array([0.18, -0.07, 0.10])


def toy_demos(targets: np.ndarray, seed: int = 0, noise_rad: float = 2e-4) -> list[Demonstration]:
    """Smooth reaching movements to ``targets``: minimum jerk in joint space plus a bulge.

    The final posture is the robot's inverse kinematics (a smooth function of the
    target); the endpoint is the forward kinematics of the recorded final angles.
    """
    rng = np.random.default_rng(seed)
    q0 = np.asarray(ROBOT.initial_posture_rad)
    start = np.broadcast_to(ROBOT.natural_posture_rad, (len(targets), 4))
    q_end = ROBOT.inverse_kinematics(targets, q_start=start, strict=False)
    out = []
    for qe in q_end:
        duration = 1.0 + 0.2 * rng.random()
        t = np.linspace(0.0, 1.0, round(duration * 120) + 1)[:, None]
        s = 10 * t**3 - 15 * t**4 + 6 * t**5
        q = q0 + (qe - q0) * s + 0.1 * np.sin(np.pi * t) * np.array([0.3, -0.2, 0.1, 0.4])
        q = q + rng.normal(0.0, noise_rad, q.shape)
        q[-1] = qe
        out.append(
            Demonstration(
                q,
                rate_hz=120.0,
                joint_names=ROBOT.joint_names,
                endpoint=ROBOT.forward_kinematics(q[-1]),
            )
        )
    return out


def grid_targets() -> np.ndarray:
    axes = [np.linspace(LO[i], HI[i], k) for i, k in enumerate((4, 4, 3))]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


@pytest.fixture(scope="module")
def demos() -> list[Demonstration]:
    return toy_demos(grid_targets(), seed=0)


@pytest.fixture(scope="module")
def heldout() -> list[Demonstration]:
    rng = np.random.default_rng(1)
    return toy_demos(rng.uniform(LO + 0.005, HI - 0.005, size=(12, 3)), seed=2)


@pytest.fixture(scope="module")
def result(demos, heldout):
    return evaluate_skill(demos, heldout=heldout, quick=True, curve_sizes=(8, 20, 48), seed=0)


def test_evaluation_bounds_that_a_broken_skill_fails(result) -> None:
    gp, near = result.methods["gp"], result.methods["nearest"]
    assert list(result.methods) == [
        "gp",
        "gp_refined",
        "gp_calibrated",
        "gp_canonical",
        "gp_canonical_calibrated",
        "nearest",
        "lwr",
        "shared_gp",
    ]
    assert gp.loo_error_m.shape == (48,) and gp.heldout_error_m.shape == (12,)
    assert np.all(np.isfinite(gp.loo_error_m)) and np.all(gp.loo_error_m >= 0)
    assert gp.loo.mean_error_mm < 15.0
    assert gp.heldout.mean_error_mm < 15.0
    # the grid is ~3-4 cm apart: playing the nearest demonstration misses by centimetres
    assert gp.loo.mean_error_mm < near.loo.mean_error_mm
    assert gp.heldout.mean_error_mm < near.heldout.mean_error_mm
    assert near.loo.mean_error_mm > 10.0
    for name in ("lwr", "shared_gp"):
        m = result.methods[name]
        assert np.all(np.isfinite(m.loo_error_m)) and m.loo_error_m.shape == (48,)
        assert m.loo.mean_error_mm < near.loo.mean_error_mm


def test_refined_row_with_the_exact_model_is_labelled_unfair(demos, heldout) -> None:
    r = evaluate_skill(
        demos, heldout=heldout, curve_sizes=(), model_kinematics="exact", n_loo_check=0
    )
    gp, fine = r.methods["gp"], r.methods["gp_refined"]
    assert fine.loo_error_m.shape == (48,) and fine.heldout_error_m.shape == (12,)
    for key in ("gp_refined", "gp_calibrated", "gp_canonical", "gp_canonical_calibrated"):
        assert "exact model (not a fair comparison)" in r.methods[key].label, key
    assert "exact" in r.settings["model"]
    # the refinement moves the goal until its forward kinematics hits the target:
    # what is left is the DMP's unfinished convergence at the end of its duration
    assert fine.heldout.mean_error_mm < 0.5 * gp.heldout.mean_error_mm
    assert fine.loo.mean_error_mm < 0.5 * gp.loo.mean_error_mm
    assert fine.heldout.max_error_mm < 5.0
    assert not gp.details.get("beyond_the_paper") and fine.details["beyond_the_paper"]
    with pytest.raises(SkillError, match="model_kinematics"):
        evaluate_skill(demos, heldout=heldout, curve_sizes=(), model_kinematics="perfect")


def test_hoap3_methods_use_an_imperfect_model_by_default(result) -> None:
    """The refinement aimed at the query needs exact kinematics; the calibrated one does not."""
    from gpdmp.robot.redundancy import imperfect_hoap3

    gp = result.methods["gp"]
    fine, cal = result.methods["gp_refined"], result.methods["gp_calibrated"]
    assert result.settings["model"] == "hoap3 (imperfect model)"
    assert "imperfect model" in fine.label and "exact" not in fine.label
    model = imperfect_hoap3(0)
    assert result.settings["model_link_errors_m"] == model.link_errors_m
    # the model is off by millimetres: refining towards the query in it misses by that much
    q = np.array([d.positions[-1] for d in toy_demos(grid_targets())])
    model_error_mm = 1000 * np.linalg.norm(
        model.forward_kinematics(q) - ROBOT.forward_kinematics(q), axis=1
    )
    assert fine.heldout.mean_error_mm > 0.3 * model_error_mm.mean() > 1.0
    # aimed at the model's image of the target (learned from the demonstrations), the
    # model's error cancels: far better than both, scored with the true arm
    assert cal.heldout.mean_error_mm < 0.5 * gp.heldout.mean_error_mm
    assert cal.heldout.mean_error_mm < 0.5 * fine.heldout.mean_error_mm
    assert cal.loo.mean_error_mm < 0.5 * gp.loo.mean_error_mm
    assert cal.details["model"] == "hoap3 (imperfect model)"


def test_a_broken_skill_fails_the_bounds(demos, heldout) -> None:
    """Shuffled parameters (each query paired with another demonstration's movement)."""
    rng = np.random.default_rng(0)
    perm = rng.permutation(len(demos))
    broken = [
        Demonstration(d.positions, rate_hz=120.0, joint_names=d.joint_names, endpoint=e.endpoint)
        for d, e in zip([demos[i] for i in perm], demos, strict=True)
    ]
    r = evaluate_skill(
        broken, heldout=heldout, curve_sizes=(), refined=False, n_loo_check=0, nullspace=False
    )
    assert "gp_refined" not in r.methods
    assert r.gp.loo.mean_error_mm > 15.0 and r.gp.heldout.mean_error_mm > 15.0


def test_learning_curves_decrease_overall(result) -> None:
    assert set(result.curves) == {"grid", "random", "active"}
    for name, c in result.curves.items():
        assert c.n_demos.tolist() == [8, 20, 48], name
        assert c.mean_error_m[-1] < c.mean_error_m[0], name
        assert len(set(c.picked.tolist())) == 48
    # all orders end with the same demonstrations, hence the same skill
    last = {round(float(c.mean_error_m[-1]), 9) for c in result.curves.values()}
    assert len(last) == 1
    # the active curve starts from the random order's first demonstrations
    assert result.curves["active"].mean_error_m[0] == result.curves["random"].mean_error_m[0]


def test_to_dict_is_json_with_units_in_keys(result) -> None:
    d = json.loads(json.dumps(result.to_dict()))
    gp = d["methods"]["gp"]
    assert gp["loo"]["mean_error_mm"] == pytest.approx(result.gp.loo.mean_error_mm)
    assert gp["heldout"]["n"] == 12
    assert len(gp["loo_errors_mm"]) == 48
    assert d["learning_curves"]["random"]["n_demos"] == [8, 20, 48]
    assert "mean_error_mm" in d["learning_curves"]["active"]
    assert d["settings"]["shared_gp_backend"] in ("scikit-learn", "gpdmp")
    assert d["settings"]["gp_loo_check"]["n_points"] == 3
    assert d["settings"]["heldout_selection"] == {"source": "given"}
    assert d["methods"]["gp_refined"]["heldout"]["n"] == 12
    assert set(d["timing_s"]) >= {"total", "gp", "baselines", "learning_curve"}
    table = result.table()
    for word in (
        "nearest demonstration",
        "locally weighted",
        "shared kernel",
        "kinematic refinement",
        "active",
        "LOO",
    ):
        assert word in table
    assert f"{result.gp.loo.mean_error_mm:.2f}" in table


def test_gp_closed_form_loo_equals_explicit_refit_for_zero_mean(demos) -> None:
    dmps = [DMP.fit(d.positions, 1 / 120, 25) for d in demos]
    ends = np.stack([d.endpoint for d in demos])
    skill = Skill.from_dmps(ends, dmps, gp_options={"mean": "zero", "n_restarts": 0})
    idx = [0, 17, 47]
    closed = skill.gp.loo().mean[idx]
    explicit = explicit_gp_loo(skill, idx)
    np.testing.assert_allclose(explicit, closed, rtol=1e-7, atol=1e-9)
    # and the explicit refit really leaves the point out: it is not the fit at that point
    fitted = skill.gp.predict(ends[idx])
    assert np.max(np.abs(fitted - explicit)) > 1e-6


def test_evaluate_uses_closed_form_only_where_exact(demos, heldout) -> None:
    r = evaluate_skill(
        demos[:20], heldout=heldout[:3], curve_sizes=(), gp_options={"mean": "zero"}, n_loo_check=2
    )
    assert r.gp.details["loo"].startswith("closed form")
    assert r.settings["gp_loo_check"]["max_difference_mm"] < 1e-6
    assert r.curves == {}
    r = evaluate_skill(demos[:20], heldout=heldout[:3], curve_sizes=(), n_loo_check=2)
    assert r.gp.details["loo"].startswith("explicit")


def test_reach_errors_of_a_demonstration_replay_and_a_wrong_goal(demos) -> None:
    d = demos[5]
    dmp = DMP.fit(d.positions, 1 / d.rate_hz, 25)
    e = reach_errors([dmp], d.endpoint[None], ROBOT)
    assert e.shape == (1,) and e[0] < 1e-3  # the replay ends on the endpoint (< 1 mm)
    moved = dmp.with_params(goal=dmp.goal + np.array([0.05, 0.0, 0.0, 0.0]))
    e2 = reach_errors([moved], d.endpoint[None], ROBOT)[0]
    expect = np.linalg.norm(ROBOT.forward_kinematics(moved.goal) - d.endpoint)
    assert e2 == pytest.approx(expect, abs=1e-3)
    assert e2 > 5e-3
    with pytest.raises(SkillError):
        reach_errors([dmp, dmp], d.endpoint[None], ROBOT)


def test_nearest_demonstration_leaves_itself_out() -> None:
    q = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.1, 0, 0]])
    dmps = [DMP(np.zeros(1), np.array([float(i)]), 1.0, np.zeros((3, 1))) for i in range(3)]
    near = NearestDemonstration(q, dmps)
    assert [float(d.goal[0]) for d in near.loo()] == [1.0, 0.0, 1.0]
    assert [float(d.goal[0]) for d in near.predict([[0.09, 0, 0], [0.0, 0, 0]])] == [2.0, 0.0]


def test_lwr_is_exact_on_linear_fields_and_leaves_the_point_out() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.1, 0.1, size=(40, 3))
    a = np.array([[1.0, -2.0], [0.5, 0.0], [3.0, 1.0]])
    p = x @ a + np.array([0.2, -0.1])
    lwr = LocallyWeightedRegression(x, p, ridge=0.0)
    assert lwr.bandwidth_m in lwr.scores
    np.testing.assert_allclose(lwr.loo(), p, atol=1e-8)
    np.testing.assert_allclose(lwr.predict([[0.0, 0.0, 0.0]]), [[0.2, -0.1]], atol=1e-8)
    # an outlier at point 3 does not influence its own leave-one-out prediction
    bad = p.copy()
    bad[3] += 100.0
    out = LocallyWeightedRegression(x, bad, bandwidth_m=0.05, ridge=0.0).loo()
    np.testing.assert_allclose(out[3], p[3], atol=1e-6)
    assert np.abs(out[4] - p[4]).max() > 1e-6  # ... but its neighbours'
    with pytest.raises(SkillError):
        LocallyWeightedRegression(x, p, bandwidth_m=-1.0)


def test_shared_kernel_gp_backends_and_loo(demos) -> None:
    x = np.stack([d.endpoint for d in demos])
    y = np.stack([d.positions[-1] for d in demos])
    for backend in ("gpdmp", "scikit-learn"):
        s = SharedKernelGP(x, y, backend=backend, n_restarts=0)
        assert s.backend == backend and backend.split("-")[0] in s.label
        pred = s.predict(x[:3])
        assert pred.shape == (3, 4)
        loo = s.loo()
        explicit = s.loo_explicit([0, 20])
        # the closed form holds the output normalisation at its full-data value
        np.testing.assert_allclose(loo[[0, 20]], explicit, atol=0.02 * float(y.std()))
        assert np.abs(loo - y).mean() > np.abs(s.predict(x) - y).mean()
    with pytest.raises(SkillError):
        SharedKernelGP(x, y, backend="GPy")


def test_shared_kernel_gp_falls_back_to_gpdmp_and_says_so(demos, monkeypatch) -> None:
    import gpdmp.apps.evaluation.baselines as ev

    monkeypatch.setattr(ev, "_sklearn_available", lambda: False)
    x = np.stack([d.endpoint for d in demos])
    y = np.stack([d.positions[-1] for d in demos])
    s = SharedKernelGP(x, y, n_restarts=0)
    assert s.backend == "gpdmp" and s.fallback
    assert "not installed" in s.label and "not installed" in s.describe()["note"]
    assert s.predict(x[:2]).shape == (2, 4)


def test_learning_curve_active_picks_from_the_pool(demos, heldout) -> None:
    dmps = [DMP.fit(d.positions, 1 / 120, 25) for d in demos]
    q = np.stack([d.endpoint for d in demos])
    hq = np.stack([d.endpoint for d in heldout])
    c = learning_curve(
        q,
        dmps,
        hq,
        hq,
        ROBOT,
        order="active",
        sizes=(6, 10),
        seed=3,
        skill_options={"gp_options": {"n_restarts": 0}},
    )
    assert c.n_demos.tolist() == [6, 10]
    assert len(c.picked) == 10 and len(set(c.picked.tolist())) == 10
    start = np.random.default_rng(3).permutation(len(q))[:6]
    assert c.picked[:6].tolist() == start.tolist()
    assert np.all(c.mean_error_m > 0) and np.all(c.median_error_m <= c.max_error_m)
    ivr = learning_curve(
        q,
        dmps,
        hq,
        hq,
        ROBOT,
        order="active_ivr",
        sizes=(6, 10),
        seed=3,
        skill_options={"gp_options": {"n_restarts": 0}},
    )
    assert ivr.picked[:6].tolist() == start.tolist() and len(set(ivr.picked.tolist())) == 10
    assert ivr.mean_error_m[0] == c.mean_error_m[0]
    with pytest.raises(SkillError, match="order"):
        learning_curve(q, dmps, hq, hq, ROBOT, order="sideways")


def test_integrated_variance_picks_where_the_reference_is(demos) -> None:
    skill = Skill.from_demonstrations(demos[:12], gp_options={"n_restarts": 0})
    rng = np.random.default_rng(5)
    cand = rng.uniform(LO - 0.03, HI + 0.03, size=(30, 3))
    far = np.argmax(np.min(np.linalg.norm(cand[:, None] - skill.queries[None], axis=-1), axis=1))
    # all the reference mass next to one candidate: that candidate reduces it most
    ref = cand[far] + rng.normal(0.0, 0.002, size=(30, 3))
    idx = integrated_variance_picks(skill, cand, ref, 3)
    assert idx[0] == far and len(set(idx.tolist())) == 3
    # the greedy picks are those of the brute force: fantasize each candidate in a
    # copy of the GP and measure the drop of the variance summed over the reference
    # (here the candidates themselves, close enough to be correlated)
    cand = HI + rng.uniform(-0.02, 0.01, size=(25, 3))
    gp = copy.deepcopy(skill.gp)
    cols = [c[0] for c in gp.group_columns.values()]
    prior = gp.predict(np.full((1, 3), 100.0), return_std=True)[1][0, cols] ** 2
    picks = []
    for _ in range(3):
        before = gp.predict(cand, return_std=True)[1][:, cols] ** 2
        drop = []
        for c in cand:
            trial = copy.deepcopy(gp).add(c[None], gp.predict(c[None]))
            after = trial.predict(cand, return_std=True)[1][:, cols] ** 2
            drop.append(np.mean(np.sum(before - after, axis=0) / prior))
        drop = np.array(drop)
        drop[picks] = -np.inf
        picks.append(int(np.argmax(drop)))
        gp.add(cand[picks[-1]][None], gp.predict(cand[picks[-1]][None]))
    assert integrated_variance_picks(skill, cand, cand, 3).tolist() == picks
    assert integrated_variance_picks(skill, cand, ref, 0).shape == (0,)


def test_heldout_draw_rejects_and_counts_unreachable_points() -> None:
    from gpdmp.learning.workspace import Workspace
    from gpdmp.teach.hoap3 import reach_postures

    # an envelope reaching beyond the arm (upper arm + forearm + hand are about 0.3 m):
    # a cloud from the body out to 40 cm in front
    rng = np.random.default_rng(0)
    pts = rng.uniform([0.0, -0.35, -0.1], [0.40, 0.05, 0.3], size=(200, 3))
    ws = Workspace.fit(pts, n_ellipsoids=1)
    draw = draw_heldout_targets(ws, 10, seed=1)
    assert draw.targets_m.shape == (10, 3)
    assert draw.n_unreachable > 0  # this envelope holds points beyond the arm's reach
    q = reach_postures(ROBOT, draw.targets_m)
    assert np.all(np.isfinite(q))  # every kept target is reachable within the joint ranges
    d = draw.to_dict()
    assert d["kept"] == 10 and d["candidates"] >= 10 + d["unreachable"] + d["not_visible"]
    assert 0 < d["unreachable_fraction"] < 1


def test_heldout_demonstrations_are_inside_reachable_and_off_the_grid(demos) -> None:
    skill = Skill.from_demonstrations(demos, gp_options={"n_restarts": 0})
    train = skill.queries
    held = heldout_demonstrations(skill.workspace, 3, seed=4, exclude_m=train, min_distance_m=0.01)
    assert 1 <= len(held) <= 3
    for d in held:
        target = np.asarray(d.metadata["target_m"])
        assert skill.workspace.contains(target)
        assert np.min(np.linalg.norm(train - target, axis=1)) >= 0.01
        hand = ROBOT.forward_kinematics(d.positions[-1])
        np.testing.assert_allclose(hand, d.endpoint, atol=1e-9)
        assert np.linalg.norm(d.endpoint - target) < 0.02  # the teacher's placement error


def test_error_stats_and_bad_input(demos) -> None:
    s = ErrorStats.of([0.001, 0.002, 0.006])
    assert (s.n, s.mean_error_mm, s.median_error_mm, s.max_error_mm) == (3, 3.0, 2.0, 6.0)
    assert ErrorStats.of([]).to_dict()["mean_error_mm"] is None
    with pytest.raises(SkillError, match="at least 4"):
        evaluate_skill(demos[:3])
    with pytest.raises(SkillError, match="query"):
        evaluate_skill(demos, query="elbow")
    with pytest.raises(SkillError, match="gp_loo"):
        evaluate_skill(demos, gp_loo="sometimes")
    with pytest.raises(SkillError, match="camera_endpoint"):
        evaluate_skill(demos, query="camera_endpoint", n_heldout=0, curve_sizes=())


@pytest.mark.slow
def test_cli_evaluate_writes_table_figures_and_json(tmp_path, demos) -> None:
    from dataclasses import replace

    from click.testing import CliRunner

    from gpdmp.apps.cli import main
    from gpdmp.learning.database import MovementDatabase

    db_path = tmp_path / "demos.db"
    shift = np.array([0.03, -0.02, 0.01])  # a camera bias: the skill learns from where it is seen
    with MovementDatabase.create(db_path) as db:
        db.add_many([replace(d, camera_endpoint=d.endpoint + shift) for d in demos[:30]])
    runner = CliRunner()
    out = tmp_path / "out"
    res = runner.invoke(
        main,
        [
            "evaluate",
            "--db",
            str(db_path),
            "--out",
            str(out),
            "--quick",
            "--no-curve",
            "--heldout",
            "4",
        ],
    )
    assert res.exit_code == 0, res.output
    assert "nearest demonstration" in res.output and "LOO" in res.output
    data = json.loads((out / "evaluation.json").read_text())
    assert data["settings"]["n_demos"] == 30 and data["settings"]["n_heldout"] == 4
    assert (
        data["methods"]["gp"]["loo"]["mean_error_mm"]
        < data["methods"]["nearest"]["loo"]["mean_error_mm"]
    )
    for name in ("fig2_demonstrations.png", "fig4_workspace.png"):
        assert (out / name).stat().st_size > 10_000
    assert not (out / "learning_curve.png").exists()
    # --camera: learned from the camera-seen endpoints, errors against the true ones
    res = runner.invoke(
        main, ["evaluate", "--db", str(db_path), "--out", str(out), "--camera", "--no-curve"]
    )
    assert res.exit_code == 0, res.output
    data = json.loads((out / "evaluation.json").read_text())
    assert data["settings"]["query"] == "camera_endpoint"
    assert data["methods"]["gp"]["loo"]["mean_error_mm"] < 15.0  # the bias cancels out
    assert (out / "fig7_camera_shift.png").stat().st_size > 10_000
    res = runner.invoke(main, ["evaluate", "--db", str(tmp_path / "missing.db")])
    assert res.exit_code == 2 and "error:" in res.output


# ----------------------------------------------------------------------------- the registry
def test_a_registered_method_is_evaluated_without_editing_evaluate_skill(
    demos, heldout, monkeypatch
) -> None:
    """One class in the registry: a row scored like every other, in the table and the JSON."""
    import gpdmp.apps.evaluation.methods as registry
    from gpdmp.apps.evaluation import (
        EvaluationMethod,
        EvaluationOptions,
        Fitted,
        register_method,
        registered_methods,
    )

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))  # restored afterwards
    first = DMP.fit(demos[0].positions, 1 / 120, 25)

    class FirstDemonstration(Fitted):  # plays demonstration 0 whatever the query
        def loo(self):
            return [first] * len(demos)

        def predict(self, queries_m):
            return [first] * len(queries_m)

    @register_method
    class AlwaysFirst(EvaluationMethod):
        name = "always_first"

        def fit(self, data):
            assert len(data.dmps) == len(demos) and data.queries_m.shape == (len(demos), 3)
            return FirstDemonstration("always the first demonstration", {"index": 0})

    assert registered_methods()[-1] == "always_first"
    options = EvaluationOptions(heldout=heldout[:3], curve_sizes=(), n_loo_check=0)
    r = evaluate_skill(demos, options, methods=("nearest", "always_first"))
    assert list(r.methods) == ["gp", "nearest", "always_first"]
    row = r.methods["always_first"]
    ends = np.stack([d.endpoint for d in demos])
    np.testing.assert_array_equal(row.loo_error_m, reach_errors([first] * len(demos), ends, ROBOT))
    truth = np.stack([d.endpoint for d in heldout[:3]])
    np.testing.assert_array_equal(row.heldout_error_m, reach_errors([first] * 3, truth, ROBOT))
    assert row.loo.mean_error_mm > r.methods["nearest"].loo.mean_error_mm
    assert "always the first demonstration" in r.table()
    assert r.to_dict()["methods"]["always_first"]["details"] == {"index": 0}
    with pytest.raises(SkillError, match="already registered"):
        register_method(AlwaysFirst)
    with pytest.raises(SkillError, match="unknown method 'magic'"):
        evaluate_skill(demos, options, methods=("magic",))


# ----------------------------------------------------------------------------- any arm
@pytest.fixture(scope="module")
def six_arm_result():
    from arms import six_joint_arm

    from gpdmp.teach.arm import ArmTeachingConfig, heldout_teacher, teach_arm_set

    arm = six_joint_arm()
    cfg = ArmTeachingConfig(plate_rows=4, plate_columns=4, n_plates=3, side_depths=0)
    taught = teach_arm_set(arm, cfg, seed=0)
    model = arm.perturbed(1)  # the methods' kinematic model: not the arm that scores them
    result = evaluate_skill(
        taught.demonstrations,
        kinematics=arm,
        model_kinematics=model,
        heldout_teacher=heldout_teacher(arm, result=taught),
        n_heldout=10,
        curve_sizes=(),
        n_loo_check=0,
        gp_options={"mean": "constant", "n_restarts": 1},
    )
    return arm, model, taught, result


def test_evaluation_for_any_arm_scores_with_the_arm_and_uses_the_model(six_arm_result) -> None:
    arm, model, taught, r = six_arm_result
    assert list(r.methods) == [
        "gp",
        "gp_refined",
        "gp_calibrated",
        "gp_canonical",
        "gp_canonical_calibrated",
        "nearest",
        "lwr",
        "shared_gp",
    ]
    n = len(taught.demonstrations)
    for m in r.methods.values():
        assert m.loo_error_m.shape == (n,) and m.heldout_error_m.shape == (10,)
        assert np.all(np.isfinite(m.heldout_error_m))
    assert r.settings["robot"] == arm.name and r.settings["model"] == model.name
    assert "gpdmp.teach.arm" in r.settings["heldout_selection"]["source"]
    # the held-out targets lie in the arm's plate region, not the HOAP-3's
    frame = taught.plate
    depth = r.heldout_targets_m @ frame.normal
    assert np.all(
        (depth >= min(frame.distances_m) - 1e-9) & (depth <= max(frame.distances_m) + 1e-9)
    )
    # the model's millimetres of error show in the naive refinement (it aims the model
    # at the target) and cancel in the calibrated one (aimed at the model's image of it)
    model_err = np.linalg.norm(
        model.forward_kinematics(taught.selection.posture_rad[taught.selection.kept_index])
        - arm.forward_kinematics(taught.selection.posture_rad[taught.selection.kept_index]),
        axis=1,
    ).mean()
    assert model_err > 3e-3
    naive, calib = r.methods["gp_refined"], r.methods["gp_calibrated"]
    assert naive.heldout.mean_error_mm > 0.5 * model_err * 1000
    assert calib.heldout.mean_error_mm < 0.3 * naive.heldout.mean_error_mm
    assert r.methods["gp_canonical_calibrated"].heldout.mean_error_mm < 3.0
    assert "model's image of the target" in r.table()


def test_evaluation_refuses_held_out_targets_for_an_unknown_arm(six_arm_result) -> None:
    arm, _, taught, _ = six_arm_result

    class FKOnly:  # forward kinematics and a Jacobian, but no limits or initial posture
        def forward_kinematics(self, q):
            return arm.forward_kinematics(q)

        def jacobian(self, q):
            return arm.jacobian(q)

    with pytest.raises(SkillError, match="heldout_teacher"):
        evaluate_skill(
            taught.demonstrations[:12], kinematics=FKOnly(), curve_sizes=(), n_loo_check=0
        )


def test_hand_paths_use_the_given_arm(six_arm_result) -> None:
    from gpdmp.apps.evaluation import hand_paths

    arm, _, taught, _ = six_arm_result
    paths = hand_paths(taught.demonstrations[:3], kinematics=arm)
    for p, d in zip(paths, taught.demonstrations[:3], strict=True):
        assert p.shape == (len(d.positions), 3)
        np.testing.assert_allclose(p[-1], d.endpoint)


# ----------------------------------------------------------------------------- sensitivity
def test_swivel_sweep_tiny_measures_every_method_and_round_trips() -> None:
    from gpdmp.apps.evaluation import SweepResult, swivel_sweep
    from gpdmp.teach.hoap3 import TeachingConfig

    small = TeachingConfig(
        plate_distances_m=(0.12, 0.15),
        plate_rows=3,
        plate_columns=3,
        plate_center_yz_m=(-0.186, 0.10),
        side_x_m=(),
        side_y_m=(),
        side_z_m=(),
    )
    calls = []
    r = swivel_sweep(
        (0, 15),
        (0,),
        base=small,
        methods=("gp", "gp_calibrated", "nearest"),
        n_heldout=4,
        progress=lambda d, n: calls.append((d, n)),
        n_loo_check=0,
        shared_backend="gpdmp",
    )
    assert calls == [(1, 2), (2, 2)]
    assert r.loo_mean_mm.shape == (2, 1, 3) and np.all(np.isfinite(r.loo_mean_mm))
    assert np.all(np.isfinite(r.heldout_mean_mm)) and np.all(r.heldout_mean_mm > 0)
    # a jitter of 15 degrees costs the pure GP (it regresses the goals as demonstrated)
    assert r.loo_mean_mm[1, 0, 0] > r.loo_mean_mm[0, 0, 0]
    table = r.table()
    assert table.count("\n") == 3 and "| 15 deg |" in table and "GP (paper's method)" in table
    assert f"{r.loo_mean_mm[1, 0, 0]:.1f} / {r.heldout_mean_mm[1, 0, 0]:.1f}" in table
    d = json.loads(json.dumps(r.to_dict()))
    assert "swivel_jitter_rad" not in d["settings"]["teacher"]
    back = SweepResult.from_dict(d)
    assert back.table() == table
    assert back.summary()["gp"]["15"]["loo_mean_mm"] == pytest.approx(
        r.loo_mean_mm[1, 0, 0], abs=1e-4
    )
    with pytest.raises(SkillError, match="format"):
        SweepResult.from_dict({"jitters_deg": [0]})
    d["loo_mean_mm"] = [[1.0]]
    with pytest.raises(SkillError, match="shape"):
        SweepResult.from_dict(d)
    for bad in ({"jitters_deg": ()}, {"jitters_deg": (-1,)}, {"seeds": (-1,)},
                {"methods": ("magic",)}, {"n_heldout": 0}):  # fmt: skip
        with pytest.raises(SkillError):
            swivel_sweep(**bad)
