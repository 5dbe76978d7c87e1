"""Off-policy integral RL that needs neither A nor B (Jiang & Jiang, Automatica 2012).

Data come from any behaviour input ``u`` (here: the learner's current gain plus a
probing signal). For a policy ``u = -K_k x`` with value ``x'P_k x`` and the
improved gain ``K_{k+1} = R⁻¹B'P_k``, along ``x' = Ax + Bu``:

.. math::
    x'P_kx\\big|_{t_l}^{t_{l+1}} = -\\int x'(Q + K_k'RK_k)x\\,dτ
        + 2\\int (u + K_k x)'R K_{k+1} x\\,dτ ,

because ``B'P_k = R K_{k+1}``: ``B`` appears only through the unknown ``K_{k+1}``.
With ``x'P_kx = W'φ(x)`` (quadratic basis), ``I_xx = ∫ x x'`` and ``I_ux = ∫ u x'``
per sub-interval, each sub-interval gives one linear equation in ``z = [W, vec K_{k+1}]``:

.. math::
    W'(φ(x_l) - φ(x_{l+1})) + 2\\,⟨K_{k+1}, R(I_{ux} + K_k I_{xx})⟩ = ⟨Q + K_k'RK_k, I_{xx}⟩ .

The same window's statistics serve every iteration ``k``: at each window end the
learner iterates Kleinman's policy iteration on them until ``K`` stops moving.
The stacked equations have a unique solution iff they have full column rank
``L + mn`` (the rank condition); the learner refuses windows whose
``cond`` exceeds ``cond_max``. Change detection and the safe restart are the GPI
learner's (:mod:`gpi_ros.core.detection`): after a restart the learner returns to
``K0`` and probes again; a detection under the newest estimate is first checked by the
dynamics check (:mod:`gpi_ros.core.dynamics_check`: the plant's increments since the update
against those of its rows, A and B fitted) and, where that does not decide and the update is on
probation, by a pooled evaluation of ``K_eval`` on the update's rows and every row since; the
estimate is withdrawn instead of a restart where they find one plant
(:mod:`gpi_ros.core.windowing`, "a detection that is not a change").
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.linalg import lapack

from .basis import QuadraticBasis
from .detection import ChangeDetector
from .dynamics_check import DynamicsCheck
from .errors import ConfigError
from .events import REJECTED, RESTART, UPDATE, LearnerEvent
from .least_squares import describe_cond, max_eigenvalue, solve, solve_with_triangular_lead
from .probing import ProbingConfig, probing_config
from .row_factor import RowFactor, RowFactors, unit_products, vech_units
from .validation import as_matrix, check_pd, check_psd, integer, positive
from .windowing import LEARN_WINDOWS, SUBINTERVAL, RowBuffer, WindowedLearner, cumulative_by_group

_NOT_PD = "value not positive definite"
_IMPLAUSIBLE = "implausible fit:"


@dataclass(frozen=True)
class OffPolicyConfig:
    """Settings of the off-policy learner.

    Attributes
    ----------
    T, n
        Window length (s) and sub-intervals per window; ``n >= L + m n_x``. None (or 0):
        ``n = max(40, 3 (L + m n_x))`` and ``T = n · 0.05 s`` (:data:`gpi_ros.core.windowing.SUBINTERVAL`).
    iterations, tol
        Policy iterations per window, and the relative gain change that ends them.
    cond_max
        Largest accepted condition number of the stacked equations (rank condition); 1e8, GPI's:
        the rows carry the trapezoidal rule's O(h²) error, and fits at cond 1e9-1e10 were wrong
        on the 4- to 6-mass chains at 1 kHz (docs/algorithm.md, section 4).
    delta2, detect_consecutive, detect_rise, noise_floor
        Change detection, as for the GPI learner (normalized per sub-interval; ``detect_rise``
        default 100, 0 = ``delta2`` alone).
    memory
        Windows of rows used by each fit (up to ``max(memory, 4)`` windows since the (re)start
        until the first accepted fit, and for a window whose last ``memory`` windows fail the rank
        condition while no second fit has confirmed the first).
    monotone_tol
        Largest relative rise of the value between two policy iterations of a fit,
        ``max eig(P_{i+1} - P_i) / max eig(P_i)``. Kleinman's iteration on the data of one plant
        never raises it (measured on the suite's linear plants: at most 2e-5); rows of several
        plants do (a fit across chain4_drift's 10 s drift: 0.29), and such a fit's gain can
        destabilize the plant at its end. A fit that breaks it is refused whole. Default 1e-3.
    filter_tau
        Time constant (s) of the data prefilter (:mod:`gpi_ros.core.prefilter`); 0 = off.
    excitation_min
        Smallest ``∫|u + Kx|² / ∫|Kx|²`` of a window that is fitted (see ``_excited``).
    probing
        :class:`~gpi_ros.core.probing.ProbingConfig` (default: ``when: auto``, switched on when a
        window or an early fit fails the rank condition, off once the gain has converged).
    max_gap
        Longest step (s) treated as data (default ``T/n``).
    eager, converge_tol, stall_windows
        As for :class:`~gpi_ros.core.gpi.GpiConfig`: fit at every sub-interval end until the
        first accepted fit after a (re)start; the gain agreement that ends a learning episode;
        refused windows in a row after which the learner says it cannot learn.
    """

    T: float | None = None
    n: int | None = None
    iterations: int = 30
    tol: float = 1e-10
    cond_max: float = 1e8
    delta2: float = 0.05
    detect_consecutive: int = 2
    detect_rise: float = 100.0
    noise_floor: float = 0.0
    noise_sigmas: float = 3.0
    memory: int = 1
    monotone_tol: float = 1e-3
    excitation_min: float = 1e-3
    filter_tau: float = 0.0
    probing: ProbingConfig = field(default_factory=ProbingConfig)
    max_gap: float | None = None
    eager: bool = True
    converge_tol: float = 1e-3
    stall_windows: int = 3

    def validated(self, unknowns: int) -> "OffPolicyConfig":
        """Checked copy with the defaults' rules applied; raises :class:`ConfigError` naming the field."""
        n = max(40, 3 * int(unknowns)) if not self.n else integer(self.n, "n", minimum=1)
        T = n * SUBINTERVAL if not self.T else positive(self.T, "T")
        if not isinstance(self.eager, (bool, np.bool_)):
            raise ConfigError("eager", f"expected true or false, got {self.eager!r}")
        if n < unknowns:
            raise ConfigError("n", f"expected at least L + m*n_x = {unknowns} sub-intervals, got {n}")
        probing = probing_config(self.probing)
        return replace(self, T=T, n=n, iterations=integer(self.iterations, "iterations", minimum=1),
                       tol=positive(self.tol, "tol", allow_zero=True), cond_max=positive(self.cond_max, "cond_max"),
                       delta2=positive(self.delta2, "delta2"),
                       detect_consecutive=integer(self.detect_consecutive, "detect_consecutive", minimum=1),
                       noise_floor=positive(self.noise_floor, "noise_floor", allow_zero=True),
                       noise_sigmas=positive(self.noise_sigmas, "noise_sigmas", allow_zero=True),
                       detect_rise=positive(self.detect_rise, "detect_rise", allow_zero=True),
                       memory=integer(self.memory, "memory", minimum=1),
                       monotone_tol=positive(self.monotone_tol, "monotone_tol", allow_zero=True),
                       probing=probing.resolved(T, LEARN_WINDOWS),
                       excitation_min=positive(self.excitation_min, "excitation_min", allow_zero=True),
                       filter_tau=positive(self.filter_tau, "filter_tau", allow_zero=True),
                       eager=bool(self.eager), converge_tol=positive(self.converge_tol, "converge_tol", allow_zero=True),
                       stall_windows=integer(self.stall_windows, "stall_windows", minimum=1),
                       max_gap=T / n if self.max_gap is None else positive(self.max_gap, "max_gap"))


class OffPolicyLearner(WindowedLearner):
    """Learns the optimal gain from ``(t, x, u_applied)`` samples without ``A`` or ``B``.

    Parameters
    ----------
    n_states, n_inputs
        Dimensions of ``x`` and ``u``.
    Q, R
        Cost weights (eq. 2).
    K0
        Stabilizing initial gain, shape ``(m, n)`` (e.g. the damping law).
    config
        :class:`OffPolicyConfig`.
    """

    def __init__(self, n_states: int, n_inputs: int, Q: np.ndarray, R: np.ndarray, K0: np.ndarray,
                 config: OffPolicyConfig | None = None) -> None:
        n, m = int(n_states), int(n_inputs)
        self.basis = QuadraticBasis(n)
        self.Q = as_matrix(Q, "Q", (n, n))
        check_psd(self.Q, "Q")
        self.R = as_matrix(R, "R", (m, m))
        check_pd(self.R, "R")
        self.K0 = as_matrix(K0, "initial_gain", (m, n))
        self.config = (config or OffPolicyConfig()).validated(self.basis.L + m * n)
        super().__init__(n, m, self.config.T, self.config.n, self.config.max_gap, self.config.filter_tau,
                         self.config.probing)
        self.L, self.m = self.basis.L, m
        self.converge_tol, self.stall_windows = self.config.converge_tol, self.config.stall_windows
        self._learn_rows = self.config.n * max(self.config.memory, LEARN_WINDOWS)  # rows while no fit yet
        self._dynamics = DynamicsCheck.for_basis(self.basis, None)  # rule 1b's dynamics check: A and B fitted
        self._rows = RowBuffer(self._learn_rows + 1, x_start=(n,), x_end=(n,),
                               phi_start=(self.L,), phi_end=(self.L,),
                               Ixx=(n, n), Iux=(m, n), Iuu=(m, m), Ipsi=(self._dynamics.p,), Iu=(m,))
        # the fits' equations from the R factors of the policy-free rows [φ(x_l) - φ(x_{l+1}), vec I_ux, vech I_xx]
        # (row_factor module): 2L + mn rows per solve instead of every row the fit reads
        self._factors = RowFactors(2 * self.L + m * n, span=self._learn_rows, anchored=True)
        self._vech = vech_units(n)[0]                             # I_xx = Σ_k vech(I_xx)_k U_k, the units' (i_k, j_k)
        # coupling 2 vec(R I_ux) = vec(I_ux) G_ux (row-major vec of m x n)
        self._G_ux = np.stack([2.0 * (self.R @ E.reshape(m, n)).ravel() for E in np.eye(m * n)])
        self.iteration = 0
        self._K = self.K0.copy()
        self.weights = np.zeros(self.L)
        self._fit: tuple[np.ndarray, np.ndarray] | None = None  # (K evaluated, z) of the last accepted fit
        self._before_update: tuple = (self._fit, self.weights, self._K)  # estimate before the newest update
        self._iterate_rows = 0  # rows of the last Kleinman iteration
        self._lead_solve = True  # (bench/core.py times the same fits with False: each iteration's full QR)
        self._detector = ChangeDetector(self.config.delta2, self.config.detect_consecutive, self.config.noise_floor,
                                        self.config.noise_sigmas, rise=self.config.detect_rise)

    # ------------------------------------------------------------------ policy
    @property
    def gain(self) -> np.ndarray | None:
        """Current gain while not probing (then ``u = -Kx`` exactly), else None."""
        return None if self.probing_active else self._K

    @property
    def policy_gain(self) -> np.ndarray:
        """Current gain ``K`` (the probing signal comes on top of ``-Kx``)."""
        return self._K

    @property
    def value_matrix(self) -> np.ndarray:
        """``P`` of the last accepted fit (zeros before)."""
        return self.basis.to_matrix(self.weights)

    @property
    def last_residual_normalized(self) -> float:
        """Normalized residual of the last finished sub-interval."""
        return self._detector.last_ratio

    def act(self, t: float, x: np.ndarray) -> np.ndarray:
        """Behaviour input ``u = -Kx + e(t)``."""
        return -self._K @ np.asarray(x, float) + self.probing(t)

    def notify_state_reset(self, t: float) -> list[LearnerEvent]:
        """A state jump is not a trajectory: drop the open window."""
        return [self.interrupt(t, "plant state reset: window dropped")]

    # ------------------------------------------------------------ integrals
    def _start_window(self, t: float, x: np.ndarray) -> None:
        self._rows.open(new_window=True, x_start=x, phi_start=self.basis.features(x[None, :])[0])
        self._start_increments(x)

    def _accumulate(self, x_prev: np.ndarray, dt: np.ndarray, X: np.ndarray, U: np.ndarray) -> None:
        """Trapezoidal rule on ``x x'``, exact hold of ``u`` over each step."""
        S = self._rows
        Xall = np.concatenate((x_prev[None], X))
        w = np.zeros(dt.shape[0] + 1)
        w[:-1] += 0.5 * dt
        w[1:] += 0.5 * dt
        S.Ixx[S.ptr] += (Xall * w[:, None]).T @ Xall
        S.Iux[S.ptr] += (U * (0.5 * dt)[:, None]).T @ (Xall[:-1] + Xall[1:])
        S.Iuu[S.ptr] += (U * dt[:, None]).T @ U
        self._accumulate_increments(S, S.ptr, w, x_prev, X, dt, U)

    def _equations(self, K: np.ndarray, idx: slice | np.ndarray, anchored: bool = True
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Stacked equations ``A z = b`` of the rows ``idx`` for the evaluated gain ``K`` (``anchored``:
        each over its window's start to its end; else one per sub-interval, as the detector's)."""
        S = self._rows
        dphi = S.phi_start[idx] - S.phi_end[idx]
        Ixx, Iux = S.Ixx[idx], S.Iux[idx]
        coupling = 2.0 * np.einsum("ij,kjn->kin", self.R, Iux + K @ Ixx).reshape(dphi.shape[0], -1)
        A = np.concatenate((dphi, coupling), axis=1)
        b = np.einsum("ij,kij->k", self.Q + K.T @ self.R @ K, Ixx)
        if not anchored:
            return A, b
        groups = S.window[idx]
        return cumulative_by_group(A, groups), cumulative_by_group(b, groups)

    def _policy_free_row(self, row: int) -> np.ndarray:
        """``y_l = [φ(x_l) - φ(x_{l+1}), vec I_ux,l, vech I_xx,l]``: ``[A_l(K) b_l(K)] = y_l G(K)``."""
        S = self._rows
        return np.concatenate((S.phi_start[row] - S.phi_end[row], S.Iux[row].ravel(), S.Ixx[row][self._vech]))

    def _factor_of(self, rows: int) -> RowFactor | None:
        """The R factor of the ``rows`` newest rows when one serves (:meth:`RowFactors.worth_it`)."""
        return self._factors.worth_it(rows)

    def _factored_equations(self, K: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(R G_A(K), R g_b(K))`` for the rows' factor ``R``: :meth:`_equations` compressed (row_factor
        module). ``G_A`` maps ``φ`` differences to the ``W`` columns and ``I_ux`` (``G_ux``), ``I_xx``
        (``2 vec(R K U_k)``) to the coupling; ``g_b`` maps ``vech I_xx`` to ``⟨Q + K'RK, U_k⟩``. With
        ``R`` triangular the ``W`` columns are its first ``L`` (:meth:`_iterate` exploits it)."""
        L, mn = self.L, self.m * self.n_states
        i, j = self._vech  # the unit U_k has its ones at (i_k, j_k) and (j_k, i_k)
        RK = self.R @ K
        G_xx = 2.0 * unit_products(self._vech, RK.T).transpose(0, 2, 1).reshape(L, mn)  # R K U_k = (U_k (RK)')'
        S = self.Q + K.T @ RK
        w = np.where(i == j, S[i, j], S[i, j] + S[j, i])  # ⟨S, U_k⟩
        A = np.empty((R.shape[0], L + mn), order="F")  # (the solve's QR is Fortran-ordered)
        A[:, :L] = R[:, :L]
        A[:, L:] = R[:, L : L + mn] @ self._G_ux + R[:, L + mn :] @ G_xx
        return A, R[:, L + mn :] @ w

    # ------------------------------------------------------------- decisions
    def _finish_subinterval(self, t: float, x: np.ndarray, last: bool) -> tuple[list[LearnerEvent], bool]:
        phi = self.basis.features(x[None, :])[0]
        self._rows.close(x_end=x, phi_end=phi)
        self._factors.append(self._policy_free_row(self._rows.last), int(self._rows.window[self._rows.last]))
        if self._closed == 1:
            self._factors.prepare_window_end({self.config.n * self.config.memory, self._learn_rows}, self.n_sub,
                                             self._rows.count)
        self._note_row_cost(float(np.sum(self.Q * self._rows.Ixx[self._rows.last])))
        if self._fit is None and self.config.eager and not last and self._rows.count >= self._unknowns:
            events = self._solve(t, self._learn_rows, early=True)
            if events:
                return events, True
        if self._fit is not None:
            K_eval, z = self._fit
            S = self._rows
            row = S.last
            eps, psi = self._row_residual(row, K_eval, z)
            sigma = self.data_noise_std
            spread = 0.0
            if sigma > 0:  # the boundary states' noise: σ |∇V(y)| = σ |2 P y| each
                P = self.basis.to_matrix(z[: self.L])
                spread = sigma * float(np.linalg.norm(2.0 * np.stack((S.x_start[row], S.x_end[row])) @ P))
            detected = self._detector.update(eps, psi, spread)
            self._tested(below=self._detector.above == 0)
            if detected:
                note = ""
                if self._withdrawable:
                    withdrawal, note = self._withdraw_if_extrapolated(t, abs(eps))
                    if withdrawal is not None:
                        return [withdrawal], True
                return [self._restart(t, self._detector.reason() + note, abs(eps), self._detector.last_ratio,
                                      keep=self._detector.above)], True
        if last:
            return self._decide(t), False
        self._rows.open(new_window=False, x_start=x, phi_start=phi)
        return [], False

    def _row_residual(self, row: int, K_eval: np.ndarray, z: np.ndarray) -> tuple[float, float]:
        """``(ε_l, Ψ̂_l)`` of one committed row for the evaluation ``z = [W; vec K']`` of ``K_eval``."""
        S = self._rows
        A_row = np.concatenate((S.phi_start[row] - S.phi_end[row],
                                2.0 * (self.R @ (S.Iux[row] + K_eval @ S.Ixx[row])).ravel()))
        psi = float(np.sum((self.Q + K_eval.T @ self.R @ K_eval) * S.Ixx[row]))
        return float(psi - A_row @ z), psi

    # ------------------------------------------- rule 1b's hooks (windowing module)
    #: every fit of this learner needs probing (u = -Kx alone leaves its coupling columns collinear: the rank
    #: condition), so each withdrawal re-arms the probing cap, whichever test decided (without: the Duffing
    #: chain's phases end 2.05 / 4.41 % off K*, probing capped at 30 s and every later window refused)
    _REARM_AT_EVERY_WITHDRAWAL = True

    @property
    def _buffer(self) -> RowBuffer:
        return self._rows

    @property
    def _no_estimate_before(self) -> bool:
        return self._before_update[0] is None

    def _pooled_value(self, span: int) -> tuple[bool, str, float]:
        """The pooled evaluation of ``K_eval``: solved on the ``span`` newest rows (the update's and every
        row since; one solve), meeting the rank condition, positive definite and passing the pooled test.
        Returns ``(one plant?, the figures or the refusal in words, cond)``."""
        c, S = self.config, self._rows
        K_eval, z_update = self._fit
        idx = S.indices(span)
        A, b = self._equations(K_eval, idx, anchored=False)  # one row per sub-interval, oldest first
        groups = S.window[idx]
        fit = solve(cumulative_by_group(A, groups), cumulative_by_group(b, groups), rows=span)
        if fit.rank < A.shape[1] or fit.cond_over(c.cond_max):
            return False, f"refused: {describe_cond('cond', fit)} > cond_max = {c.cond_max:g}", float("nan")
        if not np.all(np.isfinite(fit.W)) or lapack.dpotrf(self.basis.to_matrix(fit.W[: self.L]))[1] != 0:
            return False, f"refused: {_NOT_PD}", float("nan")
        denominator = np.maximum(b + c.noise_floor, np.finfo(float).tiny)
        one_plant, figures = self._pooled_verdict(np.abs(b - A @ fit.W) / denominator,
                                                  np.abs(b - A @ z_update) / denominator,
                                                  self._detector.above, self._detector.last_threshold,
                                                  self._no_estimate_before)
        return one_plant, figures, fit.cond

    def _restore_before_update(self) -> bool:
        """Back to the fit and gain before the newest update (a second withdrawal: to ``K0``, no estimate)."""
        self._fit, self.weights, self._K = self._before_update
        self._before_update = (None, np.zeros(self.L), self.K0.copy())
        return self._fit is not None

    def _restart(self, t: float, reason: str, residual: float, normalized: float, keep: int = 0) -> LearnerEvent:
        """Back to ``K0``; the ``keep`` newest rows (those that revealed the change) stay."""
        self._rows.clear(keep=keep)
        S = self._rows
        kept = range(S.ptr - S.count, S.ptr)
        self._factors.restart(np.array([self._policy_free_row(r) for r in kept]).reshape(len(kept), self._factors.columns),
                              S.window[S.ptr - S.count : S.ptr])
        self._K = self.K0.copy()
        self._fit = None
        self._detector.new_estimate()
        self._episode_restart(t)
        return self._event(t, RESTART, reason, residual, normalized, float("nan"))

    def _event(self, t: float, kind: str, reason: str, residual: float, normalized: float, cond: float,
               sweeps: int = 0) -> LearnerEvent:
        return LearnerEvent(t=t, iteration=self.iteration, kind=kind, reason=reason, residual=residual,
                            residual_normalized=normalized, cond_phi=cond, weights=self.weights.copy(),
                            gain=self._K.copy(), sweeps=sweeps)

    def _excited(self, idx: slice | np.ndarray) -> bool:
        """Did the input of rows ``idx`` differ from ``-Kx``? (``∫|u + Kx|² > excitation_min ∫|Kx|²``.)

        Under ``u = -Kx``, ``I_ux = -K I_xx`` (up to the zero-order hold's intra-step
        mismatch, relative size ``(ω dt)²``) and the equations cannot separate ``K_{k+1}``
        from ``W``: such windows serve change detection only and are not fitted.
        """
        S, K = self._rows, self._K
        Ixx, Iux, Iuu = S.Ixx[idx].sum(0), S.Iux[idx].sum(0), S.Iuu[idx].sum(0)
        off = np.trace(Iuu) + 2.0 * np.trace(K @ Iux.T) + np.trace(K @ Ixx @ K.T)
        return bool(off > self.config.excitation_min * max(np.trace(K @ Ixx @ K.T), np.finfo(float).tiny))

    def _decide(self, t: float) -> list[LearnerEvent]:
        """Window end: Kleinman's iteration on the stored rows (all windows in memory)."""
        if not self._excited(self._rows.indices(self._closed)):
            self._not_excited(t, self.R)
            stalled = self._refused(t, "the window's input is the policy's: no off-policy data "
                                    "(rank condition)", True, self.iteration, self.weights, self._K)
            return [] if stalled is None else [stalled]
        return self._solve(t, self.config.n * self.config.memory if self._fit is not None else self._learn_rows,
                           early=False)

    @property
    def _unknowns(self) -> int:
        return self.L + self.m * self.n_states

    def _solve(self, t: float, recent: int, early: bool) -> list[LearnerEvent]:
        """Kleinman's iteration on the ``recent`` newest rows; an ``early`` refusal is silent."""
        idx = self._rows.indices(recent)
        if early and not self._excited(idx):
            self._not_excited(t, self.R)
            return []
        accepted, problem, iterations, excitation = self._iterate(idx)
        if not early and accepted is None and excitation and self._refit_on_every_row(recent, self._rows.count):
            idx = self._rows.indices(self._learn_rows)
            accepted, problem, iterations, excitation = self._iterate(idx)
        if not early and accepted is not None and problem:
            if problem.startswith(_NOT_PD):
                # the iteration that failed evaluated the gain this fit would apply: its value is not positive
                # definite, i.e. the data say it does not stabilize; keep the current gain
                accepted, problem = None, f"the improved gain is not applied: its {problem}"
            elif self._fit is None:
                # no estimate since the (re)start and the iterations stopped short: no half-improved first
                # gain (a Kleinman step from a weakly damping K0 is far from K*: 748 % on chain5 after the break)
                excitation = excitation or problem.startswith("rank condition")
                accepted, problem = None, f"iterations stopped after {iterations}: {problem}"
        if excitation:
            self._not_excited(t, self.R)
        if early and (accepted is None or problem):  # only a finished iteration: no half-improved gain
            return []
        if accepted is None:
            note = "" if self.learning else " (learning done: the gain stays; detection goes on)"
            event = self._event(t, REJECTED, f"window refused: {problem}{note}", float("nan"), float("nan"),
                                float("nan"))
            stalled = self._refused(t, problem, excitation, self.iteration, self.weights, self._K)
            return [event] + ([] if stalled is None else [stalled])
        K_eval, z, K_next, fit = accepted
        cond = fit.cond
        self._before_update = (self._fit, self.weights, self._K)  # (a withdrawal returns to them)
        self._fit = (K_eval.copy(), z.copy())
        self.weights = z[: self.L].copy()
        self._K = K_next.copy()
        self.iteration += 1
        self._detector.new_estimate()
        self._accepted(t, self._K)
        self._probation_start(self._iterate_rows)
        note = f"; stopped: {problem}" if problem else ""
        prefix = f"early fit on {min(self._rows.count, recent)} rows: " if early else ""
        return [self._event(t, UPDATE, f"{prefix}{iterations} policy iteration(s), cond = {cond:.3g}{note}",
                            float("nan"), float("nan"), cond, sweeps=iterations)]

    def _iterate(self, idx: slice | np.ndarray) -> tuple[tuple | None, str, int, bool]:
        """Kleinman's iteration from the current gain on the rows ``idx``.

        Returns ``(accepted, problem, iterations, excitation)``: the last accepted
        ``(K evaluated, z, K next, solution)`` (None if the first solve failed), why the iterations
        stopped early ('' if they converged or ran out), how many were accepted, and whether the
        first solve failed the rank condition.
        """
        K = self._K
        accepted = None
        problem = ""
        iterations = 0
        excitation = False
        rows = idx.stop - idx.start if isinstance(idx, slice) else len(idx)
        self._iterate_rows = rows  # (the rows an accepted update was fitted on)
        factor = self._factor_of(rows) if isinstance(idx, slice) and idx.stop == self._rows.ptr else None
        R = None if factor is None else factor.R
        lead_inverse = None
        for i in range(self.config.iterations):
            if i == 1 and R is not None and self._lead_solve:
                # from the second iteration on: the factor's triangle (pending rows folded into a copy), whose
                # first L columns, the W columns of every iteration's equations, are triangular; each solve
                # then factors only the coupling columns (solve_with_triangular_lead). Not for the first
                # solve: a fit refused there (most refusals) would pay the fold and the inverse for nothing.
                R = factor.triangle()
                if np.all(np.isfinite(R)):
                    lead_inverse, info = lapack.dtrtri(R[: self.L, : self.L])
                    if info != 0 or not np.all(np.isfinite(lead_inverse)):
                        lead_inverse = None
            if R is not None:
                A, b = self._factored_equations(K, R)
            else:
                A, b = self._equations(K, idx)
            if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
                problem = "non-finite data"
                break
            # (cond bracketed: the singular values only where the bracket does not decide)
            fit = (solve(A, b, rows=rows) if lead_inverse is None else
                   solve_with_triangular_lead(A, b, lead_inverse, rows=rows))
            z = fit.W
            if fit.rank < A.shape[1] or fit.cond_over(self.config.cond_max):
                problem = f"rank condition not met: {describe_cond('cond', fit)} > cond_max = {self.config.cond_max:g}"
                excitation = i == 0
                break
            P = self.basis.to_matrix(z[: self.L])
            # (positive definite iff its Cholesky factor exists: LAPACK dpotrf, a tenth of an eigvalsh)
            if not np.all(np.isfinite(z)) or lapack.dpotrf(P)[1] != 0:
                problem = f"{_NOT_PD} (evaluated gain not stabilizing)"
                break
            if accepted is not None:  # Kleinman: P_{i+1} <= P_i on the data of one plant
                P_prev = self.basis.to_matrix(accepted[1][: self.L])
                rise = max_eigenvalue(P - P_prev)
                if rise > self.config.monotone_tol * max_eigenvalue(P_prev):
                    # rows of several plants (a drift, a change the detector has not seen yet) or noise:
                    # no gain from this fit, not even the iterations before
                    return None, (f"{_IMPLAUSIBLE} value rose by {rise:.3g} between policy iterations: not policy "
                                  "improvement (data of a changing plant, or noise?)"), iterations, False
            K_next = z[self.L :].reshape(self.m, self.n_states)
            iterations += 1
            accepted = (K, z, K_next, fit)
            if np.linalg.norm(K_next - K) <= self.config.tol * np.linalg.norm(K_next):
                break
            K = K_next
        return accepted, problem, iterations, excitation

    def _on_interrupt(self, t: float, reason: str, reset_weights: bool) -> LearnerEvent:
        self._detector.reset()
        if reset_weights:
            return self._restart(t, reason, float("nan"), float("nan"))
        return self._event(t, REJECTED, reason, float("nan"), float("nan"), float("nan"))
