r"""The learners' least squares ``W = Φ̂⁺Ψ̂`` (eq. 27) with ``cond(Φ̂)`` and the numerical rank.

Both model-free learners solve one such system per sweep (GPI) or policy iteration (off-policy),
and refuse it when the rank is short or ``cond(Φ̂) > cond_max``. The condition number needs the
singular values of ``Φ̂``; the solution does not need an SVD of ``Φ̂`` when it has full rank:

1. ``[Φ̂ Ψ̂] = Q [R r; 0 ρ]`` (one Householder QR, LAPACK ``dgeqrf``, of the augmented matrix:
   ``Q'Ψ̂`` comes with it),
2. the singular values of ``Φ̂`` are those of the triangular ``R`` (``Q`` has orthonormal
   columns), from ``dgesdd`` without vectors on ``L x L`` instead of ``rows x L``,
3. full rank: ``W = R⁻¹ r`` (``dtrtrs``), the least-squares solution.

Rank-deficient, underdetermined or non-finite systems go to the SVD solver ``dgelss`` exactly
as before (minimum-norm solution with numpy.linalg.pinv's cut-off; a LinAlgError when LAPACK
fails). Measured (bench/core.py item 5): 936 x 78 in 1.21 ms against 1.73 ms for
``numpy.linalg.lstsq`` in the same run (docs/suite.md, Scale).

The singular values of ``R`` are the most expensive step (0.35 ms of a 0.55 ms solve at
``L = 78``), and a learner needs ``cond(Φ̂)`` mostly to compare it with ``cond_max``.
:func:`solve` therefore brackets it first with rigorous bounds from ``R`` and its explicit inverse
(LAPACK ``dtrtri``, ``L³/3`` flops):

.. math::
    \underline{\|M\|} \le \|M\|_2 \le \|M\|_F,
    \qquad \underline{κ} = \underline{\|R\|}\,\underline{\|R^{-1}\|} \le κ_2(R)
    \le \overline{\|R\|}\,\overline{\|R^{-1}\|} = \overline{κ}

with ``‖M‖`` from below by two power steps (``‖Mv‖ ≤ ‖M‖₂`` for every unit ``v``), computed only
when the upper end does not decide (:attr:`Solution.low`: an accepted fit never needs them). On the
suite's 6-mass chain the bracket is tight (``κ̄/κ`` median 1.5, at most 2.9; ``κ/κ̲`` median 1.0,
at most 2.7) and decides 94 % of the comparisons with ``cond_max``; :meth:`Solution.cond_over`
computes the singular values only when ``cond_max`` falls inside it (with a 0.1 % margin for the
rounding of ``R⁻¹``), and :attr:`Solution.cond` when the value is reported. The rank test and the
solution are those of :func:`least_squares`: the bracket decides the rank only where it is
certain, the singular values decide the rest, so every decision and every solution is the same.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

_EPS = float(np.finfo(float).eps)
#: a bound decides a comparison only this far from the limit (R⁻¹ carries rounding of order κ eps)
_MARGIN = 1.001
#: power steps of the lower norm bounds
_POWER_STEPS = 2


class Solution:
    """A least-squares solution whose ``cond(Φ̂)`` is computed when it is needed (module docstring).

    Attributes
    ----------
    W : numpy.ndarray
        The solution (as :func:`least_squares` gives it).
    rank : int
        The numerical rank (numpy.linalg.pinv's cut-off).
    low, high : float
        A bracket ``low <= cond(Φ̂) <= high`` (both ``cond`` once it is known). ``high`` comes with
        the solution; ``low`` (the power steps) is computed on its first use: an accepted fit, whose
        ``high`` is below ``cond_max``, never needs it.
    """

    __slots__ = ("W", "rank", "high", "_low", "_R", "_inverse", "_cond")

    def __init__(self, W: np.ndarray, rank: int, cond: float | None, R: np.ndarray | None = None,
                 inverse: np.ndarray | None = None, high: float = math.inf) -> None:
        self.W, self.rank, self._R, self._inverse, self._cond = W, rank, R, inverse, cond
        self.high = cond if cond is not None else high
        self._low = cond if cond is not None else (None if inverse is not None else 0.0)  # (None: on first use)

    @property
    def low(self) -> float:
        """The bracket's lower end (computed on the first use)."""
        if self._low is None:
            self._low = _lower_norm(self._R) * _lower_norm(self._inverse)
        return self._low

    @property
    def cond_known(self) -> bool:
        """Whether ``cond`` is computed already (reading it costs nothing more)."""
        return self._cond is not None

    @property
    def cond(self) -> float:
        """``cond(Φ̂)``: the ratio of the extreme singular values (computed on the first use)."""
        if self._cond is None:
            _, svals, _, info = lapack.dgesdd(self._R, compute_uv=0)
            if info != 0:
                raise np.linalg.LinAlgError(f"singular values of R: LAPACK dgesdd info = {info}")
            self._cond = float(svals[0] / svals[-1]) if svals[-1] > 0 else math.inf
            self._low = self.high = self._cond
        return self._cond

    def cond_over(self, limit: float) -> bool:
        """``cond(Φ̂) > limit``, from the bracket where it decides, else from the singular values."""
        if self._cond is None:
            if self.high * _MARGIN <= limit:
                return False
            if self.low >= limit * _MARGIN:
                return True
        return self.cond > limit


def describe_cond(name: str, solution: Solution) -> str:
    """``"name = value"`` when ``cond`` is computed, else ``"name >= low"`` (the bracket's lower end:
    a refusal decided by the bracket does not pay for the singular values to say how far over it is)."""
    if solution.cond_known:
        return f"{name} = {solution.cond:.3g}"
    return f"{name} >= {solution.low:.3g}"


def _frobenius(M: np.ndarray) -> float:
    """``‖M‖_F``, an upper bound of ``‖M‖₂`` (inf when it overflows: ``R⁻¹`` of a nearly singular ``R``)."""
    flat = M.ravel(order="K")  # (a view in the array's own order: LAPACK's are Fortran-ordered)
    with np.errstate(over="ignore", invalid="ignore"):
        return math.sqrt(float(flat @ flat))


def _lower_norm(M: np.ndarray) -> float:
    """A lower bound of ``‖M‖₂`` by power steps (``‖Mv‖ ≤ ‖M‖₂ ‖v‖`` for every ``v``)."""
    lower = 0.0
    with np.errstate(over="ignore", invalid="ignore"):  # (R⁻¹ of a nearly singular R: inf/NaN bound nothing)
        v = M.T @ M.sum(axis=1)  # (M'M 1: a start that a dominant singular direction rarely misses)
        for _ in range(_POWER_STEPS):
            size = math.sqrt(float(v @ v))
            if not 0.0 < size < math.inf:
                break
            w = M @ v
            lower = max(lower, math.sqrt(float(w @ w)) / size)
            v = M.T @ w
    return lower if math.isfinite(lower) else 0.0


def _upper_triangle(M: np.ndarray) -> np.ndarray:
    """``numpy.triu(M)`` of a square ``M`` (the same ``where``), Fortran-ordered like LAPACK's output
    (the LAPACK calls on it then copy nothing), its mask cached."""
    mask = _TRIANGLE_MASKS.get(M.shape[0])
    if mask is None:
        mask = _TRIANGLE_MASKS.setdefault(M.shape[0], np.asfortranarray(np.triu(np.ones(M.shape, dtype=bool))))
    return np.where(mask, M, 0.0)


_TRIANGLE_MASKS: dict[int, np.ndarray] = {}


def solve(Phi: np.ndarray, Psi: np.ndarray, rows: int | None = None, bracket: bool = True,
          order: np.ndarray | None = None) -> Solution:
    """:func:`least_squares` with ``cond(Φ̂)`` bracketed and computed only on demand (module docstring).

    The same solution and rank as :func:`least_squares` (which is this with ``bracket`` False: the
    singular values at once); raises as it does. ``order``: a permutation of the columns in which the
    QR factors them (the solution comes back in ``Φ̂``'s own order; singular values, rank and cond do
    not depend on it, the rounding does): a system whose first columns in that order are already
    triangular -- GPI's factored rows, where most columns are those of the R factor -- is factored at
    about half the cost, LAPACK's Householder steps skipping their vectors' trailing zeros.
    """
    given, L = Phi.shape
    rows = given if rows is None else max(int(rows), given)
    if order is not None and given >= L > 0:
        fit = solve(Phi[:, order], Psi, rows, bracket)
        W = np.empty_like(fit.W)
        W[order] = fit.W
        fit.W = W
        return fit
    if given >= L > 0:
        augmented = np.empty((given, L + 1), order="F")
        augmented[:, :L] = Phi
        augmented[:, L] = Psi
        qr, _, _, info = lapack.dgeqrf(augmented, overwrite_a=1)
        if info == 0:
            R = _upper_triangle(qr[:L, :L])
            inverse, info = lapack.dtrtri(R) if bracket else (None, 1)
            fit = _from_triangle(R, qr[:L, L], inverse if info == 0 else None, rows)
            if fit is not None:
                return fit
    W, cond, rank = _svd_least_squares(Phi, Psi, rows)
    return Solution(W, rank, cond)


def solve_with_triangular_lead(Phi: np.ndarray, Psi: np.ndarray, lead_inverse: np.ndarray,
                               rows: int | None = None) -> Solution:
    """:func:`solve` of a system whose first ``k`` columns are upper triangular in its first ``k`` rows
    and zero below them (the columns of an R factor), given the inverse of that ``k x k`` triangle.

    With ``Φ̂ = [T C_1; 0 C_2]`` the QR of ``[Φ̂ Ψ̂]`` is that of its lower block ``[C_2 Ψ̂_2] = Q_2
    [R_2 r_2; 0 ρ]`` alone: ``R = [T C_1; 0 R_2]``, ``Q'Ψ̂ = [Ψ̂_1; r_2]``, and ``R⁻¹ = [T⁻¹,
    -T⁻¹ C_1 R_2⁻¹; 0, R_2⁻¹]``. The off-policy learner's equations are such a system (``T``: the
    value columns of its rows' R factor, the same in every policy iteration): one ``(rows - k) x
    (L - k + 1)`` QR per iteration instead of ``rows x (L + 1)``. The same solution (up to rounding),
    rank, bracket and singular values as :func:`solve`, which it falls back to when the lower block
    has fewer rows than columns or a triangle is singular.
    """
    given, L = Phi.shape
    k = lead_inverse.shape[0]
    rows = given if rows is None else max(int(rows), given)
    rest = L - k
    if not (0 < k < L and given - k >= rest):
        return solve(Phi, Psi, rows)
    lower = np.empty((given - k, rest + 1), order="F")
    lower[:, :rest] = Phi[k:, k:]
    lower[:, rest] = Psi[k:]
    qr, _, _, info = lapack.dgeqrf(lower, overwrite_a=1)
    if info == 0:
        R2 = _upper_triangle(qr[:rest, :rest])
        inverse2, info = lapack.dtrtri(R2)
        if info == 0:
            R = np.zeros((L, L), order="F")
            R[:k, :] = Phi[:k, :]
            R[k:, k:] = R2
            inverse = np.zeros((L, L), order="F")
            inverse[:k, :k] = lead_inverse
            inverse[k:, k:] = inverse2
            inverse[:k, k:] = -(lead_inverse @ Phi[:k, k:]) @ inverse2
            fit = _from_triangle(R, np.concatenate((Psi[:k], qr[:rest, rest])), inverse, rows)
            if fit is not None:
                return fit
    return solve(Phi, Psi, rows)


def _from_triangle(R: np.ndarray, top: np.ndarray, inverse: np.ndarray | None, rows: int) -> Solution | None:
    """The full-rank solution ``R⁻¹ top`` of a system whose QR gave ``R`` and ``top = (Q'Ψ̂)[:L]``, with
    the bracket from ``R⁻¹`` (None: not known); None when the rank is short or LAPACK fails (the SVD
    solver decides then)."""
    L = R.shape[0]
    high = _frobenius(R) * _frobenius(inverse) if inverse is not None else math.inf
    if not math.isfinite(high):  # (no R⁻¹, or one too large to bound anything)
        inverse, high = None, math.inf
    fit = Solution(None, L, None, R, inverse, high)
    full_rank_below = 1.0 / (max(rows, L) * _EPS)  # the cut-off: full rank iff cond < this
    if fit.high * _MARGIN <= full_rank_below:  # certainly full rank: the singular values can wait
        fit.W, info = lapack.dtrtrs(R, top)
        if info == 0:
            return fit
    elif fit.low < full_rank_below * _MARGIN:  # not certainly short: the singular values decide
        _, svals, _, info = lapack.dgesdd(R, compute_uv=0)
        if info == 0 and np.all(np.isfinite(svals)) and svals[-1] > max(rows, L) * _EPS * svals[0]:
            W, info = lapack.dtrtrs(R, top)
            if info == 0:
                return Solution(W, L, float(svals[0] / svals[-1]))
    return None


def least_squares(Phi: np.ndarray, Psi: np.ndarray, rows: int | None = None) -> tuple[np.ndarray, float, int]:
    """``(W, cond(Φ̂), rank)`` of ``min ||Φ̂ W - Ψ̂||`` (module docstring).

    Singular values below ``max(rows, L) · eps · s_max`` (numpy.linalg.pinv's cut-off) count as
    zero; the rank is the number of the others, and a rank-deficient system gets the
    minimum-norm solution, as the pseudoinverse gives. ``rows`` (default: ``Φ̂``'s) is the number
    of rows the system stands for: a system compressed by an R factor
    (:mod:`gpi_ros.core.row_factor`) keeps the cut-off of the rows it replaces.

    Raises
    ------
    numpy.linalg.LinAlgError
        If LAPACK fails: the SVD does not converge (e.g. a NaN in the data) or an argument is
        illegal (e.g. no rows). Callers check the data are finite first (an infinity gives
        NaN weights, not an error).
    """
    solution = solve(Phi, Psi, rows, bracket=False)
    return solution.W, solution.cond, solution.rank


def _svd_least_squares(Phi: np.ndarray, Psi: np.ndarray, rows: int | None = None) -> tuple[np.ndarray, float, int]:
    """:func:`least_squares` by one LAPACK ``dgelss`` (SVD least squares): any shape and rank."""
    given, L = Phi.shape
    rows = given if rows is None else rows
    rhs = np.zeros(max(given, L))  # dgelss returns the solution in the first L entries
    rhs[:given] = Psi
    _, solution, svals, rank, _, info = lapack.dgelss(Phi, rhs, cond=max(rows, L) * _EPS)
    if info != 0:
        what = "SVD did not converge" if info > 0 else f"illegal argument {-info}"
        raise np.linalg.LinAlgError(f"least squares: {what} (LAPACK dgelss info = {info})")
    smallest = svals[min(given, L) - 1]
    cond = float(svals[0] / smallest) if smallest > 0 else float("inf")
    return solution[:L].copy(), cond, int(rank)


def max_eigenvalue(S: np.ndarray) -> float:
    """The largest eigenvalue of a symmetric ``S`` (its lower triangle read, as ``numpy.linalg.eigvalsh``
    does): LAPACK ``dsyevd`` without vectors called directly, 9 µs instead of 13 at n = 12.

    Both learners' value-monotonicity test (``λ_max(P - P_prev) ≤ monotone_tol · λ_max(P_prev)``
    between sweeps or policy iterations) reads it."""
    values, _, info = lapack.dsyevd(S, compute_v=0, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"eigenvalues: LAPACK dsyevd info = {info}")
    return float(values[-1])
