"""ros2 launch gpi_ros paper.launch.py [clock_mode:=realtime|lockstep] [rate_hz:=HZ] [record:=true] [layout:=composed|per_plant|separate]
[scenario:=FILE] [controllers:=gpi,lqr] [out:=DIR]

The paper experiment on a full ROS 2 install, as `gpi-ros launch` runs it: GPI and LQR side by
side, each driving its own plant (namespaces /gpi and /lqr). In real time at 100 Hz by default
(`rate_hz:=`), the rate `make demo` holds on 2 cores with the recorder (1 kHz, the scenario's,
missed 75-90 % of its periods here); lockstep at the scenario's 1 kHz. The node parameters are generated
from the scenario (default: the package's config/paper.yaml) into `<out>/params.yaml`, the same
values config/paper_params.yaml holds for `ros2 run`. The scenario's events (k3 -> 0.3 N/m with a
state reset at t = 30 s of simulation time) are scheduled on every plant through its
inject_damage service (`gpi-ros schedule`); the plants publish sample 0 only once their events are
scheduled (`min_events`), so a run never starts before its schedule. The launch ends by itself, exit code 0, when every
plant has run its duration; exit code 1 when a plant process or the scheduling failed.

- `layout:=composed` (default): every node in one process on one executor (executable
  `composed`, gpi_ros/compose.py), the layout that holds 1 kHz in real time (docs/benchmarks.md);
  `per_plant`: one `composed` process per plant with its controllers (the fastest in lockstep);
  `separate`: one process per node.
- `record:=true`: the project's recorder writes `<out>/bag` (rosbag2, MCAP); the plants count it
  among the subscribers they wait for, so a lockstep recording is complete from sample 0.
  Then: `gpi-ros analyze <out>/bag --out <out>/analysis`.
"""

import os
import time
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from gpi_ros.cli import DEMO_RATE_HZ
from gpi_ros.core.errors import ConfigError
from gpi_ros.core.scenario import load_scenario, parse_scenario
from gpi_ros.launcher import plant_manifests, recorder_arguments, wait_for_schedule, write_manifest
from gpi_ros.stack import build_stack

LAYOUTS = ("composed", "per_plant", "separate")
ARGUMENTS = {
    "clock_mode": ("realtime", "realtime (wall-clock) or lockstep (deterministic, as fast as possible)"),
    "rate_hz": ("", f"control rate in Hz (default: {DEMO_RATE_HZ:g} in real time, the rate `gpi-ros demo` holds side "
                    "by side with the recorder on 2 cores, README 'Real time on this machine'; the scenario's, "
                    "1 kHz for the paper, in lockstep)"),
    "record": ("false", "true: record every plant's topics with the project's recorder into <out>/bag"),
    "layout": ("composed", "composed (all nodes in one process: holds real time), per_plant (a process per plant "
                           "with its controllers) or separate (a process per node)"),
    "scenario": ("", "scenario YAML (default: config/paper.yaml of the package)"),
    "controllers": ("gpi,lqr", "controllers of the scenario, side by side"),
    "out": ("", "run directory for params.yaml, stack.yaml and bag/ (default: runs/<scenario>-<time>)"),
}


def generate_launch_description() -> LaunchDescription:
    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in ARGUMENTS.items()]
    return LaunchDescription(declared + [OpaqueFunction(function=_run)])


def _run(context):
    arg = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    share = get_package_share_directory("gpi_ros")
    scenario_file = arg["scenario"] or os.path.join(share, "config", "paper.yaml")
    record = arg["record"].lower() in ("true", "1", "yes")
    if arg["layout"] not in LAYOUTS:
        raise ValueError(f"layout: expected one of {', '.join(LAYOUTS)}, got {arg['layout']!r}")
    try:
        scenario = load_scenario(scenario_file)
    except ConfigError as exc:
        raise type(exc)(exc.field, f"{exc.detail} (in scenario:={scenario_file})") from None
    try:
        rate = float(arg["rate_hz"]) if arg["rate_hz"] else DEMO_RATE_HZ if arg["clock_mode"] == "realtime" else None
    except ValueError:
        raise ValueError(f"rate_hz: expected a rate in Hz, got {arg['rate_hz']!r}") from None
    if rate is not None:  # (validated as the file's own rate: events on its sample grid, T/n >= one period)
        scenario = parse_scenario({**scenario.source, "rate_hz": rate})
    stack = build_stack(scenario, clock_mode=arg["clock_mode"], controllers=arg["controllers"].split(","),
                        extra_subscribers=1 if record else 0)
    wait_for_schedule(stack)
    run_dir = Path(arg["out"] or Path("runs") / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}").absolute()
    run_dir.mkdir(parents=True, exist_ok=True)
    params = stack.write_params(run_dir / "params.yaml")
    actions = [LogInfo(msg=f"gpi_ros: {scenario.name}, {', '.join(stack.controllers)} side by side, "
                           f"{stack.clock_mode} at {scenario.rate_hz:g} Hz, {arg['layout']}; parameters {params}")]
    if record:
        bag = run_dir / "bag"
        if bag.exists():
            raise FileExistsError(f"{bag} exists already: give another out:=DIR")
        actions.append(Node(package="gpi_ros", executable="recorder", output="screen",
                            arguments=recorder_arguments(stack, bag)))
        actions.append(LogInfo(msg=f"gpi_ros: recording into {bag}"))
    if arg["layout"] == "composed":
        plants = [Node(package="gpi_ros", executable="composed", output="screen",
                       arguments=[str(write_manifest(stack, params, run_dir / "stack.yaml"))])]
        actions += plants
    elif arg["layout"] == "per_plant":
        plants = [Node(package="gpi_ros", executable="composed", output="screen",  # (a name would rename every node)
                       arguments=[str(manifest)]) for _, manifest in plant_manifests(stack, params, run_dir)]
        actions += plants
    else:
        plants = []
        for spec in stack.nodes:
            node = Node(package="gpi_ros", executable=spec.executable, name=spec.node_name,
                        namespace=spec.namespace, parameters=[str(params)], remappings=spec.remaps, output="screen")
            actions.append(node)
            if spec.executable == "plant_sim":
                plants.append(node)
    if scenario.events:
        schedule = Node(package="gpi_ros", executable="gpi-ros", output="screen",
                        arguments=["schedule", scenario_file] + [a for ns in stack.plants for a in ("--ns", ns)])
        actions += [schedule, RegisterEventHandler(OnProcessExit(target_action=schedule, on_exit=_on_schedule_exit))]
    finished = set()

    def on_plant_exit(event, _context):
        if event.returncode != 0:  # ends the launch with exit code 1 (launch reports the error)
            raise RuntimeError(f"gpi_ros: {event.action.name} exited with code {event.returncode}")
        finished.add(id(event.action))
        if len(finished) == len(plants):  # every plant ran its duration: end the launch (exit code 0)
            return [LogInfo(msg="gpi_ros: the run is over"), EmitEvent(event=Shutdown(reason="run finished"))]
        return None

    actions += [RegisterEventHandler(OnProcessExit(target_action=plant, on_exit=on_plant_exit)) for plant in plants]
    return actions


def _on_schedule_exit(event, _context):
    """A run without its scheduled damage is not the experiment: stop it (launch exit code 1)."""
    if event.returncode != 0:
        raise RuntimeError(f"gpi_ros: scheduling the scenario's events failed (exit code {event.returncode})")
    return None
