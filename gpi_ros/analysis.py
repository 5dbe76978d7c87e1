"""``gpi-ros analyze``: figures of merit and figures of recorded runs (bags of ``recorder`` or ``ros2 bag record``).

Usage::

    gpi-ros analyze BAG [BAG ...] --out DIR      (or: python -m gpi_ros.analysis ...)

Every plant namespace ``NS`` of every bag (a topic ``NS/state`` of type PlantState)
becomes one :class:`~gpi_ros.core.runner.Trajectory`:

* ``t`` = ``header.stamp`` (simulation time ``t_k``), ``x``, ``u`` = ``u_applied``
  (force over ``[t_{k-1}, t_k)``), ``step_cost`` (exact cost of that period), so
  ``J`` is computed by the same :func:`gpi_ros.core.metrics.summarize_trajectory`
  as an offline ``gpi-ros sim``;
* learner events = the non-``status`` messages of ``NS/gpi_status`` (from the
  learner whose force was applied), initial gain = the first message's gain,
  final gain / ``P`` = the last message's gain / weights; a plant driven by a
  controller that publishes no status (LQR) gets its fixed gain by least squares
  on ``u_k = -K x_{k-1}`` when that fits exactly (``gain_source`` says which);
* phases = the revisions of ``NS/plant_params`` (start = its stamp, ``A``, ``B``,
  ``Q``, ``R`` from ``a``, ``b``, ``q``, ``r``).

Interruptions: every run of samples the plant drove with its fail-safe damping law
(``FLAG_FAILSAFE``: start, end, how long the selected controller had been silent before, on the
plant's clock), and every silence of a recorded stream (``NS/state``; ``NS/command`` per source)
longer than 20 of its median intervals and 50 ms, by the recorder's reception times (a
partition of the network, a crashed or stalled controller), with the simulation times around it.

Writes ``summary.json``, ``summary.md``, the figures of :func:`gpi_ros.figures.plot_all`
(all plants side by side; phase lines of the first plant) and ``latency.png``
(closed-loop latency ``PlantState.command_latency``: state publication to command
arrival at the plant), and prints the tables. Plants are named by namespace
(``gpi``), or ``<bag>:<namespace>`` when two bags hold the same namespace.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from gpi_ros.bag import BagInfo, bag_info, read_bag
from gpi_ros.core.basis import QuadraticBasis
from gpi_ros.core.errors import GpiRosError
from gpi_ros.core.events import EVENT_KINDS, LearnerEvent
from gpi_ros.core.metrics import Phase, summarize_trajectory
from gpi_ros.core.runner import Trajectory
from gpi_ros.report import PERFORMANCE_LEGEND, write_summary
from plant_sim.schedule import MISSED_WARNING_PCT

STATE_TYPE = "gpi_ros_interfaces/msg/PlantState"
STATUS_TYPE = "gpi_ros_interfaces/msg/GpiStatus"
PARAMS_TYPE = "gpi_ros_interfaces/msg/PlantParams"
COMMAND_TYPE = "gpi_ros_interfaces/msg/ForceCommand"
#: A stream is silent when nothing arrived for this many median intervals, and at least SILENCE_MIN_S
#: (the plant's default failsafe.timeout: shorter stalls of a busy machine are not reported).
SILENCE_INTERVALS = 20
SILENCE_MIN_S = 0.25
#: Relative residual below which ``u_k = -K x_{k-1}`` counts as an exact fixed linear law.
GAIN_FIT_TOLERANCE = 1e-6
FLAG_FAILSAFE = 4                 # PlantState.FLAG_FAILSAFE
_FLAGS_NOT_FEEDBACK = 4 | 8 | 16  # FLAG_FAILSAFE | FLAG_SATURATED | FLAG_SWITCHED
FAILSAFE = "failsafe"            # PlantState.SOURCE_FAILSAFE


class AnalysisError(GpiRosError):
    """A bag holds nothing to analyze, or its plant topics are inconsistent."""


@dataclass
class PlantRun:
    """One plant namespace of one bag, rebuilt from its messages."""

    bag: Path
    namespace: str
    name: str
    trajectory: Trajectory
    phases: list[Phase]
    Q: np.ndarray
    R: np.ndarray
    rate_hz: float
    seq: np.ndarray
    latency: np.ndarray                      #: command_latency per sample (s), NaN when none arrived
    missed_periods: int
    applied: dict[str, int]                  #: PlantState.controller -> samples
    gain_source: str | None
    revisions: list[int]
    topic_counts: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    failsafe: list[dict] = field(default_factory=list)   #: fail-safe intervals (:func:`failsafe_intervals`)
    silences: list[dict] = field(default_factory=list)   #: stream silences (:func:`stream_silences`)


def analyze(bags: Sequence[Path], out: Path) -> dict:
    """Analyze ``bags`` into ``out`` (summary.json, summary.md, PNG figures); returns the summary."""
    if not bags:
        raise AnalysisError("no bag given")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    infos = [bag_info(Path(b)) for b in bags]
    runs: list[PlantRun] = []
    for info in infos:
        runs += load_plants(info)
    if not runs:
        raise AnalysisError(f"no {STATE_TYPE} topic in {', '.join(str(b) for b in bags)}")
    _name_runs(runs)
    summary = _summary(infos, runs)
    write_summary(summary, out / "summary.json")

    from gpi_ros.figures import plot_all, plot_latency

    first = runs[0]
    figures = plot_all([r.trajectory for r in runs], first.phases, first.Q, first.R, out)
    latency = plot_latency({r.name: r.latency for r in runs}, out / "latency.png",
                           period=1.0 / first.rate_hz if first.rate_hz > 0 else None)
    figures += [latency] if latency else []
    summary["figures"] = [p.name for p in figures]
    write_summary(summary, out / "summary.json")
    (out / "summary.md").write_text(format_markdown(summary))
    return summary


def load_plants(info: BagInfo) -> list[PlantRun]:
    """Every plant namespace of one bag (one pass over its messages)."""
    namespaces = sorted(_namespace(t) for t, typ in info.topics.items() if typ == STATE_TYPE and t.endswith("/state"))
    if not namespaces:
        return []
    topics = {}
    for ns in namespaces:
        for leaf, typ in (("state", STATE_TYPE), ("gpi_status", STATUS_TYPE), ("plant_params", PARAMS_TYPE),
                          ("command", COMMAND_TYPE)):
            topic = _join(ns, leaf)
            if info.topics.get(topic) == typ:
                topics[topic] = (ns, leaf)
    states, statuses, params = defaultdict(list), defaultdict(list), defaultdict(list)
    received: dict[tuple[str, str], list[int]] = defaultdict(list)  # (topic, source) -> log times (ns)
    sinks = {"state": states, "gpi_status": statuses, "plant_params": params}
    for item in read_bag(info.path, topics):
        ns, leaf = topics[item.topic]
        if leaf == "command":
            received[(item.topic, item.msg.source)].append(item.log_time_ns)
            continue
        if leaf == "state":
            received[(item.topic, "")].append(item.log_time_ns)
        sinks[leaf][ns].append(item.msg)
    runs = []
    for ns in namespaces:
        if not states[ns]:
            continue
        counts = {t: c for t, c in info.counts.items() if _namespace(t) == ns or t.startswith(_join(ns, ""))}
        run = _plant_run(info.path, ns, states[ns], statuses[ns], params[ns], counts)
        state_log = np.asarray(received[(_join(ns, "state"), "")], float) * 1e-9
        sim = np.array([_seconds(m.header.stamp) for m in states[ns]])
        streams = {key: np.asarray(v, float) * 1e-9 for key, v in received.items() if _namespace(key[0]) == ns}
        run.silences = stream_silences(streams, state_log, sim, info.start_ns * 1e-9)
        runs.append(run)
        for topic, lost in sorted((info.recorder_lost or {}).items()):
            if lost and topic in counts:
                runs[-1].warnings.append(f"the recorder lost {lost} messages of {topic} (bag metadata)")
    return runs


def failsafe_intervals(seq: np.ndarray, t: np.ndarray, published: np.ndarray, flags: np.ndarray,
                       on_time: np.ndarray) -> list[dict]:
    """The runs of consecutive samples with ``FLAG_FAILSAFE`` (samples in seq order).

    For each: simulation ``start``/``end`` (the last fail-safe sample), ``samples``, and
    ``silent_before_s``: the plant's publication time of the first fail-safe sample minus that of
    the last earlier sample a controller drove with an on-time command (both on the plant's
    clock: the selected controller's silence that triggered it, ≈ ``failsafe.timeout`` plus a
    period; an upper bound, since late commands, which are not applied, also reset the timeout;
    None when no such sample precedes it).
    """
    failsafe = (flags & FLAG_FAILSAFE) != 0
    if not failsafe.any():
        return []
    edges = np.diff(np.r_[0, failsafe.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    driven = ~failsafe & on_time
    intervals = []
    for a, b in zip(starts, ends):
        before = np.flatnonzero(driven[:a])
        intervals.append({"start": float(t[a]), "end": float(t[b]), "samples": int(b - a + 1),
                          "first_seq": int(seq[a]), "last_seq": int(seq[b]),
                          "silent_before_s": float(published[a] - published[before[-1]]) if before.size else None})
    return intervals


def stream_silences(streams: dict[tuple[str, str], np.ndarray], state_log: np.ndarray, sim: np.ndarray,
                    bag_start: float) -> list[dict]:
    """Silences of recorded streams, by the recorder's reception times (s).

    ``streams`` maps ``(topic, source)`` (source "" for the state stream) to reception times.
    A silence is a gap longer than :data:`SILENCE_INTERVALS` median intervals and
    :data:`SILENCE_MIN_S`; it is reported with its reception times relative to the bag start
    and the simulation times of the states received around it (``state_log``, ``sim``).
    """
    order = np.argsort(state_log)
    state_log, sim = state_log[order], sim[order]

    def sim_at(when: float) -> float | None:
        if state_log.size == 0:
            return None
        return float(sim[min(int(np.searchsorted(state_log, when)), state_log.size - 1)])

    silences = []
    for (topic, source), times in sorted(streams.items()):
        times = np.sort(times)
        if times.size < 3:
            continue
        gaps = np.diff(times)
        limit = max(SILENCE_MIN_S, SILENCE_INTERVALS * float(np.median(gaps)))
        for i in np.flatnonzero(gaps > limit):
            silences.append({"topic": topic, "source": source, "from_s": float(times[i] - bag_start),
                             "to_s": float(times[i + 1] - bag_start), "duration_s": float(gaps[i]),
                             "sim_from": sim_at(times[i]), "sim_to": sim_at(times[i + 1])})
    return silences


def _plant_run(bag: Path, ns: str, states: list, statuses: list, params: list, counts: dict) -> PlantRun:
    warnings: list[str] = []
    states = sorted({m.seq: m for m in states}.values(), key=lambda m: m.seq)  # drop duplicates
    seq = np.array([m.seq for m in states], dtype=np.int64)
    t = np.array([_seconds(m.header.stamp) for m in states])
    X = np.array([np.asarray(m.x, float) for m in states])
    U = np.array([np.asarray(m.u_applied, float) for m in states])
    cost = np.array([m.step_cost for m in states], float)
    flags = np.array([m.flags for m in states], dtype=np.int64)
    on_time = np.array([m.command_on_time for m in states], bool)
    latency = np.array([m.command_latency for m in states], float)
    # sample 0 carries no applied force (nobody has answered yet): not counted as "(none)"
    applied = Counter(m.controller for m in states if m.seq > 0 or len(states) == 1)
    n, m = X.shape[1], U.shape[1]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    gaps = int(seq[-1] - seq[0] + 1 - len(seq))
    if gaps:
        warnings.append(f"{gaps} state samples missing between seq {seq[0]} and {seq[-1]}: J covers the recorded "
                        f"periods only")
    if seq[0] != 0:
        warnings.append(f"recording starts at seq {seq[0]} (t = {t[0]:g} s)")

    end = t[-1] + dt
    phases, Q, R, revisions = _phases(params, n, m, t[0], end, warnings)
    # the controller whose force was applied most (the plant's own fail-safe law is not a controller)
    main_controller = max((c for c in applied if c and c != FAILSAFE), key=lambda c: applied[c], default="")
    traj = Trajectory(name=ns, t=t, x=X, u=U, step_cost=cost)
    gain_source = _learner_gains(traj, statuses, main_controller, n, warnings)
    if gain_source is None:
        K = _fit_gain(X, U, flags, on_time, [m.controller for m in states], main_controller)
        if K is not None:
            traj.initial_gain = traj.final_gain = K
            gain_source = "fit u_k = -K x_(k-1)"
    published = np.array([_seconds(m.publish_stamp) for m in states])
    return PlantRun(bag=bag, namespace=ns, name=ns, trajectory=traj, phases=phases, Q=Q, R=R,
                    rate_hz=1.0 / dt if dt > 0 else 0.0, seq=seq, latency=latency,
                    missed_periods=int(states[-1].missed_periods), applied=dict(applied), gain_source=gain_source,
                    revisions=revisions, topic_counts=counts, warnings=warnings,
                    failsafe=failsafe_intervals(seq, t, published, flags, on_time))


def _phases(params: list, n: int, m: int, t0: float, end: float,
            warnings: list[str]) -> tuple[list[Phase], np.ndarray, np.ndarray, list[int]]:
    """Phases from the plant_params revisions; identity Q, R and one unknown phase without them."""
    unique: dict[int, object] = {}
    for msg in sorted(params, key=lambda p: (_seconds(p.header.stamp), p.revision)):
        unique.setdefault(int(msg.revision), msg)
    if not unique:
        warnings.append("no plant_params recorded: one phase, unknown model, Q = I, R = I")
        return [Phase(min(t0, 0.0), end, None, None, {})], np.eye(n), np.eye(m), []
    msgs = sorted(unique.values(), key=lambda p: (_seconds(p.header.stamp), p.revision))
    first = msgs[0]
    Q = np.asarray(first.q, float).reshape(n, n)
    R = np.asarray(first.r, float).reshape(m, m)
    phases = []
    for i, msg in enumerate(msgs):
        start = _seconds(msg.header.stamp)
        stop = _seconds(msgs[i + 1].header.stamp) if i + 1 < len(msgs) else end
        has_model = len(msg.a) == n * n and len(msg.b) == n * m
        phases.append(Phase(start, stop, np.asarray(msg.a, float).reshape(n, n) if has_model else None,
                            np.asarray(msg.b, float).reshape(n, m) if has_model else None,
                            {str(k): float(v) for k, v in zip(msg.names, msg.values)}))
        if not (np.array_equal(np.asarray(msg.q, float).reshape(n, n), Q)
                and np.array_equal(np.asarray(msg.r, float).reshape(m, m), R)):
            warnings.append(f"cost weights changed at revision {msg.revision}: J uses the plant's step_cost, "
                            f"the optimal gains the first Q, R")
    return phases, Q, R, [int(p.revision) for p in msgs]


def _learner_gains(traj: Trajectory, statuses: list, controller: str, n: int, warnings: list[str]) -> str | None:
    """Fill the trajectory's events, initial and final gain from ``controller``'s gpi_status (the one that
    applied most of the force; any source when it is unknown); None when it published none."""
    if not statuses:
        return None
    sources = list(dict.fromkeys(s.source for s in statuses))
    if controller and controller not in sources:  # (shared layout: a learner stood by while another drove)
        warnings.append(f"gpi_status only from {', '.join(sources)}, but {controller!r} applied most of the force: "
                        f"its gain is fitted from the samples, not taken from another controller's status")
        return None
    source = controller if controller in sources else sources[0]
    if len(sources) > 1:
        warnings.append(f"gpi_status from {', '.join(sources)}: using {source!r}")
    mine = sorted((s for s in statuses if s.source == source), key=lambda s: _seconds(s.header.stamp))
    traj.events = [_event(s) for s in mine if s.event in EVENT_KINDS]
    traj.initial_gain = _gain(mine[0])
    traj.final_gain = _gain(mine[-1])
    weights = np.asarray(mine[-1].weights, float)
    if weights.shape == (n * (n + 1) // 2,):
        traj.final_P = QuadraticBasis(n).to_matrix(weights)
    return f"gpi_status ({source})"


def _event(status) -> LearnerEvent:
    return LearnerEvent(t=_seconds(status.header.stamp), iteration=int(status.iteration), kind=status.event,
                        reason=status.reason, residual=float(status.residual),
                        residual_normalized=float(status.residual_normalized), cond_phi=float(status.cond_phi),
                        weights=np.asarray(status.weights, float), gain=_gain(status))


def _gain(status) -> np.ndarray | None:
    rows, cols = int(status.gain_rows), int(status.gain_cols)
    if rows * cols == 0 or len(status.gain) != rows * cols:
        return None
    return np.asarray(status.gain, float).reshape(rows, cols)


def _fit_gain(X: np.ndarray, U: np.ndarray, flags: np.ndarray, on_time: np.ndarray, controllers: list[str],
              controller: str) -> np.ndarray | None:
    """Fixed gain ``K`` with ``u_k = -K x_{k-1}`` over the periods the main controller drove, if exact."""
    if not controller or len(X) < 3:
        return None
    use = np.array([c == controller for c in controllers[1:]]) & on_time[1:] & (flags[1:] & _FLAGS_NOT_FEEDBACK == 0)
    Xp, Un = X[:-1][use], U[1:][use]
    if len(Xp) < 2 * X.shape[1] or not np.any(Un):
        return None
    KT, *_ = np.linalg.lstsq(Xp, -Un, rcond=None)
    residual = np.linalg.norm(Xp @ KT + Un) / np.linalg.norm(Un)
    return KT.T.copy() if residual < GAIN_FIT_TOLERANCE else None


# ---------------------------------------------------------------------------------- summary
def _summary(infos: list[BagInfo], runs: list[PlantRun]) -> dict:
    controllers = {}
    for run in runs:
        block = summarize_trajectory(run.trajectory, run.phases, run.Q, run.R)
        finite = run.latency[np.isfinite(run.latency)] * 1e3
        block.update({
            "bag": str(run.bag), "namespace": run.namespace, "applied_controllers": run.applied,
            "gain_source": run.gain_source, "rate_hz": run.rate_hz, "samples": int(len(run.seq)),
            "first_seq": int(run.seq[0]), "last_seq": int(run.seq[-1]),
            "missing_samples": int(run.seq[-1] - run.seq[0] + 1 - len(run.seq)),
            "missed_periods": run.missed_periods,
            "missed_pct": 100.0 * run.missed_periods / max(1, int(run.seq[-1])),
            "latency_ms": {"count": int(finite.size), "missing": int(run.latency.size - finite.size),
                           "p50": _pct(finite, 50), "p99": _pct(finite, 99),
                           "max": float(finite.max()) if finite.size else None,
                           "mean": float(finite.mean()) if finite.size else None},
            "phases": [_phase_dict(p, rev, run.Q, run.R) for p, rev in
                       zip(run.phases, run.revisions or [None] * len(run.phases))],
            "message_counts": run.topic_counts, "warnings": run.warnings,
            "failsafe": {"intervals": run.failsafe, "samples": int(sum(i["samples"] for i in run.failsafe)),
                         "share": float(sum(i["samples"] for i in run.failsafe)) / max(1, len(run.seq))},
            "silences": run.silences,
        })
        controllers[run.name] = block
    starts = [[p.start for p in r.phases] for r in runs]
    return {
        "bags": [_bag_dict(info) for info in infos],
        "phases": controllers[runs[0].name]["phases"],
        "phases_agree": all(s == starts[0] for s in starts),
        "controllers": controllers,
    }


def _bag_dict(info: BagInfo) -> dict:
    duration = max(0, info.end_ns - info.start_ns) * 1e-9
    return {"path": str(info.path), "name": info.path.name, "duration_s": duration,
            "message_counts": info.counts, "recorder_counts": info.recorder_counts,
            "recorder_lost": info.recorder_lost,
            "rates_hz": {t: (c / duration if duration > 0 else None) for t, c in info.counts.items()}}


def _phase_dict(phase: Phase, revision: int | None, Q: np.ndarray, R: np.ndarray) -> dict:
    opt = phase.optimal(Q, R)
    return {"start": phase.start, "end": phase.end, "revision": revision, "parameters": phase.parameters,
            "K_opt": None if opt is None else opt.K.tolist(), "P_opt": None if opt is None else opt.P.tolist()}




def missed_warnings(summary: dict, limit: float = MISSED_WARNING_PCT) -> list[str]:
    """One line per plant that missed more than ``limit`` % of its periods (late or no answer of
    the selected controller when the step was due), with the numbers: such a run is not the
    closed loop the scenario describes (the held commands change the trajectory and the costs)."""
    lines = []
    for name, c in summary["controllers"].items():
        if c.get("missed_pct", 0.0) > limit:
            lat = c["latency_ms"]
            lines.append(f"WARNING: plant {name} missed {c['missed_periods']} of its {c['last_seq']} periods "
                         f"({c['missed_pct']:.1f} % > {limit:g} %); on-time latency p99 "
                         f"{_fmt(lat['p99'], '.3f', ' ms')}: its J is not the scenario's closed loop "
                         f"(lower the rate, see docs/benchmarks.md)")
    return lines


# ----------------------------------------------------------------------------------- tables
#: what the timing columns mean (printed under the table)
TIMING_LEGEND = (
    "missing: seq numbers absent from the bag (lost in recording); missed periods: periods the plant stepped "
    "without the selected controller's answer to the previous sample (counted by the plant); latency: the "
    "plant's command_latency, state published -> that answer received; no command: recorded samples for which "
    "no answer arrived (no latency)")


def format_tables(summary: dict) -> str:
    """The performance table (J per phase, gains, detection) and the timing table, as plain text,
    each with its legend."""
    perf, timing = _table_rows(summary)
    text = (_plain(*perf) + "\n" + textwrap.fill(PERFORMANCE_LEGEND, 110) + "\n\n" + _plain(*timing) + "\n"
            + textwrap.fill(TIMING_LEGEND, 110))
    interruptions = _interruption_rows(summary)
    return text + ("\n\n" + _plain(*interruptions) if interruptions[1] else "")


def _interruption_rows(summary: dict) -> tuple[list[str], list[list[str]]]:
    """Fail-safe intervals and stream silences of every plant, in time order."""
    heads = ["plant", "what", "sim time", "duration", "detail"]
    rows = []
    for name, c in summary["controllers"].items():
        dt = 1.0 / c["rate_hz"] if c["rate_hz"] else 0.0
        items = []
        for i in c.get("failsafe", {}).get("intervals", []):
            items.append((i["start"], [name, "fail-safe", f"{i['start']:.3f}-{i['end'] + dt:.3f} s",
                                       f"{i['samples'] * dt:.3f} s", "after the selected controller was silent "
                                       + _fmt(i["silent_before_s"] and 1e3 * i["silent_before_s"], ".1f", " ms")
                                       + " (plant clock)"]))
        for g in c.get("silences", []):
            what = f"{g['topic']} silent" + (f" ({g['source']})" if g["source"] else "")
            when = "-" if g["sim_from"] is None else f"{g['sim_from']:.3f}-{g['sim_to']:.3f} s"
            items.append((g["sim_from"] or 0.0, [name, what, when, f"{g['duration_s']:.3f} s",
                                                 f"received at {g['from_s']:.3f}-{g['to_s']:.3f} s of the bag"]))
        rows += [row for _, row in sorted(items, key=lambda item: item[0])]
    return heads, rows


def format_markdown(summary: dict) -> str:
    """``summary.md``: bags, performance and timing tables, phases, figures."""
    perf, timing = _table_rows(summary)
    lines = ["# Recorded run analysis", "", "## Bags", ""]
    for bag in summary["bags"]:
        lines.append(f"- `{bag['path']}`: {bag['duration_s']:.3f} s of log time")
    lines += ["", _markdown(["bag", "topic", "messages", "msg/s", "recorder count"],
                            [[b["name"], t, str(c), _fmt(b["rates_hz"].get(t), ".1f"),
                              "-" if b["recorder_counts"] is None else str(b["recorder_counts"].get(t, "-"))]
                             for b in summary["bags"] for t, c in sorted(b["message_counts"].items())])]
    lines += ["", "## Performance (J per phase, gain error at each phase end, stability per phase)", "",
              _markdown(*perf), "", PERFORMANCE_LEGEND, "", "## Timing", "", _markdown(*timing), "", TIMING_LEGEND,
              ""]
    interruptions = _interruption_rows(summary)
    if interruptions[1]:
        lines += ["## Fail-safe and silent streams", "", _markdown(*interruptions), ""]
    lines += ["## Phases", ""]
    for name, c in summary["controllers"].items():
        for i, p in enumerate(c["phases"]):
            K = "-" if p["K_opt"] is None else np.array2string(np.asarray(p["K_opt"]), precision=4)
            params = ", ".join(f"{k}={v:g}" for k, v in p["parameters"].items()) or "-"
            lines.append(f"- {name} phase {i} [{p['start']:g}, {p['end']:g}) s, revision {p['revision']}: "
                         f"{params}; K* = {K}")
    warnings = [f"- **{w}**" for w in missed_warnings(summary)]
    warnings += [f"- {name}: {w}" for name, c in summary["controllers"].items() for w in c["warnings"]]
    if warnings:
        lines += ["", "## Warnings", ""] + warnings
    if summary.get("figures"):
        lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in summary["figures"]]
    return "\n".join(lines) + "\n"


def _table_rows(summary: dict) -> tuple[tuple[list[str], list[list[str]]], tuple[list[str], list[list[str]]]]:
    controllers = summary["controllers"]
    n_phases = max(len(c["J_phases"]) for c in controllers.values())
    if summary["phases_agree"]:
        j_heads = [f"J[{p['start']:g},{p['end']:g}]" for p in summary["phases"]]
    else:
        j_heads = [f"J phase {i}" for i in range(n_phases)]
    perf_heads = ["plant", "controller"] + j_heads + ["J total", "gain err (end)", "stable", "detect delay",
                                                       "converged after"]
    timing_heads = ["plant", "samples", "missing", "missed periods", "missed %", "latency p50", "p99", "max",
                    "no command"]
    perf, timing = [], []
    for name, c in controllers.items():
        applied = ", ".join(k or "(none)" for k in sorted(c["applied_controllers"], key=lambda k: -c[
            "applied_controllers"][k]))
        J = [_fmt(p["J"], ".4g") for p in c["J_phases"]] + ["-"] * (n_phases - len(c["J_phases"]))
        perf.append([name, applied] + J + [
            _fmt(c["J_total"], ".4g"),
            _joined(c["gain_error"], lambda e: f"{100 * e:.3g}%"),
            _joined(c["stable"], lambda s: "yes" if s else "NO"),
            _joined(c["detection_delay_s"], lambda d: f"{d:.3f} s"),
            _joined(c["convergence_time_s"], lambda d: f"{d:.2f} s")])
        lat = c["latency_ms"]
        timing.append([name, str(c["samples"]), str(c["missing_samples"]), str(c["missed_periods"]),
                       _fmt(c.get("missed_pct"), ".2f", " %"), _fmt(lat["p50"], ".3f", " ms"), _fmt(lat["p99"], ".3f", " ms"), _fmt(lat["max"], ".3f", " ms"),
                       str(lat["missing"])])
    return (perf_heads, perf), (timing_heads, timing)


def _plain(heads: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in [heads] + rows) for i in range(len(heads))]
    lines = [heads] + [["-" * w for w in widths]] + rows
    return "\n".join("  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip() for r in lines)


def _markdown(heads: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(heads) + " |", "|" + "|".join("---" for _ in heads) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def _joined(values: list, fmt) -> str:
    return " / ".join("-" if v is None else fmt(v) for v in values) or "-"


def _fmt(value, spec: str, unit: str = "") -> str:
    return "-" if value is None or not np.isfinite(value) else f"{value:{spec}}{unit}"


def _pct(values: np.ndarray, q: float) -> float | None:
    return float(np.percentile(values, q)) if values.size else None


# ---------------------------------------------------------------------------------- helpers
def _name_runs(runs: list[PlantRun]) -> None:
    """Plant names: the namespace (``gpi``), ``<bag>:<namespace>`` when it is not unique."""
    by_ns = Counter(r.namespace for r in runs)
    for run in runs:
        short = run.namespace.strip("/") or "/"
        run.name = f"{run.bag.name}:{run.namespace}" if by_ns[run.namespace] > 1 else short
        run.trajectory.name = run.name


def _namespace(topic: str) -> str:
    return topic.rsplit("/", 1)[0] or "/"


def _join(ns: str, leaf: str) -> str:
    return f"{ns.rstrip('/')}/{leaf}"


def _seconds(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def build_parser() -> argparse.ArgumentParser:
    """Arguments of ``gpi-ros analyze``."""
    parser = argparse.ArgumentParser(prog="gpi-ros analyze", description="Figures of merit (J per phase, gain error, "
                                     "detection delay, stability, latency) and figures of recorded runs.")
    parser.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 folders (MCAP or sqlite3)")
    parser.add_argument("--out", "-o", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``gpi-ros analyze BAG [BAG ...] --out DIR``; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        summary = analyze([Path(b) for b in args.bags], Path(args.out))
    except GpiRosError as exc:  # BagError and AnalysisError included
        print(f"gpi-ros analyze: error: {exc}", file=sys.stderr)
        return 2
    for line in missed_warnings(summary):
        print(line, file=sys.stderr)
    if not args.quiet:
        print(format_tables(summary))
        for name, block in summary["controllers"].items():  # losses, late starts: never silent
            for text in block["warnings"]:
                print(f"warning: {name}: {text}", file=sys.stderr)
        print(f"wrote {Path(args.out) / 'summary.json'}, summary.md, " + ", ".join(summary["figures"]),
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
