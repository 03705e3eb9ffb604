"""`pctl-varpomdp segment MODEL DATA... [--action-column NAME] --out SEG.json`: segment and score new series.

A thin layer over :mod:`pctl_varpomdp.learning.segment`: Viterbi modes of every
series from the model file alone, written in the format of ``learn
--segmentation`` (usable as ``learn --given-segmentation``) with each series'
log-likelihood, and a per-series summary on stdout.
"""

from __future__ import annotations

import sys


def add_arguments(parser) -> None:
    parser.add_argument("model", metavar="MODEL", help="a learned model file (.json or .npz)")
    parser.add_argument("data", nargs="+", metavar="DATA", help="CSV files (one series each) or one .npz")
    parser.add_argument("--out", required=True, metavar="SEG.json", help="segmentation file to write")
    parser.add_argument("--action-column", metavar="NAME", help="CSV column holding the actions (a header name "
                        "or a 0-based index): mode changes then follow that action's transitions; without it "
                        "the transitions are averaged over actions as often as training took each")
    parser.add_argument("--floor", type=float, default=None, metavar="F",
                        help="mix transition and initial probabilities with F of the uniform distribution, so "
                        "a transition never seen in training is unlikely, not impossible (default 1e-6; 0: none)")
    parser.add_argument("--quiet", action="store_true", help="no summary output")


def run(args) -> int:
    import numpy as np

    from pctl_varpomdp.errors import PctlVarpomdpError
    from pctl_varpomdp.learning.segment import DEFAULT_FLOOR, load_for_model, segment_demonstrations
    from pctl_varpomdp.learning.segmentation import write_segmentation
    from pctl_varpomdp.model.io import load_model
    from pctl_varpomdp.serialise import check_writable

    floor = DEFAULT_FLOOR if args.floor is None else args.floor
    if not (0.0 <= floor < 1.0):
        raise PctlVarpomdpError(f"--floor must be in [0, 1), got {args.floor}")
    check_writable(args.out, "--out")
    model = load_model(args.model)
    demos = load_for_model(model, args.data, action_column=args.action_column)
    seg, res = segment_demonstrations(model, demos, floor=floor)
    write_segmentation(seg, args.out)
    if not args.quiet:
        how = ("per action (the action column)" if res.transitions == "actions" else
               "averaged over actions" if model.num_actions > 1 else "the model's single action")
        print(f"segmented {len(seg.modes)} series with {args.model} ({model.num_states} modes, order "
              f"{model.observations.order}); transitions {how}")
        for i, (z, ll) in enumerate(zip(seg.modes, res.log_likelihoods)):
            used = np.unique(z[z >= 0])
            rows = int(np.count_nonzero(z >= 0))
            per_row = ll / rows if rows else float("nan")
            print(f"  {demos.describe(i)}: {rows} rows, log-likelihood {ll:.2f} ({per_row:.3f} per row), "
                  f"modes {', '.join(f'm{k}' for k in used)}")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit("run as: pctl-varpomdp segment MODEL DATA... --out SEG.json")
