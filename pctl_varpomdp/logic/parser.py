"""Parser: PRISM-style PCTL text -> typed AST (:mod:`pctl_varpomdp.logic.ast`).

One lark LALR(1) parser (basic lexer) is built on first use and cached.  The
AST is built *during* parsing by an inline transformer, which roughly doubles
throughput compared with building a parse tree first.  Semantic checks that
need positions (PCTL's placement of temporal operators, threshold and step
bound values, constants, names) run in the callbacks or right after parsing,
so every error carries line, column and a caret.

No exception other than :class:`~pctl_varpomdp.errors.SpecError` subclasses
leaves :func:`parse` / :func:`parse_properties`.
"""

from __future__ import annotations

import functools
import re
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from pctl_varpomdp.errors import SpecError, SpecSyntaxError, UnsupportedConstructError
from pctl_varpomdp.logic import ast as A
from pctl_varpomdp.logic import constants as C
from pctl_varpomdp.logic.parse_errors import accepted, error_at, translate
from pctl_varpomdp.logic.result_comments import matches, scan_result_comment

GRAMMAR_NAME = "pctl.lark"
MAX_DEPTH = 150  # nesting limit: keeps printing/comparing ASTs far from Python's recursion limit

# PRISM keywords that the grammar does not use itself (those it uses are
# lexed as keywords anyway); they cannot name constants.
RESERVED = frozenset({
    "A", "C", "E", "I", "S", "Rmax", "Rmin", "filter", "func", "multi", "min", "max", "init", "label",
    "formula", "module", "endmodule", "rewards", "endrewards", "system", "endsystem", "global", "dtmc",
    "mdp", "ctmc", "pomdp", "pta", "popta", "observables", "endobservables", "invariant", "endinvariant",
    "rate", "prob", "probabilistic", "nondeterministic", "stochastic", "clock",
})

_BINARY_PATH = {"UNTIL": A.Until, "WEAK_UNTIL": A.WeakUntil, "RELEASE": A.Release}
_UNARY_PATH = {"EVENTUALLY": A.Eventually, "GLOBALLY": A.Globally}
_OPTIMUM = {"P": None, "PMAX": "max", "PMIN": "min", "MAX": "max", "MIN": "min"}
_ESCAPE = re.compile(r"\\(.)")


# ---------------------------------------------------------------- grammar
def grammar_path() -> Path:
    """The grammar file: inside the installed package, else the checkout's ``grammars/``."""
    try:
        packaged = resources.files("pctl_varpomdp").joinpath("grammars", GRAMMAR_NAME)
        if packaged.is_file():
            return Path(str(packaged))
    except (ModuleNotFoundError, FileNotFoundError, NotADirectoryError):
        pass
    return Path(__file__).resolve().parents[2] / "grammars" / GRAMMAR_NAME


@functools.cache
def grammar_text() -> str:
    path = grammar_path()
    try:
        return path.read_text(encoding="utf-8")
    except OSError as err:  # a broken installation, not a user error
        raise RuntimeError(f"the PCTL grammar {GRAMMAR_NAME} is missing from the installation ({err})") from err


@functools.cache
def lark_grammar():
    """The grammar as a plain lark LALR parser (parse trees; for tools and fuzzing)."""
    import lark  # start-up time: lark loads only when a formula is parsed

    return lark.Lark(grammar_text(), parser="lalr", lexer="basic", start=["formula", "file"])


@functools.cache
def _parser():
    import lark  # start-up time: lark loads only when a formula is parsed

    return lark.Lark(grammar_text(), parser="lalr", lexer="basic", start=["formula", "file"],
                     transformer=_make_builder()(), lexer_callbacks={"LINE_COMMENT": _collect_comment})


# ----------------------------------------------------------- parse state
_local = threading.local()


class _Ctx:
    """Per-parse state shared by the inline transformer callbacks."""

    __slots__ = ("text", "info", "parens", "comments", "checks", "refs", "last_end")

    def __init__(self, text: str):
        self.text = text
        self.info: dict[int, tuple] = {}  # id(node) -> (node, start token, anchor token, depth)
        self.parens: dict[int, object] = {}  # id(node) -> node written in parentheses
        self.comments: list = []  # LINE_COMMENT tokens, in order
        self.checks: list = []  # ("threshold" | "bound", expr, token, strict)
        self.refs: list = []  # (ConstRef, token)
        self.last_end = 0  # end offset of the latest closing token of an atom

    # nodes and positions
    def node(self, node, start, anchor=None, *children):
        depth = 1
        for child in children:
            entry = self.info.get(id(child))
            if entry is not None and entry[3] >= depth:
                depth = entry[3] + 1
        self.info[id(node)] = (node, start, anchor or start, depth)
        if depth > MAX_DEPTH:
            raise self.error(SpecSyntaxError, f"formula is nested too deeply: more than {MAX_DEPTH} nested "
                             "operators (each & or | of a long chain counts as one level); the limit keeps "
                             "printing and checking clear of Python's recursion limit", anchor or start)
        return node

    def start(self, node):
        if hasattr(node, "type") and hasattr(node, "line"):  # a lark Token
            return node
        return self.info[id(node)][1]

    def anchor(self, node):
        return self.info[id(node)][2]

    def error(self, cls, message, tok) -> SpecError:
        return error_at(cls, message, self.text, tok.line, tok.column)

    # PCTL placement rules
    def require_state(self, node, where) -> None:
        """``node`` is an operand of ``where`` (a token): it must be a state formula."""
        if isinstance(node, A.PATH_TYPES):
            op = self.anchor(node)
            raise self.error(
                UnsupportedConstructError,
                f"temporal operator '{op}' as an operand of '{where}' is not supported: PCTL allows "
                "temporal operators only directly inside P[ ... ] with state formulas as operands "
                "(LTL-style nesting); give the inner path formula its own P operator, e.g. P>=1 [ ... ]", op)
        if isinstance(node, A.ProbQuery):
            raise self.error(
                SpecError,
                f"'{self.start(node)}=? [ ... ]' is a query (it asks for a number), so it can only be a whole "
                f"property, not an operand of '{where}'; use a bound such as P>=0.5 [ ... ] instead",
                self.start(node))

    def require_path(self, node, lsqb) -> None:
        if not isinstance(node, A.PATH_TYPES):
            raise self.error(
                SpecSyntaxError,
                "a P operator needs a path formula inside [ ... ] (X, U, F, G, W or R), not a state "
                'formula; e.g. P>=0.9 [ F "goal" ] or P=? [ "safe" U<=10 "goal" ]', self.start(node))

    def require_top(self, node) -> None:
        if isinstance(node, A.PATH_TYPES):
            op = self.anchor(node)
            raise self.error(
                SpecSyntaxError,
                f"temporal operator '{op}' outside a P operator: a path formula must be inside P[ ... ], "
                'e.g. P>=0.9 [ F "goal" ] or Pmax=? [ F<=10 "goal" ]', op)


def _ctx() -> _Ctx:
    return _local.ctx


def _collect_comment(tok):
    ctx = getattr(_local, "ctx", None)
    if ctx is not None:
        ctx.comments.append(tok)
    return tok


# ------------------------------------------------------ tree -> AST build
@dataclass
class _RawProperty:
    formula: object
    name: str | None
    name_token: object
    start: object
    end_pos: int


@dataclass
class _RawConst:
    name: str
    type: str | None
    value: object
    token: object  # the name token
    start: object  # the 'const' token


def _make_builder():
    from lark import Transformer  # start-up time: lark loads only when a formula is parsed

    class Builder(Transformer):
        """Inline transformer: lark calls one method per reduced rule (children already built)."""

        # ---- arithmetic
        def number(self, c):
            tok = c[0]
            text = str(tok)
            try:
                value = int(text) if text.isdigit() else float(text)
            except ValueError:
                raise _ctx().error(SpecSyntaxError, f"number {text[:30]}... has too many digits", tok) from None
            return _ctx().node(A.Number(value), tok)

        def const_ref(self, c):
            tok = c[0]
            ctx = _ctx()
            name = str(tok)
            if name in RESERVED:
                raise ctx.error(SpecSyntaxError, f"'{name}' is a reserved word of PRISM's property language, "
                                "not a constant", tok)
            ref = A.ConstRef(name, tok.line, tok.column)
            ctx.refs.append((ref, tok))
            return ctx.node(ref, tok)

        def negate(self, c):
            minus, operand = c
            ctx = _ctx()
            if type(operand) is A.Number and id(operand) not in ctx.parens:
                return ctx.node(A.Number(-operand.value), minus)  # a negative literal
            return ctx.node(A.Negate(operand), minus, None, operand)

        def arith_binary(self, c):
            left, op, right = c
            ctx = _ctx()
            return ctx.node(A.Arith(str(op), left, right), ctx.start(left), op, left, right)

        def arith_paren(self, c):
            ctx = _ctx()
            inner = c[1]
            ctx.parens[id(inner)] = inner
            return inner

        # ---- state formulas
        def true(self, c):
            ctx = _ctx()
            ctx.last_end = c[0].end_pos
            return ctx.node(A.BoolLiteral(True), c[0])

        def false(self, c):
            ctx = _ctx()
            ctx.last_end = c[0].end_pos
            return ctx.node(A.BoolLiteral(False), c[0])

        def label(self, c):
            tok = c[0]
            ctx = _ctx()
            ctx.last_end = tok.end_pos
            name = _unquote(str(tok))
            if not name:
                raise ctx.error(SpecSyntaxError, 'empty label "": a label needs a name, e.g. "Fail"', tok)
            return ctx.node(A.Label(name), tok)

        def paren(self, c):
            ctx = _ctx()
            inner = c[1]
            ctx.last_end = c[2].end_pos
            ctx.parens[id(inner)] = inner
            return inner

        def not_(self, c):
            tok, operand = c
            ctx = _ctx()
            ctx.require_state(operand, tok)
            return ctx.node(A.Not(operand), tok, None, operand)

        def _binary(self, c, cls):
            left, tok, right = c
            ctx = _ctx()
            ctx.require_state(left, tok)
            ctx.require_state(right, tok)
            return ctx.node(cls(left, right), ctx.start(left), tok, left, right)

        def and_(self, c):
            return self._binary(c, A.And)

        def or_(self, c):
            return self._binary(c, A.Or)

        def iff(self, c):
            return self._binary(c, A.Iff)

        def implies(self, c):
            return self._binary(c, A.Implies)

        def comparison(self, c):
            return c[0]

        def prob_bound(self, c):
            p_tok, cmp_tok, threshold, lsqb, path, rsqb = c
            ctx = _ctx()
            ctx.require_path(path, lsqb)
            ctx.checks.append(("threshold", threshold, ctx.start(threshold), False))
            ctx.last_end = rsqb.end_pos
            return ctx.node(A.ProbBound(str(cmp_tok), threshold, path), p_tok, None, threshold, path)

        def prob_query(self, c):  # P=? / Pmax=? / Pmin=? [ path ]
            return self._query(c[0], c[0], c[3], c[4], c[5])

        def prob_query_spaced(self, c):  # `P min=? [ path ]`: the optimum is the second token
            return self._query(c[0], c[1], c[4], c[5], c[6])

        def _query(self, p_tok, optimum_tok, lsqb, path, rsqb):
            ctx = _ctx()
            ctx.require_path(path, lsqb)
            ctx.last_end = rsqb.end_pos
            return ctx.node(A.ProbQuery(_OPTIMUM[optimum_tok.type], path), p_tok, None, path)

        # ---- path formulas
        def bound(self, c):
            op, value = c
            ctx = _ctx()
            strict = op.type == "LT"
            ctx.checks.append(("bound", value, ctx.start(value), strict))
            return ctx.node(A.StepBound(strict, value), op, None, value)

        def unary_path(self, c):
            op, operand = c[0], c[-1]
            bound = c[1] if len(c) == 3 else None
            ctx = _ctx()
            ctx.require_state(operand, op)
            if op.type == "NEXT":
                node = A.Next(operand)
            else:
                node = _UNARY_PATH[op.type](operand, bound)
            return ctx.node(node, op, op, operand)

        def binary_path(self, c):
            left, op, right = c[0], c[1], c[-1]
            bound = c[2] if len(c) == 4 else None
            ctx = _ctx()
            if isinstance(left, A.BINARY_PATH_TYPES) and id(left) not in ctx.parens:
                first = ctx.anchor(left)
                raise ctx.error(
                    SpecSyntaxError,
                    f"binary temporal operators do not chain ('{first}' and then '{op}', like a U b U c): "
                    "each side of U, W and R must be a state formula; for an inner path formula use its "
                    'own P operator, e.g. "a" U P>=1 [ "b" U "c" ]', op)
            ctx.require_state(left, op)
            ctx.require_state(right, op)
            node = _BINARY_PATH[op.type](left, right, bound)
            return ctx.node(node, ctx.start(left), op, left, right)

        # ---- statements
        def formula(self, c):
            ctx = _ctx()
            ctx.require_top(c[0])
            return c[0]

        def property(self, c):
            ctx = _ctx()
            formula = c[-1]
            ctx.require_top(formula)
            name_tok = c[0] if len(c) == 3 else None
            name = _unquote(str(name_tok)) if name_tok is not None else None
            if name_tok is not None and not name:
                raise ctx.error(SpecSyntaxError, 'empty property name "": write "name": before the formula '
                                "or leave the name out", name_tok)
            start = name_tok if name_tok is not None else ctx.start(formula)
            return _RawProperty(formula, name, name_tok, start, ctx.last_end)

        def const_type(self, c):
            return str(c[0])

        def bool_value(self, c):
            return _ctx().node(A.BoolLiteral(str(c[0]) == "true"), c[0])

        def const_decl(self, c):
            ctx = _ctx()
            start = c[0]
            rest = list(c[1:])
            ctype = rest.pop(0) if isinstance(rest[0], str) and not hasattr(rest[0], "type") else None
            name_tok = rest.pop(0)
            value = rest[1] if len(rest) == 2 else None
            name = str(name_tok)
            if name in RESERVED:
                raise ctx.error(SpecSyntaxError, f"'{name}' is a reserved word of PRISM's property language "
                                "and cannot name a constant", name_tok)
            return _RawConst(name, ctype, value, name_tok, start)

        def file(self, c):
            return [x for x in c if isinstance(x, (_RawProperty, _RawConst))]

    return Builder


def _unquote(token_text: str) -> str:
    return _ESCAPE.sub(r"\1", token_text[1:-1])


# ---------------------------------------------------------------- running
def _run(text: str, start: str):
    """Parse ``text`` from ``start``; returns (result, ctx); raises SpecError only."""
    if not isinstance(text, str):
        raise SpecSyntaxError(f"expected the formula as a string, got {type(text).__name__}")
    from lark.exceptions import LarkError, UnexpectedInput  # start-up time: lark loads only when a formula is parsed

    parser = _parser()
    ctx = _Ctx(text)
    previous = getattr(_local, "ctx", None)
    _local.ctx = ctx
    try:
        return parser.parse(text, start=start), ctx
    except SpecError:
        raise
    except UnexpectedInput as err:
        raise translate(err, text, functools.partial(_previous_token, text),
                        functools.partial(_expected_at, text, start)) from None
    except RecursionError:
        raise SpecSyntaxError(f"formula is nested too deeply (more than {MAX_DEPTH} levels)") from None
    except (LarkError, ValueError, TypeError, IndexError, KeyError, AttributeError, OverflowError) as err:
        # Not expected for any input; reported as a SpecSyntaxError so the
        # promise "only SpecError escapes" holds even if lark surprises us.
        raise SpecSyntaxError(f"could not parse the input (internal parser error {type(err).__name__}: {err})"
                              ) from err
    finally:
        _local.ctx = previous


def _previous_token(text: str, pos: int):
    """The last non-ignored token ending at or before ``pos`` (error path only)."""
    from lark.exceptions import LarkError  # start-up time: lark loads only when a formula is parsed

    last = None
    try:
        for tok in _parser().lex(text):
            if tok.end_pos is None or tok.end_pos > pos:
                break
            last = tok
    except LarkError:
        pass
    return last


def _expected_at(text: str, start: str, pos: int):
    """Terminals accepted right after ``text[:pos]``; None if that prefix is complete (error path only)."""
    from lark.exceptions import UnexpectedToken  # start-up time: lark loads only when a formula is parsed

    ctx = _Ctx(text[:pos])
    previous = getattr(_local, "ctx", None)
    _local.ctx = ctx
    try:
        _parser().parse(text[:pos], start=start)
    except UnexpectedToken as err:
        return accepted(err) if err.token.type == "$END" else set()
    except Exception:  # noqa: BLE001 - best-effort hint; the caller reports the real error
        return set()
    finally:
        _local.ctx = previous
    return None


def _check_values(ctx: _Ctx, values: Mapping[str, C.Value]) -> None:
    """Thresholds in [0, 1] and integer step bounds >= 0, where values are known."""
    lookup = C.lookup_in(values)
    for kind, expr, tok, strict in ctx.checks:
        try:
            value = C.evaluate(expr, lookup)
        except C.Unknown:
            continue  # depends on a constant set later (--const)
        except C.EvalProblem as err:
            raise ctx.error(SpecError, err.message, tok) from None
        if kind == "threshold":
            problem = C.threshold_problem(expr, value)
        else:
            problem = C.step_problem(expr, value, strict)
        if problem:
            raise ctx.error(SpecError, problem, tok)


def parse(text: str) -> A.StateFormula:
    """Parse one PCTL state formula (an optional trailing ``;`` is allowed).

    Constants stay :class:`ConstRef`; constant-free thresholds and step bounds
    are checked here, the others by :func:`resolve`.
    """
    formula, ctx = _run(text, "formula")
    _check_values(ctx, {})
    return formula


def parse_properties(text: str, *, source: str = "<string>") -> A.PropertyFile:
    """Parse a property list (``.pctl`` / ``.props`` text) into a :class:`PropertyFile`."""
    return parse_file(text, source=source)


def parse_file(text: str, *, source: str = "<string>",
               overrides: Mapping[str, str | int | float | bool] | None = None) -> A.PropertyFile:
    """:func:`parse_properties` with ``--const`` overrides (strings such as ``"4"`` or values)."""
    items, ctx = _run(text, "file")
    try:
        return _finish_file(ctx, items, dict(overrides or {}))
    except SpecError:
        raise
    except (RecursionError, ValueError, TypeError, OverflowError) as err:
        raise SpecSyntaxError(f"{source}: could not process the properties ({type(err).__name__}: {err})") from err


def _finish_file(ctx: _Ctx, items, overrides: dict) -> A.PropertyFile:
    raw_consts = [x for x in items if isinstance(x, _RawConst)]
    raw_props = [x for x in items if isinstance(x, _RawProperty)]

    seen: dict[str, _RawConst] = {}
    for rc in raw_consts:
        if rc.name in seen:
            first = seen[rc.name].token
            raise ctx.error(SpecError, f"constant {rc.name} is declared twice (first at line {first.line}, "
                            f"column {first.column})", rc.token)
        seen[rc.name] = rc
    names: dict[str, object] = {}
    for rp in raw_props:
        if rp.name is None:
            continue
        if rp.name in names:
            first = names[rp.name]
            raise ctx.error(SpecError, f'property name "{rp.name}" is used twice (first at line {first.line}, '
                            f"column {first.column})", rp.name_token)
        names[rp.name] = rp.name_token

    declared = set(seen)
    referenced = {ref.name for ref, _ in ctx.refs}
    for ref, tok in ctx.refs:
        if ref.name not in declared and ref.name not in overrides:
            raise ctx.error(SpecError, f"undefined constant {ref.name}: declare it, e.g. const int {ref.name} = 4; "
                            f"(or const int {ref.name}; and pass --const {ref.name}=VALUE)", tok)

    # Declarations, with the type of untyped ones (`const H = 4;`) inferred.
    decls = []
    for rc in raw_consts:
        decl = A.ConstDecl(rc.name, rc.type or _infer_type(rc.value), rc.value, rc.token.line, rc.token.column)
        if decl.value is not None and decl.type != "bool" and isinstance(decl.value, A.BoolLiteral):
            raise ctx.error(SpecError, f"const {decl.type} {decl.name} = {decl.value}: a {decl.type} constant "
                            "needs a number", rc.token)
        if decl.type == "bool" and decl.value is not None and not isinstance(decl.value, A.BoolLiteral):
            raise ctx.error(SpecError, f"const bool {decl.name} = {decl.value}: a bool constant needs "
                            "true or false", rc.token)
        decls.append(decl)

    # --const overrides: typed by the declaration; undeclared ones must be used.
    index = {d.name: i for i, d in enumerate(decls)}
    for name, raw in overrides.items():
        if name in index:
            decl = decls[index[name]]
            value = C.parse_value(name, raw, decl.type)
            decls[index[name]] = A.ConstDecl(name, decl.type, C.literal(value), decl.line, decl.column)
        elif name in referenced:
            value = C.parse_value(name, raw)
            decls.append(A.ConstDecl(name, C.type_of(value), C.literal(value)))
        else:
            known = ", ".join(sorted(declared)) or "none"
            raise SpecError(f"--const {name}={raw}: the properties neither declare nor use a constant {name} "
                            f"(declared constants: {known})")

    try:
        values = C.evaluate_constants(decls, {})
    except SpecError as err:
        if err.line is not None:
            raise error_at(type(err), err.message, ctx.text, err.line, err.column) from None
        raise
    _check_values(ctx, values)

    results = _result_comments(ctx)
    properties = []
    prev_end = -1
    for rp in raw_props:
        start_pos = rp.start.start_pos
        expected = _pick_result(results, prev_end, start_pos, values)
        source = ctx.text[start_pos:rp.end_pos]
        properties.append(A.Property(rp.formula, rp.name, expected, rp.start.line, rp.start.column, source))
        prev_end = rp.end_pos
    return A.PropertyFile(tuple(decls), tuple(properties))


def _infer_type(value) -> str:
    if value is None:
        return "int"
    if isinstance(value, A.BoolLiteral):
        return "bool"
    try:
        v = C.evaluate(value, C.lookup_in({}))
    except (C.Unknown, C.EvalProblem):
        return "int"
    return C.type_of(v)


def _result_comments(ctx: _Ctx) -> list:
    out = []
    for tok in ctx.comments:
        try:
            rc = scan_result_comment(str(tok), tok.start_pos, tok.line, tok.column)
        except ValueError as err:
            raise ctx.error(SpecError, str(err), tok) from None
        if rc is not None:
            out.append(rc)
    return out


def _pick_result(results, after: int, before: int, values) -> object:
    """The RESULT comment that applies to the property starting at ``before``.

    Comments between the previous property's end and this property's start
    count; a valuation-specific one matching the constants wins over a plain
    one; among equals the last wins.
    """
    plain = specific = None
    for rc in results:
        if after < rc.pos < before:
            if not rc.valuation:
                plain = rc
            elif matches(rc.valuation, values):
                specific = rc
    chosen = specific or plain
    return chosen.expected if chosen is not None else None
