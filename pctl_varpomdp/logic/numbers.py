"""Numbers as PCTL text: the literal syntax, printing that reads back exactly, parsing.

Shared by the printer, the constants (``--const`` values) and the ``// RESULT``
comments, so none of them imports another for a number.
"""

from __future__ import annotations

import math
import re

INT_TEXT = re.compile(r"[+-]?[0-9]+\Z")
# A signed decimal number as written in --const values and // RESULT comments.
NUMBER_TEXT = re.compile(r"[+-]?(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")


def format_number(value) -> str:
    """``int`` as digits, ``float`` via ``repr`` (round-trips exactly), bools as ``true``/``false``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)  # not valid syntax; only reachable for hand-built ASTs
    return repr(float(value))


def is_negative(value) -> bool:
    """``value < 0``, counting ``-0.0`` as negative (it prints with a minus sign)."""
    return isinstance(value, (int, float)) and (value < 0 or (value == 0 and math.copysign(1.0, value) < 0))


def parse_number(text: str) -> float:
    """A finite number or fraction ``a/b`` as float; ``ValueError`` otherwise."""
    text = text.strip()
    bad = ValueError(f"'{text}' is not a finite number or fraction")
    if "/" in text:
        num, _, den = text.partition("/")
        if not (NUMBER_TEXT.match(num.strip()) and NUMBER_TEXT.match(den.strip())):
            raise bad
        d = float(den)
        if d == 0:
            raise bad
        value = float(num) / d
    else:
        if not NUMBER_TEXT.match(text):
            raise bad
        value = float(text)
    if not math.isfinite(value):
        raise bad
    return value
