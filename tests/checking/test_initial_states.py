"""Several initial states (Storm's DRN marks them ``init``): the value from the uniform initial
belief and, as Storm reports them, the value from each initial state; ``info``'s notes in
``check``'s output too."""

import json

from pctl_varpomdp import check, load_model

DIE_MULTI = """@type: DTMC
@parameters

@reward_models

@nr_states
4
@nr_choices
4
@model
state 0 init
	action 0
		0 : 1
state 1 init
	action 0
		2 : 1/3
		3 : 1/3
		1 : 1/3
state 2 six
	action 0
		2 : 1
state 3
	action 0
		3 : 1
"""


def _file(tmp_path):
    path = tmp_path / "die-multi.drn"
    path.write_text(DIE_MULTI.replace("@type: DTMC", "@type: DTMC\n@value_type: rational"))
    return path


def test_values_per_initial_state(tmp_path):
    r = check(load_model(_file(tmp_path)), 'P=? [ F "six" ]')
    assert r.lower <= 0.25 <= r.upper
    rows = {row["state"]: row for row in r.details["per_initial_state"]}
    assert rows["0"]["lower"] == rows["0"]["upper"] == 0.0
    assert rows["1"]["lower"] <= 0.5 <= rows["1"]["upper"]
    r = check(load_model(_file(tmp_path)), 'P>=0.2 [ F "six" ]')
    assert [row["verdict"] for row in r.details["per_initial_state"]] == ["violated", "satisfied"]


def test_check_prints_per_state_values_and_model_notes(run_cli, tmp_path):
    path = _file(tmp_path)
    cmd = ["check", path, 'P=? [ F "six" ]']
    table = run_cli(*cmd).stdout
    assert "per initial state 0: [0, 0], 1: [0.5, 0.5]" in table
    assert "model note: 2 initial states: the initial belief is uniform" in table
    doc = json.loads(run_cli(*cmd, "--json").stdout)
    assert [row["state"] for row in doc["properties"][0]["details"]["per_initial_state"]] == ["0", "1"]
    assert any("initial states" in n for n in doc["model_notes"])
    # the table names the model as the JSON does (the file's stem when the model has no name)
    assert table.splitlines()[0].startswith(f"model: {doc['model']} (")
    assert "(4 states, 1 action, fully observable)" in table.splitlines()[0]
