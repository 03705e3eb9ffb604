"""How far the value of a model *file as written* can lie from that of its normalised rows.

Files store probabilities as rounded decimals: Storm's ``output_precision=6`` writes 1/3 as
0.333333, so a choice sums to ``r != 1``.  The DRN reader renormalises such choices (every engine
works on distributions) and records the sums as written (``metadata["written_row_sums"]``); the
discrete-observation engine renormalises every row within the JSON tolerance of 1e-9 itself.
Storm reads the file as written, so a bracket must contain both values: the engines compute
``x`` (normalised rows), and this module bounds ``x' - x`` (file as written) per state.

Bound, for every policy (history- or observation-based) and ``c`` the written sum of each
choice: ``x' = E[prod_i c_i ; T < inf]`` over the normalised model, ``T`` the step the path
enters ``yes`` = Sat(phi2) (not Prob1: a state of value 1 normalised need not be 1 as written).
Let a step from a choice with ``c < 1`` *mark* the path with probability ``1 - c`` and one with
``c > 1`` with probability ``c - 1`` (marks do not change the path), and ``p-(s)`` / ``p+(s)`` be
the largest probability over all policies of a mark of each kind before absorption
(``yes`` / ``no`` / Prob0A; within ``k`` steps for ``U<=k``): a reachability value of a model
with one extra state, computed by the fully observable engine with its certified error.  Then

* ``x' >= x - p-``: dropping the factors above 1 only lowers ``x'``, and ``1 - prod c_i`` of the
  others is the probability of a mark;
* ``x' <= x + p+ / (1 - 2 q)`` with ``q = max_s p+(s) < 1/2``: one step gains at most ``(c - 1) X``
  with ``X`` the largest ``x'`` of any state and policy, so ``x' - x <= X E[#marks]``; the strong
  Markov property gives ``E[#marks] <= p+ / (1 - q)``, hence ``X <= (1 - q) / (1 - 2 q)``.  With
  ``q >= 1/2`` (rounded rows on a cycle a policy may repeat) there is no bound: upper side 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.checking import observable
from pctl_varpomdp.checking.bracket import Bracket, UNIT_ROUNDOFF
from pctl_varpomdp.checking.partition import until_partition
from pctl_varpomdp.model.drn import WRITTEN_KEY
from pctl_varpomdp.model.varpomdp import VarPomdp


@dataclass(frozen=True, eq=False)
class Shift:
    """Per-state bounds ``x - down <= x' <= x + up`` (``up`` may be inf) and what caused them."""

    down: np.ndarray
    up: np.ndarray
    choices: int
    deviation: float

    def at(self, b0: np.ndarray) -> tuple[float, float]:
        """(down, up) at the initial distribution: every policy's value is b0-linear in the states'."""
        support = b0 > 0
        up = float(b0[support] @ self.up[support]) if np.isfinite(self.up[support]).all() else np.inf
        return float(b0 @ self.down), up


def gamma_of(n: np.ndarray) -> np.ndarray:
    """Elementwise Higham ``gamma_n`` (see :func:`.bracket.gamma`)."""
    nu = n * UNIT_ROUNDOFF
    return nu / (1.0 - nu)


def factors(model) -> np.ndarray | None:
    """(A, S) written sum over normalised sum of every choice (1 for disabled pairs), or None when
    the file as written is the model the engines compute on."""
    S, A = model.num_states, model.num_actions
    c = np.ones((A, S))
    recorded = (model.metadata or {}).get(WRITTEN_KEY)
    sums = np.stack([np.asarray(t.sum(axis=1)).ravel() for t in model.transitions])          # (A, S)
    if model.is_discrete_pomdp:
        # the engine normalises every row: the stored sums are what was written (beyond the float
        # rounding of the sum itself)
        n = np.stack([np.diff(t.indptr) for t in model.transitions]).astype(float)
        noise = 2.0 * gamma_of(np.maximum(n - 1.0, 0.0))
        c = np.where(model.enabled.T & (np.abs(sums - 1.0) > noise), sums, 1.0)
    if recorded:
        index = {name: i for i, name in enumerate(model.states)}
        s_idx = np.array([index[s] for s in recorded["states"]], dtype=np.int64)
        act = {name: i for i, name in enumerate(model.actions)}
        a_idx = np.array([act[a] for a in recorded["actions"]], dtype=np.int64)
        c[a_idx, s_idx] = np.asarray(recorded["sums"], float) / sums[a_idx, s_idx]
    return None if np.all(c == 1.0) else c


def _marks(model, mark: np.ndarray, absorbing: np.ndarray, horizon: int | None) -> np.ndarray:
    """(S,) sound upper bound on the largest probability of a mark (``mark`` (A, S) per step) before
    entering ``absorbing`` (within ``horizon`` steps): reachability of one extra state."""
    S, A = model.num_states, model.num_actions
    live = ~absorbing
    mats = []
    for a, t in enumerate(model.transitions):
        m = np.where(live, mark[a], 0.0)
        body = sp.diags(1.0 - m) @ sp.csr_array(t)
        col = sp.csr_array(m[:, None])
        top = sp.hstack([body, col])
        mats.append(sp.vstack([top, sp.csr_array(([1.0], ([0], [S])), shape=(1, S + 1))]).tocsr())
    enabled = np.vstack([model.enabled, np.ones((1, A), bool)])
    aux = VarPomdp(tuple(map(str, range(S + 1))), model.actions, tuple(mats), {}, np.eye(S + 1)[0],
                   enabled=enabled)
    target = np.zeros(S + 1, bool)
    target[S] = True
    part = until_partition(aux, np.append(~absorbing, False), target, horizon, maximize=True)
    _, up = observable.until_values(aux, part, horizon, "max").exact_lower_upper()
    return up[:S]


def shift(model, c: np.ndarray, yes: np.ndarray, no: np.ndarray, horizon: int | None) -> Shift:
    """Per-state :class:`Shift` of ``x'`` (rows as written, factors ``c`` (A, S)) from ``x`` for
    ``phi1 U<=horizon phi2`` with ``yes`` = Sat(phi2) and ``no`` the states that reach it never
    (outside Sat(phi1), or Prob0A: for every policy, in both readings)."""
    c = np.where(model.enabled.T, c, 1.0)
    absorbing = np.asarray(yes, bool) | np.asarray(no, bool)
    S = model.num_states
    down = _marks(model, np.maximum(1.0 - c, 0.0), absorbing, horizon) if (c < 1.0).any() else np.zeros(S)
    up = np.zeros(S)
    if (c > 1.0).any():
        p = _marks(model, np.maximum(c - 1.0, 0.0), absorbing, horizon)
        q = float(p[~absorbing].max(initial=0.0))
        up = p / (1.0 - 2.0 * q) * (1.0 + 1e-12) if q < 0.5 else np.where(p > 0, np.inf, 0.0)
    return Shift(np.where(absorbing, 0.0, down), np.where(absorbing, 0.0, up),
                 int((c != 1.0).sum()), float(np.abs(c - 1.0).max()))


def widen(bracket: Bracket, down: float, up: float) -> Bracket:
    """``bracket`` widened to ``[lower - down, upper + up]`` (one ulp outward, clipped to [0, 1])."""
    def lo(v):
        return v if down == 0.0 else max(0.0, float(np.nextafter(v - down, -np.inf)))

    def hi(v):
        return v if up == 0.0 else min(1.0, float(np.nextafter(v + up, np.inf)))

    return bracket.replace(lower=lo(bracket.lower), upper=hi(bracket.upper), exact_lower=lo(bracket.exact_lower),
                           exact_upper=hi(bracket.exact_upper))
