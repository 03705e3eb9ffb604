"""`pctl-varpomdp parse` (placeholder until its issue lands)."""

from pctl_varpomdp.errors import PctlVarpomdpError


def add_arguments(parser):
    parser.add_argument("rest", nargs="*")


def run(args) -> int:
    raise PctlVarpomdpError("'parse' is not implemented yet")
