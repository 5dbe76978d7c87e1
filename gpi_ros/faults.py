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
from typing import NamedTuple

import rclpy
from rclpy.executors import SingleThreadedExecutor

from gpi_ros.nodes import cdr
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


class _Seen(NamedTuple):
    """The fields of one PlantState the measurements look at."""

    seq: int
    controller: str
    flags: int
    publish_time: float  # publish_stamp, s
    u_applied: tuple[float, ...]


class _Listener:
    """A small node in its own context that keeps the states of one plant.

    The 1 kHz stream is drained in batches straight from the subscription (raw CDR, decoded by
    :mod:`gpi_ros.nodes.cdr`) before every ``spin_once``: one executor round and one rosidl
    conversion per sample fell behind the plant on a slow machine, the reader's 10 000-deep
    queue then held states seconds old, and a wait for "the new controller drives" timed out.
    """

    def __init__(self, ns: str) -> None:
        self.context = rclpy.Context()
        local_ros_defaults()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("fault_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.states: list[_Seen] = []
        self._scanned = 0  # states already looked at by any_new
        self.subscription = self.node.create_subscription(PlantState, f"{ns}/state", self._record, STREAM_QOS,
                                                          raw=True)

    def _record(self, data: bytes) -> None:
        (_, _, _, seq, _, u, controller, _, _, flags, sec, nanosec, _, _, _) = cdr.PLANT_STATE.decode(data)
        self.states.append(_Seen(seq, controller, flags, sec + 1e-9 * nanosec, tuple(u)))

    def any_new(self, predicate) -> bool:
        """Whether a state received since the last call (or :meth:`clear`) satisfies ``predicate``."""
        new, self._scanned = self.states[self._scanned:], len(self.states)
        return any(predicate(s) for s in new)

    def clear(self) -> None:
        """Forget the states received so far."""
        self.states.clear()
        self._scanned = 0

    def drain(self) -> int:
        """Take every state waiting in the subscription; returns how many."""
        taken = 0
        handle = self.subscription.handle
        with handle:
            while (message := handle.take_message(PlantState, True)) is not None:
                self._record(message[0])
                taken += 1
        return taken

    def spin_until(self, condition, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:g} s waiting for {what}")
            if not self.drain():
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
            listener.clear()
            try:
                listener.spin_until(lambda: listener.any_new(lambda s: s.controller == name and
                                                             not s.flags & PlantState.FLAG_FAILSAFE),
                                    60.0, f"{name} driving")
            except TimeoutError as exc:
                raise TimeoutError(f"{exc}\n{_describe(listener, group)}") from None
            listener.clear()
            killed_at = time.time()
            os.kill(controller.pid, signal.SIGKILL)

            # a sample still in flight at the kill may carry a fail-safe of the live controller's
            # stall (longer than the timeout): counted apart, not taken for the takeover. Each state is
            # looked at once (a listener behind by thousands of states must not rescan them per message).
            seen = {"scanned": 0, "before": 0, "first": None}

            def takeover() -> _Seen | None:
                states = listener.states
                while seen["first"] is None and seen["scanned"] < len(states):
                    s = states[seen["scanned"]]
                    seen["scanned"] += 1
                    if s.flags & PlantState.FLAG_FAILSAFE:
                        if s.publish_time >= killed_at:
                            seen["first"] = s
                        else:
                            seen["before"] += 1
                return seen["first"]

            # (60 s: a listener slower than the plant's 1 kHz lags by up to its history, 10 000 samples,
            # and the post-kill samples stay queued behind them; the delay comes from the plant's stamps)
            try:
                listener.spin_until(lambda: takeover() is not None, 60.0, "fail-safe after the kill")
            except TimeoutError as exc:
                raise TimeoutError(f"{exc}\n{_describe(listener, group)}") from None
            first = seen["first"]
            results.append(TakeoverTrial(name, first.publish_time - killed_at, first.controller,
                                         seen["before"]))
            controller.popen.wait(timeout=5.0)
    finally:
        listener.close()
        group.stop()
    return results


def _describe(listener: _Listener, group: ProcessGroup, tail: int = 3000) -> str:
    """What a timed-out wait saw: the last states (source, flags) and each process's state and log tail."""
    recent = [(s.controller, s.flags) for s in listener.states[-5:]]
    lines = [f"listener: {len(listener.states)} states since the last clear, the last: {recent}"]
    for p in group.processes:
        status = "running" if p.running() else f"exited {p.popen.returncode}"
        lines.append(f"--- {p.name} (pid {p.pid}, {status}) ---\n{p.log()[-tail:]}")
    return "\n".join(lines)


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
        listener.clear()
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
