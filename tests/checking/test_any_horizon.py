"""Bounded horizons of any length on VAR POMDPs (checking/pomdp.py, docs/semantics.md#certified-bounds).

Past ``MAX_PLANNING_HORIZON`` every side is computed for a prefix r in a form that bounds every horizon
>= r (the value is monotone in k), so all such horizons get one bracket at a cost independent of k;
the oracles are the open-loop optimum on uninformative observations (the POMDP value there) at a
short horizon and the fully observable value, which bracket the long-horizon value.
"""

from pathlib import Path

import numpy as np
import pytest

from pctl_varpomdp import check, load_model
from pctl_varpomdp.checking.options import CheckOptions
from pctl_varpomdp.checking.pomdp import MAX_PLANNING_HORIZON, bound_until_pomdp
from pctl_varpomdp.model.varpomdp import ObservationModel

from .test_pbvi_bounds import brute_force_open_loop, make_model, mdp_value, random_transitions, reach_part

SPECS = Path(__file__).resolve().parents[2] / "specs"
LONG = (MAX_PLANNING_HORIZON + 44, 10**6, 10**9, 10**15)
# what a note may say of the fully observable side: one description per result
FULLY_OBSERVABLE_CLAIMS = ("truncated iteration", "exact for", "unbounded MDP value", "unbounded fully observable",
                           "fully observable value for")


def blind_model(seed: int):
    """Uninformative observations: observation-based policies are open-loop sequences."""
    rng = np.random.default_rng(seed)
    s, a, n = 4, 2, 2
    goal = np.arange(s) == s - 1
    T = random_transitions(rng, a, s, s - 1)
    shared = ObservationModel(np.broadcast_to(0.5 * np.eye(n), (s, 1, n, n)), np.ones((s, n)),
                              np.broadcast_to(np.eye(n), (s, n, n)))
    b0 = np.array(rng.dirichlet(np.ones(s - 1)).tolist() + [0.0])
    return make_model(T, shared, b0, goal), T, b0, goal


def constant_action_limit(T, b0, goal, a: int) -> float:
    """Unbounded reachability of always playing action ``a`` (>= its value at every horizon)."""
    maybe = ~goal
    Q = T[a][np.ix_(maybe, maybe)]
    v = np.linalg.solve(np.eye(maybe.sum()) - Q, T[a][np.ix_(maybe, goal)].sum(axis=1))
    return float(b0[maybe] @ v)


def fully_observable_claims(notes) -> list[str]:
    return [n for n in notes if any(c in n for c in FULLY_OBSERVABLE_CLAIMS)]


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("maximize", [True, False])
def test_every_long_horizon_gets_one_sound_bracket(seed, maximize):
    model, T, b0, goal = blind_model(seed)
    opts = CheckOptions().with_(exact_only=True)
    results = [bound_until_pomdp(model, reach_part(model, k, maximize), k, maximize=maximize, options=opts,
                                 rng=np.random.default_rng(0)) for k in LONG]
    first = results[0]
    for r in results[1:]:
        assert (r.bracket.lower, r.bracket.upper) == (first.bracket.lower, first.bracket.upper)
        assert r.horizon_used == first.horizon_used <= MAX_PLANNING_HORIZON
    lo, hi = first.bracket.lower, first.bracket.upper
    if maximize:
        # value(k) >= value(6) = open-loop optimum at 6; value(k) <= the fully observable unbounded value
        assert hi >= brute_force_open_loop(T, b0, goal, 6, True) - 1e-12
        assert lo <= mdp_value(T, b0, goal, 5000, True) + 1e-12
    else:
        # value(k) >= the fully observable minimum at k >= at 2000 steps; <= any constant action's limit
        assert hi >= mdp_value(T, b0, goal, 2000, False) - 1e-9
        assert lo <= min(constant_action_limit(T, b0, goal, a) for a in range(T.shape[0])) + 1e-12
    assert lo <= hi


@pytest.mark.parametrize("maximize", [True, False])
@pytest.mark.parametrize("k", [3, MAX_PLANNING_HORIZON, MAX_PLANNING_HORIZON + 1, 10**9])
def test_notes_never_contradict(k, maximize):
    """One description of the fully observable side per result, and it names the horizon it is for."""
    model, *_ = blind_model(0)
    opts = CheckOptions().with_(belief_points=8, samples=16, episodes=200)
    r = bound_until_pomdp(model, reach_part(model, k, maximize), k, maximize=maximize, options=opts,
                          rng=np.random.default_rng(0))
    claims = fully_observable_claims(r.notes)
    assert len(claims) <= 1, claims
    if k > MAX_PLANNING_HORIZON:
        assert len(claims) == 1 and f"horizon {k}:" in claims[0]
        assert f"{r.horizon_used} steps" in claims[0]
        assert "exact for" not in claims[0] and "truncated" not in claims[0]


def test_long_horizon_of_a_converging_model_plans_for_a_short_prefix():
    """A model whose fully observable value converges fast plans for a ladder rung, not the limit."""
    model, *_ = blind_model(1)
    r = bound_until_pomdp(model, reach_part(model, 10**9, True), 10**9, maximize=True,
                          options=CheckOptions().with_(exact_only=True), rng=np.random.default_rng(0))
    assert r.horizon_used < MAX_PLANNING_HORIZON
    assert any("has converged by" in n for n in r.notes)


def interval_trap_model(seed: int, width: float):
    """Uninformative observations, an absorbing goal (state 4) and trap (state 3), and transition
    intervals of +-width around the point rows (absorbing rows exact)."""
    import scipy.sparse as sp

    from pctl_varpomdp.model.varpomdp import VarPomdp

    rng = np.random.default_rng(seed)
    s, a, n = 5, 2, 2
    T = rng.dirichlet(np.ones(s), size=(a, s))
    T[:, 3:, :] = 0
    T[:, 3, 3] = T[:, 4, 4] = 1
    lo, hi = np.clip(T - width, 0, 1), np.clip(T + width, 0, 1)
    lo[:, 3:], hi[:, 3:] = T[:, 3:], T[:, 3:]
    goal = np.arange(s) == 4
    shared = ObservationModel(np.broadcast_to(0.5 * np.eye(n), (s, 1, n, n)), np.ones((s, n)),
                              np.broadcast_to(np.eye(n), (s, n, n)))
    b0 = np.array([1.0, 0, 0, 0, 0])

    def csr(arr):  # the point model's pattern, zero bounds stored
        return tuple(sp.csr_array((x[T[i] > 0], np.nonzero(T[i] > 0)), shape=x.shape) for i, x in enumerate(arr))

    model = VarPomdp(tuple(f"s{i}" for i in range(s)), ("a0", "a1"), csr(T), {"goal": goal}, b0, shared,
                     np.zeros((1, n)), csr(lo), csr(hi))
    return model, T, lo, hi, b0, goal


def constant_action_value(T, b0, goal, a: int, steps: int) -> float:
    """P(goal within ``steps``) of always playing ``a``: a lower bound for every longer horizon."""
    v = goal.astype(float)
    for _ in range(steps):
        v = np.where(goal, 1.0, T[a] @ v)
    return float(b0 @ v)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_long_horizon_upper_holds_for_every_model_in_the_intervals(seed):
    """p_max's upper bound must exceed the value of each model inside the intervals, here the rows
    pushed towards the goal (as far as the intervals allow), under a constant action."""
    model, T, lo, hi, b0, goal = interval_trap_model(seed, 0.15)
    r = bound_until_pomdp(model, reach_part(model, 10**9, True), 10**9, maximize=True,
                          options=CheckOptions().with_(exact_only=True), rng=np.random.default_rng(0))
    towards = T.copy()
    for act in range(T.shape[0]):  # move mass from the trap to the goal within the bounds, rows stay sums of 1
        for s in range(3):
            move = min(T[act, s, 3] - lo[act, s, 3], hi[act, s, 4] - T[act, s, 4])
            towards[act, s, 3] -= move
            towards[act, s, 4] += move
    best = max(constant_action_value(towards, b0, goal, act, 2000) for act in range(T.shape[0]))
    assert r.bracket.upper >= best - 1e-9


@pytest.mark.parametrize("optimum", ["min", "max"])
def test_a_long_g_is_described_through_its_negation(optimum):
    """G<=k is 1 - P(true U<=k !phi): its value shrinks with k, and its note says so and words each
    side as the complement of the until's (the F of the same until keeps the until's wording)."""
    model = load_model(SPECS / "paper-example-3d.json")
    g = check(model, f'P{optimum}=? [ G<=1000000000 !"Fail" ]', exact_only=True)
    f = check(model, f'P{"max" if optimum == "min" else "min"}=? [ F<=1000000000 "Fail" ]', exact_only=True)
    (g_note,) = [n for n in g.notes if n.startswith("horizon 1000000000:")]
    (f_note,) = [n for n in f.notes if n.startswith("horizon 1000000000:")]
    assert "only shrinks with the horizon" in g_note and "only grows" not in g_note
    assert "the until's" in g_note and "P(yes within" not in g_note
    assert "only grows with the horizon" in f_note and "the until's" not in f_note
    assert (g.lower, g.upper) == pytest.approx((1 - f.upper, 1 - f.lower))
