"""``gpi-ros launch``: run a scenario through the real ROS 2 nodes, as separate processes.

The pip-only stand-in for ``ros2 launch`` (``launch/*.launch.py`` do the same on a
full ROS 2 install). Steps:

1. write the stack's parameter file (``<run>/params.yaml``) and start the recorder
   (optional), the controllers and the plants as separate OS processes: one per node, one per
   plant with its controllers, or one for every node (:data:`PROCESS_LAYOUTS`);
2. schedule every scenario event on every plant through its ``inject_damage``
   service (``at_time`` = the event time, so a lockstep run is deterministic);
3. print a progress line until every plant has published its ``duration``;
4. stop the controllers and the recorder (SIGINT, bounded) and report.
"""

from __future__ import annotations

import os
import sys
import time
import json
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor

from gpi_ros.core.errors import GpiRosError
from gpi_ros.nodes.common import from_time
from gpi_ros.process import ProcessGroup, local_ros_defaults
from gpi_ros.services import call_service, service_name
from gpi_ros.core.scenario import Scenario
from gpi_ros.stack import Stack
from plant_sim.schedule import MISSED_WARNING_PCT
from rosgraph_msgs.msg import Clock
from gpi_ros_interfaces.srv import InjectDamage


class LaunchError(GpiRosError):
    """A node failed to start or the run did not finish in time."""


#: Where :func:`launch` can put the nodes, each with how it is said.
PROCESS_LAYOUTS = {"per_node": "one process per node", "per_plant": "one process per plant with its controllers",
                   "one": "nodes composed in one process"}


@dataclass
class LaunchResult:
    """What a launch produced; ``plant_stats`` are the plants' timing statistics (their
    ``stats_file``: missed periods, latencies, CPU) by namespace."""

    run_dir: Path
    bag: Path | None
    wall_time: float
    exit_codes: dict[str, int]
    plant_stats: dict[str, dict] = field(default_factory=dict)
    clock_mode: str = "realtime"
    #: states of each plant namespace in the bag (None: no bag; a string: why it could not be read)
    recorded_states: dict[str, int] | str | None = None

    def recording_warnings(self) -> list[str]:
        """One line per plant whose bag holds fewer states than the plant published (a recorder that fell
        behind, stopped early or was killed loses the newest ones: no later sample shows a gap)."""
        if self.recorded_states is None:
            return []
        if isinstance(self.recorded_states, str):
            return [f"WARNING: the bag {self.bag} could not be read: {self.recorded_states}"]
        lines = []
        for ns, stats in self.plant_stats.items():
            published, recorded = stats["samples"], self.recorded_states.get(ns, 0)
            if recorded < published:
                lines.append(f"WARNING: the bag holds {recorded} of the {published} states plant {ns} published "
                             f"({published - recorded} lost: the recorder fell behind or stopped early; "
                             f"{self.run_dir / 'logs' / 'recorder.log'})")
        return lines

    def missed_warnings(self, limit: float = MISSED_WARNING_PCT) -> list[str]:
        """One line per realtime plant that missed more than ``limit`` % of its periods, with the numbers."""
        if self.clock_mode != "realtime":
            return []
        lines = []
        for ns, stats in self.plant_stats.items():
            pct = stats.get("missed_pct", 0.0)
            if pct > limit:
                every = stats.get("answer_latency_us", {}).get("p99", float("nan")) / 1e3
                lines.append(f"WARNING: plant {ns} missed {pct:.1f} % of its periods "
                             f"({stats['missed_periods']} late, {stats.get('skipped_periods', 0)} skipped, of "
                             f"{stats['samples'] - 1 + stats.get('skipped_periods', 0)}; every-answer latency p99 "
                             f"{every:.2f} ms): not the scenario's closed loop; lower the rate (--rate) or see "
                             f"docs/benchmarks.md")
        return lines


def launch(stack: Stack, run_dir: str | Path, record: bool = True, progress: bool = True,
           timeout: float | None = None, processes: str = "per_node",
           executor_kind: str | None = None) -> LaunchResult:
    """Run ``stack`` to completion; see the module docstring.

    ``processes`` (:data:`PROCESS_LAYOUTS`) places the nodes: ``per_node`` one process each,
    ``per_plant`` one process per plant namespace holding the plant and its controllers on one
    executor (:mod:`gpi_ros.compose`; a plant and its controllers talk without leaving the
    process's core, the pairs run on different cores), ``one`` every node in one process.
    ``executor_kind`` (``events``/``single``) overrides the nodes' default executor.
    """
    if processes not in PROCESS_LAYOUTS:
        raise LaunchError(f"processes: expected one of {', '.join(PROCESS_LAYOUTS)}, got {processes!r}")
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    stats_files = {}
    for spec in stack.nodes:  # every plant writes its timing statistics (missed periods) for the report
        if spec.executable == "plant_sim":
            spec.parameters.setdefault("stats_file", str(run_dir / f"stats_{spec.namespace.strip('/') or 'root'}.json"))
            stats_files[spec.namespace] = Path(spec.parameters["stats_file"])
    wait_for_schedule(stack)
    params = stack.write_params(run_dir / "params.yaml")
    bag = run_dir / "bag" if record else None
    duration = stack.scenario.duration
    if timeout is None:  # generous: lockstep speed depends on the machine
        timeout = 30.0 + (3.0 if stack.clock_mode == "realtime" else 10.0) * duration
    group = ProcessGroup(run_dir / "logs", extra_env={"GPI_ROS_EXECUTOR": executor_kind} if executor_kind else None)
    context = rclpy.Context()
    local_ros_defaults()
    rclpy.init(context=context)
    node = rclpy.create_node("gpi_ros_launcher", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    last: dict[str, float] = {ns: -1.0 for ns in stack.plants}

    def watcher(ns: str):
        def on_progress(msg: Clock) -> None:
            last[ns] = from_time(msg.clock)
        return on_progress

    for ns in stack.plants:  # the plants' low-rate progress topic, not the 1 kHz state
        node.create_subscription(Clock, f"{ns}/progress", watcher(ns), 10)
    start = time.monotonic()
    try:
        if bag is not None:
            if bag.exists():
                raise LaunchError(f"{bag} exists already: choose another --out directory")
            group.start_node("recorder", "recorder", args=recorder_arguments(stack, bag))
        plants = []
        if processes == "one":
            manifest = write_manifest(stack, params, run_dir / "stack.yaml")
            plants.append(group.start_node("composed", "composed", args=[str(manifest)]))
        elif processes == "per_plant":
            for label, manifest in plant_manifests(stack, params, run_dir):
                plants.append(group.start_node(label, "composed", args=[str(manifest)]))
        else:
            for spec in stack.nodes:  # controllers first, so the plants find them
                if spec.executable != "plant_sim":
                    group.start_node(spec.label, spec.executable, spec.ros_args(params))
            for spec in stack.nodes:
                if spec.executable == "plant_sim":
                    plants.append(group.start_node(spec.label, spec.executable, spec.ros_args(params)))
        schedule_events(executor, node, stack.scenario, stack.plants, progress)
        deadline = start + timeout
        next_print = 0.0
        while any(p.running() for p in plants):
            executor.spin_once(timeout_sec=0.1)
            for proc in group.processes:
                code = proc.popen.poll()
                if code not in (None, 0):
                    raise LaunchError(f"{proc.name} exited with code {code}:\n{proc.log()[-4000:]}")
            now = time.monotonic()
            if now > deadline:
                raise LaunchError(f"run did not finish within {timeout:g} s\n{group.logs()[-6000:]}")
            if progress and now >= next_print:
                next_print = now + 2.0
                t = min(last.values())
                wall = now - start
                print(f"\r  sim t = {max(t, 0.0):6.2f} / {duration:g} s   wall {wall:6.1f} s   "
                      f"({max(t, 0.0) / wall if wall > 0 else 0:.2f}x real time)", end="", file=sys.stderr,
                      flush=True)
        if progress:
            print(file=sys.stderr)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        codes = group.stop(grace=5.0)
    wall = time.monotonic() - start
    failed = {name: code for name, code in codes.items() if code not in (0, -2, 130)}
    if failed:
        raise LaunchError(f"nodes exited with errors {failed}\n{group.logs()[-6000:]}")
    stats = {ns: json.loads(path.read_text()) for ns, path in stats_files.items() if path.is_file()}
    return LaunchResult(run_dir, bag, wall, codes, stats, stack.clock_mode, _recorded_states(bag, stack.plants))


def _recorded_states(bag: Path | None, plants: list[str]) -> dict[str, int] | str | None:
    """States per plant namespace in ``bag`` (its ``<ns>/state`` count), or why it cannot be read."""
    if bag is None:
        return None
    from gpi_ros.bag import BagError, bag_info  # (rosbags: only when there is a bag to read)

    try:
        counts = bag_info(bag).counts
    except BagError as exc:
        return str(exc)
    return {ns: counts.get(f"{ns.rstrip('/')}/state", 0) for ns in plants}


def write_manifest(stack: Stack, params: Path, path: Path, namespace: str | None = None) -> Path:
    """The stack file of :mod:`gpi_ros.compose`: each node's executable and ``--ros-args``, every
    node of the stack or (``namespace``) the nodes of one plant namespace."""
    nodes = [spec for spec in stack.nodes if namespace is None or spec.namespace == namespace]
    path.write_text(yaml.safe_dump({"nodes": [{"executable": spec.executable, "ros_args": spec.ros_args(params)}
                                              for spec in nodes]}))
    return path


def plant_manifests(stack: Stack, params: Path, run_dir: Path) -> list[tuple[str, Path]]:
    """The ``per_plant`` layout: one :mod:`gpi_ros.compose` stack file per plant namespace, holding
    the plant and its controllers; ``(process label, path)`` each (``composed_<namespace>``)."""
    out = []
    for ns in stack.plants:
        slug = ns.strip("/").replace("/", "_") or "root"
        out.append((f"composed_{slug}", write_manifest(stack, params, run_dir / f"stack_{slug}.yaml", namespace=ns)))
    return out


def wait_for_schedule(stack: Stack) -> None:
    """Make every plant of ``stack`` publish sample 0 only once the scenario's events are scheduled
    (``min_events``, unless set already): a plant started before :func:`schedule_events` reaches it
    could otherwise pass an event's time (``gpi-ros launch`` and ``paper.launch.py``)."""
    for spec in stack.nodes:
        if spec.executable == "plant_sim":
            spec.parameters.setdefault("min_events", len(stack.scenario.events))


def schedule_events(executor, node, scenario: Scenario, plants: list[str], progress: bool = True,
                    timeout: float = 60.0) -> list[str]:
    """Schedule every event of ``scenario`` on every plant namespace of ``plants`` through its
    ``inject_damage`` service (``at_time`` = the event time); returns the plants' answers.

    Raises :class:`LaunchError` when a plant refuses or would apply an event later than its
    time (the run is then already past it: the result would not be the scenario's).
    ``timeout`` is per call: a loaded machine takes more than 20 s to import and start the nodes.
    """
    answers = []
    for event in scenario.events:
        request = InjectDamage.Request(names=list(event.set), values=list(event.set.values()),
                                       reset_state=event.reset_state,
                                       x0=[] if event.x0 is None else list(event.x0), at_time=event.t)
        for ns in plants:
            reply = call_service(executor, node, InjectDamage, service_name(ns, "inject_damage"), request,
                                 timeout=timeout)
            if not reply.success:
                raise LaunchError(f"{ns}: damage refused: {reply.message}")
            if reply.effective_time > event.t + 0.5 / scenario.rate_hz:
                raise LaunchError(f"{ns}: the event at t = {event.t:g} s was scheduled too late "
                                  f"({reply.message})")
            answers.append(f"{ns}: scheduled {reply.message}")
            _say(progress, answers[-1])
    return answers


def recorder_arguments(stack: Stack, bag: Path) -> list[str]:
    """The recorder's topics: every plant's command, plant_params and learner status, with the
    state stream gated (subscribed last), so a lockstep plant that waits for its recorder starts
    only when everything it causes is being recorded."""
    topics: list[str] = []
    for ns in stack.plants:
        topics += [f"{ns}/command", f"{ns}/plant_params"]
        if any(spec.executable == "gpi_controller" and spec.namespace == ns for spec in stack.nodes):
            topics.append(f"{ns}/gpi_status")
    gates = [arg for ns in stack.plants for arg in ("--gate", f"{ns}/state")]
    return [*topics, *gates, "--drain", "3.0", "-o", str(bag)]


def _say(enabled: bool, text: str) -> None:
    if enabled:
        print(text, file=sys.stderr, flush=True)


def default_run_dir(name: str) -> Path:
    """``runs/<name>-<timestamp>`` under the current directory."""
    return Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
