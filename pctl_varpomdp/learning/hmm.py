"""HMM inference, in one place: the sampler's batched scaled forward pass and forward-filtering
backward-sampling, and the log-space filter, forward log-likelihood and Viterbi that score fitted
models (``BpArHmm.predict``, ``segment``, the Gaussian-HMM baseline).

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
    With ``store`` also returns the filtered distributions (T, B, K) (each step up to a positive
    factor, which backward sampling does not need) and the normalised ``P``.
    """
    mask = np.asarray(mask, dtype=bool)
    if shared:
        E, shift = _evidence_shared(logE)
        every = 1                      # evidence may be exp(-600) relative: rescale every step
    else:
        E, shift = _evidence_exact(logE, mask, lengths)
        # Each step keeps at least _P_FLOOR of the mass (the best own feature has evidence 1),
        # so rescaling every 8 steps cannot underflow.
        every = 8
    P = _normalise_P(mask, P)
    T = E.shape[0]
    B, K = mask.shape
    init = mask / mask.sum(1, keepdims=True)
    alphas = np.empty((T, B, K)) if store else None
    logc = np.zeros(B)
    a = init * E[0]
    c = np.add.reduce(a, 1)
    a /= c[:, None]
    logc += np.log(c)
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
        a = alphas[t] if store else a
        np.multiply(bv, E[t], out=a)
        if t % every == 0 or t == T - 1:
            c = np.add.reduce(a, 1)
            a /= c[:, None]
            logc += np.log(c)
    loglik = logc + shift
    if store:
        return loglik, alphas, P
    return loglik


def ffbs(rng: np.random.Generator, logE, mask, P, lengths=None):
    """Sample state sequences from their posterior: returns ``z`` (B, T) and ``loglik`` (B,).

    Backward sampling draws ``z_t`` from ``alpha_t(k) P(k, z_{t+1})``.  With one uniform per step,
    the draw for every possible ``z_{t+1}`` is computed at once (vectorised over time); the
    backward loop then only looks the realised one up.  Entries of ``z`` at padded steps are
    meaningless (callers cut at ``lengths``).
    """
    loglik, alphas, P = forward(logE, mask, P, lengths, store=True)
    T, B, K = alphas.shape
    u = rng.random((T, B))
    # choice[t, b, j] = draw of z_t given z_{t+1} = j (in time blocks to bound memory)
    choice = np.empty((T, B, K), dtype=np.intp)
    block = max(1, 2_000_000 // max(B * K * K, 1))
    for s in range(0, T, block):
        w = alphas[s:s + block, :, :, None] * P[None]            # (t, B, k_current, j_next)
        cs = np.cumsum(w, axis=2)
        thr = u[s:s + block, :, None, None] * cs[:, :, -1:, :]
        choice[s:s + block] = np.minimum((cs <= thr).sum(2), K - 1)
    last = alphas[T - 1]
    cs = np.cumsum(last, axis=1)
    z = np.empty((T, B), dtype=np.intp)
    z[T - 1] = np.minimum((cs <= (u[T - 1] * cs[:, -1])[:, None]).sum(1), K - 1)
    if B == 1:
        ch = choice[:, 0, :].tolist()
        zz = [0] * T
        zz[T - 1] = int(z[T - 1, 0])
        for t in range(T - 2, -1, -1):
            zz[t] = ch[t][zz[t + 1]]
        z[:, 0] = zz
    else:
        rows = np.arange(B)
        for t in range(T - 2, -1, -1):
            z[t] = choice[t, rows, z[t + 1]]
    return z.T, loglik


# ------------------------------------------------------------------ log-space inference for scoring
# Plain functions on padded batches, as dynamax writes them: B sequences of up to T steps over K
# states, per-step transition matrices picked from a stack of M by ``steps`` (e.g. one per action),
# ``lengths`` (B,) real steps per sequence (None: all T).  Padded steps use the identity and flat
# evidence, so they change neither the likelihood nor the path.  The sampler's scaled, masked
# :func:`forward` / :func:`ffbs` above are its own fast path; these score fitted models (Viterbi
# segmentations, held-out log-likelihoods, filtered mode posteriors).

def _padded(log_evidence: np.ndarray, log_transitions: np.ndarray, steps: np.ndarray | None,
            lengths: np.ndarray | None):
    """Evidence (B, T, K) with 0 beyond each length, the stack (M + 1, K, K) with the identity last,
    and step indices (B, T) into it (column 0 unused)."""
    E = np.asarray(log_evidence, dtype=float)
    B, T, K = E.shape
    logP = np.asarray(log_transitions, dtype=float)
    if logP.ndim == 2:
        logP = logP[None]
    with np.errstate(divide="ignore"):
        stack = np.concatenate([logP, np.log(np.eye(K))[None]])
    idx = np.zeros((B, T), dtype=np.intp)
    if steps is not None:
        idx[:, 1:] = np.asarray(steps, dtype=np.intp)
    if lengths is not None:
        beyond = np.arange(T)[None, :] >= np.asarray(lengths)[:, None]
        idx[beyond] = logP.shape[0]
        E = np.where(beyond[..., None], 0.0, E)
    return E, stack, idx


def log_filter(log_evidence: np.ndarray, log_transitions: np.ndarray, log_initial: np.ndarray, *,
               steps: np.ndarray | None = None, lengths: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Filtered log posteriors ``log p(z_t | y_0..t)`` (B, T, K) and log-likelihoods ``log p(y)`` (B,).

    ``log_evidence`` (B, T, K) ``log p(y_t | z_t = k)``, ``log_transitions`` (M, K, K) or (K, K),
    ``log_initial`` (K,), ``steps`` (B, T - 1) the matrix of step t -> t+1 (None: matrix 0)."""
    from scipy.special import logsumexp  # start-up time: scipy.special loads only for scoring

    E, stack, idx = _padded(log_evidence, log_transitions, steps, lengths)
    B, T, K = E.shape
    out = np.empty((B, T, K))
    alpha = np.asarray(log_initial, dtype=float) + E[:, 0]
    for t in range(T):
        if t:
            alpha = logsumexp(alpha[:, :, None] + stack[idx[:, t]], axis=1) + E[:, t]
        out[:, t] = alpha
    loglik = logsumexp(alpha, axis=1)
    with np.errstate(invalid="ignore"):
        out -= logsumexp(out, axis=2, keepdims=True)
    return out, loglik


def forward_log_likelihood(log_evidence: np.ndarray, log_transitions: np.ndarray, log_initial: np.ndarray, *,
                           steps: np.ndarray | None = None, lengths: np.ndarray | None = None) -> np.ndarray:
    """``log p(y)`` (B,), the states marginalised (arguments as for :func:`log_filter`)."""
    return log_filter(log_evidence, log_transitions, log_initial, steps=steps, lengths=lengths)[1]


def viterbi(log_evidence: np.ndarray, log_transitions: np.ndarray, log_initial: np.ndarray, *,
            steps: np.ndarray | None = None, lengths: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Most likely state paths (B, T) (entries beyond a length repeat the last real state) and their
    joint log probabilities ``max_z log p(y, z)`` (B,) (arguments as for :func:`log_filter`)."""
    E, stack, idx = _padded(log_evidence, log_transitions, steps, lengths)
    B, T, K = E.shape
    back = np.empty((B, T, K), dtype=np.min_scalar_type(K))
    delta = np.asarray(log_initial, dtype=float) + E[:, 0]
    for t in range(1, T):
        scores = delta[:, :, None] + stack[idx[:, t]]                       # (B, K_from, K_to)
        arg = np.argmax(scores, axis=1)
        back[:, t] = arg
        delta = np.take_along_axis(scores, arg[:, None, :], axis=1)[:, 0] + E[:, t]
    rows = np.arange(B)
    z = np.empty((B, T), dtype=np.intp)
    z[:, T - 1] = np.argmax(delta, axis=1)
    best = delta[rows, z[:, T - 1]]
    for t in range(T - 1, 0, -1):
        z[:, t - 1] = back[rows, t, z[:, t]]
    return z, best
