"""The checker's entry point for models with discrete observations (``model.is_discrete_pomdp``).

Hands the model's arrays (transition tensor, enabled actions, observation matrix, initial belief)
and the until partition to the array engine of :mod:`pctl_varpomdp.checking.discrete` and turns
its result into a :class:`~pctl_varpomdp.checking.bracket.Bracket` rounded outward by a bound on
the floating-point error of the backups.  Option mapping: ``delta = 1 - confidence``;
``episodes`` are used only when the executed policy's belief tree is too large for exact
evaluation; ``pbvi.belief_points`` is the point budget per stage (the discrete engine's own default
of 400 when the option is left at its default); ``unbounded_horizon`` fixes the bounded horizon
of the policy side of an unbounded U.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pctl_varpomdp.checking.bracket import Bracket, outward, rounding_error
from pctl_varpomdp.checking.discrete import until
from pctl_varpomdp.checking.options import CheckOptions, PbviSettings
from pctl_varpomdp.checking.partition import Partition
from pctl_varpomdp.errors import CheckError


@dataclass(frozen=True, eq=False)
class DiscreteOutcome:
    """Bracket of one until probability at b0 with its notes, JSON details and the planner value."""

    bracket: Bracket
    notes: tuple[str, ...]
    details: dict = field(default_factory=dict)
    pbvi_value: float | None = None


def discrete_options(options: CheckOptions | None) -> until.DiscreteOptions:
    """The engine settings a :class:`CheckOptions` asks for (see the module doc)."""
    opts = options or CheckOptions()
    default_points = PbviSettings().belief_points
    budget = until.DEFAULT_BUDGET if opts.pbvi.belief_points == default_points else opts.pbvi.belief_points
    ladder = (opts.unbounded_horizon,) if opts.unbounded_horizon is not None else until.UNBOUNDED_LADDER
    return until.DiscreteOptions(budget=budget, episodes=opts.episodes, delta=1.0 - opts.confidence, ladder=ladder)


def bound_until_discrete(model, part: Partition, horizon: int | None, *, maximize: bool,
                         options: CheckOptions | None = None, rng: np.random.Generator | None = None
                         ) -> DiscreteOutcome:
    """Certified bracket of ``Pmax`` / ``Pmin`` of the until with partition ``part`` from b0,
    over observation-based policies, the initial observation seen first."""
    if not model.is_discrete_pomdp:
        raise CheckError("bound_until_discrete needs a model with discrete observations")
    if model.is_interval:
        raise CheckError("interval models with discrete observations are not supported; check the point "
                         "model (pctl_varpomdp.model.point_model) or drop the intervals")
    eng = discrete_options(options)
    T = model.transition_tensor
    O = model.observations.matrix
    args = (T, O, model.enabled, model.initial_belief, part.yes, part.no)
    try:
        if horizon is None:
            # the engine's own fully observable upper value (deflated iteration on the normalised rows)
            b = until.unbounded_until(*args, maximize=maximize, options=eng, rng=rng)
        else:
            b = until.bounded_until(*args, int(horizon), maximize=maximize, options=eng, rng=rng)
    except ValueError as err:   # the engine's shape / consistency checks: a model the loader let through
        raise CheckError(f"discrete-observation model: {err}") from None
    S, Z = O.shape
    steps = (b.horizon_used or 0) + 2 * max(1, b.horizon_used or 1)
    notes = b.notes
    # the engine normalises rows stored rounded in the file: k steps move a value by at most k times
    # the largest row deviation (bounded U); for unbounded U that is not a bound, so say it
    shift = steps * b.row_deviation if horizon is not None else 0.0
    if b.row_deviation > 1e-15:
        notes = notes + (f"probability rows deviate from 1 by up to {b.row_deviation:.2g} in the file (rounded "
                         "numbers); they were normalised" + (f", the bracket widened by {shift:.2g}"
                                                             if horizon is not None else
                                                             "; the checker widens the bracket for transition rows "
                                                             "as written, observation rows and b0 count as "
                                                             "normalised"),)
    lo, hi = outward(b.lower, b.upper, rounding_error(steps, S * Z + 2) + shift)
    exact_lo = b.exact_policy_bound if maximize else lo
    exact_hi = hi if maximize else b.exact_policy_bound
    statistical = not (b.lower_exact and b.upper_exact)
    bracket = Bracket(lo, hi, b.estimate, lower_exact=b.lower_exact, upper_exact=b.upper_exact,
                      exact_lower=min(exact_lo, hi), exact_upper=max(exact_hi, lo),
                      check_delta=b.delta if statistical else 0.0)
    details = {
        "mdp_value": b.mdp_value, "fib_value": b.fib_value, "sawtooth_value": b.sawtooth_value,
        "plan_value": b.plan_value, "policy_bound": b.policy_value,
        "policy_rate": None if not b.episodes else (b.successes / b.episodes if maximize
                                                    else 1.0 - b.successes / b.episodes),
        "episodes": b.episodes, "successes": b.successes if maximize else b.episodes - b.successes,
        "belief_points": list(b.points), "belief_tree_complete": b.complete, "bounded_horizon": b.horizon_used,
        "engine_partition": b.partition,
    }
    return DiscreteOutcome(bracket, notes, details, b.plan_value)
