"""Typed AST of PCTL properties in PRISM's property syntax.

All nodes are frozen dataclasses, so formulas are hashable values and
``parse(str(f)) == f`` can be tested.  Source positions are kept out of
equality (``compare=False``).  Numbers in bounds and thresholds stay symbolic
(:class:`ConstRef`, :class:`Arith`) until :func:`pctl_varpomdp.logic.resolve`
substitutes constants, so a property file prints back as it was written.

Printing (``str(node)``, :func:`to_text`) is the canonical printer, kept beside
the nodes (as lark keeps ``Tree.pretty``) so that no module of the package imports
back into this one.  The node groups (:data:`PATH_TYPES`, ...)
are derived from the ``Union`` aliases below, and :func:`children` /
:func:`map_children` give every walker the generic case, so a walker names
only the nodes it treats specially (as lark's ``Transformer.__default__``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Callable, Iterator, Union, get_args

from pctl_varpomdp.logic.numbers import format_number, is_negative, parse_number


class _Node:
    """Mixin: ``str(node)`` is the canonical PRISM-syntax text of the node."""

    __slots__ = ()

    def __str__(self) -> str:
        return to_text(self)


# ----------------------------------------------------------------- expressions
@dataclass(frozen=True)
class Number(_Node):
    """A numeric literal; ``value`` is an int for integer literals."""

    value: int | float


@dataclass(frozen=True)
class ConstRef(_Node):
    """Reference to a ``const`` declared in the property file (or ``--const``)."""

    name: str
    line: int | None = field(default=None, compare=False)
    column: int | None = field(default=None, compare=False)


@dataclass(frozen=True)
class Arith(_Node):
    """Binary arithmetic ``left op right`` with ``op`` in ``+ - * /``."""

    op: str
    left: Expr
    right: Expr


@dataclass(frozen=True)
class Negate(_Node):
    """Unary minus."""

    operand: Expr


Expr = Union[Number, ConstRef, Arith, Negate]


# -------------------------------------------------------------- state formulas
@dataclass(frozen=True)
class BoolLiteral(_Node):
    """``true`` or ``false``."""

    value: bool


@dataclass(frozen=True)
class Label(_Node):
    """A quoted atomic proposition such as ``"Fail"``; ``"init"`` is built in."""

    name: str


@dataclass(frozen=True)
class Not(_Node):
    operand: StateFormula


@dataclass(frozen=True)
class And(_Node):
    left: StateFormula
    right: StateFormula


@dataclass(frozen=True)
class Or(_Node):
    left: StateFormula
    right: StateFormula


@dataclass(frozen=True)
class Implies(_Node):
    """``left => right`` (right-associative)."""

    left: StateFormula
    right: StateFormula


@dataclass(frozen=True)
class Iff(_Node):
    """``left <=> right``."""

    left: StateFormula
    right: StateFormula


@dataclass(frozen=True)
class ProbBound(_Node):
    """``P<=p [ path ]`` etc.; ``comparison`` is one of ``<=``, ``<``, ``>=``, ``>``."""

    comparison: str
    threshold: Expr
    path: PathFormula


@dataclass(frozen=True)
class ProbQuery(_Node):
    """``P=? [ path ]`` (``optimum=None``), ``Pmax=?`` (``"max"``), ``Pmin=?`` (``"min"``)."""

    optimum: str | None
    path: PathFormula


StateFormula = Union[BoolLiteral, Label, Not, And, Or, Implies, Iff, ProbBound, ProbQuery]


# --------------------------------------------------------------- path formulas
@dataclass(frozen=True)
class StepBound(_Node):
    """Step bound of a temporal operator: ``<=value`` or (``strict``) ``<value``."""

    strict: bool
    value: Expr


@dataclass(frozen=True)
class Next(_Node):
    """``X phi``."""

    operand: StateFormula


@dataclass(frozen=True)
class Until(_Node):
    """``left U right`` or ``left U<=k right``."""

    left: StateFormula
    right: StateFormula
    bound: StepBound | None = None


@dataclass(frozen=True)
class Eventually(_Node):
    """``F phi`` (= ``true U phi``)."""

    operand: StateFormula
    bound: StepBound | None = None


@dataclass(frozen=True)
class Globally(_Node):
    """``G phi`` (= ``!F !phi``)."""

    operand: StateFormula
    bound: StepBound | None = None


@dataclass(frozen=True)
class WeakUntil(_Node):
    """``left W right`` (= ``(left U right) | G left``)."""

    left: StateFormula
    right: StateFormula
    bound: StepBound | None = None


@dataclass(frozen=True)
class Release(_Node):
    """``left R right`` (= ``!((!left) U (!right))``)."""

    left: StateFormula
    right: StateFormula
    bound: StepBound | None = None


PathFormula = Union[Next, Until, Eventually, Globally, WeakUntil, Release]


# -------------------------------------------------------------- property files
@dataclass(frozen=True)
class ExpectedBool(_Node):
    """``// RESULT: true`` / ``false``: must equal the verdict."""

    value: bool


@dataclass(frozen=True)
class ExpectedValue(_Node):
    """``// RESULT: 0.5`` (or a fraction ``5/7``): must lie in the certified bracket (tolerance)."""

    value: float
    text: str = field(default="", compare=False)


@dataclass(frozen=True)
class ExpectedInterval(_Node):
    """``// RESULT: [lo,hi]``: the certified bracket must lie inside ``[lo, hi]``."""

    low: float
    high: float


@dataclass(frozen=True)
class ExpectedError(_Node):
    """``// RESULT: Error:word``: checking must fail with a message containing ``word``."""

    word: str


Expected = Union[ExpectedBool, ExpectedValue, ExpectedInterval, ExpectedError]


@dataclass(frozen=True)
class ConstDecl(_Node):
    """``const int H = 4;`` / ``const double p;`` (``value`` None: set by ``--const``)."""

    name: str
    type: str  # "int" | "double" | "bool"
    value: Expr | None = None
    line: int | None = field(default=None, compare=False)
    column: int | None = field(default=None, compare=False)


@dataclass(frozen=True)
class Property(_Node):
    """One ``;``-terminated property, with its optional name and ``// RESULT`` expectation."""

    formula: StateFormula
    name: str | None = None
    expected: Expected | None = None
    line: int | None = field(default=None, compare=False)
    column: int | None = field(default=None, compare=False)
    source: str = field(default="", compare=False)


@dataclass(frozen=True)
class PropertyFile(_Node):
    """A parsed ``.pctl`` / ``.props`` file."""

    constants: tuple[ConstDecl, ...]
    properties: tuple[Property, ...]


# ---------------------------------------------------------------- node groups
EXPR_TYPES: tuple[type, ...] = get_args(Expr)
STATE_TYPES: tuple[type, ...] = get_args(StateFormula)
PATH_TYPES: tuple[type, ...] = get_args(PathFormula)
BINARY_PATH_TYPES: tuple[type, ...] = tuple(t for t in PATH_TYPES if "left" in t.__dataclass_fields__)
EXPECTED_TYPES: tuple[type, ...] = get_args(Expected)


# ------------------------------------------------------------ generic walking
def _child_fields(node):
    """The compared fields of ``node`` (positions and source text are not children)."""
    return [f.name for f in fields(node) if f.compare]


def children(node) -> tuple:
    """The AST nodes directly below ``node`` in field order (tuples of nodes flattened)."""
    out = []
    for name in _child_fields(node):
        value = getattr(node, name)
        if isinstance(value, _Node):
            out.append(value)
        elif isinstance(value, tuple):
            out.extend(v for v in value if isinstance(v, _Node))
    return tuple(out)


def walk(node) -> Iterator:
    """``node`` and every node below it, parents before children."""
    stack = [node]
    while stack:
        current = stack.pop()
        yield current
        stack.extend(reversed(children(current)))


def map_children(node, fn: Callable):
    """``node`` with every child node replaced by ``fn(child)`` (other fields, including
    source positions, kept); the default case of an AST-to-AST walker."""
    changes = {}
    for name in _child_fields(node):
        value = getattr(node, name)
        if isinstance(value, _Node):
            changes[name] = fn(value)
        elif isinstance(value, tuple) and any(isinstance(v, _Node) for v in value):
            changes[name] = tuple(fn(v) if isinstance(v, _Node) else v for v in value)
    return replace(node, **changes) if changes else node


# ------------------------------------------------------------ canonical text
# The text is canonical in the sense that ``parse(to_text(f)) == f`` for every
# well-formed formula: parentheses appear exactly where precedence or
# associativity needs them (plus around binary logical operands of temporal
# operators, for readability), floats print with ``repr`` so they read back
# bit-for-bit, and compound thresholds/bounds are parenthesised.
# State-formula precedence, loosest first (PRISM: => < <=> < | < & < !).
_IMPLIES, _IFF, _OR, _AND, _NOT, _ATOM = range(1, 7)
# Arithmetic precedence.
_ADD, _MUL, _UNARY, _PRIMARY = range(1, 5)

_STATE_PREC = {Implies: _IMPLIES, Iff: _IFF, Or: _OR, And: _AND, Not: _NOT}
_SYMBOL = {Implies: "=>", Iff: "<=>", Or: "|", And: "&",
           Until: "U", WeakUntil: "W", Release: "R", Eventually: "F", Globally: "G"}


def to_text(node) -> str:
    """Canonical text of any AST node (formula, expression, property, file); a path
    formula prints bare, as inside ``P[ ... ]``."""
    return _TEXT.get(type(node), repr)(node)


def _state(f) -> str:
    """``f`` where a state formula stands; a misplaced path formula (hand-built AST) in parentheses."""
    return "(" + to_text(f) + ")" if type(f) in PATH_TYPES else to_text(f)


# ----------------------------------------------------------------- numbers
def _arith_prec(e) -> int:
    t = type(e)
    if t is Arith:
        return _ADD if e.op in "+-" else _MUL
    if t is Negate or (t is Number and is_negative(e.value)):
        return _UNARY
    return _PRIMARY


def _number(e: Number) -> str:
    # A literal beyond the double range (1E310) parses to inf; print one that reads back as inf.
    if isinstance(e.value, float) and math.isinf(e.value):
        return "1e309" if e.value > 0 else "-1e309"
    return format_number(e.value)


def _negate(e: Negate) -> str:
    if type(e.operand) is ConstRef:
        return "-" + e.operand.name
    # `-(1)` keeps Negate(Number(1)) apart from the literal Number(-1).
    return "-(" + to_text(e.operand) + ")"


def _arith(e: Arith) -> str:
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


def _not(f: Not) -> str:
    return "!" + _wrap(f.operand, _STATE_PREC.get(type(f.operand), _ATOM) >= _NOT)


def _binary(f) -> str:
    prec = _STATE_PREC[type(f)]
    lp, rp = (_STATE_PREC.get(type(x), _ATOM) for x in (f.left, f.right))
    if type(f) is Implies:  # right-associative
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
    if type(f) in _STATE_PREC and type(f) is not Not or type(f) in PATH_TYPES:
        return "(" + to_text(f) + ")"
    return to_text(f)


def _unary_path(f) -> str:
    return f"{_SYMBOL[type(f)]}{_bound(f.bound)} {_path_operand(f.operand)}"


def _binary_path(f) -> str:
    return f"{_path_operand(f.left)} {_SYMBOL[type(f)]}{_bound(f.bound)} {_path_operand(f.right)}"


# ----------------------------------------------------------- property files
def _expected_value(e: ExpectedValue) -> str:
    try:  # keep the text as written (a fraction such as 5/7) when it denotes the value
        if e.text and parse_number(e.text) == e.value:
            return e.text
    except ValueError:
        pass
    return format_number(float(e.value))


def _const(c: ConstDecl) -> str:
    head = f"const {c.type} {c.name}"
    return head + ";" if c.value is None else f"{head} = {to_text(c.value)};"


def _property(p: Property) -> str:
    text = _state(p.formula)
    return f"{quote(p.name)}: {text}" if p.name is not None else text


def _file(pf: PropertyFile) -> str:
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
    Number: _number,
    ConstRef: lambda e: e.name,
    Negate: _negate,
    Arith: _arith,
    BoolLiteral: _bool,
    Label: lambda f: quote(f.name),
    Not: _not,
    **dict.fromkeys((And, Or, Implies, Iff), _binary),
    ProbBound: lambda f: f"P{f.comparison}{_operand_expr(f.threshold)} [ {to_text(f.path)} ]",
    ProbQuery: lambda f: f"P{f.optimum or ''}=? [ {to_text(f.path)} ]",
    Next: lambda f: "X " + _path_operand(f.operand),
    **dict.fromkeys((Eventually, Globally), _unary_path),
    **dict.fromkeys(BINARY_PATH_TYPES, _binary_path),
    StepBound: _bound,
    ExpectedBool: _bool,
    ExpectedValue: _expected_value,
    ExpectedInterval: lambda e: f"[{format_number(float(e.low))},{format_number(float(e.high))}]",
    ExpectedError: lambda e: f"Error:{e.word}" if e.word else "Error",
    ConstDecl: _const,
    Property: _property,
    PropertyFile: _file,
}
