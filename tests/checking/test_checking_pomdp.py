"""check() on partially observable models: exact sides, the planner's bracket, dualities, determinism."""

from __future__ import annotations

import json

from pathlib import Path

import numpy as np
import pytest

from pctl_varpomdp.checking import blind, check, mdp, partition
from pctl_varpomdp.model.io import load_model
from pctl_varpomdp.report import render_json

SPECS = Path(__file__).resolve().parents[2] / "specs"
FAST = dict(episodes=2000, belief_points=24, samples=100)


@pytest.fixture(scope="module")
def pomdp():
    return load_model(SPECS / "paper-example.json")


def test_exact_bounds_on_the_pomdp_whatever_the_observations(pomdp):
    part = partition.until_partition(pomdp, np.ones(3, bool), pomdp.labels["Fail"], 4, maximize=True)
    assert part.no.sum() == 0  # POMDPs only use the Prob0 that holds for every policy
    q = mdp.bounded_until_q(pomdp, part, 4, maximize=True)
    assert (pomdp.initial_belief @ q.T).max() == pytest.approx(0.6839)
    assert blind.best_blind_sequence(pomdp, part, 4, maximize=True).value == pytest.approx(0.649)


def test_paper_example_is_violated_with_certified_bracket(pomdp):
    r = check(pomdp, 'P<=0.5 [ true U<=4 "Fail" ]', **FAST)
    assert r.verdict == "violated" and r.quantity == "max" and r.horizon == 4
    assert 0.649 - 1e-12 <= r.lower <= r.estimate <= r.upper <= 0.6839 + 1e-12
    assert r.confidence == 1.0  # decided by the exact blind lower bound
    assert r.details["blind_actions"] == ["a2", "a1", "a1", "a1"]
    m = check(pomdp, 'Pmin=? [ F<=4 "Fail" ]', **FAST)
    assert 0.3439 - 1e-12 <= m.lower <= m.upper <= 0.402175 + 1e-12 and m.quantity == "min"


def test_globally_bracket_is_the_flipped_eventually_bracket(pomdp):
    g = check(pomdp, 'Pmax=? [ G<=4 !"Fail" ]', **FAST)
    f = check(pomdp, 'Pmin=? [ F<=4 "Fail" ]', **FAST)
    assert g.quantity == "max"
    assert g.lower == pytest.approx(1 - f.upper) and g.upper == pytest.approx(1 - f.lower)
    assert g.details["computed_as"].startswith("1 - Pmin=?")


def test_same_seed_gives_identical_json_and_mixed_file(pomdp):
    from pctl_varpomdp.checking import check_properties
    from pctl_varpomdp.logic import parse_properties
    pf = parse_properties('"x": Pmax=? [ F<=3 "Fail" ]; "y": P<=0.5 [ F<=3 "Fail" ] | "Fail"; '
                          '"z": Pmax=? [ X P<=0.2 [ X "Fail" ] ]; "w": Pmax=? [ X "Fail" ];')
    a, b = (json.loads(render_json("m", check_properties(pomdp, pf, seed=7, **FAST))) for _ in range(2))
    for doc in (a, b):
        for entry in doc["properties"]:
            assert entry.pop("seconds") >= 0.0  # the one key that differs between runs
    assert a == b
    res = check_properties(pomdp, pf, seed=7, **FAST)
    assert res[2].error and "nested" in res[2].error  # nested P rejected on a POMDP, others still checked
    # y's left disjunct is P<=0.5 [ F<=3 "Fail" ] at s0 ("Fail" is false there).  The open-loop sequence
    # a2, a1, a1 already reaches Fail (absorbing) with probability > 0.5, computed here by hand from the
    # matrices, so every sound checker must report y violated, decided by exact bounds.
    b = np.eye(3)[0]
    for a in (1, 0, 0):
        b = b @ pomdp.transition_tensor[a]
    assert b[2] == pytest.approx(0.534) and b[2] > 0.5
    assert res[0].error is None and res[0].lower >= b[2] - 1e-12
    assert res[1].verdict == "violated" and res[1].confidence == 1.0
    assert res[3].estimate == pytest.approx(0.2)


def test_mdp_and_pomdp_agree_on_exact_structure(paper_mdp, paper_pomdp):
    """The same transitions without observations: the POMDP bracket contains the blind value, MDP is its top."""
    obs = paper_pomdp
    mdp_r = check(paper_mdp, 'Pmax=? [ F<=3 "Fail" ]')
    pomdp_r = check(obs, 'Pmax=? [ F<=3 "Fail" ]', **FAST)
    assert pomdp_r.upper <= mdp_r.upper + 1e-12
    assert pomdp_r.lower >= pomdp_r.details["blind_value"] - 1e-12
