"""Time-uniform (anytime-valid) transition intervals: the beta-binomial mixture confidence sequence.

The guarantee needed by a learned model is coverage at the *random* number of visits of each
(mode, action); these tests draw data the way the real process does (the i-th visit's successor
iid, the number of visits decided by the draws) and count failures over many data sets at once.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import betaln, xlog1py, xlogy

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.model.intervals import (
    DEFAULT_BOUND, beta_binomial_interval, clopper_pearson, estimate_transitions, simultaneous_intervals)


def _roots(k: int, n: int, alpha: float, a: float = 0.5, b: float = 0.5) -> tuple[float, float]:
    """Scalar oracle: the two roots of log M_n(p) = log(1/alpha) by brentq."""
    f = lambda p: (betaln(a + k, b + n - k) - betaln(a, b) - xlogy(k, p) - xlog1py(n - k, -p)  # noqa: E731
                   - np.log(1 / alpha))
    c = k / n
    lo = 0.0 if k == 0 else brentq(f, 1e-300, c, xtol=1e-15)
    hi = 1.0 if k == n else brentq(f, c, 1 - 1e-16, xtol=1e-15)
    return lo, hi


def test_bisection_matches_scalar_roots():
    cases = [(0, 10), (1, 497), (3, 650), (57, 59), (10, 10), (20, 40), (582, 593)]
    k, n = np.array(cases).T
    lo, hi = beta_binomial_interval(k, n, 1e-3)
    for i, (ki, ni) in enumerate(cases):
        rlo, rhi = _roots(ki, ni, 1e-3)
        assert lo[i] <= rlo + 1e-12 and rlo - lo[i] < 1e-9     # outer end of the bracket, tight
        assert hi[i] >= rhi - 1e-12 and hi[i] - rhi < 1e-9
    assert lo[0] == 0.0 and hi[4] == 1.0
    assert np.all((lo <= k / n) & (k / n <= hi))


def test_interval_is_the_sublevel_set_and_shrinks_like_sqrt_log_n_over_n():
    k = np.array([5, 50, 500, 5000])
    n = 10 * k
    lo, hi = beta_binomial_interval(k, n, 0.01)
    width = hi - lo
    assert np.all(np.diff(width) < 0)
    # width * sqrt(n / log n) stays within a constant band (no log N_max factor)
    scaled = width * np.sqrt(n / np.log(n))
    assert scaled.max() / scaled.min() < 1.6
    with pytest.raises(DataError, match="counts must lie"):
        beta_binomial_interval(np.array([3]), np.array([2]), 0.1)


def test_time_uniform_coverage_where_fixed_n_intervals_fail():
    """Watch each Bernoulli sequence at every n = 1..N: the mixture interval misses p at *some* n in
    at most alpha of the sequences (Ville); the fixed-n Clopper-Pearson interval at the same level
    misses far more often, which is why it is not valid at a data-dependent n."""
    rng = np.random.default_rng(20261218)
    p, alpha, sequences, length = 0.1, 0.1, 500, 300
    ones = np.cumsum(rng.random((sequences, length)) < p, axis=1)
    n = np.arange(1, length + 1)
    lo, hi = beta_binomial_interval(ones, n, alpha)
    missed = ((lo > p) | (hi < p)).any(axis=1).mean()
    cp_lo, cp_hi = clopper_pearson(ones, n, alpha)
    cp_missed = ((cp_lo > p) | (cp_hi < p)).any(axis=1).mean()
    assert missed <= alpha
    assert cp_missed > 2 * alpha


def _simulate_chains(p: np.ndarray, steps: int, data_sets: int, rng: np.random.Generator):
    """``data_sets`` independent runs of the (A, K, K) chain under uniformly random actions, all at
    once (the loop is over time only); returns (data_sets, A, K, K) transition counts."""
    num_actions, k, _ = p.shape
    cdf = np.cumsum(p, axis=2)
    z = np.zeros(data_sets, dtype=int)
    counts = np.zeros((data_sets, num_actions, k, k), dtype=np.int64)
    idx = np.arange(data_sets)
    for _ in range(steps - 1):
        a = rng.integers(0, num_actions, size=data_sets)
        u = rng.random(data_sets)
        nxt = np.minimum((cdf[a, z] <= u[:, None]).sum(axis=1), k - 1)
        np.add.at(counts, (idx, a, z, nxt), 1)
        z = nxt
    return counts


@pytest.mark.parametrize("bound", [DEFAULT_BOUND, "binomial"])
def test_all_entries_covered_simultaneously_in_500_data_sets(bound):
    """500 data sets from a known chain with sticky, rare and zero entries: all 18 true entries lie in
    their intervals at once in at least 1 - delta of them (the visit counts are random)."""
    p = np.array([[[0.90, 0.08, 0.02], [0.3, 0.6, 0.1], [0.05, 0.0, 0.95]],
                  [[0.5, 0.5, 0.0], [0.02, 0.95, 0.03], [0.4, 0.0, 0.6]]])
    delta, data_sets, steps = 0.1, 500, 400
    counts = _simulate_chains(p, steps, data_sets, np.random.default_rng(7))
    assert np.ptp(counts.sum(axis=3), axis=0).min() > 0       # visit counts really vary between data sets
    lower, upper = simultaneous_intervals(counts, delta, bound=bound, num_samples=steps - 1)
    rows = counts.sum(axis=3, keepdims=True) > 0
    lower, upper = np.where(rows, lower, 0.0), np.where(rows, upper, 1.0)
    covered = ((lower <= p + 1e-12) & (p <= upper + 1e-12)).all(axis=(1, 2, 3))
    assert covered.mean() >= 1 - delta
    # the batched function is what estimate_transitions uses on one data set
    one = estimate_transitions(counts[0], delta, bound=bound, max_samples=steps - 1)
    np.testing.assert_allclose(one.lower, lower[0])
    np.testing.assert_allclose(one.upper, upper[0])


def test_default_is_tighter_than_the_union_over_visit_counts():
    """On the driving demo's counts (6 demonstrations, 3 actions, 4 modes) the mixture is narrower
    than Clopper-Pearson with the union over n = 1..2394 on every observed entry but the extremes."""
    counts = np.array([[[582, 8, 2, 1], [7, 79, 1, 0], [2, 0, 57, 0], [3, 0, 0, 26]],
                       [[479, 10, 1, 7], [8, 49, 0, 0], [1, 0, 32, 0], [3, 0, 2, 73]],
                       [[547, 14, 2, 10], [14, 216, 0, 0], [4, 0, 29, 0], [8, 0, 0, 111]]])
    new = estimate_transitions(counts, 0.01, max_samples=2394)
    old = estimate_transitions(counts, 0.01, bound="binomial", max_samples=2394)
    assert new.bound == "beta-binomial"
    w_new, w_old = new.upper - new.lower, old.upper - old.lower
    assert w_new.mean() < 0.8 * w_old.mean()
    assert np.all(w_new <= w_old + 1e-12)


def test_every_front_end_offers_the_same_formulas():
    from typing import get_args

    from pctl_varpomdp.cli.learn import INTERVAL_BOUNDS
    from pctl_varpomdp.learning.pipeline import IntervalBound
    from pctl_varpomdp.model.intervals import BOUNDS

    assert INTERVAL_BOUNDS == BOUNDS == get_args(IntervalBound) and BOUNDS[0] == DEFAULT_BOUND
