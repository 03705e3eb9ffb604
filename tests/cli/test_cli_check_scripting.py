"""`pctl-varpomdp check` output a scripter relies on: confidence composition, --expect, stderr, timing."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from pctl_varpomdp.model.io import save_model
from pctl_varpomdp.model.varpomdp import VarPomdp

SPECS = Path(__file__).resolve().parents[2] / "specs"


@pytest.fixture(scope="module")
def learned_file(tmp_path_factory):
    """A small interval DTMC whose intervals hold with probability 0.8 (delta 0.2), as a learned model's."""
    T = sp.csr_array(np.array([[0.5, 0.3, 0.2], [0, 1, 0], [0, 0, 1]]))
    lo = sp.csr_array(np.array([[0.4, 0.2, 0.1], [0, 1, 0], [0, 0, 1]]))
    hi = sp.csr_array(np.array([[0.6, 0.4, 0.3], [0, 1, 0], [0, 0, 1]]))
    m = VarPomdp(("s", "g", "f"), ("go",), (T,), {"g": np.array([0, 1, 0], bool)}, np.array([1.0, 0, 0]),
                 transitions_lower=(lo,), transitions_upper=(hi,), delta=0.2, name="learned",
                 metadata={"initial_belief": "empirical distribution of the first labelled mode of each series"})
    path = tmp_path_factory.mktemp("models") / "learned.json"
    save_model(m, path)
    return path


def test_version(run_cli):
    out = run_cli("--version")
    assert out.returncode == 0 and re.fullmatch(r"pctl-varpomdp \d+\.\d+\.\d+\n", out.stdout)


def test_model_delta_enters_every_confidence_and_the_joint_line(run_cli, learned_file):
    props = '"a": P>=0.1 [ F "g" ]; "b": P<=0.9 [ F<=3 "g" ]; "q": Pmax=? [ F "g" ];'
    doc = json.loads(run_cli("check", learned_file, props, "--json").stdout)
    assert doc["model_delta"] == 0.2 and doc["joint_confidence"] == pytest.approx(0.8)
    assert any("initial belief" in c and "estimate" in c for c in doc["conditional_on"])
    for p in doc["properties"]:
        assert p["details"]["model_delta"] == 0.2 and p["details"]["check_delta"] == 0.0
        assert p["confidence"] == pytest.approx(0.8) and p["seconds"] >= 0.0
    table = run_cli("check", learned_file, props).stdout
    assert table.count("model delta 0.2") == 1                       # said once per file, not per row
    assert "conditional on its segmentation (the modes as segmented) and on its initial belief" in table
    assert "all 3 verdicts (brackets of the =? queries) hold together with probability >= 0.8; all 3 brackets " \
        "with probability >= 0.8" in table
    assert any(line.startswith("name") and "seconds" in line for line in table.splitlines())


def test_expect_without_any_result_exits_2(run_cli, learned_file, tmp_path):
    bare = tmp_path / "bare.pctl"
    bare.write_text('P>=0.1 [ F "g" ];\n')
    out = run_cli("check", learned_file, bare, "--expect")
    assert out.returncode == 2 and "no property" in out.stderr and "RESULT" in out.stderr


def test_json_expect_carries_each_expectation(run_cli, learned_file, tmp_path):
    f = tmp_path / "e.pctl"
    f.write_text('// RESULT: true\n"a": P>=0.1 [ F "g" ];\n"b": Pmax=? [ F "g" ];\n// RESULT: 0\n"c": Pmax=? [ X "f" ];\n')
    out = run_cli("check", learned_file, f, "--expect", "--json")
    doc = json.loads(out.stdout)
    a, b, c = doc["properties"]
    assert a["expectation"] == {"expected": "true", "passed": True, "got": a["expectation"]["got"]}
    assert b["expectation"] is None
    # RESULT: 0 against a bracket [0.1, 0.3]: fails (tolerance is relative to the larger magnitude)
    assert c["expectation"]["passed"] is False and doc["expectations_hold"] is False and out.returncode == 1


def test_relative_tolerance_does_not_pass_zero_for_a_small_value():
    from pctl_varpomdp.checking.expect import holds
    from pctl_varpomdp.checking.result import CheckResult
    from pctl_varpomdp.logic import ExpectedValue
    tiny = CheckResult(name=None, formula="f", lower=1e-7, upper=1e-7)
    assert not holds(ExpectedValue(0.0), tiny)
    assert holds(ExpectedValue(1e-7 * (1 + 5e-7)), tiny) and not holds(ExpectedValue(1.1e-7), tiny)
    assert holds(ExpectedValue(0.0), CheckResult(name=None, formula="f", lower=0.0, upper=1e-7))


def test_unchecked_property_is_reported_on_stderr_too(run_cli, learned_file):
    out = run_cli("check", learned_file, '"ok": P>=0.1 [ F "g" ]; "bad": Pmax=? [ F "nolabel" ];')
    assert out.returncode == 2
    assert "property bad" in out.stderr and '"nolabel"' in out.stderr and "ok" in out.stdout


def test_missing_property_file_is_named_as_one(run_cli, learned_file):
    out = run_cli("check", learned_file, "props.txt")
    assert out.returncode == 2 and "property file props.txt not found" in out.stderr


def test_error_bound_model_is_shown_where_an_error_bound_is_printed(run_cli):
    out = run_cli("check", SPECS / "paper-example.json", 'P<=0.5 [ true U<=4 "Fail" ]', "--episodes", "500",
              "--belief-points", "8", "--samples", "20")
    assert out.returncode == 1
    assert "error_bound is relative to the" in out.stdout


@pytest.mark.parametrize("flag, value, needle", [
    ("--interval-policy", "everything", "invalid choice"), ("--unbounded-horizon", "0", "--unbounded-horizon"),
    ("--belief-sources", "nowhere", "--belief-sources"), ("--seed", "-1", "--seed"),
])
def test_every_check_setting_is_a_validated_flag(run_cli, learned_file, flag, value, needle):
    out = run_cli("check", learned_file, 'P>=0.1 [ F "g" ]', flag, value)
    assert out.returncode == 2 and needle in out.stderr and "Traceback" not in out.stderr


def test_user_beliefs_from_a_file(run_cli, tmp_path):
    rows = tmp_path / "beliefs.csv"
    rows.write_text("0.5,0.5,0\n1,0,0\n")
    out = run_cli("check", SPECS / "paper-example.json", 'Pmax=? [ F<=3 "Fail" ]', "--user-beliefs", rows,
              "--episodes", "300", "--belief-points", "4", "--samples", "10", "--unbounded-horizon", "5",
              "--interval-policy", "point", "--json")
    assert out.returncode == 0, out.stderr
    bad = tmp_path / "bad.csv"
    bad.write_text("0.5,0.5\n")
    out = run_cli("check", SPECS / "paper-example.json", 'Pmax=? [ F<=3 "Fail" ]', "--user-beliefs", bad)
    assert out.returncode == 2 and "user_beliefs" in out.stdout + out.stderr
