"""When a recorded realtime run missed its periods: start-up, scenario events, or a periodic grid.

Usage::

    .venv/bin/python bench/miss_times.py [BAG] [--grid MS] [--topic /gpi/state]

(default BAG: ``runs/demo/bag``, the output of ``make demo``). Reads the plant's state stream
(``PlantState.missed_periods`` is cumulative) and prints, per plant, how many periods were missed
in the first 0.2 s, within 0.2 s after each change of the plant parameters (``revision``: the
scenario's damage events), and elsewhere; for the rest, the histogram of their phase on a
``--grid`` ms grid (default 50) in 5 ms bins: misses that pile up in one or two bins come from
something periodic, not from the machine's random stalls (docs/benchmarks.md, "Miss classes").
Exit code 0 whatever the numbers (1 if the bag cannot be read).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError

WINDOW_S = 0.2


def miss_times(bag: Path, topic: str | None = None) -> dict[str, dict]:
    """Per state topic: sample times (s), the times of the missed periods and of parameter changes."""
    out: dict[str, dict] = {}
    with AnyReader([bag]) as reader:
        topics = sorted({c.topic for c in reader.connections if c.msgtype.endswith("/PlantState")})
        for name in ([topic] if topic else topics):
            conns = [c for c in reader.connections if c.topic == name]
            t, missed, revision = [], [], []
            for conn, _, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                t.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
                missed.append(msg.missed_periods)
                revision.append(msg.revision)
            t, missed, revision = np.asarray(t), np.asarray(missed), np.asarray(revision)
            if t.size < 2:
                continue
            out[name] = {"t": t, "missed_at": t[1:][np.diff(missed) > 0], "events": t[1:][np.diff(revision) != 0]}
    return out


def classify(missed_at: np.ndarray, events: np.ndarray, grid_ms: float) -> dict:
    """Counts in the first WINDOW_S, after each event, elsewhere, and the phase histogram of the rest."""
    start = missed_at < WINDOW_S
    after = np.zeros_like(start)
    for e in events:
        after |= (missed_at >= e) & (missed_at < e + WINDOW_S)
    rest = missed_at[~start & ~after]
    bins = np.round(rest * 1000.0, 6) % grid_ms // 5 * 5
    values, counts = np.unique(bins, return_counts=True)
    return {"start": int(start.sum()), "after_events": int(after.sum()), "elsewhere": int(rest.size),
            "phase_ms": dict(zip((float(v) for v in values), (int(c) for c in counts)))}


def main(argv: list[str] | None = None) -> int:
    """Print the classification of every plant's missed periods."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag", nargs="?", type=Path, default=Path("runs/demo/bag"), help="rosbag2 folder")
    parser.add_argument("--grid", type=float, default=50.0, metavar="MS", help="period of the phase grid (ms)")
    parser.add_argument("--topic", help="one state topic (default: every PlantState topic)")
    args = parser.parse_args(argv)
    if not args.bag.exists():
        print(f"miss_times: no bag at {args.bag} (run make demo first, or name a bag)")
        return 0
    try:
        found = miss_times(args.bag, args.topic)
    except (OSError, AnyReaderError) as exc:
        print(f"miss_times: cannot read {args.bag}: {exc}", file=sys.stderr)
        return 1
    for name, data in found.items():
        c = classify(data["missed_at"], data["events"], args.grid)
        phases = ", ".join(f"{p:g} ms: {n}" for p, n in sorted(c["phase_ms"].items(), key=lambda kv: -kv[1]))
        print(f"{name}: {data['missed_at'].size} missed of {data['t'].size - 1} periods; {c['start']} in the first "
              f"{WINDOW_S:g} s, {c['after_events']} within {WINDOW_S:g} s after a parameter change "
              f"(at {', '.join(f'{e:g} s' for e in data['events']) or 'none'}), {c['elsewhere']} elsewhere; "
              f"their phase on a {args.grid:g} ms grid: {phases or '-'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
