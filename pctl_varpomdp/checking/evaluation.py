"""Monte Carlo evaluation of an executable policy on the TRUE model, with Clopper–Pearson limits.

The policy (PBVI alpha vectors + the exact log-space belief filter of
docs/semantics.md#belief-filter) is run in N episodes at once: the loop is over
time steps only.  The success
count X is binomial(N, p) with p the policy's true success probability, so the
Clopper–Pearson limits below hold with confidence 1 - delta *for the true model*,
whatever approximation the planner made.  The caller must pass a generator
independent of the one used for planning.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.special import betaincinv  # = scipy.stats.beta.ppf, without importing scipy.stats (~1 s)

from pctl_varpomdp.checking import belief as bf
from pctl_varpomdp.checking.pbvi import PbviPolicy
from pctl_varpomdp.model.varpomdp import ObservationModel

DEFAULT_CHUNK = 8192  # episodes simulated together (memory ~ chunk * S * (n + A) floats)


def clopper_pearson_lower(successes: int, trials: int, delta: float) -> float:
    """One-sided lower limit: P(p < limit) <= delta.  ``beta.ppf(delta, X, N-X+1)``, 0 when X = 0."""
    if successes <= 0:
        return 0.0
    return float(betaincinv(successes, trials - successes + 1, delta))


def clopper_pearson_upper(successes: int, trials: int, delta: float) -> float:
    """One-sided upper limit: P(p > limit) <= delta.  ``beta.ppf(1-delta, X+1, N-X)``, 1 when X = N."""
    if successes >= trials:
        return 1.0
    return float(betaincinv(successes + 1, trials - successes, 1.0 - delta))


@dataclass(frozen=True)
class Evaluation:
    """Outcome of N simulated episodes: success count and one-sided limits at ``1 - delta``."""

    episodes: int
    successes: int
    delta: float
    lower: float
    upper: float

    @property
    def rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0


def run_policy(rng: np.random.Generator, transitions: np.ndarray, observations: ObservationModel,
               initial_belief: np.ndarray, initial_history: np.ndarray, policy: PbviPolicy,
               success_states: np.ndarray, episodes: int) -> int:
    """Number of episodes (out of ``episodes``) that end in ``success_states`` (S,) bool.

    ``transitions`` is the absorbing model, so ending in S_yes = having reached it.
    """
    horizon = policy.horizon

    def act(step, beliefs, history):
        return policy.act(beliefs, horizon - step)

    states, _, _ = bf.simulate(rng, transitions, observations, initial_belief, initial_history,
                               horizon, episodes, act)
    return int(np.count_nonzero(success_states[states]))


def _episode_batch(task, should_stop) -> int:
    """One batch of episodes on an executor (``should_stop`` unused: a batch is short)."""
    seed, args, episodes = task
    return run_policy(np.random.default_rng(seed), *args, episodes)


def evaluate_policy(rng: np.random.Generator, transitions: np.ndarray, observations: ObservationModel,
                    initial_belief: np.ndarray, initial_history: np.ndarray, policy: PbviPolicy,
                    success_states: np.ndarray, *, episodes: int, delta: float,
                    progress: Callable[[str], None] | None = None,
                    chunk: int = DEFAULT_CHUNK, executor=None) -> Evaluation:
    """Simulate ``episodes`` episodes in chunks; Clopper–Pearson limits at confidence ``1 - delta``.

    With an ``executor`` (:class:`pctl_varpomdp.learning.workers.Executor`) the chunks run there,
    each on its own child stream of one seed drawn from ``rng``, so the count is the same whichever
    executor runs them (but differs from the sequential run without one, which uses ``rng`` itself)."""
    if executor is not None:
        sizes = [min(chunk, episodes - a) for a in range(0, episodes, chunk)]
        seeds = np.random.SeedSequence(int(rng.integers(2**63))).spawn(len(sizes))
        args = (transitions, observations, initial_belief, initial_history, policy, success_states)
        successes = int(sum(executor.map(_episode_batch, [(s, args, n) for s, n in zip(seeds, sizes)])))
        return Evaluation(episodes, successes, delta, clopper_pearson_lower(successes, episodes, delta),
                          clopper_pearson_upper(successes, episodes, delta))
    successes = 0
    done = 0
    while done < episodes:
        n = min(chunk, episodes - done)
        successes += run_policy(rng, transitions, observations, initial_belief, initial_history, policy,
                                success_states, n)
        done += n
        if progress is not None:
            progress(f"policy evaluation: {done} of {episodes} episodes")
    return Evaluation(episodes, successes, delta, clopper_pearson_lower(successes, episodes, delta),
                      clopper_pearson_upper(successes, episodes, delta))
