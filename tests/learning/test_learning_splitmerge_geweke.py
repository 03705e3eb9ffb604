"""Geweke test of the split-merge move (:mod:`pctl_varpomdp.learning.splitmerge`).

Its target is the collapsed posterior of (F, z) given y (eta and theta integrated out).  Drawing
(F, z, theta, y) from the prior and then applying split-merge trials given y must leave the
distribution of (F, z, y) unchanged, so label-invariant statistics of the moved draws (modes used,
features owned, shared modes, stickiness, how well the modes separate y) must match fresh prior
draws.  The draws are independent (no chain), so plain two-sample z-scores apply.  A second test
checks the power: the move with its proposal probability left out of the ratio must be detected.
"""

from __future__ import annotations

import numpy as np
import pytest

from pctl_varpomdp.learning import mniw, splitmerge
from pctl_varpomdp.learning.chain import ChainConfig, ChainData, ChainState
from pctl_varpomdp.learning.emission import regressors
from tests.learning.test_learning_hyper_geweke import _ibp

N, T, GAMMA, C, ALPHA, KAPPA = 2, 6, 1.5, 1.0, 1.0, 2.0
PRIOR = mniw.MniwPrior(M0=np.zeros((1, 2)), K0=np.eye(2), S0=np.array([[0.3]]), nu0=4.0)
CFG = ChainConfig(n_iter=1, burn_in=0, gamma=GAMMA, c=C, alpha=ALPHA, kappa=KAPPA, init_features=1)
TRIALS = 6          # split-merge trials applied to each prior draw


def _prior_draw(rng):
    """(F, z, X) from the prior: IBP features (every series owning one at least), sticky transitions
    over the series' own features with a uniform first mode, MNIW modes, AR(1) observations."""
    while True:
        F = _ibp(rng, N, GAMMA, C)
        if F.any(1).all():
            break
    K = F.shape[1]
    A, _, L = mniw.sample(rng, np.zeros((K, 1, 2)), np.broadcast_to(PRIOR.K0, (K, 2, 2)),
                          np.broadcast_to(PRIOR.S0, (K, 1, 1)), np.full(K, PRIOR.nu0))
    zs, xs = [], []
    for i in range(N):   # N tiny series, T steps each
        own = np.flatnonzero(F[i])
        pi = rng.gamma(ALPHA + KAPPA * np.eye(own.size))
        pi /= pi.sum(1, keepdims=True)
        z = np.empty(T, dtype=np.intp)
        y = np.zeros(T + 1)
        j = rng.integers(own.size)
        for t in range(T):
            if t:
                j = rng.choice(own.size, p=pi[j])
            z[t] = own[j]
            y[t + 1] = A[own[j], 0, 0] * y[t] + A[own[j], 0, 1] + L[own[j], 0, 0] * rng.standard_normal()
        zs.append(z)
        xs.append(regressors(y[:, None], 1))
    return F, np.concatenate(zs), np.concatenate(xs)


def _stats(F, z, X):
    used = np.unique(z)
    same = np.concatenate([z[i * T + 1:(i + 1) * T] == z[i * T:(i + 1) * T - 1] for i in range(N)])
    shared = np.intersect1d(z[:T], z[T:]).size
    y = X[:, 0]
    within = sum(((y[z == k] - y[z == k].mean()) ** 2).sum() for k in used) / ((y - y.mean()) ** 2).sum()
    return np.array([used.size, F[:, F.any(0)].sum(), shared, same.mean(), within])


def _moved(rng, F, z, X, move):
    data = ChainData(X=X, n=1, starts=np.arange(N + 1) * T, prior=PRIOR)
    state = ChainState(data, CFG, rng)
    state.F, state.z = F.copy(), z.copy()
    state.invalidate()
    state.sample_eta()
    state.sample_theta()
    accepted = sum(bool(move(state)) for _ in range(TRIALS))
    return _stats(state.F, state.z, X), accepted


def _scores(move, M, seed):
    rng = np.random.default_rng(seed)
    fresh = np.array([_stats(*_prior_draw(rng)) for _ in range(M)])
    moved, accepted = zip(*(_moved(rng, *_prior_draw(rng), move) for _ in range(M)))
    moved = np.array(moved)
    se = np.sqrt(fresh.var(0, ddof=1) / M + moved.var(0, ddof=1) / M)
    return (moved.mean(0) - fresh.mean(0)) / se, sum(accepted) / (M * TRIALS)


def test_split_merge_keeps_the_posterior():
    score, rate = _scores(splitmerge.split_merge, 800, 0)
    assert rate > 0.05, rate             # the move does move (else the test would say nothing)
    assert np.all(np.abs(score) < 4.0), score


def test_geweke_detects_a_split_merge_without_its_proposal_probability(monkeypatch):
    real = splitmerge._allocate

    def no_logq(*args, **kwargs):      # the ratio then misses q(split), a classic mistake
        lab, fab, _ = real(*args, **kwargs)
        return lab, fab, 0.0

    monkeypatch.setattr(splitmerge, "_allocate", no_logq)
    score, _ = _scores(splitmerge.split_merge, 800, 1)
    assert np.max(np.abs(score)) > 4.0, score
