"""Positioned error messages in words: source context with a caret, and the
translation of lark's parse errors into :class:`SpecSyntaxError` /
:class:`UnsupportedConstructError`.
"""

from __future__ import annotations

import re
import unicodedata

from pctl_varpomdp.errors import SpecError, SpecSyntaxError, UnsupportedConstructError

_MAX_CONTEXT = 100  # characters of a long source line shown around the caret

# Terminal name -> words.
WORDS = {
    "STRING": 'a quoted label such as "Fail"',
    "NAME": "a constant name",
    "NUMBER": "a number",
    "TRUE": "'true'",
    "FALSE": "'false'",
    "P": "'P'",
    "PMAX": "'Pmax'",
    "PMIN": "'Pmin'",
    "MIN": "'min'",
    "MAX": "'max'",
    "NEXT": "'X'",
    "EVENTUALLY": "'F'",
    "GLOBALLY": "'G'",
    "UNTIL": "'U'",
    "WEAK_UNTIL": "'W'",
    "RELEASE": "'R'",
    "CONST": "'const'",
    "INT_TYPE": "'int'",
    "DOUBLE_TYPE": "'double'",
    "BOOL_TYPE": "'bool'",
    "IFF": "'<=>'",
    "IMPLIES": "'=>'",
    "LE": "'<='",
    "GE": "'>='",
    "LT": "'<'",
    "GT": "'>'",
    "EQ": "'='",
    "QMARK": "'?'",
    "OR": "'|'",
    "AND": "'&'",
    "NOT": "'!'",
    "LPAR": "'('",
    "RPAR": "')'",
    "LSQB": "'['",
    "RSQB": "']'",
    "PLUS": "'+'",
    "MINUS": "'-'",
    "STAR": "'*'",
    "SLASH": "'/'",
    "SEMI": "';'",
    "COLON": "':'",
    "$END": "end of input",
}

STATE_START = {"STRING", "TRUE", "FALSE", "P", "PMAX", "PMIN", "LPAR", "NOT"}
TEMPORAL_UNARY = {"NEXT", "EVENTUALLY", "GLOBALLY"}
TEMPORAL_BINARY = {"UNTIL", "WEAK_UNTIL", "RELEASE"}
TEMPORAL = TEMPORAL_UNARY | TEMPORAL_BINARY
LOGICAL_BINARY = {"AND", "OR", "IMPLIES", "IFF"}
COMPARISONS = {"LE", "LT", "GE", "GT"}
ARITH_START = {"NUMBER", "NAME", "MINUS", "LPAR"}
ARITH_OPS = {"PLUS", "MINUS", "STAR", "SLASH"}

STATE_EXAMPLE = 'a state formula (a label such as "Fail", true, false, !, ( or P>=p [ ... ])'
PATH_EXAMPLE = 'a path formula such as F<=k "label", G "safe", X "a" or "a" U<=k "b"'


# ------------------------------------------------------------- positioning
def source_context(text: str, line: int, column: int) -> str:
    """The source line and a caret under ``column`` (both 1-based)."""
    lines = text.split("\n")
    if not 1 <= line <= len(lines):
        return ""
    src = lines[line - 1].rstrip("\r")
    col = max(1, min(column, len(src) + 1))
    start = 0
    if len(src) > _MAX_CONTEXT:
        start = max(0, min(col - 1 - _MAX_CONTEXT // 2, len(src) - _MAX_CONTEXT))
        src = src[start:start + _MAX_CONTEXT]
    shown = "".join(ch if ch == "\t" or ch.isprintable() else "?" for ch in src)
    pad = "".join("\t" if ch == "\t" else " " for ch in shown[:col - 1 - start])
    return f"  {shown}\n  {pad}^"


def error_at(cls, message: str, text: str, line: int | None, column: int | None,
             expected: tuple[str, ...] = ()) -> SpecError:
    """A positioned error of class ``cls`` with the caret context."""
    if line is None:
        return cls(message, expected=expected)
    column = column or 1
    return cls(message, line=line, column=column, context=source_context(text, line, column),
               expected=expected)


# ------------------------------------------------------------ token words
def describe_char(ch: str) -> str:
    if ch.isprintable() and not ch.isspace():
        return f"character {ch!r}"
    name = unicodedata.name(ch, "")
    return f"character U+{ord(ch):04X}" + (f" ({name})" if name else "")


def describe_token(tok) -> str:
    kind = tok.type
    if kind == "$END":
        return "end of input"
    value = str(tok)
    if len(value) > 40:
        value = value[:37] + "..."
    if kind == "STRING":
        return f"label {value}"
    if kind == "NAME":
        return f"name '{value}'"
    if kind == "NUMBER":
        return f"number {value}"
    return f"'{value}'"


def expected_words(expected) -> tuple[str, ...]:
    return tuple(sorted(WORDS.get(name, name) for name in expected))


def _what_is_expected(expected: set[str], prev) -> str:
    """Words for what the parser wanted, given the previous token (or None)."""
    prev_type = prev.type if prev is not None else None
    prev_text = f"'{prev}'" if prev is not None else ""
    if expected == {"EQ"} and prev_type in ("PMAX", "PMIN", "MAX", "MIN"):
        return (f"'=?' after {prev_text} (Pmax and Pmin only ask for a value, as in {prev}=? [ ... ]; "
                "a bound P<=p already quantifies over all policies)")
    if COMPARISONS <= expected and "EQ" in expected:
        return "a comparison (<=, <, >=, >) or '=?' after 'P', as in P>=0.9 [ ... ] or P=? [ ... ]"
    if expected == {"QMARK"}:
        return "'?' after '=' (queries are written P=?, Pmax=?, Pmin=?)"
    if "STRING" in expected and TEMPORAL_UNARY <= expected:
        if prev_type == "LSQB":
            return PATH_EXAMPLE + " after '['"
        if prev_type in TEMPORAL:
            where = f"as the operand of {prev_text}"
            if "LE" in expected:
                where += " (or a step bound <=k / <k)"
            return f"{STATE_EXAMPLE} {where}"
        if prev_type is None:
            return "a formula such as P<=0.1 [ F<=10 \"crash\" ], Pmax=? [ F \"goal\" ] or \"label\""
        return STATE_EXAMPLE + (f" after {prev_text}" if prev_text else "")
    if "STRING" in expected:
        if prev_type in LOGICAL_BINARY or prev_type == "NOT":
            return (f"{STATE_EXAMPLE} after {prev_text} (temporal operators inside logical ones "
                    "need parentheses, and are only allowed directly inside P[ ... ])")
        return STATE_EXAMPLE + (f" after {prev_text}" if prev_text else "")
    if ARITH_START <= expected:
        if prev_type in COMPARISONS and "RSQB" not in expected:
            return f"a number or constant after {prev_text}"
        return "a number, a constant name, '-' or '('" + (f" after {prev_text}" if prev_text else "")
    if expected & {"$END", "SEMI"} and "STRING" not in expected:
        text = "';' or end of input" if {"$END", "SEMI"} <= expected else (
            "end of input" if "$END" in expected else "';'")
        if expected & LOGICAL_BINARY:
            text += ", or a logical operator (&, |, =>, <=>)"
        return text
    if expected >= {"RSQB"} and expected & TEMPORAL_BINARY:
        return "']' to close the P operator, or a binary temporal operator (U, W, R)"
    if expected == {"RSQB"} or (expected >= {"RSQB"} and expected & ARITH_OPS):
        return "']' to close the P operator" + (" or an arithmetic operator" if expected & ARITH_OPS else "")
    if "LSQB" in expected and not (expected & TEMPORAL):
        return "'[' to start the path formula of the P operator, as in P>=0.9 [ F \"goal\" ]"
    words = expected_words(expected)
    if len(words) > 8:
        words = words[:8] + ("...",)
    if len(words) == 1:
        return words[0]
    return "one of " + ", ".join(words)


# ------------------------------------------------------- unsupported PRISM
_LOWER_BOUND = {"GE", "GT", "EQ", "LSQB"}


def _unsupported_token(tok, expected: set[str], text: str, prev) -> str | None:
    """Message when the unexpected token starts a PRISM construct outside PCTL."""
    kind, value = tok.type, str(tok)
    pos = tok.end_pos if tok.end_pos is not None else 0
    after = text[pos:pos + 40].lstrip()
    wants_state = "STRING" in expected
    if kind == "RELEASE" and wants_state or (kind == "NAME" and value in ("Rmax", "Rmin")):
        return "reward operators (R{...}, R=?, Rmax=?, Rmin=?) are not supported: this tool checks PCTL probabilities only"
    if kind == "NAME" and value == "S" and (wants_state or after[:1] in ("=", "<", ">", "[")):
        return "the steady-state operator S is not supported (only P operators over paths)"
    if kind == "NAME" and value in ("E", "A") and after.startswith("["):
        return f"the path quantifier {value} [ ... ] (CTL) is not supported; use a P operator such as P>=1 [ ... ]"
    if kind == "NAME" and value == "filter" and after.startswith("("):
        return "filter(...) is not supported; properties are evaluated in the initial belief"
    if kind == "NAME" and value == "multi" and after.startswith("("):
        return "multi-objective queries multi(...) are not supported"
    if kind == "NAME" and value in ("label", "formula") and (prev is None or prev.type == "SEMI"):
        return f"'{value}' definitions in property files are not supported; labels come from the model"
    if kind == "LT" and text[tok.start_pos:tok.start_pos + 2] == "<<":
        return "game operators <<...>> (rPATL) are not supported"
    if kind in _LOWER_BOUND and prev is not None and prev.type in TEMPORAL - {"NEXT"} and "LE" in expected:
        return (f"time bound {value}... after '{prev}' is not supported: only upper step bounds <=k and <k "
                "(PRISM's >=t, >t, =t and [t1,t2] bounds are outside this tool)")
    return None


def _unsupported_char(ch: str, text: str, pos: int) -> str | None:
    if ch == "{":
        return ("'{' is not supported: reward structures R{...} and PRISM's old-style filters {...} "
                "are outside this tool's PCTL fragment")
    if text.startswith("<<", pos):
        return "game operators <<...>> (rPATL) are not supported"
    return None


# --------------------------------------------------------------- translate
def translate(err, text: str, previous_token, expected_at) -> SpecError:
    """Turn a lark ``UnexpectedInput`` into a positioned SpecSyntaxError.

    ``previous_token(pos)`` returns the last token ending at or before
    ``pos`` (or None); ``expected_at(pos)`` the terminals the parser accepts
    at ``pos`` (None: the text before ``pos`` is complete).  Both are only
    called on this error path.
    """
    from lark.exceptions import UnexpectedCharacters, UnexpectedToken  # start-up time: only on the error path

    if isinstance(err, UnexpectedCharacters):
        pos = err.pos_in_stream
        ch = text[pos] if 0 <= pos < len(text) else ""
        line, column = err.line, err.column
        if ch == '"':
            return error_at(SpecSyntaxError, 'unterminated string: a label or property name needs a closing " '
                            "on the same line", text, line, column)
        if text.startswith("/*", pos):
            return error_at(SpecSyntaxError, "unterminated comment: '/*' without a closing '*/'",
                            text, line, column)
        message = _unsupported_char(ch, text, pos)
        if message:
            return error_at(UnsupportedConstructError, message, text, line, column)
        prev = previous_token(pos)
        allowed = expected_at(pos)
        hint = ""
        if ch == "'":
            hint = ' (labels are written in double quotes, e.g. "Fail")'
        elif ch in "=" and text.startswith("==", pos):
            hint = " (PRISM comparisons of state variables are not supported; use labels)"
        if allowed:
            return error_at(SpecSyntaxError, f"unexpected {describe_char(ch)}{hint}; expected "
                            f"{_what_is_expected(allowed, prev)}", text, line, column, expected_words(allowed))
        after = " after a complete formula" if allowed is None and text[:pos].strip() else ""
        return error_at(SpecSyntaxError, f"unexpected {describe_char(ch)}{after}{hint}", text, line, column)

    if isinstance(err, UnexpectedToken):
        tok = err.token
        expected = accepted(err)
        if tok.type == "$END":
            line = getattr(tok, "end_line", None) or tok.line or 1
            column = getattr(tok, "end_column", None) or tok.column or 1
            if not text.strip():
                line, column = 1, 1
            pos = len(text)
        else:
            line, column, pos = tok.line, tok.column, tok.start_pos
        if tok.type == "SLASH" and text.startswith("/*", pos):
            return error_at(SpecSyntaxError, "unterminated comment: '/*' without a closing '*/'",
                            text, line, column)
        prev = previous_token(pos)
        message = _unsupported_token(tok, expected, text, prev)
        if message:
            return error_at(UnsupportedConstructError, message, text, line, column)
        if tok.type == "$END" and not text.strip(" \t\r\n"):
            return error_at(SpecSyntaxError, "empty input: expected a formula such as "
                            "P<=0.1 [ F<=10 \"crash\" ]", text, 1, 1, expected_words(expected))
        if tok.type == "$END" and _only_comments(text):
            return error_at(SpecSyntaxError, "no formula, only comments: expected a formula such as "
                            "P<=0.1 [ F<=10 \"crash\" ]", text, line, column, expected_words(expected))
        hint = ""
        value = str(tok)
        if tok.type == "NAME" and "STRING" in expected and value in ("p", "pmax", "pmin", "PMAX", "PMIN"):
            hint = " (the probability operator is written P, Pmax=? or Pmin=?)"
        elif tok.type == "NAME" and "STRING" in expected and value in ("f", "g", "x", "u", "w", "r"):
            hint = f' (labels are quoted: "{tok}"; temporal operators are capitals: {value.upper()})'
        elif tok.type == "NAME" and "STRING" in expected:
            hint = f' (labels are quoted: "{tok}"; state variables are not supported)'
        elif tok.type in ("AND", "OR") and prev is not None and prev.type == tok.type:
            hint = f" (write a single '{value}')"
        elif tok.type == "MINUS" and text.startswith("->", pos):
            hint = " (implication is written =>)"
        elif expected == {"$END"} and prev is not None and prev.type == "SEMI":
            hint = " (this reads one formula; property lists are read by parse_properties / a .pctl file)"
        elif tok.type == "NOT" and text.startswith("!=", pos):
            hint = " (comparisons of state variables are not supported; use labels)"
        elif tok.type == "COLON":
            hint = " (property names are only allowed in property files, before the formula)"
        elif tok.type == "STRING" and prev is not None and prev.type == "STRING":
            hint = " (is an operator such as & or | missing?)"
        return error_at(SpecSyntaxError, f"unexpected {describe_token(tok)}{hint}; expected "
                        f"{_what_is_expected(expected, prev)}", text, line, column, expected_words(expected))

    line = getattr(err, "line", None)
    column = getattr(err, "column", None)
    if not isinstance(line, int) or line < 1:
        line, column = None, None
    return error_at(SpecSyntaxError, f"syntax error: {type(err).__name__}", text, line, column)


def accepted(err) -> set[str]:
    """Terminals the parser would accept where ``err`` (UnexpectedToken) happened.

    lark's ``expected`` comes from a possibly merged LALR state; the
    interactive parser's ``accepts()`` tries each terminal (callbacks off).
    """
    try:
        return set(err.interactive_parser.accepts())
    except Exception:  # noqa: BLE001 - fall back to lark's (coarser) set
        return set(err.expected or ())


_COMMENTS = re.compile(r"//[^\n]*|/\*.*?\*/", re.DOTALL)


def _only_comments(text: str) -> bool:
    return not _COMMENTS.sub("", text).strip()
