"""Canonical printer: AST -> PRISM property syntax, and AST -> JSON-able data.

The text is canonical in the sense that ``parse(to_text(f)) == f`` for every
well-formed formula: parentheses appear exactly where precedence or
associativity needs them (plus around binary logical operands of temporal
operators, for readability), floats print with ``repr`` so they read back
bit-for-bit, and compound thresholds/bounds are parenthesised.
"""

from __future__ import annotations

import math
from dataclasses import fields, is_dataclass

from pctl_varpomdp.logic import ast as A
from pctl_varpomdp.logic.numbers import format_number, is_negative, parse_number

# State-formula precedence, loosest first (PRISM: => < <=> < | < & < !).
_IMPLIES, _IFF, _OR, _AND, _NOT, _ATOM = range(1, 7)
# Arithmetic precedence.
_ADD, _MUL, _UNARY, _PRIMARY = range(1, 5)

_STATE_PREC = {A.Implies: _IMPLIES, A.Iff: _IFF, A.Or: _OR, A.And: _AND, A.Not: _NOT}
_SYMBOL = {A.Implies: "=>", A.Iff: "<=>", A.Or: "|", A.And: "&",
           A.Until: "U", A.WeakUntil: "W", A.Release: "R", A.Eventually: "F", A.Globally: "G"}


def to_text(node) -> str:
    """Canonical text of any AST node (formula, expression, property, file); a path
    formula prints bare, as inside ``P[ ... ]``."""
    return _TEXT.get(type(node), repr)(node)


def _state(f) -> str:
    """``f`` where a state formula stands; a misplaced path formula (hand-built AST) in parentheses."""
    return "(" + to_text(f) + ")" if type(f) in A.PATH_TYPES else to_text(f)


# ----------------------------------------------------------------- numbers
def _arith_prec(e) -> int:
    t = type(e)
    if t is A.Arith:
        return _ADD if e.op in "+-" else _MUL
    if t is A.Negate or (t is A.Number and is_negative(e.value)):
        return _UNARY
    return _PRIMARY


def _number(e: A.Number) -> str:
    # A literal beyond the double range (1E310) parses to inf; print one that reads back as inf.
    if isinstance(e.value, float) and math.isinf(e.value):
        return "1e309" if e.value > 0 else "-1e309"
    return format_number(e.value)


def _negate(e: A.Negate) -> str:
    if type(e.operand) is A.ConstRef:
        return "-" + e.operand.name
    # `-(1)` keeps Negate(Number(1)) apart from the literal Number(-1).
    return "-(" + to_text(e.operand) + ")"


def _arith(e: A.Arith) -> str:
    prec, lp, rp = _arith_prec(e), _arith_prec(e.left), _arith_prec(e.right)
    ltext, rtext = to_text(e.left), to_text(e.right)
    # Negative operands are parenthesised for readability (`a - (-1)`).
    if lp < prec or lp == _UNARY:
        ltext = "(" + ltext + ")"
    if rp <= prec or rp == _UNARY:
        rtext = "(" + rtext + ")"
    return f"{ltext} {e.op} {rtext}"


def _operand_expr(e) -> str:
    """Threshold or step bound: bare when atomic, else in parentheses."""
    text = to_text(e)
    return text if _arith_prec(e) == _PRIMARY else "(" + text + ")"


# ----------------------------------------------------------- state formulas
def quote(name: str) -> str:
    """A label or property name in double quotes, escaping ``\\`` and ``"``."""
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _wrap(f, ok: bool) -> str:
    text = _state(f)
    return text if ok else "(" + text + ")"


def _not(f: A.Not) -> str:
    return "!" + _wrap(f.operand, _STATE_PREC.get(type(f.operand), _ATOM) >= _NOT)


def _binary(f) -> str:
    prec = _STATE_PREC[type(f)]
    lp, rp = (_STATE_PREC.get(type(x), _ATOM) for x in (f.left, f.right))
    if type(f) is A.Implies:  # right-associative
        lok, rok = lp > prec, rp >= prec
    else:  # left-associative
        lok, rok = lp >= prec, rp > prec
    return f"{_wrap(f.left, lok)} {_SYMBOL[type(f)]} {_wrap(f.right, rok)}"


# ------------------------------------------------------------ path formulas
def _bound(b) -> str:
    return "" if b is None else ("<" if b.strict else "<=") + _operand_expr(b.value)


def _path_operand(f) -> str:
    # Logical operators bind tighter than temporal ones, so parentheses around
    # binary logical operands are optional; they are kept for readability.
    if type(f) in _STATE_PREC and type(f) is not A.Not or type(f) in A.PATH_TYPES:
        return "(" + to_text(f) + ")"
    return to_text(f)


def _unary_path(f) -> str:
    return f"{_SYMBOL[type(f)]}{_bound(f.bound)} {_path_operand(f.operand)}"


def _binary_path(f) -> str:
    return f"{_path_operand(f.left)} {_SYMBOL[type(f)]}{_bound(f.bound)} {_path_operand(f.right)}"


# ----------------------------------------------------------- property files
def _expected_value(e: A.ExpectedValue) -> str:
    try:  # keep the text as written (a fraction such as 5/7) when it denotes the value
        if e.text and parse_number(e.text) == e.value:
            return e.text
    except ValueError:
        pass
    return format_number(float(e.value))


def _const(c: A.ConstDecl) -> str:
    head = f"const {c.type} {c.name}"
    return head + ";" if c.value is None else f"{head} = {to_text(c.value)};"


def _property(p: A.Property) -> str:
    text = _state(p.formula)
    return f"{quote(p.name)}: {text}" if p.name is not None else text


def _file(pf: A.PropertyFile) -> str:
    lines = [_const(c) for c in pf.constants]
    if pf.constants and pf.properties:
        lines.append("")
    for prop in pf.properties:
        if prop.expected is not None:
            lines.append("// RESULT: " + to_text(prop.expected))
        lines.append(_property(prop) + ";")
    return "\n".join(lines) + ("\n" if lines else "")


def _bool(node) -> str:
    return "true" if node.value else "false"


# One entry per node type: its canonical text (operands printed through to_text).
_TEXT = {
    A.Number: _number,
    A.ConstRef: lambda e: e.name,
    A.Negate: _negate,
    A.Arith: _arith,
    A.BoolLiteral: _bool,
    A.Label: lambda f: quote(f.name),
    A.Not: _not,
    **dict.fromkeys((A.And, A.Or, A.Implies, A.Iff), _binary),
    A.ProbBound: lambda f: f"P{f.comparison}{_operand_expr(f.threshold)} [ {to_text(f.path)} ]",
    A.ProbQuery: lambda f: f"P{f.optimum or ''}=? [ {to_text(f.path)} ]",
    A.Next: lambda f: "X " + _path_operand(f.operand),
    **dict.fromkeys((A.Eventually, A.Globally), _unary_path),
    **dict.fromkeys(A.BINARY_PATH_TYPES, _binary_path),
    A.StepBound: _bound,
    A.ExpectedBool: _bool,
    A.ExpectedValue: _expected_value,
    A.ExpectedInterval: lambda e: f"[{format_number(float(e.low))},{format_number(float(e.high))}]",
    A.ExpectedError: lambda e: f"Error:{e.word}" if e.word else "Error",
    A.ConstDecl: _const,
    A.Property: _property,
    A.PropertyFile: _file,
}


# --------------------------------------------------------------------- JSON
def to_data(node):
    """JSON-able view of an AST node: ``{"node": ClassName, field: value, ...}``.

    Source positions and other ``compare=False`` fields are left out, except
    for :class:`Property`, whose ``line``/``column`` and canonical ``text``
    are included.
    """
    if isinstance(node, (tuple, list)):
        return [to_data(x) for x in node]
    if not is_dataclass(node) or isinstance(node, type):
        if isinstance(node, float) and not math.isfinite(node):
            return str(node)
        return node
    data = {"node": type(node).__name__}
    for f in fields(node):
        if f.compare:
            data[f.name] = to_data(getattr(node, f.name))
    if isinstance(node, A.Property):
        data["text"] = to_text(node.formula)
        data["line"], data["column"] = node.line, node.column
    elif isinstance(node, A.ExpectedValue) and node.text:
        data["text"] = node.text
    return data
