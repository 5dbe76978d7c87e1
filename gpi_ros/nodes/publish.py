"""Publishes the middleware refuses: counted and logged, never fatal to a stream.

Fast DDS's ``DataWriter::write`` can fail (rclpy raises ``RCLError: Failed to publish: cannot
publish data``) when it cannot take the writer's lock or make room in its history within the
reliability's ``max_blocking_time`` (100 ms): seen under load right after a matched reader's
process was SIGKILLed (ros2/rclcpp#827, ros2/rmw_fastrtps#310). Uncaught, it ends the
subscription callback or the plant's loop thread, and with it the node. A stream node loses that
one message instead, counts it, logs the first refusal and every 1000th, and says how many it lost
when it shuts down.
"""

from __future__ import annotations

from rclpy._rclpy_pybind11 import RCLError

#: after the first refusal, every how many one is logged again
LOG_EVERY = 1000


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
    """

    def __init__(self, publisher, logger, what: str) -> None:
        self.publisher = publisher
        self.logger = logger
        self.what = what
        self.refused = 0

    def publish(self, msg, seq: int | None = None) -> bool:
        """Publish ``msg`` (sample ``seq``, for the log); False (counted, maybe logged) when the
        middleware refuses it."""
        try:
            self.publisher.publish(msg)
            return True
        except RCLError as error:
            self.refused += 1
            if self.refused == 1 or self.refused % LOG_EVERY == 0:
                self.logger.error(f"{self.what}{'' if seq is None else f' seq {seq}'} not published ({error}); "
                                  f"{self.refused} refused so far: the node goes on, they are lost")
            return False

    def report(self) -> str:
        """The shutdown line: empty when nothing was refused."""
        if not self.refused:
            return ""
        return f"{self.refused} {self.what} message(s) refused by the middleware (lost)"
