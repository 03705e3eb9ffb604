"""`pctl-varpomdp learn DATA... --order R --out MODEL.json`: demonstrations -> interval VAR-POMDP.

Loads the series (CSV or .npz, see :mod:`pctl_varpomdp.learning.data`), runs
:func:`pctl_varpomdp.learning.pipeline.learn`, writes the model and the
segmentation (``--segmentation``), and prints a short summary.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from pctl_varpomdp.errors import OptionalDependencyError, PctlVarpomdpError
from pctl_varpomdp.learning.options import EMISSIONS, INTERVAL_BOUNDS, LearnOptions, as_flags
from pctl_varpomdp.model.formats import LOSSLESS_SUFFIXES, listing

_LABEL = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.*)$")
_DEFAULT = LearnOptions()


def add_arguments(parser):
    parser.add_argument("data", nargs="+", metavar="DATA", help="CSV files (one series each) or one .npz")
    parser.add_argument("--order", type=int, required=True, metavar="R", help="AR order r")
    parser.add_argument("--out", required=True, metavar="MODEL.json", help="model file to write (.json or .npz)")
    parser.add_argument("--segmentation", metavar="SEG.json", help="also write the learned segmentation here")
    parser.add_argument("--given-segmentation", metavar="SEG.json", help="skip the sampler: use this "
                        "segmentation and fit each mode's AR parameters by least squares")
    # learning settings: dest = the LearnOptions field of the same name, None = its default
    parser.add_argument("--iterations", type=int, metavar="N",
                        help=f"MCMC iterations per chain (default {_DEFAULT.iterations})")
    parser.add_argument("--chains", type=int, metavar="C", help="independent MCMC chains, run in parallel processes "
                        "(one per core at a time); the best by joint log probability is reported "
                        f"(default {_DEFAULT.chains})")
    parser.add_argument("--anneal", type=int, metavar="N", help="anneal the split-merge proposal's "
                        "Hastings factor in over the first N sweeps (Hughes, Fox & Sudderth), within the burn-in "
                        "(iterations / 2); default 0: off")
    parser.add_argument("--workers", type=int, metavar="N", help="run the chains on a local Dask cluster of N worker "
                        "processes, started and stopped by this command (needs the dask extra); the model is the "
                        "same as with the default local processes")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="run the chains on the running Dask cluster whose "
                        "scheduler is at ADDRESS (e.g. tcp://10.0.0.5:8786; needs the dask extra)")
    parser.add_argument("--seed", type=int, metavar="S", help=f"sampler seed (default {_DEFAULT.seed})")
    parser.add_argument("--init-features", type=int, metavar="K",
                        help="the sampler starts from K contiguous blocks per series, each its own mode (default: "
                        "max(5, ceil(30 / number of series)), the published five per series and about 30 in all)")
    parser.add_argument("--emission", choices=EMISSIONS,
                        help="AR(r) emissions (default) or Gaussian (the HMM baseline)")
    parser.add_argument("--action-column", metavar="NAME", help="CSV column holding the robot's action "
                        "(a header name or a 0-based index); excluded from the observations")
    parser.add_argument("--label", action="append", default=[], metavar="NAME=MODE,...",
                        help="label learned modes (ids 0.. or m0..), repeatable, e.g. --label off_lane=2,3")
    parser.add_argument("--delta", type=float, metavar="D",
                        help="all transition intervals hold simultaneously with probability >= 1 - D, conditional on "
                        f"the segmentation (default {_DEFAULT.delta})")
    parser.add_argument("--interval", choices=INTERVAL_BOUNDS,
                        help=f"confidence interval formula for the transitions (default {_DEFAULT.interval}: Robbins' "
                        "beta-binomial mixture, valid at every visit count at once, union bound over entries)")
    parser.add_argument("--min-mode-rows", type=int, metavar="M",
                        help="merge modes used on fewer than M rows into their best-fitting kept mode "
                        "(fewer, better-estimated states; default 0: keep all)")
    parser.add_argument("--plot", metavar="FILE.png", help="plot every series over its learned segmentation, with a "
                        "legend of the mode ids (more than 8 series: also FILE-2.png, ...)")
    parser.add_argument("--plot-baseline", action="store_true", help="with --plot: also fit the Gaussian HMM "
                        "baseline (a second sampler run, as long as the first) and plot its segmentation beside")
    parser.add_argument("--max-time", type=float, metavar="SEC",
                        help=f"stop the sampler after SEC seconds (default {_DEFAULT.max_time:g})")
    parser.add_argument("--quiet", action="store_true", help="no progress or summary output")


def parse_labels(items) -> dict[str, list[int]]:
    """``["off_lane=2,3", "safe=m0"]`` -> ``{"off_lane": [2, 3], "safe": [0]}`` (ranges checked later)."""
    from pctl_varpomdp.model.varpomdp import reserved_label

    labels: dict[str, list[int]] = {}
    for item in items:
        match = _LABEL.match(item)
        if not match:
            raise PctlVarpomdpError(f"--label {item!r}: expected NAME=MODE,... (e.g. off_lane=2,3)")
        name, rest = match.groups()
        why = reserved_label(name)
        if why is not None:
            raise PctlVarpomdpError(f"--label {item!r}: reserved label name: {why}")
        ids = []
        for tok in filter(None, (t.strip() for t in rest.split(","))):
            digits = tok[1:] if tok[:1] == "m" else tok
            if not digits.isdigit():
                raise PctlVarpomdpError(f"--label {item!r}: {tok!r} is not a mode id (0, 1, ... or m0, m1, ...)")
            ids.append(int(digits))
        if not ids:
            raise PctlVarpomdpError(f"--label {item!r}: no modes listed after '='")
        labels.setdefault(name, []).extend(ids)
    return labels


def learn_options(args) -> LearnOptions:
    """The learning settings given on the command line (flags named as the LearnOptions fields),
    validated before any data is read; a message names the flag."""
    given = {name: getattr(args, name) for name in LearnOptions.setting_names()
             if name != "labels" and getattr(args, name, None) is not None}
    labels = parse_labels(args.label)     # its messages already name --label
    try:
        return LearnOptions(labels=labels, **given)
    except PctlVarpomdpError as err:
        raise PctlVarpomdpError(as_flags(str(err))) from None


def check_options(args) -> LearnOptions:
    """Reject bad options before any data is read (and long before sampling ends)."""
    from pctl_varpomdp.serialise import check_writable

    options = learn_options(args)
    if not str(args.out).lower().endswith(LOSSLESS_SUFFIXES):   # DRN would drop the intervals and observations
        raise PctlVarpomdpError(f"--out {args.out!r}: the model file must end in {listing(LOSSLESS_SUFFIXES)}")
    for option, path in (("--out", args.out), ("--segmentation", args.segmentation), ("--plot", args.plot)):
        check_writable(path, option)
    _check_executor(args)
    if args.plot_baseline and not args.plot:
        raise PctlVarpomdpError("--plot-baseline adds the Gaussian HMM to the plot: give --plot FILE.png too")
    if args.plot:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise OptionalDependencyError("--plot needs matplotlib: pip install 'pctl_varpomdp[plot]'") from None
    return options


def _check_executor(args) -> None:
    if args.workers is not None and args.workers < 1:
        raise PctlVarpomdpError(f"--workers {args.workers}: a local Dask cluster needs at least 1 worker")
    if args.workers is not None and args.scheduler:
        raise PctlVarpomdpError("--workers starts a local cluster, --scheduler uses an existing one: give one of them")
    if (args.workers is not None or args.scheduler) and args.given_segmentation:
        raise PctlVarpomdpError("--workers/--scheduler run the sampler's chains: --given-segmentation skips the sampler")
    if args.workers is not None or args.scheduler:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise OptionalDependencyError("--workers/--scheduler need Dask: pip install 'pctl_varpomdp[dask]'") from None


def _executor(args):
    """The chains' executor: Dask for --workers / --scheduler, else None (local processes)."""
    if args.workers is None and not args.scheduler:
        return None
    from pctl_varpomdp.learning.dask_chains import DaskExecutor

    return DaskExecutor(scheduler=args.scheduler, workers=args.workers or 1)


def run(args) -> int:
    from pctl_varpomdp.learning.workers import stop_on_signals

    options = check_options(args)
    # Ctrl-C / SIGTERM: the sampler stops with its best sample so far, which is written like a
    # finished run; a signal after sampling is deferred until the files are written
    written: list = []
    with stop_on_signals() as stop:
        status = _learn(args, options, stop, written)
        if stop.requested:
            signame = stop.signal_name
            # name the files: with --quiet nothing above lists them
            print(f"pctl-varpomdp learn: stopped by {signame}; {', '.join(map(str, written))} hold the best sample "
                  "so far" if status == 0 and written else f"pctl-varpomdp learn: stopped by {signame}",
                  file=sys.stderr)
            return 143 if signame == "SIGTERM" else 130
    return status


def _learn(args, options: LearnOptions, stop, written: list) -> int:
    """One learn run; appends the paths it wrote to ``written``."""
    from pctl_varpomdp.errors import LabelError
    from pctl_varpomdp.learning.data import load_demonstrations
    from pctl_varpomdp.learning.pipeline import learn
    from pctl_varpomdp.learning.segmentation import write_segmentation
    from pctl_varpomdp.model.io import save_model, validate_model

    demos = load_demonstrations(args.data, order=options.order, action_column=args.action_column)
    for warning in demos.warnings:
        print(f"pctl-varpomdp learn: warning: {warning}", file=sys.stderr)
    if stop.requested:     # before any sampling: nothing worth keeping
        raise KeyboardInterrupt
    try:
        learned = learn(demos, options, name=Path(args.out).stem, progress=not args.quiet,
                        baseline=bool(args.plot and args.plot_baseline), stop=stop, executor=_executor(args),
                        extra_metadata={"emission": options.emission, "iterations": options.iterations,
                                        "chains": options.chains, "seed": options.seed})
    except LabelError as err:
        return _save_unlabelled(args, options, err, demos)
    validate_model(learned.model)
    save_model(learned.model, args.out)
    written.append(args.out)
    if args.segmentation:
        write_segmentation(learned.segmentation, args.segmentation)
        written.append(args.segmentation)
    if args.plot:
        written += _plot(args, options, demos, learned)
    if not args.quiet:
        _print_summary(options, demos, learned)
        print("wrote " + ", ".join(map(str, written)))
    return 0


def _print_summary(options: LearnOptions, demos, learned) -> None:
    import numpy as np

    from pctl_varpomdp.learning.pipeline import diagnostics_text, final_log_prob

    fit, modes, model = learned.fit, learned.modes, learned.model
    k = modes.num_modes
    usage = np.bincount(np.concatenate([z[z >= 0] for z in learned.segmentation.modes]), minlength=k)
    lengths = sorted({len(y) for y in demos.series})
    span = f"{lengths[0]}" if len(lengths) == 1 else f"{lengths[0]}-{lengths[-1]}"
    print(f"learned {k} modes from {len(demos.series)} series ({demos.num_rows} rows, {span} per series, "
          f"{demos.dim} channels) in {learned.seconds:.1f} s")
    print("  rows per mode: " + ", ".join(f"m{i}={c}" for i, c in enumerate(usage)))
    if modes.merged:
        print(f"  merged {len(modes.merged)} of the sampler's {modes.raw_num_modes} modes (fewer than "
              f"{options.min_mode_rows} rows; {modes.moved_rows} rows reassigned to their best-fitting mode)")
    if options.given_segmentation:
        print(f"  segmentation given ({options.given_segmentation}); modes fitted by least squares, "
              f"emission {options.emission}")
    else:
        lp = final_log_prob(fit)
        print(f"  emission: {options.emission}, order {model.observations.order}, {options.iterations} iterations "
              f"x {options.chains} chains, seed {options.seed}" + (f", final log prob {lp:.1f}" if lp is not None else ""))
        print(f"  diagnostics: {diagnostics_text(fit)}")
        for warning in getattr(fit, "diagnostics_", {}).get("warnings", ()):
            print(f"  warning: {warning}")
        for note in getattr(fit, "notes_", ()):
            print(f"  note: {note} (also in the model's metadata.notes)")
    prep = getattr(fit, "preprocessing_", None)
    if prep:
        print(f"  preprocessing: {_short(prep)}")
    if demos.dropped_channels:
        print(f"  dropped constant channels: {', '.join(demos.dropped_channels)}")
    print(f"  actions: {', '.join(model.actions)}; transition intervals: {options.interval}, "
          f"simultaneous confidence {1 - options.delta:g} (conditional on the segmentation)")
    unobserved = model.metadata.get("unobserved_rows", [])
    if unobserved:
        pairs = ", ".join(f"{u['state']} under {u['action']}" for u in unobserved[:5])
        more = f" and {len(unobserved) - 5} more" if len(unobserved) > 5 else ""
        print(f"  never observed (vacuous intervals [0, 1]): {pairs}{more}")
    if options.labels:
        print("  labels: " + "; ".join(f"{n} = {', '.join(f'm{i}' for i in ids)}" for n, ids in options.labels))


def _plot(args, options: LearnOptions, demos, learned) -> list[str]:
    """The learned segmentation of every series (the Gaussian-HMM baseline beside it with
    --plot-baseline); returns the PNG paths written."""
    from pctl_varpomdp.plotting import plot_segmentations

    shown = {f"AR({options.order})-HMM" if options.emission == "ar" else "Gaussian HMM":
             list(learned.modes.segmentations)}
    if learned.baseline is not None:
        shown["Gaussian HMM (baseline)"] = learned.baseline
    return plot_segmentations(args.plot, list(demos.series), shown, title="BP-AR-HMM segmentation",
                              channel_names=demos.channels,
                              series_names=[Path(demos.describe(i)).name for i in range(len(demos.series))])


def unlabelled_path(out) -> Path:
    """``model.json`` -> ``model.unlabelled.json`` (same folder, same suffix)."""
    out = Path(out)
    return out.with_name(f"{out.stem}.unlabelled{out.suffix}")


def relabel_command(args, model_path) -> list[str]:
    """The ``label`` command that attaches ``learn``'s ``--label`` values to the unlabelled model at
    ``model_path`` and writes ``--out``: no sampling and no refit, every number stays as learned."""
    command = ["pctl-varpomdp", "label", str(model_path)]
    for item in args.label:
        command += ["--label", item]
    return command + ["--out", str(args.out)]


def _save_unlabelled(args, options: LearnOptions, err, demos) -> int:
    """A label named a mode that was not learned: keep the run (unlabelled model + segmentation
    beside --out, never over it), then fail with the command that relabels it in seconds."""
    import shlex

    import numpy as np

    from pctl_varpomdp.learning.segmentation import write_segmentation
    from pctl_varpomdp.model.io import save_model

    learned = err.learned
    model_path = unlabelled_path(args.out)
    seg_path = Path(args.segmentation) if args.segmentation else \
        model_path.with_name(f"{Path(args.out).stem}.unlabelled.segmentation.json")
    save_model(learned.model, model_path)
    write_segmentation(learned.segmentation, seg_path)
    plots = _plot(args, options, demos, learned) if args.plot else []
    k = learned.modes.num_modes
    usage = np.bincount(np.concatenate([z[z >= 0] for z in learned.segmentation.modes]), minlength=k)
    command = relabel_command(args, model_path)
    print(f"pctl-varpomdp learn: error: {err}\n"
          f"  nothing is lost: wrote the unlabelled model {model_path} and its segmentation {seg_path}"
          + (f" (plot: {', '.join(plots)})" if plots else "") + "\n"
          f"  learned modes (rows): " + ", ".join(f"m{i} ({c})" for i, c in enumerate(usage)) + "\n"
          f"  label it without sampling again, every number as learned (fix the --label values to modes 0..{k - 1}):\n"
          f"    {shlex.join(command)}", file=sys.stderr)
    return 2


def _short(prep) -> str:
    """Compact description of the sampler's preprocessing dict (no long arrays)."""
    out = []
    for key, value in dict(prep).items():
        if hasattr(value, "__len__") and not isinstance(value, str) and len(value) > 3:
            continue
        out.append(f"{key}={value}")
    return ", ".join(out) if out else "recorded in the model metadata"
