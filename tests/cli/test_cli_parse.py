"""`pctl-varpomdp parse` through a subprocess."""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_formula_prints_canonically(run_cli):
    out = run_cli("parse", 'P<=0.5 [ true U<=4 "Fail" ]', cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout == 'P<=0.5 [ true U<=4 "Fail" ];\n'
    assert out.stderr == ""


def test_property_file_prints_as_a_fixed_point_of_parse(run_cli, tmp_path):
    out = run_cli("parse", "specs/paper-example.pctl", cwd=ROOT)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "const int H = 4;"  # declarations, names, RESULT comments and ';' are kept
    props = [line for line in lines if line.startswith('"')]
    assert props == ['"bounded_fail": P<=0.5 [ true U<=H "Fail" ];', '"max_fail": Pmax=? [ F<=H "Fail" ];',
                     '"min_fail": Pmin=? [ F<=H "Fail" ];']
    assert sum(line.startswith("// RESULT: ") for line in lines) == 3
    # parsing the output prints it again, byte for byte
    (tmp_path / "again.pctl").write_text(out.stdout)
    again = run_cli("parse", str(tmp_path / "again.pctl"), cwd=ROOT)
    assert again.returncode == 0 and again.stdout == out.stdout, again.stderr


def test_json_ast(run_cli):
    out = run_cli("parse", '"safe": P<0.01 [ G<=K !"crash" ]', "--json", "--const", "K=10", cwd=ROOT)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["constants"] == [{"node": "ConstDecl", "name": "K", "type": "int",
                                  "value": {"node": "Number", "value": 10}}]
    (prop,) = data["properties"]
    assert prop["name"] == "safe" and prop["text"] == 'P<0.01 [ G<=K !"crash" ]'
    assert prop["formula"]["node"] == "ProbBound"
    assert prop["formula"]["path"] == {
        "node": "Globally", "operand": {"node": "Not", "operand": {"node": "Label", "name": "crash"}},
        "bound": {"node": "StepBound", "strict": False, "value": {"node": "ConstRef", "name": "K"}}}


def test_malformed_formula_exit_2_with_position_and_caret(run_cli):
    out = run_cli("parse", 'P<=0.5 [ true U<=4 "Fail" ', cwd=ROOT)
    assert out.returncode == 2
    assert out.stdout == ""
    assert "line 1, column 26: " in out.stderr
    assert "Traceback" not in out.stderr
    lines = out.stderr.splitlines()
    assert lines[-2] == '  P<=0.5 [ true U<=4 "Fail" '
    assert lines[-1] == "  " + " " * 25 + "^"


def test_file_errors_report_line_and_column(run_cli, tmp_path):
    path = tmp_path / "bad.pctl"
    path.write_text('const int H = 4;\n"ok": P>=0.5 [ F<=H "a" ];\n"bad": R{"r"}=? [ F "a" ];\n')
    out = run_cli("parse", str(path), cwd=ROOT)
    assert out.returncode == 2
    assert "line 3, column 8: " in out.stderr and "not supported" in out.stderr
    assert out.stderr.splitlines()[-1] == f"  (in {path})"
    assert "Traceback" not in out.stderr


def test_const_option_errors_and_usage(run_cli, tmp_path):
    out = run_cli("parse", 'P<=p [ F "a" ]', cwd=ROOT)
    assert out.returncode == 2 and "undefined constant p" in out.stderr
    out = run_cli("parse", 'P<=p [ F "a" ]', "--const", "p=0.2", cwd=ROOT)
    assert out.returncode == 0 and out.stdout == 'const double p = 0.2;\n\nP<=p [ F "a" ];\n'
    out = run_cli("parse", 'P<=p [ F "a" ]', "--const", "p", cwd=ROOT)
    assert out.returncode == 2 and "NAME=VALUE" in out.stderr
    out = run_cli("parse", 'P<=p [ F "a" ]', "--const", "p=3", cwd=ROOT)
    assert out.returncode == 2 and "outside [0, 1]" in out.stderr
    out = run_cli("parse", cwd=ROOT)
    assert out.returncode == 2 and "usage" in out.stderr
    out = run_cli("parse", str(tmp_path / "nope.pctl"), cwd=ROOT)
    assert out.returncode == 2 and "not found" in out.stderr


def test_very_long_formula_is_not_taken_for_a_path(run_cli):
    text = 'P>=0.5 [ F ' + ' | '.join(['"a"'] * 2000) + ' ]x'
    out = run_cli("parse", text, cwd=ROOT)
    assert out.returncode == 2 and "line 1, column" in out.stderr and "Traceback" not in out.stderr
