"""Batched scaled forward filtering, forward-filtering backward-sampling, and Viterbi.

B filters (candidate feature sets of one series, or several series padded to a
common length) run in one Python loop over time with (B, K) arrays.  Each filter
b has its own features ``mask[b]`` (states outside it have probability 0), a
transition matrix ``P[b]`` over them and a uniform initial distribution over
them.  Steps ``t >= lengths[b]`` are padding: flat evidence, contributing 0 to
the log-likelihood and leaving the real steps' posterior unchanged.
"""

from __future__ import annotations

import numpy as np

# Transition probabilities are floored so a filter can never lose all its mass
# (Gamma draws with tiny shapes underflow to exactly 0).
_P_FLOOR = 1e-10
# Shared evidence (one series, many candidate feature sets) is scaled by the maximum over all
# features at each step and floored at exp(-600) relative to it, so no candidate's evidence
# underflows to 0; this only raises the likelihood of feature sets that explain a step more than
# 600 nats worse than the best available feature.
_SHARED_FLOOR = -600.0


def _evidence_exact(logE, mask, lengths):
    B, T, K = logE.shape
    lengths = np.full(B, T) if lengths is None else np.asarray(lengths)
    tvalid = np.arange(T)[None, :] < lengths[:, None]
    L = np.where(mask[:, None, :], logE, -np.inf)
    m = L.max(-1)
    m = np.where(tvalid & np.isfinite(m), m, 0.0)
    E = np.exp(L - m[..., None])
    E = np.where(tvalid[..., None], E, mask[:, None, :].astype(float))
    return np.ascontiguousarray(np.transpose(E, (1, 0, 2))), m.sum(1)


def _evidence_shared(logE):
    m = logE.max(-1)
    E = np.exp(np.maximum(logE - m[:, None], _SHARED_FLOOR))
    return E, float(m.sum())


def _normalise_P(mask, P):
    own2 = mask[:, :, None] & mask[:, None, :]
    P = np.where(own2, np.maximum(P, _P_FLOOR), 0.0)
    rows = P.sum(-1, keepdims=True)
    return np.divide(P, rows, out=np.zeros_like(P), where=rows > 0)


def forward(logE, mask, P, lengths=None, *, store: bool = False, shared: bool = False):
    """Log-likelihood ``log p(y_b)`` (B,) of each filter, z marginalised.

    ``logE`` (B, T, K) log soft evidence (ignored outside ``mask``), or with ``shared`` one (T, K)
    array used by every filter (then ``lengths`` is ignored); ``mask`` (B, K) bool, ``P`` (B, K, K)
    transition weights (row-normalised over own features here), ``lengths`` (B,).
    With ``store`` also returns the filtered distributions (T, B, K) and the normalised ``P``.
    """
    mask = np.asarray(mask, dtype=bool)
    if shared:
        E, shift = _evidence_shared(logE)
    else:
        E, shift = _evidence_exact(logE, mask, lengths)
    P = _normalise_P(mask, P)
    T = E.shape[0]
    B, K = mask.shape
    init = mask / mask.sum(1, keepdims=True)
    alphas = np.empty((T, B, K)) if store else None
    cs = np.empty((T, B))
    a = init * E[0]
    c = np.add.reduce(a, 1)
    a /= c[:, None]
    cs[0] = c
    if store:
        alphas[0] = a
    single = B == 1
    P0 = P[0]
    buf = np.empty((B, 1, K))
    bv = buf[:, 0, :]
    for t in range(1, T):
        if single:
            np.matmul(a, P0, out=bv)
        else:
            np.matmul(a[:, None, :], P, out=buf)
        np.multiply(bv, E[t], out=bv)
        c = np.add.reduce(bv, 1)
        cs[t] = c
        a = alphas[t] if store else a
        np.divide(bv, c[:, None], out=a)
    loglik = np.log(cs).sum(0) + shift
    if store:
        return loglik, alphas, P
    return loglik


def ffbs(rng: np.random.Generator, logE, mask, P, lengths=None):
    """Sample state sequences from their posterior: returns ``z`` (B, T) and ``loglik`` (B,).

    Entries of ``z`` at padded steps are meaningless (callers cut at ``lengths``).
    """
    loglik, alphas, P = forward(logE, mask, P, lengths, store=True)
    T, B, K = alphas.shape
    PT = np.ascontiguousarray(np.swapaxes(P, 1, 2))
    u = rng.random((T, B))
    z = np.empty((T, B), dtype=np.intp)
    rows = np.arange(B)
    top = K - 1

    def draw(w, ut):
        cs = np.cumsum(w, axis=1)
        return np.minimum((cs <= (ut * cs[:, -1])[:, None]).sum(1), top)

    z[T - 1] = draw(alphas[T - 1], u[T - 1])
    if B == 1:
        PT0 = PT[0]
        for t in range(T - 2, -1, -1):
            z[t] = draw(alphas[t] * PT0[z[t + 1]], u[t])
    else:
        for t in range(T - 2, -1, -1):
            z[t] = draw(alphas[t] * PT[rows, z[t + 1]], u[t])
    return z.T, loglik


def viterbi(logE: np.ndarray, logP: np.ndarray, log_init: np.ndarray) -> np.ndarray:
    """Most likely state sequence (T,) for log evidence (T, K), log transitions (K, K), log initial (K,)."""
    T, K = logE.shape
    back = np.empty((T, K), dtype=np.intp)
    delta = log_init + logE[0]
    for t in range(1, T):
        s = delta[:, None] + logP
        back[t] = np.argmax(s, axis=0)
        delta = s[back[t], np.arange(K)] + logE[t]
    z = np.empty(T, dtype=np.intp)
    z[T - 1] = int(np.argmax(delta))
    for t in range(T - 1, 0, -1):
        z[t - 1] = back[t, z[t]]
    return z
