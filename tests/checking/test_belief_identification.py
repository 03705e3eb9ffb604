"""A belief sent to an existing node of the belief search is bounded by that node's value, never
equated with it (docs/pomdp-engine.md#the-belief-mdp-as-a-total-reward): beliefs that agree to
12 decimals still have different futures (the issue-19 model gives one of them mass 4e-13 on a
state the other cannot reach).  Unbounded nodes use ``phi`` / ``kappa``; bounded nodes merge
beliefs within a rounding quantum and pay the Lipschitz gap on both sides."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from pctl_varpomdp.checking.discrete import search
from pctl_varpomdp.checking.discrete.search import identify, lipschitz_gap
from pctl_varpomdp.checking.partition import until_partition
from tests.checking.pomdp_models import discrete_pomdp
from tests.oracles.dpomdp_tree import optimal_value, random_pomdp

F = lambda v: [Fraction(float(x)) for x in v]        # noqa: E731  (exact check of a float claim)


def _dot(a, b):
    return sum(x * y for x, y in zip(F(a), F(b)))


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), size=st.integers(2, 6), scale=st.sampled_from([1e-13, 4e-13, 1e-12, 1e-9]))
def test_identification_bounds_every_linear_value(seed, size, scale):
    rng = np.random.default_rng(seed)
    rep = rng.dirichlet(np.ones(size))
    b = rep + scale * rng.standard_normal(size)
    b = np.abs(b) / np.abs(b).sum()
    corners = rng.uniform(0.5, 1.0, size)                  # an upper bound of the value at each state
    phi, kappa = identify(b, rep, corners)
    for alpha in (rng.uniform(0, 1, size) * corners, corners, np.zeros(size), np.eye(size)[0] * corners[0]):
        vb, vrep = _dot(alpha, b), _dot(alpha, rep)
        assert Fraction(phi) * vrep <= vb + Fraction(1, 10**15)
        assert vb <= Fraction(phi) * vrep + Fraction(kappa) + Fraction(1, 10**15)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), size=st.integers(1, 8), scale=st.sampled_from([1e-15, 1e-9, 1e-3, 0.3]))
def test_lipschitz_gap_bounds_every_value_in_exact_arithmetic(seed, size, scale):
    """|alpha . b - alpha . rep| <= delta for alpha in [0, 1]^S, so for maxima and minima of such."""
    rng = np.random.default_rng(seed)
    rep = rng.dirichlet(np.ones(size))
    b = np.abs(rep + scale * rng.standard_normal(size))
    b = b / b.sum() * (1.0 + 1e-16 * rng.standard_normal())      # sums off 1 by rounding, as beliefs are
    delta = Fraction(lipschitz_gap(b, rep))
    for alpha in [rng.uniform(0, 1, size) for _ in range(4)] + [(b > rep).astype(float), (b < rep).astype(float)]:
        assert abs(_dot(alpha, b) - _dot(alpha, rep)) <= delta


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), S=st.integers(3, 4), A=st.integers(1, 2), k=st.integers(2, 6),
       maximize=st.booleans(), quantum=st.sampled_from([0.05, 0.2]))
def test_coarse_bounded_merging_keeps_the_brute_force_value_inside(seed, S, A, k, maximize, quantum):
    """With a coarse merge quantum many different beliefs share a node; the Lipschitz gaps on
    the edges keep the bracket around the exact optimum (without them it misses it)."""
    T, O, en, b0, yes, no = random_pomdp(seed, S, A)
    model = discrete_pomdp(T, O, en, b0, yes, no)
    part = until_partition(model, ~no, yes, k, maximize=maximize)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(search, "MERGE_QUANTUM", quantum)
        r = search.BeliefSearch(model, part, k, search.Budget(time_limit=2.0), maximize).run()
    want = optimal_value(T.tolist(), O.tolist(), en.tolist(), b0.tolist(), yes.tolist(), no.tolist(), k, maximize)
    assert r.lower - 1e-9 <= want <= r.upper + 1e-9


def _deterministic(seed: int, S: int, A: int):
    """A random POMDP whose observation is a function of the state (the staged and controller
    plans need that), the goal state observed apart."""
    T, _, en, b0, yes, no = random_pomdp(seed, S, A)
    obs = np.random.default_rng(seed).integers(0, 2, S)
    obs[yes] = 2
    en = np.ones_like(en)                     # states sharing an observation share their actions
    return T, np.eye(3)[obs], en, b0, yes, no


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), S=st.integers(3, 4), A=st.integers(1, 2), k=st.integers(1, 4),
       maximize=st.booleans())
def test_staged_and_controller_plans_are_worth_at_most_the_optimum(seed, S, A, k, maximize):
    """Every stage vector of the staged policy and the unbounded search's controller (played for k
    steps for Pmax) are values of real plans: at b0 below the brute-force k-step Pmax, above Pmin."""
    T, O, en, b0, yes, no = _deterministic(seed, S, A)
    model = discrete_pomdp(T, O, en, b0, yes, no)
    args = (T.tolist(), O.tolist(), en.tolist(), b0.tolist(), yes.tolist(), no.tolist())
    part = until_partition(model, ~no, yes, k, maximize=maximize)
    s = search.BeliefSearch(model, part, k, search.Budget(time_limit=1.0), maximize)
    sign = 1.0 if maximize else -1.0
    g = s.explored()
    for v, pid in zip(g.alphas, g.alpha_ids):
        if g.origins[pid][0] == "staged":       # ("staged", pi, t): t steps of the staged policy
            t = int(g.origins[pid][2])
            assert sign * float(b0 @ np.where(yes, 1.0, v)) <= sign * optimal_value(*args, t, maximize) + 1e-9
    # the unbounded search on the k-step partition (no Prob1 states in yes), as the checker runs it
    u = search.BeliefSearch(model, part, None, search.Budget(time_limit=0.5), maximize)
    u.run()
    if maximize:
        held = u.controller_bound(k, float("inf"))
        assert held is None or held <= optimal_value(*args, k, True) + 1e-9
    else:            # a controller's unbounded value lies above every k-step Pmin
        held = u.controller_bound(None, float("inf"))
        assert held is None or held >= optimal_value(*args, k, False) - 1e-9
