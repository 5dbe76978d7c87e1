"""The machine's C timing floor, measured at bench time: what a C loop gets from this machine now.

``bench/cfloor.c`` is compiled with ``gcc -O2`` into a temporary directory on first use (one
compilation per process). Two measurements, each a process of its own:

- ``busy``: a loop busy-polling ``CLOCK_MONOTONIC``; every gap between consecutive reads over
  0.25 ms is a moment the machine took the CPU away. Reported: gaps over 0.5 / 1 / 2 / 10 ms,
  the longest, the share of the time lost in gaps over 0.5 ms, and the share of the control
  periods a gap longer than half a period overlaps (``periods_hit_pct``: what a loop that needs
  half its period would lose at best).
- ``sleep``: a loop sleeping with ``clock_nanosleep(TIMER_ABSTIME)`` to each tick of the rate;
  the wake-up lateness p50 / p99 / max and the share of ticks woken more than 0.5 ms, 1 ms and
  one period late (``late_over_period_pct``: what a loop that sleeps to its deadline loses).

Run alone: ``.venv/bin/python bench/cfloor.py [--rate HZ] [--seconds S]`` prints both as JSON.
"""

from __future__ import annotations

import argparse
import functools
import json
import shutil
import subprocess
import tempfile
from pathlib import Path

SOURCE = Path(__file__).resolve().parent / "cfloor.c"


class FloorError(RuntimeError):
    """The C helper could not be compiled or run (no gcc, or it failed)."""


@functools.lru_cache(maxsize=1)
def binary() -> Path:
    """Compile ``cfloor.c`` once per process; the path of the executable."""
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise FloorError("no C compiler (gcc) on PATH: the C floor cannot be measured (apt-get install gcc)")
    out = Path(tempfile.mkdtemp(prefix="gpi_cfloor_")) / "cfloor"
    done = subprocess.run([gcc, "-O2", "-o", str(out), str(SOURCE)], capture_output=True, text=True, timeout=120)
    if done.returncode != 0:
        raise FloorError(f"compiling {SOURCE} failed:\n{done.stderr}")
    return out


def run(mode: str, seconds: float, rate_hz: float) -> dict:
    """One measurement (``busy`` or ``sleep``) of ``seconds`` at the period ``1 / rate_hz``."""
    done = subprocess.run([str(binary()), mode, f"{seconds:g}", f"{1.0 / rate_hz:.9f}"], capture_output=True,
                          text=True, timeout=seconds + 60)
    if done.returncode != 0:
        raise FloorError(f"cfloor {mode} failed ({done.returncode}): {done.stderr}")
    return json.loads(done.stdout)


def measure(rate_hz: float, seconds: float = 2.0) -> dict:
    """Both floors at ``rate_hz``, one after the other: ``{"busy": {...}, "sleep": {...}}``."""
    return {"rate_hz": rate_hz, "busy": run("busy", seconds, rate_hz), "sleep": run("sleep", seconds, rate_hz)}


def text(floor: dict) -> str:
    """``busy x.xx % / sleep y.yy %``: periods hit by a busy-poll gap > half a period, ticks woken a
    period late."""
    return f"{floor['busy']['periods_hit_pct']:.2f} / {floor['sleep']['late_over_period_pct']:.2f}"


def main() -> int:
    """Print both floors as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=1000.0, help="control rate of the grid (Hz)")
    parser.add_argument("--seconds", type=float, default=10.0, help="length of each measurement (s)")
    args = parser.parse_args()
    print(json.dumps(measure(args.rate, args.seconds), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
