"""Checking PCTL properties: exact analysis (Sat sets, partitions, MDP values,
blind sequences), POMDP bounds, verdicts.  ``check`` / ``check_properties`` are
the entry points, ``CheckOptions`` their settings, ``Bracket`` the bound type.

Names are loaded lazily, so that ``checking.options`` (read by the CLI for its
``--help``) does not import numpy."""

from pctl_varpomdp._lazy import lazy_exports

_EXPORTS = {
    "check": "pctl_varpomdp.checking.checker",
    "check_properties": "pctl_varpomdp.checking.checker",
    "CheckResult": "pctl_varpomdp.checking.result",
    "CheckOptions": "pctl_varpomdp.checking.options",
    "PbviSettings": "pctl_varpomdp.checking.options",
    "Bracket": "pctl_varpomdp.checking.bracket",
    "CheckInterrupted": "pctl_varpomdp.checking.interrupt",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
