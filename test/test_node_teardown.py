"""Teardown order of the node processes: off the executor, executor shut down, then destroy_node.

rclpy 9's EventsExecutor registers middleware callbacks for the entities of every node it holds;
destroying a node it still holds raced with those callbacks (a segmentation fault in
``destroy_node`` when every process of a stack stopped at once: test/test_signal_bursts.py,
docs/reliability.md). :func:`gpi_ros.nodes.executors.release_nodes` is what ``serve`` (every node
executable, the composed stack) and the recorder call at the end.
"""

from __future__ import annotations

import pytest
from rclpy.node import Node
from std_msgs.msg import Float64

from gpi_ros.nodes.executors import EXECUTORS, make_executor, release_nodes


class _Recorded:
    """Forwards to a real executor and records the calls release_nodes makes."""

    def __init__(self, executor, log: list) -> None:
        self._executor, self._log = executor, log

    def get_nodes(self):
        return self._executor.get_nodes()

    def remove_node(self, node) -> None:
        held = node in self._executor.get_nodes()
        self._log.append(("remove_node", node.get_name(), held))
        self._executor.remove_node(node)

    def shutdown(self, timeout_sec=None):
        self._log.append(("shutdown",))
        return self._executor.shutdown(timeout_sec=timeout_sec)


class _Watched(Node):
    """A node with a publisher and a subscription that notes what the executor holds when destroyed."""

    def __init__(self, name: str, executor, log: list) -> None:
        super().__init__(name)
        self._executor, self._log = executor, log
        self.create_publisher(Float64, "teardown_topic", 10)
        self.create_subscription(Float64, "teardown_topic", lambda msg: None, 10)

    def destroy_node(self) -> None:
        self._log.append(("destroy_node", self.get_name()))
        super().destroy_node()


@pytest.mark.parametrize("kind", EXECUTORS)
def test_release_takes_every_node_off_the_executor_before_destroying_it(ros, kind):
    log: list = []
    executor = make_executor(kind)
    nodes = [_Watched(name, executor, log) for name in ("teardown_a", "teardown_b")]
    for node in nodes:
        executor.add_node(node)
    executor.spin_once(timeout_sec=0.05)
    release_nodes(_Recorded(executor, log), nodes)
    # each node is taken off while the executor still holds it, the executor is shut down (which clears the
    # EventsExecutor's middleware callbacks), and only then is any node destroyed
    assert log == [("remove_node", "teardown_a", True), ("remove_node", "teardown_b", True), ("shutdown",),
                   ("destroy_node", "teardown_a"), ("destroy_node", "teardown_b")]
    assert executor.get_nodes() == []
    with pytest.raises(RuntimeError, match="destruction was requested"):  # destroyed (rclpy's InvalidHandle)
        nodes[0].create_publisher(Float64, "after", 10)


def test_release_destroys_nodes_the_executor_never_held(ros):
    # serve's construction can fail after some nodes exist and before they are added (or with no executor)
    log: list = []
    executor = make_executor("events")
    held, loose = _Watched("teardown_held", executor, log), _Watched("teardown_loose", executor, log)
    executor.add_node(held)
    release_nodes(_Recorded(executor, log), [held, loose])
    assert [entry[0] for entry in log] == ["remove_node", "shutdown", "destroy_node", "destroy_node"]
    other = _Watched("teardown_alone", executor, log)
    release_nodes(None, [other])
    assert log[-1] == ("destroy_node", "teardown_alone")


class _Stuck(_Recorded):
    """An executor whose shutdown does not get its spin lock in time (rclpy returns False)."""

    def shutdown(self, timeout_sec=None):
        self._log.append(("shutdown",))
        return False


def test_a_shutdown_that_times_out_is_said_and_the_nodes_are_still_destroyed(ros, capfd):
    log: list = []
    executor = make_executor("events")
    node = _Watched("teardown_stuck", executor, log)
    executor.add_node(node)
    release_nodes(_Stuck(executor, log), [node], timeout=0.25)
    assert "did not shut down within 0.25 s" in capfd.readouterr().err
    assert log[-1] == ("destroy_node", "teardown_stuck")
    executor.shutdown(timeout_sec=1.0)
