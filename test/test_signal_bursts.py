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
#: seconds after the start at which a burst begins: imports, node construction and DDS discovery,
#: spinning (measured start-up to spinning ~1-2 s here). A signal before the interpreter has run the
#: entry point takes the default action (entry_points docstring), so a burst never comes before every
#: process shows its SIGTERM handler in /proc/<pid>/status (a lone start takes ~0.1 s; five at once
#: on a slow CI machine took over 0.3 s and three nodes ended -15)
MOMENTS = (0.3, 0.8, 3.0)
ABORT_MARKERS = ("terminate called", "Traceback", "error_already_set", "core dumped")
#: a process that hangs is ended with SIGABRT first: faulthandler writes every thread's Python stack to
#: its log, so a failure shows where it hung
DUMP_ON_ABORT = {"PYTHONFAULTHANDLER": "1"}


def _abort_with_tracebacks(proc: subprocess.Popen) -> None:
    """End a hung process by SIGABRT (its threads' stacks go to its log), SIGKILL if that does not end it."""
    os.kill(proc.pid, signal.SIGABRT)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _catches_sigterm(pid: int) -> bool:
    """Whether the process has a handler for SIGTERM (bit 15 - 1 of SigCgt in /proc/<pid>/status)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    caught = next(int(line.split()[1], 16) for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(caught >> (signal.SIGTERM - 1) & 1)


def _wait_for_handlers(procs: dict[str, subprocess.Popen], tmp_path: Path, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    waiting = dict(procs)
    while waiting:
        for kind, proc in list(waiting.items()):
            if proc.poll() is not None:
                pytest.fail(f"{kind} exited ({proc.returncode}) before any signal:\n"
                            f"{(tmp_path / f'{kind}.log').read_text(errors='replace')[-1500:]}")
            if _catches_sigterm(proc.pid):
                del waiting[kind]
        if waiting and time.monotonic() > deadline:
            pytest.fail(f"no SIGTERM handler after {timeout:g} s in: {', '.join(waiting)}")
        time.sleep(0.005)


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
    procs = {}
    started = time.monotonic()
    for kind, command in _commands(tmp_path).items():
        bag = tmp_path / f"bag-{kind}"
        with open(tmp_path / f"{kind}.log", "w") as log:
            procs[kind] = subprocess.Popen([str(bag) if a == "BAG" else a for a in command], stdout=log,
                                           stderr=subprocess.STDOUT, env=ros_environment(extra=DUMP_ON_ABORT),
                                           start_new_session=True)
    _wait_for_handlers(procs, tmp_path)
    time.sleep(max(0.0, started + moment - time.monotonic()))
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
            _abort_with_tracebacks(proc)
            code = "hung"
        text = (tmp_path / f"{kind}.log").read_text(errors="replace")
        if code != 0 or any(marker in text for marker in ABORT_MARKERS):
            tail = 8000 if code == "hung" else 1500  # a hung process's log ends with its threads' stacks
            failures.append(f"{kind}: exit {code}\n{text[-tail:]}")
        elif kind == "recorder" and (tmp_path / "bag-recorder").exists():
            # the bag is finalized: metadata.yaml written and readable by the analysis' reader
            assert (tmp_path / "bag-recorder" / "metadata.yaml").exists()
            bag_info(tmp_path / "bag-recorder")
    assert not failures, "\n\n".join(failures)


def test_console_scripts_catch_stop_signals_before_importing_anything_heavy():
    # the handler is in place as soon as the console script has imported gpi_ros.entry_points, and
    # that import loads nothing else (before the fix, gpi_ros.process with dataclasses and typing came
    # first, and a SIGTERM during that import killed plant_sim with -15)
    probe = ("import sys, signal; before = set(sys.modules); import gpi_ros.entry_points; "
             "from gpi_ros.signals import StopRequest; "
             "print(isinstance(signal.getsignal(signal.SIGTERM), StopRequest), "
             "isinstance(signal.getsignal(signal.SIGINT), StopRequest), "
             "sorted(set(sys.modules) - before))")
    out = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True,
                         env=ros_environment()).stdout.split(" ", 2)
    assert out[:2] == ["True", "True"]
    loaded = eval(out[2])  # the modules the import added
    assert set(loaded) <= {"gpi_ros", "gpi_ros.signals", "gpi_ros.entry_points", "__future__"}, loaded
