"""pctl_varpomdp: learn VAR-POMDPs from demonstrations and check PCTL on them.

Library API (mirrors the CLI)::

    from pctl_varpomdp import parse, load_model, check
    model = load_model("specs/paper-example.json")
    result = check(model, 'P<=0.5 [ true U<=4 "Fail" ]')
    result.verdict, result.lower, result.upper
"""

from __future__ import annotations

__version__ = "0.1.0"

# Lazy re-exports keep `import pctl_varpomdp` cheap and avoid import cycles.
_EXPORTS = {
    "parse": "pctl_varpomdp.logic",
    "parse_properties": "pctl_varpomdp.logic",
    "load_model": "pctl_varpomdp.model.io",
    "save_model": "pctl_varpomdp.model.io",
    "check": "pctl_varpomdp.checking",
    "check_properties": "pctl_varpomdp.checking",
    "CheckResult": "pctl_varpomdp.checking",
    "CheckOptions": "pctl_varpomdp.checking",
    "PbviSettings": "pctl_varpomdp.checking",
    "Bracket": "pctl_varpomdp.checking",
    "VarPomdp": "pctl_varpomdp.model",
    "ObservationModel": "pctl_varpomdp.model",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'pctl_varpomdp' has no attribute {name!r}")
