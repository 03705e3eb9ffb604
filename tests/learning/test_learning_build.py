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


def test_fit_modes_recovers_known_ar_parameters():
    from pctl_varpomdp.examples import driving
    from pctl_varpomdp.learning.build import fit_modes

    sc = driving.default_scenario()
    demos = driving.simulate(sc, (6000,), rng=np.random.default_rng(2))
    z = np.r_[-1, demos[0].modes[1:]]
    lags, offsets, covs = fit_modes([demos[0].observations], [z], order=1)
    assert lags.shape == (4, 1, 6, 6)
    np.testing.assert_allclose(lags[:2, 0], sc.lags[:2], atol=0.08)   # the well-visited modes
    np.testing.assert_allclose(sc.means[:2], np.linalg.solve(np.eye(6) - lags[:2, 0], offsets[:2, :, None])[..., 0],
                               atol=0.03)
    np.testing.assert_allclose(np.sqrt(np.diagonal(covs, axis1=1, axis2=2)),
                               np.sqrt(np.diagonal(sc.covs, axis1=1, axis2=2)), rtol=0.15)


def test_fit_modes_is_least_squares_in_any_units():
    """Channels far from 0 on unequal scales: the fit equals per-mode ordinary least squares, and a
    change of units maps the parameters exactly (the ridge must not trade offsets against lags)."""
    from pctl_varpomdp.learning.build import fit_modes
    from pctl_varpomdp.learning.synthetic import random_modes, sample_series

    rng = np.random.default_rng(11)
    lags, offsets, covs = random_modes(rng, 3, 3, 1)
    series, labels = sample_series(rng, lags, offsets, covs, np.ones((2, 3), bool), [300, 300])
    s, m = np.array([10.0, 0.1, 3.0]), np.array([100.0, -5.0, 0.0])
    scaled = [y * s + m for y in series]
    L, O, C = fit_modes(scaled, labels, 1, 3)
    y = np.concatenate([q[1:] for q in scaled])
    x = np.concatenate([q[:-1] for q in scaled])
    z = np.concatenate([q[1:] for q in labels])
    for k in range(3):
        coef = np.linalg.lstsq(np.c_[x[z == k], np.ones((z == k).sum())], y[z == k], rcond=None)[0]
        np.testing.assert_allclose(L[k, 0], coef[:3].T, rtol=1e-5, atol=1e-6 * np.abs(coef).max())
        np.testing.assert_allclose(O[k], coef[3], rtol=1e-5, atol=1e-6)
    L0, O0, C0 = fit_modes(series, labels, 1, 3)
    S = np.diag(s)
    np.testing.assert_allclose(L[:, 0], S @ L0[:, 0] @ np.linalg.inv(S), rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(C, S @ C0 @ S, rtol=1e-5)


def test_merge_small_modes_reassigns_whole_runs_to_the_best_mode():
    from pctl_varpomdp.learning.build import merge_small_modes

    rng = np.random.default_rng(4)
    lags = np.zeros((3, 1, 1, 1))
    offsets = np.array([[0.0], [5.0], [0.2]])
    covs = np.full((3, 1, 1), 0.04)
    truth = np.r_[np.zeros(30, int), np.ones(30, int), np.zeros(20, int)]
    y = (offsets[truth, 0] + 0.2 * rng.standard_normal(truth.size))[:, None]
    z = truth.copy()
    z[0] = -1
    z[40:44] = 2      # a spurious tiny mode inside the run of mode 1 ...
    z[70:73] = 2      # ... and one inside mode 0
    res = merge_small_modes([y], [z], lags, offsets, covs, min_rows=10)
    assert res.kept.tolist() == [0, 1] and res.merged.tolist() == [2] and res.moved_rows == 7
    out = res.segmentations[0]
    assert out[0] == -1
    np.testing.assert_array_equal(out[70:73], 0)          # near offset 0: mode 0
    np.testing.assert_array_equal(out[40:44], 1)          # whole run goes to the best mode: no flicker
    np.testing.assert_array_equal(out[1:], truth[1:])
    np.testing.assert_allclose(res.offsets, offsets[:2])


def test_learn_with_given_segmentation(run_cli, tmp_path):
    from pctl_varpomdp.examples import driving

    sc = driving.default_scenario()
    demos = driving.simulate(sc, (300, 300), rng=np.random.default_rng(12))
    paths = [str(p) for p in driving.write_demonstrations(demos, tmp_path, sc)]
    seg = make_segmentation([np.r_[-1, d.modes[1:]] for d in demos], paths, num_modes=4)
    write_segmentation(seg, tmp_path / "given.json")
    out = tmp_path / "m.json"
    cmd = ["learn", *paths, "--order", "1", "--out", str(out),
           "--given-segmentation", str(tmp_path / "given.json"), "--action-column", "action",
           "--label", "off_lane=3"]
    proc = run_cli(*cmd)
    assert proc.returncode == 0, proc.stderr
    model = load_model(out)
    assert model.num_states == 4 and model.labels["off_lane"].tolist() == [False, False, False, True]
    counts = sum(np.array(c) for c in model.metadata["transition_counts"].values())
    assert counts.sum() == 2 * 298
    # mismatched lengths are a clear error
    bad = make_segmentation([np.r_[-1, d.modes[1:-1]] for d in demos], paths, num_modes=4)
    write_segmentation(bad, tmp_path / "bad.json")
    cmd[cmd.index(str(tmp_path / "given.json"))] = str(tmp_path / "bad.json")
    proc = run_cli(*cmd)
    assert proc.returncode == 2 and "has 299 modes" in proc.stderr and "Traceback" not in proc.stderr
