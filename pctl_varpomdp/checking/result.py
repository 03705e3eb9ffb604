"""The result of checking one property: a frozen value with a JSON form."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from pctl_varpomdp.serialise import json_safe

VERDICTS = ("satisfied", "violated", "unknown")

JSON_KEYS = ("name", "formula", "verdict", "estimate", "lower", "upper", "confidence",
             "bracket_confidence", "eps_B",
             "error_bound", "horizon", "partition", "quantity", "pbvi_value", "method", "notes",
             "details", "error", "interrupted", "seconds")


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one property (docs/semantics.md, docs/results.md).

    ``lower <= estimate <= upper`` bracket the probability of the path formula
    *as written*, for the optimum named by ``quantity`` ("max"/"min"; None for
    propositional formulas).  ``verdict`` is None for ``=?`` queries and for
    errors; ``error`` holds the message when the property could not be checked.
    ``confidence = 1 - details["model_delta"] - details["initial_delta"] - details["check_delta"]``
    is the verdict's (``check_delta`` 0 when the exact bounds alone decide it; ``initial_delta``: the
    confidence set of ``check --initial robust``, else 0); ``bracket_confidence`` the same with
    ``details["bracket_delta"]``, the failure probability of the bracket's statistical sides (0 only
    when both are exact), so it is the probability that ``[lower, upper]`` holds (None: no bracket).
    ``interrupted``: the check was stopped (Ctrl-C) while this property ran; the bracket is the one
    reached so far (docs/results.md).  ``seconds`` is the wall time (the one field that differs
    between runs).
    """

    name: str | None
    formula: str
    verdict: str | None = None
    estimate: float | None = None
    lower: float | None = None
    upper: float | None = None
    confidence: float | None = None
    bracket_confidence: float | None = None
    eps_B: float | None = None
    error_bound: float | None = None
    horizon: int | None = None
    partition: Mapping[str, list[str]] | None = None
    quantity: str | None = None
    pbvi_value: float | None = None
    method: str = ""
    notes: tuple[str, ...] = ()
    details: Mapping[str, Any] = field(default_factory=dict)
    error: str | None = None
    interrupted: bool = False
    policy: Any = field(default=None, compare=False, repr=False)  # PBVI policy object (not in the JSON)
    seconds: float | None = field(default=None, compare=False)

    @property
    def model_delta(self) -> float:
        return float(self.details.get("model_delta", 0.0) or 0.0)

    @property
    def initial_delta(self) -> float:
        return float(self.details.get("initial_delta", 0.0) or 0.0)

    @property
    def check_delta(self) -> float:
        return float(self.details.get("check_delta", 0.0) or 0.0)

    @property
    def bracket_delta(self) -> float:
        """Failure probability of the bracket's statistical sides (the verdict's ``check_delta`` where
        the result records none)."""
        return float(self.details.get("bracket_delta", self.check_delta) or 0.0)

    def to_json(self) -> dict:
        """JSON-safe dict with exactly the keys of :data:`JSON_KEYS`."""
        return {key: json_safe(getattr(self, key)) for key in JSON_KEYS}


def joint_confidence(results, *, brackets: bool = False) -> float | None:
    """Probability that every checked verdict (``brackets``: every bracket) of one file holds at once
    (None: nothing was checked).

    ``max(0, 1 - model_delta - initial_delta - sum_i delta_i)`` with ``delta_i`` the verdict's
    ``check_delta`` (``brackets``: ``bracket_delta``): the model's intervals (and the initial belief's
    confidence set) are one event shared by every property; the properties' statistical sides draw
    independent streams, and a union bound over them needs no independence at all.
    """
    checked = [r for r in results if r.error is None]
    if not checked:
        return None
    model_delta = max(r.model_delta for r in checked)
    initial_delta = max(r.initial_delta for r in checked)
    deltas = (r.bracket_delta if brackets else r.check_delta for r in checked)
    return max(0.0, 1.0 - model_delta - initial_delta - sum(deltas))
