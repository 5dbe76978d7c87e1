"""Where a realtime run's late answers come from: every controller callback and state publish, stamped.

Usage::

    ROS_DOMAIN_ID=<id> .venv/bin/python bench/trace_callbacks.py [--layout composed|separate]
        [--rate 1000] [--seconds 30] [--sched-fifo 50] [--cpus plant_sim=0,gpi_controller=1] [--keep DIR]

Runs the stack of ``bench/realtime.py`` (one plant, the ``gpi`` entry of ``config/paper.yaml``)
with ``bench/site`` on ``PYTHONPATH``: its ``sitecustomize`` wraps, in every stack process, the
controller's state callback (entry, first command published, exit) and the plant's publish
(``CLOCK_MONOTONIC``, comparable across processes). Then, for every late answer the plant lists
(``late_answer_seqs``: the selected controller's first command arrived more than a period after
the state), it prints when the state reached the controller's callback, when the callback
published the answer and how long it ran, and sorts the late answers into: *state late* (the
callback began more than half a period after the publish), *answered late* (it published more
than half a period after), and *command late* (answered in time: the command took the rest of
the period on its way, or the plant took it late), with how many fall at a learner's sub-interval
end and how late the plant loop's next tick came (docs/benchmarks.md, miss classes 4 and 8). ``--cpus`` (separate layout) puts each named node
process on one CPU before it starts anything (``os.sched_setaffinity``; docs/benchmarks.md, class
5: run it with and without to compare). Exit code 0 whatever the numbers.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH))

import realtime  # noqa: E402  (bench/realtime.py: the same stack and launcher)
from gpi_ros.launcher import LaunchError, launch  # noqa: E402
from gpi_ros.nodes.sched import SCHED_FIFO_ENV  # noqa: E402

LAYOUTS = {"composed": "one", "separate": "per_node"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layout", choices=LAYOUTS, default="separate")
    parser.add_argument("--rate", type=float, default=1000.0, help="Hz (default 1000)")
    parser.add_argument("--seconds", type=float, default=30.0, help="run length (default 30)")
    parser.add_argument("--sched-fifo", type=int, default=50, metavar="PRIO", help="0: normal scheduling")
    parser.add_argument("--cpus", default="", metavar="NODE=CPU,...",
                        help="separate layout: pin node processes to CPUs, e.g. plant_sim=0,gpi_controller=1")
    parser.add_argument("--keep", type=Path, default=None, metavar="DIR", help="keep the run (stats, traces) in DIR")
    args = parser.parse_args(argv)
    subinterval = realtime.subinterval_seconds()
    if args.rate * subinterval < 1 or args.seconds <= 0:
        parser.error(f"expected --rate >= {1 / subinterval:g} Hz (one sample per sub-interval of the learner, "
                     f"{subinterval:g} s) and --seconds > 0")
    if args.cpus:
        usable = os.sched_getaffinity(0)
        for item in args.cpus.split(","):
            name, _, cpu = item.partition("=")
            if name.strip() not in ("plant_sim", "gpi_controller") or not cpu.strip().isdigit() or int(cpu) not in usable:
                parser.error(f"--cpus: expected NODE=CPU items with NODE plant_sim or gpi_controller and CPU one of "
                             f"{sorted(usable)}, got {item!r}")
        if args.layout != "separate":
            parser.error("--cpus places node processes: it needs --layout separate")
    run_dir = Path(tempfile.mkdtemp(prefix="gpi_trace_")) if args.keep is None else args.keep
    run_dir.mkdir(parents=True, exist_ok=True)
    trace_dir = run_dir / "trace"
    trace_dir.mkdir(exist_ok=True)
    setting = realtime.Setting("trace", rate_hz=args.rate, duration=args.seconds, processes=LAYOUTS[args.layout])
    stack, stats_files = realtime.make_stack(setting, run_dir)
    saved = {k: os.environ.get(k) for k in ("PYTHONPATH", "GPI_ROS_TRACE_DIR", "GPI_ROS_BENCH_CPUS", SCHED_FIFO_ENV)}
    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(BENCH / "site"), saved["PYTHONPATH"]]))
    os.environ["GPI_ROS_TRACE_DIR"] = str(trace_dir)
    os.environ.pop("GPI_ROS_BENCH_CPUS", None)  # (an inherited one would pin what the report calls free)
    os.environ.pop(SCHED_FIFO_ENV, None)
    if args.cpus:
        os.environ["GPI_ROS_BENCH_CPUS"] = args.cpus
    if args.sched_fifo:
        os.environ[SCHED_FIFO_ENV] = str(args.sched_fifo)
    try:
        launch(stack, run_dir / "stack", record=False, progress=False, processes=setting.processes,
               timeout=30.0 + 3.0 * args.seconds)
    except LaunchError as exc:
        print(f"trace_callbacks: the run failed (logs in {run_dir / 'stack'}): {exc}", file=sys.stderr)
        return 1
    finally:
        for key, value in saved.items():
            os.environ.pop(key, None) if value is None else os.environ.__setitem__(key, value)
    stats = json.loads(stats_files[0].read_text())
    print(report(stats, trace_dir, args, round(args.rate * subinterval)))
    print(f"\nrun directory (stats, traces): {run_dir}")
    return 0


def report(stats: dict, trace_dir: Path, args, per_subinterval: int) -> str:
    """The table of the late answers and their classes (``per_subinterval``: samples per sub-interval)."""
    published = {int(s): t for f in trace_dir.glob("publishes_*.npy") for s, t in np.load(f)}
    callbacks: dict[int, tuple[float, float, float]] = {}
    for f in trace_dir.glob("callbacks_*.npy"):
        for seq, entered, first, left in np.load(f):
            callbacks.setdefault(int(seq), (entered, first, left))
    period = 1.0 / args.rate
    late = [s for s in stats["late_answer_seqs"] if s > 0]  # (the plant's stats_file always lists them)
    classes: collections.Counter = collections.Counter()
    pinned = f", pinned {args.cpus}" if args.cpus else ""
    lines = [f"### {args.layout}, {args.rate:g} Hz, {args.seconds:g} s, SCHED_FIFO {args.sched_fifo or 'off'}{pinned}", "",
             f"missed {stats['missed_periods']} periods, {len(late)} late answers (sample 0 aside), latest answer "
             f"{stats['answer_latency_us']['max'] / 1e3:.2f} ms; callbacks traced: {len(callbacks)}", "",
             "| seq | sub-interval end | publish → callback µs | callback → answer µs | callback µs | next tick late µs "
             "| class |", "|---|---|---|---|---|---|---|"]
    for seq in late:
        at_end = realtime.near_subinterval_end(seq, per_subinterval)
        # the plant's next publish after the nominal period: how late the loop's tick after this sample came
        tick = (f"{(published[seq + 1] - published[seq] - period) * 1e6:.0f}"
                if seq in published and seq + 1 in published else "")
        if seq not in callbacks or seq not in published:  # learned from in a backlog, not answered itself
            kind = "not answered (backlog)"
            lines.append(f"| {seq} | {'yes' if at_end else ''} | | | | {tick} | {kind} |")
        else:
            entered, first, left = callbacks[seq]
            start = entered - published[seq]
            if not first:  # the callback sent nothing (e.g. an ignored sample)
                kind, answer = "no command from its callback", ""
            else:
                kind = ("state late" if start > period / 2 else "answered late" if first - published[seq] > period / 2
                        else "command late")
                answer = f"{(first - entered) * 1e6:.0f}"
            lines.append(f"| {seq} | {'yes' if at_end else ''} | {start * 1e6:.0f} | {answer} | "
                         f"{(left - entered) * 1e6:.0f} | {tick} | {kind} |")
        classes[(kind, at_end)] += 1
    lines += ["", "| class | at a sub-interval end | elsewhere |", "|---|---|---|"]
    for kind in ("state late", "answered late", "command late", "no command from its callback", "not answered (backlog)"):
        lines.append(f"| {kind} | {classes[(kind, True)]} | {classes[(kind, False)]} |")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
