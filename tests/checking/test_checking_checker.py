"""check(): semantics of P bounds and queries, dualities, X, nesting, combinations, errors, JSON."""

from __future__ import annotations

import json
from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings, strategies as st

from pctl_varpomdp.checking import CheckResult, check, check_properties
from pctl_varpomdp.checking.result import JSON_KEYS
from pctl_varpomdp.logic import parse_properties
from pctl_varpomdp.model import VarPomdp
from pctl_varpomdp.report import render_json, render_table

F4 = '[ F<=4 "Fail" ]'


def _exact_reach(model, target: str, k: int, maximize: bool) -> Fraction:
    """p_max / p_min of F<=k target from b0 in exact rational arithmetic of the model's float entries."""
    T = [[[Fraction(float(x)) for x in row] for row in t.toarray()] for t in model.transitions]
    goal = model.label_mask(target)
    v = [Fraction(int(g)) for g in goal]
    pick = max if maximize else min
    for _ in range(k):
        v = [Fraction(1) if goal[s] else pick(sum(p * w for p, w in zip(t[s], v)) for t in T)
             for s in range(len(v))]
    return sum(Fraction(float(b)) * w for b, w in zip(model.initial_belief, v))


def test_paper_mdp_queries_are_exact(paper_mdp):
    m = paper_mdp
    r = check(m, "Pmax=? " + F4)
    exact = _exact_reach(m, "Fail", 4, True)
    assert Fraction(r.lower) <= exact <= Fraction(r.upper) and r.upper - r.lower < 1e-14
    assert r.estimate == pytest.approx(0.6839, abs=1e-12)
    assert (r.verdict, r.confidence, r.quantity, r.horizon, r.eps_B, r.error_bound) == (None, 1.0, "max", 4, None, None)
    assert r.partition == {"yes": ["s2"], "no": [], "maybe": ["s0", "s1"]}
    assert check(m, "Pmin=? " + F4).estimate == pytest.approx(0.3439, abs=1e-12)


@pytest.mark.parametrize("formula, verdict", [
    ('P<=0.5 [ true U<=4 "Fail" ]', "violated"),     # p_max = 0.6839
    ('P<=0.6839 [ true U<=4 "Fail" ]', "satisfied"),
    ('P<0.6839 [ true U<=4 "Fail" ]', "violated"),
    ('P<0.7 [ F<=4 "Fail" ]', "satisfied"),
    ('P>=0.3439 [ F<=4 "Fail" ]', "satisfied"),      # p_min = 0.3439
    ('P>0.3439 [ F<=4 "Fail" ]', "violated"),
    ('P>=0.35 [ F<=4 "Fail" ]', "violated"),
    ('P>=0.3 [ G<=4 !"Fail" ]', "satisfied"),        # p_min(G !Fail) = 1 - p_max(F Fail) = 0.3161
    ('P>=0.32 [ G<=4 !"Fail" ]', "violated"),
    ('P<=0.6561 [ G<=4 !"Fail" ]', "satisfied"),     # p_max(G !Fail) = 1 - p_min(F Fail) = 0.6561
    ('P<0.65 [ G<=4 !"Fail" ]', "violated"),
])
def test_bound_semantics(paper_mdp, formula, verdict):
    r = check(paper_mdp, formula)
    p = float(formula.split()[0].lstrip("P<>="))
    if abs(r.estimate - p) > 1e-12:
        assert r.verdict == verdict
    else:  # at the threshold: decided only if the outward-rounded bracket does, never the wrong way
        assert r.verdict in (verdict, "unknown")
        exact = _exact_reach(paper_mdp, "Fail", 4, "<" in formula) if "G" not in formula \
            else 1 - _exact_reach(paper_mdp, "Fail", 4, ">" in formula)
        op = formula.split("[")[0].strip()[1:].rstrip("0123456789.")
        holds = {"<=": exact <= Fraction(p), "<": exact < Fraction(p), ">=": exact >= Fraction(p),
                 ">": exact > Fraction(p)}[op]
        assert r.verdict == "unknown" or (r.verdict == "satisfied") == holds


def test_globally_weak_until_release_reported_as_written(paper_mdp):
    m = paper_mdp
    g = check(m, 'Pmax=? [ G<=4 !"Fail" ]')
    assert g.estimate == pytest.approx(1 - 0.3439) and g.quantity == "max"
    assert check(m, 'Pmin=? [ G<=4 !"Fail" ]').estimate == pytest.approx(1 - 0.6839)
    # "Fail" R<=3 "on_lane" = G<=3 "on_lane" here (the labels are disjoint); p_max = 0.9^3
    assert check(m, 'Pmax=? [ "Fail" R<=3 "on_lane" ]').estimate == pytest.approx(0.729)
    assert check(m, 'Pmin=? [ "on_lane" W<=3 "Fail" ]').estimate == pytest.approx(1.0)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(2, 6), k=st.integers(0, 5))
def test_weak_until_and_release_identities_on_dtmcs(random_mdp, seed, S, k):
    """On a DTMC: P(a W b) = P(a U b) + P(G (a & !b)); P(a R b) = P(b W (a & b))."""
    m = random_mdp(np.random.default_rng(seed), S, 1, point_belief=False)
    val = lambda f: check(m, f).estimate  # noqa: E731
    w = val(f'P=? [ "l0" W<={k} "l1" ]')
    assert w == pytest.approx(val(f'P=? [ "l0" U<={k} "l1" ]') + val(f'P=? [ G<={k} ("l0" & !"l1") ]'), abs=1e-12)
    assert val(f'P=? [ "l0" R<={k} "l1" ]') == pytest.approx(val(f'P=? [ "l1" W<={k} ("l0" & "l1") ]'), abs=1e-12)
    assert val('P=? [ "l0" W "l1" ]') == pytest.approx(val('P=? [ "l0" U "l1" ]') + val('P=? [ G ("l0" & !"l1") ]'),
                                                      abs=1e-9)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(2, 6), k=st.integers(0, 5))
def test_globally_matches_a_direct_recursion(random_mdp, seed, S, k):
    """P_opt[G<=k l0] against its definition, by backward recursion over the dense matrices:
    g_0 = [l0], g_t = [l0] * opt_a T_a g_{t-1}; the value is b0 . g_k (the policy sees the state).
    Shares no code with the checker (which computes G as 1 - P_dual[F !l0])."""
    m = random_mdp(np.random.default_rng(seed), S, 2, point_belief=False)
    T, phi = m.transition_tensor, m.labels["l0"].astype(float)
    for opt, pick in (("max", np.max), ("min", np.min)):
        g = phi.copy()
        for _ in range(k):
            g = phi * pick(T @ g, axis=0)
        r = check(m, f'P{opt}=? [ G<={k} "l0" ]')
        assert r.estimate == pytest.approx(m.initial_belief @ g, abs=1e-12) and r.quantity == opt
        assert r.lower == pytest.approx(r.upper, abs=1e-12)


def test_next_is_exact_on_mdp_and_pomdp(paper_mdp, paper_pomdp):
    for m in (paper_mdp, paper_pomdp):
        assert check(m, 'Pmax=? [ X "Fail" ]').estimate == pytest.approx(0.2)
        assert check(m, 'Pmin=? [ X "Fail" ]').estimate == pytest.approx(0.1)
        assert check(m, 'Pmax=? [ X "Fail" ]').confidence == 1.0


def test_next_on_pomdp_chooses_the_first_action_blind(paper_mdp, paper_pomdp):
    m = paper_pomdp
    import dataclasses
    spread = dataclasses.replace(m, initial_belief=np.array([0.5, 0.5, 0.0]))
    # blind: max_a b0 T_a 1_Fail = max(0.5*0.1+0.5*0.3, 0.5*0.2+0.5*0.1) = 0.2; per state it would be 0.25
    assert check(spread, 'Pmax=? [ X "Fail" ]').estimate == pytest.approx(0.2)
    mdp_spread = dataclasses.replace(paper_mdp, initial_belief=np.array([0.5, 0.5, 0.0]))
    assert check(mdp_spread, 'Pmax=? [ X "Fail" ]').estimate == pytest.approx(0.25)


def test_nested_probability_on_mdp_and_error_on_pomdp(paper_mdp, paper_pomdp):
    m = paper_mdp
    # Sat(P<=0.2 [X Fail]) = {s0}: the best next-step Fail probability is 0.2 / 0.3 / 1
    r = check(m, 'Pmax=? [ X P<=0.2 [ X "Fail" ] ]')
    assert r.estimate == pytest.approx(0.3) and r.error is None
    r = check(paper_pomdp, 'Pmax=? [ F P<=0.2 [ X "Fail" ] ]')
    assert r.error is not None and "nested" in r.error and r.verdict is None


def test_ambiguous_query_and_single_action_query(paper_mdp, random_mdp):
    r = check(paper_mdp, "P=? " + F4)
    assert r.error == "P=? is ambiguous on a model with several actions; use Pmax=? or Pmin=?"
    m = random_mdp(np.random.default_rng(0), 4, 1)
    assert check(m, 'P=? [ F<=3 "l0" ]').estimate == pytest.approx(check(m, 'Pmin=? [ F<=3 "l0" ]').estimate)


def test_unknown_label_names_label_and_lists_known(paper_mdp):
    r = check(paper_mdp, 'Pmax=? [ F "Crash" ]')
    assert '"Crash"' in r.error and '"Fail"' in r.error and '"init"' in r.error and '"on_lane"' in r.error


def test_propositional_top_level_at_initial_belief(paper_mdp):
    import dataclasses
    m = paper_mdp
    assert check(m, '"on_lane"').verdict == "satisfied"
    assert check(m, '"Fail"').verdict == "violated"
    assert check(m, '"init" & !"Fail"').verdict == "satisfied"
    spread = dataclasses.replace(m, initial_belief=np.array([0.5, 0.0, 0.5]))
    r = check(spread, '"on_lane"')
    # some support states satisfy it and some do not: the support of b0 decides nothing
    assert r.verdict == "unknown" and r.estimate == pytest.approx(0.5)
    assert check(spread, '!"on_lane"').verdict == "unknown"
    assert check(spread, '"on_lane" | "Fail"').verdict == "satisfied"


def test_kleene_combinations(paper_mdp):
    m = paper_mdp
    assert check(m, 'P<=0.5 ' + F4 + ' | P>=0.3 ' + F4).verdict == "satisfied"
    assert check(m, 'P<=0.5 ' + F4 + ' & P>=0.3 ' + F4).verdict == "violated"
    assert check(m, '!P<=0.5 ' + F4).verdict == "satisfied"
    assert check(m, 'P<=0.5 ' + F4 + ' => "Fail"').verdict == "satisfied"
    # an interval model whose bracket straddles the threshold gives unknown, which propagates
    from pctl_varpomdp.model.io import load_model
    from pathlib import Path
    im = load_model(Path(__file__).resolve().parents[2] / "specs" / "paper-example-mdp.json")
    assert check(im, 'P<=0.7 ' + F4).verdict == "unknown"
    assert check(im, 'P<=0.7 ' + F4 + ' & "on_lane"').verdict == "unknown"
    assert check(im, 'P<=0.7 ' + F4 + ' | "on_lane"').verdict == "satisfied"
    assert check(im, 'P<=0.7 ' + F4 + ' & "Fail"').verdict == "violated"
    # a query inside a combination: the parser rejects it; an AST built by hand gets an error entry
    from pctl_varpomdp.errors import SpecError
    from pctl_varpomdp.logic import And, Label, parse
    with pytest.raises(SpecError):
        check(m, 'Pmax=? ' + F4 + ' & "on_lane"')
    r = check(m, And(parse('Pmax=? ' + F4), Label("on_lane")))
    assert r.error is not None and "query" in r.error


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(2, 5), k=st.integers(1, 4))
def test_interval_bracket_contains_sampled_models(random_mdp, sample_inside, seed, S, k):
    rng = np.random.default_rng(seed)
    m = random_mdp(rng, S, 2, interval=0.2, point_belief=False)
    for f in (f'Pmax=? [ F<={k} "l0" ]', f'Pmin=? [ G<={k} "l1" ]', 'Pmax=? [ X "l0" ]', 'Pmin=? [ "l1" U "l0" ]'):
        r = check(m, f)
        assert r.lower <= r.estimate <= r.upper
        for _ in range(3):
            v = check(sample_inside(rng, m), f).estimate
            assert r.lower - 1e-9 <= v <= r.upper + 1e-9


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), S=st.integers(2, 6))
def test_results_invariant_under_renaming_and_permuting(random_mdp, permuted, seed, S):
    rng = np.random.default_rng(seed)
    m = random_mdp(rng, S, 2, point_belief=False)
    pm = permuted(m, rng.permutation(S))
    for f in ('Pmax=? [ F<=3 "l0" ]', 'Pmin=? [ "l1" U "l0" ]', 'P<=0.5 [ G "l1" ]', 'Pmax=? [ X !"l0" ]'):
        a, b = check(m, f), check(pm, f)
        assert a.verdict == b.verdict
        assert a.estimate == pytest.approx(b.estimate, abs=1e-9)


def test_property_file_with_constants_errors_and_json(paper_mdp):
    text = '''const int H;
    "a": Pmax=? [ F<=H "Fail" ];
    "b": P=? [ F<=H "Fail" ];
    "c": P<=0.7 [ F<=H "Fail" ];'''
    pfile = parse_properties(text)
    res = check_properties(paper_mdp, pfile, constants={"H": "4"})
    assert [r.name for r in res] == ["a", "b", "c"]
    assert res[0].estimate == pytest.approx(0.6839) and res[0].formula == 'Pmax=? [ F<=H "Fail" ]'
    assert res[1].error and res[1].verdict is None
    assert res[2].verdict == "satisfied"
    doc = json.loads(render_json("paper", res))
    assert doc["model"] == "paper" and len(doc["properties"]) == 3
    for entry in doc["properties"]:
        assert tuple(entry) == JSON_KEYS
    assert "ERROR" in render_table(res)


def test_unbounded_until_on_mdp_is_a_tight_bracket(paper_mdp, random_mdp):
    r = check(paper_mdp, 'Pmax=? [ F "Fail" ]')
    assert r.lower == r.upper == r.estimate == 1.0  # Prob1: exact
    m = random_mdp(np.random.default_rng(5), 6, 2, density=0.3)
    r = check(m, 'Pmin=? [ "l1" U "l0" ]')
    # interval iteration's own bracket, rounded outward: never collapsed to its midpoint
    assert 0.0 <= r.upper - r.lower <= 1e-12 and r.lower <= r.estimate <= r.upper
    assert r.details["iterations"] > 0


def test_json_is_nan_free_and_results_are_values():
    r = CheckResult(name="x", formula="f", estimate=float("nan"), lower=float("inf"))
    d = r.to_json()
    assert d["estimate"] is None and d["lower"] is None
    json.dumps(d, allow_nan=False)


def test_expectation_semantics_and_tolerance():
    from pctl_varpomdp.checking.expect import holds
    from pctl_varpomdp.logic import ExpectedBool, ExpectedError, ExpectedInterval, ExpectedValue
    r = CheckResult(name=None, formula="f", verdict="violated", estimate=0.66, lower=0.649, upper=0.6839)
    assert holds(ExpectedBool(False), r) and not holds(ExpectedBool(True), r)
    assert not holds(ExpectedBool(False), CheckResult(name=None, formula="f", verdict="unknown", lower=0, upper=1))
    assert holds(ExpectedValue(0.6839 + 5e-7), r) and not holds(ExpectedValue(0.6839 + 2e-6), r)
    assert holds(ExpectedValue(0.649 - 5e-7), r) and not holds(ExpectedValue(0.6489), r)
    assert holds(ExpectedInterval(0.649, 0.6839), r) and holds(ExpectedInterval(0.6490005, 0.6839), r)
    assert not holds(ExpectedInterval(0.65, 0.7), r) and not holds(ExpectedInterval(0.6, 0.68), r)
    err = CheckResult(name=None, formula="f", error="P=? is Ambiguous on a model")
    assert holds(ExpectedError("ambiguous"), err) and not holds(ExpectedError("nested"), err)
    assert not holds(ExpectedError("ambiguous"), r) and not holds(ExpectedValue(0.66), err)
    big = CheckResult(name=None, formula="f", lower=1000.0, upper=1000.0)
    assert holds(ExpectedValue(1000.0005), big) and not holds(ExpectedValue(1000.002), big)  # relative tolerance


def test_rounding_in_exact_values_does_not_flip_a_verdict():
    # 3/7 + 2/7 + 2/7 is 0.9999999999999999 in floating point: reaching "true" is still certain.
    model = VarPomdp(("a", "b", "c"), ("go",), (sp.identity(3, format="csr"),), {"goal": np.ones(3, bool)},
                     np.array([3 / 7, 2 / 7, 2 / 7]))
    assert model.initial_belief.sum() != 1.0
    assert check(model, 'P>=1 [ F<=3 "goal" ]').verdict == "satisfied"
    assert check(model, 'P<1 [ F<=3 "goal" ]').verdict == "violated"
    assert check(model, 'P<=1 [ F<=3 "goal" ]').verdict == "satisfied"
