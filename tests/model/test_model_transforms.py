"""Model transforms: one-action restriction and point model keep every other field."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest
import scipy.sparse as sp

from pctl_varpomdp.errors import PctlVarpomdpError
from pctl_varpomdp.model import ObservationModel, VarPomdp, point_model, restrict


def _interval_model() -> VarPomdp:
    p = [np.array([[0.5, 0.5], [0.0, 1.0]]), np.array([[0.9, 0.1], [0.2, 0.8]])]
    lo = [np.clip(m - 0.05, 0, 1) for m in p]
    hi = [np.clip(m + 0.05, 0, 1) for m in p]
    obs = ObservationModel(lags=np.array([[[[0.3]]], [[[-0.2]]]]), offsets=np.array([[0.0], [2.0]]),
                           covs=np.ones((2, 1, 1)))
    return VarPomdp(states=("u", "v"), actions=("stay", "go"), transitions=tuple(map(sp.csr_array, p)),
                    labels={"goal": np.array([False, True])}, initial_belief=np.array([0.25, 0.75]),
                    observations=obs, initial_history=np.array([[1.5]]),
                    transitions_lower=tuple(map(sp.csr_array, lo)), transitions_upper=tuple(map(sp.csr_array, hi)),
                    name="m", delta=0.05, metadata={"source": "test"})


CHANGED_BY_RESTRICT = {"actions", "transitions", "transitions_lower", "transitions_upper", "name", "enabled"}
CHANGED_BY_POINT = {"transitions_lower", "transitions_upper", "delta", "name"}


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, tuple) and a and sp.issparse(a[0]):
        return len(a) == len(b) and all(np.array_equal(x.toarray(), y.toarray()) for x, y in zip(a, b))
    return a is b or a == b


@pytest.mark.parametrize("action", [1, "go"])
def test_restrict_keeps_only_that_action(action):
    model = _interval_model()
    r = restrict(model, action)
    assert r.actions == ("go",) and r.name == "m|go"
    for got, want in ((r.transitions, model.transitions), (r.transitions_lower, model.transitions_lower),
                      (r.transitions_upper, model.transitions_upper)):
        assert len(got) == 1 and np.array_equal(got[0].toarray(), want[1].toarray())
    for f in fields(VarPomdp):
        if f.name not in CHANGED_BY_RESTRICT:
            assert _same(getattr(r, f.name), getattr(model, f.name)), f.name


def test_point_model_drops_the_intervals_only():
    model = _interval_model()
    p = point_model(model)
    assert not p.is_interval and p.delta is None and p.name == "m|point"
    for f in fields(VarPomdp):
        if f.name not in CHANGED_BY_POINT:
            assert _same(getattr(p, f.name), getattr(model, f.name)), f.name


@pytest.mark.parametrize("action, fragment", [("fly", "no action 'fly'"), (2, "out of range 0..1")])
def test_restrict_rejects_unknown_actions(action, fragment):
    with pytest.raises(PctlVarpomdpError, match=fragment):
        restrict(_interval_model(), action)
