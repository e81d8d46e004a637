"""Tests of the kernel protocol (gpdmp.core.kernels): values, gradients, bounds, composition."""

from __future__ import annotations

import numpy as np
import pytest
import sklearn.gaussian_process.kernels as sk_kernels

from gpdmp.core.kernels import (
    ARDKernel,
    Kernel,
    Matern52,
    Product,
    SquaredExponential,
    Sum,
    kernel_from_name,
    se_kernel,
)
from gpdmp.errors import GPError

LS = (0.08, 0.11, 0.05)


def _points(n: int = 12, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-0.15, 0.15, size=(n, 3))


def _kernels() -> list[Kernel]:
    return [
        SquaredExponential(1.3, LS),
        Matern52(0.7, LS),
        SquaredExponential(1.1, LS) + Matern52(0.4, (0.2, 0.3, 0.1)),
        SquaredExponential(1.1, LS) * Matern52(0.9, (0.2, 0.3, 0.1)),
    ]


@pytest.mark.parametrize("kernel", _kernels(), ids=lambda k: type(k).__name__)
def test_gradient_matches_finite_differences(kernel: Kernel) -> None:
    A = _points()
    theta = kernel.theta
    grad = kernel.gradient(A)
    assert grad.shape == (len(theta), len(A), len(A))
    h = 1e-6
    for i in range(len(theta)):
        up, down = theta.copy(), theta.copy()
        up[i] += h
        down[i] -= h
        fd = (kernel.clone_with_theta(up)(A) - kernel.clone_with_theta(down)(A)) / (2 * h)
        np.testing.assert_allclose(grad[i], fd, rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize("kernel", _kernels(), ids=lambda k: type(k).__name__)
def test_diag_is_the_diagonal_and_the_matrix_is_symmetric(kernel: Kernel) -> None:
    A = _points(9)
    K = kernel(A)
    np.testing.assert_allclose(kernel.diag(A), np.diag(K), rtol=1e-14)
    np.testing.assert_allclose(K, K.T, rtol=1e-14)
    B = _points(5, seed=1)
    np.testing.assert_allclose(kernel(A, B), kernel(B, A).T, rtol=1e-14)
    assert np.all(np.linalg.eigvalsh(K + 1e-10 * np.eye(len(A))) > 0)


@pytest.mark.parametrize("kernel", _kernels(), ids=lambda k: type(k).__name__)
def test_bounds_are_log_space_boxes_of_theta(kernel: Kernel) -> None:
    b = kernel.bounds
    assert b.shape == (len(kernel.theta), 2)
    assert np.all(b[:, 0] <= b[:, 1])
    if isinstance(kernel, ARDKernel):
        np.testing.assert_allclose(np.exp(b[0]), kernel.signal_std_bounds)
        np.testing.assert_allclose(np.exp(b[1:]), np.tile(kernel.lengthscale_bounds, (3, 1)))


def test_theta_is_log_of_signal_and_lengthscales_and_round_trips() -> None:
    k = Matern52(0.7, LS)
    np.testing.assert_allclose(k.theta, np.log([0.7, *LS]))
    k2 = k.clone_with_theta(np.log([2.0, 0.1, 0.2, 0.3]))
    assert k2.signal_std == pytest.approx(2.0)
    np.testing.assert_allclose(k2.lengthscales, [0.1, 0.2, 0.3])
    assert k.signal_std == 0.7  # the original is unchanged
    with pytest.raises(GPError, match="theta must have 4"):
        k.theta = np.zeros(3)
    s = Sum(SquaredExponential(1.0, LS), Matern52(1.0, LS))
    s.theta = np.zeros(8)
    assert s.k1.signal_std == 1.0 and np.all(s.k2.lengthscales == 1.0)


def test_se_equals_the_function_and_scikit_learn() -> None:
    A, B = _points(), _points(7, seed=3)
    k = SquaredExponential(1.3, LS)
    np.testing.assert_array_equal(k(A, B), se_kernel(A, B, 1.3, np.array(LS)))
    sk = sk_kernels.ConstantKernel(1.3**2) * sk_kernels.RBF(np.array(LS))
    np.testing.assert_allclose(k(A, B), sk(A, B), rtol=1e-12)


def test_matern52_equals_scikit_learn() -> None:
    A, B = _points(), _points(7, seed=3)
    k = Matern52(0.7, LS)
    sk = sk_kernels.ConstantKernel(0.7**2) * sk_kernels.Matern(np.array(LS), nu=2.5)
    np.testing.assert_allclose(k(A, B), sk(A, B), rtol=1e-12)
    np.testing.assert_allclose(k(A, A).diagonal(), 0.49, rtol=1e-14)


@pytest.mark.parametrize("cls", [SquaredExponential, Matern52])
def test_slope_gives_the_input_gradient(cls: type[ARDKernel]) -> None:
    k = cls(0.9, LS)
    a, B = _points(1, seed=5), _points(6)
    H = k.slope_matrix(a, B)[0]
    h = 1e-7
    for d in range(3):
        e = np.zeros(3)
        e[d] = h
        fd = (k(a + e, B) - k(a - e, B))[0] / (2 * h)
        analytic = -H * (a[0, d] - B[:, d]) / k.lengthscales[d] ** 2
        np.testing.assert_allclose(analytic, fd, rtol=1e-5, atol=1e-9)


def test_composition_values() -> None:
    A = _points(6)
    k1, k2 = SquaredExponential(1.1, LS), Matern52(0.4, LS)
    np.testing.assert_allclose((k1 + k2)(A), k1(A) + k2(A))
    np.testing.assert_allclose((k1 * k2)(A), k1(A) * k2(A))
    assert isinstance(k1 * k2, Product)


def test_bad_kernels_are_refused() -> None:
    with pytest.raises(GPError, match="finite and > 0"):
        Matern52(0.0, LS)
    with pytest.raises(GPError, match="lengthscale_bounds"):
        SquaredExponential(1.0, LS, lengthscale_bounds=(1.0, 0.5))
    with pytest.raises(GPError, match="unknown kernel 'rbf'"):
        kernel_from_name("rbf")
    with pytest.raises(GPError, match="2-D"):
        Matern52(1.0, LS)(np.zeros(3))
    assert isinstance(kernel_from_name("matern52"), Matern52)
