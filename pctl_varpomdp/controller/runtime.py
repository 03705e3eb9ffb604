"""Run a controller file on live observations: numpy only (no checker, scipy or lark).

Protocol (docs/controllers.md#runtime)::

    c = Controller.load("controller.json")
    c.reset()                       # VAR: history h0 (default the model's); discrete: observation z0
    while c.steps_left:
        action = c.act()            # the action name to apply now
        ...                         # the world moves
        c.observe(observation)      # VAR: an (n,) vector; discrete: a name or index; observable: the state

``act`` and ``observe`` alternate; acting after the horizon, observing twice, non-finite or
wrongly shaped observations raise :class:`~.format.ControllerError`.  ``decided`` turns True once
the until is decided (the belief lies in its yes / no states, where the filter's model stops: an
observation only the world beyond that point can give is taken as that news, not as an error).

The batched filters and policies below are what the certificate's simulation runs
(:mod:`.evaluation`), so the certified code and the deployed code are one.  VAR filter: the
whitened AR residuals of every mode are ONE matrix product ``[o, h (most recent first)] @ M + c``
(M precomputed from the Cholesky factors), then ``b'(s') ∝ (b T_a)(s') exp(-|w_s'|^2 / 2) / sqrt(det)``
in max-shifted log space (a 12-dim likelihood underflows in linear space).
"""

from __future__ import annotations

import numpy as np

from pctl_varpomdp.controller.format import ControllerError, ControllerSpec, SparseRows, read_controller


# ------------------------------------------------------------------ batched filters
def predict(beliefs: np.ndarray, T, actions: np.ndarray) -> np.ndarray:
    """``b_n T[a_n]`` for beliefs (N, S) and actions (N,): one GEMM per action used (never (N, S, S));
    ``T`` (A, S, S) dense or :class:`~.format.SparseRows`."""
    if isinstance(T, SparseRows):
        return T.predict(beliefs, np.asarray(actions))
    if beliefs.shape[0] == 1:
        return beliefs @ T[int(actions[0])]
    out = np.empty_like(beliefs)
    for a in np.unique(actions):
        rows = actions == a
        out[rows] = beliefs[rows] @ T[a]
    return out


class VarFilter:
    """Exact belief filter of a VAR observation model; beliefs (N, S), histories (N, r, n)."""

    def __init__(self, spec: ControllerSpec):
        self.T = np.ascontiguousarray(spec.transitions)            # (A, S, S)
        S, r, n = spec.lags.shape[0], spec.lags.shape[1], spec.offsets.shape[1]
        self.order, self.dim, self.num_states = r, n, S
        chol = np.linalg.cholesky(spec.covs)
        w = np.linalg.solve(chol, np.broadcast_to(np.eye(n), chol.shape))   # (S, n, n) whitening W_s
        blocks = [w.transpose(2, 0, 1).reshape(n, S * n)]
        if r:
            wa = np.matmul(w[:, None], spec.lags)                   # (S, r, n, n): W_s A_{s,i}
            blocks.append(-wa.transpose(1, 3, 0, 2).reshape(r * n, S * n))
        self.matrix = np.ascontiguousarray(np.vstack(blocks))       # (n (r + 1), S n)
        self.const = -np.einsum("sij,sj->si", w, spec.offsets).reshape(-1)
        log_det = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        self.log_norm = -0.5 * (log_det + n * np.log(2.0 * np.pi))  # (S,)

    def log_likelihoods(self, obs: np.ndarray, history: np.ndarray) -> np.ndarray:
        """(N, n), (N, r, n) -> (N, S) ``log N(o; mu_s(h), Sigma_s)``."""
        x = obs if not self.order else np.concatenate(
            [obs, history[:, ::-1, :].reshape(obs.shape[0], -1)], axis=1)
        white = (x @ self.matrix + self.const).reshape(obs.shape[0], self.num_states, self.dim)
        return self.log_norm - 0.5 * np.einsum("nsi,nsi->ns", white, white)

    def update(self, beliefs: np.ndarray, actions: np.ndarray, obs: np.ndarray, history: np.ndarray):
        """One step for N beliefs: returns (new beliefs (N, S), shifted histories (N, r, n))."""
        pred = predict(beliefs, self.T, actions)
        with np.errstate(divide="ignore"):
            log_post = np.log(pred) + self.log_likelihoods(obs, history)
        log_post -= log_post.max(axis=1, keepdims=True)
        post = np.exp(log_post)
        post /= post.sum(axis=1, keepdims=True)
        if self.order:
            history = np.concatenate([history[:, 1:, :], obs[:, None, :]], axis=1)
        return post, history


class DiscreteFilter:
    """Exact belief filter of a discrete observation function ``O[s', z]``; beliefs (N, S)."""

    def __init__(self, spec: ControllerSpec):
        self.T = spec.transitions if isinstance(spec.transitions, SparseRows) else \
            SparseRows.from_dense(np.asarray(spec.transitions, float))
        self.O = np.ascontiguousarray(spec.observation_matrix)
        self.disabled = (~spec.enabled).astype(float)               # (S, A)
        # (Z, A) actions enabled in every state that can show z: the world's true state is one of them,
        # whatever the belief says (on Storm's POMDPs the enabled set is a function of the observation)
        self.seen_enabled = ((self.O > 0).T.astype(float) @ self.disabled) == 0

    def condition(self, pred: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior of predicted beliefs (N, S) given observations z (N,): (posteriors, P(z) (N,))."""
        joint = pred * self.O[:, z].T
        prob = joint.sum(axis=1)
        post = np.divide(joint, prob[:, None], out=np.zeros_like(joint), where=prob[:, None] > 0)
        return post, prob

    def update(self, beliefs: np.ndarray, actions: np.ndarray, z: np.ndarray):
        return self.condition(predict(beliefs, self.T, actions), z)

    def available(self, beliefs: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """(N, A) actions enabled in every state of each belief's support and, given the last observations
        z (N,), in every state that can show z; where the two share none (a belief the world has left,
        e.g. a decided one), the observation's set alone, then the belief's."""
        support = ((beliefs > 0) @ self.disabled) == 0
        if z is None:
            return support
        seen = self.seen_enabled[z]
        both = support & seen
        return np.where(both.any(axis=1, keepdims=True), both,
                        np.where(seen.any(axis=1, keepdims=True), seen, support))


class AlphaPolicy:
    """Greedy choice over the stored alpha vectors (restricted to available actions when given)."""

    def __init__(self, spec: ControllerSpec):
        self.alphas_t = tuple(np.ascontiguousarray(a.T) for a in spec.alphas)   # (S, K_t)
        self.acts = spec.vector_actions
        self.maximize = spec.select == "max"

    def act(self, beliefs: np.ndarray, steps_to_go: int, available: np.ndarray | None = None) -> np.ndarray:
        """Action indices (N,) for beliefs (N, S) with ``steps_to_go`` steps left."""
        scores = beliefs @ self.alphas_t[steps_to_go - 1]
        acts = self.acts[steps_to_go - 1]
        if available is None:
            k = scores.argmax(axis=1) if self.maximize else scores.argmin(axis=1)
            return acts[k]
        ok = available[:, acts]
        scores = np.where(ok, scores, -np.inf if self.maximize else np.inf)
        k = scores.argmax(axis=1) if self.maximize else scores.argmin(axis=1)
        # no stored vector's action is available (a decided belief keeps only the vectors of the plan's
        # undecided beliefs): any available action, as the value there no longer depends on it
        return np.where(ok.any(axis=1), acts[k], available.argmax(axis=1))


class FscPolicy:
    """A finite-state controller: ``actions[node]``; after observation z the node ``edges`` give for
    (node, z), else ``fallback[z]``; the first node ``initial[z0]``."""

    def __init__(self, spec: ControllerSpec):
        self.actions = spec.fsc_actions
        self.Z = spec.fsc_fallback.shape[1]
        key = spec.fsc_edges[:, 0] * self.Z + spec.fsc_edges[:, 1]
        order = np.argsort(key)
        self.keys, self.next = key[order], spec.fsc_edges[order, 2]
        self.fallback, self.initial = spec.fsc_fallback, spec.fsc_initial
        self.family, self.uniform = spec.fsc_family, spec.fsc_uniform

    def move(self, nodes: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Next nodes (N,) after observations z (N,)."""
        default = self.fallback[self.family[nodes], z]
        if self.keys.size == 0:
            return default
        key = nodes * self.Z + z
        at = np.minimum(np.searchsorted(self.keys, key), self.keys.size - 1)
        return np.where(self.keys[at] == key, self.next[at], default)


# ------------------------------------------------------------------ the runtime
class Controller:
    """A loaded controller; see the module doc for the protocol."""

    def __init__(self, spec: ControllerSpec, seed=None):
        self.spec = spec
        self.kind = spec.kind
        self._rng = np.random.default_rng(seed)   # an FSC's uniform nodes draw their action from it
        self.actions = spec.actions
        if spec.kind == "var":
            self._filter = VarFilter(spec)
        elif spec.kind == "discrete":
            self._filter = DiscreteFilter(spec)
            self._obs_index = {name: i for i, name in enumerate(spec.observation_names)}
        else:
            self._state_index = {name: i for i, name in enumerate(spec.states)}
        self._fsc = FscPolicy(spec) if spec.fsc_actions is not None else None
        self._policy = AlphaPolicy(spec) if spec.kind != "observable" and self._fsc is None else None
        self._node = 0                      # FSC: the current node
        self._open = spec.memoryless is not None or (self._fsc is not None and spec.horizon == 0)
        self._belief: np.ndarray | None = None
        self._history = None
        self._steps_left = 0
        self._pending: int | None = None    # the action played and not yet observed
        self._seen: int | None = None       # discrete: the last observation (its enabled actions)
        self._decided_mask = spec.decided

    @property
    def decided(self) -> bool:
        """True when the belief lies in the until's yes / no states: the property is settled."""
        self._require_reset()
        mask = self._decided_mask
        return bool(mask is not None and self._belief[0, ~mask].sum() <= 1e-12)

    @classmethod
    def load(cls, path, seed=None) -> "Controller":
        """``seed``: of the draws of an FSC's uniform nodes (None: fresh entropy)."""
        return cls(read_controller(path), seed)

    # -- state ----------------------------------------------------------------
    @property
    def belief(self) -> np.ndarray:
        """(S,) the current belief over ``spec.states`` (a copy)."""
        self._require_reset()
        return self._belief[0].copy()

    @property
    def history(self) -> np.ndarray | None:
        """VAR controllers: the last r observations (r, n), oldest first."""
        return None if self._history is None else self._history[0].copy()

    @property
    def steps_left(self) -> int | None:
        """Steps the controller may still act (None: a memoryless controller, no horizon)."""
        return None if self._open else self._steps_left

    def _require_reset(self) -> None:
        if self._belief is None:
            raise ControllerError("call reset() before using the controller")

    # -- protocol -------------------------------------------------------------
    def reset(self, history=None, observation=None) -> None:
        """Start an episode.  VAR: ``history`` (r, n), oldest first (default the model's h0);
        discrete: the initial ``observation`` z0 (required: its semantics show it before the first
        action); fully observable: ``observation`` = the initial state (name or index)."""
        spec = self.spec
        b0 = spec.initial_belief[None, :].copy()
        if self.kind == "var":
            if observation is not None:
                raise ControllerError("reset: a VAR controller takes history=, not observation= "
                                      "(its first observation comes after the first action)")
            h = spec.initial_history if history is None else self._vector(history, spec.initial_history.shape,
                                                                           "reset history")
            self._history = np.array(h, dtype=float)[None]
        else:
            if history is not None:
                raise ControllerError("reset: history= is for VAR controllers; pass observation= "
                                      + ("(the initial observation z0)" if self.kind == "discrete"
                                         else "(the initial state)"))
            if observation is None:
                raise ControllerError("reset: pass observation= " + (
                    "(the initial observation z0, seen before the first action)" if self.kind == "discrete"
                    else "(the initial state: this controller's model is fully observable)"))
            if self._fsc is not None:
                self._seen = self._index(observation, self._obs_index, "observation", "reset")
                self._node = int(self._fsc.initial[self._seen])
                b0 = self._fsc_belief(b0, self._seen)
            else:
                b0 = self._conditioned(b0, observation, "reset")
                if self.kind == "discrete":
                    self._seen = self._index(observation, self._obs_index, "observation", "reset")
        self._belief = b0
        self._steps_left = spec.horizon
        self._pending = None

    def act(self) -> str:
        """The action to apply now (its name); the index is ``action_index``."""
        self._require_reset()
        if self._pending is not None:
            raise ControllerError("act: the last action's observation is missing; call observe() first")
        if self._steps_left <= 0 and not self._open:
            raise ControllerError(f"act: the controller's horizon of {self.spec.horizon} steps is over; its "
                                  "certificate says nothing beyond it (reset() starts a new episode)")
        t = self._steps_left
        if self._fsc is not None and self._fsc.uniform[self._node]:
            a = int(self._rng.choice(np.flatnonzero(self._filter.seen_enabled[self._seen])))
        elif self._fsc is not None:
            a = int(self._fsc.actions[self._node])
        elif self.spec.memoryless is not None:
            a = int(self.spec.memoryless[int(np.argmax(self._belief[0]))])
        elif self.kind == "observable":
            a = int(self.spec.table[self.spec.horizon - t, int(np.argmax(self._belief[0]))])
        else:
            avail = self._filter.available(self._belief, np.array([self._seen])) if self.kind == "discrete" \
                else None
            a = int(self._policy.act(self._belief, t, avail)[0])
        self._pending = a
        self._steps_left -= 1
        return self.actions[a]

    @property
    def action_index(self) -> int | None:
        return self._pending

    def observe(self, observation) -> None:
        """The observation that followed the last action."""
        self._require_reset()
        if self._pending is None:
            raise ControllerError("observe: no action is waiting for its observation; call act() first")
        a = np.array([self._pending])
        if self._fsc is not None:
            z = self._index(observation, self._obs_index, "observation", "observe")
            self._node = int(self._fsc.move(np.array([self._node]), np.array([z]))[0])
            self._seen = z
            self._belief = self._fsc_belief(predict(self._belief, self._filter.T, a), z)
        elif self.kind == "var" and self.decided:
            self._vector(observation, (self._filter.dim,), "observe")   # refused if malformed, else news-free
        elif self.kind == "discrete" and self.decided:
            self._seen = self._index(observation, self._obs_index, "observation", "observe")
        elif self.kind == "var":
            f = self._filter
            o = self._vector(observation, (f.dim,), "observe")[None]
            self._belief, self._history = f.update(self._belief, a, o, self._history)
        elif self.kind == "discrete":
            pred = predict(self._belief, self._filter.T, a)
            self._belief = self._conditioned(pred, observation, "observe", decided=self._decided_mask)
            self._seen = self._index(observation, self._obs_index, "observation", "observe")
        else:
            self._belief = self._conditioned(self._belief, observation, "observe")
        self._pending = None

    # -- helpers --------------------------------------------------------------
    @staticmethod
    def _vector(value, shape: tuple, where: str) -> np.ndarray:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ControllerError(f"{where}: expected an array of numbers of shape {shape}, "
                                  f"got {str(value)[:80]!r}") from None
        if arr.shape != shape:
            raise ControllerError(f"{where}: observation of shape {arr.shape}, expected {shape}")
        if not np.all(np.isfinite(arr)):
            raise ControllerError(f"{where}: observation holds a non-finite value ({arr})")
        return arr

    def _index(self, value, names: dict, what: str, where: str) -> int:
        if isinstance(value, str):
            if value not in names:
                raise ControllerError(f"{where}: unknown {what} {value!r}; known: {', '.join(list(names)[:10])}")
            return names[value]
        if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and 0 <= value < len(names):
            return int(value)
        raise ControllerError(f"{where}: {what} must be a name or an index in 0..{len(names) - 1}, got {value!r}")

    def _fsc_belief(self, pred: np.ndarray, z: int) -> np.ndarray:
        """An FSC's belief (for reading only: its actions depend on the observations alone): the filter's
        posterior; where its model deems z impossible, the decided states' predicted mass, else the states
        that can show z (the world is not the model: its certificate is re-computed by check --controller)."""
        post, prob = self._filter.condition(pred, np.array([z]))
        if prob[0] > 0:
            return post
        out = np.where(self._decided_mask, pred[0], 0.0)
        out = out if out.sum() > 0 else self._filter.O[:, z].copy()
        return out[None] / out.sum()

    def _conditioned(self, pred: np.ndarray, observation, where: str, decided: np.ndarray | None = None
                     ) -> np.ndarray:
        if self.kind == "observable":
            s = self._index(observation, self._state_index, "state", where)
            out = np.zeros_like(pred)
            out[0, s] = 1.0
            return out
        z = self._index(observation, self._obs_index, "observation", where)
        post, prob = self._filter.condition(pred, np.array([z]))
        if prob[0] <= 0 and decided is not None and pred[0, decided].sum() > 0:
            # the maybe states' rows are the world's, so only a path through a decided state (where the
            # filter's model stops and the world goes on) explains this observation: the until is decided
            out = np.where(decided, pred[0], 0.0)
            return out[None] / out.sum()
        if prob[0] <= 0:
            raise ControllerError(f"{where}: observation {self.spec.observation_names[z]!r} is impossible under "
                                  "the controller's model here; the world is not the model it was certified on")
        return post


__all__ = ["Controller", "VarFilter", "DiscreteFilter", "AlphaPolicy", "FscPolicy", "predict"]
