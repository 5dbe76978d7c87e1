"""Glue shared by the ROS 2 nodes: parameters, QoS, message conversion, ``main``.

Nothing here computes control: it turns parameters and messages into the core's
arrays and objects and back.
"""

from __future__ import annotations

import argparse
import difflib
import gc
import os
import sys
from typing import Any, Callable, Sequence

import numpy as np
import rclpy
import rclpy.executors
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from gpi_ros.core.errors import ConfigError
from gpi_ros.nodes.executors import EXECUTORS, ResilientSpinner, make_executor, release_nodes  # noqa: F401 (re-exported)
from gpi_ros.nodes.sched import apply_from_environment as apply_sched_fifo
from gpi_ros.signals import stop_request
from gpi_ros.ros_args import parameter_arguments, params_file_arguments, unused_file_warnings
from gpi_ros.process import local_ros_defaults
from gpi_ros.core.scenario import build_plant, weight_matrix
from gpi_ros.core.validation import check_pd, check_psd
from plant_sim.models import Plant

#: State and command streams: reliable, and 10 s deep so that a recorder or a slow
#: subscriber never loses a 1 kHz sample while it catches up.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: Latched topics (plant_params): late joiners get the last message.
#: A recorder's progress on a state stream ``X``: ``X/recorded`` (rosgraph_msgs/Clock, the stamp of the
#: newest state written), every RECORDED_EVERY states; a lockstep plant waits for it.
RECORDED_SUFFIX = "/recorded"
RECORDED_EVERY = 32
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Diagnostics (gpi_status): reliable, a short history.
STATUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}


def declare_stream_qos(node: Node) -> QoSProfile:
    """QoS of the state and command streams from the parameters ``qos.reliability`` and ``qos.depth``.

    ``reliable`` (default) never drops a sample a subscriber has room for; ``best_effort``
    skips retransmission (lower latency under load, may drop). A best-effort publisher is not
    matched by reliable subscribers: give every node of a stack the same setting.
    """
    reliability = declare(node, "qos.reliability", "reliable", "state/command streams: reliable or best_effort",
                          read_only=True)
    depth = declare(node, "qos.depth", STREAM_QOS.depth, "state/command streams: history depth", read_only=True)
    if reliability not in RELIABILITY:
        raise ConfigError("qos.reliability", f"expected one of {', '.join(RELIABILITY)}, got {reliability!r}")
    if not isinstance(depth, int) or depth < 1:
        raise ConfigError("qos.depth", f"expected an integer >= 1, got {depth!r}")
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=RELIABILITY[reliability],
                      durability=DurabilityPolicy.VOLATILE)


def declare_state_qos(node: Node, stream: QoSProfile) -> QoSProfile:
    """QoS of a controller's state subscription: ``stream``'s, with the depth ``qos.state_depth``.

    ``0`` (default) keeps ``qos.depth``: every sample reaches the learner, in order, and a
    controller that fell behind (samples queued after a stall) answers only the newest of them
    (:mod:`gpi_ros.nodes.backlog`; before, it answered every queued, stale sample late, and the
    backlog of late answers lasted: every-answer p99 4-287 ms at 1 kHz). ``1``: the subscription
    keeps the newest state only; the periods the controller skipped reach the learner as one
    longer step with the last input held, which is wrong data for the learner when the input
    changed (two realtime paper demos with ``1`` ended with 6.1 % and 1.4 % gain errors where
    ``0`` learns what lockstep learns). In lockstep one sample is in flight at a time and both
    are the same.
    """
    depth = declare(node, "qos.state_depth", 0, "controllers: history depth of the state subscription "
                    "(0: qos.depth, every sample in order; 1: act on the newest state only)", read_only=True)
    if not isinstance(depth, int) or depth < 0:
        raise ConfigError("qos.state_depth", f"expected an integer >= 0, got {depth!r}")
    if depth == 0:
        return stream
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=stream.reliability,
                      durability=stream.durability)


def declare(node: Node, name: str, default: Any, description: str, read_only: bool = False) -> Any:
    """Declare a parameter with a default and a description; return its value.

    ``default`` may be a ``Parameter.Type`` for an optional array without default;
    the value is then None unless the parameter was given.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    param = node.declare_parameter(name, default, descriptor)
    try:
        value = param.value
    except Exception:  # rclpy raises ParameterUninitializedException for typed, unset parameters
        return None
    return list(value) if isinstance(value, (list, tuple)) or hasattr(value, "tolist") else value


def param_value(node: Node, name: str) -> Any:
    """Current value of a declared parameter (None if typed and unset)."""
    try:
        value = node.get_parameter(name).value
    except Exception:
        return None
    return list(value) if hasattr(value, "__len__") and not isinstance(value, str) else value


def declare_plant(node: Node, prefix: str = "plant") -> Plant:
    """Declare the plant-model parameters and build the core model.

    ``<prefix>.type`` is ``mass_spring`` (``masses``, ``springs``, ``actuated``) or
    ``linear`` (``a``: n*n row-major, ``b``: n*m row-major, ``n``). Defaults: the
    seed paper's healthy plant (eq. 28, 30).
    """
    kind = declare(node, f"{prefix}.type", "mass_spring", "plant model: mass_spring or linear", read_only=True)
    masses = declare(node, f"{prefix}.masses", [1.0, 1.0], "mass_spring: masses m1..mN (kg)", read_only=True)
    springs = declare(node, f"{prefix}.springs", [1.0, 1.0, 30.0],
                      "mass_spring: stiffnesses k1..k{N+1} (N/m), wall-m1, ..., mN-wall", read_only=True)
    actuated = declare(node, f"{prefix}.actuated", [2], "mass_spring: 1-based masses the force acts on",
                       read_only=True)
    a = declare(node, f"{prefix}.a", Parameter.Type.DOUBLE_ARRAY, "linear: A, n*n values row-major", read_only=True)
    b = declare(node, f"{prefix}.b", Parameter.Type.DOUBLE_ARRAY, "linear: B, n*m values row-major", read_only=True)
    n = declare(node, f"{prefix}.n", 0, "linear: state dimension n", read_only=True)
    try:
        if kind == "linear":
            n = int(n)
            if n < 1 or a is None or b is None or len(a) != n * n or len(b) % n:
                raise ConfigError(f"{prefix}.a", f"expected n >= 1, n*n values in a and a multiple of n in b "
                                  f"(n = {n}, len(a) = {0 if a is None else len(a)}, len(b) = {0 if b is None else len(b)})")
            return build_plant({"type": "linear", "A": np.reshape(a, (n, n)), "B": np.reshape(b, (n, len(b) // n))})
        return build_plant({"type": kind, "masses": masses, "springs": springs, "actuated": [int(i) for i in actuated]})
    except ConfigError as exc:
        raise exc if exc.field.startswith(prefix) else ConfigError(exc.field.replace("plant", prefix, 1), exc.detail)


def declare_cost(node: Node, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Declare ``cost.q`` and ``cost.r`` (a diagonal or a full row-major matrix) and validate them."""
    q = declare(node, "cost.q", [1.0] * n, "state weight Q: n diagonal values or n*n row-major (eq. 2)",
                read_only=True)
    r = declare(node, "cost.r", [1.0] * m, "input weight R: m diagonal values or m*m row-major (eq. 2)",
                read_only=True)
    Q = flat_weight(q, "cost.q", n)
    R = flat_weight(r, "cost.r", m)
    check_psd(Q, "cost.q")
    check_pd(R, "cost.r")
    return Q, R


def flat_weight(values: Sequence[float], name: str, size: int) -> np.ndarray:
    """A weight matrix from a flat list: ``size`` diagonal values or ``size*size`` row-major."""
    values = list(values)
    if len(values) == size * size and size > 1:
        return weight_matrix(np.reshape(values, (size, size)).tolist(), name, size)
    return weight_matrix(values, name, size)


def flat_matrix(values: Sequence[float] | None, name: str, rows: int, cols: int) -> np.ndarray:
    """A ``rows x cols`` matrix from ``rows*cols`` row-major values."""
    if values is None or len(values) != rows * cols:
        raise ConfigError(name, f"expected {rows * cols} values ({rows} x {cols} row-major), "
                                f"got {0 if values is None else len(values)}")
    M = np.asarray(values, float).reshape(rows, cols)
    if not np.all(np.isfinite(M)):
        raise ConfigError(name, "contains NaN or infinity")
    return M


def rejected(reason: str) -> SetParametersResult:
    """A parameter-set rejection with its reason."""
    return SetParametersResult(successful=False, reason=reason)


def accepted() -> SetParametersResult:
    """A parameter-set acceptance."""
    return SetParametersResult(successful=True)


def to_time(msg_time, seconds: float) -> None:
    """Fill a ``builtin_interfaces/Time`` from seconds."""
    ns = int(round(seconds * 1e9))
    msg_time.sec, msg_time.nanosec = ns // 1_000_000_000, ns % 1_000_000_000


def from_time(msg_time) -> float:
    """Seconds of a ``builtin_interfaces/Time``."""
    return msg_time.sec + 1e-9 * msg_time.nanosec


def serve(make_nodes: Callable[[], list[Node]], executor_kind: str, init_args: Sequence[str] | None = None) -> int:
    """``rclpy.init``, build the nodes, spin them on one executor until shutdown; 0 on a clean exit.

    Nodes with a ``run_group(executor, nodes, running)`` static method (the plants' fixed-rate
    loop) drive the executor themselves; others are spun with ``spin_once`` until shutdown.
    SIGINT and SIGTERM, any number of them at any moment once this function runs, end it
    cleanly with exit code 0 (:func:`gpi_ros.signals.stop_request`: rclpy's handlers are not installed, so
    no ``KeyboardInterrupt`` is raised inside a callback). A node that cannot start because
    of a bad parameter prints the error and gives exit code 2. Every node warns about the
    ``--params-file`` files of ``init_args`` that set nothing for it and about parameters given to
    it that it does not declare (:func:`warn_unused_parameter_files`). A stop signal that came while
    the process imported ends it before any node is built; at the end the nodes are taken off the
    executor before they are destroyed (:func:`~gpi_ros.nodes.executors.release_nodes`).
    """
    stop = stop_request()
    local_ros_defaults()  # loopback discovery, the project's Fast DDS profile
    apply_sched_fifo()  # opt-in (GPI_ROS_SCHED_FIFO), before the DDS threads exist so that they inherit it
    rclpy.init(args=init_args, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    executor = None

    def running() -> bool:
        return rclpy.ok() and not stop.signals

    try:
        if stop.signals:  # stopped while it imported: no node to build (each DDS entity made is one to tear down)
            print("stop signal during start-up: exiting before any node was built", file=sys.stderr)
            return 0
        executor = make_executor(executor_kind)
        nodes = make_nodes()
        for node in nodes:
            warn_unused_parameter_files(node, init_args or ())
            executor.add_node(node)
        loops = [node for node in nodes if hasattr(node, "run_group")]
        if loops:
            type(loops[0]).run_group(executor, loops, running)
        else:
            gc.collect()
            gc.freeze()  # the start-up objects: a full collection no longer walks them (ms -> µs)
            spin_once = ResilientSpinner(executor, nodes[0].get_logger() if nodes else None)
            while running():
                spin_once(0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        release_nodes(executor, nodes)
        rclpy.try_shutdown()
    return 0


def warn_unused_parameter_files(node: Node, args: Sequence[str]) -> list[str]:
    """Log a warning for every ``--params-file`` of ``args`` that sets nothing for ``node`` (it then
    runs with its defaults) or sets parameters it does not declare, and for every ``-p NAME:=VALUE``
    whose NAME it does not declare (with the closest declared name: rcl ignores them silently, so
    ``-p rate_hzz:=100`` would run at the default rate); returns the warnings."""
    fqn = node.get_fully_qualified_name()
    declared = list(node.get_parameters_by_prefix(""))  # every declared parameter
    warnings = unused_file_warnings(params_file_arguments(args), fqn, declared)
    for name in dict.fromkeys(parameter_arguments(args, fqn)):
        if name not in declared:
            close = difflib.get_close_matches(name, declared, n=1)
            warnings.append(f"-p {name}:=...: {fqn} has no parameter {name!r}: ignored"
                            + (f" (did you mean {close[0]!r}?)" if close else ""))
    for text in warnings:
        node.get_logger().warning(text)
    return warnings


def spin(make_node: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Entry point of one node (``main`` of every node module): :func:`serve` for it alone.

    Non-ROS arguments: ``--executor events|single`` (default: the environment variable
    ``GPI_ROS_EXECUTOR``, else ``events``, the faster one measured in docs/benchmarks.md).
    """
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(prog=os.path.basename(argv[0]) if argv else "node")
    parser.add_argument("--executor", choices=EXECUTORS, default=os.environ.get("GPI_ROS_EXECUTOR", "events"),
                        help="rclpy executor (events: rclpy.experimental.EventsExecutor)")
    options = parser.parse_args(remove_ros_args(argv)[1:])
    return serve(lambda: [make_node()], options.executor, argv)
