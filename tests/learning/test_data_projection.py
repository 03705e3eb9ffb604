"""Projected intervals at m x the recorded counts, and the smallest multiple that decides a verdict."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp

from pctl_varpomdp.checking import check
from pctl_varpomdp.checking.data_needed import NOT_A_GUARANTEE, project_data_needed
from pctl_varpomdp.errors import DataError
from pctl_varpomdp.model.counts import recorded_counts, scaled_model, with_counts
from pctl_varpomdp.model.intervals import estimate_transitions
from pctl_varpomdp.model.transforms import point_model, restrict
from pctl_varpomdp.model.varpomdp import VarPomdp

COUNTS = np.array([[[40, 3, 1], [5, 30, 2], [0, 0, 20]],
                   [[30, 8, 2], [2, 25, 6], [0, 0, 15]]])


def _learned(counts=COUNTS) -> VarPomdp:
    """A fully observable learned-style model: 3 modes, 2 actions, mode 2 labelled goal."""
    template = VarPomdp(states=("m0", "m1", "m2"), actions=("a", "b"),
                        transitions=tuple(sp.csr_array(np.eye(3)) for _ in range(2)),
                        labels={"goal": np.array([False, False, True])}, initial_belief=np.array([1.0, 0, 0]),
                        name="learned", delta=0.05, metadata={"interval_bound": "beta-binomial"})
    return with_counts(template, counts, max_samples=int(counts.sum()))


def test_scaled_model_is_the_estimate_from_m_times_the_counts():
    model = _learned()
    np.testing.assert_array_equal(recorded_counts(model), COUNTS)
    big = scaled_model(model, 10)
    est = estimate_transitions(COUNTS * 10, 0.05, max_samples=int(COUNTS.sum()) * 10)
    np.testing.assert_allclose(np.stack([m.toarray() for m in big.transitions_lower]), est.lower)
    np.testing.assert_allclose(np.stack([m.toarray() for m in big.transitions_upper]), est.upper)
    np.testing.assert_allclose(big.transition_tensor, model.transition_tensor)   # same frequencies
    assert big.metadata["counted_transitions"] == 10 * int(COUNTS.sum())
    # a one-action restriction keeps the counts of its own action
    np.testing.assert_array_equal(recorded_counts(restrict(model, "b")), COUNTS[1:])
    with pytest.raises(DataError, match="positive integer"):
        scaled_model(model, 0)


def test_recorded_counts_are_validated():
    model = _learned()
    bad = replace(model, metadata={"transition_counts": {"a": [[1, 2], [3, 4]], "b": []}})
    with pytest.raises(DataError, match=r"transition_counts\.a: shape"):
        recorded_counts(bad)
    neg = replace(model, metadata={"transition_counts": {"a": (-COUNTS[0]).tolist(), "b": COUNTS[1].tolist()}})
    with pytest.raises(DataError, match="non-negative integers"):
        recorded_counts(neg)
    with pytest.raises(DataError, match="no metadata.transition_counts"):
        project_data_needed(replace(model, metadata={}), lambda m: (None, 0, 1))


def _decide(formula):
    def run(model):
        r = check(model, formula)
        return r.verdict, r.lower, r.upper
    return run


def test_data_needed_is_the_first_multiple_whose_exact_bracket_decides():
    model = _learned()
    point = check(point_model(model), 'Pmax=? [ F<=5 "goal" ]').lower
    threshold = round(point + 0.2, 3)   # decided at 20x (upper 0.550 there, 0.616 at 10x)
    formula = f'P<={threshold} [ F<=5 "goal" ]'
    assert check(model, formula).verdict == "unknown"
    proj = project_data_needed(model, _decide(formula))
    assert proj.multiple == 20
    # brute force over the whole ladder: the bisection found the smallest deciding multiple
    verdicts = {m: check(scaled_model(model, m), formula).verdict for m in (2, 5, 10, 20, 50, 100)}
    assert min(m for m, v in verdicts.items() if v == "satisfied") == proj.multiple
    for m, verdict, lo, hi in proj.steps:
        assert verdicts[m] == verdict
    assert len(proj.steps) <= 4 and [s[0] for s in proj.steps] == sorted(s[0] for s in proj.steps)
    assert NOT_A_GUARANTEE in proj.note
    details = proj.details()
    assert details["data_needed"] == proj.multiple and proj.multiple in [s["multiple"] for s in details["data_needed_projection"]]


def test_no_multiple_up_to_100_gives_null_and_a_note():
    model = _learned()
    point = check(point_model(model), 'Pmax=? [ F<=5 "goal" ]').lower
    formula = f'P<={point + 1e-4:.6f} [ F<=5 "goal" ]'   # decided only in the limit of far more data
    proj = project_data_needed(model, _decide(formula), limit_model=point_model(model))
    assert proj.multiple is None and [s[0] for s in proj.steps] == [100]    # undecided at the top: done
    assert "not decided by 100x" in proj.note and "still more data might" in proj.note
    assert proj.details()["data_needed"] is None
