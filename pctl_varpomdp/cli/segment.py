"""`pctl-varpomdp segment MODEL DATA... [--action-column NAME] [--truth COLUMN|FILE] [--plot FILE.png] --out SEG.json`.

A thin layer over :mod:`pctl_varpomdp.learning.segment`: Viterbi modes of every
series from the model file alone, written in the format of ``learn
--segmentation`` (usable as ``learn --given-segmentation``) with each series'
log-likelihood, and a per-series summary on stdout.  ``--truth`` scores the
segmentation against per-row annotations (:func:`~pctl_varpomdp.learning.metrics.compare_with_truth`;
written as ``"truth"`` into the output file); ``--plot`` draws the modes under the channels.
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
    parser.add_argument("--truth", metavar="COLUMN|FILE", help="per-row annotations: a CSV column name, or a JSON "
                        "file with one {\"modes\": [...]} entry per series (docs/learning.md, 'Keeping a learned "
                        "model'); prints the matched Hamming distance, the matching and the confusion table")
    parser.add_argument("--plot", metavar="FILE.png", help="draw every series over coloured bands of its modes "
                        "(legend: mode names and labels; beside the annotations with --truth); needs matplotlib")
    parser.add_argument("--quiet", action="store_true", help="no summary output")


def run(args) -> int:
    import json

    from pctl_varpomdp.errors import PctlVarpomdpError
    from pctl_varpomdp.learning.annotations import is_truth_file
    from pctl_varpomdp.learning.segment import DEFAULT_FLOOR, load_for_model, segment_demonstrations
    from pctl_varpomdp.model.io import load_model
    from pctl_varpomdp.serialise import check_writable, write_text

    floor = DEFAULT_FLOOR if args.floor is None else args.floor
    if not (0.0 <= floor < 1.0):
        raise PctlVarpomdpError(f"--floor must be in [0, 1), got {args.floor}")
    check_writable(args.out, "--out")
    if args.plot:
        check_writable(args.plot, "--plot")
        import pctl_varpomdp.plotting  # noqa: F401  (fails early, with the install hint, without matplotlib)
    model = load_model(args.model)
    column = args.truth if args.truth is not None and not is_truth_file(args.truth) else None
    demos = load_for_model(model, args.data, action_column=args.action_column, set_aside=[column] if column else [])
    seg, res = segment_demonstrations(model, demos, floor=floor)
    out = seg.to_dict()
    truth = _truth(args, model, demos, seg) if args.truth is not None else None
    if truth is not None:
        out["truth"] = truth[1].to_json(list(model.states), truth[0].names, [demos.describe(i) for i in
                                                                            range(len(seg.modes))])
    write_text(args.out, json.dumps(out, separators=(",", ":"), allow_nan=False) + "\n", "--out")
    written = [args.out] + (_plot(args, model, demos, seg, truth) if args.plot else [])
    if not args.quiet:
        _summary(args, model, demos, seg, res)
        if truth is not None:
            _truth_summary(model, *truth)
        print(f"wrote {', '.join(written)}")
    return 0


def _truth(args, model, demos, seg):
    """(annotations, comparison) of ``--truth``."""
    from pctl_varpomdp.errors import PctlVarpomdpError
    from pctl_varpomdp.learning.annotations import is_truth_file, read_truth_file, truth_from_column
    from pctl_varpomdp.learning.metrics import compare_with_truth

    if is_truth_file(args.truth):
        ann = read_truth_file(args.truth, [len(z) for z in seg.modes],
                              [demos.describe(i) for i in range(len(seg.modes))])
    else:
        ann = truth_from_column(demos.set_aside, args.truth)
    cmp = compare_with_truth(seg.modes, ann.ids, model.num_states, len(ann.names))
    if cmp.confusion.sum() == 0:
        raise PctlVarpomdpError(f"{ann.origin}: no row is both annotated and segmented (annotations -1 or empty "
                                "everywhere, or only on the conditioning rows); nothing to compare")
    return ann, cmp


def _plot(args, model, demos, seg, truth) -> list[str]:
    from pathlib import Path

    import numpy as np

    from pctl_varpomdp.learning.labelling import mode_descriptions
    from pctl_varpomdp.plotting import plot_segmentations

    segs, names = {"modes": seg.modes}, {"modes": mode_descriptions(model)}
    if truth is not None:   # each annotation in the colour of the mode matched to it
        ann, cmp = truth
        k = model.num_states
        shown = np.full(len(ann.names), -1)
        shown[cmp.matching[cmp.matching >= 0]] = np.flatnonzero(cmp.matching >= 0)
        spare = np.flatnonzero(shown < 0)
        shown[spare] = k + np.arange(spare.size)
        called = [f"(no match for {s})" for s in model.states] + [""] * spare.size
        for j, i in enumerate(shown):
            called[i] = ann.names[j]
        segs["annotations"] = [np.where(t >= 0, shown[np.maximum(t, 0)], -1) for t in ann.ids]
        names["annotations"] = called
    return plot_segmentations(args.plot, demos.series, segs, title=f"segment {args.model}",
                              channel_names=demos.channels, mode_names=names,
                              series_names=[Path(demos.describe(i)).name for i in range(len(seg.modes))])


def _summary(args, model, demos, seg, res) -> None:
    import numpy as np

    how = ("transitions per action (the action column)" if res.transitions == "actions" else
           "transitions averaged over actions" if model.num_actions > 1 else "transitions of the model's single action")
    print(f"segmented {len(seg.modes)} series with {args.model} ({model.num_states} modes, order "
          f"{model.observations.order}); {how}")
    for i, (z, ll) in enumerate(zip(seg.modes, res.log_likelihoods)):
        used = np.unique(z[z >= 0])
        rows = int(np.count_nonzero(z >= 0))
        per_row = ll / rows if rows else float("nan")
        print(f"  {demos.describe(i)}: {rows} rows, log-likelihood {ll:.2f} ({per_row:.3f} per row), "
              f"modes {', '.join(model.states[k] for k in used)}")


def _truth_summary(model, ann, cmp) -> None:
    rows = sum(r for r, _ in cmp.series)
    print(f"against {ann.origin}: Hamming distance {cmp.hamming:.4f} over {rows} rows (best one-to-one "
          f"matching of {model.num_states} modes to {len(ann.names)} annotations)")
    print("  matching: " + ", ".join(f"{s}->{ann.names[j] if j >= 0 else '(none)'}"
                                     for s, j in zip(model.states, cmp.matching)))
    width = max(len(s) for s in model.states)
    print("  confusion (rows: modes, columns: " + ", ".join(ann.names) + ")")
    for s, counts in zip(model.states, cmp.confusion):
        print(f"    {s:<{width}} " + " ".join(f"{int(c):5d}" for c in counts))
    for i, (n, err) in enumerate(cmp.series):
        print(f"  series {i + 1}: {err} of {n} rows off ({err / n if n else 0:.4f})")


if __name__ == "__main__":  # pragma: no cover
    sys.exit("run as: pctl-varpomdp segment MODEL DATA... --out SEG.json")
