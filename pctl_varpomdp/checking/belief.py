"""Exact log-space belief filter and forward simulation, batched over episodes (docs/semantics.md#belief-filter).

Conventions (N episodes, S states, A actions, n observation dims, r AR order):

* ``log_belief`` (N, S): natural-log beliefs, each row normalised (logsumexp 0);
  ``-inf`` marks impossible states.  Keeping logs avoids the underflow of
  high-dimensional Gaussian likelihoods.
* ``history`` (N, r, n): the last r observations, oldest first.
* ``transitions`` (A, S, S): dense row-stochastic tensor (for checking: the
  absorbing model of :func:`absorbing_transitions`).

Every function works on whole batches; the only Python loops of a simulation
run over time steps.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.special import log_softmax

from pctl_varpomdp.model.varpomdp import ObservationModel


def absorbing_transitions(transitions: np.ndarray, absorbing: np.ndarray) -> np.ndarray:
    """Copy of ``transitions`` (A, S, S) with the rows of ``absorbing`` (S,) bool made self-loops."""
    out = np.array(transitions, dtype=float, copy=True)
    idx = np.flatnonzero(absorbing)
    out[:, idx, :] = 0.0
    out[:, idx, idx] = 1.0
    return out


def initial_log_belief(belief: np.ndarray, episodes: int) -> np.ndarray:
    """(S,) probabilities -> (episodes, S) normalised log beliefs."""
    b = np.asarray(belief, dtype=float)
    with np.errstate(divide="ignore"):
        logb = np.log(b / b.sum())
    return np.broadcast_to(logb, (episodes, b.size)).copy()


def to_linear(log_belief: np.ndarray) -> np.ndarray:
    """(N, S) log beliefs -> (N, S) probabilities (rows sum to 1)."""
    m = log_belief.max(axis=-1, keepdims=True)
    p = np.exp(log_belief - m)
    return p / p.sum(axis=-1, keepdims=True)


def predict_log(log_belief: np.ndarray, transitions: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Log of the one-step prediction ``sum_s b(s) T[a, s, s']`` per episode.

    ``log_belief`` (N, S), ``actions`` (N,) int -> (N, S).  Computed as a max-shifted
    matrix product for all actions at once ((N, S) @ (S, A*S)), then the episode's
    action is picked; relative accuracy is that of the dominant terms.
    """
    num_actions, num_states, _ = transitions.shape
    m = log_belief.max(axis=1, keepdims=True)
    shifted = np.exp(log_belief - m)  # (N, S), max entry 1
    flat = transitions.transpose(1, 0, 2).reshape(num_states, num_actions * num_states)
    pred_all = (shifted @ flat).reshape(-1, num_actions, num_states)
    pred = pred_all[np.arange(actions.size), actions]
    with np.errstate(divide="ignore"):
        return np.log(pred) + m


def normalise_log(log_unnorm: np.ndarray) -> np.ndarray:
    """Row-wise log normalisation of (N, S) log weights; a row with no finite entry becomes uniform.

    ``log_softmax`` rather than ``x - logsumexp(x)``: same result, about half the time on the
    (episodes, S) rows of the filter (logsumexp's generality costs a second pass here).  The
    fallback only triggers when every state of a row underflowed, i.e. the filter lost the true
    state numerically; uniform is then the least committal belief.
    """
    with np.errstate(invalid="ignore"):
        out = log_softmax(log_unnorm, axis=1)
    bad = np.isnan(out[:, 0])   # only an all -inf row normalises to nan
    if bad.any():
        out[bad] = -np.log(log_unnorm.shape[1])
    return out


def update_log(log_belief: np.ndarray, transitions: np.ndarray, actions: np.ndarray,
               obs: np.ndarray, history: np.ndarray, observations: ObservationModel) -> np.ndarray:
    """Bayes filter ``b'(s') ∝ N(o'; mu_s'(h), Sigma_s') sum_s b(s) T[a,s,s']`` in log space.

    ``obs`` (N, n) is the new observation, ``history`` (N, r, n) the history it was
    emitted from (before the shift).  Returns normalised (N, S) log beliefs.
    """
    log_pred = predict_log(log_belief, transitions, actions)
    log_lik = observations.log_likelihoods(obs, history)
    return normalise_log(log_pred + log_lik)


def shift_history(history: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Drop the oldest observation and append ``obs``: (N, r, n), (N, n) -> (N, r, n)."""
    if history.shape[-2] == 0:
        return history
    return np.concatenate([history[..., 1:, :], obs[..., None, :]], axis=-2)


def sample_categorical(rng: np.random.Generator, cumulative: np.ndarray) -> np.ndarray:
    """One draw per row of a (N, S) cumulative-probability array (inverse CDF, uniform draws)."""
    u = rng.random(cumulative.shape[0]) * cumulative[:, -1]
    idx = (cumulative <= u[:, None]).sum(axis=1)
    return np.minimum(idx, cumulative.shape[1] - 1)


def sample_successors(rng: np.random.Generator, cumulative_t: np.ndarray, states: np.ndarray,
                      actions: np.ndarray) -> np.ndarray:
    """``s' ~ T[a, s, :]`` per episode; ``cumulative_t`` = ``np.cumsum(T, axis=2)`` (A, S, S)."""
    return sample_categorical(rng, cumulative_t[actions, states])


def sample_observations(rng: np.random.Generator, observations: ObservationModel,
                        states: np.ndarray, history: np.ndarray) -> np.ndarray:
    """``o = mu_s(h) + chol_s e`` with ``e ~ N(0, I)``: states (N,), history (N, r, n) -> (N, n)."""
    means = observations.predictive_means(history)[np.arange(states.size), states]
    noise = rng.standard_normal((states.size, observations.dim))
    return means + np.einsum("nij,nj->ni", observations.chol[states], noise)


Policy = Callable[[int, np.ndarray, np.ndarray], np.ndarray]
"""``policy(step, beliefs (N, S) probabilities, history (N, r, n)) -> actions (N,)``."""


def simulate(rng: np.random.Generator, transitions: np.ndarray, observations: ObservationModel,
             initial_belief: np.ndarray, initial_history: np.ndarray, steps: int, episodes: int,
             policy: Policy, *, record: bool = False):
    """Run ``episodes`` episodes of the TRUE model for ``steps`` steps under ``policy``.

    The initial state is drawn from ``initial_belief``; the agent starts from the
    same belief and ``initial_history``.  Returns ``(states (N,), log_belief (N, S),
    history (N, r, n))`` at the end, and with ``record=True`` additionally a list of
    ``(beliefs, histories)`` per depth 0..steps (the agent's points, for belief sets).
    """
    cum_t = np.cumsum(transitions, axis=2)
    b0 = np.asarray(initial_belief, dtype=float)
    states = sample_categorical(rng, np.broadcast_to(np.cumsum(b0), (episodes, b0.size)))
    log_b = initial_log_belief(b0, episodes)
    history = np.broadcast_to(initial_history, (episodes,) + initial_history.shape).copy()
    trace = []
    for step in range(steps):
        beliefs = to_linear(log_b)
        if record:
            trace.append((beliefs, history))
        actions = np.asarray(policy(step, beliefs, history), dtype=np.intp)
        states = sample_successors(rng, cum_t, states, actions)
        obs = sample_observations(rng, observations, states, history)
        log_b = update_log(log_b, transitions, actions, obs, history, observations)
        history = shift_history(history, obs)
    if record:
        trace.append((to_linear(log_b), history))
        return states, log_b, history, trace
    return states, log_b, history
