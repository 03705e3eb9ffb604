"""Anytime two-sided heuristic search on the belief MDP of a discrete-observation POMDP.

Certified ``[lower, upper]`` of ``Pmax`` and ``Pmin`` of ``phi1 U phi2`` and ``phi1 U<=k phi2``
from the initial belief, over all observation-based policies (docs/pomdp-engine.md).  What
follows is written for ``Pmax``; ``Pmin`` mirrors it (its value is concave: plan vectors bound it
from above, the sawtooth and the corner values from below).

The value is a total reward: a belief ``b`` lives on the undecided (``maybe``) states; action
``a`` earns the mass ``r(b, a)`` it moves into ``yes``, loses the mass moving into ``no`` and
splits the rest by observation into successors ``b^{a,z}`` with probabilities ``p_z``:
``V(b) = max_a r(b, a) + sum_z p_z V(b^{a,z})`` (least fixpoint; a node of a bounded until also
carries its steps to go ``k``, with ``V_0 = 0``).

Nodes of the explored graph are beliefs merged when equal to 12 decimals with the same
support.  Every edge ``b -> b^{a,z}`` goes to the node ``rep`` of ``b^{a,z}`` with the
weight ``phi = min_s b^{a,z}(s) / rep(s)`` (1 up to rounding): ``b^{a,z} = phi rep + (1 - phi) r``
for a belief ``r``, so ``phi V(rep) <= V(b^{a,z}) <= phi V(rep) + c . (1 - phi) r`` (``V`` is
convex, non-negative and below the corner values ``c``).  Merging therefore costs nothing in
soundness; the remainders go to a goal (upper side) or a sink (lower side).

* Upper: corner values ``c`` = the fully observable value (interval iteration with end-component
  deflation, :mod:`pctl_varpomdp.checking.mdp`; for ``U<=k`` also capped by the k-step value), a
  sawtooth interpolation over the explored beliefs with their upper values (HSVI, Smith &
  Simmons), point backups along trials, and periodic solves of the explored graph as a finite
  MDP whose unexplored nodes end in the goal with their sawtooth value (interval iteration with
  end-component deflation: that deflation is what lets the bound fall below 1 on belief loops),
  and the Freudenthal grid of :mod:`.grid` when trials alone leave a gap.
* Lower: alpha vectors, each the state values of a real conditional plan (the zero plan,
  memoryless observation-based policies improved by coordinate ascent and evaluated on the
  model, and point backups of those, as in HSVI), the values of the unexplored nodes; the same
  graph solved from below.

Every bound is sound at every moment (monotone Bellman operators, true value a fixpoint of
each), so the search stops at a time limit, a memory budget or a target width and returns what
it has.  Trials start at the initial belief, take the action best for the upper bound and the
observation with the largest probability-weighted gap, and back up on the way back.
"""

from __future__ import annotations

import heapq
from collections import deque
import resource
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.checking import interrupt, mdp, structure
from pctl_varpomdp.checking.bracket import outward, rounding_error
from pctl_varpomdp.checking.discrete.fsc import ExploredGraph, Fsc, build
from pctl_varpomdp.checking.discrete.product import chain_reach, fsc_values
from pctl_varpomdp.checking.partition import Partition, reaching, until_partition
from pctl_varpomdp.model.sparse import gather_rows

UNBOUNDED = np.iinfo(np.int64).max     # the steps-to-go of an unbounded node
DECIMALS = 12                          # unbounded: beliefs equal to this many decimals (same support) share a node
MERGE_QUANTUM = 1e-12                  # bounded: beliefs rounding to the same multiples of this share a node
SOLVE_SHARE = 0.08                     # of the time limit, kept for the final graph solve
PLAN_SHARE = 0.1                       # ... and, unbounded, for the plan side's controller after it
MEMORYLESS_SHARE = 0.15               # of the time limit, for improving the memoryless policy
UNFOLD_AT = 0.55                       # of the time limit: when a still wide search starts unfolding
UNFOLD_SHARE = 0.3                     # of the time limit, for the breadth-first unfolding
UNFOLD_WIDE = 0.1                      # root gap beyond which the search unfolds breadth-first
STAGED_HORIZON = 256                   # steps of the staged memoryless policy of an unbounded Pmax
PRODUCT_STATES = 500_000               # largest controller-model product :meth:`controller_bound` solves
MAX_RESOLUTION = 64                    # finest grid tried
EXACT = 1e-9                           # a gap this small is "exact up to rounding": the search stops
NODE_BYTES = 600                       # bookkeeping of one node beyond its arrays (dicts, lists)


@dataclass(frozen=True)
class Budget:
    """``time_limit`` (s), ``memory_limit`` (MiB of peak resident memory), ``target_width``."""

    time_limit: float = 60.0
    memory_limit: float = 2048.0
    target_width: float = 0.0


@dataclass(frozen=True, eq=False)
class SearchResult:
    """``lower <= Pmax <= upper``; ``nodes`` explored beliefs, ``expanded`` of them, ``trials``,
    ``solves`` graph solves, ``iterations`` value-iteration sweeps in all, ``alphas`` vectors,
    ``complete`` (every reachable belief explored), ``stopped`` why the search ended,
    ``grid_resolution`` of the grid upper bound used (0: none),
    ``mdp_value`` the fully observable bound, ``seconds`` spent, ``rounding`` a bound on the
    floating-point error of both sides (the caller rounds outward by it)."""

    lower: float
    upper: float
    nodes: int
    expanded: int
    trials: int
    solves: int
    iterations: int
    alphas: int
    complete: bool
    stopped: str
    grid_resolution: int
    mdp_value: float
    seconds: float
    rounding: float


def peak_memory_mib() -> float:
    """Peak resident memory of this process plus its waited-for children (MiB)."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return (own + kids) / 1024.0


class _Grow:
    """An append-only numpy buffer (amortised doubling)."""

    def __init__(self, dtype, width: int | None = None):
        shape = (64,) if width is None else (64, width)
        self.data = np.zeros(shape, dtype)
        self.n = 0

    def extend(self, values) -> None:
        values = np.asarray(values, self.data.dtype)
        m = values.shape[0]
        if self.n + m > self.data.shape[0]:
            new = np.zeros((max(2 * self.data.shape[0], self.n + m),) + self.data.shape[1:], self.data.dtype)
            new[:self.n] = self.data[:self.n]
            self.data = new
        self.data[self.n:self.n + m] = values
        self.n += m

    def view(self) -> np.ndarray:
        return self.data[:self.n]


class _Bucket:
    """Sawtooth points of one observation: concatenated supports ``idx`` / probabilities ``p``,
    ``start`` of each point, its node and steps to go."""

    def __init__(self):
        self.idx, self.p = _Grow(np.int64), _Grow(np.float64)
        self.start, self.node, self.k = _Grow(np.int64), _Grow(np.int64), _Grow(np.int64)

    def add(self, node: int, k: int, idx: np.ndarray, p: np.ndarray) -> None:
        self.start.extend([self.idx.n])
        self.node.extend([node])
        self.k.extend([k])
        self.idx.extend(idx)
        self.p.extend(p)


class _Model:
    """The arrays of the search: stacked transitions ``P`` (A*S, S) with rows of undecided
    states normalised, observations ``O`` (S, Z) CSR, ``enabled`` (S, A), masks, ``b0``."""

    def __init__(self, model, part: Partition):
        self.S, self.A = model.num_states, model.num_actions
        P = structure.stacked(model, "point").copy()
        sums = np.asarray(P.sum(axis=1)).ravel()
        maybe_rows = np.tile(part.maybe, self.A) & (sums > 0)
        scale = np.where(maybe_rows, 1.0 / np.where(sums > 0, sums, 1.0), 1.0)
        P.data = P.data * np.repeat(scale, np.diff(P.indptr))
        self.P = P
        self.O = model.observations.probs
        self.Z = self.O.shape[1]
        self.deterministic = model.observations.deterministic
        self.enabled = np.asarray(model.enabled, bool)
        self.yes, self.no, self.maybe = part.yes, part.no, part.maybe
        b0 = np.asarray(model.initial_belief, float)
        self.b0 = b0 / b0.sum()
        self.obs_of = model.observations.observation_of
        self.obs_row = np.repeat(np.arange(self.S), np.diff(self.O.indptr))
        self.per_action = [P[a * self.S:(a + 1) * self.S] for a in range(self.A)]

    def successors(self, idx: np.ndarray, p: np.ndarray):
        """Actions available at belief (idx, p), the mass each moves into yes (r) and into no, per action
        the successors as (z, idx, p_z, belief) (undecided states only)."""
        acts = np.flatnonzero(self.enabled[idx].all(0))
        rows = (acts[:, None] * self.S + idx[None, :]).ravel()
        sub = self.P[rows]
        rowid = np.repeat(np.arange(rows.size), np.diff(sub.indptr))
        mass = sub.data * np.tile(p, acts.size)[rowid]
        act = rowid // idx.size
        tgt = sub.indices.astype(np.int64)
        hit, miss = self.yes[tgt], self.no[tgt]
        r = np.bincount(act[hit], weights=mass[hit], minlength=acts.size)
        lost = np.bincount(act[miss], weights=mass[miss], minlength=acts.size)
        return acts, r, lost, self.split(act, tgt, mass, acts.size)

    def split(self, act: np.ndarray, tgt: np.ndarray, mass: np.ndarray, num_acts: int):
        """Group predicted masses on undecided states by (action, observation): a list per local
        action of (z, idx, p_z, belief)."""
        m = self
        keep = m.maybe[tgt]
        act, tgt, mass = act[keep], tgt[keep], mass[keep]
        O = m.O
        counts = np.diff(O.indptr)[tgt]
        j = gather_rows(O.indptr, np.arange(O.nnz), tgt)
        rep = np.repeat(np.arange(tgt.size), counts)
        z = O.indices[j].astype(np.int64)
        w = mass[rep] * O.data[j]
        key = (act[rep] * m.Z + z) * m.S + tgt[rep]
        uk, inv = np.unique(key, return_inverse=True)
        w = np.bincount(inv.reshape(-1), weights=w, minlength=uk.size)
        s = uk % m.S
        az = uk // m.S
        out = [[] for _ in range(num_acts)]
        if uk.size == 0:
            return out
        cuts = np.flatnonzero(np.diff(az)) + 1
        for lo, hi in zip(np.concatenate(([0], cuts)), np.concatenate((cuts, [uk.size]))):
            pz = float(w[lo:hi].sum())
            if pz <= 0.0:
                continue
            a, zz = divmod(int(az[lo]), m.Z)
            out[a].append((zz, s[lo:hi], pz, w[lo:hi] / pz))
        return out


class _Alphas:
    """Plan vectors, each the state values of a real conditional plan (a lower bound of ``Pmax``,
    an upper bound of ``Pmin``): ``GT`` (S, n) (state-major, so the rows of a support are
    contiguous), the plan's first action (-1: any observation-based continuation) and horizon
    ``h``.  Maximising, a vector of an h-step plan bounds every node with k >= h steps to go
    (more steps only reach more); minimising, with k <= h.  Vector 0 is the trivial plan: 0
    (maximising, reaches nothing for sure) or 1 (minimising), valid everywhere."""

    def __init__(self, S: int, cap: int, maximize: bool):
        self.maximize = maximize
        self.GT = np.zeros((S, cap))
        self.first = np.full(cap, -1, np.int64)
        self.h = np.zeros(cap, np.int64)
        if not maximize:
            self.GT[:, 0] = 1.0
            self.h[0] = UNBOUNDED
        self.used = np.zeros(cap, np.int64)
        self.n = 1
        self.clock = 0
        # how each vector's plan continues (read by controller synthesis through BeliefSearch.explored):
        # ``ids`` the plan id held in each slot; ``origins[id]`` ("zero",), ("memoryless", (Z,) actions),
        # ("backup", action, (Z,) plan ids after each observation), ("uniform",) (every enabled action alike),
        # ("avoid", support, (supports, actions, moves)) (a sure-avoidance plan, see _sure_avoidance)
        self.ids = np.zeros(cap, np.int64)
        self.origins: list = [("zero",)]

    def best(self, idx: np.ndarray, p: np.ndarray, k: int, avail: np.ndarray) -> tuple[float, int]:
        """(value, index) of the best vector valid at belief (idx, p) with ``k`` steps to go."""
        n = self.n
        vals = p @ self.GT[idx, :n]
        first = self.first[:n]
        fits = self.h[:n] <= k if self.maximize else self.h[:n] >= k
        ok = fits & ((first < 0) | avail[np.maximum(first, 0)])
        if self.maximize:
            i = int(np.argmax(np.where(ok, vals, -1.0)))
            value = max(float(vals[i]), 0.0)
        else:
            i = int(np.argmin(np.where(ok, vals, 2.0)))
            value = min(float(vals[i]), 1.0)
        self.clock += 1
        self.used[i] = self.clock
        return value, i

    def better(self, value: float, than: float) -> bool:
        return value > than + 1e-12 if self.maximize else value < than - 1e-12

    def add(self, alpha: np.ndarray, first: int, h: int, origin: tuple | None = None) -> None:
        if self.n < self.GT.shape[1]:
            i = self.n
            self.n += 1
        else:   # full: replace the vector that was best least recently (never the zero plan)
            i = 1 + int(np.argmin(self.used[1:self.n]))
        self.GT[:, i], self.first[i], self.h[i] = alpha, first, h
        self.ids[i] = len(self.origins)
        self.origins.append(origin)
        self.clock += 1
        self.used[i] = self.clock


class BeliefSearch:
    """The explored belief graph with both bounds; :meth:`run` searches within a :class:`Budget`.

    ``model`` a discrete-observation POMDP, ``part`` the until partition (Prob0/Prob1 done),
    ``horizon`` None (unbounded) or k >= 0."""

    def __init__(self, model, part: Partition, horizon: int | None, budget: Budget, maximize: bool = True,
                 offer: tuple[bool, bool] = (True, True)):
        self.t0 = time.monotonic()           # the budget counts from here (corners and policies included)
        self.offer_sides = offer
        self.maximize = maximize
        self.m = _Model(model, part)
        self.model, self.part, self.budget = model, part, budget
        self.horizon = UNBOUNDED if horizon is None else int(horizon)
        S = self.m.S
        self._corners(model, part, horizon)
        cap = int(min(4096, max(16, budget.memory_limit * 2 ** 20 * 0.15 / (8 * S))))
        self.alphas = _Alphas(S, cap, maximize)
        self._memoryless()
        if not maximize:
            self._sure_avoidance()
        self.dense = np.zeros(S)
        self.grid = None
        self.grid_resolution = 0
        self.grid_error = 0.0                # rounding bound of the grid values used (0: none)
        self.fsc = None                      # (nodes, controller, values by horizon) of :meth:`controller`
        # node storage
        self.key: dict = {}
        self.nidx: list[np.ndarray] = []
        self.np_: list[np.ndarray] = []
        self.nz = _Grow(np.int64)
        self.nk = _Grow(np.int64)
        self.U = _Grow(np.float64)
        self.L = _Grow(np.float64)
        self.expanded = _Grow(np.bool_)
        self.succ: list = []               # per node: None or (acts, r, kappa_sum, edge_pair, dst, w)
        self.has_succ = _Grow(np.bool_)
        self.rho = _Grow(np.float64)         # largest path probability seen to each node
        self.heap: list = []                 # unexpanded nodes by -(rho x gap), for stuck trials
        self.pair_src, self.pair_act = _Grow(np.int64), _Grow(np.int64)
        self.pair_r, self.pair_lost = _Grow(np.float64), _Grow(np.float64)
        self.pair_kap, self.pair_kap_lo = _Grow(np.float64), _Grow(np.float64)
        self.e_pair, self.e_dst, self.e_w = _Grow(np.int64), _Grow(np.int64), _Grow(np.float64)
        self.buckets: dict[int, _Bucket] = {}
        self.bytes = 0
        self.iterations = 0
        self.solves = 0
        self.trials = 0
        self.unfolded = 0                    # nodes expanded breadth-first (:meth:`_unfold`)
        self._root()

    # ------------------------------------------------------------------ bounds of single beliefs
    def _corners(self, model, part: Partition, horizon: int | None) -> None:
        """Corner values per steps to go: the fully observable value (knowing the state only helps
        either optimiser: an upper bound of ``Pmax``, a lower bound of ``Pmin``), for bounded nodes
        the k-step value, capped by the unbounded one when maximising (``self.corner_k`` (k+1, S))."""
        vals = mdp.unbounded_until(model, part, maximize=self.maximize)
        side = np.minimum(vals.upper, 1.0) if self.maximize else np.maximum(vals.lower, 0.0)
        c = np.where(part.yes, 1.0, np.where(part.no, 0.0, side))
        self.corner = c
        self.corner_k = None
        self.flat_corner = c if self.maximize else part.yes.astype(float)
        # the (k+1, S) table only when it fits an eighth of the memory budget; else one row for all k
        # (Pmax: the unbounded values, V_k <= V; Pmin: 1 on yes, 0 elsewhere, V_k >= 0)
        if horizon is not None and (int(horizon) + 1) * c.size * 8 <= self.budget.memory_limit * 2 ** 20 / 8:
            seq = mdp.bounded_until_sequence(model, part, int(horizon), maximize=self.maximize)
            self.corner_k = np.minimum(seq, c[None, :]) if self.maximize else seq

    def horizon_converged(self, tol: float) -> bool:
        """Whether the fully observable value at b0 of this ``U<=k`` is within ``tol`` of the
        unbounded one: only then can the unbounded value be a useful cap of the k-step one."""
        if self.horizon == UNBOUNDED or self.corner_k is None:
            return False
        b0 = self.m.b0
        return abs(float(b0 @ self.corner_k[self.horizon]) - float(b0 @ self.corner)) <= tol

    def _c(self, k: int) -> np.ndarray:
        if k == UNBOUNDED:
            return self.corner
        return self.flat_corner if self.corner_k is None else self.corner_k[k]

    def _avail(self, idx: np.ndarray) -> np.ndarray:
        return self.m.enabled[idx].all(0)

    def _sawtooth(self, z: int, k: int, idx: np.ndarray, p: np.ndarray) -> float:
        """Sawtooth bound at belief (idx, p) from the points of observation ``z``: from above for
        the convex ``Pmax`` (points with their upper values), from below for the concave ``Pmin``
        (points with their lower values; ``V(b) >= c . b + phi_i (v_i - c . b_i)``)."""
        c = self._c(k)
        base = float(c[idx] @ p)
        b = self.buckets.get(z)
        if b is None or b.node.n == 0:
            return base
        d = self.dense
        d[idx] = p
        pidx, pp, start = b.idx.view(), b.p.view(), b.start.view()
        phi = np.minimum.reduceat(d[pidx] / pp, start)
        cb = np.add.reduceat(c[pidx] * pp, start)
        d[idx] = 0.0
        if self.maximize:
            gap = self.U.data[b.node.view()] - cb
            ok = (b.k.view() >= k) & (gap < 0) & (phi > 0)
            return base + min(0.0, float((phi[ok] * gap[ok]).min())) if ok.any() else base
        gap = self.L.data[b.node.view()] - cb
        ok = (b.k.view() <= k) & (gap > 0) & (phi > 0)
        return base + max(0.0, float((phi[ok] * gap[ok]).max())) if ok.any() else base

    # ------------------------------------------------------------------ graph
    def _node(self, z: int, k: int, idx: np.ndarray, p: np.ndarray) -> tuple[int, float, float, float]:
        """(node, phi, upper gain, lower gain) of belief (idx, p) after observation ``z`` with ``k``
        steps to go: ``phi L(node) + lower gain <= V(p) <= phi U(node) + upper gain``.

        Bounded (``k`` finite): beliefs whose entries round to the same multiple of
        :data:`MERGE_QUANTUM` share a node, and the edge carries the Lipschitz gap
        ``delta = lipschitz_gap(p, rep)`` on both sides (``V(rep) - delta <= V(p) <= V(rep) + delta``);
        the graph has no loops, so these gains add up to at most ``k`` times the largest one on any
        path.  Unbounded: beliefs equal to :data:`DECIMALS` decimals share a node through
        :func:`identify` (no additive gain, which would grow without bound on a belief loop)."""
        c = self._c(k)
        if k == UNBOUNDED:
            key = (k, idx.tobytes(), np.round(p, DECIMALS).tobytes())
        else:
            key = (k, idx.tobytes(), np.rint(p * (1.0 / MERGE_QUANTUM)).astype(np.int64).tobytes())
        n = self.key.get(key)
        if n is not None and k != UNBOUNDED:
            delta = lipschitz_gap(p, self.np_[n]) if k else 0.0     # V_0 = 0 on undecided beliefs
            return n, 1.0, delta, -delta
        if n is not None:
            phi, kappa = identify(p, self.np_[n], c[idx])
            # maximising, the remainder counts at the corners on the upper side; minimising, at the
            # corners on the lower side and at 1 on the upper side (the rep's plan applied to b)
            return n, phi, kappa if self.maximize else 1.0 - phi, 0.0 if self.maximize else kappa
        n = len(self.nidx)
        self.key[key] = n
        self.nidx.append(idx)
        self.np_.append(p)
        self.nz.extend([z])
        self.nk.extend([k])
        if k == 0:
            up = lo = 0.0
        elif self.maximize:
            up = self._sawtooth(z, k, idx, p)
            if self.grid is not None:
                up = min(up, self.grid.bound(idx, p))
            lo = min(self.alphas.best(idx, p, k, self._avail(idx))[0], up)
        else:
            lo = self._sawtooth(z, k, idx, p)
            up = max(self.alphas.best(idx, p, k, self._avail(idx))[0], lo)
        self.U.extend([up])
        self.L.extend([lo])
        self.expanded.extend([k == 0])
        self.has_succ.extend([False])
        self.rho.extend([0.0])
        self.succ.append(None)
        self.bytes += NODE_BYTES + 16 * idx.size
        return n, 1.0, 0.0, 0.0

    def _root(self) -> None:
        """Node 0: the initial belief before its observation, one action that observes."""
        m = self.m
        idx = np.flatnonzero(m.b0 > 0)
        self.nidx.append(idx)
        self.np_.append(m.b0[idx])
        self.nz.extend([-1])
        self.nk.extend([self.horizon])
        self.U.extend([1.0])
        self.L.extend([0.0])
        self.expanded.extend([True])
        self.succ.append(None)
        r, lost = float(m.b0[m.yes].sum()), float(m.b0[m.no].sum())
        self.has_succ.extend([False])
        self.rho.extend([1.0])
        groups = m.split(np.zeros(idx.size, np.int64), idx, m.b0[idx], 1)
        self._edges(0, np.array([0]), np.array([r]), np.array([lost]), groups, self.horizon)
        self._backup(0)

    def _edges(self, n: int, acts, r, lost, groups, k) -> None:
        """Record the pairs of node ``n`` (local actions ``acts``, rewards ``r``) and their edges."""
        pair, dst, wt, kap, kap_lo = [], [], [], np.zeros(len(acts)), np.zeros(len(acts))
        for i, g in enumerate(groups):
            for z, idx, pz, b in g:
                d, phi, kappa, kappa_lo = self._node(z, k, idx, b)
                pair.append(i)
                dst.append(d)
                wt.append(pz * phi)
                kap[i] += pz * kappa
                kap_lo[i] += pz * kappa_lo
        pair, dst, wt = np.array(pair, np.int64), np.array(dst, np.int64), np.array(wt)
        reach = self.rho.data[n] * wt
        for d, q in zip(dst.tolist(), reach.tolist()):
            if q > self.rho.data[d]:
                self.rho.data[d] = q
                if not self.has_succ.data[d] and not self.expanded.data[d]:
                    heapq.heappush(self.heap, (-q * (self.U.data[d] - self.L.data[d]), d))
        self.e_pair.extend(pair + self.pair_src.n)
        self.e_dst.extend(dst)
        self.e_w.extend(wt)
        self.pair_src.extend(np.full(len(acts), n))
        self.pair_act.extend(acts)
        self.pair_r.extend(r)
        self.pair_lost.extend(lost)
        self.pair_kap.extend(kap)
        self.pair_kap_lo.extend(kap_lo)
        self.bytes += 24 * len(dst) + 32 * len(acts)
        self.succ[n] = (acts, r, kap, kap_lo, pair, dst, wt)
        self.has_succ.data[n] = True

    def _expand(self, n: int) -> None:
        idx, p, k = self.nidx[n], self.np_[n], int(self.nk.data[n])
        acts, r, lost, groups = self.m.successors(idx, p)
        self.expanded.data[n] = True
        self._edges(n, acts, r, lost, groups, k if k == UNBOUNDED else k - 1)
        z = int(self.nz.data[n])
        self.buckets.setdefault(z, _Bucket()).add(n, k, idx, p)
        self.bytes += 16 * idx.size

    def _q(self, n: int):
        acts, r, kap, kap_lo, pair, dst, w = self.succ[n]
        qU = r + kap + np.bincount(pair, weights=w * self.U.data[dst], minlength=acts.size)
        qL = r + kap_lo + np.bincount(pair, weights=w * self.L.data[dst], minlength=acts.size)
        return qU, qL

    def _backup(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        qU, qL = self._q(n)
        best = np.max if self.maximize else np.min
        self.U.data[n] = min(self.U.data[n], float(best(qU)))
        self.L.data[n] = min(self.U.data[n], max(self.L.data[n], float(best(qL))))
        return qU, qL

    # ------------------------------------------------------------------ lower vectors
    def _alpha_backup(self, n: int, qU: np.ndarray, qL: np.ndarray) -> None:
        """Add the vector of "play the action best for the plan side (the lower bound of Pmax, the
        upper of Pmin), then after each observation the best valid vector there" when it beats
        the current ones at the node."""
        k = int(self.nk.data[n])
        if n == 0 or k == 0:
            return
        acts, r, kap, kap_lo, pair, dst, w = self.succ[n]
        i = int(np.argmax(qL)) if self.maximize else int(np.argmin(qU))
        a = int(acts[i])
        choice = np.zeros(self.m.Z, np.int64)          # vector 0 (the zero plan) after unseen observations
        nk = k if k == UNBOUNDED else k - 1
        for d in dst[pair == i]:
            idx, p = self.nidx[d], self.np_[d]
            choice[int(self.nz.data[d])] = self.alphas.best(idx, p, nk, self._avail(idx))[1]
        m = self.m
        O, rowid = m.O, m.obs_row
        W = np.bincount(rowid, weights=O.data * self.alphas.GT[rowid, choice[O.indices]], minlength=m.S)
        W = np.where(m.yes, 1.0, np.where(m.maybe, W, 0.0))
        alpha = m.per_action[a] @ W
        alpha = np.where(m.maybe, np.minimum(alpha, 1.0), 0.0)
        idx, p = self.nidx[n], self.np_[n]
        if self.alphas.better(float(alpha[idx] @ p), self.alphas.best(idx, p, k, self._avail(idx))[0]):
            # a plan of k steps (UNBOUNDED: of any length)
            self.alphas.add(alpha, a, k, ("backup", a, self.alphas.ids[choice]))

    def _memoryless(self) -> None:
        """Vectors of memoryless observation-based policies (deterministic observations): the
        uniform choice, and a deterministic choice per observation, started from the action best
        on average for the fully observable values and improved by coordinate ascent (one
        observation's action changed at a time, kept when the value at the initial belief
        improves) for up to MEMORYLESS_SHARE of the time limit.  Each is evaluated on its induced
        chain: unbounded, a sub-fixpoint (super-fixpoint for Pmin) of the linear solve, hence sound
        (:func:`chain_reach`); ``U<=k``, the exact j-step values for j = 1, 2, 4, ..., k, and the
        stage vectors of a time-dependent memoryless policy started from the ascent's choice
        (:meth:`_staged`)."""
        m = self.m
        if not m.deterministic:
            return
        S, A = m.S, m.A
        q = (m.P @ self.corner).reshape(A, S).T                          # (S, A)
        sign = 1.0 if self.maximize else -1.0
        Zq = np.zeros((m.Z, A))
        np.add.at(Zq, m.obs_of, np.where(m.enabled, sign * q, 0.0))
        allowed = self.model.observation_enabled
        choice = np.argmax(np.where(allowed, Zq, -np.inf), axis=1)
        share = MEMORYLESS_SHARE * self.budget.time_limit
        # half the share for the stationary ascent, the rest for the staged policy it starts; an
        # unbounded Pmax takes the staged policy of STAGED_HORIZON steps (V >= V_k), Pmin cannot
        # (a k-step plan bounds V_j from above only for j <= k)
        staged = self.horizon if self.horizon != UNBOUNDED else (STAGED_HORIZON if self.maximize else 0)
        if 3 * (staged + 1) * S * 8 > self.budget.memory_limit * 2 ** 20 / 8:
            staged = 0          # its occupancies and stage vectors would not fit an eighth of the budget
        choice = self._ascend(choice, allowed, time.monotonic() + (share / 2 if staged else share))
        if staged:
            self._staged(choice, allowed, staged, time.monotonic() + share / 2)
        policies = [sp.csr_array(m.P[choice[m.obs_of] * S + np.arange(S)])]
        en = m.enabled.astype(float)
        en /= en.sum(1, keepdims=True)
        uni = sum(sp.diags_array(en[:, a]) @ m.P[a * S:(a + 1) * S] for a in range(A))
        policies.append(sp.csr_array(uni))
        yes = m.yes.astype(float)
        origins = [("memoryless", choice), ("uniform",)]
        for chain, origin in zip(policies, origins):
            if self.horizon == UNBOUNDED:
                v = chain_reach(chain, m.yes, m.maybe, upper=not self.maximize)
                # a chain that never reaches yes has the vector 0 on maybe: useless for Pmax, the
                # best there is for Pmin
                if v is not None and (not self.maximize or v[m.maybe].any()):
                    self.alphas.add(np.where(m.maybe, v, 0.0), -1, UNBOUNDED, origin)
                continue
            # j-step values (exact iterates) at j = 1, 2, 4, ..., k: valid at every node with >= j steps to go
            marks = set(2 ** np.arange(int(np.log2(max(self.horizon, 1))) + 1)) | {self.horizon}
            v = yes.copy()
            for j in range(1, self.horizon + 1):
                v = np.where(m.yes, 1.0, np.where(m.maybe, chain @ v, 0.0))
                if j in marks:
                    self.alphas.add(np.where(m.maybe, v, 0.0), -1, j, origin)

    def _staged(self, choice: np.ndarray, allowed: np.ndarray, k: int, deadline: float) -> None:
        """Stage vectors of a time-dependent memoryless policy for ``U<=k``: ``pi[t]`` (Z,) the
        action per observation with ``t`` steps to go, started from the stationary ``choice``.
        The value at b0 is the mass moved into yes before ``t`` steps are left plus
        ``d_t . v_t``, with ``d_t`` the undecided state distribution at that moment (set by
        ``pi[k], ..., pi[t+1]``) and ``v_t`` the exact value of ``pi[t], ..., pi[1]``.  A sweep
        over t = 1..k sets ``pi[t](z)`` to the action best for ``sum_{s in z} d_t(s) Q_t(s, a)``
        (``Q_t`` the action values on ``v_{t-1}``, already of the new later stages; ``d_t`` still of
        the old earlier ones): each such change is an exact gain, so a sweep never lowers the value.
        Sweeps repeat until one gains nothing or ``deadline``.  Each ``v_t`` is the vector of a real
        t-step plan, valid at nodes with at least ``t`` steps to go (Pmax; at most, Pmin), so at
        every unbounded node of a Pmax."""
        m = self.m
        S, A, Z = m.S, m.A, m.Z
        sign = 1.0 if self.maximize else -1.0
        onehot = sp.csr_array((np.ones(S), (m.obs_of, np.arange(S))), shape=(Z, S))
        penalty = np.where(allowed, 0.0, -np.inf)
        pi = np.tile(choice, (k + 1, 1))
        start = np.where(m.maybe, m.b0, 0.0)
        yes = m.yes.astype(float)
        best, best_vs, best_pi = -np.inf, None, None
        while time.monotonic() < deadline:
            occupancy = np.zeros((k + 1, S))
            x = start
            for t in range(k, 0, -1):
                occupancy[t] = x
                x = m.P[pi[t][m.obs_of] * S + np.arange(S)].T @ x
                x = np.where(m.maybe, x, 0.0)
            v, vs = yes, []
            for t in range(1, k + 1):
                Q = np.where(m.yes[:, None], 1.0, np.where(m.maybe[:, None], (m.P @ v).reshape(A, S).T, 0.0))
                score = onehot @ (occupancy[t][:, None] * sign * Q) + penalty
                cur = score[np.arange(Z), pi[t]]
                pi[t] = np.where(score.max(1) > cur + 1e-15, score.argmax(1), pi[t])
                v = Q[np.arange(S), pi[t][m.obs_of]]
                vs.append(v)
            value = sign * float(m.b0 @ v)
            if value <= best + 1e-12:
                break
            best, best_vs, best_pi = value, vs, pi.copy()
        # unbounded: the vectors at t = 1, 2, 4, ..., k, all valid at every unbounded node
        marks = range(1, k + 1) if self.horizon != UNBOUNDED else set(2 ** np.arange(int(np.log2(k)) + 1)) | {k}
        for t, v in enumerate(best_vs or [], start=1):
            if t in marks:
                self.alphas.add(np.where(m.maybe, v, 0.0), -1, t, ("staged", best_pi, t))

    def _sure_avoidance(self) -> None:
        """Vectors of plans that surely avoid ``yes`` (Pmin only): on the support graph (a node is
        the set of undecided states a belief can be on, an edge an action and an observation) the
        greatest set of supports with an action that moves no mass into ``yes`` and leads only to
        supports of the set.  Playing that plan as if the belief's support were ``B`` reaches ``yes``
        only from states outside ``B``, so ``1 - 1_B`` (with 1 on ``yes``) is the vector of a real
        plan.  Needs observations that fix the enabled actions (deterministic observations), as a
        plan cannot otherwise track its action set; explores supports reachable from the initial
        ones for up to twice MEMORYLESS_SHARE of the time limit (an unexplored support counts as
        lost, so a cut-short exploration can lose everything)."""
        m = self.m
        allowed = self.model.observation_enabled
        if not m.deterministic or not np.array_equal(m.enabled, allowed[m.obs_of]):
            return
        deadline = time.monotonic() + 2 * MEMORYLESS_SHARE * self.budget.time_limit
        idx0 = np.flatnonzero(m.b0 > 0)
        keys: dict[bytes, int] = {}
        supports: list[np.ndarray] = []
        todo: list[int] = []

        def node(idx: np.ndarray) -> int:
            n = keys.setdefault(idx.tobytes(), len(supports))
            if n == len(supports):
                supports.append(idx)
                todo.append(n)
            return n

        roots = [node(g[1]) for g in m.split(np.zeros(idx0.size, np.int64), idx0, m.b0[idx0], 1)[0]]
        pair_src, pair_act, edge_pair, edge_dst = [], [], [], []   # (support, action moving nothing into yes)
        edge_z = []
        while todo and time.monotonic() < deadline and len(supports) < 20_000:
            n = todo.pop()
            idx = supports[n]
            acts, r, _, groups = m.successors(idx, np.full(idx.size, 1.0 / idx.size))
            for i in np.flatnonzero(r == 0.0).tolist():
                edge_dst += [node(g[1]) for g in groups[i]]
                edge_z += [int(g[0]) for g in groups[i]]
                edge_pair += [len(pair_src)] * len(groups[i])
                pair_src.append(n)
                pair_act.append(int(acts[i]))
        N = len(supports)
        pair_src, pair_act = np.array(pair_src, np.int64), np.array(pair_act, np.int64)
        edge_pair, edge_dst = np.array(edge_pair, np.int64), np.array(edge_dst, np.int64)
        win = np.zeros(N, bool)
        win[np.unique(pair_src)] = True          # a support left unexplored (or without a safe action) loses
        while True:
            bad = np.bincount(edge_pair, weights=(~win[edge_dst]).astype(float), minlength=pair_src.size) > 0
            keep = np.zeros(N, bool)
            keep[pair_src[~bad & win[pair_src]]] = True
            if np.array_equal(keep, win):
                break
            win = keep
        # the plan itself, for controller synthesis: winning supports, the first safe action of each, and
        # its moves (support, observation, next support)
        good = ~bad & win[pair_src]
        sup, first = np.unique(pair_src[good], return_index=True)
        chosen = np.flatnonzero(good)[first]
        on = np.isin(edge_pair, chosen)
        plan = (sup, pair_act[chosen], np.column_stack([pair_src[edge_pair[on]], np.array(edge_z, np.int64)[on],
                                                        edge_dst[on]]))
        # one vector per winning support, the initial ones first (the alpha store is bounded)
        order = [n for n in dict.fromkeys(roots) if win[n]] + [n for n in np.flatnonzero(win).tolist() if n not in roots]
        for n in order[:64]:
            a = int(pair_act[np.flatnonzero((pair_src == n) & ~bad)[0]])
            alpha = np.where(m.no, 0.0, 1.0)
            alpha[supports[n]] = 0.0
            self.alphas.add(np.where(m.maybe, alpha, 0.0), a, UNBOUNDED, ("avoid", n, plan))

    def _policy_score(self, choice: np.ndarray) -> float:
        """Value at the initial belief of the memoryless policy ``choice`` (Z,), to be maximised
        (``-value`` for Pmin); only a guide for :meth:`_ascend`, the vectors are certified apart."""
        from scipy.sparse.linalg import splu  # start-up time: only the chain solves need it

        m = self.m
        P = sp.csr_array(m.P[choice[m.obs_of] * m.S + np.arange(m.S)])
        sign = 1.0 if self.maximize else -1.0
        if self.horizon == UNBOUNDED:
            t = reaching(P, m.yes, m.maybe)          # the other undecided states have value 0
            if t.size == 0:
                return sign * float(m.b0 @ m.yes)
            Pt = P[t]
            x = splu(sp.csc_array(sp.eye_array(t.size) - Pt[:, t])).solve(Pt @ m.yes.astype(float))
            if not np.all(np.isfinite(x)):
                return -np.inf
            return sign * float(m.b0[t] @ np.clip(x, 0.0, 1.0) + m.b0 @ m.yes)
        v = m.yes.astype(float)
        for _ in range(self.horizon):
            v = np.where(m.yes, 1.0, np.where(m.maybe, P @ v, 0.0))
        return sign * float(m.b0 @ v)

    def _ascend(self, choice: np.ndarray, allowed: np.ndarray, deadline: float) -> np.ndarray:
        """Coordinate ascent over deterministic memoryless policies until ``deadline`` or a sweep
        without improvement."""
        m = self.m
        seen = np.unique(m.obs_of[m.maybe])
        choice = choice.copy()
        best = self._policy_score(choice)
        improved = True
        while improved and time.monotonic() < deadline:
            improved = False
            for z in seen.tolist():
                for a in np.flatnonzero(allowed[z]).tolist():
                    if a == choice[z] or time.monotonic() >= deadline:
                        continue
                    old, choice[z] = choice[z], a
                    score = self._policy_score(choice)
                    if score > best + 1e-12:
                        best, improved = score, True
                    else:
                        choice[z] = old
        return choice

    # ------------------------------------------------------------------ search
    def gap(self) -> float:
        return float(self.U.data[0] - self.L.data[0])

    def _trial(self, eps: float, max_depth: int) -> None:
        path: list[int] = []
        on_path: set[int] = set()
        n, rho = 0, 1.0
        for _ in range(max_depth):
            if not self.expanded.data[n]:
                self._expand(n)
            if self.succ[n] is None:
                break
            qU, qL = self._backup(n)
            if rho * (self.U.data[n] - self.L.data[n]) <= eps:
                break
            path.append(n)
            on_path.add(n)
            acts, r, kap, kap_lo, pair, dst, w = self.succ[n]
            # the action best for the optimistic bound (upper of Pmax, lower of Pmin), then the successor
            # with the largest weighted gap;
            # successors already on the trial are skipped (a belief loop would hold the trial
            # forever: its upper bound falls only when the graph solve deflates it)
            score = w * (self.U.data[dst] - self.L.data[dst])
            score[[d in on_path for d in dst.tolist()]] = 0.0
            best = np.full(acts.size, -1.0)
            np.maximum.at(best, pair, score)
            # among the actions best for the upper bound (ties within 1e-12), the largest weighted gap
            live = np.flatnonzero(best > 0)
            if live.size == 0:
                break
            if self.maximize:
                top = live[qU[live] >= qU[live].max() - 1e-12]
            else:
                top = live[qL[live] <= qL[live].min() + 1e-12]
            i = int(top[np.argmax(best[top])])
            j = int(np.flatnonzero(pair == i)[np.argmax(np.where(pair == i, score, -1.0)[pair == i])])
            rho *= w[j]
            n = int(dst[j])
        for n in reversed(path):
            qU, qL = self._backup(n)
            self._alpha_backup(n, qU, qL)
        self.trials += 1
        self._offer()

    def _expand_best(self, count: int) -> None:
        """Expand up to ``count`` unexplored nodes with the largest (path probability) x (gap):
        the fallback when trials end on belief loops without reaching anything new."""
        done = 0
        while self.heap and done < count:
            _, n = heapq.heappop(self.heap)
            if self.expanded.data[n] or self.U.data[n] <= self.L.data[n]:
                continue
            self._expand(n)
            self._backup(n)
            done += 1

    def _unfold(self, deadline: float, mem_bytes: float) -> None:
        """Breadth-first unfolding of the belief MDP with cut-offs (Storm's belief exploration, Bork
        et al. ATVA 2020; docs/pomdp-engine.md): the explored graph is walked breadth first from the root and
        every open node met is expanded until ``deadline`` or the memory
        budget; the graph solve then bounds the root from below by the explored MDP with the plan
        vectors' values at its frontier.  Trials follow the actions best for the optimistic bound
        and can miss the plans that need the breadth (refuel10: the plan must count its fuel)."""
        seen = np.zeros(len(self.nidx), bool)
        seen[0] = True
        queue, check = deque([0]), 0
        while queue and time.monotonic() < deadline:
            n = queue.popleft()
            if not self.expanded.data[n] and self.U.data[n] > self.L.data[n]:
                self._expand(n)
                self.unfolded += 1
                check += 1
                if check % 256 == 0 and (self.bytes * 3 > mem_bytes or peak_memory_mib() > 0.8 * self.budget.memory_limit):
                    break
            if self.succ[n] is None:
                continue
            dst = self.succ[n][5]
            if dst.size and dst.max() >= seen.size:
                seen = np.concatenate((seen, np.zeros(max(seen.size, int(dst.max()) + 1 - seen.size), bool)))
            new = dst[~seen[dst]]
            seen[new] = True
            queue.extend(np.unique(new).tolist())
        self.solve(seconds=max(0.5, 0.02 * self.budget.time_limit))

    def solve(self, seconds: float) -> None:
        """Both bounds of every node from the explored graph as a finite MDP (:func:`solve_graph`),
        in about ``seconds``; the upper side also sends the remainders ``kappa`` to the goal."""
        if self.horizon != UNBOUNDED:
            self._solve_levels()
            return
        N = len(self.nidx)
        sweeps = sweeps_for(0.5 * seconds, self.e_w.n + 4 * self.pair_src.n + 2 * N)
        args = (N, self.m.A, self.pair_src.view(), self.pair_act.view(), self.e_pair.view(),
                self.e_dst.view(), self.e_w.view(), np.flatnonzero(~self.has_succ.data[:N]), sweeps)
        r = self.pair_r.view()
        lost = self.pair_lost.view()
        up = solve_graph(*args, gain=r + self.pair_kap.view(), lost=lost, front_value=self.U.data[:N],
                         maximize=self.maximize)
        lo = solve_graph(*args, gain=r + self.pair_kap_lo.view(), lost=lost, front_value=self.L.data[:N],
                         maximize=self.maximize)
        self.iterations += up.iterations + lo.iterations
        self.U.data[:N] = np.minimum(self.U.data[:N], up.upper[:N])
        self.L.data[:N] = np.minimum(self.U.data[:N], np.maximum(self.L.data[:N], lo.lower[:N]))
        self.solves += 1
        self._offer()

    def _solve_levels(self) -> None:
        """Both bounds of every node of a bounded graph by backward induction, exact in one pass:
        every edge leads one step closer to horizon 0 (the root's to its own level, solved just
        before it), so the graph has no loops.  Unlike :func:`solve_graph` it takes the negative
        lower gains of merged beliefs (:meth:`_node`)."""
        N = len(self.nidx)
        src = self.pair_src.view()
        if src.size == 0:
            return
        rank = self.nk.data[:N].copy()
        rank[0] = self.horizon + 1
        prank = rank[src]
        e_pair, e_dst, e_w = self.e_pair.view(), self.e_dst.view(), self.e_w.view()
        porder = np.argsort(prank, kind="stable")       # a node's pairs stay contiguous, ids increasing
        eorder = np.argsort(prank[e_pair], kind="stable")
        levels, pstart = np.unique(prank[porder], return_index=True)
        estart = np.searchsorted(prank[e_pair][eorder], levels)
        pend, eend = np.append(pstart[1:], src.size), np.append(estart[1:], e_pair.size)
        r, kap, kap_lo = self.pair_r.view(), self.pair_kap.view(), self.pair_kap_lo.view()
        best = np.maximum if self.maximize else np.minimum
        U, L = self.U.data, self.L.data
        for i in range(levels.size):
            pr, ed = porder[pstart[i]:pend[i]], eorder[estart[i]:eend[i]]
            local = np.searchsorted(pr, e_pair[ed])
            w, d = e_w[ed], e_dst[ed]
            qU = r[pr] + kap[pr] + np.bincount(local, weights=w * U[d], minlength=pr.size)
            qL = r[pr] + kap_lo[pr] + np.bincount(local, weights=w * L[d], minlength=pr.size)
            owner = src[pr]
            starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
            nodes = owner[starts]
            U[nodes] = np.minimum(U[nodes], best.reduceat(qU, starts))
            L[nodes] = np.minimum(U[nodes], np.maximum(L[nodes], best.reduceat(qL, starts)))
        self.iterations += int(levels.size)
        self.solves += 1
        self._offer()

    def _offer(self) -> None:
        """Offer the root bracket for a Ctrl-C (checking/interrupt.py): it is sound after every
        backup, so it is offered after every trial, grid phase and solve (the first solve can
        come only after a long memoryless ascent and grid phase)."""
        lo_side, up_side = self.offer_sides
        if lo_side or up_side:
            low, high = outward(self.L.data[0], self.U.data[0], self.rounding())
            interrupt.offer(low if lo_side else 0.0, high if up_side else 1.0,
                            f"belief search interrupted after {self.trials} trials and {self.solves} graph solves")

    def rounding(self) -> float:
        """Bound on the floating-point error of the root bounds (checking/bracket.py): every sweep,
        trial backup and step of a row of at most Z * A + 2 entries, plus the grid's."""
        steps = self.iterations + 2 * self.trials + 2
        own = rounding_error(min(steps, 10 ** 7), self.m.Z * self.m.A + 2)
        # the grid's values enter the upper bounds: its own sweeps over its longer rows
        return own + self.grid_error

    def _grid_phase(self, deadline: float, max_nodes: int) -> None:
        """Grid upper bounds of resolution 2, 4, 8, ... until ``deadline``; the best one bounds
        every node (the unbounded value bounds every bounded one from above), and every node
        created from then on when it cut the gap of a fifth of the open nodes by a tenth."""
        from pctl_varpomdp.checking.discrete.grid import GridUpper  # import cycle: grid builds on this module

        M = 2
        while time.monotonic() < deadline and M <= MAX_RESOLUTION:
            g = GridUpper(self.m, self.corner, M)
            g.build(deadline, max_nodes)
            # a grid below the corner values can bound the search's nodes even when it does not beat
            # the search at the root (refuel08: the resolution-4 grid, 0.88 at the root against the
            # search's 0.46, closes the gap by bounding new nodes); a finer one replaces it when
            # better at the root, and is tried (for U<=k, where the unbounded grid is loose, only
            # while the grid beats the search there)
            better = g.root < (float(self.corner[self.nidx[0]] @ self.np_[0]) if self.grid is None
                               else self.grid.root) - EXACT
            if better:
                self.grid, self.grid_resolution = g, M
            if (not (g.complete and better) or (g.root >= self.U.data[0] and self.horizon != UNBOUNDED)
                    or g.root <= self.L.data[0] + max(self.budget.target_width, EXACT)):
                break
            M *= 2
        if self.grid is None:
            return
        N = len(self.nidx)
        self.grid_error = self.grid.rounding()         # its values now enter the node bounds
        self.U.data[0] = min(self.U.data[0], self.grid.root)
        opened = helped = 0
        for n in range(1, N):
            if int(self.nk.data[n]) != 0:
                up, lo = self.U.data[n], self.L.data[n]
                self.U.data[n] = min(up, self.grid.bound(self.nidx[n], self.np_[n]))
                if not self.expanded.data[n] and up > lo:
                    opened += 1
                    helped += self.U.data[n] < up - 0.1 * (up - lo)
        if helped < 0.2 * opened:
            # it cut the gap of fewer than a fifth of the open nodes by a tenth: not worth a lookup at
            # every new node
            self.grid = None
        self._backup(0)
        self._offer()

    def run(self) -> SearchResult:
        t0 = self.t0
        b = self.budget
        # the last graph solve runs after the loop: leave it SOLVE_SHARE of the time, and an unbounded
        # search's controller (:meth:`controller_bound`) PLAN_SHARE after it
        plan_share = PLAN_SHARE if self.horizon == UNBOUNDED else 0.0
        deadline = t0 + (1.0 - SOLVE_SHARE - plan_share) * b.time_limit
        mem_bytes = b.memory_limit * 2 ** 20
        grid_at = t0 + 0.15 * b.time_limit     # trials alone first: many models need no grid
        unfold_at = t0 + UNFOLD_AT * b.time_limit   # and with trials still wide, breadth first
        self._offer()        # the memoryless policies' and corners' bracket, before the first grid phase
        stopped = "converged"
        solve_every = 1.0
        next_solve = time.monotonic() + solve_every
        max_depth = 200 if self.horizon == UNBOUNDED else self.horizon + 1
        scale = 0.2          # a trial stops where (path probability) x (gap) <= scale x (root gap)
        while True:
            gap = self.gap()
            if gap <= max(b.target_width, EXACT):
                stopped = "target width reached" if b.target_width else "converged"
                break
            now = time.monotonic()
            if now >= deadline:
                stopped = "time limit"
                break
            if self.bytes * 3 > mem_bytes or (self.trials % 16 == 0 and peak_memory_mib() > 0.8 * b.memory_limit):
                stopped = "memory limit"
                break
            if grid_at is not None and now >= grid_at and self.maximize:
                grid_at = None
                self._grid_phase(now + 0.25 * b.time_limit, max_nodes=int(mem_bytes / 3 / (NODE_BYTES * 4)))
                continue
            if unfold_at is not None and now >= unfold_at:
                unfold_at = None
                if gap > UNFOLD_WIDE:
                    self._unfold(min(deadline, now + UNFOLD_SHARE * b.time_limit), mem_bytes)
                    continue
            nodes_before, gap_before = len(self.nidx), self.gap()
            self._trial(max(scale * gap, 1e-13), max_depth)
            # no new belief and the root gap no narrower (beyond rounding creep of backups on loops)
            stuck = len(self.nidx) == nodes_before and gap_before - self.gap() <= max(EXACT * 1e-3, 1e-9 * gap_before)
            if stuck:
                self._expand_best(32)
            # a trial that changed nothing ended too early: look deeper next time
            scale = max(scale * 0.5, 1e-12) if stuck else min(0.2, scale * 1.5)
            if time.monotonic() >= next_solve or (stuck and scale < 1e-6):
                self.solve(seconds=max(0.5, 0.05 * b.time_limit))
                solve_every = max(solve_every, 2.0 * (time.monotonic() - now))
                next_solve = time.monotonic() + solve_every
                if len(self.nidx) == nodes_before and gap_before - self.gap() <= EXACT * 1e-3 and self._closed():
                    stopped = "belief graph complete"
                    break
        self.solve(seconds=max(0.5, t0 + (1.0 - plan_share) * b.time_limit - time.monotonic()))
        if self.horizon == UNBOUNDED and self.gap() > EXACT:
            # the plan side as a controller evaluated on the model: it counts the belief loops that
            # merged beliefs close only up to a leak (the graph solve cannot deflate those)
            held = self.controller_bound(None, t0 + b.time_limit)
            if held is not None and self.maximize:
                self.L.data[0] = max(self.L.data[0], min(held, self.U.data[0]))
            elif held is not None:
                self.U.data[0] = min(self.U.data[0], max(held, self.L.data[0]))
        return SearchResult(lower=float(self.L.data[0]), upper=float(self.U.data[0]), nodes=len(self.nidx),
                            expanded=int(self.expanded.view().sum()), trials=self.trials, solves=self.solves,
                            iterations=self.iterations, alphas=self.alphas.n, complete=self._closed(),
                            stopped=stopped, grid_resolution=self.grid_resolution,
                            mdp_value=float(self.corner[self.nidx[0]] @ self.np_[0]),
                            seconds=time.monotonic() - t0, rounding=self.rounding())

    def explored(self) -> ExploredGraph:
        """The explored belief graph and the plan vectors, for controller synthesis (read-only copies)."""
        N, n, a = len(self.nidx), self.alphas.n, self.alphas
        return ExploredGraph(
            maximize=self.maximize, horizon=self.horizon, support=tuple(self.nidx), belief=tuple(self.np_),
            obs=self.nz.view().copy(), steps=self.nk.view().copy(), has_succ=self.has_succ.data[:N].copy(),
            lower=self.L.data[:N].copy(), upper=self.U.data[:N].copy(),
            pair_src=self.pair_src.view().copy(), pair_act=self.pair_act.view().copy(),
            pair_gain=self.pair_r.view() + (self.pair_kap_lo.view() if self.maximize else self.pair_kap.view()),
            edge_pair=self.e_pair.view().copy(), edge_dst=self.e_dst.view().copy(), edge_w=self.e_w.view().copy(),
            edge_obs=self._edge_observations(), alphas=a.GT[:, :n].T.copy(), alpha_first=a.first[:n].copy(), alpha_h=a.h[:n].copy(),
            alpha_ids=a.ids[:n].copy(), origins=tuple(a.origins))

    def _edge_observations(self) -> np.ndarray:
        """(E,) the observation behind each edge (a node can be reached under several).  A pair's edges
        are its successor groups with positive mass in ascending observation order (:meth:`_Model.split`),
        recomputed here; the root's pair observes its own support.  Where a pair's count disagrees, its
        edges keep the observation their target node was made under."""
        m = self.m
        src, act = self.pair_src.view(), self.pair_act.view()
        sizes = np.array([self.nidx[n].size for n in src.tolist()], np.int64)
        pair = np.repeat(np.arange(src.size), sizes)
        state = np.concatenate([self.nidx[n] for n in src.tolist()]) if src.size else np.empty(0, np.int64)
        mass = np.concatenate([self.np_[n] for n in src.tolist()]) if src.size else np.empty(0)
        moves = src[pair] != 0                  # the root does not move before its observation
        rows = act[pair[moves]] * m.S + state[moves]
        j = gather_rows(m.P.indptr, np.arange(m.P.nnz), rows)
        rep = np.repeat(np.arange(rows.size), np.diff(m.P.indptr)[rows])
        pair = np.concatenate([pair[~moves], pair[moves][rep]])
        nxt = np.concatenate([state[~moves], m.P.indices[j].astype(np.int64)])
        w = np.concatenate([mass[~moves], mass[moves][rep] * m.P.data[j]])
        keep = m.maybe[nxt] & (w > 0)
        pair, nxt, w = pair[keep], nxt[keep], w[keep]
        j = gather_rows(m.O.indptr, np.arange(m.O.nnz), nxt)
        rep = np.repeat(np.arange(nxt.size), np.diff(m.O.indptr)[nxt])
        key = pair[rep] * m.Z + m.O.indices[j].astype(np.int64)
        uk, inv = np.unique(key, return_inverse=True)
        uk = uk[np.bincount(inv.reshape(-1), weights=w[rep] * m.O.data[j], minlength=uk.size) > 0]
        edge_pair = self.e_pair.view()
        out = self.nz.data[self.e_dst.view()].copy()
        same = np.bincount(uk // m.Z, minlength=src.size) == np.bincount(edge_pair, minlength=src.size)
        if same.all():
            return uk % m.Z
        # edges (like groups) are stored pair by pair in ascending observation order
        ok = same[edge_pair]
        out[ok] = (uk % m.Z)[same[uk // m.Z]]
        return out

    def controller(self, deadline: float) -> Fsc | None:
        """The finite-state controller of the plan side built from the explored graph
        (:func:`.fsc.build`), rebuilt only when the graph has grown; None past ``deadline``."""
        if self.fsc is None or self.fsc[0] != len(self.nidx):
            if time.monotonic() > deadline:
                return None
            self.fsc = (len(self.nidx), build(self.explored(), self.model, deadline)[0], {})
        return self.fsc[1]

    def controller_bound(self, k: int | None, deadline: float) -> float | None:
        """The plan side at b0 as the exact value of :meth:`controller` on its product with the
        model (:func:`.product.fsc_values`): a lower bound of the ``k``-step ``Pmax`` (``k`` None:
        unbounded), an upper bound of the unbounded ``Pmin`` (and so of every ``k``-step one);
        None when it cannot be built before ``deadline`` or its product exceeds
        :data:`PRODUCT_STATES`.  The k-step value is that of the search's partition: pass a search
        built on the k-step partition (an unbounded one puts the Prob1 states into ``yes``, which
        the k steps need not reach)."""
        machine = self.controller(deadline)
        if machine is None:
            return None
        cache = self.fsc[2]
        if cache.get(k) is None:           # (None: too large or out of time, tried again next time)
            cache[k] = fsc_values(machine, self.model, self.part, k, False, PRODUCT_STATES, deadline)
        if cache[k] is None:
            return None
        lo, hi, _, _ = cache[k]
        return lo if self.maximize else hi

    def _closed(self) -> bool:
        """Every node expanded or with equal bounds."""
        N = len(self.nidx)
        open_ = ~self.expanded.data[:N] & (self.U.data[:N] > self.L.data[:N])
        return not open_.any()


def identify(b: np.ndarray, rep: np.ndarray, c: np.ndarray) -> tuple[float, float]:
    """``(phi, kappa)`` of belief ``b`` sent to node ``rep`` (same support): ``phi V(rep) <=
    V(b) <= phi V(rep) + kappa``.  Only a bit-equal belief gets ``(1, 0)``: beliefs that agree to
    12 decimals can still have different futures (docs/pomdp-engine.md)."""
    if np.array_equal(b, rep):
        return 1.0, 0.0
    phi = min(1.0, float((b / rep).min()))
    return phi, max(0.0, float(c @ b) - phi * float(c @ rep))


def lipschitz_gap(b: np.ndarray, rep: np.ndarray) -> float:
    """``delta >= |V(b) - V(rep)|`` for every value ``V`` that is a maximum or minimum of linear
    functions ``alpha . x`` with ``alpha`` in [0, 1]^S (the k-step and unbounded reachability
    values of any belief, extended linearly to unnormalised ones): ``alpha . (b - rep)`` lies
    between ``-sum (rep - b)^+`` and ``sum (b - rep)^+``, which is ``||b - rep||_1 / 2`` for
    probability vectors.  Inflated by the rounding of the sums."""
    d = b - rep
    pos, neg = float(d[d > 0].sum()), float(-d[d < 0].sum())
    return max(pos, neg) * (1.0 + 4e-16 * b.size)


def sweeps_for(seconds: float, entries: int) -> int:
    """Interval-iteration sweeps (both iterates) of a graph with ``entries`` stored entries that fit
    in about ``seconds`` (measured: some 3e-8 s per entry and sweep plus the per-sweep overhead)."""
    return int(max(16, min(100_000, seconds / (3e-8 * max(entries, 1) + 2e-5))))


def solve_graph(N: int, A: int, pair_src, pair_act, e_pair, e_dst, e_w, front, max_sweeps: int, *,
                gain, lost, front_value, maximize: bool = True) -> mdp.UnboundedValues:
    """Interval iteration with end-component deflation on a finite graph of N nodes.

    Pair i (node ``pair_src[i]``, action ``pair_act[i]`` < A) moves to node ``e_dst[j]`` with
    weight ``e_w[j]`` for its edges ``e_pair == i``, to a goal with ``gain[i]`` and to a sink with
    ``lost[i]`` (the mass moved into ``no``, computed as such: a complement ``1 - sum`` would turn
    rounding noise into leaks that hide end components from the deflation); each node of ``front``
    (no pairs) moves to the goal with ``front_value[n]``.  The
    result's ``lower`` / ``upper`` (N + 2,) bound the least fixpoint (the value of reaching the
    goal) at every node, both sound whenever the iteration stops
    (:func:`pctl_varpomdp.checking.mdp.unbounded_until`)."""
    from pctl_varpomdp.model.varpomdp import VarPomdp  # only this fallback builds a model

    goal, sink = N, N + 1
    fv = front_value[front]
    R = np.concatenate([pair_src[e_pair], pair_src, pair_src, front, front, [goal, sink]])
    C = np.concatenate([e_dst, np.full(pair_src.size, goal), np.full(pair_src.size, sink),
                        np.full(front.size, goal), np.full(front.size, sink), [goal, sink]])
    V = np.concatenate([e_w, gain, lost, fv, 1.0 - fv, [1.0, 1.0]])
    act = np.concatenate([pair_act[e_pair], pair_act, pair_act, np.zeros(2 * front.size + 2, np.int64)])
    keep = V > 0      # no explicit zeros: the end-component search reads the pattern
    R, C, V, act = R[keep], C[keep], V[keep], act[keep]
    mats = tuple(sp.csr_array((V[act == a], (R[act == a], C[act == a])), shape=(N + 2, N + 2)) for a in range(A))
    enabled = np.zeros((N + 2, A), bool)
    enabled[pair_src, pair_act] = True
    enabled[front, 0] = True
    enabled[[goal, sink], 0] = True
    b0 = np.zeros(N + 2)
    b0[0] = 1.0
    g = VarPomdp(tuple(map(str, range(N + 2))), tuple(map(str, range(A))), mats, {}, b0, enabled=enabled)
    left = np.ones(N + 2, bool)
    left[sink] = False
    right = np.zeros(N + 2, bool)
    right[goal] = True
    part = until_partition(g, left, right, None, maximize=maximize)
    return mdp.unbounded_until(g, part, maximize=maximize, max_iterations=max_sweeps)
