"""``plant_sim``: the plant simulator node (wraps :class:`plant_sim.simulator.PlantSimulator`).

Topics (relative to the node namespace)
    ``state`` (gpi_ros_interfaces/PlantState, published every period),
    ``progress`` (rosgraph_msgs/Clock: simulation time, twice a second of wall time),
    ``plant_params`` (gpi_ros_interfaces/PlantParams, latched, at start and after changes),
    ``/clock`` (rosgraph_msgs/Clock, lockstep mode with ``publish_clock``);
    subscribes ``command`` (gpi_ros_interfaces/ForceCommand, every controller publishes there)
    and, in lockstep, ``state/recorded`` (rosgraph_msgs/Clock: a recorder's progress; the resolved
    state topic + ``/recorded``, so a remapped ``state`` keeps its pacing).
Services
    ``inject_damage`` (InjectDamage), ``reset`` (ResetPlant), ``select_controller`` (SelectController).
Clock modes
    ``realtime``: a loop thread of its own steps at ``rate_hz`` on absolute monotonic ticks
    (:class:`PlantLoop`; the executor only handles commands and services meanwhile); each tick
    steps with the latest command of the selected controller (a period without a command
    answering the last sample is counted as missed, and the previous command is held). A run
    that missed more than 1 % of its periods ends with a warning with the numbers.
    ``lockstep``: the plant steps as soon as the selected controller's command answering the
    last sample arrives, or after ``lockstep_timeout`` s of wall time (counted as missed);
    the run is deterministic and as fast as the machine allows, but never more than
    ``lockstep_recorder_lead`` s of simulation time ahead of a recorder that reports on
    ``state/recorded`` what it has written (so nothing is overwritten before it is recorded).
"""

from __future__ import annotations

import gc
import json
import math
import resource
import sys
import threading
import time
from typing import Callable, Iterable

import numpy as np
import rclpy

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from gpi_ros.core.errors import ConfigError
from gpi_ros.core.sensor import SensorModel
from gpi_ros.nodes.executors import ResilientSpinner
from gpi_ros.nodes.publish import GuardedPublisher
from gpi_ros.nodes.common import (flat_matrix, declare_stream_qos, LATCHED_QOS, RECORDED_EVERY, RECORDED_SUFFIX, accepted,
                                  declare, declare_cost, declare_plant, rejected, spin, from_time, to_time)
from gpi_ros.core.validation import as_vector, integer, positive
from gpi_ros.nodes import cdr
from gpi_ros_interfaces.msg import ForceCommand, PlantParams, PlantState
from gpi_ros_interfaces.srv import InjectDamage, ResetPlant, SelectController

from .schedule import MISSED_WARNING_PCT, TickSchedule
from .simulator import PlantSimulator, Sample, damping_gain

CLOCK_MODES = ("realtime", "lockstep")
NO_WAIT = Duration(seconds=0)
LINGER_MIN_S = 1.0  # after the last sample, before the acknowledgements are checked
#: GIL switch interval of a realtime plant process (s): a loop thread waking for its tick waits at
#: most this long for a thread running Python (the default, 5 ms, is five 1 kHz periods).
SWITCH_INTERVAL = 1e-4
#: realtime loop: at most this many commands taken from the subscription right before one step
COMMANDS_PER_TICK = 100
MISSED_SEQS_KEPT = 10_000  # stats_file: at most this many missed periods and late answers listed
#: before sample 0: a plant still waiting for its subscribers, controllers or events says so this often (s)
WAITING_NOTE_S = 5.0
GRAPH_WAIT_S = 2.0  # before sample 0: how long state subscribers on the graph are waited for to match
#: lockstep: wall seconds a plant held by its recorder waits for the recorder's progress before it
#: stops waiting for it (a recorder that hangs must not stop the run; the warning says so)
RECORDER_STALL_S = 30.0


class TimingRecorder:
    """Publish times and command latencies of a run, in preallocated arrays (no work per period
    beyond a few stores); :meth:`summary` gives jitter, latency percentiles and CPU time.

    Two latencies: ``latency`` is what the step found (the command that arrived before the
    step was due, NaN when it had not), ``answer`` is the first answer of the selected
    controller to each published sample whenever it arrived, late ones included.
    """

    def __init__(self, capacity: int) -> None:
        self.publish = np.full(capacity, np.nan)
        self.latency = np.full(capacity, np.nan)
        self.count = 0
        self.published_by_seq = np.full(capacity, np.nan)  # monotonic publish time of sample seq
        self.answer = np.full(capacity, np.nan)            # first answer to sample seq - publish time
        #: realtime: seconds sample 0 waited for its answers before the clock started (None: it did not
        #: wait); that wait is the connection, not a period: sample 0's answer and the first period are
        #: then left out of the latency and jitter figures and reported as ``start_answer_s``
        self.start_answer_s: float | None = None

    def record(self, publish_time: float, latency: float, seq: int) -> None:
        if self.count < self.publish.shape[0]:
            self.publish[self.count] = publish_time
            self.latency[self.count] = latency
        if 0 <= seq < self.published_by_seq.shape[0]:
            self.published_by_seq[seq] = publish_time
        self.count += 1

    def answered(self, seq: int, received: float) -> None:
        """The selected controller's command answering sample ``seq`` arrived at ``received`` (monotonic)."""
        if 0 <= seq < self.answer.shape[0] and math.isnan(self.answer[seq]):
            self.answer[seq] = received - self.published_by_seq[seq]

    def summary(self, dt: float, missed: int, overruns: int, skipped: int = 0) -> dict:
        k = min(self.count, self.publish.shape[0])
        first = 0 if self.start_answer_s is None else 1  # the first period that is one (see start_answer_s)
        periods = np.diff(self.publish[first:k])
        jitter = np.abs(periods - dt) * 1e6
        lat = self.latency[2 * first:k]  # after a start wait, step 1's command is sample 0's answer
        lat = lat[np.isfinite(lat)] * 1e6
        answers = self.answer[first:]
        answers = answers[np.isfinite(answers)] * 1e6
        usage = resource.getrusage(resource.RUSAGE_SELF)
        pct = (lambda a, q: float(np.percentile(a, q)) if a.size else float("nan"))
        # the periodic part: from sample 0, or after a start wait from the clock's start (sample 1 is due
        # one period after it), so that the wait is not counted as periods due (bench/realtime.py)
        wall = (float("nan") if k <= 1 else float(self.publish[k - 1] - self.publish[0]) if first == 0 else
                float(self.publish[k - 1] - self.publish[1]) + dt)
        late_steps = np.flatnonzero(np.isnan(self.latency[1:k])) + 1  # sample 0 has no command to find
        stats = {
            "samples": int(self.count), "missed_periods": int(missed), "overruns": int(overruns),
            "skipped_periods": int(skipped),
            "missed_pct": 100.0 * (missed + skipped) / max(1, self.count - 1 + skipped),
            "achieved_rate_hz": (k - 1) / wall if k > 1 and wall > 0 else float("nan"),
            "jitter_us": {"p50": pct(jitter, 50), "p99": pct(jitter, 99), "max": pct(jitter, 100)},
            "latency_us": {"p50": pct(lat, 50), "p99": pct(lat, 99), "max": pct(lat, 100)},
            "answered": int(answers.size),
            "answer_latency_us": {"p50": pct(answers, 50), "p99": pct(answers, 99), "max": pct(answers, 100)},
            "cpu_s": usage.ru_utime + usage.ru_stime, "wall_s": wall,
            # for attribution (bench/realtime.py): the periods whose step found no on-time command, as
            # [previous publish, this publish] on the monotonic clock, and the samples answered late
            "missed_windows": [[float(self.publish[i - 1]), float(self.publish[i])]
                               for i in late_steps[:MISSED_SEQS_KEPT]],
            "late_answer_seqs": [int(i) for i in np.flatnonzero(self.answer[first:] > dt)[:MISSED_SEQS_KEPT] + first],
            "start_answer_s": self.start_answer_s,
        }
        stats["text"] = (f"missed {stats['missed_pct']:.2f} % of the periods, "
                         f"rate {stats['achieved_rate_hz']:.1f} Hz, jitter p99 {stats['jitter_us']['p99']:.0f} us, "
                         f"latency p50/p99 {stats['latency_us']['p50']:.0f}/{stats['latency_us']['p99']:.0f} us")
        return stats


class PlantSimNode(Node):
    """Publishes the plant state each period and applies the selected controller's commands."""

    def __init__(self, **node_options) -> None:
        """``node_options`` go to ``rclpy.node.Node`` (e.g. ``namespace``, ``cli_args`` when composed)."""
        super().__init__("plant_sim", **node_options)
        plant = declare_plant(self)
        Q, R = declare_cost(self, plant.n, plant.m)
        rate = declare(self, "rate_hz", 1000.0, "control rate (Hz): one state sample and one step per period",
                       read_only=True)
        if not (isinstance(rate, float) and math.isfinite(rate) and rate > 0):
            raise ConfigError("rate_hz", f"expected a positive rate, got {rate!r}")
        self.mode = declare(self, "clock_mode", "realtime", "realtime (wall-clock timer) or lockstep", read_only=True)
        if self.mode not in CLOCK_MODES:
            raise ConfigError("clock_mode", f"expected one of {CLOCK_MODES}, got {self.mode!r}")
        # every sample says whether its first answer makes the plant step (controllers then answer once)
        self._mode_flag = PlantState.FLAG_LOCKSTEP if self.mode == "lockstep" else 0
        self.timeout = declare(self, "lockstep_timeout", 1.0,
                               "lockstep: wall seconds to wait for the selected command before stepping without it")
        self.duration = declare(self, "duration", 0.0, "run length (s): samples k = 0 .. duration*rate_hz - 1 are "
                                "published (one per period), then stepping stops; 0 = forever", read_only=True)
        self.exit_when_done = declare(self, "exit_when_done", False, "exit the process once duration is reached",
                                      read_only=True)
        self.wake_margin = declare(self, "wake_margin", 0.0003, "realtime: seconds before each tick at which "
                                   "the loop thread stops sleeping and polls the clock (a sleeping thread wakes "
                                   "late; 0 = sleep to the tick)", read_only=True)
        self.recorder_lead = declare(self, "lockstep_recorder_lead", 0.5, "lockstep: at most this many seconds "
                                     "of simulation time ahead of a recorder that reports what it has written on "
                                     "state/recorded (the project's recorder does): a recording is then complete "
                                     "however slow the recorder is; 0 = do not wait for it", read_only=True)
        positive(self.recorder_lead, "lockstep_recorder_lead", allow_zero=True)
        self.exit_linger = declare(self, "exit_linger", 5.0, "with exit_when_done: at most this many seconds "
                                   "the node keeps serving after the last sample, until every reliable subscriber "
                                   "(a recorder) has acknowledged every state", read_only=True)
        self.stats_file = declare(self, "stats_file", "", "write timing statistics (JSON) here at the end of the "
                                  "run: periods, missed, jitter, latency, CPU", read_only=True)
        self.min_subscribers = declare(self, "min_subscribers", 1,
                                       "wait for this many state subscribers before the first sample",
                                       read_only=True)
        self.min_controllers = declare(self, "min_controllers", 1,
                                       "wait for this many command publishers before the first sample",
                                       read_only=True)
        self.min_events = declare(self, "min_events", 0,
                                  "wait until this many events are scheduled through inject_damage before the "
                                  "first sample (a launcher that schedules a scenario's events sets their count, "
                                  "so no run starts before its schedule)", read_only=True)
        integer(self.min_events, "min_events", minimum=0)
        self.start_answer_timeout = positive(declare(
            self, "start_answer_timeout", 10.0, "realtime: at most this many seconds sample 0 waits for the "
            "answers of the controllers min_controllers counts before the clock starts (a discovery completed in "
            "one direction only matches the plant's command reader but delivers no command: the run would start "
            "on the fail-safe); 0 = start at once", read_only=True), "start_answer_timeout", allow_zero=True)
        self._scheduled_events = 0
        self.known = set(declare(self, "controllers", [""], "controller names select_controller accepts "
                                 "(besides any source that has sent a command); [''] = any", read_only=True)) - {""}
        publish_clock = declare(self, "publish_clock", True, "lockstep: publish /clock (simulation time)",
                                read_only=True)
        x0 = declare(self, "x0", [0.1] + [0.0] * (plant.n - 1), "initial and default reset state", read_only=True)
        selected = declare(self, "controller", "", "initially selected controller (ForceCommand.source)")
        failsafe_timeout = declare(self, "failsafe.timeout", 0.25, "wall seconds without a command from the selected "
                                   "controller after which the plant applies its damping law; 0 = never",
                                   read_only=True)
        latch = declare(self, "failsafe.latch", False, "stay in fail-safe until select_controller is called "
                        "(default: leave it when the selected controller answers again)", read_only=True)
        damping = declare(self, "failsafe.damping", 4.0, "mass_spring: fail-safe force -c * velocity on each "
                          "actuated mass (eq. 36: c = 4)", read_only=True)
        gain = declare(self, "failsafe.gain", Parameter.Type.DOUBLE_ARRAY, "fail-safe gain K_fs (m*n row-major, "
                       "u = -K_fs x); default from failsafe.damping (mass_spring) or zero", read_only=True)
        u_max = declare(self, "u_max", Parameter.Type.DOUBLE_ARRAY, "actuator limits |u_i| <= u_max[i] (one value "
                        "for all inputs, or m values); default: none", read_only=True)
        positive(failsafe_timeout, "failsafe.timeout", allow_zero=True)
        self.sensor = SensorModel(
            noise_std=declare(self, "sensor.noise_std", 0.0, "standard deviation of the noise added to the "
                              "published state (the plant keeps the true state)", read_only=True),
            drop_rate=declare(self, "sensor.drop_rate", 0.0, "probability that a sample is not published "
                              "(seeded, deterministic per sample)", read_only=True),
            seed=declare(self, "sensor.seed", 0, "seed of the sensor model", read_only=True))
        self.dropped = 0
        self._cost_since_published = 0.0
        self.sim = PlantSimulator(plant, as_vector(x0, "x0", plant.n), rate, Q, R, selected=selected,
                                  failsafe_gain=(flat_matrix(gain, "failsafe.gain", plant.m, plant.n) if gain
                                                 else damping_gain(plant, positive(damping, "failsafe.damping",
                                                                                   allow_zero=True))),
                                  failsafe_timeout=failsafe_timeout, failsafe_latch=bool(latch),
                                  u_max=as_vector(u_max, "u_max") if u_max else None)

        qos = declare_stream_qos(self)
        self.state_pub = self.create_publisher(PlantState, "state", qos)
        self.state_out = GuardedPublisher(self.state_pub, self.get_logger(), "state")  # a refusal loses one sample
        self.params_pub = self.create_publisher(PlantParams, "plant_params", LATCHED_QOS)
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if self.mode == "lockstep" and publish_clock \
            else None
        # simulation time twice a second of wall time: cheap progress for launchers and dashboards
        self.progress_pub = self.create_publisher(Clock, "progress", 10)
        self.create_timer(0.5, self._on_progress)
        # raw CDR both ways (gpi_ros.nodes.cdr): no rosidl conversion per period
        self.command_sub = self.create_subscription(ForceCommand, "command", self._on_command, qos, raw=True)
        # lockstep: the recorder's progress (simulation time of the newest state it wrote), see _behind_recorder
        self.recorded_sub = self.create_subscription(Clock, self.state_pub.topic_name + RECORDED_SUFFIX,
                                                     self._locked(self._on_recorded), 10) \
            if self.mode == "lockstep" and self.recorder_lead > 0 else None
        if self.recorded_sub is not None and self.recorder_lead * rate + 2 * RECORDED_EVERY > qos.depth:
            self.get_logger().warning(
                f"lockstep_recorder_lead {self.recorder_lead:g} s is {self.recorder_lead * rate:.0f} samples at "
                f"{rate:g} Hz, close to qos.depth = {qos.depth}: a recorder behind by the lead may still lose "
                "samples (lead * rate_hz + 64 must stay below qos.depth and the recorder's --depth)")
        self._recorded_t = 0.0  # sample 0 may go out before the recorder's first report
        self._reported_mono = 0.0
        self._held: Sample | None = None  # lockstep: the next sample, stepped to, waiting for the recorder
        self._held_since: float | None = None
        self._recorder_waits = 0
        self._recorder_wait_s = 0.0
        self._recorder_abandoned = False
        self._recorder_reported = False
        self.create_service(InjectDamage, "inject_damage", self._locked(self._on_inject_damage))
        self.create_service(ResetPlant, "reset", self._locked(self._on_reset))
        self.create_service(SelectController, "select_controller", self._locked(self._on_select))
        self.add_on_set_parameters_callback(self._locked(self._on_set_parameters))

        self.frame_id = self.get_namespace()
        #: serializes the loop thread's steps with the executor's callbacks (commands, services)
        self.lock = threading.Lock()
        self._started = False
        self._finished = False
        self._bad_commands = 0
        self._publish_params(0.0)
        self.overruns = 0
        self.skipped = 0  # periods the realtime loop skipped after falling behind (TickSchedule)
        self.timing = TimingRecorder(int(round(self.duration * rate)) if self.duration > 0 else 600_000)
        self.get_logger().info(
            f"plant_sim: {type(plant).__name__} n={plant.n} m={plant.m}, {rate:g} Hz {self.mode}, "
            f"controller={selected or '(none)'}")

    def _locked(self, callback):
        """``callback`` run under :attr:`lock` (the realtime loop steps on another thread)."""
        def run(*args):
            with self.lock:
                return callback(*args)
        return run

    # ------------------------------------------------------------- stepping
    def _start(self, announce: bool = True) -> bool:
        """Publish sample 0; False when the sensor model dropped it. ``announce``: log the run's start now
        (a realtime plant that first waits for sample 0's answers logs it when its clock starts)."""
        self._started = True
        self.sim.mark_started(time.time())
        published = self._publish(self.sim.initial_sample())
        if announce:
            self._announce_start()
        return published

    def _announce_start(self, detail: str = "") -> None:
        self.get_logger().info(f"run started: sample 0 published{detail}")  # harnesses time their faults from here

    def _answers_awaited(self) -> int:
        """How many distinct controllers sample 0 waits for: ``min_controllers``, counted among the configured
        ``controllers`` when those are named (an extra publisher that never answers, such as a start gate,
        is not waited for)."""
        return min(self.min_controllers, len(self.known)) if self.known else self.min_controllers

    def _answered_start(self) -> list[str]:
        """The controllers that have answered sample 0 (among the configured ones when those are named)."""
        sources = self.known if self.known else set(self.sim.sources())
        return sorted(name for name in sources if self.sim.has_answered(name, 0))

    def _on_progress(self) -> None:
        msg = Clock()
        with self.lock:
            to_time(msg.clock, self.sim.t)
        self.progress_pub.publish(msg)

    @staticmethod
    def run_group(executor, plants: list["PlantSimNode"], running: Callable[[], bool] = rclpy.ok) -> None:
        """The loop of one or more plants sharing an executor (see :func:`run_plants`); a plant stopped
        before its duration (a signal, ``duration`` 0) still ends with its end line, warning and stats."""
        try:
            run_plants(executor, plants, running)
        finally:
            for plant in plants:
                locked = plant.lock.acquire(timeout=1.0)  # (the loop thread is stopped and joined by now)
                try:
                    if plant._started and not plant._finished:
                        plant._finished = True
                        plant._report_end(f"stopped at t = {plant.sim.t:.3f} s")
                except Exception as exc:  # (never hide why the loop ended)
                    plant.get_logger().error(f"end-of-run report failed: {exc!r}")
                finally:
                    if locked:
                        plant.lock.release()

    def _on_lockstep_watchdog(self) -> None:
        """Lockstep: step without the command once ``lockstep_timeout`` s have passed since the last sample;
        stop waiting for a recorder that left, or that reported no progress for :data:`RECORDER_STALL_S` s."""
        with self.lock:
            if not self._started or self._finished:
                return
            now = time.monotonic()
            if self._held is not None:
                if self.recorded_sub.get_publisher_count() == 0:
                    self.get_logger().warning("the recorder left while the plant waited for it: running on")
                    return self._resume()
                if now - max(self._held_since, self._reported_mono) <= RECORDER_STALL_S:
                    return
                self._recorder_abandoned = True
                self.get_logger().error(
                    f"the recorder reported no progress for {RECORDER_STALL_S:g} s (last recorded state at "
                    f"t = {self._recorded_t:.3f} s, plant at t = {self.sim.t:.3f} s): running on without waiting "
                    "for it; its recording may lose samples (gpi-ros launch compares the bag with what was published)")
                self._resume()
            elif now - self._published_mono > self.timeout:
                self._step()

    def _behind_recorder(self, t: float) -> bool:
        """Lockstep: True while a recorder of ``state`` (a publisher of ``state/recorded`` is matched) has
        written states more than ``lockstep_recorder_lead`` s of simulation time older than the sample at
        ``t`` about to be published (the plant has stepped to it with the command that was due: only
        its publication waits, so the run does not depend on the recorder's speed).

        A lockstep plant runs as fast as its controllers answer, faster than one recorder can write
        several plants' streams (one plant per process): without this its writer's history (``qos.depth``)
        overwrites samples the recorder has not taken yet. With several recorders the plant follows the
        most advanced report (the reports carry no recorder identity).
        """
        if self.recorded_sub is None or self._recorder_abandoned or t - self._recorded_t <= self.recorder_lead:
            return False
        return self.recorded_sub.get_publisher_count() > 0

    def _on_recorded(self, msg: Clock) -> None:
        """The recorder's progress: publish the held sample once it is within the lead."""
        self._recorded_t = max(self._recorded_t, from_time(msg.clock))
        self._reported_mono = time.monotonic()
        if not self._recorder_reported:  # (until its first report a recorder still being discovered is not waited for)
            self._recorder_reported = True
            self.get_logger().info(f"a recorder reports on {self.recorded_sub.topic_name}: the states go out at most "
                                   f"{self.recorder_lead:g} s of simulation time ahead of what it has written")
        if self._held is not None and not self._behind_recorder(self._held.t):
            self._resume()

    def _resume(self) -> None:
        """Publish the held sample (a dropped one: the next period follows at once, as in :meth:`_step`)."""
        self._recorder_wait_s += time.monotonic() - self._held_since
        sample, self._held, self._held_since = self._held, None, None
        if not self._publish(sample):
            self._step()

    def _ready(self) -> bool:
        """``min_subscribers`` state subscribers and ``min_controllers`` command publishers matched, and
        ``min_events`` events scheduled."""
        return not self._waiting_for()

    def _waiting_for(self) -> list[str]:
        """What sample 0 still waits for, as ``what have/wanted`` (empty when ready)."""
        counts = (("state subscribers", self.state_pub.get_subscription_count(), self.min_subscribers),
                  ("command publishers", self.command_sub.get_publisher_count(), self.min_controllers),
                  ("scheduled events", self._scheduled_events, self.min_events))
        return [f"{what} {have}/{wanted}" for what, have, wanted in counts if have < wanted]

    def _unmatched_subscribers(self) -> int:
        """State subscribers the graph shows that are not matched yet (a recorder started beside the stack)."""
        return max(0, self.count_subscribers(self.state_pub.topic_name) - self.state_pub.get_subscription_count())

    def _report_end(self, reason: str) -> None:
        """The run's end line (``reason``: the duration reached, or the node stopped before it), the missed-period
        warning of a realtime run above :data:`MISSED_WARNING_PCT`, and the ``stats_file``."""
        stats = self.timing.summary(self.sim.dt, self.sim.missed_periods, self.overruns, self.skipped)
        if self.state_out.refused:
            stats["publish_failures"] = self.state_out.refused
            stats["text"] += f"; {self.state_out.refused} states refused by the middleware (lost)"
        if self.recorded_sub is not None:
            stats["recorder_waits"] = self._recorder_waits
            stats["recorder_wait_s"] = round(self._recorder_wait_s, 3)
            if self._recorder_waits:
                stats["text"] += (f"; held {self._recorder_waits} times for the recorder "
                                  f"({self._recorder_wait_s:.1f} s)")
        skipped = f" + {self.skipped} skipped" if self.skipped else ""
        self.get_logger().info(f"{reason}: {self.sim.seq + 1} samples published, "
                               f"{self.sim.missed_periods} missed periods{skipped}; {stats['text']}")
        if self.mode == "realtime" and stats["missed_pct"] > MISSED_WARNING_PCT:
            self.get_logger().warning(missed_warning(self.get_namespace(), stats))
        if self.stats_file:
            with open(self.stats_file, "w") as out:
                json.dump(stats, out, indent=2)

    def _step(self) -> None:
        if self._held is not None:  # stepped already; its sample waits for the recorder (_resume publishes it)
            return
        if self.duration > 0 and self.sim.seq + 1 >= round(self.duration * self.sim.rate_hz):
            self._finished = True
            self._report_end(f"duration {self.duration:g} s reached")
            return
        while True:
            sample, changed = self.sim.step(time.time())
            if changed:
                self._publish_params(sample.t)
            if self.mode == "lockstep" and self._behind_recorder(sample.t):
                self._held, self._held_since = sample, time.monotonic()  # _on_recorded or the watchdog go on
                self._recorder_waits += 1
                return
            if self._publish(sample) or self.mode != "lockstep":
                return
            # lockstep: a dropped sample gets no answer, so the next period follows at once
            if self.duration > 0 and self.sim.seq + 1 >= round(self.duration * self.sim.rate_hz):
                return self._step()

    def _publish(self, sample: Sample) -> bool:
        """Publish ``sample`` as the sensor measures it; False when the sensor model drops it."""
        measured = self.sensor.measure(sample.x, sample.seq)
        self._cost_since_published += sample.step_cost
        if measured is None:
            self.dropped += 1
            return False
        stamp = cdr.split_time(sample.t)
        step_cost = self._cost_since_published  # includes the periods of dropped samples
        self._cost_since_published = 0.0
        if self.clock_pub is not None:
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = stamp
            self.clock_pub.publish(clock)
        now = time.time()
        data = cdr.encode_state(stamp, self.frame_id, sample.seq, measured.tolist(), sample.u_applied.tolist(),
                                sample.controller, step_cost, sample.revision, sample.flags | self._mode_flag,
                                cdr.split_time(now),
                                sample.command_latency, sample.command_on_time, sample.missed_periods)
        self.sim.mark_published(now)
        self._published_mono = time.monotonic()
        if not self.state_out.publish(data, sample.seq):
            return False
        self.timing.record(self._published_mono, sample.command_latency, sample.seq)
        return True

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
    def _on_command(self, data: bytes) -> None:
        """A command through the executor (lockstep, and realtime when it is there before the tick)."""
        with self.lock:
            self._submit(data, time.time(), time.monotonic())

    def _take_commands(self) -> int:
        """Realtime loop, right before a step, under :attr:`lock`: take every command waiting in the
        subscription (ros2_control reads its command buffers at ``update()`` the same way).

        A command that arrived before the tick drives this step even when the executor's thread
        is busy (a controller composed in this process, learning after it answered): waiting
        for the executor to dispatch it would turn that into a missed period. Its arrival time
        is the one the middleware stamped on reception. Returns the commands taken.
        """
        taken = 0
        handle = self.command_sub.handle
        offset = time.time() - time.monotonic()  # wall -> monotonic for the latency records
        with handle:
            while taken < COMMANDS_PER_TICK:  # a flood waits for the next tick (and the executor)
                message = handle.take_message(self.command_sub.msg_type, True)
                if message is None:
                    return taken
                data, info = message
                received = info.get("received_timestamp") or 0
                received_wall = received * 1e-9 if received > 0 else time.time()
                self._submit(data, received_wall, received_wall - offset)
                taken += 1
        return taken

    def _submit(self, data: bytes, received_wall: float, received_mono: float) -> None:
        """Decode one command and hand it to the simulator (the caller holds :attr:`lock`)."""
        try:
            source, state_seq, u = cdr.decode_command(data)
        except (cdr.CdrError, UnicodeDecodeError) as exc:
            self._bad_commands += 1
            self.get_logger().warning(f"ignored a command that is not a ForceCommand: {exc}",
                                      throttle_duration_sec=1.0)
            return
        try:
            due = self.sim.submit(source, state_seq, u, received_wall)
        except ConfigError as exc:
            self._bad_commands += 1
            self.get_logger().warning(f"ignored command from {source!r}: {exc}", throttle_duration_sec=1.0)
            return
        if source == self.sim.selected:
            self.timing.answered(state_seq, received_mono)
        elif not self.sim.selected:  # a controller answers but none is selected: its commands drive nothing
            self.get_logger().warning(
                f"commands from {source!r} arrive but no controller is selected, so none is applied "
                f"(lockstep: every sample waits lockstep_timeout for one): select it with -p controller:={source} "
                f"or `gpi-ros switch {source} --ns {self.get_namespace()}`", throttle_duration_sec=10.0)
        if due and self.mode == "lockstep" and self._started and not self._finished:
            self._step()

    def _on_inject_damage(self, request: InjectDamage.Request, response: InjectDamage.Response):
        try:
            if len(request.names) != len(request.values):
                raise ConfigError("values", f"expected one value per name ({len(request.names)}), "
                                            f"got {len(request.values)}")
            twice = sorted({name for name in request.names if list(request.names).count(name) > 1})
            if twice:  # a dict would keep the last value silently
                raise ConfigError("names", f"{', '.join(twice)}: given more than once in one request")
            updates = dict(zip(request.names, request.values))
            effective = self.sim.schedule_damage(updates, request.reset_state, list(request.x0), request.at_time)
        except ConfigError as exc:
            response.success, response.message, response.effective_time = False, str(exc), math.nan
            return response
        text = ", ".join(f"{k}={v:g}" for k, v in updates.items()) + (" + state reset" if request.reset_state else "")
        response.success, response.effective_time = True, effective
        response.message = f"{text} at t = {effective:.6g} s"
        self._scheduled_events += 1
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
        previous = self.sim.select(request.name, time.time())
        response.ok, response.previous = True, previous
        response.message = f"selected {request.name or '(none)'} from the next period (was {previous or '(none)'})"
        note = unheard_selection_note(request.name, self.known, self.sim.sources(), self.sim.failsafe_timeout)
        if note:
            response.message += f"; {note}"
            self.get_logger().warning(response.message)
        else:
            self.get_logger().info(response.message)
        # lockstep: the new controller may already have answered the current sample
        if self.mode == "lockstep" and self._started and self.sim.awaited_command() is not None:
            self._step()
        return response

    def _on_set_parameters(self, params):
        for p in params:
            if p.name == "controller":
                self.sim.select(str(p.value), time.time())
            elif p.name == "lockstep_timeout":
                if not (isinstance(p.value, float) and p.value > 0):
                    return rejected(f"lockstep_timeout: expected a positive number of seconds, got {p.value!r}")
                self.timeout = p.value
        return accepted()


def unheard_selection_note(name: str, configured: set[str], sources: Iterable[str], failsafe_timeout: float) -> str:
    """The warning a ``select_controller`` reply carries when it selects a controller no command has
    come from yet and no ``controllers`` list vouches for it (a typo is accepted, then the plant
    falls back to its damping law): '' when there is nothing to say."""
    heard = set(sources)
    if not name or name in heard or name in configured:
        return ""
    fallback = (f"the fail-safe damping law takes over {failsafe_timeout:g} s after the switch unless a command "
                "from it comes" if failsafe_timeout > 0 else "the plant holds its last force until one comes "
                "(failsafe.timeout = 0: no fail-safe)")
    return (f"warning: no command from {name!r} has arrived yet (commands so far from: "
            f"{', '.join(sorted(heard)) or 'none'}), and the parameter 'controllers' is not set to vouch for it: "
            f"{fallback}")


def run_plants(executor, plants: list[PlantSimNode], running: Callable[[], bool] = rclpy.ok) -> None:
    """The plants' loop: fixed-rate stepping (realtime) or stepping on commands (lockstep).

    Several plants may share one executor (composition): they step at the same ticks. First
    every plant waits until ``min_subscribers`` state subscribers and ``min_controllers``
    command publishers are matched and ``min_events`` events are scheduled (saying what it
    waits for every :data:`WAITING_NOTE_S`), and (at most ``GRAPH_WAIT_S`` longer) until every
    state subscriber the graph shows is matched, so the run starts connected and scheduled.
    Before the first sample the start-up garbage is frozen (``gc.freeze``: a full collection
    then walks only what the run allocates, microseconds instead of milliseconds) and the GIL
    switch interval is shortened to :data:`SWITCH_INTERVAL` (a thread waiting for the
    interpreter gets it within 0.1 ms instead of 5 ms).
    Realtime: sample ``k`` is published at ``t_start + k dt`` of the monotonic clock by a
    :class:`PlantLoop` thread; this thread's executor only handles commands and service calls
    meanwhile. A tick more than 10 periods late is not caught up: the schedule restarts from
    now (counted in ``overruns``, the periods in between in ``skipped``). The loop ends when
    every plant is done (``exit_when_done``) or ``running()`` turns false (shutdown, a stop
    signal: the loop thread is stopped within 10 ms).
    """
    spin_once = ResilientSpinner(executor, plants[0].get_logger())
    ready_since = None
    waiting_since, next_note = time.monotonic(), time.monotonic() + WAITING_NOTE_S
    while running():
        if not all(p._ready() for p in plants):
            ready_since = None
            if time.monotonic() >= next_note:  # a plant that waits says for what, every WAITING_NOTE_S
                next_note += WAITING_NOTE_S
                for p in plants:
                    if waiting := p._waiting_for():
                        p.get_logger().info(f"waiting {time.monotonic() - waiting_since:.0f} s before sample 0 "
                                            f"for: {', '.join(waiting)} (matched/wanted)")
        elif not any(p._unmatched_subscribers() for p in plants):
            break
        else:  # give every state subscriber on the graph its sample 0, unless it never matches
            ready_since = ready_since or time.monotonic()
            if time.monotonic() - ready_since > GRAPH_WAIT_S:
                plants[0].get_logger().warning(f"starting although {sum(p._unmatched_subscribers() for p in plants)} "
                                               f"state subscriber(s) on the graph did not match in {GRAPH_WAIT_S:g} s "
                                               "(incompatible QoS?)")
                break
        spin_once(0.01)
    if not running():
        return
    modes = {p.mode for p in plants}
    if len(modes) > 1 or (len({p.sim.dt for p in plants}) > 1 and "realtime" in modes):
        raise ConfigError("clock_mode", "plants sharing a process need the same clock mode and rate")
    gc.collect()
    gc.freeze()
    sys.setswitchinterval(SWITCH_INTERVAL)
    realtime = plants[0].mode == "realtime"
    published = [plant._start(announce=not realtime) for plant in plants]
    if realtime:
        _await_start_answers([p for p, sent in zip(plants, published) if sent], spin_once, running)
        for plant, sent in zip(plants, published):
            if not sent:
                plant._announce_start(" (dropped by the sensor model: the clock starts without its answer)")
        if not running():
            return

    def done() -> bool:
        return all(p._finished and p.exit_when_done for p in plants)

    def linger() -> None:  # let the subscribers take what is still in flight before the writers go
        start = time.monotonic()
        end = start + max(p.exit_linger for p in plants)
        while running() and time.monotonic() < end:
            spin_once(0.01)  # at least LINGER_MIN_S (the nodes composed with the plants answer too),
            if time.monotonic() - start >= min(LINGER_MIN_S, end - start) and \
                    all(p.state_pub.wait_for_all_acked(NO_WAIT) for p in plants):  # then until acknowledged
                return

    if plants[0].mode == "lockstep":
        while running() and not done():
            spin_once(0.002)
            for plant in plants:
                plant._on_lockstep_watchdog()
        linger()
        return
    dt = plants[0].sim.dt
    thread = PlantLoop(plants, dt, plants[0].wake_margin)
    thread.start()
    try:
        while running() and not done() and thread.error is None:  # the executor only does I/O
            spin_once(0.01)
    finally:
        thread.stop()
        thread.join(timeout=5.0)
    if thread.error is not None:
        raise thread.error
    if done():
        linger()


def _await_start_answers(plants: list[PlantSimNode], spin_once: Callable[[float], None],
                         running: Callable[[], bool]) -> None:
    """Realtime: hold the plants' clock until each one's sample 0 has the answers of the controllers it
    waits for (:meth:`PlantSimNode._answers_awaited`), at most its ``start_answer_timeout`` s, then
    log each start.

    The matched-endpoint counts of :func:`run_plants` are the plant's side of discovery only: its
    command reader knows the controller's writer, but the writer may not know the reader yet (its
    subscription announcement lost and repaired at the next discovery heartbeat, seconds with 10 %
    packet loss); the writer's commands go nowhere until then and the run would start on the
    fail-safe. An answer to sample 0 proves both directions. The wait (until the clock starts:
    plants sharing a process share it) is reported (``start_answer_s`` in the stats, the start line)
    and left out of the latency and jitter figures.
    """
    start = time.monotonic()
    pending = [p for p in plants if p._answers_awaited() > 0 and p.start_answer_timeout > 0]
    done: dict[PlantSimNode, tuple[list[str], float | None]] = {}  # answers, seconds until the last (None: timed out)
    next_note = start + WAITING_NOTE_S
    while pending and running():
        still: dict[PlantSimNode, list[str]] = {}  # the plants still waiting, with the answers they have
        for plant in pending:
            with plant.lock:
                answered = plant._answered_start()
            waited = time.monotonic() - start
            if len(answered) >= plant._answers_awaited():
                done[plant] = (answered, waited)
            elif waited > plant.start_answer_timeout:
                done[plant] = (answered, None)
            else:
                still[plant] = answered
        pending = list(still)
        if pending and time.monotonic() >= next_note:
            next_note += WAITING_NOTE_S
            for plant, answered in still.items():
                plant.get_logger().info(f"sample 0 waits {time.monotonic() - start:.0f} s for its answers: "
                                        f"{len(answered)}/{plant._answers_awaited()} ({', '.join(answered) or 'none'})")
        if pending:
            spin_once(0.001)
    waited = time.monotonic() - start
    for plant in plants:
        if plant not in done:  # nothing to wait for, or stopped while waiting
            if running():
                plant._announce_start()
            else:
                plant.get_logger().info(f"stopped while sample 0 waited {1e3 * waited:.1f} ms for its answers: "
                                        "the run did not start")
            continue
        answered, after = done[plant]
        plant.timing.start_answer_s = waited
        if after is None:
            plant.get_logger().warning(
                f"sample 0 has {len(answered)} of the {plant._answers_awaited()} answers it waits for after "
                f"{plant.start_answer_timeout:g} s ({', '.join(answered) or 'none'}): starting anyway; the "
                "command publishers are matched but their commands do not arrive (a controller that cannot "
                "use the state, or discovery still incomplete): the fail-safe drives until they do")
            plant._announce_start(f", {len(answered)} of {plant._answers_awaited()} answers: the clock starts "
                                  f"after {1e3 * waited:.1f} ms")
        else:
            plant._announce_start(f", answered by {', '.join(answered)} after {1e3 * after:.1f} ms: the clock "
                                  f"starts after {1e3 * waited:.1f} ms")


class PlantLoop(threading.Thread):
    """The realtime loop of one or more plants, on its own thread (the executor does only I/O).

    Each tick of :class:`plant_sim.schedule.TickSchedule` (absolute monotonic times, a sleep
    until ``wake_margin`` before the tick, then polling) takes every plant's waiting commands
    from its subscription, steps it under its :attr:`PlantSimNode.lock` and publishes the
    samples; the executor's thread serves the same subscription (whichever takes a command
    first submits it) and the services meanwhile. Ends when every plant is finished or :meth:`stop` is called;
    an exception ends it and is kept in :attr:`error`.
    """

    def __init__(self, plants: list[PlantSimNode], dt: float, spin: float) -> None:
        super().__init__(name="plant-loop", daemon=True)
        self.plants = plants
        self.schedule = TickSchedule(dt, time.monotonic() + dt, spin)
        self.error: BaseException | None = None
        self._stop_requested = threading.Event()

    def stop(self) -> None:
        """Ask the loop to end (it finishes the tick it is in)."""
        self._stop_requested.set()

    def run(self) -> None:
        stop = self._stop_requested.is_set
        try:
            while not stop() and rclpy.ok():
                if all(p._finished for p in self.plants):
                    return
                self.schedule.wait(stop=stop)
                if stop():
                    return
                for plant in self.plants:
                    if not plant._finished:
                        with plant.lock:
                            plant._take_commands()  # what arrived by now, even if the executor is busy
                            plant._step()
                skipped = self.schedule.advance(time.monotonic())
                if skipped:
                    for plant in self.plants:
                        plant.overruns += 1
                        plant.skipped += skipped
        except BaseException as exc:  # reported by run_plants on the main thread
            self.error = exc


def missed_warning(namespace: str, stats: dict) -> str:
    """The end-of-run warning of a realtime plant that missed more than :data:`MISSED_WARNING_PCT` %."""
    return (f"{namespace}: MISSED {stats['missed_pct']:.1f} % OF ITS PERIODS ({stats['missed_periods']} without the "
            f"selected controller's answer in time, {stats['skipped_periods']} skipped by a loop that fell behind, "
            f"of {stats['samples'] - 1 + stats['skipped_periods']}): the run is not the closed loop it simulates; "
            f"every-answer latency p99 {stats['answer_latency_us']['p99'] / 1e3:.2f} ms. Lower rate_hz, or "
            f"see docs/benchmarks.md")


def main(args=None) -> int:
    """``ros2 run gpi_ros plant_sim`` / ``gpi-ros run plant_sim``."""
    return spin(PlantSimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
