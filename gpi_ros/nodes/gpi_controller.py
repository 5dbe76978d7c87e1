"""``gpi_controller``: the learning controller node.

Wraps the core learner chosen by ``learner.type``: ``gpi`` (:class:`gpi_ros.core.gpi.GpiLearner`,
needs ``B``), ``offpolicy`` (:class:`gpi_ros.core.offpolicy.OffPolicyLearner`, needs
neither ``A`` nor ``B``; it adds its probing signal to the command) or ``adaptive_lqr``
(:class:`gpi_ros.core.adaptive_lqr.AdaptiveLqr`, the certainty-equivalence competitor:
``learner.model`` AB knows nothing, A knows ``B`` = ``model.b``).

Subscribes ``state`` (PlantState); publishes ``command`` (ForceCommand, one per state
sample — after a stall, one for the newest of the samples that queued up, all of which the
learner still gets — ``source`` = parameter ``name``) and ``gpi_status`` (GpiStatus, at every
learner event and every ``status_period`` s of simulation time).

Learning while not selected: in ``robust`` mode the learner's regression rows carry
the off-policy correction ``∫ ∇φ B (u - μ)`` (known ``B``), so the samples stay
correct data whatever controller drove the plant, and the learner keeps learning
from the applied inputs. The ``paper`` mode's rows are only valid on-policy, so it
pauses (drops its window) while another controller's force is applied.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter

from gpi_ros.core.adaptive_lqr import AdaptiveLqrConfig
from gpi_ros.core.errors import ConfigError
from gpi_ros.core.events import LearnerEvent
from gpi_ros.core.gpi import GpiConfig
from gpi_ros.core.offpolicy import OffPolicyConfig
from gpi_ros.core.probing import ProbingConfig
from gpi_ros.core.scenario import LEARNER_TYPES, make_adaptive_lqr, make_gpi_learner, make_offpolicy_learner
from gpi_ros.nodes import cdr
from gpi_ros.nodes.backlog import StateBacklog
from gpi_ros.nodes.publish import create_command_publisher
from gpi_ros.nodes.common import (declare_state_qos, declare_stream_qos, STATUS_QOS, accepted, declare, declare_cost, flat_matrix,
                                  rejected, spin)
from gpi_ros_interfaces.msg import GpiStatus, PlantState

FLAG_STATE_RESET = PlantState.FLAG_STATE_RESET
FLAG_LOCKSTEP = PlantState.FLAG_LOCKSTEP
_DEFAULTS = GpiConfig()
LEARNER_PARAMS = {
    "T": (0.0, "window length T (s): weights re-fitted every T (paper 6.6); 0: T = n * 0.05 s (paper mode 6.6)"),
    "n": (0, "sub-intervals per window, >= L = n_x(n_x+1)/2; 0: max(30, 3 L) (paper mode 30)"),
    "delta1": (_DEFAULTS.delta1, "halt threshold (paper 1e-10; robust: normalized)"),
    "delta2": (0.0, "restart threshold (robust: normalized per sub-interval); 0: 0.05 robust, 1 paper mode"),
    "mode": (_DEFAULTS.mode, "paper (literal sec. 4.3) or robust (docs/algorithm.md)"),
    "sweeps": (_DEFAULTS.sweeps, "robust: policy-improvement sweeps per window"),
    "sweep_tol": (_DEFAULTS.sweep_tol, "robust: relative weight change that ends the sweeps"),
    "cond_max": (_DEFAULTS.cond_max, "robust: largest accepted cond(Phi)"),
    "detect_consecutive": (_DEFAULTS.detect_consecutive, "robust: sub-intervals above delta2 that mean a change"),
    "detect_rise": (_DEFAULTS.detect_rise, "robust: a residual this many times its own level also means a change "
                                           "(0 = delta2 only, the paper's rule)"),
    "noise_floor": (_DEFAULTS.noise_floor, "robust: absolute cost added to the detection normalizer"),
    "min_window_cost": (_DEFAULTS.min_window_cost, "robust: smallest accepted window cost"),
    "memory": (_DEFAULTS.memory, "robust: windows of rows used by each fit"),
    "anchored": (_DEFAULTS.anchored, "robust: fit on rows anchored at the window start"),
    "noise_sigmas": (_DEFAULTS.noise_sigmas, "robust: noise spreads added to the detection normalizer"),
    "filter_tau": (_DEFAULTS.filter_tau, "robust: data prefilter time constant (s), 0 = off"),
    "gain_growth_max": (_DEFAULTS.gain_growth_max, "robust: largest accepted gain growth of an update"),
    "monotone_tol": (_DEFAULTS.monotone_tol, "robust: largest relative value rise between sweeps"),
    "eager": (_DEFAULTS.eager, "robust: fit at every sub-interval end until the first update after a (re)start"),
    "converge_tol": (_DEFAULTS.converge_tol, "robust: gain agreement of two updates that ends learning (probing off)"),
    "stall_windows": (_DEFAULTS.stall_windows, "robust: refused windows in a row before 'cannot learn' is said"),
}
_OFF = OffPolicyConfig()
OFFPOLICY_PARAMS = {
    "T": (0.0, "window length T (s); 0: T = n * 0.05 s"),
    "n": (0, "sub-intervals per window, >= L + m*n_x; 0: max(40, 3 (L + m*n_x))"),
    "iterations": (_OFF.iterations, "policy iterations per window"),
    "tol": (_OFF.tol, "relative gain change that ends the iterations"),
    "cond_max": (_OFF.cond_max, "largest accepted condition number (rank condition)"),
    "delta2": (_OFF.delta2, "change detection threshold (normalized per sub-interval)"),
    "detect_consecutive": (_OFF.detect_consecutive, "sub-intervals above delta2 that mean a change"),
    "detect_rise": (_OFF.detect_rise, "a residual this many times its own level also means a change (0 = delta2 only)"),
    "noise_floor": (_OFF.noise_floor, "absolute cost added to the detection normalizer"),
    "memory": (_OFF.memory, "windows of rows used by each fit"),
    "monotone_tol": (_OFF.monotone_tol, "largest relative value rise between two policy iterations of a fit"),
    "excitation_min": (_OFF.excitation_min, "smallest off-policy input energy ratio of a fitted window"),
    "noise_sigmas": (_OFF.noise_sigmas, "noise spreads added to the detection normalizer"),
    "filter_tau": (_OFF.filter_tau, "data prefilter time constant (s), 0 = off"),
    "eager": (_OFF.eager, "fit at every sub-interval end until the first update after a (re)start"),
    "converge_tol": (_OFF.converge_tol, "gain agreement of two updates that ends learning (probing off)"),
    "stall_windows": (_OFF.stall_windows, "refused windows in a row before 'cannot learn' is said"),
}
_ADAPTIVE = AdaptiveLqrConfig()
ADAPTIVE_PARAMS = {
    "T": (_ADAPTIVE.T, "decision period (s): CARE on the estimate every T"),
    "n": (_ADAPTIVE.n, "identification rows (sub-intervals) per decision period"),
    "forgetting": (_ADAPTIVE.forgetting, "forgetting time constant (s) of old rows, 0 = none"),
    "cond_max": (_ADAPTIVE.cond_max, "largest accepted condition number of the normalized regressor"),
    "tol": (_ADAPTIVE.tol, "relative gain change below which a decision is not reported"),
    "delta2": (_ADAPTIVE.delta2, "change detection threshold on the normalized prediction error"),
    "detect_consecutive": (_ADAPTIVE.detect_consecutive, "sub-intervals above delta2 that mean a change"),
    "detect_rise": (_ADAPTIVE.detect_rise, "a prediction error this many times its own level also means a change "
                                           "(0, the default here: delta2 only)"),
    "noise_floor": (_ADAPTIVE.noise_floor, "added to the detection normalizer |dx|"),
}
_PROBE = ProbingConfig()
PROBING_PARAMS = {name: (getattr(_PROBE, name), f"probing: {name}") for name in ProbingConfig.__dataclass_fields__}
#: ``learner.probing.duration`` below 0 (the default): unset, the learner's rule (core: None)
PROBING_PARAMS["duration"] = (-1.0, "probing: s after each restart (when: restart), or the cap per learning episode "
                              "(auto; 0 = no cap); < 0: the default rule (auto: max(30 s, 4 T), restart: 30 s)")


class GpiControllerNode(Node):
    """Feeds every state sample to the learner and answers it with the learner's policy."""

    def __init__(self, **node_options) -> None:
        """``node_options`` go to ``rclpy.node.Node`` (e.g. ``namespace``, ``cli_args`` when composed)."""
        super().__init__("gpi_controller", **node_options)
        self.name = declare(self, "name", "gpi", "controller name: ForceCommand.source", read_only=True)
        n = declare(self, "model.n", 4, "state dimension", read_only=True)
        m = declare(self, "model.m", 1, "input dimension", read_only=True)
        # the paper's B is the default for its plant only: for any other n, m gpi (and adaptive_lqr model A)
        # need model.b given; offpolicy and adaptive_lqr model AB do not use it
        b = declare(self, "model.b", [0.0, 0.0, 0.0, 1.0] if (n, m) == (4, 1) else Parameter.Type.DOUBLE_ARRAY,
                    "input matrix B, n*m row-major (the only model knowledge GPI needs; default: the paper's "
                    "[0, 0, 0, 1] for n = 4, m = 1, else required by gpi and adaptive_lqr model A)", read_only=True)
        self.B = flat_matrix(b, "model.b", n, m) if b else None
        self.Q, self.R = declare_cost(self, n, m)
        self.n, self.m = n, m
        self.learner_type = declare(self, "learner.type", "gpi", "gpi (needs B), offpolicy (needs neither A nor B) "
                                    "or adaptive_lqr (RLS identification + CARE)", read_only=True)
        if self.learner_type not in LEARNER_TYPES:
            raise ConfigError("learner.type", f"expected one of {', '.join(LEARNER_TYPES)}, got {self.learner_type!r}")
        W0 = declare(self, "W0", Parameter.Type.DOUBLE_ARRAY,
                     "gpi: initial weights W0 (eq. 35), L values; default: from initial_gain")
        gain0 = declare(self, "initial_gain", [0.0] * (n - 1) + [4.0] if m == 1 else [0.0] * (m * n),
                        "stabilizing initial gain K0 (m*n row-major); default: the damping law u = -4 x_n "
                        "(eq. 36); gpi uses W0 instead when given")
        self.options: dict = {"W0": W0 or None, "initial_gain": flat_matrix(gain0, "initial_gain", m, n)}
        if self.learner_type == "gpi":
            if W0:
                self.options["initial_gain"] = None
            self._learner_params = LEARNER_PARAMS
            probing_defaults = GpiConfig().probing
        elif self.learner_type == "adaptive_lqr":
            self.options["model"] = declare(self, "learner.model", _ADAPTIVE.model, "adaptive_lqr: AB (identify A "
                                            "and B) or A (B = model.b known)", read_only=True)
            self._learner_params = ADAPTIVE_PARAMS
            probing_defaults = AdaptiveLqrConfig(model=self.options["model"]).validated().probing
        else:
            self._learner_params = OFFPOLICY_PARAMS
            probing_defaults = OffPolicyConfig().probing
        self.options["probing"] = {key: declare(self, f"learner.probing.{key}", default if getattr(
                                       probing_defaults, key) is None else getattr(probing_defaults, key), text)
                                   for key, (default, text) in PROBING_PARAMS.items()}  # (None: the rule)
        for key, (default, text) in self._learner_params.items():
            self.options[key] = declare(self, f"learner.{key}", default, text)
        self.status_period = declare(self, "status_period", 1.0, "simulation seconds between periodic gpi_status")
        self.honor_reset = declare(self, "honor_state_reset", True,
                                   "drop the learning window when the plant reports a state reset (a jump is "
                                   "not dynamics)")
        self.learner = self._make_learner(self.options)
        self.weights_file = declare(self, "weights_file", "", "gpi: file (JSON) the weights are saved to after every "
                                    "accepted update; '' = none", read_only=True)
        self.resume = declare(self, "resume", False, "gpi: start from the weights in weights_file (if it exists) "
                              "instead of W0; restarts still go back to W0", read_only=True)
        if self.resume and self.weights_file and os.path.exists(self.weights_file):
            saved = load_weights(self.weights_file)
            self.learner.resume(saved)
            self.get_logger().info(f"resumed from {self.weights_file}: K = {self.learner.gain.tolist()}")

        qos = declare_stream_qos(self)
        # a refusal loses one command; a reader matching late gets the newest one again
        self.command_out = create_command_publisher(self, qos)
        self.command_pub = self.command_out.publisher
        self.status_pub = self.create_publisher(GpiStatus, "gpi_status", STATUS_QOS)
        # raw CDR both ways (gpi_ros.nodes.cdr): no rosidl conversion per sample
        state_sub = self.create_subscription(PlantState, "state", self._on_state, declare_state_qos(self, qos), raw=True)
        self.backlog = StateBacklog(state_sub)  # behind the plant: learn from every sample, answer the newest
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._last_seq = -1
        self._next_status = 0.0
        self._paused = False
        self.received = 0  # samples the learner got, and the seq ranges between them it never got
        self.first_seq = -1
        self.not_received: list[tuple[int, int]] = []
        self._last_msg: cdr.StateView | None = None  # the newest sample learned from
        self.bad_messages = 0
        self.answered_before_deciding = 0  # realtime: decision samples answered before the learner decided
        self.corrected = 0  # ... and of them, those whose first answer was followed by a corrected one
        self.get_logger().info(f"gpi_controller {self.name!r}: {self.learner_type} learner, "
                               f"T={self.learner.config.T:g} n={self.learner.config.n}, probing "
                               f"{self.learner.config.probing.kind} ({self.learner.config.probing.when})")

    def _make_learner(self, options: dict):
        probing = dict(options.get("probing") or {})
        if probing.get("duration") is not None and probing["duration"] < 0:  # the parameter's "unset"
            probing["duration"] = None
        options = dict(options, probing=probing)
        if self.learner_type == "gpi":
            if self.B is None:
                raise ConfigError("model.b", f"required for learner.type gpi with model.n = {self.n}, model.m = "
                                  f"{self.m}: the input matrix B, {self.n * self.m} values row-major")
            return make_gpi_learner(options, self.B, self.Q, self.R)
        if self.learner_type == "adaptive_lqr":
            if self.B is None and options.get("model") == "A":
                raise ConfigError("model.b", f"required for adaptive_lqr model A with model.n = {self.n}, model.m = "
                                  f"{self.m}: the input matrix B, {self.n * self.m} values row-major")
            return make_adaptive_lqr(options, self.n, self.m, self.Q, self.R, self.B)
        return make_offpolicy_learner(options, self.n, self.m, self.Q, self.R)

    # -------------------------------------------------------------- control
    def _on_state(self, data: bytes) -> None:
        """Every sample goes to the learner, in order; the newest one is answered, as early as it can be.

        - A sample that cannot change the policy (inside a sub-interval, the learner's
          ``policy_fixed_at``: 29 of 30 samples and more) is answered first and learned from after
          the command is out. The command is the one the offline runner's order gives.
        - A sample that may change it (a sub-interval or window end, a state reset, the first
          sample) from a lockstep plant (``FLAG_LOCKSTEP``: it steps on the first answer) is
          learned from first, then answered: the offline runner's order, so lockstep equals
          ``gpi-ros sim``. From a realtime plant it is answered at once with the current policy,
          then learned from, and when the decision changed the command for it, the corrected
          command follows for the same sample (counted in ``corrected``): the plant steps with
          the newest command it holds at its tick, so a decision that ends in time drives this
          period as offline, and one that does not costs one period of the previous policy
          instead of a missed period (the learner still integrates the force actually applied).
        - Behind the plant (samples queued after a stall): the newest is answered at once with the
          current policy and the backlog is learned from in one batch after it
          (``observe_batch``: the same data, a fraction of the per-sample cost), so that one
          stall does not become a cascade of late periods.

        A realtime plant takes the command from its subscription at its next tick even while this
        callback is still learning (:meth:`plant_sim.plant_node.PlantSimNode._take_commands`).
        """
        samples = self.backlog.take(data)
        msgs = [msg for msg in map(self._accept, samples) if msg is not None]
        if not msgs:
            return
        newest = msgs[-1]
        if len(msgs) > 1 or self._policy_fixed_at(newest):
            self._answer(newest)
            events = self._learn(msgs)
        elif newest.flags & FLAG_LOCKSTEP:
            events = self._learn(msgs)
            self._answer(newest)
        else:
            u_first = self._answer(newest)
            self.answered_before_deciding += 1
            events = self._learn(msgs)
            u = self.learner.act(newest.t, newest.x)
            if not np.array_equal(u, u_first):
                self._publish_command(newest, u)
                self.corrected += 1
        self._announce(events)
        self.backlog.warn(self.get_logger(), self.name, samples)

    def _policy_fixed_at(self, msg: cdr.StateView) -> bool:
        """Whether learning from ``msg`` cannot change the command for it (see :meth:`_on_state`)."""
        if self._resets(msg) or self._pauses(msg):
            return False
        fixed = getattr(self.learner, "policy_fixed_at", None)
        return bool(fixed is not None and fixed(msg.t))

    def _resets(self, msg: cdr.StateView) -> bool:
        """The plant reset its state at ``msg`` (a jump is not dynamics: the window is dropped)."""
        return bool(self.honor_reset and msg.flags & FLAG_STATE_RESET)

    def _pauses(self, msg: cdr.StateView) -> bool:
        """Paper mode and another controller's force at ``msg`` (its rows are only valid on-policy)."""
        return self._paper_mode and msg.seq > 0 and msg.controller != self.name

    def _accept(self, data: bytes) -> cdr.StateView | None:
        """Decode and check one sample; None (counted in ``bad_messages``) if it cannot be used."""
        msg = cdr.read_state(data, self.get_logger())
        if msg is None:
            self.bad_messages += 1
            return None
        if msg.seq <= self._last_seq:
            return None  # duplicate or stale sample
        x, u = msg.x, msg.u_applied
        if x.shape != (self.n,) or u.shape != (self.m,) or not (np.isfinite(x).all() and np.isfinite(u).all()):
            self.bad_messages += 1
            self.get_logger().warning(
                f"ignored state seq {msg.seq}: expected {self.n} finite states and {self.m} finite inputs, "
                f"got {x.shape[0]} and {u.shape[0]} (finite: {bool(np.all(np.isfinite(x)))})",
                throttle_duration_sec=1.0)
            return None
        if self._last_seq >= 0 and msg.seq > self._last_seq + 1:
            self.not_received.append((self._last_seq + 1, msg.seq - 1))  # seqs the learner never got
        elif self._last_seq < 0:
            self.first_seq = msg.seq
        self._last_seq = msg.seq
        self.received += 1
        return msg

    def _answer(self, msg: cdr.StateView) -> np.ndarray:
        """Send the policy's command for ``msg``, eq. (14); returns it."""
        u_next = self.learner.act(msg.t, msg.x)
        self._publish_command(msg, u_next)
        return u_next

    def _publish_command(self, msg: cdr.StateView, u: np.ndarray) -> None:
        self.command_out.publish(cdr.encode_command(msg.stamp, msg.seq, u.tolist(), self.name), msg.seq)

    def _learn(self, msgs: list[cdr.StateView]) -> list[tuple[cdr.StateView, LearnerEvent]]:
        """Feed consecutive samples to the learner; its events, each with the sample it came from.

        Runs of plain samples go to ``observe_batch`` together; a state reset and a force applied
        by another controller (paper mode: on-policy rows only, so learning pauses) are handled
        per sample, as the offline runner does.
        """
        out: list[tuple[cdr.StateView, LearnerEvent]] = []
        run: list[cdr.StateView] = []

        def feed() -> None:
            if not run:
                return
            if len(run) == 1:
                events = self.learner.observe(run[0].t, run[0].x, run[0].u_applied)
            else:
                events = self.learner.observe_batch(np.array([m.t for m in run]), np.array([m.x for m in run]),
                                                     np.array([m.u_applied for m in run]))
            if events:
                at = {m.t: m for m in run}
                out.extend((at.get(event.t, run[-1]), event) for event in events)
            run.clear()

        for msg in msgs:
            if self._resets(msg):
                feed()
                out.extend((msg, event) for event in self.learner.notify_state_reset(msg.t))
            if self._pauses(msg):
                feed()
                if not self._paused:
                    self._paused = True
                    out.append((msg, self.learner.interrupt(msg.t, f"paused: force applied by "
                                                                   f"{msg.controller or 'nobody'}")))
                continue
            self._paused = False
            run.append(msg)
        feed()
        self._last_msg = msgs[-1]
        return out

    def _announce(self, events: list[tuple[cdr.StateView, LearnerEvent]]) -> None:
        """The learner's events on gpi_status (and in the log when the learner is stalled), then the
        periodic status when it is due; called after the command is out."""
        for msg, event in events:
            if event.kind == GpiStatus.EVENT_STALLED:  # said once per learning episode by the learner
                self.get_logger().warning(f"{self.name}: {event.reason}")
            if event.kind == "update" and self.weights_file and self.learner_type == "gpi":
                save_weights(self.weights_file, event)  # saved before it is announced
            self._publish_status(msg, event.kind, event)
        if self._last_msg is not None and self._last_msg.t >= self._next_status:
            self._next_status = self._last_msg.t + self.status_period
            self._publish_status(self._last_msg, GpiStatus.EVENT_STATUS, None)

    @property
    def _paper_mode(self) -> bool:
        return getattr(self.learner.config, "mode", "") == "paper"

    def reception(self) -> str:
        """What the learner received: the line the controller logs when it shuts down
        (:func:`gpi_ros.netfaults.read_reception` parses it)."""
        if not self.received:
            return f"{self.name}: learned from 0 state samples"
        ranges = f": {self.not_received[:8]}" if self.not_received else ""
        return (f"{self.name}: learned from {self.received} state samples (seq {self.first_seq}-{self._last_seq}); "
                f"never received {len(self.not_received)} seq range(s){ranges}")

    def destroy_node(self) -> None:
        if hasattr(self, "backlog"):  # (not when the constructor failed: its error is what the user must see)
            self.get_logger().info(self.reception())
            if self.answered_before_deciding:
                self.get_logger().info(f"{self.name}: {self.answered_before_deciding} decision samples of the realtime "
                                       f"plant answered before deciding, {self.corrected} of them corrected after")
            self.backlog.report(self.get_logger(), self.name)
            if self.command_out.refused:
                self.get_logger().warning(f"{self.name}: {self.command_out.report()}")
        super().destroy_node()

    def _publish_status(self, state: cdr.StateView, kind: str, event: LearnerEvent | None) -> None:
        status = GpiStatus()
        status.header.stamp.sec, status.header.stamp.nanosec = state.stamp
        status.source = self.name
        status.iteration = self.learner.iteration
        status.event = kind
        status.reason = "" if event is None else event.reason
        status.residual = math.nan if event is None else float(event.residual)
        status.residual_normalized = (float(self.learner.last_residual_normalized) if event is None
                                      else float(event.residual_normalized))
        status.cond_phi = math.nan if event is None else float(event.cond_phi)
        status.weights = self.learner.weights.tolist()
        status.notice = self.learner.stalled_reason
        status.probing = bool(self.learner.probing_active)
        gain = self.learner.policy_gain
        if gain is not None:
            status.gain = gain.ravel().tolist()
            status.gain_rows, status.gain_cols = gain.shape
        self.status_pub.publish(status)

    # ----------------------------------------------------------- parameters
    def _on_set_parameters(self, params):
        """Validate learner parameters together; a valid change restarts the learner from W0."""
        options = dict(self.options)
        options["probing"] = dict(options.get("probing") or {})
        changed = False
        for p in params:
            if p.name.startswith("learner.probing."):
                options["probing"][p.name.split(".", 2)[2]] = p.value
                changed = True
            elif p.name.startswith("learner."):
                key = p.name.split(".", 1)[1]
                if key in self._learner_params:
                    options[key] = p.value
                    changed = True
            elif p.name == "W0":
                options["W0"] = list(p.value) or None
                changed = True
            elif p.name == "status_period":
                if not (isinstance(p.value, float) and p.value > 0):
                    return rejected(f"status_period: expected a positive number of seconds, got {p.value!r}")
        try:
            learner = self._make_learner(options)
        except (ConfigError, TypeError) as exc:
            return rejected(f"learner.{exc}" if isinstance(exc, ConfigError) and exc.field.split(".")[0] in
                            self._learner_params else str(exc))
        if changed:
            self.options, self.learner = options, learner
            self._paused = False
            self.get_logger().info("learner parameters changed: learner restarted from W0")
        for p in params:
            if p.name == "status_period":
                self.status_period = p.value
        return accepted()


def save_weights(path: str, event: LearnerEvent) -> None:
    """Write the weights of an update atomically (a crash never leaves a half-written file)."""
    tmp = f"{path}.tmp"
    with open(tmp, "w") as out:
        json.dump({"t": event.t, "iteration": event.iteration, "weights": event.weights.tolist(),
                   "gain": None if event.gain is None else event.gain.tolist()}, out)
    os.replace(tmp, path)


def load_weights(path: str) -> np.ndarray:
    """Weights saved by :func:`save_weights`; raises ConfigError if the file is not such a file."""
    try:
        with open(path) as source:
            return np.asarray(json.load(source)["weights"], float)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError("weights_file", f"cannot read saved weights from {path}: {exc}") from None


def main(args=None) -> int:
    """``ros2 run gpi_ros gpi_controller`` / ``gpi-ros run gpi_controller``."""
    return spin(GpiControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
