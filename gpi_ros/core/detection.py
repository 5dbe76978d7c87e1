"""Change detection from the Bellman residual of finished sub-intervals (robust rule 1).

A value estimate ``V`` of a policy ``μ`` satisfies, on every sub-interval and
whatever input was applied, a linear equation ``row_l · z = Ψ̂_l`` (the learner
builds it). Its residual ``ε_l`` is zero up to the data's accuracy while the
dynamics are those the estimate was fitted on; a change in the dynamics makes it
grow. The test ``|ε_l| / (Ψ̂_l + noise_floor + noise_sigmas·s_l) > δ2`` on ``consecutive``
sub-intervals in a row is scale-free (both sides are quadratic in the state); ``s_l`` is the
residual's spread due to measurement noise, ``σ̂ sqrt(|∇V(y_l)|² + |∇V(y_{l+1})|²)``, with σ̂
from :class:`NoiseEstimator` (zero for exact data).

``δ2`` is an absolute level, the paper's: with exact data the residual of an estimate sits many
orders of magnitude below it (``r_l`` ≈ 1e-12 … 1e-6: the integrals' accuracy), and a change
whose residual grows slowly (a damage far from the actuator, seen only once the motion reaches
it) stays below ``δ2`` for seconds. The *rise* rule (``rise = κ > 0``) also flags a change when
``r_l`` exceeds κ times the residual's own level under the current estimate, the median
``r̃`` of its last ``history`` sub-intervals below the threshold::

    threshold = min(δ2, max(rise_floor, κ r̃))        (δ2 alone until ``history`` values exist)

It never detects later than ``δ2`` alone. The level is the estimate's: it is cleared when the
estimate changes (:meth:`new_estimate`: update, restart), not at a state reset. For Gaussian
measurement noise ``r_l ≤ |N(0,1)| s_l / (Ψ̂_l + 3 s_l)`` so ``κ r̃`` with κ = 100 lies about 67
standard deviations above the median while the noise level (``s_l / Ψ̂_l`` ∝ σ / |x|) changes
slowly from one sub-interval to the next: noise alone does not reach it. (A per-sub-interval
bound from ``s_l`` does not work: on exact data σ̂ reads the trajectory's curvature
``x'' dt²``, and ``s_l / Ψ̂_l`` ≈ 2e-3 against residuals of 1e-7.)
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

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
    """Counts consecutive sub-intervals whose normalized residual exceeds the threshold.

    Parameters
    ----------
    delta2
        Absolute threshold on ``r_l`` (robust rule 1).
    consecutive
        Sub-intervals in a row above the threshold that mean a change.
    noise_floor, noise_sigmas
        Added to the normalizer: ``Ψ̂_l + noise_floor + noise_sigmas · s_l``.
    rise
        κ of the rise rule (0: ``delta2`` only, the paper's rule).
    rise_floor
        Lowest threshold the rise rule uses (default 1e-3: 0.1 % of the sub-interval's cost).
    history
        Sub-intervals whose median ``r̃`` is the estimate's residual level.
    """

    delta2: float
    consecutive: int
    noise_floor: float = 0.0
    noise_sigmas: float = 3.0
    rise: float = 0.0
    rise_floor: float = 1e-3
    history: int = 8
    above: int = 0
    last_ratio: float = float("nan")
    last_threshold: float = float("nan")
    _levels: deque = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._levels = deque(maxlen=self.history)  # the last `history` ratios below the threshold

    def threshold(self) -> float:
        """The threshold the next sub-interval is compared with (see the module docstring)."""
        if self.rise <= 0.0 or len(self._levels) < self.history:
            return self.delta2
        return min(self.delta2, max(self.rise_floor, self.rise * float(np.median(self._levels))))

    def update(self, eps: float, psi: float, noise_std: float = 0.0) -> bool:
        """Add one sub-interval's residual ``eps`` and cost ``psi``; True when a change is detected.

        ``noise_std`` is the residual's standard deviation due to measurement noise;
        ``noise_sigmas`` of it are added to the normalizer.
        """
        denom = psi + self.noise_floor + self.noise_sigmas * noise_std
        ratio = abs(eps) / denom if denom > 0 and np.isfinite(eps) else np.inf
        self.last_ratio = float(ratio)
        self.last_threshold = self.threshold()
        if ratio > self.last_threshold:
            self.above += 1
        else:
            self.above = 0
            self._levels.append(self.last_ratio)
        return self.above >= self.consecutive

    def reset(self) -> None:
        """Forget the count (a window dropped at a state reset; also part of :meth:`new_estimate`)."""
        self.above = 0

    def new_estimate(self) -> None:
        """The estimate changed (update, restart): forget the count and the residual's level."""
        self.above = 0
        self._levels.clear()

    def reason(self, quantity: str = "|eps_l|/Psi_l") -> str:
        """Text of the last detection (``quantity``: the normalized residual's name)."""
        if self.last_threshold < self.delta2:
            rule = (f"> {self.last_threshold:.3g} = {self.rise:g} x its level {self.last_threshold / self.rise:.3g} "
                    f"under this estimate (delta2 = {self.delta2:g})"
                    if self.last_threshold > self.rise_floor else
                    f"> rise_floor = {self.rise_floor:g} (its level under this estimate x {self.rise:g} is below; "
                    f"delta2 = {self.delta2:g})")
        else:
            rule = f"> delta2 = {self.delta2:g}"
        return f"change detected: {quantity} = {self.last_ratio:.3g} {rule} on {self.above} sub-intervals in a row"
