"""Rounded DRN rows (Storm's ``output_precision=6`` writes 1/3 as 0.333333): every bracket contains
the value of the file *as written* (Storm's exact reading) and that of the renormalised rows.

Oracle: exact rational arithmetic on the decimals of the file (``fractions.Fraction``), written
here independently of the checker: bounded until by dynamic programming, unbounded until by
enumerating the memoryless deterministic policies and solving each one's linear system.  With
stormpy installed, Storm's exact engine reads the same files too."""

import itertools
import json
from fractions import Fraction

import numpy as np
import pytest

from pctl_varpomdp import check, load_model

DIGITS = 6


def _rounded_model(seed, S=4, A=2, kind="MDP"):
    """Random model whose rows are written with 6 decimals (many sums != 1).  State S-1 is the goal,
    S-2 a trap; rows as decimal strings, per (state, action)."""
    rng = np.random.default_rng(seed)
    A = 1 if kind == "DTMC" else A
    rows = {}
    for s in range(S - 2):
        for a in range(A):
            k = int(rng.integers(2, S + 1))
            succ = np.sort(rng.choice(S, size=k, replace=False))
            w = rng.choice([1, 2, 3, 6, 7], size=k)           # thirds, sevenths ...: non-terminating
            rows[s, a] = [(int(t), f"{x:.{DIGITS}f}") for t, x in zip(succ, w / w.sum())]
    for s in (S - 2, S - 1):
        for a in range(A):
            rows[s, a] = [(s, "1")]
    return rows, S, A


def _drn(rows, S, A, kind, init=(0,), goal=None):
    goal = S - 1 if goal is None else goal
    out = [f"@type: {kind}", "@parameters", "", "@reward_models", "", "@nr_states", str(S), "@nr_choices",
           str(S * A), "@model"]
    for s in range(S):
        labels = (["init"] if s in init else []) + (["goal"] if s == goal else [])
        obs = " {%d}" % s if kind == "POMDP" else ""
        out.append(f"state {s}{obs} " + " ".join(labels))
        for a in range(A):
            out.append(f"\taction a{a}")
            out.extend(f"\t\t{t} : {p}" for t, p in rows[s, a])
    return "\n".join(out) + "\n"


def _matrix(rows, S, A, normalise):
    """Exact (A, S, S) Fractions of the file's decimals (``normalise``: rows divided by their sum)."""
    P = [[[Fraction(0)] * S for _ in range(S)] for _ in range(A)]
    for (s, a), entries in rows.items():
        tot = sum(Fraction(p) for _, p in entries)
        for t, p in entries:
            P[a][s][t] = Fraction(p) / tot if normalise else Fraction(p)
    return P


def _bounded(P, S, A, k, maximize):
    v = [Fraction(int(s == S - 1)) for s in range(S)]
    for _ in range(k):
        q = [[sum(P[a][s][t] * v[t] for t in range(S)) for a in range(A)] for s in range(S)]
        v = [Fraction(1) if s == S - 1 else (max(q[s]) if maximize else min(q[s])) for s in range(S)]
    return v[0]


def _solve(M, b):
    """Exact Gaussian elimination; None when singular."""
    n = len(b)
    M = [row[:] + [b[i]] for i, row in enumerate(M)]
    for c in range(n):
        piv = next((r for r in range(c, n) if M[r][c] != 0), None)
        if piv is None:
            return None
        M[c], M[piv] = M[piv], M[c]
        for r in range(n):
            if r != c and M[r][c] != 0:
                f = M[r][c] / M[c][c]
                M[r] = [x - f * y for x, y in zip(M[r], M[c])]
    return [M[i][n] / M[i][i] for i in range(n)]


def _reach(P, S, A):
    """States that can reach the goal at all (through any action)."""
    can = {S - 1}
    while True:
        new = {s for s in range(S) if any(P[a][s][t] > 0 for a in range(A) for t in can)} | can
        if new == can:
            return can
        can = new


def _unbounded(P, S, A, maximize):
    """Optimum over memoryless deterministic policies of the least solution of x = P x (goal 1);
    None when some policy's system has no non-negative solution (weights >= 1 on a cycle)."""
    best = None
    for pol in itertools.product(range(A), repeat=S):
        Q = [P[pol[s]][s] for s in range(S)]
        can = {S - 1}
        while True:
            new = {s for s in range(S) if any(Q[s][t] > 0 for t in can)} | can
            if new == can:
                break
            can = new
        live = sorted(can - {S - 1})
        x = {S - 1: Fraction(1)}
        if live:
            M = [[(Fraction(int(i == j)) - Q[i][j]) for j in live] for i in live]
            b = [Q[i][S - 1] for i in live]
            sol = _solve(M, b)
            if sol is None or min(sol) < 0:
                return None
            x.update(zip(live, sol))
        v = x.get(0, Fraction(0))
        best = v if best is None else (max(best, v) if maximize else min(best, v))
    return best


def _contains(r, *values):
    return all(Fraction(r.lower) <= v <= Fraction(r.upper) for v in values)


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("kind", ["DTMC", "MDP", "POMDP"])
def test_bracket_contains_file_as_written_and_renormalised(tmp_path, seed, kind):
    rows, S, A = _rounded_model(seed, kind="DTMC" if kind == "POMDP" else kind)
    path = tmp_path / "m.drn"
    path.write_text(_drn(rows, S, A, kind))
    model = load_model(path)
    written, normal = _matrix(rows, S, A, False), _matrix(rows, S, A, True)
    for q, maximize in (("max", True), ("min", False)):
        for k in (1, 3):
            r = check(model, f'P{q}=? [ F<={k} "goal" ]')
            assert _contains(r, _bounded(written, S, A, k, maximize), _bounded(normal, S, A, k, maximize)), \
                (q, k, r.lower, r.upper, float(_bounded(written, S, A, k, maximize)))
        vw, vn = _unbounded(written, S, A, maximize), _unbounded(normal, S, A, maximize)
        r = check(model, f'P{q}=? [ F "goal" ]')
        if vw is not None:
            assert _contains(r, vw, vn), (q, r.lower, r.upper, float(vw), float(vn))
        # G is the complement: the same shift, mirrored
        r = check(model, f'P{"min" if maximize else "max"}=? [ G !"goal" ]')
        if vw is not None:
            assert _contains(r, 1 - vw, 1 - vn)


def _thirds(tmp_path, digits="0.333333"):
    path = tmp_path / "thirds.drn"
    path.write_text(_drn({(0, 0): [(0, digits), (1, digits), (2, digits)], (1, 0): [(1, "1")],
                          (2, 0): [(2, "1")]}, 3, 1, "DTMC", goal=1))
    return path


def test_issue_example_is_not_decided_against_storm(run_cli, tmp_path):
    """0 -> 0, goal, 2 with 0.333333 each: as written 333333/666667 < 0.4999995 < 1/2 renormalised,
    so neither verdict is certain; the note is in the result and in check's JSON."""
    path = _thirds(tmp_path)
    r = check(load_model(path), 'P<=0.4999995 [ F "goal" ]')
    assert _contains(r, Fraction(333333, 666667), Fraction(1, 2))
    assert r.verdict == "unknown"
    assert any("as written" in n for n in r.notes) and r.details["written_rows"]["choices"] == 1
    out = run_cli("check", "--json", path, 'P<=0.4999995 [ F "goal" ]')
    doc = json.loads(out.stdout)
    assert any("renormalised" in n for n in doc["model_notes"])
    assert any("as written" in n for n in doc["properties"][0]["notes"])
    table = run_cli("check", path, 'P<=0.4999995 [ F "goal" ]').stdout
    assert "model note:" in table and "as written" in table


def test_rows_a_few_millionths_short_are_read_as_written(tmp_path):
    """Four entries of 0.249999 (4e-6 short): Storm reads it, so do we; the bracket holds the
    written value 249999/750001 and the renormalised 1/3."""
    path = tmp_path / "quarters.drn"
    rows = {(0, 0): [(1, "0.249999"), (2, "0.249999"), (3, "0.249999"), (4, "0.249999")],
            (1, 0): [(1, "1")], (2, 0): [(0, "1")], (3, 0): [(3, "1")], (4, 0): [(4, "1")]}
    path.write_text(_drn(rows, 5, 1, "DTMC", goal=1))
    r = check(load_model(path), 'P=? [ F "goal" ]')
    assert _contains(r, Fraction(249999, 750001), Fraction(1, 3))


def test_rows_above_one_as_written(tmp_path):
    """0.333334 three times sums above 1: Storm's exact reading is 166667/333333 > 1/2."""
    r = check(load_model(_thirds(tmp_path, "0.333334")), 'P=? [ F "goal" ]')
    assert _contains(r, Fraction(166667, 333333), Fraction(1, 2))


@pytest.mark.parametrize("seed", range(6))
def test_against_storm_exact_reading(tmp_path, seed):
    stormpy = pytest.importorskip("stormpy")
    for kind in ("DTMC", "MDP"):
        rows, S, A = _rounded_model(100 + seed, S=5, kind=kind)
        path = tmp_path / f"{kind}.drn"
        path.write_text(_drn(rows, S, A, kind))
        storm = stormpy.build_model_from_drn[stormpy.Rational](str(path))
        model = load_model(path)
        optima = ("max", "min") if kind == "MDP" else ("",)
        for formula in (f'P{q}=? [ F{b} "goal" ]' for q in optima for b in ("", "<=2", "<=4")):
            res = stormpy.model_checking(storm, stormpy.parse_properties(formula)[0], only_initial_states=True)
            value = Fraction(str(res.get_value(0)))
            r = check(model, formula)
            assert Fraction(r.lower) <= value <= Fraction(r.upper), (kind, formula, r.lower, r.upper, float(value))


def test_value_above_one_as_written_is_said(tmp_path):
    """Rows summing above 1 on the way to a sure goal: as written the value exceeds 1 (Storm's exact
    reading 1.000002...); the bracket stays [.., 1] and a note says what it cannot show."""
    path = tmp_path / "over.drn"
    path.write_text(_drn({(0, 0): [(1, "0.500001"), (2, "0.500001")], (1, 0): [(2, "1")], (2, 0): [(2, "1")]},
                         3, 1, "DTMC", goal=2))
    r = check(load_model(path), 'P=? [ F<=3 "goal" ]')
    assert r.upper == 1.0 and any("may exceed 1" in n for n in r.notes)
