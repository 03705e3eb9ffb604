"""Beta-process / sticky-transition prior terms and hyperparameter moves (vectorised over series).

Shapes: N series, K features; ``F`` (N, K) bool feature matrix; ``counts`` (N, K, K)
transition counts ``N_jk`` within each series.
"""

from __future__ import annotations

import numpy as np
from scipy.special import betaln, gammaln

# Gamma(shape, rate) hyperprior of gamma, c, alpha and kappa (the published sampler's default).
HYPER_SHAPE = 0.01
HYPER_RATE = 0.01
_RW_SHAPE = 10.0   # Gamma random-walk proposals with mean = current value, CV = 1/sqrt(10)


def transition_counts(z: np.ndarray, series_of: np.ndarray, pair_from: np.ndarray, N: int, K: int) -> np.ndarray:
    """``counts[i, j, k]`` = number of steps t of series i with z_t = j, z_{t+1} = k (N, K, K).

    ``pair_from`` lists the global rows t whose successor t+1 is in the same series.
    """
    a, b = z[pair_from], z[pair_from + 1]
    ok = (a >= 0) & (b >= 0)
    flat = (series_of[pair_from[ok]] * K + a[ok]) * K + b[ok]
    return np.bincount(flat, minlength=N * K * K).reshape(N, K, K).astype(float)


def log_p_z(counts: np.ndarray, F: np.ndarray, alpha: float, kappa: float) -> np.ndarray:
    """Collapsed ``log p(z_i | f_i, alpha, kappa)`` per series (N,), eta integrated out, including the
    uniform initial state over own features (``-log K_i``)."""
    N, K, _ = counts.shape
    own2 = F[:, :, None] & F[:, None, :]
    lam = np.where(own2, alpha + kappa * np.eye(K)[None], 0.0)
    Ki = F.sum(1)
    row_lam = np.where(F, Ki[:, None] * alpha + kappa, 1.0)
    row_tot = row_lam + counts.sum(-1)
    per_row = gammaln(row_lam) - gammaln(row_tot)
    safe = np.where(own2, lam, 1.0)
    cell = np.where(own2, gammaln(counts + safe) - gammaln(safe), 0.0)
    rows = np.where(F, per_row + cell.sum(-1), 0.0)
    return rows.sum(-1) - np.log(Ki)


def harmonic(c: float, N: int) -> float:
    """``sum_{i=1..N} c / (c + i - 1)``."""
    return float(np.sum(c / (c + np.arange(N))))


def log_p_F(F: np.ndarray, gamma: float, c: float, *, equivalence_class: bool = True) -> float:
    """Two-parameter IBP ``log p(F | gamma, c)`` (features with at least one owner).

    With ``equivalence_class`` the ``- sum_h ln K_h!`` term of the left-ordered class is included;
    split-merge works on features distinguished by their data and leaves it out.
    """
    N = F.shape[0]
    m = F.sum(0)
    m = m[m > 0]
    Kp = m.size
    out = Kp * np.log(gamma * c) - gamma * harmonic(c, N) + float(betaln(m, N - m + c).sum())
    if equivalence_class and Kp:
        _, mult = np.unique(F[:, F.sum(0) > 0].T, axis=0, return_counts=True)
        out -= float(gammaln(mult + 1.0).sum())
    return float(out)


def log_gamma_prior(x: float) -> float:
    """Log density of the Gamma(HYPER_SHAPE, rate HYPER_RATE) hyperprior."""
    return float(HYPER_SHAPE * np.log(HYPER_RATE) - gammaln(HYPER_SHAPE) + (HYPER_SHAPE - 1) * np.log(x)
                 - HYPER_RATE * x)


def _rw_log_q(to: float, frm: float) -> float:
    """Log density of the Gamma random-walk proposal ``to ~ Gamma(s, scale=frm/s)``."""
    s = _RW_SHAPE
    return float(s * np.log(s / frm) - gammaln(s) + (s - 1) * np.log(to) - s * to / frm)


def _mh_positive(rng, x: float, log_target) -> float:
    prop = float(rng.gamma(_RW_SHAPE, x / _RW_SHAPE))
    if not np.isfinite(prop) or prop <= 1e-8 or prop > 1e8:
        return x
    log_r = log_target(prop) - log_target(x) + _rw_log_q(x, prop) - _rw_log_q(prop, x)
    return prop if np.log(rng.random()) < log_r else x


def sticky_log_target(eta: np.ndarray, F: np.ndarray):
    """Return ``f(alpha, kappa)`` = log p(pi | alpha, kappa) summed over every own row of every series,
    with ``pi`` the row-normalised ``eta`` (N, K, K) over own features (Dirichlet rows)."""
    N, K, _ = eta.shape
    own2 = F[:, :, None] & F[:, None, :]
    e = np.where(own2, eta, 0.0)
    tot = e.sum(-1, keepdims=True)
    pi = np.divide(e, tot, out=np.zeros_like(e), where=tot > 0)
    logpi = np.log(np.maximum(pi, 1e-300))
    S1 = float(np.where(own2, logpi, 0.0).sum())
    diag = np.diagonal(logpi, axis1=1, axis2=2)
    S2 = float(np.where(F, diag, 0.0).sum())
    Ki = F.sum(1).astype(float)

    def f(alpha: float, kappa: float) -> float:
        per = Ki * (gammaln(Ki * alpha + kappa) - (Ki - 1) * gammaln(alpha) - gammaln(alpha + kappa))
        return float(per.sum() + (alpha - 1) * S1 + kappa * S2)

    return f, pi


def update_alpha_kappa(rng, eta, F, alpha, kappa, *, sample_alpha=True, sample_kappa=True):
    """MH for alpha and kappa given the normalised transitions, then the row scales
    ``s_j ~ Gamma(K_i alpha + kappa)`` again.  Returns ``(eta, alpha, kappa)``."""
    f, pi = sticky_log_target(eta, F)
    if sample_alpha:
        alpha = _mh_positive(rng, alpha, lambda a: f(a, kappa) + log_gamma_prior(a))
    if sample_kappa:
        kappa = _mh_positive(rng, kappa, lambda k: f(alpha, k) + log_gamma_prior(k))
    Ki = F.sum(1)
    s = rng.gamma(np.where(F, Ki[:, None] * alpha + kappa, 1.0))
    return s[:, :, None] * pi, alpha, kappa


def update_gamma(rng, F, c: float) -> float:
    """Gibbs: ``gamma | c, F ~ Gamma(a + K+, b + sum_i c / (c + i - 1))``."""
    Kp = int((F.sum(0) > 0).sum())
    return float(rng.gamma(HYPER_SHAPE + Kp, 1.0 / (HYPER_RATE + harmonic(c, F.shape[0]))))


def update_c(rng, F, gamma: float, c: float) -> float:
    """MH on ``log p(F | gamma, c) ∝ K+ ln c - gamma H_N(c) + sum_k ln B(m_k, N - m_k + c)``."""
    N = F.shape[0]
    m = F.sum(0)
    m = m[m > 0]

    def target(cc: float) -> float:
        return float(m.size * np.log(cc) - gamma * harmonic(cc, N) + betaln(m, N - m + cc).sum()
                     + log_gamma_prior(cc))

    return _mh_positive(rng, c, target)


def sample_eta(rng, counts: np.ndarray, F: np.ndarray, alpha: float, kappa: float) -> np.ndarray:
    """Gibbs: ``pi_j ~ Dir(N_j + alpha + kappa e_j)`` over own features, ``s_j ~ Gamma(K_i alpha + kappa)``,
    ``eta_j = s_j pi_j`` (N, K, K), zero outside own features."""
    N, K, _ = counts.shape
    own2 = F[:, :, None] & F[:, None, :]
    shape = np.where(own2, counts + alpha + kappa * np.eye(K)[None], 1.0)
    G = np.where(own2, rng.gamma(shape), 0.0)
    tot = G.sum(-1, keepdims=True)
    pi = np.divide(G, tot, out=np.zeros_like(G), where=tot > 0)
    Ki = F.sum(1)
    s = rng.gamma(np.where(F, Ki[:, None] * alpha + kappa, 1.0))
    return s[:, :, None] * pi


def prior_eta_rows(rng, alpha: float, kappa: float, k: np.ndarray, K: int):
    """Prior draws of a feature's transition weights: ``row[b, j] ~ Gamma(alpha + kappa [j == k_b])`` and
    ``col[b, j] ~ Gamma(alpha + kappa [j == k_b])`` for features ``k`` (B,) -> two (B, K) arrays."""
    k = np.asarray(k)
    shape = alpha + kappa * (np.arange(K)[None, :] == k[:, None])
    return rng.gamma(shape), rng.gamma(shape)
