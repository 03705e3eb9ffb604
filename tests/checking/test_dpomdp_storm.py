"""Discrete POMDPs written by others (Storm's examples, Storm-exported DRN): our certified brackets
contain Storm's values (unbounded) and a brute-force oracle's exact values (step-bounded)."""

import json
from pathlib import Path

import numpy as np
import pytest

from pctl_varpomdp.checking import check
from pctl_varpomdp.model.io import load_model
from tests.oracles.dpomdp_tree import optimal_value

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent / "storm_pomdp"
REFERENCE = json.loads((HERE / "reference.json").read_text())
CASES = [(entry["file"], p) for entry in REFERENCE.values() for p in entry["properties"]]


@pytest.mark.parametrize("path,prop", CASES, ids=[f"{Path(f).stem}:{p['formula']}" for f, p in CASES])
def test_unbounded_bracket_meets_storm(path, prop):
    r = check(load_model(ROOT / path), prop["formula"])
    # both are sound brackets of the same value, so they must overlap
    assert r.lower <= prop["storm_upper"] + 1e-9 and prop["storm_lower"] - 1e-9 <= r.upper
    assert r.upper - r.lower <= 0.02
    assert r.method == "discrete-pomdp-bounds"


@pytest.mark.parametrize("path,left,k", [("tests/model/storm/maze_2.drn", "bad", 4),
                                         ("tests/model/storm/3x3grid.drn", None, 4),
                                         ("tests/checking/storm_pomdp/maze_concise.drn", "bad", 3)])
def test_step_bounded_contains_oracle(path, left, k):
    model = load_model(ROOT / path)
    until = f'!"{left}" U<={k} "goal"' if left else f'F<={k} "goal"'
    yes = model.label_mask("goal")
    no = model.label_mask(left) & ~yes if left else np.zeros(model.num_states, bool)
    arrays = (model.transition_tensor.tolist(), model.observations.matrix.tolist(), model.enabled.tolist(),
              model.initial_belief.tolist(), yes.tolist(), no.tolist())
    for optimum in ("max", "min"):
        exact = optimal_value(*arrays, k, maximize=optimum == "max")
        r = check(model, f"P{optimum}=? [ {until} ]")
        assert r.lower - 1e-9 <= exact <= r.upper + 1e-9


def test_step_bounded_widths_on_storm_models():
    """Step-bounded Pmax / Pmin on the three Storm models at horizons 8 and 12: on average at
    most 0.02 wide (most are exact: the reachable belief tree fits the point budget)."""
    widths = []
    for path, until in [("tests/model/storm/maze_2.drn", '!"bad" U<={k} "goal"'),
                        ("tests/model/storm/3x3grid.drn", 'F<={k} "goal"'),
                        ("tests/checking/storm_pomdp/maze_concise.drn", '!"bad" U<={k} "goal"')]:
        model = load_model(ROOT / path)
        for k in (8, 12):
            for optimum in ("max", "min"):
                r = check(model, f"P{optimum}=? [ {until.format(k=k)} ]")
                widths.append(r.upper - r.lower)
    assert np.mean(widths) <= 0.02
