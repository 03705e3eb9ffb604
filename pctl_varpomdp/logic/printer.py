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

# State-formula precedence, loosest first (PRISM: => < <=> < | < & < !).
_IMPLIES, _IFF, _OR, _AND, _NOT, _ATOM = range(1, 7)
# Arithmetic precedence.
_ADD, _MUL, _UNARY, _PRIMARY = range(1, 5)

_STATE_PREC = {A.Implies: _IMPLIES, A.Iff: _IFF, A.Or: _OR, A.And: _AND, A.Not: _NOT}
_BINARY_SYMBOL = {A.Implies: "=>", A.Iff: "<=>", A.Or: "|", A.And: "&"}
_PATH_BINARY = {A.Until: "U", A.WeakUntil: "W", A.Release: "R"}
_PATH_UNARY = {A.Eventually: "F", A.Globally: "G"}
_PATH_TYPES = frozenset(_PATH_BINARY) | frozenset(_PATH_UNARY) | {A.Next}


def to_text(node) -> str:
    """Canonical text of any AST node (formula, expression, property, file)."""
    printer = _PRINTERS.get(type(node))
    if printer is None:
        return repr(node)
    return printer(node)


# ----------------------------------------------------------------- numbers
def format_number(value) -> str:
    """``int`` as digits, ``float`` via ``repr`` (round-trips exactly)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)  # not valid syntax; only reachable for hand-built ASTs
    return repr(float(value))


def _arith_prec(e) -> int:
    if isinstance(e, A.Arith):
        return _ADD if e.op in "+-" else _MUL
    if isinstance(e, A.Negate):
        return _UNARY
    if isinstance(e, A.Number) and _is_negative(e.value):
        return _UNARY
    return _PRIMARY


def _is_negative(value) -> bool:
    return isinstance(value, (int, float)) and (value < 0 or (value == 0 and math.copysign(1.0, value) < 0))


def _expr(e) -> str:
    if isinstance(e, A.Number):
        return format_number(e.value)
    if isinstance(e, A.ConstRef):
        return e.name
    if isinstance(e, A.Negate):
        inner = e.operand
        if isinstance(inner, A.ConstRef):
            return "-" + inner.name
        # `-(1)` keeps Negate(Number(1)) apart from the literal Number(-1).
        return "-(" + _expr(inner) + ")"
    if isinstance(e, A.Arith):
        prec = _arith_prec(e)
        left, right = e.left, e.right
        lp, rp = _arith_prec(left), _arith_prec(right)
        ltext, rtext = _expr(left), _expr(right)
        # Negative operands are parenthesised for readability (`a - (-1)`).
        if lp < prec or lp == _UNARY:
            ltext = "(" + ltext + ")"
        if rp <= prec or rp == _UNARY:
            rtext = "(" + rtext + ")"
        return f"{ltext} {e.op} {rtext}"
    if isinstance(e, A.BoolLiteral):
        return "true" if e.value else "false"
    return repr(e)


def _operand_expr(e) -> str:
    """Threshold or step bound: bare when atomic, else in parentheses."""
    text = _expr(e)
    if _arith_prec(e) == _PRIMARY:
        return text
    return "(" + text + ")"


# ----------------------------------------------------------- state formulas
def quote(name: str) -> str:
    """A label or property name in double quotes, escaping ``\\`` and ``"``."""
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _state_prec(f) -> int:
    return _STATE_PREC.get(type(f), _ATOM)


def _wrap(f, ok: bool) -> str:
    text = _state(f)
    return text if ok else "(" + text + ")"


def _state(f) -> str:
    t = type(f)
    if t is A.Label:
        return quote(f.name)
    if t is A.BoolLiteral:
        return "true" if f.value else "false"
    if t is A.Not:
        return "!" + _wrap(f.operand, _state_prec(f.operand) >= _NOT)
    if t in _BINARY_SYMBOL:
        prec = _STATE_PREC[t]
        lp, rp = _state_prec(f.left), _state_prec(f.right)
        if t is A.Implies:  # right-associative
            lok, rok = lp > prec, rp >= prec
        else:  # left-associative
            lok, rok = lp >= prec, rp > prec
        return f"{_wrap(f.left, lok)} {_BINARY_SYMBOL[t]} {_wrap(f.right, rok)}"
    if t is A.ProbBound:
        return f"P{f.comparison}{_operand_expr(f.threshold)} [ {_path(f.path)} ]"
    if t is A.ProbQuery:
        return f"P{f.optimum or ''}=? [ {_path(f.path)} ]"
    if t in _PATH_TYPES:
        return "(" + _path(f) + ")"  # misplaced path formula (hand-built AST)
    return repr(f)


# ------------------------------------------------------------ path formulas
def _bound(b) -> str:
    if b is None:
        return ""
    return ("<" if b.strict else "<=") + _operand_expr(b.value)


def _path_operand(f) -> str:
    # Logical operators bind tighter than temporal ones, so parentheses around
    # binary logical operands are optional; they are kept for readability.
    if type(f) in _BINARY_SYMBOL or type(f) in _PATH_TYPES:
        return "(" + _state_or_path(f) + ")"
    return _state(f)


def _state_or_path(f) -> str:
    if type(f) in _PATH_TYPES:
        return _path(f)
    return _state(f)


def _path(f) -> str:
    t = type(f)
    if t is A.Next:
        return "X " + _path_operand(f.operand)
    if t in _PATH_UNARY:
        return f"{_PATH_UNARY[t]}{_bound(f.bound)} {_path_operand(f.operand)}"
    if t in _PATH_BINARY:
        return f"{_path_operand(f.left)} {_PATH_BINARY[t]}{_bound(f.bound)} {_path_operand(f.right)}"
    return _state(f)


# ----------------------------------------------------------- property files
def _expected(e) -> str:
    if isinstance(e, A.ExpectedBool):
        return "true" if e.value else "false"
    if isinstance(e, A.ExpectedValue):
        if e.text:
            from pctl_varpomdp.logic.results import parse_number

            try:
                if parse_number(e.text) == e.value:
                    return e.text
            except ValueError:
                pass
        return format_number(float(e.value))
    if isinstance(e, A.ExpectedInterval):
        return f"[{format_number(float(e.low))},{format_number(float(e.high))}]"
    if isinstance(e, A.ExpectedError):
        return f"Error:{e.word}" if e.word else "Error"
    return repr(e)


def _const(c: A.ConstDecl) -> str:
    head = f"const {c.type} {c.name}"
    if c.value is None:
        return head + ";"
    return f"{head} = {_expr(c.value)};"


def _property(p: A.Property) -> str:
    text = _state(p.formula)
    return f"{quote(p.name)}: {text}" if p.name is not None else text


def _file(pf: A.PropertyFile) -> str:
    lines = [_const(c) for c in pf.constants]
    if pf.constants and pf.properties:
        lines.append("")
    for prop in pf.properties:
        if prop.expected is not None:
            lines.append("// RESULT: " + _expected(prop.expected))
        lines.append(_property(prop) + ";")
    return "\n".join(lines) + ("\n" if lines else "")


_PRINTERS = {
    **{t: _expr for t in (A.Number, A.ConstRef, A.Arith, A.Negate)},
    **{t: _state for t in (A.BoolLiteral, A.Label, A.Not, A.And, A.Or, A.Implies, A.Iff,
                           A.ProbBound, A.ProbQuery)},
    **{t: _path for t in (A.Next, A.Until, A.Eventually, A.Globally, A.WeakUntil, A.Release)},
    A.StepBound: _bound,
    **{t: _expected for t in (A.ExpectedBool, A.ExpectedValue, A.ExpectedInterval, A.ExpectedError)},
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
