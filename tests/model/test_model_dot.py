"""DOT export (pctl_varpomdp.model.dot): structure, numbers, quoting, CLI wiring."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings

from pctl_varpomdp.model import VarPomdp
from pctl_varpomdp.model.dot import to_dot, to_graph
from pctl_varpomdp.model.io import load_model
from pctl_varpomdp.testing import varpomdps

SPECS = Path(__file__).resolve().parents[2] / "specs"
EDGE = re.compile(r'^  "(?P<u>(?:[^"\\]|\\.)*)" -> "(?P<v>(?:[^"\\]|\\.)*)" \[label="(?P<label>[^"]*)"', re.M)


def edges(text: str) -> list[tuple[str, str, str]]:
    return [(m["u"], m["v"], m["label"]) for m in EDGE.finditer(text) if not m["u"].startswith("_")]


def test_interval_model_edges_show_point_and_interval():
    model = load_model(SPECS / "paper-example-mdp.json")
    text = to_dot(model)
    assert text.startswith('digraph "paper-example-mdp" {') and text.rstrip().endswith("}")
    found = edges(text)
    # 7 nonzero entries per action (s2 absorbing)
    assert len(found) == 14
    assert ("s0", "s1", "a1: 0.7 [0.65, 0.75]") in found
    assert ("s1", "s2", "a2: 0.1") in found  # a2 has no interval beyond its point value
    assert ("s2", "s2", "a1: 1 [0.95, 1]") in found
    assert '"s2" [label="s2\\n{Fail}"]' in text
    assert '"__init__" -> "s0";' in text  # point mass: unlabelled initial arrow
    assert "interval" in text.splitlines()[1]


def test_spread_initial_belief_and_merged_actions():
    model = load_model(SPECS / "operators" / "mdp.json")
    merged = to_dot(model, merge_actions=True)
    pairs = edges(merged)
    # one edge per state pair that any action connects
    tensor = model.transition_tensor
    assert len(pairs) == int((tensor.max(axis=0) > 0).sum())
    assert ("s0", "s1", "fast: 0.6") in pairs
    assert ("s0", "s0", "safe: 0.5\\nfast: 0.3") in pairs
    dtmc = to_dot(load_model(SPECS / "operators" / "dtmc.json"))
    assert '"__init__" -> "s0" [label="0.75"];' in dtmc
    assert '"__init__" -> "s1" [label="0.25"];' in dtmc
    assert '"s1" [label="s1\\n{safe}", peripheries=2];' in dtmc


@settings(max_examples=40, deadline=None)
@given(varpomdps(num_states=(1, 5), num_actions=(1, 3), labels=("goal", "bad")))
def test_graph_carries_every_stored_probability(model):
    graph = to_graph(model)
    assert list(graph.nodes) == list(model.states)
    tensor = model.transition_tensor
    upper = np.stack([u.toarray() for u in model.transitions_upper]) if model.is_interval else tensor
    assert graph.number_of_edges() == int(((tensor > 0) | (upper > 0)).sum())
    out = np.zeros((model.num_actions, model.num_states))
    for u, _, key, data in graph.edges(keys=True, data=True):
        out[model.actions.index(key), model.state_index(u)] += data["prob"]
        if model.is_interval:
            assert data["lower"] <= data["prob"] <= data["upper"]
    np.testing.assert_allclose(out, 1.0, atol=1e-12)
    for s, data in graph.nodes(data=True):
        i = model.state_index(s)
        assert set(data["labels"]) == {n for n, m in model.labels.items() if m[i]}
    text = to_dot(model)
    assert text == to_dot(model)  # deterministic
    assert len(edges(text)) == graph.number_of_edges()


def test_names_are_quoted():
    import scipy.sparse as sp

    model = VarPomdp(
        states=('say "hi"', "back\\slash", "__init__"),
        actions=("go",),
        transitions=(sp.csr_array(np.eye(3)[[1, 2, 0]]),),
        labels={"odd \"label\"": np.array([True, False, False])},
        initial_belief=np.array([0.0, 0.0, 1.0]),
        name="q",
    )
    text = to_dot(model)
    assert '"say \\"hi\\"" -> "back\\\\slash"' in text
    # the initial-belief point node does not collide with a state called __init__
    assert '"___init__" -> "__init__";' in text
    assert '"say \\"hi\\"" [label="say \\"hi\\"\\n{odd \\"label\\"}"]' in text


def test_cli_info_dot(run_cli, tmp_path):
    out = tmp_path / "model.dot"
    proc = run_cli("info", SPECS / "operators" / "imdp.json", "--dot", out)
    assert proc.returncode == 0, proc.stderr
    text = out.read_text()
    assert text == to_dot(load_model(SPECS / "operators" / "imdp.json"))
    assert '"s0" -> "fail" [label="b: 0 [0, 0.1]"' in text  # explicit zero with a positive upper bound


def test_huge_models_are_refused_with_a_clear_message():
    from pctl_varpomdp.errors import PctlVarpomdpError

    model = load_model(SPECS / "operators" / "mdp.json")
    with pytest.raises(PctlVarpomdpError, match=r"has 20 transitions, more than max_edges=10"):
        to_dot(model, max_edges=10)
    assert to_dot(model, max_edges=None) == to_dot(model)
