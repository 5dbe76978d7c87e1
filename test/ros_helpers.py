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
