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


def _tiny_batch(seed):
    """Three sequences of up to 5 steps over 3 states, two transition matrices chosen per step,
    the second sequence 3 steps long (padded)."""
    rng = np.random.default_rng(seed)
    B, T, K, M = 3, 5, 3, 2
    logE = rng.normal(0, 2, size=(B, T, K))
    logP = np.log(rng.dirichlet(np.ones(K), size=(M, K)))
    steps = rng.integers(0, M, size=(B, T - 1))
    log_init = np.log(rng.dirichlet(np.ones(K)))
    return logE, logP, steps, log_init, np.array([5, 3, 5])


def _path_score(logE, logP, steps, log_init, p):
    """log p(y, z = p) of one sequence, its length len(p)."""
    return log_init[p[0]] + logE[0, p[0]] + sum(logP[steps[t - 1], p[t - 1], p[t]] + logE[t, p[t]]
                                                 for t in range(1, len(p)))


@pytest.mark.parametrize("seed", range(3))
def test_viterbi_forward_and_filter_match_brute_force_enumeration(seed):
    logE, logP, steps, log_init, lengths = _tiny_batch(seed)
    K = logE.shape[2]
    z, best = hmm.viterbi(logE, logP, log_init, steps=steps, lengths=lengths)
    loglik = hmm.forward_log_likelihood(logE, logP, log_init, steps=steps, lengths=lengths)
    filtered, loglik_f = hmm.log_filter(logE, logP, log_init, steps=steps, lengths=lengths)
    np.testing.assert_allclose(loglik_f, loglik)
    for b, Tb in enumerate(lengths):
        paths = _all_paths(Tb, K)
        scores = np.array([_path_score(logE[b], logP, steps[b], log_init, p) for p in paths])
        np.testing.assert_array_equal(z[b, :Tb], paths[int(np.argmax(scores))])
        assert best[b] == pytest.approx(scores.max())
        assert loglik[b] == pytest.approx(np.logaddexp.reduce(scores))
        for t in range(Tb):    # p(z_t | y_0..t): enumerate the prefixes of length t + 1
            prefixes = _all_paths(t + 1, K)
            pre = np.array([_path_score(logE[b], logP, steps[b], log_init, p) for p in prefixes])
            want = np.array([np.logaddexp.reduce(pre[[p[-1] == k for p in prefixes]]) for k in range(K)])
            np.testing.assert_allclose(filtered[b, t], want - np.logaddexp.reduce(pre), atol=1e-10)


def test_one_matrix_and_no_padding_is_the_plain_hmm():
    logE, logP, _, log_init, _ = _tiny_batch(7)
    z, best = hmm.viterbi(logE, logP[0], log_init)
    again, _ = hmm.viterbi(logE, logP[:1], log_init, steps=np.zeros((3, 4), dtype=int), lengths=np.full(3, 5))
    np.testing.assert_array_equal(z, again)
    # the sampler's scaled forward pass gives the same likelihood on a uniform start
    mask = np.ones((3, 3), dtype=bool)
    P = np.broadcast_to(np.exp(logP[0]), (3, 3, 3))
    uniform = np.full(3, -np.log(3))
    np.testing.assert_allclose(hmm.forward(logE, mask, P), hmm.forward_log_likelihood(logE, logP[0], uniform))
