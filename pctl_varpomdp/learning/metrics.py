"""Segmentation quality: Hungarian-matched Hamming distance, modes used, the majority overlap of
learned with true modes (contingency table, label transfer), and the full comparison with
annotations that ``segment --truth`` reports (:func:`compare_with_truth`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment


def _flatten(seg) -> np.ndarray:
    if isinstance(seg, np.ndarray):
        return np.asarray(seg).ravel()
    return np.concatenate([np.asarray(s).ravel() for s in seg]) if len(seg) else np.zeros(0, int)


def hamming_distance(true: np.ndarray | Sequence[np.ndarray], est: np.ndarray | Sequence[np.ndarray]) -> float:
    """Fraction of time steps whose estimated label disagrees with the truth after the best
    one-to-one matching of estimated to true labels (``linear_sum_assignment`` on the
    contingency table).  Estimated labels left unmatched count as errors; entries that are -1
    in either argument (conditioning rows) are ignored.  Arrays or lists of arrays (series).
    """
    t = _flatten(true)
    matched = match_labels(t, est)
    keep = (t >= 0) & (matched != -1)
    return float(np.mean(matched[keep] != t[keep])) if keep.any() else 0.0


def match_labels(reference: np.ndarray | Sequence[np.ndarray], est: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
    """``est`` (flattened) relabelled into ``reference``'s labels by the best one-to-one matching
    (``linear_sum_assignment`` on the contingency table of rows labelled >= 0 in both); labels of
    ``est`` left unmatched become -2 (never equal to a reference label), rows -1 in ``est`` stay -1."""
    t, e = _flatten(reference), _flatten(est)
    if t.shape != e.shape:
        raise ValueError(f"the two segmentations have different total lengths ({t.size} vs {e.size}); "
                         "pass segmentations of the same series")
    keep = (t >= 0) & (e >= 0)
    out = np.where(e >= 0, -2, -1)
    if not keep.any():
        return out
    tl, ti = np.unique(t[keep], return_inverse=True)
    el, ei = np.unique(e[keep], return_inverse=True)
    table = np.zeros((el.size, tl.size))
    np.add.at(table, (ei, ti), 1.0)
    rows, cols = linear_sum_assignment(table, maximize=True)
    to = np.full(int(e.max()) + 1, -2)
    to[el[rows]] = tl[cols]
    out[e >= 0] = to[e[e >= 0]]
    return out


def num_modes(segmentation: np.ndarray | Sequence[np.ndarray]) -> int:
    """Number of distinct labels >= 0 used in a segmentation (array or list of arrays)."""
    s = _flatten(segmentation)
    return int(np.unique(s[s >= 0]).size)


def contingency(truth: Sequence[np.ndarray], learned: Sequence[np.ndarray], num_learned: int,
                num_true: int) -> np.ndarray:
    """(K_learned, K_true) row counts over rows labelled (>= 0) in both segmentations."""
    t, e = _flatten(truth), _flatten(learned)
    ok = (t >= 0) & (e >= 0)
    table = np.zeros((num_learned, num_true), dtype=int)
    np.add.at(table, (e[ok], t[ok]), 1)
    return table


def majority_mapping(table: np.ndarray) -> np.ndarray:
    """Learned mode -> true mode with the largest overlap in a :func:`contingency` table
    (learned modes with no rows -> -1); unlike :func:`hamming_distance` not one-to-one."""
    mapping = table.argmax(axis=1)
    mapping[table.sum(axis=1) == 0] = -1
    return mapping


def map_labels(mapping: np.ndarray, true_modes: Sequence[str],
               true_labels: Mapping[str, Sequence[str]]) -> dict[str, list[int]]:
    """Label -> learned modes whose mapped true mode carries it (every label kept, maybe empty)."""
    out = {}
    for label, names in true_labels.items():
        ids = {list(true_modes).index(n) for n in names}
        out[label] = [k for k, j in enumerate(mapping) if j in ids]
    return out


@dataclass(frozen=True, eq=False)
class TruthComparison:
    """A segmentation against per-row annotations: ``hamming`` (fraction of rows annotated and
    segmented whose mode is not matched to their annotation under the best one-to-one matching),
    ``matching`` (K,) annotation index of each mode (-1: unmatched, or matched to no common row),
    ``confusion`` (K, C) row counts,
    ``series`` per-series (rows compared, rows in error under that matching)."""

    hamming: float
    matching: np.ndarray
    confusion: np.ndarray
    series: tuple[tuple[int, int], ...]

    def to_json(self, mode_names: Sequence[str], truth_names: Sequence[str], sources: Sequence[str]) -> dict:
        return {"hamming": self.hamming,
                "matching": {m: (truth_names[j] if j >= 0 else None) for m, j in zip(mode_names, self.matching)},
                "confusion": {"modes": list(mode_names), "truth": list(truth_names),
                              "counts": self.confusion.tolist()},
                "series": [{"source": src, "rows": rows, "errors": err, "hamming": err / rows if rows else None}
                           for src, (rows, err) in zip(sources, self.series)]}


def compare_with_truth(modes: Sequence[np.ndarray], truth: Sequence[np.ndarray], num_modes: int,
                       num_truth: int) -> TruthComparison:
    """Score ``modes`` (per series, ids 0..num_modes-1, -1 ignored) against ``truth`` (ids
    0..num_truth-1, -1 unannotated) under the one-to-one matching that agrees on the most rows
    (``linear_sum_assignment`` on the confusion table)."""
    if len(modes) != len(truth):
        raise ValueError(f"{len(modes)} segmented series but {len(truth)} annotated ones")
    table = contingency(truth, modes, num_modes, num_truth)
    rows, cols = linear_sum_assignment(table, maximize=True)
    matching = np.full(num_modes, -1)
    agree = table[rows, cols] > 0       # a pair without a common row is no match (and changes no count)
    matching[rows[agree]] = cols[agree]
    total = int(table.sum())
    series = []
    for z, t in zip(modes, truth):
        z, t = np.asarray(z), np.asarray(t)
        ok = (z >= 0) & (t >= 0)
        series.append((int(ok.sum()), int(np.count_nonzero(matching[z[ok]] != t[ok]))))
    hamming = 1.0 - float(table[rows, cols].sum()) / total if total else 0.0
    return TruthComparison(hamming=hamming, matching=matching, confusion=table, series=tuple(series))
