"""The controller file: a versioned JSON document (docs/controllers.md), read and written here.

numpy only (the runtime imports this module; it must not pull in the checker, scipy or lark).
:class:`ControllerSpec` is the validated content; :func:`read_controller` turns every defect of a
file into one :class:`ControllerError` naming the file and the field.

Shapes (S states, A actions, n observation dims, r AR order, Z discrete observations, k horizon):
``transitions`` (A, S, S) the belief filter's model (its until's ``decided`` (S,) states absorbing),
``initial_belief`` (S,); VAR filter: ``lags`` (S, r, n, n), ``offsets`` (S, n), ``covs`` (S, n, n),
``initial_history`` (r, n); discrete filter: ``observation_matrix`` (S, Z), ``enabled`` (S, A);
alpha policy: ``alphas[t-1]`` (K_t, S) with ``vector_actions[t-1]`` (K_t,) for t steps to go;
table policy (fully observable): ``table`` (k, S), row ``k - t`` the action at t steps to go;
memoryless policy (fully observable, unbounded until): ``memoryless`` (S,) and ``horizon`` 0 (none);
finite-state controller (discrete, version 2): ``fsc_actions`` (Q,), ``fsc_edges`` (E, 3) rows
``(node, z, next node)``, ``fsc_fallback`` (Z,) the next node after z where no edge is given,
``fsc_initial`` (Z,) the node after the initial observation; ``horizon`` 0 when it has none;
``fsc_fallback`` is (F, Z) with ``fsc_family`` (Q,) choosing its row, ``fsc_uniform`` (Q,) bool nodes that
draw their action uniformly among those the last observation enables.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pctl_varpomdp.errors import PctlVarpomdpError

FORMAT = "pctl-varpomdp-controller"
VERSION = 2          # 2: finite-state controllers, unknown keys refused; version 1 files are still read
READS = (1, 2)
KINDS = ("var", "discrete", "observable")
ROW_TOLERANCE = 1e-9


SPARSE_DENSITY = 0.25   # arrays with fewer nonzero entries are written as coordinates


def _array_json(arr):
    """Nested lists, or ``{"shape", "index": [[i, j, ...]...], "value": [...]}`` for a sparse array."""
    if isinstance(arr, SparseRows):
        return arr.coordinates()
    nz = np.nonzero(arr)
    if arr.ndim < 2 or nz[0].size >= SPARSE_DENSITY * arr.size:
        return arr.tolist()
    return {"shape": list(arr.shape), "index": np.stack(nz, axis=1).tolist(), "value": arr[nz].tolist()}


class ControllerError(PctlVarpomdpError):
    """A controller file that cannot be used, or a runtime call out of protocol."""


@dataclass(frozen=True, eq=False)
class SparseRows:
    """(A, S, S) transitions held as one stacked CSR of (A*S, S) in numpy arrays (the runtime has no
    scipy): row ``a*S + s`` is ``T[a, s, :]``.  ``np.asarray`` gives the dense array."""

    shape: tuple
    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray

    @classmethod
    def from_coordinates(cls, shape: tuple, index: np.ndarray, value: np.ndarray) -> "SparseRows":
        """From (nnz, 3) coordinates ``(a, s, s')`` (duplicates summed, zeros dropped)."""
        A, S, _ = shape
        row, col = index[:, 0] * S + index[:, 1], index[:, 2]
        key = row * S + col
        uk, inv = np.unique(key, return_inverse=True)
        val = np.bincount(inv.reshape(-1), weights=value, minlength=uk.size)
        uk, val = uk[val != 0], val[val != 0]
        indptr = np.concatenate(([0], np.cumsum(np.bincount(uk // S, minlength=A * S))))
        return cls(tuple(shape), indptr, (uk % S).astype(np.int64), val)

    @classmethod
    def from_dense(cls, arr: np.ndarray) -> "SparseRows":
        nz = np.nonzero(arr)
        return cls.from_coordinates(arr.shape, np.stack(nz, axis=1), arr[nz])

    def __array__(self, dtype=None, copy=None):
        A, S, _ = self.shape
        out = np.zeros((A * S, S))
        out[np.repeat(np.arange(A * S), np.diff(self.indptr)), self.indices] = self.data
        return out.reshape(self.shape) if dtype is None else out.reshape(self.shape).astype(dtype)

    def coordinates(self) -> dict:
        A, S, _ = self.shape
        row = np.repeat(np.arange(A * S), np.diff(self.indptr))
        index = np.stack([row // S, row % S, self.indices], axis=1)
        return {"shape": list(self.shape), "index": index.tolist(), "value": self.data.tolist()}

    def row_sums(self) -> np.ndarray:
        """(A*S,) the sum of each stacked row."""
        return np.bincount(np.repeat(np.arange(self.indptr.size - 1), np.diff(self.indptr)), weights=self.data,
                           minlength=self.indptr.size - 1)

    def predict(self, beliefs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``b_n T[a_n]`` for beliefs (N, S) and actions (N,), one pass over each action's entries."""
        S = self.shape[1]
        out = np.zeros_like(beliefs)
        for a in np.unique(actions).tolist():
            rows = np.flatnonzero(actions == a)
            lo, hi = self.indptr[a * S], self.indptr[(a + 1) * S]
            src = np.repeat(np.arange(S), np.diff(self.indptr[a * S:(a + 1) * S + 1]))
            cols, w = self.indices[lo:hi], self.data[lo:hi]
            if rows.size == 1:
                out[rows[0]] = np.bincount(cols, weights=beliefs[rows[0], src] * w, minlength=S)
            else:
                acc = np.zeros((rows.size, S))
                np.add.at(acc, (slice(None), cols), beliefs[rows][:, src] * w)
                out[rows] = acc
        return out


@dataclass(frozen=True)
class Certificate:
    """The bracket ``[lower, upper]`` of THIS controller's probability of the property's path formula.

    ``bound`` is the side the controller was synthesised for (``upper`` for Pmin, ``lower`` for
    Pmax); ``exact``: both sides are deterministic bounds (else ``check_delta`` is the failure
    probability of the statistical one); ``confidence = 1 - model_delta - check_delta``;
    ``conditional_on`` lists what the bracket assumes; ``checker`` the bracket the checker printed for
    the optimum (synthesis only)."""

    property: str
    model_sha256: str
    lower: float
    upper: float
    bound_side: str
    exact: bool
    method: str
    confidence: float
    check_delta: float
    model_delta: float
    episodes: int = 0
    successes: int = 0
    value: float | None = None
    conditional_on: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    checker: dict | None = None
    runtime_episodes: int = 0           # VAR: episodes of the runtime on the point model (an estimate)
    runtime_successes: int = 0

    @property
    def bound(self) -> float:
        return self.upper if self.bound_side == "upper" else self.lower

    @property
    def rate(self) -> float | None:
        return self.successes / self.episodes if self.episodes else None

    def to_json(self) -> dict:
        return {"property": self.property, "model_sha256": self.model_sha256, "lower": self.lower,
                "upper": self.upper, "bound_side": self.bound_side, "bound": self.bound, "exact": self.exact,
                "method": self.method, "confidence": self.confidence, "check_delta": self.check_delta,
                "model_delta": self.model_delta, "episodes": self.episodes, "successes": self.successes,
                "rate": self.rate, "value": self.value, "conditional_on": list(self.conditional_on),
                "notes": list(self.notes), "checker": self.checker, "runtime_episodes": self.runtime_episodes,
                "runtime_successes": self.runtime_successes,
                "runtime_rate": self.runtime_successes / self.runtime_episodes if self.runtime_episodes else None}


@dataclass(frozen=True, eq=False)
class ControllerSpec:
    """Everything a controller file holds (see the module doc for the shapes)."""

    kind: str
    property: str
    objective: str                      # "max" | "min": the optimum of the until it was synthesised for
    horizon: int
    states: tuple[str, ...]
    actions: tuple[str, ...]
    model_name: str
    model_sha256: str
    initial_belief: np.ndarray
    transitions: "np.ndarray | SparseRows | None" = None   # discrete: SparseRows
    decided: np.ndarray | None = None   # (S,) bool: the until's yes and no states (absorbing in the filter)
    lags: np.ndarray | None = None
    offsets: np.ndarray | None = None
    covs: np.ndarray | None = None
    initial_history: np.ndarray | None = None
    observation_names: tuple[str, ...] = ()
    observation_matrix: np.ndarray | None = None
    enabled: np.ndarray | None = None
    select: str = "max"                 # alpha policy: arg max or arg min of b . alpha
    alphas: tuple[np.ndarray, ...] = ()
    vector_actions: tuple[np.ndarray, ...] = ()
    table: np.ndarray | None = None
    memoryless: np.ndarray | None = None  # (S,) one action per state, no horizon (``horizon`` 0)
    fsc_actions: np.ndarray | None = None  # finite-state controller (see the module doc)
    fsc_edges: np.ndarray | None = None
    fsc_fallback: np.ndarray | None = None
    fsc_family: np.ndarray | None = None
    fsc_uniform: np.ndarray | None = None
    fsc_initial: np.ndarray | None = None
    source: str = ""                    # which policy of the checker this is (pbvi, blind, plan, scheduler)
    certificate: Certificate | None = None
    extra: dict = field(default_factory=dict)

    @property
    def num_states(self) -> int:
        return len(self.states)

    def to_json(self) -> dict:
        filt: dict[str, Any] = {"initial_belief": self.initial_belief.tolist()}
        if self.kind != "observable":
            filt["transitions"] = _array_json(self.transitions)
            filt["decided"] = self.decided.tolist()
        if self.kind == "var":
            filt.update(lags=self.lags.tolist(), offsets=self.offsets.tolist(), covs=self.covs.tolist(),
                        initial_history=self.initial_history.tolist())
        if self.kind == "discrete":
            filt.update(observations=list(self.observation_names),
                        observation_matrix=_array_json(self.observation_matrix), enabled=self.enabled.tolist())
        if self.fsc_actions is not None:
            policy = {"type": "fsc", "rule": "play actions[node] (a node listed in uniform: a uniform draw among "
                                             "the actions the last observation enables); after observation z move "
                                             "to the node edges give for (node, z), else to "
                                             "fallback[family[node]][z]; the first node is initial[z0]",
                      "actions": self.fsc_actions.tolist(), "uniform": np.flatnonzero(self.fsc_uniform).tolist(),
                      "edges": self.fsc_edges.tolist(), "family": self.fsc_family.tolist(),
                      "fallback": self.fsc_fallback.tolist(), "initial": self.fsc_initial.tolist()}
        elif self.memoryless is not None:
            policy = {"type": "memoryless", "rule": "in every step play actions[actions_of[state]]",
                      "actions_of": self.memoryless.tolist()}
        elif self.kind == "observable":
            policy = {"type": "table", "rule": "at t steps to go play actions[table[horizon - t][state]]",
                      "table": self.table.tolist()}
        else:
            policy = {"type": "alpha", "select": self.select,
                      "rule": "at t steps to go play the action of the vector of stages[t-1] with the largest "
                              "(select=min: smallest) dot product with the belief",
                      "stages": [{"steps_to_go": t + 1, "alpha": a.tolist(), "actions": v.tolist()}
                                 for t, (a, v) in enumerate(zip(self.alphas, self.vector_actions))]}
        return {"format": FORMAT, "version": VERSION, "kind": self.kind, "property": self.property,
                "objective": self.objective, "horizon": self.horizon or None, "source": self.source,
                "model": {"name": self.model_name, "sha256": self.model_sha256},
                "states": list(self.states), "actions": list(self.actions), "filter": filt, "policy": policy,
                "certificate": None if self.certificate is None else self.certificate.to_json(),
                **({"extra": self.extra} if self.extra else {})}


# ------------------------------------------------------------------ reading
class _Reader:
    """Field access with messages naming the file and the field."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, key: str, what: str) -> ControllerError:
        return ControllerError(f"controller file {self.where}: {key}: {what}")

    def only(self, obj: dict, allowed, path: str = "") -> None:
        """Refuse keys this version does not define (a misspelt or foreign field is not ignored)."""
        extra = sorted(set(obj) - set(allowed))
        if extra:
            raise self.fail(f"{path}{extra[0]}", f"unknown field (known here: {', '.join(sorted(allowed))}); "
                                                 "remove it or rewrite the file with `pctl-varpomdp synthesize`")

    def get(self, obj: dict, key: str, types, path: str = ""):
        name = f"{path}{key}"
        if not isinstance(obj, dict) or key not in obj:
            raise self.fail(name, "missing; rewrite the file with `pctl-varpomdp synthesize`")
        value = obj[key]
        allowed = types if isinstance(types, tuple) else (types,)
        if not isinstance(value, allowed) or (isinstance(value, bool) and bool not in allowed):
            kinds = " or ".join(t.__name__ for t in allowed)
            raise self.fail(name, f"expected {kinds}, got {str(value)[:60]!r}")
        return value

    def array(self, obj: dict, key: str, shape: tuple, path: str = "", dtype=float, sparse: bool = False
              ) -> np.ndarray:
        name = f"{path}{key}"
        raw = self.get(obj, key, (list, dict) if sparse else list, path)
        try:
            arr = self._coordinates(raw, name) if isinstance(raw, dict) else np.array(raw, dtype=dtype)
        except (TypeError, ValueError):
            raise self.fail(name, "not a rectangular array of numbers") from None
        if arr.size == 0 and arr.ndim < len(shape):
            # JSON keeps no shape for an empty array (an order-0 model's lags and history): restore it
            arr = np.zeros(tuple(0 if d is None else d for d in shape), dtype=dtype)
        want = tuple(arr.shape[i] if d is None else d for i, d in enumerate(shape)) if arr.ndim == len(shape) else shape
        if arr.shape != want:
            dims = ", ".join("?" if d is None else str(d) for d in shape)
            raise self.fail(name, f"shape {arr.shape}, expected ({dims})")
        if dtype is float and not np.all(np.isfinite(arr)):
            raise self.fail(name, "holds a non-finite number")
        arr.setflags(write=False)
        return arr

    def _sparse_parts(self, raw: dict, name: str) -> tuple[tuple, np.ndarray, np.ndarray]:
        """``(shape, index (nnz, ndim), value (nnz,))`` of a sparse array ``{"shape", "index", "value"}``."""
        shape = tuple(int(d) for d in raw.get("shape", ()))
        index = np.array(raw.get("index", []), dtype=np.int64).reshape(-1, len(shape))
        value = np.array(raw.get("value", []), dtype=float)
        if not shape or min(shape) < 0 or index.shape[0] != value.size:
            raise self.fail(name, "a sparse array needs \"shape\", and as many \"index\" rows as \"value\"s")
        if index.size and (index.min() < 0 or (index >= np.array(shape)).any()):
            raise self.fail(name, f"an index lies outside the shape {shape}")
        return shape, index, value

    def _coordinates(self, raw: dict, name: str) -> np.ndarray:
        """A sparse array ``{"shape", "index", "value"}`` made dense."""
        shape, index, value = self._sparse_parts(raw, name)
        arr = np.zeros(shape)
        arr[tuple(index.T)] = value
        return arr

    def rows(self, obj: dict, key: str, shape: tuple, path: str = "") -> SparseRows:
        """(A, S, S) transitions as :class:`SparseRows` (from coordinates without a dense copy, or from
        nested lists), every row a distribution."""
        name = f"{path}{key}"
        raw = self.get(obj, key, (list, dict), path)
        if isinstance(raw, dict):
            try:
                got, index, value = self._sparse_parts(raw, name)
            except (TypeError, ValueError):
                raise self.fail(name, "not a sparse array of numbers") from None
            if got != shape:
                raise self.fail(name, f"shape {got}, expected {shape}")
            if not np.all(np.isfinite(value)):
                raise self.fail(name, "holds a non-finite number")
            if (value < 0).any():
                raise self.fail(name, "a negative entry")
            rows = SparseRows.from_coordinates(shape, index, value)
        else:
            rows = SparseRows.from_dense(self.array(obj, key, shape, path))
        sums = rows.row_sums()
        bad = np.flatnonzero(np.abs(sums - 1.0) > ROW_TOLERANCE)
        if bad.size or (rows.data < 0).any():
            row = int(bad[0]) if bad.size else 0
            raise self.fail(name, f"row {row} is not a probability distribution (negative entries or sum "
                                  f"{sums[row]:.12g} != 1)")
        return rows

    def stochastic(self, arr: np.ndarray, name: str) -> None:
        sums = arr.reshape(-1, arr.shape[-1]).sum(axis=1)
        bad = np.flatnonzero((np.abs(sums - 1.0) > ROW_TOLERANCE))
        if (arr < 0).any() or bad.size:
            row = int(bad[0]) if bad.size else int(np.argwhere(arr.reshape(-1, arr.shape[-1]) < 0)[0][0])
            raise self.fail(name, f"row {row} is not a probability distribution (negative entries or sum "
                                  f"{sums[row]:.12g} != 1)")


def _names(reader: _Reader, obj: dict, key: str) -> tuple[str, ...]:
    names = reader.get(obj, key, list)
    if not names or not all(isinstance(x, str) for x in names) or len(set(names)) != len(names):
        raise reader.fail(key, "must be a non-empty list of distinct names")
    return tuple(names)


POLICY_KEYS = {"alpha": ("select", "stages"), "table": ("table",), "memoryless": ("actions_of",),
               "fsc": ("actions", "uniform", "edges", "family", "fallback", "initial")}


def _fsc(reader: _Reader, pol: dict, A: int, Z: int) -> dict:
    p = "policy."
    acts = reader.array(pol, "actions", (None,), p, dtype=np.int64)
    Q = acts.shape[0]
    if Q == 0 or acts.min() < 0 or acts.max() >= A:
        raise reader.fail(p + "actions", f"need at least one node and action indices in 0..{A - 1}")
    edges = reader.array(pol, "edges", (None, 3), p, dtype=np.int64)
    fallback = reader.array(pol, "fallback", (None, Z), p, dtype=np.int64)
    family = reader.array(pol, "family", (Q,), p, dtype=np.int64)
    initial = reader.array(pol, "initial", (Z,), p, dtype=np.int64)
    listed = reader.array(pol, "uniform", (None,), p, dtype=np.int64)
    if family.min() < 0 or family.max() >= fallback.shape[0]:
        raise reader.fail(p + "family", f"rows of fallback lie in 0..{fallback.shape[0] - 1}")
    for name, nodes in (("edges", edges[:, [0, 2]]), ("fallback", fallback), ("initial", initial),
                        ("uniform", listed)):
        if nodes.size and (nodes.min() < 0 or nodes.max() >= Q):
            raise reader.fail(p + name, f"node indices must lie in 0..{Q - 1}")
    if edges.size and (edges[:, 1].min() < 0 or edges[:, 1].max() >= Z):
        raise reader.fail(p + "edges", f"observation indices must lie in 0..{Z - 1}")
    if np.unique(edges[:, 0] * Z + edges[:, 1]).size != edges.shape[0]:
        raise reader.fail(p + "edges", "two moves for the same (node, observation)")
    uniform = np.zeros(Q, bool)
    uniform[listed] = True
    return {"fsc_actions": acts, "fsc_edges": edges, "fsc_fallback": fallback, "fsc_initial": initial,
            "fsc_family": family, "fsc_uniform": uniform}


def _policy(reader: _Reader, doc: dict, kind: str, horizon: int, S: int, A: int, Z: int, version: int) -> dict:
    pol = reader.get(doc, "policy", dict)
    ptype = reader.get(pol, "type", str, "policy.")
    types = {"observable": ("table", "memoryless"), "var": ("alpha",),
             "discrete": ("alpha", "fsc") if version >= 2 else ("alpha",)}[kind]
    if ptype not in types:
        raise reader.fail("policy.type", f"{ptype!r}; a {kind} controller of version {version} has type "
                                         + " or ".join(repr(t) for t in types))
    reader.only(pol, ("type", "rule") + POLICY_KEYS[ptype], "policy.")
    if ptype == "fsc":
        return _fsc(reader, pol, A, Z)
    if kind == "observable" and ptype == "memoryless" and horizon == 0:
        acts = reader.array(pol, "actions_of", (S,), "policy.", dtype=np.int64)
        if acts.min() < 0 or acts.max() >= A:
            raise reader.fail("policy.actions_of", f"action indices must lie in 0..{A - 1}")
        return {"memoryless": acts}
    if horizon == 0:
        raise reader.fail("horizon", "null (no horizon) is for memoryless policies only; give the steps it acts")
    if kind == "observable":
        if ptype != "table":
            raise reader.fail("policy.type", f"{ptype!r}; a fully observable controller has type 'table' "
                                             "(or 'memoryless' with horizon null)")
        table = reader.array(pol, "table", (horizon, S), "policy.", dtype=np.int64)
        if table.size and (table.min() < 0 or table.max() >= A):
            raise reader.fail("policy.table", f"action indices must lie in 0..{A - 1}")
        return {"table": table}
    if ptype != "alpha":
        raise reader.fail("policy.type", f"{ptype!r}; a partially observable controller has type 'alpha'"
                                         + (" (discrete ones also 'fsc', from version 2 on)" if kind == "discrete" else ""))
    select = reader.get(pol, "select", str, "policy.")
    if select not in ("max", "min"):
        raise reader.fail("policy.select", f"{select!r}; use 'max' or 'min'")
    stages = reader.get(pol, "stages", list, "policy.")
    if len(stages) != horizon:
        raise reader.fail("policy.stages", f"{len(stages)} stages for horizon {horizon}; one per step to go")
    alphas, acts = [], []
    for t, stage in enumerate(stages):
        where = f"policy.stages[{t}]."
        if isinstance(stage, dict):
            reader.only(stage, ("steps_to_go", "alpha", "actions"), where)
        a = reader.array(stage, "alpha", (None, S), where)
        v = reader.array(stage, "actions", (a.shape[0],), where, dtype=np.int64)
        if a.shape[0] == 0 or v.min() < 0 or v.max() >= A:
            raise reader.fail(where + "actions", f"need at least one vector and action indices in 0..{A - 1}")
        alphas.append(a)
        acts.append(v)
    return {"select": select, "alphas": tuple(alphas), "vector_actions": tuple(acts)}


FILTER_KEYS = {"observable": ("initial_belief",),
               "var": ("initial_belief", "transitions", "decided", "lags", "offsets", "covs", "initial_history"),
               "discrete": ("initial_belief", "transitions", "decided", "observations", "observation_matrix",
                            "enabled")}
CERTIFICATE_KEYS = ("property", "model_sha256", "lower", "upper", "bound_side", "bound", "exact", "method",
                    "confidence", "check_delta", "model_delta", "episodes", "successes", "rate", "value",
                    "conditional_on", "notes", "checker", "runtime_episodes", "runtime_successes", "runtime_rate")
TOP_KEYS = ("format", "version", "kind", "property", "objective", "horizon", "source", "model", "states", "actions",
            "filter", "policy", "certificate", "extra")


def _filter(reader: _Reader, doc: dict, kind: str, S: int, A: int) -> dict:
    filt = reader.get(doc, "filter", dict)
    p = "filter."
    reader.only(filt, FILTER_KEYS[kind], p)
    out: dict[str, Any] = {"initial_belief": reader.array(filt, "initial_belief", (S,), p)}
    reader.stochastic(out["initial_belief"][None, :], p + "initial_belief")
    if kind == "observable":
        return out
    if kind == "discrete":      # held sparse: Storm's models have thousands of states
        out["transitions"] = reader.rows(filt, "transitions", (A, S, S), p)
    else:
        out["transitions"] = reader.array(filt, "transitions", (A, S, S), p, sparse=True)
        reader.stochastic(out["transitions"], p + "transitions")
    out["decided"] = reader.array(filt, "decided", (S,), p, dtype=bool)
    if kind == "var":
        offsets = reader.array(filt, "offsets", (S, None), p)
        n = offsets.shape[1]
        lags = reader.array(filt, "lags", (S, None, n, n), p)
        covs = reader.array(filt, "covs", (S, n, n), p)
        if not np.allclose(covs, covs.transpose(0, 2, 1), atol=1e-12):
            raise reader.fail(p + "covs", "not symmetric")
        try:
            np.linalg.cholesky(covs)
        except np.linalg.LinAlgError:
            raise reader.fail(p + "covs", "a covariance is not positive definite") from None
        out.update(offsets=offsets, lags=lags, covs=covs,
                   initial_history=reader.array(filt, "initial_history", (lags.shape[1], n), p))
    else:
        names = _names(reader, filt, "observations")
        out["observation_names"] = names
        out["observation_matrix"] = reader.array(filt, "observation_matrix", (S, len(names)), p, sparse=True)
        reader.stochastic(out["observation_matrix"], p + "observation_matrix")
        enabled = reader.array(filt, "enabled", (S, A), p, dtype=bool)
        if not enabled.any(axis=1).all():
            raise reader.fail(p + "enabled", f"state {int(np.flatnonzero(~enabled.any(1))[0])} enables no action")
        out["enabled"] = enabled
    return out


def _certificate(reader: _Reader, doc: dict) -> Certificate | None:
    cert = doc.get("certificate")
    if cert is None:
        return None
    if not isinstance(cert, dict):
        raise reader.fail("certificate", "expected an object (or null)")
    reader.only(cert, CERTIFICATE_KEYS, "certificate.")
    g = lambda k, t: reader.get(cert, k, t, "certificate.")  # noqa: E731
    num = (int, float)
    side = g("bound_side", str)
    if side not in ("lower", "upper"):
        raise reader.fail("certificate.bound_side", f"{side!r}; use 'lower' or 'upper'")
    lower, upper = float(g("lower", num)), float(g("upper", num))
    if not 0.0 <= lower <= upper <= 1.0:
        raise reader.fail("certificate", f"bracket [{lower}, {upper}] is not inside [0, 1]")
    value = cert.get("value")
    return Certificate(
        property=g("property", str), model_sha256=g("model_sha256", str), lower=lower, upper=upper,
        bound_side=side, exact=bool(g("exact", bool)), method=g("method", str),
        confidence=float(g("confidence", num)), check_delta=float(g("check_delta", num)),
        model_delta=float(g("model_delta", num)), episodes=int(g("episodes", int)),
        successes=int(g("successes", int)), value=None if value is None else float(value),
        conditional_on=tuple(g("conditional_on", list)), notes=tuple(cert.get("notes", ())),
        checker=cert.get("checker"), runtime_episodes=int(cert.get("runtime_episodes") or 0),
        runtime_successes=int(cert.get("runtime_successes") or 0))


def spec_from_json(doc: Any, where: str = "<dict>") -> ControllerSpec:
    """Validate a parsed controller document; every defect raises one :class:`ControllerError`."""
    reader = _Reader(where)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ControllerError(f"controller file {where}: not a controller (its \"format\" must be {FORMAT!r}); "
                              "write one with `pctl-varpomdp synthesize MODEL PROPERTY --out FILE`")
    version = doc.get("version")
    if version not in READS or isinstance(version, bool):
        raise reader.fail("version", f"{version!r}; this pctl-varpomdp reads versions "
                                     f"{', '.join(map(str, READS))} (a newer file needs a newer pctl-varpomdp)")
    reader.only(doc, TOP_KEYS)
    kind = reader.get(doc, "kind", str)
    if kind not in KINDS:
        raise reader.fail("kind", f"{kind!r}; one of {', '.join(KINDS)}")
    objective = reader.get(doc, "objective", str)
    if objective not in ("max", "min"):
        raise reader.fail("objective", f"{objective!r}; use 'max' or 'min'")
    horizon = 0 if doc.get("horizon", 0) is None else reader.get(doc, "horizon", int)
    if horizon < 0 or horizon == 0 and doc.get("horizon") is not None:
        raise reader.fail("horizon", f"{horizon}; a controller acts at least once (null: no horizon)")
    states, actions = _names(reader, doc, "states"), _names(reader, doc, "actions")
    model = reader.get(doc, "model", dict)
    reader.only(model, ("name", "sha256"), "model.")
    filt = _filter(reader, doc, kind, len(states), len(actions))
    Z = len(filt.get("observation_names", ()))
    parts = {**filt, **_policy(reader, doc, kind, horizon, len(states), len(actions), Z, version)}
    return ControllerSpec(kind=kind, property=reader.get(doc, "property", str), objective=objective,
                          horizon=horizon, states=states, actions=actions,
                          model_name=reader.get(model, "name", str, "model."),
                          model_sha256=reader.get(model, "sha256", str, "model."),
                          source=str(doc.get("source", "")), certificate=_certificate(reader, doc),
                          extra=dict(doc.get("extra", {})), **parts)


def read_controller(path) -> ControllerSpec:
    """Load and validate a controller file."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except OSError as err:
        raise ControllerError(f"controller file {path}: cannot read it ({err.strerror or err})") from None
    except (ValueError, UnicodeDecodeError) as err:
        raise ControllerError(f"controller file {path}: not valid JSON ({err})") from None
    return spec_from_json(doc, str(path))


__all__ = ["FORMAT", "VERSION", "ControllerError", "Certificate", "ControllerSpec", "SparseRows", "spec_from_json",
           "read_controller"]
