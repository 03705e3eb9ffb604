"""The top-level API: every exported name resolves, dir() lists them, and importing stays cheap."""

from __future__ import annotations

import subprocess
import sys

import pctl_varpomdp


def test_every_exported_name_resolves_and_is_listed():
    for name in pctl_varpomdp.__all__:
        assert getattr(pctl_varpomdp, name) is not None, name
    assert set(pctl_varpomdp.__all__) <= set(dir(pctl_varpomdp))
    assert issubclass(pctl_varpomdp.SpecError, pctl_varpomdp.PctlVarpomdpError)


def test_the_readme_names_are_exported():
    for name in ("check", "check_properties", "load_properties", "load_model", "save_model", "learn_model",
                 "parse", "CheckResult", "VarPomdp", "ModelError", "DataError", "CheckError"):
        assert name in pctl_varpomdp.__all__


def test_import_loads_no_numpy_and_unknown_names_fail_clearly():
    code = ("import sys, pctl_varpomdp\n"
            "assert 'numpy' not in sys.modules and 'lark' not in sys.modules\n"
            "try:\n    pctl_varpomdp.nothing\nexcept AttributeError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "has no attribute 'nothing'" in out.stdout
