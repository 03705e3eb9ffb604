"""Finite-horizon point-based value iteration for VAR-POMDPs (paper §IV; docs/semantics.md#planning-pbvi).

Values are reachability probabilities in [0, 1] on the absorbing model (S_yes and
S_no self-loops, terminal vector ``alpha0``).  One backup at stage t (t steps to go)
does, for every belief point b~ and action a (the standard per-point backup):

    pred_{b,a}(s')       = sum_s b~(s) T[a, s, s']
    k*(o)                = argmax_k sum_s' pred(s') N(o; mu_s', Sigma_s') alpha^{t-1,k}(s')
    Pr(z_k | s')         ≈ (1/L) #{l : k*(o_{s',l}) = k},   o_{s',l} ~ observation law of s'
    alpha^{a,b}(s)       = sum_s' T[a, s, s'] sum_k alpha^{t-1,k}(s') Pr(z_k | s')

and keeps the action maximising ``b~ · alpha^{a,b}`` (minimising for p_min).

Modes differ only in the samples ``o_{s',l}`` and the likelihoods that define z_k:

* ``paper`` — the paper's Algorithm 1: ``o_hat ~ N(0, Sigma_s')`` (the zero-mean
  residual) and likelihoods ``N(o_hat; 0, Sigma_s')``, the same for every point and
  history.  Exact only for models whose modes share their lag matrices (and offsets).
* ``history`` — points carry an observation history h; ``o ~ N(mu_s'(h), Sigma_s')``,
  the true predictive, and likelihoods at that history.

The dominant work is the classification contraction (points x samples x alpha
vectors x states), done as batched float32 matrix products in memory-bounded blocks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from pctl_varpomdp.model.varpomdp import ObservationModel

MODES = ("paper", "history")
DEFAULT_BLOCK_BYTES = 4 << 20    # score block: cache-sized, so the argmax reads it from cache
DEFAULT_LIK_BUDGET = 256 << 20   # likelihood matrices held at once (history mode)


@dataclass(frozen=True, eq=False)
class PbviPolicy:
    """Executable policy: one alpha set per stage, each vector with its action.

    ``alphas[t-1]`` (K_t, S) and ``actions[t-1]`` (K_t,) are the vectors for t steps
    to go (t = 1..horizon).  At step d of an episode (t = horizon - d) the policy
    picks the vector best at the current belief and plays its action.
    """

    alphas: tuple[np.ndarray, ...]
    actions: tuple[np.ndarray, ...]
    maximize: bool
    mode: str
    state_names: tuple[str, ...] = ()
    action_names: tuple[str, ...] = ()

    @property
    def horizon(self) -> int:
        return len(self.alphas)

    def best_vectors(self, beliefs: np.ndarray, steps_to_go: int) -> np.ndarray:
        """Index of the best alpha vector per belief row: (N, S) -> (N,)."""
        scores = beliefs @ self.alphas[steps_to_go - 1].T
        return scores.argmax(axis=1) if self.maximize else scores.argmin(axis=1)

    def act(self, beliefs: np.ndarray, steps_to_go: int) -> np.ndarray:
        """Actions (N,) for beliefs (N, S) with ``steps_to_go`` steps left."""
        return self.actions[steps_to_go - 1][self.best_vectors(beliefs, steps_to_go)]

    def value(self, belief: np.ndarray, steps_to_go: int | None = None) -> float:
        """The planner's own value ``max_k b · alpha`` (min for p_min) at one belief."""
        t = self.horizon if steps_to_go is None else steps_to_go
        if t == 0:
            raise ValueError("value at 0 steps to go is the terminal vector, not stored")
        scores = self.alphas[t - 1] @ np.asarray(belief, dtype=float)
        return float(scores.max() if self.maximize else scores.min())

    def to_json(self) -> dict:
        """JSON-ready description (the ``--policy`` output)."""
        names = self.action_names or tuple(str(a) for a in range(1 + max(int(a.max()) for a in self.actions)))
        return {
            "format": "pbvi-policy/1",
            "mode": self.mode,
            "objective": "max" if self.maximize else "min",
            "horizon": self.horizon,
            "states": list(self.state_names),
            "actions": list(names),
            "rule": "at step d (0-based) use stage steps_to_go = horizon - d; play the action of the "
                    "alpha vector with the largest (smallest for min) dot product with the belief",
            "stages": [
                {"steps_to_go": t + 1,
                 "alpha": [[float(x) for x in row] for row in self.alphas[t]],
                 "actions": [names[int(a)] for a in self.actions[t]]}
                for t in range(self.horizon)
            ],
        }


@dataclass(frozen=True)
class BeliefPoints:
    """Belief points of one stage: beliefs (M, S) and their histories (M, r, n)."""

    beliefs: np.ndarray
    histories: np.ndarray


@dataclass(frozen=True, eq=False)
class PlanResult:
    policy: PbviPolicy
    values: tuple[np.ndarray, ...]  # planner values at the stage's points, per stage
    max_regions: int                # largest alpha set used to define regions (K of eps_obs)
    flops: float                    # multiply-adds x 2 of the classification products
    backups: int                    # point backups done


# --------------------------------------------------------------------------- likelihoods

class SampleLikelihoods:
    """Log-likelihoods of one stage's per-state samples under every state.

    Sample ``(s'', l)`` of point p is ``o = mu_{s''}(h_p) + C_{s''} e_{s'',l}`` with the
    stage's common noise ``noise`` (S, L, n); in ``paper`` mode every mean is 0 (the
    zero-mean residual of the paper).  With ``W = C^{-1}``,
    ``W_s (o - mu_s) = F + D``, ``F = (W_s C_s'') e`` (point independent, computed
    once per stage) and ``D = W_s (mu_s'' - mu_s)`` (per point, no sample axis), so
    ``log N = base - F.D - |D|^2 / 2`` with ``base = -(|F|^2 + log det Sigma_s) / 2``
    (the constant ``-n/2 log 2 pi`` is dropped: it cancels in the row scaling).
    """

    def __init__(self, observations: ObservationModel, noise: np.ndarray):
        self.observations = observations
        w, c = observations.chol_inv, observations.chol
        mix = np.einsum("sij,tjk->tsik", w, c)                        # (S'', S, n, n): W_s C_s''
        self.f = np.matmul(noise[:, None], mix.transpose(0, 1, 3, 2))  # (S'', S, L, n)
        self.base = -0.5 * (np.einsum("tsln,tsln->tsl", self.f, self.f)
                            + observations.log_det[None, :, None])     # (S'', S, L)

    def shared(self) -> np.ndarray:
        """Zero means (paper mode): scaled float32 likelihoods (1, S'', L, S)."""
        return _scaled(self.base[..., None]).transpose(3, 0, 2, 1)

    def at_means(self, means: np.ndarray) -> np.ndarray:
        """Per point, for the predictive means (P, S, n): scaled float32 likelihoods (P, S'', L, S).

        The result is a transposed view; the backup's row gather makes the contiguous
        blocks its products need, so no separate transposition pass is spent.
        """
        t, s, _ = self.base.shape
        p = means.shape[0]
        w = self.observations.chol_inv
        # wm[s, p, s''] = W_s mu_s''(h_p)
        wm = np.matmul(means.reshape(1, p * t, -1), w.transpose(0, 2, 1)).reshape(s, p, t, -1)
        own = wm[np.arange(s), :, np.arange(s)]                     # (S, P, n): W_s mu_s
        d = (wm - own[:, :, None, :]).transpose(2, 0, 3, 1)         # (S'', S, n, P)
        out = np.matmul(self.f, d)                                  # (S'', S, L, P): F.D
        d_sq = np.einsum("tsnp,tsnp->tsp", d, d)
        np.subtract(self.base[..., None], out, out=out)
        out -= 0.5 * d_sq[:, :, None, :]
        return _scaled(out).transpose(3, 0, 2, 1)


def _scaled(log_lik: np.ndarray) -> np.ndarray:
    """exp(log_lik - max over axis 1 (the mode)) in float32, for (S'', S, L, P) log-likelihoods.

    The argmax over alpha vectors is invariant to scaling a sample's likelihood row.
    """
    shifted = np.empty(log_lik.shape, dtype=np.float32)
    np.subtract(log_lik, log_lik.max(axis=1, keepdims=True), out=shifted, casting="same_kind")
    return np.exp(shifted, out=shifted)


# --------------------------------------------------------------------------- backup

@dataclass
class _Counter:
    flops: float = 0.0
    backups: int = 0


def backup(alphas: np.ndarray, beliefs: np.ndarray, transitions: np.ndarray,
           likelihoods: Callable[[int, int], np.ndarray], samples: int, *, maximize: bool,
           block_bytes: int = DEFAULT_BLOCK_BYTES, counter: _Counter | None = None,
           lik_bytes_per_point: int = 0, lik_budget: int = DEFAULT_LIK_BUDGET,
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One point-based backup of ``alphas`` (K, S) at ``beliefs`` (M, S).

    ``likelihoods(p0, p1)`` returns the row-scaled float32 likelihoods of points
    p0..p1-1, shape (p1-p0 or 1, S'', L, S) (1 = shared by all points), entry
    [p, s'', l, s] for sample l of state s'' under state s;
    ``lik_bytes_per_point`` is the memory one point's likelihoods need (0 when
    shared), so that a chunk of points stays within ``lik_budget``.  Scores are
    produced in blocks of about ``block_bytes`` (cache-sized: the argmax then reads
    them from cache).  Returns ``(new_alphas (M, S), actions (M,), values (M,))``.
    """
    k_count, s_count = alphas.shape
    a_count = transitions.shape[0]
    m_count = beliefs.shape[0]
    l_count = samples
    ak = a_count * k_count
    pred = np.einsum("ms,ast->mat", beliefs, transitions)  # (M, A, S')
    # States whose value is the same in every vector (S_yes, S_no, ...) need no
    # classification: their region average is that value.
    const = np.all(alphas == alphas[:1], axis=0)
    g = np.broadcast_to(alphas[0], (m_count, a_count, s_count)).copy()  # (M, A, S'')
    rows_states = np.flatnonzero(~const)
    if k_count > 1 and rows_states.size:
        alphas_t = alphas.T.astype(np.float32)  # (S, K)
        row_state = np.repeat(rows_states, l_count)  # rows: (state, sample), state-major
        row_l = np.tile(np.arange(l_count), rows_states.size)
        q = row_state.size
        rows_per_block = int(max(1, min(q, block_bytes // (4 * ak))))
        points_per_gemm = int(max(1, block_bytes // (4 * ak * q))) if rows_per_block == q else 1
        chunk = m_count if lik_bytes_per_point == 0 else int(max(1, lik_budget // lik_bytes_per_point))
        opt = np.argmax if maximize else np.argmin
        gsum = np.zeros((m_count, s_count, a_count))
        for c0 in range(0, m_count, chunk):
            c1 = min(m_count, c0 + chunk)
            lik = likelihoods(c0, c1)  # (P or 1, S'', L, S) float32
            shared = lik.shape[0] == 1
            for p0 in range(c0, c1, points_per_gemm):
                p1 = min(c1, p0 + points_per_gemm)
                n_p = p1 - p0
                # y[s, (p, a, k)] = pred[p, a, s] * alpha_k(s)
                y = (pred[p0:p1].astype(np.float32).transpose(2, 0, 1)[:, :, :, None]
                     * alphas_t[:, None, None, :]).reshape(s_count, n_p * ak)
                for r0 in range(0, q, rows_per_block):
                    r1 = min(q, r0 + rows_per_block)
                    if shared:
                        lk = lik[0, row_state[r0:r1], row_l[r0:r1]]  # (R, S)
                        scores = lk @ y  # (R, P*A*K): one GEMM for all points of the batch
                        kstar = opt(scores.reshape(r1 - r0, n_p, a_count, k_count), axis=3)
                    else:
                        lk = lik[p0 - c0:p1 - c0][:, row_state[r0:r1], row_l[r0:r1]]  # (P, R, S)
                        scores = np.matmul(lk, y.reshape(s_count, n_p, ak).transpose(1, 0, 2))
                        kstar = opt(scores.reshape(n_p, r1 - r0, a_count, k_count), axis=3)
                        kstar = kstar.transpose(1, 0, 2)  # (R, P, A)
                    st = row_state[r0:r1]
                    vals = alphas[kstar, st[:, None, None]]  # (R, P, A): value of the chosen vector
                    cut = np.flatnonzero(np.diff(st)) + 1
                    starts = np.concatenate(([0], cut))
                    gsum[p0:p1, st[starts], :] += np.add.reduceat(vals, starts, axis=0).transpose(1, 0, 2)
                    if counter is not None:
                        counter.flops += 2.0 * (r1 - r0) * s_count * n_p * ak
        g[:, :, rows_states] = (gsum[:, rows_states, :] / l_count).transpose(0, 2, 1)
    new = np.einsum("ast,mat->mas", transitions, g)            # (M, A, S)
    vals = np.einsum("ms,mas->ma", beliefs, new)
    best = vals.argmax(axis=1) if maximize else vals.argmin(axis=1)
    if counter is not None:
        counter.backups += m_count
    idx = np.arange(m_count)
    return new[idx, best], best, vals[idx, best]


def likelihood_source(observations: ObservationModel, mode: str, histories: np.ndarray,
                      noise: np.ndarray) -> Callable[[int, int], np.ndarray]:
    """The ``likelihoods(p0, p1)`` callback of :func:`backup` for one stage.

    ``paper``: one shared matrix from the zero-mean residual samples; ``history``:
    per point, samples of the true predictive at the point's history ``histories`` (M, r, n).
    """
    samples = SampleLikelihoods(observations, noise)
    if mode == "paper":
        shared = samples.shared()
        return lambda p0, p1: shared

    def per_point(p0: int, p1: int) -> np.ndarray:
        return samples.at_means(observations.predictive_means(histories[p0:p1]))
    return per_point


def _dedupe(alphas: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop repeated (alpha, action) pairs, keeping first occurrences in order."""
    key = np.column_stack([np.round(alphas, 12), actions])
    _, first = np.unique(key, axis=0, return_index=True)
    first.sort()
    return alphas[first], actions[first]


def plan(transitions: np.ndarray, observations: ObservationModel, alpha0: np.ndarray,
         stage_points: Sequence[BeliefPoints], samples: int, *, mode: str, maximize: bool,
         rng: np.random.Generator, progress: Callable[[str], None] | None = None,
         block_bytes: int = DEFAULT_BLOCK_BYTES, state_names: tuple[str, ...] = (),
         action_names: tuple[str, ...] = ()) -> PlanResult:
    """Run PBVI for ``len(stage_points)`` stages.

    ``stage_points[t-1]`` are the points backed up at t steps to go (t = 1..k);
    ``transitions`` (A, S, S) is the absorbing model, ``alpha0`` (S,) the terminal
    values.  Fresh noise is drawn per stage, so each stage's regions (fixed by the
    previous stage) are independent of the samples that estimate their probabilities.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    horizon = len(stage_points)
    s_count = transitions.shape[1]
    n = observations.dim
    counter = _Counter()
    alphas = np.asarray(alpha0, dtype=float)[None, :]
    stage_alphas, stage_actions, stage_values = [], [], []
    max_regions = 1
    # history mode: float64 temporaries of SampleLikelihoods.at_means, ~4 arrays of S*S*L per point
    lik_bytes = 0 if mode == "paper" else 8 * 4 * s_count * s_count * samples
    for t in range(1, horizon + 1):
        pts = stage_points[t - 1]
        noise = rng.standard_normal((s_count, samples, n))
        max_regions = max(max_regions, alphas.shape[0])
        lik = likelihood_source(observations, mode, pts.histories, noise)
        new, acts, vals = backup(alphas, pts.beliefs, transitions, lik, samples, maximize=maximize,
                                 block_bytes=block_bytes, counter=counter, lik_bytes_per_point=lik_bytes)
        alphas, acts_kept = _dedupe(new, acts)
        stage_alphas.append(alphas)
        stage_actions.append(acts_kept)
        stage_values.append(vals)
        if progress is not None:
            progress(f"PBVI ({mode} mode): stage {t} of {horizon}")
    policy = PbviPolicy(tuple(stage_alphas), tuple(stage_actions), maximize, mode,
                        tuple(state_names), tuple(action_names))
    return PlanResult(policy, tuple(stage_values), max_regions, counter.flops, counter.backups)
