"""A lockstep plant never runs more than ``lockstep_recorder_lead`` ahead of its recorder.

A lockstep plant steps as fast as its controllers answer; one recorder writing several
plants' streams (one plant per process) is slower, and a plant's reliable KEEP_LAST writer
then overwrites samples the recorder has not taken. The recorder reports the stamp of the
newest state it wrote on ``state/recorded``; the plant waits for it.

1. Against a probe that plays the recorder: the published states stop within one period of
   ``recorded + lead``, move on when the report moves, and the plant runs to its end once
   the "recorder" is gone.
2. The real recorder frozen (SIGSTOP) until the plant stands still (its ``progress`` topic),
   then one second more, with histories of 1 000 samples on both sides (without the pacing
   the plant runs on and overwrites thousands of them: 2 665 states lost when measured): every
   state and every command is in the bag, nothing counted lost, and the plant says it was held.
"""

from __future__ import annotations

import os
import re
import signal

from rosgraph_msgs.msg import Clock

from gpi_ros.bag import read_bag
from gpi_ros.nodes.common import from_time
from gpi_ros.process import ProcessGroup
from gpi_ros_interfaces.msg import PlantState
from ros_helpers import Probe
from test_recorder_live import _printed_counts, _stop_recorder

RATE = 1000.0
DT = 1.0 / RATE
LEAD = 0.5


def _plant(ns: str, duration: float, *extra: str) -> list[str]:
    return ["-r", f"__ns:={ns}", "-p", "clock_mode:=lockstep", "-p", f"duration:={duration}",
            "-p", "controller:=lqr", "-p", "exit_when_done:=true", "-p", "publish_clock:=false",
            "-p", f"lockstep_recorder_lead:={LEAD}", *extra]


def test_plant_waits_for_the_reported_progress_and_runs_on_without_a_recorder(tmp_path):
    ns = "/pace_probe"
    duration = 4.0
    probe = Probe("pace_probe")
    group = ProcessGroup(tmp_path / "logs")
    try:
        recorded = probe.publisher(Clock, f"{ns}/state/recorded", 10)
        group.start_node("lqr", "lqr_controller", ["-r", f"__ns:={ns}"])
        plant = group.start_node("plant", "plant_sim", _plant(ns, duration, "-p", "min_subscribers:=2"))
        # the plant starts once the probe's state subscription is matched: match its progress first
        probe.spin_until(lambda: recorded.get_subscription_count() >= 1, 60.0, what="the plant's state/recorded")
        probe.spin_for(1.0)  # (the plant's side of the match follows within discovery's round trip)
        states = probe.subscribe(PlantState, f"{ns}/state")

        def newest() -> float:
            return max((from_time(m.header.stamp) for m in states), default=-1.0)

        def report(t: float) -> None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = int(t), int(round((t - int(t)) * 1e9))
            recorded.publish(msg)

        for reported in (0.0, 1.2, 2.9):  # 0.0: nothing reported yet counts as recorded up to t = 0
            if reported:
                report(reported)
            bound = reported + LEAD
            probe.spin_until(lambda: newest() >= bound - DT, 30.0, what=f"states up to t = {bound:g} s")
            probe.spin_for(1.0)  # lockstep_timeout is 1 s: a plant not held would be far past the bound by now
            assert bound - DT <= newest() <= bound + 1.5 * DT, (reported, newest())
            assert plant.running()
        probe.node.destroy_publisher(recorded)  # the recorder is gone: the plant must not wait for it
        group.wait(lambda: not plant.running(), 60.0, what="the plant to finish without its recorder")
        assert plant.popen.returncode == 0, plant.log()
        probe.spin_until(lambda: len(states) >= duration * RATE, 10.0, what="every state")
        assert sorted(m.seq for m in states) == list(range(int(duration * RATE)))
        held = re.search(r"held (\d+) times for the recorder", plant.log())
        assert held and int(held.group(1)) >= 3, plant.log()
    finally:
        group.stop()
        probe.close()


def test_frozen_recorder_loses_nothing(tmp_path):
    ns = "/pace_rec"
    duration = 8.0
    n = int(duration * RATE)
    bag = tmp_path / "bag"
    group = ProcessGroup(tmp_path / "logs")
    probe = Probe("pace_rec_probe")
    progress = probe.subscribe(Clock, f"{ns}/progress", 10)  # the plant's simulation time, twice a second
    try:
        rec = group.start_node("recorder", "recorder", args=[f"{ns}/command", "--gate", f"{ns}/state",
                                                             "--depth", "1000", "-o", str(bag)])
        group.start_node("lqr", "lqr_controller", ["-r", f"__ns:={ns}", "-p", "qos.depth:=1000"])
        plant = group.start_node("plant", "plant_sim", _plant(ns, duration, "-p", "min_subscribers:=2",
                                                               "-p", "qos.depth:=1000"))
        group.wait(lambda: "sample 0 published" in plant.log(), 60.0, what="the plant to start")
        group.wait(lambda: "a recorder reports on" in plant.log(), 60.0, what="the plant to hear from the recorder")
        # spin, not sleep: the progress reports queued since the node started (t = 0 while it waited for its
        # subscribers) must be taken before the freeze, or three of them read as "stands still" at once
        probe.spin_for(0.5)
        os.kill(rec.pid, signal.SIGSTOP)
        try:  # frozen until the plant stands still (held), or it ran on 3 s of simulation time (not held)
            progress.clear()
            probe.spin_until(lambda: _stands_still(progress) or _ran_on(progress, 3.0), 60.0,
                             what="the plant to stop or run on while the recorder is frozen")
            probe.spin_for(1.0)
        finally:
            os.kill(rec.pid, signal.SIGCONT)
        group.wait(lambda: not plant.running(), 90.0, what="the plant to finish")
        assert plant.popen.returncode == 0, plant.log()
        assert _stop_recorder(rec) == 0, rec.log()
    finally:
        group.stop()
        probe.close()
    log = rec.log()
    counts = _printed_counts(log)
    assert "lost:" not in log, log
    assert counts[f"{ns}/state"] == n and counts[f"{ns}/command"] == n, counts
    assert [m.msg.seq for m in read_bag(bag, [f"{ns}/state"])] == list(range(n))
    held = re.search(r"held (\d+) times for the recorder \(([\d.]+) s\)", plant.log())
    assert held and float(held.group(2)) >= 1.0, plant.log()  # it stood still for the freeze's last second


def _times(progress: list) -> list[float]:
    return [from_time(m.clock) for m in progress]


def _stands_still(progress: list) -> bool:
    """Three progress reports in a row (a second of wall time) at the same simulation time."""
    t = _times(progress)
    return len(t) >= 3 and t[-1] == t[-2] == t[-3] > 0.0


def _ran_on(progress: list, seconds: float) -> bool:
    t = _times(progress)
    return len(t) >= 2 and t[-1] - t[0] >= seconds
