"""Rendering check results: a readable table and the JSON document of DESIGN §7."""

from __future__ import annotations

import json
from typing import Iterable, Sequence

from pctl_varpomdp.checking.result import CheckResult, json_safe


def _num(x, digits: int = 6) -> str:
    return "-" if x is None else f"{x:.{digits}g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.3e}"


def _bracket(r: CheckResult) -> str:
    if r.lower is None or r.upper is None:
        return "-"
    return f"[{_num(r.lower)}, {_num(r.upper)}]"


def _verdict(r: CheckResult) -> str:
    if r.error is not None:
        return "ERROR"
    return r.verdict or "value"


def model_summary(model) -> str:
    kind = "fully observable" if model.is_fully_observable else "partially observable"
    if model.is_interval:
        kind += ", interval"
    return f"{model.num_states} states, {model.num_actions} actions, {kind}"


def render_table(results: Sequence[CheckResult], *, model=None, show_notes: bool = True) -> str:
    """Plain-text table, one row per property, errors and notes below."""
    headers = ("name", "verdict", "estimate", "[lower, upper]", "confidence", "quantity", "eps_B", "error_bound",
               "formula")
    rows = []
    for i, r in enumerate(results, 1):
        rows.append((r.name or f"#{i}", _verdict(r), _num(r.estimate), _bracket(r),
                     "-" if r.confidence is None else f"{r.confidence:g}", r.quantity or "-",
                     _num(r.eps_B), _num(r.error_bound), r.formula))
    widths = [max(len(h), *(len(row[j]) for row in rows)) if rows else len(h) for j, h in enumerate(headers)]
    lines = []
    if model is not None:
        lines.append(f"model: {model.name or '(unnamed)'} ({model_summary(model)})")
    fmt = "  ".join(f"{{:<{w}}}" for w in widths[:-1]) + "  {}"
    lines.append(fmt.format(*headers))
    lines.append(fmt.format(*("-" * w for w in widths[:-1]), "-" * len(headers[-1])))
    lines.extend(fmt.format(*row) for row in rows)
    extra: list[str] = []
    notes: dict[str, list[str]] = {}
    for i, r in enumerate(results, 1):
        label = r.name or f"#{i}"
        if r.error is not None:
            extra.append(f"{label}: error: {r.error}")
        elif show_notes:
            if r.pbvi_value is not None:
                extra.append(f"{label}: planner value pbvi_value={_num(r.pbvi_value)} (not a bound)")
            if r.details.get("error_bound_vacuous"):
                extra.append(f"{label}: error_bound >= 1 is vacuous (no guarantee)")
            for n in r.notes:
                notes.setdefault(n, []).append(label)
    # a note shared by several properties is printed once
    extra.extend(f"{', '.join(labels)}: {n}" for n, labels in notes.items())
    if extra:
        lines.append("")
        lines.extend(extra)
    return "\n".join(lines)


def results_document(model_name: str, results: Iterable[CheckResult]) -> dict:
    """``{"model": name, "properties": [result.to_json(), ...]}``."""
    return {"model": model_name, "properties": [r.to_json() for r in results]}


def render_json(model_name: str, results: Iterable[CheckResult]) -> str:
    """Deterministic JSON text (no NaN: non-finite floats become null)."""
    return json.dumps(json_safe(results_document(model_name, results)), indent=2, allow_nan=False)
