"""The dynamics check of a detection under a learner's newest estimate (docs/algorithm.md, rule 1b).

A detection (the Bellman residual of the estimate above its threshold) asks: did the plant change,
or did the estimate's value extrapolate outside the region its rows came from? A value basis that
describes the plant's value only approximately (a nonlinear plant) cannot tell the two apart:
its Bellman residual rises in both cases. The plant's *increments* can, where a model class
describes them exactly. Over each sub-interval ``[t_l, t_{l+1}]`` of a plant
``x' = Θ' ψ(x) + B u`` (``ψ`` a vector of monomials),

.. math::
    x(t_{l+1}) - x(t_l) = Θ' \\int ψ(x)\\,dt + B \\int u\\,dt ,

a linear regression ``y_l = Θ' z_l`` with ``y_l = Δx_l - B ∫u`` and ``z_l = ∫ψ`` when ``B`` is
known (GPI), or ``y_l = Δx_l`` and ``z_l = [∫ψ; ∫u]`` when it is not (the off-policy learner).
``Θ`` is fitted on the update's rows only and asked to predict the rows since the update
(a predictive Chow test on the dynamics). With the same plant the prediction is as good as the
fit, whatever the policy and wherever the state went; after a change it is not. The model is
only a witness: no policy is computed from it (the learners stay model-free in what they apply).

The classes, nested: the linear one (``ψ(x) = x``) first, then ``ψ`` with the degrees ``d - 1`` of
the value basis' monomials of degrees ``d`` (the degrees of its policy ``u = -½R⁻¹B'∇V``: 1 and 3
for the polynomial basis of degrees 2 and 4) and the cubic monomials while there are at most
:data:`CUBIC_MAX_FEATURES` of them (n <= 6): a structure's restoring forces are odd in its
deflections, and the cubic term is the first nonlinear one of an odd force (a hardening or
softening spring; the Duffing chain's is exactly cubic). The rows since the update are one plant
if a class that decides predicts them; a change if one decides and none that decides does. A
class **decides** only where it describes the update's rows, ``rms(y - Θ'z) / rms(y) <=
DYNAMICS_EXACT`` on them with a well-conditioned regression (``DYNAMICS_COND_MAX``); elsewhere
(noise, a plant outside the classes, a regression the data do not excite) the check says why
it does not decide, and the value's pooled test decides on probation (windowing module).

The rows are the trapezoidal rule on ``ψ`` at the sample rate (exact on the held input), so
even exact data leave a relative error of the order ``(ω h)²`` that depends on where the state
is: the rows since the update may be predicted up to ``DYNAMICS_RISE_MAX`` times worse than the
fit plus ``DYNAMICS_FLOOR`` and still come from one plant. Measured on the Duffing chain
(docs/suite.md): the update's rows fit to 5e-11 .. 1e-4, the rows since predicted to at most
2.6e-4 without a change, and to 0.03 .. 0.96 after the 90 % stiffness loss.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
import numpy as np

from .basis import PolynomialBasis, QuadraticBasis, monomial_exponents

#: Largest relative rms ``rms(y - Θz) / rms(y)`` on the update's rows for the check to decide.
DYNAMICS_EXACT = 1e-4
#: The rows since the update are one plant if predicted within this factor of the fit's own level ...
DYNAMICS_RISE_MAX = 100.0
#: ... plus this (relative rms): the trapezoidal rule's error of exact data, which depends on where the
#: state is and how fast it moves, not on how well the fit absorbed it on its own rows (the Duffing
#: chain under 0.3 N probing: rows since predicted to 7.7e-6 against 5.8e-8 on the update's own); the
#: same level as :data:`DYNAMICS_EXACT`, where the class is said to describe rows at all.
DYNAMICS_FLOOR = 1e-4
#: Largest condition number of the column-equilibrated regression for the check to decide.
DYNAMICS_COND_MAX = 1e8
#: The cubic class is added while it has at most this many monomials, C(n + 2, 3) (n <= 6: 56).
CUBIC_MAX_FEATURES = 56


@dataclass(frozen=True)
class DynamicsVerdict:
    """What the dynamics check found.

    Attributes
    ----------
    decisive
        The class describes the update's rows (it decides); if False, ``one_plant`` is meaningless.
    one_plant
        The rows since the update are predicted by the model of the update's rows.
    figures
        The check in words: the fit's and the prediction's relative rms, the bound (or why it does
        not decide).
    """

    decisive: bool
    one_plant: bool
    figures: str


class DynamicsCheck:
    """Increment models of the plant in nested classes (module docstring).

    ``ψ(x)`` holds the monomials of the class's degrees, degree 1 (``x`` itself) first; the check tries
    the linear class (the first ``n`` columns) and then the whole one.

    Parameters
    ----------
    n
        State dimension.
    degrees
        Increasing odd degrees of ``ψ``'s monomials, the first one 1.
    B
        The known input matrix ``(n, m)``, or None (the regression fits it too).
    """

    def __init__(self, n: int, degrees: tuple[int, ...], B: np.ndarray | None) -> None:
        self.n, self.degrees, self.B = int(n), tuple(int(d) for d in degrees), B
        # the monomials of each degree above 1 as the indices of their factors, (M_d, d): x_i x_j x_k = (i, j, k)
        self._factors = [np.array([np.repeat(np.arange(self.n), e) for e in sorted(monomial_exponents(self.n, d),
                                                                               reverse=True)], dtype=int)
                         for d in self.degrees[1:]]
        self.p = self.n + sum(f.shape[0] for f in self._factors)
        # ... and their flat indices into x ⊗ ... ⊗ x (d factors): one sample's monomials in two numpy calls per degree
        self._flat = [np.ravel_multi_index(tuple(f.T), (self.n,) * f.shape[1]) for f in self._factors]
        self.linear = self.p == self.n
        self.stages = (self.n,) if self.linear else (self.n, self.p)  # columns of each class tried

    @classmethod
    def for_basis(cls, basis, B: np.ndarray | None) -> "DynamicsCheck | None":
        """The check for a learner with value ``basis`` (None for a basis it has no class for): the
        degrees ``d - 1`` of the basis' monomials (module docstring), and the cubic ones too while there
        are at most :data:`CUBIC_MAX_FEATURES` of them."""
        if isinstance(basis, QuadraticBasis):
            degrees = {1}
        elif isinstance(basis, PolynomialBasis):
            degrees = {d - 1 for d in basis.degrees}
        else:
            return None
        if math.comb(basis.n + 2, 3) <= CUBIC_MAX_FEATURES:
            degrees.add(3)
        return cls(basis.n, tuple(sorted(degrees)), B)

    def features(self, X: np.ndarray) -> np.ndarray:
        """``ψ(x)`` for each row of ``X``: shape ``(N, p)``, ``x`` first."""
        X = np.atleast_2d(np.asarray(X, float))
        if self.linear:
            return X
        blocks = [X]
        for factors in self._factors:  # one product of gathered columns per factor (3 for the cubic ones)
            block = X[:, factors[:, 0]]
            for j in range(1, factors.shape[1]):
                block = block * X[:, factors[:, j]]
            blocks.append(block)
        return np.concatenate(blocks, axis=1)

    def point(self, x: np.ndarray) -> np.ndarray:
        """``ψ(x)`` of one sample ``x`` (n,), shape ``(p,)``: :meth:`features` for the per-sample path (the
        tensor powers of ``x`` and a gather, 2 µs instead of 5 at n = 4)."""
        if self.linear:
            return np.array(x, float)
        blocks, power, degree = [x], x, 1
        for flat, factors in zip(self._flat, self._factors):
            while degree < factors.shape[1]:
                power, degree = np.multiply.outer(power, x), degree + 1
            blocks.append(power.ravel()[flat])
        return np.concatenate(blocks)

    def describe(self, columns: int) -> str:
        """The class of the first ``columns`` features in words."""
        if columns == self.n:
            return "linear class"
        return "class of monomials of degrees " + ", ".join(str(d) for d in self.degrees)

    def regression(self, dx: np.ndarray, Ipsi: np.ndarray, Iu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(Y, Z)`` of rows ``dx`` (increments ``(N, n)``), ``Ipsi`` (``∫ψ``, ``(N, p)`` or its first
        columns), ``Iu`` (``∫u``, ``(N, m)``): ``Y = Z Θ`` for the plant (module docstring)."""
        if self.B is not None:
            return dx - Iu @ self.B.T, Ipsi
        return dx, np.concatenate((Ipsi, Iu), axis=1)

    def model(self, dx: np.ndarray, Ipsi: np.ndarray, Iu: np.ndarray) -> tuple[np.ndarray, float]:
        """``(Θ, cond)``: the least-squares model of the rows (``Θ`` ``(p, n)``, or ``(p + m, n)`` with ``B``
        fitted, its last ``m`` rows ``B'``) and the condition number of the column-equilibrated regression."""
        Y, Z = self.regression(dx, Ipsi, Iu)
        scale = np.sqrt(np.sum(Z ** 2, axis=0))
        scale[scale == 0.0] = 1.0
        U, s, Vt = np.linalg.svd(Z / scale, full_matrices=False)
        cond = float(s[0] / s[-1]) if s.size and s[-1] > 0 else math.inf
        with np.errstate(divide="ignore", invalid="ignore"):
            Theta = (Vt.T @ ((U.T @ Y) / s[:, None])) / scale[:, None]
        return Theta, cond

    def verdict(self, dx: np.ndarray, Ipsi: np.ndarray, Iu: np.ndarray, own: int) -> DynamicsVerdict:
        """The check on rows oldest first (:meth:`regression`'s); the first ``own`` rows are the update's,
        the others those since. One plant if a class that decides predicts the rows since; a change if
        one decides and none that decides does."""
        found: list[DynamicsVerdict] = []
        for columns in self.stages:
            verdict = self._verdict(columns, dx, Ipsi[:, :columns], Iu, own)
            if verdict.decisive and verdict.one_plant:
                return verdict
            found.append(verdict)
        figures = "; ".join(v.figures for v in found)
        return DynamicsVerdict(any(v.decisive for v in found), False, figures)

    def _verdict(self, columns: int, dx: np.ndarray, Ipsi: np.ndarray, Iu: np.ndarray, own: int) -> DynamicsVerdict:
        """One class's verdict: the first ``columns`` features (``Ipsi`` already cut to them)."""
        Y, Z = self.regression(dx, Ipsi, Iu)
        name = f"the increments in the {self.describe(columns)}"
        name += " (B known)" if self.B is not None else " (B fitted)"
        if own < Z.shape[1] + 1 or own >= Y.shape[0]:
            return DynamicsVerdict(False, False, f"{name}: {own} rows of the update for {Z.shape[1]} coefficients "
                                   f"and {Y.shape[0] - own} since: not decisive")
        if not (math.isfinite(float(Y.sum())) and math.isfinite(float(Z.sum()))):
            return DynamicsVerdict(False, False, f"{name}: non-finite rows: not decisive")
        Theta, cond = self.model(dx[:own], Ipsi[:own], Iu[:own])
        if not (cond <= DYNAMICS_COND_MAX):
            return DynamicsVerdict(False, False, f"{name}: cond {cond:.3g} > {DYNAMICS_COND_MAX:g} on the update's "
                                   f"{own} rows (the data do not excite the class): not decisive")
        own_rel = _relative_rms(Y[:own] - Z[:own] @ Theta, Y[:own])
        new_rel = _relative_rms(Y[own:] - Z[own:] @ Theta, Y[own:])
        if not own_rel <= DYNAMICS_EXACT:
            return DynamicsVerdict(False, False, f"{name}: the update's {own} rows fit to rms {own_rel:.3g} > "
                                   f"{DYNAMICS_EXACT:g} (noise, or a plant outside the class): not decisive")
        bound = DYNAMICS_RISE_MAX * own_rel + DYNAMICS_FLOOR
        return DynamicsVerdict(True, bool(new_rel <= bound),
                               f"{name}: the model of the update's {own} rows (rms {own_rel:.3g}) predicts the "
                               f"{Y.shape[0] - own} rows since to rms {new_rel:.3g} (one plant: at most {bound:.3g} "
                               f"= {DYNAMICS_RISE_MAX:g} x that + {DYNAMICS_FLOOR:g})")


def _relative_rms(residual: np.ndarray, y: np.ndarray) -> float:
    """``sqrt(Σ residual²) / sqrt(Σ y²)`` (inf for ``y = 0``)."""
    denominator = math.sqrt(float(np.vdot(y, y)))
    return math.sqrt(float(np.vdot(residual, residual))) / denominator if denominator > 0 else math.inf
