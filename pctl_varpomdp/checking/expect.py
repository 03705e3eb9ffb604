"""``// RESULT:`` expectations against check results (``check --expect``; docs/property-files.md#expectations).

* ``true`` / ``false``: the verdict must be ``satisfied`` / ``violated``
  (``unknown``, a query or an error fails);
* ``[lo,hi]``: the certified bracket must lie inside: ``lo - tol <= lower`` and
  ``upper <= hi + tol``;
* a number ``x``: ``lower - tol <= x <= upper + tol``;
* ``Error:word``: checking must have failed with ``word`` in the message
  (case-insensitive).

``tol = 1e-6 * max(|a|, |b|)`` for the two numbers ``a``, ``b`` compared: relative to the
larger magnitude, so ``RESULT: 0`` needs a bracket reaching 0 (1e-7 does not pass).
"""

from __future__ import annotations

from dataclasses import dataclass

from pctl_varpomdp.checking.result import CheckResult
from pctl_varpomdp.logic import ast

REL_TOL = 1e-6


@dataclass(frozen=True)
class ExpectationOutcome:
    """Whether one property met its ``// RESULT`` expectation, with both sides as text."""

    name: str | None
    formula: str
    passed: bool
    expected: str
    got: str

    def to_json(self) -> dict:
        return {"expected": self.expected, "passed": self.passed, "got": self.got}


def _leq(a: float, b: float) -> bool:
    """a <= b up to the relative tolerance."""
    return a <= b + REL_TOL * max(abs(a), abs(b))


def _describe(result: CheckResult) -> str:
    if result.error is not None:
        return f"error: {result.error}"
    parts = []
    if result.verdict is not None:
        parts.append(result.verdict)
    if result.lower is not None and result.upper is not None:
        parts.append(f"bracket [{result.lower:.10g}, {result.upper:.10g}]")
    if result.estimate is not None:
        parts.append(f"estimate {result.estimate:.10g}")
    return ", ".join(parts) or "no value"


def expected_text(expected) -> str:
    if isinstance(expected, ast.ExpectedBool):
        return "true" if expected.value else "false"
    if isinstance(expected, ast.ExpectedValue):
        return expected.text or repr(expected.value)
    if isinstance(expected, ast.ExpectedInterval):
        return f"[{expected.low!r},{expected.high!r}]"
    if isinstance(expected, ast.ExpectedError):
        return f"Error:{expected.word}"
    return str(expected)


def holds(expected, result: CheckResult) -> bool:
    """True iff ``result`` meets ``expected`` (see the module doc)."""
    if isinstance(expected, ast.ExpectedError):
        return result.error is not None and expected.word.lower() in result.error.lower()
    if result.error is not None:
        return False
    if isinstance(expected, ast.ExpectedBool):
        return result.verdict == ("satisfied" if expected.value else "violated")
    if result.lower is None or result.upper is None:
        return False
    if isinstance(expected, ast.ExpectedInterval):
        return _leq(expected.low, result.lower) and _leq(result.upper, expected.high)
    if isinstance(expected, ast.ExpectedValue):
        x = float(expected.value)
        return _leq(result.lower, x) and _leq(x, result.upper)
    raise TypeError(f"unknown expectation {expected!r}")


def compare(properties, results) -> list[ExpectationOutcome | None]:
    """One outcome per property, aligned with ``results``; None where a property has no expectation."""
    return [None if prop.expected is None else
            ExpectationOutcome(prop.name, res.formula, holds(prop.expected, res), expected_text(prop.expected),
                               _describe(res))
            for prop, res in zip(properties, results)]
