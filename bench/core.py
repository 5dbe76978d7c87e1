"""Offline benchmarks of the pure-numpy core: runner, learner updates, per-sample control path.

Run from the repository root::

    .venv/bin/python bench/core.py [--repeat N] [--json FILE] [--profile]

and read the markdown table it prints (``docs/benchmarks.md`` explains each row).
Every measurement uses the scenarios of ``config/paper.yaml`` and
``config/recommended.yaml`` (the seed paper's 60 s experiment at 1 kHz):

1. ``runner``: wall time of :func:`gpi_ros.core.runner.simulate` for one controller
   over the whole 60 s run (construction by ``build_controller`` not timed), after one
   untimed warm-up run; median and min over ``--repeat`` runs. Target 0.2 s.
2. ``update``: one window-end decision of a learner (``_decide``: rows from the stored
   statistics, least squares, checks), on a learner captured exactly at the decision
   of the run's first window; each call works on a fresh ``copy.deepcopy`` of it
   (the copy is not timed). Target 50 µs for the paper settings.
3. ``per sample``: ``observe(t, x, u)`` + ``act(t, x)`` per sample, the controller
   node's control path, replaying the recorded 60 s closed loop; and
   :meth:`plant_sim.simulator.PlantSimulator.step` (the plant node's period).

4. ``scale``: the same window-end decision against the problem size, on mass-spring chains of
   N = 2 ... 8 masses (n = 4 ... 16 states, L = 10 ... 136 quadratic features), force on the
   last mass, probing on all the time (Gaussian values of 0.1 N held 20 ms: broadband, so that
   every window excites all L quadratic directions), rows
   of ``h = 20 ms``: ``gpi`` with ``n = 2L`` sub-intervals (up to 20 sweeps, the default),
   ``offpolicy`` with ``n = 2(L + mn)`` (its default 30 policy iterations at most),
   ``adaptive_lqr`` (both models), all with their other defaults. The first update of each
   run (the first refusal if there is none in three windows) is timed (``--scale-calls``
   fresh copies, after an untimed pass of as many: the same calls timed right after the
   capture's simulation ran up to 1.4 x slower); its kind and the per-sample ``observe() + act()``
   median over the first second are listed too. A refused gpi/offpolicy window costs one fit (rows, least squares,
   checks: the refusal comes after the solve), an update ``sweeps`` (gpi) or ``iterations``
   (offpolicy) fits; the adaptive LQR's decision does not grow with the rows (RLS
   statistics), an update is one CARE. Target: one update at n = 12 (L = 78) within 2 ms.

5. ``suite update``: a real window-end update at n = 12, the first of the suite's 6-mass chain
   (config/suite/chain6_two_damages.yaml, the defaults: while the episode is unconfirmed the fit
   reads up to 4 windows of rows), with its floor measured in the same run: one
   ``numpy.linalg.lstsq`` of the shape the update solves (and of one window's), and one solve of
   the learners' own :func:`gpi_ros.core.least_squares.least_squares` (QR) of it. An update is
   ``sweeps`` (gpi) or ``iterations`` (offpolicy) such solves plus building their rows; since the
   R factors (:mod:`gpi_ros.core.row_factor`) each solve has ``2L + 1`` (gpi) or ``2L + mn`` rows,
   and the rows also print: the same update solving every row (factors off), the same update as the
   fits were at commit b81a74a (cond(Phi) from the singular values at every solve, the prepared rows
   merged with the open window at the decision), the same update folding the rows still pending when it
   reads them (the row factors at commit 1289bf1: since then they are stacked on the triangles, see
   gpi_ros/core/row_factor.py), the compressed solve's floor, the sub-interval
   ends of the window before the update (where the factors are folded and merged, and the early fits
   run while there is no estimate), and the sample that opened that window (the previous window's end:
   in the 6-mass chain's runs an early fit, itself an update, so it has the update's target).

Nothing here is a test: the script only prints numbers and PASS/FAIL against the
targets; its exit code is 0 whatever the numbers are.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import cProfile
import io
import json
import math
import os
import platform
import pstats
import statistics
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import yaml
import scipy

from machine import cpu_model  # noqa: E402  (bench/machine.py)
from gpi_ros.core.controllers import Controller
from gpi_ros.core.runner import Trajectory, simulate
from gpi_ros.core.least_squares import least_squares
from gpi_ros.core.scenario import Scenario, build_controller, load_scenario, parse_scenario
from plant_sim.simulator import PlantSimulator

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "config" / "paper.yaml"
RECOMMENDED = ROOT / "config" / "recommended.yaml"

RUNNER_TARGET_S = 0.2
UPDATE_TARGET_S = 50e-6
#: one update of a learner at n = 12 (L = 78) within 2 ms: real time at 1 kHz with a decision per window
SCALE_TARGET_S = 2e-3
SCALE_TARGET_N = 12
#: masses of the scale chains: n = 2N = 4 ... 16 states
SCALE_MASSES = (2, 3, 4, 5, 6, 7, 8)
#: sub-interval length (s) of the scale runs
SCALE_H = 0.02
#: decision calls timed per ``--repeat`` (each on a fresh copy of the captured learner)
UPDATE_CALLS_PER_REPEAT = 100
#: (config, controller) pairs of the runner rows; the off-policy learner has no target
RUNNER_CASES = [(PAPER, "gpi"), (PAPER, "gpi_paper"), (PAPER, "lqr"), (PAPER, "damping"),
                (PAPER, "offpolicy"), (RECOMMENDED, "gpi_windows"), (RECOMMENDED, "gpi")]
NOTES = {
    "a": "Target n/a: the learner probes (u = -Kx + e(t)): the off-policy entry of paper.yaml for 4 s "
         "after each of the two (re)starts, the defaults (recommended.yaml gpi) while they learn; the "
         "runner can roll the loop forward in vectorized blocks only while the controller is a fixed "
         "gain, so those samples go one by one through observe/act/plant.step.",
    "b": "Target applies to the paper settings (T = 6.6 s, n = 30, sweeps = 1); the previous recommended "
         "settings (config/recommended.yaml gpi_windows: T = 3.3 s, 20 sweeps, window ends only) are "
         "reported per update and per sweep without a target.",
    "c": "Worst case of those settings: the same window with sweep_tol = 0, so the "
         "sweeps run to the limit of 20 unless the weights stop moving exactly.",
    "d": "The whole observe() of the sample that closes the window: the last step's integrals, the "
         "change test, _decide and the start of the next window (no target; for comparison).",
    "e": "Over every sample of one replay of the 60 s run (resets included); max includes the "
         "window-end decisions.",
}


@dataclass
class Row:
    """One line of the table; times in seconds."""

    group: str
    what: str
    config: str
    controller: str
    median: float
    min: float
    mean: float
    p99: float
    max: float
    n: int
    target: float | None = None
    note: str = ""

    @property
    def result(self) -> str:
        """PASS/FAIL of the median against the target, ``n/a`` without one."""
        if self.target is None:
            return "n/a" if self.note == "a" else "–"
        return "PASS" if self.median <= self.target else "FAIL"


class BenchError(RuntimeError):
    """A benchmark's setup did not reproduce the run it measures (e.g. a different decision)."""


def main(argv: list[str] | None = None) -> int:
    """Run every benchmark, print the machine facts and the table; optionally write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="timed runs per runner row (default 7); "
                        f"the update rows time {UPDATE_CALLS_PER_REPEAT} x repeat calls")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the results as JSON")
    parser.add_argument("--scale-calls", type=int, default=30, metavar="N",
                        help="timed decisions per learner and size in the scale rows (default 30)")
    parser.add_argument("--only-scale", action="store_true", help="run the scale rows only")
    parser.add_argument("--profile", action="store_true",
                        help="print a cProfile of every row that misses its target (and of the n/a rows)")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    facts = machine_facts()
    scenarios = {path: load_scenario(path) for path in (PAPER, RECOMMENDED)}
    rows: list[Row] = []
    if not args.only_scale:
        for path, name in RUNNER_CASES:
            rows.append(bench_runner(scenarios[path], path, name, args.repeat))
        rows += bench_updates(scenarios, args.repeat)
        rows += bench_per_sample(scenarios)
    rows += bench_scale(args.scale_calls)
    rows += bench_suite_update(min(args.scale_calls, 10))
    facts["loadavg_end"] = _loadavg()
    print(format_facts(facts))
    print()
    print(format_table(rows))
    if args.profile:
        for row in rows:
            if row.result not in ("FAIL", "n/a") or row.group == "scale":
                continue
            scenario = scenarios[_path_of(row.config)]
            print()
            if row.group == "runner":
                print(profile_runner(scenario, row.controller))
            elif row.group == "update":
                print(profile_decide(scenario, row.controller, UPDATE_CALLS_PER_REPEAT * args.repeat))
    if args.json is not None:
        args.json.write_text(json.dumps({"machine": facts, "rows": [dict(asdict(r), result=r.result) for r in rows],
                                         "notes": NOTES}, indent=2) + "\n")
    return 0


# ------------------------------------------------------------------ benchmarks
def bench_runner(scenario: Scenario, path: Path, name: str, repeat: int) -> Row:
    """Wall time of ``simulate`` over the whole scenario for controller ``name`` (1.)."""
    spec = scenario.controller(name)
    simulate(scenario, build_controller(spec, scenario), name=name)  # warm-up (also fills the ZOH cache)
    times = []
    for _ in range(repeat):
        controller = build_controller(spec, scenario)
        start = time.perf_counter()
        simulate(scenario, controller, name=name)
        times.append(time.perf_counter() - start)
    probes = spec.type == "offpolicy" or controller.probing.config.available if hasattr(controller, "probing") else False
    return _row("runner", "simulate 60 s @ 1 kHz", path, name, times,
                target=None if probes else RUNNER_TARGET_S, note="a" if probes else "")


def bench_updates(scenarios: dict[Path, Scenario], repeat: int) -> list[Row]:
    """Window-end decisions of the learners at the first window of the run (2.)."""
    calls = UPDATE_CALLS_PER_REPEAT * repeat
    rows = []
    for path, name, target, note in [(PAPER, "gpi", UPDATE_TARGET_S, ""), (PAPER, "gpi_paper", UPDATE_TARGET_S, ""),
                                     (RECOMMENDED, "gpi_windows", None, "b"), (PAPER, "offpolicy", None, "")]:
        scenario = scenarios[path]
        capture = capture_first_decision(scenario, name)
        times, sweeps = time_decide(capture, calls)
        gpi = scenario.controller(name).type == "gpi"
        what = "update (_decide)" if gpi else "window-end solve (_decide)"
        if sweeps > 1:
            what += f", {sweeps} sweeps" if gpi else f", {sweeps} policy iterations"
        rows.append(_row("update", what, path, name, times, target=target, note=note))
        if sweeps > 1:
            per = [t / sweeps for t in times]
            rows.append(_row("update", "per sweep" if gpi else "per policy iteration", path, name, per))
        if path == RECOMMENDED:  # worst case: every sweep the config allows
            forced = replace(capture, at_decide=_with_config(capture.at_decide, sweep_tol=0.0))
            times, sweeps = time_decide(forced, calls, check=False)
            rows.append(_row("update", f"update (_decide), {sweeps} sweeps", path, name, times, note="c"))
            rows.append(_row("update", "per sweep", path, name, [t / sweeps for t in times]))
        if path == PAPER and name == "gpi":
            rows.append(_row("update", "window-closing observe()", path, name, time_closing_observe(capture, calls),
                             note="d"))
    return rows


def bench_per_sample(scenarios: dict[Path, Scenario]) -> list[Row]:
    """``observe`` + ``act`` per sample for the learners, ``PlantSimulator.step`` (3.)."""
    rows = []
    for path, name in [(PAPER, "gpi"), (RECOMMENDED, "gpi"), (PAPER, "offpolicy")]:
        times = replay_control_path(scenarios[path], name)
        rows.append(_row("per sample", "observe() + act()", path, name, times, note="e"))
    submit, step = replay_plant_simulator(scenarios[PAPER])
    rows.append(_row("per sample", "PlantSimulator.submit()", PAPER, "lqr", submit, note="e"))
    rows.append(_row("per sample", "PlantSimulator.step()", PAPER, "lqr", step, note="e"))
    return rows


def scale_scenario(masses: int) -> Scenario:
    """The scale benchmark's chain of ``masses`` masses with its four learner entries (4.)."""
    n, m = 2 * masses, 1
    L = n * (n + 1) // 2
    K0 = [[0.0] * (n - 1) + [1.0]]
    probing = {"kind": "random", "amplitude": 0.1, "duration": 0.0, "hold": 0.02, "seed": 1}
    n_gpi, n_off = 2 * L, 2 * (L + m * n)
    return parse_scenario({
        "name": f"chain{masses}", "duration": 3 * SCALE_H * n_off + 0.5, "rate_hz": 1000.0,
        "plant": {"type": "mass_spring", "masses": [1.0] * masses, "springs": [1.0] * (masses + 1)},
        "x0": [0.1] + [0.0] * (n - 1),
        "controllers": {
            "gpi": {"type": "gpi", "T": SCALE_H * n_gpi, "n": n_gpi, "probing": probing, "initial_gain": K0},
            "offpolicy": {"type": "offpolicy", "T": SCALE_H * n_off, "n": n_off, "probing": probing,
                          "initial_gain": K0},
            "adaptive_lqr": {"type": "adaptive_lqr", "probing": probing, "initial_gain": K0},
            "adaptive_lqr_b": {"type": "adaptive_lqr", "model": "A", "probing": probing, "initial_gain": K0},
        }})


def bench_scale(calls: int) -> list[Row]:
    """Window-end decision and per-sample cost against n = 4 ... 16 for every learner (4.)."""
    rows = []
    for masses in SCALE_MASSES:
        scenario = scale_scenario(masses)
        n = scenario.plant.n
        L = n * (n + 1) // 2
        for name in scenario.names():
            capture = capture_first_decision(scenario, name, kinds=("update", "rejected"), same_sweeps=False)
            time_decide(capture, calls, check=False)  # untimed, as in item 5 (right after the simulation: slower)
            times, sweeps = time_decide(capture, calls, check=False)
            per_sample = replay_control_path(scenario, name, seconds=1.0)
            label = f"{capture.kind}" + (f", {sweeps} sweeps/iterations" if sweeps > 1 else "")
            target = SCALE_TARGET_S if n == SCALE_TARGET_N else None
            row = Row(group="scale", what=f"window-end decision ({label}); per sample "
                      f"{_duration(statistics.median(per_sample), 'scale')}",
                      config=f"chain{masses}: n = {n}, L = {L}", controller=name,
                      median=statistics.median(times), min=min(times), mean=statistics.fmean(times),
                      p99=float(np.percentile(times, 99)), max=max(times), n=len(times), target=target)
            rows.append(row)
            print(f"scale: {row.config} {name}: {_duration(row.median, 'scale')} ({label})", file=sys.stderr,
                  flush=True)
    return rows


#: the config column of the suite-update rows
CHAIN6 = "chain6_two_damages: n = 12, L = 78"


def bench_suite_update(calls: int) -> list[Row]:
    """A real window-end update at n = 12 (L = 78): the first one of the suite's 6-mass chain with its
    `gpi` and `offpolicy` entries (the defaults; 4 windows of rows while the episode is unconfirmed),
    and its floor measured in the same run: one LAPACK least-squares solve (``numpy.linalg.lstsq``) of
    the shape that update solves, and of one window's (the scale rows)."""
    data = yaml.safe_load((ROOT / "config" / "suite" / "chain6_two_damages.yaml").read_text())
    data["controllers"] = {k: data["controllers"][k] for k in ("gpi", "offpolicy")}
    scenario = parse_scenario(data)
    rows = []
    rng = np.random.default_rng(0)
    for name in ("gpi", "offpolicy"):
        capture = capture_first_decision(scenario, name, kinds=("update",), same_sweeps=False)
        # an untimed pass first: right after the capture's simulation the same calls ran up to 1.4 x slower
        # (measured: 2.95 ms against 2.17 ms for its slower comparison row timed after it)
        time_decide(capture, calls, check=False)
        times, sweeps = time_decide(capture, calls, check=False)
        learner = capture.at_decide
        unknowns = learner.L + (learner.m * learner.n_states if name == "offpolicy" else 0)
        rows.append(_row("suite update", f"window-end update at t = {capture.t:g} s ({sweeps} sweeps/iterations, "
                         f"up to {learner._learn_rows} rows)", CHAIN6, name, times, target=SCALE_TARGET_S))
        with rows_solved_as_they_are(type(learner)):  # the same decision without the R factors
            plain, _ = time_decide(capture, calls, check=False)
        rows.append(_row("suite update", "the same update solving every row (R factors off)", CHAIN6, name, plain))
        with fits_as_at_b81a74a():  # the same decision, cond from the singular values of every solve, merges at it
            before, _ = time_decide(without_followers(capture), calls, check=False)
        rows.append(_row("suite update", "the same update with cond(Phi) computed at every solve and the "
                         "prepared rows merged at the decision (as at commit b81a74a)", CHAIN6, name, before))
        with pending_rows_folded():  # the same decision, the rows still pending folded when it reads them
            folded, _ = time_decide(capture, calls, check=False)
        rows.append(_row("suite update", "the same update folding the rows still pending when it "
                         "reads them (the row factors at commit 1289bf1)", CHAIN6, name, folded))
        opening, merging, kind, closes = time_window_closes(capture, scenario, name, calls)
        rows.append(_row("suite update", "the sub-interval ends of that window before it (R-factor folds and "
                         "prepared merges; early fits only while there is no estimate)", CHAIN6, name, closes))
        rows.append(_row("suite update", f"the sample that opened that window (the window before it ended: "
                         f"{kind}{'; an update' if kind == 'early fit' else ''})", CHAIN6, name, opening,
                         target=SCALE_TARGET_S if kind in ("early fit", "update") else None))
        if merging and name == "offpolicy":
            rows.append(_row("suite update", "the same sample with each iteration's QR on the whole compressed "
                             "system (no triangular lead, as at commit ae5eea6)", CHAIN6, name, merging))
        elif merging:
            rows.append(_row("suite update", "the same sample without the row factor prepared for the early "
                             "fits' reads (merged at the read, as at commit 07184d1)", CHAIN6, name, merging))
        # one solve of the compressed system (2L + 1 or 2L + mn rows, gpi_ros.core.row_factor): what each
        # sweep or iteration costs at least, with cond(Phi) from the singular values
        columns = learner._factors.columns
        A, b = rng.standard_normal((columns, unknowns)), rng.standard_normal(columns)
        floor = []
        for i in range(calls * 3 + 1):
            start = time.perf_counter()
            least_squares(A, b)
            if i:
                floor.append(time.perf_counter() - start)
        rows.append(_row("suite update", f"floor: one least_squares {columns} x {unknowns} (a sweep's "
                         "compressed system)", CHAIN6, name, floor))
        for shape in ((learner._learn_rows, unknowns), (learner.config.n, unknowns)):
            A, b = rng.standard_normal(shape), rng.standard_normal(shape[0])
            for label, solve in (("numpy.linalg.lstsq", lambda: np.linalg.lstsq(A, b, rcond=None)),
                                 ("least_squares (the learners' QR solve)", lambda: least_squares(A, b))):
                floor = []
                for i in range(calls * 3 + 1):
                    start = time.perf_counter()
                    solve()
                    if i:
                        floor.append(time.perf_counter() - start)
                rows.append(_row("suite update", f"floor: one {label} {shape[0]} x {shape[1]}", CHAIN6, name, floor))
    return rows


@dataclass(frozen=True)
class Capture:
    """A learner captured at the first window-end decision of a run.

    Attributes
    ----------
    before
        The learner after every sample before the deciding one.
    at_decide
        The learner inside that sample's ``observe``, just before ``_decide``.
    t, x, u
        The deciding sample.
    kind, sweeps
        The decision the run took there (to check the replay).
    """

    before: Controller
    at_decide: Controller
    t: float
    x: np.ndarray
    u: np.ndarray
    kind: str
    sweeps: int
    trajectory: Trajectory | None = None
    k: int = 0


def capture_first_decision(scenario: Scenario, name: str, kinds: tuple[str, ...] = ("update",),
                           same_sweeps: bool = True) -> Capture:
    """Replay the run of ``name`` up to its first update (or first event of ``kinds`` that is a
    window-end decision) and capture the learner at that decision.

    The closed loop is simulated once; a fresh learner fed the same samples reproduces
    the learner's state (the runner's batches and single samples give the same
    decisions). Its ``_decide`` is wrapped on one copy only, to deep-copy the learner
    at the moment of the call; the source is not changed. With ``same_sweeps`` False the
    replay may take another number of sweeps (on ill-conditioned data the rounding of the
    batched integrals changes where the iteration stops); only the kind must match.
    """
    spec = scenario.controller(name)
    traj = simulate(scenario, build_controller(spec, scenario), name=name)
    # window-end decisions only (early fits come at sub-interval ends, not from _decide)
    decisions = [e for e in traj.events if e.kind in kinds and (e.kind == "update" and "early fit" not in e.reason
                                                                or e.reason.startswith("window"))]
    first = next((e for e in decisions if e.kind == "update"), decisions[0] if decisions else None)
    if first is None:
        raise BenchError(f"{name}: no window-end decision of kind {', '.join(kinds)} in the run")
    k = int(round(first.t * scenario.rate_hz))
    learner = build_controller(spec, scenario)
    _feed(learner, scenario, traj, 0, k)
    before = copy.deepcopy(learner)
    captured: dict[str, Any] = {}

    def hook(t: float) -> Any:
        del learner.__dict__["_decide"]
        captured["learner"] = copy.deepcopy(learner)
        return learner._decide(t)

    learner._decide = hook
    events = learner.observe(traj.t[k], traj.x[k], traj.u[k])
    if "learner" not in captured or not events or events[-1].kind != first.kind or (
            same_sweeps and events[-1].sweeps != first.sweeps):
        raise BenchError(f"{name}: replay did not reproduce the decision at t = {first.t:g} ({first.kind})")
    return Capture(before=before, at_decide=captured["learner"], t=float(traj.t[k]), x=traj.x[k].copy(),
                   u=traj.u[k].copy(), kind=first.kind, sweeps=first.sweeps, trajectory=traj, k=k)


@contextlib.contextmanager
def rows_solved_as_they_are(learner_class: type) -> Iterator[None]:
    """Within the block the learners of ``learner_class`` find no R factor (gpi_ros.core.row_factor)
    and solve every row they read, as before the factors: the comparison of item 5."""
    factor_of = learner_class._factor_of
    learner_class._factor_of = lambda self, rows: None
    try:
        yield
    finally:
        learner_class._factor_of = factor_of


@contextlib.contextmanager
def pending_rows_folded() -> Iterator[None]:
    """Within the block a factor read from the open window folds the rows still pending into the
    segment's triangle and every prepared one (LAPACK ``dtpqrt``) instead of stacking them on the
    triangle it returns: the decision as it was before the stacking, item 5's comparison."""
    from gpi_ros.core.row_factor import _Segment

    with_pending = _Segment._with_pending

    def folded(self, R):
        if not self._waiting:
            return R
        start = next((k for k, (_, followed) in self.followers.items() if followed is R), None)
        self.flush()
        return self.R if start is None else self.followers[start][1]

    _Segment._with_pending = folded
    try:
        yield
    finally:
        _Segment._with_pending = with_pending


def without_followers(capture: Capture) -> Capture:
    """The capture with its R factors' followed row sets dropped (their finished windows' merges stay
    cached): a decision then merges the open window at the decision, as before commit dd7c0ec."""
    learner = copy.deepcopy(capture.at_decide)
    factors = getattr(learner, "_factors", None)
    for segment in ([] if factors is None else factors._segments):
        segment.followers.clear()
    return replace(capture, at_decide=learner)


@contextlib.contextmanager
def fits_as_at_b81a74a() -> Iterator[None]:
    """Within the block the learners compute cond(Phi) from the singular values at every solve
    (``solve(..., bracket=False)``) and a prepared row set is merged with the open window at the decision
    (``RowFactors.prepare`` only merges the finished windows): the fits before commit dd7c0ec, item 5's
    comparison (with :func:`without_followers` for a learner captured before the block)."""
    import gpi_ros.core.gpi as gpi_module
    import gpi_ros.core.offpolicy as offpolicy_module
    from gpi_ros.core.least_squares import solve
    from gpi_ros.core.row_factor import RowFactors

    def every_solve(*args, **kwargs):
        return solve(*args, **kwargs, bracket=False)

    def merge_only(self, start: int) -> None:
        if self._segments and max(self._segments[0].first, self.total - self.span) <= start < self._segments[-1].first:
            self._before_open(start)

    saved = gpi_module.solve, offpolicy_module.solve, RowFactors.prepare
    gpi_module.solve = offpolicy_module.solve = every_solve
    RowFactors.prepare = merge_only
    try:
        yield
    finally:
        gpi_module.solve, offpolicy_module.solve, RowFactors.prepare = saved


def time_window_closes(capture: Capture, scenario: Scenario, name: str, calls: int
                       ) -> tuple[list[float], list[float], str, list[float]]:
    """Time the ``observe`` calls around the window that the captured decision ends (not the deciding
    sample): ``(opening, merging, kind, closes)``: the sample that closes the window before it, which
    opened this one, timed on ``calls`` fresh copies (after an untimed round), with the kind of its
    decision (an early fit, a window-end update, a refusal; "no event"); the same on copies without the
    row factor prepared for the early fits' reads (``merging``, interleaved; empty when that start is
    the window-end decision's too, or not prepared); and every ``observe`` of the window that closes a
    sub-interval (where the learners' early fits, R-factor folds and prepared merges run). For the
    off-policy learner ``merging`` is the same call solving each policy iteration's whole compressed
    system (no triangular lead: ``solve`` instead of ``solve_with_triangular_lead``). The learner
    is fed up to that window's start in batches, then one sample at a time."""
    learner = build_controller(scenario.controller(name), scenario)
    traj = capture.trajectory
    k0 = max(capture.k - int(round(learner.T * scenario.rate_hz)), 0)  # (its sample closes the window before)
    _feed(learner, scenario, traj, 0, k0)
    opening, merging = [], []
    factors = getattr(learner, "_factors", None)
    rows_since_restart = learner._stats.count if hasattr(learner, "_stats") else learner._rows.count
    eager_start = None if factors is None else factors.total - rows_since_restart
    followers = {} if factors is None or not factors._segments else factors._segments[-1].followers
    # the early fits' own prepared start (RowFactors.prepare_window_end(eager=True)), when the window-end
    # reads start elsewhere: the same call on copies without it, interleaved, merges at the read instead
    compare = eager_start in followers and len(followers) > 1
    compare_lead = getattr(learner, "_lead_solve", False)  # off-policy: against each iteration's full QR
    for i in range(calls + 1):
        for without in ((False, True) if compare or compare_lead else (False,)):
            fresh = copy.deepcopy(learner)
            if without and compare:
                fresh._factors._segments[-1].followers.pop(eager_start)
            if without and compare_lead:
                fresh._lead_solve = False
            start = time.perf_counter()
            fresh.observe(traj.t[k0], traj.x[k0], traj.u[k0])
            if i:
                (merging if without else opening).append(time.perf_counter() - start)
    events = learner.observe(traj.t[k0], traj.x[k0], traj.u[k0])
    kind = ", ".join(("early fit" if "early fit" in e.reason else e.kind) for e in events) or "no event"
    times = []
    for k in range(k0 + 1, capture.k):
        closed = learner.subintervals_closed
        start = time.perf_counter()
        learner.observe(traj.t[k], traj.x[k], traj.u[k])
        elapsed = time.perf_counter() - start
        if learner.subintervals_closed != closed:
            times.append(elapsed)
    return opening, merging, kind, times


def time_decide(capture: Capture, calls: int, check: bool = True) -> tuple[list[float], int]:
    """Time ``_decide`` on fresh copies of the captured learner; returns (times, sweeps of the decision)."""
    times = []
    sweeps = 0
    for i in range(calls + 1):  # the first call is a warm-up
        learner = copy.deepcopy(capture.at_decide)
        start = time.perf_counter()
        decided = learner._decide(capture.t)
        elapsed = time.perf_counter() - start
        event = decided[0] if isinstance(decided, list) and decided else (decided or None)  # (a list since issue 12)
        if check and (event is None or event.kind != capture.kind or event.sweeps != capture.sweeps):
            raise BenchError(f"decision at t = {capture.t:g} differs from the run's ({capture.kind})")
        sweeps = 0 if event is None else event.sweeps
        if i:
            times.append(elapsed)
    return times, sweeps


def time_closing_observe(capture: Capture, calls: int) -> list[float]:
    """Time the whole ``observe`` of the sample that closes the window, on fresh copies."""
    times = []
    for i in range(calls + 1):
        learner = copy.deepcopy(capture.before)
        start = time.perf_counter()
        learner.observe(capture.t, capture.x, capture.u)
        elapsed = time.perf_counter() - start
        if i:
            times.append(elapsed)
    return times


def replay_control_path(scenario: Scenario, name: str, seconds: float | None = None) -> list[float]:
    """Per-sample time of ``[notify_state_reset +] observe + act`` over the recorded closed loop.

    This is what the controller node does per state message. The replayed commands
    are checked against the run's inputs, so the replay is the run's control path.
    """
    spec = scenario.controller(name)
    traj = simulate(scenario, build_controller(spec, scenario), name=name)
    reset_steps = _reset_steps(scenario)
    learner = build_controller(spec, scenario)
    times = []
    worst = 0.0
    clock = time.perf_counter
    for k in range(traj.t.shape[0] if seconds is None else min(traj.t.shape[0], int(seconds * scenario.rate_hz))):
        t, x, u = float(traj.t[k]), traj.x[k], traj.u[k]
        start = clock()
        if k in reset_steps:
            learner.notify_state_reset(t)
        learner.observe(t, x, u)
        u_next = learner.act(t, x)
        times.append(clock() - start)
        if k + 1 < traj.t.shape[0]:
            worst = max(worst, float(np.max(np.abs(u_next - traj.u[k + 1]))))
    if worst > 1e-8:
        raise BenchError(f"{name}: replayed commands differ from the run's by {worst:.3g}")
    return times


def replay_plant_simulator(scenario: Scenario) -> tuple[list[float], list[float]]:
    """Per-period time of ``PlantSimulator.submit`` and ``.step`` over the scenario, under its LQR."""
    controller = build_controller(scenario.controller("lqr"), scenario)
    sim = PlantSimulator(plant=scenario.plant, x0=scenario.x0, rate_hz=scenario.rate_hz, Q=scenario.Q,
                         R=scenario.R, selected="lqr")
    for event in scenario.events:
        sim.schedule_damage(event.set, event.reset_state, event.x0, at_time=event.t)
    sim.plant.step(sim.x, np.zeros(sim.plant.m), sim.dt, sim.Q, sim.R)  # fill the ZOH cache
    submit, step = [], []
    clock = time.perf_counter
    for _ in range(scenario.steps):
        u = controller.act(sim.t, sim.x)
        start = clock()
        sim.submit("lqr", sim.seq, u, received=start)
        middle = clock()
        sim.step(middle)
        end = clock()
        submit.append(middle - start)
        step.append(end - middle)
    if sim.missed_periods:
        raise BenchError(f"PlantSimulator missed {sim.missed_periods} periods")
    return submit, step


def profile_runner(scenario: Scenario, name: str, lines: int = 20) -> str:
    """cProfile of one ``simulate`` run of ``name``, by internal time (a text block)."""
    controller = build_controller(scenario.controller(name), scenario)
    profiler = cProfile.Profile()
    profiler.enable()
    simulate(scenario, controller, name=name)
    profiler.disable()
    return _profile_text(profiler, f"simulate({scenario.name}, {name}), one run", lines)


def profile_decide(scenario: Scenario, name: str, calls: int, lines: int = 20) -> str:
    """cProfile of ``calls`` window-end decisions of ``name`` (copies made before profiling)."""
    capture = capture_first_decision(scenario, name)
    learners = [copy.deepcopy(capture.at_decide) for _ in range(calls)]
    profiler = cProfile.Profile()
    profiler.enable()
    for learner in learners:
        learner._decide(capture.t)
    profiler.disable()
    return _profile_text(profiler, f"_decide of {scenario.name}/{name}, {calls} calls", lines)


# ------------------------------------------------------------------ output
def machine_facts() -> dict[str, Any]:
    """CPU model, cores, Python, numpy/scipy and BLAS, load average now."""
    model = cpu_model()
    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        blas_name = f"{blas.get('name', '?')} {blas.get('version', '')}".strip()
    except (TypeError, KeyError, AttributeError):
        blas_name = "unknown"
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": model, "cores": os.cpu_count(), "cores_usable": usable,
            "python": f"{platform.python_implementation()} {platform.python_version()}",
            "numpy": np.__version__, "scipy": scipy.__version__, "blas": blas_name,
            "platform": platform.platform(), "loadavg_start": _loadavg()}


def format_facts(facts: dict[str, Any]) -> str:
    """The machine facts as a markdown list."""
    return "\n".join([
        f"- CPU: {facts['cpu']}, {facts['cores']} cores ({facts['cores_usable']} usable)",
        f"- {facts['python']}, numpy {facts['numpy']}, scipy {facts['scipy']}, BLAS {facts['blas']}",
        f"- {facts['platform']}",
        f"- load average (1/5/15 min) at start: {facts['loadavg_start']}, at end: {facts['loadavg_end']}",
    ])


def format_table(rows: list[Row]) -> str:
    """The rows as a markdown table, then the footnotes that rows refer to."""
    head = ["group", "measurement", "config", "controller", "median", "min", "mean", "p99", "max", "n", "target",
            "result"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r in rows:
        what = f"{r.what} [{r.note}]" if r.note else r.what
        cells = [r.group, what, r.config, r.controller, _duration(r.median, r.group), _duration(r.min, r.group),
                 _duration(r.mean, r.group), _duration(r.p99, r.group), _duration(r.max, r.group), str(r.n),
                 "–" if r.target is None else f"≤ {_duration(r.target, r.group)}", r.result]
        lines.append("| " + " | ".join(cells) + " |")
    used = sorted({r.note for r in rows if r.note})
    lines.append("")
    lines += [f"[{key}] {NOTES[key]}" for key in used]
    lines.append("")
    lines.append("Statistics over n timed runs (runner), calls (update) or samples (per sample); result "
                 "compares the median with the target. On a loaded machine max (and p99) include preemption.")
    return "\n".join(lines)


# ------------------------------------------------------------------ helpers
def _row(group: str, what: str, config: Path | str, controller: str, times: list[float], target: float | None = None,
         note: str = "") -> Row:
    """A table row of ``times`` (s); ``config``: a scenario file (its name is shown) or the text to show."""
    return Row(group=group, what=what, config=config.name if isinstance(config, Path) else config,
               controller=controller, median=statistics.median(times),
               min=min(times), mean=statistics.fmean(times), p99=float(np.percentile(times, 99)), max=max(times),
               n=len(times), target=target, note=note)


def _profile_text(profiler: cProfile.Profile, title: str, lines: int) -> str:
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).strip_dirs().sort_stats("tottime").print_stats(lines)
    body = "\n".join(line.rstrip() for line in out.getvalue().splitlines() if line.strip())
    return f"cProfile of {title} (sorted by tottime, top {lines}):\n```\n{body}\n```"


def _duration(seconds: float, group: str) -> str:
    if group == "runner":
        return f"{seconds:.3f} s"
    us = seconds * 1e6
    return f"{us:.1f} µs" if us < 1000 else f"{us / 1000:.2f} ms"


def _path_of(config_name: str) -> Path:
    return next(p for p in (PAPER, RECOMMENDED) if p.name == config_name)


def _loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "unknown"


def _reset_steps(scenario: Scenario) -> set[int]:
    """Samples at which the runner calls ``notify_state_reset`` (same rounding as the runner)."""
    return {max(0, math.ceil(ev.t * scenario.rate_hz - 1e-9)) for ev in scenario.events if ev.reset_state}


def _feed(learner: Controller, scenario: Scenario, traj: Trajectory, k0: int, k1: int) -> None:
    """Feed samples ``k0 .. k1 - 1`` of ``traj`` as the runner does (resets notified first)."""
    starts = sorted(s for s in _reset_steps(scenario) if k0 <= s < k1)
    bounds = [k0, *starts, k1]
    for a, b in zip(bounds[:-1], bounds[1:]):
        if a in starts:
            learner.notify_state_reset(float(traj.t[a]))
        if b > a:
            learner.observe_batch(traj.t[a:b], traj.x[a:b], traj.u[a:b])


def _with_config(learner: Controller, **changes: Any) -> Controller:
    """A copy of ``learner`` with config fields changed (only for the benchmark)."""
    other = copy.deepcopy(learner)
    other.config = replace(other.config, **changes)
    return other


if __name__ == "__main__":
    sys.exit(main())
