"""Fault injection into real node processes: the measurements behind docs/reliability.md.

Used by ``test/test_ros_faults.py`` (asserts) and ``bench/faults.py`` (prints the table).
Every process is started and stopped by a :class:`~gpi_ros.process.ProcessGroup`; every wait
has a deadline.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor

from gpi_ros.nodes.common import STREAM_QOS
from gpi_ros.process import ProcessGroup, local_ros_defaults
from gpi_ros.services import call_service
from gpi_ros_interfaces.msg import PlantState
from gpi_ros_interfaces.srv import SelectController


@dataclass
class TakeoverTrial:
    """One kill of the active controller."""

    controller: str
    delay_s: float        # SIGKILL sent -> first sample published in fail-safe after it (plant's clock)
    failsafe_source: str  # PlantState.controller of that sample
    stalled_before: int = 0  # fail-safe samples published before the kill (the live controller stalled)


class _Listener:
    """A small node in its own context that keeps the latest states of one plant."""

    def __init__(self, ns: str) -> None:
        self.context = rclpy.Context()
        local_ros_defaults()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("fault_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.states: list[PlantState] = []
        self.node.create_subscription(PlantState, f"{ns}/state", self.states.append, STREAM_QOS)

    def spin_until(self, condition, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:g} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def measure_failsafe_takeover(trials: int, log_dir: Path, failsafe_timeout: float = 0.02,
                              rate_hz: float = 1000.0) -> list[TakeoverTrial]:
    """Kill the active controller ``trials`` times; how long until the plant applies its damping law?

    A realtime plant (``failsafe.timeout`` = ``failsafe_timeout``) runs for the whole measurement;
    for each trial a fresh ``lqr_controller`` named ``c<i>`` is started and selected, and once
    it drives the plant it is killed with SIGKILL (a crash: no goodbye). The delay is the
    plant's publish stamp of the first fail-safe sample minus the time the signal was sent.
    """
    ns = "/faults"
    group = ProcessGroup(log_dir)
    listener = _Listener(ns)
    results: list[TakeoverTrial] = []
    try:
        group.start_node("plant", "plant_sim", ["-r", f"__ns:={ns}", "-p", f"rate_hz:={rate_hz}",
                                                "-p", f"failsafe.timeout:={failsafe_timeout}",
                                                "-p", "min_controllers:=0", "-p", "min_subscribers:=1"])
        listener.spin_until(lambda: len(listener.states) > 10, 30.0, "plant states")
        for i in range(trials):
            name = f"c{i}"
            controller = group.start_node(name, "lqr_controller", ["-r", f"__ns:={ns}", "-r", f"__node:={name}",
                                                                   "-p", f"name:={name}"])
            request = SelectController.Request(name=name)
            reply = call_service(listener.executor, listener.node, SelectController, f"{ns}/select_controller",
                                 request, timeout=20.0)
            if not reply.ok:
                raise RuntimeError(f"select {name} refused: {reply.message}")
            listener.states.clear()
            listener.spin_until(lambda: any(s.controller == name and not s.flags & PlantState.FLAG_FAILSAFE
                                            for s in listener.states[-50:]), 60.0, f"{name} driving")
            listener.states.clear()
            killed_at = time.time()
            os.kill(controller.pid, signal.SIGKILL)

            # a sample still in flight at the kill may carry a fail-safe of the live controller's
            # stall (longer than the timeout): counted apart, not taken for the takeover. Each state is
            # looked at once (a listener behind by thousands of states must not rescan them per message).
            seen = {"scanned": 0, "before": 0, "first": None}

            def takeover() -> PlantState | None:
                states = listener.states
                while seen["first"] is None and seen["scanned"] < len(states):
                    s = states[seen["scanned"]]
                    seen["scanned"] += 1
                    if s.flags & PlantState.FLAG_FAILSAFE:
                        if _stamp(s.publish_stamp) >= killed_at:
                            seen["first"] = s
                        else:
                            seen["before"] += 1
                return seen["first"]

            # (60 s: a listener slower than the plant's 1 kHz lags by up to its history, 10 000 samples,
            # and the post-kill samples stay queued behind them; the delay comes from the plant's stamps)
            listener.spin_until(lambda: takeover() is not None, 60.0, "fail-safe after the kill")
            first = seen["first"]
            results.append(TakeoverTrial(name, _stamp(first.publish_stamp) - killed_at, first.controller,
                                         seen["before"]))
            controller.popen.wait(timeout=5.0)
    finally:
        listener.close()
        group.stop()
    return results


def _stamp(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def measure_shutdown(executable: str, sig: int, log_dir: Path, args: list[str] | None = None) -> tuple[float, int]:
    """Start ``executable`` (with non-ROS ``args``), let it run, send ``sig``; returns
    (seconds until it exited, exit code)."""
    group = ProcessGroup(log_dir)
    listener = _Listener("/shutdown_probe")
    try:
        proc = group.start_node(executable, executable, args=args or [])
        # up = its node is on the graph (signal handlers installed, executor spinning)
        listener.spin_until(lambda: not proc.running() or executable in
                            [name for name, _ in listener.node.get_node_names_and_namespaces()], 60.0,
                            f"{executable} on the ROS graph")
        time.sleep(0.5)
        if not proc.running():
            raise RuntimeError(f"{executable} exited early:\n{proc.log()}")
        sent = time.monotonic()
        os.kill(proc.pid, sig)
        code = proc.popen.wait(timeout=10.0)
        return time.monotonic() - sent, code
    finally:
        listener.close()
        group.stop()


def exercise_bad_inputs(log_dir: Path) -> list[tuple[str, str]]:
    """Send bad service requests, parameters and messages to a running plant and GPI controller.

    Returns ``(input, observed reply or behaviour)`` rows; ends by checking that both nodes
    are still running and the plant still publishes.
    """
    import math

    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from gpi_ros_interfaces.msg import ForceCommand
    from gpi_ros_interfaces.srv import InjectDamage

    ns = "/bad"
    group = ProcessGroup(log_dir)
    listener = _Listener(ns)
    rows: list[tuple[str, str]] = []
    try:
        group.start_node("gpi", "gpi_controller", ["-r", f"__ns:={ns}"])
        group.start_node("plant", "plant_sim", ["-r", f"__ns:={ns}", "-p", "controller:=gpi",
                                                "-p", "controllers:=[gpi, lqr]"])
        listener.spin_until(lambda: len(listener.states) > 10, 30.0, "plant states")

        def call(srv, name, request):
            return call_service(listener.executor, listener.node, srv, f"{ns}/{name}", request, timeout=10.0)

        for names, values, x0, label in ((["k9"], [1.0], [], "unknown parameter k9"),
                                          (["k3"], [-1.0], [], "negative stiffness k3 = -1"),
                                          (["m1"], [0.0], [], "zero mass m1 = 0"),
                                          (["k3"], [math.nan], [], "k3 = NaN"),
                                          (["k3", "k2"], [1.0], [], "two names, one value"),
                                          (["k3"], [0.3], [0.1, 0.0], "reset state of the wrong length")):
            reply = call(InjectDamage, "inject_damage", InjectDamage.Request(names=names, values=values,
                                                                             reset_state=bool(x0), x0=x0))
            rows.append((f"inject_damage: {label}", f"success={reply.success}: {reply.message}"))
        reply = call(SelectController, "select_controller", SelectController.Request(name="nope"))
        rows.append(("select_controller: unknown controller 'nope'", f"ok={reply.ok}: {reply.message}"))
        client = AsyncParameterClient(listener.node, f"{ns}/gpi_controller")
        client.wait_for_services(timeout_sec=10.0)
        for name, value in (("learner.T", -1.0), ("learner.n", 5), ("learner.mode", "fast"),
                            ("learner.delta2", 1e-12), ("name", "other")):
            future = client.set_parameters([Parameter(name, value=value)])
            listener.executor.spin_until_future_complete(future, timeout_sec=10.0)
            result = future.result().results[0]
            rows.append((f"set parameter {name} = {value!r}", f"successful={result.successful}: {result.reason}"))
        publisher = listener.node.create_publisher(ForceCommand, f"{ns}/command", STREAM_QOS)
        for u in ([math.nan], [1.0, 2.0]):
            publisher.publish(ForceCommand(source="gpi", state_seq=0, u=u))
        listener.states.clear()
        listener.spin_until(lambda: len(listener.states) > 50, 10.0, "states after bad commands")
        finite = all(all(math.isfinite(v) for v in s.u_applied) and len(s.u_applied) == 1 for s in listener.states)
        rows.append(("ForceCommand with u = [NaN] and u of length 2",
                     f"ignored with a throttled warning; applied forces stay finite: {finite}"))
        alive = all(p.running() for p in group.processes)
        rows.append(("after all of the above", f"both nodes running: {alive}; plant still publishing"))
    finally:
        listener.close()
        group.stop()
    return rows
