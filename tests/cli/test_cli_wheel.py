"""The built wheel ships the grammar: install it into a fresh virtual
environment and parse from outside the checkout."""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

import lark
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _env():
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


@pytest.mark.slow
def test_wheel_installs_and_parses_outside_the_checkout(tmp_path):
    dist = tmp_path / "dist"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)],
                           capture_output=True, text=True, env=_env(), timeout=300)
    if build.returncode != 0:
        offline = any(w in build.stderr for w in ("No matching distribution", "Could not find a version",
                                                  "Failed to establish", "Network is unreachable",
                                                  "Temporary failure in name resolution"))
        if offline:
            pytest.skip(f"cannot build the wheel offline (hatchling unavailable): {build.stderr[-300:]}")
        pytest.fail(f"wheel build failed:\n{build.stderr[-2000:]}")
    (wheel,) = dist.glob("pctl_varpomdp-*.whl")

    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    install = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
                              "--no-index", "-q", str(wheel)], capture_output=True, text=True, env=_env(),
                             timeout=300)
    assert install.returncode == 0, install.stderr
    # Dependencies come from this interpreter's site-packages, added as a plain
    # path entry: its .pth files (including the editable install) are not run.
    purelib = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                  capture_output=True, text=True, check=True).stdout.strip())
    deps = Path(lark.__file__).resolve().parents[1]
    (purelib / "zz_test_deps.pth").write_text(str(deps) + "\n")

    work = tmp_path / "elsewhere"
    work.mkdir()
    code = (
        "import pctl_varpomdp, pctl_varpomdp.logic as L\n"
        "from pctl_varpomdp.logic.parser import grammar_path\n"
        "print(pctl_varpomdp.__file__)\n"
        "print(grammar_path())\n"
        "f = L.parse('P<=0.5 [ true U<=4 \"Fail\" ]')\n"
        "assert L.parse(str(f)) == f\n"
        "print(f)\n"
    )
    out = subprocess.run([str(python), "-c", code], capture_output=True, text=True, cwd=work, env=_env(),
                         timeout=120)
    assert out.returncode == 0, out.stderr
    module_file, grammar, formula = out.stdout.splitlines()
    assert Path(module_file).resolve().is_relative_to(env_dir.resolve())
    assert not Path(module_file).resolve().is_relative_to(ROOT)
    assert Path(grammar).resolve().is_relative_to(env_dir.resolve())
    assert Path(grammar).name == "pctl.lark"
    assert formula == 'P<=0.5 [ true U<=4 "Fail" ]'

    script = env_dir / ("Scripts/pctl-varpomdp.exe" if os.name == "nt" else "bin/pctl-varpomdp")
    cli = subprocess.run([str(script), "parse", 'Pmax=? [ F<=4 "Fail" ]'], capture_output=True, text=True,
                         cwd=work, env=_env(), timeout=120)
    assert cli.returncode == 0, cli.stderr
    assert cli.stdout == 'Pmax=? [ F<=4 "Fail" ];\n'
