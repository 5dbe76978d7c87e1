"""Value-function bases: the quadratic basis of eq. (21)/(33) and user bases.

The value function is approximated as ``V(x) = W' φ(x)`` (eq. 19) with gradient
``∇V(x) = ∇φ(x)' W`` (eq. 20). A basis maps a batch of states ``X`` of shape
``(N, n)`` to features ``(N, L)`` and to gradients ``(N, L, n)`` with
``grad[k, j, i] = ∂φ_j / ∂x_i`` at ``X[k]``.
"""

from __future__ import annotations

from typing import Callable, Protocol

import numpy as np

from .errors import ConfigError


class Basis(Protocol):
    """Feature map ``φ: R^n -> R^L`` with its Jacobian."""

    n: int
    L: int

    def features(self, X: np.ndarray) -> np.ndarray:
        """``φ(x)`` for each row of ``X``: shape ``(N, L)``."""

    def gradient(self, X: np.ndarray) -> np.ndarray:
        """``∇φ(x)`` for each row of ``X``: shape ``(N, L, n)``."""


class QuadraticBasis:
    """All monomials ``x_i x_j`` with ``i <= j``: ``L = n(n + 1)/2`` terms (eq. 21).

    The ordering is row-major over the upper triangle, which for ``n = 4`` and
    ``x = [x1, x1', x2, x2']`` is exactly eq. (33):
    ``[x1², x1x1', x1x2, x1x2', x1'², x1'x2, x1'x2', x2², x2x2', x2'²]``.
    With ``V(x) = W'φ(x) = x'Px``, ``P_ii = w_(ii)`` and ``P_ij = P_ji = w_(ij)/2``.
    """

    def __init__(self, n: int) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ConfigError("basis.n", f"expected a state dimension >= 1, got {n!r}")
        self.n = int(n)
        self.rows, self.cols = np.triu_indices(self.n)
        self.L = self.rows.shape[0]
        self._diagonal = self.rows == self.cols
        # P.ravel() = W @ _to_P: weight j fills P[i, k] and P[k, i] (halved off the diagonal)
        self._to_P = np.zeros((self.L, self.n * self.n))
        terms = np.arange(self.L)
        self._to_P[terms, self.rows * self.n + self.cols] = np.where(self._diagonal, 1.0, 0.5)
        self._to_P[terms, self.cols * self.n + self.rows] = np.where(self._diagonal, 1.0, 0.5)

    def features(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X)
        return X[:, self.rows] * X[:, self.cols]

    def gradient(self, X: np.ndarray) -> np.ndarray:
        """Eq. (34): ``∂(x_i x_j)/∂x_i = x_j`` and ``∂(x_i x_j)/∂x_j = x_i`` (``2 x_i`` if ``i = j``)."""
        X = np.atleast_2d(X)
        G = np.zeros((X.shape[0], self.L, self.n))
        terms = np.arange(self.L)
        G[:, terms, self.rows] += X[:, self.cols]
        G[:, terms, self.cols] += X[:, self.rows]
        return G

    def to_matrix(self, W: np.ndarray) -> np.ndarray:
        """Symmetric ``P`` with ``W'φ(x) = x'Px``."""
        W = np.asarray(W, float)
        if W.shape != (self.L,):
            raise ConfigError("weights", f"expected {self.L} weights, got shape {W.shape}")
        return (W @ self._to_P).reshape(self.n, self.n)

    def from_matrix(self, P: np.ndarray) -> np.ndarray:
        """Weights ``W`` with ``W'φ(x) = x'Px`` (``P`` is symmetrized first)."""
        P = np.asarray(P, float)
        if P.shape != (self.n, self.n):
            raise ConfigError("P", f"expected shape ({self.n}, {self.n}), got {P.shape}")
        S = 0.5 * (P + P.T)
        return np.where(self._diagonal, 1.0, 2.0) * S[self.rows, self.cols]


class CallableBasis:
    """A user basis from per-state callables (for the nonlinear case, eq. 18).

    Parameters
    ----------
    phi
        ``phi(x) -> (L,)`` for one state ``x`` of shape ``(n,)``.
    grad_phi
        ``grad_phi(x) -> (L, n)``: the Jacobian of ``phi`` at ``x``.
    n, L
        State dimension and number of features.
    """

    def __init__(self, phi: Callable[[np.ndarray], np.ndarray], grad_phi: Callable[[np.ndarray], np.ndarray],
                 n: int, L: int) -> None:
        self.phi, self.grad_phi, self.n, self.L = phi, grad_phi, int(n), int(L)
        probe = np.zeros(self.n)
        if np.shape(phi(probe)) != (self.L,):
            raise ConfigError("basis.phi", f"expected phi(x) of shape ({self.L},), got {np.shape(phi(probe))}")
        if np.shape(grad_phi(probe)) != (self.L, self.n):
            raise ConfigError("basis.grad_phi",
                              f"expected grad_phi(x) of shape ({self.L}, {self.n}), got {np.shape(grad_phi(probe))}")

    def features(self, X: np.ndarray) -> np.ndarray:
        return np.array([self.phi(x) for x in np.atleast_2d(X)], dtype=float)

    def gradient(self, X: np.ndarray) -> np.ndarray:
        return np.array([self.grad_phi(x) for x in np.atleast_2d(X)], dtype=float)
