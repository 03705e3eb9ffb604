"""The ``.npz`` model format: the JSON content as arrays plus a JSON header.

Entries: ``header`` (uint8, UTF-8 JSON with format, name, states, actions,
label names, delta, metadata, interval, observed), ``labels`` (L, S) bool,
``initial_belief`` (S,), per action i ``t{i}_indptr``, ``t{i}_indices``,
``t{i}_probs`` and, for interval models, ``t{i}_lower``, ``t{i}_upper``; for
VAR models ``lags`` (S, r, n, n), ``offsets`` (S, n), ``covs`` (S, n, n),
``initial_history`` (r, n).  Optional: header ``observation_names`` with
entries ``obs_indptr``, ``obs_indices``, ``obs_probs`` (discrete observations,
an (S, Z) CSR array); entry ``enabled`` (S, A) bool when some action is
disabled somewhere.
"""

from __future__ import annotations

import json
import zipfile

import numpy as np
import scipy.sparse as sp

from ..errors import ModelError
from ..model.varpomdp import VarPomdp
from ._checks import Problems, json_repr
from ._json import FORMAT, check_object, loads
from ._parts import ActionParts, Parts, build, check_parts

HEADER_KEYS = ("format", "name", "states", "actions", "labels", "delta", "metadata", "interval", "observed")
OPTIONAL_HEADER_KEYS = ("observation_names",)


def save_npz(model: VarPomdp, fh, *, compress: bool = False) -> None:
    """Write the archive into the binary file object ``fh`` (the caller makes the write atomic)."""
    header = {
        "format": FORMAT, "name": model.name, "states": list(model.states), "actions": list(model.actions),
        "labels": list(model.labels), "delta": model.delta, "metadata": dict(model.metadata),
        "interval": model.is_interval, "observed": model.has_var_observations,
    }
    if model.is_discrete_pomdp:
        header["observation_names"] = list(model.observations.names)
    arrays = {
        "header": np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8),
        "labels": np.stack([model.labels[k] for k in model.labels]) if model.labels
        else np.zeros((0, model.num_states), dtype=bool),
        "initial_belief": model.initial_belief,
    }
    for i, t in enumerate(model.transitions):
        arrays[f"t{i}_indptr"], arrays[f"t{i}_indices"], arrays[f"t{i}_probs"] = t.indptr, t.indices, t.data
        if model.is_interval:
            arrays[f"t{i}_lower"] = model.transitions_lower[i].data
            arrays[f"t{i}_upper"] = model.transitions_upper[i].data
    obs = model.observations
    if model.has_var_observations:
        arrays.update(lags=obs.lags, offsets=obs.offsets, covs=obs.covs, initial_history=model.initial_history)
    elif model.is_discrete_pomdp:
        arrays.update(obs_indptr=obs.probs.indptr, obs_indices=obs.probs.indices, obs_probs=obs.probs.data)
    if not model.all_enabled:
        arrays["enabled"] = model.enabled
    (np.savez_compressed if compress else np.savez)(fh, **arrays)


def load_npz(path, source: str) -> VarPomdp:
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise ModelError([("", f"not a readable .npz archive ({err})")], source=source) from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ModelError([("", "a single .npy array, not an .npz model archive")], source=source)
    with archive:
        return _read(archive, source)


def _read(archive, source: str) -> VarPomdp:
    problems = Problems()

    def get(key: str, required: bool = True):
        if key not in archive.files:
            if required:
                problems.add(f"npz:{key}", "entry is missing")
            return None
        try:
            return archive[key]
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            problems.add(f"npz:{key}", f"cannot read entry ({err})")
            return None

    raw = get("header")
    if raw is None:
        raise ModelError(problems.items + [("", "not a model archive written by save_model")], source=source)
    try:
        header = loads(bytes(np.asarray(raw, dtype=np.uint8)).decode("utf-8"), source)
    except (UnicodeDecodeError, ValueError):
        raise ModelError([("npz:header", "not UTF-8 JSON text")], source=source) from None
    if check_object(header, "", problems, HEADER_KEYS + OPTIONAL_HEADER_KEYS, HEADER_KEYS) is None or problems:
        raise ModelError(problems.items, source=source)
    if header["format"] != FORMAT:
        problems.add("format", f"unsupported format {json_repr(header['format'])}, expected {FORMAT!r}")
    actions = header["actions"] if isinstance(header["actions"], list) else []
    label_names = header["labels"] if isinstance(header["labels"], list) else []
    masks = get("labels")
    labels = {}
    if masks is not None:
        if masks.ndim != 2 or masks.shape[0] != len(label_names):
            problems.add("labels", f"expected {len(label_names)} label masks, got an array of shape {masks.shape}")
        else:
            labels = dict(zip(label_names, masks))
    transitions = []
    for i in range(len(actions)):
        arrs = [get(f"t{i}_{k}") for k in ("indptr", "indices", "probs")]
        bounds = [get(f"t{i}_{k}", bool(header["interval"])) for k in ("lower", "upper")]
        if any(a is None for a in arrs):
            continue
        transitions.append(ActionParts(*arrs, *bounds))
    observed = bool(header["observed"])
    obs = [get(k, observed) for k in ("lags", "offsets", "covs", "initial_history")]
    belief = get("initial_belief")
    enabled = get("enabled", False)
    obs_names = header.get("observation_names")
    obs_probs = None
    if obs_names is not None:
        pieces = [get(k) for k in ("obs_probs", "obs_indices", "obs_indptr")]
        states = header["states"] if isinstance(header["states"], list) else []
        if not isinstance(obs_names, list):
            problems.add("observation_names", "expected a list of observation names")
        elif all(x is not None for x in pieces):
            indptr = pieces[2]
            if indptr.ndim != 1 or indptr.size != len(states) + 1 or indptr.dtype.kind not in "iu" or \
                    pieces[0].shape != pieces[1].shape or pieces[1].dtype.kind not in "iu" or \
                    indptr[-1] != pieces[0].size or (pieces[1].size and (pieces[1].min() < 0 or
                                                                         pieces[1].max() >= len(obs_names))):
                problems.add("npz:obs_indptr", "the obs_* entries do not form an (S, Z) CSR array")
            else:
                obs_probs = sp.csr_array(tuple(pieces), shape=(len(states), len(obs_names)))
    if problems:
        raise ModelError(problems.items, source=source)
    parts = Parts(states=header["states"], actions=actions, transitions=transitions, labels=labels,
                  initial_belief=belief, lags=obs[0] if observed else None, offsets=obs[1], covs=obs[2],
                  initial_history=obs[3] if observed else None, name=header["name"], delta=header["delta"],
                  metadata=header["metadata"], enabled=enabled, observation_names=obs_names,
                  observation_probs=obs_probs)
    check_parts(parts, problems)
    if problems:
        raise ModelError(problems.items, source=source)
    return build(parts)
