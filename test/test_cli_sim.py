"""``gpi-ros sim``: outputs, exit codes and error messages (in-process, and once as a real process)."""

import copy
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from gpi_ros.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "config" / "paper.yaml"
GPI_ROS = ROOT / ".venv" / "bin" / "gpi-ros"
CONTROLLER_KEYS = {"J_phases", "final_gain", "final_P", "events", "detection_delay_s", "gain_error", "stable"}
NAMES = ["gpi", "gpi_paper", "lqr", "damping"]


def paper_dict():
    return yaml.safe_load(PAPER.read_text())


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim_paper")
    code = main(["sim", str(PAPER), "--out", str(out), "--no-figures", "-q"])
    return code, out


def test_sim_writes_summary_with_documented_keys(paper_run):
    code, out = paper_run
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["scenario"], summary["duration"], summary["rate_hz"]) == ("paper", 60.0, 1000.0)
    assert [p["start"] for p in summary["phases"]] == [0.0, 30.0]
    assert list(summary["controllers"])[:4] == NAMES                      # file order (more may follow)
    for name, block in summary["controllers"].items():
        assert CONTROLLER_KEYS <= set(block), name
        assert [(p["start"], p["end"]) for p in block["J_phases"]] == [(0.0, 30.0), (30.0, 60.0)]
        assert len(block["gain_error"]) == len(block["stable"]) == 2
        assert len(block["detection_delay_s"]) == 1
        assert np.shape(block["final_gain"]) == (1, 4)
    assert summary["controllers"]["lqr"]["stable"] == [True, False]
    assert summary["controllers"]["lqr"]["final_P"] is None                 # a fixed gain has no value estimate
    assert np.shape(summary["controllers"]["gpi"]["final_P"]) == (4, 4)
    kinds = {e["kind"] for e in summary["controllers"]["gpi"]["events"]}
    assert {"update", "restart"} <= kinds
    assert summary["controllers"]["damping"]["events"] == []
    # J[0,30] of LQR (ALGORITHM_NOTES 0.5032) survives the JSON round trip
    assert summary["controllers"]["lqr"]["J_phases"][0]["J"] == pytest.approx(0.5032, rel=0.01)
    assert not list(out.glob("*.png"))                                      # --no-figures


def test_sim_writes_trajectories(paper_run):
    _, out = paper_run
    with np.load(out / "trajectories.npz") as npz:
        names = json.loads((out / "summary.json").read_text())["controllers"]
        assert set(npz.files) == {f"{n}/{a}" for n in names for a in ("t", "x", "u", "step_cost")}
        for name in NAMES:
            t, x, u, cost = (npz[f"{name}/{a}"] for a in ("t", "x", "u", "step_cost"))
            assert t.shape == (60001,) and x.shape == (60001, 4) and u.shape == (60001, 1)
            assert cost.shape == (60001,)
            assert t[-1] == pytest.approx(60.0)
            np.testing.assert_array_equal(x[0], [0.1, 0, 0, 0])
            np.testing.assert_array_equal(x[30000], [0.1, 0, 0, 0])        # state reset at 30 s
    summary = json.loads((out / "summary.json").read_text())
    with np.load(out / "trajectories.npz") as npz:
        total = float(np.sum(npz["damping/step_cost"]))
    J = summary["controllers"]["damping"]["J_phases"]
    assert total == pytest.approx(J[0]["J"] + J[1]["J"], rel=1e-12)


def test_sim_as_a_process_gives_the_same_summary(paper_run, tmp_path):
    _, out_in_process = paper_run
    out = tmp_path / "proc"
    env = dict(os.environ)
    proc = subprocess.run([str(GPI_ROS), "sim", str(PAPER), "--out", str(out), "--no-figures", "-q",
                           "--controllers", "gpi,lqr"],
                          capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""                                                # -q: no progress
    assert "J[0,30]" in proc.stdout and "gpi" in proc.stdout                # the printed table
    here = json.loads((out_in_process / "summary.json").read_text())["controllers"]
    there = json.loads((out / "summary.json").read_text())["controllers"]
    assert list(there) == ["gpi", "lqr"]
    for name in there:  # deterministic across processes
        assert there[name]["J_phases"] == here[name]["J_phases"]
        assert there[name]["final_gain"] == here[name]["final_gain"]


def test_bad_scenario_exits_2_naming_the_field(tmp_path, capsys):
    data = paper_dict()
    data["controllers"]["gpi"]["T"] = -1.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    code = main(["sim", str(bad), "--out", str(tmp_path / "out"), "--no-figures", "-q"])
    captured = capsys.readouterr()
    assert code == 2
    assert "controllers.gpi.T" in captured.err
    assert captured.err.startswith("gpi-ros sim: error:")
    assert "Traceback" not in captured.err
    assert not (tmp_path / "out" / "summary.json").exists()


def test_missing_scenario_file_exits_2(tmp_path, capsys):
    code = main(["sim", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "out"), "-q"])
    assert code == 2
    assert "scenario" in capsys.readouterr().err


def test_unknown_controller_name_exits_2(tmp_path, capsys):
    code = main(["sim", str(PAPER), "--out", str(tmp_path), "--controllers", "lqr,mpc", "--no-figures", "-q"])
    assert code == 2
    assert "mpc" in capsys.readouterr().err


def test_figures_are_written(tmp_path, capsys):
    # a short, low-rate variant of the paper scenario: 4 s nominal, damage at 4 s, 4 s damaged
    data = copy.deepcopy(paper_dict())
    data.update(duration=8.0, rate_hz=100.0)
    data["events"][0]["t"] = 4.0
    for name in ("gpi", "gpi_paper"):
        data["controllers"][name].update(T=2.2, n=10)
    scenario = tmp_path / "short.yaml"
    scenario.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    assert main(["sim", str(scenario), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    for png in ("fig3_states.png", "fig4_control.png", "fig5_cost.png", "gains.png"):
        path = out / png
        assert path.exists(), png
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert path.stat().st_size > 1000
        assert png in captured.err                                           # listed in "wrote ..."
    assert "simulating gpi" in captured.err                                 # progress without -q


def test_without_out_the_run_goes_to_runs_scenario_name(tmp_path, monkeypatch):
    # the README's "gpi-ros sim config/paper.yaml ... prints these": --out is not required
    monkeypatch.chdir(tmp_path)
    assert main(["sim", str(PAPER), "--controllers", "lqr", "--no-figures", "-q"]) == 0
    summary = json.loads((tmp_path / "runs" / "paper" / "summary.json").read_text())
    assert list(summary["controllers"]) == ["lqr"]


class _Result:
    """What gpi-ros launch reads of a LaunchResult, for a launcher replaced by a fake."""

    wall_time, bag = 0.0, None

    def missed_warnings(self):
        return []

    def recording_warnings(self):
        return []


def test_launch_runs_real_time_at_the_demo_rate_unless_told(tmp_path, monkeypatch):
    # gpi-ros launch, gpi-ros demo and paper.launch.py share the real-time default (DEMO_RATE_HZ)
    import gpi_ros.launcher
    from gpi_ros.cli import DEMO_RATE_HZ

    rates = []

    def fake_launch(stack, run_dir, **_):
        rates.append((stack.clock_mode, stack.scenario.rate_hz))
        return _Result()

    monkeypatch.setattr(gpi_ros.launcher, "launch", fake_launch)
    out = str(tmp_path / "run")
    assert main(["launch", str(PAPER), "--controllers", "gpi,lqr", "--out", out]) == 0
    assert main(["launch", str(PAPER), "--controllers", "gpi,lqr", "--out", out, "--rate", "200"]) == 0
    assert main(["launch", str(PAPER), "--controllers", "gpi,lqr", "--out", out, "--fast"]) == 0
    assert rates == [("realtime", DEMO_RATE_HZ), ("realtime", 200.0), ("lockstep", 1000.0)]


def test_launch_notes_a_fast_real_time_run_in_one_process(tmp_path, monkeypatch, capsys):
    # at 1 kHz a composed learner decides on the plant's interpreter (docs/benchmarks.md, class 4):
    # the user is told before the run; not at the demo's rate, not in lockstep, not with --separate
    import gpi_ros.launcher

    monkeypatch.setattr(gpi_ros.launcher, "launch", lambda *a, **k: _Result())
    out = str(tmp_path / "run")
    noted = {}
    for controller, extra in (("gpi", []), ("gpi", ["--rate", "1000"]), ("gpi", ["--rate", "1000", "--separate"]),
                              ("gpi", ["--rate", "1000", "--per-plant"]), ("gpi", ["--fast"]),
                              ("lqr", ["--rate", "1000"])):
        capsys.readouterr()
        assert main(["launch", str(PAPER), "--controllers", controller, "--out", out, *extra]) == 0
        noted[" ".join([controller, *extra])] = "--separate (one process per node)" in capsys.readouterr().err
    assert noted == {"gpi": False, "gpi --rate 1000": True, "gpi --rate 1000 --separate": False,
                     "gpi --rate 1000 --per-plant": True, "gpi --fast": False, "lqr --rate 1000": False}


def test_a_shorter_plant_duration_says_which_events_will_not_happen(tmp_path, capsys):
    out = tmp_path / "p.yaml"
    assert main(["params", str(PAPER), "--controllers", "gpi,lqr", "--param", "plant_sim:duration=10", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "the plants run 10 s (--param), not the scenario's 60 s: its events at 30 s will not happen" in err
    assert main(["params", str(PAPER), "--controllers", "gpi,lqr", "--param", "plant_sim:duration=0", "-o", str(out)]) == 0
    assert "will not happen" not in capsys.readouterr().err  # 0: until stopped
