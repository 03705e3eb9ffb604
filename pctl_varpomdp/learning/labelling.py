"""Name the modes of a learned model and attach labels to it, without refitting anything.

:func:`relabel` returns the same model with some states renamed and some labels added or replaced:
parameters, counts, intervals, the initial belief and history are the very same arrays (bit for
bit), only names change (the state list, label masks, and the state names the learner wrote into
``metadata.unobserved_rows``). Segmentation files keep integer mode ids, so they stay valid. Every
call appends one entry to ``metadata.labelling`` (what changed and when).
"""

from __future__ import annotations

import re
from dataclasses import replace
from datetime import datetime, timezone
from typing import Mapping, Sequence

import numpy as np

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.model.varpomdp import RESERVED_LABELS, reserved_label

# names the property language gives a meaning of its own, so a state or label called that would be
# shadowed or would shadow it (one list for learn --label, label and model files)
RESERVED_NAMES = frozenset(RESERVED_LABELS)
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")


def check_name(name: str, what: str) -> str:
    """``name`` if it can name a state or label; DataError naming ``what`` otherwise."""
    if name in RESERVED_NAMES:
        raise DataError(f"{what} {name!r} is reserved: {reserved_label(name)}, e.g. {name}_mode")
    if not _NAME.fullmatch(name):
        raise DataError(f"{what} {name!r} is not a name: use letters, digits, '_', '.', '-', starting with a "
                        "letter or '_' (e.g. off_lane)")
    return name


def mode_index(model, token: str, where: str) -> int:
    """The state index of ``token``: a state name, a mode id (``3``) or the learner's name (``m3``)."""
    token = str(token).strip()
    if token in model.states:
        return model.states.index(token)
    digits = token[1:] if token.startswith("m") else token
    if digits.isdigit() and int(digits) < model.num_states:
        return int(digits)
    raise DataError(f"{where}: {token!r} is not a mode of the model; its modes are {', '.join(model.states)} "
                    f"(or their ids 0..{model.num_states - 1})")


def relabel(model, renames: Mapping[str, str] | None = None,
            labels: Mapping[str, Sequence[str]] | None = None):
    """``model`` with states renamed (``renames`` old -> new; old by name or id as in
    :func:`mode_index`) and ``labels`` (name -> modes, by new or old name or id) added or replaced."""
    renames, labels = dict(renames or {}), dict(labels or {})
    states = list(model.states)
    for old, new in renames.items():
        states[mode_index(model, old, f"--mode {old}={new}")] = check_name(str(new), "mode name")
    dupes = sorted({s for s in states if states.count(s) > 1})
    if dupes:
        raise DataError(f"--mode: the new state names repeat {dupes[0]!r}; every mode needs its own name")
    renamed = replace(model, states=tuple(states))
    masks = dict(model.labels)
    for name, modes in labels.items():
        check_name(str(name), "label")
        if not modes:
            raise DataError(f"--label {name}=: no modes listed after '=' (e.g. --label {name}=m2,m5)")
        mask = np.zeros(model.num_states, dtype=bool)
        for token in modes:
            where = f"--label {name}={','.join(map(str, modes))}"
            try:
                mask[mode_index(renamed, token, where)] = True
            except DataError:
                mask[mode_index(model, token, where)] = True
        masks[str(name)] = mask
    clash = sorted(set(masks) & set(states))
    meta = _renamed_metadata(model, states)
    entry = {"at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
             "renamed": {model.states[i]: s for i, s in enumerate(states) if s != model.states[i]},
             "labels": {n: [states[i] for i in np.flatnonzero(masks[n])] for n in labels}}
    if clash:
        entry["note"] = f"label(s) {', '.join(clash)} share a state's name; properties refer to labels only"
    meta["labelling"] = list(meta.get("labelling", [])) + [entry]
    return replace(renamed, labels=masks, metadata=meta)


def _renamed_metadata(model, states: list[str]) -> dict:
    """``metadata`` with the state names the learner records (``unobserved_rows``) renamed."""
    meta = dict(model.metadata or {})
    to_new = dict(zip(model.states, states))
    rows = meta.get("unobserved_rows")
    if isinstance(rows, list):
        meta["unobserved_rows"] = [{**r, "state": to_new.get(r.get("state"), r.get("state"))}
                                   if isinstance(r, dict) else r for r in rows]
    return meta


def mode_descriptions(model) -> list[str]:
    """Per state: its name and the labels that hold there, e.g. ``"m2 [off_lane]"`` (for legends)."""
    out = []
    for i, name in enumerate(model.states):
        labels = [n for n, mask in model.labels.items() if mask[i] and n != name]
        out.append(f"{name} [{', '.join(labels)}]" if labels else name)
    return out


def parse_assignments(items: Sequence[str], option: str) -> list[tuple[str, str]]:
    """``["m3=jump", ...]`` -> ``[("m3", "jump"), ...]``; DataError naming ``option`` otherwise."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = str(item).partition("=")
        if not sep or not key.strip() or not value.strip():
            raise DataError(f"{option} {item!r}: expected NAME=VALUE (e.g. {option} m3=jump)")
        key, value = key.strip(), value.strip()
        if key in out:   # a later one silently winning would hide a typo
            raise DataError(f"{option} {key}={out[key]} and {option} {key}={value}: {key!r} is given twice; "
                            f"give it once")
        out[key] = value
    return list(out.items())


__all__ = ["RESERVED_NAMES", "check_name", "mode_index", "relabel", "parse_assignments", "mode_descriptions"]
