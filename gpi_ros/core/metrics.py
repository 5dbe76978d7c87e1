"""Figures of merit of a run: cost per phase, gain error, detection delay, stability.

Used by ``gpi-ros sim`` (phases from the scenario) and by ``gpi-ros analyze``
(phases from the recorded ``plant_params``), so both report the same quantities
computed by the same code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .events import REJECTED, RESTART, STALLED, UPDATE, WITHDRAWN
from .lqr import is_hurwitz, lqr
from .runner import Trajectory
from .scenario import Scenario
from .windowing import TIME_TOLERANCE

#: Gain error below which a learner counts as converged (issue: "within 1 % of K*").
CONVERGED_GAIN_ERROR = 0.01


@dataclass(frozen=True)
class Phase:
    """A stretch of constant plant parameters ``[start, end)``.

    ``kind`` says how it begins: ``"initial"``, ``"step"`` (the parameters jumped),
    ``"ramp"`` (they drift over the phase towards ``parameters``, the model given) or
    ``"after_ramp"`` (constant again; no change at its start). ``A, B`` of a nonlinear plant
    are its linearization at ``x = 0`` when it has one.
    """

    start: float
    end: float
    A: np.ndarray | None
    B: np.ndarray | None
    parameters: dict
    kind: str = "step"

    @property
    def changed(self) -> bool:
        """True when the dynamics change at the phase start (a detection is expected)."""
        return self.kind in ("step", "ramp")

    def optimal(self, Q: np.ndarray, R: np.ndarray):
        """LQR solution of this phase's true model (None for a nonlinear plant)."""
        return None if self.A is None else lqr(self.A, self.B, Q, R)


def phases_from_scenario(scenario: Scenario) -> list[Phase]:
    """Phases between the scenario's events, with each phase's true model."""
    plants = scenario.phase_kinds()
    phases = []
    for i, (start, plant, kind) in enumerate(plants):
        end = plants[i + 1][0] if i + 1 < len(plants) else scenario.duration
        model = plant.linearization()
        phases.append(Phase(start, end, None if model is None else np.array(model[0]),
                            None if model is None else np.array(model[1]), plant.parameters, kind))
    return phases


def relative_gain_error(K: np.ndarray | None, K_opt: np.ndarray | None) -> float | None:
    """``||K - K*|| / ||K*||`` (Frobenius), None when either is unknown."""
    if K is None or K_opt is None:
        return None
    return float(np.linalg.norm(K - K_opt) / np.linalg.norm(K_opt))


def summarize_trajectory(traj: Trajectory, phases: list[Phase], Q: np.ndarray, R: np.ndarray) -> dict:
    """Summary of one controller's run (the per-controller block of ``summary.json``).

    Per phase: ``J``, ``V*(x(start)) = x'P*x`` of that phase's model
    (``optimal_cost_from_phase_start``) and their ratio ``J_over_V``: ``V*`` is the
    infinite-horizon optimum from that state, so on a constant linear phase no controller
    gets ``J`` below ``V*`` minus the optimal cost still to come after the phase end (the
    LQR of the paper's nominal phase: 0.716, its slow mode has not decayed at 30 s); the gain error against ``K*`` at the phase end, the number of restarts, of
    updates withdrawn (on probation, :data:`~gpi_ros.core.events.WITHDRAWN`) and of refused windows, the probing time and the cost ``J`` spent while probing. Detection
    delays are listed for every phase after the first (None where nothing was detected); a
    phase that begins without a change (``after_ramp``) has no expected detection.
    """
    J_phases, gain_errors, stable, delays, convergence, v_opt = [], [], [], [], [], []
    ratios, restarts, withdrawn, refused, probe_time, probe_cost = [], [], [], [], [], []
    dt = traj.t[1] - traj.t[0] if len(traj.t) > 1 else 0.0
    for i, phase in enumerate(phases):
        # step k covers [t_{k-1}, t_k): it belongs to the phase containing t_{k-1}
        starts = traj.t - (traj.t[1] - traj.t[0] if len(traj.t) > 1 else 0.0)
        in_phase = (starts >= phase.start - TIME_TOLERANCE) & (starts < phase.end - TIME_TOLERANCE) & (traj.t > 0)
        J = float(np.sum(traj.step_cost[in_phase]))
        J_phases.append({"start": phase.start, "end": phase.end, "J": J})
        probed = in_phase & traj.probing if traj.probing is not None else np.zeros_like(in_phase)
        probe_time.append(float(np.count_nonzero(probed) * dt))
        probe_cost.append(float(np.sum(traj.step_cost[probed])))
        inside = [e for e in traj.events if phase.start - TIME_TOLERANCE <= e.t < phase.end - TIME_TOLERANCE]
        restarts.append(sum(e.kind == RESTART for e in inside))
        withdrawn.append(sum(e.kind == WITHDRAWN for e in inside))
        refused.append(sum(e.kind == REJECTED and e.reason.startswith("window refused") for e in inside))
        opt = phase.optimal(Q, R)
        K_end = traj.gain_before(phase.end) if i + 1 < len(phases) else traj.final_gain
        gain_errors.append(relative_gain_error(K_end, None if opt is None else opt.K))
        stable.append(None if K_end is None or phase.A is None else is_hurwitz(phase.A - phase.B @ K_end))
        k0 = int(np.searchsorted(traj.t, phase.start - TIME_TOLERANCE))
        x_start = traj.x[min(k0, len(traj.t) - 1)]
        v_opt.append(None if opt is None else float(x_start @ opt.P @ x_start))
        ratios.append(None if opt is None or v_opt[-1] <= 0 else J / v_opt[-1])
        convergence.append(_convergence_time(traj, phase, None if opt is None else opt.K))
        if i > 0:  # a drift may be detected after it ended: look until the end of the phase after it
            until = phases[i + 1].end if phase.kind == "ramp" and i + 1 < len(phases) else phase.end
            first = [e.t for e in traj.events if e.kind == RESTART and phase.start - TIME_TOLERANCE <= e.t < until]
            delays.append(first[0] - phase.start if first else None)
    return {
        "J_phases": J_phases,
        "J_total": float(np.sum(traj.step_cost)),
        "optimal_cost_from_phase_start": v_opt,
        "J_over_V": ratios,
        "restarts": restarts,
        "withdrawn": withdrawn,
        "windows_refused": refused,
        "probing_time_s": probe_time,
        "probing_J": probe_cost,
        "gain_error": gain_errors,
        "convergence_time_s": convergence,
        "stable": stable,
        "detection_delay_s": delays,
        "final_gain": None if traj.final_gain is None else traj.final_gain.tolist(),
        "final_P": None if traj.final_P is None else traj.final_P.tolist(),
        # each notice with the first accepted update after it (None: it never learned again)
        "stalled": [{"t": e.t, "reason": e.reason,
                     "learned_again_t": next((u.t for u in traj.events if u.kind == UPDATE and u.t > e.t), None)}
                    for e in traj.events if e.kind == STALLED],
        "events": [{"t": e.t, "kind": e.kind, "residual": _finite_or_none(e.residual),
                    "residual_normalized": _finite_or_none(e.residual_normalized),
                    "cond_phi": _finite_or_none(e.cond_phi), "reason": e.reason} for e in traj.events],
    }


def summarize(scenario: Scenario, trajectories: dict[str, Trajectory]) -> dict:
    """``summary.json`` content of an offline run."""
    phases = phases_from_scenario(scenario)
    return {
        "scenario": scenario.name,
        "duration": scenario.duration,
        "rate_hz": scenario.rate_hz,
        "phases": [_phase_dict(p, scenario.Q, scenario.R) for p in phases],
        "controllers": {name: summarize_trajectory(tr, phases, scenario.Q, scenario.R)
                        for name, tr in trajectories.items()},
    }


def _phase_dict(phase: Phase, Q: np.ndarray, R: np.ndarray) -> dict:
    opt = phase.optimal(Q, R)
    return {"start": phase.start, "end": phase.end, "parameters": phase.parameters, "kind": phase.kind,
            "K_opt": None if opt is None else opt.K.tolist(),
            "P_opt": None if opt is None else opt.P.tolist()}


def _convergence_time(traj: Trajectory, phase: Phase, K_opt: np.ndarray | None) -> float | None:
    """Time from the phase start until the gain is within 1 % of K* for the rest of the phase."""
    if K_opt is None or traj.initial_gain is None:
        return None
    changes = [(phase.start, traj.gain_at(phase.start))]
    changes += [(e.t, e.gain) for e in traj.events if phase.start < e.t < phase.end and e.gain is not None]
    converged_since = None
    for t, K in changes:
        err = relative_gain_error(K, K_opt)
        if err is not None and err <= CONVERGED_GAIN_ERROR:
            converged_since = t if converged_since is None else converged_since
        else:
            converged_since = None
    return None if converged_since is None else converged_since - phase.start


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None
