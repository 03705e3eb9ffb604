"""CSR helpers shared by the model readers, the checker and the learner (public, so that no
package reaches into another's private modules)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def gather_rows(indptr: np.ndarray, indices: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Concatenated column indices of the CSR ``rows`` (vectorised slice gather)."""
    starts = indptr[rows]
    lens = indptr[rows + 1] - starts
    total = int(lens.sum())
    if total == 0:
        return np.empty(0, dtype=indices.dtype)
    offsets = np.repeat(starts - np.concatenate(([0], np.cumsum(lens)[:-1])), lens)
    return indices[offsets + np.arange(total)]


def dense_csr(matrix: np.ndarray) -> sp.csr_array:
    """(K, K) CSR with every entry stored (explicit zeros kept), so that the point, lower and upper
    matrices of a learned model share one pattern."""
    k = matrix.shape[0]
    indptr = np.arange(0, k * k + 1, k)
    indices = np.tile(np.arange(k), k)
    return sp.csr_array((np.ascontiguousarray(matrix, dtype=float).ravel(), indices, indptr), shape=(k, k))
