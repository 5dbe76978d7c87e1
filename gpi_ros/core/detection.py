"""Change detection from the Bellman residual of finished sub-intervals (robust rule 1).

A value estimate ``V`` of a policy ``μ`` satisfies, on every sub-interval and
whatever input was applied, a linear equation ``row_l · z = Ψ̂_l`` (the learner
builds it). Its residual ``ε_l`` is zero up to the data's accuracy while the
dynamics are those the estimate was fitted on; a change in the dynamics makes it
grow. The test ``|ε_l| / (Ψ̂_l + noise_floor + noise_sigmas·s_l) > δ2`` on ``consecutive``
sub-intervals in a row is scale-free (both sides are quadratic in the state); ``s_l`` is the
residual's spread due to measurement noise, ``σ̂ sqrt(|∇V(y_l)|² + |∇V(y_{l+1})|²)``, with σ̂
from :class:`NoiseEstimator` (zero for exact data).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class NoiseEstimator:
    """Measurement-noise level from second differences of consecutive samples.

    For ``y_k = x(t_k) + σ ε_k`` with white ``ε``, ``y_{k+1} - 2y_k + y_{k-1}`` is
    ``x''(t_k) dt²`` (negligible at control rates) plus noise of variance ``6σ²`` per
    component, so ``σ² ≈ mean |Δ²y|² / (6 n)``. Sums are accumulated since the start (noise is
    stationary); a break in the data (reset, gap) only forgets the last two samples.
    """

    def __init__(self) -> None:
        self._tail: np.ndarray | None = None  # last two samples
        self._sum = 0.0
        self._count = 0

    def update(self, X: np.ndarray) -> None:
        """Add consecutive samples ``X (N, n)``."""
        Y = X if self._tail is None else np.concatenate((self._tail, X))
        if Y.shape[0] >= 3:
            d2 = Y[2:] - 2.0 * Y[1:-1] + Y[:-2]
            self._sum += float(np.sum(d2 * d2))
            self._count += d2.size
        self._tail = Y[-2:].copy()

    def forget_tail(self) -> None:
        """The next sample does not continue the last one (state reset, data break)."""
        self._tail = None

    @property
    def sigma(self) -> float:
        """Estimated σ (0 before three samples)."""
        return float(np.sqrt(self._sum / (6.0 * self._count))) if self._count else 0.0


@dataclass
class ChangeDetector:
    """Counts consecutive sub-intervals whose normalized residual exceeds ``delta2``."""

    delta2: float
    consecutive: int
    noise_floor: float = 0.0
    noise_sigmas: float = 3.0
    above: int = 0
    last_ratio: float = float("nan")

    def update(self, eps: float, psi: float, noise_std: float = 0.0) -> bool:
        """Add one sub-interval's residual ``eps`` and cost ``psi``; True when a change is detected.

        ``noise_std`` is the residual's standard deviation due to measurement noise;
        ``noise_sigmas`` of it are added to the normalizer.
        """
        denom = psi + self.noise_floor + self.noise_sigmas * noise_std
        ratio = abs(eps) / denom if denom > 0 and np.isfinite(eps) else np.inf
        self.last_ratio = float(ratio)
        self.above = self.above + 1 if ratio > self.delta2 else 0
        return self.above >= self.consecutive

    def reset(self) -> None:
        """Forget the count (after a restart or an update)."""
        self.above = 0

    def reason(self) -> str:
        """Text of the last detection."""
        return (f"change detected: |eps_l|/Psi_l = {self.last_ratio:.3g} > delta2 = {self.delta2:g} "
                f"on {self.above} sub-intervals in a row")
