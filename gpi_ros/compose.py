"""Composition: several nodes of a stack in one process, on one executor.

``python -m gpi_ros.compose STACK.yaml [--executor events|single]`` runs every node listed in
the stack file that :mod:`gpi_ros.launcher` writes (``--composed``): no inter-process hop
between a plant and its controller, one Python interpreter for the whole stack. The plants
share one fixed-rate loop (:func:`plant_sim.plant_node.run_plants`).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import importlib

import yaml

from gpi_ros.nodes.common import serve, warn_unused_parameter_files
from gpi_ros.nodes.executors import EXECUTORS
from gpi_ros.process import local_ros_defaults
from gpi_ros.ros_args import without_ros_args
from gpi_ros.signals import stop_request

NODE_CLASSES = {
    "plant_sim": ("plant_sim.plant_node", "PlantSimNode"),
    "gpi_controller": ("gpi_ros.nodes.gpi_controller", "GpiControllerNode"),
    "lqr_controller": ("gpi_ros.nodes.lqr_controller", "LqrControllerNode"),
}


def main(argv: list[str] | None = None) -> int:
    """Entry point: build every node of the stack file and spin them together."""
    local_ros_defaults()  # loopback discovery, the project's Fast DDS profile
    parser = argparse.ArgumentParser(prog="gpi_ros.compose", description=__doc__.splitlines()[0])
    parser.add_argument("stack", help="stack file written by gpi-ros launch --composed")
    parser.add_argument("--executor", choices=EXECUTORS, default=os.environ.get("GPI_ROS_EXECUTOR", "events"))
    args = parser.parse_args(without_ros_args(sys.argv[1:] if argv is None else argv))
    spec = yaml.safe_load(Path(args.stack).read_text())

    def make_nodes() -> list:
        nodes = []
        for entry in spec["nodes"]:
            if stop_request().signals:  # stopped while building: serve ends with the nodes built so far
                break
            module, cls = NODE_CLASSES[entry["executable"]]
            node_class = getattr(importlib.import_module(module), cls)
            cli_args = ["--ros-args", *entry["ros_args"]]
            nodes.append(node_class(cli_args=cli_args))
            warn_unused_parameter_files(nodes[-1], cli_args)
        return nodes

    return serve(make_nodes, args.executor)


if __name__ == "__main__":
    raise SystemExit(main())
