"""The public plant suite: every plant of ``config/suite/*.yaml`` x every learner, one table.

Run from the repository root::

    .venv/bin/python bench/suite.py [--plants paper,unstable] [--learners gpi,offpolicy] [--json FILE]

For each plant it prints the phases with ``K*`` (python-control's LQR of that phase's true
model; for the Duffing chain its linearization at ``x = 0``) and then one row per controller
entry of the file: the gain error ``|K - K*|/|K*|`` at each phase end, stability of
``A - BK`` there, the detection delay after each change, ``J/V*`` per phase
(``V* = x'P*x`` at the phase start), restarts, withdrawn updates and refused windows per phase, the probing time
and the cost ``J`` spent while probing, and the wall time of the run. A controller entry that
the scenario loader refuses (e.g. a default ``n`` below the number of unknowns) or that cannot be
built for the plant (``gpi-ros sim`` refuses both alike) gets one row with the error's message:
that is what a user of today's defaults sees.

``docs/suite.md`` quotes this output. Nothing here is a test (``test/test_suite.py`` is);
the exit code is 0 whatever the numbers are.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gpi_ros.core.errors import ConfigError
from gpi_ros.core.metrics import phases_from_scenario, summarize
from gpi_ros.core.runner import simulate_entry
from gpi_ros.core.scenario import parse_scenario

ROOT = Path(__file__).resolve().parent.parent
SUITE = ROOT / "config" / "suite"
#: controller types that learn (the others are the references: lqr, linear)
LEARNERS = ("gpi", "offpolicy", "adaptive_lqr")


def main(argv: list[str] | None = None) -> int:
    """Run the suite and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", default="", help="comma-separated plant names (file stems); default: all")
    parser.add_argument("--learners", default="", help="comma-separated controller names; default: all entries")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write every result as JSON")
    args = parser.parse_args(argv)
    files = sorted(SUITE.glob("*.yaml"))
    wanted = [p for p in args.plants.split(",") if p]
    if wanted:
        unknown = sorted(set(wanted) - {f.stem for f in files})
        if unknown:
            parser.error(f"unknown plant {unknown[0]!r}; have {', '.join(f.stem for f in files)}")
        files = [f for f in files if f.stem in wanted]
    names = [n for n in args.learners.split(",") if n] or None
    results = []
    for path in files:
        result = run_plant(path, names)
        results.append(result)
        print(format_plant(result), flush=True)
        print()
    print(format_summary(results))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2, default=_json_default) + "\n")
    return 0


def load_entries(path: Path) -> tuple[dict, dict[str, Any]]:
    """The plant's YAML mapping and its controller entries."""
    data = yaml.safe_load(path.read_text())
    return data, dict(data["controllers"])


def run_plant(path: Path, names: list[str] | None = None) -> dict:
    """Run every controller entry of one suite file (each parsed on its own)."""
    data, entries = load_entries(path)
    reference = dict(data, controllers={"lqr": {"type": "lqr"}})
    scenario = parse_scenario(reference)
    phases = phases_from_scenario(scenario)
    plant = {"name": path.stem, "description": data.get("description", ""), "n": scenario.plant.n,
             "m": scenario.plant.m, "L": scenario.plant.n * (scenario.plant.n + 1) // 2,
             "duration": scenario.duration, "phases": []}
    for phase in phases:
        opt = phase.optimal(scenario.Q, scenario.R)
        plant["phases"].append({"start": phase.start, "end": phase.end, "kind": phase.kind,
                                "parameters_changed": _changed(scenario, phase),
                                "K_opt": opt.K.tolist(), "P_opt": opt.P.tolist()})
    rows = []
    for name, opts in entries.items():
        if names and name not in names:
            continue
        row: dict[str, Any] = {"controller": name, "type": opts.get("type")}
        start = time.perf_counter()
        try:
            one, traj = simulate_entry(data, name, opts)
        except ConfigError as exc:
            row["refused"] = str(exc)
            rows.append(row)
            continue
        row["wall_s"] = time.perf_counter() - start
        row.update(summarize(one, {name: traj})["controllers"][name])
        rows.append(row)
    return {"plant": plant, "rows": rows}


def format_plant(result: dict) -> str:
    """One plant: its phases with K* and V*(x0), then the controllers' rows (markdown)."""
    p = result["plant"]
    lines = [f"### {p['name']}: {p['description']}", "",
             f"n = {p['n']}, m = {p['m']}, L = {p['L']}, {p['duration']:g} s at 1 kHz.", ""]
    lines.append("| phase | kind | change | K* |")
    lines.append("|---|---|---|---|")
    for ph in p["phases"]:
        K = np.asarray(ph["K_opt"])
        lines.append(f"| [{ph['start']:g}, {ph['end']:g}) | {ph['kind']} | {ph['parameters_changed'] or '-'} | "
                     f"{_matrix(K)} |")
    lines.append("")
    head = ["controller", "gain err (phase ends)", "stable", "detection", "J/V*", "V*(x start)", "restarts",
            "withdrawn", "refused", "probing", "wall"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "|".join("---" for _ in head) + "|")
    for r in result["rows"]:
        if "refused" in r:
            lines.append(f"| {r['controller']} | **entry refused**: {r['refused']} |" + " |" * (len(head) - 2))
            continue
        cells = [r["controller"],
                 " / ".join(_pct(e) for e in r["gain_error"]),
                 " / ".join("-" if s is None else ("yes" if s else "**NO**") for s in r["stable"]),
                 " / ".join("-" if d is None else f"{d:.2f} s" for d in r["detection_delay_s"]) or "-",
                 " / ".join("-" if v is None else f"{v:.3g}" for v in r["J_over_V"]),
                 " / ".join("-" if v is None else f"{v:.3g}" for v in r["optimal_cost_from_phase_start"]),
                 " / ".join(str(v) for v in r["restarts"]),
                 " / ".join(str(v) for v in r["withdrawn"]),
                 " / ".join(str(v) for v in r["windows_refused"]),
                 " / ".join(f"{t:.1f} s, J {j:.3g}" if t else "0" for t, j in zip(r["probing_time_s"], r["probing_J"])),
                 f"{r['wall_s']:.1f} s"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_summary(results: list[dict]) -> str:
    """Plant x learner: the worst phase-end gain error (the learners only), refused entries marked."""
    learners: list[str] = []
    for res in results:
        for r in res["rows"]:
            if r["type"] in LEARNERS and r["controller"] not in learners:
                learners.append(r["controller"])
    lines = ["### Summary: largest phase-end gain error over the constant phases (and whether they end stable)",
             "",
             "| plant | " + " | ".join(learners) + " |", "|---|" + "|".join("---" for _ in learners) + "|"]
    for res in results:
        by_name = {r["controller"]: r for r in res["rows"]}
        cells = []
        for name in learners:
            r = by_name.get(name)
            if r is None:
                cells.append("")
            elif "refused" in r:
                cells.append("refused")
            else:  # constant phases only: a drift has no fixed K* (its row in the plant's table)
                constant = [ph["kind"] != "ramp" for ph in res["plant"]["phases"]]
                errors = [e for e, c in zip(r["gain_error"], constant) if e is not None and c]
                ok = all(s is not False for s, c in zip(r["stable"], constant) if c)
                cells.append(f"{_pct(max(errors)) if errors else '-'}{'' if ok else ' (unstable)'}")
        lines.append(f"| {res['plant']['name']} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Gain error: |K - K*| / |K*| at the end of each phase (the worst constant phase shown here; a "
                 "drifting phase is in its plant's table); K* from python-control's LQR of the phase's true model "
                 "(the Duffing chain: its linearization at x = 0). refused: the loader refuses the entry.")
    return "\n".join(lines)


# ------------------------------------------------------------------ helpers
def _changed(scenario, phase) -> str:
    """The event that starts ``phase`` in words (empty when the phase starts without a change)."""
    if not phase.changed:
        return ""
    event = next(e for e in scenario.events if abs(e.t - phase.start) < 1e-9)
    what = ", ".join(f"{k} → {v:g}" for k, v in event.set.items())
    return what + (f" over {event.ramp:g} s" if event.ramp > 0 else "") + (", state reset" if event.reset_state else "")


def _matrix(K: np.ndarray) -> str:
    return "; ".join("[" + ", ".join(f"{v:.4g}" for v in row) + "]" for row in K)


def _pct(e: float | None) -> str:
    return "-" if e is None else f"{100 * e:.3g} %"


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


if __name__ == "__main__":
    sys.exit(main())
