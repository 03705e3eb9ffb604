"""A bound on an executed policy that holds for EVERY model inside transition intervals (a coupling).

Setting: an interval model (entrywise ``lower <= T[a, s, :] <= upper``, rows summing to 1), an
observation-based policy (e.g. PBVI's alpha vectors plus its own belief filter, run on whatever
model it was planned on), and the absorbing until structure (``absorbing`` = yes ∪ no states).

Coupling. Every row of every model T in the set splits as ``T[a, s, :] = lower[a, s, :] +
residual``: the ``lower`` mass is common to all of them, only the residual ``1 - sum lower`` differs.
Run the process so that at each step it first decides "common" (probability ``sum lower``) or
"residual"; on the event that every step before absorption is common, the state path, the
observations (the same emission law for every T) and hence the policy's actions are those of the
*defective* chain with substochastic rows ``lower`` -- the same for every T. So for every T and
every set G of end states

    P_T(end in G) >= P_def(no residual step before absorption, end in G) =: q_G,

which gives, for the policy's success set ("terminal"), a lower bound ``q_terminal`` on its success
probability under every T (for ``p_max``) and an upper bound ``1 - q_not_terminal`` (for ``p_min``).

Estimating q_G with little variance. Instead of drawing the residual coin and the successor, each
episode runs on the defective chain *conditioned on staying in maybe* (successors drawn from
``lower[a, s, maybe]`` normalised) and carries the weight ``W = prod sum lower[a_u, s_u, maybe]``
of having stayed there; it collects ``W * sum lower[a, s, G ∩ absorbing]`` at each step and ``W`` at
the end if its maybe state is in G. That episode value ``Z`` is unbiased for ``q_G`` (the likelihood
ratio of the conditioned path is W; observations cancel) and lies in ``[0, c]`` with
``c = 1 - (1 - g_max)^k`` when no maybe state is in G and b0 puts no mass on G ∩ absorbing
(``g_max`` = the largest one-step lower mass into G ∩ absorbing; else c = 1). For a rare target,
c is small. A Bernoulli(Z / c) draw per episode is then an exact Bernoulli(q_G / c) sample, so the
Clopper-Pearson limit of their count, times c, is a valid one-sided bound at ``1 - delta``.

What it costs: the bound is below the policy's worst-case value over the set by the residual mass
it discards, ``1 - sum lower`` per step (larger for wide intervals, long horizons). It can never
exceed the robust fully observable value; it helps when the executed policy beats every blind
action sequence by more than that loss.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from pctl_varpomdp.checking import belief as bf
from pctl_varpomdp.checking.evaluation import DEFAULT_CHUNK, clopper_pearson_lower
from pctl_varpomdp.errors import CheckError
from pctl_varpomdp.model.varpomdp import ObservationModel


class ExecutablePolicy(Protocol):
    horizon: int

    def act(self, beliefs: np.ndarray, steps_to_go: int) -> np.ndarray: ...


class Agent(Protocol):
    """A policy with its own belief filter, batched over episodes (e.g. a controller file's runtime)."""

    horizon: int

    def start(self, episodes: int): ...

    def act(self, state, step: int) -> np.ndarray: ...

    def update(self, state, actions: np.ndarray, obs: np.ndarray): ...


class _FilteredPolicy:
    """An :class:`ExecutablePolicy` with the exact log-space filter of ``transitions`` / ``observations``."""

    def __init__(self, policy: ExecutablePolicy, transitions: np.ndarray, observations: ObservationModel,
                 b0: np.ndarray, h0: np.ndarray):
        self.policy, self.T, self.obs, self.b0, self.h0 = policy, transitions, observations, b0, h0
        self.horizon = policy.horizon

    def start(self, episodes: int):
        return bf.initial_log_belief(self.b0, episodes), np.broadcast_to(self.h0, (episodes,) + self.h0.shape).copy()

    def act(self, state, step: int) -> np.ndarray:
        return self.policy.act(bf.to_linear(state[0]), self.horizon - step)

    def update(self, state, actions, obs):
        log_b, history = state
        return bf.update_log(log_b, self.T, actions, obs, history, self.obs), bf.shift_history(history, obs)


@dataclass(frozen=True)
class RobustPolicyBound:
    """Outcome of :func:`coupled_policy_bound`.

    ``bound`` is a lower bound on the policy's success probability under every model in the set
    (``maximize``) or an upper bound on it (not ``maximize``), at confidence ``1 - delta``.
    ``mean`` is the unbiased estimate of q_G (the coupled probability), ``scale`` the a-priori cap c
    of an episode's value, ``successes`` the count of the Bernoulli(Z / c) draws over ``episodes``.
    """

    bound: float
    maximize: bool
    episodes: int
    successes: int
    scale: float
    mean: float
    delta: float


def _cap(lower_abs: np.ndarray, goal: np.ndarray, absorbing: np.ndarray, b0: np.ndarray, steps: int) -> float:
    """A-priori sup of the episode value Z (see the module doc)."""
    goal_abs = goal & absorbing
    if (goal & ~absorbing).any() or (b0[goal_abs] > 0).any():
        return 1.0
    maybe = ~absorbing
    if not maybe.any() or steps == 0:
        return 0.0
    g_max = float(lower_abs[:, maybe][:, :, goal_abs].sum(axis=2).max())
    # one ulp-scale inflation keeps float rounding of Z from exceeding c
    return min(1.0, (1.0 - (1.0 - min(g_max, 1.0)) ** steps) * (1.0 + 1e-9))


def _episode_values(rng: np.random.Generator, lower_abs: np.ndarray, agent: Agent, observations: ObservationModel,
                    b0: np.ndarray, h0: np.ndarray, goal: np.ndarray, absorbing: np.ndarray,
                    episodes: int) -> np.ndarray:
    """Z for ``episodes`` episodes at once (loop over time steps only)."""
    maybe = ~absorbing
    goal_abs = (goal & absorbing).astype(float)
    into_goal = lower_abs @ goal_abs                                  # (A, S) one-step mass into G ∩ absorbing
    stay = lower_abs * maybe                                          # (A, S, S) mass kept in maybe
    stay_mass = stay.sum(axis=2)                                      # (A, S)
    stay_cum = np.cumsum(stay, axis=2)
    states = bf.sample_categorical(rng, np.broadcast_to(np.cumsum(b0), (episodes, b0.size)))
    z = (goal & absorbing)[states].astype(float)
    w = maybe[states].astype(float)
    state = agent.start(episodes)
    history = np.broadcast_to(h0, (episodes,) + h0.shape).copy()
    for step in range(agent.horizon):
        actions = np.asarray(agent.act(state, step), dtype=np.intp)
        z += w * into_goal[actions, states]
        w = w * stay_mass[actions, states]
        # successor inside maybe; rows with no such mass (w is 0 from now on) draw an arbitrary state
        nxt = bf.sample_categorical(rng, stay_cum[actions, states])
        states = np.where(stay_mass[actions, states] > 0, nxt, states)
        obs = bf.sample_observations(rng, observations, states, history)
        state = agent.update(state, actions, obs)
        history = bf.shift_history(history, obs)
    z += w * goal[states]
    return z


def coupled_policy_bound(rng: np.random.Generator, lower: np.ndarray, filter_transitions: np.ndarray,
                         observations: ObservationModel, initial_belief: np.ndarray, initial_history: np.ndarray,
                         policy: ExecutablePolicy, success: np.ndarray, absorbing: np.ndarray, *,
                         maximize: bool, episodes: int, delta: float,
                         progress: Callable[[str], None] | None = None,
                         chunk: int = DEFAULT_CHUNK, agent: Agent | None = None) -> RobustPolicyBound:
    """Bound on ``policy``'s probability of ending in ``success`` (S,) bool under every model whose rows
    lie above ``lower`` (A, S, S) entrywise; see the module doc.

    ``filter_transitions`` (A, S, S) is the model the policy's belief filter runs on (the one it was
    planned on: absorbing rows already self-loops); ``absorbing`` (S,) the yes ∪ no states (their rows
    of ``lower`` are replaced by self-loops). ``maximize``: a lower bound (p_max side), else an upper
    bound (p_min side). ``rng`` must be independent of the planner's.  ``agent``: a policy that runs its
    own belief filter (then ``policy`` and ``filter_transitions`` only fix the horizon and the shapes).
    """
    lower = np.asarray(lower, dtype=float)
    success = np.asarray(success, dtype=bool)
    absorbing = np.asarray(absorbing, dtype=bool)
    if lower.ndim != 3 or lower.shape != np.shape(filter_transitions):
        raise CheckError(f"lower bounds of shape {lower.shape} do not match the policy's model "
                         f"{np.shape(filter_transitions)}")
    if np.any(lower < -1e-12) or np.any(lower.sum(axis=2) > 1 + 1e-9):
        raise CheckError("lower bounds must be non-negative with row sums <= 1")
    if not 0.0 < delta < 1.0:
        raise CheckError(f"delta must lie strictly between 0 and 1, got {delta!r}")
    if isinstance(episodes, bool) or int(episodes) != episodes or episodes < 1:
        raise CheckError(f"episodes must be a positive integer, got {episodes!r}")
    lower_abs = bf.absorbing_transitions(np.clip(lower, 0.0, 1.0), absorbing)
    b0 = np.asarray(initial_belief, dtype=float)
    h0 = np.asarray(initial_history, dtype=float)
    goal = success if maximize else ~success
    if agent is None:
        agent = _FilteredPolicy(policy, filter_transitions, observations, b0, h0)
    cap = _cap(lower_abs, goal, absorbing, b0, agent.horizon)
    total = successes = 0
    value_sum = 0.0
    while total < episodes:
        n = min(chunk, episodes - total)
        z = _episode_values(rng, lower_abs, agent, observations, b0, h0, goal, absorbing, n)
        value_sum += float(z.sum())
        if cap > 0:
            successes += int(np.count_nonzero(rng.random(n) < np.minimum(z / cap, 1.0)))
        total += n
        if progress is not None:
            progress(f"robust policy evaluation: {total} of {episodes} episodes")
    q_lower = cap * clopper_pearson_lower(successes, episodes, delta) if cap > 0 else 0.0
    bound = q_lower if maximize else 1.0 - q_lower
    return RobustPolicyBound(bound=float(bound), maximize=bool(maximize), episodes=int(episodes),
                             successes=int(successes), scale=float(cap), mean=value_sum / episodes,
                             delta=float(delta))


__all__ = ["RobustPolicyBound", "coupled_policy_bound", "ExecutablePolicy", "Agent"]
