"""Exact values of fully observable (interval) models against an independent checker.

The reference below shares no code with ``pctl_varpomdp.checking``: bounded
operators by explicit backward recursion over dense arrays, unbounded ones by
linear programming (scipy's HiGHS) after a hand-written Prob0 graph analysis,
and interval models by enumerating the vertices of every row's polytope (the
per-step adversary) and, as a one-sided check, by brute force over static
vertex models.  Everything goes through the public ``check(model, text)``.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from pctl_varpomdp.checking import check
from pctl_varpomdp.model.varpomdp import VarPomdp

TOL = 1e-9


# ------------------------------------------------------------------ models
def random_model(rng, S, A, *, density=0.4, interval=0.0, trap=False):
    """Dense random MDP (optionally with intervals on its support) and labels a, b."""
    T = np.zeros((A, S, S))
    for a in range(A):
        mask = rng.random((S, S)) < density
        mask[np.arange(S), rng.integers(0, S, S)] = True
        w = np.where(mask, rng.random((S, S)) + 0.05, 0.0)
        T[a] = w / w.sum(axis=1, keepdims=True)
    if trap:  # an end component {0, 1} that a policy may stay in forever
        T[0, 0] = 0.0
        T[0, 0, 1] = 1.0
        T[0, 1] = 0.0
        T[0, 1, 0] = 1.0
    a_lab = rng.random(S) < 0.85
    b_lab = rng.random(S) < 0.15
    b_lab[S - 1] = True
    b0 = rng.dirichlet(np.ones(S)) if rng.random() < 0.5 else np.eye(S)[0]
    lows = highs = None
    L = U = None
    if interval:
        L = np.where(T > 0, np.clip(T - interval * rng.random(T.shape), 0.0, 1.0), 0.0)
        U = np.where(T > 0, np.clip(T + interval * rng.random(T.shape), 0.0, 1.0), 0.0)
        lows = tuple(_on(L[a], T[a]) for a in range(A))
        highs = tuple(_on(U[a], T[a]) for a in range(A))
    model = VarPomdp(states=tuple(f"s{i}" for i in range(S)), actions=tuple(f"x{i}" for i in range(A)),
                     transitions=tuple(sp.csr_array(T[a]) for a in range(A)),
                     labels={"a": a_lab, "b": b_lab}, initial_belief=b0,
                     transitions_lower=lows, transitions_upper=highs)
    return model, T, a_lab, b_lab, b0, L, U


def _on(values, pattern):
    P = sp.csr_array(pattern)
    rows = np.repeat(np.arange(P.shape[0]), np.diff(P.indptr))
    return sp.csr_array((values[rows, P.indices], P.indices.copy(), P.indptr.copy()), shape=P.shape)


# --------------------------------------------------------------- reference
def bounded(T, left, right, k, maximize):
    """P_opt[left U<=k right] per state, by explicit recursion."""
    x = right.astype(float)
    for _ in range(k):
        q = T @ x  # (A, S)
        best = q.max(axis=0) if maximize else q.min(axis=0)
        x = np.where(right, 1.0, np.where(left, best, 0.0))
    return x


def never_forced(T, yes, maybe):
    """States in maybe from which SOME policy avoids reaching yes forever (Pmin = 0)."""
    forced = yes.copy()
    while True:
        # s is forced when every action has a successor already forced
        hits = np.all(np.any((T > 0) & forced[None, None, :], axis=2), axis=0)
        new = forced | (maybe & hits)
        if np.array_equal(new, forced):
            return maybe & ~forced
        forced = new


def can_reach(T, yes, maybe):
    """States from which some policy reaches yes through maybe with positive probability."""
    reach = yes.copy()
    while True:
        new = reach | (maybe & np.any((T > 0) & reach[None, None, :], axis=(0, 2)))
        if np.array_equal(new, reach):
            return reach
        reach = new


def unbounded(T, left, right, maximize):
    """P_opt[left U right] per state by linear programming."""
    A, S, _ = T.shape
    yes = right.copy()
    maybe = left & ~yes
    zero = ~(yes | maybe) | (maybe & ~can_reach(T, yes, maybe))
    if not maximize:
        zero |= never_forced(T, yes, maybe)
    free = np.flatnonzero(~yes & ~zero)
    bounds = [(1.0, 1.0) if yes[s] else (0.0, 0.0) if zero[s] else (0.0, 1.0) for s in range(S)]
    rows = []
    for a in range(A):
        for s in free:
            row = T[a, s].copy()
            row[s] -= 1.0
            rows.append(row if maximize else -row)  # max: Tx - x <= 0 (least fixpoint); min: x - Tx <= 0
    c = np.ones(S) if maximize else -np.ones(S)
    res = linprog(c, A_ub=np.array(rows) if rows else None, b_ub=np.zeros(len(rows)) if rows else None,
                  bounds=bounds, method="highs",
                  options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
    assert res.status == 0
    return res.x


def row_vertices(lo, hi):
    """Vertices of {p : lo <= p <= hi, sum p = 1} (all but one coordinate at a bound)."""
    n = lo.size
    out = []
    for free in range(n):
        others = [i for i in range(n) if i != free]
        for choice in itertools.product((0, 1), repeat=len(others)):
            p = np.empty(n)
            for i, c in zip(others, choice):
                p[i] = hi[i] if c else lo[i]
            p[free] = 1.0 - p[others].sum()
            if lo[free] - 1e-12 <= p[free] <= hi[free] + 1e-12:
                out.append(p)
    return out


def robust_bounded(T, L, U, left, right, k, maximize, nature_min):
    """Bounded until with nature choosing a vertex per state, action and step (the interval semantics)."""
    A, S, _ = T.shape
    verts = {(a, s): (np.flatnonzero(T[a, s] > 0), row_vertices(L[a, s][T[a, s] > 0], U[a, s][T[a, s] > 0]))
             for a in range(A) for s in range(S)}
    x = right.astype(float)
    for _ in range(k):
        q = np.empty((A, S))
        for (a, s), (support, vs) in verts.items():
            vals = [v @ x[support] for v in vs]
            q[a, s] = min(vals) if nature_min else max(vals)
        best = q.max(axis=0) if maximize else q.min(axis=0)
        x = np.where(right, 1.0, np.where(left, best, 0.0))
    return x


# ------------------------------------------------------------------ checks
def value(model, text):
    res = check(model, text)
    assert res.error is None, res.error
    return res


def _formulas(k):
    """(text, reference(T, a, b, maximize-of-the-query)) pairs; duality by hand where needed."""
    return [
        (f'P{{}}=? [ F<={k} "b" ]', lambda T, a, b, mx: bounded(T, np.ones_like(a), b, k, mx)),
        (f'P{{}}=? [ "a" U<={k} "b" ]', lambda T, a, b, mx: bounded(T, a, b, k, mx)),
        (f'P{{}}=? [ "a" U<{k + 1} "b" ]', lambda T, a, b, mx: bounded(T, a, b, k, mx)),
        (f'P{{}}=? [ G<={k} "a" ]', lambda T, a, b, mx: 1 - bounded(T, np.ones_like(a), ~a, k, not mx)),
        (f'P{{}}=? [ X "b" ]', lambda T, a, b, mx: (T @ b.astype(float)).max(0) if mx else (T @ b.astype(float)).min(0)),
        ('P{}=? [ F "b" ]', lambda T, a, b, mx: unbounded(T, np.ones_like(a), b, mx)),
        ('P{}=? [ "a" U "b" ]', lambda T, a, b, mx: unbounded(T, a, b, mx)),
        ('P{}=? [ G "a" ]', lambda T, a, b, mx: 1 - unbounded(T, np.ones_like(a), ~a, not mx)),
        # a W b = !((!b) U (!a & !b)),  a R b = !((!a) U (!b))
        ('P{}=? [ "a" W "b" ]', lambda T, a, b, mx: 1 - unbounded(T, ~b, ~a & ~b, not mx)),
        ('P{}=? [ "a" R "b" ]', lambda T, a, b, mx: 1 - unbounded(T, ~a, ~b, not mx)),
    ]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), S=st.integers(2, 7), A=st.integers(1, 3), k=st.integers(0, 6),
       trap=st.booleans())
def test_exact_values_match_independent_checker(seed, S, A, k, trap):
    rng = np.random.default_rng(seed)
    model, T, a, b, b0, _, _ = random_model(rng, S, A, trap=trap and S >= 3 and A >= 2)
    for text, ref in _formulas(k):
        for opt, mx in (("max", True), ("min", False)):
            res = value(model, text.format(opt))
            want = float(b0 @ ref(T, a, b, mx))
            assert res.lower == pytest.approx(want, abs=TOL), (text.format(opt), res.lower, want)
            assert res.upper == pytest.approx(want, abs=TOL), (text.format(opt), res.upper, want)
            assert res.estimate == pytest.approx(want, abs=TOL)


def test_end_components_min_and_max_by_hand():
    """s0 <-> s1 loop (action stay) or gamble (go): Pmax F goal = 1/2 from s0, Pmin = 0 (stay forever)."""
    T = np.zeros((2, 4, 4))
    T[0, 0, 1] = T[0, 1, 0] = 1.0
    T[1, 0, 2] = T[1, 0, 3] = 0.5
    T[1, 1, 2], T[1, 1, 3] = 0.3, 0.7
    T[:, 2, 2] = T[:, 3, 3] = 1.0
    m = VarPomdp(states=("s0", "s1", "goal", "sink"), actions=("stay", "go"),
                 transitions=tuple(sp.csr_array(T[i]) for i in range(2)),
                 labels={"goal": np.array([0, 0, 1, 0], bool)}, initial_belief=np.array([1.0, 0, 0, 0]))
    assert value(m, 'Pmax=? [ F "goal" ]').lower == pytest.approx(0.5, abs=TOL)
    assert value(m, 'Pmin=? [ F "goal" ]').upper == pytest.approx(0.0, abs=TOL)
    assert value(m, 'Pmax=? [ G !"goal" ]').lower == pytest.approx(1.0, abs=TOL)
    assert value(m, 'Pmin=? [ G !"goal" ]').upper == pytest.approx(0.5, abs=TOL)
    yes = np.array([0, 0, 1, 0], bool)
    np.testing.assert_allclose(unbounded(T, np.ones(4, bool), yes, True), [0.5, 0.5, 1, 0], atol=TOL)
    np.testing.assert_allclose(unbounded(T, np.ones(4, bool), yes, False), [0, 0, 1, 0], atol=TOL)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31), S=st.integers(2, 3), A=st.integers(1, 2), k=st.integers(1, 3))
def test_interval_brackets_match_vertex_adversary_and_contain_static_vertex_models(seed, S, A, k):
    rng = np.random.default_rng(seed)
    model, T, a, b, b0, L, U = random_model(rng, S, A, density=0.6, interval=0.15)
    statics = []  # every static model whose rows are vertices of their polytopes
    per_row = [[(act, s, np.flatnonzero(T[act, s] > 0), v)
                for v in row_vertices(L[act, s][T[act, s] > 0], U[act, s][T[act, s] > 0])]
               for act in range(A) for s in range(S)]
    for combo in itertools.islice(itertools.product(*per_row), 400):
        Tv = np.zeros_like(T)
        for act, s, support, v in combo:
            Tv[act, s, support] = v
        statics.append(Tv)
    for mx, opt in ((True, "max"), (False, "min")):
        for text, left in ((f'P{opt}=? [ F<={k} "b" ]', np.ones(S, bool)), (f'P{opt}=? [ "a" U<={k} "b" ]', a)):
            res = value(model, text)
            lo = float(b0 @ robust_bounded(T, L, U, left, b, k, mx, nature_min=True))
            hi = float(b0 @ robust_bounded(T, L, U, left, b, k, mx, nature_min=False))
            assert res.lower == pytest.approx(lo, abs=TOL), text
            assert res.upper == pytest.approx(hi, abs=TOL), text
            static = [float(b0 @ bounded(Tv, left, b, k, mx)) for Tv in statics]
            assert res.lower <= min(static) + TOL and max(static) <= res.upper + TOL
            assert res.lower - TOL <= float(b0 @ bounded(T, left, b, k, mx)) <= res.upper + TOL


def test_cli_json_values_of_model_files_match_independent_checker(run_cli, tmp_path):
    """End to end: a random MDP written as a sparse JSON file by hand, checked by the CLI."""
    import json

    rng = np.random.default_rng(2024)
    S, A, k = 9, 3, 5
    _, T, a, b, b0, _, _ = random_model(rng, S, A, density=0.3, trap=True)
    states = [f"q{i}" for i in range(S)]
    doc = {"format": "var-pomdp/1", "name": "rand", "states": states, "actions": ["u", "v", "w"],
           "labels": {"a": [states[i] for i in np.flatnonzero(a)], "b": [states[i] for i in np.flatnonzero(b)]},
           "transitions": {}, "initial": {"belief": {states[i]: float(b0[i]) for i in np.flatnonzero(b0)}}}
    for act, name in enumerate(doc["actions"]):
        r, c = np.nonzero(T[act])
        doc["transitions"][name] = {"rows": r.tolist(), "cols": c.tolist(), "probs": T[act][r, c].tolist()}
    # exact float sums: renormalise the belief as the file states it
    total = sum(doc["initial"]["belief"].values())
    assert abs(total - 1) < 1e-12
    path = tmp_path / "rand.json"
    path.write_text(json.dumps(doc))
    cases = []
    for text, ref in _formulas(k):
        for opt, mx in (("max", True), ("min", False)):
            cases.append((text.format(opt), float(b0 @ ref(T, a, b, mx))))
    props = "".join(f'"p{i}": {text};\n' for i, (text, _) in enumerate(cases))
    res = run_cli("check", path, props, "--json")
    assert res.returncode == 0, res.stderr
    got = {p["name"]: p for p in json.loads(res.stdout)["properties"]}
    for i, (text, want) in enumerate(cases):
        entry = got[f"p{i}"]
        assert entry["lower"] == pytest.approx(want, abs=TOL), text
        assert entry["upper"] == pytest.approx(want, abs=TOL), text
        assert entry["confidence"] == 1.0 and entry["quantity"] in ("max", "min")
