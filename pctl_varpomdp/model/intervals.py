"""Transition counts per action and simultaneous confidence intervals.

Counting convention: a mode change ``z_t -> z_{t+1}`` (self-transitions
included) is credited to the action of row t; pairs where either mode is -1
(conditioning rows) are skipped.

Intervals: for every estimated entry ``p(s, a, s')`` a two-sided interval
from the ``n = n(s, a)`` next states seen at (s, a), clipped to [0, 1]. The
failure probability ``delta`` is split over all E = A K^2 entries (union
bound: ``delta' = delta / E``; all entries rather than only the observed ones,
because which (s, a) rows receive data is itself random), so all intervals hold
*simultaneously* with probability >= 1 - delta.

Why the visit count needs care: ``n(s, a)`` is random (it depends on the very
draws being averaged, e.g. through self-loops), but the successors drawn at the
1st, 2nd, ... visit of (s, a) are an iid sequence with law ``T[a, s, :]`` (strong
Markov property; think of one pre-drawn stack of successors per (s, a) that the
process reads from), and the data are its first ``n(s, a)`` elements. An interval
valid at every n *simultaneously* is therefore valid at the random n. Four
formulas (``bound``):

* ``"beta-binomial"`` (default): Robbins' beta-binomial mixture confidence
  sequence. For the indicators ``X_i = 1{i-th successor = s'}`` (k ones in n) and
  a Beta(1/2, 1/2) mixing prior, ``M_n(p) = B(a + k, b + n - k) / B(a, b) /
  (p^k (1 - p)^(n - k))`` is a nonnegative martingale with ``M_0 = 1`` under the
  true p, so by Ville's inequality ``P(exists n: M_n(p) >= 1 / delta') <= delta'``:
  the set ``{p : M_n(p) < 1 / delta'}`` holds for all n at once (time-uniform,
  "anytime-valid"). It is an interval (``log M_n`` is convex in p, below 0 at
  k / n), found by vectorised bisection. Its width grows like
  ``sqrt(log(n) / n)`` instead of the ``sqrt(log(N) / n)`` of the union over n.
* ``"binomial"``: the exact Clopper–Pearson interval of the binomial
  count at level ``delta' / N``, a union bound over the sample sizes
  ``n = 1..N`` (N = the number of row pairs, fixed by the series lengths), so
  it too holds at the random n, paying ``ln N`` for every entry.
  Much tighter than Hoeffding for probabilities near 0 or 1 (a count of 3 in
  650 visits gives an upper bound near 0.03 instead of 0.12).
* ``"hoeffding-anytime"``: ``eps = sqrt(ln(2 N / delta') / (2 n))``, the same
  union bound over n with Hoeffding's inequality.
* ``"hoeffding"``: the plain fixed-sample-size formula
  ``eps = sqrt(ln(2 / delta') / (2 n))``; strictly valid only when the number
  of visits of each (s, a) is fixed in advance.

Rows without data (a mode never left under an action): vacuous interval [0, 1]
for every entry; the point estimate is the row pooled over the other actions
if that mode has any data, else a self-loop; such rows are listed in
:attr:`TransitionEstimate.unobserved`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from pctl_varpomdp.errors import DataError

BOUNDS = ("beta-binomial", "binomial", "hoeffding-anytime", "hoeffding")
DEFAULT_BOUND = "beta-binomial"
MIXTURE_PRIOR = (0.5, 0.5)   # Beta(a, b) of the mixture: Jeffreys, fixed before any data are seen
_BISECTION_STEPS = 64        # halvings of [0, 1]: below float resolution


@dataclass(frozen=True, eq=False)
class TransitionEstimate:
    """Dense (A, K, K) ``counts``, ``point``, ``lower``, ``upper``; ``eps`` (A, K) the largest
    distance from the point estimate to an interval end in each row (1.0 for unobserved rows); ``unobserved`` list of (action, state) index pairs;
    ``delta`` the simultaneous failure probability; ``bound`` the formula used."""

    counts: np.ndarray
    point: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    eps: np.ndarray
    unobserved: tuple[tuple[int, int], ...]
    delta: float
    bound: str
    num_entries: int
    num_samples: int


def count_transitions(segmentations: Sequence[np.ndarray], actions: Sequence[np.ndarray] | None,
                      num_modes: int, num_actions: int) -> np.ndarray:
    """(A, K, K) integer counts n(a, s, s') over all series (``actions`` None: one action 0)."""
    counts = np.zeros((num_actions, num_modes, num_modes), dtype=np.int64)
    for i, z in enumerate(segmentations):
        z = np.asarray(z, dtype=int)
        a = np.zeros(z.shape[0], dtype=int) if actions is None else np.asarray(actions[i], dtype=int)
        if a.shape[0] != z.shape[0]:
            raise DataError(f"series {i + 1}: {a.shape[0]} actions for {z.shape[0]} modes; one per row needed")
        src, dst, act = z[:-1], z[1:], a[:-1]
        ok = (src >= 0) & (dst >= 0)
        np.add.at(counts, (act[ok], src[ok], dst[ok]), 1)
    return counts


def hoeffding_eps(n: np.ndarray, delta_entry: float, *, anytime: bool = False, num_samples: int = 1) -> np.ndarray:
    """Hoeffding half-widths for sample sizes ``n`` (> 0) at per-entry failure probability
    ``delta_entry`` (``anytime``: union bound over n = 1..num_samples)."""
    n = np.asarray(n, dtype=float)
    log_term = np.log(2.0 / delta_entry)
    if anytime:
        log_term = log_term + np.log(max(int(num_samples), 1))
    return np.sqrt(log_term / (2.0 * n))


def clopper_pearson(counts: np.ndarray, n: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact two-sided binomial interval (each tail alpha / 2) for ``counts`` of ``n`` (broadcast)."""
    from scipy.stats import beta  # start-up time: scipy.stats costs ~0.3 s, only this bound needs it

    x = np.asarray(counts, dtype=float)
    n = np.broadcast_to(np.asarray(n, dtype=float), x.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where(x > 0, beta.ppf(alpha / 2, np.maximum(x, 1), n - x + 1), 0.0)
        hi = np.where(x < n, beta.ppf(1 - alpha / 2, x + 1, np.maximum(n - x, 1)), 1.0)
    return np.nan_to_num(lo, nan=0.0), np.nan_to_num(hi, nan=1.0)


def _log_mixture_ratio(p: np.ndarray, k: np.ndarray, n: np.ndarray, log_norm: np.ndarray) -> np.ndarray:
    """``log M_n(p)`` of the beta-binomial mixture; ``log_norm`` = log B(a + k, b + n - k) - log B(a, b)."""
    from scipy.special import xlog1py, xlogy  # start-up time: only the mixture bound needs scipy.special

    with np.errstate(divide="ignore"):
        return log_norm - xlogy(k, p) - xlog1py(n - k, -p)


def beta_binomial_interval(counts: np.ndarray, n: np.ndarray, alpha: float, *,
                           prior: tuple[float, float] = MIXTURE_PRIOR) -> tuple[np.ndarray, np.ndarray]:
    """Time-uniform interval ``{p : M_n(p) < 1 / alpha}`` of Robbins' beta-binomial mixture (broadcast).

    With ``k = counts`` ones in ``n`` iid Bernoulli(p) draws, ``P(exists n: p outside) <= alpha``
    (Ville's inequality), so the interval holds at a random, data-dependent ``n``. ``log M_n`` is
    convex in p with its minimum (<= 0) at k / n, so each end is the one root on its side, found
    by bisection on all entries at once; the ends returned are the outer ends of the final
    brackets, so the interval contains the exact one. ``n = 0`` gives [0, 1].
    """
    from scipy.special import betaln  # start-up time: only the mixture bound needs scipy.special

    a, b = (float(x) for x in prior)
    if not (a > 0 and b > 0):
        raise DataError(f"mixture prior Beta(a, b) needs a, b > 0, got {prior!r}")
    if not 0.0 < alpha < 1.0:
        raise DataError(f"alpha must be in (0, 1), got {alpha!r}")
    k = np.asarray(counts, dtype=float)
    n = np.asarray(n, dtype=float)
    k, n = np.broadcast_arrays(k, n)
    if np.any(k < 0) or np.any(k > n):
        raise DataError("beta_binomial_interval: counts must lie in 0..n")
    log_norm = betaln(a + k, b + n - k) - betaln(a, b)
    level = np.log(1.0 / alpha)
    centre = np.where(n > 0, k / np.maximum(n, 1), 0.5)
    inside = lambda p: _log_mixture_ratio(p, k, n, log_norm) < level  # noqa: E731
    # lower end: root in (0, k/n) when k > 0 (log M -> inf at 0); 0 when k = 0
    lo_out, lo_in = np.zeros_like(centre), centre.copy()
    hi_in, hi_out = centre.copy(), np.ones_like(centre)
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo_out + lo_in)
        ok = inside(mid)
        lo_in = np.where(ok, mid, lo_in)
        lo_out = np.where(ok, lo_out, mid)
        mid = 0.5 * (hi_in + hi_out)
        ok = inside(mid)
        hi_in = np.where(ok, mid, hi_in)
        hi_out = np.where(ok, hi_out, mid)
    lower = np.where((k > 0) & (n > 0), lo_out, 0.0)
    upper = np.where((k < n) & (n > 0), hi_out, 1.0)
    return lower, upper


def entry_intervals(counts: np.ndarray, n: np.ndarray, delta_entry: float, *, bound: str = DEFAULT_BOUND,
                    num_samples: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Per-entry ``(lower, upper)`` at failure probability ``delta_entry`` each, elementwise over
    ``counts`` and row sizes ``n`` (broadcast; any leading batch shape), before the row-sum
    tightening of :func:`estimate_transitions`. ``num_samples`` is the N of the union over n
    (``binomial``, ``hoeffding-anytime``)."""
    if bound not in BOUNDS:
        raise DataError(f"interval bound must be one of {', '.join(BOUNDS)}; got {bound!r}")
    counts = np.asarray(counts, dtype=float)
    nn = np.maximum(np.asarray(n, dtype=float), 1)
    point = counts / nn
    if bound == "beta-binomial":
        lower, upper = beta_binomial_interval(counts, nn, delta_entry)
    elif bound == "binomial":
        lower, upper = clopper_pearson(counts, nn, delta_entry / max(num_samples, 1))
    else:
        half = hoeffding_eps(nn, delta_entry, anytime=bound == "hoeffding-anytime", num_samples=num_samples)
        return np.clip(point - half, 0.0, 1.0), np.clip(point + half, 0.0, 1.0)
    # both exact intervals contain counts/n; guard the float ends anyway
    return np.minimum(lower, point), np.maximum(upper, point)


def simultaneous_intervals(counts: np.ndarray, delta: float, *, bound: str = DEFAULT_BOUND,
                           num_samples: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` of every entry of (..., A, K, K) ``counts`` (leading axes: independent data
    sets), all A K^2 entries of one data set holding together with probability >= 1 - ``delta``,
    tightened by the row sums (what any distribution inside the box must satisfy). Rows without
    data are returned as computed from n = 1 (callers replace them by [0, 1])."""
    counts = np.asarray(counts)
    num_entries = int(np.prod(counts.shape[-3:]))
    n = counts.sum(axis=-1, keepdims=True)
    lower, upper = entry_intervals(counts, np.maximum(n, 1), delta / max(num_entries, 1), bound=bound,
                                   num_samples=num_samples)
    # any distribution inside the box satisfies p_j <= 1 - sum_{i != j} lower_i ...
    upper = np.minimum(upper, 1.0 - (lower.sum(axis=-1, keepdims=True) - lower))
    # ... and p_j >= 1 - sum_{i != j} upper_i (raises the mass common to every model of the set)
    lower = np.maximum(lower, 1.0 - (upper.sum(axis=-1, keepdims=True) - upper))
    return lower, upper


def estimate_transitions(counts: np.ndarray, delta: float = 0.01, *, bound: str = DEFAULT_BOUND,
                         max_samples: int | None = None) -> TransitionEstimate:
    """Point estimates and simultaneous intervals from (A, K, K) ``counts`` (see module docstring).

    ``max_samples`` is the N of the union bound over sample sizes: a number fixed before
    the data are seen that no n(s, a) can exceed, e.g. the number of row pairs of the
    series (default: the total count, which is that number when every pair is counted).
    """
    if not 0.0 < delta < 1.0:
        raise DataError(f"delta must be in (0, 1), got {delta}")
    if bound not in BOUNDS:
        raise DataError(f"interval bound must be one of {', '.join(BOUNDS)}; got {bound!r}")
    counts = np.asarray(counts, dtype=np.int64)
    num_actions, k, _ = counts.shape
    n = counts.sum(axis=2)                                   # (A, K)
    observed = n > 0
    # all A*K*K entries share delta, not only the observed ones: which rows get data is random
    num_entries = num_actions * k * k
    num_samples = int(n.sum()) if max_samples is None else int(max_samples)
    if num_samples < int(n.sum()):
        raise DataError(f"max_samples = {num_samples} is smaller than the {int(n.sum())} counted transitions")
    nn = np.maximum(n, 1)
    point = np.where(observed[..., None], counts / nn[..., None], 0.0)
    lower, upper = simultaneous_intervals(counts, delta, bound=bound, num_samples=num_samples)
    # unobserved rows: pooled over actions when the mode has data, else a self-loop
    pooled_counts = counts.sum(axis=0)
    pooled_n = pooled_counts.sum(axis=1)
    pooled = np.where(pooled_n[:, None] > 0, pooled_counts / np.maximum(pooled_n, 1)[:, None], np.eye(k))
    point = np.where(observed[..., None], point, pooled[None])
    lower = np.where(observed[..., None], lower, 0.0)
    upper = np.where(observed[..., None], upper, 1.0)
    eps = np.where(observed, np.maximum(upper - point, point - lower).max(axis=2), 1.0)
    unobserved = tuple((int(a), int(s)) for a, s in np.argwhere(~observed))
    return TransitionEstimate(counts=counts, point=point, lower=lower, upper=upper, eps=eps,
                              unobserved=unobserved, delta=float(delta), bound=bound,
                              num_entries=num_entries, num_samples=num_samples)


__all__ = ["TransitionEstimate", "count_transitions", "estimate_transitions", "simultaneous_intervals",
           "entry_intervals", "hoeffding_eps",
           "clopper_pearson", "beta_binomial_interval", "BOUNDS", "DEFAULT_BOUND", "MIXTURE_PRIOR"]
