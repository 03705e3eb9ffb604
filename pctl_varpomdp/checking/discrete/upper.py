"""Upper bounds on the maximal value: the fast informed bound and the sawtooth point-set bound.

Both bound ``V_t(b) = max_{a available at b} sum_z P(z | b, a) V_{t-1}(b^{a,z})``, ``V_0(b) = b . g``.

* Fast informed bound (Hauskrecht 2000): one vector per action,
  ``alpha_t[a](s) = sum_z max_{a' in obs_actions[z]} sum_s' T[a,s,s'] O[s',z] alpha_{t-1}[a'](s')``,
  ``FIB_t(b) = max_{a available at b} b . alpha_t[a]``.  It knows the next observation but not
  the state, so it lies between the belief value and QMDP.  Moving the max over ``a'`` inside the
  sum over states is the only relaxation: an upper bound by induction.
* Sawtooth (as in HSVI, Smith & Simmons): with corner values ``c(s) >= V(e_s)`` and points
  ``(b_i, v_i)`` with ``v_i >= V(b_i)``, convexity of ``V`` gives
  ``V(b) <= c . b + min_i phi_i(b) (v_i - c . b_i)``, ``phi_i(b) = min_{s: b_i(s) > 0} b(s) / b_i(s)``
  (write ``b = phi b_i + (1 - phi) r`` with ``r`` a belief).  ``V_t`` stays convex under
  action restrictions: a mixture's support is the union, so fewer plans are available there.
"""

from __future__ import annotations

import numpy as np

from pctl_varpomdp.checking.discrete.belief import Problem, available

CHUNK_FLOATS = 2_000_000  # ratio tensor entries evaluated at once by :func:`sawtooth`


def fib_step(problem: Problem, alpha: np.ndarray) -> np.ndarray:
    """One fast-informed backup: ``alpha`` (A, S) -> (A, S); one GEMM over all (a, s, z, a')."""
    T, O = problem.T, problem.O
    A, S = T.shape[0], T.shape[1]
    Z = O.shape[1]
    X = O.T[:, :, None] * alpha.T[None, :, :]                       # (Z, S', A')
    C = (T.reshape(A * S, S) @ X.transpose(1, 0, 2).reshape(S, Z * A)).reshape(A, S, Z, A)
    C = np.where(problem.obs_actions[None, None, :, :], C, -np.inf)
    return C.max(-1).sum(-1)


def fib_bounded(problem: Problem, horizon: int) -> list[np.ndarray]:
    """[alpha_0, ..., alpha_H], each (A, S), alpha_0 = terminal for every action."""
    alphas = [np.broadcast_to(problem.terminal, (problem.num_actions, problem.num_states)).copy()]
    for _ in range(horizon):
        alphas.append(fib_step(problem, alphas[-1]))
    return alphas


def fib_value(alpha: np.ndarray, B: np.ndarray, enabled: np.ndarray) -> np.ndarray:
    """(n,) ``max_{a available at b} b . alpha[a]`` for beliefs ``B`` (n, S)."""
    vals = B @ alpha.T
    return np.where(available(B, enabled), vals, -np.inf).max(1)


def corners(alpha: np.ndarray, enabled: np.ndarray) -> np.ndarray:
    """(S,) FIB at the point masses: ``max_{a enabled at s} alpha[a](s)``."""
    return np.where(enabled.T, alpha, -np.inf).max(0)


def sawtooth(Q: np.ndarray, corner: np.ndarray, P: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N,) sawtooth upper bound at beliefs ``Q`` (N, S) from corners (S,) and points ``P`` (m, S)
    with upper values ``v`` (m,).  Only points below the corner plane (``v_i < c . b_i``) help."""
    base = Q @ corner
    gap = v - P @ corner
    keep = gap < 0
    if not keep.any():
        return base
    P, gap = P[keep], gap[keep]
    # phi_i(b) > 0 only when supp(b_i) is inside supp(b): find those pairs with one GEMM of 0/1 matrices
    outside = (P > 0).astype(np.float32) @ (Q == 0).astype(np.float32).T      # (m, N), exact counts
    i, j = np.nonzero(outside == 0)
    out = np.zeros(Q.shape[0])
    if i.size == 0:
        return base
    inv = np.where(P > 0, 1.0 / np.where(P > 0, P, 1.0), np.inf)         # (m, S)
    step = max(1, CHUNK_FLOATS // P.shape[1])
    for lo in range(0, i.size, step):
        ii, jj = i[lo:lo + step], j[lo:lo + step]
        with np.errstate(invalid="ignore"):
            ratio = Q[jj] * inv[ii]                     # 0 * inf where b(s) = 0 = b_i(s): not a constraint
        phi = np.where(np.isnan(ratio), np.inf, ratio).min(1)
        np.minimum.at(out, jj, phi * gap[ii])
    return base + out


def fib_iterate(problem: Problem, start: np.ndarray, root_value, tol: float = 1e-10,
                max_iter: int = 5000) -> tuple[np.ndarray, float, int]:
    """Fast informed backups from ``start`` (S,) -- an upper bound on the unbounded value at every
    point mass, so ``b . start`` bounds it by convexity -- until the vectors move by <= ``tol``.

    Every iterate bounds the unbounded value (a backup of an upper bound is one), so the best
    root value seen is returned with the last vectors and the iteration count.  ``root_value``
    maps (A, S) vectors to the root value."""
    alpha = np.broadcast_to(start, (problem.num_actions, problem.num_states)).copy()
    best = root_value(alpha)
    for it in range(1, max_iter + 1):
        new = fib_step(problem, alpha)
        best = min(best, root_value(new))
        if np.max(np.abs(new - alpha)) <= tol:
            return new, best, it
        alpha = new
    return alpha, best, max_iter
