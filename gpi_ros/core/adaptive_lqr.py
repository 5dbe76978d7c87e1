"""Certainty-equivalence adaptive LQR: identify the model by recursive least squares, then CARE.

The competitor a control engineer would pick instead of a model-free learner. It is fed the
same samples ``(t_k, x_k, u_k)`` as the integral-RL learners (``u_k`` applied over
``[t_{k-1}, t_k)``, zero-order hold) and cuts them into the same sub-intervals
``[t_l, t_{l+1}]`` (:class:`~gpi_ros.core.windowing.WindowedLearner`). Along ``x' = Ax + Bu``
every sub-interval gives ``n`` linear equations in the unknown model (integral form, exact in
continuous time; trapezoidal rule on ``x``, exact on the held ``u`` as for the learners):

.. math::
    x(t_{l+1}) - x(t_l) = A \\int_{t_l}^{t_{l+1}} x\\,dτ + B \\int_{t_l}^{t_{l+1}} u\\,dτ .

``model: AB`` (knows neither, like the off-policy learner) regresses ``y_l = Δx_l`` on
``z_l = [∫x; ∫u]`` for ``Θ = [A B]``; ``model: A`` (knows ``B``, like GPI) regresses
``y_l = Δx_l - B∫u`` on ``z_l = ∫x`` for ``Θ = A``. Recursive least squares in information
form: ``G ← λG + z_l z_l'``, ``H ← λH + z_l y_l'`` per sub-interval (``λ = e^{-h/τ}`` with the
forgetting time constant ``τ``, 1 without forgetting), and ``Θ' = G⁻¹H`` at each decision:
the exponentially weighted least-squares estimate that the classical covariance recursion
computes, without its loss of accuracy on ill-conditioned data.

At each window end (every ``T``) the estimate is used as if it were true (certainty
equivalence): ``K = R⁻¹B̂'P̂`` with ``P̂`` the stabilizing solution of the CARE of ``(Â, B̂)``.

Excitation check (its own): a decision is refused while the regressor is not exciting,
``cond(D^{-1/2} G D^{-1/2})^{1/2} > cond_max`` with ``D = diag(G)`` (the condition number of
the column-normalized stacked regressor ``[z_1'; z_2'; ...]``). Under ``u = -Kx`` alone
``∫u = -K∫x`` and ``model: AB`` is rank deficient (the same rank condition as the
off-policy learner), hence its default probing signal; ``model: A`` needs only ``∫x`` to
span the state space and, like GPI, does not probe by default.

Detection and restart are those of the learners (:class:`~gpi_ros.core.detection.ChangeDetector`):
once a model is accepted, each finished sub-interval's prediction error
``|y_l - Θ̂'z_l| / |Δx_l| > δ2`` on ``detect_consecutive`` sub-intervals in a row means the
dynamics changed: the statistics are cleared, the policy returns to the safe ``K0`` and
probing (if configured) starts again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import schur

from .basis import QuadraticBasis
from .detection import ChangeDetector
from .errors import ConfigError
from .events import REJECTED, RESTART, UPDATE, LearnerEvent
from .probing import ProbingConfig
from .validation import as_matrix, check_pd, check_psd, choice, integer, positive
from .windowing import RowBuffer, WindowedLearner

MODELS = ("AB", "A")


@dataclass(frozen=True)
class AdaptiveLqrConfig:
    """Settings of the adaptive LQR.

    Attributes
    ----------
    model
        ``"AB"``: identify ``A`` and ``B`` (needs nothing); ``"A"``: identify ``A``, ``B`` known.
    T, n
        Decision period (s) and sub-intervals (identification rows) per period.
    forgetting
        Time constant (s) of the exponential forgetting of old rows (0 = none): a detected change
        clears the statistics, and forgetting lets the estimate follow a slow drift that the
        detection does not catch (10 s: the data of the last few decision periods dominate).
    cond_max
        Largest accepted condition number of the normalized regressor (excitation check).
    tol
        Relative gain change below which a decision is not reported (the estimate is settled).
    delta2, detect_consecutive, detect_rise, noise_floor
        Change detection on the normalized prediction error (module docstring). ``detect_rise``
        is the learners' rise rule (:class:`~gpi_ros.core.detection.ChangeDetector`), default 0
        here (``delta2`` alone): with 100 this learner restarts during chain4_drift's drift
        instead of after it, its forgetting keeps the drift's rows and it ends the constant phase
        after the drift 9.7 % off K* (1.3e-5 % with 0; its J there 0.049 against 0.121), while its
        step detections are already 0.10-0.60 s with ``delta2`` (docs/suite.md).
    probing
        :class:`~gpi_ros.core.probing.ProbingConfig`; default (None): :data:`RESTART_PROBING`
        (0.05 N sines for 4 s after every (re)start) for ``model: AB``, none for ``model: A``.
        This learner probes on (re)start only (``when: restart``, ``scale: absolute``; fields a
        mapping leaves out take these values): the learner-managed ``when: auto`` of the
        model-free learners is refused.
    max_gap
        Longest step (s) treated as data (default ``T/n``).
    """

    model: str = "AB"
    T: float = 1.0
    n: int = 20
    forgetting: float = 10.0
    cond_max: float = 1e5
    tol: float = 1e-6
    delta2: float = 0.1
    detect_consecutive: int = 2
    detect_rise: float = 0.0
    noise_floor: float = 0.0
    probing: ProbingConfig | None = None
    max_gap: float | None = None

    def validated(self) -> "AdaptiveLqrConfig":
        """Checked copy (the probing default resolved); raises :class:`ConfigError` naming the field."""
        model = choice(self.model, "model", MODELS)
        T = positive(self.T, "T")
        n = integer(self.n, "n", minimum=1)
        if self.probing is None:
            probing = RESTART_PROBING if model == "AB" else replace(RESTART_PROBING, kind="none")
        elif isinstance(self.probing, ProbingConfig):
            probing = self.probing
        else:
            probing = replace(RESTART_PROBING, **dict(self.probing))
        if probing.kind != "none" and probing.when != "restart":
            raise ConfigError("probing.when", f"adaptive_lqr probes after each (re)start only: expected 'restart', "
                              f"got {probing.when!r}")
        return replace(self, model=model, T=T, n=n,
                       forgetting=positive(self.forgetting, "forgetting", allow_zero=True),
                       cond_max=positive(self.cond_max, "cond_max"), tol=positive(self.tol, "tol", allow_zero=True),
                       delta2=positive(self.delta2, "delta2"),
                       detect_consecutive=integer(self.detect_consecutive, "detect_consecutive", minimum=1),
                       noise_floor=positive(self.noise_floor, "noise_floor", allow_zero=True),
                       detect_rise=positive(self.detect_rise, "detect_rise", allow_zero=True),
                       probing=probing.resolved(T, 1),
                       max_gap=T / n if self.max_gap is None else positive(self.max_gap, "max_gap"))


#: The adaptive LQR's probing: 0.05 N sines for 4 s after every (re)start of learning.
RESTART_PROBING = ProbingConfig(amplitude=0.05, duration=4.0, when="restart", scale="absolute")


class AdaptiveLqr(WindowedLearner):
    """Recursive least-squares identification + CARE on the estimate, fed like the learners.

    Parameters
    ----------
    n_states, n_inputs
        Dimensions of ``x`` and ``u``.
    Q, R
        Cost weights (eq. 2).
    K0
        Stabilizing initial (safe) gain, shape ``(m, n)``.
    B
        Known input matrix ``(n, m)`` for ``model: A`` (ignored for ``AB``).
    config
        :class:`AdaptiveLqrConfig`.
    """

    def __init__(self, n_states: int, n_inputs: int, Q: np.ndarray, R: np.ndarray, K0: np.ndarray,
                 B: np.ndarray | None = None, config: AdaptiveLqrConfig | None = None) -> None:
        n, m = int(n_states), int(n_inputs)
        self.config = (config or AdaptiveLqrConfig()).validated()
        super().__init__(n, m, self.config.T, self.config.n, self.config.max_gap, 0.0, self.config.probing)
        self.Q = as_matrix(Q, "Q", (n, n))
        check_psd(self.Q, "Q")
        self.R = as_matrix(R, "R", (m, m))
        check_pd(self.R, "R")
        self.K0 = as_matrix(K0, "initial_gain", (m, n))
        self.known_B = self.config.model == "A"
        if self.known_B:
            if B is None:
                raise ConfigError("B", "model: A needs the input matrix B")
            self.B = as_matrix(B, "B", (n, m))
        else:
            self.B = None
        self.p = n if self.known_B else n + m  # regressor size
        self.basis = QuadraticBasis(n)
        self._rows = RowBuffer(2, x_start=(n,), x_end=(n,), Ix=(n,), Iu=(m,))
        self._lam = math.exp(-self.config.T / self.config.n / self.config.forgetting) if self.config.forgetting else 1.0
        self._G = np.zeros((self.p, self.p))
        self._H = np.zeros((self.p, n))
        self._rows_since_restart = 0
        self._theta: np.ndarray | None = None  # accepted estimate Θ' (p, n), None after a (re)start
        self._K = self.K0.copy()
        self._P = np.zeros((n, n))
        self.iteration = 0
        self._detector = ChangeDetector(self.config.delta2, self.config.detect_consecutive, self.config.noise_floor,
                                        0.0, rise=self.config.detect_rise)

    # ------------------------------------------------------------------ policy
    @property
    def gain(self) -> np.ndarray | None:
        """Current gain while not probing (then ``u = -Kx`` exactly), else None."""
        return None if self.probing_active else self._K

    @property
    def policy_gain(self) -> np.ndarray:
        """Current certainty-equivalence gain ``K`` (probing comes on top of ``-Kx``)."""
        return self._K

    @property
    def value_matrix(self) -> np.ndarray:
        """``P̂`` of the CARE on the last accepted estimate (zeros before)."""
        return self._P

    @property
    def weights(self) -> np.ndarray:
        """``P̂`` as quadratic-basis weights (for the events and the nodes' status)."""
        return self.basis.from_matrix(self._P)

    @property
    def model_estimate(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(Â, B̂)`` of the last accepted estimate (``B̂ = B`` for ``model: A``), None before."""
        if self._theta is None:
            return None
        n = self.n_states
        A = self._theta[:n].T
        B = self.B if self.known_B else self._theta[n:].T
        return A, B

    @property
    def last_residual_normalized(self) -> float:
        """Normalized prediction error of the last finished sub-interval."""
        return self._detector.last_ratio

    def act(self, t: float, x: np.ndarray) -> np.ndarray:
        """``u = -Kx + e(t)``."""
        return -self._K @ np.asarray(x, float) + self.probing(t)

    def notify_state_reset(self, t: float) -> list[LearnerEvent]:
        """A state jump is not a trajectory: drop the open sub-interval (the model is kept)."""
        return [self.interrupt(t, "plant state reset: window dropped")]

    # ------------------------------------------------------------ integrals
    def _start_window(self, t: float, x: np.ndarray) -> None:
        self._rows.open(new_window=True, x_start=x)

    def _accumulate(self, x_prev: np.ndarray, dt: np.ndarray, X: np.ndarray, U: np.ndarray) -> None:
        """``∫x`` by the trapezoidal rule, ``∫u`` exactly (held over each step)."""
        S = self._rows
        Xall = np.concatenate((x_prev[None], X))
        S.Ix[S.ptr] += (0.5 * dt) @ (Xall[:-1] + Xall[1:])
        S.Iu[S.ptr] += dt @ U

    def _accumulate_one(self, x_prev: np.ndarray, dt: float, x: np.ndarray, u: np.ndarray) -> None:
        S = self._rows
        S.Ix[S.ptr] += (0.5 * dt) * (x_prev + x)
        S.Iu[S.ptr] += dt * u

    def _regression_row(self, row: int) -> tuple[np.ndarray, np.ndarray, float]:
        """``(z_l, y_l, |Δx_l|)`` of a finished sub-interval (module docstring)."""
        S = self._rows
        dx = S.x_end[row] - S.x_start[row]
        if self.known_B:
            return S.Ix[row].copy(), dx - self.B @ S.Iu[row], float(np.sqrt(dx @ dx))
        return np.concatenate((S.Ix[row], S.Iu[row])), dx, float(np.sqrt(dx @ dx))

    # ------------------------------------------------------------- decisions
    def _finish_subinterval(self, t: float, x: np.ndarray, last: bool) -> tuple[list[LearnerEvent], bool]:
        self._rows.close(x_end=x)
        z, y, scale = self._regression_row(self._rows.last)
        if self._theta is not None:  # detection: prediction error of the accepted model
            err = y - z @ self._theta
            eps = float(np.sqrt(err @ err))
            if self._detector.update(eps, scale):
                reason = self._detector.reason("|y_l - Θ'z_l|/|Δx_l|")
                return [self._restart(t, reason, eps, self._detector.last_ratio)], True
        self._G = self._lam * self._G + np.outer(z, z)
        self._H = self._lam * self._H + np.outer(z, y)
        self._rows_since_restart += 1
        if last:
            event = self._decide(t)
            return ([] if event is None else [event]), False
        self._rows.open(new_window=False, x_start=x)
        return [], False

    def excitation(self) -> float:
        """Condition number of the column-normalized regressor since the last (re)start (inf if singular)."""
        d = np.sqrt(np.diag(self._G))
        if self._rows_since_restart < self.p or not np.all(d > 0):
            return float("inf")
        S = self._G / np.outer(d, d)
        ev = np.linalg.eigvalsh(S)
        return float(math.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else float("inf")

    def _decide(self, t: float) -> LearnerEvent | None:
        """Window end: excitation check, least-squares estimate, CARE on it."""
        cond = self.excitation()
        if not cond <= self.config.cond_max:
            return self._event(t, REJECTED, f"window refused: regressor cond = {cond:.3g} > cond_max = "
                               f"{self.config.cond_max:g} (not enough excitation)", float("nan"), cond)
        d = np.sqrt(np.diag(self._G))
        theta = np.linalg.solve(self._G / np.outer(d, d), self._H / d[:, None]) / d[:, None]  # Θ' = G⁻¹H
        n = self.n_states
        A_hat = theta[:n].T
        B_hat = self.B if self.known_B else theta[n:].T
        P = care(A_hat, B_hat, self.Q, self.R)
        if P is None:
            return self._event(t, REJECTED, "window refused: no stabilizing CARE solution for the estimate",
                               float("nan"), cond)
        K = np.linalg.solve(self.R, B_hat.T @ P)
        if not (np.all(np.isfinite(K)) and np.max(np.linalg.eigvals(A_hat - B_hat @ K).real) < 0):
            return self._event(t, REJECTED, "window refused: CARE solution of the estimate not stabilizing",
                               float("nan"), cond)
        first = self._theta is None
        self._theta = theta
        self._detector.new_estimate()
        change = float(np.linalg.norm(K - self._K) / max(np.linalg.norm(K), np.finfo(float).tiny))
        self._K, self._P = K, P
        if not first and change <= self.config.tol:
            return None
        self.iteration += 1
        return self._event(t, UPDATE, f"CARE on the estimate from {self._rows_since_restart} rows, "
                           f"regressor cond = {cond:.3g}, gain change {change:.3g}", float("nan"), cond)

    def _restart(self, t: float, reason: str, residual: float, normalized: float) -> LearnerEvent:
        self._G[:] = 0.0
        self._H[:] = 0.0
        self._rows_since_restart = 0
        self._theta = None
        self._K = self.K0.copy()
        self._P = np.zeros_like(self._P)
        self._detector.new_estimate()
        self.probing.restart(t)
        return LearnerEvent(t=t, iteration=self.iteration, kind=RESTART, reason=reason, residual=residual,
                            residual_normalized=normalized, cond_phi=float("nan"), weights=self.weights,
                            gain=self._K.copy())

    def _event(self, t: float, kind: str, reason: str, normalized: float, cond: float) -> LearnerEvent:
        return LearnerEvent(t=t, iteration=self.iteration, kind=kind, reason=reason, residual=float("nan"),
                            residual_normalized=normalized, cond_phi=cond, weights=self.weights,
                            gain=self._K.copy())

    def _on_interrupt(self, t: float, reason: str, reset_weights: bool) -> LearnerEvent:
        self._detector.reset()
        if reset_weights:
            return self._restart(t, reason, float("nan"), float("nan"))
        return self._event(t, REJECTED, reason, float("nan"), float("nan"))


def care(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray | None:
    """Stabilizing solution of ``A'P + PA - PBR⁻¹B'P + Q = 0`` (eq. 5), or None if there is none.

    Laub's method: the real Schur form of the Hamiltonian
    ``H = [[A, -BR⁻¹B'], [-Q, -A']]`` ordered with the stable eigenvalues first,
    ``H Z = Z T``; the first ``n`` Schur vectors span the stable invariant subspace
    ``[I; P]``, so ``P = Z₂₁ Z₁₁⁻¹``. One ``2n x 2n`` Schur decomposition, without
    scipy's balancing and generalized (QZ) pencil: the per-decision cost matters here;
    the tests compare it with python-control's ``lqr``.
    """
    n = A.shape[0]
    H = np.block([[A, -B @ np.linalg.solve(R, B.T)], [-Q, -A.T]])
    if not np.all(np.isfinite(H)):
        return None
    try:
        _, Z, stable = schur(H, output="real", sort="lhp")
        if stable != n:  # eigenvalues on the imaginary axis: no stabilizing solution
            return None
        P = np.linalg.solve(Z[:n, :n].T, Z[n:, :n].T).T
    except (np.linalg.LinAlgError, ValueError):
        return None
    P = 0.5 * (P + P.T)
    return P if np.all(np.isfinite(P)) else None
