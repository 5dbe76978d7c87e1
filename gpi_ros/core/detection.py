"""Change detection from the Bellman residual of finished sub-intervals (robust rule 1).

A value estimate ``V`` of a policy ``μ`` satisfies, on every sub-interval and
whatever input was applied, a linear equation ``row_l · z = Ψ̂_l`` (the learner
builds it). Its residual ``ε_l`` is zero up to the data's accuracy while the
dynamics are those the estimate was fitted on; a change in the dynamics makes it
grow. The test ``|ε_l| / (Ψ̂_l + noise_floor) > δ2`` on ``consecutive``
sub-intervals in a row is scale-free (both sides are quadratic in the state).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ChangeDetector:
    """Counts consecutive sub-intervals whose normalized residual exceeds ``delta2``."""

    delta2: float
    consecutive: int
    noise_floor: float = 0.0
    above: int = 0
    last_ratio: float = float("nan")

    def update(self, eps: float, psi: float) -> bool:
        """Add one sub-interval's residual ``eps`` and cost ``psi``; True when a change is detected."""
        denom = psi + self.noise_floor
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
