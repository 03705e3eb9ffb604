"""An FSC's exact product with a model, and runtime episodes drawn from sparse rows (docs/controllers.md#the-certificate).

The product of a finite-state controller (:class:`~.runtime.FscPolicy`) with a discrete-observation
model is a Markov chain on (controller node, undecided world state) plus three absorbing nodes (yes,
no, lost: the controller's action not enabled in the world's state), held as scipy CSR and built
breadth-first from the initial nodes; its reachability value (unbounded until) or its k-step forward
recursion is the controller's exact value.  The episode code draws successors and observations from
the model's CSR rows (no dense (A, S, S) array).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.checking import structure
from pctl_varpomdp.checking.bracket import gamma, outward, rounding_error
from pctl_varpomdp.checking.discrete.search import chain_reach, reaching
from pctl_varpomdp.checking.evaluation import DEFAULT_CHUNK
from pctl_varpomdp.checking.partition import Partition
from pctl_varpomdp.controller.format import ControllerSpec
from pctl_varpomdp.controller.runtime import FscPolicy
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


def fsc_product(spec: ControllerSpec, model, part: Partition, max_nodes: int):
    """The product of the FSC with the model as a sparse chain: (M (n + 3, n + 3) CSR, initial (n + 3,),
    n), the last three nodes absorbing: yes, no, lost (the controller's action is not enabled in the
    world's state).  A product node is (controller node, undecided world state); built by breadth-first
    search from the initial ones, one layer per step (so only reachable pairs exist).  None beyond
    ``max_nodes`` nodes."""
    S = model.num_states
    P = structure.stacked(model, "point")
    O = model.observations.probs
    enabled = np.asarray(model.enabled, bool)

    move = FscPolicy(spec).move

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
    init_keys = spec.fsc_initial[O.indices[j].astype(np.int64)] * S + s0[rep]
    init_w = b0[s0][rep] * O.data[j]
    known = KeyIndex(np.unique(init_keys))
    frontier = known.keys.copy()
    rows, cols, vals = [np.empty(0, np.int64)], [np.empty(0, np.int64)], [np.empty(0)]
    while frontier.size:
        src = known.find(frontier)
        q, s = frontier // S, frontier % S
        a, share = spec.fsc_actions[q], np.ones(q.size)
        mixed = spec.fsc_uniform[q]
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


def fsc_values(spec: ControllerSpec, model, part: Partition, steps: int | None, open_ended: bool,
               max_nodes: int) -> tuple[float, float, float, str] | None:
    """Exact (lower, upper, value, how) of an FSC's until on its product with the model: ``steps`` None,
    reachability on the chain (a sub- and a super-fixpoint of its linear solve,
    :func:`~pctl_varpomdp.checking.discrete.search.chain_reach`); else the forward recursion for
    ``steps`` steps (at most ``STEP_CAP``: the mass still undecided then counts as either).  Lost
    mass (the controller's action not enabled in the world's state) counts as either outcome.  None when
    the product has more than ``max_nodes`` nodes (:func:`fsc_product`)."""
    product = fsc_product(spec, model, part, max_nodes)
    if product is None:
        return None
    M, start, n = product
    yes_node, lost_node = n, n + 2
    if steps is None:
        yes = np.zeros(n + 3, bool)
        yes[yes_node] = True
        maybe = np.ones(n + 3, bool)
        maybe[n:] = False
        both = yes.copy()
        both[lost_node] = True
        lo, hi = (reach(M, start, target, maybe, upper) for target, upper in ((yes, False), (both, True)))
        lo, hi = outward(lo, min(1.0, hi), gamma(int(np.diff(M.indptr).max(initial=1)) + 2))
        return lo, hi, lo, "exact reachability on the product of the finite-state controller and the model"
    d = start.copy()
    MT = M.T.tocsr()
    done = 0
    while done < min(int(steps), STEP_CAP) and d[:n].sum() > DECIDED_MASS:
        absorbed = d[n:].copy()
        d = MT @ d
        d[n:] += absorbed
        done += 1
    undecided = float(d[:n].sum())
    yes, lost = float(d[yes_node]), float(d[lost_node])
    truncated = done < int(steps) and undecided > DECIDED_MASS
    # mass still undecided when the recursion stops (before the steps: at most DECIDED_MASS or the cap)
    hi = yes + lost + (undecided if (open_ended or done < int(steps)) else 0.0)
    err = rounding_error(done + 2, int(np.diff(M.indptr).max(initial=1)) + 2)
    lo, hi = outward(yes, min(1.0, hi), err)
    how = "exact forward recursion on the product of the finite-state controller and the model"
    if truncated:
        how += f" for {done} steps (the mass {undecided:.3g} still undecided then counts as either outcome)"
    return lo, hi, yes, how


def absorbing_stacked(model, absorbing: np.ndarray) -> sp.csr_array:
    """The stacked (A*S, S) transitions with the rows of ``absorbing`` (S,) states made self-loops."""
    S, A = model.num_states, model.num_actions
    P = structure.stacked(model, "point").tocoo()
    keep = ~absorbing[P.row % S]
    loops = np.flatnonzero(np.tile(absorbing, A))
    return sp.csr_array((np.concatenate([P.data[keep], np.ones(loops.size)]),
                         (np.concatenate([P.row[keep], loops]), np.concatenate([P.col[keep], loops % S]))),
                        shape=(A * S, S))


class RowSampler:
    """Draws a column of given rows of a CSR matrix with its row's entries as weights (no dense copy)."""

    def __init__(self, M):
        self.M = sp.csr_array(M)
        self.cum = np.cumsum(self.M.data)

    def __call__(self, rng: np.random.Generator, rows: np.ndarray) -> np.ndarray:
        M, cum = self.M, self.cum
        starts, ends = M.indptr[rows], M.indptr[rows + 1]
        base = np.where(starts > 0, cum[np.maximum(starts - 1, 0)], 0.0)
        u = base + rng.random(rows.size) * (cum[np.maximum(ends - 1, 0)] - base)
        pos = np.clip(np.searchsorted(cum, u, side="right"), starts, np.maximum(ends - 1, starts))
        return M.indices[pos].astype(np.int64)


def simulate_fsc(rng: np.random.Generator, spec: ControllerSpec, model, part: Partition, steps: int,
                  episodes: int) -> tuple[int, int, int]:
    """Episodes of a finite-state controller on the model (sparse draws): counts of (ending in yes, ending
    undecided, stopped while undecided by an action the world does not enable)."""
    fsc = FscPolicy(spec)
    S = model.num_states
    move, see = RowSampler(structure.stacked(model, "point")), RowSampler(model.observations.probs)
    enabled = np.asarray(model.enabled, bool)
    cum0 = np.cumsum(np.asarray(model.initial_belief, float))
    yes = maybe = lost = 0
    for lo in range(0, episodes, DEFAULT_CHUNK):
        n = min(DEFAULT_CHUNK, episodes - lo)
        s = np.minimum(np.searchsorted(cum0, rng.random(n) * cum0[-1], side="right"), S - 1)
        q = fsc.initial[see(rng, s)]
        alive, stopped = part.maybe[s].copy(), np.zeros(n, bool)
        for _ in range(steps):
            if not alive.any():
                break
            a = fsc.actions[q].copy()
            mixed = np.flatnonzero(fsc.uniform[q])
            if mixed.size:      # a uniform draw among the actions enabled in the state
                cum = np.cumsum(enabled[s[mixed]], axis=1)
                a[mixed] = (cum <= (rng.random(mixed.size) * cum[:, -1])[:, None]).sum(axis=1)
            ok = enabled[s, a]
            stopped |= alive & ~ok
            alive &= ok
            idx = np.flatnonzero(alive)
            s[idx] = move(rng, a[idx] * S + s[idx])
            q[idx] = fsc.move(q[idx], see(rng, s[idx]))
            alive[idx] = part.maybe[s[idx]]
        yes += int(np.count_nonzero(part.yes[s] & ~stopped))
        maybe += int(np.count_nonzero(part.maybe[s] & ~stopped))
        lost += int(np.count_nonzero(stopped))
    return yes, maybe, lost


__all__ = ["fsc_product", "fsc_values", "reach", "simulate_fsc", "absorbing_stacked", "RowSampler", "KeyIndex"]
