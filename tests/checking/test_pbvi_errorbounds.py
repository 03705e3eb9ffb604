"""eps_B (sound grid bound vs sampled estimate vs brute force), eps_obs, Clopper-Pearson limits."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.stats import beta

from pctl_varpomdp.checking import errorbounds as eb
from pctl_varpomdp.checking.evaluation import clopper_pearson_lower, clopper_pearson_upper


def test_grid_enumerates_compositions():
    for s, m in [(2, 5), (3, 4), (4, 3), (5, 1)]:
        g = eb.simplex_grid(s, m)
        assert g.shape == (math.comb(m + s - 1, s - 1), s) == (eb.grid_size(s, m), s)
        np.testing.assert_allclose(g.sum(axis=1), 1.0)
        assert len({tuple(np.round(row * m).astype(int)) for row in g}) == g.shape[0]


@pytest.mark.parametrize("s,m", [(2, 1), (2, 3), (3, 1), (3, 2), (4, 2)])
def test_rounding_radius_bounds_every_simplex_point(s, m):
    rng = np.random.default_rng(s * 10 + m)
    grid = eb.simplex_grid(s, m)
    probes = np.vstack([rng.dirichlet(np.ones(s) * 0.3, 20000), rng.dirichlet(np.ones(s), 20000)])
    worst = eb.min_l1_distances(probes, grid).max()
    assert worst <= eb.rounding_radius(s, m) + 1e-12
    # tight for S = 2, 3 at m = 1: the barycentre of the simplex
    if m == 1 and s in (2, 3):
        centre = np.full((1, s), 1.0 / s)
        assert eb.min_l1_distances(centre, grid)[0] == pytest.approx(eb.rounding_radius(s, 1))


def brute_force_eps_b(beliefs, m=120):
    grid = eb.simplex_grid(beliefs.shape[1], m)
    return eb.min_l1_distances(grid, beliefs).max()


@settings(max_examples=10, deadline=None)
@given(st.integers(1, 12), st.integers(0, 10_000))
def test_eps_b_upper_is_above_sampled_and_brute_force(points, seed):
    rng = np.random.default_rng(seed)
    b = rng.dirichlet(np.ones(3), size=points)
    upper, how = eb.eps_b_upper(b, max_grid_points=50_000)
    sampled = eb.eps_b_sampled(b, rng, samples=2000)
    fine = brute_force_eps_b(b)
    assert sampled <= upper + 1e-12
    assert fine <= upper + 1e-12
    assert upper <= 2.0
    assert "grid" in how or "trivial" in how


def test_eps_b_of_dense_grid_is_small_and_of_large_state_space_trivial():
    b = eb.simplex_grid(3, 20)
    upper, _ = eb.eps_b_upper(b)
    assert upper <= 0.15
    big = np.random.default_rng(0).dirichlet(np.ones(40), size=200)
    upper, how = eb.eps_b_upper(big)
    assert upper == 2.0 and "trivial" in how
    assert eb.eps_b_sampled(big, np.random.default_rng(1)) < 2.0


def test_eps_obs_formula():
    assert eb.eps_obs(5, 1000, 0.01) == pytest.approx(math.sqrt(2 * (5 * math.log(2) + math.log(100)) / 1000))
    assert eb.eps_obs(5, 4000, 0.01) < eb.eps_obs(5, 1000, 0.01) < eb.eps_obs(10, 1000, 0.01)


@pytest.mark.parametrize("x,n", [(0, 10), (1, 10), (5, 10), (10, 10), (37, 100), (9990, 10000)])
def test_clopper_pearson_matches_scipy(x, n):
    d = 0.01
    lo, hi = clopper_pearson_lower(x, n, d), clopper_pearson_upper(x, n, d)
    assert lo == (0.0 if x == 0 else pytest.approx(beta.ppf(d, x, n - x + 1)))
    assert hi == (1.0 if x == n else pytest.approx(beta.ppf(1 - d, x + 1, n - x)))
    assert 0.0 <= lo <= x / n <= hi <= 1.0


@pytest.mark.parametrize("p", [0.03, 0.5, 0.9])
def test_clopper_pearson_coverage(p):
    rng = np.random.default_rng(int(p * 100))
    n, d, reps = 200, 0.05, 4000
    xs = rng.binomial(n, p, size=reps)
    miss_lo = np.mean([clopper_pearson_lower(int(x), n, d) > p for x in xs])
    miss_hi = np.mean([clopper_pearson_upper(int(x), n, d) < p for x in xs])
    # conservative: each one-sided miss rate <= delta (+ 3 sd of the estimate)
    tol = 3 * math.sqrt(d * (1 - d) / reps)
    assert miss_lo <= d + tol and miss_hi <= d + tol
