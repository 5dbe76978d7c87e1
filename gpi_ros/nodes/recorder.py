"""``recorder``: records topics into a rosbag2 folder (MCAP), the pip-only stand-in for ``ros2 bag record``.

Usage::

    recorder [TOPIC ...] [--all] [--gate TOPIC ...] -o DIR [--duration S] [--ros-args ...]

Every subscription is generic (``raw=True``): the CDR bytes are written unchanged
by :class:`gpi_ros.bag.BagWriter`, with the rmw reception time of each message
(wall clock, ns) as its log time. Types are discovered from the ROS graph, polled
every ``--poll`` s, so named topics may appear later, and ``--all`` picks up every
topic that ever appears (except ``/rosout`` and ``/parameter_events`` unless named).

QoS per topic, from what its publishers offer when it is first seen: reliable
unless a publisher is best effort, transient local when every publisher is
(latched topics such as ``plant_params``: the last message is delivered on
subscription), volatile otherwise; KEEP_LAST with ``--depth`` (default 10000, ten
seconds of a 1 kHz stream; a VM stall of the recorder lasts up to ~0.3 s here) so a reliable 1 kHz stream is recorded whole while the
recorder catches up. A topic seen with subscribers only is subscribed at once
(reliable, volatile), so DDS matches its publishers the moment they appear; the
QoS is adapted when they turn out best effort, or latched before anything arrived.

``--gate TOPIC`` records TOPIC but subscribes to it only once every other named
topic is recording from its publishers (or after ``--gate-timeout``, default
10 s, with a warning naming the topics still without one). A lockstep plant started with
``min_subscribers`` counting the recorder waits for that subscription to its
``state``, so its first commands and learner status are recorded too.

Progress: for every recorded ``gpi_ros_interfaces/msg/PlantState`` stream ``X`` the recorder
publishes ``X/recorded`` (rosgraph_msgs/Clock: the stamp of the newest state it wrote) every 32
states and at least every 0.1 s of their simulation time. A lockstep plant stays at most
``lockstep_recorder_lead`` s of simulation time ahead of it, so a lockstep recording is complete
however many plants run in parallel processes (one recorder cannot write five 1.5 kHz streams).

Executor: ``--executor events`` (default, as the other nodes; env
``GPI_ROS_EXECUTOR``) is rclpy's EventsExecutor, ~40 % less CPU per message; its
callbacks get no message info, so the log time is the callback's wall clock.
``--executor single`` logs the rmw reception stamp instead.

SIGINT/SIGTERM or the end of ``--duration`` stop it. The recorder handles both
signals itself (rclpy's handlers would shut the context down at once and drop what
is still queued): it first writes what is still in the subscription queues, for at
most ``--drain`` s (default 0.3; a second signal ends that at once; with
``single`` only messages received before the signal), then finalizes the bag (MCAP
summary, metadata.yaml with the per-topic counts also in ``custom_data``) and
prints the counts, last as one ``counts: {json}`` line.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import json
import math
import os
import struct
import sys
import time
from pathlib import Path
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock

from gpi_ros.nodes.common import RECORDED_EVERY, RECORDED_SUFFIX
from gpi_ros.nodes.executors import EXECUTORS, make_executor, release_nodes
from gpi_ros.signals import stop_request
from gpi_ros.bag import BagError, BagWriter, plant_state_seq, qos_record
from gpi_ros.process import local_ros_defaults

#: The plants' state stream: numbered samples (``seq``), so the recorder can count every gap.
STATE_TYPE = "gpi_ros_interfaces/msg/PlantState"
#: Topics ``--all`` leaves out unless they are named explicitly.
EXCLUDED_TOPICS = ("/rosout", "/parameter_events")
#: Progress of a recorded state stream ``X``: ``X/recorded`` (rosgraph_msgs/Clock, the stamp of the
#: newest state written), every :data:`PROGRESS_EVERY` states and at least every
#: :data:`PROGRESS_SIM_S` s of their simulation time. A lockstep plant waits for it (``lockstep_recorder_lead``).
PROGRESS_SUFFIX = RECORDED_SUFFIX
PROGRESS_EVERY = RECORDED_EVERY
PROGRESS_SIM_S = 0.1
#: Default subscription depth: ten seconds of a 1 kHz stream (a stalled recorder catches up losslessly).
DEFAULT_DEPTH = 10000
def subscription_qos(publishers: Sequence[TopicEndpointInfo], depth: int = DEFAULT_DEPTH) -> QoSProfile:
    """The QoS that matches every publisher and loses nothing they offer.

    Reliable unless a publisher is best effort (a reliable reader does not match a
    best-effort writer); transient local only if every publisher is (a transient-local
    reader does not match a volatile writer), which makes latched topics deliver their
    last message on subscription. Without publishers: reliable and volatile, which
    matches any reliable publisher that appears later.
    """
    profiles = [p.qos_profile for p in publishers]
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in profiles)
    latched = bool(profiles) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def message_class(msgtype: str) -> type:
    """The generated Python class of ``pkg/msg/Name`` (needed for the type support, even raw)."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


class RecorderNode(Node):
    """Subscribes to the selected topics as they appear and writes every message to a bag.

    ``gates`` are topics subscribed only once every other named topic is recording
    from all its publishers (see :meth:`ready`), or after ``gate_timeout`` s (0: never
    give up): a lockstep plant that waits for the recorder's subscription to its
    ``state`` then starts only when the commands and the learner status are recorded
    too, so no first message is lost.
    """

    def __init__(self, writer: BagWriter, topics: Sequence[str] = (), record_all: bool = False,
                 poll_period: float = 0.1, depth: int = DEFAULT_DEPTH, gates: Sequence[str] = (),
                 gate_timeout: float = 10.0, message_info: bool = True) -> None:
        super().__init__("recorder")
        self.writer = writer
        self.record_all = record_all
        self.depth = depth
        self.message_info = message_info
        self.gates = {self.resolve_topic_name(t) for t in gates}
        self.wanted = {self.resolve_topic_name(t) for t in topics} | self.gates
        self.subscriptions_by_topic: dict[str, object] = {}
        self._skipped: set[str] = set()
        self._provisional: set[str] = set()
        self._types: dict[str, tuple[str, type]] = {}
        self._ready_polls = 0
        self._taken = 0
        self._last_seq: dict[str, int] = {}
        self._progress: dict[str, list] = {}  # state topic -> [publisher, states since, stamp sent, newest stamp]
        self._cutoff_ns = 2**63 - 1  # no cut-off until a stop is requested
        self._stopping = False
        self.gate_timeout = gate_timeout
        self._gate_deadline = time.monotonic() + gate_timeout
        self._poll_timer = self.create_timer(poll_period, self.poll_graph)
        self.poll_graph()

    def poll_graph(self) -> None:
        """Subscribe to every selected topic that is now in the graph (gates last); report progress."""
        self.report_progress()
        graph = self.get_topic_names_and_types()
        for topic, types in graph:
            if topic in self._skipped or not self._selected(topic):
                continue
            if topic in self.subscriptions_by_topic:
                if topic in self._provisional:
                    self._check_provisional(topic)
                continue
            if topic in self.gates:
                continue
            if len(types) > 1:
                self.get_logger().warning(f"{topic}: several types {types}; recording {types[0]}")
            self._subscribe(topic, types[0], self.get_publishers_info_by_topic(topic))
        pending_gates = self.gates - set(self.subscriptions_by_topic) - self._skipped
        if pending_gates:
            # two consecutive ready polls: the publishers' side of the matching has a poll period to follow
            self._ready_polls = self._ready_polls + 1 if self.ready() else 0
            timed_out = self.gate_timeout > 0 and time.monotonic() > self._gate_deadline
            if self._ready_polls >= 2 or timed_out:
                for topic, types in graph:
                    if topic in pending_gates:
                        if self._ready_polls < 2:
                            self.get_logger().warning(
                                f"{topic}: opening the gate after {self.gate_timeout:g} s although "
                                f"{', '.join(self.not_ready())} are not recording from a publisher yet")
                        self._subscribe(topic, types[0], self.get_publishers_info_by_topic(topic))

    def ready(self) -> bool:
        """True when every named non-gate topic is recording from at least one publisher and from all it sees.

        In ``--all`` mode the other topics recorded so far must be matched likewise.
        """
        return not self.not_ready()

    def not_ready(self) -> list[str]:
        """The non-gate topics that keep the gates closed (see :meth:`ready`)."""
        waiting = []
        for topic in sorted((self.wanted | set(self.subscriptions_by_topic)) - self.gates - self._skipped):
            sub = self.subscriptions_by_topic.get(topic)
            needed = self.count_publishers(topic)
            if sub is None or sub.get_publisher_count() < (max(1, needed) if topic in self.wanted else needed):
                waiting.append(topic)
        return waiting

    def _selected(self, topic: str) -> bool:
        return topic in self.wanted or (self.record_all and topic not in EXCLUDED_TOPICS
                                        and not topic.endswith(PROGRESS_SUFFIX))

    def _subscribe(self, topic: str, msgtype: str, publishers: Sequence[TopicEndpointInfo]) -> None:
        """Subscribe with the QoS its publishers offer; provisionally (reliable, volatile) if none yet.

        Subscribing before the publishers exist lets DDS match them as soon as they
        appear, without waiting for the next graph poll (a lockstep plant may start
        the moment a controller is there).
        """
        try:
            msg_cls = message_class(msgtype)
            definition = self.writer.add_topic(topic, msgtype, [_offered(p) for p in publishers])
        except (BagError, ImportError, AttributeError, ValueError) as exc:
            self._skipped.add(topic)
            self.get_logger().error(f"not recording {topic} ({msgtype}): {exc}")
            return
        self._types[topic] = (msgtype, msg_cls)
        announced = {str(p.topic_type_hash) for p in publishers}
        if announced and definition.rihs01 not in announced:
            self.get_logger().warning(f"{topic}: type hash of the installed {msgtype} ({definition.rihs01}) differs "
                                      f"from the publishers' ({', '.join(sorted(announced))})")
        if not publishers:
            self._provisional.add(topic)
        self._create(topic, subscription_qos(publishers, self.depth), "" if publishers else " (no publisher yet)")

    def _check_provisional(self, topic: str) -> None:
        """Adapt a subscription made before any publisher existed, once publishers are known."""
        publishers = self.get_publishers_info_by_topic(topic)
        if not publishers:
            return
        self._provisional.discard(topic)
        qos = subscription_qos(publishers, self.depth)
        best_effort = qos.reliability == ReliabilityPolicy.BEST_EFFORT
        # transient local only while nothing was received: re-subscribing then cannot duplicate
        latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL and self.writer.counts[topic] == 0
        if best_effort or latched:
            self.destroy_subscription(self.subscriptions_by_topic.pop(topic))
            self._create(topic, qos, " (adapted to the publishers)")

    def _create(self, topic: str, qos: QoSProfile, note: str) -> None:
        msgtype, msg_cls = self._types[topic]
        handler = self._on_message if self.message_info else self._on_message_now
        callback = functools.partial(handler, self.writer.connection(topic))
        if msgtype == STATE_TYPE:  # the plant's numbered stream: every gap is counted, progress reported
            state_handler = self._on_state_info if self.message_info else self._on_state
            callback = functools.partial(state_handler, callback, topic)
            if topic not in self._progress:
                self._progress[topic] = [self.create_publisher(Clock, topic + PROGRESS_SUFFIX, 10), 0, None, None]
        events = SubscriptionEventCallbacks(message_lost=functools.partial(self._on_lost, topic))
        self.subscriptions_by_topic[topic] = self.create_subscription(msg_cls, topic, callback, qos, raw=True,
                                                                      event_callbacks=events)
        self.get_logger().info(f"recording {topic} [{msgtype}] {qos.reliability.name.lower()} "
                               f"{qos.durability.name.lower()} depth {qos.depth}{note}")

    def _on_message(self, connection, data: bytes, info) -> None:
        """Log time: the rmw reception stamp (SingleThreadedExecutor passes the message info)."""
        self._taken += 1
        stamp = info["received_timestamp"] or time.time_ns()
        if stamp <= self._cutoff_ns:
            self.writer.write_connection(connection, stamp, data)

    def _on_message_now(self, connection, data: bytes) -> None:
        """Log time: when the callback runs (rclpy 9's EventsExecutor cannot pass the message info)."""
        self._taken += 1
        self.writer.write_connection(connection, time.time_ns(), data)

    def _on_state(self, write: Callable, topic: str, data: bytes) -> None:
        """A PlantState message: written, and a gap in its ``seq`` counted as lost in the bag's metadata."""
        write(data)
        self._check_seq(topic, data)

    def _on_state_info(self, write: Callable, topic: str, data: bytes, info) -> None:
        """:meth:`_on_state` with the message info (SingleThreadedExecutor)."""
        write(data, info)
        self._check_seq(topic, data)

    def _check_seq(self, topic: str, data: bytes) -> None:
        seq = plant_state_seq(data)
        last = self._last_seq.get(topic)
        if last is None:
            self.writer.first_seq[topic] = seq
        elif seq > last + 1:
            self.writer.lost[topic] = self.writer.lost.get(topic, 0) + seq - last - 1
            self.get_logger().warning(f"{topic}: {self.writer.lost[topic]} samples lost so far (seq {last} -> {seq})",
                                      throttle_duration_sec=1.0)
        if last is None or seq > last:
            self._last_seq[topic] = seq
        if self._stopping:
            return  # draining after a stop request (with a cut-off what is taken may not be written): no report
        progress = self._progress[topic]
        little = data[1] & 1
        progress[3] = struct.unpack_from("<iI" if little else ">iI", data, 4)
        progress[1] += 1
        if progress[1] >= PROGRESS_EVERY or progress[2] is None or \
                (progress[3][0] - progress[2][0]) + (progress[3][1] - progress[2][1]) * 1e-9 >= PROGRESS_SIM_S:
            self._report(progress)

    @staticmethod
    def _report(progress: list) -> None:
        """Publish ``X/recorded``: the stamp of the newest state of ``X`` written."""
        publisher, _, _, stamp = progress
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = stamp
        publisher.publish(msg)
        progress[1], progress[2] = 0, stamp

    def report_progress(self) -> None:
        """Report every state stream with states written since its last report (the graph poll's timer)."""
        for progress in self._progress.values():
            if progress[1]:
                self._report(progress)

    def _on_lost(self, topic: str, info) -> None:
        """DDS reports messages of ``topic`` lost before they reached the recorder."""
        if self._types[topic][0] != STATE_TYPE:  # the state streams count their seq gaps instead
            self.writer.lost[topic] = int(info.total_count)
        self.get_logger().warning(f"{topic}: DDS reports {info.total_count} messages lost", throttle_duration_sec=1.0)

    def drain(self, executor, cutoff_ns: int, timeout: float, abort: Callable[[], bool]) -> None:
        """Write what is still queued after a stop request, for at most ``timeout`` s.

        With the message info (SingleThreadedExecutor) only messages received before
        ``cutoff_ns`` are kept. Without it (EventsExecutor) the reception time is not
        known: a queued message and one that arrived after the signal look alike, so
        everything taken is kept (the bag may extend up to ``timeout`` s past the signal).
        Stops when nothing was taken for 10 ms, after ``timeout`` s, or when ``abort()``.
        """
        self._poll_timer.cancel()
        self._stopping = True
        if self.message_info:
            self._cutoff_ns = cutoff_ns
        deadline = time.monotonic() + timeout
        idle_since = time.monotonic()
        taken = self._taken
        while time.monotonic() < deadline and not abort() and time.monotonic() - idle_since < 0.01:
            executor.spin_once(timeout_sec=0.002)
            if self._taken != taken:
                taken, idle_since = self._taken, time.monotonic()

    def missing(self) -> list[str]:
        """Named topics that were never recorded (not in the graph, or their type was unusable)."""
        return sorted(self.wanted - set(self.subscriptions_by_topic))


def _offered(publisher: TopicEndpointInfo):
    """A publisher's offered QoS as a rosbags record (bag metadata)."""
    q = publisher.qos_profile
    return qos_record(reliable=q.reliability == ReliabilityPolicy.RELIABLE,
                      transient_local=q.durability == DurabilityPolicy.TRANSIENT_LOCAL, depth=q.depth)


def build_parser() -> argparse.ArgumentParser:
    """Arguments of ``recorder`` (ROS arguments are removed before parsing)."""
    parser = argparse.ArgumentParser(prog="recorder", description="Record ROS 2 topics into a rosbag2 folder "
                                     "(metadata.yaml + MCAP with the message definitions embedded).")
    parser.add_argument("topics", nargs="*", metavar="TOPIC",
                        help="topics to record (relative names resolve in the node namespace); "
                             "they may appear later")
    parser.add_argument("--all", "-a", action="store_true", dest="record_all",
                        help="record every topic that appears (except /rosout and /parameter_events unless named)")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="bag folder to create (must not exist)")
    parser.add_argument("--duration", "-d", type=float, default=0.0, metavar="S",
                        help="stop after this many wall-clock seconds (0 = until SIGINT/SIGTERM)")
    parser.add_argument("--gate", action="append", default=[], metavar="TOPIC",
                        help="record TOPIC (e.g. the state a lockstep plant counts subscribers on) but subscribe to it "
                             "only once every other named topic is recording from its publishers (repeatable)")
    parser.add_argument("--gate-timeout", type=float, default=10.0, metavar="S",
                        help="subscribe to the gated topics after S seconds even if a named topic has no publisher "
                             "(0 = wait forever)")
    parser.add_argument("--depth", type=int, default=DEFAULT_DEPTH, help="subscription history depth")
    parser.add_argument("--poll", type=float, default=0.1, help="graph polling period (s)")
    parser.add_argument("--drain", type=float, default=0.3, metavar="S",
                        help="on SIGINT/SIGTERM, keep writing the queued messages for at most S seconds (a second "
                             "signal stops at once)")
    parser.add_argument("--executor", choices=EXECUTORS, default=os.environ.get("GPI_ROS_EXECUTOR", "events"),
                        help="rclpy executor (events: rclpy.experimental.EventsExecutor)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``recorder`` / ``ros2 run gpi_ros recorder``; returns the exit code."""
    stop = stop_request()  # first: a signal at any later moment ends the run cleanly
    full = ["recorder", *(sys.argv[1:] if argv is None else argv)]
    parser = build_parser()
    args = parser.parse_args(remove_ros_args(full)[1:])
    if not args.topics and not args.record_all and not args.gate:
        parser.error("name at least one TOPIC or give --all")
    if args.depth < 1 or args.poll <= 0 or args.duration < 0 or args.gate_timeout < 0 or args.drain < 0:
        parser.error("--depth must be >= 1, --poll > 0, and --duration, --gate-timeout, --drain >= 0")
    try:
        writer = BagWriter(Path(args.output))
    except BagError as exc:
        print(f"recorder: error: {exc}", file=sys.stderr)
        return 2
    local_ros_defaults()  # loopback discovery, the project's Fast DDS profile
    rclpy.init(args=full, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    missing: list[str] = []
    started = time.monotonic()
    end = started + args.duration if args.duration > 0 else math.inf
    try:
        executor = make_executor(args.executor)
        node = RecorderNode(writer, args.topics, args.record_all, args.poll, args.depth, args.gate,
                            args.gate_timeout, message_info=args.executor != "events")
        executor.add_node(node)
        while rclpy.ok() and not stop.signals and time.monotonic() < end:
            executor.spin_once(timeout_sec=min(0.1, max(0.0, end - time.monotonic())))
        if rclpy.ok():
            node.drain(executor, stop.time_ns or time.time_ns(), args.drain, lambda: stop.signals > 1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        counts = writer.close()
        elapsed = time.monotonic() - started
        if node is not None:
            missing = node.missing()
        release_nodes(executor, [node] if node is not None else [])
        rclpy.try_shutdown()
    total = sum(counts.values())
    print(f"recorder: wrote {writer.path} ({total} messages in {elapsed:.1f} s)")
    for topic, count in sorted(counts.items()):
        print(f"  {count:>9d}  {topic}")
    for topic in missing:
        print(f"  {'-':>9}  {topic} (never recorded)")
    if writer.lost:
        print("lost: " + json.dumps(writer.lost, sort_keys=True) + " (also in the bag's metadata)")
    print("counts: " + json.dumps(counts, sort_keys=True), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
