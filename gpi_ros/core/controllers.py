"""The controller interface shared by the offline runner and the ROS nodes.

A controller computes ``u`` from the latest state and time only (like
ros2_control's ``update(time, period)``) and may learn from the samples it is fed.
Learners (:class:`~gpi_ros.core.gpi.GpiLearner`, the off-policy learner) satisfy
the same protocol, so the runner and the nodes treat every controller alike.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .events import LearnerEvent
from .validation import as_matrix


class Controller(Protocol):
    """What the runner and the controller nodes call."""

    def act(self, t: float, x: np.ndarray) -> np.ndarray:
        """Input to apply over the period that starts at ``t`` in state ``x``."""

    def observe(self, t: float, x: np.ndarray, u: np.ndarray) -> list[LearnerEvent]:
        """Sample at ``t``; ``u`` is the input that was applied over the period ending at ``t``."""

    def observe_batch(self, t: np.ndarray, X: np.ndarray, U: np.ndarray) -> list[LearnerEvent]:
        """Several consecutive samples at once (same result as one :meth:`observe` each)."""

    def notify_state_reset(self, t: float) -> list[LearnerEvent]:
        """The plant state was reset (not a trajectory) at ``t``."""

    @property
    def gain(self) -> np.ndarray | None:
        """``K`` when the controller is ``u = -Kx`` until :attr:`next_decision_time`, else None."""

    @property
    def policy_gain(self) -> np.ndarray | None:
        """Feedback gain of the policy for reports (probing excluded), None if nonlinear."""

    @property
    def next_decision_time(self) -> float:
        """Earliest time at which the policy may change (``inf`` for a fixed law)."""


class LinearFeedback:
    """Fixed state feedback ``u = -K x`` (the LQR baseline, the damping law ``u = -4 x2'``).

    Parameters
    ----------
    K
        Gain of shape ``(m, n)``.
    """

    def __init__(self, K: np.ndarray) -> None:
        self._K = as_matrix(K, "K")

    @property
    def gain(self) -> np.ndarray:
        return self._K

    @property
    def policy_gain(self) -> np.ndarray:
        return self._K

    @property
    def next_decision_time(self) -> float:
        return float("inf")

    def act(self, t: float, x: np.ndarray) -> np.ndarray:
        return -self._K @ x

    def observe(self, t: float, x: np.ndarray, u: np.ndarray) -> list[LearnerEvent]:
        return []

    def observe_batch(self, t: np.ndarray, X: np.ndarray, U: np.ndarray) -> list[LearnerEvent]:
        return []

    def notify_state_reset(self, t: float) -> list[LearnerEvent]:
        return []
