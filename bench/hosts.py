"""The stack across emulated hosts: loop, partitions, packet loss, crash, many plants (docs/deployment.md).

Usage: .venv/bin/python bench/hosts.py [--quick] [--only loop,partition,loss,crash,many] [--rate HZ]
                                       [--failsafe-timeout S] [--work DIR]

Needs root (network namespaces) and nft (nftables: `make nftables` installs it). Builds
"hosts" in network namespaces joined by a bridge namespace (gpi_ros.netns: 10.41.0.0/24, no
default route, nothing connected to the machine's interfaces; all removed at the end), runs the
plant on "structure", the learners on "workstation", the recorder on "logger", and prints, for
the same run, the one-host figures (loopback discovery, loopback Fast DDS profile, no namespace)
beside the cross-host ones, so that a rerun on a quiet machine is self-explaining:

1. loop: plant + GPI controller, missed periods and state->command latency at the demo rate
   (1 kHz) and at --rate: one host / one namespace with the network profile / two hosts;
2. partition: the workstation cut off for 0.1 s, 1 s, 10 s (failsafe.timeout --failsafe-timeout, 50 ms), then
   with failsafe.latch; fail-safe time, time until the controller drives again, learner events,
   what the recorder on the logger kept; `gpi-ros analyze` of that bag;
3. loss: 0/1/10/30 % of the workstation's frames dropped: GPI and off-policy gain error vs K*,
   share of periods on the fail-safe, missed periods; and 10 % with Fast DDS's default
   heartbeats (why config/fastdds_network.xml sets 10 ms);
4. crash: the GPI controller process killed (SIGKILL) and restarted with resume:=true;
5. many: N plants on structure with N GPI learners on workstation at 100 Hz, one process per
   host and kind, against N of each on one host.
Every DDS process outside the namespaces uses ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; all use
ROS_DOMAIN_ID (default 41).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # the one-host runs; namespaces get SUBNET
os.environ.setdefault("ROS_DOMAIN_ID", "41")

from gpi_ros import netfaults  # noqa: E402
from gpi_ros.netns import unavailable_reason  # noqa: E402

PARTS = ("loop", "partition", "loss", "crash", "many")
MANY_THRESHOLD = 0.001  # the 0.1 % missed periods


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default=",".join(PARTS), help=f"comma-separated parts of {', '.join(PARTS)}")
    parser.add_argument("--rate", type=float, default=200.0,
                        help="rate (Hz) of the partition, loss and crash runs (default 200; the loop part also "
                             "runs the 1 kHz demo rate)")
    parser.add_argument("--failsafe-timeout", type=float, default=0.05,
                        help="failsafe.timeout (s) of the partition and crash runs (default 0.05; a busy machine "
                             "stalls processes for longer and puts the plant on the fail-safe by itself)")
    parser.add_argument("--quick", action="store_true", help="shorter runs, fewer levels (about 5 min)")
    parser.add_argument("--work", help="directory for logs and bags (default: a new temporary one)")
    args = parser.parse_args()
    parts = [p.strip() for p in args.only.split(",") if p.strip()]
    unknown = set(parts) - set(PARTS)
    if unknown:
        parser.error(f"--only: unknown parts {sorted(unknown)}")
    reason = unavailable_reason(need_nft=True)
    if reason:  # `make bench` runs every bench: say loudly that this one measured nothing
        print(f"bench/hosts.py: SKIPPED, cannot emulate hosts on this machine: {reason}", file=sys.stderr)
        return 0
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="gpi_ros_hosts_"))
    print(f"# Hosts bench ({time.strftime('%Y-%m-%d %H:%M:%S')}, load average "
          f"{' / '.join(f'{x:.1f}' for x in os.getloadavg())}, {os.cpu_count()} CPUs; work dir {work})\n")
    started = time.monotonic()
    for part in parts:
        t0 = time.monotonic()
        globals()[f"_part_{part}"](work / part, args)
        print(f"\n({part}: {time.monotonic() - t0:.0f} s)\n", flush=True)
    print(f"total {time.monotonic() - started:.0f} s")
    return 0


def _part_loop(work: Path, args) -> None:
    duration = 5.0 if args.quick else 10.0
    rates = sorted({1000.0, args.rate}, reverse=True)
    print(f"## 1. Closed loop: plant_sim on structure, gpi_controller on workstation ({duration:g} s per row)\n")
    print("| rate | placement | samples | missed periods | latency p50 / p99 (on-time) | every answer p50 / p99 |")
    print("|---|---|---|---|---|---|")
    labels = {"one_host": "one host (loopback, loopback profile)",
              "one_namespace": "one host (namespace, network profile)", "hosts": "two hosts (veth + bridge)"}
    labels["static_peers"] = "two hosts, ROS_STATIC_PEERS (no multicast route)"
    labels["discovery_server"] = "two hosts, discovery server on the logger (no multicast route)"
    unicast = ("static_peers", "discovery_server")
    for rate in rates:
        rows = ("one_host", "one_namespace", "hosts") + (unicast if rate == args.rate else ())
        for placement in rows:
            discovery = placement if placement in unicast else "subnet"
            f = netfaults.measure_loop(work / f"{placement}_{rate:g}", "hosts" if placement in unicast
                                       else placement, rate, duration, discovery=discovery)
            print(f"| {rate:g} Hz | {labels[placement]} | {f.samples} | {f.missed} ({100 * f.missed_share:.1f} %) | "
                  f"{f.latency_ms[0]:.2f} / {f.latency_ms[1]:.2f} ms | {f.answer_ms[0]:.2f} / {f.answer_ms[1]:.1f} ms |",
                  flush=True)


def _part_partition(work: Path, args) -> None:
    gaps = (0.1, 1.0, 10.0)
    timeout = args.failsafe_timeout
    print(f"## 2. Partitions of the workstation ({args.rate:g} Hz, failsafe.timeout {1e3 * timeout:g} ms; bound: "
          f"timeout + 50 ms to the fail-safe, 1 s to drive again)\n")
    for latch in (False, True):
        result = netfaults.measure_partitions(work / f"latch_{latch}", gaps=gaps if not latch else (1.0,),
                                              rate_hz=args.rate, failsafe_timeout=timeout, latch=latch)
        mode = ("failsafe.latch: true (`gpi-ros switch gpi` from the logger 3 s after the link returns; 'drives "
                "again' counts from the switch)") if latch else "failsafe.latch: false"
        print(f"{mode}:\n")
        print("| link down | fail-safe after (plant clock) | drives again after the link returns | "
              "learner events from the cut to 3 s after |")
        print("|---|---|---|---|")
        for g in result.gaps:
            events = "; ".join(f"t={t:.2f} {kind}: {reason}" for t, kind, reason in g.learner_events) or "none"
            entered = "already on it at the cut (a machine stall)" if g.on_failsafe_at_cut else _ms(g.failsafe_after_s)
            held = "" if g.held_until_switch is None else \
                (" (on the fail-safe until the switch)" if g.held_until_switch else " (DROVE BEFORE THE SWITCH)")
            print(f"| {g.planned_s:g} s | {entered} | {_s(g.drives_again_after_s)}{held} | {events} |")
        print(f"\nrecorder on the logger: {result.samples} states, {result.missing_states} missing; the learner "
              f"got {result.not_received.received} samples and never received {result.not_received.gaps} seq range(s) "
              f"{result.not_received.ranges[:4]} (its own count); learner restarts "
              f"(change detections): {len(result.restarts)} {result.restarts[:3]}; fail-safe samples outside the "
              f"partitions (machine stalls > {1e3 * timeout:g} ms): {result.spurious_failsafe}; missed periods "
              f"{result.missed}\n")
        if not latch:
            done = netfaults.run_command([str(Path(sys.prefix) / "bin" / "gpi-ros"), "analyze", str(result.bag),
                                          "--out", str(work / "analysis")])
            lines = done.stdout.strip().split("\n\n")
            table = lines[-1].splitlines() if len(lines) > 2 else (done.stdout + done.stderr).splitlines()
            long = table[:2] + [row for row in table[2:] if _seconds_column(row) >= 0.5]
            print(f"`gpi-ros analyze {result.bag} --out {work / 'analysis'}` (exit {done.returncode}): its fail-safe "
                  f"and silence table, the {len(long) - 2} rows of 0.5 s or more (of {len(table) - 2}):\n")
            print("```\n" + "\n".join(long) + "\n```\n", flush=True)


def _part_loss(work: Path, args) -> None:
    levels = (0, 10) if args.quick else (0, 1, 10, 30)
    duration = 12.0 if args.quick else 15.0
    print(f"## 3. Packet loss on the workstation's link (each direction; {args.rate:g} Hz, {duration:g} s, "
          "failsafe.timeout 0.25 s)\n")
    print("| learner | loss | frames dropped (from / to ws) | gain error vs K* | updates / restarts | stable | "
          "fail-safe share | missed periods | latency p50 / p99 | every answer p50 / p99 | seq ranges the learner "
          "never got (after its first; its own count) | sample 0 answered after (the clock waits) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    runs = [(learner, level, None) for learner in ("gpi", "offpolicy") for level in levels]
    runs.append(("lqr", 10, "default"))
    for learner, level, variant in runs:
        profile = None
        if variant == "default":
            profile = _default_heartbeat_profile(work)
        r = netfaults.measure_loss(work / f"{learner}_{level}_{variant or 'profile'}", level, learner, args.rate,
                                   duration, profile=profile)
        name = learner if variant is None else f"{learner}, Fast DDS default heartbeats (3 s)"
        err = "-" if r.gain_error is None else f"{100 * r.gain_error:.3f} %"
        print(f"| {name} | {level} % | {r.dropped_packets.get('from_host', 0)} / {r.dropped_packets.get('to_host', 0)} | "
              f"{err} | {r.updates} / {r.restarts} | {'yes' if r.stable else 'NO'} | {100 * r.failsafe_share:.1f} % | "
              f"{r.missed} of {r.samples} | {r.latency_ms[0]:.2f} / {r.latency_ms[1]:.1f} ms | "
              f"{r.answer_ms[0]:.1f} / {r.answer_ms[1]:.0f} ms | "
              f"{'-' if r.not_received is None else f'{r.not_received.gaps} (first received: seq {r.not_received.first_seq})'} | "
              f"{'-' if r.start_answer_s is None else f'{1e3 * r.start_answer_s:.0f} ms'} |",
              flush=True)


def _default_heartbeat_profile(work: Path) -> Path:
    """config/fastdds_network.xml without its writer/reader timing (Fast DDS defaults: 3 s heartbeats)."""
    import re

    from gpi_ros.process import network_fastdds_profile

    text = re.sub(r"<data_writer.*?</data_reader>", "", network_fastdds_profile().read_text(), flags=re.S)
    work.mkdir(parents=True, exist_ok=True)
    path = work / "fastdds_network_default_heartbeats.xml"
    path.write_text(text)
    return path


def _part_crash(work: Path, args) -> None:
    print(f"## 4. Workstation crash: gpi_controller SIGKILLed at 8 s, restarted 1 s later with resume:=true "
          f"({args.rate:g} Hz, failsafe.timeout {1e3 * args.failsafe_timeout:g} ms)\n")
    r = netfaults.measure_crash(work, rate_hz=args.rate, failsafe_timeout=args.failsafe_timeout)
    same = r.resumed_gain is not None and max(abs(a - b) for a, b in zip(r.saved_gain, r.resumed_gain)) < 1e-12
    print("| fail-safe after the kill | restart -> node built | restart -> drives again | resumed gain = saved gain |")
    print("|---|---|---|---|")
    print(f"| {_ms(r.failsafe_after_s)} | {_s(r.node_up_after_s)} | {_s(r.drives_again_after_s)} | "
          f"{'yes' if same else 'NO'} ({[round(float(v), 4) for v in r.saved_gain]}) |", flush=True)


def _part_many(work: Path, args) -> None:
    counts = (1, 2, 4) if args.quick else (1, 2, 4, 8)
    duration = 8.0 if args.quick else 15.0
    print(f"## 5. N plants with N GPI learners at 100 Hz ({duration:g} s; composed: one process for the plants, "
          "one for the learners)\n")
    print("| N | one host: missed | two hosts: missed |")
    print("|---|---|---|")
    passed: dict[str, list[bool]] = {"one_host": [], "hosts": []}
    for n in counts:
        row = []
        for placement in ("one_host", "hosts"):
            r = netfaults.measure_many(work / f"{placement}_{n}", n, placement, 100.0, duration)
            row.append(f"{r.missed} of {r.periods} ({100 * r.missed_share:.2f} %)")
            passed[placement].append(r.missed_share <= MANY_THRESHOLD)
        print(f"| {n} | {row[0]} | {row[1]} |", flush=True)

    def largest(flags: list[bool]) -> str:
        best = "none"
        for n, ok in zip(counts, flags):
            if not ok:
                break
            best = str(n)
        return best

    print(f"\nlargest N with <= {100 * MANY_THRESHOLD:g} % missed (every smaller N passing too): one host "
          f"{largest(passed['one_host'])}, two hosts {largest(passed['hosts'])}")


def _seconds_column(row: str) -> float:
    """The duration column ("1.240 s") of a row of analyze's fail-safe and silence table."""
    import re

    match = re.search(r"\s(\d+\.\d+) s\s", row)
    return float(match.group(1)) if match else 0.0


def _ms(value: float | None) -> str:
    return "never" if value is None else f"{1e3 * value:.1f} ms"


def _s(value: float | None) -> str:
    return "never" if value is None else f"{value:.2f} s"


if __name__ == "__main__":
    raise SystemExit(main())
