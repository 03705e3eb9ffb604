"""Regression tests from the soundness review of pctl_varpomdp/checking/."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp

from pctl_varpomdp.checking import check, mdp
from pctl_varpomdp.checking.bracket import Bracket, verdict_and_delta
from pctl_varpomdp.checking.partition import until_partition
from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp


def _chain(observable: bool = True) -> VarPomdp:
    """One maybe state: stay 0.98, goal 0.005, fail 0.015; P(F goal) = 0.25 exactly, reached slowly."""
    T = np.array([[0.98, 0.005, 0.015], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    obs = None if observable else ObservationModel(np.zeros((3, 0, 1, 1)), np.array([[0.0], [1.0], [2.0]]),
                                                   np.ones((3, 1, 1)))
    return VarPomdp(("s", "g", "f"), ("go",), (sp.csr_array(T),), {"goal": np.array([False, True, False])},
                    np.array([1.0, 0.0, 0.0]), observations=obs)


def test_unbounded_value_next_to_the_threshold_is_not_misjudged():
    # The midpoint of a 1e-10 interval-iteration bracket came out as 0.25 + 2e-11 and was
    # reported as exact, and a rounding slack then decided P>=0.25.  The exact value of this
    # chain as written (float entries) is 0.005 / (1 - 0.98), a hair below 0.25.
    m = _chain()
    exact = Fraction(0.005) / (1 - Fraction(0.98))
    r = check(m, 'P=? [ F "goal" ]')
    assert Fraction(r.lower) <= exact <= Fraction(r.upper) and r.upper - r.lower < 4e-12
    for op in ("<=", "<", ">=", ">"):
        res = check(m, f'P{op}0.25 [ F "goal" ]')
        holds = {"<=": exact <= 0.25, "<": exact < 0.25, ">=": exact >= 0.25, ">": exact > 0.25}[op]
        assert res.verdict in ("unknown", "satisfied" if holds else "violated"), (op, res.verdict)
    assert check(m, 'P>0.2500001 [ F "goal" ]').verdict == "violated"
    assert check(m, 'P<=0.2500001 [ F "goal" ]').verdict == "satisfied"


def _bracket(lower, upper, lower_exact, upper_exact, **kw):
    return Bracket(lower, upper, lower, lower_exact, upper_exact, check_delta=0.01, **kw)


def test_confidence_is_one_when_the_exact_side_alone_decides():
    # statistical lower 0.7 is the reported side, but the exact (blind) 0.6 already exceeds 0.5
    br = _bracket(0.7, 0.8, False, True, exact_lower=0.6)
    assert verdict_and_delta("<=", 0.5, br) == ("violated", 0.0)
    assert verdict_and_delta("<=", 0.65, br) == ("violated", 0.01)  # only the statistical side decides
    assert verdict_and_delta("<=", 0.9, br) == ("satisfied", 0.0)   # decided by the exact upper
    assert verdict_and_delta(None, None, br) == (None, 0.01)         # a query with a statistical side
    assert verdict_and_delta("<=", 0.75, br) == ("unknown", 0.01)
    # after the G/W/R duality the exact sides swap with the bounds
    neg = br.complement()
    assert (neg.lower, neg.upper) == pytest.approx((0.2, 0.3))
    assert (neg.exact_lower, neg.exact_upper) == pytest.approx((0.2, 0.4))
    assert neg.lower_exact and not neg.upper_exact
    assert verdict_and_delta(">=", 0.5, neg) == ("violated", 0.0)
    assert verdict_and_delta(">=", 0.35, neg) == ("violated", 0.01)


def test_complement_flips_every_probability_in_the_details():
    from pctl_varpomdp.checking.pomdp import VarDetails
    d = VarDetails(policy_rate=0.75, policy_bound=0.7, blind_value=0.6, mdp_value=0.8, qmdp_value=None,
                   episodes=100, successes=75, robust_policy_bound=0.9, eps_obs=0.125, bounded_horizon=4).complement()
    assert d.policy_rate == pytest.approx(0.25) and d.policy_bound == pytest.approx(0.3)
    assert d.blind_value == pytest.approx(0.4) and d.mdp_value == pytest.approx(0.2)
    assert d.robust_policy_bound == pytest.approx(0.1)
    assert d.qmdp_value is None and d.successes == 25
    assert d.eps_obs == 0.125 and d.bounded_horizon == 4          # not probabilities of the until: kept
    assert d.complement() == VarDetails(policy_rate=0.75, policy_bound=0.7, blind_value=0.6, mdp_value=0.8,
                                        episodes=100, successes=75, robust_policy_bound=0.9, eps_obs=0.125,
                                        bounded_horizon=4)


def test_every_engine_details_field_that_is_a_probability_is_marked():
    """A details field whose name says it is a value, rate, bound or estimate of the until is marked
    for the complement (a new field cannot be forgotten)."""
    import dataclasses
    from pctl_varpomdp.checking.discrete_pomdp import SearchDetails
    from pctl_varpomdp.checking.pomdp import VarDetails
    for cls in (VarDetails, SearchDetails):
        for f in dataclasses.fields(cls):
            probability_like = f.name.endswith(("_value", "_rate", "_bound", "_estimate")) or f.name == "successes"
            assert ("complement" in f.metadata) == probability_like, (cls.__name__, f.name)


def _slow_pomdp() -> VarPomdp:
    """From a: action y reaches g with 0.0015 and f with 0.0005 per step (x is worse); p_max(F g) -> 0.75."""
    T1 = np.array([[0.999, 0.0005, 0.0005], [0, 1, 0], [0, 0, 1]])
    T2 = np.array([[0.998, 0.0015, 0.0005], [0, 1, 0], [0, 0, 1]])
    obs = ObservationModel(np.zeros((3, 0, 1, 1)), np.array([[0.0], [1.0], [2.0]]), np.ones((3, 1, 1)))
    return VarPomdp(("a", "g", "f"), ("x", "y"), (sp.csr_array(T1), sp.csr_array(T2)),
                    {"g": np.array([False, True, False])}, np.array([1.0, 0.0, 0.0]), observations=obs)


@pytest.mark.parametrize("formula, value", [
    ('Pmax=? [ F<=100000 "g" ]', 0.75),        # blind y forever is optimal: 0.75 (1 - 0.998^k)
    ('Pmin=? [ F<=100000 "g" ]', 0.5),         # blind x forever: 0.5 (1 - 0.999^k)
    ('Pmin=? [ G<=100000 !"g" ]', 0.25),       # the dual of the first
])
def test_huge_horizon_on_a_pomdp_is_bounded_work_with_a_sound_bracket(formula, value):
    # bounded work: the planning side covers a capped prefix (timed in benchmarks/bench_bounded_work.py)
    r = check(_slow_pomdp(), formula, episodes=200, belief_points=4, samples=10)
    assert r.error is None and r.lower - 1e-12 <= value <= r.upper + 1e-12
    assert any("in a form that bounds every horizon >=" in n for n in r.notes)


def test_value_iteration_stops_at_a_floating_point_fixpoint(paper_mdp):
    m = paper_mdp
    part = until_partition(m, np.ones(3, bool), m.label_mask("Fail"), None, maximize=False, prob1=False)
    far = mdp.bounded_until_values(m, part, 10**9, maximize=False)   # returns: 10^9 steps were not run
    np.testing.assert_array_equal(far, mdp.bounded_until_values(m, part, 3000, maximize=False))
    # a short horizon is unaffected by the check
    np.testing.assert_allclose(m.initial_belief @ mdp.bounded_until_values(m, part, 4, maximize=False), 0.3439)


def test_belief_set_memory_counts_against_the_pbvi_limit(random_mdp):
    # 10^5 belief points would record ~4e5 simulated beliefs at each of 61 depths (GBs)
    m = random_mdp(np.random.default_rng(3), 50, 2, density=0.3, observable=False)
    r = check(m, 'Pmax=? [ F<=60 "l0" ]', belief_points=100_000, episodes=100, samples=10)
    assert r.error is None and r.policy is None and r.lower <= r.upper
    assert any("PBVI not run" in n and "belief points" in n for n in r.notes)


def test_beam_width_is_capped_by_the_batch_budget(paper_mdp, monkeypatch):
    from pctl_varpomdp.checking import blind
    m = paper_mdp
    part = until_partition(m, np.ones(3, bool), m.label_mask("Fail"), 10, maximize=True)
    monkeypatch.setattr(blind, "BATCH_ENTRIES", 12)  # a width of 2 on 3 states and 2 actions
    res = blind.best_blind_sequence(m, part, 10, maximize=True)
    assert not res.exhaustive and res.sequences_evaluated <= 2 and len(res.actions) == 10
    assert res.value == pytest.approx(blind.evaluate_sequence(m, part, res.actions), abs=1e-12)
    monkeypatch.undo()
    assert res.value <= blind.best_blind_sequence(m, part, 10, maximize=True).value + 1e-12


def _guess_pomdp() -> VarPomdp:
    """From s1 only b reaches g, from s2 only a; b0 = (1/2, 1/2), observations say nothing."""
    Ta = np.array([[0, 0, 0, 1.0], [0, 0, 1.0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])   # s1->t, s2->g
    Tb = np.array([[0, 0, 1.0, 0], [0, 0, 0, 1.0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])   # s1->g, s2->t
    obs = ObservationModel(np.zeros((4, 1, 1, 1)), np.zeros((4, 1)), np.ones((4, 1, 1)))
    return VarPomdp(("s1", "s2", "g", "t"), ("a", "b"), (sp.csr_array(Ta), sp.csr_array(Tb)),
                    {"g": np.array([False, False, True, False])}, np.array([0.5, 0.5, 0.0, 0.0]),
                    observations=obs)


@pytest.mark.parametrize("formula", ['Pmin=? [ F<=2 "g" ]', 'Pmin=? [ F "g" ]', 'Pmax=? [ G !"g" ]',
                                     'Pmax=? [ F "g" ]', 'Pmax=? [ F<=2 "g" ]'])
def test_state_based_prob0_and_prob1_are_not_used_on_a_pomdp(formula):
    # Every state-based policy avoids g (Prob0E puts s1, s2 in "no") and another reaches it
    # surely (Prob1E puts them in "yes"), but a blind agent reaches g with probability 1/2
    # whatever it does: p_min(F g) = p_max(F g) = 1/2, p_max(G !g) = 1/2.
    r = check(_guess_pomdp(), formula, episodes=200, belief_points=4, samples=10)
    assert r.error is None and r.lower - 1e-12 <= 0.5 <= r.upper + 1e-12
    assert "s1" in r.partition["maybe"] and "s2" in r.partition["maybe"]


def test_farthest_point_order_needs_no_candidate_by_point_broadcast():
    from pctl_varpomdp.checking.beliefset import farthest_point_order
    rng = np.random.default_rng(0)
    cand, sel = rng.dirichlet(np.ones(4), 30), rng.dirichlet(np.ones(4), 7)
    # brute force: greedy farthest point from the selected set, one pick at a time
    chosen, picks = list(sel), []
    for _ in range(5):
        d = [min(np.abs(c - x).sum() for x in chosen) for c in cand]
        picks.append(int(np.argmax(d)))
        chosen.append(cand[picks[-1]])
    assert farthest_point_order(cand, sel, 5).tolist() == picks
    # 20000 candidates against 5000 points: the old (C, M, S) broadcast needed 4.8 GB
    big = farthest_point_order(rng.dirichlet(np.ones(6), 20_000), rng.dirichlet(np.ones(6), 5_000), 8)
    assert big.size == 8 and len(set(big.tolist())) == 8


def _slow_chain(observable: bool) -> VarPomdp:
    T = np.array([[1 - 2e-4, 1e-4, 1e-4], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    obs = None if observable else ObservationModel(np.zeros((3, 0, 1, 1)), np.array([[0.0], [1.0], [2.0]]),
                                                   np.ones((3, 1, 1)))
    # a second action (never better) keeps the POMDP case off the action-free (hidden chain) route
    T_away = np.array([[1 - 1e-4, 0.0, 1e-4], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    return VarPomdp(("s", "g", "f"), ("go", "away"), (sp.csr_array(T), sp.csr_array(T_away)),
                    {"goal": np.array([False, True, False])}, np.array([1.0, 0.0, 0.0]), observations=obs)


@pytest.mark.parametrize("observable", [True, False])
def test_horizon_beyond_the_step_budget_gives_a_sound_bracket(paper_mdp, monkeypatch, observable):
    monkeypatch.setattr(mdp, "MIN_STEPS", 100)
    monkeypatch.setattr(mdp, "MAX_STEPS", 100)
    k = 10**12  # the value is 0.5 (1 - (1 - 2e-4)^k) = 0.5 up to 1e-80; no fixpoint within 100 steps
    r = check(_slow_chain(observable), f'Pmax=? [ F<={k} "goal" ]', episodes=100, belief_points=4, samples=10)
    assert r.error is None and r.lower <= 0.5 <= r.upper and r.upper - r.lower < 1.0
    # MDPs: the truncated iteration; POMDPs: every side for a prefix, bounding every longer horizon
    assert any(("budget" if observable else "bounds every horizon >=") in n for n in r.notes)
    g = check(_slow_chain(observable), f'Pmin=? [ G<={k} !"goal" ]', episodes=100, belief_points=4, samples=10)
    assert g.lower <= 0.5 <= g.upper
    # where a fixpoint is reached within the budget the value stays exact
    monkeypatch.undo()
    exact = check(paper_mdp, 'Pmax=? [ F<=1000000000 "Fail" ]')
    assert exact.lower == pytest.approx(1.0) and exact.upper == 1.0 and not any("budget" in n for n in exact.notes)


def test_kleene_confidence_is_one_when_exact_operands_decide(paper_mdp, monkeypatch):
    from pctl_varpomdp.checking import checker
    from pctl_varpomdp.checking.result import CheckResult
    outcomes = {"0.1": ("satisfied", 1.0), "0.2": ("unknown", 0.99), "0.3": ("violated", 0.99),
                "0.4": ("violated", 1.0)}

    def fake(self, node, name):
        verdict, conf = outcomes[str(node.threshold)]
        return CheckResult(name=name, formula=str(node), verdict=verdict, confidence=conf,
                           details={"model_delta": 0.0, "check_delta": 1.0 - conf})

    monkeypatch.setattr(checker._Checker, "probability", fake)
    m = paper_mdp

    def run(text):
        r = check(m, text)
        return r.verdict, r.confidence

    f = 'P<=%s [ F<=2 "Fail" ]'
    assert run(f"{f % '0.1'} | {f % '0.2'}") == ("satisfied", 1.0)     # the exact operand decides
    assert run(f"{f % '0.4'} & {f % '0.3'}") == ("violated", 1.0)
    assert run(f"{f % '0.4'} => {f % '0.2'}") == ("satisfied", 1.0)
    assert run(f"!({f % '0.1'}) & {f % '0.3'}") == ("violated", 1.0)
    v, c = run(f"{f % '0.1'} & {f % '0.3'}")                           # needs the statistical one
    assert v == "violated" and c == pytest.approx(0.99)
    v, c = run(f"{f % '0.3'} | {f % '0.2'}")
    assert v == "unknown" and c == pytest.approx(0.98)


@pytest.mark.parametrize("formula, verdict", [('P>=1 [ F "Fail" ]', "satisfied"), ('P<1 [ F "Fail" ]', "violated"),
                                              ('P<=0 [ G "on_lane" ]', "satisfied")])
def test_prob1a_decides_almost_sure_reachability_on_a_pomdp(paper_pomdp, formula, verdict):
    # Fail is reached almost surely under every policy; without Prob1A the POMDP bracket was
    # [1 - 6e-11, 1] and these came out "unknown"
    r = check(paper_pomdp, formula, episodes=200, belief_points=4, samples=10)
    assert r.verdict == verdict and r.confidence == 1.0 and r.lower == r.upper
    assert r.lower in (0.0, 1.0)  # decided by Prob0 / Prob1: exact, not rounded outward


def test_reported_probabilities_stay_in_the_unit_interval():
    # this belief sums to 1 + 2e-16 in floating point, so 1 - P(F true) came out as -2.2e-16
    b0 = np.array([0.5017535083586557, 0.1583447529128556, 0.12389774916694181, 0.21600398956154693])
    assert b0 @ np.ones(4) > 1.0
    m = VarPomdp(tuple("abcd"), ("go",), (sp.identity(4, format="csr"),), {"x": np.array([True, False, True, False])}, b0)
    for text in ('P=? [ G false ]', 'P=? [ F true ]', 'P=? [ "x" R false ]', 'P=? [ false W false ]'):
        r = check(m, text)
        assert 0.0 <= r.lower <= r.estimate <= r.upper <= 1.0, (text, r.lower, r.upper)
    assert check(m, 'true').estimate <= 1.0
