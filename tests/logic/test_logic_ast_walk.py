"""The generic AST helpers (node groups, children, walk, map_children) and literal edge cases."""

from __future__ import annotations

import typing

from pctl_varpomdp.logic import ast as A
from pctl_varpomdp.logic import parse, parse_properties


def test_node_groups_are_the_union_aliases():
    assert set(A.PATH_TYPES) == set(typing.get_args(A.PathFormula))
    assert set(A.BINARY_PATH_TYPES) == {A.Until, A.WeakUntil, A.Release}
    assert A.Next in A.PATH_TYPES and A.ProbBound in A.STATE_TYPES and A.ConstRef in A.EXPR_TYPES


def test_walk_visits_every_node_parents_first():
    f = parse('P<=0.5 [ "a" U<=K ("b" & !"c") ]')
    names = [type(n).__name__ for n in A.walk(f)]
    assert names == ["ProbBound", "Number", "Until", "Label", "And", "Label", "Not", "Label", "StepBound",
                     "ConstRef"]
    assert A.children(A.Label("x")) == ()


def test_map_children_rebuilds_only_what_changes_and_keeps_positions():
    pf = parse_properties('const int K = 3; "p": P>=0.5 [ F<=K "a" ];')
    prop = pf.properties[0]
    renamed = A.map_children(prop.formula, lambda c: A.map_children(c, lambda d: A.Label("z")
                                                                     if isinstance(d, A.Label) else d))
    assert str(renamed) == 'P>=0.5 [ F<=K "z" ]'
    kept = A.map_children(prop, lambda c: c)
    assert kept == prop and (kept.line, kept.column) == (prop.line, prop.column)
    assert A.map_children(A.Label("x"), lambda c: 1 / 0) == A.Label("x")  # no children: fn never called


def test_literals_beyond_the_double_range_print_back_as_themselves():
    for text in ['P=? [ true U<=(B + 1E310) true ]', 'P=? [ "a" U<=B * (-1E400) "b" ]']:
        f = parse(text)
        assert parse(str(f)) == f
