"""Plotting without the optional extra: clear install hints, exit 2 from the CLI (runs without matplotlib)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

SPECS = Path(__file__).resolve().parent.parent / "specs"


def test_missing_matplotlib_says_how_to_install(tmp_path):
    code = textwrap.dedent(
        f"""
        import sys
        sys.modules["matplotlib"] = None  # simulate the extra not being installed
        import numpy as np
        from pctl_varpomdp.errors import OptionalDependencyError
        try:
            from pctl_varpomdp.plotting import plot_segmentations
        except OptionalDependencyError as err:
            print(err)
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "pip install 'pctl_varpomdp[plot]'" in proc.stdout


def test_check_plot_without_matplotlib_exits_2(run_cli, tmp_path):
    proc = run_cli("check", SPECS / "operators" / "dtmc.json", 'P=? [ F<=2 "goal" ]', "--plot", tmp_path / "x.png",
                   without=("matplotlib",), timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "pip install 'pctl_varpomdp[plot]'" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "x.png").exists()
