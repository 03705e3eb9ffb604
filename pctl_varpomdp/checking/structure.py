"""Cached sparse views of a model's transitions shared by the exact algorithms.

All views are computed once per model (models are immutable) and kept in a
weak-keyed cache, so repeated checks on one model do not rebuild them.

* ``stacked(model, which)``: (A*S, S) CSR, row ``a*S + s`` is ``T_a[s, :]``
  (``which`` = "point" | "lower" | "upper"); one matvec gives all Q values.
* ``possible_edges(model)``: (A*S, S) CSR pattern (float32 ones) of the edges
  that may have positive probability in some model of the set (upper > 0 for
  interval models); graph precomputations on it hold for every model.
* ``reverse_pairs(model)``: (S, A*S) CSR whose row ``t`` lists the
  state-action pairs that may move to ``t`` (possible edges).
* ``fallback_rows(model)``: (A*S,) stacked row played for each pair when
  "action a" means "a where enabled, else the state's first enabled action".
* ``row_stats(model)``: the longest point row, how far a row sum may exceed 1, and the
  stored entries -- what every rounding bound and the step budget need, in one call.
* ``rows(model, selection, nature)``: chosen rows of the stacked matrices as CSR pieces with the row
  statistics: everything an exact algorithm needs from the model, fetched in one call, so the
  algorithm itself runs on the pieces (docs/architecture.md, "The check path").
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.checking.bracket import gamma, rounding_error
from pctl_varpomdp.errors import CheckError
from pctl_varpomdp.model.sparse import gather_rows

NATURES = ("point", "min", "max")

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
        parts = [_csr(m) for m in mats]
        # concatenate the CSR arrays directly (keeps explicit zeros, so lower/upper share the point pattern)
        nnz = np.cumsum([0] + [p.nnz for p in parts])
        idx = index_dtype(int(nnz[-1]), S)
        indptr = np.concatenate([np.zeros(1, idx)] + [(p.indptr[1:] + off).astype(idx) for p, off in zip(parts, nnz[:-1])])
        indices = np.concatenate([p.indices for p in parts]).astype(idx, copy=False)
        out = sp.csr_array((np.concatenate([p.data for p in parts]), indices, indptr), shape=(len(parts) * S, S))
        slot[key] = out
    return slot[key]


def possible_edges(model) -> sp.csr_array:
    """(A*S, S) float32 pattern of edges with positive probability in some model."""
    slot = _slot(model)
    if "possible" not in slot:
        src = stacked(model, "upper" if model.is_interval else "point")
        keep = src.data > 0
        if keep.all():
            indptr, indices = src.indptr, src.indices
        else:
            rows = np.repeat(np.arange(src.shape[0]), np.diff(src.indptr))
            counts = np.bincount(rows[keep], minlength=src.shape[0])
            indptr = np.concatenate(([0], np.cumsum(counts)))
            indices = src.indices[keep]
        slot["possible"] = sp.csr_array((np.ones(indices.size, np.float32), indices, indptr), shape=src.shape)
    return slot["possible"]


def reverse_pairs(model) -> sp.csr_array:
    """(S, A*S) CSR: row t holds the state-action pairs ``a*S+s`` that may move to t."""
    slot = _slot(model)
    if "reverse_pairs" not in slot:
        slot["reverse_pairs"] = sp.csr_array(possible_edges(model).T.tocsr())
    return slot["reverse_pairs"]


def index_dtype(nnz: int, size: int):
    """int32 CSR indices whenever they fit: a matvec then moves 12 bytes per entry, not 16."""
    return np.int32 if max(nnz, size) < np.iinfo(np.int32).max else np.int64


def select_rows(model, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of the stacked (A*S, S) matrices: ``(indptr, take, cols)`` of the sub-matrix.

    ``take`` indexes the stacked ``.data`` arrays (point, lower and upper share
    one pattern), so ``stacked(model, which).data[take]`` is the sub-matrix data.
    """
    full = stacked(model, "point")
    indptr = np.concatenate(([0], np.cumsum(np.diff(full.indptr)[rows])))
    take = gather_rows(full.indptr, np.arange(full.nnz), rows)
    idx = index_dtype(int(indptr[-1]), full.shape[1])
    return indptr.astype(idx), take, full.indices[take].astype(idx, copy=False)


def fallback_rows(model) -> np.ndarray:
    """(A*S,) row of the stacked matrices that pair ``a*S + s`` plays under the fallback rule.

    The rule "play a if it is enabled in the current state, else the state's first
    enabled action" is observation-based whenever states sharing an observation
    share their actions (validated), so open-loop sequences under it are policies.
    """
    slot = _slot(model)
    if "fallback" not in slot:
        S, A = model.num_states, model.num_actions
        rows = np.arange(A * S, dtype=np.int64)
        if not model.all_enabled:
            first = np.argmax(model.enabled, axis=1)  # (S,) first enabled action
            disabled = ~model.enabled.T.ravel()       # (A*S,) action-major like the stacked rows
            rows[disabled] = first[rows[disabled] % S] * S + rows[disabled] % S
        rows.setflags(write=False)
        slot["fallback"] = rows
    return slot["fallback"]


@dataclass(frozen=True)
class RowStats:
    """Of the point model's stacked rows: ``longest`` stored entries in one row, ``excess`` how far a
    row sum may exceed 1 (the float sums' excess plus their own rounding), ``nnz`` stored entries;
    ``interval``: the model has interval transitions (robust steps)."""

    longest: int
    excess: float
    nnz: int
    interval: bool

    def rounding(self, steps: int) -> float:
        """A-priori rounding bound of ``steps`` value-iteration steps on these rows (per state)."""
        excess = 1e-9 if self.interval else self.excess  # robust rows: chosen inside the box
        return rounding_error(steps, self.longest, robust=self.interval, excess=excess)


def row_stats(model) -> RowStats:
    slot = _slot(model)
    if "row_stats" not in slot:
        point = stacked(model, "point")
        lengths = np.diff(point.indptr)
        longest = int(lengths.max(initial=1))
        sums = np.add.reduceat(point.data, point.indptr[:-1][lengths > 0]) if point.nnz else [0.0]
        slot["row_stats"] = RowStats(longest, max(float(np.max(sums)) - 1.0, 0.0) + gamma(longest), int(point.nnz),
                                     bool(model.is_interval))
    return slot["row_stats"]


def check_nature(nature: str, interval: bool, name: str | None = None) -> None:
    """``nature`` is one of :data:`NATURES` and, unless "point", the model (``name``) has intervals."""
    if nature not in NATURES:
        raise CheckError(f"nature must be one of {NATURES}, got {nature!r}")
    if nature != "point" and not interval:
        raise CheckError(f"nature={nature!r} needs an interval model; {name or 'this model'} has point transitions only")


@dataclass(frozen=True, eq=False)
class Rows:
    """Chosen rows of the stacked (A*S, S) matrices: CSR ``indptr`` (n+1,) and ``cols`` (nnz,), the
    ``point`` data and, for a nature other than "point", the interval ``lower`` / ``upper`` data on the
    same pattern (else None); ``stats`` the model's :class:`RowStats`."""

    indptr: np.ndarray
    cols: np.ndarray
    point: np.ndarray
    lower: np.ndarray | None
    upper: np.ndarray | None
    stats: RowStats

    def csr(self, lo: int, hi: int, columns: int) -> sp.csr_array:
        """The point data of rows ``lo:hi`` of the selection as a (hi - lo, columns) CSR array."""
        a, b = self.indptr[lo], self.indptr[hi]
        return sp.csr_array((self.point[a:b], self.cols[a:b], self.indptr[lo:hi + 1] - a), shape=(hi - lo, columns))

    def piece(self, lo: int, hi: int) -> tuple:
        """``(indptr, cols, point, lower, upper)`` of rows ``lo:hi`` of the selection."""
        a, b = self.indptr[lo], self.indptr[hi]
        lower = None if self.lower is None else self.lower[a:b]
        upper = None if self.upper is None else self.upper[a:b]
        return self.indptr[lo:hi + 1] - a, self.cols[a:b], self.point[a:b], lower, upper


def rows(model, selection: np.ndarray, nature: str = "point") -> Rows:
    """Rows ``selection`` of the stacked matrices, with the interval data a robust ``nature`` needs and the
    row statistics: what the exact algorithms read from the model, in one call."""
    check_nature(nature, model.is_interval, model.name)
    indptr, take, cols = select_rows(model, selection)
    point = stacked(model, "point").data[take]
    if nature == "point":
        return Rows(indptr, cols, point, None, None, row_stats(model))
    return Rows(indptr, cols, point, stacked(model, "lower").data[take], stacked(model, "upper").data[take],
                row_stats(model))
