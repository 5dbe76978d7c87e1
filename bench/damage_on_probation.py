"""Detection of a damage that comes while an update is on probation (docs/algorithm.md, rule 1b).

A detection within one window of an update is first checked by the pooled test, which may
withdraw the update instead of restarting. That is right for a fit that extrapolated and wrong
for a real change. This script measures the second case where it is hardest: for a suite plant
and a learner it runs the file's first phase without a change, takes the first updates of that
run and, for each, runs again with the plant's first change applied ``--after`` s after the
update (state not reset). One row per damage time: the update, the damage, the delay to the
first restart after it (goal 2: within 1 s) or "none in N s", and the withdrawals in between.

Usage (from the repository root)::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/damage_on_probation.py --plant duffing \\
        [--learners gpi,offpolicy] [--updates 5] [--after 0.05] [--horizon 6] [--search 40]

The change is the ``set`` of the file's first event (e.g. duffing: k3 3 -> 0.3 N/m), applied as a step
(a ramp in the file is not applied, and the header says so). Nothing here
is a test (test/test_withdrawal.py is); the exit code is 0 whatever the numbers are.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

from gpi_ros.core.events import RESTART, UPDATE, WITHDRAWN
from gpi_ros.core.runner import simulate
from gpi_ros.core.scenario import build_controller, parse_scenario

SUITE = Path(__file__).resolve().parents[1] / "config" / "suite"


def run(data: dict, learner: str, duration: float, events: list) -> list:
    """Events of ``learner`` on the plant of ``data`` for ``duration`` s with ``events``."""
    entry = dict(data, controllers={learner: data["controllers"][learner]}, duration=duration, events=events)
    scenario = parse_scenario(entry)
    return simulate(scenario, build_controller(scenario.controller(learner), scenario), name=learner).events


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default="duffing", help="suite plant (file stem of config/suite)")
    parser.add_argument("--learners", default="gpi,offpolicy")
    parser.add_argument("--updates", type=int, default=5, help="damage after each of the first N updates")
    parser.add_argument("--after", type=float, default=0.05, help="damage this long after the update (s)")
    parser.add_argument("--horizon", type=float, default=6.0, help="run this long after the damage (s)")
    parser.add_argument("--search", type=float, default=40.0, help="updates taken from the first S s")
    args = parser.parse_args()
    data = yaml.safe_load((SUITE / f"{args.plant}.yaml").read_text())
    if not data.get("events"):
        raise SystemExit(f"{args.plant}: the file has no event to apply as the damage")
    first = data["events"][0]
    change = {"set": dict(first["set"])}
    step = f" as a step (the file's {first['ramp']:g} s ramp is not applied)" if first.get("ramp") else ""
    print(f"{args.plant}: damage {change['set']}{step} {args.after:g} s after each update (no state reset)\n")
    print("| learner | update (s) | damage (s) | first restart after it | withdrawn in between |")
    print("|---|---|---|---|---|")
    for learner in [name for name in args.learners.split(",") if name]:
        updates = [e.t for e in run(data, learner, args.search, []) if e.kind == UPDATE][: args.updates]
        if not updates:
            print(f"| {learner} | no update in {args.search:g} s | | | |")
        for t_update in updates:
            t_damage = round(t_update + args.after, 6)
            events = [e for e in run(data, learner, t_damage + args.horizon, [dict(change, t=t_damage)])
                      if e.t > t_damage]
            restarts = [e.t for e in events if e.kind == RESTART]
            until = restarts[0] if restarts else float("inf")
            withdrawn = sum(1 for e in events if e.kind == WITHDRAWN and e.t <= until)
            delay = f"{restarts[0] - t_damage:.2f} s" if restarts else f"**none in {args.horizon:g} s**"
            print(f"| {learner} | {t_update:.2f} | {t_damage:.2f} | {delay} | {withdrawn} |", flush=True)


if __name__ == "__main__":
    main()
