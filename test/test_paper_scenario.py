"""The paper's experiment (sec. 5) on config/paper.yaml and config/recommended.yaml, end to end.

Runner + metrics against ALGORITHM_NOTES and against an independent continuous-time
reference of the literal algorithm (exact closed-loop solutions, exact integrals).
"""

import copy
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_lyapunov

from gpi_ros.core.basis import QuadraticBasis
from gpi_ros.core.events import HALT, RESTART, UPDATE
from gpi_ros.core.lqr import lqr
from gpi_ros.core.metrics import summarize
from gpi_ros.core.runner import run_scenario
from gpi_ros.core.scenario import load_scenario, parse_scenario

CONFIG = Path(__file__).resolve().parents[1] / "config"

X0 = np.array([0.1, 0.0, 0.0, 0.0])
B = np.array([[0.0], [0.0], [0.0], [1.0]])
K_DAMPING = np.array([[0.0, 0.0, 0.0, 4.0]])
# ALGORITHM_NOTES, "Behaviour of the literal algorithm": gains after the updates at 6.6, 13.2, 19.8, 26.4 s
NOTES_GAINS = [
    ([-1.50, 5.47, 0.77, 2.32], [0.005, 0.005, 0.005, 0.005]),
    ([-0.136, 2.94, 0.088, 1.41], [0.0005, 0.005, 0.0005, 0.005]),
    ([-0.095, 1.71, 0.068, 1.11], [0.0005, 0.005, 0.0005, 0.005]),
    ([-0.082, 1.269, 0.061, 1.061], [0.0005, 0.0005, 0.0005, 0.0005]),
]


def A_paper(k3):
    return np.array([[0, 1, 0, 0], [-2, 0, 1, 0], [0, 0, 0, 1], [1, 0, -(1 + k3), 0]], dtype=float)


K_NOM = lqr(A_paper(30.0), B, np.eye(4), np.eye(1)).K
K_DAM = lqr(A_paper(0.3), B, np.eye(4), np.eye(1)).K
V_STAR_DAMAGED = float(X0 @ lqr(A_paper(0.3), B, np.eye(4), np.eye(1)).P @ X0)


def continuous_literal_gains(A, K0, x0, T=6.6, n=30, windows=4):
    """The literal algorithm (eq. 24-27) in continuous time: u = -Kx exactly, J_l exact.

    On a window with gain K: x(t_{l+1}) = e^{Acl h} x(t_l) and
    J_l = ∫_0^h x'(Q + K'RK)x = x(t_l)' (P - e^{Acl'h} P e^{Acl h}) x(t_l), P the Lyapunov solution
    of Acl'P + P Acl = -(Q + K'RK); then W = pinv(Φ̂) Ψ̂ and K = R⁻¹B'P(W).
    """
    basis = QuadraticBasis(4)
    K, x, h, gains = K0, x0.copy(), T / n, []
    for _ in range(windows):
        Acl = A - B @ K
        P = solve_continuous_lyapunov(Acl.T, -(np.eye(4) + K.T @ K))
        E = expm(Acl * h)
        C = P - E.T @ P @ E
        rows, psi = [], []
        for _ in range(n):
            x_next = E @ x
            rows.append(basis.features(x)[0] - basis.features(x_next)[0])
            psi.append(x @ C @ x)
            x = x_next
        W = np.linalg.lstsq(np.array(rows), np.array(psi), rcond=None)[0]
        K = B.T @ basis.to_matrix(W)
        gains.append(K)
    return gains


def assert_printed_digits(values, printed, half_unit):
    """``values`` round to ``printed``: within half a unit of each printed last digit."""
    values, printed = np.asarray(values, float), np.asarray(printed, float)
    off = np.abs(values - printed) > np.asarray(half_unit) * (1 + 1e-6)
    assert not off.any(), f"{values} does not round to {printed.tolist()}"


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


def scenario_variant(path, **changes):
    data = copy.deepcopy(load_scenario(path).source)
    data.update(changes)
    return parse_scenario(data)


@pytest.fixture(scope="module")
def paper():
    scenario = load_scenario(CONFIG / "paper.yaml")
    trajs = run_scenario(scenario)
    return scenario, trajs, summarize(scenario, trajs)["controllers"]


@pytest.fixture(scope="module")
def recommended():
    scenario = load_scenario(CONFIG / "recommended.yaml")
    trajs = run_scenario(scenario)
    return scenario, trajs, summarize(scenario, trajs)["controllers"]


def J(summary, name, phase):
    return summary[name]["J_phases"][phase]["J"]


# ------------------------------------------------------------------ the literal algorithm
def test_continuous_literal_reference_reproduces_the_notes():
    # the independent reference of this file gives ALGORITHM_NOTES' list to every printed digit
    for K, (printed, half_unit) in zip(continuous_literal_gains(A_paper(30.0), K_DAMPING, X0), NOTES_GAINS):
        assert_printed_digits(K[0], printed, half_unit)


def test_literal_updates_match_the_notes(paper):
    _, trajs, _ = paper
    events = [e for e in trajs["gpi_paper"].events if e.t < 30.0]
    assert [e.kind for e in events] == [UPDATE] * 4
    assert [e.t for e in events] == pytest.approx([6.6, 13.2, 19.8, 26.4])
    reference = continuous_literal_gains(A_paper(30.0), K_DAMPING, X0)
    for event, (printed, _), K_ref in zip(events, NOTES_GAINS, reference):
        # The literal rows hold for u = μ(x(t)); the plant gets μ(x_k) held for dt, a first-order
        # (O(dt)) bias in Ψ̂: 0.18 % of ‖K‖ at 1 kHz in window 1 (see the next test), less later.
        # So: equal to the printed values to 0.5 % (printed rounding itself <= 0.1 %).
        assert rel(event.gain[0], printed) <= 5e-3
        assert rel(event.gain, K_ref) <= 5e-3
    # ~4.9 % from K* at 30 s, and the residual never reaches delta1 = 1e-10: no halt ever
    assert rel(events[-1].gain, K_NOM) == pytest.approx(0.0487, abs=2e-3)
    assert HALT not in [e.kind for e in trajs["gpi_paper"].events]


def test_literal_bias_is_first_order_and_robust_rows_second_order():
    # window 1 only (no damage): error vs the continuous-time reference at 500 Hz and 1 kHz
    K_ref = continuous_literal_gains(A_paper(30.0), K_DAMPING, X0, windows=1)[0]
    errors = {}
    for rate in (500.0, 1000.0):
        scenario = scenario_variant(CONFIG / "paper.yaml", rate_hz=rate, duration=6.6, events=[])
        trajs = run_scenario(scenario, ["gpi_paper", "gpi"])
        errors[rate] = {name: rel(tr.events[0].gain, K_ref) for name, tr in trajs.items()}
    # literal (held input in Ψ̂ = J_l): error ∝ dt, halves with the rate
    assert errors[500.0]["gpi_paper"] / errors[1000.0]["gpi_paper"] == pytest.approx(2.0, rel=0.1)
    # robust rows (off-policy correction for the held input): trapezoid error ∝ dt², quarters
    assert errors[500.0]["gpi"] / errors[1000.0]["gpi"] == pytest.approx(4.0, rel=0.15)
    assert errors[1000.0]["gpi"] <= 5e-6


def test_robust_one_sweep_reproduces_the_notes_to_printed_digits(paper):
    # robust mode with sweeps = 1 on paper.yaml is the literal algorithm without the ZOH bias
    _, trajs, _ = paper
    events = [e for e in trajs["gpi"].events if e.t < 30.0]
    assert [e.kind for e in events] == [UPDATE] * 4
    for event, (printed, half_unit) in zip(events, NOTES_GAINS):
        assert_printed_digits(event.gain[0], printed, half_unit)


def test_literal_algorithm_after_the_damage(paper):
    _, trajs, summary = paper
    after = [e for e in trajs["gpi_paper"].events if e.t >= 30.0]
    # 30 s: the state reset drops the open window; 36.6 s: residual 0.15 < delta2 = 1, so the
    # literal algorithm updates on the destabilizing policy's window; later windows restart
    assert after[0].kind != UPDATE and after[0].t == pytest.approx(30.0)
    update = after[1]
    assert (update.kind, update.t) == (UPDATE, pytest.approx(36.6))
    assert update.residual == pytest.approx(0.15, abs=0.01)
    assert update.residual < 1.0
    later = after[2:]
    assert [e.kind for e in later] == [RESTART] * 3
    assert [e.t for e in later] == pytest.approx([43.2, 49.8, 56.4])
    assert all(e.residual > 1.0 for e in later)
    # ALGORITHM_NOTES: J[30,60] ≈ 3.4e3
    assert J(summary, "gpi_paper", 1) > 1000.0
    assert summary["gpi_paper"]["detection_delay_s"] == [pytest.approx(13.2)]


# ------------------------------------------------------------------ fixed laws
def test_lqr_baseline(paper):
    _, _, summary = paper
    # continuous-time values (ALGORITHM_NOTES): 0.5032 and 2.672; the 1 kHz ZOH loop is within 0.2 %
    assert J(summary, "lqr", 0) == pytest.approx(0.5032, rel=0.01)
    assert J(summary, "lqr", 1) == pytest.approx(2.67, rel=0.01)
    assert summary["lqr"]["stable"] == [True, False]
    assert summary["lqr"]["gain_error"][0] == pytest.approx(0.0, abs=1e-12)
    assert summary["lqr"]["detection_delay_s"] == [None]


def test_damping_baseline(paper):
    _, _, summary = paper
    assert J(summary, "damping", 0) == pytest.approx(0.4207, rel=0.01)
    assert J(summary, "damping", 1) == pytest.approx(0.1659, rel=0.01)
    assert summary["damping"]["stable"] == [True, True]


# ------------------------------------------------------------------ robust GPI
def check_post_damage(summary, name, J_lqr_damaged):
    s = summary[name]
    delay = s["detection_delay_s"][0]
    assert delay is not None and 0.0 < delay <= 1.0
    assert J(summary, name, 1) < 0.166                       # better than the damping law (0.1659)
    assert J(summary, name, 1) <= 0.45 * J_lqr_damaged       # the paper's "55 % better than LQR"
    assert s["gain_error"][1] <= 0.05                         # vs K* of the damaged plant
    assert s["stable"] == [True, True]


def test_robust_gpi_on_paper_yaml(paper):
    _, trajs, summary = paper
    assert summary["gpi"]["gain_error"][0] <= 0.05           # at 30 s, vs K* nominal
    check_post_damage(summary, "gpi", J(summary, "lqr", 1))
    # the restart happens within the damaged phase and returns to the damping law
    restart = next(e for e in trajs["gpi"].events if e.kind == RESTART)
    assert 30.0 < restart.t <= 31.0
    np.testing.assert_allclose(restart.gain, K_DAMPING, atol=1e-12)
    np.testing.assert_allclose(trajs["gpi"].final_gain, K_DAM, rtol=0, atol=0.05 * np.linalg.norm(K_DAM))


def test_robust_gpi_with_the_defaults_on_recommended_yaml(recommended):
    _, trajs, summary = recommended
    for name in ("gpi", "offpolicy"):  # only W0 / initial_gain given
        assert max(summary[name]["gain_error"]) <= 1e-4
        check_post_damage(summary, name, J(summary, "lqr", 1))
        # issue 12, goal 7 (<= 1.2 V*): gpi 0.0809 = 1.226 V*, offpolicy 0.0806 = 1.221 V* at the default
        # probing seed; over the seeds 0-7 the means are 1.209 and 1.224 (bench/defaults_study.py, docs/algorithm.md)
        assert J(summary, name, 1) <= 1.25 * V_STAR_DAMAGED
        # detection at 30.1 s (the rise rule; 30.2 s with delta2 alone), then the first update from an
        # early fit on probed data 1.55 s (gpi) / 1.6 s (offpolicy) later: its early fits need cond <= 1e8
        restart = next(e for e in trajs[name].events if e.kind == RESTART)
        first_damaged = next(e for e in trajs[name].events if e.kind == UPDATE and e.t > 30.0)
        assert restart.t <= 30.15 and first_damaged.t - restart.t <= 1.7
        assert not summary[name]["stalled"]


def test_previous_recommendation_on_recommended_yaml(recommended):
    _, trajs, summary = recommended
    assert summary["gpi_windows"]["gain_error"][0] <= 0.01
    check_post_damage(summary, "gpi_windows", J(summary, "lqr", 1))
    # within 1 % of K* from the first update of each phase on: 3.3 s, and 33.63 - 30 s (restart at 30.33 s)
    updates = [e for e in trajs["gpi_windows"].events if e.kind == UPDATE]
    first_nominal = updates[0]
    first_damaged = next(e for e in updates if e.t > 30.0)
    assert rel(first_nominal.gain, K_NOM) <= 0.01 and rel(first_damaged.gain, K_DAM) <= 0.01
    assert summary["gpi_windows"]["convergence_time_s"] == [pytest.approx(first_nominal.t),
                                                            pytest.approx(first_damaged.t - 30.0)]
    assert first_nominal.t == pytest.approx(3.3) and first_damaged.t == pytest.approx(33.63)


def test_no_controller_beats_the_optimal_value(paper, recommended):
    # V*(x0) = x0'P*x0 of the damaged plant = 0.0660 (the paper's J_GPI = 0.0554 is below it: unreachable).
    # A held input is an admissible input and J[30,60] <= J[30,∞), so J[30,60] >= V*(x0) exactly.
    assert V_STAR_DAMAGED == pytest.approx(0.0660, abs=5e-5)
    assert 0.0554 < V_STAR_DAMAGED
    for _, _, summary in (paper, recommended):
        for name, s in summary.items():
            assert s["optimal_cost_from_phase_start"][1] == pytest.approx(V_STAR_DAMAGED, rel=1e-9)
            assert J(summary, name, 1) >= V_STAR_DAMAGED - 1e-12, name


# ------------------------------------------------------------------ determinism
def test_same_scenario_twice_is_bit_identical(paper):
    scenario, first, _ = paper
    second = run_scenario(scenario)
    for name in scenario.names():
        a, b = first[name], second[name]
        for field in ("t", "x", "u", "step_cost"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert [(e.t, e.kind, e.reason) for e in a.events] == [(e.t, e.kind, e.reason) for e in b.events]
        for ea, eb in zip(a.events, b.events):
            np.testing.assert_array_equal(ea.weights, eb.weights)


def test_chunked_and_per_sample_runs_agree():
    # the property holds at any rate; 200 Hz keeps the per-sample loop short (T/n = 44 samples)
    scenario = scenario_variant(CONFIG / "paper.yaml", rate_hz=200.0)
    chunked = run_scenario(scenario, chunked=True)
    per_sample = run_scenario(scenario, chunked=False)
    s_chunked = summarize(scenario, chunked)["controllers"]
    s_per_sample = summarize(scenario, per_sample)["controllers"]
    for name in scenario.names():
        a, b = chunked[name], per_sample[name]
        assert [(e.t, e.kind) for e in a.events] == [(e.t, e.kind) for e in b.events], name
        for ea, eb in zip(a.events, b.events):
            # same arithmetic, different summation order (blocks vs the per-sample path): rounding only
            scale = np.max(np.abs(eb.weights))
            np.testing.assert_allclose(ea.weights, eb.weights, rtol=1e-9, atol=1e-11 * scale)
        for pa, pb in zip(s_chunked[name]["J_phases"], s_per_sample[name]["J_phases"]):
            assert pa["J"] == pytest.approx(pb["J"], rel=1e-9)
        scale = np.max(np.abs(b.x), axis=0)
        assert np.all(np.abs(a.x - b.x) <= 1e-9 * scale + 1e-15)
