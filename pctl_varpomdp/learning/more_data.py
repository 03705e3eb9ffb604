"""Add demonstrations to a learned model without a second sampler run.

New series are segmented with the model's own modes (Viterbi, :func:`.segment.segment_series`),
their mode changes counted with the learner's convention (:func:`.transitions.count_transitions`)
and added to the counts the model records (``metadata.transition_counts``); the point estimates and
intervals are then rebuilt from the sum (:func:`.projection.with_counts`) at the model's ``delta``;
the intervals are time-uniform confidence sequences (docs/learning.md), so they stay valid however
many times data are added. The first modes of the new series are added to the initial counts and
``b0`` re-estimated from them. The AR parameters, labels and initial history stay those of the
model. Like the original intervals, the new ones are conditional on the segmentation -- here the
Viterbi segmentation under the learned modes. (Only the default beta-binomial bound is time-uniform;
an update of a model with another bound warns that its guarantee lapses.)
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from typing import Sequence

import numpy as np

from pctl_varpomdp.errors import DataError

from pctl_varpomdp.model.counts import recorded_counts, recorded_initial_counts, with_counts
from pctl_varpomdp.model.intervals import count_transitions

from .segment import load_for_model, segment_series


@dataclass(frozen=True, eq=False)
class Recount:
    """``model`` rebuilt from old + new counts; ``new_counts`` (A, K, K) from the new series;
    ``new_initial`` (K,) their first modes; ``modes`` their Viterbi segmentations (-1 on
    conditioning rows)."""

    model: object
    new_counts: np.ndarray
    new_initial: np.ndarray
    modes: tuple[np.ndarray, ...]


def add_demonstrations(model, series: Sequence[np.ndarray], actions: Sequence[np.ndarray], *,
                       name: str | None = None, note: str | None = None,
                       sources: Sequence[str] | None = None) -> Recount:
    """``model`` with the transitions of ``series`` (list of (T_i, n) arrays in the model's channels)
    under ``actions`` (one (T_i,) int array per series indexing ``model.actions``) added to its
    counts, and their first modes to its initial counts (``initial_belief`` re-estimated from the
    sum when the model records them). One entry per call is appended to ``metadata.updates``
    (``sources``: the files, for the audit trail)."""
    bound = (model.metadata or {}).get("interval_bound")
    if bound not in (None, "beta-binomial"):
        warnings.warn(f"the model's intervals use the {bound!r} bound, which is not a time-uniform confidence "
                      "sequence: after a data-dependent update it is not guaranteed to hold (the default "
                      "beta-binomial bound is)", stacklevel=2)
    old = recorded_counts(model)
    if old is None:
        raise DataError(f"{model.name or 'this model'} records no metadata.transition_counts: "
                        "no counts to add the new demonstrations to")
    if len(series) != len(actions):
        raise DataError(f"{len(series)} series but {len(actions)} action sequences")
    seg = segment_series(model, series, actions)
    new = count_transitions(seg.modes, actions, model.num_states, model.num_actions)
    new_initial = np.bincount([int(z[np.flatnonzero(z >= 0)[0]]) for z in seg.modes], minlength=model.num_states)
    recorded_n = (model.metadata or {}).get("counted_transitions")
    pairs = sum(max(len(y) - 1, 0) for y in series)
    max_samples = None if recorded_n is None else int(recorded_n) + pairs
    rebuilt = with_counts(model, old + new, max_samples=max_samples)
    meta = dict(rebuilt.metadata)
    old_initial = recorded_initial_counts(model)
    b0 = model.initial_belief
    if old_initial is not None:
        total_initial = old_initial + new_initial
        meta["initial_counts"] = total_initial.tolist()
        b0 = total_initial / total_initial.sum()
    meta["updates"] = list(meta.get("updates", [])) + [{
        "at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        **({"files": list(map(str, sources))} if sources is not None else {}),
        "series": len(series), "rows": int(sum(len(y) for y in series)), "transitions": int(new.sum()),
        "initial_counts_added": new_initial.tolist() if old_initial is not None else None,
        "segmented_by": "Viterbi under the model's learned modes (no new sampler run)",
        **({"note": note} if note else {})}]
    return Recount(model=replace(rebuilt, metadata=meta, initial_belief=b0, name=name or rebuilt.name),
                   new_counts=new, new_initial=new_initial, modes=tuple(seg.modes))


def update_from_files(model, paths: Sequence[str], *, action_column=None, name: str | None = None,
                      note: str | None = None) -> Recount:
    """:func:`add_demonstrations` of the series in data files (CSV or one .npz, read as ``segment``
    reads them: the model's channels, actions from ``action_column`` mapped onto its actions) --
    what ``pctl-varpomdp update`` and the demo's more-data loop run."""
    demos = load_for_model(model, paths, action_column=action_column)
    if demos.actions is None and model.num_actions > 1:
        raise DataError(f"{model.name or 'the model'} has {model.num_actions} actions "
                        f"({', '.join(model.actions)}); name the column holding them (--action-column)")
    actions = demos.actions or tuple(np.zeros(len(y), dtype=np.intp) for y in demos.series)
    return add_demonstrations(model, demos.series, actions, name=name, note=note,
                              sources=[demos.describe(i) for i in range(len(demos.series))])


__all__ = ["Recount", "add_demonstrations", "update_from_files"]
