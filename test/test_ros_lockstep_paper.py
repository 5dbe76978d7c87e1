"""The paper experiment through the real nodes in lockstep equals the offline simulation.

One run for the module (about a minute): `gpi-ros launch config/paper.yaml --fast --per-plant`
with the robust GPI, the LQR and the off-policy learner side by side (one plant each, each plant and
its controller in a process of their own, talking over DDS as separate processes do), recorded by
the recorder, analysed by `gpi-ros analyze`. (test_ros_lockstep_chain.py runs one process per node.) Independent
truth: `gpi-ros sim` on the same scenario (the vectorized offline runner).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader

from gpi_ros.core.scenario import load_scenario
from ros_helpers import decisions, lockstep_against_offline

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ["gpi", "lqr", "offpolicy"]
DECISIONS = ("update", "restart", "halt")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    scenario = load_scenario(ROOT / "config" / "paper.yaml")
    result, ros, offline = lockstep_against_offline(scenario, CONTROLLERS, tmp_path_factory.mktemp("paper_lockstep"),
                                                    600.0, processes="per_plant")
    return scenario, result, ros, offline


def test_each_plant_ran_in_one_process_with_its_controller(run):
    _, result, _, _ = run
    assert set(result.exit_codes) == {"recorder"} | {f"composed_{name}" for name in CONTROLLERS}


def test_every_state_sample_is_recorded_once(run):
    scenario, result, ros, _ = run
    expected = scenario.steps  # one sample per period, k = 0 .. 59 999
    with AnyReader([result.bag]) as reader:
        for name in CONTROLLERS:
            conns = [c for c in reader.connections if c.topic == f"/{name}/state"]
            seqs = [reader.deserialize(raw, c.msgtype).seq for c, _, raw in reader.messages(connections=conns)]
            assert seqs == list(range(expected)), name
    # the same bag through the mcap reader: same count
    mcap_file = next(result.bag.glob("*.mcap"))
    with open(mcap_file, "rb") as stream:
        count = sum(1 for m in read_ros2_messages(stream, topics=["/gpi/state"]))
    assert count == expected
    assert ros["controllers"]["gpi"]["missing_samples"] == 0


@pytest.mark.parametrize("name", CONTROLLERS)
def test_cost_per_phase_matches_the_offline_runner(run, name):
    _, _, ros, offline = run
    for phase_ros, phase_sim in zip(ros["controllers"][name]["J_phases"], offline["controllers"][name]["J_phases"]):
        # the plant does not publish the state after the last period: its cost (1 ms) is missing
        assert phase_ros["J"] == pytest.approx(phase_sim["J"], rel=0.01), (name, phase_ros, phase_sim)


@pytest.mark.parametrize("name", ["gpi", "offpolicy"])
def test_learner_decisions_happen_at_the_same_times(run, name):
    _, _, ros, offline = run
    assert decisions(ros, name, DECISIONS) == decisions(offline, name, DECISIONS)
    assert ros["controllers"][name]["detection_delay_s"] == pytest.approx(
        offline["controllers"][name]["detection_delay_s"], abs=1e-6)


def test_lockstep_misses_no_period(run):
    _, _, ros, _ = run
    for name in CONTROLLERS:
        assert ros["controllers"][name]["missed_periods"] == 0, name
