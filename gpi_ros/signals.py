"""Shutdown signals of the node processes (standard library only, so it loads first).

rclpy's own SIGINT handler raises ``KeyboardInterrupt`` wherever the main thread is, also
inside a Python callback that C++ called (the EventsExecutor, a service or QoS-event
handler); a burst of Ctrl-C then aborts the process with ``terminate called after throwing
an instance of 'pybind11::error_already_set'`` (exit -6). The nodes start rclpy with
``SignalHandlerOptions.NO`` and use :class:`StopRequest` instead: a handler that only
counts, which the node loops poll (every loop wakes at least every 0.1 s).
"""

from __future__ import annotations

import signal
import time

#: Signals that stop a node cleanly (exit code 0).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """Counts SIGINT/SIGTERM; ``signals > 0`` means: stop. ``time_ns``: wall time of the first."""

    def __init__(self) -> None:
        self.signals = 0
        self.time_ns = 0

    def __call__(self, signum, frame) -> None:
        self.signals += 1
        self.time_ns = self.time_ns or time.time_ns()


_PROCESS_STOP: StopRequest | None = None


def stop_request() -> StopRequest:
    """The process's :class:`StopRequest`, installed for SIGINT and SIGTERM on the first call.

    Every later call returns the same object, so signals that arrived while the process was
    still importing numpy and rclpy are not forgotten.
    """
    global _PROCESS_STOP
    if _PROCESS_STOP is None:
        _PROCESS_STOP = StopRequest()
        for sig in STOP_SIGNALS:
            signal.signal(sig, _PROCESS_STOP)
    return _PROCESS_STOP
