"""Faults injected into real processes, measured: the table of docs/reliability.md.

Usage: .venv/bin/python bench/faults.py [--trials N]

1. crash (SIGKILL) of the selected controller of a 1 kHz realtime plant with a 20 ms fail-safe
   timeout: time until the plant publishes a sample driven by its damping law (N trials);
2. SIGINT and SIGTERM to every node: time until the process has exited, and its exit code;
and first, the replies of a running plant and GPI controller to bad requests, parameters and messages.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))

from gpi_ros.faults import exercise_bad_inputs, measure_failsafe_takeover, measure_shutdown  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20, help="controller crashes (default 20)")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="gpi_ros_faults_"))
    print("| bad input | reply / behaviour |")
    print("|---|---|")
    for given, reply in exercise_bad_inputs(work / "bad"):
        print(f"| {given} | {reply} |")
    print()
    profile = os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE")
    print(f"Fast DDS profile of the node processes: "
          f"{'none (FASTDDS_DEFAULT_PROFILES_FILE empty)' if profile == '' else profile or 'config/fastdds_profile.xml'}")
    print()
    trials = measure_failsafe_takeover(args.trials, work / "takeover", failsafe_timeout=0.02)
    delays = [1e3 * t.delay_s for t in trials]
    print("| fault injected | what happened | how fast |")
    print("|---|---|---|")
    print(f"| active controller killed (SIGKILL), {len(delays)} trials, fail-safe timeout 20 ms, 1 kHz | "
          f"plant applies its damping law (PlantState.controller = '{trials[0].failsafe_source}', FLAG_FAILSAFE), "
          f"the next controller selected drives again | median {statistics.median(delays):.1f} ms, "
          f"p90 {sorted(delays)[int(0.9 * len(delays))]:.1f} ms, max {max(delays):.1f} ms after the kill; "
          f"{sum(d > 50.0 for d in delays)} of {len(delays)} over 50 ms |")
    for executable in ("plant_sim", "gpi_controller", "lqr_controller", "recorder"):
        for sig in (signal.SIGINT, signal.SIGTERM):
            extra = ["--all", "-o", str(work / f"bag_{sig}")] if executable == "recorder" else []
            seconds, code = measure_shutdown(executable, sig, work / "shutdown", extra)
            note = "; bag finalized (metadata.yaml written)" if executable == "recorder" and \
                (work / f"bag_{sig}" / "metadata.yaml").exists() else ""
            print(f"| {signal.Signals(sig).name} to {executable} | exit code {code}{note} | {seconds:.2f} s |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
