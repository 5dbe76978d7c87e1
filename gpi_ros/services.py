"""Calling the plant's services from the command line (pip-only ``ros2 service call``).

``gpi-ros damage k3=0.3 --reset``, ``gpi-ros switch lqr``, ``gpi-ros reset`` each build
a request, call the service of the plant in ``--ns`` with a deadline, print the
reply and exit 0 on success, 1 when the plant refused, 3 when nobody answered.
"""

from __future__ import annotations

import os
from typing import Any

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node

from gpi_ros.core.errors import ConfigError
from gpi_ros.process import local_ros_defaults


class ServiceUnavailable(RuntimeError):
    """No server answered within the deadline."""


def call_service(executor: Executor, node: Node, srv_type: Any, name: str, request: Any,
                 timeout: float = 5.0) -> Any:
    """Call service ``name`` of type ``srv_type`` from ``node`` (spun by ``executor``); wait at most ``timeout`` s."""
    client = node.create_client(srv_type, name)
    try:
        if not client.wait_for_service(timeout_sec=timeout):
            raise ServiceUnavailable(f"service {name} not available after {timeout:g} s "
                                     f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')})")
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=timeout)
        if not future.done():
            raise ServiceUnavailable(f"service {name} did not answer within {timeout:g} s")
        return future.result()
    finally:
        node.destroy_client(client)


def one_shot_call(srv_type: Any, name: str, request: Any, timeout: float = 5.0) -> Any:
    """:func:`call_service` from a temporary node in its own ROS context."""
    local_ros_defaults()  # loopback discovery, the project's Fast DDS profile
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("gpi_ros_cli", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            return call_service(executor, node, srv_type, name, request, timeout)
        finally:
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def parse_assignments(items: list[str]) -> dict[str, float]:
    """``["k3=0.3", "m1=2"]`` -> ``{"k3": 0.3, "m1": 2.0}``; raises ConfigError on bad items."""
    updates: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ConfigError(item, "expected NAME=VALUE, e.g. k3=0.3")
        try:
            updates[name.strip()] = float(value)
        except ValueError:
            raise ConfigError(name, f"expected a number, got {value!r}") from None
    return updates


def service_name(namespace: str, service: str) -> str:
    """``/ns/service`` from a namespace given with or without slashes."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{service}"
