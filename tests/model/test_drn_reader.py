"""Storm's DRN format: reader (line-numbered errors), writer and round trips."""

from __future__ import annotations


import numpy as np
import pytest

from pctl_varpomdp.errors import ModelError
from pctl_varpomdp.model.drn import read_drn
from pctl_varpomdp.model.io import load_model, save_model

# Storm's own layout (exporter output) with the grammar's corners: comments inside @model,
# repeated __NOLABEL__ choices, rewards, a quoted label, indentation-free lines.
MDP = """// Exported by storm
// Original model type: MDP
@type: MDP
@value_type: double
@parameters

@reward_models
steps
@nr_states
4
@nr_choices
6
@model
state 0 [0] init
//[x=0]
\taction __NOLABEL__ [1]
\t\t1 : 0.5
\t\t2 : 0.5
\taction __NOLABEL__ [1]
\t\t3 : 1
state 1 [0] goal "far away"
\taction a [0]
\t\t1 : 1
state 2 [0]
\taction a [0]
\t\t0 : 0.25
\t\t3 : 0.75
\taction b [0]
2 : 1
state 3 [0] deadlock
\taction __NOLABEL__ [0]
\t\t3 : 1
"""


def test_reads_storm_layout():
    m = read_drn(MDP.encode())
    assert m.states == ("0", "1", "2", "3")
    assert m.actions == ("__NOLABEL__", "__NOLABEL__#2", "a", "b")
    assert m.enabled.tolist() == [[True, True, False, False], [False, False, True, False],
                                  [False, False, True, True], [True, False, False, False]]
    assert set(m.labels) == {"init", "goal", "far away", "deadlock"}
    assert m.labels["far away"].tolist() == [False, True, False, False]
    assert m.initial_belief.tolist() == [1.0, 0.0, 0.0, 0.0]
    assert m.transitions[1].toarray()[0].tolist() == [0, 0, 0, 1.0]
    assert m.transitions[2].toarray()[2].tolist() == [0.25, 0, 0, 0.75]
    assert "reward models ignored" in " ".join(m.metadata["notes"])


def test_round_trip_through_save_model(tmp_path):
    m = read_drn(MDP.encode())
    save_model(m, tmp_path / "m.drn")
    back = load_model(tmp_path / "m.drn")
    assert back.actions == m.actions and np.array_equal(back.enabled, m.enabled)
    for t, u in zip(m.transitions, back.transitions):
        assert (t != u).nnz == 0
    assert {k: v.tolist() for k, v in back.labels.items()} == {k: v.tolist() for k, v in m.labels.items()}
    # the written file uses Storm's labels again: two __NOLABEL__ choices in state 0
    text = (tmp_path / "m.drn").read_text()
    assert text.split("state 1")[0].count("action __NOLABEL__\n") == 2


POMDP = """@type: POMDP
@nr_states
3
@nr_choices
5
@model
state 0 {1} init
\taction go
\t\t1 : 1/3
\t\t2 : 2/3
state 1 {0} goal
\taction stay
\t\t1 : 1
\taction go
\t\t2 : 1
state 2 {0}
\taction stay
\t\t2 : 1
\taction go
\t\t2 : 1
"""


def test_reads_pomdp_with_fractions():
    m = read_drn(POMDP.encode())
    assert m.is_discrete_pomdp and m.observations.deterministic
    assert m.observations.names == ("0", "1")
    assert m.observations.observation_of.tolist() == [1, 0, 0]
    assert m.transitions[m.actions.index("go")].toarray()[0].tolist() == [0, 1 / 3, 2 / 3]


def _error(text: str) -> list:
    with pytest.raises(ModelError) as err:
        read_drn(text.encode())
    return list(err.value.problems)


@pytest.mark.parametrize("old,new,where,what", [
    ("\t\t2 : 0.5\n", "\t\t2 : 0.4\n", "line 16", "sum to 0.9"),  # the action line of the choice
    ("\t\t3 : 0.75\n", "\t\t7 : 0.75\n", "line 27", "target state 7 out of range"),
    ("\t\t3 : 0.75\n", "\t\t3 0.75\n", "line 27", "expected '<target> : <probability>'"),
    ("\t\t3 : 0.75\n", "\t\t3 : 0.7x5\n", "line 27", "probability must be a number"),
    ("state 2 [0]\n", "state 5 [0]\n", "line 24", "expected state id 2"),
    ("@type: MDP", "@type: CTMC", "line 3", "not supported"),
    ("\t\t1 : 1\n", "\t\t1 : 1\n\t\t1 : 0\n", "line 24", "second transition to state 1"),
    ("state 3 [0] deadlock\n", "stat 3\n", "line 30", "cannot parse"),
    ("@nr_states\n4", "@nr_states\n5", "line 30", "4 states in the file, but @nr_states declares 5"),
    ("\t\t1 : 1\n", "", "line 22", "has no transitions"),
    ("\t\t3 : 0.75\n", "\t\t99999999999999999999999 : 0.75\n", "line 27", "out of range"),
    ("\t\t3 : 0.75\n", "\t\t3 : 1/0\n", "line 27", "a fraction p/q, got '1/0'"),
    ("\t\t3 : 0.75\n", "\t\t3 : nan\n", "line 27", "probability nan is not in [0, 1]"),
])
def test_malformed_files_name_the_line(old, new, where, what):
    assert old in MDP
    problems = _error(MDP.replace(old, new, 1))
    assert any(p == where and what in m for p, m in problems), problems


def test_pomdp_states_sharing_an_observation_offer_the_same_labels():
    bad = POMDP.replace("state 2 {0}\n\taction stay\n\t\t2 : 1\n\taction go", "state 2 {0}\n\taction stay\n\t\t2 : 1\n\taction jump")
    problems = _error(bad)
    assert any(p in ("line 11", "line 15") and "same observation '0'" in m for p, m in problems), problems


def test_cli_reads_drn_and_exits_2_on_errors(run_cli, tmp_path):
    good, bad = tmp_path / "m.drn", tmp_path / "bad.drn"
    good.write_text(MDP)
    bad.write_text(MDP.replace("\t\t2 : 0.5\n", "\t\t2 : 0.4\n"))
    ok = run_cli("info", good)
    assert ok.returncode == 0 and "4 states" not in ok.stderr and "MDP" in ok.stdout
    err = run_cli("info", bad)
    assert err.returncode == 2 and "line 16" in err.stderr and "Traceback" not in err.stderr


def test_writer_refuses_what_drn_cannot_say(tmp_path):
    from pctl_varpomdp.model.io import model_from_dict

    doc = {"format": "var-pomdp/1", "states": ["s0", "s1"], "actions": ["go on"],
           "transitions": {"go on": [[0.0, 1.0], [0.0, 1.0]]}, "initial": {"belief": {"s0": 0.3, "s1": 0.7}}}
    with pytest.raises(ModelError, match="only a uniform initial belief"):
        save_model(model_from_dict(doc), tmp_path / "m.drn")
    with pytest.raises(ModelError, match="cannot contain blanks"):
        save_model(model_from_dict(doc), tmp_path / "m.drn", initial_support=True)
    doc["actions"], doc["transitions"] = ["go"], {"go": doc["transitions"]["go on"]}
    save_model(model_from_dict(doc), tmp_path / "m.drn", initial_support=True)
    back = load_model(tmp_path / "m.drn")
    assert back.initial_belief.tolist() == [0.5, 0.5]  # the support, uniform: as Storm reads 'init'
    assert "non-uniform" in (tmp_path / "m.drn").read_text()
    doc["observations"] = {"discrete": ["x", "y"], "probs": {"s0": {"x": 0.5, "y": 0.5}, "s1": "y"}}
    with pytest.raises(ModelError, match="one observation per state"):
        save_model(model_from_dict(doc), tmp_path / "p.drn", initial_support=True)


def test_a_var_model_exports_its_fully_observable_part(tmp_path):
    from pctl_varpomdp import check
    from pctl_varpomdp.model.io import model_from_dict

    doc = {"format": "var-pomdp/1", "states": ["s0", "s1", "s2"], "actions": ["a", "b"],
           "labels": {"goal": ["s2"]},
           "transitions": {"a": [[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]],
                           "b": [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]},
           "initial": {"belief": {"s0": 1.0}},
           "observations": {"dim": 1, "order": 0, "modes": {s: {"lags": [], "offset": [float(i)], "cov": [[1.0]]}
                                                          for i, s in enumerate(["s0", "s1", "s2"])}}}
    model = model_from_dict(doc)
    save_model(model, tmp_path / "m.drn")
    back = load_model(tmp_path / "m.drn")
    assert back.is_fully_observable and "observations dropped" in (tmp_path / "m.drn").read_text()
    mdp = model_from_dict({k: v for k, v in doc.items() if k != "observations"})
    for f in ('Pmax=? [ F<=2 "goal" ]', 'Pmin=? [ F<=3 "goal" ]'):
        assert check(back, f).estimate == check(mdp, f).estimate


def test_storm_files_with_six_digit_probabilities_are_renormalised_with_a_note():
    text = MDP.replace("\t\t1 : 0.5\n\t\t2 : 0.5\n", "\t\t1 : 0.333333\n\t\t2 : 0.666666\n")
    m = read_drn(text.encode())
    assert m.transitions[0].toarray()[0].sum() == pytest.approx(1.0, abs=1e-15)
    assert any("renormalised" in n for n in m.metadata["notes"])


def test_mutated_files_load_or_fail_with_a_model_error():
    """Random byte edits of the two fixtures never escape as another exception."""
    rng = np.random.default_rng(12)
    alphabet = b" \t\n:/#{}[]\"0123456789.e-+stateaction__NOLABEL__"
    for trial in range(300):
        b = bytearray((MDP if trial % 2 else POMDP).encode())
        for _ in range(int(rng.integers(1, 4))):
            op, pos = int(rng.integers(3)), int(rng.integers(0, len(b)))
            if op == 0:
                del b[pos]
            elif op == 1:
                b.insert(pos, alphabet[int(rng.integers(len(alphabet)))])
            else:
                b[pos] = alphabet[int(rng.integers(len(alphabet)))]
        try:
            read_drn(bytes(b))
        except ModelError:
            pass


def test_cli_check_on_drn_files(run_cli, tmp_path):
    """`check` picks the DRN reader by suffix: a Storm POMDP checks, a malformed file exits 2."""
    from pathlib import Path

    maze = Path(__file__).with_name("storm") / "maze_2.drn"
    props = tmp_path / "p.pctl"
    props.write_text('Pmax=? [ F<=5 "goal" ];\n')
    ok = run_cli("check", maze, props, "--json")
    assert ok.returncode == 0, ok.stderr
    bad = tmp_path / "bad.drn"
    bad.write_text(MDP.replace("\t\t3 : 0.75\n", "\t\t7 : 0.75\n"))
    err = run_cli("check", bad, props)
    assert err.returncode == 2 and "line 27: target state 7 out of range" in err.stderr
    assert "Traceback" not in err.stderr
