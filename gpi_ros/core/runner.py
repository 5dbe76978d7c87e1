"""Offline closed-loop simulation of a scenario, one controller at a time.

Timing convention (the same as the ROS plant node): sample ``k`` is the state
``x_k = x(t_k)``, ``t_k = k / rate_hz``, together with the input ``u_{k-1}`` applied
over ``[t_{k-1}, t_k)``. The controller observes sample ``k``, then computes
``u_k = act(t_k, x_k)``, which the plant holds over the next period (exact ZOH).
An event at time ``t_e`` applies at the first sample with ``t_k >= t_e``, before
the controller sees it; during a ramp event (a drift over ``[t_e, t_e + ramp]``) each step
of its staircase (:data:`~gpi_ros.core.scenario.RAMP_STEP`) applies at the first sample at or
after the step's start. With a sensor model (``scenario.sensor``) the controller
observes ``y_k`` (noisy) instead of ``x_k``, and a dropped sample is not observed:
the plant holds the previous command over that period, as the plant node does.

For a linear plant and a controller that is a fixed gain until its next decision
time, the runner rolls the closed loop forward in one vectorized block and feeds
the samples in a batch; the result equals the sample-by-sample loop
(``chunked=False``) up to rounding, which the tests check.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping

import numpy as np

from .controllers import Controller
from .errors import ConfigError
from .events import LearnerEvent
from .scenario import RAMP_STEP, Scenario, build_controller, parse_scenario
from .windowing import TIME_TOLERANCE


@dataclass
class Trajectory:
    """One controller's closed-loop run.

    Attributes
    ----------
    name
        Controller name.
    t
        Sample times ``(N + 1,)``.
    x
        States ``(N + 1, n)``.
    u
        ``u[k]`` applied over ``[t_{k-1}, t_k)``, ``(N + 1, m)``; ``u[0] = 0``.
    step_cost
        Exact ``∫ x'Qx + u'Ru`` over ``[t_{k-1}, t_k)``; ``step_cost[0] = 0``.
    events
        Learner events, in time order.
    initial_gain
        Gain at ``t = 0`` (None for a nonlinear policy).
    final_gain, final_P
        Gain and value matrix at the end (``final_P`` None for a fixed gain).
    probing
        ``probing[k]``: the learner's probing signal was on over ``[t_{k-1}, t_k)`` (``(N + 1,)``).

    For a learner with a nonlinear value basis (:class:`~gpi_ros.core.basis.PolynomialBasis`)
    the gains (events, initial, final) are those of the policy's linearization at ``x = 0``,
    ``K = R⁻¹B'P₂`` with ``P₂`` the value's quadratic part (see :func:`local_gain`).
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    step_cost: np.ndarray
    events: list[LearnerEvent] = field(default_factory=list)
    initial_gain: np.ndarray | None = None
    final_gain: np.ndarray | None = None
    final_P: np.ndarray | None = None
    probing: np.ndarray | None = None

    @property
    def cumulative_cost(self) -> np.ndarray:
        """``J(t_k) = ∫_0^{t_k} x'Qx + u'Ru`` (Fig. 5 of the paper)."""
        return np.cumsum(self.step_cost)

    def gain_at(self, t: float) -> np.ndarray | None:
        """Gain in force just after time ``t`` (after any event at ``t``)."""
        gain = self.initial_gain
        for event in self.events:
            if event.t <= t + TIME_TOLERANCE and event.gain is not None:
                gain = event.gain
        return gain

    def gain_before(self, t: float) -> np.ndarray | None:
        """Gain in force just before time ``t`` (the last one of the preceding phase)."""
        gain = self.initial_gain
        for event in self.events:
            if event.t < t - TIME_TOLERANCE and event.gain is not None:
                gain = event.gain
        return gain


def simulate(scenario: Scenario, controller: Controller, name: str = "controller", chunked: bool = True) -> Trajectory:
    """Run ``controller`` on ``scenario`` for its whole duration."""
    N, dt = scenario.steps, scenario.dt
    n, m = scenario.plant.n, scenario.plant.m
    t = np.arange(N + 1) * dt
    X = np.zeros((N + 1, n))
    U = np.zeros((N + 1, m))
    cost = np.zeros(N + 1)
    event_steps = [max(0, math.ceil(ev.t * scenario.rate_hz - 1e-9)) for ev in scenario.events]
    pending = list(zip(event_steps, scenario.events))
    plant = scenario.plant
    x = scenario.x0.copy()
    events: list[LearnerEvent] = []
    initial_gain = None if controller.policy_gain is None else controller.policy_gain.copy()
    sensor = scenario.sensor
    u_held = np.zeros(m)
    probing = np.zeros(N + 1, dtype=bool)
    ramp = None  # (event, parameters at its start, plant at its start) while a drift runs
    ramp_step, ramp_next = -1, N  # the drift's current step, the sample where the next one starts
    k = 0
    while True:
        while pending and pending[0][0] == k:  # plant events at this sample
            _, ev = pending.pop(0)
            if ev.ramp > 0:
                ramp, ramp_step = (ev, {name: plant.parameters[name] for name in ev.set}, plant), -1
            else:
                plant = plant.with_parameters(ev.set)
            if ev.reset_state:
                x = (scenario.x0 if ev.x0 is None else ev.x0).copy()
                events += controller.notify_state_reset(t[k])
        if ramp is not None:  # drift: the parameters of this sample's staircase step
            ev, start, base = ramp
            j = ev.ramp_steps(t[k])
            if j != ramp_step:
                plant, ramp_step = base.with_parameters(ev.parameters_at(start, t[k])), j
            if j * RAMP_STEP >= ev.ramp - TIME_TOLERANCE:  # the drift has reached the target
                ramp = None
            else:
                ramp_next = max(k + 1, math.ceil((ev.t + (j + 1) * RAMP_STEP) * scenario.rate_hz - 1e-9))
        X[k] = x
        if sensor.active:  # the controller sees measurements; a dropped sample gets no new command
            y = sensor.measure(x, k)
            if y is not None:
                events += controller.observe(t[k], y, U[k])
                u_held = np.asarray(controller.act(t[k], y), float)
            if k == N:
                break
            x, cost[k + 1] = plant.step(x, u_held, dt, scenario.Q, scenario.R)
            U[k + 1] = u_held
            probing[k + 1] = bool(getattr(controller, "probing_active", False))
            k += 1
            continue
        events += controller.observe(t[k], x, U[k])
        if k == N:
            break
        K = controller.gain
        zoh = plant.zoh(dt, scenario.Q, scenario.R) if chunked and K is not None and hasattr(plant, "zoh") else None
        if zoh is None:
            u = np.asarray(controller.act(t[k], x), float)
            x, cost[k + 1] = plant.step(x, u, dt, scenario.Q, scenario.R)
            U[k + 1] = u
            probing[k + 1] = bool(getattr(controller, "probing_active", False))
            k += 1
            continue
        # fixed gain until the next decision or event: one vectorized block
        decision = controller.next_decision_time
        if np.isfinite(decision):
            k_decision = max(k + 1, math.ceil((decision - TIME_TOLERANCE) / dt - 1e-9))
        else:
            k_decision = N if decision > 0 else k + 1
        k_end = min(k_decision, pending[0][0] if pending else N, N, ramp_next if ramp is not None else N)
        k_end = max(k_end, k + 1)
        Xb, Ub, cb = zoh.rollout(x, K, k_end - k)
        X[k + 1 : k_end + 1] = Xb[1:]
        U[k + 1 : k_end + 1] = Ub
        cost[k + 1 : k_end + 1] = cb
        if k_end - k > 1:  # samples strictly inside the block take no decision
            events += controller.observe_batch(t[k + 1 : k_end], X[k + 1 : k_end], U[k + 1 : k_end])
        x = Xb[-1].copy()
        k = k_end
    final_gain = controller.policy_gain
    final_P = getattr(controller, "value_matrix", None)
    if final_gain is None and local_gain(controller, getattr(controller, "weights", None)) is not None:
        initial_gain = local_gain(controller, getattr(controller, "W0", None))
        final_gain = local_gain(controller, controller.weights)
        final_P = controller.basis.quadratic_matrix(controller.weights)
        events = [replace(e, gain=local_gain(controller, e.weights)) for e in events]
    return Trajectory(name=name, t=t, x=X, u=U, step_cost=cost, events=events, initial_gain=initial_gain,
                      final_gain=None if final_gain is None else final_gain.copy(),
                      final_P=None if final_P is None else np.array(final_P), probing=probing)


def local_gain(controller: Controller, weights: np.ndarray | None) -> np.ndarray | None:
    """Gain of the linearization at ``x = 0`` of a GPI policy with a polynomial value basis.

    With ``V = W'φ = x'P₂x + O(|x|⁴)`` and a constant input map ``B``, the greedy policy
    ``u = -½R⁻¹B'∇V`` (eq. 14) is ``-R⁻¹B'P₂ x + O(|x|³)``. None when the controller has no
    such basis, no constant ``B`` or no weights.
    """
    basis = getattr(controller, "basis", None)
    B = getattr(controller, "B", None)
    if weights is None or B is None or not hasattr(basis, "quadratic_matrix"):
        return None
    return np.linalg.solve(controller.R, B.T @ basis.quadratic_matrix(weights))


def run_scenario(scenario: Scenario, names: list[str] | None = None, chunked: bool = True,
                 progress: Callable[[str], None] | None = None) -> dict[str, Trajectory]:
    """Simulate every controller of the scenario (or those in ``names``), side by side."""
    results: dict[str, Trajectory] = {}
    selected = names or scenario.names()
    for i, name in enumerate(selected, 1):
        spec = scenario.controller(name)
        if progress:
            progress(f"[{i}/{len(selected)}] simulating {name} ({spec.type}), {scenario.duration:g} s at "
                     f"{scenario.rate_hz:g} Hz")
        results[name] = simulate(scenario, build_controller(spec, scenario), name=name, chunked=chunked)
    return results


def simulate_entry(source: Mapping[str, Any], name: str, entry: Mapping[str, Any] | None = None,
                   chunked: bool = True) -> tuple[Scenario, Trajectory]:
    """Controller entry ``name`` of a scenario mapping, parsed and run on its own.

    The mapping (a parsed scenario YAML) keeps its plant, cost, x0 and events; its ``controllers``
    become ``{name: entry}`` (``entry`` defaults to the mapping's own entry of that name). A suite
    file's entries are run this way one at a time, so that one entry the loader refuses (a
    :class:`~gpi_ros.core.errors.ConfigError` naming its field, raised here) does not keep the others
    from running. Returns the one-entry scenario (for :func:`gpi_ros.core.metrics.summarize`) and the
    trajectory of :func:`simulate`.
    """
    if entry is None:
        if name not in (source.get("controllers") or {}):
            raise ConfigError(f"controllers.{name}", "no such controller entry")
        entry = source["controllers"][name]
    scenario = parse_scenario({**source, "controllers": {name: entry}})
    return scenario, simulate(scenario, build_controller(scenario.controller(name), scenario), name=name,
                              chunked=chunked)


def stderr_progress(message: str) -> None:
    """Default progress sink: one line on stderr."""
    print(message, file=sys.stderr, flush=True)
