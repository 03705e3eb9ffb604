"""Checking PCTL properties on a VAR-POMDP (DESIGN §3, §5).

Semantics chosen here (documented in the README):

* A top-level ``P`` operator is evaluated at the initial belief ``b0`` (and
  history ``h0``).  ``P<=p`` / ``P<p`` refer to the maximum over policies,
  ``P>=p`` / ``P>p`` to the minimum; ``Pmax=?`` / ``Pmin=?`` ask for the value;
  a bare ``P=?`` is an error on models with several actions.
* On fully observable models (MDPs, DTMCs) policies see the state, so the
  value at ``b0`` is ``b0 · V`` with ``V`` the per-state optimum.  On
  partially observable ones the first action is chosen blind.
* Path formulas reduce to until: ``F = true U``; ``G phi = !(true U !phi)``;
  ``a W b = !((!b) U (!a & !b))``; ``a R b = !((!a) U (!b))`` (PRISM's identities,
  step bounds kept).  A negated until swaps max and min: ``p_max(G phi) =
  1 - p_min(F !phi)``.  Brackets are reported for the formula as written.
* A purely propositional top-level formula holds at ``b0`` iff every state in
  the support of ``b0`` satisfies it; ``estimate`` is the belief mass of Sat.
* Boolean combinations of top-level ``P`` operators are combined in Kleene's
  three-valued logic (``unknown`` where the brackets do not decide); a P-free
  operand counts as above.  Queries (``=?``) may not be combined.
* ``P`` nested inside a path formula or a combination nested inside one: per
  state on fully observable models (exact values give the Sat set), a
  CheckError on partially observable ones.
* Verdicts use ``[lower, upper]`` only.  ``confidence`` is 1.0 when the exact
  (deterministic) bounds alone decide the verdict (or both bounds are exact), else
  ``1 - delta``; a combination is 1.0 when its exact operands alone decide it.
* Unbounded ``U`` on fully observable models is interval iteration to a gap below
  the verdicts' rounding slack; the bracket itself is reported.  A bounded horizon
  beyond the value-iteration step budget (and without a floating-point fixpoint
  before it) gives a sound bracket with a note.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from pctl_varpomdp.checking import mdp, propositional
from pctl_varpomdp.checking.partition import until_partition
from pctl_varpomdp.checking.result import CheckResult
from pctl_varpomdp.errors import CheckError, PctlVarpomdpError
from pctl_varpomdp.logic import ast

AMBIGUOUS = "P=? is ambiguous on a model with several actions; use Pmax=? or Pmin=?"
_FLIP = {"max": "min", "min": "max"}


# ------------------------------------------------------------------ options
@dataclass(frozen=True)
class CheckOptions:
    """Knobs of one check; None leaves the planner's default."""

    seed: int = 0
    belief_points: int | None = None
    samples: int | None = None
    episodes: int | None = None
    confidence: float = 0.99
    mode: str | None = None
    progress: Callable[[str], None] | None = None

    @property
    def delta(self) -> float:
        return 1.0 - self.confidence


# ----------------------------------------------------------- path reduction
@dataclass(frozen=True)
class _Reduced:
    """``value(path) = negated ? 1 - value(until) : value(until)``."""

    kind: str                 # "until" | "next"
    left: Any                 # state formula (until only)
    right: Any                # state formula
    horizon: int | None       # inclusive step limit; None unbounded
    negated: bool
    text: str                 # the until formula actually computed, for details


def _not(f):
    return f.operand if isinstance(f, ast.Not) else ast.Not(f)


def _reduce(path) -> _Reduced:
    from pctl_varpomdp.logic import step_limit

    if isinstance(path, ast.Next):
        return _Reduced("next", None, path.operand, 1, False, str(path))
    k = step_limit(path.bound)
    true = ast.BoolLiteral(True)
    if isinstance(path, ast.Until):
        left, right, neg = path.left, path.right, False
    elif isinstance(path, ast.Eventually):
        left, right, neg = true, path.operand, False
    elif isinstance(path, ast.Globally):
        left, right, neg = true, _not(path.operand), True
    elif isinstance(path, ast.WeakUntil):
        left, right, neg = _not(path.right), ast.And(_not(path.left), _not(path.right)), True
    elif isinstance(path, ast.Release):
        left, right, neg = _not(path.left), _not(path.right), True
    else:
        raise CheckError(f"not a path formula: {path!r}")
    until = ast.Until(left, right, path.bound)
    return _Reduced("until", left, right, k, neg, str(until))


# ---------------------------------------------------------------- brackets
@dataclass(frozen=True)
class _Bracket:
    """Bracket of one path formula for one optimum, at b0."""

    lower: float
    upper: float
    estimate: float
    lower_exact: bool
    upper_exact: bool
    quantity: str
    horizon: int | None
    partition: dict | None
    method: str
    delta: float = 0.0
    eps_B: float | None = None
    error_bound: float | None = None
    pbvi_value: float | None = None
    notes: tuple[str, ...] = ()
    details: dict = field(default_factory=dict)
    policy: Any = None
    # best deterministic bounds when the reported side is statistical (None: no other than 0 / 1)
    exact_lower: float | None = None
    exact_upper: float | None = None

    def exact_bracket(self) -> tuple[float, float]:
        """[lower, upper] from the exact (deterministic) bounds alone."""
        lo = self.lower if self.lower_exact else (0.0 if self.exact_lower is None else self.exact_lower)
        hi = self.upper if self.upper_exact else (1.0 if self.exact_upper is None else self.exact_upper)
        return lo, hi

    def negate(self) -> "_Bracket":
        """Bracket of ``1 - value`` (the dual of a G/W/R formula), optimum swapped."""
        renamed = {"mdp_upper": "mdp_lower", "mdp_lower": "mdp_upper",
                   "qmdp_upper": "qmdp_lower", "qmdp_lower": "qmdp_upper", "blind_value": "blind_value",
                   "policy_rate": "policy_rate", "policy_bound": "policy_bound"}
        d = {}
        for key, val in self.details.items():
            if key in renamed:
                d[renamed[key]] = None if val is None else 1.0 - float(val)
            else:
                d[key] = val
        if d.get("episodes") is not None and d.get("successes") is not None:
            d["successes"] = int(d["episodes"]) - int(d["successes"])
        pbvi = None if self.pbvi_value is None else 1.0 - self.pbvi_value
        return dataclasses.replace(
            self, lower=1.0 - self.upper, upper=1.0 - self.lower, estimate=1.0 - self.estimate,
            lower_exact=self.upper_exact, upper_exact=self.lower_exact, quantity=_FLIP[self.quantity],
            pbvi_value=pbvi, details=d,
            exact_lower=None if self.exact_upper is None else 1.0 - self.exact_upper,
            exact_upper=None if self.exact_lower is None else 1.0 - self.exact_lower)


def _clip(x: float, lo: float, hi: float) -> float:
    return float(min(max(x, lo), hi))


class _Checker:
    def __init__(self, model, options: CheckOptions):
        self.model = model
        self.options = options
        self.b0 = np.asarray(model.initial_belief, dtype=np.float64)
        self.support = self.b0 > 0

    # -- Sat sets ------------------------------------------------------------
    def sat(self, formula) -> np.ndarray:
        nested = self._nested_sat if self.model.is_fully_observable else None
        return propositional.sat(self.model, formula, nested=nested)

    def _nested_sat(self, node: ast.ProbBound) -> np.ndarray:
        """Per-state Sat set of a nested ``P`` bound (fully observable models)."""
        p = _threshold(node)
        optimum = _optimum_of_bound(node.comparison)
        red = _reduce(node.path)
        lo, up, _ = self._state_values(red, optimum if not red.negated else _FLIP[optimum])
        if red.negated:
            lo, up = 1.0 - up, 1.0 - lo
        sat_lo = _decide(node.comparison, p, lo, up)
        if (sat_lo == "unknown").any():
            bad = [self.model.states[i] for i in np.flatnonzero(sat_lo == "unknown")[:5]]
            raise CheckError(f"nested {node} is undetermined in states {bad}: the interval model's "
                             "bounds straddle the threshold there, so its Sat set is not defined")
        return sat_lo == "satisfied"

    # -- fully observable per-state values ----------------------------------
    def _natures(self) -> tuple[str, str]:
        return ("min", "max") if self.model.is_interval else ("point", "point")

    def _state_values(self, red: _Reduced, optimum: str):
        """Per-state (lower (S,), upper (S,), info) of the reduced until/next for ``optimum``."""
        lo, hi, info = self._state_bounds(red, optimum)
        # On interval models lower and upper come from separate floating-point computations
        # (nature "min" / "max") and can cross by an ulp where they coincide: report their hull.
        return np.minimum(lo, hi), np.maximum(lo, hi), info

    def _state_bounds(self, red: _Reduced, optimum: str):
        model = self.model
        maximize = optimum == "max"
        reduce = np.max if maximize else np.min
        nat_lo, nat_hi = self._natures()
        if red.kind == "next":
            sat = self.sat(red.right)
            lo = reduce(mdp.next_values(model, sat, maximize=maximize, nature=nat_lo), axis=0)
            hi = lo if nat_hi == nat_lo else reduce(mdp.next_values(model, sat, maximize=maximize, nature=nat_hi), axis=0)
            return lo, hi, {"partition": None, "sat_next": sat, "method": "next-exact"}
        part = until_partition(model, self.sat(red.left), self.sat(red.right), red.horizon, maximize=maximize)
        info: dict[str, Any] = {"partition": part}
        if red.horizon is not None:
            lo, hi, cut = mdp.bounded_until_bracket(model, part, red.horizon, maximize=maximize, nature=nat_lo)
            if nat_hi != nat_lo:
                _, hi, cut_hi = mdp.bounded_until_bracket(model, part, red.horizon, maximize=maximize, nature=nat_hi)
                cut = cut or cut_hi
            info["method"] = "robust-value-iteration" if model.is_interval else "value-iteration"
            info["truncated"] = cut
            return lo, hi, info
        # Interval iteration to within the verdicts' rounding slack, and the bracket itself is
        # reported: a midpoint would claim an exactness the iteration does not have (a value of
        # exactly 0.25 came out as 0.25 + 2e-11 at tolerance 1e-10 and flipped P<=0.25).
        r_lo = mdp.unbounded_until(model, part, maximize=maximize, nature=nat_lo, tol=UNBOUNDED_TOLERANCE)
        r_hi = r_lo if nat_hi == nat_lo else mdp.unbounded_until(model, part, maximize=maximize, nature=nat_hi,
                                                                 tol=UNBOUNDED_TOLERANCE)
        info["method"] = "robust-interval-iteration" if model.is_interval else "interval-iteration"
        info["iterations"] = max(r_lo.iterations, r_hi.iterations)
        info["converged"] = bool(r_lo.converged and r_hi.converged)
        return r_lo.lower, r_hi.upper, info

    def _mdp_bracket(self, red: _Reduced, optimum: str) -> _Bracket:
        lo_s, hi_s, info = self._state_values(red, optimum)
        lo, hi = float(self.b0 @ lo_s), float(self.b0 @ hi_s)
        notes: list[str] = []
        details: dict[str, Any] = {}
        if self.model.is_interval:
            point = self._point_estimate(red, optimum, info)
            est = _clip(point, lo, hi)
            notes.append("interval model: lower/upper are the minimum/maximum over all models inside the "
                         "intervals (nature chooses per state and step); estimate is the point model's value")
        else:
            est = 0.5 * (lo + hi)  # lo == hi except for unbounded U (interval iteration)
            if info.get("converged", True) and hi - lo <= UNBOUNDED_TOLERANCE:
                # The midpoint is within UNBOUNDED_TOLERANCE / 2 < ROUNDING_SLACK of the value, i.e.
                # exact for every verdict: report the point model's value as one number (issue 3).
                if hi > lo:
                    details["interval_iteration"] = [lo, hi]
                lo = hi = est
        if info.get("truncated"):
            notes.append(f"horizon {red.horizon} is beyond the value-iteration budget of "
                         f"{mdp.step_budget(self.model)} steps: lower is the value after that many steps, "
                         "upper the probability of not having failed by then (both sound)")
        if "iterations" in info:
            details["iterations"] = info["iterations"]
            if not info["converged"]:
                notes.append("interval iteration stopped before the bounds met; the bracket is sound but not tight")
        part = info["partition"]
        return _Bracket(lo, hi, est, True, True, optimum, red.horizon,
                        part.names(self.model) if part is not None else None, info["method"],
                        notes=tuple(notes), details=details)

    def _point_estimate(self, red: _Reduced, optimum: str, info: dict) -> float:
        """b0 · V of the point model, reusing the Sat set / partition of :meth:`_state_values`."""
        maximize = optimum == "max"
        if red.kind == "next":
            q = mdp.next_values(self.model, info["sat_next"], maximize=maximize)
            v = q.max(axis=0) if maximize else q.min(axis=0)
        else:
            part = info["partition"]
            if red.horizon is not None:
                lo, hi, _ = mdp.bounded_until_bracket(self.model, part, red.horizon, maximize=maximize)
                v = 0.5 * (lo + hi)
            else:
                r = mdp.unbounded_until(self.model, part, maximize=maximize)
                v = 0.5 * (r.lower + r.upper)
        return float(self.b0 @ v)

    # -- partially observable ------------------------------------------------
    def _pomdp_next(self, red: _Reduced, optimum: str) -> _Bracket:
        maximize = optimum == "max"
        reduce = max if maximize else min
        sat = self.sat(red.right)
        nat_lo, nat_hi = self._natures()
        # one evaluation per distinct nature (a point model has only "point")
        value = {n: reduce(self.b0 @ mdp.next_values(self.model, sat, maximize=maximize, nature=n).T)
                 for n in {nat_lo, nat_hi, "point"}}
        lo, hi, est = min(value[nat_lo], value[nat_hi]), max(value[nat_lo], value[nat_hi]), value["point"]
        return _Bracket(float(lo), float(hi), _clip(float(est), float(lo), float(hi)), True, True, optimum, 1,
                        None, "next-exact",
                        notes=("X on a partially observable model: the first action is chosen from b0 alone",))

    def _pomdp_until(self, red: _Reduced, optimum: str) -> _Bracket:
        from pctl_varpomdp.checking.pomdp import PomdpOptions, bound_until_pomdp

        maximize = optimum == "max"
        part = until_partition(self.model, self.sat(red.left), self.sat(red.right), red.horizon, maximize=maximize)
        opts = self.options
        given = {"mode": opts.mode, "belief_points": opts.belief_points, "samples": opts.samples,
                 "episodes": opts.episodes, "delta": opts.delta, "progress": opts.progress}
        b = bound_until_pomdp(self.model, part, red.horizon, maximize=maximize,
                              options=PomdpOptions(**{k: v for k, v in given.items() if v is not None}),
                              rng=np.random.default_rng(opts.seed))
        details = {
            "eps_B_sampled": b.eps_B_sampled, "eps_obs": b.eps_obs,
            "error_bound_model": b.error_bound_model, "error_bound_vacuous": b.error_bound_vacuous,
            "episodes": b.episodes, "successes": b.successes,
            "policy_rate": b.policy_rate, "policy_bound": b.policy_bound,
            "mode": b.mode,
            "blind_value": b.blind_value,
            "blind_actions": [self.model.actions[int(a)] for a in b.blind_actions],
            "mdp_upper" if maximize else "mdp_lower": b.mdp_upper,
            "qmdp_upper" if maximize else "qmdp_lower": b.qmdp_upper,
        }
        if b.horizon_used is not None:
            details["bounded_horizon"] = b.horizon_used
        lo, hi = float(b.lower), float(b.upper)
        # the blind value is the exact side the statistical bound improves on
        blind_v = float(b.blind_value)
        exact_lo = None if b.lower_exact else min(blind_v, hi)
        exact_hi = None if b.upper_exact else max(blind_v, lo)
        return _Bracket(lo, hi, _clip(float(b.estimate), lo, hi), bool(b.lower_exact),
                        bool(b.upper_exact), optimum, red.horizon, part.names(self.model), "pomdp-bounds",
                        delta=float(b.delta), eps_B=b.eps_B, error_bound=b.error_bound, pbvi_value=b.pbvi_value,
                        notes=tuple(b.notes), details=details, policy=b.policy,
                        exact_lower=exact_lo, exact_upper=exact_hi)

    # -- one P operator -------------------------------------------------------
    def bracket(self, path, optimum: str) -> _Bracket:
        red = _reduce(path)
        until_opt = _FLIP[optimum] if red.negated else optimum
        if self.model.is_fully_observable:
            br = self._mdp_bracket(red, until_opt)
        # -- discrete-observation POMDPs (issue 12): the engine dispatch goes here ------------
        elif self.model.is_discrete_pomdp:
            raise CheckError("P operators on models with discrete observations are not checked yet "
                             "(the discrete-POMDP engine is not wired in); 'info' and conversion work")
        # -- end discrete-observation POMDPs ------------------------------------------------
        elif red.kind == "next":
            br = self._pomdp_next(red, until_opt)
        else:
            br = self._pomdp_until(red, until_opt)
        if red.negated:
            br = br.negate()
            br = dataclasses.replace(br, details={**br.details, "computed_as": f"1 - P{until_opt}=? [ {red.text} ]"})
        # b0 . V and 1 - x can leave [0, 1] by rounding (b0 summing to 1 + 2e-16): probabilities are in it
        lo, hi = _clip(br.lower, 0.0, 1.0), _clip(br.upper, 0.0, 1.0)
        return dataclasses.replace(br, lower=lo, upper=hi, estimate=_clip(br.estimate, lo, hi))

    def probability(self, node, name) -> CheckResult:
        if isinstance(node, ast.ProbQuery):
            if node.optimum is None:
                if self.model.num_actions > 1:
                    raise CheckError(AMBIGUOUS)
                optimum = "max"
            else:
                optimum = node.optimum
            comparison = p = None
        else:
            comparison, p = node.comparison, _threshold(node)
            optimum = _optimum_of_bound(comparison)
        br = self.bracket(node.path, optimum)
        verdict = None if comparison is None else str(_decide(comparison, p, np.array(br.lower), np.array(br.upper)))
        confidence = _confidence(comparison, p, verdict, br)
        horizon = br.horizon
        details = dict(br.details)
        if horizon is None and "bounded_horizon" not in details and not self.model.is_fully_observable:
            details["bounded_horizon"] = None
        return CheckResult(
            name=name, formula=str(node), verdict=verdict, estimate=br.estimate, lower=br.lower, upper=br.upper,
            confidence=confidence, eps_B=br.eps_B, error_bound=br.error_bound, horizon=horizon,
            partition=br.partition, quantity=br.quantity, pbvi_value=br.pbvi_value, method=br.method,
            notes=br.notes, details=details, policy=br.policy)

    # -- top level ------------------------------------------------------------
    def top(self, formula, name) -> CheckResult:
        if isinstance(formula, (ast.ProbBound, ast.ProbQuery)):
            return self.probability(formula, name)
        if not propositional.contains_probability(formula):
            sat = self.sat(formula)
            mass = _clip(float(self.b0 @ sat), 0.0, 1.0)
            verdict = "satisfied" if bool(sat[self.support].all()) else "violated"
            return CheckResult(name=name, formula=str(formula), verdict=verdict, estimate=mass, lower=mass,
                               upper=mass, confidence=1.0, method="propositional",
                               notes=("a propositional formula holds at the initial belief iff it holds in "
                                      "every state of its support; estimate is the belief mass of its Sat set",))
        value, conf, parts = self._kleene(formula)
        verdict = {True: "satisfied", False: "violated", None: "unknown"}[value]
        return CheckResult(name=name, formula=str(formula), verdict=verdict, confidence=conf,
                           method="kleene-combination",
                           notes=("boolean combination of top-level P operators in three-valued (Kleene) logic",),
                           details={"operands": [r.to_json() for r in parts]})

    def _kleene(self, f):
        """(True/False/None, confidence, [sub-results]) of a combination at b0.

        The confidence is 1.0 when the operands' exact bounds alone decide the combination
        (``A | B`` with A certainly true needs nothing from B), else a union bound over the
        statistical operands.
        """
        v, exact, conf, parts = self._kleene3(f)
        return v, (1.0 if exact is not None else conf), parts

    def _kleene3(self, f):
        """(value, value from exact bounds only, union-bound confidence, [sub-results])."""
        if isinstance(f, ast.ProbQuery):
            raise CheckError(f"the query {f} cannot be combined with other formulas; check it on its own")
        if isinstance(f, ast.ProbBound):
            r = self.probability(f, None)
            v = {"satisfied": True, "violated": False, "unknown": None}[r.verdict]
            return v, (v if r.confidence == 1.0 else None), r.confidence, [r]
        if not propositional.contains_probability(f):
            v = bool(self.sat(f)[self.support].all())
            return v, v, 1.0, []
        if isinstance(f, ast.Not):
            v, ev, c, p = self._kleene3(f.operand)
            return (None if v is None else not v), (None if ev is None else not ev), c, p
        lv, lev, lc, lp = self._kleene3(f.left)
        rv, rev, rc, rp = self._kleene3(f.right)
        conf = max(0.0, 1.0 - ((1.0 - lc) + (1.0 - rc)))  # union bound over statistical operands
        return _kleene_op(f, lv, rv), _kleene_op(f, lev, rev), conf, lp + rp


# ----------------------------------------------------------------- helpers
def _kleene_op(f, lv, rv):
    """Kleene's three-valued And/Or/Implies/Iff of ``f``'s operand values (None = unknown)."""
    if isinstance(f, ast.Implies):
        lv = None if lv is None else not lv
    if isinstance(f, ast.And):
        return False if (lv is False or rv is False) else (True if (lv and rv) else None)
    if isinstance(f, (ast.Or, ast.Implies)):
        return True if (lv is True or rv is True) else (False if (lv is False and rv is False) else None)
    if isinstance(f, ast.Iff):
        return None if (lv is None or rv is None) else (lv == rv)
    raise CheckError(f"not a state formula: {f!r}")


def _optimum_of_bound(comparison: str) -> str:
    if comparison in ("<=", "<"):
        return "max"
    if comparison in (">=", ">"):
        return "min"
    raise CheckError(f"unknown comparison {comparison!r} in a P bound; use <=, <, >= or >")


def _threshold(node: ast.ProbBound) -> float:
    th = node.threshold
    if not isinstance(th, ast.Number):
        raise CheckError(f"the threshold of {node} is not a number after substituting constants: {th}")
    p = float(th.value)
    if not (0.0 <= p <= 1.0):
        raise CheckError(f"probability bound {p} in {node} is outside [0, 1]")
    return p


# Bounds within this distance of the threshold count as equal to it: exact values are
# floating-point sums (a belief of 3/7, 2/7, 2/7 sums to 0.9999999999999999), and a model
# file is only required to be stochastic within 1e-9, so a difference this small carries
# no information about which side of p the true value lies.
ROUNDING_SLACK = 1e-12
# Gap at which interval iteration for unbounded U on fully observable models stops: below the
# slack, so a value that equals the threshold is decided as equal.
UNBOUNDED_TOLERANCE = 0.5 * ROUNDING_SLACK


def _decide(comparison: str, p: float, lower, upper):
    """Elementwise verdict from the bracket; returns a str array (or 0-d array)."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    hi, lo = p + ROUNDING_SLACK, p - ROUNDING_SLACK
    if comparison == "<=":
        sat, vio = upper <= hi, lower > hi
    elif comparison == "<":
        sat, vio = upper < lo, lower >= lo
    elif comparison == ">=":
        sat, vio = lower >= lo, upper < lo
    else:
        sat, vio = lower > hi, upper <= hi
    return np.where(sat, "satisfied", np.where(vio, "violated", "unknown"))


def _confidence(comparison, p, verdict, br: _Bracket) -> float:
    stat = 1.0 - br.delta
    if br.lower_exact and br.upper_exact:
        return 1.0
    if verdict in (None, "unknown"):
        return stat
    # 1.0 iff the exact bounds alone give the verdict (they bracket the bracket, so they
    # cannot give the other one), even where a statistical bound is the tighter side
    lo, hi = br.exact_bracket()
    return 1.0 if str(_decide(comparison, p, np.array(lo), np.array(hi))) == verdict else stat


def _parse(formula_or_text):
    if isinstance(formula_or_text, ast.Property):
        return formula_or_text.formula, formula_or_text.name
    if isinstance(formula_or_text, str):
        from pctl_varpomdp.logic import parse

        return parse(formula_or_text), None
    return formula_or_text, None


def _constant_dict(constants: Mapping[str, Any] | None) -> dict:
    """``--const``-style values (``"4"``, ``0.5``, ``"true"``) of a formula without declarations."""
    from pctl_varpomdp.logic.constants import parse_value

    return {key: parse_value(key, val) for key, val in (constants or {}).items()}


def _error_result(formula, name, err: Exception) -> CheckResult:
    return CheckResult(name=name, formula=str(formula), error=str(err), method="error")


def _options(seed, belief_points, samples, episodes, confidence, mode, progress) -> CheckOptions:
    if not (0.0 < float(confidence) < 1.0):
        raise CheckError(f"confidence must lie strictly between 0 and 1, got {confidence}")
    if mode is not None and mode not in ("paper", "history"):
        raise CheckError(f"mode must be 'paper' or 'history', got {mode!r}")
    for label, v in (("belief_points", belief_points), ("samples", samples), ("episodes", episodes)):
        if v is not None and (int(v) != v or v <= 0):
            raise CheckError(f"{label} must be a positive integer, got {v!r}")
    return CheckOptions(int(seed), belief_points, samples, episodes, float(confidence), mode, progress)


def _check_one(model, formula, name, values, options) -> CheckResult:
    from pctl_varpomdp.logic import resolve

    try:
        resolved = resolve(formula, values)
        res = _Checker(model, options).top(resolved, name)
        return dataclasses.replace(res, formula=str(formula))
    except PctlVarpomdpError as err:
        return _error_result(formula, name, err)


def check(model, formula_or_text, *, seed: int = 0, belief_points: int | None = None, samples: int | None = None,
          episodes: int | None = None, confidence: float = 0.99, mode: str | None = None,
          constants: Mapping[str, Any] | None = None, progress=None) -> CheckResult:
    """Check one formula (text, AST or Property) at the model's initial belief.

    Parse errors raise; a formula that cannot be checked on this model gives a
    result whose ``error`` holds the message.
    """
    options = _options(seed, belief_points, samples, episodes, confidence, mode, progress)
    formula, name = _parse(formula_or_text)
    return _check_one(model, formula, name, _constant_dict(constants), options)


def check_properties(model, pfile, *, seed: int = 0, belief_points: int | None = None, samples: int | None = None,
                     episodes: int | None = None, confidence: float = 0.99, mode: str | None = None,
                     constants: Mapping[str, Any] | None = None, progress=None) -> list[CheckResult]:
    """Check every property of a PropertyFile; one result (possibly an error entry) per property."""
    from pctl_varpomdp.logic import constant_values

    options = _options(seed, belief_points, samples, episodes, confidence, mode, progress)
    values = dict(constant_values(pfile, constants))
    return [_check_one(model, prop.formula, prop.name, values, options) for prop in pfile.properties]
