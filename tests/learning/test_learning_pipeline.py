"""The library learning pipeline (what `pctl-varpomdp learn` calls) and the label-transfer metrics."""

from __future__ import annotations

import numpy as np
import pytest

from pctl_varpomdp.errors import LabelError, OptionError, PctlVarpomdpError
from pctl_varpomdp.learning.metrics import contingency, majority_mapping, map_labels
from pctl_varpomdp.learning.options import LearnOptions, SamplerOptions, as_flags
from pctl_varpomdp.learning.pipeline import learn, learn_model
from pctl_varpomdp.learning.segmentation import make_segmentation, write_segmentation


def _two_mode_series(rng, length=120):
    """AR(1) series switching once from mode 0 (mean 0) to mode 1 (mean 5) halfway."""
    modes = np.r_[np.zeros(length // 2, int), np.ones(length - length // 2, int)]
    y = np.zeros((length, 1))
    for t in range(1, length):
        y[t] = 0.5 * y[t - 1] + (2.5 if modes[t] else 0.0) + 0.3 * rng.normal()
    return y, modes


def test_learn_model_with_a_given_segmentation_counts_its_transitions(tmp_path):
    rng = np.random.default_rng(4)
    pairs = [_two_mode_series(rng) for _ in range(3)]
    series = [y for y, _ in pairs]
    seg_path = tmp_path / "seg.json"
    write_segmentation(make_segmentation([np.r_[-1, z[1:]] for _, z in pairs], ["a", "b", "c"], num_modes=2),
                       seg_path)
    model, seg = learn_model(series, order=1, given_segmentation=seg_path, labels={"high": [1]}, delta=0.05)
    assert model.states == ("m0", "m1") and model.labels["high"].tolist() == [False, True]
    assert model.initial_belief.tolist() == [1.0, 0.0] and model.delta == 0.05
    # each series stays 58 steps in m0, switches once, stays 59 steps in m1
    point = model.transitions[0].toarray()
    assert np.allclose(point, [[58 / 59, 1 / 59], [0.0, 1.0]])
    lo, hi = model.transitions_lower[0].toarray(), model.transitions_upper[0].toarray()
    assert np.all(lo <= point) and np.all(point <= hi)
    assert [z.tolist() for z in seg.modes] == [np.r_[-1, z[1:]].tolist() for _, z in pairs]
    # the least-squares fit recovers the two offsets (mode 1 mean 5 = 2.5 / (1 - 0.5))
    assert abs(model.observations.offsets[0, 0]) < 0.2 and abs(model.observations.offsets[1, 0] - 2.5) < 0.3


def test_learn_runs_the_sampler_and_reports_its_steps():
    rng = np.random.default_rng(5)
    series = [_two_mode_series(rng, 80)[0] for _ in range(2)]
    out = learn(series, order=1, iterations=5, chains=1, seed=2)
    assert out.model.num_states == out.modes.num_modes == out.segmentation.num_modes
    assert [len(z) for z in out.segmentation.modes] == [80, 80] and out.seconds > 0
    assert out.model.metadata["sampler_num_modes"] == out.fit.num_modes_


def test_the_start_is_init_features_contiguous_blocks_per_series():
    from pctl_varpomdp.learning import mniw
    from pctl_varpomdp.learning.chain import ChainConfig, ChainData, ChainState
    from pctl_varpomdp.learning.emission import regressors

    rng = np.random.default_rng(7)
    xs = [_two_mode_series(rng, n)[0] for n in (61, 91)]
    X = np.concatenate([regressors(x, 1) for x in xs])
    data = ChainData(X=X, n=1, starts=np.array([0, 60, 150]), prior=mniw.default_prior(xs, 1))
    cfg = ChainConfig(n_iter=1, burn_in=0, gamma=5.0, c=1.0, alpha=1.0, kappa=25.0, init_features=3)
    state = ChainState(data, cfg, np.random.default_rng(0))
    assert state.F.tolist() == [[True] * 3 + [False] * 3, [False] * 3 + [True] * 3]
    for i, (lo, hi) in enumerate([(0, 60), (60, 150)]):
        z = state.z[lo:hi]
        assert np.all(np.diff(z) >= 0) and np.unique(z).tolist() == [3 * i, 3 * i + 1, 3 * i + 2]
        assert np.bincount(z - 3 * i).tolist() == [(hi - lo) // 3] * 3
    out = learn([x for x in xs], order=1, iterations=2, chains=1, seed=1, init_features=3)
    assert out.fit.init_features_ == 3 and out.model.metadata["init_features"] == 3


@pytest.mark.parametrize("num_series, per_series", [(1, 30), (4, 8), (5, 6), (6, 5), (9, 5)])
def test_the_default_start_has_five_blocks_per_series_and_about_thirty_in_all(num_series, per_series):
    from pctl_varpomdp.learning.bparhmm import BpArHmm

    rng = np.random.default_rng(8)
    series = [_two_mode_series(rng, 40)[0] for _ in range(num_series)]
    fit = BpArHmm(order=1, n_iter=1, n_chains=1, seed=0).fit(series)
    assert fit.init_features_ == per_series


def test_labels_naming_missing_modes_are_rejected(tmp_path):
    rng = np.random.default_rng(6)
    y, z = _two_mode_series(rng)
    write_segmentation(make_segmentation([np.r_[-1, z[1:]]], ["a"], num_modes=2), tmp_path / "s.json")
    with pytest.raises(PctlVarpomdpError, match=r"mode 7 does not exist; the segmentation .*s.json has 2 modes") \
            as info:
        learn([y], order=1, given_segmentation=tmp_path / "s.json", labels={"x": [7]})
    assert "sampler" not in str(info.value) and not isinstance(info.value, LabelError)


@pytest.mark.parametrize("options, fragment", [
    ({"iterations": 0}, "--iterations must be >= 1, got 0"),
    ({"max_time": float("nan")}, "--max-time must be a positive number"),
    ({"min_mode_rows": -1}, "--min-mode-rows must be >= 0"),
    ({"order": 0}, "--order 0 has no lags: use --order 1 (or more) for AR modes, or --emission gaussian"),
    ({"init_features": 0}, "--init-features must be >= 1"),
    ({"delta": 1.0}, "--delta must be in (0, 1)"),
    ({"interval": "wald"}, "--interval must be one of"),
    ({"labels": {"x": [-1]}}, "labels['x'] must be >= 0"),
    ({"chains": 1.5}, "--chains must be an integer >= 1, got 1.5"),
])
def test_one_validation_whose_messages_name_the_option(options, fragment):
    with pytest.raises(PctlVarpomdpError) as info:
        LearnOptions(**options)
    assert str(info.value).startswith(fragment.removeprefix("--").split(" ")[0].replace("-", "_"))
    assert as_flags(str(info.value)).startswith(fragment) or fragment.startswith("labels")
    with pytest.raises(PctlVarpomdpError) as again:
        learn([np.zeros((10, 1))], **options)      # learn validates through the same object
    assert str(again.value) == str(info.value)


def test_learn_options_defaults_are_the_samplers():
    from pctl_varpomdp.learning.bparhmm import BpArHmm

    default = LearnOptions()
    sampler = BpArHmm()
    assert (sampler.n_iter, sampler.n_chains, sampler.order, sampler.max_time, sampler.burn_in) == \
        (default.iterations, default.chains, default.order, default.max_time, default.burn_in)
    assert sampler.options() == (LearnOptions(), SamplerOptions())       # every default from the options
    opts = LearnOptions(order=2, delta=0.05, interval="binomial", labels={"a": [1, 2]}, min_mode_rows=3)
    fitted = BpArHmm.from_options(opts.with_(iterations=7, chains=1, seed=3, burn_in=2),
                                  SamplerOptions(kappa=3.0, split_merge=0))
    assert (fitted.n_iter, fitted.n_chains, fitted.seed, fitted.order, fitted.burn_in) == (7, 1, 3, 2, 2)
    assert (fitted.kappa, fitted.split_merge) == (3.0, 0)
    shared, own = fitted.options()
    assert own == SamplerOptions(kappa=3.0, split_merge=0)
    assert shared == LearnOptions(order=2, iterations=7, chains=1, seed=3, burn_in=2)    # sampler fields only


@pytest.mark.parametrize("settings", [{"iterations": 0}, {"chains": 1.5}, {"anneal": 60, "iterations": 100},
                                      {"emission": "poisson"}, {"max_time": -1}])
def test_the_estimator_validates_through_learn_options(settings):
    """The same check and message as LearnOptions, the setting spelled as the estimator's parameter."""
    from pctl_varpomdp.learning.bparhmm import BpArHmm

    with pytest.raises(OptionError) as learn_err:
        LearnOptions(**settings)
    params = {{"iterations": "n_iter", "chains": "n_chains"}.get(k, k): v for k, v in settings.items()}
    with pytest.raises(OptionError) as fit_err:
        BpArHmm(**params).fit([np.zeros((10, 1))])
    expected = str(learn_err.value).replace("iterations", "n_iter").replace("chains", "n_chains")
    assert str(fit_err.value) == expected


def test_contingency_majority_and_label_transfer():
    truth = [np.array([-1, 0, 0, 1, 1, 2]), np.array([-1, 2, 2])]
    learned = [np.array([-1, 1, 1, 0, 0, 0]), np.array([-1, 0, 0])]
    table = contingency(truth, learned, num_learned=3, num_true=3)
    assert table.tolist() == [[0, 2, 3], [2, 0, 0], [0, 0, 0]]
    mapping = majority_mapping(table)
    assert mapping.tolist() == [2, 0, -1]
    labels = map_labels(mapping, ["lane", "turn", "off"], {"off_lane": ["off"], "safe": ["lane", "turn"], "none": []})
    assert labels == {"off_lane": [0], "safe": [1], "none": []}
