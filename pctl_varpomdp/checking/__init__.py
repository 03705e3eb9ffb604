"""Checking PCTL properties: exact analysis (Sat sets, partitions, MDP values,
blind sequences), POMDP bounds, verdicts.  ``check`` / ``check_properties`` are
the entry points, ``CheckOptions`` their settings, ``Bracket`` the bound type.

Names are loaded lazily, so that ``checking.options`` (read by the CLI for its
``--help``) does not import numpy."""

_EXPORTS = {
    "check": "pctl_varpomdp.checking.checker",
    "check_properties": "pctl_varpomdp.checking.checker",
    "CheckResult": "pctl_varpomdp.checking.result",
    "CheckOptions": "pctl_varpomdp.checking.options",
    "PbviSettings": "pctl_varpomdp.checking.options",
    "Bracket": "pctl_varpomdp.checking.bracket",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'pctl_varpomdp.checking' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
