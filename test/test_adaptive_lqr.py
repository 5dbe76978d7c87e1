"""Certainty-equivalence adaptive LQR (gpi_ros.core.adaptive_lqr): RLS identification + CARE."""

from __future__ import annotations

import copy
import inspect

import numpy as np
import pytest

from gpi_ros.core.adaptive_lqr import AdaptiveLqr, AdaptiveLqrConfig, care
from gpi_ros.core.errors import ConfigError
from gpi_ros.core.events import REJECTED, RESTART, UPDATE
from gpi_ros.core.lqr import care_residual, lqr
from gpi_ros.core.probing import ProbingConfig
from gpi_ros.core.scenario import build_controller, parse_scenario
from plant_sim.models import LinearPlant
from test_offpolicy import random_stabilizable  # random (A, B) and a stabilizing K0


def run(learner: AdaptiveLqr, plant: LinearPlant, x0: np.ndarray, duration: float, rate: float,
        change: tuple[float, LinearPlant] | None = None) -> list:
    """Closed loop sample by sample; the plant (which knows A and B) is the only model here."""
    dt = 1.0 / rate
    Q, R = np.eye(plant.n), np.eye(plant.m)
    x, u_prev, events = x0.copy(), np.zeros(plant.m), []
    for k in range(int(round(duration * rate)) + 1):
        if change is not None and abs(k * dt - change[0]) < 0.5 * dt:
            plant = change[1]
        events += learner.observe(k * dt, x, u_prev)
        u_prev = learner.act(k * dt, x)
        x, _ = plant.step(x, u_prev, dt, Q, R)
    return events


def rel(K: np.ndarray, K_star: np.ndarray) -> float:
    return float(np.linalg.norm(K - K_star) / np.linalg.norm(K_star))


@pytest.mark.parametrize("n,m,seed", [(2, 1, 0), (4, 1, 1), (3, 2, 2), (12, 1, 3), (16, 2, 4)])
def test_care_matches_python_control(n, m, seed):
    rng = np.random.default_rng(seed)
    A, B, _ = random_stabilizable(n, m, rng)
    Q, R = np.eye(n), np.diag(rng.uniform(0.5, 2.0, m))
    P = care(A, B, Q, R)
    ref = lqr(A, B, Q, R)
    assert np.max(np.abs(P - ref.P)) <= 1e-8 * np.max(np.abs(ref.P))
    assert np.max(np.abs(care_residual(A, B, Q, R, P))) <= 1e-8 * max(1.0, np.max(np.abs(P)))


def test_care_without_stabilizing_solution_is_none():
    # x1' = x1 is unstable and not reachable from u (B = e2): no stabilizing solution exists
    assert care(np.diag([1.0, -1.0]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1)) is None


def test_model_ab_takes_no_model():
    learner = AdaptiveLqr(2, 1, np.eye(2), np.eye(1), np.zeros((1, 2)))
    assert learner.B is None and learner.config.model == "AB"
    assert "A" not in inspect.signature(AdaptiveLqr).parameters


@pytest.mark.parametrize("model", ["AB", "A"])
@pytest.mark.parametrize("n,m,seed", [(2, 1, 0), (4, 1, 1), (3, 2, 2)])
def test_learned_gain_equals_care_gain_on_random_systems(model, n, m, seed):
    rng = np.random.default_rng(seed)
    A, B, K0 = random_stabilizable(n, m, rng)
    Q, R = np.eye(n), np.eye(m)
    # probing on for the whole run for AB (the rank condition), exact data up to the trapezoid
    # on x: relative O((w dt)^2 / 12) with w ~ 10 rad/s at 2 kHz, about 2e-6
    probing = ProbingConfig(kind="sines", amplitude=0.3, duration=0.0, components=6, f_min=0.2, f_max=3.0,
                            seed=seed, when="restart", scale="absolute") if model == "AB" else ProbingConfig(kind="none")
    config = AdaptiveLqrConfig(model=model, T=1.0, n=20, delta2=1e9, probing=probing)
    learner = AdaptiveLqr(n, m, Q, R, K0, B if model == "A" else None, config)
    events = run(learner, LinearPlant(A, B), rng.normal(size=n), 4.0, 2000.0)
    assert [e.kind for e in events][-1] in (UPDATE,) or learner.iteration >= 1
    K_star = lqr(A, B, Q, R).K
    assert rel(learner.policy_gain, K_star) <= 1e-4
    A_hat, B_hat = learner.model_estimate
    assert np.max(np.abs(A_hat - A)) <= 1e-3 * np.max(np.abs(A))
    assert np.max(np.abs(B_hat - B)) <= 1e-3 * np.max(np.abs(B))


def test_model_ab_without_probing_refuses_every_window():
    # under u = -K0 x, ∫u = -K0 ∫x: the regressor [∫x; ∫u] has rank n < n + m
    rng = np.random.default_rng(5)
    A, B, K0 = random_stabilizable(3, 1, rng)
    learner = AdaptiveLqr(3, 1, np.eye(3), np.eye(1), K0,
                          config=AdaptiveLqrConfig(model="AB", probing=ProbingConfig(kind="none")))
    events = run(learner, LinearPlant(A, B), rng.normal(size=3), 3.0, 1000.0)
    assert events and all(e.kind == REJECTED and "not enough excitation" in e.reason for e in events)
    np.testing.assert_array_equal(learner.policy_gain, K0)


def test_detects_a_change_restarts_on_k0_and_relearns():
    # paper plant, k3 = 30 -> 0.3 at 10 s (no state reset): model A (B known) detects the change
    # from its prediction error within a second, returns to the damping law, then learns the new K*
    def paper(k3: float) -> LinearPlant:
        return LinearPlant([[0, 1, 0, 0], [-2, 0, 1, 0], [0, 0, 0, 1], [1, 0, -(1 + k3), 0]], [[0], [0], [0], [1]])
    K0 = np.array([[0.0, 0.0, 0.0, 4.0]])
    healthy, damaged = paper(30.0), paper(0.3)
    learner = AdaptiveLqr(4, 1, np.eye(4), np.eye(1), K0, healthy.B, AdaptiveLqrConfig(model="A"))
    events = run(learner, healthy, np.array([0.1, 0, 0, 0]), 20.0, 1000.0, change=(10.0, damaged))
    restarts = [e for e in events if e.kind == RESTART]
    assert len(restarts) == 1 and 10.0 < restarts[0].t <= 11.0
    np.testing.assert_array_equal(restarts[0].gain, K0)
    assert rel(learner.policy_gain, lqr(damaged.A, damaged.B, np.eye(4), np.eye(1)).K) <= 1e-3
    before = [e for e in events if e.kind == UPDATE and e.t < 10.0]
    assert before and rel(before[-1].gain, lqr(healthy.A, healthy.B, np.eye(4), np.eye(1)).K) <= 1e-3


def test_batches_give_the_same_decisions_as_single_samples():
    rng = np.random.default_rng(7)
    A, B, K0 = random_stabilizable(3, 1, rng)
    plant = LinearPlant(A, B)
    config = AdaptiveLqrConfig(model="AB", T=0.5, n=10, probing=ProbingConfig(duration=2.0, seed=3, when="restart", scale="absolute"))
    one = AdaptiveLqr(3, 1, np.eye(3), np.eye(1), K0, config=config)
    dt = 1e-3
    t = np.arange(3001) * dt
    X, U = np.zeros((t.size, 3)), np.zeros((t.size, 1))
    X[0] = rng.normal(size=3)
    events_one = []
    for k in range(t.size):
        events_one += one.observe(t[k], X[k], U[k])
        if k + 1 < t.size:
            U[k + 1] = one.act(t[k], X[k])
            X[k + 1], _ = plant.step(X[k], U[k + 1], dt, np.eye(3), np.eye(1))
    batched = AdaptiveLqr(3, 1, np.eye(3), np.eye(1), K0, config=config)
    events_batch = []
    for a, b in [(0, 7), (7, 1234), (1234, 1235), (1235, t.size)]:
        events_batch += batched.observe_batch(t[a:b], X[a:b], U[a:b])
    assert [(e.t, e.kind) for e in events_one] == [(e.t, e.kind) for e in events_batch]
    np.testing.assert_allclose(batched.policy_gain, one.policy_gain, rtol=1e-12, atol=1e-14)


def test_forgetting_weighs_each_row_by_lambda():
    # G <- λ G + z z' per sub-interval with λ = exp(-h / τ)
    learner = AdaptiveLqr(2, 1, np.eye(2), np.eye(1), np.zeros((1, 2)),
                          config=AdaptiveLqrConfig(T=1.0, n=10, forgetting=2.0, probing=ProbingConfig(kind="none")))
    assert learner._lam == pytest.approx(np.exp(-0.1 / 2.0))
    rng = np.random.default_rng(0)
    learner.observe(0.0, rng.normal(size=2), np.zeros(1))
    G_prev = learner._G.copy()
    learner.observe(0.1, rng.normal(size=2), np.ones(1))  # closes the first sub-interval
    z, _, _ = learner._regression_row(learner._rows.last)
    np.testing.assert_allclose(learner._G, learner._lam * G_prev + np.outer(z, z))


@pytest.mark.parametrize("kwargs,field", [
    ({"model": "B"}, "model"), ({"T": 0.0}, "T"), ({"n": 0}, "n"), ({"forgetting": -1.0}, "forgetting"),
    ({"cond_max": 0.0}, "cond_max"), ({"delta2": 0.0}, "delta2"), ({"detect_consecutive": 0}, "detect_consecutive"),
    ({"probing": {"kind": "loud"}}, "probing.kind"),
])
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ConfigError) as err:
        AdaptiveLqrConfig(**kwargs).validated()
    assert err.value.field == field


def test_model_a_needs_b():
    with pytest.raises(ConfigError) as err:
        AdaptiveLqr(2, 1, np.eye(2), np.eye(1), np.zeros((1, 2)), None, AdaptiveLqrConfig(model="A"))
    assert err.value.field == "B"


SCENARIO = {
    "duration": 2.0, "rate_hz": 1000.0,
    "plant": {"type": "mass_spring", "masses": [1.0, 1.0], "springs": [1.0, 1.0, 30.0]},
    "x0": [0.1, 0.0, 0.0, 0.0],
    "controllers": {"ce": {"type": "adaptive_lqr", "model": "A", "initial_gain": [[0, 0, 0, 4]]}},
}


def test_scenario_entry_builds_the_learner_with_the_plants_b():
    scenario = parse_scenario(copy.deepcopy(SCENARIO))
    learner = build_controller(scenario.controller("ce"), scenario)
    assert isinstance(learner, AdaptiveLqr) and learner.config.model == "A"
    np.testing.assert_array_equal(learner.B, scenario.plant.B)
    assert learner.config.probing.kind == "none"  # model A does not probe by default (like gpi)
    data = copy.deepcopy(SCENARIO)
    data["controllers"]["ce"] = {"type": "adaptive_lqr", "initial_gain": [[0, 0, 0, 4]]}
    learner = build_controller(parse_scenario(data).controller("ce"), parse_scenario(data))
    assert learner.B is None and learner.config.probing.kind == "sines"  # AB probes (like offpolicy)


@pytest.mark.parametrize("entry,field", [
    ({"type": "adaptive_lqr"}, "controllers.ce.initial_gain"),
    ({"type": "adaptive_lqr", "initial_gain": [[0, 0, 4]]}, "controllers.ce.initial_gain"),
    ({"type": "adaptive_lqr", "initial_gain": [[0, 0, 0, 4]], "window": 1}, "controllers.ce.window"),
    ({"type": "adaptive_lqr", "initial_gain": [[0, 0, 0, 4]], "probing": {"amp": 1}}, "controllers.ce.probing.amp"),
    ({"type": "adaptive_lqr", "initial_gain": [[0, 0, 0, 4]], "model": "C"}, "controllers.ce.model"),
])
def test_bad_scenario_entry_names_the_field(entry, field):
    data = copy.deepcopy(SCENARIO)
    data["controllers"]["ce"] = entry
    with pytest.raises(ConfigError) as err:
        parse_scenario(data)
    assert err.value.field == field
