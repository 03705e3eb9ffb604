"""Independent oracle for the operator-coverage specs in ``specs/operators/``.

Every ``// RESULT`` in ``specs/operators/*.pctl`` is recomputed here from the
JSON file alone, by brute force on path semantics, without the package's
parser, model loader or checker:

* bounded operators and ``X``: the full game tree of depth k (every history,
  every action; for interval models nature picks a vertex of each row's
  interval polytope at every node), the path formula evaluated on each
  complete path prefix as written (no dualities);
* unbounded operators on cyclic models: every memoryless deterministic policy
  (optimal for reachability and its complement), each induced chain solved
  with a dense linear system;
* POMDP brackets: the best open-loop (blind) action sequence, enumerated, and
  the fully observable game tree: ``[blind, mdp]`` for a maximum,
  ``[mdp, blind]`` for a minimum (the observations of ``pomdp.json`` carry no
  information, so blind is the true optimum, and its initial belief is a point
  mass, so QMDP equals the MDP value).

``test_oracle_operators.py`` asserts that the RESULT written in each ``.pctl``
equals the oracle, so the files are a regression suite for ``check --expect``;
other tests compare ``check`` with these functions on random models.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np


# ----------------------------------------------------------------- model data
def load_raw(path: Path) -> dict:
    obj = json.loads(path.read_text())
    states, actions = obj["states"], obj["actions"]
    S, A = len(states), len(actions)
    idx = {s: i for i, s in enumerate(states)}
    T = np.zeros((A, S, S))
    lo = np.zeros((A, S, S))
    hi = np.zeros((A, S, S))
    interval = False
    for a, name in enumerate(actions):
        tr = obj["transitions"][name]
        if isinstance(tr, dict):
            T[a, tr["rows"], tr["cols"]] = tr["probs"]
            if "lower" in tr:
                interval = True
                lo[a, tr["rows"], tr["cols"]] = tr["lower"]
                hi[a, tr["rows"], tr["cols"]] = tr["upper"]
        else:
            T[a] = np.array(tr, dtype=float)
    if not interval:
        lo, hi = T.copy(), T.copy()
    labels = {k: np.isin(np.arange(S), [idx[s] for s in v]) for k, v in obj["labels"].items()}
    b0 = np.zeros(S)
    for s, p in obj["initial"]["belief"].items():
        b0[idx[s]] = p
    labels.setdefault("init", b0 > 0)
    return dict(S=S, A=A, T=T, lo=lo, hi=hi, interval=interval, labels=labels, b0=b0,
                observable="observations" not in obj)


def row_vertices(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    """Vertices of {p : lo <= p <= hi, sum p = 1}: all coordinates but one at a bound."""
    support = np.flatnonzero(hi > 0)
    out = []
    for free in support:
        others = [j for j in support if j != free]
        for choice in itertools.product((0, 1), repeat=len(others)):
            p = np.zeros_like(lo)
            for j, c in zip(others, choice):
                p[j] = hi[j] if c else lo[j]
            p[free] = 1.0 - p.sum()
            if lo[free] - 1e-12 <= p[free] <= hi[free] + 1e-12:
                out.append(p)
    return out


# --------------------------------------------------------- path semantics
def state_set(m: dict, expr: str) -> np.ndarray:
    """A propositional formula in Python syntax over label masks: ``~crash & road``, ``T``."""
    env = {k: v for k, v in m["labels"].items()}
    env["T"] = np.ones(m["S"], bool)
    env["F"] = np.zeros(m["S"], bool)
    return np.asarray(eval(expr, {"__builtins__": {}}, env), bool)


def until_holds(path, left, right) -> bool:
    for s in path:
        if right[s]:
            return True
        if not left[s]:
            return False
    return False


def path_predicate(m: dict, spec: tuple):
    """Predicate on a finite path (tuple of states) of length k + 1, and k."""
    op = spec[0]
    if op == "X":
        right = state_set(m, spec[1])
        return (lambda p: bool(right[p[1]])), 1
    if op in ("F", "G"):
        spec = ("U", "T", spec[1], spec[2]) if op == "F" else ("G*", spec[1], spec[2])
        op = spec[0]
    if op == "G*":
        phi = state_set(m, spec[1])
        return (lambda p: all(phi[s] for s in p)), spec[2]
    left, right, k = state_set(m, spec[1]), state_set(m, spec[2]), spec[3]
    if op == "U":
        return (lambda p: until_holds(p, left, right)), k
    if op == "W":
        return (lambda p: until_holds(p, left, right) or all(left[s] for s in p)), k
    if op == "R":  # left R right  ==  !((!left) U (!right))
        return (lambda p: not until_holds(p, ~left, ~right)), k
    raise ValueError(op)


def tree_value(m: dict, spec: tuple, optimum: str, nature: str) -> float:
    """Optimum over all history-dependent policies of a bounded path formula."""
    pred, k = path_predicate(m, spec)
    pick = max if optimum == "max" else min
    npick = max if nature == "max" else min

    def node(prefix):
        if len(prefix) == k + 1:
            return float(pred(prefix))
        s = prefix[-1]
        vals = []
        for a in range(m["A"]):
            rows = row_vertices(m["lo"][a, s], m["hi"][a, s]) if m["interval"] else [m["T"][a, s]]
            succ = np.flatnonzero(np.max(rows, axis=0) > 0)
            child = np.zeros(m["S"])
            for t in succ:
                child[t] = node(prefix + (t,))
            vals.append(npick(float(r @ child) for r in rows))
        return pick(vals)

    return float(sum(m["b0"][s] * node((s,)) for s in np.flatnonzero(m["b0"])))


def blind_value(m: dict, spec: tuple, optimum: str) -> float:
    """Optimum over open-loop action sequences (point model), by enumerating every path."""
    pred, k = path_predicate(m, spec)
    best = []
    for seq in itertools.product(range(m["A"]), repeat=k):
        total = 0.0
        for path in itertools.product(range(m["S"]), repeat=k + 1):
            prob = m["b0"][path[0]]
            for t, a in enumerate(seq):
                prob *= m["T"][a, path[t], path[t + 1]]
            if prob > 0 and pred(path):
                total += prob
        best.append(total)
    return max(best) if optimum == "max" else min(best)


def until_chain(P: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Exact P(left U right) per state of a Markov chain P (S, S)."""
    S = len(P)
    # states that reach `right` through `left` states (graph search)
    reach = right.copy()
    while True:
        new = reach | (left & ((P > 0) @ reach.astype(float) > 0))
        if (new == reach).all():
            break
        reach = new
    x = np.zeros(S)
    x[right] = 1.0
    q = reach & ~right
    if q.any():
        Q = P[np.ix_(q, q)]
        rhs = P[np.ix_(q, right)].sum(axis=1)
        x[q] = np.linalg.solve(np.eye(q.sum()) - Q, rhs)
    return x


def unbounded_value(m: dict, spec: tuple, optimum: str) -> float:
    """Optimum over memoryless deterministic policies of an unbounded path formula."""
    op = spec[0]
    vals = []
    for policy in itertools.product(range(m["A"]), repeat=m["S"]):
        P = m["T"][list(policy), np.arange(m["S"])]
        if op == "U":
            x = until_chain(P, state_set(m, spec[1]), state_set(m, spec[2]))
        elif op == "F":
            x = until_chain(P, state_set(m, "T"), state_set(m, spec[1]))
        elif op == "G":  # G phi = !(true U !phi)
            x = 1 - until_chain(P, state_set(m, "T"), ~state_set(m, spec[1]))
        elif op == "W":  # l W r = !((l & !r) U (!l & !r))
            l, r = state_set(m, spec[1]), state_set(m, spec[2])
            x = 1 - until_chain(P, l & ~r, ~l & ~r)
        elif op == "R":  # l R r = !((!l) U (!r))
            l, r = state_set(m, spec[1]), state_set(m, spec[2])
            x = 1 - until_chain(P, ~l, ~r)
        else:
            raise ValueError(op)
        vals.append(float(m["b0"] @ x))
    return max(vals) if optimum == "max" else min(vals)


def is_bounded(spec: tuple) -> bool:
    return spec[0] == "X" or spec[-1] is not None


def bracket(m: dict, spec: tuple, optimum: str) -> tuple[float, float]:
    """(lower, upper) the checker must certify, per the oracle's semantics."""
    if not m["observable"] and not is_bounded(spec):
        # unbounded U on a POMDP: the lower side comes from some bounded horizon k >= 1, so it is at
        # least the best one-step blind value; the upper side is the unbounded MDP value
        assert optimum == "max" and spec[0] in ("F", "U"), spec
        return blind_value(m, spec[:-1] + (1,), optimum), unbounded_value(m, spec, optimum)
    if not m["observable"]:
        mdp = tree_value(m, spec, optimum, "point")
        blind = blind_value(m, spec, optimum)
        return (blind, mdp) if optimum == "max" else (mdp, blind)
    if m["interval"]:
        # spec models with intervals are acyclic: depth 3 makes unbounded exact
        if not is_bounded(spec):
            spec = spec[:-1] + (3,)
        return tree_value(m, spec, optimum, "min"), tree_value(m, spec, optimum, "max")
    v = tree_value(m, spec, optimum, "point") if is_bounded(spec) else unbounded_value(m, spec, optimum)
    return v, v


def verdict(lower: float, upper: float, comparison: str, p: float) -> bool | None:
    holds = {"<=": lambda x: x <= p, "<": lambda x: x < p, ">=": lambda x: x >= p, ">": lambda x: x > p}[comparison]
    if holds(lower) and holds(upper):
        return True
    if not holds(lower) and not holds(upper):
        return False
    return None
