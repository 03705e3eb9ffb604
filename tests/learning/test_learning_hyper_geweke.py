"""Geweke tests of the hyperparameter moves: alternating "data | hyperparameters" from the prior
with the sampler's "hyperparameters | data" update must leave the hyperprior invariant.

The sampler's Gamma(0.01, 0.01) hyperprior has no usable moments, so the tests swap in a
Gamma(3, 1) hyperprior (the moves read it from the module), whose mean 3 and variance 3 the
successive-conditional chain must reproduce.
"""

import numpy as np
import pytest

from pctl_varpomdp.learning import hyper

SHAPE, RATE = 3.0, 1.0


@pytest.fixture
def test_hyperprior(monkeypatch):
    monkeypatch.setattr(hyper, "HYPER_SHAPE", SHAPE)
    monkeypatch.setattr(hyper, "HYPER_RATE", RATE)


def _batch_z(x: np.ndarray, target: float, batches: int = 40) -> float:
    """z-score of the chain mean of ``x`` against ``target`` with batch-means standard error."""
    b = x[: len(x) // batches * batches].reshape(batches, -1).mean(1)
    return float((b.mean() - target) / (b.std(ddof=1) / np.sqrt(batches)))


def _ibp(rng, N: int, gamma: float, c: float) -> np.ndarray:
    """Two-parameter Indian buffet: series i takes an old feature with probability m_k / (c + i),
    and Poisson(gamma c / (c + i)) new ones (i = 0..N-1)."""
    F = np.zeros((N, 0), dtype=bool)
    for i in range(N):   # N series (a handful)
        old = rng.random(F.shape[1]) < F[:i].sum(0) / (c + i)
        new = rng.poisson(gamma * c / (c + i))
        row = np.concatenate([old, np.ones(new, dtype=bool)])
        F = np.concatenate([F, np.zeros((N, new), dtype=bool)], axis=1)
        F[i] = row
    return F


def test_alpha_kappa_move_keeps_the_hyperprior(test_hyperprior):
    rng = np.random.default_rng(0)
    K = 3
    F = np.ones((2, K), dtype=bool)
    alpha, kappa = 3.0, 3.0
    draws = np.empty((20000, 2))
    for t in range(len(draws)):
        eta = rng.gamma(alpha + kappa * np.eye(K)[None].repeat(2, 0))     # pi | alpha, kappa (prior)
        _, alpha, kappa = hyper.update_alpha_kappa(rng, eta, F, alpha, kappa)
        draws[t] = alpha, kappa
    for j in range(2):
        assert abs(_batch_z(draws[:, j], SHAPE / RATE)) < 4.0
        assert abs(_batch_z(draws[:, j] ** 2, SHAPE * (SHAPE + 1) / RATE ** 2)) < 4.0


def test_gamma_and_c_moves_keep_the_hyperprior(test_hyperprior):
    rng = np.random.default_rng(1)
    N = 4
    gamma, c = 3.0, 3.0
    draws = np.empty((8000, 2))
    for t in range(len(draws)):
        F = _ibp(rng, N, gamma, c)                                          # F | gamma, c (prior)
        gamma = hyper.update_gamma(rng, F, c)
        c = hyper.update_c(rng, F, gamma, c)
        draws[t] = gamma, c
    for j in range(2):
        assert abs(_batch_z(draws[:, j], SHAPE / RATE)) < 4.0
        assert abs(_batch_z(draws[:, j] ** 2, SHAPE * (SHAPE + 1) / RATE ** 2)) < 4.0


def test_the_check_detects_a_wrong_kappa_target(test_hyperprior, monkeypatch):
    # dropping the diagonal term of log p(pi | alpha, kappa) must be caught
    real = hyper.sticky_log_target

    def wrong(eta, F):
        f, pi = real(eta, F)
        return (lambda a, k: f(a, k) - k * 0.5), pi

    monkeypatch.setattr(hyper, "sticky_log_target", wrong)
    rng = np.random.default_rng(0)
    K, F = 3, np.ones((2, 3), dtype=bool)
    alpha, kappa = 3.0, 3.0
    draws = np.empty(20000)
    for t in range(len(draws)):
        eta = rng.gamma(alpha + kappa * np.eye(K)[None].repeat(2, 0))
        _, alpha, kappa = hyper.update_alpha_kappa(rng, eta, F, alpha, kappa)
        draws[t] = kappa
    assert abs(_batch_z(draws, SHAPE / RATE)) > 4.0
