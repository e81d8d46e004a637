"""Tests of the reaching skill: GP from targets to DMP parameters, workspace, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from gpdmp.apps.cli import main
from gpdmp.core.dmp import DMP
from gpdmp.errors import OutsideWorkspaceError, SkillError, UncertainQueryError
from gpdmp.learning.database import Demonstration, MovementDatabase
from gpdmp.learning.skill import (
    ParameterLayout,
    Skill,
    _build_dmp,
    loo_reach_error,
    reach_error,
    refine_goals,
)
from gpdmp.robot.hoap3 import HOAP3

RATE = 120.0
ROBOT = HOAP3()


# ----------------------------------------------------------------------------- data
def goal_postures(n_pitch: int = 5, n_roll: int = 3, n_elbow: int = 4) -> np.ndarray:
    """Final postures on a grid of shoulder pitch x roll x elbow (rad), yaw a smooth function.

    The endpoints (their forward kinematics) then cover about 15 x 20 x 25 cm and
    the endpoint -> posture map is smooth, as with a consistent teacher.
    """
    p, r, e = np.meshgrid(
        np.linspace(0.6, 1.5, n_pitch),
        np.linspace(-0.45, -0.15, n_roll),
        np.linspace(-1.9, -1.2, n_elbow),
        indexing="ij",
    )
    yaw = 0.3 * (p - 1.0) + 0.2 * (e + 1.5)
    return np.stack([p, r, yaw, e], axis=-1).reshape(-1, 4)


def make_demos(
    goals: np.ndarray, seed: int = 0, noise_rad: float = 3e-4, shape_jitter: float = 0.05
) -> list[Demonstration]:
    """Minimum-jerk joint paths with a bump from the common initial posture, 120 Hz.

    Per demonstration: duration grows with the joint distance (2 % jitter), the
    bump's amplitude varies by ``shape_jitter``, white encoder noise ``noise_rad``;
    the endpoint is the forward kinematics of the recorded final angles (as the
    paper computed it).
    """
    rng = np.random.default_rng(seed)
    q_init = np.asarray(ROBOT.initial_posture_rad)
    demos = []
    for q_goal in np.asarray(goals, dtype=float):
        dur = 0.8 + 0.5 * np.linalg.norm(q_goal - q_init) * (1 + 0.02 * rng.normal())
        t = np.arange(round(dur * RATE) + 1) / RATE
        s = (t / t[-1])[:, None]
        mj = 10 * s**3 - 15 * s**4 + 6 * s**5
        bump = (
            0.1
            * np.sin(np.pi * s) ** 2
            * np.array([0.3, -0.5, 0.4, -0.6])
            * (1 + shape_jitter * rng.normal())
        )
        q = q_init + (q_goal - q_init) * mj + bump + rng.normal(scale=noise_rad, size=(len(t), 4))
        demos.append(
            Demonstration(
                q,
                rate_hz=RATE,
                joint_names=ROBOT.joint_names,
                endpoint=ROBOT.forward_kinematics(q[-1]),
                camera_endpoint=ROBOT.forward_kinematics(q[-1]) + np.array([0.01, -0.02, 0.03]),
            )
        )
    return demos


@pytest.fixture(scope="module")
def demos() -> list[Demonstration]:
    return make_demos(goal_postures())


@pytest.fixture(scope="module")
def skill(demos: list[Demonstration]) -> Skill:
    return Skill.from_demonstrations(demos)


def resample(y: np.ndarray, n: int = 200) -> np.ndarray:
    """A trajectory (T, D) on n points of normalized time."""
    s = np.linspace(0.0, 1.0, len(y))
    u = np.linspace(0.0, 1.0, n)
    return np.column_stack([np.interp(u, s, y[:, j]) for j in range(y.shape[1])])


# ----------------------------------------------------------------------------- layout
def test_layout_is_the_papers_105_columns(skill: Skill, demos: list[Demonstration]) -> None:
    lay = skill.layout
    assert lay.n_params == 105 and skill.parameters.shape == (len(demos), 105)
    groups = lay.groups()
    assert list(groups) == [
        "goal",
        "weights_shoulder_pitch",
        "weights_shoulder_roll",
        "weights_shoulder_yaw",
        "weights_elbow",
        "duration",
    ]
    assert sorted(c for cols in groups.values() for c in cols) == list(range(105))
    assert set(skill.gp.group_columns) == set(groups)
    dmp = DMP.fit(demos[3].positions, 1 / RATE, 25)
    goal, weights, duration = lay.unpack(lay.pack(dmp))
    np.testing.assert_array_equal(goal, dmp.goal)
    np.testing.assert_array_equal(weights, dmp.weights)
    assert duration == dmp.duration
    np.testing.assert_array_equal(weights[:, 2], lay.pack(dmp)[lay.weight_columns(2)])


def test_fast_dmp_equals_validated_constructor(skill: Skill) -> None:
    answer = skill.query(skill.queries[5])
    fast = answer.dmp
    slow = DMP(
        y0=fast.y0,
        goal=np.array(fast.goal),
        duration=fast.duration,
        weights=np.array(fast.weights),
        alpha_z=fast.alpha_z,
        beta_z=fast.beta_z,
        alpha_x=fast.alpha_x,
        integrator=fast.integrator,
    )
    assert fast == slow
    np.testing.assert_array_equal(fast.rollout(1 / RATE), slow.rollout(1 / RATE))
    assert not fast.goal.flags.writeable and not fast.weights.flags.writeable
    with pytest.raises(SkillError, match="duration"):
        _build_dmp(fast, fast.goal, fast.weights, -0.5)


# ----------------------------------------------------------------------------- queries
def test_query_at_training_target_reproduces_demonstration(
    skill: Skill, demos: list[Demonstration]
) -> None:
    ends = skill.queries
    rms_all = []
    for i in (0, 17, 33, 59):
        demo = demos[i]
        answer = skill.query(demo.endpoint)
        # final joint angles: within 5 mrad of the recorded ones (noise is 0.3 mrad)
        assert np.abs(answer.goal - demo.positions[-1]).max() < 5e-3
        assert abs(answer.duration_s - demo.duration) < 0.05
        times, traj = skill.trajectory(demo.endpoint, rate=RATE)
        np.testing.assert_allclose(np.diff(times), 1 / RATE, atol=1e-12)
        np.testing.assert_allclose(traj[0], skill.start_rad, atol=1e-12)
        # the shape: the GP smooths the per-demonstration variation (5 % of the bump)
        rms = np.sqrt(np.mean((resample(traj) - resample(demo.positions)) ** 2))
        assert rms < 0.03, f"demo {i}: trajectory RMS {rms:.2e} rad"
        rms_all.append(rms)
        # ... while the movement to the farthest demonstrated target is far off
        other = int(np.argmax(np.linalg.norm(ends - demo.endpoint, axis=1)))
        _, wrong = skill.trajectory(ends[other], rate=RATE)
        assert np.sqrt(np.mean((resample(wrong) - resample(demo.positions)) ** 2)) > 10 * rms
    assert np.mean(rms_all) < 0.015


def test_query_reports_deviations(skill: Skill) -> None:
    a = skill.query(skill.queries[10])
    assert a.goal_std_rad.shape == (4,) and a.weights_std.shape == (25, 4)
    assert np.isfinite(a.duration_std_s) and a.duration_std_s >= 0
    assert a.inside
    # deviations grow away from the data
    centre = skill.queries.mean(axis=0)
    far = skill.query(centre + np.array([0.0, 0.0, 0.3]), extrapolate=True)
    assert not far.inside
    assert far.goal_std_rad.max() > 5 * a.goal_std_rad.max()
    d = a.to_dict()
    json.dumps(d)
    assert d["goal_rad"] == a.goal.tolist() and len(d["goal_std_rad"]) == 4


def test_batch_equals_single_queries(skill: Skill) -> None:
    targets = skill.workspace.sample(12, seed=4)
    batch = skill.query_batch(targets)
    assert len(batch) == 12
    for i in range(12):
        one = skill.query(targets[i])
        np.testing.assert_allclose(batch.goals_rad[i], one.goal, rtol=0, atol=1e-10)
        np.testing.assert_allclose(batch.weights[i], one.dmp.weights, rtol=0, atol=1e-9)
        np.testing.assert_allclose(batch.goal_std_rad[i], one.goal_std_rad, atol=1e-10)
        assert abs(batch.durations_s[i] - one.duration_s) < 1e-10
        assert batch[i].dmp == batch.dmp(i)
    via_query = skill.query(targets)
    np.testing.assert_array_equal(via_query.goals_rad, batch.goals_rad)


def test_outside_workspace_is_refused(skill: Skill) -> None:
    far = skill.queries.mean(axis=0) + np.array([0.0, 0.0, 0.4])
    assert not skill.contains(far)
    with pytest.raises(OutsideWorkspaceError, match="outside the learned workspace"):
        skill.query(far)
    with pytest.raises(OutsideWorkspaceError):
        skill.trajectory(far)
    with pytest.raises(OutsideWorkspaceError, match="1 of 3"):
        skill.query_batch(np.vstack([skill.queries[:2], far]))
    answer = skill.query(far, extrapolate=True)
    assert not answer.inside and np.all(np.isfinite(answer.goal))
    batch = skill.query_batch(np.vstack([skill.queries[:2], far]), extrapolate=True)
    np.testing.assert_array_equal(batch.inside, [True, True, False])


def test_uncertain_query_is_refused(skill: Skill) -> None:
    x = skill.queries[0]
    std = skill.query(x).goal_std_rad.max()
    with pytest.raises(UncertainQueryError, match="above the threshold"):
        skill.query(x, max_std=0.5 * std)
    assert skill.query(x, max_std=0.5 * std, extrapolate=True).goal_std_rad.max() == std
    # the default threshold is relative to the prior deviation of each goal angle
    prior = skill.goal_prior_std_rad
    assert prior.shape == (4,) and np.all(prior > 5 * skill.query(x).goal_std_rad)
    strict = skill.copy()
    strict.max_relative_std = 0.5 * float(np.min(skill.query(x).goal_std_rad / prior))
    with pytest.raises(UncertainQueryError, match="goal angle"):
        strict.query(x)
    with pytest.raises(UncertainQueryError, match="3 of 3"):
        strict.query_batch(skill.queries[:3])
    strict.max_goal_std_rad = 10.0  # an absolute threshold wins over the relative one
    assert strict.query(x).inside
    # a threshold that would refuse (negative) or accept (NaN) everything is refused when set
    for bad in (-1.0, np.nan, 0.0):
        with pytest.raises(SkillError, match="positive and finite"):
            strict.max_relative_std = bad
        with pytest.raises(SkillError, match="positive and finite"):
            strict.max_goal_std_rad = bad
    assert strict.max_goal_std_rad == 10.0 and strict.query(x).inside


def test_start_posture_override(skill: Skill) -> None:
    start = skill.start_rad + 0.05
    _, traj = skill.trajectory(skill.queries[4], start=start)
    np.testing.assert_allclose(traj[0], start, atol=1e-12)
    assert np.abs(traj[-1] - skill.query(skill.queries[4]).goal).max() < 2e-3


def test_bad_queries(skill: Skill) -> None:
    with pytest.raises(SkillError, match="shape"):
        skill.query([0.1, 0.2])
    with pytest.raises(SkillError, match="NaN"):
        skill.query([0.1, np.nan, 0.2])
    with pytest.raises(SkillError, match="rate"):
        skill.trajectory(skill.queries[0], rate=0.0)
    with pytest.raises(SkillError, match="start"):
        skill.query(skill.queries[0], start=[0.0, 1.0])


# ----------------------------------------------------------------------------- accuracy
def test_reaching_error_small_and_a_broken_skill_fails(
    skill: Skill, demos: list[Demonstration]
) -> None:
    loo = loo_reach_error(skill, ROBOT) * 1000  # mm
    assert loo.shape == (len(demos),)
    assert np.mean(loo) < 2.0 and np.max(loo) < 10.0, (np.mean(loo), np.max(loo))
    held = skill.workspace.sample(40, seed=7)
    # keep the held-out targets the demonstrations surround (not the margin of the workspace)
    lo, hi = skill.queries.min(axis=0), skill.queries.max(axis=0)
    held = held[np.all((held > lo + 0.01) & (held < hi - 0.01), axis=1)]
    err = reach_error(skill, held, ROBOT) * 1000
    assert len(err) >= 10 and np.median(err) < 5.0, np.median(err)
    # the same GP on shuffled queries (a skill that pairs targets with the wrong movements)
    rng = np.random.default_rng(0)
    dmps = [DMP.fit(d.positions, 1 / RATE, 25) for d in demos]
    broken = Skill.from_dmps(skill.queries[rng.permutation(len(demos))], dmps)
    assert np.mean(loo_reach_error(broken, ROBOT)) * 1000 > 20.0
    # in-sample error is below the leave-one-out one
    train = reach_error(skill, skill.queries, ROBOT) * 1000
    assert np.mean(train) < np.mean(loo)


def test_camera_queries(demos: list[Demonstration]) -> None:
    sk = Skill.from_demonstrations(demos[:30], query="camera_endpoint", hyperparameters="shared")
    assert sk.query_kind == "camera_endpoint"
    np.testing.assert_allclose(sk.queries - sk.endpoints, np.tile([0.01, -0.02, 0.03], (30, 1)))
    # asked where the camera saw the hand, the skill reaches the true endpoint
    err = reach_error(sk, sk.queries[:5], ROBOT, true_positions=sk.endpoints[:5])
    assert np.all(err < 0.01)
    no_cam = [
        Demonstration(d.positions, joint_names=d.joint_names, endpoint=d.endpoint)
        for d in demos[:3]
    ]
    with pytest.raises(SkillError, match="camera_endpoint"):
        Skill.from_demonstrations(no_cam, query="camera_endpoint")


@pytest.mark.parametrize("mode", ["shared", "per_output"])
def test_other_hyperparameter_modes(demos: list[Demonstration], mode: str) -> None:
    sk = Skill.from_demonstrations(demos[::2], hyperparameters=mode, gp_options={"n_restarts": 0})
    expected = 1 if mode == "shared" else 105
    assert len(sk.gp.group_columns) == expected
    answer = sk.query(sk.queries[3], extrapolate=True)  # a noise-dominated fit may refuse
    assert np.abs(answer.goal - demos[6].positions[-1]).max() < 0.1
    # one kernel for all 105 outputs (scikit-learn's way) is less accurate than per group
    per_group = Skill.from_demonstrations(demos[::2], gp_options={"n_restarts": 0})
    if mode == "shared":
        assert np.mean(loo_reach_error(sk, ROBOT)) > np.mean(loo_reach_error(per_group, ROBOT))


# ----------------------------------------------------------------------------- learning
def test_incremental_add_equals_refactorization(demos: list[Demonstration]) -> None:
    first, rest = demos[:40], demos[40:]
    sk = Skill.from_demonstrations(first)
    hp_before = sk.gp.hyperparameters
    probe = np.vstack([sk.queries[:5], [d.endpoint for d in rest[:5]]])
    before = sk.query_batch(probe, extrapolate=True)
    sk.add(rest[0])
    assert sk.n_demos == 41
    sk.add_many(rest[1:])
    assert sk.n_demos == len(demos)
    assert sk.gp.hyperparameters == hp_before  # not refitted
    # the training data are those of a skill learned from all demonstrations at once
    full = Skill.from_demonstrations(demos)
    np.testing.assert_array_equal(sk.queries, full.queries)
    np.testing.assert_array_equal(sk.parameters, full.parameters)
    np.testing.assert_allclose(sk.start_rad, full.start_rad, atol=1e-15)
    assert sk.workspace.contains(sk.queries).all()
    inc = sk.query_batch(probe, extrapolate=True)
    sk.recompute()  # fresh Cholesky factors at the same hyperparameters
    ref = sk.query_batch(probe, extrapolate=True)
    np.testing.assert_allclose(inc.goals_rad, ref.goals_rad, rtol=0, atol=1e-9)
    np.testing.assert_allclose(inc.weights, ref.weights, rtol=0, atol=1e-9)
    np.testing.assert_allclose(inc.durations_s, ref.durations_s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(inc.goal_std_rad, ref.goal_std_rad, rtol=0, atol=1e-9)
    # learning the new demonstrations made their targets certain and accurate
    new = slice(5, 10)
    assert np.all(inc.goal_std_rad[new].max(axis=1) < before.goal_std_rad[new].max(axis=1))
    truth = np.stack([d.positions[-1] for d in rest[:5]])
    assert np.abs(inc.goals_rad[new] - truth).max() < np.abs(before.goals_rad[new] - truth).max()
    sk.refit()
    assert sk.gp.hyperparameters != hp_before


def test_active_learning_picks_high_variance_points_inside(skill: Skill) -> None:
    picks, idx = skill.suggest_targets(4, return_indices=True)
    grid = skill.workspace.grid(0.015)
    assert picks.shape == (4, 3) and skill.contains(picks).all()
    np.testing.assert_array_equal(grid[idx], picks)
    assert len(set(idx.tolist())) == 4
    # the score: posterior / prior variance, averaged over the GP groups
    _, std = skill.gp.predict(grid, return_std=True)
    _, prior = skill.gp.predict(skill.queries.mean(axis=0) + 100.0, return_std=True)
    rep = [c[0] for c in skill.gp.group_columns.values()]
    score = np.mean(std[:, rep] ** 2 / prior[rep] ** 2, axis=1)
    assert idx[0] == np.argmax(score)
    assert np.all(score[idx] >= np.quantile(score, 0.9))
    # fantasizing spreads the picks out: no two picks are neighbours on the grid
    dist = np.linalg.norm(picks[:, None] - picks[None], axis=2)
    assert dist[np.triu_indices(4, 1)].min() > 0.03
    # the goal-only score is available too
    goal_picks = skill.suggest_targets(2, groups=["goal"])
    assert skill.contains(goal_picks).all()
    with pytest.raises(SkillError, match="unknown GP groups"):
        skill.suggest_targets(1, groups=["elbow"])


def test_active_learning_fills_the_gap(demos: list[Demonstration]) -> None:
    # learn without the 6 demonstrations nearest the highest endpoint; offer every endpoint
    ends = np.stack([d.endpoint for d in demos])
    top = ends[np.argmax(ends[:, 2])]
    gap = np.argsort(np.linalg.norm(ends - top, axis=1))[:6]
    held = np.zeros(len(demos), dtype=bool)
    held[gap] = True
    sk = Skill.from_demonstrations([d for d, h in zip(demos, held, strict=True) if not h])
    _, idx = sk.suggest_targets(3, candidates=ends, return_indices=True)
    assert held[idx].all(), idx
    # ... where a random order picks 3 of the 6 held-out points with probability < 1e-3
    assert np.prod([(6 - k) / (len(demos) - k) for k in range(3)]) < 1e-3


# ----------------------------------------------------------------------------- persistence
def test_save_load_round_trip_exact(tmp_path, skill: Skill) -> None:
    path = skill.save(tmp_path / "skill")
    back = Skill.load(path)
    assert back.n_demos == skill.n_demos and back.joint_names == skill.joint_names
    for name in ("queries", "parameters", "starts", "endpoints", "start_rad"):
        np.testing.assert_array_equal(getattr(back, name), getattr(skill, name))
    probe = np.vstack([skill.queries[:3], skill.workspace.sample(10, seed=3)])
    a = skill.query_batch(probe)
    b = back.query_batch(probe)
    for name in ("goals_rad", "weights", "durations_s", "goal_std_rad", "weights_std"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    one = back.query(probe[4])
    assert one.dmp == skill.query(probe[4]).dmp
    assert back.template == skill.template
    assert back.gp.hyperparameters == skill.gp.hyperparameters
    np.testing.assert_array_equal(back.workspace.radii_m, skill.workspace.radii_m)
    # saving over an existing skill replaces it whole
    skill.save(path)
    assert Skill.load(path).n_demos == skill.n_demos


def test_save_refuses_foreign_folders_and_load_refuses_junk(tmp_path, skill: Skill) -> None:
    other = tmp_path / "photos"
    other.mkdir()
    (other / "cat.jpg").write_text("meow")
    with pytest.raises(SkillError, match="not a saved gpdmp skill"):
        skill.save(other)
    assert (other / "cat.jpg").read_text() == "meow"
    with pytest.raises(SkillError, match="not a saved gpdmp skill"):
        Skill.load(other)
    broken = skill.save(tmp_path / "broken")
    (broken / "gp.npz").write_bytes(b"not an npz")
    with pytest.raises(SkillError):
        Skill.load(broken)
    meta = json.loads((broken / "skill.json").read_text())
    meta["version"] = 99
    (broken / "skill.json").write_text(json.dumps(meta))
    with pytest.raises(SkillError, match="newer"):
        Skill.load(broken)


def test_from_database_and_bad_input(tmp_path, demos: list[Demonstration]) -> None:
    path = tmp_path / "demos.sqlite"
    with MovementDatabase(path) as db:
        db.add_many(demos[:12])
        sk = Skill.from_database(db, hyperparameters="shared")
    assert sk.n_demos == 12 and all(i is not None for i in sk.demo_ids)
    sk2 = Skill.from_database(str(path), hyperparameters="shared")
    np.testing.assert_array_equal(sk2.queries, sk.queries)
    with pytest.raises(SkillError, match="does not exist"):
        Skill.from_database(tmp_path / "nope.sqlite")
    with pytest.raises(SkillError, match="at least 2"):
        Skill.from_demonstrations(demos[:1])
    with pytest.raises(SkillError, match="query"):
        Skill.from_demonstrations(demos[:3], query="elbow")  # type: ignore[arg-type]
    with pytest.raises(SkillError, match="hyperparameters"):
        Skill.from_demonstrations(demos[:3], hyperparameters="per_joint")  # type: ignore[arg-type]
    with pytest.raises(SkillError, match="3 queries but 2"):
        Skill.from_dmps(np.zeros((3, 3)), [DMP.fit(d.positions, 1 / RATE, 25) for d in demos[:2]])
    with pytest.raises(SkillError):
        ParameterLayout(2, 25, ("a", "a"))


# ----------------------------------------------------------------------------- CLI
def test_cli_learn_and_query(tmp_path, demos: list[Demonstration]) -> None:
    db = tmp_path / "demos.sqlite"
    with MovementDatabase(db) as opened:
        opened.add_many(demos[::3])
    out = tmp_path / "skill"
    runner = CliRunner()
    res = runner.invoke(
        main, ["learn", "--db", str(db), "--out", str(out), "--hyperparameters", "shared"]
    )
    assert res.exit_code == 0, res.output
    assert "learned 20 demonstrations" in res.output
    sk = Skill.load(out)
    target = sk.queries[4]
    csv = tmp_path / "traj.csv"
    args = [
        "query",
        "--skill",
        str(out),
        "--target",
        *map(str, target),
        "--csv",
        str(csv),
        "--json",
    ]
    res = runner.invoke(main, args)
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    np.testing.assert_allclose(info["goal_rad"], sk.query(target).goal, atol=1e-12)
    assert info["inside_workspace"] is True and info["duration_s"] > 0
    lines = csv.read_text().splitlines()
    assert lines[0] == "time_s,shoulder_pitch_rad,shoulder_roll_rad,shoulder_yaw_rad,elbow_rad"
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    t, q = sk.trajectory(target, rate=120.0)
    np.testing.assert_allclose(data[:, 0], t, atol=1e-8)
    np.testing.assert_allclose(data[:, 1:], q, atol=1e-8)
    # a target outside the workspace: one error line, exit code 2; allowed with --extrapolate
    far = ["0.5", "0.5", "0.5"]
    res = runner.invoke(main, ["query", "--skill", str(out), "--target", *far])
    assert res.exit_code == 2 and "error:" in res.output and "outside" in res.output
    res = runner.invoke(main, ["query", "--skill", str(out), "--target", *far, "--extrapolate"])
    assert res.exit_code == 0 and "OUTSIDE" in res.output
    res = runner.invoke(
        main, ["learn", "--db", str(tmp_path / "missing.sqlite"), "--out", str(out)]
    )
    assert res.exit_code == 2 and "error:" in res.output


# ----------------------------------------------------------------------------- refinement
def jittered_demos(seed: int = 1, jitter_rad: float = 0.05, bias=None) -> list[Demonstration]:
    """Demonstrations whose redundancy (shoulder yaw) varies randomly from one to the next."""
    goals = goal_postures()
    goals[:, 2] += np.random.default_rng(seed).normal(0.0, jitter_rad, len(goals))
    demos = make_demos(goals, seed=seed)
    if bias is not None:
        demos = [
            Demonstration(
                d.positions,
                rate_hz=d.rate_hz,
                joint_names=d.joint_names,
                endpoint=d.endpoint,
                camera_endpoint=bias(d.endpoint),
            )
            for d in demos
        ]
    return demos


def test_fast_kinematics_path_matches() -> None:
    rng = np.random.default_rng(3)
    for q in rng.uniform(-1.5, 0.5, (10, 4)):
        hand, jac = ROBOT.forward_kinematics_and_jacobian(q)
        np.testing.assert_allclose(hand, ROBOT.forward_kinematics(q), atol=1e-14)
        np.testing.assert_allclose(jac, ROBOT.jacobian(q), atol=1e-14)


def test_refine_goals_minimal_norm_hits_target() -> None:
    g = np.array([0.9, -0.3, 0.1, -1.5])
    target = ROBOT.forward_kinematics(g) + np.array([0.004, -0.003, 0.002])
    new = refine_goals(ROBOT, g, target)
    assert np.linalg.norm(ROBOT.forward_kinematics(new) - target) < 1e-6
    # the correction lies in the row space of J: no motion along the redundancy
    jac = ROBOT.jacobian(g)
    null = np.eye(4) - np.linalg.pinv(jac) @ jac
    assert np.linalg.norm(null @ (new - g)) < 0.05 * np.linalg.norm(new - g)
    batch = refine_goals(ROBOT, np.stack([g, g]), np.stack([target, target]))
    np.testing.assert_allclose(batch[0], new, atol=1e-12)
    # an unreachable target (beyond the joint ranges): never worse than where it started
    far = np.array([[0.05, 0.10, 0.10], [0.45, -0.1, 0.1], [0.0, -0.4, -0.1]])
    for one in far:
        before = np.linalg.norm(ROBOT.forward_kinematics(g) - one)
        single = refine_goals(ROBOT, g, one, steps=3)
        assert np.linalg.norm(ROBOT.forward_kinematics(single) - one) <= before + 1e-12
        assert ROBOT.within_limits(single)
    many = refine_goals(ROBOT, np.broadcast_to(g, (3, 4)), far, steps=3)
    before = np.linalg.norm(ROBOT.forward_kinematics(g) - far, axis=1)
    assert np.all(np.linalg.norm(ROBOT.forward_kinematics(many) - far, axis=1) <= before + 1e-12)


def test_refinement_reduces_the_reaching_error() -> None:
    demos = jittered_demos()
    pure = Skill.from_demonstrations(demos)
    refined = Skill.from_demonstrations(demos, kinematics=ROBOT)
    assert not pure.refine and refined.refine and refined.endpoint_outputs
    e_pure = loo_reach_error(pure, ROBOT) * 1000
    e_ref = loo_reach_error(refined, ROBOT) * 1000
    np.testing.assert_allclose(
        loo_reach_error(refined, ROBOT, refine=False) * 1000, e_pure, atol=0.5
    )
    assert np.mean(e_pure) > 1.0  # the jitter hurts the pure GP ...
    assert np.mean(e_ref) < 0.2 * np.mean(e_pure)  # ... the refinement removes it
    # held-out targets (between the grid postures), and the single-query path agrees
    rng = np.random.default_rng(7)
    held = ROBOT.forward_kinematics(
        goal_postures()[rng.choice(60, 8)] + rng.normal(0, 0.05, (8, 4))
    )
    held = held[refined.contains(held)]
    assert len(held) >= 3
    assert np.mean(reach_error(refined, held, ROBOT)) < 0.3 * np.mean(
        reach_error(pure, held, ROBOT)
    )
    one = refined.query(held[0])
    assert one.refined
    np.testing.assert_allclose(one.goal, refined.query_batch(held[:1]).goals_rad[0], atol=1e-9)
    # asking a skill without kinematics to refine is a clear error
    with pytest.raises(SkillError, match="kinematic"):
        pure.query(held[0], refine=True)


def test_camera_trained_refinement_cancels_the_bias() -> None:
    # the cameras see every point scaled by 4 % about a point ahead and shifted 2 cm
    centre = np.array([0.1, -0.2, 0.1])

    def seen(p):
        return centre + 1.04 * (np.asarray(p) - centre) + np.array([0.02, -0.01, 0.015])

    demos = jittered_demos(seed=2, bias=seen)
    pure = Skill.from_demonstrations(demos, query="camera_endpoint")
    refined = Skill.from_demonstrations(demos, query="camera_endpoint", kinematics=ROBOT)
    rng = np.random.default_rng(8)
    truth = ROBOT.forward_kinematics(
        goal_postures()[rng.choice(60, 10)] + rng.normal(0, 0.04, (10, 4))
    )
    cams = seen(truth)
    keep = refined.contains(cams)
    truth, cams = truth[keep], cams[keep]
    assert len(truth) >= 4
    e_pure = reach_error(pure, cams, ROBOT, true_positions=truth)
    e_ref = reach_error(refined, cams, ROBOT, true_positions=truth)
    assert np.mean(e_ref) < 0.5 * np.mean(e_pure)
    assert np.mean(e_ref) < 1.5e-3
    # refining towards the camera-seen point instead would miss by the bias
    batch = refined.query_batch(cams)
    np.testing.assert_allclose(batch.endpoints_m, truth, atol=5e-3)
    assert np.min(np.linalg.norm(ROBOT.forward_kinematics(batch.goals_rad) - cams, axis=1)) > 0.015
    # a camera skill without the endpoint outputs cannot refine
    pure.kinematics = ROBOT
    with pytest.raises(SkillError, match="true endpoint"):
        pure.query_batch(cams, refine=True)


def test_refining_skill_save_load_and_add(tmp_path) -> None:
    demos = jittered_demos(seed=3)
    sk = Skill.from_demonstrations(demos[:-5], kinematics=ROBOT)
    target = sk.queries[3] + 0.002
    sk.save(tmp_path / "s")
    back = Skill.load(tmp_path / "s", kinematics=ROBOT)
    np.testing.assert_array_equal(back.query(target).goal, sk.query(target).goal)
    blind = Skill.load(tmp_path / "s")
    assert not blind.refine
    np.testing.assert_array_equal(blind.query(target).goal, sk.query(target, refine=False).goal)
    # incremental learning keeps the endpoint outputs in step
    n = sk.add_many(demos[-5:])
    assert n == len(demos) and sk.gp.n_outputs == sk.layout.n_params + 3
    assert np.linalg.norm(ROBOT.forward_kinematics(sk.query(target).goal) - target) < 1e-5
