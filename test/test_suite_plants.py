"""The suite's new plant features: the Duffing chain (plant_sim.models.DuffingChain) and drifts
(ramp events), checked against closed forms and an independent step-by-step simulation."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from gpi_ros.core.controllers import LinearFeedback
from gpi_ros.core.errors import ConfigError
from gpi_ros.core.runner import simulate
from gpi_ros.core.scenario import RAMP_STEP, parse_scenario
from plant_sim.models import DuffingChain, MassSpringChain


def test_duffing_chain_without_cubic_terms_is_the_linear_chain():
    # RK4 at dt = 1 ms against the exact ZOH: local error O((w dt)^5), w < 2.5 rad/s here
    linear = MassSpringChain([1.0, 2.0, 1.5], [1.0, 2.0, 0.5, 1.0], [3])
    duffing = DuffingChain([1.0, 2.0, 1.5], [1.0, 2.0, 0.5, 1.0], [0.0, 0.0, 0.0, 0.0], [3])
    A, B = duffing.linearization()
    np.testing.assert_array_equal(A, linear.A)
    np.testing.assert_array_equal(B, linear.B)
    Q, R = np.eye(6), np.eye(1)
    x_lin = x_duf = np.array([0.1, 0.0, -0.05, 0.2, 0.0, 0.0])
    for k in range(2000):
        u = np.array([np.sin(0.003 * k)])
        x_lin, c_lin = linear.step(x_lin, u, 1e-3, Q, R)
        x_duf, c_duf = duffing.step(x_duf, u, 1e-3, Q, R)
    np.testing.assert_allclose(x_duf, x_lin, atol=1e-12)
    assert c_duf == pytest.approx(c_lin, rel=1e-9)


def test_duffing_chain_conserves_its_energy_without_input():
    # E = sum m v^2 / 2 + sum (k d^2 / 2 + c d^4 / 4) over the springs' elongations d
    masses, springs, cubic = np.array([1.0, 1.5]), np.array([1.0, 1.0, 3.0]), np.array([0.5, 2.0, 0.0])
    plant = DuffingChain(masses, springs, cubic, [2])

    def energy(x: np.ndarray) -> float:
        q, v = x[0::2], x[1::2]
        d = np.array([q[0], q[1] - q[0], -q[1]])
        return float(0.5 * masses @ v**2 + np.sum(0.5 * springs * d**2 + 0.25 * cubic * d**4))

    x = np.array([0.5, 0.0, -0.3, 0.2])
    E0 = energy(x)
    for _ in range(10000):  # 10 s
        x, _ = plant.step(x, np.zeros(1), 1e-3, np.eye(4), np.eye(1))
    assert energy(x) == pytest.approx(E0, rel=1e-9)
    assert plant.with_parameters({"c2": 1.0, "k3": 0.3}).parameters["c2"] == 1.0


def test_duffing_chain_bad_fields_are_named():
    with pytest.raises(ConfigError) as err:
        DuffingChain([1.0, 1.0], [1.0, 1.0, 1.0], [0.0, 1.0])
    assert err.value.field == "plant.cubic"
    with pytest.raises(ConfigError) as err:
        DuffingChain([1.0, 1.0], [1.0, 1.0, 1.0], [0.0, -1.0, 0.0])
    assert err.value.field.startswith("plant.cubic[1]")


RAMP = {
    "duration": 3.0, "rate_hz": 1000.0,
    "plant": {"type": "mass_spring", "masses": [1.0, 1.0], "springs": [1.0, 1.0, 30.0]},
    "x0": [0.1, 0.0, 0.0, 0.0],
    "events": [{"t": 1.0, "set": {"k3": 0.3}, "ramp": 1.0}],
    "controllers": {"damping": {"type": "linear", "K": [[0, 0, 0, 4]]}},
}


def test_a_drift_follows_the_staircase():
    # independent loop: the plant of step j = floor((t - 1) / RAMP_STEP) has
    # k3 = 30 + (0.3 - 30) min(1, j RAMP_STEP / 1 s), each period stepped by its exact ZOH
    scenario = parse_scenario(copy.deepcopy(RAMP))
    traj = simulate(scenario, LinearFeedback(np.array([[0, 0, 0, 4.0]])))
    K = np.array([[0, 0, 0, 4.0]])
    x, Q, R = scenario.x0.copy(), scenario.Q, scenario.R
    for k in range(scenario.steps):
        t = k * 1e-3
        j = max(0, int(np.floor((t - 1.0) / RAMP_STEP + 1e-9))) if t >= 1.0 - 1e-9 else None
        k3 = 30.0 if j is None else 30.0 + (0.3 - 30.0) * min(1.0, j * RAMP_STEP / 1.0)
        plant = MassSpringChain([1.0, 1.0], [1.0, 1.0, k3], [2])
        x, _ = plant.step(x, -K @ x, 1e-3, Q, R)
        assert np.allclose(traj.x[k + 1], x, atol=1e-13), t
    kinds = [kind for _, _, kind in scenario.phase_kinds()]
    assert kinds == ["initial", "ramp", "after_ramp"] and scenario.phase_plants()[2][0] == 2.0


@pytest.mark.parametrize("event,field", [
    ({"t": 1.0, "set": {"k3": 0.3}, "ramp": 0.015}, "events[0].ramp"),   # not a multiple of 20 ms
    ({"t": 1.0, "set": {"k3": 0.3}, "ramp": 2.0}, "events[0].ramp"),     # ends at the duration
    ({"t": 1.0, "set": {}, "ramp": 1.0}, "events[0].ramp"),              # nothing to drift
    ({"t": 1.0, "set": {"k3": 0.3}, "ramp": -1.0}, "events[0].ramp"),
])
def test_bad_ramps_are_refused(event, field):
    data = copy.deepcopy(RAMP)
    data["events"] = [event]
    with pytest.raises(ConfigError) as err:
        parse_scenario(data)
    assert err.value.field == field


def test_an_event_inside_a_drift_is_refused():
    data = copy.deepcopy(RAMP)
    data["events"].append({"t": 1.5, "set": {"k2": 0.5}})
    with pytest.raises(ConfigError) as err:
        parse_scenario(data)
    assert err.value.field == "events[1].t"


def test_a_linear_plant_cannot_drift():
    data = copy.deepcopy(RAMP)
    data["plant"] = {"type": "linear", "A": [[0, 1], [-1, 0]], "B": [[0], [1]]}
    data["x0"] = [0.1, 0.0]
    data["events"] = [{"t": 1.0, "set": {"A[2,1]": -2.0}, "ramp": 1.0}]
    data["controllers"] = {"damping": {"type": "linear", "K": [[0, 1]]}}
    with pytest.raises(ConfigError) as err:
        parse_scenario(data)
    assert err.value.field == "events[0].ramp"
