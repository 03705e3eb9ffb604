"""A finite-state controller (FSC) from the belief search's explored graph (docs/controllers.md#finite-state-controllers).

The one builder: the checker's plan-side bound of an unbounded search (and of ``U<=k`` beyond the
search's horizon) is this controller's exact value on the model (:mod:`.product`), and ``synthesize``
exports the same controller.

Nodes of the controller:

* explored belief nodes, each with the action of the graph policy below; after observation z it
  moves to the node of the successor belief (a belief identified to a representative node jumps to
  the representative's node: the value of a fixed controller is linear in the belief, so
  ``V(b) >= phi V(rep)`` for ``b = phi rep + (1 - phi) r``);
* plan nodes: where the graph policy stops (a frontier node, or a node where a plan vector beats
  every graph path), the plan behind the best plan vector there (its first action, then after each
  observation the plan it was built on, :class:`ExploredGraph`
  ``origins``), down to
* leaf nodes, one per observation: the memoryless observation-based policy of the search (or the
  first action each observation enables); the uniform random policy's nodes, one per observation; the
  nodes of a time-dependent memoryless plan, one per (steps of it to go, observation); and the nodes of
  the search's sure-avoidance plans, one per belief support (``Pmin``).

The graph policy maximises (``Pmin``: minimises) the value of the explored graph as a finite MDP
whose nodes may also stop with their best plan vector's value: value iteration, then policy
iteration with exact sparse solves, switching only on strict improvement (so a tie can never keep
the value in a loop: each policy's exact value is at least the last one's; minimising, the nodes
that can avoid ``yes`` forever are fixed first).  What the controller is worth is then computed
exactly on its product with the model (:mod:`.product`); this module only builds it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from pctl_varpomdp.checking.partition import reaching

IMPROVE = 1e-13          # a policy switch must improve the exact value by more than this
MAX_ITERATIONS = 200     # policy iterations at most
CHUNK = 2048             # nodes per block when scoring the plan vectors


@dataclass(frozen=True, eq=False)
class ExploredGraph:
    """What :meth:`BeliefSearch.explored` hands out.  N nodes: ``support`` / ``belief`` (the node's
    belief on its support), ``obs`` the observation that led there (-1: the root, which only
    observes), ``steps`` to go (``UNBOUNDED``), ``has_succ`` (expanded), ``lower`` / ``upper``.
    Pairs (node ``pair_src``, action ``pair_act``) gain ``pair_gain`` (the mass into yes plus, on the
    plan side, the identification remainders) and move along edges (``edge_pair``, ``edge_dst``,
    ``edge_w`` = p_z phi, ``edge_obs`` = z).  Plan vectors ``alphas`` (n, S), first action (-1: none), horizon ``h``,
    plan id ``alpha_ids``; ``origins[id]`` says how a plan continues (see ``_Alphas``)."""

    maximize: bool
    horizon: int
    support: tuple
    belief: tuple
    obs: np.ndarray
    steps: np.ndarray
    has_succ: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    pair_src: np.ndarray
    pair_act: np.ndarray
    pair_gain: np.ndarray
    edge_pair: np.ndarray
    edge_dst: np.ndarray
    edge_w: np.ndarray
    edge_obs: np.ndarray
    alphas: np.ndarray
    alpha_first: np.ndarray
    alpha_h: np.ndarray
    alpha_ids: np.ndarray
    origins: tuple


@dataclass(frozen=True, eq=False)
class Fsc:
    """``actions`` (Q,) per node (``uniform`` (Q,) bool: instead a uniform draw among the actions the
    last observation enables); explicit moves ``edges`` (E, 3) rows ``(node, z, next)``; every other
    (node, z) moves to ``fallback[family[node], z]`` (``fallback`` (F, Z)); ``initial`` (Z,) the node
    after the initial observation z0."""

    actions: np.ndarray
    uniform: np.ndarray
    edges: np.ndarray
    family: np.ndarray
    fallback: np.ndarray
    initial: np.ndarray

    @cached_property
    def _explicit(self) -> sp.csr_array:
        """(Q, Z) the explicit next node plus one (0: take the fallback)."""
        Q, Z = self.actions.size, self.fallback.shape[1]
        e = self.edges
        return sp.csr_array((e[:, 2] + 1, (e[:, 0], e[:, 1])), shape=(Q, Z))

    def move(self, nodes: np.ndarray, z: np.ndarray) -> np.ndarray:
        """(n,) next nodes after observations ``z`` (n,) at ``nodes`` (n,)."""
        default = self.fallback[self.family[nodes], z]
        if not (self.edges.size and nodes.size):      # (scipy's empty fancy index is not an array)
            return default
        explicit = np.asarray(self._explicit[nodes, z]).ravel().astype(np.int64)
        return np.where(explicit > 0, explicit - 1, default)


def allowed_actions(model) -> np.ndarray:
    """(Z, A) actions enabled in every state that can show z (validated models: in any of them)."""
    O = model.observations.probs
    shows = sp.csr_array((np.ones(O.nnz), O.indices, O.indptr), shape=O.shape)
    disabled = (~np.asarray(model.enabled, bool)).astype(float)
    return (shows.T @ disabled) == 0


def _stop_values(g: ExploredGraph, enabled: np.ndarray, usable: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) the best recorded plan vector's value at each node's belief (its index in (N,)): valid
    for the node's steps to go, first action enabled on its support."""
    N, (n, S) = len(g.support), g.alphas.shape
    sign = 1.0 if g.maximize else -1.0
    value, best = np.zeros(N), np.zeros(N, np.int64)
    disabled = (~enabled).astype(float)
    lengths = np.array([s.size for s in g.support])
    for lo in range(0, N, CHUNK):
        hi = min(N, lo + CHUNK)
        rows = np.repeat(np.arange(hi - lo), lengths[lo:hi])
        cols = np.concatenate(g.support[lo:hi])
        B = sp.csr_array((np.concatenate(g.belief[lo:hi]), (rows, cols)), shape=(hi - lo, S))
        V = np.asarray(B @ g.alphas.T)                                           # (chunk, n)
        k = g.steps[lo:hi, None]
        fits = g.alpha_h[None, :] <= k if g.maximize else g.alpha_h[None, :] >= k
        support_ok = (abs(B).astype(bool).astype(float) @ disabled) == 0           # (chunk, A)
        first = g.alpha_first
        ok = fits & usable[None, :] & ((first < 0)[None, :] | support_ok[:, np.maximum(first, 0)])
        ok[:, 0] = True                                                          # the trivial plan
        score = np.where(ok, sign * V, -np.inf)
        j = np.argmax(score, axis=1)
        best[lo:hi] = j
        value[lo:hi] = V[np.arange(hi - lo), j]
    value = np.clip(value, 0.0, 1.0)
    value[g.steps == 0] = 0.0
    return value, best


def _usable(g: ExploredGraph) -> np.ndarray:
    """(n,) vectors whose whole plan is recorded: one pass in creation order, as a backup only builds on
    plans recorded before it."""
    ok_id = np.zeros(len(g.origins), bool)
    for pid, origin in enumerate(g.origins):
        if origin is None:
            continue
        ok_id[pid] = origin[0] != "backup" or bool(ok_id[origin[2]].all())
    return ok_id[g.alpha_ids]


class _GraphMdp:
    """The explored graph as an MDP with one extra choice per node: stop with its plan vector's value."""

    def __init__(self, g: ExploredGraph, stop: np.ndarray):
        self.g, self.stop, self.N = g, stop, len(g.support)
        P = g.pair_src.size
        self.W = sp.csr_array((g.edge_w, (g.edge_pair, g.edge_dst)), shape=(P, self.N))
        self.sign = 1.0 if g.maximize else -1.0

    def q(self, x: np.ndarray) -> np.ndarray:
        return self.g.pair_gain + self.W @ x

    def greedy(self, x: np.ndarray, current: np.ndarray | None = None) -> np.ndarray:
        """(N,) chosen pair per node (-1: stop); switches from ``current`` only on strict improvement."""
        q = self.sign * self.q(x)
        best = np.full(self.N, -np.inf)
        np.maximum.at(best, self.g.pair_src, q)
        stop = self.sign * self.stop
        pick = np.full(self.N, -1, np.int64)
        order = np.lexsort((q, self.g.pair_src))        # by node, then value: the last of a node is its best
        last = np.r_[self.g.pair_src[order][1:] != self.g.pair_src[order][:-1], True]
        pick[self.g.pair_src[order[last]]] = order[last]
        choose_pair = best > stop + IMPROVE
        pick = np.where(choose_pair, pick, -1)
        if current is None:
            return pick
        cur = np.where(current >= 0, q[np.maximum(current, 0)], stop)
        new = np.where(pick >= 0, q[np.maximum(pick, 0)], stop)
        return np.where(new > cur + IMPROVE, pick, current)

    def evaluate(self, pick: np.ndarray) -> np.ndarray:
        """Exact value (least fixpoint) of the graph policy ``pick``."""
        g, N = self.g, self.N
        play = pick >= 0
        gain = np.where(play, g.pair_gain[np.maximum(pick, 0)], self.stop)
        rows = self.W[np.maximum(pick, 0)]
        M = sp.diags_array(play.astype(float)) @ rows                         # stopped nodes do not move
        yes = np.zeros(N + 1, bool)
        yes[N] = True
        chain = sp.block_array([[M, sp.csr_array(gain[:, None])], [None, sp.csr_array((1, 1))]]).tocsr()
        maybe = ~yes
        t = reaching(chain, yes, maybe)
        x = np.zeros(N)
        if t.size:
            Mt = chain[t]
            lu = splu(sp.csc_array(sp.eye_array(t.size) - Mt[:, t]))
            x[t] = np.clip(lu.solve(Mt[:, [N]].toarray().ravel()), 0.0, 1.0)
        return x


def _avoiders(g: ExploredGraph, stop: np.ndarray) -> np.ndarray:
    """(N,) minimising: the greatest set of nodes that can avoid ``yes`` forever (a plan worth 0, or a
    pair gaining nothing whose edges stay in the set), each with its pair (-1: stop), -2 outside it.
    They are fixed before policy iteration, which cannot find them from above."""
    N = len(g.support)
    safe = g.pair_gain == 0.0
    inside = np.ones(N, bool)
    while True:
        leaks = np.bincount(g.edge_pair, weights=(~inside[g.edge_dst]).astype(float), minlength=safe.size) > 0
        good = safe & ~leaks & inside[g.pair_src]
        keep = inside & ((stop == 0.0) | (np.bincount(g.pair_src[good], minlength=N) > 0))
        if np.array_equal(keep, inside):
            break
        inside = keep
    pick = np.full(N, -2, np.int64)
    good_idx = np.flatnonzero(good)
    pick[g.pair_src[good_idx]] = good_idx
    pick[inside & (stop == 0.0)] = -1
    return pick


def graph_policy(g: ExploredGraph, stop: np.ndarray, deadline: float) -> tuple[np.ndarray, np.ndarray]:
    """(chosen pair per node (-1: stop), its exact graph value) by value then policy iteration."""
    mdp = _GraphMdp(g, stop)
    fixed = np.full(mdp.N, -2, np.int64) if g.maximize else _avoiders(g, stop)
    x = np.where(fixed > -2, 0.0, stop)
    for _ in range(min(1000, int(g.horizon) + 3)):      # (a bounded graph: its steps and a few)
        if time.monotonic() > deadline:
            break
        q = mdp.q(x)
        best = np.full(mdp.N, -np.inf)
        np.maximum.at(best, g.pair_src, mdp.sign * q)
        xn = np.where(fixed > -2, 0.0, mdp.sign * np.maximum(best, mdp.sign * stop))
        if np.array_equal(xn, x):
            break
        x = xn
    pick = np.where(fixed > -2, fixed, mdp.greedy(x))
    value = mdp.evaluate(pick)
    for _ in range(MAX_ITERATIONS):
        if time.monotonic() > deadline:
            break
        new = np.where(fixed > -2, fixed, mdp.greedy(value, pick))
        if np.array_equal(new, pick):
            break
        pick, value = new, mdp.evaluate(new)
    return pick, value


class _Assembly:
    """The FSC being built: per node its action, fallback family and uniform flag; explicit moves;
    ``keys`` the nodes made so far (each expanded once, from ``todo``)."""

    def __init__(self, leaf: np.ndarray):
        self.Z = leaf.size
        self.actions, self.family, self.uniform = list(leaf.tolist()), [0] * leaf.size, [False] * leaf.size
        self.fallback = [np.arange(leaf.size)]       # family 0: the leaf of the observation seen
        self.edges: list[tuple[int, int, int]] = []
        self.keys: dict = {}
        self.todo: list = []

    def node(self, key, action: int) -> int:
        """The node of ``key`` (made, and queued for its moves, the first time)."""
        if key not in self.keys:
            self.keys[key] = len(self.actions)
            self.actions.append(int(action))
            self.family.append(0)
            self.uniform.append(False)
            self.todo.append(key)
        return self.keys[key]

    def block(self, key, actions: np.ndarray, rows: list, uniform: bool = False) -> int:
        """Nodes ``base + i`` for ``actions`` (m,) moving by families (one per row of ``rows``, each a
        (Z,) next node per observation, given as offsets from ``base`` or leaves when negative: -1 - z),
        made once for ``key``; returns ``base``."""
        if key not in self.keys:
            base = self.keys[key] = len(self.actions)
            first = len(self.fallback)
            for row in rows:
                self.fallback.append(np.where(row >= 0, base + row, -1 - row))
            per = actions.size // len(rows)
            self.actions += actions.tolist()
            self.family += np.repeat(first + np.arange(len(rows)), per).tolist()
            self.uniform += [uniform] * actions.size
        return self.keys[key]

    def fsc(self, initial: np.ndarray) -> Fsc:
        return Fsc(np.array(self.actions, np.int64), np.array(self.uniform, bool),
                   np.array(self.edges, np.int64).reshape(-1, 3), np.array(self.family, np.int64),
                   np.stack(self.fallback), initial)


def build(g: ExploredGraph, model, deadline: float) -> tuple[Fsc, float]:
    """The controller and the exact value of its graph policy at the root (the root's observations
    weighted), which its exact product value on the model is at least (Pmin: at most)."""
    enabled = np.asarray(model.enabled, bool)
    allowed = allowed_actions(model)
    Z = allowed.shape[0]
    stop, best = _stop_values(g, enabled, _usable(g))
    stop[0] = 0.0 if g.maximize else 1.0          # the root only observes: it never stops
    pick, value = graph_policy(g, stop, deadline)
    fsc = _Assembly(_leaf_actions(g, allowed))
    zs = np.arange(Z)
    avoid: dict = {}                              # the sure-avoidance plans met, by id

    def plan_node(pid: int, z: int) -> int:
        """The node that plays plan ``pid`` after observation ``z``."""
        origin = g.origins[pid]
        kind = None if origin is None else origin[0]
        if kind == "backup":
            return fsc.node(("plan", pid), origin[1])
        if kind == "avoid":                       # one node per support of the sure-avoidance plan
            supports, acts, _ = avoid.setdefault(id(origin[2]), origin[2])
            return fsc.node(("avoid", (id(origin[2]), origin[1])), acts[np.searchsorted(supports, origin[1])])
        if kind == "uniform":                     # Z nodes: a uniform draw, then the uniform node of z'
            return fsc.block("uniform", np.argmax(allowed, axis=1), [zs], uniform=True) + z
        if kind == "staged":                      # (t, z) nodes, t steps of the plan to go, then the leaves
            pi, t = origin[1], int(origin[2])
            K = pi.shape[0] - 1
            rows = [-1 - zs] + [(u - 1) * Z + zs for u in range(1, K)]        # stage u + 1 moves to stage u
            return fsc.block(("staged", id(pi)), np.asarray(pi[1:], np.int64).ravel(), rows) + (t - 1) * Z + z
        return z                                  # zero plan / memoryless / unrecorded: the leaf policy

    def graph_node(n: int, z: int) -> int:
        """The node that plays graph node ``n`` entered after observation ``z``."""
        if pick[n] < 0:
            return plan_node(int(g.alpha_ids[best[n]]), z)
        return fsc.node(("graph", n), g.pair_act[pick[n]])

    edge_of_pair = np.argsort(g.edge_pair, kind="stable")
    starts = np.searchsorted(g.edge_pair[edge_of_pair], np.arange(g.pair_src.size + 1))
    root_pair = int(np.flatnonzero(g.pair_src == 0)[0])
    initial = zs.copy()
    for e in edge_of_pair[starts[root_pair]:starts[root_pair + 1]]:
        z = int(g.edge_obs[e])
        initial[z] = graph_node(int(g.edge_dst[e]), z)
    while fsc.todo:
        key = fsc.todo.pop()
        (kind, ref), src = key, fsc.keys[key]
        if kind == "graph":
            i = int(pick[ref])
            for e in edge_of_pair[starts[i]:starts[i + 1]]:
                z = int(g.edge_obs[e])
                fsc.edges.append((src, z, graph_node(int(g.edge_dst[e]), z)))
        elif kind == "avoid":
            supports, acts, moves = avoid[ref[0]]
            for _, z, d in moves[moves[:, 0] == ref[1]].tolist():
                fsc.edges.append((src, z, fsc.node(("avoid", (ref[0], d)), acts[np.searchsorted(supports, d)])))
        else:
            then = g.origins[ref][2]
            for z in np.flatnonzero(then != 0).tolist():
                fsc.edges.append((src, z, plan_node(int(then[z]), z)))
    # the root's value: its one pair's gain plus its weighted successors
    out = g.edge_pair == root_pair
    root = float(g.pair_gain[root_pair] + g.edge_w[out] @ value[g.edge_dst[out]])
    return fsc.fsc(initial), root


def _leaf_actions(g: ExploredGraph, allowed: np.ndarray) -> np.ndarray:
    """(Z,) the search's memoryless policy where it recorded one, else the first action z enables."""
    for origin in g.origins:
        if origin is not None and origin[0] == "memoryless":
            return np.asarray(origin[1], np.int64)
    return np.argmax(allowed, axis=1).astype(np.int64)


__all__ = ["ExploredGraph", "Fsc", "build", "graph_policy", "allowed_actions"]
