"""The ``.npz`` model format: the JSON content as arrays plus a JSON header.

Entries: ``header`` (uint8, UTF-8 JSON with format, name, states, actions,
label names, delta, metadata, interval, observed), ``labels`` (L, S) bool,
``initial_belief`` (S,), per action i ``t{i}_indptr``, ``t{i}_indices``,
``t{i}_probs`` and, for interval models, ``t{i}_lower``, ``t{i}_upper``; for
partially observable models ``lags`` (S, r, n, n), ``offsets`` (S, n),
``covs`` (S, n, n), ``initial_history`` (r, n).
"""

from __future__ import annotations

import json
import zipfile

import numpy as np

from ..errors import ModelError
from ..model.varpomdp import VarPomdp
from ._checks import Problems, json_repr
from ._json import FORMAT, _obj, loads
from ._parts import ActionParts, Parts, build, check_parts

HEADER_KEYS = ("format", "name", "states", "actions", "labels", "delta", "metadata", "interval", "observed")


def save_npz(model: VarPomdp, fh, *, compress: bool = False) -> None:
    """Write the archive into the binary file object ``fh`` (the caller makes the write atomic)."""
    header = {
        "format": FORMAT, "name": model.name, "states": list(model.states), "actions": list(model.actions),
        "labels": list(model.labels), "delta": model.delta, "metadata": dict(model.metadata),
        "interval": model.is_interval, "observed": not model.is_fully_observable,
    }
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
    if obs is not None:
        arrays.update(lags=obs.lags, offsets=obs.offsets, covs=obs.covs, initial_history=model.initial_history)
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
    if _obj(header, "", problems, HEADER_KEYS, HEADER_KEYS) is None or problems:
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
    if problems:
        raise ModelError(problems.items, source=source)
    parts = Parts(states=header["states"], actions=actions, transitions=transitions, labels=labels,
                  initial_belief=belief, lags=obs[0] if observed else None, offsets=obs[1], covs=obs[2],
                  initial_history=obs[3] if observed else None, name=header["name"], delta=header["delta"],
                  metadata=header["metadata"])
    check_parts(parts, problems)
    if problems:
        raise ModelError(problems.items, source=source)
    return build(parts)
