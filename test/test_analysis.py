"""``gpi-ros analyze`` on synthetic bags whose figures of merit are known in closed form.

A scalar plant ``x' = a x + b u`` with ``Q = q``, ``R = r`` has the LQR solution
``P = (a r + sqrt(a² r² + b² q r)) / b²``, ``K = b P / r``. With ``a = 1`` then
``a = 2`` (damage at ``t = 1 s``) and ``b = q = r = 1``: ``K*_0 = 1 + √2``,
``K*_1 = 2 + √5``. The bags carry states with a chosen ``step_cost``, learner
events at chosen times and gains, and plant_params revisions, written by the
recorder's writer; no DDS.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from gpi_ros.analysis import AnalysisError, analyze, format_tables, main
from gpi_ros.bag import BagWriter
from gpi_ros_interfaces.msg import GpiStatus, PlantParams, PlantState

RATE = 1000
N = 2000                       # samples k = 0 .. 1999, as a plant with duration 2 s publishes
K_OPT = (1 + math.sqrt(2), 2 + math.sqrt(5))
T_DAMAGE = 1.0
T_RESTART = 1.25
K_LQR = 1.8                    # a - b K: 1 - 1.8 < 0 healthy, 2 - 1.8 > 0 damaged (unstable)
K_FINAL = 1.5                  # a - b K = 2 - 1.5 > 0: unstable on the damaged plant
T0_NS = 1_800_000_000_000_000_000


def _stamp(msg_time, seconds: float) -> None:
    ns = int(round(seconds * 1e9))
    msg_time.sec, msg_time.nanosec = ns // 1_000_000_000, ns % 1_000_000_000


def _params(ns: str, revision: int, t: float) -> PlantParams:
    msg = PlantParams()
    _stamp(msg.header.stamp, t)
    msg.header.frame_id = ns
    msg.revision = revision
    msg.names, msg.values = ["a"], [1.0 + revision]
    msg.n, msg.m = 1, 1
    msg.a, msg.b, msg.q, msg.r = [1.0 + revision], [1.0], [1.0], [1.0]
    return msg


def _status(t: float, event: str, gain: float, iteration: int) -> GpiStatus:
    msg = GpiStatus()
    _stamp(msg.header.stamp, t)
    msg.source = "gpi"
    msg.iteration = iteration
    msg.event = event
    msg.reason = event
    msg.residual = msg.residual_normalized = msg.cond_phi = 0.5
    msg.weights = [gain]        # n = 1: P = w, K = R⁻¹ B' P = w
    msg.gain, msg.gain_rows, msg.gain_cols = [gain], 1, 1
    return msg


def _states(ns: str, controller: str, gain: float | None) -> list[PlantState]:
    """Samples with step_cost 1e-3 in phase 0 and 2e-3 in phase 1; u_k = -gain x_{k-1} when gain is given."""
    out, x_prev = [], 0.0
    for k in range(N):
        t = k / RATE
        x = 0.1 * math.cos(3.0 * t) + 0.01 * k / N
        msg = PlantState()
        _stamp(msg.header.stamp, t)
        msg.header.frame_id = ns
        msg.seq = k
        msg.x = [x]
        msg.u_applied = [0.0 if k == 0 else (-gain * x_prev if gain is not None else 0.3 * math.sin(t))]
        msg.controller = controller if k else ""
        msg.step_cost = 0.0 if k == 0 else (1e-3 if (k - 1) / RATE < T_DAMAGE - 1e-9 else 2e-3)
        msg.revision = 0 if t < T_DAMAGE else 1
        msg.command_latency = math.nan if k == 0 else 1e-4 * (k % 10 + 1)
        msg.command_on_time = True
        msg.missed_periods = k // 300
        out.append(msg)
        x_prev = x
    return out


def _write(path: Path, items: list[tuple[str, float, object]]) -> None:
    types = {"state": "PlantState", "gpi_status": "GpiStatus", "plant_params": "PlantParams"}
    with BagWriter(path) as writer:
        for topic in sorted({t for t, _, _ in items}):
            writer.add_topic(topic, f"gpi_ros_interfaces/msg/{types[topic.rsplit('/', 1)[1]]}")
        for topic, t, msg in sorted(items, key=lambda item: item[1]):
            writer.write(topic, T0_NS + int(t * 1e9), serialize_message(msg))


def gpi_and_lqr_bag(path: Path) -> Path:
    items = [("/gpi/plant_params", 0.0, _params("/gpi", 0, 0.0)), ("/gpi/plant_params", 0.0, _params("/gpi", 0, 0.0)),
             ("/gpi/plant_params", T_DAMAGE, _params("/gpi", 1, T_DAMAGE)),
             ("/lqr/plant_params", 0.0, _params("/lqr", 0, 0.0)),
             ("/lqr/plant_params", T_DAMAGE, _params("/lqr", 1, T_DAMAGE))]
    items += [("/gpi/state", m.seq / RATE, m) for m in _states("/gpi", "gpi", None)]
    items += [("/lqr/state", m.seq / RATE, m) for m in _states("/lqr", "lqr", K_LQR)]
    statuses = [(0.0, "status", 2.0, 0), (0.5, "update", K_OPT[0], 1), (1.0, "status", K_OPT[0], 1),
                (T_RESTART, "restart", 3.0, 1), (1.6, "update", K_FINAL, 2), (1.9, "status", K_FINAL, 2)]
    items += [("/gpi/gpi_status", t, _status(t, e, g, i)) for t, e, g, i in statuses]
    _write(path, items)
    return path


@pytest.fixture(scope="module")
def analysed(tmp_path_factory) -> tuple[dict, Path]:
    root = tmp_path_factory.mktemp("analysis")
    bag = gpi_and_lqr_bag(root / "run1")
    return analyze([bag], root / "out"), root


def test_cost_per_phase_and_learner_figures(analysed) -> None:
    summary, root = analysed
    gpi = summary["controllers"]["gpi"]
    # steps k = 1..1000 start in [0, 1): 1000 x 1e-3; k = 1001..1999: 999 x 2e-3
    assert [p["J"] for p in gpi["J_phases"]] == pytest.approx([1.0, 1.998], rel=1e-12)
    assert [(p["start"], p["end"]) for p in gpi["J_phases"]] == [(0.0, 1.0), (1.0, 2.0)]
    assert gpi["J_total"] == pytest.approx(2.998, rel=1e-12)
    assert [p["K_opt"][0][0] for p in gpi["phases"]] == pytest.approx(K_OPT, rel=1e-9)
    assert [p["revision"] for p in gpi["phases"]] == [0, 1]  # the repeated latched revision 0 counts once
    # the gain at the end of phase 0 is K*_0 (updated at 0.5 s); the final one is 1.5 vs K*_1
    assert gpi["gain_error"] == pytest.approx([0.0, abs(K_FINAL - K_OPT[1]) / K_OPT[1]], abs=1e-12)
    assert gpi["stable"] == [True, False]
    assert gpi["detection_delay_s"] == pytest.approx([T_RESTART - T_DAMAGE])
    assert gpi["convergence_time_s"][0] == pytest.approx(0.5) and gpi["convergence_time_s"][1] is None
    assert [e["kind"] for e in gpi["events"]] == ["update", "restart", "update"]
    assert gpi["final_gain"] == [[K_FINAL]] and gpi["final_P"] == [[K_FINAL]]
    assert gpi["gain_source"] == "gpi_status (gpi)"
    assert gpi["applied_controllers"] == {"gpi": N - 1}


def test_fixed_gain_is_fitted_for_a_controller_without_status(analysed) -> None:
    summary, _ = analysed
    lqr = summary["controllers"]["lqr"]
    assert lqr["gain_source"].startswith("fit")
    assert lqr["final_gain"][0][0] == pytest.approx(K_LQR, rel=1e-9)
    assert lqr["gain_error"] == pytest.approx([abs(K_LQR - k) / k for k in K_OPT], rel=1e-9)
    assert lqr["stable"] == [True, False]
    assert lqr["detection_delay_s"] == [None]


def test_timing_and_counts(analysed) -> None:
    summary, root = analysed
    gpi = summary["controllers"]["gpi"]
    latency = np.array([1e-4 * (k % 10 + 1) for k in range(1, N)]) * 1e3
    assert gpi["latency_ms"]["p50"] == pytest.approx(np.percentile(latency, 50))
    assert gpi["latency_ms"]["p99"] == pytest.approx(np.percentile(latency, 99))
    assert gpi["latency_ms"]["max"] == pytest.approx(1.0)
    assert gpi["latency_ms"]["missing"] == 1
    assert gpi["missed_periods"] == (N - 1) // 300
    assert (gpi["samples"], gpi["missing_samples"], gpi["first_seq"], gpi["last_seq"]) == (N, 0, 0, N - 1)
    bag = summary["bags"][0]
    assert bag["message_counts"] == {"/gpi/gpi_status": 6, "/gpi/plant_params": 3, "/gpi/state": N,
                                     "/lqr/plant_params": 2, "/lqr/state": N}
    assert bag["recorder_counts"] == bag["message_counts"]
    written = json.loads((root / "out" / "summary.json").read_text())
    assert written["controllers"]["gpi"]["J_phases"][1]["J"] == pytest.approx(1.998)
    md = (root / "out" / "summary.md").read_text()
    assert "| gpi | gpi | 1 | 1.998 |" in md and "latency.png" in md
    for name in ("fig3_states.png", "fig4_control.png", "fig5_cost.png", "gains.png", "latency.png"):
        assert (root / "out" / name).stat().st_size > 10_000, name
    table = format_tables(summary)
    assert "J[0,1]" in table and "J[1,2]" in table and "NO" in table


def test_two_bags_side_by_side(analysed, tmp_path: Path, capsys) -> None:
    _, root = analysed
    second = gpi_and_lqr_bag(tmp_path / "run2")
    assert main([str(root / "run1"), str(second), "--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert set(summary["controllers"]) == {"run1:/gpi", "run1:/lqr", "run2:/gpi", "run2:/lqr"}
    printed = capsys.readouterr().out
    assert "run2:/gpi" in printed and "latency p50" in printed


def test_bag_without_plant_is_an_error(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "empty") as writer:
        writer.add_topic("/chatter", "std_msgs/msg/String")
    with pytest.raises(AnalysisError, match="no gpi_ros_interfaces/msg/PlantState topic"):
        analyze([tmp_path / "empty"], tmp_path / "out")
    assert main([str(tmp_path / "missing"), "--out", str(tmp_path / "out")]) == 2


def test_a_run_directory_is_refused_with_the_bag_inside_named(tmp_path: Path, capsys) -> None:
    with BagWriter(tmp_path / "run" / "bag") as writer:
        writer.add_topic("/chatter", "std_msgs/msg/String")
    assert main([str(tmp_path / "run"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "no metadata.yaml" in err and str(tmp_path / "run" / "bag") in err and "Traceback" not in err


def test_gains_never_come_from_another_controllers_status() -> None:
    # shared layout: the GPI learner stood by (publishing gpi_status) while the LQR drove the plant
    from gpi_ros.analysis import _learner_gains
    from gpi_ros.core.runner import Trajectory

    status = GpiStatus(source="gpi", event="update", gain_rows=1, gain_cols=4, gain=[0.0, 0.0, 0.0, 4.0],
                       weights=[0.0] * 10)
    traj = Trajectory(name="p", t=np.zeros(1), x=np.zeros((1, 4)), u=np.zeros((1, 1)), step_cost=np.zeros(1))
    warnings: list[str] = []
    assert _learner_gains(traj, [status], "lqr", 4, warnings) is None  # -> the fit of lqr's own samples
    assert traj.final_gain is None and "'lqr' applied most of the force" in warnings[0]
    assert _learner_gains(traj, [status], "gpi", 4, []) == "gpi_status (gpi)"
    np.testing.assert_array_equal(traj.final_gain, [[0.0, 0.0, 0.0, 4.0]])
