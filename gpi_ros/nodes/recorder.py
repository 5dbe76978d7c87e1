"""``recorder``: records topics into a rosbag2 folder (MCAP), the pip-only stand-in for ``ros2 bag record``.

Usage::

    recorder [TOPIC ...] [--all] -o DIR [--duration S] [--ros-args ...]

Every subscription is generic (``raw=True``): the CDR bytes are written unchanged
by :class:`gpi_ros.bag.BagWriter`, with the message's receive time (rmw reception
stamp, ns) as log time. Types are discovered from the ROS graph, which is polled
every ``--poll`` s, so topics named on the command line may appear later, and
``--all`` picks up every topic that ever appears (except ``/rosout`` and
``/parameter_events`` unless named).

QoS, chosen per topic from what its publishers offer when it is first seen:
reliable when every publisher is reliable (else best effort), transient local
when every publisher is transient local (latched topics such as ``plant_params``:
the last message is delivered on subscription), volatile otherwise; history
KEEP_LAST with ``--depth`` (default 1000, one second of a 1 kHz stream), so a
reliable 1 kHz stream is recorded whole while the recorder catches up.

SIGINT/SIGTERM (rclpy turns both into a shutdown) or the end of ``--duration``
stop it; the bag is then finalized (MCAP summary, metadata.yaml with the per-topic
counts in ``custom_data``) and the counts are printed.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.utilities import remove_ros_args

from gpi_ros.bag import BagError, BagWriter, qos_record

#: Topics ``--all`` leaves out unless they are named explicitly.
EXCLUDED_TOPICS = ("/rosout", "/parameter_events")
#: Default subscription depth: one second of a 1 kHz stream.
DEFAULT_DEPTH = 1000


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
    """Subscribes to the selected topics as they appear and writes every message to a bag."""

    def __init__(self, writer: BagWriter, topics: Sequence[str] = (), record_all: bool = False,
                 poll_period: float = 0.1, depth: int = DEFAULT_DEPTH) -> None:
        super().__init__("recorder")
        self.writer = writer
        self.record_all = record_all
        self.depth = depth
        self.wanted = {self.resolve_topic_name(t) for t in topics}
        self.subscriptions_by_topic: dict[str, object] = {}
        self._skipped: set[str] = set()
        self._provisional: set[str] = set()
        self._types: dict[str, tuple[str, type]] = {}
        self._poll_timer = self.create_timer(poll_period, self.poll_graph)
        self.poll_graph()

    def poll_graph(self) -> None:
        """Subscribe to every selected topic that is now in the graph."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._skipped or not self._selected(topic):
                continue
            if topic in self.subscriptions_by_topic:
                if topic in self._provisional:
                    self._check_provisional(topic)
                continue
            if len(types) > 1:
                self.get_logger().warning(f"{topic}: several types {types}; recording {types[0]}")
            self._subscribe(topic, types[0], self.get_publishers_info_by_topic(topic))

    def _selected(self, topic: str) -> bool:
        return topic in self.wanted or (self.record_all and topic not in EXCLUDED_TOPICS)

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
        callback = functools.partial(self._on_message, self.writer.connection(topic))
        self.subscriptions_by_topic[topic] = self.create_subscription(msg_cls, topic, callback, qos, raw=True)
        self.get_logger().info(f"recording {topic} [{msgtype}] {qos.reliability.name.lower()} "
                               f"{qos.durability.name.lower()} depth {qos.depth}{note}")

    def _on_message(self, connection, data: bytes, info) -> None:
        self.writer.write_connection(connection, info["received_timestamp"], data)

    def all_found(self) -> bool:
        """True once every explicitly named topic is being recorded."""
        return self.wanted <= set(self.subscriptions_by_topic)


def _offered(publisher: TopicEndpointInfo):
    """A publisher's offered QoS as a rosbags record (bag metadata)."""
    q = publisher.qos_profile
    return qos_record(reliable=q.reliability == ReliabilityPolicy.RELIABLE,
                      transient_local=q.durability == DurabilityPolicy.TRANSIENT_LOCAL, depth=q.depth)


def build_parser() -> argparse.ArgumentParser:
    """Arguments of ``recorder`` (ROS arguments are removed before parsing)."""
    parser = argparse.ArgumentParser(prog="recorder", description=__doc__.splitlines()[0])
    parser.add_argument("topics", nargs="*", metavar="TOPIC",
                        help="topics to record (relative names resolve in the node namespace); "
                             "they may appear later")
    parser.add_argument("--all", "-a", action="store_true", dest="record_all",
                        help="record every topic that appears (except /rosout and /parameter_events unless named)")
    parser.add_argument("-o", "--output", required=True, help="bag folder to create (must not exist)")
    parser.add_argument("--duration", "-d", type=float, default=0.0,
                        help="stop after this many wall-clock seconds (0 = until SIGINT/SIGTERM)")
    parser.add_argument("--depth", type=int, default=DEFAULT_DEPTH, help="subscription history depth")
    parser.add_argument("--poll", type=float, default=0.1, help="graph polling period (s)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``recorder`` / ``ros2 run gpi_ros recorder``; returns the exit code."""
    full = ["recorder", *(sys.argv[1:] if argv is None else argv)]
    parser = build_parser()
    args = parser.parse_args(remove_ros_args(full)[1:])
    if not args.topics and not args.record_all:
        parser.error("name at least one TOPIC or give --all")
    if args.depth < 1 or args.poll <= 0 or args.duration < 0:
        parser.error("--depth must be >= 1, --poll > 0 and --duration >= 0")
    try:
        writer = BagWriter(Path(args.output))
    except BagError as exc:
        print(f"recorder: error: {exc}", file=sys.stderr)
        return 2
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(args=full)
    node = None
    started = time.monotonic()
    try:
        node = RecorderNode(writer, args.topics, args.record_all, args.poll, args.depth)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        done = Future()
        if args.duration > 0:
            node.create_timer(args.duration, lambda: done.set_result(True))
        executor.spin_until_future_complete(done)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        counts = writer.close()
        elapsed = time.monotonic() - started
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    total = sum(counts.values())
    print(f"recorder: wrote {writer.path} ({total} messages in {elapsed:.1f} s)")
    for topic, count in sorted(counts.items()):
        print(f"  {count:>9d}  {topic}")
    print("counts: " + json.dumps(counts, sort_keys=True), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
