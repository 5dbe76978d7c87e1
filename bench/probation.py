"""The cost and the outcome of every pooled test (a detection while an update is on probation).

A detection within one window of an update is checked by a pooled fit before it is called a
change (docs/algorithm.md, rule 1b; ``_withdraw_if_extrapolated`` of the GPI and off-policy
learners). That check runs on the learner's decision path, so its cost counts like an update's.
This script runs the suite plants' ``gpi`` and ``offpolicy`` entries offline (the same runs as
bench/suite.py), times every pooled test and prints one row per test: plant, learner, L, time,
cost, withdrawn or restarted. A plant with no detection on probation prints no row.

Usage: OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/probation.py [--plants a,b]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import yaml

from gpi_ros.core.gpi import GpiLearner
from gpi_ros.core.offpolicy import OffPolicyLearner
from gpi_ros.core.runner import simulate
from gpi_ros.core.scenario import build_controller, parse_scenario

SUITE = Path(__file__).resolve().parents[1] / "config" / "suite"


def timed_checks(records: list) -> None:
    """Wrap both learners' pooled test so that each call appends ``(L, t, seconds, withdrawn)``."""
    for cls in (GpiLearner, OffPolicyLearner):
        original = cls._withdraw_if_extrapolated

        def wrapped(self, t, residual, _original=original):
            start = time.perf_counter()
            event, note = _original(self, t, residual)
            records.append((self.L, t, time.perf_counter() - start, event is not None))
            return event, note

        cls._withdraw_if_extrapolated = wrapped


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", default="", help="comma-separated plant names (file stems); default: all")
    args = parser.parse_args()
    names = [n for n in args.plants.split(",") if n] or sorted(p.stem for p in SUITE.glob("*.yaml"))
    records: list = []
    timed_checks(records)
    print("| plant | learner | L | t (s) | pooled test | outcome |")
    print("|---|---|---|---|---|---|")
    costs = []
    for name in names:
        data = yaml.safe_load((SUITE / f"{name}.yaml").read_text())
        for learner in ("gpi", "offpolicy"):
            done = len(records)
            scenario = parse_scenario(dict(data, controllers={learner: data["controllers"][learner]}))
            simulate(scenario, build_controller(scenario.controller(learner), scenario), name=learner)
            for L, t, seconds, withdrawn in records[done:]:
                costs.append(seconds)
                print(f"| {name} | {learner} | {L} | {t:.2f} | {seconds * 1e3:.2f} ms | "
                      f"{'withdrawn' if withdrawn else 'restart'} |", flush=True)
    if costs:
        print(f"\n{len(costs)} pooled tests, largest {max(costs) * 1e3:.2f} ms")
    else:
        print("\nno detection on probation")


if __name__ == "__main__":
    main()
