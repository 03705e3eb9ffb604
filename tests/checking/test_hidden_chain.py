"""Action-free partially observable models are checked exactly as their chain (checking/hidden_chain.py):
point values against matrix powers, robust intervals against a per-state linear-programming oracle."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from pctl_varpomdp.checking import check
from pctl_varpomdp.checking.hidden_chain import as_chain, is_action_free
from pctl_varpomdp.model.varpomdp import VarPomdp
from pctl_varpomdp.testing import assert_bracket_contains, varpomdps


def _reach_within(P: np.ndarray, goal: np.ndarray, k: int) -> np.ndarray:
    """P(F<=k goal) per state of a point chain: goal made absorbing, k matrix-vector products."""
    Q = np.where(goal[:, None], np.eye(len(goal)), P)
    v = goal.astype(float)
    for _ in range(k):
        v = Q @ v
    return v


def _robust_reach_within(lo: np.ndarray, hi: np.ndarray, goal: np.ndarray, k: int, maximize: bool) -> np.ndarray:
    """The same on an interval chain, nature choosing per state and step: one LP per state and step."""
    S = len(goal)
    v = goal.astype(float)
    for _ in range(k):
        new = v.copy()
        for s in np.flatnonzero(~goal):
            res = linprog(-v if maximize else v, A_eq=np.ones((1, S)), b_eq=[1.0],
                          bounds=list(zip(lo[s], hi[s])), method="highs")
            new[s] = res.x @ v
        v = new
    return v


@pytest.mark.parametrize("seed", range(4))
def test_point_model_value_is_exact(random_mdp, seed):
    m = random_mdp(np.random.default_rng(seed), 5, 1, point_belief=False, observable=False)
    goal = m.labels["l0"]
    for k in (1, 7, 40):
        r = check(m, f'P=? [ F<={k} "l0" ]')
        want = float(m.initial_belief @ _reach_within(m.transitions[0].toarray(), goal, k))
        assert r.method.startswith("hidden-chain") and r.eps_B is None and r.error_bound is None
        assert r.lower <= want <= r.upper and r.upper - r.lower <= 1e-9, (r.lower, want, r.upper)
        assert r.confidence == 1.0
    g = check(m, 'P=? [ G<=6 !"l0" ]')
    want = 1.0 - float(m.initial_belief @ _reach_within(m.transitions[0].toarray(), goal, 6))
    assert g.lower <= want <= g.upper and g.upper - g.lower <= 1e-9


@pytest.mark.parametrize("seed", range(3))
def test_interval_model_gives_the_exact_robust_interval(random_mdp, seed):
    m = random_mdp(np.random.default_rng(seed), 4, 1, interval=0.15, point_belief=False, observable=False)
    m = replace(m, delta=0.05, labels={"l1": np.array([False, False, True, seed == 0])})
    lo, hi = m.transitions_lower[0].toarray(), m.transitions_upper[0].toarray()
    goal = m.labels["l1"]
    r = check(m, 'P=? [ F<=5 "l1" ]')
    low = float(m.initial_belief @ _robust_reach_within(lo, hi, goal, 5, maximize=False))
    high = float(m.initial_belief @ _robust_reach_within(lo, hi, goal, 5, maximize=True))
    assert r.lower <= low + 1e-12 and r.upper >= high - 1e-12
    assert abs(r.lower - low) <= 1e-9 and abs(r.upper - high) <= 1e-9, (r.lower, low, r.upper, high)
    assert r.confidence == pytest.approx(0.95) and r.method == "hidden-chain-robust-value-iteration"


def test_actions_with_identical_rows_are_action_free(random_mdp):
    one = random_mdp(np.random.default_rng(5), 5, 1, observable=False)
    two = VarPomdp(states=one.states, actions=("a", "b"), transitions=one.transitions * 2, labels=one.labels,
                   initial_belief=one.initial_belief, observations=one.observations)
    assert is_action_free(two) and as_chain(two).is_fully_observable and as_chain(two).num_actions == 1
    a, b = check(one, 'P=? [ F<=9 "l0" ]'), check(two, 'Pmax=? [ F<=9 "l0" ]')
    assert (a.lower, a.upper) == (b.lower, b.upper) and b.method.startswith("hidden-chain")
    assert check(two, 'P=? [ F<=9 "l0" ]').error is None      # no policy: P=? is not ambiguous
    other = random_mdp(np.random.default_rng(6), 5, 2, observable=False)
    assert not is_action_free(other)
    assert not check(other, 'Pmax=? [ F<=3 "l0" ]').method.startswith("hidden-chain")


def test_nested_and_unbounded_operators_on_a_hidden_chain(random_mdp):
    m = random_mdp(np.random.default_rng(2), 5, 1, point_belief=False, observable=False)
    r = check(m, 'P=? [ F "l0" ]')
    chain = check(as_chain(m), 'P=? [ F "l0" ]')
    assert (r.lower, r.upper) == (chain.lower, chain.upper) and r.error is None
    assert check(m, 'P>=0 [ F<=3 P>=0.5 [ X "l1" ] ]').error is None      # per-state Sat sets of the chain


@settings(max_examples=30, deadline=None)
@given(varpomdps(num_actions=1, observable=False, interval=False))
def test_one_action_varpomdps_are_exact_through_the_testing_helpers(model):
    v = _reach_within(model.transitions[0].toarray(), model.labels["goal"], 3)
    r = assert_bracket_contains(model, 'P=? [ F<=3 "goal" ]', float(model.initial_belief @ v), tol=0.0)
    assert r.upper - r.lower <= 1e-9 and r.method.startswith("hidden-chain") and r.confidence == 1.0


@settings(max_examples=30, deadline=None)
@given(varpomdps(num_actions=1, observable=False, interval=True), st.integers(0, 2 ** 32 - 1))
def test_interval_bracket_contains_every_model_inside(sample_inside, model, seed):
    inside = sample_inside(np.random.default_rng(seed), model)
    v = _reach_within(inside.transitions[0].toarray(), model.labels["goal"], 4)
    assert_bracket_contains(model, 'P=? [ F<=4 "goal" ]', float(model.initial_belief @ v), tol=0.0)
