"""Probing (exploration) signals added to a learner's input.

Off-policy learning needs the data to excite every quadratic direction of the
state and input (the rank condition of Jiang & Jiang 2012); a stabilizing linear
feedback alone lets the fast modes die out and leaves the data rank-deficient.
A probing signal ``e(t)`` keeps it exciting for ``duration`` seconds after each
(re)start of learning.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import ConfigError
from .validation import choice, integer, positive

KINDS = ("none", "sines", "random")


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
        Peak (sines, per component) or standard deviation (random) in input units.
    duration
        Seconds of probing after every (re)start of learning; 0 = always on.
    components, f_min, f_max, hold, seed
        See ``kind``.
    """

    kind: str = "sines"
    amplitude: float = 0.05
    duration: float = 4.0
    components: int = 8
    f_min: float = 0.1
    f_max: float = 5.0
    hold: float = 0.05
    seed: int = 0

    def validated(self) -> "ProbingConfig":
        """Checked copy; raises :class:`~gpi_ros.core.errors.ConfigError` naming the field."""
        f_min = positive(self.f_min, "probing.f_min")
        f_max = positive(self.f_max, "probing.f_max")
        if f_max < f_min:
            raise ConfigError("probing.f_max", f"expected f_max >= f_min = {f_min:g}, got {f_max:g}")
        return replace(self, kind=choice(self.kind, "probing.kind", KINDS),
                       amplitude=positive(self.amplitude, "probing.amplitude", allow_zero=True),
                       duration=positive(self.duration, "probing.duration", allow_zero=True),
                       components=integer(self.components, "probing.components", minimum=1),
                       f_min=f_min, f_max=f_max, hold=positive(self.hold, "probing.hold"),
                       seed=integer(self.seed, "probing.seed", minimum=0))


class ProbingSignal:
    """``e(t)`` of a :class:`ProbingConfig` for ``m`` inputs, switched on from ``start``."""

    def __init__(self, config: ProbingConfig, m: int) -> None:
        self.config = config.validated()
        self.m = int(m)
        rng = np.random.default_rng(self.config.seed)
        c = self.config
        self._freq = 2 * np.pi * rng.uniform(c.f_min, c.f_max, size=(self.m, c.components))
        self._phase = rng.uniform(0, 2 * np.pi, size=(self.m, c.components))
        self._seed = c.seed
        self.start = 0.0

    def restart(self, t: float) -> None:
        """Probe again for ``duration`` seconds from time ``t``."""
        self.start = float(t)

    def active(self, t: float) -> bool:
        """True while the signal is on at ``t``."""
        c = self.config
        return c.kind != "none" and c.amplitude > 0 and (c.duration == 0 or self.start <= t < self.start + c.duration)

    def __call__(self, t: float) -> np.ndarray:
        """``e(t)``, shape ``(m,)`` (zeros when off)."""
        if not self.active(t):
            return np.zeros(self.m)
        c = self.config
        if c.kind == "sines":
            return c.amplitude * np.sin(self._freq * t + self._phase).sum(axis=1)
        slot = int(np.floor(t / c.hold + 1e-9))  # deterministic in t: same value for every call in a slot
        return c.amplitude * np.random.default_rng([self._seed, slot]).standard_normal(self.m)
