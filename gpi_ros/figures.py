"""PNG figures like the seed paper's Fig. 3-5, shared by ``gpi-ros sim`` and ``gpi-ros analyze``.

* ``fig3_states.png`` -- displacements and velocities of every mass, per controller;
* ``fig4_control.png`` -- control force, blue lines at weight updates, red at detected
  changes / restarts;
* ``fig5_cost.png`` -- ``J(t)`` of every controller on one axis;
* ``gains.png`` -- learner gain components against the optimal gain of each phase.

Phase boundaries (plant events) are drawn as dotted grey lines.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gpi_ros.core.events import RESTART, UPDATE  # noqa: E402
from gpi_ros.core.metrics import Phase  # noqa: E402
from gpi_ros.core.runner import Trajectory  # noqa: E402


def _mark_phases(ax, phases: Sequence[Phase], label: bool = False) -> None:
    for i, phase in enumerate(phases[1:]):
        ax.axvline(phase.start, color="0.4", linestyle=":", linewidth=1.2,
                   label="plant change" if label and i == 0 else None)


def state_names(n: int) -> list[str]:
    """Labels of a mass-spring state ``[q1, q1', q2, q2', ...]``."""
    return [f"$x_{i // 2 + 1}$" if i % 2 == 0 else f"$\\dot x_{i // 2 + 1}$" for i in range(n)]


def plot_states(trajs: Sequence[Trajectory], phases: Sequence[Phase], path: Path) -> Path:
    """Fig. 3: displacements (left) and velocities (right) per controller (rows)."""
    n = trajs[0].x.shape[1]
    names = state_names(n)
    fig, axes = plt.subplots(len(trajs), 2, figsize=(12, 2.6 * len(trajs)), sharex=True, squeeze=False)
    for row, tr in enumerate(trajs):
        for col, (offset, unit) in enumerate(((0, "m"), (1, "m/s"))):
            ax = axes[row, col]
            for i in range(offset, n, 2):
                ax.plot(tr.t, tr.x[:, i], linewidth=0.9, label=names[i])
            _mark_phases(ax, phases, label=True)
            ax.set_ylabel(f"{tr.name}\n[{unit}]")
            ax.set_title(f"{tr.name}: {'displacements' if col == 0 else 'velocities'}", fontsize=10)
            _clip_to_finite(ax, tr.x[:, offset::2])
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_control(trajs: Sequence[Trajectory], phases: Sequence[Phase], path: Path) -> Path:
    """Fig. 4: control force per controller, with update (blue) and restart (red) markers."""
    fig, axes = plt.subplots(len(trajs), 1, figsize=(12, 2.4 * len(trajs)), sharex=True, squeeze=False)
    for ax, tr in zip(axes[:, 0], trajs):
        for j in range(tr.u.shape[1]):
            ax.step(tr.t, tr.u[:, j], where="pre", linewidth=0.9, color="k", label=f"$u_{j + 1}$")
        shown = set()
        for e in tr.events:
            if e.kind in (UPDATE, RESTART):
                color = "tab:blue" if e.kind == UPDATE else "tab:red"
                label = {UPDATE: "weights updated", RESTART: "change detected / restart"}[e.kind]
                ax.axvline(e.t, color=color, linestyle="--", linewidth=1.0,
                           label=None if e.kind in shown else label)
                shown.add(e.kind)
        _mark_phases(ax, phases, label=True)
        _clip_to_finite(ax, tr.u)
        ax.set_ylabel(f"{tr.name}\nforce [N]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_cost(trajs: Sequence[Trajectory], phases: Sequence[Phase], path: Path) -> Path:
    """Fig. 5: ``J(t) = ∫_0^t x'Qx + u'Ru`` of every controller (log scale: LQR diverges)."""
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for tr in trajs:
        J = tr.cumulative_cost
        ax.plot(tr.t[1:], J[1:], linewidth=1.2, label=f"{tr.name} (J = {J[-1]:.4g})")
    _mark_phases(ax, phases, label=True)
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("J(t)  [cost units]")
    ax.set_title("Objective functional J(t) (cumulative cost)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_gains(trajs: Sequence[Trajectory], phases: Sequence[Phase], Q: np.ndarray, R: np.ndarray,
               path: Path) -> Path | None:
    """Gain components of the learners (solid steps) against each phase's K* (dashed)."""
    learners = [tr for tr in trajs if tr.events and tr.initial_gain is not None]
    if not learners:
        return None
    n = learners[0].initial_gain.shape[1]
    fig, axes = plt.subplots(len(learners), 1, figsize=(12, 3.0 * len(learners)), sharex=True, squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, tr in zip(axes[:, 0], learners):
        times = [0.0] + [e.t for e in tr.events if e.gain is not None] + [tr.t[-1]]
        gains = [tr.initial_gain] + [e.gain for e in tr.events if e.gain is not None]
        gains.append(gains[-1])
        G = np.array([g[0] for g in gains])
        for i in range(n):
            ax.step(times, G[:, i], where="post", color=colors[i % len(colors)], label=f"$K_{{{i + 1}}}$")
        for phase in phases:
            opt = phase.optimal(Q, R)
            if opt is not None:
                for i in range(n):
                    ax.hlines(opt.K[0, i], phase.start, phase.end, colors=colors[i % len(colors)],
                              linestyles="--", linewidth=1.0)
        _mark_phases(ax, phases)
        ax.set_ylim(-3, 6)
        ax.set_ylabel(f"{tr.name}\ngain [N/m, N s/m]")
        ax.set_title(f"{tr.name}: policy gain K (solid) vs optimal K* of each phase (dashed)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=n)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_all(trajs: Sequence[Trajectory], phases: Sequence[Phase], Q: np.ndarray, R: np.ndarray,
             out: Path) -> list[Path]:
    """Write every figure into ``out``; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [plot_states(trajs, phases, out / "fig3_states.png"),
             plot_control(trajs, phases, out / "fig4_control.png"),
             plot_cost(trajs, phases, out / "fig5_cost.png")]
    gains = plot_gains(trajs, phases, Q, R, out / "gains.png")
    return paths + ([gains] if gains else [])


def _clip_to_finite(ax, values: np.ndarray) -> None:
    """Symmetric y-range of 1.2 x the largest finite value (NaN/inf samples are ignored)."""
    finite = np.abs(values[np.isfinite(values)])
    if finite.size and np.max(finite) > 0:
        lim = 1.2 * float(np.max(finite))
        ax.set_ylim(-lim, lim)


def plot_latency(latencies: dict[str, np.ndarray], path: Path, period: float | None = None) -> Path | None:
    """Histogram of the closed-loop latency of each plant (``PlantState.command_latency``).

    The latency of sample ``k`` runs from the publication of state ``k-1`` to the
    arrival, at the plant, of the command that answered it. Log-spaced bins on a log
    axis in milliseconds; the legend gives p50 / p99 / max and the samples without a
    command (NaN); a dotted line marks the control period.
    """
    finite = {name: 1e3 * np.asarray(v, float)[np.isfinite(v)] for name, v in latencies.items()}
    values = [v[v > 0] for v in finite.values() if np.any(v > 0)]
    if not values:
        return None
    lo, hi = min(float(v.min()) for v in values), max(float(v.max()) for v in values)
    bins = np.geomspace(lo / 1.05, hi * 1.05, 80) if hi > lo else np.array([lo / 1.1, hi * 1.1])
    fig, ax = plt.subplots(figsize=(10, 4.5 + 0.2 * len(finite)))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (name, v) in enumerate(finite.items()):
        color = colors[i % len(colors)]
        missing = int(np.size(latencies[name]) - v.size)
        if v.size == 0:
            continue
        p50, p99 = np.percentile(v, [50, 99])
        label = f"{name}: p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {v.max():.3f} ms ({v.size} samples"
        label += f", {missing} without command)" if missing else ")"
        ax.hist(v[v > 0], bins=bins, histtype="step", linewidth=1.4, color=color, label=label)
        ax.axvline(p50, color=color, linestyle="--", linewidth=0.9)
        ax.axvline(p99, color=color, linestyle="-.", linewidth=0.9)
    if period:
        ax.axvline(1e3 * period, color="0.3", linestyle=":", linewidth=1.4, label=f"control period {1e3 * period:g} ms")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("closed-loop latency: state published -> command received at the plant [ms]")
    ax.set_ylabel("samples")
    ax.set_title("Closed-loop latency (dashed: p50, dash-dot: p99)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
