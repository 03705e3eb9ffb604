"""Malformed corpus: every bad input is rejected with the right error class,
line, column, caret context and a message in words."""

from __future__ import annotations

import pytest

from pctl_varpomdp.errors import SpecError, SpecSyntaxError, UnsupportedConstructError
from pctl_varpomdp.logic import load_properties, parse, parse_properties

SYN, SEM, UNS = SpecSyntaxError, SpecError, UnsupportedConstructError

# (text, error class, line, column, words the message must contain)
FORMULAS = [
    ("", SYN, 1, 1, "empty input"),
    ("   \n  ", SYN, 1, 1, "empty input"),
    ("// nothing here", SYN, 1, 1, "only comments"),
    ('P<=0.5 [ F "a"', SYN, 1, 15, "expected ']'"),
    ('P<=0.5 [ ]', SYN, 1, 10, "expected a path formula"),
    ('P<=0.5 [ ; ]', SYN, 1, 10, "path formula such as F<=k"),
    ('P<=0.5 F "a"', SYN, 1, 8, "expected '['"),
    ('P [ F "a" ]', SYN, 1, 3, "a comparison (<=, <, >=, >) or '=?'"),
    ('P<= [ F "a" ]', SYN, 1, 5, "a number or constant after '<='"),
    ('P=0.5 [ F "a" ]', SYN, 1, 3, "'?'"),
    ('Pmax<=0.5 [ F "a" ]', SYN, 1, 5, "'=?' after 'Pmax'"),
    ('Pmin>0.5 [ F "a" ]', SYN, 1, 5, "'=?' after 'Pmin'"),
    ('P>=0.5 [ F ]', SYN, 1, 12, "operand of 'F'"),
    ('P>=0.5 [ F<= "a" ]', SYN, 1, 14, "a number"),
    ('P>=0.5 [ "a" U ]', SYN, 1, 16, "operand of 'U'"),
    ('P>=0.5 [ F x ]', SYN, 1, 12, 'labels are quoted: "x"'),
    ("P>=0.5 [ F 'a' ]", SYN, 1, 12, "double quotes"),
    ('P>=0.5 [ F "a ]', SYN, 1, 12, "unterminated string"),
    ('P>=0.5 [ F "a" ] /* open', SYN, 1, 18, "unterminated comment"),
    ('P>=0.5 [ F "a" & ]', SYN, 1, 18, "after '&'"),
    ('P>=0.5 [ F "a" ] "b"', SYN, 1, 18, "end of input"),
    ('P>=0.5 [ F "a" ] ]', SYN, 1, 18, "end of input"),
    ('("a" & "b"', SYN, 1, 11, "')'"),
    ('"a" "b"', SYN, 1, 5, "operator such as & or | missing"),
    ('P>=0.5 [ F é ]', SYN, 1, 12, "character 'é'"),
    ('P>=0.5 [ F\x00"a" ]', SYN, 1, 11, "U+0000"),
    ('P>=0.5 [ F "a" ] ; P>=0.2 [ G "b" ]', SYN, 1, 20, "end of input"),
    ('"x": P>=0.5 [ F "a" ]', SYN, 1, 4, "property names are only allowed in property files"),
    ('P>=0.5 [ X<=3 "a" ]', SYN, 1, 11, "operand of 'X'"),
    ('"a" => F "b"', SYN, 1, 8, "temporal operators inside logical ones need parentheses"),
    ('P=? [ F "a" & F "b" ]', SYN, 1, 15, "after '&'"),
    ('P>=0.5 [ F "" ]', SYN, 1, 12, "empty label"),
    # PCTL placement of temporal operators
    ('"a" U "b" U "c"', SYN, 1, 11, "do not chain"),
    ('P=? [ "a" U "b" U "c" ]', SYN, 1, 17, "do not chain"),
    ('P>=0.5 [ "a" W<=2 "b" R "c" ]', SYN, 1, 23, "do not chain"),
    ('P>=0.5 [ "a" U\n"b"\n  U "c" ]', SYN, 3, 3, "do not chain"),
    ('F "a"', SYN, 1, 1, "outside a P operator"),
    ('"a" U<=3 "b"', SYN, 1, 5, "outside a P operator"),
    ('P>=0.5 [ "a" ]', SYN, 1, 10, "needs a path formula"),
    ('P>=0.5 [ P>=0.2 [ F "a" ] ]', SYN, 1, 10, "needs a path formula"),
    ('P>=0.5 [ F G "a" ]', UNS, 1, 12, "not supported"),
    ('P>=0.5 [ X X "a" ]', UNS, 1, 12, "not supported"),
    ('P=? [ (F "a") & (F "b") ]', UNS, 1, 8, "not supported"),
    ('P=? [ !(F "a") ]', UNS, 1, 9, "not supported"),
    ('P>=0.5 [ ("a" U "b") U "c" ]', UNS, 1, 15, "not supported"),
    ('P>=0.5 [ "a" U (F "b") ]', UNS, 1, 17, "not supported"),
    ('"a" & P=? [ F "b" ]', SEM, 1, 7, "is a query"),
    ('P>=0.5 [ F P=? [ F "b" ] ]', SEM, 1, 12, "is a query"),
    # values
    ('P>=1.5 [ F "a" ]', SEM, 1, 4, "outside [0, 1]"),
    ('P<-0.1 [ F "a" ]', SEM, 1, 3, "outside [0, 1]"),
    ('P<=2/3+1 [ F "a" ]', SEM, 1, 4, "outside [0, 1]"),
    ('P>=1e999 [ F "a" ]', SEM, 1, 4, "outside [0, 1]"),
    ('P>=0.5 [ F<=-1 "a" ]', SEM, 1, 13, "negative"),
    ('P>=0.5 [ F<=2.5 "a" ]', SEM, 1, 13, "not an integer"),
    ('P>=0.5 [ "a" U<=4/2 "b" ]', SEM, 1, 17, "not an integer"),
    ('P>=0.5 [ G<0 "a" ]', SEM, 1, 12, "no step"),
    ('P>=0.5 [ F<=1/0 "a" ]', SEM, 1, 13, "division by zero"),
    ('P>=0.5 [ F<=' + "9" * 5000 + ' "a" ]', SYN, 1, 13, "too many digits"),
    ('P>=0.5 [ F<=S "a" ]', SYN, 1, 13, "reserved word"),
    ("!" * 400 + '"a"', SYN, 1, 251, "nested too deeply"),
    # PRISM constructs outside PCTL
    ('R{"r"}=? [ F "a" ]', UNS, 1, 1, "reward"),
    ('R=? [ F "a" ]', UNS, 1, 1, "reward"),
    ('R<=5 [ F "a" ]', UNS, 1, 1, "reward"),
    ('Rmax=? [ F "a" ]', UNS, 1, 1, "reward"),
    ('"a" & R{"time"}<3 [ C<=5 ]', UNS, 1, 7, "reward"),
    ('S=? [ "a" ]', UNS, 1, 1, "steady-state"),
    ('S<0.1 [ "a" ]', UNS, 1, 1, "steady-state"),
    ('E [ F "a" ]', UNS, 1, 1, "path quantifier E"),
    ('A [ G "a" ]', UNS, 1, 1, "path quantifier A"),
    ('filter(max, P=? [ F "a" ])', UNS, 1, 1, "filter"),
    ('multi(P>=0.5 [ F "a" ], P>=0.5 [ F "b" ])', UNS, 1, 1, "multi"),
    ('<<1>> P>=0.5 [ F "a" ]', UNS, 1, 1, "<<...>>"),
    ('P>=0.5 [ F>=2 "a" ]', UNS, 1, 11, "only upper step bounds"),
    ('P>=0.5 [ F>2 "a" ]', UNS, 1, 11, "only upper step bounds"),
    ('P>=0.5 [ F=3 "a" ]', UNS, 1, 11, "only upper step bounds"),
    ('P>=0.5 [ "a" U[1,5] "b" ]', UNS, 1, 15, "only upper step bounds"),
    ('P=? [ F "a" {"init"}{max} ]', UNS, 1, 13, "not supported"),
]


def _check(err: SpecError, text: str, cls, line: int, column: int, words: str) -> None:
    assert type(err) is cls, f"{type(err).__name__}: {err}"
    assert (err.line, err.column) == (line, column), str(err)
    assert words in err.message, err.message
    if cls is UNS:
        assert "not supported" in err.message
    assert str(err).startswith(f"line {line}, column {column}: ")
    # the context is the source line and a caret under the column
    src, caret = err.context.split("\n")
    assert caret.rstrip().endswith("^")
    if len(text.split("\n")[line - 1]) <= 100:
        assert src == "  " + "".join(ch if ch.isprintable() or ch == "\t" else "?"
                                     for ch in text.split("\n")[line - 1])
        assert len(caret) - 3 == column - 1


@pytest.mark.parametrize("text,cls,line,column,words", FORMULAS, ids=[f[0][:40] for f in FORMULAS])
def test_malformed_formula(text, cls, line, column, words):
    with pytest.raises(SpecError) as info:
        parse(text)
    _check(info.value, text, cls, line, column, words)


FILES = [
    ('const int H = 4;\nconst int H = 5;\nP>=0.5 [ F<=H "a" ];', SEM, 2, 11, "declared twice"),
    ('"a1": P>=0.5 [ F "a" ];\n"a1": P>=0.5 [ G "a" ];', SEM, 2, 1, "used twice"),
    ('const int H = 4;\nP>=0.5 [ F<=K "a" ];', SEM, 2, 13, "undefined constant K"),
    ('const double p = 0.7;\n\n"x": P<=p+0.5 [ F "a" ];', SEM, 3, 9, "p + 0.5 = 1.2 is outside [0, 1]"),
    ('const double p = 0.5;\nP>=0.5 [ F<=p "a" ];', SEM, 2, 13, "not an integer"),
    ('const int H = -2;\nP>=0.5 [ F<=H "a" ];', SEM, 2, 13, "negative"),
    ('const int H = 2.5;\nP>=0.5 [ F<=H "a" ];', SEM, 1, 11, "not an integer"),
    ('const int A1 = B1;\nconst int B1 = A1;\nP>=0.5 [ F<=A1 "a" ];', SEM, 1, 11, "in terms of itself"),
    ('const int H = true;\n', SEM, 1, 11, "needs a number"),
    ('const bool b = 1;\n', SEM, 1, 12, "true or false"),
    ('const int S = 1;\n', SYN, 1, 11, "reserved word"),
    ('const int F = 1;\n', SYN, 1, 11, "constant name"),
    ('const int H = 4\nP>=0.5 [ F<=H "a" ];', SYN, 2, 1, "';'"),
    ('P>=0.5 [ F "a" ]\nP>=0.5 [ G "a" ];', SYN, 2, 1, "';'"),
    ('; P>=0.5 [ F "a" ];', SYN, 1, 1, "unexpected ';'"),  # PRISM: `;` only after a statement
    ('P min>=0.5 [ F "a" ];', SYN, 1, 6, "'=?'"),
    ('"": P>=0.5 [ F "a" ];', SYN, 1, 1, "empty property name"),
    ('// RESULT: maybe\nP=? [ F "a" ];', SEM, 1, 1, "unrecognised RESULT value"),
    ('// RESULT: [0.5,0.2]\nP=? [ F "a" ];', SEM, 1, 1, "low > high"),
    ('// RESULT (K): 1\nP=? [ F "a" ];', SEM, 1, 1, "(K=2,H=3)"),
    ('label "x" = true;\nP=? [ F "x" ];', UNS, 1, 1, "'label' definitions"),
    ('P=? [ F "a" ];\nformula f = 1;', UNS, 2, 1, "'formula' definitions"),
    ('P=? [ F "a" ];\n\n  R{"r"}=? [ F "a" ];', UNS, 3, 3, "reward"),
    ('const int N;\n// RESULT: 1\n"ok": P=? [ F<=N "a" ];\n"q": P>=0.5 [ "a" U<=N "b" U "c" ];', SYN, 4, 28,
     "do not chain"),
]


@pytest.mark.parametrize("text,cls,line,column,words", FILES, ids=[f[0][:40] for f in FILES])
def test_malformed_property_file(text, cls, line, column, words):
    with pytest.raises(SpecError) as info:
        parse_properties(text)
    _check(info.value, text, cls, line, column, words)


def test_const_override_errors_name_the_option():
    with pytest.raises(SpecError, match=r"^--const H=x: expected a number"):
        load_properties('const int H;\nP>=0.5 [ F<=H "a" ];', constants={"H": "x"})
    with pytest.raises(SpecError, match="ranges"):
        load_properties('const int H;\nP>=0.5 [ F<=H "a" ];', constants={"H": "1:5"})
    with pytest.raises(SpecError, match="negative") as info:
        load_properties('const int H;\nP>=0.5 [ F<=H "a" ];', constants={"H": "-3"})
    assert (info.value.line, info.value.column) == (2, 13)


def test_expected_words_are_listed():
    with pytest.raises(SpecSyntaxError) as info:
        parse('P>=0.5 [ F "a" ')
    assert "']'" in info.value.expected


@pytest.mark.parametrize("text", ["\ufeffP>=0.5 [ F \"a\" ]", "P>=0.5\u00a0[ F \"a\" ]"])
def test_unicode_whitespace_is_whitespace(text):
    assert str(parse(text)) == 'P>=0.5 [ F "a" ]'


def test_non_string_input():
    with pytest.raises(SpecSyntaxError, match="string"):
        parse(None)  # type: ignore[arg-type]
