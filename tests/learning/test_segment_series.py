"""`segment_series` against brute-force enumeration of every mode path on tiny models, and on the
shipped driving demonstrations: it reproduces the segmentation a model was learned from and
segments held-out series."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.learning.build import build_model, fit_modes
from pctl_varpomdp.learning.data import load_demonstrations
from pctl_varpomdp.learning.metrics import hamming_distance
from pctl_varpomdp.learning.segment import (action_weights, load_for_model, mode_log_likelihoods,
                                            segment_demonstrations, segment_series)
from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp

DRIVING = Path(__file__).resolve().parents[2] / "specs" / "driving"


def _random_model(rng, S, A, n, r, *, zeros=False):
    T = rng.dirichlet(np.ones(S), size=(A, S))
    if zeros:
        T[T < 0.2] = 0.0
        T /= T.sum(-1, keepdims=True)
    lags = 0.4 * rng.standard_normal((S, r, n, n))
    offsets = 2.0 * rng.standard_normal((S, n))
    M = rng.standard_normal((S, n, n))
    covs = M @ np.swapaxes(M, 1, 2) + 0.5 * np.eye(n)
    return VarPomdp(states=[f"m{i}" for i in range(S)], actions=[f"a{i}" for i in range(A)], transitions=list(T),
                    labels={}, initial_belief=rng.dirichlet(np.ones(S)),
                    observations=ObservationModel(lags=lags, offsets=offsets, covs=covs))


def _brute_force(model, y, actions, weights=None):
    """log p(y), the best path and its log probability, over all S^(T-r) mode paths."""
    obs = model.observations
    r, S = obs.order, model.num_states
    T = model.transition_tensor
    if actions is None:
        T = np.einsum("sa,ast->st", weights, T)[None]
        actions = np.zeros(len(y), dtype=int)
    # emission log-likelihoods from scipy, one (row, mode) at a time
    E = np.array([[multivariate_normal.logpdf(
        y[t], obs.offsets[s] + sum(obs.lags[s, i] @ y[t - 1 - i] for i in range(r)), obs.covs[s])
        for s in range(S)] for t in range(r, len(y))])
    with np.errstate(divide="ignore"):
        logT, log0 = np.log(T), np.log(model.initial_belief)
    scores = {}
    for path in itertools.product(range(S), repeat=len(y) - r):
        lp = log0[path[0]] + E[0, path[0]]
        for j in range(1, len(path)):
            lp += logT[actions[r + j - 1], path[j - 1], path[j]] + E[j, path[j]]
        scores[path] = lp
    best = max(scores, key=scores.get)
    return logsumexp(list(scores.values())), np.array(best), scores[best], E


@pytest.mark.parametrize("seed,S,A,n,r,T", [(0, 2, 2, 2, 1, 7), (1, 3, 2, 1, 2, 7), (2, 3, 1, 2, 1, 6),
                                            (3, 2, 3, 3, 0, 8)])
def test_viterbi_and_likelihood_match_enumeration(seed, S, A, n, r, T):
    rng = np.random.default_rng(seed)
    model = _random_model(rng, S, A, n, r)
    ys = [rng.standard_normal((T, n)) * 2, rng.standard_normal((T - 1, n)) * 2]   # unequal lengths: padding
    acts = [rng.integers(0, A, size=len(y)) for y in ys]
    res = segment_series(model, ys, acts, floor=0.0)
    for b, (y, a) in enumerate(zip(ys, acts)):
        ll, path, best, E = _brute_force(model, y, a if A > 1 else None, action_weights(model))
        np.testing.assert_allclose(mode_log_likelihoods(model, y), E, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(res.log_likelihoods[b], ll, rtol=1e-10)
        np.testing.assert_allclose(res.viterbi_log_probs[b], best, rtol=1e-10)
        assert (res.modes[b][:r] == -1).all()
        np.testing.assert_array_equal(res.modes[b][r:], path)


def test_without_actions_marginalises_with_the_training_action_frequencies():
    rng = np.random.default_rng(7)
    model = _random_model(rng, 3, 2, 2, 1)
    counts = rng.integers(0, 5, size=(2, 3, 3))
    counts[:, 2] = 0                                    # mode 2 never left in training: uniform weights
    model = VarPomdp(**{**{f: getattr(model, f) for f in ("states", "actions", "transitions", "labels",
                                                           "initial_belief", "observations")},
                        "metadata": {"transition_counts": {"a0": counts[0].tolist(), "a1": counts[1].tolist()}}})
    w = action_weights(model)
    per = counts.sum(2).T
    np.testing.assert_allclose(w[:2], per[:2] / per[:2].sum(1, keepdims=True))
    np.testing.assert_allclose(w[2], [0.5, 0.5])
    y = rng.standard_normal((7, 2))
    res = segment_series(model, [y], None, floor=0.0)
    ll, path, _, _ = _brute_force(model, y, None, w)
    assert res.transitions == "marginalised"
    np.testing.assert_allclose(res.log_likelihoods[0], ll, rtol=1e-10)
    np.testing.assert_array_equal(res.modes[0][1:], path)


def test_floor_keeps_impossible_transitions_finite():
    rng = np.random.default_rng(3)
    model = _random_model(rng, 3, 1, 2, 1, zeros=True)
    model = VarPomdp(states=model.states, actions=model.actions, labels={}, observations=model.observations,
                     transitions=[np.eye(3)], initial_belief=[1.0, 0.0, 0.0])
    # a series that clearly switches from mode 0 to mode 2: impossible under the identity transitions
    obs = model.observations
    y = np.zeros((12, 2))
    for t in range(1, 12):
        s = 0 if t < 6 else 2
        y[t] = obs.offsets[s] + obs.lags[s, 0] @ y[t - 1]
    exact = segment_series(model, [y], None, floor=0.0)
    assert (exact.modes[0][1:] == 0).all()           # the identity matrix allows no switch
    res = segment_series(model, [y], None)
    assert np.isfinite(res.log_likelihoods[0])
    assert res.modes[0][1] == 0 and res.modes[0][-1] == 2


def _truth_segmentation(paths):
    truth = json.loads((DRIVING / "truth.json").read_text())
    by_file = {entry["file"]: np.asarray(entry["modes"]) for entry in truth["series"]}
    return [by_file[Path(p).name] for p in paths]


def _model_from_truth(paths, order=1):
    demos = load_demonstrations(paths, order=order, action_column="action")
    seg = [z.copy() for z in _truth_segmentation(paths)]
    for z in seg:
        z[:order] = -1
    lags, offsets, covs = fit_modes(demos.series, seg, order, 4)
    return build_model(lags=lags, offsets=offsets, covs=covs, segmentations=seg, series=demos.series,
                       actions=demos.actions, action_names=demos.action_names,
                       metadata={"channels": list(demos.channels)}), seg


def test_driving_training_and_held_out_series():
    paths = sorted(str(p) for p in DRIVING.glob("demo_*.csv"))
    train, held = paths[:4], paths[4:]
    model, seg = _model_from_truth(train)
    demos = load_for_model(model, train, action_column="action")
    out, res = segment_demonstrations(model, demos)
    assert out.num_modes == 4 and res.transitions == "actions"
    # same mode ids as the training segmentation: compare directly, no matching
    flat = np.concatenate(out.modes)
    want = np.concatenate(seg)
    assert np.mean(flat[want >= 0] != want[want >= 0]) <= 0.05
    held_demos = load_for_model(model, held, action_column="action")
    _, held_res = segment_demonstrations(model, held_demos)
    truth = _truth_segmentation(held)
    assert hamming_distance([z[1:] for z in truth], [z[1:] for z in held_res.modes]) <= 0.05
    # without the action column the modes barely change: the AR evidence dominates
    plain = segment_series(model, held_demos.series, None)
    assert plain.transitions == "marginalised"
    assert hamming_distance([z[1:] for z in truth], [z[1:] for z in plain.modes]) <= 0.05
    assert np.all(np.isfinite(held_res.log_likelihoods))


def test_load_for_model_errors_name_file_and_line(tmp_path):
    paths = sorted(str(p) for p in DRIVING.glob("demo_*.csv"))[:2]
    model, _ = _model_from_truth(paths)
    text = (DRIVING / "demo_01.csv").read_text().splitlines()
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(text[:5] + [text[5].rsplit(",", 1)[0] + ",brake"] + text[6:]) + "\n")
    with pytest.raises(DataError, match=r"bad\.csv, line 6: action 'brake' is not an action of the model"):
        load_for_model(model, [str(bad)], action_column="action")
    renamed = tmp_path / "renamed.csv"
    renamed.write_text("\n".join([text[0].replace("wheel_y", "wheel_z")] + text[1:]) + "\n")
    with pytest.raises(DataError, match=r"renamed\.csv, line 1: no channel 'wheel_y'"):
        load_for_model(model, [str(renamed)], action_column="action")
    # columns reordered by name are picked correctly
    cols = text[0].split(",")
    order = [5, 4, 3, 2, 1, 0, 6]
    shuffled = tmp_path / "shuffled.csv"
    shuffled.write_text("\n".join(",".join(line.split(",")[i] for i in order) for line in text) + "\n")
    a = load_for_model(model, [paths[0]], action_column="action")
    b = load_for_model(model, [str(shuffled)], action_column="action")
    assert b.channels == tuple(cols[:6])
    np.testing.assert_array_equal(a.series[0], b.series[0])


def test_batches_give_the_same_result_as_one_batch(monkeypatch):
    from pctl_varpomdp.learning import segment

    rng = np.random.default_rng(9)
    model = _random_model(rng, 3, 2, 2, 1)
    ys = [rng.standard_normal((T, 2)) * 2 for T in (40, 7, 25, 3, 40, 12)]
    acts = [rng.integers(0, 2, size=len(y)) for y in ys]
    whole = segment_series(model, ys, acts)
    monkeypatch.setattr(segment, "_BATCH_CELLS", 40)          # one or two series per batch
    parts = segment_series(model, ys, acts)
    np.testing.assert_allclose(parts.log_likelihoods, whole.log_likelihoods, rtol=1e-12)
    np.testing.assert_allclose(parts.viterbi_log_probs, whole.viterbi_log_probs, rtol=1e-12)
    for a, b in zip(parts.modes, whole.modes):
        np.testing.assert_array_equal(a, b)
    single = [segment_series(model, [y], [a]) for y, a in zip(ys, acts)]
    np.testing.assert_allclose([s.log_likelihoods[0] for s in single], whole.log_likelihoods, rtol=1e-12)
