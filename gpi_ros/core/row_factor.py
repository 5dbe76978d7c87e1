"""Fixed-size statistics of the learners' growing row sets: R factors of their policy-free rows.

Both model-free learners solve, at each decision, least-squares systems whose rows are linear
in a *policy-free* row ``y_l`` (``c`` numbers per sub-interval) and whose dependence on the
evaluated policy ``E`` is a matrix ``G(E)`` applied on the right:

.. math::
    [\\hat Φ(E)\\;\\hat Ψ(E)] = Y\\,G(E), \\qquad Y = [y_1; \\dots; y_N] \\in \\mathbb{R}^{N \\times c}

(GPI with the quadratic basis and a known ``B``: ``y_l = [φ(x_l) - φ(x_{l+1}) + a_l,
\\mathrm{vech}\\,I_{xx,l}, q_l]``, :mod:`gpi_ros.core.gpi`; the off-policy learner: ``y_l =
[φ(x_l) - φ(x_{l+1}), \\mathrm{vec}\\,I_{ux,l}, \\mathrm{vech}\\,I_{xx,l}]``). With the thin QR
``Y = Q_Y R_Y`` (``R_Y`` upper triangular, ``c x c``, ``Q_Y`` with orthonormal columns),

.. math::
    \\min_W \\|\\hat Φ W - \\hat Ψ\\| = \\min_W \\|R_Y G_Φ W - R_Y g_Ψ\\|,

the same solution, the same singular values (so the same ``cond(Φ̂)``) and the same residual
norm, from ``c`` rows instead of ``N``: at n = 12 states, 157 rows instead of the 936 of four
windows. ``R_Y`` comes from Householder QR (LAPACK ``dtpqrt``: a triangle on top of new rows),
backward stable like one QR of ``Y`` -- no normal equations, whose squared condition number
(``cond_max² = 1e16``) would lose every digit.

Bookkeeping (:class:`RowFactors`): the rows are kept as *segments*, one per anchoring group
(window) -- or a restart's kept rows --, each with the triangle of its rows in anchored form (a
running sum from the segment's first row, as :func:`~gpi_ros.core.windowing.cumulative_by_group`
gives for rows read from there). New rows wait in a block of ``block`` rows and are folded
together (one ``dtpqrt`` call costs about the same for 1 row as for 8 at c = 157). The factor of
the ``k`` newest rows exists when they start at a segment's first row: it is the segments'
triangles merged (a triangle on a triangle, ``dtpqrt`` with a triangular block). The rows a
decision will read can be prepared before it (:meth:`RowFactors.prepare`): the finished segments
merged once, and the open segment's rows folded on that triangle as they come (each block of rows is
folded into the open segment's own triangle and into each prepared one), so the decision pays no
merge. Nor does it fold the rows still pending (fewer than a block): a factor read from the open
segment is its triangle with those rows stacked on top of it (``R`` of ``c + p`` rows, ``R'R = Y'Y``
all the same), which the solve's QR reduces at the cost of ``p`` more rows (one ``dtpqrt`` fold
costs 0.12-0.18 ms at c = 157, a few rows more in each solve about 10 µs: on top, not below, because
``R G(E)`` keeps most of ``R``'s triangle and LAPACK's Householder steps skip the zeros at the end
of their vectors, which rows below would fill); they are folded when the block fills or the segment
closes, and one row before a prepared window end (:meth:`RowFactors.prepare_window_end`): its
decision then stacks one row, not up to ``block - 1`` (each stacked row lengthens the Householder
vectors of the triangle's columns; the off-policy learner's first ``L`` columns are ``R``'s own, a
QR of 17 µs on the triangle alone, 69 µs with 5 rows stacked at n = 12). A row set that starts
inside a segment (after a window cut short by a data break, or a restart's kept rows, the newest
``k`` rows rarely start at a window) takes that segment's tail from the raw rows kept for the
purpose, anchored from its first row, in one fold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from .errors import ConfigError

#: Most memory (bytes) one of a learner's row stores may take; a larger ``n`` x ``memory`` is
#: refused before anything is allocated (the 6-mass chain's defaults, L = 78: tens of MB).
ROW_STORAGE_MAX_BYTES = 1 << 30


def check_row_storage(rows: int, values_per_row: int) -> None:
    """Raise :class:`ConfigError` (field ``n``) when ``rows`` rows of ``values_per_row`` floats exceed
    :data:`ROW_STORAGE_MAX_BYTES` (a huge ``n`` or ``memory`` from a parameter set must not crash the node)."""
    needed = 8 * int(rows) * int(values_per_row)
    if needed > ROW_STORAGE_MAX_BYTES:
        raise ConfigError("n", f"the learner would keep {rows} rows of {values_per_row} values (n x max(memory, 4) "
                          f"sub-intervals): {needed / 2**30:.3g} GiB, more than the {ROW_STORAGE_MAX_BYTES / 2**30:g} GiB "
                          "a learner may take; lower n or memory")

#: LAPACK block size of the dtpqrt calls (the fastest of 1, 8, 32 and c at c = 157 on the dev machine)
_NB = 8


def vech_units(n: int) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
    """The upper-triangle indices ``(i, j)`` of an ``n x n`` symmetric matrix (``vech I = I[i, j]``)
    and the unit matrices ``U_k`` (``n(n+1)/2 x n x n``) with ``I = Σ_k (vech I)_k U_k``."""
    i, j = np.triu_indices(n)
    U = np.zeros((i.size, n, n))
    U[np.arange(i.size), i, j] = U[np.arange(i.size), j, i] = 1.0
    return (i, j), U


def unit_products(vech: tuple[np.ndarray, np.ndarray], M: np.ndarray) -> np.ndarray:
    """``U_k M`` for every unit matrix of :func:`vech_units` (``n(n+1)/2 x n x k`` for ``M`` of ``n x k``)
    without the units: rows ``i_k`` and ``j_k`` of ``U_k M`` are rows ``j_k`` and ``i_k`` of ``M``, the
    others zero (the same numbers as the products, which add only zeros)."""
    i, j = vech
    k = np.arange(i.size)
    products = np.zeros((i.size,) + M.shape)
    products[k, j] = M[i]
    products[k, i] = M[j]
    return products


@dataclass
class RowFactor:
    """``R`` with ``R'R = Y'Y`` of a row set, with ``1'Y`` (the sums of its rows) and its row count.

    ``R`` is upper triangular (``c x c``), or, read from the open segment, that triangle with the
    rows not folded yet stacked on top of it (``(p + c) x c``, ``p`` below the block size).
    """

    R: np.ndarray
    column_sums: np.ndarray
    rows: int

    def triangle(self) -> np.ndarray:
        """``R`` as its ``c x c`` upper triangle (the stacked pending rows folded into a copy;
        ``R`` itself when there are none): the same ``R'R``."""
        columns = self.R.shape[1]
        pending = self.R.shape[0] - columns
        if pending <= 0:
            return self.R
        return _fold(np.array(self.R[pending:], order="F"), np.array(self.R[:pending]))


def _fold(R: np.ndarray, rows: np.ndarray, triangular: bool = False) -> np.ndarray:
    """The triangle of ``[R; rows]`` (``rows`` upper triangular ``c x c`` with ``triangular``)."""
    a, _, _, info = lapack.dtpqrt(rows.shape[0] if triangular else 0, min(_NB, R.shape[0]), R, rows,
                                  overwrite_a=1)
    if info != 0:  # an illegal argument: a programming error, not data
        raise ValueError(f"dtpqrt: illegal argument {-info}")
    return a


def merge(upper: RowFactor, lower: RowFactor) -> RowFactor:
    """The factor of two row sets together (the triangles stacked and reduced; both triangular)."""
    R = _fold(np.array(upper.R, order="F"), lower.R, triangular=True)
    return RowFactor(R, upper.column_sums + lower.column_sums, upper.rows + lower.rows)


class _Segment:
    """Rows of one anchoring group from ``first``: folded triangle plus the rows still pending."""

    def __init__(self, columns: int, first: int, group: int, block: int) -> None:
        self.first, self.group, self.block = first, group, block
        self.R = np.zeros((columns, columns), order="F")
        self.column_sums = np.zeros(columns)
        self.rows = 0
        self._running = np.zeros(columns)
        self._pending = np.zeros((block, columns))
        self._waiting = 0
        #: start -> triangle of the rows [start, self.end) (older rows merged, this segment's folded as they come)
        self.followers: dict[int, tuple[RowFactor, np.ndarray]] = {}

    @property
    def end(self) -> int:
        return self.first + self.rows

    def add(self, row: np.ndarray, anchored: bool) -> None:
        if anchored:
            self._running += row
            row = self._running
        self._pending[self._waiting] = row
        self._waiting += 1
        self.column_sums += row
        self.rows += 1
        if self._waiting == self.block:
            self.flush()

    def close(self) -> None:
        """The segment's window ended: no decision reads its followers any more; fold what is pending."""
        self.followers.clear()
        self.flush()

    def flush_unless_full_with_one_more(self) -> None:
        """Fold the pending rows now unless one more row fills the block (it then folds them itself)."""
        if self._waiting + 1 < self.block:
            self.flush()

    def flush(self) -> None:
        if self._waiting:
            rows = self._pending[: self._waiting]
            self.R = _fold(self.R, rows)
            for start, (older, R) in self.followers.items():
                self.followers[start] = (older, _fold(R, rows))
            self._waiting = 0

    def follow(self, start: int, older: RowFactor, rows_so_far: np.ndarray) -> None:
        """Keep the triangle of the rows from ``start`` up to date: ``older`` (the rows before this
        segment) with ``rows_so_far`` (this segment's folded rows, as they were added) on it."""
        R = np.array(older.R, order="F")
        if rows_so_far.shape[0]:
            R = _fold(R, rows_so_far)
        self.followers[start] = (older, R)

    def followed(self, start: int) -> RowFactor | None:
        """The factor of the rows ``[start, end)`` if it is followed (:meth:`follow`), the rows still
        pending stacked on top of its triangle."""
        if start not in self.followers:
            return None
        older, R = self.followers[start]
        return RowFactor(self._with_pending(R), older.column_sums + self.column_sums, older.rows + self.rows)

    def factor(self) -> RowFactor:
        """The triangle of the segment's rows (the pending ones folded: a merge needs a triangle)."""
        self.flush()
        return RowFactor(self.R, self.column_sums.copy(), self.rows)

    def stacked(self) -> RowFactor:
        """The factor of the segment's rows, the rows still pending stacked on top of its triangle."""
        return RowFactor(self._with_pending(self.R), self.column_sums.copy(), self.rows)

    def _with_pending(self, R: np.ndarray) -> np.ndarray:
        # (on top: the solve's Householder vectors then stay p + 1 long in the columns where R G keeps
        # R's triangle -- LAPACK's dlarf skips a vector's trailing zeros --, not 2L + 1 - j)
        if not self._waiting:
            return R
        stacked = np.empty((self._waiting + R.shape[0], R.shape[1]), order="F")  # (R is: a plain copy)
        stacked[: self._waiting] = self._pending[: self._waiting]
        stacked[self._waiting :] = R
        return stacked


class RowFactors:
    """The R factors of the row sets a decision may read (module docstring).

    Parameters
    ----------
    columns
        ``c``, the length of a row.
    span
        The most rows any decision reads: older segments are dropped.
    anchored
        Rows in anchored form (running sums per segment) rather than as they are.
    block
        Rows folded together.
    """

    def __init__(self, columns: int, span: int, anchored: bool, block: int = 8) -> None:
        self.columns, self.span, self.anchored, self.block = int(columns), int(span), bool(anchored), int(block)
        self.total = 0                           # rows committed so far (the next row's absolute index)
        self._segments: list[_Segment] = []
        self._merged: dict[tuple[int, int], RowFactor] = {}  # rows [start, open segment's first) merged
        self._flush_at = -1  # the row count at which the pending rows are folded ahead of a decision
        check_row_storage(self.span + 1, self.columns)
        self._raw = np.zeros((self.span + 1, self.columns))  # the newest raw rows (ring, absolute index % size)

    def append(self, row: np.ndarray, group: int) -> None:
        """Commit one raw row of anchoring group ``group`` (a new group starts a segment)."""
        if not self._segments or self._segments[-1].group != group:
            if self._segments:
                self._segments[-1].close()
            self._segments.append(_Segment(self.columns, self.total, group, self.block))
            oldest = self.total + 1 - self.span
            while self._segments and self._segments[0].end <= oldest:
                self._segments.pop(0)  # (no decision reads that far back any more)
            self._merged = {k: v for k, v in self._merged.items() if k[0] >= oldest}
        self._segments[-1].add(row, self.anchored)
        self._raw[self.total % self._raw.shape[0]] = row
        self.total += 1
        if self.total == self._flush_at:  # one row before a decision: fold the rest of the block now,
            self._segments[-1].flush_unless_full_with_one_more()  # unless the decision's row completes it

    def restart(self, kept_rows: np.ndarray, kept_groups: np.ndarray) -> None:
        """The learner forgot every row but ``kept_rows`` (oldest first): they start the segments."""
        self._segments.clear()
        self._merged.clear()
        self.total -= kept_rows.shape[0]
        for row, group in zip(kept_rows, kept_groups):
            self.append(row, int(group))

    def of_newest(self, rows: int) -> RowFactor | None:
        """The factor of the ``rows`` newest committed rows, or None if they are not all kept here
        (older than the span, or from before a restart)."""
        start = self.total - rows
        if rows <= 0 or not self._segments or start < max(self._segments[0].first, self.total - self.span):
            return None
        open_segment = self._segments[-1]
        if start >= open_segment.first:
            return open_segment.stacked() if start == open_segment.first else self._tail(start, self.total)
        followed = open_segment.followed(start)
        return followed if followed is not None else merge(self._before_open(start), open_segment.factor())

    def worth_it(self, rows: int) -> RowFactor | None:
        """The factor of the ``rows`` newest rows when it is kept here and smaller than the rows
        themselves (``rows >= columns``; fewer rows are cheaper solved as they are), else None."""
        return self.of_newest(rows) if rows >= self.columns else None

    def prepare(self, start: int) -> None:
        """Merge now the rows from ``start`` (absolute index) to the open segment and fold the open
        segment's rows on that triangle as they come, so that a later :meth:`of_newest` from there
        pays no merge (only the fold of the rows still pending)."""
        segments = self._segments
        if segments and max(segments[0].first, self.total - self.span) <= start < segments[-1].first:
            open_segment = segments[-1]
            if start not in open_segment.followers:
                open_segment.flush()
                folded = self._raw[np.arange(open_segment.first, open_segment.end) % self._raw.shape[0]]
                if self.anchored:
                    folded = folded.cumsum(axis=0)
                open_segment.follow(start, self._before_open(start), folded)

    def prepare_window_end(self, reads: set[int], window_rows: int, available: int, eager: bool = False) -> None:
        """At the first row of a window of ``window_rows`` rows: prepare the merges a decision at its end
        reading the newest ``rows`` (each of ``reads``) will need; ``available``: rows committed now (the
        rows since the learner's (re)start). The rows still pending one row before the window's end are
        folded then, so that the decision reads its triangles with one row stacked on them (module
        docstring). ``eager``: the learner also fits at each of the window's sub-interval ends on every
        row since its (re)start (its early fits, while there are no more of them than the largest read):
        their first row is prepared too, so that those fits merge nothing either. GPI passes it (its early
        fit on the 6-mass chain, 9 sweeps on 923 rows: bench/core.py item 5 times it with and without that
        prepared start, docs/suite.md). The off-policy learner does not: in a one-off measurement reading a
        prepared triangle with the pending rows stacked on it did not beat merging at the read (its first
        ``L`` columns are the triangle's own and each stacked row lengthens their Householder vectors)."""
        end = self.total - 1 + window_rows
        for rows in reads:
            self.prepare(max(end - rows, self.total - available))
        if eager and available < max(reads):
            self.prepare(self.total - available)
        self._flush_at = end - 1

    def _before_open(self, start: int) -> RowFactor:
        """Rows ``[start, open segment's first)`` merged (cached: they do not change any more)."""
        key = (start, self._segments[-1].first)
        cached = self._merged.get(key)
        if cached is None:
            i = next(i for i, s in enumerate(self._segments) if s.first <= start < s.end)
            first = self._segments[i]
            cached = first.factor() if start == first.first else self._tail(start, first.end)
            for segment in self._segments[i + 1 : -1]:
                cached = merge(cached, segment.factor())
            self._merged[key] = cached
        return cached

    def _tail(self, start: int, end: int) -> RowFactor:
        """The factor of raw rows ``[start, end)`` of one segment, anchored from ``start``: one fold."""
        size = self._raw.shape[0]
        rows = self._raw[np.arange(start, end) % size]
        if self.anchored:
            rows = rows.cumsum(axis=0)
        R = _fold(np.zeros((self.columns, self.columns), order="F"), rows)
        return RowFactor(R, rows.sum(axis=0), end - start)
