"""The var-pomdp/1 format with discrete observations and enabled actions: round trips and errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pctl_varpomdp.errors import ModelError
from pctl_varpomdp.model.io import load_model, model_from_dict, model_to_dict, save_model
from tests.documents import broken

DOC = {
    "format": "var-pomdp/1",
    "name": "tiny-pomdp",
    "states": ["s0", "s1", "s2"],
    "actions": ["a", "b"],
    "labels": {"goal": ["s2"]},
    "enabled": {"s1": ["a"], "s2": ["a"]},
    "transitions": {
        "a": [[0.5, 0.5, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]],
        "b": [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
    },
    "initial": {"belief": {"s0": 1.0}},
    "observations": {"discrete": ["far", "near", "end"],
                     "probs": {"s0": "far", "s1": {"near": 0.75, "end": 0.25}, "s2": [0.0, 0.5, 0.5]}},
}


def test_loads_discrete_observations_and_enabled_actions():
    m = model_from_dict(DOC)
    assert m.is_discrete_pomdp and not m.is_fully_observable and not m.has_var_observations
    assert m.observations.names == ("far", "near", "end")
    np.testing.assert_array_equal(m.observations.matrix, [[1, 0, 0], [0, 0.75, 0.25], [0, 0.5, 0.5]])
    assert not m.observations.deterministic
    assert m.observations.observation_of.tolist() == [0, 1, 1]
    assert m.observation_enabled.tolist() == [[True, True], [True, False], [True, False]]
    assert m.enabled.tolist() == [[True, True], [True, False], [True, False]]
    assert np.diff(m.transitions[1].indptr).tolist() == [1, 0, 0]
    assert m.initial_history.shape == (0, 0)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_round_trip(tmp_path, suffix):
    m = model_from_dict(DOC)
    save_model(m, tmp_path / f"m{suffix}")
    back = load_model(tmp_path / f"m{suffix}")
    np.testing.assert_array_equal(back.enabled, m.enabled)
    np.testing.assert_array_equal(back.observations.matrix, m.observations.matrix)
    assert back.observations.names == m.observations.names
    for t, u in zip(m.transitions, back.transitions):
        assert (t != u).nnz == 0
    assert model_to_dict(back) == model_to_dict(m)




CASES = [
    (("observations", "probs", "s1", "near"), 0.5, "observations.probs.s1", "sum to 0.75"),
    (("observations", "probs", "s0"), "mid", "observations.probs.s0", "unknown observation 'mid'"),
    (("observations", "probs", "s2"), KeyError, "observations.probs", "no observation probabilities for state(s) s2"),
    (("observations", "discrete"), ["far", "far"], "observations.discrete[1]", "duplicate observation name"),
    (("enabled", "s1"), ["a", "c"], "enabled.s1[1]", "unknown action 'c'"),
    (("enabled", "s9"), ["a"], "enabled.s9", "unknown state"),
    (("enabled", "s1"), ["a", "b"], "transitions.b[1]", "row sums to 0"),
    (("enabled", "s0"), ["a"], "transitions.b[0]", "not enabled in state s0"),
    (("enabled", "s2"), ["a", "b"], "enabled.s2", "can emit the same observation 'near'"),
    (("initial", "history"), [[0.0]], "initial.history", "discrete observations have no history"),
]


@pytest.mark.parametrize("path,value,where,what", CASES, ids=[c[2] + ":" + c[3][:20] for c in CASES])
def test_errors_name_the_json_path(path, value, where, what):
    doc = broken(DOC, path, value)
    if path == ("enabled", "s2"):
        doc["transitions"]["b"][2] = [0.0, 0.0, 1.0]
    with pytest.raises(ModelError) as err:
        model_from_dict(doc)
    assert any(p == where and what in m for p, m in err.value.problems), err.value.problems


def test_var_models_must_enable_everything():
    doc = {"format": "var-pomdp/1", "states": ["s0", "s1"], "actions": ["a", "b"],
           "enabled": {"s1": ["a"]},
           "transitions": {"a": [[1.0, 0.0], [0.0, 1.0]], "b": [[1.0, 0.0], [0.0, 0.0]]},
           "initial": {"belief": {"s0": 1.0}},
           "observations": {"dim": 1, "order": 0, "modes": {s: {"lags": [], "offset": [0.0], "cov": [[1.0]]}
                                                          for s in ("s0", "s1")}}}
    with pytest.raises(ModelError, match="VAR observations must enable every action"):
        model_from_dict(doc)


def test_cli_info_reports_discrete_observations(run_cli, tmp_path):
    path = tmp_path / "m.json"
    path.write_text(json.dumps(DOC))
    proc = run_cli("info", path, "--json")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    info = json.loads(out)
    assert info["discrete_observations"] == 3 and info["disabled_pairs"] == 2
    assert info["deterministic_observations"] is False
