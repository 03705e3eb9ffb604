"""Cached sparse views of a model's transitions shared by the exact algorithms.

All views are computed once per model (models are immutable) and kept in a
weak-keyed cache, so repeated checks on one model do not rebuild them.

* ``stacked(model, which)``: (A*S, S) CSR, row ``a*S + s`` is ``T_a[s, :]``
  (``which`` = "point" | "lower" | "upper"); one matvec gives all Q values.
* ``possible_edges(model)``: (A*S, S) CSR pattern (float32 ones) of the edges
  that may have positive probability in some model of the set (upper > 0 for
  interval models); graph precomputations on it hold for every model.
* ``reverse_union(model)``: (S, S) CSR whose row ``t`` lists the predecessors
  of ``t`` over all actions (possible edges).
"""

from __future__ import annotations

import weakref

import numpy as np
import scipy.sparse as sp

_CACHE: "weakref.WeakKeyDictionary[object, dict]" = weakref.WeakKeyDictionary()


def _slot(model) -> dict:
    try:
        return _CACHE.setdefault(model, {})
    except TypeError:  # not weak-referenceable: no caching
        return {}


def _csr(m) -> sp.csr_array:
    out = sp.csr_array(m)
    out.sort_indices()
    return out


def stacked(model, which: str = "point") -> sp.csr_array:
    """(A*S, S) CSR of the point / lower / upper transitions, actions stacked."""
    slot = _slot(model)
    key = ("stacked", which)
    if key not in slot:
        mats = {"point": model.transitions, "lower": model.transitions_lower,
                "upper": model.transitions_upper}[which]
        if mats is None:
            raise ValueError(f"model has no {which} transitions")
        S = model.num_states
        out = sp.csr_array(sp.vstack([sp.csr_array(m) for m in mats], format="csr"))
        out.sort_indices()  # keeps explicit zeros, so lower/upper share the point pattern
        assert out.shape == (model.num_actions * S, S)
        slot[key] = out
    return slot[key]


def possible_edges(model) -> sp.csr_array:
    """(A*S, S) float32 pattern of edges with positive probability in some model."""
    slot = _slot(model)
    if "possible" not in slot:
        src = stacked(model, "upper" if model.is_interval else "point")
        keep = src.data > 0
        rows = np.repeat(np.arange(src.shape[0]), np.diff(src.indptr))[keep]
        pat = sp.csr_array((np.ones(int(keep.sum()), np.float32), (rows, src.indices[keep])),
                           shape=src.shape)
        pat.sum_duplicates()
        slot["possible"] = pat
    return slot["possible"]


def reverse_union(model) -> sp.csr_array:
    """(S, S) CSR: row t holds the predecessors of t over all actions."""
    slot = _slot(model)
    if "reverse" not in slot:
        S = model.num_states
        pat = possible_edges(model).tocoo()
        src = (pat.row % S).astype(np.int64)
        rev = sp.csr_array((np.ones(src.size, np.float32), (pat.col.astype(np.int64), src)), shape=(S, S))
        rev.sum_duplicates()
        slot["reverse"] = rev
    return slot["reverse"]


def reverse_pairs(model) -> sp.csr_array:
    """(S, A*S) CSR: row t holds the state-action pairs ``a*S+s`` that may move to t."""
    slot = _slot(model)
    if "reverse_pairs" not in slot:
        slot["reverse_pairs"] = sp.csr_array(possible_edges(model).T.tocsr())
    return slot["reverse_pairs"]


def gather_rows(indptr: np.ndarray, indices: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Concatenated column indices of the CSR ``rows`` (vectorised slice gather)."""
    starts = indptr[rows]
    lens = indptr[rows + 1] - starts
    total = int(lens.sum())
    if total == 0:
        return np.empty(0, dtype=indices.dtype)
    offsets = np.repeat(starts - np.concatenate(([0], np.cumsum(lens)[:-1])), lens)
    return indices[offsets + np.arange(total)]
