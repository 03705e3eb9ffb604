"""Upper bound on the unbounded ``Pmax`` from a finite grid of beliefs (Freudenthal triangulation).

Lovejoy's grid of resolution ``M`` holds the beliefs whose probabilities are multiples of 1/M.
Every belief ``b`` is a convex combination ``sum_j lambda_j g_j`` of the ``d = |supp b|``
vertices of the Freudenthal sub-simplex around it (:func:`freudenthal`), all supported inside
``supp b``.  The value is convex, so ``V(b) <= sum_j lambda_j V(g_j)``; the grid MDP -- nodes
the grid beliefs reachable from the initial observation, each successor belief replaced by its
vertices with weights ``p_z lambda_j`` -- therefore has a least fixpoint above the value at every
grid belief (the n-step values satisfy the same inequality, take the limit).  This is the
"discretisation" half of Storm's belief exploration (Bork, Junges, Katoen, Quatmann, ATVA 2020).

Floating point: the triangulation of a successor belief is computed in exact integer
arithmetic on the binary values of its floats (:func:`freudenthal_exact`), so the float belief
``b`` is exactly ``sum_j w_j g_j`` with the exact weights ``w_j`` (which also carry ``sum b``,
1 only up to rounding; ``V`` is homogeneous of degree one in the unnormalised belief); the float
weights are their correctly rounded values, positive exactly where the exact ones are.  The grid
MDP therefore has the end components of the exact one, and the rounding of its weights is the
rounding of any model row (the outward rounding of the bracket covers it).  An earlier version
scaled the float rebuild by ``phi = min b / b~`` and sent the remainder to the goal: sound, but
those leaks of 1e-16 broke every end component, and the grid bound stayed at 1 on refuel's
belief loops.  The grid MDP is solved by interval iteration with end-component deflation
(:func:`.search.solve_graph`); grid beliefs left unexpanded when the budget runs out end in
the goal with their corner value ``c . g``.
"""

from __future__ import annotations

import time
from itertools import accumulate

import numpy as np

from pctl_varpomdp.checking.bracket import rounding_error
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


def freudenthal_exact(p: np.ndarray, M: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`freudenthal` of the float vector ``p`` (d,) > 0 in exact arithmetic: ``counts``
    (n, d) as there and ``weights`` (n,) > 0, the correctly rounded values of exact weights ``w``
    with ``sum_j w_j counts_j / M == p`` exactly (``sum w == sum p``, which is 1 only up to
    rounding).  Each float is an integer times a power of two, so the suffix sums, their
    fractional parts at resolution ``M`` and the weights (differences of sorted fractional parts)
    are integers over one common denominator."""
    d = p.size
    # plain Python integers: the object-array version cost 28 us of a grid node's 40 (refuel10)
    ratios = [x.as_integer_ratio() for x in p.tolist()]
    den = max(q for _, q in ratios)      # powers of two: the largest is a common denominator
    n = [a * (den // q) for a, q in ratios]
    if d == 1:
        return np.array([[M]], np.int64), np.array([n[0] / den])
    suffix = list(accumulate(reversed(n)))[::-1]
    total = suffix[0]
    X = [M * x for x in suffix]          # M x (suffix sums), over the denominator total
    v = [x // total for x in X]
    frac = [x - vi * total for x, vi in zip(X, v)]
    order = sorted(range(1, d), key=lambda i: -frac[i])
    df = [frac[i] for i in order]
    nums = [total - df[0]] + [a - b for a, b in zip(df[:-1], df[1:])] + [df[-1]]
    # w_j = (nums_j / total) (total / den): the belief's sum folded in; int / int rounds correctly
    weights = np.array([x / den for x in nums])
    # vertex 0 has suffix sums v; vertex j adds one unit to the suffix sum at order[j - 1], that is
    # moves one unit of count from coordinate order[j - 1] - 1 to order[j - 1]
    cur = [a - b for a, b in zip(v, v[1:] + [0])]
    rows = [cur[:]]
    for i in order:
        cur[i] += 1
        cur[i - 1] -= 1
        rows.append(cur[:])
    keep = [x > 0 for x in nums]
    counts = np.array([r for r, k in zip(rows, keep) if k], np.int64)
    # a positive exact weight below the smallest subnormal would round to 0 and drop an edge
    return counts, np.maximum(weights[np.array(keep)], np.nextafter(0.0, 1.0))


class GridUpper:
    """The grid MDP of resolution ``M`` explored from the initial belief within a deadline."""

    def __init__(self, m, corner: np.ndarray, M: int):
        self.m, self.corner, self.M = m, corner, M
        self.key: dict = {}
        self.idx: list[np.ndarray] = []
        self.p: list[np.ndarray] = []
        self.value = np.zeros(0)
        self.iterations, self.row_length = 0, 2      # of the solve (for the rounding bound)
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

    def vertices(self, idx: np.ndarray, p: np.ndarray):
        """(nodes, weights): the belief (idx, p) as grid vertices (created when new) with their
        exact weights (:func:`freudenthal_exact`)."""
        counts, lam = freudenthal_exact(p, self.M)
        return np.array([self._node(idx, row) for row in counts], np.int64), lam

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
                for _, zidx, pz, b in g:
                    nodes, w = self.vertices(zidx, b)
                    e_pair.append(np.full(nodes.size, base + i))
                    e_dst.append(nodes)
                    e_w.append(pz * w)
                src.append(n)
                act.append(int(acts[i]) if n else 0)
                gain.append(float(r[i]))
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
        self.row_length = int(np.bincount(ep).max()) + 2 if ep.size else 2

    def rounding(self) -> float:
        """Bound on the floating-point error of the grid values (checking/bracket.py)."""
        return rounding_error(min(self.iterations, 10 ** 7), self.row_length)

    @property
    def root(self) -> float:
        return float(self.value[0])

    def bound(self, idx: np.ndarray, p: np.ndarray) -> float:
        """Upper bound at belief (idx, p) from the solved grid (corner values for missing vertices).
        No end component runs through a search node's bound, so the faster float triangulation
        serves: ``p = phi R + (1 - phi) r`` for the exact rebuild ``R = sum_j lam_j g_j`` with
        ``phi = min p / R``, the remainder at the corner values ``c``; ``phi`` and ``kappa`` are
        computed from the float rebuild and moved out by its rounding (``g``, a sum of d terms)."""
        counts, lam = freudenthal(p, self.M)
        rebuilt = lam @ counts / self.M
        g = 2.0 * (idx.size + 4) * 2.0 ** -53
        c = self.corner[idx]
        with np.errstate(divide="ignore"):
            ratio = np.where(rebuilt > 0, p / rebuilt, np.inf)       # R(s) = 0 constrains nothing
        phi = min(1.0, float(ratio.min())) * (1.0 - g)
        kappa = max(0.0, float(c @ p) * (1.0 + g) - phi * float(c @ rebuilt) * (1.0 - g))
        nodes = np.array([self.key.get(idx[row > 0].tobytes() + row[row > 0].tobytes(), -1) for row in counts],
                         np.int64)
        vals = np.where(nodes >= 0, self.value[np.maximum(nodes, 0)], (counts / self.M) @ self.corner[idx])
        return float(phi * (lam @ vals) + kappa)
