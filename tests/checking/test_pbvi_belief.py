"""Belief filter, history shift and forward sampling against brute-force scalar computations."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from pctl_varpomdp.checking import belief as bf
from pctl_varpomdp.model.varpomdp import ObservationModel


def random_obs_model(rng, s, n, r):
    lags = 0.4 * rng.standard_normal((s, r, n, n))
    offsets = rng.standard_normal((s, n))
    g = rng.standard_normal((s, n, n))
    covs = g @ g.transpose(0, 2, 1) + 0.3 * np.eye(n)
    return ObservationModel(lags, offsets, covs)


def random_transitions(rng, a, s):
    t = rng.random((a, s, s)) ** 3
    return t / t.sum(axis=2, keepdims=True)


def brute_force_update(b, T, a, obs, history, om):
    """Scalar Bayes update with scipy densities (linear space; fine for small n)."""
    s_count = b.size
    post = np.zeros(s_count)
    for sp_ in range(s_count):
        mean = om.offsets[sp_].copy()
        for i in range(om.order):  # lags[s, i] multiplies the observation i+1 steps back
            mean += om.lags[sp_, i] @ history[om.order - 1 - i]
        lik = multivariate_normal(mean, om.covs[sp_]).pdf(obs)
        post[sp_] = lik * sum(b[s] * T[a, s, sp_] for s in range(s_count))
    return post / post.sum()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_filter_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    s, n, r, a, N = 4, 2, 2, 3, 7
    om = random_obs_model(rng, s, n, r)
    T = random_transitions(rng, a, s)
    b = rng.dirichlet(np.ones(s), size=N)
    hist = rng.standard_normal((N, r, n))
    acts = rng.integers(0, a, size=N)
    obs = rng.standard_normal((N, n))
    new = bf.to_linear(bf.update_log(np.log(b), T, acts, obs, hist, om))
    for i in range(N):
        np.testing.assert_allclose(new[i], brute_force_update(b[i], T, acts[i], obs[i], hist[i], om),
                                   rtol=1e-9, atol=1e-12)


def test_filter_survives_likelihoods_that_underflow_in_linear_space():
    # 200-dimensional observations: densities ~ exp(-hundreds); linear-space filtering gives 0/0.
    rng = np.random.default_rng(3)
    s, n = 3, 200
    om = ObservationModel(np.zeros((s, 1, n, n)), 3.0 * rng.standard_normal((s, n)),
                          np.broadcast_to(np.eye(n), (s, n, n)))
    T = np.broadcast_to(np.eye(s), (1, s, s)).copy()
    obs = om.offsets[2] + rng.standard_normal(n)
    logb = bf.update_log(np.log(np.full((1, s), 1 / s)), T, np.array([0]), obs[None], np.zeros((1, 1, n)), om)
    b = bf.to_linear(logb)
    assert np.all(np.isfinite(b)) and b[0, 2] > 0.999999


def test_impossible_states_stay_impossible_and_rows_normalise():
    rng = np.random.default_rng(4)
    om = random_obs_model(rng, 3, 1, 1)
    T = np.array([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]])
    logb = bf.initial_log_belief(np.array([0.5, 0.5, 0.0]), 5)
    out = bf.update_log(logb, T, np.zeros(5, int), rng.standard_normal((5, 1)), np.zeros((5, 1, 1)), om)
    assert np.all(np.isneginf(out[:, 2]))
    np.testing.assert_allclose(np.exp(out).sum(axis=1), 1.0)


def test_history_shift_oldest_first():
    h = np.arange(12.0).reshape(2, 3, 2)  # 2 episodes, r=3, n=2
    o = np.array([[100.0, 101.0], [200.0, 201.0]])
    out = bf.shift_history(h, o)
    np.testing.assert_array_equal(out[:, :2], h[:, 1:])
    np.testing.assert_array_equal(out[:, 2], o)


def test_successor_and_observation_sampling_distribution():
    rng = np.random.default_rng(5)
    T = random_transitions(rng, 2, 3)
    N = 200_000
    states = np.full(N, 1)
    acts = np.full(N, 1)
    nxt = bf.sample_successors(rng, np.cumsum(T, axis=2), states, acts)
    freq = np.bincount(nxt, minlength=3) / N
    np.testing.assert_allclose(freq, T[1, 1], atol=4 * np.sqrt(0.25 / N))
    om = random_obs_model(rng, 3, 2, 1)
    hist = np.broadcast_to(np.array([[1.0, -2.0]]), (N, 1, 2))
    obs = bf.sample_observations(rng, om, np.full(N, 2), hist)
    mean = om.offsets[2] + om.lags[2, 0] @ np.array([1.0, -2.0])
    np.testing.assert_allclose(obs.mean(axis=0), mean, atol=0.03)
    np.testing.assert_allclose(np.cov(obs.T), om.covs[2], atol=0.05 * np.abs(om.covs[2]).max())


def test_simulate_is_reproducible_and_respects_absorption():
    rng = np.random.default_rng(6)
    om = random_obs_model(rng, 3, 1, 1)
    T = bf.absorbing_transitions(random_transitions(rng, 2, 3), np.array([False, False, True]))
    assert np.all(T[:, 2, 2] == 1.0)
    pol = lambda d, b, h: np.zeros(b.shape[0], dtype=int)  # noqa: E731
    a = bf.simulate(np.random.default_rng(7), T, om, np.array([1.0, 0, 0]), np.zeros((1, 1)), 5, 50, pol)
    b = bf.simulate(np.random.default_rng(7), T, om, np.array([1.0, 0, 0]), np.zeros((1, 1)), 5, 50, pol)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
