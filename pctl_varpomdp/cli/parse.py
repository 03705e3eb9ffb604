"""`pctl-varpomdp parse FILE_OR_FORMULA [--json] [--const NAME=VALUE ...]`.

Prints each property canonically, one per line (``"name": formula`` when
named); with ``--json`` the constants and properties with their ASTs.
"""

from __future__ import annotations

import json
import sys

from pctl_varpomdp.errors import SpecError


def add_arguments(parser) -> None:
    parser.add_argument("properties", metavar="FILE_OR_FORMULA",
                        help="a .pctl/.props property file, or property text such as 'P<=0.1 [ F<=10 \"crash\" ]'")
    parser.add_argument("--json", action="store_true", help="print the parsed properties and their ASTs as JSON")
    parser.add_argument("--const", action="append", default=[], metavar="NAME=VALUE",
                        help="set a constant (repeatable, or comma-separated: --const H=4,p=0.5)")


def load_property_argument(arg: str, const_items, *, require_properties: bool = False):
    """The PropertyFile of a FILE_OR_FORMULA argument with ``--const`` items (shared by parse and check).

    A positioned error in a file names the file under the caret; an input
    without properties (and, unless ``require_properties``, without
    constants) is an error.
    """
    from pctl_varpomdp.logic import load_properties, parse_const_options
    from pctl_varpomdp.logic.loading import is_existing_file

    constants = parse_const_options(const_items)
    try:
        pfile = load_properties(arg, constants=constants or None)
    except SpecError as err:
        if err.line is None or not is_existing_file(arg):
            raise
        # name the file under the caret, keeping "line L, column C:" first
        raise type(err)(err.message, line=err.line, column=err.column,
                        context=(err.context + "\n" if err.context else "") + f"  (in {arg})",
                        expected=err.expected) from None
    if not pfile.properties and (require_properties or not pfile.constants):
        raise SpecError(f"no properties in {arg!r} (only comments, constants or nothing): write one per "
                        "statement, e.g. P<=0.1 [ F<=10 \"crash\" ];")
    return pfile


def run(args) -> int:
    from pctl_varpomdp.logic import to_data, to_text

    pfile = load_property_argument(args.properties, args.const)
    out = sys.stdout
    if args.json:
        data = {
            "constants": [to_data(c) for c in pfile.constants],
            "properties": [to_data(p) for p in pfile.properties],
        }
        json.dump(data, out, indent=2, allow_nan=False)
        out.write("\n")
    else:
        for prop in pfile.properties:
            out.write(to_text(prop) + "\n")
    out.flush()
    return 0
