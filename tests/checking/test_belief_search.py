"""The belief search of checking/discrete/search.py (docs/pomdp-engine.md): sound brackets against
brute-force oracles on tiny POMDPs, the Freudenthal triangulation, the chain lower bound, budgets,
and two of Storm's benchmark models (tests/checking/bench_models/README.md)."""

import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, example, given, settings, strategies as st

from pctl_varpomdp import check
from pctl_varpomdp.checking.discrete import grid, product, search
from pctl_varpomdp.checking.partition import until_partition
from pctl_varpomdp import load_model
from pctl_varpomdp.model import VarPomdp
from tests.checking.pomdp_models import discrete_pomdp
from tests.oracles.dpomdp_tree import optimal_value, random_pomdp

MODELS = Path(__file__).parent / "bench_models"


def _search(model, horizon, maximize=True, seconds=2.0):
    part = until_partition(model, ~model.labels["bad"], model.labels["goal"], horizon, maximize=maximize)
    return search.BeliefSearch(model, part, horizon, search.Budget(time_limit=seconds), maximize).run()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), S=st.integers(2, 4), A=st.integers(1, 2), k=st.integers(0, 4),
       goal_action=st.booleans(), maximize=st.booleans())
def test_bounded_bracket_contains_the_brute_force_value(seed, S, A, k, goal_action, maximize):
    T, O, en, b0, yes, no = random_pomdp(seed, S, A, goal_action=goal_action)
    r = _search(discrete_pomdp(T, O, en, b0, yes, no), k, maximize)
    want = optimal_value(T.tolist(), O.tolist(), en.tolist(), b0.tolist(), yes.tolist(), no.tolist(), k, maximize)
    assert r.lower - 1e-9 <= want <= r.upper + 1e-9
    assert r.upper - r.lower < 1e-6      # tiny belief trees are explored completely


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), S=st.integers(2, 4), A=st.integers(1, 2), goal_action=st.booleans(),
       maximize=st.booleans())
def test_unbounded_bracket_between_bounded_oracles(seed, S, A, goal_action, maximize):
    """P(reach by K) <= P(reach ever) <= P(not caught in no by K), for either optimum."""
    K = 5
    T, O, en, b0, yes, no = random_pomdp(seed, S, A, goal_action=goal_action)
    r = _search(discrete_pomdp(T, O, en, b0, yes, no), None, maximize)
    args = (T.tolist(), O.tolist(), en.tolist(), b0.tolist())
    reach_k = optimal_value(*args, yes.tolist(), no.tolist(), K, maximize)
    not_no_k = 1.0 - optimal_value(*args, no.tolist(), yes.tolist(), K, not maximize)
    assert r.upper >= reach_k - 1e-9
    assert r.lower <= not_no_k + 1e-9
    assert r.lower <= r.upper


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 10**6), d=st.integers(1, 7), M=st.integers(1, 20))
def test_freudenthal_vertices_rebuild_the_belief(seed, d, M):
    p = np.random.default_rng(seed).dirichlet(np.ones(d) * 0.5)
    counts, w = grid.freudenthal(p, M)
    assert (counts >= 0).all() and (counts.sum(1) == M).all()
    assert (w > 0).all() and abs(w.sum() - 1.0) < 1e-12
    np.testing.assert_allclose(w @ counts / M, p, atol=1e-12)
    assert len({row.tobytes() for row in counts}) == counts.shape[0]


def test_chain_lower_bound_is_below_the_exact_value():
    rng = np.random.default_rng(3)
    for _ in range(10):
        S = 12
        P = rng.dirichlet(np.ones(S), size=S) * (rng.random((S, S)) < 0.4)
        P[np.arange(S), np.arange(S)] += 0.05
        P /= P.sum(1, keepdims=True)
        yes = np.zeros(S, bool)
        yes[0] = True
        maybe = ~yes
        P[0] = np.eye(S)[0]
        exact = yes.astype(float)
        for _ in range(20000):
            exact = np.where(yes, 1.0, P @ exact)
        v = product.chain_reach(sp.csr_array(P), yes, maybe)
        assert v is not None
        assert (v <= exact + 1e-15).all() and np.abs(v - exact).max() < 1e-6


def test_time_limit_gives_a_sound_bracket_at_once():
    model = load_model(MODELS / "crypt3.drn")
    full = check(model, 'Pmax=? [ F "goal" ]')
    rushed = check(model, 'Pmax=? [ F "goal" ]', time_limit=1e-3)
    assert rushed.lower <= full.lower + 1e-9 and full.upper <= rushed.upper + 1e-9


@pytest.mark.parametrize("name, formula, value", [
    # values of Storm 2.0 (belief exploration, exact: the unfolding completes) on the same files
    ("crypt3.drn", 'Pmax=? [ F "goal" ]', 1 / 2),
    ("crypt3.drn", 'Pmin=? [ F "goal" ]', 1 / 2),
    ("4x4grid-avoid.drn", 'Pmax=? [ !"bad" U "goal" ]', 13 / 14),
])
def test_benchmark_models_are_exact(name, formula, value):
    res = check(load_model(MODELS / name), formula)
    assert res.error is None, res.error
    assert res.lower <= value <= res.upper
    assert res.upper - res.lower <= 1e-6


def test_any_horizon_brackets_agree_with_the_unbounded_value():
    model = load_model(MODELS / "4x4grid-avoid.drn")
    far = check(model, 'Pmax=? [ !"bad" U<=1000000000 "goal" ]')
    ever = check(model, 'Pmax=? [ !"bad" U "goal" ]')
    near = check(model, 'Pmax=? [ !"bad" U<=8 "goal" ]')
    # (the checker widens a bounded bracket by the horizon times the rows' rounding, capped: 2e-6 here)
    assert far.upper - far.lower <= 1e-5
    assert abs(far.lower - ever.lower) <= 1e-5
    assert near.upper <= far.upper + 1e-12


def test_ctrl_c_returns_the_bracket_reached_so_far(monkeypatch):
    """checking/interrupt.py: the running property comes back marked interrupted with the search's
    last offered bracket, which holds the value."""
    from pctl_varpomdp.checking.interrupt import CheckInterrupted

    model = load_model(MODELS / "crypt3.drn")
    real = search.BeliefSearch.solve

    def solve(self, *args, **kwargs):
        real(self, *args, **kwargs)          # offers its bracket, then the user presses Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(search.BeliefSearch, "solve", solve)
    with pytest.raises(CheckInterrupted) as stop:
        check(model, 'Pmax=? [ F "goal" ]')
    res = stop.value.results[-1]
    assert res.interrupted
    assert res.lower <= 0.5 <= res.upper
    assert any("belief search interrupted" in n for n in res.notes)


@pytest.mark.parametrize("flag, value, says", [
    ("--time-limit", "-1", "time_limit must be a positive finite number"),
    ("--memory-limit", "0", "memory_limit must be a positive finite number"),
    ("--target-width", "2", "target_width must lie strictly between 0 and 1"),
])
def test_cli_budget_flags_refuse_bad_values(run_cli, flag, value, says):
    out = run_cli("check", MODELS / "4x4grid-avoid.drn", 'Pmax=? [ F "goal" ]', flag, value, timeout=120)
    assert out.returncode == 2
    assert says in out.stderr and "Traceback" not in out.stderr


def test_cli_target_width_stops_early_with_a_note(run_cli):
    out = run_cli("check", MODELS / "crypt3.drn", 'Pmax=? [ F "goal" ]', "--target-width", "0.9", "--json",
                  timeout=120)
    assert out.returncode == 0, out.stderr
    prop = json.loads(out.stdout)["properties"][0]
    assert prop["lower"] <= 0.5 <= prop["upper"]
    assert prop["details"]["stopped"] == ["target width reached"]


def test_memory_limit_stops_with_a_wider_sound_bracket_and_a_note():
    model = load_model(MODELS / "crypt3.drn")
    full = check(model, 'Pmax=? [ F<=30 "goal" ]')
    tight = check(model, 'Pmax=? [ F<=30 "goal" ]', memory_limit=1)     # below this process's own size
    assert tight.error is None
    assert tight.lower <= full.lower + 1e-9 and full.upper <= tight.upper + 1e-9
    assert any("memory limit" in n for n in tight.notes)


MAZE = Path(__file__).parent / "storm_pomdp" / "maze_concise.drn"


def test_ctrl_c_before_the_first_graph_solve_returns_the_trials_bracket(monkeypatch):
    """The root bracket is offered after every trial, not only by a graph solve (which can come
    late: after the memoryless ascent and the first grid phase)."""
    from pctl_varpomdp.checking.interrupt import CheckInterrupted

    def solve(self, *args, **kwargs):
        raise KeyboardInterrupt              # Ctrl-C before any graph solve has run

    monkeypatch.setattr(search.BeliefSearch, "solve", solve)
    with pytest.raises(CheckInterrupted) as stop:
        check(load_model(MAZE), 'Pmax=? [ !"bad" U "goal" ]', time_limit=20)
    res = stop.value.results[-1]
    assert res.interrupted
    assert res.lower <= 0.914883 <= res.upper        # the converged value (Storm: 0.9148837)
    assert res.upper - res.lower < 0.1


def test_sigint_mid_search_prints_the_bracket_so_far(run_cli):
    p = run_cli.start("check", MAZE, 'Pmax=? [ !"bad" U<=100 "goal" ]', "--time-limit", "60", "--json", "--quiet")
    time.sleep(4.0)
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 130
    prop = json.loads(out)["properties"][0]
    assert prop["interrupted"]
    assert prop["upper"] - prop["lower"] < 0.5


def test_target_width_only_stops_the_search():
    """A target width must not change how the search refines (it once made the trials shallow:
    5 alpha vectors and width 0.016 at the time limit on this model, which converges without it)."""
    model = load_model(MAZE)
    part = until_partition(model, ~model.labels["bad"], model.labels["goal"], None, maximize=True)
    runs = {w: search.BeliefSearch(model, part, None, search.Budget(time_limit=6.0, target_width=w)).run()
            for w in (0.0, 0.01)}
    plain, wide = runs[0.0], runs[0.01]
    assert plain.upper - plain.lower <= 0.01          # the default run gets there within the budget
    assert wide.stopped == "target width reached"
    assert wide.upper - wide.lower <= 0.01
    assert wide.seconds <= plain.seconds
    assert wide.lower - 1e-9 <= plain.upper and plain.lower - 1e-9 <= wide.upper


@pytest.mark.parametrize("quantity", ["Pmax", "Pmin"])
def test_estimate_is_the_plan_side_not_the_midpoint(quantity):
    """docs/guarantees.md: ``estimate`` is the value of the best policy found, here the certified
    value of the best plan (the lower side of Pmax, the upper side of Pmin)."""
    res = check(load_model(MAZE), f'{quantity}=? [ !"bad" U<=100 "goal" ]', time_limit=0.05)
    assert res.upper - res.lower > 1e-6              # not converged: the midpoint would differ
    assert res.estimate == (res.lower if quantity == "Pmax" else res.upper)


def test_pmin_seeded_with_a_plan_that_surely_avoids():
    """Waiting keeps the hidden state in {s0, s1} forever, but the beliefs never repeat, so no
    explored graph closes: only the sure-avoidance plan (search._sure_avoidance) certifies Pmin = 0."""
    T = np.zeros((2, 3, 3))
    T[0, 0, :2], T[0, 1, :2], T[0, 2, 2] = (0.5, 0.5), (0.1, 0.9), 1.0      # wait
    T[1, :, 2] = 1.0                                                           # go: reach the goal
    O = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    en = np.ones((3, 2), bool)
    yes, no = np.array([False, False, True]), np.zeros(3, bool)
    model = discrete_pomdp(T, O, en, np.array([0.3, 0.7, 0.0]), yes, no)
    r = _search(model, None, maximize=False, seconds=1.0)
    assert r.lower <= 0.0 <= r.upper <= 1e-9
    res = check(model, 'Pmax=? [ G !"goal" ]', time_limit=1.0)
    assert res.lower >= 1.0 - 1e-9 and res.estimate == res.lower


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 10**6), d=st.integers(1, 7), M=st.sampled_from([1, 2, 3, 4, 8, 64]),
       tiny=st.booleans())
def test_exact_freudenthal_weights_rebuild_the_float_belief_exactly(seed, d, M, tiny):
    """The grid MDP's weights: sum_j w_j g_j equals the float belief in exact arithmetic, up to the
    rounding of each weight alone (the grid's end components are then those of the exact MDP)."""
    from fractions import Fraction

    rng = np.random.default_rng(seed)
    p = rng.dirichlet(np.ones(d) * 0.5)
    if tiny:
        p[0] *= 1e-13                                    # an entry far below the others' rounding
    p = p[p > 0]
    counts, w = grid.freudenthal_exact(p, M)
    assert (counts >= 0).all() and (counts.sum(1) == M).all() and (w > 0).all()
    for i in range(p.size):
        rebuilt = sum(Fraction(float(x)) * int(c) for x, c in zip(w, counts[:, i])) / M
        assert abs(rebuilt - Fraction(float(p[i]))) <= Fraction(float(p[i])) * Fraction(2, 2**53) * counts.shape[0]


@pytest.mark.parametrize("path, left, resolution, storm_grid, storm_lower", [
    # Storm 2.0's discretisation and unfolding (tests/checking/storm_pomdp/reference.json,
    # benchmarks/storm_pomdp_suite.json)
    (Path(__file__).parent / "storm_pomdp" / "maze_concise.drn", "bad", 8, 0.9148833536910352, 0.9148524518154099),
    (MODELS / "refuel06.drn", "notbad", 2, 0.7843000133720165, 0.67219),
])
def test_grid_closes_belief_loops_as_storm_discretisation(path, left, resolution, storm_grid, storm_lower):
    """Both models have belief loops; the grid falls on Storm's discretisation bound instead of
    staying at 1 (refuel06 did when rounding leaks of 1e-16 broke the grid's end components)."""
    model = load_model(path)
    keep = model.labels[left] if left == "notbad" else ~model.labels[left]
    part = until_partition(model, keep, model.labels["goal"], None, maximize=True)
    s = search.BeliefSearch(model, part, None, search.Budget(time_limit=10.0), True)
    g = grid.GridUpper(s.m, s.corner, resolution)
    g.build(float("inf"), 10**5)
    assert g.complete
    assert g.root == pytest.approx(storm_grid, abs=1e-7)
    assert g.root >= storm_lower


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), S=st.integers(2, 4), A=st.integers(1, 2), goal_action=st.booleans())
@example(seed=25, S=4, A=2, goal_action=False)      # resolution 3 the least, below 2 and 4
def test_least_of_several_grids_bounds_the_value(seed, S, A, goal_action):
    """The search bounds a node by the least of its grids (resolutions 2, 3 and 4 here): at most
    each grid's bound, and above the value, itself above the brute-force K-step value (a blind
    model, so the oracle's first observation tells nothing and its value is the belief's)."""
    K = 6
    T, O, en, b0, yes, no = random_pomdp(seed, S, A, Z=1, sparse_obs=False, goal_action=goal_action)
    model = discrete_pomdp(T, O, en, b0, yes, no)
    part = until_partition(model, ~no, yes, None, maximize=True)
    s = search.BeliefSearch(model, part, None, search.Budget(time_limit=2.0), True)
    s.grids = [grid.GridUpper(s.m, s.corner, M) for M in (2, 3, 4)]
    for g in s.grids:
        g.build(float("inf"), 10**5)
        assert g.complete
    maybe = np.flatnonzero(part.maybe)
    rng = np.random.default_rng(seed)
    for _ in range(6 if maybe.size else 0):
        idx = maybe
        p = rng.dirichlet(np.ones(idx.size))
        both = s._grid_bound(idx, p)
        each = [g.bound(idx, p) for g in s.grids]
        assert both == min(each)
        b = np.zeros(S)
        b[idx] = p
        want = optimal_value(T.tolist(), O.tolist(), en.tolist(), b.tolist(), yes.tolist(), no.tolist(), K)
        assert both >= want - 1e-9


def test_unbounded_search_adopts_only_the_complete_grids_of_a_bounded_one():
    """refuel06 ``U<=100``: the k-step search's complete grid bounds the unbounded search of the same
    partition (the cap of discrete_pomdp's bounded path); an incomplete one is not taken (its frontier
    holds the k-step corner values, below the unbounded ones).  The capped search stays above the
    exact ``U<=100`` value (docs/pomdp-engine.md) and at or below the grid's root from the start."""
    model = load_model(MODELS / "refuel06.drn")
    part = until_partition(model, model.labels["notbad"], model.labels["goal"], 100, maximize=True)
    k_step = search.BeliefSearch(model, part, 100, search.Budget(time_limit=5.0), True)
    full, cut = grid.GridUpper(k_step.m, k_step.corner, 2), grid.GridUpper(k_step.m, k_step.corner, 4)
    full.build(float("inf"), 10**5)
    cut.build(float("inf"), 50)
    assert full.complete and not cut.complete
    k_step.grids = [full, cut]
    # a budget too short for any search (its corner value at the root is 0.981): the grid's root, 0.7843
    up = search.BeliefSearch(model, part, None, search.Budget(time_limit=0.01), True)
    up.adopt_grids(k_step)
    assert up.grids == [full] and up.grid_resolution == 2
    r = up.run()
    assert 0.61350154 - 1e-6 <= r.upper <= full.root + 1e-12


def _drifting_wait_model() -> VarPomdp:
    """Waiting keeps the state in {s0, s1} (never reaching the goal), the belief drifting to a fixed
    point without ever repeating exactly; going reaches the goal.  Pmin = 0."""
    T = np.zeros((2, 3, 3))
    T[0, 0, :2], T[0, 1, :2], T[0, 2, 2] = (0.5, 0.5), (0.1, 0.9), 1.0
    T[1, :, 2] = 1.0
    O = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    return discrete_pomdp(T, O, np.ones((3, 2), bool), np.array([0.3, 0.7, 0.0]),
                  np.array([False, False, True]), np.zeros(3, bool))


def test_pmin_keeps_a_memoryless_policy_that_never_reaches_the_goal(monkeypatch):
    """Its vector is 0 on the undecided states: useless for Pmax, the best there is for Pmin."""
    monkeypatch.setattr(search.BeliefSearch, "_sure_avoidance", lambda self: None)
    model = _drifting_wait_model()
    part = until_partition(model, ~model.labels["bad"], model.labels["goal"], None, maximize=False)
    s = search.BeliefSearch(model, part, None, search.Budget(time_limit=1.0), maximize=False)
    assert s.U.data[0] <= 1e-12            # before any trial: the always-wait vector at the root


def test_controller_closes_belief_loops_that_merging_leaves_leaky(monkeypatch):
    """Without plan vectors the graph alone closes the drifting loop only through merges of beliefs
    equal to 12 decimals, each with a leak, so its solve stays at 1; the graph's controller played on
    the model never reaches the goal (BeliefSearch.controller_bound), and its value 0 is the bound."""
    monkeypatch.setattr(search.BeliefSearch, "_sure_avoidance", lambda self: None)
    monkeypatch.setattr(search.BeliefSearch, "_memoryless", lambda self: setattr(self, "choice", None))
    monkeypatch.setattr(search.BeliefSearch, "staged", None, raising=False)
    r = _search(_drifting_wait_model(), None, maximize=False, seconds=1.0)
    assert r.lower <= 0.0 <= r.upper <= 1e-9


def test_controller_bound_for_a_horizon_is_sound_and_past_convergence_tight():
    """maze-concise, Pmax U<=k: the unbounded search's controller played for k steps lies below the
    k-step value (k = 5: below the 5-step search's upper bound) and, for k far past convergence,
    within 1e-3 of the unbounded bracket (review M6: 0.11 wide at 10^9 steps before)."""
    model = load_model(Path(__file__).parent / "storm_pomdp" / "maze_concise.drn")
    part = until_partition(model, ~model.labels["bad"], model.labels["goal"], None, maximize=True)
    s = search.BeliefSearch(model, part, None, search.Budget(time_limit=5.0), True)
    r = s.run()
    far, near = s.controller_bound(10**9, float("inf")), s.controller_bound(5, float("inf"))
    assert near <= _search(model, 5, seconds=3.0).upper + 1e-9
    assert r.upper - 2e-3 <= far <= r.upper + 1e-9


def test_a_wide_bounded_search_hands_its_last_quarter_to_the_unbounded_one(monkeypatch):
    """U<=k past the fully observable convergence ending wider than discrete_pomdp.WIDE (both
    forced here) runs the unbounded search with the rest of the budget; its upper bound caps the
    k-step one (V_k <= V), and the capped bracket still holds the k-step value (a long run of the
    k-step search alone)."""
    from pctl_varpomdp.checking import discrete_pomdp

    model = load_model(Path(__file__).parent / "storm_pomdp" / "maze_concise.drn")
    formula = 'Pmax=? [ !"bad" U<=60 "goal" ]'
    reference = check(model, formula, time_limit=4.0)
    monkeypatch.setattr(discrete_pomdp, "WIDE", -1.0)
    monkeypatch.setattr(search.BeliefSearch, "horizon_converged", lambda self, tol: True)
    capped = check(model, formula, time_limit=0.4)
    ever = check(model, 'Pmax=? [ !"bad" U "goal" ]', time_limit=0.1)
    assert len(capped.details["stopped"]) == 2                     # both searches ran
    assert capped.lower <= reference.upper + 1e-12 and reference.lower <= capped.upper + 1e-12
    assert capped.upper <= max(ever.upper, reference.upper) + 1e-3


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), S=st.integers(2, 4), A=st.integers(1, 2), k=st.integers(1, 4),
       maximize=st.booleans())
def test_breadth_first_unfolding_alone_brackets_the_brute_force_value(seed, S, A, k, maximize):
    """The unfolding with cut-offs, without any trial: the explored k-step belief tree is complete, so
    its solve is exact (and sound whatever part of it was explored)."""
    T, O, en, b0, yes, no = random_pomdp(seed, S, A, goal_action=True)
    model = discrete_pomdp(T, O, en, b0, yes, no)
    part = until_partition(model, ~model.labels["bad"], model.labels["goal"], k, maximize=maximize)
    s = search.BeliefSearch(model, part, k, search.Budget(time_limit=5.0), maximize)
    s._unfold(time.monotonic() + 5.0, 2 ** 30)
    want = optimal_value(T.tolist(), O.tolist(), en.tolist(), b0.tolist(), yes.tolist(), no.tolist(), k, maximize)
    assert s.L.data[0] - 1e-9 <= want <= s.U.data[0] + 1e-9
    assert s.U.data[0] - s.L.data[0] < 1e-6


def test_breadth_first_unfolding_lifts_the_lower_side_of_refuel06():
    """refuel06 (Storm's bracket [0.6722, 0.7130]): the memoryless policies reach 0.472; three seconds
    of unfolding (measured: 0.487) explore plans beyond them, still below Storm's upper side."""
    model = load_model(MODELS / "refuel06.drn")
    part = until_partition(model, model.labels["notbad"], model.labels["goal"], None, maximize=True)
    s = search.BeliefSearch(model, part, None, search.Budget(time_limit=10.0), True)
    seeded = s.L.data[0]
    s._unfold(time.monotonic() + 3.0, 2 ** 30)
    assert s.unfolded > 0
    assert seeded + 0.01 < s.L.data[0] <= 0.7130
