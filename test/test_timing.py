"""The plant node's timing record (plant_sim.plant_node.TimingRecorder), against hand-made runs."""

import math

import numpy as np
import pytest

from plant_sim.plant_node import TimingRecorder


def test_jitter_and_on_time_latency_from_known_publish_times():
    timing = TimingRecorder(capacity=5)
    publish = [0.0, 0.001, 0.0025, 0.0035, 0.0045]   # periods 1.0, 1.5, 1.0, 1.0 ms
    on_time = [2e-4, math.nan, 3e-4, 1e-4, 4e-4]     # the second step found no command
    for seq, (t, lat) in enumerate(zip(publish, on_time)):
        timing.record(t, lat, seq)
    stats = timing.summary(dt=1e-3, missed=1, overruns=0)
    assert stats["samples"] == 5 and stats["missed_periods"] == 1
    assert stats["jitter_us"]["max"] == pytest.approx(500.0)
    assert stats["jitter_us"]["p50"] == pytest.approx(0.0, abs=1e-6)
    assert stats["latency_us"]["max"] == pytest.approx(400.0)
    assert stats["latency_us"]["p50"] == pytest.approx(np.median([200, 300, 100, 400]))
    assert stats["achieved_rate_hz"] == pytest.approx(4 / 0.0045)


def test_every_answer_counts_late_ones_once_and_ignores_unknown_samples():
    timing = TimingRecorder(capacity=4)
    for seq in range(4):
        timing.record(seq * 1e-3, math.nan, seq)
    timing.answered(0, 0.0002)          # on time: 0.2 ms
    timing.answered(1, 0.0035)          # late: answers sample 1 after samples 2 and 3 were out, 2.5 ms
    timing.answered(1, 0.0040)          # a second answer to the same sample is not a new latency
    timing.answered(-1, 0.0)            # not a sample of this run
    timing.answered(10**9, 0.0)
    stats = timing.summary(dt=1e-3, missed=3, overruns=0)
    assert stats["answered"] == 2
    assert stats["answer_latency_us"]["max"] == pytest.approx(2500.0)
    assert stats["answer_latency_us"]["p50"] == pytest.approx(1350.0)
    assert math.isnan(stats["latency_us"]["p50"])  # no step found its command in time


def test_missed_periods_and_late_answers_are_listed_for_attribution():
    timing = TimingRecorder(capacity=5)
    publish = [0.0, 0.001, 0.0025, 0.0035, 0.0045]
    on_time = [math.nan, 2e-4, math.nan, math.nan, 4e-4]  # sample 0 has no command to find
    for seq, (t, lat) in enumerate(zip(publish, on_time)):
        timing.record(t, lat, seq)
    timing.answered(1, 0.0013)   # 0.3 ms: on time
    timing.answered(2, 0.0050)   # 2.5 ms after its publish: late
    stats = timing.summary(dt=1e-3, missed=2, overruns=0)
    assert stats["missed_windows"] == [[0.001, 0.0025], [0.0025, 0.0035]]
    assert stats["late_answer_seqs"] == [2]


def test_a_start_wait_is_reported_and_left_out_of_the_period_figures():
    # sample 0 waited 2 s for its answer (the clock started then): not a 2 s latency nor a 2 s period
    timing = TimingRecorder(capacity=4)
    publish = [0.0, 2.001, 2.002, 2.003]
    for seq, (t, lat) in enumerate(zip(publish, [math.nan, 2.0, 3e-4, 1e-4])):
        timing.record(t, lat, seq)
    for seq, delay in enumerate([2.0, 3e-4, 1e-4]):
        timing.answered(seq, publish[seq] + delay)
    timing.start_answer_s = 2.0
    stats = timing.summary(dt=1e-3, missed=0, overruns=0)
    assert stats["start_answer_s"] == 2.0
    assert stats["latency_us"]["max"] == pytest.approx(300.0) and stats["answer_latency_us"]["max"] == pytest.approx(300.0)
    assert stats["jitter_us"]["max"] == pytest.approx(0.0, abs=1e-3) and stats["answered"] == 2
    assert stats["late_answer_seqs"] == []
    # the periodic part's wall time: 3 periods from the clock's start (sample 1 one period after it)
    assert stats["wall_s"] == pytest.approx(0.003) and stats["achieved_rate_hz"] == pytest.approx(1000.0)
    timing.start_answer_s = None  # the same records without the start wait: sample 0's answer is a period's
    stats = timing.summary(dt=1e-3, missed=0, overruns=0)
    assert stats["latency_us"]["max"] == pytest.approx(2e6) and stats["late_answer_seqs"] == [0]
    assert stats["wall_s"] == pytest.approx(2.003)
