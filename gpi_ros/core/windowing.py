"""Sub-interval bookkeeping shared by the integral-RL learners.

A learner is fed one sample ``(t_k, x_k, u_k)`` per control period, where ``u_k``
is the input that was *applied* over ``[t_{k-1}, t_k)`` (zero-order hold). Its
time axis is cut into windows of length ``T``, each made of ``n`` sub-intervals of
length ``T/n`` (eq. 24): a sub-interval ends at the first sample at or after its
boundary, and the ``n``-th one ends the window. Learners integrate their data
over each step ``[t_{k-1}, t_k]`` and decide at sub-interval and window ends.

This base class owns that bookkeeping and the batching: :meth:`observe_batch`
on any split of a sample stream gives the same decisions as :meth:`observe`
called once per sample, because every decision is taken at a sample that
closes a sub-interval and every integral is a sum over steps.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from .detection import NoiseEstimator
from .dynamics_check import DynamicsCheck, DynamicsVerdict
from .row_factor import check_row_storage
from .events import STALLED, WITHDRAWN, LearnerEvent
from .prefilter import Prefilter
from .probing import ProbingConfig, ProbingSignal

def _norm(a: np.ndarray) -> float:
    """Frobenius norm without ``numpy.linalg.norm``'s per-call overhead (µs matter at decisions)."""
    return math.sqrt(float(np.vdot(a, a)))


#: Samples this close to a boundary (s) count as on it (guards float rounding of k * dt).
TIME_TOLERANCE = 1e-7
#: Sub-interval length (s) of both learners' default rule ``T = n · SUBINTERVAL``: detection decides
#: every sub-interval (two in a row: 0.1 s), and at 1 kHz a sub-interval still holds 50 samples.
SUBINTERVAL = 0.05
#: A pooled fit (a detection on probation) may fit the older rows this much worse than the estimate did
#: (rms of ``|ε_l| / Ψ̂_l``), plus :data:`POOLED_FLOOR`, and still describe one plant.
POOLED_RISE_MAX = 1000.0
POOLED_FLOOR = 1e-6
#: The same bound when no estimate was in force before the update (the first since a (re)start): a
#: withdrawal leaves no value to see a change in the rows that follow, so the pooled value must fit the
#: update's rows to the same order as the update did. 1000 x is set for exact linear data (own rms
#: 1e-11 ... 1e-6); on the Duffing chain the own rms is 4e-4 ... 8e-3, a fit that extrapolated left it
#: 0.6-1.7 x and real damages raised it 6.7 x (restarted now) and 2.7 x (still withdrawn: docs/suite.md).
POOLED_RISE_MAX_FIRST = 3.0
#: Windows of rows a learner fits on while it has no estimate since its (re)start (early fits and
#: the window fits until the first accepted update): slow modes need a longer span of data.
LEARN_WINDOWS = 4


class WindowedLearner(ABC):
    """Base of learners that integrate sampled data over sub-intervals of windows.

    Parameters
    ----------
    n_states, n_inputs
        Dimensions of ``x`` and ``u``.
    T
        Window length (s).
    n_sub
        Sub-intervals per window.
    max_gap
        A step longer than this (s), or going back in time, is a break in the data:
        the open window is dropped and a new one starts at the later sample.
    """

    def __init__(self, n_states: int, n_inputs: int, T: float, n_sub: int, max_gap: float,
                 filter_tau: float = 0.0, probing: ProbingConfig | None = None) -> None:
        self.n_states, self.n_inputs = int(n_states), int(n_inputs)
        self.probing = ProbingSignal(probing or ProbingConfig(kind="none"), self.n_inputs)
        self._t_last = -np.inf  # time of the latest sample (probing is a function of time)
        self.prefilter = Prefilter(filter_tau) if filter_tau > 0 else None
        self.T, self.n_sub, self.max_gap = float(T), int(n_sub), float(max_gap)
        self.h = self.T / self.n_sub
        self._t_prev: float | None = None
        self._x_prev: np.ndarray | None = None
        self._window_start = 0.0
        self._closed = 0
        self._next_boundary = -np.inf
        self.noise = NoiseEstimator()
        self.converge_tol = 1e-3
        self.stall_windows = 3
        self.learning = True          # no converged estimate since the last (re)start
        self._last_accepted_gain: np.ndarray | None = None
        self._last_accepted_t = float("nan")  # time of that update
        self._refused_in_row = 0
        self._stall_said = False
        self._q_rate_max = 0.0        # largest x'Qx rate of the rows since the (re)start
        self.stalled_reason = ""      # non-empty while the learner has said it cannot learn
        self._predicted: int | None = None  # sub-intervals the newest update's estimate has predicted
        self._rows_after_update = 0   # rows committed since that update
        self._rows_fitted = 0         # rows it was fitted on
        self._restored_at: float | None = None  # the estimate in force was restored by a withdrawal at this time
        self._before_accepted: tuple = (None, float("nan"), True)  # episode state before that update
        # the increment model that checks a detection (rule 1b, dynamics_check module); the learner sets it
        # and keeps ∫ψ (``Ipsi``) and ∫u (``Iu``) per row, besides ``x_start`` and ``x_end``
        self._dynamics: DynamicsCheck | None = None
        self._prev_psi: np.ndarray | None = None  # its ψ(x_prev), cached between batches (as the learners' D)

    # ------------------------------------------------------------------ public
    @property
    def next_decision_time(self) -> float:
        """Earliest sample time at which the policy may change (``-inf``: the next sample)."""
        return self._next_boundary if self._x_prev is not None else -np.inf

    def policy_fixed_at(self, t: float) -> bool:
        """True when a sample at ``t`` cannot change the policy: it lies strictly inside the open
        sub-interval, one regular step (``0 < dt <= max_gap``) after the last sample.

        :meth:`observe` then only integrates it, so ``act(t, x)`` is the same before and after
        ``observe(t, x, u)``: the controller nodes answer such a sample first and learn from it
        after the command is out (the offline runner's fixed-gain blocks rest on the same fact,
        :attr:`next_decision_time`).
        """
        return (self._x_prev is not None and t < self._next_boundary - TIME_TOLERANCE
                and 0.0 < t - self._t_prev <= self.max_gap)

    @property
    def probing_active(self) -> bool:
        """True while the probing signal is on (then the policy is not a pure gain)."""
        return self.probing.active(self._t_last)

    @property
    def data_noise_std(self) -> float:
        """Standard deviation of the measurement noise in the data the learner integrates."""
        sigma = self.noise.sigma
        return sigma if self.prefilter is None else sigma * self.prefilter.noise_factor()

    @property
    def window_start(self) -> float:
        """Start time of the open window."""
        return self._window_start

    @property
    def subintervals_closed(self) -> int:
        """Finished sub-intervals of the open window."""
        return self._closed

    def observe(self, t: float, x: np.ndarray, u: np.ndarray) -> list[LearnerEvent]:
        """Feed one sample; ``u`` was applied over the period that ended at ``t``.

        The common case (inside a sub-interval, a regular step, finite data) takes a lean path
        with the same arithmetic as :meth:`observe_batch` on one sample.
        """
        x = np.asarray(x, float)
        u = np.asarray(u, float).reshape(-1)
        self._t_last = float(t)
        if self.prefilter is None and self._x_prev is not None and x.shape == (self.n_states,) \
                and u.shape == (self.n_inputs,):
            dt = t - self._t_prev
            if (t < self._next_boundary - TIME_TOLERANCE and 0.0 < dt <= self.max_gap
                    and np.isfinite(x).all() and np.isfinite(u).all()):
                self._accumulate_one(self._x_prev, dt, x, u)
                self.noise.update(x[None, :])
                self._t_prev, self._x_prev = t, x.copy()
                return []
        return self.observe_batch(np.array([t], float), x[None, :], u.reshape(1, -1))

    def observe_batch(self, t: np.ndarray, X: np.ndarray, U: np.ndarray) -> list[LearnerEvent]:
        """Feed consecutive samples (times ``t (N,)``, states ``X (N, n)``, inputs ``U (N, m)``).

        Returns the learner events taken at these samples, in time order.
        """
        t = np.asarray(t, float).reshape(-1)
        X = np.asarray(X, float).reshape(t.shape[0], -1)
        U = np.asarray(U, float).reshape(t.shape[0], -1)
        if t.size:
            self._t_last = float(t[-1])
        if X.shape[1] != self.n_states or U.shape[1] != self.n_inputs:
            raise ValueError(f"expected states of size {self.n_states} and inputs of size {self.n_inputs}, "
                             f"got {X.shape[1]} and {U.shape[1]}")
        events: list[LearnerEvent] = []
        bad = ~(np.isfinite(t) & np.all(np.isfinite(X), axis=1) & np.all(np.isfinite(U), axis=1))
        start = 0
        for k in np.flatnonzero(bad):
            events += self._feed(t[start:k], X[start:k], U[start:k])
            events.append(self._interrupt(float(t[k]) if np.isfinite(t[k]) else float("nan"),
                                          "non-finite sample: window dropped, weights reset to W0", True))
            start = k + 1
        events += self._feed(t[start:], X[start:], U[start:])
        return events

    def interrupt(self, t: float, reason: str, reset_weights: bool = False) -> LearnerEvent:
        """Drop the open window (e.g. the plant state was reset); the next sample starts a new one.

        With ``reset_weights`` the learner also returns to its stabilizing initial weights.
        """
        return self._interrupt(t, reason, reset_weights)

    # ------------------------------------------------------- learning episodes
    # An episode runs from the start or a restart until two accepted updates in a row give
    # gains that agree to ``converge_tol`` (relative, Frobenius) or the learner halts. The
    # excitation is managed over it (``probing.when: auto``): a fit refused because the data
    # do not excite the basis switches probing on; the end of the episode switches it off.
    def _probing_scale(self, R: np.ndarray) -> float:
        """The state's size in input units, ``s = sqrt(max_l q_l/h / λ_max(R))`` (probing module)."""
        return float(np.sqrt(self._q_rate_max / max(float(np.max(np.linalg.eigvalsh(R))), 1e-300)))

    def _note_row_cost(self, q_row: float) -> None:
        """Track the largest state cost rate ``q_l / h`` of the episode (for the probing scale)."""
        if np.isfinite(q_row):
            self._q_rate_max = max(self._q_rate_max, q_row / self.h)

    def _episode_restart(self, t: float) -> None:
        """A new learning episode (start or restart): probing re-armed, counters cleared."""
        self.learning = True
        self._last_accepted_gain = None
        self._last_accepted_t = float("nan")
        self._refused_in_row = 0
        self._stall_said = False
        self.stalled_reason = ""
        self._q_rate_max = 0.0
        self._probation_end()
        self.probing.restart(t)

    def _refit_on_every_row(self, used: int, available: int) -> bool:
        """After a fit on the last ``used`` rows was refused for lack of excitation: fit again on every
        row since the (re)start (up to ``LEARN_WINDOWS`` windows, ``_learn_rows``)? Yes while the
        episode is unconfirmed (no second update has agreed with the first) and there are more rows:
        the rows stay exact for any policy, and one window alone rarely excites what the first fit
        needed several for (the 6-mass chain: 47 s of rows, windows of 11.7 s)."""
        return self.learning and used < min(self._learn_rows, available)

    def _not_excited(self, t: float, R: np.ndarray) -> None:
        """A fit was refused because the data do not excite the basis: probe (``auto``)."""
        if self.learning:
            self.probing.switch_on(t, self._probing_scale(R))

    def _accepted(self, t: float, K: np.ndarray | None, converged: bool = False) -> None:
        """An update was accepted with gain ``K``; the episode ends when it repeats the last one."""
        self._refused_in_row = 0
        self.stalled_reason = ""
        self._before_accepted = (self._last_accepted_gain, self._last_accepted_t, self.learning)
        previous = self._last_accepted_gain
        self._last_accepted_gain = None if K is None else K  # (the learners never change a gain in place)
        self._last_accepted_t = float(t)
        if converged or (K is not None and previous is not None and previous.shape == K.shape
                         and _norm(K - previous) <= self.converge_tol * _norm(K)):
            self.learning = False
            self.probing.switch_off(t)

    # ------------------------------------------------- a detection that is not a change
    # An accepted update's estimate was fitted on rows of the policies before it; its own policy
    # leads the state elsewhere, where the estimate may not hold (a poorly excited direction, or a
    # nonlinear plant's value outside the region it was fitted on). A detection under it is checked
    # before it is called a change. First the dynamics check (dynamics_check module): a model of the
    # plant's increments fitted on the update's rows predicts the rows since, or does not. Where it
    # does not decide, and only until the estimate has predicted one window of sub-intervals
    # (``n_sub``) under its policy (*probation*), the pooled fit: the value of the evaluated policy
    # fitted again on the update's rows and every row since, the revealing ones included; if it brings
    # the revealing rows below the threshold that detected them and fits the update's own rows about
    # as well as the update did (a predictive Chow test, :meth:`_pooled_verdict`), one plant. One
    # plant: the estimate is withdrawn (back to the estimate and gain before it, every row kept, early
    # fits resumed; an estimate restored so is withdrawn in turn to none). Otherwise it is a change:
    # restart. Past probation, a detection the dynamics check does not decide restarts at once.
    def _probation_start(self, rows_fitted: int) -> None:
        """An update fitted on the ``rows_fitted`` newest rows was accepted: it has predicted nothing yet."""
        self._predicted = 0
        self._rows_after_update = 0
        self._rows_fitted = int(rows_fitted)
        self._restored_at = None

    def _probation_end(self) -> None:
        """A restart or a withdrawal to no estimate: no update is on probation or in force."""
        self._predicted = None
        self._restored_at = None

    def _tested(self, below: bool) -> None:
        """A committed row was tested under the current estimate (``below``: under the threshold)."""
        if self._predicted is not None:
            self._rows_after_update += 1
            self._predicted += int(below)

    @property
    def _on_probation(self) -> bool:
        """True while the newest update's estimate has predicted fewer than ``n_sub`` sub-intervals."""
        return self._predicted is not None and self._predicted < self.n_sub

    @property
    def _withdrawable(self) -> bool:
        """True while the newest update is in force (neither withdrawn nor followed by a restart): a
        detection may withdraw it where the dynamics check finds one plant, on probation or after."""
        return self._predicted is not None

    def _pooled_span(self, count: int) -> int:
        """Rows of the pooled fit: the update's own rows and every row since (the newest of ``count``)."""
        return min(count, self._rows_fitted + min(self._rows_after_update, count))

    def _pooled_verdict(self, pooled: np.ndarray, update: np.ndarray, revealing: int,
                        threshold: float, first: bool) -> tuple[bool, str]:
        """The pooled fit's test on the normalized residuals ``r_l = |ε_l| / Ψ̂_l`` of the
        :meth:`_pooled_span` rows, oldest first: ``pooled`` under the pooled value, ``update`` under the
        update's estimate; the ``revealing`` newest rows exceeded ``threshold`` (the detector's: ``δ2``,
        or lower by the rise rule); ``first``: no estimate was in force before the update.

        One plant: the pooled value brings the revealing rows below that threshold and fits the
        update's own rows (those before the ones since it) about as well as the update did,
        ``rms(pooled) <= POOLED_RISE_MAX · rms(update) + POOLED_FLOOR`` (:data:`POOLED_RISE_MAX_FIRST`
        instead for a ``first`` update: after its withdrawal no estimate watches). With exact data of a changed
        linear plant the update fits its rows to ~1e-9 and a value that also fits rows of the new
        dynamics cannot (1e-3 and more). Returns ``(one plant?, the figures in words)``.
        """
        own = slice(0, pooled.size - min(self._rows_after_update, pooled.size))
        worst = float(np.max(pooled[pooled.size - revealing :])) if revealing else 0.0
        before, after = update[own], pooled[own]
        rms_before = float(np.sqrt(np.mean(before ** 2))) if before.size else 0.0
        rms_pooled = float(np.sqrt(np.mean(after ** 2))) if after.size else 0.0
        rise_max = POOLED_RISE_MAX_FIRST if first else POOLED_RISE_MAX
        bound = rise_max * rms_before + POOLED_FLOOR
        one_plant = worst <= threshold and rms_pooled <= bound
        return one_plant, (f"the revealing rows to |eps_l|/Psi_l <= {worst:.3g} (the detection's threshold: "
                           f"{threshold:.3g}) and the update's {before.size} rows to rms {rms_pooled:.3g} (the "
                           f"update's own: {rms_before:.3g}; one plant: at most {bound:.3g} = {rise_max:g} x that "
                           f"+ {POOLED_FLOOR:g}{', a first update' if first else ''})")

    def _start_increments(self, x: np.ndarray) -> None:
        """A window starts at ``x``: ``ψ(x)`` for the dynamics check's next trapezoid step."""
        if self._dynamics is not None and not self._dynamics.linear:
            self._prev_psi = self._dynamics.point(x)

    def _accumulate_increments(self, S: "RowBuffer", row: int, w: np.ndarray, x_prev: np.ndarray, X: np.ndarray,
                               dt: np.ndarray, U: np.ndarray) -> None:
        """Add the steps ``x_prev -> X[0] -> ... -> X[-1]`` to the dynamics check's ``∫ψ`` (trapezoid
        weights ``w`` over ``x_prev, X``) and ``∫u`` (held inputs ``U`` over ``dt``) of ``row``."""
        check = self._dynamics
        if check.linear:
            S.Ipsi[row] += w[0] * x_prev + w[1:] @ X
        else:
            P = check.point(X[0])[None, :] if X.shape[0] == 1 else check.features(X)
            S.Ipsi[row] += w[0] * self._prev_psi + w[1:] @ P
            self._prev_psi = P[-1]
        S.Iu[row] += dt @ U

    def _dynamics_verdict(self, S: "RowBuffer", span: int) -> DynamicsVerdict | None:
        """The dynamics check (dynamics_check module) on the ``span`` newest rows of ``S`` (the
        :meth:`_pooled_span`): the increment model of the update's rows asked to predict the rows since.
        None without a check."""
        if self._dynamics is None:
            return None
        idx = S.indices(span)
        own = span - min(self._rows_after_update, span)
        return self._dynamics.verdict(S.x_end[idx] - S.x_start[idx], S.Ipsi[idx], S.Iu[idx], own)

    #: Re-arm the probing cap at a withdrawal the dynamics check decided too (the off-policy learner).
    _REARM_AT_EVERY_WITHDRAWAL = False

    # the hooks of a learner with rule 1b (GPI, off-policy; the adaptive LQR has no withdrawals): its rows
    # (``x_start``, ``x_end``, ``Ipsi``, ``Iu`` among their fields), whether no estimate was in force before
    # the newest update, the pooled value of its evaluated policy on the ``span`` newest rows ``(one plant?,
    # figures, cond)``, the return to the estimate before the newest update (True if one is in force again),
    # and its events (``_event``) and ``_detector``
    @property
    def _buffer(self) -> "RowBuffer":
        raise NotImplementedError(f"{type(self).__name__} has no withdrawals (rule 1b)")

    @property
    def _no_estimate_before(self) -> bool:
        raise NotImplementedError(f"{type(self).__name__} has no withdrawals (rule 1b)")

    def _pooled_value(self, span: int) -> tuple[bool, str, float]:
        raise NotImplementedError(f"{type(self).__name__} has no withdrawals (rule 1b)")

    def _restore_before_update(self) -> bool:
        raise NotImplementedError(f"{type(self).__name__} has no withdrawals (rule 1b)")

    def _withdraw_if_extrapolated(self, t: float, residual: float) -> tuple[LearnerEvent | None, str]:
        """A detection under the newest estimate (rule 1b, above): the dynamics check decides where it can;
        elsewhere, on probation, the pooled value (the learner's :meth:`_pooled_value`). One plant: the
        estimate is withdrawn, ``(event, "")``; else ``(None, note)`` with what the check showed, for the
        restart's reason (a change)."""
        S, detector = self._buffer, self._detector
        span = self._pooled_span(S.count)
        first = self._no_estimate_before
        dynamics = self._dynamics_verdict(S, span)
        cond = float("nan")
        decided = dynamics is not None and dynamics.decisive
        if decided and not dynamics.one_plant:
            return None, self._change_note(dynamics.figures, dynamics=True)
        if decided:
            reason = self._withdrawal_reason(detector.reason(), dynamics.figures, span, dynamics=True, to_none=first)
        elif not self._on_probation:  # past probation only the dynamics check can take an estimate back
            return None, self._undecided_note(dynamics)
        else:
            undecided = "" if dynamics is None else f"; {dynamics.figures}"
            one_plant, figures, cond = self._pooled_value(span)
            if not one_plant:
                return None, self._change_note(figures) + undecided
            reason = self._withdrawal_reason(detector.reason(), figures, span, to_none=first) + undecided
        estimate = self._restore_before_update()
        self._withdrawn(t, rearm=self._REARM_AT_EVERY_WITHDRAWAL or not decided, rows=span, estimate=estimate)
        detector.new_estimate()
        return self._event(t, WITHDRAWN, reason, residual, detector.last_ratio, cond), ""

    def _withdrawal_reason(self, detection: str, figures: str, rows: int, dynamics: bool = False,
                           to_none: bool = False) -> str:
        """A withdrawal's reason: the detection and the test that called it one plant (``dynamics``: the
        dynamics check's ``figures``, else the pooled value's); ``to_none``: no estimate was before it."""
        test = (f"{figures}: the plant did not change, the fit extrapolated" if dynamics else
                f"one value fits the update's rows and every row since ({rows}), {figures}: the fit extrapolated, "
                "the plant did not change")
        back = "no estimate (the safe policy)" if to_none else "the estimate and gain before it"
        what = (f"update withdrawn after {self._predicted} predicted sub-interval(s)" if self._restored_at is None else
                f"estimate restored at {self._restored_at:.6g} s withdrawn after {self._rows_after_update} sub-interval(s)")
        return f"{what}: {detection}; {test}; back to {back}, rows kept"

    @staticmethod
    def _undecided_note(dynamics: DynamicsVerdict | None) -> str:
        """A detection past probation that the dynamics check could not decide: a restart, and why."""
        return "" if dynamics is None else f"; the dynamics check did not decide: {dynamics.figures}"

    @staticmethod
    def _change_note(figures: str, dynamics: bool = False) -> str:
        """What the test of a detection showed when it was a change (``dynamics``: the dynamics check's
        ``figures``, else the pooled value's)."""
        if dynamics:
            return f"; the plant's increments changed since the update: {figures}"
        return f"; the update was on probation, and no value fits its rows and those since: pooled fit {figures}"

    def _withdrawn(self, t: float, rearm: bool, rows: int, estimate: bool) -> None:
        """Bookkeeping of a withdrawal whose test read ``rows`` rows (the update's and those since: one
        plant's data): the episode is as it was before the update. With ``estimate`` (the estimate
        before it is in force again) a detection under it may take it back too (:attr:`_withdrawable`,
        past probation: the dynamics check decides, with these rows as its reference), to no estimate
        (the safe policy, every row kept). With ``rearm`` (the pooled value decided) the probing cap
        counts again from ``t`` (:meth:`ProbingSignal.rearm`: a new attempt, as after a restart). GPI
        keeps the episode's cap after a withdrawal the dynamics check confirmed: its rows are one plant's
        data, and the state excitation they hold still counts (on the Duffing chain a re-armed cap at
        each of its 21 withdrawals kept it probing 59 s, J/V* 4.35 instead of 3.01); the off-policy
        learner re-arms at every withdrawal (each of its fits needs probing)."""
        if estimate:
            self._predicted, self._rows_fitted, self._rows_after_update = self.n_sub, int(rows), 0
            self._restored_at = float(t)
        else:
            self._probation_end()
        if rearm:
            self.probing.rearm(t)
        # (probing an ended episode switched off comes back on at the next refusal for excitation)
        self._last_accepted_gain, self._last_accepted_t, self.learning = self._before_accepted
        self._before_accepted = (None, float("nan"), True)  # (a second withdrawal: no estimate, learning)

    def _halted(self, t: float) -> None:
        """Policy iteration converged (halt): the episode ends."""
        self._refused_in_row = 0
        self.learning = False
        self.probing.switch_off(t)

    def _refused(self, t: float, problem: str, excitation: bool, iteration: int, weights: np.ndarray,
                 gain: np.ndarray | None) -> LearnerEvent | None:
        """A window was refused while ``learning``: after ``stall_windows`` in a row with no help
        left (probing unavailable, capped, or on for all of them) say once that it cannot learn.

        Returns the ``stalled`` event, or None.
        """
        if not self.learning:
            return None
        if excitation and self.probing.boost(t):  # probing on but not enough: raise it first
            self._refused_in_row = 0
            return None
        self._refused_in_row += 1
        if self._stall_said or self._refused_in_row < self.stall_windows:
            return None
        p = self.probing
        if excitation:
            if not p.config.available:
                help_text = ("the data do not excite the basis and probing is off: set probing "
                             "(e.g. probing: {kind: sines}) or a longer T")
            elif p.capped(t):
                help_text = (f"probing capped at probing.duration = {p.config.duration:g} s: raise probing.duration "
                             "(0 = no cap) or probing.amplitude")
            elif p.active(t):
                help_text = (f"probing on for {t - p.on_since:.3g} s at its largest amplitude ({p.amplitude:.3g}) "
                             f"is not enough: raise probing.amplitude (now {p.config.amplitude:g}, "
                             f"{p.config.scale}), T or memory")
            elif not p.auto:
                help_text = "probing (when: restart) is off now: set probing.when: auto or a longer probing.duration"
            else:
                return None  # probing was just switched on: give it the windows
        else:
            help_text = ("the fits are not plausible: the data do not come from one plant under a stabilizing "
                         "policy (a plant that changes while it is learned, e.g. a drift; or an initial_gain/W0 that "
                         "does not stabilize it); for a noisy sensor set filter_tau, memory and noise_floor")
        self._stall_said = True
        # an update of this episode that no second one has confirmed: its gain stays, unconfirmed
        kept = ("" if not np.isfinite(self._last_accepted_t) else
                f" (the gain in force is from the update at {self._last_accepted_t:.6g} s; no two updates in a row "
                f"have agreed to converge_tol = {self.converge_tol:g} since the (re)start)")
        self.stalled_reason = (f"cannot learn: {self._refused_in_row} windows in a row refused (last: {problem}){kept}; "
                               f"{help_text}")
        return LearnerEvent(t=t, iteration=iteration, kind=STALLED, reason=self.stalled_reason,
                            residual=float("nan"), residual_normalized=float("nan"), cond_phi=float("nan"),
                            weights=weights.copy(), gain=None if gain is None else gain.copy())

    # ------------------------------------------------------------------ hooks
    @abstractmethod
    def _start_window(self, t: float, x: np.ndarray) -> None:
        """A new window (and its first sub-interval) starts at sample ``(t, x)``."""

    @abstractmethod
    def _accumulate(self, x_prev: np.ndarray, dt: np.ndarray, X: np.ndarray, U: np.ndarray) -> None:
        """Add the steps ``x_prev -> X[0] -> ... -> X[-1]`` (durations ``dt``, inputs ``U``)."""

    def _accumulate_one(self, x_prev: np.ndarray, dt: float, x: np.ndarray, u: np.ndarray) -> None:
        """One step ``x_prev -> x``; learners may override with a lean single-step version."""
        self._accumulate(x_prev, np.array([dt]), x[None, :], u[None, :])

    @abstractmethod
    def _finish_subinterval(self, t: float, x: np.ndarray, last: bool) -> tuple[list[LearnerEvent], bool]:
        """Close the open sub-interval at ``(t, x)``; ``last`` = it is the window's n-th.

        Returns ``(events, new_window)``: when ``new_window`` is true (always after the
        last sub-interval, or on a restart) a fresh window starts at this sample.
        """

    @abstractmethod
    def _on_interrupt(self, t: float, reason: str, reset_weights: bool) -> LearnerEvent:
        """Reset after a break in the data; returns the event to report."""

    # ---------------------------------------------------------------- internals
    def _interrupt(self, t: float, reason: str, reset_weights: bool = False) -> LearnerEvent:
        self._t_prev = self._x_prev = None
        self.noise.forget_tail()
        if self.prefilter is not None:
            self.prefilter.reset()
        self._closed = 0
        self._next_boundary = -np.inf
        return self._on_interrupt(t, reason, reset_weights)

    def _begin(self, t: float, x: np.ndarray) -> None:
        if self._x_prev is None and self.prefilter is None:  # first sample after a break: noise tail
            self.noise.update(x[None, :])
        self._t_prev, self._x_prev = t, x.copy()
        self._window_start, self._closed = t, 0
        self._next_boundary = t + self.h
        self._start_window(t, x)

    def _feed(self, t: np.ndarray, X: np.ndarray, U: np.ndarray) -> list[LearnerEvent]:
        if self.prefilter is not None and t.size:
            self.noise.update(X)  # the noise level of the raw measurements
            t, X, U = self.prefilter.apply(t, X, U)
        events: list[LearnerEvent] = []
        i, N = 0, t.shape[0]
        while i < N:
            if self._x_prev is None:
                self._begin(float(t[i]), X[i])
                i += 1
                continue
            # first sample at or after the boundary closes the sub-interval
            j = i + int(np.searchsorted(t[i:], self._next_boundary - TIME_TOLERANCE))
            end = min(j, N - 1)
            times = np.concatenate(([self._t_prev], t[i : end + 1]))
            dt = np.diff(times)
            gaps = np.flatnonzero((dt <= 0.0) | (dt > self.max_gap))
            if gaps.size:
                g = i + int(gaps[0])  # sample after the break
                if g > i:
                    self._accumulate(self._x_prev, dt[: g - i], X[i:g], U[i:g])
                events.append(self._interrupt(float(t[g]), f"data break of {dt[g - i]:.3g} s: window dropped"))
                i = g
                continue
            self._accumulate(self._x_prev, dt, X[i : end + 1], U[i : end + 1])
            if self.prefilter is None:
                self.noise.update(X[i : end + 1])
            self._t_prev, self._x_prev = float(t[end]), X[end].copy()
            if j <= end:
                self._closed += 1
                tj = float(t[j])
                last = self._closed >= self.n_sub or tj >= self._window_start + self.T - TIME_TOLERANCE
                new_events, new_window = self._finish_subinterval(tj, X[j], last)
                events += new_events
                if new_window or last:
                    self._begin(tj, X[j])
                else:  # next grid point after t_j (a sub-interval may span missed boundaries)
                    k = int(np.floor((tj - self._window_start + TIME_TOLERANCE) / self.h)) + 1
                    self._next_boundary = self._window_start + k * self.h
            i = end + 1
        return events


class RowBuffer:
    """Buffer of per-sub-interval rows of named arrays (one row per sub-interval).

    The open row is at ``ptr``; :meth:`close` commits it. Each row remembers the number
    of the window it belongs to (for :func:`cumulative_by_group`). The committed rows are
    always contiguous, ``[ptr - count, ptr)``: the storage holds ``2 * capacity`` rows and,
    when a row opens at its end, the rows kept are moved to the front (amortized one row
    copy per row). So :meth:`indices` is always a slice, a view: a fit never copies the
    rows it reads (at L = 78 the ``L x L`` rows of 156 sub-intervals are 7.6 MB, and a
    gather copy of them cost 70 times the product that uses them).

    Parameters
    ----------
    capacity
        Rows kept (the oldest committed row is dropped when a row opens in a full buffer).
    **shapes
        Field name -> shape of one row's value, e.g. ``phi_start=(L,)``, ``q=()``.
    """

    def __init__(self, capacity: int, **shapes: tuple[int, ...]) -> None:
        self.capacity = int(capacity)
        self._storage = 2 * self.capacity
        check_row_storage(self._storage, 1 + sum(math.prod(shape) for shape in shapes.values()))
        self.fields = tuple(shapes)
        for name, shape in shapes.items():
            setattr(self, name, np.zeros((self._storage, *shape)))
        self.window = np.zeros(self._storage, dtype=np.int64)
        self.ptr = 0           # open row
        self.count = 0         # committed rows
        self.last = -1         # most recently committed row
        self.window_number = 0

    def open(self, new_window: bool, **values: np.ndarray) -> None:
        """Zero the row at ``ptr`` and set the given fields."""
        if self.count >= self.capacity:
            self.count = self.capacity - 1
        if self.ptr >= self._storage:  # move the rows kept to the front
            keep = slice(self.ptr - self.count, self.ptr)
            for name in self.fields:
                array = getattr(self, name)
                array[: self.count] = array[keep]
            self.window[: self.count] = self.window[keep]
            self.ptr = self.count
        self.window_number += int(new_window)
        self.window[self.ptr] = self.window_number
        for name in self.fields:
            getattr(self, name)[self.ptr] = 0.0
        for name, value in values.items():
            getattr(self, name)[self.ptr] = value

    def close(self, **values: np.ndarray) -> None:
        """Set the given fields of the open row and commit it."""
        for name, value in values.items():
            getattr(self, name)[self.ptr] = value
        self.last = self.ptr
        self.count = min(self.count + 1, self.capacity)
        self.ptr += 1

    def clear(self, keep: int = 0) -> None:
        """Forget every committed row but the ``keep`` newest (the dynamics changed)."""
        self.count = min(max(int(keep), 0), self.count)

    def indices(self, recent: int | None = None) -> slice:
        """Slice of the ``recent`` last committed rows (all if None), oldest first (a view, no copy)."""
        k = self.count if recent is None else min(recent, self.count)
        return slice(self.ptr - k, self.ptr)


def cumulative_by_group(values: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Running sums of ``values`` along axis 0, restarting where ``groups`` changes."""
    total = values.cumsum(axis=0)
    if groups.size == 0 or groups[0] == groups[-1]:  # one window (groups are non-decreasing)
        return total
    starts = np.flatnonzero(np.concatenate(([True], groups[1:] != groups[:-1])))
    base = np.zeros((starts.size, *values.shape[1:]))
    base[1:] = total[starts[1:] - 1]
    return total - np.repeat(base, np.diff(np.r_[starts, groups.size]), axis=0)
