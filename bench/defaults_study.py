"""Defaults that learn (issue 12, goals 2 and 7): the numbers of docs/algorithm.md section 4.

Runs learner entries that give only ``type`` and ``initial_gain`` on

1. the issue's regression plants (built here: a well-damped 4-state plant started from a gain
   designed for a slightly different model, a 3-state open-loop-stable plant from K0 = 0, a
   3-mass chain whose right-wall spring loses 90 % at 30 s, a 5-mass chain whose right-wall
   spring loses 90 % at 30 s), and every ``*.yaml`` of ``--suite`` (default ``config/suite``,
   if present) whose plant and events this branch can build;
2. the paper experiment (``config/recommended.yaml``): the defaults against the previous
   recommendation (``gpi_windows``) and the entry tuned for it (``gpi_fast_relearn``: cond_max
   1e10), J[30,60] against 1.2 V*_d(x0), over the probing seeds too, and that entry's cond_max on
   suite plants (why it is not the default).

For each plant and learner: gain error against each phase's K* (CARE of the true model) at the
phase end, stability, detection delay, J / V*(x at the phase start), restarts per phase,
windows refused, seconds of probing and the first 'stalled' notice.

Usage: .venv/bin/python bench/defaults_study.py [--suite DIR] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpi_ros.core.errors import ConfigError  # noqa: E402
from gpi_ros.core.gpi import GpiConfig  # noqa: E402
from gpi_ros.core.metrics import summarize  # noqa: E402
from gpi_ros.core.runner import simulate, simulate_entry  # noqa: E402
from gpi_ros.core.scenario import build_controller, load_scenario, parse_scenario  # noqa: E402

LEARNERS = ("gpi", "offpolicy")


def _entry(plant: dict, x0: list, K0: list, duration: float, events: list, name: str) -> dict:
    return {"name": name, "duration": duration, "rate_hz": 1000.0, "plant": plant, "x0": x0, "events": events,
            "controllers": {k: {"type": k, "initial_gain": K0} for k in LEARNERS}}


def regression_plants() -> dict[str, dict]:
    """The issue's measured failures, as scenario mappings."""
    import control

    damped = [[0, 1, 0, 0], [-4, -3, 1, 0], [0, 0, 0, 1], [1, 0, -5, -3.5]]
    off_model = np.asarray(damped, float) * np.array([[1, 1, 1, 1], [1.1, 1.1, 1, 1], [1, 1, 1, 1], [1, 1, 1.1, 0.9]])
    K_damped = control.lqr(off_model, [[0], [0], [0], [1]], np.eye(4), np.eye(1))[0].tolist()
    return {
        "issue_well_damped4": _entry({"type": "linear", "A": damped, "B": [[0], [0], [0], [1]]}, [0.1, 0, 0, 0],
                                     K_damped, 30.0, [], "issue_well_damped4"),
        "issue_stable3_k0_zero": _entry({"type": "linear", "A": [[-0.2, 1, 0], [-1, -0.2, 1], [0, -1, -0.5]],
                                         "B": [[0], [0], [1]]}, [0.1, 0, 0], [[0, 0, 0]], 30.0, [],
                                        "issue_stable3_k0_zero"),
        "issue_chain3": _entry({"type": "mass_spring", "masses": [1, 1, 1], "springs": [1, 1, 1, 10], "actuated": [3]},
                               [0.1, 0, 0, 0, 0, 0], [[0, 0, 0, 0, 0, 4]], 60.0,
                               [{"t": 30.0, "set": {"k4": 1.0}, "reset_state": True}], "issue_chain3"),
        "issue_chain5": _entry({"type": "mass_spring", "masses": [1] * 5, "springs": [1, 1, 1, 1, 1, 10],
                                "actuated": [5]}, [0.1] + [0] * 9, [[0] * 9 + [4]], 60.0,
                               [{"t": 30.0, "set": {"k6": 1.0}, "reset_state": True}], "issue_chain5"),
    }


def suite_plants(folder: Path) -> dict[str, dict]:
    """``folder/*.yaml`` reduced to the learners (other controller types belong to the suite)."""
    plants = {}
    for path in sorted(folder.glob("*.yaml")):
        data = yaml.safe_load(path.read_text())
        data["controllers"] = {k: v for k, v in data["controllers"].items() if k in LEARNERS}
        plants[path.stem] = data
    return plants


def run_one(scenario, name: str, entry: dict | None = None):
    """``(trajectory, summary)`` of controller ``name`` of ``scenario`` run offline; with ``entry``,
    of that entry under the name instead (the scenario's other controllers dropped)."""
    if entry is None:
        traj = simulate(scenario, build_controller(scenario.controller(name), scenario), name)
    else:
        scenario, traj = simulate_entry(copy.deepcopy(scenario.source), name, entry)
    return traj, summarize(scenario, {name: traj})["controllers"][name]


def row(name: str, data: dict, learner: str) -> str:
    data = copy.deepcopy(data)
    data["controllers"] = {learner: data["controllers"][learner]}
    try:
        scenario = parse_scenario(data)
    except ConfigError as exc:  # a plant or event type this branch does not have
        return f"| {name} | {learner} | (not buildable here: {exc}) |"
    traj, s = run_one(scenario, learner)
    phases = scenario.phase_plants()
    restarts = []
    for i, (start, _) in enumerate(phases):
        end = phases[i + 1][0] if i + 1 < len(phases) else scenario.duration
        restarts.append(sum(e.kind == "restart" and start <= e.t < end for e in traj.events))
    refused = sum(e.kind == "rejected" and "reset" not in e.reason for e in traj.events)
    err = " / ".join("-" if e is None else f"{100 * e:.3g} %" for e in s["gain_error"])
    stable = " / ".join("-" if x is None else ("yes" if x else "NO") for x in s["stable"])
    det = " / ".join("-" if d is None else f"{d:.2f} s" for d in s["detection_delay_s"]) or "-"
    ratio = " / ".join("-" if v in (None, 0) else f"{p['J'] / v:.3g}"
                       for p, v in zip(s["J_phases"], s["optimal_cost_from_phase_start"]))
    probing = _probing_seconds(scenario, traj)
    stalled = s["stalled"][0]["reason"] if s["stalled"] else ""
    return (f"| {name} | {learner} | {err} | {stable} | {det} | {ratio} | {' / '.join(map(str, restarts))} | "
            f"{refused} | {probing:.1f} s | {stalled} |")


def _probing_seconds(scenario, traj) -> float:
    """Seconds in which the applied input differed from the learner's gain (probing on)."""
    total = 0.0
    K = traj.initial_gain
    events = iter(traj.events)
    pending = next(events, None)
    for k in range(1, traj.t.shape[0]):
        while pending is not None and pending.t <= traj.t[k - 1] + 1e-9:
            if pending.gain is not None:
                K = pending.gain
            pending = next(events, None)
        if K is not None and np.linalg.norm(traj.u[k] + K @ traj.x[k - 1]) > 1e-9 * (1 + np.linalg.norm(traj.u[k])):
            total += traj.t[k] - traj.t[k - 1]
    return total


HEADER = ["| plant | learner | gain err per phase (end) | stable | detection | J / V* per phase | restarts per phase "
          "| windows refused | probing | notice |", "|---|---|---|---|---|---|---|---|---|---|"]


def paper_table() -> list[str]:
    scenario = load_scenario(ROOT / "config" / "recommended.yaml")
    lines = ["| controller (config/recommended.yaml) | J[0,30] | J[30,60] | J[30,60] / V*_d | detection | "
             "gain err 30 s / 60 s |", "|---|---|---|---|---|---|"]
    for name in ("gpi", "gpi_fast_relearn", "offpolicy", "gpi_windows"):
        _, s = run_one(scenario, name)
        V = s["optimal_cost_from_phase_start"][1]
        J = [p["J"] for p in s["J_phases"]]
        lines.append(f"| {name} | {J[0]:.4g} | {J[1]:.4g} | {J[1] / V:.3f} | {s['detection_delay_s'][0]:.2f} s | "
                     f"{100 * s['gain_error'][0]:.3g} % / {100 * s['gain_error'][1]:.3g} % |")
    return lines


SEEDS = range(8)


def seed_table() -> list[str]:
    """J[30,60] / V*_d of the defaults over the probing seeds, with and without the detector's rise rule,
    and of ``gpi_fast_relearn`` (the defaults with cond_max 1e10, tuned for this experiment).

    The probing signal's seed changes only the excitation's realization; the spread over seeds is
    what one figure at the default seed (0) can be off by.
    """
    scenario = load_scenario(ROOT / "config" / "recommended.yaml")
    lines = ["| learner | detect_rise | " + " | ".join(f"seed {k}" for k in SEEDS) + " | mean | first update "
             "after the damage (mean) | largest gain error at a phase end |",
             "|---|---|" + "---|" * (len(SEEDS) + 3)]
    for name, rise in (("gpi", 0.0), ("gpi", 100.0), ("gpi_fast_relearn", 100.0), ("offpolicy", 0.0),
                       ("offpolicy", 100.0)):
        ratios, firsts, errors = [], [], []
        entry = scenario.source["controllers"][name]
        damage = scenario.events[0].t
        for seed in SEEDS:
            traj, s = run_one(scenario, name, {**entry, "detect_rise": rise,
                                               "probing": {**entry.get("probing", {}), "seed": seed}})
            ratios.append(s["J_phases"][1]["J"] / s["optimal_cost_from_phase_start"][1])
            firsts.append(next(e.t for e in traj.events if e.kind == "update" and e.t > damage) - damage)
            errors.append(max(s["gain_error"]))
        lines.append(f"| {name} | {rise:g} | " + " | ".join(f"{r:.3f}" for r in ratios)
                     + f" | {np.mean(ratios):.3f} | {np.mean(firsts):.2f} s | {100 * max(errors):.3g} % |")
    return lines


#: suite plants of the cond_max comparison (the 6-mass chain and the Duffing chain left out: minutes each)
COND_PLANTS = ("chain3_stiffness_loss", "chain4_drift", "chain5_spring_break", "two_input", "well_damped", "unstable")


def cond_table(suite: Path, only: list[str] | None = None) -> list[str]:
    """Why cond_max 1e10 (``gpi_fast_relearn``) is not the default: the `gpi` defaults (``GpiConfig``'s
    cond_max) against the same entry with cond_max 1e10 on suite plants, gain error per phase end and
    J / V* per phase."""
    lines = ["| plant | cond_max | gain err per phase (end) | J / V* per phase | stable |", "|---|---|---|---|---|"]
    for plant in COND_PLANTS:
        if only and plant not in only:
            continue
        path = suite / f"{plant}.yaml"
        if not path.exists():
            lines.append(f"| {plant} | (no {path}) | | | |")
            continue
        scenario = load_scenario(path)
        for cond_max in (GpiConfig().cond_max, 1e10):
            _, s = run_one(scenario, "gpi", {**scenario.source["controllers"]["gpi"], "cond_max": cond_max})
            ratios = [p["J"] / v for p, v in zip(s["J_phases"], s["optimal_cost_from_phase_start"])]
            lines.append(f"| {plant} | {cond_max:.0e} | " + " / ".join(f"{100 * g:.3g} %" for g in s["gain_error"])
                         + " | " + " / ".join(f"{r:.3f}" for r in ratios) + " | "
                         + " / ".join("yes" if ok else "NO" for ok in s["stable"]) + " |")
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", type=Path, default=ROOT / "config" / "suite")
    parser.add_argument("--only", nargs="*", default=None, help="plant names to run")
    args = parser.parse_args()
    print("## Paper experiment: defaults against the previous recommendation\n")
    print("\n".join(paper_table()))
    print("\n### J[30,60] / V*_d over the probing seeds (goal 7: <= 1.2)\n")
    print("\n".join(seed_table()), flush=True)
    print("\n### cond_max 1e10 (gpi_fast_relearn's) on suite plants: why it is not the default\n")
    print("\n".join(cond_table(args.suite, args.only)), flush=True)
    plants = regression_plants()
    if args.suite.is_dir():
        plants.update(suite_plants(args.suite))
    print("\n## Entries with only type and initial_gain\n")
    print("\n".join(HEADER), flush=True)
    for name, data in plants.items():
        if args.only and name not in args.only:
            continue
        for learner in LEARNERS:
            print(row(name, data, learner), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
