"""The fixed-layout CDR codec (gpi_ros.nodes.cdr) against rclpy's own serialization.

rmw_fastrtps leaves the alignment padding of a serialized message uninitialized, so the
encoder's bytes are compared with ``serialize_message``'s everywhere except the padding
(whose positions the layout knows), and both ways through ``deserialize_message``.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from gpi_ros.nodes import cdr
from gpi_ros_interfaces.msg import ForceCommand, PlantState


def padding_positions(layout: cdr.Layout, data: bytes) -> set[int]:
    """Byte offsets of ``data`` that are alignment padding (``x`` in the compiled format)."""
    fmt = layout.compiled(layout.lengths_of(data)).format
    positions, pos = set(), 4
    for count, code in _tokens(fmt[1:]):
        size = struct.calcsize("<" + (f"{count}{code}" if count != 1 else code))
        if code == "x":
            positions.update(range(pos, pos + size))
        pos += size
    return positions


def _tokens(fmt: str):
    number = ""
    for ch in fmt:
        if ch.isdigit():
            number += ch
        else:
            yield int(number or 1), ch
            number = ""


def same_except_padding(layout: cdr.Layout, ours: bytes, theirs: bytes) -> bool:
    """Equal bytes outside the padding. With an empty float64[] rmw's serialized message is 4 bytes
    longer than the data it holds (the sequence's 8-byte alignment counted in its size, not
    written in the data); those trailing bytes are not part of the message."""
    pad = padding_positions(layout, theirs)
    trailing = len(theirs) - len(ours)
    return trailing in (0, 4) and all(a == b for i, (a, b) in enumerate(zip(ours, theirs)) if i not in pad)


def plant_state(frame_id: str, n: int, m: int, controller: str, latency: float, on_time: bool) -> PlantState:
    msg = PlantState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345_000_000
    msg.header.frame_id = frame_id
    msg.seq = 12_345
    msg.x = [0.1 * (i + 1) for i in range(n)]
    msg.u_applied = [-0.5 * (i + 1) for i in range(m)]
    msg.controller = controller
    msg.step_cost = 1.25e-4
    msg.revision = 3
    msg.flags = PlantState.FLAG_DAMAGED | PlantState.FLAG_SWITCHED
    msg.publish_stamp.sec, msg.publish_stamp.nanosec = 1_765_000_000, 999_999_999
    msg.command_latency = latency
    msg.command_on_time = on_time
    msg.missed_periods = 2**40 + 7
    return msg


CASES = [("/gpi", 4, 1, "gpi", 2.5e-4, True), ("/plant", 4, 1, "failsafe", math.nan, False),
         ("", 2, 2, "", 0.0, True), ("/a/very/long/namespace", 7, 3, "lqr", 1e-3, False), ("/x", 1, 0, "g", 1.0, True)]


@pytest.mark.parametrize("frame_id, n, m, controller, latency, on_time", CASES)
def test_plant_state_bytes_equal_rclpys(frame_id, n, m, controller, latency, on_time):
    msg = plant_state(frame_id, n, m, controller, latency, on_time)
    theirs = serialize_message(msg)
    ours = cdr.encode_state((12, 345_000_000), frame_id, msg.seq, list(msg.x), list(msg.u_applied), controller,
                            msg.step_cost, msg.revision, msg.flags, (1_765_000_000, 999_999_999), latency, on_time,
                            msg.missed_periods)
    assert same_except_padding(cdr.PLANT_STATE, ours, theirs)
    back = deserialize_message(ours, PlantState)  # rclpy reads ours
    assert back.seq == msg.seq and list(back.x) == list(msg.x) and list(back.u_applied) == list(msg.u_applied)
    assert back.controller == controller and back.header.frame_id == frame_id and back.flags == msg.flags
    assert back.missed_periods == msg.missed_periods and back.publish_stamp.nanosec == 999_999_999
    assert (math.isnan(back.command_latency) and math.isnan(latency)) or back.command_latency == latency


@pytest.mark.parametrize("frame_id, n, m, controller, latency, on_time", CASES)
def test_state_view_reads_rclpys_bytes(frame_id, n, m, controller, latency, on_time):
    msg = plant_state(frame_id, n, m, controller, latency, on_time)
    data = serialize_message(msg)
    for _ in range(2):  # the second time through the cached layout of this byte count
        view = cdr.StateView(data)
        assert view.seq == 12_345 and view.t == pytest.approx(12.345, abs=1e-12) and view.stamp == (12, 345_000_000)
        np.testing.assert_array_equal(view.x, np.asarray(msg.x))
        np.testing.assert_array_equal(view.u_applied, np.asarray(msg.u_applied))
        assert view.controller == controller and view.frame_id == frame_id and view.flags == msg.flags
        assert view.revision == 3 and view.command_on_time is on_time and view.missed_periods == msg.missed_periods


def test_cached_layout_is_checked_when_another_message_has_the_same_size():
    # n = 4, m = 1 and n = 3, m = 2 serialize to the same number of bytes
    a = serialize_message(plant_state("/p", 4, 1, "gpi", 0.0, True))
    b = serialize_message(plant_state("/p", 3, 2, "gpi", 0.0, True))
    assert len(a) == len(b)
    assert cdr.StateView(a).x.shape == (4,)
    view = cdr.StateView(b)  # the size's cached layout does not fit: walked again
    assert view.x.shape == (3,) and view.u_applied.shape == (2,)


@pytest.mark.parametrize("u, source", [([1.5], "gpi"), ([], ""), ([0.1, -2.0, 3e8], "offpolicy_learner")])
def test_force_command_both_ways(u, source):
    msg = ForceCommand()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 7, 1000
    msg.state_seq = 99
    msg.u = u
    msg.source = source
    theirs = serialize_message(msg)
    ours = cdr.encode_command((7, 1000), 99, u, source)
    assert same_except_padding(cdr.FORCE_COMMAND, ours, theirs)
    assert cdr.decode_command(theirs) == (source, 99, tuple(u))
    back = deserialize_message(ours, ForceCommand)
    assert back.state_seq == 99 and list(back.u) == u and back.source == source


def test_truncated_or_foreign_bytes_raise_a_cdr_error():
    data = serialize_message(plant_state("/gpi", 4, 1, "gpi", 0.0, True))
    with pytest.raises(cdr.CdrError, match="end inside"):
        cdr.StateView(data[:60])
    with pytest.raises(cdr.CdrError, match="little-endian"):
        cdr.StateView(b"\x00\x00\x00\x00" + data[4:])  # big-endian encapsulation
    with pytest.raises(cdr.CdrError):
        cdr.decode_command(data[:20])


def test_split_time_matches_the_nodes_conversion():
    assert cdr.split_time(12.345) == (12, 345_000_000)
    assert cdr.split_time(0.0) == (0, 0)
    assert cdr.split_time(59.999) == (59, 999_000_000)
