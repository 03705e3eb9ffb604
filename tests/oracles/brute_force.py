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

The test then asserts that the RESULT written in each ``.pctl`` equals the
oracle, so the files are a regression suite for ``check --expect``.
"""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path

import numpy as np
import pytest

SPECS = Path(__file__).resolve().parent.parent / "specs" / "operators"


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


# ------------------------------------------------------------ the table
# name -> (spec, optimum, comparison or None, threshold or None).  Specs:
# ("X", r), ("U"|"W"|"R", l, r, k|None), ("F"|"G", phi, k|None); k is the
# inclusive step limit (U<K is written with K-1).
K = 3
ORACLE = {
    "dtmc": {
        "next_goal": (("X", "goal"), "max", None, None),
        "next_init": (("X", "init"), "max", None, None),
        "until": (("U", "safe", "goal", None), "max", None, None),
        "until_le": (("U", "safe", "goal", K), "max", None, None),
        "until_lt": (("U", "safe", "goal", K - 1), "max", None, None),
        "until_init": (("U", "init", "bad", None), "max", None, None),
        "eventually": (("F", "goal", None), "max", None, None),
        "eventually_le": (("F", "goal", K + 1), "max", None, None),
        "eventually_or": (("F", "goal | sink", None), "max", None, None),
        "eventually_lt": (("F", "goal", K - 1), "max", None, None),
        "globally_lt": (("G", "~bad", K - 1), "max", None, None),
        "globally": (("G", "~bad", None), "max", None, None),
        "globally_le": (("G", "safe", K), "max", None, None),
        "weak": (("W", "safe", "bad", None), "max", None, None),
        "weak_le": (("W", "~bad", "goal", 2), "max", None, None),
        "release": (("R", "bad", "~goal", None), "max", None, None),
        "release_le": (("R", "bad", "~sink", K), "max", None, None),
        "pmax": (("F", "goal", 2), "max", None, None),
        "pmin": (("G", "~goal | init", 2), "min", None, None),
        "bound_le": (("F", "goal", None), "max", "<=", 0.5),
        "bound_lt": (("F", "sink", None), "max", "<", 0.4),
        "bound_ge": (("G", "~bad", K), "min", ">=", 0.5),
        "bound_gt": (("U", "init", "goal", K), "min", ">", 0.5),
    },
    "mdp": {
        "next_max": (("X", "goal | detour"), "max", None, None),
        "next_min": (("X", "road"), "min", None, None),
        "until_max": (("U", "road", "goal", None), "max", None, None),
        "until_min": (("U", "~detour", "goal", None), "min", None, None),
        "until_le_max": (("U", "road", "goal", K), "max", None, None),
        "until_lt_min": (("U", "road", "goal", K - 1), "min", None, None),
        "eventually_max": (("F", "crash", None), "max", None, None),
        "eventually_min": (("F", "crash", None), "min", None, None),
        "eventually_le_max": (("F", "goal", 4), "max", None, None),
        "globally_max": (("G", "~crash", None), "max", None, None),
        "globally_le_min": (("G", "~crash", K), "min", None, None),
        "weak_min": (("W", "road", "goal", None), "min", None, None),
        "weak_le_max": (("W", "~detour", "goal", 2), "max", None, None),
        "release_max": (("R", "goal", "~crash", None), "max", None, None),
        "release_le_min": (("R", "detour", "road", K), "min", None, None),
        "bound_le": (("F", "crash", K), "max", "<=", 0.3),
        "bound_lt": (("F", "crash", None), "max", "<", 0.5),
        "bound_ge": (("F", "goal", None), "min", ">=", 0.7),
        "bound_gt": (("G", "~crash", K), "min", ">", 0.99),
        # nested P (allowed on fully observable models): "likely" = states where every policy
        # reaches the goal with probability > 0.5
        "nested": (("X", "likely"), "min", None, None, {"likely": (("F", "goal", None), "min", ">", 0.5)}),
        "plain_query": ("Error", "ambiguous"),
    },
    "imdp": {
        "next_max": (("X", "left"), "max", None, None),
        "next_min": (("X", "fail"), "min", None, None),
        "until_max": (("U", "mid | init", "goal", None), "max", None, None),
        "until_le_min": (("U", "T", "goal", 2), "min", None, None),
        "until_lt_max": (("U", "~left", "goal", 2), "max", None, None),
        "eventually_max": (("F", "goal", None), "max", None, None),
        "eventually_le_min": (("F", "fail", 2), "min", None, None),
        "globally_max": (("G", "~fail", None), "max", None, None),
        "globally_le_min": (("G", "~fail", 2), "min", None, None),
        "weak_max": (("W", "~left", "goal", None), "max", None, None),
        "release_min": (("R", "goal", "~fail", 2), "min", None, None),
        "bound_le": (("F", "goal", None), "max", "<=", 0.5),
        "bound_lt": (("F", "goal", None), "max", "<", 0.8),
        "bound_ge": (("F", "goal", 2), "min", ">=", 0.6),
        "bound_gt": (("G", "~fail", 2), "min", ">", 0.2),
    },
    "pomdp": {
        "next_max": (("X", "goal"), "max", None, None),
        "next_min": (("X", "risk"), "min", None, None),
        "reach_max": (("F", "goal", K), "max", None, None),
        "reach_min": (("U", "~risk", "goal", K), "min", None, None),
        "avoid_max": (("G", "~goal", K), "max", None, None),
        "bound_le": (("F", "goal", K), "max", "<=", 0.95),
        "bound_ge": (("F", "goal", K), "min", ">=", 0.6),
        "unbounded_max": (("F", "goal", None), "max", None, None),
        "nested": ("Error", "nested"),
    },
}


# ------------------------------------------------- reading the .pctl files
_PROP = re.compile(r'//\s*RESULT:\s*(?P<result>[^\n]+)\n\s*"(?P<name>\w+)"\s*:', re.M)


def written_results(pctl: Path) -> dict[str, str]:
    text = pctl.read_text()
    return {m["name"]: m["result"].strip() for m in _PROP.finditer(text)}


def with_nested_labels(m: dict, nested: dict) -> dict:
    """Add labels for nested P operators, decided per state (fully observable models only)."""
    assert m["observable"]
    labels = dict(m["labels"])
    for name, (spec, optimum, comparison, threshold) in nested.items():
        mask = np.zeros(m["S"], bool)
        for s in range(m["S"]):
            point = dict(m, b0=np.eye(m["S"])[s])
            v = verdict(*bracket(point, spec, optimum), comparison, threshold)
            assert v is not None
            mask[s] = v
        labels[name] = mask
    return dict(m, labels=labels)


def oracle_result(m: dict, entry) -> tuple[float, float] | bool | str:
    if entry[0] == "Error":
        return f"Error:{entry[1]}"
    spec, optimum, comparison, threshold = entry[:4]
    if len(entry) > 4:
        m = with_nested_labels(m, entry[4])
    lo, hi = bracket(m, spec, optimum)
    if comparison is None:
        return lo, hi
    v = verdict(lo, hi, comparison, threshold)
    assert v is not None, "spec thresholds must be decided by the exact bounds"
    return v


def format_result(res) -> str:
    if isinstance(res, str):
        return res
    if isinstance(res, bool):
        return "true" if res else "false"
    lo, hi = res
    if abs(hi - lo) < 1e-12:
        return f"{lo:.12g}"
    return f"[{lo:.12g},{hi:.12g}]"


@pytest.mark.parametrize("model", sorted(ORACLE))
def test_written_results_match_the_oracle(model):
    m = load_raw(SPECS / f"{model}.json")
    written = written_results(SPECS / f"{model}.pctl")
    assert sorted(written) == sorted(ORACLE[model]), "every property needs an oracle entry"
    for name, entry in ORACLE[model].items():
        expected = oracle_result(m, entry)
        text = written[name]
        if isinstance(expected, (bool, str)):
            assert text == format_result(expected), name
        elif text.startswith("["):
            lo, hi = (float(x) for x in text.strip("[]").split(","))
            assert (lo, hi) == pytest.approx(expected, abs=1e-11), name
        else:
            assert expected[0] == pytest.approx(expected[1], abs=1e-12), name
            assert float(text) == pytest.approx(expected[0], abs=1e-11), name


def test_oracle_knows_simple_values():
    """Sanity of the oracle itself on hand-computed numbers."""
    m = load_raw(SPECS / "dtmc.json")
    # X goal from 0.75 s0 + 0.25 s1: only s1 -> s2 (0.55)
    assert bracket(m, ("X", "goal"), "max") == pytest.approx((0.1375, 0.1375))
    # F goal: x0 = 0.2 x0 + 0.5 x1 + 0.3 x3, x1 = 0.3 x1 + 0.55 + 0.1 x3, x3 = 0.4 x0 + 0.3 x3
    A = np.array([[0.8, -0.5, -0.3], [0.0, 0.7, -0.1], [-0.4, 0.0, 0.7]])
    x0, x1, _ = np.linalg.solve(A, [0.0, 0.55, 0.0])
    assert bracket(m, ("F", "goal", None), "max")[0] == pytest.approx(0.75 * x0 + 0.25 * x1)
    # bounded and unbounded agree on a long horizon (tree vs linear solve)
    assert tree_value(m, ("F", "goal", 7), "max", "point") <= 0.75 * x0 + 0.25 * x1
    assert row_vertices(np.array([0.2, 0.6, 0.0]), np.array([0.4, 0.8, 0.1])) != []


if __name__ == "__main__":  # print the RESULT lines (used to write the .pctl files)
    for model, table in ORACLE.items():
        m = load_raw(SPECS / f"{model}.json")
        print(f"== {model}")
        for name, entry in table.items():
            print(f"{name}: {format_result(oracle_result(m, entry))}")
