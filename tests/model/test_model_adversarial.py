"""Adversarial model files: values JSON accepts but a model must not (booleans as numbers,
400-digit integers, absurd nesting), each a ModelError naming the JSON path, never a traceback."""

from __future__ import annotations

import copy
import json

import pytest

from pctl_varpomdp.errors import ModelError
from pctl_varpomdp.model.io import load_model, model_from_dict
from tests.model.test_model_errors import MDP, POMDP


def _with(base, path, value):
    obj = copy.deepcopy(base)
    target = obj
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return obj


@pytest.mark.parametrize("base, path, value, where", [
    # [true, 0, 0] would otherwise load as the distribution [1, 0, 0]
    (POMDP, ("transitions", "a1", 0), [True, 0, 0], "transitions.a1[0][0]"),
    (POMDP, ("transitions", "a1", 0, 1), True, "transitions.a1[0][1]"),
    (MDP, ("transitions", "a1", "probs", 6), True, "transitions.a1.probs[6]"),
    (MDP, ("transitions", "a1", "cols", 0), False, "transitions.a1.cols[0]"),
    (POMDP, ("initial", "belief", "s0"), True, "initial.belief.s0"),
    (POMDP, ("observations", "modes", "s0", "offset", 0), False, "observations.modes.s0.offset[0]"),
    (POMDP, ("observations", "dim"), True, "observations.dim"),
])
def test_booleans_are_not_numbers(base, path, value, where):
    with pytest.raises(ModelError) as info:
        model_from_dict(_with(base, path, value))
    paths = [p for p, _ in info.value.problems]
    assert where in paths
    assert "got true" in str(info.value) or "got false" in str(info.value)


def test_boolean_row_has_one_message(tmp_path):
    f = tmp_path / "m.json"
    f.write_text(json.dumps(_with(POMDP, ("transitions", "a1", 0), [True, 0.5, 0])))
    with pytest.raises(ModelError) as info:
        load_model(f)
    assert list(info.value.problems) == [("transitions.a1[0][0]", "expected a number, got true")]


def test_many_booleans_are_capped():
    obj = _with(MDP, ("transitions", "a1", "probs"), [True] * 7)
    with pytest.raises(ModelError) as info:
        model_from_dict(_with(obj, ("transitions", "a2"), [[True] * 3, [False] * 3, [True] * 3]))
    assert len(info.value.problems) <= 12 and "more booleans" in str(info.value)


def test_state_names_true_do_not_trip_the_check(tmp_path):
    obj = copy.deepcopy(MDP)
    obj["states"] = ["true", "false", "s2"]
    obj["initial"] = {"belief": {"true": 1.0}}
    obj["labels"] = {"Fail": ["s2"], "on_lane": ["true", "false"]}
    f = tmp_path / "m.json"
    f.write_text(json.dumps(obj))
    assert load_model(f).states == ("true", "false", "s2")


@pytest.mark.parametrize("text, where", [
    (json.dumps(POMDP).replace("0.7", "1" + "0" * 400, 1), "transitions.a1[0][1]"),
    (json.dumps(POMDP)[:-1] + ', "metadata": ' + "[" * 50000 + "]" * 50000 + "}", ""),
])
def test_cli_info_rejects_absurd_numbers_and_nesting(run_cli, tmp_path, text, where):
    f = tmp_path / "m.json"
    f.write_text(text)
    res = run_cli("info", f, timeout=120)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert where in res.stderr and "error" in res.stderr
