"""Parameter-file sections and ROS arguments (gpi_ros.ros_args), against rcl's documented rules.

rcl applies a section to a node whose fully qualified name matches its key: exactly, or with
``*`` for one token and ``/**`` for any number of them (design doc "ROS 2 parameter files").
"""

from __future__ import annotations

from pathlib import Path

import pytest

from gpi_ros.core.scenario import load_scenario
from gpi_ros.process import ProcessGroup
from gpi_ros.ros_args import (key_matches, parameter_arguments, params_file_arguments, sections,
                              unused_file_warnings, without_ros_args)
from gpi_ros.stack import build_stack

ROOT = Path(__file__).resolve().parents[1]
PAPER_PARAMS = ROOT / "config" / "paper_params.yaml"


@pytest.mark.parametrize("key, fqn, expected", [
    ("/gpi/gpi_controller", "/gpi/gpi_controller", True),
    ("gpi/gpi_controller", "/gpi/gpi_controller", True),     # keys are absolute
    ("/gpi/gpi", "/gpi/gpi_controller", False),               # the mistake of issue 13
    ("/**", "/gpi/gpi_controller", True),
    ("/**", "/plant_sim", True),
    ("/**/plant_sim", "/plant_sim", True),
    ("/**/plant_sim", "/a/b/plant_sim", True),
    ("/**/plant_sim", "/a/plant_simx", False),
    ("/gpi/*", "/gpi/plant_sim", True),
    ("/gpi/*", "/gpi/sub/plant_sim", False),                  # * is one token
    ("/*/plant_sim", "/lqr/plant_sim", True),
])
def test_section_keys_match_as_rcl_does(key, fqn, expected):
    assert key_matches(key, fqn) is expected


def test_nested_keys_and_parameter_maps_are_flattened():
    document = {"gpi": {"gpi_controller": {"ros__parameters": {"learner": {"T": 6.6}, "W0": [1.0]}}},
                "/**": {"ros__parameters": {"use_sim_time": False}}}
    assert sections(document) == {"/gpi/gpi_controller": {"learner.T": 6.6, "W0": [1.0]},
                                  "/**": {"use_sim_time": False}}


def test_ros_arguments_are_found_and_removed():
    argv = ["schedule", "x.yaml", "--ns", "/gpi", "--ros-args", "-r", "__ns:=/a", "--params-file", "p.yaml", "--",
            "--more"]
    assert params_file_arguments(argv) == ["p.yaml"]
    assert without_ros_args(argv) == ["schedule", "x.yaml", "--ns", "/gpi", "--more"]
    assert params_file_arguments(["--params-file", "outside.yaml"]) == []  # not a ROS argument there


def test_the_committed_file_applies_to_the_names_ros2_run_gives():
    stack = build_stack(load_scenario(ROOT / "config" / "paper.yaml"), clock_mode="realtime", controllers=["gpi", "lqr"])
    for spec in stack.nodes:  # each node declares at least the parameters the stack sets for it
        fqn = f"{spec.namespace}/{spec.executable}"  # what `ros2 run gpi_ros <exe> --ros-args -r __ns:=<ns>` gives
        assert unused_file_warnings([PAPER_PARAMS], fqn, spec.parameters) == [], fqn


def test_a_file_without_a_section_for_the_node_is_reported_loudly():
    [warning] = unused_file_warnings([PAPER_PARAMS], "/robot/gpi_controller", ["W0"])
    assert "sets NOTHING for node /robot/gpi_controller" in warning and "DEFAULT parameters" in warning
    assert "/gpi/gpi_controller" in warning  # the sections it has


def test_undeclared_names_in_a_matching_section_are_reported(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("/**/lqr_controller:\n  ros__parameters:\n    cost.q: [1.0]\n    cost.rr: [1.0]\n")
    [warning] = unused_file_warnings([path], "/lqr/lqr_controller", ["cost.q", "cost.r"])
    assert "cost.rr" in warning and "not declared" in warning


def test_parameter_arguments_are_the_names_set_for_the_node():
    argv = ["--ros-args", "-p", "rate_hz:=100.0", "--param", "plant_sim:duration:=5", "-p", "other:x:=1",
            "-p", "x0:=[0.1, 0.0]", "--", "-p", "outside:=1"]
    assert parameter_arguments(argv, "/plant_sim") == ["rate_hz", "duration", "x0"]
    assert parameter_arguments(argv, "/other") == ["rate_hz", "x", "x0"]
    assert parameter_arguments(argv, "/gpi/plant_sim") == ["rate_hz", "x0"]  # (rcl: the prefix is a full name)
    assert parameter_arguments(["--ros-args", "-p", "/**/plant_sim:a:=1"], "/gpi/plant_sim") == ["a"]


def test_a_node_warns_about_a_misspelt_parameter_and_keeps_running(tmp_path):
    # rcl ignores -p for names a node never declares: before, `-p rate_hzz:=100` ran at the default rate silently
    group = ProcessGroup(tmp_path / "logs")
    try:
        node = group.start_node("lqr", "lqr_controller", ["-r", "__ns:=/typo", "-p", "nmae:=c1",
                                                          "-p", "name:=c1", "-p", "plant_sim:x:=1"])
        group.wait(lambda: "lqr_controller 'c1'" in node.log(), timeout=60.0, what="the controller's start line")
        # (the warnings come once the node is built, after its start line: wait for them too)
        group.wait(lambda: "has no parameter" in node.log(), timeout=30.0, what="the unused-parameter warning")
        log = node.log()
        assert "-p nmae:=...: /typo/lqr_controller has no parameter 'nmae': ignored (did you mean 'name'?)" in log
        assert "'x'" not in log and "has no parameter 'name'" not in log  # (another node's, and a declared one)
        assert node.running()
    finally:
        group.stop(grace=5.0)
