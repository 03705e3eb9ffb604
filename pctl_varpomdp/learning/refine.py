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
