"""Golden examples: every construct of the PCTL language parses to the expected
AST and prints canonically; PRISM-style property files with constants and
``// RESULT`` comments; constants, resolve and step_limit."""

from __future__ import annotations

from pathlib import Path

import pytest

from pctl_varpomdp.errors import SpecError
from pctl_varpomdp.logic import (
    And, Arith, BoolLiteral, ConstDecl, ConstRef, Eventually, ExpectedBool, ExpectedError, ExpectedInterval,
    ExpectedValue, Globally, Iff, Implies, Label, Negate, Next, Not, Number, Or, ProbBound, ProbQuery, Property,
    PropertyFile, Release, StepBound, Until, WeakUntil, constant_values, load_properties, parse,
    parse_properties, resolve, step_limit, to_data,
)
from pctl_varpomdp.logic.parser import grammar_path

ROOT = Path(__file__).resolve().parents[2]
a, b, c = Label("a"), Label("b"), Label("c")


def F(x, bound=None):
    return Eventually(x, bound)


def le(v):
    return StepBound(False, v if not isinstance(v, int) else Number(v))


def lt(v):
    return StepBound(True, v if not isinstance(v, int) else Number(v))


def P(cmp, p, path):
    return ProbBound(cmp, p if not isinstance(p, (int, float)) else Number(p), path)


H = ConstRef("H")
p = ConstRef("p")

# (text, AST, canonical text)
GOLDEN = [
    ('P<=0.5 [ true U<=4 "Fail" ]', P("<=", 0.5, Until(BoolLiteral(True), Label("Fail"), le(4))),
     'P<=0.5 [ true U<=4 "Fail" ]'),
    ('P<0.1[F "crash"]', P("<", 0.1, F(Label("crash"))), 'P<0.1 [ F "crash" ]'),
    ('P>=0.9 [ G<10 !"crash" ]', P(">=", 0.9, Globally(Not(Label("crash")), lt(10))), 'P>=0.9 [ G<10 !"crash" ]'),
    ('P>0 [ X "a" ]', P(">", 0, Next(a)), 'P>0 [ X "a" ]'),
    ('P=? [ "a" W "b" ]', ProbQuery(None, WeakUntil(a, b)), 'P=? [ "a" W "b" ]'),
    ('Pmax=? [ "a" R<=3 "b" ]', ProbQuery("max", Release(a, b, le(3))), 'Pmax=? [ "a" R<=3 "b" ]'),
    ('Pmin=?[F<=H "Fail"]', ProbQuery("min", F(Label("Fail"), le(H))), 'Pmin=? [ F<=H "Fail" ]'),
    ('Pmax = ? [ "a" W<2 "b" ]', ProbQuery("max", WeakUntil(a, b, lt(2))), 'Pmax=? [ "a" W<2 "b" ]'),
    ('P>=1 [ "a" U "b" ]', P(">=", 1, Until(a, b)), 'P>=1 [ "a" U "b" ]'),
    ('true', BoolLiteral(True), "true"),
    ('false', BoolLiteral(False), "false"),
    ('"init"', Label("init"), '"init"'),
    ('!"a"', Not(a), '!"a"'),
    ('!!"a"', Not(Not(a)), '!!"a"'),
    ('"a" & "b" | "c"', Or(And(a, b), c), '"a" & "b" | "c"'),
    ('"a" | "b" & "c"', Or(a, And(b, c)), '"a" | "b" & "c"'),
    ('("a" | "b") & "c"', And(Or(a, b), c), '("a" | "b") & "c"'),
    ('"a" & ("b" & "c")', And(a, And(b, c)), '"a" & ("b" & "c")'),
    ('"a" & "b" & "c"', And(And(a, b), c), '"a" & "b" & "c"'),
    ('!"a" & "b"', And(Not(a), b), '!"a" & "b"'),
    ('!("a" & "b")', Not(And(a, b)), '!("a" & "b")'),
    ('"a" => "b" => "c"', Implies(a, Implies(b, c)), '"a" => "b" => "c"'),
    ('("a" => "b") => "c"', Implies(Implies(a, b), c), '("a" => "b") => "c"'),
    ('"a" <=> "b" <=> "c"', Iff(Iff(a, b), c), '"a" <=> "b" <=> "c"'),
    ('"a" <=> ("b" <=> "c")', Iff(a, Iff(b, c)), '"a" <=> ("b" <=> "c")'),
    ('"a" => "b" <=> "c"', Implies(a, Iff(b, c)), '"a" => "b" <=> "c"'),
    ('"a" <=> "b" | "c"', Iff(a, Or(b, c)), '"a" <=> "b" | "c"'),
    ('"a" | "b" => "c" & "a"', Implies(Or(a, b), And(c, a)), '"a" | "b" => "c" & "a"'),
    # logical operators bind tighter than temporal ones
    ('P>0.5 [ "a" & "b" U "c" | "a" ]', P(">", 0.5, Until(And(a, b), Or(c, a))),
     'P>0.5 [ ("a" & "b") U ("c" | "a") ]'),
    ('P>0.5 [ X "a" => "b" ]', P(">", 0.5, Next(Implies(a, b))), 'P>0.5 [ X ("a" => "b") ]'),
    ('P>0.5 [ F !"a" ]', P(">", 0.5, F(Not(a))), 'P>0.5 [ F !"a" ]'),
    ('P>0.5 [ (F "a") ]', P(">", 0.5, F(a)), 'P>0.5 [ F "a" ]'),
    ('P>0.5 [ ((("a")) U ("b")) ]', P(">", 0.5, Until(a, b)), 'P>0.5 [ "a" U "b" ]'),
    # nested P operators (PCTL state formulas inside paths)
    ('P>=0.5 [ F P<0.1 [ X "a" ] ]', P(">=", 0.5, F(P("<", 0.1, Next(a)))), 'P>=0.5 [ F P<0.1 [ X "a" ] ]'),
    ('P<=0.2 [ G<=3 P>=0.5 [ F "a" ] & "b" ] | "c"',
     Or(P("<=", 0.2, Globally(And(P(">=", 0.5, F(a)), b), le(3))), c),
     'P<=0.2 [ G<=3 (P>=0.5 [ F "a" ] & "b") ] | "c"'),
    ('!P>=0.5 [ F "a" ]', Not(P(">=", 0.5, F(a))), '!P>=0.5 [ F "a" ]'),
    # thresholds: numbers, constants, arithmetic
    ('P>=1-p [ F "a" ]', P(">=", Arith("-", Number(1), p), F(a)), 'P>=(1 - p) [ F "a" ]'),
    ('P<=(1/3) [ F "a" ]', P("<=", Arith("/", Number(1), Number(3)), F(a)), 'P<=(1 / 3) [ F "a" ]'),
    ('P>.5 [ F "a" ]', P(">", 0.5, F(a)), 'P>0.5 [ F "a" ]'),
    ('P<1e-3 [ F "a" ]', P("<", 0.001, F(a)), 'P<0.001 [ F "a" ]'),
    ('P<1.5E-7 [ F "a" ]', P("<", 1.5e-7, F(a)), 'P<1.5e-07 [ F "a" ]'),
    ('P>=0 [ F "a" ]', P(">=", 0, F(a)), 'P>=0 [ F "a" ]'),
    ('P>=p*p+p/2 [ F "a" ]',
     P(">=", Arith("+", Arith("*", p, p), Arith("/", p, Number(2))), F(a)), 'P>=(p * p + p / 2) [ F "a" ]'),
    ('P>=-p+1 [ F "a" ]', P(">=", Arith("+", Negate(p), Number(1)), F(a)), 'P>=((-p) + 1) [ F "a" ]'),
    ('P>=p-(p-p) [ F "a" ]', P(">=", Arith("-", p, Arith("-", p, p)), F(a)), 'P>=(p - (p - p)) [ F "a" ]'),
    # step bounds: constants and arithmetic
    ('P>0 [ F<=2*H+1 "a" ]', P(">", 0, F(a, le(Arith("+", Arith("*", Number(2), H), Number(1))))),
     'P>0 [ F<=(2 * H + 1) "a" ]'),
    ('P>0 [ "a" U<(H-1) "b" ]', P(">", 0, Until(a, b, lt(Arith("-", H, Number(1))))),
     'P>0 [ "a" U<(H - 1) "b" ]'),
    ('P>0 [ F<=0 "a" ]', P(">", 0, F(a, le(0))), 'P>0 [ F<=0 "a" ]'),
    # labels: escapes, unicode
    (r'"a\"b"', Label('a"b'), r'"a\"b"'),
    (r'"back\\slash"', Label("back\\slash"), r'"back\\slash"'),
    ('"crash site é"', Label("crash site é"), '"crash site é"'),
    # comments and whitespace anywhere, optional trailing ';'
    ('P /* c */ >= 0.5 [ F // x\n "a" ] ;', P(">=", 0.5, F(a)), 'P>=0.5 [ F "a" ]'),
    ('\n\tP>=0.5\n[\nF\n"a"\n]\n', P(">=", 0.5, F(a)), 'P>=0.5 [ F "a" ]'),
]


@pytest.mark.parametrize("text,ast,canonical", GOLDEN, ids=[g[0] for g in GOLDEN])
def test_golden(text, ast, canonical):
    parsed = parse(text)
    assert parsed == ast
    assert str(parsed) == canonical
    assert parse(canonical) == ast


def test_negative_literal_and_negation_are_distinct():
    lit = parse("P>=0 [ F<=H-(-1) \"a\" ]").path.bound.value
    assert lit == Arith("-", H, Number(-1))
    neg = Arith("-", H, Negate(Number(1)))
    f = P(">=", 0, F(a, le(neg)))
    assert str(f) == 'P>=0 [ F<=(H - (-(1))) "a" ]'
    assert parse(str(f)) == f
    assert parse(str(P(">=", 0, F(a, le(Arith("*", Number(-2), H)))))).path.bound.value.left == Number(-2)


def test_int_and_float_literals_keep_their_type():
    f = parse('P>=1 [ F<=3 "a" ]')
    assert type(f.threshold.value) is int and type(f.path.bound.value.value) is int
    assert type(parse('P>=1.0 [ F "a" ]').threshold.value) is float
    x = 0.1 + 0.2
    assert parse(str(P("<", x, F(a)))).threshold.value == x


def test_str_of_every_node():
    assert str(Number(3)) == "3" and str(Number(0.25)) == "0.25"
    assert str(ConstRef("H")) == "H"
    assert str(StepBound(True, Number(4))) == "<4"
    assert str(F(a, le(2))) == 'F<=2 "a"'
    assert str(Until(a, b)) == '"a" U "b"'
    assert str(ExpectedInterval(0.1, 0.2)) == "[0.1,0.2]"
    assert str(ExpectedError("bound")) == "Error:bound"
    assert str(ExpectedValue(5 / 7, "5/7")) == "5/7"
    assert str(ExpectedBool(True)) == "true"
    assert str(ConstDecl("K", "int")) == "const int K;"
    assert str(ConstDecl("p", "double", Number(0.5))) == "const double p = 0.5;"
    assert str(Property(P(">", 0, F(a)), name="x")) == '"x": P>0 [ F "a" ]'


PRISM_FILE = """\
// Regression properties in PRISM's style.
const int H = 4;
const double p = 0.25;
const K = H + 1;          // untyped: int
const bool strict;
const int N;              /* set on the command line */

// RESULT: false
"bounded_fail": P<=0.5 [ true U<=H "Fail" ];

// RESULT: [0.649,0.6839]
"max_fail": Pmax=? [ F<=H "Fail" ];

/* a block comment
   over lines */
// RESULT: 5/7
Pmin=? [ F<K "Fail" ];

// RESULT: 0.5
// RESULT (N=2): 0.125
// RESULT (N=3): 0.0625
"sweep": P=? [ G<=N !"Fail" ];

// RESULT: Error:bound
"bad": P>=1-p [ X "init" ];

// RESULT: true
P>=p [ "safe" W "goal" ] & !"Fail"
"""


def test_prism_style_property_file():
    pf = parse_properties(PRISM_FILE)
    assert [c.name for c in pf.constants] == ["H", "p", "K", "strict", "N"]
    assert [c.type for c in pf.constants] == ["int", "double", "int", "bool", "int"]
    assert pf.constants[2].value == Arith("+", H, Number(1))
    assert pf.constants[3].value is None
    names = [q.name for q in pf.properties]
    assert names == ["bounded_fail", "max_fail", None, "sweep", "bad", None]
    expected = [q.expected for q in pf.properties]
    assert expected == [ExpectedBool(False), ExpectedInterval(0.649, 0.6839), ExpectedValue(5 / 7),
                        ExpectedValue(0.5), ExpectedError("bound"), ExpectedBool(True)]
    first = pf.properties[0]
    assert (first.line, first.column) == (9, 1)
    assert first.source == '"bounded_fail": P<=0.5 [ true U<=H "Fail" ]'
    assert pf.properties[2].line == 17 and pf.properties[2].source == 'Pmin=? [ F<K "Fail" ]'
    assert pf.properties[5].formula == And(P(">=", p, WeakUntil(Label("safe"), Label("goal"))), Not(Label("Fail")))
    # printing the file and reading it back gives the same file
    assert parse_properties(str(pf)) == pf
    assert constant_values(pf) == {"H": 4, "p": 0.25, "K": 5}
    assert constant_values(pf, {"N": "3", "strict": "true"}) == {"H": 4, "p": 0.25, "K": 5, "N": 3, "strict": True}


def test_result_comment_per_valuation():
    pf = load_properties(PRISM_FILE, constants={"N": "3"})
    assert pf.properties[3].expected == ExpectedValue(0.0625)
    assert load_properties(PRISM_FILE, constants={"N": 2}).properties[3].expected == ExpectedValue(0.125)
    assert load_properties(PRISM_FILE, constants={"N": 7}).properties[3].expected == ExpectedValue(0.5)


@pytest.mark.parametrize("comment,expected", [
    ("0.5", ExpectedValue(0.5)), ("5/7", ExpectedValue(5 / 7)), ("1e-3", ExpectedValue(0.001)),
    ("[0.1, 0.2]", ExpectedInterval(0.1, 0.2)), ("[1/3,1/2]", ExpectedInterval(1 / 3, 0.5)),
    ("true", ExpectedBool(True)), ("FALSE", ExpectedBool(False)), ("Error", ExpectedError("")),
    ("Error: nested", ExpectedError("nested")), ("?", None), ("~0.25", ExpectedValue(0.25)),
])
def test_result_values(comment, expected):
    pf = parse_properties(f'// RESULT: {comment}\nP=? [ F "a" ];')
    assert pf.properties[0].expected == expected


def test_result_comments_attach_to_the_next_property_only():
    pf = parse_properties('P=? [ F "a" ]; // RESULT: 0.3\n"n": P=? [ F "b" ];\nP=? [ F "c" ];\n// RESULT: 1\n')
    assert [q.expected for q in pf.properties] == [None, ExpectedValue(0.3), None]
    # a RESULT inside a string is not a comment
    pf = parse_properties('"// RESULT: 1": P=? [ F "a" ];')
    assert pf.properties[0].name == "// RESULT: 1" and pf.properties[0].expected is None


def test_constants_resolve_and_step_limit():
    pf = load_properties(PRISM_FILE, constants={"N": "2"})
    values = constant_values(pf)
    bounded = resolve(pf.properties[0].formula, values)
    assert bounded == P("<=", 0.5, Until(BoolLiteral(True), Label("Fail"), le(4)))
    assert step_limit(bounded.path.bound) == 4
    strict = resolve(pf.properties[2].formula, values)
    assert strict.path.bound == lt(5) and step_limit(strict.path.bound) == 4
    assert step_limit(None) is None
    bad = resolve(pf.properties[4].formula, values)
    assert bad.threshold == Number(0.75)
    assert isinstance(resolve(pf.properties[3].formula, values).path.bound.value.value, int)
    with pytest.raises(SpecError, match="constant N has no value"):
        resolve(parse_properties(PRISM_FILE).properties[3].formula, constant_values(parse_properties(PRISM_FILE)))


def test_resolve_checks_values():
    f = parse('P<=p [ F<=k "a" ]')
    with pytest.raises(SpecError, match=r"probability threshold p = 1.5 is outside \[0, 1\]") as err:
        resolve(f, {"p": 1.5, "k": 2})
    assert (err.value.line, err.value.column) == (1, 4)
    with pytest.raises(SpecError, match="not an integer"):
        resolve(f, {"p": 0.5, "k": 2.5})
    with pytest.raises(SpecError, match="negative"):
        resolve(f, {"p": 0.5, "k": -1})
    with pytest.raises(SpecError, match="no value"):
        resolve(f, {"p": 0.5})
    with pytest.raises(SpecError, match="<0 allows no step"):
        step_limit(StepBound(True, Number(0)))
    with pytest.raises(SpecError, match="no value"):
        step_limit(StepBound(False, ConstRef("k")))


def test_load_properties_overrides():
    text = 'const int K;\nconst double q = 0.2;\n"x": P<=q [ F<=K "a" ];'
    pf = load_properties(text, constants={"K": "7", "q": "0.4"})
    assert pf.constants == (ConstDecl("K", "int", Number(7)), ConstDecl("q", "double", Number(0.4)))
    assert constant_values(pf) == {"K": 7, "q": 0.4}
    # undeclared but used constants may come from --const
    pf = load_properties('P<=p [ F<=K "a" ]', constants={"p": "0.3", "K": "2"})
    assert constant_values(pf) == {"p": 0.3, "K": 2}
    assert resolve(pf.properties[0].formula, constant_values(pf)) == P("<=", 0.3, F(a, le(2)))
    with pytest.raises(SpecError, match="declared int but the value 2.5 is not an integer"):
        load_properties(text, constants={"K": "2.5"})
    with pytest.raises(SpecError, match="neither declare nor use a constant Z"):
        load_properties(text, constants={"Z": "1"})
    with pytest.raises(SpecError, match="expected a number"):
        load_properties(text, constants={"K": "four"})
    with pytest.raises(SpecError, match=r"outside \[0, 1\]") as err:
        load_properties(text, constants={"q": "2"})
    assert (err.value.line, err.value.column) == (3, 9)


def test_load_properties_reads_files(tmp_path):
    path = tmp_path / "example.props"
    path.write_text(PRISM_FILE, encoding="utf-8")
    assert load_properties(str(path)) == parse_properties(PRISM_FILE)
    with pytest.raises(SpecError, match="not found"):
        load_properties(str(tmp_path / "missing.pctl"))
    (tmp_path / "bin.pctl").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(SpecError, match="UTF-8"):
        load_properties(str(tmp_path / "bin.pctl"))


def test_shipped_specs_parse_and_round_trip():
    files = sorted((ROOT / "specs").rglob("*.pctl")) + sorted((ROOT / "specs").rglob("*.props"))
    assert any(f.name == "paper-example.pctl" for f in files)
    for path in files:
        pf = load_properties(str(path))
        assert parse_properties(str(pf)) == pf, path


def test_paper_example():
    pf = load_properties(str(ROOT / "specs" / "paper-example.pctl"))
    assert [q.name for q in pf.properties] == ["bounded_fail", "max_fail", "min_fail"]
    assert pf.properties[1].expected == ExpectedInterval(0.649, 0.6839)
    assert str(pf.properties[0]) == '"bounded_fail": P<=0.5 [ true U<=H "Fail" ]'


def test_json_view():
    data = to_data(parse('P<=0.5 [ F<=k "a" ]'))
    assert data == {"node": "ProbBound", "comparison": "<=", "threshold": {"node": "Number", "value": 0.5},
                    "path": {"node": "Eventually", "operand": {"node": "Label", "name": "a"},
                             "bound": {"node": "StepBound", "strict": False,
                                       "value": {"node": "ConstRef", "name": "k"}}}}


def test_grammar_is_found_in_the_checkout():
    assert grammar_path() == ROOT / "grammars" / "pctl.lark"
    assert grammar_path().is_file()


def test_parsing_is_thread_safe():
    from concurrent.futures import ThreadPoolExecutor

    texts = [g[0] for g in GOLDEN] * 20
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(parse, texts))
    assert results == [g[1] for g in GOLDEN] * 20
