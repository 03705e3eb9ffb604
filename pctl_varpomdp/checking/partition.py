"""The yes / no / maybe partition of an until formula (docs/semantics.md#bounded-until).

``yes = Sat(phi2)``, ``no = S \\ (Sat(phi1) ∪ Sat(phi2))``, ``maybe`` the rest,
then strengthened by graph precomputations (PRISM's Prob0/Prob1), all run as
vectorised frontier searches over scipy.sparse structures (O(transitions)):

* ``prob0_max`` (PRISM's Prob0A): states from which *no* policy reaches ``yes``
  through ``maybe`` (within k steps).  It holds for every policy, so it is the
  only Prob0 used on partially observable models, for ``p_max`` *and* ``p_min``:
  a state whose minimum is 0 under some state-based policy need not have
  probability 0 under the blind, observation-based policies of a POMDP.
* ``prob0_min`` (Prob0E): states from which *some* policy avoids ``yes`` (within
  k steps); used for ``p_min`` on fully observable models only.
* ``prob1_max`` (Prob1E) / ``prob1_min`` (Prob1A): states with ``p_max = 1`` /
  ``p_min = 1`` for unbounded until on fully observable point models.
* ``reaching``: unbounded Prob0 of a Markov chain given as a matrix (the chains of the belief
  search's memoryless policies): the undecided states that reach ``yes``.  Prob1A
  (every policy reaches yes almost surely) also holds for the observation-based
  policies of a POMDP, so partially observable point models use it for both optima.

On interval models the graphs use every edge that may be positive (upper > 0);
Prob0 on that graph holds in every model of the set, Prob1 is not used.

Disabled actions (``model.enabled``) have no edges: the existential searches
(Prob0A, Prob1E) never use them, and the universal ones (Prob0E's attractor,
hence Prob1A) quantify over the enabled actions of each state only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import scipy.sparse as sp
from scipy.sparse import csgraph

from pctl_varpomdp.checking import structure
from pctl_varpomdp.model.sparse import gather_rows


@dataclass(frozen=True, eq=False)
class Partition:
    """Boolean (S,) masks ``yes``, ``no``, ``maybe``: disjoint and covering S."""

    yes: np.ndarray
    no: np.ndarray
    maybe: np.ndarray

    def names(self, states) -> dict[str, list[str]]:
        """State names per class, in model order (``states``: the model's state names)."""
        states = np.asarray(states, dtype=object)
        return {key: [str(s) for s in states[getattr(self, key)]] for key in ("yes", "no", "maybe")}

    @staticmethod
    def make(yes: np.ndarray, no: np.ndarray) -> "Partition":
        yes = np.asarray(yes, bool).copy()
        no = np.asarray(no, bool) & ~yes
        maybe = ~(yes | no)
        for m in (yes, no, maybe):
            m.setflags(write=False)
        return Partition(yes, no, maybe)


class _Edges:
    """The possible edges of one model, fetched once per partition (``structure`` caches them): the
    (A*S, S) forward pattern, and the (S, A*S) reverse one only when a small frontier needs it;
    with the model's sizes and enabled actions, all the searches below read from it."""

    def __init__(self, model):
        self._model = model
        self.S, self.A = model.num_states, model.num_actions
        # enabled actions per state: the universal searches quantify over these only
        self.need = model.enabled.sum(axis=1) if not model.all_enabled else self.A
        self.forward = structure.possible_edges(model)
        self._reverse = None

    def pairs_into(self, frontier: np.ndarray) -> np.ndarray:
        """(A*S,) mask of the state-action pairs that may move into the ``frontier`` states.

        Small frontiers gather their predecessor lists; large ones use one sparse
        matvec of the forward pattern, which beats gathering most of the matrix.
        """
        pairs, S = self.forward.shape
        if frontier.size * 16 > S:
            mask = np.zeros(S, np.float32)
            mask[frontier] = 1.0
            return (self.forward @ mask) > 0
        if self._reverse is None:
            self._reverse = structure.reverse_pairs(self._model)
        hit = np.zeros(pairs, dtype=bool)
        hit[gather_rows(self._reverse.indptr, self._reverse.indices, frontier)] = True
        return hit


def _backward_reach(edges: _Edges, seeds: np.ndarray, allowed: np.ndarray, max_depth: int | None) -> np.ndarray:
    """States reaching ``seeds`` in at most ``max_depth`` steps with all earlier states in ``allowed``."""
    S, A = edges.S, edges.A
    reached = seeds.copy()
    frontier = np.flatnonzero(seeds)
    depth = 0
    while frontier.size and (max_depth is None or depth < max_depth):
        hit = edges.pairs_into(frontier).reshape(A, S).any(axis=0)
        frontier = np.flatnonzero(hit & allowed & ~reached)
        reached[frontier] = True
        depth += 1
    return reached


def _prob0_min(edges: _Edges, yes: np.ndarray, maybe: np.ndarray, horizon: int | None) -> np.ndarray:
    S, A = edges.S, edges.A
    forced = yes.copy()
    good = np.zeros(A * S, dtype=bool)
    count = np.zeros(S, dtype=np.int64)
    frontier = np.flatnonzero(yes)
    depth = 0
    while frontier.size and (horizon is None or depth < horizon):
        pairs = np.flatnonzero(edges.pairs_into(frontier) & ~good)
        good[pairs] = True
        count += np.bincount(pairs % S, minlength=S)
        frontier = np.flatnonzero((count == edges.need) & maybe & ~forced)
        forced[frontier] = True
        depth += 1
    return maybe & ~forced


def _prob1_max(edges: _Edges, yes: np.ndarray, maybe: np.ndarray) -> np.ndarray:
    S, A = edges.S, edges.A
    pat = edges.forward
    U = yes | (maybe & _backward_reach(edges, yes, maybe, None))
    while True:
        stay = (pat @ (~U).astype(np.float32)) == 0  # (A*S,) pairs with all successors in U
        R = yes.copy()
        frontier = np.flatnonzero(yes)
        while frontier.size:
            moved = (edges.pairs_into(frontier) & stay).reshape(A, S).any(axis=0)
            frontier = np.flatnonzero(moved & maybe & U & ~R)
            R[frontier] = True
        if np.array_equal(R, U):
            return R
        U = R


def _prob1_min(edges: _Edges, yes: np.ndarray, maybe: np.ndarray) -> np.ndarray:
    no = ~(yes | maybe)
    zero = no | _prob0_min(edges, yes, maybe, None)
    return ~_backward_reach(edges, zero, maybe, None)


def prob0_max(model, yes: np.ndarray, maybe: np.ndarray, horizon: int | None) -> np.ndarray:
    """Prob0A: maybe-states from which no policy reaches yes (within ``horizon`` steps)."""
    return maybe & ~_backward_reach(_Edges(model), yes, maybe, horizon)


def prob0_min(model, yes: np.ndarray, maybe: np.ndarray, horizon: int | None) -> np.ndarray:
    """Prob0E: maybe-states from which some policy avoids yes (within ``horizon`` steps).

    Attractor: a maybe-state is forced towards yes once *every enabled* action
    has a possible successor already forced; counting good actions per state
    keeps it a frontier search (a disabled pair has no edges, so it is never
    counted, and the target count is the number of enabled actions).
    """
    return _prob0_min(_Edges(model), yes, maybe, horizon)


def prob1_max(model, yes: np.ndarray, maybe: np.ndarray) -> np.ndarray:
    """Prob1E (unbounded): states where some policy reaches yes with probability 1.

    Greatest fixpoint over U of the least fixpoint R = yes ∪ {s : some action
    stays in U and may move into R}; each inner fixpoint is a frontier search.
    """
    return _prob1_max(_Edges(model), yes, maybe)


def prob1_min(model, yes: np.ndarray, maybe: np.ndarray) -> np.ndarray:
    """Prob1A (unbounded): states where every policy reaches yes with probability 1.

    ``p_min(s) < 1`` iff s can reach, through maybe, a state whose minimum is 0
    (an end component avoiding yes is reached with positive probability).
    """
    return _prob1_min(_Edges(model), yes, maybe)


def until_partition(model, sat_left: np.ndarray, sat_right: np.ndarray, horizon: int | None, *,
                    maximize: bool, prob1: bool | None = None) -> Partition:
    """Partition for ``phi1 U<=horizon phi2`` (``horizon`` None: unbounded).

    ``prob1`` (default: unbounded until on a fully observable point model)
    additionally moves Prob1 states into ``yes``.
    """
    edges = _Edges(model)   # every search below runs on this one fetch of the model's edges
    sat_right = np.asarray(sat_right, bool)
    yes = sat_right.copy()
    maybe = np.asarray(sat_left, bool) & ~sat_right
    if maximize or not model.is_fully_observable:
        zero = maybe & ~_backward_reach(edges, yes, maybe, horizon)
    else:
        zero = _prob0_min(edges, yes, maybe, horizon)
    no = ~(yes | maybe) | zero
    maybe = maybe & ~zero
    if prob1 is None:
        prob1 = horizon is None and not model.is_interval
    if prob1:
        if model.is_fully_observable:
            one = _prob1_max(edges, yes, maybe) if maximize else _prob1_min(edges, yes, maybe)
        else:
            # Prob1A holds for every policy of the underlying MDP, so for every observation-based
            # one too (for p_max and p_min); Prob1E needs a policy that sees the state.
            one = _prob1_min(edges, yes, maybe)
        yes = yes | one
    return Partition.make(yes, no)


def reaching(M: sp.csr_array, yes: np.ndarray, maybe: np.ndarray) -> np.ndarray:
    """Sorted undecided states of the chain ``M`` (S, S) that reach ``yes`` through undecided
    states: transient ones, so ``I - M`` restricted to them is non-singular."""
    S = yes.size
    rows, cols = M.nonzero()
    keep = maybe[rows]
    seeds = np.flatnonzero(yes)
    if seeds.size == 0:
        return np.empty(0, np.int64)
    # reverse edges out of maybe states, plus a super source (node S) into yes
    rev = sp.csr_array((np.ones(int(keep.sum()) + seeds.size),
                        (np.concatenate([cols[keep], np.full(seeds.size, S)]),
                         np.concatenate([rows[keep], seeds]))), shape=(S + 1, S + 1))
    order = csgraph.breadth_first_order(rev, S, directed=True, return_predecessors=False)
    t = np.sort(order[order < S])
    return t[maybe[t]]
