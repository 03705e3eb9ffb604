"""Brute-force reference for discrete-observation POMDPs: finite-horizon DP over the whole belief
tree, written independently of the engine (plain Python loops over actions, observations and
states; no shared helpers).  Exponential: for tiny models only."""

from __future__ import annotations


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
