"""The array problem and exact belief updates, vectorised over belief points.

A :class:`Problem` holds the absorbing model of one until formula: ``yes`` and ``no``
states loop on every action (their value never changes), ``terminal`` (S,) is the value
collected at the horizon (``1_yes`` for reachability).

Actions available at a belief are those enabled in *every* state of its support: the agent
knows its belief, so it knows those actions are legal.  The model must satisfy "states that
can emit a common observation enable the same actions" (Storm's rule; :func:`make_problem`
checks it), so after observing ``z`` the available set is exactly ``obs_actions[z]``.

:func:`make_problem` also refines the observations of ``yes`` and ``no`` states (each observation
is split into its maybe / yes / no parts).  This never changes an until probability: once the
state is in ``yes`` or ``no`` the outcome is decided and later actions do not matter, and before
that the extra information ("not decided yet") is true on every path that still counts, so each
policy of the refined model has a policy of the original with the same value and vice versa.  It
makes beliefs pure (inside ``yes``, inside ``no``, or disjoint from both), tightens the fast
informed bound and lets the support analysis of :mod:`.support` see when yes is reached.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

ATOL = 1e-9


@dataclass(frozen=True, eq=False)
class Problem:
    """Absorbing discrete POMDP: ``T`` (A, S, S), ``O`` (S, Z), ``enabled`` (S, A),
    ``obs_actions`` (Z, A) the actions available after each observation, ``b0`` (S,),
    ``terminal`` (S,) in [0, 1], ``yes`` / ``no`` (S,) bool (absorbing)."""

    T: np.ndarray
    O: np.ndarray
    enabled: np.ndarray
    obs_actions: np.ndarray
    b0: np.ndarray
    terminal: np.ndarray
    yes: np.ndarray
    no: np.ndarray
    deviation: float = 0.0

    @property
    def num_actions(self) -> int:
        return self.T.shape[0]

    @property
    def num_states(self) -> int:
        return self.T.shape[1]

    @property
    def num_observations(self) -> int:
        return self.O.shape[1]

    def with_terminal(self, terminal: np.ndarray) -> "Problem":
        return replace(self, terminal=np.asarray(terminal, float))


def _stochastic(name: str, rows: np.ndarray) -> None:
    if not np.all(np.isfinite(rows)) or (rows < 0).any():
        raise ValueError(f"{name} must hold finite non-negative probabilities")
    bad = np.flatnonzero(np.abs(rows.reshape(-1, rows.shape[-1]).sum(-1) - 1.0) > ATOL)
    if bad.size:
        raise ValueError(f"{name}: row {bad[0]} sums to {rows.reshape(-1, rows.shape[-1])[bad[0]].sum():.12g}, "
                         "not 1 (each row must be a probability distribution)")


def observation_actions(O: np.ndarray, enabled: np.ndarray) -> np.ndarray:
    """(Z, A) bool: the actions enabled in the states that can emit each observation.

    Raises ValueError when two states that can emit a common observation enable different
    actions (an agent seeing that observation could not know which actions are legal)."""
    emits = O > 0                                                  # (S, Z)
    Z = O.shape[1]
    first = np.where(emits.any(0), emits.argmax(0), -1)
    allowed = np.ones((Z, enabled.shape[1]), dtype=bool)
    seen = first >= 0
    allowed[seen] = enabled[first[seen]]
    # every emitter of z must have the row of the first emitter
    clash = emits & (enabled[:, None, :] != allowed[None, :, :]).any(-1)     # (S, Z)
    if clash.any():
        s, z = np.argwhere(clash)[0]
        raise ValueError(f"states {first[z]} and {s} can both emit observation {z} but enable different "
                         "actions; an observation must determine the enabled actions")
    return allowed


def make_problem(T, O, enabled, b0, yes, no, terminal=None) -> Problem:
    """Validate the arrays and make ``yes`` / ``no`` absorbing (every action loops there).

    ``T`` (A, S, S); rows of disabled (s, a) pairs are never used and may hold anything.
    ``terminal`` defaults to ``1_yes``."""
    T = np.array(T, dtype=float)
    O = np.asarray(O, dtype=float)
    enabled = np.asarray(enabled, dtype=bool)
    b0 = np.asarray(b0, dtype=float)
    yes = np.asarray(yes, dtype=bool)
    no = np.asarray(no, dtype=bool) & ~yes
    A, S = T.shape[0], T.shape[1]
    if T.shape != (A, S, S) or O.shape[0] != S or enabled.shape != (S, A) or b0.shape != (S,) \
            or yes.shape != (S,) or no.shape != (S,):
        raise ValueError(f"shapes: T {T.shape} must be (A, S, S), O {O.shape} (S, Z), enabled {enabled.shape} "
                         f"(S, A), b0/yes/no {b0.shape}/{yes.shape}/{no.shape} (S,)")
    if not enabled.any(1).all():
        raise ValueError(f"state {int(np.flatnonzero(~enabled.any(1))[0])} enables no action")
    absorbing = yes | no
    T[:, absorbing, :] = 0.0
    T[:, absorbing, absorbing] = 1.0
    # disabled pairs: a self-loop, so that shapes stay dense; the masks keep them unused
    dis = ~enabled.T & ~absorbing[None, :]
    a_idx, s_idx = np.nonzero(dis)
    T[a_idx, s_idx, :] = 0.0
    T[a_idx, s_idx, s_idx] = 1.0
    _stochastic("T", T)
    _stochastic("O", O)
    _stochastic("b0", b0[None, :])
    # Files store rounded probabilities (Storm's 0.07692307692 for 1/13): rows within 1e-9 of 1 are
    # normalised, so that Pmin = 1 - Pmax of the complement holds; the deviation is reported.
    rows = [T.sum(-1).ravel(), O.sum(1), b0.sum(keepdims=True)]
    deviation = float(max(np.abs(r - 1.0).max() for r in rows))
    T = T / T.sum(-1, keepdims=True)
    O = O / O.sum(1, keepdims=True)
    b0 = b0 / b0.sum()
    O = refine_observations(O, yes, no)
    obs_actions = observation_actions(O, enabled)
    g = yes.astype(float) if terminal is None else np.asarray(terminal, dtype=float)
    return Problem(T, O, enabled, obs_actions, b0, g, yes, no, deviation)


def refine_observations(O: np.ndarray, yes: np.ndarray, no: np.ndarray) -> np.ndarray:
    """(S, Z') observation matrix whose columns are the maybe / yes / no parts of each column of
    ``O`` (columns that no state can emit dropped)."""
    maybe = ~(yes | no)
    R = np.concatenate([O * maybe[:, None], O * yes[:, None], O * no[:, None]], axis=1)
    return R[:, (R > 0).any(0)]


def available(B: np.ndarray, enabled: np.ndarray) -> np.ndarray:
    """(n, A) bool: actions enabled in every state of each belief's support; ``B`` (n, S)."""
    return ((B > 0).astype(np.int32) @ (~enabled).astype(np.int32)) == 0


def condition(B: np.ndarray, O: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Observe without moving (the initial observation): ``B`` (n, S) ->
    P(z | b) (n, Z) and posteriors (n, Z, S) (zero rows where P(z | b) = 0)."""
    joint = B[:, None, :] * O.T[None, :, :]
    prob = joint.sum(-1)
    post = np.divide(joint, prob[..., None], out=np.zeros_like(joint), where=prob[..., None] > 0)
    return prob, post


def predict(B: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(n, A, S) predicted state distributions ``b T_a``: one GEMM for all actions."""
    A, S = T.shape[0], T.shape[1]
    return (B @ T.transpose(1, 0, 2).reshape(S, A * S)).reshape(B.shape[0], A, S)


def successors(B: np.ndarray, T: np.ndarray, O: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact updates of every belief under every action and observation.

    ``B`` (n, S) -> P(z | b, a) (n, A, Z) and posteriors b^{a,z} (n, A, Z, S)."""
    pred = predict(B, T)
    joint = pred[:, :, None, :] * O.T[None, None, :, :]
    prob = joint.sum(-1)
    post = np.divide(joint, prob[..., None], out=np.zeros_like(joint), where=prob[..., None] > 0)
    return prob, post


def step(B: np.ndarray, actions: np.ndarray, T: np.ndarray, O: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Updates under one action per belief: ``actions`` (n,) -> P(z) (n, Z), posteriors (n, Z, S)."""
    pred = np.einsum("ns,nst->nt", B, T[actions])
    return condition(pred, O)


def roots(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """The beliefs after the initial observation: weights P(z0) (r,) > 0 and beliefs (r, S)."""
    prob, post = condition(problem.b0[None, :], problem.O)
    keep = prob[0] > 0
    return prob[0, keep], post[0, keep]


def unique_beliefs(B: np.ndarray, weights: np.ndarray | None = None, decimals: int | None = None
                   ) -> tuple[np.ndarray, np.ndarray | None]:
    """Distinct beliefs, summing the weights of merged rows: rows merge only when bit-for-bit equal
    (``decimals`` None), else when equal after rounding to ``decimals``.

    Rounded merging is for choosing belief points only: a value computed on a merged node is that
    of the kept row's belief (and support), which can differ from the others' by more than the
    outward rounding allows, so every evaluation of a policy merges exactly."""
    key = B if decimals is None else np.round(B, decimals)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    merged = None if weights is None else np.bincount(inverse, weights=weights, minlength=first.size)
    return B[first], merged
