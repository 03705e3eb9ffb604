"""The CLI is a thin layer (docs/architecture.md): no function in cli/ longer than 60 lines, and each
subcommand runs the sampler or the checker through one library call."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

CLI = Path(__file__).resolve().parents[2] / "pctl_varpomdp" / "cli"
MODULES = sorted(p for p in CLI.glob("*.py") if p.name not in ("__init__.py", "__main__.py"))
MAX_LINES = 60
# library entry points that sample or check: a subcommand calls at most one of them, once
RUNS = {"check", "check_properties", "check_file", "horizon_sweep", "plot_horizon_sweep", "learn", "learn_model",
        "fit_sampler", "fit", "BpArHmm", "run_demo", "collect_until_decided", "segment_demonstrations",
        "segment_series"}


def _functions(path: Path):
    return [n for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]


def test_every_subcommand_module_is_seen():
    assert {p.stem for p in MODULES} >= {"parse", "info", "check", "learn", "segment", "demo"}


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_no_function_is_longer_than_60_lines(path):
    long = [f"{f.name} ({f.end_lineno - f.lineno + 1} lines)" for f in _functions(path)
            if f.end_lineno - f.lineno + 1 > MAX_LINES]
    assert not long, f"{path.name}: move the work into the library: {', '.join(long)}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_one_library_call_samples_or_checks(path):
    calls = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            name = node.func.id if isinstance(node.func, ast.Name) else getattr(node.func, "attr", None)
            if name in RUNS:
                calls.append(f"{name} (line {node.lineno})")
    assert len(calls) <= 1, f"{path.name} runs the sampler or checker in several places: {', '.join(calls)}"
