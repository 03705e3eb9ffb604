"""`pctl-varpomdp label MODEL [--mode OLD=NEW]... [--label NAME=MODE,...]... --out MODEL2`.

A thin layer over :func:`pctl_varpomdp.learning.labelling.relabel`: names modes and sets labels
on an existing model file; every number in the file stays bit-identical (no refit).
"""

from __future__ import annotations

import sys


def add_arguments(parser) -> None:
    parser.add_argument("model", metavar="MODEL", help="a model file (.json or .npz)")
    parser.add_argument("--mode", action="append", default=[], metavar="OLD=NEW",
                        help="rename a mode (by name, id or m<id>), repeatable, e.g. --mode m3=jump")
    parser.add_argument("--label", action="append", default=[], metavar="NAME=MODE,...",
                        help="add or replace a label as a set of modes (new or old names or ids), "
                        "repeatable, e.g. --label off_lane=m2,m5")
    parser.add_argument("--out", required=True, metavar="MODEL2", help="model file to write (.json or .npz)")
    parser.add_argument("--quiet", action="store_true", help="no summary output")


def run(args) -> int:
    from pctl_varpomdp.errors import PctlVarpomdpError
    from pctl_varpomdp.learning.labelling import parse_assignments, relabel
    from pctl_varpomdp.model.io import load_model, save_model
    from pctl_varpomdp.serialise import check_writable

    if not args.mode and not args.label:
        raise PctlVarpomdpError("label: nothing to do; give --mode OLD=NEW and/or --label NAME=MODE,...")
    check_writable(args.out, "--out")
    renames = dict(parse_assignments(args.mode, "--mode"))
    labels = {name: [t for t in modes.split(",") if t.strip()]
              for name, modes in parse_assignments(args.label, "--label")}
    model = relabel(load_model(args.model), renames, labels)
    save_model(model, args.out)
    if not args.quiet:
        print(f"{args.model} -> {args.out}: states {', '.join(model.states)}")
        for name, mask in model.labels.items():
            print(f"  label {name} = {', '.join(s for s, m in zip(model.states, mask) if m)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit("run as: pctl-varpomdp label MODEL --mode m3=jump --out MODEL2")
