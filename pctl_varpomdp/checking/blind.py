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

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.checking import structure
from pctl_varpomdp.checking.mdp import check_nature, validate_inputs, bounded_until_sequence, robust_expectation
from pctl_varpomdp.errors import CheckError

EXHAUSTIVE_SEQUENCES = 200_000
BATCH_ENTRIES = 20_000_000  # (sequences x states) floats held at once
DEFAULT_BEAM_WIDTH = 2_000


@dataclass(frozen=True)
class BlindResult:
    """Exact value of the open-loop sequence ``actions`` (action indices) from the belief."""

    value: float
    actions: tuple[int, ...]
    exhaustive: bool
    sequences_evaluated: int = 0


def _rows(model, states: np.ndarray) -> list[tuple]:
    """Per action a: CSR pieces (indptr, cols, point, lower, upper) of T_a restricted to ``states`` rows
    (all actions selected at once, then split)."""
    S, n = model.num_states, states.size
    rows = structure.fallback_rows(model)[(np.arange(model.num_actions)[:, None] * S + states[None, :]).ravel()]
    indptr, take, cols = structure.select_rows(model, rows)
    data = [structure.stacked(model, w).data[take] for w in (("point", "lower", "upper") if model.is_interval
                                                              else ("point",))]
    pieces = []
    for a in range(model.num_actions):
        lo, hi = indptr[a * n], indptr[(a + 1) * n]
        own = [d[lo:hi] for d in data]
        pieces.append((indptr[a * n:(a + 1) * n + 1] - lo, cols[lo:hi], own[0],
                       own[1] if len(own) > 1 else None, own[2] if len(own) > 1 else None))
    return pieces


class _Backward:
    """Backward evaluation of many fixed suffixes at once: V (n, S) -> V' (n, S) for action a."""

    def __init__(self, model, part, nature: str):
        self.model, self.part, self.nature = model, part, nature
        self.states = np.flatnonzero(part.maybe)
        self.pieces = _rows(model, self.states)
        # point matrices built once: step() runs horizon x actions times per search
        self.mats = [sp.csr_array((point, cols, indptr), shape=(self.states.size, model.num_states))
                     for indptr, cols, point, _, _ in self.pieces] if nature == "point" else None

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
    check_nature(model, nature)
    b = _initial_belief(model, belief)
    seqs = np.asarray(sequences, dtype=np.int64)
    n, k = seqs.shape
    back = _Backward(model, part, nature)
    V = np.broadcast_to(part.yes.astype(np.float64), (n, model.num_states)).copy()
    for t in range(k - 1, -1, -1):
        for a in range(model.num_actions):
            sel = seqs[:, t] == a
            if sel.any():
                V[sel] = back.step(V[sel], a)
    return V @ b


def best_blind_sequence(model, part, horizon: int, *, maximize: bool, nature: str = "point", belief=None,
                        beam_width: int | None = None, exhaustive: bool = True) -> BlindResult:
    """Best open-loop sequence of length ``horizon`` for reaching yes through maybe (``exhaustive=False``:
    always the beam search, cheaper; still the exact value of a real sequence)."""
    check_nature(model, nature)
    if horizon is None:
        raise CheckError("the blind bound needs a bounded horizon")
    validate_inputs(model, part, horizon)
    b = _initial_belief(model, belief)
    A, S, k = model.num_actions, model.num_states, int(horizon)
    if k == 0:
        return BlindResult(float(b @ part.yes), (), True, 1)
    count = A ** k
    # robust evaluation sorts every stored entry of every suffix: bound that work as well
    width = S if nature == "point" else max(S, structure.stacked(model).nnz // A)
    if exhaustive and count <= EXHAUSTIVE_SEQUENCES and count * width <= BATCH_ENTRIES:
        return _exhaustive(model, part, k, b, maximize, nature)
    return _beam(model, part, k, b, maximize, nature, beam_width or DEFAULT_BEAM_WIDTH)


def _exhaustive(model, part, k, b, maximize, nature) -> BlindResult:
    A = model.num_actions
    back = _Backward(model, part, nature)
    V = part.yes.astype(np.float64)[None, :]
    for _ in range(k):
        # new index a * n + j: the first action is the most significant digit
        V = np.concatenate([back.step(V, a) for a in range(A)], axis=0)
    values = V @ b
    idx = int(np.argmax(values) if maximize else np.argmin(values))
    digits = tuple(int(d) for d in np.unravel_index(idx, (A,) * k)) if A > 1 else (0,) * k
    return BlindResult(float(values[idx]), digits, True, int(values.size))


def _beam(model, part, k, b, maximize, nature, width) -> BlindResult:
    A, S = model.num_actions, model.num_states
    # the candidates are dense (A * width, S) beliefs: keep them within the batch budget
    width = int(max(1, min(width, BATCH_ENTRIES // (A * S))))
    # optimistic completion values: fully observable optimum with j steps left (point model, or
    # nature's best-for-the-searcher case on interval models so the score stays optimistic)
    score_nature = "point" if nature == "point" else ("max" if maximize else "min")
    completion = bounded_until_sequence(model, part, k - 1, maximize=maximize, nature=score_nature)
    absorbing = part.yes | part.no
    steps = []
    fallback = structure.fallback_rows(model)
    for a in range(A):
        keep = sp.diags_array((~absorbing).astype(np.float64))
        indptr, take, cols = structure.select_rows(model, fallback[a * S:(a + 1) * S])
        Ta = sp.csr_array((structure.stacked(model, "point").data[take], cols, indptr), shape=(S, S))
        T = keep @ Ta + sp.diags_array(absorbing.astype(np.float64))
        steps.append(sp.csr_array(T).T.tocsr())  # beliefs' = (T^T @ B^T)^T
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
    values = beliefs @ part.yes if nature == "point" else evaluate_sequences(model, part, seqs, nature=nature, belief=b)
    idx = int(np.argmax(values) if maximize else np.argmin(values))
    return BlindResult(float(values[idx]), tuple(int(a) for a in seqs[idx]), False, int(values.size))
