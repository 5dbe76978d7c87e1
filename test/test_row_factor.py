"""R factors of the learners' policy-free rows (gpi_ros.core.row_factor) against the rows themselves.

Truth: the Gram matrix and column sums of the anchored rows (windowing.cumulative_by_group on the
slice a decision reads), and numpy's least squares on the rows as they are.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gpi_ros.core.events import RESTART, UPDATE
from gpi_ros.core.gpi import GpiLearner
from gpi_ros.core.least_squares import least_squares
from gpi_ros.core.offpolicy import OffPolicyLearner
from gpi_ros.core.basis import QuadraticBasis
from gpi_ros.core.row_factor import RowFactors, unit_products, vech_units
from gpi_ros.core.runner import run_scenario
from gpi_ros.core.scenario import load_scenario
from gpi_ros.core.windowing import cumulative_by_group

CONFIG = Path(__file__).resolve().parents[1] / "config"


def _stream(rng, sizes, columns):
    """Rows (scaled over 6 decades, like the learners' columns) and their groups (windows)."""
    groups = np.repeat(np.arange(len(sizes)), sizes)
    scale = np.logspace(0, 6, columns)
    return rng.standard_normal((groups.size, columns)) * scale, groups


def _check(factor, rows, groups, anchored=True, block=None):
    # R'R = Y'Y; R is the triangle, with the rows not folded yet (fewer than a block) stacked on top
    A = cumulative_by_group(rows, groups) if anchored else rows
    assert factor is not None and factor.rows == A.shape[0]
    gram = A.T @ A
    np.testing.assert_allclose(factor.R.T @ factor.R, gram, rtol=1e-10, atol=1e-12 * np.abs(gram).max())
    columns = A.shape[1]
    triangle = factor.R[-columns:]
    assert np.array_equal(triangle, np.triu(triangle))
    assert factor.R.shape[0] - columns < (block or columns + 1)
    np.testing.assert_allclose(factor.column_sums, A.sum(axis=0), rtol=1e-12, atol=1e-9 * np.abs(A).max())


@pytest.mark.parametrize("block", [1, 3, 8])
@pytest.mark.parametrize("anchored", [True, False])
def test_factor_of_the_newest_rows_is_their_triangle(block, anchored):
    # windows of unequal length (a window cut short by a data break), folded in blocks that do not
    # divide them: every window-aligned set of newest rows has the triangle of its anchored rows
    rng = np.random.default_rng(0)
    rows, groups = _stream(rng, [13, 20, 7, 20, 20], 9)
    factors = RowFactors(9, span=60, anchored=anchored, block=block)
    for row, group in zip(rows, groups):
        factors.append(row, int(group))
    assert factors.total == rows.shape[0]
    for k in (20, 40, 47):  # one, two, three windows (one of 7 rows)
        _check(factors.of_newest(k), rows[-k:], groups[-k:], anchored, block)
    for k in (5, 21, 33, 60):  # sets that start inside a window: its tail anchored from their first row
        _check(factors.of_newest(k), rows[-k:], groups[-k:], anchored, block)
    factors.prepare(80 - 55)   # a prepared merge from inside a window serves the set from there
    assert (25, 60) in factors._merged
    _check(factors.of_newest(55), rows[-55:], groups[-55:], anchored, block)
    assert factors.of_newest(61) is None and factors.of_newest(0) is None  # beyond the span; no rows
    factors.append(rows[0], 5)  # a new window: the windows no decision reaches any more are dropped
    assert factors._segments[0].first == 13
    _check(factors.of_newest(48), np.vstack((rows[-47:], rows[:1])), np.r_[groups[-47:], 5], anchored, block)


def test_worth_it_only_from_as_many_rows_as_columns():
    factors = RowFactors(5, span=100, anchored=False, block=2)
    rng = np.random.default_rng(3)
    for r in range(12):
        factors.append(rng.standard_normal(5), group=0)
    assert factors.worth_it(4) is None                     # fewer rows than columns: solve them as they are
    assert factors.worth_it(12).rows == factors.of_newest(12).rows == 12


def test_vech_units_rebuild_the_symmetric_matrix_in_the_quadratic_basis_order():
    n = 4
    rng = np.random.default_rng(5)
    S = rng.standard_normal((n, n))
    S = S + S.T
    (i, j), U = vech_units(n)
    assert np.allclose(np.tensordot(S[i, j], U, axes=1), S)
    basis = QuadraticBasis(n)
    assert np.array_equal(i, basis.rows) and np.array_equal(j, basis.cols)
    M = rng.standard_normal((n, 2))
    assert np.array_equal(unit_products((i, j), M), U @ M)  # the products without the unit matrices


def test_prepared_merge_is_the_same_factor_and_cached():
    rng = np.random.default_rng(1)
    rows, groups = _stream(rng, [10, 10, 10, 4], 6)
    factors = RowFactors(6, span=40, anchored=True, block=4)
    for row, group in zip(rows, groups):
        factors.append(row, int(group))
    factors.prepare(0)                      # the three finished windows merged before the decision
    assert len(factors._merged) == 1
    _check(factors.of_newest(34), rows, groups, block=4)
    factors.append(rows[-1], int(groups[-1]))  # the open window grows: the prepared merge still serves
    _check(factors.of_newest(35), np.vstack((rows, rows[-1])), np.r_[groups, groups[-1]], block=4)
    assert len(factors._merged) == 1


@pytest.mark.parametrize("prepared_after", [0, 1, 5])
def test_a_prepared_start_follows_the_open_window_without_a_merge(monkeypatch, prepared_after):
    # prepared when the open window has 0, 1 or 5 rows, then 9 more rows come (blocks of 4 and rows
    # pending): every factor from the prepared start is the triangle of its rows, and none is a merge
    rng = np.random.default_rng(2)
    rows, groups = _stream(rng, [10, 10, 14], 6)
    factors = RowFactors(6, span=40, anchored=True, block=4)
    upto = 20 + prepared_after
    for row, group in zip(rows[:upto], groups[:upto]):
        factors.append(row, int(group))
    if prepared_after == 0:  # the window's first row comes after the prepare: prepare at its first row
        factors.append(rows[upto], int(groups[upto]))
        upto += 1
    factors.prepare(5)
    assert 5 in factors._segments[-1].followers
    import gpi_ros.core.row_factor as module
    merges = []
    monkeypatch.setattr(module, "merge", lambda *a: merges.append(a) or pytest.fail("merged"))
    for k in range(upto, rows.shape[0]):
        factors.append(rows[k], int(groups[k]))
        _check(factors.of_newest(k + 1 - 5), rows[5 : k + 1], groups[5 : k + 1], block=4)
    assert not merges


def test_reading_a_factor_folds_nothing_the_pending_rows_are_stacked(monkeypatch):
    # a decision reads the open window's factor and a prepared one while 3 rows of a block of 4 wait:
    # no fold (LAPACK dtpqrt) at the reading, those rows stacked under the triangles; the next row
    # fills the block and folds it (the segment's triangle and the one prepared), and a new window
    # folds the closed one's pending rows into its own triangle only (nothing reads its followers)
    rng = np.random.default_rng(4)
    rows, groups = _stream(rng, [10, 7, 1], 6)
    factors = RowFactors(6, span=40, anchored=True, block=4)
    for row, group in zip(rows[:11], groups[:11]):
        factors.append(row, int(group))
    factors.prepare(2)
    import gpi_ros.core.row_factor as module
    folds = []
    fold = module._fold
    monkeypatch.setattr(module, "_fold", lambda *a, **k: folds.append(a[1].shape[0]) or fold(*a, **k))
    for k in range(11, 14):
        factors.append(rows[k], int(groups[k]))
    assert folds == []
    own, prepared = factors.of_newest(4), factors.of_newest(12)
    assert folds == [] and own.R.shape == prepared.R.shape == (6 + 3, 6)
    _check(own, rows[10:14], groups[10:14], block=4)
    _check(prepared, rows[2:14], groups[2:14], block=4)
    factors.append(rows[14], int(groups[14]))
    assert folds == [4, 4]
    for k in range(15, 18):
        factors.append(rows[k], int(groups[k]))
    assert folds == [4, 4, 2]  # the 7-row window's last 2 rows, into its own triangle
    _check(factors.of_newest(8), rows[10:18], groups[10:18], block=4)


@pytest.mark.parametrize("window", [11, 14, 16])
def test_a_prepared_window_end_reads_its_triangles_with_one_row_stacked(window):
    # the learners prepare at a window's first row (which folds it); one row before the window's end
    # the pending rows are folded, so the decision's factors (the window's own and the prepared one)
    # carry one stacked row, where they would carry 2, 3 and 3 (blocks of 4)
    rng = np.random.default_rng(6)
    rows, groups = _stream(rng, [window, window], 6)
    factors = RowFactors(6, span=2 * window, anchored=True, block=4)
    for k, (row, group) in enumerate(zip(rows, groups)):
        factors.append(row, int(group))
        if k == window:  # the second window's first row
            factors.prepare_window_end({window, 2 * window}, window, factors.total)
    own, both = factors.of_newest(window), factors.of_newest(2 * window)
    assert own.R.shape == both.R.shape == (6 + 1, 6)
    _check(own, rows[window:], groups[window:], block=2)
    _check(both, rows, groups, block=2)


@pytest.mark.parametrize("since", [12, 15])
def test_an_eager_window_end_also_prepares_the_rows_since_the_restart(monkeypatch, since):
    # a learner without an estimate fits at every sub-interval end on every row since its (re)start
    # (up to its largest read, 20 rows here): the window-end decision would read the newest 20, which
    # start later than the rows since the restart (the last `since` rows of a 16-row window, then a
    # window of 10). With eager=True the window's first row prepares that start too, and each such read
    # in the window is the triangle of its rows without a merge; without it every read merges
    rng = np.random.default_rng(8)
    rows, groups = _stream(rng, [16, 10], 6)
    first = 16 - since
    import gpi_ros.core.row_factor as module
    merge = module.merge
    for eager in (True, False):
        factors = RowFactors(6, span=40, anchored=True, block=4)
        factors.restart(rows[first:16], groups[first:16])
        factors.append(rows[16], int(groups[16]))
        start = factors.total - (since + 1)
        factors.prepare_window_end({10, 20}, 10, since + 1, eager=eager)
        assert (start in factors._segments[-1].followers) == eager
        merges = []
        monkeypatch.setattr(module, "merge", lambda *a: merges.append(a) or merge(*a))
        for k in range(17, 26):
            factors.append(rows[k], int(groups[k]))
            _check(factors.of_newest(k + 1 - first), rows[first : k + 1], groups[first : k + 1], block=4)
        assert (merges == []) == eager, merges
        monkeypatch.setattr(module, "merge", merge)
    # as many rows since the restart as the largest read: nothing more to prepare
    factors = RowFactors(6, span=40, anchored=True, block=4)
    for row, group in zip(rows[:17], groups[:17]):
        factors.append(row, int(group))
    factors.prepare_window_end({10, 17}, 10, 17, eager=True)
    assert list(factors._segments[-1].followers) == [factors.total - 1 + 10 - 17]


def test_restart_keeps_the_kept_rows_anchored_from_their_first():
    # a restart keeps the newest rows of a window (those that revealed the change): their factor is
    # anchored from the first kept row, as the learner's rows read from there are
    rng = np.random.default_rng(2)
    rows, groups = _stream(rng, [10, 10], 5)
    factors = RowFactors(5, span=30, anchored=True, block=3)
    for row, group in zip(rows, groups):
        factors.append(row, int(group))
    factors.restart(rows[-3:], groups[-3:])
    assert factors.total == 20
    more, _ = _stream(rng, [6], 5)
    for row in more:
        factors.append(row, 2)
    kept_and_new = np.vstack((rows[-3:], more))
    _check(factors.of_newest(9), kept_and_new, np.r_[groups[-3:], [2] * 6], block=3)
    _check(factors.of_newest(6), more, np.full(6, 2), block=3)
    assert factors.of_newest(10) is None and factors.of_newest(12) is None  # the rows before the restart are gone


def test_factored_least_squares_equals_the_rows_least_squares():
    # the system R G instead of Y G: the same solution, condition number, rank and residual norm
    rng = np.random.default_rng(3)
    rows, groups = _stream(rng, [30, 30, 30], 11)
    factors = RowFactors(11, span=90, anchored=True)
    for row, group in zip(rows, groups):
        factors.append(row, int(group))
    Y = cumulative_by_group(rows, groups)
    G = rng.standard_normal((11, 6))
    factor = factors.of_newest(90)
    W, cond, rank = least_squares(Y @ G[:, :5], Y @ G[:, 5])
    Wc, condc, rankc = least_squares(factor.R @ G[:, :5], factor.R @ G[:, 5], rows=factor.rows)
    np.testing.assert_allclose(Wc, W, rtol=1e-8)
    np.testing.assert_allclose(condc, cond, rtol=1e-8)
    assert rank == rankc == 5
    np.testing.assert_allclose(np.linalg.norm(factor.R @ (G[:, :5] @ Wc - G[:, 5])),
                               np.linalg.norm(Y @ (G[:, :5] @ W - G[:, 5])), rtol=1e-8)
    W_np = np.linalg.lstsq(Y @ G[:, :5], Y @ G[:, 5], rcond=None)[0]
    np.testing.assert_allclose(Wc, W_np, rtol=1e-8)


@pytest.mark.parametrize("name, learner", [("gpi", GpiLearner), ("offpolicy", OffPolicyLearner)])
def test_learner_decisions_from_the_factors_equal_the_decisions_from_the_rows(monkeypatch, name, learner):
    # the fits solve R G (2L + 1 or 2L + mn rows) instead of the rows they read: the same events (kind,
    # time) and weights as the same learner solving every row, on the suite's 3-mass
    # chain (L = 21; 4 windows of rows while unconfirmed; the damage at 30 s, a restart with kept rows),
    # and the factors did serve most fits
    scenario = replace(load_scenario(CONFIG / "suite" / "chain3_stiffness_loss.yaml"), duration=45.0)
    served = []
    factor_of = learner._factor_of

    def counting(self, rows):
        factor = factor_of(self, rows)
        served.append(factor is not None)
        return factor

    monkeypatch.setattr(learner, "_factor_of", counting)
    factored = run_scenario(scenario, [name])[name]
    monkeypatch.setattr(learner, "_factor_of", lambda self, rows: None)
    rows = run_scenario(scenario, [name])[name]
    assert sum(served) >= 10 and sum(served) >= 0.5 * len(served), (sum(served), len(served))
    # (not the sweeps/iterations count: at the off-policy learner's first fit cond = 8.7e7, and where its
    # iteration stops, 7 or 9, moves with the rounding; the gains it ends with agree to 1.6e-9)
    events = [(e.kind, e.t) for e in rows.events]
    assert [(e.kind, e.t) for e in factored.events] == events
    assert RESTART in {k for k, _ in events} and sum(k == UPDATE for k, _ in events) >= 3
    for a, b in zip(factored.events, rows.events):
        np.testing.assert_allclose(a.weights, b.weights, rtol=1e-7, atol=1e-9 * np.abs(b.weights).max())


def test_the_triangle_of_a_factor_with_stacked_rows_has_its_gram_matrix():
    # 3 rows of a block of 4 wait, stacked on top of the triangle: triangle() folds them into a copy
    rng = np.random.default_rng(5)
    rows, groups = _stream(rng, [13], 6)
    factors = RowFactors(6, span=40, anchored=True, block=4)
    for row, group in zip(rows, groups):
        factors.append(row, int(group))
    stacked = factors.of_newest(13)
    assert stacked.R.shape == (6 + 1, 6)
    before = stacked.R.copy()
    T = stacked.triangle()
    assert T.shape == (6, 6) and np.array_equal(np.tril(T, -1), np.zeros((6, 6)))
    np.testing.assert_allclose(T.T @ T, stacked.R.T @ stacked.R, rtol=1e-12, atol=1e-12)
    assert np.array_equal(stacked.R, before)  # a copy: the factor read is unchanged
    for _ in range(3):  # the block fills and folds: a plain triangle is returned as it is
        factors.append(rng.standard_normal(6), int(groups[-1]))
    square = factors.of_newest(16)
    assert square.R.shape == (6, 6) and square.triangle() is square.R
