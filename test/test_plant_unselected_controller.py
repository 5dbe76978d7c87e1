"""A plant with no selected controller says so when a controller's commands arrive.

A new user's README run (`gpi-ros run plant_sim ... -p clock_mode:=lockstep` and
`gpi-ros run gpi_controller ...`) stalled silently: the plant applied nothing, every lockstep
sample waited its timeout, and the only trace was an INFO line. Truth: what the plant logs for a
command from an unselected source, with and without a selection.
"""

from __future__ import annotations

import time

import rclpy
from rclpy.parameter import Parameter

from gpi_ros.nodes import cdr
from plant_sim.plant_node import PlantSimNode


class _Log:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str, **_) -> None:
        self.warnings.append(text)

    def info(self, *_args, **_kw) -> None:
        pass


def _warnings_for(selected: str, source: str) -> list[str]:
    rclpy.init()
    try:
        plant = PlantSimNode(namespace="/unsel", parameter_overrides=[Parameter("controller", value=selected)])
        log = _Log()
        plant.get_logger = lambda: log
        now = time.time()
        plant._submit(cdr.encode_command((0, 0), 0, [0.5], source), now, time.monotonic())
        plant.destroy_node()
        return log.warnings
    finally:
        rclpy.shutdown()


def test_commands_without_a_selected_controller_are_a_warning_naming_the_fix():
    warnings = _warnings_for("", "gpi")
    assert len(warnings) == 1
    assert "no controller is selected" in warnings[0]
    assert "-p controller:=gpi" in warnings[0] and "gpi-ros switch gpi --ns /unsel" in warnings[0]


def test_an_unselected_controller_beside_a_selected_one_is_normal():
    # side by side on one plant (layout shared): the other controller's commands are expected
    assert _warnings_for("lqr", "gpi") == []
