"""The VAR-POMDP model as an immutable value (docs/semantics.md, "The model").

Structure only: loading, validation and saving live in :mod:`.io`.  Arrays are
made read-only on construction so a model can be shared between checks.

Shapes (S states, A actions, n observation dims, r AR order):

* ``transitions``: tuple of A ``scipy.sparse.csr_array`` of shape (S, S), rows
  stochastic.  ``transitions_lower`` / ``transitions_upper`` (interval models)
  are tuples of CSR arrays with **exactly the same** ``indptr``/``indices`` as
  the point matrix of the same action (explicit zeros kept), so row-wise
  vectorised algorithms can work on ``.data`` directly.
* ``labels``: label name -> boolean mask (S,).
* ``initial_belief``: (S,), sums to 1.
* ``observations``: :class:`ObservationModel` (VAR emissions),
  :class:`DiscreteObservations` (a classic POMDP's observation function) or
  ``None`` (fully observable).
* ``initial_history``: (r, n), oldest first (last row = most recent); zeros
  when not given; shape (0, 0) for fully observable and discrete models.
* ``enabled``: (S, A) bool, the actions available in each state (all True
  unless the model restricts them).  The row of a disabled pair is empty in
  ``transitions``; partially observable models enable the same actions in
  states that can emit the same observation (checked by ``validate_model``),
  so an observation-based policy always knows which actions it may pick.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping

import numpy as np
import scipy.sparse as sp


def _frozen(array: np.ndarray, dtype=float) -> np.ndarray:
    out = np.array(array, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class ObservationModel:
    """Per-mode AR(r) Gaussian emissions ``o_t = sum_i A_i o_{t-i} + c + e``.

    ``lags`` (S, r, n, n) with ``lags[s, i]`` multiplying the observation i+1
    steps back; ``offsets`` (S, n); ``covs`` (S, n, n) symmetric positive
    definite; ``chol`` (S, n, n) lower Cholesky factors, computed once.
    """

    lags: np.ndarray
    offsets: np.ndarray
    covs: np.ndarray
    chol: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        lags = _frozen(self.lags)
        offsets = _frozen(self.offsets)
        covs = _frozen(self.covs)
        object.__setattr__(self, "lags", lags)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "covs", covs)
        object.__setattr__(self, "chol", _frozen(np.linalg.cholesky(covs)))

    @property
    def dim(self) -> int:
        return self.offsets.shape[1]

    @property
    def order(self) -> int:
        return self.lags.shape[1]

    @cached_property
    def log_det(self) -> np.ndarray:
        """(S,) log-determinants of the covariances."""
        return 2.0 * np.log(np.diagonal(self.chol, axis1=1, axis2=2)).sum(axis=1)

    @cached_property
    def chol_inv(self) -> np.ndarray:
        """(S, n, n) inverses of the Cholesky factors (whitening matrices)."""
        eye = np.broadcast_to(np.eye(self.dim), self.chol.shape)
        out = np.linalg.solve(self.chol, eye)
        out.setflags(write=False)
        return out

    @cached_property
    def shares_lags(self) -> bool:
        """True when every mode has the same lag matrices (paper's history independence holds)."""
        return bool(np.all(self.lags == self.lags[:1]))

    @cached_property
    def _stacked_lags(self) -> np.ndarray:
        """(r n, S n): ``[(i, k), (s, j)] = lags[s, i, j, k]``, so all modes' means are ONE GEMM."""
        s_count, r, n = self.lags.shape[0], self.order, self.dim
        return self.lags.transpose(1, 3, 0, 2).reshape(r * n, s_count * n)

    @cached_property
    def _whitening(self) -> tuple[np.ndarray, np.ndarray]:
        """(n (r+1), S n) matrix and (S n,) constant of the whitened residuals.

        ``W_s (o - sum_i A_{s,i} h_i - c_s)`` is linear in ``[o, h (most recent first)]``,
        so every mode's whitened residual comes out of one matrix product.
        """
        w = self.chol_inv
        s_count, n = w.shape[0], self.dim
        blocks = [w.transpose(2, 0, 1).reshape(n, s_count * n)]
        if self.order:
            wa = np.matmul(w[:, None], self.lags)  # (S, r, n, n): W_s A_{s,i}
            blocks.append(-wa.transpose(1, 3, 0, 2).reshape(self.order * n, s_count * n))
        const = -np.einsum("sij,sj->si", w, self.offsets).reshape(-1)
        return np.vstack(blocks), const

    def predictive_means(self, history: np.ndarray) -> np.ndarray:
        """Means ``mu_s(h)`` of the next observation for every mode.

        ``history`` (..., r, n) oldest first -> (..., S, n).
        """
        s_count, r, n = self.lags.shape[0], self.order, self.dim
        lead = history.shape[:-2]
        if r == 0:
            return np.broadcast_to(self.offsets, lead + (s_count, n)).copy()
        # lags[s, i] multiplies history[..., r-1-i, :] (i+1 steps back).
        recent_first = history[..., ::-1, :].reshape(-1, r * n)
        return (recent_first @ self._stacked_lags).reshape(lead + (s_count, n)) + self.offsets

    def log_likelihoods(self, obs: np.ndarray, history: np.ndarray) -> np.ndarray:
        """``log N(obs; mu_s(h), Sigma_s)`` for every mode.

        ``obs`` (..., n), ``history`` (..., r, n) -> (..., S).
        """
        s_count, r, n = self.lags.shape[0], self.order, self.dim
        lead = obs.shape[:-1]
        x = obs.reshape(-1, n)
        if r:
            x = np.concatenate([x, history[..., ::-1, :].reshape(-1, r * n)], axis=1)
        matrix, const = self._whitening
        white = (x @ matrix + const).reshape(-1, s_count, n)
        maha = np.einsum("bsi,bsi->bs", white, white).reshape(lead + (s_count,))
        return -0.5 * (maha + self.log_det + n * np.log(2 * np.pi))


@dataclass(frozen=True, eq=False)
class DiscreteObservations:
    """A classic POMDP's observation function over Z named observations.

    ``probs[s', z]`` is the probability of seeing z on entering s' (and of
    seeing z at step 0 when the initial state is s'); rows sum to 1.  Stored
    as an (S, Z) CSR array, so Storm's deterministic observations (one-hot
    rows) cost one entry per state; ``matrix`` is the dense view.
    """

    names: tuple[str, ...]
    probs: sp.csr_array

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(self.names))
        m = sp.csr_array(self.probs, dtype=float)
        m.sum_duplicates()
        m.sort_indices()
        for arr in (m.data, m.indices, m.indptr):
            arr.setflags(write=False)
        object.__setattr__(self, "probs", m)

    @staticmethod
    def deterministic_of(names, observation_of: np.ndarray) -> "DiscreteObservations":
        """Each state s sees ``names[observation_of[s]]`` with probability 1 (Storm's POMDPs)."""
        z = np.asarray(observation_of, dtype=np.int64)
        S = z.size
        return DiscreteObservations(names, sp.csr_array((np.ones(S), z, np.arange(S + 1)),
                                                        shape=(S, len(names))))

    @property
    def num_observations(self) -> int:
        return len(self.names)

    @cached_property
    def matrix(self) -> np.ndarray:
        """Dense (S, Z) observation probabilities."""
        out = self.probs.toarray()
        out.setflags(write=False)
        return out

    @cached_property
    def deterministic(self) -> bool:
        """True when every state emits one observation with probability 1."""
        m = self.probs
        return bool(np.all(np.diff(m.indptr) == 1) and np.all(m.data == 1.0))

    @cached_property
    def observation_of(self) -> np.ndarray:
        """(S,) the most likely observation of each state (its observation when deterministic)."""
        m = self.probs
        out = np.zeros(m.shape[0], dtype=np.int64)
        rows = np.flatnonzero(np.diff(m.indptr))
        if rows.size:
            # reduceat gives each row's maximum; the first entry reaching it is the argmax
            best = np.maximum.reduceat(m.data, m.indptr[rows])
            rowid = np.repeat(np.arange(m.shape[0]), np.diff(m.indptr))
            hit = np.flatnonzero(m.data == best[np.searchsorted(rows, rowid)])
            first = hit[np.unique(rowid[hit], return_index=True)[1]]
            out[rowid[first]] = m.indices[first]
        out.setflags(write=False)
        return out


RESERVED_LABELS = ("init", "true", "false", "deadlock")


def reserved_label(name: str) -> str | None:
    """Why a user may not name a label (or a state) ``name``; None when the name is free.

    ``"init"`` is built in (the support of the initial belief; Storm's initial-state marker in DRN),
    ``true`` / ``false`` are PCTL's constants and ``"deadlock"`` is Storm's label of states without a
    choice, so such a label would have two meanings."""
    if name == "init":
        return ('"init" is built in: the states of the initial belief (in DRN, Storm\'s initial-state '
                "marker); choose another name")
    if name in ("true", "false"):
        return f'"{name}" is a PCTL constant ({name} holds in {"every" if name == "true" else "no"} state); ' \
               "choose another name"
    if name == "deadlock":
        return '"deadlock" is Storm\'s label of the states without a choice; choose another name'
    return None


@dataclass(frozen=True, eq=False)
class VarPomdp:
    """A (possibly interval, possibly fully observable) VAR-POMDP."""

    states: tuple[str, ...]
    actions: tuple[str, ...]
    transitions: tuple[sp.csr_array, ...]
    labels: Mapping[str, np.ndarray]
    initial_belief: np.ndarray
    observations: ObservationModel | DiscreteObservations | None = None
    initial_history: np.ndarray | None = None
    transitions_lower: tuple[sp.csr_array, ...] | None = None
    transitions_upper: tuple[sp.csr_array, ...] | None = None
    name: str = ""
    delta: float | None = None  # confidence parameter of a learned interval model
    metadata: Mapping[str, object] = field(default_factory=dict)
    enabled: np.ndarray | None = None  # (S, A) bool; None = every action everywhere

    def __post_init__(self):
        object.__setattr__(self, "states", tuple(self.states))
        object.__setattr__(self, "actions", tuple(self.actions))
        object.__setattr__(self, "transitions", tuple(sp.csr_array(t) for t in self.transitions))
        object.__setattr__(self, "labels", {k: _frozen(v, bool) for k, v in self.labels.items()})
        object.__setattr__(self, "initial_belief", _frozen(self.initial_belief))
        if self.enabled is None:
            enabled = np.ones((len(self.states), len(self.actions)), dtype=bool)
        else:
            enabled = self.enabled
        object.__setattr__(self, "enabled", _frozen(enabled, bool))
        if not isinstance(self.observations, ObservationModel):
            hist = np.zeros((0, 0))
        elif self.initial_history is None:
            hist = np.zeros((self.observations.order, self.observations.dim))
        else:
            hist = self.initial_history
        object.__setattr__(self, "initial_history", _frozen(hist))

    # -- sizes ---------------------------------------------------------------
    @property
    def num_states(self) -> int:
        return len(self.states)

    @property
    def num_actions(self) -> int:
        return len(self.actions)

    @property
    def is_fully_observable(self) -> bool:
        return self.observations is None

    @property
    def is_discrete_pomdp(self) -> bool:
        """Partially observable with a discrete observation function (a classic POMDP)."""
        return isinstance(self.observations, DiscreteObservations)

    @property
    def has_var_observations(self) -> bool:
        return isinstance(self.observations, ObservationModel)

    @cached_property
    def all_enabled(self) -> bool:
        """True when every action is available in every state."""
        return bool(self.enabled.all())

    @cached_property
    def observation_enabled(self) -> np.ndarray:
        """(Z, A) actions available under each discrete observation (all True for unseen ones).

        Meaningful on validated models, where states sharing an observation share their actions.
        """
        obs = self.observations
        if not isinstance(obs, DiscreteObservations):
            raise ValueError("observation_enabled needs discrete observations")
        m = obs.probs
        out = np.ones((obs.num_observations, self.num_actions), dtype=bool)
        rowid = np.repeat(np.arange(self.num_states), np.diff(m.indptr))
        pos = m.data > 0
        out[m.indices[pos]] = self.enabled[rowid[pos]]
        out.setflags(write=False)
        return out

    @property
    def is_interval(self) -> bool:
        return self.transitions_lower is not None

    @property
    def num_transitions(self) -> int:
        """Number of stored (state, action, successor) entries."""
        return int(sum(t.nnz for t in self.transitions))

    # -- derived views -------------------------------------------------------
    @cached_property
    def transition_tensor(self) -> np.ndarray:
        """Dense (A, S, S) point transitions; only for small models (PBVI)."""
        out = np.stack([t.toarray() for t in self.transitions])
        out.setflags(write=False)
        return out

    def label_mask(self, name: str) -> np.ndarray:
        """Boolean (S,) mask of a label; ``"init"`` is the support of the initial belief."""
        if name == "init" and name not in self.labels:
            return self.initial_belief > 0
        return self.labels[name]

    def state_index(self, name: str) -> int:
        return self.states.index(name)
