"""Exact analysis: partitions, MDP values (point and robust), unbounded until, blind sequences."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import linprog

from pctl_varpomdp.checking import blind, mdp, partition


def _part(model, left, right, k, maximize=True):
    return partition.until_partition(model, left, right, k, maximize=maximize)


def _fail_part(model, k, maximize=True):
    return _part(model, np.ones(model.num_states, bool), model.labels["Fail"], k, maximize)


# --------------------------------------------------------------------- paper example
def test_paper_example_mdp_and_blind_values(paper_mdp):
    m = paper_mdp
    pmax = _fail_part(m, 4, True)
    assert mdp.bounded_until_values(m, pmax, 4, maximize=True)[0] == pytest.approx(0.6839, abs=1e-12)
    res = blind.best_blind_sequence(m, pmax, 4, maximize=True)
    assert res.value == pytest.approx(0.649, abs=1e-12)
    assert res.actions == (1, 0, 0, 0) and res.exhaustive
    pmin = _fail_part(m, 4, False)
    assert mdp.bounded_until_values(m, pmin, 4, maximize=False)[0] == pytest.approx(0.3439, abs=1e-12)
    res = blind.best_blind_sequence(m, pmin, 4, maximize=False)
    assert res.value == pytest.approx(0.402175, abs=1e-12)
    assert res.actions == (0, 1, 1, 1)


def test_paper_example_qmdp_and_beam_agree(paper_mdp):
    m = paper_mdp
    part = _fail_part(m, 4)
    q = mdp.bounded_until_q(m, part, 4, maximize=True)
    assert q[:, 0].max() == pytest.approx(0.6839)  # point-mass belief: QMDP = MDP
    beam = blind.best_blind_sequence(m, part, 4, maximize=True, beam_width=2, exhaustive=False)
    assert not beam.exhaustive and beam.value == pytest.approx(0.649)


# ------------------------------------------------------------------------- oracles
def _policy_value(T, yes, maybe, k, policy, s0_dist):
    """Pure-python value of one Markov deterministic policy (policy[t][s] = action)."""
    S = len(yes)
    dist = list(s0_dist)
    reached = sum(dist[s] for s in range(S) if yes[s])
    dist = [dist[s] if maybe[s] else 0.0 for s in range(S)]
    for t in range(k):
        new = [0.0] * S
        for s in range(S):
            if dist[s]:
                a = policy[t][s]
                for s2 in range(S):
                    new[s2] += dist[s] * T[a][s][s2]
        reached += sum(new[s] for s in range(S) if yes[s])
        dist = [new[s] if maybe[s] else 0.0 for s in range(S)]
    return reached


def _brute_force(model, left, right, k, maximize):
    """Best value over all Markov deterministic policies, per initial state (pure python)."""
    T = [t.toarray().tolist() for t in model.transitions]
    S, A = model.num_states, model.num_actions
    yes = [bool(x) for x in right]
    maybe = [bool(l) and not bool(r) for l, r in zip(left, right)]
    out = []
    for s0 in range(S):
        dist = [1.0 if s == s0 else 0.0 for s in range(S)]
        vals = [_policy_value(T, yes, maybe, k, pol, dist)
                for pol in itertools.product(list(itertools.product(range(A), repeat=S)), repeat=k)]
        out.append(max(vals) if maximize else min(vals))
    return np.array(out)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(0, 3), maximize=st.booleans())
def test_bounded_until_matches_policy_enumeration(random_mdp, seed, k, maximize):
    rng = np.random.default_rng(seed)
    m = random_mdp(rng, 3, 2, density=0.5)
    left, right = m.labels["l0"] | (rng.random(3) < 0.5), m.labels["l1"]
    got = mdp.bounded_until_values(m, _part(m, left, right, k, maximize), k, maximize=maximize)
    np.testing.assert_allclose(got, _brute_force(m, left, right, k, maximize), atol=1e-12)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(1, 4), maximize=st.booleans())
def test_blind_exhaustive_matches_sequence_enumeration(random_mdp, seed, k, maximize):
    rng = np.random.default_rng(seed)
    m = random_mdp(rng, 4, 3, point_belief=False)
    part = _part(m, np.ones(4, bool), m.labels["l0"], k, maximize)
    res = blind.best_blind_sequence(m, part, k, maximize=maximize)
    T = [t.toarray().tolist() for t in m.transitions]
    yes, maybe = part.yes.tolist(), part.maybe.tolist()
    vals = {seq: _policy_value(T, yes, maybe, k, [[a] * 4 for a in seq], m.initial_belief.tolist())
            for seq in itertools.product(range(3), repeat=k)}
    best = max(vals.values()) if maximize else min(vals.values())
    assert res.value == pytest.approx(best, abs=1e-12)
    assert vals[res.actions] == pytest.approx(res.value, abs=1e-12)
    # the beam's answer is the exact value of the sequence it returns
    beam = blind.best_blind_sequence(m, part, k, maximize=maximize, beam_width=2, exhaustive=False)
    assert vals[beam.actions] == pytest.approx(beam.value, abs=1e-12)
    assert (beam.value <= best + 1e-12) if maximize else (beam.value >= best - 1e-12)


def test_blind_beam_used_for_long_horizons_is_a_real_sequence(random_mdp):
    rng = np.random.default_rng(3)
    m = random_mdp(rng, 6, 3)
    part = _part(m, np.ones(6, bool), m.labels["l0"], 14)
    res = blind.best_blind_sequence(m, part, 14, maximize=True)  # 3^14 > 2e5: beam search
    assert not res.exhaustive and len(res.actions) == 14
    assert blind.evaluate_sequence(m, part, res.actions) == pytest.approx(res.value, abs=1e-12)
    assert res.value <= m.initial_belief @ mdp.bounded_until_values(m, part, 14, maximize=True) + 1e-12


# ----------------------------------------------------------------- hypothesis laws
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(2, 7), A=st.integers(1, 3), k=st.integers(0, 6))
def test_monotone_in_horizon_and_min_below_max(random_mdp, seed, S, A, k):
    rng = np.random.default_rng(seed)
    m = random_mdp(rng, S, A)
    left, right = m.labels["l0"] | m.labels["l1"], m.labels["l1"]
    vmax = [mdp.bounded_until_values(m, _part(m, left, right, j, True), j, maximize=True) for j in (k, k + 1)]
    vmin = [mdp.bounded_until_values(m, _part(m, left, right, j, False), j, maximize=False) for j in (k, k + 1)]
    assert np.all(vmax[0] <= vmax[1] + 1e-12) and np.all(vmin[0] <= vmin[1] + 1e-12)
    seq = mdp.bounded_until_sequence(m, _part(m, left, right, k + 1, True), k + 1, maximize=True)
    np.testing.assert_allclose(seq[k:], np.stack(vmax), atol=1e-12)
    assert np.all(vmin[0] <= vmax[0] + 1e-12)
    assert np.all((vmax[0] >= 0) & (vmax[0] <= 1 + 1e-12))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(2, 7), k=st.integers(0, 5))
def test_globally_duality(random_mdp, seed, S, k):
    """P_max[G<=k phi] = 1 - P_min[F<=k !phi], computed independently by backward recursion of G."""
    rng = np.random.default_rng(seed)
    m = random_mdp(rng, S, 2)
    phi = m.labels["l0"] | (rng.random(S) < 0.5)
    f_min = mdp.bounded_until_values(m, _part(m, np.ones(S, bool), ~phi, k, False), k, maximize=False)
    # direct: G_0 = phi, G_t(s) = phi(s) * max_a sum T G_{t-1}
    T = m.transition_tensor
    g = phi.astype(float)
    for _ in range(k):
        g = phi * (T @ g).max(axis=0)
    np.testing.assert_allclose(g, 1.0 - f_min, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(2, 6), k=st.integers(1, 5), maximize=st.booleans())
def test_robust_values_bound_every_sampled_model(random_mdp, sample_inside, seed, S, k, maximize):
    rng = np.random.default_rng(seed)
    m = random_mdp(rng, S, 2, interval=0.15)
    left, right = np.ones(S, bool), m.labels["l0"]
    part = _part(m, left, right, k, maximize)
    lo = mdp.bounded_until_values(m, part, k, maximize=maximize, nature="min")
    hi = mdp.bounded_until_values(m, part, k, maximize=maximize, nature="max")
    pt = mdp.bounded_until_values(m, part, k, maximize=maximize)
    assert np.all(lo <= pt + 1e-12) and np.all(pt <= hi + 1e-12)
    for _ in range(5):
        inner = sample_inside(rng, m)
        v = mdp.bounded_until_values(inner, _part(inner, left, right, k, maximize), k, maximize=maximize)
        assert np.all(lo <= v + 1e-12) and np.all(v <= hi + 1e-12)
        seq = blind.best_blind_sequence(m, part, k, maximize=maximize, nature="min")
        assert seq.value <= blind.evaluate_sequence(inner, part, seq.actions) + 1e-12
    # unbounded robust brackets are sound too
    ul = mdp.unbounded_until(m, _part(m, left, right, None, maximize), maximize=maximize, nature="min",
                             max_iterations=2000)
    uh = mdp.unbounded_until(m, _part(m, left, right, None, maximize), maximize=maximize, nature="max",
                             max_iterations=2000)
    assert np.all(ul.lower <= uh.upper + 1e-12)


def test_robust_inner_problem_by_hand():
    # one row, successors with values 0, 0.5, 1; lower (0.1, 0.2, 0.1), upper (0.6, 0.6, 0.5)
    indptr, cols = np.array([0, 3]), np.array([0, 1, 2])
    lo, hi = np.array([0.1, 0.2, 0.1]), np.array([0.6, 0.6, 0.5])
    v = np.array([[0.0, 0.5, 1.0]])
    best = mdp.robust_expectation(indptr, cols, lo, hi, v, best=True)[0, 0]
    worst = mdp.robust_expectation(indptr, cols, lo, hi, v, best=False)[0, 0]
    assert best == pytest.approx(0.1 * 0 + 0.2 * 0.5 + 0.5 * 1.0 + 0.2 * 0.5)  # (0.1, 0.4, 0.5)
    assert worst == pytest.approx(0.6 * 0 + 0.3 * 0.5 + 0.1 * 1.0)  # (0.6, 0.3, 0.1)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(2, 8), A=st.integers(1, 3), k=st.one_of(st.none(), st.integers(0, 5)),
       maximize=st.booleans())
def test_partition_consistency(random_mdp, seed, S, A, k, maximize):
    rng = np.random.default_rng(seed)
    m = random_mdp(rng, S, A, density=0.3)
    left, right = m.labels["l0"] | (rng.random(S) < 0.6), m.labels["l1"]
    p = _part(m, left, right, k, maximize)
    total = p.yes.astype(int) + p.no.astype(int) + p.maybe.astype(int)
    assert np.all(total == 1)
    assert np.all(p.yes >= right) and not np.any(p.maybe & ~left)
    names = p.names(m.states)
    assert sorted(names["yes"] + names["no"] + names["maybe"]) == sorted(m.states)
    if k is not None:
        v = mdp.bounded_until_values(m, partition.Partition.make(right, ~(left | right)), k, maximize=maximize)
    else:
        res = mdp.unbounded_until(m, partition.Partition.make(right, ~(left | right)), maximize=maximize,
                                  max_iterations=20000)
        v = res.lower
    assert np.all(v[p.no] == 0.0)  # Prob0 states really have value 0
    if k is None:
        assert np.all(res.upper[p.yes] >= 1 - 1e-9)  # Prob1 states have value 1


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(2, 7), k=st.integers(1, 5), maximize=st.booleans())
def test_invariance_under_permuting_states(random_mdp, permuted, seed, S, k, maximize):
    rng = np.random.default_rng(seed)
    m = random_mdp(rng, S, 2, interval=0.1, point_belief=False)
    perm = rng.permutation(S)
    pm = permuted(m, perm)
    left, right = np.ones(S, bool), m.labels["l0"]
    v = mdp.bounded_until_values(m, _part(m, left, right, k, maximize), k, maximize=maximize, nature="min")
    pv = mdp.bounded_until_values(pm, _part(pm, left[perm], right[perm], k, maximize), k, maximize=maximize, nature="min")
    np.testing.assert_allclose(pv, v[perm], atol=1e-12)
    b = blind.best_blind_sequence(m, _part(m, left, right, k, maximize), k, maximize=maximize)
    pb = blind.best_blind_sequence(pm, _part(pm, left[perm], right[perm], k, maximize), k, maximize=maximize)
    assert pb.value == pytest.approx(b.value, abs=1e-12)


# ------------------------------------------------------------------- unbounded until
def _prob0e_oracle(T, yes, maybe):
    """Pure-python attractor: states from which every policy reaches yes with positive probability."""
    S, A = len(yes), len(T)
    forced = set(s for s in range(S) if yes[s])
    changed = True
    while changed:
        changed = False
        for s in range(S):
            if maybe[s] and s not in forced and all(any(T[a][s][t] > 0 and t in forced for t in range(S))
                                                    for a in range(A)):
                forced.add(s)
                changed = True
    return [maybe[s] and s not in forced for s in range(S)]


def _lp_oracle(model, left, right, maximize):
    """Reachability probabilities by linear programming (HiGHS)."""
    T = model.transition_tensor
    S, A = model.num_states, model.num_actions
    yes = right.astype(bool)
    maybe = left & ~yes
    fixed_zero = ~(yes | maybe)
    if not maximize:
        fixed_zero |= np.array(_prob0e_oracle(T.tolist(), yes.tolist(), maybe.tolist()))
    bounds = [(1, 1) if yes[s] else (0, 0) if fixed_zero[s] else (0, 1) for s in range(S)]
    rows, rhs = [], []
    for a in range(A):
        for s in np.flatnonzero(maybe & ~fixed_zero):
            row = T[a, s].copy()
            row[s] -= 1.0  # T x - x
            rows.append(row if maximize else -row)  # max: T x - x <= 0 ; min: x - T x <= 0
            rhs.append(0.0)
    c = np.ones(S) if maximize else -np.ones(S)
    res = linprog(c, A_ub=np.array(rows) if rows else None, b_ub=np.array(rhs) if rows else None, bounds=bounds,
                  method="highs", options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
    assert res.status == 0
    return res.x


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(2, 8), A=st.integers(1, 3), maximize=st.booleans())
def test_unbounded_until_matches_linear_programming(random_mdp, seed, S, A, maximize):
    rng = np.random.default_rng(seed)
    m = random_mdp(rng, S, A, density=0.35)
    left, right = m.labels["l0"] | (rng.random(S) < 0.7), m.labels["l1"]
    res = mdp.unbounded_until(m, _part(m, left, right, None, maximize), maximize=maximize)
    assert res.converged
    assert np.all(res.upper - res.lower <= 1e-10 + 1e-15)
    np.testing.assert_allclose(res.lower, _lp_oracle(m, left, right, maximize), atol=1e-9)


def test_unbounded_max_with_end_component_converges():
    """s0 can loop forever (a0) or gamble (a1: 1/2 goal, 1/2 sink): the upper iterate needs MEC deflation."""
    import scipy.sparse as sp
    from pctl_varpomdp.model.varpomdp import VarPomdp
    a0 = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
    a1 = np.array([[0.0, 0.0, 0.5, 0.5], [0.0, 0.0, 0.3, 0.7], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
    m = VarPomdp(states=("s0", "s1", "goal", "sink"), actions=("stay", "go"),
                 transitions=(sp.csr_array(a0), sp.csr_array(a1)),
                 labels={"goal": np.array([0, 0, 1, 0], bool)}, initial_belief=np.array([1.0, 0, 0, 0]))
    part = partition.until_partition(m, np.ones(4, bool), m.labels["goal"], None, maximize=True)
    res = mdp.unbounded_until(m, part, maximize=True)
    assert res.converged and res.upper[0] == pytest.approx(0.5, abs=1e-10) and res.lower[1] == pytest.approx(0.5, abs=1e-10)
    pmin = partition.until_partition(m, np.ones(4, bool), m.labels["goal"], None, maximize=False)
    assert pmin.no[0] and pmin.no[1]  # Prob0E: looping forever avoids the goal


def test_interval_end_component_terminates_with_sound_bracket():
    """Nature may keep s0 in a self-loop (lower 0) or let it go to the goal: sound bracket, no hang."""
    import scipy.sparse as sp
    from pctl_varpomdp.model.varpomdp import VarPomdp
    P = sp.csr_array(np.array([[0.5, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))
    L = sp.csr_array((np.array([0.0, 0.0, 1.0, 1.0]), P.indices.copy(), P.indptr.copy()), shape=(3, 3))
    U = sp.csr_array((np.array([1.0, 1.0, 1.0, 1.0]), P.indices.copy(), P.indptr.copy()), shape=(3, 3))
    m = VarPomdp(states=("s0", "goal", "x"), actions=("a",), transitions=(P,), labels={"goal": np.array([0, 1, 0], bool)},
                 initial_belief=np.array([1.0, 0, 0]), transitions_lower=(L,), transitions_upper=(U,))
    part = partition.until_partition(m, np.ones(3, bool), m.labels["goal"], None, maximize=True)
    lo = mdp.unbounded_until(m, part, maximize=True, nature="min")
    hi = mdp.unbounded_until(m, part, maximize=True, nature="max")
    assert lo.lower[0] == 0.0 and hi.upper[0] == 1.0  # the true range over the models is [0, 1]
    assert lo.upper[0] == 1.0 and not lo.converged  # nature's trap keeps the upper iterate at 1: flagged


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("maximize", [True, False])
def test_one_iteration_gives_the_value_and_the_first_action_values(random_mdp, seed, maximize):
    """``bounded_until_bracket(with_q=True)`` (the MDP value and QMDP from one value iteration) is bit
    for bit the separate k-step values and first-action values, on point and interval natures."""
    rng = np.random.default_rng(seed)
    m = random_mdp(rng, 7, 3, density=0.4, interval=0.05 if seed % 2 else 0.0)
    part = partition.until_partition(m, ~m.labels["l1"], m.labels["l0"], 5, maximize=maximize)
    for nature in (("min", "max") if m.is_interval else ("point",)):
        for k in (0, 1, 5):
            both = mdp.bounded_until_bracket(m, part, k, maximize=maximize, nature=nature, with_q=True)
            values = mdp.bounded_until_values(m, part, k, maximize=maximize, nature=nature)
            q = mdp.bounded_until_q(m, part, k, maximize=maximize, nature=nature)
            assert np.array_equal(both.lower, values) and np.array_equal(both.upper, values)
            assert np.array_equal(both.q, q) and not both.truncated
            assert both.error == mdp.bounded_until_bracket(m, part, k, maximize=maximize, nature=nature).error
