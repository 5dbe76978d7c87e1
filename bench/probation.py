"""The cost and the outcome of every check of a detection (docs/algorithm.md, rule 1b).

A detection under a learner's newest estimate is checked before it is called a change: by the
dynamics check (gpi_ros.core.dynamics_check) and, where that does not decide and the update is on
probation, by the pooled value (``_withdraw_if_extrapolated`` of the GPI and off-policy learners).
That check runs on the learner's decision path, so its cost counts like an update's. This script runs
the suite plants' ``gpi`` and ``offpolicy`` entries offline (the same runs as bench/suite.py), times
every check and prints one row per check: plant, learner, L, time, cost (median of repeats on copies
of the learner, and the largest call), the test that decided, its floor measured in the same run and
the ratio to it, withdrawn or restarted. The floor: the median of as many solves of the deciding
test's shape on random data, ``numpy.linalg.svd`` of the update's rows x the dynamics class's
columns (the dynamics check), or ``least_squares`` of the pooled rows x unknowns (the pooled value;
also for a restart that nothing decided, whose check costs less). A plant with no detection under a
withdrawable estimate prints no row.

Usage: OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/probation.py [--plants a,b]
"""

from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path

import numpy as np
import yaml

from gpi_ros.core.gpi import GpiLearner
from gpi_ros.core.least_squares import least_squares
from gpi_ros.core.offpolicy import OffPolicyLearner
from gpi_ros.core.runner import simulate
from gpi_ros.core.scenario import build_controller, parse_scenario

SUITE = Path(__file__).resolve().parents[1] / "config" / "suite"


#: Repeats of each pooled test on copies of the learner as it was (the run's own call is the first).
REPEATS = 7


def timed_checks(records: list) -> None:
    """Wrap both learners' pooled test so that each call appends ``(L, t, median s, max s, floor s,
    withdrawn)``: the run's call and ``REPEATS - 1`` more on copies of the learner taken before it (the
    same inputs, warm caches), so that one cold or preempted call does not make the figure; the floor is
    the median of ``REPEATS`` least-squares solves of random data of the pooled rows' shape, timed
    right after."""
    for cls in (GpiLearner, OffPolicyLearner):
        original = cls._withdraw_if_extrapolated

        def wrapped(self, t, residual, _original=original):
            copies = [copy.deepcopy(self) for _ in range(REPEATS - 1)]
            seconds = []
            for learner in copies:
                start = time.perf_counter()
                _original(learner, t, residual)
                seconds.append(time.perf_counter() - start)
            start = time.perf_counter()
            event, note = _original(self, t, residual)
            seconds.append(time.perf_counter() - start)
            by = decided_by("" if event is None else event.reason, note)
            floor = dynamics_floor(self) if by == "dynamics" else pooled_floor(self)
            records.append((self.L, t, float(np.median(seconds)), max(seconds), floor, event is not None, by))
            return event, note

        cls._withdraw_if_extrapolated = wrapped


def decided_by(reason: str, note: str) -> str:
    """Which test decided, from the withdrawal's reason or the restart's note."""
    if "the plant did not change, the fit extrapolated" in reason or note.startswith("; the plant's increments changed"):
        return "dynamics"
    if "one value fits the update's rows" in reason or "no value fits its rows" in note:
        return "pooled value"
    return "none"


def _median_time(solve, *arrays) -> float:
    seconds = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        solve(*arrays)
        seconds.append(time.perf_counter() - start)
    return float(np.median(seconds))


def dynamics_floor(learner) -> float:
    """Median time of one ``numpy.linalg.svd`` of the update's rows x the largest class's columns."""
    rows = learner._stats if isinstance(learner, GpiLearner) else learner._rows
    check = learner._dynamics
    own = max(learner._pooled_span(rows.count) - learner._rows_after_update, 1)
    columns = check.p + (0 if check.B is not None else learner.n_inputs)
    Z = np.random.default_rng(0).standard_normal((own, columns))
    return _median_time(lambda A: np.linalg.svd(A, full_matrices=False), Z)


def pooled_floor(learner) -> float:
    """Median time of one ``least_squares`` solve of the pooled rows' shape (span x unknowns)."""
    rows = learner._stats if isinstance(learner, GpiLearner) else learner._rows
    unknowns = learner.L if isinstance(learner, GpiLearner) else learner._unknowns
    rng = np.random.default_rng(0)
    A = rng.standard_normal((learner._pooled_span(rows.count), unknowns))
    b = rng.standard_normal(A.shape[0])
    return _median_time(least_squares, A, b)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", default="", help="comma-separated plant names (file stems); default: all")
    args = parser.parse_args()
    names = [n for n in args.plants.split(",") if n] or sorted(p.stem for p in SUITE.glob("*.yaml"))
    records: list = []
    timed_checks(records)
    print(f"| plant | learner | L | t (s) | check, median of {REPEATS} | largest | decided by | floor: one solve | "
          "ratio | outcome |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    costs = []
    for name in names:
        data = yaml.safe_load((SUITE / f"{name}.yaml").read_text())
        for learner in ("gpi", "offpolicy"):
            done = len(records)
            scenario = parse_scenario(dict(data, controllers={learner: data["controllers"][learner]}))
            simulate(scenario, build_controller(scenario.controller(learner), scenario), name=learner)
            for L, t, median, largest, floor, withdrawn, by in records[done:]:
                costs.append((median, largest, median / floor))
                print(f"| {name} | {learner} | {L} | {t:.2f} | {median * 1e3:.2f} ms | {largest * 1e3:.2f} ms | {by} | "
                      f"{floor * 1e3:.2f} ms | {median / floor:.1f} | {'withdrawn' if withdrawn else 'restart'} |",
                      flush=True)
    if costs:
        print(f"\n{len(costs)} checks, largest median {max(c[0] for c in costs) * 1e3:.2f} ms, "
              f"largest single call {max(c[1] for c in costs) * 1e3:.2f} ms, largest ratio to its floor "
              f"{max(c[2] for c in costs):.1f}")
    else:
        print("\nno detection under a withdrawable estimate")


if __name__ == "__main__":
    main()
