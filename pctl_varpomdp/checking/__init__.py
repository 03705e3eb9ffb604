"""Checking PCTL properties: exact analysis (Sat sets, partitions, MDP values,
blind sequences), POMDP bounds, verdicts.  ``check`` / ``check_properties`` are
the entry points."""

from pctl_varpomdp.checking.checker import check, check_properties
from pctl_varpomdp.checking.result import CheckResult

__all__ = ["check", "check_properties", "CheckResult"]
