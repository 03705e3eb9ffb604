"""Upper bound on the unbounded ``Pmax`` from a finite grid of beliefs (Freudenthal triangulation).

Lovejoy's grid of resolution ``M`` holds the beliefs whose probabilities are multiples of 1/M.
Every belief ``b`` is a convex combination ``sum_j lambda_j g_j`` of the ``d = |supp b|``
vertices of the Freudenthal sub-simplex around it (:func:`freudenthal`), all supported inside
``supp b``.  The value is convex, so ``V(b) <= sum_j lambda_j V(g_j)``; the grid MDP -- nodes
the grid beliefs reachable from the initial observation, each successor belief replaced by its
vertices with weights ``p_z lambda_j`` -- therefore has a least fixpoint above the value at every
grid belief (the n-step values satisfy the same inequality, take the limit).  This is the
"discretisation" half of Storm's belief exploration (Bork, Junges, Katoen, Quatmann, ATVA 2020).

Floating point: the vertices rebuild ``b`` only up to rounding, ``b~``; the weights are scaled
by ``phi = min_s b(s) / b~(s) <= 1`` and the remainder ``c . b - phi c . b~`` (corner values
``c``) goes to the goal, as in :mod:`.search`, so no rounding of the triangulation enters the
bound.  The grid MDP is solved by interval iteration with end-component deflation
(:func:`.search.solve_graph`); grid beliefs left unexpanded when the budget runs out end in
the goal with their corner value ``c . g``.
"""

from __future__ import annotations

import time

import numpy as np

from pctl_varpomdp.checking.discrete import search


def freudenthal(p: np.ndarray, M: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and weights of the Freudenthal sub-simplex of resolution ``M`` containing ``p``.

    ``p`` (d,) a probability vector; returns ``counts`` (n, d) non-negative integers summing to
    ``M`` per row (vertex ``counts / M``) and ``weights`` (n,) > 0 summing to 1 with
    ``weights @ counts / M == p`` up to rounding (n <= d vertices of positive weight)."""
    d = p.size
    x = M * np.cumsum(p[::-1])[::-1]          # suffix sums: x[0] = M, non-increasing
    x[0] = M
    v = np.floor(x)
    frac = x - v
    frac[0] = 0.0
    if d == 1:
        return np.array([[M]], np.int64), np.ones(1)
    order = 1 + np.argsort(-frac[1:], kind="stable")
    df = frac[order]
    weights = np.concatenate(([1.0 - df[0]], df[:-1] - df[1:], [df[-1]]))
    steps = np.zeros((d, d))
    steps[:, order] = np.arange(d)[:, None] > np.arange(d - 1)[None, :]
    U = v[None, :] + steps                               # (d, d) vertices in suffix-sum coordinates
    counts = (U - np.concatenate([U[:, 1:], np.zeros((d, 1))], axis=1)).round().astype(np.int64)
    keep = weights > 0
    return counts[keep], weights[keep]


class GridUpper:
    """The grid MDP of resolution ``M`` explored from the initial belief within a deadline."""

    def __init__(self, m, corner: np.ndarray, M: int):
        self.m, self.corner, self.M = m, corner, M
        self.key: dict = {}
        self.idx: list[np.ndarray] = []
        self.p: list[np.ndarray] = []
        self.value = np.zeros(0)
        self.complete = False
        self.nodes = 0

    def _node(self, idx: np.ndarray, counts: np.ndarray) -> int:
        nz = counts > 0
        sidx, cnt = idx[nz], counts[nz]
        key = sidx.tobytes() + cnt.tobytes()
        n = self.key.get(key)
        if n is None:
            n = self.key[key] = len(self.idx)
            self.idx.append(sidx)
            self.p.append(cnt / self.M)
        return n

    def vertices(self, idx: np.ndarray, p: np.ndarray, create: bool):
        """(nodes, weights, kappa): the belief (idx, p) as ``phi``-scaled grid vertices plus the
        remainder for the goal (see the module doc); nodes -1 are vertices not in the grid."""
        counts, lam = freudenthal(p, self.M)
        rebuilt = lam @ counts / self.M
        pos = rebuilt > 0
        phi, kappa = search.identify(p[pos], rebuilt[pos], self.corner[idx[pos]])
        if create:
            nodes = np.array([self._node(idx, row) for row in counts], np.int64)
        else:
            nodes = np.array([self.key.get(idx[row > 0].tobytes() + row[row > 0].tobytes(), -1)
                              for row in counts], np.int64)
        return nodes, lam * phi, kappa, counts

    def build(self, deadline: float, max_nodes: int) -> None:
        """Explore and solve the grid MDP; node 0 is the initial belief before its observation."""
        m = self.m
        idx0 = np.flatnonzero(m.b0 > 0)
        self.idx.append(idx0)
        self.p.append(m.b0[idx0])
        src, act, gain, lost, e_pair, e_dst, e_w = [], [], [], [], [], [], []
        n = 0
        complete = True
        while n < len(self.idx):
            if n and (time.monotonic() > deadline or len(self.idx) > max_nodes):
                complete = False
                break
            if n == 0:
                acts = np.array([0])
                r, miss = np.array([float(m.b0[m.yes].sum())]), np.array([float(m.b0[m.no].sum())])
                groups = m.split(np.zeros(idx0.size, np.int64), idx0, m.b0[idx0], 1)
            else:
                acts, r, miss, groups = m.successors(self.idx[n], self.p[n])
            base = len(src)
            for i, g in enumerate(groups):
                extra = 0.0
                for _, zidx, pz, b in g:
                    nodes, w, kappa, _ = self.vertices(zidx, b, create=True)
                    e_pair.append(np.full(nodes.size, base + i))
                    e_dst.append(nodes)
                    e_w.append(pz * w)
                    extra += pz * kappa
                src.append(n)
                act.append(int(acts[i]) if n else 0)
                gain.append(float(r[i]) + extra)
                lost.append(float(miss[i]))
            n += 1
        N = len(self.idx)
        front = np.arange(n, N)
        front_value = np.zeros(N)
        front_value[front] = [float(self.corner[self.idx[j]] @ self.p[j]) for j in front]
        cat = lambda parts, dt: np.concatenate(parts).astype(dt) if parts else np.empty(0, dt)  # noqa: E731
        ep, ed, ew = cat(e_pair, np.int64), cat(e_dst, np.int64), cat(e_w, np.float64)
        sweeps = search.sweeps_for(max(0.5, deadline - time.monotonic()), ew.size + 4 * len(src) + 2 * N)
        res = search.solve_graph(N, m.A, np.array(src, np.int64), np.array(act, np.int64), ep, ed, ew, front,
                                 sweeps, gain=np.array(gain), lost=np.array(lost), front_value=front_value)
        self.value = np.minimum(res.upper[:N], 1.0)
        self.complete = complete
        self.nodes = N
        self.iterations = res.iterations

    @property
    def root(self) -> float:
        return float(self.value[0])

    def bound(self, idx: np.ndarray, p: np.ndarray) -> float:
        """Upper bound at belief (idx, p) from the solved grid (corner values for missing vertices)."""
        nodes, w, kappa, counts = self.vertices(idx, p, create=False)
        vals = np.where(nodes >= 0, self.value[np.maximum(nodes, 0)],
                        (counts / self.M) @ self.corner[idx])
        return float(w @ vals + kappa)
