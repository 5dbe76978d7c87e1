"""The 6-mass chain (n = 12, L = 78) learns through the real nodes in lockstep (issue 12, goal 5).

One run for the module (about a minute): the nominal phase of `config/suite/chain6_two_damages.yaml`
(60 s, no damage) with its `gpi` and `offpolicy` entries (only `type` and `initial_gain`), one plant
each, separate OS processes over DDS, recorded and analysed by `gpi-ros analyze`. Independent truth:
the offline runner on the same scenario for the decisions and the cost, and K* from scipy's CARE of
the chain built here from its masses and springs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.linalg import solve_continuous_are

from gpi_ros.core.scenario import parse_scenario
from ros_helpers import decisions, lockstep_against_offline

ROOT = Path(__file__).resolve().parents[1]
LEARNERS = ["gpi", "offpolicy"]


def chain_care_gain(n_masses: int) -> np.ndarray:
    """K* of the unit chain (unit masses and springs, force on the last mass), Q = I, R = I."""
    Ks = 2 * np.eye(n_masses) - np.eye(n_masses, k=1) - np.eye(n_masses, k=-1)
    A = np.zeros((2 * n_masses, 2 * n_masses))
    A[0::2, 1::2] = np.eye(n_masses)
    A[1::2, 0::2] = -Ks
    B = np.zeros((2 * n_masses, 1))
    B[-1, 0] = 1.0
    P = solve_continuous_are(A, B, np.eye(2 * n_masses), np.eye(1))
    return B.T @ P


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    data = yaml.safe_load((ROOT / "config" / "suite" / "chain6_two_damages.yaml").read_text())
    data.update(duration=60.0, events=[], controllers={k: data["controllers"][k] for k in LEARNERS})
    # a lockstep plant steps without the command after lockstep_timeout (1 s, counted as missed): the
    # 6-mass chain's early fits (up to 1080 rows, every sub-interval until the first update) make an
    # observe take up to 26 ms on a quiet machine, and under a CI run's load the plant twice waited
    # more than 1 s for the off-policy command; lockstep is meant to wait for the learner
    _, ros, offline = lockstep_against_offline(parse_scenario(data), LEARNERS, tmp_path_factory.mktemp("chain6"), 900.0,
                                               plant_parameters={"lockstep_timeout": 30.0})
    return ros, offline


@pytest.mark.parametrize("name", LEARNERS)
def test_the_chain_learns_through_the_nodes_as_offline(run, name):
    ros, offline = run
    in_sim = decisions(offline, name)
    assert decisions(ros, name) == in_sim and any(kind == "update" for _, kind in in_sim)
    assert ros["controllers"][name]["J_phases"][0]["J"] == pytest.approx(offline["controllers"][name]["J_phases"][0]["J"],
                                                                         rel=0.01)
    assert ros["controllers"][name]["missed_periods"] == 0
    K_star = chain_care_gain(6)
    K = np.asarray(ros["controllers"][name]["final_gain"], float)
    assert np.linalg.norm(K - K_star) <= 0.01 * np.linalg.norm(K_star)
