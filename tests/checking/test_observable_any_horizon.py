"""Fully observable ``F<=k`` for horizons far past value iteration's fixpoint (checking/observable.py,
docs/semantics.md "any horizon"): the until's value only grows with k, so the value at the fixpoint's
horizon and the unbounded value bracket every longer horizon; the bracket must not degrade with k."""

from pathlib import Path

import pytest

from pctl_varpomdp.checking import check
from pctl_varpomdp.model.io import load_model

DIE = Path(__file__).resolve().parents[1] / "model" / "storm" / "die.drn"


@pytest.mark.parametrize("k", [10**14, 10**16])
@pytest.mark.parametrize("formula, exact", [('P=? [ F<={k} "six" ]', 1 / 6),
                                            ('P=? [ G<={k} !"six" ]', 5 / 6),
                                            ('P=? [ true U<={k} "six" ]', 1 / 6)])
def test_huge_horizon_brackets_the_die_value_tightly(k, formula, exact):
    res = check(load_model(DIE), formula.format(k=k))
    assert res.lower <= exact <= res.upper
    assert res.upper - res.lower <= 1e-9
    assert any("past the fixpoint" in note for note in res.notes)


def test_bracket_is_independent_of_the_horizon_past_the_fixpoint():
    model = load_model(DIE)
    got = {(r.lower, r.upper, r.notes[0].replace(str(k), "k")) for k in (10**7, 10**12, 10**18)
           for r in [check(model, f'P=? [ F<={k} "six" ]')]}
    assert len(got) == 1
