"""Geweke "getting it right" test of the conditional updates (MNIW Gibbs, z by FFBS, eta Gibbs).

Marginal-conditional draws (theta, eta, z, y from the prior) are compared with a successive-
conditional chain that alternates y | z, theta (simulation) with the sampler's updates
z | y, theta, eta, then eta | z, then theta | y, z.  Both must have the same moments.
"""

import numpy as np

from pctl_varpomdp.learning import hmm, hyper, mniw
from pctl_varpomdp.learning.emission import log_evidence, regressors

K, T, ALPHA, KAPPA = 2, 8, 1.0, 2.0
PRIOR = mniw.MniwPrior(M0=np.zeros((1, 2)), K0=np.eye(2), S0=np.array([[1.0]]), nu0=5.0)
F = np.ones((1, K), dtype=bool)
SERIES_OF = np.zeros(T, dtype=int)
PAIR_FROM = np.arange(T - 1)


def _prior_theta(rng):
    B = K
    A, Sigma, L = mniw.sample(rng, np.zeros((B, 1, 2)), np.broadcast_to(PRIOR.K0, (B, 2, 2)),
                              np.broadcast_to(PRIOR.S0, (B, 1, 1)), np.full(B, PRIOR.nu0))
    return A, Sigma, L


def _prior_eta(rng):
    return rng.gamma(ALPHA + KAPPA * np.eye(K))


def _simulate_z(rng, eta):
    pi = eta / eta.sum(1, keepdims=True)
    z = np.empty(T, dtype=int)
    z[0] = rng.integers(K)
    for t in range(1, T):
        z[t] = rng.choice(K, p=pi[z[t - 1]])
    return z


def _simulate_y(rng, A, L, z):
    y = np.zeros(T + 1)        # y[0] = 0 is the conditioning frame
    for t in range(T):
        k = z[t]
        y[t + 1] = A[k, 0, 0] * y[t] + A[k, 0, 1] + L[k, 0, 0] * rng.standard_normal()
    return y


def _features(A, Sigma, eta, z, y):
    pi = eta / eta.sum(1, keepdims=True)
    return np.array([np.tanh(A[0, 0, 0]), np.tanh(A[1, 0, 1]), np.log(Sigma[0, 0, 0]), pi[0, 0], pi[1, 0],
                     z.mean(), np.mean(z[1:] != z[:-1]), np.tanh(y[1:]).mean(), np.tanh(y[1:] ** 2).mean()])


def test_geweke_successive_conditional_matches_prior():
    rng = np.random.default_rng(2024)
    M = 3000
    marginal = []
    for _ in range(M):
        A, Sigma, L = _prior_theta(rng)
        eta = _prior_eta(rng)
        z = _simulate_z(rng, eta)
        marginal.append(_features(A, Sigma, eta, z, _simulate_y(rng, A, L, z)))
    marginal = np.array(marginal)

    A, Sigma, L = _prior_theta(rng)
    eta = _prior_eta(rng)
    z = _simulate_z(rng, eta)
    chain = []
    for _ in range(M):
        y = _simulate_y(rng, A, L, z)
        X = regressors(y[:, None], 1)
        zz, _ = hmm.ffbs(rng, log_evidence(X, A, L)[None], F, eta[None])
        z = zz[0]
        counts = hyper.transition_counts(z, SERIES_OF, PAIR_FROM, 1, K)
        eta = hyper.sample_eta(rng, counts, F, ALPHA, KAPPA)[0]
        stats = mniw.stats_from_assignment(X, z, K, 1)
        post = mniw.posterior(PRIOR, *stats)
        post = mniw.posterior(PRIOR, *stats, resid_scatter=mniw.residual_scatter(X, z, post.M, 1))
        A, Sigma, L = mniw.sample(rng, post.M, post.Kp, post.S, post.nu)
        chain.append(_features(A, Sigma, eta, z, y))
    chain = np.array(chain)

    se_m = marginal.std(0, ddof=1) / np.sqrt(M)
    batches = chain.reshape(50, -1, chain.shape[1]).mean(1)
    se_c = batches.std(0, ddof=1) / np.sqrt(50)
    score = (chain.mean(0) - marginal.mean(0)) / np.sqrt(se_m ** 2 + se_c ** 2)
    assert np.all(np.abs(score) < 4.0), score


def test_geweke_detects_a_wrong_update():
    """Sanity check of the test's power: dropping the residual term from S_N must be detected."""
    rng = np.random.default_rng(7)
    M = 1500
    marginal = []
    for _ in range(M):
        A, Sigma, L = _prior_theta(rng)
        marginal.append(np.log(Sigma[0, 0, 0]))
    A, Sigma, L = _prior_theta(rng)
    eta = _prior_eta(rng)
    z = _simulate_z(rng, eta)
    chain = []
    for _ in range(M):
        y = _simulate_y(rng, A, L, z)
        X = regressors(y[:, None], 1)
        stats = mniw.stats_from_assignment(X, z, K, 1)
        post = mniw.posterior(PRIOR, *stats)
        wrong = mniw.MniwPosterior(M=post.M, Kp=post.Kp, S=np.broadcast_to(PRIOR.S0, post.S.shape).copy(), nu=post.nu)
        A, Sigma, L = mniw.sample(rng, wrong.M, wrong.Kp, wrong.S, wrong.nu)
        chain.append(np.log(Sigma[0, 0, 0]))
    chain = np.array(chain)
    se = np.sqrt(np.var(marginal) / M + chain.reshape(50, -1).mean(1).var(ddof=1) / 50)
    assert abs(np.mean(chain) - np.mean(marginal)) / se > 4.0
