"""Every shipped spec pair (X.json + X.pctl under specs/) passes `check --expect`; a wrong expectation fails.

The expectations of specs/operators/ are recomputed independently by
tests/oracles/test_oracle_operators.py; this file runs them through the CLI.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

SPECS = Path(__file__).resolve().parents[2] / "specs"
PAIRS = sorted(p.with_suffix("") for p in SPECS.rglob("*.pctl") if p.with_suffix(".json").exists())


def run_check(run_cli, model: Path, props: Path, *extra: str) -> subprocess.CompletedProcess:
    return run_cli("check", model, props, "--expect", "--quiet", *extra)


def test_the_operator_specs_are_shipped():
    names = {p.relative_to(SPECS).as_posix() for p in PAIRS}
    assert {"operators/dtmc", "operators/mdp", "operators/imdp", "operators/pomdp"} <= names


@pytest.mark.parametrize("stem", PAIRS, ids=lambda p: p.relative_to(SPECS).as_posix())
def test_spec_pair_passes_check_expect(run_cli, stem):
    proc = run_check(run_cli, stem.with_suffix(".json"), stem.with_suffix(".pctl"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "EXPECTATION FAILED" not in proc.stdout + proc.stderr
    n = len(re.findall(r"^\s*//\s*RESULT:", stem.with_suffix(".pctl").read_text(), re.M))
    assert f"all {n} expectations hold" in proc.stdout + proc.stderr


def _copy_with(tmp_path: Path, stem: Path, old: str, new: str) -> Path:
    shutil.copy(stem.with_suffix(".json"), tmp_path / "m.json")
    text = stem.with_suffix(".pctl").read_text()
    assert text.count(old) == 1, old
    (tmp_path / "p.pctl").write_text(text.replace(old, new))
    return tmp_path / "p.pctl"


def test_a_wrong_value_fails_through_the_cli(run_cli, tmp_path):
    # a value off by 0.01: outside the exact bracket
    props = _copy_with(tmp_path, SPECS / "operators/dtmc", '// RESULT: 0.5005\n"until_le"',
                       '// RESULT: 0.5105\n"until_le"')
    proc = run_check(run_cli, tmp_path / "m.json", props)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    failures = [line for line in out.splitlines() if "EXPECTATION FAILED" in line]
    assert len(failures) == 1 and "until_le" in failures[0] and "0.5105" in failures[0], out
    assert "0.5005" in failures[0]  # what was found
    # where: the property's number and line in the file
    from pctl_varpomdp import load_properties

    parsed = load_properties(props).properties
    number = next(i for i, prop in enumerate(parsed, 1) if prop.name == "until_le")
    line = next(i for i, text in enumerate(props.read_text().splitlines(), 1) if text.startswith('"until_le"'))
    assert f"property {number} ({props}, line {line})" in failures[0], failures[0]
    assert "Traceback" not in out


@pytest.mark.parametrize(
    "stem, old, new, name",
    [
        # a verdict flipped
        ("operators/mdp", '// RESULT: true\n"bound_lt"', '// RESULT: false\n"bound_lt"', "bound_lt"),
        # an interval that no longer contains the robust bracket
        ("operators/imdp", "// RESULT: [0.6,0.8]", "// RESULT: [0.6,0.75]", "weak_max"),
    ],
)
def test_a_wrong_expectation_fails_in_process(tmp_path, capsys, stem, old, new, name):
    from pctl_varpomdp.cli import main

    props = _copy_with(tmp_path, SPECS / stem, old, new)
    status = main(["check", str(tmp_path / "m.json"), str(props), "--expect", "--quiet"])
    out = capsys.readouterr()
    assert status == 1, out
    failures = [line for line in (out.out + out.err).splitlines() if "EXPECTATION FAILED" in line]
    assert len(failures) == 1 and name in failures[0], out
