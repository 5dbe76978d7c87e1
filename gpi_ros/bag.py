"""rosbag2 folders (metadata.yaml + MCAP) written and read without rosbag2 (pure Python, no rclpy).

The recorder node (:mod:`gpi_ros.nodes.recorder`) hands raw CDR bytes to
:class:`BagWriter`; ``gpi-ros analyze`` (:mod:`gpi_ros.analysis`) reads bags through
:func:`read_bag`. Both ends use ``rosbags``, so a bag of this recorder and one of
``ros2 bag record`` go through the same reader.

Message definitions are the installed ``.msg`` files (ament index:
``share/<pkg>/msg/<Name>.msg``, and recursively every type they use), embedded in
the MCAP schema records in the ``ros2msg`` format of rosbag2 (the root definition,
then one ``MSG: <pkg>/msg/<Name>`` block per dependency). A type not installed comes
from the ``rosbags`` ROS 2 Kilted type store. The RIHS01 type hash is computed from
the same definitions; the recorder compares it with the hash the publishers
announce in the graph.
"""

from __future__ import annotations

import json
import os
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Sequence

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.msg import normalize_msgtype

from gpi_ros.core.errors import GpiRosError

#: rosbag2 metadata format written (rosbags supports 8 and 9; 9 is Jazzy's and Kilted's).
BAG_VERSION = 9
#: ``custom_data`` key of the per-topic message counts (JSON object topic -> count).
COUNTS_KEY = "gpi_ros.recorder.message_counts"
#: ``custom_data`` key of the messages the recorder knows it lost (JSON object topic -> count):
#: gaps in the ``seq`` of a PlantState stream, DDS's lost-message count for the other topics.
LOST_KEY = "gpi_ros.recorder.lost_messages"
#: ``custom_data`` key of the first recorded ``seq`` of every PlantState stream (> 0: the
#: recording began after the plant started).
FIRST_SEQ_KEY = "gpi_ros.recorder.first_seq"
#: Separator of definitions in a rosbag2 ``ros2msg`` schema.
_SEPARATOR = "=" * 80 + "\n"
#: Field types that are not messages.
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string", "wstring"}


class BagError(GpiRosError):
    """A bag cannot be written or read (path exists, unknown type, unreadable file)."""


@dataclass(frozen=True)
class TypeDefinition:
    """Everything a bag stores about one message type.

    Attributes
    ----------
    msgtype
        Full name, e.g. ``gpi_ros_interfaces/msg/PlantState``.
    msgdef
        ``ros2msg`` text: the root ``.msg`` followed by its dependencies.
    rihs01
        RIHS01 type hash of the definition (``RIHS01_<64 hex>``).
    source
        ``"ament"`` (installed .msg files) or ``"typestore"`` (rosbags' Kilted store).
    """

    msgtype: str
    msgdef: str
    rihs01: str
    source: str


class TypeRegistry:
    """Message definitions of the installed interface packages, by type name (cached)."""

    def __init__(self, prefixes: Sequence[str | Path] | None = None, fallback: Stores = Stores.ROS2_KILTED) -> None:
        if prefixes is None:
            prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
        self.prefixes = [Path(p) for p in prefixes]
        self.fallback = get_typestore(fallback)
        self._cache: dict[str, TypeDefinition] = {}

    def definition(self, msgtype: str) -> TypeDefinition:
        """Definition of ``msgtype`` (``pkg/msg/Name`` or ``pkg/Name``); raises :class:`BagError` if unknown."""
        msgtype = normalize_msgtype(msgtype)
        if msgtype not in self._cache:
            self._cache[msgtype] = self._build(msgtype)
        return self._cache[msgtype]

    def msg_file(self, msgtype: str) -> Path | None:
        """Installed ``.msg`` file of ``msgtype`` in the ament prefixes, or None."""
        pkg, _, name = normalize_msgtype(msgtype).split("/")
        for prefix in self.prefixes:
            path = prefix / "share" / pkg / "msg" / f"{name}.msg"
            if path.is_file():
                return path
        return None

    def _build(self, msgtype: str) -> TypeDefinition:
        texts = self._collect(msgtype)
        if texts is not None:
            msgdef = texts[msgtype] + "".join(f"{_SEPARATOR}MSG: {name}\n{text}" for name, text in texts.items()
                                             if name != msgtype)
            store = get_typestore(Stores.EMPTY)
            store.register(get_types_from_msg(msgdef, msgtype))
            return TypeDefinition(msgtype, msgdef, store.hash_rihs01(msgtype), "ament")
        if msgtype not in self.fallback.fielddefs:
            raise BagError(f"message type {msgtype!r}: no {msgtype.split('/')[-1]}.msg installed under "
                           f"{', '.join(map(str, self.prefixes)) or '(AMENT_PREFIX_PATH empty)'} "
                           f"and not in the rosbags ROS 2 Kilted store")
        msgdef, _ = self.fallback.generate_msgdef(msgtype, ros_version=2)
        return TypeDefinition(msgtype, msgdef, self.fallback.hash_rihs01(msgtype), "typestore")

    def _collect(self, msgtype: str) -> dict[str, str] | None:
        """``.msg`` texts of ``msgtype`` and every type it uses (depth first), None if one is missing."""
        texts: dict[str, str] = {}
        pending = [msgtype]
        while pending:
            name = pending.pop()
            if name in texts:
                continue
            path = self.msg_file(name)
            if path is None:
                return None
            text = path.read_text()
            texts[name] = text if text.endswith("\n") else text + "\n"
            pending += [dep for dep in _dependencies(texts[name], name.split("/")[0]) if dep not in texts]
        return texts


def _dependencies(text: str, package: str) -> list[str]:
    """Message types used by the fields of a ``.msg`` text (full names); constants are skipped."""
    deps = []
    for line in text.splitlines():
        words = line.split("#", 1)[0].split()
        if len(words) < 2 or "=" in words[1] or (len(words) > 2 and words[2].startswith("=")):
            continue  # blank, comment or constant (TYPE NAME=VALUE)
        typ = re.split(r"[\[<]", words[0], maxsplit=1)[0]  # drop array and string bounds
        if typ in _PRIMITIVES:
            continue
        if typ == "Header":
            typ = "std_msgs/Header"
        deps.append(normalize_msgtype(typ if "/" in typ else f"{package}/{typ}"))
    return deps


# ------------------------------------------------------------------------------------ QoS
def qos_record(reliable: bool = True, transient_local: bool = False, depth: int = 1000) -> Qos:
    """A rosbags QoS record (for ``offered_qos_profiles`` in the bag metadata)."""
    zero = QosTime(0, 0)
    return Qos(history=QosHistory.KEEP_LAST, depth=depth,
               reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=zero, avoid_ros_namespace_conventions=False)


def plant_state_seq(cdr: bytes | memoryview) -> int:
    """``seq`` of a serialized ``gpi_ros_interfaces/msg/PlantState`` (XCDR1, as rmw_fastrtps writes it).

    Layout after the 4-byte encapsulation header: ``header.stamp`` (int32 sec, uint32 nanosec),
    ``header.frame_id`` (uint32 length incl. the NUL, then the bytes), then ``seq`` (uint64,
    aligned to 8 bytes from the start of the data). Reading one field is much cheaper than
    deserializing the message, so the recorder can check every sample of a 1 kHz stream.
    """
    little = cdr[1] & 1  # encapsulation kind: 0x0000 CDR_BE, 0x0001 CDR_LE
    order = "<" if little else ">"
    (length,) = struct.unpack_from(order + "I", cdr, 4 + 8)
    offset = 12 + length
    offset += -offset % 8
    return struct.unpack_from(order + "Q", cdr, 4 + offset)[0]


# --------------------------------------------------------------------------------- writer
class BagWriter:
    """A rosbag2 folder being written: metadata.yaml + one MCAP file with the schemas embedded.

    Raw CDR messages are written unchanged with their log time (ns). :meth:`close`
    stores the per-topic counts in ``custom_data`` (key :data:`COUNTS_KEY`) besides
    rosbag2's own ``topics_with_message_count``. Use as a context manager or call
    :meth:`close` in a ``finally``; a bag that was never closed has no metadata.yaml.
    """

    def __init__(self, path: str | Path, registry: TypeRegistry | None = None) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} exists already: a bag is never overwritten")
        self.registry = registry or TypeRegistry()
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, Connection] = {}
        self._counts: dict[str, int] = {}
        self.lost: dict[str, int] = {}
        self.first_seq: dict[str, int] = {}
        self.closed = False

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> TypeDefinition:
        """Register ``topic`` of type ``msgtype`` (once per topic); returns the type's definition."""
        if topic in self._connections:
            raise BagError(f"topic {topic!r} is already in the bag")
        definition = self.registry.definition(msgtype)
        self._connections[topic] = self._writer.add_connection(
            topic, definition.msgtype, msgdef=definition.msgdef, rihs01=definition.rihs01,
            offered_qos_profiles=list(offered_qos))
        self._counts[topic] = 0
        return definition

    def connection(self, topic: str) -> Connection:
        """The bag connection of a registered topic (pass it to :meth:`write_connection`)."""
        return self._connections[topic]

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Append one raw CDR message of a registered topic."""
        self._writer.write(self._connections[topic], log_time_ns, data)
        self._counts[topic] += 1

    def write_connection(self, connection: Connection, log_time_ns: int, data: bytes | memoryview) -> None:
        """:meth:`write` without the topic lookup (the recorder's per-message path)."""
        self._writer.write(connection, log_time_ns, data)
        self._counts[connection.topic] += 1

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return dict(self._counts)

    def set_custom_data(self, key: str, value: str) -> None:
        """Extra ``custom_data`` entry of the metadata (string values, as rosbag2 stores them)."""
        self._writer.set_custom_data(key, value)

    def close(self) -> dict[str, int]:
        """Finish the MCAP file, write metadata.yaml; returns the per-topic counts. Idempotent."""
        if not self.closed:
            self.closed = True
            self._writer.set_custom_data(COUNTS_KEY, json.dumps(self._counts, sort_keys=True))
            self._writer.set_custom_data(LOST_KEY, json.dumps(self.lost, sort_keys=True))
            self._writer.set_custom_data(FIRST_SEQ_KEY, json.dumps(self.first_seq, sort_keys=True))
            self._writer.close()
        return self.counts

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------------- reader
@dataclass
class BagInfo:
    """What a bag's metadata says, besides its messages."""

    path: Path
    topics: dict[str, str]                       #: topic -> message type
    counts: dict[str, int]                       #: topic -> message count (rosbag2 metadata)
    custom_data: dict[str, str] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0

    @property
    def recorder_counts(self) -> dict[str, int] | None:
        """Per-topic counts the recorder stored (None for a bag of another recorder)."""
        return self._custom_counts(COUNTS_KEY)

    @property
    def recorder_lost(self) -> dict[str, int] | None:
        """Per-topic messages the recorder knows it lost (None for a bag of another recorder)."""
        return self._custom_counts(LOST_KEY)

    def _custom_counts(self, key: str) -> dict[str, int] | None:
        text = self.custom_data.get(key)
        return None if text is None else {str(k): int(v) for k, v in json.loads(text).items()}


@dataclass(frozen=True)
class BagMessage:
    """One message read back: topic, type, log time (ns) and the deserialized object."""

    topic: str
    msgtype: str
    log_time_ns: int
    msg: object


def bag_info(path: str | Path) -> BagInfo:
    """Topics, counts and custom data of a rosbag2 folder (via rosbags' reader)."""
    path = Path(path)
    with _open(path) as reader:
        topics = {name: info.msgtype for name, info in reader.topics.items()}
        counts = {name: info.msgcount for name, info in reader.topics.items()}
        custom: dict = {}
        for sub in reader.readers:  # rosbag2 folder readers carry metadata.yaml's custom_data
            metadata = getattr(getattr(sub, "storage", None), "metadata", None)
            custom.update(getattr(metadata, "custom", None) or {})
        start, end = (reader.start_time, reader.end_time) if reader.message_count else (0, 0)
    return BagInfo(path, topics, counts, {str(k): str(v) for k, v in custom.items()}, start, end)


def read_bag(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Messages of a bag in log-time order, deserialized with the bag's embedded definitions."""
    path = Path(path)
    wanted = None if topics is None else set(topics)
    with _open(path) as reader:
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if not connections:
            return
        for conn, timestamp, raw in reader.messages(connections=connections):
            yield BagMessage(conn.topic, conn.msgtype, timestamp, reader.deserialize(raw, conn.msgtype))


def _open(path: Path) -> "_Opened":
    """An opened :class:`AnyReader` (use it as a context manager to close it)."""
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if path.is_dir() and not (path / "metadata.yaml").exists():  # a run directory, or a bag never finalized
        inside = sorted(str(p.parent) for p in path.glob("*/metadata.yaml"))
        hint = f"; the bag in it: {', '.join(inside)}" if inside else (
            " (a recording that was never finalized has none: its recorder did not end cleanly)")
        raise BagError(f"{path}: not a rosbag2 folder, it has no metadata.yaml{hint}")
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for unreadable bags
        raise BagError(f"{path}: cannot open as a rosbag2 bag: {exc}") from exc
    return _Opened(reader)


class _Opened:
    """Context manager closing an already opened reader."""

    def __init__(self, reader: AnyReader) -> None:
        self.reader = reader

    def __enter__(self) -> AnyReader:
        return self.reader

    def __exit__(self, *exc) -> None:
        self.reader.close()
