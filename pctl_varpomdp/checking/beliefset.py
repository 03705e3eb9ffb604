"""Belief point sets for PBVI: per-stage points with observation histories.

Sources (any subset, by name):

* ``"initial"``   — (b0, h0) itself (always at depth 0);
* ``"user"``      — user-given beliefs;
* ``"vertices"``  — the simplex vertices (when there are few enough states);
* ``"random"``    — uniform Dirichlet points;
* ``"simulated"`` — agent beliefs reached by forward simulation of the TRUE model
  from (b0, h0) under uniformly random actions, with their histories;
* ``"expansion"`` — Pineau, Gordon & Thrun's farthest-successor expansion: each
  selected point of depth d-1 gets one simulated successor per action, and the one
  farthest (L1) from the points selected so far is added at depth d.

``history`` mode uses one point set per depth (stage t = horizon - depth); points
without a history of their own (user, vertices, random) borrow the history of a
randomly chosen simulated point of the same depth.  ``paper`` mode pools all depths
into one set, used at every stage, as in the paper.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from pctl_varpomdp.checking import belief as bf
from pctl_varpomdp.checking.errorbounds import min_l1_distances
from pctl_varpomdp.checking.options import BELIEF_SOURCES
from pctl_varpomdp.checking.pbvi import BeliefPoints
from pctl_varpomdp.model.varpomdp import ObservationModel

SOURCES = DEFAULT_SOURCES = BELIEF_SOURCES


def farthest_point_order(candidates: np.ndarray, selected: np.ndarray, count: int) -> np.ndarray:
    """Greedy farthest-point choice of ``count`` rows of ``candidates`` (C, S) given ``selected`` (M, S).

    Returns candidate indices in pick order; stops early when every candidate is
    at distance 0 from the chosen set.
    """
    c = candidates.shape[0]
    if c == 0 or count <= 0:
        return np.zeros(0, dtype=np.intp)
    if selected.shape[0]:
        # chunked / k-d tree: a (C, M, S) broadcast needs GBs at a few thousand points
        dist = min_l1_distances(candidates, selected)
    else:
        dist = np.full(c, np.inf)
    picks = []
    for _ in range(min(count, c)):  # greedy: each pick depends on the previous ones
        i = int(dist.argmax())
        if dist[i] <= 1e-12:
            break
        picks.append(i)
        dist = np.minimum(dist, np.abs(candidates - candidates[i]).sum(axis=1))
    return np.asarray(picks, dtype=np.intp)


def _successors(rng: np.random.Generator, transitions: np.ndarray, observations: ObservationModel,
                beliefs: np.ndarray, histories: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One simulated successor per (point, action): (M, S), (M, r, n) -> (M, A, S), (M, A, r, n)."""
    m, s = beliefs.shape
    a_count = transitions.shape[0]
    b = np.repeat(beliefs, a_count, axis=0)
    h = np.repeat(histories, a_count, axis=0)
    acts = np.tile(np.arange(a_count), m)
    states = bf.sample_categorical(rng, np.cumsum(b, axis=1))
    nxt = bf.sample_successors(rng, np.cumsum(transitions, axis=2), states, acts)
    obs = bf.sample_observations(rng, observations, nxt, h)
    with np.errstate(divide="ignore"):
        logb = np.log(b)
    logb = bf.update_log(logb, transitions, acts, obs, h, observations)
    new_h = bf.shift_history(h, obs)
    return bf.to_linear(logb).reshape(m, a_count, s), new_h.reshape((m, a_count) + h.shape[1:])


def build_stage_points(rng: np.random.Generator, transitions: np.ndarray, observations: ObservationModel,
                       initial_belief: np.ndarray, initial_history: np.ndarray, horizon: int,
                       points: int, *, mode: str, sources: Sequence[str] = DEFAULT_SOURCES,
                       user_beliefs: np.ndarray | None = None) -> list[BeliefPoints]:
    """Belief points for stages t = 1..horizon (list index t-1), ``points`` per stage."""
    unknown = [x for x in sources if x not in SOURCES]
    if unknown:
        raise ValueError(f"unknown belief source(s) {unknown}; choose from {SOURCES}")
    s = transitions.shape[1]
    a_count = transitions.shape[0]
    b0 = np.asarray(initial_belief, dtype=float)
    h0 = np.asarray(initial_history, dtype=float)
    depths = max(1, horizon)

    # Candidate pools per depth from forward simulation under random actions.
    n_sim = max(4 * points, 64) if "simulated" in sources else 1
    _, _, _, trace = bf.simulate(rng, transitions, observations, b0, h0, depths - 1, n_sim,
                                 lambda d, b, h: rng.integers(0, a_count, size=b.shape[0]), record=True)

    fixed = [b0[None]] if "initial" in sources else []
    if "user" in sources and user_beliefs is not None and len(user_beliefs):
        fixed.append(np.asarray(user_beliefs, dtype=float))
    if "vertices" in sources and s <= max(1, points // 2):
        fixed.append(np.eye(s))
    if "random" in sources:
        fixed.append(rng.dirichlet(np.ones(s), size=max(1, points // 8)))
    fixed_b = np.vstack(fixed) if fixed else np.zeros((0, s))

    def borrow(count: int, pool_h: np.ndarray) -> np.ndarray:
        return pool_h[rng.integers(0, pool_h.shape[0], size=count)]

    def select(pool_b, pool_h, base_b, base_h, budget):
        """Fill ``budget`` points: half farthest-point, the rest random from the (deduplicated) pool."""
        if pool_b.shape[0]:
            key = np.column_stack([pool_b, pool_h.reshape(pool_b.shape[0], -1)])
            _, first = np.unique(key, axis=0, return_index=True)
            first.sort()
            pool_b, pool_h = pool_b[first], pool_h[first]
        far = farthest_point_order(pool_b, base_b, budget // 2 + budget % 2)
        rest = np.setdiff1d(np.arange(pool_b.shape[0]), far)
        n_rand = min(budget - far.size, rest.size)
        rnd = rng.choice(rest, size=n_rand, replace=False) if n_rand > 0 else np.zeros(0, np.intp)
        idx = np.concatenate([far, rnd]).astype(np.intp)
        return np.vstack([base_b, pool_b[idx]]), np.concatenate([base_h, pool_h[idx]])

    if mode == "paper":
        pool_b = np.vstack([tb for tb, _ in trace]) if "simulated" in sources else np.zeros((0, s))
        pool_h = np.concatenate([th for _, th in trace]) if "simulated" in sources else np.zeros((0,) + h0.shape)
        base_h = np.broadcast_to(h0, (fixed_b.shape[0],) + h0.shape).copy()
        base_b = fixed_b
        if "expansion" in sources:
            # Pineau's expansion rounds: each point proposes its farthest successor.
            cur_b, cur_h = base_b, base_h
            target = base_b.shape[0] + max(0, points - base_b.shape[0]) // 2
            while cur_b.shape[0] < target:
                succ_b, succ_h = _successors(rng, transitions, observations, cur_b, cur_h)
                dist = min_l1_distances(succ_b.reshape(-1, s), cur_b).reshape(succ_b.shape[:2])
                best = dist.argmax(axis=1)
                keep = dist[np.arange(best.size), best] > 1e-9
                if not keep.any():
                    break
                add_b = succ_b[np.arange(best.size), best][keep]
                add_h = succ_h[np.arange(best.size), best][keep]
                order = farthest_point_order(add_b, cur_b, target - cur_b.shape[0])
                if order.size == 0:
                    break
                cur_b = np.vstack([cur_b, add_b[order]])
                cur_h = np.concatenate([cur_h, add_h[order]])
            base_b, base_h = cur_b, cur_h
        budget = max(0, points - base_b.shape[0])
        if pool_b.shape[0]:
            bset, hset = select(pool_b, pool_h, base_b, base_h, budget)
        else:
            bset, hset = base_b, base_h
        bset, hset = bset[:max(points, 1)], hset[:max(points, 1)]
        one = BeliefPoints(bset, hset)
        return [one] * horizon

    per_depth: list[BeliefPoints] = []
    prev = None
    for d in range(depths):
        tb, th = trace[d]
        if "simulated" in sources:
            pool_b, pool_h = tb, th
        else:  # the single simulated episode only lends histories to borrowed points
            pool_b, pool_h = np.zeros((0, s)), np.zeros((0,) + h0.shape)
        if "expansion" in sources and prev is not None:
            succ_b, succ_h = _successors(rng, transitions, observations, prev.beliefs, prev.histories)
            pool_b = np.vstack([pool_b, succ_b.reshape(-1, s)])
            pool_h = np.concatenate([pool_h, succ_h.reshape((succ_b.shape[0] * succ_b.shape[1],) + h0.shape)])
        if d == 0:
            base_b = fixed_b
            base_h = np.broadcast_to(h0, (fixed_b.shape[0],) + h0.shape).copy()
        else:
            extra = fixed[1:] if "initial" in sources else fixed  # b0 stays at depth 0
            base_b = np.vstack(extra) if extra else np.zeros((0, s))
            base_h = borrow(base_b.shape[0], pool_h if pool_h.shape[0] else th)
        budget = max(0, points - base_b.shape[0])
        bset, hset = select(pool_b, pool_h, base_b, base_h, budget)
        prev = BeliefPoints(bset[:max(points, 1)], hset[:max(points, 1)])
        per_depth.append(prev)
    # stage t (t steps to go) is depth horizon - t
    return [per_depth[horizon - t] for t in range(1, horizon + 1)]
