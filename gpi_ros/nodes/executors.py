"""The rclpy executors a node can run on (a light module: rclpy only)."""

from __future__ import annotations

import rclpy.executors

#: ``--executor`` choices.
EXECUTORS = ("events", "single")


def make_executor(kind: str):
    """``events``: rclpy.experimental.EventsExecutor (less CPU per message, the default);
    ``single``: rclpy's SingleThreadedExecutor."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    if kind == "single":
        return rclpy.executors.SingleThreadedExecutor()
    raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {kind!r}")
