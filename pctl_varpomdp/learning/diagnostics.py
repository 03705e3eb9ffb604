"""Convergence diagnostics across chains: split R-hat and effective sample size of traced scalars,
and the agreement of the chains' segmentations (label-invariant Hamming distance, optimal matching)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .metrics import hamming_distance, match_labels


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


# Thresholds of the convergence warning: split R-hat above 1.1 (BDA3 §11.4's rule of thumb for
# "not yet mixed"; stricter 1.01 would flag almost every affordable run of this sampler) or an
# effective sample size below 50 (fewer draws make the R-hat and the best-sample choice noise).
RHAT_MAX = 1.1
ESS_MIN = 50.0
_MIN_DRAWS = 8   # per chain after burn-in: split into halves of >= 4 draws (what ess() needs)


@dataclass(frozen=True)
class Convergence:
    """R-hat / ESS of one traced quantity, each None when undefined, with the reason and any warnings."""

    name: str
    draws: int
    chains: int
    rhat: float | None
    ess: float | None
    undefined: str | None
    warnings: tuple[str, ...]

    def text(self) -> str:
        if self.undefined:
            return f"R-hat/ESS({self.name}) undefined: {self.undefined}"
        if np.isinf(self.rhat):
            return f"R-hat({self.name}) infinite (stuck chains), ESS({self.name}) = {self.ess:.3g}"
        return f"R-hat({self.name}) = {self.rhat:.3g}, ESS({self.name}) = {self.ess:.3g}"


def check_convergence(chains: np.ndarray, name: str = "log_prob", *, rhat_max: float = RHAT_MAX,
                      ess_min: float = ESS_MIN) -> Convergence:
    """Split R-hat and ESS of post-burn-in draws (chains, draws), with a warning when R-hat exceeds
    ``rhat_max`` or ESS is below ``ess_min``.  Draws that are not finite (a chain stopped early)
    are cut off for every chain.  Too few draws leave both undefined: then that is the warning."""
    x = np.asarray(chains, dtype=float)
    if x.ndim == 1:
        x = x[None]
    finite = np.isfinite(x).all(0)
    stop = int(np.argmin(finite)) if not finite.all() else x.shape[1]
    x = x[:, :stop]
    m, n = x.shape
    if n < _MIN_DRAWS:
        why = (f"only {n} post-burn-in draw{'s' if n != 1 else ''} per chain (at least {_MIN_DRAWS} are needed); "
               "run more iterations")
        return Convergence(name, n, m, None, None, why, (f"convergence of {name} cannot be assessed: {why}",))
    r, e = split_rhat(x), ess(x)
    warns = []
    if np.isinf(r):
        warns.append(f"R-hat of {name} is infinite (each half-chain is constant, at different values): the "
                     "chains are stuck; run more iterations (or chains) before trusting the segmentation")
    elif r > rhat_max:
        warns.append(f"R-hat of {name} is {r:.3g} > {rhat_max:g}: {'the ' + str(m) + ' chains have' if m > 1 else 'the chain has'} not "
                     "mixed; run more iterations (or chains) before trusting the segmentation")
    if e < ess_min:
        warns.append(f"effective sample size of {name} is {e:.3g} < {ess_min:g} ({m} x {n} post-burn-in "
                     "draws): run more iterations")
    return Convergence(name, n, m, float(r), float(e), None, tuple(warns))


# Chains whose reported segmentations differ on more than this fraction of rows (after optimal
# matching) are reported as disagreeing: the reported sample is then one of several answers.
DISAGREE_MAX = 0.05


@dataclass(frozen=True, eq=False)
class Agreement:
    """How far the chains' segmentations are apart, in label-invariant Hamming distance.

    ``reference`` is the chain whose reported sample the others are matched to; ``pairwise``
    (C, C) the distances between the chains' reported samples; ``disagree`` (T,) bool the rows
    where some chain's matched mode differs from the reference's; ``trace`` (C, draws) the distance
    of each chain's kept post-burn-in draws to the reference sample (a traced scalar for R-hat/ESS).
    """

    reference: int
    pairwise: np.ndarray
    disagree: np.ndarray
    trace: np.ndarray


def chain_agreement(samples, traces, reference: int) -> Agreement:
    """Agreement of ``samples`` (C arrays (T,), each chain's reported z, -1 = not labelled) with
    ``samples[reference]``; ``traces`` (C arrays (draws_c, T)) are each chain's kept draws, cut to the
    fewest draws of any chain so that the trace is rectangular."""
    C = len(samples)
    ref = np.asarray(samples[reference])
    pairwise = np.zeros((C, C))
    for a in range(C):          # C(C-1)/2 matchings of small contingency tables
        for b in range(a + 1, C):
            pairwise[a, b] = pairwise[b, a] = hamming_distance(samples[a], samples[b])
    labelled = ref >= 0
    disagree = np.zeros(ref.size, dtype=bool)
    for c in range(C):
        disagree |= labelled & (match_labels(ref, samples[c]) != ref)
    draws = min(len(t) for t in traces) if C else 0
    trace = np.array([[hamming_distance(ref, t[d]) for d in range(draws)] for t in traces]).reshape(C, draws)
    return Agreement(reference, pairwise, disagree, trace)


def row_runs(mask: np.ndarray, starts: np.ndarray, offset: int = 0) -> list[list[list[int]]]:
    """Per series, the maximal runs ``[first, stop)`` of True in ``mask`` (T,), in the series' own row
    numbers (``offset`` added: the conditioning rows in front of the first labelled one)."""
    out = []
    for a, b in zip(starts[:-1], starts[1:]):
        m = np.concatenate([[False], np.asarray(mask[a:b], bool), [False]])
        edges = np.flatnonzero(m[1:] != m[:-1]).reshape(-1, 2)
        out.append((edges + offset).tolist())
    return out
