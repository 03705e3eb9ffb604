"""Properties of discrete-POMDP brackets through the public ``check`` (ported from the tests of the
earlier PBVI engine): the brute-force oracle on 3-observation models, exact qualitative cases,
end components that need deflation, and models whose observations would not fix the actions."""

import numpy as np
import pytest

from pctl_varpomdp import check
from pctl_varpomdp.errors import PctlVarpomdpError
from tests.checking.pomdp_models import discrete_pomdp
from tests.oracles.dpomdp_tree import optimal_value, random_pomdp


def _check(model, optimum, bound="", seconds=5.0):
    return check(model, f'P{optimum}=? [ !"bad" U{bound} "goal" ]', time_limit=seconds)


def test_three_observation_models_contain_the_oracle_and_are_narrow():
    """8 states, 3 actions, 3 observations, horizon 5 (a belief tree of up to 9^4 leaves): the bracket
    holds the exact value and is at most 0.02 wide on average.  The search converges in about 4 s
    each; the 20 s limit only guards a loaded machine (a 1 s limit made the width depend on the load)."""
    widths = []
    for seed in range(2):
        T, O, en, b0, yes, no = random_pomdp(200 + seed, 8, 3)
        model = discrete_pomdp(T, O, en, b0, yes, no)
        for optimum in ("max", "min"):
            r = _check(model, optimum, "<=5", seconds=20.0)
            exact = optimal_value(T.tolist(), O.tolist(), en.tolist(), b0.tolist(), yes.tolist(), no.tolist(),
                                  5, optimum == "max")
            assert r.lower - 1e-9 <= exact <= r.upper + 1e-9
            widths.append(r.upper - r.lower)
    assert np.mean(widths) <= 0.02


def test_min_on_a_small_model_is_exact():
    T, O, en, b0, yes, no = random_pomdp(7, 4, 2)
    r = _check(discrete_pomdp(T, O, en, b0, yes, no), "min", "<=3")
    exact = optimal_value(T.tolist(), O.tolist(), en.tolist(), b0.tolist(), yes.tolist(), no.tolist(), 3, False)
    assert abs(r.lower - exact) < 1e-9 and abs(r.upper - exact) < 1e-9


def test_end_component_needs_deflation():
    """A state with a self-loop action and a 0.5 exit: iteration from above alone would stay at 1."""
    T = np.zeros((2, 3, 3))
    T[0, 0, 0] = 1.0                      # stay
    T[1, 0, 1] = T[1, 0, 2] = 0.5         # exit: half to yes, half to no
    T[:, 1, 1] = T[:, 2, 2] = 1.0
    r = _check(discrete_pomdp(T, np.ones((3, 1)), np.ones((3, 2), bool), np.array([1.0, 0, 0]),
                      [False, True, False], [False, False, True]), "max")
    assert r.lower == pytest.approx(0.5, abs=1e-9) and r.upper == pytest.approx(0.5, abs=1e-9)


def test_qualitative_cases_are_exact():
    """Unobservable chain: 'stay' keeps away from yes surely, 'go' reaches it almost surely although no
    finite horizon reaches it surely (geometric)."""
    T = np.zeros((2, 3, 3))
    T[0] = np.eye(3)
    T[1, 0] = [0.5, 0.5, 0.0]
    T[1, 1] = [0.0, 0.5, 0.5]
    T[1, 2] = [0.0, 0.0, 1.0]
    O = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    model = discrete_pomdp(T, O, np.ones((3, 2), bool), np.array([1.0, 0, 0]), [False, False, True], [False] * 3)
    r_max, r_min = _check(model, "max"), _check(model, "min")
    assert r_max.lower >= 1.0 - 1e-9 and r_max.upper <= 1.0
    assert r_min.lower >= 0.0 and r_min.upper <= 1e-9


def test_almost_sure_needs_the_state_not_only_the_support():
    """Support {0, 1} loops on itself and reaches yes from state 0 only: the value is 0.5, not 1."""
    T = np.zeros((1, 3, 3))
    T[0, 0] = [0.5, 0.0, 0.5]
    T[0, 1] = [0.0, 1.0, 0.0]
    T[0, 2] = [0.0, 0.0, 1.0]
    O = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    r = _check(discrete_pomdp(T, O, np.ones((3, 1), bool), np.array([0.5, 0.5, 0.0]), [False, False, True], [False] * 3),
               "max")
    assert r.lower - 1e-9 <= 0.5 <= r.upper + 1e-9
    assert r.upper - r.lower < 1e-6


def test_observation_must_fix_actions():
    """Two states with one observation but different enabled actions: refused with one message."""
    T, O, en, b0, yes, no = random_pomdp(3, 4, 2, sparse_obs=False)
    en = en.copy()
    en[0] = [True, False]
    en[1] = [True, True]
    with pytest.raises((PctlVarpomdpError, ValueError), match="enable"):
        _check(discrete_pomdp(T, O, en, b0, yes, no), "max", "<=3")
