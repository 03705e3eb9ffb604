"""Certified brackets for until probabilities on partially observable models (DESIGN §5).

:func:`bound_until_pomdp` returns ``[lower, upper]`` for ``p_max`` (``maximize``) or
``p_min`` of ``phi1 U<=k phi2`` (``horizon=k``) or ``phi1 U phi2`` (``horizon=None``)
from (b0, h0), given the yes/no/maybe partition:

* exact sides, observation-free: the fully observable MDP value and QMDP (upper for
  max, lower for min), the best blind sequence (lower for max, upper for min);
* statistical side: the PBVI policy run on the TRUE model in N episodes, its
  Clopper–Pearson limit at confidence 1 - delta (lower for max, upper for min).

Unbounded until: for max the statistical/blind side uses the bounded horizon
``unbounded_horizon`` (a bounded value is a lower bound); for min a policy's upper
bound is P(yes by k) + P(still in maybe at k), planned as a minimisation with
terminal value 1 on yes ∪ maybe.  The exact side is the MDP's unbounded value.

Bounded horizons above ``MAX_PLANNING_HORIZON``: the policy/blind side plans for that
prefix (a prefix's P(yes) is a lower bound, its P(not in no) an upper one); the fully
observable side keeps the full horizon.

Interval models: the exact sides use robust values (worst case for the side that
must hold for every model), so by default (``interval_policy="exclude"``) the bracket
holds for every model inside the intervals (DESIGN §5).  The policy is still simulated
on the point estimate: its success rate feeds ``estimate`` and its Clopper–Pearson
limit is reported as ``policy_bound`` (a bound for the point model only).
``interval_policy="point"`` puts that limit into the bracket, which then certifies
the point model rather than the whole set (a note says so).

Defaults (``benchmarks/bench_pbvi.py --modes`` / ``--sweep`` measure them): mode
``history`` (its certified lower bounds were never below the paper mode's beyond
Monte Carlo noise and far above on history-dependent models, e.g. 0.656 vs 0.4995
on DESIGN §4's AR(1) example from history 0); 64 belief points per stage and 200
samples per state (lower bounds flat in M = 16..128 and L = 50..400 on the test
models); 10^4 episodes (Clopper–Pearson margin about 0.01 at delta = 0.01);
unbounded U: the first horizon of 10, 20, 40, 80 at which the fully observable
bounded value is within 0.005 of the unbounded one.

``error_bound = k (eps_B + eps_obs / 2)`` is the planner's error relative to the model
it plans on (``error_bound_model`` says which); eps_obs uses a union bound over
stages x points x actions x states at the given delta.  No bound of the bracket
rests on it: it is reported, flagged vacuous when >= 1, and never used as a guarantee.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from pctl_varpomdp.checking import belief as bf
from pctl_varpomdp.checking import beliefset, blind, errorbounds, evaluation, mdp, pbvi
from pctl_varpomdp.checking.partition import Partition
from pctl_varpomdp.errors import CheckError

DEFAULT_MODE = "history"
DEFAULT_BELIEF_POINTS = 64
DEFAULT_SAMPLES = 200
DEFAULT_EPISODES = 10_000
DEFAULT_DELTA = 0.01
MEMORY_LIMIT = 1.5e9  # bytes PBVI may need (dense transitions, per-stage sample whitening)
UNBOUNDED_LADDER = (10, 20, 40, 80)
UNBOUNDED_TOLERANCE = 0.005
MAX_PLANNING_HORIZON = 256  # longer bounded horizons: the policy/blind side plans for a prefix

Progress = Callable[[str], None]
"""``progress(message)``: "PBVI (history mode): stage t of k", "policy evaluation: i of N episodes"."""


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise CheckError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class PomdpOptions:
    """Planner and certification settings; ``None`` fields take the module defaults.

    ``belief_points`` per stage, ``samples`` L per state and stage, ``episodes`` N of
    the Monte Carlo evaluation, ``delta`` the failure probability of the statistical
    bound, ``unbounded_horizon`` the bounded horizon used for unbounded U (None:
    adaptive, the first of 10, 20, 40, 80 at which the fully observable bounded value
    is within 0.005 of the unbounded one), ``belief_sources`` (see
    :mod:`.beliefset`), ``user_beliefs`` (M', S) extra points, ``interval_policy``
    ("point" | "exclude"), ``progress`` callback.
    """

    mode: str | None = None
    belief_points: int | None = None
    samples: int | None = None
    episodes: int | None = None
    delta: float | None = None
    unbounded_horizon: int | None = None
    belief_sources: tuple[str, ...] = beliefset.DEFAULT_SOURCES
    user_beliefs: np.ndarray | None = None
    interval_policy: str = "exclude"
    progress: Progress | None = field(default=None, compare=False)
    block_bytes: int = pbvi.DEFAULT_BLOCK_BYTES

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        mode = DEFAULT_MODE if self.mode is None else self.mode
        if mode not in pbvi.MODES:
            raise CheckError(f"mode must be 'paper' or 'history', got {mode!r}")
        set_("mode", mode)
        set_("belief_points", _positive_int("belief_points", DEFAULT_BELIEF_POINTS if self.belief_points is None
                                            else self.belief_points))
        set_("samples", _positive_int("samples", DEFAULT_SAMPLES if self.samples is None else self.samples))
        set_("episodes", _positive_int("episodes", DEFAULT_EPISODES if self.episodes is None else self.episodes))
        delta = DEFAULT_DELTA if self.delta is None else float(self.delta)
        if not 0.0 < delta < 1.0:
            raise CheckError(f"delta must lie strictly between 0 and 1 (confidence = 1 - delta), got {delta!r}")
        set_("delta", delta)
        if self.unbounded_horizon is not None:
            set_("unbounded_horizon", _positive_int("unbounded_horizon", self.unbounded_horizon))
        bad = [s for s in self.belief_sources if s not in beliefset.SOURCES]
        if bad:
            raise CheckError(f"belief_sources: unknown source(s) {bad}; choose from {beliefset.SOURCES}")
        if self.interval_policy not in ("point", "exclude"):
            raise CheckError(f"interval_policy must be 'point' or 'exclude', got {self.interval_policy!r}")


@dataclass(frozen=True, eq=False)
class PomdpBounds:
    """Bracket of ``p_max`` (maximize) or ``p_min`` from (b0, h0), with its ingredients.

    ``mdp_upper`` / ``qmdp_upper`` are the fully observable bounds (upper for max,
    lower for min; ``qmdp_upper`` None for unbounded U).  ``blind_value`` is the
    exact value of ``blind_actions`` (for unbounded min: P(not reaching no by k)).
    ``pbvi_value`` is the planner's own value, not a bound.  ``lower_exact`` /
    ``upper_exact`` say whether that side is exact (deterministic) rather than
    statistical (confidence 1 - delta).
    """

    lower: float
    upper: float
    estimate: float
    lower_exact: bool
    upper_exact: bool
    delta: float
    eps_B: float | None
    eps_B_sampled: float | None
    eps_obs: float | None
    error_bound: float | None
    error_bound_model: str | None
    error_bound_vacuous: bool | None
    pbvi_value: float | None
    episodes: int
    successes: int
    blind_value: float | None
    blind_actions: tuple[int, ...]
    mdp_upper: float
    qmdp_upper: float | None
    policy: pbvi.PbviPolicy | None
    notes: tuple[str, ...] = ()
    mode: str = DEFAULT_MODE
    horizon_used: int | None = None
    belief_points: int = 0
    samples: int = 0
    eps_B_method: str = ""
    policy_rate: float | None = None
    policy_bound: float | None = None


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


def _adaptive_horizon(model, part, maximize: bool, nature: str, target: float) -> int:
    b0 = model.initial_belief
    for k in UNBOUNDED_LADDER:
        v = float(b0 @ mdp.bounded_until_values(model, part, k, maximize=maximize, nature=nature))
        if abs(target - v) <= UNBOUNDED_TOLERANCE:
            return k
    return UNBOUNDED_LADDER[-1]


def _pbvi_memory(model, opts: PomdpOptions, horizon: int) -> float:
    """Rough peak bytes of PBVI: dense (A, S, S) tensors, the (S, S, L, n) sample whitening and
    the belief-set simulation's record of (4 M) beliefs and histories at every depth."""
    s, a = model.num_states, model.num_actions
    n, r = model.observations.dim, model.observations.order
    recorded = (horizon + 1) * max(4 * opts.belief_points, 64) * (s + r * n)
    return 8.0 * (3 * a * s * s + 2 * s * s * opts.samples * max(n, 4) + recorded)


def bound_until_pomdp(model, part: Partition, horizon: int | None, *, maximize: bool,
                      options: PomdpOptions | None = None, rng: np.random.Generator | None = None,
                      ) -> PomdpBounds:
    """Certified ``[lower, upper]`` of the until probability from (b0, h0); see the module doc."""
    opts = options or PomdpOptions()
    if model.observations is None:
        raise CheckError("bound_until_pomdp needs a partially observable model (this one has no observations)")
    if horizon is not None and (int(horizon) != horizon or horizon < 0):
        raise CheckError(f"horizon must be a non-negative integer or None, got {horizon!r}")
    if opts.user_beliefs is not None:
        ub = np.asarray(opts.user_beliefs, dtype=float)
        if (ub.ndim != 2 or ub.shape[1] != model.num_states or not np.all(np.isfinite(ub)) or (ub < 0).any()
                or not np.allclose(ub.sum(axis=1), 1.0, atol=1e-9)):
            raise CheckError(f"user_beliefs must be an (M, {model.num_states}) array of probability rows "
                             f"(one belief per row, summing to 1), got shape {ub.shape}")
    rng = rng if rng is not None else np.random.default_rng(0)
    plan_rng, eval_rng, probe_rng = rng.spawn(3)
    b0 = np.asarray(model.initial_belief, dtype=float)
    notes: list[str] = []
    unbounded = horizon is None
    # exact fully observable side: upper for max (nature "max"), lower for min (nature "min")
    fo_nature = _nature(model, "max" if maximize else "min")
    # exact blind side: lower for max (nature "min"), upper for min (nature "max")
    bl_nature = _nature(model, "min" if maximize else "max")

    if unbounded:
        lo_vec, up_vec = mdp.unbounded_until_values(model, part, maximize=maximize, nature=fo_nature)
        mdp_bound = float(b0 @ (up_vec if maximize else lo_vec))
        qmdp_bound = None
        fo_exact = mdp_bound
        k = opts.unbounded_horizon or _adaptive_horizon(model, part, maximize, fo_nature,
                                                        float(b0 @ (lo_vec if maximize else up_vec)))
        notes.append(f"unbounded U: the policy/blind side uses horizon {k}"
                     + ("" if maximize else " (value P(yes by k) + P(still undecided at k))")
                     + "; the fully observable side is the unbounded MDP value")
    else:
        k = int(horizon)
        lo_vec, up_vec, cut = mdp.bounded_until_bracket(model, part, k, maximize=maximize, nature=fo_nature)
        mdp_bound = float(b0 @ (up_vec if maximize else lo_vec))
        if cut:  # QMDP would need the same k steps again
            qmdp_bound = None
            fo_exact = mdp_bound
            notes.append(f"horizon {k} is beyond the value-iteration budget of {mdp.step_budget(model)} steps: "
                         "the fully observable bound is that of the truncated iteration (sound, not tight)")
        else:
            q = mdp.bounded_until_q(model, part, k, maximize=maximize, nature=fo_nature) @ b0
            qmdp_bound = float(q.max() if maximize else q.min())
            fo_exact = min(mdp_bound, qmdp_bound) if maximize else max(mdp_bound, qmdp_bound)
        if k > MAX_PLANNING_HORIZON:
            # Blind search, belief sets and PBVI are linear in k (and the beam stores k value
            # vectors): plan for a prefix instead.  A prefix's P(yes by k') is a lower bound for
            # k (yes is absorbing) and P(not in no at k') an upper one (no is absorbing).
            notes.append(f"horizon {k} is longer than the planner's limit {MAX_PLANNING_HORIZON}: the "
                         f"policy/blind side plans for the first {MAX_PLANNING_HORIZON} steps"
                         + ("" if maximize else " (value P(yes by then) + P(still undecided then))")
                         + f"; the fully observable side is exact for {k} steps")
            k = MAX_PLANNING_HORIZON
    prefix = unbounded or int(horizon) > MAX_PLANNING_HORIZON

    # blind sequence (exact value of a real policy)
    if prefix and not maximize:
        # upper bound on p_min: 1 - P(reach no within k), best sequence maximises P(no by k)
        swapped = Partition(yes=part.no, no=part.yes, maybe=part.maybe)
        res = blind.best_blind_sequence(model, swapped, k, maximize=True, nature=_nature(model, "min"))
        blind_value, blind_actions = 1.0 - res.value, res.actions
    else:
        res = blind.best_blind_sequence(model, part, k, maximize=maximize, nature=bl_nature)
        blind_value, blind_actions = res.value, res.actions
    if not res.exhaustive:
        notes.append("blind bound from a beam search (not exhaustive): still the exact value of a real sequence")

    policy = None
    pbvi_value = eps_b = eps_b_sampled = eps_o = err = None
    err_model = None
    vacuous = None
    eps_method = ""
    episodes = successes = 0
    rate = stat_bound = point_model_bound = None
    exact_gap = (fo_exact - blind_value) if maximize else (blind_value - fo_exact)
    need = _pbvi_memory(model, opts, k)
    if k == 0 or exact_gap <= 1e-12:
        notes.append("exact bounds coincide; PBVI not run")
    elif need > MEMORY_LIMIT:
        notes.append(f"PBVI not run: it would need about {need / 1e9:.1f} GB for {model.num_states} states and "
                     f"{opts.samples} samples per state and {opts.belief_points} belief points over {k} stages "
                     f"(limit {MEMORY_LIMIT / 1e9:.1f} GB); the bracket uses the exact bounds only "
                     "(try fewer samples or belief points)")
    else:
        absorbing = part.yes | part.no
        trans = bf.absorbing_transitions(model.transition_tensor, absorbing)
        terminal = part.yes | part.maybe if (prefix and not maximize) else part.yes
        obs = model.observations
        stage_points = beliefset.build_stage_points(
            plan_rng, trans, obs, b0, model.initial_history, k, opts.belief_points, mode=opts.mode,
            sources=opts.belief_sources, user_beliefs=opts.user_beliefs)
        result = pbvi.plan(trans, obs, terminal.astype(float), stage_points, opts.samples, mode=opts.mode,
                           maximize=maximize, rng=plan_rng, progress=opts.progress,
                           block_bytes=opts.block_bytes, state_names=model.states,
                           action_names=model.actions)
        policy = result.policy
        pbvi_value = policy.value(b0)
        ev = evaluation.evaluate_policy(eval_rng, trans, obs, b0, model.initial_history, policy, terminal,
                                        episodes=opts.episodes, delta=opts.delta, progress=opts.progress)
        episodes, successes = ev.episodes, ev.successes
        rate = ev.rate
        stat_bound = ev.lower if maximize else ev.upper
        # error terms of the planner
        distinct = {id(p): p for p in stage_points}.values()
        budget = int(errorbounds.DEFAULT_GRID_POINTS / max(1, len(distinct)))
        uppers = [errorbounds.eps_b_upper(p.beliefs, max_grid_points=budget) for p in distinct]
        eps_b, eps_method = max(uppers, key=lambda x: x[0])
        eps_b_sampled = max(errorbounds.eps_b_sampled(p.beliefs, probe_rng, samples=2048) for p in distinct)
        point_count = max(p.beliefs.shape[0] for p in stage_points)
        union = k * point_count * model.num_actions * model.num_states
        eps_o = errorbounds.eps_obs(result.max_regions, opts.samples, opts.delta / union)
        err = k * (eps_b + eps_o / 2.0)
        err_model = _error_model_text(model, opts.mode)
        vacuous = err >= 1.0
        point_model_bound = stat_bound
        if model.is_interval:
            if opts.interval_policy == "exclude":
                notes.append(f"interval model: the policy was simulated on the point estimate; its "
                             f"Clopper-Pearson limit {stat_bound:.6g} holds for that model only and is kept out "
                             f"of the bracket, which holds for every model inside the intervals")
                stat_bound = None
            else:
                notes.append("interval model: the policy was simulated on the point estimate; its "
                             "Clopper-Pearson limit is in the bracket, which therefore certifies the point "
                             "model only, not every model inside the intervals")

    if maximize:
        lower_candidates = [(blind_value, True)] + ([(stat_bound, False)] if stat_bound is not None else [])
        lower, lower_exact = max(lower_candidates, key=lambda x: (x[0], x[1]))
        upper, upper_exact = fo_exact, True
        best = max(v for v in (blind_value, rate) if v is not None)
    else:
        upper_candidates = [(blind_value, True)] + ([(stat_bound, False)] if stat_bound is not None else [])
        upper, upper_exact = min(upper_candidates, key=lambda x: (x[0], not x[1]))
        lower, lower_exact = fo_exact, True
        best = min(v for v in (blind_value, rate) if v is not None)
    if lower > upper and not (lower_exact and upper_exact):
        # Only the statistical side can cross an exact one (probability <= delta, or a
        # point-model policy bound on an interval model); never report an empty bracket.
        notes.append(f"statistical bound {stat_bound:.6g} crossed the exact bound; replaced by the exact one")
        if maximize:
            lower, lower_exact = blind_value, True
        else:
            upper, upper_exact = blind_value, True
    if lower > upper:  # two exact values equal up to rounding
        if maximize:
            lower = upper
        else:
            upper = lower
    estimate = float(min(max(best, lower), upper))
    return PomdpBounds(
        lower=float(lower), upper=float(upper), estimate=estimate, lower_exact=bool(lower_exact),
        upper_exact=bool(upper_exact), delta=opts.delta, eps_B=eps_b, eps_B_sampled=eps_b_sampled,
        eps_obs=eps_o, error_bound=err, error_bound_model=err_model, error_bound_vacuous=vacuous,
        pbvi_value=pbvi_value, episodes=episodes, successes=successes, blind_value=float(blind_value),
        blind_actions=tuple(int(a) for a in blind_actions), mdp_upper=mdp_bound, qmdp_upper=qmdp_bound,
        policy=policy, notes=tuple(notes), mode=opts.mode, horizon_used=k, belief_points=opts.belief_points,
        samples=opts.samples, eps_B_method=eps_method, policy_rate=rate, policy_bound=point_model_bound)
