"""Synthetic AR-HMM data with known modes (shared and series-specific) for tests and benchmarks."""

from __future__ import annotations

import numpy as np

from pctl_varpomdp.model.intervals import estimate_transitions
from pctl_varpomdp.model.sparse import dense_csr
from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp

from .build import state_names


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


def mocap_like(rng: np.random.Generator, *, num_behaviours: int = 12, dim: int = 12,
               lengths=(1000,) * 6, behaviours_per_series: tuple[int, int] = (5, 8),
               dwell: tuple[int, int] = (40, 200), similarity: float = 0.5, spread: float = 1.0,
               noise: float = 0.05, noise_df: float = 5.0, drift: float = 0.3):
    """Stress data shaped like joint-angle motion capture of exercises (not a real data set, and
    deliberately not an AR-HMM: the sampler's model is misspecified as it is on real data).

    Each behaviour is a set of ``dim // 2`` limit-cycle oscillators (channel pairs, mixed by one
    fixed rotation of the channels) around its own posture: per pair a phase advance ``w`` rad per frame (10% jitter)
    and an amplitude the radius relaxes to (rate 0.1 per frame).  Frequencies and amplitudes
    blend (weight ``similarity``) values shared by all behaviours with the behaviour's own;
    postures are ``spread`` mean amplitudes apart on average.  Innovations are Student-t with
    ``noise_df`` degrees of freedom (0: Gaussian), standard deviation ``noise`` times the mean
    amplitude; every channel carries a slow sinusoidal drift of ``drift`` of its standard
    deviation; channels get unequal units (scales 2..40, offsets).  Series i uses a random subset
    of ``behaviours_per_series`` behaviours (every behaviour in some series, several shared), with
    segment lengths uniform in ``dwell``, visited in shuffled rounds.  Returns ``(series, labels)`` (labels -1 on row 0).
    """
    K, n = num_behaviours, dim
    pairs = n // 2
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    w = similarity * rng.uniform(0.1, 0.6, pairs) + (1 - similarity) * rng.uniform(0.1, 0.6, (K, pairs))
    amp = similarity * rng.uniform(0.3, 1.0, pairs) + (1 - similarity) * rng.uniform(0.0, 1.0, (K, pairs))
    postures = spread * rng.standard_normal((K, n)) / np.sqrt(n)
    N = len(lengths)
    lo, hi = behaviours_per_series
    features = np.zeros((N, K), dtype=bool)
    for i in range(N):   # construction, once per series
        features[i, rng.choice(K, size=int(rng.integers(lo, hi + 1)), replace=False)] = True
    for k in np.flatnonzero(~features.any(0)):
        features[rng.integers(N), k] = True
    units = np.exp(rng.uniform(np.log(2.0), np.log(40.0), n))
    shift = rng.uniform(-90.0, 90.0, n)
    period = rng.uniform(400.0, 3000.0, n)
    phase0 = rng.uniform(0, 2 * np.pi, n)
    t_scale = np.sqrt((noise_df - 2.0) / noise_df) if noise_df > 2 else 1.0
    series, labels = [], []
    for Ti in lengths:
        own = np.flatnonzero(features[i := len(series)])
        z = np.empty(Ti, dtype=int)
        t, order = 0, []
        while t < Ti:     # segments: the series' behaviours in shuffled rounds (a routine)
            if not order:
                order = rng.permutation(own).tolist()
            d = int(rng.integers(dwell[0], dwell[1] + 1))
            z[t:t + d] = order.pop()
            t += d
        e = rng.standard_normal((Ti, n)) * t_scale
        if noise_df > 0:
            e /= np.sqrt(rng.chisquare(noise_df, size=(Ti, 1)) / noise_df)
        e *= noise * amp.mean()
        u = np.zeros((Ti, n))       # oscillator coordinates, pairs (2j, 2j+1)
        radius = amp[z[0]].copy()
        jitter = rng.standard_normal((Ti, pairs))
        angle = rng.uniform(0, 2 * np.pi, pairs)
        for t in range(Ti):   # simulation over time
            k = z[t]
            radius += 0.1 * (amp[k] - radius)
            angle += w[k] * (1.0 + 0.1 * jitter[t])
            u[t, 0:2 * pairs:2] = radius * np.cos(angle)
            u[t, 1:2 * pairs:2] = radius * np.sin(angle)
        x = postures[z] + u @ Q.T + e
        tt = np.arange(Ti)[:, None]
        y = x + drift * np.std(x, axis=0) * np.sin(2 * np.pi * tt / period + phase0)
        series.append(y * units + shift)
        z[0] = -1
        labels.append(z)
    return series, labels


def chain_counts(rng: np.random.Generator, P: np.ndarray, b0: np.ndarray, num_series: int, length: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Counts of ``num_series`` runs of ``length`` states of the chain ``P`` (K, K) started from ``b0``:
    (1, K, K) transition counts and (K,) first-state counts, as a learner would record them. All
    series step together (one inverse-CDF draw per step for every series)."""
    K = P.shape[0]
    cum = np.cumsum(P, axis=1)
    z = np.minimum(np.searchsorted(np.cumsum(b0), rng.random(num_series), side="right"), K - 1)
    initial = np.bincount(z, minlength=K)
    counts = np.zeros((1, K, K), dtype=np.int64)
    for _ in range(length - 1):   # time steps; the series are vectorised
        nxt = np.minimum((rng.random(num_series)[:, None] > cum[z]).sum(axis=1), K - 1)
        np.add.at(counts[0], (z, nxt), 1)
        z = nxt
    return counts, initial


def counts_model(counts: np.ndarray, initial: np.ndarray, delta: float, goal: int):
    """The action-free interval VAR-POMDP a learner would build from (1, K, K) ``counts`` and (K,)
    first-mode counts ``initial`` (states ``m0..``, label ``goal`` on state ``goal``, 1-D AR(0)
    emissions that only make it partially observable)."""
    est = estimate_transitions(counts, delta)
    K = counts.shape[1]
    obs = ObservationModel(lags=np.zeros((K, 0, 1, 1)), offsets=np.arange(K, dtype=float)[:, None],
                           covs=np.ones((K, 1, 1)))
    return VarPomdp(states=state_names(K), actions=("default",), transitions=(dense_csr(est.point[0]),),
                    transitions_lower=(dense_csr(est.lower[0]),), transitions_upper=(dense_csr(est.upper[0]),),
                    labels={"goal": np.arange(K) == goal}, initial_belief=initial / initial.sum(),
                    observations=obs, delta=delta,
                    metadata={"initial_counts": initial.tolist(), "initial_belief": "empirical first modes"})
