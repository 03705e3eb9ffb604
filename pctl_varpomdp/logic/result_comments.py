"""PRISM's ``// RESULT: ...`` regression comments.

A line comment ``// RESULT: <expected>`` (or ``// RESULT (K=2,H=3): <expected>``
for one constant valuation) states the expected outcome of the next property:
a number, a fraction ``5/7``, an interval ``[lo,hi]``, ``true``/``false``,
``Error`` or ``Error:word``; ``?`` means "not checked".  The lexer hands every
line comment to :func:`scan_result_comment`; comments inside strings are never
comments, so no text pre-scan is needed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from pctl_varpomdp.logic.ast import ExpectedBool, ExpectedError, ExpectedInterval, ExpectedValue
from pctl_varpomdp.logic.numbers import parse_number

_RESULT = re.compile(r"//\s*RESULT\b\s*(?:\((?P<valuation>[^)]*)\))?\s*:(?P<value>.*)\Z", re.DOTALL)
_INTERVAL = re.compile(r"\[(?P<low>[^,\]]*),(?P<high>[^,\]]*)\]\Z")
_ERROR = re.compile(r"error\s*(?::\s*(?P<word>.*))?\Z", re.IGNORECASE | re.DOTALL)

HELP = "expected a number, a fraction like 5/7, an interval [lo,hi], true, false, Error or Error:word"


@dataclass(frozen=True)
class ResultComment:
    """One ``// RESULT`` comment: its parsed expectation and where it is."""

    expected: object  # Expected | None ("?" = not checked)
    valuation: tuple[tuple[str, str], ...]  # () = applies to every valuation
    pos: int
    line: int
    column: int


def parse_expected(text: str):
    """Parse the part after ``RESULT:``; ``ValueError`` with the reason if malformed."""
    text = text.strip().lstrip("~").strip()  # `~0.5`: PRISM's "approximately"
    lower = text.lower()
    if lower in ("true", "false"):
        return ExpectedBool(lower == "true")
    if text == "?":
        return None
    m = _ERROR.match(text)
    if m:
        return ExpectedError((m.group("word") or "").strip())
    m = _INTERVAL.match(text)
    if m:
        low, high = parse_number(m.group("low")), parse_number(m.group("high"))
        if low > high:
            raise ValueError(f"interval [{m.group('low').strip()},{m.group('high').strip()}] has low > high")
        return ExpectedInterval(low, high)
    return ExpectedValue(parse_number(text), text)


def scan_result_comment(token_text: str, pos: int, line: int, column: int) -> ResultComment | None:
    """Parse a line comment; None if it is not a RESULT comment.

    Raises ``ValueError(reason)`` for a RESULT comment whose value is malformed.
    """
    m = _RESULT.match(token_text.rstrip("\r"))
    if m is None:
        return None
    valuation = []
    raw = (m.group("valuation") or "").strip()
    if raw:
        for part in raw.split(","):
            name, eq, value = part.partition("=")
            if not eq or not name.strip():
                raise ValueError(f"constant valuation '({raw})' should look like (K=2,H=3)")
            valuation.append((name.strip(), value.strip()))
    try:
        expected = parse_expected(m.group("value"))
    except ValueError as err:
        raise ValueError(f"unrecognised RESULT value: {err}; {HELP}") from None
    return ResultComment(expected, tuple(valuation), pos, line, column)


def matches(valuation: tuple[tuple[str, str], ...], values: dict) -> bool:
    """Does a ``RESULT (K=2)`` valuation agree with the constant values?"""
    for name, text in valuation:
        if name not in values:
            return False
        have = values[name]
        if isinstance(have, bool):
            if text.lower() != ("true" if have else "false"):
                return False
            continue
        try:
            if parse_number(text) != have:
                return False
        except ValueError:
            return False
    return True
