"""Low-pass prefilter of the learner's data that keeps it an exact plant trajectory.

The same discrete filter applied to the state and to the input sequences,
``x_f[k] = α x_f[k-1] + (1 - α) y[k]`` and ``u_f[k] = α u_f[k-1] + (1 - α) u[k]``
(``u[k]`` applied over ``[t_{k-1}, t_k)``), commutes with the sampled plant
``x[k] = A_d x[k-1] + B_d u[k]``: by induction ``x_f[k] = A_d x_f[k-1] + B_d u_f[k]``,
so ``(x_f, u_f)`` is itself a trajectory of the same plant under a zero-order hold and
every integral-RL identity holds for it, while white measurement noise on ``y`` is
reduced to ``sqrt((1 - α)/(1 + α))`` of its standard deviation. The filter's start
(``x_f[0] = y[0]``) is not such a trajectory; the mismatch decays like ``α^k``, so the
samples of the first ``warmup`` seconds (default ``20 tau``: the least-squares fits amplify
data errors by cond(Φ̂) ~ 1e5, so ``e^-20`` is needed) after every (re)start are not used.
"""

from __future__ import annotations

import numpy as np


class Prefilter:
    """First-order low-pass of time constant ``tau`` (s) on states and inputs, with warm-up."""

    def __init__(self, tau: float, warmup: float | None = None) -> None:
        self.tau = float(tau)
        self.warmup = 20.0 * self.tau if warmup is None else float(warmup)
        self.reset()

    def reset(self) -> None:
        """Restart (the next sample initializes the filter)."""
        self._x: np.ndarray | None = None
        self._u: np.ndarray | None = None
        self._t = 0.0
        self._ready_at = np.inf
        self.last_dt = np.nan

    def noise_factor(self) -> float:
        """Ratio of filtered to raw white-noise standard deviation at the last sample period."""
        if not np.isfinite(self.last_dt):
            return 1.0
        alpha = np.exp(-self.last_dt / self.tau)
        return float(np.sqrt((1.0 - alpha) / (1.0 + alpha)))

    def apply(self, t: np.ndarray, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Filter consecutive samples; returns ``(t, X_f, U_f)`` of those past the warm-up."""
        Xf, Uf = np.empty_like(X), np.empty_like(U)
        for k in range(t.shape[0]):
            if self._x is None:
                self._x, self._u, self._t = X[k].copy(), U[k].copy(), float(t[k])
                self._ready_at = self._t + self.warmup
            else:
                self.last_dt = float(t[k] - self._t)
                alpha = np.exp(-self.last_dt / self.tau)
                self._x = alpha * self._x + (1.0 - alpha) * X[k]
                self._u = alpha * self._u + (1.0 - alpha) * U[k]
                self._t = float(t[k])
            Xf[k], Uf[k] = self._x, self._u
        keep = t >= self._ready_at - 1e-9
        return t[keep], Xf[keep], Uf[keep]
