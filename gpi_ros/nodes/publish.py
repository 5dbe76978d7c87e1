"""Publishes the middleware refuses: counted and logged, never fatal to a stream.

Fast DDS's ``DataWriter::write`` can fail (rclpy raises ``RCLError: Failed to publish: cannot
publish data``) when it cannot take the writer's lock or make room in its history within the
reliability's ``max_blocking_time`` (100 ms): seen under load right after a matched reader's
process was SIGKILLed (ros2/rclcpp#827, ros2/rmw_fastrtps#310). Uncaught, it ends the
subscription callback or the plant's loop thread, and with it the node. A stream node loses that
one message instead, counts it, logs the first refusal and every 1000th, and says how many it lost
when it shuts down.

A controller's command publisher (:func:`create_command_publisher`) also re-sends its newest
command to a reader that matches after it was sent: with volatile durability a command written
before the writer knew the plant's reader is never delivered, and discovery can complete in
the plant's direction first (the plant's reader knows the writer, the writer does not know the
reader yet: seconds with packet loss, docs/deployment.md). It polls its matched-reader count
(:data:`MATCH_CHECK_S`) instead of taking the publisher's "matched" QoS event: with rclpy's
EventsExecutor a controller with that event callback hung at shutdown in one test run (SIGINT and
SIGTERM ignored for 5 s each, after the plant had left; rclpy#1644 reports crashes of the same
executor when entities with event callbacks are destroyed).
"""

from __future__ import annotations

from rclpy._rclpy_pybind11 import RCLError

#: after the first refusal, every how many one is logged again
LOG_EVERY = 1000
#: how often a controller's command publisher compares its matched-reader count (s)
MATCH_CHECK_S = 0.05


class GuardedPublisher:
    """A publisher whose refused publishes are counted instead of raised.

    Parameters
    ----------
    publisher : rclpy.publisher.Publisher
        The wrapped publisher (typed or raw bytes: ``publish`` passes ``msg`` through).
    logger : rclpy logger
        Where the first and every :data:`LOG_EVERY`-th refusal is reported.
    what : str
        What a message is, for the log (``"command"``, ``"state"``).
    keep_last : bool
        Keep the newest message, with the publisher's matched-reader count when it was sent, for
        :meth:`resend_to_new_readers`.
    """

    def __init__(self, publisher, logger, what: str, keep_last: bool = False) -> None:
        self.publisher = publisher
        self.logger = logger
        self.what = what
        self.refused = 0
        self.resent = 0
        self.keep_last = keep_last
        self._last: tuple[object, int | None, int] | None = None  # (message, seq, readers when sent)

    def publish(self, msg, seq: int | None = None) -> bool:
        """Publish ``msg`` (sample ``seq``, for the log); False (counted, maybe logged) when the
        middleware refuses it."""
        if self.keep_last:  # (0.5 µs)
            self._last = (msg, seq, self.publisher.get_subscription_count())
        try:
            self.publisher.publish(msg)
            return True
        except RCLError as error:
            self.refused += 1
            if self.refused == 1 or self.refused % LOG_EVERY == 0:
                self.logger.error(f"{self.what}{'' if seq is None else f' seq {seq}'} not published ({error}); "
                                  f"{self.refused} refused so far: the node goes on, they are lost")
            return False

    def resend_to_new_readers(self) -> bool:
        """Publish the newest message again when more readers are matched now than when it was sent
        (``keep_last``); True when it was re-sent."""
        if self._last is None:
            return False
        msg, seq, readers_then = self._last
        readers = self.publisher.get_subscription_count()
        self._last = (msg, seq, readers)  # (a reader that left lowers the count: the next one is new)
        if readers <= readers_then:
            return False
        self.resent += 1
        self.logger.info(f"{self.what}{'' if seq is None else f' seq {seq}'} re-sent: {readers - readers_then} "
                         f"reader(s) matched after it was sent ({self.resent} re-sent so far)")
        self.publish(msg, seq)
        return True

    def report(self) -> str:
        """The shutdown line: empty when nothing was refused."""
        if not self.refused:
            return ""
        return f"{self.refused} {self.what} message(s) refused by the middleware (lost)"


def create_command_publisher(node, qos) -> GuardedPublisher:
    """A controller's ``command`` publisher (ForceCommand, raw CDR bytes), guarded; every
    :data:`MATCH_CHECK_S` s it re-sends its newest command if readers have matched since it was
    sent (see the module's docstring)."""
    from gpi_ros_interfaces.msg import ForceCommand

    out = GuardedPublisher(node.create_publisher(ForceCommand, "command", qos), node.get_logger(), "command",
                           keep_last=True)
    node.create_timer(MATCH_CHECK_S, out.resend_to_new_readers)
    return out
