"""Transition counts per action and simultaneous confidence intervals (DESIGN §6).

Counting convention: a mode change ``z_t -> z_{t+1}`` (self-transitions
included) is credited to the action of row t; pairs where either mode is -1
(conditioning rows) are skipped.

Intervals: for every estimated entry ``p(s, a, s')`` a two-sided interval
from the ``n = n(s, a)`` next states seen at (s, a), clipped to [0, 1]. The
failure probability ``delta`` is split over all E = A K^2 entries (union
bound: ``delta' = delta / E``; all entries rather than only the observed ones,
because which (s, a) rows receive data is itself random), so all intervals hold
*simultaneously* with probability >= 1 - delta. Three formulas (``bound``):

* ``"binomial"`` (default): the exact Clopper–Pearson interval of the binomial
  count at level ``delta' / N``, a union bound over the sample sizes
  ``n = 1..N`` (N = the number of row pairs, fixed by the series lengths):
  ``n(s, a)`` is random (it depends on the very draws being averaged, e.g.
  through self-loops), while the next states at successive visits of (s, a) are
  iid (strong Markov property), so a fixed-n interval holds for each n.
  Much tighter than Hoeffding for probabilities near 0 or 1 (a count of 3 in
  650 visits gives an upper bound near 0.03 instead of 0.12).
* ``"hoeffding-anytime"``: ``eps = sqrt(ln(2 N / delta') / (2 n))``, the same
  union bound over n with Hoeffding's inequality.
* ``"hoeffding"``: the plain fixed-sample-size formula
  ``eps = sqrt(ln(2 / delta') / (2 n))`` of DESIGN §6; strictly valid only when
  the number of visits of each (s, a) is fixed in advance.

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

BOUNDS = ("binomial", "hoeffding-anytime", "hoeffding")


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
    from scipy.stats import beta

    x = np.asarray(counts, dtype=float)
    n = np.broadcast_to(np.asarray(n, dtype=float), x.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where(x > 0, beta.ppf(alpha / 2, np.maximum(x, 1), n - x + 1), 0.0)
        hi = np.where(x < n, beta.ppf(1 - alpha / 2, x + 1, np.maximum(n - x, 1)), 1.0)
    return np.nan_to_num(lo, nan=0.0), np.nan_to_num(hi, nan=1.0)


def estimate_transitions(counts: np.ndarray, delta: float = 0.01, *, bound: str = "binomial",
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
    delta_entry = delta / max(num_entries, 1)
    nn = np.maximum(n, 1)
    point = np.where(observed[..., None], counts / nn[..., None], 0.0)
    if bound == "binomial":
        lower, upper = clopper_pearson(counts, nn[..., None], delta_entry / max(num_samples, 1))
        # the exact interval always contains counts/n; guard the float ends anyway
        lower, upper = np.minimum(lower, point), np.maximum(upper, point)
    else:
        half = hoeffding_eps(nn, delta_entry, anytime=bound == "hoeffding-anytime", num_samples=num_samples)
        lower = np.clip(point - half[..., None], 0.0, 1.0)
        upper = np.clip(point + half[..., None], 0.0, 1.0)
    # any distribution inside the box also satisfies p_j <= 1 - sum_{i != j} lower_i
    upper = np.minimum(upper, 1.0 - (lower.sum(axis=2, keepdims=True) - lower))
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


__all__ = ["TransitionEstimate", "count_transitions", "estimate_transitions", "hoeffding_eps",
           "clopper_pearson", "BOUNDS"]
