"""Add demonstrations to a learned model without a second sampler run.

New series are segmented with the model's own modes (Viterbi, :func:`.segment.segment_series`),
their mode changes counted with the learner's convention (:func:`.transitions.count_transitions`)
and added to the counts the model records (``metadata.transition_counts``); the point estimates and
intervals are then rebuilt from the sum (:func:`.projection.with_counts`). The AR parameters, labels,
initial belief and history stay those of the model. Like the original intervals, the new ones are
conditional on the segmentation -- here the Viterbi segmentation under the learned modes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from pctl_varpomdp.errors import DataError

from pctl_varpomdp.model.counts import recorded_counts, with_counts
from pctl_varpomdp.model.intervals import count_transitions

from .segment import segment_series


@dataclass(frozen=True, eq=False)
class Recount:
    """``model`` rebuilt from old + new counts; ``new_counts`` (A, K, K) from the new series;
    ``modes`` their Viterbi segmentations (-1 on conditioning rows)."""

    model: object
    new_counts: np.ndarray
    modes: tuple[np.ndarray, ...]


def add_demonstrations(model, series: Sequence[np.ndarray], actions: Sequence[np.ndarray], *,
                       name: str | None = None, note: str | None = None) -> Recount:
    """``model`` with the transitions of ``series`` (list of (T_i, n) arrays in the model's channels)
    under ``actions`` (one (T_i,) int array per series indexing ``model.actions``) added to its counts."""
    old = recorded_counts(model)
    if old is None:
        raise DataError(f"{model.name or 'this model'} records no metadata.transition_counts: "
                        "no counts to add the new demonstrations to")
    if len(series) != len(actions):
        raise DataError(f"{len(series)} series but {len(actions)} action sequences")
    seg = segment_series(model, series, actions)
    new = count_transitions(seg.modes, actions, model.num_states, model.num_actions)
    recorded_n = (model.metadata or {}).get("counted_transitions")
    pairs = sum(max(len(y) - 1, 0) for y in series)
    max_samples = None if recorded_n is None else int(recorded_n) + pairs
    rebuilt = with_counts(model, old + new, max_samples=max_samples)
    meta = dict(rebuilt.metadata)
    meta["added_demonstrations"] = {
        "series": len(series), "rows": int(sum(len(y) for y in series)), "transitions": int(new.sum()),
        "segmented_by": "Viterbi under the model's learned modes (no new sampler run)",
        **({"note": note} if note else {})}

    return Recount(model=replace(rebuilt, metadata=meta, name=name or rebuilt.name), new_counts=new,
                   modes=tuple(seg.modes))


__all__ = ["Recount", "add_demonstrations"]
