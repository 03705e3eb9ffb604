"""Belief points per stage: the reachable belief tree while it is small, then a subset of it
chosen by simulation weight and farthest-point expansion.

Depth ``d`` (decision ``d + 1`` of ``H``, ``H - d`` steps to go) starts from the roots (the
beliefs after the initial observation).  Each depth expands the previous depth's points under
every available action and observation with positive probability and merges equal beliefs.  If
at most ``budget`` remain, all are kept (that depth is *complete*); otherwise half of the budget
is drawn by reach probability under the uniformly random policy (where simulation would go) and
the rest by farthest-point (k-centre) selection in L1 among a random candidate pool (what
simulation misses), as in PBVI's belief-set expansion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pctl_varpomdp.checking.discrete.belief import Problem, available, roots, successors, unique_beliefs

POOL_FACTOR = 20  # farthest-point candidates per selected point
POINT_DECIMALS = 12  # beliefs this close are one point (points only guide the bounds; any set is sound)


@dataclass(frozen=True, eq=False)
class StagePoints:
    """``points[t]`` (n_t, S) where t steps remain (t = 1..H; index 0 is empty) and
    ``complete[t]``: every reachable belief of that stage is in ``points[t]``."""

    points: tuple[np.ndarray, ...]
    complete: tuple[bool, ...]

    @property
    def all_complete(self) -> bool:
        return all(self.complete[1:])


def farthest_points(rng: np.random.Generator, C: np.ndarray, chosen: np.ndarray, count: int) -> np.ndarray:
    """Indices of ``count`` rows of ``C`` picked greedily, each farthest (L1) from all picked so far
    (starting from the rows ``chosen``); candidates beyond ``POOL_FACTOR * count`` are subsampled."""
    free = np.setdiff1d(np.arange(C.shape[0]), chosen)
    if count <= 0 or free.size == 0:
        return np.empty(0, dtype=np.int64)
    if free.size > POOL_FACTOR * count:
        free = rng.choice(free, POOL_FACTOR * count, replace=False)
    pool = C[free]
    if chosen.size:
        dist = np.abs(pool[:, None, :] - C[chosen][None, :, :]).sum(-1).min(1) if chosen.size * pool.size < 5e7 \
            else np.full(pool.shape[0], np.inf)
    else:
        dist = np.full(pool.shape[0], np.inf)
    picked = []
    for _ in range(min(count, pool.shape[0])):
        i = int(dist.argmax())
        picked.append(i)
        dist = np.minimum(dist, np.abs(pool - pool[i]).sum(1))
        dist[i] = -1.0
    return free[np.array(picked, dtype=np.int64)]


def expand(problem: Problem, B: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All distinct successors of ``B`` (n, S) under available actions, with reach weights under
    the uniformly random policy (weights ``w`` (n,) of the parents)."""
    prob, post = successors(B, problem.T, problem.O)
    avail = available(B, problem.enabled)
    share = avail / avail.sum(1, keepdims=True)
    weight = w[:, None, None] * share[:, :, None] * prob            # (n, A, Z)
    keep = (prob > 0) & avail[:, :, None]
    C, cw = unique_beliefs(post[keep], weight[keep], decimals=POINT_DECIMALS)
    return C, cw


def stage_points(problem: Problem, horizon: int, budget: int, rng: np.random.Generator,
                 extra: list[np.ndarray] | None = None) -> StagePoints:
    """Points for stages H..1 (see the module doc); ``extra[t]`` (k, S) are added to stage t
    (e.g. beliefs visited by a previous policy)."""
    S = problem.num_states
    w, B = roots(problem)
    depth_points, depth_complete = [B], [True]
    for _ in range(1, horizon):
        C, cw = expand(problem, depth_points[-1], w)
        if C.shape[0] <= budget:
            B, w, complete = C, cw, depth_complete[-1]
        else:
            half = budget // 2
            p = cw / cw.sum()
            nz = np.count_nonzero(p)
            first = rng.choice(C.shape[0], min(half, nz), replace=False, p=p)
            rest = farthest_points(rng, C, first, budget - first.size)
            idx = np.concatenate([first, rest])
            B, w, complete = C[idx], cw[idx] / cw[idx].sum(), False
        depth_points.append(B)
        depth_complete.append(complete)
    points = [np.empty((0, S))] + [None] * horizon
    complete = [True] + [False] * horizon
    for d, (P, c) in enumerate(zip(depth_points, depth_complete)):
        t = horizon - d
        if extra is not None and extra[t] is not None and extra[t].size:
            P = unique_beliefs(np.concatenate([P, extra[t]]), decimals=POINT_DECIMALS)[0]
        points[t] = P
        complete[t] = c
    return StagePoints(tuple(points), tuple(complete))
