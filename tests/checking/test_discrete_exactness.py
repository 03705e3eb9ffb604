"""Discrete-observation POMDPs through the public ``check`` API: brackets that must contain an
exactly known value (beliefs that differ below the printed digits), and brackets that must be
exact where the belief-support analysis decides the value.  Written against ``check`` only, so
they hold for any engine behind it."""

from fractions import Fraction

import numpy as np
import pytest

from pctl_varpomdp import check, model_from_dict


def _pomdp(states, actions, rows, obs, labels, b0=None, name="t"):
    """JSON model dict: ``rows[a]`` dense rows, ``obs`` state -> observation name."""
    return model_from_dict({
        "format": "var-pomdp/1", "name": name, "states": states, "actions": actions,
        "labels": labels, "transitions": rows,
        "initial": {"belief": b0 or {states[0]: 1.0}},
        "observations": {"discrete": sorted(set(obs.values())), "probs": obs}})


def _near_merge(order, eps="4e-13", actions=1):
    """``s0`` -> p1, p2 (1/2 each); p1 -> u; p2 -> u with 1 - eps, -> v with eps; u -> g, d (1/2 each);
    v -> g; u and v look alike.  The beliefs on entering u / v after p1 and after p2 agree to 12
    decimals but not exactly."""
    eps_f = float(eps)
    S = ["s0", *order, "u", "v", "g", "d"]
    ix = {s: i for i, s in enumerate(S)}

    def row(**p):
        r = [0.0] * len(S)
        for k, v in p.items():
            r[ix[k]] = v
        return r

    rows = {"s0": row(p1=0.5, p2=0.5), "p1": row(u=1.0), "p2": row(u=1.0 - eps_f, v=eps_f),
            "u": row(g=0.5, d=0.5), "v": row(g=1.0), "g": row(g=1.0), "d": row(d=1.0)}
    T = {f"a{i}": [rows[s] for s in S] for i in range(actions)}
    obs = {"s0": "o0", "p1": "z1", "p2": "z2", "u": "m", "v": "m", "g": "g", "d": "d"}
    m = _pomdp(S, list(T), T, obs, {"goal": ["g"]})
    # exact value of the file as written: 1/2 * 1/2 + 1/2 * ((1 - eps) / 2 + eps)
    e = Fraction(float(eps_f))
    exact = Fraction(1, 4) + Fraction(1, 2) * ((Fraction(1.0 - eps_f) / 2) + e)
    return m, exact


@pytest.mark.parametrize("order", [("p1", "p2"), ("p2", "p1")])
@pytest.mark.parametrize("eps", ["4e-13", "3e-13", "1e-14"])
@pytest.mark.parametrize("actions", [1, 2])
def test_beliefs_equal_to_twelve_decimals_are_not_merged(order, eps, actions):
    m, exact = _near_merge(order, eps, actions)
    for q in ("max", "min"):
        r = check(m, f'P{q}=? [ F<=3 "goal" ]')
        assert Fraction(r.lower) <= exact <= Fraction(r.upper), (q, r.lower, r.upper, float(exact))
        r = check(m, f'P{q}=? [ F "goal" ]')
        assert Fraction(r.lower) <= exact <= Fraction(r.upper), (q, r.lower, r.upper, float(exact))
    # a threshold just above the exact value holds: never "violated"
    above = float(exact) + 2e-15
    assert check(m, f'P<={above!r} [ F<=3 "goal" ]').verdict in ("satisfied", "unknown")


def _sure_avoid():
    """a: everything to g; b: s0 -> t, g (1/2 each), t and g stay.  One observation."""
    rows = {"a": [[0, 0, 1], [0, 0, 1], [0, 0, 1]], "b": [[0, 0.5, 0.5], [0, 1, 0], [0, 0, 1]]}
    return _pomdp(["s0", "t", "g"], ["a", "b"], rows, {"s0": "o", "t": "o", "g": "o"}, {"goal": ["g"]})


def test_unbounded_min_and_safety_exact_where_supports_decide():
    m = _sure_avoid()
    for text, value in (('Pmin=? [ F "goal" ]', 0.5), ('Pmax=? [ G !"goal" ]', 0.5),
                        ('Pmin=? [ F<=50 "goal" ]', 0.5), ('Pmax=? [ F "goal" ]', 1.0)):
        r = check(m, text)
        assert r.lower <= value <= r.upper and r.upper - r.lower <= 1e-6, (text, r.lower, r.upper)
    assert check(m, 'P>=0.6 [ F "goal" ]').verdict == "violated"
    assert check(m, 'P>=0.5 [ F "goal" ]').verdict in ("satisfied", "unknown")


def _geometric_escape(p_stay):
    """``go`` from s0: to a safe room with 0.625, to the goal g with 0.375; ``wait``: stay with
    ``p_stay``, else to g (so waiting forever reaches g surely).  The room and g keep their state;
    one observation.  Pmin F = 0.375, by one ``go``."""
    q = 1.0 - p_stay
    rows = {"go": [[0, 0.625, 0.375], [0, 1, 0], [0, 0, 1]],
            "wait": [[p_stay, 0, q], [0, 1, 0], [0, 0, 1]]}
    return _pomdp(["s0", "safe", "g"], ["go", "wait"], rows, {"s0": "o", "safe": "o", "g": "o"},
                  {"goal": ["g"]})


@pytest.mark.parametrize("p_stay", [0.5, 0.9, 0.99])
def test_unbounded_min_reaches_a_safe_support(p_stay):
    m = _geometric_escape(p_stay)
    r = check(m, 'Pmin=? [ F "goal" ]')
    assert r.lower <= 0.375 <= r.upper and r.upper - r.lower <= 1e-6, (r.lower, r.upper)


def _random_finite(seed):
    """A random POMDP whose every action is deterministic or a fair coin, so its belief MDP is
    small; states 0..S-1, the last one the goal."""
    rng = np.random.default_rng(seed)
    S, A = int(rng.integers(3, 6)), int(rng.integers(1, 3))
    T = np.zeros((A, S, S))
    for a in range(A):
        for s in range(S - 1):
            k = rng.choice(S, size=int(rng.integers(1, 3)), replace=False)
            T[a, s, k] = 1.0 / k.size
    T[:, S - 1, S - 1] = 1.0
    zs = rng.integers(0, 2, S)
    states = [f"s{i}" for i in range(S)]
    obs = {s: f"z{z}" for s, z in zip(states, zs)}
    return _pomdp(states, [f"a{a}" for a in range(A)], {f"a{a}": T[a].tolist() for a in range(A)}, obs,
                  {"goal": [states[-1]]}), T, zs


def _belief_mdp_value(T, zs, maximize):
    """Unbounded reachability of the last state over observation-based policies, from the point belief
    on state 0 after its observation, by value iteration on the explicitly built belief MDP (exact
    fractions; the goal's observation split off).  None when the belief MDP exceeds 200 beliefs."""
    A, S = T.shape[0], T.shape[1]
    goal = S - 1
    Tf = [[[Fraction(T[a, s, t]) for t in range(S)] for s in range(S)] for a in range(A)]
    start = tuple(Fraction(int(s == 0)) for s in range(S))
    index, beliefs, edges = {start: 0}, [start], []
    while len(edges) < len(beliefs):
        b = beliefs[len(edges)]
        per_action = []
        for a in range(A):
            pred = [sum(b[s] * Tf[a][s][t] for s in range(S)) for t in range(S)]
            out = []
            groups = {}
            for t in range(S):
                if pred[t]:
                    key = ("goal",) if t == goal else ("z", int(zs[t]))
                    groups.setdefault(key, []).append(t)
            for ts in groups.values():
                p = sum(pred[t] for t in ts)
                nb = tuple(pred[t] / p if t in ts else Fraction(0) for t in range(S))
                if nb not in index:
                    index[nb] = len(beliefs)
                    beliefs.append(nb)
                    if len(beliefs) > 200:
                        return None
                out.append((p, index[nb]))
            per_action.append(out)
        edges.append(per_action)
    target = np.array([b[goal] == 1 for b in beliefs])
    v = target.astype(float)
    P = [[[(float(p), j) for p, j in acts] for acts in e] for e in edges]
    for _ in range(20000):
        q = np.array([[sum(p * v[j] for p, j in acts) for acts in e] for e in P])
        new = np.where(target, 1.0, q.max(1) if maximize else q.min(1))
        if np.max(np.abs(new - v)) < 1e-15:
            break
        v = new
    else:
        return None
    return float(v[0])


@pytest.mark.parametrize("seed", [*range(100), 223, 275])
def test_unbounded_brackets_exact_on_small_belief_mdps(seed):
    """Coin-flip POMDPs: the belief MDP is finite and small, the value is decided by which supports
    are reached; both optima of F and G must come out within 1e-6 of value iteration on it."""
    m, T, zs = _random_finite(seed)
    for q, maximize in (("max", True), ("min", False)):
        v = _belief_mdp_value(T, zs, maximize)
        if v is None:
            continue
        r = check(m, f'P{q}=? [ F "goal" ]')
        assert r.lower - 1e-12 <= v <= r.upper + 1e-12, (q, r.lower, r.upper, v)
        assert r.upper - r.lower <= 1e-6, (q, r.lower, r.upper, v)
