"""The stack across emulated hosts, with network faults: the measurements behind docs/deployment.md.

Used by ``bench/hosts.py`` (prints the tables) and ``test/test_ros_network.py`` (asserts).
The plant runs on the ``structure`` host, the learners on ``workstation``, the recorder on
``logger`` (:class:`gpi_ros.netns.Testbed`); the same pair on one host (loopback discovery,
the loopback Fast DDS profile, ``ROS_DOMAIN_ID`` of the caller) gives the comparison.

Every run is realtime with a fixed ``duration``; faults are timed from the plant's
``run started`` log line (wall clock) and evaluated afterwards from the recorder's bag on the
logger host: the plant's ``publish_stamp`` (its wall clock; on one machine the same clock as
the fault times), flags and ``controller`` of every state, the commands and the learner's
``gpi_status``. Every wait has a deadline.
"""

from __future__ import annotations

import copy
import ast
import math
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import yaml

from gpi_ros.bag import read_bag
from gpi_ros.core.errors import GpiRosError
from gpi_ros.core.lqr import lqr
from gpi_ros.core.scenario import Scenario, parse_scenario
from gpi_ros.netns import Testbed
from gpi_ros.process import ManagedProcess, ProcessGroup
from gpi_ros.stack import Stack, build_stack

FLAG_FAILSAFE = 4   # PlantState.FLAG_FAILSAFE
FLAG_SWITCHED = 16  # PlantState.FLAG_SWITCHED
FAILSAFE = "failsafe"
#: Learners of the runs: the recommended robust GPI (config/recommended.yaml) and the off-policy
#: learner of config/paper.yaml (knows neither A nor B).
LEARNERS = {
    "gpi": {"type": "gpi", "mode": "robust", "T": 3.3, "n": 30, "delta1": 1.0e-10, "delta2": 0.1,
            "detect_consecutive": 2, "sweeps": 20, "cond_max": 1.0e8, "W0": [0, 0, 0, 0, 0, 0, 0, 0, 0, 4]},
    "offpolicy": {"type": "offpolicy", "T": 2.0, "n": 40, "delta2": 0.1, "initial_gain": [[0.0, 0.0, 0.0, 4.0]],
                  "probing": {"kind": "sines", "amplitude": 0.05, "duration": 4.0, "components": 8,
                              "f_min": 0.1, "f_max": 5.0, "seed": 1}},
    "lqr": {"type": "lqr"},
}
#: How long after its last sample a plant may take to exit, on top of the duration (start-up included).
EXIT_MARGIN_S = 60.0


class NetworkRunError(GpiRosError):
    """A run across hosts did not start, did not finish in time, or recorded nothing usable."""


def network_scenario(controllers: Sequence[str], rate_hz: float, duration: float) -> Scenario:
    """The paper's healthy plant (config/recommended.yaml: k3 = 30 N/m, Q = I, R = 1, x0 = [0.1, 0, 0, 0])
    with the given learners (:data:`LEARNERS`), no damage event."""
    unknown = [c for c in controllers if c not in LEARNERS]
    if unknown:
        raise ValueError(f"controllers: unknown {unknown}; known: {', '.join(LEARNERS)}")
    return parse_scenario({
        "name": "network", "description": "two-mass oscillator across emulated hosts", "duration": float(duration),
        "rate_hz": float(rate_hz),
        "plant": {"type": "mass_spring", "masses": [1.0, 1.0], "springs": [1.0, 1.0, 30.0], "actuated": [2]},
        "cost": {"Q": [1.0, 1.0, 1.0, 1.0], "R": 1.0}, "x0": [0.1, 0.0, 0.0, 0.0],
        "controllers": {name: LEARNERS[name] for name in controllers}})


def optimal_gain(scenario: Scenario) -> np.ndarray:
    """K* of the scenario's plant and cost (the LQR, eq. 4-5): what the learners must converge to."""
    A, B = scenario.plant.linearization()
    return lqr(A, B, scenario.Q, scenario.R).K


# ------------------------------------------------------------------------------------ runs
@dataclass
class Fault:
    """An action at ``at_s`` seconds after the run started; ``action(run)`` returns a label."""

    at_s: float
    action: Callable[["HostRun"], str]


@dataclass
class RunRecord:
    """What a run left behind: the bag, the plants' timing statistics and the fault log."""

    bag: Path | None
    start_wall: float
    faults: list[tuple[float, str]]                 #: (wall time, label) of every fault applied
    stats: dict[str, dict]                          #: plant namespace -> stats_file contents
    exit_codes: dict[str, int]
    log_dir: Path


class HostRun:
    """A stack placed on hosts (or on one host), recorded on the logger, with timed faults.

    ``placement`` is ``"hosts"`` (plant on structure, controllers on workstation, recorder on
    logger, a :class:`~gpi_ros.netns.Testbed`), ``"one_namespace"`` (everything in one namespace
    with the network profile: the profile's cost without the link) or ``"one_host"``
    (no namespace: loopback discovery and the loopback profile, as every other run of the project).
    ``composed`` runs the plants of a host in one process and its controllers in another.
    """

    def __init__(self, work: Path, stack: Stack, placement: str = "hosts", record: bool = True,
                 composed: bool = False, domain_id: int = 41, profile: Path | None = None,
                 discovery: str = "subnet") -> None:
        if placement not in ("hosts", "one_namespace", "one_host"):
            raise ValueError(f"placement: expected hosts, one_namespace or one_host, got {placement!r}")
        self.work = Path(work)
        self.work.mkdir(parents=True, exist_ok=True)
        self.stack = stack
        self.placement = placement
        self.record = record
        self.composed = composed
        self.log_dir = self.work / "logs"
        self.params = stack.write_params(self.work / "params.yaml")
        self.bag = self.work / "bag" if record else None
        self.testbed: Testbed | None = None
        self.groups: dict[str, ProcessGroup] = {}  # one_host: "nodes" and "recorder" (stopped last)
        if placement == "one_host":
            self.groups = {what: ProcessGroup(self.log_dir, domain_id=domain_id) for what in ("nodes", "recorder")}
        else:
            roles = ("structure", "workstation", "logger") if placement == "hosts" else ("structure", "spare")
            self.testbed = Testbed(roles, self.log_dir, domain_id=domain_id, profile=profile, discovery=discovery)
        self.processes: dict[str, ManagedProcess] = {}
        self.loss_counters: dict = {}

    def role(self, what: str) -> str:
        """Host of ``what`` (``plant``, ``controller``, ``recorder``, ``tool``) under this placement."""
        if self.placement != "hosts":
            return "structure"
        return {"plant": "structure", "controller": "workstation", "recorder": "logger", "tool": "logger"}[what]

    def start(self, what: str, name: str, command: Sequence[str]) -> ManagedProcess:
        """Start ``command`` as process ``name`` on the host of ``what``."""
        if self.testbed is not None:
            proc = self.testbed.start(self.role(what), name, command)
        else:
            proc = self.groups["recorder" if what == "recorder" else "nodes"].start(name, command)
        self.processes[name] = proc
        return proc

    def start_spec(self, spec, extra_params: Sequence[str] = (), name: str | None = None) -> ManagedProcess:
        """Start one node of the stack (its parameter file, then ``-p`` overrides) as process ``name``
        (default: the node's label)."""
        from gpi_ros.process import node_command

        what = "plant" if spec.executable == "plant_sim" else "controller"
        params = [a for p in extra_params for a in ("-p", p)]
        return self.start(what, name or spec.label, node_command(spec.executable, spec.ros_args(self.params) + params))

    def run(self, faults: Sequence[Fault] = (), plant_params: Sequence[str] = (),
            controller_params: Sequence[str] = (), start_timeout: float = 90.0) -> RunRecord:
        """Start everything, apply ``faults`` at their times, wait for the plants to finish; stop all."""
        duration = self.stack.scenario.duration
        stats_files = {ns: self.work / f"stats{ns.replace('/', '_')}.json" for ns in self.stack.plants}
        for path in stats_files.values():
            path.unlink(missing_ok=True)
        applied: list[tuple[float, str]] = []
        codes: dict[str, int] = {}
        extra_subscribers = 1 if self.record else 0
        try:
            if self.record:
                topics = [f"{ns}/{leaf}" for ns in self.stack.plants for leaf in ("command", "plant_params", "gpi_status")]
                gates = [a for ns in self.stack.plants for a in ("--gate", f"{ns}/state")]
                from gpi_ros.process import node_command

                self.start("recorder", "recorder", node_command("recorder", args=[*topics, *gates, "--drain", "3.0",
                                                                                  "-o", str(self.bag)]))
            plants = self._start_nodes(stats_files, extra_subscribers, plant_params, controller_params)
            start_wall = self._wait_started(plants, start_timeout)
            for fault in sorted(faults, key=lambda f: f.at_s):
                self._sleep_until(start_wall + fault.at_s, plants)
                label = fault.action(self)
                applied.append((time.time(), label))
            deadline = start_wall + duration + EXIT_MARGIN_S
            while any(p.running() for p in plants):
                self._check_alive()
                if time.time() > deadline:
                    raise NetworkRunError(f"plants did not finish within {duration + EXIT_MARGIN_S:g} s of the "
                                          f"start\n{self.logs()[-4000:]}")
                time.sleep(0.1)
        finally:
            codes = self.stop()
        stats = {}
        for ns, path in stats_files.items():
            if not path.exists():
                raise NetworkRunError(f"{ns}: the plant wrote no statistics ({path})\n{self.logs()[-4000:]}")
            stats[ns] = yaml.safe_load(path.read_text())
        if self.record and not (self.bag / "metadata.yaml").exists():
            raise NetworkRunError(f"the recorder did not finalize {self.bag}\n{self.logs()[-4000:]}")
        return RunRecord(self.bag, start_wall, applied, stats, codes, self.log_dir)

    def _start_nodes(self, stats_files: dict[str, Path], extra_subscribers: int, plant_params: Sequence[str],
                     controller_params: Sequence[str]) -> list[ManagedProcess]:
        controllers = [s for s in self.stack.nodes if s.executable != "plant_sim"]
        plant_specs = [s for s in self.stack.nodes if s.executable == "plant_sim"]

        def plant_extra(spec) -> list[str]:
            return [f"stats_file:={stats_files[spec.namespace]}",
                    f"min_subscribers:={spec.parameters['min_subscribers'] + extra_subscribers}", *plant_params]

        if not self.composed:
            for spec in controllers:
                self.start_spec(spec, controller_params)
            return [self.start_spec(spec, plant_extra(spec)) for spec in plant_specs]
        for what, specs in (("controller", controllers), ("plant", plant_specs)):
            extra = (lambda s: list(controller_params)) if what == "controller" else plant_extra
            manifest = self.work / f"{what}s.yaml"
            manifest.write_text(yaml.safe_dump({"nodes": [
                {"executable": s.executable,
                 "ros_args": s.ros_args(self.params) + [a for p in extra(s) for a in ("-p", p)]} for s in specs]}))
            proc = self.start(what, f"{what}s", [sys.executable, "-m", "gpi_ros.compose", str(manifest)])
        return [proc]

    def _wait_started(self, plants: list[ManagedProcess], timeout: float) -> float:
        """Wall time at which every plant logged ``run started`` (polled every 10 ms)."""
        deadline = time.monotonic() + timeout
        expected = len(self.stack.plants)
        while True:
            started = sum(p.log().count("run started") for p in plants)
            if started >= expected:
                return time.time()
            self._check_alive()
            if time.monotonic() > deadline:
                raise NetworkRunError(f"the plants did not start within {timeout:g} s (discovery across the "
                                      f"hosts?)\n{self.logs()[-6000:]}")
            time.sleep(0.01)

    def _sleep_until(self, wall: float, plants: list[ManagedProcess]) -> None:
        while time.time() < wall:
            self._check_alive()
            time.sleep(min(0.01, max(0.0, wall - time.time())))

    def _check_alive(self) -> None:
        for proc in self.processes.values():
            code = proc.popen.poll()
            if code not in (None, 0) and not getattr(proc, "killed_on_purpose", False):
                raise NetworkRunError(f"{proc.name} exited with code {code}:\n{proc.log()[-4000:]}")

    def stop(self) -> dict[str, int]:
        """Stop every process (recorder last, so it keeps what the others sent) and the testbed."""
        codes: dict[str, int] = {}
        if self.testbed is not None:
            try:
                self.loss_counters = {role: self.testbed.loss_counters(role) for role in self.testbed.lossy()}
            except GpiRosError as exc:
                self.loss_counters = {"error": str(exc)}
            groups = self.testbed.groups
            for role in [r for r in groups if r != self.role("recorder")] + \
                        [r for r in groups if r == self.role("recorder")]:
                codes.update(groups[role].stop(grace=5.0))
            self.testbed.close()
        else:
            for what in ("nodes", "recorder"):
                codes.update(self.groups[what].stop(grace=5.0))
        return codes

    def logs(self) -> str:
        """Every process's log."""
        if self.testbed is not None:
            return self.testbed.logs()
        return "\n".join(group.logs() for group in self.groups.values())


# ------------------------------------------------------------------------------- bag readers
@dataclass
class States:
    """The state stream of one plant as recorded."""

    seq: np.ndarray
    t: np.ndarray          #: simulation time
    published: np.ndarray  #: plant's wall clock at publication (s)
    flags: np.ndarray
    controller: np.ndarray
    on_time: np.ndarray
    x: np.ndarray
    u: np.ndarray

    def wall_of(self, t: float) -> float:
        """Publication time of the first sample at or after simulation time ``t``."""
        i = min(int(np.searchsorted(self.t, t - 1e-9)), len(self.t) - 1)
        return float(self.published[i])


def read_states(bag: Path, ns: str) -> States:
    """Every ``NS/state`` sample of ``bag``, in seq order, duplicates dropped."""
    msgs = {m.msg.seq: m.msg for m in read_bag(bag, [f"{ns}/state"])}
    if not msgs:
        raise NetworkRunError(f"{bag}: no {ns}/state recorded")
    ordered = [msgs[k] for k in sorted(msgs)]
    sec = lambda s: s.sec + 1e-9 * s.nanosec  # noqa: E731
    return States(seq=np.array([m.seq for m in ordered], np.int64), t=np.array([sec(m.header.stamp) for m in ordered]),
                  published=np.array([sec(m.publish_stamp) for m in ordered]),
                  flags=np.array([m.flags for m in ordered], np.int64),
                  controller=np.array([m.controller for m in ordered], object),
                  on_time=np.array([m.command_on_time for m in ordered], bool),
                  x=np.array([list(m.x) for m in ordered]), u=np.array([list(m.u_applied) for m in ordered]))


def read_statuses(bag: Path, ns: str) -> list:
    """Every ``NS/gpi_status`` message (GpiStatus), in recording order."""
    return [m.msg for m in read_bag(bag, [f"{ns}/gpi_status"])]


RECEPTION_LINE = re.compile(r"\]: (?P<name>\S+): learned from (?P<received>\d+) state samples"
                            r"(?: \(seq (?P<first>\d+)-(?P<last>\d+)\); never received (?P<gaps>\d+) seq range\(s\)"
                            r"(?:: (?P<ranges>\[.*\]))?)?")


@dataclass
class Reception:
    """What a controller's learner received, from the line it logs at shutdown
    (``GpiControllerNode.reception``): it answers only the newest of samples that queued up, so
    the recorded commands do not tell which samples reached the learner."""

    received: int
    first_seq: int
    last_seq: int
    gaps: int                            #: seq ranges between its first and last sample it never got
    ranges: list[tuple[int, int]]        #: the first 8 of them


def read_reception(log_dir: Path, name: str) -> Reception:
    """The reception line of controller ``name`` in the logs of ``log_dir``; raises
    :class:`NetworkRunError` if no log has it (the controller did not shut down cleanly)."""
    for path in sorted(Path(log_dir).rglob("*.log")):
        for match in RECEPTION_LINE.finditer(path.read_text(errors="replace")):
            if match["name"] != name:
                continue
            if match["first"] is None:
                return Reception(0, -1, -1, 0, [])
            ranges = [tuple(r) for r in ast.literal_eval(match["ranges"])] if match["ranges"] else []
            return Reception(int(match["received"]), int(match["first"]), int(match["last"]), int(match["gaps"]), ranges)
    raise NetworkRunError(f"no reception line of controller {name!r} in the logs of {log_dir}")


# --------------------------------------------------------------------------- the one loop
@dataclass
class LoopFigures:
    """Missed periods and latency of one plant/controller pair."""

    placement: str
    rate_hz: float
    samples: int
    missed: int
    latency_ms: tuple[float, float]   #: on-time commands: state publication -> command at the plant, p50/p99
    answer_ms: tuple[float, float]    #: every answer of the selected controller, late ones included, p50/p99
    achieved_rate_hz: float

    @property
    def missed_share(self) -> float:
        """Missed periods / periods."""
        return self.missed / max(1, self.samples - 1)


def measure_loop(work: Path, placement: str, rate_hz: float = 1000.0, duration: float = 10.0,
                 controller: str = "gpi", domain_id: int = 41, discovery: str = "subnet") -> LoopFigures:
    """Plant and ``controller`` (realtime, ``rate_hz``) for ``duration`` s under ``placement``
    (:class:`HostRun`; ``discovery`` of :class:`~gpi_ros.netns.Testbed`); figures from the
    plant's own statistics (nothing recorded)."""
    stack = build_stack(network_scenario([controller], rate_hz, duration), clock_mode="realtime")
    run = HostRun(work, stack, placement, record=False, domain_id=domain_id, discovery=discovery)
    record = run.run()
    s = record.stats[stack.plants[0]]
    lat, ans = s["latency_us"], s["answer_latency_us"]
    return LoopFigures(placement, rate_hz, int(s["samples"]), int(s["missed_periods"]),
                       (1e-3 * lat["p50"], 1e-3 * lat["p99"]), (1e-3 * ans["p50"], 1e-3 * ans["p99"]),
                       float(s["achieved_rate_hz"]))


# ----------------------------------------------------------------------------- partitions
@dataclass
class GapResult:
    """One partition of the workstation's link."""

    planned_s: float
    down_wall: float
    up_wall: float
    failsafe_after_s: float | None      #: link down -> first fail-safe sample (plant clock); 0 if already on it
    on_failsafe_at_cut: bool            #: the plant was already on the fail-safe (a machine stall) at the cut
    drives_again_after_s: float | None  #: link up (latch: the switch) -> first sample the controller drives again
    learner_events: list[tuple[float, str, str]]  #: (t, kind, reason) from the gap to 3 s after it
    held_until_switch: bool | None = None  #: latch: no sample driven between the link's return and the switch


@dataclass
class PartitionResult:
    """A run with several partitions of the workstation's link."""

    gaps: list[GapResult]
    failsafe_timeout: float
    latch: bool
    samples: int
    missing_states: int                  #: state samples the recorder lost (reliable: must be 0)
    not_received: Reception              #: what the learner received (its seq gaps: must be none)
    spurious_failsafe: int               #: fail-safe samples outside the partitions (machine stalls)
    restarts: list[tuple[float, str]]    #: learner restarts (change detections) in the whole run
    missed: int
    bag: Path


def measure_partitions(work: Path, gaps: Sequence[float] = (0.1, 1.0, 10.0), rate_hz: float = 1000.0,
                       failsafe_timeout: float = 0.05, latch: bool = False, settle: float = 6.0,
                       first_at: float = 8.0, domain_id: int = 41) -> PartitionResult:
    """Take the workstation's link down for each of ``gaps`` seconds, ``settle`` s apart.

    Runs the recommended GPI on the workstation, the plant (``failsafe.timeout``,
    ``failsafe.latch``) on the structure, the recorder on the logger. With ``latch``, a
    ``gpi-ros switch gpi`` is sent from the logger ``settle / 2`` s after each gap.
    """
    duration = first_at + sum(gaps) + settle * len(gaps)
    stack = build_stack(network_scenario(["gpi"], rate_hz, duration), clock_mode="realtime")
    ns = stack.plants[0]
    run = HostRun(work, stack, "hosts", domain_id=domain_id)
    faults: list[Fault] = []
    at = first_at
    for gap in gaps:
        faults.append(Fault(at, lambda r, g=gap: (r.testbed.partition("workstation"), f"down {g:g}")[1]))
        faults.append(Fault(at + gap, lambda r, g=gap: (r.testbed.heal("workstation"), f"up {g:g}")[1]))
        if latch:
            faults.append(Fault(at + gap + settle / 2, lambda r: _switch(r, ns, "gpi")))
        at += gap + settle
    record = run.run(faults, plant_params=[f"failsafe.timeout:={failsafe_timeout}",
                                           f"failsafe.latch:={str(latch).lower()}"])
    states = read_states(record.bag, ns)
    statuses = read_statuses(record.bag, ns)
    events = [(s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec, s.event, s.reason) for s in statuses
              if s.event != "status"]
    downs = [w for w, label in record.faults if label.startswith("down")]
    ups = [w for w, label in record.faults if label.startswith("up")]
    failsafe = (states.flags & FLAG_FAILSAFE) != 0
    driven = (states.controller == "gpi") & ~failsafe
    results, inside = [], np.zeros(len(states.seq), bool)
    t_of_wall = lambda w: float(np.interp(w, states.published, states.t))  # noqa: E731
    for gap, down, up in zip(gaps, downs, ups):
        after_down = np.flatnonzero(failsafe & (states.published >= down))
        at_cut = int(np.searchsorted(states.published, down))
        already = bool(at_cut > 0 and failsafe[at_cut - 1])
        entered = 0.0 if already else float(states.published[after_down[0]] - down) if after_down.size else None
        back = np.flatnonzero(driven & (states.published >= up))
        again = float(states.published[back[0]] - up) if back.size else None
        held = None
        if latch:  # from the switch: the first sample with FLAG_SWITCHED after the link returned
            switched = np.flatnonzero(((states.flags & FLAG_SWITCHED) != 0) & (states.published >= up))
            held = bool(switched.size and not (back.size and back[0] < switched[0]))
            again = float(states.published[back[0]] - states.published[switched[0]]) \
                if switched.size and back.size and back[0] >= switched[0] else None
        end = states.published[back[0]] if back.size else math.inf
        inside |= (states.published >= down) & (states.published <= end)
        t0, t1 = t_of_wall(down), t_of_wall(up) + 3.0
        results.append(GapResult(gap, down, up, entered, already, again,
                                 [e for e in events if t0 <= e[0] <= t1], held))
    return PartitionResult(results, failsafe_timeout, latch, len(states.seq),
                           int(states.seq[-1] - states.seq[0] + 1 - len(states.seq)),
                           read_reception(record.log_dir, "gpi"),
                           int(np.count_nonzero(failsafe & ~inside)),
                           [(t, r) for t, kind, r in events if kind == "restart"],
                           int(record.stats[ns]["missed_periods"]), record.bag)


def _switch(run: HostRun, ns: str, name: str) -> str:
    """``gpi-ros switch NAME --ns NS`` from the tool host; waits for it (20 s)."""
    gpi_ros = Path(sys.prefix) / "bin" / "gpi-ros"
    proc = run.start("tool", f"switch_{time.monotonic_ns()}", [str(gpi_ros), "switch", name, "--ns", ns])
    proc.popen.wait(timeout=20.0)
    return f"switch {name} (exit {proc.popen.returncode})"


# ---------------------------------------------------------------------------- packet loss
@dataclass
class LossResult:
    """One learner's run with a share of the workstation's packets dropped."""

    learner: str
    percent: float
    samples: int
    missed: int
    failsafe_share: float
    gain_error: float | None            #: ||K - K*|| / ||K*|| of the learner's last gain
    updates: int
    restarts: int
    stable: bool                        #: the state decayed (|x| at the end below |x0|)
    latency_ms: tuple[float, float]
    answer_ms: tuple[float, float]
    dropped_packets: dict[str, int]
    missing_states: int
    not_received: Reception | None      #: what the learner received (its seq gaps: 0 = complete); None for lqr
    start_answer_s: float | None = None  #: how long sample 0 waited for its answer before the plant's clock started


def measure_loss(work: Path, percent: float, learner: str = "gpi", rate_hz: float = 1000.0, duration: float = 15.0,
                 failsafe_timeout: float = 0.25, domain_id: int = 41, profile: Path | None = None) -> LossResult:
    """Run ``learner`` across the hosts with ``percent`` % of the workstation's packets dropped
    (each direction) from the start; the learner's convergence to K* and the share of periods
    on the fail-safe."""
    scenario = network_scenario([learner], rate_hz, duration)
    stack = build_stack(scenario, clock_mode="realtime")
    ns = stack.plants[0]
    run = HostRun(work, stack, "hosts", domain_id=domain_id, profile=profile)
    run.testbed.set_loss("workstation", percent)
    record = run.run(plant_params=[f"failsafe.timeout:={failsafe_timeout}"])
    dropped = run.loss_counters.get("workstation", {})
    states = read_states(record.bag, ns)
    statuses = [s for s in read_statuses(record.bag, ns) if s.gain_rows * s.gain_cols]
    K_star = optimal_gain(scenario)
    error = None
    if statuses:
        K = np.asarray(statuses[-1].gain, float).reshape(statuses[-1].gain_rows, statuses[-1].gain_cols)
        error = float(np.linalg.norm(K - K_star) / np.linalg.norm(K_star))
    s = record.stats[ns]
    lat, ans = s["latency_us"], s["answer_latency_us"]
    failsafe = (states.flags & FLAG_FAILSAFE) != 0
    window = max(1, int(2 * rate_hz))  # stable: |x| of the last 2 s no larger than of the first 2 s
    stable = bool(np.all(np.isfinite(states.x)) and np.max(np.abs(states.x[-window:])) <= np.max(np.abs(states.x[:window])))
    return LossResult(learner, percent, len(states.seq), int(s["missed_periods"]),
                      float(np.count_nonzero(failsafe)) / len(states.seq), error,
                      sum(st.event == "update" for st in statuses), sum(st.event == "restart" for st in statuses),
                      stable,
                      (1e-3 * lat["p50"], 1e-3 * lat["p99"]), (1e-3 * ans["p50"], 1e-3 * ans["p99"]), dropped,
                      int(states.seq[-1] - states.seq[0] + 1 - len(states.seq)),
                      None if learner == "lqr" else read_reception(record.log_dir, learner), s.get("start_answer_s"))


# ------------------------------------------------------------------------ workstation crash
@dataclass
class CrashResult:
    """The controller process on the workstation killed (SIGKILL) and restarted with ``resume``."""

    failsafe_after_s: float | None       #: kill -> first fail-safe sample (plant clock)
    failsafe_timeout: float
    restarted_after_s: float             #: kill -> restart command issued
    node_up_after_s: float | None        #: restart issued -> the restarted node built (its log line: Python, rclpy)
    drives_again_after_s: float | None   #: restart issued -> first sample driven by the controller again
    saved_gain: list[float]
    resumed_gain: list[float] | None     #: gain of the restarted controller's first gpi_status
    resumed_iteration: int | None


def measure_crash(work: Path, rate_hz: float = 1000.0, failsafe_timeout: float = 0.05, kill_at: float = 8.0,
                  restart_after: float = 1.0, duration: float = 25.0, domain_id: int = 41) -> CrashResult:
    """Kill the GPI controller on the workstation once it has saved weights, restart it with
    ``resume:=true``; fail-safe time, time until it drives again, and the weights it resumed from."""
    stack = build_stack(network_scenario(["gpi"], rate_hz, duration), clock_mode="realtime")
    ns = stack.plants[0]
    spec = next(s for s in stack.nodes if s.executable == "gpi_controller")
    weights = work / "weights.json"
    weights.unlink(missing_ok=True)
    spec.parameters["weights_file"] = str(weights)
    run = HostRun(work, stack, "hosts", domain_id=domain_id)
    marks: dict[str, float] = {}
    saved: dict[str, list[float]] = {}

    def kill(r: HostRun) -> str:
        if not weights.exists():
            raise NetworkRunError(f"no weights saved by {kill_at:g} s: nothing to resume from")
        proc = r.processes[spec.label]
        proc.killed_on_purpose = True
        marks["kill"] = time.time()
        os.kill(proc.pid, signal.SIGKILL)
        proc.popen.wait(timeout=5.0)
        import json

        saved["gain"] = [float(v) for v in np.ravel(json.loads(weights.read_text())["gain"])]  # its last save
        return "kill"

    def restart(r: HostRun) -> str:
        marks["restart"] = time.time()
        r.start_spec(spec, ["resume:=true"], name=f"{spec.label}_restarted")
        return "restart"

    record = run.run([Fault(kill_at, kill), Fault(kill_at + restart_after, restart)],
                     plant_params=[f"failsafe.timeout:={failsafe_timeout}"])
    states = read_states(record.bag, ns)
    failsafe = (states.flags & FLAG_FAILSAFE) != 0
    after = np.flatnonzero(failsafe & (states.published >= marks["kill"]))
    back = np.flatnonzero((states.controller == "gpi") & ~failsafe & (states.published >= marks["restart"]))
    t_restart = float(np.interp(marks["restart"], states.published, states.t))
    later = [s for s in read_statuses(record.bag, ns) if s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec
             >= t_restart]
    up = re.search(r"\[INFO\] \[(\d+\.\d+)\] \[[^]]*\]: gpi_controller ",
                   run.processes[f"{spec.label}_restarted"].log())
    return CrashResult(float(states.published[after[0]] - marks["kill"]) if after.size else None, failsafe_timeout,
                       marks["restart"] - marks["kill"], float(up.group(1)) - marks["restart"] if up else None,
                       float(states.published[back[0]] - marks["restart"]) if back.size else None,
                       saved["gain"], [float(v) for v in later[0].gain] if later else None,
                       int(later[0].iteration) if later else None)


# ---------------------------------------------------------------------------- many plants
@dataclass
class ManyResult:
    """N plants with N learners (composed: one process per host and kind)."""

    placement: str
    plants: int
    rate_hz: float
    periods: int
    missed: int

    @property
    def missed_share(self) -> float:
        """Missed periods / periods, over every plant."""
        return self.missed / max(1, self.periods)


def measure_many(work: Path, plants: int, placement: str = "hosts", rate_hz: float = 100.0, duration: float = 10.0,
                 domain_id: int = 41) -> ManyResult:
    """``plants`` plants (``/p0`` ...) each with its own GPI learner, realtime at ``rate_hz``."""
    scenario = network_scenario(["gpi"], rate_hz, duration)
    one = build_stack(scenario, clock_mode="realtime")
    nodes = []
    for i in range(plants):
        for spec in one.nodes:
            nodes.append(type(spec)(spec.executable, f"/p{i}", spec.node_name, copy.deepcopy(spec.parameters),
                                    list(spec.remaps)))
    stack = Stack(scenario, "side_by_side", "realtime", nodes, [f"/p{i}" for i in range(plants)],
                  {f"gpi{i}": f"/p{i}" for i in range(plants)})
    run = HostRun(work, stack, placement, record=False, composed=True, domain_id=domain_id)
    record = run.run()
    periods = sum(int(s["samples"]) - 1 for s in record.stats.values())
    missed = sum(int(s["missed_periods"]) for s in record.stats.values())
    return ManyResult(placement, plants, rate_hz, periods, missed)


def run_command(command: Sequence[str], timeout: float = 600.0) -> subprocess.CompletedProcess:
    """Run a command (e.g. ``gpi-ros analyze``) with a deadline; output captured."""
    return subprocess.run(list(command), capture_output=True, text=True, timeout=timeout)
