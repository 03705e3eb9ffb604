"""The PCTL property language (PRISM syntax): AST, parser, printer, constants.

``parse(text)`` reads one formula, ``parse_properties(text)`` a property list,
``load_properties(path_or_text, constants=...)`` a file with ``--const``
overrides; ``str(node)`` prints any node canonically (``parse(str(f)) == f``);
``resolve(formula, constant_values(pfile))`` substitutes constants and
``step_limit(bound)`` gives the step count of a resolved bound.
"""

from pctl_varpomdp.logic.ast import (
    And, Arith, BoolLiteral, ConstDecl, ConstRef, Eventually, Expected, ExpectedBool, ExpectedError,
    ExpectedInterval, ExpectedValue, Expr, Globally, Iff, Implies, Label, Negate, Next, Not, Number, Or,
    PathFormula, ProbBound, ProbQuery, Property, PropertyFile, Release, StateFormula, StepBound, Until,
    WeakUntil, to_text,
)
from pctl_varpomdp.logic.constants import constant_values, parse_const_options, resolve, step_limit
from pctl_varpomdp.logic.loading import load_properties
from pctl_varpomdp.logic.parser import parse, parse_properties
from pctl_varpomdp.logic.printer import to_data

__all__ = [
    "parse", "parse_properties", "load_properties", "constant_values", "resolve", "step_limit",
    "parse_const_options", "to_text", "to_data",
    "Number", "ConstRef", "Arith", "Negate", "Expr",
    "BoolLiteral", "Label", "Not", "And", "Or", "Implies", "Iff", "ProbBound", "ProbQuery", "StateFormula",
    "StepBound", "Next", "Until", "Eventually", "Globally", "WeakUntil", "Release", "PathFormula",
    "ExpectedBool", "ExpectedValue", "ExpectedInterval", "ExpectedError", "Expected",
    "ConstDecl", "Property", "PropertyFile",
]
