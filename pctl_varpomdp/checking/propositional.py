"""Sat sets of state formulas without ``P`` operators (docs/semantics.md#pctl-on-a-var-pomdp).

``sat(model, formula)`` returns a boolean (S,) mask.  A ``P`` operator inside
the formula is delegated to ``nested`` (a callable ``ProbBound -> (S,) mask``)
when the caller can evaluate it per state (fully observable models); without
it a nested ``P`` is a :class:`CheckError`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from pctl_varpomdp.errors import CheckError
from pctl_varpomdp.logic import ast

NestedEvaluator = Callable[[ast.ProbBound], np.ndarray]


def known_labels(model) -> list[str]:
    """Label names a formula may use on ``model`` (``"init"`` is always there)."""
    return sorted(set(model.labels) | {"init"})


def label_mask(model, name: str) -> np.ndarray:
    """Mask of one label; unknown labels raise CheckError listing the known ones."""
    if name != "init" and name not in model.labels:
        raise CheckError(
            f"unknown label \"{name}\": the model defines "
            + ", ".join(f'"{l}"' for l in known_labels(model))
        )
    return np.asarray(model.label_mask(name), dtype=bool)


def contains_probability(formula) -> bool:
    """True when a ``P`` operator occurs anywhere in the state formula."""
    if isinstance(formula, (ast.ProbBound, ast.ProbQuery)):
        return True
    if isinstance(formula, ast.Not):
        return contains_probability(formula.operand)
    if isinstance(formula, (ast.And, ast.Or, ast.Implies, ast.Iff)):
        return contains_probability(formula.left) or contains_probability(formula.right)
    return False


def sat(model, formula, *, nested: NestedEvaluator | None = None) -> np.ndarray:
    """Boolean (S,) mask of the states satisfying ``formula``."""
    S = model.num_states
    if isinstance(formula, ast.BoolLiteral):
        return np.full(S, bool(formula.value))
    if isinstance(formula, ast.Label):
        return label_mask(model, formula.name).copy()
    if isinstance(formula, ast.Not):
        return ~sat(model, formula.operand, nested=nested)
    if isinstance(formula, (ast.And, ast.Or, ast.Implies, ast.Iff)):
        left = sat(model, formula.left, nested=nested)
        right = sat(model, formula.right, nested=nested)
        if isinstance(formula, ast.And):
            return left & right
        if isinstance(formula, ast.Or):
            return left | right
        if isinstance(formula, ast.Implies):
            return ~left | right
        return left == right
    if isinstance(formula, ast.ProbBound):
        if nested is None:
            raise CheckError(
                f"nested P operator {formula} cannot be evaluated per state here: "
                "on partially observable models P may only appear at the top level"
            )
        return np.asarray(nested(formula), dtype=bool)
    if isinstance(formula, ast.ProbQuery):
        raise CheckError(f"a query {formula} can only appear at the top level of a property, not inside a formula")
    raise CheckError(f"not a state formula: {formula!r}")
