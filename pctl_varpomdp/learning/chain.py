"""One MCMC chain of the BP-AR-HMM sampler (Fox et al. 2014; moves in the reference's order).

Data are the concatenated regressor rows of all series ``X = [Y, Psi]`` (Ttot, n+d) in
standardised units; ``z`` (Ttot,) holds global feature indices.  The mutable
:class:`ChainState` is private to the chain; :func:`run_chain` returns a frozen
:class:`ChainResult`.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import hmm, hyper, mniw, refine, splitmerge
from .emission import log_evidence


@dataclass(frozen=True, eq=False)
class ChainData:
    """Regressor rows ``X`` (Ttot, n+d), series boundaries ``starts`` (N+1,), and the MNIW prior."""

    X: np.ndarray
    n: int
    starts: np.ndarray
    prior: mniw.MniwPrior

    @property
    def N(self) -> int:
        return len(self.starts) - 1

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(self.starts)


@dataclass(frozen=True)
class ChainConfig:
    n_iter: int
    burn_in: int
    gamma: float
    c: float
    alpha: float
    kappa: float
    sample_gamma: bool = True
    sample_c: bool = True
    sample_alpha: bool = True
    sample_kappa: bool = True
    split_merge: int = 3
    init_features: int = 5
    birth_window: tuple[int, int] = (15, 100)
    refine_at: tuple[int, ...] = (50, 100, 200, 400, 800)
    split_at: tuple[int, ...] = ()   # refinement sweeps that also split large mixed modes (refine.split_large)
    anneal: int = 0          # burn-in sweeps over which split-merge's Hastings factor is annealed in
    max_time: float | None = None
    progress: bool = False
    chain_id: int = 0


@dataclass(frozen=True, eq=False)
class ChainResult:
    """Traces (n_iter,) (NaN after an early stop), the best post-burn-in sample and timings (seconds)."""

    log_prob: np.ndarray
    num_modes: np.ndarray
    best_z: np.ndarray
    best_F: np.ndarray
    best_log_prob: float
    best_hyper: dict
    iterations: int
    stopped_early: bool
    timings: dict = field(default_factory=dict)
    stop_reason: str = ""        # "max_time" or "stop request" when stopped_early
    z_trace: np.ndarray | None = None   # (draws, Ttot) int32: every ``z_stride``-th post-burn-in z
    z_stride: int = 1


# Post-burn-in segmentations kept per chain for the between-chain diagnostics (a bounded number, so
# that a long run does not ship gigabytes back from its worker).
Z_DRAWS = 200


class ChainState:
    """Everything one chain samples.  ``F`` (N, K) bool, ``A`` (K, n, d), ``L`` (K, n, n) = chol(Sigma),
    ``eta`` (N, K, K), ``z`` (Ttot,), hyperparameters, and the cached soft evidence ``logE`` (Ttot, K)."""

    def __init__(self, data: ChainData, cfg: ChainConfig, rng: np.random.Generator):
        self.data, self.cfg, self.rng = data, cfg, rng
        N = data.N
        self.gamma, self.c, self.alpha, self.kappa = cfg.gamma, cfg.c, cfg.alpha, cfg.kappa
        Ttot = data.X.shape[0]
        self.series_of = np.repeat(np.arange(N), data.lengths)
        last = data.starts[1:] - 1
        nxt = np.ones(Ttot, dtype=bool)
        nxt[last] = False
        self.pair_from = np.flatnonzero(nxt)
        Tmax = int(data.lengths.max())
        off = np.arange(Tmax)[None, :]
        self.pad_rows = data.starts[:-1, None] + np.minimum(off, data.lengths[:, None] - 1)
        self.pad_valid = off < data.lengths[:, None]
        m = data.X.shape[1]
        # Row outer products make the per-sweep statistics one sparse product; kept below ~80 MB.
        self.outer = mniw.row_outer(data.X) if Ttot * m * (m + 1) // 2 <= 10_000_000 else None
        self._stats = None
        # Initialisation: a few unique features per series, z in contiguous equal blocks.
        per = np.minimum(cfg.init_features, data.lengths)
        K = int(per.sum())
        self.F = np.zeros((N, K), dtype=bool)
        self.z = np.empty(Ttot, dtype=np.intp)
        first = np.concatenate([[0], np.cumsum(per)])
        for i in range(N):   # once per series at start-up
            self.F[i, first[i]:first[i + 1]] = True
            Ti = data.lengths[i]
            block = (np.arange(Ti) * per[i]) // Ti
            self.z[data.starts[i]:data.starts[i + 1]] = first[i] + block
        self.sample_theta()
        self.sample_eta()
        self.ll_series = np.full(N, np.nan)
        self.inv_temp = 1.0     # weight of split-merge's Hastings factor (< 1 only while annealing)

    # --- helpers ---------------------------------------------------------------------------
    @property
    def K(self) -> int:
        return self.F.shape[1]

    def stats(self):
        """Per-feature sufficient statistics of the current z (cached until z or K changes)."""
        if self._stats is None:
            self._stats = mniw.stats_from_assignment(self.data.X, self.z, self.K, self.data.n, self.outer)
        return self._stats

    def invalidate(self):
        self._stats = None

    def counts(self):
        return hyper.transition_counts(self.z, self.series_of, self.pair_from, self.data.N, self.K)

    def refresh_evidence(self):
        self.logE = log_evidence(self.data.X, self.A, self.L)

    def series_evidence(self, i: int) -> np.ndarray:
        s = self.data.starts
        return self.logE[s[i]:s[i + 1]]

    def compact(self):
        """Drop features nobody owns; remap z (rows of dropped features become -1)."""
        keep = self.F.any(0)
        if keep.all():
            return
        new_index = np.full(self.K, -1, dtype=np.intp)
        new_index[keep] = np.arange(int(keep.sum()))
        self.z = np.where(self.z >= 0, new_index[np.maximum(self.z, 0)], -1)
        self.F = self.F[:, keep]
        self.invalidate()
        self.A, self.L = self.A[keep], self.L[keep]
        self.eta = self.eta[:, keep][:, :, keep]
        self.logE = self.logE[:, keep]

    # --- Gibbs blocks --------------------------------------------------------------------
    def sample_theta(self):
        """theta_k | z, y from the MNIW posterior (residual form of S_N), then the soft evidence."""
        d, prior = self.data, self.data.prior
        count, YY, YP, PP = self.stats()
        post = mniw.posterior(prior, count, YY, YP, PP)
        R = mniw.residual_scatter(d.X, self.z, post.M, d.n)
        post = mniw.posterior(prior, count, YY, YP, PP, resid_scatter=R)
        self.A, _, self.L = mniw.sample(self.rng, post.M, post.Kp, post.S, post.nu)
        self.refresh_evidence()

    def sample_eta(self):
        self.eta = hyper.sample_eta(self.rng, self.counts(), self.F, self.alpha, self.kappa)

    def sample_z(self):
        """FFBS of every series in one padded batched pass."""
        logE = self.logE[self.pad_rows]
        z, ll = hmm.ffbs(self.rng, logE, self.F, self.eta, self.data.lengths)
        self.z[self.pad_rows[self.pad_valid]] = z[self.pad_valid]
        self.invalidate()
        self.ll_series = ll

    # --- feature moves --------------------------------------------------------------------
    def shared_flips(self):
        """MH flips of features owned by other series, z marginalised; all candidate flips of a series
        evaluated in one batched forward pass (re-run for the remaining ones after an acceptance)."""
        rng, N = self.rng, self.data.N
        for i in rng.permutation(N):
            m_minus = self.F.sum(0) - self.F[i]
            cand = rng.permutation(np.flatnonzero(m_minus > 0))
            logE_i = self.series_evidence(i)
            ll_cur = None
            denom = N - 1 + self.c
            while True:
                Bc = cand.size
                K = self.K
                masks = np.repeat(self.F[i][None], Bc + 1, axis=0)
                etas = np.repeat(self.eta[i][None], Bc + 1, axis=0)
                if Bc:
                    rows = np.arange(1, Bc + 1)
                    masks[rows, cand] = ~masks[rows, cand]
                    on = masks[rows, cand]
                    row, col = hyper.prior_eta_rows(rng, self.alpha, self.kappa, cand, K)
                    etas[rows, :, cand] = np.where(on[:, None], col, etas[rows, :, cand])
                    etas[rows, cand, :] = np.where(on[:, None], row, etas[rows, cand, :])
                valid = masks.any(1)
                masks[~valid] = self.F[i]   # an empty feature set is never proposed
                ll = hmm.forward(logE_i, masks, etas, shared=True)
                ll_cur = ll[0]
                hit = None
                for j in range(Bc):
                    if not valid[j + 1]:
                        continue
                    mk = m_minus[cand[j]]
                    prior = np.log(mk) - np.log(denom - mk)
                    log_r = ll[j + 1] - ll_cur + (prior if on[j] else -prior)
                    if np.log(rng.random()) < log_r:
                        hit = j
                        break
                if hit is None:
                    break
                self.F[i] = masks[hit + 1]
                self.eta[i] = etas[hit + 1]
                ll_cur = ll[hit + 1]
                cand = cand[hit + 1:]
                if cand.size == 0:
                    break
            self.ll_series[i] = ll_cur

    def birth_death(self):
        """Reversible-jump birth/death of unique features, one proposal per series, all series in one
        batched forward pass.  Birth draws theta* from 0.5 prior + 0.5 MNIW posterior of a random window."""
        rng, d, prior = self.rng, self.data, self.data.prior
        N, K, n = d.N, self.K, d.n
        m = self.F.sum(0)
        lam = self.gamma * self.c / (self.c + N - 1)
        births = rng.random(N) < 0.5
        lo, hi = self.cfg.birth_window
        W = np.minimum(rng.integers(lo, hi + 1, size=N), d.lengths)
        start = d.starts[:-1] + (rng.random(N) * (d.lengths - W + 1)).astype(np.intp)
        stats = [mniw.stats_of_rows(d.X[start[i]:start[i] + W[i]], n) for i in range(N)]
        count, YY, YP, PP = (np.concatenate([s[j] for s in stats]) for j in range(4))
        post = mniw.posterior(prior, count, YY, YP, PP)
        P0 = (np.broadcast_to(prior.M0, post.M.shape), np.broadcast_to(prior.K0, post.Kp.shape),
              np.broadcast_to(prior.S0, post.S.shape), np.full(N, prior.nu0))
        from_prior = rng.random(N) < 0.5
        Ap, Sp, Lp = mniw.sample(rng, *P0)
        Aw, Sw, Lw = mniw.sample(rng, post.M, post.Kp, post.S, post.nu)
        sel = from_prior[:, None, None]
        A_new, S_new, L_new = np.where(sel, Ap, Aw), np.where(sel, Sp, Sw), np.where(sel, Lp, Lw)
        # Theta evaluated by the mixture: the new one (birth) or the deleted feature's (death).
        unique = self.F & (m == 1)[None, :]
        u = unique.sum(1)
        kill = np.full(N, -1)
        for i in np.flatnonzero(~births & (u > 0) & (self.F.sum(1) > 1)):
            kill[i] = rng.choice(np.flatnonzero(unique[i]))
        Sig = self.L @ np.swapaxes(self.L, 1, 2)
        kk = np.maximum(kill, 0)
        A_eval = np.where(births[:, None, None], A_new, self.A[kk])
        S_eval = np.where(births[:, None, None], S_new, Sig[kk])
        lp0 = mniw.log_density(A_eval, S_eval, *P0)
        lpw = mniw.log_density(A_eval, S_eval, post.M, post.Kp, post.S, post.nu)
        lq = np.logaddexp(lp0, lpw) + np.log(0.5)
        active = births | (kill >= 0)
        idx = np.flatnonzero(active)
        if idx.size == 0:
            return
        Tmax = int(d.lengths[idx].max())
        B = idx.size
        logE_b = np.full((B, Tmax, K + 1), -np.inf)
        masks = np.zeros((B, K + 1), dtype=bool)
        etas = np.zeros((B, K + 1, K + 1))
        row, col = hyper.prior_eta_rows(rng, self.alpha, self.kappa, np.full(B, K), K + 1)
        for b, i in enumerate(idx):   # one proposal per series
            Ti = d.lengths[i]
            logE_b[b, :Ti, :K] = self.series_evidence(i)
            masks[b, :K] = self.F[i]
            etas[b, :K, :K] = self.eta[i]
            if births[i]:
                rows_i = d.X[d.starts[i]:d.starts[i + 1]]
                logE_b[b, :Ti, K] = log_evidence(rows_i, A_new[i:i + 1], L_new[i:i + 1])[:, 0]
                masks[b, K] = True
                etas[b, :, K] = col[b]
                etas[b, K, :] = row[b]
            else:
                masks[b, kill[i]] = False
        missing = idx[np.isnan(self.ll_series[idx])]
        if missing.size:
            self.ll_series[missing] = hmm.forward(self.logE[self.pad_rows[missing]][:, :Tmax], self.F[missing],
                                                  self.eta[missing], d.lengths[missing])
        ll = hmm.forward(logE_b, masks, etas, d.lengths[idx])
        log_r = ll - self.ll_series[idx]
        bi = births[idx]
        uu = u[idx].astype(float)
        log_r += np.where(bi, np.log(lam) - np.log(uu + 1.0) + lp0[idx] - lq[idx],
                          -np.log(lam) + np.log(np.maximum(uu, 1.0)) - lp0[idx] + lq[idx])
        accept = np.log(rng.random(B)) < log_r
        new_cols = []
        for b, i in enumerate(idx):
            if not accept[b]:
                continue
            self.ll_series[i] = ll[b]
            if births[i]:
                new_cols.append((i, b))
            else:
                self.F[i, kill[i]] = False
        if new_cols:
            J = len(new_cols)
            F = np.zeros((N, K + J), dtype=bool)
            F[:, :K] = self.F
            eta = np.zeros((N, K + J, K + J))
            eta[:, :K, :K] = self.eta
            for j, (i, b) in enumerate(new_cols):
                F[i, K + j] = True
                eta[i, :K, K + j] = etas[b, :K, K]
                eta[i, K + j, :K] = etas[b, K, :K]
                eta[i, K + j, K + j] = etas[b, K, K]
            src = np.array([i for i, _ in new_cols])
            self.F, self.eta = F, eta
            self.invalidate()
            self.A = np.concatenate([self.A, A_new[src]])
            self.L = np.concatenate([self.L, L_new[src]])
            self.refresh_evidence()
        self.compact()

    # --- joint probability ----------------------------------------------------------------
    def log_joint(self) -> float:
        """Collapsed ``log p(F) + sum_i log p(z_i | f_i) + sum_k log p(Y_k | z) + log p(hyper)`` (eta, theta
        integrated out), the quantity that ranks samples and chains."""
        prior = self.data.prior
        count, YY, YP, PP = self.stats()
        used = count > 0
        post = mniw.posterior(prior, count[used], YY[used], YP[used], PP[used])
        lml = mniw.log_marginal(prior, post, count[used]).sum()
        lpz = hyper.log_p_z(self.counts(), self.F, self.alpha, self.kappa).sum()
        lpf = hyper.log_p_F(self.F, self.gamma, self.c)
        cfg = self.cfg
        lh = sum(hyper.log_gamma_prior(v) for v, s in ((self.gamma, cfg.sample_gamma), (self.c, cfg.sample_c),
                                                       (self.alpha, cfg.sample_alpha), (self.kappa, cfg.sample_kappa))
                 if s)
        return float(lml + lpz + lpf + lh)

    def refine(self, split: bool = False):
        """Burn-in only: short bursts peeled into modes of their own, then greedy merge/dissolve of
        (z, F), all on the collapsed joint (:mod:`.refine`), then eta and theta re-drawn from their
        conditionals (an optimisation step that moves the chain to a better start; never used after
        burn-in, so the retained samples come from valid MCMC kernels only)."""
        hyp = self.hyper_values()
        self.z, self.F, peeled = refine.peel(self.data, self.z, self.F, hyp, self.series_of, self.pair_from)
        n_split = 0
        if split:
            self.z, self.F, n_split = refine.split_large(self.data, self.z, self.F, hyp, self.series_of,
                                                         self.pair_from)
        self.z, self.F, counts = refine.refine(self.data, self.z, self.F, hyp, self.series_of, self.pair_from)
        counts["peeled"], counts["split"] = peeled, n_split
        self.invalidate()
        self.sample_eta()
        self.sample_theta()
        return counts

    def hyper_values(self) -> dict:
        return {"gamma": self.gamma, "c": self.c, "alpha": self.alpha, "kappa": self.kappa}


def iterate(state: ChainState, timings: dict):
    """One sweep: shared flips, birth/death, FFBS, split-merge, eta, theta, kappa/alpha, gamma, c."""
    cfg, rng = state.cfg, state.rng
    t0 = time.perf_counter()
    state.ll_series[:] = np.nan
    if state.data.N > 1:
        state.shared_flips()
    state.birth_death()
    state.compact()
    t1 = time.perf_counter()
    state.sample_z()
    t2 = time.perf_counter()
    for _ in range(cfg.split_merge):
        splitmerge.split_merge(state)
    t3 = time.perf_counter()
    state.sample_eta()
    state.sample_theta()
    if cfg.sample_alpha or cfg.sample_kappa:
        state.eta, state.alpha, state.kappa = hyper.update_alpha_kappa(
            rng, state.eta, state.F, state.alpha, state.kappa,
            sample_alpha=cfg.sample_alpha, sample_kappa=cfg.sample_kappa)
    if cfg.sample_gamma:
        state.gamma = hyper.update_gamma(rng, state.F, state.c)
    if cfg.sample_c and state.data.N > 1:
        state.c = hyper.update_c(rng, state.F, state.gamma, state.c)
    t4 = time.perf_counter()
    for key, dt in (("features", t1 - t0), ("z", t2 - t1), ("split_merge", t3 - t2), ("params", t4 - t3)):
        timings[key] = timings.get(key, 0.0) + dt


def run_chain(data: ChainData, cfg: ChainConfig, seed: np.random.SeedSequence,
              should_stop: Callable[[], bool] | None = None) -> ChainResult:
    """Run one chain for ``cfg.n_iter`` sweeps (or until ``cfg.max_time`` seconds, or until
    ``should_stop()`` says so before a sweep: an interrupt, see :mod:`.workers`) and keep the best
    post-burn-in sample by collapsed joint log probability."""
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    state = ChainState(data, cfg, rng)
    trace = np.full(cfg.n_iter, np.nan)
    modes = np.full(cfg.n_iter, np.nan)
    timings: dict = {}
    best = (-np.inf, state.z.copy(), state.F.copy(), state.hyper_values())
    fallback = best          # best of any iteration, used when stopped before the burn-in ended
    every = max(1, cfg.n_iter // 20)
    stride = max(1, -(-(cfg.n_iter - cfg.burn_in) // Z_DRAWS))
    z_kept: list = []
    done, stopped, reason = 0, False, ""
    for it in range(cfg.n_iter):
        if cfg.max_time is not None and time.perf_counter() - start > cfg.max_time:
            stopped, reason = True, "max_time"
            break
        if should_stop is not None and should_stop():
            stopped, reason = True, "stop request"
            break
        # Hughes, Fox & Sudderth's annealing: the split-merge proposal's Hastings factor weighted by
        # it / anneal (0 at the start: moves judged by the target alone), 1 from sweep `anneal` on,
        # which must end within the burn-in so that the retained draws come from valid kernels.
        state.inv_temp = min(1.0, it / cfg.anneal) if cfg.anneal else 1.0
        iterate(state, timings)
        if it + 1 < cfg.burn_in and (it + 1) in cfg.refine_at:
            t = time.perf_counter()
            state.refine(split=(it + 1) in cfg.split_at)
            timings["refine"] = timings.get("refine", 0.0) + time.perf_counter() - t
        t = time.perf_counter()
        lp = state.log_joint()
        timings["log_joint"] = timings.get("log_joint", 0.0) + time.perf_counter() - t
        trace[it] = lp
        modes[it] = np.unique(state.z[state.z >= 0]).size
        done = it + 1
        if it >= cfg.burn_in and (it - cfg.burn_in) % stride == 0:
            z_kept.append(state.z.astype(np.int32))
        if it >= cfg.burn_in and lp > best[0]:
            best = (lp, state.z.copy(), state.F.copy(), state.hyper_values())
        elif it < cfg.burn_in and lp > fallback[0]:
            fallback = (lp, state.z.copy(), state.F.copy(), state.hyper_values())
        if cfg.progress and (done % every == 0 or done == cfg.n_iter):
            print(f"chain {cfg.chain_id}: iteration {done}/{cfg.n_iter}  log p {lp:.1f}  modes {int(modes[it])}  "
                  f"{time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    if np.isneginf(best[0]):
        best = fallback if done else (state.log_joint(), state.z.copy(), state.F.copy(), state.hyper_values())
    return ChainResult(log_prob=trace, num_modes=modes, best_z=best[1], best_F=best[2],
                       best_log_prob=float(best[0]), best_hyper=best[3], iterations=done,
                       stopped_early=stopped, timings=timings, stop_reason=reason,
                       z_trace=np.stack(z_kept) if z_kept else np.zeros((0, state.z.size), np.int32),
                       z_stride=stride)
