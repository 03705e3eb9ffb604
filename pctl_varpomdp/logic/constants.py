"""Constants: evaluating expressions, ``--const`` values, :func:`resolve` and
:func:`step_limit`.

Types follow PRISM: integer literals and ``+ - *`` of integers are ``int``,
a literal with a point or exponent and every ``/`` give ``float``; step bounds
must be ``int`` (>= 0), probability thresholds any number in [0, 1].
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import replace

from pctl_varpomdp.errors import SpecError
from pctl_varpomdp.logic import ast as A
from pctl_varpomdp.logic.numbers import INT_TEXT, NUMBER_TEXT, format_number

Value = int | float | bool

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class Unknown(Exception):
    """An expression refers to a constant without a (known) value."""

    def __init__(self, ref: A.ConstRef):
        super().__init__(ref.name)
        self.ref = ref


class EvalProblem(Exception):
    """An expression cannot be evaluated (division by zero, overflow, bool in arithmetic)."""

    def __init__(self, message: str, ref: A.ConstRef | None = None):
        super().__init__(message)
        self.message = message
        self.ref = ref


def evaluate(expr, lookup) -> Value:
    """Value of an expression; ``lookup(ref)`` gives a constant's value or raises :class:`Unknown`."""
    t = type(expr)
    if t is A.Number:
        return expr.value
    if t is A.ConstRef:
        return lookup(expr)
    if t is A.BoolLiteral:
        return expr.value
    if t is A.Negate:
        v = evaluate(expr.operand, lookup)
        _require_number(v, expr.operand)
        return -v
    if t is A.Arith:
        left = evaluate(expr.left, lookup)
        right = evaluate(expr.right, lookup)
        _require_number(left, expr.left)
        _require_number(right, expr.right)
        try:
            if expr.op == "+":
                return left + right
            if expr.op == "-":
                return left - right
            if expr.op == "*":
                return left * right
            if expr.op == "/":
                if right == 0:
                    raise EvalProblem(f"division by zero in {expr}", first_ref(expr))
                return left / right
        except OverflowError:
            raise EvalProblem(f"number too large in {expr}", first_ref(expr)) from None
        raise EvalProblem(f"unknown arithmetic operator {expr.op!r}")
    raise EvalProblem(f"not an arithmetic expression: {expr!r}")


def _require_number(value, expr) -> None:
    if isinstance(value, bool):
        raise EvalProblem(f"'{expr}' is a bool where a number is needed", first_ref(expr))


def first_ref(expr) -> A.ConstRef | None:
    """The first constant reference in an expression (for positioning errors)."""
    return next((node for node in A.walk(expr) if type(node) is A.ConstRef), None)


def _describe(expr, value) -> str:
    text = str(expr)
    shown = _show(value)
    return text if text == shown else f"{text} = {shown}"


def _show(value) -> str:
    return format_number(value)


# ------------------------------------------------------------------ checks
def threshold_problem(expr, value) -> str | None:
    """Why ``value`` is not a probability threshold, or None."""
    if isinstance(value, bool):
        return f"probability threshold {expr} is a bool; expected a number in [0, 1]"
    if not (0 <= value <= 1):  # also rejects NaN
        return f"probability threshold {_describe(expr, value)} is outside [0, 1]"
    return None


def step_problem(expr, value, strict: bool) -> str | None:
    """Why ``value`` is not a step bound (``<=value`` or, strict, ``<value``), or None."""
    if isinstance(value, bool) or not isinstance(value, int):
        return (f"step bound {_describe(expr, value)} is not an integer; step bounds count steps "
                "(use an int constant or an integer such as 10)")
    if value < 0:
        return f"step bound {_describe(expr, value)} is negative; use a bound >= 0"
    if strict and value == 0:
        return "step bound <0 allows no step at all; use <=0 or <1"
    return None


# ----------------------------------------------------------------- values
def parse_value(name: str, text, declared_type: str | None = None) -> Value:
    """A ``--const NAME=VALUE`` value, typed like the declaration (if any)."""
    if isinstance(text, bool):
        value = text
    elif isinstance(text, (int, float)):
        value = text
    else:
        raw = str(text).strip()
        if raw.lower() in ("true", "false"):
            value = raw.lower() == "true"
        elif INT_TEXT.match(raw):
            try:
                value = int(raw)
            except ValueError:
                raise SpecError(f"--const {name}={raw}: the number has too many digits") from None
        elif NUMBER_TEXT.match(raw):
            value = float(raw)
        elif ":" in raw:
            raise SpecError(f"--const {name}={raw}: ranges (PRISM's a:b:c) are not supported; give one value")
        else:
            raise SpecError(f"--const {name}={raw}: expected a number (such as 4 or 0.5) or true/false")
    return coerce(name, declared_type, value, origin=f"--const {name}={text}")


def coerce(name: str, declared_type: str | None, value, *, origin: str) -> Value:
    """Check/convert a constant's value to its declared type (None: keep)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise SpecError(f"{origin}: the value {_show(value)} is not finite")
    if declared_type == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise SpecError(f"{origin}: {name} is declared int but the value {_show(value)} is not an integer")
        return value
    if declared_type == "double":
        if isinstance(value, bool):
            raise SpecError(f"{origin}: {name} is declared double but the value is a bool")
        return float(value)
    if declared_type == "bool":
        if not isinstance(value, bool):
            raise SpecError(f"{origin}: {name} is declared bool but the value {_show(value)} is a number")
        return value
    return value


def type_of(value) -> str:
    if isinstance(value, bool):
        return "bool"
    return "int" if isinstance(value, int) else "double"


def literal(value):
    """The AST literal of a constant value."""
    if isinstance(value, bool):
        return A.BoolLiteral(value)
    return A.Number(value)


def parse_const_options(items) -> dict[str, str]:
    """``["H=4", "p=0.5,K=2"]`` (CLI ``--const``) -> ``{"H": "4", "p": "0.5", "K": "2"}``."""
    out: dict[str, str] = {}
    for item in items or ():
        for part in str(item).split(","):
            if not part.strip():
                continue
            name, eq, value = part.partition("=")
            name = name.strip()
            if not eq or not value.strip():
                raise SpecError(f"--const {part.strip()}: expected NAME=VALUE, e.g. --const H=4")
            if not _NAME.match(name):
                raise SpecError(f"--const {part.strip()}: '{name}' is not a constant name")
            if name in out:
                raise SpecError(f"--const {name} is given twice ({out[name]} and {value.strip()})")
            out[name] = value.strip()
    return out


def evaluate_constants(decls, overrides: Mapping[str, Value]) -> dict[str, Value]:
    """Values of all constants that have one (declared value or override).

    ``decls`` is a sequence of :class:`ConstDecl`; values may refer to other
    constants in any order; cycles raise SpecError.  Constants without a value
    are left out (using them raises later, where they are used).
    """
    by_name = {d.name: d for d in decls}
    values: dict[str, Value] = {}
    for name, value in overrides.items():
        decl = by_name.get(name)
        values[name] = coerce(name, decl.type if decl else None, value, origin=f"--const {name}")
    in_progress: list[str] = []

    def value_of(name: str, ref) -> Value:
        if name in values:
            return values[name]
        decl = by_name.get(name)
        if decl is None or decl.value is None:
            raise Unknown(ref)
        if name in in_progress:
            cycle = " -> ".join(in_progress[in_progress.index(name):] + [name])
            raise SpecError(f"constant {name} is defined in terms of itself ({cycle})",
                            line=decl.line, column=decl.column)
        in_progress.append(name)
        try:
            raw = evaluate(decl.value, lambda r: value_of(r.name, r))
        except EvalProblem as err:
            raise SpecError(f"const {decl.name}: {err.message}", line=decl.line, column=decl.column) from None
        finally:
            in_progress.pop()
        try:
            values[name] = coerce(name, decl.type, raw, origin=f"const {decl.type} {name} = {decl.value}")
        except SpecError as err:
            raise SpecError(err.message, line=decl.line, column=decl.column) from None
        return values[name]

    for decl in decls:
        try:
            value_of(decl.name, A.ConstRef(decl.name, decl.line, decl.column))
        except Unknown:  # no value, or depends on a constant without one
            continue
    return values


def constant_values(pfile: A.PropertyFile, overrides: Mapping[str, str | int | float | bool] | None = None
                    ) -> dict[str, Value]:
    """Values of the file's constants, with ``--const``-style overrides applied.

    Overrides may be strings (``"4"``, ``"0.5"``, ``"true"``) or numbers;
    constants declared without a value and not overridden are omitted.
    """
    decl_types = {d.name: d.type for d in pfile.constants}
    parsed = {name: parse_value(name, v, decl_types.get(name)) for name, v in (overrides or {}).items()}
    return evaluate_constants(pfile.constants, parsed)


# ------------------------------------------------------------------ resolve
def _ref_error(message: str, ref: A.ConstRef | None) -> SpecError:
    if ref is not None and ref.line is not None:
        return SpecError(message, line=ref.line, column=ref.column)
    return SpecError(message)


def lookup_in(values: Mapping[str, Value]):
    """A ``lookup`` for :func:`evaluate` that reads ``values`` (:class:`Unknown` for other names)."""

    def lookup(ref):
        if ref.name not in values:
            raise Unknown(ref)
        return values[ref.name]

    return lookup


def _value(expr, values: Mapping[str, Value]) -> Value:
    try:
        return evaluate(expr, lookup_in(values))
    except Unknown as err:
        raise _ref_error(f"constant {err.ref.name} has no value: declare it (e.g. const int {err.ref.name} = 4;) "
                         f"or set it with --const {err.ref.name}=VALUE", err.ref) from None
    except EvalProblem as err:
        raise _ref_error(err.message, err.ref or first_ref(expr)) from None


def resolve(formula, values: Mapping[str, Value]):
    """``formula`` with every expression replaced by its :class:`Number` value.

    Thresholds are checked to lie in [0, 1] and step bounds to be integers
    >= 0 (SpecError otherwise).  Works on state and path formulas, step
    bounds, expressions and :class:`Property` objects.
    """
    t = type(formula)
    if t in A.EXPR_TYPES:
        return literal(_value(formula, values))
    if t is A.ProbBound:
        value = _value(formula.threshold, values)
        problem = threshold_problem(formula.threshold, value)
        if problem:
            raise _ref_error(problem, first_ref(formula.threshold))
        return A.ProbBound(formula.comparison, A.Number(value), resolve(formula.path, values))
    if t is A.StepBound:
        value = _value(formula.value, values)
        problem = step_problem(formula.value, value, formula.strict)
        if problem:
            raise _ref_error(problem, first_ref(formula.value))
        return A.StepBound(formula.strict, A.Number(value))
    if t is A.Property:  # the expectation has no constants
        return replace(formula, formula=resolve(formula.formula, values))
    if t in A.STATE_TYPES or t in A.PATH_TYPES:
        return A.map_children(formula, lambda child: resolve(child, values))
    raise TypeError(f"resolve() expects a formula, got {type(formula).__name__}")


def step_limit(bound: A.StepBound | None) -> int | None:
    """Inclusive maximum number of steps of a resolved bound (``<k`` -> ``k-1``); None if unbounded."""
    if bound is None:
        return None
    value = _value(bound.value, {})
    problem = step_problem(bound.value, value, bound.strict)
    if problem:
        raise _ref_error(problem, first_ref(bound.value))
    return value - 1 if bound.strict else value
