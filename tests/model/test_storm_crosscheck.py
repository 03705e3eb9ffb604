"""PRISM benchmark models exported to DRN by Storm: our values equal Storm's exact ones to 1e-9.

The fixtures and Storm's exact (rational) reference values come from
``benchmarks/storm_crosscheck.py``; these tests need no stormpy.  The same models also
round-trip through ``save_model`` (DRN and JSON) with unchanged values.
"""

from __future__ import annotations

import dataclasses
import json
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from pctl_varpomdp import check
from pctl_varpomdp.model.io import load_model, save_model

HERE = Path(__file__).with_name("storm")
REFERENCE = json.loads((HERE / "reference.json").read_text())
CASES = [(name, p["formula"], Fraction(p["storm_exact"])) for name, entry in REFERENCE.items()
         for p in entry["properties"]]


def _model(name: str):
    model = load_model(HERE / f"{name}.drn")
    # POMDP references are Storm's values of the underlying MDP
    return dataclasses.replace(model, observations=None) if model.is_discrete_pomdp else model


def test_fixtures_are_what_the_reference_describes():
    assert len(REFERENCE) >= 8 and len(CASES) >= 20
    for name, entry in REFERENCE.items():
        model = load_model(HERE / f"{name}.drn")
        assert model.num_states == entry["states"]
        assert model.num_transitions == entry["transitions"]
        assert model.is_discrete_pomdp == (entry["type"] == "POMDP")


@pytest.mark.parametrize("name,formula,exact", CASES, ids=[f"{c[0]}:{c[1]}" for c in CASES])
def test_matches_storm_exact_value(name, formula, exact):
    res = check(_model(name), formula)
    assert res.error is None
    # the bracket (rounded outward, never collapsed to a point) holds Storm's exact value: the model's
    # float entries differ from Storm's rationals by an ulp, hence the 1e-12
    assert res.lower <= res.estimate <= res.upper and res.upper - res.lower <= 1e-9
    assert res.lower - 1e-12 <= float(exact) <= res.upper + 1e-12, (res.lower, res.upper, exact)


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_round_trip_keeps_the_model(tmp_path, name):
    model = load_model(HERE / f"{name}.drn")
    for suffix in (".drn", ".json"):
        save_model(model, tmp_path / f"m{suffix}")
        back = load_model(tmp_path / f"m{suffix}")
        assert back.actions == model.actions and np.array_equal(back.enabled, model.enabled)
        for t, u in zip(model.transitions, back.transitions):
            assert (t != u).nnz == 0
        assert {k: v.tolist() for k, v in back.labels.items()} == {k: v.tolist() for k, v in model.labels.items()}
        if model.is_discrete_pomdp:
            assert np.array_equal(back.observations.observation_of, model.observations.observation_of)
    formula = REFERENCE[name]["properties"][0]["formula"]
    view = dataclasses.replace(back, observations=None) if back.is_discrete_pomdp else back
    assert check(view, formula).estimate == check(_model(name), formula).estimate
