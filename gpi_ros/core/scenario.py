"""Scenario files: the plant, the cost, events and the controllers to compare.

A scenario is a YAML mapping (``config/paper.yaml`` is the seed paper's section 5)::

    name: paper
    duration: 60.0            # s
    rate_hz: 1000.0           # control rate; the plant is stepped by an exact ZOH
    plant:
      type: mass_spring       # or: linear (with A, B), duffing_chain (mass_spring + cubic)
      masses: [1.0, 1.0]      # kg
      springs: [1.0, 1.0, 30.0]   # N/m: wall-m1, m1-m2, m2-wall
      actuated: [2]           # 1-based masses the force acts on
    cost: {Q: [1, 1, 1, 1], R: 1}  # a number (times I), a diagonal, or a full matrix
    x0: [0.1, 0.0, 0.0, 0.0]
    events:
      - {t: 30.0, set: {k3: 0.3}, reset_state: true}
      # - {t: 30.0, set: {k2: 0.5}, ramp: 10.0}   # drift linearly to k2 = 0.5 over 10 s
    sensor: {noise_std: 0.0, drop_rate: 0.0, seed: 0}   # optional measurement model
    controllers:
      gpi: {type: gpi, T: 6.6, n: 30, delta1: 1.0e-10, delta2: 1.0, W0: [0,0,0,0,0,0,0,0,0,4]}
      lqr: {type: lqr}        # designed for the plant as configured (before any event)
      damping: {type: linear, K: [[0, 0, 0, 4]]}
      ce: {type: adaptive_lqr, initial_gain: [[0, 0, 0, 4]]}   # RLS + CARE (model: AB or A)

Every field is validated; errors are :class:`ConfigError` naming the dotted field.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from plant_sim.models import DuffingChain, LinearPlant, MassSpringChain, Plant

from .adaptive_lqr import AdaptiveLqr, AdaptiveLqrConfig
from .basis import PolynomialBasis, QuadraticBasis, make_basis
from .controllers import Controller, LinearFeedback
from .errors import ConfigError
from .gpi import GpiConfig, GpiLearner, weights_from_gain
from .lqr import describe_modes, lqr, unstabilizable_modes
from .offpolicy import OffPolicyConfig, OffPolicyLearner
from .probing import ProbingConfig, probing_config
from .sensor import SensorModel
from .validation import as_matrix, as_vector, check_pd, check_psd, positive

CONTROLLER_TYPES = ("gpi", "offpolicy", "adaptive_lqr", "lqr", "linear")
_GPI_FIELDS = {f for f in GpiConfig.__dataclass_fields__}
_OFFPOLICY_FIELDS = {f for f in OffPolicyConfig.__dataclass_fields__}
_PROBING_FIELDS = {f for f in ProbingConfig.__dataclass_fields__}
_ADAPTIVE_FIELDS = {f for f in AdaptiveLqrConfig.__dataclass_fields__}
#: Step (s) of a drifting parameter's staircase (:class:`PlantEvent` with ``ramp``): 50 steps per second
RAMP_STEP = 0.02


@dataclass(frozen=True)
class PlantEvent:
    """At time ``t`` set plant parameters and optionally reset the state.

    With ``ramp > 0`` the parameters drift linearly from their values at ``t`` to ``set``
    over ``[t, t + ramp]`` instead of jumping, as a staircase of :data:`RAMP_STEP` s steps:
    ``p(τ) = p(t) + (set - p(t)) min(1, j·RAMP_STEP / ramp)`` on the ``j``-th step
    ``τ ∈ [t + j·RAMP_STEP, t + (j+1)·RAMP_STEP)`` (each step a plant with an exact ZOH; a
    new ZOH per control period would cost a matrix exponential per sample).
    """

    t: float
    set: dict[str, float]
    reset_state: bool = False
    x0: np.ndarray | None = None
    ramp: float = 0.0

    def ramp_steps(self, t: float) -> int:
        """Number ``j`` of the drift's step that contains time ``t`` (0 at the event)."""
        return max(0, math.floor((t - self.t) / RAMP_STEP + 1e-9))

    def parameters_at(self, start: Mapping[str, float], t: float) -> dict[str, float]:
        """The ramped parameters at time ``t`` from their values ``start`` at the event."""
        frac = 1.0 if self.ramp <= 0 else min(1.0, self.ramp_steps(t) * RAMP_STEP / self.ramp)
        return {k: start[k] + (v - start[k]) * frac for k, v in self.set.items()}


@dataclass(frozen=True)
class ControllerSpec:
    """A controller entry of the scenario (``type`` plus its validated options)."""

    name: str
    type: str
    options: dict[str, Any]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Build one with :func:`load_scenario` or :func:`parse_scenario`."""

    name: str
    duration: float
    rate_hz: float
    plant: Plant
    Q: np.ndarray
    R: np.ndarray
    x0: np.ndarray
    events: tuple[PlantEvent, ...]
    controllers: tuple[ControllerSpec, ...]
    plant_config: dict = field(default_factory=dict)
    sensor: SensorModel = field(default_factory=SensorModel)
    source: dict = field(default_factory=dict)

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return 1.0 / self.rate_hz

    @property
    def steps(self) -> int:
        """Number of control periods in the run."""
        return int(round(self.duration * self.rate_hz))

    def phase_plants(self) -> list[tuple[float, Plant]]:
        """``[(start_time, plant)]`` for each phase between events.

        A ramp event makes two phases: the drift ``[t, t + ramp)`` (reported with the plant
        it drifts to) and the constant plant after it, from ``t + ramp``.
        """
        return [(start, plant) for start, plant, _ in self.phase_kinds()]

    def phase_kinds(self) -> list[tuple[float, Plant, str]]:
        """``[(start_time, plant, kind)]``; ``kind`` is how the phase begins: ``"initial"``,
        ``"step"`` (parameters jump), ``"ramp"`` (they start drifting) or ``"after_ramp"``
        (the drift has ended: no change at its start)."""
        phases = [(0.0, self.plant, "initial")]
        for event in self.events:
            plant = phases[-1][1].with_parameters(event.set)
            if event.ramp > 0:
                phases += [(event.t, plant, "ramp"), (event.t + event.ramp, plant, "after_ramp")]
            else:
                phases.append((event.t, plant, "step"))
        return phases

    def controller(self, name: str) -> ControllerSpec:
        """The controller spec called ``name``."""
        for spec in self.controllers:
            if spec.name == name:
                return spec
        raise ConfigError("controllers", f"no controller named {name!r}; have {', '.join(self.names())}")

    def names(self) -> list[str]:
        """Controller names in file order."""
        return [spec.name for spec in self.controllers]


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError("scenario", f"file not found: {path}") from None
    except yaml.YAMLError as exc:
        raise ConfigError("scenario", f"{path} is not valid YAML: {exc}") from None
    return parse_scenario(data)


def parse_scenario(data: Any) -> Scenario:
    """Validate a scenario given as a mapping (the parsed YAML)."""
    _mapping(data, "scenario")
    _keys(data, "", required={"plant", "x0", "duration", "rate_hz", "controllers"},
          optional={"name", "description", "cost", "events", "sensor"})
    duration = positive(data["duration"], "duration")
    rate_hz = positive(data["rate_hz"], "rate_hz")
    plant_config = dict(_mapping(data["plant"], "plant"))
    plant = build_plant(plant_config)
    n, m = plant.n, plant.m
    cost = _mapping(data.get("cost", {}), "cost")
    _keys(cost, "cost", required=set(), optional={"Q", "R"})
    Q = weight_matrix(cost.get("Q", 1.0), "cost.Q", n)
    R = weight_matrix(cost.get("R", 1.0), "cost.R", m)
    check_psd(Q, "cost.Q")
    check_pd(R, "cost.R")
    x0 = as_vector(data["x0"], "x0", n)
    events = _events(data.get("events") or [], plant, duration)
    for i, event in enumerate(events):  # (the simulators apply an event at the first sample at or after it)
        steps = event.t * rate_hz
        if abs(steps - round(steps)) > 1e-6:
            raise ConfigError(f"events[{i}].t", f"{event.t:g} s is not on the sample grid of rate_hz = {rate_hz:g} "
                              f"(period {1 / rate_hz:g} s): it would apply at t = {math.ceil(steps - 1e-6) / rate_hz:g}"
                              f" s; give a multiple of the period")
    _check_stabilizable(plant, plant_config, events)
    sensor_config = dict(_mapping(data.get("sensor") or {}, "sensor"))
    _keys(sensor_config, "sensor", required=set(), optional={"noise_std", "drop_rate", "seed"})
    sensor = SensorModel(**sensor_config)
    controllers = _controllers(data["controllers"], n, m)
    scenario = Scenario(name=str(data.get("name", "scenario")), duration=duration, rate_hz=rate_hz, plant=plant,
                        Q=Q, R=R, x0=x0, events=events, controllers=controllers, plant_config=plant_config,
                        sensor=sensor, source=dict(data))
    for spec in controllers:  # every matrix checked now, before any simulation
        _check_initial_policy(spec, build_controller(spec, scenario), plant)
    return scenario


#: controller types whose initial gain is the admissible policy their iterations start (and restart) from
LEARNER_TYPES = ("gpi", "offpolicy", "adaptive_lqr")


def _check_initial_policy(spec: ControllerSpec, controller: Controller, plant: Plant) -> None:
    """Refuse a learner whose initial policy ``u = -K0 x`` does not stabilize the nominal plant.

    Policy iteration (eq. 12-13; Vrabie & Lewis 2009) evaluates each policy by the cost it
    accrues, which is finite only for an admissible (stabilizing) one, and the learners fall
    back on ``K0`` after a detected change: a destabilizing ``K0`` is no starting point and no
    safe policy. Checked on the plant's model (its linearization at 0 for a nonlinear one) when
    the initial policy is linear.
    """
    model = plant.linearization()
    if spec.type not in LEARNER_TYPES or model is None or controller.policy_gain is None:
        return  # (a policy that is not linear, e.g. a polynomial basis's, is not checked either)
    A, B = model
    K0 = np.asarray(controller.policy_gain, float)
    growth = float(np.max(np.linalg.eigvals(A - B @ K0).real))
    if growth >= 0.0:
        field = "W0" if spec.options.get("W0") is not None else "initial_gain"
        raise ConfigError(f"controllers.{spec.name}.{field}",
                          f"the initial policy u = -K0 x, K0 = {np.array2string(K0, precision=4)}, does not "
                          f"stabilize the plant (max Re eig(A - B K0) = {growth:+.3g}): policy iteration needs an "
                          "admissible initial policy, and the learner falls back on it after a change; give a "
                          "stabilizing gain (a damping law such as the paper's u = -4 x2' where it applies)")


PLANT_TYPES = ("mass_spring", "linear", "duffing_chain")


def build_plant(config: Mapping[str, Any]) -> Plant:
    """Plant model from its scenario mapping (``type``: ``mass_spring``, ``linear`` or
    ``duffing_chain``: a mass-spring chain with cubic spring coefficients ``cubic``)."""
    kind = config.get("type")
    if kind == "mass_spring":
        _keys(config, "plant", required={"type", "masses", "springs"}, optional={"actuated"})
        return MassSpringChain(config["masses"], config["springs"], config.get("actuated"))
    if kind == "linear":
        _keys(config, "plant", required={"type", "A", "B"}, optional=set())
        return LinearPlant(config["A"], config["B"])
    if kind == "duffing_chain":
        _keys(config, "plant", required={"type", "masses", "springs", "cubic"}, optional={"actuated", "substeps"})
        return DuffingChain(config["masses"], config["springs"], config["cubic"], config.get("actuated"),
                            config.get("substeps", 1))
    raise ConfigError("plant.type", f"expected one of {', '.join(PLANT_TYPES)}, got {kind!r}")


def weight_matrix(value: Any, name: str, size: int) -> np.ndarray:
    """A cost weight: a number (times I), a list of ``size`` diagonal entries, or a full matrix."""
    depth = np.ndim(np.asarray(value, dtype=object))
    if depth == 0:
        return positive(value, name, allow_zero=True) * np.eye(size)
    if depth == 1:
        return np.diag(as_vector(value, name, size))
    return as_matrix(value, name, (size, size))


def build_controller(spec: ControllerSpec, scenario: Scenario) -> Controller:
    """Instantiate a controller for ``scenario`` from its spec (fresh state each call).

    A learner whose samples would all be data breaks at the scenario's rate (a control period
    longer than its ``max_gap``, by default the sub-interval ``T/n``) is refused: it would never
    learn, and say nothing but "data break" events."""
    controller = _build_controller(spec, scenario)
    max_gap = getattr(controller, "max_gap", None)
    period = 1.0 / scenario.rate_hz
    if max_gap is not None and period > max_gap * (1.0 + 1e-9):
        where = f"controllers.{spec.name}"
        if spec.options.get("max_gap") is not None:
            raise ConfigError(f"{where}.max_gap", f"{max_gap:g} s is shorter than one control period "
                              f"({period:g} s at rate_hz = {scenario.rate_hz:g}): every sample would break the window")
        T, n = controller.T, controller.n_sub
        raise ConfigError(f"{where}.T", f"sub-intervals of T/n = {T:g}/{n} = {T / n:g} s are shorter than one control "
                          f"period ({period:g} s at rate_hz = {scenario.rate_hz:g}): every sample would break the "
                          f"window and the learner would never learn; give T >= n / rate_hz = {n * period:g} s "
                          f"(or a higher rate)")
    return controller


def _build_controller(spec: ControllerSpec, scenario: Scenario) -> Controller:
    opts = spec.options
    where = f"controllers.{spec.name}"
    if spec.type == "linear":
        return LinearFeedback(as_matrix(opts["K"], f"{where}.K", (scenario.plant.m, scenario.plant.n)))
    nominal = scenario.plant.linearization()
    if spec.type == "lqr":
        if nominal is None:
            raise ConfigError(f"{where}.type", "lqr needs a linear plant model")
        Q = weight_matrix(opts["Q"], f"{where}.Q", scenario.plant.n) if "Q" in opts else scenario.Q
        R = weight_matrix(opts["R"], f"{where}.R", scenario.plant.m) if "R" in opts else scenario.R
        try:
            return LinearFeedback(lqr(nominal[0], nominal[1], Q, R).K)
        except ConfigError as exc:
            raise exc.under(where) from None
    if spec.type == "offpolicy":  # knows neither A nor B
        try:
            return make_offpolicy_learner(opts, scenario.plant.n, scenario.plant.m, scenario.Q, scenario.R)
        except ConfigError as exc:
            raise exc.under(where) from None
    if spec.type == "adaptive_lqr":  # model AB: knows nothing; model A: knows B like GPI
        B = as_matrix(opts["B"], f"{where}.B", (scenario.plant.n, scenario.plant.m)) if "B" in opts else (
            None if nominal is None else nominal[1])
        try:
            return make_adaptive_lqr(opts, scenario.plant.n, scenario.plant.m, scenario.Q, scenario.R, B)
        except ConfigError as exc:
            raise exc.under(where) from None
    # gpi: the learner knows B (the paper's assumption) but never A
    B = as_matrix(opts["B"], f"{where}.B", (scenario.plant.n, scenario.plant.m)) if "B" in opts else nominal[1]
    try:
        return make_gpi_learner(opts, B, scenario.Q, scenario.R)
    except ConfigError as exc:
        raise exc.under(where) from None


def make_gpi_learner(options: Mapping[str, Any], B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> GpiLearner:
    """A GPI learner from option values (scenario entry or node parameters).

    ``options`` holds :class:`GpiConfig` fields plus ``W0`` (weights) or
    ``initial_gain`` (``K0``, shape ``(m, n)``) and ``basis`` (:func:`~gpi_ros.core.basis.make_basis`:
    ``quadratic`` by default, or ``{type: polynomial, degrees: [2, 4]}`` for a nonlinear plant,
    whose ``initial_gain`` sets the quadratic part); other keys are ignored.
    """
    basis = make_basis(options.get("basis"), B.shape[0])
    config = GpiConfig(**{k: v for k, v in options.items() if k in _GPI_FIELDS})
    if options.get("W0") is not None and len(options["W0"]):
        W0 = as_vector(options["W0"], "W0", basis.L)
    elif options.get("initial_gain") is not None:
        if isinstance(basis, PolynomialBasis):
            W0 = basis.from_quadratic(weights_from_gain(QuadraticBasis(basis.n), B, R, options["initial_gain"]))
        else:
            W0 = weights_from_gain(basis, B, R, options["initial_gain"])
    else:
        raise ConfigError("W0", "give W0 (weights) or initial_gain (K0)")
    return GpiLearner(basis, B, Q, R, W0, config)


def make_offpolicy_learner(options: Mapping[str, Any], n: int, m: int, Q: np.ndarray,
                           R: np.ndarray) -> OffPolicyLearner:
    """An off-policy learner from option values: :class:`OffPolicyConfig` fields, ``probing``
    (a mapping of :class:`ProbingConfig` fields) and ``initial_gain`` (``K0``, shape ``(m, n)``)."""
    config = OffPolicyConfig(**{k: v for k, v in options.items() if k in _OFFPOLICY_FIELDS and k != "probing"},
                             probing=probing_config(options.get("probing") or None))
    if options.get("initial_gain") is None:
        raise ConfigError("initial_gain", "required: a stabilizing K0 (m x n), e.g. [[0, 0, 0, 4]]")
    return OffPolicyLearner(n, m, Q, R, as_matrix(options["initial_gain"], "initial_gain", (m, n)), config)


def make_adaptive_lqr(options: Mapping[str, Any], n: int, m: int, Q: np.ndarray, R: np.ndarray,
                      B: np.ndarray | None) -> AdaptiveLqr:
    """An adaptive LQR from option values: :class:`AdaptiveLqrConfig` fields, ``probing`` (a
    mapping of :class:`ProbingConfig` fields), ``initial_gain`` (the safe ``K0``) and the known
    ``B`` (used by ``model: A`` only)."""
    probing = options.get("probing")
    if probing is not None:
        probing = dict(_mapping(probing, "probing"))
        unknown = sorted(set(probing) - _PROBING_FIELDS)
        if unknown:
            raise ConfigError(f"probing.{unknown[0]}", f"unknown field; allowed: {', '.join(sorted(_PROBING_FIELDS))}")
        # a mapping: AdaptiveLqrConfig fills what it leaves out from its own (restart) probing
    config = AdaptiveLqrConfig(**{k: v for k, v in options.items() if k in _ADAPTIVE_FIELDS and k != "probing"},
                               probing=probing)
    if options.get("initial_gain") is None:
        raise ConfigError("initial_gain", "required: a stabilizing K0 (m x n), e.g. [[0, 0, 0, 4]]")
    return AdaptiveLqr(n, m, Q, R, as_matrix(options["initial_gain"], "initial_gain", (m, n)), B, config)


# ----------------------------------------------------------------- helpers
def _mapping(value: Any, name: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(name, f"expected a mapping, got {type(value).__name__}")
    return value


def _keys(mapping: Mapping[str, Any], where: str, required: set[str], optional: set[str]) -> None:
    prefix = f"{where}." if where else ""
    unknown = sorted(set(mapping) - required - optional)
    if unknown:  # first: a misspelt field would otherwise be reported as the required one missing
        allowed = ", ".join(sorted(required | optional))
        close = difflib.get_close_matches(str(unknown[0]), sorted(required | optional), n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise ConfigError(f"{prefix}{unknown[0]}", f"unknown field{hint}; allowed: {allowed}")
    missing = sorted(required - set(mapping))
    if missing:
        raise ConfigError(f"{prefix}{missing[0]}", "required field is missing")


def _check_stabilizable(plant: Plant, config: Mapping[str, Any], events: tuple[PlantEvent, ...]) -> None:
    """Refuse a plant (or the plant an event leaves) whose linear model has a mode no input can
    reach and that is not asymptotically stable (:func:`~gpi_ros.core.lqr.unstabilizable_modes`):
    no controller stabilizes it, and a learner would only report refused windows.
    A nonlinear plant (no linear model) is not checked."""
    field = "plant.actuated" if config.get("type") == "mass_spring" else "plant.B"
    current, where = plant, field
    for i in range(len(events) + 1):
        if i > 0:
            current, where = current.with_parameters(events[i - 1].set), f"events[{i - 1}].set"
        model = current.linearization()
        if model is None:
            return
        stuck = unstabilizable_modes(*model)
        if stuck.size:
            hint = ("choose an actuated mass that every mode moves (a symmetric chain driven at its centre "
                    "cannot damp its antisymmetric modes)" if where == "plant.actuated" else
                    "the input must reach every mode that is not already damped" if where == "plant.B" else
                    "after this change the input no longer reaches every mode (a mass cut off by a spring "
                    "set to 0?)")
            raise ConfigError(where, f"the plant is not stabilizable: its mode(s) at {describe_modes(stuck)} cannot "
                                     f"be moved by the input (PBH test), so no controller, learned or designed, "
                                     f"stabilizes it; {hint}")


def _events(items: Any, plant: Plant, duration: float) -> tuple[PlantEvent, ...]:
    if not isinstance(items, list):
        raise ConfigError("events", f"expected a list, got {type(items).__name__}")
    events = []
    current = plant
    last_t = 0.0
    for i, item in enumerate(items):
        where = f"events[{i}]"
        _mapping(item, where)
        _keys(item, where, required={"t"}, optional={"set", "reset_state", "x0", "ramp"})
        t = positive(item["t"], f"{where}.t")
        if t <= last_t and i > 0 or t >= duration:
            raise ConfigError(f"{where}.t", f"expected increasing times inside (0, duration = {duration:g}) "
                              f"after the previous event (and its ramp), got {t:g}")
        updates = dict(_mapping(item.get("set") or {}, f"{where}.set"))
        ramp = positive(item.get("ramp", 0.0), f"{where}.ramp", allow_zero=True)
        if ramp > 0:
            missing = sorted(set(updates) - set(current.parameters))
            if missing or not updates:
                raise ConfigError(f"{where}.ramp", "a ramp needs named plant parameters to drift "
                                  f"({', '.join(current.parameters) or 'this plant has none'}), got "
                                  f"{', '.join(missing) or 'no set'}")
            if abs(ramp / RAMP_STEP - round(ramp / RAMP_STEP)) > 1e-6:
                raise ConfigError(f"{where}.ramp", f"expected a multiple of the drift's step {RAMP_STEP:g} s, "
                                  f"got {ramp:g}")
            if t + ramp >= duration:
                raise ConfigError(f"{where}.ramp", f"the drift must end before duration = {duration:g}, "
                                  f"ends at {t + ramp:g}")
        try:
            current = current.with_parameters(updates)
        except ConfigError as exc:
            raise exc.under(f"{where}.set") from None
        reset = item.get("reset_state", False)
        if not isinstance(reset, bool):
            raise ConfigError(f"{where}.reset_state", f"expected true or false, got {reset!r}")
        x0 = as_vector(item["x0"], f"{where}.x0", plant.n) if "x0" in item else None
        events.append(PlantEvent(t=t, set={k: float(v) for k, v in updates.items()}, reset_state=reset, x0=x0,
                                 ramp=ramp))
        last_t = t + ramp
    return tuple(events)


def _controllers(items: Any, n: int, m: int) -> tuple[ControllerSpec, ...]:
    _mapping(items, "controllers")
    if not items:
        raise ConfigError("controllers", "expected at least one controller")
    specs = []
    for name, opts in items.items():
        where = f"controllers.{name}"
        _mapping(opts, where)
        kind = opts.get("type")
        if kind == "linear":
            _keys(opts, where, required={"type", "K"}, optional=set())
        elif kind == "lqr":
            _keys(opts, where, required={"type"}, optional={"Q", "R"})
        elif kind == "gpi":
            _keys(opts, where, required={"type"}, optional=_GPI_FIELDS | {"W0", "initial_gain", "B", "basis"})
            if ("W0" in opts) == ("initial_gain" in opts):
                raise ConfigError(f"{where}.W0", "give exactly one of W0 (weights) or initial_gain (K0)")
            try:  # validate now so a bad file fails before any simulation
                GpiConfig(**{k: v for k, v in opts.items() if k in _GPI_FIELDS}).validated(make_basis(opts.get("basis"), n).L)
            except ConfigError as exc:
                raise exc.under(where) from None
        elif kind == "offpolicy":
            _keys(opts, where, required={"type", "initial_gain"}, optional=_OFFPOLICY_FIELDS)
            try:
                make_offpolicy_learner(opts, n, m, np.eye(n), np.eye(m))
            except ConfigError as exc:
                raise exc.under(where) from None
        elif kind == "adaptive_lqr":
            _keys(opts, where, required={"type", "initial_gain"}, optional=_ADAPTIVE_FIELDS | {"B"})
            try:
                make_adaptive_lqr(opts, n, m, np.eye(n), np.eye(m), np.zeros((n, m)))
            except ConfigError as exc:
                raise exc.under(where) from None
        else:
            raise ConfigError(f"{where}.type", f"expected one of {', '.join(CONTROLLER_TYPES)}, got {kind!r}")
        specs.append(ControllerSpec(name=str(name), type=kind, options=dict(opts)))
    return tuple(specs)
