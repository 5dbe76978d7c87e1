"""Defaults that learn (issue 12, goals 2, 3 and 7): entries with only ``type`` and ``initial_gain``.

The plants are the issue's regression cases: a well-damped 4-state plant started from a gain
designed for a slightly different model, a 3-state open-loop-stable plant from K0 = 0, and a
3-mass chain whose right-wall spring loses 90 % at 30 s (the nominal K* is then unstable), and
the issue's 5-mass chain (n = 10, L = 55) whose right-wall spring loses 90 % at 30 s, far from
the initial displacement of mass 1: its residual grows slowly, and only the detector's rise rule
catches it within 1 s (the off-policy learner's detection took 1.6 s with ``delta2`` alone).
Truth: K* of each phase from python-control's CARE on the true model, never from the learner.
"""

from __future__ import annotations

import copy

import control
import numpy as np
import pytest

from gpi_ros.core.gpi import GpiConfig
from gpi_ros.core.metrics import summarize
from gpi_ros.core.offpolicy import OffPolicyConfig
from gpi_ros.core.runner import run_scenario, simulate_entry
from gpi_ros.core.scenario import load_scenario, parse_scenario
from gpi_ros.core.windowing import SUBINTERVAL

DAMPED_A = [[0, 1, 0, 0], [-4, -3, 1, 0], [0, 0, 0, 1], [1, 0, -5, -3.5]]  # eig -1.6 +- 1.7j, -1.6 +- 0.9j
STABLE_A = [[-0.2, 1, 0], [-1, -0.2, 1], [0, -1, -0.5]]                   # eig -0.27 +- 1.40j, -0.35


def _care_gain(A, B) -> np.ndarray:
    A, B = np.asarray(A, float), np.asarray(B, float)
    return control.lqr(A, B, np.eye(A.shape[0]), np.eye(B.shape[1]))[0]


def _damped_k0() -> list:
    # LQR of a model 10 % off in three entries: stabilizing, not optimal for the true plant
    A = np.asarray(DAMPED_A, float) * np.array([[1, 1, 1, 1], [1.1, 1.1, 1, 1], [1, 1, 1, 1], [1, 1, 1.1, 0.9]])
    return _care_gain(A, [[0], [0], [0], [1]]).tolist()


PLANTS = {
    "damped4": dict(plant={"type": "linear", "A": DAMPED_A, "B": [[0], [0], [0], [1]]}, x0=[0.1, 0, 0, 0],
                    duration=30.0, K0=_damped_k0(), events=[]),
    "stable3": dict(plant={"type": "linear", "A": STABLE_A, "B": [[0], [0], [1]]}, x0=[0.1, 0, 0],
                    duration=30.0, K0=[[0, 0, 0]], events=[]),
    "chain3": dict(plant={"type": "mass_spring", "masses": [1, 1, 1], "springs": [1, 1, 1, 10], "actuated": [3]},
                   x0=[0.1, 0, 0, 0, 0, 0], duration=60.0, K0=[[0, 0, 0, 0, 0, 4]],
                   events=[{"t": 30.0, "set": {"k4": 1.0}, "reset_state": True}]),
    "chain5": dict(plant={"type": "mass_spring", "masses": [1] * 5, "springs": [1, 1, 1, 1, 1, 10], "actuated": [5]},
                   x0=[0.1] + [0] * 9, duration=60.0, K0=[[0] * 9 + [4]],
                   events=[{"t": 30.0, "set": {"k6": 1.0}, "reset_state": True}]),
}


def _scenario(name: str, learner: str):
    p = PLANTS[name]
    return parse_scenario({"name": name, "duration": p["duration"], "rate_hz": 1000.0, "plant": p["plant"],
                           "x0": p["x0"], "events": p["events"],
                           "controllers": {learner: {"type": learner, "initial_gain": p["K0"]}}})


@pytest.mark.parametrize("learner", ["gpi", "offpolicy"])
@pytest.mark.parametrize("plant", sorted(PLANTS))
def test_defaults_learn_every_phase(plant, learner):
    scenario = _scenario(plant, learner)
    traj = run_scenario(scenario)[learner]
    s = summarize(scenario, {learner: traj})["controllers"][learner]
    phases = scenario.phase_plants()
    for i, (start, model) in enumerate(phases):
        end = phases[i + 1][0] if i + 1 < len(phases) else scenario.duration
        A, B = model.linearization()
        K_star = _care_gain(A, B)
        K_end = traj.gain_before(end) if i + 1 < len(phases) else traj.final_gain
        assert np.linalg.norm(K_end - K_star) / np.linalg.norm(K_star) <= 0.01, (plant, learner, i)
        assert np.all(np.linalg.eigvals(A - B @ K_end).real < 0)  # every phase ends stable
        restarts = [e.t for e in traj.events if e.kind == "restart" and start <= e.t < end]
        if i == 0:
            assert restarts == []  # no restart in a phase without a change
        else:  # the damage moves K* by far more than 5 %: detected within 1 s, once
            A0, B0 = phases[i - 1][1].linearization()
            assert np.linalg.norm(K_star - _care_gain(A0, B0)) / np.linalg.norm(K_star) > 0.05
            assert len(restarts) == 1 and restarts[0] - start <= 1.0
    assert not s["stalled"]
    J = [p["J"] for p in s["J_phases"]]
    assert all(j >= 0.9 * v for j, v in zip(J, s["optimal_cost_from_phase_start"]))  # (finite horizon)


def test_without_probing_the_well_damped_plant_is_refused_and_the_learner_says_so_once():
    # the measured failure: every window refused (cond(Phi) 5.6e8 ... 1e17); now it is said
    scenario = _scenario("damped4", "gpi")
    data = dict(scenario.source)
    data["controllers"] = {"gpi": {"type": "gpi", "initial_gain": PLANTS["damped4"]["K0"], "T": 6.6, "n": 30,
                                   "probing": {"kind": "none"}, "eager": False}}
    scenario = parse_scenario(data)
    traj = run_scenario(scenario)["gpi"]
    stalled = [e for e in traj.events if e.kind == "stalled"]
    assert len(stalled) == 1
    assert "not enough excitation" in stalled[0].reason and "probing is off" in stalled[0].reason
    s = summarize(scenario, {"gpi": traj})["controllers"]["gpi"]
    assert s["stalled"][0]["reason"] == stalled[0].reason
    updates = [e.t for e in traj.events if e.kind == "update" and e.t > stalled[0].t]
    assert s["stalled"][0]["learned_again_t"] == (updates[0] if updates else None)


def test_default_window_rule():
    # n = max(30, 3 L), T = n * 0.05 s; off-policy: n = max(40, 3 (L + m n_x)); paper mode: 6.6 s, 30
    assert (GpiConfig().validated(10).n, GpiConfig().validated(10).T) == (30, pytest.approx(30 * SUBINTERVAL))
    assert (GpiConfig().validated(55).n, GpiConfig().validated(55).T) == (165, pytest.approx(165 * SUBINTERVAL))
    paper = GpiConfig(mode="paper").validated(10)
    assert (paper.T, paper.n, paper.delta2, paper.probing.kind) == (6.6, 30, 1.0, "none")
    assert GpiConfig().validated(10).delta2 == 0.05
    assert OffPolicyConfig().validated(14).n == 42  # the paper plant: L + m n_x = 14
    assert OffPolicyConfig().validated(65).n == 195  # the 5-mass chain the old default refused (40 < 65)


def test_paper_experiment_relearns_near_the_optimal_cost():
    # goal 7 asks J[30,60] <= 1.2 V*_d(x0) = 0.0792. Over the probing seeds 0-7 the defaults give
    # 1.18-1.23 V*_d (gpi, mean 1.209) and 1.20-1.27 (offpolicy, mean 1.224): the seed-0 figure
    # 1.192 of the earlier detector was a draw below its own mean 1.211, so 1.2 is not held
    # robustly by either (bench/defaults_study.py prints the seed table, docs/algorithm.md).
    # Asserted: re-learning after the damage at near the optimal cost (the damping law alone
    # costs 2.5 V*_d, the healthy LQR is unstable), a detection within 0.2 s, the CARE gains.
    scenario = load_scenario("config/recommended.yaml")
    trajs = run_scenario(scenario, ["gpi", "offpolicy"])
    summary = summarize(scenario, trajs)["controllers"]
    A_d, B = scenario.phase_plants()[1][1].linearization()
    P_d = control.care(A_d, B, scenario.Q, scenario.R)[0]
    V_d = float(scenario.x0 @ P_d @ scenario.x0)  # 0.0660
    for name in ("gpi", "offpolicy"):
        s = summary[name]
        assert V_d <= s["J_phases"][1]["J"] <= 1.25 * V_d, name
        assert s["detection_delay_s"][0] <= 0.2
        assert max(s["gain_error"]) <= 1e-3


def test_the_entry_tuned_for_the_paper_experiment_meets_goal_7_at_every_probing_seed():
    # goal 7, "the best model-free configuration": the defaults with cond_max 1e10 (config/recommended.yaml
    # gpi_fast_relearn, only B known). Its first update after the damage comes ~0.6 s after it instead of
    # ~1.2 s; J[30,60] <= 1.2 V*_d at each of the probing seeds 0-7 (1.144-1.166 when written), V*_d from
    # python-control's CARE of the damaged plant, and the CARE gains at both phase ends
    scenario = load_scenario("config/recommended.yaml")
    A_d, B = scenario.phase_plants()[1][1].linearization()
    P_d = control.care(A_d, B, scenario.Q, scenario.R)[0]
    V_d = float(scenario.x0 @ P_d @ scenario.x0)
    entry = scenario.source["controllers"]["gpi_fast_relearn"]
    assert entry["cond_max"] == 1e10 and set(entry) == {"type", "cond_max", "W0"}
    for seed in range(8):
        one, traj = simulate_entry(copy.deepcopy(scenario.source), "g", {**entry, "probing": {"seed": seed}})
        s = summarize(one, {"g": traj})["controllers"]["g"]
        assert V_d <= s["J_phases"][1]["J"] <= 1.2 * V_d, seed
        assert max(s["gain_error"]) <= 1e-3 and all(s["stable"]) and s["detection_delay_s"][0] <= 0.15, seed
        first_damaged = next(e for e in traj.events if e.kind == "update" and e.t > 30.0)
        assert first_damaged.t - 30.0 <= 0.9, seed


def test_probing_cap_covers_the_rows_of_a_first_fit():
    # unset, the auto cap is max(30 s, LEARN_WINDOWS * T): the span of rows a learner without an estimate
    # fits on (6-mass chain: L = 78, n = 234, T = 11.7 s -> 46.8 s; the paper's plant keeps 30 s)
    big = GpiConfig().validated(78)
    assert big.T == pytest.approx(11.7) and big.probing.duration == pytest.approx(46.8)
    assert GpiConfig().validated(10).probing.duration == 30.0
    off = OffPolicyConfig().validated(78 + 12)
    assert off.probing.duration == pytest.approx(4 * off.T)
    given = GpiConfig(probing={"duration": 5.0}).validated(78)
    assert given.probing.duration == 5.0
    restart = GpiConfig(probing={"when": "restart", "scale": "absolute"}).validated(78)
    assert restart.probing.duration == 30.0  # when: restart keeps the old default
