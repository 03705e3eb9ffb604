"""A property re-checked with its step bound set to every k of a list (``check --plot``).

:func:`horizon_sweep` returns a :class:`HorizonSweep` (one :class:`CheckResult` per k, each from its
own ``SeedSequence(seed).spawn`` child, so their Monte Carlo errors are independent);
:func:`pctl_varpomdp.plotting.plot_sweep` draws it.  :func:`check_file` is what ``check`` runs: every
property of a file, and the sweep when asked for.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from pctl_varpomdp.checking.checker import check, check_properties, property_streams, resolve_options
from pctl_varpomdp.checking.options import CheckOptions
from pctl_varpomdp.errors import CheckError, PctlVarpomdpError
from pctl_varpomdp.logic import ast, constant_values, parse, resolve, step_limit


@dataclass(frozen=True, eq=False)
class HorizonSweep:
    """``formula`` (top-level P bound or query, as given) checked at every step bound of ``horizons``
    (sorted, distinct); ``threshold`` of a bound (None for a query)."""

    formula: ast.ProbBound | ast.ProbQuery
    horizons: tuple[int, ...]
    results: tuple
    threshold: float | None

    @property
    def lower(self) -> np.ndarray:
        return np.array([r.lower for r in self.results], dtype=float)

    @property
    def upper(self) -> np.ndarray:
        return np.array([r.upper for r in self.results], dtype=float)

    @property
    def estimate(self) -> np.ndarray:
        return np.array([r.estimate for r in self.results], dtype=float)


def with_step_bound(formula, k: int):
    """The top-level P formula with its path formula's step bound replaced by ``<=k``.

    Works on unbounded operators too (they become bounded); ``X`` has no step
    bound and raises CheckError.
    """
    if not isinstance(formula, (ast.ProbBound, ast.ProbQuery)):
        raise CheckError(f"horizon sweep: {formula} is not a P[...] property")
    if isinstance(formula.path, ast.Next):
        raise CheckError(f"horizon sweep: {formula} uses X, which has no step bound to vary; "
                         "use U<=k, F<=k, G<=k, W<=k or R<=k")
    bound = ast.StepBound(False, ast.Number(int(k)))
    return dataclasses.replace(formula, path=dataclasses.replace(formula.path, bound=bound))


def horizon_sweep(model, formula, horizons: Sequence[int], *, options: CheckOptions | None = None,
                  constants: Mapping[str, Any] | None = None, **settings) -> HorizonSweep:
    """Check ``formula`` (text or AST) with step bound k for every k in ``horizons``; ``options`` and
    flat ``settings`` as for :func:`~pctl_varpomdp.checking.check`.  A k whose check fails raises
    CheckError (a sweep with a hole would plot a wrong curve)."""
    ks = [int(k) for k in horizons]
    if not ks or any(k < 0 for k in ks) or any(k != h for k, h in zip(ks, horizons)):
        raise CheckError(f"horizons={list(horizons)!r}: expected a non-empty list of integers >= 0")
    ks = sorted(set(ks))
    opts = resolve_options(options, settings)
    base = parse(formula) if isinstance(formula, str) else formula
    results = tuple(check(model, with_step_bound(base, k), options=opts, constants=constants, stream=s)
                    for k, s in zip(ks, property_streams(opts.seed, len(ks))))
    failed = [r for r in results if r.error]
    if failed:
        raise CheckError(f"horizon sweep: {failed[0].formula}: {failed[0].error}")
    threshold = None
    if isinstance(base, ast.ProbBound):
        threshold = float(resolve(base, dict(constants or {})).threshold.value)
    return HorizonSweep(base, tuple(ks), results, threshold)


def first_bounded(pfile: ast.PropertyFile, constants: Mapping[str, Any] | None = None):
    """``(formula, K)``: the file's first P operator with a bounded path formula (constants resolved)
    and its step bound; CheckError when there is none."""
    values = constant_values(pfile, constants)
    for prop in pfile.properties:
        if isinstance(prop.formula, (ast.ProbBound, ast.ProbQuery)):
            try:
                resolved = resolve(prop.formula, values)
            except PctlVarpomdpError:
                continue
            k = step_limit(getattr(resolved.path, "bound", None))
            if k is not None:
                return resolved, k
    raise CheckError("horizon sweep: no P operator with a bounded path formula (e.g. F<=10) among the properties")


@dataclass(frozen=True, eq=False)
class CheckedFile:
    """Every property's result, and the horizon sweep of ``check --plot`` when asked for."""

    results: list
    sweep: HorizonSweep | None = None


def check_file(model, pfile: ast.PropertyFile, *, options: CheckOptions | None = None,
               constants: Mapping[str, Any] | None = None, sweep: bool = False) -> CheckedFile:
    """:func:`~pctl_varpomdp.checking.check_properties` on ``pfile``, and with ``sweep`` the first bounded
    P operator (step bound K) re-checked at k = 0, 1, ..., max(K, 1); a file without one fails before
    any check runs."""
    target = first_bounded(pfile, constants) if sweep else None
    results = check_properties(model, pfile, options=options, constants=constants)
    return CheckedFile(results, None if target is None else _sweep_to(model, *target, options))


def sweep_first_bounded(model, pfile: ast.PropertyFile, *, options: CheckOptions | None = None,
                        constants: Mapping[str, Any] | None = None) -> HorizonSweep:
    """The sweep ``check --plot`` draws: the file's first bounded P operator (step bound K) at
    k = 0, 1, ..., max(K, 1)."""
    return _sweep_to(model, *first_bounded(pfile, constants), options)


def _sweep_to(model, formula, k: int, options) -> HorizonSweep:
    return horizon_sweep(model, formula, list(range(0, max(k, 1) + 1)), options=options)
