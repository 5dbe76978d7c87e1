"""Value-function bases: the quadratic basis of eq. (21)/(33), even polynomials and user bases.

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


class PolynomialBasis:
    """All monomials ``x^α`` of the total degrees in ``degrees`` (e.g. ``(2, 4)``).

    For a plant with odd nonlinearities (a cubic spring) the value function is even and its
    Taylor series around ``x = 0`` starts with ``x'P*x``, ``P*`` the CARE solution of the
    linearization, then quartic terms. The degree-2 block comes first, in the order of
    :class:`QuadraticBasis` (so its weights map to ``P`` the same way); each following degree
    in lexicographic order of the exponents. ``L = Σ_d C(n + d - 1, d)`` (45 for ``n = 4``,
    degrees 2 and 4). The Jacobian is exact: ``∂x^α/∂x_i = α_i x^(α - e_i)``.

    Parameters
    ----------
    n
        State dimension.
    degrees
        Increasing total degrees, the first one 2 (the quadratic part the gain is read from).
    """

    def __init__(self, n: int, degrees: tuple[int, ...] = (2, 4)) -> None:
        self._quadratic = QuadraticBasis(n)
        self.n = self._quadratic.n
        degrees = tuple(degrees)
        if not degrees or degrees[0] != 2 or any(
                isinstance(d, bool) or not isinstance(d, (int, np.integer)) for d in degrees) or \
                any(b <= a for a, b in zip(degrees, degrees[1:])):
            raise ConfigError("basis.degrees", f"expected increasing integer degrees starting with 2, got {degrees!r}")
        self.degrees = tuple(int(d) for d in degrees)
        q = self._quadratic
        blocks = [np.eye(self.n, dtype=int)[q.rows] + np.eye(self.n, dtype=int)[q.cols]]
        for d in self.degrees[1:]:
            blocks.append(np.array(sorted(monomial_exponents(self.n, d), reverse=True), dtype=int))
        self.exponents = np.concatenate(blocks)  # (L, n)
        self.L = self.exponents.shape[0]
        self.L2 = q.L
        # exponents of each partial derivative (clipped at 0 where the factor α_i is 0 anyway)
        self._d_exponents = np.maximum(self.exponents[None, :, :] - np.eye(self.n, dtype=int)[:, None, :], 0)
        self._top = int(self.exponents.max())
        self._state = np.arange(self.n)
        # flat indices into the (n, top + 1) table of powers x_i^p: one gather per product
        self._f_index = self._state[None, :] * (self._top + 1) + self.exponents                  # (L, n)
        self._g_index = self._state[None, None, :] * (self._top + 1) + self._d_exponents         # (n, L, n)
        self._g_factor = self.exponents.T.astype(float)                                          # (n, L)

    def _powers(self, X: np.ndarray) -> np.ndarray:
        """``x_i^p`` for ``p = 0 ... top``, flattened per sample: shape ``(N, n (top + 1))``."""
        pw = np.empty((X.shape[0], self.n, self._top + 1))
        pw[:, :, 0] = 1.0
        for p in range(1, self._top + 1):
            pw[:, :, p] = pw[:, :, p - 1] * X
        return pw.reshape(X.shape[0], -1)

    def features(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, float))
        return np.prod(self._powers(X)[:, self._f_index], axis=2)

    def gradient(self, X: np.ndarray) -> np.ndarray:
        """``G[k, j, i] = α_ji x_k^(α_j - e_i)``."""
        X = np.atleast_2d(np.asarray(X, float))
        powers = np.prod(self._powers(X)[:, self._g_index], axis=3) * self._g_factor  # (N, n, L)
        return np.transpose(powers, (0, 2, 1))

    def quadratic_matrix(self, W: np.ndarray) -> np.ndarray:
        """``P`` of the degree-2 part ``x'Px`` of ``W'φ(x)`` (the value's Hessian / 2 at 0)."""
        W = np.asarray(W, float)
        if W.shape != (self.L,):
            raise ConfigError("weights", f"expected {self.L} weights, got shape {W.shape}")
        return self._quadratic.to_matrix(W[: self.L2])

    def from_quadratic(self, W2: np.ndarray) -> np.ndarray:
        """Weights whose value is the quadratic ``W2'φ_2(x)`` (higher degrees zero)."""
        W = np.zeros(self.L)
        W[: self.L2] = W2
        return W


def monomial_exponents(n: int, degree: int) -> list[tuple[int, ...]]:
    """Every exponent vector of ``n`` non-negative integers summing to ``degree``."""
    if n == 1:
        return [(degree,)]
    return [(first, *rest) for first in range(degree, -1, -1) for rest in monomial_exponents(n - 1, degree - first)]


def make_basis(spec, n: int):
    """A basis from its scenario entry: ``"quadratic"`` (default, eq. 21) or
    ``{"type": "polynomial", "degrees": [2, 4]}`` (:class:`PolynomialBasis`)."""
    if spec is None or spec == "quadratic" or spec == {"type": "quadratic"}:
        return QuadraticBasis(n)
    if isinstance(spec, dict) and spec.get("type") == "polynomial":
        unknown = sorted(set(spec) - {"type", "degrees"})
        if unknown:
            raise ConfigError(f"basis.{unknown[0]}", "unknown field; allowed: degrees, type")
        degrees = spec.get("degrees", [2, 4])
        if not isinstance(degrees, (list, tuple)):
            raise ConfigError("basis.degrees", f"expected a list of degrees, got {degrees!r}")
        return PolynomialBasis(n, tuple(degrees))
    raise ConfigError("basis", f"expected 'quadratic' or {{type: polynomial, degrees: [2, 4]}}, got {spec!r}")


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
