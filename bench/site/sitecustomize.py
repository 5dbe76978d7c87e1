"""Hooks of the bench's experiments in the stack's node processes (bench/trace_callbacks.py).

Loaded by every Python process started with ``bench/site`` on ``PYTHONPATH`` (it then hides any
other ``sitecustomize`` on the path, e.g. a distribution's). It acts only in a node process of the
stack (command line ``gpi_ros.entry_points NAME`` or ``gpi_ros.compose``) and only when its
variables are set; it imports nothing of the package itself, so a node process still installs
its stop-signal handler first (:mod:`gpi_ros.entry_points`):

- ``GPI_ROS_BENCH_CPUS`` (``plant_sim=0,gpi_controller=1``): a process running that executable
  restricts itself to that CPU (``os.sched_setaffinity``) at start; its threads inherit it.
- ``GPI_ROS_TRACE_DIR``: once the process has loaded the controller node (or the plant node)
  module with ``importlib.import_module``, wraps on ``CLOCK_MONOTONIC`` ``GpiControllerNode._on_state`` (entry, first command published,
  exit, newest seq) and the plant's ``TimingRecorder.record`` (each state's publish), and saves
  them as ``.npy`` in that directory at exit (also on ``os._exit``, which the entry points call).
"""

import os
import sys
import time

try:
    with open(f"/proc/{os.getpid()}/cmdline") as _source:
        _COMMAND = _source.read().replace("\0", " ") + " "
except OSError:
    _COMMAND = ""
_NODE_PROCESS = "gpi_ros.entry_points " in _COMMAND or "gpi_ros.compose " in _COMMAND

if _NODE_PROCESS and os.environ.get("GPI_ROS_BENCH_CPUS"):
    for _item in os.environ["GPI_ROS_BENCH_CPUS"].split(","):
        _name, _, _cpu = _item.partition("=")
        if f"gpi_ros.entry_points {_name.strip()} " in _COMMAND:
            os.sched_setaffinity(0, {int(_cpu)})
            break

if _NODE_PROCESS and os.environ.get("GPI_ROS_TRACE_DIR"):
    import atexit
    import importlib

    _DIR = os.environ["GPI_ROS_TRACE_DIR"]
    _callbacks: list[tuple[int, float, float, float]] = []
    _publishes: list[tuple[int, float]] = []
    _patched: set[str] = set()

    def _save() -> None:
        import numpy as np

        if _callbacks:
            np.save(os.path.join(_DIR, f"callbacks_{os.getpid()}.npy"), np.array(_callbacks))
        if _publishes:
            np.save(os.path.join(_DIR, f"publishes_{os.getpid()}.npy"), np.array(_publishes))

    atexit.register(_save)
    _exit = os._exit

    def _save_then_exit(code):  # the node entry points end with os._exit: no atexit
        _save()
        _exit(code)

    os._exit = _save_then_exit

    def _patch_controller(module) -> None:
        node = module.GpiControllerNode
        on_state, publish = node._on_state, node._publish_command

        def traced_on_state(self, data):
            entered = time.monotonic()
            self._trace_first = 0.0
            on_state(self, data)
            _callbacks.append((self._last_seq, entered, self._trace_first, time.monotonic()))

        def traced_publish(self, msg, u):
            if not getattr(self, "_trace_first", 0.0):
                self._trace_first = time.monotonic()
            publish(self, msg, u)

        node._on_state, node._publish_command = traced_on_state, traced_publish

    def _patch_plant(module) -> None:
        record = module.TimingRecorder.record

        def traced_record(self, publish_time, latency, seq):
            _publishes.append((seq, publish_time))
            record(self, publish_time, latency, seq)

        module.TimingRecorder.record = traced_record

    _PATCHES = {"gpi_ros.nodes.gpi_controller": _patch_controller, "plant_sim.plant_node": _patch_plant}
    _import_module = importlib.import_module

    def _import_and_patch(name, package=None):
        """``importlib.import_module``, which the entry points and gpi_ros.compose load the node modules
        with: a node module is patched once it is executed, before its program builds a node (a
        subscription keeps the bound callback it was created with)."""
        module = _import_module(name, package)
        for target, patch in _PATCHES.items():
            # (fully executed: its main, defined last, exists; rclpy's own loader calls this mid-import)
            if target not in _patched and hasattr(sys.modules.get(target), "main"):
                _patched.add(target)
                patch(sys.modules[target])
        return module

    importlib.import_module = _import_and_patch
