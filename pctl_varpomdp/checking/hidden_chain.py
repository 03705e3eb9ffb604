"""Exact answers on action-free partially observable models (hidden Markov chains).

A model with one action -- or whose actions all have the same rows (point and interval) and are
enabled everywhere -- leaves nothing to choose: no policy exists that could use an observation, so
the probability of every path formula over the state labels is the same as in the fully
observable chain, and the value at ``b0`` is ``b0 · v`` with ``v`` the chain's per-state value.
For interval models ``v`` is the robust value of the interval chain with the per-state, per-step
adversary of the fully observable engine (:mod:`.observable`); it is exact for the set of models
inside the intervals, because the adversary's choice at a state does not depend on what the
observer saw. No PBVI, no statistical side: the bracket is the exact value (the interval) rounded
outward, and its confidence is ``1 - model_delta``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np


def _same_rows(mats) -> bool:
    first = mats[0]
    return all(m.shape == first.shape and np.array_equal(m.indptr, first.indptr)
               and np.array_equal(m.indices, first.indices) and np.array_equal(m.data, first.data)
               for m in mats[1:])


def is_action_free(model) -> bool:
    """True when no policy can matter: one action, or every action enabled everywhere with the
    same point (and lower / upper) rows as the first."""
    if model.num_actions == 1:
        return True
    if not model.all_enabled:
        return False
    kinds = [model.transitions] + ([model.transitions_lower, model.transitions_upper] if model.is_interval else [])
    return all(_same_rows(mats) for mats in kinds)


def as_chain(model):
    """The fully observable chain of an action-free model: its first action, no observations."""
    def first(mats):
        return None if mats is None else (mats[0],)

    return replace(model, actions=model.actions[:1], transitions=first(model.transitions),
                   transitions_lower=first(model.transitions_lower), transitions_upper=first(model.transitions_upper),
                   enabled=None, observations=None, initial_history=None)


NOTE = ("action-free model (a hidden Markov chain): no policy can use the observations, so the value at b0 is "
        "b0 · v with v the chain's exact per-state value (robust over the intervals, nature choosing per state "
        "and step); no PBVI, no statistical bound")

__all__ = ["is_action_free", "as_chain", "NOTE"]
