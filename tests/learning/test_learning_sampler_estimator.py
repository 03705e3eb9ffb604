"""Estimator conventions: validation errors, determinism, chains/processes, early stop, baseline."""

import numpy as np
import pytest

from pctl_varpomdp.errors import ConvergenceWarning, DataError, OptionError, PctlVarpomdpError
from pctl_varpomdp.learning.bparhmm import BpArHmm
from pctl_varpomdp.learning.synthetic import random_modes, sample_series


@pytest.fixture(scope="module")
def small():
    rng = np.random.default_rng(5)
    lags, offsets, covs = random_modes(rng, 3, 2, 1, spread=3.0)
    F = np.array([[1, 1, 0], [0, 1, 1]], dtype=bool)
    series, labels = sample_series(rng, lags, offsets, covs, F, [150, 120], mean_duration=30)
    return series, labels


def test_same_seed_same_result_serial_and_parallel(small):
    series, _ = small
    a = BpArHmm(n_iter=12, n_chains=2, n_jobs=1, seed=4).fit(series)
    b = BpArHmm(n_iter=12, n_chains=2, n_jobs=2, seed=4).fit(series)
    for sa, sb in zip(a.segmentation_, b.segmentation_):
        np.testing.assert_array_equal(sa, sb)
    np.testing.assert_array_equal(a.log_prob_trace_, b.log_prob_trace_)
    np.testing.assert_allclose(a.covs_, b.covs_)
    c = BpArHmm(n_iter=12, n_chains=2, n_jobs=1, seed=5).fit(series)
    assert not np.array_equal(a.log_prob_trace_, c.log_prob_trace_)


def test_fitted_attributes(small):
    series, _ = small
    m = BpArHmm(n_iter=10, n_chains=2, n_jobs=1, seed=0).fit(series)
    assert m.log_prob_trace_.shape == (2, 10) and np.all(np.isfinite(m.log_prob_trace_))
    assert set(m.rhat_) == {"log_prob", "num_modes", "hamming"} and set(m.ess_) == set(m.rhat_)
    assert m.best_chain_ in (0, 1)
    K = m.num_modes_
    assert m.features_.shape == (2, K) and m.features_.dtype == bool
    assert sorted(np.unique(np.concatenate(m.segmentation_))) == [-1] + list(range(K))
    assert np.all(np.linalg.eigvalsh(m.covs_) > 0)


def test_gaussian_baseline_has_no_lags(small):
    series, _ = small
    m = BpArHmm(emission="gaussian", n_iter=10, n_chains=1, seed=0).fit(series)
    assert m.lags_.shape[1] == 0 and m.preprocessing_["order"] == 0
    assert all(s.min() >= 0 for s in m.segmentation_)      # no conditioning rows at r = 0


def test_max_time_stops_early_with_a_note(small):
    series, _ = small
    with pytest.warns(ConvergenceWarning, match="max_time"):
        m = BpArHmm(n_iter=100000, n_chains=1, seed=0, max_time=0.5).fit(series)
    assert m.notes_ and "max_time" in m.notes_[0]
    assert np.isnan(m.log_prob_trace_[0, -1]) and np.isfinite(m.log_prob_trace_[0, 0])
    assert m.num_modes_ >= 1


@pytest.mark.parametrize("kwargs, words", [
    ({"order": 0}, "order 0 has no lags"), ({"order": 1.5}, "order must be an integer >= 0, got 1.5"),
    ({"emission": "poisson"}, "emission must be one of 'ar', 'gaussian', got 'poisson'"),
    ({"n_iter": 0}, "n_iter must be >= 1, got 0"), ({"burn_in": 20, "n_iter": 10}, "burn_in must be smaller than n_iter"),
    ({"kappa": -1.0}, "kappa must be a positive number, got -1.0"), ({"n_chains": 0}, "n_chains must be >= 1, got 0"),
    ({"max_time": 0}, "max_time must be a positive number of seconds, got 0"),
    ({"gamma": float("nan")}, "gamma must be a positive number, got nan"),
    ({"standardize": "no"}, "standardize must be True or False, got 'no'"),
    ({"n_jobs": 0}, "n_jobs must be >= 1, got 0"), ({"split_merge": -1}, "split_merge must be >= 0, got -1"),
    ({"refine_small": 0}, "refine_small must be >= 1"), ({"nu0": -1}, "nu0 must be a positive number, got -1"),
    ({"burn_in_split": 1}, "burn_in_split must be True or False, got 1"),
])
def test_bad_hyperparameters_raise_one_message_naming_the_parameter(small, kwargs, words):
    """Raised by fit, before any sampling, as an OptionError that is also scikit-learn's ValueError."""
    with pytest.raises(OptionError) as info:
        BpArHmm(**kwargs).fit(small[0])
    assert str(info.value).startswith(words) and isinstance(info.value, ValueError)


def test_bad_data_raises_data_error():
    rng = np.random.default_rng(0)
    good = rng.standard_normal((20, 2))
    bad = good.copy()
    bad[7, 1] = np.nan
    cases = [([good, bad], "series\\[1\\]: row 7, column 1"), ([good, good[:, :1]], "series\\[1\\]: has 1 columns"),
             ([good[:2]], "at least 3"), ([], "no series"), (good, "wrap a single series"),
             ([np.c_[good, np.ones(20)]], "column 2 is constant")]
    for data, msg in cases:
        with pytest.raises(DataError, match=msg):
            BpArHmm(n_iter=2).fit(data)
    assert issubclass(DataError, PctlVarpomdpError)
    with pytest.raises(ValueError, match="not fitted"):
        BpArHmm().predict([good])


def test_burn_in_split_runs_in_the_refinement_and_a_seed_reproduces_it(small):
    """With ``burn_in_split`` the refinement at sweep 50 also tries splits (refine.split_large)."""
    fit = lambda: BpArHmm(n_iter=60, burn_in=55, n_chains=1, seed=3, burn_in_split=True).fit(small[0])  # noqa: E731
    a, b = fit(), fit()
    assert "refine_per_iteration" in a.timings_
    assert [s.tolist() for s in a.segmentation_] == [s.tolist() for s in b.segmentation_]
