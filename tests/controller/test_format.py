"""Controller files: a round trip keeps every array, and every defect is one ControllerError naming the field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pctl_varpomdp import load_model
from pctl_varpomdp.controller import synthesize, write_controller
from pctl_varpomdp.controller.format import ControllerError, read_controller, spec_from_json
from tests.documents import broken

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def documents(tmp_path_factory):
    """One synthesised controller file of each kind: {kind: parsed JSON}."""
    out = {}
    cases = {"var": ("paper-example.json", 'Pmax=? [ true U<=3 "Fail" ]'),
             "discrete": ("../tests/model/storm/maze_2.drn", 'Pmax=? [ !"bad" U<=4 "goal" ]'),
             "observable": ("operators/mdp.json", 'Pmin=? [ F<=3 "goal" ]')}
    for kind, (name, prop) in cases.items():
        spec = synthesize(load_model(ROOT / "specs" / name), prop, episodes=500).spec
        path = tmp_path_factory.mktemp(kind) / "c.json"
        write_controller(spec, path)
        out[kind] = (spec, json.loads(path.read_text()))
    return out


@pytest.mark.parametrize("kind", ["var", "discrete", "observable"])
def test_round_trip_keeps_every_field(documents, kind, tmp_path):
    spec, doc = documents[kind]
    if kind == "discrete":   # Storm's maze: sparse transitions, written as coordinates
        assert isinstance(doc["filter"]["transitions"], dict)
    again = spec_from_json(doc)
    assert again.kind == kind and again.horizon == spec.horizon and again.states == spec.states
    for field in ("initial_belief", "transitions", "lags", "offsets", "covs", "initial_history",
                  "observation_matrix", "enabled", "table", "fsc_actions", "fsc_edges", "fsc_fallback",
                  "fsc_family", "fsc_initial", "fsc_uniform"):
        a, b = getattr(spec, field), getattr(again, field)
        assert (a is None) == (b is None), field
        if a is not None:
            np.testing.assert_array_equal(a, b)
    for a, b in zip(spec.alphas, again.alphas):
        np.testing.assert_array_equal(a, b)
    assert again.certificate == spec.certificate




@pytest.mark.parametrize("kind, path, value, message", [
    ("var", ("format",), "something", "not a controller"),
    ("var", ("version",), 7, "version: 7"),
    ("var", ("kind",), "quantum", "kind"),
    ("var", ("horizon",), 0, "horizon"),
    ("var", ("states",), [], "states"),
    ("var", ("filter", "covs"), KeyError, "filter.covs: missing"),
    ("var", ("filter", "offsets"), [[1.0], [None]], "filter.offsets"),
    ("var", ("filter", "transitions"), [[[1.0]]], "filter.transitions: shape"),
    ("var", ("filter", "initial_belief"), [0.5, 0.6, 0.0], "not a probability distribution"),
    ("var", ("policy", "stages"), [], "policy.stages"),
    ("var", ("policy", "select"), "median", "policy.select"),
    ("var", ("certificate", "lower"), 2.0, "certificate"),
    ("discrete", ("filter", "enabled"), "yes", "filter.enabled: expected list"),
    ("discrete", ("filter", "transitions", "shape"), [1, 1, 1], "outside the shape"),
    ("discrete", ("filter", "transitions", "value"), [1.0], "as many"),
    ("discrete", ("policy", "type"), "table", "policy.type"),
    ("discrete", ("policy", "actions"), [], "policy.actions"),
    ("discrete", ("policy", "initial"), [99] * 4, "policy.initial"),
    ("discrete", ("policy", "edges"), [[0, 99, 0]], "observation indices"),
    ("discrete", ("policy", "edges"), [[0, 0, 0], [0, 0, 1]], "two moves"),
    ("discrete", ("policy", "family"), [5], "policy.family"),
    ("discrete", ("policy", "noise"), 1, "policy.noise: unknown field"),
    ("var", ("filter", "noise"), 1, "filter.noise: unknown field"),
    ("var", ("certificate", "extra_bound"), 0.5, "certificate.extra_bound: unknown field"),
    ("var", ("colour",), "red", "colour: unknown field"),
    ("var", ("policy", "stages", 0, "note"), "x", r"policy.stages\[0\].note: unknown field"),
    ("observable", ("policy", "table"), [[99] * 5] * 3, "action indices"),
])
def test_each_defect_names_its_field(documents, kind, path, value, message):
    doc = broken(documents[kind][1], path, value)
    with pytest.raises(ControllerError, match=message):
        spec_from_json(doc, "c.json")


def test_non_finite_and_non_json_files(documents, tmp_path):
    doc = json.loads(json.dumps(documents["var"][1]))
    doc["filter"]["offsets"][0][0] = float("nan")
    bad = tmp_path / "nan.json"
    bad.write_text(json.dumps(doc))          # Python writes NaN, which JSON readers may accept
    with pytest.raises(ControllerError, match="filter.offsets: holds a non-finite number"):
        read_controller(bad)
    junk = tmp_path / "junk.json"
    junk.write_text("{ not json")
    with pytest.raises(ControllerError, match="not valid JSON"):
        read_controller(junk)
    with pytest.raises(ControllerError, match="cannot read"):
        read_controller(tmp_path / "missing.json")


def test_an_order_zero_var_controller_round_trips(tmp_path):
    """Lags (S, 0, n, n) and history (0, n) are empty: JSON keeps no shape for them, the reader restores it."""
    import scipy.sparse as sp

    from pctl_varpomdp.controller import Controller
    from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp

    T = np.array([[0.5, 0.5], [0.0, 1.0]])
    model = VarPomdp(states=("a", "b"), actions=("go", "wait"), transitions=(sp.csr_array(T), sp.csr_array(np.eye(2))),
                     labels={"goal": np.array([False, True])}, initial_belief=np.array([1.0, 0.0]),
                     observations=ObservationModel(np.zeros((2, 0, 1, 1)), np.array([[0.0], [2.0]]), np.ones((2, 1, 1))))
    spec = synthesize(model, 'Pmax=? [ F<=2 "goal" ]', episodes=200).spec
    write_controller(spec, tmp_path / "c.json")
    c = Controller.load(tmp_path / "c.json")
    assert c.spec.lags.shape == (2, 0, 1, 1) and c.spec.initial_history.shape == (0, 1)
    c.reset()
    assert c.act() == "go"
    c.observe([2.0])
    assert c.belief[1] > 0.8


def test_a_version_1_file_is_still_read_and_a_newer_one_refused(documents):
    """Version 1 (alpha-vector policies only) is read as before; an unknown version names what is read."""
    doc = json.loads(json.dumps(documents["var"][1]))
    doc["version"] = 1
    assert spec_from_json(doc, "c.json").alphas
    doc["version"] = 3
    with pytest.raises(ControllerError, match="reads versions 1, 2"):
        spec_from_json(doc, "c.json")
    fsc = json.loads(json.dumps(documents["discrete"][1]))
    fsc["version"] = 1           # finite-state controllers came with version 2
    with pytest.raises(ControllerError, match="policy.type"):
        spec_from_json(fsc, "c.json")
