"""GuardedPublisher: a refused publish is counted and logged (first, then every LOG_EVERY-th), never raised."""

from __future__ import annotations

from rclpy._rclpy_pybind11 import RCLError

from gpi_ros.nodes.publish import LOG_EVERY, GuardedPublisher


class _Publisher:
    def __init__(self, refuse: set[int]) -> None:
        self.refuse, self.calls, self.sent = refuse, 0, []

    def publish(self, msg) -> None:
        self.calls += 1
        if self.calls in self.refuse:
            raise RCLError("Failed to publish: cannot publish data")
        self.sent.append(msg)


class _Logger:
    def __init__(self) -> None:
        self.errors: list[str] = []

    def error(self, text: str) -> None:
        self.errors.append(text)


def test_refusals_are_counted_logged_sparsely_and_the_rest_is_sent():
    refuse = set(range(3, 3 + 2 * LOG_EVERY))  # calls 3 .. 2002 refused
    publisher, logger = _Publisher(refuse), _Logger()
    guarded = GuardedPublisher(publisher, logger, "state")
    results = [guarded.publish(i, seq=i) for i in range(1, 2 * LOG_EVERY + 10)]
    assert results.count(False) == len(refuse) == guarded.refused
    assert publisher.sent == [i for i in range(1, 2 * LOG_EVERY + 10) if i not in refuse]
    # the first refusal and the 1000th and 2000th: three lines, each with the seq and the count so far
    assert len(logger.errors) == 3
    assert "state seq 3 not published" in logger.errors[0] and "1 refused so far" in logger.errors[0]
    assert f"{LOG_EVERY} refused so far" in logger.errors[1]
    assert guarded.report() == f"{len(refuse)} state message(s) refused by the middleware (lost)"


def test_nothing_refused_reports_nothing():
    guarded = GuardedPublisher(_Publisher(set()), _Logger(), "command")
    assert guarded.publish("x") and guarded.report() == ""


def test_a_command_reader_matching_after_the_command_gets_it_again(ros):
    # volatile durability: a reader that matches after a write never gets it (the control below);
    # the command publisher re-sends its newest command at every new match
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from gpi_ros.nodes import cdr
    from gpi_ros.nodes.common import STREAM_QOS
    from gpi_ros.nodes.publish import create_command_publisher
    from gpi_ros_interfaces.msg import ForceCommand

    node = rclpy.create_node("resend_probe", namespace="/resend")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        out = create_command_publisher(node, STREAM_QOS)
        plain = node.create_publisher(ForceCommand, "command_plain", STREAM_QOS)  # the control
        sent = [cdr.encode_command((1, 0), seq, [0.5 * seq], "k") for seq in (7, 8)]
        for data in sent:
            out.publish(data, 0)
            plain.publish(data)
        got: dict[str, list[bytes]] = {"command": [], "command_plain": []}
        for topic in got:
            node.create_subscription(ForceCommand, topic, got[topic].append, STREAM_QOS, raw=True)
        deadline = time.monotonic() + 10.0
        while not got["command"] and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 0.5  # anything else in flight
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert got["command"] == [sent[-1]] and out.resent == 1  # the newest only, once
        assert got["command_plain"] == []
    finally:
        node.destroy_node()
