"""Recording round trip without DDS: the recorder's writer -> the analysis reader (and mcap's).

Messages are serialized by rclpy exactly as a ``raw=True`` subscription hands them to
the recorder, written through :class:`gpi_ros.bag.BagWriter` (the recorder's writer),
and read back through :func:`gpi_ros.bag.read_bag` (the reader ``gpi-ros analyze``
uses) and through ``mcap_ros2``; topic, type, every field, log times and counts
must come back unchanged.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from rclpy.serialization import deserialize_message, serialize_message

from gpi_ros.bag import COUNTS_KEY, BagError, BagWriter, TypeRegistry, bag_info, qos_record, read_bag
from gpi_ros_interfaces.msg import ForceCommand, GpiStatus, PlantParams, PlantState

T0_NS = 1_700_000_000_000_000_000  # an arbitrary wall-clock log time
STATE, COMMAND, STATUS, PARAMS = "/gpi/state", "/gpi/command", "/gpi/gpi_status", "/gpi/plant_params"
TYPES = {STATE: "gpi_ros_interfaces/msg/PlantState", COMMAND: "gpi_ros_interfaces/msg/ForceCommand",
         STATUS: "gpi_ros_interfaces/msg/GpiStatus", PARAMS: "gpi_ros_interfaces/msg/PlantParams"}
N_STATES = 50


def _stamp(msg_time, ns: int) -> None:
    msg_time.sec, msg_time.nanosec = ns // 1_000_000_000, ns % 1_000_000_000


def make_state(k: int) -> PlantState:
    msg = PlantState()
    _stamp(msg.header.stamp, k * 1_000_000)
    msg.header.frame_id = "/gpi"
    msg.seq = k
    msg.x = [0.1 * math.cos(k), -0.2 * k, 1e-300 * k, -0.0]
    msg.u_applied = [0.5 - k]
    msg.controller = "gpi" if k else ""
    msg.step_cost = 1e-3 * k * k
    msg.revision = k // 25
    msg.flags = PlantState.FLAG_STATE_RESET if k == 25 else 0
    _stamp(msg.publish_stamp, T0_NS + k * 1_000_000 + 17)
    msg.command_latency = math.nan if k == 0 else 2.5e-4 * k
    msg.command_on_time = k % 7 != 3
    msg.missed_periods = k // 7
    return msg


def make_command(k: int) -> ForceCommand:
    msg = ForceCommand()
    _stamp(msg.header.stamp, k * 1_000_000)
    msg.state_seq = k
    msg.u = [-(k ** 0.5)]
    msg.source = "gpi"
    return msg


def make_status(k: int, event: str) -> GpiStatus:
    msg = GpiStatus()
    _stamp(msg.header.stamp, k * 1_000_000)
    msg.source = "gpi"
    msg.iteration = k
    msg.event = event
    msg.reason = f"test reason ü {k}"
    msg.residual = 1.5 * k
    msg.residual_normalized = math.nan
    msg.cond_phi = 1e8
    msg.weights = [float(i) for i in range(10)]
    msg.gain = [0.0, 0.0, 0.0, 4.0 + k]
    msg.gain_rows, msg.gain_cols = 1, 4
    return msg


def make_params(revision: int) -> PlantParams:
    msg = PlantParams()
    _stamp(msg.header.stamp, revision * 25_000_000)
    msg.header.frame_id = "/gpi"
    msg.revision = revision
    msg.names = ["m1", "m2", "k1", "k2", "k3"]
    msg.values = [1.0, 1.0, 1.0, 1.0, 30.0 if revision == 0 else 0.3]
    msg.n, msg.m = 4, 1
    msg.a = [float(i) for i in range(16)]
    msg.b = [0.0, 0.0, 0.0, 1.0]
    msg.q = list(np.eye(4).ravel())
    msg.r = [1.0]
    return msg


@functools.lru_cache(maxsize=1)
def serialized() -> tuple[bytes, ...]:
    """The CDR bytes of :func:`written_messages` (serialized once: padding bytes are not always zeroed)."""
    return tuple(bytes(serialize_message(msg)) for _, _, msg in written_messages())


def written_messages() -> list[tuple[str, int, object]]:
    """(topic, log time ns, message) in the order a recorder would receive them."""
    out = [(PARAMS, T0_NS, make_params(0))]
    for k in range(N_STATES):
        t = T0_NS + 1_000_000 * k
        out.append((STATE, t + 100, make_state(k)))
        out.append((COMMAND, t + 400, make_command(k)))
        if k in (0, 20, 26):
            out.append((STATUS, t + 500, make_status(k, "status" if k == 0 else "update")))
        if k == 24:
            out.append((PARAMS, t + 600, make_params(1)))
    return out


def write_bag(path: Path, messages: list[tuple[str, int, object]]) -> dict[str, int]:
    """Write ``messages`` (those of :func:`written_messages`) as the recorder does."""
    with BagWriter(path) as writer:
        for topic, msgtype in TYPES.items():
            writer.add_topic(topic, msgtype, [qos_record(transient_local=topic == PARAMS, depth=1)])
        for (topic, log_ns, _), data in zip(messages, serialized()):
            writer.write(topic, log_ns, data)
    return writer.counts


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("roundtrip") / "bag"
    write_bag(path, written_messages())
    return path


def _expected_counts() -> dict[str, int]:
    counts = {t: 0 for t in TYPES}
    for topic, _, _ in written_messages():
        counts[topic] += 1
    return counts


def assert_same(read, original, where: str) -> None:
    """Every field of ``original`` (a generated rclpy message) equals the one of ``read`` (any reader)."""
    for name in original.get_fields_and_field_types():
        a, b = getattr(read, name), getattr(original, name)
        if hasattr(b, "get_fields_and_field_types"):
            assert_same(a, b, f"{where}.{name}")
        elif isinstance(b, float):
            assert (math.isnan(a) and math.isnan(b)) or a == b, f"{where}.{name}: {a!r} != {b!r}"
        elif isinstance(b, (str, bool, int)):
            assert a == b, f"{where}.{name}: {a!r} != {b!r}"
        else:  # sequences (array.array / numpy / list)
            assert list(a) == list(b), f"{where}.{name}: {list(a)!r} != {list(b)!r}"


def test_layout_and_metadata(bag: Path) -> None:
    """A rosbag2 folder: metadata.yaml (version 9, mcap) + one .mcap; counts also in custom_data."""
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["bag.mcap"] and (bag / "bag.mcap").is_file()
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts == _expected_counts()
    assert json.loads(meta["custom_data"][COUNTS_KEY]) == _expected_counts()
    assert meta["message_count"] == len(written_messages())
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]["durability"]
           for t in meta["topics_with_message_count"]}
    assert qos[PARAMS] == "transient_local" and qos[STATE] == "volatile"


def test_analysis_reader_returns_what_was_written(bag: Path) -> None:
    info = bag_info(bag)
    assert info.topics == TYPES
    assert info.counts == _expected_counts() == info.recorder_counts
    expected = written_messages()
    got = list(read_bag(bag))
    assert len(got) == len(expected)
    # log-time order is the write order here (strictly increasing times)
    for item, (topic, log_ns, msg) in zip(got, expected):
        assert (item.topic, item.msgtype, item.log_time_ns) == (topic, TYPES[topic], log_ns)
        assert_same(item.msg, msg, topic)
    states = list(read_bag(bag, [STATE]))
    assert [m.msg.seq for m in states] == list(range(N_STATES))


def test_mcap_reader_returns_what_was_written(bag: Path) -> None:
    """The same file through mcap + mcap_ros2 (schemas embedded, ros2msg) and rclpy's deserializer."""
    expected = written_messages()
    got = list(read_ros2_messages(str(bag / "bag.mcap")))
    assert len(got) == len(expected)
    for item, (topic, log_ns, msg) in zip(got, expected):
        assert item.channel.topic == topic and item.schema.name == TYPES[topic]
        assert item.schema.encoding == "ros2msg" and item.channel.message_encoding == "cdr"
        assert item.log_time_ns == log_ns
        assert_same(item.ros_msg, msg, topic)
    with open(bag / "bag.mcap", "rb") as f:
        reader = make_reader(f)
        stats = reader.get_summary().statistics
        assert stats.message_count == len(expected)
        records = reader.iter_messages(log_time_order=True)
        for (schema, channel, message), (topic, _, msg), data in zip(records, expected, serialized()):
            # the CDR bytes are stored unchanged: rclpy reads them back into the original message
            assert channel.topic == topic and schema.name == TYPES[topic]
            assert message.data == data
            assert_same(deserialize_message(message.data, type(msg)), msg, topic)


def test_type_hashes_match_the_installed_interfaces() -> None:
    """The RIHS01 hash stored in the bag is the one rosidl generated (share/<pkg>/msg/<Name>.json)."""
    registry = TypeRegistry()
    for msgtype in TYPES.values():
        definition = registry.definition(msgtype)
        path = registry.msg_file(msgtype).with_suffix(".json")
        hashes = {h["type_name"]: h["hash_string"] for h in json.loads(path.read_text())["type_hashes"]}
        assert definition.source == "ament"
        assert definition.rihs01 == hashes[msgtype]
        assert definition.msgdef.startswith(registry.msg_file(msgtype).read_text().rstrip("\n"))
        assert "MSG: std_msgs/msg/Header" in definition.msgdef


def test_writer_refuses_existing_bag_and_duplicate_topics(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    writer = BagWriter(path)
    writer.add_topic(STATE, TYPES[STATE])
    with pytest.raises(BagError, match="already in the bag"):
        writer.add_topic(STATE, TYPES[STATE])
    with pytest.raises(BagError, match="no Nothing.msg installed"):
        writer.add_topic("/x", "gpi_ros_interfaces/msg/Nothing")
    assert writer.close() == {STATE: 0}
    assert writer.close() == {STATE: 0}  # idempotent
    with pytest.raises(BagError, match="exists already"):
        BagWriter(path)
    assert bag_info(path).counts == {STATE: 0}


def test_bag_of_another_mcap_writer_reads_through_the_same_reader(tmp_path: Path) -> None:
    """An MCAP written by mcap_ros2's writer (as rosbag2's mcap plugin writes: ros2msg schemas, cdr)."""
    from mcap_ros2.writer import Writer as Ros2McapWriter

    path = tmp_path / "other.mcap"
    definition = TypeRegistry().definition(TYPES[COMMAND])
    with open(path, "wb") as f:
        writer = Ros2McapWriter(f)
        schema = writer.register_msgdef(TYPES[COMMAND], definition.msgdef)
        for k in range(20):
            writer.write_message(COMMAND, schema, {"header": {"stamp": {"sec": 0, "nanosec": k}, "frame_id": ""},
                                                   "state_seq": k, "u": [float(k)], "source": "lqr"},
                                 log_time=T0_NS + k, publish_time=T0_NS + k)
        writer.finish()
    assert bag_info(path).counts == {COMMAND: 20}
    got = list(read_bag(path))
    assert [(m.topic, m.msgtype, m.log_time_ns) for m in got] == [(COMMAND, TYPES[COMMAND], T0_NS + k)
                                                                   for k in range(20)]
    assert [m.msg.state_seq for m in got] == list(range(20)) and got[3].msg.u.tolist() == [3.0]
