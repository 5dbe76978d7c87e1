"""A realtime run that missed more than 1 % of its periods ends with a warning with the numbers
(gpi-ros demo, gpi-ros launch, gpi-ros analyze, the plant node), and the demo's table puts the
offline run next to the ROS one."""

from __future__ import annotations

import math

from gpi_ros.analysis import missed_warnings
from gpi_ros.cli import comparison_table
from gpi_ros.launcher import LaunchResult
from plant_sim.plant_node import TimingRecorder, missed_warning


def _controller(missed: int, last_seq: int) -> dict:
    return {"missed_periods": missed, "last_seq": last_seq, "missed_pct": 100.0 * missed / last_seq,
            "latency_ms": {"p50": 0.3, "p99": 0.9, "max": 2.0}}


def test_analysis_warns_only_above_one_percent_and_says_how_many():
    summary = {"controllers": {"gpi": _controller(601, 60_000), "lqr": _controller(600, 60_000)}}
    lines = missed_warnings(summary)
    assert len(lines) == 1  # 600 of 60 000 is exactly 1 %: no warning
    assert "gpi" in lines[0] and "601 of its 60000 periods" in lines[0] and "1.0 %" in lines[0]


def _stats(missed: int, skipped: int, samples: int) -> dict:
    return {"samples": samples, "missed_periods": missed, "skipped_periods": skipped,
            "missed_pct": 100.0 * (missed + skipped) / (samples - 1 + skipped),
            "answer_latency_us": {"p50": 500.0, "p99": 41_000.0, "max": 90_000.0}}


def test_launch_result_warns_for_realtime_plants_only():
    stats = {"/gpi": _stats(4000, 300, 10_001), "/lqr": _stats(10, 0, 10_001)}
    realtime = LaunchResult(run_dir=None, bag=None, wall_time=10.0, exit_codes={}, plant_stats=stats)
    lines = realtime.missed_warnings()
    assert len(lines) == 1 and "/gpi" in lines[0]
    assert "4000 late, 300 skipped, of 10300" in lines[0] and "41.00 ms" in lines[0]
    lockstep = LaunchResult(None, None, 10.0, {}, stats, clock_mode="lockstep")
    assert lockstep.missed_warnings() == []


def test_plant_summary_counts_skipped_periods_in_the_missed_share():
    timing = TimingRecorder(capacity=11)
    for seq in range(11):  # 11 samples: 10 stepped periods
        timing.record(seq * 1e-3, math.nan, seq)
    stats = timing.summary(dt=1e-3, missed=2, overruns=1, skipped=10)
    # 2 late + 10 skipped of the 10 stepped + 10 skipped periods
    assert stats["missed_pct"] == 100.0 * 12 / 20 and stats["skipped_periods"] == 10
    text = missed_warning("/gpi", stats)
    assert "MISSED 60.0 %" in text and "2 without" in text and "10 skipped" in text and "of 20" in text


def test_comparison_table_has_both_costs_and_the_difference():
    ros = {"controllers": {"gpi": {"J_phases": [{"start": 0, "end": 30, "J": 1.5}, {"start": 30, "end": 60, "J": 0.1}]}}}
    offline = {"controllers": {"gpi": {"J_phases": [{"start": 0, "end": 30, "J": 1.461},
                                                    {"start": 30, "end": 60, "J": 0.1}]}}}
    table = comparison_table(ros, offline).splitlines()
    assert table[0].split() == ["controller", "phase", "J", "through", "ROS", "J", "offline", "difference"]
    assert table[2].split() == ["gpi", "[0,30]", "1.5", "1.461", "+2.67", "%"]
    assert table[3].split()[-2:] == ["+0.00", "%"]
