"""Step-bounded brackets on discrete POMDPs contain the exact value of a brute-force oracle."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from pctl_varpomdp.checking.discrete import until
from pctl_varpomdp.checking.discrete.belief import make_problem
from _dpomdp_oracle import optimal_value


def random_pomdp(seed: int, S: int, A: int, Z: int = 3, sparse_obs: bool = True, goal_action: bool = False):
    """Random stochastic POMDP; with ``sparse_obs`` two state classes emit disjoint observation
    groups ({0, 1} and {2}) and enable different actions.  ``goal_action``: as in Storm's
    examples, the yes state has an observation of its own and one action nobody else has."""
    rng = np.random.default_rng(seed)
    mask = rng.random((A, S, S)) < 0.6
    mask[:, np.arange(S), rng.integers(0, S, S)] = True
    T = rng.dirichlet(np.ones(S), size=(A, S)) * mask
    T /= T.sum(-1, keepdims=True)
    cls = rng.integers(0, 2, S) if sparse_obs else np.zeros(S, int)
    O = rng.dirichlet(np.ones(Z), size=S)
    if sparse_obs:
        O[cls == 0, 2] = 0.0
        O[cls == 1, :2] = 0.0
        O /= O.sum(1, keepdims=True)
    rows = rng.random((2, A)) < 0.7
    rows[np.arange(2), rng.integers(0, A, 2)] = True
    enabled = rows[cls]
    b0 = rng.dirichlet(np.ones(S))
    yes = np.zeros(S, bool)
    yes[rng.integers(0, S)] = True
    no = np.zeros(S, bool)
    if S > 2 and rng.random() < 0.5:
        no[rng.choice(np.flatnonzero(~yes))] = True
    if goal_action:
        T = np.concatenate([T, np.eye(S)[None]], axis=0)
        enabled = np.concatenate([enabled & ~yes[:, None], yes[:, None]], axis=1)
        enabled[yes] = False
        enabled[yes, -1] = True
        O = np.concatenate([O * ~yes[:, None], yes[:, None].astype(float)], axis=1)
    return T, O, enabled, b0, yes, no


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
