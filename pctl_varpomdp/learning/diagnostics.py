"""Convergence diagnostics across chains: split R-hat and effective sample size."""

from __future__ import annotations

import numpy as np


def _split(chains: np.ndarray) -> np.ndarray:
    chains = np.asarray(chains, dtype=float)
    half = chains.shape[1] // 2
    return np.concatenate([chains[:, :half], chains[:, half:2 * half]], axis=0)


def split_rhat(chains: np.ndarray) -> float:
    """Split potential scale reduction (Gelman et al., BDA3 §11.4) of draws (chains, draws).

    Each chain is cut in half so one chain also gets a value; NaN with fewer than 4 draws;
    1.0 when every draw is identical (nothing to mix).
    """
    x = _split(chains)
    m, n = x.shape
    if n < 2:
        return float("nan")
    means = x.mean(1)
    W = x.var(1, ddof=1).mean()
    B = n * means.var(ddof=1)
    if W <= 0:
        return 1.0 if B <= 0 else float("inf")
    var_plus = (n - 1) / n * W + B / n
    return float(np.sqrt(var_plus / W))


def ess(chains: np.ndarray) -> float:
    """Effective sample size of draws (chains, draws), Geyer's initial monotone sequence on the
    multi-chain autocorrelation (BDA3 §11.5).  Equals the number of draws for iid draws."""
    x = _split(chains)
    m, n = x.shape
    if n < 4:
        return float("nan")
    xc = x - x.mean(1, keepdims=True)
    W = x.var(1, ddof=1).mean()
    var_plus = (n - 1) / n * W + n * x.mean(1).var(ddof=1) / n if m > 1 else W
    if var_plus <= 0:
        return float(m * n)
    # Autocovariances per chain by FFT, averaged over chains.
    f = np.fft.rfft(xc, n=2 * n, axis=1)
    acov = np.fft.irfft(f * np.conj(f), axis=1)[:, :n] / n
    rho = 1.0 - (W - acov.mean(0)) / var_plus
    rho[0] = 1.0
    pairs = rho[: 2 * (n // 2)].reshape(-1, 2).sum(1)
    positive = np.flatnonzero(pairs <= 0)
    pairs = pairs[: positive[0]] if positive.size else pairs
    pairs = np.minimum.accumulate(pairs)
    tau = -1.0 + 2.0 * pairs.sum()
    return float(m * n / max(tau, 1.0 / np.log10(max(m * n, 10))))
