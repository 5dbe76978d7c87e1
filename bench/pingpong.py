"""Raw DDS round trip between two rclpy processes: the floor any closed loop through DDS sits on.

Run from the repository root::

    .venv/bin/python bench/pingpong.py [--rounds N] [--paced-rounds M --gap S]
                                       [--executor events|single] [--reliability reliable|best_effort]
                                       [--depth D] [--json FILE]

starts two processes of this script (``--role pong`` and ``--role ping``) and prints the
round-trip time (RTT) table. The ping process publishes a ``gpi_ros_interfaces/PlantState``
(4 states, like the plant) on ``pingpong/state``; the pong process answers each one with a
``ForceCommand`` carrying its ``seq`` on ``pingpong/command``; the ping process times the
round trip (``time.perf_counter``) and only then sends the next one. Nothing else runs in
either process: no learner, no fixed-rate loop. Both sides spin with ``spin_once`` on the
chosen executor and QoS (the stack's settings), so ``bench/realtime.py`` can divide the
stack's state→command latency by this floor.

Two phases: ``--rounds`` round trips back to back (the raw floor), then ``--paced-rounds``
round trips started every ``--gap`` seconds, both sides idle in between, as in a control
loop at 1/gap Hz (a sleeping process takes longer to wake on a VM).

Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the caller's
``ROS_DOMAIN_ID``; every wait has a deadline.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TOPIC_STATE = "pingpong/state"
TOPIC_COMMAND = "pingpong/command"
WARMUP = 50
MATCH_TIMEOUT = 20.0   # s to discover the other side
ROUND_TIMEOUT = 0.5    # s without an answer: the round is counted as lost


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``--role ping|pong`` runs one side; without ``--role`` both, and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--role", choices=("ping", "pong"), help="one side only (default: start both, report)")
    parser.add_argument("--rounds", type=int, default=2000, help="back-to-back round trips (default 2000)")
    parser.add_argument("--paced-rounds", type=int, default=0, help="then this many paced round trips (default 0)")
    parser.add_argument("--gap", type=float, default=0.01, metavar="S",
                        help="paced phase: one round trip every S seconds (default 0.01)")
    parser.add_argument("--executor", choices=("events", "single"), default="events")
    parser.add_argument("--reliability", choices=("reliable", "best_effort"), default="reliable")
    parser.add_argument("--depth", type=int, default=200, help="history depth of both topics (default 200)")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the result as JSON")
    parser.add_argument("--timeout", type=float, default=60.0, help="deadline of the whole measurement (s)")
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.paced_rounds < 0 or args.gap <= 0:
        parser.error("expected --rounds >= 1, --paced-rounds >= 0 and --gap > 0")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if args.role == "pong":
        return _pong(args)
    if args.role == "ping":
        result = _ping(args)
        if args.json:
            args.json.write_text(json.dumps(result, indent=2))
        return 0 if result["ok"] else 1
    result = measure(args.rounds, args.executor, args.reliability, args.depth, timeout=args.timeout,
                     paced_rounds=args.paced_rounds, gap=args.gap)
    print(format_table([result]))
    if not result["ok"]:
        print(result.get("error", "failed"), file=sys.stderr)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0 if result["ok"] else 1


def measure(rounds: int = 2000, executor: str = "events", reliability: str = "reliable", depth: int = 200,
            timeout: float = 60.0, out_dir: Path | None = None, paced_rounds: int = 0, gap: float = 0.01) -> dict:
    """Start a pong and a ping process, wait (bounded) and return the ping's result.

    The result has ``rtt_us`` (p50, p99, max, mean of the back-to-back phase), ``rounds``,
    ``lost``, ``paced`` (the same for the paced phase, or None), ``ok`` and the settings;
    on failure ``ok`` is False and ``error`` says why (the logs' tail).
    """
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    settings = ["--rounds", str(rounds), "--paced-rounds", str(paced_rounds), "--gap", str(gap),
                "--executor", executor, "--reliability", reliability, "--depth", str(depth),
                "--timeout", str(timeout)]
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        result_file = Path(tmp) / "ping.json"
        procs: dict[str, subprocess.Popen] = {}
        try:
            for role in ("pong", "ping"):
                extra = ["--json", str(result_file)] if role == "ping" else []
                with open(Path(tmp) / f"{role}.log", "w") as log:
                    procs[role] = subprocess.Popen([sys.executable, __file__, "--role", role, *settings, *extra],
                                                   env=env, stdout=log, stderr=subprocess.STDOUT,
                                                   stdin=subprocess.DEVNULL, start_new_session=True)
            try:
                procs["ping"].wait(timeout=timeout + 10.0)
            except subprocess.TimeoutExpired:
                pass
        finally:
            for proc in procs.values():
                stop(proc)
        if result_file.exists():
            return json.loads(result_file.read_text())
        tails = {role: (Path(tmp) / f"{role}.log").read_text(errors="replace")[-2000:] for role in procs}
        result = _empty(executor, reliability, depth)
        result["error"] = f"ping wrote no result; logs: {tails}"
        return result


def format_table(results: list[dict]) -> str:
    """Markdown table of ping-pong results (one row per phase)."""
    lines = ["| executor | QoS | pace | rounds | lost | RTT median | RTT p99 | RTT max |",
             "|---|---|---|---|---|---|---|---|"]
    for r in results:
        phases = [("back to back", r)]
        if r.get("paced"):
            phases.append((f"one every {r['paced']['gap_s'] * 1e3:g} ms", r["paced"]))
        for pace, p in phases:
            rtt = p["rtt_us"]
            lines.append(f"| {r['executor']} | {r['reliability']}, depth {r['depth']} | {pace} | {p['rounds']} | "
                         f"{p['lost']} | {rtt['p50']:.0f} µs | {rtt['p99']:.0f} µs | {rtt['max']:.0f} µs |")
    return "\n".join(lines)


def stop(proc: subprocess.Popen) -> None:
    """Stop a process this script started: SIGINT, SIGTERM, SIGKILL with 3 s each, by PID."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            return
        try:
            os.kill(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            continue


def qos(reliability: str, depth: int):
    """KEEP_LAST ``depth``, volatile, ``reliable`` or ``best_effort`` (the stack's stream QoS)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    policy = ReliabilityPolicy.RELIABLE if reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=policy,
                      durability=DurabilityPolicy.VOLATILE)


def _empty(executor: str, reliability: str, depth: int) -> dict:
    nan = float("nan")
    return {"ok": False, "executor": executor, "reliability": reliability, "depth": depth, "rounds": 0, "lost": 0,
            "rtt_us": {k: nan for k in ("p50", "p99", "max", "mean")}, "paced": None}


def _stats(rtt: np.ndarray) -> dict:
    done = rtt[np.isfinite(rtt)] * 1e6
    if not done.size:
        return {k: float("nan") for k in ("p50", "p99", "max", "mean")}
    return {"p50": float(np.percentile(done, 50)), "p99": float(np.percentile(done, 99)), "max": float(done.max()),
            "mean": float(done.mean())}


def _pong(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from gpi_ros.nodes.common import make_executor, release_nodes
    from gpi_ros_interfaces.msg import ForceCommand, PlantState

    rclpy.init()
    node = rclpy.create_node("pong")
    profile = qos(args.reliability, args.depth)
    pub = node.create_publisher(ForceCommand, TOPIC_COMMAND, profile)
    reply = ForceCommand()
    reply.source = "pong"
    reply.u = [0.0]

    def on_state(msg: PlantState) -> None:
        reply.header.stamp = msg.header.stamp
        reply.state_seq = msg.seq
        pub.publish(reply)

    node.create_subscription(PlantState, TOPIC_STATE, on_state, profile)
    executor = make_executor(args.executor)
    executor.add_node(node)
    deadline = time.monotonic() + args.timeout + 5.0
    try:
        while rclpy.ok() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        release_nodes(executor, [node])
        rclpy.try_shutdown()
    return 0


def _ping(args: argparse.Namespace) -> dict:
    import rclpy

    from gpi_ros.nodes.common import make_executor, release_nodes
    from gpi_ros_interfaces.msg import ForceCommand, PlantState

    result = _empty(args.executor, args.reliability, args.depth)
    rclpy.init()
    node = rclpy.create_node("ping")
    profile = qos(args.reliability, args.depth)
    pub = node.create_publisher(PlantState, TOPIC_STATE, profile)
    answered = {"seq": -1}

    def on_command(msg: ForceCommand) -> None:
        answered["seq"] = msg.state_seq

    sub = node.create_subscription(ForceCommand, TOPIC_COMMAND, on_command, profile)
    executor = make_executor(args.executor)
    executor.add_node(node)
    deadline = time.monotonic() + args.timeout
    msg = PlantState()
    msg.x = [0.1, 0.0, 0.0, 0.0]
    msg.u_applied = [0.0]
    msg.controller = "ping"
    seq = [0]

    def rounds(count: int, gap: float) -> tuple[np.ndarray, int]:
        """``count`` timed round trips (after WARMUP untimed ones), one every ``gap`` s (0: back to back)."""
        rtt = np.full(count, np.nan)
        lost = 0
        for k in range(WARMUP + count):
            if time.monotonic() > deadline:
                result["error"] = f"deadline of {args.timeout:g} s reached"
                break
            seq[0] += 1
            msg.seq = seq[0]
            t0 = time.perf_counter()
            pub.publish(msg)
            while answered["seq"] != seq[0] and time.perf_counter() < t0 + ROUND_TIMEOUT:
                executor.spin_once(timeout_sec=ROUND_TIMEOUT)
            t1 = time.perf_counter()
            if answered["seq"] != seq[0]:
                lost += 1
            elif k >= WARMUP:
                rtt[k - WARMUP] = t1 - t0
            if gap > 0:
                time.sleep(max(0.0, t0 + gap - time.perf_counter()))
        return rtt, lost

    try:
        match_deadline = time.monotonic() + MATCH_TIMEOUT
        while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
            if time.monotonic() > min(match_deadline, deadline):
                result["error"] = f"pong not matched within {MATCH_TIMEOUT:g} s"
                return result
            executor.spin_once(timeout_sec=0.01)
        rtt, lost = rounds(args.rounds, 0.0)
        result.update(rounds=int(np.isfinite(rtt).sum()), lost=lost, rtt_us=_stats(rtt))
        if args.paced_rounds > 0:
            rtt, lost = rounds(args.paced_rounds, args.gap)
            result["paced"] = {"gap_s": args.gap, "rounds": int(np.isfinite(rtt).sum()), "lost": lost,
                               "rtt_us": _stats(rtt)}
        result["ok"] = result["rounds"] > 0 and "error" not in result
        return result
    finally:
        release_nodes(executor, [node])
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
