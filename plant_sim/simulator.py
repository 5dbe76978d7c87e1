"""The plant simulator's state machine, without ROS: what the ``plant_sim`` node wraps.

:class:`PlantSimulator` owns the plant state and steps it once per period with the
command of the *selected* controller, held over the period (exact ZOH). It keeps
the latest command of every source, so a controller switch takes effect at the
next period with a command that already answers the last sample; it applies
scheduled damage at the first sample at or after its time, and it counts missed
periods (no command answering the previous sample from the selected source).

Timing is the offline runner's (:mod:`gpi_ros.core.runner`): sample ``k`` is
``x(t_k)`` with ``t_k = k / rate_hz`` and the input applied over ``[t_{k-1}, t_k)``;
events due at ``t_k`` are applied before sample ``k`` is published.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from gpi_ros.core.errors import ConfigError
from gpi_ros.core.validation import as_vector

from .models import Plant

FLAG_DAMAGED = 1
FLAG_STATE_RESET = 2
FLAG_FAILSAFE = 4
FLAG_SATURATED = 8
FLAG_SWITCHED = 16
SOURCE_FAILSAFE = "failsafe"


@dataclass(frozen=True)
class Command:
    """A controller's command as received by the plant."""

    source: str
    state_seq: int
    u: np.ndarray
    received: float  # receive time (s, wall clock of the plant)


@dataclass(frozen=True)
class Sample:
    """One published sample of the plant (fields of PlantState)."""

    seq: int
    t: float
    x: np.ndarray
    u_applied: np.ndarray
    controller: str
    step_cost: float
    revision: int
    flags: int
    command_latency: float
    command_on_time: bool
    missed_periods: int


@dataclass
class _Pending:
    at_step: int
    updates: dict[str, float]
    reset_state: bool
    x0: np.ndarray | None
    restore: bool = False


@dataclass
class PlantSimulator:
    """Owns the plant state; steps it with the selected controller's held command.

    Parameters
    ----------
    plant
        Plant model (nominal parameters).
    x0
        Initial state (also the default reset state).
    rate_hz
        Control rate; ``dt = 1 / rate_hz``.
    Q, R
        Cost weights for the reported ``step_cost``.
    selected
        Initially selected controller (``""``: none, zero force).
    """

    plant: Plant
    x0: np.ndarray
    rate_hz: float
    Q: np.ndarray
    R: np.ndarray
    selected: str = ""
    failsafe_gain: np.ndarray | None = None
    failsafe_timeout: float = 0.0
    failsafe_latch: bool = False
    u_max: np.ndarray | None = None
    nominal: Plant = field(init=False)
    seq: int = field(init=False, default=0)
    x: np.ndarray = field(init=False)
    revision: int = field(init=False, default=0)
    missed_periods: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        self.x0 = as_vector(self.x0, "x0", self.plant.n)
        self.nominal = self.plant
        self.x = self.x0.copy()
        self.dt = 1.0 / float(self.rate_hz)
        self._latest: dict[str, Command] = {}
        self._pending: list[_Pending] = []
        self._u_held = np.zeros(self.plant.m)
        self._published_at: float = math.nan
        self._switched = False
        self.failsafe_gain = (np.zeros((self.plant.m, self.plant.n)) if self.failsafe_gain is None
                              else np.asarray(self.failsafe_gain, float).reshape(self.plant.m, self.plant.n))
        if self.u_max is not None:
            self.u_max = np.broadcast_to(np.asarray(self.u_max, float), (self.plant.m,)).copy()
            if np.any(self.u_max <= 0) or not np.all(np.isfinite(self.u_max)):
                raise ConfigError("u_max", f"expected positive finite limits, got {self.u_max.tolist()}")
        self.failsafe_active = False
        self.failsafe_since = math.nan
        self._selected_at = -math.inf  # wall time of the last selection (set by start/select)

    # ------------------------------------------------------------- queries
    @property
    def t(self) -> float:
        """Simulation time of the current sample."""
        return self.seq * self.dt

    def initial_sample(self) -> Sample:
        """Sample 0 (to publish at start)."""
        return Sample(seq=0, t=0.0, x=self.x.copy(), u_applied=np.zeros(self.plant.m), controller="",
                      step_cost=0.0, revision=self.revision, flags=self._damage_flag(), command_latency=math.nan,
                      command_on_time=False, missed_periods=0)

    def sources(self) -> list[str]:
        """Names of the controllers that have sent a command."""
        return list(self._latest)

    def has_answered(self, source: str, seq: int) -> bool:
        """Whether ``source`` has sent a command answering sample ``seq`` or a later one."""
        cmd = self._latest.get(source)
        return cmd is not None and cmd.state_seq >= seq

    def awaited_command(self) -> Command | None:
        """The selected controller's command if it answers the current sample, else None."""
        cmd = self._latest.get(self.selected)
        return cmd if cmd is not None and cmd.state_seq == self.seq else None

    # ------------------------------------------------------------ commands
    def submit(self, source: str, state_seq: int, u: Sequence[float], received: float) -> bool:
        """Store a command; returns True when it is the one the next step waits for.

        Raises :class:`ConfigError` for a wrong length or a non-finite value.
        """
        u = as_vector(u, "u", self.plant.m)
        previous = self._latest.get(source)
        if previous is None or state_seq >= previous.state_seq:
            self._latest[source] = Command(source, int(state_seq), u, received)
        return source == self.selected and state_seq == self.seq

    def mark_started(self, wall_time: float) -> None:
        """The run starts now: the selected controller's fail-safe timeout counts from here."""
        self._selected_at = wall_time

    def mark_published(self, wall_time: float) -> None:
        """Record when the current sample was published (for latency)."""
        self._published_at = wall_time

    def select(self, name: str, now: float | None = None) -> str:
        """Select the controller whose commands drive the plant from the next period; returns the previous.

        Selecting (even the same name) leaves the fail-safe; the fail-safe timeout of the
        selected controller counts from ``now`` (wall time) if it has not sent anything since.
        """
        previous = self.selected
        if name != previous or self.failsafe_active:
            self._switched = True
        self.selected = name
        self.failsafe_active = False
        self._selected_at = now if now is not None else -math.inf
        return previous

    # --------------------------------------------------------------- events
    def schedule_damage(self, updates: Mapping[str, float], reset_state: bool = False,
                        x0: Sequence[float] | None = None, at_time: float = 0.0) -> float:
        """Validate a parameter change and schedule it; returns the simulation time it takes effect.

        The change applies at the first sample ``k`` with ``t_k >= at_time`` after the
        current one (at the next period when ``at_time`` is not in the future).
        Raises :class:`ConfigError` naming the parameter for unknown names, wrong
        values (negative stiffness, non-positive mass, non-finite) or a bad ``x0``.
        """
        if not updates and not reset_state:
            raise ConfigError("names", "expected at least one parameter to change (or reset_state)")
        at_time = float(at_time)
        if not math.isfinite(at_time):
            raise ConfigError("at_time", f"expected a finite time, got {at_time}")
        target = self._plant_after_pending()
        target.with_parameters(updates)  # validates names and values now, not when applied
        x_reset = None if x0 is None or len(x0) == 0 else as_vector(x0, "x0", self.plant.n)
        step = max(self.seq + 1, math.ceil(at_time * self.rate_hz - 1e-9))
        self._pending.append(_Pending(step, {str(k): float(v) for k, v in updates.items()}, bool(reset_state), x_reset))
        self._pending.sort(key=lambda p: p.at_step)
        return step * self.dt

    def schedule_reset(self, x0: Sequence[float] | None = None, restore_parameters: bool = False) -> float:
        """Reset the state (and optionally the nominal parameters) at the next period."""
        x_reset = None if x0 is None or len(x0) == 0 else as_vector(x0, "x0", self.plant.n)
        self._pending.append(_Pending(self.seq + 1, {}, True, x_reset, restore=restore_parameters))
        self._pending.sort(key=lambda p: p.at_step)
        return (self.seq + 1) * self.dt

    # ----------------------------------------------------------------- step
    def step(self, now: float) -> tuple[Sample, bool]:
        """Advance one period with the selected command held; returns ``(sample, parameters_changed)``.

        ``now`` is the wall-clock time of the step (s): for the latency record and the
        fail-safe timeout. In fail-safe the plant applies ``u = -K_fs x`` (the damping law)
        until the selected controller answers a sample again (or, with ``failsafe_latch``, until
        a controller is selected again); every applied force is clipped to ``u_max``.
        """
        cmd = self.awaited_command()
        flags = 0
        if cmd is not None:
            self._u_held = cmd.u
            latency = cmd.received - self._published_at
            on_time = True
            source = cmd.source
        else:
            self.missed_periods += 1
            latency = math.nan
            on_time = False
            held = self._latest.get(self.selected)
            source = self.selected if held is not None else ""
            if held is not None:
                self._u_held = held.u  # hold the latest command of the selected source
            elif not self.selected:
                self._u_held = np.zeros(self.plant.m)
        if cmd is not None and self.failsafe_active and not self.failsafe_latch:
            self.failsafe_active = False  # the selected controller answers again: it drives again
            self._switched = True
        if cmd is None and not self.failsafe_active and self.failsafe_timeout > 0 and self.selected:
            last = self._latest.get(self.selected)
            silent_since = self._selected_at if last is None else max(last.received, self._selected_at)
            if now - silent_since > self.failsafe_timeout:
                self.failsafe_active = True
                self.failsafe_since = now
        if self.failsafe_active:
            self._u_held = -self.failsafe_gain @ self.x
            source = SOURCE_FAILSAFE
            flags |= FLAG_FAILSAFE
        if self.u_max is not None:
            clipped = np.clip(self._u_held, -self.u_max, self.u_max)
            if np.any(clipped != self._u_held):
                flags |= FLAG_SATURATED
            self._u_held = clipped
        if self._switched:
            flags |= FLAG_SWITCHED
            self._switched = False
        u = self._u_held
        x, cost = self.plant.step(self.x, u, self.dt, self.Q, self.R)
        self.seq += 1
        changed = False
        while self._pending and self._pending[0].at_step <= self.seq:
            event = self._pending.pop(0)
            if event.restore:
                self.plant = self.nominal
                changed = True
            if event.updates:
                self.plant = self.plant.with_parameters(event.updates)
                changed = True
            if event.reset_state:
                x = (self.x0 if event.x0 is None else event.x0).copy()
                flags |= FLAG_STATE_RESET
        if changed:
            self.revision += 1
        self.x = x
        flags |= self._damage_flag()
        sample = Sample(seq=self.seq, t=self.t, x=x.copy(), u_applied=np.array(u, float), controller=source,
                        step_cost=float(cost), revision=self.revision, flags=flags, command_latency=latency,
                        command_on_time=on_time, missed_periods=self.missed_periods)
        return sample, changed

    # ------------------------------------------------------------- helpers
    def _damage_flag(self) -> int:
        return 0 if _same_model(self.plant, self.nominal) else FLAG_DAMAGED

    def _plant_after_pending(self) -> Plant:
        plant = self.plant
        for event in self._pending:
            plant = self.nominal if event.restore else plant
            plant = plant.with_parameters(event.updates) if event.updates else plant
        return plant


def _same_model(a: Plant, b: Plant) -> bool:
    la, lb = a.linearization(), b.linearization()
    if la is None or lb is None:
        return a.parameters == b.parameters
    return bool(np.array_equal(la[0], lb[0]) and np.array_equal(la[1], lb[1]))


def damping_gain(plant: Plant, c: float) -> np.ndarray:
    """Fail-safe gain: ``-c`` times the velocity of each actuated mass (mass_spring; eq. 36 has c = 4).

    Zero for plants without named masses (give ``failsafe.gain`` explicitly there).
    """
    K = np.zeros((plant.m, plant.n))
    for col, mass in enumerate(getattr(plant, "actuated", ())):
        K[col, 2 * (mass - 1) + 1] = c
    return K
