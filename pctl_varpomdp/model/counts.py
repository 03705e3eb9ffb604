"""A learned model's transition intervals recomputed from its recorded counts, as they are or scaled.

A model learned by :func:`pctl_varpomdp.learning.build.build_model` records the counts behind its
intervals (``metadata.transition_counts``, one K x K list per action), the interval formula
(``metadata.interval_bound``), the N of any union over visit counts (``metadata.counted_transitions``)
and ``delta``. :func:`with_counts` rebuilds the point and interval matrices from other counts;
:func:`scaled_model` uses ``m`` times the recorded counts, i.e. the intervals that ``m`` times as much
data *at exactly the same empirical frequencies* would give. That is a projection of what more data
would do if the frequencies stayed put, not a prediction or a guarantee: new data move the
frequencies, and the point estimate itself may be wrong by more than the projected widths.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pctl_varpomdp.errors import DataError

from .intervals import DEFAULT_BOUND, BOUNDS, estimate_transitions
from .sparse import dense_csr


def recorded_counts(model) -> np.ndarray | None:
    """(A, K, K) int counts from ``metadata.transition_counts``, or None when the model has none.

    Raises DataError when the record does not fit the model (an action missing, a wrong shape, a
    negative or fractional count)."""
    table = (model.metadata or {}).get("transition_counts")
    if table is None:
        return None
    where = "metadata.transition_counts"
    if not isinstance(table, dict):
        raise DataError(f"{where}: expected an object mapping each action to a K x K count list, "
                        f"got {type(table).__name__}")
    missing = [a for a in model.actions if a not in table]
    if missing:
        raise DataError(f"{where}: no counts for action {missing[0]!r} (the model's actions are "
                        f"{', '.join(model.actions)})")
    k = model.num_states
    out = np.zeros((model.num_actions, k, k), dtype=np.int64)
    for i, a in enumerate(model.actions):
        try:
            arr = np.asarray(table[a], dtype=float)
        except (TypeError, ValueError):
            raise DataError(f"{where}.{a}: not a K x K list of numbers") from None
        if arr.shape != (k, k):
            raise DataError(f"{where}.{a}: shape {arr.shape}, expected ({k}, {k}) for {k} states")
        if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr != np.round(arr)):
            raise DataError(f"{where}.{a}: counts must be non-negative integers")
        out[i] = arr.astype(np.int64)
    return out


def recorded_initial_counts(model) -> np.ndarray | None:
    """(K,) first-mode counts behind the model's initial belief: ``metadata.initial_counts`` (as
    :func:`.build.build_model` writes), else ``initial_belief`` x the number of series in
    ``metadata.learned_from`` when that gives whole numbers (models learned before the counts were
    recorded), else None."""
    meta = model.metadata or {}
    k = model.num_states
    if "initial_counts" in meta:
        arr = np.asarray(meta["initial_counts"], dtype=float)
        if arr.shape != (k,) or not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr != np.round(arr)):
            raise DataError(f"metadata.initial_counts must be {k} non-negative integers (one per state), "
                            f"got {meta['initial_counts']!r}")
        return arr.astype(np.int64)
    sources = meta.get("learned_from")
    if isinstance(sources, list) and sources:
        scaled = np.asarray(model.initial_belief, dtype=float) * len(sources)
        whole = np.round(scaled)
        if np.all(np.abs(scaled - whole) < 1e-9) and whole.sum() == len(sources):
            return whole.astype(np.int64)
    return None


def with_counts(model, counts: np.ndarray, *, max_samples: int | None = None, bound: str | None = None):
    """``model`` with point, lower and upper transitions re-estimated from (A, K, K) ``counts`` at the
    model's ``delta`` (interval formula: ``bound``, default the one recorded in the model)."""
    bound = bound or (model.metadata or {}).get("interval_bound") or DEFAULT_BOUND
    if bound not in BOUNDS:
        raise DataError(f"metadata.interval_bound {bound!r} is not one of {', '.join(BOUNDS)}")
    if model.delta is None:
        raise DataError(f"{model.name or 'this model'} has no delta: not a learned interval model")
    est = estimate_transitions(counts, model.delta, bound=bound, max_samples=max_samples)
    meta = dict(model.metadata or {})
    meta.update({"transition_counts": {a: est.counts[i].tolist() for i, a in enumerate(model.actions)},
                 "interval_bound": est.bound, "counted_transitions": est.num_samples,
                 "unobserved_rows": [{"action": model.actions[a], "state": model.states[s]}
                                     for a, s in est.unobserved]})
    return replace(model, transitions=tuple(dense_csr(p) for p in est.point),
                   transitions_lower=tuple(dense_csr(p) for p in est.lower),
                   transitions_upper=tuple(dense_csr(p) for p in est.upper), metadata=meta)


def scaled_model(model, multiple: int):
    """The model rebuilt from ``multiple`` x its recorded counts (same frequencies, same delta); the
    N of a union over visit counts scales alike. Raises DataError without recorded counts."""
    if isinstance(multiple, bool) or int(multiple) != multiple or multiple < 1:
        raise DataError(f"multiple must be a positive integer, got {multiple!r}")
    counts = recorded_counts(model)
    if counts is None:
        raise DataError(f"{model.name or 'this model'} records no metadata.transition_counts")
    recorded_n = (model.metadata or {}).get("counted_transitions")
    max_samples = None if recorded_n is None else int(recorded_n) * int(multiple)
    return with_counts(model, counts * int(multiple), max_samples=max_samples)


__all__ = ["recorded_counts", "recorded_initial_counts", "with_counts", "scaled_model"]
