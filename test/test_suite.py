"""The public plant suite (config/suite/*.yaml): K* per phase from CARE, and a fast subset of
plant x learner runs asserted against it.

The fast subset keeps each file's plant, cost, x0, damages and learner entries but shortens the
phases (``FAST_PHASE`` s each, a drift over ``FAST_RAMP`` s), so that every plant x learner pair
runs in about a second; the model-free learners run the chains of 3 to 6 masses at the files'
own phase lengths (``FULL_LENGTH``: their first fits need 10-50 s of probed rows, docs/suite.md).
bench/suite.py runs the full-length suite (docs/suite.md).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.linalg import solve_continuous_are

from gpi_ros.core.metrics import phases_from_scenario, summarize
from gpi_ros.core.runner import simulate, simulate_entry
from gpi_ros.core.scenario import build_controller, parse_scenario

SUITE = Path(__file__).resolve().parents[1] / "config" / "suite"
PLANTS = sorted(p.stem for p in SUITE.glob("*.yaml"))
FAST_PHASE = 12.0
FAST_RAMP = 4.0


def load(name: str) -> dict:
    return yaml.safe_load((SUITE / f"{name}.yaml").read_text())


def fast(data: dict, controller: str) -> dict:
    """The plant with phases of FAST_PHASE s (a drift over FAST_RAMP s) and one controller."""
    out = copy.deepcopy(data)
    t = 0.0
    events = []
    for event in out.get("events") or []:
        t += FAST_PHASE
        event = dict(event, t=t)
        if event.get("ramp"):
            event["ramp"] = FAST_RAMP
            t += FAST_RAMP
        events.append(event)
    out["events"] = events
    out["duration"] = t + FAST_PHASE
    out["controllers"] = {controller: out["controllers"][controller]}
    return out


def independent_model(plant: dict, changes: dict) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of a suite plant with ``changes`` applied, built here from the physics, not by the
    package: ``M q'' = -K_s q + F u`` for a chain (K_s tridiagonal from the springs), or the
    matrices of a linear plant with the elements set (1-based names ``A[i,j]``)."""
    if plant["type"] == "linear":
        A, B = np.array(plant["A"], float), np.array(plant["B"], float)
        for name, value in changes.items():
            i, j = (int(v) - 1 for v in name[2:-1].split(","))
            (A if name[0] == "A" else B)[i, j] = value
        return A, B
    masses = np.array(plant["masses"], float)
    springs = np.array(plant["springs"], float)
    for name, value in changes.items():
        (masses if name[0] == "m" else springs)[int(name[1:]) - 1] = value
    N = masses.size
    Ks = np.diag(springs[:-1] + springs[1:]) - np.diag(springs[1:-1], 1) - np.diag(springs[1:-1], -1)
    actuated = plant.get("actuated", [N])
    F = np.zeros((N, len(actuated)))
    for col, a in enumerate(actuated):
        F[a - 1, col] = 1.0
    # state [q1, q1', q2, q2', ...]: interleave positions and velocities
    A = np.zeros((2 * N, 2 * N))
    B = np.zeros((2 * N, len(actuated)))
    A[0::2, 1::2] = np.eye(N)
    A[1::2, 0::2] = -Ks / masses[:, None]
    B[1::2] = F / masses[:, None]
    return A, B


def care_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


def test_suite_has_the_plants_the_issue_asks_for():
    kinds = {name: load(name) for name in PLANTS}
    assert len(kinds) >= 10
    chains = {len(d["plant"]["masses"]) for d in kinds.values() if d["plant"]["type"] == "mass_spring"}
    assert chains >= {2, 3, 4, 5, 6}
    assert any(e.get("ramp") for d in kinds.values() for e in d.get("events") or [])          # a drift
    assert any(len(d.get("events") or []) >= 2 for d in kinds.values())                      # two damages
    assert any(d["plant"]["type"] == "duffing_chain" for d in kinds.values())                 # nonlinear
    assert any(len(d["plant"].get("actuated", [])) == 2 for d in kinds.values())              # m = 2
    for d in kinds.values():  # learner entries: type and initial_gain (gpi: + the Duffing basis, adaptive: + model)
        for entry in d["controllers"].values():
            if entry["type"] in ("gpi", "offpolicy", "adaptive_lqr"):
                assert set(entry) <= {"type", "initial_gain", "basis", "model"}


@pytest.mark.parametrize("name", PLANTS)
def test_summary_reports_each_phases_care_gain(name):
    data = load(name)
    reference = dict(data, controllers={"lqr": {"type": "lqr"}})
    scenario = parse_scenario(reference)
    Q, R = scenario.Q, scenario.R
    changes: dict[str, float] = {}
    expected = [independent_model(data["plant"], changes)]
    for event in data.get("events") or []:
        changes.update(event.get("set") or {})
        expected.append(independent_model(data["plant"], changes))
        if event.get("ramp"):
            expected.append(expected[-1])  # the drift phase and the constant phase after it
    traj = simulate(scenario, build_controller(scenario.controller("lqr"), scenario), name="lqr") \
        if data["plant"]["type"] != "duffing_chain" and scenario.plant.n <= 4 else None
    summary = summarize(scenario, {"lqr": traj} if traj is not None else {})
    assert len(summary["phases"]) == len(expected)
    for phase, (A, B) in zip(summary["phases"], expected):
        K_star = care_gain(A, B, Q, R)
        np.testing.assert_allclose(phase["K_opt"], K_star, rtol=1e-7, atol=1e-9)
    for phase, plant_phase in zip(summary["phases"], phases_from_scenario(scenario)):
        assert phase["kind"] == plant_phase.kind
    if traj is not None:  # V* of the first phase is x0'P*x0 of the true model
        P = solve_continuous_are(*expected[0], Q, R)
        x0 = np.array(data["x0"], float)
        assert summary["controllers"]["lqr"]["optimal_cost_from_phase_start"][0] == pytest.approx(x0 @ P @ x0)


#: plants whose phases the model-free learners need at full length (30 s; 60 s for the 5- and 6-mass chains)
FULL_LENGTH = {"chain3_stiffness_loss", "chain4_drift", "chain5_spring_break", "chain6_two_damages"}


def _run_fast(name: str, controller: str, full_length: bool = False) -> tuple[dict, object]:
    """(summary, trajectory) of one suite entry, on the fast subset's phases (or the file's own)."""
    data = load(name)
    scenario, traj = simulate_entry(data if full_length else fast(data, controller), controller)
    return summarize(scenario, {controller: traj}), traj


#: pairs the learner cannot do from a linear model of the Duffing chain: its quadratic value /
#: linear model is fitted on large-amplitude data, where the cubic spring matters (docs/suite.md)
NONLINEAR_BIAS = {("duffing", "offpolicy"), ("duffing", "adaptive_lqr"), ("duffing", "adaptive_lqr_b")}


def check_learns_each_phase(summary: dict, controller: str) -> None:
    """Each constant phase ends stable within 1 % of its K*, a step damage is detected within 1 s,
    no restart in the first phase (no change there)."""
    c = summary["controllers"][controller]
    phases = summary["phases"]
    for i, (phase, err, stable) in enumerate(zip(phases, c["gain_error"], c["stable"])):
        if phase["kind"] == "ramp":  # no fixed K* while drifting (a 4 s drift outruns the estimate)
            continue
        assert stable, f"phase {i} ends unstable"
        assert err <= 0.01, f"phase {i}: gain error {err:.3g} > 1 % of K*"
    assert c["restarts"][0] == 0, "restart in the first phase (no change there)"
    for i, phase in enumerate(phases[1:], 1):
        if phase["kind"] == "step":
            delay = c["detection_delay_s"][i - 1]
            assert delay is not None and delay <= 1.0, f"phase {i}: detection delay {delay}"


@pytest.mark.parametrize("name", PLANTS)
@pytest.mark.parametrize("controller", ["adaptive_lqr", "adaptive_lqr_b"])
def test_adaptive_lqr_defaults_learn_each_phase(name, controller):
    if (name, controller) in NONLINEAR_BIAS:
        pytest.skip("certainty equivalence with a linear model of a nonlinear plant: biased (docs/suite.md)")
    summary, _ = _run_fast(name, controller)
    check_learns_each_phase(summary, controller)


#: (plant, learner) pairs whose 12 s phases of the fast subset are too short to learn: under the safe
#: policy the Duffing chain's state stays where the cubic spring matters for tens of seconds (slowest
#: mode 0.059 1/s), so at 12 s no early fit has held yet and the safe policy is in force (153 % off K*);
#: the file's 120 s phases are learned (the next test). Strict: a learner that gets there sooner must
#: update this set
PHASES_TOO_SHORT_IN_THE_FAST_SUBSET = {("duffing", "gpi"), ("duffing", "offpolicy")}


@pytest.mark.parametrize("name", PLANTS)
@pytest.mark.parametrize("controller", ["gpi", "offpolicy"])
def test_model_free_learner_defaults_learn_each_phase(name, controller, request):
    if (name, controller) in PHASES_TOO_SHORT_IN_THE_FAST_SUBSET:
        request.applymarker(pytest.mark.xfail(reason="12 s phases: the Duffing chain's state has not decayed to "
                                                     "where an early fit holds (the file's 120 s phases: next test)",
                                              strict=True))
    full = name in FULL_LENGTH
    summary, traj = _run_fast(name, controller, full_length=full)
    check_learns_each_phase(summary, controller)
    for notice in summary["controllers"][controller]["stalled"]:  # a "cannot learn" note says if it learned again
        later = [e.t for e in traj.events if e.kind == "update" and e.t > notice["t"]]
        assert notice["learned_again_t"] == (min(later) if later else None)
    if load(name)["plant"]["type"] != "duffing_chain":
        check_every_applied_gain_stabilizes(load(name) if full else fast(load(name), controller), traj)


@pytest.mark.parametrize("controller", ["gpi", "offpolicy"])
def test_model_free_defaults_find_the_duffing_chains_local_gain_in_the_files_phases(controller):
    # what the defaults do reach on the Duffing chain (issue 12 goal 2): with the file's 120 s phases the
    # state decays to where the linearization holds, and each phase ends stable within 1 % of K* of the
    # linearization, the damage detected within 1 s
    summary, traj = _run_fast("duffing", controller, full_length=True)
    c = summary["controllers"][controller]
    assert [p["start"] for p in summary["phases"]] == [0.0, 120.0]
    for i, (err, stable) in enumerate(zip(c["gain_error"], c["stable"])):
        assert stable and err <= 0.01, f"phase {i}: gain error {err:.3g}, stable {stable}"
    assert c["detection_delay_s"][0] is not None and c["detection_delay_s"][0] <= 1.0
    # early fits that did not hold where their policy led are withdrawn in both phases (test/test_withdrawal.py):
    # the dynamics check (the class of monomials of degrees 1 and 3 holds this plant) finds one plant at
    # each, so the only restart is the damage's (before the check gpi 1 / 2, offpolicy 2 / 4; before
    # withdrawals 2 / 2 and 3 / 6)
    assert all(w >= 1 for w in c["withdrawn"])
    assert c["restarts"] == [0, 1], c["restarts"]
    damage = next(e for e in traj.events if e.kind == "restart")
    assert 120.0 < damage.t <= 121.0
    # a "cannot learn" notice after an update of the same episode says whose gain is in force (a
    # withdrawn update gives way to the one before it)
    in_force: list[float] = []
    for e in traj.events:
        if e.kind == "update":
            in_force.append(e.t)
        elif e.kind == "withdrawn":
            in_force.pop()
        elif e.kind == "restart":
            in_force.clear()
        elif e.kind == "stalled":
            if in_force:
                assert f"the gain in force is from the update at {in_force[-1]:.6g} s" in e.reason
            else:
                assert "the gain in force" not in e.reason


def check_every_applied_gain_stabilizes(data: dict, traj) -> None:
    """Every gain a learner applied (its updates) stabilizes the true plant of that moment (the model
    built here from the physics): a learner must never apply a gain its data call destabilizing."""
    models, changes, t_change = [], {}, [0.0]
    models.append(independent_model(data["plant"], changes))
    for event in data.get("events") or []:
        changes.update(event.get("set") or {})
        models.append(independent_model(data["plant"], changes))
        t_change.append(event["t"] + (event.get("ramp") or 0.0))
    drifting = [(e["t"], e["t"] + e["ramp"]) for e in data.get("events") or [] if e.get("ramp")]
    for event in traj.events:
        if event.kind != "update" or any(a <= event.t < b for a, b in drifting):
            continue
        A, B = models[int(np.searchsorted(t_change, event.t, side="right")) - 1]
        poles = np.linalg.eigvals(A - B @ event.gain)
        assert poles.real.max() < 0, f"update at {event.t:.2f} s applied a destabilizing gain (poles {poles})"


def test_gpi_with_the_polynomial_basis_learns_the_duffing_chains_local_gain():
    # the quadratic part of the nonlinear optimal value is the CARE solution of the linearization
    # (Taylor series of the HJB at 0), so the learned policy's linear part approaches K*_lin; with
    # probing on all the time (45 features need it) and two windows of memory; the nominal plant
    # for 30 s: the early fits of a 45-feature value on few rows generalize poorly, and the dynamics
    # check withdraws them (12 times until 23.1 s: the plant did not change); the window-end update at
    # 29.7 s ends within 0.01 % (at 22 s the early fit in force is 2.2 % off; before the dynamics check
    # one restart came instead, and 22 s were enough)
    data = load("duffing")
    data.update(duration=30.0, events=[], controllers={"gpi": data["controllers"]["gpi"]})
    data["controllers"]["gpi"].update(T=6.6, n=66, sweeps=20, cond_max=1e11, memory=2, probing={
        "kind": "sines", "amplitude": 0.3, "duration": 0.0, "components": 8, "f_min": 0.1, "f_max": 3.0, "seed": 1,
            "when": "restart", "scale": "absolute"})
    scenario = parse_scenario(data)
    traj = simulate(scenario, build_controller(scenario.controller("gpi"), scenario), name="gpi")
    c = summarize(scenario, {"gpi": traj})["controllers"]["gpi"]
    assert c["gain_error"][0] <= 0.01
    assert c["restarts"] == [0], c["restarts"]  # no change, no restart
    assert traj.final_gain is not None and traj.final_P is not None
