"""The learners' least squares ``W = Φ̂⁺Ψ̂`` (eq. 27) with ``cond(Φ̂)`` and the numerical rank.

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
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

_EPS = float(np.finfo(float).eps)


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
    given, L = Phi.shape
    rows = given if rows is None else max(int(rows), given)
    if given >= L > 0:
        augmented = np.empty((given, L + 1), order="F")
        augmented[:, :L] = Phi
        augmented[:, L] = Psi
        qr, _, _, info = lapack.dgeqrf(augmented, overwrite_a=1)
        if info == 0:
            R = np.triu(qr[:L, :L])
            _, svals, _, info = lapack.dgesdd(R, compute_uv=0)
            if info == 0 and np.all(np.isfinite(svals)) and svals[-1] > max(rows, L) * _EPS * svals[0]:
                W, info = lapack.dtrtrs(R, qr[:L, L])
                if info == 0:
                    return W, float(svals[0] / svals[-1]), L
    return _svd_least_squares(Phi, Psi, rows)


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
