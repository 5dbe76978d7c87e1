"""``make demo`` at several control rates, interleaved, each run with the C watch alongside.

Usage::

    ROS_DOMAIN_ID=<id> .venv/bin/python bench/demo_rates.py [--rates 100,200] [--runs 3] [--out DIR]

Each run is ``gpi-ros demo --rate R`` (GPI and LQR side by side in real time, the recorder, the
analysis), exactly what ``make demo`` runs but for the rate; the rates alternate so that the
machine's state of the hour falls on all of them alike. Alongside every run a
:class:`cfloor.Watch` (a C loop sleeping to each tick under SCHED_FIFO 99) lists the machine's
own stalls. Printed per run and plant: missed periods (from the plant's ``stats_file``), how many
of them a stall of the watch overlaps, the every-answer latency p99 / max, and the watch's late
ticks; then one line per rate: the worst run's missed share against goal 2's 0.1 %.

Nothing here is a test: it prints numbers; the exit code is 0 unless a demo failed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import cfloor

ROOT = Path(__file__).resolve().parent.parent
GOAL_PCT = 0.1  # issue 11 goal 2: missed periods of every plant of make demo


def run_demo(rate: float, out: Path) -> dict:
    """One ``gpi-ros demo --rate rate -o out`` with the watch; the per-plant figures."""
    watch = cfloor.Watch(rate)
    done = subprocess.run([str(ROOT / ".venv" / "bin" / "gpi-ros"), "demo", "--rate", f"{rate:g}", "-o", str(out)],
                          capture_output=True, text=True, cwd=ROOT)
    floor = watch.result()
    if done.returncode != 0:
        raise SystemExit(f"gpi-ros demo --rate {rate:g} failed ({done.returncode}):\n{done.stdout[-3000:]}"
                         f"\n{done.stderr[-3000:]}")
    plants = {}
    for path in sorted(out.glob("stats_*.json")):
        stats = json.loads(path.read_text())
        plants[path.stem.removeprefix("stats_")] = {
            "periods": stats["samples"], "missed": stats["missed_periods"],
            "in_watch_stalls": cfloor.during(stats["missed_windows"], floor),
            "answer_p99_us": stats["answer_latency_us"]["p99"], "answer_max_us": stats["answer_latency_us"]["max"]}
    return {"rate": rate, "plants": plants, "watch_late": floor["late_over_threshold"], "watch_ticks": floor["ticks"],
            "watch_max_us": floor["late_max_us"], "watch_fifo": floor["fifo"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rates", default="100,200", help="comma-separated control rates (Hz)")
    parser.add_argument("--runs", type=int, default=3, help="runs per rate (interleaved)")
    parser.add_argument("--out", type=Path, default=None, help="where the demos' run directories go (default: a "
                        "temporary directory)")
    args = parser.parse_args(argv)
    if "ROS_DOMAIN_ID" not in os.environ:
        parser.error("set ROS_DOMAIN_ID (a domain of this run's own)")
    rates = [float(r) for r in args.rates.split(",")]
    out = args.out or Path(tempfile.mkdtemp(prefix="demo_rates_"))
    results = []
    for k in range(args.runs):
        for rate in rates:
            print(f"[run {k + 1}/{args.runs}] gpi-ros demo --rate {rate:g} ...", file=sys.stderr, flush=True)
            results.append(run_demo(rate, out / f"run{k + 1}_{rate:g}Hz"))
    print("| rate | run | plant | missed | of periods | missed % | in watch stalls | answer p99 | answer max "
          "| watch late ticks (max) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for k, result in enumerate(results):
        for name, p in result["plants"].items():
            print(f"| {result['rate']:g} Hz | {k // len(rates) + 1} | /{name} | {p['missed']} | {p['periods']} | "
                  f"{100 * p['missed'] / max(p['periods'], 1):.3f} % | {p['in_watch_stalls']} | "
                  f"{p['answer_p99_us'] / 1000:.2f} ms | {p['answer_max_us'] / 1000:.2f} ms | "
                  f"{result['watch_late']} of {result['watch_ticks']} ({result['watch_max_us'] / 1000:.1f} ms"
                  f"{'' if result['watch_fifo'] else ', no SCHED_FIFO'}) |")
    print()
    for rate in rates:
        shares = [100 * p["missed"] / max(p["periods"], 1) for r in results if r["rate"] == rate
                  for p in r["plants"].values()]
        worst = max(shares)
        print(f"{rate:g} Hz: worst plant of {len(shares) // 2 if shares else 0} runs {worst:.3f} % missed "
              f"({'meets' if worst <= GOAL_PCT else 'misses'} goal 2's <= {GOAL_PCT:g} %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
