"""The recorder over real DDS: a lockstep run recorded whole, and SIGINT in the middle of a realtime run.

Real processes (ProcessGroup: loopback discovery, the run's ROS_DOMAIN_ID, bounded
TERM -> KILL), every wait with a deadline. The bags are read with rosbags (the
analysis reader) and with mcap's reader.
"""

from __future__ import annotations

import json
import os
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages
from rosgraph_msgs.msg import Clock

from gpi_ros.analysis import analyze
from gpi_ros.bag import bag_info, read_bag
from gpi_ros.core.runner import run_scenario
from gpi_ros.core.scenario import parse_scenario
from gpi_ros.nodes.common import from_time
from gpi_ros.process import ManagedProcess, ProcessGroup
from ros_helpers import Probe

RATE = 1000
LOCKSTEP_DURATION = 3.0
N = int(LOCKSTEP_DURATION * RATE)


def _plant_args(ns: str, mode: str, duration: float) -> list[str]:
    return ["-r", f"__ns:={ns}", "-p", f"clock_mode:={mode}", "-p", f"duration:={duration}", "-p", "controller:=gpi",
            "-p", "min_subscribers:=2", "-p", "exit_when_done:=true", "-p", "publish_clock:=false"]


def _stop_recorder(proc: ManagedProcess, timeout: float = 10.0) -> int:
    """SIGINT the recorder and wait (bounded) for it to finalize the bag."""
    os.kill(proc.pid, signal.SIGINT)
    try:
        return proc.popen.wait(timeout=timeout)
    except Exception:
        raise AssertionError(f"recorder did not exit {timeout:g} s after SIGINT:\n{proc.log()}") from None


def _printed_counts(log: str) -> dict[str, int]:
    match = re.search(r"^counts: (\{.*\})$", log, flags=re.MULTILINE)
    assert match, f"no counts line in the recorder output:\n{log}"
    return json.loads(match.group(1))


def _states(bag: Path, topic: str) -> list:
    return [m.msg for m in read_bag(bag, [topic])]


# ------------------------------------------------------------------------------ lockstep
@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    """Recorder (state gated on the other topics) + gpi controller + lockstep plant for 3 s."""
    ns = "/rec_ls"
    run = tmp_path_factory.mktemp("rec_lockstep")
    bag = run / "bag"
    group = ProcessGroup(run / "logs")
    try:
        rec = group.start_node("recorder", "recorder",
                               args=[f"{ns}/command", f"{ns}/gpi_status", f"{ns}/plant_params", "--gate",
                                     f"{ns}/state", "-o", str(bag)])
        group.start_node("gpi", "gpi_controller", ["-r", f"__ns:={ns}"])
        plant = group.start_node("plant", "plant_sim", _plant_args(ns, "lockstep", LOCKSTEP_DURATION))
        group.wait(lambda: not plant.running(), 45.0, what="the lockstep plant to publish its duration")
        assert plant.popen.returncode == 0, plant.log()
        code = _stop_recorder(rec)
        assert code == 0, rec.log()
    finally:
        group.stop()
    return ns, bag, rec.log()


def test_lockstep_bag_holds_every_sample(lockstep_run) -> None:
    ns, bag, log = lockstep_run
    info = bag_info(bag)
    assert info.counts[f"{ns}/state"] == N
    assert info.recorder_counts == info.counts == _printed_counts(log)
    states = _states(bag, f"{ns}/state")
    assert [s.seq for s in states] == list(range(N))
    assert [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in states] == [k * 10**6 for k in range(N)]
    # every sample is answered; the answer to the last one may still be in flight at SIGINT
    assert N - 1 <= info.counts[f"{ns}/command"] <= N
    assert info.counts[f"{ns}/plant_params"] == 1
    status = _states(bag, f"{ns}/gpi_status")
    assert status and status[0].event == "status" and status[0].header.stamp.sec == 0  # the one at t = 0
    # mcap's own reader sees the same messages
    mcap_states = [m.ros_msg for m in read_ros2_messages(str(bag / "bag.mcap"), topics=[f"{ns}/state"])]
    assert [m.seq for m in mcap_states] == list(range(N))
    assert np.array_equal([m.x for m in mcap_states], [list(s.x) for s in states])


def test_lockstep_recording_equals_the_offline_simulation(lockstep_run, tmp_path: Path) -> None:
    """The recorded closed loop is the offline runner's, sample for sample (same core, same defaults)."""
    ns, bag, _ = lockstep_run
    scenario = parse_scenario({
        "name": "recorder_live", "duration": LOCKSTEP_DURATION, "rate_hz": float(RATE),
        "plant": {"type": "mass_spring", "masses": [1.0, 1.0], "springs": [1.0, 1.0, 30.0], "actuated": [2]},
        "cost": {"Q": [1.0, 1.0, 1.0, 1.0], "R": 1.0}, "x0": [0.1, 0.0, 0.0, 0.0],
        "controllers": {"gpi": {"type": "gpi", "W0": [0, 0, 0, 0, 0, 0, 0, 0, 0, 4]}}})
    offline = run_scenario(scenario)["gpi"]
    summary = analyze([bag], tmp_path / "analysis")
    recorded = summary["controllers"][ns.strip("/")]
    states = _states(bag, f"{ns}/state")
    X = np.array([s.x for s in states])
    assert np.max(np.abs(X - offline.x[:N])) < 1e-9
    # the plant publishes k = 0 .. N-1; the offline run also has the step into t = 3 s
    assert recorded["J_total"] == pytest.approx(float(np.sum(offline.step_cost[:N])), rel=1e-9)
    assert (tmp_path / "analysis" / "latency.png").is_file()


def test_sigterm_and_duration_finalize_the_bag(tmp_path: Path) -> None:
    """SIGTERM (rclpy's shutdown, like SIGINT) and the end of --duration both close the bag properly."""
    group = ProcessGroup(tmp_path / "logs")
    try:
        term = group.start_node("term", "recorder", args=["--all", "-o", str(tmp_path / "term")])
        timed = group.start_node("timed", "recorder", args=["--all", "--duration", "1.0", "-o", str(tmp_path / "timed")])
        group.wait(lambda: not timed.running(), 20.0, what="the --duration recorder to stop by itself")
        assert timed.popen.returncode == 0, timed.log()
        os.kill(term.pid, signal.SIGTERM)
        assert term.popen.wait(timeout=10.0) == 0, term.log()
    finally:
        group.stop()
    for proc, name in ((term, "term"), (timed, "timed")):
        assert (tmp_path / name / "metadata.yaml").is_file(), proc.log()
        assert bag_info(tmp_path / name).recorder_counts == _printed_counts(proc.log())


def test_gate_opens_after_its_timeout_when_a_named_topic_never_appears(tmp_path: Path) -> None:
    """``--gate`` never deadlocks: a named topic without publisher delays the gated one by --gate-timeout only."""
    from std_msgs.msg import String

    group = ProcessGroup(tmp_path / "logs")
    probe = Probe("gate_test_probe")
    try:
        pub = probe.publisher(String, "/gate_test/chatter")
        rec = group.start_node("recorder", "recorder", args=["/gate_test/never", "--gate", "/gate_test/chatter",
                                                            "--gate-timeout", "1.0", "-o", str(tmp_path / "bag")])
        group.wait(lambda: "recording /gate_test/chatter" in rec.log(), 20.0, what="the gate to open")
        assert "opening the gate after 1 s although /gate_test/never" in rec.log()
        # the subscription is being matched now: publish until messages are recorded (bounded)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and pub.get_subscription_count() == 0:
            probe.spin_for(0.05)
        for i in range(20):
            pub.publish(String(data=f"m{i}"))
            probe.spin_for(0.01)
        assert _stop_recorder(rec) == 0, rec.log()
    finally:
        probe.close()
        group.stop()
    assert [m.msg.data for m in read_bag(tmp_path / "bag")] == [f"m{i}" for i in range(20)]
    assert "/gate_test/never (never recorded)" in rec.log()


# ----------------------------------------------------------------------------- realtime
def test_sigint_mid_run_keeps_everything_received(tmp_path: Path) -> None:
    """SIGINT the recorder during a realtime run: the bag opens and holds every sample up to the signal.

    The plant waits for the controller's and the recorder's state subscriptions
    (``min_subscribers = 2``) before sample 0, so nothing may be missing from seq 0
    on: count == last_seq + 1. The recorder still writes what was queued at the
    signal (``--drain``), so its last sample was published at most a few periods
    before it, if not after: the plant's published count up to the signal is in the
    bag, less at most the messages still in flight.
    """
    ns = "/rec_rt"
    bag = tmp_path / "bag"
    group = ProcessGroup(tmp_path / "logs")
    probe = Probe("recorder_test_probe")
    try:
        sim_time = []
        probe.node.create_subscription(Clock, f"{ns}/progress", lambda m: sim_time.append(from_time(m.clock)), 10)
        rec = group.start_node("recorder", "recorder", args=[f"{ns}/state", f"{ns}/command", f"{ns}/gpi_status",
                                                            f"{ns}/plant_params", "-o", str(bag)])
        group.start_node("gpi", "gpi_controller", ["-r", f"__ns:={ns}"])
        group.wait(lambda: f"recording {ns}/state" in rec.log(), 20.0,
                   what="the recorder subscribed to the state (before the plant exists)")
        plant = group.start_node("plant", "plant_sim", _plant_args(ns, "realtime", 8.0))
        group.wait(lambda: probe.spin_for(0.05) or (sim_time and sim_time[-1] >= 2.5), 20.0,
                   what="2.5 s of realtime run")
        t_signal = time.time()
        assert _stop_recorder(rec) == 0, rec.log()
        assert plant.running(), "the signal was meant to come in the middle of the run"
    finally:
        probe.close()
        group.stop()

    states = _states(bag, f"{ns}/state")
    seqs = [s.seq for s in states]
    first, last = seqs[0], seqs[-1]
    assert first == 0 and len(seqs) == last + 1 == len(set(seqs)), f"samples lost before the signal: {seqs[:3]}"
    assert len(seqs) > 1000, f"only seq {first}..{last} recorded"
    # published up to the signal = last + 1 + the samples published in the last 5 ms (5 periods) at most
    in_flight_s = t_signal - from_time(states[-1].publish_stamp)
    assert in_flight_s < 0.005, f"last recorded sample published {1e3 * in_flight_s:.1f} ms before the signal"
    info = bag_info(bag)
    assert info.recorder_counts == info.counts == _printed_counts(rec.log())
    assert info.counts[f"{ns}/state"] == len(seqs)
    assert sum(1 for _ in read_ros2_messages(str(bag / "bag.mcap"), topics=[f"{ns}/state"])) == len(seqs)
    print(f"realtime SIGINT: recorded seq {first}..{last} ({len(seqs)} samples); the last one was published "
          f"{1e3 * -in_flight_s:+.2f} ms after the signal")
