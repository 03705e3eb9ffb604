"""Fully observable ``F<=k`` for horizons far past value iteration's fixpoint (checking/observable.py,
docs/semantics.md "any horizon"): the until's value only grows with k, so the value at the fixpoint's
horizon and the unbounded value bracket every longer horizon; the bracket must not degrade with k."""

from pathlib import Path

import numpy as np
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


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("optimum", ["max", "min"])
@pytest.mark.parametrize("interval", [0.0, 0.05])
def test_past_the_fixpoint_the_bracket_lies_between_a_shorter_horizon_and_the_unbounded_value(
        random_mdp, seed, optimum, interval):
    """Random (interval) MDPs with end components: V_5000 <= V_k <= V_inf for k = 10^12, both optima."""
    m = random_mdp(np.random.default_rng(seed), 6, 2, interval=interval)
    far = check(m, f'P{optimum}=? [ F<=1000000000000 "l0" ]')
    short = check(m, f'P{optimum}=? [ F<=5000 "l0" ]')
    unbounded = check(m, f'P{optimum}=? [ F "l0" ]')
    assert far.upper - far.lower <= 1e-6
    assert far.upper >= short.lower and far.lower <= unbounded.upper
    # point models meet their fixpoint within the budget; robust iteration may not (then the
    # truncated bracket [budget-step value, not failed by then] applies, also sound for every k)
    said = ("past the fixpoint",) if interval == 0 else ("past the fixpoint", "beyond the value-iteration budget")
    assert any(s in note for note in far.notes for s in said)
