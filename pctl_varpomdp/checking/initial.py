"""The initial belief a check starts from: the model's own, a stated assumption, or a confidence set.

``CheckOptions.initial`` (``check --initial``):

* ``None`` (default): the model's ``b0``. On a learned model that is the empirical distribution of
  the first modes of a handful of series, an *estimate*: results are conditional on it, and say so.
  On any other model (a hand-written file, Storm's DRN, PRISM) it is *given* by the file.
* a state name, or a distribution ``"m0=0.25,m2=0.75"`` (or a mapping state -> probability): ``b0``
  is *stated*, an assumption of the user's that every result repeats; nothing is estimated.
* ``"robust"``: a simultaneous confidence set for ``b0`` from the first-mode counts the learner
  records (``metadata.initial_counts``), built like the transition intervals: one time-uniform
  beta-binomial interval per state (``model/intervals.py``) at ``delta / S`` each, tightened by
  the row sum. It holds with probability ``>= 1 - delta`` (``delta`` the model's own, added to the
  model's delta in every confidence) and stays valid after any number of updates. Values at a
  belief are linear in it (``b · v``), so each bound is taken at the worst point of the set: the
  sort-and-fill of the interval step (:func:`.mdp.robust_expectation`), rounded outward. That is
  exact where the value at ``b0`` is ``b0 · v`` (fully observable and action-free models); on a
  partially observable model with several actions the optimal value is convex, not linear, in
  ``b0``, and :func:`pomdp_bracket` bounds it by two linear functions instead (looser).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from pctl_varpomdp.checking import mdp
from pctl_varpomdp.checking.bracket import Bracket, gamma, outward
from pctl_varpomdp.checking.hidden_chain import as_chain
from pctl_varpomdp.errors import CheckError
from pctl_varpomdp.model.counts import recorded_initial_counts
from pctl_varpomdp.model.intervals import simultaneous_intervals
from pctl_varpomdp.model.transforms import restrict

ESTIMATE, GIVEN, STATED, ROBUST = "estimate", "given", "stated", "robust"     # the kinds
DEFAULT_DELTA = 0.01   # the confidence set's delta on a model that records none


@dataclass(frozen=True, eq=False)
class InitialCondition:
    """``b0`` (S,) the belief estimates are taken at; ``kind`` "estimate" (a learned model's b0) |
    "given" (the b0 of any other model file) | "stated" | "robust";
    for "robust" the confidence set ``lower <= b <= upper`` (S,) with failure probability ``delta``;
    ``text`` what every result says about it."""

    b0: np.ndarray
    kind: str
    text: str
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    delta: float = 0.0
    states: tuple[str, ...] = ()

    @property
    def from_model(self) -> bool:
        """The model's own b0 (an estimate or given by the file), not one the user set."""
        return self.kind in (ESTIMATE, GIVEN)

    @property
    def support(self) -> np.ndarray:
        """States some admissible initial belief puts mass on."""
        return (self.upper > 0) if self.kind == ROBUST else (self.b0 > 0)

    def to_json(self) -> dict:
        """``{"kind"}``, plus the stated b0 on its support or the confidence set per state (the model's
        own b0 is in the model file: not repeated, as it can have millions of entries)."""
        out: dict = {"kind": self.kind}
        if self.kind == STATED:
            out["b0"] = {s: float(p) for s, p in zip(self.states, self.b0) if p > 0}
        elif self.kind == ROBUST:
            out.update(delta=self.delta, set={s: [float(lo), float(hi)]
                                              for s, lo, hi in zip(self.states, self.lower, self.upper)})
        return out


def _stated(model, spec) -> np.ndarray:
    """``spec`` (a state name, ``"s=p,..."`` text or a mapping) as a distribution over the states."""
    if isinstance(spec, str) and "=" not in spec:
        spec = {spec.strip(): 1.0}
    if isinstance(spec, str):
        pairs = {}
        for item in spec.split(","):
            name, _, p = item.partition("=")
            try:
                pairs[name.strip()] = float(p)
            except ValueError:
                raise CheckError(f"initial {spec!r}: {p.strip()!r} is not a probability (e.g. m0=0.25,m2=0.75)") \
                    from None
        spec = pairs
    if not isinstance(spec, Mapping):
        raise CheckError(f"initial must be 'robust', a state name, 'STATE=P,...' or a mapping, got {spec!r}")
    b0 = np.zeros(model.num_states)
    for name, p in spec.items():
        if name not in model.states:
            raise CheckError(f"initial: {name!r} is not a state of the model; its states are "
                             f"{', '.join(model.states[:12])}{', ...' if model.num_states > 12 else ''}")
        p = float(p)
        if not 0.0 <= p <= 1.0:
            raise CheckError(f"initial: probability {p} of {name!r} is outside [0, 1]")
        b0[model.states.index(name)] += p
    if abs(b0.sum() - 1.0) > 1e-9:
        raise CheckError(f"initial: the probabilities sum to {b0.sum():.12g}, not 1")
    return b0 / b0.sum()


def confidence_set(counts: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) (S,) of a set holding the true initial distribution with probability >= 1 - delta,
    from (S,) first-mode counts: the transition intervals' time-uniform construction on one row."""
    lower, upper = simultaneous_intervals(np.asarray(counts)[None, None, :], delta)
    return lower[0, 0], upper[0, 0]


def resolve(model, spec) -> InitialCondition:
    """The initial condition ``spec`` (``CheckOptions.initial``) asks for on ``model``."""
    b0 = np.asarray(model.initial_belief, dtype=np.float64)
    if spec is None:
        learned = "initial_belief" in (model.metadata or {})
        text = ("initial belief: the model's estimate b0 (from the first modes of the training series), "
                "not covered by the confidence" if learned else "initial belief: the model's b0")
        return InitialCondition(b0, ESTIMATE if learned else GIVEN, text)
    if spec != ROBUST:
        stated = _stated(model, spec)
        shown = ", ".join(f"{s}={p:g}" for s, p in zip(model.states, stated) if p > 0)
        return InitialCondition(stated, STATED, f"initial belief stated as an assumption: {shown}",
                                states=model.states)
    counts = recorded_initial_counts(model)
    if counts is None or counts.sum() == 0:
        raise CheckError("initial 'robust' needs the first-mode counts of a learned model "
                         "(metadata.initial_counts); this model records none: state b0 instead "
                         "(--initial STATE or STATE=P,...)")
    delta = float(model.delta) if model.delta else DEFAULT_DELTA
    lower, upper = confidence_set(counts, delta)
    text = (f"initial belief covered: every bound holds for all b0 in a confidence set from {int(counts.sum())} "
            f"first modes (delta {delta:g}, added to the confidence)")
    return InitialCondition(b0, ROBUST, text, lower=lower, upper=upper, delta=delta, states=model.states)


def extreme(cond: InitialCondition, values: np.ndarray, best: bool) -> float:
    """``max`` (``best``) or ``min`` of ``b · values`` over the confidence set of ``cond``, rounded
    outward (down for a minimum, up for a maximum); ``values`` (S,) sound per-state bounds in [0, 1]."""
    S = values.size
    x = float(mdp.robust_expectation(np.array([0, S]), np.arange(S), cond.lower, cond.upper, values, best=best)[0, 0])
    lo, hi = outward(x, x, gamma(2 * S + 4))   # the fill's sums and products, values in [0, 1]
    return hi if best else lo


def robust_bracket(cond: InitialCondition, lower_values: np.ndarray, upper_values: np.ndarray,
                   estimate: Bracket) -> Bracket:
    """``[min_b b · lower_values, max_b b · upper_values]`` over the confidence set of ``cond``;
    per-state values already sound (rounding included, exact on Prob0/Prob1)."""
    lo, hi = extreme(cond, lower_values, best=False), extreme(cond, upper_values, best=True)
    return estimate.replace(lower=lo, upper=hi, estimate=float(np.clip(estimate.estimate, lo, hi)),
                            exact_lower=lo, exact_upper=hi)


POMDP_NOTE = ("initial 'robust' on a partially observable model: the optimal value is convex, not linear, in b0, "
              "so the sides are linear bounds taken at the worst b0 of the set: for Pmax the fully observable "
              "value above and the best always-the-same-action policy below, for Pmin the fully observable value "
              "below and the best always-the-same-action policy above (sound, looser than the engine's bracket "
              "at one b0); estimate: their mean at the estimated b0")


def pomdp_bracket(model, cond: InitialCondition, values_of, maximize: bool) -> Bracket:
    """Bracket of ``max`` / ``min`` over observation-based policies valid for every b0 of the set.

    ``values_of(m)`` gives the per-state :class:`~.observable.StateValues` of the property on the
    fully observable reading of ``m``. Knowing the state only helps, so the fully observable value
    bounds every policy from the optimum's side (``b · V_fo``); any fixed action ``a`` enabled
    everywhere is a policy, so ``b · v_a`` (the chain of "always a") bounds the optimum from the
    other side. Both are linear in b, so each side is its worst over the set: max_b for an upper
    side, min_b for a lower one; for several actions ``max_a min_b`` (lower, Pmax) / ``min_a max_b``
    (upper, Pmin), sound because exchanging the max and min can only loosen it."""
    fo_lo, fo_hi = values_of(model).exact_lower_upper()
    fixed = [values_of(as_chain(restrict(model, a))).exact_lower_upper()
             for a in range(model.num_actions) if model.enabled[:, a].all()]
    if maximize:
        hi = extreme(cond, fo_hi, best=True)
        lo = max((extreme(cond, v_lo, best=False) for v_lo, _ in fixed), default=0.0)
        inner = max((float(cond.b0 @ v_lo) for v_lo, _ in fixed), default=0.0)
        est = 0.5 * (inner + float(cond.b0 @ fo_hi))
    else:
        lo = extreme(cond, fo_lo, best=False)
        hi = min((extreme(cond, v_hi, best=True) for _, v_hi in fixed), default=1.0)
        inner = min((float(cond.b0 @ v_hi) for _, v_hi in fixed), default=1.0)
        est = 0.5 * (inner + float(cond.b0 @ fo_lo))
    lo, hi = min(lo, hi), max(lo, hi)
    return Bracket(lo, hi, float(np.clip(est, lo, hi)))


__all__ = ["InitialCondition", "resolve", "robust_bracket", "pomdp_bracket", "extreme", "confidence_set", "ESTIMATE",
           "GIVEN", "STATED", "ROBUST", "POMDP_NOTE"]
