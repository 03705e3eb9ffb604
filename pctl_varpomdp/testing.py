"""Helpers for users' own test suites: hypothesis strategies and assertions.

Strategies (need ``hypothesis``, ``pip install 'pctl_varpomdp[test]'``):

* :func:`varpomdps` draws small, valid :class:`~pctl_varpomdp.model.VarPomdp`
  values (fully or partially observable, point or interval transitions);
* :func:`pctl_formulas` draws top-level ``P`` properties (AST values of
  :mod:`pctl_varpomdp.logic.ast`) over given labels.

Assertions (no hypothesis needed) run :func:`pctl_varpomdp.checking.check` and
fail with the verdict, the certified bracket, the confidence, the quantity
(max/min over policies) and the yes/no/maybe partition in the message:
:func:`assert_satisfied`, :func:`assert_violated`, :func:`assert_bracket_contains`.

Example::

    from hypothesis import given, settings
    from pctl_varpomdp.testing import assert_satisfied, varpomdps

    @settings(max_examples=20, deadline=None)
    @given(varpomdps(num_states=3, labels=("goal",)))
    def test_something_is_certain(model):
        assert_satisfied(model, 'P>=1 [ F<=3 true ]')
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.errors import OptionalDependencyError, PctlVarpomdpError
from pctl_varpomdp.logic import ast
from pctl_varpomdp.checking import check
from pctl_varpomdp.model import ObservationModel, VarPomdp

__all__ = [
    "varpomdps",
    "pctl_formulas",
    "assert_satisfied",
    "assert_violated",
    "assert_bracket_contains",
    "describe_result",
    "PATH_OPERATORS",
]

#: Path operators :func:`pctl_formulas` can draw (``operators=`` takes a subset).
PATH_OPERATORS = ("X", "U", "F", "G", "W", "R")
_COMPARISONS = ("<=", "<", ">=", ">")


def _hypothesis():
    try:
        import hypothesis.extra.numpy as hnp  # optional extra 'test'
        import hypothesis.strategies as st  # optional extra 'test'
    except ImportError as err:  # pragma: no cover - exercised only without hypothesis
        raise OptionalDependencyError(
            "the strategies of pctl_varpomdp.testing need hypothesis; "
            "install it with: pip install 'pctl_varpomdp[test]'"
        ) from err
    return st, hnp


def _size(st, value, name: str, minimum: int):
    """int | (lo, hi) | strategy -> strategy of ints >= minimum."""
    if hasattr(value, "example") and hasattr(value, "map"):  # already a strategy
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        lo = hi = int(value)
    elif isinstance(value, tuple) and len(value) == 2 and all(isinstance(v, int) for v in value):
        lo, hi = value
    else:
        raise PctlVarpomdpError(
            f"{name}={value!r}: expected an int, a (min, max) tuple of ints or a hypothesis strategy"
        )
    if lo < minimum or hi < lo:
        raise PctlVarpomdpError(f"{name}={value!r}: need {minimum} <= min <= max")
    return st.integers(lo, hi)


def _flag(st, value, name: str):
    if value is None:
        return st.booleans()
    if isinstance(value, bool):
        return st.just(value)
    raise PctlVarpomdpError(f"{name}={value!r}: expected True, False or None (either)")


def _csr(data: np.ndarray, mask: np.ndarray):
    """CSR (S, S) holding ``data`` at every True of ``mask``, explicit zeros kept."""
    rows, cols = np.nonzero(mask)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=mask.shape[0]))])
    return sp.csr_array((data[rows, cols], cols, indptr), shape=mask.shape)


def varpomdps(
    num_states=(2, 4),
    num_actions=(1, 2),
    order=(1, 2),
    dim=(1, 2),
    *,
    observable: bool | None = None,
    interval: bool | None = None,
    labels: Sequence[str] = ("goal",),
    identical_modes: bool = False,
    point_belief: bool | None = None,
    units: int = 8,
):
    """Strategy of small valid VAR-POMDPs.

    ``num_states``, ``num_actions``, ``order`` (AR order r >= 0) and ``dim``
    (observation dimension n) take an int, a ``(min, max)`` tuple or a strategy.
    ``observable``: True = no observation model (an MDP/DTMC), False = POMDP,
    None = either; ``interval`` likewise for interval transitions (lower/upper
    matrices with the same sparsity as the point matrix, explicit zeros kept,
    ``lower <= point <= upper``).  Every name in ``labels`` is defined (as a
    random state set, possibly empty).  ``identical_modes`` gives every state
    the same observation model, so observations carry no information and the
    best open-loop sequence is optimal.  ``point_belief``: True = the initial
    belief is a point mass, False = any multiples of 1/units, None = either.

    Probabilities (transitions, interval bounds, initial belief) are multiples
    of ``1/units`` (a power of two, default 8), so rows and beliefs sum to 1
    exactly in floating point and short-horizon values are computed without
    rounding: a tautology gets probability exactly 1.  Lag matrices are scaled
    so the AR dynamics are stable; covariances are ``L L^T + 0.05 I``
    (symmetric positive definite).
    """
    st, hnp = _hypothesis()
    n_states = _size(st, num_states, "num_states", 1)
    n_actions = _size(st, num_actions, "num_actions", 1)
    orders = _size(st, order, "order", 0)
    dims = _size(st, dim, "dim", 1)
    observable_s = _flag(st, observable, "observable")
    interval_s = _flag(st, interval, "interval")
    point_s = _flag(st, point_belief, "point_belief")
    if not (isinstance(units, int) and units >= 1 and units & (units - 1) == 0):
        raise PctlVarpomdpError(f"units={units!r}: expected a power of two (e.g. 8 or 16)")
    labels = tuple(labels)
    if len(set(labels)) != len(labels) or not all(isinstance(l, str) and l for l in labels):
        raise PctlVarpomdpError(f"labels={labels!r}: expected distinct non-empty strings")
    ints = lambda lo, hi: st.integers(lo, hi)  # noqa: E731

    @st.composite
    def build(draw):
        S, A = draw(n_states), draw(n_actions)
        # each row: `units` equal shares of probability dealt to successors (multiples of 1/units)
        dealt = draw(hnp.arrays(np.int64, (A, S, units), elements=ints(0, S - 1)))
        point = np.eye(S)[dealt].sum(axis=2) / units  # (A, S, S)

        is_interval = draw(interval_s)
        if is_interval:
            # explicit zeros: stored entries whose point value is 0 but whose upper bound is not
            stored = (point > 0) | draw(hnp.arrays(bool, (A, S, S)))
            radii = hnp.arrays(float, (A, S, S), elements=st.sampled_from((0.0, 1 / 16, 1 / 8, 1 / 4)))
            lower = np.where(stored, np.clip(point - draw(radii), 0.0, 1.0), 0.0)
            upper = np.where(stored, np.clip(point + draw(radii), 0.0, 1.0), 0.0)
            lower, upper = np.minimum(lower, point), np.maximum(upper, point)
            transitions_lower = tuple(_csr(lower[a], stored[a]) for a in range(A))
            transitions_upper = tuple(_csr(upper[a], stored[a]) for a in range(A))
        else:
            stored = point > 0
            transitions_lower = transitions_upper = None
        transitions = tuple(_csr(point[a], stored[a]) for a in range(A))

        masks = draw(hnp.arrays(bool, (len(labels), S)))
        if draw(point_s):
            belief = np.zeros(S)
            belief[draw(ints(0, S - 1))] = 1.0
        else:
            belief = np.bincount(draw(hnp.arrays(np.int64, units, elements=ints(0, S - 1))), minlength=S) / units

        observations = history = None
        if not draw(observable_s):
            r, n = draw(orders), draw(dims)
            modes = 1 if identical_modes else S
            lags = draw(hnp.arrays(np.int64, (modes, r, n, n), elements=ints(-9, 9))) / (10.0 * max(r * n, 1))
            offsets = draw(hnp.arrays(np.int64, (modes, n), elements=ints(-20, 20))) / 10.0
            diag = draw(hnp.arrays(np.int64, (modes, n), elements=ints(1, 10))) / 10.0
            off = draw(hnp.arrays(np.int64, (modes, n, n), elements=ints(-5, 5))) / 10.0
            chol = np.tril(off, -1) + diag[:, :, None] * np.eye(n)
            covs = chol @ np.swapaxes(chol, 1, 2) + 0.05 * np.eye(n)
            covs = 0.5 * (covs + np.swapaxes(covs, 1, 2))
            if identical_modes:
                lags, offsets, covs = (np.repeat(x, S, axis=0) for x in (lags, offsets, covs))
            observations = ObservationModel(lags=lags, offsets=offsets, covs=covs)
            history = draw(hnp.arrays(np.int64, (r, n), elements=ints(-20, 20))) / 10.0

        return VarPomdp(
            states=tuple(f"s{i}" for i in range(S)),
            actions=tuple(f"a{i}" for i in range(A)),
            transitions=transitions,
            labels={name: masks[i] for i, name in enumerate(labels)},
            initial_belief=belief,
            observations=observations,
            initial_history=history,
            transitions_lower=transitions_lower,
            transitions_upper=transitions_upper,
            name="hypothesis",
        )

    return build()


def pctl_formulas(
    labels,
    *,
    max_depth: int = 1,
    bounded_only: bool = False,
    operators: Iterable[str] = PATH_OPERATORS,
    comparisons: Iterable[str] = _COMPARISONS,
    queries: bool = True,
    plain_query: bool = False,
    max_bound: int = 4,
    include_init: bool = False,
):
    """Strategy of top-level ``P`` properties over ``labels`` (names, or a VarPomdp: its label names).

    The result is a :class:`~pctl_varpomdp.logic.ast.ProbBound` (threshold a
    multiple of 0.05 in (0, 1)) or, when ``queries``, a ``Pmax=?``/``Pmin=?``
    :class:`~pctl_varpomdp.logic.ast.ProbQuery` (``P=?`` too when
    ``plain_query``; only valid on one-action models).  Path operands are
    propositional formulas of nesting depth <= ``max_depth`` over the labels,
    ``true``/``false`` (and ``"init"`` when ``include_init``).  Step bounds
    are ``<=k`` (0 <= k <= max_bound) or ``<k`` (1 <= k <= max_bound);
    ``bounded_only`` gives every operator but ``X`` a bound.
    """
    st, _ = _hypothesis()
    if hasattr(labels, "labels") and hasattr(labels, "states"):  # a model
        labels = sorted(labels.labels)
    names = list(dict.fromkeys(labels))
    if include_init and "init" not in names:
        names.append("init")
    if not names:
        raise PctlVarpomdpError("labels=(): pctl_formulas needs at least one label name")
    ops = tuple(operators)
    unknown = sorted(set(ops) - set(PATH_OPERATORS))
    if unknown or not ops:
        raise PctlVarpomdpError(f"operators={ops!r}: choose from {PATH_OPERATORS}")
    comps = tuple(comparisons)
    if set(comps) - set(_COMPARISONS):
        raise PctlVarpomdpError(f"comparisons={comps!r}: choose from {_COMPARISONS}")
    if max_depth < 0 or max_bound < 1:
        raise PctlVarpomdpError(f"max_depth={max_depth}, max_bound={max_bound}: need max_depth >= 0, max_bound >= 1")

    atom = st.one_of(st.sampled_from(names).map(ast.Label), st.booleans().map(ast.BoolLiteral))

    def state(depth):
        if depth == 0:
            return atom
        sub = state(depth - 1)
        return st.one_of(
            atom,
            sub.map(ast.Not),
            st.builds(ast.And, sub, sub),
            st.builds(ast.Or, sub, sub),
            st.builds(ast.Implies, sub, sub),
            st.builds(ast.Iff, sub, sub),
        )

    operand = state(max_depth)
    bound = st.one_of(
        st.integers(0, max_bound).map(lambda k: ast.StepBound(False, ast.Number(k))),
        st.integers(1, max_bound).map(lambda k: ast.StepBound(True, ast.Number(k))),
    )
    bound_or_none = bound if bounded_only else st.one_of(st.none(), bound)

    def path(op):
        if op == "X":
            return operand.map(ast.Next)
        if op in ("F", "G"):
            cls = ast.Eventually if op == "F" else ast.Globally
            return st.builds(cls, operand, bound_or_none)
        cls = {"U": ast.Until, "W": ast.WeakUntil, "R": ast.Release}[op]
        return st.builds(cls, operand, operand, bound_or_none)

    paths = st.sampled_from(ops).flatmap(path)
    threshold = st.integers(1, 19).map(lambda i: ast.Number(round(i * 0.05, 2)))
    tops = [st.builds(ast.ProbBound, st.sampled_from(comps), threshold, paths)]
    if queries:
        optima = ("max", "min", None) if plain_query else ("max", "min")
        tops.append(st.builds(ast.ProbQuery, st.sampled_from(optima), paths))
    return st.one_of(*tops)


# ---------------------------------------------------------------- assertions
def _names(names: Sequence[str], limit: int = 12) -> str:
    names = list(names)
    shown = ", ".join(names[:limit])
    if len(names) > limit:
        shown += f", ... ({len(names) - limit} more)"
    return "[" + shown + "]"


def _num(x: Any) -> str:
    return "n/a" if x is None else f"{x:.6g}"


def describe_result(result) -> str:
    """Multi-line summary of a CheckResult: verdict, bracket, confidence, quantity, partition."""
    quantity = {"max": "maximum over policies", "min": "minimum over policies"}.get(result.quantity, "value")
    lines = [
        f"formula:    {result.formula}",
        f"verdict:    {result.verdict if result.verdict is not None else 'none (query)'}",
        f"bracket:    [{_num(result.lower)}, {_num(result.upper)}] for the {quantity}"
        f" (estimate {_num(result.estimate)})",
        f"confidence: {_num(result.confidence)}",
    ]
    part = result.partition or {}
    lines.append(
        "partition:  " + "  ".join(f"{k}={_names(part.get(k, []))}" for k in ("yes", "no", "maybe"))
    )
    if result.eps_B is not None or result.error_bound is not None:
        lines.append(f"PBVI:       eps_B {_num(result.eps_B)}, error_bound {_num(result.error_bound)}")
    if result.method:
        lines.append(f"method:     {result.method}")
    lines.extend(f"note:       {note}" for note in (result.notes or ()))
    if result.error:
        lines.append(f"error:      {result.error}")
    return "\n".join(lines)


def _run_check(model, formula, check_kwargs):
    return check(model, formula, **check_kwargs)


def _text(formula) -> str:
    return formula if isinstance(formula, str) else str(formula)


def _assert_verdict(model, formula, wanted: str, check_kwargs):
    result = _run_check(model, formula, check_kwargs)
    if result.error:
        raise AssertionError(f"could not check {_text(formula)!r}: {result.error}\n" + describe_result(result))
    if result.verdict is None:
        raise AssertionError(
            f"{_text(formula)!r} is a query (=?), which has no verdict: assert_{wanted} needs a bound "
            "P<=p, P<p, P>=p or P>p; use assert_bracket_contains for queries\n" + describe_result(result)
        )
    if result.verdict != wanted:
        raise AssertionError(
            f"expected {_text(formula)!r} to be {wanted}, but the verdict is {result.verdict}\n"
            + describe_result(result)
        )
    return result


def assert_satisfied(model, formula, **check_kwargs):
    """Fail unless ``check(model, formula, **check_kwargs).verdict == "satisfied"``; returns the result.

    ``formula``: text or AST of a ``P`` bound.  An ``unknown`` verdict fails
    too (the bracket straddles the threshold): the message shows it.
    """
    return _assert_verdict(model, formula, "satisfied", check_kwargs)


def assert_violated(model, formula, **check_kwargs):
    """Fail unless the verdict is ``"violated"``; returns the CheckResult."""
    return _assert_verdict(model, formula, "violated", check_kwargs)


def assert_bracket_contains(model, formula, value: float, *, tol: float = 1e-6, **check_kwargs):
    """Fail unless ``lower - tol <= value <= upper + tol`` (tol relative to max(1, |value|)).

    Works for queries (``Pmax=?``) and bounds; the bracket is for the path
    formula as written (``quantity`` says max or min).  Returns the result.
    """
    result = _run_check(model, formula, check_kwargs)
    if result.error:
        raise AssertionError(f"could not check {_text(formula)!r}: {result.error}\n" + describe_result(result))
    slack = tol * max(1.0, abs(value))
    if not (result.lower - slack <= value <= result.upper + slack):
        raise AssertionError(
            f"expected the certified bracket of {_text(formula)!r} to contain {value:.6g}, "
            f"but it is [{_num(result.lower)}, {_num(result.upper)}]\n" + describe_result(result)
        )
    return result
