"""What CPython and rclpy cost per 1 kHz period on this machine, before any of the stack's work.

Usage::

    ROS_DOMAIN_ID=<id> .venv/bin/python bench/python_floor.py [--periods 3000] [--rate 1000]
    ROS_DOMAIN_ID=<id> .venv/bin/python bench/python_floor.py --pingpong-json   # what bench/realtime.py runs

Two floors of the composed 1 kHz loop (docs/benchmarks.md, miss class 5), printed as a table:

1. **Wake penalty**: the same small piece of Python/numpy work (50 products ``x @ Q @ x`` of a
   4-vector) timed back to back, after a 1 ms busy wait and after ``time.sleep(0.001)``. A
   loop that sleeps between its periods runs its Python at the second speed.
2. **One-process ping-pong**: two rclpy nodes in one process on rclpy's EventsExecutor (the
   composed stack's), a thread publishing a ``std_msgs/UInt64`` at each 1 kHz tick (sleep, then
   poll the last 0.3 ms, as the plant loop does) and a callback answering it: the round trip
   with no work at all, and the share over one period.
3. **LAPACK keeps the GIL**: a thread of the process ticking on ``time.sleep(0)`` (as the plant
   loop polls before its tick) while the main thread runs LAPACK calls of the learners' sizes
   (``numpy.linalg.svd`` of 1080 x 90, ``scipy.linalg.lapack.dgeqrf`` of 157 x 79, ``numpy.linalg
   .lstsq`` of 936 x 78): the thread's longest gap against the call's own duration. A gap as
   long as the call means the call never let the GIL go (docs/benchmarks.md, miss class 4).

Exit code 0 whatever the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time

import numpy as np


def wake_penalty(periods: int) -> dict[str, np.ndarray]:
    """Microseconds of the same work back to back, after a 1 ms busy wait, after a 1 ms sleep."""
    Q, x = np.eye(4), np.ones(4)

    def work() -> float:
        s = 0.0
        for _ in range(50):
            s += x @ Q @ x
        return s

    out = {}
    for mode in ("back to back", "after 1 ms busy wait", "after sleep(0.001)"):
        d = np.empty(periods)
        for i in range(periods):
            if mode == "after 1 ms busy wait":
                end = time.perf_counter() + 1e-3
                while time.perf_counter() < end:
                    pass
            elif mode == "after sleep(0.001)":
                time.sleep(0.001)
            t0 = time.perf_counter()
            work()
            d[i] = time.perf_counter() - t0
        out[mode] = d[100:] * 1e6
    return out


def ping_pong(periods: int, rate_hz: float = 1000.0) -> np.ndarray:
    """Round trips (µs) of a ping-pong paced at ``rate_hz`` between two nodes of one process (NaN: lost)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt64

    sys.setswitchinterval(1e-4)  # as the plant processes
    rclpy.init()
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
    ping, pong = rclpy.create_node("floor_ping"), rclpy.create_node("floor_pong")
    answer = pong.create_publisher(UInt64, "floor_pong", qos)
    pong.create_subscription(UInt64, "floor_ping", answer.publish, qos)
    sent, received = np.zeros(periods), np.full(periods, np.nan)
    ping.create_subscription(UInt64, "floor_pong", lambda m: received.__setitem__(m.data, time.monotonic()), qos)
    publisher = ping.create_publisher(UInt64, "floor_ping", qos)
    executor = EventsExecutor()
    executor.add_node(ping)
    executor.add_node(pong)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    deadline = time.monotonic() + 10.0
    while publisher.get_subscription_count() < 1 or answer.get_subscription_count() < 1:
        if time.monotonic() > deadline:
            raise SystemExit("ping-pong: the two nodes did not match within 10 s")
        time.sleep(0.05)
    msg = UInt64()
    start = time.monotonic() + 0.1
    for k in range(periods):
        tick = start + k / rate_hz
        while time.monotonic() < tick - 3e-4:
            time.sleep(max(0.0, tick - 3e-4 - time.monotonic()))
        while time.monotonic() < tick:
            time.sleep(0)
        msg.data = k
        sent[k] = time.monotonic()
        publisher.publish(msg)
    time.sleep(0.5)
    stop.set()
    spinner.join(timeout=2.0)
    rclpy.try_shutdown()
    rtt = (received - sent) * 1e6
    return rtt


def lapack_gil(calls: int = 20) -> list[tuple[str, float, float]]:
    """``(call, its median duration, the ticking thread's longest gap)`` in seconds, per LAPACK call."""
    from scipy.linalg import lapack

    rng = np.random.default_rng(0)
    A, B, C = rng.standard_normal((1080, 90)), rng.standard_normal((157, 79)), rng.standard_normal((936, 78))
    b = rng.standard_normal(936)
    cases = [("numpy.linalg.svd 1080 x 90 (values)", lambda: np.linalg.svd(A, compute_uv=False)),
             ("scipy.linalg.lapack.dgeqrf 157 x 79", lambda: lapack.dgeqrf(B)),
             ("numpy.linalg.lstsq 936 x 78", lambda: np.linalg.lstsq(C, b, rcond=None))]
    previous = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)  # the plant processes' (plant_sim.plant_node.SWITCH_INTERVAL)
    out = []
    try:
        for name, call in cases:
            alone = []
            for _ in range(calls):
                start = time.perf_counter()
                call()
                alone.append(time.perf_counter() - start)
            gaps: list[float] = []
            stop = threading.Event()

            def tick() -> None:
                last = time.perf_counter()
                while not stop.is_set():
                    time.sleep(0)
                    now = time.perf_counter()
                    gaps.append(now - last)
                    last = now

            thread = threading.Thread(target=tick)
            thread.start()
            time.sleep(0.01)
            for _ in range(calls):
                call()
            stop.set()
            thread.join()
            out.append((name, float(np.median(alone)), max(gaps)))
    finally:
        sys.setswitchinterval(previous)
    return out


def pingpong_summary(rtt: np.ndarray, rate_hz: float) -> dict:
    """The figures bench/realtime.py puts next to a composed run."""
    ok = rtt[np.isfinite(rtt)]
    over = float(100 * np.mean(ok > 1e6 / rate_hz)) if ok.size else float("nan")
    pct = (lambda q: float(np.percentile(ok, q)) if ok.size else float("nan"))
    return {"rate_hz": rate_hz, "rounds": int(rtt.size), "answered": int(ok.size), "p50": pct(50), "p99": pct(99),
            "max": float(ok.max()) if ok.size else float("nan"), "over_period_pct": over}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--periods", type=int, default=3000, help="periods of each measurement (default 3000)")
    parser.add_argument("--rate", type=float, default=1000.0, help="ping-pong rate (Hz, default 1000)")
    parser.add_argument("--pingpong-json", action="store_true", help="only the ping-pong, as one JSON line")
    args = parser.parse_args()
    if args.periods < 200 or args.rate <= 0:
        parser.error("expected --periods >= 200 and --rate > 0")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if args.pingpong_json:
        print(json.dumps(pingpong_summary(ping_pong(args.periods, args.rate), args.rate)))
        return 0
    print(f"load average: {' '.join(open('/proc/loadavg').read().split()[:3])}")
    print("\n| wake penalty (same work) | p50 µs | p90 µs | p99 µs |\n|---|---|---|---|")
    for mode, d in wake_penalty(args.periods).items():
        print(f"| {mode} | {np.percentile(d, 50):.0f} | {np.percentile(d, 90):.0f} | {np.percentile(d, 99):.0f} |")
    s = pingpong_summary(ping_pong(args.periods, args.rate), args.rate)
    print(f"\n| one-process rclpy ping-pong at {args.rate:g} Hz (EventsExecutor) | answered | p50 µs | p99 µs | max µs "
          "| round trips > 1 period |\n|---|---|---|---|---|---|")
    print(f"| no work | {s['answered']} of {s['rounds']} | {s['p50']:.0f} | {s['p99']:.0f} | {s['max']:.0f} | "
          f"{s['over_period_pct']:.2f} % |")
    print("\n| LAPACK call on the main thread (GIL switch interval 0.1 ms) | the call alone, median | longest gap of a "
          "thread ticking on sleep(0) | gap ÷ call |\n|---|---|---|---|")
    for name, alone, gap in lapack_gil():
        print(f"| {name} | {alone * 1e3:.2f} ms | {gap * 1e3:.2f} ms | {gap / alone:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
