"""``gpi-ros``: the project's command line (pip-only stand-ins for ros2cli included).

Subcommands import what they need lazily, so ``gpi-ros sim`` never loads rclpy.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gpi_ros.core.errors import GpiRosError


def _cmd_sim(args: argparse.Namespace) -> int:
    from gpi_ros.core.metrics import phases_from_scenario, summarize
    from gpi_ros.core.runner import run_scenario, stderr_progress
    from gpi_ros.core.scenario import load_scenario
    from gpi_ros.report import format_table, write_summary, write_trajectories

    scenario = load_scenario(args.scenario)
    names = args.controllers.split(",") if args.controllers else None
    out = Path(args.out)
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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``gpi-ros`` (one sub-parser per subcommand)."""
    parser = argparse.ArgumentParser(prog="gpi-ros", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("sim", help="run a scenario offline (no ROS) and write summary, trajectories, figures")
    sim.add_argument("scenario", help="scenario YAML, e.g. config/paper.yaml")
    sim.add_argument("--out", "-o", required=True, help="output directory")
    sim.add_argument("--controllers", help="comma-separated subset of the scenario's controllers")
    sim.add_argument("--per-sample", action="store_true",
                     help="step sample by sample instead of vectorized blocks (same result, slower)")
    sim.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sim.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    sim.set_defaults(func=_cmd_sim)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``gpi-ros`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except GpiRosError as exc:
        print(f"gpi-ros {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
