"""The learners' least squares (gpi_ros.core.least_squares) against numpy's SVD solvers.

Truth: ``numpy.linalg.lstsq`` / ``pinv`` (SVD) and ``numpy.linalg.cond`` on systems whose
singular values are set by construction (cond 1 ... 1e12), rank-deficient, square,
underdetermined and all-zero ones; both paths of the solver (QR for full rank, SVD otherwise).
``solve`` (cond bracketed, computed on demand) against ``least_squares`` (bit for bit) and the
bracket against the singular values.
"""

from __future__ import annotations

import numpy as np
import pytest

from gpi_ros.core.least_squares import _svd_least_squares, describe_cond, least_squares, solve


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


SHAPES = [(30, 10, 1.0, None), (157, 78, 1e4, None), (157, 78, 1e7, None), (168, 90, 9.99e7, None),
          (168, 90, 1.01e8, None), (157, 78, 1e10, None), (120, 45, 1e13, None), (30, 10, 10.0, 7),
          (10, 30, 10.0, None), (12, 12, 10.0, 5), (5, 3, 10.0, 0)]


@pytest.mark.parametrize("rows,cols,cond,rank", SHAPES)
def test_solve_is_least_squares_with_a_rigorous_bracket_of_cond(rows, cols, cond, rank):
    for seed in range(3):
        A, b = _system(rows, cols, cond, rank=rank, seed=seed)
        W, c, r = least_squares(A, b)
        fit = solve(A, b)
        np.testing.assert_array_equal(fit.W, W)  # the same LAPACK calls: bit for bit
        assert fit.rank == r
        low, high = fit.low, fit.high
        assert low <= c * (1 + 1e-9) and c <= high * (1 + 1e-9), (low, c, high)
        # the comparison with any limit is the exact one, also right at the bracket's ends and at cond
        for limit in (0.5 * low, low, 0.999 * c, c, 1.001 * c, high, 2.0 * high, 1e8):
            assert fit.cond_over(limit) == (c > limit), (limit, low, c, high)
        assert fit.cond == c


def test_the_bracket_is_tight_on_ill_conditioned_systems():
    # what makes the bracket worth it: it decides a comparison unless cond_max is within a small factor
    for seed in range(5):
        A, b = _system(157, 78, 1e9, seed=seed)
        fit = solve(A, b)
        exact = np.linalg.cond(A)
        assert exact / fit.low < 3 and fit.high / exact < 10, (fit.low, exact, fit.high)


def test_a_refusal_text_gives_the_value_or_the_bracket():
    A, b = _system(157, 78, 1e10)
    fit = solve(A, b)
    assert fit.cond_over(1e8) and not fit.cond_known  # decided by the bracket: no singular values
    assert describe_cond("cond(Phi)", fit) == f"cond(Phi) >= {fit.low:.3g}" and fit.low > 1e8
    exact = fit.cond
    assert describe_cond("cond(Phi)", fit) == f"cond(Phi) = {exact:.3g}"


def test_a_fit_the_upper_end_accepts_computes_no_lower_bound_nor_singular_values(monkeypatch):
    # the common case of a sweep: cond well below cond_max. The power steps (the lower end) and the
    # singular values are computed only when asked for, and then agree with numpy
    import gpi_ros.core.least_squares as module
    A, b = _system(157, 78, 1e4)
    calls = []
    lower_norm = module._lower_norm
    monkeypatch.setattr(module, "_lower_norm", lambda M: calls.append(M.shape) or lower_norm(M))
    fit = solve(A, b)
    assert not fit.cond_over(1e8) and not fit.cond_known and calls == []
    exact = np.linalg.cond(A)
    assert fit.high >= exact * (1 - 1e-9)
    assert fit.low <= exact * (1 + 1e-9) and calls == [(78, 78), (78, 78)]
    np.testing.assert_allclose(fit.cond, exact, rtol=1e-9)


@pytest.mark.parametrize("cond", [1e2, 1e7])
def test_a_column_order_changes_the_rounding_only(cond):
    # solve(order=p) factors the columns in the order p and returns the solution in the system's own
    # order: the same solution (to rounding), rank and condition number as without it
    A, b = _system(157, 78, cond, seed=1)
    order = np.random.default_rng(2).permutation(78)
    W, c, r = least_squares(A, b)
    fit = solve(A, b, order=order)
    np.testing.assert_allclose(fit.W, W, rtol=1e-12 * cond, atol=1e-12 * cond * np.abs(W).max())
    assert fit.rank == r
    np.testing.assert_allclose(fit.cond, c, rtol=1e-9)


@pytest.mark.parametrize("cond,rank", [(1e2, None), (1e7, None), (1e11, None), (1e4, 85)])
def test_a_triangular_lead_gives_the_same_fit_as_the_full_qr(cond, rank):
    # an R factor's columns first (triangular, zero below), then dense ones: the off-policy equations
    from scipy.linalg import lapack

    from gpi_ros.core.least_squares import solve_with_triangular_lead

    A, b = _system(200, 168, cond, seed=3)
    R = np.linalg.qr(A, mode="r")
    G = np.random.default_rng(4).standard_normal((168 - 78, 12))
    Phi = np.concatenate((R[:, :78], R[:, 78:] @ G), axis=1)
    if rank is not None:  # short rank in the dense columns: both go to the SVD solver
        Phi[:, rank:] = Phi[:, rank - 1 : rank][:, [0] * (90 - rank)]
    Psi = R @ b[:168]
    inverse, info = lapack.dtrtri(R[:78, :78])
    assert info == 0
    fast, full = solve_with_triangular_lead(Phi, Psi, inverse, rows=900), solve(Phi, Psi, rows=900)
    assert fast.rank == full.rank == (90 if rank is None else rank)
    assert fast.cond == pytest.approx(full.cond, rel=1e-6)
    assert fast.low <= fast.cond <= fast.high
    expected = np.linalg.lstsq(Phi, Psi, rcond=None)[0]
    assert np.linalg.norm(fast.W - full.W) <= 1e-12 * min(full.cond, 1e12) * max(1.0, np.linalg.norm(expected))
    for limit in (1e3, 1e8, 1e12):  # the same decisions
        assert fast.cond_over(limit) == full.cond_over(limit)


def test_a_triangular_lead_without_enough_rows_below_falls_back():
    from scipy.linalg import lapack

    from gpi_ros.core.least_squares import solve_with_triangular_lead

    A, b = _system(40, 20, 1e3)
    R = np.linalg.qr(A, mode="r")
    Phi = R[:12]  # 12 rows, 8 of them under the 4-column lead: fewer than the 16 dense columns
    inverse = lapack.dtrtri(R[:4, :4])[0]
    fast, full = solve_with_triangular_lead(Phi, b[:12], inverse), solve(Phi, b[:12])
    assert fast.rank == full.rank and np.allclose(fast.W, full.W)
