"""The BP-AR-HMM estimator (scikit-learn conventions): ``BpArHmm(...).fit(series)``.

Series are standardised per channel (pooled mean and standard deviation over all series;
recorded in ``preprocessing_``), the sampler runs in those units, and the fitted modes are
mapped back to the original units: with ``x = (y - m) / s`` and ``S = diag(s)``,
``y_t = sum_i S A_i S^{-1} y_{t-i} + (m + S c - sum_i S A_i S^{-1} m) + S e``.
The prior is set from the data's own scales (:func:`.mniw.default_prior`), so standardising does
not change the model; it keeps the numerics well conditioned and makes the fit exactly invariant
to per-channel rescaling by powers of two (the standardised data are then bit-identical).
"""

from __future__ import annotations

import math
import os
import time
import warnings
from typing import Sequence

import numpy as np
from threadpoolctl import threadpool_limits

from pctl_varpomdp.errors import ConvergenceWarning, DataError, OptionError

from . import diagnostics, hmm, mniw, refine
from .chain import ChainConfig, ChainData, run_chain
from .emission import ar_log_likelihoods, regressors
from .options import Emission, LearnOptions, SamplerOptions, renamed
from .workers import Executor, LocalExecutor, run_chains, stop_on_signals

# Burn-in refinement sweeps; with burn_in_split also at 125, and the split of large modes from sweep 100 on
# (at 50 a chain still has dozens of small modes: splitting there too gave a higher R-hat, docs/learning.md).
_REFINE_AT, _SPLIT_AT = (50, 100, 200, 400, 800), (100, 125, 200, 400, 800)
_DEFAULTS, _SAMPLER = LearnOptions(), SamplerOptions()   # the defaults shared with learn(): one place
# the LearnOptions fields that are parameters of the estimator, and the two it spells otherwise
_SHARED = ("order", "emission", "iterations", "burn_in", "chains", "seed", "init_features", "max_time", "anneal")
_NAMES = {"iterations": "n_iter", "chains": "n_chains"}


def _run(args, should_stop):
    data, cfg, seed = args
    with threadpool_limits(limits=1, user_api="blas"):  # small products: one thread per chain is fastest
        return run_chain(data, cfg, seed, should_stop)


class BpArHmm:
    """Beta-process autoregressive HMM fitted by MCMC (Fox, Sudderth, Jordan & Willsky 2009/2014).

    Parameters: ``order`` r of the VAR modes (``emission="gaussian"`` forces r = 0: the HMM
    baseline); ``n_iter`` sweeps per chain, the first ``burn_in`` (default ``n_iter // 2``) not
    used for the returned sample; ``n_chains`` independent chains run in ``n_jobs`` processes
    (None: as many as chains and CPUs allow); beta-process mass ``gamma`` and concentration ``c``,
    transition weights ``alpha`` and stickiness ``kappa`` (initial values when ``sample_hyper``);
    ``split_merge`` split-merge trials per sweep; ``init_features`` unique features per series at
    start, each a contiguous block (None: ``max(5, ceil(30 / N))`` for N series, so that the start
    has at least the published five per series and about 30 modes in all: the sampler merges
    surplus modes far more easily than it splits a mode that mixes behaviours; ``init_features_``
    is the value used); MNIW prior in the data's own units (:func:`.mniw.default_prior`): with ``C`` the
    covariance of the first differences, lag precision ``k0 C_jj`` per regressor channel j, offset
    precision ``k0_offset``, ``S0 = s0_scale C``, ``nu0`` (None: n + 2), so the prior, and with it
    the fit, does not depend on the units of the channels (standardising or not changes rounding
    only); ``max_time`` wall-clock seconds for the whole fit (default 240; None: no limit; chains
    stop early with a note in ``notes_`` and a ConvergenceWarning; results then depend on machine
    speed); ``progress`` to stderr.  ``burn_in_refine`` applies the burst peel and the greedy
    merge/dissolve refinement to the chain state at iterations 50, 100, 200, 400, 800 of the burn-in
    (with ``burn_in_split`` also at 125, and from 100 on first splitting large mixed modes:
    :func:`.refine.split_large`), and
    ``merge_refine`` to the reported sample (:mod:`.refine`), there only to features of fewer than
    ``refine_small`` rows ("auto": twice the regressors per equation, n r + 1; None: every feature).
    Merging two well-supported features is left to the sampler: on data the AR-HMM does not fit
    exactly (heavy tails, drift, as in motion capture) the collapsed joint can prefer merging
    distinct behaviours, and the final greedy step then made the segmentation much worse.

    Fitted attributes: ``segmentation_`` (list of (T_i,) int, -1 on the first r rows, modes
    0..K-1 in order of first use), ``num_modes_`` K, ``lags_`` (K, r, n, n), ``offsets_`` (K, n),
    ``covs_`` (K, n, n) (MNIW posterior means given the chosen segmentation, original units),
    ``features_`` (N, K) bool, ``log_prob_trace_`` (chains, n_iter) collapsed joint log probability
    (NaN after an early stop), ``num_modes_trace_``, ``rhat_`` / ``ess_`` ({"log_prob", "num_modes", "hamming"}: the last
    traces the label-invariant Hamming distance of each chain's kept draws to the reported sample;
    None when undefined: fewer than 8 post-burn-in draws), ``diagnostics_`` (JSON-safe: those values,
    why any is undefined, ``agreement`` (the Hamming distances between the chains' reported samples and
    the rows they disagree on, :func:`.diagnostics.chain_agreement`), a one-line ``summary`` and the
    convergence ``warnings``: R-hat of the log probability above 1.1, its ESS below 50, or chains
    disagreeing on more than 5% of the rows; the learn summary prints them and the model's
    ``metadata.diagnostics`` keeps them),
    ``preprocessing_``, ``best_chain_``, ``hyperparameters_``, ``timings_``, ``notes_``, ``refinement_``
    (greedy merges of the reported sample when ``merge_refine``; see :mod:`.refine`), ``stopped_by_``
    (``"SIGINT"`` / ``"SIGTERM"`` when a signal stopped the chains early, else None: a first
    Ctrl-C returns the best samples so far with a note and a ConvergenceWarning, a second one raises
    KeyboardInterrupt; :mod:`.workers`).  ``anneal`` > 0 anneals split-merge's Hastings factor in
    over the first ``anneal`` sweeps (weight sweep / anneal; Hughes, Fox & Sudderth 2012), which
    must lie within the burn-in; 0: off.  ``executor`` runs the chains (:class:`.workers.Executor`;
    None: ``LocalExecutor(n_jobs)``, forked processes; :class:`.dask_chains.DaskExecutor` for a
    Dask cluster); every chain has its own seed, so the fit is the same whichever runs them.

    The parameters are validated by ``fit`` (:meth:`options`): those ``learn`` takes too are
    :class:`.options.LearnOptions` fields (``n_iter`` is its ``iterations``, ``n_chains`` its
    ``chains``), the others :class:`.options.SamplerOptions` fields, whose defaults these are; a bad
    one raises :class:`~pctl_varpomdp.errors.OptionError` (a ValueError) naming it.
    """

    def __init__(self, order: int = _DEFAULTS.order, emission: Emission = _DEFAULTS.emission,
                 n_iter: int = _DEFAULTS.iterations, burn_in: int | None = _DEFAULTS.burn_in,
                 n_chains: int = _DEFAULTS.chains, n_jobs: int | None = _SAMPLER.n_jobs,
                 standardize: bool = _SAMPLER.standardize, seed: int = _DEFAULTS.seed,
                 gamma: float = _SAMPLER.gamma, c: float = _SAMPLER.c, alpha: float = _SAMPLER.alpha,
                 kappa: float = _SAMPLER.kappa, sample_hyper: bool = _SAMPLER.sample_hyper,
                 split_merge: int = _SAMPLER.split_merge, init_features: int | None = _DEFAULTS.init_features,
                 k0: float = _SAMPLER.k0, k0_offset: float = _SAMPLER.k0_offset, s0_scale: float = _SAMPLER.s0_scale,
                 nu0: float | None = _SAMPLER.nu0, merge_refine: bool = _SAMPLER.merge_refine,
                 refine_small: int | str | None = _SAMPLER.refine_small, burn_in_refine: bool = _SAMPLER.burn_in_refine,
                 burn_in_split: bool = _SAMPLER.burn_in_split,
                 progress: bool = False, max_time: float | None = _DEFAULTS.max_time,
                 executor: Executor | None = None, anneal: int = _DEFAULTS.anneal):
        # stored as given, validated by fit (scikit-learn's convention), through the options objects
        self.order = order
        self.emission = emission
        self.n_iter = n_iter
        self.burn_in = burn_in
        self.n_chains = n_chains
        self.n_jobs = n_jobs
        self.standardize = standardize
        self.seed = seed
        self.gamma = gamma
        self.c = c
        self.alpha = alpha
        self.kappa = kappa
        self.sample_hyper = sample_hyper
        self.split_merge = split_merge
        self.init_features = init_features
        self.k0 = k0
        self.k0_offset = k0_offset
        self.s0_scale = s0_scale
        self.nu0 = nu0
        self.merge_refine = merge_refine
        self.refine_small = refine_small
        self.burn_in_refine = burn_in_refine
        self.burn_in_split = burn_in_split
        self.progress = progress
        self.max_time = max_time
        self.executor = executor
        self.anneal = anneal

    @classmethod
    def from_options(cls, options: LearnOptions, sampler: SamplerOptions = _SAMPLER, *, progress: bool = False,
                     executor: Executor | None = None) -> "BpArHmm":
        """The sampler that :func:`~pctl_varpomdp.learning.pipeline.learn` runs for ``options``."""
        shared = {_NAMES.get(name, name): getattr(options, name) for name in _SHARED}
        own = {name: getattr(sampler, name) for name in SamplerOptions.setting_names()}
        return cls(**shared, **own, progress=progress, executor=executor)

    # ------------------------------------------------------------------------------------------
    def options(self) -> tuple[LearnOptions, SamplerOptions]:
        """The parameters as the validated options they stand for: a bad one is an
        :class:`~pctl_varpomdp.errors.OptionError` (a ValueError) whose message names it as this
        class does (``n_iter``, not ``iterations``)."""
        try:
            return (LearnOptions(**{name: getattr(self, _NAMES.get(name, name)) for name in _SHARED}),
                    SamplerOptions(**{name: getattr(self, name) for name in SamplerOptions.setting_names()}))
        except OptionError as err:
            raise OptionError(renamed(str(err), _NAMES)) from None

    @staticmethod
    def _validate_series(series, min_rows: int, n: int | None = None, what: str = "series"):
        if isinstance(series, np.ndarray) and series.ndim == 2:
            raise DataError(f"{what}: expected a list of (T, n) arrays, got one array of shape {series.shape}; "
                            "wrap a single series in a list")
        try:
            items = list(series)
        except TypeError:
            raise DataError(f"{what}: expected a list of (T, n) arrays, got {type(series).__name__}") from None
        if not items:
            raise DataError(f"{what}: no series given; pass at least one (T, n) array")
        out = []
        for i, s in enumerate(items):
            try:
                a = np.asarray(s, dtype=float)
            except (TypeError, ValueError):
                raise DataError(f"{what}[{i}]: not numeric") from None
            if a.ndim == 1:
                a = a[:, None]
            if a.ndim != 2:
                raise DataError(f"{what}[{i}]: expected a (T, n) array, got shape {a.shape}")
            if n is None:
                n = a.shape[1]
            if a.shape[1] != n or n == 0:
                raise DataError(f"{what}[{i}]: has {a.shape[1]} columns, expected {n} like the first series")
            if a.shape[0] < min_rows:
                raise DataError(f"{what}[{i}]: has {a.shape[0]} rows; at least {min_rows} are needed "
                                f"(order + 2)")
            bad = np.argwhere(~np.isfinite(a))
            if bad.size:
                raise DataError(f"{what}[{i}]: row {bad[0, 0]}, column {bad[0, 1]} is {a[tuple(bad[0])]} "
                                "(NaN/inf); clean or drop it")
            out.append(a)
        return out

    # ------------------------------------------------------------------------------------------
    def fit(self, series: Sequence[np.ndarray]) -> "BpArHmm":
        """Fit to ``series`` (list of (T_i, n) float arrays; the first r rows of each are conditioning only)."""
        options = self.options()[0]            # every parameter validated (the values read below are its)
        r = options.order if options.emission == "ar" else 0
        ys = self._validate_series(series, r + 2)
        n = ys[0].shape[1]
        pooled = np.concatenate(ys, axis=0)
        if self.standardize:
            mean, scale = pooled.mean(0), pooled.std(0)
            const = np.flatnonzero(scale <= 1e-12 * np.maximum(1.0, np.abs(mean)))
            if const.size:
                raise DataError(f"column {int(const[0])} is constant over all series; its covariance would be "
                                "singular: drop that channel")
        else:
            mean, scale = np.zeros(n), np.ones(n)
            if np.any(pooled.std(0) <= 0):
                raise DataError(f"column {int(np.flatnonzero(pooled.std(0) <= 0)[0])} is constant over all "
                                "series; drop that channel")
        xs = [(y - mean) / scale for y in ys]
        self.init_features_ = max(5, math.ceil(30 / len(ys))) if self.init_features is None else int(self.init_features)
        X = np.concatenate([regressors(x, r) for x in xs], axis=0)
        lengths = np.array([x.shape[0] - r for x in xs])
        prior = mniw.default_prior(xs, r, k0=self.k0, k0_offset=self.k0_offset, s0_scale=self.s0_scale, nu0=self.nu0)
        data = ChainData(X=X, n=n, starts=np.concatenate([[0], np.cumsum(lengths)]), prior=prior)
        burn = options.burn_sweeps
        sh = bool(self.sample_hyper)
        if self.executor is None:
            jobs = min(self.n_chains, os.cpu_count() or 1) if self.n_jobs is None else min(self.n_jobs, self.n_chains)
            executor = LocalExecutor(jobs)
        else:
            executor, jobs = self.executor, min(self.executor.slots, self.n_chains)
        # max_time bounds the whole fit: chains run in ceil(n_chains / jobs) waves.
        waves = -(-self.n_chains // jobs)
        per_chain_time = None if self.max_time is None else self.max_time / waves
        cfgs = [ChainConfig(n_iter=self.n_iter, burn_in=burn, gamma=float(self.gamma), c=float(self.c),
                            alpha=float(self.alpha), kappa=float(self.kappa), sample_gamma=sh, sample_c=sh,
                            sample_alpha=sh, sample_kappa=sh, split_merge=self.split_merge,
                            init_features=self.init_features_, max_time=per_chain_time,
                            refine_at=tuple(sorted(set(_REFINE_AT) | set(_SPLIT_AT if self.burn_in_split else ())))
                            if self.burn_in_refine else (),
                            split_at=_SPLIT_AT if self.burn_in_split and self.burn_in_refine else (),
                            anneal=int(self.anneal),
                            progress=self.progress,
                            chain_id=j) for j in range(self.n_chains)]
        seeds = np.random.SeedSequence(self.seed).spawn(self.n_chains)
        t0 = time.perf_counter()
        tasks = list(zip([data] * self.n_chains, cfgs, seeds))
        # SIGINT/SIGTERM stop the chains with their best samples so far (workers never outlive the fit)
        with stop_on_signals() as stop:
            results = run_chains(_run, tasks, executor=executor)
        self.stopped_by_ = stop.signal_name
        elapsed = time.perf_counter() - t0
        self._set_fitted(results, data, xs, ys, r, mean, scale, elapsed)
        return self

    def _set_fitted(self, results, data, xs, ys, r, mean, scale, elapsed):
        n = data.n
        self.log_prob_trace_ = np.stack([res.log_prob for res in results])
        self.num_modes_trace_ = np.stack([res.num_modes for res in results])
        best = int(np.argmax([res.best_log_prob for res in results]))
        self.best_chain_ = best
        res = results[best]
        done = min(res_.iterations for res_ in results)
        burn = min(self.n_iter // 2 if self.burn_in is None else self.burn_in, done // 2)
        lp = self.log_prob_trace_[:, burn:done]
        nm = self.num_modes_trace_[:, burn:done]
        agree = diagnostics.chain_agreement([res_.best_z for res_ in results], [res_.z_trace for res_ in results],
                                            best)
        conv = [diagnostics.check_convergence(lp, "log_prob"), diagnostics.check_convergence(nm, "num_modes"),
                diagnostics.check_convergence(agree.trace, "hamming")]
        self.rhat_ = {c.name: c.rhat for c in conv}
        self.ess_ = {c.name: c.ess for c in conv}
        # Only the log probability is judged by R-hat: the mode count of a well-mixed chain can sit
        # still; the segmentations are judged by how many rows the chains disagree on.
        conv_warnings = list(conv[0].warnings)
        summary = [c.text() for c in conv]
        labelled = int((res.best_z >= 0).sum())
        n_dis = int(agree.disagree.sum())
        agreement = {
            "reference_chain": best, "hamming_between_chains": agree.pairwise.tolist(),
            "max_hamming": float(agree.pairwise.max()), "disagreeing_rows": n_dis,
            "disagreeing_fraction": n_dis / max(labelled, 1),
            "disagreeing_runs": diagnostics.row_runs(agree.disagree, data.starts, offset=r),
            "description": "each chain's reported sample matched to the reference chain's (the reported one) "
                           "by the best one-to-one matching of modes; disagreeing rows are those where some "
                           "chain's matched mode differs; runs are [first, stop) row numbers per series"}
        if len(results) > 1:
            summary.append(f"chains disagree on {n_dis} of {labelled} rows ({n_dis / max(labelled, 1):.0%}; "
                           f"largest Hamming between chains {agreement['max_hamming']:.3f})")
            if n_dis > diagnostics.DISAGREE_MAX * labelled:
                conv_warnings.append(
                    f"the {len(results)} chains' segmentations disagree on {n_dis} of {labelled} rows: the reported "
                    f"segmentation is chain {best}'s best sample, one of several answers; the rows are listed in "
                    "metadata.diagnostics.agreement.disagreeing_runs")
        self.diagnostics_ = {
            "rhat": dict(self.rhat_), "ess": dict(self.ess_),
            "undefined": {c.name: c.undefined for c in conv if c.undefined},
            "post_burn_in_draws": conv[0].draws, "chains": conv[0].chains,
            "thresholds": {"rhat_max": diagnostics.RHAT_MAX, "ess_min": diagnostics.ESS_MIN,
                           "disagree_max": diagnostics.DISAGREE_MAX},
            "agreement": agreement,
            # how far apart the chains are, in nats: the best sample of each chain, and the mean and
            # standard deviation of its post-burn-in log probability (what R-hat compares)
            "chains_log_prob": {"best": [float(res_.best_log_prob) for res_ in results],
                                "mean": [float(v) for v in np.nanmean(lp, 1)] if lp.size else None,
                                "sd": [float(v) for v in np.nanstd(lp, 1)] if lp.size else None},
            "summary": "; ".join(summary),
            "warnings": conv_warnings}
        notes = []
        its = [res_.iterations for res_ in results]
        if self.stopped_by_ is not None:
            notes.append(f"stopped by {self.stopped_by_}: chains ran {its} of {self.n_iter} iterations; the best "
                         "sample so far is reported")
            warnings.warn(notes[-1], ConvergenceWarning, stacklevel=3)
        elif any(res_.stopped_early for res_ in results):
            notes.append(f"max_time={self.max_time} s reached: chains ran {its} of {self.n_iter} iterations")
            warnings.warn(notes[-1], ConvergenceWarning, stacklevel=3)
        self.notes_ = tuple(notes)
        z, Fb = res.best_z, res.best_F
        series_of = np.repeat(np.arange(data.N), data.lengths)
        nxt = np.ones(len(z), dtype=bool)
        nxt[data.starts[1:] - 1] = False
        pair_from = np.flatnonzero(nxt)
        before = refine.collapsed_log_joint(data, z, Fb, res.best_hyper, series_of, pair_from)
        counts = {"merges": 0, "dissolved": 0}
        if self.merge_refine:
            small = 2 * (n * r + 1) if self.refine_small == "auto" else self.refine_small
            z, Fb, counts = refine.refine(data, z, Fb, res.best_hyper, series_of, pair_from, small=small)
        after = refine.collapsed_log_joint(data, z, Fb, res.best_hyper, series_of, pair_from)
        self.refinement_ = {**counts, "log_prob_before": before, "log_prob_after": after}
        # Relabel used modes 0..K-1 in order of first use.
        _, first = np.unique(z[z >= 0], return_index=True)
        used = z[z >= 0][np.sort(first)]
        K = used.size
        remap = np.full(Fb.shape[1], -1, dtype=np.intp)
        remap[used] = np.arange(K)
        zz = np.where(z >= 0, remap[np.maximum(z, 0)], -1)
        self.features_ = Fb[:, used].copy()
        seg = []
        for i in range(data.N):
            s = np.full(ys[i].shape[0], -1, dtype=np.intp)
            s[r:] = zz[data.starts[i]:data.starts[i + 1]]
            seg.append(s)
        self.segmentation_ = seg
        self.num_modes_ = int(K)
        # Fitted modes: MNIW posterior means given the chosen segmentation (standardised units) ...
        prior = data.prior
        count, YY, YP, PP = mniw.stats_from_assignment(data.X, zz, K, n)
        post = mniw.posterior(prior, count, YY, YP, PP)
        R = mniw.residual_scatter(data.X, zz, post.M, n)
        post = mniw.posterior(prior, count, YY, YP, PP, resid_scatter=R)
        A, Sigma = mniw.posterior_mean(post, n)
        # ... mapped back to the original units.
        lag_std = A[:, :, :n * r].reshape(K, n, r, n).transpose(0, 2, 1, 3)      # (K, r, n, n)
        lags = lag_std * scale[None, None, :, None] / scale[None, None, None, :]
        offsets = mean[None, :] + scale[None, :] * A[:, :, -1] - np.einsum("krij,j->ki", lags, mean)
        covs = Sigma * scale[None, :, None] * scale[None, None, :]
        self.lags_, self.offsets_, self.covs_ = lags, offsets, 0.5 * (covs + np.swapaxes(covs, 1, 2))
        hyp = res.best_hyper
        self.hyperparameters_ = dict(hyp)
        counts = np.zeros((K, K))
        for s in seg:   # per series, vectorised inside
            v = s[s >= 0]
            np.add.at(counts, (v[:-1], v[1:]), 1.0)
        T = counts + hyp["alpha"] + hyp["kappa"] * np.eye(K)
        self._log_transmat = np.log(T / T.sum(1, keepdims=True))
        self.preprocessing_ = {"standardize": bool(self.standardize), "mean": mean.tolist(),
                               "scale": scale.tolist(), "order": r, "emission": self.emission,
                               "conditioning_rows": r,
                               "description": "x = (y - mean) / scale per channel before sampling; fitted modes "
                                              "are reported in the original units"}
        timing = {}
        for res_ in results:
            for k_, v in res_.timings.items():
                timing[k_] = timing.get(k_, 0.0) + v
        total_it = sum(res_.iterations for res_ in results)
        self.timings_ = {"wall_seconds": elapsed, "iterations": total_it,
                         **{f"{k_}_per_iteration": v / max(total_it, 1) for k_, v in timing.items()}}

    # ------------------------------------------------------------------------------------------
    def _check_fitted(self):
        if not hasattr(self, "segmentation_"):
            raise ValueError("this BpArHmm is not fitted yet: call fit(series) first")

    def mode_log_likelihoods(self, series: Sequence[np.ndarray]) -> list[np.ndarray]:
        """``log p(y_t | mode k, history)`` (T_i - r, K) per series under the fitted modes (original units)."""
        self._check_fitted()
        r, n = self.preprocessing_["order"], self.lags_.shape[2]
        ys = self._validate_series(series, r + 2, n)
        return [ar_log_likelihoods(y, self.lags_, self.offsets_, self.covs_) for y in ys]

    def predict(self, series: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Viterbi mode sequences of ``series`` under the fitted modes and pooled sticky transitions
        (uniform initial mode); -1 on the first r rows of each series."""
        self._check_fitted()
        r, K = self.preprocessing_["order"], self.num_modes_
        out = []
        for le in self.mode_log_likelihoods(series):
            z = hmm.viterbi(le[None], self._log_transmat, np.full(K, -np.log(K)))[0][0]
            out.append(np.concatenate([np.full(r, -1, dtype=np.intp), z]))
        return out
