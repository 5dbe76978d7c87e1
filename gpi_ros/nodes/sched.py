"""Opt-in real-time scheduling of a node process: ``GPI_ROS_SCHED_FIFO=<priority>``.

With the variable set (1-99), :func:`apply_from_environment` puts the calling thread under
``SCHED_FIFO`` at that priority before ``rclpy.init``, so every thread the process creates
afterwards inherits it (Fast DDS's receive and event threads, the plant's loop thread, the
executor): a runnable thread of the stack then preempts every normally scheduled process on
its CPU instead of sharing it. Linux's real-time throttling (``kernel.sched_rt_runtime_us``,
95 % by default) still leaves the rest of the machine 5 % of each CPU. It needs the right to
(root or ``CAP_SYS_NICE``, an ``rtprio`` limit); a refusal is reported on stderr with the reason,
and the process then runs with normal scheduling. Measured in docs/benchmarks.md (the
``SCHED_FIFO`` option of bench/realtime.py).
"""

from __future__ import annotations

import os
import sys

from gpi_ros.core.errors import ConfigError

#: Environment variable holding the SCHED_FIFO priority of the node processes ("" or unset: off).
SCHED_FIFO_ENV = "GPI_ROS_SCHED_FIFO"


def apply_from_environment() -> int | None:
    """Apply ``GPI_ROS_SCHED_FIFO`` to the calling thread; the priority applied, or None.

    Raises :class:`ConfigError` for a value that is not an integer in 1-99.
    """
    value = os.environ.get(SCHED_FIFO_ENV, "").strip()
    if not value:
        return None
    try:
        priority = int(value)
    except ValueError:
        raise ConfigError(SCHED_FIFO_ENV, f"expected an integer priority 1-99, got {value!r}") from None
    low, high = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    if not low <= priority <= high:
        raise ConfigError(SCHED_FIFO_ENV, f"expected a priority {low}-{high}, got {priority}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        print(f"gpi_ros: WARNING: {SCHED_FIFO_ENV}={priority} refused ({exc}); this process runs with normal "
              "scheduling", file=sys.stderr, flush=True)
        return None
    return priority
