"""Tests of the reaching controller (gpdmp.reach): its parts, its phases, its runs."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from gpdmp.core.dmp import DMP
from gpdmp.errors import OutsideWorkspaceError, ReachError
from gpdmp.reach import (
    AlphaBetaFilter,
    HeadCamera,
    KnownTargetEstimator,
    Phase,
    ReachConfig,
    ReachController,
    ReachLog,
    ReachTick,
    StereoEstimator,
    TargetPath,
)
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.robot.protocols import KinematicRobot

KIN = HOAP3()
Q0 = np.array(KIN.initial_posture_rad)
DT = 1.0 / 120.0
TARGET = np.array([0.20, -0.15, 0.05])
BOX = (np.array([0.12, -0.24, -0.04]), np.array([0.22, -0.04, 0.10]))


class IKSkill:
    """A test stand-in for gpdmp.learning.skill.Skill: IK goal + a DMP fitted to a min-jerk demo.

    The shape is a minimum-jerk joint path with a bump (in the spirit of the DMP
    notes' reference demonstration), so the goal error is ~0 (IK) and the controller's
    own contribution to the final error can be measured alone.
    """

    def __init__(self, offset_m=(0.0, 0.0, 0.0), duration_s: float = 1.2) -> None:
        self.offset = np.asarray(offset_m, dtype=float)
        self.duration_s = duration_s
        self.calls: list[np.ndarray] = []
        self._last = np.array(KIN.natural_posture_rad)

    def contains(self, p: np.ndarray) -> bool:
        return bool(np.all(p >= BOX[0]) and np.all(p <= BOX[1]))

    def goal(self, target: np.ndarray) -> np.ndarray:
        g = KIN.inverse_kinematics(np.asarray(target) + self.offset, q_start=self._last)
        self._last = g
        return g

    def query(self, target: np.ndarray) -> DMP:
        target = np.asarray(target, dtype=float)
        if not self.contains(target):
            raise OutsideWorkspaceError(f"target {target} outside the test box")
        self.calls.append(target.copy())
        g = self.goal(target)
        n = round(self.duration_s / DT) + 1
        s = np.linspace(0.0, 1.0, n)[:, None]
        mj = 10 * s**3 - 15 * s**4 + 6 * s**5
        # a bump with zero velocity and acceleration at both ends, like the min-jerk curve
        bump = 6.4 * (s * (1 - s)) ** 3 * np.array([1.0, -1.0, 0.5, 0.8])
        return DMP.fit(Q0 + (g - Q0) * mj + bump, DT, integrator="euler")


def make_demonstrations(seed: int = 0, joint_noise_rad: float = 0.03) -> list:
    """A small synthetic demonstration set: 5 cm grid in front of the robot, 120 Hz.

    Each movement is a minimum-jerk joint path with a bump from the initial
    posture to an IK posture for a grid point, with a random offset of the final
    joints (placement error and a different redundant posture), a random bump
    amplitude and a +-10 % duration; the endpoint is the forward kinematics of
    the recorded final posture, as in the paper. The GP's goal error on this set
    is a few millimetres.
    """
    from gpdmp.learning.database import Demonstration

    rng = np.random.default_rng(seed)
    grid = np.array(
        [
            [x, y, z]
            for x in np.linspace(0.14, 0.20, 4)
            for y in np.linspace(-0.22, -0.06, 5)
            for z in np.linspace(0.0, 0.08, 3)
        ]
    )
    goals = KIN.inverse_kinematics(grid, strict=False)
    ok = np.linalg.norm(KIN.forward_kinematics(goals) - grid, axis=1) < 1e-4
    demos = []
    hand0 = KIN.forward_kinematics(Q0)
    for g in goals[ok]:
        g = g + rng.normal(0.0, joint_noise_rad, 4)
        distance = np.linalg.norm(KIN.forward_kinematics(g) - hand0)
        duration = (0.8 + 1.5 * distance) * rng.uniform(0.9, 1.1)
        s = np.linspace(0.0, 1.0, round(duration / DT) + 1)[:, None]
        mj = 10 * s**3 - 15 * s**4 + 6 * s**5
        bump = 6.4 * rng.uniform(0.7, 1.3) * (s * (1 - s)) ** 3 * np.array([1.0, -1.0, 0.5, 0.8])
        q = Q0 + (g - Q0) * mj + bump
        demos.append(
            Demonstration(
                q,
                rate_hz=120.0,
                joint_names=KIN.joint_names,
                endpoint=KIN.forward_kinematics(q[-1]),
            )
        )
    return demos


def gp_error_m(skill, target: np.ndarray) -> float:
    """The skill's own error at ``target``: hand at the predicted goal minus the target."""
    return float(np.linalg.norm(KIN.forward_kinematics(skill.query(target).dmp.goal) - target))


def run(estimator, skill=None, config=None, robot=None):
    robot = robot or KinematicRobot()
    ctl = ReachController(robot, skill or IKSkill(), estimator, config)
    out = ctl.run()
    return ctl, out


def jerk_max(q: np.ndarray) -> float:
    """Largest step-to-step change of the commanded acceleration, rad/s^2 per tick."""
    acc = np.diff(q, 2, axis=0) / DT**2
    return float(np.max(np.abs(np.diff(acc, axis=0))))


@pytest.fixture(scope="module")
def static_run():
    return run(KnownTargetEstimator(TARGET))


# --------------------------------------------------------------------------- parts


def test_head_camera_matches_robot_kinematics():
    rng = np.random.default_rng(1)
    lim = KIN.head_limits
    for eye in ("left", "right"):
        cam = HeadCamera(KIN, eye)
        for head in rng.uniform(lim[:, 0], lim[:, 1], size=(20, 2)):
            np.testing.assert_allclose(cam.pose(head), KIN.camera_pose(head, eye), atol=1e-12)


def test_servo_step_centres_the_point():
    cam = HeadCamera(KIN)
    head = np.array([0.0, -0.3])
    offs = []
    for _ in range(60):
        head, off = cam.servo(head, TARGET, 0.25, 0.25)
        offs.append(off)
    assert offs[0] > 0.2  # it started well off-centre
    assert offs[-1] < 1e-3  # eqs. 12-13 converge onto the optical axis
    assert cam.in_view(head, TARGET)


def test_alpha_beta_filter_tracks_a_ramp_and_rejects_outliers():
    f = AlphaBetaFilter(0.25, 0.02, gate_m=0.05, reset_count=4)
    v = np.array([0.05, -0.02, 0.0])  # m/s
    for k in range(400):
        assert f.update(TARGET + v * k * DT, k * DT)
    np.testing.assert_allclose(f.velocity, v, atol=1e-3)
    np.testing.assert_allclose(f.position, TARGET + v * 399 * DT, atol=1e-4)
    # a wild point is rejected, the estimate does not move
    before = f.position.copy()
    assert not f.update(TARGET + 1.0, 400 * DT)
    np.testing.assert_array_equal(f.position, before)
    # a real jump: after reset_count outliers in a row, the filter re-seeds there
    for k in range(401, 405):
        f.update(TARGET + 0.2, k * DT)
    np.testing.assert_allclose(f.position, TARGET + 0.2)


def test_target_path_interpolates_and_round_trips(tmp_path):
    path = TargetPath([1.0, 2.0], [[0.2, -0.1, 0.0], [0.2, -0.2, 0.1]])
    np.testing.assert_allclose(path.position(0.0), [0.2, -0.1, 0.0])
    np.testing.assert_allclose(path.position(1.5), [0.2, -0.15, 0.05])
    np.testing.assert_allclose(path.position(9.0), [0.2, -0.2, 0.1])
    assert path.max_speed_m_s == pytest.approx(np.sqrt(0.02))
    f = tmp_path / "p.csv"
    path.to_csv(f)
    back = TargetPath.from_csv(f)
    np.testing.assert_array_equal(back.times_s, path.times_s)
    np.testing.assert_array_equal(back.points_m, path.points_m)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty"),
        ("t,x,y,z\n0,1,2,3\n", "header"),
        ("time_s,x_m,y_m,z_m\n", "no waypoints"),
        ("time_s,x_m,y_m,z_m\n0,1,2\n", "4 columns"),
        ("time_s,x_m,y_m,z_m\n0,1,2,a\n", "not numeric"),
        ("time_s,x_m,y_m,z_m\n1,0,0,0\n0,0,0,0\n", "increasing"),
        ("time_s,x_m,y_m,z_m\n0,nan,0,0\n", "finite"),
    ],
)
def test_target_path_bad_csv(tmp_path, text, match):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ReachError, match=match):
        TargetPath.from_csv(f)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"integrator": "leapfrog"}, "integrator"),
        ({"goal_filter": "third"}, "goal_filter"),
        ({"estimate_count": 0}, "estimate_count"),
        ({"lost_timeout_s": -1.0}, "lost_timeout_s"),
        ({"k_pitch": 1.5}, "k_pitch"),
        ({"max_time_s": float("nan")}, "max_time_s"),
        ({"max_time_s": 1e7}, "at most 3600 s"),
        ({"max_command_failures": 0}, "max_command_failures"),
        ({"search_tilts_rad": ()}, "search_tilts_rad"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ReachError, match=match):
        ReachConfig(**kwargs)


def test_config_round_trip():
    cfg = ReachConfig(integrator="rk4", search_tilts_rad=(-0.5,))
    assert ReachConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ReachError, match="unknown"):
        ReachConfig.from_dict({"speed": 1})


def test_controller_rejects_bad_skill_and_estimator():
    with pytest.raises(ReachError, match="query"):
        ReachController(KinematicRobot(), object(), KnownTargetEstimator(TARGET))
    with pytest.raises(ReachError, match="estimate"):
        ReachController(KinematicRobot(), IKSkill(), object())


# --------------------------------------------------------------------------- behaviour


def test_static_reach_visits_every_phase_and_reaches(static_run):
    ctl, out = static_run
    assert out.success, out.reason
    assert out.phase == Phase.DONE and out.stop_kind is None
    assert out.error is None and ctl.robot.violation_count == 0  # the guard never fired
    visited = [Phase(p) for p in dict.fromkeys(ctl.log.phase.tolist())]
    assert visited == [Phase.SEARCH, Phase.SERVO, Phase.ESTIMATE, Phase.CHECK, Phase.REACH,
                       Phase.GRASP, Phase.RETURN, Phase.DONE]  # fmt: skip
    # the IK skill's goal is exact: what is left is the DMP's convergence
    assert out.final_error_m is not None and out.final_error_m < 1.5e-3
    assert out.goal_changes == 0
    # the head ended looking at the target, the hand closed, the arm came back
    assert HeadCamera(KIN).in_view(ctl.log.head_rad[-1], TARGET)
    assert ctl.robot.hand_closed
    np.testing.assert_allclose(ctl.robot.read_arm(), Q0, atol=1e-9)


def test_static_reach_follows_the_demonstrated_shape(static_run):
    ctl, _ = static_run
    sl = ctl.log.phase_slice(Phase.REACH)
    q = ctl.log.q_cmd_rad[sl]
    skill = IKSkill()
    dmp = skill.query(TARGET)
    ref = dmp.rollout(DT, integrator="euler", y0=Q0)[1:]
    n = min(len(ref), len(q))
    # Euler playback of an Euler-fitted DMP reproduces the demonstrated path
    assert np.max(np.abs(q[:n] - ref[:n])) < 1e-9


def test_reach_with_noisy_estimates_is_filtered():
    est = KnownTargetEstimator(TARGET, noise_std_m=0.003, seed=3)
    ctl, out = run(est)
    assert out.success, out.reason
    # the hand error stays well below the camera noise's single-shot error
    assert out.final_error_m < 0.003
    raw = np.linalg.norm(ctl.log.estimate_m - ctl.log.true_target_m, axis=1)
    filt = np.linalg.norm(ctl.log.filtered_m - ctl.log.true_target_m, axis=1)
    seen = np.isfinite(raw) & (ctl.log.phase == int(Phase.REACH))
    assert np.mean(filt[seen]) < 0.6 * np.mean(raw[seen])


def _reach_start_s(static_run) -> float:
    ctl, _ = static_run
    return float(ctl.log.time_s[ctl.log.phase_slice(Phase.REACH).start])


@pytest.mark.parametrize("goal_filter", ["second", "first"])
def test_moving_target_is_followed_without_acceleration_jump(static_run, goal_filter):
    t0 = _reach_start_s(static_run) + 0.3
    end = TARGET + np.array([0.0, 0.06, 0.03])  # 6.7 cm during the reach
    path = TargetPath([t0, t0 + 0.6], [TARGET, end])
    cfg = ReachConfig(goal_filter=goal_filter)
    ctl, out = run(KnownTargetEstimator(path), config=cfg)
    assert out.success, out.reason
    assert out.goal_changes >= 5
    assert out.final_error_m < 1.5e-3  # at the target's final position
    np.testing.assert_allclose(ctl.log.true_target_m[-1], end)
    sl = ctl.log.phase_slice(Phase.REACH)
    moving = jerk_max(ctl.log.q_cmd_rad[sl.start - 1 : sl.stop])
    sctl, _ = static_run
    ssl = sctl.log.phase_slice(Phase.REACH)
    static = jerk_max(sctl.log.q_cmd_rad[ssl.start - 1 : ssl.stop])
    print(f"max jerk step: moving {moving:.2f}, static {static:.2f} rad/s^2 per tick")
    assert moving < 3.0 * static, (moving, static)


def test_instant_goal_switch_would_jump(static_run):
    """The same moving target without the goal filter: the jump the filter removes."""
    t0 = _reach_start_s(static_run) + 0.3
    path = TargetPath([t0, t0 + 1e-3], [TARGET, TARGET + np.array([0.0, 0.06, 0.03])])
    ctl, out = run(KnownTargetEstimator(path), config=ReachConfig(goal_filter="none"))
    fctl, fout = run(KnownTargetEstimator(path), config=ReachConfig(goal_filter="second"))
    assert out.success and fout.success
    sl, fsl = ctl.log.phase_slice(Phase.REACH), fctl.log.phase_slice(Phase.REACH)
    jump = jerk_max(ctl.log.q_cmd_rad[sl.start - 1 : sl.stop])
    smooth = jerk_max(fctl.log.q_cmd_rad[fsl.start - 1 : fsl.stop])
    print(f"max jerk step: instant switch {jump:.2f}, filtered {smooth:.2f}")
    assert jump > 5.0 * smooth


def test_out_of_workspace_target_is_refused_before_moving():
    far = np.array([0.30, -0.15, 0.05])  # in view, outside the skill's box
    robot = KinematicRobot()
    _ctl, out = run(KnownTargetEstimator(far), robot=robot)
    assert not out.success and out.phase == Phase.STOPPED
    assert out.stop_kind == "outside_workspace"
    assert "outside the workspace" in out.reason and "0.300" in out.reason
    np.testing.assert_array_equal(robot.read_arm(), Q0)  # the arm never moved
    assert out.final_error_m is None


def assert_braked_and_held(ctl) -> np.ndarray:
    """A safe stop: the command brakes without a velocity jump, then holds; returns the hold."""
    q = ctl.log.q_cmd_rad
    stop = ctl.log.phase_slice(Phase.STOPPED).start - 1  # the tick that decided to stop
    tail = q[-ctl.config.tail_ticks :]
    assert np.all(tail == tail[0])  # held still at the end
    np.testing.assert_array_equal(ctl.robot.read_arm(), tail[0])
    v = np.diff(q, axis=0) / DT
    v_before = v[stop - 1]  # the command velocity when the stop was decided
    assert np.max(np.abs(v_before)) > 0.01  # it was moving
    decay = np.exp(-DT / ctl.config.brake_time_constant_s)
    # no velocity jump: every braking step only removes (1 - decay) of the velocity
    dv = np.abs(np.diff(v[stop - 1 :], axis=0))
    assert np.all(dv <= (1 - decay) * np.abs(v_before) + 1e-9)
    # and the extra travel is about v * T
    travel = np.abs(tail[0] - q[stop])
    assert np.all(travel <= 1.01 * np.abs(v_before) * DT * decay / (1 - decay) + 1e-6)
    return tail[0]


def test_target_leaving_the_workspace_stops_and_holds(static_run):
    t0 = _reach_start_s(static_run) + 0.2
    path = TargetPath([t0, t0 + 0.5], [TARGET, TARGET + np.array([0.0, 0.0, 0.10])])
    ctl, out = run(KnownTargetEstimator(path))
    assert out.stop_kind == "outside_workspace", out.reason
    held = assert_braked_and_held(ctl)
    # it stopped mid-reach, away from the start
    assert np.max(np.abs(held - Q0)) > 0.05


def test_lost_target_stops_and_holds(static_run):
    t0 = _reach_start_s(static_run) + 0.3
    est = KnownTargetEstimator(TARGET, hidden_s=(t0, 1e9))
    ctl, out = run(est, config=ReachConfig(lost_timeout_s=0.25))
    assert out.stop_kind == "target_lost"
    assert "not seen" in out.reason
    stop = ctl.log.phase_slice(Phase.STOPPED)
    assert ctl.log.time_s[stop.start] == pytest.approx(t0 + 0.25, abs=2 * DT)
    assert_braked_and_held(ctl)


def test_short_occlusion_is_tolerated(static_run):
    t0 = _reach_start_s(static_run) + 0.3
    est = KnownTargetEstimator(TARGET, hidden_s=(t0, t0 + 0.15))
    _, out = run(est, config=ReachConfig(lost_timeout_s=0.25))
    assert out.success, out.reason


def test_too_fast_target_stops(static_run):
    t0 = _reach_start_s(static_run) + 0.2
    # 0.6 m/s, staying inside the workspace box
    path = TargetPath([t0, t0 + 0.1], [TARGET, TARGET + np.array([0.0, 0.06, 0.0])])
    ctl, out = run(KnownTargetEstimator(path), config=ReachConfig(max_target_speed_m_s=0.3))
    assert out.stop_kind == "target_too_fast", out.reason
    assert "m/s" in out.reason
    assert_braked_and_held(ctl)


def test_braking_at_the_acceleration_limit_when_the_time_constant_is_zero(static_run):
    t0 = _reach_start_s(static_run) + 0.3
    est = KnownTargetEstimator(TARGET, hidden_s=(t0, 1e9))
    cfg = ReachConfig(lost_timeout_s=0.25, brake_time_constant_s=0.0)
    ctl, out = run(est, config=cfg)
    assert out.stop_kind == "target_lost"
    stop = ctl.log.phase_slice(Phase.STOPPED).start - 1
    q = ctl.log.q_cmd_rad
    v = np.diff(q, axis=0) / DT
    amax = ctl.robot.max_acceleration_rad_s2
    speed = np.abs(v[stop - 2])  # of the last command before the stop (row stop - 1)
    assert np.max(speed) > 0.5
    # the fastest stop the guard allows: the speed drops by a_max dt per tick, then holds
    dv = np.abs(np.diff(v[stop - 2 :], axis=0))
    assert np.all(dv <= amax * DT * (1 + 1e-9) + 1e-9)
    ticks = int(np.ceil(np.max(speed) / (np.min(amax) * DT)))
    held = q[stop + ticks - 1 :]
    assert np.all(held == held[0])


def test_target_never_seen_stops_after_search():
    behind = np.array([-0.3, 0.0, 0.1])
    _, out = run(KnownTargetEstimator(behind), config=ReachConfig(search_timeout_s=1.0))
    assert out.stop_kind == "not_found"


def test_skill_swap_takes_effect_at_the_next_tick(static_run):
    robot = KinematicRobot()
    old, new = IKSkill(), IKSkill(offset_m=(0.0, 0.02, 0.0))
    ctl = ReachController(robot, old, KnownTargetEstimator(TARGET))
    while ctl.phase != Phase.REACH:
        ctl.step()
        robot.wait_tick()
    for _ in range(30):
        ctl.step()
        robot.wait_tick()
    ctl.swap_skill(new)
    assert ctl.skill is old  # not before the tick boundary
    assert not new.calls
    ctl.step()
    assert ctl.skill is new and len(new.calls) == 1
    out = ctl.run()
    assert out.success
    # the new skill's goal (2 cm to the left) is where the hand went
    assert out.final_error_m == pytest.approx(0.02, abs=2e-3)
    assert any(e.get("event") == "skill_swap" for e in ctl.log.events)


def test_learner_thread_swapping_skills_never_blocks_the_loop():
    robot = KinematicRobot()
    skills = [IKSkill() for _ in range(4)]
    ctl = ReachController(robot, skills[0], KnownTargetEstimator(TARGET))
    stop = threading.Event()

    def learner():
        i = 0
        while not stop.is_set():
            ctl.swap_skill(skills[i % 4])  # a new model every few ticks
            i += 1
            stop.wait(0.02)

    thread = threading.Thread(target=learner)
    thread.start()
    try:
        out = ctl.run()
    finally:
        stop.set()
        thread.join()
    assert out.success, out.reason


def test_accurate_integrator_also_reaches():
    _, out = run(KnownTargetEstimator(TARGET), config=ReachConfig(integrator="rk4"))
    assert out.success and out.final_error_m < 1.5e-3


# --------------------------------------------------------------------------- logs


def _assert_logs_equal(a: ReachLog, b: ReachLog) -> None:
    assert len(a) == len(b)
    for name in ("time_s", "phase", "estimate_m", "filtered_m", "true_target_m", "q_cmd_rad",
                 "q_meas_rad", "goal_rad", "head_rad", "control_s", "control_cpu_s", "estimate_s"):  # fmt: skip
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.events == b.events
    assert a.meta == b.meta


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_log_round_trip(static_run, tmp_path, suffix):
    ctl, _ = static_run
    f = tmp_path / f"log{suffix}"
    ctl.log.save(f)
    back = ReachLog.load(f)
    _assert_logs_equal(ctl.log, back)
    np.testing.assert_allclose(back.hand_m, ctl.log.hand_m)


def test_log_bad_files(tmp_path, static_run):
    ctl, _ = static_run
    with pytest.raises(ReachError, match=r"\.npz or \.json"):
        ctl.log.save(tmp_path / "log.pkl")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something-else"}')
    with pytest.raises(ReachError):
        ReachLog.load(bad)
    assert not list(tmp_path.glob("*.tmp"))


def test_log_to_demonstration(static_run):
    ctl, _out = static_run
    demo = ctl.log.to_demonstration()
    assert demo.rate_hz == 120.0
    assert demo.joint_names == KIN.joint_names
    np.testing.assert_allclose(demo.positions[0], Q0)
    np.testing.assert_allclose(demo.endpoint, TARGET, atol=1.5e-3)
    np.testing.assert_allclose(demo.camera_endpoint, TARGET, atol=1e-9)
    assert demo.metadata["source"] == "reach"
    # the settling tail is cut: the movement lasts about the DMP's duration (1.2 s)
    reach_ticks = ctl.log.phase_slice(Phase.REACH)
    assert demo.duration < (reach_ticks.stop - reach_ticks.start) * DT
    assert 1.1 < demo.duration < 1.45
    cmd = ctl.log.to_demonstration(use="commanded")
    np.testing.assert_allclose(cmd.positions[0], Q0)
    np.testing.assert_allclose(cmd.endpoint, demo.endpoint, atol=1e-4)
    with pytest.raises(ReachError, match="use"):
        ctl.log.to_demonstration(use="planned")
    # the demonstration can be learned again: its DMP ends where the hand ended
    dmp = DMP.fit(demo.positions, 1 / demo.rate_hz)
    np.testing.assert_allclose(KIN.forward_kinematics(dmp.goal), demo.endpoint, atol=1e-9)


def test_failed_run_is_not_a_demonstration():
    ctl, _out = run(KnownTargetEstimator(np.array([0.30, -0.15, 0.05])))
    with pytest.raises(ReachError, match="successful"):
        ctl.log.to_demonstration()


def _tick(i: int, **changes) -> ReachTick:
    values = dict(
        time_s=i * DT,
        phase=Phase.REACH,
        estimate_m=np.full(3, float(i)),
        filtered_m=None,
        true_target_m=TARGET,
        goal_target_m=TARGET,
        q_cmd_rad=Q0 + i,
        q_meas_rad=Q0,
        goal_rad=None,
        head_rad=np.array([0.1, -0.2]),
        target_speed_m_s=0.0,
        control_s=1e-4,
        control_cpu_s=1e-4,
        estimate_s=0.0,
    )
    values.update(changes)
    return ReachTick(**values)


def test_log_records_typed_ticks_and_grows():
    log = ReachLog(2, 120.0)
    for i in range(3):
        log.record(_tick(i, filtered_m=TARGET if i == 2 else None))
    assert len(log) == 3 and log.capacity == 4  # doubled once
    np.testing.assert_array_equal(log.phase, [int(Phase.REACH)] * 3)
    np.testing.assert_array_equal(log.q_cmd_rad, [Q0, Q0 + 1, Q0 + 2])
    np.testing.assert_array_equal(log.estimate_m[:, 0], [0.0, 1.0, 2.0])
    assert np.all(np.isnan(log.filtered_m[:2])) and np.array_equal(log.filtered_m[2], TARGET)
    assert np.all(np.isnan(log.goal_rad))  # None: not moving to the target
    with pytest.raises(ValueError):
        log.record(_tick(3, q_cmd_rad=np.zeros(7)))  # not this arm's joints


def test_phases_say_what_they_do():
    vision = {p for p in Phase if p.uses_vision}
    assert vision == {Phase.SEARCH, Phase.SERVO, Phase.ESTIMATE, Phase.CHECK, Phase.REACH}
    speed = {p for p in Phase if p.checks_target_speed}
    assert speed == {Phase.ESTIMATE, Phase.CHECK, Phase.REACH}
    assert {p for p in Phase if p.moves_to_target} == {Phase.REACH}
    assert {p for p in Phase if p.is_final} == {Phase.DONE, Phase.STOPPED}
    assert [int(p) for p in Phase] == list(range(9))  # the log's phase codes


def test_every_phase_has_its_own_handler():
    from gpdmp.reach.phases import ReachHandler, phase_handlers

    reach = ReachHandler(KIN.joint_limits_rad)
    handlers = phase_handlers(reach)
    assert set(handlers) == set(Phase)
    assert all(h.phase is p for p, h in handlers.items())
    assert handlers[Phase.REACH] is reach
    assert len({id(h) for h in handlers.values()}) == len(Phase)
    again = phase_handlers(ReachHandler(KIN.joint_limits_rad))  # fresh state per run
    assert all(again[p] is not handlers[p] for p in Phase)


def test_the_controller_module_keeps_its_names():
    import gpdmp.reach
    import gpdmp.reach.controller

    for name in gpdmp.reach.controller.__all__:
        assert getattr(gpdmp.reach, name) is getattr(gpdmp.reach.controller, name), name
    for name in ("LOG_INITIAL_ROWS", "MAX_RUN_TIME_S", "STOP_KINDS", "slow_factor", "Phase"):
        assert hasattr(gpdmp.reach.controller, name), name


def test_timing_is_recorded(static_run):
    ctl, out = static_run
    t = out.timing
    assert t.ticks == len(ctl.log)
    assert 0 < t.control_median_s <= t.control_p99_s <= t.control_max_s
    assert np.all(ctl.log.control_s > 0)
    assert "median" in t.table()


# --------------------------------------------------------------------------- with the learned skill


@pytest.fixture(scope="module")
def skill():
    from gpdmp.learning.skill import Skill

    return Skill.from_demonstrations(
        make_demonstrations(), dmp_options={"integrator": "euler"}, gp_options={"n_restarts": 0}
    )


@pytest.fixture(scope="module")
def skill_targets(skill):
    """Held-out targets inside the learned workspace, off the demonstration grid."""
    rng = np.random.default_rng(7)
    pts = rng.uniform([0.15, -0.20, 0.01], [0.19, -0.08, 0.07], size=(40, 3))
    return pts[skill.contains(pts)][:4]


def test_static_reaches_with_the_skill_match_the_gp_error(skill, skill_targets):
    assert len(skill_targets) >= 3
    errors, gp_errors = [], []
    for target in skill_targets[:3]:
        _, out = run(KnownTargetEstimator(target), skill=skill)
        assert out.success, out.reason
        errors.append(out.final_error_m)
        gp_errors.append(gp_error_m(skill, target))
    errors, gp_errors = np.array(errors), np.array(gp_errors)
    print(f"static: hand error {errors * 1e3} mm, GP error {gp_errors * 1e3} mm")
    # the controller adds almost nothing to the skill's own (GP) error
    assert np.all(np.abs(errors - gp_errors) < 1e-3)
    assert errors.mean() < 5e-3


def test_moving_target_with_the_skill(skill, skill_targets, static_run):
    start = skill_targets[0]
    end = start + np.array([0.0, 0.05, 0.02])  # 5.4 cm
    assert skill.contains_point(end)
    static_ctl, static_out = run(KnownTargetEstimator(start), skill=skill)
    t0 = _reach_start_s((static_ctl, static_out)) + 0.3
    path = TargetPath([t0, t0 + 0.5], [start, end])
    ctl, out = run(KnownTargetEstimator(path), skill=skill)
    assert out.success, out.reason
    assert out.goal_changes >= 5
    gp_end = gp_error_m(skill, end)
    print(f"moving: hand error {out.final_error_m * 1e3:.2f} mm, GP error {gp_end * 1e3:.2f} mm")
    assert abs(out.final_error_m - gp_end) < 1e-3
    sl = ctl.log.phase_slice(Phase.REACH)
    ssl = static_ctl.log.phase_slice(Phase.REACH)
    moving = jerk_max(ctl.log.q_cmd_rad[sl.start - 1 : sl.stop])
    static = jerk_max(static_ctl.log.q_cmd_rad[ssl.start - 1 : ssl.stop])
    print(f"max jerk step with the skill: moving {moving:.3f}, static {static:.3f}")
    assert moving < 3.0 * static


def test_skill_refuses_outside_its_workspace(skill):
    far = np.array([0.23, -0.15, 0.12])
    assert not skill.contains_point(far)
    _, out = run(KnownTargetEstimator(far), skill=skill)
    assert out.stop_kind == "outside_workspace"


def test_successful_reach_improves_the_skill(skill, skill_targets):
    """The paper's "improves with time": add a successful reach as a demonstration."""
    target = skill_targets[1]
    ctl, out = run(KnownTargetEstimator(target), skill=skill)
    assert out.success
    demo = ctl.log.to_demonstration()
    learner = skill.copy()
    learner.add(demo)
    assert learner.n_demos == skill.n_demos + 1
    # the new skill knows this target better than the old one
    assert gp_error_m(learner, demo.endpoint) <= gp_error_m(skill, demo.endpoint) + 1e-9


# --------------------------------------------------------------------------- simulator and vision


def camera_seen(points_m: np.ndarray, rig) -> np.ndarray:
    """Where cameras with the believed ``rig`` see points once the head has centred them.

    The geometry of the paper's Fig. 7 step without rendering: the head servos
    (eqs. 12-13) until the point is at the right image's centre, the true
    cameras project it, the believed rig triangulates the pixels. (The reach
    itself renders, detects and triangulates for real.)
    """
    from gpdmp.perception import StereoRig, triangulate_rig

    true_rig = StereoRig.perfect(KIN)
    cam = HeadCamera(KIN)
    out = []
    for p in np.asarray(points_m, dtype=float):
        head = np.array([-0.5, -0.6])
        for _ in range(100):
            head, _ = cam.servo(head, p, 0.5, 0.5)
        uv_left, uv_right = true_rig.project(p, head)
        out.append(triangulate_rig(uv_left, uv_right, rig, head))
    return np.array(out)


def sim_run(skill, target_path, rig, config=None):
    """A reach in MuJoCo with rendered images and real detection (vision at 40 Hz to save time)."""
    from gpdmp.sim import MujocoRobot

    config = config or ReachConfig(estimate_every_ticks=3)

    robot = MujocoRobot()
    try:
        robot.set_ball_path(target_path.position)
        est = StereoEstimator(rig, kinematics=robot.kinematics, truth=lambda r: r.ball_position())
        ctl = ReachController(robot, skill, est, config)
        out = ctl.run()
    finally:
        robot.close()
    return ctl, out


@pytest.fixture(scope="module")
def paper_rig():
    from gpdmp.perception import VisionErrorModel

    return VisionErrorModel().rig(KIN)


@pytest.fixture(scope="module")
def camera_skill(paper_rig):
    """The paper's bias cancellation: the skill learned on camera-seen endpoints (Fig. 7)."""
    from gpdmp.learning.database import Demonstration
    from gpdmp.learning.skill import Skill

    demos = make_demonstrations()
    seen = camera_seen(np.array([d.endpoint for d in demos]), paper_rig)
    demos = [
        Demonstration(
            d.positions,
            rate_hz=d.rate_hz,
            joint_names=d.joint_names,
            endpoint=d.endpoint,
            camera_endpoint=c,
        )
        for d, c in zip(demos, seen, strict=True)
    ]
    return Skill.from_demonstrations(
        demos,
        query="camera_endpoint",
        dmp_options={"integrator": "euler"},
        gp_options={"n_restarts": 0},
    )


@pytest.mark.slow
def test_sim_vision_static_reach_with_perfect_cameras(skill, skill_targets):
    from gpdmp.perception import VisionErrorModel

    target = skill_targets[0]
    ctl, out = sim_run(skill, TargetPath.static(target), VisionErrorModel.perfect().rig(KIN))
    assert out.success, out.reason
    gp = gp_error_m(skill, target)
    print(f"sim + vision (perfect cameras): {out.final_error_m * 1e3:.2f} mm, GP {gp * 1e3:.2f} mm")
    assert out.final_error_m < gp + 3e-3
    assert ctl.robot.ball_held  # the hand closed on the ball and brought it back
    np.testing.assert_allclose(ctl.robot.read_arm(), Q0, atol=0.02)
    assert out.timing.estimate_median_s > 1e-4  # the vision really ran (images + detection)


@pytest.mark.slow
def test_sim_vision_camera_trained_skill_cancels_the_bias(skill, camera_skill, paper_rig):
    target = np.array([0.19, -0.15, 0.02])  # its biased estimate is still in the workspace
    assert skill.contains_point(target)
    path = TargetPath.static(target)
    _, biased = sim_run(skill, path, paper_rig)
    _, cancelled = sim_run(camera_skill, path, paper_rig)
    assert biased.success, biased.reason
    assert cancelled.success, cancelled.reason
    print(
        f"sim + paper cameras: endpoint-trained {biased.final_error_m * 1e3:.1f} mm, "
        f"camera-trained {cancelled.final_error_m * 1e3:.1f} mm"
    )
    assert biased.success and cancelled.success
    assert biased.final_error_m > 0.02  # the camera bias, of the order the paper reports
    assert cancelled.final_error_m < 0.008  # of the order of the GP error again


@pytest.mark.slow
def test_sim_vision_moving_target(camera_skill, paper_rig):
    start = np.array([0.17, -0.17, 0.03])
    end = start + np.array([0.0, 0.06, 0.02])
    path = TargetPath([0.6, 1.2], [start, end])  # moves while the arm is on its way
    ctl, out = sim_run(camera_skill, path, paper_rig)
    assert out.success, out.reason
    reach_start = ctl.log.time_s[ctl.log.phase_slice(Phase.REACH).start]
    assert reach_start < 0.6 < reach_start + 1.0  # it really moved during the reach
    assert out.goal_changes >= 3
    print(f"sim + vision, moving 6.3 cm: final error {out.final_error_m * 1e3:.1f} mm")
    assert out.final_error_m < 0.008


# --------------------------------------------------------------------------- CLI


@pytest.fixture(scope="module")
def saved_skill(skill, tmp_path_factory):
    path = tmp_path_factory.mktemp("skill") / "reach_skill"
    skill.save(path)
    return path


def test_cli_reach_static_oracle(saved_skill, tmp_path):
    from click.testing import CliRunner

    from gpdmp.apps.cli import main

    log = tmp_path / "run.npz"
    args = ["reach", "--skill", str(saved_skill), "--target", "0.17", "-0.15", "0.04"]
    res = CliRunner().invoke(main, [*args, "--camera", "oracle", "--log", str(log)])
    assert res.exit_code == 0, res.output
    assert "outcome: done" in res.output
    assert "final hand error:" in res.output and "mm" in res.output
    assert "controller, CPU time" in res.output
    back = ReachLog.load(log)
    assert back.meta["success"] is True
    assert back.meta["final_error_mm"] < 6.0


def test_cli_reach_moving_csv_and_stop_exit_code(saved_skill, tmp_path):
    from click.testing import CliRunner

    from gpdmp.apps.cli import main

    csv = tmp_path / "moving.csv"
    csv.write_text("time_s,x_m,y_m,z_m\n0.5,0.17,-0.17,0.03\n1.1,0.17,-0.11,0.05\n")
    base = ["reach", "--skill", str(saved_skill), "--camera", "oracle"]
    res = CliRunner().invoke(main, [*base, "--moving", str(csv)])
    assert res.exit_code == 0, res.output
    changes = int(res.output.split("goal changes during the reach: ")[1].split()[0])
    assert changes >= 3
    # a ball outside the workspace is refused before the simulator starts (exit code 2)
    res = CliRunner().invoke(main, [*base, "--target", "0.23", "-0.15", "0.12"])
    assert res.exit_code == 2, res.output
    assert "outside the skill's workspace" in res.output
    # a safe stop of the controller (here: too little time for the movement): exit code 1
    res = CliRunner().invoke(
        main, [*base, "--target", "0.17", "-0.15", "0.04", "--max-time", "0.2"]
    )
    assert res.exit_code == 1, res.output
    assert "outcome: STOPPED (" in res.output  # a stop names its kind and reason


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        ([], "exactly one of --target"),
        (["--target", "0.17", "-0.15", "0.04", "--moving", "PATH"], "exactly one of --target"),
        (["--target", "0.17", "-0.15", "0.04", "--video", "out.mp4"], "must end in .gif"),
        (["--moving", "BAD"], "header"),
    ],
)
def test_cli_reach_bad_input(saved_skill, tmp_path, extra, match):
    from click.testing import CliRunner

    from gpdmp.apps.cli import main

    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,z\n0,0,0,0\n")
    good = tmp_path / "good.csv"
    good.write_text("time_s,x_m,y_m,z_m\n0,0.17,-0.15,0.04\n")
    extra = [str(bad) if a == "BAD" else str(good) if a == "PATH" else a for a in extra]
    res = CliRunner().invoke(main, ["reach", "--skill", str(saved_skill), *extra])
    assert res.exit_code == 2, res.output
    assert match in res.output


class LaggingRobot(KinematicRobot):
    """A kinematic robot whose arm covers only a fraction of the commanded step per tick."""

    def __init__(self, fraction: float) -> None:
        super().__init__()
        self.fraction = fraction

    def wait_tick(self) -> None:
        q = self._q.copy()
        super().wait_tick()
        self._q = q + self.fraction * (self._q - q)


def test_phase_stopping_waits_for_a_lagging_arm():
    target = TARGET
    plain, out_plain = run(KnownTargetEstimator(target), robot=LaggingRobot(0.1))
    stopped, out_stopped = run(
        KnownTargetEstimator(target), robot=LaggingRobot(0.1), config=ReachConfig(phase_stop=1e3)
    )
    assert out_plain.success and out_stopped.success
    # GRASP waits for the lagging arm to arrive, with or without phase stopping
    assert out_plain.final_error_m < 1.5e-3 and out_stopped.final_error_m < 1.5e-3
    lag_plain = np.abs(plain.log.q_cmd_rad - plain.log.q_meas_rad).max()
    lag_stopped = np.abs(stopped.log.q_cmd_rad - stopped.log.q_meas_rad).max()
    # the phase waited: the plan stayed closer to the arm and the reach took longer
    assert lag_stopped < 0.7 * lag_plain
    n_plain = plain.log.phase_slice(Phase.REACH).stop - plain.log.phase_slice(Phase.REACH).start
    sl = stopped.log.phase_slice(Phase.REACH)
    assert sl.stop - sl.start > n_plain


class PacedRobot(KinematicRobot):
    """A kinematic robot whose ticks take real time (2 ms), like a robot running 4x fast."""

    def wait_tick(self) -> None:
        time.sleep(0.002)
        super().wait_tick()


def test_learner_adding_demonstrations_in_a_thread(skill, skill_targets):
    """The paper's "improves with time" online: a learner retrains while the arm moves."""
    target = skill_targets[2]
    demos = make_demonstrations(seed=5)[:3]
    robot = PacedRobot()
    ctl = ReachController(robot, skill, KnownTargetEstimator(target))
    done = threading.Event()
    swapped: list[int] = []
    n_before = skill.n_demos

    def learner():
        model = skill.copy()
        for demo in demos:  # O(n^2) incremental updates, no hyperparameter refit
            if done.is_set():
                return
            model.add(demo)
            ctl.swap_skill(model.copy())
            swapped.append(model.n_demos)

    thread = threading.Thread(target=learner)
    thread.start()
    try:
        out = ctl.run()
    finally:
        done.set()
        thread.join()
    assert out.success, out.reason
    assert swapped and swapped[-1] > skill.n_demos
    assert skill.n_demos == n_before  # the controller's first skill was not touched
    assert any(e.get("event") == "skill_swap" for e in ctl.log.events)
    assert out.final_error_m < 6e-3


def test_run_time_limit_stops_and_the_log_grows():
    behind = np.array([-0.3, 0.0, 0.1])  # never in view
    cfg = ReachConfig(max_time_s=0.5, tail_ticks=30)
    ctl, out = run(KnownTargetEstimator(behind), config=cfg)
    assert out.stop_kind == "timeout" and "0.5 s" in out.reason
    assert len(ctl.log) == 60 + 30  # 0.5 s of ticks, then the held tail beyond the capacity
    assert ctl.log.capacity >= len(ctl.log)
    assert np.all(np.diff(ctl.log.time_s) > 0)
