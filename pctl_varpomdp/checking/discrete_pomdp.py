"""The engine for models with discrete observations (``ENGINE``, :mod:`.engine`'s interface).

Until: runs the belief search of :mod:`pctl_varpomdp.checking.discrete.search` (docs/pomdp-engine.md)
on the model and the until partition within the budget of the :class:`CheckOptions`
(``time_limit``, ``memory_limit``, ``target_width``) and turns its result into a
:class:`~pctl_varpomdp.checking.bracket.Bracket` rounded outward by a bound on the
floating-point error of the backups.  :func:`search_until_discrete` also hands back the search,
whose :meth:`~.discrete.search.BeliefSearch.explored` graph the controller synthesis builds on.  X: exact
(:func:`next_discrete`).  The details are :class:`SearchDetails`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from pctl_varpomdp.checking import mdp
from pctl_varpomdp.checking.bracket import Bracket, gamma, outward
from pctl_varpomdp.checking.discrete import search
from pctl_varpomdp.checking.engine import Details, Engine, EngineResult, probability
from pctl_varpomdp.checking.observable import next_error
from pctl_varpomdp.checking.options import CheckOptions
from pctl_varpomdp.checking.partition import Partition
from pctl_varpomdp.errors import CheckError
from pctl_varpomdp.model.varpomdp import DiscreteObservations


ANY_HORIZON = 256   # beyond this many steps, U<=k is bracketed by the 256-step and the unbounded values
BOUNDED_SHARE = 0.75   # of the time limit for a U<=k search (k <= ANY_HORIZON) past the fully observable
                       # convergence; the rest, when it ends wider than WIDE, for the unbounded cap
WIDE = 0.02
CONTROLLER_SHARE = 0.45   # of the time limit for the unbounded search there; the rest of its half evaluates
                          # its controller for the horizon (BeliefSearch.controller_bound)


@dataclass(frozen=True)
class SearchDetails(Details):
    """JSON details of one bracket of the belief search (docs/pomdp-engine.md), summed over its runs."""

    engine: str = "belief-search"
    stopped: tuple[str, ...] = ()
    nodes: int = 0
    expanded: int = 0
    trials: int = 0
    graph_solves: int = 0
    sweeps: int = 0
    alpha_vectors: int = 0
    grid_resolution: int = 0
    mdp_value: float | None = probability()
    seconds: float = 0.0
    peak_memory_mib: float = 0.0
    bounded_horizon: int | None = None
    engine_partition: Mapping[str, int] | None = None


def _budget(opts: CheckOptions, share: float = 1.0) -> search.Budget:
    return search.Budget(time_limit=opts.time_limit * share, memory_limit=opts.memory_limit,
                         target_width=opts.target_width or 0.0)


def _run(model, part: Partition, horizon: int | None, maximize: bool, budget: search.Budget,
         offer: tuple[bool, bool] = (True, True)) -> tuple[search.SearchResult, search.BeliefSearch | None]:
    if horizon is not None and horizon == 0:
        value = float(np.asarray(model.initial_belief) @ part.yes)
        return search.SearchResult(lower=value, upper=value, nodes=0, expanded=0, trials=0, solves=0, iterations=0,
                                   alphas=0, complete=True, stopped="horizon 0", grid_resolution=0,
                                   mdp_value=value, seconds=0.0, rounding=0.0), None
    s = search.BeliefSearch(model, part, horizon, budget, maximize, offer)
    return s.run(), s


def _bounded(model, part: Partition, horizon: int, maximize: bool, opts: CheckOptions, notes: list
             ) -> tuple[search.BeliefSearch, float, float, tuple[search.SearchResult, ...]]:
    """``U<=k`` for 0 < k <= :data:`ANY_HORIZON`: the k-step search, capped from above by the
    unbounded one when the horizon is past the fully observable convergence and the k-step
    bracket ends wider than :data:`WIDE` (:func:`_search_outcome`)."""
    plan_side = search.BeliefSearch(model, part, horizon, _budget(opts), maximize)
    # a horizon past the fully observable convergence keeps the last quarter for the unbounded cap
    capped = plan_side.horizon_converged(WIDE)
    if capped:
        plan_side.budget = _budget(opts, BOUNDED_SHARE)
    res = plan_side.run()
    lower, upper = res.lower, res.upper
    if not (capped and upper - lower > WIDE and res.stopped in ("time limit", "memory limit")):
        return plan_side, lower, upper, (res,)
    # still wide: the unbounded value bounds every horizon from above (refuel08 U<=100: the k-step
    # search stays at 0.78, the unbounded one is exact at 0.446)
    up_res, up_search = _run(model, part, None, maximize, _budget(opts, 1.0 - BOUNDED_SHARE), offer=(False, True))
    if up_res.upper < upper:
        upper = max(up_res.upper, lower)
        notes.append(f"U<={horizon}: upper bound from the unbounded value (the value only grows with the horizon)")
    # Pmax: its controller played for k steps (the product is the one its run already built, if any)
    held = up_search.controller_bound(horizon, time.monotonic() + 0.02 * opts.time_limit) if maximize else None
    if held is not None and held > lower:
        lower = min(held, upper)
        notes.append(f"U<={horizon}: lower bound from the unbounded search's controller played for {horizon} steps")
    return plan_side, lower, upper, (res, up_res)


def _search_outcome(model, part: Partition, horizon: int | None, maximize: bool, opts: CheckOptions
                    ) -> tuple[EngineResult, search.BeliefSearch | None]:
    """``Pmax`` / ``Pmin`` by the belief search of :mod:`.discrete.search` within the options' budget.

    ``U<=k`` with k beyond :data:`ANY_HORIZON`: the value (for either optimum) is non-decreasing
    in k and below the unbounded value, so ``[lower of U<=ANY_HORIZON, upper of U]`` holds for
    every such k and its cost does not depend on k; for ``Pmax`` the lower side is also the
    k-step value of the unbounded search's controller (:meth:`.search.BeliefSearch.controller_bound`).
    Shorter ``U<=k`` whose fully observable value has converged (within :data:`WIDE` of the
    unbounded one) get :data:`BOUNDED_SHARE` of the time; when that ends wider than :data:`WIDE`,
    the rest goes to the unbounded search, whose upper bound caps the k-step one."""
    notes = []
    if horizon is not None and horizon > ANY_HORIZON:
        # each run bounds the asked horizon on one side only: it offers that side alone on Ctrl-C
        (lo_res, lo_search), (up_res, up_search) = (
            _run(model, part, ANY_HORIZON, maximize, _budget(opts, 0.5), offer=(True, False)),
            _run(model, part, None, maximize, _budget(opts, CONTROLLER_SHARE), offer=(False, True)))
        plan_side = lo_search if maximize else up_search    # Pmin: the plan side (upper bound) is unbounded
        lower, upper = lo_res.lower, min(up_res.upper, 1.0)
        source = f"{ANY_HORIZON} steps (the value only grows with the horizon)"
        if maximize and up_search is not None:
            held = up_search.controller_bound(horizon, time.monotonic() + (0.5 - CONTROLLER_SHARE) * opts.time_limit)
            if held is not None and held > lower:
                lower, plan_side = held, up_search      # the controller behind the lower side
                source = ("the unbounded search's controller played for the horizon (its unbounded value "
                          "less the probability of being undecided after that many steps)")
        notes.append(f"U<={horizon}: lower bound from {source}, upper bound from the unbounded value (it only "
                     "grows towards it): the cost does not depend on the horizon")
        results = (lo_res, up_res)
    elif horizon:
        plan_side, lower, upper, results = _bounded(model, part, horizon, maximize, opts, notes)
    else:
        res, plan_side = _run(model, part, horizon, maximize, _budget(opts))
        lower, upper = res.lower, res.upper
        results = (res,)
    main = results[-1]
    iterations = sum(r.iterations for r in results)
    lo, hi = outward(lower, max(upper, lower), sum(r.rounding for r in results))
    for r in results:
        notes.append(_describe(r))
    # the estimate is the value the best plan found is certified to achieve (docs/guarantees.md):
    # the lower side of Pmax, the upper side of Pmin; never the midpoint, which no policy need attain
    bracket = Bracket(lo, hi, lo if maximize else hi)
    details = SearchDetails(
        stopped=tuple(r.stopped for r in results), nodes=sum(r.nodes for r in results),
        expanded=sum(r.expanded for r in results), trials=sum(r.trials for r in results),
        graph_solves=sum(r.solves for r in results), sweeps=iterations,
        alpha_vectors=max(r.alphas for r in results), grid_resolution=max(r.grid_resolution for r in results),
        mdp_value=main.mdp_value, seconds=sum(r.seconds for r in results), peak_memory_mib=search.peak_memory_mib(),
        bounded_horizon=None if horizon is None else min(horizon, ANY_HORIZON),
        engine_partition={"yes": int(part.yes.sum()), "no": int(part.no.sum()), "maybe": int(part.maybe.sum())})
    return EngineResult(bracket, "discrete-pomdp-bounds", tuple(notes), details), plan_side


def _describe(r: search.SearchResult) -> str:
    why = {"time limit": "stopped at the time limit", "memory limit": "stopped at the memory limit (wider bracket)",
           "target width reached": "stopped at the target width", "converged": "converged (exact up to rounding)",
           "belief graph complete": "every reachable belief explored", "horizon 0": "horizon 0: exact"}
    grid = f", grid of resolution {r.grid_resolution}" if r.grid_resolution else ""
    return (f"belief search {why.get(r.stopped, r.stopped)} after {r.seconds:.3g} s: {r.expanded} of {r.nodes} "
            f"beliefs expanded, {r.trials} trials, {r.alphas} alpha vectors{grid}")


def bound_until_discrete(model, part: Partition, horizon: int | None, *, maximize: bool,
                         options: CheckOptions | None = None, rng: np.random.Generator | None = None
                         ) -> EngineResult:
    """Certified bracket of ``Pmax`` / ``Pmin`` of the until with partition ``part`` from b0,
    over observation-based policies, the initial observation seen first.  ``rng`` is accepted for
    the engines' common signature; the search draws nothing at random."""
    return search_until_discrete(model, part, horizon, maximize=maximize, options=options)[0]


def next_discrete(model, b0: np.ndarray, sat: np.ndarray, *, maximize: bool) -> EngineResult:
    """X on a discrete POMDP: the first action is chosen after the initial observation z0, so
    the value is sum_z P(z0 = z) max_a (b0 conditioned on z) . T_a 1_Sat over the actions
    enabled under z (exact up to rounding, bounded outward)."""
    _supported(model)
    joint = b0[:, None] * model.observations.matrix                           # P(s0, z0) (S, Z)
    q = mdp.next_values(model, sat, maximize=maximize)                        # (A, S)
    per_z = joint.T @ q.T                                                     # (Z, A)
    per_z = np.where(model.observation_enabled, per_z, -np.inf if maximize else np.inf)
    seen = joint.sum(axis=0) > 0
    best = per_z.max(axis=1) if maximize else per_z.min(axis=1)
    value = float(best[seen].sum())
    S, Z = joint.shape
    lo, hi = outward(value, value, next_error(model, sat) + gamma(S + Z + 2))
    return EngineResult(Bracket(lo, hi, value), "next-exact",
                        ("X on a discrete-observation POMDP: the first action is chosen after the initial observation",))


def _supported(model) -> None:
    if not model.is_discrete_pomdp:
        raise CheckError("the discrete-observation engine needs a model with discrete observations")
    if model.is_interval:
        raise CheckError("interval models with discrete observations are not supported; check the point "
                         "model (pctl_varpomdp.model.point_model) or drop the intervals")


def search_until_discrete(model, part: Partition, horizon: int | None, *, maximize: bool,
                          options: CheckOptions | None = None) -> tuple[EngineResult, search.BeliefSearch | None]:
    """:func:`bound_until_discrete` and the search behind the side a plan bounds (the lower side of
    ``Pmax``, the upper of ``Pmin``; None for horizon 0)."""
    _supported(model)
    return _search_outcome(model, part, horizon, maximize, options or CheckOptions())


ENGINE = Engine("discrete-pomdp-bounds", DiscreteObservations, bound_until_discrete, next_discrete)
