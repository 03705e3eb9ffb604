"""A model's raw arrays, their checks, and assembly into a :class:`VarPomdp`.

The npz reader and :func:`validate_model` both go through :class:`Parts`;
the JSON reader fills the same structure while checking each section with
file-specific paths, then uses :func:`build`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import scipy.sparse as sp

from ..model.varpomdp import DiscreteObservations, ObservationModel, VarPomdp
from ._checks import (Problems, check_distribution, check_enabled, check_finite, check_label_names, check_modes,
                      check_names,
                      check_observation_probs, check_transition_entries, fmt, json_type)


@dataclass
class ActionParts:
    """One action's CSR arrays: ``indptr`` (S+1,), ``indices``/``probs``/``lower``/``upper`` (nnz,)."""

    indptr: np.ndarray
    indices: np.ndarray
    probs: np.ndarray
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None

    @property
    def entry_rows(self) -> np.ndarray:
        return np.repeat(np.arange(len(self.indptr) - 1), np.diff(self.indptr))


@dataclass
class Parts:
    states: list[str]
    actions: list[str]
    transitions: list[ActionParts]
    labels: dict[str, np.ndarray]
    initial_belief: np.ndarray
    lags: np.ndarray | None = None  # (S, r, n, n); None = fully observable
    offsets: np.ndarray | None = None  # (S, n)
    covs: np.ndarray | None = None  # (S, n, n)
    initial_history: np.ndarray | None = None  # (r, n)
    name: str = ""
    delta: float | None = None
    metadata: dict = field(default_factory=dict)
    enabled: np.ndarray | None = None  # (S, A) bool; None = every action everywhere
    observation_names: list[str] | None = None  # discrete observations (Z,)
    observation_probs: sp.csr_array | None = None  # (S, Z)


def csr_pattern(rows: np.ndarray, cols: np.ndarray, num_states: int, problems: Problems, path: str,
                entry_path) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Row-major order of (rows, cols) entries: ``(order, indptr, indices)``.

    Reports duplicate (row, col) pairs at ``entry_path(k)`` (k = file position)
    and returns None then.
    """
    keys = rows.astype(np.int64) * num_states + cols
    if keys.size and not np.all(keys[1:] > keys[:-1]):
        order = np.argsort(keys, kind="stable")
        sorted_keys = keys[order]
        dup = np.flatnonzero(sorted_keys[1:] == sorted_keys[:-1])
        if dup.size:
            problems.add_capped(
                dup, lambda j: entry_path(int(order[j + 1])),
                lambda j: f"duplicate entry for (row {rows[order[j]]}, col {cols[order[j]]}), "
                          f"first given at index {order[j]}",
                summary_path=path, what="duplicate entries")
            return None
    else:
        order = np.arange(keys.size)
    index_dtype = np.int32 if max(num_states, keys.size) < 2**31 - 1 else np.int64
    indptr = np.zeros(num_states + 1, dtype=index_dtype)
    np.cumsum(np.bincount(rows, minlength=num_states), out=indptr[1:])
    return order, indptr, cols[order].astype(index_dtype)


def check_parts(parts: Parts, problems: Problems) -> None:
    """All checks of an assembled model (npz files and in-memory models)."""
    states = check_names(parts.states, "states", problems, "state")
    check_names(parts.actions, "actions", problems, "action")
    if states is None:
        return
    S = len(states)
    enabled = check_model_enabled(parts, states, problems)
    if len(parts.transitions) != len(parts.actions):
        problems.add("transitions", f"expected {len(parts.actions)} transition matrices (one per action), "
                                    f"got {len(parts.transitions)}")
    has_lower = {t.lower is not None for t in parts.transitions}
    if len(has_lower) > 1:
        problems.add("transitions", "interval bounds given for some actions only; give lower/upper for all "
                                    "(use lower = upper = probs for exact rows)")
    for i, (a_name, t) in enumerate(zip(parts.actions, parts.transitions)):
        check_action_parts(t, f"transitions.{a_name}", states, problems,
                           None if enabled is None else enabled[:, i])
    for label, mask in parts.labels.items():
        if not isinstance(label, str) or not label:
            problems.add("labels", f"label name must be a non-empty string, got {label!r}")
        if np.shape(mask) != (S,) or np.asarray(mask).dtype != bool:
            problems.add(f"labels.{label}", f"expected a boolean mask of shape ({S},), got "
                                            f"{np.asarray(mask).dtype} of shape {np.shape(mask)}")
    belief = np.asarray(parts.initial_belief)
    if belief.shape != (S,) or belief.dtype.kind != "f":
        problems.add("initial.belief", f"expected {S} probabilities, got shape {belief.shape}")
    else:
        check_distribution(belief, problems, "initial.belief", lambda s: f"initial.belief.{states[s]}")
        check_label_names(parts.labels, belief, states, problems)
    if parts.lags is not None:
        check_observation_parts(parts, states, problems)
    elif parts.initial_history is not None and np.size(parts.initial_history):
        problems.add("initial.history", "given, but the model has no observations section (only VAR "
                                        "observations have a history)")
    check_scalars(parts.name, parts.delta, parts.metadata, problems)


def check_model_enabled(parts: Parts, states: list[str], problems: Problems) -> np.ndarray | None:
    """Check the discrete observations and the enabled mask; the mask when any action is disabled."""
    if parts.lags is not None and parts.observation_probs is not None:
        problems.add("observations", "a model has VAR or discrete observations, not both")
        return None
    obs = None
    if parts.observation_probs is not None:
        names = check_names(parts.observation_names, "observations.discrete", problems, "observation")
        if names is None:
            return None
        probs = sp.csr_array(parts.observation_probs)
        if not check_observation_probs(probs, states, names, problems):
            return None
        obs = probs
    if parts.enabled is None:
        return None
    actions = list(parts.actions)
    if len(set(actions)) != len(actions):
        return None  # reported by check_names
    if not check_enabled(parts.enabled, states, actions, problems, var_observations=parts.lags is not None,
                         observations=obs, observation_names=parts.observation_names or ()):
        return None if np.shape(parts.enabled) != (len(states), len(actions)) else np.asarray(parts.enabled)
    return np.asarray(parts.enabled)


def check_action_parts(t: ActionParts, path: str, states: list[str], problems: Problems,
                       enabled: np.ndarray | None = None) -> None:
    S = len(states)
    before = len(problems)
    indptr, indices = np.asarray(t.indptr), np.asarray(t.indices)
    if indptr.shape != (S + 1,) or indptr.dtype.kind not in "iu":
        problems.add(path, f"indptr: expected {S + 1} integers, got {indptr.dtype} of shape {indptr.shape}")
        return
    nnz = int(indptr[-1]) if indptr.size else 0
    if indptr[0] != 0 or np.any(np.diff(indptr) < 0):
        problems.add(path, "indptr must start at 0 and be non-decreasing")
        return
    for kind in ("indices", "probs", "lower", "upper"):
        arr = getattr(t, kind)
        if arr is None:
            continue
        arr = np.asarray(arr)
        want = "iu" if kind == "indices" else "f"
        if arr.shape != (nnz,) or arr.dtype.kind not in want:
            problems.add(path, f"{kind}: expected {nnz} {'integers' if kind == 'indices' else 'floats'}, "
                               f"got {arr.dtype} of shape {arr.shape}")
    if (t.lower is None) != (t.upper is None):
        problems.add(path, "lower and upper bounds must be given together")
    if len(problems) > before:
        return
    bad = np.flatnonzero((indices < 0) | (indices >= S))
    problems.add_capped(bad, lambda j: f"{path}.indices[{j}]",
                        lambda j: f"state index {indices[j]} out of range 0..{S - 1}",
                        summary_path=path, what="indices out of range")
    if bad.size:
        return
    rows = t.entry_rows
    keys = rows.astype(np.int64) * S + indices
    if keys.size and not np.all(keys[1:] > keys[:-1]) and np.unique(keys).size != keys.size:
        problems.add(path, "duplicate (row, column) entries; call sum_duplicates() on the matrix")
        return

    def entry_path(kind: str, j: int) -> str:
        sub = "" if kind == "probs" else f".{kind}"
        return f"{path}{sub}[{rows[j]}][{indices[j]}]"

    check_transition_entries(problems, path, states, probs=np.asarray(t.probs, float),
                             lower=None if t.lower is None else np.asarray(t.lower, float),
                             upper=None if t.upper is None else np.asarray(t.upper, float),
                             entry_rows=rows, entry_path=entry_path, enabled=enabled)


def check_observation_parts(parts: Parts, states: list[str], problems: Problems) -> None:
    S = len(states)
    lags, offsets, covs = (np.asarray(x) for x in (parts.lags, parts.offsets, parts.covs))
    if lags.ndim != 4 or lags.shape[0] != S or lags.shape[2] != lags.shape[3]:
        problems.add("observations", f"lags: expected shape ({S}, r, n, n), got {lags.shape}")
        return
    r, n = lags.shape[1], lags.shape[2]
    shapes_ok = True
    for key, arr, want in (("offset", offsets, (S, n)), ("cov", covs, (S, n, n))):
        if arr.shape != want:
            problems.add("observations", f"{key}: expected shape {want}, got {arr.shape}")
            shapes_ok = False
    if n < 1:
        problems.add("observations.dim", "observation dimension must be at least 1")
        shapes_ok = False
    if not shapes_ok:
        return
    check_modes(problems, lambda s: f"observations.modes.{states[s]}", lags=lags.astype(float),
                offsets=offsets.astype(float), covs=covs.astype(float), summary_path="observations.modes")
    hist = parts.initial_history
    if hist is not None:
        hist = np.asarray(hist)
        if hist.shape != (r, n):
            problems.add("initial.history", f"wrong shape: expected {r}×{n} (order × dim), got {hist.shape}")
        else:
            check_finite(hist.astype(float), "initial.history", problems, "observation")


def check_scalars(name: object, delta: object, metadata: object, problems: Problems) -> None:
    if not isinstance(name, str):
        problems.add("name", f"expected a string, got {json_type(name)}")
    if delta is not None:
        if isinstance(delta, bool) or not isinstance(delta, (int, float, np.floating)):
            problems.add("delta", f"expected a number in (0, 1) or null, got {json_type(delta)}")
        elif not 0.0 < float(delta) < 1.0:
            problems.add("delta", f"confidence parameter must lie in (0, 1), got {fmt(delta)}")
    if not isinstance(metadata, Mapping):
        problems.add("metadata", f"expected an object, got {json_type(metadata)}")
    else:
        try:
            json.dumps(dict(metadata))
        except (TypeError, ValueError) as err:
            problems.add("metadata", f"not JSON-serialisable ({err}); use plain numbers, strings, lists, objects")


def build(parts: Parts) -> VarPomdp:
    """Assemble a checked :class:`Parts` (no further validation)."""
    S = len(parts.states)
    point, lower, upper = [], [], []
    interval = any(t.lower is not None for t in parts.transitions)
    for t in parts.transitions:
        m = sp.csr_array((np.asarray(t.probs, float), t.indices, t.indptr), shape=(S, S))
        point.append(m)
        if interval:
            # Share the index arrays of the point matrix (contract of VarPomdp).
            lower.append(sp.csr_array((np.asarray(t.lower, float), m.indices, m.indptr), shape=(S, S)))
            upper.append(sp.csr_array((np.asarray(t.upper, float), m.indices, m.indptr), shape=(S, S)))
    obs = None
    if parts.lags is not None:
        obs = ObservationModel(lags=parts.lags, offsets=parts.offsets, covs=parts.covs)
    elif parts.observation_probs is not None:
        obs = DiscreteObservations(parts.observation_names, parts.observation_probs)
    return VarPomdp(
        states=tuple(parts.states), actions=tuple(parts.actions), transitions=tuple(point),
        labels=dict(parts.labels), initial_belief=parts.initial_belief, observations=obs,
        initial_history=parts.initial_history if obs is not None else None,
        transitions_lower=tuple(lower) if interval else None,
        transitions_upper=tuple(upper) if interval else None,
        name=parts.name, delta=None if parts.delta is None else float(parts.delta),
        metadata=dict(parts.metadata), enabled=parts.enabled)


def parts_of(model: VarPomdp, problems: Problems) -> Parts | None:
    """The arrays of an in-memory model, for :func:`check_parts`; None on structural problems."""
    S = model.num_states
    for i, t in enumerate(model.transitions):
        if t.shape != (S, S):
            problems.add(f"transitions[{i}]", f"wrong shape: expected {S}×{S}, got {t.shape[0]}×{t.shape[1]}")
    bounds = (model.transitions_lower, model.transitions_upper)
    if (bounds[0] is None) != (bounds[1] is None):
        problems.add("transitions", "transitions_lower and transitions_upper must be given together")
    elif bounds[0] is not None:
        for kind, bound in zip(("lower", "upper"), bounds):
            if len(bound) != len(model.transitions):
                problems.add(f"transitions_{kind}", f"expected {len(model.transitions)} matrices, got {len(bound)}")
                continue
            for i, (t, b) in enumerate(zip(model.transitions, bound)):
                b = sp.csr_array(b)
                if b.shape != t.shape or not np.array_equal(b.indptr, t.indptr) or \
                        not np.array_equal(b.indices, t.indices):
                    problems.add(f"transitions_{kind}[{i}]",
                                 "must have the same indptr/indices as the point matrix "
                                 "(same sparsity pattern, explicit zeros kept)")
    if problems:
        return None
    transitions = []
    for i, t in enumerate(model.transitions):
        low = upp = None
        if bounds[0] is not None:
            low, upp = sp.csr_array(bounds[0][i]).data, sp.csr_array(bounds[1][i]).data
        transitions.append(ActionParts(t.indptr, t.indices, t.data, low, upp))
    obs = model.observations if model.has_var_observations else None
    discrete = model.observations if model.is_discrete_pomdp else None
    return Parts(
        states=list(model.states), actions=list(model.actions), transitions=transitions,
        labels=dict(model.labels), initial_belief=model.initial_belief,
        lags=None if obs is None else obs.lags, offsets=None if obs is None else obs.offsets,
        covs=None if obs is None else obs.covs,
        initial_history=model.initial_history if obs is not None else None,
        name=model.name, delta=model.delta, metadata=model.metadata,
        enabled=model.enabled,
        observation_names=None if discrete is None else list(discrete.names),
        observation_probs=None if discrete is None else discrete.probs)
