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

- ``watch`` (:class:`Watch`): the sleeping loop *alongside* a run, under ``SCHED_FIFO`` 99 when
  the process may (root or CAP_SYS_NICE: then nothing of the run can delay it, only the machine
  itself: the hypervisor, interrupts), listing every tick woken more than a threshold late with
  its ``CLOCK_MONOTONIC`` time; :func:`during` counts the run's missed periods that overlap one.

Run alone: ``.venv/bin/python bench/cfloor.py [--rate HZ] [--seconds S]`` prints both as JSON.
"""

from __future__ import annotations

import argparse
import bisect
import functools
import json
import os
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


class Watch:
    """A ``cfloor watch`` process running alongside a run (see the module docstring).

    Parameters
    ----------
    rate_hz
        Tick rate (the run's control rate).
    threshold_s
        A tick woken more than this late is listed (default: half a period).
    seconds
        Upper bound of the watch (it normally ends with :meth:`result`).
    fifo
        ``SCHED_FIFO`` priority asked for (0: normal scheduling); refused without the right, in
        which case :attr:`fifo` is 0 in the result.
    """

    def __init__(self, rate_hz: float, threshold_s: float | None = None, seconds: float = 3600.0,
                 fifo: int = 99) -> None:
        period = 1.0 / rate_hz
        self.threshold_s = 0.5 * period if threshold_s is None else threshold_s
        self.fifo = fifo if fifo and _may_fifo(fifo) else 0
        preexec = (lambda: os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.fifo))) if self.fifo else None
        self._proc = subprocess.Popen([str(binary()), "watch", f"{seconds:g}", f"{period:.9f}",
                                       f"{self.threshold_s:.9f}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True, preexec_fn=preexec, start_new_session=True)

    def result(self) -> dict:
        """Stop the watch (SIGTERM, by PID) and return its report, with ``fifo`` (the priority it ran at)."""
        if self._proc.poll() is None:
            self._proc.terminate()
        out, err = self._proc.communicate(timeout=30)
        if self._proc.returncode != 0:
            raise FloorError(f"cfloor watch failed ({self._proc.returncode}): {err}")
        report = json.loads(out)
        report["fifo"] = self.fifo
        return report


def during(windows: list[list[float]], watch: dict) -> int:
    """How many missed periods a machine stall can explain.

    ``windows`` are the plant's missed periods as ``[previous publish, step]`` (monotonic); a
    stall is a tick the watch woke more than its threshold late, ``[tick, tick + lateness]``. A
    missed period counts when a stall overlaps ``[previous publish - one period, step]``: the
    stall delayed the previous sample's publish (a loop catching up after a stall steps
    back to back, too fast for any answer), its answer, or the step.
    """
    period = watch["period_s"]
    stalls = sorted((t, t + late) for t, late in watch.get("late", []))
    starts = [a for a, _ in stalls]
    count = 0
    for start, end in windows:
        i = bisect.bisect_right(starts, end)  # stalls that began before the step
        if any(b >= start - period for _, b in stalls[max(0, i - 50):i]):
            count += 1
    return count


def _may_fifo(priority: int) -> bool:
    """Whether this process may put a child under SCHED_FIFO at ``priority`` (tried on a short thread-free probe)."""
    try:
        probe = subprocess.run(["chrt", "-f", str(priority), "true"], capture_output=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return probe.returncode == 0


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
