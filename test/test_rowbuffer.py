"""RowBuffer (gpi_ros.core.windowing): the last ``capacity`` rows, always contiguous."""

import numpy as np

from gpi_ros.core.windowing import RowBuffer


def test_keeps_the_last_rows_in_order_as_one_slice():
    buf = RowBuffer(5, v=(2,), q=())
    for i in range(23):  # wraps the 10-row storage several times
        buf.open(new_window=i % 3 == 0, v=np.array([i, -i]))
        buf.q[buf.ptr] += 0.5 * i
        buf.close()
        idx = buf.indices()
        assert isinstance(idx, slice)
        kept = list(range(max(0, i - 4), i + 1))  # the newest 5 rows once the buffer is full
        np.testing.assert_array_equal(buf.v[idx][:, 0], kept)
        np.testing.assert_array_equal(buf.q[idx], 0.5 * np.array(kept))
        assert buf.v[buf.last][0] == i
        # window numbers follow the rows: row j belongs to window j // 3 + 1
        np.testing.assert_array_equal(buf.window[idx], [j // 3 + 1 for j in kept])
    np.testing.assert_array_equal(buf.v[buf.indices(2)][:, 0], [21, 22])


def test_clear_forgets_every_row():
    buf = RowBuffer(3, v=())
    for i in range(4):
        buf.open(new_window=True, v=float(i))
        buf.close()
    buf.clear()
    assert buf.count == 0 and buf.v[buf.indices()].size == 0
    buf.open(new_window=True, v=7.0)
    buf.close()
    np.testing.assert_array_equal(buf.v[buf.indices()], [7.0])
