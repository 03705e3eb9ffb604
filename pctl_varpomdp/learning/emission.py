"""Regressors and batched Gaussian VAR log-likelihoods ("soft evidence") for all modes at once."""

from __future__ import annotations

import numpy as np

_LOG_2PI = np.log(2.0 * np.pi)


def regressors(x: np.ndarray, order: int) -> np.ndarray:
    """Rows ``[y_t, y_{t-1}, ..., y_{t-r}, 1]`` for t = r..T-1 of one series ``x`` (T, n) -> (T-r, n(r+1)+1)."""
    T, n = x.shape
    cols = [x[order - i:T - i] for i in range(order + 1)]
    cols.append(np.ones((T - order, 1)))
    return np.concatenate(cols, axis=1)


def whitening(A: np.ndarray, L: np.ndarray):
    """Stacked whitening matrix (n+d, K n) and half log-determinants (K,) of modes ``A`` (K,n,d), ``L`` = chol(Sigma).

    ``[y, psi] @ W`` gives, for every mode k, ``L_k^{-1} (y - A_k psi)`` in columns k n .. k n + n - 1.
    """
    K, n, d = A.shape
    Linv = np.linalg.inv(L)
    WA = Linv @ A                                            # (K, n, d)
    top = np.transpose(Linv, (2, 0, 1)).reshape(n, K * n)
    bottom = -np.transpose(WA, (2, 0, 1)).reshape(d, K * n)
    half_logdet = np.log(np.diagonal(L, axis1=1, axis2=2)).sum(-1)
    return np.concatenate([top, bottom], axis=0), half_logdet


def ar_log_likelihoods(y: np.ndarray, lags: np.ndarray, offsets: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """``log p(y_t | mode k, y_{t-r..t-1})`` (T - r, K) of one series ``y`` (T, n) under AR modes with
    ``lags`` (K, r, n, n) (``lags[k, i]`` multiplies the observation i+1 steps back), ``offsets`` (K, n)
    and ``covs`` (K, n, n)."""
    K, r, n, _ = lags.shape
    A = np.concatenate([lags.transpose(0, 2, 1, 3).reshape(K, n, r * n), offsets[:, :, None]], axis=2)
    return log_evidence(regressors(np.asarray(y, dtype=float), r), A, np.linalg.cholesky(covs))


def log_evidence(X: np.ndarray, A: np.ndarray, L: np.ndarray) -> np.ndarray:
    """``log N(y_t; A_k psi_t, Sigma_k)`` for rows ``X = [Y, Psi]`` (T, n+d) and all K modes -> (T, K).

    One matrix product plus a squared norm: about ``2 (n+d) n K`` flops per row.
    """
    K, n, _ = A.shape
    W, half_logdet = whitening(A, L)
    R = (X @ W).reshape(X.shape[0], K, n)
    return -0.5 * np.einsum("tkn,tkn->tk", R, R) - half_logdet - 0.5 * n * _LOG_2PI
