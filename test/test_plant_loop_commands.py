"""The realtime plant loop takes its commands at the tick, whether or not its executor runs.

ros2_control reads its command buffers in ``update()``; the plant loop does the same
(``PlantSimNode._take_commands``): a command that arrived before the tick drives the step even
while the executor's thread is busy (a composed controller learning after it answered). Here
the plant's executor never spins at all; a controller in another context answers every state.
Independent truth: the plant's own counters (missed periods, who drove) and the commands sent.
"""

from __future__ import annotations

import time

import numpy as np
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from gpi_ros.nodes import cdr
from gpi_ros.nodes.common import STREAM_QOS
from gpi_ros_interfaces.msg import ForceCommand, PlantState
from plant_sim.plant_node import PlantLoop, PlantSimNode

RATE = 50.0
K = np.array([0.0, 0.0, 0.0, 4.0])  # the damping law


def _run(take_at_tick: bool, ns: str, refuse_every: int = 0) -> tuple[PlantSimNode, list[int]]:
    """2 s of the plant loop at RATE with an executor that never spins; the plant and the seqs answered.

    ``refuse_every`` > 0: the middleware refuses every such state publish (raises RCLError)."""
    ctrl_ctx = rclpy.Context()
    rclpy.init()  # the plant's: PlantLoop runs while the default context is ok
    rclpy.init(context=ctrl_ctx)
    try:
        plant = PlantSimNode(namespace=ns, parameter_overrides=[
            Parameter("rate_hz", value=RATE), Parameter("controller", value="k"), Parameter("controllers", value=["k"]),
            Parameter("failsafe.timeout", value=5.0)])
        if not take_at_tick:
            plant._take_commands = lambda: 0
        if refuse_every:
            plant.state_out.publisher = _Refusing(plant.state_pub, refuse_every)
        ctrl = rclpy.create_node("loop_take_ctrl", namespace=ns, context=ctrl_ctx)
        pub = ctrl.create_publisher(ForceCommand, "command", STREAM_QOS)
        answered: list[int] = []

        def answer(data: bytes) -> None:
            msg = cdr.read_state(data, None)
            pub.publish(cdr.encode_command(msg.stamp, msg.seq, [float(-K @ msg.x)], "k"))
            answered.append(msg.seq)

        ctrl.create_subscription(PlantState, "state", answer, STREAM_QOS, raw=True)
        executor = SingleThreadedExecutor(context=ctrl_ctx)
        executor.add_node(ctrl)
        deadline = time.monotonic() + 10.0
        while not plant._ready():
            assert time.monotonic() < deadline, "plant and controller did not match"
            executor.spin_once(timeout_sec=0.05)
        plant._start()
        loop = PlantLoop([plant], 1.0 / RATE, plant.wake_margin)
        loop.start()
        try:
            end = time.monotonic() + 2.0
            while time.monotonic() < end:  # only the controller spins; nobody spins the plant
                executor.spin_once(timeout_sec=0.01)
        finally:
            loop.stop()
            loop.join(timeout=5.0)
        assert loop.error is None
        plant.destroy_node()
        ctrl.destroy_node()
        return plant, answered
    finally:
        rclpy.shutdown(context=ctrl_ctx)
        rclpy.shutdown()


class _Refusing:
    """A publisher that refuses every ``every``-th publish as Fast DDS does under load."""

    def __init__(self, publisher, every: int) -> None:
        self.publisher, self.every, self.calls, self.refused = publisher, every, 0, 0

    def publish(self, msg) -> None:
        self.calls += 1
        if self.calls % self.every == 0:
            self.refused += 1
            raise RCLError("Failed to publish: cannot publish data")
        self.publisher.publish(msg)


def test_commands_drive_the_loop_while_the_executor_never_spins():
    plant, answered = _run(True, "/loop_take")
    steps = plant.sim.seq
    assert steps >= 0.8 * 2.0 * RATE
    assert len(answered) >= steps - 1
    # the periods found the command answering the last sample: the loop took it (a loaded machine
    # may delay a few answers past the tick)
    assert plant.sim.missed_periods <= 0.1 * steps, (plant.sim.missed_periods, steps)
    assert not plant.sim.failsafe_active and plant.sim.selected == "k"
    latency = plant.timing.latency[:plant.timing.count]
    # middleware arrival stamps: nine in ten answers within the period (as the misses above; one
    # answer of a fresh-clone CI run under load took 20.3 ms), none absurd (a wrong clock: seconds)
    assert np.isfinite(latency[1:]).mean() >= 0.9
    assert np.nanpercentile(latency, 90) < 1.0 / RATE and np.nanmax(latency) < 0.5
    # the control: the same run without the take at the tick misses (nearly) every period
    plant_without, _ = _run(False, "/loop_take_without")
    assert plant_without.sim.missed_periods >= 0.9 * plant_without.sim.seq


def test_refused_state_publishes_are_counted_and_the_loop_goes_on():
    # before gpi_ros.nodes.publish, one refusal (seen in a CI run after a controller was SIGKILLed)
    # ended the loop thread and the plant
    plant, answered = _run(True, "/loop_refused", refuse_every=7)
    refusing = plant.state_out.publisher
    assert refusing.refused >= 10 and plant.state_out.refused == refusing.refused
    assert plant.sim.seq >= 0.8 * 2.0 * RATE  # the loop ran on
    # the controller answered what reached it: every published state and none of the refused ones
    assert len(answered) <= refusing.calls - refusing.refused
    assert not any(seq % 7 == 6 for seq in answered[:refusing.calls // 2]), "a refused state was delivered"
