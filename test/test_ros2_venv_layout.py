"""The `make bootstrap` venv is an install space for the real ROS 2 tools (no colcon needed).

ros2run looks for `<prefix>/lib/<package>/<executable>`, ros2launch walks `<prefix>/share/<package>`
with os.walk (which does not enter linked directories), rcl applies a parameter file's section to
the node it names. Checked with the real `ros2` (../shared/ros2-tools/install.sh; skipped without).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from importlib.metadata import distribution
from pathlib import Path

import pytest

from gpi_ros.process import ros_environment

ROOT = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)
ROS2 = VENV / "bin" / "ros2"
pytestmark = pytest.mark.skipif(not ROS2.exists(), reason=f"ros2 (ros2cli) not in {VENV}: install the tools with "
                                                         "../shared/ros2-tools/install.sh .venv")


def _ros2(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROS2), *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          env=ros_environment())


def test_ros2_run_finds_every_console_script():
    scripts = {e.name for e in distribution("gpi_ros").entry_points if e.group == "console_scripts"}
    listed = _ros2("pkg", "executables", "gpi_ros").stdout.split()
    assert set(listed[1::2]) == scripts and set(listed[0::2]) == {"gpi_ros"}
    assert {"plant_sim", "gpi_controller", "lqr_controller", "recorder", "composed", "gpi-ros"} <= scripts


def test_share_directory_is_real_directories_with_file_links():
    share = VENV / "share" / "gpi_ros"
    found = {str(Path(d, f).relative_to(share)) for d, _, files in os.walk(share) for f in files}
    assert "launch/paper.launch.py" in found and "config/paper_params.yaml" in found and "package.xml" in found
    assert not any(Path(d).is_symlink() for d, _, _ in os.walk(share))
    done = _ros2("launch", "gpi_ros", "paper.launch.py", "--show-args")
    assert done.returncode == 0, done.stderr
    for name in ("clock_mode", "rate_hz", "record", "layout", "scenario", "controllers", "out"):
        assert f"'{name}':" in done.stdout


def test_a_parameter_file_applies_under_the_name_ros2_run_gives():
    # issue 13: the file's `/gpi/gpi:` section was silently not applied to /gpi/gpi_controller
    proc = subprocess.Popen([str(ROS2), "run", "gpi_ros", "gpi_controller", "--ros-args", "-r", "__ns:=/gpi",
                             "--params-file", "config/paper_params.yaml"], cwd=ROOT, env=ros_environment(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while True:
            got = _ros2("param", "get", "/gpi/gpi_controller", "W0")
            if got.returncode == 0 and "values" in got.stdout or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        assert got.stdout.strip() == "Double values are: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0]", got
        # (ros2 param waits 1 s for the node by default: a fresh-clone CI run's second call, through a
        # direct node under load, said "Node not found" for a node the first call had just read)
        got = _ros2("param", "get", "/gpi/gpi_controller", "learner.T", "--timeout", "15")
        assert got.stdout.strip() == "Double value is: 6.6", got
    finally:
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in its terminal
        out, _ = proc.communicate(timeout=30)
        _ros2("daemon", "stop")  # the daemon the first `ros2 param` call spawned (per domain) is ours to stop
    assert proc.returncode == 0, out
    assert "WARN" not in out, out
