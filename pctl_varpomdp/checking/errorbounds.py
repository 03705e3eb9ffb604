"""Error terms of the PBVI planner (docs/semantics.md#planning-pbvi): eps_B and eps_obs.

``eps_B = max_{b in simplex} min_{b~ in B} ||b - b~||_1``.  A random sample of the
simplex only gives a *lower* estimate; :func:`eps_b_upper` gives a sound upper
bound from a grid: for the grid ``G_m = {x / m : x integer >= 0, sum x = m}``,
every simplex point ``b`` is within ``rho_m`` (L1) of some grid point, so by the
triangle inequality ``eps_B <= rho_m + max_{g in G_m} min_{b~} ||g - b~||_1``.

Derivation of ``rho_m``: write ``m b = f + phi`` with integer floors ``f`` and
fractional parts ``phi in [0, 1)``; ``j = sum phi`` is an integer in 0..S-1.  Round
the j largest fractional parts up and the rest down; the rounded point is in
``G_m`` and its L1 error is ``(2/m) * sum_{down} phi``.  The S-j rounded-down
parts are each <= every rounded-up part (call the threshold x), so
``sum_down <= min((S-j) x, j (1-x)) <= j (S-j) / S``.  Hence
``rho_m = (2/m) max_j j (S-j) / S`` (tight for S = 2 and S = 3 at m = 1).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

# Largest simplex grid of the sound eps_B bound (k-d tree queries, ~0.2 s at 3e5 points);
# when even the coarsest useful grid is larger, the trivial bound 2 is reported.
DEFAULT_GRID_POINTS = 300_000
KD_TREE_MAX_DIM = 8


def rounding_radius(num_states: int, resolution: int) -> float:
    """``rho_m``: max L1 distance from a simplex point to the nearest point of ``G_m``."""
    s = num_states
    best = max(j * (s - j) for j in range(s)) / s
    return 2.0 * best / resolution


def grid_size(num_states: int, resolution: int) -> int:
    """Number of points of ``G_m`` in the (S-1)-simplex: C(m + S - 1, S - 1)."""
    return math.comb(resolution + num_states - 1, num_states - 1)


def simplex_grid(num_states: int, resolution: int) -> np.ndarray:
    """All points of ``G_m`` as a (C(m+S-1, S-1), S) array (rows sum to 1)."""
    m = resolution
    parts = np.zeros((1, 0), dtype=np.int64)
    remaining = np.array([m], dtype=np.int64)
    for _ in range(num_states - 1):
        counts = remaining + 1
        rep_parts = np.repeat(parts, counts, axis=0)
        rep_rem = np.repeat(remaining, counts)
        starts = np.repeat(np.cumsum(counts) - counts, counts)
        values = np.arange(rep_rem.size) - starts  # 0..remaining per parent
        parts = np.column_stack([rep_parts, values])
        remaining = rep_rem - values
    parts = np.column_stack([parts, remaining])
    return parts / m


def min_l1_distances(points: np.ndarray, beliefs: np.ndarray, *, block_bytes: int = 32 << 20) -> np.ndarray:
    """``min_{b in beliefs} ||p - b||_1`` for every row of ``points`` (P, S).

    Low dimension: exact nearest-neighbour queries of a k-d tree in the L1 metric;
    higher dimension (k-d trees degrade): chunked broadcasting.
    """
    points = np.asarray(points, dtype=float)
    beliefs = np.asarray(beliefs, dtype=float)
    p, s = points.shape
    if s <= KD_TREE_MAX_DIM:
        dist, _ = cKDTree(beliefs).query(points, k=1, p=1)
        return np.asarray(dist, dtype=float)
    rows = max(1, block_bytes // max(1, 8 * beliefs.shape[0] * s))
    out = np.empty(p)
    for i in range(0, p, rows):
        out[i:i + rows] = np.abs(points[i:i + rows, None, :] - beliefs[None]).sum(axis=2).min(axis=1)
    return out


def eps_b_upper(beliefs: np.ndarray, *, max_grid_points: int = DEFAULT_GRID_POINTS) -> tuple[float, str]:
    """Sound upper bound on eps_B of ``beliefs`` (M, S) and a description of how it was obtained.

    Uses the finest grid of at most ``max_grid_points`` points; returns ``(2.0, "trivial ...")`` when no
    grid gives anything below the trivial bound 2.
    """
    m_pts, s = beliefs.shape
    if s == 1:
        return 0.0, "single state"
    best_m = 0
    m = 1
    while grid_size(s, m) <= max_grid_points:
        best_m = m
        m += 1 if m < 8 else max(1, m // 4)
    while m - best_m > 1:  # the strides may overshoot: bisect to the finest tractable m
        mid = (best_m + m) // 2
        best_m, m = (mid, m) if grid_size(s, mid) <= max_grid_points else (best_m, mid)
    if best_m == 0 or rounding_radius(s, best_m) >= 2.0:
        return 2.0, (f"trivial bound 2 (a simplex grid fine enough for {s} states is intractable; "
                     "see eps_B_sampled for a lower estimate)")
    # The largest tractable m is not always the best (rounding can land on a
    # coarser grid's points), but it is a sound choice and the usual winner.
    grid = simplex_grid(s, best_m)
    bound = rounding_radius(s, best_m) + float(min_l1_distances(grid, beliefs).max())
    if bound >= 2.0:
        return 2.0, f"trivial bound 2 (grid resolution {best_m} gives no better)"
    return bound, f"grid of resolution {best_m} ({grid.shape[0]} points) + rounding radius"


def eps_b_sampled(beliefs: np.ndarray, rng: np.random.Generator, *, samples: int = 4096) -> float:
    """A LOWER estimate of eps_B: max over simplex vertices and uniform Dirichlet samples."""
    s = beliefs.shape[1]
    probes = np.vstack([np.eye(s), rng.dirichlet(np.ones(s), size=samples)])
    return float(min_l1_distances(probes, beliefs).max())


def eps_obs(regions: int, samples: int, delta: float) -> float:
    """L1 deviation of an empirical distribution over ``regions`` cells from ``samples`` draws.

    Weissman et al.: ``P(||p_hat - p||_1 >= eps) <= (2^K - 2) exp(-L eps^2 / 2)``, hence
    ``eps = sqrt(2 (K ln 2 + ln(1/delta)) / L)`` holds with probability >= 1 - delta.
    """
    if samples <= 0:
        return 2.0
    k = max(1, int(regions))
    return math.sqrt(2.0 * (k * math.log(2.0) + math.log(1.0 / delta)) / samples)
