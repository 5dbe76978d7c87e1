"""The realtime loop's schedule (plant_sim.schedule.TickSchedule) on a fake clock: absolute ticks,
sleeping then polling before each, restarting after falling too far behind."""

from __future__ import annotations

import pytest

from gpi_ros.core.errors import ConfigError
from plant_sim.schedule import TickSchedule


class FakeClock:
    """A monotonic clock that only moves when slept on; records every sleep request."""

    def __init__(self, now: float = 0.0, oversleep: float = 0.0) -> None:
        self.now = now
        self.oversleep = oversleep  # every non-zero sleep wakes this much late
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds + (self.oversleep if seconds > 0 else 1e-6)  # a poll costs 1 µs


def test_wait_sleeps_until_the_spin_margin_then_polls_to_the_tick():
    clock = FakeClock()
    schedule = TickSchedule(dt=0.001, start=0.001, spin=0.0003)
    late = schedule.wait(clock, clock.sleep)
    assert clock.sleeps[0] == pytest.approx(0.0007)           # one sleep to 0.3 ms before the tick
    assert all(s == 0 for s in clock.sleeps[1:]) and len(clock.sleeps) > 100  # then polls (sleep(0))
    assert 0 <= late < 2e-6 and clock.now >= 0.001


def test_an_oversleep_inside_the_margin_still_meets_the_tick():
    clock = FakeClock(oversleep=0.0002)  # wakes 0.2 ms late, less than the 0.3 ms margin
    schedule = TickSchedule(dt=0.001, start=0.001, spin=0.0003)
    assert schedule.wait(clock, clock.sleep) < 2e-6


def test_zero_spin_sleeps_to_the_tick_and_reports_the_lateness():
    clock = FakeClock(oversleep=0.0004)
    schedule = TickSchedule(dt=0.001, start=0.001, spin=0.0)
    assert schedule.wait(clock, clock.sleep) == pytest.approx(0.0004)


def test_ticks_are_absolute_a_late_tick_does_not_shift_the_next():
    schedule = TickSchedule(dt=0.001, start=1.0)
    assert schedule.advance(now=1.0007) == 0     # tick 0 served 0.7 ms late
    assert schedule.next_time == pytest.approx(1.001)  # tick 1 still at 1.001, not 1.0017
    assert schedule.advance(now=1.0011) == 0
    assert schedule.next_time == pytest.approx(1.002) and schedule.tick == 2


def test_falling_more_than_max_behind_periods_restarts_and_counts_the_skipped():
    schedule = TickSchedule(dt=0.001, start=0.0, max_behind=10)
    assert schedule.advance(now=0.0105) == 0  # 9.5 periods behind tick 1: caught up
    schedule = TickSchedule(dt=0.001, start=0.0, max_behind=10)
    lost = schedule.advance(now=0.0255)       # 24.5 periods behind tick 1 (due at 0.001)
    assert lost == 24 and schedule.skipped == 24 and schedule.restarts == 1
    assert schedule.next_time == pytest.approx(0.0265)


def test_wait_returns_when_stopped_and_sleeps_in_slices():
    clock = FakeClock()
    schedule = TickSchedule(dt=10.0, start=10.0)
    calls = []

    def stop() -> bool:
        calls.append(clock.now)
        return len(calls) > 3

    assert schedule.wait(clock, clock.sleep, stop) == 0.0
    assert max(clock.sleeps) <= 0.05 and clock.now < 1.0  # 50 ms slices, stop checked between them


@pytest.mark.parametrize("dt, spin, field", [(0.0, 0.0, "rate_hz"), (-1.0, 0.0, "rate_hz"), (0.001, -1e-4, "wake_margin")])
def test_bad_periods_and_margins_are_refused(dt, spin, field):
    with pytest.raises(ConfigError, match=field):
        TickSchedule(dt=dt, start=0.0, spin=spin)


def test_spin_is_clipped_to_the_period():
    assert TickSchedule(dt=0.001, start=0.0, spin=0.5).spin == 0.001
