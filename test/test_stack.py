"""The scenario -> ROS 2 nodes mapping (gpi_ros.stack) and the committed parameter file."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from gpi_ros.core.errors import ConfigError
from gpi_ros.core.scenario import load_scenario
from gpi_ros.stack import build_stack

ROOT = Path(__file__).resolve().parents[1]


def test_committed_params_file_is_up_to_date():
    # config/paper_params.yaml is what `gpi-ros params config/paper.yaml --controllers gpi,lqr` writes
    stack = build_stack(load_scenario(ROOT / "config" / "paper.yaml"), clock_mode="realtime",
                        controllers=["gpi", "lqr"])
    committed = yaml.safe_load((ROOT / "config" / "paper_params.yaml").read_text())
    assert committed == stack.params_document()


def test_side_by_side_gives_each_controller_its_plant():
    stack = build_stack(load_scenario(ROOT / "config" / "paper.yaml"), clock_mode="lockstep",
                        controllers=["gpi", "lqr"], extra_subscribers=1)
    labels = sorted(node.label for node in stack.nodes)
    # the executables' default names: `ros2 run gpi_ros gpi_controller --ros-args -r __ns:=/gpi` is /gpi/gpi_controller
    assert labels == ["/gpi/gpi_controller", "/gpi/plant_sim", "/lqr/lqr_controller", "/lqr/plant_sim"]
    plants = {node.namespace: node for node in stack.nodes if node.executable == "plant_sim"}
    assert plants["/gpi"].parameters["controller"] == "gpi"
    assert plants["/gpi"].parameters["min_subscribers"] == 2  # controller + recorder
    # two lockstep plants: one simulation clock each
    assert ("/clock", "/gpi/clock") in plants["/gpi"].remaps


def test_parameters_carry_the_scenario_values():
    scenario = load_scenario(ROOT / "config" / "recommended.yaml")
    stack = build_stack(scenario, controllers=["gpi_windows"])
    gpi = next(n for n in stack.nodes if n.executable == "gpi_controller").parameters
    assert gpi["learner.T"] == 3.3 and gpi["learner.sweeps"] == 20 and gpi["learner.delta2"] == 0.1
    assert gpi["learner.eager"] is False and gpi["learner.probing.kind"] == "none"
    # an entry with the defaults sets no learner parameter: the node's defaults are the same rules
    defaults = next(n for n in build_stack(scenario, controllers=["gpi"]).nodes
                    if n.executable == "gpi_controller").parameters
    assert not [k for k in defaults if k.startswith("learner.")]
    assert gpi["model.b"] == [0.0, 0.0, 0.0, 1.0]
    plant = next(n for n in stack.nodes if n.executable == "plant_sim").parameters
    assert plant["plant.springs"] == [1.0, 1.0, 30.0] and plant["rate_hz"] == 1000.0


def test_shared_layout_selects_one_controller():
    stack = build_stack(load_scenario(ROOT / "config" / "paper.yaml"), layout="shared",
                        controllers=["gpi", "lqr"], namespace="plant", select="lqr")
    plant = next(n for n in stack.nodes if n.executable == "plant_sim")
    assert plant.namespace == "/plant" and plant.parameters["controller"] == "lqr"
    # two controllers in one namespace: named after the controllers
    assert sorted(n.label for n in stack.nodes) == ["/plant/gpi", "/plant/lqr", "/plant/plant_sim"]
    assert plant.parameters["min_controllers"] == 2


@pytest.mark.parametrize("kwargs, field", [({"layout": "ring"}, "layout"), ({"clock_mode": "fast"}, "clock_mode"),
                                           ({"layout": "shared", "select": "nope"}, "select")])
def test_bad_stack_options(kwargs, field):
    with pytest.raises(ConfigError) as err:
        build_stack(load_scenario(ROOT / "config" / "paper.yaml"), **kwargs)
    assert err.value.field == field


def test_parameter_overrides_reach_the_named_executable_only():
    stack = build_stack(load_scenario(ROOT / "config" / "paper.yaml"))
    unknown = stack.override(["gpi_controller:qos.state_depth=1", "u_max=[2]", " plant_sim : rate_hz = 500 "])
    assert unknown == ["gpi_controller:qos.state_depth=1", "u_max=[2]"]  # not set by the stack before
    for spec in stack.nodes:
        assert spec.parameters["u_max"] == [2]
        assert ("qos.state_depth" in spec.parameters) == (spec.executable == "gpi_controller")
        if spec.executable == "gpi_controller":
            assert spec.parameters["qos.state_depth"] == 1
        if spec.executable == "plant_sim":  # a float parameter stays a float (ROS types are strict)
            assert spec.parameters["rate_hz"] == 500.0 and isinstance(spec.parameters["rate_hz"], float)
    assert "&id" not in yaml.safe_dump(stack.params_document())  # no shared objects (YAML anchors)


@pytest.mark.parametrize("text", ["nonsense", "=1", ":u_max=1", "recorderx:depth=1", "gpi_controller:x=[1,",
                                  "plant_sim:rate_hz=~", "plant_sim:rate_hz={a: 1}"])
def test_bad_parameter_overrides(text):
    stack = build_stack(load_scenario(ROOT / "config" / "paper.yaml"))
    with pytest.raises(ConfigError) as err:
        stack.override([text])
    assert err.value.field == "param"
