"""Per-row annotations of data series (``segment --truth``): a column of the CSV files, or a JSON file.

The JSON file has the segmentation-file layout (docs/model-format.md#segmentation-files): ``{"series":
[{"modes": [...]}, ...]}`` with one entry per data series, in the order the series are given, and one
value per data row (header excluded) -- or entries naming their data file (``"file"`` or
``"source"``), matched to the data files by file name, so one file can annotate any subset; values
are integers (``-1``: not annotated) or names
(``null`` / ``""``: not annotated); an optional top-level ``"modes"`` list names the integers (as
``specs/driving/truth.json`` does). A column holds the same values as text (empty or ``-1``: not
annotated).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from pctl_varpomdp.errors import DataError


@dataclass(frozen=True, eq=False)
class Annotations:
    """``ids`` per series (T_i,) ints indexing ``names`` (-1: not annotated); ``origin`` says where from."""

    ids: tuple[np.ndarray, ...]
    names: tuple[str, ...]
    origin: str


def is_truth_file(spec: str) -> bool:
    """``--truth`` names a JSON file (else a column)."""
    return str(spec).lower().endswith(".json") or Path(spec).is_file()


def _encode(cells: Sequence[Sequence], names: Sequence[str] | None, origin: str) -> Annotations:
    """Text or integer cells per series -> ids; integers stay ids (named by ``names`` or ``"0"``,
    ``"1"``, ...), text is numbered in sorted order."""
    flat = [c for series in cells for c in series if c not in (None, "", "-1", -1)]
    as_int = all(isinstance(c, (int, np.integer)) and not isinstance(c, bool) or
                 (isinstance(c, str) and c.lstrip("-").isdigit()) for c in flat)
    if as_int:
        values = [np.array([-1 if c in (None, "") else int(c) for c in s], dtype=int) for s in cells]
        top = max((int(v.max()) for v in values if v.size), default=-1)
        low = min((int(v.min()) for v in values if v.size), default=-1)
        if low < -1:
            raise DataError(f"{origin}: annotation {low} is not an id (-1 or 0, 1, ...)")
        if names is not None and top >= len(names):
            raise DataError(f"{origin}: annotation {top} but only {len(names)} names in 'modes'")
        labels = tuple(names) if names is not None else tuple(str(i) for i in range(top + 1))
        return Annotations(ids=tuple(values), names=labels, origin=origin)
    labels = tuple(sorted({str(c) for c in flat}))
    index = {n: i for i, n in enumerate(labels)}
    values = [np.array([index.get(str(c), -1) if c not in (None, "", "-1", -1) else -1 for c in s], dtype=int)
              for s in cells]
    return Annotations(ids=tuple(values), names=labels, origin=origin)


def read_truth_file(path: str, lengths: Sequence[int], sources: Sequence[str]) -> Annotations:
    """Annotations from a JSON file for series of ``lengths`` rows (``sources`` for messages)."""
    try:
        obj = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise DataError(f"--truth {path}: no such file (a JSON annotation file, or the name of a data "
                        "column)") from None
    except (OSError, ValueError) as err:
        raise DataError(f"--truth {path}: not a JSON annotation file ({err})") from None
    series = obj.get("series") if isinstance(obj, dict) else None
    if not isinstance(series, list) or not all(isinstance(s, dict) and isinstance(s.get("modes"), list)
                                               for s in series):
        raise DataError(f"--truth {path}: expected {{\"series\": [{{\"modes\": [...]}}, ...]}}, one entry "
                        "per data series")
    named = [s.get("file", s.get("source")) for s in series]
    if all(isinstance(n, str) for n in named) and len(series) != len(lengths):
        # entries that name their file (as truth.json does) are matched to the data files by file name
        by_name = {Path(n).name: s for n, s in zip(named, series)}
        missing = [src for src in sources if Path(src).name not in by_name]
        if missing:
            raise DataError(f"--truth {path}: no entry for {missing[0]} (entries name {', '.join(sorted(by_name))})")
        series = [by_name[Path(src).name] for src in sources]
    if len(series) != len(lengths):
        raise DataError(f"--truth {path}: {len(series)} annotated series for {len(lengths)} data series; give one "
                        "entry per data file, in the same order (or name each entry's \"file\")")
    for i, (s, n) in enumerate(zip(series, lengths)):
        if len(s["modes"]) != n:
            raise DataError(f"--truth {path}: series[{i}] has {len(s['modes'])} annotations but {sources[i]} has "
                            f"{n} data rows; one per row (header excluded)")
    names = obj.get("modes")
    if names is not None and not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
        raise DataError(f"--truth {path}: 'modes' must be a list of names")
    return _encode([s["modes"] for s in series], names, f"--truth {path}")


def truth_from_column(set_aside: Sequence[dict], column: str) -> Annotations:
    """Annotations from the ``column`` cells set aside by the data loader (one dict per series)."""
    return _encode([list(cols[column]) for cols in set_aside], None, f"--truth column {column!r}")


__all__ = ["Annotations", "is_truth_file", "read_truth_file", "truth_from_column"]
