"""The robot layer and the reaching controller for any arm: a 6-joint arm and the Panda.

A 6-joint arm defined here (modified DH, pure numpy, implementing the
:class:`gpdmp.robot.arm.ArmModel` protocol; neither the HOAP-3 nor the Panda) and the
Panda (``load_arm("panda")``) go through synthetic demonstrations (inverse
kinematics of targets + minimum-jerk joint paths) -> ``Skill.from_demonstrations``
-> the 120 Hz controller on a headless :class:`KinematicRobot` with a known
(static or moving) target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from gpdmp.core.dmp import minimum_jerk
from gpdmp.errors import ReachError, RobotError
from gpdmp.learning.database import Demonstration
from gpdmp.learning.skill import Skill
from gpdmp.reach import (
    HeadCamera,
    KnownTargetEstimator,
    Phase,
    ReachConfig,
    ReachController,
    ReachLog,
    TargetPath,
)
from gpdmp.robot.arm import ArmModel, load_arm
from gpdmp.robot.protocols import ActiveHead, KinematicRobot, Robot, StereoCameras
from gpdmp.robot.safety import GuardedRobot

# the module-scoped fixtures are computed once: every test of this file on one worker
pytestmark = pytest.mark.xdist_group("reach_arm")


RATE_HZ = 120.0


# --------------------------------------------------------------------------- a 6-joint arm
def _dh(a: float, alpha: float, d: float, theta: np.ndarray) -> np.ndarray:
    """Batched modified-DH transform RotX(alpha) TransX(a) RotZ(theta) TransZ(d), (..., 4, 4)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    out = np.zeros((*theta.shape, 4, 4))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 3] = ct, -st, a
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2], out[..., 1, 3] = ca * st, ca * ct, -sa, -sa * d
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2], out[..., 2, 3] = sa * st, sa * ct, ca, ca * d
    out[..., 3, 3] = 1.0
    return out


@dataclass
class SixJointArm:
    """A 6R arm (shoulder, elbow, 3-joint wrist) from a modified DH table; pure numpy."""

    name: str = "six"
    dh: tuple[tuple[float, float, float], ...] = (  # (a, alpha, d) per joint
        (0.0, 0.0, 0.30),
        (0.0, -math.pi / 2, 0.0),
        (0.32, 0.0, 0.0),
        (0.04, -math.pi / 2, 0.28),
        (0.0, math.pi / 2, 0.0),
        (0.0, -math.pi / 2, 0.0),
    )
    tool_m: float = 0.10

    def __post_init__(self) -> None:
        self.joint_names = tuple(f"six_joint{i + 1}" for i in range(6))
        self.n_joints = 6
        self.joint_limits_rad = np.array(
            [[-2.8, 2.8], [-2.0, 1.0], [-0.5, 2.6], [-2.8, 2.8], [-2.0, 2.0], [-2.8, 2.8]]
        )
        self.velocity_limits_rad_s = np.array([2.0, 2.0, 2.5, 3.0, 3.0, np.inf])
        self.initial_posture_rad = np.array([0.0, -1.1, 0.7, 0.0, 0.7, 0.0])
        self.description_hash = "six-joint-test-arm"

    def check_joints(self, q: object) -> np.ndarray:
        arr = np.asarray(q, dtype=float)
        if arr.ndim == 0 or arr.shape[-1] != 6:
            raise RobotError(f"arm joint angles q must have shape (..., 6), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise RobotError("arm joint angles q contain NaN or inf")
        return arr

    def within_limits(self, q: object, tol_rad: float = 1e-9) -> np.ndarray:
        q = self.check_joints(q)
        lim = self.joint_limits_rad
        return np.all((q >= lim[:, 0] - tol_rad) & (q <= lim[:, 1] + tol_rad), axis=-1)

    def clip_to_limits(self, q: object) -> np.ndarray:
        q = self.check_joints(q)
        return np.clip(q, self.joint_limits_rad[:, 0], self.joint_limits_rad[:, 1])

    def _frames(self, q: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        frame = np.broadcast_to(np.eye(4), (*q.shape[:-1], 4, 4))
        frames = []
        for j, (a, alpha, d) in enumerate(self.dh):
            frame = frame @ _dh(a, alpha, d, q[..., j])
            frames.append(frame)
        tip = frame[..., :3, 3] + self.tool_m * frame[..., :3, 2]
        return frames, tip

    def forward_kinematics(self, q: object) -> np.ndarray:
        return self._frames(self.check_joints(q))[1]

    def jacobian(self, q: object) -> np.ndarray:
        frames, tip = self._frames(self.check_joints(q))
        cols = [np.cross(f[..., :3, 2], tip - f[..., :3, 3]) for f in frames]
        return np.stack(cols, axis=-1)

    def forward_kinematics_and_jacobian(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        return self.forward_kinematics(q), self.jacobian(q)

    def inverse_kinematics(self, target_m: object, q0: object | None = None) -> np.ndarray:
        """Damped least squares within the limits with a null-space pull towards ``q0``."""
        target = np.asarray(target_m, dtype=float)
        rest = self.initial_posture_rad if q0 is None else self.check_joints(q0)
        q = self.clip_to_limits(rest).astype(float)
        lo, hi = self.joint_limits_rad[:, 0], self.joint_limits_rad[:, 1]
        for _ in range(200):
            err = target - self.forward_kinematics(q)
            if np.linalg.norm(err) < 1e-8:
                break
            jac = self.jacobian(q)
            pinv = jac.T @ np.linalg.inv(jac @ jac.T + 1e-6 * np.eye(3))
            step = pinv @ err + (np.eye(6) - pinv @ jac) @ (0.1 * (rest - q))
            q = np.clip(q + step, lo, hi)
        if np.linalg.norm(target - self.forward_kinematics(q)) > 1e-6:
            raise RobotError(f"target {target.tolist()} out of reach")
        return q


SIX = SixJointArm()
PANDA = load_arm("panda")


# --------------------------------------------------------------------------- demonstrations
def _targets(arm: ArmModel, offset_m: tuple[float, float, float], half_m: float) -> np.ndarray:
    """A 4 x 4 x 2 grid of targets around the start posture's tip plus ``offset_m``."""
    centre = arm.forward_kinematics(arm.initial_posture_rad) + np.asarray(offset_m)
    u = np.linspace(-half_m, half_m, 4)
    w = np.array([-0.5 * half_m, 0.5 * half_m])
    return np.array([centre + np.array([x, y, z]) for x in w for y in u for z in u])


def _demonstrations(arm: ArmModel, targets: np.ndarray, duration_s: float = 1.5) -> list:
    q0 = np.asarray(arm.initial_posture_rad, dtype=float)
    n = round(duration_s * RATE_HZ)
    s = minimum_jerk(np.arange(n + 1) / n)[:, None]
    demos = []
    for p in targets:
        goal = arm.inverse_kinematics(p, q0)
        q = q0 + s * (goal - q0)
        demos.append(
            Demonstration(
                q,
                rate_hz=RATE_HZ,
                joint_names=arm.joint_names,
                endpoint=arm.forward_kinematics(q[-1]),
            )
        )
    return demos


ARMS = {
    "six": (SIX, (0.12, 0.0, -0.08), 0.08),
    "panda": (PANDA, (0.05, 0.0, -0.10), 0.08),
}


@pytest.fixture(scope="module", params=sorted(ARMS))
def learned(request: pytest.FixtureRequest) -> tuple[ArmModel, Skill, np.ndarray]:
    arm, offset, half = ARMS[request.param]
    targets = _targets(arm, offset, half)
    skill = Skill.from_demonstrations(_demonstrations(arm, targets), n_basis=15)
    centre = targets.mean(axis=0)
    return arm, skill, centre


def _run(arm: ArmModel, skill: Skill, estimator: KnownTargetEstimator, **cfg: object):
    robot = GuardedRobot(KinematicRobot(arm))
    controller = ReachController(robot, skill, estimator, ReachConfig(**cfg))
    outcome = controller.run()
    return robot, controller, outcome


def _assert_commands_safe(arm: ArmModel, robot: GuardedRobot, log: ReachLog) -> None:
    q = log.q_cmd_rad
    assert q.shape == (len(log), arm.n_joints)
    assert np.all(np.isfinite(q))
    assert np.all(arm.within_limits(q))
    speed = np.abs(np.diff(q, axis=0)) * RATE_HZ
    assert np.all(speed <= robot.max_velocity_rad_s * (1 + 1e-9) + 1e-9)
    assert robot.violation_count == 0


# --------------------------------------------------------------------------- the robot layer
@pytest.mark.parametrize("arm", [SIX, PANDA], ids=["six", "panda"])
def test_kinematic_robot_any_arm_has_no_head(arm: ArmModel) -> None:
    assert isinstance(arm, ArmModel)
    robot = KinematicRobot(arm)
    assert isinstance(robot, Robot) and isinstance(robot, ActiveHead)
    assert not robot.has_head and robot.n_joints == arm.n_joints
    assert robot.read_head().shape == (0,)
    robot.command_head(np.zeros(0))
    with pytest.raises(RobotError, match="no head"):
        robot.command_head([0.1, 0.0])
    np.testing.assert_allclose(robot.read_arm(), arm.initial_posture_rad)
    q = np.asarray(arm.initial_posture_rad) + 0.01
    robot.command_arm(q)
    robot.wait_tick()
    np.testing.assert_allclose(robot.read_arm(), q)
    with pytest.raises(RobotError, match=rf"shape \(\.*,? ?{arm.n_joints},?\)"):
        robot.command_arm(np.zeros(arm.n_joints + 1))
    with pytest.raises(RobotError, match=rf"shape \({arm.n_joints},\)"):
        robot.command_arm(np.zeros((2, arm.n_joints)))
    with pytest.raises(RobotError, match="no cameras"):
        robot.grab_images()
    assert not isinstance(object(), StereoCameras)


def test_guard_takes_the_arms_limits() -> None:
    guard = GuardedRobot(KinematicRobot(SIX))
    np.testing.assert_array_equal(guard.arm_range_rad, SIX.joint_limits_rad)
    # the description's speed limits; an unknown (inf) one gets the default
    np.testing.assert_array_equal(guard.max_velocity_rad_s, [2.0, 2.0, 2.5, 3.0, 3.0, 6.0])
    assert guard.head_range_rad.shape == (0, 2)
    np.testing.assert_array_equal(
        GuardedRobot(KinematicRobot(PANDA)).max_velocity_rad_s, PANDA.velocity_limits_rad_s
    )


def test_guard_robot_without_head_methods() -> None:
    class ArmOnly:
        kinematics = SIX
        control_rate_hz = RATE_HZ

        def __init__(self) -> None:
            self.q = np.array(SIX.initial_posture_rad)
            self.ticks = 0

        @property
        def time_s(self) -> float:
            return self.ticks / RATE_HZ

        def read_arm(self) -> np.ndarray:
            return self.q.copy()

        def command_arm(self, q: np.ndarray) -> None:
            self.q = np.asarray(q, dtype=float)

        def set_hand(self, closed: bool) -> None:
            pass

        def wait_tick(self) -> None:
            self.ticks += 1

    raw = ArmOnly()
    assert isinstance(raw, Robot) and not isinstance(raw, ActiveHead)
    guard = GuardedRobot(raw)
    assert guard.read_head().shape == (0,)
    guard.command_head(np.zeros(0))
    with pytest.raises(Exception, match="expected 0 joint angles"):
        guard.command_head([0.0])


# --------------------------------------------------------------------------- reaching
def test_static_reach(learned: tuple[ArmModel, Skill, np.ndarray]) -> None:
    arm, skill, centre = learned
    target = centre + np.array([0.01, 0.013, -0.017])  # between the demonstrations
    robot, controller, outcome = _run(arm, skill, KnownTargetEstimator(target))
    assert outcome.success, outcome.reason
    assert outcome.final_error_m is not None and outcome.final_error_m < 3e-3
    log = controller.log
    assert not controller.has_head and log.n_head == 0 and log.head_rad.shape == (len(log), 0)
    visited = set(np.unique(log.phase).tolist())
    assert int(Phase.SEARCH) not in visited and int(Phase.SERVO) not in visited
    assert {int(Phase.ESTIMATE), int(Phase.REACH), int(Phase.GRASP), int(Phase.RETURN)} <= visited
    _assert_commands_safe(arm, robot, log)
    assert robot.inner.hand_closed
    np.testing.assert_allclose(log.q_cmd_rad[-1], arm.initial_posture_rad, atol=1e-9)


def test_moving_reach(learned: tuple[ArmModel, Skill, np.ndarray]) -> None:
    arm, skill, centre = learned
    start = centre + np.array([0.0, -0.07, 0.03])
    end = start + np.array([0.0, 0.05, 0.0])  # 5 cm in 1.6 s, starting during the reach
    path = TargetPath(np.array([0.0, 1.0, 2.6]), np.array([start, start, end]))
    on_path = start + np.linspace(0.0, 1.0, 11)[:, None] * (end - start)
    assert np.all(skill.contains(on_path))  # (the learned workspace has holes between its parts)
    robot, controller, outcome = _run(arm, skill, KnownTargetEstimator(path))
    assert outcome.success, outcome.reason
    assert outcome.goal_changes > 0
    assert outcome.final_error_m is not None and outcome.final_error_m < 5e-3
    _assert_commands_safe(arm, robot, controller.log)


def test_lost_target_brakes_to_rest(learned: tuple[ArmModel, Skill, np.ndarray]) -> None:
    arm, skill, centre = learned
    # hidden 0.5 s into the movement: the reach stops (target_lost) and brakes
    estimator = KnownTargetEstimator(centre, hidden_s=(0.6, 5.0))
    robot, controller, outcome = _run(arm, skill, estimator, lost_timeout_s=0.2)
    assert outcome.stop_kind == "target_lost", outcome.reason
    log = controller.log
    stop = int(np.flatnonzero(log.phase == int(Phase.STOPPED))[0])
    v = np.diff(log.q_cmd_rad, axis=0) * RATE_HZ
    assert np.max(np.abs(v[stop - 2])) > 0.05  # it was moving when it stopped
    acc = np.abs(np.diff(v, axis=0)) * RATE_HZ
    assert np.all(acc[stop - 2 :] <= robot.max_acceleration_rad_s2 * (1 + 1e-6) + 1e-6)
    np.testing.assert_allclose(v[-3:], 0.0, atol=1e-6)  # at rest, held
    _assert_commands_safe(arm, robot, log)


def test_not_seen_without_head_is_not_found() -> None:
    arm, skill = SIX, _OneMovement(SIX)
    estimator = KnownTargetEstimator(np.zeros(3), hidden_s=(0.0, 100.0))
    _, controller, outcome = _run(arm, skill, estimator, search_timeout_s=0.5)
    assert outcome.stop_kind == "not_found"
    assert "cameras" in outcome.reason
    assert 0.5 <= len(controller.log) / RATE_HZ < 1.0


class _OneMovement:
    """A skill with a fixed movement and no joint information."""

    def __init__(self, arm: ArmModel) -> None:
        from gpdmp.core.dmp import DMP

        q0 = np.asarray(arm.initial_posture_rad, dtype=float)
        s = minimum_jerk(np.linspace(0, 1, 121))[:, None]
        self.dmp = DMP.fit(q0 + 0.1 * s, 1 / RATE_HZ)

    def query(self, target_m: np.ndarray):
        return self.dmp


def test_skill_for_other_joints_is_refused(learned: tuple[ArmModel, Skill, np.ndarray]) -> None:
    arm, skill, centre = learned
    other = PANDA if arm is SIX else SIX
    estimator = KnownTargetEstimator(centre)
    with pytest.raises(ReachError, match=rf"skill moves {arm.n_joints} joints.*robot has "
                       rf"{other.n_joints} joints"):  # fmt: skip
        ReachController(KinematicRobot(other), skill, estimator)
    # same count, other names: refused too
    renamed = SixJointArm()
    renamed.joint_names = tuple(f"j{i}" for i in range(6))
    if arm is SIX:
        with pytest.raises(ReachError, match="learned for the joints"):
            ReachController(KinematicRobot(renamed), skill, estimator)
    controller = ReachController(KinematicRobot(arm), skill, estimator)
    with pytest.raises(ReachError, match="joints"):
        controller.swap_skill(_Named(other))


class _Named:
    def __init__(self, arm: ArmModel) -> None:
        self.joint_names = arm.joint_names

    def query(self, target_m: np.ndarray) -> None:
        return None


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_log_of_any_arm_round_trips(
    learned: tuple[ArmModel, Skill, np.ndarray], tmp_path, suffix: str
) -> None:
    arm, skill, centre = learned
    _, controller, outcome = _run(arm, skill, KnownTargetEstimator(centre))
    assert outcome.success
    log = controller.log
    path = tmp_path / f"log{suffix}"
    log.save(path)
    back = ReachLog.load(path, arm)
    assert (back.n_joints, back.n_head) == (arm.n_joints, 0)
    np.testing.assert_array_equal(back.q_cmd_rad, log.q_cmd_rad)
    np.testing.assert_array_equal(back.head_rad.shape, (len(log), 0))
    np.testing.assert_allclose(back.hand_m, log.hand_m)
    with pytest.raises(ReachError, match="arm joints"):
        ReachLog.load(path, PANDA if arm is SIX else SIX)
    demo = log.to_demonstration()
    assert demo.joint_names == arm.joint_names
    assert demo.positions.shape[1] == arm.n_joints


# --------------------------------------------------------------------------- end to end (simulated)
def _ball_skill(arm: ArmModel, ball_m: np.ndarray) -> Skill:
    """A skill from 50 synthetic reaches to a 5 x 5 grid around the ball, at its height and 4 cm up."""
    u = np.linspace(-0.06, 0.06, 5)
    targets = np.array([ball_m + np.array([x, y, z]) for z in (0.0, 0.04) for x in u for y in u])
    return Skill.from_demonstrations(_demonstrations(arm, targets), n_basis=15)


@pytest.fixture(scope="module")
def panda_sim_skill() -> tuple[Skill, np.ndarray]:
    from gpdmp.sim import ArmSceneConfig, MujocoArmRobot

    with MujocoArmRobot(PANDA, ArmSceneConfig(view_size_px=(64, 48))) as robot:
        ball = robot.ball_position()
    return _ball_skill(PANDA, ball), ball


def _sim_reach(skill: Skill, ball_path=None):  # type: ignore[no-untyped-def]
    from gpdmp.perception import FixedStereoEstimator, FixedStereoRig
    from gpdmp.sim import ArmSceneConfig, MujocoArmRobot

    robot = MujocoArmRobot(PANDA, ArmSceneConfig(view_size_px=(64, 48)))
    if ball_path is not None:
        robot.set_ball_path(ball_path)
    rig = FixedStereoRig.from_robot(robot)  # the simulator's true cameras
    guard = GuardedRobot(robot)
    controller = ReachController(guard, skill, FixedStereoEstimator(rig))
    outcome = controller.run(max_time_s=12.0)
    return robot, guard, controller, outcome


@pytest.mark.slow
def test_simulated_panda_reaches_and_grasps_a_static_ball(panda_sim_skill) -> None:
    skill, ball = panda_sim_skill
    robot, guard, controller, outcome = _sim_reach(skill)
    try:
        assert outcome.success, outcome.reason
        assert outcome.final_error_m is not None and outcome.final_error_m < 5e-3
        assert robot.ball_held
        # carried back up with the arm's return to its start posture
        assert robot.ball_position()[2] > ball[2] + 0.05
        log = controller.log
        assert int(Phase.SEARCH) not in set(log.phase.tolist())
        _assert_commands_safe(PANDA, guard, log)
    finally:
        robot.close()


@pytest.mark.slow
def test_simulated_panda_reaches_and_grasps_a_rolling_ball(panda_sim_skill) -> None:
    skill, ball = panda_sim_skill
    start = ball + np.array([0.0, -0.04, 0.0])
    roll = np.array([0.0, 0.04, 0.0])  # 4 cm along +y at 4 cm/s from 0.3 s, then lies still

    def path(t: float) -> np.ndarray:
        return start + roll * min(max(t - 0.3, 0.0), 1.0)

    robot, guard, controller, outcome = _sim_reach(skill, path)
    try:
        assert outcome.success, outcome.reason
        assert outcome.goal_changes > 0
        assert outcome.final_error_m is not None and outcome.final_error_m < 5e-3
        assert robot.ball_held
        _assert_commands_safe(PANDA, guard, controller.log)
    finally:
        robot.close()


def test_logs_written_before_the_joint_counts_load_as_hoap3(tmp_path) -> None:
    import json

    log = ReachLog(4, RATE_HZ)  # the HOAP-3 by default: 4 arm and 2 head columns
    assert (log.n_joints, log.n_head) == (4, 2)
    log.n = 3  # three (NaN) ticks
    path = tmp_path / "old.json"
    log.save(path)
    doc = json.loads(path.read_text())
    del doc["n_joints"], doc["n_head"]
    path.write_text(json.dumps(doc))
    back = ReachLog.load(path)
    assert (back.n_joints, back.n_head, len(back)) == (4, 2, 3)
    doc["n_joints"] = 7  # a header that does not match its columns is refused
    path.write_text(json.dumps(doc))
    with pytest.raises(ReachError, match="reach log"):
        ReachLog.load(path)


class _OtherHeadedArm:
    """The HOAP-3's kinematics behind a class of another type: the generic head-camera path.

    It offers ``camera_pose`` (batched) but not the HOAP-3's ``camera_pose_single``.
    """

    def __init__(self) -> None:
        from gpdmp.robot.hoap3 import HOAP3

        self._kin = HOAP3()

    def __getattr__(self, name: str):  # type: ignore[no-untyped-def]
        if name == "camera_pose_single":
            raise AttributeError(name)
        return getattr(self.__dict__["_kin"], name)


def test_a_head_from_any_kinematics_searches_and_servos() -> None:
    from gpdmp.core.dmp import DMP
    from gpdmp.robot.protocols import HeadKinematics, SinglePoseHeadKinematics

    kin = _OtherHeadedArm()
    assert isinstance(kin, HeadKinematics) and not isinstance(kin, SinglePoseHeadKinematics)
    head_q = np.array([0.3, -0.4])
    np.testing.assert_allclose(
        HeadCamera(kin).pose(head_q), kin._kin.camera_pose(head_q, "right"), atol=1e-12
    )
    robot = KinematicRobot(kin)
    assert robot.has_head
    target = np.array([0.2, -0.15, 0.05])
    q0 = robot.read_arm()
    goal = kin.inverse_kinematics(target)
    s = minimum_jerk(np.linspace(0.0, 1.0, 145))[:, None]
    dmp = DMP.fit(q0 + (goal - q0) * s, 1 / RATE_HZ)

    class One:
        def query(self, target_m: np.ndarray) -> DMP:
            return dmp

    controller = ReachController(robot, One(), KnownTargetEstimator(target))
    outcome = controller.run()
    assert outcome.success, outcome.reason
    assert outcome.final_error_m < 1e-3
    visited = set(controller.log.phase.tolist())
    assert {int(Phase.SEARCH), int(Phase.SERVO)} <= visited
    assert controller.log.head_rad.shape[1] == 2
