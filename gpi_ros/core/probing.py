"""Probing (exploration) signals added to a learner's input.

Off-policy learning needs the data to excite every quadratic direction of the
state and input (the rank condition of Jiang & Jiang 2012); a stabilizing linear
feedback alone lets the fast modes die out and leaves the data rank-deficient.
The robust GPI rows stay exact for any input, so a probing signal can excite the
basis without biasing them.

Two ways of switching the signal (``when``):

``restart``
    On for ``duration`` s after every (re)start of learning (the signal as in the
    paper's off-policy experiments).
``auto`` (default)
    The learner switches it on when its data do not excite the basis (a fit refused
    because ``cond`` exceeds ``cond_max``, or the off-policy rank condition fails)
    and off once it has converged (two accepted updates in a row whose gains agree
    to ``converge_tol``); ``duration`` caps the probing time per learning episode
    (from the first switch-on after a (re)start; 0 = no cap). Unset (None), the cap is
    ``max(30 s, LEARN_WINDOWS · T)`` (:func:`default_cap`): the span of rows a learner
    without an estimate fits on, so that every row of its first fit can be probed (a
    6-mass chain, L = 78, T = 11.7 s, needs about 47 s of probed rows; a fixed 30 s cap
    stopped it short).

A window refused for lack of excitation while the signal is on doubles its amplitude, up to
``BOOST_MAX`` (8) times the configured one: the learner raises the excitation only as far as
its data need.

With ``scale: relative`` the amplitude is a fraction of the state's size in input units:
the learner passes ``s = sqrt(max_l q_l / h / λ_max(R))`` (the largest state cost rate
``x'Qx`` of its rows since the (re)start, as the input magnitude of the same cost) and
each sine's peak is ``amplitude · s``, so the probing's cost rate is about
``amplitude² · components / 2`` times the state's (1 % with the defaults 0.05 and 8
components; it shows in J). Condition numbers are scale-free: the relative size, not the
absolute one, decides the excitation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .errors import ConfigError
from .validation import choice, integer, positive

KINDS = ("none", "sines", "random")
WHEN = ("auto", "restart")
#: Largest factor by which ``auto`` probing raises its amplitude (three doublings).
BOOST_MAX = 8.0
SCALES = ("relative", "absolute")
#: Probing seconds per episode that ``default_cap`` never goes below (and ``when: restart``'s default).
DURATION_MIN = 30.0


def default_cap(T: float, learn_windows: int) -> float:
    """Default probing cap (s) of an ``auto`` episode: ``max(DURATION_MIN, learn_windows · T)``.

    A learner without an estimate fits on up to ``learn_windows`` windows of rows since its
    (re)start (:data:`gpi_ros.core.windowing.LEARN_WINDOWS`); the cap lets probing cover them.
    """
    return max(DURATION_MIN, float(learn_windows) * float(T))


@dataclass(frozen=True)
class ProbingConfig:
    """Probing-noise settings.

    Attributes
    ----------
    kind
        ``"sines"``: a sum of ``components`` sinusoids per input with seeded random
        frequencies in ``[f_min, f_max]`` Hz and phases; ``"random"``: seeded Gaussian
        values held for ``hold`` s; ``"none"``.
    amplitude
        Peak (sines, per component) or standard deviation (random): in input units with
        ``scale: absolute``, as a fraction of the state's size ``s`` with ``scale: relative``
        (module docstring).
    duration
        ``when: restart``: seconds of probing after every (re)start of learning (0 = always
        on; None: 30). ``when: auto``: the cap on probing seconds per learning episode (0 = no
        cap; None: :func:`default_cap` of the learner's window, resolved by :meth:`resolved`).
    when
        ``"auto"`` (the learner decides, module docstring) or ``"restart"``.
    scale
        ``"relative"`` (only with ``when: auto``) or ``"absolute"``.
    components, f_min, f_max, hold, seed
        See ``kind``.
    """

    kind: str = "sines"
    amplitude: float = 0.05
    duration: float | None = None
    components: int = 8
    f_min: float = 0.1
    f_max: float = 5.0
    hold: float = 0.05
    seed: int = 0
    when: str = "auto"
    scale: str = "relative"

    def validated(self) -> "ProbingConfig":
        """Checked copy; raises :class:`~gpi_ros.core.errors.ConfigError` naming the field."""
        f_min = positive(self.f_min, "probing.f_min")
        f_max = positive(self.f_max, "probing.f_max")
        if f_max < f_min:
            raise ConfigError("probing.f_max", f"expected f_max >= f_min = {f_min:g}, got {f_max:g}")
        when = choice(self.when, "probing.when", WHEN)
        scale = choice(self.scale, "probing.scale", SCALES)
        if scale == "relative" and when != "auto":
            raise ConfigError("probing.scale", "relative amplitudes need when: auto (the learner sets the scale); "
                              "use scale: absolute with when: restart")
        return replace(self, kind=choice(self.kind, "probing.kind", KINDS),
                       amplitude=positive(self.amplitude, "probing.amplitude", allow_zero=True),
                       duration=None if self.duration is None else positive(self.duration, "probing.duration",
                                                                            allow_zero=True),
                       components=integer(self.components, "probing.components", minimum=1),
                       f_min=f_min, f_max=f_max, hold=positive(self.hold, "probing.hold"),
                       seed=integer(self.seed, "probing.seed", minimum=0), when=when, scale=scale)

    def resolved(self, T: float, learn_windows: int) -> "ProbingConfig":
        """Checked copy with an unset ``duration`` resolved for a learner of window ``T`` (s)."""
        c = self.validated()
        if c.duration is not None:
            return c
        return replace(c, duration=default_cap(T, learn_windows) if c.when == "auto" else DURATION_MIN)

    @property
    def available(self) -> bool:
        """True if this configuration can produce a signal at all."""
        return self.kind != "none" and self.amplitude > 0


def probing_config(value: "ProbingConfig | Mapping[str, Any] | None", name: str = "probing") -> "ProbingConfig":
    """A :class:`ProbingConfig` from a config value: one already, None (the defaults) or a mapping of
    its fields (a scenario entry, node parameters). Raises :class:`ConfigError` naming the field for
    anything else, e.g. ``probing.amplitud`` (an unknown field) or ``probing: 5``."""
    if isinstance(value, ProbingConfig):
        return value
    if value is None:
        return ProbingConfig()
    if not isinstance(value, Mapping):
        raise ConfigError(name, f"expected a mapping of probing fields, got {type(value).__name__} {value!r}")
    unknown = sorted(set(value) - set(ProbingConfig.__dataclass_fields__))
    if unknown:
        raise ConfigError(f"{name}.{unknown[0]}", "unknown field; allowed: "
                          f"{', '.join(sorted(ProbingConfig.__dataclass_fields__))}")
    return ProbingConfig(**dict(value))


class ProbingSignal:
    """``e(t)`` of a :class:`ProbingConfig` for ``m`` inputs.

    ``when: restart``: on from :meth:`restart` for ``duration`` s. ``when: auto``: off until
    :meth:`switch_on`, off again after :meth:`switch_off` or the cap.
    """

    def __init__(self, config: ProbingConfig, m: int) -> None:
        self.config = config.validated()
        if self.config.duration is None and self.config.available:
            raise ConfigError("probing.duration", "unset: resolve it for the learner's window first "
                              "(ProbingConfig.resolved)")
        self.m = int(m)
        rng = np.random.default_rng(self.config.seed)
        c = self.config
        self._freq = 2 * np.pi * rng.uniform(c.f_min, c.f_max, size=(self.m, c.components))
        self._phase = rng.uniform(0, 2 * np.pi, size=(self.m, c.components))
        self._seed = c.seed
        self.start = 0.0
        self.auto = c.when == "auto"
        self._on = False
        self._first_on: float | None = None  # first switch-on of this learning episode
        self.on_since: float | None = None   # start of the current on-stretch
        self._amplitude = c.amplitude if c.scale == "absolute" else 0.0
        self._base = self._amplitude  # amplitude at the switch-on, before any boost

    def restart(self, t: float) -> None:
        """A new learning episode from ``t``: probe for ``duration`` s (``restart``), or wait
        for :meth:`switch_on` with a fresh cap (``auto``)."""
        self.start = float(t)
        self._on = False
        self._first_on = self.on_since = None
        if self.auto and self.config.scale == "relative":
            self._amplitude = self._base = 0.0
        else:
            self._amplitude = self._base = self.config.amplitude

    def switch_on(self, t: float, scale: float) -> bool:
        """``auto``: the data do not excite the basis: probe from ``t`` (``scale``: the state's
        size ``s`` in input units, used with ``scale: relative``). Returns True if it is on."""
        if not self.auto or not self.config.available or self.capped(t):
            return False
        if not self._on:
            self._on, self.on_since = True, float(t)
            if self._first_on is None:
                self._first_on = float(t)
            self._base = self.config.amplitude * (float(scale) if self.config.scale == "relative" else 1.0)
            self._amplitude = self._base
        return self.active(t)

    def boost(self, t: float) -> bool:
        """``auto``: a window was refused although probing was on: double the amplitude (at most
        ``BOOST_MAX`` times the switch-on amplitude). Returns False when already at the maximum."""
        if not (self.auto and self.active(t)) or self._amplitude >= BOOST_MAX * self._base * (1 - 1e-12):
            return False
        self._amplitude = min(2.0 * self._amplitude, BOOST_MAX * self._base)
        return True

    @property
    def amplitude(self) -> float:
        """Current amplitude in input units (peak per sine, or standard deviation)."""
        return self._amplitude

    def rearm(self, t: float) -> None:
        """``auto``: a new attempt within the learning episode (an update was withdrawn: its fit did not
        hold where its policy leads): the cap counts again from ``t`` if probing is on, else from the
        next switch-on."""
        if self.auto:
            self._first_on = float(t) if self._on else None

    def switch_off(self, t: float) -> None:
        """``auto``: the learner has converged: stop probing."""
        if self.auto:
            self._on = False
            self.on_since = None

    def capped(self, t: float) -> bool:
        """``auto``: the episode's probing time (``duration``) is used up."""
        c = self.config
        return self.auto and bool(c.duration) and self._first_on is not None and t >= self._first_on + c.duration

    def active(self, t: float) -> bool:
        """True while the signal is on at ``t``."""
        c = self.config
        if not c.available:
            return False
        if self.auto:
            return self._on and not self.capped(t) and self._amplitude > 0
        return not c.duration or self.start <= t < self.start + c.duration

    def __call__(self, t: float) -> np.ndarray:
        """``e(t)``, shape ``(m,)`` (zeros when off)."""
        if not self.active(t):
            return np.zeros(self.m)
        c = self.config
        a = self._amplitude
        if c.kind == "sines":
            return a * np.sin(self._freq * t + self._phase).sum(axis=1)
        slot = int(math.floor(t / c.hold + 1e-9))  # deterministic in t: same value for every call in a slot
        return a * np.random.default_rng([self._seed, slot]).standard_normal(self.m)
