"""From a segmentation and fitted modes to an interval VAR-POMDP (docs/learning.md).

* States: the modes in segmentation id order, named ``m0, m1, ...``.
* Transitions: counts of ``z_t -> z_{t+1}`` credited to the action of row t,
  with simultaneous confidence intervals (time-uniform beta-binomial mixture by default) (:mod:`.transitions`); the point,
  lower and upper matrices are dense K x K CSR arrays sharing one pattern
  (explicit zeros kept: an unseen transition still has upper bound eps > 0).
* Labels: a user mapping label -> list of mode ids.
* Initial belief: the empirical distribution of the first labelled mode
  (row r) of each series.
* Initial history: the mean over series of the r observations ending at that
  row (rows 1..r, oldest first), so that step 0 of the model is row r of the
  data and o_1 of the model is row r + 1.
* The guarantee is conditional on the segmentation: intervals account for
  finite data, not for segmentation errors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp, reserved_label

from pctl_varpomdp.model.intervals import DEFAULT_BOUND, count_transitions, estimate_transitions
from pctl_varpomdp.model.sparse import dense_csr

from .emission import regressors

GUARANTEE = ("conditional on the segmentation: the transition intervals hold simultaneously with "
             "probability >= 1 - delta for the modes as segmented; segmentation errors are not covered")


def state_names(num_modes: int) -> tuple[str, ...]:
    return tuple(f"m{k}" for k in range(num_modes))


def initial_counts(segmentations: Sequence[np.ndarray], num_modes: int) -> np.ndarray:
    """(K,) how many series start (first non-conditioning row) in each mode."""
    firsts = []
    for i, z in enumerate(segmentations):
        labelled = np.flatnonzero(np.asarray(z) >= 0)
        if labelled.size == 0:
            raise DataError(f"segmentation of series {i + 1} has no labelled row")
        firsts.append(int(z[labelled[0]]))
    return np.bincount(firsts, minlength=num_modes)


def initial_belief(segmentations: Sequence[np.ndarray], num_modes: int) -> np.ndarray:
    """(K,) empirical distribution of the first non-conditioning mode of each series."""
    counts = initial_counts(segmentations, num_modes)
    return counts / counts.sum()


def initial_history(series: Sequence[np.ndarray], order: int) -> np.ndarray:
    """(r, n) mean over series of rows 1..r (the r observations ending at row r)."""
    if order == 0:
        return np.zeros((0, series[0].shape[1]))
    return np.mean([np.asarray(y, dtype=float)[1:order + 1] for y in series], axis=0)


def _label_masks(labels: Mapping[str, Sequence[int]] | None, num_modes: int) -> dict[str, np.ndarray]:
    masks = {}
    for name, modes in (labels or {}).items():
        why = reserved_label(str(name))
        if why is not None:
            raise DataError(f"label {name!r}: reserved label name: {why}")
        ids = np.asarray(list(modes), dtype=int)
        bad = ids[(ids < 0) | (ids >= num_modes)]
        if bad.size:
            raise DataError(f"label {name!r}: mode {int(bad[0])} does not exist; the model has modes "
                            f"0..{num_modes - 1} (m0..m{num_modes - 1})")
        mask = np.zeros(num_modes, dtype=bool)
        mask[ids] = True
        masks[str(name)] = mask
    return masks


def fit_modes(series: Sequence[np.ndarray], segmentations: Sequence[np.ndarray], order: int,
              num_modes: int | None = None, *, ridge: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares AR(r) parameters of every mode of a *given* segmentation.

    Regresses each labelled row ``y_t`` on ``[y_{t-1}, ..., y_{t-r}, 1]`` per mode
    (regressors centred per mode, ridge ``ridge`` times each column's own sum of squares, so the
    fit does not depend on the channels' units or offsets); the covariance is the residual
    covariance plus a 1e-9-relative jitter. Returns ``lags`` (K, r, n, n),
    ``offsets`` (K, n), ``covs`` (K, n, n). Modes with fewer rows than regressors
    raise DataError (their parameters would not be identified).
    """
    n = np.asarray(series[0]).shape[1]
    ys, xs, zs = [], [], []
    for y, z in zip(series, segmentations):
        rows = regressors(np.asarray(y, dtype=float), order)        # [y_t, y_{t-1}, ..., y_{t-r}, 1]
        z = np.asarray(z, dtype=int)[order:]
        keep = z >= 0
        ys.append(rows[keep, :n])
        xs.append(rows[keep, n:])
        zs.append(z[keep])
    y, x, z = np.concatenate(ys), np.concatenate(xs), np.concatenate(zs)
    k = int(z.max()) + 1 if num_modes is None else int(num_modes)
    d = x.shape[1]
    onehot = np.eye(k)[z]                                           # (N, K)
    counts = onehot.sum(axis=0)
    thin = np.flatnonzero(counts < d + 1)
    if thin.size:
        raise DataError(f"mode {thin[0]} has {int(counts[thin[0]])} labelled rows; at least {d + 1} are "
                        f"needed to fit an order-{order} model in {n} dimensions")
    # Regress on per-mode centred lags (the intercept is then the mean equation, unpenalised) and
    # scale the ridge per column: a ridge on raw columns would trade the offset against lags of
    # channels far from 0 and bias both in the data's units.
    lagged = x[:, :-1]
    mx = (onehot.T @ lagged) / counts[:, None]                      # (K, r n)
    my = (onehot.T @ y) / counts[:, None]                           # (K, n)
    xc, yc = lagged - mx[z], y - my[z]
    sxx = np.einsum("tk,ti,tj->kij", onehot, xc, xc)
    sxy = np.einsum("tk,ti,tj->kij", onehot, xc, yc)
    diag = np.diagonal(sxx, axis1=1, axis2=2)
    floor = 1e-12 * np.max(diag, axis=1, keepdims=True, initial=1e-300)
    coef = np.linalg.solve(sxx + ridge * np.einsum("ki,ij->kij", np.maximum(diag, floor), np.eye(d - 1)),
                           sxy)                                     # (K, r n, n)
    offsets = my - np.einsum("ki,kin->kn", mx, coef)
    resid = yc - np.einsum("ti,tin->tn", xc, coef[z])
    covs = np.einsum("tk,ti,tj->kij", onehot, resid, resid) / counts[:, None, None]
    covs = covs + 1e-9 * np.trace(covs, axis1=1, axis2=2)[:, None, None] / n * np.eye(n)
    # coef rows: lag i block (rows i*n..(i+1)*n) maps y_{t-1-i}; transpose to (out, in)
    lags = coef.reshape(k, order, n, n).transpose(0, 1, 3, 2)
    return lags, offsets, covs


@dataclass(frozen=True, eq=False)
class MergedModes:
    """Result of :func:`merge_small_modes`: new segmentation and parameters, ``kept`` (K',) old
    ids of the surviving modes (new id = position), ``merged`` old ids of the dropped ones,
    ``moved_rows`` number of reassigned rows."""

    segmentations: list
    lags: np.ndarray
    offsets: np.ndarray
    covs: np.ndarray
    kept: np.ndarray
    merged: np.ndarray
    moved_rows: int


def merge_small_modes(series: Sequence[np.ndarray], segmentations: Sequence[np.ndarray], lags: np.ndarray,
                      offsets: np.ndarray, covs: np.ndarray, min_rows: int) -> MergedModes:
    """Drop modes with fewer than ``min_rows`` labelled rows; each maximal run of rows of
    dropped modes goes, as a whole, to the surviving mode with the largest AR log-likelihood
    summed over the run (no flicker, so no spurious transitions). Surviving modes keep their
    parameters and their order (renumbered 0..K'-1)."""
    lags = np.asarray(lags, dtype=float)
    k, order = lags.shape[0], lags.shape[1]
    zs = [np.asarray(z, dtype=int) for z in segmentations]
    usage = np.bincount(np.concatenate([z[z >= 0] for z in zs]), minlength=k)
    kept = np.flatnonzero(usage >= min_rows)
    if kept.size == 0:
        kept = np.array([int(usage.argmax())])
    merged = np.setdiff1d(np.arange(k), kept)
    obs = ObservationModel(lags=lags[kept], offsets=np.asarray(offsets)[kept], covs=np.asarray(covs)[kept])
    new_id = np.full(k, -1)
    new_id[kept] = np.arange(kept.size)
    out, moved = [], 0
    for y, z in zip(series, zs):
        y = np.asarray(y, dtype=float)
        znew = np.where(z >= 0, new_id[np.maximum(z, 0)], -1)
        lost = (z >= 0) & (znew < 0)
        if lost.any():
            rows = np.flatnonzero(lost)
            if order:
                hist = np.stack([y[rows - order + i] for i in range(order)], axis=1)    # (R, r, n) oldest first
            else:
                hist = np.zeros((rows.size, 0, y.shape[1]))
            loglik = obs.log_likelihoods(y[rows], hist)                                # (R, K')
            run_id = np.cumsum(np.r_[True, np.diff(rows) > 1]) - 1
            totals = np.zeros((run_id[-1] + 1, kept.size))
            np.add.at(totals, run_id, loglik)
            znew[rows] = totals.argmax(axis=1)[run_id]
            moved += rows.size
        out.append(znew)
    return MergedModes(segmentations=out, lags=lags[kept], offsets=np.asarray(offsets)[kept],
                       covs=np.asarray(covs)[kept], kept=kept, merged=merged, moved_rows=moved)


def build_model(*, lags: np.ndarray, offsets: np.ndarray, covs: np.ndarray,
                segmentations: Sequence[np.ndarray], series: Sequence[np.ndarray],
                actions: Sequence[np.ndarray] | None, action_names: Sequence[str] = (),
                labels: Mapping[str, Sequence[int]] | None = None, delta: float = 0.01,
                bound: str = DEFAULT_BOUND, sources: Sequence[str] = (), name: str = "learned",
                metadata: Mapping[str, object] | None = None) -> VarPomdp:
    """Assemble the interval VAR-POMDP.

    ``lags`` (K, r, n, n), ``offsets`` (K, n), ``covs`` (K, n, n) in data units;
    ``segmentations`` one (T_i,) int array per series (-1 = conditioning row);
    ``series`` the (T_i, n) observations (for the initial history); ``actions``
    (T_i,) int arrays indexing ``action_names`` or None (one action ``default``).
    """
    lags = np.asarray(lags, dtype=float)
    num_modes, order = lags.shape[0], lags.shape[1]
    if actions is None:
        action_names = ("default",)
    action_names = tuple(action_names)
    if not action_names:
        raise DataError("build_model: action_names is empty but actions were given")
    if len(segmentations) != len(series):
        raise DataError(f"{len(segmentations)} segmentations for {len(series)} series")
    for i, (z, y) in enumerate(zip(segmentations, series)):
        if len(z) != len(y):
            raise DataError(f"series {i + 1}: segmentation has {len(z)} rows, data has {len(y)}")
    counts = count_transitions(segmentations, actions, num_modes, len(action_names))
    # N of the union bound over sample sizes: every row pair, a number fixed by the lengths alone
    pairs = int(sum(max(len(z) - 1, 0) for z in segmentations))
    est = estimate_transitions(counts, delta, bound=bound, max_samples=pairs)
    obs = ObservationModel(lags=lags, offsets=np.asarray(offsets, float), covs=np.asarray(covs, float))
    states = state_names(num_modes)
    meta = {
        "learned_from": list(map(str, sources)),
        "guarantee": GUARANTEE,
        "interval_bound": est.bound,
        "interval_entries": est.num_entries,
        "counted_transitions": est.num_samples,
        "transition_counts": {a: est.counts[i].tolist() for i, a in enumerate(action_names)},
        "unobserved_rows": [{"action": action_names[a], "state": states[s]} for a, s in est.unobserved],
        "unobserved_row_treatment": "vacuous interval [0, 1]; point = the row pooled over actions "
                                    "(self-loop if the mode has no outgoing data)",
        "initial_belief": "empirical distribution of the first labelled mode of each series",
        "initial_counts": initial_counts(segmentations, num_modes).tolist(),
        "initial_history": "mean over series of the r observations ending at the first labelled row",
    }
    meta.update(metadata or {})
    return VarPomdp(
        states=states,
        actions=action_names,
        transitions=tuple(dense_csr(p) for p in est.point),
        labels=_label_masks(labels, num_modes),
        initial_belief=initial_belief(segmentations, num_modes),
        observations=obs,
        initial_history=initial_history(series, order),
        transitions_lower=tuple(dense_csr(p) for p in est.lower),
        transitions_upper=tuple(dense_csr(p) for p in est.upper),
        name=name,
        delta=est.delta,
        metadata=meta,
    )


__all__ = ["build_model", "fit_modes", "merge_small_modes", "MergedModes", "initial_belief", "initial_counts", "initial_history", "state_names", "GUARANTEE"]
