"""Real time through DDS: the ROS 2 stack at 100-1000 Hz, its options, and how many loops fit.

Run from the repository root::

    .venv/bin/python bench/realtime.py [--duration S] [--quick | --goals] [--json FILE] [--keep DIR] [--budget S]

and read the markdown tables it prints (``docs/benchmarks.md``, "Real time through DDS",
explains each column). Every run is the real stack started by :func:`gpi_ros.launcher.launch`:
``plant_sim`` in realtime mode (its fixed-rate loop) and a ``gpi_controller`` with the
``gpi`` entry of ``config/paper.yaml`` (scenario events removed), one pair per namespace.

1. ``rates``: the default configuration (separate processes, EventsExecutor, reliable with
   the nodes' default depth, the plant's default ``wake_margin``) at 100, 200, 500 and 1000 Hz.
2. ``options`` at 1000 Hz, one option changed at a time from the default: composed (all
   nodes in one process, one executor), SingleThreadedExecutor, best effort depth 1,
   ``wake_margin`` 0 (the loop thread sleeps to the tick instead of polling its last 0.3 ms),
   controllers' ``qos.state_depth`` 1, ``SCHED_FIFO`` 50 (``GPI_ROS_SCHED_FIFO``); each in 2
   interleaved rounds (:func:`better` ranks them). The options that beat the default are then
   run combined, and the best measured configuration runs the 1000 Hz goal for 60 s; the 200 Hz
   goal runs 60 s with separate processes. When the best configuration is not one process per
   node, the 1000 Hz goal also runs with separate processes (the goal names no layout, and the
   two differ: a composed process runs the learner's decisions on the plant's GIL).
   ``--goals`` runs only these (the recommended configuration taken as composed) and the scale
   table. Options whose
   controllers keep one state sample (depth 1) are timing only: they never join the
   combination nor become the recommendation (:attr:`Setting.learner_sees_every_sample`).
3. ``scale``: N = 1, 2, 4, 8, 16 pairs at 100 Hz (recommended configuration, all plants started
   together by a start gate) until more than 0.1 % of the periods are missed (if N = 1
   already misses more: until the share clearly grows, see :func:`scale_broken`), the CPUs
   saturate or the time budget is used up.

Before every run, a raw two-process ping-pong (``bench/pingpong.py`` with the run's executor
and QoS: 2000 round trips back to back, then one per control period with both sides idle in
between) gives the DDS floor of that moment, and ``bench/cfloor.c`` (compiled with gcc at bench
time, :mod:`cfloor`) the machine's C floor at the run's rate (a busy poll and a loop sleeping to
each tick, 2 s each); a 5 s Python busy loop before and after everything gives the machine's
stall floor (scheduling gaps any loop here sees, see :func:`stall_floor`).

Per run: achieved rate, period jitter ``|actual - nominal|`` (p50/p99/max), missed periods
(the plant's count of periods whose command had not arrived when the step was due, plus
periods the plant loop skipped after falling more than 10 periods behind), state→command
latency (plant publish → command received at the plant, on-time commands) p50/p99/max and
as a multiple of the floor's median RTT, the same latency over every answer of the selected
controller (late ones included: the first command answering each sample, whenever it came), CPU per process (% of one core, psutil, over the
stepping window), and in the same window the CPU of every other process on the machine and
the kernel's CPU pressure (PSI), so that a row measured under someone else's load shows it.

Processes: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` always; ``ROS_DOMAIN_ID`` from the
environment (else 100 + PID % 100, as the Makefile does). Every run has the launcher's
deadline; only processes this script started are stopped, by PID. Nothing here is a test:
the exit code is 0 whatever the numbers are (1 if no run succeeded).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

import psutil  # noqa: E402
import yaml  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cfloor  # noqa: E402
import pingpong  # noqa: E402

from machine import cpu_model  # noqa: E402  (bench/machine.py)
from gpi_ros.core.scenario import parse_scenario  # noqa: E402
from gpi_ros.launcher import LaunchError, launch  # noqa: E402
from gpi_ros.nodes.common import STREAM_QOS  # noqa: E402
from gpi_ros.nodes.sched import SCHED_FIFO_ENV  # noqa: E402
from gpi_ros.stack import Stack, build_stack  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "config" / "paper.yaml"
CONTROLLER = "gpi"
RATES = (100.0, 200.0, 500.0, 1000.0)
SCALE_N = (1, 2, 4, 8, 16, 24, 32)
SCALE_RATE = 100.0
MISSED_LIMIT = 0.1          # % of periods: the scale criterion and the 1 kHz goal
SATURATED = 0.95            # share of all cores used by the stack that stops the scale test
PINGPONG_ROUNDS = 2000
PACED_ROUNDS = 1000         # paced ping-pong (one round per control period), at most this many
PACED_SECONDS = 3.0         # ... or this long
STALL_SECONDS = 5.0
CFLOOR_SECONDS = 2.0        # s of each C floor (busy poll, then sleeping ticks) before every run
SETTLE = 5.0                # s of rest before the final stall floor
GOAL_SECONDS = 60.0
CPU_SKIP = 0.5              # s of the stepping window left out of the CPU average (start-up)
DEFAULT_DEPTH = STREAM_QOS.depth  # the nodes' default qos.depth
PROCESS_WORDS = {"per_node": "separate", "per_plant": "composed per plant", "one": "composed"}
STACK_KINDS = ("plant", "controller", "composed")  # the stack's processes (not the start gate)


@dataclass(frozen=True)
class Setting:
    """One configuration of the stack as a user picks it (launcher flags and node parameters)."""

    label: str
    rate_hz: float = 1000.0
    duration: float = 10.0
    pairs: int = 1
    processes: str = "per_node"      # gpi_ros.launcher.PROCESS_LAYOUTS: per_node, per_plant, one
    executor: str = "events"
    reliability: str = "reliable"
    depth: int | None = None          # None: the nodes' default
    wake_margin: float | None = None  # None: the plant's default
    state_depth: int | None = None    # None: the controllers' default (qos.state_depth)
    gated: bool = False               # all plants start together (start gate, see run_setting)
    fifo: int | None = None           # SCHED_FIFO priority of the node processes (GPI_ROS_SCHED_FIFO)

    def options_text(self) -> str:
        """The options in words, e.g. ``separate, events, reliable/1000, wake default``."""
        wake = "default" if self.wake_margin is None else f"{self.wake_margin * 1e3:g} ms"
        state = "" if self.state_depth is None else f", state depth {self.state_depth}"
        fifo = "" if self.fifo is None else f", SCHED_FIFO {self.fifo}"
        return (f"{PROCESS_WORDS[self.processes]}, {self.executor}, "
                f"{self.reliability}/{self.depth or DEFAULT_DEPTH}{state}, wake {wake}{fifo}")

    @property
    def learner_sees_every_sample(self) -> bool:
        """False when the controllers' state subscription keeps one sample (``depth`` or
        ``state_depth`` 1): after a stall they skip samples, and the learner integrates over the
        gap with the last input held. Such options are measured for their timing but are never
        the recommended configuration (the learner would learn from wrong data)."""
        depth = self.state_depth or self.depth  # state_depth (when set) is the state subscription's
        return depth is None or depth > 1

    def key(self) -> tuple:
        """The options only (not the label, rate or duration)."""
        return (self.processes, self.executor, self.reliability, self.depth, self.wake_margin, self.state_depth,
                self.fifo)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the three tables (and the goal runs), print them, optionally write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=None,
                        help="seconds of each short run (default 10; --quick: 4); the goal run is 60 s")
    parser.add_argument("--quick", action="store_true",
                        help="~2 min subset: 200 and 1000 Hz, one round of options, no combined/goal run, N = 1, 4")
    parser.add_argument("--goals", action="store_true",
                        help="only the goal runs (1 kHz composed and separate, 200 Hz separate, 60 s or --duration) and the "
                             "scale table, with the floors; no rates or options tables")
    parser.add_argument("--sched-fifo", type=int, default=None, metavar="PRIO",
                        help="with --goals: every run's node processes under SCHED_FIFO at PRIO (GPI_ROS_SCHED_FIFO)")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write every run as JSON")
    parser.add_argument("--keep", type=Path, default=None, metavar="DIR",
                        help="keep the run directories (logs, params, stats) under DIR")
    parser.add_argument("--budget", type=float, default=None,
                        help="seconds after which the scale test stops growing (default 660; --quick: 150)")
    parser.add_argument("--gate", nargs="+", metavar="NS", help=argparse.SUPPRESS)  # internal: start gate
    parser.add_argument("--gate-reliability", default="reliable", help=argparse.SUPPRESS)
    parser.add_argument("--gate-depth", type=int, default=DEFAULT_DEPTH, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.gate:
        return start_gate(args.gate, args.gate_reliability, args.gate_depth)
    duration = (10.0 if args.goals else args.duration or (4.0 if args.quick else 10.0))
    budget = args.budget or (150.0 if args.quick else 660.0)
    if duration <= 0:
        parser.error("--duration must be positive")
    started = time.monotonic()
    workdir = Path(tempfile.mkdtemp(prefix="gpi_realtime_")) if args.keep is None else args.keep
    workdir.mkdir(parents=True, exist_ok=True)
    machine = machine_facts()
    machine["goals_only"] = bool(args.goals)
    _log(f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; "
         f"runs of {duration:g} s in {workdir}")
    runs: list[dict] = []
    try:
        _log(f"stall floor: {STALL_SECONDS:g} s busy loop")
        stalls = [stall_floor(STALL_SECONDS)]
        base = Setting("default", duration=duration)

        rates = () if args.goals else (200.0, 1000.0) if args.quick else RATES
        for rate in rates:
            runs.append(_run(replace(base, label=f"{rate:g} Hz", rate_hz=rate), "rates", workdir))

        variants = [replace(base, label="composed", processes="one"),
                    replace(base, label="composed per plant", processes="per_plant"),
                    replace(base, label="single executor", executor="single"),
                    replace(base, label="best effort, depth 1", reliability="best_effort", depth=1),
                    replace(base, label="wake_margin 0", wake_margin=0.0),
                    replace(base, label="state depth 1", state_depth=1),
                    replace(base, label="SCHED_FIFO 50", fifo=50)]
        rounds = 0 if args.goals else 1 if args.quick else 2
        compared = variants if args.quick else [base] + variants
        for r in range(rounds):
            for setting in compared:
                runs.append(_run(setting, "options", workdir, round_=r + 1))
        if args.quick:  # the 1 kHz row of the rates table is the default's comparison run
            runs += [dict(row, table="options", label="default", round=None) for row in runs
                     if row["table"] == "rates" and row["rate_hz"] == 1000.0]
        combined = combine(base, variants, [row for row in runs if row["table"] == "options"])
        if not args.quick and not args.goals and combined.key() not in {s.key() for s in [base] + variants}:
            for r in range(rounds):
                runs.append(_run(combined, "options", workdir, round_=r + 1))
        if args.goals:  # the configuration gpi-ros launch uses (and, with --sched-fifo, make demo)
            base = replace(base, fifo=args.sched_fifo)
            best = {"label": "composed", "setting": asdict(replace(base, label="composed", processes="one"))}
        else:
            best = best_setting([row for row in runs if row["table"] == "options"])
        recommended = replace(Setting(**best["setting"]), label="recommended")
        if not args.quick:
            goal_s = args.duration or GOAL_SECONDS if args.goals else GOAL_SECONDS
            runs.append(_run(replace(recommended, duration=goal_s), "goal", workdir))
            if recommended.processes != "per_node":  # goal 1 names no layout: the one-process-per-node one too
                runs.append(_run(replace(recommended, label="separate", processes="per_node", duration=goal_s),
                                 "goal", workdir))
            # the 200 Hz goal is for separate processes (the default)
            runs.append(_run(replace(base, label="separate", rate_hz=200.0, duration=goal_s), "goal", workdir))

        scale_n = (1, 4) if args.quick else SCALE_N
        scale_stop = f"N = {scale_n[-1]} is the last N tried"
        # normal scheduling: N loops and 2N nodes' threads at one SCHED_FIFO priority do not share the
        # two cores (a thread at a priority runs until it blocks); --sched-fifo adds a comparison row
        scale_setting = replace(recommended, fifo=None, rate_hz=SCALE_RATE, gated=True, duration=duration)
        for n in scale_n:
            row = _run(replace(scale_setting, label=f"N = {n}", pairs=n), "scale", workdir)
            runs.append(row)
            if not row["ok"]:
                scale_stop = f"the run with N = {n} failed"
            elif row["cpu_total"] >= SATURATED * (psutil.cpu_count() or 1):
                scale_stop = f"the stack saturated the CPUs at N = {n} ({100 * row['cpu_total']:.0f} % of one core)"
            elif scale_broken([r for r in runs if r["table"] == "scale"]):
                scale_stop = f"N = {n} missed {row['missed_pct']:.2f} % of the periods"
            elif n != scale_n[-1] and time.monotonic() - started + 1.6 * row["elapsed_s"] > budget:
                scale_stop = f"the time budget of {budget:g} s would be exceeded by the next N"
            else:
                continue
            _log(f"scale test stops: {scale_stop}")
            break
        held_n = [r["pairs"] for r in runs if r["table"] == "scale" and r["ok"] and r["missed_pct"] <= MISSED_LIMIT]
        if args.sched_fifo and held_n:  # the same N under SCHED_FIFO, same hour
            runs.append(_run(replace(scale_setting, label=f"N = {held_n[-1]}, SCHED_FIFO {args.sched_fifo}",
                                     pairs=held_n[-1], fifo=args.sched_fifo), "scale_fifo", workdir))
        if not args.quick:
            time.sleep(SETTLE)  # let the last run's processes and their load average go
            _log(f"stall floor again: {STALL_SECONDS:g} s busy loop")
            stalls.append(stall_floor(STALL_SECONDS))
    finally:
        if args.keep is None:
            shutil.rmtree(workdir, ignore_errors=True)
    machine["loadavg_end"] = _loadavg()
    machine["elapsed_s"] = time.monotonic() - started
    print(report(machine, stalls, runs, best, args.quick, duration, scale_stop))
    if args.json:
        args.json.write_text(json.dumps({"machine": machine, "stall_floor": stalls, "runs": runs,
                                         "recommended": best["setting"]}, indent=2, default=str))
    return 0 if any(row["ok"] for row in runs) else 1


# ----------------------------------------------------------------------------- measurement
def run_setting(setting: Setting, workdir: Path) -> dict:
    """Ping-pong floor, then the stack with ``setting``; returns the row (see :func:`summarize`)."""
    t0 = time.monotonic()
    run_dir = Path(tempfile.mkdtemp(prefix=_slug(setting.label) + "-", dir=workdir))
    c_floor = cfloor.measure(setting.rate_hz, CFLOOR_SECONDS)
    floor = pingpong.measure(PINGPONG_ROUNDS, setting.executor, setting.reliability,
                             setting.depth or DEFAULT_DEPTH, timeout=60.0, out_dir=run_dir,
                             paced_rounds=int(min(PACED_ROUNDS, PACED_SECONDS * setting.rate_hz)),
                             gap=1.0 / setting.rate_hz)
    if setting.processes != "per_node":  # the composed stack's own floor: two nodes of one process, no work
        floor["one_process"] = one_process_floor(setting.rate_hz)
    stack, stats_files = make_stack(setting, run_dir)
    watch = cfloor.Watch(setting.rate_hz)  # the machine's own stalls during the run (SCHED_FIFO 99 if allowed)
    sampler = CpuSampler()
    load_before = _loadavg()
    sampler.start()
    error = None
    gate = None
    try:
        if setting.gated:
            with open(run_dir / "gate.log", "w") as log:
                gate = subprocess.Popen([sys.executable, __file__, "--gate", *stack.plants, "--gate-reliability",
                                         setting.reliability, "--gate-depth", str(setting.depth or DEFAULT_DEPTH)],
                                        stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                        start_new_session=True)
        if setting.fifo is not None:  # the node processes inherit it (gpi_ros.nodes.sched); the recorder ignores it
            os.environ[SCHED_FIFO_ENV] = str(setting.fifo)
        launch(stack, run_dir / "stack", record=False, progress=False, processes=setting.processes,
               executor_kind=setting.executor, timeout=30.0 + 3.0 * setting.duration + 4.0 * setting.pairs)
    except LaunchError as exc:
        text = str(exc)
        error = text if len(text) < 2000 else f"{text[:600]} [...] {text[-1200:]}"
    finally:
        os.environ.pop(SCHED_FIFO_ENV, None)
        sampler.stop()
        watched = watch.result()
        if gate is not None:
            pingpong.stop(gate)
    elapsed = time.monotonic() - t0
    stats = []
    for path in stats_files:
        if path.exists():
            item = json.loads(path.read_text())
            item["end_wall"] = path.stat().st_mtime
            stats.append(item)
    warning = None
    if len(stats) < len(stats_files):
        error = error or f"{len(stats_files) - len(stats)} of {len(stats_files)} plants wrote no statistics"
    elif error is not None:  # every plant finished its run: the numbers stand, the error came after
        warning, error = error, None
    row = summarize(setting, stats, sampler, floor)
    row["cfloor"] = c_floor
    row["watch"] = watched  # its "late" list: [tick, lateness] of every tick woken > half a period late
    row["missed_in_c_stall"] = sum(cfloor.during(s.get("missed_windows", []), watched) for s in stats)
    row.update(ok=error is None and bool(stats), error=error, warning=warning, elapsed_s=elapsed,
               loadavg_before=load_before, run_dir=str(run_dir))
    return row


def make_stack(setting: Setting, run_dir: Path) -> tuple[Stack, list[Path]]:
    """The stack of ``setting``: ``pairs`` copies of the ``gpi`` controller side by side, no events.

    Returns the stack and the plants' ``stats_file`` paths.
    """
    data = yaml.safe_load(SCENARIO.read_text())
    entry = data["controllers"][CONTROLLER]
    data.update(events=[], rate_hz=float(setting.rate_hz), duration=float(setting.duration),
                controllers={f"p{i}": copy.deepcopy(entry) for i in range(setting.pairs)})
    stack = build_stack(parse_scenario(data), layout="side_by_side", clock_mode="realtime")
    stats_files = []
    for spec in stack.nodes:
        spec.parameters["qos.reliability"] = setting.reliability
        if setting.depth is not None:
            spec.parameters["qos.depth"] = int(setting.depth)
        if setting.state_depth is not None and spec.executable != "plant_sim":
            spec.parameters["qos.state_depth"] = int(setting.state_depth)
        if spec.executable == "plant_sim":
            if setting.gated:  # the start gate's idle publisher is the second command publisher
                spec.parameters["min_controllers"] = int(spec.parameters["min_controllers"]) + 1
            stats_files.append(run_dir / f"stats_{spec.namespace.strip('/')}.json")
            spec.parameters["stats_file"] = str(stats_files[-1])
            if setting.wake_margin is not None:
                spec.parameters["wake_margin"] = float(setting.wake_margin)
    return stack, stats_files


def start_gate(namespaces: list[str], reliability: str, depth: int, timeout: float = 180.0) -> int:
    """The scale runs' start gate (a process of its own): start every plant at the same time.

    N pairs take seconds to start on a small machine; without a gate, the first plants step
    while the other processes still import. Each gated plant waits for one more command
    publisher (``min_controllers`` + 1): this process, which waits (bounded) until every
    ``plant_sim`` and every controller of ``namespaces`` is in the graph, then creates one idle
    ``ForceCommand`` publisher per namespace (never publishes) and stays until stopped.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from gpi_ros_interfaces.msg import ForceCommand

    rclpy.init()
    node = rclpy.create_node("start_gate")
    deadline = time.monotonic() + timeout
    try:
        wanted = {ns: 2 for ns in namespaces}  # plant_sim + its controller
        while time.monotonic() < deadline:
            present: dict[str, int] = {}
            for _, ns in node.get_node_names_and_namespaces():
                present[ns] = present.get(ns, 0) + 1
            if all(present.get(ns, 0) >= n for ns, n in wanted.items()):
                break
            time.sleep(0.05)
        else:
            print(f"start gate: not every node appeared within {timeout:g} s", file=sys.stderr)
            return 1
        qos = pingpong.qos(reliability, depth)
        publishers = [node.create_publisher(ForceCommand, f"{ns}/command", qos) for ns in namespaces]
        print(f"start gate open: {len(publishers)} publishers", flush=True)
        while rclpy.ok() and time.monotonic() < deadline:
            time.sleep(0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


class CpuSampler:
    """CPU time of every process and the CPU pressure, every ``period`` s, in a background thread.

    Processes are split into this script's children (the stack: plant, controller, composed),
    this script itself and *others* (everything else on the machine; a process seen in fewer
    than two samples, i.e. shorter-lived than ``period``, is not counted). Pressure is the
    kernel's PSI ``some`` counter (``/proc/pressure/cpu``): the share of time at least one
    runnable task waited for a CPU. Samples carry wall-clock times so that they can be cut to
    the plants' stepping window (the stats files' times).
    """

    def __init__(self, period: float = 0.5) -> None:
        self.period = period
        self.series: dict[tuple[int, float], list[tuple[float, float]]] = {}  # (pid, start) -> (t, cpu s)
        self.kinds: dict[tuple[int, float], str] = {}  # plant / controller / composed / other / own / others
        self.names: dict[tuple[int, float], str] = {}
        self.pressure: list[tuple[float, float]] = []  # (t, PSI some total in s)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="cpu-sampler", daemon=True)
        self._me = psutil.Process()
        self._procs: dict[int, tuple[psutil.Process, tuple[int, float]]] = {}

    def start(self) -> None:
        """Start sampling."""
        self._thread.start()

    def stop(self) -> None:
        """Stop sampling (bounded wait)."""
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _loop(self) -> None:
        while not self._stop.is_set():
            self.sample()
            self._stop.wait(self.period)

    def sample(self) -> None:
        """Take one sample of every process's CPU time and of the CPU pressure."""
        now = time.time()
        self.pressure.append((now, _psi_some()))
        pids = psutil.pids()
        try:  # after the pid list: a child started in between is in both
            mine = {child.pid for child in self._me.children(recursive=True)}
        except psutil.Error:
            mine = set()
        for pid in pids:
            try:
                cached = self._procs.get(pid)
                if cached is None or not cached[0].is_running():  # new process, or the pid was reused
                    proc = psutil.Process(pid)
                    cached = self._procs[pid] = (proc, (pid, proc.create_time()))
                    self.names[cached[1]] = proc.name()
                proc, key = cached
                with proc.oneshot():
                    times = proc.cpu_times()
                    if pid in mine:  # again each time: a child shows its own command line only after exec
                        self.kinds[key] = _kind(proc.cmdline())
                    elif key not in self.kinds:
                        self.kinds[key] = "own" if pid == self._me.pid else "others"
            except (psutil.NoSuchProcess, psutil.ZombieProcess, psutil.AccessDenied):
                self._procs.pop(pid, None)
                continue
            self.series.setdefault(key, []).append((now, times.user + times.system))

    def rates(self, start: float, end: float) -> tuple[dict[str, list[float]], float, float, float, list]:
        """CPU between ``start`` and ``end`` (wall s), in cores.

        Returns ``({stack kind: [per process]}, this script, others, CPU pressure share,
        the three busiest other processes as (name, pid, cores))``.
        """
        per_kind: dict[str, list[float]] = {}
        own = others = 0.0
        busiest = []
        times = [t for t, _ in self.pressure if start <= t <= end]
        if len(times) < 2:
            return per_kind, math.nan, math.nan, math.nan, busiest
        for key, series in self.series.items():
            rate = _share(series, key[1], times[0], times[-1])
            if not math.isfinite(rate):
                continue
            kind = self.kinds.get(key, "others")
            if kind == "own":
                own += rate
            elif kind == "others":
                others += rate
                busiest.append((self.names.get(key, "?"), key[0], round(rate, 3)))
            else:
                per_kind.setdefault(kind, []).append(rate)
        busiest.sort(key=lambda item: -item[2])
        return per_kind, own, others, _rate(self.pressure, start, end), busiest[:3]


def summarize(setting: Setting, stats: list[dict], sampler: CpuSampler, floor: dict) -> dict:
    """One table row from the plants' statistics, the CPU samples and the floor.

    Several plants (scale): achieved rate = the slowest plant, missed = all periods together,
    p50 = median of the plants' p50, p99 and max = the worst plant's.
    """
    row: dict[str, Any] = {"label": setting.label, "setting": asdict(setting), "rate_hz": setting.rate_hz,
                           "pairs": setting.pairs, "options": setting.options_text(), "floor": floor,
                           "plants": stats}
    nan = math.nan
    if not stats:
        row.update(achieved_hz=nan, jitter_us=dict(p50=nan, p99=nan, max=nan), latency_us=dict(p50=nan, p99=nan,
                   max=nan), answer_latency_us=dict(p50=nan, p99=nan, max=nan), missed_pct=nan, late=0, skipped=0, due=0, overruns=0, cpu={}, cpu_total=nan,
                   own_cpu=nan, machine_busy=nan, others=nan, pressure=nan, window_s=nan)
        return row
    due = late = skipped = overruns = 0
    for s in stats:
        periods = int(round(s["wall_s"] * setting.rate_hz))
        done = s["samples"] - 1
        due += max(periods, done)
        late += s["missed_periods"]
        skipped += max(0, periods - done)
        overruns += s["overruns"]
    row.update(due=due, late=late, skipped=skipped, overruns=overruns,
               missed_pct=100.0 * (late + skipped) / due if due else nan,
               achieved_hz=min(s["achieved_rate_hz"] for s in stats))
    for key in ("jitter_us", "latency_us", "answer_latency_us"):
        row[key] = {"p50": float(np.median([s[key]["p50"] for s in stats])),
                    "p99": max(s[key]["p99"] for s in stats), "max": max(s[key]["max"] for s in stats)}
    start = max(s["end_wall"] - s["wall_s"] for s in stats) + CPU_SKIP
    end = min(s["end_wall"] for s in stats)
    per_kind, own, others, pressure, busiest = sampler.rates(start, end)
    total = sum(sum(v) for k, v in per_kind.items() if k in STACK_KINDS)
    row.update(cpu={k: {"mean": float(np.mean(v)), "max": max(v), "processes": len(v)} for k, v in per_kind.items()},
               cpu_total=total, own_cpu=own, others=others, others_busiest=busiest, pressure=pressure,
               machine_busy=(total + own + others) / (psutil.cpu_count() or 1), window_s=end - start)
    return row


def one_process_floor(rate_hz: float) -> dict:
    """bench/python_floor.py's one-process ping-pong at ``rate_hz`` (3 s, at most 3000 rounds), in a
    process of its own: the round trip of two rclpy nodes sharing one process and executor with no
    work at all, and the share of round trips longer than a period. {} if it failed."""
    periods = int(max(200, min(3000, 3 * rate_hz)))
    try:
        done = subprocess.run([sys.executable, str(Path(__file__).with_name("python_floor.py")), "--pingpong-json",
                               "--rate", str(rate_hz), "--periods", str(periods)],
                              capture_output=True, text=True, timeout=60)
        return json.loads(done.stdout.strip().splitlines()[-1])
    except (subprocess.TimeoutExpired, ValueError, IndexError) as exc:
        print(f"    one-process floor failed: {exc}", flush=True)
        return {}


def stall_floor(seconds: float) -> dict:
    """Busy loop of ``seconds``: the gaps between consecutive clock reads (scheduling stalls).

    Returns counts of gaps over 1, 2 and 10 ms (and over 2 ms per second), the largest gap,
    the fraction of the time lost in gaps over 0.5 ms, and per control rate ``R`` the
    *stall-implied miss share*: the share of the periods of a ``1/R`` grid that a gap longer
    than ``1/R - 0.5 ms`` overlaps (a loop whose round trip needs ~0.5 ms of the period loses
    every such period; one process, so a lower bound for a stack of several).
    """
    sampler = CpuSampler()  # two samples, before and after: no thread competes with the loop
    sampler.sample()
    gaps = []
    start = last = time.perf_counter()
    end = start + seconds
    while last < end:
        now = time.perf_counter()
        if now - last > 0.00025:
            gaps.append((last - start, now - last))
        last = now
    sampler.sample()
    _, _, others, pressure, busiest = sampler.rates(0.0, math.inf)
    g = np.asarray([gap for _, gap in gaps])
    implied = {}
    for rate in RATES:
        dt = 1.0 / rate
        hit = set()
        for t, gap in gaps:
            if gap > dt - 0.0005:
                hit.update(range(int(t // dt), int((t + gap) // dt) + 1))
        implied[f"{rate:g}"] = 100.0 * len(hit) / (seconds * rate)
    return {"seconds": seconds, "loadavg": _loadavg(), "others": others, "pressure": pressure,
            "others_busiest": busiest,
            "gaps_over_1ms": int((g > 0.001).sum()), "gaps_over_2ms": int((g > 0.002).sum()),
            "gaps_over_10ms": int((g > 0.010).sum()), "gaps_over_2ms_per_s": float((g > 0.002).sum() / seconds),
            "max_gap_ms": float(g.max() * 1e3) if g.size else 0.0,
            "lost_fraction": float(g[g > 0.0005].sum() / seconds), "implied_miss_pct": implied}


def scale_broken(rows: list[dict]) -> bool:
    """Whether the scale test stops growing after the last of ``rows`` (N = 1 first).

    It stops at more than MISSED_LIMIT % missed periods. When N = 1 itself misses more (the
    machine's stalls, not the number of pairs), the limit cannot tell N apart; then the test
    goes on while the share stays near N = 1's (at most twice it and 2 points more), to show
    where the number of pairs starts to matter.
    """
    first, last = rows[0]["missed_pct"], rows[-1]["missed_pct"]
    if last <= MISSED_LIMIT:
        return False
    return first <= MISSED_LIMIT or last > max(2.0 * first, first + 2.0)


def combine(base: Setting, variants: list[Setting], rows: list[dict]) -> Setting:
    """The default with every option that measured better than the default (:func:`better`)."""
    default = [r for r in rows if r["label"] == "default"]
    combined = base
    for variant in variants:
        if not variant.learner_sees_every_sample:
            continue
        if better([r for r in rows if r["label"] == variant.label], default):
            combined = replace(combined, processes=(variant.processes if variant.processes != base.processes
                                                    else combined.processes),
                               executor=variant.executor if variant.executor != base.executor else combined.executor,
                               reliability=(variant.reliability if variant.reliability != base.reliability
                                            else combined.reliability),
                               depth=variant.depth if variant.depth != base.depth else combined.depth,
                               wake_margin=(variant.wake_margin if variant.wake_margin != base.wake_margin
                                            else combined.wake_margin),
                               fifo=variant.fifo if variant.fifo != base.fifo else combined.fifo)
    return replace(combined, label="combined")


def better(a: list[dict], b: list[dict]) -> bool:
    """Whether configuration ``a`` (its runs) measured better than ``b``.

    Missed periods decide when the means differ by more than the noise: the larger of
    2 points, 25 % of the smaller mean and the round-to-round spread of either. Otherwise
    the lower mean p99 latency wins if it is more than 10 % lower, else the lower CPU if it is
    more than 10 % lower; anything closer is a tie (not better). A configuration with a
    failed run never wins.
    """
    if not a or not all(r["ok"] for r in a):
        return False
    if not b or not all(r["ok"] for r in b):
        return True
    ma, mb = (float(np.mean([r["missed_pct"] for r in x])) for x in (a, b))
    spread = max(np.ptp([r["missed_pct"] for r in x]) if len(x) > 1 else 0.0 for x in (a, b))
    if abs(ma - mb) > max(2.0, 0.25 * min(ma, mb), spread):
        return ma < mb
    pa, pb = (float(np.mean([r["latency_us"]["p99"] for r in x])) for x in (a, b))
    if abs(pa - pb) > 0.1 * min(pa, pb):
        return pa < pb
    ca, cb = (float(np.mean([r["cpu_total"] for r in x])) for x in (a, b))
    return ca < 0.9 * cb


def best_setting(rows: list[dict]) -> dict:
    """The option that no other option measured :func:`better` than (ties: the first in run order),
    among those whose learner sees every sample (:attr:`Setting.learner_sees_every_sample`)."""
    rows = [r for r in rows if Setting(**r["setting"]).learner_sees_every_sample]
    labels = list(dict.fromkeys(r["label"] for r in rows))
    runs = {label: [r for r in rows if r["label"] == label] for label in labels}
    wins = {label: sum(better(runs[label], runs[other]) for other in labels if other != label) for label in labels}
    if not labels:
        return {"label": "default", "setting": asdict(Setting("default"))}
    best = max(labels, key=lambda label: wins[label])
    return {"label": best, "setting": runs[best][0]["setting"], "wins": wins}


def machine_facts() -> dict:
    """CPU model, cores, load, versions and the commit, for the report."""
    model = cpu_model()
    try:
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain"], capture_output=True, text=True,
                               timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "unknown", ""
    from importlib.metadata import PackageNotFoundError, version

    def ver(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "not installed"

    return {"cpu_model": model, "cores": psutil.cpu_count(), "usable_cores": len(os.sched_getaffinity(0)),
            "python": platform.python_version(), "platform": platform.platform(),
            "rclpy": ver("ros-rclpy"), "fastdds": ver("ros-fastdds"),
            "rmw": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp (default)"),
            "domain_id": os.environ["ROS_DOMAIN_ID"], "commit": commit + (" (+ uncommitted changes)" if dirty else ""),
            "loadavg_start": _loadavg()}


# ----------------------------------------------------------------------------- report
def report(machine: dict, stalls: list[dict], runs: list[dict], best: dict, quick: bool, duration: float,
           scale_stop: str = "") -> str:
    """The markdown report: machine, stall floor, the three tables, goals, notes."""
    goal_s = max((r["setting"]["duration"] for r in runs if r["table"] == "goal"), default=GOAL_SECONDS)
    mode = "--goals" if machine.get("goals_only") else "--quick" if quick else "full"
    out = [f"### Results ({mode}, runs of {duration:g} s, goal runs of {goal_s:g} s)", "",
           f"- CPU: {machine['cpu_model']}, {machine['cores']} cores ({machine['usable_cores']} usable)",
           f"- CPython {machine['python']}, rclpy {machine['rclpy']}, Fast DDS {machine['fastdds']}, "
           f"{machine['rmw']}; {machine['platform']}",
           f"- commit {machine['commit']}; ROS_DOMAIN_ID {machine['domain_id']}, discovery LOCALHOST",
           f"- load average (1/5/15 min) at start: {machine['loadavg_start']}, at end: {machine['loadavg_end']}; "
           f"benchmark wall time {machine['elapsed_s']:.0f} s", "",
           "Machine stall floor (pure Python busy loop, gaps between consecutive clock reads):", "",
           "| when | load avg | others | pressure | gaps > 1 ms | gaps > 2 ms (per s) | gaps > 10 ms | max gap | "
           "time lost in gaps > 0.5 ms | stall-implied miss % at " + " / ".join(f"{r:g}" for r in RATES) + " Hz |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for i, s in enumerate(stalls):
        implied = " / ".join(f"{s['implied_miss_pct'][f'{r:g}']:.1f}" for r in RATES)
        out.append(f"| {'before' if i == 0 else 'after'} ({s['seconds']:g} s) | {s['loadavg'].split()[0]} | "
                   f"{s['others']:.2f} | {100 * s['pressure']:.0f} % | {s['gaps_over_1ms']} | "
                   f"{s['gaps_over_2ms']} ({s['gaps_over_2ms_per_s']:.1f}) | {s['gaps_over_10ms']} | "
                   f"{s['max_gap_ms']:.1f} ms | {100 * s['lost_fraction']:.1f} % | {implied} |")
    tables = [("rates", f"Rates: default configuration (separate processes, events executor, reliable depth "
                        f"{DEFAULT_DEPTH}, default wake_margin), GPI controller"),
              ("options", "Options at 1000 Hz (one option changed from the default; 'combined' = every option "
                          "that beat the default and keeps every sample for the learner)"),
              ("goal", f"Goal runs: recommended configuration ({_options_of(best)}) at 1000 Hz (and with "
                       f"separate processes when that is not one process per node), and separate processes at "
                       f"200 Hz, {goal_s:g} s each"),
              ("scale", f"Scale: N plant/controller pairs at {SCALE_RATE:g} Hz, recommended configuration "
                        f"under normal scheduling ({_options_of({'setting': dict(best['setting'], fifo=None)})})"),
              ("scale_fifo", "Scale, the largest N held, under SCHED_FIFO (same run, for comparison)")]
    for table, title in tables:
        rows = [r for r in runs if r["table"] == table]
        if not rows:
            continue
        out += ["", f"#### {title}", "", *_table(rows, table)]
    out += ["", "#### Goals", "", *_goals(runs, quick)]
    scale = [r for r in runs if r["table"] == "scale"]
    if scale:
        held = [r["pairs"] for r in scale if r["ok"] and r["missed_pct"] <= MISSED_LIMIT]
        largest = 0
        for r in scale:  # the largest N of an unbroken run of held rows from N = 1
            if not (r["ok"] and r["missed_pct"] <= MISSED_LIMIT):
                break
            largest = r["pairs"]
        out += ["", f"Scale: largest N held with ≤ {MISSED_LIMIT:g} % missed periods at {SCALE_RATE:g} Hz: "
                    f"**{largest}** (held: {', '.join(map(str, held)) or 'none'}; tried: "
                    f"{', '.join(str(r['pairs']) for r in scale)}; stopped growing because {scale_stop})."]
    out += ["", f"Best measured configuration at 1000 Hz: **{best['label']}** ({_options_of(best)}). Ranking: "
                "missed periods decide when two configurations differ by more than the noise (2 points, 25 % or "
                "the round-to-round spread), else p99 latency (if > 10 % apart), else CPU (if > 10 % apart); "
                "'combined' joins every option that beat the default. Options with depth 1 on the controllers' "
                "state subscription (best effort depth 1, state depth 1) are measured for their timing only: "
                "after a stall their controllers skip samples and the learner integrates over the gap with the "
                "last input held, so they are never combined nor recommended."]
    for r in runs:
        if not r["ok"]:
            out += ["", f"Run '{r['label']}' ({r['table']}) failed: {(r['error'] or '?')[:600]}"]
        elif r.get("warning"):
            out += ["", f"Run '{r['label']}' ({r['table']}): every plant finished, then the launcher reported: "
                        f"{r['warning'][:300]}"]
    out += ["", "Columns: *C floor* = measured right before the run, at the run's rate, by a C helper "
                "(bench/cfloor.c, compiled at bench time): *busy* = % of the periods a gap longer than half "
                "a period overlaps in a loop busy-polling CLOCK_MONOTONIC for "
                f"{CFLOOR_SECONDS:g} s (what the machine takes from a loop that never sleeps), *sleep* = % of "
                "the ticks a loop sleeping with clock_nanosleep(TIMER_ABSTIME) to each tick woke more than "
                "a period late (what the machine takes from a loop that sleeps to its deadline); "
                "*missed ÷ C sleep* = the stack's missed share over that floor (1 = the stack loses no more "
                "than a C loop sleeping to its ticks); "
                "*C watch* = the same sleeping C loop running *alongside* the whole run under SCHED_FIFO 99 "
                "(nothing of the run can delay it; '(no FIFO)' when the right is missing): % of its ticks "
                "woken more than half a period late, and how many of the run's late periods overlap such a "
                "moment (machine stalls; the others are the stack's own); "
                "*achieved* = samples per second of the slowest plant; *jitter* = |actual − nominal| "
                "period between consecutive state publications (µs); *missed* = % of the periods due in the "
                "run's wall time whose command had not arrived when the step was due (late) or that the plant "
                "loop skipped after falling > 10 periods behind (skipped); *latency* = plant publish → command "
                "received at the plant (µs), over the commands that arrived in time (late ones are in "
                "*missed*); *every answer* = the same over the first answer of the selected controller to each "
                "published sample, whenever it arrived (late ones included); *× floor* = latency p50/p99/max divided by the ping-pong floor's median RTT; "
                "*floor* = raw two-process ping-pong RTT median/p99 (µs, same executor and QoS, back to "
                "back, measured right before the run); *paced floor* = the same ping-pong with one round "
                "trip per control period and both processes idle in between (at most "
                f"{PACED_ROUNDS} rounds or {PACED_SECONDS:g} s); composed runs add *1p*: two nodes of one process "
                "on one EventsExecutor, a thread pinging at the run's rate, no work (bench/python_floor.py, 3 s), "
                "its round trip median/p99 and the share of round trips longer than a period; *CPU* = % of one core per process over the "
                "stepping window (several processes of a kind: mean per process); *others* = CPU of every "
                "other process on the machine in that window, in cores (a process that lived less than the "
                "0.5 s between two samples is not counted); "
                "*pressure* = share of that window during which some runnable task waited for a CPU "
                "(Linux PSI, /proc/pressure/cpu)."]
    return "\n".join(out)


def _table(rows: list[dict], table: str) -> list[str]:
    first = {"rates": "rate", "options": "option (round)", "goal": "configuration", "scale": "pairs", "scale_fifo": "pairs"}[table]
    lines = [f"| {first} | Hz | achieved Hz | jitter p50/p99/max µs | missed % (late/skipped of due) | "
             "C floor busy / sleep % | missed ÷ C sleep | C watch: late ticks % / missed in them | "
             "latency p50/p99/max µs | every answer p50/p99/max µs | × floor | floor med/p99 µs | "
             "paced floor med/p99 µs | CPU plant | CPU controller | CPU total | others | pressure |", "|" + "---|" * 18]
    for r in rows:
        name = r["label"] + (f" ({r['round']})" if table == "options" and r.get("round") else "")
        if not r["ok"] and not r["plants"]:
            lines.append(f"| {name} | {r['rate_hz']:g} | failed |" + " |" * 15)
            continue
        cf = r.get("cfloor")
        c_text = cfloor.text(cf) if cf else "–"
        c_sleep = cf["sleep"]["late_over_period_pct"] if cf else math.nan
        c_ratio = (f"{r['missed_pct'] / c_sleep:.1f}" if c_sleep > 0 else
                   ("0 (floor 0)" if r["missed_pct"] == 0 else "∞ (floor 0)")) if cf else "–"
        j, lat, f = r["jitter_us"], r["latency_us"], r["floor"]["rtt_us"]
        every = r.get("answer_latency_us") or {"p50": math.nan, "p99": math.nan, "max": math.nan}
        paced = (r["floor"].get("paced") or {}).get("rtt_us") or {"p50": math.nan, "p99": math.nan}
        ratio = "/".join(f"{v / f['p50']:.1f}" for v in (lat["p50"], lat["p99"], lat["max"])) \
            if f["p50"] > 0 else "–"
        cpu = r["cpu"]
        plant = _cpu(cpu.get("plant"), cpu.get("composed"))
        ctrl = _cpu(cpu.get("controller"), cpu.get("composed"))
        lines.append(
            f"| {name} | {r['rate_hz']:g} | {r['achieved_hz']:.1f} | {j['p50']:.0f}/{j['p99']:.0f}/{j['max']:.0f} | "
            f"{r['missed_pct']:.2f} ({r['late']}/{r['skipped']} of {r['due']}) | {c_text} | {c_ratio} | "
            f"{_watch(r)} | "
            f"{lat['p50']:.0f}/{lat['p99']:.0f}/{lat['max']:.0f} | "
            f"{every['p50']:.0f}/{every['p99']:.0f}/{every['max']:.0f} | {ratio} | {f['p50']:.0f}/{f['p99']:.0f} | "
            f"{paced['p50']:.0f}/{paced['p99']:.0f}{_one_process(r['floor'])} | "
            f"{plant} | {ctrl} | {100 * r['cpu_total']:.0f} % | {r['others']:.2f} | {100 * r['pressure']:.0f} % |")
    return lines


def _watch(row: dict) -> str:
    """The same-run C watch cell: % of its ticks woken more than half a period late, and how many of
    the run's late periods overlap such a tick (the rest are the stack's)."""
    w = row.get("watch")
    if not w or not w.get("ticks"):
        return "–"
    fifo = "" if w.get("fifo") else " (no FIFO)"
    return f"{100.0 * w['late_over_threshold'] / w['ticks']:.2f}{fifo} / {row.get('missed_in_c_stall', 0)} of {row['late']}"


def _one_process(floor: dict) -> str:
    """The composed runs' one-process ping-pong floor, appended to the paced floor cell."""
    one = floor.get("one_process") or {}
    if not one:
        return ""
    return f"; 1p {one['p50']:.0f}/{one['p99']:.0f}, {one['over_period_pct']:.2f} % > period"


def _cpu(kind: dict | None, composed: dict | None) -> str:
    if composed is not None:
        return "(one process)"
    if kind is None:
        return "–"
    text = f"{100 * kind['mean']:.0f} %"
    return text + (f" (×{kind['processes']}, max {100 * kind['max']:.0f} %)" if kind["processes"] > 1 else "")


def _goals(runs: list[dict], quick: bool) -> list[str]:
    lines = ["| goal | run | measured | met |", "|---|---|---|---|"]
    def pick(table: str, rate: float) -> dict | None:
        return next((r for r in runs if r["table"] == table and r["rate_hz"] == rate and r["ok"]), None)

    for failed in (r for r in runs if r["table"] == "goal" and not r["ok"]):
        lines.append(_goal(f"{failed['rate_hz']:g} Hz goals", f"{failed['label']}, {failed['setting']['duration']:g} s",
                           f"run failed: {(failed['error'] or '?')[:200]}", False))
    kilohertz = [r for r in runs if r["table"] == "goal" and r["rate_hz"] == 1000.0 and r["ok"]]
    checks = [(row, 1.0, False) for row in kilohertz or [pick("rates", 1000.0)]] + \
             [(pick("goal", 200.0) or pick("rates", 200.0), 2.0, True)]
    for row, limit_ms, zero in checks:
        if row is None:
            continue
        rate = f"{row['rate_hz'] / 1e3:g} kHz" if row["rate_hz"] >= 1000 else f"{row['rate_hz']:g} Hz"
        where = f"{'default' if row['table'] == 'rates' else row['label']}, {row['setting']['duration']:g} s"
        cf = row.get("cfloor")
        if cf:
            where += f" (C floor busy / sleep {cfloor.text(cf)} %)"
        missed = row["late"] + row["skipped"]
        w = row.get("watch") or {}
        watch_text = (f"; C watch alongside{'' if w.get('fifo') else ' (no FIFO)'}: "
                      f"{100.0 * w['late_over_threshold'] / w['ticks']:.2f} % of its ticks woke > ½ period late, "
                      f"{row.get('missed_in_c_stall', 0)} of the {row['late']} late periods overlap one") \
            if w.get("ticks") else ""
        if zero:
            lines.append(_goal(f"{rate}: 0 missed periods", where,
                               f"{missed} missed ({row['missed_pct']:.2f} %){watch_text}", missed == 0))
        else:
            one = (row.get("floor") or {}).get("one_process") or {}
            floor_text = (f"; one-process rclpy ping-pong with no work, same minute: {one['over_period_pct']:.2f} % of "
                          f"its round trips longer than a period (p99 {one['p99'] / 1e3:.2f} ms)") if one else ""
            lines.append(_goal(f"{rate}: missed ≤ {MISSED_LIMIT:g} %", where,
                               f"{row['missed_pct']:.2f} %{floor_text}{watch_text}",
                               row["missed_pct"] <= MISSED_LIMIT))
        p99 = row["latency_us"]["p99"] / 1e3
        p99_all = (row.get("answer_latency_us") or {"p99": math.nan})["p99"] / 1e3
        met = "yes" if p99_all <= limit_ms else "on-time commands only" if p99 <= limit_ms else "**no**"
        lines.append(f"| {rate}: p99 latency ≤ {limit_ms:g} ms | {where} | {p99_all:.2f} ms over every answer "
                     f"(late ones included), {p99:.2f} ms over the on-time commands "
                     f"({100 - row['missed_pct']:.1f} % of the periods) | {met} |")
        late = max((s.get("answer_latency_us") or {}).get("max", math.nan) for s in row["plants"]) / 1e3 \
            if row["plants"] else math.nan
        lines.append(_goal(f"{rate}: no answer later than 2 periods", where, f"latest answer {late:.2f} ms "
                           f"(2 periods = {2e3 / row['rate_hz']:g} ms); {_late_at_decisions(row)}",
                           late <= 2e3 / row["rate_hz"]))
        if not zero:
            lines.append(_goal(f"{rate}: whole stack ≤ 1.5 cores", where, f"{row['cpu_total']:.2f} cores "
                               f"(the plant loop polls the clock for the last wake_margin of each period)",
                               row["cpu_total"] <= 1.5))
    if quick:
        lines.append("| (quick: no 60 s goal run; the 1 kHz goals are read on a short run) | | | |")
    return lines


def subinterval_seconds() -> float:
    """The sub-interval length ``T / n`` (s) of the runs' controller entry, where its learner decides."""
    entry = yaml.safe_load(SCENARIO.read_text())["controllers"][CONTROLLER]
    return float(entry["T"]) / int(entry["n"])


def near_subinterval_end(seq: int, per_subinterval: int) -> bool:
    """Whether sample ``seq`` is at, or within two samples after, a sub-interval end (``per_subinterval``
    samples each): the learner's change test runs there, and at a window end its fit."""
    return seq % per_subinterval <= 2


def _late_at_decisions(row: dict) -> str:
    """How many of a run's late answers (> 1 period) answer a sample near a sub-interval end of the
    learner (:func:`near_subinterval_end`): the plants' ``late_answer_seqs`` (the first
    :data:`plant_sim.plant_node.MISSED_SEQS_KEPT` of each)."""
    if any("late_answer_seqs" not in s for s in row["plants"]):
        return "late answers not listed (a plant's stats_file has no late_answer_seqs)"
    per_subinterval = max(1, round(row["rate_hz"] * subinterval_seconds()))
    seqs = [seq for s in row["plants"] for seq in s["late_answer_seqs"] if seq > 0]  # 0: the first answer
    near = sum(near_subinterval_end(seq, per_subinterval) for seq in seqs)
    return (f"{near} of the {len(seqs)} late answers listed (sample 0 aside) are to a sample at, or within two "
            f"samples after, a sub-interval end of the learner (every {per_subinterval} samples)")


def _goal(what: str, where: str, measured: str, met: bool) -> str:
    return f"| {what} | {where} | {measured} | {'yes' if met else '**no**'} |"


# ----------------------------------------------------------------------------- helpers
def _run(setting: Setting, table: str, workdir: Path, round_: int | None = None) -> dict:
    n = f", {setting.pairs} pairs" if setting.pairs > 1 else ""
    _log(f"[{table}] {setting.label}{'' if round_ is None else f' (round {round_})'}: {setting.rate_hz:g} Hz, "
         f"{setting.duration:g} s, {setting.options_text()}{n}")
    row = run_setting(setting, workdir)
    row["table"], row["round"] = table, round_
    if row["ok"]:
        _log(f"    achieved {row['achieved_hz']:.1f} Hz, missed {row['missed_pct']:.2f} %, latency p99 "
             f"{row['latency_us']['p99']:.0f} us, floor {row['floor']['rtt_us']['p50']:.0f} us, "
             f"CPU {100 * row['cpu_total']:.0f} %, others {row['others']:.2f} cores, "
             f"pressure {100 * row['pressure']:.0f} % ({row['elapsed_s']:.0f} s)")
    else:
        _log(f"    FAILED: {(row['error'] or '')[-800:]}")
    return row


def _options_of(best: dict) -> str:
    return Setting(**best["setting"]).options_text()


def _rate(series: list[tuple[float, float]], start: float, end: float) -> float:
    """Average rate of a cumulative ``(t, value)`` series over its samples between ``start`` and ``end``."""
    inside = [s for s in series if start <= s[0] <= end]
    if len(inside) < 2 or inside[-1][0] <= inside[0][0]:
        return math.nan
    return (inside[-1][1] - inside[0][1]) / (inside[-1][0] - inside[0][0])


def _share(series: list[tuple[float, float]], born: float, first: float, last: float) -> float:
    """CPU seconds per second of the window ``[first, last]`` (sample times) of one process.

    A process started inside the window counts from zero (its CPU before its first sample
    is part of the window); one that ended inside it counts up to its last sample. Dividing
    by the whole window, not the process's life, keeps short-lived processes from adding up
    to more than the machine has.
    """
    inside = [s for s in series if first <= s[0] <= last]
    if not inside or last <= first:
        return math.nan
    base = 0.0 if born > first else inside[0][1]
    if born <= first and len(inside) < 2:
        return math.nan
    return (inside[-1][1] - base) / (last - first)


def _psi_some() -> float:
    """Seconds during which some runnable task waited for a CPU (``/proc/pressure/cpu``), NaN if absent."""
    try:
        line = Path("/proc/pressure/cpu").read_text().split("\n", 1)[0]
        return float(line.rsplit("total=", 1)[1]) * 1e-6
    except (OSError, IndexError, ValueError):
        return math.nan


def _kind(cmdline: list[str]) -> str:
    """A child's role from its command line: ``python -m gpi_ros.entry_points EXECUTABLE ...``
    (gpi_ros/process.py), ``python -m MODULE``, or a console script of that name."""
    words = set(cmdline)
    names = {Path(word).name for word in cmdline[:3]} | words
    if names & {"plant_sim", "plant_sim.plant_node"}:
        return "plant"
    if names & {"gpi_controller", "lqr_controller", "gpi_ros.nodes.gpi_controller", "gpi_ros.nodes.lqr_controller"}:
        return "controller"
    if names & {"composed", "gpi_ros.compose"}:
        return "composed"
    return "other"


def _loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "unknown"


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in text).strip("_") or "run"


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
