"""Step-bounded brackets on discrete POMDPs contain the exact value of a brute-force oracle."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from pctl_varpomdp.checking.discrete import until
from pctl_varpomdp.checking.discrete.belief import make_problem
from tests.oracles.dpomdp_tree import optimal_value, random_pomdp


def _oracle(T, O, enabled, b0, yes, no, k, maximize):
    return optimal_value(T.tolist(), O.tolist(), enabled.tolist(), b0.tolist(), yes.tolist(), no.tolist(), k,
                         maximize)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), S=st.integers(2, 5), A=st.integers(1, 3), k=st.integers(1, 4),
       budget=st.sampled_from([2, 6, 400]), sparse=st.booleans(), goal_action=st.booleans())
def test_bracket_contains_oracle(seed, S, A, k, budget, sparse, goal_action):
    T, O, en, b0, yes, no = random_pomdp(seed, S, A, sparse_obs=sparse, goal_action=goal_action)
    opts = until.DiscreteOptions(budget=budget)
    for maximize in (True, False):
        exact = _oracle(T, O, en, b0, yes, no, k, maximize)
        r = until.bounded_until(T, O, en, b0, yes, no, k, maximize=maximize, options=opts,
                                rng=np.random.default_rng(seed))
        assert r.lower - 1e-9 <= exact <= r.upper + 1e-9, (maximize, r.lower, exact, r.upper)
        assert r.lower <= r.estimate <= r.upper
        assert r.lower_exact and r.upper_exact
        if r.complete:
            assert r.upper - r.lower < 1e-9


def test_random_three_observation_width():
    """3-observation models of 8 states and 3 actions, horizon 6, 100 points per stage: the belief
    tree is far larger (up to 9^5 leaves), the brackets are still on average below 0.02 wide."""
    widths = []
    for seed in range(4):
        T, O, en, b0, yes, no = random_pomdp(200 + seed, 8, 3)
        for maximize in (True, False):
            r = until.bounded_until(T, O, en, b0, yes, no, 6, maximize=maximize,
                                    options=until.DiscreteOptions(budget=100), rng=np.random.default_rng(seed))
            assert not r.complete
            widths.append(r.upper - r.lower)
    assert np.mean(widths) <= 0.02


def test_observation_must_fix_actions():
    T, O, en, b0, yes, no = random_pomdp(3, 4, 2, sparse_obs=False)
    en = en.copy()
    en[0] = [True, False]
    en[1] = [True, True]
    with pytest.raises(ValueError, match="enable different actions"):
        make_problem(T, O, en, b0, yes, no)


def test_min_is_mirror_of_max_on_complement():
    """Pmin of reaching yes = 1 - Pmax of not being in yes at the horizon (exact tree)."""
    T, O, en, b0, yes, no = random_pomdp(7, 4, 2)
    r = until.bounded_until(T, O, en, b0, yes, no, 3, maximize=False)
    exact = _oracle(T, O, en, b0, yes, no, 3, False)
    assert r.complete and abs(r.lower - exact) < 1e-9 and abs(r.upper - exact) < 1e-9


def test_monte_carlo_fallback_when_tree_is_too_large():
    """With the exact tree evaluation disabled (max_nodes=1) the policy side falls back to the plan's
    alpha value (exact) and Monte Carlo with Clopper-Pearson (statistical); the bracket still holds."""
    T, O, en, b0, yes, no = random_pomdp(11, 5, 2)
    opts = until.DiscreteOptions(budget=3, max_nodes=1, episodes=4000)
    for maximize in (True, False):
        exact = _oracle(T, O, en, b0, yes, no, 4, maximize)
        r = until.bounded_until(T, O, en, b0, yes, no, 4, maximize=maximize, options=opts,
                                rng=np.random.default_rng(3))
        assert r.episodes == 4000 and r.policy_value is None
        assert r.lower - 1e-9 <= exact <= r.upper + 1e-9
        side_exact = r.lower_exact if maximize else r.upper_exact
        if side_exact:
            assert (r.lower if maximize else r.upper) == pytest.approx(r.exact_policy_bound)
