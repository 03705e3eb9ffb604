"""The RESULT comments of ``specs/operators/*.pctl`` against the brute-force oracle of
:mod:`tests.oracles.brute_force` (which reads the JSON files alone)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from tests.oracles.brute_force import bracket, load_raw, row_vertices, tree_value, verdict

SPECS = Path(__file__).resolve().parents[2] / "specs" / "operators"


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


if __name__ == "__main__":  # python -m tests.oracles.test_oracle_operators: print the RESULT lines
    for model, table in ORACLE.items():
        m = load_raw(SPECS / f"{model}.json")
        print(f"== {model}")
        for name, entry in table.items():
            print(f"{name}: {format_result(oracle_result(m, entry))}")
