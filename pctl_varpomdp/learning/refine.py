"""Greedy merge refinement of the reported sample (a point-estimate step, not an MCMC move).

Instantiated-parameter samplers keep small "mimic" features: a mode fitted to a handful of
rows has a collapsed covariance and re-claims those rows at every sweep, although merging it
into the mode it mimics raises the collapsed posterior.  Split-merge proposals rarely find the
exact subset.  After sampling, the reported sample is therefore refined by merging, one pair at
a time, the two features whose merge most increases the collapsed joint log probability
``log p(F) + sum_i log p(z_i | f_i) + sum_k log p(Y_k | z)``, until no merge increases it.
Features that merge badly (leftovers mixing rows of several modes) are tried for dissolution:
each of their rows moves to the series' own feature whose posterior-mean mode explains it best,
kept only if the collapsed joint increases.  Merges and dissolutions alternate until neither
helps.  The result never has a lower collapsed joint probability than the sample it starts from.
With ``small`` (the estimator's final step) only features of fewer than ``small`` rows are merged
or dissolved: the mimic features this step is for; merging two well-supported features, which the
collapsed joint of a misspecified model can favour, is left to the sampler's split-merge moves.
"""

from __future__ import annotations

import numpy as np

from . import hyper, mniw
from .emission import log_evidence


def collapsed_log_joint(data, z, F, hyp, series_of, pair_from, stats=None) -> float:
    """Collapsed joint (without hyperpriors) of ``z`` (Ttot,) and ``F`` (N, K) under ``hyp``."""
    K = F.shape[1]
    prior = data.prior
    count, YY, YP, PP = stats if stats is not None else mniw.stats_from_assignment(data.X, z, K, data.n)
    used = count > 0
    post = mniw.posterior(prior, count[used], YY[used], YP[used], PP[used])
    lml = float(mniw.log_marginal(prior, post, count[used]).sum())
    counts = hyper.transition_counts(z, series_of, pair_from, data.N, K)
    return (lml + float(hyper.log_p_z(counts, F, hyp["alpha"], hyp["kappa"]).sum())
            + hyper.log_p_F(F, hyp["gamma"], hyp["c"]))


def greedy_merge(data, z, F, hyp, series_of, pair_from, *, max_rounds: int = 200, small=None):
    """Merge feature pairs while the collapsed joint increases (with ``small``: only pairs of which
    one feature has fewer than ``small`` rows).  Returns ``(z, F, n_merges)``."""
    z, F = z.copy(), F.copy()
    prior, n = data.prior, data.n
    merges = 0
    for _ in range(max_rounds):
        K = F.shape[1]
        if K < 2:
            break
        stats = mniw.stats_from_assignment(data.X, z, K, n)
        count, YY, YP, PP = stats
        post = mniw.posterior(prior, count, YY, YP, PP)
        lml = mniw.log_marginal(prior, post, count)
        a, b = np.triu_indices(K, 1)
        pc = count[a] + count[b]
        ppost = mniw.posterior(prior, pc, YY[a] + YY[b], YP[a] + YP[b], PP[a] + PP[b])
        d_lml = mniw.log_marginal(prior, ppost, pc) - lml[a] - lml[b]
        if small is not None:
            d_lml = np.where(np.minimum(count[a], count[b]) < small, d_lml, -np.inf)
        counts = hyper.transition_counts(z, series_of, pair_from, data.N, K)
        base = float(hyper.log_p_z(counts, F, hyp["alpha"], hyp["kappa"]).sum()) + \
            hyper.log_p_F(F, hyp["gamma"], hyp["c"])
        best, best_gain = None, 0.0
        # Structure terms per candidate pair; only pairs whose data term is not hopeless.
        order = np.argsort(-d_lml)
        for j in order:
            if d_lml[j] + 200.0 < best_gain:   # the structure terms cannot recover this much
                break
            ka, kb = int(a[j]), int(b[j])
            Fm, cm = _merged(F, counts, ka, kb)
            s = float(hyper.log_p_z(cm, Fm, hyp["alpha"], hyp["kappa"]).sum()) + \
                hyper.log_p_F(Fm, hyp["gamma"], hyp["c"])
            gain = d_lml[j] + s - base
            if gain > best_gain:
                best, best_gain = (ka, kb), gain
        if best is None:
            break
        ka, kb = best
        F, _ = _merged(F, None, ka, kb)
        z = np.where(z == kb, ka, z)
        z = np.where(z > kb, z - 1, z)
        merges += 1
    return z, F, merges


def _merged(F, counts, ka, kb):
    Fm = F.copy()
    Fm[:, ka] |= F[:, kb]
    Fm = np.delete(Fm, kb, axis=1)
    if counts is None:
        return Fm, None
    c = counts.copy()
    c[:, ka, :] += c[:, kb, :]
    c[:, :, ka] += c[:, :, kb]
    c = np.delete(np.delete(c, kb, axis=1), kb, axis=2)
    return Fm, c


def dissolve(data, z, F, hyp, series_of, pair_from, *, small=None):
    """Try dissolving each feature (smallest first; with ``small`` only those of fewer rows); keep
    dissolutions that raise the collapsed joint.  Returns ``(z, F, n_dissolved)``."""
    z, F = z.copy(), F.copy()
    n = data.n
    done = 0
    current = collapsed_log_joint(data, z, F, hyp, series_of, pair_from)
    tried = set()
    while True:
        K = F.shape[1]
        count = np.bincount(z[z >= 0], minlength=K)
        cands = [j for j in np.argsort(count, kind="stable").tolist()
                 if j not in tried and (small is None or count[j] < small)]
        if not cands or K < 2:
            break
        k = cands[0]
        rows = np.flatnonzero(z == k)
        own = F[series_of[rows]].copy()
        own[:, k] = False
        if rows.size and not own.any(1).all():
            tried.add(k)
            continue
        stats = mniw.stats_from_assignment(data.X, z, K, n)
        post = mniw.posterior(data.prior, *stats)
        A, Sigma = mniw.posterior_mean(post, n)
        ll = log_evidence(data.X[rows], A, np.linalg.cholesky(Sigma)) if rows.size else np.zeros((0, K))
        ll = np.where(own, ll, -np.inf)
        znew = z.copy()
        if rows.size:
            znew[rows] = np.argmax(ll, axis=1)
        Fm = np.delete(F, k, axis=1)
        znew = np.where(znew > k, znew - 1, znew)
        if Fm.any(1).all():
            cand = collapsed_log_joint(data, znew, Fm, hyp, series_of, pair_from)
            if cand > current:
                z, F, current = znew, Fm, cand
                done += 1
                tried = {j - (j > k) for j in tried}
                continue
        tried.add(k)
    return z, F, done


def refine(data, z, F, hyp, series_of, pair_from, *, max_rounds: int = 20, small=None):
    """Alternate :func:`greedy_merge` and :func:`dissolve` until neither changes the sample
    (``small``: touch only features of fewer rows, see the module docstring).
    Returns ``(z, F, {"merges": m, "dissolved": d})``."""
    total_m = total_d = 0
    for _ in range(max_rounds):
        z, F, m = greedy_merge(data, z, F, hyp, series_of, pair_from, small=small)
        z, F, d = dissolve(data, z, F, hyp, series_of, pair_from, small=small)
        total_m += m
        total_d += d
        if d == 0:
            break
    return z, F, {"merges": total_m, "dissolved": total_d}


def peel(data, z, F, hyp, series_of, pair_from, *, max_len: int = 12, rounds: int = 3, check: int = 30):
    """Burn-in only: move short windows (2 to ``max_len`` consecutive rows inside one run of one
    mode) to a new feature of their own series while the collapsed joint increases.

    Motion capture has short bursts (a few frames that no long-lived mode fits) worth tens to
    hundreds of nats once they have a mode of their own; birth windows and split-merge rarely
    isolate them, and chains that did and did not differ in log probability by far more than their
    spread (docs/learning.md).  Per round the data term of every window is computed at once from
    cumulative row statistics; the best window of each of the ``check`` most promising runs is then
    scored exactly against the current sample and kept if the joint increases.  Returns
    ``(z, F, n_peeled)``."""
    z, F = z.copy(), F.copy()
    prior, n, X = data.prior, data.n, data.X
    iu, ju = np.triu_indices(X.shape[1])
    cum = np.concatenate([np.zeros((1, iu.size)), np.cumsum(mniw.row_outer(X), axis=0)])
    current = collapsed_log_joint(data, z, F, hyp, series_of, pair_from)
    peeled = 0
    ws = np.arange(2, max_len + 1)
    for _ in range(rounds):
        t0, w, d_lml, run_id = _window_gains(data, z, F, series_of, cum, ws, iu, ju)
        # the best window of each run, runs in order of that window's data gain
        order = np.lexsort((-d_lml, run_id))
        first = np.flatnonzero(np.diff(run_id[order], prepend=-1))
        cand = order[first]
        cand = cand[np.argsort(-d_lml[cand])][:check]
        kept = 0
        for j in cand[d_lml[cand] > 0]:   # a window whose data term loses cannot gain overall
            rows = np.arange(t0[j], t0[j] + w[j])
            k = z[rows[0]]
            if not np.all(z[rows] == k):   # an earlier peel of this round took some of these rows
                continue
            i = int(series_of[rows[0]])
            K = F.shape[1]
            Fn = np.concatenate([F, np.zeros((F.shape[0], 1), dtype=bool)], axis=1)
            Fn[i, K] = True
            zn = z.copy()
            zn[rows] = K
            cand_lj = collapsed_log_joint(data, zn, Fn, hyp, series_of, pair_from)
            if cand_lj > current:
                z, F, current = zn, Fn, cand_lj
                kept += 1
        peeled += kept
        if not kept:
            break
    return z, F, peeled


def _window_gains(data, z, F, series_of, cum, ws, iu, ju):
    """Every window [t0, t0 + w) of ``ws`` lengths inside one run of one mode: starts, lengths, the
    gain in the MNIW data term of giving it a mode of its own, and its run's index."""
    prior, n = data.prior, data.n
    same = np.concatenate([(z[1:] == z[:-1]) & (series_of[1:] == series_of[:-1]), [False]])
    run_of = np.concatenate([[0], np.cumsum(~same[:-1])])
    run_end = np.flatnonzero(~same)[run_of]      # last row of each row's run
    t0 = np.repeat(np.arange(z.size), ws.size)
    w = np.tile(ws, z.size)
    ok = (t0 + w - 1 <= run_end[t0]) & (z[t0] >= 0)
    t0, w = t0[ok], w[ok]
    k = z[t0]
    stats = mniw.stats_from_assignment(data.X, z, F.shape[1], n)
    Sk = _packed(stats, iu, ju)
    lml_k = mniw.log_marginal(prior, mniw.posterior(prior, *stats), stats[0])
    d_lml = np.empty(t0.size)
    for a in range(0, t0.size, 2048):   # chunks bound the memory of the batched posteriors
        sl = slice(a, a + 2048)
        U = cum[t0[sl] + w[sl]] - cum[t0[sl]]
        d_lml[sl] = (_lml_packed(prior, U, w[sl], n, iu, ju)
                     + _lml_packed(prior, Sk[k[sl]] - U, stats[0][k[sl]] - w[sl], n, iu, ju) - lml_k[k[sl]])
    return t0, w, d_lml, run_of[t0]


def _packed(stats, iu, ju):
    """Statistics (count, YY, YP, PP) -> the upper triangles (K, len(iu)) of [[YY, YP], [YP^T, PP]]."""
    _, YY, YP, PP = stats
    S = np.concatenate([np.concatenate([YY, YP], 2), np.concatenate([np.swapaxes(YP, 1, 2), PP], 2)], 1)
    return S[:, iu, ju]


def _lml_packed(prior, U, count, n, iu, ju):
    """MNIW log marginal (B,) of packed statistics ``U`` (B, len(iu)) of ``count`` (B,) rows."""
    S = np.empty((U.shape[0], iu.max() + 1, iu.max() + 1))
    S[:, iu, ju] = U
    S[:, ju, iu] = U
    count = np.asarray(count, dtype=float)
    post = mniw.posterior(prior, count, S[:, :n, :n], S[:, :n, n:], S[:, n:, n:])
    return mniw.log_marginal(prior, post, count)


def split_large(data, z, F, hyp, series_of, pair_from, *, modes: int = 4, pieces=(10, 20, 40),
                min_rows: int = 40, rounds: int = 2, max_moves: int = 300):
    """Burn-in only: split each of the ``modes`` largest modes in two while the collapsed joint increases.

    A chain that merged two behaviours early keeps them merged: split-merge proposals of a large mode
    are seldom accepted and FFBS cannot separate rows that one mode fits.  The rows of the mode are cut
    into pieces (at most ``piece`` consecutive rows of one run, so that runs move together); the pieces
    are split in two by the sign of their first principal component of the AR score (the gradient
    ``Sigma^-1 e psi^T`` of the row log-likelihood in the mode's coefficients, whose mean points to
    the regime a piece belongs to), then pieces move between the halves while that raises the exact
    MNIW data term (at most ``max_moves`` moves).  For each piece length of ``pieces`` the smaller half
    becomes a new mode of the series it occurs in; the best candidate is kept if the exact collapsed
    joint increases.  A split that only separates series (no series on both sides) is not tried: a
    subject split, which the sampler's own moves already propose.  Deterministic (no random draws).
    Returns ``(z, F, n_split)``."""
    z, F = z.copy(), F.copy()
    current = collapsed_log_joint(data, z, F, hyp, series_of, pair_from)
    iu, ju = np.triu_indices(data.X.shape[1])
    done = 0
    tried: set = set()
    for _ in range(rounds):
        count = np.bincount(z[z >= 0], minlength=F.shape[1])
        kept = 0
        for k in np.argsort(-count, kind="stable")[:modes].tolist():
            rows = np.flatnonzero(z == k)
            key = (k, rows.size, int(rows.sum()))
            if rows.size < min_rows or key in tried:
                continue
            tried.add(key)
            best = None
            for piece in pieces:
                moved = _two_way(data, rows, series_of, piece, iu, ju, max_moves)
                if moved is None:
                    continue
                for zc, Fc in _with_new_mode(z, F, k, rows, moved, series_of):
                    lj = collapsed_log_joint(data, zc, Fc, hyp, series_of, pair_from)
                    if lj > current and (best is None or lj > best[0]):
                        best = (lj, zc, Fc)
            if best is not None:
                current, z, F = best
                kept += 1
        done += kept
        if not kept:
            break
    return z, F, done


def _with_new_mode(z, F, k, rows, moved, series_of):
    """``moved`` rows of mode ``k`` as a new mode of their series; series left without a row of ``k``
    either keep ``k`` on or not (both candidates)."""
    K = F.shape[1]
    zn = z.copy()
    zn[moved] = K
    Fn = np.concatenate([F, np.zeros((F.shape[0], 1), dtype=bool)], axis=1)
    Fn[np.unique(series_of[moved]), K] = True
    yield zn, Fn
    gone = np.setdiff1d(np.unique(series_of[rows]), np.unique(series_of[rows[zn[rows] == k]]))
    if gone.size:
        Fo = Fn.copy()
        Fo[gone, k] = False
        yield zn, Fo


def _two_way(data, rows, series_of, piece, iu, ju, max_moves):
    """Rows (sorted) of one mode -> the rows of the smaller half of a two-way split of its pieces,
    or None when the split is empty or only separates series."""
    X, n, prior = data.X, data.n, data.prior
    new = np.r_[True, (np.diff(rows) != 1) | (series_of[rows[1:]] != series_of[rows[:-1]])]
    run = np.cumsum(new) - 1
    pos = np.arange(rows.size) - np.flatnonzero(new)[run]
    _, first, unit = np.unique(run * (rows.size + 1) + pos // piece, return_index=True, return_inverse=True)
    if first.size < 2:
        return None
    size = np.diff(np.r_[first, rows.size]).astype(float)
    Xr = X[rows]
    post = mniw.posterior(prior, *mniw.stats_of_rows(Xr, n))
    A, Sigma = mniw.posterior_mean(post, n)
    e = np.linalg.solve(Sigma[0], (Xr[:, :n] - Xr[:, n:] @ A[0].T).T).T       # (rows, n)
    g = np.add.reduceat((e[:, :, None] * Xr[:, None, n:]).reshape(rows.size, -1), first, axis=0)
    g = g / np.sqrt(size)[:, None]
    g -= g.mean(0)
    _, _, vt = np.linalg.svd(g, full_matrices=False)
    side = g @ vt[0] > 0
    # coordinate ascent on the exact data term: move the piece whose move gains most
    U = np.add.reduceat(Xr[:, iu] * Xr[:, ju], first, axis=0)        # packed statistics per piece
    for _ in range(max_moves):
        if side.all() or not side.any():
            return None
        S = np.stack([U[~side].sum(0), U[side].sum(0)])
        c = np.array([size[~side].sum(), size[side].sum()])
        here = side.astype(int)
        lml_side = _lml_packed(prior, S, c, n, iu, ju)
        gain = (_lml_packed(prior, S[1 - here] + U, c[1 - here] + size, n, iu, ju)
                + _lml_packed(prior, S[here] - U, c[here] - size, n, iu, ju) - lml_side.sum())
        gain[c[here] - size < 1] = -np.inf      # a half never empties by a move
        j = int(np.argmax(gain))
        if gain[j] <= 1e-9:
            break
        side[j] = ~side[j]
    if side.all() or not side.any():
        return None
    r = side[unit]
    if np.intersect1d(series_of[rows[r]], series_of[rows[~r]]).size == 0:
        return None
    return rows[r] if r.sum() <= (~r).sum() else rows[~r]
