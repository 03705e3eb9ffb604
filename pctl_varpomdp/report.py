"""Rendering check results: a readable table and the JSON document (docs/results.md)."""

from __future__ import annotations

import json
from typing import Iterable, Sequence

from pctl_varpomdp.checking.result import CheckResult, joint_confidence, json_safe


def _num(x, digits: int = 6) -> str:
    return "-" if x is None else f"{x:.{digits}g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.3e}"


def _bracket(r: CheckResult) -> str:
    if r.lower is None or r.upper is None:
        return "-"
    return f"[{_num(r.lower)}, {_num(r.upper)}]"


def _verdict(r: CheckResult) -> str:
    if r.error is not None:
        return "ERROR"
    if r.interrupted:
        return f"interrupted ({r.verdict})" if r.verdict else "interrupted"
    return r.verdict or "value"


def _data_needed(r: CheckResult) -> str:
    """"10x": the projected count multiple that decides an unknown verdict; ">100x": none up to the
    last multiple tried; "-": not projected (decided, a query, or no recorded counts)."""
    if "data_needed" not in (r.details or {}):
        return "-"
    m = r.details["data_needed"]
    if m is None:
        steps = r.details.get("data_needed_projection") or []
        return f">{steps[-1]['multiple']}x" if steps else "?"
    return f"{m}x"


def model_summary(model) -> str:
    kind = "fully observable" if model.is_fully_observable else "partially observable"
    if model.is_interval:
        kind += ", interval"
    actions = "1 action" if model.num_actions == 1 else f"{model.num_actions} actions"
    return f"{model.num_states} states, {actions}, {kind}"


def model_lines(model, results: Sequence[CheckResult]) -> list[str]:
    """What every result of the file is conditional on, said once (not per row)."""
    lines = []
    model_delta = max((r.model_delta for r in results if r.error is None), default=0.0)
    if model_delta > 0:
        lines.append(f"learned model: its transition intervals hold together with probability >= "
                     f"{1 - model_delta:g} (model delta {model_delta:g}); every confidence below includes it")
    conditions = conditional_on(model, results)
    if conditions:
        lines.append("learned model: brackets are conditional on " + " and on ".join(conditions))
    covered = {r.details.get("initial", {}).get("kind") for r in results if r.error is None} == {"robust"}
    if covered and results:
        lines.append(f"initial belief: covered by a confidence set (delta {results[0].initial_delta:g}, "
                     "included in every confidence below)")
    lines.extend(f"model note: {n}" for n in model_notes(model))
    return lines


def model_notes(model) -> list[str]:
    """The notes the loader recorded (``info`` prints them too): e.g. a uniform initial belief over
    several initial states, rewards ignored, rounded rows renormalised."""
    notes = (getattr(model, "metadata", {}) or {}).get("notes")
    return [str(n) for n in notes] if isinstance(notes, list) else []


def _per_initial(r: CheckResult) -> str | None:
    rows = (r.details or {}).get("per_initial_state")
    if not rows:
        return None
    parts = [f"{row['state']}: [{_num(row['lower'])}, {_num(row['upper'])}]"
             + (f" {row['verdict']}" if row["verdict"] else "") for row in rows]
    return "per initial state " + ", ".join(parts)


def conditional_on(model, results: Sequence[CheckResult] = ()) -> list[str]:
    """What the results on a learned model (one with learning metadata) take as given, not bounded:
    the segmentation, and ``b0`` unless every result was checked robustly over a confidence set for it
    (``check --initial robust``) or with a stated one."""
    meta = getattr(model, "metadata", {}) or {}
    if "initial_belief" not in meta and "guarantee" not in meta:
        return []
    kinds = {r.details.get("initial", {}).get("kind", "estimate") for r in results if r.error is None}
    out = ["its segmentation (the modes as segmented)"]
    if kinds == {"stated"}:
        out.append("the initial belief stated with --initial (an assumption, not estimated)")
    elif kinds != {"robust"}:
        out.append(f"its initial belief b0, an estimate ({meta.get('initial_belief', 'from the training data')}), "
                   "not a bound (check --initial robust covers it)")
    return out


def _joint_line(results: Sequence[CheckResult]) -> str | None:
    """The joint confidence of the verdicts (a query's verdict is its bracket) and, apart, of the
    brackets: a bracket with a statistical side can fail where the verdict, decided by exact bounds
    alone, cannot (docs/results.md)."""
    joint = joint_confidence(results)
    checked = [r for r in results if r.error is None]
    if joint is None or len(checked) < 2:
        return None
    what = "verdicts" if all(r.verdict is not None for r in checked) else "verdicts (brackets of the =? queries)"
    line = f"all {len(checked)} {what} hold together with probability >= {joint:g}"
    bracketed = sum(r.lower is not None for r in checked)
    if bracketed:
        line += f"; all {bracketed} brackets with probability >= {joint_confidence(results, brackets=True):g}"
    return line


def render_table(results: Sequence[CheckResult], *, model=None, show_notes: bool = True,
                 name: str | None = None) -> str:
    """Plain-text table, one row per property, errors and notes below; ``name`` the model's name
    (default ``model.name``), as in the JSON document."""
    headers = ("name", "verdict", "estimate", "[lower, upper]", "confidence", "bracket conf", "data needed", "quantity", "eps_B",
               "error_bound", "seconds", "formula")
    rows = []
    for i, r in enumerate(results, 1):
        rows.append((r.name or f"#{i}", _verdict(r), _num(r.estimate), _bracket(r),
                     "-" if r.confidence is None else f"{r.confidence:g}",
                     "-" if r.bracket_confidence is None else f"{r.bracket_confidence:g}", _data_needed(r), r.quantity or "-",
                     _num(r.eps_B), _num(r.error_bound), "-" if r.seconds is None else f"{r.seconds:.2f}",
                     r.formula))
    widths = [max(len(h), *(len(row[j]) for row in rows)) if rows else len(h) for j, h in enumerate(headers)]
    lines = []
    if model is not None:
        lines.append(f"model: {name or model.name or '(unnamed)'} ({model_summary(model)})")
        lines.extend(model_lines(model, results))
    fmt = "  ".join(f"{{:<{w}}}" for w in widths[:-1]) + "  {}"
    lines.append(fmt.format(*headers))
    lines.append(fmt.format(*("-" * w for w in widths[:-1]), "-" * len(headers[-1])))
    lines.extend(fmt.format(*row) for row in rows)
    joint = _joint_line(results)
    if joint is not None:
        lines.append(joint)
    extra: list[str] = []
    notes: dict[str, list[str]] = {}
    for i, r in enumerate(results, 1):
        label = r.name or f"#{i}"
        if r.error is not None:
            extra.append(f"{label}: error: {r.error}")
        else:
            per_initial = _per_initial(r)
            if per_initial is not None:
                extra.append(f"{label}: {per_initial}")
        if r.error is None and show_notes:
            if r.pbvi_value is not None:
                extra.append(f"{label}: planner value pbvi_value={_num(r.pbvi_value)} (not a bound)")
            if r.error_bound is not None and r.details.get("error_bound_model"):
                notes.setdefault(f"error_bound is relative to the {r.details['error_bound_model']}",
                                 []).append(label)
            if r.details.get("error_bound_vacuous"):
                extra.append(f"{label}: error_bound >= 1 is vacuous (no guarantee)")
            if r.details.get("data_needed_note"):
                extra.append(f"{label}: data needed: {r.details['data_needed_note']}")
            for n in r.notes:
                notes.setdefault(n, []).append(label)
    # a note shared by several properties is printed once
    extra.extend(f"{', '.join(labels)}: {n}" for n, labels in notes.items())
    if extra:
        lines.append("")
        lines.extend(extra)
    return "\n".join(lines)


def results_document(model_name: str, results: Iterable[CheckResult], *, model=None) -> dict:
    """``{"model": name, "model_delta": .., "joint_confidence": .., "joint_bracket_confidence": ..,
    "properties": [result.to_json(), ...]}``.

    ``joint_confidence = max(0, 1 - model_delta - initial_delta - sum_i check_delta_i)`` over the checked
    properties (their verdicts), ``joint_bracket_confidence`` the same with ``bracket_delta_i`` (their brackets);
    with ``model`` a learned model also ``"conditional_on"`` (see :func:`conditional_on`).
    """
    results = list(results)
    checked = [r for r in results if r.error is None]
    doc = {"model": model_name, "model_delta": max((r.model_delta for r in checked), default=0.0),
           "joint_confidence": joint_confidence(results),
           "joint_bracket_confidence": joint_confidence(results, brackets=True)}
    if model is not None and conditional_on(model, results):
        doc["conditional_on"] = conditional_on(model, results)
    if model is not None:
        doc["model_notes"] = model_notes(model)
    doc["properties"] = [r.to_json() for r in results]
    return doc


def render_json(model_name: str, results: Iterable[CheckResult], *, expectations: Sequence | None = None,
                model=None, unchecked: Sequence[str] | None = None) -> str:
    """Deterministic JSON text (no NaN: non-finite floats become null).

    ``expectations`` (``check --expect``): one ``ExpectationOutcome`` or None per result; each
    property then carries ``"expectation": {"expected", "passed", "got"}`` (null without one) and
    the document ``"expectations_hold"``.  ``unchecked`` (an interrupted check): the properties not
    reached, as ``"unchecked"``, with ``"interrupted": true``.
    """
    doc = results_document(model_name, results, model=model)
    if unchecked is not None:   # interrupted: the properties after the interrupted one
        doc["interrupted"] = True
        doc["unchecked"] = list(unchecked)
    if expectations is not None:
        for entry, outcome in zip(doc["properties"], expectations):
            entry["expectation"] = None if outcome is None else outcome.to_json()
        doc["expectations_hold"] = all(o.passed for o in expectations if o is not None)
    return json.dumps(json_safe(doc), indent=2, allow_nan=False)
