"""`pctl-varpomdp parse FILE_OR_FORMULA [--json] [--const NAME=VALUE ...]`.

Prints the input as a canonical property file: const declarations, ``// RESULT``
comments, ``"name": formula;`` one per line, a fixed point of ``parse`` (parsing
the output prints it again); with ``--json`` the constants and properties with
their ASTs.
"""

from __future__ import annotations

import json
import sys


def add_arguments(parser) -> None:
    parser.add_argument("properties", metavar="FILE_OR_FORMULA",
                        help="a .pctl/.props property file, or property text such as 'P<=0.1 [ F<=10 \"crash\" ]'")
    parser.add_argument("--json", action="store_true", help="print the parsed properties and their ASTs as JSON")
    parser.add_argument("--const", action="append", default=[], metavar="NAME=VALUE",
                        help="set a constant (repeatable, or comma-separated: --const H=4,p=0.5)")


def run(args) -> int:
    from pctl_varpomdp.logic import to_data, to_text
    from pctl_varpomdp.logic.loading import load_property_argument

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
        out.write(to_text(pfile))
    out.flush()
    return 0
