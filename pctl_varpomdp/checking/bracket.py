"""One bracket value type and the verdict it gives against a threshold.

A :class:`Bracket` is ``lower <= value <= upper`` for one probability at the
initial belief, with an ``estimate`` inside it, which sides are *exact*
(deterministic: they hold whenever the model does) and, where a side is
statistical, the best exact bound behind it and the failure probability
``check_delta`` of the statistical side.  :meth:`Bracket.complement` is the
bracket of ``1 - value`` (as stormpy's ``BoundedValue`` keeps bounds sound under
arithmetic): the sides swap, exactness with them.

Floating point: every bound the checker computes is a sum of products of model
numbers.  :func:`rounding_error` is an a-priori bound on how far ``steps``
Bellman steps over rows of at most ``row_length`` entries, followed by the dot
product with ``b0``, can drift from the same computation in exact arithmetic
(unit roundoff ``u = 2**-53``; each step adds at most ``gamma(row_length + 2)``
and the operators are monotone and non-expansive).  :func:`at_belief` widens by
it and then by one ulp (``np.nextafter``) outward, so the printed bracket
contains the exact value of the model as written and :func:`decide` compares it
with the threshold with no slack: a bound a hair on the wrong side gives
``unknown``, never the wrong verdict.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

UNIT_ROUNDOFF = 2.0 ** -53
COMPARISONS = ("<=", "<", ">=", ">")


def gamma(n: int) -> float:
    """Higham's ``gamma_n = n u / (1 - n u)``: relative error bound of an n-term float sum of products."""
    nu = n * UNIT_ROUNDOFF
    return nu / (1.0 - nu) if nu < 0.5 else float("inf")


def rounding_error(steps: int, row_length: int, *, robust: bool = False, excess: float = 1e-9) -> float:
    """Bound on ``|computed - exact|`` of one state's value after ``steps`` Bellman steps.

    Each step adds at most ``gamma(row_length + 2)`` (``robust``, interval models: the sort-based
    inner problem does about three sums per row: ``gamma(3 row_length + 4)``), and an error already
    made grows by at most the largest row sum ``1 + excess`` per step (model files are stochastic
    to within 1e-9; pass the model's own excess when known).  The global prefix sums of the robust
    inner problem are not covered (see docs/limitations.md).
    """
    per_step = gamma(3 * row_length + 4) if robust else gamma(row_length + 2)
    n = max(int(steps), 0)
    growth = math.exp(min(700.0, n * math.log1p(max(excess, 0.0))))
    return min(float(n) * per_step * growth, 1.0)


def sum_error(terms: int) -> float:
    """Bound on the relative rounding error of a sum of ``terms`` non-negative floats (exact for one)."""
    return gamma(terms - 1) if terms > 1 else 0.0


def outward(lower: float, upper: float, error: float) -> tuple[float, float]:
    """``[lower - error, upper + error]`` rounded one ulp further out, clipped to [0, 1].

    ``error == 0`` means the computation was exact (a single product with 1.0, one stored entry):
    nothing to widen.
    """
    if error == 0.0:
        return max(float(lower), 0.0), min(float(upper), 1.0)
    lo = float(np.nextafter(lower - error, -np.inf)) if lower > 0.0 else 0.0
    hi = float(np.nextafter(upper + error, np.inf)) if upper < 1.0 else 1.0
    return max(lo, 0.0), min(hi, 1.0)


def at_belief(b0: np.ndarray, lower: np.ndarray, upper: np.ndarray, yes: np.ndarray | None,
              no: np.ndarray | None, state_error: float) -> tuple[float, float]:
    """Sound ``[lower, upper]`` of ``b0 · V`` from per-state bounds with ``state_error`` each.

    A belief whose support lies in ``yes`` (Prob1, value exactly 1 there) gives exactly
    1.0, one inside ``no`` exactly 0.0, whatever the rounding of ``b0``'s own sum: a
    belief is a distribution.
    """
    support = b0 > 0
    if yes is not None and bool(yes[support].all()):
        return 1.0, 1.0
    if no is not None and bool(no[support].all()):
        return 0.0, 0.0
    if yes is not None and no is not None:
        # exact values by graph analysis, whatever the float sums of their rows gave
        lower = np.where(yes, 1.0, np.where(no, 0.0, lower))
        upper = np.where(yes, 1.0, np.where(no, 0.0, upper))
    lo, hi = float(b0 @ lower), float(b0 @ upper)
    undecided = support if yes is None or no is None else support & ~(yes | no)
    # per-state error weighted by the belief mass that carries it, plus the dot product's own rounding
    # (none for a point belief: 1.0 * v is exact)
    point = int(support.sum()) == 1 and float(b0[support][0]) == 1.0
    error = state_error * float(b0[undecided].sum()) * (1.0 + 1e-9) + (0.0 if point else gamma(int(support.sum()) + 1))
    return outward(lo, hi, error)


@dataclass(frozen=True)
class Bracket:
    """``lower <= value <= upper`` of one probability, with ``estimate`` inside.

    ``lower_exact`` / ``upper_exact``: the side is deterministic (holds whenever the
    model does) rather than statistical.  ``exact_lower`` / ``exact_upper``: the best
    exact bounds (equal to the side itself when it is exact; 0 / 1 when nothing
    better is known).  ``check_delta``: probability that a statistical side fails.
    """

    lower: float
    upper: float
    estimate: float
    lower_exact: bool = True
    upper_exact: bool = True
    exact_lower: float | None = None
    exact_upper: float | None = None
    check_delta: float = 0.0

    def __post_init__(self):
        lo, hi = float(self.lower), float(self.upper)
        if not (0.0 <= lo <= hi <= 1.0):
            raise ValueError(f"not a bracket of a probability: [{lo!r}, {hi!r}]")
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("lower", lo)
        set_("upper", hi)
        set_("estimate", min(max(float(self.estimate), lo), hi))
        set_("exact_lower", lo if self.lower_exact else float(self.exact_lower or 0.0))
        set_("exact_upper", hi if self.upper_exact else float(1.0 if self.exact_upper is None
                                                             else self.exact_upper))

    @property
    def exact(self) -> bool:
        return self.lower_exact and self.upper_exact

    def exact_only(self) -> "Bracket":
        """The bracket from the exact bounds alone (statistical sides dropped)."""
        return Bracket(self.exact_lower, self.exact_upper, self.estimate)

    def complement(self) -> "Bracket":
        """Bracket of ``1 - value``: sides swap, exactness with them."""
        return Bracket(1.0 - self.upper, 1.0 - self.lower, 1.0 - self.estimate,
                       lower_exact=self.upper_exact, upper_exact=self.lower_exact,
                       exact_lower=1.0 - self.exact_upper, exact_upper=1.0 - self.exact_lower,
                       check_delta=self.check_delta)

    def replace(self, **changes) -> "Bracket":
        return dataclasses.replace(self, **changes)


def decide(comparison: str, p: float, lower, upper):
    """Elementwise verdict of ``value ~ p`` from ``lower <= value <= upper``, no slack.

    ``P<=p``: satisfied iff upper <= p, violated iff lower > p, else unknown (and so on).
    Returns a str array (0-d for scalars).
    """
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    if comparison == "<=":
        sat, vio = upper <= p, lower > p
    elif comparison == "<":
        sat, vio = upper < p, lower >= p
    elif comparison == ">=":
        sat, vio = lower >= p, upper < p
    elif comparison == ">":
        sat, vio = lower > p, upper <= p
    else:
        raise ValueError(f"unknown comparison {comparison!r}; use one of {COMPARISONS}")
    return np.where(sat, "satisfied", np.where(vio, "violated", "unknown"))


def bracket_check_delta(bracket: Bracket) -> float:
    """Failure probability of ``bracket`` itself: 0 when both sides are exact, else its ``check_delta``
    (a verdict can be surer than its bracket, see :func:`verdict_and_delta`)."""
    return 0.0 if bracket.exact else bracket.check_delta


def verdict_and_delta(comparison: str | None, p: float | None, bracket: Bracket) -> tuple[str | None, float]:
    """Verdict of ``bracket ~ p`` and the check's own failure probability for it.

    ``check_delta`` is 0 when the exact bounds alone give the verdict (they enclose the
    statistical ones, so they cannot give the other verdict), else the bracket's delta;
    a query (``comparison`` None) has delta 0 only when both sides are exact.
    """
    if comparison is None:
        return None, bracket_check_delta(bracket)
    verdict = str(decide(comparison, p, bracket.lower, bracket.upper))
    if bracket.exact:
        return verdict, 0.0
    if verdict != "unknown" and str(decide(comparison, p, bracket.exact_lower, bracket.exact_upper)) == verdict:
        return verdict, 0.0
    return verdict, bracket.check_delta
