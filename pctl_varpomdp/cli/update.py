"""`pctl-varpomdp update MODEL NEW.csv... [--action-column NAME] --out MODEL2`: fold new series in.

A thin layer over :func:`pctl_varpomdp.learning.more_data.update_from_files` (the function the
demo's more-data loop uses): the new series are segmented with the model's modes, their transition
and first-mode counts added, the intervals rebuilt at the model's delta; no sampler run.
"""

from __future__ import annotations

import sys


def add_arguments(parser) -> None:
    parser.add_argument("model", metavar="MODEL", help="a learned model file (.json or .npz)")
    parser.add_argument("data", nargs="+", metavar="NEW", help="CSV files (one series each) or one .npz")
    parser.add_argument("--action-column", metavar="NAME", help="CSV column holding the actions (a header "
                        "name or a 0-based index); required when the model has several actions")
    parser.add_argument("--out", required=True, metavar="MODEL2", help="model file to write (.json or .npz)")
    parser.add_argument("--quiet", action="store_true", help="no summary output")


def run(args) -> int:
    from pctl_varpomdp.learning.more_data import update_from_files
    from pctl_varpomdp.model.io import load_model, save_model
    from pctl_varpomdp.serialise import check_writable

    check_writable(args.out, "--out")
    model = load_model(args.model)
    rec = update_from_files(model, args.data, action_column=args.action_column)
    save_model(rec.model, args.out)
    if not args.quiet:
        update = rec.model.metadata["updates"][-1]
        print(f"{args.model} + {update['series']} series ({update['rows']} rows): "
              f"{int(rec.new_counts.sum())} transitions and {int(rec.new_initial.sum())} initial modes added "
              f"(now {rec.model.metadata['counted_transitions']} row pairs counted); intervals rebuilt at "
              f"delta {rec.model.delta:g}")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit("run as: pctl-varpomdp update MODEL NEW.csv... --out MODEL2")
