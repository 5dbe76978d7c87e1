"""The dynamics check of rule 1b (gpi_ros.core.dynamics_check) against the plants' own equations.

Rows are built here from simulated samples the way the learners build them (trapezoidal ``∫ψ``, exact
``∫u`` of the held input, 50 samples per sub-interval at 1 kHz); the truth is the plant's model: its
``A`` (a linear chain) or its drift ``f(x)`` at random states (the Duffing chain).
"""

from __future__ import annotations

import numpy as np
import pytest

from gpi_ros.core.basis import PolynomialBasis, QuadraticBasis
from gpi_ros.core.dynamics_check import DYNAMICS_EXACT, DynamicsCheck
from plant_sim.models import DuffingChain, MassSpringChain

H, SUB = 1e-3, 50
Q1, R1 = np.eye(4), np.eye(1)


def _rows(plant, check: DynamicsCheck, x0, K, seconds: float, probe: float = 0.0, seed: int = 0, noise: float = 0.0):
    """``(dx, ∫ψ, ∫u)`` per sub-interval of ``u = -Kx + probe · sines`` on ``plant`` from ``x0``."""
    rng = np.random.default_rng(seed)
    freqs = rng.uniform(0.5, 6.0, 4)
    x = np.array(x0, float)
    steps = int(round(seconds / H))
    X = np.empty((steps + 1, x.size))
    U = np.empty((steps + 1, K.shape[0]))
    X[0] = x
    for k in range(steps):
        t = k * H
        u = -K @ x + probe * np.sin(freqs * t).sum() * np.ones(K.shape[0])
        x, _ = plant.step(x, u, H, Q1, R1)
        X[k + 1], U[k + 1] = x, u
    Y = X + noise * rng.standard_normal(X.shape)
    dx, ipsi, iu = [], [], []
    w = np.full(SUB + 1, H)
    w[0] = w[-1] = H / 2
    for k in range(0, steps - SUB + 1, SUB):
        dx.append(Y[k + SUB] - Y[k])
        ipsi.append(w @ check.features(Y[k : k + SUB + 1]))
        iu.append(H * U[k + 1 : k + SUB + 1].sum(axis=0))
    return np.array(dx), np.array(ipsi), np.array(iu), X[-1]


def _verdict(check, before, after):
    own = before[0].shape[0]
    return check.verdict(*(np.concatenate((a, b)) for a, b in zip(before[:3], after[:3])), own=own)


@pytest.mark.parametrize("known_b", [True, False])
def test_a_linear_chain_is_one_plant_under_another_policy_and_a_changed_one_is_not(known_b):
    plant = MassSpringChain([1.0, 1.0], [1.0, 1.0, 30.0], actuated=[2])
    A, B = plant.linearization()
    check = DynamicsCheck.for_basis(QuadraticBasis(4), B if known_b else None)
    K0 = np.array([[0.0, 0.0, 0.0, 4.0]])
    before = _rows(plant, check, [0.1, 0, 0, 0], K0, 6.0, probe=0.05)
    # the fitted model is the plant's A (and B): the regression's own truth
    Theta = check.model(before[0], before[1][:, :4], before[2])[0]  # the linear class (its first stage)
    truth = A.T if known_b else np.vstack((A.T, B.T))
    assert np.linalg.norm(Theta - truth) <= 1e-4 * np.linalg.norm(truth)
    # another policy leads elsewhere: still one plant
    same = _rows(plant, check, before[3], np.array([[-0.08, 1.19, 0.06, 1.06]]), 2.0)
    verdict = _verdict(check, before, same)
    assert verdict.decisive and verdict.one_plant, verdict.figures
    # the paper's damage, k3 30 -> 0.3 N/m: the increments since are not this plant's
    damaged = _rows(plant.with_parameters({"k3": 0.3}), check, before[3], K0, 0.1)
    verdict = _verdict(check, before, damaged)
    assert verdict.decisive and not verdict.one_plant, verdict.figures
    assert "predicts the 2 rows since" in verdict.figures


def test_the_polynomial_basis_gives_the_cubic_class_that_holds_a_duffing_chain():
    plant = DuffingChain([1.0, 1.0], [1.0, 1.0, 3.0], [0.0, 2.0, 0.0], actuated=[2])
    _, B = plant.linearization()
    check = DynamicsCheck.for_basis(PolynomialBasis(4, (2, 4)), B)
    assert check.p == 4 + 20 and check.describe(check.p) == "class of monomials of degrees 1, 3"
    K0 = np.array([[0.0, 0.0, 0.0, 4.0]])
    before = _rows(plant, check, [0.5, 0, 0, 0], K0, 10.0, probe=0.1)
    Theta = check.model(*before[:3])[0]
    # the model is the plant's drift: at random states in the region the rows covered
    states = np.random.default_rng(3).uniform(-0.4, 0.4, (50, 4))
    predicted = check.features(states) @ Theta
    truth = np.array([plant.drift(x) for x in states])
    assert np.linalg.norm(predicted - truth) <= 1e-3 * np.linalg.norm(truth)
    # the policy that made a value fit extrapolate on this plant: one plant; k3 3 -> 0.3: a change
    K1 = np.array([[-0.712, 0.7311, 0.5302, 1.435]])
    verdict = _verdict(check, before, _rows(plant, check, before[3], K1, 1.0))
    assert verdict.decisive and verdict.one_plant, verdict.figures
    verdict = _verdict(check, before, _rows(plant.with_parameters({"k3": 0.3}), check, before[3], K1, 0.1))
    assert verdict.decisive and not verdict.one_plant, verdict.figures
    # the quadratic basis' class is the same here (the cubic monomials are added up to n = 6) ...
    assert DynamicsCheck.for_basis(QuadraticBasis(4), B).p == check.p
    assert DynamicsCheck.for_basis(QuadraticBasis(8), B).p == 8  # ... and not for n = 8 (120 of them)
    # the linear class alone does not hold it: not decisive, and it says why
    linear = DynamicsCheck(4, (1,), B)
    rows = _rows(plant, linear, [0.5, 0, 0, 0], K0, 10.0, probe=0.1)
    verdict = _verdict(linear, rows, _rows(plant, linear, rows[3], K1, 1.0))
    assert not verdict.decisive and f"> {DYNAMICS_EXACT:g}" in verdict.figures and "not decisive" in verdict.figures


def test_it_does_not_decide_on_noisy_rows_or_rows_that_do_not_excite_its_class():
    plant = MassSpringChain([1.0, 1.0], [1.0, 1.0, 30.0], actuated=[2])
    check = DynamicsCheck.for_basis(QuadraticBasis(4), None)  # B fitted
    K0 = np.array([[0.0, 0.0, 0.0, 4.0]])
    noisy = _rows(plant, check, [0.1, 0, 0, 0], K0, 6.0, probe=0.05, noise=1e-4)
    verdict = _verdict(check, noisy, _rows(plant, check, noisy[3], K0, 1.0, noise=1e-4))
    assert not verdict.decisive and "noise, or a plant outside the class" in verdict.figures
    # u = -K0 x only: ∫u = -K0 ∫x, so B cannot be told from A
    plain = _rows(plant, check, [0.1, 0, 0, 0], K0, 6.0)
    verdict = _verdict(check, plain, _rows(plant, check, plain[3], K0, 1.0))
    assert not verdict.decisive and "do not excite the class" in verdict.figures
    # a non-finite row (a corrupt sample) decides nothing, and does not raise
    probed = _rows(plant, check, [0.1, 0, 0, 0], K0, 6.0, probe=0.05)
    later = list(_rows(plant, check, probed[3], K0, 1.0))
    later[0] = later[0].copy()
    later[0][1, 2] = np.nan
    verdict = _verdict(check, probed, later)
    assert not verdict.decisive and "non-finite rows" in verdict.figures
