"""`pctl-varpomdp check` through subprocess: exit statuses, JSON keys, --expect, --const, --policy."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from pctl_varpomdp.checking.result import JSON_KEYS
from pctl_varpomdp.model.io import save_model

SPECS = Path(__file__).resolve().parents[2] / "specs"


@pytest.fixture(scope="module")
def mdp_file(paper_mdp, tmp_path_factory):
    path = tmp_path_factory.mktemp("models") / "paper-mdp.json"
    save_model(paper_mdp, path)
    return path


def test_exit_statuses(run_cli, mdp_file):
    props = ('"ok": P<=0.7 [ F<=4 "Fail" ]; "q": Pmax=? [ F<=4 "Fail" ];')
    assert run_cli("check", mdp_file, props).returncode == 0
    bad = run_cli("check", mdp_file, props + ' "bad": P<=0.5 [ F<=4 "Fail" ];')
    assert bad.returncode == 1 and "violated" in bad.stdout
    unknown = run_cli("check", SPECS / "paper-example-mdp.json", 'P<=0.7 [ F<=4 "Fail" ]')  # interval bracket straddles 0.7
    assert unknown.returncode == 3 and "unknown" in unknown.stdout
    errored = run_cli("check", mdp_file, props + ' "amb": P=? [ F<=4 "Fail" ];')
    assert errored.returncode == 2 and "ambiguous" in errored.stdout


@pytest.mark.parametrize("args, needle", [
    (("missing-model.json", 'Pmax=? [ F "Fail" ]'), "missing-model.json"),
    ((None, 'Pmax=? [ F<= "Fail" ]'), "line 1"),
    ((None, 'Pmax=? [ F<=H "Fail" ]'), "H"),
    ((None, 'Pmax=? [ F "Fail" ]', "--const", "H"), "NAME=VALUE"),
    ((None, 'Pmax=? [ F "Fail" ]', "--confidence", "1.5"), "confidence"),
])
def test_bad_input_exits_2_without_traceback(run_cli, mdp_file, args, needle):
    args = tuple(mdp_file if a is None else a for a in args)
    res = run_cli("check", *args)
    assert res.returncode == 2
    assert needle in res.stderr and "Traceback" not in res.stderr


def test_json_document_keys_and_constants(run_cli, mdp_file):
    res = run_cli("check", mdp_file, 'const int H; "a": Pmax=? [ F<=H "Fail" ]; "b": P>=0.3 [ F<=H "Fail" ];', "--json",
              "--const", "H=4")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["model"] == "paper" and [p["name"] for p in doc["properties"]] == ["a", "b"]
    for p in doc["properties"]:
        assert tuple(p) == JSON_KEYS
    a, b = doc["properties"]
    assert a["estimate"] == pytest.approx(0.6839) and a["verdict"] is None and a["horizon"] == 4
    assert b["verdict"] == "satisfied" and b["quantity"] == "min" and b["partition"]["yes"] == ["s2"]


def test_expect_pass_and_fail(run_cli, mdp_file, tmp_path):
    good = tmp_path / "good.pctl"
    good.write_text('const int H = 4;\n// RESULT: false\nP<=0.5 [ F<=H "Fail" ];\n// RESULT: 0.6839\n'
                    'Pmax=? [ F<=H "Fail" ];\n// RESULT: [0.3,0.35]\nPmin=? [ F<=H "Fail" ];\n'
                    '// RESULT: Error:ambiguous\nP=? [ F<=H "Fail" ];\n')
    res = run_cli("check", mdp_file, good, "--expect")
    assert res.returncode == 0, res.stdout + res.stderr  # a violated verdict and an error are both expected
    wrong = tmp_path / "wrong.pctl"
    wrong.write_text(good.read_text().replace("RESULT: 0.6839", "RESULT: 0.7"))
    res = run_cli("check", mdp_file, wrong, "--expect")
    assert res.returncode == 1
    assert "expected 0.7" in res.stdout and "0.6839" in res.stdout


def test_pomdp_json_is_reproducible_and_policy_written(run_cli, tmp_path):
    model = SPECS / "paper-example.json"
    args = (model, 'P<=0.5 [ true U<=4 "Fail" ]', "--json", "--seed", "3", "--episodes", "1000",
            "--belief-points", "16", "--samples", "50", "--quiet")
    first, second = run_cli("check", *args), run_cli("check", *args, "--policy", tmp_path / "policy.json")
    # byte-identical but for the wall time of each property
    timeless = [re.sub(r'"seconds": [0-9.e-]+', '"seconds": 0', r.stdout) for r in (first, second)]
    assert first.returncode == 1 and timeless[0] == timeless[1] and '"seconds"' in first.stdout
    entry = json.loads(first.stdout)["properties"][0]
    assert entry["verdict"] == "violated" and 0.649 - 1e-12 <= entry["lower"] <= entry["upper"] <= 0.6839 + 1e-12
    policy = json.loads((tmp_path / "policy.json").read_text())
    assert policy["policies"] and policy["policies"][0]["formula"] == 'P<=0.5 [ true U<=4 "Fail" ]'


def test_running_out_of_memory_is_one_message_not_a_traceback(monkeypatch, capsys):
    # the engines keep --memory-limit; an address-space cap below it still raises MemoryError in numpy
    import pctl_varpomdp.cli.check as check_command
    from pctl_varpomdp.cli import main

    def exhausted(args):
        raise MemoryError

    monkeypatch.setattr(check_command, "run", exhausted)
    assert main(["check", "model.json", 'P=? [ F "a" ]']) == 1
    err = capsys.readouterr().err
    assert "out of memory" in err and "--memory-limit" in err and "Traceback" not in err
