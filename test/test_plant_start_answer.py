"""A realtime plant starts its clock once sample 0 is answered (``start_answer_timeout``).

The plant's wait before sample 0 counts matched endpoints on its own side: its command reader
knows the controller's writer. Discovery may still be half done the other way: in a CI run with
10 % packet loss between two emulated hosts (test_ros_network.py) the controller's writer did not
know the plant's reader for ~3.4 s, its commands went nowhere, and the plant ran the first 34 %
of the run on its fail-safe. Here a controller whose publisher is matched from the start answers
sample 0 only after ``DELAY`` s (the same situation, made deterministic): the clock must wait for
that answer, and nothing of the run may be on the fail-safe. Independent truth: the delay the
test chose, the states' fail-safe flags and their reception times.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from gpi_ros.nodes import cdr
from gpi_ros.nodes.common import STREAM_QOS
from gpi_ros.process import ProcessGroup
from gpi_ros_interfaces.msg import ForceCommand, PlantState
from plant_sim.simulator import FLAG_FAILSAFE

LIB = Path(sys.prefix) / "lib" / "gpi_ros"
RATE = 100.0
DURATION = 2.0
DELAY = 1.0
K = np.array([0.0, 0.0, 0.0, 4.0])  # the damping law

pytestmark = pytest.mark.skipif(not (LIB / "plant_sim").exists(), reason=f"{LIB} missing: run make bootstrap")


def _run(tmp_path: Path, ns: str, answer_after: float | None, extra: list[str]) -> tuple[list, dict, str]:
    """A realtime plant process and a controller here that answers every state, sample 0 only after
    ``answer_after`` s (None: never answers); the states it received (view, reception time), the
    plant's stats and log."""
    stats_file = tmp_path / f"{ns.strip('/')}.json"
    group = ProcessGroup(tmp_path / "logs")
    rclpy.init()
    node = rclpy.create_node("start_answer_ctrl", namespace=ns)
    try:
        pub = node.create_publisher(ForceCommand, "command", STREAM_QOS)
        received: list[tuple[cdr.StateView, float]] = []

        def on_state(data: bytes) -> None:
            msg = cdr.read_state(data, node.get_logger())
            received.append((msg, time.monotonic()))

        node.create_subscription(PlantState, "state", on_state, STREAM_QOS, raw=True)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        plant = group.start_node("plant", "plant_sim", [
            "-r", f"__ns:={ns}", "-p", f"rate_hz:={RATE}", "-p", f"duration:={DURATION}", "-p", "exit_when_done:=true",
            "-p", "controller:=k", "-p", "controllers:=[k]", "-p", "failsafe.timeout:=0.25",
            "-p", f"stats_file:={stats_file}", *extra])
        answered = 0
        deadline = time.monotonic() + 60.0
        while plant.running():
            assert time.monotonic() < deadline, plant.log()[-3000:]
            executor.spin_once(timeout_sec=0.002)
            while answered < len(received):
                msg, at = received[answered]
                if msg.seq == 0 and (answer_after is None or time.monotonic() < at + answer_after):
                    break  # sample 0 waits for its answer (or gets none)
                pub.publish(cdr.encode_command(msg.stamp, msg.seq, [float(-K @ msg.x)], "k"))
                answered += 1
        return received, json.loads(stats_file.read_text()), plant.log()
    finally:
        node.destroy_node()
        rclpy.shutdown()
        group.stop(grace=5.0)


def test_the_clock_waits_for_sample_0s_answer_and_no_period_runs_on_the_failsafe(tmp_path):
    received, stats, log = _run(tmp_path, "/start_answer", DELAY, [])
    seqs = [msg.seq for msg, _ in received]
    assert seqs == list(range(int(DURATION * RATE))), seqs[:20]  # the whole run, in order
    assert not any(msg.flags & FLAG_FAILSAFE for msg, _ in received), [m.seq for m, _ in received
                                                                        if m.flags & FLAG_FAILSAFE][:10]
    assert all(msg.controller == "k" for msg, _ in received[1:])  # the controller drove every period
    # sample 1 went out after the answer to sample 0, not DELAY s of periods before it
    assert received[1][1] - received[0][1] >= DELAY
    assert DELAY <= stats["start_answer_s"] < DELAY + 1.0
    assert "answered by k after" in log and "the clock starts" in log, log[-2000:]
    # the wait is reported apart: the period figures are the run's (a 1 s answer would be their max)
    assert stats["answer_latency_us"]["max"] < 0.5e6 and stats["latency_us"]["max"] < 0.5e6
    assert stats["jitter_us"]["max"] < 0.5e6 and stats["missed_periods"] < 0.1 * DURATION * RATE


def test_a_controller_that_never_answers_is_named_and_the_failsafe_drives(tmp_path):
    received, stats, log = _run(tmp_path, "/start_silent", None, ["-p", "start_answer_timeout:=0.5"])
    assert "0 of the 1 answers it waits for after 0.5 s" in log and "starting anyway" in log, log[-2000:]
    assert 0.5 <= stats["start_answer_s"] < 1.5
    assert [msg.seq for msg, _ in received] == list(range(int(DURATION * RATE)))
    # silent for longer than failsafe.timeout since the start: the damping law drives from step 1
    assert all(msg.flags & FLAG_FAILSAFE for msg, _ in received[1:])
    assert stats["missed_periods"] == int(DURATION * RATE) - 1


def test_a_stop_while_sample_0_waits_for_its_answer_says_the_run_did_not_start(tmp_path):
    # the plant announced "run started" (what harnesses time their faults from) also when a stop came
    # while sample 0 still waited for its answers; no run follows such a stop
    group = ProcessGroup(tmp_path / "logs")
    rclpy.init()
    node = rclpy.create_node("start_stop_ctrl", namespace="/start_stop")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        node.create_publisher(ForceCommand, "command", STREAM_QOS)  # matched, never answers
        received: list[int] = []
        node.create_subscription(PlantState, "state", lambda data: received.append(1), STREAM_QOS, raw=True)
        plant = group.start_node("plant", "plant_sim", [
            "-r", "__ns:=/start_stop", "-p", f"rate_hz:={RATE}", "-p", "controller:=k", "-p", "controllers:=[k]",
            "-p", "start_answer_timeout:=30.0"])
        deadline = time.monotonic() + 60.0
        while not received:  # sample 0 is out: the plant waits for its answer
            assert time.monotonic() < deadline and plant.running(), plant.log()[-3000:]
            executor.spin_once(timeout_sec=0.01)
        plant.popen.send_signal(signal.SIGINT)
        assert plant.popen.wait(timeout=20) == 0, plant.log()[-3000:]
        log = plant.log()
        assert "stopped while sample 0 waited" in log and "the run did not start" in log, log[-2000:]
        assert "run started" not in log, log[-2000:]
        assert len(received) == 1  # no sample after the first
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.shutdown()
        group.stop(grace=5.0)
