"""gpi_controller tells the user once when its learner cannot learn (issue 12, goal 3), and its
parameter defaults are the scenario entries' defaults (the same learner settings)."""

from __future__ import annotations

import numpy as np
from rclpy.serialization import serialize_message
import pytest
import rclpy
from rclpy.parameter import Parameter

from gpi_ros.core.controllers import LinearFeedback
from gpi_ros.core.runner import simulate
from gpi_ros.core.scenario import make_gpi_learner, make_offpolicy_learner, parse_scenario
from gpi_ros.nodes.gpi_controller import GpiControllerNode
from gpi_ros_interfaces.msg import GpiStatus, PlantState

DAMPED_A = [[0, 1, 0, 0], [-4, -3, 1, 0], [0, 0, 0, 1], [1, 0, -5, -3.5]]  # decays within ~2 s
K0 = [[0.1, 0.1, 0.2, 0.5]]


class _Log:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text, **_):
        self.warnings.append(text)

    def info(self, text, **_):
        pass


def _node(overrides: dict) -> GpiControllerNode:
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return GpiControllerNode(namespace="/notice_test", parameter_overrides=params)


def test_stalled_learner_says_so_once_in_the_log_and_in_gpi_status(ros):
    # the case: a well-damped plant, no probing, windows at the paper's T: every window refused
    scenario = parse_scenario({"duration": 25.0, "rate_hz": 1000.0, "x0": [0.1, 0, 0, 0],
                               "plant": {"type": "linear", "A": DAMPED_A, "B": [[0], [0], [0], [1]]},
                               "controllers": {"k0": {"type": "linear", "K": K0}}})
    traj = simulate(scenario, LinearFeedback(np.array(K0, float)))  # the states the node would see under K0
    node = _node({"initial_gain": [float(v) for v in K0[0]], "learner.T": 6.6, "learner.n": 30,
                  "learner.eager": False, "learner.probing.kind": "none"})
    try:
        log, statuses = _Log(), []
        node.get_logger = lambda: log
        node.status_pub.publish = statuses.append
        for k in range(traj.t.shape[0]):
            msg = PlantState()
            msg.seq = k
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(traj.t[k]), int(round((traj.t[k] % 1) * 1e9))
            msg.x = traj.x[k].tolist()
            msg.u_applied = traj.u[k].tolist()
            msg.controller = "gpi"
            # as the node receives it: raw CDR bytes (it acts with K0 too, so the data are on-policy)
            node._on_state(serialize_message(msg))
        stalled = [s for s in statuses if s.event == GpiStatus.EVENT_STALLED]
        assert len(stalled) == 1  # said once
        assert "cannot learn" in stalled[0].reason and "probing is off" in stalled[0].reason
        assert stalled[0].notice == stalled[0].reason
        assert [w for w in log.warnings if "cannot learn" in w] == [f"gpi: {stalled[0].reason}"]
        later = [s for s in statuses if s.event == GpiStatus.EVENT_STATUS and s.header.stamp.sec > stalled[0].header.stamp.sec]
        assert later and all(s.notice == stalled[0].reason and not s.probing for s in later)  # it stays visible
    finally:
        node.destroy_node()


@pytest.mark.parametrize("kind", ["gpi", "offpolicy"])
def test_node_defaults_are_the_scenario_defaults(ros, kind):
    node = _node({"learner.type": kind, "initial_gain": [0.0, 0.0, 0.0, 4.0]})
    try:
        B, Q, R = np.array([[0.0], [0.0], [0.0], [1.0]]), np.eye(4), np.eye(1)
        options = {"initial_gain": [[0.0, 0.0, 0.0, 4.0]]}  # a scenario entry with only type and initial_gain
        entry = make_gpi_learner(options, B, Q, R) if kind == "gpi" else make_offpolicy_learner(options, 4, 1, Q, R)
        assert node.learner.config == entry.config
    finally:
        node.destroy_node()


@pytest.mark.parametrize("kind", ["gpi", "offpolicy"])
def test_node_probing_cap_is_the_scenario_rule_for_a_large_plant(ros, kind):
    # the 6-mass chain (n = 12, L = 78): unset, the probing cap is LEARN_WINDOWS (4) windows, not 30 s;
    # learner.probing.duration < 0 is the parameter's "unset", a value >= 0 is taken as given
    n = 12
    b = [0.0] * (n - 1) + [1.0]
    gain = [0.0] * (n - 1) + [1.0]
    B, Q, R = np.array(b).reshape(n, 1), np.eye(n), np.eye(1)
    entry = (make_gpi_learner({"initial_gain": [gain]}, B, Q, R) if kind == "gpi"
             else make_offpolicy_learner({"initial_gain": [gain]}, n, 1, Q, R))
    given = {"learner.type": kind, "model.n": n, "initial_gain": gain}
    if kind == "gpi":  # the off-policy learner needs no B: a user does not give model.b for it
        given["model.b"] = b
    node = _node(given)
    try:
        assert node.learner.config == entry.config
        T = node.learner.config.T
        assert T > 7.5 and node.learner.config.probing.duration == pytest.approx(4 * T)
    finally:
        node.destroy_node()
    node = _node({"learner.type": kind, "model.n": n, "model.b": b, "initial_gain": gain,
                  "learner.probing.duration": 12.5})
    try:
        assert node.learner.config.probing.duration == 12.5
    finally:
        node.destroy_node()


def test_gpi_without_model_b_on_a_plant_other_than_the_papers_is_refused_by_name(ros):
    # the paper's B is the default for n = 4, m = 1 only; a 6-state gpi_controller must be told B
    with pytest.raises(Exception, match="model.b"):
        _node({"model.n": 6, "initial_gain": [0.0] * 5 + [1.0]})
