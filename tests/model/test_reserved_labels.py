"""Reserved label names: ``true`` / ``false`` never name a label; ``init`` only with its built-in
meaning (the states of the initial belief, as Storm's DRN marks them), so ``"init"`` means one
thing in every formula."""

import numpy as np
import pytest

from pctl_varpomdp import ModelError, check, load_model, model_from_dict, save_model
from pctl_varpomdp.errors import DataError
from pctl_varpomdp.learning.build import _label_masks


def _doc(labels):
    return {"format": "var-pomdp/1", "states": ["s0", "s1"], "actions": ["a"], "labels": labels,
            "transitions": {"a": [[0.5, 0.5], [0.0, 1.0]]}, "initial": {"belief": {"s0": 1.0}}}


@pytest.mark.parametrize("name", ["true", "false"])
def test_constants_are_not_labels(name):
    with pytest.raises(ModelError, match=f'labels.{name}: reserved label name: "{name}" is a PCTL constant'):
        model_from_dict(_doc({name: ["s1"]}))


def test_init_must_be_the_initial_states():
    with pytest.raises(ModelError, match=r"labels.init: reserved label name: lists \['s1'\]"):
        model_from_dict(_doc({"init": ["s1"]}))
    m = model_from_dict(_doc({"init": ["s0"]}))
    assert check(m, 'P=? [ F<=0 "init" ]').lower == 1.0


def test_learn_refuses_reserved_names():
    for name in ("init", "true", "false"):
        with pytest.raises(DataError, match="reserved label name"):
            _label_masks({name: [0]}, 2)


def test_drn_init_survives_json(tmp_path):
    drn = tmp_path / "m.drn"
    drn.write_text("@type: DTMC\n@nr_states\n2\n@nr_choices\n2\n@model\nstate 0 init\n\taction 0\n\t\t1 : 1\n"
                   "state 1 init goal\n\taction 0\n\t\t1 : 1\n")
    m = load_model(drn)
    save_model(m, tmp_path / "m.json")
    back = load_model(tmp_path / "m.json")
    assert np.array_equal(back.labels["init"], [True, True])
