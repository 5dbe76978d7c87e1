"""Console scripts of the node executables (``ros2 run gpi_ros <executable>``).

Importing this module installs the stop-signal handler (:func:`gpi_ros.signals.stop_request`)
before anything else of the package is imported (numpy, rclpy, even dataclasses), so a SIGINT or
SIGTERM during the second of start-up also ends the process cleanly with exit code 0 instead of
a ``KeyboardInterrupt`` traceback. Only a signal while the interpreter itself starts (before this
module runs: ~0.1 s, longer on a loaded machine) takes the default action: exit code -15
(SIGTERM) or 1 / -2 (SIGINT). Once the handler is in place, ``/proc/<pid>/status`` shows SIGTERM
(bit 15) in ``SigCgt``; test/test_signal_bursts.py waits for that.
"""

from __future__ import annotations

import importlib
import os
import sys

from gpi_ros.signals import stop_request  # noqa: I001 (first: before anything heavy is imported)

stop_request()  # at import: the console script imports this module, then calls one of the functions below


def _main(module: str) -> int:
    stop_request()
    code = int(importlib.import_module(module).main() or 0)
    # The node is shut down and its output written: leave now. The interpreter's finalization
    # would restore the default signal handlers first, and a late SIGTERM would then kill it (-15).
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def plant_sim() -> int:
    """``plant_sim``: :func:`plant_sim.plant_node.main`."""
    return _main("plant_sim.plant_node")


def gpi_controller() -> int:
    """``gpi_controller``: :func:`gpi_ros.nodes.gpi_controller.main`."""
    return _main("gpi_ros.nodes.gpi_controller")


def lqr_controller() -> int:
    """``lqr_controller``: :func:`gpi_ros.nodes.lqr_controller.main`."""
    return _main("gpi_ros.nodes.lqr_controller")


def recorder() -> int:
    """``recorder``: :func:`gpi_ros.nodes.recorder.main`."""
    return _main("gpi_ros.nodes.recorder")


def composed() -> int:
    """``composed``: :func:`gpi_ros.compose.main` (the nodes of a stack file in one process)."""
    return _main("gpi_ros.compose")


if __name__ == "__main__":  # python -m gpi_ros.entry_points EXECUTABLE [ARGS ...] (gpi_ros.process.node_command)
    from gpi_ros.process import NODE_MODULES

    if len(sys.argv) < 2 or sys.argv[1] not in NODE_MODULES:
        sys.exit(f"usage: python -m gpi_ros.entry_points {{{','.join(NODE_MODULES)}}} [ARGS ...]")
    _main(NODE_MODULES[sys.argv.pop(1)])
