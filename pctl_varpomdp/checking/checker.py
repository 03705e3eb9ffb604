"""Checking PCTL properties on a VAR-POMDP (semantics: docs/semantics.md).

* A top-level ``P`` operator is evaluated at the initial belief ``b0`` (and
  history ``h0``), on every model.  ``P<=p`` / ``P<p`` refer to the maximum over
  policies, ``P>=p`` / ``P>p`` to the minimum; ``Pmax=?`` / ``Pmin=?`` ask for the
  value; a bare ``P=?`` is an error on models with several actions.  On fully
  observable models policies see the state, so the value at ``b0`` is ``b0 · V``
  with ``V`` the per-state optimum; on partially observable ones the first action
  is chosen blind.
* Path formulas reduce to until: ``F = true U``; ``G phi = !(true U !phi)``;
  ``a W b = !((!b) U (!a & !b))``; ``a R b = !((!a) U (!b))`` (PRISM's identities,
  step bounds kept).  A negated until swaps max and min and complements the bracket.
* Boolean combinations at the top level: every top-level ``P`` operator becomes a
  three-valued constant (satisfied / violated / unknown from its bracket); the
  formula is then evaluated *per state of the support of b0* in Kleene's logic
  (labels are two-valued per state), and holds (is violated) iff it is true (false)
  in every support state, else ``unknown``.  This is closed under negation and
  respects every classical equivalence: a definite answer is the classical one for
  every resolution of the unknown operands.  Queries (``=?``) may not be combined.
* ``P`` nested inside a path formula: per state on fully observable models (exact
  values give the Sat set), a CheckError on partially observable ones.
* Verdicts compare the bracket with the threshold with no slack; the bracket is
  rounded outward by a bound on its floating-point error (``bracket.py``).
  ``confidence = 1 - model_delta - check_delta``: ``model_delta`` is the learned
  model's own delta (its intervals), ``check_delta`` that of the statistical side
  when the verdict needs it (0 when the exact bounds alone decide).
* Every property of a file, every ``P`` operator inside one, and every horizon of
  a sweep draws its own stream: a ``SeedSequence(seed).spawn`` child.

Dispatch by model kind is in one place, :meth:`_Checker.bracket`; an action-free partially observable
model is replaced by its chain before that (``hidden_chain.py``: no policy, so the exact chain value).
Partially observable models go to the engine of their observations' class (:data:`ENGINES`,
``engine.py``), with no engine-specific branch here.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from pctl_varpomdp.checking import (
    discrete_pomdp, hidden_chain, initial, interrupt, observable, pomdp, propositional, written,
)
from pctl_varpomdp.checking.bracket import Bracket, at_belief, bracket_check_delta, decide, gamma, outward, verdict_and_delta
from pctl_varpomdp.checking.data_needed import project_data_needed
from pctl_varpomdp.checking.engine import EngineResult, engine_for
from pctl_varpomdp.checking.options import CheckOptions
from pctl_varpomdp.checking.partition import prob0_max, until_partition
from pctl_varpomdp.checking.result import CheckResult
from pctl_varpomdp.errors import CheckError, DataError, PctlVarpomdpError
from pctl_varpomdp.logic import ast, constant_values, parse, resolve, step_limit
from pctl_varpomdp.logic.constants import parse_value
from pctl_varpomdp.model.counts import recorded_counts
from pctl_varpomdp.model.io import validate_model
from pctl_varpomdp.model.transforms import point_model

MAX_INITIAL_STATES = 16   # per-initial-state results beyond this many initial states are not computed
AMBIGUOUS = "P=? is ambiguous on a model with several actions; use Pmax=? or Pmin=?"
_FLIP = {"max": "min", "min": "max"}
_VERDICT = {True: "satisfied", False: "violated", None: "unknown"}
ENGINES = (discrete_pomdp.ENGINE, pomdp.ENGINE)   # partially observable models, by the class of their observations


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


def reduce_path(path) -> _Reduced:
    """The X or until that ``path`` (F, G, U, W, R, X, bounded or not) is checked through, with its negation."""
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


@dataclass(frozen=True, eq=False)
class _Outcome(EngineResult):
    """One P operator's bracket at b0: an engine's result with the optimum (``quantity``), the
    step bound, the partition's state names and the checker's own details (``extra``: no
    probability among them, so the complement keeps them)."""

    quantity: str = "max"
    horizon: int | None = None
    partition: dict | None = None
    extra: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    @staticmethod
    def of(e: EngineResult, quantity: str, horizon: int | None, partition: dict | None = None) -> "_Outcome":
        """An engine's result as the outcome of one P operator."""
        fields = {f.name: getattr(e, f.name) for f in dataclasses.fields(EngineResult)}
        return _Outcome(**fields, quantity=quantity, horizon=horizon, partition=partition)

    def negated(self, computed_as: str) -> "_Outcome":
        """The outcome of ``1 - value``: the engine's complement, the other optimum, and how it was computed."""
        return dataclasses.replace(self.complement(), quantity=_FLIP[self.quantity],
                                   extra={**self.extra, "computed_as": computed_as})

    def details_json(self) -> dict:
        return {**({} if self.details is None else self.details.to_json()), **self.extra}


# ----------------------------------------------------------- three-valued state sets
@dataclass(frozen=True)
class _Three:
    """Per-state Kleene value: ``true`` / ``false`` masks (neither: unknown), from all bounds and
    from the exact bounds alone, and the statistical failure probability of the operands."""

    true: np.ndarray
    false: np.ndarray
    exact_true: np.ndarray
    exact_false: np.ndarray
    check_delta: float = 0.0

    @staticmethod
    def of_mask(mask: np.ndarray) -> "_Three":
        return _Three(mask, ~mask, mask, ~mask)

    def negate(self) -> "_Three":
        return _Three(self.false, self.true, self.exact_false, self.exact_true, self.check_delta)

    def join(self, other: "_Three", op) -> "_Three":
        t, f = _kleene(op, self.true, self.false, other.true, other.false)
        et, ef = _kleene(op, self.exact_true, self.exact_false, other.exact_true, other.exact_false)
        return _Three(t, f, et, ef, self.check_delta + other.check_delta)


def _kleene(op, lt, lf, rt, rf):
    """Kleene And/Or/Implies/Iff on (true, false) mask pairs."""
    if isinstance(op, ast.Implies):
        lt, lf = lf, lt
    if isinstance(op, ast.And):
        return lt & rt, lf | rf
    if isinstance(op, (ast.Or, ast.Implies)):
        return lt | rt, lf & rf
    if isinstance(op, ast.Iff):
        return (lt & rt) | (lf & rf), (lt & rf) | (lf & rt)
    raise CheckError(f"not a state formula: {op!r}")


def _on_support(three_true, three_false, support) -> bool | None:
    if bool(three_true[support].all()):
        return True
    if bool(three_false[support].all()):
        return False
    return None


# ----------------------------------------------------------- the checker
class _Checker:
    """Checks one property on one model with one random stream."""

    def __init__(self, model, options: CheckOptions, stream: np.random.SeedSequence):
        self.model_delta = model_delta(model)
        self.initial = initial.resolve(model, options.initial)
        if self.initial.kind == initial.STATED:
            model = dataclasses.replace(model, initial_belief=self.initial.b0)
        # an action-free partially observable model is checked as its chain, exactly (hidden_chain.py)
        self.action_free = not model.is_fully_observable and hidden_chain.is_action_free(model)
        self.model = hidden_chain.as_chain(model) if self.action_free else model
        self.options = options
        # a fresh copy: spawning children mutates a SeedSequence, and a stream passed to check() twice
        # must give the same result twice
        self.stream = np.random.SeedSequence(stream.entropy, spawn_key=stream.spawn_key, pool_size=stream.pool_size)
        self.b0 = self.initial.b0
        self.support = self.initial.support
        self.written_factors = written.factors(model)

    # -- Sat sets ------------------------------------------------------------
    def sat(self, formula) -> np.ndarray:
        nested = self._nested_sat if self.model.is_fully_observable else None
        return propositional.sat(self.model, formula, nested=nested)

    def _nested_sat(self, node: ast.ProbBound) -> np.ndarray:
        """Per-state Sat set of a nested ``P`` bound (fully observable models)."""
        p = threshold_of(node)
        red = reduce_path(node.path)
        optimum = optimum_of_bound(node.comparison)
        with interrupt.operator(red.negated):
            lo, up = self._state_values(red, _FLIP[optimum] if red.negated else optimum).exact_lower_upper()
        if self.written_factors is not None:     # both readings of rounded rows (see _as_written)
            s = self._written_shift(red)
            lo, up = np.maximum(lo - s.down, 0.0), np.minimum(up + s.up, 1.0)
        if red.negated:
            lo, up = 1.0 - up, 1.0 - lo
        verdicts = decide(node.comparison, p, lo, up)
        if (verdicts == "unknown").any():
            bad = [self.model.states[i] for i in np.flatnonzero(verdicts == "unknown")[:5]]
            raise CheckError(f"nested {node} is undetermined in states {bad}: the bounds there straddle the "
                             "threshold (interval model, or a value within rounding error of it), so its Sat "
                             "set is not defined")
        return verdicts == "satisfied"

    # -- fully observable ----------------------------------------------------
    def _state_values(self, red: _Reduced, optimum: str, model=None) -> observable.StateValues:
        """Per-state values of the reduced until / next for ``optimum`` on the fully observable reading
        of ``model`` (default the checked model; another one must have the same states and labels)."""
        model = self.model if model is None else model
        if red.kind == "next":
            return observable.next_values(model, self.sat(red.right), optimum)
        right = self.sat(red.right)
        part = until_partition(model, self.sat(red.left), right, red.horizon, maximize=optimum == "max")
        if model is self.model:
            self._offer_partition(right, part)
        return observable.until_values(model, part, red.horizon, optimum)

    def _offer_partition(self, right: np.ndarray, part) -> None:
        """The precomputation's bracket of the until for :mod:`.interrupt`: Sat(phi2) has value 1 and
        ``no`` value 0 in every reading of the model (unlike Prob1 states of rounded files)."""
        if self.initial.kind == initial.ROBUST:   # b0 is a set: the trivial bracket stays
            return
        b0 = self.b0
        lo, hi = outward(float(b0[right].sum()), 1.0 - float(b0[part.no].sum()), gamma(int(self.support.sum()) + 1))
        interrupt.offer(lo, max(lo, hi), "the precomputation's bracket (Sat(phi2) and the states that cannot reach "
                                         "it); no engine bound yet")

    def _fully_observable(self, red: _Reduced, optimum: str) -> _Outcome:
        values = self._state_values(red, optimum)
        bracket, notes, details = observable.at_b0(self.model, self.b0, values, red.horizon, optimum)
        if self.initial.kind == initial.ROBUST:   # linear in b0: each side at the worst b0 of the set
            bracket = initial.robust_bracket(self.initial, *values.exact_lower_upper(), bracket)
        part = values.partition
        return _Outcome(bracket, values.method, notes, quantity=optimum, horizon=red.horizon,
                        partition=part.names(self.model.states) if part is not None else None, extra=details)

    # -- partially observable ------------------------------------------------
    def _partially_observable(self, red: _Reduced, optimum: str) -> _Outcome:
        """X or U on a POMDP (VAR or discrete observations): one engine interface (checking/engine.py)."""
        maximize = optimum == "max"
        e = engine_for(self.model.observations, ENGINES)
        right = self.sat(red.right)
        if red.kind == "next":
            return _Outcome.of(e.next(self.model, self.b0, right, maximize=maximize), optimum, 1, None)
        part = until_partition(self.model, self.sat(red.left), right, red.horizon, maximize=maximize)
        names = part.names(self.model.states)
        self._offer_partition(right, part)
        # every P operator of a property draws its own child of the property's stream
        rng = np.random.default_rng(self.stream.spawn(1)[0])
        res = e.until(self.model, part, red.horizon, maximize=maximize, options=self.options, rng=rng)
        return _Outcome.of(res, optimum, red.horizon, names)

    # -- one P operator -------------------------------------------------------
    def bracket(self, path, optimum: str) -> _Outcome:
        """The bracket of one path formula at b0: the one place that dispatches on the model kind."""
        red = reduce_path(path)
        until_opt = _FLIP[optimum] if red.negated else optimum
        with interrupt.operator(red.negated):
            if self.model.is_fully_observable:
                out = self._fully_observable(red, until_opt)
            elif self.initial.kind == initial.ROBUST:   # value convex in b0: linear bounds at the set's worst b0
                br = initial.pomdp_bracket(self.model, self.initial, lambda m: self._state_values(red, until_opt, m),
                                           until_opt == "max")
                out = _Outcome(br, "robust-initial-bounds", (initial.POMDP_NOTE,), quantity=until_opt,
                               horizon=red.horizon)
            else:
                out = self._partially_observable(red, until_opt)
        if self.action_free:
            out = dataclasses.replace(out, method=f"hidden-chain-{out.method}", notes=out.notes + (hidden_chain.NOTE,))
        return out.negated(f"1 - P{until_opt}=? [ {red.text} ]") if red.negated else out

    def probability(self, node, name) -> CheckResult:
        if isinstance(node, ast.ProbQuery):
            if node.optimum is None and self.model.num_actions > 1:
                raise CheckError(AMBIGUOUS)
            optimum, comparison, p = node.optimum or "max", None, None
        else:
            comparison, p = node.comparison, threshold_of(node)
            optimum = optimum_of_bound(comparison)
        out = self.bracket(node.path, optimum)
        verdict, check_delta = verdict_and_delta(comparison, p, out.bracket)
        if (verdict == "unknown" and comparison is not None and self.model.is_fully_observable
                and self.initial.kind != initial.ROBUST):
            out = self._rational(node.path, optimum, out)
            verdict, check_delta = verdict_and_delta(comparison, p, out.bracket)
        out = self._as_written(node.path, out)
        verdict, check_delta = verdict_and_delta(comparison, p, out.bracket)
        br = out.bracket
        bracket_delta = bracket_check_delta(br)
        return CheckResult(
            name=name, formula=str(node), verdict=verdict, estimate=br.estimate, lower=br.lower, upper=br.upper,
            confidence=self._confidence(check_delta), bracket_confidence=self._confidence(bracket_delta),
            eps_B=out.eps_B, error_bound=out.error_bound,
            horizon=out.horizon, partition=out.partition, quantity=out.quantity, pbvi_value=out.pbvi_value,
            method=out.method, notes=out.notes + self._initial_note(),
            details=self._deltas(out.details_json(), check_delta, bracket_delta), policy=out.policy)

    def _as_written(self, path, out: _Outcome) -> _Outcome:
        """``out`` widened to contain the value of the model file as written where its rows were
        stored rounded and are normalised for the engines (see :mod:`.written`)."""
        if self.written_factors is None:
            return out
        red = reduce_path(path)
        s = self._written_shift(red)
        if self.initial.kind == initial.ROBUST:   # any b0 of the set: the largest shift on its support
            sup = self.support
            down, up = float(s.down[sup].max()), float(s.up[sup].max())
        else:
            down, up = s.at(self.b0)
        if red.negated:
            down, up = up, down
        wide = written.widen(out.bracket, down, up)
        note = (f"{s.choices} choices of the file sum to 1 only within {s.deviation:.2g} (rounded decimals): the "
                f"bracket contains the value of the file as written and of the normalised rows (widened by "
                f"{down:.2g} below, {up:.2g} above)")
        if (out.bracket.lower - down < 0.0) if red.negated else (out.bracket.upper + up > 1.0):
            # rows summing above 1 can lift the file's own value above 1 (Storm's exact engine reports
            # e.g. 1.0000003): that is no probability, and the bracket stays inside [0, 1]
            note += ("; as written, the until's value may exceed 1 (rows summing above 1), which the "
                     "bracket, a probability's, does not show")
        extra = {**out.extra, "written_rows": {"choices": s.choices, "max_deviation": s.deviation,
                                                    "widened_below": down, "widened_above": up}}
        return dataclasses.replace(out, bracket=wide, notes=out.notes + (note,), extra=extra)

    def _written_shift(self, red: _Reduced) -> written.Shift:
        """Per-state shift of the reduced until / next between the two readings of the rows."""
        S = self.model.num_states
        if red.kind == "next":
            none = np.zeros(S, bool)
            return written.shift(self.model, self.written_factors, none, none, 1)
        yes = self.sat(red.right)
        maybe = self.sat(red.left) & ~yes
        no = ~(yes | maybe) | prob0_max(self.model, yes, maybe, red.horizon)
        return written.shift(self.model, self.written_factors, yes, no, red.horizon)

    def _rational(self, path, optimum: str, out: _Outcome) -> _Outcome:
        """``out`` with the value recomputed in exact rational arithmetic where that is cheap (see
        :func:`observable.exact_value`): the bracket becomes the two floats around the exact value."""
        red = reduce_path(path)
        until_opt = _FLIP[optimum] if red.negated else optimum
        exact = observable.exact_value(self.model, self.b0, self._state_values(red, until_opt), red.horizon,
                                       until_opt)
        if exact is None:
            return out
        exact = 1 - exact if red.negated else exact
        lo, hi = observable.rational_bracket(exact)
        return dataclasses.replace(out, bracket=Bracket(lo, hi, float(exact)), method=out.method + "+rational",
                                   notes=out.notes + ("the floating-point bracket straddled the threshold; the value "
                                                      "was recomputed in exact rational arithmetic of the model's "
                                                      "entries",))

    def _confidence(self, check_delta: float) -> float:
        return max(0.0, 1.0 - self.model_delta - self.initial.delta - check_delta)

    def _deltas(self, details, check_delta: float, bracket_delta: float | None = None) -> dict:
        """``details`` with the deltas; ``bracket_delta`` only for results that have a bracket."""
        extra = {} if bracket_delta is None else {"bracket_delta": bracket_delta}
        return {**details, "model_delta": self.model_delta, "check_delta": check_delta, **extra,
                "initial_delta": self.initial.delta, "initial": self.initial.to_json()}

    def _initial_note(self) -> tuple[str, ...]:
        return () if self.initial.from_model else (self.initial.text,)

    # -- top level ------------------------------------------------------------
    def top(self, formula, name) -> CheckResult:
        if isinstance(formula, (ast.ProbBound, ast.ProbQuery)):
            return self._per_initial_state(formula, self.probability(formula, name))
        parts: list[CheckResult] = []
        three = self._three(formula, parts)
        value = _on_support(three.true, three.false, self.support)
        exact = _on_support(three.exact_true, three.exact_false, self.support)
        check_delta = 0.0 if value is not None and exact == value else three.check_delta
        common = dict(name=name, formula=str(formula), verdict=_VERDICT[value],
                      confidence=self._confidence(check_delta))
        if not parts:  # P-free: a property of the states in the support of b0
            sat = three.true
            lo, hi = at_belief(self.b0, sat.astype(float), sat.astype(float), sat, ~sat, 0.0)
            return CheckResult(**common, estimate=float(np.clip(self.b0 @ sat, lo, hi)), lower=lo, upper=hi,
                               bracket_confidence=self._confidence(0.0),   # the Sat set's mass: exact
                               method="propositional", details=self._deltas({}, check_delta, 0.0),
                               notes=("a P-free formula holds at the initial belief iff it holds in every state "
                                      "of its support, is violated iff it holds in none, else unknown; estimate "
                                      "is the belief mass of its Sat set",) + self._initial_note())
        return CheckResult(**common, method="three-valued-combination",
                           notes=("top-level P operators are three-valued constants at b0; the combination is "
                                  "evaluated per state of the support of b0 in Kleene's logic and holds iff it "
                                  "holds in every one",) + self._initial_note(),
                           details=self._deltas({"operands": [r.to_json() for r in parts]}, check_delta))

    def _per_initial_state(self, node, res: CheckResult) -> CheckResult:
        """With several states labelled ``init`` (Storm's DRN), ``res`` plus the result from each of
        them (``details["per_initial_state"]``), as Storm reports them; b0 stays uniform over them."""
        init = self.model.labels.get("init")
        count = 0 if init is None else int(init.sum())
        if count < 2 or res.error is not None:
            return res
        if count > MAX_INITIAL_STATES:
            return dataclasses.replace(res, notes=res.notes + (
                f"{count} initial states: values per initial state not computed (more than {MAX_INITIAL_STATES})",))
        rows = []
        try:
            for s in np.flatnonzero(init):
                point = dataclasses.replace(self.model, initial_belief=np.eye(self.model.num_states)[s])
                r = _Checker(point, self.options, self.stream).probability(node, None)
                rows.append({"state": self.model.states[s], "verdict": r.verdict, "estimate": r.estimate,
                             "lower": r.lower, "upper": r.upper})
        except KeyboardInterrupt:   # the result itself is complete: return it, without the values per state
            raise interrupt.ResultReady(dataclasses.replace(res, interrupted=True, notes=res.notes + (
                "interrupted (Ctrl-C) while computing the values per initial state; the bracket above is "
                "complete",))) from None
        return dataclasses.replace(res, details={**res.details, "per_initial_state": rows})

    def _three(self, f, parts: list) -> _Three:
        if isinstance(f, ast.ProbQuery):
            raise CheckError(f"the query {f} cannot be combined with other formulas; check it on its own")
        if isinstance(f, ast.ProbBound):
            r = self.probability(f, None)
            parts.append(r)
            S = self.model.num_states
            exact = r.verdict if r.details["check_delta"] == 0.0 else "unknown"
            return _Three(np.full(S, r.verdict == "satisfied"), np.full(S, r.verdict == "violated"),
                          np.full(S, exact == "satisfied"), np.full(S, exact == "violated"),
                          float(r.details["check_delta"]))
        if not propositional.contains_probability(f):
            return _Three.of_mask(self.sat(f))
        if isinstance(f, ast.Not):
            return self._three(f.operand, parts).negate()
        if isinstance(f, (ast.And, ast.Or, ast.Implies, ast.Iff)):
            return self._three(f.left, parts).join(self._three(f.right, parts), f)
        raise CheckError(f"not a state formula: {f!r}")


# ----------------------------------------------------------------- helpers
def model_delta(model) -> float:
    """The learned model's own failure probability (its intervals), 0 for a point model."""
    return float(model.delta) if model.is_interval and model.delta is not None else 0.0


def optimum_of_bound(comparison: str) -> str:
    """The optimum a ``P<comparison>p`` verdict needs: ``max`` for an upper bound, ``min`` for a lower."""
    if comparison in ("<=", "<"):
        return "max"
    if comparison in (">=", ">"):
        return "min"
    raise CheckError(f"unknown comparison {comparison!r} in a P bound; use <=, <, >= or >")


def threshold_of(node: ast.ProbBound) -> float:
    """The probability ``p`` of ``P<=p [...]``, checked to be a number in [0, 1]."""
    th = node.threshold
    if not isinstance(th, ast.Number):
        raise CheckError(f"the threshold of {node} is not a number after substituting constants: {th}")
    p = float(th.value)
    if not (0.0 <= p <= 1.0):
        raise CheckError(f"probability bound {p} in {node} is outside [0, 1]")
    return p


def formula_and_name(formula_or_text):
    """``(formula, name)`` of a property given as text, a parsed formula or a named property."""
    if isinstance(formula_or_text, ast.Property):
        return formula_or_text.formula, formula_or_text.name
    if isinstance(formula_or_text, str):
        return parse(formula_or_text), None
    return formula_or_text, None


def given_constants(constants: Mapping[str, Any] | None) -> dict:
    """``--const``-style values (``"4"``, ``0.5``, ``"true"``) of a formula without declarations."""
    return {key: parse_value(key, val) for key, val in (constants or {}).items()}


def _check_one(model, formula, name, values, options, stream) -> CheckResult:
    start = time.perf_counter()
    try:
        resolved = resolve(formula, values)
        res = dataclasses.replace(_Checker(model, options, stream).top(resolved, name), formula=str(formula))
        if options.data_needed and res.verdict == "unknown" and model.is_interval:
            res = _with_data_needed(model, resolved, name, options, stream, res)
    except PctlVarpomdpError as err:
        res = CheckResult(name=name, formula=str(formula), error=str(err), method="error")
    except interrupt.ResultReady as ready:
        raise interrupt.CheckInterrupted([dataclasses.replace(ready.result, seconds=time.perf_counter() - start)]
                                         ) from None
    except KeyboardInterrupt as stop:
        res = _interrupted(formula, name, stop)
        raise interrupt.CheckInterrupted([dataclasses.replace(res, seconds=time.perf_counter() - start)]) from None
    return dataclasses.replace(res, seconds=time.perf_counter() - start)


def _interrupted(formula, name, stop: KeyboardInterrupt) -> CheckResult:
    """The result of a property stopped by Ctrl-C: a top-level P operator with the bracket its engine
    reached (:mod:`.interrupt`), its verdict if that bracket already decides it; else no bracket."""
    text = str(formula)
    if not isinstance(formula, (ast.ProbBound, ast.ProbQuery)) or not isinstance(stop, interrupt.OperatorInterrupted):
        return CheckResult(name=name, formula=text, method="interrupted", interrupted=True,
                           notes=("interrupted (Ctrl-C) before any bracket of this property was reached",))
    lo, hi = stop.lower, stop.upper
    verdict = None
    if isinstance(formula, ast.ProbBound) and isinstance(formula.threshold, ast.Number):
        verdict = str(decide(formula.comparison, float(formula.threshold.value), lo, hi))
    quantity = formula.optimum if isinstance(formula, ast.ProbQuery) else optimum_of_bound(formula.comparison)
    return CheckResult(name=name, formula=text, verdict=verdict, lower=lo, upper=hi, quantity=quantity or "max",
                       method="interrupted", interrupted=True,
                       notes=(f"interrupted (Ctrl-C): the bracket reached so far ({stop.note})",))


PROJECTION_BEAM = 128  # beam width of the blind side in data_needed projections


def _with_data_needed(model, resolved, name, options: CheckOptions, stream, res: CheckResult) -> CheckResult:
    """``res`` with ``details.data_needed`` when the model records its transition counts: the smallest
    count multiple whose exact bracket decides the property (a projection; see checking/data_needed.py)."""
    try:
        if recorded_counts(model) is None:
            return res
    except DataError as err:
        return dataclasses.replace(res, details={**res.details, "data_needed": None,
                                                 "data_needed_note": f"no projection: {err}"})
    # exact sides only, and the blind side by a narrow beam: a projection must stay cheap (a sound,
    # possibly looser bracket; the projected need can only come out larger)
    exact = options.with_(exact_only=True, data_needed=False, blind_exhaustive=False, beam_width=PROJECTION_BEAM)

    def decide(m):
        r = _Checker(m, exact, stream).top(resolved, name)
        return r.verdict, r.lower, r.upper

    proj = project_data_needed(model, decide, limit_model=point_model(model))
    return dataclasses.replace(res, details={**res.details, **proj.details()})


def resolve_options(options: CheckOptions | None, settings: Mapping[str, Any]) -> CheckOptions:
    """``options`` (default ``CheckOptions()``) with the flat ``settings`` applied."""
    if options is not None and not isinstance(options, CheckOptions):
        raise CheckError(f"options must be a CheckOptions, got {type(options).__name__}")
    return (options or CheckOptions()).with_(**settings)


def property_streams(seed: int, count: int) -> list[np.random.SeedSequence]:
    """One independent stream per property (or per horizon of a sweep): ``SeedSequence(seed).spawn``."""
    return np.random.SeedSequence(seed).spawn(count)


def check(model, formula_or_text, *, options: CheckOptions | None = None,
          constants: Mapping[str, Any] | None = None, stream: np.random.SeedSequence | None = None,
          **settings) -> CheckResult:
    """Check one formula (text, AST or Property) at the model's initial belief.

    ``options`` a :class:`CheckOptions`; ``settings`` flat overrides of it by name
    (``seed``, ``confidence``, ``episodes``, ``belief_points``, ``mode``, ...; see
    :meth:`CheckOptions.setting_names`).  ``stream``: the random stream (default:
    the first child of ``SeedSequence(seed)``, the stream of the first property of a
    file).  Parse errors raise; a formula that cannot be checked on this model gives
    a result whose ``error`` holds the message.  An invalid model (one ``validate_model`` rejects,
    e.g. a hand-built interval model whose bounds lost the point matrix's sparsity pattern) raises
    ModelError: its brackets would not be bounds.  Ctrl-C raises :class:`~.interrupt.CheckInterrupted`
    carrying the result with the bracket reached so far (``interrupted=True``).
    """
    validate_model(model)
    opts = resolve_options(options, settings)
    formula, name = formula_and_name(formula_or_text)
    stream = stream if stream is not None else property_streams(opts.seed, 1)[0]
    return _check_one(model, formula, name, given_constants(constants), opts, stream)


def check_properties(model, pfile, *, options: CheckOptions | None = None,
                     constants: Mapping[str, Any] | None = None, **settings) -> list[CheckResult]:
    """Check every property of a PropertyFile; one result (possibly an error entry) per property.

    Property i draws from child i of ``SeedSequence(seed)``, independent of the others.
    An invalid model raises ModelError, as in :func:`check`.  Ctrl-C raises
    :class:`~.interrupt.CheckInterrupted` whose ``results`` are the finished properties and the
    running one, marked ``interrupted`` with the bracket reached so far (see :mod:`.interrupt`).
    """
    validate_model(model)

    opts = resolve_options(options, settings)
    values = dict(constant_values(pfile, constants))
    streams = property_streams(opts.seed, len(pfile.properties))
    results: list[CheckResult] = []
    for prop, s in zip(pfile.properties, streams):
        try:
            results.append(_check_one(model, prop.formula, prop.name, values, opts, s))
        except interrupt.CheckInterrupted as stop:
            raise interrupt.CheckInterrupted(results + stop.results) from None
        except KeyboardInterrupt:   # between properties: all of the finished ones, none running
            raise interrupt.CheckInterrupted(results) from None
    return results
