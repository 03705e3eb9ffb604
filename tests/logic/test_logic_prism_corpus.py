"""An adversarial corpus of PRISM-style properties (PRISM's own property-file idioms).

Well-formed formulas must parse, print canonically and read back equal;
malformed ones must raise a SpecError carrying line, column and a caret.
"""

from __future__ import annotations

import pytest

from pctl_varpomdp.errors import SpecError, UnsupportedConstructError
from pctl_varpomdp.logic import (
    ConstRef, Eventually, Label, Not, Number, ProbBound, ProbQuery, StepBound, Until, constant_values, parse,
    parse_properties, resolve,
)

# (text, canonical text)
GOOD = [
    ('P>=1 [ F "goal" ]', 'P>=1 [ F "goal" ]'),
    ('P=? [ !"fail" U<=k "done" ]', 'P=? [ !"fail" U<=k "done" ]'),
    ('Pmin=? [ X !"a" ]', 'Pmin=? [ X !"a" ]'),
    ('P<0.01 [ G<=5 !"crash" ]', 'P<0.01 [ G<=5 !"crash" ]'),
    ('P min=? [ F "a" ]', 'Pmin=? [ F "a" ]'),  # PRISM's spaced spelling
    ('P max =? [ F<=3 "a" ]', 'Pmax=? [ F<=3 "a" ]'),
    ('P>=1e-3 [ F "a" ]', 'P>=0.001 [ F "a" ]'),
    ('P>=.5 [ F "a" ]', 'P>=0.5 [ F "a" ]'),
    ('P>=5/7 [F "a"]', 'P>=(5 / 7) [ F "a" ]'),
    ('P>=1. [F "a"]', 'P>=1.0 [ F "a" ]'),
    ('P>=1E-2 [F "a"]', 'P>=0.01 [ F "a" ]'),
    ('P>=1-1/3 [F "a"]', 'P>=(1 - 1 / 3) [ F "a" ]'),
    ('P>=0.5[F"a"]', 'P>=0.5 [ F "a" ]'),
    ('P>=1[F"goal"]', 'P>=1 [ F "goal" ]'),
    ('P=?[!"fail"U<=k"done"]', 'P=? [ !"fail" U<=k "done" ]'),
    ('Pmin=?[X!"a"]', 'Pmin=? [ X !"a" ]'),
    ('P<0.01[G<=5!"crash"]', 'P<0.01 [ G<=5 !"crash" ]'),
    ('P>=0.5\n[\nF\n"a"\n]', 'P>=0.5 [ F "a" ]'),
    ('P >=\t0.5 [ F\u00a0"a" ]', 'P>=0.5 [ F "a" ]'),
    ('P>=0.5 [ F /* c */ "a" ]', 'P>=0.5 [ F "a" ]'),
    ('P>=/*x*/0.5/*y*/[/*z*/F/**/"a"/***/]', 'P>=0.5 [ F "a" ]'),
    ('P>=0.5 // c\n [ F "a" ]', 'P>=0.5 [ F "a" ]'),
    ('P>=0.5 [ F "a//b" ]', 'P>=0.5 [ F "a//b" ]'),
    ('P>=0.5 [ F "a/*b" ]', 'P>=0.5 [ F "a/*b" ]'),
    ('P>=0.5 [ "init" U "a" ]', 'P>=0.5 [ "init" U "a" ]'),
    ('Pmax=? [ "a" W<=3 "b" ]', 'Pmax=? [ "a" W<=3 "b" ]'),
    ('Pmin=? [ "a" R "b" ]', 'Pmin=? [ "a" R "b" ]'),
    ('P>=0.5 [ "a" R<=3 "b" ]', 'P>=0.5 [ "a" R<=3 "b" ]'),
    ('P>0 [ F "a" & "b" ]', 'P>0 [ F ("a" & "b") ]'),  # logical binds tighter than temporal
    ('P>=0.5 [ F "a" <=> "b" ]', 'P>=0.5 [ F ("a" <=> "b") ]'),
    ('P>=0.5 [ F ("a" | "b") & "c" ]', 'P>=0.5 [ F (("a" | "b") & "c") ]'),
    ('P>0 [ F !!"a" ]', 'P>0 [ F !!"a" ]'),
    ('!P>0 [ F "a" ]', '!P>0 [ F "a" ]'),
    ('"a" => "b" => "c"', '"a" => "b" => "c"'),
    ('("a" => "b") => "c"', '("a" => "b") => "c"'),
    ('P>=0.5 [ X P>=0.5 [ F "a" ] ]', 'P>=0.5 [ X P>=0.5 [ F "a" ] ]'),
    ('P>=0.5 [ F<=3 P>=0.5 [ G "b" ] ]', 'P>=0.5 [ F<=3 P>=0.5 [ G "b" ] ]'),
    ('P>=0.5 [ F<=k+1 "a" ]', 'P>=0.5 [ F<=(k + 1) "a" ]'),
    ('P>=0.5 [F<(2*k) "a"]', 'P>=0.5 [ F<(2 * k) "a" ]'),
    ('P>=0.5 [ F<=k ("b") & "c" ]', 'P>=0.5 [ F<=k ("b" & "c") ]'),
    ('P>=0.5 [ F <= 3 "b" ]', 'P>=0.5 [ F<=3 "b" ]'),
    ('P>= 0.5 [ true U false ]', 'P>=0.5 [ true U false ]'),
    ('true', 'true'),
    ('"a"', '"a"'),
    ('P>=0.5 [ F "é" ]', 'P>=0.5 [ F "é" ]'),
    ('"α" | P<=0.2 [ G "ß ∂" ]', '"α" | P<=0.2 [ G "ß ∂" ]'),
    ('P>=0.5 [ F "a\\"b" ]', 'P>=0.5 [ F "a\\"b" ]'),
    ('P>=0.5 [ F<=0 "a" ]', 'P>=0.5 [ F<=0 "a" ]'),
    ('(P>=0.5 [ F "a" ])', 'P>=0.5 [ F "a" ]'),
    ('P>=0.5 [ (F "a") ]', 'P>=0.5 [ F "a" ]'),
    ('P=? [ F "a" ] ;', 'P=? [ F "a" ]'),
    ('P >= 0.5 [ F "a" ] => P < 0.1 [ G !"b" ]', 'P>=0.5 [ F "a" ] => P<0.1 [ G !"b" ]'),
    ('P>=0.5 [ F "a" ] | "b" & "c"', 'P>=0.5 [ F "a" ] | "b" & "c"'),
    ('P>=00.5 [F "a"]', 'P>=0.5 [ F "a" ]'),
    ('P>=0.5 [F<=99999999999999999999 "a"]', 'P>=0.5 [ F<=99999999999999999999 "a" ]'),
]


@pytest.mark.parametrize("text,canonical", GOOD, ids=[g[0][:40] for g in GOOD])
def test_good_formulas_parse_and_round_trip(text, canonical):
    f = parse(text)
    assert str(f) == canonical
    assert parse(str(f)) == f
    assert parse(canonical) == f


def test_spaced_min_max_queries_mean_pmin_pmax():
    assert parse('P min=? [ F "a" ]') == parse('Pmin=? [ F "a" ]') == ProbQuery("min", Eventually(Label("a"), None))
    assert parse('P max=? [ F "a" ]').optimum == "max"


def test_shapes_of_prism_idioms():
    f = parse('P=? [ !"fail" U<=k "done" ]')
    assert f == ProbQuery(None, Until(Not(Label("fail")), Label("done"), StepBound(False, ConstRef("k"))))
    assert parse('P>=1 [ F "goal" ]') == ProbBound(">=", Number(1), Eventually(Label("goal"), None))
    assert isinstance(parse('P>=1e-3 [ F "a" ]').threshold.value, float)


# (text, line, column, words in the message)
BAD = [
    ('P>=1.5 [F "a"]', 1, 4, "outside [0, 1]"),
    ('P>=1e999 [F "a"]', 1, 4, "outside [0, 1]"),
    ('P>=1/0 [F "a"]', 1, 4, "division by zero"),
    ('P>= [F "a"]', 1, 5, "number"),
    ('P [F "a"]', 1, 3, "comparison"),
    ('P>=0.5 F "a"', 1, 8, "'['"),
    ('P>=0.5 [ F "a" ', 1, 15, "']'"),
    ('P>=0.5 [ F "a" ]]', 1, 17, "unexpected"),
    ('P>=0.5 [ G F "a" ]', 1, 12, "not supported"),
    ('P>=0.5 [ X X "a" ]', 1, 12, "not supported"),
    ('P>=0.5 [ "a" U "b" U "c" ]', 1, 20, "do not chain"),
    ('P>=0.5 [ F "a" U "b" ]', 1, 10, "not supported"),
    ('P=? [ F "a" & F "b" ]', 1, 15, "unexpected 'F'"),
    ('P>=0.5 [ F<=1.0 "a" ]', 1, 13, "not an integer"),
    ('P<=0.5 [ F<=2.5 "a" ]', 1, 13, "not an integer"),
    ('P>=0.5 [ F<=-1 "a" ]', 1, 13, "negative"),
    ('P>=0.5 [ F<0 "a" ]', 1, 12, "<0"),
    ('P>=0.5 [ true U<=1/0 "a" ]', 1, 18, "division by zero"),
    ('P>=0.5 [ F>=3 "a" ]', 1, 11, "not supported"),
    ('P>=0.5 [ F[1,3] "a" ]', 1, 11, "not supported"),
    ('P>=0.5 [ F=3 "a" ]', 1, 11, "not supported"),
    ('P>=0.5 [ X<=2 "a" ]', 1, 11, "unexpected '<='"),
    ('Pmax>=0.5 [F "a"]', 1, 5, "'=?'"),
    ('P min>=0.5 [F "a"]', 1, 6, "'=?'"),
    ('P=? [ F "a" ] + 1', 1, 15, "unexpected '+'"),
    ('P>=0.5 [ F a ]', 1, 12, "quoted"),
    ("P>=0.5 [ F 'a' ]", 1, 12, "double quotes"),
    ('P>=0.5 [ F "a\n" ]', 1, 12, "unterminated"),
    ('P≥0.5 [F "a"]', 1, 2, "'≥'"),
    ('P>=0,5 [F "a"]', 1, 5, "','"),
    ('P>=0.5e [F "a"]', 1, 7, "unexpected name 'e'"),
    ('', 1, 1, "empty input"),
    ('  \n\t ', 1, 1, "empty input"),
    ('// only a comment', 1, 1, "only comments"),
    ('/* only */', 1, 1, "only comments"),
    ('P>=0.5 [ F "a" ] /* unterminated', 1, 18, "unterminated comment"),
    ('P>=0.5 [ F "a" ] */', 1, 18, "unexpected '*'"),
    ('R=? [ F "a" ]', 1, 1, "not supported"),
    ('R{"time"}min=? [ F "a" ]', 1, 1, "not supported"),
    ('S=? [ "a" ]', 1, 1, "not supported"),
    ('filter(max, P=? [ F "a" ], "init")', 1, 1, "not supported"),
    ('P=? [ F<=10 "a" {"init"} ]', 1, 17, "not supported"),
    ('E [ F "a" ]', 1, 1, "not supported"),
    ('A [ G "a" ]', 1, 1, "not supported"),
    ('"a" & P=? [F "b"]', 1, 7, "query"),
    ('P=? [ F P=? [F "a"] ]', 1, 9, "query"),
    ('F "a"', 1, 1, "outside a P operator"),
    ('P>=0.5 [ "a" ]', 1, 10, "path formula"),
    ('p>=0.5 [F "a"]', 1, 1, "written P"),
    ('P>=0.5 [f "a"]', 1, 9, "capitals"),
    ('P>=0.5 [ F<=1+ "a" ]', 1, 16, "after '+'"),
    ('P>=0.5 [ F "" ]', 1, 12, "empty label"),
    ('P>=0.5 [ F "a" ]\u200b', 1, 17, "U+200B"),
    ('P>=0.5 [ F "a" ] ? true : false', 1, 18, "unexpected '?'"),
    ('P>=0.5 [ F "a" ];;', 1, 18, "unexpected ';'"),  # one formula: `;;` is a list
    ('\n\n   P>=0.5 [ F "a" ] &', 3, 22, "end of input"),
]


@pytest.mark.parametrize("text,line,column,words", BAD, ids=[b[0][:40] for b in BAD])
def test_malformed_formulas_are_rejected_with_positions(text, line, column, words):
    with pytest.raises(SpecError) as info:
        parse(text)
    _assert_positioned(info.value, line, column, words)


def _assert_positioned(err, line, column, words):
    assert (err.line, err.column) == (line, column), str(err)
    assert words in str(err)
    assert str(err).startswith(f"line {line}, column {column}:")
    assert "^" in (err.context or "")


def test_unsupported_constructs_say_not_supported():
    for text in ('R=? [ F "a" ]', 'S=? [ "a" ]', 'filter(max, P=? [ F "a" ])', 'P>=0.5 [ F>=3 "a" ]'):
        with pytest.raises(UnsupportedConstructError):
            parse(text)


# ----------------------------------------------------------- property files
FILES_GOOD = [
    ("// hello\n/* block\n comment */\n", 0),
    ("", 0),
    ('P>=1 [ F "goal" ]', 1),  # last `;` may be omitted
    ('P>=1 [ F "goal" ];;', 1),  # PRISM: a property may be followed by several `;`
    ('P>=1 [ F "goal" ];; P=? [F "a"];', 2),
    ('"safe": P<0.01 [ G<=5 !"crash" ];\n"live": P>=1 [ F "goal" ];', 2),
    ('P>=/*x*/0.5/*y*/[/*z*/F/**/"a"/***/]//end\n;//x\n/* */', 1),
    ('"sûr": P>=0.5 [ F "α" ];', 1),
    ('\ufeffP>=0.5 [F "a"];', 1),
    ('P>=0.5 [F "a"];\r\nP>=0.5 [F "b"];\r\n', 2),
    ('"init": P>=0.5 [F "a"];', 1),
    ('P>=0.5\n [\n  "a"\n  U<=3\n  "b"\n ];', 1),
    ('P>=0.5 [F "a"]; "x": P>=0.5 [F "b"];', 2),
    ('const int k; P>=0.5 [F<=k "a"];', 1),
    ('const bool b = true; P>=0.5 [F "a"];', 1),
    ('P>=0.5 [F "a"]; // trailing comment without newline', 1),
]


@pytest.mark.parametrize("text,count", FILES_GOOD, ids=[f[0][:40] for f in FILES_GOOD])
def test_good_files_parse_and_round_trip(text, count):
    pf = parse_properties(text)
    assert len(pf.properties) == count
    assert parse_properties(str(pf)) == pf


def test_constant_expressions_and_types():
    pf = parse_properties('const int k = 2*3+1;\nconst double p = 1/2;\nconst q = 5/7;\nconst int j = m - 1;\n'
                          'const m = 3;\nP>=p [ F<=k "a" ];\nP<=p/2 [ G<k-j "b" ];\nP>=q [ F<=j "a" ];')
    values = constant_values(pf)
    assert values == {"k": 7, "p": 0.5, "q": 5 / 7, "m": 3, "j": 2}
    assert type(values["k"]) is int and type(values["j"]) is int and type(values["p"]) is float
    assert {c.name: c.type for c in pf.constants} == {"k": "int", "p": "double", "q": "double", "j": "int",
                                                      "m": "int"}
    r = resolve(pf.properties[1].formula, values)
    assert r.threshold == Number(0.25) and r.path.bound == StepBound(True, Number(5))
    assert parse_properties(str(pf)) == pf
    assert constant_values(parse_properties(str(pf))) == values


def test_result_comments_with_fractions_and_intervals():
    pf = parse_properties('// RESULT: 5/7\nP=? [ F "a" ];\n// RESULT: true\nP>=0.5 [F "a"];\n'
                          '// RESULT: [0.1,0.2]\nPmax=? [F "a"];\n// RESULT: 1e-3\nPmin=? [F "a"];')
    assert [type(p.expected).__name__ for p in pf.properties] == [
        "ExpectedValue", "ExpectedBool", "ExpectedInterval", "ExpectedValue"]
    assert pf.properties[0].expected.value == pytest.approx(5 / 7)
    assert parse_properties(str(pf)) == pf


FILES_BAD = [
    ('const int k = j+1; const int j = k; P>=0.5 [ F<=k "a" ];', 1, 11, "in terms of itself"),
    ('const int k = 3; const int k = 4; P>=0.5 [ F<=k "a" ];', 1, 28, "declared twice"),
    ('"a": P>=0.5 [ F "a" ];\n"a": P>=0.5 [ F "b" ];', 2, 1, "used twice"),
    ('P>=0.5 [ F<=k "a" ];', 1, 13, "undefined constant k"),
    ('const int k = 1.5; P>=0.5 [F<=k "a"];', 1, 11, "not an integer"),
    ('const int k = 6/2; P>=0.5 [F<=k "a"];', 1, 11, "not an integer"),  # `/` is always double (PRISM)
    ('const double p = 2; P>=p [F "a"];', 1, 24, "outside [0, 1]"),
    ('const int k = -1; P>=0.5 [F<=k "a"];', 1, 30, "negative"),
    ('const int = 3;', 1, 11, "constant name"),
    ('const int min = 3;', 1, 11, "constant name"),
    ('formula f = x>2; P>=0.5 [F "a"];', 1, 1, "not supported"),
    ('label "a" = x>2; P>=0.5 [F "a"];', 1, 1, "not supported"),
    ('"x" P>=0.5 [F "b"];', 1, 5, "unexpected 'P'"),
    ('"x":;', 1, 5, "unexpected ';'"),
    ('; P>=0.5 [F "a"];', 1, 1, "unexpected ';'"),
    ('P>=0.5 [F "a"]\nP>=0.5 [F "b"];', 2, 1, "';'"),
    ('/* a /* b */ c */ P>=0.5 [F "a"];', 1, 14, "unexpected name 'c'"),  # block comments do not nest
    ('P>=0.5 [F "a"];\n\n  P>=0.5 [ F "a" ] ]', 3, 20, "unexpected ']'"),
    ('// RESULT: maybe\nP=? [ F "a" ];', 1, 1, "RESULT"),
]


@pytest.mark.parametrize("text,line,column,words", FILES_BAD, ids=[f[0][:40] for f in FILES_BAD])
def test_malformed_files_are_rejected_with_positions(text, line, column, words):
    with pytest.raises(SpecError) as info:
        parse_properties(text)
    _assert_positioned(info.value, line, column, words)
