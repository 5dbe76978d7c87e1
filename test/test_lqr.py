"""Model-based references (gpi_ros.core.lqr) against closed forms, trajectories and the measured facts."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gpi_ros.core.errors import ConfigError
from gpi_ros.core.lqr import care_residual, is_hurwitz, kleinman, lqr, policy_value, unstabilizable_modes
from plant_sim.models import MassSpringChain

Q4, R1 = np.eye(4), np.eye(1)
X0 = np.array([0.1, 0.0, 0.0, 0.0])
K_DAMPING = np.array([[0.0, 0.0, 0.0, 4.0]])  # eq. (36): u0 = -4 x2'


def paper_plant(k3):
    """Eq. (28)-(30): k1 = k2 = 1, m1 = m2 = 1, force on mass 2."""
    plant = MassSpringChain([1.0, 1.0], [1.0, 1.0, k3], [2])
    return plant.A, plant.B


def random_system(rng, n, m):
    return rng.normal(size=(n, n)), rng.normal(size=(n, m))


def test_riccati_residual_of_paper_plant_is_zero():
    for k3 in (30.0, 0.3):
        A, B = paper_plant(k3)
        sol = lqr(A, B, Q4, R1)
        scale = np.linalg.norm(Q4) + np.linalg.norm(A.T @ sol.P)
        assert np.linalg.norm(care_residual(A, B, Q4, R1, sol.P)) <= 1e-10 * scale
        np.testing.assert_allclose(sol.P, sol.P.T, atol=1e-12)
        assert np.min(np.linalg.eigvalsh(sol.P)) > 0           # stabilizing solution: P > 0
        np.testing.assert_allclose(sol.K, np.linalg.solve(R1, B.T @ sol.P), rtol=1e-12)  # eq. (4)
        assert is_hurwitz(A - B @ sol.K)
        np.testing.assert_allclose(np.sort_complex(sol.E), np.sort_complex(np.linalg.eigvals(A - B @ sol.K)),
                                   atol=1e-9)


@pytest.mark.parametrize("n,m,seed", [(2, 1, 0), (3, 1, 1), (3, 2, 2), (5, 2, 3), (6, 3, 4)])
def test_riccati_residual_of_random_systems_is_zero(n, m, seed):
    rng = np.random.default_rng(seed)
    A, B = random_system(rng, n, m)  # generic (A, B): controllable with probability one
    M = rng.normal(size=(n, n))
    Q = M @ M.T + 0.1 * np.eye(n)
    N = rng.normal(size=(m, m))
    R = N @ N.T + 0.5 * np.eye(m)
    sol = lqr(A, B, Q, R)
    scale = np.linalg.norm(Q) + np.linalg.norm(A.T @ sol.P) + np.linalg.norm(sol.P @ B @ sol.K)
    assert np.linalg.norm(care_residual(A, B, Q, R, sol.P)) <= 1e-10 * scale
    assert is_hurwitz(A - B @ sol.K)


@pytest.mark.parametrize("a,b,q,r", [(-1.0, 1.0, 1.0, 1.0), (2.0, 0.5, 3.0, 0.1), (0.0, 2.0, 1.0, 4.0),
                                     (5.0, -1.0, 0.2, 2.0)])
def test_scalar_closed_form(a, b, q, r):
    # 2aP - b²P²/r + q = 0, positive root: P = r(a + sqrt(a² + b² q / r)) / b²; K = bP/r
    P = r * (a + np.sqrt(a * a + b * b * q / r)) / (b * b)
    sol = lqr([[a]], [[b]], [[q]], [[r]])
    assert sol.P[0, 0] == pytest.approx(P, rel=1e-10)
    assert sol.K[0, 0] == pytest.approx(b * P / r, rel=1e-10)
    # closed loop a - bK = -sqrt(a² + b² q / r)
    assert sol.E[0].real == pytest.approx(-np.sqrt(a * a + b * b * q / r), rel=1e-10)


def test_optimal_gains_match_algorithm_notes():
    # ALGORITHM_NOTES, printed to 4 decimals (half a unit of the last digit: 5e-5)
    K_nom = lqr(*paper_plant(30.0), Q4, R1).K
    K_dam = lqr(*paper_plant(0.3), Q4, R1).K
    np.testing.assert_allclose(K_nom[0], [-0.0775, 1.1914, 0.0592, 1.0576], atol=5e-5)
    np.testing.assert_allclose(K_dam[0], [-0.9645, 0.2654, 1.0570, 1.7647], atol=5e-5)


def test_optimal_values_at_x0_match_algorithm_notes():
    # V*(x0) = x0' P* x0 = 0.1² P*_11: 0.7024 (nominal), 0.0660 (damaged)
    assert X0 @ lqr(*paper_plant(30.0), Q4, R1).P @ X0 == pytest.approx(0.7024, abs=5e-5)
    assert X0 @ lqr(*paper_plant(0.3), Q4, R1).P @ X0 == pytest.approx(0.0660, abs=5e-5)


def test_nominal_lqr_destabilizes_the_damaged_plant():
    K_nom = lqr(*paper_plant(30.0), Q4, R1).K
    A_nom, B = paper_plant(30.0)
    A_dam, _ = paper_plant(0.3)
    eig_nom = np.linalg.eigvals(A_nom - B @ K_nom)
    eig_dam = np.linalg.eigvals(A_dam - B @ K_nom)
    # ALGORITHM_NOTES: nominal max Re = -0.021; damaged +0.049 ± 1.705j (unstable)
    assert np.max(eig_nom.real) == pytest.approx(-0.021, abs=5e-4)
    worst = eig_dam[np.argmax(eig_dam.real)]
    assert worst.real == pytest.approx(0.049, abs=5e-4)
    assert abs(worst.imag) == pytest.approx(1.705, abs=5e-4)
    assert not is_hurwitz(A_dam - B @ K_nom)


def test_damping_law_eigenvalues_match_algorithm_notes():
    A_nom, B = paper_plant(30.0)
    A_dam, _ = paper_plant(0.3)
    # nominal: -0.002 ± 1.402j, -1.998 ± 5.198j; damaged: -3.663, -0.061 ± 1.426j, -0.214
    expected_nom = np.array([-0.002 + 1.402j, -0.002 - 1.402j, -1.998 + 5.198j, -1.998 - 5.198j])
    expected_dam = np.array([-3.663, -0.061 + 1.426j, -0.061 - 1.426j, -0.214])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A_nom - B @ K_DAMPING)),
                               np.sort_complex(expected_nom), atol=1e-3)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A_dam - B @ K_DAMPING)),
                               np.sort_complex(expected_dam), atol=1e-3)


def test_policy_value_equals_cost_integral_along_trajectory():
    rng = np.random.default_rng(7)
    n, m = 3, 1
    A, B = random_system(rng, n, m)
    Q, R = np.eye(n), 2.0 * np.eye(m)
    # a stabilizing but non-optimal gain: the LQR gain of a heavier cost, so A - BK is Hurwitz
    K = lqr(A, B, 10.0 * Q, R).K
    Acl = A - B @ K
    decay = -np.max(np.linalg.eigvals(Acl).real)
    assert decay > 0.2
    x0 = rng.normal(size=n)
    horizon = 40.0 / decay  # tail x(T)'Px(T) ~ e^{-80}, negligible
    M = Q + K.T @ R @ K

    def rhs(_, z):
        x = z[:n]
        return np.concatenate((Acl @ x, [x @ M @ x]))

    sol = solve_ivp(rhs, (0.0, horizon), np.concatenate((x0, [0.0])), method="DOP853", rtol=1e-12, atol=1e-14)
    # V(x0) = ∫_0^∞ x'(Q + K'RK)x dt = x0' P x0 (eq. 9-10 for u = -Kx)
    assert x0 @ policy_value(A, B, K, Q, R) @ x0 == pytest.approx(sol.y[n, -1], rel=1e-8)


def test_kleinman_converges_to_the_care_gain_monotonically():
    A, B = paper_plant(30.0)
    gains = kleinman(A, B, Q4, R1, K_DAMPING, iterations=15)
    assert len(gains) == 16
    np.testing.assert_array_equal(gains[0], K_DAMPING)
    K_star = lqr(A, B, Q4, R1).K
    assert np.linalg.norm(gains[-1] - K_star) <= 1e-9 * np.linalg.norm(K_star)
    # Kleinman (1968): every iterate is stabilizing and P_0 >= P_1 >= ... >= P*
    values = [policy_value(A, B, K, Q4, R1) for K in gains]
    for K, P, P_next in zip(gains, values, values[1:]):
        assert is_hurwitz(A - B @ K)
        assert np.min(np.linalg.eigvalsh(P - P_next)) >= -1e-9 * np.linalg.norm(P)


def test_kleinman_on_random_systems():
    rng = np.random.default_rng(11)
    for n, m in [(2, 1), (4, 2)]:
        A, B = random_system(rng, n, m)
        A = A - (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)  # K0 = 0 is stabilizing
        gains = kleinman(A, B, np.eye(n), np.eye(m), np.zeros((m, n)), iterations=20)
        K_star = lqr(A, B, np.eye(n), np.eye(m)).K
        assert np.linalg.norm(gains[-1] - K_star) <= 1e-9 * np.linalg.norm(K_star)


def test_lq_problem_validation_names_the_matrix():
    A, B = paper_plant(30.0)
    with pytest.raises(ConfigError) as err:
        lqr(A, B, Q4, -np.eye(1))
    assert err.value.field == "R"
    Q_bad = np.eye(4)
    Q_bad[0, 1] = 0.5  # not symmetric
    with pytest.raises(ConfigError) as err:
        lqr(A, B, Q_bad, R1)
    assert err.value.field == "Q"
    with pytest.raises(ConfigError) as err:
        lqr(A, np.zeros((3, 1)), Q4, R1)
    assert err.value.field == "B"


def test_a_mode_the_input_cannot_reach_is_found_by_the_pbh_test():
    # 3 unit masses, 4 unit springs: K = [[2,-1,0],[-1,2,-1],[0,-1,2]], modes w^2 = 2 - sqrt2, 2, 2 + sqrt2;
    # the antisymmetric one (1, 0, -1), w = sqrt2, leaves the middle mass at rest: a force there cannot move it
    centre = MassSpringChain([1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0], actuated=[2])
    A, B = centre.linearization()
    stuck = unstabilizable_modes(A, B)
    assert stuck.shape == (1,) and stuck[0] == pytest.approx(np.sqrt(2.0) * 1j, abs=1e-9)
    with pytest.raises(ConfigError) as err:  # (control.lqr returned a gain that leaves it undamped)
        lqr(A, B, np.eye(6), R1)
    assert err.value.field == "B" and "not stabilizable" in str(err.value) and "1.414j" in str(err.value)
    end = MassSpringChain([1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0], actuated=[3])  # every mode moves mass 3
    assert unstabilizable_modes(*end.linearization()).size == 0
    # an unreachable mode that decays on its own is stabilizable; one that grows is not
    assert unstabilizable_modes(np.diag([-1.0, 1.0]), np.array([[0.0], [1.0]])).size == 0
    assert unstabilizable_modes(np.diag([1.0, -1.0]), np.array([[0.0], [1.0]])) == pytest.approx([1.0])
    rng = np.random.default_rng(5)  # a random B reaches every mode (with probability one)
    for _ in range(20):
        A, B = random_system(rng, 6, 1)
        assert unstabilizable_modes(A, B).size == 0
