"""From a scenario to the ROS 2 nodes that run it: namespaces and node parameters.

Layouts
-------
``side_by_side``
    One plant per controller, each pair in its own namespace ``/<controller>``: the
    paper's comparison (GPI and LQR on identical plants, damaged at the same time).
    Every node has its executable's default name (``/gpi/plant_sim``, ``/gpi/gpi_controller``),
    so the parameter file applies to ``ros2 run gpi_ros gpi_controller --ros-args -r
    __ns:=/gpi --params-file ...`` as it is.
``shared``
    One plant in ``/<namespace>`` driven by any of the controllers, selected live with
    the ``select_controller`` service (the others keep running on the same states). Two
    controllers share the namespace, so each node is named after its controller
    (``/plant/gpi``: ``ros2 run`` needs ``-r __node:=gpi``).

The parameters written here are the same values the offline runner uses, so a
lockstep ROS run reproduces ``gpi-ros sim`` on the same scenario.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gpi_ros.core.adaptive_lqr import AdaptiveLqrConfig
from gpi_ros.core.errors import ConfigError
from gpi_ros.core.scenario import Scenario, weight_matrix
from gpi_ros.core.gpi import GpiConfig
from gpi_ros.core.offpolicy import OffPolicyConfig
from gpi_ros.core.probing import ProbingConfig

LAYOUTS = ("side_by_side", "shared")
CLOCK_MODES = ("realtime", "lockstep")
_EXECUTABLES = {"gpi": "gpi_controller", "offpolicy": "gpi_controller", "adaptive_lqr": "gpi_controller",
                "lqr": "lqr_controller", "linear": "lqr_controller"}


@dataclass
class NodeSpec:
    """One node process of a stack."""

    executable: str
    namespace: str
    node_name: str
    parameters: dict[str, Any]
    remaps: list[tuple[str, str]] = field(default_factory=list)

    @property
    def label(self) -> str:
        """``/namespace/node`` (also the log file name)."""
        return f"{self.namespace.rstrip('/')}/{self.node_name}"

    def ros_args(self, params_file: Path) -> list[str]:
        """``--ros-args`` tokens: namespace, node name, remaps and the parameter file."""
        args = ["-r", f"__ns:={self.namespace}", "-r", f"__node:={self.node_name}"]
        for src, dst in self.remaps:
            args += ["-r", f"{src}:={dst}"]
        return args + ["--params-file", str(params_file)]


@dataclass
class Stack:
    """The nodes of a run plus what the launcher does around them."""

    scenario: Scenario
    layout: str
    clock_mode: str
    nodes: list[NodeSpec]
    plants: list[str]            # namespaces with a plant_sim
    controllers: dict[str, str]  # controller name -> namespace

    def params_document(self) -> dict:
        """All parameters as one ROS 2 parameter file (``/ns/node: ros__parameters: ...``)."""
        return {spec.label: {"ros__parameters": spec.parameters} for spec in self.nodes}

    def write_params(self, path: Path) -> Path:
        """Write :meth:`params_document` as YAML."""
        path.write_text(yaml.safe_dump(self.params_document(), sort_keys=False, default_flow_style=None))
        return path

    def override(self, assignments: list[str]) -> list[str]:
        """Set node parameters from ``EXECUTABLE:NAME=VALUE`` (the nodes of that executable) or
        ``NAME=VALUE`` (every node), e.g. ``gpi_controller:qos.state_depth=1``; ``VALUE`` is
        read as YAML (``1``, ``0.5``, ``true``, ``[1, 2]``, ``text``). An integer given for a
        parameter the stack already sets to a float (or a list of floats) becomes a float, as
        ROS parameter types are strict.

        Returns the assignments whose name the stack did not set already: a default the node
        declares, or a misspelt name, which (as with ``ros2 launch``) the node ignores. The nodes
        validate the values as they start (a bad one stops the launch with the node's error).
        """
        executables = {spec.executable for spec in self.nodes}
        unknown: list[str] = []
        for text in assignments:
            target, sep, value = text.partition("=")
            executable, colon, name = target.strip().rpartition(":")
            executable, name = executable.strip(), name.strip()
            if not sep or not name or (colon and not executable):
                raise ConfigError("param", f"expected [EXECUTABLE:]NAME=VALUE, got {text!r}")
            if executable and executable not in executables:
                raise ConfigError("param", f"{text!r}: no {executable!r} node in this stack; it has "
                                  f"{', '.join(sorted(executables))}")
            try:
                parsed = yaml.safe_load(value) if value.strip() else ""
            except yaml.YAMLError as exc:
                raise ConfigError("param", f"{text!r}: value is not YAML ({exc})") from None
            if parsed is None or isinstance(parsed, dict):
                raise ConfigError("param", f"{text!r}: expected a number, boolean, text or list, got {value.strip()!r}")
            targets = [spec for spec in self.nodes if not executable or spec.executable == executable]
            if not any(name in spec.parameters for spec in targets):
                unknown.append(text)
            for spec in targets:
                spec.parameters[name] = _like(spec.parameters.get(name), copy.deepcopy(parsed))
        return unknown


def _like(current: Any, value: Any) -> Any:
    """``value`` with integers made floats where ``current`` is a float (or a list of floats)."""
    def is_int(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    if isinstance(current, float) and is_int(value):
        return float(value)
    if isinstance(current, list) and current and all(isinstance(v, float) for v in current) \
            and isinstance(value, list) and all(is_int(v) or isinstance(v, float) for v in value):
        return [float(v) for v in value]
    return value


def build_stack(scenario: Scenario, layout: str = "side_by_side", clock_mode: str = "lockstep",
                controllers: list[str] | None = None, namespace: str = "/plant", select: str | None = None,
                extra_subscribers: int = 0) -> Stack:
    """Nodes and parameters that run ``scenario`` through ROS 2.

    Parameters
    ----------
    scenario
        Validated scenario.
    layout
        ``side_by_side`` or ``shared`` (module docstring).
    clock_mode
        ``lockstep`` (deterministic, as fast as possible) or ``realtime``.
    controllers
        Subset of the scenario's controllers (default: all).
    namespace
        Plant namespace of the ``shared`` layout.
    select
        Initially selected controller of the ``shared`` layout (default: the first).
    extra_subscribers
        State subscribers besides the controllers that a lockstep plant waits for
        (e.g. 1 for a recorder), so that no sample is published before they listen.
    """
    if layout not in LAYOUTS:
        raise ConfigError("layout", f"expected one of {', '.join(LAYOUTS)}, got {layout!r}")
    if clock_mode not in CLOCK_MODES:
        raise ConfigError("clock_mode", f"expected one of {', '.join(CLOCK_MODES)}, got {clock_mode!r}")
    if scenario.plant_config.get("type") not in ("mass_spring", "linear"):
        raise ConfigError("plant.type", f"the plant node simulates mass_spring and linear plants; "
                          f"{scenario.plant_config.get('type')!r} runs offline only (gpi-ros sim)")
    for i, event in enumerate(scenario.events):
        if event.ramp > 0:
            raise ConfigError(f"events[{i}].ramp", "the plant node applies step damages only; a drift runs "
                              "offline only (gpi-ros sim)")
    names = controllers or scenario.names()
    specs = [scenario.controller(name) for name in names]
    nodes: list[NodeSpec] = []
    plants: list[str] = []
    where: dict[str, str] = {}
    if layout == "side_by_side":
        for spec in specs:
            ns = "/" + spec.name
            nodes.append(_plant_node(scenario, ns, spec.name, [spec.name], clock_mode, 1 + extra_subscribers))
            nodes.append(_controller_node(scenario, spec, ns, default_name=True))
            plants.append(ns)
            where[spec.name] = ns
    else:
        ns = namespace if namespace.startswith("/") else "/" + namespace
        chosen = select or names[0]
        if chosen not in names:
            raise ConfigError("select", f"{chosen!r} is not among the controllers {', '.join(names)}")
        nodes.append(_plant_node(scenario, ns, chosen, names, clock_mode, len(names) + extra_subscribers))
        for spec in specs:
            nodes.append(_controller_node(scenario, spec, ns))
            where[spec.name] = ns
        plants.append(ns)
    if clock_mode == "lockstep" and len(plants) > 1:
        for node in nodes:  # one simulation clock per plant
            if node.executable == "plant_sim":
                node.remaps.append(("/clock", f"{node.namespace}/clock"))
    return Stack(scenario, layout, clock_mode, nodes, plants, where)


def _flat(M: np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(M, float).ravel()]


def _plant_parameters(config: dict, prefix: str) -> dict[str, Any]:
    kind = config["type"]
    if kind == "mass_spring":
        params = {f"{prefix}.type": kind, f"{prefix}.masses": [float(v) for v in config["masses"]],
                  f"{prefix}.springs": [float(v) for v in config["springs"]]}
        if config.get("actuated") is not None:
            params[f"{prefix}.actuated"] = [int(v) for v in config["actuated"]]
        return params
    A = np.asarray(config["A"], float)
    B = np.asarray(config["B"], float).reshape(A.shape[0], -1)
    return {f"{prefix}.type": kind, f"{prefix}.n": int(A.shape[0]), f"{prefix}.a": _flat(A), f"{prefix}.b": _flat(B)}


def _probing_parameters(opts: dict) -> dict[str, Any]:
    floats = {"duration"} | {key for key, value in vars(ProbingConfig()).items() if isinstance(value, float)}
    return {f"learner.probing.{key}": (-1.0 if value is None else float(value)) if key in floats else value
            for key, value in (opts.get("probing") or {}).items()}


def _plant_node(scenario: Scenario, ns: str, selected: str, known: list[str], clock_mode: str,
                subscribers: int) -> NodeSpec:
    params = {
        "rate_hz": float(scenario.rate_hz),
        "clock_mode": clock_mode,
        "duration": float(scenario.duration),
        "exit_when_done": True,
        "x0": _flat(scenario.x0),
        "controller": selected,
        "controllers": list(known),
        "cost.q": _flat(scenario.Q),
        "cost.r": _flat(scenario.R),
        "min_subscribers": int(subscribers),
        "min_controllers": len(known),
        "publish_clock": clock_mode == "lockstep",
    }
    params.update(_plant_parameters(scenario.plant_config, "plant"))
    if scenario.sensor.active:
        params.update({"sensor.noise_std": float(scenario.sensor.noise_std),
                       "sensor.drop_rate": float(scenario.sensor.drop_rate), "sensor.seed": int(scenario.sensor.seed)})
    return NodeSpec("plant_sim", ns, "plant_sim", params)


def _controller_node(scenario: Scenario, spec, ns: str, default_name: bool = False) -> NodeSpec:
    """The controller node of ``spec``, named after the controller or (``default_name``) as its
    executable names itself."""
    node = _controller_spec(scenario, spec, ns)
    if default_name:
        node.node_name = node.executable
    return node


def _controller_spec(scenario: Scenario, spec, ns: str) -> NodeSpec:
    opts = spec.options
    n, m = scenario.plant.n, scenario.plant.m
    if spec.type == "gpi":
        B = np.asarray(opts["B"], float).reshape(n, m) if "B" in opts else scenario.plant.linearization()[1]
        params: dict[str, Any] = {"name": spec.name, "model.n": n, "model.m": m, "model.b": _flat(B),
                                  "cost.q": _flat(scenario.Q), "cost.r": _flat(scenario.R)}
        if "W0" in opts:
            params["W0"] = [float(v) for v in opts["W0"]]
        else:
            params["initial_gain"] = _flat(opts["initial_gain"])
        for key in GpiConfig.__dataclass_fields__:
            if key in opts and key not in ("max_gap", "probing"):
                value = opts[key]
                default = getattr(GpiConfig(), key)
                is_float = isinstance(default, float) or key in ("T", "delta2")  # (None: a rule's default)
                params[f"learner.{key}"] = float(value) if is_float else value
        params.update(_probing_parameters(opts))
        return NodeSpec("gpi_controller", ns, spec.name, params)
    if spec.type in ("offpolicy", "adaptive_lqr"):  # the same node, learner.type selects the core object
        params = {"name": spec.name, "learner.type": spec.type, "model.n": n, "model.m": m,
                  "cost.q": _flat(scenario.Q), "cost.r": _flat(scenario.R), "initial_gain": _flat(opts["initial_gain"])}
        if spec.type == "adaptive_lqr":  # model A knows B (model.b), like gpi
            B = np.asarray(opts["B"], float).reshape(n, m) if "B" in opts else scenario.plant.linearization()[1]
            params["model.b"] = _flat(B)
        config = OffPolicyConfig if spec.type == "offpolicy" else AdaptiveLqrConfig
        defaults = config()
        for key in config.__dataclass_fields__:
            if key in opts and key not in ("max_gap", "probing"):
                is_float = isinstance(getattr(defaults, key), float) or key == "T"  # (None: the rule's default)
                params[f"learner.{key}"] = float(opts[key]) if is_float else opts[key]
        params.update(_probing_parameters(opts))
        return NodeSpec("gpi_controller", ns, spec.name, params)
    params = {"name": spec.name, "cost.q": _flat(weight_matrix(opts.get("Q", scenario.Q.tolist()), "Q", n)),
              "cost.r": _flat(weight_matrix(opts.get("R", scenario.R.tolist()), "R", m))}
    params.update(_plant_parameters(scenario.plant_config, "model"))
    if spec.type == "linear":
        params["K"] = _flat(opts["K"])
    return NodeSpec(_EXECUTABLES[spec.type], ns, spec.name, params)
