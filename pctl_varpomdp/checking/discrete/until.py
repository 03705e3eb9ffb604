"""Certified brackets of ``Pmax`` / ``Pmin`` of ``phi1 U<=k phi2`` and ``phi1 U phi2`` on a
discrete-observation POMDP, over all observation-based policies, from ``b0`` after the initial
observation.

Everything is computed for maximisation of a terminal value ``g``; minimisation uses
``Pmin(g) = 1 - Pmax(1 - g)`` (every plan's value is linear in ``g`` and its probabilities sum to
one), so each bound has its exact mirror.

Bounded ``U<=k`` (``Pmax``; ``Pmin`` mirrored):

* lower, exact: the value of a real policy, greedy on PBVI alpha vectors (exact backups) with
  the exact belief filter, computed over its reachable belief tree; when that tree is too
  large, the plan's own alpha value (also exact, and never above greedy) and, optionally,
  Monte Carlo episodes of greedy execution with the Clopper–Pearson limit (statistical,
  confidence ``1 - delta``);
* upper, exact: the smaller of the fast informed bound and the sawtooth point-set bound, both
  backed up stage by stage over the same belief points.  When the stage points are the whole
  reachable belief tree both sides are the exact value.

Unbounded ``U``: lower from the bounded policy value at the largest horizon tried (yes is
absorbing, so reaching it by k is a lower bound); upper from the fast informed bound iterated
from the fully observable value with end-component deflation (:mod:`.graph`; every iterate is
an upper bound).  ``Pmin`` mirrors with "avoid yes forever", a safety objective whose value is
the greatest fixed point, so iteration from above converges to it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pctl_varpomdp.checking.discrete import evaluate, graph, pbvi, points, support, upper
from pctl_varpomdp.checking.discrete.belief import Problem, make_problem, roots, step, unique_beliefs
from pctl_varpomdp.checking.evaluation import clopper_pearson_lower

DEFAULT_BUDGET = 400          # belief points per stage beyond the complete tree
DEFAULT_DELTA = 0.01
DEFAULT_EPISODES = 0          # Monte Carlo only on request: the exact sides usually suffice
UNBOUNDED_LADDER = (10, 20, 40, 80, 160)
STATIONARY_DEPTH = 15        # decisions whose stage points are pooled into the one point set of a long horizon


@dataclass(frozen=True)
class DiscreteOptions:
    """``budget`` belief points per stage, ``episodes`` of Monte Carlo (0: none), ``delta`` its
    failure probability, ``max_nodes`` for the exact tree evaluation, ``width`` the bracket
    width at which the unbounded horizon ladder ``ladder`` stops, ``refine`` rounds of adding the
    beliefs the policy visits to the points (bounded U).  Randomness: pass a Generator."""

    budget: int = DEFAULT_BUDGET
    episodes: int = DEFAULT_EPISODES
    delta: float = DEFAULT_DELTA
    max_nodes: int = evaluate.DEFAULT_MAX_NODES
    width: float = 1e-4
    ladder: tuple[int, ...] = UNBOUNDED_LADDER
    refine: int = 1

    def __post_init__(self):
        if self.budget < 1 or self.episodes < 0 or not 0.0 < self.delta < 1.0 or self.max_nodes < 1 \
                or self.refine < 0:
            raise ValueError(f"invalid options {self!r}: budget >= 1, episodes >= 0, 0 < delta < 1, "
                             "max_nodes >= 1, refine >= 0")


@dataclass(frozen=True, eq=False)
class DiscreteBounds:
    """Bracket of ``Pmax`` (maximize) or ``Pmin``.  ``lower_exact`` / ``upper_exact``: that side
    is a deterministic bound (else it holds with confidence ``1 - delta``).  ``estimate`` is the
    executed policy's value (exact or Monte Carlo rate) clipped into the bracket.
    ``exact_policy_bound``: the best deterministic bound from the policy side (the lower bound of
    ``Pmax``, the upper bound of ``Pmin``) whether or not a Monte Carlo limit beat it."""

    lower: float
    upper: float
    estimate: float
    lower_exact: bool
    upper_exact: bool
    delta: float
    horizon: int | None
    horizon_used: int
    plan_value: float
    policy_value: float | None
    fib_value: float
    mdp_value: float
    sawtooth_value: float
    exact_policy_bound: float = 0.0
    row_deviation: float = 0.0
    episodes: int = 0
    successes: int = 0
    points: tuple[int, ...] = ()
    complete: bool = False
    partition: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class _MaxSide:
    lower: float
    lower_exact: bool
    exact_lower: float
    upper: float
    plan_value: float
    policy_value: float | None
    fib_value: float
    sawtooth_value: float
    episodes: int
    successes: int
    points: tuple[int, ...]
    complete: bool
    policy: pbvi.Plan


def _root(problem: Problem, fn) -> float:
    w, B = roots(problem)
    return float(w @ fn(B))


def _visited(problem: Problem, policy: pbvi.Plan, cap: int) -> list[np.ndarray | None]:
    """Beliefs the greedy policy reaches at each stage (at most ``cap`` per stage, most likely
    first): points where the bounds matter most."""
    out: list[np.ndarray | None] = [None] * (policy.horizon + 1)
    w, B = roots(problem)
    for t in range(policy.horizon, 0, -1):
        out[t] = B
        _, acts = policy.choose(B, t, problem.enabled)
        prob, post = step(B, acts, problem.T, problem.O)
        keep = prob > 0
        B, w = unique_beliefs(post[keep], (w[:, None] * prob)[keep], decimals=points.POINT_DECIMALS)
        if B.shape[0] > cap:
            top = np.argsort(-w)[:cap]
            B, w = B[top], w[top]
    return out


def _max_side(problem: Problem, horizon: int, opts: DiscreteOptions, rng: np.random.Generator,
              fib: list[np.ndarray]) -> _MaxSide:
    plan_rng, eval_rng = rng.spawn(2)
    extra = None
    for round_ in range(opts.refine + 1):
        sp = points.stage_points(problem, horizon, opts.budget, plan_rng, extra)
        policy = pbvi.plan(problem, list(sp.points))
        if sp.all_complete or round_ == opts.refine:
            break
        extra = _visited(problem, policy, opts.budget)
    ub = pbvi.upper_plan(problem, fib, list(sp.points))
    plan_value = _root(problem, lambda B: policy.value(B, horizon, problem.enabled))
    saw = _root(problem, lambda B: ub.value(B, horizon, problem.enabled))
    fibv = _root(problem, lambda B: upper.fib_value(fib[horizon], B, problem.enabled))
    exact = evaluate.tree_value(problem, policy, opts.max_nodes)
    lower, lower_exact = max(plan_value, exact if exact is not None else -np.inf), True
    exact_lower = lower
    successes = 0
    if opts.episodes and exact is None:
        successes = evaluate.monte_carlo(problem, policy, opts.episodes, eval_rng)
        cp = clopper_pearson_lower(successes, opts.episodes, opts.delta)
        if cp > lower:
            lower, lower_exact = cp, False
    return _MaxSide(lower=float(lower), lower_exact=lower_exact, exact_lower=float(exact_lower),
                    upper=float(min(saw, fibv)),
                    plan_value=plan_value, policy_value=exact, fib_value=fibv, sawtooth_value=saw,
                    episodes=opts.episodes if successes or (opts.episodes and exact is None) else 0,
                    successes=successes, points=tuple(p.shape[0] for p in sp.points[1:]),
                    complete=sp.all_complete, policy=policy)


def _finish(maximize: bool, lower: float, upper: float, lower_exact: bool, upper_exact: bool,
            policy_value: float | None, mc_rate: float | None):
    """Mirror for min, clip, and pick the estimate (the executed policy's value).

    Sides that cross collapse onto the exact one (the relaxation's when both are exact: two
    bounds of one value crossed by rounding, and each is sound up to its own rounding error, which
    the caller adds; a midpoint would move both by half the gap)."""
    if lower > upper:
        if upper_exact or not lower_exact:
            lower, lower_exact = upper, upper_exact
        else:
            upper = lower
    if not maximize:
        lower, upper = 1.0 - upper, 1.0 - lower
        lower_exact, upper_exact = upper_exact, lower_exact
        policy_value = None if policy_value is None else 1.0 - policy_value
        mc_rate = None if mc_rate is None else 1.0 - mc_rate
    lower, upper = min(1.0, max(0.0, lower)), max(0.0, min(1.0, upper))
    best = policy_value if policy_value is not None else (mc_rate if mc_rate is not None
                                                          else (lower if maximize else upper))
    return lower, upper, lower_exact, upper_exact, float(min(max(best, lower), upper))


def _partition(yes, no, maybe) -> dict:
    return {"yes": int(yes.sum()), "no": int(no.sum()), "maybe": int(maybe.sum())}


def bounded_until(T, O, enabled, b0, yes, no, horizon: int, *, maximize: bool,
                  options: DiscreteOptions | None = None, rng: np.random.Generator | None = None
                  ) -> DiscreteBounds:
    """Certified ``[lower, upper]`` of ``Pmax`` / ``Pmin`` of ``phi1 U<=horizon phi2``.

    ``T`` (A, S, S), ``O`` (S, Z), ``enabled`` (S, A), ``b0`` (S,), ``yes`` = Sat(phi2),
    ``no`` = neither phi1 nor phi2 (S,) bool."""
    opts = options or DiscreteOptions()
    rng = rng if rng is not None else np.random.default_rng(0)
    if int(horizon) != horizon or horizon < 0:
        raise ValueError(f"horizon must be a non-negative integer, got {horizon!r}")
    horizon = int(horizon)
    base = make_problem(T, O, enabled, b0, yes, no)
    no = base.no | graph.prob0_all(base.T, base.enabled, base.yes, base.no, horizon)
    prob = make_problem(T, O, enabled, b0, base.yes, no)
    maybe = ~(prob.yes | prob.no)
    g = prob.yes.astype(float) if maximize else 1.0 - prob.yes.astype(float)
    prob = prob.with_terminal(g)
    notes = []
    if horizon == 0 or not maybe.any():
        v = _root(prob, lambda B: B @ g)
        lo, up, le, ue, est = _finish(maximize, v, v, True, True, v, None)
        return DiscreteBounds(lo, up, est, le, ue, opts.delta, horizon, horizon, v, v, v, v, v, lo,
                              complete=True, partition=_partition(prob.yes, prob.no, maybe),
                              notes=("no undecided state or horizon 0: exact",))
    fib = upper.fib_bounded(prob, horizon)
    mdp = _mdp_bounded(prob, horizon)
    side = _max_side(prob, horizon, opts, rng, fib)
    upper_v = min(side.upper, mdp)
    rate = side.successes / side.episodes if side.episodes else None
    if side.complete:
        notes.append("belief points = the whole reachable belief tree: both sides are the exact value")
    lo, up, le, ue, est = _finish(maximize, side.lower, upper_v, side.lower_exact, True, side.policy_value, rate)
    mirror = (lambda x: x) if maximize else (lambda x: 1.0 - x)
    return DiscreteBounds(
        lower=lo, upper=up, estimate=est, lower_exact=le, upper_exact=ue, delta=opts.delta,
        horizon=horizon, horizon_used=horizon, plan_value=mirror(side.plan_value),
        policy_value=None if side.policy_value is None else mirror(side.policy_value),
        fib_value=mirror(side.fib_value), mdp_value=mirror(mdp), sawtooth_value=mirror(side.sawtooth_value),
        exact_policy_bound=min(1.0, max(0.0, mirror(side.exact_lower))), row_deviation=prob.deviation,
        episodes=side.episodes, successes=side.successes, points=side.points, complete=side.complete,
        partition=_partition(prob.yes, prob.no, maybe), notes=tuple(notes))


def _mdp_bounded(problem: Problem, horizon: int) -> float:
    """Fully observable k-step maximum from the roots (observation-free upper bound, for reference)."""
    v = problem.terminal.copy()
    live = problem.enabled.T
    for _ in range(horizon):
        v = np.where(live, np.einsum("ast,t->as", problem.T, v), -np.inf).max(0)
    return _root(problem, lambda B: B @ v)


def _stationary_points(problem: Problem, depth: int, budget: int, rng: np.random.Generator) -> np.ndarray:
    """One point set for every stage of a long horizon: the stage points of the first ``depth``
    decisions pooled, thinned to ``budget`` by farthest-point selection (plus the roots)."""
    sp = points.stage_points(problem, depth, budget, rng)
    pool = np.concatenate([p for p in sp.points[1:] if p.size])
    pool = unique_beliefs(pool, decimals=points.POINT_DECIMALS)[0]
    if pool.shape[0] <= budget:
        return pool
    w, R = roots(problem)
    start = unique_beliefs(R, decimals=points.POINT_DECIMALS)[0]
    first = np.flatnonzero((np.abs(pool[:, None, :] - start[None, :, :]).sum(-1) < 1e-12).any(1))
    rest = points.farthest_points(rng, pool, first, budget - first.size)
    return pool[np.concatenate([first, rest])]


class _Ladder:
    """PBVI stages grown one at a time on fixed points from the horizon vectors ``start`` (m, S)."""

    def __init__(self, problem: Problem, start: np.ndarray):
        self.problem = problem
        self.alphas = [np.asarray(start, float)]
        self.actions = [np.full(start.shape[0], -1)]
        self.defaults = [problem.terminal[None, :].copy()]

    def extend(self, P: np.ndarray) -> None:
        pbvi.extend(self.problem, self.alphas, self.actions, self.defaults, P)

    def plan(self, horizon: int | None = None) -> pbvi.Plan:
        n = len(self.alphas) if horizon is None else horizon + 1
        return pbvi.Plan(tuple(self.alphas[:n]), tuple(self.actions[:n]))


MAX_SUPPORT_TARGETS = 2000   # winning supports considered as planning targets (the first found)


def _support_targets(goal: Problem, sg: support.SupportGraph, winning: np.ndarray) -> np.ndarray:
    """(m, S) horizon vectors for planning: the terminal values (row 0) and the indicator of every
    maximal winning support not already inside the terminal's states.  ``1_W`` is the value of a
    belief with support in ``W`` (such a support is winning too), so these rows make the planner
    aim at winning supports; they over-value other beliefs, which is why only the evaluated tree of
    such a plan is a bound."""
    W = sg.supports[winning][:MAX_SUPPORT_TARGETS]
    W = W[(W & ~(goal.terminal > 0)[None, :]).any(1)]
    if W.shape[0]:
        Wf = W.astype(np.float32)
        outside = Wf @ (~W).astype(np.float32).T                  # |W_i minus W_j|, exact counts
        inside = (outside == 0) & ~np.eye(W.shape[0], dtype=bool)
        # W_i is dominated if it lies inside another W_j (ties: keep the first of equal rows)
        order = np.arange(W.shape[0])
        dominated = (inside & (~inside.T | (order[:, None] > order[None, :]))).any(1)
        W = W[~dominated]
    return np.concatenate([goal.terminal[None, :], W.astype(float)])


def unbounded_until(T, O, enabled, b0, yes, no, *, maximize: bool, options: DiscreteOptions | None = None,
                    rng: np.random.Generator | None = None, state_upper: np.ndarray | None = None
                    ) -> DiscreteBounds:
    """Certified ``[lower, upper]`` of ``Pmax`` / ``Pmin`` of ``phi1 U phi2`` (see the module doc).

    ``state_upper`` (S,): an upper bound on the fully observable maximum per state (e.g. the
    checker's interval iteration); computed here with end-component deflation when None."""
    opts = options or DiscreteOptions()
    rng = rng if rng is not None else np.random.default_rng(0)
    plan_rng, eval_rng = rng.spawn(2)
    base = make_problem(T, O, enabled, b0, yes, no)
    no2 = base.no | graph.prob0_all(base.T, base.enabled, base.yes, base.no)
    yes2 = base.yes | graph.prob1_all(base.T, base.enabled, base.yes, no2)
    prob = make_problem(T, O, enabled, b0, yes2, no2)
    maybe = ~(prob.yes | prob.no)
    notes = []
    sg = support.explore(prob)
    if not sg.complete:
        notes.append(f"support analysis capped at {sg.supports.shape[0]} supports: unexplored ones count as unknown")
    if maximize:
        winning = support.almost_sure_supports(prob, sg, prob.yes)
        if winning is None:
            winning = np.zeros(sg.supports.shape[0], bool)
            notes.append("almost-sure analysis skipped (too many support-state pairs): no support counts as winning")
        goal = prob.with_terminal(prob.yes.astype(float))
        start = state_upper if state_upper is not None else graph.mdp_reach_upper(prob.T, prob.enabled,
                                                                                    prob.yes, prob.no)
        start = np.where(prob.yes, 1.0, np.where(prob.no, 0.0, np.minimum(1.0, start)))
        fib_problem = goal
    else:
        winning = support.safe_supports(sg, prob.yes)
        goal = prob.with_terminal(prob.no.astype(float))           # certified avoidance: yes unreachable
        # avoiding yes forever is a safety objective: iteration from 1 - 1_yes converges from above
        fib_problem = prob.with_terminal(1.0 - prob.yes.astype(float))
        start = fib_problem.terminal

    def leaf(B):
        rows = sg.lookup(B)
        return np.where(rows >= 0, winning[np.maximum(rows, 0)], False).astype(float)

    w, R = roots(prob)
    root_fib = lambda alpha: float(w @ upper.fib_value(alpha, R, prob.enabled))   # noqa: E731
    _, up, iters = upper.fib_iterate(fib_problem, start, root_fib)
    mdp_root = float(w @ (R @ start))
    up = min(up, mdp_root)
    root_leaf = float(w @ np.maximum(R @ goal.terminal, leaf(R)))
    if root_leaf > 0:
        notes.append(f"belief supports: with probability {root_leaf:.6g} the initial observation gives a "
                     "belief support " + ("from which yes is reached almost surely" if maximize else
                        "inside no or from which yes is avoided surely"))
    lower, lower_exact, used, plan_value, policy_value = root_leaf, True, 0, root_leaf, None
    exact_lower = lower
    successes = episodes = 0
    if up - lower > opts.width and maybe.any():
        P = _stationary_points(goal, min(max(opts.ladder), STATIONARY_DEPTH), opts.budget, plan_rng)
        # two plans side by side: the plain one (its alpha value is a bound too) and one whose horizon
        # vectors also reward the winning supports, so that it steers towards them (its alpha values
        # are not values of that target, so only its evaluated tree counts)
        plans = [_Ladder(goal, goal.terminal[None, :]), _Ladder(goal, _support_targets(goal, sg, winning))]
        if plans[1].alphas[0].shape[0] == 1:
            plans.pop()
        best_plan = plans[0]
        for k in range(1, max(opts.ladder) + 1):
            for ladder in plans:
                ladder.extend(P)
            if k not in opts.ladder:
                continue
            for i, ladder in enumerate(plans):
                policy = ladder.plan()
                pv = float(w @ policy.value(R, k, prob.enabled)) if i == 0 else -np.inf
                tv = evaluate.tree_value(goal, policy, opts.max_nodes, leaf=leaf)
                cand = max(pv, tv if tv is not None else -np.inf)
                if cand > lower:
                    lower, used, policy_value, best_plan = cand, k, tv, ladder
                    plan_value = pv if i == 0 else plan_value
            if up - lower <= opts.width:
                break
        exact_lower = lower
        if opts.episodes and up - lower > opts.width and used:
            policy = best_plan.plan(used)
            successes = evaluate.monte_carlo(goal, policy, opts.episodes, eval_rng, leaf=leaf)
            episodes = opts.episodes
            cp = clopper_pearson_lower(successes, episodes, opts.delta)
            if cp > lower:
                lower, lower_exact = cp, False
        if maximize:
            notes.append(f"lower bound: value of a horizon-{used} policy (PBVI on {P.shape[0]} belief points; a "
                         "belief support that reaches yes almost surely counts as reaching it)")
        else:
            notes.append(f"upper bound: 1 - probability that a horizon-{used} policy (PBVI on {P.shape[0]} belief "
                         "points) reaches a state or belief support from which yes is avoided surely")
    notes.append(f"upper bound: fast informed bound iterated {iters} times from the fully observable value"
                 if maximize else
                 f"lower bound: 1 - fast informed bound on avoiding yes forever, iterated {iters} times from 1")
    rate = successes / episodes if episodes else None
    lo, hi, le, ue, est = _finish(maximize, lower, up, lower_exact, True, policy_value, rate)
    mirror = (lambda x: x) if maximize else (lambda x: 1.0 - x)
    return DiscreteBounds(
        lower=lo, upper=hi, estimate=est, lower_exact=le, upper_exact=ue, delta=opts.delta, horizon=None,
        horizon_used=used, plan_value=mirror(plan_value),
        policy_value=None if policy_value is None else mirror(policy_value), fib_value=mirror(up),
        mdp_value=mirror(mdp_root), sawtooth_value=mirror(up),
        exact_policy_bound=min(1.0, max(0.0, mirror(exact_lower))), row_deviation=prob.deviation,
        episodes=episodes, successes=successes,
        points=(), complete=False, partition=_partition(prob.yes, prob.no, maybe), notes=tuple(notes))
