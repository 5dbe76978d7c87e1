"""Diagnostics records returned by the learners (never logged by the core)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

UPDATE = "update"
HALT = "halt"
RESTART = "restart"
REJECTED = "rejected"
#: An estimate that did not predict its own policy's data while the plant did not change (the dynamics
#: check, or on probation the pooled value: windowing module): a fit that extrapolated. The learner
#: returns to the estimate and gain it had before the update (an estimate restored so: to none, the safe
#: policy) and keeps every row.
WITHDRAWN = "withdrawn"
#: The learner cannot learn (windows refused in a row, probing off or capped): said once per episode.
STALLED = "stalled"
EVENT_KINDS = (UPDATE, HALT, RESTART, REJECTED, STALLED, WITHDRAWN)


@dataclass(frozen=True)
class LearnerEvent:
    """One decision of a learner, at the sample where it was taken.

    Attributes
    ----------
    t
        Time of the sample (s).
    iteration
        Number of accepted updates so far (after this event).
    kind
        ``"update"``, ``"halt"``, ``"restart"``, ``"rejected"``, ``"stalled"`` (the learner cannot
        learn with its settings; ``reason`` says why and which setting would help) or
        ``"withdrawn"`` (an update on probation taken back: :data:`WITHDRAWN`).
    reason
        Why, in words (thresholds and the measured values).
    residual
        ``||ε||`` of eq. (22) behind the decision (window or sub-interval).
    residual_normalized
        The same divided by the cost ``||Ψ̂||`` of that window or sub-interval.
    cond_phi
        ``cond(Φ̂)`` of the finished window (NaN for a sub-interval decision).
    weights
        Value weights ``W`` after the event.
    gain
        Policy gain ``K`` (``u = -Kx``) after the event, None for a nonlinear policy.
    sweeps
        Policy-improvement sweeps made on the window (0 when no fit was made).
    """

    t: float
    iteration: int
    kind: str
    reason: str
    residual: float
    residual_normalized: float
    cond_phi: float
    weights: np.ndarray
    gain: np.ndarray | None
    sweeps: int = 0
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """JSON-friendly dict of this event."""
        return {
            "t": self.t, "iteration": self.iteration, "kind": self.kind, "reason": self.reason,
            "residual": self.residual, "residual_normalized": self.residual_normalized,
            "cond_phi": self.cond_phi, "weights": self.weights.tolist(),
            "gain": None if self.gain is None else self.gain.tolist(), "sweeps": self.sweeps,
        }
