"""bench/cfloor.py's watch (the machine's stalls during a run) and the attribution of missed periods to them.

Independent truth: a watch process stopped with SIGSTOP for a known time must report a tick woken
at least that late, at that moment of the monotonic clock; hand-made stall and missed-period lists
for the overlap rule.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import cfloor  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None,
                                reason="no C compiler: bench/cfloor.c cannot be built")


def test_a_stopped_watch_reports_the_stall_at_its_time():
    watch = cfloor.Watch(1000.0, fifo=0)
    time.sleep(0.3)
    before = time.monotonic()
    os.kill(watch._proc.pid, signal.SIGSTOP)
    after = time.monotonic()
    time.sleep(0.05)
    os.kill(watch._proc.pid, signal.SIGCONT)
    time.sleep(0.2)
    report = watch.result()
    assert report["mode"] == "watch" and report["fifo"] == 0 and report["ticks"] > 300
    assert report["late_max_us"] >= 40_000
    longest = max(report["late"], key=lambda item: item[1])
    # the late tick is the first one due after the stop (ticks are 1 ms apart)
    assert longest[1] >= 0.04 and before - 0.002 <= longest[0] <= after + 0.002
    assert report["late_over_threshold"] >= 1 and report["threshold_s"] == pytest.approx(5e-4)


def test_missed_periods_are_matched_to_the_stalls_that_can_explain_them():
    watch = {"period_s": 0.005, "late": [[10.0, 0.007]]}   # the machine away from 10.000 to 10.007
    windows = [[10.0075, 10.008],   # catching up right after it: the previous publish came 0.5 ms after
               [10.013, 10.018],    # a whole period after it: not the stall's
               [9.99, 9.995],       # before it
               [9.998, 10.003]]     # the step itself fell in it
    assert cfloor.during(windows, watch) == 2
    assert cfloor.during(windows, {"period_s": 0.005, "late": []}) == 0
