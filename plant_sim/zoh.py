"""Exact zero-order-hold discretization of a linear plant and of its quadratic cost.

For ``x' = A x + B u`` with ``u`` held constant over a step of length ``h``, the
augmented state ``z = [x; u]`` obeys ``z' = F z`` with ``F = [[A, B], [0, 0]]``, so

.. math::  z(h) = e^{F h} z(0),\\qquad  e^{F h} = \\begin{bmatrix} A_d & B_d \\\\ 0 & I \\end{bmatrix}.

The running cost ``x'Qx + u'Ru = z' Q_z z`` with ``Q_z = diag(Q, R)`` integrates
exactly to ``z(0)' C z(0)`` with ``C = \\int_0^h e^{F^T s} Q_z e^{F s} ds``, which Van
Loan's method gives from one matrix exponential of
``[[-F^T, Q_z], [0, F]] h``: its upper-right block is ``e^{-F^T h} C`` and its
lower-right block is ``e^{F h}``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm


@dataclass(frozen=True)
class ZohStep:
    """Exact one-step map of a linear plant under a zero-order hold.

    Attributes
    ----------
    Ad, Bd
        ``x[k+1] = Ad x[k] + Bd u[k]``.
    C
        Cost matrix: ``∫ x'Qx + u'Ru dt`` over the step equals ``[x;u]' C [x;u]``.
    dt
        Step length (s).
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    dt: float

    def step(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, float]:
        """Return ``(x_next, cost)`` of one step from state ``x`` with input ``u``."""
        z = np.concatenate((x, u))
        return self.Ad @ x + self.Bd @ u, float(z @ self.C @ z)

    def rollout(self, x0: np.ndarray, K: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closed-loop rollout under ``u[k] = -K x[k]``.

        Returns ``(X, U, cost)`` with ``X`` of shape ``(steps + 1, n)`` (``X[0] = x0``),
        ``U`` of shape ``(steps, m)`` and per-step exact costs of shape ``(steps,)``.
        Powers of the closed-loop matrix are formed once per call, so a rollout costs
        ``O(steps)`` small matrix products without a Python-level state loop.
        """
        M = self.Ad - self.Bd @ K
        n = x0.shape[0]
        X = np.empty((steps + 1, n))
        X[0] = x0
        # Doubling: X[j : 2j] = X[0 : j] @ (M^j)^T, j = 1, 2, 4, ...
        power = M
        filled = 1
        while filled <= steps:
            take = min(filled, steps + 1 - filled)
            X[filled : filled + take] = X[:take] @ power.T
            filled += take
            power = power @ power
        U = -X[:-1] @ K.T
        Z = np.concatenate((X[:-1], U), axis=1)
        cost = np.einsum("ki,ij,kj->k", Z, self.C, Z)
        return X, U, cost


def discretize(A: np.ndarray, B: np.ndarray, dt: float, Q: np.ndarray, R: np.ndarray) -> ZohStep:
    """Exact zero-order-hold discretization of ``(A, B)`` and of the cost ``(Q, R)``.

    Parameters
    ----------
    A, B
        Continuous-time model, shapes ``(n, n)`` and ``(n, m)``.
    dt
        Step length (s), > 0.
    Q, R
        Cost weights, shapes ``(n, n)`` and ``(m, m)``.
    """
    n, m = B.shape
    F = np.zeros((n + m, n + m))
    F[:n, :n] = A
    F[:n, n:] = B
    Qz = np.zeros((n + m, n + m))
    Qz[:n, :n] = Q
    Qz[n:, n:] = R
    big = np.zeros((2 * (n + m), 2 * (n + m)))
    big[: n + m, : n + m] = -F.T
    big[: n + m, n + m :] = Qz
    big[n + m :, n + m :] = F
    E = expm(big * dt)
    eF = E[n + m :, n + m :]
    C = eF.T @ E[: n + m, n + m :]
    C = 0.5 * (C + C.T)
    return ZohStep(Ad=eF[:n, :n].copy(), Bd=eF[:n, n:].copy(), C=C, dt=float(dt))
