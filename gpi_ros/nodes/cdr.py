"""A fixed-layout CDR codec for the per-period messages (PlantState, ForceCommand).

The plant and the controllers exchange one PlantState and one ForceCommand per control
period. rclpy converts each one between its generated Python class and C (``publish`` of a
message object, and the subscription's conversion back), which measured 11 µs to serialize and
24 µs to deserialize a PlantState on this machine under load (docs/benchmarks.md). This module
writes and reads the same bytes directly (``Publisher.publish(bytes)``, ``raw=True``
subscriptions) with :mod:`struct`: one ``pack`` per message and one ``unpack_from`` per message,
the layout of each distinct set of string and sequence lengths compiled once.

Encoding: the serialized form rmw_fastrtps uses (classic CDR, little endian, encapsulation
``00 01 00 00``): every primitive aligned to its size from the end of the 4-byte encapsulation
header, strings as ``uint32`` length (including the terminating NUL) + bytes + NUL, sequences as
``uint32`` count + elements. ``test/test_cdr.py`` checks every byte against
``rclpy.serialization.serialize_message`` and the decoding against ``deserialize_message``.

No rclpy here (it is plain bytes), so the codec is testable without a ROS context.
"""

from __future__ import annotations

import math
import struct
from typing import Sequence

import numpy as np

#: Encapsulation header of little-endian classic CDR (what rmw_fastrtps writes).
CDR_LE = b"\x00\x01\x00\x00"
_SIZES = {"b": 1, "B": 1, "?": 1, "h": 2, "H": 2, "i": 4, "I": 4, "q": 8, "Q": 8, "d": 8}
STRING = "s"     # field kind: string
DOUBLES = "D"    # field kind: float64[] (unbounded sequence)


class CdrError(ValueError):
    """Bytes that are not a message of the expected layout (too short, wrong lengths, wrong header)."""


class Layout:
    """The CDR layout of one message type: fields in order, each a ``struct`` code, ``s`` or ``D``.

    Parameters
    ----------
    name
        Message type, for error messages (e.g. ``gpi_ros_interfaces/msg/PlantState``).
    fields
        ``(name, kind)`` in declaration order (nested messages flattened), ``kind`` one of the
        :mod:`struct` codes ``b B ? h H i I q Q d``, :data:`STRING` or :data:`DOUBLES`.
    """

    def __init__(self, name: str, fields: Sequence[tuple[str, str]]) -> None:
        for field, kind in fields:
            if kind not in _SIZES and kind not in (STRING, DOUBLES):
                raise ValueError(f"{name}.{field}: unknown field kind {kind!r}")
        self.name = name
        self.fields = tuple(fields)
        self.variable = tuple(i for i, (_, kind) in enumerate(self.fields) if kind in (STRING, DOUBLES))
        self._structs: dict[tuple[int, ...], struct.Struct] = {}
        # byte count -> (lengths, their unpacked count fields, struct, indices of those fields)
        self._by_size: dict[int, tuple[tuple[int, ...], tuple[int, ...], struct.Struct, tuple[int, ...]]] = {}

    def compiled(self, lengths: tuple[int, ...]) -> struct.Struct:
        """The :class:`struct.Struct` of the message whose strings (without NUL) and sequences
        have ``lengths`` (one per variable field, in order); built once per distinct tuple."""
        found = self._structs.get(lengths)
        if found is not None:
            return found
        fmt, pos = ["<"], 0
        it = iter(lengths)

        def align(size: int) -> None:
            nonlocal pos
            pad = (-pos) % size
            if pad:
                fmt.append(f"{pad}x")
                pos += pad

        for _, kind in self.fields:
            if kind == STRING:
                length = next(it)
                align(4)
                fmt.append(f"I{length + 1}s")
                pos += 4 + length + 1
            elif kind == DOUBLES:
                count = next(it)
                align(4)
                fmt.append("I")
                pos += 4
                if count:
                    align(8)
                    fmt.append(f"{count}d")
                    pos += 8 * count
            else:
                align(_SIZES[kind])
                fmt.append(kind)
                pos += _SIZES[kind]
        compiled = struct.Struct("".join(fmt))
        if len(self._structs) < 256:  # a handful of distinct lengths per run; bounded anyway
            self._structs[lengths] = compiled
        return compiled

    def encode(self, values: Sequence) -> bytes:
        """Serialize ``values`` (one per field: ``str`` for strings, a sequence of floats for
        ``D``) to CDR bytes with the encapsulation header."""
        flat: list = []
        lengths: list[int] = []
        for (field, kind), value in zip(self.fields, values):
            if kind == STRING:
                data = value.encode()
                lengths.append(len(data))
                flat += (len(data) + 1, data + b"\x00")
            elif kind == DOUBLES:
                lengths.append(len(value))
                flat.append(len(value))
                flat += value
            else:
                flat.append(value)
        return CDR_LE + self.compiled(tuple(lengths)).pack(*flat)

    def lengths_of(self, data: bytes) -> tuple[int, ...]:
        """Read the string and sequence lengths of serialized ``data`` (walks the fixed parts)."""
        pos, lengths = 0, []
        size = len(data) - 4
        try:
            for _, kind in self.fields:
                if kind == STRING or kind == DOUBLES:
                    pos += (-pos) % 4
                    (count,) = struct.unpack_from("<I", data, 4 + pos)
                    pos += 4
                    if kind == STRING:
                        if count < 1:
                            raise CdrError(f"{self.name}: string length 0 (a CDR string has its NUL)")
                        lengths.append(count - 1)
                        pos += count
                    else:
                        lengths.append(count)
                        if count:
                            pos += (-pos) % 8 + 8 * count
                else:
                    pos += (-pos) % _SIZES[kind] + _SIZES[kind]
                if pos > size:
                    raise CdrError(f"{self.name}: {len(data)} bytes end inside the message")
        except struct.error as exc:
            raise CdrError(f"{self.name}: {len(data)} bytes end inside the message ({exc})") from None
        return tuple(lengths)

    def _unpack(self, data: bytes) -> tuple[tuple, tuple[int, ...]]:
        """``struct`` values and the variable lengths of ``data``.

        Fast path: the layout last seen for this byte count, checked afterwards: the unpacked
        length fields must be the assumed ones (the first one sits at a fixed offset and each
        decides where the next is read, so equal lengths mean the walk would have read the same).
        """
        guess = self._by_size.get(len(data))
        if guess is not None:
            lengths, counts, compiled, where = guess
            flat = compiled.unpack_from(data, 4)
            if all(flat[i] == n for i, n in zip(where, counts)):
                return flat, lengths
        lengths = self.lengths_of(data)
        compiled = self.compiled(lengths)
        where, i, it = [], 0, iter(lengths)
        for _, kind in self.fields:  # index of each count field in the unpacked tuple
            if kind == STRING:
                where.append(i)
                i += 2            # count (including the NUL), bytes
                next(it)
            elif kind == DOUBLES:
                where.append(i)
                i += 1 + next(it)  # count, elements
            else:
                i += 1
        counts = tuple(n + 1 if self.fields[self.variable[k]][1] == STRING else n for k, n in enumerate(lengths))
        if len(self._by_size) < 64:
            self._by_size[len(data)] = (lengths, counts, compiled, tuple(where))
        return compiled.unpack_from(data, 4), lengths

    def decode(self, data: bytes) -> list:
        """Values of every field of serialized ``data`` (strings as ``str``, sequences as tuples).

        Raises :class:`CdrError` for a wrong header or bytes that do not hold the message.
        """
        if data[:2] != CDR_LE[:2]:
            raise CdrError(f"{self.name}: expected little-endian CDR (00 01), got {bytes(data[:2]).hex()}")
        flat, lengths = self._unpack(data)
        values, i, it = [], 0, iter(lengths)
        for _, kind in self.fields:
            if kind == STRING:
                next(it)
                values.append(flat[i + 1][:-1].decode())
                i += 2
            elif kind == DOUBLES:
                count = next(it)
                values.append(flat[i + 1:i + 1 + count])
                i += 1 + count
            else:
                values.append(flat[i])
                i += 1
        return values


#: gpi_ros_interfaces/msg/PlantState, fields flattened in declaration order (msg_defs/msg/PlantState.msg).
PLANT_STATE = Layout("gpi_ros_interfaces/msg/PlantState", (
    ("header.stamp.sec", "i"), ("header.stamp.nanosec", "I"), ("header.frame_id", STRING),
    ("seq", "Q"), ("x", DOUBLES), ("u_applied", DOUBLES), ("controller", STRING), ("step_cost", "d"),
    ("revision", "I"), ("flags", "B"), ("publish_stamp.sec", "i"), ("publish_stamp.nanosec", "I"),
    ("command_latency", "d"), ("command_on_time", "?"), ("missed_periods", "Q")))

#: gpi_ros_interfaces/msg/ForceCommand (msg_defs/msg/ForceCommand.msg).
FORCE_COMMAND = Layout("gpi_ros_interfaces/msg/ForceCommand", (
    ("header.stamp.sec", "i"), ("header.stamp.nanosec", "I"), ("header.frame_id", STRING),
    ("state_seq", "Q"), ("u", DOUBLES), ("source", STRING)))


def split_time(seconds: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a ``builtin_interfaces/Time`` from seconds (as :func:`to_time` does)."""
    ns = int(round(seconds * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


class StateView:
    """The fields of a decoded PlantState that the controllers and analysis use.

    Attributes mirror the message (``seq``, ``controller``, ``flags``, ...); ``t`` is
    ``header.stamp`` in seconds, ``x`` and ``u_applied`` are float arrays.
    """

    __slots__ = ("t", "stamp", "frame_id", "seq", "x", "u_applied", "controller", "step_cost", "revision",
                 "flags", "command_latency", "command_on_time", "missed_periods")

    def __init__(self, data: bytes) -> None:
        (sec, nanosec, self.frame_id, self.seq, x, u, self.controller, self.step_cost, self.revision, self.flags,
         _, _, self.command_latency, self.command_on_time, self.missed_periods) = PLANT_STATE.decode(data)
        self.stamp = (sec, nanosec)
        self.t = sec + 1e-9 * nanosec
        self.x = np.array(x, float)
        self.u_applied = np.array(u, float)


def read_state(data: bytes, logger) -> StateView | None:
    """The state in ``data``, or None after a throttled warning on ``logger`` (an rclpy logger)
    when the bytes are not a PlantState: a bad message is ignored, the node keeps running."""
    try:
        return StateView(data)
    except (CdrError, UnicodeDecodeError) as exc:
        logger.warning(f"ignored a state that is not a PlantState: {exc}", throttle_duration_sec=1.0)
        return None


def encode_state(stamp: tuple[int, int], frame_id: str, seq: int, x: Sequence[float], u_applied: Sequence[float],
                 controller: str, step_cost: float, revision: int, flags: int, publish_stamp: tuple[int, int],
                 command_latency: float, command_on_time: bool, missed_periods: int) -> bytes:
    """Serialized PlantState (the bytes ``serialize_message`` gives for the same field values)."""
    return PLANT_STATE.encode((stamp[0], stamp[1], frame_id, seq, x, u_applied, controller, step_cost, revision, flags,
                               publish_stamp[0], publish_stamp[1], command_latency, bool(command_on_time),
                               missed_periods))


def encode_command(stamp: tuple[int, int], state_seq: int, u: Sequence[float], source: str,
                   frame_id: str = "") -> bytes:
    """Serialized ForceCommand answering the state ``state_seq`` (stamped with its ``stamp``)."""
    return FORCE_COMMAND.encode((stamp[0], stamp[1], frame_id, state_seq, u, source))


def decode_command(data: bytes) -> tuple[str, int, tuple[float, ...]]:
    """``(source, state_seq, u)`` of a serialized ForceCommand."""
    _, _, _, state_seq, u, source = FORCE_COMMAND.decode(data)
    return source, state_seq, u


def finite(values: Sequence[float]) -> bool:
    """True when every value is finite (cheaper than numpy for the 1-8 values of a message)."""
    return all(math.isfinite(v) for v in values)
