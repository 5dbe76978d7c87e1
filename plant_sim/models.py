"""Plant models: pure functions of explicit state, parameters passed in.

* :class:`LinearPlant` -- ``x' = A x + B u`` stepped by an exact zero-order hold.
* :class:`MassSpringChain` -- N masses in a line, springs between neighbours and to
  both walls; with N = 2 it is eq. (28) of the seed paper.
* :class:`NonlinearPlant` -- ``x' = f(x) + g(x) u`` (eq. 18) stepped by RK4.
* :class:`DuffingChain` -- a mass-spring chain with cubic springs, stepped by RK4.

Models are immutable: a damage event returns a new model from
:meth:`Plant.with_parameters`. Only the plant node (or the offline runner) owns
the state ``x``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable, Mapping, Protocol

import numpy as np

from gpi_ros.core.errors import ConfigError
from gpi_ros.core.validation import as_matrix, as_vector, check_finite, finite, positive

from .zoh import ZohStep, discretize


class Plant(Protocol):
    """What the runner and the plant node need from a plant model."""

    n: int
    m: int

    def step(self, x: np.ndarray, u: np.ndarray, dt: float, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, float]:
        """Advance ``x`` by ``dt`` with ``u`` held; return ``(x_next, ∫ x'Qx + u'Ru dt)``."""

    @property
    def parameters(self) -> dict[str, float]:
        """Named physical parameters (may be empty)."""

    def with_parameters(self, updates: Mapping[str, float]) -> "Plant":
        """Return a copy with the named parameters changed (validated)."""

    def linearization(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(A, B)`` of a linear model, or None for a nonlinear plant."""


_ELEMENT = re.compile(r"^([AB])\[(\d+),(\d+)\]$")


@dataclass(frozen=True, eq=False)
class LinearPlant:
    """Linear time-invariant plant ``x' = A x + B u``.

    Its parameters are the matrix elements, named ``"A[i,j]"`` / ``"B[i,j]"``
    with 1-based indices (e.g. ``{"A[4,3]": -1.3}``).
    """

    A: np.ndarray
    B: np.ndarray

    def __post_init__(self) -> None:
        A = as_matrix(self.A, "plant.A")
        if A.shape[0] != A.shape[1]:
            raise ConfigError("plant.A", f"expected a square matrix, got shape {A.shape}")
        B = as_matrix(self.B, "plant.B")
        if B.shape[0] != A.shape[0]:
            if B.shape[0] == 1 and B.shape[1] == A.shape[0]:
                B = B.T  # a flat list given for a single input column
            else:
                raise ConfigError("plant.B", f"expected {A.shape[0]} rows (one per state), got shape {B.shape}")
        A.setflags(write=False)
        B.setflags(write=False)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Input dimension."""
        return self.B.shape[1]

    @property
    def parameters(self) -> dict[str, float]:
        return {}

    def linearization(self) -> tuple[np.ndarray, np.ndarray]:
        return self.A, self.B

    def zoh(self, dt: float, Q: np.ndarray, R: np.ndarray) -> ZohStep:
        """Exact ZOH discretization (cached per ``dt, Q, R``)."""
        return _cached_zoh(self.A.tobytes(), self.B.tobytes(), self.n, self.m, float(dt),
                           np.asarray(Q, float).tobytes(), np.asarray(R, float).tobytes())

    def step(self, x: np.ndarray, u: np.ndarray, dt: float, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, float]:
        return self.zoh(dt, Q, R).step(x, u)

    def with_parameters(self, updates: Mapping[str, float]) -> "LinearPlant":
        A, B = self.A.copy(), self.B.copy()
        for name, value in updates.items():
            match = _ELEMENT.match(str(name).replace(" ", ""))
            if match is None:
                raise ConfigError(name, 'unknown parameter: a linear plant takes "A[i,j]" or "B[i,j]" (1-based)')
            target = A if match.group(1) == "A" else B
            i, j = int(match.group(2)) - 1, int(match.group(3)) - 1
            if not (0 <= i < target.shape[0] and 0 <= j < target.shape[1]):
                raise ConfigError(name, f"index out of range for a matrix of shape {target.shape}")
            target[i, j] = finite(value, name)
        return LinearPlant(A, B)


@lru_cache(maxsize=64)
def _cached_zoh(A: bytes, B: bytes, n: int, m: int, dt: float, Q: bytes, R: bytes) -> ZohStep:
    return discretize(np.frombuffer(A).reshape(n, n), np.frombuffer(B).reshape(n, m), dt,
                      np.frombuffer(Q).reshape(n, n), np.frombuffer(R).reshape(m, m))


class MassSpringChain(LinearPlant):
    """N masses on a line joined by N + 1 springs (wall, m1, ..., mN, wall).

    State ``x = [q1, q1', q2, q2', ...]`` (displacement and velocity of each mass),
    input ``u`` = forces on the actuated masses. For N = 2 with springs
    ``[k1, k2, k3]`` and the force on mass 2 this is eq. (28) of the seed paper:

    .. math::
        A = \\begin{bmatrix} 0 & 1 & 0 & 0 \\\\ -\\frac{k_1 + k_2}{m_1} & 0 & \\frac{k_2}{m_1} & 0 \\\\
            0 & 0 & 0 & 1 \\\\ \\frac{k_2}{m_2} & 0 & -\\frac{k_2 + k_3}{m_2} & 0 \\end{bmatrix},
        \\quad B = [0, 0, 0, 1/m_2]^T .

    Parameters
    ----------
    masses
        ``[m1, ..., mN]`` in kg, each > 0.
    springs
        ``[k1, ..., k{N+1}]`` in N/m, each >= 0; ``k1`` ties mass 1 to the left wall,
        ``k{N+1}`` ties mass N to the right wall.
    actuated
        1-based indices of the masses a force acts on (default: the last one).
    """

    def __init__(self, masses, springs, actuated=None) -> None:
        masses = as_vector(masses, "plant.masses")
        springs = as_vector(springs, "plant.springs")
        N = masses.shape[0]
        if springs.shape[0] != N + 1:
            raise ConfigError("plant.springs", f"expected {N + 1} stiffnesses for {N} masses, got {springs.shape[0]}")
        for i, mass in enumerate(masses):
            positive(mass, f"plant.masses[{i}] (m{i + 1})")
        for i, k in enumerate(springs):
            positive(k, f"plant.springs[{i}] (k{i + 1})", allow_zero=True)
        actuated = [N] if actuated is None else list(actuated)
        if not actuated:
            raise ConfigError("plant.actuated", "expected at least one actuated mass")
        for a in actuated:
            if isinstance(a, bool) or not isinstance(a, (int, np.integer)) or not 1 <= a <= N:
                raise ConfigError("plant.actuated", f"expected 1-based mass indices in 1..{N}, got {a!r}")
        A = np.zeros((2 * N, 2 * N))
        for i in range(N):
            A[2 * i, 2 * i + 1] = 1.0
            A[2 * i + 1, 2 * i] = -(springs[i] + springs[i + 1]) / masses[i]
            if i > 0:
                A[2 * i + 1, 2 * (i - 1)] = springs[i] / masses[i]
            if i < N - 1:
                A[2 * i + 1, 2 * (i + 1)] = springs[i + 1] / masses[i]
        B = np.zeros((2 * N, len(actuated)))
        for col, a in enumerate(actuated):
            B[2 * (a - 1) + 1, col] = 1.0 / masses[a - 1]
        super().__init__(A, B)
        object.__setattr__(self, "masses", masses)
        object.__setattr__(self, "springs", springs)
        object.__setattr__(self, "actuated", tuple(int(a) for a in actuated))

    @property
    def parameters(self) -> dict[str, float]:
        names = {f"m{i + 1}": float(v) for i, v in enumerate(self.masses)}
        names.update({f"k{i + 1}": float(v) for i, v in enumerate(self.springs)})
        return names

    def with_parameters(self, updates: Mapping[str, float]) -> "MassSpringChain":
        masses, springs = self.masses.copy(), self.springs.copy()
        for name, value in updates.items():
            match = re.fullmatch(r"([mk])(\d+)", str(name))
            index = int(match.group(2)) - 1 if match else -1
            target = masses if match and match.group(1) == "m" else springs
            if match is None or not 0 <= index < target.shape[0]:
                known = ", ".join(self.parameters)
                raise ConfigError(str(name), f"unknown parameter; this plant has {known}")
            target[index] = finite(value, str(name))
        try:
            return MassSpringChain(masses, springs, self.actuated)
        except ConfigError as exc:
            raise ConfigError(exc.field.replace("plant.", ""), exc.detail) from None


@dataclass(frozen=True, eq=False)
class NonlinearPlant:
    """Input-affine nonlinear plant ``x' = f(x) + g(x) u`` (eq. 18 of the seed paper).

    Stepped by classical RK4 with ``substeps`` sub-steps per call; the running cost
    ``x'Qx + u'Ru`` is integrated by the same RK4 as an extra state.

    Parameters
    ----------
    f
        Drift, ``f(x) -> (n,)``.
    g
        Input map, ``g(x) -> (n, m)``.
    n, m
        State and input dimensions.
    substeps
        RK4 sub-steps per :meth:`step`.
    params
        Named parameters passed to ``f`` and ``g`` as keyword arguments (may be empty).
    """

    f: Callable[..., np.ndarray]
    g: Callable[..., np.ndarray]
    n: int
    m: int
    substeps: int = 4
    params: Mapping[str, float] = field(default_factory=dict)

    @property
    def parameters(self) -> dict[str, float]:
        return dict(self.params)

    def linearization(self) -> None:
        return None

    def with_parameters(self, updates: Mapping[str, float]) -> "NonlinearPlant":
        unknown = set(updates) - set(self.params)
        if unknown:
            raise ConfigError(sorted(unknown)[0], f"unknown parameter; this plant has {', '.join(self.params) or 'none'}")
        merged = dict(self.params)
        merged.update({k: finite(v, k) for k, v in updates.items()})
        return NonlinearPlant(self.f, self.g, self.n, self.m, self.substeps, merged)

    def _rhs(self, x: np.ndarray, u: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, float]:
        dx = np.asarray(self.f(x, **self.params), float) + np.asarray(self.g(x, **self.params), float) @ u
        return dx, float(x @ Q @ x + u @ R @ u)

    def step(self, x: np.ndarray, u: np.ndarray, dt: float, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, float]:
        h = dt / self.substeps
        cost = 0.0
        for _ in range(self.substeps):
            k1, c1 = self._rhs(x, u, Q, R)
            k2, c2 = self._rhs(x + 0.5 * h * k1, u, Q, R)
            k3, c3 = self._rhs(x + 0.5 * h * k2, u, Q, R)
            k4, c4 = self._rhs(x + h * k3, u, Q, R)
            x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
            cost += (h / 6.0) * (c1 + 2 * c2 + 2 * c3 + c4)
        check_finite(x, "plant state")
        return x, cost


class DuffingChain:
    """A :class:`MassSpringChain` whose springs may also be cubic (Duffing): force ``k δ + c δ³``.

    ``δ`` is a spring's elongation (``q1`` for the left wall spring, ``q_{i+1} - q_i`` between
    masses, ``-q_N`` for the right wall spring), so

    .. math::
        \\dot x = A x + N\\,(c \\odot (E x)^{3}),

    with ``(A, B)`` of the linear chain, ``E`` (springs x n) the elongations and
    ``N = -M_v E_q' / m`` spreading each spring's cubic force on its two masses. The input map
    is constant (``g(x) = B``), so a GPI learner knows it exactly. Stepped by classical RK4
    (``substeps`` per period; at 1 kHz and |ω| ≤ 10 rad/s the local error is below 1e-12).

    :meth:`linearization` returns ``(A, B)`` of the linearization at ``x = 0`` (the linear
    chain): the model-based references (LQR, ``K*``, ``V*``) are those of the local problem,
    whose CARE solution is the quadratic part of the nonlinear optimal value.

    Parameters
    ----------
    masses, springs, actuated
        As :class:`MassSpringChain`.
    cubic
        ``[c1, ..., c{N+1}]`` in N/m³, one per spring (0: linear), each >= 0.
    substeps
        RK4 sub-steps per :meth:`step`.
    """

    def __init__(self, masses, springs, cubic, actuated=None, substeps: int = 1) -> None:
        self.linear = MassSpringChain(masses, springs, actuated)
        N = self.linear.masses.shape[0]
        cubic = as_vector(cubic, "plant.cubic")
        if cubic.shape[0] != N + 1:
            raise ConfigError("plant.cubic", f"expected {N + 1} cubic coefficients for {N} masses, got {cubic.shape[0]}")
        for i, c in enumerate(cubic):
            positive(c, f"plant.cubic[{i}] (c{i + 1})", allow_zero=True)
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise ConfigError("plant.substeps", f"expected an integer >= 1, got {substeps!r}")
        self.cubic, self.substeps = cubic, int(substeps)
        self.n, self.m = self.linear.n, self.linear.m
        E = np.zeros((N + 1, self.n))       # elongation of spring s: (E x)_s
        E[0, 0] = 1.0
        for s in range(1, N):
            E[s, 2 * s], E[s, 2 * (s - 1)] = 1.0, -1.0
        E[N, 2 * (N - 1)] = -1.0
        # the restoring force of spring s on the positions it stretches is -c δ³ ∂δ/∂q
        Nmat = np.zeros((self.n, N + 1))
        for i in range(N):
            Nmat[2 * i + 1] = -E[:, 2 * i] / self.linear.masses[i]
        active = self.cubic > 0
        self._E, self._N, self._c = E[active], Nmat[:, active] * self.cubic[active], self.cubic[active]

    @property
    def masses(self) -> np.ndarray:
        return self.linear.masses

    @property
    def actuated(self) -> tuple[int, ...]:
        return self.linear.actuated

    @property
    def parameters(self) -> dict[str, float]:
        names = self.linear.parameters
        names.update({f"c{i + 1}": float(v) for i, v in enumerate(self.cubic)})
        return names

    def with_parameters(self, updates: Mapping[str, float]) -> "DuffingChain":
        cubic = self.cubic.copy()
        linear = {}
        for name, value in updates.items():
            match = re.fullmatch(r"c(\d+)", str(name))
            if match and 1 <= int(match.group(1)) <= cubic.shape[0]:
                cubic[int(match.group(1)) - 1] = finite(value, str(name))
            else:
                linear[name] = value
        chain = self.linear.with_parameters(linear) if linear else self.linear
        try:
            return DuffingChain(chain.masses, chain.springs, cubic, chain.actuated, self.substeps)
        except ConfigError as exc:
            raise ConfigError(exc.field.replace("plant.", ""), exc.detail) from None

    def linearization(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` at ``x = 0`` (the cubic terms have zero Jacobian there)."""
        return self.linear.A, self.linear.B

    def drift(self, x: np.ndarray) -> np.ndarray:
        """``f(x) = A x + N (c ⊙ (E x)³)`` (the class docstring)."""
        return self.linear.A @ x + self._N @ ((self._E @ x) ** 3)

    def step(self, x: np.ndarray, u: np.ndarray, dt: float, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, float]:
        """RK4 on ``[x; ∫x'Qx]`` with ``u`` held; ``∫u'Ru`` is exact (``u`` constant)."""
        Bu = self.linear.B @ u
        h = dt / self.substeps
        state_cost = 0.0
        for _ in range(self.substeps):
            k1 = self.drift(x) + Bu
            x2 = x + 0.5 * h * k1
            k2 = self.drift(x2) + Bu
            x3 = x + 0.5 * h * k2
            k3 = self.drift(x3) + Bu
            x4 = x + h * k3
            k4 = self.drift(x4) + Bu
            state_cost += (h / 6.0) * (x @ Q @ x + 2 * (x2 @ Q @ x2) + 2 * (x3 @ Q @ x3) + x4 @ Q @ x4)
            x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        check_finite(x, "plant state")
        return x, float(state_cost + dt * (u @ R @ u))
