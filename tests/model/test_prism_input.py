"""PRISM models through Storm (the ``[storm]`` extra; docs/model-format.md#prism).

The oracle is Storm itself: the converted model must equal the DRN file Storm exports for the same
program, read by this project's DRN reader (two independent paths from Storm's sparse model).
Tests needing stormpy skip without it; the tests of the missing-stormpy message do not need it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from pctl_varpomdp.errors import ModelError
from pctl_varpomdp.model.io import load_model
from pctl_varpomdp.model.prism import INSTALL_HINT

HERE = Path(__file__).resolve().parent / "prism"
CASES = [("walk.prism", {"N": 4}, None), ("walk.prism", {"N": 7}, None), ("coin.prism", None, None),
         ("guess.prism", None, (HERE / "guess.props").read_text())]


def _tensor(model):
    """{action name: dense (S, S)} of a point model."""
    return {a: m.toarray() for a, m in zip(model.actions, model.transitions)}


@pytest.mark.parametrize("name, constants, props", CASES)
def test_conversion_equals_storms_drn_export(tmp_path, name, constants, props):
    stormpy = pytest.importorskip("stormpy")
    import stormpy.pomdp

    from pctl_varpomdp.model import prism

    ours = load_model(HERE / name, constants=constants, properties=props)
    program = prism.instantiate(prism.parse_program(HERE / name), constants, name)
    options = stormpy.BuilderOptions(list(prism.storm_properties(program, props)) if props else None)
    options.set_build_all_labels()
    options.set_build_choice_labels()
    sparse = stormpy.build_model(program, options=options)
    if ours.observations is not None:
        sparse = stormpy.pomdp.make_canonic(sparse)
    drn = tmp_path / "export.drn"
    stormpy.io.export_to_drn(sparse, str(drn))
    theirs = load_model(drn)
    assert ours.states == theirs.states
    # the DRN export leaves out labels of no state (Storm's "deadlock" here)
    assert set(theirs.labels) == {label for label, mask in ours.labels.items() if mask.any()}
    for label, mask in theirs.labels.items():
        np.testing.assert_array_equal(ours.labels[label], mask, err_msg=label)
    np.testing.assert_array_equal(ours.initial_belief, theirs.initial_belief)
    t_ours, t_theirs = _tensor(ours), _tensor(theirs)
    assert set(t_ours) == set(t_theirs)
    for a in t_ours:  # DRN holds 6 significant digits, renormalised
        np.testing.assert_allclose(t_ours[a], t_theirs[a], atol=1e-6, err_msg=a)
    np.testing.assert_array_equal(ours.enabled, theirs.enabled)
    if ours.observations is None:
        assert theirs.observations is None
    else:
        assert ours.observations.names == theirs.observations.names
        np.testing.assert_array_equal(ours.observations.probs.toarray(), theirs.observations.probs.toarray())


def test_values_agree_with_storm_model_checking():
    """Pmax of reaching the goal in the walk: Storm's sparse engine vs this project's check."""
    stormpy = pytest.importorskip("stormpy")
    from pctl_varpomdp.checking import check

    program = stormpy.parse_prism_program(str(HERE / "walk.prism"))
    program = stormpy.instantiate_constants(program, {"N": 5})[0]
    for text in ('Pmax=? [ F<=6 "goal" ]', 'Pmin=? [ !"fail" U "goal" ]'):
        prop = stormpy.parse_properties(text, program)[0]
        sparse = stormpy.build_model(program, prop)
        expected = stormpy.model_checking(sparse, prop).get_value(sparse.initial_states[0])
        result = check(load_model(HERE / "walk.prism", constants={"N": 5}), text)
        assert result.lower - 1e-9 <= expected <= result.upper + 1e-9


def test_cli_checks_prism_with_constants_and_expression_atoms(run_cli):
    pytest.importorskip("stormpy")
    out = run_cli("check", HERE / "walk.prism", 'Pmax=? [ F<=1 "goal" ]', "--const", "N=2", "--json")
    assert out.returncode == 0, out.stderr
    (prop,) = json.loads(out.stdout)["properties"]
    assert prop["lower"] == pytest.approx(0.8) and prop["upper"] == pytest.approx(0.8)  # one slippery step
    out = run_cli("check", HERE / "guess.prism", HERE / "guess.props")
    assert out.returncode == 0, out.stderr
    assert '"(correct = 1)"' in out.stdout and "win_max" in out.stdout and "[0.6, 0.6]" in out.stdout


@pytest.mark.parametrize("args, words", [
    ((HERE / "broken.prism", 'Pmax=? [ F "goal" ]'), ["Parsing error at 6:1", 'expecting ";"']),
    ((HERE / "walk.prism", 'Pmax=? [ F "goal" ]'), ["undefined constants N", "--const N="]),
    ((HERE / "walk.prism", 'Pmax=? [ F "goal" ]', "--const", "N=x"), ["constant N", "'x'"]),
    ((HERE / "walk.prism", 'Pmax=? [ F y=1 ]', "--const", "N=3"), ["'y'", "Storm cannot parse the properties"]),
])
def test_bad_prism_input_is_one_message_and_exit_2(run_cli, args, words):
    pytest.importorskip("stormpy")
    out = run_cli("check", *args)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stdout == "" and "ERROR (" not in out.stderr  # Storm's own log lines are not shown
    for word in words:
        assert word in out.stderr


def test_constants_are_for_prism_models_only():
    with pytest.raises(ModelError, match="PRISM models"):
        load_model(Path(__file__).resolve().parents[2] / "specs" / "paper-example.json", constants={"N": 1})


def test_without_stormpy_the_message_says_how_to_install(run_cli, monkeypatch):
    monkeypatch.setitem(sys.modules, "stormpy", None)  # makes `import stormpy` raise ImportError
    with pytest.raises(ModelError) as err:
        load_model(HERE / "coin.prism")
    assert INSTALL_HINT in str(err.value) and "pip install 'pctl_varpomdp[storm]'" in str(err.value)
    out = run_cli("check", HERE / "coin.prism", 'P=? [ F "two_heads" ]', without=("stormpy",), timeout=120)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.count("pip install 'pctl_varpomdp[storm]'") == 1


def test_expression_atoms_become_quoted_labels_of_the_built_model():
    """Storm names an expression label by its print; the nested one is quoted whole, not its parts."""
    pytest.importorskip("stormpy")
    from pctl_varpomdp.model import prism

    program = prism.parse_program(HERE / "guess.prism")
    props = prism.storm_properties(program, (HERE / "guess.props").read_text())
    model = prism.build_model(program, props, source="guess.prism")
    texts = prism.storm_property_texts(program, props, model)
    assert texts == ['"win_max": Pmax=? [F "(correct = 1)"]',
                     '"win_min": Pmin=? [F "((correct = 1) & (secret = 2))"]']
    np.testing.assert_array_equal(model.labels["(correct = 1)"], model.labels["won"])


def test_info_takes_the_program_constants(run_cli):
    pytest.importorskip("stormpy")
    out = run_cli("info", HERE / "walk.prism", "--const", "N=6", "--json")
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["states"] == 7 and summary["actions"] == ["left", "right", "stay"]
    missing = run_cli("info", HERE / "walk.prism")
    assert missing.returncode == 2 and "undefined constants N" in missing.stderr


def test_one_property_does_not_change_the_built_model():
    """Storm would make a single formula's target states absorbing; the model must stay the program's."""
    pytest.importorskip("stormpy")
    plain = load_model(HERE / "walk.prism", constants={"N": 3})
    with_prop = load_model(HERE / "walk.prism", constants={"N": 3}, properties='Pmax=? [ F<=N "goal" ]')
    assert with_prop.actions == plain.actions == ("left", "right", "stay")
    for a, b in zip(with_prop.transitions, plain.transitions):
        np.testing.assert_array_equal(a.toarray(), b.toarray())
