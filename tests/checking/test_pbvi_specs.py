"""The paper's example with a three-dimensional AR observation model, through the CLI and the API."""

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "specs" / "paper-example-3d.json"
PROPS = ROOT / "specs" / "paper-example-3d.pctl"


def test_model_file_documents_its_observation_model():
    obj = json.loads(MODEL.read_text())
    assert obj["observations"]["dim"] == 3 and obj["observations"]["order"] == 1
    assert "three-dimensional" in obj["metadata"]["description"]


def test_cli_expectations_hold_and_bracket_is_certified(run_cli):
    proc = run_cli("check", MODEL, PROPS, "--json", "--expect", "--seed", "3", cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    first = doc["properties"][0]
    assert first["verdict"] == "violated" and first["quantity"] == "max"
    assert 0.649 - 1e-9 <= first["lower"] and first["upper"] <= 0.6839 + 1e-9
    assert first["lower"] <= first["estimate"] <= first["upper"]
    assert first["pbvi_value"] is not None and first["eps_B"] is not None


def test_api_check_gives_the_same_bracket_for_the_same_seed():
    from pctl_varpomdp.checking import check
    from pctl_varpomdp.model.io import load_model

    model = load_model(MODEL)
    a = check(model, 'P<=0.5 [ true U<=4 "Fail" ]', seed=5)
    b = check(model, 'P<=0.5 [ true U<=4 "Fail" ]', seed=5)
    assert a.verdict == "violated" and a == b  # equal but for the wall time (not compared)
    assert a.lower >= 0.649 - 1e-9 and a.upper <= 0.6839 + 1e-9
    assert a.confidence == pytest.approx(1.0)  # the exact bounds alone decide it
