"""A controller that fell behind answers the newest state sample only (it still learns from all).

When a controller's process stalls (the machine, a window-closing fit, the GIL of a composed
process), the plant's samples queue up in the subscription. An answer to any of them but the
newest is useless: the plant already stepped past that sample's period and holds the last
command it got in time (it counts the period as missed). Answering every queued sample, as an
executor callback per message does, only delays the answer to the newest one further, so one
stall turns into a cascade of late periods until the backlog is worked off.

:class:`StateBacklog` takes, inside the callback of the oldest sample, every sample the
subscription holds at that moment; the controller feeds all of them in order to its learner
(the learner's data stay exact: every sample, the force the plant applied) and answers the last
one. The samples it did not answer are counted (:attr:`StateBacklog.unanswered`), and the
controller says so in its log. In lockstep the plant waits for each answer, nothing queues, and
the controller runs exactly as before.
"""

from __future__ import annotations

import math
import time
from typing import Any


class StateBacklog:
    """Drains a raw subscription: the sample being handled plus every sample queued behind it.

    Parameters
    ----------
    subscription
        A ``raw=True`` rclpy subscription (its callback gets the serialized bytes).
    limit
        At most this many samples are taken per callback (the rest wait for the next one), so
        a flood cannot hold the executor for long.
    """

    def __init__(self, subscription: Any, limit: int = 1000, log_period: float = 5.0) -> None:
        self.subscription = subscription
        self.limit = int(limit)
        self.log_period = float(log_period)
        self._logged = -math.inf
        #: callbacks that found samples queued behind theirs
        self.batches = 0
        #: samples taken but not answered (a newer one was already there)
        self.unanswered = 0
        #: the most samples one callback took
        self.deepest = 1

    def take(self, first: bytes) -> list[bytes]:
        """``first`` (the callback's sample) followed by the samples queued behind it, oldest first."""
        samples = [first]
        handle = self.subscription.handle
        with handle:
            while len(samples) < self.limit:
                taken = handle.take_message(self.subscription.msg_type, True)
                if taken is None:
                    break
                samples.append(taken[0])
        if len(samples) > 1:
            self.batches += 1
            self.unanswered += len(samples) - 1
            self.deepest = max(self.deepest, len(samples))
        return samples

    def warn(self, logger: Any, name: str, samples: list[bytes]) -> None:
        """After a callback that took ``samples``: a warning at most every ``log_period`` s while the
        controller is behind (rclpy's ``throttle_duration_sec`` inspects the caller on every call,
        13 % of a 1 kHz controller's time in a profile: too slow for a per-sample path)."""
        if len(samples) > 1:
            now = time.monotonic()
            if now - self._logged > self.log_period:
                self._logged = now
                logger.warning(f"{name}: {self.describe()}")

    def report(self, logger: Any, name: str) -> None:
        """At shutdown: the whole run's count, if the controller was ever behind."""
        if self.batches:
            logger.warning(f"{name}: {self.describe()}")

    def describe(self) -> str:
        """One line for the log: how often the controller was behind and what it skipped."""
        return (f"behind the plant {self.batches} times: answered only the newest sample, "
                f"{self.unanswered} older samples learned from but not answered (deepest backlog "
                f"{self.deepest} samples)")
