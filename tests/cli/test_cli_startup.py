"""Startup cost: `parse` and every `--help` run without importing numpy, scipy or the checker."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("numpy", "scipy", "pctl_varpomdp.checking.checker", "pctl_varpomdp.learning.pipeline")


def _modules_after(statement: str) -> set[str]:
    code = ("import sys\nfrom pctl_varpomdp.cli import build_parser, main\n" + statement + "\n"
            f"print(); print(' '.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return set(out.stdout.splitlines()[-1].split()) if out.stdout.strip() else set()


def test_parse_imports_nothing_heavy():
    assert _modules_after("main(['parse', 'P<=0.5 [ F \"a\" ]'])") == set()


def test_building_every_subcommand_parser_imports_nothing_heavy():
    assert _modules_after("build_parser()") == set()
