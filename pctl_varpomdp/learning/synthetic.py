"""Synthetic AR-HMM data with known modes (shared and series-specific) for tests and benchmarks."""

from __future__ import annotations

import numpy as np


def random_modes(rng: np.random.Generator, K: int, dim: int, order: int, *, spread: float = 3.0,
                 noise: float = 0.3, radius: float = 0.6):
    """K stable VAR(order) modes: ``lags`` (K, r, n, n) with spectral radius about ``radius``,
    ``offsets`` (K, n) so that stationary means are ``spread`` apart, ``covs`` (K, n, n)."""
    lags = np.zeros((K, order, dim, dim))
    for k in range(K):   # model construction, not a hot path
        for i in range(order):
            Q, _ = np.linalg.qr(rng.standard_normal((dim, dim)))
            lags[k, i] = (radius / order) * Q * rng.uniform(0.5, 1.0, size=dim)[None, :]
    means = spread * rng.standard_normal((K, dim))
    offsets = np.einsum("kij,kj->ki", np.eye(dim)[None] - lags.sum(1), means)
    G = rng.standard_normal((K, dim, dim)) * 0.3
    covs = noise ** 2 * (np.eye(dim)[None] + G @ np.swapaxes(G, 1, 2) / dim)
    return lags, offsets, covs


def sample_series(rng: np.random.Generator, lags, offsets, covs, features: np.ndarray, lengths,
                  *, mean_duration: float = 50.0):
    """Series from an AR-HMM whose series i uses the modes ``features[i]`` (bool (N, K)) with sticky
    uniform switching (mean dwell ``mean_duration`` steps).  Returns ``(series, labels)``: lists of
    (T_i, n) arrays and (T_i,) int arrays with -1 on the first r (conditioning) rows."""
    K, r, n, _ = lags.shape
    L = np.linalg.cholesky(covs)
    stay = 1.0 - 1.0 / mean_duration
    series, labels = [], []
    for i, Ti in enumerate(lengths):
        own = np.flatnonzero(features[i])
        y = np.zeros((Ti, n))
        z = np.full(Ti, -1)
        k = rng.choice(own)
        mean0 = np.linalg.solve(np.eye(n) - lags[k].sum(0), offsets[k])
        y[:r] = mean0 + 0.1 * rng.standard_normal((r, n))
        for t in range(r, Ti):   # simulation over time
            if t > r and rng.random() > stay and own.size > 1:
                k = rng.choice(own[own != k])
            z[t] = k
            hist = y[t - r:t][::-1]
            y[t] = np.einsum("inm,im->n", lags[k], hist) + offsets[k] + L[k] @ rng.standard_normal(n)
        series.append(y)
        labels.append(z)
    return series, labels
