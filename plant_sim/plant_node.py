"""``plant_sim``: the plant simulator node (wraps :class:`plant_sim.simulator.PlantSimulator`).

Topics (relative to the node namespace)
    ``state`` (gpi_ros_interfaces/PlantState, published every period),
    ``progress`` (rosgraph_msgs/Clock: simulation time, twice a second of wall time),
    ``plant_params`` (gpi_ros_interfaces/PlantParams, latched, at start and after changes),
    ``/clock`` (rosgraph_msgs/Clock, lockstep mode with ``publish_clock``);
    subscribes ``command`` (gpi_ros_interfaces/ForceCommand, every controller publishes there).
Services
    ``inject_damage`` (InjectDamage), ``reset`` (ResetPlant), ``select_controller`` (SelectController).
Clock modes
    ``realtime``: a wall-clock timer at ``rate_hz``; each tick steps with the latest command
    of the selected controller (a period without a command answering the last sample is
    counted as missed, and the previous command is held).
    ``lockstep``: the plant steps as soon as the selected controller's command answering the
    last sample arrives, or after ``lockstep_timeout`` s of wall time (counted as missed);
    the run is deterministic and as fast as the machine allows.
"""

from __future__ import annotations

import math
import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from gpi_ros.core.errors import ConfigError
from gpi_ros.nodes.common import (LATCHED_QOS, STREAM_QOS, accepted, declare, declare_cost, declare_plant, rejected,
                                  spin, to_time)
from gpi_ros.core.validation import as_vector
from gpi_ros_interfaces.msg import ForceCommand, PlantParams, PlantState
from gpi_ros_interfaces.srv import InjectDamage, ResetPlant, SelectController

from .simulator import PlantSimulator, Sample

CLOCK_MODES = ("realtime", "lockstep")


class PlantSimNode(Node):
    """Publishes the plant state each period and applies the selected controller's commands."""

    def __init__(self) -> None:
        super().__init__("plant_sim")
        plant = declare_plant(self)
        Q, R = declare_cost(self, plant.n, plant.m)
        rate = declare(self, "rate_hz", 1000.0, "control rate (Hz): one state sample and one step per period",
                       read_only=True)
        if not (isinstance(rate, float) and math.isfinite(rate) and rate > 0):
            raise ConfigError("rate_hz", f"expected a positive rate, got {rate!r}")
        self.mode = declare(self, "clock_mode", "realtime", "realtime (wall-clock timer) or lockstep", read_only=True)
        if self.mode not in CLOCK_MODES:
            raise ConfigError("clock_mode", f"expected one of {CLOCK_MODES}, got {self.mode!r}")
        self.timeout = declare(self, "lockstep_timeout", 1.0,
                               "lockstep: wall seconds to wait for the selected command before stepping without it")
        self.duration = declare(self, "duration", 0.0, "run length (s): samples k = 0 .. duration*rate_hz - 1 are "
                                "published (one per period), then stepping stops; 0 = forever", read_only=True)
        self.exit_when_done = declare(self, "exit_when_done", False, "exit the process once duration is reached",
                                      read_only=True)
        self.min_subscribers = declare(self, "min_subscribers", 1,
                                       "lockstep: wait for this many state subscribers before the first sample",
                                       read_only=True)
        self.min_controllers = declare(self, "min_controllers", 1,
                                       "lockstep: wait for this many command publishers before the first sample",
                                       read_only=True)
        self.known = set(declare(self, "controllers", [""], "controller names select_controller accepts "
                                 "(besides any source that has sent a command); [''] = any", read_only=True)) - {""}
        publish_clock = declare(self, "publish_clock", True, "lockstep: publish /clock (simulation time)",
                                read_only=True)
        x0 = declare(self, "x0", [0.1] + [0.0] * (plant.n - 1), "initial and default reset state", read_only=True)
        selected = declare(self, "controller", "", "initially selected controller (ForceCommand.source)")
        self.sim = PlantSimulator(plant, as_vector(x0, "x0", plant.n), rate, Q, R, selected=selected)

        self.state_pub = self.create_publisher(PlantState, "state", STREAM_QOS)
        self.params_pub = self.create_publisher(PlantParams, "plant_params", LATCHED_QOS)
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if self.mode == "lockstep" and publish_clock \
            else None
        # simulation time twice a second of wall time: cheap progress for launchers and dashboards
        self.progress_pub = self.create_publisher(Clock, "progress", 10)
        self.create_timer(0.5, self._on_progress)
        self.command_sub = self.create_subscription(ForceCommand, "command", self._on_command, STREAM_QOS)
        self.create_service(InjectDamage, "inject_damage", self._on_inject_damage)
        self.create_service(ResetPlant, "reset", self._on_reset)
        self.create_service(SelectController, "select_controller", self._on_select)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._msg = PlantState()
        self._msg.header.frame_id = self.get_namespace()
        self._started = False
        self._finished = False
        self._bad_commands = 0
        self._publish_params(0.0)
        if self.mode == "realtime":
            self._start()
            self.timer = self.create_timer(self.sim.dt, self._on_tick)
        else:
            self.timer = self.create_timer(0.005, self._on_lockstep_watchdog)
        self.get_logger().info(
            f"plant_sim: {type(plant).__name__} n={plant.n} m={plant.m}, {rate:g} Hz {self.mode}, "
            f"controller={selected or '(none)'}")

    # ------------------------------------------------------------- stepping
    def _start(self) -> None:
        self._started = True
        self._publish(self.sim.initial_sample())

    def _on_progress(self) -> None:
        msg = Clock()
        to_time(msg.clock, self.sim.t)
        self.progress_pub.publish(msg)

    def _on_tick(self) -> None:
        """Realtime: one period per timer tick."""
        if not self._finished:
            self._step()

    def _on_lockstep_watchdog(self) -> None:
        """Lockstep: start once subscribers are there; step without a command after the timeout."""
        if self._finished:
            return
        if not self._started:
            if (self.state_pub.get_subscription_count() >= self.min_subscribers
                    and self.command_sub.get_publisher_count() >= self.min_controllers):
                self._start()
            return
        if time.monotonic() - self._published_mono > self.timeout:
            self._step()

    def _step(self) -> None:
        if self.duration > 0 and self.sim.seq + 1 >= round(self.duration * self.sim.rate_hz):
            self._finished = True
            self.get_logger().info(f"duration {self.duration:g} s reached: {self.sim.seq + 1} samples published, "
                                   f"{self.sim.missed_periods} missed periods")
            if self.exit_when_done:
                raise SystemExit(0)
            return
        sample, changed = self.sim.step(time.time())
        if changed:
            self._publish_params(sample.t)
        self._publish(sample)

    def _publish(self, sample: Sample) -> None:
        m = self._msg
        to_time(m.header.stamp, sample.t)
        m.seq = sample.seq
        m.x = sample.x.tolist()
        m.u_applied = sample.u_applied.tolist()
        m.controller = sample.controller
        m.step_cost = sample.step_cost
        m.revision = sample.revision
        m.flags = sample.flags
        m.command_latency = sample.command_latency
        m.command_on_time = sample.command_on_time
        m.missed_periods = sample.missed_periods
        if self.clock_pub is not None:
            clock = Clock()
            clock.clock = m.header.stamp
            self.clock_pub.publish(clock)
        now = time.time()
        to_time(m.publish_stamp, now)
        self.sim.mark_published(now)
        self._published_mono = time.monotonic()
        self.state_pub.publish(m)

    def _publish_params(self, t: float) -> None:
        msg = PlantParams()
        to_time(msg.header.stamp, t)
        msg.header.frame_id = self.get_namespace()
        msg.revision = self.sim.revision
        params = self.sim.plant.parameters
        msg.names = list(params)
        msg.values = [float(v) for v in params.values()]
        model = self.sim.plant.linearization()
        msg.n, msg.m = self.sim.plant.n, self.sim.plant.m
        if model is not None:
            msg.a = model[0].ravel().tolist()
            msg.b = model[1].ravel().tolist()
        msg.q = self.sim.Q.ravel().tolist()
        msg.r = self.sim.R.ravel().tolist()
        self.params_pub.publish(msg)

    # ------------------------------------------------------------ callbacks
    def _on_command(self, msg: ForceCommand) -> None:
        try:
            due = self.sim.submit(msg.source, msg.state_seq, msg.u, time.time())
        except ConfigError as exc:
            self._bad_commands += 1
            self.get_logger().warning(f"ignored command from {msg.source!r}: {exc}",
                                      throttle_duration_sec=1.0)
            return
        if due and self.mode == "lockstep" and self._started and not self._finished:
            self._step()

    def _on_inject_damage(self, request: InjectDamage.Request, response: InjectDamage.Response):
        try:
            if len(request.names) != len(request.values):
                raise ConfigError("values", f"expected one value per name ({len(request.names)}), "
                                            f"got {len(request.values)}")
            updates = dict(zip(request.names, request.values))
            effective = self.sim.schedule_damage(updates, request.reset_state, list(request.x0), request.at_time)
        except ConfigError as exc:
            response.success, response.message, response.effective_time = False, str(exc), math.nan
            return response
        text = ", ".join(f"{k}={v:g}" for k, v in updates.items()) + (" + state reset" if request.reset_state else "")
        response.success, response.effective_time = True, effective
        response.message = f"{text} at t = {effective:.6g} s"
        self.get_logger().info(f"damage scheduled: {response.message}")
        return response

    def _on_reset(self, request: ResetPlant.Request, response: ResetPlant.Response):
        try:
            effective = self.sim.schedule_reset(list(request.x0), request.restore_parameters)
        except ConfigError as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success = True
        response.message = f"state reset{' and parameters restored' if request.restore_parameters else ''} " \
                           f"at t = {effective:.6g} s"
        return response

    def _on_select(self, request: SelectController.Request, response: SelectController.Response):
        known = self.known | set(self.sim.sources())
        if request.name and self.known and request.name not in known:
            response.ok, response.previous = False, self.sim.selected
            response.message = f"unknown controller {request.name!r}; known: {', '.join(sorted(known))}"
            return response
        previous = self.sim.select(request.name)
        response.ok, response.previous = True, previous
        response.message = f"selected {request.name or '(none)'} from the next period (was {previous or '(none)'})"
        self.get_logger().info(response.message)
        # lockstep: the new controller may already have answered the current sample
        if self.mode == "lockstep" and self._started and self.sim.awaited_command() is not None:
            self._step()
        return response

    def _on_set_parameters(self, params):
        for p in params:
            if p.name == "controller":
                self.sim.select(str(p.value))
            elif p.name == "lockstep_timeout":
                if not (isinstance(p.value, float) and p.value > 0):
                    return rejected(f"lockstep_timeout: expected a positive number of seconds, got {p.value!r}")
                self.timeout = p.value
        return accepted()


def main(args=None) -> int:
    """``ros2 run gpi_ros plant_sim`` / ``gpi-ros run plant_sim``."""
    return spin(PlantSimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
