"""Exact (fully observable) values of until formulas by sparse value iteration.

The transitions of all actions are stacked into one (A*S, S) CSR matrix (see
:mod:`.structure`) restricted to the rows of the ``maybe`` states, so one step
of value iteration is ONE sparse matvec, a reshape to (|maybe|, A) and a
max/min over actions.  ``yes`` states keep value 1 and ``no`` states 0.

Disabled actions (``model.enabled``) have empty rows, so their pair value is 0:
neutral for a maximum over values in [0, 1].  For a minimum the block adds 1 to
those pairs (``_Block.pad``), so max and min range over enabled actions only;
no fake self-loops are added.

``nature`` selects the transition model: ``"point"`` (the point estimate) or,
for interval models, the worst (``"min"``) / best (``"max"``) model inside the
intervals, chosen anew at every state and step (robust value iteration with
the standard sort-based inner problem, vectorised across all rows).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from pctl_varpomdp.checking import structure
from pctl_varpomdp.checking.structure import RowStats, check_nature
from pctl_varpomdp.errors import CheckError

MAX_THREADS = 4
FIXPOINT_CHECK_EVERY = 16  # value-iteration steps between exact-fixpoint checks
# bounded horizons beyond the step budget give a bracket (bounded_until_bracket)
MIN_STEPS, MAX_STEPS, MAX_WORK = 1_000, 1_000_000, 2_000_000_000
# a robust (interval) step's fixed cost in stored-entry updates: about 60 us of numpy calls whatever the
# size (a 4-state interval MDP: 63 us per step against 1 us for its point model)
ROBUST_STEP_OVERHEAD = 60_000

try:  # the C kernel behind CSR @ vector, writing into a preallocated output
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:  # pragma: no cover - private scipy API moved
    _csr_matvec = None


@dataclass(frozen=True, eq=False)
class _Block:
    """The (m*A, S) rows of the maybe states, state-major (row i*A + a is (maybe[i], a)), with
    everything else the algorithms below need from the model (they never see the model itself)."""

    states: np.ndarray       # (m,) indices of maybe states
    point: sp.csr_array      # (A*m, S)
    lower: np.ndarray | None  # (nnz,) interval data aligned with point.indices
    upper: np.ndarray | None
    pad: np.ndarray | None   # (A*m,) 1.0 at disabled pairs (None: all enabled)
    num_actions: int
    stats: RowStats          # the model's row statistics: rounding bounds and the step budget

    def neutral(self, q: np.ndarray, maximize: bool, lo: int = 0) -> np.ndarray:
        """Pair values ``q`` (rows lo.. of the block) with disabled pairs made neutral for the reduction."""
        if self.pad is not None and not maximize:
            q += self.pad[lo:lo + q.size]
        return q


def row_block(model, states: np.ndarray, nature: str) -> _Block:
    """The block of ``states`` (m,) for ``nature``: one :func:`structure.rows` call."""
    S, A = model.num_states, model.num_actions
    r = structure.rows(model, (np.arange(A)[None, :] * S + states[:, None]).ravel(), nature)
    point = sp.csr_array((r.point, r.cols, r.indptr), shape=(r.indptr.size - 1, S))
    pad = None if model.all_enabled else (~model.enabled[states]).ravel().astype(np.float64)
    return _Block(states, point, r.lower, r.upper, pad, A, r.stats)


def robust_expectation(indptr: np.ndarray, cols: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                       values: np.ndarray, best: bool) -> np.ndarray:
    """Per CSR row and value vector, min (best=False) or max (best=True) of ``p · v``
    over ``lower <= p <= upper`` (entrywise on the row's pattern) with ``sum p = 1``.

    ``values`` (n, S) -> (n, rows).  Every entry gets its lower bound; the
    remaining mass goes to the successors in order of decreasing (max) /
    increasing (min) value, each up to its upper bound.  All rows of all
    vectors are sorted by one lexsort on (row, value); no Python loop.
    """
    values = np.atleast_2d(values)
    n, nrows, nnz = values.shape[0], indptr.size - 1, cols.size
    vals = values[:, cols].ravel()                            # (n*nnz,)
    rowid = np.repeat(np.arange(nrows), np.diff(indptr))      # (nnz,)
    grow = (np.arange(n)[:, None] * nrows + rowid[None, :]).ravel()
    order = np.lexsort((-vals if best else vals, grow))       # grow is already sorted, so grow[order] == grow
    lo = np.tile(lower, n)[order]
    cap = np.tile(upper - lower, n)[order]
    sv = vals[order]
    total = n * nrows
    base = np.bincount(grow, lo * sv, minlength=total)
    remaining = np.maximum(1.0 - np.bincount(grow, lo, minlength=total), 0.0)
    csum = np.cumsum(cap)
    gptr = (np.arange(n)[:, None] * nnz + indptr[None, :-1]).ravel()
    start = np.concatenate(([0.0], csum))[gptr]
    before = csum - cap - start[grow]
    extra = np.clip(remaining[grow] - before, 0.0, cap)
    return (base + np.bincount(grow, extra * sv, minlength=total)).reshape(n, nrows)


def _robust_rows(block: _Block, v: np.ndarray, best: bool) -> np.ndarray:
    """(rows,) robust expectation of one value vector over the block's rows."""
    P = block.point
    return robust_expectation(P.indptr, P.indices, block.lower, block.upper, v[None, :], best)[0]


def pair_values(block: _Block, v: np.ndarray, nature: str, maximize: bool) -> np.ndarray:
    """(A*m,) expected next values of every (maybe state, action) pair; disabled pairs neutral."""
    if nature == "point":
        q = block.point @ v
    else:
        q = _robust_rows(block, v, best=(nature == "max"))
    return block.neutral(q, maximize)


def reduce_actions(q: np.ndarray, num_actions: int, maximize: bool, out: np.ndarray | None = None) -> np.ndarray:
    """Max/min over actions of state-major pair values ``q`` (m*A,) -> (m,).

    An elementwise maximum over the A strided columns: numpy's reduction along
    a short trailing axis (``q.reshape(m, A).max(axis=1)``) is ~15x slower.
    """
    cols = q.reshape(-1, num_actions)
    op = np.maximum if maximize else np.minimum
    if out is None:
        out = cols[:, 0].copy()
    else:
        np.copyto(out, cols[:, 0])
    for a in range(1, num_actions):
        op(out, cols[:, a], out=out)
    return out


def validate_inputs(part, horizon, num_states: int) -> None:
    """``horizon`` a non-negative integer or None, the partition's masks of shape (num_states,)."""
    if horizon is not None and (int(horizon) != horizon or horizon < 0):
        raise CheckError(f"horizon must be a non-negative integer, got {horizon!r}")
    for name in ("yes", "no", "maybe"):
        if getattr(part, name).shape != (num_states,):
            raise CheckError(f"partition.{name} has shape {getattr(part, name).shape}, expected ({num_states},)")


def _prepared(model, part, horizon, nature: str) -> _Block | None:
    """Validated inputs and the block of the maybe states (None: there are none)."""
    check_nature(nature, model.is_interval, model.name)
    validate_inputs(part, horizon, model.num_states)
    states = np.flatnonzero(part.maybe)
    return row_block(model, states, nature) if states.size else None


def _threads() -> int:
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(MAX_THREADS, cores))


class _PointStepper:
    """Bellman steps ``v' = reduce_a (P v)`` on the maybe rows, split over threads.

    scipy's CSR matvec releases the GIL, so row chunks (whole states, all their
    actions) run in parallel; each chunk writes its states of the *next*
    vector, so the step stays a Jacobi step (the horizon count must be exact).
    """

    def __init__(self, block: _Block, num_actions: int, maximize: bool, threads: int | None = None):
        self.A = num_actions
        self.maximize = maximize
        self.block = block
        m = block.states.size
        P = block.point
        n = threads or _threads()
        if P.nnz < 200_000:
            n = 1
        # split by stored entries so every chunk does about the same work
        cuts = np.searchsorted(P.indptr[:: self.A], np.linspace(0, P.nnz, n + 1)[1:-1])
        bounds = np.unique(np.concatenate(([0], cuts, [m])))
        self.chunks = []
        for i0, i1 in zip(bounds[:-1], bounds[1:]):
            r0, r1 = i0 * self.A, i1 * self.A
            sub = sp.csr_array((P.data[P.indptr[r0]:P.indptr[r1]], P.indices[P.indptr[r0]:P.indptr[r1]],
                                (P.indptr[r0:r1 + 1] - P.indptr[r0]).astype(P.indices.dtype)),
                               shape=(r1 - r0, P.shape[1]))
            self.chunks.append((sub, block.states[i0:i1], np.empty(r1 - r0), np.empty(i1 - i0), r0))
        self.pool = ThreadPoolExecutor(len(self.chunks)) if len(self.chunks) > 1 else None

    def _run(self, chunk, v, out) -> None:
        sub, states, y, best, r0 = chunk
        if _csr_matvec is not None:
            y.fill(0.0)
            _csr_matvec(sub.shape[0], sub.shape[1], sub.indptr, sub.indices, sub.data, v, y)
        else:
            y[:] = sub @ v
        self.block.neutral(y, self.maximize, r0)
        out[states] = reduce_actions(y, self.A, self.maximize, out=best)

    def step(self, v: np.ndarray, out: np.ndarray) -> None:
        if self.pool is None:
            self._run(self.chunks[0], v, out)
            return
        for f in [self.pool.submit(self._run, c, v, out) for c in self.chunks]:
            f.result()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()


def _iterate(block: _Block | None, part, horizon: int, maximize: bool, nature: str, keep: bool,
             init: np.ndarray | None = None, fixpoint: list | None = None):
    """Value iteration for ``horizon`` steps on the maybe states' ``block`` (None: no maybe state):
    the last iterate, or (keep) all of them stacked.

    ``init`` (S,) replaces the terminal vector ``1_yes``; ``fixpoint`` (a list) gets True
    appended when the iteration stopped early at a floating-point fixpoint.
    """
    v = (part.yes if init is None else init).astype(np.float64)
    history = [v.copy()] if keep else None
    if horizon == 0 or block is None:
        return np.stack(history * (int(horizon) + 1)) if keep else v
    states, A = block.states, block.num_actions
    if nature == "point":
        stepper = _PointStepper(block, A, maximize)
        nxt = v.copy()  # yes/no entries stay fixed in both buffers
        try:
            for t in range(int(horizon)):
                stepper.step(v, nxt)
                v, nxt = nxt, v
                if keep:
                    history.append(v.copy())
                elif t % FIXPOINT_CHECK_EVERY == 0 and np.array_equal(v, nxt):
                    if fixpoint is not None:
                        fixpoint.append(True)
                    break  # a floating-point fixpoint: every later iterate is the same (long horizons)
        finally:
            stepper.close()
    else:
        for t in range(int(horizon)):
            old = None if keep or t % FIXPOINT_CHECK_EVERY else v[states].copy()
            v[states] = reduce_actions(pair_values(block, v, nature, maximize), A, maximize)
            if keep:
                history.append(v.copy())
            elif old is not None and np.array_equal(old, v[states]):
                if fixpoint is not None:
                    fixpoint.append(True)
                break
    return np.stack(history) if keep else v


def bounded_until_values(model, part, horizon: int, *, maximize: bool, nature: str = "point") -> np.ndarray:
    """(S,) optimal probability of reaching ``part.yes`` through ``part.maybe`` within ``horizon`` steps."""
    block = _prepared(model, part, horizon, nature)
    return _iterate(block, part, int(horizon), maximize, nature, keep=False)


def budget(stats: RowStats) -> int:
    """Most value-iteration steps spent on one bounded horizon of a model with these rows (about
    MAX_WORK stored-entry updates)."""
    nnz = stats.nnz + (ROBUST_STEP_OVERHEAD if stats.interval else 0)
    return int(max(MIN_STEPS, min(MAX_STEPS, MAX_WORK // max(1, nnz))))


def step_budget(model) -> int:
    """:func:`budget` of the model's rows."""
    return budget(structure.row_stats(model))


@dataclass(frozen=True, eq=False)
class BoundedValues:
    """``lower <= value <= upper`` (S,) of a bounded until, each within ``error`` (the rounding of
    min(horizon, budget) steps) of its exact computation; ``truncated``: the horizon was beyond the step
    budget (see :func:`bounded_until_bracket`); ``q`` (A, S): the first-action values when asked for."""

    lower: np.ndarray
    upper: np.ndarray
    truncated: bool
    error: float
    budget: int
    q: np.ndarray | None = None


def _first_actions(part, num_actions: int, block: _Block | None = None, pairs: np.ndarray | None = None
                   ) -> np.ndarray:
    """(A, S): 1 / 0 on yes / no for every action, the maybe states' ``pairs`` (A*m,) values elsewhere."""
    q = np.broadcast_to(part.yes.astype(np.float64), (num_actions, part.yes.size)).copy()
    if block is not None:
        q[:, block.states] = pairs.reshape(block.states.size, num_actions).T
    return q


def bounded_until_bracket(model, part, horizon: int, *, maximize: bool, nature: str = "point",
                          with_q: bool = False) -> BoundedValues:
    """The bounded until value in bounded work, with its rounding bound (and, ``with_q``, the
    first-action values ``q`` (A, S) of :func:`bounded_until_q`, within the same ``error``).

    Exact iterates (lower == upper, truncated False) unless ``horizon`` exceeds the step budget K
    and no floating-point fixpoint is met within K steps.  Then ``lower`` is the K-step value (yes
    is absorbing: more steps only add) and ``upper`` the optimal K-step probability of not being in
    ``no`` (no is absorbing: whoever is in no at step K never reaches yes), both sound for any
    horizon >= K and for max and min alike; ``q`` is then None.  ``error`` covers min(horizon, K)
    steps: the whole horizon up to K, also where the iteration stopped early at a floating-point
    fixpoint (each skipped step could still move the exact value by one rounding); beyond K the
    iterates hold as the K-step values they are.
    """
    block = _prepared(model, part, horizon, nature)
    stats = structure.row_stats(model) if block is None else block.stats
    K, k, A = budget(stats), int(horizon), model.num_actions
    if k <= K:
        if with_q and k > 0 and block is not None:
            # k - 1 steps, then the last step's pair values give both Q and the k-step value
            v = _iterate(block, part, k - 1, maximize, nature, keep=False)
            pairs = pair_values(block, v, nature, maximize)
            v[block.states] = reduce_actions(pairs, A, maximize)
            return BoundedValues(v, v, False, stats.rounding(k), K, _first_actions(part, A, block, pairs))
        v = _iterate(block, part, k, maximize, nature, keep=False)
        return BoundedValues(v, v, False, stats.rounding(k), K, _first_actions(part, A) if with_q else None)
    fixed: list = []
    lo = _iterate(block, part, K, maximize, nature, keep=False, fixpoint=fixed)
    if fixed:   # a fixpoint within K steps: an iterate of K steps' rounding (see observable.until_values)
        return BoundedValues(lo, lo, False, stats.rounding(K), K)
    hi = _iterate(block, part, K, maximize, nature, keep=False, init=(part.yes | part.maybe))
    return BoundedValues(lo, hi, True, stats.rounding(K), K)


def bounded_until_sequence(model, part, horizon: int, *, maximize: bool, nature: str = "point") -> np.ndarray:
    """(horizon+1, S): row j is the optimal value with j steps to go (one pass of value iteration)."""
    block = _prepared(model, part, horizon, nature)
    return _iterate(block, part, int(horizon), maximize, nature, keep=True)


def bounded_until_q(model, part, horizon: int, *, maximize: bool, nature: str = "point") -> np.ndarray:
    """(A, S) values of taking action a first and acting optimally for ``horizon - 1`` more steps.

    Yes/no states have Q = 1/0 for every action; ``horizon = 0`` gives the yes mask.  Maybe
    states' disabled actions get the neutral value (0 when maximising, 1 when minimising), so a
    max / min over axis 0 ranges over enabled actions.
    """
    block = _prepared(model, part, horizon, nature)
    if horizon == 0 or block is None:
        return _first_actions(part, model.num_actions)
    v = _iterate(block, part, int(horizon) - 1, maximize, nature, keep=False)
    return _first_actions(part, model.num_actions, block, pair_values(block, v, nature, maximize))


def next_values(model, sat_next: np.ndarray, *, maximize: bool, nature: str = "point") -> np.ndarray:
    """(A, S) probability of ``X phi`` for each first action: ``T_a · 1_sat``.

    Disabled pairs get the neutral value of the reduction that follows (0 when
    maximising, 1 when minimising); later choices do not matter for one step.
    """
    check_nature(nature, model.is_interval, model.name)
    S, A = model.num_states, model.num_actions
    block = row_block(model, np.arange(S), nature)
    return pair_values(block, np.asarray(sat_next, np.float64), nature, maximize).reshape(S, A).T


# ---------------------------------------------------------------- unbounded until
@dataclass(frozen=True, eq=False)
class UnboundedValues:
    """Sound bracket ``lower <= value <= upper`` per state from interval iteration."""

    lower: np.ndarray
    upper: np.ndarray
    iterations: int
    converged: bool
    error: float = 0.0   # rounding bound of the sweeps, per state (0 when none ran)


def _maximal_end_components(block: _Block, S: int) -> tuple[np.ndarray, np.ndarray]:
    """MECs inside the maybe states (point models).

    Returns ``mec`` (m,) component id per maybe state (-1: in no MEC) and
    ``internal`` (A*m,) pairs whose every successor stays in their state's MEC.
    Classic refinement: SCCs of the graph of the surviving pairs, drop pairs
    leaving their SCC, repeat until stable.
    """
    A, m = block.num_actions, block.states.size
    P = block.point
    local = np.full(S, -1, dtype=np.int64)
    local[block.states] = np.arange(m)
    rowid = np.repeat(np.arange(P.shape[0]), np.diff(P.indptr))
    pos = P.data > 0
    tgt = local[P.indices]
    # a pair is a candidate while all its positive successors are maybe states
    alive = np.ones(P.shape[0], dtype=bool) if block.pad is None else block.pad == 0  # disabled pairs never stay
    alive[np.unique(rowid[pos & (tgt < 0)])] = False
    src_state = np.arange(P.shape[0]) // A
    while True:
        e = pos & alive[rowid]
        graph = sp.csr_array((np.ones(int(e.sum())), (src_state[rowid[e]], tgt[e])), shape=(m, m))
        _, comp = csgraph.connected_components(graph, directed=True, connection="strong")
        leaving = e & (comp[src_state[rowid]] != comp[np.maximum(tgt, 0)])
        drop = np.unique(rowid[leaving])
        if drop.size == 0:
            break
        alive[drop] = False
    has_pair = np.bincount(src_state[alive], minlength=m) > 0
    mec = np.where(has_pair, comp, -1)
    return mec, alive


def unbounded_until(model, part, *, maximize: bool, nature: str = "point", tol: float = 1e-10,
                    max_iterations: int = 100_000) -> UnboundedValues:
    """Interval iteration for ``phi1 U phi2``: from 0 (below) and from 1 (above).

    Both iterates are sound at every step (the Bellman operator is monotone and
    the value is its least fixpoint).  Convergence of the upper iterate needs
    the partition's Prob0 (PRISM's Prob0E for minimum) and, for maximum, the
    deflation of maximal end components: every state of a MEC is capped by the
    best value of an action leaving the MEC.  Interval models use no deflation,
    so their upper iterate may stop (at a floating-point fixpoint or after
    ``max_iterations`` sweeps) without converging; it is still an upper bound.
    """
    block = _prepared(model, part, None, nature)
    lower = part.yes.astype(np.float64)
    upper = (part.yes | part.maybe).astype(np.float64)
    if block is None:
        return UnboundedValues(lower, upper, 0, True)
    states = block.states
    A, m = block.num_actions, states.size
    mec = internal = None
    if maximize and nature == "point":
        mec, internal = _maximal_end_components(block, lower.size)
        if not (mec >= 0).any():
            mec = None
    if mec is not None:  # loop invariants of the deflation below
        num_mecs = int(mec.max()) + 1
        pair_mec = mec[np.arange(A * m) // A]   # (A*m,) MEC of each pair's state
        exits = (pair_mec >= 0) & ~internal     # pairs of MEC states that may leave their MEC
        if block.pad is not None:
            exits &= block.pad == 0             # a disabled pair is no way out
        exit_mec = pair_mec[exits]
        state_in_mec = mec >= 0
        safe_mec = np.maximum(mec, 0)
    converged = False
    it = 0
    # check the gap every few sweeps: the check costs about as much as a sweep
    while it < max_iterations:
        before_lo, before_up = lower[states].copy(), upper[states].copy()
        for _ in range(8):
            lower[states] = reduce_actions(pair_values(block, lower, nature, maximize), A, maximize)
            q = pair_values(block, upper, nature, maximize)
            new_up = reduce_actions(q, A, maximize)
            if mec is not None:
                best_exit = np.full(num_mecs, -np.inf)
                np.maximum.at(best_exit, exit_mec, q[exits])
                capped = np.where(state_in_mec, best_exit[safe_mec], np.inf)
                new_up = np.minimum(new_up, np.maximum(capped, 0.0))
            # keep the iterates monotone against rounding
            upper[states] = np.minimum(upper[states], new_up)
            it += 1
        if float(np.max(upper[states] - lower[states])) <= tol:
            converged = True
            break
        if np.array_equal(before_lo, lower[states]) and np.array_equal(before_up, upper[states]):
            break  # both iterates are floating-point fixpoints: more sweeps cannot close the gap
    np.maximum(lower, 0.0, out=lower)
    np.minimum(upper, 1.0, out=upper)
    return UnboundedValues(lower, upper, it, converged, block.stats.rounding(it))

