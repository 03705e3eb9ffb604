"""Verdicts that never contradict themselves: top-level boolean semantics, thresholds, confidence.

The models are built here (no shared fixtures needed); exact values are computed in rational
arithmetic (``fractions.Fraction``) of the models' float entries, independently of the checker.
"""

from __future__ import annotations

import dataclasses
import json
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings, strategies as st

from pctl_varpomdp.checking import check, check_properties
from pctl_varpomdp.checking.checker import _Checker
from pctl_varpomdp.logic import ast, parse, parse_properties
from pctl_varpomdp.model.io import load_model
from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp
from pctl_varpomdp.report import render_json, render_table

SPECS = Path(__file__).resolve().parents[2] / "specs"
FAST = dict(episodes=300, belief_points=4, samples=10)
OPPOSITE = {("satisfied", "violated"), ("violated", "satisfied")}


def _csr(rows):
    return sp.csr_array(np.asarray(rows, dtype=float))


def _blind_obs(S):
    return ObservationModel(np.zeros((S, 0, 1, 1)), np.zeros((S, 1)), np.ones((S, 1, 1)))


def split_support_model(observable: bool) -> VarPomdp:
    """3 states, b0 = [0.5, 0.5, 0], "b" on state 0 only, every state reaches "g" (state 2) surely."""
    T = _csr([[0, 0, 1], [0, 0, 1], [0, 0, 1]])
    return VarPomdp(("s0", "s1", "g"), ("go",), (T,), {"b": np.array([1, 0, 0], bool), "g": np.array([0, 0, 1], bool)},
                    np.array([0.5, 0.5, 0.0]), observations=None if observable else _blind_obs(3))


@pytest.mark.parametrize("observable", [True, False])
def test_the_reported_equivalent_formulas_get_the_same_verdict(observable):
    m = split_support_model(observable)
    v = lambda text: check(m, text, **FAST).verdict  # noqa: E731
    assert v('"b" => P<=0.1 [ F "g" ]') == v('!"b" | P<=0.1 [ F "g" ]') == "unknown"
    assert v('!("b" & P>=0 [ F "g" ])') == v('!"b"') == "unknown"
    assert v('"b" | !"b"') == v('P>=0 [ F "g" ]') == v('P<=1 [ F "g" ]') == "satisfied"
    assert v('"b" & !"b"') == v('!!("b" & !"b")') == "violated"
    assert v('"g"') == "violated" and v('!"g"') == "satisfied"  # no support state is "g"
    # a P-free formula is a state property: unknown when the support of b0 is split
    r = check(m, '"b"')
    assert r.verdict == "unknown" and r.estimate == pytest.approx(0.5) and r.confidence == 1.0


# ------------------------------------------------------------------ equivalences, property-based
def guess_model(observable: bool) -> VarPomdp:
    """s1 / s2 (b0 = 1/2 each): action b reaches g from s1, a from s2, the other one t; wait stays.

    Observations say nothing, so on the POMDP p_max(F<=2 g) lies in [0.5, 1] before planning and
    'P<=0.75 [ F<=2 "g" ]' stays unknown; on the MDP it is 1 (violated)."""
    Ta = _csr([[0, 0, 0, 1], [0, 0, 1, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    Tb = _csr([[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]])
    Tw = sp.identity(4, format="csr")
    labels = {"b": np.array([1, 0, 0, 0], bool), "g": np.array([0, 0, 1, 0], bool), "t": np.array([0, 0, 0, 1], bool)}
    return VarPomdp(("s1", "s2", "g", "t"), ("a", "b", "wait"), (Ta, Tb, Tw), labels, np.array([0.5, 0.5, 0, 0]),
                    observations=None if observable else _blind_obs(4))


ATOMS = ('P<=0.75 [ F<=2 "g" ]', 'P>=0.25 [ F<=2 "g" ]', 'P<=0.1 [ F ("g" | "t") ]', 'P>=0 [ F "g" ]',
         'P<=1 [ G "b" ]', 'P>=0.5 [ X "g" ]')
LABELS = ("b", "g", "t", "init")


def _formulas():
    leaf = st.one_of(st.sampled_from([ast.Label(n) for n in LABELS]),
                     st.sampled_from([ast.BoolLiteral(True), ast.BoolLiteral(False)]),
                     st.sampled_from([parse(a) for a in ATOMS]))

    def extend(children):
        binary = st.sampled_from([ast.And, ast.Or, ast.Implies, ast.Iff])
        return st.one_of(st.builds(ast.Not, children),
                         st.builds(lambda op, a, b: op(a, b), binary, children, children))

    return st.recursive(leaf, extend, max_leaves=6)


def _rewrite(f, choices):
    """An equivalent formula: one classical identity at every node where ``choices`` says so."""
    pick = next(choices)
    if isinstance(f, ast.Not):
        inner = _rewrite(f.operand, choices)
        if pick and isinstance(inner, ast.And):       # De Morgan
            return ast.Or(ast.Not(inner.left), ast.Not(inner.right))
        if pick and isinstance(inner, ast.Or):
            return ast.And(ast.Not(inner.left), ast.Not(inner.right))
        if pick and isinstance(inner, ast.Not):       # double negation
            return inner.operand
        return ast.Not(inner)
    if isinstance(f, (ast.And, ast.Or, ast.Implies, ast.Iff)):
        a, b = _rewrite(f.left, choices), _rewrite(f.right, choices)
        if pick and isinstance(f, ast.Implies):
            return ast.Or(ast.Not(a), b)
        if pick and isinstance(f, ast.Iff):
            return ast.And(ast.Implies(a, b), ast.Implies(b, a))
        if pick and isinstance(f, (ast.And, ast.Or)):  # commutativity
            return type(f)(b, a)
        return type(f)(a, b)
    if pick:  # f == f & P>=0 [..] == !!f
        return ast.And(f, parse('P>=0 [ F "t" ]')) if isinstance(f, ast.Label) else ast.Not(ast.Not(f))
    return f


@pytest.fixture
def cached_atoms(monkeypatch):
    """Each P atom's result computed once per model (the atoms are re-checked in every formula)."""
    original, cache = _Checker.probability, {}

    def probability(self, node, name):
        key = (id(self.model), str(node))
        if key not in cache:
            cache[key] = original(self, node, None)
        return dataclasses.replace(cache[key], name=name)

    monkeypatch.setattr(_Checker, "probability", probability)


MODELS = {True: guess_model(True), False: guess_model(False)}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(f=_formulas(), observable=st.booleans(), choices=st.lists(st.booleans(), min_size=64, max_size=64))
def test_equivalent_formulas_never_get_opposite_verdicts(cached_atoms, f, observable, choices):
    m = MODELS[observable]
    g = _rewrite(f, iter(choices + [False] * 200))
    a, b = check(m, f, **FAST), check(m, g, **FAST)
    assert a.error is None and b.error is None, (a.error, b.error)
    assert (a.verdict, b.verdict) not in OPPOSITE, (str(f), a.verdict, str(g), b.verdict)
    # closed under negation: !f is the mirror image of f
    n = check(m, ast.Not(f), **FAST).verdict
    assert n == {"satisfied": "violated", "violated": "satisfied", "unknown": "unknown"}[a.verdict]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(f=_formulas(), observable=st.booleans())
def test_tautologies_are_never_violated(cached_atoms, f, observable):
    taut = ast.Or(f, ast.Not(f))
    assert check(MODELS[observable], taut, **FAST).verdict != "violated"
    assert check(MODELS[observable], ast.Implies(f, f), **FAST).verdict != "violated"


def test_the_guess_model_atoms_cover_all_three_values():
    verdicts = {check(MODELS[False], a, **FAST).verdict for a in ATOMS}
    assert verdicts == {"satisfied", "violated", "unknown"}


# ------------------------------------------------------------------ thresholds at 0.5 +- 4e-13
def _bounded_dtmc(value: float):
    """F<=2 "g" = p1 * p2: s0 -p1-> s1 -p2-> g, the rest to f."""
    p1 = 0.8
    p2 = value / p1
    T = _csr([[0, p1, 0, 1 - p1], [0, 0, p2, 1 - p2], [0, 0, 1, 0], [0, 0, 0, 1]])
    return (VarPomdp(("s0", "s1", "g", "f"), ("go",), (T,), {"g": np.array([0, 0, 1, 0], bool)},
                     np.array([1.0, 0, 0, 0])), "F<=2", Fraction(p1) * Fraction(p2))


def _unbounded_dtmc(value: float):
    """F "g" = a / (1 - r): s0 stays with r = 1/2, moves to g with a, to f with the rest."""
    r, a = 0.5, value / 2
    T = _csr([[r, a, 1 - r - a], [0, 1, 0], [0, 0, 1]])
    return (VarPomdp(("s0", "g", "f"), ("go",), (T,), {"g": np.array([0, 1, 0], bool)}, np.array([1.0, 0, 0])),
            "F", Fraction(a) / (1 - Fraction(r)))


def _mdp(value: float):
    """Two actions, two routes to g with probability q each (one via w): max and min are both q."""
    q = value
    Tx = _csr([[0, q, 1 - q, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, q, 1 - q, 0]])
    Ty = _csr([[0, 0, 0, 1], [0, 1, 0, 0], [0, 0, 1, 0], [0, q, 1 - q, 0]])
    return (VarPomdp(("s0", "g", "f", "w"), ("x", "y"), (Tx, Ty), {"g": np.array([0, 1, 0, 0], bool)},
                     np.array([1.0, 0, 0, 0])), "F<=2", Fraction(q))


HOLDS = {"<=": lambda x, p: x <= p, "<": lambda x, p: x < p, ">=": lambda x, p: x >= p, ">": lambda x, p: x > p}


@pytest.mark.parametrize("build", [_bounded_dtmc, _unbounded_dtmc, _mdp])
@pytest.mark.parametrize("offset", [-4e-13, 0.0, 4e-13])
@pytest.mark.parametrize("op", ["<=", "<", ">=", ">"])
def test_threshold_answers_agree_with_bracket_and_exact_value(build, offset, op):
    model, path, exact = build(0.5 + offset)
    r = check(model, f'P{op}0.5 [ {path} "g" ]')
    assert r.error is None and Fraction(r.lower) <= exact <= Fraction(r.upper), (r.lower, float(exact), r.upper)
    truth = HOLDS[op](exact, Fraction(1, 2))
    if r.verdict != "unknown":
        assert (r.verdict == "satisfied") == truth
        # and the printed bracket alone gives that verdict
        side = r.upper if op in ("<=", "<") else r.lower
        assert HOLDS[op](side, 0.5) == truth and HOLDS[op](r.upper if op in (">=", ">") else r.lower, 0.5) == truth
    if offset != 0.0:  # 4e-13 away: the outward-rounded bracket is tight enough to decide
        assert r.verdict != "unknown", (r.lower, r.upper)
    assert r.confidence == 1.0


def test_prob1_lower_of_exactly_one_decides_p_geq_one():
    m, _, _ = _unbounded_dtmc(0.5)
    sure = VarPomdp(m.states, m.actions, (_csr([[0, 1, 0], [0, 1, 0], [0, 0, 1]]),), m.labels, np.array([1 / 3, 2 / 3, 0]))
    r = check(sure, 'P>=1 [ F "g" ]')
    assert (r.verdict, r.lower, r.upper) == ("satisfied", 1.0, 1.0)
    assert check(sure, 'P<=0 [ G !"g" ]').verdict == "satisfied"


# ------------------------------------------------------------------ confidence that composes
def _interval_dtmc(delta: float) -> VarPomdp:
    T = _csr([[0.5, 0.3, 0.2], [0, 1, 0], [0, 0, 1]])
    lo = _csr([[0.4, 0.2, 0.1], [0, 1, 0], [0, 0, 1]])
    hi = _csr([[0.6, 0.4, 0.3], [0, 1, 0], [0, 0, 1]])
    return VarPomdp(("s", "g", "f"), ("go",), (T,), {"g": np.array([0, 1, 0], bool)}, np.array([1.0, 0, 0]),
                    transitions_lower=(lo,), transitions_upper=(hi,), delta=delta)


def test_a_learned_models_delta_is_part_of_every_confidence():
    m = _interval_dtmc(0.2)
    r = check(m, 'P>=0.1 [ F "g" ]')
    assert r.verdict == "satisfied" and r.details["model_delta"] == 0.2 and r.details["check_delta"] == 0.0
    assert r.confidence == pytest.approx(0.8)
    q = check(m, 'Pmax=? [ F "g" ]')
    assert q.confidence == pytest.approx(0.8)
    res = check_properties(m, parse_properties('"a": P>=0.1 [ F "g" ]; "b": P<=0.9 [ F<=3 "g" ];'))
    doc = json.loads(render_json("m", res))
    assert doc["model_delta"] == 0.2 and doc["joint_confidence"] == pytest.approx(0.8)
    table = render_table(res, model=m)
    assert table.count("model delta 0.2") == 1 and "all 2 verdicts hold together with probability >= 0.8" in table


def test_a_verdict_can_be_surer_than_its_bracket():
    """``confidence`` is the verdict's; ``bracket_confidence`` counts every statistical side of the
    bracket (docs/results.md): some_policy_avoids is decided by its exact lower side, while its upper
    side is a Clopper-Pearson limit of the simulated policy."""
    model = load_model(SPECS / "paper-example-3d.json")
    res = check_properties(model, parse_properties((SPECS / "paper-example-3d.pctl").read_text()))
    by = {r.name: r for r in res}
    avoid = by["some_policy_avoids"]
    assert avoid.verdict == "satisfied" and avoid.confidence == 1.0 and avoid.details["check_delta"] == 0.0
    assert avoid.upper == pytest.approx(avoid.details["policy_bound"])          # the statistical side
    assert avoid.details["bracket_delta"] == pytest.approx(0.01)
    assert avoid.bracket_confidence == pytest.approx(0.99)
    for r in res:
        assert r.bracket_confidence == pytest.approx(1.0 - r.details["model_delta"] - r.details["bracket_delta"])
        assert r.bracket_confidence <= r.confidence
    doc = json.loads(render_json("paper", res))
    assert [p["bracket_confidence"] for p in doc["properties"]] == [r.bracket_confidence for r in res]
    total = sum(r.details["bracket_delta"] for r in res)
    assert doc["joint_bracket_confidence"] == pytest.approx(1.0 - total)
    assert doc["joint_bracket_confidence"] < doc["joint_confidence"]
    assert f"all 4 brackets with probability >= {doc['joint_bracket_confidence']:g}" in render_table(res)


def test_properties_of_a_file_draw_independent_streams_and_a_joint_confidence():
    model = load_model(SPECS / "paper-example-3d.json")
    pfile = parse_properties((SPECS / "paper-example-3d.pctl").read_text())
    res = check_properties(model, pfile, episodes=2000, belief_points=8, samples=20)
    by = {r.name: r for r in res}
    # the same until, simulated twice: different Monte Carlo draws
    assert by["paper_property"].details["episodes"] == by["max_fail"].details["episodes"] == 2000
    assert by["paper_property"].details["successes"] != by["max_fail"].details["successes"]
    doc = json.loads(render_json("paper", res))
    total = sum(r.details["check_delta"] for r in res)
    assert doc["joint_confidence"] == pytest.approx(max(0.0, 1.0 - total))
    for r in res:
        assert r.confidence == pytest.approx(1.0 - r.details["model_delta"] - r.details["check_delta"])
    assert f"all {len(res)} verdicts (brackets of the =? queries) hold together with probability >= " \
        in render_table(res)
    # a property checked alone draws the stream of the first property of a file
    alone = check(model, pfile.properties[0], constants={"H": 4}, episodes=2000, belief_points=8, samples=20)
    assert alone == res[0]


def test_a_stream_reproduces_a_result_and_horizons_of_a_sweep_draw_their_own():
    from pctl_varpomdp.checking.checker import property_streams
    model = load_model(SPECS / "paper-example.json")
    s = np.random.SeedSequence(5)
    a, b = (check(model, 'Pmax=? [ F<=3 "Fail" ]', stream=s, **FAST) for _ in range(2))
    assert a == b  # spawning inside the checker does not consume the caller's stream
    k3, k4 = property_streams(0, 2)
    r3 = check(model, 'Pmax=? [ F<=3 "Fail" ]', stream=k3, **FAST)
    r3_other = check(model, 'Pmax=? [ F<=3 "Fail" ]', stream=k4, **FAST)
    assert r3.details["successes"] != r3_other.details["successes"]


def test_a_value_at_the_threshold_is_decided_in_exact_rational_arithmetic():
    # 0.2 + 0.6 * 0.5 is exactly 1/2 in the rationals of these floats; the float bracket, rounded
    # outward, straddles 0.5, and the small model is recomputed exactly
    T = _csr([[0, 0.6, 0.2, 0.2], [0, 0, 0.5, 0.5], [0, 0, 1, 0], [0, 0, 0, 1]])
    m = VarPomdp(("s0", "s1", "g", "f"), ("go",), (T,), {"g": np.array([0, 0, 1, 0], bool)}, np.array([1.0, 0, 0, 0]))
    assert Fraction(0.2) + Fraction(0.6) * Fraction(0.5) == Fraction(1, 2)
    verdicts = {op: check(m, f'P{op}0.5 [ F<=2 "g" ]') for op in ("<=", "<", ">=", ">")}
    assert {op: r.verdict for op, r in verdicts.items()} == {"<=": "satisfied", "<": "violated", ">=": "satisfied",
                                                            ">": "violated"}
    r = verdicts["<="]
    assert (r.lower, r.upper) == (0.5, 0.5) and r.method.endswith("+rational") and r.confidence == 1.0
    # a query is not recomputed: its bracket is the outward-rounded float one
    q = check(m, 'P=? [ F<=2 "g" ]')
    assert q.lower < 0.5 < q.upper and not q.method.endswith("+rational")


def test_rational_values_above_one_are_clipped_to_a_probability():
    from pctl_varpomdp.checking.observable import rational_bracket
    assert rational_bracket(Fraction(1) + Fraction(1, 10**17)) == (1.0, 1.0)
    assert rational_bracket(Fraction(-1, 10**20)) == (0.0, 0.0)
    lo, hi = rational_bracket(Fraction(1, 3))
    assert Fraction(lo) < Fraction(1, 3) < Fraction(hi) and np.nextafter(lo, 1) == hi
