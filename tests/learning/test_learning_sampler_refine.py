"""Greedy refinement of the reported sample: merges raise the collapsed joint; ``small`` limits it
to small features."""

import numpy as np

from pctl_varpomdp.learning import mniw, refine
from pctl_varpomdp.learning.chain import ChainConfig, ChainData, ChainState
from pctl_varpomdp.learning.emission import regressors
from pctl_varpomdp.learning.synthetic import random_modes, sample_series

HYP = {"gamma": 5.0, "c": 1.0, "alpha": 1.0, "kappa": 25.0}


def _one_mode_split_three_ways():
    """One series of one AR mode, labelled as features 0 (rows 0..199), 1 (200..396), 2 (3 rows)."""
    rng = np.random.default_rng(5)
    lags, offsets, covs = random_modes(rng, 1, 2, 1)
    (y,), _ = sample_series(rng, lags, offsets, covs, np.ones((1, 1), bool), [401])
    x = (y - y.mean(0)) / y.std(0)
    X = regressors(x, 1)
    data = ChainData(X=X, n=2, starts=np.array([0, len(X)]), prior=mniw.default_prior([x], 1))
    z = np.r_[np.zeros(200, int), np.ones(197, int), np.full(3, 2)]
    series_of = np.zeros(len(X), int)
    pair_from = np.arange(len(X) - 1)
    return data, z, np.ones((1, 3), bool), series_of, pair_from


def test_unrestricted_merge_joins_everything_and_raises_the_joint():
    data, z, F, so, pf = _one_mode_split_three_ways()
    before = refine.collapsed_log_joint(data, z, F, HYP, so, pf)
    z2, F2, merges = refine.greedy_merge(data, z, F, HYP, so, pf)
    assert merges == 2 and F2.shape == (1, 1) and np.all(z2 == 0)
    assert refine.collapsed_log_joint(data, z2, F2, HYP, so, pf) > before


def test_small_restricts_merges_to_small_features():
    data, z, F, so, pf = _one_mode_split_three_ways()
    z2, F2, counts = refine.refine(data, z, F, HYP, so, pf, small=10)
    assert F2.shape == (1, 2) and counts["merges"] + counts["dissolved"] == 1
    assert np.array_equal(z2[:397], z[:397])          # the two large features are untouched
    assert set(z2[397:].tolist()) <= {0, 1}


def _one_mode_with_a_burst(burst: bool):
    """One series of one AR mode (400 rows), all labelled feature 0; with ``burst`` frames 200..205
    are shifted by 6 standard deviations (rows 200..206 see them, as y or as the lag)."""
    rng = np.random.default_rng(7)
    lags, offsets, covs = random_modes(rng, 1, 2, 1)
    (y,), _ = sample_series(rng, lags, offsets, covs, np.ones((1, 1), bool), [401])
    if burst:
        y[201:207] += 6.0 * y.std(0)
    x = (y - y.mean(0)) / y.std(0)
    X = regressors(x, 1)
    data = ChainData(X=X, n=2, starts=np.array([0, len(X)]), prior=mniw.default_prior([x], 1))
    return data, np.zeros(len(X), int), np.ones((1, 1), bool), np.zeros(len(X), int), np.arange(len(X) - 1)


def test_peel_gives_a_short_burst_its_own_mode_and_raises_the_joint():
    data, z, F, so, pf = _one_mode_with_a_burst(True)
    before = refine.collapsed_log_joint(data, z, F, HYP, so, pf)
    z2, F2, peeled = refine.peel(data, z, F, HYP, so, pf)
    assert peeled >= 1 and F2.shape[1] == 1 + peeled and F2.all()
    moved = np.flatnonzero(z2 != 0)
    assert set(moved.tolist()) <= set(range(200, 207)) and moved.size >= 4
    assert refine.collapsed_log_joint(data, z2, F2, HYP, so, pf) > before


def test_peel_leaves_a_homogeneous_series_alone():
    data, z, F, so, pf = _one_mode_with_a_burst(False)
    z2, F2, peeled = refine.peel(data, z, F, HYP, so, pf)
    assert peeled == 0 and np.array_equal(z2, z) and np.array_equal(F2, F)


def _merged_regimes(modes: int, spread: float = 0.5):
    """Two series drawn from ``modes`` AR regimes (dwell about 50 rows), every row labelled feature 0.
    Returns the chain inputs and the true regime of every row."""
    rng = np.random.default_rng(11)
    lags, offsets, covs = random_modes(rng, modes, 2, 1, spread=spread)
    ys, labels = sample_series(rng, lags, offsets, covs, np.ones((2, modes), bool), [400, 400])
    mu, sd = np.concatenate(ys).mean(0), np.concatenate(ys).std(0)
    xs = [(y - mu) / sd for y in ys]
    X = np.concatenate([regressors(x, 1) for x in xs])
    data = ChainData(X=X, n=2, starts=np.array([0, 399, 798]), prior=mniw.default_prior(xs, 1))
    series_of = np.repeat([0, 1], 399)
    pair_from = np.r_[np.arange(398), np.arange(399, 797)]
    truth = np.concatenate([lab[1:] for lab in labels])
    return data, np.zeros(len(X), int), np.ones((2, 1), bool), series_of, pair_from, truth


def test_split_large_separates_two_merged_regimes_and_raises_the_joint():
    data, z, F, so, pf, truth = _merged_regimes(2)
    before = refine.collapsed_log_joint(data, z, F, HYP, so, pf)
    z2, F2, split = refine.split_large(data, z, F, HYP, so, pf)
    assert split >= 1 and F2.shape[1] == 1 + split
    assert refine.collapsed_log_joint(data, z2, F2, HYP, so, pf) > before
    # the new modes follow the true regimes: each mode is >= 90% one regime
    agree = sum(np.bincount(truth[z2 == k]).max() for k in range(F2.shape[1]))
    assert agree >= 0.9 * z2.size


def test_split_large_leaves_one_regime_alone():
    data, z, F, so, pf, _ = _merged_regimes(1)
    z2, F2, split = refine.split_large(data, z, F, HYP, so, pf)
    assert split == 0 and np.array_equal(z2, z) and np.array_equal(F2, F)


def test_chain_refinement_splits_only_when_asked():
    """ChainState.refine(split=True) runs split_large on the chain's own state; split=False does not."""
    data, z, F, _, _, _ = _merged_regimes(2)
    cfg = ChainConfig(n_iter=1, burn_in=0, gamma=5.0, c=1.0, alpha=1.0, kappa=25.0)
    counts = {}
    for split in (False, True):
        state = ChainState(data, cfg, np.random.default_rng(0))
        state.z, state.F = z.copy(), F.copy()
        state.invalidate()
        counts[split] = state.refine(split=split)["split"]
    assert counts[False] == 0 and counts[True] >= 1
