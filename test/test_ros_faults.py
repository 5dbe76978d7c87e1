"""Faults injected into real node processes: crash of the active controller, shutdown signals,
a GPI controller restarted mid-run, and fuzzed service requests and parameter sets."""

from __future__ import annotations

import ast
import json
import math
import os
import signal
import statistics

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from gpi_ros.faults import measure_failsafe_takeover, measure_shutdown
from gpi_ros.nodes.common import STATUS_QOS
from gpi_ros.process import ProcessGroup
from gpi_ros_interfaces.msg import GpiStatus, PlantState
from gpi_ros_interfaces.srv import InjectDamage, ResetPlant, SelectController
from ros_helpers import Probe


def test_killed_controller_hands_over_to_the_damping_law(tmp_path):
    # 20 crashes (SIGKILL) of the selected controller; fail-safe timeout 20 ms at 1 kHz
    trials = measure_failsafe_takeover(20, tmp_path, failsafe_timeout=0.02)
    delays = [t.delay_s for t in trials]
    stalls = sum(t.stalled_before for t in trials)
    print(f"fail-safe takeover after a crash: median {1e3 * statistics.median(delays):.1f} ms, "
          f"max {1e3 * max(delays):.1f} ms over {len(delays)} trials; {stalls} fail-safe samples "
          "of a live controller's stall just before a kill")
    assert len(trials) == 20 and all(t.failsafe_source == PlantState.SOURCE_FAILSAFE for t in trials)
    # the timeout counts from the last command received, which precedes the kill by up to a period
    # (more if the controller was stalled by the machine just before): the median waits the timeout
    assert statistics.median(delays) >= 0.015
    assert statistics.median(delays) <= 0.05               # the bound
    assert sorted(delays)[int(0.9 * len(delays))] <= 0.05  # 9 crashes in 10
    # rare outliers: VM stalls (up to ~0.1 s). Without the project's Fast DDS profile about one
    # crash in 30 also blocked the plant's publish for 1 s on the dead reader's shared-memory
    # port mutex (docs/reliability.md); the profile removes that, so no trial may come near 1 s
    assert max(delays) <= 0.5


@pytest.mark.parametrize("executable", ["plant_sim", "gpi_controller", "lqr_controller", "recorder"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_nodes_exit_cleanly_within_two_seconds(tmp_path, executable, sig):
    args = ["--all", "-o", str(tmp_path / "bag")] if executable == "recorder" else []
    seconds, code = measure_shutdown(executable, sig, tmp_path, args)
    assert code == 0 and seconds <= 2.0, (seconds, code)
    if executable == "recorder":
        assert (tmp_path / "bag" / "metadata.yaml").exists()  # finalized


def test_gpi_controller_restarted_mid_run_resumes_from_saved_weights(tmp_path):
    weights = tmp_path / "weights.json"
    ns = "/resume"
    group = ProcessGroup(tmp_path / "logs")
    probe = Probe()
    try:
        status = probe.subscribe(GpiStatus, f"{ns}/gpi_status", STATUS_QOS)
        states = probe.subscribe(PlantState, f"{ns}/state")
        gpi_args = ["-r", f"__ns:={ns}", "-p", f"weights_file:={weights}", "-p", "learner.T:=3.3",
                    "-p", "learner.sweeps:=20"]
        first = group.start_node("gpi_1", "gpi_controller", gpi_args)
        group.start_node("plant", "plant_sim", ["-r", f"__ns:={ns}", "-p", "clock_mode:=lockstep",
                                                "-p", "controller:=gpi", "-p", "min_subscribers:=2",
                                                "-p", "lockstep_timeout:=0.05"])
        probe.spin_until(lambda: any(s.event == GpiStatus.EVENT_UPDATE for s in status), 60.0, what="an update")
        os.kill(first.pid, signal.SIGKILL)
        first.popen.wait(timeout=5.0)
        saved = json.loads(weights.read_text())  # the last update saved before the crash
        resumed = group.start_node("gpi_2", "gpi_controller", gpi_args + ["-p", "resume:=true"])
        # the restarted node says which gain it resumed with as it starts (its first gpi_status may already
        # be an update: states queued while it started are learned from in one batch, backlog.py)
        probe.spin_until(lambda: "resumed from" in resumed.log(), 60.0, what="the restarted node's resume line")
        line = next(text for text in resumed.log().splitlines() if "resumed from" in text)
        np.testing.assert_allclose(np.ravel(ast.literal_eval(line.split("K = ", 1)[1].strip())),
                                   np.ravel(saved["gain"]), rtol=1e-12)
        # and it drives the plant again
        states.clear()
        probe.spin_until(lambda: any(s.controller == "gpi" and s.command_on_time for s in states), 30.0,
                         what="the restarted controller driving")
    finally:
        probe.close()
        group.stop()


def test_a_plant_stopped_before_its_duration_still_reports_its_run(tmp_path):
    # `-p duration:=0.0` (run until stopped) and Ctrl-C: the end line, the missed-period figures and the
    # stats file come as when the duration is reached (the user's only record of how the run went)
    ns, stats_file = "/stopped", tmp_path / "stats.json"
    group = ProcessGroup(tmp_path / "logs")
    probe = Probe()
    try:
        states = probe.subscribe(PlantState, f"{ns}/state")
        plant = group.start_node("plant", "plant_sim", ["-r", f"__ns:={ns}", "-p", "duration:=0.0", "-p", "rate_hz:=200.0",
                                                        "-p", "controller:=lqr", "-p", f"stats_file:={stats_file}"])
        group.start_node("lqr", "lqr_controller", ["-r", f"__ns:={ns}"])
        probe.spin_until(lambda: sum(s.controller == "lqr" for s in states) >= 200, 60.0, what="200 answered samples")
        os.kill(plant.pid, signal.SIGINT)
        assert plant.popen.wait(timeout=10.0) == 0
        line = next((text for text in plant.log().splitlines() if "stopped at t = " in text), None)
        assert line is not None and "samples published" in line and "missed periods" in line, plant.log()[-2000:]
        stats = json.loads(stats_file.read_text())
        published = int(line.split(": ", 2)[-1].split(" samples published")[0].rsplit(" ", 1)[-1])
        assert stats["samples"] == published >= 200 and 0.0 <= stats["missed_pct"] <= 100.0
    finally:
        probe.close()
        group.stop()


# ------------------------------------------------------------------------------ fuzzing
names = st.sampled_from(["k1", "k2", "k3", "m1", "m2", "k9", "", "A[1,1]", "x", "K3", "m0"])
values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e3, 1e3))
requests = st.one_of(
    st.builds(lambda n, v, r, x, t: ("damage", InjectDamage.Request(names=n, values=v, reset_state=r, x0=x,
                                                                    at_time=t)),
              st.lists(names, max_size=3), st.lists(values, max_size=3), st.booleans(),
              st.lists(values, max_size=5), values),
    st.builds(lambda s: ("select", SelectController.Request(name=s)), st.text(max_size=12)),
    st.builds(lambda x, r: ("reset", ResetPlant.Request(x0=x, restore_parameters=r)),
              st.lists(values, max_size=5), st.booleans()),
)
param_values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6), st.text(max_size=8),
                         st.booleans(), st.lists(st.floats(-10, 10), max_size=4))
param_names = st.sampled_from(["learner.T", "learner.n", "learner.delta1", "learner.delta2", "learner.mode",
                               "learner.sweeps", "learner.cond_max", "learner.memory", "status_period", "W0",
                               "learner.probing.amplitude", "learner.filter_tau", "nope"])


@pytest.fixture(scope="module")
def fuzz_stack(tmp_path_factory):
    ns = "/fuzz"
    group = ProcessGroup(tmp_path_factory.mktemp("fuzz") / "logs")
    probe = Probe()
    try:
        states = probe.subscribe(PlantState, f"{ns}/state")
        group.start_node("gpi", "gpi_controller", ["-r", f"__ns:={ns}"])
        group.start_node("plant", "plant_sim", ["-r", f"__ns:={ns}", "-p", "controller:=gpi", "-p", "rate_hz:=200.0"])
        probe.spin_until(lambda: len(states) > 20, 30.0, what="states")
        yield ns, group, probe, states
    finally:
        probe.close()
        codes = group.stop()
    assert all(code == 0 for code in codes.values()), codes  # nothing crashed during the fuzzing


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(item=requests)
def test_fuzzed_service_requests_never_crash_the_plant(fuzz_stack, item):
    ns, group, probe, states = fuzz_stack
    kind, request = item
    srv = {"damage": (InjectDamage, "inject_damage"), "select": (SelectController, "select_controller"),
           "reset": (ResetPlant, "reset")}[kind]
    reply = probe.call(srv[0], f"{ns}/{srv[1]}", request, timeout=10.0)
    ok = getattr(reply, "success", getattr(reply, "ok", None))
    assert isinstance(ok, bool) and isinstance(reply.message, str)
    if kind == "damage" and any(not math.isfinite(v) or v < 0 for v in request.values):
        assert not ok  # non-finite and negative values are always refused
    if kind == "select" and ok:  # put the real controller back
        probe.call(SelectController, f"{ns}/select_controller", SelectController.Request(name="gpi"))
    assert all(p.running() for p in group.processes)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=param_names, value=param_values)
def test_fuzzed_parameter_sets_never_crash_the_controller(fuzz_stack, name, value):
    ns, group, probe, states = fuzz_stack
    client = AsyncParameterClient(probe.node, f"{ns}/gpi_controller")
    assert client.wait_for_services(timeout_sec=10.0)
    try:
        param = Parameter(name, value=value)
    except (TypeError, ValueError):
        return  # not representable as a ROS parameter at all
    future = client.set_parameters([param])
    probe.executor.spin_until_future_complete(future, timeout_sec=10.0)
    assert future.done()
    result = future.result().results[0]
    assert isinstance(result.successful, bool)
    if not result.successful:
        assert result.reason  # a refusal says why
    before = states[-1].seq
    probe.spin_until(lambda: states[-1].seq > before, 10.0, what="states still flowing")
    assert all(p.running() for p in group.processes)

