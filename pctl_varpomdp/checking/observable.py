"""Per-state values of one until / next on a fully observable model, and their bracket at b0.

The exact engine of the checker for MDPs, DTMCs and interval MDPs (nature "min" / "max"
inside the intervals): bounded until by value iteration, unbounded until by interval
iteration, X by one step.  Every value comes with a bound on its floating-point error
(:func:`~.bracket.rounding_error`) and the states whose value is exactly 1 / 0 by graph
analysis (Prob0 / Prob1 or, for X, the transition pattern), so :func:`at_b0` can round
the bracket outward without touching exact values.  Where that bracket straddles a
threshold, :func:`exact_value` recomputes X and bounded until of a small point model in
exact rational arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from pctl_varpomdp.checking import mdp, structure
from pctl_varpomdp.checking.bracket import Bracket, at_belief, sum_error
from pctl_varpomdp.checking.partition import Partition

# Gap at which interval iteration for unbounded U stops.  The bracket itself is reported, so
# this only decides how close a value may lie to a threshold and still be decided.
UNBOUNDED_GAP = 1e-13


@dataclass(frozen=True, eq=False)
class StateValues:
    """``lower <= value <= upper`` per state, each within ``error`` of its exact computation
    except on ``yes`` / ``no``, where the value is exactly 1 / 0."""

    lower: np.ndarray
    upper: np.ndarray
    yes: np.ndarray
    no: np.ndarray
    error: float
    method: str
    partition: Partition | None = None
    sat_next: np.ndarray | None = None
    truncated: bool = False
    iterations: int | None = None
    converged: bool = True
    past_fixpoint: bool = False   # bounded horizon past value iteration's fixpoint (see until_values)

    def exact_lower_upper(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-state sound bounds: widened by the error, exact on yes / no."""
        lo = np.where(self.yes, 1.0, np.where(self.no, 0.0, np.maximum(self.lower - self.error, 0.0)))
        up = np.where(self.yes, 1.0, np.where(self.no, 0.0, np.minimum(self.upper + self.error, 1.0)))
        return lo, up


def state_error(model, steps: int) -> float:
    """A-priori rounding bound of ``steps`` value-iteration steps on ``model``'s rows."""
    return structure.row_stats(model).rounding(steps)


def _natures(model) -> tuple[str, str]:
    return ("min", "max") if model.is_interval else ("point", "point")


def _hull(lo, hi):
    # interval models: lower and upper come from separate computations and can cross by an ulp
    return np.minimum(lo, hi), np.maximum(lo, hi)


def next_values(model, sat: np.ndarray, optimum: str) -> StateValues:
    """Optimal one-step probability of moving into ``sat`` from every state."""
    maximize = optimum == "max"
    reduce = np.max if maximize else np.min
    nat_lo, nat_hi = _natures(model)
    lo = reduce(mdp.next_values(model, sat, maximize=maximize, nature=nat_lo), axis=0)
    hi = lo if nat_hi == nat_lo else reduce(mdp.next_values(model, sat, maximize=maximize, nature=nat_hi), axis=0)
    lo, hi = _hull(lo, hi)
    yes, no = _next_structure(model, sat, maximize)
    return StateValues(lo, hi, yes, no, next_error(model, sat), "next-exact", sat_next=sat)


def next_error(model, sat: np.ndarray) -> float:
    """Rounding bound of one X step: a sum of the row entries into Sat (exact when there is one)."""
    if model.is_interval:
        return state_error(model, 1)
    pattern = structure.stacked(model, "point")
    csum = np.concatenate(([0], np.cumsum(sat[pattern.indices], dtype=np.int64)))
    into = csum[pattern.indptr[1:]] - csum[pattern.indptr[:-1]]  # entries into Sat per (action, state) row
    return sum_error(int(into.max(initial=0)))


def _next_structure(model, sat: np.ndarray, maximize: bool) -> tuple[np.ndarray, np.ndarray]:
    """States whose X value is exactly 1 / 0 by the transition graph alone (point models).

    Value 1: the optimal action(s) move into Sat surely (no mass outside it); 0: no mass into it.
    Interval models: none (their robust values are not read off the graph here).
    """
    S = model.num_states
    if model.is_interval:
        return np.zeros(S, bool), np.zeros(S, bool)
    inside = mdp.next_values(model, sat, maximize=maximize) > 0.0     # (A, S)
    outside = mdp.next_values(model, ~sat, maximize=maximize) > 0.0
    enabled = np.asarray(model.enabled, bool).T                        # (A, S); disabled pairs do not count
    if maximize:  # 1 if some enabled action stays inside Sat, 0 if every enabled action misses it
        return np.any(enabled & ~outside, axis=0), np.all(~enabled | ~inside, axis=0)
    return np.all(~enabled | ~outside, axis=0), np.any(enabled & ~inside, axis=0)


def until_values(model, part: Partition, horizon: int | None, optimum: str) -> StateValues:
    """Optimal probability of ``left U<=horizon right`` (``None``: unbounded) from every state."""
    maximize = optimum == "max"
    nat_lo, nat_hi = _natures(model)
    if horizon is not None:
        r_lo = mdp.bounded_until_bracket(model, part, horizon, maximize=maximize, nature=nat_lo)
        r_hi = r_lo if nat_hi == nat_lo else mdp.bounded_until_bracket(model, part, horizon, maximize=maximize,
                                                                       nature=nat_hi)
        cut = r_lo.truncated or r_hi.truncated
        lo, hi = _hull(r_lo.lower, r_hi.upper)
        method = "robust-value-iteration" if model.is_interval else "value-iteration"
        budget = r_lo.budget
        if int(horizon) > budget and not cut:
            # the iteration met a floating-point fixpoint within the budget, but the exact value may
            # still move in the remaining steps (rounding of `horizon` steps is vacuous for huge
            # horizons).  yes is absorbing, so the value only grows with the horizon: the iterate
            # is a lower bound (rounding of at most `budget` steps) and the unbounded value an upper
            # bound, for every longer horizon alike (docs/semantics.md, "any horizon")
            inf = until_values(model, part, None, optimum)
            return StateValues(lo, np.maximum(inf.upper, lo), part.yes, part.no,
                               max(r_lo.error, r_hi.error, inf.error), f"{method}+{inf.method}",
                               partition=part, iterations=inf.iterations, converged=inf.converged,
                               past_fixpoint=True)
        return StateValues(lo, hi, part.yes, part.no, max(r_lo.error, r_hi.error), method, partition=part,
                           truncated=cut)
    # interval iteration; the bracket itself is reported (a midpoint may exclude the value)
    r_lo = mdp.unbounded_until(model, part, maximize=maximize, nature=nat_lo, tol=UNBOUNDED_GAP)
    r_hi = r_lo if nat_hi == nat_lo else mdp.unbounded_until(model, part, maximize=maximize, nature=nat_hi,
                                                             tol=UNBOUNDED_GAP)
    lo, hi = _hull(r_lo.lower, r_hi.upper)
    iterations = max(r_lo.iterations, r_hi.iterations)
    return StateValues(lo, hi, part.yes, part.no, max(r_lo.error, r_hi.error),
                       "robust-interval-iteration" if model.is_interval else "interval-iteration",
                       partition=part, iterations=iterations, converged=bool(r_lo.converged and r_hi.converged))


def point_estimate(model, b0: np.ndarray, values: StateValues, horizon: int | None, optimum: str) -> float:
    """b0 · V of the point model (interval models), reusing the Sat set / partition of ``values``."""
    maximize = optimum == "max"
    if values.sat_next is not None:
        q = mdp.next_values(model, values.sat_next, maximize=maximize)
        v = q.max(axis=0) if maximize else q.min(axis=0)
    elif horizon is not None:
        r = mdp.bounded_until_bracket(model, values.partition, horizon, maximize=maximize)
        v = 0.5 * (r.lower + r.upper)
    else:
        r = mdp.unbounded_until(model, values.partition, maximize=maximize)
        v = 0.5 * (r.lower + r.upper)
    return float(b0 @ v)


def at_b0(model, b0: np.ndarray, values: StateValues, horizon: int | None, optimum: str
          ) -> tuple[Bracket, tuple[str, ...], dict]:
    """The bracket at ``b0`` of per-state values, with its notes and details."""
    lo, hi = at_belief(b0, values.lower, values.upper, values.yes, values.no, values.error)
    notes: list[str] = []
    details: dict = {}
    if model.is_interval:
        est = point_estimate(model, b0, values, horizon, optimum)
        notes.append("interval model: lower/upper are the minimum/maximum over all models inside the "
                     "intervals (nature chooses per state and step); estimate is the point model's value")
    else:
        est = 0.5 * (float(b0 @ values.lower) + float(b0 @ values.upper))
    if values.truncated:
        notes.append(f"horizon {horizon} is beyond the value-iteration budget of {mdp.step_budget(model)} steps: "
                     "lower is the value after that many steps, upper the probability of not having failed by "
                     "then (both sound)")
    if values.past_fixpoint:
        notes.append(f"horizon {horizon} is past the fixpoint value iteration met within {mdp.step_budget(model)} "
                     "steps: the until's value only grows with the horizon, so lower is its value at that shorter "
                     "horizon and upper the unbounded value (interval iteration); the same bracket holds "
                     "for every longer horizon")
    if values.iterations is not None:
        details["iterations"] = values.iterations
        if not values.converged:
            notes.append("interval iteration stopped before the bounds met; the bracket is sound but not tight")
    return Bracket(lo, hi, est), tuple(notes), details


# ------------------------------------------------------------------ exact rational fallback
RATIONAL_BUDGET = 100_000  # Fraction multiply-adds (about 1 s at most); beyond it no exact fallback


def exact_value(model, b0: np.ndarray, values: StateValues, horizon: int | None, optimum: str) -> Fraction | None:
    """The value at b0 in exact rational arithmetic of the model's float entries, or None.

    Only for point models, X and bounded until, and at most ``RATIONAL_BUDGET`` operations:
    the checker calls it when the float bracket straddles a threshold, so a value within
    rounding error of it is still decided exactly.  (Python loops over states: small models only.)
    """
    if model.is_interval or (horizon is None and values.sat_next is None):
        return None
    stacked = structure.stacked(model, "point")
    steps = 1 if values.sat_next is not None else int(horizon)
    if steps * max(stacked.nnz, 1) > RATIONAL_BUDGET:
        return None
    S, A = model.num_states, model.num_actions
    pick = max if optimum == "max" else min
    enabled = np.asarray(model.enabled, bool)
    rows = [[[(int(j), Fraction(float(p))) for j, p in zip(stacked.indices[stacked.indptr[a * S + s]:
                                                                       stacked.indptr[a * S + s + 1]],
                                                          stacked.data[stacked.indptr[a * S + s]:
                                                                       stacked.indptr[a * S + s + 1]])]
             for a in range(A) if enabled[s, a]] for s in range(S)]
    if values.sat_next is not None:
        target = [Fraction(int(x)) for x in values.sat_next]
        v = [pick(sum(p * target[j] for j, p in row) for row in rows[s]) for s in range(S)]
    else:
        yes, no = values.partition.yes, values.partition.no
        v = [Fraction(int(x)) for x in yes]
        maybe = [s for s in range(S) if not (yes[s] or no[s])]
        for _ in range(steps):
            new = list(v)
            for s in maybe:
                new[s] = pick(sum(p * v[j] for j, p in row) for row in rows[s])
            v = new
    return sum((Fraction(float(b)) * v[s] for s, b in enumerate(b0) if b > 0), Fraction(0))


def rational_bracket(value: Fraction) -> tuple[float, float]:
    """The two floats nearest ``value`` from below and above (equal when it is a float)."""
    x = float(value)
    lo = x if Fraction(x) <= value else float(np.nextafter(x, -np.inf))
    hi = x if Fraction(x) >= value else float(np.nextafter(x, np.inf))
    # rows that sum to a hair above 1 in the rationals can give a value above 1: a probability is in [0, 1]
    return min(max(lo, 0.0), 1.0), min(max(hi, 0.0), 1.0)
