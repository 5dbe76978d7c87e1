"""Bursts of SIGINT/SIGTERM at any moment end every node kind cleanly (exit 0, no abort).

What a terminal's repeated Ctrl-C, a `timeout` wrapper or `ros2 launch`'s shutdown sends. Before
the fix, two or three SIGINTs in quick succession aborted a controller with exit -6
(`terminate called after throwing an instance of 'pybind11::error_already_set'
what(): KeyboardInterrupt`). Every executable is started as `ros2 run` starts it (the console
script in lib/gpi_ros), the bursts come while it imports, while it starts its node, and once it
spins; the recorder's bag must be finalized (metadata.yaml written, readable).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gpi_ros.bag import bag_info
from gpi_ros.core.scenario import load_scenario
from gpi_ros.launcher import write_manifest
from gpi_ros.process import ros_environment
from gpi_ros.stack import build_stack

ROOT = Path(__file__).resolve().parents[1]
LIB = Path(sys.prefix) / "lib" / "gpi_ros"
#: seconds after the start at which a burst begins: interpreter start-up / imports, node
#: construction and DDS discovery, spinning (measured start-up to spinning ~1-2 s here). A signal
#: before the interpreter has run the entry point takes the default action (entry_points docstring):
#: a moment is never earlier than 1.5 x the machine's measured time to that point (_handler_ready_s;
#: on a slow CI machine it exceeded 0.3 s and three nodes ended -15)
MOMENTS = (0.3, 0.8, 3.0)
ABORT_MARKERS = ("terminate called", "Traceback", "error_already_set", "core dumped")


def _handler_ready_s() -> float:
    """Seconds from exec to the stop-signal handler on this machine: an interpreter importing
    gpi_ros.signals, as the console scripts do first (the slowest of three)."""
    times = []
    for _ in range(3):
        start = time.monotonic()
        subprocess.run([sys.executable, "-c", "import gpi_ros.signals"], check=True, env=ros_environment())
        times.append(time.monotonic() - start)
    return max(times)


def _commands(tmp_path: Path) -> dict[str, list[str]]:
    stack = build_stack(load_scenario(ROOT / "config" / "paper.yaml"), clock_mode="realtime", controllers=["gpi"])
    params = stack.write_params(tmp_path / "params.yaml")
    manifest = write_manifest(stack, params, tmp_path / "stack.yaml")
    ros = ["--ros-args", "-r", "__ns:=/burst", "--params-file", str(ROOT / "config" / "paper_params.yaml")]
    return {
        "plant_sim": [str(LIB / "plant_sim"), *ros, "-p", "min_subscribers:=0", "-p", "min_controllers:=0"],
        "gpi_controller": [str(LIB / "gpi_controller"), *ros],
        "lqr_controller": [str(LIB / "lqr_controller"), *ros],
        "recorder": [str(LIB / "recorder"), "--all", "-o", "BAG"],
        "composed": [str(LIB / "composed"), str(manifest)],
    }


@pytest.mark.skipif(not (LIB / "plant_sim").exists(), reason=f"{LIB} missing: run make bootstrap")
@pytest.mark.parametrize("moment", MOMENTS)
def test_signal_bursts_end_every_node_cleanly(tmp_path, moment):
    ready = _handler_ready_s()
    procs = {}
    for kind, command in _commands(tmp_path).items():
        bag = tmp_path / f"bag-{kind}"
        with open(tmp_path / f"{kind}.log", "w") as log:
            procs[kind] = subprocess.Popen([str(bag) if a == "BAG" else a for a in command], stdout=log,
                                           stderr=subprocess.STDOUT, env=ros_environment(), start_new_session=True)
    time.sleep(max(moment, 1.5 * ready))
    # SIGINT, SIGTERM, SIGINT 5 ms apart (a burst), then a late SIGTERM while the node shuts down
    for sig, pause in ((signal.SIGINT, 0.005), (signal.SIGTERM, 0.005), (signal.SIGINT, 0.3), (signal.SIGTERM, 0)):
        for proc in procs.values():
            if proc.poll() is None:
                os.kill(proc.pid, sig)
        time.sleep(pause)
    failures = []
    for kind, proc in procs.items():
        try:
            code = proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = "hung"
        text = (tmp_path / f"{kind}.log").read_text(errors="replace")
        if code != 0 or any(marker in text for marker in ABORT_MARKERS):
            failures.append(f"{kind}: exit {code}\n{text[-1500:]}")
        elif kind == "recorder" and (tmp_path / "bag-recorder").exists():
            # the bag is finalized: metadata.yaml written and readable by the analysis' reader
            assert (tmp_path / "bag-recorder" / "metadata.yaml").exists()
            bag_info(tmp_path / "bag-recorder")
    assert not failures, "\n\n".join(failures)
