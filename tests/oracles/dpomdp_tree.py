"""Brute-force reference for discrete-observation POMDPs: finite-horizon DP over the whole belief
tree, written independently of the engine (plain Python loops over actions, observations and
states; no shared helpers).  Exponential: for tiny models only.  Plus the random model factory
the discrete-POMDP tests share."""

from __future__ import annotations

import numpy as np


def _absorbing(T, yes, no):
    A, S = len(T), len(T[0])
    out = [[list(map(float, T[a][s])) for s in range(S)] for a in range(A)]
    for a in range(A):
        for s in range(S):
            if yes[s] or no[s]:
                out[a][s] = [1.0 if t == s else 0.0 for t in range(S)]
    return out


def _legal(b, enabled):
    A = len(enabled[0])
    return [a for a in range(A) if all(enabled[s][a] for s in range(len(b)) if b[s] > 0)]


def optimal_value(T, O, enabled, b0, yes, no, horizon, maximize=True):
    """Optimum over observation-based policies of P(in yes after ``horizon`` steps), the
    observation of the initial state seen first (yes / no absorbing)."""
    T = _absorbing(T, yes, no)
    S, Z = len(b0), len(O[0])

    def value(b, t):
        if t == 0:
            return sum(b[s] for s in range(S) if yes[s])
        best = None
        for a in _legal(b, enabled):
            pred = [sum(b[s] * T[a][s][u] for s in range(S)) for u in range(S)]
            total = 0.0
            for z in range(Z):
                joint = [pred[u] * O[u][z] for u in range(S)]
                pz = sum(joint)
                if pz > 0:
                    total += pz * value([j / pz for j in joint], t - 1)
            if best is None or (total > best if maximize else total < best):
                best = total
        return best

    result = 0.0
    for z in range(Z):
        joint = [b0[s] * O[s][z] for s in range(S)]
        pz = sum(joint)
        if pz > 0:
            result += pz * value([j / pz for j in joint], horizon)
    return result


def random_pomdp(seed: int, S: int, A: int, Z: int = 3, sparse_obs: bool = True, goal_action: bool = False):
    """Random stochastic POMDP; with ``sparse_obs`` two state classes emit disjoint observation
    groups ({0, 1} and {2}) and enable different actions.  ``goal_action``: as in Storm's
    examples, the yes state has an observation of its own and one action nobody else has."""
    rng = np.random.default_rng(seed)
    mask = rng.random((A, S, S)) < 0.6
    mask[:, np.arange(S), rng.integers(0, S, S)] = True
    T = rng.dirichlet(np.ones(S), size=(A, S)) * mask
    T /= T.sum(-1, keepdims=True)
    cls = rng.integers(0, 2, S) if sparse_obs else np.zeros(S, int)
    O = rng.dirichlet(np.ones(Z), size=S)
    if sparse_obs:
        O[cls == 0, 2] = 0.0
        O[cls == 1, :2] = 0.0
        O /= O.sum(1, keepdims=True)
    rows = rng.random((2, A)) < 0.7
    rows[np.arange(2), rng.integers(0, A, 2)] = True
    enabled = rows[cls]
    b0 = rng.dirichlet(np.ones(S))
    yes = np.zeros(S, bool)
    yes[rng.integers(0, S)] = True
    no = np.zeros(S, bool)
    if S > 2 and rng.random() < 0.5:
        no[rng.choice(np.flatnonzero(~yes))] = True
    if goal_action:
        T = np.concatenate([T, np.eye(S)[None]], axis=0)
        enabled = np.concatenate([enabled & ~yes[:, None], yes[:, None]], axis=1)
        enabled[yes] = False
        enabled[yes, -1] = True
        O = np.concatenate([O * ~yes[:, None], yes[:, None].astype(float)], axis=1)
    return T, O, enabled, b0, yes, no
