"""The fixed-rate schedule of the realtime plant loop, without ROS (what ``run_plants`` drives).

Tick ``k`` is due at ``start + k * dt`` of the monotonic clock (an absolute schedule: a late
tick never shifts the later ones). Waiting for a tick sleeps until ``spin`` seconds before it
and then polls the clock, because a sleeping thread wakes late on this machine (the C floor of
``bench/realtime.py``: ``clock_nanosleep`` to a 1 kHz tick woke > 1 ms late on 0.3-0.6 % of the
ticks, a busy poll saw a gap > 0.5 ms on 0.01 % of the periods). A tick found more than
``max_behind`` periods late is not caught up: the schedule restarts from now and the periods in
between are reported as skipped.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from gpi_ros.core.errors import ConfigError

#: A realtime run whose plant missed more than this share of its periods (%) ends with a warning
#: (the plant's log, gpi-ros launch, gpi-ros analyze, gpi-ros demo).
MISSED_WARNING_PCT = 1.0


@dataclass
class TickSchedule:
    """Absolute tick times of a loop at period ``dt``.

    Parameters
    ----------
    dt
        Period (s), > 0.
    start
        Monotonic time (s) of tick 0.
    spin
        Seconds before each tick at which :meth:`wait` stops sleeping and polls the clock
        (0: sleep to the tick). Clipped to ``dt``.
    max_behind
        A tick more than this many periods late restarts the schedule (:meth:`advance`).
    """

    dt: float
    start: float
    spin: float = 0.0003
    max_behind: int = 10
    tick: int = field(init=False, default=0)
    next_time: float = field(init=False)
    restarts: int = field(init=False, default=0)
    skipped: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        if not self.dt > 0:
            raise ConfigError("rate_hz", f"expected a positive period, got dt = {self.dt!r}")
        if not self.spin >= 0:
            raise ConfigError("wake_margin", f"expected a margin >= 0 s, got {self.spin!r}")
        self.spin = min(self.spin, self.dt)
        self.next_time = self.start

    def wait(self, clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
             stop: Callable[[], bool] = lambda: False) -> float:
        """Block until the next tick is due; returns how late it is (s, >= 0).

        Sleeps in slices of at most 50 ms (so that ``stop()`` is checked), up to ``spin``
        before the tick, then polls ``clock`` (``sleep(0)`` between reads, which lets other
        Python threads run). Returns early, with the lateness so far, when ``stop()`` is true.
        """
        while True:
            now = clock()
            remaining = self.next_time - now
            if remaining <= 0:
                return -remaining
            if stop():
                return 0.0
            if remaining > self.spin:
                sleep(min(remaining - self.spin, 0.05))
            else:
                sleep(0)

    def advance(self, now: float) -> int:
        """The tick was served at ``now``: move to the next one; returns the periods skipped.

        Normally the next tick is one period later. When ``now`` is already more than
        ``max_behind`` periods past that, the schedule restarts one period after ``now``, and
        the whole periods in between count as skipped (returned and added to ``skipped``).
        """
        self.tick += 1
        self.next_time += self.dt
        behind = now - self.next_time
        if behind > self.max_behind * self.dt:
            lost = int(behind / self.dt)
            self.restarts += 1
            self.skipped += lost
            self.next_time = now + self.dt
            return lost
        return 0
