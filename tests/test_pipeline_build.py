"""Segmentation files and model building (state order, labels, initial belief/history, validation)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.learning.build import build_model
from pctl_varpomdp.learning.segmentation import make_segmentation, read_segmentation, write_segmentation
from pctl_varpomdp.model.io import load_model, save_model, validate_model


def test_segmentation_round_trip_keeps_conditioning_rows(tmp_path):
    seg = make_segmentation([np.array([-1, -1, 0, 2, 2]), np.array([-1, -1, 1, 1])],
                            ["a.csv", "d.npz"], [None, "s2"])
    assert seg.num_modes == 3
    path = tmp_path / "seg.json"
    write_segmentation(seg, path)
    obj = json.loads(path.read_text())
    assert obj == {"num_modes": 3, "series": [{"source": "a.csv", "modes": [-1, -1, 0, 2, 2]},
                                              {"source": "d.npz", "key": "s2", "modes": [-1, -1, 1, 1]}]}
    back = read_segmentation(path)
    assert back.num_modes == 3 and back.sources == ("a.csv", "d.npz") and back.keys == (None, "s2")
    assert [z.tolist() for z in back.modes] == [[-1, -1, 0, 2, 2], [-1, -1, 1, 1]]


@pytest.mark.parametrize("text, fragment", [
    ('{"num_modes": 2, "series": [{"source": "a", "modes": [0, 5]}]}', "modes[1] = 5"),
    ('{"num_modes": 0, "series": []}', "num_modes"),
    ('{"series": [{"modes": [0.5]}]', "not a JSON"),
    ('{"num_modes": 2, "series": [{"source": "a", "modes": [0, 1.5]}]}', "integers"),
])
def test_bad_segmentation_files(tmp_path, text, fragment):
    path = tmp_path / "seg.json"
    path.write_text(text)
    with pytest.raises(DataError, match=None) as info:
        read_segmentation(path)
    assert fragment in str(info.value) and str(path) in str(info.value)


def _toy(order=1, n=2):
    rng = np.random.default_rng(7)
    k = 3
    lags = 0.5 * np.eye(n)[None, None].repeat(k, 0).repeat(order, 1)
    offsets = rng.normal(size=(k, n))
    covs = np.eye(n)[None].repeat(k, 0) * 0.1
    z1 = np.array([-1] * order + [1, 1, 1, 0, 0, 2, 2, 2])
    z2 = np.array([-1] * order + [0, 0, 2, 2, 0, 0])
    a1 = np.array([0] * order + [0, 0, 1, 1, 0, 1, 1, 0])
    a2 = np.array([1] * order + [1, 0, 0, 1, 1, 0])
    y1 = rng.normal(size=(z1.size, n))
    y2 = rng.normal(size=(z2.size, n))
    return dict(lags=lags, offsets=offsets, covs=covs, segmentations=[z1, z2], series=[y1, y2],
                actions=[a1, a2], action_names=("none", "brake"))


def test_build_model_states_labels_belief_history(tmp_path):
    toy = _toy(order=2)
    model = build_model(**toy, labels={"danger": [2], "calm": [0, 1]}, delta=0.05, sources=["x.csv", "y.csv"])
    validate_model(model)
    assert model.states == ("m0", "m1", "m2") and model.actions == ("none", "brake")
    assert model.labels["danger"].tolist() == [False, False, True]
    assert model.labels["calm"].tolist() == [True, True, False]
    # first labelled modes: 1 (series 1) and 0 (series 2)
    np.testing.assert_allclose(model.initial_belief, [0.5, 0.5, 0.0])
    # history: rows 1..r of each series, averaged
    expected = (toy["series"][0][1:3] + toy["series"][1][1:3]) / 2
    np.testing.assert_allclose(model.initial_history, expected)
    assert model.is_interval and model.delta == 0.05
    for point, lo, hi in zip(model.transitions, model.transitions_lower, model.transitions_upper):
        np.testing.assert_array_equal(point.indptr, lo.indptr)
        np.testing.assert_array_equal(point.indices, hi.indices)
        assert np.all(lo.data <= point.data) and np.all(point.data <= hi.data)
    counts = np.array(model.metadata["transition_counts"]["none"])
    # pairs z_t -> z_t+1 with a_t = 0: series 1 t=2,3 (1->1), t=6 (0->2); series 2 t=3 (0->2), t=4 (2->2)
    np.testing.assert_array_equal(counts, [[0, 0, 2], [0, 2, 0], [0, 0, 1]])
    assert model.metadata["guarantee"].startswith("conditional on the segmentation")
    assert model.metadata["learned_from"] == ["x.csv", "y.csv"]
    path = tmp_path / "m.json"
    save_model(model, path)
    again = load_model(path)
    assert again.states == model.states and again.delta == 0.05
    np.testing.assert_allclose(again.transition_tensor, model.transition_tensor)


def test_build_model_rejects_bad_labels_and_lengths():
    toy = _toy()
    with pytest.raises(DataError, match="mode 7 does not exist"):
        build_model(**toy, labels={"x": [7]})
    toy["series"] = [toy["series"][0][:-1], toy["series"][1]]
    with pytest.raises(DataError, match="series 1"):
        build_model(**toy)


def test_build_model_without_actions_has_one_action():
    toy = _toy()
    toy["actions"] = None
    toy["action_names"] = ()
    model = build_model(**toy)
    validate_model(model)
    assert model.actions == ("default",)
