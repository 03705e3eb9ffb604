"""An FSC's exact product with a discrete-observation model (docs/controllers.md#the-certificate).

The product of a finite-state controller (:class:`~.fsc.Fsc`) with the model is a Markov chain on
(controller node, undecided world state) plus three absorbing nodes (yes, no, lost: the controller's
action not enabled in the world's state), held as scipy CSR and built breadth-first from the initial
nodes.  Its reachability value (unbounded until) or its k-step forward recursion is the
controller's exact value; the checker's plan-side bound and a synthesised controller's certificate
are both computed here (:func:`fsc_values`).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.checking import structure
from pctl_varpomdp.checking.bracket import gamma, outward, rounding_error
from pctl_varpomdp.checking.discrete.fsc import Fsc
from pctl_varpomdp.checking.partition import Partition, reaching
from pctl_varpomdp.model.sparse import gather_rows

STEP_CAP = 100_000          # forward steps of a bounded FSC product at most (beyond: the rest undecided)
DECIDED_MASS = 1e-15        # ... it stops earlier once this little mass is still undecided


class KeyIndex:
    """Integer keys numbered in the order they were added; ``find`` maps known keys to their numbers."""

    def __init__(self, keys: np.ndarray):
        self.keys = np.asarray(keys, np.int64)     # sorted
        self.index = np.arange(self.keys.size)
        self.size = self.keys.size

    def find(self, keys: np.ndarray) -> np.ndarray:
        return self.index[np.searchsorted(self.keys, keys)]

    def add(self, keys: np.ndarray) -> np.ndarray:
        """Number the unseen ones of the sorted unique ``keys``; returns them."""
        at = np.minimum(np.searchsorted(self.keys, keys), max(self.keys.size - 1, 0))
        new = keys[self.keys[at] != keys] if self.keys.size else keys
        keys_all = np.concatenate([self.keys, new])
        index_all = np.concatenate([self.index, self.size + np.arange(new.size)])
        order = np.argsort(keys_all, kind="stable")
        self.keys, self.index, self.size = keys_all[order], index_all[order], self.size + new.size
        return new


def fsc_product(fsc: Fsc, model, part: Partition, max_nodes: int):
    """The product of the FSC with the model as a sparse chain: (M (n + 3, n + 3) CSR, initial (n + 3,),
    n), the last three nodes absorbing: yes, no, lost (the controller's action is not enabled in the
    world's state).  A product node is (controller node, undecided world state); built by breadth-first
    search from the initial ones, one layer per step (so only reachable pairs exist).  None beyond
    ``max_nodes`` nodes."""
    S = model.num_states
    P = structure.stacked(model, "point")
    O = model.observations.probs
    enabled = np.asarray(model.enabled, bool)

    move = fsc.move

    def observe(src: np.ndarray, s2: np.ndarray, w: np.ndarray, q: np.ndarray):
        """Entries (src, key of (next node, s2)) of landing in undecided s2 with weight w, per observation."""
        counts = np.diff(O.indptr)[s2]
        j = gather_rows(O.indptr, np.arange(O.nnz), s2)
        rep = np.repeat(np.arange(s2.size), counts)
        return src[rep], move(q[rep], O.indices[j].astype(np.int64)) * S + s2[rep], w[rep] * O.data[j]

    b0 = np.asarray(model.initial_belief, float)
    s0 = np.flatnonzero((b0 > 0) & part.maybe)
    # the initial observation z0 picks the initial node
    counts = np.diff(O.indptr)[s0]
    j = gather_rows(O.indptr, np.arange(O.nnz), s0)
    rep = np.repeat(np.arange(s0.size), counts)
    init_keys = fsc.initial[O.indices[j].astype(np.int64)] * S + s0[rep]
    init_w = b0[s0][rep] * O.data[j]
    known = KeyIndex(np.unique(init_keys))
    frontier = known.keys.copy()
    rows, cols, vals = [np.empty(0, np.int64)], [np.empty(0, np.int64)], [np.empty(0)]
    while frontier.size:
        src = known.find(frontier)
        q, s = frontier // S, frontier % S
        a, share = fsc.actions[q], np.ones(q.size)
        mixed = fsc.uniform[q]
        if mixed.any():      # a uniform node: one entry per action enabled in the world's state, alike
            reps = np.where(mixed, enabled[s].sum(axis=1), 1)
            choices = np.nonzero(enabled[s[mixed]])[1]          # row-major: in the order of the repeats
            src, q, s, a, mixed = (np.repeat(x, reps) for x in (src, q, s, a, mixed))
            share = np.repeat(1.0 / reps, reps)
            a[mixed] = choices
        ok = enabled[s, a]
        lost_src = src[~ok]
        rows.append(lost_src)
        cols.append(np.full(lost_src.size, -3, np.int64))
        vals.append(share[~ok])
        src, q, s, a, share = src[ok], q[ok], s[ok], a[ok], share[ok]
        indptr, take, tgt = structure.select_rows(model, a * S + s)
        w = P.data[take] * np.repeat(share, np.diff(indptr))
        rep = np.repeat(np.arange(src.size), np.diff(indptr))
        tgt = tgt.astype(np.int64)
        for mask, code in ((part.yes[tgt], -1), (part.no[tgt], -2)):
            rows.append(src[rep[mask]])
            cols.append(np.full(int(mask.sum()), code, np.int64))
            vals.append(w[mask])
        keep = part.maybe[tgt]
        r2, k2, w2 = observe(src[rep[keep]], tgt[keep], w[keep], q[rep[keep]])
        frontier = known.add(np.unique(k2))
        if known.size > max_nodes:
            return None
        rows.append(r2)
        cols.append(known.find(k2))
        vals.append(w2)
    n = known.size
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    c = np.where(c < 0, n + (-c - 1), c)
    M = sp.csr_array((v, (r, c)), shape=(n + 3, n + 3))
    start = np.zeros(n + 3)
    np.add.at(start, known.find(init_keys), init_w)
    start[n] += float(b0 @ part.yes)
    start[n + 1] += float(b0 @ part.no)
    return M, start, n


def reach(M: sp.csr_array, start: np.ndarray, target: np.ndarray, maybe: np.ndarray, upper: bool) -> float:
    """``start`` weighted probability of reaching ``target`` in the chain ``M``: a sound lower (``upper``:
    upper) bound from :func:`chain_reach`; exactly the mass already there when no undecided node reaches
    it; when the solve fails, 0 (upper: 1) on the undecided nodes."""
    there = float(start @ target)
    if reaching(M, target, maybe).size == 0:
        return there
    v = chain_reach(M, target, maybe, upper=upper)
    if v is not None:
        return float(start @ v)
    return there + (float(start @ maybe) if upper else 0.0)


def fsc_values(fsc: Fsc, model, part: Partition, steps: int | None, open_ended: bool, max_nodes: int,
               deadline: float = float("inf")) -> tuple[float, float, float, str] | None:
    """(lower, upper, value, how) of an FSC's until on its product with the model.

    ``steps`` None: reachability on the chain (a sub- and a super-fixpoint of its linear solve,
    :func:`chain_reach`).  Else the forward recursion for ``steps`` steps (at most ``STEP_CAP``, and
    until ``deadline``): the mass still undecided then counts as either outcome on the upper side,
    and the lower side is also at least the unbounded value less the probability of being
    undecided after ``steps`` steps (:func:`tail_bound`), so its cost does not grow with ``steps``.
    ``open_ended``: the controller is played only ``steps`` steps of a longer until (what is still
    undecided may go either way).  Lost mass (the controller's action not enabled in the world's
    state) counts as either outcome.  None when the product has more than ``max_nodes`` nodes
    (:func:`fsc_product`) or the deadline passes while it is built."""
    product = fsc_product(fsc, model, part, max_nodes)
    if product is None or time.monotonic() > deadline:
        return None
    M, start, n = product
    yes_node, lost_node = n, n + 2
    row = int(np.diff(M.indptr).max(initial=1)) + 2
    yes = np.zeros(n + 3, bool)
    yes[yes_node] = True
    maybe = np.ones(n + 3, bool)
    maybe[n:] = False
    if steps is None:
        both = yes.copy()
        both[lost_node] = True
        lo, hi = (reach(M, start, target, maybe, upper) for target, upper in ((yes, False), (both, True)))
        lo, hi = outward(lo, min(1.0, hi), gamma(row))
        return lo, hi, lo, "exact reachability on the product of the finite-state controller and the model"
    d = start.copy()
    MT = M.T.tocsr()
    done = 0
    while done < min(int(steps), STEP_CAP) and d[:n].sum() > DECIDED_MASS and time.monotonic() <= deadline:
        absorbed = d[n:].copy()
        d = MT @ d
        d[n:] += absorbed
        done += 1
    undecided = float(d[:n].sum())
    hit, lost = float(d[yes_node]), float(d[lost_node])
    truncated = done < int(steps) and undecided > DECIDED_MASS
    # mass still undecided when the recursion stops (before the steps: at most DECIDED_MASS or the cap)
    hi = hit + lost + (undecided if (open_ended or done < int(steps)) else 0.0)
    lo, hi = outward(hit, min(1.0, hi), rounding_error(done + 2, row))
    how = "exact forward recursion on the product of the finite-state controller and the model"
    if truncated:
        v = chain_reach(M, yes, maybe)
        held = 0.0 if v is None else float(start @ np.maximum(v - tail_bound(M, yes, maybe, int(steps)), 0.0))
        held = outward(held, held, gamma(n + 3))[0]
        if held > lo:
            lo = held
            how = ("exact reachability on the product of the finite-state controller and the model, less "
                   f"the probability of being undecided after {int(steps)} steps")
        else:
            how += f" for {done} steps (the mass {undecided:.3g} still undecided then counts as either outcome)"
    return lo, max(lo, hi), hit, how


def tail_bound(chain: sp.csr_array, yes: np.ndarray, maybe: np.ndarray, k: int) -> np.ndarray:
    """(n,) upper bounds of ``P_x(X_k in T)`` on the chain, ``T`` the undecided nodes that reach
    ``yes`` (a run that leaves ``T`` never comes back, so the k-step value is at least the
    unbounded one less this, :func:`fsc_values`): ``q_r^floor(k/r)`` with
    ``q_r = max_{x in T} P_x(X_r in T)`` (r = 1, 2, 4, ..., 4096; rounding of the r steps added) (rounding of the r steps added) and Markov's inequality on the time to
    leave T, with an upper bound of its expectation (:func:`expected_time_bound`)."""
    size = yes.size
    T = reaching(chain, yes, maybe)
    CT = chain[T][:, T]
    y, q_tail, r = np.ones(T.size), 1.0, 0
    for j in range(13):
        if 2 ** j > k:
            break
        while r < 2 ** j:
            y = CT @ y
            r += 1
        q = min(1.0, float(y.max(initial=0.0)) + rounding_error(r, int(np.diff(CT.indptr).max(initial=0)) + 2))
        q_tail = min(q_tail, q ** (k // r))
    tail = np.zeros(size)
    tail[T] = np.minimum(q_tail, expected_time_bound(CT) / (k + 1.0))
    return tail


def expected_time_bound(M: sp.csr_array) -> np.ndarray:
    """(n,) an upper bound on the expected number of steps to leave the transient states of the
    substochastic ``M`` (n, n) (inf where the solve does not certify): ``h`` with
    ``h >= 1 + M h`` lies above the least solution, whatever the rounding of the solve."""
    from scipy.sparse.linalg import splu  # start-up time: only the chain solves need it

    n = M.shape[0]
    if n == 0:
        return np.zeros(0)
    h = splu(sp.csc_array(sp.eye_array(n) - M)).solve(np.ones(n))
    if np.all(np.isfinite(h)):
        for margin in (1e-12, 1e-9, 1e-6):
            up = h * (1.0 + margin) + margin
            if np.all(up >= 1.0 + M @ up):
                return up
    return np.full(n, np.inf)


def chain_reach(P: sp.csr_array, yes: np.ndarray, maybe: np.ndarray, upper: bool = False) -> np.ndarray | None:
    """(S,) a sound lower (``upper``: upper) bound on the probability of reaching ``yes`` through
    ``maybe`` in the Markov chain ``P`` (S, S) (exact, 0 on maybe, when no undecided state
    reaches yes), or None when the solve fails.

    On the states that reach yes (all transient; the others have value 0 exactly) the value ``x``
    solves ``(I - P) x = P 1_yes`` and the expected time to leave them ``h`` solves
    ``(I - P) h = 1``.  ``v = x - m h`` satisfies ``v <= P v + P 1_yes`` with slack ``m`` wherever
    the solve's residual is below ``m``; a sub-fixpoint on transient states lies below the value
    (a super-fixpoint ``x + m h`` above it), whatever the rounding of the solve."""
    from scipy.sparse.linalg import splu  # start-up time: only the chain solves need it

    M = sp.csr_array(P)
    t = reaching(M, yes, maybe)
    if t.size == 0:
        return yes.astype(float)
    Mt = M[t]
    lu = splu(sp.csc_array(sp.eye_array(t.size) - Mt[:, t]))
    rhs = Mt @ yes.astype(float)
    x, h = lu.solve(rhs), lu.solve(np.ones(t.size))
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(h))):
        return None
    for margin in (1e-12, 1e-10, 1e-8):
        v = np.where(yes, 1.0, 0.0)
        v[t] = np.clip(x + margin * h if upper else x - margin * h, 0.0, 1.0)
        if np.all(v[t] >= Mt @ v) if upper else np.all(v[t] <= Mt @ v):
            return v
    return None


__all__ = ["fsc_product", "fsc_values", "reach", "chain_reach", "expected_time_bound", "tail_bound", "KeyIndex"]
