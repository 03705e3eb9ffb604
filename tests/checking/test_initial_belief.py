"""`check --initial`: a stated b0 is used and repeated; `robust` covers b0 by a confidence set whose
delta joins the confidence, and a coverage simulation (known b0, few series) holds at that level."""

from __future__ import annotations

import itertools

import numpy as np
import scipy.sparse as sp
import pytest

from pctl_varpomdp.checking import check
from pctl_varpomdp.checking.initial import confidence_set
from pctl_varpomdp.learning.synthetic import chain_counts, counts_model
from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp

P_TRUE = np.array([[0.97, 0.02, 0.01], [0.05, 0.55, 0.4], [0.3, 0.2, 0.5]])
B0_TRUE = np.array([0.6, 0.4, 0.0])
FORMULA = 'P=? [ F<=8 "goal" ]'


def _true_value() -> float:
    Q, v = P_TRUE.copy(), np.array([0.0, 0.0, 1.0])
    Q[2] = [0.0, 0.0, 1.0]            # F: the goal is absorbing for the property
    for _ in range(8):
        v = Q @ v
    return float(B0_TRUE @ v)


def test_robust_initial_belief_covers_the_true_value_at_the_stated_level():
    """100 learned models from 4 long series each (transitions well known, b0 from 4 first modes): the
    robust bracket holds the true value in at least the stated fraction; the estimate's bracket
    (conditional on the estimated b0) does not."""
    rng = np.random.default_rng(20)
    delta = 0.05
    truth = _true_value()
    robust_hits = estimate_hits = 0
    trials = 100
    for _ in range(trials):
        counts, initial = chain_counts(rng, P_TRUE, B0_TRUE, 4, 1500)
        m = counts_model(counts, initial, delta, goal=2)
        r = check(m, FORMULA, initial="robust")
        e = check(m, FORMULA)
        assert r.confidence == pytest.approx(1 - 2 * delta) and e.confidence == pytest.approx(1 - delta)
        assert r.lower <= e.lower and r.upper >= e.upper
        robust_hits += r.lower <= truth <= r.upper
        estimate_hits += e.lower <= truth <= e.upper
    assert robust_hits / trials >= 1 - 2 * delta
    assert estimate_hits / trials < 1 - delta     # few series: the estimated b0 is often off


def test_confidence_set_holds_the_true_distribution_simultaneously():
    rng = np.random.default_rng(3)
    b0 = np.array([0.5, 0.3, 0.15, 0.05])
    draws = rng.multinomial(6, b0, size=2000)
    lower, upper = confidence_set(draws, 0.1)          # leading axis: independent data sets
    inside = np.all((lower <= b0) & (b0 <= upper), axis=-1)
    assert inside.mean() >= 0.9
    assert np.all(lower.sum(axis=-1) <= 1 + 1e-12) and np.all(upper.sum(axis=-1) >= 1 - 1e-12)


def test_robust_bounds_are_the_extremes_over_the_set(random_mdp):
    """On a fully observable point model the robust bracket is [min, max] of b . v over the set, which an
    LP over the box-and-simplex finds too."""
    from scipy.optimize import linprog

    m = random_mdp(np.random.default_rng(1), 4, 1)
    counts = np.array([3, 1, 0, 2])
    m = VarPomdp(states=m.states, actions=m.actions, transitions=m.transitions, labels=m.labels,
                 initial_belief=counts / 6, metadata={"initial_counts": counts.tolist()})
    r = check(m, 'P=? [ F<=5 "l0" ]', initial="robust")
    lo, hi = confidence_set(counts, 0.01)
    v = np.array([check(m, 'P=? [ F<=5 "l0" ]', initial=s).lower for s in m.states])
    ends = [linprog(sign * v, A_eq=np.ones((1, 4)), b_eq=[1.0], bounds=list(zip(lo, hi))).fun * sign
            for sign in (1, -1)]
    assert r.lower == pytest.approx(ends[0], abs=1e-9) and r.upper == pytest.approx(ends[1], abs=1e-9)
    assert r.lower <= ends[0] + 1e-12 and r.upper >= ends[1] - 1e-12
    assert r.confidence == pytest.approx(0.99) and r.details["initial"]["kind"] == "robust"


def test_stated_initial_belief(random_mdp):
    m = random_mdp(np.random.default_rng(2), 4, 2, observable=False)
    r = check(m, 'Pmax=? [ F<=3 "l0" ]', initial="s2=0.5,s3=0.5", exact_only=True)
    moved = VarPomdp(states=m.states, actions=m.actions, transitions=m.transitions, labels=m.labels,
                     initial_belief=np.array([0, 0, 0.5, 0.5]), observations=m.observations)
    s = check(moved, 'Pmax=? [ F<=3 "l0" ]', exact_only=True)
    assert (r.lower, r.upper) == (s.lower, s.upper)
    assert "initial belief stated as an assumption: s2=0.5, s3=0.5" in r.notes
    assert r.details["initial"] == {"kind": "stated", "b0": {"s2": 0.5, "s3": 0.5}}
    for bad, message in [("s9", "'s9' is not a state"), ("s1=0.5", "sum to 0.5"), ("s1=x", "not a probability")]:
        assert message in check(m, 'Pmax=? [ F<=3 "l0" ]', initial=bad).error
    assert "metadata.initial_counts" in check(m, 'Pmax=? [ F<=3 "l0" ]', initial="robust").error


def _open_loop_optimum(Ts, goal, b, k, maximize):
    """Exact optimum of P(F<=k goal) from belief b when observations say nothing: the best of all A^k
    action sequences (brute force)."""
    best = None
    for seq in itertools.product(range(len(Ts)), repeat=k):
        v = goal.astype(float)
        for a in reversed(seq):
            v = np.where(goal, 1.0, Ts[a] @ v)
        x = float(b @ v)
        best = x if best is None else (max(best, x) if maximize else min(best, x))
    return best


@pytest.mark.parametrize("seed", range(3))
def test_robust_initial_belief_on_a_pomdp_with_actions_is_sound(seed):
    """Two actions, uninformative observations (the open-loop optimum is the POMDP's): the robust bracket
    holds the exact optimum at every belief of the confidence set (its fill vertices and random points)."""
    rng = np.random.default_rng(seed)
    S, k = 3, 4
    Ts = [rng.dirichlet(np.ones(S), size=S) for _ in range(2)]
    counts = np.array([2, 1, 1])
    obs = ObservationModel(lags=np.zeros((S, 0, 1, 1)), offsets=np.zeros((S, 1)), covs=np.ones((S, 1, 1)))
    goal = np.array([False, False, True])
    m = VarPomdp(states=("m0", "m1", "m2"), actions=("a", "b"), transitions=tuple(sp.csr_array(T) for T in Ts),
                 labels={"goal": goal}, initial_belief=counts / 4, observations=obs,
                 metadata={"initial_counts": counts.tolist()})
    lo, hi = confidence_set(counts, 0.01)
    beliefs = [counts / 4]
    for _ in range(200):                      # points of the set: Dirichlet draws inside the box
        b = rng.dirichlet(np.ones(S))
        if np.all((lo <= b) & (b <= hi)):
            beliefs.append(b)
    for maximize, formula in ((True, f'Pmax=? [ F<={k} "goal" ]'), (False, f'Pmin=? [ F<={k} "goal" ]')):
        r = check(m, formula, initial="robust")
        assert r.method == "robust-initial-bounds" and r.confidence == pytest.approx(0.99)
        for b in beliefs:
            assert r.lower <= _open_loop_optimum(Ts, goal, b, k, maximize) <= r.upper


def test_the_models_own_b0_is_an_estimate_only_on_a_learned_model(random_mdp):
    """A b0 a file writes down (hand-written, DRN) is given; a learned model's is an estimate, and
    results say what they are conditional on only then."""
    m = random_mdp(np.random.default_rng(3), 4, 2)
    r = check(m, 'Pmax=? [ F<=3 "l0" ]')
    assert r.details["initial"] == {"kind": "given"} and not any("initial belief" in n for n in r.notes)
    learned = VarPomdp(states=m.states, actions=m.actions, transitions=m.transitions, labels=m.labels,
                       initial_belief=m.initial_belief, metadata={"initial_belief": "from 4 series"})
    r = check(learned, 'Pmax=? [ F<=3 "l0" ]')
    assert r.details["initial"] == {"kind": "estimate"} and not any("initial belief" in n for n in r.notes)
