"""Array-level validity checks shared by the JSON, npz and in-memory paths.

Every check appends ``(json_path, message)`` pairs to a :class:`Problems`
collector instead of raising, so that all problems of a model are reported
together.  Checks are vectorised; only the (few) problems that get reported
are formatted in Python, at most :data:`MAX_LISTED` per category.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

TOL = 1e-9  # absolute tolerance for row sums, belief sums and interval containment
MAX_LISTED = 10  # problems of one kind listed individually before "... and N more"


def fmt(x: float) -> str:
    """Short but faithful rendering of a number in a message."""
    return f"{float(x):.12g}"


class Problems:
    """Collector of ``(json_path, message)`` pairs."""

    def __init__(self):
        self.items: list[tuple[str, str]] = []

    def add(self, path: str, message: str) -> None:
        self.items.append((path, message))

    def add_capped(self, bad: np.ndarray, path_of: Callable[[int], str], message_of: Callable[[int], str],
                   *, summary_path: str, what: str) -> None:
        """Report the first MAX_LISTED of ``bad`` (indices) and a count of the rest."""
        bad = np.asarray(bad)
        for k in bad[:MAX_LISTED].tolist():
            self.add(path_of(k), message_of(k))
        if bad.size > MAX_LISTED:
            self.add(summary_path, f"... and {bad.size - MAX_LISTED} more {what}")

    def __bool__(self) -> bool:
        return bool(self.items)

    def __len__(self) -> int:
        return len(self.items)


def index_path(base: str, index: tuple[int, ...]) -> str:
    return base + "".join(f"[{i}]" for i in index)


def check_names(names: object, path: str, problems: Problems, what: str) -> list[str] | None:
    """A non-empty list of unique non-empty strings; returns it or None."""
    if not isinstance(names, (list, tuple)):
        problems.add(path, f"expected a list of {what} names, got {json_type(names)}")
        return None
    if not names:
        problems.add(path, f"at least one {what} is required")
        return None
    if set(map(type, names)) == {str}:  # fast path: the per-name loop below only runs to report
        unique = set(names)
        if len(unique) == len(names) and "" not in unique:
            return list(names)
    ok = True
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if not isinstance(name, str) or not name:
            problems.add(f"{path}[{i}]", f"{what} name must be a non-empty string, got {json_repr(name)}")
            ok = False
        elif name in seen:
            problems.add(f"{path}[{i}]", f"duplicate {what} name {name!r} (also at {path}[{seen[name]}])")
            ok = False
        else:
            seen[name] = i
    return list(names) if ok else None


def check_finite(arr: np.ndarray, base: str, problems: Problems, what: str = "value") -> bool:
    """Report NaN/inf entries of ``arr`` by index path; True when all finite."""
    finite = np.isfinite(arr)
    if finite.all():
        return True
    bad = np.flatnonzero(~finite.ravel())
    problems.add_capped(
        bad,
        lambda k: index_path(base, np.unravel_index(k, arr.shape)),
        lambda k: f"{what} must be a finite number, got {fmt(arr.ravel()[k])}",
        summary_path=base, what="non-finite entries")
    return False


def check_transition_entries(problems: Problems, action_path: str, state_names: Sequence[str], *,
                             probs: np.ndarray, lower: np.ndarray | None, upper: np.ndarray | None,
                             entry_rows: np.ndarray, entry_path: Callable[[str, int], str],
                             enabled: np.ndarray | None = None) -> None:
    """Entry and row checks of one action's sparse transitions (CSR order).

    ``entry_rows`` (nnz,) is the source state of every stored entry;
    ``entry_path(kind, j)`` renders the file location of entry j for kind in
    {"probs", "lower", "upper"}.  ``enabled`` (S,) bool: the states where the
    action is available (None: all); rows of the others must be empty.
    """
    num_states = len(state_names)
    arrays = {"probs": probs}
    if lower is not None:
        arrays["lower"] = lower
        arrays["upper"] = upper
    noun = {"probs": "probability", "lower": "lower bound", "upper": "upper bound"}
    bad_row = np.zeros(num_states, dtype=bool)  # rows whose sums would only repeat an entry problem
    for kind, data in arrays.items():
        finite = np.isfinite(data)
        checks = [
            (~finite, lambda j, d=data, k=kind: f"{noun[k]} must be a finite number, got {fmt(d[j])}",
             "non-finite entries"),
            (finite & (data < 0), lambda j, d=data, k=kind: f"negative {noun[k]} {fmt(d[j])}",
             "negative entries"),
            (finite & (data > 1 + TOL), lambda j, d=data, k=kind: f"{noun[k]} {fmt(d[j])} is greater than 1",
             "entries greater than 1"),
        ]
        for mask, message, what in checks:
            bad = np.flatnonzero(mask)
            if bad.size:
                problems.add_capped(bad, lambda j, k=kind: entry_path(k, j), message,
                                    summary_path=action_path, what=f"{what} in {kind}")
        bad_row[entry_rows[~finite]] = True

    if lower is not None:
        bad = np.flatnonzero(lower > upper)
        problems.add_capped(bad, lambda j: entry_path("lower", j),
                            lambda j: f"lower bound {fmt(lower[j])} is greater than upper bound {fmt(upper[j])}",
                            summary_path=action_path, what="entries with lower > upper")
        outside = np.flatnonzero((probs < lower - TOL) | (probs > upper + TOL))
        problems.add_capped(outside, lambda j: entry_path("probs", j),
                            lambda j: f"point estimate {fmt(probs[j])} outside its interval "
                                      f"[{fmt(lower[j])}, {fmt(upper[j])}]",
                            summary_path=action_path, what="point estimates outside their intervals")

    def row_path(s: int) -> str:
        return f"{action_path}[{s}]"

    sums = np.bincount(entry_rows, weights=probs, minlength=num_states)
    counts = np.bincount(entry_rows, minlength=num_states)
    if enabled is not None:
        # a disabled pair has no successors; its row is not a distribution
        stray = np.flatnonzero(~enabled & (counts > 0))
        problems.add_capped(stray, lambda s: f"{action_path}[{s}]",
                            lambda s: f"has {counts[s]} successor entries, but the action is not enabled in "
                                      f"state {state_names[s]} (see 'enabled'); remove the row or enable the action",
                            summary_path=action_path, what="rows of disabled actions with entries")
        bad_row |= ~enabled
    bad = np.flatnonzero((np.abs(sums - 1.0) > TOL) & ~bad_row)

    def row_message(s: int) -> str:
        if counts[s] == 0:
            return (f"row sums to 0, expected 1 within {TOL:g} (state {state_names[s]} has no successors; "
                    f"if the action is not available there, leave it out of the state's 'enabled' actions)")
        return f"row sums to {fmt(sums[s])}, expected 1 within {TOL:g} (state {state_names[s]})"

    problems.add_capped(bad, row_path, row_message, summary_path=action_path,
                        what="rows not summing to 1")
    if lower is not None:
        low_sums = np.bincount(entry_rows, weights=lower, minlength=num_states)
        up_sums = np.bincount(entry_rows, weights=upper, minlength=num_states)
        bad = np.flatnonzero((low_sums > 1 + TOL) & ~bad_row)
        problems.add_capped(bad, row_path,
                            lambda s: f"lower bounds sum to {fmt(low_sums[s])} > 1: no distribution fits "
                                      f"the interval row (state {state_names[s]})",
                            summary_path=action_path, what="interval rows with lower sums > 1")
        bad = np.flatnonzero((up_sums < 1 - TOL) & ~bad_row)
        problems.add_capped(bad, row_path,
                            lambda s: f"upper bounds sum to {fmt(up_sums[s])} < 1: no distribution fits "
                                      f"the interval row (state {state_names[s]})",
                            summary_path=action_path, what="interval rows with upper sums < 1")


def check_distribution(belief: np.ndarray, problems: Problems, path: str,
                       entry_path: Callable[[int], str]) -> None:
    """``belief`` (S,): finite, non-negative, sums to 1 within TOL."""
    finite = np.isfinite(belief)
    problems.add_capped(np.flatnonzero(~finite), entry_path,
                        lambda s: f"probability must be a finite number, got {fmt(belief[s])}",
                        summary_path=path, what="non-finite entries")
    problems.add_capped(np.flatnonzero(finite & (belief < 0)), entry_path,
                        lambda s: f"negative probability {fmt(belief[s])}",
                        summary_path=path, what="negative entries")
    if finite.all():
        total = float(belief.sum())
        if abs(total - 1.0) > TOL:
            problems.add(path, f"belief sums to {fmt(total)}, expected 1 within {TOL:g}")


def check_modes(problems: Problems, mode_path: Callable[[int], str], *, lags: np.ndarray,
                offsets: np.ndarray, covs: np.ndarray, summary_path: str) -> bool:
    """Numeric checks of stacked modes: lags (S,r,n,n), offsets (S,n), covs (S,n,n).

    Returns True when no problem was found (so the covariances have Cholesky factors).
    """
    before = len(problems)
    for name, arr in (("lags", lags), ("offset", offsets), ("cov", covs)):
        finite = np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1)
        if not finite.all():
            problems.add_capped(np.flatnonzero(~finite), lambda s, n=name: f"{mode_path(s)}.{n}",
                                lambda s: "contains NaN or infinite numbers",
                                summary_path=summary_path, what=f"modes with non-finite {name}")
    finite_cov = np.isfinite(covs.reshape(covs.shape[0], -1)).all(axis=1)
    scale = np.maximum(1.0, np.abs(np.where(finite_cov[:, None, None], covs, 0.0)).max(axis=(1, 2)))
    with np.errstate(invalid="ignore"):  # inf - inf in covariances already reported as non-finite
        asym = np.abs(covs - np.swapaxes(covs, 1, 2)).max(axis=(1, 2)) if covs.size else np.zeros(len(covs))
    bad_sym = finite_cov & (asym > TOL * scale)
    problems.add_capped(np.flatnonzero(bad_sym), lambda s: f"{mode_path(s)}.cov",
                        lambda s: f"not symmetric (|cov - cov^T| up to {fmt(asym[s])})",
                        summary_path=summary_path, what="modes with non-symmetric covariances")
    candidates = np.flatnonzero(finite_cov & ~bad_sym)
    not_pd = _not_positive_definite(covs[candidates])
    problems.add_capped(candidates[not_pd], lambda s: f"{mode_path(s)}.cov",
                        lambda s: "not positive definite (a covariance needs all eigenvalues > 0)",
                        summary_path=summary_path, what="modes with covariances that are not positive definite")
    return len(problems) == before


def _not_positive_definite(covs: np.ndarray) -> np.ndarray:
    """(k,) mask of covariances without a Cholesky factor."""
    if covs.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    try:
        np.linalg.cholesky(covs)
        return np.zeros(covs.shape[0], dtype=bool)
    except np.linalg.LinAlgError:
        pass
    # Error path only: find the failing ones (a stacked call cannot say which).
    out = np.zeros(covs.shape[0], dtype=bool)
    for k in range(covs.shape[0]):
        try:
            np.linalg.cholesky(covs[k])
        except np.linalg.LinAlgError:
            out[k] = True
    return out


def json_type(value: object) -> str:
    """JSON name of a Python value's type, for messages."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, (list, tuple)):
        return "an array"
    return type(value).__name__


def json_repr(value: object, limit: int = 40) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        text = repr(value)
    elif isinstance(value, (dict, list, tuple)):
        text = json_type(value)
    else:
        text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_enabled(enabled: np.ndarray, state_names: Sequence[str], action_names: Sequence[str],
                  problems: Problems, *, var_observations: bool = False,
                  observations=None, observation_names: Sequence[str] = ()) -> bool:
    """Checks of an (S, A) enabled-actions mask; True when it is usable.

    Every state enables an action and every action is enabled somewhere; a VAR
    model enables everything (a Gaussian observation can come from any state,
    so no observation could tell the agent which actions it has); a discrete
    ``observations`` (S, Z) CSR requires equal rows for states that can emit a
    common observation (an observation-based policy must know its actions).
    """
    S, A = len(state_names), len(action_names)
    enabled = np.asarray(enabled)
    if enabled.shape != (S, A) or enabled.dtype != bool:
        problems.add("enabled", f"expected a boolean (states × actions) mask of shape ({S}, {A}), got "
                                f"{enabled.dtype} of shape {enabled.shape}")
        return False
    before = len(problems)
    none = np.flatnonzero(~enabled.any(axis=1))
    problems.add_capped(none, lambda s: f"enabled.{state_names[s]}",
                        lambda s: "no action is enabled; every state needs at least one (give a deadlock "
                                  "state a self-loop, as Storm and PRISM do)",
                        summary_path="enabled", what="states without actions")
    for a in np.flatnonzero(~enabled.any(axis=0)).tolist():
        problems.add("enabled", f"action {action_names[a]!r} is enabled in no state; remove it from 'actions'")
    if len(problems) > before:
        return False
    if var_observations and not enabled.all():
        problems.add("enabled", "a model with VAR observations must enable every action in every state "
                                "(any state can emit any observation, so a policy could not know its actions)")
        return False
    if observations is not None and not enabled.all():
        m = observations
        rowid = np.repeat(np.arange(S), np.diff(m.indptr))
        pos = m.data > 0
        rows, zs = rowid[pos], m.indices[pos]
        # one integer key per distinct enabled set, compared within each observation
        _, key = np.unique(np.packbits(enabled, axis=1), axis=0, return_inverse=True)
        key = key.ravel()[rows]
        order = np.lexsort((key, zs))
        zs_s, key_s, rows_s = zs[order], key[order], rows[order]
        first = np.r_[True, zs_s[1:] != zs_s[:-1]]
        start = np.maximum.accumulate(np.where(first, np.arange(zs_s.size), 0))
        clash = np.flatnonzero(key_s != key_s[start])
        # report one clash per observation
        clash = clash[np.r_[True, zs_s[clash][1:] != zs_s[clash][:-1]]] if clash.size else clash

        def names_of(s: int) -> str:
            return "[" + ", ".join(action_names[a] for a in np.flatnonzero(enabled[s]).tolist()) + "]"

        def message(j: int) -> str:
            s1, s2, z = rows_s[start[j]], rows_s[j], zs_s[j]
            zname = observation_names[z] if len(observation_names) > z else str(z)
            return (f"state {state_names[s2]} enables {names_of(s2)} but state {state_names[s1]}, which can "
                    f"emit the same observation {zname!r}, enables {names_of(s1)}: states an agent cannot "
                    f"tell apart must offer the same actions")

        problems.add_capped(clash, lambda j: f"enabled.{state_names[rows_s[j]]}", message,
                            summary_path="enabled", what="observations whose states enable different actions")
        return not clash.size
    return True


def check_observation_probs(probs, state_names: Sequence[str], observation_names: Sequence[str],
                            problems: Problems, path: str = "observations.probs") -> bool:
    """An (S, Z) CSR observation function: finite entries in [0, 1], rows summing to 1."""
    S, Z = len(state_names), len(observation_names)
    if probs.shape != (S, Z):
        problems.add(path, f"expected shape ({S}, {Z}) (states × observations), got {probs.shape}")
        return False
    before = len(problems)
    data, cols = probs.data, probs.indices
    rows = np.repeat(np.arange(S), np.diff(probs.indptr))

    def entry(j: int) -> str:
        return f"{path}.{state_names[rows[j]]}.{observation_names[cols[j]]}"

    finite = np.isfinite(data)
    problems.add_capped(np.flatnonzero(~finite), entry,
                        lambda j: f"probability must be a finite number, got {fmt(data[j])}",
                        summary_path=path, what="non-finite observation probabilities")
    problems.add_capped(np.flatnonzero(finite & ((data < 0) | (data > 1 + TOL))), entry,
                        lambda j: f"observation probability {fmt(data[j])} is outside [0, 1]",
                        summary_path=path, what="observation probabilities outside [0, 1]")
    if len(problems) > before:
        return False
    sums = np.bincount(rows, weights=data, minlength=S)
    bad = np.flatnonzero(np.abs(sums - 1.0) > TOL)
    problems.add_capped(bad, lambda s: f"{path}.{state_names[s]}",
                        lambda s: f"observation probabilities sum to {fmt(sums[s])}, expected 1 within {TOL:g}",
                        summary_path=path, what="states whose observation probabilities do not sum to 1")
    return len(problems) == before


def check_label_names(labels, belief: np.ndarray | None, state_names: Sequence[str], problems: Problems) -> None:
    """Reserved label names (:func:`.varpomdp.reserved_label`) in a model file: ``true`` / ``false``
    never; ``init`` only with its built-in meaning, the support of the initial belief, and
    ``deadlock`` as Storm writes it (models read from DRN carry both)."""
    from .varpomdp import reserved_label  # import cycle: varpomdp validates through this module

    for name, mask in labels.items():
        why = reserved_label(name)
        if why is None or name == "deadlock":
            continue
        if name == "init" and belief is not None and np.shape(mask) == np.shape(belief) \
                and np.array_equal(np.asarray(mask, bool), np.asarray(belief) > 0):
            continue
        if name == "init":
            listed = [state_names[i] for i in np.flatnonzero(mask)[:MAX_LISTED]]
            why = f"lists {listed}, not the states of the initial belief: " + why
        problems.add(f"labels.{name}", f"reserved label name: {why}")
