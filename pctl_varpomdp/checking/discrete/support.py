"""Qualitative analysis on belief supports (observation-based, exact, no numbers involved).

The support of the belief is a function of the observation history, and the true state always
lies in it.  On the supports reachable from the roots (explored up to ``cap`` supports):

* :func:`safe_supports` -- supports from which some observation-based strategy keeps the state
  out of ``yes`` forever (greatest fixed point: disjoint from yes and some available action
  keeps every successor support safe).  Exact for safety.  ``Pmin`` of reaching yes is 0 there.
* :func:`almost_sure_supports` -- supports from which a strategy reaches ``yes`` with
  probability 1: the classic iteration on the product of state and support (Chatterjee et al.),
  with the strategy that plays every action keeping the support inside the current set
  uniformly at random; a support stays if every (state, support) pair in it can still reach a
  target support.  Sound: inside the final set the product chain is finite and reaches the
  target with positive probability within a bounded number of steps from everywhere.

These sets are *per support*, not per state, so they never enter the state partition; they
value beliefs (a belief whose support is safe / almost-surely winning has value 0 / 1 for the
unbounded objective), which is how :mod:`.until` uses them.  They need the observations of
``yes`` states to be distinct from all others, which :func:`.belief.make_problem` ensures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order

from pctl_varpomdp.checking.discrete.belief import Problem, available, roots

DEFAULT_CAP = 20_000


@dataclass(frozen=True, eq=False)
class SupportGraph:
    """``supports`` (N, S) bool, ``succ`` (N, A, Z) int (-1: observation impossible or action
    unavailable), ``avail`` (N, A), ``index`` support bytes -> row, ``complete``: not capped."""

    supports: np.ndarray
    succ: np.ndarray
    avail: np.ndarray
    index: dict
    complete: bool

    def lookup(self, B: np.ndarray) -> np.ndarray:
        """(n,) row of each belief's support, -1 when it was not explored."""
        keys = np.packbits(B > 0, axis=1)
        return np.array([self.index.get(k.tobytes(), -1) for k in keys], dtype=np.int64)


def explore(problem: Problem, cap: int = DEFAULT_CAP) -> SupportGraph:
    """Supports reachable from the roots under available actions (breadth first)."""
    Tpos = (problem.T > 0).astype(np.float64)
    Opos = (problem.O > 0)
    A, S = Tpos.shape[0], Tpos.shape[1]
    Z = Opos.shape[1]
    _, R = roots(problem)
    frontier = R > 0
    index: dict = {}
    rows: list[np.ndarray] = []

    def add(sups: np.ndarray) -> np.ndarray:
        ids = np.empty(sups.shape[0], dtype=np.int64)
        for i, (key, row) in enumerate(zip(np.packbits(sups, axis=1), sups)):
            k = key.tobytes()
            j = index.get(k)
            if j is None:
                j = index[k] = len(rows)
                rows.append(row)
            ids[i] = j
        return ids

    add(frontier)
    done = 0
    succ_parts = []
    complete = True
    while done < len(rows):
        F = np.array(rows[done:])
        n = F.shape[0]
        reach = (F.astype(np.float64) @ Tpos.transpose(1, 0, 2).reshape(S, A * S)).reshape(n, A, S) > 0
        nxt = reach[:, :, None, :] & Opos.T[None, None, :, :]        # (n, A, Z, S)
        ok = nxt.any(-1) & available(F, problem.enabled)[:, :, None]
        ids = np.full((n, A, Z), -1, dtype=np.int64)
        ids[ok] = add(nxt[ok])
        succ_parts.append(ids)
        done += n
        if len(rows) > cap:
            complete = False
            break
    N = len(rows)
    succ = np.concatenate(succ_parts) if succ_parts else np.empty((0, A, Z), np.int64)
    if succ.shape[0] < N:   # capped: unexplored supports have unknown successors
        succ = np.concatenate([succ, np.full((N - succ.shape[0], A, Z), -2, np.int64)])
    sup = np.array(rows)
    return SupportGraph(sup, succ, available(sup, problem.enabled), index, complete)


def _closed(g: SupportGraph, inside: np.ndarray) -> np.ndarray:
    """(N, A): available actions all of whose successor supports are in ``inside``."""
    s = g.succ
    known = (s != -2).all(-1)
    good = np.where(s >= 0, inside[np.maximum(s, 0)], True).all(-1)
    return g.avail & good & known


def safe_supports(g: SupportGraph, yes: np.ndarray) -> np.ndarray:
    """(N,) supports from which yes can be avoided surely forever."""
    safe = ~(g.supports & yes[None, :]).any(1)
    while True:
        new = safe & _closed(g, safe).any(1)
        if (new == safe).all():
            return safe
        safe = new


PRODUCT_LIMIT = 50_000_000  # (support, state, state, observation) entries the product edges may scan


def almost_sure_supports(problem: Problem, g: SupportGraph, yes: np.ndarray) -> np.ndarray | None:
    """(N,) supports from which yes is reached with probability 1 (see the module doc), or None when
    the product of supports and states is too large to build (``PRODUCT_LIMIT``)."""
    N, S = g.supports.shape
    A = problem.num_actions
    if N * S * S * problem.num_observations > PRODUCT_LIMIT:
        return None
    target = (g.supports & ~yes[None, :]).sum(1) == 0
    # product edges (s, i) -> (s', succ[i, a, z]) for every available (i, a); node id = i * S + s
    Tpos, Opos = problem.T > 0, problem.O > 0
    src, dst, pair = [], [], []
    for a in range(A):
        live = g.avail[:, a] & (g.succ[:, a, 0] != -2)
        i, s, t, z = np.nonzero(g.supports[:, :, None, None] & live[:, None, None, None]
                                & Tpos[a][None, :, :, None] & Opos[None, None, :, :])
        j = g.succ[i, a, z]
        src.append(i * S + s)
        dst.append(j * S + t)
        pair.append(i * A + a)
    src, dst, pair = (np.concatenate(x) for x in (src, dst, pair))
    win = g.supports.any(1) & ((g.succ != -2).all((1, 2)) | target)
    while True:
        allowed = _closed(g, win) | target[:, None]
        act = allowed.reshape(-1)[pair]
        # reverse graph plus a super source (node N*S) linked to every target node
        tnodes = (np.flatnonzero(target)[:, None] * S + np.arange(S)[None, :]).reshape(-1)
        rs = np.concatenate([dst[act], np.full(tnodes.size, N * S)])
        rd = np.concatenate([src[act], tnodes])
        graph = csr_matrix((np.ones(rs.size), (rs, rd)), shape=(N * S + 1, N * S + 1))
        reached = np.zeros(N * S + 1, bool)
        reached[breadth_first_order(graph, N * S, directed=True, return_predecessors=False)] = True
        good = reached[:-1].reshape(N, S) | ~g.supports
        new = win & allowed.any(1) & good.all(1)
        if (new == win).all():
            return win
        win = new
