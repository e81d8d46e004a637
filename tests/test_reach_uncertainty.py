"""Uncertainty the robot acts on: the controller slows down and refuses by hand deviation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpdmp.core.uncertainty import hand_std_m
from gpdmp.errors import ReachError
from gpdmp.learning.database import Demonstration
from gpdmp.learning.skill import Skill
from gpdmp.reach import KnownTargetEstimator, ReachConfig, ReachController, slow_factor
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.robot.protocols import KinematicRobot

KIN = HOAP3()
Q0 = np.array(KIN.initial_posture_rad)
DT = 1.0 / 120.0
CENTRE = np.array([0.17, -0.14, 0.04])  # in the middle of the demonstrated grid
EDGE = np.array([0.20, -0.06, 0.08])  # a corner of the grid
OUTSIDE = np.array([0.24, -0.02, 0.12])  # beyond the corner, no demonstration near


def _demos(seed: int = 0) -> list[Demonstration]:
    """Minimum-jerk demonstrations to a 5 cm-ish grid in front of the HOAP-3, with goal noise."""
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
    hand0 = KIN.forward_kinematics(Q0)
    out = []
    for g in goals[ok]:
        g = g + rng.normal(0.0, 0.02, 4)
        duration = 0.8 + 1.5 * np.linalg.norm(KIN.forward_kinematics(g) - hand0)
        s = np.linspace(0.0, 1.0, round(duration / DT) + 1)[:, None]
        q = Q0 + (g - Q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
        out.append(
            Demonstration(
                q,
                rate_hz=120.0,
                joint_names=KIN.joint_names,
                endpoint=KIN.forward_kinematics(q[-1]),
            )
        )
    return out


class Extrapolating:
    """The skill answering everywhere (no workspace, no refusal of its own): only the
    controller's hand-deviation check can refuse."""

    def __init__(self, skill: Skill) -> None:
        self.skill = skill
        self.joint_names = skill.layout.joint_names

    def query(self, target_m):
        return self.skill.query(target_m, extrapolate=True)


@pytest.fixture(scope="module")
def skill() -> Extrapolating:
    return Extrapolating(Skill.from_demonstrations(_demos()))


def _sigma(skill: Extrapolating, target: np.ndarray) -> float:
    a = skill.query(target)
    return float(hand_std_m(KIN, a.goal, a.goal_std_rad))


def _run(skill, target, config):
    ctl = ReachController(KinematicRobot(), skill, KnownTargetEstimator(target), config)
    return ctl, ctl.run()


def _reach_event(ctl) -> dict:
    return next(e for e in ctl.log.events if e.get("phase") == "REACH")


def test_deviation_grows_from_centre_to_edge_to_outside(skill) -> None:
    centre, edge, outside = (_sigma(skill, p) for p in (CENTRE, EDGE, OUTSIDE))
    assert centre < edge < outside
    assert outside > 2 * edge  # far from the data the deviation grows quickly


def test_the_controller_slows_at_the_edge_and_refuses_outside(skill) -> None:
    centre, edge, outside = (_sigma(skill, p) for p in (CENTRE, EDGE, OUTSIDE))
    slow = 0.5 * (centre + edge)  # the centre is below, the edge above
    refuse = 2 * edge - slow  # the edge half-way between slow and refuse, outside above
    assert refuse < outside
    cfg = ReachConfig(slow_std_m=slow, refuse_std_m=refuse, slow_gain=1.0)
    plain = ReachConfig()
    # the centre: not slowed, the same duration as without the thresholds
    ctl_c, out_c = _run(skill, CENTRE, cfg)
    ctl_p, out_p = _run(skill, CENTRE, plain)
    assert out_c.success and out_p.success
    ev = _reach_event(ctl_c)
    assert ev["slow_factor"] == 1.0
    assert ev["duration_s"] == pytest.approx(_reach_event(ctl_p)["duration_s"])
    assert "slow_factor" not in _reach_event(ctl_p)  # off by default: nothing computed
    # the edge: slowed by 1 + (sigma - slow) / (refuse - slow), and still reaches
    ctl_e, out_e = _run(skill, EDGE, cfg)
    ctl_ep, out_ep = _run(skill, EDGE, plain)
    assert out_e.success, out_e.reason
    ev = _reach_event(ctl_e)
    expected = 1.0 + (edge - slow) / (refuse - slow)
    assert ev["hand_std_m"] == pytest.approx(edge, rel=1e-9)
    assert ev["slow_factor"] == pytest.approx(expected)
    assert ev["slow_factor"] == pytest.approx(1.5)
    base = _reach_event(ctl_ep)["duration_s"]
    assert ev["duration_s"] == pytest.approx(base * expected)
    # the slowed arm really moves slower: its peak commanded joint speed is lower
    speed = lambda c: np.max(np.abs(np.diff(c.log.q_cmd_rad, axis=0))) / DT  # noqa: E731
    assert speed(ctl_e) < speed(ctl_ep) / 1.04
    # the two end at the same goal
    assert out_e.final_error_m == pytest.approx(out_ep.final_error_m, abs=1e-3)
    # outside: refused before any movement, the reason in mm
    ctl_o, out_o = _run(skill, OUTSIDE, cfg)
    assert not out_o.success
    assert out_o.stop_kind == "query_refused"
    assert f"{outside * 1000:.1f} mm" in out_o.reason
    assert "refuse_std_m" in out_o.reason
    assert np.allclose(ctl_o.log.q_cmd_rad, ctl_o.log.q_cmd_rad[0])  # the arm never moved


def test_slow_factor_law() -> None:
    cfg = ReachConfig(slow_std_m=0.01, refuse_std_m=0.03, slow_gain=2.0)
    assert slow_factor(0.005, cfg) == 1.0
    assert slow_factor(0.02, cfg) == pytest.approx(2.0)
    assert slow_factor(0.03, cfg) == pytest.approx(3.0)
    assert slow_factor(0.05, cfg) == pytest.approx(3.0)  # clipped (refused anyway)
    only = ReachConfig(slow_std_m=0.01, max_slow_factor=2.5)
    assert slow_factor(0.015, only) == pytest.approx(1.5)
    assert slow_factor(1.0, only) == 2.5
    assert slow_factor(math.nan, cfg) == 1.0
    assert slow_factor(1.0, ReachConfig()) == 1.0


def test_a_bare_dmp_is_refused_when_refusal_is_on() -> None:
    from gpdmp.core.dmp import DMP

    target = np.array([0.2, -0.15, 0.05])
    goal = KIN.inverse_kinematics(target)
    s = np.linspace(0.0, 1.0, 145)[:, None]
    dmp = DMP.fit(Q0 + (goal - Q0) * (10 * s**3 - 15 * s**4 + 6 * s**5), DT)

    class Bare:
        def query(self, target_m):
            return dmp

    _, out = _run(Bare(), target, ReachConfig(refuse_std_m=0.02))
    assert out.stop_kind == "query_refused"
    assert "goal_std_rad" in out.reason
    _, out = _run(Bare(), target, ReachConfig(slow_std_m=0.02))  # slowing alone: goes
    assert out.success


@pytest.mark.parametrize(
    "kwargs",
    [
        {"slow_std_m": 0.0},
        {"refuse_std_m": -1.0},
        {"refuse_std_m": math.nan},
        {"slow_std_m": True},
        {"slow_std_m": 0.03, "refuse_std_m": 0.02},
        {"slow_gain": -1.0},
        {"max_slow_factor": 0.5},
    ],
)
def test_bad_thresholds_are_errors(kwargs) -> None:
    with pytest.raises(ReachError):
        ReachConfig(**kwargs)


def test_thresholds_round_trip_through_json_settings() -> None:
    cfg = ReachConfig(slow_std_m=0.01, refuse_std_m=0.03)
    assert ReachConfig.from_dict(cfg.to_dict()) == cfg
    assert ReachConfig.from_dict(ReachConfig().to_dict()).slow_std_m is None
