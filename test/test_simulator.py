"""The plant simulator's state machine (no ROS): holding, switching, damage, fail-safe, saturation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpi_ros.core.errors import ConfigError
from plant_sim.models import MassSpringChain
from plant_sim.simulator import (FLAG_DAMAGED, FLAG_FAILSAFE, FLAG_SATURATED, FLAG_STATE_RESET, FLAG_SWITCHED,
                                 SOURCE_FAILSAFE, PlantSimulator, damping_gain)

PLANT = MassSpringChain([1, 1], [1, 1, 30], [2])
X0 = np.array([0.1, 0.0, 0.0, 0.0])


def make(**kwargs) -> PlantSimulator:
    sim = PlantSimulator(PLANT, X0, 1000.0, np.eye(4), np.eye(1), selected="a", **kwargs)
    sim.mark_started(0.0)
    return sim


def test_step_applies_the_answering_command_with_the_exact_zoh():
    sim = make()
    sim.submit("a", 0, [0.5], received=0.0001)
    sample, _ = sim.step(now=0.001)
    x1, cost = PLANT.zoh(1e-3, np.eye(4), np.eye(1)).step(X0, np.array([0.5]))
    np.testing.assert_allclose(sample.x, x1, rtol=1e-15)
    assert sample.seq == 1 and sample.u_applied.tolist() == [0.5] and sample.controller == "a"
    assert sample.step_cost == pytest.approx(cost, rel=1e-15) and sample.command_on_time


def test_missing_command_holds_the_last_one_and_counts_a_missed_period():
    sim = make()
    sim.submit("a", 0, [0.5], 0.0)
    sim.step(0.001)
    sample, _ = sim.step(0.002)  # nothing answered sample 1
    assert sample.u_applied.tolist() == [0.5] and not sample.command_on_time and sample.missed_periods == 1
    assert math.isnan(sample.command_latency)


def test_switch_uses_the_new_source_from_the_next_period():
    sim = make()
    sim.submit("a", 0, [0.5], 0.0)
    sim.submit("b", 0, [-0.25], 0.0)
    sim.select("b", 0.0005)
    sample, _ = sim.step(0.001)
    assert sample.controller == "b" and sample.u_applied.tolist() == [-0.25] and sample.flags & FLAG_SWITCHED


def test_damage_is_applied_at_the_first_sample_at_or_after_its_time():
    sim = make()
    effective = sim.schedule_damage({"k3": 0.3}, reset_state=True, at_time=0.0025)
    assert effective == pytest.approx(0.003)
    for k in range(3):
        sim.submit("a", k, [0.0], 0.0)
        sample, changed = sim.step(0.001 * (k + 1))
    assert changed and sample.seq == 3 and sample.revision == 1
    assert sample.flags & FLAG_DAMAGED and sample.flags & FLAG_STATE_RESET
    np.testing.assert_array_equal(sample.x, X0)
    assert sim.plant.parameters["k3"] == 0.3


@pytest.mark.parametrize("updates, field", [({"k9": 1.0}, "k9"), ({"k3": -1.0}, "k3"), ({"m2": 0.0}, "m2"),
                                            ({"k3": math.inf}, "k3")])
def test_bad_damage_is_refused_before_scheduling(updates, field):
    sim = make()
    with pytest.raises(ConfigError) as err:
        sim.schedule_damage(updates)
    assert field in str(err.value)


def test_failsafe_takes_over_after_the_timeout_and_leaves_when_the_controller_answers():
    K_fs = damping_gain(PLANT, 4.0)
    np.testing.assert_array_equal(K_fs, [[0, 0, 0, 4.0]])  # eq. 36: u = -4 x2'
    sim = make(failsafe_gain=K_fs, failsafe_timeout=0.02)
    sim.submit("a", 0, [0.1], 0.0)
    sample, _ = sim.step(0.001)
    now = 0.001
    while not sample.flags & FLAG_FAILSAFE:  # the controller went silent at t = 0
        now += 0.001
        x = sample.x
        sample, _ = sim.step(now)
        assert now < 0.05
    assert now > 0.02 and sample.controller == SOURCE_FAILSAFE
    np.testing.assert_allclose(sample.u_applied, -K_fs @ x)
    sim.submit("a", sample.seq, [0.2], now)  # it answers again: it drives again
    sample, _ = sim.step(now + 0.001)
    assert not sample.flags & FLAG_FAILSAFE and sample.controller == "a" and sample.flags & FLAG_SWITCHED


def test_latched_failsafe_needs_a_new_selection():
    sim = make(failsafe_gain=damping_gain(PLANT, 4.0), failsafe_timeout=0.002, failsafe_latch=True)
    for k in range(5):
        sample, _ = sim.step(0.001 * (k + 1))
    assert sample.flags & FLAG_FAILSAFE
    sim.submit("a", sample.seq, [0.2], 0.0055)
    sample, _ = sim.step(0.006)
    assert sample.flags & FLAG_FAILSAFE  # still: latched
    sim.select("a", 0.006)
    sim.submit("a", sample.seq, [0.2], 0.0065)
    sample, _ = sim.step(0.007)
    assert not sample.flags & FLAG_FAILSAFE and sample.u_applied.tolist() == [0.2]


def test_saturation_clips_and_reports():
    sim = make(u_max=[0.3])
    sim.submit("a", 0, [2.0], 0.0)
    sample, _ = sim.step(0.001)
    assert sample.u_applied.tolist() == [0.3] and sample.flags & FLAG_SATURATED


@pytest.mark.parametrize("u", [[math.nan], [1.0, 2.0], []])
def test_bad_commands_are_refused(u):
    sim = make()
    with pytest.raises(ConfigError):
        sim.submit("a", 0, u, 0.0)
    sample, _ = sim.step(0.001)
    assert sample.u_applied.tolist() == [0.0]
