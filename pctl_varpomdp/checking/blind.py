"""Best blind (open-loop) action sequence for bounded until from a belief.

A blind sequence ignores every observation, so its value is computable exactly
and is achieved by a real (observation-based) policy: a lower bound on ``p_max``
when maximising, an upper bound on ``p_min`` when minimising (docs/semantics.md#certified-bounds).

Search:

* exhaustive over all ``|A|^k`` sequences when there are at most
  ``EXHAUSTIVE_SEQUENCES`` of them (and the batch fits in memory): all suffixes
  are evaluated backwards as one batch of value vectors, (n, S) per step;
* otherwise a beam search: forward beliefs of the kept prefixes are extended by
  every action and the best ``beam_width`` are kept by an optimistic score, the
  prefix's belief times the fully observable optimum of the remaining steps
  (an upper bound on any continuation when maximising, lower when minimising).
  The final beam's sequences are then evaluated exactly and the best is
  returned, so the result is still the exact value of a real sequence.

Disabled actions: a sequence ``a_1 .. a_k`` is played as "a_t where it is enabled,
else the current state's first enabled action" (:func:`structure.fallback_rows`).
States an agent cannot tell apart enable the same actions (a validated model
property), so this rule is observation-based: every sequence is a real policy and
its exact value is evaluated with the substituted rows.  No sequence is excluded,
and on models enabling every action nothing changes.

Interval models: the value of a fixed sequence is evaluated backwards robustly,
``V_k = 1_yes``, ``V_t = robust_{T_{a_t}} V_{t+1}`` with nature choosing inside
the intervals per state and step (``nature="min"``: the worst case, a value that
holds for every model of the set; ``"max"``: the best case).  A forward belief
propagation with an adversarial nature would not give that worst case.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.checking import structure
from pctl_varpomdp.checking.mdp import budget, bounded_until_sequence, robust_expectation, validate_inputs
from pctl_varpomdp.checking.structure import check_nature
from pctl_varpomdp.errors import CheckError

EXHAUSTIVE_SEQUENCES = 200_000
BATCH_ENTRIES = 20_000_000  # (sequences x states) floats held at once
DEFAULT_BEAM_WIDTH = 2_000


@dataclass(frozen=True)
class BlindResult:
    """Exact value of the open-loop sequence ``actions`` (action indices) from the belief, computed
    within ``error`` (the rounding of its backward evaluation, at most the step budget's steps)."""

    value: float
    actions: tuple[int, ...]
    exhaustive: bool
    sequences_evaluated: int = 0
    error: float = 0.0


class _Backward:
    """The maybe states' rows of every action under the fallback rule, fetched from the model in one
    call; backward evaluation of many fixed suffixes at once: V (n, S) -> V' (n, S) for action a."""

    def __init__(self, model, part, nature: str):
        S, A = model.num_states, model.num_actions
        self.part, self.nature, self.S, self.A = part, nature, S, A
        self.states = np.flatnonzero(part.maybe)
        n = self.states.size
        selection = structure.fallback_rows(model)[(np.arange(A)[:, None] * S + self.states[None, :]).ravel()]
        rows = structure.rows(model, selection, nature)
        self.stats = rows.stats
        self.pieces = [rows.piece(a * n, (a + 1) * n) for a in range(A)]
        # point matrices built once: step() runs horizon x actions times per search
        self.mats = [rows.csr(a * n, (a + 1) * n, S) for a in range(A)]

    def step(self, V: np.ndarray, a: int) -> np.ndarray:
        out = V.copy()
        if self.states.size == 0:
            return out
        if self.nature == "point":
            out[:, self.states] = (self.mats[a] @ V.T).T
        else:
            indptr, cols, _, lo, hi = self.pieces[a]
            out[:, self.states] = robust_expectation(indptr, cols, lo, hi, V, best=(self.nature == "max"))
        return out

    def forward(self, a: int) -> sp.csr_array:
        """(S, S) transpose of action a's step on beliefs: maybe rows move, yes / no stay put."""
        n = self.states.size
        place = sp.csr_array((np.ones(n), (self.states, np.arange(n))), shape=(self.S, n))
        absorbing = sp.diags_array((~self.part.maybe).astype(np.float64))
        return sp.csr_array((place @ self.mats[a] + absorbing).T)

    def error(self, k: int) -> float:
        return self.stats.rounding(min(k, budget(self.stats)))


def _initial_belief(model, belief) -> np.ndarray:
    b = np.asarray(model.initial_belief if belief is None else belief, dtype=np.float64)
    if b.shape != (model.num_states,) or not np.all(np.isfinite(b)) or (b < 0).any() or abs(b.sum() - 1) > 1e-9:
        raise CheckError(f"belief must be a probability vector of length {model.num_states}, got {b!r}")
    return b


def evaluate_sequence(model, part, actions, *, nature: str = "point", belief=None) -> float:
    """Exact value of one open-loop sequence (backward evaluation)."""
    return float(evaluate_sequences(model, part, np.asarray([actions], dtype=np.int64).reshape(1, -1),
                                    nature=nature, belief=belief)[0])


def evaluate_sequences(model, part, sequences: np.ndarray, *, nature: str = "point", belief=None) -> np.ndarray:
    """(n,) exact values of n sequences (n, k) of action indices, evaluated as one batch."""
    check_nature(nature, model.is_interval, model.name)
    return _evaluate(_Backward(model, part, nature), sequences, _initial_belief(model, belief))


def _evaluate(back: _Backward, sequences: np.ndarray, b: np.ndarray) -> np.ndarray:
    seqs = np.asarray(sequences, dtype=np.int64)
    n, k = seqs.shape
    V = np.broadcast_to(back.part.yes.astype(np.float64), (n, back.S)).copy()
    for t in range(k - 1, -1, -1):
        for a in range(back.A):
            sel = seqs[:, t] == a
            if sel.any():
                V[sel] = back.step(V[sel], a)
    return V @ b


def best_blind_sequence(model, part, horizon: int, *, maximize: bool, nature: str = "point", belief=None,
                        beam_width: int | None = None, exhaustive: bool = True) -> BlindResult:
    """Best open-loop sequence of length ``horizon`` for reaching yes through maybe (``exhaustive=False``:
    always the beam search, cheaper; still the exact value of a real sequence)."""
    check_nature(nature, model.is_interval, model.name)
    if horizon is None:
        raise CheckError("the blind bound needs a bounded horizon")
    validate_inputs(part, horizon, model.num_states)
    b = _initial_belief(model, belief)
    A, S, k = model.num_actions, model.num_states, int(horizon)
    if k == 0:
        return BlindResult(float(b @ part.yes), (), True, 1)
    back = _Backward(model, part, nature)
    count = A ** k
    # robust evaluation sorts every stored entry of every suffix: bound that work as well
    width = S if nature == "point" else max(S, back.stats.nnz // A)
    if exhaustive and count <= EXHAUSTIVE_SEQUENCES and count * width <= BATCH_ENTRIES:
        res = _exhaustive(back, k, b, maximize)
    else:
        # optimistic completion values: fully observable optimum with j steps left (point model, or
        # nature's best-for-the-searcher case on interval models so the score stays optimistic)
        score_nature = "point" if nature == "point" else ("max" if maximize else "min")
        completion = bounded_until_sequence(model, part, k - 1, maximize=maximize, nature=score_nature)
        res = _beam(back, k, b, maximize, beam_width or DEFAULT_BEAM_WIDTH, completion)
    return dataclasses.replace(res, error=back.error(k))


def _exhaustive(back: _Backward, k: int, b: np.ndarray, maximize: bool) -> BlindResult:
    A = back.A
    V = back.part.yes.astype(np.float64)[None, :]
    for _ in range(k):
        # new index a * n + j: the first action is the most significant digit
        V = np.concatenate([back.step(V, a) for a in range(A)], axis=0)
    values = V @ b
    idx = int(np.argmax(values) if maximize else np.argmin(values))
    digits = tuple(int(d) for d in np.unravel_index(idx, (A,) * k)) if A > 1 else (0,) * k
    return BlindResult(float(values[idx]), digits, True, int(values.size))


def _beam(back: _Backward, k: int, b: np.ndarray, maximize: bool, width: int, completion: np.ndarray) -> BlindResult:
    """Beam search over forward beliefs, scored by ``completion`` (k, S): an optimistic value with j
    steps left; the final beam is evaluated exactly."""
    A, S = back.A, back.S
    # the candidates are dense (A * width, S) beliefs: keep them within the batch budget
    width = int(max(1, min(width, BATCH_ENTRIES // (A * S))))
    steps = [back.forward(a) for a in range(A)]    # beliefs' = (T^T @ B^T)^T
    beliefs = b[None, :]
    seqs = np.zeros((1, 0), dtype=np.int64)
    for t in range(k):
        cand = np.concatenate([(steps[a] @ beliefs.T).T for a in range(A)], axis=0)
        cand_seqs = np.concatenate([np.hstack([seqs, np.full((seqs.shape[0], 1), a)]) for a in range(A)], axis=0)
        score = cand @ completion[k - t - 1]
        if cand.shape[0] > width:
            # stable ordering keeps the search deterministic under ties
            order = np.argsort(-score if maximize else score, kind="stable")[:width]
            cand, cand_seqs = cand[order], cand_seqs[order]
        beliefs, seqs = cand, cand_seqs
    values = beliefs @ back.part.yes if back.nature == "point" else _evaluate(back, seqs, b)
    idx = int(np.argmax(values) if maximize else np.argmin(values))
    return BlindResult(float(values[idx]), tuple(int(a) for a in seqs[idx]), False, int(values.size))
