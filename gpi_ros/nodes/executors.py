"""The rclpy executors a node can run on (a light module: rclpy only)."""

from __future__ import annotations

import sys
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


def release_nodes(executor, nodes, timeout: float = 2.0) -> None:
    """Take ``nodes`` off ``executor``, shut the executor down, then destroy the nodes.

    rclpy 9's EventsExecutor registers a callback with the middleware for each subscription,
    publisher event and service of a node it spins; the middleware's threads call it when a message
    or a discovery change (a peer that leaves) comes in. ``destroy_node`` on a node whose callbacks
    are still registered frees the entities while such a callback may run: a segmentation fault in
    ``destroy_node`` (seen when every node of a stack is stopped at once, test/test_signal_bursts.py;
    rclpy issue 1644). The executor's ``shutdown`` clears those callbacks (when it gets the executor's
    spin lock within ``timeout``: nothing else spins it here); ``remove_node`` first, so that neither
    executor holds a node that is destroyed. A shutdown that times out is said on stderr (the nodes are
    destroyed all the same: their own ``destroy_node`` writes the run's reports). ``executor`` may be
    None (its construction failed): the nodes are destroyed alone.
    """
    if executor is not None:
        attached = executor.get_nodes()
        for node in nodes:
            if node in attached:
                executor.remove_node(node)
        if executor.shutdown(timeout_sec=timeout) is False:
            print(f"warning: the executor did not shut down within {timeout:g} s: its nodes are destroyed with "
                  "their middleware callbacks possibly still registered (a crash in destroy_node is possible)",
                  file=sys.stderr, flush=True)
    for node in nodes:
        node.destroy_node()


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

