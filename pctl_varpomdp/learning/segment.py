"""Segment and score new series with a learned model (the model file alone).

The model is read as an AR-HMM over its states (modes): the first ``r`` rows of a
series are conditioning rows (mode ``-1``, as in training); the mode of row ``r``
is drawn from the model's initial belief; the mode of row ``t + 1`` from row
``t``'s mode by the transition matrix of the action of row ``t`` (how
``learn`` credits transitions); row ``t`` is emitted by its mode's AR(r)
Gaussian given the ``r`` previous rows (:func:`.emission.ar_log_likelihoods`, the sampler's own,
vectorised over time and modes).

* **Modes:** the Viterbi path (most probable mode sequence).
* **Log-likelihood:** ``log p(y_r, ..., y_{T-1} | y_0, ..., y_{r-1})`` by the
  forward algorithm in log space (:func:`.hmm.forward_log_likelihood`), the
  conditioning rows excluded (as ``hmmlearn``'s ``score``).
* **Transitions:** interval models use their point estimates.  Without actions
  (no action column) the mode process depends on the unknown policy; it is
  approximated by the behaviour seen in training: the matrices are averaged over
  actions with, per mode, the fraction of that mode's training transitions taken
  under each action (``metadata.transition_counts`` of a learned model),
  uniformly over actions when the model records no counts.
* **Floor:** transition and initial probabilities are mixed with ``floor`` (default
  1e-6) of the uniform distribution, so a series that makes a transition the
  training data never showed (point probability 0) still gets a finite score and
  a segmentation instead of ``-inf``; the log-likelihood is that of the floored
  model (a difference of at most about ``T * floor`` nats where no zero is hit).

Series are processed in batches padded to a common length (shortest first, memory bounded):
the Python loop runs over time steps only, with (series, mode, mode) arrays per step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp

from . import hmm
from .data import Demonstrations, load_demonstrations
from .emission import ar_log_likelihoods
from .segmentation import Segmentation

DEFAULT_FLOOR = 1e-6

__all__ = ["SegmentResult", "mode_log_likelihoods", "segment_series", "load_for_model",
           "segment_demonstrations", "action_weights", "DEFAULT_FLOOR"]


@dataclass(frozen=True, eq=False)
class SegmentResult:
    """``modes``: one (T_i,) int array per series (-1 on the first r rows); ``log_likelihoods`` (N,);
    ``viterbi_log_probs`` (N,) joint log probability of the Viterbi path and the data;
    ``transitions``: ``"actions"`` or ``"marginalised"``; ``floor`` as used."""

    modes: tuple[np.ndarray, ...]
    log_likelihoods: np.ndarray
    viterbi_log_probs: np.ndarray
    transitions: str
    floor: float


def _observations(model: VarPomdp) -> ObservationModel:
    name = f"model {model.name!r}" if model.name else "the model"
    if model.observations is None:
        raise DataError(f"{name} is fully observable (no observation model), so there is nothing to segment "
                        "a time series with; use a learned VAR-POMDP")
    if not isinstance(model.observations, ObservationModel):
        raise DataError(f"{name} has discrete observations; segment needs continuous AR observations "
                        "(a learned VAR-POMDP)")
    return model.observations


def mode_log_likelihoods(model: VarPomdp, y: np.ndarray) -> np.ndarray:
    """``log p(y_t | mode s, y_{t-r..t-1})`` for t = r..T-1 and every state -> (T - r, S)."""
    obs = _observations(model)
    r, n = obs.order, obs.dim
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[1] != n:
        raise DataError(f"series of shape {y.shape}: the model observes {n} channels")
    if y.shape[0] <= r:
        raise DataError(f"series of {y.shape[0]} rows: order {r} needs at least {r + 1}")
    return ar_log_likelihoods(y, obs.lags, obs.offsets, obs.covs)


def action_weights(model: VarPomdp) -> np.ndarray:
    """(S, A) weight of each action in each state for marginalising over unknown actions: the
    training transition counts per (state, action) normalised per state (``metadata.transition_counts``),
    uniform where a state has no counts or the model records none."""
    S, A = model.num_states, model.num_actions
    w = np.zeros((S, A))
    counts = model.metadata.get("transition_counts")
    if isinstance(counts, dict) and all(a in counts for a in model.actions):
        try:
            c = np.array([np.asarray(counts[a], dtype=float) for a in model.actions])   # (A, S, S)
        except (TypeError, ValueError):
            c = None
        if c is not None and c.shape == (A, S, S) and np.all(np.isfinite(c)) and np.all(c >= 0):
            w = c.sum(axis=2).T
    totals = w.sum(axis=1, keepdims=True)
    return np.where(totals > 0, w / np.where(totals > 0, totals, 1.0), 1.0 / A)


def _log_transitions(model: VarPomdp, marginalise: bool, floor: float) -> np.ndarray:
    """(M, S, S) log transition matrices: one per action (or one marginal one)."""
    T = np.asarray(model.transition_tensor, dtype=float)          # (A, S, S) point estimates
    S = model.num_states
    if marginalise:
        T = np.einsum("sa,ast->st", action_weights(model), T)[None]
    T = (1.0 - floor) * T + floor / S
    with np.errstate(divide="ignore"):
        return np.log(T)


# Series are processed in batches of at most this many (row, mode) cells (about 10 bytes each for the
# evidence and the back pointers), shortest first so that little is padding.
_BATCH_CELLS = 4_000_000


def segment_series(model: VarPomdp, series: Sequence[np.ndarray], actions: Sequence[np.ndarray] | None = None,
                   *, floor: float = DEFAULT_FLOOR) -> SegmentResult:
    """Viterbi modes and log-likelihoods of ``series`` (list of (T_i, n) arrays) under ``model``.

    ``actions``: one (T_i,) int array per series indexing ``model.actions`` (the action of row t
    drives the mode change t -> t+1), or None to marginalise over actions (see the module docstring).
    """
    if not 0.0 <= floor < 1.0:
        raise ValueError(f"floor={floor!r}: expected 0 <= floor < 1")
    obs = _observations(model)
    r, S = obs.order, model.num_states
    series = [np.asarray(y, dtype=float) for y in series]
    if not series:
        raise DataError("no series to segment")
    marginalise = actions is None or model.num_actions == 1
    steps = []            # per series: which matrix takes labelled step t-1 to t (action of row r + t - 1)
    for b, y in enumerate(series):
        if y.ndim != 2 or y.shape[0] <= r:
            raise DataError(f"series {b}: shape {y.shape}; order {r} needs a (T, n) array with T >= {r + 1}")
        if marginalise:
            steps.append(np.zeros(y.shape[0] - r - 1, dtype=np.intp))
            continue
        a = np.asarray(actions[b], dtype=np.intp)
        if a.shape != (y.shape[0],):
            raise DataError(f"series {b}: {a.shape} actions for {y.shape[0]} rows")
        if a.size and (a.min() < 0 or a.max() >= model.num_actions):
            raise DataError(f"series {b}: action index out of range 0..{model.num_actions - 1}")
        steps.append(a[r:-1])
    logP = _log_transitions(model, marginalise, floor)
    with np.errstate(divide="ignore"):
        log_init = np.log((1.0 - floor) * model.initial_belief + floor / S)
    lengths = np.array([y.shape[0] - r for y in series])
    modes: list = [None] * len(series)
    loglik, best = np.empty(len(series)), np.empty(len(series))
    order = np.argsort(lengths, kind="stable")
    start = 0
    while start < order.size:
        # the largest batch of the next-shortest series within the cell budget (at least one series)
        stop = start + 1
        while stop < order.size and (stop + 1 - start) * lengths[order[stop]] * S <= _BATCH_CELLS:
            stop += 1
        idx = order[start:stop]
        z, ll, bp = _viterbi_forward([mode_log_likelihoods(model, series[i]) for i in idx],
                                     [steps[i] for i in idx], logP, log_init)
        for j, i in enumerate(idx):
            modes[i] = np.concatenate([np.full(r, -1, dtype=np.intp), z[j, :lengths[i]]])
        loglik[idx], best[idx] = ll, bp
        start = stop
    return SegmentResult(modes=tuple(modes), log_likelihoods=loglik, viterbi_log_probs=best,
                         transitions="marginalised" if marginalise else "actions", floor=float(floor))


def _viterbi_forward(logE: list, steps: list, logP: np.ndarray, log_init: np.ndarray):
    """One padded batch: Viterbi paths (B, Tm), log-likelihoods (B,) and Viterbi log probabilities (B,).

    ``logE`` (T_b, S) per series, ``steps`` (T_b - 1,) matrix indices into ``logP`` (M, S, S) per series."""
    B, S = len(logE), logP.shape[1]
    lengths = np.array([e.shape[0] for e in logE])
    Tm = int(lengths.max())
    E = np.zeros((B, Tm, S))
    step = np.zeros((B, Tm - 1), dtype=np.intp)
    for b in range(B):   # per series: copy into the padded batch
        E[b, :lengths[b]] = logE[b]
        step[b, :lengths[b] - 1] = steps[b]
    z, best = hmm.viterbi(E, logP, log_init, steps=step, lengths=lengths)
    return z, hmm.forward_log_likelihood(E, logP, log_init, steps=step, lengths=lengths), best


def load_for_model(model: VarPomdp, paths: Sequence[str], *, action_column=None,
                   set_aside: Sequence[str] = ()) -> Demonstrations:
    """Load data files to be scored by ``model``: its channels picked by name when the model records
    them (``metadata.channels``, as ``learn`` writes) and the file has a header, else by position;
    actions mapped onto the model's action names; ``set_aside`` columns (by name) are not observations
    (see :func:`load_demonstrations`).  Every mismatch is a DataError naming file and line."""
    obs = _observations(model)
    channels = model.metadata.get("channels")
    named = isinstance(channels, list) and len(channels) == obs.dim and all(isinstance(c, str) for c in channels)
    observed = [c for c in set_aside if named and c in channels]
    if observed:   # else the column would be set aside and then reported missing as a channel
        raise DataError(f"column {observed[0]!r} is one of the channels the model observes ({channels}); "
                        f"annotations must be another column (or a --truth file)")
    demos = load_demonstrations(paths, order=obs.order, action_column=action_column, drop_constant=False,
                                set_aside=set_aside)
    have = list(demos.channels)
    if named and not all(c.startswith("column") for c in have):
        missing = [c for c in channels if c not in have]
        if missing:
            raise DataError(f"{demos.describe(0)}, line 1: no channel {missing[0]!r}; the model observes "
                            f"{channels} and the file has {have}")
        pick = [have.index(c) for c in channels]
    elif len(have) == obs.dim:
        pick = list(range(obs.dim))
    else:
        wanted = f" ({', '.join(channels)})" if named else ""
        raise DataError(f"{demos.describe(0)}: {len(have)} observation columns, but the model observes "
                        f"{obs.dim}{wanted}" + ("" if action_column is not None or model.num_actions == 1 else
                                                "; if one column holds the actions, pass --action-column"))
    series = tuple(np.ascontiguousarray(y[:, pick]) for y in demos.series)
    actions = None
    if demos.actions is not None:
        known = {a: i for i, a in enumerate(model.actions)}
        unknown = [a for a in demos.action_names if a not in known]
        if unknown:
            bad = demos.action_names.index(unknown[0])
            i = next(i for i, a in enumerate(demos.actions) if np.any(a == bad))
            row = int(np.flatnonzero(demos.actions[i] == bad)[0])
            hint = ("; the model was learned without actions: leave out --action-column" if model.num_actions == 1
                    else "")
            raise DataError(f"{demos.where(i, row)}: action {unknown[0]!r} is not an action of the model "
                            f"({', '.join(model.actions)}){hint}")
        code = np.array([known[a] for a in demos.action_names], dtype=np.intp)
        actions = tuple(code[a] for a in demos.actions)
    return Demonstrations(series=series, actions=actions, action_names=tuple(model.actions) if actions else (),
                          sources=demos.sources, keys=demos.keys, channels=tuple(have[j] for j in pick),
                          lines=demos.lines, set_aside=demos.set_aside)


def segment_demonstrations(model: VarPomdp, demos: Demonstrations, *, floor: float = DEFAULT_FLOOR
                           ) -> tuple[Segmentation, SegmentResult]:
    """Segment loaded data (from :func:`load_for_model`): the Segmentation (file format of
    ``learn --segmentation``, per-series log-likelihoods included) and the raw result."""
    res = segment_series(model, demos.series, demos.actions, floor=floor)
    seg = Segmentation(num_modes=model.num_states, modes=res.modes, sources=demos.sources, keys=demos.keys,
                       log_likelihoods=tuple(float(v) for v in res.log_likelihoods))
    return seg, res
