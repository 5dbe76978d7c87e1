"""Hooks of the bench's experiments in every stack process (bench/trace_callbacks.py).

Loaded by every Python process started with ``bench/site`` on ``PYTHONPATH``; each hook acts only
when its variable is set, else the file does nothing:

- ``GPI_ROS_BENCH_CPUS`` (``plant_sim=0,gpi_controller=1``): a node process whose command line
  runs that executable (``gpi_ros.entry_points NAME``) restricts itself to that CPU
  (``os.sched_setaffinity``) before anything else; its threads inherit it.
- ``GPI_ROS_TRACE_DIR``: wraps, on ``CLOCK_MONOTONIC``, ``GpiControllerNode._on_state`` (entry,
  first command published, exit, newest seq) and the plant's ``TimingRecorder.record`` (each
  state's publish), and saves them as ``.npy`` in that directory at exit (also on ``os._exit``).
"""

import atexit
import os
import time

_CPUS = os.environ.get("GPI_ROS_BENCH_CPUS")
_DIR = os.environ.get("GPI_ROS_TRACE_DIR")

if _CPUS:
    with open(f"/proc/{os.getpid()}/cmdline") as _source:
        _command = _source.read().replace("\0", " ")
    for _item in _CPUS.split(","):
        _name, _cpu = _item.split("=")
        if f"gpi_ros.entry_points {_name.strip()} " in f"{_command} ":
            os.sched_setaffinity(0, {int(_cpu)})
            break

if _DIR:
    import numpy as np

    _callbacks: list[tuple[int, float, float, float]] = []
    _publishes: list[tuple[int, float]] = []

    def _save() -> None:
        tag = f"{os.getpid()}"
        if _callbacks:
            np.save(os.path.join(_DIR, f"callbacks_{tag}.npy"), np.array(_callbacks))
        if _publishes:
            np.save(os.path.join(_DIR, f"publishes_{tag}.npy"), np.array(_publishes))

    atexit.register(_save)
    _exit = os._exit

    def _save_then_exit(code):  # the node entry points end with os._exit (gpi_ros.entry_points): no atexit
        _save()
        _exit(code)

    os._exit = _save_then_exit

    def _patch() -> None:
        try:  # (imports rclpy, not rclpy.init: a node process still sets itself up before that)
            from gpi_ros.nodes import gpi_controller
            from plant_sim import plant_node
        except ImportError:  # not a stack process
            return
        on_state, publish = gpi_controller.GpiControllerNode._on_state, gpi_controller.GpiControllerNode._publish_command
        record = plant_node.TimingRecorder.record

        def traced_on_state(self, data):
            entered = time.monotonic()
            self._trace_first = 0.0
            on_state(self, data)
            _callbacks.append((self._last_seq, entered, self._trace_first, time.monotonic()))

        def traced_publish(self, msg, u):
            if not getattr(self, "_trace_first", 0.0):
                self._trace_first = time.monotonic()
            publish(self, msg, u)

        def traced_record(self, publish_time, latency, seq):
            _publishes.append((seq, publish_time))
            record(self, publish_time, latency, seq)

        gpi_controller.GpiControllerNode._on_state = traced_on_state
        gpi_controller.GpiControllerNode._publish_command = traced_publish
        plant_node.TimingRecorder.record = traced_record

    _patch()
