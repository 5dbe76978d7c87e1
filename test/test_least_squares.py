"""The learners' least squares (gpi_ros.core.least_squares) against numpy's SVD solvers.

Truth: ``numpy.linalg.lstsq`` / ``pinv`` (SVD) and ``numpy.linalg.cond`` on systems whose
singular values are set by construction (cond 1 ... 1e12), rank-deficient, square,
underdetermined and all-zero ones; both paths of the solver (QR for full rank, SVD otherwise).
"""

from __future__ import annotations

import numpy as np
import pytest

from gpi_ros.core.least_squares import _svd_least_squares, least_squares


def _system(rows: int, cols: int, cond: float, rank: int | None = None, seed: int = 0):
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.standard_normal((rows, rows)))
    V, _ = np.linalg.qr(rng.standard_normal((cols, cols)))
    k = min(rows, cols)
    s = np.logspace(0, -np.log10(cond), k)
    if rank is not None:
        s[rank:] = 0.0
    A = U[:, :k] @ np.diag(s) @ V[:, :k].T
    return A, rng.standard_normal(rows)


@pytest.mark.parametrize("rows,cols,cond", [(30, 10, 1.0), (30, 10, 1e4), (936, 78, 1e6), (270, 90, 1e8),
                                            (40, 40, 1e3), (120, 45, 1e12)])
def test_full_rank_systems_match_numpy(rows, cols, cond):
    A, b = _system(rows, cols, cond)
    W, c, rank = least_squares(A, b)
    expected = np.linalg.lstsq(A, b, rcond=None)[0]
    assert rank == cols
    assert c == pytest.approx(np.linalg.cond(A), rel=1e-6 if cond < 1e10 else 1e-3)
    # the solutions agree to the conditioning of the problem (backward-stable solvers)
    assert np.linalg.norm(W - expected) <= 1e-13 * cond * max(1.0, np.linalg.norm(expected))
    assert np.linalg.norm(A @ W - b) == pytest.approx(np.linalg.norm(A @ expected - b), rel=max(1e-9, 1e-15 * cond))


@pytest.mark.parametrize("rows,cols,rank", [(30, 10, 7), (10, 30, 10), (12, 12, 5), (5, 3, 0)])
def test_rank_deficient_and_underdetermined_give_the_minimum_norm_solution(rows, cols, rank):
    A, b = _system(rows, cols, 10.0, rank=rank)
    W, c, r = least_squares(A, b)
    assert r == rank
    assert np.allclose(W, np.linalg.pinv(A) @ b, atol=1e-10)
    if rank < min(rows, cols):
        assert c == np.inf or c > 1e12  # the zeroed singular values read as (numerically) zero
    else:
        assert c == pytest.approx(np.linalg.cond(A), rel=1e-9)


def test_the_qr_and_svd_paths_agree_where_both_apply():
    A, b = _system(200, 45, 1e5, seed=3)
    W, c, rank = least_squares(A, b)
    W_svd, c_svd, rank_svd = _svd_least_squares(A, b)
    assert rank == rank_svd == 45
    assert c == pytest.approx(c_svd, rel=1e-8)
    assert np.allclose(W, W_svd, rtol=0, atol=1e-8 * np.linalg.norm(W_svd))


def test_non_finite_data_raise_like_lapack():
    A, b = _system(30, 10, 10.0)
    A[3, 4] = np.nan
    with pytest.raises(np.linalg.LinAlgError, match="least squares"):
        least_squares(A, b)


def test_a_compressed_system_keeps_the_cut_off_of_the_rows_it_stands_for():
    # singular values 1 ... 1e-14: 1e-14 is above the cut-off of 20 rows (20 eps = 4.4e-15) and below
    # that of 1000 (2.2e-13): given rows=1000 (an R factor of 1000 rows) the rank is short, as it is
    # for the 1000 rows themselves
    rng = np.random.default_rng(5)
    U, _ = np.linalg.qr(rng.standard_normal((20, 5)))
    V, _ = np.linalg.qr(rng.standard_normal((5, 5)))
    A = U @ np.diag([1.0, 0.5, 0.1, 1e-3, 1e-14]) @ V.T
    b = rng.standard_normal(20)
    assert least_squares(A, b)[2] == 5
    W, cond, rank = least_squares(A, b, rows=1000)
    assert rank == 4
    np.testing.assert_allclose(W, np.linalg.pinv(A, rcond=1000 * np.finfo(float).eps) @ b, rtol=1e-8)
