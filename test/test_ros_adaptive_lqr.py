"""The adaptive LQR through the gpi_controller node in lockstep equals the offline simulation.

One short run for the module: the paper's plant for 12 s with k3 = 30 -> 0.3 at 6 s (state
reset), both adaptive-LQR models side by side (one plant each, separate OS processes over DDS),
recorded and analysed. Independent truth: the offline runner on the same scenario.
"""

from __future__ import annotations

import copy

import pytest

from gpi_ros.core.scenario import parse_scenario
from gpi_ros.stack import build_stack
from ros_helpers import decisions, lockstep_against_offline

SCENARIO = {
    "name": "adaptive_lqr_lockstep", "duration": 12.0, "rate_hz": 1000.0,
    "plant": {"type": "mass_spring", "masses": [1.0, 1.0], "springs": [1.0, 1.0, 30.0], "actuated": [2]},
    "x0": [0.1, 0.0, 0.0, 0.0],
    "events": [{"t": 6.0, "set": {"k3": 0.3}, "reset_state": True}],
    "controllers": {
        "ce_ab": {"type": "adaptive_lqr", "initial_gain": [[0, 0, 0, 4]]},
        "ce_a": {"type": "adaptive_lqr", "model": "A", "initial_gain": [[0, 0, 0, 4]]},
    },
}
CONTROLLERS = ["ce_ab", "ce_a"]
DECISIONS = ("update", "restart")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    _, ros, offline = lockstep_against_offline(parse_scenario(copy.deepcopy(SCENARIO)), CONTROLLERS,
                                               tmp_path_factory.mktemp("adaptive_lockstep"), 300.0)
    return ros, offline


def test_node_parameters_select_the_model():
    scenario = parse_scenario(copy.deepcopy(SCENARIO))
    stack = build_stack(scenario, clock_mode="lockstep", controllers=CONTROLLERS)
    params = {node.namespace.strip("/"): node.parameters for node in stack.nodes  # side by side: /<controller>
              if node.executable == "gpi_controller"}
    assert params["ce_a"]["learner.type"] == "adaptive_lqr" and params["ce_a"]["learner.model"] == "A"
    assert params["ce_a"]["model.b"] == [0.0, 0.0, 0.0, 1.0]
    assert "learner.model" not in params["ce_ab"]  # the default, AB


@pytest.mark.parametrize("name", CONTROLLERS)
def test_decisions_and_cost_match_the_offline_runner(run, name):
    ros, offline = run
    in_sim = decisions(offline, name, DECISIONS)
    assert decisions(ros, name, DECISIONS) == in_sim and any(kind == "restart" for _, kind in in_sim)
    for phase_ros, phase_sim in zip(ros["controllers"][name]["J_phases"], offline["controllers"][name]["J_phases"]):
        assert phase_ros["J"] == pytest.approx(phase_sim["J"], rel=0.01), (name, phase_ros, phase_sim)
    assert ros["controllers"][name]["missed_periods"] == 0
