"""Integration tests over real DDS: damage, switching, bad requests, bad parameters, bad messages.

One shared-layout stack (one plant, the GPI and LQR controllers on the same states)
runs in lockstep as separate OS processes for the whole module; a probe node in the
test process calls the services and reads the streams. Every wait has a deadline.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from gpi_ros.core.lqr import lqr
from gpi_ros.core.scenario import load_scenario
from gpi_ros.nodes.common import LATCHED_QOS
from gpi_ros.process import ProcessGroup
from gpi_ros.stack import build_stack
from gpi_ros_interfaces.msg import ForceCommand, PlantParams, PlantState
from gpi_ros_interfaces.srv import InjectDamage, SelectController
from plant_sim.models import MassSpringChain
from ros_helpers import Probe

NS = "/svc"
PROBE_NS = "/probe_ctrl"


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    """Plant + gpi + lqr in NS (lockstep, long duration) and a lone gpi controller in PROBE_NS."""
    scenario = load_scenario("config/paper.yaml")
    run = tmp_path_factory.mktemp("svc")
    st = build_stack(scenario, layout="shared", clock_mode="lockstep", controllers=["gpi", "lqr"], namespace=NS,
                     select="gpi", extra_subscribers=1)
    for node in st.nodes:
        if node.executable == "plant_sim":
            node.parameters["duration"] = 0.0  # run until stopped
            node.parameters["exit_when_done"] = False
    params = st.write_params(run / "params.yaml")
    group = ProcessGroup(run / "logs")
    probe = Probe()
    try:
        for node in st.nodes:
            group.start_node(node.label, node.executable, node.ros_args(params))
        group.start_node("lone_gpi", "gpi_controller", ["-r", f"__ns:={PROBE_NS}"])
        states = probe.subscribe(PlantState, f"{NS}/state")
        probe.subscribe(ForceCommand, f"{NS}/command")
        probe.subscribe(PlantParams, f"{NS}/plant_params", LATCHED_QOS)
        group.wait(lambda: (probe.spin_for(0.05) or len(states) > 100), 30.0, what="state samples")
        yield group, probe, scenario
    finally:
        probe.close()
        codes = group.stop()
        print(group.logs()[-3000:])
    assert all(code in (0, -2) for code in codes.values()), codes


def _fresh(probe: Probe, topic: str, count: int, timeout: float = 20.0):
    """The next ``count`` messages of ``topic`` (messages seen so far are dropped)."""
    store = probe.messages[topic]
    store.clear()
    probe.spin_until(lambda: len(store) >= count, timeout, what=f"{count} messages on {topic}")
    return list(store)


def _by_seq(states):
    return {s.seq: s for s in states}


def test_damage_changes_dynamics_at_next_period(stack):
    group, probe, scenario = stack
    states = probe.messages[f"{NS}/state"]
    reply = probe.call(InjectDamage, f"{NS}/inject_damage",
                       InjectDamage.Request(names=["k1"], values=[1.7], reset_state=False, at_time=0.0))
    assert reply.success, reply.message
    probe.spin_until(lambda: any(s.revision >= 1 for s in states), 20.0, what="revision 1")
    probe.spin_for(0.2)
    seen = _by_seq(states)
    first = min(s.seq for s in states if s.revision >= 1)
    t_first = seen[first].header.stamp.sec + 1e-9 * seen[first].header.stamp.nanosec
    assert t_first == pytest.approx(reply.effective_time, abs=1e-9)
    old = MassSpringChain([1, 1], [1, 1, 30], [2])
    new = old.with_parameters({"k1": 1.7})
    dt = 1.0 / scenario.rate_hz
    zoh_old, zoh_new = old.zoh(dt, scenario.Q, scenario.R), new.zoh(dt, scenario.Q, scenario.R)
    # step into the first damaged sample: old model; the step after it: new model
    a, b, c = seen[first - 1], seen[first], seen[first + 1]
    x_b_old, _ = zoh_old.step(np.array(a.x), np.array(b.u_applied))
    np.testing.assert_allclose(b.x, x_b_old, rtol=1e-12, atol=1e-15)
    x_c_new, _ = zoh_new.step(np.array(b.x), np.array(c.u_applied))
    x_c_old, _ = zoh_old.step(np.array(b.x), np.array(c.u_applied))
    np.testing.assert_allclose(c.x, x_c_new, rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(x_c_new - x_c_old)) > 1e-9  # the two models are distinguishable here
    assert b.flags & PlantState.FLAG_DAMAGED and not a.flags & PlantState.FLAG_DAMAGED


def test_switch_changes_applied_command_within_one_period(stack):
    group, probe, scenario = stack
    states = probe.messages[f"{NS}/state"]
    states.clear()
    reply = probe.call(SelectController, f"{NS}/select_controller", SelectController.Request(name="lqr"))
    assert reply.ok and reply.previous == "gpi", reply.message
    probe.spin_until(lambda: any(s.controller == "lqr" for s in states), 20.0, what="lqr applied")
    probe.spin_for(0.2)
    seen = _by_seq(states)
    j = min(s.seq for s in states if s.controller == "lqr")
    assert seen[j].flags & PlantState.FLAG_SWITCHED
    assert all(s.controller == "gpi" for s in states if s.seq < j)       # atomic: nothing mixed
    assert all(s.controller == "lqr" for s in states if s.seq >= j)
    # the force applied over the first lqr period is LQR's answer to the previous sample
    K = lqr(scenario.plant.A, scenario.plant.B, scenario.Q, scenario.R).K
    np.testing.assert_allclose(seen[j].u_applied, -K @ np.array(seen[j - 1].x), rtol=1e-12, atol=1e-15)
    back = probe.call(SelectController, f"{NS}/select_controller", SelectController.Request(name="gpi"))
    assert back.ok and back.previous == "lqr"


@pytest.mark.parametrize("names, values, x0, field", [
    (["k9"], [1.0], [], "k9"),
    (["k3"], [-1.0], [], "k3"),
    (["m1"], [0.0], [], "m1"),
    (["k3"], [math.nan], [], "k3"),
    (["k3", "k2"], [1.0], [], "values"),
    (["k1", "k1"], [-1.0, 0.0], [], "k1: given more than once"),  # found by the fuzz test: not the last one silently
    (["k3"], [1.0], [0.1, 0.0], "x0"),
    ([], [], [], "names"),
])
def test_bad_damage_requests_are_refused_and_plant_keeps_running(stack, names, values, x0, field):
    group, probe, _ = stack
    request = InjectDamage.Request(names=names, values=values, reset_state=bool(x0), x0=x0, at_time=0.0)
    reply = probe.call(InjectDamage, f"{NS}/inject_damage", request)
    assert not reply.success
    assert field in reply.message
    before = probe.messages[f"{NS}/state"][-1].seq if probe.messages[f"{NS}/state"] else 0
    after = _fresh(probe, f"{NS}/state", 5)
    assert after[-1].seq > before


def test_unknown_controller_is_refused(stack):
    group, probe, _ = stack
    reply = probe.call(SelectController, f"{NS}/select_controller", SelectController.Request(name="nope"))
    assert not reply.ok and "nope" in reply.message and reply.previous == "gpi"


def _set(probe: Probe, node: str, param: Parameter):
    client = AsyncParameterClient(probe.node, node)
    assert client.wait_for_services(timeout_sec=10.0)
    future = client.set_parameters([param])
    probe.executor.spin_until_future_complete(future, timeout_sec=10.0)
    assert future.done()
    return future.result().results[0]


@pytest.mark.parametrize("name, value, fragment", [
    ("learner.T", -1.0, "T"),
    ("learner.n", 5, "n"),
    ("learner.mode", "fast", "mode"),
    ("learner.delta2", 1e-12, "delta2"),
    ("name", "other", "read-only"),
])
def test_bad_parameters_are_rejected(stack, name, value, fragment):
    group, probe, _ = stack
    result = _set(probe, f"{NS}/gpi", Parameter(name, value=value))
    assert not result.successful
    assert fragment in result.reason


def test_valid_parameter_change_is_accepted(stack):
    group, probe, _ = stack
    result = _set(probe, f"{NS}/gpi", Parameter("learner.delta2", value=0.5))
    assert result.successful, result.reason
    assert _fresh(probe, f"{NS}/command", 3)  # still answering


def test_bad_messages_are_ignored(stack):
    group, probe, _ = stack
    cmd_pub = probe.publisher(ForceCommand, f"{NS}/command")
    for u in ([math.nan], [1.0, 2.0], []):
        cmd_pub.publish(ForceCommand(source="gpi", state_seq=0, u=u))
    states = _fresh(probe, f"{NS}/state", 50)
    assert all(np.all(np.isfinite(s.u_applied)) and len(s.u_applied) == 1 for s in states)
    # a controller given a malformed state answers nothing, then answers the next good one
    commands = probe.subscribe(ForceCommand, f"{PROBE_NS}/command")
    state_pub = probe.publisher(PlantState, f"{PROBE_NS}/state")
    probe.spin_until(lambda: state_pub.get_subscription_count() >= 1, 10.0, what="lone controller")
    state_pub.publish(PlantState(seq=1, x=[0.1, 0.0, 0.0], u_applied=[0.0]))
    state_pub.publish(PlantState(seq=2, x=[0.1, math.inf, 0.0, 0.0], u_applied=[0.0]))
    state_pub.publish(PlantState(seq=3, x=[0.1, 0.0, 0.0, 0.0], u_applied=[0.0]))
    probe.spin_until(lambda: len(commands) >= 1, 10.0, what="a command from the lone controller")
    probe.spin_for(0.2)
    assert [c.state_seq for c in commands] == [3]
    assert commands[0].u == pytest.approx([-0.0])  # W0: u = -4 x2' = 0 at this state
