"""Hand-space deviation, coverage and recalibration (gpdmp.core.uncertainty)."""

from __future__ import annotations

import numpy as np
import pytest

from gpdmp.core.uncertainty import (
    UncertaintyError,
    calibrate_levels,
    calibrate_scale,
    chi2_radius_sq,
    coverage,
    hand_covariance,
    hand_std_m,
    mahalanobis_sq,
)
from gpdmp.robot.arm import load_arm
from gpdmp.robot.hoap3 import HOAP3


def test_hand_covariance_is_the_jacobian_propagation_and_matches_sampling() -> None:
    kin = HOAP3()
    q = np.array(kin.natural_posture_rad)
    std = np.array([0.01, 0.02, 0.005, 0.015])
    cov = hand_covariance(kin, q, std)
    jac = kin.jacobian(q)
    assert np.allclose(cov, jac @ np.diag(std**2) @ jac.T)
    assert np.allclose(cov, cov.T)
    # Monte Carlo through the real (non-linear) kinematics: first order holds for small deviations
    rng = np.random.default_rng(0)
    samples = kin.forward_kinematics(q + rng.normal(0, 1, (20000, 4)) * std)
    assert np.allclose(np.cov(samples.T), cov, rtol=0.1, atol=1e-7)
    # the full-covariance form gives the same for a diagonal matrix
    assert np.allclose(hand_covariance(kin, q, goal_cov_rad2=np.diag(std**2)), cov)
    # the worst-direction deviation is the largest semi-axis
    sigma = float(hand_std_m(kin, q, std))
    assert sigma == pytest.approx(np.sqrt(np.linalg.eigvalsh(cov)[-1]))
    assert sigma <= np.sqrt(np.trace(cov)) + 1e-15
    # twice the joint deviation, twice the hand deviation
    assert float(hand_std_m(kin, q, 2 * std)) == pytest.approx(2 * sigma)


def test_batched_on_the_panda() -> None:
    arm = load_arm("panda")
    rng = np.random.default_rng(1)
    lim = arm.joint_limits_rad
    q = rng.uniform(lim[:, 0], lim[:, 1], (5, 7))
    std = rng.uniform(0.001, 0.02, (5, 7))
    cov = hand_covariance(arm, q, std)
    assert cov.shape == (5, 3, 3)
    for i in range(5):
        assert np.allclose(cov[i], hand_covariance(arm, q[i], std[i]))
    assert hand_std_m(arm, q, std).shape == (5,)


def test_coverage_of_gaussian_errors_is_nominal_and_scales() -> None:
    rng = np.random.default_rng(2)
    n = 20000
    a = rng.normal(0, 0.01, (n, 3, 3))
    covs = a @ np.swapaxes(a, -1, -2) + 1e-6 * np.eye(3)
    errs = np.einsum("nij,nj->ni", np.linalg.cholesky(covs), rng.normal(size=(n, 3)))
    cov = coverage(errs, covs)
    assert cov[0.68] == pytest.approx(0.68, abs=0.01)
    assert cov[0.95] == pytest.approx(0.95, abs=0.01)
    # errors twice too large: under-covered; the fitted scale finds the 2 and fixes it
    big = 2 * errs
    under = coverage(big, covs)
    assert under[0.68] < 0.3 and under[0.95] < 0.6
    s = calibrate_scale(big, covs)
    assert s == pytest.approx(2.0, rel=0.02)
    fixed = coverage(big, covs, scale=s)
    assert fixed[0.68] == pytest.approx(0.68, abs=0.01)
    assert fixed[0.95] == pytest.approx(0.95, abs=0.01)
    per = calibrate_levels(big, covs)
    assert per[0.68] == pytest.approx(2.0, rel=0.03) and per[0.95] == pytest.approx(2.0, rel=0.03)
    # the Mahalanobis distances are chi-square(3)
    m2 = mahalanobis_sq(errs, covs)
    assert np.mean(m2) == pytest.approx(3.0, rel=0.03)
    assert chi2_radius_sq(0.5) == pytest.approx(2.366, abs=1e-3)


def test_heavy_tails_need_a_larger_95_than_68_factor() -> None:
    rng = np.random.default_rng(3)
    n = 20000
    covs = np.broadcast_to(np.eye(3) * 1e-4, (n, 3, 3))
    t = rng.standard_t(3, (n, 3)) * 1e-2  # heavier tails than the Gaussian
    per = calibrate_levels(t, covs)
    assert per[0.95] > 1.1 * per[0.68]
    for level, s in per.items():
        assert coverage(t, covs, [level], scale=s)[level] == pytest.approx(level, abs=0.01)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda k, q: hand_covariance(k, q), "exactly one"),
        (lambda k, q: hand_covariance(k, q, np.ones(3)), "shape"),
        (lambda k, q: hand_covariance(k, q, -np.ones(4)), ">= 0"),
        (lambda k, q: hand_covariance(k, q, np.full(4, np.nan)), "NaN"),
        (lambda k, q: hand_covariance(k, q, goal_cov_rad2=-np.eye(4)), "semi-definite"),
        (lambda k, q: hand_covariance(k, q, goal_cov_rad2=np.triu(np.ones((4, 4)))), "symmetric"),
        (lambda k, q: hand_covariance(k, q[:3], np.ones(4)), "goal_rad"),
        (lambda k, q: coverage(np.zeros((2, 3)), np.zeros((3, 3, 3))), "shape"),
        (lambda k, q: coverage(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)), [1.0]), "level"),
        (lambda k, q: coverage(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)), scale=0), "scale"),
        (lambda k, q: calibrate_scale(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1))), "at least"),
    ],
)
def test_bad_input_is_a_clear_error(call, match) -> None:
    kin = HOAP3()
    with pytest.raises(UncertaintyError, match=match):
        call(kin, np.array(kin.natural_posture_rad))
