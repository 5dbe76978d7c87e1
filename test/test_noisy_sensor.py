"""Learning through a noisy, lossy sensor (config/noisy.yaml): sigma = 1e-4, 10 % of samples dropped."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from gpi_ros.core.metrics import summarize
from gpi_ros.core.runner import run_scenario
from gpi_ros.core.scenario import parse_scenario
from gpi_ros.core.sensor import SensorModel

ROOT = Path(__file__).resolve().parents[1]
SOURCE = yaml.safe_load((ROOT / "config" / "noisy.yaml").read_text())


def test_sensor_model_is_deterministic_per_sample():
    sensor = SensorModel(noise_std=1e-4, drop_rate=0.1, seed=3)
    x = np.array([0.1, 0.0, 0.0, 0.0])
    a = [sensor.measure(x, k) for k in range(2000)]
    b = [sensor.measure(x, k) for k in range(2000)]
    assert all((u is None and v is None) or np.array_equal(u, v) for u, v in zip(a, b))
    dropped = sum(m is None for m in a)
    assert 150 < dropped < 250 and a[0] is not None  # ~10 %, and never the first sample
    noise = np.array([m - x for m in a if m is not None])
    assert noise.std() == pytest.approx(1e-4, rel=0.05)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_gpi_learns_and_stabilizes_through_the_noisy_sensor(seed):
    data = copy.deepcopy(SOURCE)
    data["sensor"]["seed"] = seed
    scenario = parse_scenario(data)
    summary = summarize(scenario, run_scenario(scenario, ["gpi", "lqr"]))["controllers"]
    gpi = summary["gpi"]
    assert gpi["gain_error"][0] <= 0.10          # nominal gain within 10 % of K* at 30 s
    assert gpi["stable"] == [True, True]         # the damaged plant is stabilized (LQR's is not)
    assert summary["lqr"]["stable"] == [True, False]
    assert gpi["gain_error"][1] <= 0.05
    assert gpi["detection_delay_s"][0] is not None and gpi["detection_delay_s"][0] <= 3.0
