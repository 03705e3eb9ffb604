"""The test suite starts the CLI in one place: the ``run_cli`` fixture of tests/conftest.py.

Every test module is parsed (not imported) and every call that starts a process is found:
``subprocess.run/Popen/...`` (however imported) and ``os.system/popen/exec*/spawn*``.  Only the
modules in ``STARTS_A_PROCESS`` may make one, each for the reason given there, none of which is
starting the CLI; and no module other than conftest.py names the CLI's module for ``python -m``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent

# test module -> why it starts a process itself (none of them starts the CLI; run_cli does that)
STARTS_A_PROCESS = {
    "cli/test_cli_startup.py": "counts the modules a fresh interpreter has imported after parse and --help",
    "cli/test_cli_wheel.py": "builds the wheel, installs it into a virtual environment and runs its console script",
    "controller/test_runtime.py": "the modules a fresh interpreter has imported after importing the runtime",
    "learning/test_chain_workers.py": "signals a library fit (not the CLI) in a child process and its workers",
    "test_plotting_optional.py": "imports the plotting module in an interpreter without matplotlib",
    "test_public_api.py": "the modules a fresh interpreter has imported after `import pctl_varpomdp`",
    "test_testing_assertions.py": "runs pytest on a user's test file, as the README's example shows",
    "test_testing_strategies.py": "imports pctl_varpomdp.testing in an interpreter without hypothesis",
}

_SUBPROCESS_CALLS = {"run", "Popen", "call", "check_call", "check_output", "getoutput", "getstatusoutput"}
_OS_CALLS = ("system", "popen", "exec", "spawn", "posix_spawn")


def process_starts(source: str) -> list[int]:
    """Line numbers of the calls in ``source`` that start a process."""
    tree = ast.parse(source)
    modules = {"subprocess": "subprocess", "os": "os"}          # local name -> module
    functions: set[str] = set()                                 # names imported from subprocess
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in ("subprocess", "os"):
                    modules[alias.asname or alias.name] = alias.name
        elif isinstance(node, ast.ImportFrom) and node.module == "subprocess":
            functions |= {alias.asname or alias.name for alias in node.names if alias.name in _SUBPROCESS_CALLS}
    lines = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        if isinstance(func, ast.Name) and func.id in functions:
            lines.append(node.lineno)
        elif isinstance(func, ast.Attribute) and isinstance(func.value, ast.Name):
            module = modules.get(func.value.id)
            if (module == "subprocess" and func.attr in _SUBPROCESS_CALLS) or \
                    (module == "os" and func.attr.startswith(_OS_CALLS)):
                lines.append(node.lineno)
    return sorted(lines)


def names_the_cli_module(source: str) -> list[int]:
    """Line numbers where ``source`` spells ``python -m pctl_varpomdp.cli``: the two words in a list
    or tuple, or one string holding both."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.List, ast.Tuple)):
            words = [e.value if isinstance(e, ast.Constant) else None for e in node.elts]
            lines += [node.lineno for a, b in zip(words, words[1:]) if (a, b) == ("-m", "pctl_varpomdp.cli")]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and "-m pctl_varpomdp.cli" in node.value:
            lines.append(node.lineno)
    return sorted(lines)


# every test module but conftest.py and this one (whose examples spell the forbidden calls)
MODULES = {p.relative_to(TESTS).as_posix(): p.read_text() for p in sorted(TESTS.rglob("*.py"))
           if p.name != "conftest.py" and p != Path(__file__).resolve()}


def test_only_the_listed_modules_start_a_process():
    found = {name: process_starts(source) for name, source in MODULES.items()}
    unlisted = {name: lines for name, lines in found.items() if lines and name not in STARTS_A_PROCESS}
    assert not unlisted, (f"start the CLI through the run_cli fixture (tests/conftest.py), or list the module "
                          f"in STARTS_A_PROCESS with the reason: {unlisted}")
    stale = sorted(name for name in STARTS_A_PROCESS if not found.get(name))
    assert not stale, f"listed in STARTS_A_PROCESS but start no process: {stale}"


def test_only_conftest_names_the_cli_module():
    found = {name: lines for name, source in MODULES.items() if (lines := names_the_cli_module(source))}
    assert not found, f"start the CLI through the run_cli fixture (tests/conftest.py): {found}"


@pytest.mark.parametrize("source, lines", [
    ("import subprocess, sys\nsubprocess.run([sys.executable, '-m', 'pctl_varpomdp.cli'])\n", [2]),
    ("from subprocess import Popen as P\n\ndef f():\n    return P(['x'])\n", [4]),
    ("import subprocess as sp\nsp.check_output(['x'])\n", [2]),
    ("import os\nos.system('pctl-varpomdp check')\nos.execv('x', [])\n", [2, 3]),
    ("import os\nos.system('python -m pctl_varpomdp.cli check')\n", [2]),
    ("import subprocess\nx: subprocess.CompletedProcess\nsubprocess.PIPE\n", []),
])
def test_the_scan_sees_every_way_to_start_a_process(source, lines):
    assert process_starts(source) == lines
    assert names_the_cli_module(source) == ([2] if "-m" in source and "pctl_varpomdp.cli" in source else [])


def test_the_cli_fixture_is_the_one_in_conftest():
    conftest = (TESTS / "conftest.py").read_text()
    assert process_starts(conftest) and names_the_cli_module(conftest)
