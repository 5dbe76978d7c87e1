"""Measurement model: additive Gaussian noise on the state and dropped samples.

Deterministic in the sample index: sample ``k`` gets the noise and the drop decision of
``numpy.random.default_rng([seed, k])``, so the offline runner and the plant node (which
applies the same model to what it publishes) see the very same measurements.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .validation import integer, positive


@dataclass(frozen=True)
class SensorModel:
    """``y_k = x_k + σ ε_k`` (``ε_k ~ N(0, I)``), and sample ``k`` lost with probability ``drop_rate``.

    Attributes
    ----------
    noise_std
        σ, in state units (0 = exact).
    drop_rate
        Probability in [0, 1) that a sample never reaches the controllers (0 = none).
    seed
        Seed of the per-sample generators.
    """

    noise_std: float = 0.0
    drop_rate: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        positive(self.noise_std, "sensor.noise_std", allow_zero=True)
        rate = positive(self.drop_rate, "sensor.drop_rate", allow_zero=True)
        if rate >= 1.0:
            raise ConfigError("sensor.drop_rate", f"expected a probability in [0, 1), got {rate:g}")
        integer(self.seed, "sensor.seed", minimum=0)

    @property
    def active(self) -> bool:
        """True when the model changes anything."""
        return self.noise_std > 0 or self.drop_rate > 0

    def measure(self, x: np.ndarray, k: int) -> np.ndarray | None:
        """The measurement of sample ``k`` of state ``x``, or None when the sample is dropped.

        Sample 0 is never dropped (a run needs its first sample).
        """
        if not self.active:
            return x
        rng = np.random.default_rng([self.seed, int(k)])
        if k > 0 and rng.random() < self.drop_rate:
            return None
        return x + self.noise_std * rng.standard_normal(x.shape[0]) if self.noise_std > 0 else x
