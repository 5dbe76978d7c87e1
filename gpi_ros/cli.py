"""``gpi-ros``: the project's command line (pip-only stand-ins for ros2cli included).

Subcommands import what they need lazily, so ``gpi-ros sim`` never loads rclpy.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gpi_ros.core.errors import ConfigError, GpiRosError


#: Real-time rate of ``gpi-ros demo`` (Hz): GPI and LQR side by side with the recorder hold it on
#: this 2-core machine (README "Real time on this machine"); the plant's fastest mode is ~0.9 Hz.
DEMO_RATE_HZ = 100.0
#: SCHED_FIFO priority of the demo's node processes (0: off): on a machine shared with other work
#: the stack then runs ahead of it (docs/benchmarks.md: 3.1 % instead of 47 % missed at 1 kHz
#: under the same load). The recorder keeps normal scheduling.
DEMO_SCHED_FIFO = 50


def _cmd_sim(args: argparse.Namespace) -> int:
    from gpi_ros.core.metrics import phases_from_scenario, summarize
    from gpi_ros.core.runner import run_scenario, stderr_progress
    from gpi_ros.report import format_table, write_summary, write_trajectories

    scenario = _load_scenario(args)
    names = args.controllers.split(",") if args.controllers else None
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    out.mkdir(parents=True, exist_ok=True)
    trajs = run_scenario(scenario, names=names, chunked=not args.per_sample,
                         progress=None if args.quiet else stderr_progress)
    summary = summarize(scenario, trajs)
    write_summary(summary, out / "summary.json")
    write_trajectories(trajs, out / "trajectories.npz")
    written = [out / "summary.json", out / "trajectories.npz"]
    if not args.no_figures:
        from gpi_ros.figures import plot_all

        if not args.quiet:
            print("drawing figures", file=sys.stderr, flush=True)
        written += plot_all(list(trajs.values()), phases_from_scenario(scenario), scenario.Q, scenario.R, out)
    print(format_table(summary))
    if not args.quiet:
        print("wrote " + ", ".join(str(p) for p in written), file=sys.stderr)
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    import os

    from gpi_ros.process import describe_dds, node_command, ros_environment

    command = node_command(args.node, args=args.node_args)
    env = ros_environment()
    print(f"gpi-ros run {args.node}: {describe_dds(env)}", file=sys.stderr, flush=True)
    os.execve(command[0], command, env)
    return 0  # not reached


def _load_scenario(args: argparse.Namespace):
    """The scenario file, with ``--rate`` (when given) as its control rate."""
    from gpi_ros.core.scenario import load_scenario, parse_scenario

    scenario = load_scenario(args.scenario)
    rate = getattr(args, "rate", None)
    if rate is not None:
        if not rate > 0:
            raise ConfigError("rate", f"expected a positive rate in Hz, got {rate!r}")
        scenario = parse_scenario({**scenario.source, "rate_hz": float(rate)})
    return scenario


def _scenario_stack(args: argparse.Namespace, clock_mode: str, extra_subscribers: int):
    from gpi_ros.stack import build_stack

    scenario = _load_scenario(args)
    controllers = args.controllers.split(",") if args.controllers else None
    stack = build_stack(scenario, layout=args.layout, clock_mode=clock_mode, controllers=controllers,
                        namespace=args.namespace, select=args.select, extra_subscribers=extra_subscribers)
    for text in stack.override(args.param or []):
        print(f"gpi-ros: note: --param {text}: not among the parameters the stack sets (a node default, "
              "or a name the node does not declare and ignores)", file=sys.stderr)
    durations = [float(spec.parameters.get("duration", 0.0)) for spec in stack.nodes if spec.executable == "plant_sim"]
    shorter = min((d for d in durations if d > 0.0), default=scenario.duration)  # (0: until stopped)
    if shorter < scenario.duration:  # e.g. --param plant_sim:duration=10
        late = [f"{ev.t:g} s" for ev in scenario.events if ev.t >= shorter]
        print(f"gpi-ros: note: the plants run {shorter:g} s (--param), not the scenario's {scenario.duration:g} s"
              + (f": its events at {', '.join(late)} will not happen" if late else "")
              + "; progress and the analysis still count the scenario's duration", file=sys.stderr)
    return stack


def _cmd_params(args: argparse.Namespace) -> int:
    stack = _scenario_stack(args, args.clock_mode, 0)
    if args.output == "-":
        import yaml

        print(yaml.safe_dump(stack.params_document(), sort_keys=False, default_flow_style=None), end="")
    else:
        stack.write_params(Path(args.output))
    return 0


def _use_sched_fifo(priority: int | None) -> None:
    """``--sched-fifo``: the node processes started from here run under SCHED_FIFO at ``priority``
    (``GPI_ROS_SCHED_FIFO``, :mod:`gpi_ros.nodes.sched`; 0 or None: normal scheduling)."""
    import os

    from gpi_ros.nodes.sched import SCHED_FIFO_ENV

    if priority:
        os.environ[SCHED_FIFO_ENV] = str(int(priority))
    elif priority == 0:
        os.environ.pop(SCHED_FIFO_ENV, None)


def _processes(args: argparse.Namespace) -> str:
    """The launcher's process layout from ``--separate`` / ``--per-plant`` (default: one process)."""
    return "per_node" if args.separate else "per_plant" if args.per_plant else "one"


#: Real-time rates from which one process for every node is worth a note (docs/benchmarks.md, miss class 4)
COMPOSED_NOTE_HZ = 500.0


def layout_note(stack, processes: str) -> str | None:
    """The note printed before a real-time run at ``COMPOSED_NOTE_HZ`` or more with a plant and a
    learner (``gpi_controller``) in one process (``one`` or ``per_plant``): the learner's decisions
    then run on the plant's interpreter, whose GIL the plant loop needs at its tick; None otherwise."""
    rate_hz = stack.scenario.rate_hz
    learns = any(spec.executable == "gpi_controller" for spec in stack.nodes)
    if stack.clock_mode != "realtime" or rate_hz < COMPOSED_NOTE_HZ or processes == "per_node" or not learns:
        return None
    return (f"note: real time at {rate_hz:g} Hz with each plant and its learner in one process: the learner's "
            "decisions (at its sub-interval ends) run on the plant's Python interpreter and can delay the plant's "
            "next tick; at 1 kHz --separate (one process per node) met the goals on late answers more often on "
            "a 2-core machine (docs/benchmarks.md, miss class 4)")


def _print_layout_note(stack, processes: str) -> None:
    note = layout_note(stack, processes)
    if note:
        print(note, file=sys.stderr)


def _add_process_options(parser: argparse.ArgumentParser, default: str) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--separate", action="store_true", help=f"one process per node (default: {default})")
    group.add_argument("--per-plant", action="store_true",
                       help="one process per plant holding the plant and its controllers (a component container "
                            "per structure: the pairs run on different cores)")


def _cmd_launch(args: argparse.Namespace) -> int:
    from gpi_ros.launcher import default_run_dir, launch

    clock_mode = "lockstep" if args.fast else args.clock_mode
    if args.rate is None and clock_mode == "realtime":
        args.rate = DEMO_RATE_HZ
    stack = _scenario_stack(args, clock_mode, 0 if args.no_record else 1)
    _use_sched_fifo(args.sched_fifo)
    run_dir = Path(args.out) if args.out else default_run_dir(stack.scenario.name)
    print(f"launching {len(stack.nodes)} nodes ({stack.layout}, {stack.clock_mode} at {stack.scenario.rate_hz:g} Hz) "
          f"into {run_dir}", file=sys.stderr)
    _print_layout_note(stack, _processes(args))
    result = launch(stack, run_dir, record=not args.no_record, processes=_processes(args), executor_kind=args.executor)
    print(f"finished in {result.wall_time:.1f} s", file=sys.stderr)
    for line in result.missed_warnings() + result.recording_warnings():
        print(line, file=sys.stderr)
    if result.bag is not None:
        print(f"recording: {result.bag}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from gpi_ros.analysis import analyze, format_tables, missed_warnings
    from gpi_ros.core.metrics import summarize
    from gpi_ros.core.runner import run_scenario
    from gpi_ros.launcher import PROCESS_LAYOUTS, launch

    args.layout, args.namespace, args.select = "side_by_side", "/plant", None
    if args.rate is None and not args.fast:
        args.rate = DEMO_RATE_HZ
    stack = _scenario_stack(args, "lockstep" if args.fast else "realtime", 1)
    _use_sched_fifo(args.sched_fifo if not args.fast else 0)
    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        import shutil

        shutil.rmtree(out)
    print(f"demo: {stack.scenario.name} through ROS 2 ({', '.join(stack.controllers)} side by side, "
          f"{stack.clock_mode}, {PROCESS_LAYOUTS[_processes(args)]}), "
          f"output in {out}", file=sys.stderr)
    _print_layout_note(stack, _processes(args))
    result = launch(stack, out, processes=_processes(args))
    print(f"run finished in {result.wall_time:.1f} s wall; analysing {result.bag}", file=sys.stderr)
    summary = analyze([result.bag], out / "analysis")
    offline = summarize(stack.scenario, run_scenario(stack.scenario, names=list(stack.controllers)))
    rate = f"{stack.scenario.rate_hz:g} Hz"
    print(f"\n{stack.scenario.name} through ROS 2 ({stack.clock_mode}, {rate}): cost J per phase, recorded in "
          f"{result.bag}\n")
    print(format_tables(summary))
    print(f"\nthe same scenario offline (gpi-ros sim {args.scenario}{'' if args.rate is None else f' --rate {args.rate:g}'}"
          f", {rate}, no ROS):\n")
    print(comparison_table(summary, offline))
    warnings = missed_warnings(summary) + result.recording_warnings()
    for line in warnings:
        print(line, file=sys.stderr)
    print(f"\nfigures and summary.md in {out / 'analysis'}")
    return 0


def comparison_table(ros: dict, offline: dict) -> str:
    """J per phase through ROS next to the offline runner's, with the relative difference."""
    rows = [["controller", "phase", "J through ROS", "J offline", "difference"]]
    for name, block in ros["controllers"].items():
        ref = offline["controllers"].get(name)
        if ref is None:
            continue
        for mine, theirs in zip(block["J_phases"], ref["J_phases"]):
            diff = (mine["J"] - theirs["J"]) / theirs["J"] if theirs["J"] else float("nan")
            rows.append([name, f"[{theirs['start']:g},{theirs['end']:g}]", f"{mine['J']:.4g}", f"{theirs['J']:.4g}",
                         f"{100 * diff:+.2f} %"])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _cmd_schedule(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from gpi_ros.core.scenario import load_scenario
    from gpi_ros.launcher import schedule_events
    from gpi_ros.process import local_ros_defaults

    scenario = load_scenario(args.scenario)
    local_ros_defaults()
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("gpi_ros_schedule", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        answers = schedule_events(executor, node, scenario, [ns if ns.startswith("/") else "/" + ns
                                                             for ns in args.ns], progress=False, timeout=args.timeout)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    print("\n".join(answers) if answers else f"{args.scenario}: no events to schedule")
    return 0


def _service_call(args: argparse.Namespace, srv_type, service: str, request) -> int:
    from gpi_ros.services import ServiceUnavailable, one_shot_call, service_name

    name = service_name(args.ns, service)
    try:
        reply = one_shot_call(srv_type, name, request, timeout=args.timeout)
    except ServiceUnavailable as exc:
        print(f"gpi-ros {args.command}: {exc}", file=sys.stderr)
        return 3
    ok = getattr(reply, "success", getattr(reply, "ok", False))
    print(f"{name}: {'ok' if ok else 'refused'}: {reply.message}")
    return 0 if ok else 1


def _cmd_damage(args: argparse.Namespace) -> int:
    from gpi_ros.services import parse_assignments
    from gpi_ros_interfaces.srv import InjectDamage

    updates = parse_assignments(args.assignments)
    request = InjectDamage.Request(names=list(updates), values=list(updates.values()), reset_state=args.reset,
                                   x0=[float(v) for v in args.x0] if args.x0 else [], at_time=args.at)
    return _service_call(args, InjectDamage, "inject_damage", request)


def _cmd_switch(args: argparse.Namespace) -> int:
    from gpi_ros_interfaces.srv import SelectController

    return _service_call(args, SelectController, "select_controller", SelectController.Request(name=args.name))


def _cmd_reset(args: argparse.Namespace) -> int:
    from gpi_ros_interfaces.srv import ResetPlant

    request = ResetPlant.Request(x0=[float(v) for v in args.x0] if args.x0 else [],
                                 restore_parameters=args.restore)
    return _service_call(args, ResetPlant, "reset", request)



def _add_stack_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario YAML, e.g. config/paper.yaml")
    parser.add_argument("--controllers", help="comma-separated subset of the scenario's controllers")
    parser.add_argument("--layout", choices=("side_by_side", "shared"), default="side_by_side",
                        help="one plant per controller (default) or one plant shared by all controllers")
    parser.add_argument("--namespace", default="/plant", help="plant namespace of the shared layout")
    parser.add_argument("--select", help="shared layout: controller selected at start (default: the first)")
    _add_param_option(parser)


def _add_param_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--param", "-p", action="append", metavar="[EXECUTABLE:]NAME=VALUE",
                        help="set a node parameter, e.g. gpi_controller:qos.state_depth=1 (repeatable)")


def _add_service_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ns", default="/plant", help="namespace of the plant_sim node (default /plant)")
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the service")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``gpi-ros`` (one sub-parser per subcommand)."""
    parser = argparse.ArgumentParser(prog="gpi-ros", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("sim", help="run a scenario offline (no ROS) and write summary, trajectories, figures")
    sim.add_argument("scenario", help="scenario YAML, e.g. config/paper.yaml")
    sim.add_argument("--out", "-o", default=None, help="output directory (default runs/<scenario name>)")
    sim.add_argument("--rate", type=float, default=None, metavar="HZ", help="control rate (default: the scenario's)")
    sim.add_argument("--controllers", help="comma-separated subset of the scenario's controllers")
    sim.add_argument("--per-sample", action="store_true",
                     help="step sample by sample instead of vectorized blocks (same result, slower)")
    sim.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sim.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    sim.set_defaults(func=_cmd_sim)

    run = sub.add_parser("run", help="run one node (pip-only 'ros2 run gpi_ros NODE'); pass --ros-args ...")
    run.add_argument("node", choices=("plant_sim", "gpi_controller", "lqr_controller", "recorder"))
    run.add_argument("node_args", nargs=argparse.REMAINDER, help="arguments for the node, e.g. --ros-args -p ...")
    run.set_defaults(func=_cmd_run)

    launch = sub.add_parser("launch", help="run a scenario through the ROS 2 nodes (pip-only 'ros2 launch')")
    _add_stack_options(launch)
    launch.add_argument("--clock-mode", choices=("realtime", "lockstep"), default="realtime")
    launch.add_argument("--fast", action="store_true", help="lockstep: deterministic, as fast as possible")
    launch.add_argument("--rate", type=float, default=None, metavar="HZ",
                        help=f"control rate (default: {DEMO_RATE_HZ:g} Hz in real time, as gpi-ros demo and "
                             "paper.launch.py: the rate this 2-core machine holds side by side with the recorder; "
                             "the scenario's in lockstep)")
    launch.add_argument("--sched-fifo", type=int, default=None, metavar="PRIO",
                        help="run the node processes under SCHED_FIFO at PRIO (1-99; needs root or CAP_SYS_NICE; "
                             "default: GPI_ROS_SCHED_FIFO, else normal scheduling)")
    launch.add_argument("--out", "-o", help="run directory (default runs/<scenario>-<time>)")
    launch.add_argument("--no-record", action="store_true", help="do not record a bag")
    _add_process_options(launch, "all nodes in one process on one executor (the default, the fastest measured "
                                 "for one or two pairs: docs/benchmarks.md)")
    launch.add_argument("--executor", choices=("events", "single"), help="rclpy executor of the nodes "
                        "(default: events)")
    launch.set_defaults(func=_cmd_launch)

    demo = sub.add_parser("demo", help="the paper experiment through ROS 2: run, record, analyse, print J")
    demo.add_argument("scenario", nargs="?", default="config/paper.yaml", help="scenario (default config/paper.yaml)")
    demo.add_argument("--controllers", default="gpi,lqr", help="controllers side by side (default gpi,lqr)")
    demo.add_argument("--fast", action="store_true", help="lockstep instead of real time")
    _add_process_options(demo, "all nodes in one process, the recorder in another")
    demo.add_argument("--rate", type=float, default=None, metavar="HZ",
                      help=f"control rate (default {DEMO_RATE_HZ:g} Hz in real time: the rate this 2-core machine "
                           "holds with margin side by side with the recorder (ros2_control's default), README "
                           "'Real time'; --fast: the scenario's)")
    demo.add_argument("--sched-fifo", type=int, default=DEMO_SCHED_FIFO, metavar="PRIO",
                      help=f"real time: the node processes run under SCHED_FIFO at PRIO (default {DEMO_SCHED_FIFO}; "
                           "0: normal scheduling; refused without root or CAP_SYS_NICE, with a warning)")
    demo.add_argument("--out", "-o", default="runs/demo", help="output directory (default runs/demo)")
    _add_param_option(demo)
    demo.set_defaults(func=_cmd_demo)

    params = sub.add_parser("params", help="write the ROS 2 parameter file of a scenario's nodes")
    _add_stack_options(params)
    params.add_argument("--clock-mode", choices=("realtime", "lockstep"), default="realtime")
    params.add_argument("--output", "-o", default="-", help="file to write (default: stdout)")
    params.set_defaults(func=_cmd_params)

    damage = sub.add_parser("damage", help="inject damage: change plant parameters (e.g. k3=0.3)")
    damage.add_argument("assignments", nargs="+", metavar="NAME=VALUE")
    damage.add_argument("--reset", action="store_true", help="also reset the state (to x0 or --x0)")
    damage.add_argument("--x0", nargs="+", type=float, help="state to reset to")
    damage.add_argument("--at", type=float, default=0.0, help="simulation time to apply it (default: next period)")
    _add_service_options(damage)
    damage.set_defaults(func=_cmd_damage)

    switch = sub.add_parser("switch", help="select the controller that drives the plant")
    switch.add_argument("name", help='controller name (ForceCommand.source), "" for none')
    _add_service_options(switch)
    switch.set_defaults(func=_cmd_switch)

    reset = sub.add_parser("reset", help="reset the plant state (and optionally its parameters)")
    reset.add_argument("--x0", nargs="+", type=float, help="state to reset to (default: configured x0)")
    reset.add_argument("--restore", action="store_true", help="also restore the nominal parameters")
    _add_service_options(reset)
    reset.set_defaults(func=_cmd_reset)

    schedule = sub.add_parser("schedule", help="schedule a scenario's events (damage) on running plants "
                              "through their inject_damage service (what gpi-ros launch and paper.launch.py do)")
    schedule.add_argument("scenario", help="scenario YAML whose events to schedule")
    schedule.add_argument("--ns", action="append", required=True, help="plant namespace (repeatable)")
    schedule.add_argument("--timeout", type=float, default=20.0, help="seconds to wait for each plant's service")
    schedule.set_defaults(func=_cmd_schedule)

    # listed for --help; main() hands their arguments to the modules before parsing
    sub.add_parser("record", help="record topics into a rosbag2 (MCAP) folder (gpi-ros record --help)")
    sub.add_parser("analyze", help="figures and summary from one or more bags (gpi-ros analyze --help)")
    return parser


PASS_THROUGH = {"record": "gpi_ros.nodes.recorder", "analyze": "gpi_ros.analysis"}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``gpi-ros`` console script."""
    from gpi_ros.ros_args import without_ros_args

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in PASS_THROUGH:  # these parse their own options (argparse REMAINDER cannot)
        import importlib

        return int(importlib.import_module(PASS_THROUGH[argv[0]]).main(argv[1:]) or 0)
    args = build_parser().parse_args(argv if argv and argv[0] == "run" else without_ros_args(argv))
    try:
        return int(args.func(args) or 0)
    except GpiRosError as exc:
        print(f"gpi-ros {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
