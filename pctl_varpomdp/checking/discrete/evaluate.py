"""Value of the executed policy: greedy on the PBVI alpha vectors with the exact belief filter.

Greedy execution is at least as good as the plan's own alpha value (every stage's vectors are
backups of the next stage's, so the value function is improvable), and its exact value is a
certified bound.  :func:`tree_value` computes it exactly over the reachable belief tree, merging
equal beliefs of a stage (bit-for-bit equal: the policy depends only on belief and stage, so they
have the same future); it gives up beyond ``max_nodes`` beliefs in one stage.  :func:`monte_carlo` runs it in
N episodes on the model (a seeded generator, independent of planning) and returns the success
count for Clopper–Pearson limits.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from pctl_varpomdp.checking.discrete.belief import Problem, roots, step, unique_beliefs
from pctl_varpomdp.checking.discrete.pbvi import Plan

DEFAULT_MAX_NODES = 20_000


def tree_value(problem: Problem, policy: Plan, max_nodes: int = DEFAULT_MAX_NODES,
               leaf: Callable[[np.ndarray], np.ndarray] | None = None) -> float | None:
    """Exact value of greedy execution of ``policy`` from the initial observation, or None when a
    stage has more than ``max_nodes`` distinct beliefs.  ``leaf(B)`` (n,) in {0, 1}: a certified
    continuation value beyond ``B @ terminal`` (a support known to win); a belief where it is 1
    is not expanded further (from there the executed policy switches to the winning strategy)."""
    w, B = roots(problem)
    won = 0.0
    for t in range(policy.horizon, -1, -1):
        if leaf is not None:
            hit = leaf(B) > 0
            won += float(w[hit].sum())
            B, w = B[~hit], w[~hit]
        if t == 0 or B.shape[0] == 0:
            break
        _, acts = policy.choose(B, t, problem.enabled)
        prob, post = step(B, acts, problem.T, problem.O)
        keep = prob > 0
        B, w = unique_beliefs(post[keep], (w[:, None] * prob)[keep])
        if B.shape[0] > max_nodes:
            return None
    return won + float(w @ (B @ problem.terminal))


def _draw(rng: np.random.Generator, P: np.ndarray) -> np.ndarray:
    """One categorical draw per row of ``P`` (n, K) by inverse CDF."""
    c = np.cumsum(P, axis=1)
    u = rng.random(P.shape[0]) * c[:, -1]
    return np.minimum((c < u[:, None]).sum(1), P.shape[1] - 1)


def monte_carlo(problem: Problem, policy: Plan, episodes: int, rng: np.random.Generator,
                chunk: int = 8192, leaf: Callable[[np.ndarray], np.ndarray] | None = None) -> int:
    """Episodes (of ``episodes``) that succeed under greedy execution: the final state has
    terminal value 1 (``terminal`` must be 0/1) or ``leaf`` of the final belief is 1;
    vectorised over episodes, the loop runs over steps only."""
    T, O, g = problem.T, problem.O, problem.terminal
    if not np.all((g == 0) | (g == 1)):
        raise ValueError("monte_carlo needs a 0/1 terminal vector")
    hits = 0
    for lo in range(0, episodes, chunk):
        n = min(chunk, episodes - lo)
        s = _draw(rng, np.broadcast_to(problem.b0, (n, problem.num_states)))
        z = _draw(rng, O[s])
        B = problem.b0[None, :] * O[:, z].T
        B /= B.sum(1, keepdims=True)
        for t in range(policy.horizon, 0, -1):
            _, a = policy.choose(B, t, problem.enabled)
            s = _draw(rng, T[a, s])
            z = _draw(rng, O[s])
            pred = np.einsum("ns,nst->nt", B, T[a])
            B = pred * O[:, z].T
            B /= B.sum(1, keepdims=True)
        ok = g[s] > 0
        if leaf is not None:
            ok |= leaf(B) > 0
        hits += int(ok.sum())
    return hits
