"""pctl_varpomdp.testing strategies: generated models are valid, options are respected."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pctl_varpomdp.errors import PctlVarpomdpError
from pctl_varpomdp.logic import ast
from pctl_varpomdp.model.io import model_from_dict, model_to_dict, validate_model
from pctl_varpomdp.testing import PATH_OPERATORS, pctl_formulas, varpomdps


@settings(max_examples=60, deadline=None)
@given(varpomdps(num_states=(1, 5), num_actions=(1, 3), order=(0, 2), dim=(1, 3), labels=("goal", "bad")))
def test_models_are_valid(model):
    validate_model(model)
    assert {"goal", "bad"} <= set(model.labels)
    # dyadic probabilities: sums are exact in floating point
    assert model.initial_belief.sum() == 1.0
    tensor = model.transition_tensor
    assert (tensor.sum(axis=2) == 1.0).all()
    if model.is_interval:
        for point, lo, hi in zip(model.transitions, model.transitions_lower, model.transitions_upper):
            # the contract: same sparsity structure, explicit zeros kept
            assert np.array_equal(point.indptr, lo.indptr) and np.array_equal(point.indices, lo.indices)
            assert np.array_equal(point.indptr, hi.indptr) and np.array_equal(point.indices, hi.indices)
            assert (lo.data <= point.data).all() and (point.data <= hi.data).all()
            assert (lo.data >= 0).all() and (hi.data <= 1).all()
    if not model.is_fully_observable:
        obs = model.observations
        assert obs.covs.shape == (model.num_states, obs.dim, obs.dim)
        np.testing.assert_array_equal(obs.covs, np.swapaxes(obs.covs, 1, 2))
        assert (np.linalg.eigvalsh(obs.covs) > 0).all()
        assert model.initial_history.shape == (obs.order, obs.dim)
    # the generated model survives the file format
    again = model_from_dict(model_to_dict(model))
    np.testing.assert_array_equal(again.transition_tensor, tensor)


@settings(max_examples=25, deadline=None)
@given(varpomdps(num_states=(1, 4), num_actions=(1, 2), labels=("goal",)))
def test_tautologies_are_exact_on_generated_models(model):
    from pctl_varpomdp.testing import assert_satisfied, assert_violated

    assert_satisfied(model, 'P>=1 [ F<=3 ("goal" | !"goal") ]', episodes=200)
    assert_violated(model, 'P>0 [ G<=2 false ]', episodes=200)


@settings(max_examples=25, deadline=None)
@given(st.data())
def test_flags_are_respected(data):
    observable = data.draw(st.booleans())
    interval = data.draw(st.booleans())
    model = data.draw(varpomdps(num_states=3, num_actions=2, order=1, dim=2, observable=observable,
                                interval=interval, point_belief=True, identical_modes=True))
    assert model.num_states == 3 and model.num_actions == 2
    assert model.is_fully_observable == observable
    assert model.is_interval == interval
    assert np.count_nonzero(model.initial_belief) == 1
    if not observable:
        obs = model.observations
        assert obs.order == 1 and obs.dim == 2
        for arr in (obs.lags, obs.offsets, obs.covs):
            assert (arr == arr[:1]).all()  # identical modes: observations carry no information


@settings(max_examples=80, deadline=None)
@given(st.data())
def test_formulas_follow_the_options(data):
    ops = data.draw(st.lists(st.sampled_from(PATH_OPERATORS), min_size=1, unique=True))
    bounded = data.draw(st.booleans())
    formula = data.draw(pctl_formulas(("goal", "bad"), max_depth=2, bounded_only=bounded, operators=ops,
                                      queries=False, max_bound=3))
    assert isinstance(formula, ast.ProbBound)
    assert 0 < formula.threshold.value < 1
    path = formula.path
    kind = {ast.Next: "X", ast.Until: "U", ast.Eventually: "F", ast.Globally: "G",
            ast.WeakUntil: "W", ast.Release: "R"}[type(path)]
    assert kind in ops
    if kind != "X":
        if bounded:
            assert path.bound is not None
        if path.bound is not None:
            k = path.bound.value.value
            assert (1 if path.bound.strict else 0) <= k <= 3

    def atoms(node):
        if isinstance(node, ast.Label):
            yield node.name
        for child in ("operand", "left", "right"):
            if hasattr(node, child):
                yield from atoms(getattr(node, child))

    assert set(atoms(path)) <= {"goal", "bad"}


@settings(max_examples=50, deadline=None)
@given(pctl_formulas(("goal", "init"), max_depth=2, plain_query=True))
def test_formulas_print_and_parse_back(formula):
    from pctl_varpomdp.logic import parse

    assert parse(str(formula)) == formula


def test_bad_arguments_are_clear():
    with pytest.raises(PctlVarpomdpError, match="num_states"):
        varpomdps(num_states=0)
    with pytest.raises(PctlVarpomdpError, match="observable"):
        varpomdps(observable="yes")
    with pytest.raises(PctlVarpomdpError, match="operators"):
        pctl_formulas(("goal",), operators=("Z",))
    with pytest.raises(PctlVarpomdpError, match="labels"):
        pctl_formulas(())


def test_assertions_work_without_hypothesis_and_strategies_say_how_to_install():
    import subprocess
    import sys
    import textwrap
    from pathlib import Path

    dtmc = Path(__file__).resolve().parent.parent / "specs" / "operators" / "dtmc.json"
    code = textwrap.dedent(
        f"""
        import sys
        sys.modules["hypothesis"] = None  # simulate hypothesis not being installed
        from pctl_varpomdp.errors import OptionalDependencyError
        from pctl_varpomdp.model.io import load_model
        from pctl_varpomdp.testing import assert_satisfied, varpomdps
        assert_satisfied(load_model({str(dtmc)!r}), 'P<0.4 [ F "sink" ]')
        try:
            varpomdps()
        except OptionalDependencyError as err:
            print(err)
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "pip install 'pctl_varpomdp[test]'" in proc.stdout
