"""The launcher leaves no Fast DDS shared-memory segments behind."""

from __future__ import annotations

from pathlib import Path

from gpi_ros.core.scenario import load_scenario, parse_scenario
from gpi_ros.launcher import launch
from gpi_ros.stack import build_stack

ROOT = Path(__file__).resolve().parents[1]


def shm_entries() -> set[str]:
    return {p.name for p in Path("/dev/shm").glob("fastdds_*")}


def mapped_by_live_processes() -> set[str]:
    """Segments some running process still maps (other runs on the machine may own some)."""
    names: set[str] = set()
    for maps in Path("/proc").glob("[0-9]*/maps"):
        try:
            text = maps.read_text()
        except OSError:
            continue
        names.update(line.rsplit("/", 1)[-1] for line in text.splitlines() if "/dev/shm/fastdds_" in line)
    return names


def test_launch_cleans_up_shared_memory(tmp_path):
    source = load_scenario(ROOT / "config" / "paper.yaml").source
    short = parse_scenario({**source, "duration": 3.0, "events": []})
    before = shm_entries()
    launch(build_stack(short, clock_mode="lockstep", controllers=["gpi", "lqr"], extra_subscribers=1),
           tmp_path / "run", record=True, progress=False)
    left = {name for name in shm_entries() - before if not name.endswith("_el")} - mapped_by_live_processes()
    assert not left, f"segments left in /dev/shm: {sorted(left)}"
