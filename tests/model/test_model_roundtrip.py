"""Model files: round trips (dict / JSON / npz), the shipped examples, in-memory validation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from pctl_varpomdp.errors import ModelError
from pctl_varpomdp.model import ObservationModel, VarPomdp
from pctl_varpomdp.model.io import load_model, model_from_dict, model_to_dict, save_model, validate_model

SPECS = Path(__file__).resolve().parents[2] / "specs"


def random_model(rng: np.random.Generator, *, num_states: int, num_actions: int, interval: bool,
                 obs: tuple[int, int] | None, explicit_zeros: bool) -> VarPomdp:
    """A valid random model; ``obs`` = (order, dim) or None; explicit zeros kept in the pattern."""
    S = num_states
    point, lower, upper = [], [], []
    for _ in range(num_actions):
        mask = rng.random((S, S)) < 0.5
        mask[np.arange(S), rng.integers(0, S, S)] = True  # every row has a successor
        weights = rng.random((S, S)) * mask
        probs = weights / weights.sum(axis=1, keepdims=True)
        pattern = mask | ((rng.random((S, S)) < 0.3) if explicit_zeros else False)
        rows, cols = np.nonzero(pattern)
        data = probs[rows, cols]
        m = sp.csr_array((data, cols, np.r_[0, np.cumsum(pattern.sum(axis=1))]), shape=(S, S))
        point.append(m)
        if interval:
            low = data * rng.uniform(0.5, 1.0, data.size)
            upp = np.minimum(1.0, data + rng.uniform(0.0, 0.2, data.size))
            lower.append(sp.csr_array((low, m.indices, m.indptr), shape=(S, S)))
            upper.append(sp.csr_array((upp, m.indices, m.indptr), shape=(S, S)))
    states = tuple(f"s{i}" for i in range(S))
    labels = {f"L{j}": rng.random(S) < 0.5 for j in range(rng.integers(0, 3, endpoint=True))}
    belief = rng.dirichlet(np.ones(S)) * (rng.random(S) < 0.7)
    belief = belief / belief.sum() if belief.sum() > 0 else np.eye(S)[0]
    observations = history = None
    if obs is not None:
        r, n = obs
        b = rng.normal(size=(S, n, n))
        observations = ObservationModel(lags=rng.normal(scale=0.3, size=(S, r, n, n)),
                                        offsets=rng.normal(size=(S, n)),
                                        covs=b @ np.swapaxes(b, 1, 2) + 0.1 * np.eye(n))
        history = rng.normal(size=(r, n))
    return VarPomdp(states=states, actions=tuple(f"act{i}" for i in range(num_actions)),
                    transitions=tuple(point), labels=labels, initial_belief=belief,
                    observations=observations, initial_history=history,
                    transitions_lower=tuple(lower) if interval else None,
                    transitions_upper=tuple(upper) if interval else None,
                    name=f"m{int(rng.integers(100))}", delta=0.05 if interval else None,
                    metadata={"seed": 3, "nested": {"values": [1.5, "x", None]}})


def assert_same_model(a: VarPomdp, b: VarPomdp, *, same_pattern: bool = True) -> None:
    assert a.states == b.states and a.actions == b.actions
    assert a.name == b.name and a.delta == b.delta and dict(a.metadata) == dict(b.metadata)
    assert list(a.labels) == list(b.labels)
    for k in a.labels:
        np.testing.assert_array_equal(a.labels[k], b.labels[k])
    np.testing.assert_array_equal(a.initial_belief, b.initial_belief)
    assert a.is_interval == b.is_interval and a.is_fully_observable == b.is_fully_observable
    groups = [(a.transitions, b.transitions)]
    if a.is_interval:
        groups += [(a.transitions_lower, b.transitions_lower), (a.transitions_upper, b.transitions_upper)]
    for ta, tb in groups:
        for x, y in zip(ta, tb, strict=True):
            if same_pattern:
                np.testing.assert_array_equal(x.indptr, y.indptr)
                np.testing.assert_array_equal(x.indices, y.indices)
                np.testing.assert_array_equal(x.data, y.data)  # exact: floats are written as repr
            else:
                np.testing.assert_array_equal(x.toarray(), y.toarray())
    if b.is_interval:  # the contract other modules rely on
        for p, lo, up in zip(b.transitions, b.transitions_lower, b.transitions_upper):
            for m in (lo, up):
                np.testing.assert_array_equal(m.indptr, p.indptr)
                np.testing.assert_array_equal(m.indices, p.indices)
    if a.observations is not None:
        for attr in ("lags", "offsets", "covs"):
            np.testing.assert_array_equal(getattr(a.observations, attr), getattr(b.observations, attr))
    np.testing.assert_array_equal(a.initial_history, b.initial_history)


model_args = st.fixed_dictionaries({
    "seed": st.integers(0, 2**32 - 1),
    "num_states": st.integers(1, 7),
    "num_actions": st.integers(1, 3),
    "interval": st.booleans(),
    "obs": st.sampled_from([None, (0, 1), (1, 2), (2, 1), (1, 3)]),
    "explicit_zeros": st.booleans(),
})


def make(args: dict) -> VarPomdp:
    args = dict(args)
    return random_model(np.random.default_rng(args.pop("seed")), **args)


@settings(max_examples=60, deadline=None)
@given(model_args)
def test_dict_round_trip_is_exact(args):
    model = make(args)
    validate_model(model)
    obj = model_to_dict(model)
    back = model_from_dict(json.loads(json.dumps(obj)))
    assert_same_model(model, back)
    # Forced dense and sparse layouts give the same values (dense drops explicit zeros).
    for dense in (True, False):
        again = model_from_dict(json.loads(json.dumps(model_to_dict(model, dense=dense))))
        assert_same_model(model, again, same_pattern=not (dense and args["explicit_zeros"]))


@settings(max_examples=25, deadline=None)
@given(model_args)
def test_file_round_trips(tmp_path_factory, args):
    model = make(args)
    tmp = tmp_path_factory.mktemp("rt")
    for name in ("m.json", "m.npz"):
        save_model(model, tmp / name)
        assert_same_model(model, load_model(tmp / name))
    save_model(model, tmp / "c.npz", compress=True)
    assert_same_model(model, load_model(tmp / "c.npz"))


@settings(max_examples=25, deadline=None)
@given(model_args)
def test_numbers_rounded_to_12_digits_still_load(args):
    """Rounded probabilities (as a writer with ~12 digits produces) pass the 1e-9 row-sum tolerance."""
    model = make(args)
    text = json.dumps(model_to_dict(model, dense=False))
    rounded = json.loads(text, parse_float=lambda s: float(f"{float(s):.12g}"))
    back = model_from_dict(rounded)
    for x, y in zip(model.transitions, back.transitions):
        np.testing.assert_allclose(x.toarray(), y.toarray(), atol=1e-11)


def test_paper_example_contents():
    raw = json.loads((SPECS / "paper-example.json").read_text())
    model = load_model(SPECS / "paper-example.json")
    assert model.states == ("s0", "s1", "s2") and model.actions == ("a1", "a2")
    np.testing.assert_allclose(model.transition_tensor, [
        [[0.2, 0.7, 0.1], [0.2, 0.5, 0.3], [0.0, 0.0, 1.0]],
        [[0.3, 0.5, 0.2], [0.25, 0.65, 0.1], [0.0, 0.0, 1.0]],
    ])
    assert model.num_transitions == 14  # zeros of the dense rows are not stored
    np.testing.assert_array_equal(model.labels["Fail"], [False, False, True])
    np.testing.assert_array_equal(model.initial_belief, [1.0, 0.0, 0.0])
    assert not model.is_fully_observable and not model.is_interval
    obs, section = model.observations, raw["observations"]
    assert (obs.dim, obs.order) == (section["dim"], section["order"])
    for i, s in enumerate(model.states):
        np.testing.assert_array_equal(obs.covs[i], section["modes"][s]["cov"])
        np.testing.assert_array_equal(obs.offsets[i], section["modes"][s]["offset"])
        np.testing.assert_array_equal(obs.lags[i].reshape(obs.order, obs.dim, obs.dim),
                                      np.reshape(section["modes"][s]["lags"], (obs.order, obs.dim, obs.dim)))
    np.testing.assert_array_equal(model.initial_history, raw["initial"].get("history", np.zeros((obs.order, obs.dim))))
    validate_model(model)


def test_paper_example_mdp_contents():
    model = load_model(SPECS / "paper-example-mdp.json")
    assert model.is_fully_observable and model.is_interval and model.name == "paper-example-mdp"
    assert model.initial_history.shape == (0, 0)
    lo, up = model.transitions_lower[0].toarray(), model.transitions_upper[0].toarray()
    np.testing.assert_allclose(lo, [[0.15, 0.65, 0.05], [0.15, 0.45, 0.25], [0.0, 0.0, 0.95]])
    np.testing.assert_allclose(up, [[0.25, 0.75, 0.15], [0.25, 0.55, 0.35], [0.0, 0.0, 1.0]])
    # a2 is given without bounds: it is exact, lower = upper = point on the same pattern.
    for bound in (model.transitions_lower[1], model.transitions_upper[1]):
        np.testing.assert_array_equal(bound.data, model.transitions[1].data)
        np.testing.assert_array_equal(bound.indices, model.transitions[1].indices)
    np.testing.assert_allclose(model.transition_tensor[1], [[0.3, 0.5, 0.2], [0.25, 0.65, 0.1], [0, 0, 1]])


def test_sparse_form_keeps_explicit_zeros_and_unsorted_input():
    obj = {
        "format": "var-pomdp/1", "states": ["a", "b"], "actions": ["go"],
        "transitions": {"go": {"rows": [1, 0, 0, 1], "cols": [1, 1, 0, 0], "probs": [1.0, 0.0, 1.0, 0.0],
                               "lower": [0.9, 0.0, 0.8, 0.0], "upper": [1.0, 0.2, 1.0, 0.1]}},
        "initial": {"belief": {"a": 1}},
    }
    model = model_from_dict(obj)
    t = model.transitions[0]
    assert t.nnz == 4
    np.testing.assert_array_equal(t.indptr, [0, 2, 4])
    np.testing.assert_array_equal(t.indices, [0, 1, 0, 1])
    np.testing.assert_array_equal(t.data, [1.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(model.transitions_upper[0].data, [1.0, 0.2, 0.1, 1.0])
    assert model.labels == {} and model.name == "" and model.delta is None


def test_dense_interval_pattern_is_union_of_nonzeros():
    obj = {
        "format": "var-pomdp/1", "states": ["a", "b"], "actions": ["go"],
        "transitions": {"go": {"probs": [[1.0, 0.0], [0.0, 1.0]], "lower": [[0.9, 0.0], [0.0, 0.8]],
                               "upper": [[1.0, 0.1], [0.0, 1.0]]}},
        "initial": {"belief": [0.5, 0.5]},
    }
    model = model_from_dict(obj)
    t = model.transitions[0]
    np.testing.assert_array_equal(t.indices, [0, 1, 1])  # (0,1) kept: its upper bound is 0.1
    np.testing.assert_array_equal(model.transitions_upper[0].data, [1.0, 0.1, 1.0])
    np.testing.assert_array_equal(model.initial_belief, [0.5, 0.5])


def test_order_zero_observations():
    obj = json.loads((SPECS / "paper-example-mdp.json").read_text())
    obj["observations"] = {"dim": 1, "order": 0, "modes": {
        s: {"lags": [], "offset": [float(i)], "cov": [[1.0]]} for i, s in enumerate(obj["states"])}}
    model = model_from_dict(obj)
    assert model.observations.lags.shape == (3, 0, 1, 1) and model.initial_history.shape == (0, 1)
    assert_same_model(model, model_from_dict(json.loads(json.dumps(model_to_dict(model)))))


def test_written_json_is_readable_and_small_models_are_dense(tmp_path):
    model = load_model(SPECS / "paper-example.json")
    save_model(model, tmp_path / "out.json")
    obj = json.loads((tmp_path / "out.json").read_text())
    assert obj["format"] == "var-pomdp/1"
    assert obj["transitions"]["a1"][0] == [0.2, 0.7, 0.1]


# -- in-memory validation ------------------------------------------------------

def _mdp(**overrides) -> VarPomdp:
    kw = dict(states=("x", "y"), actions=("a",),
              transitions=(sp.csr_array(np.array([[0.5, 0.5], [0.0, 1.0]])),),
              labels={"goal": np.array([False, True])}, initial_belief=np.array([1.0, 0.0]))
    kw.update(overrides)
    return VarPomdp(**kw)


@pytest.mark.parametrize("overrides, path, text", [
    (dict(transitions=(sp.csr_array(np.array([[0.5, 0.4], [0.0, 1.0]])),)), "transitions.a[0]", "row sums to 0.9"),
    (dict(transitions=(sp.csr_array(np.array([[1.5, -0.5], [0.0, 1.0]])),)), "transitions.a[0][1]",
     "negative probability"),
    (dict(transitions=(sp.csr_array(np.ones((3, 3)) / 3),)), "transitions[0]", "expected 2×2"),
    (dict(initial_belief=np.array([0.7, 0.2])), "initial.belief", "sums to 0.9"),
    (dict(labels={"goal": np.array([True, False, True])}), "labels.goal", "shape (2,)"),
    (dict(states=("x", "x")), "states[1]", "duplicate state name"),
    (dict(delta=2.0), "delta", "(0, 1)"),
    (dict(metadata={"a": object()}), "metadata", "not JSON-serialisable"),
    (dict(transitions_lower=(sp.csr_array(np.array([[0.4, 0.4], [0.0, 0.9]])),),
          transitions_upper=(sp.csr_array(np.array([[0.6, 0.6], [0.1, 1.0]])),)),
     "transitions_upper[0]", "same indptr/indices"),
])
def test_validate_model_in_memory(overrides, path, text):
    with pytest.raises(ModelError) as info:
        validate_model(_mdp(**overrides))
    assert any(p == path and text in m for p, m in info.value.problems), info.value.problems
    assert path in str(info.value)


def test_validate_model_interval_and_observations():
    t = sp.csr_array(np.array([[0.5, 0.5], [0.0, 1.0]]))
    low = sp.csr_array((np.array([0.6, 0.4, 0.9]), t.indices, t.indptr), shape=(2, 2))
    upp = sp.csr_array((np.array([0.7, 0.6, 1.0]), t.indices, t.indptr), shape=(2, 2))
    with pytest.raises(ModelError) as info:
        validate_model(_mdp(transitions_lower=(low,), transitions_upper=(upp,)))
    assert ("transitions.a[0][0]", "point estimate 0.5 outside its interval [0.6, 0.7]") in info.value.problems
    obs = ObservationModel(lags=np.zeros((2, 1, 1, 1)), offsets=np.array([[0.0], [np.nan]]),
                           covs=np.ones((2, 1, 1)))
    with pytest.raises(ModelError) as info:
        validate_model(_mdp(observations=obs))
    assert any(p == "observations.modes.y.offset" for p, _ in info.value.problems)
    validate_model(_mdp())  # the base model is valid


def test_save_model_refuses_invalid_model_and_bad_suffix(tmp_path):
    with pytest.raises(ModelError, match=r"transitions\.a\[0\]"):
        save_model(_mdp(transitions=(sp.csr_array(np.array([[0.5, 0.4], [0.0, 1.0]])),)), tmp_path / "m.json")
    assert not (tmp_path / "m.json").exists()
    with pytest.raises(ModelError, match="use .json, .npz or .drn"):
        save_model(_mdp(), tmp_path / "m.yaml")


def test_labels_no_state_carries_survive_json_drn_json(tmp_path):
    """DRN names labels on the states that carry them; the writer keeps the others in a comment
    line that the reader reads back (Storm and other readers skip it)."""
    from pctl_varpomdp import check, model_from_dict

    m = model_from_dict({"format": "var-pomdp/1", "states": ["s0", "s1"], "actions": ["a"],
                         "labels": {"never": [], "not ever": [], "goal": ["s1"]},
                         "transitions": {"a": [[0.5, 0.5], [0.0, 1.0]]}, "initial": {"belief": {"s0": 1.0}}})
    save_model(m, tmp_path / "m.drn")
    back = load_model(tmp_path / "m.drn")
    save_model(back, tmp_path / "back.json")
    again = load_model(tmp_path / "back.json")
    for name in ("never", "not ever", "goal"):
        assert again.labels[name].tolist() == m.labels[name].tolist()
    assert check(again, 'P=? [ F "never" ]').upper == 0.0
