"""Model-based reference solutions: LQR (CARE), policy values (Lyapunov), Kleinman.

These know ``A`` and ``B``; the learners do not. The runner and the tests use them
as the independent truth a learner is compared against.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from .errors import ConfigError
from .validation import as_matrix, check_pd, check_psd


@dataclass(frozen=True)
class LqrSolution:
    """Solution of the infinite-horizon LQ problem, eq. (4)-(5).

    Attributes
    ----------
    K
        Optimal gain ``K = R^{-1} B' P`` (``u = -K x``), shape ``(m, n)``.
    P
        Stabilizing solution of ``A'P + PA - P B R^{-1} B' P + Q = 0``.
    E
        Closed-loop eigenvalues of ``A - B K``.
    """

    K: np.ndarray
    P: np.ndarray
    E: np.ndarray


def check_lq_problem(A, B, Q, R, prefix: str = "") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate and convert an LQ problem; errors name ``prefix.A`` etc."""
    p = f"{prefix}." if prefix else ""
    A = as_matrix(A, f"{p}A")
    n = A.shape[0]
    A = as_matrix(A, f"{p}A", (n, n))
    B = as_matrix(B, f"{p}B")
    if B.shape[0] != n and B.shape == (1, n):
        B = B.T
    B = as_matrix(B, f"{p}B", (n, None))
    m = B.shape[1]
    Q = as_matrix(Q, f"{p}Q", (n, n))
    R = as_matrix(R, f"{p}R", (m, m))
    check_psd(Q, f"{p}Q")
    check_pd(R, f"{p}R")
    return A, B, Q, R


def unstabilizable_modes(A, B, rtol: float = 1e-9) -> np.ndarray:
    """Eigenvalues of ``A`` that no input through ``B`` can move and that are not asymptotically stable.

    The Popov-Belevitch-Hautus test: ``λ`` (an eigenvalue of ``A``) is uncontrollable when
    ``rank [A - λI, B] < n``, here when the smallest singular value of ``[A - λI, B]`` is at
    most ``rtol (‖A‖ + ‖B‖)``; ``(A, B)`` is stabilizable when every uncontrollable ``λ`` has
    ``Re λ < 0``. An undamped structure's modes sit on the imaginary axis, so a mode the
    actuator cannot reach (a symmetric chain driven at its centre, a mass cut off by a broken
    spring) makes the LQ problem of eq. (4)-(5) unsolvable: no gain stabilizes it, learned or
    designed. Returns those eigenvalues (empty when stabilizable), each conjugate pair once.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float).reshape(A.shape[0], -1)
    scale = np.linalg.norm(A, 2) + np.linalg.norm(B, 2)
    found = []
    for lam in np.linalg.eigvals(A):
        if lam.real < -rtol * scale or lam.imag < 0:
            continue
        pencil = np.hstack([A - lam * np.eye(A.shape[0]), B])
        if np.linalg.svd(pencil, compute_uv=False)[-1] <= rtol * scale:
            found.append(lam)
    return np.array(found)


def describe_modes(modes: np.ndarray) -> str:
    """``0, ±1.732j`` style text of eigenvalues (conjugate pairs given once, upper half-plane)."""
    def one(lam: complex) -> str:
        if abs(lam.imag) <= 1e-9 * max(1.0, abs(lam)):
            return f"{lam.real:.4g}"
        return f"{lam.real:.4g} ± {abs(lam.imag):.4g}j" if abs(lam.real) > 1e-9 else f"±{abs(lam.imag):.4g}j"
    return ", ".join(dict.fromkeys(one(complex(lam)) for lam in modes))


def lqr(A, B, Q, R) -> LqrSolution:
    """Optimal LQR gain via python-control's ``control.lqr`` (eq. 4-5)."""
    A, B, Q, R = check_lq_problem(A, B, Q, R)
    stuck = unstabilizable_modes(A, B)
    if stuck.size:  # (control.lqr then returns a gain that leaves those modes where they are)
        raise ConfigError("B", f"(A, B) is not stabilizable: the mode(s) at {describe_modes(stuck)} cannot be "
                               "moved by the input (PBH test), so no stabilizing LQR solution exists")
    try:
        K, P, E = control.lqr(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ConfigError("A", f"no stabilizing LQR solution for this (A, B, Q, R): {exc}") from None
    return LqrSolution(K=np.asarray(K, float), P=np.asarray(P, float), E=np.asarray(E))


def care_residual(A, B, Q, R, P) -> np.ndarray:
    """Riccati residual ``A'P + PA - P B R^{-1} B' P + Q`` (zero at the solution of eq. 5)."""
    return A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q


def policy_value(A, B, K, Q, R) -> np.ndarray:
    """``P`` of the value ``V(x) = x'Px`` of the linear policy ``u = -Kx`` (eq. 9).

    Solves ``(A - BK)'P + P(A - BK) + Q + K'RK = 0``, the linear-quadratic form of
    eq. (10); meaningful (``P`` positive definite) only when ``A - BK`` is Hurwitz.
    """
    Acl = A - B @ K
    P = solve_continuous_lyapunov(Acl.T, -(Q + K.T @ R @ K))
    return 0.5 * (P + P.T)


def kleinman(A, B, Q, R, K0, iterations: int = 30) -> list[np.ndarray]:
    """Model-based policy iteration (Kleinman 1968): the exact counterpart of eq. (16)-(17).

    Returns the gains ``[K0, K1, ...]``; ``K_{i+1} = R^{-1} B' P_i`` with ``P_i`` the
    value of ``K_i``. From a stabilizing ``K0`` they converge to the CARE gain.
    """
    gains = [np.asarray(K0, float)]
    for _ in range(iterations):
        P = policy_value(A, B, gains[-1], Q, R)
        gains.append(np.linalg.solve(R, B.T @ P))
    return gains


def is_hurwitz(M: np.ndarray) -> bool:
    """True when every eigenvalue of ``M`` has a negative real part."""
    return bool(np.max(np.linalg.eigvals(M).real) < 0.0)
