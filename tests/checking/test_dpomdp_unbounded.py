"""Unbounded brackets on discrete POMDPs: consistent with brute-force bounded values, exact on
qualitative cases, and the graph / support precomputations agree with their definitions."""

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from pctl_varpomdp.checking.discrete import graph, support, until
from pctl_varpomdp.checking.discrete.belief import make_problem
from tests.oracles.dpomdp_tree import optimal_value, random_pomdp

K = 4


def _oracle(T, O, en, b0, yes, no, k, maximize):
    return optimal_value(T.tolist(), O.tolist(), en.tolist(), b0.tolist(), yes.tolist(), no.tolist(), k, maximize)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), S=st.integers(2, 4), A=st.integers(1, 2), goal_action=st.booleans())
def test_unbounded_bracket_meets_bounded_oracle(seed, S, A, goal_action):
    """P(reach by K) <= P(reach ever) <= P(not caught in no by K), for both optima."""
    T, O, en, b0, yes, no = random_pomdp(seed, S, A, goal_action=goal_action)
    opts = until.DiscreteOptions(budget=50, ladder=(5, 10))
    for maximize in (True, False):
        r = until.unbounded_until(T, O, en, b0, yes, no, maximize=maximize, options=opts)
        reach_k = _oracle(T, O, en, b0, yes, no, K, maximize)
        # P(not in no at K) = 1 - P(reach no by K) with the optimum swapped
        not_no_k = 1.0 - _oracle(T, O, en, b0, no, yes, K, not maximize)
        assert r.upper >= reach_k - 1e-9
        assert r.lower <= not_no_k + 1e-9
        assert r.lower <= r.estimate <= r.upper


def test_prob0_prob1_definitions():
    rng = np.random.default_rng(5)
    for _ in range(8):
        S, A = 6, 2
        T = rng.dirichlet(np.ones(S), size=(A, S)) * (rng.random((A, S, S)) < 0.3)
        T[:, np.arange(S), np.arange(S)] += 1e-3
        T /= T.sum(-1, keepdims=True)
        en = np.ones((S, A), bool)
        yes = np.zeros(S, bool)
        yes[0] = True
        no = np.zeros(S, bool)
        p = make_problem(T, np.ones((S, 1)), en, np.ones(S) / S, yes, no)
        # fully observable values by long value iteration (absorbing yes)
        v_max, v_min = yes.astype(float), yes.astype(float)
        for _ in range(20000):
            v_max = np.maximum(yes, (p.T @ v_max).max(0))
            v_min = np.maximum(yes, (p.T @ v_min).min(0))
        assert np.array_equal(graph.prob0_all(p.T, en, yes, no), v_max < 1e-12)
        assert np.array_equal(graph.prob1_all(p.T, en, yes, no), v_min > 0.9999)
        u = graph.mdp_reach_upper(p.T, en, yes, no)
        assert np.all(u >= v_max - 1e-9) and np.allclose(u, v_max, atol=1e-6)


def test_end_component_needs_deflation():
    """A state with a self-loop action and a 0.5 exit: iteration from above alone stays at 1."""
    T = np.zeros((2, 3, 3))
    T[0, 0, 0] = 1.0                      # stay
    T[1, 0, 1] = T[1, 0, 2] = 0.5         # exit: half to yes, half to no
    T[:, 1, 1] = T[:, 2, 2] = 1.0
    en = np.ones((3, 2), bool)
    yes, no = np.array([False, True, False]), np.array([False, False, True])
    assert abs(graph.mdp_reach_upper(T, en, yes, no)[0] - 0.5) < 1e-12


def test_support_sets_decide_qualitative_cases():
    """Unobservable two-state chain: 'stay' keeps away from yes surely, 'go' reaches it almost
    surely although no finite horizon reaches it surely (geometric)."""
    T = np.zeros((2, 3, 3))
    T[0] = np.eye(3)                                   # stay
    T[1, 0] = [0.5, 0.5, 0.0]                          # go: from 0 to 1 with 1/2
    T[1, 1] = [0.0, 0.5, 0.5]                          # from 1 to yes (2) with 1/2
    T[1, 2] = [0.0, 0.0, 1.0]
    O = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    en = np.ones((3, 2), bool)
    b0 = np.array([1.0, 0.0, 0.0])
    yes, no = np.array([False, False, True]), np.zeros(3, bool)
    p = make_problem(T, O, en, b0, yes, no)
    g = support.explore(p)
    assert support.safe_supports(g, p.yes)[g.lookup(b0[None])[0]]
    assert support.almost_sure_supports(p, g, p.yes)[g.lookup(b0[None])[0]]
    r_max = until.unbounded_until(T, O, en, b0, yes, no, maximize=True)
    r_min = until.unbounded_until(T, O, en, b0, yes, no, maximize=False)
    assert r_max.lower == r_max.upper == 1.0
    assert r_min.lower == r_min.upper == 0.0


def test_almost_sure_needs_the_state_not_only_the_support():
    """Support {0, 1} loops on itself under the only action, and reaches yes from state 0 only:
    support reachability alone would call it winning; the true value from state 1 is 0."""
    T = np.zeros((1, 3, 3))
    T[0, 0] = [0.5, 0.0, 0.5]
    T[0, 1] = [0.0, 1.0, 0.0]
    T[0, 2] = [0.0, 0.0, 1.0]
    O = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    b0 = np.array([0.5, 0.5, 0.0])
    yes, no = np.array([False, False, True]), np.zeros(3, bool)
    p = make_problem(T, O, np.ones((3, 1), bool), b0, yes, no)
    g = support.explore(p)
    assert not support.almost_sure_supports(p, g, p.yes)[g.lookup(b0[None])[0]]
    r = until.unbounded_until(T, O, np.ones((3, 1), bool), b0, yes, no, maximize=True)
    assert r.lower - 1e-9 <= 0.5 <= r.upper + 1e-9


def test_almost_sure_analysis_skipped_when_too_large(monkeypatch):
    """Without the almost-sure sets the bracket is still sound, only wider, and says why."""
    T = np.zeros((2, 3, 3))
    T[0] = np.eye(3)                                   # stay: Prob1A does not apply
    T[1, 0] = [0.5, 0.5, 0.0]
    T[1, 1] = [0.0, 0.5, 0.5]
    T[1, 2] = [0.0, 0.0, 1.0]
    O = np.ones((3, 1))
    en = np.ones((3, 2), bool)
    b0, yes, no = np.array([1.0, 0.0, 0.0]), np.array([False, False, True]), np.zeros(3, bool)
    monkeypatch.setattr(support, "PRODUCT_LIMIT", 0)
    r = until.unbounded_until(T, O, en, b0, yes, no, maximize=True, options=until.DiscreteOptions(ladder=(5,)))
    assert r.lower < 1.0 <= r.upper + 1e-12
    assert any("almost-sure analysis skipped" in n for n in r.notes)
