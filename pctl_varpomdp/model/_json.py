"""The JSON model format ``var-pomdp/1``: dict <-> :class:`VarPomdp`.

Top-level keys (others are errors): ``format`` = "var-pomdp/1", ``states``,
``actions``, ``transitions``, ``initial`` (required); ``name``, ``labels``
(label -> state names), ``observations``, ``delta``, ``metadata`` (optional).

``transitions.<action>`` is a dense matrix (list of S rows), a dense object
``{"probs": M, "lower": M, "upper": M}``, or the sparse form
``{"rows", "cols", "probs"[, "lower", "upper"]}`` with 0-based state indices
(any order; duplicates are errors; explicit zeros are stored entries).  Dense
forms store the entries non-zero in probs, lower or upper.  When any action
has bounds, actions without bounds are exact (lower = upper = probs).

``initial.belief`` is state -> probability (missing = 0) or a list of S
numbers; ``initial.history`` r vectors, oldest first (default zeros).
``observations`` = ``{dim, order, modes: {state: {lags, offset, cov}}}`` (VAR
emissions) or ``{discrete: [names], probs: {state: name | {name: p} | [Z numbers]}}``
(a classic POMDP: the probability of each observation on entering the state, a
name meaning probability 1); no observations section means fully observable.
``enabled`` (optional) = ``{state: [action names]}``: the actions available in
the listed states (states not listed enable every action); a disabled pair has
no transition entries (an all-zero dense row, no sparse entries).

Parsing checks each section with the path of the offending JSON value and
collects every problem before raising one :class:`ModelError`.
"""

from __future__ import annotations

import json
import re
from typing import Mapping

import numpy as np
import scipy.sparse as sp

from ..errors import ModelError
from ..model.varpomdp import VarPomdp
from ._arrays import to_array
from ._checks import (Problems, check_distribution, check_enabled, check_finite, check_label_names, check_modes,
                      check_names,
                      check_observation_probs, check_transition_entries, json_repr, json_type)
from ._parts import ActionParts, Parts, build, check_scalars, csr_pattern

FORMAT = "var-pomdp/1"
TOP_LEVEL_KEYS = ("format", "name", "states", "actions", "labels", "enabled", "transitions", "initial",
                  "observations", "delta", "metadata")
REQUIRED_KEYS = ("format", "states", "actions", "transitions", "initial")
DENSE_MAX_STATES = 16  # model_to_dict writes dense matrices up to this many states


class _DuplicateKeys(dict):
    """A JSON object that had repeated keys (the last value wins, as in ``json``)."""

    duplicates: tuple[str, ...] = ()


def _object_hook(pairs):
    obj = dict(pairs)
    if len(obj) == len(pairs):
        return obj
    out = _DuplicateKeys(obj)
    seen: set[str] = set()
    out.duplicates = tuple(k for k, _ in pairs if k in seen or seen.add(k))
    return out


def loads(text: str, source: str | None) -> object:
    """Parse JSON text, turning syntax errors into a positioned ModelError."""
    try:
        return json.loads(text, object_pairs_hook=_object_hook)
    except json.JSONDecodeError as err:
        raise ModelError([("", f"not valid JSON: {err.msg} at line {err.lineno}, column {err.colno}")],
                         source=source) from None
    except RecursionError:
        raise ModelError([("", "not valid JSON: nesting too deep")], source=source) from None


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def check_object(value: object, path: str, problems: Problems, allowed: tuple[str, ...] | None,
         required: tuple[str, ...] = ()) -> dict | None:
    """Check that ``value`` is an object with only ``allowed`` keys (None: any) and all ``required`` ones."""
    if not isinstance(value, dict):
        problems.add(path, f"expected an object, got {json_type(value)}")
        return None
    for key in getattr(value, "duplicates", ()):
        problems.add(_join(path, key), "duplicate key (each key may appear once)")
    if allowed is not None:
        allowed_set = set(allowed)
        shown = ", ".join(allowed[:20]) + (", ..." if len(allowed) > 20 else "")
        for key in value:
            if key not in allowed_set:
                problems.add(_join(path, key), f"unknown key; allowed keys: {shown}")
    for key in required:
        if key not in value:
            problems.add(_join(path, key), "required key is missing")
    return value


def _int(value: object, path: str, problems: Problems, minimum: int) -> int | None:
    if isinstance(value, bool) or not isinstance(value, int):
        problems.add(path, f"expected an integer >= {minimum}, got {json_repr(value)}")
        return None
    if value < minimum:
        problems.add(path, f"must be at least {minimum}, got {value}")
        return None
    return value


# -- reading ------------------------------------------------------------------

NUMERIC_SECTIONS = ("transitions", "initial", "observations")
_PLAIN_SCALARS = frozenset({int, float, str, type(None)})  # JSON values that hold no boolean


def may_hold_booleans(text: str) -> bool:
    """Cheap pre-check on JSON text: could it contain ``true``/``false`` anywhere?"""
    return "true" in text or "false" in text


def _booleans_as_numbers(obj: dict) -> list[str]:
    """JSON paths of booleans inside the numeric sections.

    ``json`` gives ``True == 1`` and numpy silently turns ``[true, 0, 0]`` into
    ``[1.0, 0.0, 0.0]``, so a boolean in a matrix would otherwise load as a number.
    """
    found: list[str] = []
    stack = [(obj[key], key) for key in reversed(NUMERIC_SECTIONS) if key in obj]
    while stack:
        node, path = stack.pop()
        if isinstance(node, bool):
            found.append(path)
        elif isinstance(node, dict):
            if not set(map(type, node.values())) <= _PLAIN_SCALARS:
                stack.extend((v, _join(path, str(k))) for k, v in reversed(list(node.items()))
                             if isinstance(v, (bool, dict, list)))
        elif isinstance(node, list):
            # the bulk (rows of numbers) is skipped after one C-level pass, without building paths
            if not set(map(type, node)) <= _PLAIN_SCALARS:
                stack.extend((v, f"{path}[{i}]") for i, v in reversed(list(enumerate(node)))
                             if isinstance(v, (bool, dict, list)))
    return found


def _at(obj, path: str):
    """The value at a JSON path built by :func:`_booleans_as_numbers`."""
    node = obj
    for key, index in re.findall(r"([^.\[\]]+)|\[(\d+)\]", path):
        node = node[int(index)] if index else node[key]
    return node


def _without_echoes(items: list, flagged: list[str]) -> list:
    """Drop later messages about a flagged boolean itself or its row (e.g. "row sums to 1.8")."""
    if not flagged:
        return items
    first = set(flagged)
    echoes = first | {p.rsplit("[", 1)[0] for p in flagged if p.endswith("]")}
    out, seen = [], set()
    for path, message in items:
        if path in echoes and not (path in first and message.startswith("expected a number, got")):
            continue
        if (path, message) not in seen:  # the array check may name the same boolean again
            seen.add((path, message))
            out.append((path, message))
    return out


def from_dict(obj: object, *, source: str | None = None, booleans: bool = True) -> VarPomdp:
    """Validate a JSON-like model object; ``booleans=False`` skips the walk for booleans in numbers."""
    if not isinstance(obj, dict):
        raise ModelError([("", f"the top level must be a JSON object, got {json_type(obj)}")], source=source)
    problems = Problems()
    check_object(obj, "", problems, TOP_LEVEL_KEYS, REQUIRED_KEYS)
    flagged = _booleans_as_numbers(obj) if booleans else []
    if flagged:
        problems.add_capped(np.arange(len(flagged)), lambda k: flagged[k],
                            lambda k: f"expected a number, got {json_repr(_at(obj, flagged[k]))}",
                            summary_path=flagged[0].split(".")[0].split("[")[0], what="booleans in numbers")
    if "format" in obj and obj["format"] != FORMAT:
        problems.add("format", f"unsupported format {json_repr(obj['format'])}, expected {FORMAT!r}")
    states = check_names(obj["states"], "states", problems, "state") if "states" in obj else None
    actions = check_names(obj["actions"], "actions", problems, "action") if "actions" in obj else None
    index = None if states is None else {name: i for i, name in enumerate(states)}

    labels = _labels(obj.get("labels", {}), index, problems)
    enabled = None
    if "enabled" in obj and states is not None and actions is not None:
        enabled = _enabled(obj["enabled"], states, actions, index, problems)
    transitions = None
    if "transitions" in obj and states is not None and actions is not None:
        transitions = _transitions(obj["transitions"], states, actions, problems, enabled)
    raw_obs = obj.get("observations")
    discrete = isinstance(raw_obs, dict) and "discrete" in raw_obs
    obs = disc = None
    if discrete:
        disc = _discrete_observations(raw_obs, states, problems)
    elif "observations" in obj:
        obs = _observations(raw_obs, states, problems)
    if enabled is not None and actions is not None and (disc is not None or not discrete):
        check_enabled(enabled, states, actions, problems, var_observations="observations" in obj and not discrete,
                      observations=None if disc is None else disc[1],
                      observation_names=() if disc is None else disc[0])
    belief = history = None
    if "initial" in obj:
        belief, history = _initial(obj["initial"], states, index, obs, "observations" in obj and not discrete,
                                   problems, "discrete" if discrete else None)
    if states is not None:
        check_label_names(labels, belief, states, problems)
    check_scalars(obj.get("name", ""), obj.get("delta"), obj.get("metadata", {}), problems)
    if problems:
        raise ModelError(_without_echoes(problems.items, flagged), source=source)
    lags, offsets, covs = obs if obs is not None else (None, None, None)
    return build(Parts(states=states, actions=actions, transitions=transitions, labels=labels,
                       initial_belief=belief, lags=lags, offsets=offsets, covs=covs,
                       initial_history=history, name=obj.get("name", ""),
                       delta=obj.get("delta"), metadata=dict(obj.get("metadata", {})), enabled=enabled,
                       observation_names=None if disc is None else disc[0],
                       observation_probs=None if disc is None else disc[1]))


def _enabled(value: object, states: list[str], actions: list[str], index: dict[str, int],
             problems: Problems) -> np.ndarray | None:
    """``{state: [action names]}`` -> (S, A) mask; states not listed enable every action."""
    value = check_object(value, "enabled", problems, allowed=None)
    if value is None:
        return None
    before = len(problems)
    act_index = {a: i for i, a in enumerate(actions)}
    out = np.ones((len(states), len(actions)), dtype=bool)
    for name, listed in value.items():
        path = f"enabled.{name}"
        if name not in index:
            problems.add(path, "unknown state (not in states)")
            continue
        if not isinstance(listed, list):
            problems.add(path, f"expected a list of action names, got {json_type(listed)}")
            continue
        row = np.zeros(len(actions), dtype=bool)
        for i, a in enumerate(listed):
            if not isinstance(a, str) or a not in act_index:
                problems.add(f"{path}[{i}]", f"unknown action {json_repr(a)} (not in actions)")
            elif row[act_index[a]]:
                problems.add(f"{path}[{i}]", f"action {a!r} listed twice")
            else:
                row[act_index[a]] = True
        out[index[name]] = row
    return out if len(problems) == before else None


def _every_state_once(section: dict, path: str, states: list[str], problems: Problems, missing_message: str) -> bool:
    """A per-state object: report keys that are not states and the states without a key
    (True when no state is missing)."""
    known = set(states)
    for key in section:
        if key not in known:
            problems.add(f"{path}.{key}", "unknown state (not in states)")
    missing = [s for s in states if s not in section]
    if missing:
        shown = ", ".join(missing[:10]) + (f" and {len(missing) - 10} more" if len(missing) > 10 else "")
        problems.add(path, missing_message.format(shown))
    return not missing


def _discrete_observations(value: dict, states: list[str] | None, problems: Problems):
    """``{discrete: [names], probs: {state: name | {name: p} | [Z numbers]}}`` -> (names, (S, Z) CSR)."""
    value = check_object(value, "observations", problems, ("discrete", "probs"), ("discrete", "probs"))
    if value is None or "discrete" not in value or "probs" not in value:
        return None
    names = check_names(value["discrete"], "observations.discrete", problems, "observation")
    probs = check_object(value["probs"], "observations.probs", problems, None)
    if names is None or probs is None or states is None:
        return None
    before = len(problems)
    _every_state_once(probs, "observations.probs", states, problems,
                      "no observation probabilities for state(s) {}; every state needs an entry "
                      "(an observation name means probability 1)")
    if len(problems) > before:
        return None
    z_index = {z: i for i, z in enumerate(names)}
    Z = len(names)
    rows, cols, data = [], [], []
    for s, st in enumerate(states):
        entry, path = probs[st], f"observations.probs.{st}"
        if isinstance(entry, str):
            if entry not in z_index:
                problems.add(path, f"unknown observation {json_repr(entry)} (not in observations.discrete)")
                continue
            rows.append(s), cols.append(z_index[entry]), data.append(1.0)
        elif isinstance(entry, dict):
            check_object(entry, path, problems, None)
            for z, p in entry.items():
                if z not in z_index:
                    problems.add(f"{path}.{z}", "unknown observation (not in observations.discrete)")
                elif isinstance(p, bool) or not isinstance(p, (int, float)):
                    problems.add(f"{path}.{z}", f"expected a probability, got {json_repr(p)}")
                else:
                    rows.append(s), cols.append(z_index[z]), data.append(float(p))
        elif isinstance(entry, list):
            arr = to_array(entry, path, problems, (Z,), what="probability")
            if arr is not None:
                nz = np.flatnonzero(arr != 0)
                rows.extend([s] * nz.size), cols.extend(nz.tolist()), data.extend(arr[nz].tolist())
        else:
            problems.add(path, f"expected an observation name, an object (name -> probability) or a list of "
                               f"{Z} probabilities, got {json_type(entry)}")
    if len(problems) > before:
        return None
    m = sp.csr_array((np.asarray(data, float), (np.asarray(rows, np.int64), np.asarray(cols, np.int64))),
                     shape=(len(states), Z))
    if not check_observation_probs(m, states, names, problems):
        return None
    return names, m


def _labels(value: object, index: dict[str, int] | None, problems: Problems) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    value = check_object(value, "labels", problems, allowed=None)
    if value is None:
        return out
    for label, members in value.items():
        path = f"labels.{label}"
        if not label:
            problems.add("labels", "label names must be non-empty strings")
        if not isinstance(members, list):
            problems.add(path, f"expected a list of state names, got {json_type(members)}")
            continue
        if index is None:
            continue
        arr = np.asarray([index.get(m, -1) if isinstance(m, str) else -1 for m in members], dtype=np.int64)
        problems.add_capped(np.flatnonzero(arr < 0), lambda i, path=path: f"{path}[{i}]",
                            lambda i, members=members: f"unknown state {json_repr(members[i])} (not in states)",
                            summary_path=path, what="unknown states")
        mask = np.zeros(len(index), dtype=bool)
        mask[arr[arr >= 0]] = True
        out[label] = mask
    return out


def _transitions(value: object, states: list[str], actions: list[str], problems: Problems,
                 enabled: np.ndarray | None = None):
    value = check_object(value, "transitions", problems, allowed=tuple(actions), required=tuple(actions))
    if value is None:
        return None
    out = [_action(value[a], f"transitions.{a}", states, problems, None if enabled is None else enabled[:, i])
           if a in value else None for i, a in enumerate(actions)]
    if any(t is None for t in out):
        return None
    if any(t.lower is not None for t in out):
        # Actions given without bounds are exact: lower = upper = point.
        for t in out:
            if t.lower is None:
                t.lower, t.upper = t.probs, t.probs
    return out


def _action(value: object, path: str, states: list[str], problems: Problems,
            enabled: np.ndarray | None = None) -> ActionParts | None:
    S = len(states)
    if isinstance(value, list):
        return _dense(path, states, problems, {"probs": value}, plain=True, enabled=enabled)
    if not isinstance(value, dict):
        problems.add(path, f"expected a matrix (list of rows) or an object with rows/cols/probs, "
                           f"got {json_type(value)}")
        return None
    sparse = "rows" in value or "cols" in value
    allowed = ("rows", "cols", "probs", "lower", "upper") if sparse else ("probs", "lower", "upper")
    required = ("rows", "cols", "probs") if sparse else ("probs",)
    before = len(problems)
    check_object(value, path, problems, allowed, required)
    if ("lower" in value) != ("upper" in value):
        problems.add(path, "give both 'lower' and 'upper' interval bounds, or neither")
    if len(problems) > before:
        return None
    if not sparse:
        return _dense(path, states, problems, value, plain=False, enabled=enabled)

    rows = to_array(value["rows"], f"{path}.rows", problems, (None,), integer=True, what="state index")
    cols = to_array(value["cols"], f"{path}.cols", problems, (None,), integer=True, what="state index")
    m = None if rows is None else rows.shape[0]
    if rows is not None and cols is not None and cols.shape[0] != m:
        problems.add(f"{path}.cols", f"expected {m} entries (as many as rows), got {cols.shape[0]}")
        return None
    data = {k: to_array(value[k], f"{path}.{k}", problems, (m,)) for k in ("probs", "lower", "upper")
            if k in value}
    if rows is None or cols is None or any(v is None for v in data.values()):
        return None
    for key, arr in (("rows", rows), ("cols", cols)):
        bad = np.flatnonzero((arr < 0) | (arr >= S))
        problems.add_capped(bad, lambda k, key=key: f"{path}.{key}[{k}]",
                            lambda k, arr=arr: f"state index {arr[k]} out of range 0..{S - 1}",
                            summary_path=path, what=f"out-of-range indices in {key}")
    if len(problems) > before:
        return None
    pattern = csr_pattern(rows, cols, S, problems, path, lambda k: f"{path}.rows[{k}]")
    if pattern is None:
        return None
    order, indptr, indices = pattern
    t = ActionParts(indptr, indices, data["probs"][order],
                    data["lower"][order] if "lower" in data else None,
                    data["upper"][order] if "upper" in data else None)
    check_transition_entries(problems, path, states, probs=t.probs, lower=t.lower, upper=t.upper,
                             entry_rows=rows[order], entry_path=lambda kind, j: f"{path}.{kind}[{order[j]}]",
                             enabled=enabled)
    return t


def _dense(path: str, states: list[str], problems: Problems, value: dict, *, plain: bool,
           enabled: np.ndarray | None = None) -> ActionParts | None:
    """Dense matrices: entries that are zero in all of probs/lower/upper are not stored."""
    S = len(states)
    mats = {}
    for key in ("probs", "lower", "upper"):
        if key in value:
            mats[key] = to_array(value[key], path if plain else f"{path}.{key}", problems, (S, S))
    if any(m is None for m in mats.values()):
        return None
    stored = np.zeros((S, S), dtype=bool)
    for m in mats.values():
        stored |= m != 0  # NaN != 0, so non-finite entries are kept and reported
    rows, cols = np.nonzero(stored)
    index_dtype = np.int32 if S < 2**31 - 1 else np.int64
    indptr = np.zeros(S + 1, dtype=index_dtype)
    np.cumsum(stored.sum(axis=1), out=indptr[1:])
    t = ActionParts(indptr, cols.astype(index_dtype), mats["probs"][rows, cols],
                    mats["lower"][rows, cols] if "lower" in mats else None,
                    mats["upper"][rows, cols] if "upper" in mats else None)

    def entry_path(kind: str, j: int) -> str:
        return f"{path}{'' if plain else '.' + kind}[{rows[j]}][{cols[j]}]"

    check_transition_entries(problems, path, states, probs=t.probs, lower=t.lower, upper=t.upper,
                             entry_rows=rows, entry_path=entry_path, enabled=enabled)
    return t


def _observations(value: object, states: list[str] | None, problems: Problems):
    """-> (lags (S,r,n,n), offsets (S,n), covs (S,n,n)) or None."""
    value = check_object(value, "observations", problems, ("dim", "order", "modes"), ("dim", "order", "modes"))
    if value is None:
        return None
    n = _int(value["dim"], "observations.dim", problems, 1) if "dim" in value else None
    r = _int(value["order"], "observations.order", problems, 0) if "order" in value else None
    modes = value.get("modes")
    if "modes" not in value or check_object(modes, "observations.modes", problems, None) is None:
        return None
    if states is None:
        return None
    complete = _every_state_once(modes, "observations.modes", states, problems,
                                 "no observation mode for state(s) {}; every state needs one")
    ok = n is not None and r is not None and complete
    fields = {"lags": [], "offset": [], "cov": []}
    for s in states:
        mode = check_object(modes.get(s), f"observations.modes.{s}", problems, ("lags", "offset", "cov"),
                    ("lags", "offset", "cov")) if s in modes else None
        if mode is None or any(k not in mode for k in fields):
            ok = False
            continue
        for k in fields:
            fields[k].append(mode[k])
    if not ok:
        return None
    stacked = {}
    for key, shape in (("lags", (r, n, n)), ("offset", (n,)), ("cov", (n, n))):
        stacked[key] = _stack(fields[key], key, states, shape, problems)
    if any(v is None for v in stacked.values()):
        return None
    if not check_modes(problems, lambda s: f"observations.modes.{states[s]}", lags=stacked["lags"],
                       offsets=stacked["offset"], covs=stacked["cov"], summary_path="observations.modes"):
        return None
    return stacked["lags"], stacked["offset"], stacked["cov"]


def _stack(values: list, key: str, states: list[str], shape: tuple, problems: Problems) -> np.ndarray | None:
    """Stack per-mode values to (S, *shape): one np.asarray when well formed, else per-mode diagnostics."""
    if all(d > 0 for d in shape):
        try:
            arr = np.asarray(values, dtype=float)
            if arr.shape == (len(states),) + shape:
                return arr
        except (ValueError, TypeError):
            pass
    before = len(problems)
    out = [to_array(v, f"observations.modes.{s}.{key}", problems, shape) for s, v in zip(states, values)]
    if len(problems) > before:
        return None
    return np.stack(out) if out else np.zeros((0,) + shape)


def _initial(value: object, states: list[str] | None, index: dict[str, int] | None, obs,
             has_obs_section: bool, problems: Problems, obs_kind: str | None = None):
    value = check_object(value, "initial", problems, ("belief", "history"), ("belief",))
    if value is None or states is None:
        return None, None
    belief = None
    raw = value.get("belief")
    if isinstance(raw, dict):
        check_object(raw, "initial.belief", problems, None)
        belief = np.zeros(len(states))
        good = True
        for name, p in raw.items():
            if name not in index:
                problems.add(f"initial.belief.{name}", "unknown state (not in states)")
                good = False
            elif isinstance(p, bool) or not isinstance(p, (int, float)):
                problems.add(f"initial.belief.{name}", f"expected a probability, got {json_repr(p)}")
                good = False
            else:
                belief[index[name]] = p
        if good:
            check_distribution(belief, problems, "initial.belief", lambda s: f"initial.belief.{states[s]}")
    elif "belief" in value:
        if isinstance(raw, list):
            belief = to_array(raw, "initial.belief", problems, (len(states),), what="probability")
            if belief is not None:
                check_distribution(belief, problems, "initial.belief", lambda s: f"initial.belief[{s}]")
        else:
            problems.add("initial.belief", f"expected an object (state name -> probability) or a list of "
                                           f"{len(states)} probabilities, got {json_type(raw)}")
    history = None
    if "history" in value:
        if not has_obs_section:
            if value["history"] != []:
                problems.add("initial.history", "given, but the model has no observations section "
                                                "(a fully observable model has no observation history)"
                             if obs_kind is None else "given, but discrete observations have no history "
                                                      "(only VAR observations do)")
        elif obs is not None:
            r, n = obs[0].shape[1], obs[0].shape[2]
            history = to_array(value["history"], "initial.history", problems, (r, n), what="observation")
            if history is not None:
                check_finite(history, "initial.history", problems, "observation")
    return belief, history


# -- writing ------------------------------------------------------------------

def to_dict(model: VarPomdp, *, dense: bool | None = None, plain: bool = True) -> dict:
    """The ``var-pomdp/1`` object of ``model``.

    ``plain=False`` leaves the sparse arrays as 1-D numpy arrays, which
    :func:`write` turns into JSON one at a time (bounded peak memory).

    ``dense=None`` writes dense matrices for models with at most
    DENSE_MAX_STATES states whose stored entries are all non-zero in the point
    or a bound matrix (so the sparsity pattern survives), else the sparse form.
    """
    states = list(model.states)
    if dense is None:
        dense = model.num_states <= DENSE_MAX_STATES and not _has_stored_zeros(model)
    transitions = {}
    for i, a in enumerate(model.actions):
        t = model.transitions[i]
        mats = {"probs": t}
        if model.is_interval:
            mats["lower"], mats["upper"] = model.transitions_lower[i], model.transitions_upper[i]
        if dense:
            out = {k: m.toarray().tolist() for k, m in mats.items()}
            transitions[a] = out["probs"] if len(out) == 1 else out
        else:
            rows = np.repeat(np.arange(model.num_states), np.diff(t.indptr))
            entry = {"rows": rows, "cols": t.indices}
            entry.update({k: m.data for k, m in mats.items()})
            if plain:
                entry = {k: v.tolist() for k, v in entry.items()}
            transitions[a] = entry
    belief = model.initial_belief
    out: dict = {
        "format": FORMAT,
        "name": model.name,
        "states": states,
        "actions": list(model.actions),
        "labels": {k: [states[i] for i in np.flatnonzero(m).tolist()] for k, m in model.labels.items()},
    }
    if not model.all_enabled:
        actions = np.asarray(model.actions, dtype=object)
        out["enabled"] = {states[s]: actions[model.enabled[s]].tolist()
                          for s in np.flatnonzero(~model.enabled.all(axis=1)).tolist()}
    out.update({
        "transitions": transitions,
        "initial": {"belief": {states[i]: float(belief[i]) for i in np.flatnonzero(belief).tolist()}},
    })
    obs = model.observations
    if model.is_discrete_pomdp:
        out["observations"] = {"discrete": list(obs.names), "probs": _discrete_probs(model)}
    elif obs is not None:
        out["initial"]["history"] = model.initial_history.tolist()
        lags, offsets, covs = obs.lags.tolist(), obs.offsets.tolist(), obs.covs.tolist()
        out["observations"] = {
            "dim": obs.dim, "order": obs.order,
            "modes": {s: {"lags": lags[i], "offset": offsets[i], "cov": covs[i]} for i, s in enumerate(states)},
        }
    if model.delta is not None:
        out["delta"] = float(model.delta)
    if model.metadata:
        out["metadata"] = _plain(model.metadata)
    return out


def _discrete_probs(model: VarPomdp) -> dict:
    """state -> observation name (one-hot rows) or {name: probability} (stored entries)."""
    obs = model.observations
    m, names = obs.probs, obs.names
    out = {}
    for s, st in enumerate(model.states):
        lo, hi = m.indptr[s], m.indptr[s + 1]
        if hi - lo == 1 and m.data[lo] == 1.0:
            out[st] = names[m.indices[lo]]
        else:
            out[st] = {names[z]: float(p) for z, p in zip(m.indices[lo:hi].tolist(), m.data[lo:hi].tolist())}
    return out


def _has_stored_zeros(model: VarPomdp) -> bool:
    for i, t in enumerate(model.transitions):
        nonzero = t.data != 0
        if model.is_interval:
            nonzero |= (model.transitions_lower[i].data != 0) | (model.transitions_upper[i].data != 0)
        if not nonzero.all():
            return True
    return False


def _plain(obj: object) -> object:
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def dumps(obj: object) -> str:
    """Indented JSON with every array of scalars on one line (floats as repr: exact round trip)."""
    parts: list[str] = []
    write(obj, parts.append)
    return "".join(parts)


def write(obj: object, emit) -> None:
    """Stream :func:`dumps` output to ``emit(str)``; 1-D numpy arrays are written as number lists."""
    _dump(obj, 0, emit)
    emit("\n")


def _dump(obj: object, level: int, emit) -> None:
    pad = "  " * (level + 1)
    if isinstance(obj, dict) and obj:
        emit("{")
        for i, (k, v) in enumerate(obj.items()):
            emit(("," if i else "") + "\n" + pad + json.dumps(k) + ": ")
            _dump(v, level + 1, emit)
        emit("\n" + "  " * level + "}")
    elif isinstance(obj, list) and obj and (isinstance(obj[0], (list, dict)) or isinstance(obj[-1], (list, dict))):
        emit("[")
        for i, v in enumerate(obj):
            emit(("," if i else "") + "\n" + pad)
            _dump(v, level + 1, emit)
        emit("\n" + "  " * level + "]")
    elif isinstance(obj, np.ndarray):
        # Chunks keep the temporary Python list small for multi-million-entry arrays.
        chunk = 1 << 16
        emit("[")
        for start in range(0, obj.size, chunk):
            text = json.dumps(obj[start:start + chunk].tolist())[1:-1]
            emit(("" if start == 0 else ", ") + text)
        emit("]")
    else:
        emit(json.dumps(obj))
