"""A launched run starts only once its events are scheduled (plant parameter ``min_events``).

Before the fix the launcher scheduled the events after starting the plants, and a lockstep plant
that found its controller ran on at once: at a low rate (or with an early event) it could pass the
event's time before the ``inject_damage`` call arrived ("scheduled too late", 1 of 2 runs of
`gpi-ros launch config/recommended.yaml --fast --rate 10`), so the "deterministic" lockstep run
was not.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from gpi_ros.core.scenario import load_scenario, parse_scenario
from gpi_ros.launcher import launch
from gpi_ros.process import ProcessGroup, ros_environment
from gpi_ros.stack import build_stack

ROOT = Path(__file__).resolve().parents[1]
LIB = Path(sys.prefix) / "lib" / "gpi_ros"


def test_an_event_in_the_first_periods_of_a_lockstep_run_is_applied_on_time(tmp_path):
    # the event at sample 5 of a 1 kHz lockstep run: a plant started before its schedule is past it
    # within milliseconds, long before the launcher's service call (discovery alone takes ~0.1-1 s)
    source = load_scenario(ROOT / "config" / "paper.yaml").source
    early = parse_scenario({**source, "duration": 0.5,
                            "events": [{"t": 0.005, "set": {"k3": 0.3}, "reset_state": True}]})
    stack = build_stack(early, clock_mode="lockstep", controllers=["lqr"])
    result = launch(stack, tmp_path / "run", record=False, progress=False, processes="one")
    log = (result.run_dir / "logs" / "composed.log").read_text(errors="replace")
    assert "damage scheduled: k3=0.3 + state reset at t = 0.005 s" in log, log[-3000:]
    assert "samples published" in log and "500 samples published" in log, log[-3000:]


@pytest.mark.skipif(not (LIB / "plant_sim").exists(), reason=f"{LIB} missing: run make bootstrap")
def test_a_plant_waiting_for_its_schedule_says_so_and_starts_when_it_arrives(tmp_path):
    group = ProcessGroup(tmp_path / "logs")
    try:
        plant = group.start_node("plant", "plant_sim", ["-r", "__ns:=/sched", "-p", "clock_mode:=lockstep",
                                                        "-p", "rate_hz:=100.0", "-p", "duration:=0.2",
                                                        "-p", "min_subscribers:=0", "-p", "min_controllers:=0",
                                                        "-p", "min_events:=1", "-p", "lockstep_timeout:=0.01"])
        deadline = time.monotonic() + 60.0
        while "for: scheduled events 0/1 (matched/wanted)" not in plant.log():
            assert plant.running(), plant.log()
            assert time.monotonic() < deadline, f"no waiting note in 60 s:\n{plant.log()}"
            time.sleep(0.1)
        assert "run started" not in plant.log()  # it waited, several seconds, without a sample
        subprocess.run([sys.executable, "-m", "gpi_ros.cli", "damage", "k3=0.3", "--at", "0.1", "--ns", "/sched"],
                       check=True, env=ros_environment(), capture_output=True, timeout=60)
        deadline = time.monotonic() + 60.0
        while "samples published" not in plant.log():
            assert time.monotonic() < deadline, f"no end of run in 60 s:\n{plant.log()}"
            time.sleep(0.1)
        log = plant.log()
        assert log.index("damage scheduled: k3=0.3 at t = 0.1 s") < log.index("run started: sample 0 published")
    finally:
        group.stop(grace=5.0)


def test_min_events_must_be_a_count(tmp_path):
    out = subprocess.run([str(LIB / "plant_sim"), "--ros-args", "-r", "__ns:=/badevents", "-p", "min_events:=-1"],
                         env=ros_environment(), capture_output=True, text=True, timeout=60)
    assert out.returncode != 0
    assert "min_events" in out.stdout + out.stderr
