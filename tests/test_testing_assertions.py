"""pctl_varpomdp.testing assertions, the pytest example of docs/testing.md, and the checker against the oracle.

The property tests draw models and formulas with the package's own strategies
and compare ``check`` with the brute-force oracle of ``tests.oracles.brute_force``
(game-tree enumeration on path semantics), so they exercise the strategies,
the assertions and the checker together.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pctl_varpomdp.checking import check
from pctl_varpomdp.logic import ast
from pctl_varpomdp.model.io import load_model
from pctl_varpomdp.testing import (
    assert_bracket_contains,
    assert_satisfied,
    assert_violated,
    pctl_formulas,
    varpomdps,
)
from tests.oracles.brute_force import blind_value, load_raw, tree_value, unbounded_value, verdict

SPECS = Path(__file__).resolve().parent.parent / "specs" / "operators"

# The example of docs/testing.md, verbatim: a user's test file next to their model "robot.json".
README_EXAMPLE = '''\
from pathlib import Path
from hypothesis import given, settings
from pctl_varpomdp import load_model
from pctl_varpomdp.testing import assert_bracket_contains, assert_satisfied, assert_violated, varpomdps

def test_robot_model():
    model = load_model(Path(__file__).with_name("robot.json"))
    assert_satisfied(model, 'P<0.5 [ F "crash" ]')    # every policy crashes with probability < 0.5
    assert_violated(model, 'P>=0.7 [ F "goal" ]')     # some policy reaches the goal with probability < 0.7

@settings(max_examples=10, deadline=None)
@given(varpomdps(num_states=(2, 4), labels=("goal",)))
def test_zero_steps_is_the_initial_mass(model):
    mass = model.initial_belief[model.label_mask("goal")].sum()
    assert_bracket_contains(model, 'Pmax=? [ F<=0 "goal" ]', mass)
'''


def test_readme_example_runs_green_as_a_user_file(tmp_path):
    """The example verbatim passes; a copy with a wrong claim fails with bracket and partition."""
    shutil.copy(SPECS / "mdp.json", tmp_path / "robot.json")
    (tmp_path / "test_robot.py").write_text(README_EXAMPLE)
    (tmp_path / "test_robot_wrong.py").write_text(README_EXAMPLE.replace("P<0.5 [", "P<0.3 ["))
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_robot.py", "test_robot_wrong.py"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert "1 failed, 3 passed" in out
    assert "FAILED test_robot_wrong.py::test_robot_model" in out
    assert "expected 'P<0.3 [ F \"crash\" ]' to be satisfied, but the verdict is violated" in out
    assert "bracket:    [0.4, 0.4]" in out
    assert "yes=[s3]" in out


# ------------------------------------------------------------- messages
def test_satisfied_returns_the_result_and_violated_explains():
    model = load_model(SPECS / "dtmc.json")
    result = assert_satisfied(model, 'P<0.4 [ F "sink" ]')
    assert result.verdict == "satisfied" and result.upper == pytest.approx(0.288628472222)
    with pytest.raises(AssertionError) as info:
        assert_violated(model, 'P<0.4 [ F "sink" ]')
    message = str(info.value)
    assert "expected 'P<0.4 [ F \"sink\" ]' to be violated, but the verdict is satisfied" in message
    assert "bracket:    [0.288628, 0.288628]" in message
    assert "confidence: 1" in message
    assert "yes=[s4]" in message and "no=[s2]" in message and "maybe=[s0, s1, s3]" in message


def test_pomdp_failure_shows_the_quantity_and_a_real_bracket():
    model = load_model(SPECS / "pomdp.json")
    assert_violated(model, 'P>=0.6 [ F<=3 "goal" ]', episodes=500)
    with pytest.raises(AssertionError) as info:
        assert_satisfied(model, 'P>=0.6 [ F<=3 "goal" ]', episodes=500)
    message = str(info.value)
    assert "minimum over policies" in message
    lower, upper = (float(x) for x in message.split("bracket:    [")[1].split("]")[0].split(","))
    raw = load_raw(SPECS / "pomdp.json")
    mdp, blind = (tree_value(raw, ("F", "goal", 3), "min", "point"), blind_value(raw, ("F", "goal", 3), "min"))
    assert mdp < blind  # a real bracket: the exact bounds differ
    assert mdp - 1e-6 <= lower < upper <= blind + 1e-6


def test_queries_need_the_bracket_assertion():
    model = load_model(SPECS / "dtmc.json")
    with pytest.raises(AssertionError, match="is a query"):
        assert_satisfied(model, 'P=? [ X "goal" ]')
    assert_bracket_contains(model, 'P=? [ X "goal" ]', 0.1375)
    with pytest.raises(AssertionError, match=r"to contain 0\.2, but it is \[0\.1375, 0\.1375\]"):
        assert_bracket_contains(model, 'P=? [ X "goal" ]', 0.2)


def test_unknown_fails_both_assertions():
    model = load_model(SPECS / "imdp.json")  # Pmax F "goal" in [0.55, 0.76]
    for assertion in (assert_satisfied, assert_violated):
        with pytest.raises(AssertionError, match="the verdict is unknown"):
            assertion(model, 'P<=0.6 [ F "goal" ]')


# ---------------------------------------------- checker against the oracle
def _expr(node) -> str:
    """Propositional AST -> the oracle's mask expression."""
    if isinstance(node, ast.Label):
        return node.name
    if isinstance(node, ast.BoolLiteral):
        return "T" if node.value else "F"
    if isinstance(node, ast.Not):
        return f"(~{_expr(node.operand)})"
    a, b = _expr(node.left), _expr(node.right)
    return {ast.And: f"({a} & {b})", ast.Or: f"({a} | {b})", ast.Implies: f"((~{a}) | {b})",
            ast.Iff: f"(~({a} ^ {b}))"}[type(node)]


def _spec(path) -> tuple:
    if isinstance(path, ast.Next):
        return ("X", _expr(path.operand))
    k = path.bound.value.value - (1 if path.bound.strict else 0)
    if isinstance(path, (ast.Eventually, ast.Globally)):
        return ("F" if isinstance(path, ast.Eventually) else "G", _expr(path.operand), k)
    kind = {ast.Until: "U", ast.WeakUntil: "W", ast.Release: "R"}[type(path)]
    return (kind, _expr(path.left), _expr(path.right), k)


def _raw(model) -> dict:
    T = model.transition_tensor
    lo = np.stack([m.toarray() for m in model.transitions_lower]) if model.is_interval else T
    hi = np.stack([m.toarray() for m in model.transitions_upper]) if model.is_interval else T
    labels = {name: np.asarray(mask) for name, mask in model.labels.items()}
    labels.setdefault("init", model.initial_belief > 0)
    return dict(S=model.num_states, A=model.num_actions, T=T, lo=lo, hi=hi, interval=model.is_interval,
                labels=labels, b0=np.asarray(model.initial_belief), observable=model.is_fully_observable)


def _optimum(formula) -> str:
    if isinstance(formula, ast.ProbQuery):
        return formula.optimum
    return "max" if formula.comparison in ("<=", "<") else "min"


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(varpomdps(num_states=(1, 3), num_actions=(1, 2), observable=True, labels=("goal", "bad")),
       pctl_formulas(("goal", "bad"), max_depth=1, bounded_only=True, max_bound=3, include_init=True))
def test_fully_observable_checks_match_the_oracle(model, formula):
    raw = _raw(model)
    spec, opt = _spec(formula.path), _optimum(formula)
    nature = ("min", "max") if model.is_interval else ("point", "point")
    lo, hi = (tree_value(raw, spec, opt, n) for n in nature)
    result = check(model, formula)
    assert result.lower == pytest.approx(lo, abs=1e-9) and result.upper == pytest.approx(hi, abs=1e-9), formula
    if isinstance(formula, ast.ProbBound):
        p = formula.threshold.value
        if min(abs(lo - p), abs(hi - p)) > 1e-9:  # ties are decided by rounding
            expected = verdict(lo, hi, formula.comparison, p)
            assert result.verdict == {True: "satisfied", False: "violated", None: "unknown"}[expected], formula


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(varpomdps(num_states=(2, 3), num_actions=2, order=1, dim=1, observable=False, interval=False,
                 identical_modes=True, point_belief=True, labels=("goal",)),
       st.sampled_from(["max", "min"]), st.integers(1, 3))
def test_uninformative_pomdp_brackets_hold_the_blind_optimum(model, optimum, k):
    """Observations carry no information: the best open-loop value is the true optimum."""
    raw = _raw(model)
    spec = ("F", "goal", k)
    truth = blind_value(raw, spec, optimum)
    mdp = tree_value(raw, spec, optimum, "point")
    path = ast.Eventually(ast.Label("goal"), ast.StepBound(False, ast.Number(k)))
    result = check(model, ast.ProbQuery(optimum, path), episodes=2000, seed=7, confidence=0.9999)
    assert result.lower - 1e-9 <= truth <= result.upper + 1e-9
    if optimum == "max":  # exact bounds: blind below, MDP above
        assert result.lower >= truth - 1e-9 and result.upper <= mdp + 1e-9
    else:
        assert result.upper <= truth + 1e-9 and result.lower >= mdp - 1e-9


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(varpomdps(num_states=(1, 3), num_actions=(1, 2), observable=True, interval=False, labels=("goal", "bad")),
       pctl_formulas(("goal", "bad"), max_depth=1, max_bound=3, include_init=True))
def test_unbounded_operators_match_policy_enumeration(model, formula):
    raw = _raw(model)
    opt = _optimum(formula)
    path = formula.path
    if isinstance(path, ast.Next) or path.bound is not None:
        expected = tree_value(raw, _spec(path), opt, "point")
    else:
        spec = _spec(dataclasses.replace(path, bound=ast.StepBound(False, ast.Number(0))))[:-1] + (None,)
        expected = unbounded_value(raw, spec, opt)
    result = check(model, formula)
    assert result.lower - 1e-6 <= expected <= result.upper + 1e-6, formula
    assert result.upper - result.lower <= 1e-6, formula
