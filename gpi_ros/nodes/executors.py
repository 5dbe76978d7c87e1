"""The rclpy executors a node can run on (a light module: rclpy only)."""

from __future__ import annotations

import time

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


class ResilientSpinner:
    """``spin_once`` that survives rclpy 9's EventsExecutor failing to dispatch one event.

    That executor occasionally raises ``RuntimeError: Unable to convert call argument '0' to
    Python object`` from inside ``spin_once`` (seen in a plant being flooded with service
    calls and bad messages); the event is lost but the executor keeps working. A node must
    keep running, so the error is counted and reported at most once per second.
    """

    def __init__(self, executor, logger=None) -> None:
        self.executor = executor
        self.logger = logger
        self.errors = 0
        self._reported = 0.0

    def __call__(self, timeout_sec: float) -> None:
        try:
            self.executor.spin_once(timeout_sec=timeout_sec)
        except RuntimeError as exc:
            if "Unable to convert" not in str(exc):
                raise
            self.errors += 1
            now = time.monotonic()
            if self.logger is not None and now - self._reported > 1.0:
                self._reported = now
                self.logger.warning(f"executor dropped an event ({self.errors} so far): {exc}")

