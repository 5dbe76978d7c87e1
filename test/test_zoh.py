"""Exact ZOH discretization (plant_sim.zoh) and the plant models (plant_sim.models)."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from gpi_ros.core.errors import ConfigError
from plant_sim.models import LinearPlant, MassSpringChain, NonlinearPlant
from plant_sim.zoh import discretize


def random_problem(seed, n=3, m=2):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    M = rng.normal(size=(n, n))
    Q = M @ M.T + np.eye(n)
    R = np.diag(rng.uniform(0.5, 2.0, size=m))
    return rng, A, B, Q, R


@pytest.mark.parametrize("dt", [1e-3, 0.05, 0.7])
def test_discrete_matrices_are_the_exact_zoh(dt):
    _, A, B, Q, R = random_problem(1)
    zoh = discretize(A, B, dt, Q, R)
    np.testing.assert_allclose(zoh.Ad, expm(A * dt), rtol=1e-12, atol=1e-14)
    # Bd = ∫_0^dt e^{As} ds B = A^{-1}(e^{A dt} - I) B for an invertible A
    np.testing.assert_allclose(zoh.Bd, np.linalg.solve(A, (expm(A * dt) - np.eye(3)) @ B), rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(zoh.C, zoh.C.T, atol=1e-15)
    assert zoh.dt == dt


def test_cost_matrix_of_scalar_system_closed_form():
    # x' = a x, u = 0: ∫_0^h q x0² e^{2as} ds = q x0² (e^{2ah} - 1) / (2a)
    a, q, h = -0.7, 3.0, 0.4
    zoh = discretize(np.array([[a]]), np.array([[1.0]]), h, np.array([[q]]), np.array([[1.0]]))
    x1, cost = zoh.step(np.array([2.0]), np.array([0.0]))
    assert x1[0] == pytest.approx(2.0 * math.exp(a * h), rel=1e-14)
    assert cost == pytest.approx(q * 4.0 * (math.exp(2 * a * h) - 1) / (2 * a), rel=1e-13)
    # x' = 0·x + u, x0 = 0, u held: x(s) = u s, ∫ q u² s² + r u² ds = q u² h³/3 + r u² h
    zoh = discretize(np.array([[0.0]]), np.array([[1.0]]), h, np.array([[q]]), np.array([[2.0]]))
    x1, cost = zoh.step(np.array([0.0]), np.array([1.5]))
    assert x1[0] == pytest.approx(1.5 * h, rel=1e-14)
    assert cost == pytest.approx(q * 1.5**2 * h**3 / 3 + 2.0 * 1.5**2 * h, rel=1e-13)


@pytest.mark.parametrize("dt", [1e-3, 0.1])
def test_zoh_step_and_cost_match_fine_rk4(dt):
    rng, A, B, Q, R = random_problem(2)
    # the same ODE integrated by RK4 (with the running cost as an extra state): error ~ (h‖A‖)^4
    rk4 = NonlinearPlant(f=lambda x: A @ x, g=lambda x: B, n=3, m=2, substeps=400)
    zoh = discretize(A, B, dt, Q, R)
    for _ in range(3):
        x, u = rng.normal(size=3), rng.normal(size=2)
        x_exact, c_exact = zoh.step(x, u)
        x_rk4, c_rk4 = rk4.step(x, u, dt, Q, R)
        np.testing.assert_allclose(x_exact, x_rk4, rtol=1e-10, atol=1e-12 * np.linalg.norm(x))
        assert c_exact == pytest.approx(c_rk4, rel=1e-10)


def test_linear_plant_step_uses_the_exact_zoh():
    _, A, B, Q, R = random_problem(3)
    plant = LinearPlant(A, B)
    x, u = np.array([1.0, -2.0, 0.5]), np.array([0.3, -0.1])
    expected = discretize(A, B, 0.01, Q, R).step(x, u)
    got = plant.step(x, u, 0.01, Q, R)
    np.testing.assert_allclose(got[0], expected[0], rtol=1e-15)
    assert got[1] == pytest.approx(expected[1], rel=1e-15)


@pytest.mark.parametrize("steps", [1, 2, 7, 64, 1000])
def test_rollout_equals_repeated_steps(steps):
    rng, A, B, Q, R = random_problem(4)
    zoh = discretize(A - 1.5 * np.eye(3), B, 0.01, Q, R)
    K = rng.normal(size=(2, 3))
    x0 = rng.normal(size=3)
    X, U, cost = zoh.rollout(x0, K, steps)
    assert X.shape == (steps + 1, 3) and U.shape == (steps, 2) and cost.shape == (steps,)
    x = x0.copy()
    for k in range(steps):
        u = -K @ x
        np.testing.assert_allclose(U[k], u, rtol=1e-9, atol=1e-12)
        x, c = zoh.step(x, u)
        np.testing.assert_allclose(X[k + 1], x, rtol=1e-9, atol=1e-12)
        assert cost[k] == pytest.approx(c, rel=1e-9, abs=1e-15)
    np.testing.assert_array_equal(X[0], x0)


def test_two_mass_chain_is_eq_28():
    k1, k2, k3, m1, m2 = 1.3, 0.7, 30.0, 2.0, 0.5
    plant = MassSpringChain([m1, m2], [k1, k2, k3], [2])
    A28 = np.array([
        [0, 1, 0, 0],
        [-(k1 + k2) / m1, 0, k2 / m1, 0],
        [0, 0, 0, 1],
        [k2 / m2, 0, -(k2 + k3) / m2, 0],
    ])
    np.testing.assert_allclose(plant.A, A28, rtol=1e-15)
    # eq. (28) writes B = [0, 0, 0, 1]' for m2 = 1; a force on mass 2 accelerates it by u / m2
    np.testing.assert_allclose(plant.B, [[0], [0], [0], [1 / m2]], rtol=1e-15)
    assert plant.parameters == {"m1": m1, "m2": m2, "k1": k1, "k2": k2, "k3": k3}
    assert (plant.n, plant.m) == (4, 1)


def test_paper_parameters_and_damage():
    plant = MassSpringChain([1.0, 1.0], [1.0, 1.0, 30.0], [2])
    damaged = plant.with_parameters({"k3": 0.3})
    # only A[4,3] = -(k2 + k3)/m2 changes: -31 -> -1.3
    diff = damaged.A - plant.A
    expected = np.zeros((4, 4))
    expected[3, 2] = -1.3 + 31.0
    np.testing.assert_allclose(diff, expected, atol=1e-15)
    assert plant.parameters["k3"] == 30.0  # models are immutable
    assert damaged.parameters["k3"] == 0.3


@pytest.mark.parametrize("updates,field", [
    ({"k9": 1.0}, "k9"),
    ({"x3": 1.0}, "x3"),
    ({"k3": -0.1}, "k3"),
    ({"m1": 0.0}, "m1"),
    ({"m2": -1.0}, "m2"),
    ({"k2": float("nan")}, "k2"),
    ({"k1": float("inf")}, "k1"),
])
def test_chain_with_parameters_rejects_bad_values(updates, field):
    plant = MassSpringChain([1.0, 1.0], [1.0, 1.0, 30.0], [2])
    with pytest.raises(ConfigError) as err:
        plant.with_parameters(updates)
    assert field in err.value.field
    assert field in str(err.value)


def test_chain_accepts_zero_stiffness():
    # a broken spring (k = 0) is physical; only negative stiffness is rejected
    plant = MassSpringChain([1.0, 1.0], [1.0, 1.0, 30.0], [2]).with_parameters({"k3": 0.0})
    assert plant.A[3, 2] == pytest.approx(-1.0)


@pytest.mark.parametrize("kwargs,field", [
    ({"masses": [1.0, 0.0], "springs": [1, 1, 1]}, "plant.masses"),
    ({"masses": [1.0, 1.0], "springs": [1, -1, 1]}, "plant.springs"),
    ({"masses": [1.0, 1.0], "springs": [1, 1]}, "plant.springs"),
    ({"masses": [1.0, 1.0], "springs": [1, 1, 1], "actuated": [3]}, "plant.actuated"),
    ({"masses": [1.0, float("nan")], "springs": [1, 1, 1]}, "plant.masses"),
])
def test_chain_constructor_validation(kwargs, field):
    with pytest.raises(ConfigError) as err:
        MassSpringChain(**kwargs)
    assert err.value.field.startswith(field)


def test_linear_plant_with_parameters():
    plant = LinearPlant([[0.0, 1.0], [-1.0, 0.0]], [[0.0], [1.0]])
    changed = plant.with_parameters({"A[2,1]": -4.0, "B[2,1]": 2.0})
    np.testing.assert_array_equal(changed.A, [[0, 1], [-4, 0]])
    np.testing.assert_array_equal(changed.B, [[0], [2]])
    np.testing.assert_array_equal(plant.A, [[0, 1], [-1, 0]])
    for bad in ({"A[3,1]": 1.0}, {"C[1,1]": 1.0}, {"A[1,1]": float("nan")}):
        with pytest.raises(ConfigError) as err:
            plant.with_parameters(bad)
        assert err.value.field == next(iter(bad))


def test_nonlinear_plant_rk4_on_a_closed_form():
    # x' = -x³ (u = 0): x(t) = x0 / sqrt(1 + 2 x0² t)
    plant = NonlinearPlant(f=lambda x: -x**3, g=lambda x: np.zeros((1, 1)), n=1, m=1, substeps=50)
    x, t = np.array([1.5]), 0.0
    for _ in range(10):
        x, _ = plant.step(x, np.zeros(1), 0.1, np.eye(1), np.eye(1))
        t += 0.1
    assert x[0] == pytest.approx(1.5 / math.sqrt(1 + 2 * 1.5**2 * t), rel=1e-9)
