"""Off-policy integral RL (Jiang & Jiang 2012): learns the CARE gain without A or B."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from gpi_ros.core.lqr import is_hurwitz, lqr
from gpi_ros.core.metrics import summarize
from gpi_ros.core.offpolicy import OffPolicyConfig, OffPolicyLearner
from gpi_ros.core.probing import ProbingConfig
from gpi_ros.core.runner import run_scenario, simulate
from gpi_ros.core.scenario import build_controller, load_scenario
from plant_sim.models import LinearPlant


def random_stabilizable(n: int, m: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random (A, B) with a stabilizing K0: A is random (possibly unstable), K0 = the LQR gain of
    (A, B) with other weights, which stabilizes it; B random (controllable with probability 1)."""
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    K0 = lqr(A, B, 10.0 * np.eye(n), 0.1 * np.eye(m)).K
    assert is_hurwitz(A - B @ K0)
    return A, B, K0


def run_learner(learner: OffPolicyLearner, plant: LinearPlant, x0: np.ndarray, duration: float, rate: float,
                Q: np.ndarray, R: np.ndarray) -> list:
    """Closed loop sample by sample: the plant (which knows A and B) is the only model here."""
    dt = 1.0 / rate
    x, u_prev, events = x0.copy(), np.zeros(plant.m), []
    for k in range(int(round(duration * rate)) + 1):
        events += learner.observe(k * dt, x, u_prev)
        u_prev = learner.act(k * dt, x)
        x, _ = plant.step(x, u_prev, dt, Q, R)
    return events


def one_window(learner: OffPolicyLearner, plant: LinearPlant, x0: np.ndarray, rate: float) -> list:
    """A single window of data under ``u = -K0 x + e(t)`` fed in one batch (K is fixed until the
    window's end, so this equals feeding it sample by sample; test_gpi_learner checks batching)."""
    dt, steps = 1.0 / rate, int(round(learner.T * rate))
    zoh = plant.zoh(dt, np.eye(plant.n), np.eye(plant.m))
    X, U = np.zeros((steps + 1, plant.n)), np.zeros((steps + 1, plant.m))
    X[0] = x0
    for k in range(steps):
        U[k + 1] = learner.act(k * dt, X[k])
        X[k + 1] = zoh.Ad @ X[k] + zoh.Bd @ U[k + 1]
    return learner.observe_batch(np.arange(steps + 1) * dt, X, U)


def test_learner_takes_no_model():
    # the constructor has no A and no B: the learner cannot use them
    params = inspect.signature(OffPolicyLearner).parameters
    assert "A" not in params and "B" not in params and "input_map" not in params


@pytest.mark.parametrize("n,m,seed", [(2, 1, 0), (3, 1, 1), (3, 2, 2), (4, 2, 3)])
def test_learned_gain_equals_care_gain_on_random_systems(n, m, seed):
    rng = np.random.default_rng(seed)
    A, B, K0 = random_stabilizable(n, m, rng)
    Q, R = np.eye(n), np.eye(m)
    L = n * (n + 1) // 2
    # exact data up to the trapezoid on x x': O((w dt)^2) with the fastest closed-loop pole w ~ 16 rad/s,
    # at 20 kHz ~ 5e-8 relative, amplified by cond ~ 3e6 of a 4 s window; probing on all the time
    config = OffPolicyConfig(T=4.0, n=3 * (L + m * n), iterations=50, tol=1e-13, cond_max=1e12, delta2=1e9,
                             eager=False,
                             probing=ProbingConfig(kind="sines", amplitude=0.3, duration=0.0, components=6,
                                                   f_min=0.2, f_max=3.0, seed=seed, when="restart",
                                                   scale="absolute"))
    learner = OffPolicyLearner(n, m, Q, R, K0, config)
    events = one_window(learner, LinearPlant(A, B), rng.normal(size=n), 20000.0)
    assert [e.kind for e in events] == ["update"]
    K_star = lqr(A, B, Q, R).K
    assert np.linalg.norm(learner.policy_gain - K_star) / np.linalg.norm(K_star) <= 1e-6
    assert events[0].sweeps > 2  # Kleinman iterations on the batch, not a one-shot fit


def test_windows_without_probing_are_not_fitted_and_the_learner_says_so_once():
    # u = -Kx exactly makes I_ux = -K I_xx: the equations are rank deficient, so no fit is attempted;
    # after stall_windows = 3 such windows with probing off the learner says once that it cannot learn
    rng = np.random.default_rng(7)
    A, B, K0 = random_stabilizable(2, 1, rng)
    learner = OffPolicyLearner(2, 1, np.eye(2), np.eye(1), K0,
                               OffPolicyConfig(T=1.0, n=20, delta2=1e9, probing=ProbingConfig(kind="none")))
    events = run_learner(learner, LinearPlant(A, B), np.array([1.0, -1.0]), 6.0, 1000.0, np.eye(2), np.eye(1))
    assert [(e.kind, e.t) for e in events] == [("stalled", pytest.approx(3.0))]
    assert "probing is off" in events[0].reason and "probing: {kind: sines}" in events[0].reason
    assert learner.stalled_reason == events[0].reason
    np.testing.assert_array_equal(learner.policy_gain, K0)


def test_a_notice_after_an_unconfirmed_update_says_which_gain_stays():
    # probing for 3 s after the start, then none: updates while it lasts (converge_tol = 0: no second
    # update ever confirms one), then windows of u = -Kx, refused; after stall_windows = 3 of them the
    # notice says it cannot learn and that the gain in force is the last update's, with its time
    rng = np.random.default_rng(3)
    A, B, K0 = random_stabilizable(2, 1, rng)
    learner = OffPolicyLearner(2, 1, np.eye(2), np.eye(1), K0, OffPolicyConfig(
        T=1.0, n=20, delta2=1e9, converge_tol=0.0, eager=False,
        probing=ProbingConfig(kind="sines", amplitude=0.3, duration=3.0, components=4, f_min=0.5, f_max=3.0,
                              when="restart", scale="absolute")))
    events = run_learner(learner, LinearPlant(A, B), np.array([1.0, -1.0]), 8.0, 1000.0, np.eye(2), np.eye(1))
    updates = [e.t for e in events if e.kind == "update"]
    stalled = [e for e in events if e.kind == "stalled"]
    assert updates and len(stalled) == 1 and stalled[0].t > updates[-1]
    assert stalled[0].reason.startswith("cannot learn: 3 windows in a row refused")
    assert f"the gain in force is from the update at {updates[-1]:.6g} s; no two updates in a row" in stalled[0].reason
    assert "probing (when: restart) is off now" in stalled[0].reason
    np.testing.assert_array_equal(stalled[0].gain, learner.policy_gain)


def test_paper_scenario_after_damage():
    scenario = load_scenario("config/paper.yaml")
    traj = simulate(scenario, build_controller(scenario.controller("offpolicy"), scenario), "offpolicy")
    summary = summarize(scenario, {"offpolicy": traj})["controllers"]["offpolicy"]
    K_damaged = lqr(scenario.phase_plants()[1][1].A, scenario.plant.B, scenario.Q, scenario.R).K
    # detection within 1 s, then within <= 5 s of post-damage data the gain is within 2 % of K*
    assert summary["detection_delay_s"][0] <= 1.0
    within = [e.t for e in traj.events if e.t > 30.0 and e.kind == "update"
              and np.linalg.norm(e.gain - K_damaged) / np.linalg.norm(K_damaged) <= 0.02]
    assert within and within[0] - 30.0 <= 5.0
    assert summary["gain_error"][1] <= 0.02
    # J over the damaged phase: at least the optimum V*(x0), and better than keeping the damping law
    J = summary["J_phases"][1]["J"]
    assert summary["optimal_cost_from_phase_start"][1] <= J < 0.1659


def test_offpolicy_is_deterministic():
    scenario = load_scenario("config/paper.yaml")
    a = run_scenario(scenario, ["offpolicy"])["offpolicy"]
    b = run_scenario(scenario, ["offpolicy"])["offpolicy"]
    np.testing.assert_array_equal(a.x, b.x)
    assert [(e.t, e.kind) for e in a.events] == [(e.t, e.kind) for e in b.events]


@pytest.mark.parametrize("field, value", [("T", -1.0), ("n", 3), ("iterations", 0), ("delta2", -1.0)])
def test_bad_config_is_rejected(field, value):
    from gpi_ros.core.errors import ConfigError

    with pytest.raises(ConfigError) as err:
        OffPolicyLearner(2, 1, np.eye(2), np.eye(1), np.zeros((1, 2)), OffPolicyConfig(**{field: value}))
    assert err.value.field == field
