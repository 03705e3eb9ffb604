"""Convergence diagnostics across chains: split R-hat and effective sample size."""

from __future__ import annotations

from dataclasses import dataclass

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
