"""Property-based tests of the PCTL language: print/parse round trips on
generated ASTs and fuzzing that no input makes anything but a SpecError escape."""

from __future__ import annotations

import copy
import math

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.lark import from_lark

from pctl_varpomdp.errors import SpecError
from pctl_varpomdp.logic import (
    And, Arith, BoolLiteral, ConstDecl, ConstRef, Eventually, ExpectedBool, ExpectedError, ExpectedInterval,
    ExpectedValue, Globally, Iff, Implies, Label, Negate, Next, Not, Number, Or, ProbBound, ProbQuery, Property,
    PropertyFile, Release, StepBound, Until, WeakUntil, parse, parse_properties,
)
from pctl_varpomdp.logic.parser import RESERVED, lark_grammar

KEYWORDS = {"const", "int", "double", "bool", "true", "false", "P", "Pmax", "Pmin", "X", "F", "G", "U", "W", "R"}

# ------------------------------------------------------------ strategies
names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,6}", fullmatch=True).filter(
    lambda n: n not in KEYWORDS and n not in RESERVED)
const_refs = names.map(ConstRef)
label_text = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\n\r"),
                     min_size=1, max_size=8)
labels = label_text.map(Label)
finite = st.floats(allow_nan=False, allow_infinity=False)
numbers = st.one_of(st.integers(-10**6, 10**6), finite).map(Number)
ARITH_OPS = st.sampled_from("+-*/")


def arith(leaves):
    return st.recursive(leaves, lambda sub: st.one_of(
        st.builds(Arith, ARITH_OPS, sub, sub), st.builds(Negate, sub)), max_leaves=5)


def _has_ref(e) -> bool:
    if isinstance(e, ConstRef):
        return True
    if isinstance(e, Negate):
        return _has_ref(e.operand)
    if isinstance(e, Arith):
        return _has_ref(e.left) or _has_ref(e.right)
    return False


# Expressions with a constant are only checked once the constant has a value.
symbolic = arith(st.one_of(const_refs, const_refs, numbers)).filter(_has_ref)
thresholds = st.one_of(
    st.floats(0, 1).map(Number), st.sampled_from([0, 1]).map(Number), const_refs, symbolic)
bounds = st.one_of(
    st.none(),
    st.builds(StepBound, st.just(False), st.integers(0, 10**9).map(Number)),
    st.builds(StepBound, st.just(True), st.integers(1, 10**9).map(Number)),
    st.builds(StepBound, st.booleans(), st.one_of(const_refs, symbolic)),
)
COMPARISONS = st.sampled_from(["<=", "<", ">=", ">"])


def path_formulas(state):
    return st.one_of(
        st.builds(Next, state),
        st.builds(Eventually, state, bounds),
        st.builds(Globally, state, bounds),
        st.builds(Until, state, state, bounds),
        st.builds(WeakUntil, state, state, bounds),
        st.builds(Release, state, state, bounds),
    )


state_formulas = st.recursive(
    st.one_of(labels, st.builds(BoolLiteral, st.booleans())),
    lambda sub: st.one_of(
        st.builds(Not, sub),
        st.builds(And, sub, sub),
        st.builds(Or, sub, sub),
        st.builds(Implies, sub, sub),
        st.builds(Iff, sub, sub),
        st.builds(ProbBound, COMPARISONS, thresholds, path_formulas(sub)),
    ),
    max_leaves=12,
)
queries = st.builds(ProbQuery, st.sampled_from([None, "max", "min"]), path_formulas(state_formulas))
top_formulas = st.one_of(state_formulas, queries)


def _collect_refs(node, out: set) -> set:
    if isinstance(node, ConstRef):
        out.add(node.name)
    elif hasattr(node, "__dataclass_fields__"):
        for f in node.__dataclass_fields__:
            _collect_refs(getattr(node, f), out)
    return out


expected_values = st.one_of(
    st.none(),
    st.builds(ExpectedBool, st.booleans()),
    st.builds(ExpectedValue, finite),
    st.tuples(finite, finite).map(lambda t: ExpectedInterval(min(t), max(t))),
    st.builds(ExpectedError, st.text(st.characters(blacklist_categories=("Cs", "Cc", "Zs", "Zl", "Zp")),
                                     max_size=6)),
)


@st.composite
def property_files(draw):
    formulas = draw(st.lists(top_formulas, max_size=4))
    prop_names = draw(st.lists(label_text, max_size=len(formulas), unique=True))
    prop_names += [None] * (len(formulas) - len(prop_names))
    props = tuple(Property(f, n, draw(expected_values)) for f, n in zip(formulas, prop_names))
    used = sorted(set().union(*[_collect_refs(f, set()) for f in formulas]) if formulas else set())
    # Used constants are declared without a value (values would trigger range checks).
    consts = [ConstDecl(n, draw(st.sampled_from(["int", "double", "bool"])), None) for n in used]
    extra = draw(st.lists(names.filter(lambda n: n not in used), max_size=2, unique=True))
    consts += [ConstDecl(n, "int", Number(draw(st.integers(0, 50)))) for n in extra]
    return PropertyFile(tuple(draw(st.permutations(consts))), props)


# ------------------------------------------------------------- round trips
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(top_formulas)
def test_print_parse_round_trip(formula):
    text = str(formula)
    assert parse(text) == formula
    assert str(parse(text)) == text  # the printer is canonical: a fixed point


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(property_files())
def test_property_file_round_trip(pfile):
    text = str(pfile)
    again = parse_properties(text)
    assert again == pfile
    assert str(again) == text


@settings(max_examples=100, deadline=None)
@given(symbolic)
def test_arithmetic_round_trip(expr):
    formula = ProbBound("<=", expr, Eventually(Label("a")))
    try:
        parsed = parse(str(formula))
    except SpecError as err:  # a constant-free part such as 0/0 is an error whatever the constants
        assert "division by zero" in err.message or "too large" in err.message
        return
    assert parsed.threshold == expr


@settings(max_examples=200, deadline=None)
@given(finite)
def test_float_threshold_prints_exactly(x):
    x = abs(x) / (1 + abs(x))  # in [0, 1]
    assume(math.isfinite(x))
    f = parse(str(ProbBound(">", Number(x), Next(Label("a")))))
    assert f.threshold.value == x and type(f.threshold.value) is float


# ------------------------------------------------------------------ fuzzing
def _assert_positioned(err: SpecError, text: str) -> None:
    assert "internal parser error" not in str(err)
    assert err.line is not None and err.column is not None, str(err)
    assert str(err).startswith(f"line {err.line}, column {err.column}: ")
    lines = text.split("\n")
    assert 1 <= err.line <= max(1, len(lines))
    assert 1 <= err.column <= len(lines[err.line - 1]) + 1


class _TerminationWeighted:
    """The real grammar's rules for ``from_lark``, with non-recursive alternatives repeated.

    ``from_lark`` picks among a rule's alternatives with equal weight; with a
    precedence chain of binary operators most derivations then never end and
    are discarded, which makes generation very slow.  Repeating the
    alternatives that do not recurse keeps the language and shortens the
    derivations.
    """

    def __init__(self, grammar):
        self._grammar = grammar

    def compile(self, start, terminals_to_keep):
        terminals, rules, ignore = self._grammar.compile(start, terminals_to_keep)
        extra = []
        for rule in rules:
            if all(sym.is_term for sym in rule.expansion):
                extra += [rule] * 12
            elif rule.origin.name not in [sym.name for sym in rule.expansion]:
                extra += [rule] * 8
        return terminals, rules + extra, ignore


def _fuzz_grammar():
    grammar = copy.copy(lark_grammar())
    grammar.grammar = _TerminationWeighted(lark_grammar().grammar)
    return grammar


@pytest.mark.parametrize("start,examples", [("formula", 60), ("file", 50)])
def test_grammar_fuzzing(start, examples):
    explicit = {"WS": st.sampled_from([" ", "\n", "\t"]),
                "LINE_COMMENT": st.sampled_from(["// c\n", "// RESULT: 0.5\n", "// RESULT: [0,1]\n"]),
                "BLOCK_COMMENT": st.just("/* c */")}

    @settings(max_examples=examples, deadline=None, suppress_health_check=list(HealthCheck))
    @given(from_lark(_fuzz_grammar(), start=start, explicit=explicit))
    def check(text):
        try:
            if start == "formula":
                result = parse(text)
                assert parse(str(result)) == result
            else:
                result = parse_properties(text)
                assert parse_properties(str(result)) == result
        except SpecError as err:
            _assert_positioned(err, text)

    check()


TOKENS = ['P', 'Pmax', 'Pmin', '=?', '<=', '<', '>=', '>', '[', ']', '(', ')', 'F', 'G', 'X', 'U', 'W', 'R',
          '"a"', '"b"', 'true', 'false', '!', '&', '|', '=>', '<=>', '0.5', '3', 'k', '-', '+', '*', '/', ';',
          ':', 'const', 'int', 'double', '=', ' ', '\n', '//', '/*', '*/', '"', '{', '}', 'S', 'E', 'filter',
          '1e999', '// RESULT: ', '[0.1,0.2]']


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(TOKENS), max_size=30).map(" ".join))
def test_token_soup_only_spec_errors(text):
    for fn in (parse, parse_properties):
        try:
            fn(text)
        except SpecError as err:
            _assert_positioned(err, text)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=60))
def test_arbitrary_text_only_spec_errors(text):
    for fn in (parse, parse_properties):
        try:
            fn(text)
        except SpecError as err:
            _assert_positioned(err, text)
