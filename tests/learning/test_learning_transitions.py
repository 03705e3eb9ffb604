"""Transition counts (credit convention) and simultaneous intervals (coverage over repeated draws)."""

from __future__ import annotations

import numpy as np
import pytest

from pctl_varpomdp.model.intervals import (
    BOUNDS, clopper_pearson, count_transitions, estimate_transitions, hoeffding_eps)


def test_counts_hand_computed():
    # rows:        0   1  2  3  4  5
    z = np.array([-1, 0, 0, 1, 1, 0])
    a = np.array([1, 0, 1, 1, 0, 0])
    counts = count_transitions([z], [a], num_modes=2, num_actions=2)
    # pairs (t -> t+1) credited to a[t]: (0->0, a0), (0->1, a1), (1->1, a1), (1->0, a0); row 0 skipped (-1)
    expected = np.zeros((2, 2, 2), int)
    expected[0, 0, 0] = 1
    expected[1, 0, 1] = 1
    expected[1, 1, 1] = 1
    expected[0, 1, 0] = 1
    np.testing.assert_array_equal(counts, expected)
    # a second series adds up; None actions = one action
    both = count_transitions([z, np.array([1, 1, 1])], None, num_modes=2, num_actions=1)
    np.testing.assert_array_equal(both[0], [[1, 1], [1, 3]])


def test_hoeffding_formula_and_union_bound():
    counts = np.zeros((1, 2, 2), int)
    counts[0] = [[30, 10], [5, 5]]
    est = estimate_transitions(counts, delta=0.1, bound="hoeffding")
    assert est.num_entries == 4
    eps0 = np.sqrt(np.log(2 / (0.1 / 4)) / (2 * 40))
    np.testing.assert_allclose(est.point[0, 0], [0.75, 0.25])
    np.testing.assert_allclose(est.lower[0, 0], [0.75 - eps0, 0.25 - eps0])
    eps1 = np.sqrt(np.log(2 / (0.1 / 4)) / (2 * 10))
    np.testing.assert_allclose(est.upper[0, 1], [0.5 + eps1] * 2)
    tight = estimate_transitions(counts, delta=0.001, bound="hoeffding")
    np.testing.assert_array_equal(tight.lower[0, 1], 0.0)  # eps(10) > 0.5: clipped at 0
    np.testing.assert_allclose(hoeffding_eps(40, 0.1 / 4), eps0)
    anytime = estimate_transitions(counts, delta=0.1, bound="hoeffding-anytime")
    eps_any = np.sqrt(np.log(2 * 50 / (0.1 / 4)) / (2 * 40))
    np.testing.assert_allclose(anytime.lower[0, 0, 0], 0.75 - eps_any)


def test_clopper_pearson_known_values():
    lo, hi = clopper_pearson(np.array([0, 3, 10]), np.array([10, 10, 10]), 0.05)
    # standard table values of the exact 95% binomial interval
    np.testing.assert_allclose(lo, [0.0, 0.0667, 0.6915], atol=1e-4)
    np.testing.assert_allclose(hi, [0.3085, 0.6525, 1.0], atol=1e-4)


@pytest.mark.parametrize("bound", BOUNDS)
def test_rows_contain_a_distribution_and_the_point(bound):
    rng = np.random.default_rng(3)
    counts = rng.integers(0, 20, size=(3, 4, 4))
    counts[1, 2] = 0  # an unobserved row
    est = estimate_transitions(counts, delta=0.05, bound=bound)
    assert np.all(est.lower <= est.point + 1e-12) and np.all(est.point <= est.upper + 1e-12)
    assert np.all(est.lower.sum(axis=2) <= 1 + 1e-12) and np.all(est.upper.sum(axis=2) >= 1 - 1e-12)
    np.testing.assert_allclose(est.point.sum(axis=2), 1.0)
    assert (1, 2) in est.unobserved
    np.testing.assert_array_equal(est.lower[1, 2], 0.0)
    np.testing.assert_array_equal(est.upper[1, 2], 1.0)
    pooled = counts[:, 2].sum(axis=0) / counts[:, 2].sum()
    np.testing.assert_allclose(est.point[1, 2], pooled)


def test_unobserved_mode_gets_self_loop():
    counts = np.zeros((1, 2, 2), int)
    counts[0, 0] = [4, 0]
    est = estimate_transitions(counts, delta=0.05)
    np.testing.assert_allclose(est.point[0, 1], [0.0, 1.0])


def _simulate_chain(p, n_steps, rng):
    """(A, K, K) chain driven by uniformly random actions: returns modes and actions."""
    num_actions, k, _ = p.shape
    actions = rng.integers(0, num_actions, size=n_steps)
    u = rng.random(n_steps)
    z = np.empty(n_steps, int)
    z[0] = 0
    cdf = np.cumsum(p, axis=2)
    for t in range(n_steps - 1):
        z[t + 1] = min(int(np.searchsorted(cdf[actions[t], z[t]], u[t], side="right")), k - 1)
    return z, actions


@pytest.mark.parametrize("bound", BOUNDS)
def test_simultaneous_coverage_over_repeated_draws(bound):
    """Fraction of data sets in which every true entry lies in its interval is >= 1 - delta."""
    p = np.array([[[0.8, 0.15, 0.05], [0.3, 0.6, 0.1], [0.1, 0.1, 0.8]],
                  [[0.5, 0.5, 0.0], [0.05, 0.9, 0.05], [0.4, 0.0, 0.6]]])
    delta, runs = 0.2, 200
    rng = np.random.default_rng(12345)
    covered = 0
    widths = []
    for _ in range(runs):
        z, a = _simulate_chain(p, 300, rng)
        est = estimate_transitions(count_transitions([z], [a], 3, 2), delta=delta, bound=bound)
        observed = np.array([[(i, s) not in est.unobserved for s in range(3)] for i in range(2)])
        inside = (est.lower - 1e-12 <= p) & (p <= est.upper + 1e-12)
        covered += bool(inside.all())
        widths.append((est.upper - est.lower)[observed].mean())
    assert covered / runs >= 1 - delta
    assert np.mean(widths) < 0.8  # the intervals carry information


def test_intervals_shrink_with_data():
    p = np.array([[[0.9, 0.1], [0.2, 0.8]]])
    rng = np.random.default_rng(0)
    w = []
    for n in (200, 20000):
        z, a = _simulate_chain(p, n, rng)
        est = estimate_transitions(count_transitions([z], [a], 2, 1), delta=0.01)
        w.append(float((est.upper - est.lower).max()))
    assert w[1] < w[0] / 5


def test_union_bound_covers_every_entry_and_fixed_sample_size():
    counts = np.zeros((2, 2, 2), int)
    counts[0] = [[30, 10], [5, 5]]   # action 1 never used: its rows still share delta
    est = estimate_transitions(counts, delta=0.1, bound="hoeffding-anytime", max_samples=80)
    assert est.num_entries == 8 and est.num_samples == 80
    eps = np.sqrt(np.log(2 * 80 / (0.1 / 8)) / (2 * 40))
    np.testing.assert_allclose(est.lower[0, 0, 0], 0.75 - eps)
    with pytest.raises(Exception, match="max_samples"):
        estimate_transitions(counts, delta=0.1, max_samples=10)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(counts=st.integers(1, 3).flatmap(lambda a: st.integers(1, 4).flatmap(
           lambda k: arrays(np.int64, (a, k, k), elements=st.integers(0, 400)))),
       delta=st.floats(1e-4, 0.5), bound=st.sampled_from(BOUNDS))
def test_interval_invariants(counts, delta, bound):
    est = estimate_transitions(counts, delta=delta, bound=bound)
    assert np.all((0 <= est.lower) & (est.lower <= est.point + 1e-12) & (est.point <= est.upper + 1e-12)
                  & (est.upper <= 1))
    np.testing.assert_allclose(est.point.sum(axis=2), 1.0)
    assert np.all(est.lower.sum(axis=2) <= 1 + 1e-9) and np.all(est.upper.sum(axis=2) >= 1 - 1e-9)
    # more confidence never gives narrower intervals
    wider = estimate_transitions(counts, delta=delta / 10, bound=bound)
    assert np.all(wider.lower <= est.lower + 1e-12) and np.all(wider.upper >= est.upper - 1e-12)
