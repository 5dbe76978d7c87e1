"""A controller that fell behind learns from every queued sample and answers only the newest.

Independent truth: the same learner fed the same samples one by one offline (the learner's
data stay exact), and the seq numbers of the commands (one per backlog, the newest sample's).
The samples are published in bursts while the controller's executor does not spin, so they
queue up in its subscription the way they do when its process stalls.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from gpi_ros.core.controllers import LinearFeedback
from gpi_ros.core.runner import simulate
from gpi_ros.core.scenario import load_scenario, make_gpi_learner
from gpi_ros.nodes.common import STREAM_QOS
from gpi_ros.nodes.executors import EXECUTORS, make_executor, release_nodes
from gpi_ros.nodes.gpi_controller import GpiControllerNode
from gpi_ros.nodes.lqr_controller import LqrControllerNode
from gpi_ros_interfaces.msg import ForceCommand, PlantState
from ros_helpers import wait_matched

ROOT = Path(__file__).resolve().parents[1]

K0 = [[0.0, 0.0, 0.0, 4.0]]
BURST = 250
BURSTS = 8


def _states(steps: int):
    scenario = load_scenario(ROOT / "config" / "paper.yaml")
    traj = simulate(scenario, LinearFeedback(np.array(K0)))  # on-policy data of K0 at 1 kHz
    msgs = []
    for k in range(steps):
        msg = PlantState()
        msg.seq = k
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(traj.t[k]), int(round((traj.t[k] % 1) * 1e9))
        msg.x = traj.x[k].tolist()
        msg.u_applied = traj.u[k].tolist()
        msg.controller = "gpi"
        msgs.append(msg)
    return traj, msgs


def _run_bursts(controller, msgs, executor_kind="single"):
    """Publish ``msgs`` in bursts of BURST without spinning the controller; the commands it sent."""
    helper = rclpy.create_node("backlog_test_probe", namespace="/backlog_test")
    commands: list[ForceCommand] = []
    helper.create_subscription(ForceCommand, "command", commands.append, STREAM_QOS)
    state_pub = helper.create_publisher(PlantState, "state", STREAM_QOS)
    executor = make_executor(executor_kind)  # the nodes' default is the EventsExecutor
    executor.add_node(controller)
    executor.add_node(helper)
    wait_matched(executor, state_pub, controller)
    try:
        for start in range(0, len(msgs), BURST):
            for msg in msgs[start:start + BURST]:
                state_pub.publish(msg)
            time.sleep(0.3)  # nobody spins: the burst queues up in the controller's subscription
            answered = len(commands)
            deadline = time.monotonic() + 10.0
            while not (commands and commands[-1].state_seq == msgs[min(start + BURST, len(msgs)) - 1].seq
                       and len(commands) > answered):
                assert time.monotonic() < deadline, f"no answer to the newest sample of burst {start // BURST}"
                executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(controller)  # the caller destroys it
        release_nodes(executor, [helper])  # off the executor before destroy_node (gpi_ros.nodes.executors)
    return commands


@pytest.mark.parametrize("executor_kind", EXECUTORS)
def test_gpi_controller_learns_every_queued_sample_and_answers_the_newest(ros, executor_kind):
    steps = BURST * BURSTS
    traj, msgs = _states(steps)
    # windows of 1 s: an update after 1.5 s; no probing, so that an answer is -K x of one gain
    options = {"initial_gain": np.array(K0), "T": 1.0, "n": 30, "probing": {"kind": "none"}}
    node = GpiControllerNode(namespace="/backlog_test", parameter_overrides=[
        Parameter("initial_gain", value=K0[0]), Parameter("learner.T", value=1.0), Parameter("learner.n", value=30),
        Parameter("learner.probing.kind", value="none")])
    try:
        commands = _run_bursts(node, msgs, executor_kind)
        # one answer per burst (a burst may arrive split in two), each to the newest sample it had
        assert BURSTS <= len(commands) <= 2 * BURSTS
        assert commands[-1].state_seq == steps - 1
        assert node.backlog.unanswered == steps - len(commands)
        assert node.backlog.deepest > BURST // 2
        # the learner saw every sample: the same learner fed them offline one by one agrees
        B, Q, R = np.array([[0.0], [0.0], [0.0], [1.0]]), np.eye(4), np.eye(1)
        offline = make_gpi_learner(options, B, Q, R)
        assert offline.config == node.learner.config
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs]  # t as the node reads it
        gains = [(0, offline.gain.copy())]  # (first sample the gain acts on, gain)
        for k in range(steps):
            offline.observe(stamps[k], traj.x[k], traj.u[k])
            if not np.array_equal(offline.gain, gains[-1][1]):
                gains.append((k, offline.gain.copy()))
        assert offline.iteration == node.learner.iteration > 0 and len(gains) > 1
        # a backlog is learned with observe_batch: the same sums in another order (1e-9 here offline too)
        np.testing.assert_allclose(node.learner.weights, offline.weights, rtol=1e-7)
        # behind the plant, the newest sample is answered first, with the policy of a learner that
        # has seen at most the samples before it: -K x for a gain the learner had by then
        for command in commands:
            s = command.state_seq
            candidates = [-K @ traj.x[s] for k, K in gains if k <= s]
            assert any(np.allclose(command.u, u, rtol=1e-6, atol=1e-12) for u in candidates), s
    finally:
        node.destroy_node()


@pytest.mark.parametrize("executor_kind", EXECUTORS)
def test_lqr_controller_answers_the_newest_queued_sample(ros, executor_kind):
    _, msgs = _states(BURST * 2)
    node = LqrControllerNode(namespace="/backlog_test", parameter_overrides=[Parameter("K", value=K0[0])])
    try:
        commands = _run_bursts(node, msgs, executor_kind)
        assert 2 <= len(commands) <= 4 and commands[-1].state_seq == len(msgs) - 1
        np.testing.assert_allclose(commands[-1].u, -np.array(K0) @ np.array(msgs[-1].x), rtol=1e-12)
        assert node.backlog.unanswered == len(msgs) - len(commands)
    finally:
        node.destroy_node()
