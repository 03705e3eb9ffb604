"""Segmentation files (SEG.json).

Format::

    {"num_modes": K,
     "series": [{"source": "demo_01.csv", "modes": [-1, 0, 0, 2, ...]}, ...]}

``source`` is the input path as given on the command line (``.npz`` series add
``"key"``: the array name); ``modes`` has one integer per input row (header
excluded), ``-1`` for the r conditioning rows; mode ids are ``0..K-1`` and are
the state order ``m0, m1, ...`` of the learned model; ``num_modes`` is the
number of modes used (= states of the model).  Files written by ``segment``
add ``"log_likelihood"`` to each series (the model's log-likelihood of its rows
after the r conditioning rows; null when it is -inf); readers ignore it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from pctl_varpomdp._atomic import atomic_write_text
from pctl_varpomdp.errors import DataError


@dataclass(frozen=True, eq=False)
class Segmentation:
    """``modes``: tuple of (T_i,) int arrays; ``sources``/``keys`` per series (a source None: the
    file names none); ``num_modes`` K; ``log_likelihoods``: per series, or None (a learned
    segmentation)."""

    num_modes: int
    modes: tuple[np.ndarray, ...]
    sources: tuple[str | None, ...]
    keys: tuple[str | None, ...]
    log_likelihoods: tuple[float, ...] | None = None

    def to_dict(self) -> dict:
        series = []
        scores = self.log_likelihoods or (None,) * len(self.modes)
        for z, src, key, score in zip(self.modes, self.sources, self.keys, scores):
            entry = {} if src is None else {"source": src}
            if key is not None:
                entry["key"] = key
            if score is not None:   # JSON has no -inf: null for a series the model cannot produce
                entry["log_likelihood"] = float(score) if np.isfinite(score) else None
            entry["modes"] = np.asarray(z, dtype=int).tolist()
            series.append(entry)
        return {"num_modes": int(self.num_modes), "series": series}


def make_segmentation(modes: Sequence[np.ndarray], sources: Sequence[str],
                      keys: Sequence[str | None] | None = None, num_modes: int | None = None) -> Segmentation:
    """Validate and wrap; ``num_modes`` defaults to 1 + the largest id."""
    modes = tuple(np.asarray(z, dtype=int) for z in modes)
    keys = tuple(keys) if keys is not None else (None,) * len(modes)
    if len(sources) != len(modes) or len(keys) != len(modes):
        raise DataError(f"segmentation: {len(modes)} mode sequences for {len(sources)} sources")
    top = max((int(z.max()) for z in modes if z.size), default=-1)
    k = top + 1 if num_modes is None else int(num_modes)
    seg = Segmentation(num_modes=k, modes=modes, sources=tuple(map(str, sources)), keys=keys)
    _check(seg, "segmentation")
    return seg


def _check(seg: Segmentation, where: str) -> None:
    for i, z in enumerate(seg.modes):
        bad = np.flatnonzero((z < -1) | (z >= seg.num_modes))
        if bad.size:
            raise DataError(f"{where}: series[{i}].modes[{bad[0]}] = {z[bad[0]]} is not a mode id "
                            f"(-1 or 0..{seg.num_modes - 1})")


def write_segmentation(seg: Segmentation, path) -> None:
    try:
        atomic_write_text(path, json.dumps(seg.to_dict(), separators=(",", ":"), allow_nan=False) + "\n")
    except OSError as err:
        raise DataError(f"{path}: cannot write the segmentation file ({err.strerror or err})") from None


def read_segmentation(path) -> Segmentation:
    """Read SEG.json; raises DataError naming the JSON path of any problem."""
    path = str(path)
    try:
        obj = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise DataError(f"{path}: no such segmentation file") from None
    except (OSError, ValueError) as err:
        raise DataError(f"{path}: not a JSON segmentation file ({err})") from None
    if not isinstance(obj, dict) or not isinstance(obj.get("series"), list):
        raise DataError(f"{path}: expected an object with a 'series' list")
    k = obj.get("num_modes")
    if not isinstance(k, int) or isinstance(k, bool) or k < 1:
        raise DataError(f"{path}: num_modes must be a positive integer, got {k!r}")
    modes, sources, keys = [], [], []
    for i, entry in enumerate(obj["series"]):
        if not isinstance(entry, dict) or not isinstance(entry.get("modes"), list):
            raise DataError(f"{path}: series[{i}] needs a 'modes' list")
        z = entry["modes"]
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in z):
            raise DataError(f"{path}: series[{i}].modes must hold integers")
        modes.append(np.asarray(z, dtype=int))
        source = entry.get("source")
        if source is not None and not isinstance(source, str):
            raise DataError(f"{path}: series[{i}].source must be a string (the data file), got {source!r}")
        sources.append(source)
        keys.append(entry.get("key"))
    seg = Segmentation(num_modes=k, modes=tuple(modes), sources=tuple(sources), keys=tuple(keys))
    _check(seg, path)
    return seg


def _name(source: str | None, key: str | None) -> str:
    return "(unnamed)" if source is None else source if key is None else f"{source}:{key}"


def modes_for(seg: Segmentation, sources: Sequence[str] | None, keys: Sequence[str | None], where: str
              ) -> tuple[np.ndarray, ...]:
    """The mode sequences of ``seg`` for the data series ``sources`` / ``keys``, in their order.

    Series are matched by the names the file records: the same path as given, else the same file
    name (when that is unique in the file), and the same npz key.  A file that names no series, or
    data without file names (``sources`` None: in-memory arrays), is taken in order.  Raises
    DataError naming both sides when a data series has no match."""
    if sources is None or all(s is None for s in seg.sources):
        if len(seg.modes) != len(keys):
            raise DataError(f"{where}: {len(seg.modes)} series, but {len(keys)} data series were given")
        return seg.modes
    recorded = [(s, k) for s, k in zip(seg.sources, seg.keys)]
    base = [None if s is None else Path(s).name for s, _ in recorded]
    out, used = [], set()
    for i, (src, key) in enumerate(zip(sources, keys)):
        hits = [j for j, (s, k) in enumerate(recorded) if s == src and k == key]
        if not hits:
            same = [j for j, (b, (_, k)) in enumerate(zip(base, recorded)) if b == Path(src).name and k == key]
            hits = same if len(same) == 1 else []
        if not hits or hits[0] in used:
            listed = ", ".join(_name(s, k) for s, k in recorded)
            raise DataError(f"{where}: data series {i + 1} ({_name(src, key)}) is not in the segmentation file, "
                            f"whose series are {listed}; give the data files the segmentation was made from")
        used.add(hits[0])
        out.append(seg.modes[hits[0]])
    if len(used) != len(recorded):
        missing = ", ".join(_name(*recorded[j]) for j in range(len(recorded)) if j not in used)
        raise DataError(f"{where}: the segmentation file also segments {missing}, which is not among the data "
                        "series given; give every data file it was made from")
    return tuple(out)


__all__ = ["Segmentation", "modes_for", "make_segmentation", "read_segmentation", "write_segmentation"]
