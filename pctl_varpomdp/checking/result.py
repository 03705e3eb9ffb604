"""The result of checking one property: a frozen value with a JSON form."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from pctl_varpomdp.serialise import json_safe

VERDICTS = ("satisfied", "violated", "unknown")

JSON_KEYS = ("name", "formula", "verdict", "estimate", "lower", "upper", "confidence", "eps_B",
             "error_bound", "horizon", "partition", "quantity", "pbvi_value", "method", "notes",
             "details", "error")


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one property (DESIGN §5, §7).

    ``lower <= estimate <= upper`` bracket the probability of the path formula
    *as written*, for the optimum named by ``quantity`` ("max"/"min"; None for
    propositional formulas).  ``verdict`` is None for ``=?`` queries and for
    errors; ``error`` holds the message when the property could not be checked.
    """

    name: str | None
    formula: str
    verdict: str | None = None
    estimate: float | None = None
    lower: float | None = None
    upper: float | None = None
    confidence: float | None = None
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
    policy: Any = field(default=None, compare=False, repr=False)  # PBVI policy object (not in the JSON)

    @property
    def is_query(self) -> bool:
        return self.error is None and self.verdict is None

    def to_json(self) -> dict:
        """JSON-safe dict with exactly the keys of :data:`JSON_KEYS`."""
        return {key: json_safe(getattr(self, key)) for key in JSON_KEYS}
