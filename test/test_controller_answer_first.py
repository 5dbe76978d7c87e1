"""A realtime plant's decision samples are answered before the learner decides, then corrected.

A sample that ends a sub-interval may change the policy. From a lockstep plant (``FLAG_LOCKSTEP``)
the controller learns first and answers once (the offline runner's order); from a realtime plant
it answers at once with the current policy, learns, and sends the corrected command for the same
sample when the decision changed it. Independent truth: the same learner fed the same samples
offline, its command for each sample before and after learning from it.
"""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from gpi_ros.core.scenario import make_gpi_learner
from gpi_ros.nodes.common import STREAM_QOS
from gpi_ros.nodes.gpi_controller import GpiControllerNode
from gpi_ros.nodes.executors import make_executor, release_nodes
from gpi_ros_interfaces.msg import ForceCommand, PlantState
from ros_helpers import wait_matched
from test_controller_backlog import K0, _states

STEPS = 2000
OPTIONS = {"initial_gain": np.array(K0), "T": 1.0, "n": 30, "probing": {"kind": "none"}}


def _offline_commands(traj, msgs):
    """Per sample: (command before learning from it, command after), from the learner offline."""
    B, Q, R = np.array([[0.0], [0.0], [0.0], [1.0]]), np.eye(4), np.eye(1)
    learner = make_gpi_learner(OPTIONS, B, Q, R)
    out = []
    for k, msg in enumerate(msgs):
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec  # t as the node reads it
        before = learner.act(t, traj.x[k])
        learner.observe(t, traj.x[k], traj.u[k])
        out.append((before, learner.act(t, traj.x[k])))
    return out


def _commands_per_sample(node, msgs, flags: int) -> dict[int, list[np.ndarray]]:
    """Publish the samples one at a time (each once its answers are in); the commands by state seq."""
    helper = rclpy.create_node("answer_first_probe", namespace="/answer_first")
    got: dict[int, list[np.ndarray]] = defaultdict(list)
    helper.create_subscription(ForceCommand, "command", lambda c: got[c.state_seq].append(np.array(c.u)), STREAM_QOS)
    state_pub = helper.create_publisher(PlantState, "state", STREAM_QOS)
    executor = make_executor("events")
    executor.add_node(node)
    executor.add_node(helper)
    wait_matched(executor, state_pub, node)
    try:
        for msg in msgs:
            msg.flags = flags
            state_pub.publish(msg)
            deadline = time.monotonic() + 10.0
            while not got[msg.seq]:
                assert time.monotonic() < deadline, f"no answer to sample {msg.seq}"
                executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 0.5  # a late correction would still arrive
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)  # the caller destroys it
        release_nodes(executor, [helper])  # off the executor before destroy_node (gpi_ros.nodes.executors)
    return got


def _node() -> GpiControllerNode:
    return GpiControllerNode(namespace="/answer_first", parameter_overrides=[
        Parameter("initial_gain", value=K0[0]), Parameter("learner.T", value=1.0), Parameter("learner.n", value=30),
        Parameter("learner.probing.kind", value="none")])


@pytest.mark.parametrize("plant", ["realtime", "lockstep"])
def test_decision_samples_are_answered_first_and_corrected_only_for_a_realtime_plant(ros, plant):
    traj, msgs = _states(STEPS)
    truth = _offline_commands(traj, msgs)
    changed = [k for k, (before, after) in enumerate(truth) if not np.array_equal(before, after)]
    assert changed, "the learner must change its command at some sample (an update) for this test to mean anything"
    node = _node()
    try:
        got = _commands_per_sample(node, msgs, 0 if plant == "realtime" else PlantState.FLAG_LOCKSTEP)
        for k, (before, after) in enumerate(truth):
            # the command the plant ends up holding for sample k is the offline runner's
            np.testing.assert_allclose(got[k][-1], after, rtol=1e-9, atol=1e-12, err_msg=f"sample {k}")
            if plant == "realtime" and k in changed:
                assert len(got[k]) == 2, k
                np.testing.assert_allclose(got[k][0], before, rtol=1e-9, atol=1e-12)
            else:
                assert len(got[k]) == 1, k
        assert node.corrected == (len(changed) if plant == "realtime" else 0)
        assert (node.answered_before_deciding > len(changed)) == (plant == "realtime")
    finally:
        node.destroy_node()
