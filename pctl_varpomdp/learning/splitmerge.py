"""Split-merge moves for the BP-AR-HMM (after Hughes, Fox & Sudderth 2012), on the collapsed target.

Two anchor rows t1 != t2 are drawn (t1 from a state-dependent mixture that favours small
features, t2 uniformly; the anchor probabilities enter the ratio).  Equal features -> propose
splitting it into (a = t1's, b = t2's); different -> propose merging them.  The split proposal is
a sequential allocation over the owner series (anchors' series first, others in random order):
for each series, the rows of the feature are reassigned to {a, b} by forward-filtering
backward-sampling a two-state sticky chain whose emissions are the (Gaussian-approximated) MNIW
predictives of the data allocated so far, seeded by t1's neighbourhood for a and by a
down-weighted fit of the other rows for b; the series' ownership of a/b is drawn where the data
leave it open.  The merge is deterministic; its acceptance needs the probability that the
split proposal would have produced the current configuration, computed by the same routine.

The target is ``log p(F) + sum_i log p(z_i | f_i) + sum_k log p(Y_k | z)`` with eta and theta
integrated out (features distinguished by their data, so without the ``K_h!`` class term); eta
and theta are re-drawn from their conditionals right after these moves.  While ``state.inv_temp``
is below 1 (annealing in the burn-in only, :func:`.chain.run_chain`) the Hastings factor (proposal
and anchor probabilities) is weighted by it, as Hughes, Fox & Sudderth do: early moves are judged
by the target alone.
"""

from __future__ import annotations

import math

import numpy as np

from . import hyper, mniw

_RHO = 0.9          # proposal stickiness between consecutive rows
_SEED_HALF = 5      # anchor neighbourhood (rows either side) that seeds a's emissions
_B_SEED_WEIGHT = 0.2   # weight of the other rows' statistics seeding b's emissions


def _feature_log_marginal(state, rows: np.ndarray) -> float:
    prior = state.data.prior
    stats = mniw.stats_of_rows(state.data.X[rows], state.data.n)
    post = mniw.posterior(prior, *stats)
    return float(mniw.log_marginal(prior, post, stats[0])[0])


def _structure_log_prob(state, z: np.ndarray, F: np.ndarray) -> float:
    counts = hyper.transition_counts(z, state.series_of, state.pair_from, state.data.N, F.shape[1])
    return (hyper.log_p_F(F, state.gamma, state.c, equivalence_class=False)
            + float(hyper.log_p_z(counts, F, state.alpha, state.kappa).sum()))


def _predictive_log_lik(state, stats, X: np.ndarray) -> np.ndarray:
    """Gaussian approximation of the MNIW posterior predictive of rows ``X = [Y, Psi]`` (T, n+d) given
    statistics ``stats``: mean ``M_N psi``, covariance ``S_N / (nu_N - n + 1) * (1 + psi^T K_N^{-1} psi)``
    (the Student-t's scale), so modes estimated from few rows do not claim rows overconfidently."""
    prior, n = state.data.prior, state.data.n
    post = mniw.posterior(prior, *stats)
    M, Kp, S, nu = post.M[0], post.Kp[0], post.S[0], float(post.nu[0])
    Y, Psi = X[:, :n], X[:, n:]
    h = 1.0 + np.einsum("td,td->t", Psi @ np.linalg.inv(Kp), Psi)
    L = np.linalg.cholesky(S / (nu - n + 1.0))
    R = np.linalg.solve(L, (Y - Psi @ M.T).T)
    return (-0.5 * np.einsum("nt,nt->t", R, R) / h - 0.5 * n * np.log(h)
            - np.log(np.diag(L)).sum() - 0.5 * n * np.log(2.0 * np.pi))


def _add(stats, X, n):
    if X.shape[0] == 0:
        return stats
    new = mniw.stats_of_rows(X, n)
    return tuple(a + b for a, b in zip(stats, new))


def _sigmoid(x: float) -> float:
    x = max(min(x, 700.0), -700.0)
    return 1.0 / (1.0 + math.exp(-x))


def _two_state(rng, ll: np.ndarray, linked: np.ndarray, forced_lab):
    """FFBS of a two-state sticky chain (label 0 = a, 1 = b); returns labels and their log proposal probability."""
    m = ll.shape[0]
    dlt = (ll[:, 0] - ll[:, 1]).tolist()
    link = linked.tolist()
    f = [0.0] * m
    prev = 0.5
    for j in range(m):
        p = (_RHO * prev + (1.0 - _RHO) * (1.0 - prev)) if link[j] else 0.5
        f[j] = _sigmoid(math.log(p / (1.0 - p)) + dlt[j])
        prev = f[j]
    lab = np.empty(m, dtype=np.intp) if forced_lab is None else forced_lab
    u = rng.random(m).tolist() if forced_lab is None else None
    logq = 0.0
    nxt = -1
    for j in range(m - 1, -1, -1):
        fa = f[j]
        if nxt >= 0 and link[j + 1]:
            ta, tb = (_RHO, 1.0 - _RHO) if nxt == 0 else (1.0 - _RHO, _RHO)
            pa = fa * ta / (fa * ta + (1.0 - fa) * tb)
        else:
            pa = fa
        if forced_lab is None:
            lab[j] = 0 if u[j] < pa else 1
        nxt = int(lab[j])
        pr = pa if nxt == 0 else 1.0 - pa
        logq += math.log(max(pr, 1e-300))
    return lab, logq


def _allocate(state, rng, rows_k: np.ndarray, owners: np.ndarray, t1: int, t2: int,
              forced_lab=None, forced_f=None):
    """Split proposal of the feature whose rows are ``rows_k`` (sorted) and owners ``owners``.

    Returns labels (len(rows_k),) in {0, 1}, ownership (len(owners), 2) bool, log proposal probability.
    With ``forced_*`` given, evaluates the probability of that configuration instead of sampling.
    """
    d, n = state.data, state.data.n
    series = state.series_of[rows_k]
    s1, s2 = int(state.series_of[t1]), int(state.series_of[t2])
    rest = [int(s) for s in owners if s != s1 and s != s2]
    order = [s1] + ([s2] if s2 != s1 else []) + [rest[j] for j in rng.permutation(len(rest))]
    near1 = (series == s1) & (np.abs(rows_k - t1) <= _SEED_HALF)
    empty = (np.zeros(1), np.zeros((1, n, n)), np.zeros((1, n, d.X.shape[1] - n)),
             np.zeros((1, d.X.shape[1] - n, d.X.shape[1] - n)))
    # a starts from t1's neighbourhood; b from a down-weighted fit of all the other rows, so that a
    # small distinct group around t1 is split off a large feature with high probability.
    rest_stats = _add(empty, d.X[rows_k[~near1]], n)
    run = [_add(empty, d.X[rows_k[near1]], n), tuple(_B_SEED_WEIGHT * v for v in rest_stats)]
    lab_all = np.zeros(rows_k.size, dtype=np.intp)
    own_pos = {int(s): j for j, s in enumerate(owners)}
    fab = np.zeros((owners.size, 2), dtype=bool)
    logq = 0.0
    lo = np.searchsorted(series, order, side="left")
    hi = np.searchsorted(series, order, side="right")
    for s, a, b in zip(order, lo, hi):   # loop over owner series (sequential allocation)
        rows = rows_k[a:b]
        used = [False, False]
        if rows.size:
            Xr = d.X[rows]
            ll = np.stack([_predictive_log_lik(state, run[0], Xr), _predictive_log_lik(state, run[1], Xr)], axis=1)
            ll[rows == t1, 1] = -1e30
            ll[rows == t2, 0] = -1e30
            linked = np.concatenate([[False], np.diff(rows) == 1])
            lab, lq = _two_state(rng, ll, linked, None if forced_lab is None else forced_lab[a:b])
            logq += lq
            lab_all[a:b] = lab
            used = [bool(np.any(lab == 0)), bool(np.any(lab == 1))]
            run[0] = _add(run[0], d.X[rows[lab == 0]], n)
            run[1] = _add(run[1], d.X[rows[lab == 1]], n)
        j = own_pos[s]
        if used[0] and used[1]:
            fab[j] = True
        elif used[0] or used[1]:
            other = 1 if used[0] else 0
            fab[j, 1 - other] = True
            fab[j, other] = (rng.random() < 0.5) if forced_f is None else bool(forced_f[j, other])
            logq += math.log(0.5)
        else:
            if forced_f is None:
                choice = rng.integers(3)
                fab[j] = [(True, False), (False, True), (True, True)][choice]
            else:
                fab[j] = forced_f[j]
            logq += math.log(1.0 / 3.0)
    return lab_all, fab, logq


def _anchor_log_prob(z_counts: np.ndarray, k: int, T: int) -> float:
    """log q(t1) for a row t1 of feature k: half uniform over rows, half a uniform used feature then a
    uniform row of it (so small features are anchored often enough to be merged away)."""
    used = int((z_counts > 0).sum())
    return float(np.log(0.5 / T + 0.5 / (used * z_counts[k])))


def split_merge(state) -> bool:
    """One split-or-merge trial; returns whether it was accepted.

    Anchors: t1 from the mixture of :func:`_anchor_log_prob`, t2 uniform over rows; the
    anchor probability of t1 differs between the two states and enters the acceptance ratio.
    """
    rng, z = state.rng, state.z
    T = z.size
    counts = np.bincount(z[z >= 0], minlength=state.K)
    if rng.random() < 0.5:
        t1 = int(rng.integers(T))
    else:
        used = np.flatnonzero(counts > 0)
        k = used[rng.integers(used.size)]
        rows = np.flatnonzero(z == k)
        t1 = int(rows[rng.integers(rows.size)])
    t2 = int(rng.integers(T))
    if t1 == t2 or z[t1] < 0 or z[t2] < 0:
        return False
    k1, k2 = int(z[t1]), int(z[t2])
    if k1 == k2:
        return _split(state, rng, k1, t1, t2, counts)
    return _merge(state, rng, k1, k2, t1, t2, counts)


def _split(state, rng, k, t1, t2, counts) -> bool:
    z, F, K = state.z, state.F, state.K
    rows_k = np.flatnonzero(z == k)
    owners = np.flatnonzero(F[:, k])
    lab, fab, logq = _allocate(state, rng, rows_k, owners, t1, t2)
    Fs = np.zeros((F.shape[0], K + 1), dtype=bool)
    Fs[:, :K] = F
    Fs[:, k] = False
    Fs[owners, k] = fab[:, 0]
    Fs[owners, K] = fab[:, 1]
    zs = z.copy()
    zs[rows_k[lab == 1]] = K
    new = (_structure_log_prob(state, zs, Fs) + _feature_log_marginal(state, rows_k[lab == 0])
           + _feature_log_marginal(state, rows_k[lab == 1]))
    old = _structure_log_prob(state, z, F) + _feature_log_marginal(state, rows_k)
    c_new = np.append(counts, 0)
    c_new[k] = int((lab == 0).sum())
    c_new[K] = int((lab == 1).sum())
    anchors = _anchor_log_prob(c_new, k, z.size) - _anchor_log_prob(counts, k, z.size)
    if np.log(rng.random()) >= new - old + state.inv_temp * (anchors - logq):
        return False
    state.F, state.z = Fs, zs
    state.invalidate()
    state.A = np.concatenate([state.A, state.A[k:k + 1]])
    state.L = np.concatenate([state.L, state.L[k:k + 1]])
    state.logE = np.concatenate([state.logE, state.logE[:, k:k + 1]], axis=1)
    eta = np.zeros((F.shape[0], K + 1, K + 1))
    eta[:, :K, :K] = state.eta
    state.eta = eta
    return True


def _merge(state, rng, ka, kb, t1, t2, counts) -> bool:
    z, F = state.z, state.F
    rows_k = np.flatnonzero((z == ka) | (z == kb))
    owners = np.flatnonzero(F[:, ka] | F[:, kb])
    forced_lab = (z[rows_k] == kb).astype(np.intp)
    forced_f = F[owners][:, [ka, kb]]
    _, _, logq = _allocate(state, rng, rows_k, owners, t1, t2, forced_lab, forced_f)
    Fm = F.copy()
    Fm[:, ka] |= F[:, kb]
    Fm = np.delete(Fm, kb, axis=1)
    zm = z.copy()
    zm[zm == kb] = ka
    zm[zm > kb] -= 1
    new = _structure_log_prob(state, zm, Fm) + _feature_log_marginal(state, rows_k)
    old = (_structure_log_prob(state, z, F) + _feature_log_marginal(state, rows_k[forced_lab == 0])
           + _feature_log_marginal(state, rows_k[forced_lab == 1]))
    c_new = counts.copy()
    c_new[ka] += c_new[kb]
    c_new = np.delete(c_new, kb)
    anchors = _anchor_log_prob(c_new, ka if ka < kb else ka - 1, z.size) - _anchor_log_prob(counts, ka, z.size)
    if np.log(rng.random()) >= new - old + state.inv_temp * (anchors + logq):
        return False
    state.F, state.z = Fm, zm
    state.invalidate()
    state.A = np.delete(state.A, kb, axis=0)
    state.L = np.delete(state.L, kb, axis=0)
    state.logE = np.delete(state.logE, kb, axis=1)
    state.eta = np.delete(np.delete(state.eta, kb, axis=1), kb, axis=2)
    return True
