"""Forward filter, FFBS and Viterbi against brute-force enumeration on tiny models."""

import itertools

import numpy as np
import pytest
from scipy import stats

from pctl_varpomdp.learning import hmm


def _tiny(seed, B=3, T=5, K=3):
    rng = np.random.default_rng(seed)
    logE = rng.normal(0.0, 2.0, size=(B, T, K))
    P = rng.gamma(1.0, size=(B, K, K)) + 2.0 * np.eye(K)[None]
    masks = rng.random((B, K)) < 0.7
    masks[np.arange(B), rng.integers(K, size=B)] = True
    return rng, logE, P, masks


def _joint(logE, P, mask, z):
    own = np.flatnonzero(mask)
    if not np.all(np.isin(z, own)):
        return -np.inf
    Pn = np.where(mask[:, None] & mask[None, :], P, 0.0)
    Pn = Pn / np.where(Pn.sum(1, keepdims=True) > 0, Pn.sum(1, keepdims=True), 1.0)
    lp = -np.log(own.size) + logE[0, z[0]]
    for t in range(1, len(z)):
        lp += np.log(Pn[z[t - 1], z[t]]) + logE[t, z[t]]
    return lp


def _all_paths(T, K):
    return [np.array(p) for p in itertools.product(range(K), repeat=T)]


@pytest.mark.parametrize("seed", range(4))
def test_forward_matches_enumeration_and_batch_equals_individual(seed):
    rng, logE, P, masks = _tiny(seed)
    B, T, K = logE.shape
    ll = hmm.forward(logE, masks, P)
    for b in range(B):
        brute = np.logaddexp.reduce([_joint(logE[b], P[b], masks[b], z) for z in _all_paths(T, K)])
        assert ll[b] == pytest.approx(brute, abs=1e-9)
        single = hmm.forward(logE[b:b + 1], masks[b:b + 1], P[b:b + 1])[0]
        assert single == pytest.approx(ll[b], abs=1e-12)


def test_shared_evidence_and_padding_agree():
    rng, logE, P, masks = _tiny(11, B=4, T=6)
    shared = hmm.forward(logE[0], masks, P, shared=True)
    exact = hmm.forward(np.broadcast_to(logE[0], logE.shape), masks, P)
    np.testing.assert_allclose(shared, exact, atol=1e-10)
    # padded steps contribute nothing: a length-3 filter equals the truncated problem
    lengths = np.array([6, 3, 4, 1])
    padded = hmm.forward(logE, masks, P, lengths)
    for b, Tb in enumerate(lengths):
        assert padded[b] == pytest.approx(hmm.forward(logE[b:b + 1, :Tb], masks[b:b + 1], P[b:b + 1])[0],
                                          abs=1e-10)


def test_huge_evidence_gaps_do_not_underflow():
    logE = np.zeros((1, 50, 3))
    logE[0, :, 0] = -5000.0            # feature 0 is hopeless everywhere
    logE[0, 25, 1] = -3000.0
    mask = np.array([[True, True, False]])
    P = np.ones((1, 3, 3))
    ll = hmm.forward(logE, mask, P)
    assert np.isfinite(ll[0])


def test_ffbs_samples_follow_exact_posterior():
    rng, logE, P, masks = _tiny(5, B=2, T=4, K=3)
    B, T, K = logE.shape
    paths = _all_paths(T, K)
    draws = 6000
    z_all = []
    for _ in range(draws // 200):   # batches of 200 identical filters per series
        zb, _ = hmm.ffbs(rng, np.repeat(logE, 200, axis=0), np.repeat(masks, 200, axis=0),
                         np.repeat(P, 200, axis=0))
        z_all.append(zb)
    z_all = np.concatenate(z_all)   # rows: series 0 x200, series 1 x200, ... repeated
    series = np.tile(np.repeat(np.arange(B), 200), draws // 200)
    for b in range(B):
        lj = np.array([_joint(logE[b], P[b], masks[b], z) for z in paths])
        post = np.exp(lj - np.logaddexp.reduce(lj))
        code = (z_all[series == b] * (K ** np.arange(T)[::-1])).sum(1)
        idx = np.array([(p * (K ** np.arange(T)[::-1])).sum() for p in paths])
        observed = np.array([(code == c).sum() for c in idx])
        assert observed[post == 0].sum() == 0
        keep = post * len(code) >= 5
        obs = np.append(observed[keep], observed[~keep].sum())
        exp = np.append(post[keep], post[~keep].sum()) * len(code)
        if exp[-1] == 0:
            obs, exp = obs[:-1], exp[:-1]
        chi2 = ((obs - exp) ** 2 / exp).sum()
        assert stats.chi2.sf(chi2, len(obs) - 1) > 1e-3


@pytest.mark.parametrize("seed", range(3))
def test_viterbi_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    T, K = 5, 3
    logE = rng.normal(0, 2, size=(T, K))
    P = rng.dirichlet(np.ones(K), size=K)
    init = rng.dirichlet(np.ones(K))
    z = hmm.viterbi(logE, np.log(P), np.log(init))
    def score(p):
        return np.log(init[p[0]]) + logE[0, p[0]] + sum(np.log(P[p[t - 1], p[t]]) + logE[t, p[t]] for t in range(1, T))
    best = max(_all_paths(T, K), key=score)
    assert score(z) == pytest.approx(score(best))
    np.testing.assert_array_equal(z, best)
