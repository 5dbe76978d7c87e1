"""Helpers of the ROS 2 integration tests: a probe node with deadlines.

The probe lives in its own rclpy context in the test process; every wait has a
deadline and fails with what was seen so far.
"""

from __future__ import annotations

import time
from typing import Any, Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor

from gpi_ros.nodes.common import STREAM_QOS
from gpi_ros.services import call_service


class Probe:
    """An rclpy node for tests: subscribe, publish, call services, wait with deadlines."""

    def __init__(self, name: str = "test_probe") -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages: dict[str, list[Any]] = {}

    def subscribe(self, msg_type: Any, topic: str, qos=STREAM_QOS) -> list[Any]:
        """Keep every message of ``topic`` in the returned list."""
        store = self.messages.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, store.append, qos)
        return store

    def publisher(self, msg_type: Any, topic: str, qos=STREAM_QOS):
        """A publisher on ``topic``."""
        return self.node.create_publisher(msg_type, topic, qos)

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 10.0) -> Any:
        """Call a service with a deadline."""
        return call_service(self.executor, self.node, srv_type, name, request, timeout)

    def spin_until(self, condition: Callable[[], bool], timeout: float, what: str = "condition") -> None:
        """Spin until ``condition()``; raise AssertionError after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        """Spin for a while (only to let messages arrive; assertions never rely on it alone)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def lockstep_against_offline(scenario, controllers: list[str], out, timeout: float,
                             plant_parameters: dict | None = None,
                             processes: str = "per_node") -> tuple[Any, dict, dict]:
    """Run ``controllers`` of ``scenario`` through the real nodes in lockstep (one plant each,
    recorded; one OS process per node, or the launcher's other ``processes`` layouts) and offline.
    Returns ``(launch result, gpi-ros analyze summary of the bag, offline summary)``: the ROS run
    and its independent truth. ``plant_parameters`` override the plant nodes' parameters (e.g.
    ``lockstep_timeout``; default here 10 s instead of the node's 1 s: a loaded CI machine stalled a
    controller process for 1.2 and 1.8 s, and a plant that steps without the command is no longer the
    offline run)."""
    from gpi_ros.analysis import analyze
    from gpi_ros.core.metrics import summarize
    from gpi_ros.core.runner import run_scenario
    from gpi_ros.launcher import launch
    from gpi_ros.stack import build_stack

    stack = build_stack(scenario, clock_mode="lockstep", controllers=controllers, extra_subscribers=1)
    for node in stack.nodes:
        if node.executable == "plant_sim":
            node.parameters.update({"lockstep_timeout": 10.0, **(plant_parameters or {})})
    result = launch(stack, out / "run", record=True, progress=False, timeout=timeout, processes=processes)
    ros = analyze([result.bag], out / "analysis")
    return result, ros, summarize(scenario, run_scenario(scenario, controllers))


def decisions(summary: dict, name: str, kinds: tuple[str, ...] = ("update", "restart", "halt")) -> list[tuple]:
    """``(t, kind)`` of a controller's learner decisions in a summary (times rounded to 1 µs)."""
    return [(round(e["t"], 6), e["kind"]) for e in summary["controllers"][name]["events"] if e["kind"] in kinds]


def wait_matched(executor, state_pub, controller, timeout: float = 10.0) -> None:
    """Spin ``executor`` until ``state_pub`` reaches the controller and its command publisher a subscriber."""
    deadline = time.monotonic() + timeout
    while state_pub.get_subscription_count() < 1 or controller.command_pub.get_subscription_count() < 1:
        assert time.monotonic() < deadline, "controller and probe did not discover each other"
        executor.spin_once(timeout_sec=0.05)
