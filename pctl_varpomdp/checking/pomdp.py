"""Certified brackets for until probabilities on partially observable models.

:func:`bound_until_pomdp` returns a :class:`~.bracket.Bracket` for ``p_max``
(``maximize``) or ``p_min`` of ``phi1 U<=k phi2`` (``horizon=k``) or
``phi1 U phi2`` (``horizon=None``) from (b0, h0), given the yes/no/maybe
partition, assembled from three sides, each its own function:

* :func:`relaxation_side` (exact, observation-free): the fully observable MDP
  value and QMDP: an upper bound for max, a lower one for min (knowing the
  state can only help);
* :func:`blind_side` (exact): the best blind action sequence, the value of a
  real policy: a lower bound for max, an upper one for min;
* :func:`statistical_side`: the PBVI policy run on the TRUE model in N episodes,
  its Clopper–Pearson limit at confidence 1 - delta (lower for max, upper for min);

and :func:`combine` puts them together.

Unbounded until: for max the statistical/blind side uses the bounded horizon
``unbounded_horizon`` (a bounded value is a lower bound); for min a policy's upper
bound is P(yes by k) + P(still in maybe at k), planned as a minimisation with
terminal value 1 on yes ∪ maybe.  The exact relaxation is the MDP's unbounded value.

Bounded horizons above ``MAX_PLANNING_HORIZON`` (any horizon, up to 10^9 and beyond, at a
cost independent of it): the value is monotone in the horizon (yes and no are absorbing), so
every side is computed for a horizon r <= k whose bound holds for *every* horizon >= r.  r is the
first rung of ``UNBOUNDED_LADDER`` at which the fully observable bounded value at b0 is provably
within ``LADDER_TOLERANCE`` of the unbounded one (the bracket of every horizon past r is then the
same), else ``MAX_PLANNING_HORIZON``.  For max: upper = the unbounded fully observable value (>= the
value at every horizon), lower = a policy's / the blind sequence's P(yes by r); for min: lower = the
fully observable (MDP, QMDP) value at r, upper = a policy's P(yes by r) + P(still undecided at r).

Interval models: the exact sides use robust values (worst case for the side that
must hold for every model), so the bracket holds for every model inside the
intervals.  The policy is simulated on the point estimate (its success rate feeds
``estimate``, its Clopper–Pearson limit is reported as ``policy_bound``, a bound for
the point model only) and, by default (``interval_policy="robust"``), also on the
coupling of every model inside the intervals (:mod:`.robust_policy`): that limit,
``robust_policy_bound``, holds for every model in the set and enters the bracket when
it is tighter than the blind bound.  ``"exclude"`` keeps both out; ``"point"`` puts
the point-model limit in, and the bracket then certifies the point model rather than
the whole set (a note says so).

Defaults (``benchmarks/bench_pbvi.py --modes`` / ``--sweep`` measure them): see
:class:`~.options.CheckOptions`; unbounded U: the first horizon of 10, 20, 40, 80 at
which the fully observable bounded value is within ``LADDER_TOLERANCE`` of the
unbounded one.

``error_bound = k (eps_B + eps_obs / 2)`` is the planner's error relative to the model
it plans on (``error_bound_model`` says which); eps_obs uses a union bound over
stages x points x actions x states at the given delta.  No bound of the bracket
rests on it: it is reported, flagged vacuous when >= 1, and never used as a guarantee.

Every exact side is widened by the a-priori rounding error of its computation
(:func:`~.bracket.rounding_error`), so the bracket contains the exact value.

``ENGINE`` is this module in the engines' interface (:mod:`.engine`): :func:`until_result` (details
:class:`VarDetails`) and :func:`next_result`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pctl_varpomdp.checking import belief as bf
from pctl_varpomdp.checking import beliefset, blind, errorbounds, evaluation, mdp, pbvi
from pctl_varpomdp.checking.bracket import Bracket, at_belief, gamma, outward
from pctl_varpomdp.checking.engine import Details, Engine, EngineResult, count_of, probability
from pctl_varpomdp.checking.notes import DualNote
from pctl_varpomdp.checking.observable import next_error, state_error
from pctl_varpomdp.checking.options import CheckOptions
from pctl_varpomdp.checking.partition import Partition
from pctl_varpomdp.checking.robust_policy import RobustPolicyBound, coupled_policy_bound
from pctl_varpomdp.errors import CheckError
from pctl_varpomdp.model.varpomdp import ObservationModel

MEMORY_LIMIT = 1.5e9  # bytes PBVI may need (dense transitions, per-stage sample whitening)
UNBOUNDED_LADDER = (10, 20, 40, 80)
LADDER_TOLERANCE = 0.005  # bounded value this close to the unbounded one: the ladder stops
MAX_PLANNING_HORIZON = 256  # longer bounded horizons: every side is computed for a prefix
ANY_HORIZON_ITERATIONS = 10_000  # interval-iteration sweeps behind a long horizon's convergence test


# ------------------------------------------------------------------ records
@dataclass(frozen=True)
class Relaxation:
    """Fully observable bound at b0 (upper for max, lower for min): ``value`` the tighter of MDP and QMDP."""

    mdp: float
    qmdp: float | None
    value: float
    other_side: float | None = None  # unbounded U: the interval iteration's other iterate at b0


@dataclass(frozen=True)
class BlindSide:
    """Exact value at b0 of the best blind sequence found (for an unbounded min: 1 - P(no by k))."""

    value: float
    actions: tuple[int, ...]
    exhaustive: bool


@dataclass(frozen=True, eq=False)
class StatisticalSide:
    """The executed PBVI policy: Monte Carlo count, Clopper–Pearson limit, planner error terms."""

    episodes: int
    successes: int
    bound: float            # Clopper–Pearson limit (lower for max, upper for min) at 1 - delta
    in_bracket: bool        # False: a point-model bound kept out of an interval model's bracket
    pbvi_value: float
    eps_B: float
    eps_B_method: str
    eps_B_sampled: float
    eps_obs: float
    error_bound: float
    error_bound_model: str
    policy: pbvi.PbviPolicy | None = None
    robust: RobustPolicyBound | None = None  # interval models: the bound for every model in the set

    @property
    def rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0

    @property
    def bracket_bound(self) -> float | None:
        """The limit that may enter the bracket: the point-model one when ``in_bracket``, else the
        robust one (None: neither)."""
        if self.in_bracket:
            return self.bound
        return None if self.robust is None else self.robust.bound


@dataclass(frozen=True, eq=False)
class PomdpBounds:
    """Bracket of ``p_max`` (maximize) or ``p_min`` from (b0, h0), with the sides it came from.

    ``horizon_used`` is the horizon the blind and statistical sides planned for.
    """

    bracket: Bracket
    maximize: bool
    relaxation: Relaxation
    blind: BlindSide
    statistical: StatisticalSide | None
    horizon_used: int
    mode: str
    notes: tuple[str, ...] = ()


# ------------------------------------------------------------------ helpers
def _nature(model, want: str) -> str:
    return want if model.is_interval else "point"


def _error_model_text(model, mode: str) -> str:
    obs = model.observations
    same_mean = obs.shares_lags and bool(np.all(obs.offsets == obs.offsets[:1]))
    history_free = not np.any(obs.lags)
    if mode == "paper":
        if same_mean:
            return ("true model: all modes share lags and offsets, so the paper's history-free "
                    "surrogate has the true region probabilities")
        return ("surrogate (history-free) model of the paper: regions from zero-mean residuals "
                "N(0, Sigma_s); says nothing about the true model, whose modes differ in lags or offsets")
    if same_mean or history_free:
        return "true model: region probabilities do not depend on the history here"
    return ("history-sharing approximation: region probabilities come from the true predictive at each "
            "point's own history, but alpha vectors are shared across histories, an error eps_B does not "
            "cover; not a bound with respect to the true model")


def _converged_horizon(model, part, maximize: bool, nature: str, target: float) -> int | None:
    """First rung of ``UNBOUNDED_LADDER`` whose fully observable bounded value at b0 is within
    ``LADDER_TOLERANCE`` of ``target`` (the unbounded value), None if none is."""
    # one value iteration to the last rung; row k is the k-step value
    at_b0 = mdp.bounded_until_sequence(model, part, UNBOUNDED_LADDER[-1], maximize=maximize, nature=nature) \
        @ model.initial_belief
    return next((k for k in UNBOUNDED_LADDER if abs(target - float(at_b0[k])) <= LADDER_TOLERANCE), None)


def _adaptive_horizon(model, part, maximize: bool, nature: str, target: float) -> int:
    return _converged_horizon(model, part, maximize, nature, target) or UNBOUNDED_LADDER[-1]


def _long_horizon(model, part, k: int, maximize: bool) -> tuple[int, Relaxation, str]:
    """A bounded horizon ``k`` > MAX_PLANNING_HORIZON: (prefix r, a fully observable bound valid for
    every horizon >= r, the note saying how r was chosen), at a cost independent of ``k``.

    Max: the unbounded value bounds every horizon from above.  Min: the r-step value bounds every
    longer horizon from below.  r: where the bounded value has provably converged (it lies between
    the r-step value and the unbounded upper iterate, within LADDER_TOLERANCE), else the planner's limit.
    """
    nature = _nature(model, "max" if maximize else "min")
    unbounded = relaxation_side(model, part, None, maximize=True, max_iterations=ANY_HORIZON_ITERATIONS) \
        if maximize else None
    if maximize:
        upper = unbounded.value
    else:  # the unbounded minimum's upper iterate: only the convergence test uses it
        r = mdp.unbounded_until(model, part, maximize=False, nature=nature, max_iterations=ANY_HORIZON_ITERATIONS)
        upper = float(model.initial_belief @ r.upper)
    rung = _converged_horizon(model, part, maximize, nature, upper)
    if rung is not None:
        why = (f"the fully observable value has converged by {rung} steps (within {LADDER_TOLERANCE} of "
               "the unbounded one at b0)")
    else:
        rung = MAX_PLANNING_HORIZON
        why = (f"the fully observable value had not converged by {UNBOUNDED_LADDER[-1]} steps, so the "
               f"planner's limit {rung} is used")
    if maximize:
        # also an upper bound for every horizon >= rung: the best probability of not being in no
        # after rung steps (no is absorbing); tighter where the interval iteration stopped early
        # (interval models: nature minimises reaching no, so the bound holds for every model of the set)
        swapped = Partition(yes=part.no, no=part.yes, maybe=part.maybe)
        into_no = mdp.bounded_until_values(model, swapped, rung, maximize=False, nature=_nature(model, "min"))
        err = state_error(model, rung) + gamma(model.num_states + 1)
        survive = min(_sound(1.0 - float(model.initial_belief @ into_no), err, upward=True), 1.0)
        relax = dataclasses.replace(unbounded, value=min(unbounded.value, survive))
    else:
        relax = relaxation_side(model, part, rung, maximize=False)
    if maximize:
        sides = ("upper: the smaller of the unbounded fully observable value and the best probability of "
                 f"not having failed after {rung} steps; lower: a policy's / the blind sequence's "
                 f"P(yes within {rung} steps)")
        negated = ("lower: the larger of 1 - the until's unbounded fully observable value and the least "
                   f"probability over policies of being in the until's no-states after {rung} steps; upper: a "
                   f"policy's / the blind sequence's P(no yes-state of the until within {rung} steps)")
    else:
        sides = (f"lower: the fully observable value for {rung} steps; upper: a policy's / the blind "
                 f"sequence's P(yes within {rung} steps) + P(still undecided after {rung} steps)")
        negated = (f"upper: 1 - the until's fully observable value for {rung} steps; lower: a policy's / the "
                   f"blind sequence's P(in the until's no-states after {rung} steps)")
    head = f"horizon {k}: {why}; every side is computed for {rung} steps in a form that bounds every horizon >= {rung}"
    note = DualNote(f"{head} (the value only grows with the horizon), so any such horizon gets this bracket ({sides})",
                    negated=f"{head} (the value, 1 - the until's, only shrinks with the horizon), so any such "
                            f"horizon gets this bracket ({negated})")
    return rung, relax, note


def _pbvi_memory(model, options: CheckOptions, horizon: int) -> float:
    """Rough peak bytes of PBVI: dense (A, S, S) tensors, the (S, S, L, n) sample whitening and
    the belief-set simulation's record of (4 M) beliefs and histories at every depth."""
    s, a = model.num_states, model.num_actions
    n, r = model.observations.dim, model.observations.order
    settings = options.pbvi
    recorded = (horizon + 1) * max(4 * settings.belief_points, 64) * (s + r * n)
    return 8.0 * (3 * a * s * s + 2 * s * s * settings.samples * max(n, 4) + recorded)


def _sound(value: float, error: float, upward: bool) -> float:
    lo, hi = outward(value, value, error)
    return hi if upward else lo


# ------------------------------------------------------------------ the three sides
def relaxation_side(model, part: Partition, horizon: int | None, *, maximize: bool,
                    max_iterations: int = 100_000) -> Relaxation:
    """Fully observable (exact) bound at b0: upper for max, lower for min, rounded outward.

    ``max_iterations``: sweeps of the unbounded interval iteration (its iterates are sound at every sweep)."""
    b0 = np.asarray(model.initial_belief, dtype=float)
    nature = _nature(model, "max" if maximize else "min")
    if horizon is None:
        r = mdp.unbounded_until(model, part, maximize=maximize, nature=nature, max_iterations=max_iterations)
        lo, hi = at_belief(b0, r.lower, r.upper, part.yes, part.no, r.error)
        bound = hi if maximize else lo
        return Relaxation(bound, None, bound, other_side=float(b0 @ (r.lower if maximize else r.upper)))
    k = int(horizon)
    # the MDP value and QMDP's first-action values from one value iteration
    r = mdp.bounded_until_bracket(model, part, k, maximize=maximize, nature=nature, with_q=True)
    lo, hi = at_belief(b0, r.lower, r.upper, part.yes, part.no, r.error)
    mdp_bound = hi if maximize else lo
    if r.q is None:  # k > the step budget (not for k <= MAX_PLANNING_HORIZON): QMDP would need k steps again
        return Relaxation(mdp_bound, None, mdp_bound)
    q = r.q @ b0
    qmdp = _sound(float(q.max() if maximize else q.min()), r.error + gamma(model.num_states + 1), upward=maximize)
    return Relaxation(mdp_bound, qmdp, min(mdp_bound, qmdp) if maximize else max(mdp_bound, qmdp))


def blind_side(model, part: Partition, k: int, *, maximize: bool, prefix: bool,
               beam_width: int | None = None, exhaustive: bool = True) -> BlindSide:
    """Best blind sequence for ``k`` steps (exact): lower bound for max, upper for min, rounded outward."""
    if prefix and not maximize:
        # upper bound on p_min: 1 - P(reach no within k), best sequence maximises P(no by k)
        swapped = Partition(yes=part.no, no=part.yes, maybe=part.maybe)
        res = blind.best_blind_sequence(model, swapped, k, maximize=True, nature=_nature(model, "min"),
                                        beam_width=beam_width, exhaustive=exhaustive)
        value = 1.0 - res.value
    else:
        res = blind.best_blind_sequence(model, part, k, maximize=maximize,
                                        nature=_nature(model, "min" if maximize else "max"), beam_width=beam_width,
                                        exhaustive=exhaustive)
        value = res.value
    support = np.asarray(model.initial_belief) > 0
    if part.yes[support].all() or part.no[support].all():
        value = float(part.yes[support].all())  # decided by the graph: exactly 1 / 0, no rounding
    else:
        value = _sound(float(value), res.error + gamma(model.num_states + 1), upward=not maximize)
    return BlindSide(value, tuple(int(a) for a in res.actions), bool(res.exhaustive))


def statistical_side(model, part: Partition, k: int, *, maximize: bool, prefix: bool, options: CheckOptions,
                     rng: np.random.Generator) -> StatisticalSide:
    """Plan with PBVI for ``k`` stages and run the policy on the true (point) model.

    ``rng`` is split into independent planning, evaluation and eps_B-probe streams.
    """
    plan_rng, eval_rng, probe_rng = rng.spawn(3)
    robust_rng = rng.spawn(1)[0]  # the fourth child: independent of planning and of the point-model run
    settings = options.pbvi
    b0 = np.asarray(model.initial_belief, dtype=float)
    trans = bf.absorbing_transitions(model.transition_tensor, part.yes | part.no)
    terminal = part.yes | part.maybe if (prefix and not maximize) else part.yes
    obs = model.observations
    user = None if settings.user_beliefs is None else np.asarray(settings.user_beliefs, dtype=float)
    if user is not None and user.shape[1] != model.num_states:
        raise CheckError(f"user_beliefs must be an (M, {model.num_states}) array of probability rows "
                         f"(one belief per row, summing to 1), got shape {user.shape}")
    stage_points = beliefset.build_stage_points(
        plan_rng, trans, obs, b0, model.initial_history, k, settings.belief_points, mode=settings.mode,
        sources=settings.belief_sources, user_beliefs=user)
    result = pbvi.plan(trans, obs, terminal.astype(float), stage_points, settings.samples, mode=settings.mode,
                       maximize=maximize, rng=plan_rng, progress=options.progress,
                       block_bytes=settings.block_bytes, state_names=model.states, action_names=model.actions)
    policy = result.policy
    ev = evaluation.evaluate_policy(eval_rng, trans, obs, b0, model.initial_history, policy, terminal,
                                    episodes=options.episodes, delta=options.delta, progress=options.progress)
    distinct = {id(p): p for p in stage_points}.values()
    budget = int(errorbounds.DEFAULT_GRID_POINTS / max(1, len(distinct)))
    eps_b, eps_method = max((errorbounds.eps_b_upper(p.beliefs, max_grid_points=budget) for p in distinct),
                            key=lambda x: x[0])
    eps_b_sampled = max(errorbounds.eps_b_sampled(p.beliefs, probe_rng, samples=2048) for p in distinct)
    point_count = max(p.beliefs.shape[0] for p in stage_points)
    union = k * point_count * model.num_actions * model.num_states
    eps_o = errorbounds.eps_obs(result.max_regions, settings.samples, options.delta / union)
    # the Clopper-Pearson quantile is computed to about 1e-15; round it outward by a few ulps
    bound = _sound(ev.lower if maximize else ev.upper, 8 * 2.0 ** -53, upward=not maximize)
    in_bracket = not model.is_interval or options.interval_policy == "point"
    robust = None
    if model.is_interval and options.interval_policy == "robust":
        lower = np.stack([m.toarray() for m in model.transitions_lower])
        rb = coupled_policy_bound(robust_rng, lower, trans, obs, b0, model.initial_history, policy, terminal,
                                  part.yes | part.no, maximize=maximize, episodes=options.episodes,
                                  delta=options.delta, progress=options.progress)
        robust = dataclasses.replace(rb, bound=_sound(rb.bound, 8 * 2.0 ** -53, upward=not maximize))
    return StatisticalSide(ev.episodes, ev.successes, bound, in_bracket, float(policy.value(b0)), float(eps_b),
                           eps_method, float(eps_b_sampled), float(eps_o), float(k * (eps_b + eps_o / 2.0)),
                           _error_model_text(model, settings.mode), policy, robust)


def combine(relax: Relaxation, blind_: BlindSide, stat: StatisticalSide | None, *, maximize: bool,
            delta: float) -> tuple[Bracket, tuple[str, ...]]:
    """The bracket from the three sides (for ``p_max``; mirrored for ``p_min``) and its notes."""
    notes: list[str] = []
    exact_inner, outer = blind_.value, relax.value  # inner: a real policy's value; outer: the relaxation
    if maximize and exact_inner > outer or not maximize and exact_inner < outer:
        exact_inner = outer  # two exact bounds of one value, crossed only by rounding
    inner, inner_exact = exact_inner, True
    candidate = None if stat is None else stat.bracket_bound
    if candidate is not None:
        tighter = candidate > inner if maximize else candidate < inner
        crosses = candidate > outer if maximize else candidate < outer
        if crosses:
            # only the statistical side can cross an exact one (probability <= delta); never an empty bracket
            notes.append(f"statistical bound {candidate:.6g} crossed the exact bound; replaced by the exact one")
        elif tighter:
            inner, inner_exact = candidate, False
    candidates = [v for v in (blind_.value, None if stat is None else stat.rate) if v is not None]
    best = max(candidates) if maximize else min(candidates)
    if maximize:
        br = Bracket(inner, outer, best, lower_exact=inner_exact, upper_exact=True, exact_lower=exact_inner,
                     check_delta=0.0 if inner_exact else delta)
    else:
        br = Bracket(outer, inner, best, lower_exact=True, upper_exact=inner_exact, exact_upper=exact_inner,
                     check_delta=0.0 if inner_exact else delta)
    return br, tuple(notes)


# ------------------------------------------------------------------ entry point
def bound_until_pomdp(model, part: Partition, horizon: int | None, *, maximize: bool,
                      options: CheckOptions | None = None, rng: np.random.Generator | None = None,
                      ) -> PomdpBounds:
    """Certified bracket of the until probability from (b0, h0); see the module doc."""
    opts = options or CheckOptions()
    if model.observations is None:
        raise CheckError("bound_until_pomdp needs a partially observable model (this one has no observations)")
    if horizon is not None and (int(horizon) != horizon or horizon < 0):
        raise CheckError(f"horizon must be a non-negative integer or None, got {horizon!r}")
    rng = rng if rng is not None else np.random.default_rng(opts.seed)
    notes: list[str] = []
    long = horizon is not None and int(horizon) > MAX_PLANNING_HORIZON
    if long:
        k, relax, note = _long_horizon(model, part, int(horizon), maximize)
        notes.append(note)
    elif horizon is None:
        relax = relaxation_side(model, part, None, maximize=maximize)
        k = opts.unbounded_horizon or _adaptive_horizon(model, part, maximize,
                                                        _nature(model, "max" if maximize else "min"),
                                                        relax.other_side)
        notes.append(f"unbounded U: the policy/blind side uses horizon {k}"
                     + ("" if maximize else " (value P(yes by k) + P(still undecided at k))")
                     + "; the fully observable side is the unbounded MDP value")
    else:
        k = int(horizon)
        relax = relaxation_side(model, part, k, maximize=maximize)
    # a prefix's P(yes by k) bounds every longer horizon from below (yes is absorbing) and its
    # P(not in no at k) from above (no is absorbing)
    prefix = horizon is None or long
    blind_ = blind_side(model, part, k, maximize=maximize, prefix=prefix, beam_width=opts.beam_width,
                        exhaustive=opts.blind_exhaustive)
    if not blind_.exhaustive:
        notes.append("blind bound from a beam search (not exhaustive): still the exact value of a real sequence")

    stat = None
    gap = (relax.value - blind_.value) if maximize else (blind_.value - relax.value)
    need = _pbvi_memory(model, opts, k)
    if k == 0 or gap <= 1e-12:
        notes.append("exact bounds coincide; PBVI not run")
    elif opts.exact_only:
        notes.append("exact sides only (exact_only): PBVI not run")
    elif need > MEMORY_LIMIT:
        notes.append(f"PBVI not run: it would need about {need / 1e9:.1f} GB for {model.num_states} states and "
                     f"{opts.pbvi.samples} samples per state and {opts.pbvi.belief_points} belief points over "
                     f"{k} stages (limit {MEMORY_LIMIT / 1e9:.1f} GB); the bracket uses the exact bounds only "
                     "(try fewer samples or belief points)")
    else:
        stat = statistical_side(model, part, k, maximize=maximize, prefix=prefix, options=opts, rng=rng)
        if model.is_interval:
            if stat.in_bracket:
                notes.append("interval model: the policy was simulated on the point estimate; its "
                             "Clopper-Pearson limit is in the bracket, which therefore certifies the point "
                             "model only, not every model inside the intervals")
            elif stat.robust is not None:
                better = stat.robust.bound > blind_.value if maximize else stat.robust.bound < blind_.value
                notes.append(f"interval model: the policy's Clopper-Pearson limit on the point estimate, "
                             f"{stat.bound:.6g}, holds for that model only; on the coupling of every model inside "
                             f"the intervals (their common lower mass, any other step counted against it) its "
                             f"limit is {stat.robust.bound:.6g}, "
                             + ("tighter than the blind bound, so it is in the bracket" if better else
                                f"not tighter than the blind bound {blind_.value:.6g}"))
            else:
                notes.append(f"interval model: the policy was simulated on the point estimate; its "
                             f"Clopper-Pearson limit {stat.bound:.6g} holds for that model only and is kept out "
                             f"of the bracket, which holds for every model inside the intervals")
    bracket, more = combine(relax, blind_, stat, maximize=maximize, delta=opts.delta)
    return PomdpBounds(bracket, maximize, relax, blind_, stat, k, opts.pbvi.mode, tuple(notes) + more)


@dataclass(frozen=True)
class VarDetails(Details):
    """JSON details of one bracket of the VAR engine; keys independent of the direction (max / min)."""

    mdp_value: float | None = probability()
    qmdp_value: float | None = probability()
    blind_value: float | None = probability()
    blind_actions: tuple[str, ...] = ()
    mode: str = "history"
    episodes: int = 0
    successes: int = count_of("episodes")
    policy_rate: float | None = probability()
    policy_bound: float | None = probability()
    eps_B_sampled: float | None = None
    eps_obs: float | None = None
    error_bound_model: str | None = None
    error_bound_vacuous: bool | None = None
    robust_policy_bound: float | None = probability()
    robust_policy_estimate: float | None = probability()
    robust_policy_scale: float | None = None
    bounded_horizon: int | None = None

    @staticmethod
    def of(bounds: PomdpBounds, model) -> "VarDetails":
        stat = bounds.statistical
        base = dict(mdp_value=bounds.relaxation.mdp, qmdp_value=bounds.relaxation.qmdp, blind_value=bounds.blind.value,
                    blind_actions=tuple(model.actions[a] for a in bounds.blind.actions), mode=bounds.mode,
                    bounded_horizon=bounds.horizon_used)
        if stat is None:
            return VarDetails(**base)
        robust = {}
        if stat.robust is not None:
            # estimate: unbiased for the coupled probability (for max: of success, for min: of failure)
            robust = dict(robust_policy_bound=stat.robust.bound, robust_policy_scale=stat.robust.scale,
                          robust_policy_estimate=stat.robust.mean if bounds.maximize else 1.0 - stat.robust.mean)
        return VarDetails(**base, **robust, episodes=stat.episodes, successes=stat.successes, policy_rate=stat.rate,
                          policy_bound=stat.bound, eps_B_sampled=stat.eps_B_sampled, eps_obs=stat.eps_obs,
                          error_bound_model=stat.error_bound_model, error_bound_vacuous=stat.error_bound >= 1.0)


def until_result(model, part: Partition, horizon: int | None, *, maximize: bool, options: CheckOptions,
                 rng: np.random.Generator) -> EngineResult:
    """:func:`bound_until_pomdp` as the engine interface's result (:mod:`.engine`)."""
    b = bound_until_pomdp(model, part, horizon, maximize=maximize, options=options, rng=rng)
    stat = b.statistical
    return EngineResult(b.bracket, "pomdp-bounds", b.notes, VarDetails.of(b, model),
                        eps_B=None if stat is None else stat.eps_B,
                        error_bound=None if stat is None else stat.error_bound,
                        pbvi_value=None if stat is None else stat.pbvi_value,
                        policy=None if stat is None else stat.policy)


def next_result(model, b0: np.ndarray, sat: np.ndarray, *, maximize: bool) -> EngineResult:
    """X on a VAR POMDP: the first action is chosen from b0 alone, so the value is max_a b0 · T_a 1_Sat
    (interval models: between the worst and the best model of the set)."""
    nat_lo, nat_hi = ("min", "max") if model.is_interval else ("point", "point")
    value = {}
    for n in {nat_lo, nat_hi, "point"}:  # one evaluation per distinct nature
        q = b0 @ mdp.next_values(model, sat, maximize=maximize, nature=n).T
        value[n] = float(q.max() if maximize else q.min())
    support = b0 > 0
    point = int(support.sum()) == 1 and float(b0[support][0]) == 1.0
    lo, hi = outward(min(value[nat_lo], value[nat_hi]), max(value[nat_lo], value[nat_hi]),
                     next_error(model, sat) + (0.0 if point else gamma(int(support.sum()) + 1)))
    return EngineResult(Bracket(lo, hi, value["point"]), "next-exact",
                        ("X on a partially observable model: the first action is chosen from b0 alone",))


ENGINE = Engine("pomdp-bounds", ObservationModel, until_result, next_result)

__all__ = ["bound_until_pomdp", "PomdpBounds", "Relaxation", "BlindSide", "StatisticalSide", "combine",
           "relaxation_side", "blind_side", "statistical_side", "VarDetails", "until_result", "next_result", "ENGINE"]
