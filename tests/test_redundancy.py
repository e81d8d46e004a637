"""Tests of gpdmp.robot.redundancy on the HOAP-3: the imperfect model, the canonical goals."""

from __future__ import annotations

import numpy as np
import pytest

from gpdmp.errors import SkillError
from gpdmp.robot.arm import HOAP3Arm
from gpdmp.robot.hoap3 import HOAP3
from gpdmp.robot.redundancy import (
    HOAP3_ARM_LINKS,
    ImperfectModel,
    canonical_goals,
    imperfect_hoap3,
    imperfect_model,
)

ROBOT = HOAP3()


def random_postures(n: int, seed: int = 0) -> np.ndarray:
    lim = ROBOT.joint_limits
    return np.random.default_rng(seed).uniform(lim[:, 0], lim[:, 1], (n, 4))


def test_imperfect_hoap3_is_off_by_millimetres_as_a_real_robot_is() -> None:
    q = random_postures(500)
    errors_mm, links, offsets = [], [], []
    for seed in range(20):
        model = imperfect_hoap3(seed)
        assert isinstance(model, ImperfectModel) and model.name == "hoap3 (imperfect model)"
        e = np.linalg.norm(model.forward_kinematics(q) - ROBOT.forward_kinematics(q), axis=1)
        errors_mm.append(e.mean() * 1000)
        links += list(model.link_errors_m.values())
        offsets += list(model.joint_offsets_rad)
        assert set(model.link_errors_m) == set(HOAP3_ARM_LINKS)
    # link lengths ~2 mm off each, joint zeros ~1 degree off each
    assert 0.0015 < np.std(links) < 0.0025
    assert np.radians(0.75) < np.std(offsets) < np.radians(1.25)
    # together: the hand a few millimetres to about a centimetre off, never exact
    assert 2.0 < np.median(errors_mm) < 15.0 and min(errors_mm) > 0.5


def test_imperfect_hoap3_is_seeded_consistent_and_offers_only_its_own_kinematics() -> None:
    q = random_postures(50, seed=3)
    a, b, c = imperfect_hoap3(4), imperfect_hoap3(4), imperfect_hoap3(5)
    np.testing.assert_array_equal(a.forward_kinematics(q), b.forward_kinematics(q))
    assert not np.allclose(a.forward_kinematics(q), c.forward_kinematics(q))
    # imperfect_model dispatches to it for the HOAP-3, either class
    np.testing.assert_array_equal(
        imperfect_model(HOAP3Arm(), 4).forward_kinematics(q), a.forward_kinematics(q)
    )
    np.testing.assert_array_equal(
        imperfect_model(ROBOT, 4).forward_kinematics(q), a.forward_kinematics(q)
    )
    # its Jacobian is the derivative of its own forward kinematics
    eps = 1e-6
    num = np.stack(
        [
            (
                a.forward_kinematics(q + eps * np.eye(4)[k])
                - a.forward_kinematics(q - eps * np.eye(4)[k])
            )
            / (2 * eps)
            for k in range(4)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(a.jacobian(q), num, atol=1e-6)
    # the limits and start posture are the arm's; its inverse kinematics is not offered
    np.testing.assert_array_equal(a.joint_limits_rad, HOAP3Arm().joint_limits_rad)
    np.testing.assert_array_equal(a.initial_posture_rad, ROBOT.initial_posture_rad)
    with pytest.raises(AttributeError):
        a.inverse_kinematics([0.15, -0.2, 0.1])
    assert a.description_hash != c.description_hash
    # without errors the model is the arm
    exact = imperfect_hoap3(4, joint_offset_std_rad=0.0, length_std_m=0.0)
    np.testing.assert_allclose(exact.forward_kinematics(q), ROBOT.forward_kinematics(q), atol=1e-12)


def test_imperfect_hoap3_refuses_bad_input() -> None:
    with pytest.raises(SkillError, match="length_std_m"):
        imperfect_hoap3(0, length_std_m=-0.001)
    with pytest.raises(SkillError, match="joint_offset_std_rad"):
        imperfect_hoap3(0, joint_offset_std_rad=float("nan"))
    with pytest.raises(SkillError, match="HOAP3Arm or a HOAP3"):
        imperfect_hoap3(0, arm=object())


def test_canonical_goals_keep_the_hand_in_the_model_and_remove_the_swivel() -> None:
    from gpdmp.teach.hoap3 import preferred_swivel, swivel_postures

    model = imperfect_hoap3(1)
    pts = np.array([[0.12, -0.2, 0.05], [0.15, -0.2, 0.1], [0.15, -0.15, 0.12]])
    law = preferred_swivel(pts)
    q1 = swivel_postures(ROBOT, pts, law - 0.12)
    q2 = swivel_postures(ROBOT, pts, law + 0.12)
    assert np.max(np.abs(q1 - q2)) > 0.05  # the same hands, different elbows
    c1, c2 = canonical_goals(model, q1), canonical_goals(model, q2)
    for q, c in ((q1, c1), (q2, c2)):
        np.testing.assert_allclose(
            model.forward_kinematics(c), model.forward_kinematics(q), atol=2e-5
        )
    # moved to the same posture nearest the reference, whatever the elbow was
    assert np.max(np.abs(c1 - c2)) < 0.2 * np.max(np.abs(q1 - q2))
