"""Point-based value iteration with exact backups (Pineau, Gordon & Thrun 2003), and the
matching sawtooth upper backups on the same points.

Stage ``t`` = steps to go.  Lower side: ``Gamma_t`` (m_t, S) alpha vectors with root actions;
every alpha is the exact value vector of a conditional plan, so ``max_alpha b . alpha`` over
the vectors whose action is available at ``b`` is the value of a real observation-based policy.
A backup at points ``B`` (n, S) costs one GEMM per action and observation,
``G[a, z] = T_a (O_z * Gamma^T)`` (S, m), then one GEMM ``B @ G`` for the scores.

Upper side: ``U_t(b) = min(FIB_t(b), sawtooth_t(b))`` with point values
``v_i = min(FIB_t(b_i), max_a sum_z P(z | b_i, a) U_{t-1}(b_i^{a,z}))`` (a backup of an upper
bound is an upper bound).  When the points are all reachable beliefs of every stage both sides
equal the exact value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pctl_varpomdp.checking.discrete.belief import Problem, available, successors
from pctl_varpomdp.checking.discrete.upper import corners, fib_value, sawtooth

SCORE_FLOATS = 4_000_000  # scores (points x A x Z x m) computed at once


@dataclass(frozen=True, eq=False)
class Plan:
    """Alpha vectors per stage: ``alphas[t]`` (m_t, S), ``actions[t]`` (m_t,) (-1 at t = 0)."""

    alphas: tuple[np.ndarray, ...]
    actions: tuple[np.ndarray, ...]

    @property
    def horizon(self) -> int:
        return len(self.alphas) - 1

    def choose(self, B: np.ndarray, t: int, enabled: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Greedy choice at stage ``t`` >= 1: (values (n,), actions (n,)) over available alphas."""
        scores = B @ self.alphas[t].T
        ok = available(B, enabled)[:, self.actions[t]]
        scores = np.where(ok, scores, -np.inf)
        k = scores.argmax(1)
        return scores[np.arange(B.shape[0]), k], self.actions[t][k]

    def value(self, B: np.ndarray, t: int, enabled: np.ndarray) -> np.ndarray:
        if t == 0:
            return B @ self.alphas[0][0]
        return self.choose(B, t, enabled)[0]


def backup(problem: Problem, alphas: np.ndarray, acts: np.ndarray, B: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact point-based backup of ``alphas`` (m, S) with root actions ``acts`` (m,) (-1: any)
    at beliefs ``B`` (n, S): returns new alphas (n, S), their actions (n,), values (n,)."""
    T, O = problem.T, problem.O
    A, S = T.shape[0], T.shape[1]
    Z, m = O.shape[1], alphas.shape[0]
    # G[a, z, s, k] = sum_s' T[a, s, s'] O[s', z] alphas[k, s']: one GEMM per (a, z)
    X = O.T[:, :, None] * alphas.T[None, :, :]                      # (Z, S', m)
    G = np.einsum("ast,ztk->azsk", T, X, optimize=True)             # (A, Z, S, m)
    usable = (acts[None, :] < 0) | problem.obs_actions[:, np.maximum(acts, 0)]   # (Z, m)
    avail = available(B, problem.enabled)                           # (n, A)
    n = B.shape[0]
    new = np.empty((n, S))
    act = np.empty(n, dtype=np.int64)
    val = np.empty(n)
    Gf = G.transpose(2, 0, 1, 3).reshape(S, A * Z * m)
    step = max(1, SCORE_FLOATS // max(1, A * Z * m))
    for lo in range(0, n, step):
        b = B[lo:lo + step]
        k = b.shape[0]
        sc = (b @ Gf).reshape(k, A, Z, m)
        sc = np.where(usable[None, None, :, :], sc, -np.inf)
        best = sc.argmax(-1)                                        # (k, A, Z)
        q = np.take_along_axis(sc, best[..., None], -1)[..., 0].sum(-1)   # (k, A)
        q = np.where(avail[lo:lo + step], q, -np.inf)
        a_star = q.argmax(1)
        kz = best[np.arange(k), a_star]                             # (k, Z)
        # alpha^{a*, b}(s) = sum_z G[a*, z, s, k*(z)]
        g = G[a_star[:, None], np.arange(Z)[None, :], :, kz]        # (k, Z, S)
        new[lo:lo + step] = g.sum(1)
        act[lo:lo + step] = a_star
        val[lo:lo + step] = q[np.arange(k), a_star]
    return new, act, val


def _dedupe(alphas: np.ndarray, acts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    key = np.concatenate([alphas, acts[:, None].astype(float)], axis=1)
    _, idx = np.unique(key, axis=0, return_index=True)
    idx.sort()
    return alphas[idx], acts[idx]


def default_actions(problem: Problem) -> np.ndarray:
    """(Z,) the first action available after each observation."""
    return problem.obs_actions.argmax(1)


def default_step(problem: Problem, prev: np.ndarray, horizon: bool) -> np.ndarray:
    """(Z, S) values of the default policy (play :func:`default_actions` of the current
    observation) with one more step to go, given ``prev`` (Z, S) (the terminal (1, S) when
    ``horizon``).

    Appended to every stage's alpha vectors so that each observation has at least one usable
    vector: points need not cover every successor belief (e.g. the goal's)."""
    T, O = problem.T, problem.O
    # value on entering s': the terminal value at the horizon, else that of the observation seen
    nxt = prev[0] if horizon else (O * prev.T).sum(1)
    return np.einsum("zst,t->zs", T[default_actions(problem)], nxt)


def extend(problem: Problem, alphas: list[np.ndarray], actions: list[np.ndarray], defaults: list[np.ndarray],
           B: np.ndarray) -> None:
    """One PBVI stage at points ``B``: back up ``alphas[-1]``, add the default vectors, dedupe."""
    g, a, _ = backup(problem, alphas[-1], actions[-1], B)
    d = default_step(problem, defaults[-1], len(defaults) == 1)
    defaults.append(d)
    g, a = _dedupe(np.concatenate([g, d]), np.concatenate([a, default_actions(problem)]))
    alphas.append(g)
    actions.append(a)


def plan(problem: Problem, stage_points: list[np.ndarray]) -> Plan:
    """PBVI over ``stage_points[t]`` (points where t steps remain, t = 1..H; index 0 unused)."""
    alphas = [problem.terminal[None, :].copy()]
    actions = [np.array([-1])]
    defaults = [problem.terminal[None, :].copy()]
    for t in range(1, len(stage_points)):
        extend(problem, alphas, actions, defaults, stage_points[t])
    return Plan(tuple(alphas), tuple(actions))


@dataclass(frozen=True, eq=False)
class UpperSet:
    """Sawtooth data per stage: ``corner[t]`` (S,), ``points[t]`` (m_t, S), ``values[t]`` (m_t,),
    and the FIB vectors ``fib[t]`` (A, S)."""

    fib: tuple[np.ndarray, ...]
    corner: tuple[np.ndarray, ...]
    points: tuple[np.ndarray, ...]
    values: tuple[np.ndarray, ...]

    def value(self, B: np.ndarray, t: int, enabled: np.ndarray) -> np.ndarray:
        """(n,) upper bound on V_t at beliefs ``B``."""
        if t == 0:
            return B @ self.fib[0][0]
        return np.minimum(fib_value(self.fib[t], B, enabled),
                          sawtooth(B, self.corner[t], self.points[t], self.values[t]))


def upper_plan(problem: Problem, fib: list[np.ndarray], stage_points: list[np.ndarray]) -> UpperSet:
    """Sawtooth upper backups over the same stage points, on top of the FIB vectors ``fib[t]``."""
    S = problem.num_states
    corner = [problem.terminal.copy()]
    points = [np.empty((0, S))]
    values = [np.empty(0)]
    ub = UpperSet(tuple(fib), tuple(corner), tuple(points), tuple(values))
    for t in range(1, len(stage_points)):
        B = stage_points[t]
        n, A, Z = B.shape[0], problem.num_actions, problem.num_observations
        prob, post = successors(B, problem.T, problem.O)
        live = prob > 0            # only successors that can occur (few per action when observations are sharp)
        nxt = np.zeros((n, A, Z))
        nxt[live] = ub.value(post[live], t - 1, problem.enabled)
        q = (prob * nxt).sum(-1)
        q = np.where(available(B, problem.enabled), q, -np.inf).max(1)
        v = np.minimum(q, fib_value(fib[t], B, problem.enabled))
        corner.append(corners(fib[t], problem.enabled))
        points.append(B)
        values.append(v)
        ub = UpperSet(tuple(fib[:t + 1]), tuple(corner), tuple(points), tuple(values))
    return UpperSet(tuple(fib), tuple(corner), tuple(points), tuple(values))
