"""Graph precomputations that are sound for observation-based policies, and the MDP upper value.

A state may be moved into ``no`` / ``yes`` only if that changes the value of *no* policy.
For the observation-based policies of a POMDP that leaves exactly the universal ones:

* :func:`prob0_all` (PRISM's Prob0A): no action sequence at all reaches ``yes`` through
  ``maybe`` (within ``horizon`` steps).  Then every policy, however informed, has probability
  0 from there: sound for ``Pmax`` and ``Pmin``, bounded and unbounded.
* :func:`prob1_all` (Prob1A): every policy of the fully observable MDP reaches ``yes`` almost
  surely, in particular every observation-based one.  Sound for unbounded until only (a
  bounded horizon may run out first).

The existential ones are *not* sound here and are not used: Prob1E (some state-based policy
reaches yes surely) and Prob0E (some state-based policy avoids it) may need to know the state.
Their observation-based counterparts live on belief supports, not states (:mod:`.support`).

:func:`mdp_reach_upper` is the fully observable maximum of unbounded reachability, an upper
bound on every POMDP value by convexity, computed from above with end-component deflation: value
iteration from above alone converges to the *greatest* fixed point, which is 1 on any end
component inside ``maybe`` (a maze agent bumping into a wall forever); deflation caps each
end component at its best exit, which every policy that reaches ``yes`` from it must use.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components


def _support(T: np.ndarray, enabled: np.ndarray) -> np.ndarray:
    """(A, S, S) bool edges of enabled state-action pairs."""
    return (T > 0) & enabled.T[:, :, None]


def prob0_all(T: np.ndarray, enabled: np.ndarray, yes: np.ndarray, no: np.ndarray,
              horizon: int | None = None) -> np.ndarray:
    """(S,) states (outside ``yes``) from which no enabled action sequence reaches ``yes``
    while staying outside ``no`` (within ``horizon`` steps; None: ever)."""
    edge = _support(T, enabled).any(0)                             # (S, S)
    reach = yes.copy()
    depth = 0
    while horizon is None or depth < horizon:
        new = ~reach & ~no & edge[:, reach].any(1)
        if not new.any():
            break
        reach |= new
        depth += 1
    return ~reach


def prob0_exists(T: np.ndarray, enabled: np.ndarray, yes: np.ndarray, no: np.ndarray) -> np.ndarray:
    """(S,) states from which *some* state-based policy avoids ``yes`` forever (Prob0E).

    Greatest fixed point of "outside yes and some enabled action keeps every successor inside";
    used only as a building block of :func:`prob1_all` (not sound as a POMDP ``no`` set)."""
    sup = _support(T, enabled)
    keep = ~yes
    while True:
        ok = ~(sup & ~keep[None, None, :]).any(-1)                 # (A, S): action stays inside
        new = keep & (ok & enabled.T).any(0)
        new |= keep & no
        if (new == keep).all():
            return keep
        keep = new


def prob1_all(T: np.ndarray, enabled: np.ndarray, yes: np.ndarray, no: np.ndarray) -> np.ndarray:
    """(S,) states from which every policy reaches ``yes`` almost surely (Prob1A, unbounded).

    The complement of the states that can reach, with positive probability and avoiding yes,
    a state from which yes can be avoided forever."""
    avoid = prob0_exists(T, enabled, yes, no)
    edge = _support(T, enabled).any(0)
    bad = avoid.copy()
    while True:
        new = bad | (~yes & edge[:, bad].any(1))
        if (new == bad).all():
            return ~bad
        bad = new


def end_components(T: np.ndarray, enabled: np.ndarray, states: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Maximal end components of the sub-MDP on ``states``.

    Returns ``label`` (S,) int (-1 outside every end component) and ``inside`` (A, S) bool: the
    enabled pairs whose successors all stay in their state's end component."""
    S = T.shape[1]
    sup = _support(T, enabled)
    inside = enabled.T & states[None, :]
    label = np.full(S, -1)
    while True:
        cand = inside.any(0)
        inside &= ~(sup & ~cand[None, None, :]).any(-1)
        cand = inside.any(0)
        graph = csr_matrix((sup & inside[:, :, None]).any(0) & cand[:, None] & cand[None, :])
        _, comp = connected_components(graph, directed=True, connection="strong")
        label = np.where(cand, comp, -1)
        same = label[None, :] == label[:, None]                     # (S, S)
        stay = ~(sup & ~same[None, :, :]).any(-1)
        new = inside & stay & cand[None, :]
        if (new == inside).all():
            break
        inside = new
    return label, inside


def mdp_reach_upper(T: np.ndarray, enabled: np.ndarray, yes: np.ndarray, no: np.ndarray,
                    tol: float = 1e-12, max_iter: int = 100_000) -> np.ndarray:
    """(S,) upper bound on the fully observable max probability of reaching ``yes`` avoiding ``no``.

    Every iterate is sound (monotone operator from an upper bound, deflation caps each end
    component at its best exit); the loop stops when an iteration changes nothing by ``tol``."""
    maybe = ~(yes | no)
    u = np.where(no, 0.0, 1.0)
    label, inside = end_components(T, enabled, maybe)
    exits = enabled.T & ~inside & (label >= 0)[None, :]               # (A, S) pairs leaving their EC
    ncomp = int(label.max()) + 1 if (label >= 0).any() else 0
    live = enabled.T
    for _ in range(max_iter):
        q = np.einsum("ast,t->as", T, u)
        new = np.where(live, q, -np.inf).max(0)
        if ncomp:
            ex = np.where(exits, q, -np.inf).max(0)                    # best exit per state
            best = np.full(ncomp, 0.0)
            np.maximum.at(best, label[label >= 0], np.maximum(ex[label >= 0], 0.0))
            cap = np.where(label >= 0, best[np.maximum(label, 0)], np.inf)
            new = np.minimum(new, cap)
        new = np.where(yes, 1.0, np.where(no, 0.0, np.minimum(new, u)))
        if np.max(u - new) <= tol:
            return new
        u = new
    return u
