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


def test_random_observation_model_through_check_and_json(tmp_path):
    """A model with random (non-deterministic) observations and restricted actions, written as JSON
    and read back, checks through ``check`` to brackets containing the oracle's value."""
    import scipy.sparse as sp

    from pctl_varpomdp.model.io import save_model
    from pctl_varpomdp.model.varpomdp import DiscreteObservations, VarPomdp
    from tests.oracles.dpomdp_tree import random_pomdp

    T, O, en, b0, yes, no = random_pomdp(21, 5, 3, goal_action=True)
    S, A = T.shape[1], T.shape[0]
    T = T * en.T[:, :, None]             # disabled pairs: empty rows, as the model class wants
    model = VarPomdp(states=tuple(f"s{i}" for i in range(S)), actions=tuple(f"a{i}" for i in range(A)),
                     transitions=tuple(sp.csr_array(T[a]) for a in range(A)),
                     labels={"goal": yes, "trap": no}, initial_belief=b0, enabled=en,
                     observations=DiscreteObservations(tuple(f"z{i}" for i in range(O.shape[1])), O))
    save_model(model, tmp_path / "m.json")
    model = load_model(tmp_path / "m.json")
    for k in (2, 4):
        for optimum in ("max", "min"):
            exact = optimal_value(T.tolist(), O.tolist(), en.tolist(), b0.tolist(), yes.tolist(), no.tolist(), k,
                                  maximize=optimum == "max")
            r = check(model, f'P{optimum}=? [ !"trap" U<={k} "goal" ]')
            assert r.lower - 1e-9 <= exact <= r.upper + 1e-9


def test_rounded_rows_of_storms_own_file_are_normalised_with_a_note():
    """Storm's maze.drn stores 1/13 as 0.07692307692: Pmin = 0 and Pmax = 1 as Storm says, and the
    bounded bracket is widened to hold the file's value as written too (at least one row
    deviation), with a note."""
    model = load_model(HERE / "storm_maze.drn")
    r = check(model, 'Pmax=? [ F<=6 "goal" ]')
    assert any("normalised" in n for n in r.notes)
    assert r.upper - r.lower >= 3e-11
    assert check(model, 'Pmin=? [ F "goal" ]').lower == 0.0
