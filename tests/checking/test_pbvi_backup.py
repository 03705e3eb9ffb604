"""The point-based backup against a scalar brute-force implementation of the equations in docs/semantics.md#planning-pbvi."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from pctl_varpomdp.checking import belief as bf
from pctl_varpomdp.checking import pbvi
from pctl_varpomdp.model.varpomdp import ObservationModel


def obs_model(rng, s, n, r):
    g = rng.standard_normal((s, n, n))
    return ObservationModel(0.5 * rng.standard_normal((s, r, n, n)), rng.standard_normal((s, n)),
                            g @ g.transpose(0, 2, 1) + 0.3 * np.eye(n))


@pytest.mark.parametrize("r", [0, 1, 2])
def test_fast_means_and_likelihoods_equal_the_model_methods(r):
    # the model's GEMM forms against the definition, written as plain einsums
    rng = np.random.default_rng(r)
    om = obs_model(rng, 5, 3, r)
    h = rng.standard_normal((2, 7, r, 3))
    reference_means = np.einsum("sijk,...ik->...sj", om.lags, h[..., ::-1, :]) + om.offsets
    np.testing.assert_allclose(om.predictive_means(h), reference_means, atol=1e-12)
    o, h1 = rng.standard_normal((9, 3)), rng.standard_normal((9, r, 3))
    resid = o[:, None, :] - (np.einsum("sijk,bik->bsj", om.lags, h1[:, ::-1, :]) + om.offsets)
    reference_ll = np.stack([multivariate_normal(np.zeros(3), om.covs[s]).logpdf(resid[:, s]) for s in range(5)], 1)
    np.testing.assert_allclose(om.log_likelihoods(o, h1), reference_ll, atol=1e-10)


def brute_likelihoods(om, noise, history):
    """[s'', l, s] = N(o_{s'',l}; mu_s, Sigma_s) up to a per-row factor, by scipy, one at a time."""
    s_count, l_count, _ = noise.shape
    means = om.predictive_means(history) if history is not None else np.zeros_like(om.offsets)
    out = np.zeros((s_count, l_count, s_count))
    for t in range(s_count):
        for l_ in range(l_count):
            o = means[t] + om.chol[t] @ noise[t, l_]
            for s in range(s_count):
                out[t, l_, s] = multivariate_normal(means[s], om.covs[s]).logpdf(o)
    out -= out.max(axis=2, keepdims=True)
    return np.exp(out)


def test_sample_likelihoods_match_scipy():
    rng = np.random.default_rng(1)
    om = obs_model(rng, 3, 2, 1)
    noise = rng.standard_normal((3, 4, 2))
    hist = rng.standard_normal((2, 1, 2))
    lik = pbvi.SampleLikelihoods(om, noise)
    got = lik.at_means(om.predictive_means(hist))
    for p in range(2):
        np.testing.assert_allclose(got[p], brute_likelihoods(om, noise, hist[p]), rtol=2e-5, atol=1e-7)
    np.testing.assert_allclose(lik.shared()[0], brute_likelihoods(om, noise, None), rtol=2e-5, atol=1e-7)


def brute_backup(alphas, b, T, lik, maximize):
    """docs/semantics.md#planning-pbvi literally: regions per (b, a), Pr(z_k | s') by counting, alpha^{a,b}, best action."""
    k_count, s_count = alphas.shape
    a_count = T.shape[0]
    l_count = lik.shape[1]
    best_val, best_vec, best_a = None, None, None
    for a in range(a_count):
        pred = b @ T[a]
        pr = np.zeros((k_count, s_count))  # Pr(z_k | s')
        for t in range(s_count):
            for l_ in range(l_count):
                scores = [sum(pred[s] * lik[t, l_, s] * alphas[k, s] for s in range(s_count)) for k in range(k_count)]
                pr[int(np.argmax(scores) if maximize else np.argmin(scores)), t] += 1.0 / l_count
        vec = np.array([sum(T[a, s, t] * sum(alphas[k, t] * pr[k, t] for k in range(k_count))
                            for t in range(s_count)) for s in range(s_count)])
        v = float(b @ vec)
        if best_val is None or (v > best_val if maximize else v < best_val):
            best_val, best_vec, best_a = v, vec, a
    return best_vec, best_a, best_val


@pytest.mark.parametrize("maximize", [True, False])
@pytest.mark.parametrize("mode", ["paper", "history"])
def test_backup_equals_brute_force(maximize, mode):
    rng = np.random.default_rng(2)
    s, a, n, r, l_count, m, k = 4, 2, 2, 1, 6, 5, 4
    om = obs_model(rng, s, n, r)
    T = rng.random((a, s, s)) ** 2
    T /= T.sum(axis=2, keepdims=True)
    alphas = rng.random((k, s))
    alphas[:, 3] = 1.0  # a state with the same value everywhere (like S_yes)
    beliefs = rng.dirichlet(np.ones(s), size=m)
    hist = rng.standard_normal((m, r, n))
    noise = rng.standard_normal((s, l_count, n))
    source = pbvi.likelihood_source(om, mode, hist, noise)
    for block in (pbvi.DEFAULT_BLOCK_BYTES, 64):  # tiny blocks: every row range split differently
        new, acts, vals = pbvi.backup(alphas, beliefs, T, source, l_count, maximize=maximize, block_bytes=block,
                                      lik_bytes_per_point=0 if mode == "paper" else 1, lik_budget=2)
        for i in range(m):
            lik = source(i, i + 1)[0]
            vec, act, val = brute_backup(alphas, beliefs[i], T, lik.astype(float), maximize)
            np.testing.assert_allclose(new[i], vec, atol=1e-9)
            assert acts[i] == act and vals[i] == pytest.approx(val)


def test_one_vector_stage_is_the_one_step_lookahead_and_values_stay_probabilities():
    rng = np.random.default_rng(3)
    s, a = 5, 3
    om = obs_model(rng, s, 1, 1)
    yes = np.zeros(s, bool)
    yes[-1] = True
    T = bf.absorbing_transitions(rng.dirichlet(np.ones(s), size=(a, s)), yes)
    pts = [pbvi.BeliefPoints(rng.dirichlet(np.ones(s), size=8), rng.standard_normal((8, 1, 1))) for _ in range(4)]
    res = pbvi.plan(T, om, yes.astype(float), pts, 16, mode="history", maximize=True, rng=rng)
    # stage 1: alpha = T_a 1_yes with the best action per point
    want = (T @ yes.astype(float))  # (A, S)
    for vec, act in zip(res.policy.alphas[0], res.policy.actions[0]):
        np.testing.assert_allclose(vec, want[act])
    for al in res.policy.alphas:
        assert np.all(al >= -1e-12) and np.all(al <= 1 + 1e-12) and np.allclose(al[:, -1], 1.0)
    # planner values never decrease with more steps to go (yes is absorbing)
    b = pts[0].beliefs
    vals = [np.max(b @ al.T, axis=1) for al in res.policy.alphas]
    assert all(np.all(v2 >= v1 - 0.05) for v1, v2 in zip(vals, vals[1:]))
