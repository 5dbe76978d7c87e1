"""An update on probation (gpi_ros.core.windowing): a detection right after an update is a change only
if no single value fits the rows before it and those that revealed it.

- On the Duffing chain the first early fit of GPI (polynomial basis) does not predict the data of its
  own policy (|eps_l|/Psi_l 0.067 > delta2 at 16.9 s), while the plant's increments since the update
  are those of its rows (the dynamics check, gpi_ros.core.dynamics_check: the class of monomials of
  degrees 1 and 3 holds this plant): the update is withdrawn (back to the weights before it, every row
  kept), not a restart. Before the rule this was a restart at 16.9 s.
- On a linear plant damaged 0.05-0.1 s after an update the increments since are not those of the
  update's rows: a restart, as without probation, within the same delay.
- On the Duffing chain a damage 0.05 s after GPI's fourth update is a restart 0.10 s after it (the
  pooled value had withdrawn it twice, restarted after 1.50 s); after the off-policy learner's first
  early fit since a restart it is a restart too, where the check does not decide (its linear class
  does not hold the plant) and the value's tighter bound for a first update does (docs/suite.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from gpi_ros.core.events import RESTART, UPDATE, WITHDRAWN
from gpi_ros.core.gpi import GpiLearner
from gpi_ros.core.offpolicy import OffPolicyLearner
from gpi_ros.core.runner import simulate
from gpi_ros.core.windowing import POOLED_RISE_MAX_FIRST
from gpi_ros.core.scenario import build_controller, parse_scenario

SUITE = Path(__file__).resolve().parents[1] / "config" / "suite"


def _run(name: str, controller: str, **changes):
    data = yaml.safe_load((SUITE / f"{name}.yaml").read_text())
    data = dict(data, controllers={controller: data["controllers"][controller]}, **changes)
    scenario = parse_scenario(data)
    return simulate(scenario, build_controller(scenario.controller(controller), scenario), name=controller)


def test_an_early_fit_that_extrapolated_on_the_duffing_chain_is_withdrawn_not_a_restart():
    traj = _run("duffing", "gpi", duration=18.0, events=[])
    decisions = [e for e in traj.events if e.kind in (UPDATE, RESTART, WITHDRAWN)]
    assert not [e for e in decisions if e.kind == RESTART], [(e.t, e.kind, e.reason) for e in decisions]
    first = next(i for i, e in enumerate(decisions) if e.kind == WITHDRAWN)
    withdrawn, update = decisions[first], decisions[first - 1]
    assert update.kind == UPDATE and update.reason.startswith("early fit")
    assert withdrawn.t - update.t < 2.0
    assert "the increments in the class of monomials of degrees 1, 3 (B known)" in withdrawn.reason
    assert "the plant did not change, the fit extrapolated" in withdrawn.reason
    assert withdrawn.residual_normalized > 0.05  # what the detector saw: above delta2
    # back to the weights in force before the update (the start's W0: no earlier update)
    before = [e for e in traj.events if e.t < update.t]
    assert np.array_equal(withdrawn.weights, before[-1].weights)
    assert not np.array_equal(withdrawn.weights, update.weights)


@pytest.mark.parametrize("learner_type, cls, damage_at", [("gpi", GpiLearner, 0.8), ("offpolicy", OffPolicyLearner, 1.3)])
def test_a_damage_right_after_an_update_is_a_restart(monkeypatch, learner_type, cls, damage_at):
    # the paper's plant, k3 30 -> 0.3 N/m (no state reset) 0.05-0.1 s after the first early fit
    # (gpi at 0.75 s, offpolicy at 1.2 s): the update is on probation when the damage shows
    checks = []
    original = cls._withdraw_if_extrapolated

    def recorded(self, t, residual):
        result = original(self, t, residual)
        checks.append((t, result))
        return result

    monkeypatch.setattr(cls, "_withdraw_if_extrapolated", recorded)
    traj = _run("paper", learner_type, duration=4.0, events=[{"t": damage_at, "set": {"k3": 0.3}}])
    updates = [e.t for e in traj.events if e.kind == UPDATE]
    assert updates and updates[0] < damage_at < updates[0] + 0.15
    assert not [e for e in traj.events if e.kind == WITHDRAWN]
    restarts = [e.t for e in traj.events if e.kind == RESTART]
    assert restarts and damage_at < restarts[0] <= damage_at + 1.0
    # the check ran at that detection (the update was on probation): the increments since the update
    # are not those of its rows (the linear class holds this plant: it decides); the restart says so
    assert checks and checks[0][0] == restarts[0]
    event, note = checks[0][1]
    assert event is None and "the plant's increments changed" in note
    assert f"the increments in the linear class (B {'known' if learner_type == 'gpi' else 'fitted'})" in note
    restart = next(e for e in traj.events if e.kind == RESTART)
    assert restart.reason.endswith(note)


def test_an_estimate_restored_by_a_withdrawal_is_withdrawn_too_where_the_plant_did_not_change():
    # the off-policy learner on the Duffing chain: at 49.70 s its update of 48.35 s (past probation) no
    # longer predicts its policy's rows and the dynamics check finds one plant: withdrawn, the update of
    # 46.25 s in force again; 0.1 s later that one does not predict them either (0.0504 > delta2):
    # withdrawn too, to no estimate (K0, every row kept), and an early fit on the rows follows at once.
    # Before: a restart at 49.8 s (rows cleared), in a phase without a change
    traj = _run("duffing", "offpolicy", duration=52.0, events=[])
    assert not [e for e in traj.events if e.kind == RESTART]
    pairs = [(a, b) for a, b in zip(traj.events, traj.events[1:]) if a.kind == b.kind == WITHDRAWN]
    assert pairs, [(e.t, e.kind) for e in traj.events if e.kind != "rejected"]
    first, second = pairs[0]
    assert "back to the estimate and gain before it" in first.reason and first.reason.startswith("update withdrawn")
    assert second.reason.startswith(f"estimate restored at {first.t:.6g} s withdrawn")
    assert "back to no estimate (the safe policy)" in second.reason
    K0 = np.array(yaml.safe_load((SUITE / "duffing.yaml").read_text())["controllers"]["offpolicy"]["initial_gain"])
    assert np.array_equal(second.gain, K0)
    after = next(e for e in traj.events if e.t > second.t and e.kind != "rejected")
    assert after.kind == UPDATE and after.reason.startswith("early fit") and after.t - second.t < 0.5


def test_a_withdrawal_counts_the_probing_cap_again():
    # auto probing capped at 5 s per episode: on from 0 s, capped at 5 s; after a withdrawal at 4 s
    # (ProbingSignal.rearm) the cap counts from there: still on at 8 s, capped from 9 s
    from gpi_ros.core.probing import ProbingConfig, ProbingSignal

    def signal() -> ProbingSignal:
        s = ProbingSignal(ProbingConfig(when="auto", duration=5.0, scale="absolute", amplitude=0.1), 1)
        s.restart(0.0)
        assert s.switch_on(0.0, 1.0)
        return s

    plain, rearmed = signal(), signal()
    rearmed.rearm(4.0)
    assert plain.capped(5.0) and not plain.active(8.0)
    assert not rearmed.capped(8.0) and rearmed.active(8.0) and rearmed.capped(9.0)
    off = ProbingSignal(ProbingConfig(when="auto", duration=5.0, scale="absolute", amplitude=0.1), 1)
    off.restart(0.0)
    off.rearm(4.0)  # off at the withdrawal: the cap starts at the next switch-on
    assert off.switch_on(20.0, 1.0) and off.active(24.0) and off.capped(25.0)


def test_a_damage_right_after_the_offpolicy_learners_first_early_fit_on_the_duffing_chain_is_a_restart():
    # the off-policy learner's first early fit of the file's run; k3 3 -> 0.3 N/m 0.05 s after it: the
    # dynamics check (its quadratic basis' class with the cubic monomials added, n = 4) decides
    updates = [e.t for e in _run("duffing", "offpolicy", duration=32.0, events=[]).events if e.kind == UPDATE]
    assert updates, "no update in 32 s"
    damage = round(updates[0] + 0.05, 6)
    traj = _run("duffing", "offpolicy", duration=damage + 2.0, events=[{"t": damage, "set": {"k3": 0.3}}])
    after = [e for e in traj.events if e.t > damage and e.kind in (RESTART, WITHDRAWN)]
    assert after and after[0].kind == RESTART and after[0].t <= damage + 1.0, [(e.t, e.kind) for e in after]
    assert "the plant's increments changed since the update" in after[0].reason
    assert "the increments in the class of monomials of degrees 1, 3 (B fitted)" in after[0].reason


def test_where_the_dynamics_check_does_not_decide_a_first_update_is_held_to_the_tighter_pooled_bound(monkeypatch):
    # the pooled value decides where the dynamics check cannot (here forced: every verdict "not
    # decisive", as for a plant outside its class). Then the off-policy learner restarts (no damage)
    # at 30.5 s and fits early at 32.25 s; k3 3 -> 0.3 N/m at 32.3 s. The update is the first since the
    # restart: no estimate before it would see the change after a withdrawal, so the pooled value must
    # fit its rows within POOLED_RISE_MAX_FIRST x its own rms (it fits them to 0.0027 against 4e-4: a
    # restart; with the 1000 x of later updates it was withdrawn and the damage never restarted)
    from gpi_ros.core.dynamics_check import DynamicsCheck, DynamicsVerdict

    monkeypatch.setattr(DynamicsCheck, "verdict", lambda self, *a, **k: DynamicsVerdict(False, False, "forced: not decisive"))
    traj = _run("duffing", "offpolicy", duration=34.0, events=[{"t": 32.3, "set": {"k3": 0.3}}])
    updates = [e.t for e in traj.events if e.kind == UPDATE]
    assert [t for t in updates if 32.15 < t < 32.3]  # the update is on probation when the damage shows
    restarts = [e for e in traj.events if e.kind == RESTART and e.t > 32.3]
    assert restarts and restarts[0].t <= 32.3 + 1.0, [(e.t, e.kind, e.reason) for e in traj.events if e.t > 32.0]
    # the reason names the bound that decided (the first update's, not the 1000 x of later ones) and why
    # the value decided
    assert "no value fits its rows and those since" in restarts[0].reason
    assert f"= {POOLED_RISE_MAX_FIRST:g} x that" in restarts[0].reason and "a first update" in restarts[0].reason
    assert restarts[0].reason.endswith("; forced: not decisive")


def test_a_damage_right_after_gpis_fourth_update_on_the_duffing_chain_is_a_restart_within_0p1_s():
    # GPI's fourth early fit of the file's run is at 17.85 s; k3 3 -> 0.3 N/m at 17.90 s. The pooled value
    # fitted the update's rows to 2.7 x its own rms and withdrew it twice (restart after 1.50 s); the
    # increments since it are not those of its rows: a restart 0.10 s after the damage
    updates = [e.t for e in _run("duffing", "gpi", duration=18.0, events=[]).events if e.kind == UPDATE]
    assert len(updates) >= 4 and abs(updates[3] - 17.85) < 1e-9, updates
    traj = _run("duffing", "gpi", duration=20.0, events=[{"t": 17.9, "set": {"k3": 0.3}}])
    after = [e for e in traj.events if e.t > 17.9 and e.kind in (RESTART, WITHDRAWN)]
    assert after and after[0].kind == RESTART and after[0].t <= 17.9 + 0.15, [(e.t, e.kind) for e in after]
    assert "the plant's increments changed" in after[0].reason
