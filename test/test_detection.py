"""The change detector's rules (gpi_ros.core.detection.ChangeDetector), against hand-computed thresholds.

Rule 1 (``delta2``): ``|ε_l| / Ψ̂_l > δ2`` on ``consecutive`` sub-intervals in a row. The rise rule
(``rise = κ``): also above ``min(δ2, max(rise_floor, κ · median of the last `history` ratios``
under the current estimate``))``, once ``history`` ratios exist.
"""

from __future__ import annotations

import numpy as np
import pytest

from gpi_ros.core.detection import ChangeDetector


def _feed(detector: ChangeDetector, ratios) -> list[bool]:
    return [detector.update(r, 1.0) for r in ratios]  # Ψ̂ = 1: the ratio is |ε|


def test_delta2_alone_is_the_paper_rule():
    d = ChangeDetector(delta2=0.05, consecutive=2)
    assert _feed(d, [1e-7] * 20 + [0.04, 0.049, 0.06, 0.04, 0.06, 0.07]) == [False] * 24 + [False, True]
    assert d.threshold() == 0.05
    assert "> delta2 = 0.05 on 2 sub-intervals" in d.reason()


def test_the_rise_rule_uses_the_median_level_and_its_floor():
    d = ChangeDetector(delta2=0.05, consecutive=2, rise=100.0, rise_floor=1e-3, history=8)
    _feed(d, [1e-7] * 7)
    assert d.threshold() == 0.05  # fewer than `history` ratios: delta2 alone
    _feed(d, [1e-7])
    assert d.threshold() == 1e-3  # 100 x 1e-7 is below the floor
    assert _feed(d, [2e-3, 3e-3]) == [False, True]
    assert "> rise_floor = 0.001" in d.reason()
    d = ChangeDetector(delta2=0.05, consecutive=2, rise=100.0, history=8)
    _feed(d, [1e-4, 2e-4, 3e-4, 4e-4, 5e-4, 6e-4, 7e-4, 1.0e-2])  # one outlier: the median is 4.5e-4
    assert d.threshold() == pytest.approx(0.045)
    assert _feed(d, [0.046, 0.03]) == [False, False]  # not two in a row
    d = ChangeDetector(delta2=0.05, consecutive=2, rise=100.0, history=8)
    _feed(d, [0.01] * 8)
    assert d.threshold() == 0.05  # never above delta2: never later than the paper's rule


def test_above_threshold_ratios_do_not_raise_the_level_and_new_estimate_clears_it():
    d = ChangeDetector(delta2=0.05, consecutive=3, rise=100.0, history=8)
    _feed(d, [1e-6] * 8)
    assert _feed(d, [0.01, 0.02]) == [False, False]  # above, counted, not part of the level
    assert d.threshold() == 1e-3
    d.reset()  # a window dropped at a state reset: same estimate, same level
    assert d.above == 0 and d.threshold() == 1e-3
    d.new_estimate()  # an update: the residual's level is that of the new estimate, unknown yet
    assert d.threshold() == 0.05


def test_gaussian_noise_alone_does_not_trigger_the_rise_rule():
    # a noisy sensor's residual: ε_l ~ N(0, s_l²), s_l / Ψ̂_l ∝ σ / |x| wandering over 1e-5 ... 1e-2
    # (a random walk of log10 with steps of 0.05 per sub-interval), 50 000 sub-intervals of one estimate
    rng = np.random.default_rng(3)
    psi = rng.uniform(1e-3, 1e-2, 50_000)
    walk = np.cumsum(rng.normal(0.0, 0.05, psi.size))
    s = psi * 10.0 ** (-5.0 + np.abs((walk % 6.0) - 3.0))  # log10 reflected into [-5, -2]
    eps = rng.normal(0.0, s)
    for rise in (0.0, 100.0):
        d = ChangeDetector(delta2=0.05, consecutive=2, noise_sigmas=3.0, rise=rise)
        lowered = 0  # sub-intervals compared with a threshold below delta2 (the rise rule in force)
        for e, p, n in zip(eps, psi, s):
            assert not d.update(float(e), float(p), float(n)), rise
            lowered += d.last_threshold < d.delta2
    assert lowered > psi.size // 2
    # the same series with a change: from sub-interval 25 000 on, ε_l grows to 4 % of Ψ̂_l (< δ2)
    eps[25_000:] += 0.04 * psi[25_000:]
    d = ChangeDetector(delta2=0.05, consecutive=2, noise_sigmas=3.0, rise=100.0)
    hits = [i for i, (e, p, n) in enumerate(zip(eps, psi, s)) if d.update(float(e), float(p), float(n))]
    assert hits and 25_001 <= hits[0] <= 25_010  # (delta2 = 0.05 alone: never)
