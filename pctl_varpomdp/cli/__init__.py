"""Command-line entry point ``pctl-varpomdp``.

Each subcommand lives in its own module exposing ``add_arguments(parser)``
and ``run(args) -> int``; a subcommand module imports only the library, never
another subcommand.  This module wires them together, turns user errors into
one message on stderr and exit status 2, and prints each library warning as
one ``pctl-varpomdp COMMAND: warning: ...`` line.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

# name -> (module, one-line help); modules are imported lazily so that
# `pctl-varpomdp parse` does not pay for scipy.
COMMANDS = {
    "parse": ("pctl_varpomdp.cli.parse", "parse PCTL properties and print them canonically"),
    "info": ("pctl_varpomdp.cli.info", "validate a model file and summarise it"),
    "check": ("pctl_varpomdp.cli.check", "check PCTL properties on a model"),
    "learn": ("pctl_varpomdp.cli.learn", "learn a VAR-POMDP from demonstration time series"),
    "segment": ("pctl_varpomdp.cli.segment", "segment and score new time series with a learned model"),
    "label": ("pctl_varpomdp.cli.label", "name the modes of a model and set its labels (numbers unchanged)"),
    "update": ("pctl_varpomdp.cli.update", "add new series to a learned model's counts and rebuild its intervals"),
    "demo": ("pctl_varpomdp.cli.demo", "run the driver-assistance pipeline end to end"),
    "synthesize": ("pctl_varpomdp.cli.synthesize", "write the certified controller behind a property's bracket"),
    "run": ("pctl_varpomdp.cli.run", "replay recorded observations through a controller"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # usage errors: exit 2 with one line, as argparse does
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from pctl_varpomdp import __version__

    parser = _Parser(prog="pctl-varpomdp", description="PCTL model checking for VAR-POMDPs")
    parser.add_argument("--version", action="version", version=f"pctl-varpomdp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        module.add_arguments(sub.add_parser(name, help=help_text, description=help_text))
    return parser


def main(argv: list[str] | None = None) -> int:
    from pctl_varpomdp.errors import PctlVarpomdpError

    parser = build_parser()
    args = parser.parse_args(argv)
    module = importlib.import_module(COMMANDS[args.command][0])

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"pctl-varpomdp {args.command}: warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show
            return int(module.run(args))
    except PctlVarpomdpError as err:
        print(f"pctl-varpomdp {args.command}: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
    except MemoryError:  # the engines budget their own memory; this is what an address-space cap leaves
        print(f"pctl-varpomdp {args.command}: error: out of memory; give the process more memory or "
              "lower --memory-limit (check) so that the engines stop earlier with a wider bracket",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
