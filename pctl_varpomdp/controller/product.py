"""Runtime episodes drawn from sparse rows (docs/controllers.md#the-certificate), for controllers whose
exact value cannot be computed (an FSC's exact product is :mod:`pctl_varpomdp.checking.discrete.product`).
The episode code draws successors and observations from the model's CSR rows (no dense (A, S, S) array).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.checking import structure
from pctl_varpomdp.checking.evaluation import DEFAULT_CHUNK
from pctl_varpomdp.checking.partition import Partition
from pctl_varpomdp.controller.format import ControllerSpec
from pctl_varpomdp.controller.runtime import FscPolicy


def absorbing_stacked(model, absorbing: np.ndarray) -> sp.csr_array:
    """The stacked (A*S, S) transitions with the rows of ``absorbing`` (S,) states made self-loops."""
    S, A = model.num_states, model.num_actions
    P = structure.stacked(model, "point").tocoo()
    keep = ~absorbing[P.row % S]
    loops = np.flatnonzero(np.tile(absorbing, A))
    return sp.csr_array((np.concatenate([P.data[keep], np.ones(loops.size)]),
                         (np.concatenate([P.row[keep], loops]), np.concatenate([P.col[keep], loops % S]))),
                        shape=(A * S, S))


class RowSampler:
    """Draws a column of given rows of a CSR matrix with its row's entries as weights (no dense copy)."""

    def __init__(self, M):
        self.M = sp.csr_array(M)
        self.cum = np.cumsum(self.M.data)

    def __call__(self, rng: np.random.Generator, rows: np.ndarray) -> np.ndarray:
        M, cum = self.M, self.cum
        starts, ends = M.indptr[rows], M.indptr[rows + 1]
        base = np.where(starts > 0, cum[np.maximum(starts - 1, 0)], 0.0)
        u = base + rng.random(rows.size) * (cum[np.maximum(ends - 1, 0)] - base)
        pos = np.clip(np.searchsorted(cum, u, side="right"), starts, np.maximum(ends - 1, starts))
        return M.indices[pos].astype(np.int64)


def simulate_fsc(rng: np.random.Generator, spec: ControllerSpec, model, part: Partition, steps: int,
                  episodes: int) -> tuple[int, int, int]:
    """Episodes of a finite-state controller on the model (sparse draws): counts of (ending in yes, ending
    undecided, stopped while undecided by an action the world does not enable)."""
    fsc = FscPolicy(spec)
    S = model.num_states
    move, see = RowSampler(structure.stacked(model, "point")), RowSampler(model.observations.probs)
    enabled = np.asarray(model.enabled, bool)
    cum0 = np.cumsum(np.asarray(model.initial_belief, float))
    yes = maybe = lost = 0
    for lo in range(0, episodes, DEFAULT_CHUNK):
        n = min(DEFAULT_CHUNK, episodes - lo)
        s = np.minimum(np.searchsorted(cum0, rng.random(n) * cum0[-1], side="right"), S - 1)
        q = fsc.initial[see(rng, s)]
        alive, stopped = part.maybe[s].copy(), np.zeros(n, bool)
        for _ in range(steps):
            if not alive.any():
                break
            a = fsc.actions[q].copy()
            mixed = np.flatnonzero(fsc.uniform[q])
            if mixed.size:      # a uniform draw among the actions enabled in the state
                cum = np.cumsum(enabled[s[mixed]], axis=1)
                a[mixed] = (cum <= (rng.random(mixed.size) * cum[:, -1])[:, None]).sum(axis=1)
            ok = enabled[s, a]
            stopped |= alive & ~ok
            alive &= ok
            idx = np.flatnonzero(alive)
            s[idx] = move(rng, a[idx] * S + s[idx])
            q[idx] = fsc.move(q[idx], see(rng, s[idx]))
            alive[idx] = part.maybe[s[idx]]
        yes += int(np.count_nonzero(part.yes[s] & ~stopped))
        maybe += int(np.count_nonzero(part.maybe[s] & ~stopped))
        lost += int(np.count_nonzero(stopped))
    return yes, maybe, lost


__all__ = ["simulate_fsc", "absorbing_stacked", "RowSampler"]
