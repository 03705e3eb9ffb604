"""Segmentation quality: Hungarian-matched Hamming distance and number of modes used."""

from __future__ import annotations

from typing import Sequence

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
    t, e = _flatten(true), _flatten(est)
    if t.shape != e.shape:
        raise ValueError(f"true and est have different total lengths ({t.size} vs {e.size}); "
                         "pass segmentations of the same series")
    keep = (t >= 0) & (e >= 0)
    t, e = t[keep], e[keep]
    if t.size == 0:
        return 0.0
    tl, ti = np.unique(t, return_inverse=True)
    el, ei = np.unique(e, return_inverse=True)
    table = np.zeros((el.size, tl.size))
    np.add.at(table, (ei, ti), 1.0)
    rows, cols = linear_sum_assignment(table, maximize=True)
    return float(1.0 - table[rows, cols].sum() / t.size)


def num_modes(segmentation: np.ndarray | Sequence[np.ndarray]) -> int:
    """Number of distinct labels >= 0 used in a segmentation (array or list of arrays)."""
    s = _flatten(segmentation)
    return int(np.unique(s[s >= 0]).size)
