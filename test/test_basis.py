"""The value basis of eq. (19)-(21), (33)-(34): ordering, size, quadratic-form identity, gradients."""

import numpy as np
import pytest

from gpi_ros.core.basis import CallableBasis, QuadraticBasis
from gpi_ros.core.errors import ConfigError


def test_quadratic_basis_ordering_is_eq_33_for_n_4():
    # x = [x1, x1', x2, x2'] = [2, 3, 5, 7] (distinct primes, so every product is unique).
    # eq. (33): [x1², x1x1', x1x2, x1x2', x1'², x1'x2, x1'x2', x2², x2x2', x2'²]
    #         = [4,   6,     10,   14,    9,    15,    21,    25,   35,    49]
    basis = QuadraticBasis(4)
    phi = basis.features(np.array([2.0, 3.0, 5.0, 7.0]))
    assert phi.shape == (1, 10)
    np.testing.assert_array_equal(phi[0], [4, 6, 10, 14, 9, 15, 21, 25, 35, 49])


def test_quadratic_basis_gradient_is_eq_34_for_n_4():
    # eq. (34), rows = features, columns = ∂/∂[x1, x1', x2, x2'] at x = [2, 3, 5, 7]
    x1, v1, x2, v2 = 2.0, 3.0, 5.0, 7.0
    expected = np.array([
        [2 * x1, 0, 0, 0],
        [v1, x1, 0, 0],
        [x2, 0, x1, 0],
        [v2, 0, 0, x1],
        [0, 2 * v1, 0, 0],
        [0, x2, v1, 0],
        [0, v2, 0, v1],
        [0, 0, 2 * x2, 0],
        [0, 0, v2, x2],
        [0, 0, 0, 2 * v2],
    ])
    np.testing.assert_array_equal(QuadraticBasis(4).gradient(np.array([x1, v1, x2, v2]))[0], expected)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_number_of_features_is_n_choose_2_with_repetition(n):
    # L = C(n + 1, 2) = n(n + 1)/2 (sec. 4.1): 1, 3, 6, 10, 15, 21
    basis = QuadraticBasis(n)
    assert basis.L == n * (n + 1) // 2
    assert basis.features(np.ones(n)).shape == (1, n * (n + 1) // 2)
    assert basis.gradient(np.ones(n)).shape == (1, n * (n + 1) // 2, n)


@pytest.mark.parametrize("n", [1, 2, 4, 6])
def test_weights_times_features_is_the_quadratic_form_of_to_matrix(n):
    rng = np.random.default_rng(100 + n)
    basis = QuadraticBasis(n)
    W = rng.normal(size=basis.L)
    P = basis.to_matrix(W)
    np.testing.assert_array_equal(P, P.T)
    X = rng.normal(size=(20, n))
    # W'φ(x) = Σ_{i<=j} w_ij x_i x_j = x'Px with P_ii = w_ii, P_ij = w_ij / 2
    np.testing.assert_allclose(basis.features(X) @ W, np.einsum("ki,ij,kj->k", X, P, X), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n", [1, 3, 5])
def test_from_matrix_inverts_to_matrix(n):
    rng = np.random.default_rng(200 + n)
    basis = QuadraticBasis(n)
    W = rng.normal(size=basis.L)
    np.testing.assert_allclose(basis.from_matrix(basis.to_matrix(W)), W, rtol=1e-14, atol=1e-14)
    # from_matrix symmetrizes: x'Mx = x' ((M + M')/2) x for any M
    M = rng.normal(size=(n, n))
    np.testing.assert_allclose(basis.to_matrix(basis.from_matrix(M)), 0.5 * (M + M.T), rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("n", [1, 2, 4, 6])
def test_gradient_matches_central_finite_differences(n):
    rng = np.random.default_rng(300 + n)
    basis = QuadraticBasis(n)
    X = rng.normal(size=(5, n))
    h = 1e-6
    G = basis.gradient(X)
    for k, x in enumerate(X):
        for i in range(n):
            e = np.zeros(n)
            e[i] = h
            fd = (basis.features(x + e)[0] - basis.features(x - e)[0]) / (2 * h)
            # φ is quadratic, so the central difference is exact up to rounding (~1e-10)
            np.testing.assert_allclose(G[k, :, i], fd, rtol=0, atol=1e-8)


def test_bad_quadratic_inputs_raise_config_error():
    with pytest.raises(ConfigError) as err:
        QuadraticBasis(0)
    assert err.value.field == "basis.n"
    with pytest.raises(ConfigError) as err:
        QuadraticBasis(3).to_matrix(np.zeros(5))
    assert err.value.field == "weights"
    with pytest.raises(ConfigError) as err:
        QuadraticBasis(3).from_matrix(np.zeros((2, 2)))
    assert err.value.field == "P"


def _phi(x):
    return np.array([x[0] ** 2, x[0] * x[1], x[1] ** 2])


def _grad_phi(x):
    return np.array([[2 * x[0], 0.0], [x[1], x[0]], [0.0, 2 * x[1]]])


def test_callable_basis_evaluates_rows():
    basis = CallableBasis(_phi, _grad_phi, n=2, L=3)
    X = np.array([[1.0, 2.0], [3.0, -1.0]])
    np.testing.assert_array_equal(basis.features(X), [[1, 2, 4], [9, -3, 1]])
    np.testing.assert_array_equal(basis.gradient(X), QuadraticBasis(2).gradient(X))


def test_callable_basis_wrong_phi_shape_raises_config_error():
    with pytest.raises(ConfigError) as err:
        CallableBasis(lambda x: np.zeros(4), _grad_phi, n=2, L=3)
    assert err.value.field == "basis.phi"


def test_callable_basis_wrong_gradient_shape_raises_config_error():
    with pytest.raises(ConfigError) as err:
        CallableBasis(_phi, lambda x: np.zeros((2, 3)), n=2, L=3)  # transposed Jacobian
    assert err.value.field == "basis.grad_phi"
