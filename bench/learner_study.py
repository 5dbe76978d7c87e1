"""Why the robust rules and the recommended settings: the numbers behind docs/algorithm.md.

Runs the paper scenario (config/paper.yaml) offline with variants of the GPI learner and
prints three tables:

1. settings study: window length T, sub-intervals n, sweeps, delta2 -> nominal gain error at
   30 s, detection delay, J[30,60], final gain error, windows refused;
2. the literal algorithm's post-damage decisions (residuals against delta2);
3. the robust detector's normalized sub-interval residual around the damage;
4. detection without a state reset, and the literal rows' zero-order-hold bias;
5. learning through a noisy, lossy sensor (config/noisy.yaml), setting by setting.

Usage: .venv/bin/python bench/learner_study.py
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gpi_ros.core.metrics import summarize  # noqa: E402
from gpi_ros.core.runner import simulate  # noqa: E402
from gpi_ros.core.scenario import build_controller, load_scenario, parse_scenario  # noqa: E402

PAPER = Path(__file__).resolve().parents[1] / "config" / "paper.yaml"

VARIANTS = [
    # label, overrides of the robust gpi entry
    ("paper T, n; 1 sweep; delta2 = 1", {}),
    ("paper T, n; 1 sweep; delta2 = 0.1", {"delta2": 0.1}),
    ("paper T, n; 20 sweeps; delta2 = 0.1", {"delta2": 0.1, "sweeps": 20}),
    ("T = 4.5, n = 30; 20 sweeps", {"T": 4.5, "delta2": 0.1, "sweeps": 20}),
    ("T = 3.3, n = 30; 20 sweeps (previous recommendation)", {"T": 3.3, "delta2": 0.1, "sweeps": 20}),
    ("T = 2.2, n = 20; 20 sweeps", {"T": 2.2, "n": 20, "delta2": 0.1, "sweeps": 20}),
    ("T = 1.5, n = 15; 20 sweeps", {"T": 1.5, "n": 15, "delta2": 0.1, "sweeps": 20}),
]


def variant(source: dict, overrides: dict):
    data = copy.deepcopy(source)
    data["controllers"] = {"gpi": {**data["controllers"]["gpi"], **overrides}}
    return parse_scenario(data)


def settings_table(source: dict) -> list[str]:
    rows = ["| variant | gain err at 30 s | detection delay | J[30,60] | gain err at 60 s | windows refused |",
            "|---|---|---|---|---|---|"]
    for label, overrides in VARIANTS:
        scenario = variant(source, overrides)
        traj = simulate(scenario, build_controller(scenario.controller("gpi"), scenario), "gpi")
        s = summarize(scenario, {"gpi": traj})["controllers"]["gpi"]
        refused = sum(e.kind == "rejected" and "reset" not in e.reason for e in traj.events)
        delay = s["detection_delay_s"][0]
        rows.append(f"| {label} | {100 * s['gain_error'][0]:.3g} % | "
                    f"{'-' if delay is None else f'{delay:.2f} s'} | {s['J_phases'][1]['J']:.4g} | "
                    f"{100 * s['gain_error'][1]:.3g} % | {refused} |")
    return rows


def literal_table(scenario) -> list[str]:
    traj = simulate(scenario, build_controller(scenario.controller("gpi_paper"), scenario), "gpi_paper")
    rows = ["| t [s] | decision | ‖ε‖ | δ1 / δ2 | cond(Φ̂) |", "|---|---|---|---|---|"]
    for e in traj.events:
        if e.t > 29.0 and e.kind != "rejected":
            rows.append(f"| {e.t:.1f} | {e.kind} | {e.residual:.3g} | 1e-10 / 1 | {e.cond_phi:.3g} |")
    J = float(np.sum(traj.step_cost[30001:]))
    rows.append(f"\nJ[30,60] of the literal algorithm: {J:.4g}")
    return rows


def detector_trace(source: dict) -> list[str]:
    scenario = variant(source, {"delta2": 1e9, "sweeps": 20})  # detector never fires: watch the ratio
    learner = build_controller(scenario.controller("gpi"), scenario)
    ratios: list[tuple[float, float]] = []
    original = learner._detect

    def spy(t, row):
        result = original(t, row)
        ratios.append((t, learner.last_residual_normalized))
        return result

    learner._detect = spy
    simulate(scenario, learner, "gpi")
    before = [r for t, r in ratios if 20.0 <= t < 30.0]
    rows = [f"before the damage (20-30 s, {len(before)} sub-intervals): max |eps_l|/Psi_l = {max(before):.2g}",
            "after the damage (k3 30 -> 0.3 at 30 s, state reset):",
            "| sub-interval end [s] | \\|ε_l\\|/Ψ̂_l |", "|---|---|"]
    rows += [f"| {t:.2f} | {r:.3g} |" for t, r in ratios if 30.0 <= t < 31.2]
    return rows


def extras(source: dict) -> list[str]:
    """Detection without the state reset, and the literal rows' zero-order-hold bias."""
    data = copy.deepcopy(source)
    data["events"][0]["reset_state"] = False
    rows = []
    for label, overrides in (("delta2 = 1", {}), ("delta2 = 0.1", {"delta2": 0.1})):
        scenario = variant(data, overrides)
        traj = simulate(scenario, build_controller(scenario.controller("gpi"), scenario), "gpi")
        delay = summarize(scenario, {"gpi": traj})["controllers"]["gpi"]["detection_delay_s"][0]
        rows.append(f"damage without state reset, {label}: detection delay "
                    f"{'-' if delay is None else f'{delay:.2f} s'}")
    scenario = load_scenario(PAPER)
    first = {}
    for name in ("gpi", "gpi_paper"):
        traj = simulate(scenario, build_controller(scenario.controller(name), scenario), name)
        first[name] = next(e.gain for e in traj.events if e.kind == "update")
    bias = np.linalg.norm(first["gpi_paper"] - first["gpi"]) / np.linalg.norm(first["gpi"])
    rows.append(f"first update (6.6 s): literal rows vs ZOH-corrected rows differ by {100 * bias:.2g} % "
                "(the literal J_l uses the held input: first order in dt)")
    return rows


NOISY = Path(__file__).resolve().parents[1] / "config" / "noisy.yaml"
NOISE_VARIANTS = [
    ("recommended settings (no noise handling)", {"T": 3.3, "n": 30, "delta2": 0.1, "detect_consecutive": 2,
                                                  "memory": 1, "monotone_tol": 1e-6, "filter_tau": 0.0,
                                                  "probing": {"kind": "none"}}),
    ("+ prefilter tau = 0.1 s", {"T": 3.3, "n": 30, "delta2": 0.1, "detect_consecutive": 2, "memory": 1,
                                 "monotone_tol": 1e-6, "probing": {"kind": "none"}}),
    ("+ probing 0.2 N for 12 s, T = 4 s", {"delta2": 0.1, "detect_consecutive": 2, "memory": 1, "monotone_tol": 1e-6}),
    ("+ detection 0.3 on 3 sub-intervals", {"memory": 1, "monotone_tol": 1e-6}),
    ("+ memory 6 windows, sweeps stop at a 1 % value rise (config/noisy.yaml)", {}),
]


def noise_table() -> list[str]:
    import yaml

    source = yaml.safe_load(NOISY.read_text())
    rows = ["| variant (sigma = 1e-4, 10 % dropped) | gain err at 30 s | J[0,30] | J[30,60] | stable | detection |",
            "|---|---|---|---|---|---|"]
    for label, overrides in NOISE_VARIANTS:
        data = copy.deepcopy(source)
        data["controllers"] = {"gpi": {**data["controllers"]["gpi"], **overrides}}
        scenario = parse_scenario(data)
        traj = simulate(scenario, build_controller(scenario.controller("gpi"), scenario), "gpi")
        s = summarize(scenario, {"gpi": traj})["controllers"]["gpi"]
        delay = s["detection_delay_s"][0]
        rows.append(f"| {label} | {100 * s['gain_error'][0]:.3g} % | {s['J_phases'][0]['J']:.4g} | "
                    f"{s['J_phases'][1]['J']:.4g} | {' / '.join('yes' if v else 'NO' for v in s['stable'])} | "
                    f"{'-' if delay is None else f'{delay:.2f} s'} |")
    return rows


def noise_seeds() -> list[str]:
    import yaml

    source = yaml.safe_load(NOISY.read_text())
    rows = ["| sensor seed | gain err at 30 s | gain err at 60 s | stable |", "|---|---|---|---|"]
    for seed in range(1, 6):
        data = copy.deepcopy(source)
        data["sensor"]["seed"] = seed
        scenario = parse_scenario(data)
        traj = simulate(scenario, build_controller(scenario.controller("gpi"), scenario), "gpi")
        s = summarize(scenario, {"gpi": traj})["controllers"]["gpi"]
        rows.append(f"| {seed} | {100 * s['gain_error'][0]:.3g} % | {100 * s['gain_error'][1]:.3g} % | "
                    f"{' / '.join('yes' if v else 'NO' for v in s['stable'])} |")
    return rows


def main() -> int:
    import yaml

    source = yaml.safe_load(PAPER.read_text())
    scenario = load_scenario(PAPER)
    print("## 1. Settings study (robust GPI on config/paper.yaml, 1 kHz)\n")
    print("\n".join(settings_table(source)))
    print("\n## 2. Literal algorithm (mode: paper) after the damage\n")
    print("\n".join(literal_table(scenario)))
    print("\n## 3. Robust detector: normalized residual per sub-interval (T/n = 0.22 s)\n")
    print("\n".join(detector_trace(source)))
    print("\n## 4. Detection without reset; literal rows under the zero-order hold\n")
    print("\n".join(extras(source)))
    print("\n## 5. Noisy, lossy sensor (config/noisy.yaml): what each setting adds\n")
    print("\n".join(noise_table()))
    print("\nconfig/noisy.yaml over sensor seeds:\n")
    print("\n".join(noise_seeds()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
