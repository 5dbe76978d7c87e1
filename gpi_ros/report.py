"""Writing run results: summary.json, trajectories.npz and the printed J table."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path
from typing import Mapping

import numpy as np

from gpi_ros.core.runner import Trajectory


def write_summary(summary: dict, path: Path) -> Path:
    """Write ``summary`` as indented JSON (NaN/inf become null)."""
    path.write_text(json.dumps(_jsonable(summary), indent=2) + "\n")
    return path


def write_trajectories(trajs: Mapping[str, Trajectory], path: Path) -> Path:
    """All trajectories in one ``.npz``: ``<name>/t``, ``<name>/x``, ``<name>/u``, ``<name>/step_cost``."""
    arrays = {}
    for name, tr in trajs.items():
        arrays.update({f"{name}/t": tr.t, f"{name}/x": tr.x, f"{name}/u": tr.u, f"{name}/step_cost": tr.step_cost})
    np.savez_compressed(path, **arrays)
    return path


#: what the performance columns of `gpi-ros sim` and `gpi-ros analyze` mean (printed under the tables)
PERFORMANCE_LEGEND = (
    "gain err: |K - K*| / |K*| (Frobenius) with the gain the controller holds at each phase's end, K* from the "
    "CARE of that phase's plant; stable: that gain makes the phase's closed loop A - B K asymptotically stable "
    "(the policy it ends the phase with, not the cost it paid on the way: a large J with 'yes' stabilized late); "
    "detect delay: from a change of the plant to the learner's first restart after it")


def format_table(summary: dict) -> str:
    """Plain-text table: J per phase, gain error, stability and detection delay per controller."""
    phases = summary["phases"]
    heads = ["controller"] + [f"J[{p['start']:g},{p['end']:g}]" for p in phases]
    heads += ["gain err (end)", "stable", "detect delay"]
    rows = []
    for name, c in summary["controllers"].items():
        row = [name] + [f"{p['J']:.4g}" for p in c["J_phases"]]
        errs = [("-" if e is None else f"{100 * e:.3g}%") for e in c["gain_error"]]
        row.append(" / ".join(errs))
        row.append(" / ".join("-" if s is None else ("yes" if s else "NO") for s in c["stable"]))
        delays = c["detection_delay_s"]
        row.append(" / ".join("-" if d is None else f"{d:.3f} s" for d in delays) or "-")
        rows.append(row)
    widths = [max(len(str(r[i])) for r in [heads] + rows) for i in range(len(heads))]
    lines = ["  ".join(h.ljust(w) for h, w in zip(heads, widths)), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(str(v).ljust(w) for v, w in zip(r, widths)) for r in rows]
    lines.append(textwrap.fill(PERFORMANCE_LEGEND, 110))
    for name, c in summary["controllers"].items():  # a learner that cannot learn says so
        for notice in c.get("stalled") or []:
            again = notice.get("learned_again_t")
            lines.append(f"NOTE {name} at t = {notice['t']:.3g} s: {notice['reason']}"
                         + ("" if again is None else f" [it learned again: an update accepted at t = {again:.3g} s]"))
    return "\n".join(lines)


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value
