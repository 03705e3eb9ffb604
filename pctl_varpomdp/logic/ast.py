"""Typed AST of PCTL properties in PRISM's property syntax.

All nodes are frozen dataclasses, so formulas are hashable values and
``parse(str(f)) == f`` can be tested.  Source positions are kept out of
equality (``compare=False``).  Numbers in bounds and thresholds stay symbolic
(:class:`ConstRef`, :class:`Arith`) until :func:`pctl_varpomdp.logic.resolve`
substitutes constants, so a property file prints back as it was written.

Printing (``str(node)``) is the canonical printer, implemented in
:mod:`pctl_varpomdp.logic.printer`.  The node groups (:data:`PATH_TYPES`, ...)
are derived from the ``Union`` aliases below, and :func:`children` /
:func:`map_children` give every walker the generic case, so a walker names
only the nodes it treats specially (as lark's ``Transformer.__default__``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Callable, Iterator, Union, get_args


class _Node:
    """Mixin: ``str(node)`` is the canonical PRISM-syntax text of the node."""

    __slots__ = ()

    def __str__(self) -> str:
        # The printer depends on this module, not the other way round: it is
        # looked up only when a node is printed.
        from pctl_varpomdp.logic.printer import to_text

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
