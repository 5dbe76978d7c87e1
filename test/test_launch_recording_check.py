"""``gpi-ros launch`` / ``gpi-ros demo`` compare the bag with what the plants published.

A recorder that fell behind, stopped early or was killed loses the *newest* states: no later
sample shows the gap, so the recorder cannot count them. The launcher knows how many states each
plant published (its ``stats_file``) and counts them in the bag; a shortfall is a warning with
the numbers. Truth: a bag written by the recorder's writer with a known number of states.
"""

from __future__ import annotations

from pathlib import Path

from gpi_ros.launcher import LaunchResult, _recorded_states
from test_recording_roundtrip import STATE, write_bag, written_messages


def _result(tmp_path: Path, published: int, recorded) -> LaunchResult:
    return LaunchResult(tmp_path, tmp_path / "bag", 1.0, {}, {"/gpi": {"samples": published}}, "lockstep", recorded)


def test_states_are_counted_per_plant_namespace(tmp_path):
    bag = tmp_path / "bag"
    counts = write_bag(bag, written_messages())
    assert counts[STATE] > 0
    assert _recorded_states(bag, ["/gpi", "/lqr"]) == {"/gpi": counts[STATE], "/lqr": 0}
    assert _recorded_states(None, ["/gpi"]) is None
    assert "no such bag" in _recorded_states(tmp_path / "missing", ["/gpi"])


def test_a_short_recording_is_a_warning_with_the_numbers(tmp_path):
    assert _result(tmp_path, 100, {"/gpi": 100}).recording_warnings() == []
    (line,) = _result(tmp_path, 100, {"/gpi": 85}).recording_warnings()
    assert "85 of the 100 states plant /gpi published (15 lost" in line and line.startswith("WARNING")
    (line,) = _result(tmp_path, 100, {}).recording_warnings()
    assert "0 of the 100" in line
    (line,) = _result(tmp_path, 100, "bag: cannot open").recording_warnings()
    assert "could not be read: bag: cannot open" in line
    assert _result(tmp_path, 100, None).recording_warnings() == []
